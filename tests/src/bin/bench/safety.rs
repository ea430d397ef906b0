//! The safety filter (`agent::safety`): its random cases for the CVXPY check
//! (`bench safety --cases N`, JSON lines for tests/readers/cbf_qp.py), and what it costs
//! (`bench safety`): the filter's time per agent per tick with 0, 1 and 8 sensed
//! vehicles, split by what it did, and lockstep ticks/s of a 32-follower swarm with and
//! without it, alternating, in one run.

use std::path::Path;
use std::time::Instant;

use agent::safety::{Cbf, Decision, Outcome};
use anyhow::Result;
use nalgebra::{SVector, Vector2, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use topology::generate::RandomSwarm;
use topology::Protocol;
use wire::SensedVehicle;

use crate::harness::{hist, summary_of};
use crate::swarm::{run_processes, summary};

/// One random scene of dimension `D`: the filter's constants, the law's input, the own
/// velocity and `k` sensed vehicles, some of them close and closing.
struct Scene<const D: usize> {
    delta: f64,
    radius: f64,
    gain: f64,
    gamma_hat: f64,
    u: SVector<f64, D>,
    v: SVector<f64, D>,
    sensed: Vec<SensedVehicle>,
}

fn scene<const D: usize>(rng: &mut ChaCha8Rng, k: usize) -> Scene<D> {
    let delta = rng.gen_range(1.0..4.0);
    let radius = rng.gen_range(0.05..0.3);
    // now and then an estimate at or above the box: no braking left against the leader
    let gamma_hat = if rng.gen_bool(0.05) {
        delta * rng.gen_range(1.0..1.2)
    } else {
        delta * rng.gen_range(0.0..0.9)
    };
    let mut vec = |lo: f64, hi: f64| SVector::<f64, D>::from_fn(|_, _| rng.gen_range(lo..hi));
    let u = vec(-2.0 * delta, 2.0 * delta);
    let v = vec(-2.0, 2.0);
    let mut sensed = Vec::with_capacity(k);
    for _ in 0..k {
        let id = if rng.gen_bool(0.2) {
            0
        } else {
            rng.gen_range(1..64)
        };
        // a direction, then a distance from inside the keep-out to well outside it
        let dir = loop {
            let d = SVector::<f64, D>::from_fn(|_, _| rng.gen_range(-1.0..1.0));
            if d.norm() > 0.1 {
                break d.normalize();
            }
        };
        // mostly outside the keep-out (inside it and closing is the fallback at once)
        let dist = 2.0 * radius * rng.gen_range(0.9..6.0);
        let closing = rng.gen_range(0.0..2.0);
        let dv = -dir * closing + SVector::<f64, D>::from_fn(|_, _| rng.gen_range(-0.5..0.5));
        let mut s = SensedVehicle {
            id,
            reserved: 0,
            dp: [0.0; 3],
            dv: [0.0; 3],
        };
        for a in 0..D {
            s.dp[a] = dir[a] * dist;
            s.dv[a] = dv[a];
        }
        sensed.push(s);
    }
    Scene {
        delta,
        radius,
        gain: rng.gen_range(0.1..3.0),
        gamma_hat,
        u,
        v,
        sensed,
    }
}

const DT: f64 = 0.001;

fn state<const D: usize, const N: usize>(v: &SVector<f64, D>) -> SVector<f64, N> {
    SVector::from_fn(|r, _| if r >= D { v[r - D] } else { 0.0 })
}

fn decide<const D: usize, const N: usize>(s: &Scene<D>) -> Decision<D> {
    let mut f = Cbf::<D>::new(s.delta, s.radius, s.gain, DT);
    f.filter(&s.u, &state::<D, N>(&s.v), s.gamma_hat, &s.sensed)
}

fn case_json<const D: usize>(s: &Scene<D>, d: &Decision<D>) -> Value {
    let sensed: Vec<Value> = s
        .sensed
        .iter()
        .map(|e| json!({ "id": e.id, "dp": &e.dp[..D], "dv": &e.dv[..D] }))
        .collect();
    json!({
        "dim": D, "delta": s.delta, "radius": s.radius, "gain": s.gain,
        "gamma_hat": s.gamma_hat, "dt": DT,
        "u_law": s.u.as_slice(), "v": s.v.as_slice(), "sensed": sensed,
        "u": d.u.as_slice(),
        "outcome": match d.outcome {
            Outcome::Law => "law",
            Outcome::Filtered => "filtered",
            Outcome::Fallback => "fallback",
        },
    })
}

/// `count` random cases from `seed`, in two and three dimensions, 0 to 8 sensed
/// vehicles, each with the filter's answer, one JSON object a line on stdout.
pub fn cases(count: usize, seed: u64) -> Result<()> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = String::new();
    for c in 0..count {
        let k = rng.gen_range(0..=wire::MAX_SENSED);
        let line = if c % 2 == 0 {
            let s = scene::<2>(&mut rng, k);
            case_json(&s, &decide::<2, 4>(&s))
        } else {
            let s = scene::<3>(&mut rng, k);
            case_json(&s, &decide::<3, 6>(&s))
        };
        out.push_str(&line.to_string());
        out.push('\n');
    }
    print!("{out}");
    Ok(())
}

/// The filter's time per call in ns, per outcome, over `calls` random 2-D scenes with
/// `k` sensed vehicles: the mean of each batch of [`BATCH`] calls of one scene (a
/// single call with nothing sensed is below the clock's resolution), as a histogram.
fn cost(k: usize, calls: usize, seed: u64) -> Value {
    const BATCH: usize = 100;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut by: Vec<(&str, hdrhistogram::Histogram<u64>)> =
        vec![("law", hist()), ("filtered", hist()), ("fallback", hist())];
    let x = Vector4::new(0.0, 0.0, 0.3, -0.2);
    for _ in 0..calls / BATCH {
        let s = scene::<2>(&mut rng, k);
        let mut f = Cbf::<2>::new(s.delta, s.radius, s.gain, DT);
        let t0 = Instant::now();
        let mut last = Decision::law(Vector2::zeros());
        for _ in 0..BATCH {
            last = f.filter(
                std::hint::black_box(&s.u),
                &x,
                s.gamma_hat,
                std::hint::black_box(&s.sensed),
            );
        }
        let ns = (t0.elapsed().as_nanos() as u64 / BATCH as u64).max(1);
        let slot = match last.outcome {
            Outcome::Law => 0,
            Outcome::Filtered => 1,
            Outcome::Fallback => 2,
        };
        by[slot].1.record(ns).ok();
    }
    let mut row = serde_json::Map::new();
    for (name, h) in by {
        if !h.is_empty() {
            row.insert(name.into(), summary_of(&h));
        }
    }
    Value::Object(row)
}

/// `bench safety`: the filter's cost with 0, 1 and 8 sensed vehicles, then lockstep of
/// a 32-follower random swarm without and with the filter, `rounds` of each,
/// alternating; prints the figures as JSON and writes them to `out`.
pub fn bench(calls: usize, rounds: usize, seconds: f64, dir: &Path, out: &Path) -> Result<()> {
    let mut costs = serde_json::Map::new();
    for k in [0, 1, wire::MAX_SENSED] {
        costs.insert(format!("sensed_{k}"), cost(k, calls, 7 + k as u64));
    }
    let n = 32;
    let name = format!("bench-safety-{}", std::process::id());
    let mut g = RandomSwarm::new(&name, n, 3, Protocol::Adaptive);
    g.duration = seconds;
    std::fs::create_dir_all(dir)?;
    let plain = g.to_toml();
    let files = [
        ("none", plain.clone()),
        (
            "cbf",
            format!("{plain}\n[safety]\nradius = 0.15\nsensing_radius = 1.5\nfilter = \"cbf\"\n"),
        ),
    ];
    let mut runs: Vec<Value> = Vec::new();
    for r in 0..rounds {
        for (label, text) in &files {
            let graph = dir.join(format!("{name}-{label}.toml"));
            std::fs::write(&graph, text)?;
            let ls = dir.join(format!("ls-{label}-{r}"));
            run_processes(&graph, &ls, false)?;
            let s = summary(&ls)?;
            let filtered: u64 = s["safety_filter"]["filtered_ticks"]
                .as_array()
                .map_or(0, |a| a.iter().filter_map(Value::as_u64).sum());
            runs.push(json!({
                "filter": label, "round": r,
                "lockstep_ticks_per_s": s["ticks_per_second"],
                "filtered_follower_ticks": filtered,
                "separation_min_m": s["separation"]["min_m"],
            }));
        }
    }
    let results = json!({
        "machine": crate::harness::machine(),
        "filter_ns_per_call": costs,
        "lockstep_n32": runs,
        "seconds": seconds,
    });
    let text = serde_json::to_string_pretty(&results)?;
    std::fs::write(out, &text)?;
    println!("{text}");
    Ok(())
}
