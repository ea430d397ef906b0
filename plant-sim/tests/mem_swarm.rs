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

fn shipped(name: &str, duration: f64) -> Swarm {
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
    };
    let summary = plant_sim::run::run_plant(swarm, hub.plant(), out, &opts).unwrap();
    for t in threads {
        assert!(t.join().unwrap() > 0);
    }
    summary
}

#[test]
fn lockstep_over_the_in_memory_link_equals_the_reference_byte_for_byte() {
    for g in ["paper-static.toml", "paper-adaptive.toml"] {
        let swarm = shipped(g, 5.0);
        let d = dir(&g[..g.len() - 5]);
        let reference = plant_sim::run_in_process(&swarm, &d.join("ip")).unwrap();
        let flown = fly(&swarm, Mode::Lockstep, &d.join("mem"));
        let a = std::fs::read(d.join("ip/trajectory.csv")).unwrap();
        let b = std::fs::read(d.join("mem/trajectory.csv")).unwrap();
        assert!(a.len() > 10_000);
        assert!(a == b, "{g}: the trajectories differ");
        assert_eq!(flown.mode, Mode::Lockstep);
        assert_eq!(flown.final_max_error, reference.final_max_error);
        assert_eq!(flown.followers, reference.followers);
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
