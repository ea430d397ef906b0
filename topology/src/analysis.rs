//! What `topology check` reports about a swarm: `P(epsilon)`, the graph's spectrum, and
//! whether epsilon is small enough for the file's initial states (the semi-global sense of
//! Theorems 1 and 2: the feedback part must leave room under `Delta` for `gamma_i f_i`).

use nalgebra::{DMatrix, DVector};

use crate::graph_file::{Model, Protocol, Swarm};
use crate::math::riccati::{self, RiccatiError};

/// `(A, B)` of one agent of this swarm's model.
pub fn plant_matrices(model: Model, dim: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    match model.law() {
        Model::DoubleIntegrator | Model::Quadrotor => riccati::double_integrator(dim),
        Model::SingleIntegrator => riccati::single_integrator(dim),
    }
}

/// `P(epsilon)` of eq. 3 for the swarm's model.
pub fn riccati_p(swarm: &Swarm, epsilon: f64) -> Result<DMatrix<f64>, RiccatiError> {
    let (a, b) = plant_matrices(swarm.model, swarm.dim);
    riccati::solve_low_gain_are(&a, &b, epsilon)
}

/// Formation-frame state `xbar_i = [p_i - p_di; v_i]` (eq. 25) of every follower at t = 0,
/// minus the leader's state: the tracking errors `x~_i(0)` stacked by follower.
fn initial_errors(swarm: &Swarm) -> Vec<DVector<f64>> {
    let x0 = DVector::from_vec(swarm.initial_state(0));
    swarm
        .followers
        .iter()
        .map(|f| {
            let mut x = DVector::from_vec(swarm.initial_state(f.id));
            for k in 0..swarm.dim {
                x[k] -= f.offset[k];
            }
            x - &x0
        })
        .collect()
}

/// The largest input component any follower's feedback part asks for at t = 0 under
/// `P(epsilon)`: static `|mu2 B'P zeta_i|_inf`, adaptive `|B'P (alpha_i + zeta_i'P zeta_i) zeta_i|_inf`.
/// `zeta = (L1 kron I) x~` here is the global form of the local sum each agent computes.
pub fn initial_feedback(swarm: &Swarm, epsilon: f64) -> Result<f64, RiccatiError> {
    let p = riccati_p(swarm, epsilon)?;
    let (_, b) = plant_matrices(swarm.model, swarm.dim);
    let btp = b.transpose() * &p;
    let l1 = swarm.graph.l1();
    let xt = initial_errors(swarm);
    let n = swarm.n();
    let mu2 = swarm.mu2_value().unwrap_or(0.0);
    let mut worst: f64 = 0.0;
    for i in 0..n {
        let mut zeta = DVector::zeros(swarm.state_dim());
        for (j, x) in xt.iter().enumerate() {
            zeta += x * l1[(i, j)];
        }
        let fb = match swarm.protocol {
            Protocol::Static => &btp * &zeta * mu2,
            Protocol::Adaptive => {
                let alpha = swarm.followers[i].alpha0;
                let w = alpha + (zeta.transpose() * &p * &zeta)[(0, 0)];
                &btp * &zeta * w
            }
        };
        worst = worst.max(fb.amax());
    }
    Ok(worst)
}

/// The largest epsilon in (0, 1] whose initial feedback fits under `Delta - gamma`, found
/// by bisection on log(epsilon) (the feedback grows with epsilon as P does).
/// None when even epsilon = 1e-12 does not fit (the initial states are too far apart).
pub fn largest_admissible_epsilon(swarm: &Swarm) -> Result<Option<f64>, RiccatiError> {
    let room = swarm.delta - swarm.leader.gamma;
    let fits = |e: f64| initial_feedback(swarm, e).map(|f| f <= room);
    if fits(1.0)? {
        return Ok(Some(1.0));
    }
    let (mut lo, mut hi) = (-12.0f64, 0.0f64);
    if !fits(10f64.powf(lo))? {
        return Ok(None);
    }
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if fits(10f64.powf(mid))? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(Some(10f64.powf(lo)))
}

/// CPU time one process spends per tick, s: its wake-ups and bookkeeping, from the
/// benchmark machine (BENCHMARKS.md, "Where the time goes": a 66-process swarm on one
/// core spent about 24 us a process per lockstep tick, 14 of them on messages).
const PROCESS_TICK_S: f64 = 20e-6;
/// CPU time per neighbour message and tick, s (BENCHMARKS.md: iceoryx2's floor hop is
/// 0.6 us, about twice that with the caches shared by a hundred processes).
const MESSAGE_S: f64 = 1e-6;
/// Above this share of the cores a real-time swarm starts missing ticks (measured: at 87 %
/// by this estimate, 64 followers at 1 kHz missed 1.4-3.3 % of agent-ticks).
pub const REALTIME_LOAD_WARN: f64 = 0.8;

/// The share of `cores` that flying `swarm` in real time at its `dt` needs, from the
/// per-process and per-message costs measured on the benchmark machine: above 1 the
/// processes cannot keep up and ticks are missed. An estimate, for a warning, not a
/// promise.
pub fn realtime_load(swarm: &Swarm, cores: usize) -> f64 {
    let processes = (swarm.n() + 2) as f64;
    let messages = swarm.graph.edges().len() as f64;
    (processes * PROCESS_TICK_S + messages * MESSAGE_S) / (swarm.dt * cores.max(1) as f64)
}

/// CPUs online.
pub fn online_cpus() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
