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
    /// For each `c ≠ i` of `t` (in its order), `U_ic` with `T_ic = U_ic S_c`: every input from
    /// a follower ahead enters through its signals.
    pub f: Vec<DMatrix<f64>>,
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
            let mut f: Vec<(usize, DMatrix<f64>)> = Vec::new();
            let mut u = DMatrix::zeros(n, ns0);
            // The radar: the predecessor's signals, on board.
            match i {
                0 => u += &v.g,
                _ => {
                    add(&mut t, i - 1, &v.g * &platoon.vehicles[i - 1].s);
                    add(&mut f, i - 1, v.g.clone());
                }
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
                        add(&mut t, s - 1, &bd * sig);
                        add(&mut f, s - 1, bd);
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
            debug_assert!(t[1..].iter().zip(&f).all(|(a, b)| a.0 == b.0));
            Row {
                t,
                f: f.into_iter().map(|(_, m)| m).collect(),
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
    let n = platoon.vehicles.len();
    let all = predict_points(platoon, s0, x0);
    (0..all.steps)
        .map(|k| {
            (0..n)
                .map(|i| {
                    let p = all.point(k, i);
                    (p.mean, p.variance)
                })
                .collect()
        })
        .collect()
}

/// [`predict`] with each point's round-off scales ([`crate::Point`]), which the comparison
/// with runs needs: `mean_scale` the size of the states and signals `ζ_i` is computed from
/// ([`mean_scale`]); `variance_scale = Σ_{c,d} |z_ic| |P(c, d)| |z_id|ᵀ`, the sum of the
/// absolute values of the terms of `Var ζ_i`.
pub fn predict_points(
    platoon: &LookAheadPlatoon,
    s0: &[DVector<f64>],
    x0: &[DVector<f64>],
) -> crate::Moments {
    let rows = rows(platoon);
    let dims: Vec<usize> = platoon.vehicles.iter().map(|v| v.n_x()).collect();
    let mut m: Vec<DVector<f64>> = x0.to_vec();
    let mut p = Pairs::zeros(&dims);
    let mut next = Pairs::zeros(&dims);
    let st = Step::new(platoon, &rows);
    let mut out = Vec::with_capacity(s0.len() * rows.len());
    for s in s0 {
        out.extend(rows.iter().map(|r| crate::Point {
            mean: apply(&r.zeta, &m, &r.zeta0, s)[0],
            variance: sandwich(&r.zeta, &p, &r.zeta, None)[(0, 0)],
            mean_scale: mean_scale(r, &m, &p, s),
            variance_scale: variance_scale(r, &p),
        }));
        let h: Vec<Vec<DVector<f64>>> = rows
            .iter()
            .map(|r| r.links.iter().map(|l| apply(&l.r, &m, &l.r0, s)).collect())
            .collect();
        step_pairs(platoon, &rows, &st, &p, &mut next, &h);
        std::mem::swap(&mut p, &mut next);
        m = rows.iter().map(|r| apply(&r.t, &m, &r.u, s)).collect();
    }
    crate::Moments::from_points(rows.len(), out)
}

/// `Σ_c ‖z_c‖₁ (‖m_c‖∞ + max sd x_c) + ‖z_0‖₁ ‖s_0‖∞` ([`predict_points`]): the size of
/// every state `ζ_i` is computed from, not only of the entries it reads. A computed position
/// carries the rounding of every term that moved it (`v dt`, the held values), and a cruise
/// start carries the rounding of its steady-state solve, of the size of the speeds, even where
/// the positions themselves are near zero (the presets' frame puts a cruising platoon at 0).
fn mean_scale(r: &Row, m: &[DVector<f64>], p: &Pairs, s0: &DVector<f64>) -> f64 {
    let mut out = 0.0;
    for (c, z) in &r.zeta {
        let pc = &p.blocks[*c][*c];
        let size = m[*c].amax()
            + (0..pc.nrows())
                .map(|k| pc[(k, k)].max(0.0).sqrt())
                .fold(0.0, f64::max);
        out += z.iter().map(|x| x.abs()).sum::<f64>() * size;
    }
    out + r.zeta0.iter().map(|x| x.abs()).sum::<f64>() * s0.amax()
}

/// `Σ_{c,d} |z_c| |P(c, d)| |z_d|ᵀ` ([`predict_points`]).
fn variance_scale(r: &Row, p: &Pairs) -> f64 {
    let abs: Vec<(usize, DMatrix<f64>)> = r.zeta.iter().map(|(c, z)| (*c, z.abs())).collect();
    let mut out = 0.0;
    for (c, a) in &abs {
        for (d, b) in &abs {
            out += (a * p.get(*c, *d).abs() * b.transpose())[(0, 0)];
        }
    }
    out
}

/// `m` zero with the shape `rows × cols`, reusing its storage when the shape is right.
/// `m` of the shape `rows × cols`, its entries left as they are when it already has it (the
/// caller overwrites every one).
fn shaped(m: &mut DMatrix<f64>, rows: usize, cols: usize) {
    if m.shape() != (rows, cols) {
        *m = DMatrix::zeros(rows, cols);
    }
}

/// `S_c P(c, d)` into `sp`, `S_c` picking rows `idx`: rows of `P(c, d)` for `c ≥ d`, else
/// columns of the stored `P(d, c)` (contiguous), column-major.
fn gather_rows(sp: &mut DMatrix<f64>, p: &Pairs, c: usize, d: usize, idx: &[usize]) {
    let nk = idx.len();
    let out = sp.as_mut_slice();
    if c >= d {
        let b = &p.blocks[c][d];
        let (rows, bs) = (b.nrows(), b.as_slice());
        for (col, oc) in out.chunks_exact_mut(nk.max(1)).enumerate().take(b.ncols()) {
            for (o, &row) in oc.iter_mut().zip(idx) {
                *o = bs[row + col * rows];
            }
        }
    } else {
        let b = &p.blocks[d][c];
        let (rows, bs) = (b.nrows(), b.as_slice());
        for (k, &row) in idx.iter().enumerate() {
            for (col, x) in bs[row * rows..(row + 1) * rows].iter().enumerate() {
                out[k + col * nk] = *x;
            }
        }
    }
}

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

/// The rows a signal matrix `S` picks, when each of its rows is a unit row (Plexe's
/// `[y, v, u]`): then `S X` is a gather of rows, no product.
fn selector(s: &DMatrix<f64>) -> Option<Vec<usize>> {
    (0..s.nrows())
        .map(|r| {
            let row = s.row(r);
            let ones: Vec<usize> = (0..row.len()).filter(|&c| row[c] != 0.0).collect();
            (ones.len() == 1 && row[ones[0]] == 1.0).then(|| ones[0])
        })
        .collect()
}

/// What the pair step needs of the platoon, once: the transposes `T_jdᵀ` and `U_jdᵀ`, and each
/// follower's signal selector.
pub(crate) struct Step {
    tt: Vec<Vec<DMatrix<f64>>>,
    ft: Vec<Vec<DMatrix<f64>>>,
    sel: Vec<Option<Vec<usize>>>,
    /// `α_i`'s nonzeros where at most half its entries are nonzero (the presets' memories and
    /// plant rows): products by it then cost its nonzeros.
    sparse: Vec<Option<Sparse>>,
}

/// A matrix's nonzeros by row (compressed rows), columns ascending within a row, and by column
/// as the span of rows each nonzero column covers. Each entry of a product by it is summed in
/// the order of the column-major loop it replaces (`0 + v₁x₁ + v₂x₂ + …`, columns ascending;
/// within a span the zeros add `±0`, which leaves a sum that started at `+0` unchanged), so the
/// sums are bit for bit those of the dense product over the zeros left out.
pub(crate) struct Sparse {
    /// Row `r`'s entries are `starts[r]..starts[r + 1]`.
    starts: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
    /// `(c, lo, hi)`: column `c`'s nonzeros are within rows `lo..hi`.
    spans: Vec<(usize, usize, usize)>,
    /// The matrix, column-major.
    dense: Vec<f64>,
}

/// Whether the pair step takes the sparse products for follower `i` (for the tests that must
/// reach them).
#[cfg(test)]
pub(crate) fn sparse_alpha(platoon: &LookAheadPlatoon, i: usize) -> bool {
    nonzeros(&platoon.alpha(i)).is_some()
}

/// The nonzeros of `m`, where they are at most half of it.
fn nonzeros(m: &DMatrix<f64>) -> Option<Sparse> {
    let mut sp = Sparse {
        starts: vec![0],
        cols: Vec::new(),
        vals: Vec::new(),
        spans: Vec::new(),
        dense: m.as_slice().to_vec(),
    };
    for r in 0..m.nrows() {
        for c in 0..m.ncols() {
            if m[(r, c)] != 0.0 {
                sp.cols.push(c);
                sp.vals.push(m[(r, c)]);
            }
        }
        sp.starts.push(sp.cols.len());
    }
    for c in 0..m.ncols() {
        let nz: Vec<usize> = (0..m.nrows()).filter(|&r| m[(r, c)] != 0.0).collect();
        if let (Some(&lo), Some(&hi)) = (nz.first(), nz.last()) {
            sp.spans.push((c, lo, hi + 1));
        }
    }
    (2 * sp.vals.len() <= m.len()).then_some(sp)
}

/// `out = α X`, `α` sparse: column by column over the column-major storage (nalgebra's
/// two-index access cost most of the pair step), each column of `out` the sum of `α`'s
/// nonzero column spans, contiguous, times one entry of `X`.
fn set_sparse_left(out: &mut DMatrix<f64>, a: &Sparse, x: &DMatrix<f64>) {
    let (rows, xrows) = (a.starts.len() - 1, x.nrows());
    shaped(out, rows, x.ncols());
    out.fill(0.0);
    if rows == 0 || xrows == 0 {
        return;
    }
    for (oc, xc) in out
        .as_mut_slice()
        .chunks_exact_mut(rows)
        .zip(x.as_slice().chunks_exact(xrows))
    {
        for &(c, lo, hi) in &a.spans {
            let xv = xc[c];
            let col = &a.dense[c * rows + lo..c * rows + hi];
            for (o, v) in oc[lo..hi].iter_mut().zip(col) {
                *o += v * xv;
            }
        }
    }
}

/// `out += A B` for a thin `A` (`n × k`, `k` a sender's few signals), as `k` contiguous
/// column updates per column of `out`: `out[:, j] += A[:, l] B[l, j]`, `l` ascending. That is
/// the order and rounding of nalgebra's own `gemm(1, A, B, 1)` at this size (column by column,
/// `y ← (1·b_lj) a_l + 1·y`), without its generic dispatch, which cost a quarter of the step.
fn add_thin(out: &mut DMatrix<f64>, a: &DMatrix<f64>, b: &DMatrix<f64>) {
    let (n, k) = a.shape();
    debug_assert_eq!((out.nrows(), out.ncols()), (n, b.ncols()));
    debug_assert_eq!(b.nrows(), k);
    if n == 0 || k == 0 {
        return;
    }
    let (asl, bsl) = (a.as_slice(), b.as_slice());
    for (oc, bc) in out
        .as_mut_slice()
        .chunks_exact_mut(n)
        .zip(bsl.chunks_exact(k))
    {
        for (l, &bl) in bc.iter().enumerate() {
            for (o, x) in oc.iter_mut().zip(&asl[l * n..(l + 1) * n]) {
                *o += x * bl;
            }
        }
    }
}

/// `out = X αᵀ`, `α` sparse: column `r` of `out` is `Σ_c α_rc` times column `c` of `X`, both
/// contiguous, columns `c` ascending.
fn set_sparse_right(out: &mut DMatrix<f64>, x: &DMatrix<f64>, a: &Sparse) {
    let rows = x.nrows();
    shaped(out, rows, a.starts.len() - 1);
    let (os, xs) = (out.as_mut_slice(), x.as_slice());
    for (r, oc) in os.chunks_exact_mut(rows.max(1)).enumerate() {
        oc.fill(0.0);
        for k in a.starts[r]..a.starts[r + 1] {
            let (v, c) = (a.vals[k], a.cols[k]);
            for (o, x) in oc.iter_mut().zip(&xs[c * rows..(c + 1) * rows]) {
                *o += v * x;
            }
        }
    }
}

impl Step {
    pub fn new(platoon: &LookAheadPlatoon, rows: &[Row]) -> Self {
        Self {
            tt: rows
                .iter()
                .map(|row| row.t.iter().map(|(_, t)| t.transpose()).collect())
                .collect(),
            ft: rows
                .iter()
                .map(|row| row.f.iter().map(|f| f.transpose()).collect())
                .collect(),
            sel: platoon.vehicles.iter().map(|v| selector(&v.s)).collect(),
            sparse: rows.iter().map(|row| nonzeros(&row.t[0].1)).collect(),
        }
    }
}

/// One thread's scratch: `R_i(d)` for every `d ≤ i`, and two gathers.
#[derive(Default)]
struct Scratch {
    r: Vec<DMatrix<f64>>,
    sp: DMatrix<f64>,
    rs: DMatrix<f64>,
}

/// One step of the pair blocks (module docs): `next_ij = Σ_{c,d} T_ic P(c,d) T_jdᵀ` plus the
/// outcome terms, as `R_i(d) = Σ_c T_ic P(c,d)` once per vehicle `i` and `d ≤ i`, then
/// `next_ij = Σ_{d∈T_j} R_i(d) T_jdᵀ`, into storage reused from step to step. Where a sender's
/// signals pick states (`S_c` a selector), `T_ic P = U_ic (S_c P)` and `R S_dᵀ U_jdᵀ` gather
/// rows and columns instead of multiplying by `S`: per pair of a two-link topology, two
/// `n × n × n` products and two `n × n_s × n` ones. The rows `i` are independent given `P`,
/// and run in parallel; each block is computed by one thread in a fixed order, so the result
/// does not depend on the thread count.
fn step_pairs(
    platoon: &LookAheadPlatoon,
    rows: &[Row],
    st: &Step,
    p: &Pairs,
    next: &mut Pairs,
    h: &[Vec<DVector<f64>>],
) {
    use rayon::prelude::*;
    let dims: Vec<usize> = rows.iter().map(|row| row.u.nrows()).collect();
    next.blocks.par_iter_mut().enumerate().for_each_init(
        Scratch::default,
        |w: &mut Scratch, (i, out)| {
            w.r.resize(i + 1, DMatrix::zeros(0, 0));
            for d in 0..=i {
                let mut r = std::mem::take(&mut w.r[d]);
                // c = i: α_i P(i, d).
                match &st.sparse[i] {
                    Some(a) => set_sparse_left(&mut r, a, &p.blocks[i][d]),
                    None => {
                        zeroed(&mut r, dims[i], dims[d]);
                        r.gemm(1.0, &rows[i].t[0].1, &p.blocks[i][d], 1.0)
                    }
                }
                for ((c, t), f) in rows[i].t[1..].iter().zip(&rows[i].f) {
                    match &st.sel[*c] {
                        Some(idx) => {
                            // S_c P(c, d): rows idx of P(c, d) (stored as P(d, c)ᵀ for c < d).
                            shaped(&mut w.sp, idx.len(), dims[d]);
                            gather_rows(&mut w.sp, p, *c, d, idx);
                            add_thin(&mut r, f, &w.sp);
                        }
                        None => match *c >= d {
                            true => r.gemm(1.0, t, &p.blocks[*c][d], 1.0),
                            false => r += t * p.blocks[d][*c].transpose(),
                        },
                    }
                }
                w.r[d] = r;
            }
            for (j, q) in out.iter_mut().enumerate() {
                match &st.sparse[j] {
                    Some(a) => set_sparse_right(q, &w.r[j], a),
                    None => {
                        zeroed(q, dims[i], dims[j]);
                        q.gemm(1.0, &w.r[j], &st.tt[j][0], 1.0)
                    }
                }
                for (k, (d, _)) in rows[j].t.iter().enumerate().skip(1) {
                    match &st.sel[*d] {
                        Some(idx) => {
                            // R_i(d) S_dᵀ: columns idx of R_i(d).
                            let r = &w.r[*d];
                            shaped(&mut w.rs, dims[i], idx.len());
                            let n = dims[i];
                            for (kk, &col) in idx.iter().enumerate() {
                                w.rs.as_mut_slice()[kk * n..(kk + 1) * n]
                                    .copy_from_slice(&r.as_slice()[col * n..(col + 1) * n]);
                            }
                            add_thin(q, &w.rs, &st.ft[j][k - 1]);
                        }
                        None => q.gemm(1.0, &w.r[*d], &st.tt[j][k], 1.0),
                    }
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
