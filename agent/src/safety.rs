//! The safety filter (`[safety] filter = "cbf"`): a follower's input, before it goes to
//! the plant, is replaced by the closest input within the saturation box that keeps the
//! safety barrier certificate of every pair it senses (Wang, Ames and Egerstedt, "Safety
//! barrier certificates for collisions-free multirobot systems", IEEE T-RO 2017, for
//! double integrators with bounded acceleration). docs/spec.md "The safety filter" derives
//! the rows below.
//!
//! For a sensed vehicle j with `dp = p_j - p_i`, `dv = v_j - v_i` (so `Δp = -dp`, `Δv =
//! -dv`), `d = |Δp|`, `Ds = 2 radius`, and `A` the pair's joint braking:
//!
//! - `h_ij = sqrt(2 A (d - Ds)) + Δp·Δv / d` (eq. 8 of Wang et al.), safe when `>= 0`;
//! - `h_ij' >= -g h_ij^3` becomes, with `b_ij = g h^3 d + |Δv|^2 - (Δp·Δv)^2 / d^2 + A
//!   Δp·Δv / sqrt(2 A (d - Ds))`, the linear row `-Δp·(u_i - u_j) <= b_ij`;
//! - a follower pair splits it, each taking `dp·u_i <= b_ij / 2`, with `A = 2 Delta`
//!   (either can brake at `Delta` along any direction inside its box);
//! - the leader never yields and may accelerate at up to `gamma` in each component: the
//!   follower takes the whole row, robust to that, `dp·u_i <= b_i0 - g0 |Δp|_1`, with
//!   `A = Delta - g0`, where `g0` is the leader's bound as the follower knows it: the
//!   leader's own `gamma` when the leader is its parent (it sends it), else its estimate
//!   `gamma_hat_i` (eq. 4). Nothing global is used. Before the estimate has converged
//!   (in finite time) the row is only as robust as the estimate, and it leaves out the
//!   estimate's rate (`A` moves with it): docs/spec.md "The safety filter" says so.
//!
//! A pair already closer than `Ds` and closing, or at the same point, has no safe input:
//! the fallback. One that is closer and opening gives no row; one neither opening nor
//! closing keeps `b = |Δv|^2`.
//!
//! When the law's input (saturated, as the plant will apply it) keeps every row, it is
//! returned exactly as it came: a run whose vehicles never come near each other is the
//! same run, to the bit, as without the filter. Otherwise the program's target is the
//! law's input plus, for every closing vehicle whose row the law's input breaks, a push
//! of [`RIGHT_HAND`] `Delta` to the right of the line to it (in the x-y plane):
//! followers whose laws pull them straight through each other would otherwise stop nose
//! to nose for good (the symmetric deadlock of such filters). Each keeping right of the
//! other, from its own seat, two pass each other and four turn about their meeting point
//! like cars at a roundabout; the two pushes of a pair are opposite, so they turn the
//! pair without moving its middle.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};
use nalgebra::SVector;
use topology::math::dynamics::{brake, sat};
use topology::{SafetyFilter, Swarm};
use wire::msg::{SensedVehicle, SAFETY_ACTIVE, SAFETY_FALLBACK, SAFETY_FILTERED};

/// What the filter did with one input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Every row held: the law's input, untouched.
    Law,
    /// The program's solution.
    Filtered,
    /// No input keeps every row (or the solver failed): the strongest braking within the
    /// box, along the own velocity ([`topology::math::dynamics::brake`]).
    Fallback,
}

/// The filtered input and what it took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision<const D: usize> {
    /// the input to send
    pub u: SVector<f64, D>,
    /// how it was found
    pub outcome: Outcome,
    /// barrier rows binding at `u` (0 for [`Outcome::Law`] and [`Outcome::Fallback`])
    pub active: u32,
}

impl<const D: usize> Decision<D> {
    /// The law's input, unfiltered.
    pub fn law(u: SVector<f64, D>) -> Self {
        Self {
            u,
            outcome: Outcome::Law,
            active: 0,
        }
    }

    /// [`wire::msg::CommandMsg::safety`]'s bits of this decision.
    pub fn bits(&self) -> u32 {
        let flag = match self.outcome {
            Outcome::Law => 0,
            Outcome::Filtered => SAFETY_FILTERED,
            Outcome::Fallback => SAFETY_FALLBACK,
        };
        flag | self.active.min(SAFETY_ACTIVE)
    }
}

/// One sensed vehicle's constraint on the own input.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Row<const D: usize> {
    /// `a · u <= b`, and whether the pair is closing (`Δp·Δv < 0`)
    Keep(SVector<f64, D>, f64, bool),
    /// closer than `Ds` and moving apart: nothing to keep
    Free,
    /// closer than `Ds` and closing, or no braking left against the leader
    Lost,
}

/// A follower's filter: its box, the keep-out distance and the barrier's gain.
#[derive(Debug, Clone)]
pub struct Cbf<const D: usize> {
    delta: f64,
    ds: f64,
    gain: f64,
    dt: f64,
    rows: Vec<(SVector<f64, D>, f64)>,
    /// per row, whether that pair is closing
    closing: Vec<bool>,
    settings: DefaultSettings<f64>,
}

/// Two filters are the same filter when their constants are (the scratch and the
/// solver's settings are not state).
impl<const D: usize> PartialEq for Cbf<D> {
    fn eq(&self, o: &Self) -> bool {
        (self.delta, self.ds, self.gain, self.dt) == (o.delta, o.ds, o.gain, o.dt)
    }
}

/// The right-hand rule's push, as a fraction of `Delta`. At 0.2 (pushed right of the
/// law's own direction) the four vehicles of graphs/crossing-cbf.toml still lock in a
/// 0.3 m square around their meeting point, each blocked by two neighbours at the
/// keep-out distance; at 0.5 they turn about it and pass (docs/beyond-the-paper.md
/// "Keeping the vehicles apart").
pub const RIGHT_HAND: f64 = 0.5;

/// The solver's duality gap and feasibility tolerance.
const GAP: f64 = 1e-12;

/// A row binds when the input meets it to within this (relative to the row's scale): the
/// solver's own tolerance is 1e-8.
const BINDING: f64 = 1e-6;

impl<const D: usize> Cbf<D> {
    /// The filter of `swarm`'s followers, when its `[safety]` asks for one.
    pub fn of(swarm: &Swarm) -> Option<Self> {
        let s = swarm.safety?;
        (s.filter == SafetyFilter::Cbf)
            .then(|| Self::new(swarm.delta, s.radius, s.barrier_gain, swarm.dt))
    }

    /// A filter for the box `|u_k| <= delta`, keep-out radius `radius` (pairs closer than
    /// `2 radius` are in conflict), gain `gain`; `dt` for the fallback's last tick.
    pub fn new(delta: f64, radius: f64, gain: f64, dt: f64) -> Self {
        // the duality gap bounds |x - x*|^2 of this strongly convex program: Clarabel's
        // default 1e-8 leaves answers 1e-5 off CVXPY's; 1e-12 puts them within 1e-6
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(GAP)
            .tol_gap_rel(GAP)
            .tol_feas(GAP)
            .build()
            .expect("verbose off and tighter tolerances are valid settings");
        Self {
            delta,
            ds: 2.0 * radius,
            gain,
            dt,
            rows: Vec::with_capacity(wire::MAX_SENSED),
            closing: Vec::with_capacity(wire::MAX_SENSED),
            settings,
        }
    }

    /// Row of sensed vehicle `s` (see the module's derivation).
    fn row(&self, s: &SensedVehicle, gamma_hat: f64) -> Row<D> {
        let dp = SVector::<f64, D>::from_fn(|k, _| s.dp[k]);
        let dv = SVector::<f64, D>::from_fn(|k, _| s.dv[k]);
        // own minus other
        let (p, v) = (-dp, -dv);
        let d = p.norm();
        let c = p.dot(&v);
        let leader = s.id == 0;
        let a = if leader {
            self.delta - gamma_hat
        } else {
            2.0 * self.delta
        };
        if a.is_nan() || a <= 0.0 || !d.is_finite() || !c.is_finite() || d == 0.0 {
            return Row::Lost;
        }
        let slack = d - self.ds;
        let b = if slack > 0.0 {
            let root = (2.0 * a * slack).sqrt();
            let h = root + c / d;
            self.gain * h.powi(3) * d + v.norm_squared() - c * c / (d * d) + a * c / root
        } else if c < 0.0 {
            return Row::Lost;
        } else if c > 0.0 {
            return Row::Free;
        } else {
            v.norm_squared()
        };
        let rhs = if leader {
            b - gamma_hat * p.lp_norm(1)
        } else {
            b / 2.0
        };
        Row::Keep(dp, rhs, c < 0.0)
    }

    /// The input to send instead of the law's `u` (unsaturated, as the law made it), for
    /// a follower at state `x` (`[p; v]`, `N = 2 D`) that knows the leader's bound as
    /// `gamma_hat` (see the module) and senses `sensed`.
    pub fn filter<const N: usize>(
        &mut self,
        u: &SVector<f64, D>,
        x: &SVector<f64, N>,
        gamma_hat: f64,
        sensed: &[SensedVehicle],
    ) -> Decision<D> {
        if sensed.is_empty() {
            return Decision::law(*u);
        }
        self.rows.clear();
        self.closing.clear();
        for s in sensed {
            match self.row(s, gamma_hat) {
                Row::Keep(a, b, closing) => {
                    self.rows.push((a, b));
                    self.closing.push(closing);
                }
                Row::Free => {}
                Row::Lost => return self.fallback(x),
            }
        }
        let applied = sat(u, self.delta);
        if self.rows.iter().all(|(a, b)| a.dot(&applied) <= *b) {
            return Decision::law(*u);
        }
        let mut target = *u;
        for ((a, b), &closing) in self.rows.iter().zip(&self.closing) {
            if closing && a.dot(&applied) > *b {
                target += right_of(a) * (RIGHT_HAND * self.delta);
            }
        }
        match self.solve(&target) {
            Some(x) => {
                let active = self
                    .rows
                    .iter()
                    .filter(|(a, b)| a.dot(&x) >= b - BINDING * b.abs().max(1.0))
                    .count() as u32;
                Decision {
                    u: x,
                    outcome: Outcome::Filtered,
                    active,
                }
            }
            None => self.fallback(x),
        }
    }

    /// The rows of the last [`Cbf::filter`] that reached the program (for tests and the
    /// benchmark): `(a, b)` of `a · u <= b`.
    pub fn rows(&self) -> &[(SVector<f64, D>, f64)] {
        &self.rows
    }

    fn fallback<const N: usize>(&self, x: &SVector<f64, N>) -> Decision<D> {
        Decision {
            u: brake::<D, N>(x, self.delta, self.dt),
            outcome: Outcome::Fallback,
            active: 0,
        }
    }

    /// `min |x - u|^2` over the rows and the box, by Clarabel; None unless it is solved.
    fn solve(&self, u: &SVector<f64, D>) -> Option<SVector<f64, D>> {
        let m = self.rows.len() + 2 * D;
        // 1/2 x'Px + q'x with P = 2 I, q = -2 u: |x - u|^2 less a constant
        let p = CscMatrix::new(D, D, (0..=D).collect(), (0..D).collect(), vec![2.0; D]);
        let q: Vec<f64> = u.iter().map(|x| -2.0 * x).collect();
        // A x + s = b, s >= 0: the rows, then x <= Delta, then -x <= Delta; by column
        let mut colptr = Vec::with_capacity(D + 1);
        let mut rowval = Vec::with_capacity(D * (self.rows.len() + 2));
        let mut nzval = Vec::with_capacity(D * (self.rows.len() + 2));
        colptr.push(0);
        for k in 0..D {
            for (r, (a, _)) in self.rows.iter().enumerate() {
                rowval.push(r);
                nzval.push(a[k]);
            }
            rowval.push(self.rows.len() + k);
            nzval.push(1.0);
            rowval.push(self.rows.len() + D + k);
            nzval.push(-1.0);
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(m, D, colptr, rowval, nzval);
        let mut b: Vec<f64> = self.rows.iter().map(|(_, b)| *b).collect();
        b.extend(std::iter::repeat_n(self.delta, 2 * D));
        let cones = [NonnegativeConeT(m)];
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, self.settings.clone()).ok()?;
        solver.solve();
        matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        )
        .then(|| SVector::from_fn(|k, _| solver.solution.x[k]))
        .filter(|x: &SVector<f64, D>| x.iter().all(|c| c.is_finite()))
    }
}

/// The unit vector to the right of `dp` in the x-y plane (`dp` rotated by -90 degrees
/// about z); zero in one dimension or when `dp` is vertical.
fn right_of<const D: usize>(dp: &SVector<f64, D>) -> SVector<f64, D> {
    let mut r = SVector::<f64, D>::zeros();
    if D >= 2 {
        let n = dp[0].hypot(dp[1]);
        if n > 0.0 {
            r[0] = dp[1] / n;
            r[1] = -dp[0] / n;
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector4};

    fn near(id: u32, dp: [f64; 2], dv: [f64; 2]) -> SensedVehicle {
        SensedVehicle {
            id,
            reserved: 0,
            dp: [dp[0], dp[1], 0.0],
            dv: [dv[0], dv[1], 0.0],
        }
    }

    fn cbf() -> Cbf<2> {
        Cbf::new(3.0, 0.15, 1.0, 0.001)
    }

    #[test]
    fn with_nothing_near_or_nothing_closing_the_input_is_the_laws_to_the_bit() {
        let u = Vector2::new(7.25, -0.1 + 0.2);
        let x = Vector4::new(0.0, 0.0, 0.4, 0.0);
        let mut f = cbf();
        assert_eq!(f.filter(&u, &x, 1.0, &[]), Decision::law(u));
        // 1 m away, moving apart: the law's own input, out of the box as it was
        let d = f.filter(&u, &x, 1.0, &[near(2, [1.0, 0.0], [0.5, 0.0])]);
        assert_eq!(d, Decision::law(u));
        assert_eq!(d.bits(), 0);
    }

    #[test]
    fn a_head_on_pair_is_slowed_within_the_box_and_keeps_right() {
        // closing at 1.5 m/s from 0.6 m (h = 0.40 > 0, but the law pushes on at full
        // input): ux <= -2.34 keeps the barrier
        let (u, x) = (Vector2::new(3.0, 0.0), Vector4::new(0.0, 0.0, 0.75, 0.0));
        let other = near(2, [0.6, 0.0], [-1.5, 0.0]);
        let mut f = cbf();
        let d = f.filter(&u, &x, 1.0, &[other]);
        assert_eq!(d.outcome, Outcome::Filtered);
        assert_eq!(d.active, 1);
        let (a, b) = f.rows()[0];
        assert!(a.dot(&d.u) <= b + 1e-7, "{} > {b}", a.dot(&d.u));
        assert!(d.u.amax() <= 3.0 + 1e-7);
        // it brakes (ux < 0 against the other at +x) and keeps right (-y)
        assert!(d.u[0] < 0.0 && d.u[1] < 0.0, "{}", d.u);
        assert_eq!(d.bits(), SAFETY_FILTERED | 1);
        // the other vehicle, from its own seat (the scene turned by 180 degrees), brakes
        // and keeps to its right (+y): the two inputs are each other's negatives
        let mirror = near(1, [-0.6, 0.0], [1.5, 0.0]);
        let x2 = Vector4::new(0.6, 0.0, -0.75, 0.0);
        let d2 = cbf().filter(&(-u), &x2, 1.0, &[mirror]);
        assert!((d2.u + d.u).amax() < 1e-9, "{} vs {}", d2.u, d.u);
    }

    #[test]
    fn overlapping_and_closing_falls_back_to_braking_and_apart_is_free() {
        let x = Vector4::new(0.0, 0.0, 1.0, -0.5);
        let u = Vector2::new(1.0, 1.0);
        let mut f = cbf();
        let d = f.filter(&u, &x, 1.0, &[near(3, [0.2, 0.0], [-0.1, 0.0])]);
        assert_eq!(d.outcome, Outcome::Fallback);
        assert_eq!(d.u, brake::<2, 4>(&x, 3.0, 0.001));
        assert_eq!(d.bits(), SAFETY_FALLBACK);
        // as close, but separating: nothing to keep, the law's input
        let d = f.filter(&u, &x, 1.0, &[near(3, [0.2, 0.0], [0.1, 0.0])]);
        assert_eq!(d, Decision::law(u));
    }

    #[test]
    fn the_leader_is_kept_from_in_full_robust_to_its_input() {
        // the same geometry against a follower and against the leader: the leader's row
        // is tighter (the whole row, less gamma_hat |dp|_1, and less braking)
        let mut f = cbf();
        let x = Vector4::new(0.0, 0.0, 1.0, 0.0);
        let u = Vector2::new(0.0, 0.0);
        f.filter(
            &Vector2::new(3.0, 3.0),
            &x,
            0.5,
            &[near(2, [1.0, 0.2], [-1.0, 0.0])],
        );
        let follower_b = f.rows()[0].1;
        f.filter(
            &Vector2::new(3.0, 3.0),
            &x,
            0.5,
            &[near(0, [1.0, 0.2], [-1.0, 0.0])],
        );
        let leader_b = f.rows()[0].1;
        assert!(leader_b < follower_b, "{leader_b} vs {follower_b}");
        // and by hand: A = Delta - gamma_hat = 2.5, the whole row, less 0.5 * 1.2
        let (p, v) = (Vector2::new(-1.0, -0.2), Vector2::new(1.0, 0.0));
        let (d, c, a): (f64, f64, f64) = (p.norm(), p.dot(&v), 2.5);
        let root = (2.0 * a * (d - 0.3)).sqrt();
        let h = root + c / d;
        let b = h.powi(3) * d + v.norm_squared() - c * c / (d * d) + a * c / root;
        assert!((leader_b - (b - 0.5 * 1.2)).abs() < 1e-12);
        // a gamma_hat at Delta leaves no braking against the leader: the fallback
        let d = f.filter(&u, &x, 3.0, &[near(0, [1.0, 0.2], [-1.0, 0.0])]);
        assert_eq!(d.outcome, Outcome::Fallback);
    }

    #[test]
    fn boxed_in_from_both_sides_has_no_solution_and_falls_back() {
        // two vehicles closing from both sides at 6 m/s, just outside the keep-out
        let x = Vector4::new(0.0, 0.0, 0.0, 0.0);
        let mut f = cbf();
        let d = f.filter(
            &Vector2::new(0.0, 0.0),
            &x,
            1.0,
            &[
                near(2, [0.31, 0.0], [-6.0, 0.0]),
                near(3, [-0.31, 0.0], [6.0, 0.0]),
            ],
        );
        assert_eq!(d.outcome, Outcome::Fallback);
        assert_eq!(d.u, Vector2::zeros());
    }
}
