//! Stationary mean and covariance of the tracking errors (Corollary 1, `cor:conv_to_zero`),
//! for a leader that converges to a ramp of slope `m_0` (metres per step).
//!
//! * Mean: `μ_ζ = -m_0 C_ζ (I - A)^-2 B`, which is `m_0 M_11'(1)`: zero when a row of `M_11`
//!   has two or more zeros at 1. `(I - A)^-1` is applied by block forward substitution down
//!   the bidiagonal `A`.
//! * Covariance: the fixed point `P = A P A' + B [P_Θ ∘ (C_v P C_v' + μ_v μ_v')] B'`
//!   (`ec:var_estacionaria`) is solved one pair block at a time, in lexicographic order,
//!   each from a small Stein equation `(I - L_ij) vec P_ij = vec R_ij` of size `n_i n_j`
//!   instead of the `(N n)²` Kronecker system. Pairs with the same models and `[P_Θ]_ij`
//!   share one factorisation.

use crate::blocks::{Kernel, PositionCov, Scratch, SymBlocks};
use crate::conditions::{Analysis, Decision};
use crate::platoon::Platoon;
use crate::zeros::factor_i_minus;
use nalgebra::{DMatrix, DVector};
use std::collections::HashMap;

/// Stationary statistics; `None` for vehicles whose statistic does not converge.
#[derive(Debug, Clone, PartialEq)]
pub struct Stationary {
    pub mean: Vec<Option<f64>>,
    pub variance: Vec<Option<f64>>,
    /// Stationary `μ_v`, per vehicle, where the mean converges.
    pub mean_v: Vec<Option<DVector<f64>>>,
    /// Markov links with independent per-link chains: the first vehicle (0-based) whose
    /// stationary variance converges but was not computed, because the exact value needs the
    /// joint state of more links than [`crate::markov::moments::MAX_BLOCK_MODES`] allows.
    pub variance_limited_from: Option<usize>,
}

/// `(I - A)^-1 u` by block forward substitution: `(I - α_i) x_i = u_i + β_i C_y,i-1 x_{i-1}`,
/// for the first `count` vehicles.
fn solve_i_minus_a(
    platoon: &Platoon,
    u: &[DVector<f64>],
    count: usize,
) -> Option<Vec<DVector<f64>>> {
    let mut out: Vec<DVector<f64>> = Vec::with_capacity(count);
    let mut cache: HashMap<usize, nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>> = HashMap::new();
    for i in 0..count {
        let t = platoon.terms(i);
        let mut rhs = u[i].clone();
        if i > 0 {
            let y_prev = platoon.vehicle(i - 1).c_y.dot(&out[i - 1].transpose());
            rhs += &t.beta * y_prev;
        }
        let id = platoon.model_id(i);
        if let std::collections::hash_map::Entry::Vacant(e) = cache.entry(id) {
            e.insert(factor_i_minus(&t.alpha)?);
        }
        out.push(cache[&id].solve(&rhs)?);
    }
    Some(out)
}

/// Corollary 1 for every vehicle whose statistics converge (per [`Analysis::verdicts`]); for
/// Markov-modulated links, [`crate::markov::stationary`].
pub fn stationary(platoon: &Platoon, analysis: &Analysis, m0: f64) -> Stationary {
    if let Some(links) = platoon.markov_links() {
        return crate::markov::stationary(platoon, links, analysis, m0);
    }
    let n = platoon.len();
    // Vehicles behind an unstable one have no stationary statistics; ahead of it every
    // vehicle has ρ(α) < 1, so (I - A) restricted to them is invertible.
    let count = analysis
        .vehicles
        .iter()
        .take_while(|c| Decision::radius_below_one(c.rho_alpha) == Decision::Holds)
        .count();
    let mut mean = vec![None; n];
    let mut mean_v = vec![None; n];
    let mut variance = vec![None; n];
    if count == 0 {
        return Stationary {
            mean,
            variance,
            mean_v,
            variance_limited_from: None,
        };
    }
    // a = (I-A)^-1 B m0, b = (I-A)^-1 a; μ_ζ = -C_ζ b, μ_v = -C_v b.
    let mut u: Vec<DVector<f64>> = (0..count)
        .map(|i| DVector::zeros(platoon.vehicle(i).n_x()))
        .collect();
    u[0] = &platoon.terms(0).beta * m0;
    let Some(a) = solve_i_minus_a(platoon, &u, count) else {
        return Stationary {
            mean,
            variance,
            mean_v,
            variance_limited_from: None,
        };
    };
    let Some(b) = solve_i_minus_a(platoon, &a, count) else {
        return Stationary {
            mean,
            variance,
            mean_v,
            variance_limited_from: None,
        };
    };
    for i in 0..count {
        let f = platoon.vehicle(i);
        let v = &analysis.verdicts[i];
        let y_prev = (i > 0).then(|| platoon.vehicle(i - 1).c_y.dot(&b[i - 1].transpose()));
        let zeta = -(f.c_zeta.dot(&b[i].transpose()) + y_prev.map_or(0.0, |y| f.d_zeta * y));
        let mv = -(&f.c_v * &b[i] + y_prev.map_or_else(|| DVector::zeros(f.n_v()), |y| &f.d_v * y));
        if v.mean == Decision::Holds {
            // Two or more zeros at 1: exactly zero (Corollary 1.1), not round-off.
            mean[i] = Some(if v.m11_zeros.value().unwrap_or(0) >= 2 {
                0.0
            } else {
                zeta
            });
        }
        mean_v[i] = Some(if v.m21_zeros.value().unwrap_or(0) >= 2 {
            DVector::zeros(f.n_v())
        } else {
            mv
        });
    }

    let n_var = analysis
        .verdicts
        .iter()
        .take_while(|v| v.variance == Decision::Holds)
        .count()
        .min(count);
    if n_var > 0 {
        let (blocks, pos, kernel) = stationary_blocks_with_positions(platoon, &mean_v, n_var);
        for i in 0..n_var {
            variance[i] = Some(zeta_variance(&kernel, platoon, &blocks, &pos, i));
        }
    }
    Stationary {
        mean,
        variance,
        mean_v,
        variance_limited_from: None,
    }
}

/// `Var ζ_i = C_ζi P_ii C_ζi' + 2 D_ζi C_ζi Cov(x_i, y_{i-1}) + D_ζi² Var y_{i-1}`, given the
/// position covariances of the same blocks.
pub(crate) fn zeta_variance(
    kernel: &Kernel,
    platoon: &Platoon,
    p: &SymBlocks,
    pos: &PositionCov,
    i: usize,
) -> f64 {
    zeta_variance_and_scale(kernel, platoon, p, pos, i).0
}

/// [`zeta_variance`] and the size of the terms it sums, `|C_ζi| |P_ii| |C_ζi|' + 2 |D_ζi|
/// |C_ζi| |Cov(x_i, y_{i-1})| + D_ζi² Var y_{i-1}` (absolute values entrywise): the scale of
/// its round-off, since the terms cancel where the positions move together.
pub(crate) fn zeta_variance_and_scale(
    kernel: &Kernel,
    platoon: &Platoon,
    p: &SymBlocks,
    pos: &PositionCov,
    i: usize,
) -> (f64, f64) {
    let f = platoon.vehicle(i);
    let cz = f.c_zeta.transpose();
    let pii = p.upper(i, i);
    let mut var = cz.dot(&(pii * &cz));
    let mut scale = 0.0;
    for c in 0..cz.len() {
        for r in 0..cz.len() {
            scale += (cz[r] * pii[(r, c)] * cz[c]).abs();
        }
    }
    if i > 0 {
        let s = pos.s(i, i);
        let sigma = pos.sigma(kernel, i, i);
        var += 2.0 * f.d_zeta * cz.dot(s) + f.d_zeta * f.d_zeta * sigma;
        scale += 2.0
            * f.d_zeta.abs()
            * cz.iter()
                .zip(s.iter())
                .map(|(a, b)| (a * b).abs())
                .sum::<f64>()
            + f.d_zeta * f.d_zeta * sigma.abs();
    }
    (var.max(0.0), scale)
}

/// The stationary covariance blocks of the first `count` vehicles, solved in lexicographic
/// order, each block from the ones before it.
pub fn stationary_blocks(
    platoon: &Platoon,
    mean_v: &[Option<DVector<f64>>],
    count: usize,
) -> SymBlocks {
    stationary_blocks_with_positions(platoon, mean_v, count).0
}

pub(crate) fn stationary_blocks_with_positions(
    platoon: &Platoon,
    mean_v: &[Option<DVector<f64>>],
    count: usize,
) -> (SymBlocks, PositionCov, Kernel) {
    let kernel = Kernel::new(platoon);
    let dims: Vec<usize> = (0..count).map(|i| platoon.vehicle(i).n_x()).collect();
    let mut p = SymBlocks::zeros(&dims);
    let mut pos = PositionCov::zeros(&dims);
    let g: Vec<Vec<f64>> = (0..count)
        .map(|i| {
            let f = platoon.vehicle(i);
            mean_v[i].as_ref().map_or_else(
                || vec![0.0; f.n_x()],
                |mv| (&f.b * mv).iter().copied().collect(),
            )
        })
        .collect();
    let mut scratch = Scratch::default();
    let mut lu_cache: HashMap<
        (usize, usize, u64),
        nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    > = HashMap::new();
    for i in 0..count {
        for j in i..count {
            let q = platoon.p_theta()[(i, j)];
            let mut rhs = DMatrix::zeros(dims[i], dims[j]);
            kernel.add_known(
                i,
                j,
                q,
                Some(&pos),
                &g[i],
                &g[j],
                &mut scratch,
                rhs.as_mut_slice(),
            );
            let key = (platoon.model_id(i), platoon.model_id(j), q.to_bits());
            let lu = lu_cache.entry(key).or_insert_with(|| {
                let ti = platoon.terms(i);
                let tj = platoon.terms(j);
                // vec(α_i X α_j') = (α_j ⊗ α_i) vec X.
                let mut l = tj.alpha.kronecker(&ti.alpha);
                if q != 0.0 {
                    l += tj.bcv.kronecker(&ti.bcv) * q;
                }
                let m = l.nrows();
                (DMatrix::identity(m, m) - l).lu()
            });
            let sol = lu
                .solve(&DVector::from_column_slice(rhs.as_slice()))
                .unwrap_or_else(|| DVector::from_element(rhs.len(), f64::NAN));
            let mut block = DMatrix::from_column_slice(dims[i], dims[j], sol.as_slice());
            if i == j {
                block = (&block + block.transpose()) * 0.5;
            }
            kernel.position_cov(i, j, &block, &mut pos.pc[i][j - i], &mut pos.cp[i][j - i]);
            p.rows[i][j - i] = block;
        }
    }
    (p, pos, kernel)
}
