//! A follower of the swarm: the paper's control laws ([`laws`]), the controller value
//! ([`Follower`]) that runs them tick by tick, and that controller on the wire protocol
//! ([`member::FollowerMember`]). The same controller runs in the in-process reference and
//! in the `agent` process, so the two agree to the last digit.

#![warn(missing_docs)]

pub mod delay;
pub mod laws;
pub mod member;
pub mod safety;

pub use delay::DelayLine;

use nalgebra::{DMatrix, SMatrix, SVector};
use topology::math::dynamics;
use topology::{Laws, OddRatio, Protocol, Swarm};

/// What a follower hears from one neighbour at tick k: its formation-frame state and its
/// estimate of gamma (the leader sends `x_0` and the true `gamma`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour<const N: usize> {
    /// the sender's agent id (0 = leader)
    pub id: usize,
    /// `xbar_j(k)` (`x_0(k)` for the leader)
    pub xbar: SVector<f64, N>,
    /// `gamma_j(k)` (`gamma` for the leader)
    pub gamma: f64,
}

/// The follower's law and its protocol-specific constant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Law {
    /// eq. 5 with this `mu2`.
    Static {
        /// `mu2 >= 1 / (2 lambda_min(L1))`
        mu2: f64,
    },
    /// eq. 15, 16.
    Adaptive,
}

/// A follower's controller: its constants and its internal states `gamma_hat_i` (eq. 4) and
/// `alpha_i` (eq. 16), which no one else sees.
#[derive(Debug, Clone, PartialEq)]
pub struct Follower<const D: usize, const N: usize> {
    /// agent id, 1..=N
    pub id: usize,
    /// `p_di` in force, and its rate and the feedforward (`p_di''`, a single
    /// integrator's `p_di'`) while a `[[formation]]` change moves it
    offset: SVector<f64, D>,
    offset_v: SVector<f64, D>,
    feedforward: SVector<f64, D>,
    /// the file's offset and its changes, which move the frame ([`Follower::frame_at`])
    initial: Vec<f64>,
    changes: Vec<topology::math::formation::OffsetChange>,
    dt: f64,
    p: SMatrix<f64, N, N>,
    btp: SMatrix<f64, D, N>,
    law: Law,
    mu1: f64,
    rho: OddRatio,
    gamma_hat: f64,
    alpha: f64,
    // rates of tick k, applied by `advance` (step 4 of docs/spec.md "Discrete time")
    gamma_rate: f64,
    alpha_rate: f64,
    /// boundary layer and control period (`[laws]`)
    laws: Laws,
    /// the command of the last compute tick, held in between
    held: SVector<f64, D>,
    /// the tick up to which `gamma_hat` and `alpha` have been integrated (None: never)
    valid_until: Option<u64>,
    /// `[safety] filter = "cbf"`: what keeps the input away from the sensed vehicles
    safety: Option<safety::Cbf<D>>,
    /// what the filter did with the held command ([`safety::Decision::bits`])
    safety_bits: u32,
    /// `[live] transition`: a new epoch's offset blends in over this long, s
    transition: Option<f64>,
    /// the leader's `gamma` of the last command, when the leader is a parent
    leader_gamma: Option<f64>,
}

impl<const D: usize, const N: usize> Follower<D, N> {
    /// The controller of follower `id`, taking from the swarm only what that follower may
    /// know: its own offset and initial internal state, the observer constants, `P` (from
    /// epsilon) and, for the static protocol, `mu2` (the one global number eq. 5 needs).
    ///
    /// # Panics
    /// If `id` is not a follower of `swarm` or the sizes `D`, `N` do not match it; callers
    /// check the id first and pick `D`, `N` with [`topology::with_dims!`].
    pub fn from_swarm(swarm: &Swarm, id: usize, p: &DMatrix<f64>) -> Self {
        let spec = swarm
            .follower(id)
            .expect("follower id checked by the caller");
        assert_eq!(p.nrows(), N, "P does not match the state dimension");
        let law = match swarm.protocol {
            Protocol::Static => Law::Static {
                mu2: swarm.mu2_value().unwrap_or(0.0),
            },
            Protocol::Adaptive => Law::Adaptive,
        };
        Self {
            id,
            offset: SVector::from_fn(|k, _| spec.offset[k]),
            offset_v: SVector::zeros(),
            feedforward: SVector::zeros(),
            initial: spec.offset.clone(),
            changes: spec.changes.clone(),
            dt: swarm.dt,
            p: laws::p_from(p),
            btp: laws::btp_from(p),
            law,
            mu1: swarm.mu1,
            rho: swarm.rho,
            gamma_hat: spec.gamma0,
            alpha: spec.alpha0,
            gamma_rate: 0.0,
            alpha_rate: 0.0,
            laws: swarm.laws,
            held: SVector::zeros(),
            valid_until: None,
            safety: safety::Cbf::of(swarm),
            safety_bits: 0,
            transition: swarm.live.transition,
            leader_gamma: None,
        }
    }

    /// What the safety filter did with the command [`Follower::tick`] returned last
    /// ([`wire::msg::CommandMsg::safety`]'s bits; 0 without a filter).
    pub fn safety_bits(&self) -> u32 {
        self.safety_bits
    }

    /// `xbar_i` of the follower's own state (eq. 25), in the frame of the tick last given
    /// to [`Follower::frame_at`]: what it publishes to its children. While the offset
    /// moves, a double integrator's velocity is taken relative to the offset's rate.
    pub fn xbar(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        let mut xb = dynamics::xbar(x, &self.offset);
        if N == 2 * D && !self.changes.is_empty() {
            for k in 0..D {
                xb[D + k] -= self.offset_v[k];
            }
        }
        xb
    }

    /// Moves the formation frame to tick `k`: the offset, its rate and the feedforward of
    /// the follower's `[[formation]]` changes at `t_k` (docs/spec.md "Formation changes").
    /// Every caller of [`Follower::xbar`] and [`Follower::command`] at tick `k` calls it
    /// first (publishing comes before the command); without changes it does nothing, so
    /// the paper's law is computed as before, to the bit.
    pub fn frame_at(&mut self, k: u64) {
        if self.changes.is_empty() {
            return;
        }
        let m = topology::math::formation::motion(
            &self.initial,
            &self.changes,
            topology::tick_time(k, self.dt),
        );
        self.offset = SVector::from_fn(|r, _| m.p[r]);
        self.offset_v = SVector::from_fn(|r, _| m.v[r]);
        // x' = u for a single integrator: its frame moves with p_di'
        let ff = if N == 2 * D { m.a } else { m.v };
        self.feedforward = SVector::from_fn(|r, _| ff[r]);
    }

    /// `gamma_hat_i(k)`, the follower's estimate of the leader's input bound.
    pub fn gamma_hat(&self) -> f64 {
        self.gamma_hat
    }

    /// `alpha_i(k)` for the adaptive protocol, None for the static one.
    pub fn alpha(&self) -> Option<f64> {
        match self.law {
            Law::Adaptive => Some(self.alpha),
            Law::Static { .. } => None,
        }
    }

    /// Puts `gamma_hat_i` and (adaptive protocol) `alpha_i` in place: the plant flying a
    /// lost follower's law (`dead_follower = "law"`) takes the internal states that
    /// follower last reported, since no one else has them. `alpha` is ignored by the
    /// static protocol.
    pub fn set_internal(&mut self, gamma_hat: f64, alpha: Option<f64>) {
        self.gamma_hat = gamma_hat;
        if let (Law::Adaptive, Some(a)) = (self.law, alpha) {
            self.alpha = a;
        }
    }

    /// Replaces `mu2` (a new graph epoch recomputes "auto").
    pub fn set_mu2(&mut self, mu2: f64) {
        if let Law::Static { .. } = self.law {
            self.law = Law::Static { mu2 };
        }
    }

    /// Replaces the formation offset `p_di` (a new graph epoch may change the shape).
    pub fn set_offset(&mut self, offset: SVector<f64, D>) {
        self.offset = offset;
    }

    /// A new graph epoch's offset, in force from tick `tick`: with `[live] transition =
    /// S` the offset blends to it over `S` as a `[[formation]]` change does (its
    /// acceleration fed forward; one edited mid-blend starts when that blend ends), else
    /// it is in force at once ([`Follower::set_offset`]).
    pub fn offset_to(&mut self, offset: SVector<f64, D>, tick: u64) {
        match self.transition {
            Some(s) => {
                topology::math::formation::retarget(
                    &self.initial,
                    &mut self.changes,
                    offset.as_slice(),
                    topology::tick_time(tick, self.dt),
                    s,
                );
            }
            None => self.set_offset(offset),
        }
    }

    /// Step 2 of a tick: `u_i(k)` from the follower's own `x_i(k)` and its neighbours'
    /// tick-k messages (sorted by id), before saturation, plus the feedforward of a moving
    /// offset. Also fixes the rates that [`Follower::advance`] applies.
    pub fn command(&mut self, x: &SVector<f64, N>, neighbours: &[Neighbour<N>]) -> SVector<f64, D> {
        let u = self.law(x, neighbours);
        if self.changes.is_empty() {
            u
        } else {
            u + self.feedforward
        }
    }

    /// The paper's law alone (eq. 5 or 15) in the current frame.
    fn law(&mut self, x: &SVector<f64, N>, neighbours: &[Neighbour<N>]) -> SVector<f64, D> {
        debug_assert!(neighbours.windows(2).all(|w| w[0].id < w[1].id));
        self.leader_gamma = neighbours.first().filter(|n| n.id == 0).map(|n| n.gamma);
        let xb = self.xbar(x);
        let zeta = laws::zeta(&xb, neighbours.iter().map(|n| &n.xbar));
        let w = self.btp * zeta;
        self.gamma_rate = laws::observer_rhs(
            self.gamma_hat,
            neighbours.iter().map(|n| n.gamma),
            self.mu1,
            self.rho,
        );
        match self.law {
            Law::Static { mu2 } => {
                self.alpha_rate = 0.0;
                laws::static_law(&w, mu2, self.gamma_hat, self.laws.boundary_layer)
            }
            Law::Adaptive => {
                self.alpha_rate = laws::alpha_rate(&w);
                let zpz = zeta.dot(&(self.p * zeta));
                laws::adaptive_law(
                    &w,
                    self.alpha,
                    zpz,
                    self.gamma_hat,
                    self.laws.boundary_layer,
                )
            }
        }
    }

    /// `u` through the safety filter, for a follower at `x` that senses `sensed` (and
    /// [`Follower::safety_bits`] set to what it did); `u` itself without a filter.
    pub fn filter(
        &mut self,
        u: &SVector<f64, D>,
        x: &SVector<f64, N>,
        sensed: &[wire::SensedVehicle],
    ) -> SVector<f64, D> {
        match &mut self.safety {
            None => *u,
            Some(f) => {
                // the leader's bound as this follower knows it: the leader's own when
                // it hears the leader, its estimate when not (the larger: the safe side)
                let g0 = self
                    .leader_gamma
                    .map_or(self.gamma_hat, |g| g.max(self.gamma_hat));
                let d = f.filter(u, x, g0, sensed);
                self.safety_bits = d.bits();
                d.u
            }
        }
    }

    /// Whether tick `k` is one at which this follower computes a new command: the first
    /// tick of a control period it has not computed in yet. From tick 0 in lockstep that
    /// is `k mod M = 0` (docs/spec.md "Beyond the paper"); a real-time member that missed that
    /// tick computes at the next one it gets.
    pub fn computes_at(&self, k: u64) -> bool {
        self.valid_until.is_none_or(|v| k >= v)
    }

    /// Steps 2 and 4 of tick `k` under the control period: at a compute tick the command
    /// from `x_i(k)` and the neighbours' messages (already delayed, see [`DelayLine`]),
    /// through the safety filter when there is one (with the vehicles `sensed` at tick
    /// `k`), then one Euler step of `gamma_hat_i` and `alpha_i` to the end of the period
    /// (`M dt` in the regular case, longer over ticks a real-time member missed); at the
    /// other ticks the held command, internal states unchanged. With `control_period =
    /// dt` this is [`Follower::command`] and [`Follower::advance`] of `dt` every tick.
    pub fn tick(
        &mut self,
        k: u64,
        x: &SVector<f64, N>,
        neighbours: &[Neighbour<N>],
        sensed: &[wire::SensedVehicle],
        dt: f64,
    ) -> SVector<f64, D> {
        if !self.computes_at(k) {
            return self.held;
        }
        self.frame_at(k);
        let m = self.laws.control_ticks;
        let end = (k / m + 1) * m;
        let from = self.valid_until.unwrap_or(k).min(k);
        let u = self.command(x, neighbours);
        self.held = self.filter(&u, x, sensed);
        self.advance((end - from) as f64 * dt);
        self.valid_until = Some(end);
        self.held
    }

    /// Step 4 of a tick: one explicit Euler step of `gamma_hat_i` (eq. 4) and `alpha_i`
    /// (eq. 16) with the rates of the last [`Follower::command`].
    pub fn advance(&mut self, dt: f64) {
        self.gamma_hat += dt * self.gamma_rate;
        if let Law::Adaptive = self.law {
            self.alpha += dt * self.alpha_rate;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector4};

    fn swarm(extra: &str) -> Swarm {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let path = root.join("graphs/paper-adaptive.toml");
        let text = std::fs::read_to_string(&path).unwrap() + extra;
        Swarm::parse(&text, &path).unwrap()
    }

    fn leader_at(x: f64) -> Neighbour<4> {
        Neighbour {
            id: 0,
            xbar: Vector4::new(x, 2.5, 0.0, 0.0),
            gamma: 1.0,
        }
    }

    #[test]
    fn a_control_period_of_three_ticks_holds_the_command_and_steps_3_dt() {
        let s = swarm("\n[laws]\ncontrol_period = 0.003\n");
        assert_eq!(s.laws.control_ticks, 3);
        let p = topology::analysis::riccati_p(&s, s.epsilon).unwrap();
        let mut f = Follower::<2, 4>::from_swarm(&s, 1, &p);
        let mut twin = f.clone();
        let x = Vector4::new(-1.8, 3.5, 0.0, -0.3);
        let g0 = f.gamma_hat();
        let mut u = Vec::new();
        for k in 0..7u64 {
            // the leader moves every tick; only ticks 0, 3 and 6 may see it
            u.push(f.tick(k, &x, &[leader_at(-1.0 + 0.1 * k as f64)], &[], 0.001));
            if k == 0 {
                // by hand: gamma_hat' = -mu1 pow_rho(gamma_hat - gamma) over 3 dt
                let rate = -laws::pow_rho(g0 - 1.0, s.rho) * s.mu1;
                assert!((f.gamma_hat() - (g0 + 0.003 * rate)).abs() < 1e-15);
            }
            if k == 1 || k == 2 {
                assert_eq!(u[k as usize], u[0], "held at tick {k}");
            }
        }
        assert_eq!(u[4], u[3]);
        assert_eq!(u[5], u[3]);
        // the compute ticks are the paper's law on that tick's messages, with 3 dt steps
        for k in [0u64, 3, 6] {
            let want = twin.command(&x, &[leader_at(-1.0 + 0.1 * k as f64)]);
            twin.advance(0.003);
            assert_eq!(u[k as usize], want, "tick {k}");
        }
        assert_ne!(u[3], u[0]);
        assert_eq!(f.gamma_hat(), twin.gamma_hat());
        assert_eq!(f.alpha(), twin.alpha());
    }

    #[test]
    fn without_laws_the_tick_is_command_and_advance_every_tick() {
        let s = swarm("");
        let p = topology::analysis::riccati_p(&s, s.epsilon).unwrap();
        let mut f = Follower::<2, 4>::from_swarm(&s, 4, &p);
        let mut twin = f.clone();
        let x = Vector4::new(0.2, 3.5, 0.0, -1.2);
        for k in 0..5u64 {
            let n = [leader_at(-1.0 + 0.01 * k as f64)];
            let want = twin.command(&x, &n);
            twin.advance(0.001);
            assert_eq!(f.tick(k, &x, &n, &[], 0.001), want);
        }
        assert_eq!(f.gamma_hat(), twin.gamma_hat());
        assert_eq!(f.alpha(), twin.alpha());
    }

    /// A follower exactly in the moving formation (its state the leader's plus the
    /// offset's motion) has `zeta_i = 0`, so its command is the feedforward alone: the
    /// offset's acceleration for a double integrator, its rate for a single integrator.
    #[test]
    fn in_the_moving_formation_the_command_is_the_feedforward() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let path = root.join("graphs/formation-swap.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let s = Swarm::parse(&text, &path).unwrap();
        let p = topology::analysis::riccati_p(&s, s.epsilon).unwrap();
        // follower 1 swaps from 30 s over 6 s; a quarter of the way in, it accelerates
        let k = 31_500u64;
        let m = s.followers[0].offset_motion(topology::tick_time(k, s.dt));
        assert!(m.a[0].abs() > 0.01 && m.v[0].abs() > 0.01, "{m:?}");
        let x0 = Vector4::new(1.0, 2.0, 0.3, -0.2);
        let leader = Neighbour {
            id: 0,
            xbar: x0,
            gamma: 1.0,
        };
        let mut f = Follower::<2, 4>::from_swarm(&s, 1, &p);
        f.frame_at(k);
        let x = Vector4::new(
            x0[0] + m.p[0],
            x0[1] + m.p[1],
            x0[2] + m.v[0],
            x0[3] + m.v[1],
        );
        assert!(
            (f.xbar(&x) - x0).amax() < 1e-15,
            "the frame moves with the offset"
        );
        let u = f.command(&x, &[leader]);
        assert!(
            (u - Vector2::new(m.a[0], m.a[1])).amax() < 1e-12,
            "{u} vs {m:?}"
        );
        // before the change the same follower has no feedforward
        f.frame_at(1000);
        let at_rest = s.followers[0].offset_motion(1.0);
        let x = Vector4::new(x0[0] + at_rest.p[0], x0[1] + at_rest.p[1], x0[2], x0[3]);
        assert!(f.command(&x, &[leader]).amax() < 1e-12);
        // a single integrator's feedforward is the offset's rate
        let single = text
            .replace(
                "model = \"double-integrator\"",
                "model = \"single-integrator\"",
            )
            .lines()
            .filter(|l| !l.starts_with("v = "))
            .collect::<Vec<_>>()
            .join("\n");
        let s1 = Swarm::parse(&single, &path).unwrap();
        let p1 = topology::analysis::riccati_p(&s1, s1.epsilon).unwrap();
        let mut f1 = Follower::<2, 2>::from_swarm(&s1, 1, &p1);
        f1.frame_at(k);
        let x0 = Vector2::new(1.0, 2.0);
        let x = Vector2::new(x0[0] + m.p[0], x0[1] + m.p[1]);
        let u = f1.command(
            &x,
            &[Neighbour {
                id: 0,
                xbar: x0,
                gamma: 1.0,
            }],
        );
        assert!(
            (u - Vector2::new(m.v[0], m.v[1])).amax() < 1e-12,
            "{u} vs {m:?}"
        );
    }

    #[test]
    fn a_wide_boundary_layer_gives_the_linear_law() {
        let s = swarm("\n[laws]\nboundary_layer = 1e6\n");
        let p = topology::analysis::riccati_p(&s, s.epsilon).unwrap();
        let mut f = Follower::<2, 4>::from_swarm(&s, 1, &p);
        let x = Vector4::new(-1.8, 3.5, 0.0, -0.3);
        let n = [leader_at(-1.0)];
        let u = f.command(&x, &n);
        // |w| << delta: u = -(alpha + zpz) w - gamma_hat w / delta, by hand from zeta
        let zeta = x - n[0].xbar;
        let pp = laws::p_from::<4>(&p);
        let w: Vector2<f64> = laws::btp_from::<2, 4>(&p) * zeta;
        let want = -(w * (0.01 + zeta.dot(&(pp * zeta)))) - w * (f.gamma_hat() / 1e6);
        assert!((u - want).amax() < 1e-15, "{u} vs {want}");
    }
}
