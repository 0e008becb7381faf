//! Lemma 2 (`lema_statistics`) for look-ahead platoons, structured: the means per vehicle and
//! the centred second moments per vehicle pair, `P_ij = Cov(x_i, x_j)` for `j ≤ i`, stepped
//! without forming the platoon's matrices (docs/lookahead.md, "The exact moments").
//!
//! Write follower `i`'s equation (module docs of [`super`]) as
//!
//! ```text
//! x_i(k+1) = Σ_c T_ic x_c + U_i s_0(k) + Σ_{ℓ∈L(i)} (θ_ℓ − p_ℓ) B_ℓ r_ℓ(k)
//! r_ℓ(k)   = Σ_c R_ℓc x_c + R_ℓ0 s_0(k)          (what link ℓ gates: C_ℓ x_i + D_ℓ s_snd)
//! ```
//!
//! with `T_ii = α_i`, `T_ic` for the followers `c < i` it hears (`G_i S_c` from the radar
//! and `p_ℓ B_ℓ D_ℓ S_c` per link), `U_i` the same from the leader, `R_ℓi = C_ℓ` and
//! `R_ℓc = D_ℓ S_c` for its sender. `θ(k)` is independent of `X(k)`, so with `m = E x`,
//! `h_ℓ = E r_ℓ` and `P(c, d) = Cov(x_c, x_d)`:
//!
//! ```text
//! m_i(k+1)  = Σ_c T_ic m_c + U_i s_0
//! P_ij(k+1) = Σ_{c,d} T_ic P(c,d) T_jd'
//!           + Σ_{ℓ∈L(i), m∈L(j)} [Σ_Θ]_ℓm B_ℓ (h_ℓ h_m' + Σ_{c,d} R_ℓc P(c,d) R_md') B_m'
//! ```
//!
//! Every pair is needed: `P_ij` reads `P(c, d)` for the vehicles `c` and `d` hear, so the
//! covariance of any two followers enters, as in the paper's case. The outcome terms of a
//! pair `(i, j)`, `i ≠ j`, are there only when some link of `i` is correlated with some link
//! of `j`. Centred moments, as in [`super::Dense::moments`]: positions grow like `k`, and raw
//! second moments would cancel.

use super::LookAheadPlatoon;
use nalgebra::{DMatrix, DVector};

/// One vehicle's equation in the form of the module docs (0-based vehicle columns).
#[derive(Debug, Clone)]
pub(crate) struct Row {
    /// `(c, T_ic)`, `c` first the vehicle itself.
    pub t: Vec<(usize, DMatrix<f64>)>,
    /// `U_i`: from the leader's signals, `n_x × n_s0`.
    pub u: DMatrix<f64>,
    /// Per link of the vehicle: its index among all links, `B_ℓ`, `(c, R_ℓc)` and `R_ℓ0`.
    pub links: Vec<LinkRow>,
    /// `ζ_i = Σ_c (c, z_ic) x_c + z_0 s_0`.
    pub zeta: Vec<(usize, DMatrix<f64>)>,
    pub zeta0: DMatrix<f64>,
}

#[derive(Debug, Clone)]
pub(crate) struct LinkRow {
    pub id: usize,
    pub b: DMatrix<f64>,
    pub r: Vec<(usize, DMatrix<f64>)>,
    pub r0: DMatrix<f64>,
}

/// Adds `m` to column `c`'s entry of a sparse row.
fn add(row: &mut Vec<(usize, DMatrix<f64>)>, c: usize, m: DMatrix<f64>) {
    match row.iter_mut().find(|(k, _)| *k == c) {
        Some((_, x)) => *x += m,
        None => row.push((c, m)),
    }
}

/// The rows of every vehicle.
pub(crate) fn rows(platoon: &LookAheadPlatoon) -> Vec<Row> {
    let ns0 = platoon.leader_signals;
    platoon
        .vehicles
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let n = v.n_x();
            let mut t = vec![(i, platoon.alpha(i))];
            let mut u = DMatrix::zeros(n, ns0);
            // The radar: the predecessor's signals, on board.
            match i {
                0 => u += &v.g,
                _ => add(&mut t, i - 1, &v.g * &platoon.vehicles[i - 1].s),
            }
            let mut links = Vec::new();
            for (link, id) in v.links.iter().zip(platoon.links_of(i)) {
                let mut r = vec![(i, link.c.clone())];
                let mut r0 = DMatrix::zeros(link.c.nrows(), ns0);
                let bd = platoon.p[id] * &link.b * &link.d;
                match link.sender {
                    0 => {
                        u += &bd;
                        r0 = link.d.clone();
                    }
                    s => {
                        let sig = &platoon.vehicles[s - 1].s;
                        add(&mut t, s - 1, bd * sig);
                        add(&mut r, s - 1, &link.d * sig);
                    }
                }
                links.push(LinkRow {
                    id,
                    b: link.b.clone(),
                    r,
                    r0,
                });
            }
            let c_zeta = DMatrix::from_row_slice(1, n, v.c_zeta.as_slice());
            let d_zeta = DMatrix::from_row_slice(1, v.d_zeta.len(), v.d_zeta.as_slice());
            let (zeta, zeta0) = match i {
                0 => (vec![(0, c_zeta)], d_zeta),
                _ => (
                    vec![(i, c_zeta), (i - 1, d_zeta * &platoon.vehicles[i - 1].s)],
                    DMatrix::zeros(1, ns0),
                ),
            };
            Row {
                t,
                u,
                links,
                zeta,
                zeta0,
            }
        })
        .collect()
}

/// The pair blocks `P_ij`, `j ≤ i` (lower triangle, row by row).
#[derive(Debug, Clone)]
pub(crate) struct Pairs {
    blocks: Vec<Vec<DMatrix<f64>>>,
}

impl Pairs {
    pub fn zeros(dims: &[usize]) -> Self {
        Self {
            blocks: (0..dims.len())
                .map(|i| (0..=i).map(|j| DMatrix::zeros(dims[i], dims[j])).collect())
                .collect(),
        }
    }

    /// `P(c, d) = Cov(x_c, x_d)`, either order.
    pub fn get(&self, c: usize, d: usize) -> DMatrix<f64> {
        match c >= d {
            true => self.blocks[c][d].clone(),
            false => self.blocks[d][c].transpose(),
        }
    }

    pub fn set(&mut self, i: usize, j: usize, m: DMatrix<f64>) {
        self.blocks[i][j] = m;
    }
}

/// `Σ_{c∈a, d∈b} A_c P(c, d) B_d'`, leaving out `(skip_c, skip_d)`.
pub(crate) fn sandwich(
    a: &[(usize, DMatrix<f64>)],
    p: &Pairs,
    b: &[(usize, DMatrix<f64>)],
    skip: Option<(usize, usize)>,
) -> DMatrix<f64> {
    let mut out = DMatrix::zeros(a[0].1.nrows(), b[0].1.nrows());
    for (c, ac) in a {
        for (d, bd) in b {
            if skip != Some((*c, *d)) {
                out += ac * p.get(*c, *d) * bd.transpose();
            }
        }
    }
    out
}

/// `Σ_c M_c m_c + M_0 s_0`.
pub(crate) fn apply(
    row: &[(usize, DMatrix<f64>)],
    m: &[DVector<f64>],
    m0: &DMatrix<f64>,
    s0: &DVector<f64>,
) -> DVector<f64> {
    let mut out = m0 * s0;
    for (c, mc) in row {
        out += mc * &m[*c];
    }
    out
}

/// Lemma 2's moments of every `ζ_i(k)`, `k = 0..s0.len()`, from the deterministic state
/// `x0` (zero at rest, or a cruise equilibrium): `[k][i] = (mean, variance)`. The same
/// recursion as [`super::Dense::moments`], block by block (module docs).
pub fn predict(
    platoon: &LookAheadPlatoon,
    s0: &[DVector<f64>],
    x0: &[DVector<f64>],
) -> Vec<Vec<(f64, f64)>> {
    let rows = rows(platoon);
    let dims: Vec<usize> = platoon.vehicles.iter().map(|v| v.n_x()).collect();
    let mut m: Vec<DVector<f64>> = x0.to_vec();
    let mut p = Pairs::zeros(&dims);
    let mut next = Pairs::zeros(&dims);
    let tt: Vec<Vec<DMatrix<f64>>> = rows
        .iter()
        .map(|row| row.t.iter().map(|(_, t)| t.transpose()).collect())
        .collect();
    let mut out = Vec::with_capacity(s0.len());
    for s in s0 {
        out.push(
            rows.iter()
                .map(|r| {
                    let mean = apply(&r.zeta, &m, &r.zeta0, s)[0];
                    (mean, sandwich(&r.zeta, &p, &r.zeta, None)[(0, 0)])
                })
                .collect(),
        );
        let h: Vec<Vec<DVector<f64>>> = rows
            .iter()
            .map(|r| r.links.iter().map(|l| apply(&l.r, &m, &l.r0, s)).collect())
            .collect();
        step_pairs(platoon, &rows, &tt, &p, &mut next, &h);
        std::mem::swap(&mut p, &mut next);
        m = rows.iter().map(|r| apply(&r.t, &m, &r.u, s)).collect();
    }
    out
}

/// `m` zero with the shape `rows × cols`, reusing its storage when the shape is right.
fn zeroed(m: &mut DMatrix<f64>, rows: usize, cols: usize) {
    match m.shape() == (rows, cols) {
        true => m.fill(0.0),
        false => *m = DMatrix::zeros(rows, cols),
    }
}

/// Whether some link of `i` is correlated with some link of `j`.
fn correlated(platoon: &LookAheadPlatoon, rows: &[Row], i: usize, j: usize) -> bool {
    rows[i].links.iter().any(|a| {
        rows[j]
            .links
            .iter()
            .any(|b| platoon.cov.get(a.id, b.id) != 0.0)
    })
}

/// One step of the pair blocks (module docs): `next_ij = Σ_{c,d} T_ic P(c,d) T_jdᵀ` plus the
/// outcome terms, as `R_i(d) = Σ_c T_ic P(c,d)` once per vehicle `i` and `d ≤ i`, then
/// `next_ij = Σ_{d∈T_j} R_i(d) T_jdᵀ` (`tt` holds the `T_jdᵀ`): four block products per pair
/// of a two-link topology instead of eight, into storage reused from step to step. The rows
/// `i` are independent given `P`, and run in parallel; each block is computed by one thread
/// in a fixed order, so the result does not depend on the thread count.
fn step_pairs(
    platoon: &LookAheadPlatoon,
    rows: &[Row],
    tt: &[Vec<DMatrix<f64>>],
    p: &Pairs,
    next: &mut Pairs,
    h: &[Vec<DVector<f64>>],
) {
    use rayon::prelude::*;
    let dims: Vec<usize> = rows.iter().map(|row| row.u.nrows()).collect();
    next.blocks.par_iter_mut().enumerate().for_each_init(
        Vec::new,
        |r: &mut Vec<DMatrix<f64>>, (i, out)| {
            r.resize(i + 1, DMatrix::zeros(0, 0));
            for d in 0..=i {
                zeroed(&mut r[d], dims[i], dims[d]);
                for (c, t) in &rows[i].t {
                    match *c >= d {
                        true => r[d].gemm(1.0, t, &p.blocks[*c][d], 1.0),
                        // A sender c < d ≤ i: a few blocks per vehicle, not per pair.
                        false => r[d] += t * p.blocks[d][*c].transpose(),
                    }
                }
            }
            for (j, q) in out.iter_mut().enumerate() {
                zeroed(q, dims[i], dims[j]);
                for ((d, _), t) in rows[j].t.iter().zip(&tt[j]) {
                    q.gemm(1.0, &r[*d], t, 1.0);
                }
                if correlated(platoon, rows, i, j) {
                    *q += outcome_terms(platoon, rows, p, h, i, j, None);
                }
            }
        },
    );
}

/// The outcome terms of pair `(i, j)`:
/// `Σ_{ℓ∈L(i), m∈L(j)} [Σ_Θ]_ℓm B_ℓ (h_ℓ h_m' + Σ_{c,d} R_ℓc P(c,d) R_md') B_m'`, leaving
/// `skip` out of the sum over `(c, d)`.
pub(crate) fn outcome_terms(
    platoon: &LookAheadPlatoon,
    rows: &[Row],
    p: &Pairs,
    h: &[Vec<DVector<f64>>],
    i: usize,
    j: usize,
    skip: Option<(usize, usize)>,
) -> DMatrix<f64> {
    let mut out = DMatrix::zeros(platoon.vehicles[i].n_x(), platoon.vehicles[j].n_x());
    for (a, la) in rows[i].links.iter().enumerate() {
        for (b, lb) in rows[j].links.iter().enumerate() {
            let q = platoon.cov.get(la.id, lb.id);
            if q != 0.0 {
                let inner = &h[i][a] * h[j][b].transpose() + sandwich(&la.r, p, &lb.r, skip);
                out += q * &la.b * inner * lb.b.transpose();
            }
        }
    }
    out
}
