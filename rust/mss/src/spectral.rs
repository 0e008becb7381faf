//! Spectral radii: of `α_i`, and of the per-vehicle second-moment operator
//! `L_ii: X -> α_i X α_i' + [P_Θ]_ii (B_i C_vi) X (B_i C_vi)'`, whose matrix is
//! `α_i ⊗ α_i + [P_Θ]_ii (B_i ⊗ B_i)(C_vi ⊗ C_vi)` (Theorem 2's `α_i ⊗ α_i + δ_i`).
//!
//! `L_ii` commutes with transposition, so it splits into its action on symmetric and on
//! skew-symmetric matrices. It maps the positive semidefinite cone into itself, so by the
//! Krein–Rutman theorem its spectral radius is an eigenvalue with a semidefinite
//! eigenvector: the restriction to symmetric matrices, of size `n(n+1)/2` instead of `n²`,
//! has the same spectral radius. The property tests check this against the Kronecker form.

use nalgebra::DMatrix;

/// Iteration cap for the Schur decomposition; failing to converge is reported, not hung on.
const SCHUR_MAX_ITER: usize = 10_000;

/// The eigenvalue solver did not converge.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("the eigenvalue iteration did not converge")]
pub struct NoConvergence;

/// `ρ(M)`, the largest eigenvalue modulus.
pub fn spectral_radius(m: &DMatrix<f64>) -> Result<f64, NoConvergence> {
    if m.nrows() == 0 {
        return Ok(0.0);
    }
    if m.iter().any(|x| !x.is_finite()) {
        return Err(NoConvergence);
    }
    let schur = m
        .clone()
        .try_schur(f64::EPSILON, SCHUR_MAX_ITER)
        .ok_or(NoConvergence)?;
    Ok(schur
        .complex_eigenvalues()
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max))
}

/// The matrix of `X -> a X a' + q c X c'` on symmetric `n x n` matrices, in the coordinates
/// of the upper triangle (basis `e_r e_s' + e_s e_r'` for `r < s`, `e_r e_r'`).
pub fn second_moment_operator_sym(a: &DMatrix<f64>, c: &DMatrix<f64>, q: f64) -> DMatrix<f64> {
    congruences_sym(&[(1.0, a), (q, c)])
}

/// The matrix of `X -> Σ_t w_t M_t X M_t'` on symmetric matrices, in the coordinates of
/// [`second_moment_operator_sym`] (which is its two-term case, with the same operations in the
/// same order).
pub fn congruences_sym(terms: &[(f64, &DMatrix<f64>)]) -> DMatrix<f64> {
    let n = terms[0].1.nrows();
    let m = n * (n + 1) / 2;
    // Coordinates of the upper triangle, row-major.
    let mut table = vec![usize::MAX; n * n];
    let mut k = 0;
    for r in 0..n {
        for s in r..n {
            table[r * n + s] = k;
            k += 1;
        }
    }
    let mut op = DMatrix::zeros(m, m);
    let mut col = 0;
    for r in 0..n {
        for s in r..n {
            // Image of S = e_r e_s' + e_s e_r' (or e_r e_r'): M S M' = M_r M_s' + M_s M_r'.
            for u in 0..n {
                for v in u..n {
                    let mut val: f64 = terms
                        .iter()
                        .map(|(w, mt)| w * mt[(u, r)] * mt[(v, s)])
                        .sum();
                    if r != s {
                        val += terms
                            .iter()
                            .map(|(w, mt)| w * mt[(u, s)] * mt[(v, r)])
                            .sum::<f64>();
                    }
                    op[(table[u * n + v], col)] = val;
                }
            }
            col += 1;
        }
    }
    op
}

/// `ρ(a ⊗ a + q (c ⊗ c))` through the symmetric restriction.
pub fn second_moment_radius(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    q: f64,
) -> Result<f64, NoConvergence> {
    spectral_radius(&second_moment_operator_sym(a, c, q))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The symmetric restriction has the spectral radius of the full Kronecker operator.
        #[test]
        fn symmetric_restriction_keeps_the_radius(
            n in 1usize..5,
            seed in prop::collection::vec(-1.0f64..1.0, 50),
            q in 0.0f64..0.3,
        ) {
            let a = DMatrix::from_fn(n, n, |i, j| seed[i * 5 + j] * 0.8);
            let c = DMatrix::from_fn(n, n, |i, j| seed[25 + i * 5 + j]);
            let full = a.kronecker(&a) + c.kronecker(&c) * q;
            let want = spectral_radius(&full).unwrap();
            let got = second_moment_radius(&a, &c, q).unwrap();
            prop_assert!((want - got).abs() <= 1e-9 * (1.0 + want), "{want} vs {got}");
        }
    }
}

/// `ρ(p M_1^{⊗4} + (1-p) M_0^{⊗4})` on symmetric 4-tensors: the growth rate of the fourth
/// moment `E[x^{⊗4}]` of a loop `x+ = M_θ x` with `θ ~ Bernoulli(p)` i.i.d. in time.
///
/// Not part of the paper's conditions: MSS bounds the second moment only. When the fourth
/// moment grows faster than the square of the second (`ρ4 > ρ2²`, or `ρ4 ≥ 1` with a
/// non-zero stationary variance), the kurtosis of `ζ` grows without bound, sample variances
/// from finitely many runs are carried by rare long loss bursts, and no finite number of runs
/// bounds the variance from above. The simulator uses this to state which variance checks
/// are one-sided. The moment coordinates are `E[x_a x_b x_c x_d]`, `a <= b <= c <= d`.
pub fn fourth_moment_radius(
    m0: &DMatrix<f64>,
    m1: &DMatrix<f64>,
    p: f64,
) -> Result<f64, NoConvergence> {
    spectral_radius(&fourth_moment_operator(m0, m1, p))
}

/// The matrix of `E[M_θ^{⊗4}]`, `θ ~ Bernoulli(p)`, on symmetric 4-tensors (the coordinates
/// of [`fourth_moment_radius`]).
pub fn fourth_moment_operator(m0: &DMatrix<f64>, m1: &DMatrix<f64>, p: f64) -> DMatrix<f64> {
    fourth_moment_operator_of(&[(1.0 - p, m0), (p, m1)])
}

/// The matrix of `Σ_m w_m M_m^{⊗4}` on symmetric 4-tensors: `E[M_θ^{⊗4}]` for a loop whose
/// matrix is `M_m` with probability `w_m` (the outcomes of several links, jointly), in the
/// coordinates of [`fourth_moment_radius`].
pub fn fourth_moment_operator_of(terms: &[(f64, &DMatrix<f64>)]) -> DMatrix<f64> {
    let n = terms.first().map_or(0, |t| t.1.nrows());
    let mut index = vec![usize::MAX; n * n * n * n];
    let mut basis = Vec::new();
    for a in 0..n {
        for b in a..n {
            for c in b..n {
                for d in c..n {
                    index[((a * n + b) * n + c) * n + d] = basis.len();
                    basis.push([a, b, c, d]);
                }
            }
        }
    }
    let sorted_index = |mut k: [usize; 4]| {
        k.sort_unstable();
        index[((k[0] * n + k[1]) * n + k[2]) * n + k[3]]
    };
    let m = basis.len();
    let mut op = DMatrix::zeros(m, m);
    for &(w, mat) in terms {
        if w == 0.0 {
            continue;
        }
        for (row, r) in basis.iter().enumerate() {
            for c0 in 0..n {
                let x0 = mat[(r[0], c0)];
                if x0 == 0.0 {
                    continue;
                }
                for c1 in 0..n {
                    let x1 = x0 * mat[(r[1], c1)];
                    if x1 == 0.0 {
                        continue;
                    }
                    for c2 in 0..n {
                        let x2 = x1 * mat[(r[2], c2)];
                        if x2 == 0.0 {
                            continue;
                        }
                        for c3 in 0..n {
                            let x3 = x2 * mat[(r[3], c3)];
                            if x3 != 0.0 {
                                op[(row, sorted_index([c0, c1, c2, c3]))] += w * x3;
                            }
                        }
                    }
                }
            }
        }
    }
    op
}

#[cfg(test)]
mod fourth_moment_tests {
    use super::*;

    /// Scalar loop `x+ = m_θ x`: `E[m_θ^4] = p m_1^4 + (1-p) m_0^4`.
    #[test]
    fn scalar_case_is_the_fourth_moment_of_the_gain() {
        let m0 = DMatrix::from_element(1, 1, 0.5);
        let m1 = DMatrix::from_element(1, 1, 1.2);
        let r = fourth_moment_radius(&m0, &m1, 0.3).unwrap();
        assert!((r - (0.3 * 1.2f64.powi(4) + 0.7 * 0.5f64.powi(4))).abs() < 1e-12);
    }

    /// Deterministic loops (p = 1): the radius is `ρ(M)^4`.
    #[test]
    fn deterministic_loop_gives_the_fourth_power() {
        let m = DMatrix::from_row_slice(2, 2, &[0.5, 0.3, -0.2, 0.7]);
        let r = fourth_moment_radius(&m, &m, 1.0).unwrap();
        let rho = spectral_radius(&m).unwrap();
        assert!((r - rho.powi(4)).abs() < 1e-10, "{r} vs {}", rho.powi(4));
    }
}
