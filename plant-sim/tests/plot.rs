//! Plotting a run directory writes every figure, as well-formed SVG and PNG (plant-sim
//! flies the runs and reads their summaries for the figures), and the vehicle figures
//! draw what the summary folds. Here and not in the figures crate, which knows no plant.

use std::path::Path;

use topology::Swarm;

fn check_figures(dir: &Path, expect: &[&str]) {
    let files = plant_sim::plot::plot_run(dir).expect("plot");
    assert_eq!(files.len(), 2 * expect.len(), "{files:?}");
    for stem in expect {
        let svg = dir.join("figures").join(format!("{stem}.svg"));
        let text = std::fs::read_to_string(&svg).unwrap();
        let doc = roxmltree::Document::parse(&text)
            .unwrap_or_else(|e| panic!("{}: not well-formed XML: {e}", svg.display()));
        assert_eq!(doc.root_element().tag_name().name(), "svg");
        assert!(
            doc.descendants().filter(|n| n.is_element()).count() > 10,
            "{stem}.svg is nearly empty"
        );
        let png = std::fs::read(dir.join("figures").join(format!("{stem}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png signature");
        assert_eq!(&png[12..16], b"IHDR");
        let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
        assert_eq!((w, h), (800, 520), "{stem}.png size");
        assert!(png.len() > 5_000, "{stem}.png is nearly empty");
    }
}

fn run(graph: &str, tag: &str, edit: impl Fn(String) -> String) -> std::path::PathBuf {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../graphs")
        .join(graph);
    let text = edit(std::fs::read_to_string(&path).unwrap());
    let swarm = Swarm::parse(&text, &path).unwrap();
    let out = std::env::temp_dir().join(format!("plot-test-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    plant_sim::run_in_process(&swarm, &out).unwrap();
    out
}

#[test]
fn every_figure_is_written_for_both_protocols_and_3d() {
    let short = |t: String| t.replace("duration = 60.0", "duration = 5.0");
    let dir = run("paper-adaptive.toml", "adaptive", short);
    check_figures(
        &dir,
        &[
            "trajectories",
            "errors",
            "gamma_hat",
            "inputs",
            "alpha",
            "graph",
        ],
    );
    let _ = std::fs::remove_dir_all(&dir);
    let dir = run("paper-static.toml", "static", short);
    check_figures(
        &dir,
        &["trajectories", "errors", "gamma_hat", "inputs", "graph"],
    );
    assert!(
        !dir.join("figures/alpha.svg").exists(),
        "no alpha figure for the static protocol"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let dir = run("example-3d.toml", "3d", short);
    check_figures(
        &dir,
        &[
            "trajectories",
            "errors",
            "gamma_hat",
            "inputs",
            "alpha",
            "graph",
        ],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_directory_without_a_summary_is_a_clear_error() {
    let dir = std::env::temp_dir().join(format!("plot-test-{}-empty", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let err = plant_sim::plot::plot_run(&dir).unwrap_err().to_string();
    assert!(err.contains("summary.json"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// What a plant killed mid-write leaves (half a line, a tick cut short) is summarised and
/// drawn from its whole ticks; drawing it panicked on series of unequal length.
#[test]
fn a_trajectory_cut_mid_tick_is_summarised_and_drawn() {
    let out = run("paper-adaptive.toml", "cut", |t| t);
    let csv = std::fs::read(out.join("trajectory.csv")).unwrap();
    // cut in the middle of a row of the 1001st recorded tick (5 rows a tick)
    let mut rows = 0;
    let at = csv
        .iter()
        .position(|&b| {
            rows += usize::from(b == b'\n');
            rows == 1 + 1000 * 5 + 2
        })
        .unwrap();
    std::fs::write(out.join("trajectory.csv"), &csv[..at + 20]).unwrap();
    std::fs::remove_file(out.join("summary.json")).unwrap();
    let (s, read) = plant_sim::summarize::summarize(&out).unwrap();
    assert!(!s.complete);
    assert_eq!(read.ticks_read, 1000);
    assert_eq!(read.last_tick, Some(9990));
    assert_eq!(read.rows_dropped, 2, "the tick cut short");
    check_figures(
        &out,
        &[
            "trajectories",
            "errors",
            "gamma_hat",
            "inputs",
            "alpha",
            "graph",
        ],
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// A quadrotor run draws its vehicles beside the usual figures: the flown paths and the
/// tracking error, and under feedback = "measured" the deviation from the ideal run as well
/// (under "reference" it is the tracking error); a double-integrator run draws none of
/// them (every_figure_is_written_for_both_protocols_and_3d counts its figures).
#[test]
fn a_quadrotor_run_draws_its_vehicles() {
    let usual = ["trajectories", "errors", "gamma_hat", "inputs", "graph"];
    for feedback in ["reference", "measured"] {
        let dir = run("paper-static-flight-cf.toml", feedback, |t| {
            t.replace("duration = 60.0", "duration = 5.0").replace(
                "feedback = \"reference\"",
                &format!("feedback = \"{feedback}\""),
            )
        });
        let mut expect = usual.to_vec();
        expect.extend(["flight_paths", "tracking_error"]);
        if feedback == "measured" {
            expect.push("deviation_from_ideal");
        }
        check_figures(&dir, &expect);
        let _ = std::fs::remove_dir_all(&dir);
    }
    let dir = run("paper-static-flight.toml", "di-flight", |t| {
        t.replace("duration = 60.0", "duration = 5.0")
    });
    assert!(!dir.join("vehicles.csv").exists());
    check_figures(&dir, &usual);
    for stem in ["flight_paths", "tracking_error", "deviation_from_ideal"] {
        assert!(
            !dir.join(format!("figures/{stem}.svg")).exists(),
            "no {stem} without vehicles"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The vehicle figures draw what the summary folds: at every tick recorded, the
/// largest tracking error and deviation drawn are the summary's, under both feedback
/// modes (the ideal run recomputed from graph.toml is the plant's to the last bit).
#[test]
fn the_vehicle_figures_draw_the_summarys_errors() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../graphs/paper-static-flight-cf.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    for feedback in ["reference", "measured"] {
        let text = text
            .replace("duration = 60.0", "duration = 4.0")
            .replace("record_every = 10", "record_every = 1")
            .replace(
                "feedback = \"reference\"",
                &format!("feedback = \"{feedback}\""),
            );
        let swarm = Swarm::parse(&text, &path).unwrap();
        let dir = std::env::temp_dir().join(format!("plot-unit-{}-{feedback}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let summary = plant_sim::run_in_process(&swarm, &dir).unwrap();
        let per = summary.vehicles.unwrap().per_agent;
        let fl = figures::run::load_flight(&dir, swarm.n(), swarm.dt, || {
            plant_sim::plot::ideal_run(&dir)
        })
        .unwrap()
        .unwrap();
        let by_ref = feedback == "reference";
        assert_eq!(fl.has_xy_reference(), by_ref);
        assert_eq!(
            fl.ideal().is_some(),
            !by_ref,
            "the ideal run only where it is needed"
        );
        assert_eq!(
            fl.reference_axes(),
            if by_ref { vec![0, 1, 2] } else { vec![2] }
        );
        let max = |s: &[(f64, f64)]| s.iter().map(|p| p.1).fold(0.0, f64::max);
        let tracking = fl.tracking();
        for (i, v) in per.iter().enumerate() {
            assert_eq!(tracking[i].len() as u64, swarm.ticks() + 1);
            assert!(
                (max(&tracking[i]) - v.tracking_error_max).abs() < 1e-12,
                "{feedback} {i}"
            );
        }
        if by_ref {
            for (i, v) in per.iter().enumerate() {
                assert_eq!(v.tracking_error_max, v.deviation_from_ideal_max, "{i}");
            }
        } else {
            let deviation = fl.deviation();
            for (i, v) in per.iter().enumerate() {
                assert_eq!(deviation[i].len() as u64, swarm.ticks() + 1);
                let d = max(&deviation[i]);
                assert!(
                    (d - v.deviation_from_ideal_max).abs() < 1e-12,
                    "{i}: {d} {v:?}"
                );
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// An axis's tick labels: the value each reads and where it sits, px.
type Ticks = Vec<(f64, f64)>;

/// The value each tick label of `svg` reads and where it sits, px, per axis: the x labels
/// (centred under their tick) by their x, the y labels (right-aligned beside theirs) by
/// their y. Labels that are no number (titles, descriptions, the key) are left out.
fn tick_labels(svg: &roxmltree::Document) -> (Ticks, Ticks) {
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for t in svg.descendants().filter(|n| n.has_tag_name("text")) {
        let Some(v) = t.text().and_then(|s| s.trim().parse::<f64>().ok()) else {
            continue;
        };
        let at = |a: &str| t.attribute(a).unwrap().parse::<f64>().unwrap();
        match t.attribute("text-anchor") {
            Some("middle") => xs.push((v, at("x"))),
            Some("end") => ys.push((v, at("y"))),
            _ => {}
        }
    }
    (xs, ys)
}

/// The least-squares line `px = a + b v` through an axis's `(v, px)` ticks: that axis's
/// map from data to pixels.
fn fit(ticks: &[(f64, f64)]) -> (f64, f64) {
    assert!(
        ticks.len() >= 3,
        "an axis of {} ticks: {ticks:?}",
        ticks.len()
    );
    let n = ticks.len() as f64;
    let (mv, mp) = ticks
        .iter()
        .fold((0.0, 0.0), |(a, b), (v, p)| (a + v / n, b + p / n));
    let (cov, var) = ticks.iter().fold((0.0, 0.0), |(c, s), (v, p)| {
        (c + (v - mv) * (p - mp), s + (v - mv) * (v - mv))
    });
    let b = cov / var;
    (mp - b * mv, b)
}

/// The trajectories figure draws the run: each agent's path, mapped back through the axes
/// its tick labels define, is trajectory.csv's positions of that agent at every recorded
/// tick, to within a pixel (the SVG's coordinates are whole pixels).
#[test]
fn the_trajectories_figure_draws_each_agents_recorded_path() {
    let dir = run("paper-adaptive.toml", "paths", |t| {
        t.replace("duration = 60.0", "duration = 5.0")
    });
    plant_sim::plot::plot_run(&dir).expect("plot");
    let text = std::fs::read_to_string(dir.join("figures/trajectories.svg")).unwrap();
    let svg = roxmltree::Document::parse(&text).unwrap();
    let (xs, ys) = tick_labels(&svg);
    let ((ax, bx), (ay, by)) = (fit(&xs), fit(&ys));
    assert!(bx > 0.0 && by < 0.0, "x grows rightwards, y upwards");
    // the recorded positions, per agent, in the order of the file
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (agent, px, py) = (col("agent"), col("px"), col("py"));
    let mut paths: Vec<Vec<(f64, f64)>> = Vec::new();
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let i: usize = f[agent].parse().unwrap();
        if paths.len() <= i {
            paths.resize(i + 1, Vec::new());
        }
        paths[i].push((f[px].parse().unwrap(), f[py].parse().unwrap()));
    }
    assert_eq!(paths.len(), 5, "the leader and four followers");
    assert_eq!(paths[0].len(), 501, "5 s recorded every 10 ms");
    let mut worst = 0.0f64;
    for (i, path) in paths.iter().enumerate() {
        let c = figures::chart::color(i);
        let stroke = format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
        // an agent's path is its colour's one line of width 2 (the axes and the leader's
        // grey spokes are 1 wide; its start and end are a circle and two lines)
        let drawn: Vec<&str> = svg
            .descendants()
            .filter(|n| {
                n.has_tag_name("polyline")
                    && n.attribute("stroke") == Some(stroke.as_str())
                    && n.attribute("stroke-width") == Some("2")
            })
            .map(|n| n.attribute("points").unwrap())
            .collect();
        assert_eq!(
            drawn.len(),
            1,
            "agent {i} ({stroke}): {} paths",
            drawn.len()
        );
        let points: Vec<(f64, f64)> = drawn[0]
            .split_whitespace()
            .map(|p| {
                let (x, y) = p.split_once(',').unwrap();
                (x.parse().unwrap(), y.parse().unwrap())
            })
            .collect();
        assert_eq!(
            points.len(),
            path.len(),
            "agent {i}: a point per recorded tick"
        );
        for (k, (&(x, y), &(dx, dy))) in points.iter().zip(path).enumerate() {
            let off = (x - (ax + bx * dx)).abs().max((y - (ay + by * dy)).abs());
            worst = worst.max(off);
            assert!(
                off <= 1.0,
                "agent {i} at row {k}: drawn at ({x}, {y}) px, recorded ({dx}, {dy}), which the axes put at ({:.1}, {:.1}) px",
                ax + bx * dx,
                ay + by * dy
            );
        }
    }
    eprintln!("the paths are drawn within {worst:.2} px of the recorded positions");
    let _ = std::fs::remove_dir_all(&dir);
}
