//! The agents' dynamics (eq. 1, 2, 24, 25) at static sizes: `D` inputs (the spatial
//! dimension) and `N` states (`2 D` for a double integrator, `D` for a single one).

use nalgebra::SVector;

/// Elementwise saturation `sat_bound(s)_k = sign(s_k) min(|s_k|, bound)` (eq. 1, 2): what
/// the plant applies, with each agent's own bound (gamma for the leader, Delta otherwise).
pub fn sat<const D: usize>(s: &SVector<f64, D>, bound: f64) -> SVector<f64, D> {
    s.map(|x| x.clamp(-bound, bound))
}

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

/// The state in the formation frame, `xbar_i = [p_i - p_di; v_i]` (eq. 25). The first `D`
/// state components are the position in both models.
pub fn xbar<const D: usize, const N: usize>(
    x: &SVector<f64, N>,
    offset: &SVector<f64, D>,
) -> SVector<f64, N> {
    let mut xb = *x;
    for k in 0..D {
        xb[k] -= offset[k];
    }
    xb
}

/// A state `tau` seconds on with zero input: what a follower assumes of a leader it lost
/// (the paper is silent on faults; docs/faults.md "When processes crash"). For the double
/// integrator (`N = 2 D`) the position moves on at the last velocity, `p + tau v`; a single
/// integrator stays put. The plant integrates a dead leader with exactly this input, so
/// the prediction is exact and the formation holds about the real leader.
pub fn coast<const D: usize, const N: usize>(x: &SVector<f64, N>, tau: f64) -> SVector<f64, N> {
    let mut out = *x;
    if N == 2 * D {
        for k in 0..D {
            out[k] += tau * x[D + k];
        }
    }
    out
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

        /// Saturation never flips a sign, stays in the box and is the identity inside it.
        #[test]
        fn saturation_clips_into_the_box(a in -1e3f64..1e3, b in -1e3f64..1e3, bound in 0.1f64..5.0) {
            let u = Vector2::new(a, b);
            let s = sat(&u, bound);
            prop_assert!(s.amax() <= bound);
            for k in 0..2 {
                prop_assert!(s[k] * u[k] >= 0.0);
                if u[k].abs() <= bound { prop_assert_eq!(s[k], u[k]); }
            }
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

    #[test]
    fn coasting_moves_a_double_integrator_at_its_velocity_and_leaves_a_single_one() {
        let x = Vector4::new(1.0, -2.0, 0.5, 0.25);
        let c = coast::<2, 4>(&x, 2.0);
        assert_eq!(c, Vector4::new(2.0, -1.5, 0.5, 0.25));
        let y = Vector2::new(3.0, 4.0);
        assert_eq!(coast::<2, 2>(&y, 5.0), y);
    }

    #[test]
    fn the_formation_frame_moves_only_the_position() {
        let x = Vector4::new(1.0, 2.0, 0.3, -0.1);
        assert_eq!(
            xbar(&x, &Vector2::new(0.5, -1.0)),
            Vector4::new(0.5, 3.0, 0.3, -0.1)
        );
        let (p, v) = split_pv::<2, 4>(&x);
        assert_eq!((p, v), (Vector2::new(1.0, 2.0), Vector2::new(0.3, -0.1)));
        assert_eq!(
            split_pv::<2, 2>(&Vector2::new(1.0, 2.0)).1,
            Vector2::zeros()
        );
    }
}
