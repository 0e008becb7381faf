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

/// Stationary statistics; `None` for vehicles whose statistic does not converge, or (see
/// [`Self::variance_limit`]) was not computed.
#[derive(Debug, Clone, PartialEq)]
pub struct Stationary {
    pub mean: Vec<Option<f64>>,
    pub variance: Vec<Option<f64>>,
    /// Stationary `μ_v`, per vehicle, where the mean converges.
    pub mean_v: Vec<Option<DVector<f64>>>,
    /// The first vehicle (0-based) whose stationary variance converges but was not computed,
    /// and why; `None` when every converging variance is there.
    pub variance_limit: Option<VarianceLimit>,
}

/// Where the stationary variances stop, and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VarianceLimit {
    pub from: usize,
    pub reason: LimitReason,
}

/// Why stationary variances were not computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LimitReason {
    /// Markov links with independent per-link chains: the exact value needs the joint state of
    /// more links than [`crate::markov::moments::MAX_BLOCK_MODES`] allows.
    MarkovModes,
    /// The budget ([`StationaryBudget`]) ran out; computing the rest would take about this
    /// many more seconds (measured on the pairs solved so far).
    Budget { estimated_seconds: f64 },
}

/// How much of the stationary covariance to compute: the variances of at most `vehicles`
/// vehicles, and no new vehicle once `seconds` have passed. The vehicle `i`'s variance needs
/// every pair block `(k, l)`, `k <= l <= i`, so the first `K` cost `K (K+1)/2` blocks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StationaryBudget {
    pub vehicles: usize,
    pub seconds: f64,
}

impl StationaryBudget {
    /// Every vehicle, however long it takes.
    pub const ALL: Self = Self {
        vehicles: usize::MAX,
        seconds: f64::INFINITY,
    };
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
    stationary_within(platoon, analysis, m0, &StationaryBudget::ALL)
}

/// [`stationary`] within a budget: the means always (they cost `O(N)`), the variances of the
/// first vehicles as far as `budget` allows, the rest `None` with the reason and the estimated
/// time to compute them ([`Stationary::variance_limit`]).
pub fn stationary_within(
    platoon: &Platoon,
    analysis: &Analysis,
    m0: f64,
    budget: &StationaryBudget,
) -> Stationary {
    if let Some(links) = platoon.markov_links() {
        return crate::markov::stationary(platoon, links, analysis, m0, budget);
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
            variance_limit: None,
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
            variance_limit: None,
        };
    };
    let Some(b) = solve_i_minus_a(platoon, &a, count) else {
        return Stationary {
            mean,
            variance,
            mean_v,
            variance_limit: None,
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
    let mut variance_limit = None;
    if n_var > 0 {
        let sweep = stationary_variances(platoon, &mean_v, n_var, budget);
        for (i, v) in sweep.variances.iter().enumerate() {
            variance[i] = Some(*v);
        }
        if sweep.variances.len() < n_var {
            variance_limit = Some(VarianceLimit {
                from: sweep.variances.len(),
                reason: LimitReason::Budget {
                    estimated_seconds: sweep.estimated_rest,
                },
            });
        }
    }
    Stationary {
        mean,
        variance,
        mean_v,
        variance_limit,
    }
}

/// `Var ζ_i = C_ζi P_ii C_ζi' + 2 D_ζi C_ζi Cov(x_i, y_{i-1}) + D_ζi² Var y_{i-1}`, given the
/// position covariances of the same blocks, and the size of the terms it sums, `|C_ζi| |P_ii| |C_ζi|' + 2 |D_ζi|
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

/// The stationary variances of a column sweep, and the estimated seconds for the rest.
struct Sweep {
    variances: Vec<f64>,
    estimated_rest: f64,
}

/// Factorisations of `I - L_ij` kept at most: a homogeneous platoon needs two, a heterogeneous
/// one as many as there are pairs of distinct vehicles, which would grow as `N²`; beyond this
/// many the cache starts afresh (about 20 MB of 49 x 49 factors).
const LU_CACHE_MAX: usize = 1024;

/// The stationary `Var ζ_i` of the first vehicles up to `count`, within `budget`: the pair
/// blocks `P_ij`, `i <= j`, solved column by column, each from a small Stein equation
/// `(I - L_ij) vec P_ij = vec R_ij`. Block `(i,j)` reads the position covariances of
/// `(i, j-1)` and `(i-1, j-1)` (the previous column) and of `(i-1, j)` (this column,
/// [`crate::blocks`]), so two columns of position covariances are all that is kept: memory
/// `O(N n)`, not the `O(N² n²)` of the whole triangle. Column `j` ends with vehicle `j`'s
/// variance, so a budget stops between vehicles. Rows of vehicles that are deterministic in
/// the limit (every vehicle ahead and itself with a zero mean channel input, `g = B μ_v = 0`:
/// no noise is ever injected) are zero and skipped; a block with a zero right-hand side is
/// zero without a solve.
fn stationary_variances(
    platoon: &Platoon,
    mean_v: &[Option<DVector<f64>>],
    count: usize,
    budget: &StationaryBudget,
) -> Sweep {
    let started = std::time::Instant::now();
    let kernel = Kernel::new(platoon);
    let dims: Vec<usize> = (0..count).map(|i| platoon.vehicle(i).n_x()).collect();
    let g: Vec<Vec<f64>> = (0..count)
        .map(|i| {
            let f = platoon.vehicle(i);
            mean_v[i].as_ref().map_or_else(
                || vec![0.0; f.n_x()],
                |mv| (&f.b * mv).iter().copied().collect(),
            )
        })
        .collect();
    // Vehicles 0..first are deterministic in the limit: their rows are zero.
    let first = g
        .iter()
        .position(|gi| gi.iter().any(|x| *x != 0.0))
        .unwrap_or(count);
    let want = count.min(budget.vehicles);
    let mut variances = Vec::with_capacity(want);
    // Columns 0..first are zero throughout: those vehicles are deterministic in the limit.
    variances.extend(std::iter::repeat_n(0.0, first.min(want)));
    // Position covariances of the previous and the current column, by row, allocated once:
    // pc[i] = P_ij C_y,j' = Cov(x_i, y_j), cp[i] = P_ij' C_y,i' = Cov(x_j, y_i). Rows below
    // `first` stay zero and are never touched.
    let mut prev_pc: Vec<DVector<f64>> = dims.iter().map(|&d| DVector::zeros(d)).collect();
    let mut cur_pc = prev_pc.clone();
    let max_dim = dims.iter().copied().max().unwrap_or(0);
    let mut cur_cp: Vec<DVector<f64>> = (0..count).map(|_| DVector::zeros(max_dim)).collect();
    let mut scratch = Scratch::default();
    let mut lu_cache: HashMap<
        (usize, usize, u64),
        nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    > = HashMap::new();
    let mut solved = 0usize;
    let mut rhs = Vec::new();
    let mut block = DMatrix::zeros(0, 0);
    // The time and blocks of the last column swept: the estimate of the rest, once the
    // factorisations the later columns share are cached (the first columns pay for them).
    let mut last_column = (0.0f64, 0usize);
    for j in first.min(want)..want {
        if j > first && started.elapsed().as_secs_f64() > budget.seconds {
            break;
        }
        let column_started = std::time::Instant::now();
        std::mem::swap(&mut prev_pc, &mut cur_pc);
        let mut diag = DMatrix::zeros(dims[j], dims[j]);
        for i in first..=j {
            let (ni, nj) = (dims[i], dims[j]);
            let q = platoon.p_theta().get(i, j);
            // s = Cov(x_i, y_{j-1}), r = Cov(x_j, y_{i-1}), σ = Cov(y_{i-1}, y_{j-1}); rows
            // below `first` are zero.
            let s = (j > 0).then(|| {
                if i < j {
                    prev_pc[i].as_slice()
                } else {
                    &cur_cp[i - 1].as_slice()[..nj]
                }
            });
            let r = (i > 0).then(|| &cur_cp[i - 1].as_slice()[..nj]);
            let sigma = if i > first {
                kernel.v[i - 1]
                    .c_y
                    .iter()
                    .zip(prev_pc[i - 1].iter())
                    .map(|(a, b)| a * b)
                    .sum()
            } else {
                0.0
            };
            rhs.clear();
            rhs.resize(ni * nj, 0.0);
            crate::blocks::known_terms(
                &kernel.v[i],
                &kernel.v[j],
                q,
                s,
                r,
                sigma,
                &g[i],
                &g[j],
                &mut scratch,
                &mut rhs,
            );
            if block.shape() != (ni, nj) {
                block = DMatrix::zeros(ni, nj);
            }
            if rhs.iter().any(|x| *x != 0.0) {
                solved += 1;
                let key = (platoon.model_id(i), platoon.model_id(j), q.to_bits());
                if !lu_cache.contains_key(&key) {
                    if lu_cache.len() >= LU_CACHE_MAX {
                        lu_cache.clear();
                    }
                    let ti = platoon.terms(i);
                    let tj = platoon.terms(j);
                    // vec(α_i X α_j') = (α_j ⊗ α_i) vec X.
                    let mut l = tj.alpha.kronecker(&ti.alpha);
                    if q != 0.0 {
                        l += tj.bcv.kronecker(&ti.bcv) * q;
                    }
                    let m = l.nrows();
                    lu_cache.insert(key, (DMatrix::identity(m, m) - l).lu());
                }
                let sol = lu_cache[&key]
                    .solve(&DVector::from_column_slice(&rhs))
                    .unwrap_or_else(|| DVector::from_element(rhs.len(), f64::NAN));
                block.copy_from_slice(sol.as_slice());
                if i == j {
                    block = (&block + block.transpose()) * 0.5;
                }
            } else {
                block.fill(0.0);
            }
            let mut cp = DVector::zeros(nj);
            kernel.position_cov(i, j, &block, &mut cur_pc[i], &mut cp);
            cur_cp[i].as_mut_slice()[..nj].copy_from_slice(cp.as_slice());
            if i == j {
                diag.copy_from(&block);
            }
        }
        // Var ζ_j = C_ζ P_jj C_ζ' + 2 D_ζ C_ζ Cov(x_j, y_{j-1}) + D_ζ² Var y_{j-1}.
        let f = platoon.vehicle(j);
        let cz = f.c_zeta.transpose();
        let mut var = cz.dot(&(&diag * &cz));
        if j > first {
            let s = DVector::from_column_slice(&cur_cp[j - 1].as_slice()[..dims[j]]);
            let var_prev: f64 = kernel.v[j - 1]
                .c_y
                .iter()
                .zip(prev_pc[j - 1].iter())
                .map(|(a, b)| a * b)
                .sum();
            var += 2.0 * f.d_zeta * cz.dot(&s) + f.d_zeta * f.d_zeta * var_prev;
        }
        variances.push(var.max(0.0));
        last_column = (column_started.elapsed().as_secs_f64(), j + 1 - first);
    }
    // The rest at the measured time per block of the last column (columns left, rows below
    // `first` free); before any column, the time so far per solved block stands in.
    let done = variances.len();
    let swept: usize = (first.min(done)..done).map(|j| j + 1 - first).sum();
    let per_block = if last_column.1 > 0 {
        last_column.0 / last_column.1 as f64
    } else {
        started.elapsed().as_secs_f64() / solved.max(swept).max(1) as f64
    };
    let rest: usize = (done..count).map(|j| (j + 1).saturating_sub(first)).sum();
    Sweep {
        variances,
        estimated_rest: rest as f64 * per_block,
    }
}
