//! The paper's control laws as plain functions over nalgebra's statically sized types.
//!
//! `D` is the number of inputs (the spatial dimension), `N` the state dimension (`2 D` for a
//! double integrator, `D` for a single integrator). Nothing here does IO or keeps state;
//! [`crate::Follower`] strings these together in the order of docs/spec.md "Discrete time".
//! The dynamics every process shares (saturation, the formation frame `xbar`, the
//! zero-order-hold step) are `topology::math::dynamics`, where the plant takes them too.

use nalgebra::{SMatrix, SVector};
use topology::OddRatio;

/// Below this norm `B^T P zeta_i` counts as zero in `f_i` / `g_i` (docs/spec.md "The static
/// protocol (undirected followers)"): `B^T P` has fewer rows than columns, so "zeta_i != 0"
/// alone would switch on the full `gamma_i f_i` term on rounding noise of an exact consensus.
pub const F_ZERO_THRESHOLD: f64 = 1e-12;

/// The real odd-ratio power `pow_rho(s) = sign(s) |s|^rho` of eq. 4. With rho a ratio of
/// odd integers this is the real odd root, defined for negative `s` too.
pub fn pow_rho(s: f64, rho: OddRatio) -> f64 {
    if s == 0.0 {
        0.0
    } else {
        s.signum() * s.abs().powf(rho.value())
    }
}

/// Right-hand side of the finite-time observer of the leader's input bound (eq. 4):
/// `gamma_i' = -mu1 pow_rho( sum_j a_ij (gamma_i - gamma_j) )`, where the leader (if a
/// neighbour) contributes its true `gamma`. `neighbour_gammas` are in increasing agent id.
pub fn observer_rhs(
    gamma_i: f64,
    neighbour_gammas: impl IntoIterator<Item = f64>,
    mu1: f64,
    rho: OddRatio,
) -> f64 {
    let mut s = 0.0;
    for g in neighbour_gammas {
        s += gamma_i - g;
    }
    -mu1 * pow_rho(s, rho)
}

/// Consensus error seen by follower i (eq. 5, 15 with eq. 25):
/// `zeta_i = sum_j a_ij (xbar_i - xbar_j)`, the leader's `x_0` taken as it is.
/// `neighbours` are the `xbar_j` in increasing agent id (the order every mode sums in).
pub fn zeta<'a, const N: usize>(
    xbar_i: &SVector<f64, N>,
    neighbours: impl IntoIterator<Item = &'a SVector<f64, N>>,
) -> SVector<f64, N> {
    let mut z = SVector::<f64, N>::zeros();
    for xj in neighbours {
        z += xbar_i - xj;
    }
    z
}

/// `f_i` of eq. 6 (and `g_i` of eq. 17): `w / |w|` for `w = B^T P zeta_i`, zero inside the
/// dead zone [`F_ZERO_THRESHOLD`].
pub fn unit_or_zero<const D: usize>(w: &SVector<f64, D>) -> SVector<f64, D> {
    let n = w.norm();
    if n <= F_ZERO_THRESHOLD {
        SVector::zeros()
    } else {
        w / n
    }
}

/// The switching vector `f_i` of eq. 6 (`g_i` of eq. 17) as flown: the paper's
/// [`unit_or_zero`] when `delta = 0`, else `w / max(|w|, delta)` (`[laws] boundary_layer`,
/// docs/spec.md "Beyond the paper"): continuous, and the linear `w / delta` inside the layer,
/// which trades a steady error of the order of delta for no chatter when sampled.
pub fn switching<const D: usize>(w: &SVector<f64, D>, delta: f64) -> SVector<f64, D> {
    if delta > 0.0 {
        w / w.norm().max(delta)
    } else {
        unit_or_zero(w)
    }
}

/// The static protocol (eq. 5): `u_i = -mu2 B^T P zeta_i - gamma_i f_i`, given
/// `w = B^T P zeta_i` and the boundary layer `delta` of [`switching`]. Unsaturated: the
/// plant applies `sat_Delta`.
pub fn static_law<const D: usize>(
    w: &SVector<f64, D>,
    mu2: f64,
    gamma_i: f64,
    delta: f64,
) -> SVector<f64, D> {
    -(w * mu2) - switching(w, delta) * gamma_i
}

/// The adaptive protocol (eq. 15): `u_i = -B^T P (alpha_i + zeta_i^T P zeta_i) zeta_i - gamma_i g_i`,
/// given `w = B^T P zeta_i`, `zpz = zeta_i^T P zeta_i` and the boundary layer `delta`.
pub fn adaptive_law<const D: usize>(
    w: &SVector<f64, D>,
    alpha_i: f64,
    zpz: f64,
    gamma_i: f64,
    delta: f64,
) -> SVector<f64, D> {
    -(w * (alpha_i + zpz)) - switching(w, delta) * gamma_i
}

/// The adaptive gain's rate (eq. 16): `alpha_i' = zeta_i^T P B B^T P zeta_i = |B^T P zeta_i|^2`,
/// never negative, so `alpha_i` never decreases.
pub fn alpha_rate<const D: usize>(w: &SVector<f64, D>) -> f64 {
    w.norm_squared()
}

/// `B^T P` as a static matrix, from the dynamically sized `P` of the Riccati solver.
/// `B = [0; I]` (double integrator) or `I` (single integrator) picks the last `D` rows of `P`.
pub fn btp_from<const D: usize, const N: usize>(p: &nalgebra::DMatrix<f64>) -> SMatrix<f64, D, N> {
    let first = N - D;
    SMatrix::<f64, D, N>::from_fn(|r, c| p[(first + r, c)])
}

/// `P` as a static matrix.
pub fn p_from<const N: usize>(p: &nalgebra::DMatrix<f64>) -> SMatrix<f64, N, N> {
    SMatrix::<f64, N, N>::from_fn(|r, c| p[(r, c)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use proptest::prelude::*;
    use topology::math::dynamics::{sat, xbar};

    const RHO: OddRatio = OddRatio { num: 5, den: 7 };

    proptest! {
        #[test]
        fn saturated_input_is_within_delta(
            a in -1e3f64..1e3, b in -1e3f64..1e3, alpha in 1e-4f64..10.0,
            gamma in 0.0f64..2.0, delta in 0.1f64..5.0, zpz in 0.0f64..10.0
        ) {
            let w = Vector2::new(a, b);
            for u in [static_law(&w, 2.9, gamma, 0.0), adaptive_law(&w, alpha, zpz, gamma, 0.0)] {
                let s = sat(&u, delta);
                prop_assert!(s.amax() <= delta);
                // saturation never flips a sign and is the identity inside the box
                for k in 0..2 {
                    prop_assert!(s[k] * u[k] >= 0.0);
                    if u[k].abs() <= delta { prop_assert_eq!(s[k], u[k]); }
                }
            }
        }

        #[test]
        fn f_is_unit_or_zero(a in -1e3f64..1e3, b in -1e3f64..1e3, tiny in -1e-13f64..1e-13) {
            let f = unit_or_zero(&Vector2::new(a, b));
            let n = f.norm();
            prop_assert!(n == 0.0 || (n - 1.0).abs() < 1e-12);
            prop_assert_eq!(unit_or_zero(&Vector2::new(tiny, tiny * 0.5)), Vector2::zeros());
        }

        #[test]
        fn alpha_rate_is_never_negative(a in -1e3f64..1e3, b in -1e3f64..1e3) {
            prop_assert!(alpha_rate(&Vector2::new(a, b)) >= 0.0);
        }

        #[test]
        fn pow_rho_is_odd_and_monotone(s in -1e3f64..1e3, t in -1e3f64..1e3) {
            prop_assert!((pow_rho(-s, RHO) + pow_rho(s, RHO)).abs() < 1e-12 * (1.0 + s.abs()));
            if s < t { prop_assert!(pow_rho(s, RHO) <= pow_rho(t, RHO)); }
        }
    }

    #[test]
    fn pow_rho_is_the_real_odd_root() {
        // (-8)^(1/3) would be NaN in floats; the odd root is -2
        let third = OddRatio { num: 1, den: 3 };
        assert!((pow_rho(-8.0, third) + 2.0).abs() < 1e-12);
        assert!((pow_rho(2.0, RHO) - 2f64.powf(5.0 / 7.0)).abs() < 1e-15);
        assert_eq!(pow_rho(0.0, RHO), 0.0);
    }

    #[test]
    fn zeta_with_offsets_is_zero_in_formation() {
        let x0 = nalgebra::Vector4::new(1.0, 2.0, 0.3, -0.1);
        let off1 = Vector2::new(-0.8, 1.0);
        let off2 = Vector2::new(0.8, 1.0);
        // followers exactly at leader + offset with the leader's velocity
        let x1 = nalgebra::Vector4::new(0.2, 3.0, 0.3, -0.1);
        let x2 = nalgebra::Vector4::new(1.8, 3.0, 0.3, -0.1);
        let xb1 = xbar(&x1, &off1);
        let xb2 = xbar(&x2, &off2);
        assert_eq!(zeta(&xb1, [&x0, &xb2]), nalgebra::Vector4::zeros());
        // and the static law then commands nothing (dead zone keeps consensus exact)
        let p = nalgebra::DMatrix::identity(4, 4);
        let btp = btp_from::<2, 4>(&p);
        let w = btp * zeta(&xb2, [&x0, &xb1]);
        assert_eq!(static_law(&w, 3.0, 1.0, 0.0), Vector2::zeros());
        // moved off formation: zeta is the sum of differences
        let x1m = x1 + nalgebra::Vector4::new(0.5, 0.0, 0.0, 0.0);
        let z = zeta(&xbar(&x1m, &off1), [&x0, &xb2]);
        assert_eq!(z, nalgebra::Vector4::new(1.0, 0.0, 0.0, 0.0));
    }

    #[test]
    fn inside_the_boundary_layer_the_law_is_linear() {
        // |w| = 0.05 < delta = 0.2: f = w / delta, by hand [0.15, 0.2] ([0.03, 0.04] / 0.2)
        let w = Vector2::new(0.03, 0.04);
        assert!((switching(&w, 0.2) - Vector2::new(0.15, 0.2)).amax() < 1e-15);
        // static, mu2 = 2, gamma = 1: -(2 w) - f = [-0.21, -0.28]
        let u = static_law(&w, 2.0, 1.0, 0.2);
        assert!((u - Vector2::new(-0.21, -0.28)).amax() < 1e-15, "{u}");
        // adaptive, alpha + zpz = 0.5: -(0.5 w) - f = [-0.165, -0.22]
        let u = adaptive_law(&w, 0.25, 0.25, 1.0, 0.2);
        assert!((u - Vector2::new(-0.165, -0.22)).amax() < 1e-15, "{u}");
        // outside the layer it is the paper's unit vector
        let far = Vector2::new(3.0, 4.0);
        assert_eq!(switching(&far, 0.2), Vector2::new(0.6, 0.8));
        assert_eq!(switching(&far, 0.0), unit_or_zero(&far));
        // and the layer removes the dead zone's jump: f is continuous at 0
        assert_eq!(
            switching(&Vector2::new(1e-13, 0.0), 0.2),
            Vector2::new(5e-13, 0.0)
        );
    }

    #[test]
    fn btp_picks_the_velocity_rows() {
        let p = nalgebra::DMatrix::from_fn(4, 4, |r, c| (10 * r + c) as f64);
        let m = btp_from::<2, 4>(&p);
        assert_eq!(m[(0, 0)], 20.0);
        assert_eq!(m[(1, 3)], 33.0);
        let m = btp_from::<2, 2>(&nalgebra::DMatrix::from_fn(2, 2, |r, c| {
            (10 * r + c) as f64
        }));
        assert_eq!(m[(1, 0)], 10.0);
    }
}
