//! A follower of the swarm: the paper's control laws ([`laws`]), the controller value
//! ([`Follower`]) that runs them tick by tick, and that controller on the wire protocol
//! ([`member::FollowerMember`]). The same controller runs in the in-process reference and
//! in the `agent` process, so the two agree to the last digit.

pub mod laws;
pub mod member;

use nalgebra::{DMatrix, SMatrix, SVector};
use topology::math::dynamics;
use topology::{OddRatio, Protocol, Swarm};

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
    offset: SVector<f64, D>,
    p: SMatrix<f64, N, N>,
    btp: SMatrix<f64, D, N>,
    law: Law,
    mu1: f64,
    rho: OddRatio,
    gamma_hat: f64,
    alpha: f64,
    // rates of tick k, applied by `advance` (step 4 of SPEC.md "Discrete time")
    gamma_rate: f64,
    alpha_rate: f64,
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
            p: laws::p_from(p),
            btp: laws::btp_from(p),
            law,
            mu1: swarm.mu1,
            rho: swarm.rho,
            gamma_hat: spec.gamma0,
            alpha: spec.alpha0,
            gamma_rate: 0.0,
            alpha_rate: 0.0,
        }
    }

    /// `xbar_i` of the follower's own state (eq. 25): what it publishes to its children.
    pub fn xbar(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        dynamics::xbar(x, &self.offset)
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

    /// Step 2 of a tick: `u_i(k)` from the follower's own `x_i(k)` and its neighbours'
    /// tick-k messages (sorted by id), before saturation. Also fixes the rates that
    /// [`Follower::advance`] applies.
    pub fn command(&mut self, x: &SVector<f64, N>, neighbours: &[Neighbour<N>]) -> SVector<f64, D> {
        debug_assert!(neighbours.windows(2).all(|w| w[0].id < w[1].id));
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
                laws::static_law(&w, mu2, self.gamma_hat)
            }
            Law::Adaptive => {
                self.alpha_rate = laws::alpha_rate(&w);
                let zpz = zeta.dot(&(self.p * zeta));
                laws::adaptive_law(&w, self.alpha, zpz, self.gamma_hat)
            }
        }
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
