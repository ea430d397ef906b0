//! The plant: every agent's integrator under its own saturation bound (eq. 1, 2, 24).

use nalgebra::SVector;
use topology::Swarm;

/// The exact zero-order-hold step of one agent with the held, already saturated input `u`.
/// Double integrator (`N = 2 D`): `p += v dt + u dt^2 / 2`, `v += u dt` (exact for a
/// constant acceleration, unlike Euler). Single integrator (`N = D`): `p += u dt`.
pub fn zoh_step<const D: usize, const N: usize>(
    x: &SVector<f64, N>,
    u: &SVector<f64, D>,
    dt: f64,
) -> SVector<f64, N> {
    let mut next = *x;
    if N == 2 * D {
        for k in 0..D {
            next[k] = x[k] + x[D + k] * dt + u[k] * (dt * dt / 2.0);
            next[D + k] = x[D + k] + u[k] * dt;
        }
    } else {
        for k in 0..D {
            next[k] = x[k] + u[k] * dt;
        }
    }
    next
}

/// Position and velocity of a state (velocity zero for a single integrator).
pub fn split_pv<const D: usize, const N: usize>(
    x: &SVector<f64, N>,
) -> (SVector<f64, D>, SVector<f64, D>) {
    let p = SVector::from_fn(|k, _| x[k]);
    let v = if N == 2 * D {
        SVector::from_fn(|k, _| x[D + k])
    } else {
        SVector::zeros()
    };
    (p, v)
}

/// All agents' states (index 0 = leader) and their input bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant<const D: usize, const N: usize> {
    /// `x_i(k)`, index = agent id
    pub x: Vec<SVector<f64, N>>,
    /// saturation bound of each agent: gamma for the leader, Delta for followers
    pub bounds: Vec<f64>,
}

impl<const D: usize, const N: usize> Plant<D, N> {
    /// The plant at the swarm's initial states.
    pub fn from_swarm(swarm: &Swarm) -> Self {
        let x = (0..=swarm.n())
            .map(|i| SVector::from_vec(swarm.initial_state(i)))
            .collect();
        let mut bounds = vec![swarm.delta; swarm.n() + 1];
        bounds[0] = swarm.leader.gamma;
        Self { x, bounds }
    }

    /// `sat(u_i)` with agent i's own bound.
    pub fn saturate(&self, i: usize, u: &SVector<f64, D>) -> SVector<f64, D> {
        agent::laws::sat(u, self.bounds[i])
    }

    /// Step 3 of a tick: applies the saturated inputs and integrates to `x(k + 1)`.
    pub fn step(&mut self, applied: &[SVector<f64, D>], dt: f64) {
        for (x, u) in self.x.iter_mut().zip(applied) {
            *x = zoh_step(x, u, dt);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector4};
    use proptest::prelude::*;

    proptest! {
        /// A constant input held for many steps lands exactly on the closed form
        /// p(t) = p0 + v0 t + a t^2 / 2, v(t) = v0 + a t (to rounding).
        #[test]
        fn zoh_is_exact_for_constant_input(
            p0 in -10.0f64..10.0, v0 in -3.0f64..3.0, a in -3.0f64..3.0, steps in 1usize..2000
        ) {
            let dt = 1e-3;
            let mut x = Vector4::new(p0, -p0, v0, 2.0 * v0);
            let u = Vector2::new(a, -a);
            for _ in 0..steps { x = zoh_step(&x, &u, dt); }
            let t = steps as f64 * dt;
            let p = p0 + v0 * t + a * t * t / 2.0;
            let v = v0 + a * t;
            let tol = 1e-12 * steps as f64 * (1.0 + p.abs());
            prop_assert!((x[0] - p).abs() < tol, "{} vs {}", x[0], p);
            prop_assert!((x[2] - v).abs() < tol);
            prop_assert!((x[1] + p0 - 2.0 * v0 * t + a * t * t / 2.0).abs() < tol);
            prop_assert!((x[3] - 2.0 * v0 + a * t).abs() < tol);
        }
    }

    #[test]
    fn one_zoh_step_is_the_closed_form_exactly() {
        let x = Vector4::new(1.0, 2.0, 0.5, -0.25);
        let u = Vector2::new(0.5, 1.0);
        let n = zoh_step(&x, &u, 0.5);
        // p = 1 + 0.25 + 0.0625, v = 0.5 + 0.25; all exact in binary
        assert_eq!(n, Vector4::new(1.3125, 2.0, 0.75, 0.25));
        // single integrator
        let s = zoh_step(&Vector2::new(1.0, 2.0), &Vector2::new(0.5, -1.0), 0.5);
        assert_eq!(s, Vector2::new(1.25, 1.5));
    }
}
