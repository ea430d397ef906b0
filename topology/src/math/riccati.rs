//! The low-gain algebraic Riccati equation of the paper (eq. 3):
//!
//! `A^T P + P A - P B B^T P = -eps * I_n`, `eps in (0, 1]`.
//!
//! Method: the matrix sign function of the Hamiltonian (Roberts 1971, with determinant
//! scaling as in Byers 1987) gives the stable invariant subspace `[I; P]` directly, without
//! an ordered Schur form (which nalgebra lacks). It needs no stabilising initial gain, which
//! a general solver cannot assume it has. Its answer is then polished by Newton-Kleinman
//! steps (Kleinman 1968), each a small Lyapunov equation solved by Kronecker vectorisation;
//! the sign function lands well inside Newton's quadratic basin, so two or three steps
//! bring the residual to rounding level even for `eps = 1e-6`, where `P` is tiny and a
//! plain sign-function answer alone loses relative accuracy. The sizes here (n <= 6) make
//! the O(n^6) Kronecker solve cheaper than any iterative Lyapunov method.
//!
//! Stabilisability is checked first with the PBH test, so an impossible pair gets a clear
//! error instead of a meaningless matrix.

use nalgebra::{DMatrix, DVector};
use num_complex::Complex64;
use thiserror::Error;

/// Why no low-gain `P` exists or could be found.
#[derive(Debug, Error, PartialEq)]
pub enum RiccatiError {
    /// `eps` outside `(0, 1]` (or not finite): the paper's Lemma 1 covers only that range.
    #[error(
        "epsilon = {0} is outside (0, 1]: the low-gain ARE (eq. 3) is defined for eps in (0, 1]"
    )]
    EpsilonOutOfRange(f64),
    /// `A` is not square or `B` does not have as many rows as `A`.
    #[error("A is {a_rows}x{a_cols} and B is {b_rows}x{b_cols}: A must be square and B must have as many rows as A")]
    Shape {
        /// rows of A
        a_rows: usize,
        /// columns of A
        a_cols: usize,
        /// rows of B
        b_rows: usize,
        /// columns of B
        b_cols: usize,
    },
    /// A mode of `A` with non-negative real part that `B` cannot reach: no feedback can
    /// stabilise it, so no positive-definite stabilising `P` exists (Assumption 1 fails).
    #[error("(A, B) is not stabilisable: the mode at {re:+.6}{im:+.6}i is not reachable from B (PBH test); no feedback can stabilise it")]
    NotStabilisable {
        /// real part of the offending eigenvalue
        re: f64,
        /// imaginary part of the offending eigenvalue
        im: f64,
    },
    /// The numerical method did not converge (should not happen for a stabilisable pair;
    /// reported rather than returning a wrong matrix).
    #[error("the Riccati solver did not converge: {0}")]
    NoConvergence(String),
}

/// Solves the low-gain ARE (eq. 3) for any small stabilisable `(A, B)`.
///
/// Returns the unique symmetric positive-definite stabilising solution `P(eps)`.
pub fn solve_low_gain_are(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    eps: f64,
) -> Result<DMatrix<f64>, RiccatiError> {
    if !(eps.is_finite() && eps > 0.0 && eps <= 1.0) {
        return Err(RiccatiError::EpsilonOutOfRange(eps));
    }
    let q = DMatrix::<f64>::identity(a.nrows(), a.nrows()) * eps;
    solve_care(a, b, &q)
}

/// Solves `A^T P + P A - P B B^T P + Q = 0` for symmetric positive-definite `Q`.
///
/// The general form behind [`solve_low_gain_are`]; public so that other weightings can be
/// analysed with the same checked solver.
pub fn solve_care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    let n = a.nrows();
    if a.ncols() != n || b.nrows() != n || q.nrows() != n || q.ncols() != n {
        return Err(RiccatiError::Shape {
            a_rows: a.nrows(),
            a_cols: a.ncols(),
            b_rows: b.nrows(),
            b_cols: b.ncols(),
        });
    }
    check_stabilisable(a, b)?;
    let g = b * b.transpose();
    let mut p = sign_function_solution(a, &g, q)?;
    // Newton-Kleinman polish: P_{k+1} solves (A - G P_k)^T X + X (A - G P_k) = -(Q + P_k G P_k).
    let scale = p.norm().max(f64::MIN_POSITIVE);
    for _ in 0..30 {
        let ac = a - &g * &p;
        let rhs = -(q + &p * &g * &p);
        let next = solve_lyapunov(&ac, &rhs)
            .ok_or_else(|| RiccatiError::NoConvergence("singular Lyapunov operator".into()))?;
        let next = (&next + next.transpose()) * 0.5;
        let step = (&next - &p).norm();
        p = next;
        if step <= 1e-15 * scale {
            break;
        }
    }
    let res = residual(a, b, q, &p);
    if res.is_nan() || res > 1e-9 * p.norm() {
        return Err(RiccatiError::NoConvergence(format!(
            "residual {res:e} against |P| = {:e}",
            p.norm()
        )));
    }
    if p.clone().cholesky().is_none() {
        return Err(RiccatiError::NoConvergence(
            "the solution is not positive definite".into(),
        ));
    }
    let closed_loop = a - &g * &p;
    let worst = eigenvalues(&closed_loop)?
        .iter()
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max);
    if worst >= 0.0 {
        return Err(RiccatiError::NoConvergence(format!(
            "A - B B^T P has an eigenvalue with real part {worst:e} >= 0"
        )));
    }
    Ok(p)
}

/// Frobenius norm of `A^T P + P A - P B B^T P + Q`: the check every answer must pass.
pub fn residual(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, p: &DMatrix<f64>) -> f64 {
    (a.transpose() * p + p * a - p * b * b.transpose() * p + q).norm()
}

/// Eigenvalues through a bounded Schur iteration (nalgebra's unbounded one can spin on
/// degenerate inputs such as the zero matrix of a single integrator).
pub fn eigenvalues(m: &DMatrix<f64>) -> Result<Vec<Complex64>, RiccatiError> {
    if m.iter().all(|&x| x == 0.0) {
        return Ok(vec![Complex64::new(0.0, 0.0); m.nrows()]);
    }
    let schur = nalgebra::Schur::try_new(m.clone(), 1e-15, 100_000).ok_or_else(|| {
        RiccatiError::NoConvergence("the eigenvalue iteration did not converge".into())
    })?;
    Ok(schur.complex_eigenvalues().iter().copied().collect())
}

/// PBH test restricted to the closed right half plane: every eigenvalue `l` of `A` with
/// `Re l >= 0` must leave `[A - l I, B]` with full row rank.
fn check_stabilisable(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<(), RiccatiError> {
    let n = a.nrows();
    let scale = a.norm().max(b.norm()).max(1.0);
    for l in eigenvalues(a)?.iter() {
        if l.re < -1e-9 * scale {
            continue;
        }
        let mut m = DMatrix::<Complex64>::zeros(n, n + b.ncols());
        for r in 0..n {
            for c in 0..n {
                m[(r, c)] = Complex64::new(a[(r, c)], 0.0) - if r == c { *l } else { 0.0.into() };
            }
            for c in 0..b.ncols() {
                m[(r, n + c)] = Complex64::new(b[(r, c)], 0.0);
            }
        }
        let sv = m.svd(false, false).singular_values;
        let smallest = sv.iter().cloned().fold(f64::INFINITY, f64::min);
        if sv.len() < n || smallest <= 1e-10 * scale {
            return Err(RiccatiError::NotStabilisable { re: l.re, im: l.im });
        }
    }
    Ok(())
}

/// Stable invariant subspace of the Hamiltonian `[[A, -G], [-Q, -A^T]]` via its matrix sign.
fn sign_function_solution(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    q: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    let n = a.nrows();
    let mut z = DMatrix::<f64>::zeros(2 * n, 2 * n);
    z.view_mut((0, 0), (n, n)).copy_from(a);
    z.view_mut((0, n), (n, n)).copy_from(&(-g));
    z.view_mut((n, 0), (n, n)).copy_from(&(-q));
    z.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    let mut converged = false;
    for _ in 0..100 {
        let lu = z.clone().lu();
        let det = lu.determinant();
        let inv = lu.try_inverse().ok_or_else(|| {
            RiccatiError::NoConvergence(
                "the Hamiltonian has an eigenvalue on the imaginary axis".into(),
            )
        })?;
        let c = if det.is_finite() && det != 0.0 {
            det.abs().powf(-1.0 / (2.0 * n as f64))
        } else {
            1.0
        };
        let next = (&z * c + inv / c) * 0.5;
        let change = (&next - &z).norm();
        let size = next.norm();
        z = next;
        if change <= 1e-13 * size {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(RiccatiError::NoConvergence(
            "the Hamiltonian sign iteration did not settle".into(),
        ));
    }
    let eye = DMatrix::<f64>::identity(n, n);
    let mut lhs = DMatrix::<f64>::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&z.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(z.view((n, n), (n, n)) + &eye));
    let mut rhs = DMatrix::<f64>::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(z.view((0, 0), (n, n)) + &eye)));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-z.view((n, 0), (n, n))));
    let p = lhs
        .svd(true, true)
        .solve(&rhs, 1e-14)
        .map_err(|e| RiccatiError::NoConvergence(e.to_string()))?;
    Ok((&p + p.transpose()) * 0.5)
}

/// Solves `Ac^T X + X Ac = R` by vectorisation: `(I kron Ac^T + Ac^T kron I) vec X = vec R`.
fn solve_lyapunov(ac: &DMatrix<f64>, r: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = ac.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let act = ac.transpose();
    let k = eye.kronecker(&act) + act.kronecker(&eye);
    let v = DVector::from_column_slice(r.as_slice());
    let x = k.lu().solve(&v)?;
    Some(DMatrix::from_column_slice(n, n, x.as_slice()))
}

/// `(A, B)` of a double integrator in `d` dimensions, `x = [p; v]`, `u = a` (eq. 24).
pub fn double_integrator(d: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut a = DMatrix::zeros(2 * d, 2 * d);
    let mut b = DMatrix::zeros(2 * d, d);
    for k in 0..d {
        a[(k, d + k)] = 1.0;
        b[(d + k, k)] = 1.0;
    }
    (a, b)
}

/// `(A, B)` of a single integrator in `d` dimensions, `x = p`, `u = v`.
pub fn single_integrator(d: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    (DMatrix::zeros(d, d), DMatrix::identity(d, d))
}

/// Closed form of `P(eps)` for one axis of a double integrator (docs/spec.md "The low-gain
/// Riccati equation"), as `(p11, p12, p22)`: the independent check of the general solver.
pub fn double_integrator_closed_form(eps: f64) -> (f64, f64, f64) {
    let p12 = eps.sqrt();
    let p22 = (eps + 2.0 * eps.sqrt()).sqrt();
    (p12 * p22, p12, p22)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(a: &DMatrix<f64>, b: &DMatrix<f64>, eps: f64) -> DMatrix<f64> {
        let p = solve_low_gain_are(a, b, eps).unwrap();
        let q = DMatrix::identity(a.nrows(), a.nrows()) * eps;
        let r = residual(a, b, &q, &p);
        assert!(
            r < 1e-9 * p.norm(),
            "eps {eps}: residual {r:e}, |P| {:e}",
            p.norm()
        );
        assert!(p.clone().cholesky().is_some(), "P not positive definite");
        p
    }

    #[test]
    fn double_integrator_matches_closed_form_over_eps_range() {
        for d in [1, 2, 3] {
            let (a, b) = double_integrator(d);
            for e in -6..=0 {
                for m in [1.0, 3.0] {
                    let eps = (m * 10f64.powi(e)).min(1.0);
                    let p = check(&a, &b, eps);
                    let (p11, p12, p22) = double_integrator_closed_form(eps);
                    for k in 0..d {
                        let rel = |x: f64, y: f64| ((x - y) / y).abs();
                        assert!(rel(p[(k, k)], p11) < 1e-9, "p11 eps {eps}");
                        assert!(rel(p[(k, d + k)], p12) < 1e-9, "p12 eps {eps}");
                        assert!(rel(p[(d + k, k)], p12) < 1e-9, "p21 eps {eps}");
                        assert!(rel(p[(d + k, d + k)], p22) < 1e-9, "p22 eps {eps}");
                    }
                    // cross-axis terms are zero: axes decouple
                    for r in 0..2 * d {
                        for c in 0..2 * d {
                            if r % d != c % d {
                                assert!(p[(r, c)].abs() < 1e-12 * p.norm());
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn paper_printed_matrices_to_four_digits() {
        let (a, b) = double_integrator(1);
        let p = check(&a, &b, 0.001);
        assert_eq!(format!("{:.4}", p[(0, 0)]), "0.0080");
        assert_eq!(format!("{:.4}", p[(0, 1)]), "0.0316");
        assert_eq!(format!("{:.4}", p[(1, 1)]), "0.2535");
        let p = check(&a, &b, 0.01);
        assert_eq!(format!("{:.4}", p[(0, 0)]), "0.0458");
        assert_eq!(format!("{:.4}", p[(0, 1)]), "0.1000");
        assert_eq!(format!("{:.4}", p[(1, 1)]), "0.4583");
    }

    #[test]
    fn single_integrator_is_sqrt_eps() {
        for d in [2, 3] {
            let (a, b) = single_integrator(d);
            for eps in [1e-6, 1e-3, 0.5, 1.0] {
                let p = check(&a, &b, eps);
                let expect = DMatrix::<f64>::identity(d, d) * eps.sqrt();
                assert!((&p - expect).norm() < 1e-12);
            }
        }
    }

    #[test]
    fn stabilisable_pair_that_is_not_an_integrator() {
        // An unstable, coupled pair with a stable uncontrollable mode (stabilisable, not
        // controllable): x1' = x1 + x2 + u, x2' = -2 x2, x3' = x3 + u2 ...
        let a = DMatrix::from_row_slice(3, 3, &[1.0, 1.0, 0.0, 0.0, -2.0, 0.0, 0.5, 0.0, 0.3]);
        let b = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        for eps in [1e-6, 1e-3, 1.0] {
            check(&a, &b, eps);
        }
        // an oscillator driven through one input
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 2.0, -2.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        for eps in [1e-6, 1e-2, 1.0] {
            check(&a, &b, eps);
        }
    }

    #[test]
    fn unstabilisable_pair_is_a_clear_error() {
        // x2 is unstable and no input reaches it
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, 0.5]);
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
        let err = solve_low_gain_are(&a, &b, 0.01).unwrap_err();
        assert!(matches!(err, RiccatiError::NotStabilisable { re, .. } if (re - 0.5).abs() < 1e-9));
        assert!(err.to_string().contains("not stabilisable"));
        // a marginal integrator without input is also not stabilisable
        let a = DMatrix::<f64>::zeros(2, 2);
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
        assert!(matches!(
            solve_low_gain_are(&a, &b, 0.01),
            Err(RiccatiError::NotStabilisable { .. })
        ));
    }

    #[test]
    fn epsilon_range_and_shapes_are_checked() {
        let (a, b) = double_integrator(2);
        for eps in [0.0, -1.0, 1.5, f64::NAN] {
            assert!(matches!(
                solve_low_gain_are(&a, &b, eps),
                Err(RiccatiError::EpsilonOutOfRange(_))
            ));
        }
        let b_bad = DMatrix::<f64>::zeros(3, 2);
        assert!(matches!(
            solve_low_gain_are(&a, &b_bad, 0.1),
            Err(RiccatiError::Shape { .. })
        ));
    }

    #[test]
    fn p_shrinks_to_zero_as_eps_shrinks() {
        let (a, b) = double_integrator(2);
        let mut last = f64::INFINITY;
        for eps in [1.0, 0.1, 0.01, 1e-3, 1e-4, 1e-5, 1e-6] {
            let n = check(&a, &b, eps).norm();
            assert!(n < last);
            last = n;
        }
        assert!(last < 0.07, "|P(1e-6)| = {last}");
    }
}
