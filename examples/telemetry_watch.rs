//! Watches a running swarm's formation error live, from its telemetry stream.
//!
//! ```text
//! scripts/swarm.sh graphs/paper-adaptive.toml &    # a swarm on this host
//! cargo run --release -p swarm-examples --example telemetry_watch -- graphs/paper-adaptive.toml [--every S] [--wait S]
//! ```
//!
//! What it shows: anyone's own tool can observe a swarm without touching it. The plant
//! publishes a frame every `record_every` ticks on the iceoryx2 service
//! `formation/<swarm>/telemetry` (`link_iceoryx2::telemetry`); a frame is self-contained
//! bytes of a documented layout (`wire::telemetry::Frame`, docs/recording.md "The
//! telemetry stream"). The plant never waits for an observer, and the agents never see the
//! stream. This program attaches as one of the (at most four) observers and prints a line
//! per `--every` seconds of swarm time (0.1 s by default):
//!
//! ```text
//! t=1.200 max_error=1.234567e0 epoch=0
//! ```
//!
//! with `max_error = max_i |e_i|` (eq. 25's consensus error, as the plant computed it), and
//! under `model = "quadrotor"` ` max_tilt_deg=3.14` at the end, the largest angle between a
//! vehicle's thrust axis and the vertical (from the attitudes the frame carries); the
//! events (faults, live edits) as they come, and a last line `end: ...` when the run ends
//! (its final frame, or its plant gone). It waits `--wait` seconds (30 by default) for a
//! plant to appear; it exits non-zero when none came.

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use link_iceoryx2::telemetry::TelemetrySubscriber;
use link_iceoryx2::Pause;
use wire::telemetry::{Frame, Reader, FRAME_FINAL};

/// A flag's seconds: finite, 0 to a day (`inf` or `1e20` is an error, not a panic in
/// `Duration::from_secs_f64`).
fn seconds(flag: &str, s: &str) -> Result<f64> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && (0.0..=86_400.0).contains(&x) => Ok(x),
        _ => bail!("{flag} {s:?}: give seconds from 0 to 86400, such as 30"),
    }
}

fn main() -> Result<()> {
    let mut graph = None;
    let (mut every, mut wait) = (0.1, 30.0);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().with_context(|| format!("{name} needs a value"));
        match a.as_str() {
            "--every" => every = seconds("--every", &value("--every")?)?,
            "--wait" => wait = seconds("--wait", &value("--wait")?)?,
            s if s.starts_with("--") => bail!("unknown option {s}"),
            s => graph = Some(s.to_string()),
        }
    }
    let graph = graph.context("usage: telemetry_watch GRAPH_FILE [--every S] [--wait S]")?;
    // the swarm's name is all an observer needs of the file: it names the services
    let swarm = topology::Swarm::load(&graph)?;
    let name = swarm.name.clone();

    // a node of its own in the swarm's iceoryx2 domain; the plant may come later
    let config = link_iceoryx2::config(&name)?;
    let node = link_iceoryx2::node(&config, &format!("watch-{}", std::process::id()))?;
    let sub = TelemetrySubscriber::open(&node, &name)?;
    let end = watch(&config, &node, &sub, every, Duration::from_secs_f64(wait));
    drop(sub);
    drop(node);
    // if this was the swarm's last process, its shared memory goes with it
    let _ = link_iceoryx2::release_swarm(&config, &name);
    println!("end: {}", end?);
    Ok(())
}

/// What the watcher keeps between frames.
struct Watch {
    reader: Reader,
    /// swarm time of the next line to print
    next_t: f64,
    every: f64,
}

impl Watch {
    /// Prints what a frame says; returns how the run ended when it was the last frame.
    fn frame(&mut self, bytes: &[u8]) -> Result<Option<String>> {
        let frame = Frame::parse(bytes)?;
        for e in self.reader.take(&frame) {
            println!("event t={:.3} {}", e.t, e.text());
        }
        let h = &frame.header;
        let final_frame = h.flags & FRAME_FINAL != 0;
        // a line per `every` of swarm time (not of wall time: lockstep runs faster)
        if h.t + 1e-9 >= self.next_t || final_frame {
            let max_error = frame.agents[1..]
                .iter()
                .map(|a| a.error)
                .fold(0.0, f64::max);
            let mut line = format!("t={:.3} max_error={max_error:e} epoch={}", h.t, h.epoch);
            if let Some(tilt) = max_tilt_deg(&frame) {
                line.push_str(&format!(" max_tilt_deg={tilt:.2}"));
            }
            println!("{line}");
            self.next_t = h.t + self.every;
        }
        Ok(final_frame.then(|| {
            format!(
                "final frame at t={:.3}; {} frames missed by this reader",
                h.t, self.reader.missed_frames
            )
        }))
    }
}

/// The largest tilt of the swarm's vehicles (degrees), when quadrotors fly: body z in the
/// world is the third column of `R(q)`, whose vertical part is `1 - 2 (qx^2 + qy^2)` for a
/// unit `q = (qw, qx, qy, qz)`.
fn max_tilt_deg(frame: &Frame) -> Option<f64> {
    frame.vehicle(0)?;
    let tilt = (0..frame.agents.len())
        .filter_map(|i| frame.vehicle(i))
        .map(|v| v.rotation()[2][2].clamp(-1.0, 1.0).acos().to_degrees());
    Some(tilt.fold(0.0, f64::max))
}

/// Prints the stream until the run ends; says how it ended.
fn watch(
    config: &link_iceoryx2::SwarmConfig,
    node: &link_iceoryx2::SwarmNode,
    sub: &TelemetrySubscriber,
    every: f64,
    wait: Duration,
) -> Result<String> {
    let started = Instant::now();
    let mut w = Watch {
        reader: Reader::default(),
        next_t: 0.0,
        every,
    };
    let mut plant_seen = false;
    let mut looked = Instant::now();
    loop {
        // iceoryx2 subscribers do not block: drain what came, then pause
        let mut got = false;
        while let Some(bytes) = sub.recv()? {
            got = true;
            plant_seen = true;
            if let Some(end) = w.frame(&bytes)? {
                return Ok(end);
            }
        }
        // is there a plant at all? (a quarter of a second between looks: listing the
        // nodes is not free)
        if !got && looked.elapsed() >= Duration::from_millis(250) {
            looked = Instant::now();
            let plant = link_iceoryx2::alive_nodes(config)?
                .iter()
                .any(|(n, _)| n == link_iceoryx2::PLANT_NODE);
            if plant {
                plant_seen = true;
            } else if plant_seen {
                // what it sent before it went may have come since the last drain
                while let Some(bytes) = sub.recv()? {
                    if let Some(end) = w.frame(&bytes)? {
                        return Ok(end);
                    }
                }
                return Ok("the plant is gone without a final frame".into());
            } else if started.elapsed() > wait {
                bail!("no plant of this swarm ran within {wait:?}: start the swarm first");
            }
        }
        if link_iceoryx2::pause(node, Duration::from_millis(1)) == Pause::Stop {
            return Ok("interrupted".into());
        }
    }
}
