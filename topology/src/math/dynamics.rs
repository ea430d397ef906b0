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

/// The input that brakes a vehicle the swarm lost (`[faults] dead_follower = "brake"`):
/// for the double integrator (`N = 2 D`) the largest deceleration inside the box
/// `[-bound, bound]^D` along the velocity, `u = -bound v / |v|_inf`, until one tick of it
/// would stop the vehicle; on that last tick exactly the input that brings `v` to 0 with
/// [`zoh_step`] (`u = -v / dt`); at rest 0, which holds the position exactly. From a
/// velocity `v` that takes `ceil(|v|_inf / (bound dt))` ticks (one or two more when the
/// last tick's `-v / dt` cannot land on 0 in floating point and leaves a residue of the
/// same sign), the path is a straight line, no component ever reverses, and every
/// component stays within the bound. A single integrator (`N = D`) stops at once: 0.
/// A pure function of the state: the plant applies it to a dead follower's own state at
/// every tick.
pub fn brake<const D: usize, const N: usize>(
    x: &SVector<f64, N>,
    bound: f64,
    dt: f64,
) -> SVector<f64, D> {
    let mut u = SVector::<f64, D>::zeros();
    if N != 2 * D {
        return u;
    }
    let v = SVector::<f64, D>::from_fn(|k, _| x[D + k]);
    let vmax = v.amax();
    if vmax == 0.0 || !vmax.is_finite() || bound <= 0.0 || dt <= 0.0 {
        return u;
    }
    let last = vmax <= bound * dt;
    for k in 0..D {
        if v[k] == 0.0 {
            continue;
        }
        // |v_k / vmax| <= 1 exactly, so the product never exceeds the bound
        let full = -(v[k] / vmax) * bound;
        let after = v[k] + full * dt;
        u[k] = if last || after == 0.0 || after.signum() != v[k].signum() {
            stop(v[k], bound, dt)
        } else {
            full
        };
    }
    u
}

/// The input within `[-bound, bound]` that brings the velocity component `v` (nonzero) to
/// exactly 0 in one [`zoh_step`] (`v + u dt`, as that step computes it), or, when no
/// input near `-v / dt` does in floating point, the one that leaves the smallest residue
/// of `v`'s sign (never a reversal; the next tick stops that).
fn stop(v: f64, bound: f64, dt: f64) -> f64 {
    let first = (-v / dt).clamp(-bound, bound);
    // -v / dt is within an ulp or two of an input that lands on 0 when there is one
    let mut candidates = [first; 9];
    let (mut up, mut down) = (first, first);
    for pair in candidates[1..].chunks_mut(2) {
        up = up.next_up();
        down = down.next_down();
        pair[0] = up;
        pair[1] = down;
    }
    let mut best: Option<(f64, f64)> = None;
    for u in candidates {
        if u.abs() > bound {
            continue;
        }
        let after = v + u * dt;
        if after == 0.0 {
            return u;
        }
        if after.signum() == v.signum() && best.is_none_or(|(_, r)| after.abs() < r) {
            best = Some((u, after.abs()));
        }
    }
    // not seen: four ulps towards 0 from -v / dt leave v's sign; 0 keeps v, never reverses
    best.map_or(0.0, |(u, _)| u)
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

    /// Brakes the double integrator `x` with [`brake`] until it is at rest, checking every
    /// tick (the input within the bound, no velocity component reversed); then 100 ticks
    /// more, at rest with zero input and the position unchanged to the bit. Returns the
    /// ticks to rest and the state at rest.
    fn brake_to_rest<const D: usize, const N: usize>(
        x0: SVector<f64, N>,
        bound: f64,
        dt: f64,
    ) -> Result<(u64, SVector<f64, N>), TestCaseError> {
        let mut x = x0;
        let mut ticks = 0u64;
        let v0max = split_pv::<D, N>(&x0).1.amax();
        let limit = (v0max / (bound * dt)).ceil() as u64 + 10;
        while split_pv::<D, N>(&x).1 != SVector::<f64, D>::zeros() {
            prop_assert!(ticks < limit, "not at rest after {ticks} ticks: {x:?}");
            let u = brake::<D, N>(&x, bound, dt);
            prop_assert!(u.amax() <= bound, "input {u:?} beyond {bound}");
            let next = zoh_step(&x, &u, dt);
            for k in 0..D {
                let (v, w) = (x[D + k], next[D + k]);
                prop_assert!(v * w >= 0.0 && w.abs() <= v.abs(), "v_{k} {v} -> {w}");
            }
            x = next;
            ticks += 1;
        }
        let rest = x;
        for _ in 0..100 {
            let u = brake::<D, N>(&x, bound, dt);
            prop_assert_eq!(u, SVector::<f64, D>::zeros());
            x = zoh_step(&x, &u, dt);
        }
        prop_assert_eq!(x, rest);
        Ok((ticks, rest))
    }

    proptest! {
        /// From any velocity the brake stops the double integrator in
        /// ceil(|v|_inf / (bound dt)) ticks (to rounding of that ratio, and two more at
        /// most for a last -v / dt that cannot land on 0 in floating point), inside the bound, without reversing, on a
        /// straight line to where constant deceleration at the bound stops it; then it holds.
        #[test]
        fn the_brake_stops_a_double_integrator_and_holds_it(
            p in prop::array::uniform3(-10.0f64..10.0),
            v in prop::array::uniform3(-10.0f64..10.0),
            zero in 0usize..4,
            bound in 0.1f64..5.0,
            dt in prop::sample::select(vec![1e-4, 1e-3, 2e-3, 0.01, 0.05]),
        ) {
            let mut x = nalgebra::Vector6::new(p[0], p[1], p[2], v[0], v[1], v[2]);
            if zero < 3 {
                x[3 + zero] = 0.0; // a component already at rest stays there
            }
            let vmax = split_pv::<3, 6>(&x).1.amax();
            let (ticks, rest) = brake_to_rest::<3, 6>(x, bound, dt)?;
            let expect = (vmax / (bound * dt)).ceil() as u64;
            prop_assert!(ticks + 1 >= expect && ticks <= expect + 2, "{ticks} ticks, expected {expect}");
            for k in 0..3 {
                // along the velocity: every component brakes for the same time, at
                // bound |v_k| / |v|_inf, so it goes v_k |v|_inf / (2 bound) (to a tick)
                let went = rest[k] - x[k];
                let want = x[3 + k] * vmax / (2.0 * bound);
                prop_assert!(
                    (went - want).abs() <= x[3 + k].abs() * dt + 1e-9,
                    "component {k} went {went}, expected {want}"
                );
            }
        }
    }

    #[test]
    fn the_brake_takes_the_expected_ticks_and_leaves_a_single_integrator_at_once() {
        // 2 m/s at 3 m/s^2 and 1 ms: 666 full ticks and a last one of 2 mm/s
        let x = Vector4::new(1.0, -1.0, 2.0, -1.0);
        let (ticks, rest) = brake_to_rest::<2, 4>(x, 3.0, 1e-3).unwrap();
        assert!((667..=669).contains(&ticks), "{ticks}");
        // the first tick is the bound along the velocity
        assert_eq!(brake::<2, 4>(&x, 3.0, 1e-3), Vector2::new(-3.0, 1.5));
        assert!((rest[0] - (1.0 + 4.0 / 6.0)).abs() < 2e-3, "{rest:?}");
        // at rest: nothing; a single integrator: nothing, it stops at once
        assert_eq!(
            brake::<2, 4>(&Vector4::new(1.0, 2.0, 0.0, 0.0), 3.0, 1e-3),
            Vector2::zeros()
        );
        assert_eq!(
            brake::<2, 2>(&Vector2::new(1.0, 2.0), 3.0, 1e-3),
            Vector2::zeros()
        );
        // the last tick lands on 0 exactly from a velocity of less than a tick's braking
        let slow = Vector4::new(0.0, 0.0, 1e-3, -2.5e-4);
        let u = brake::<2, 4>(&slow, 3.0, 1e-3);
        assert_eq!(
            split_pv::<2, 4>(&zoh_step(&slow, &u, 1e-3)).1,
            Vector2::zeros()
        );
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
