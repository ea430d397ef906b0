//! The whole swarm in one process over the in-memory link: the plant's run loop and every
//! member's protocol, with the real controllers (the follower's laws, the leader's
//! profile), as threads. Its lockstep trajectory equals the in-process reference byte for
//! byte: the protocol hands every controller exactly the messages the reference does.

use std::path::{Path, PathBuf};
use std::time::Duration;

use agent::member::FollowerMember;
use leader::member::LeaderMember;
use topology::{Mode, Swarm};
use wire::mem::Hub;
use wire::member::{Controller, Member, MemberOptions};

/// Every setting beyond the paper on at once (docs/spec.md "Beyond the paper").
const BEYOND: &str = "\n[laws]\nboundary_layer = 0.05\ncontrol_period = 0.005\n[disturbance]\nlink_delay = 7\nposition_noise = 0.01\nseed = 3\n";

fn shipped(name: &str, duration: f64) -> Swarm {
    shipped_with(name, duration, "")
}

fn shipped_with(name: &str, duration: f64, extra: &str) -> Swarm {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../graphs")
        .join(name);
    // the run's duration, the first line that sets one (a [[formation]] change has its own)
    let mut first = true;
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .lines()
        .map(|l| {
            if first && l.starts_with("duration = ") {
                first = false;
                format!("duration = {duration}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect::<String>()
        + extra;
    Swarm::parse(&text, &path).unwrap()
}

fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mem-swarm-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Flies `swarm` over the in-memory link in `mode` into `out`.
fn fly(swarm: &Swarm, mode: Mode, out: &Path) -> plant_sim::Summary {
    fly_and_count(swarm, mode, out).0
}

/// Flies `swarm` in real time into `out`; returns the commands each member sent.
fn fly_counting(swarm: &Swarm, out: &Path) -> Vec<u64> {
    fly_and_count(swarm, Mode::Realtime, out).1
}

/// [`fly`], with the commands each member sent (index = id).
fn fly_and_count(swarm: &Swarm, mode: Mode, out: &Path) -> (plant_sim::Summary, Vec<u64>) {
    fly_observed(swarm, mode, out, &mut plant_sim::telemetry::NoTelemetry)
}

/// [`fly_and_count`], publishing the telemetry into `sink`.
fn fly_observed(
    swarm: &Swarm,
    mode: Mode,
    out: &Path,
    sink: &mut dyn wire::telemetry::TelemetrySink,
) -> (plant_sim::Summary, Vec<u64>) {
    let hub = Hub::new(swarm.n());
    let p = topology::analysis::riccati_p(swarm, swarm.epsilon).unwrap();
    let mut threads = Vec::new();
    for id in 0..=swarm.n() {
        let link = hub.member(id);
        let swarm = swarm.clone();
        let p = p.clone();
        threads.push(std::thread::spawn(move || {
            let mut ctl: Box<dyn Controller> = if id == 0 {
                Box::new(LeaderMember::<2, 4>::new(&swarm))
            } else {
                Box::new(FollowerMember::<2, 4>::new(&swarm, id, &p))
            };
            let mut m = Member::new(link, &swarm, id, MemberOptions::default()).unwrap();
            match mode {
                Mode::Realtime => m.run_realtime(ctl.as_mut()),
                _ => m.run_lockstep(ctl.as_mut()),
            }
            .unwrap()
        }));
    }
    let opts = plant_sim::run::RunOptions {
        mode,
        startup_timeout: Duration::from_secs(10),
        progress: false,
        placement: None,
        pace: None,
        observers: 0,
        remote: None,
    };
    let summary = plant_sim::run::run_plant_observed(swarm, hub.plant(), sink, out, &opts).unwrap();
    let sent: Vec<u64> = threads.into_iter().map(|t| t.join().unwrap()).collect();
    assert!(sent.iter().all(|&n| n > 0));
    (summary, sent)
}

#[test]
fn lockstep_over_the_in_memory_link_equals_the_reference_byte_for_byte() {
    let mut plain = std::collections::HashMap::new();
    for (g, extra) in [
        ("paper-static.toml", ""),
        ("paper-adaptive.toml", ""),
        ("paper-static.toml", BEYOND),
        ("paper-adaptive.toml", BEYOND),
        // offsets that move ([[formation]]): the members' frames are the reference's;
        // and the safety filter on what each member senses, active through the swap
        ("swap-cbf.toml", ""),
    ] {
        // the swap is from 30 s to 36 s
        let secs = if g.starts_with("swap") { 40.0 } else { 5.0 };
        let swarm = shipped_with(g, secs, extra);
        let d = dir(&format!("{}{}", &g[..g.len() - 5], extra.len()));
        let reference = plant_sim::run_in_process(&swarm, &d.join("ip")).unwrap();
        let flown = fly(&swarm, Mode::Lockstep, &d.join("mem"));
        let a = std::fs::read(d.join("ip/trajectory.csv")).unwrap();
        let b = std::fs::read(d.join("mem/trajectory.csv")).unwrap();
        assert!(a.len() > 10_000);
        assert!(a == b, "{g} {extra}: the trajectories differ");
        if extra.is_empty() {
            plain.insert(g, a);
        } else {
            assert!(
                plain[g] != a,
                "{g}: the settings beyond the paper changed nothing"
            );
        }
        assert_eq!(flown.laws, swarm.laws);
        assert_eq!(flown.disturbance, swarm.disturbance);
        assert_eq!(flown.mode, Mode::Lockstep);
        assert_eq!(flown.final_max_error, reference.final_max_error);
        assert_eq!(flown.followers, reference.followers);
        assert_eq!(flown.safety_filter, reference.safety_filter);
        if let Some(f) = &flown.safety_filter {
            // the members' filters changed inputs, each from its own sensed list
            assert!(f.filtered_ticks.iter().sum::<u64>() > 100, "{f:?}");
        }
        assert_eq!(flown.rejected_samples, 0);
        assert!(flown.realtime.is_none());
        let _ = std::fs::remove_dir_all(&d);
    }
}

#[test]
fn real_time_over_the_in_memory_link_reports_its_timing() {
    let swarm = shipped("paper-adaptive.toml", 0.3);
    let d = dir("rt");
    let s = fly(&swarm, Mode::Realtime, &d);
    assert_eq!(s.mode, Mode::Realtime);
    assert!(s.wall_seconds >= 0.3);
    let rt = s.realtime.clone().expect("a real-time section");
    assert_eq!(rt.agents.len(), 5);
    // threads on a shared machine miss some ticks; most commands make it
    assert!(rt.missed_ticks < 5 * 301 / 2, "missed {}", rt.missed_ticks);
    let back = plant_sim::Summary::load(&d).unwrap();
    assert_eq!(back, s, "summary.json reads back as what was written");
    let _ = std::fs::remove_dir_all(&d);
}

/// Under a 10 ms control period in real time the plant wakes the followers only at their
/// compute ticks and holds their commands in between: each follower sends one command a
/// period, and a command is due once a period.
#[test]
fn real_time_under_a_control_period_commands_once_a_period() {
    let swarm = shipped_with(
        "paper-adaptive.toml",
        0.3,
        "\n[laws]\ncontrol_period = 0.01\n",
    );
    let d = dir("rt-cp");
    let hub_commands = fly_counting(&swarm, &d);
    let s = plant_sim::Summary::load(&d).unwrap();
    let rt = s.realtime.expect("a real-time section");
    // the leader every one of the 301 ticks; each of 4 followers at the end of each of
    // the 30 whole periods
    assert_eq!(rt.agent_ticks, 301 + 4 * 30);
    assert!(rt.missed_ticks < 421 / 2, "missed {}", rt.missed_ticks);
    // a follower answers the states it gets: those of its 31 compute ticks (0, 10, ...,
    // 300), not 301 of them
    for (id, n) in hub_commands.iter().enumerate().skip(1) {
        assert!(*n <= 31, "follower {id} sent {n} commands");
    }
    assert!(hub_commands[0] > 250, "the leader commands every tick");
    let _ = std::fs::remove_dir_all(&d);
}

/// The telemetry frames carry what the record keeps, number for number: every recorded
/// tick once, in order, with the same states, inputs, gamma_hat, alpha and epoch as
/// trajectory.csv, the last one marked final.
#[test]
fn the_telemetry_frames_carry_the_record() {
    use wire::telemetry::{Frame, VecSink, FRAME_ADAPTIVE, FRAME_FINAL};
    let swarm = shipped("paper-adaptive.toml", 2.0);
    let d = dir("telemetry");
    let mut sink = VecSink::default();
    let s = fly_observed(&swarm, Mode::Lockstep, &d, &mut sink).0;
    let csv = std::fs::read_to_string(d.join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let n = swarm.n();
    assert_eq!(rows.len() % (n + 1), 0);
    assert_eq!(
        sink.frames.len(),
        rows.len() / (n + 1),
        "one frame per recorded tick"
    );
    let report = s.telemetry.expect("a telemetry section");
    assert_eq!(report.frames, sink.frames.len() as u64);
    assert_eq!(report.dropped, 0);
    for (k, bytes) in sink.frames.iter().enumerate() {
        let f = Frame::parse(bytes).unwrap();
        assert_eq!(f.header.seq, k as u64);
        assert_eq!(f.header.flags & FRAME_ADAPTIVE, FRAME_ADAPTIVE);
        assert_eq!(
            f.header.flags & FRAME_FINAL != 0,
            k + 1 == sink.frames.len(),
            "only the last frame is final"
        );
        for (i, a) in f.agents.iter().enumerate() {
            let row = &rows[k * (n + 1) + i];
            // t,agent,px,py,vx,vy,ux,uy,gamma_hat,alpha,epoch
            assert_eq!(row[0], format!("{:.3}", f.header.t));
            assert_eq!(row[1], i.to_string());
            let mine: Vec<String> = a.x[..4]
                .iter()
                .chain(&a.u[..2])
                .chain([&a.gamma_hat])
                .map(|v| v.to_string())
                .collect();
            assert_eq!(
                &row[2..9],
                mine.as_slice(),
                "tick {} agent {i}",
                f.header.tick
            );
            assert_eq!(row[9], a.alpha().map_or(String::new(), |v| v.to_string()));
            assert_eq!(row[10], f.header.epoch.to_string());
        }
        // the follower graph of the paper's adaptive case: 0->1, 1->2, 2->3, 1->4, 2->4
        assert_eq!(f.edges(), vec![[0, 1], [1, 2], [2, 3], [1, 4], [2, 4]]);
        let e1 = f.agents[1].error;
        let want = f.desired(1);
        assert!(e1 >= (f.position(1)[0] - want[0]).abs() - 1e-12);
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// `model = "quadrotor"` over the in-memory link: lockstep equals the in-process run byte
/// for byte, the vehicles' record included, in both feedback modes; and real time flies
/// the vehicles too.
#[test]
fn quadrotors_fly_every_mode_over_the_in_memory_link() {
    for feedback in ["reference", "measured"] {
        let mut swarm = shipped("paper-adaptive-flight-cf.toml", 3.0);
        if feedback == "measured" {
            let text = swarm
                .source
                .replace("feedback = \"reference\"", "feedback = \"measured\"");
            swarm = Swarm::parse(&text, &swarm.path).unwrap();
        }
        let d = dir(&format!("quad-{feedback}"));
        let reference = plant_sim::run_in_process(&swarm, &d.join("ip")).unwrap();
        let flown = fly(&swarm, Mode::Lockstep, &d.join("mem"));
        for file in ["trajectory.csv", "vehicles.csv"] {
            let a = std::fs::read(d.join("ip").join(file)).unwrap();
            let b = std::fs::read(d.join("mem").join(file)).unwrap();
            assert!(a.len() > 10_000, "{feedback}: {file} is {} bytes", a.len());
            assert!(a == b, "{feedback}: {file} differs from the in-process run");
        }
        let v = flown.vehicles.expect("a vehicles section");
        assert_eq!(v.feedback, feedback);
        assert_eq!(Some(v), reference.vehicles);
        let _ = std::fs::remove_dir_all(&d);
    }
    let swarm = shipped("paper-adaptive-flight-cf.toml", 0.5);
    let d = dir("quad-rt");
    let s = fly(&swarm, Mode::Realtime, &d);
    let v = s.vehicles.expect("a vehicles section");
    assert!(v.takeoff_seconds > 3.0 && v.landing_seconds > 3.0, "{v:?}");
    for a in &v.per_agent {
        // the take-off hands over within 5 cm; the formation flies at a few degrees
        assert!(a.tracking_error_max < 0.06, "{a:?}");
        assert!(a.max_tilt_deg < 20.0, "{a:?}");
    }
    let _ = std::fs::remove_dir_all(&d);
}
