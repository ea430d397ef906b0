//! A follower law of your own, flown by the swarm's protocol and compared with the paper's.
//!
//! ```text
//! cargo run --release -p swarm-examples --example custom_law -- graphs/paper-adaptive.toml [--duration S] [--kp KP] [--kv KV] [--out DIR]
//! ```
//!
//! What it shows: the protocol (`wire::member::Member`: ticks, parents, epochs, faults) is
//! written once over any [`Controller`], so a new law is one `impl Controller`. Here it is
//! a plain linear consensus law in the formation frame (eq. 25's `xbar_i = x_i - [p_di; 0]`),
//! with no observer of the leader's input and no switching term:
//!
//! `u_i = -kp sum_j (pbar_i - pbar_j) - kv sum_j (vbar_i - vbar_j)` over the in-neighbours `j`
//!
//! The whole swarm flies as threads of this process over the in-memory link (`wire::mem`):
//! the plant (`plant_sim::run`), the leader's own controller and one of these followers
//! per follower of the file, in lockstep. Then the in-process reference (`plant_sim::
//! reference`, the paper's law of the file's protocol) flies the same file. It prints both
//! final formation errors `max_i |e_i|`; both run directories (`summary.json`,
//! `trajectory.csv`) are kept under `--out`. Exits non-zero if a run fails.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use leader::member::LeaderMember;
use topology::{Mode, Swarm};
use wire::mem::Hub;
use wire::member::{Controller, Member, MemberOptions, Tick};
use wire::msg::{CommandMsg, EpochInfo, LeaderEpoch, NeighbourMsg, MAX_INPUT, MAX_STATE};

/// The linear consensus law of follower `id`: what a follower may know (its own offset
/// and gains, its parents' messages), nothing global.
struct LinearConsensus {
    id: usize,
    /// spatial dimension d: the state is `[p; v]` (2 d numbers) or `p` (d numbers)
    dim: usize,
    /// double integrators: the state holds velocity after position
    double: bool,
    /// the formation offset `p_di` in force
    offset: [f64; MAX_INPUT],
    /// what it tells its children of gamma: without an observer (eq. 4) it never learns
    /// more than its `gamma_i(0)`
    gamma: f64,
    kp: f64,
    kv: f64,
}

impl LinearConsensus {
    fn new(swarm: &Swarm, id: usize, kp: f64, kv: f64) -> Self {
        let spec = swarm.follower(id).expect("a follower id");
        let mut offset = [0.0; MAX_INPUT];
        offset[..spec.offset.len()].copy_from_slice(&spec.offset);
        Self {
            id,
            dim: swarm.dim,
            double: swarm.state_dim() == 2 * swarm.dim,
            offset,
            gamma: spec.gamma0,
            kp,
            kv,
        }
    }

    /// `xbar_i = x_i - [p_di; 0]` (eq. 25): the frame in which every follower should sit
    /// on the leader.
    fn xbar(&self, x: &[f64; MAX_STATE]) -> [f64; MAX_STATE] {
        let mut xb = *x;
        for (xr, o) in xb.iter_mut().zip(&self.offset).take(self.dim) {
            *xr -= o;
        }
        xb
    }
}

impl Controller for LinearConsensus {
    fn publish(&mut self, k: u64, x: &[f64; MAX_STATE]) -> NeighbourMsg {
        NeighbourMsg::new(self.id, k, self.xbar(x), self.gamma)
    }

    fn command(&mut self, tick: &Tick<'_>) -> CommandMsg {
        // the parents of tick k (a lost leader held at its last message, used as it is)
        let own = self.xbar(tick.x);
        let d = self.dim;
        let mut u = [0.0; MAX_INPUT];
        for m in tick.parents {
            for (r, ur) in u.iter_mut().enumerate().take(d) {
                *ur -= self.kp * (own[r] - m.xbar[r]);
                if self.double {
                    *ur -= self.kv * (own[d + r] - m.xbar[d + r]);
                }
            }
        }
        // the plant saturates u at Delta; no alpha: this law has no adaptive gain
        CommandMsg::new(self.id, tick.k, u, self.gamma, None)
    }

    fn apply_epoch(&mut self, info: &EpochInfo, _leader: Option<&LeaderEpoch>) {
        // a live edit may change the shape: the new p_di from this tick on
        self.offset = info.offset;
    }
}

/// Flies `swarm` over the in-memory link with [`LinearConsensus`] followers, in lockstep,
/// into the run directory `out`.
fn fly_custom(swarm: &Swarm, kp: f64, kv: f64, out: &Path) -> Result<plant_sim::Summary> {
    let hub = Hub::new(swarm.n());
    let mut members = Vec::new();
    for id in 0..=swarm.n() {
        // the link first, so that the plant finds every member's channels
        let link = hub.member(id);
        let swarm = swarm.clone();
        members.push(std::thread::spawn(move || -> Result<u64> {
            let mut ctl: Box<dyn Controller> = if id == 0 {
                topology::with_dims!(swarm.model, swarm.dim, |D, N| Box::new(
                    LeaderMember::<D, N>::new(&swarm)
                ))
            } else {
                Box::new(LinearConsensus::new(&swarm, id, kp, kv))
            };
            let mut m = Member::new(link, &swarm, id, MemberOptions::default())?;
            Ok(m.run_lockstep(ctl.as_mut())?)
        }));
    }
    let opts = plant_sim::run::RunOptions {
        mode: Mode::Lockstep,
        startup_timeout: Duration::from_secs(10),
        progress: false,
        placement: None,
        pace: None,
        observers: 0,
        remote: None,
    };
    let summary = plant_sim::run::run_plant(swarm, hub.plant(), out, &opts);
    for (id, t) in members.into_iter().enumerate() {
        match t.join() {
            Ok(r) => {
                r.with_context(|| format!("member {id}"))?;
            }
            Err(_) => bail!("member {id} panicked"),
        }
    }
    summary
}

/// `12.345 s`, or `never` for a run that did not get there.
fn when(t: Option<f64>) -> String {
    t.map_or("never".into(), |t| format!("{t:.3} s"))
}

fn main() -> Result<()> {
    let mut graph = PathBuf::from("graphs/paper-adaptive.toml");
    let (mut duration, mut kp, mut kv) = (None, 4.0, 4.0);
    let mut out = std::env::temp_dir().join(format!("custom-law-{}", std::process::id()));
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().with_context(|| format!("{name} needs a value"));
        match a.as_str() {
            "--duration" => duration = Some(value("--duration")?.parse::<f64>()?),
            "--kp" => kp = value("--kp")?.parse()?,
            "--kv" => kv = value("--kv")?.parse()?,
            "--out" => out = value("--out")?.into(),
            s if s.starts_with("--") => bail!("unknown option {s}"),
            s => graph = s.into(),
        }
    }
    let mut swarm = Swarm::load(&graph)?;
    if let Some(d) = duration {
        swarm.duration = d;
    }
    println!(
        "{}: {} protocol, {} followers, {} s",
        swarm.name,
        swarm.protocol,
        swarm.n(),
        swarm.duration
    );

    let custom = fly_custom(&swarm, kp, kv, &out.join("custom"))?;
    println!(
        "custom law (linear consensus, kp = {kp}, kv = {kv}, in-memory link): final max error {:e}, below 0.1 from {}",
        custom.final_max_error,
        when(custom.settled_0_1_at)
    );
    let paper = plant_sim::run_in_process(&swarm, &out.join("reference"))?;
    println!(
        "paper's law ({} protocol, in-process reference): final max error {:e}, below 0.1 from {}",
        swarm.protocol,
        paper.final_max_error,
        when(paper.settled_0_1_at)
    );
    println!("run directories: {}", out.display());
    if !custom.complete || !paper.complete {
        bail!("a run stopped before its last tick");
    }
    Ok(())
}
