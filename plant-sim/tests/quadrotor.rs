//! `model = "quadrotor"` in process: the agents' record is the double integrator's under
//! `feedback = "reference"`, the vehicles' record (`vehicles.csv`) follows its contract,
//! and the vehicles take off, fly the formation and land.

use std::path::{Path, PathBuf};

use topology::Swarm;

fn shipped(name: &str, duration: f64, edit: impl Fn(String) -> String) -> Swarm {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../graphs")
        .join(name);
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .lines()
        .map(|l| {
            if l.starts_with("duration = ") {
                format!("duration = {duration}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect::<String>();
    Swarm::parse(&edit(text), &path).unwrap()
}

/// The same file as double integrators: `model` back and `[vehicle]` gone.
fn as_double_integrator(text: String) -> String {
    let start = text.find("[vehicle]").unwrap();
    let end = start + text[start..].find("\n\n").unwrap() + 2;
    format!("{}{}", &text[..start], &text[end..])
        .replace("model = \"quadrotor\"", "model = \"double-integrator\"")
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("quadrotor-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn under_reference_feedback_the_agents_fly_the_double_integrator_run_byte_for_byte() {
    for g in [
        "paper-static-flight-cf.toml",
        "paper-adaptive-flight-cf.toml",
    ] {
        let quad = shipped(g, 8.0, |t| t);
        let ideal = shipped(g, 8.0, as_double_integrator);
        let d = tmp(&g[..g.len() - 5]);
        let q = plant_sim::run_in_process(&quad, &d.join("q")).unwrap();
        let i = plant_sim::run_in_process(&ideal, &d.join("di")).unwrap();
        let a = std::fs::read(d.join("q/trajectory.csv")).unwrap();
        let b = std::fs::read(d.join("di/trajectory.csv")).unwrap();
        assert!(a.len() > 10_000 && a == b, "{g}: trajectory.csv differs");
        assert!(i.vehicles.is_none() && !d.join("di/vehicles.csv").exists());
        // the deviation from the ideal run is the tracking error itself in this mode
        for v in &q.vehicles.unwrap().per_agent {
            assert_eq!(
                v.deviation_from_ideal_max, v.tracking_error_max,
                "{g}: {v:?}"
            );
            assert!(
                v.tracking_error_max > 0.0 && v.tracking_error_max < 0.06,
                "{g}: {v:?}"
            );
        }
        let _ = std::fs::remove_dir_all(&d);
    }
}

#[test]
fn under_measured_feedback_the_law_closes_its_loop_through_the_vehicles() {
    let measured = |t: String| t.replace("feedback = \"reference\"", "feedback = \"measured\"");
    let quad = shipped("paper-adaptive-flight-cf.toml", 8.0, measured);
    let d = tmp("measured");
    let s = plant_sim::run_in_process(&quad, &d).unwrap();
    let text = std::fs::read_to_string(d.join("vehicles.csv")).unwrap();
    let traj = std::fs::read_to_string(d.join("trajectory.csv")).unwrap();
    // the agents' states are their vehicles' at every recorded formation tick
    let vehicle_rows: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .filter(|r: &Vec<&str>| r[2] == "formation")
        .collect();
    let agent_rows: Vec<Vec<&str>> = traj
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(vehicle_rows.len(), agent_rows.len());
    for (v, a) in vehicle_rows.iter().zip(&agent_rows) {
        assert_eq!((v[0], v[1]), (a[0], a[1]));
        // px, py, vx, vy: the same numbers, to the last bit
        assert_eq!(
            [v[3], v[4], v[6], v[7]],
            [a[2], a[3], a[4], a[5]],
            "{v:?} {a:?}"
        );
        // an acceleration-only setpoint on x-y, the held height on z
        assert_eq!([v[20], v[21], v[23], v[24]], ["", "", "", ""]);
        assert_eq!((v[22], v[25]), ("1", "0"));
    }
    let v = s.vehicles.unwrap();
    assert_eq!(v.feedback, "measured");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn vehicles_csv_holds_take_off_formation_and_landing_in_numbers_that_read_back() {
    let swarm = shipped("paper-static-flight-cf.toml", 2.0, |t| t);
    let d = tmp("csv");
    let s = plant_sim::run_in_process(&swarm, &d).unwrap();
    let text = std::fs::read_to_string(d.join("vehicles.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), plant_sim::vehicles::HEADER);
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert!(rows.iter().all(|r| r.len() == 29));
    let phases: Vec<&str> = rows.iter().map(|r| r[2].as_str()).collect();
    let first = |p: &str| phases.iter().position(|x| *x == p).unwrap();
    let last = |p: &str| phases.iter().rposition(|x| *x == p).unwrap();
    // in order: take-off before t = 0, the formation from 0 to duration, then landing
    assert!(last("takeoff") < first("formation") && last("formation") < first("land"));
    let t = |r: &Vec<String>| r[0].parse::<f64>().unwrap();
    assert!(rows[..first("formation")].iter().all(|r| t(r) < 0.0));
    assert_eq!(t(&rows[first("formation")]), 0.0);
    assert!(rows[first("land")..].iter().all(|r| t(r) >= 2.0));
    // on the ground at both ends, at 1 m when the protocol starts
    let z = |r: &Vec<String>| r[5].parse::<f64>().unwrap();
    assert_eq!(z(&rows[0]), 0.0);
    assert_eq!(z(rows.last().unwrap()), 0.0);
    assert!((z(&rows[first("formation")]) - 1.0).abs() <= 0.05);
    // every number reads back to the f64 it was
    for r in &rows {
        for f in &r[3..] {
            if !f.is_empty() {
                let x: f64 = f.parse().unwrap();
                assert_eq!(format!("{x}"), *f);
            }
        }
    }
    let v = s.vehicles.unwrap();
    let climb = 1.0 / 0.3;
    assert!(
        v.takeoff_seconds >= climb && v.takeoff_seconds < climb + 3.0,
        "{v:?}"
    );
    assert!(
        v.landing_seconds >= climb && v.landing_seconds < climb + 3.0,
        "{v:?}"
    );
    let _ = std::fs::remove_dir_all(&d);
}
