//! The stationary values of a look-ahead platoon behind a leader at constant speed, and the
//! "zeros at z = 1" that decide whether they vanish (the analogue of Theorem 1's
//! `M_11(1) = 0`, `M_21(1) = 0` and of Corollary 1; docs/lookahead.md, "Stationary values").
//!
//! A leader at constant speed sends `s_0(k) = σ_0 + σ_1 k`. When every `ρ(α_i) < 1` the mean
//! state tends to the affine trajectory `m_i(k) = c_i + d_i k`, which solves, vehicle after
//! vehicle (forward substitution down the string: every sender is ahead),
//!
//! ```text
//! (I − α_i) d_i = Σ_{c<i} T_ic d_c + U_i σ_1
//! (I − α_i) c_i = Σ_{c<i} T_ic c_c + U_i σ_0 − d_i
//! ```
//!
//! (the rows `T`, `U` of [`super::moments`]). Then, for follower `i`:
//! - `E ζ_i(k) → z_c + z_d k`. The mean error converges iff its drift `z_d` is zero: the
//!   paper's `M_11(1) = 0`, one zero at `z = 1` (a ramp through one zero is a step). It
//!   converges to zero iff also `z_c = 0`: two zeros.
//! - What each link gates has the mean `h_ℓ(k) → h_c + h_d k`. The variance converges iff
//!   the second-moment operators are stable and every `h_d = 0` (`M_21(1) = 0`), and then
//!   to the solution of the pair Stein equations below, which is zero iff every `h_c = 0`.
//!
//! A value is decided zero when it is within its own round-off bound ([`Bounded`]). Each
//! vehicle's solve adds its first-order componentwise round-off (Higham, *Accuracy and
//! Stability of Numerical Algorithms*, §3.5 for sums of products, Theorem 9.4 for the LU
//! solves), and the errors of the vehicles ahead reach it through the cascade's signed gains:
//! the bound is carried down the string as an ellipsoid over a window of vehicles (`cascade`),
//! so it grows as the errors themselves can, and not as the gains' absolute values would
//! compound (those overflow after about a thousand CACC followers). A true zero therefore
//! always reads as zero, at any scale of the scenario and any length of the platoon; a true
//! nonzero below the bound (about `1e-13` of the numbers it is computed from, growing slowly
//! along the string) would read as zero, which is where the computation cannot tell.
//!
//! The stationary covariance, given the constant `h_c`, solves per pair `(i, j)`, `j ≤ i`,
//! in lexicographic order (every other block it reads is then known, as in the paper's case:
//! NOTES.md):
//!
//! ```text
//! P_ij = α_i P_ij α_j' + Σ_{ℓ∈L(i),m∈L(j)} [Σ_Θ]_ℓm B_ℓ C_ℓ P_ij C_m' B_m' + (the known rest)
//! ```
//!
//! a linear system of size `n_i n_j` (`(I − α_j ⊗ α_i − Σ [Σ_Θ]_ℓm (B_m C_m) ⊗ (B_ℓ C_ℓ))
//! vec P_ij = vec(rest)`), whose matrix is invertible when the second-moment operators are
//! stable.

use super::moments::{apply, outcome_terms, rows, sandwich, Pairs, Row};
use super::LookAheadPlatoon;
use nalgebra::{DMatrix, DVector};

/// A value and its round-off bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounded {
    pub value: f64,
    pub bound: f64,
}

impl Bounded {
    /// Zero within its round-off.
    pub fn is_zero(&self) -> bool {
        self.value.abs() <= self.bound
    }
}

/// Per follower: the stationary mean error's drift and constant, and, per link, the drift and
/// constant of what it gates.
#[derive(Debug, Clone, PartialEq)]
pub struct Steady {
    pub zeta_drift: Bounded,
    pub zeta_constant: Bounded,
    /// Per link of the vehicle, the largest component's.
    pub link_drift: Vec<Bounded>,
    pub link_constant: Vec<Bounded>,
}

impl Steady {
    /// The zeros at `z = 1` of the vehicle's mean error (`M_11`'s row): 0, 1, or at least 2.
    pub fn mean_zeros(&self) -> usize {
        match (self.zeta_drift.is_zero(), self.zeta_constant.is_zero()) {
            (false, _) => 0,
            (true, false) => 1,
            (true, true) => 2,
        }
    }

    /// The least over the links of the zeros at `z = 1` of what they gate (`M_21`'s row).
    pub fn link_zeros(&self) -> usize {
        let drift = self.link_drift.iter().all(Bounded::is_zero);
        let constant = self.link_constant.iter().all(Bounded::is_zero);
        match (drift, constant) {
            (false, _) => 0,
            (true, false) => 1,
            (true, true) => 2,
        }
    }
}

/// Why there is no affine steady state: some `I − α_i` is singular (a loop with an eigenvalue
/// at 1, where the mean does not settle).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("vehicle {vehicle}: I − α has an eigenvalue at 0, so the mean has no steady state behind a leader at constant speed")]
pub struct NoSteadyState {
    pub vehicle: usize,
}

/// `γ`: the first-order factor of a bound on `k` operations' round-off, `k ε` (Higham §3.1),
/// with `k` four times the length of the sums (a product of sums and an LU solve of size `n`
/// take at most `3n + 2` roundings per result) so that it covers the solve's pivot growth on
/// these small, well-scaled loops.
fn gamma(n: usize) -> f64 {
    4.0 * (n as f64 + 2.0) * f64::EPSILON
}

fn abs(m: &DMatrix<f64>) -> DMatrix<f64> {
    m.abs()
}

fn absv(v: &DVector<f64>) -> DVector<f64> {
    v.abs()
}

/// One vehicle's `I − α_i`: its LU factors and the absolute values the bounds take.
struct Solve {
    lu: nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    inv_abs: DMatrix<f64>,
    i_minus_abs: DMatrix<f64>,
}

impl Solve {
    fn new(alpha: &DMatrix<f64>, vehicle: usize) -> Result<Self, NoSteadyState> {
        let i_minus = DMatrix::identity(alpha.nrows(), alpha.ncols()) - alpha;
        let lu = i_minus.clone().lu();
        let inv = lu
            .try_inverse()
            .filter(|m| m.iter().all(|x| x.is_finite()))
            .ok_or(NoSteadyState { vehicle })?;
        // Higham, Theorem 9.4: the computed solution solves `(A + ΔA) x̂ = b` with
        // `|ΔA| ≤ γ_3n Pᵀ |L̂| |Û|`, which is larger than `γ |A|` wherever pivoting fills in
        // entries that are zero in `A` (the bursty links' lifted loops have such zeros).
        let lu = i_minus.clone().lu();
        let mut lu_abs = lu.l().abs() * lu.u().abs();
        lu.p().inv_permute_rows(&mut lu_abs);
        Ok(Self {
            lu,
            inv_abs: inv.abs(),
            i_minus_abs: lu_abs.zip_map(&i_minus.abs(), f64::max),
        })
    }
}

/// Forward substitution down the string of `(I − α_i) x_i = Σ_{c<i} T_ic x_c + U_i σ − extra_i`,
/// one vehicle per [`Cascade::step`], with the round-off bound carried as an ellipsoid (module
/// docs, "Deciding a zero"): `E_i` holds the joint error `δ` of the window of vehicles
/// `[x_i; x_{i-1}; …; x_{i-w+1}]` (`δ δᵀ ⪯ E_i`), `w` one more than the farthest any row reaches
/// back. The error of `x_i` is the upstream errors through `K_ic = (I − α_i)⁻¹ T_ic`, the signed
/// gains (so it grows as the cascade's own dynamics do, not as their absolute values), plus
/// this solve's own round-off, bounded entrywise by `l_i = |(I − α_i)⁻¹| γ (|rhs terms| +
/// |I − α_i| |x_i|)` (Higham, Theorem 9.4, and §3.5 for the sums), and `extra`'s error. Two
/// errors inside ellipsoids `E_a`, `E_b` sum into `E_a / (1 − ω) + E_b / ω`; the local one is
/// inside `n diag(l²)`. With `ω = 1/(N + 1)` the factor `(1 − ω)^{-N}` over the whole string is
/// at most `e`. Only the current window is kept.
struct Cascade {
    w: usize,
    omega: f64,
    value: Vec<DVector<f64>>,
    window: DMatrix<f64>,
    /// The window's vehicles, nearest first.
    members: Vec<usize>,
}

impl Cascade {
    /// The values are allocated here, before the cascade: a value allocated in a step would
    /// land among that step's freed temporaries and pin them (glibc's per-size caches do not
    /// coalesce), which made the resident memory 2.5x the live heap at N = 10,000.
    fn new(rows: &[Row]) -> Self {
        Self {
            w: lookback(rows) + 1,
            omega: 1.0 / (rows.len() as f64 + 1.0),
            value: rows.iter().map(|r| DVector::zeros(r.u.nrows())).collect(),
            window: DMatrix::zeros(0, 0),
            members: Vec::new(),
        }
    }

    /// Where vehicle `c`'s block starts in the current window.
    fn offset(&self, dims: &[usize], c: usize) -> usize {
        let at = self
            .members
            .iter()
            .position(|&v| v == c)
            .expect("within the window");
        self.members[..at].iter().map(|&v| dims[v]).sum()
    }

    /// `|δ x_i| ≤ √diag(E_i)` for the current vehicle's own block.
    fn own_bound(&self, dims: &[usize]) -> DVector<f64> {
        let i = self.members[0];
        DVector::from_fn(dims[i], |r, _| self.window[(r, r)].max(0.0).sqrt())
    }

    /// Vehicle `i`, the next: its value, and the window ending at it. `extra`: a term
    /// subtracted from the right-hand side, with its error bound.
    fn step(
        &mut self,
        i: usize,
        r: &Row,
        solve: &Solve,
        sigma: &DVector<f64>,
        extra: Option<(&DVector<f64>, &DVector<f64>)>,
        dims: &[usize],
    ) {
        let n = dims[i];
        let mut rhs = &r.u * sigma;
        let mut size = abs(&r.u) * absv(sigma);
        for (c, t) in r.t.iter().skip(1) {
            rhs += t * &self.value[*c];
            size += abs(t) * absv(&self.value[*c]);
        }
        let mut carried = DVector::zeros(n);
        if let Some((value, bound)) = extra {
            rhs -= value;
            size += absv(value);
            carried = bound.clone();
        }
        let x = solve.lu.solve(&rhs).expect("checked invertible");
        let g = gamma(n + r.t.len());
        let local = &solve.inv_abs * (g * (size + &solve.i_minus_abs * absv(&x)) + carried);
        let members: Vec<usize> = (i.saturating_sub(self.w - 1)..=i).rev().collect();
        let total: usize = members.iter().map(|&v| dims[v]).sum();
        let mut e = DMatrix::zeros(total, total);
        if i > 0 {
            let mut a = DMatrix::zeros(total, self.window.nrows());
            for (c, t) in r.t.iter().skip(1) {
                let k = solve.lu.solve(t).expect("checked invertible");
                let off = self.offset(dims, *c);
                a.view_mut((0, off), (n, dims[*c])).copy_from(&k);
            }
            let mut row = n;
            for &v in &members[1..] {
                let off = self.offset(dims, v);
                a.view_mut((row, off), (dims[v], dims[v]))
                    .copy_from(&DMatrix::identity(dims[v], dims[v]));
                row += dims[v];
            }
            e = &a * &self.window * a.transpose() / (1.0 - self.omega);
        }
        for k in 0..n {
            e[(k, k)] += n as f64 * local[k] * local[k] / self.omega;
        }
        self.value[i].copy_from(&x);
        self.window = e;
        self.members = members;
    }

    /// `Σ_c M_c x_c + M_0 σ` with its bound, for a row of the current vehicle: the upstream
    /// errors through the row (`√(m E mᵀ)` per output, `m` the row over the window) plus the
    /// row's own round-off.
    fn output(
        &self,
        row: &[(usize, DMatrix<f64>)],
        m0: &DMatrix<f64>,
        sigma: &DVector<f64>,
        dims: &[usize],
    ) -> (DVector<f64>, DVector<f64>) {
        let value = apply(row, &self.value, m0, sigma);
        let mut size = abs(m0) * absv(sigma);
        let mut z = DMatrix::zeros(value.len(), self.window.nrows());
        for (c, mc) in row {
            size += abs(mc) * absv(&self.value[*c]);
            let off = self.offset(dims, *c);
            let mut block = z.view_mut((0, off), (mc.nrows(), mc.ncols()));
            block += mc;
        }
        let spread = &z * &self.window * z.transpose();
        let terms: usize = row.iter().map(|(_, m)| m.ncols()).sum::<usize>() + m0.ncols();
        let bound = DVector::from_fn(value.len(), |k, _| {
            spread[(k, k)].max(0.0).sqrt() + gamma(terms) * size[k]
        });
        (value, bound)
    }
}

/// How far back any row of the steady state reads: the window the error bounds carry.
fn lookback(rows: &[Row]) -> usize {
    let mut back = 0;
    for (i, r) in rows.iter().enumerate() {
        let cols =
            r.t.iter()
                .map(|(c, _)| *c)
                .chain(r.zeta.iter().map(|(c, _)| *c))
                .chain(r.links.iter().flat_map(|l| l.r.iter().map(|(c, _)| *c)));
        for c in cols {
            back = back.max(i - c);
        }
    }
    back
}

/// The largest component, relative to its bound: the one furthest from zero.
fn worst(value: &DVector<f64>, bound: &DVector<f64>) -> Bounded {
    let mut out = Bounded {
        value: 0.0,
        bound: 0.0,
    };
    let mut ratio = -1.0;
    for (v, b) in value.iter().zip(bound.iter()) {
        let r = v.abs() / b.max(f64::MIN_POSITIVE);
        if r > ratio {
            ratio = r;
            out = Bounded {
                value: *v,
                bound: *b,
            };
        }
    }
    out
}

/// The steady state behind a leader sending `σ_0 + σ_1 k`: per follower, the drift and
/// constant of its mean error and of what its links gate (module docs), and the constants
/// `h_c` per link (for [`stationary_variance`]).
pub struct SteadyState {
    pub vehicles: Vec<Steady>,
    /// `c_i`: the affine trajectory's state at `k = 0`, the equilibrium a platoon formed in
    /// motion starts from.
    pub constant_state: Vec<DVector<f64>>,
    /// `h_c` per vehicle and link, with a link's components decided zero set to zero.
    h: Vec<Vec<DVector<f64>>>,
    rows: Vec<Row>,
}

pub fn steady_state(
    platoon: &LookAheadPlatoon,
    sigma0: &DVector<f64>,
    sigma1: &DVector<f64>,
) -> Result<SteadyState, NoSteadyState> {
    let rows = rows(platoon);
    let dims: Vec<usize> = rows.iter().map(|r| r.u.nrows()).collect();
    let (mut d, mut c) = (Cascade::new(&rows), Cascade::new(&rows));
    // What the loop keeps is allocated before it, for the reason `Cascade::new` gives.
    let zero = Bounded {
        value: 0.0,
        bound: 0.0,
    };
    let mut vehicles: Vec<Steady> = rows
        .iter()
        .map(|r| Steady {
            zeta_drift: zero,
            zeta_constant: zero,
            link_drift: vec![zero; r.links.len()],
            link_constant: vec![zero; r.links.len()],
        })
        .collect();
    let mut h: Vec<Vec<DVector<f64>>> = rows
        .iter()
        .map(|r| {
            r.links
                .iter()
                .map(|l| DVector::zeros(l.r0.nrows()))
                .collect()
        })
        .collect();
    for (i, r) in rows.iter().enumerate() {
        let solve = Solve::new(&r.t[0].1, i + 1)?;
        d.step(i, r, &solve, sigma1, None, &dims);
        let d_bound = d.own_bound(&dims);
        c.step(i, r, &solve, sigma0, Some((&d.value[i], &d_bound)), &dims);
        let (zd, zdb) = d.output(&r.zeta, &r.zeta0, sigma1, &dims);
        let (zc, zcb) = c.output(&r.zeta, &r.zeta0, sigma0, &dims);
        let v = &mut vehicles[i];
        v.zeta_drift = worst(&zd, &zdb);
        v.zeta_constant = worst(&zc, &zcb);
        for (k, l) in r.links.iter().enumerate() {
            let (hd, hdb) = d.output(&l.r, &l.r0, sigma1, &dims);
            let (hc, hcb) = c.output(&l.r, &l.r0, sigma0, &dims);
            v.link_drift[k] = worst(&hd, &hdb);
            v.link_constant[k] = worst(&hc, &hcb);
            for ((x, c), b) in h[i][k].iter_mut().zip(hc.iter()).zip(hcb.iter()) {
                *x = if c.abs() <= *b { 0.0 } else { *c };
            }
        }
    }
    Ok(SteadyState {
        vehicles,
        constant_state: c.value,
        h,
        rows,
    })
}

impl SteadyState {
    /// Whether the stationary variances of the first `upto` followers are zero without a
    /// solve: nothing any of their links gates has a mean that drifts or stays away from zero.
    pub fn variance_vanishes(&self, upto: usize) -> bool {
        let n = upto.min(self.vehicles.len());
        self.vehicles[..n]
            .iter()
            .all(|v| v.link_drift.iter().all(Bounded::is_zero))
            && self.h[..n]
                .iter()
                .flatten()
                .all(|h| h.iter().all(|x| *x == 0.0))
    }
}

/// Why the stationary covariance is not computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoStationary {
    #[error("vehicle {vehicle}: what link {link} gates drifts (a zero at z = 1 is missing), so the variance grows without bound")]
    Drift { vehicle: usize, link: usize },
    #[error("vehicles {i} and {j}: the pair's Stein equation is singular (the second moment does not converge)")]
    Singular { i: usize, j: usize },
}

/// The stationary variance of `ζ_i` for the first `upto` followers (module docs): exactly
/// zero when no link's gated mean has a constant part, else the pair Stein solves. Only
/// meaningful when every follower's second-moment radius is below 1.
pub fn stationary_variance(
    platoon: &LookAheadPlatoon,
    st: &SteadyState,
    upto: usize,
) -> Result<Vec<f64>, NoStationary> {
    let n = upto.min(st.rows.len());
    for (i, v) in st.vehicles.iter().take(n).enumerate() {
        if let Some(l) = v.link_drift.iter().position(|d| !d.is_zero()) {
            return Err(NoStationary::Drift {
                vehicle: i + 1,
                link: l,
            });
        }
    }
    if st.variance_vanishes(n) {
        return Ok(vec![0.0; n]);
    }
    let dims: Vec<usize> = platoon.vehicles[..n].iter().map(|v| v.n_x()).collect();
    let rows = &st.rows[..n];
    let mut p = Pairs::zeros(&dims);
    for i in 0..n {
        for j in 0..=i {
            let rest = sandwich(&rows[i].t, &p, &rows[j].t, Some((i, j)))
                + outcome_terms(platoon, rows, &p, &st.h, i, j, Some((i, j)));
            let mut op = rows[j].t[0].1.kronecker(&rows[i].t[0].1);
            for la in &rows[i].links {
                for lb in &rows[j].links {
                    let q = platoon.cov.get(la.id, lb.id);
                    if q != 0.0 {
                        let fa = &la.b * &la.r[0].1;
                        let fb = &lb.b * &lb.r[0].1;
                        op += q * fb.kronecker(&fa);
                    }
                }
            }
            let size = op.nrows();
            let lhs = DMatrix::identity(size, size) - op;
            let rhs = DVector::from_column_slice(rest.as_slice());
            let x = lhs
                .lu()
                .solve(&rhs)
                .ok_or(NoStationary::Singular { i: i + 1, j: j + 1 })?;
            let mut block = DMatrix::from_column_slice(dims[i], dims[j], x.as_slice());
            if i == j {
                block = (&block + block.transpose()) * 0.5;
            }
            p.set(i, j, block);
        }
    }
    Ok(rows
        .iter()
        .map(|r| sandwich(&r.zeta, &p, &r.zeta, None)[(0, 0)])
        .collect())
}
