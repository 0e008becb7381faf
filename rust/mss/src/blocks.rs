//! Per-pair blocks `P_ij = Cov(x_i, x_j)` of the platoon state covariance, and block
//! `(i,j)` of the covariance map of Lemma 2 (`ec:varianza_estado_lg`).
//!
//! With `x̄_i(k+1) = α_i x̄_i + β_i C_y,i-1 x̄_{i-1} + B_i θ̄_i v_i` (Lemma 1), block `(i,j)` of
//! `A P A' + calB [P_Θ ∘ E(v v')] calB'` is
//!
//! ```text
//! α_i P_ij α_j' + q B_i C_vi P_ij C_vj' B_j'                              (self terms)
//!   + u1 (B_j D_vj)' + (B_i D_vi) u2' + q g_i g_j'                        (known terms)
//! u1 = p_j α_i s + q B_i C_vi s + σ (p_i p_j + q) B_i D_vi
//! u2 = p_i α_j r + q B_j C_vj r
//! ```
//!
//! with `q = [P_Θ]_ij`, `s = Cov(x_i, y_{j-1})`, `r = Cov(x_j, y_{i-1})`,
//! `σ = Cov(y_{i-1}, y_{j-1})` (zero where the predecessor is the deterministic leader),
//! `g_i = B_i μ_vi` and `β_i = p_i B_i D_vi`. So block `(i,j)` reads only blocks `(k,l)` with
//! `k <= i`, `l <= j`: the map is block triangular in lexicographic order.
//! [`crate::stationary`] uses that to solve for one block at a time, and [`crate::moments`]
//! to step all blocks in parallel.
//!
//! The kernels work on column-major slices with the sparsity of the realisations (companion
//! forms, memory states), since these products are the whole cost of a prediction.

use crate::platoon::Platoon;
use nalgebra::{DMatrix, DVector};

/// The blocks `P_ij`, `i <= j`, of a symmetric block matrix, stored by rows.
#[derive(Debug, Clone)]
pub struct SymBlocks {
    pub(crate) rows: Vec<Vec<DMatrix<f64>>>,
}

impl SymBlocks {
    pub fn zeros(dims: &[usize]) -> Self {
        let n = dims.len();
        let rows = (0..n)
            .map(|i| (i..n).map(|j| DMatrix::zeros(dims[i], dims[j])).collect())
            .collect();
        Self { rows }
    }

    pub fn len(&self) -> usize {
        self.rows.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// `P_ij` for `i <= j`.
    pub fn upper(&self, i: usize, j: usize) -> &DMatrix<f64> {
        &self.rows[i][j - i]
    }

    /// `P_ij` for any `i, j`.
    pub fn block(&self, i: usize, j: usize) -> DMatrix<f64> {
        if i <= j {
            self.upper(i, j).clone()
        } else {
            self.upper(j, i).transpose()
        }
    }
}

/// The position covariances every block update reads, for the blocks `i <= j`:
/// `pc[i][j-i] = P_ij C_y,j'` (= `Cov(x_i, y_j)`) and `cp[i][j-i] = P_ij' C_y,i'`
/// (= `Cov(x_j, y_i)`).
#[derive(Debug, Clone)]
pub(crate) struct PositionCov {
    pub pc: Vec<Vec<DVector<f64>>>,
    pub cp: Vec<Vec<DVector<f64>>>,
}

impl PositionCov {
    pub fn zeros(dims: &[usize]) -> Self {
        let n = dims.len();
        Self {
            pc: (0..n)
                .map(|i| (i..n).map(|_| DVector::zeros(dims[i])).collect())
                .collect(),
            cp: (0..n)
                .map(|i| (i..n).map(|j| DVector::zeros(dims[j])).collect())
                .collect(),
        }
    }

    /// `s = Cov(x_i, y_{j-1})` for block `(i,j)`, `j > 0`.
    pub fn s(&self, i: usize, j: usize) -> &DVector<f64> {
        if i < j {
            &self.pc[i][j - 1 - i]
        } else {
            // P_{i,i-1} C_y,i-1' = P_{i-1,i}' C_y,i-1'
            &self.cp[i - 1][1]
        }
    }

    /// `r = Cov(x_j, y_{i-1})` for block `(i,j)`, `i > 0`, `i <= j`.
    pub fn r(&self, i: usize, j: usize) -> &DVector<f64> {
        &self.cp[i - 1][j - (i - 1)]
    }

    /// `σ = Cov(y_{i-1}, y_{j-1})` for block `(i,j)`, `0 < i <= j`.
    pub fn sigma(&self, kernel: &Kernel, i: usize, j: usize) -> f64 {
        dot(&kernel.v[i - 1].c_y, self.pc[i - 1][j - i].as_slice())
    }
}

/// A matrix as its non-zero entries `(row, col, value)`.
type Sparse = Vec<(usize, usize, f64)>;

fn sparse(m: &DMatrix<f64>) -> Sparse {
    let mut out = Vec::new();
    for c in 0..m.ncols() {
        for r in 0..m.nrows() {
            if m[(r, c)] != 0.0 {
                out.push((r, c, m[(r, c)]));
            }
        }
    }
    out
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Per-vehicle data of the kernels.
#[derive(Debug, Clone)]
pub(crate) struct KernelVehicle {
    pub n: usize,
    pub nv: usize,
    pub p: f64,
    alpha: Sparse,
    b: Sparse,
    c_v: Sparse,
    pub c_y: Vec<f64>,
    /// `B_i D_vi`.
    bdv: Vec<f64>,
}

/// Reused buffers of the kernels, one per thread.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    tmp: Vec<f64>,
    cx: Vec<f64>,
    w: Vec<f64>,
    u1: Vec<f64>,
    u2: Vec<f64>,
    small: Vec<f64>,
}

fn zeroed(buf: &mut Vec<f64>, len: usize) -> &mut [f64] {
    buf.clear();
    buf.resize(len, 0.0);
    buf
}

/// The block-update kernels of a platoon.
#[derive(Debug, Clone)]
pub(crate) struct Kernel {
    pub v: Vec<KernelVehicle>,
}

impl KernelVehicle {
    /// The kernel data of `F_i` at arrival rate `p` (`α = A + p B C_v`): the platoon's `p_i`
    /// for Bernoulli links, one chain state's arrival probability for Markov ones.
    pub fn new(f: &crate::vehicle::VehicleModel, p: f64) -> Self {
        KernelVehicle {
            n: f.n_x(),
            nv: f.n_v(),
            p,
            alpha: sparse(&f.alpha(p)),
            b: sparse(&f.b),
            c_v: sparse(&f.c_v),
            c_y: f.c_y.iter().copied().collect(),
            bdv: (&f.b * &f.d_v).iter().copied().collect(),
        }
    }
}

impl KernelVehicle {
    /// `out = α m + p (B D_v) y`: the conditional mean of the next state given the state `m`
    /// and the predecessor position `y`.
    pub(crate) fn mean_step(&self, m: &[f64], y: f64, out: &mut [f64]) {
        apply(&self.alpha, m, out);
        if y != 0.0 {
            for r in 0..self.n {
                out[r] += self.p * self.bdv[r] * y;
            }
        }
    }

    /// `(B D_v)[r]`.
    pub(crate) fn bdv_at(&self, r: usize) -> f64 {
        self.bdv[r]
    }

    /// `out = B (C_v m + D_v y)`: what a delivered packet adds, for the state `m` and the
    /// predecessor position `y`.
    pub(crate) fn input_step(&self, m: &[f64], y: f64, sc: &mut Scratch, out: &mut [f64]) {
        let cv = zeroed(&mut sc.small, self.nv);
        apply(&self.c_v, m, cv);
        out.fill(0.0);
        for &(r, a, b) in &self.b {
            out[r] += b * cv[a];
        }
        for r in 0..self.n {
            out[r] += self.bdv[r] * y;
        }
    }
}

impl Kernel {
    pub fn new(platoon: &Platoon) -> Self {
        let v = (0..platoon.len())
            .map(|i| KernelVehicle::new(platoon.vehicle(i), platoon.p()[i]))
            .collect();
        Self { v }
    }

    /// `out = α_i X α_j' + q B_i C_vi X C_vj' B_j'` (column-major `n_i x n_j` slices).
    pub fn self_terms(
        &self,
        i: usize,
        j: usize,
        q: f64,
        x: &[f64],
        sc: &mut Scratch,
        out: &mut [f64],
    ) {
        self_terms(&self.v[i], &self.v[j], q, x, sc, out);
    }

    /// `out += u1 (B_j D_vj)' + (B_i D_vi) u2' + q g_i g_j'`: the terms of block `(i,j)`
    /// that do not involve `P_ij`, from `s`, `r`, `σ` and `g = B μ_v`.
    pub fn add_known(
        &self,
        i: usize,
        j: usize,
        q: f64,
        pos: Option<&PositionCov>,
        g_i: &[f64],
        g_j: &[f64],
        sc: &mut Scratch,
        out: &mut [f64],
    ) {
        let (s, r, sigma) = match pos {
            None => (None, None, 0.0),
            Some(pos) => (
                (j > 0).then(|| pos.s(i, j).as_slice()),
                (i > 0).then(|| pos.r(i, j).as_slice()),
                if i > 0 { pos.sigma(self, i, j) } else { 0.0 },
            ),
        };
        known_terms(&self.v[i], &self.v[j], q, s, r, sigma, g_i, g_j, sc, out);
    }

    /// `pc = P_ij C_y,j'` and `cp = P_ij' C_y,i'` for one block.
    pub fn position_cov(
        &self,
        i: usize,
        j: usize,
        p: &DMatrix<f64>,
        pc: &mut DVector<f64>,
        cp: &mut DVector<f64>,
    ) {
        let (ni, nj) = (self.v[i].n, self.v[j].n);
        let x = p.as_slice();
        pc.fill(0.0);
        for c in 0..nj {
            let w = self.v[j].c_y[c];
            if w != 0.0 {
                for r in 0..ni {
                    pc[r] += x[r + c * ni] * w;
                }
            }
        }
        for c in 0..nj {
            cp[c] = dot(&self.v[i].c_y, &x[c * ni..(c + 1) * ni]);
        }
    }
}

/// `y = M x` for a sparse `M`.
fn apply(m: &Sparse, x: &[f64], y: &mut [f64]) {
    y.fill(0.0);
    for &(r, c, val) in m {
        y[r] += val * x[c];
    }
}

/// `out = α_i X α_j' + q B_i C_vi X C_vj' B_j'` (column-major `n_i x n_j` slices).
pub(crate) fn self_terms(
    vi: &KernelVehicle,
    vj: &KernelVehicle,
    q: f64,
    x: &[f64],
    sc: &mut Scratch,
    out: &mut [f64],
) {
    let (ni, nj) = (vi.n, vj.n);
    let tmp = zeroed(&mut sc.tmp, ni * nj);
    // tmp = X α_j': column c gains α_j[c,k] X[:,k].
    for &(c, k, a) in &vj.alpha {
        let (dst, src) = (c * ni, k * ni);
        for r in 0..ni {
            tmp[dst + r] += a * x[src + r];
        }
    }
    // out = α_i tmp: row r gains α_i[r,k] tmp[k,:].
    out.fill(0.0);
    for &(r, k, a) in &vi.alpha {
        for c in 0..nj {
            out[r + c * ni] += a * tmp[k + c * ni];
        }
    }
    if q != 0.0 {
        // w = C_vi X C_vj' (n_vi x n_vj), through CX = C_vi X (n_vi x n_j).
        let cx = zeroed(&mut sc.cx, vi.nv * nj);
        for &(a, k, val) in &vi.c_v {
            for c in 0..nj {
                cx[a + c * vi.nv] += val * x[k + c * ni];
            }
        }
        let w = zeroed(&mut sc.w, vi.nv * vj.nv);
        for &(b, k, val) in &vj.c_v {
            for a in 0..vi.nv {
                w[a + b * vi.nv] += val * cx[a + k * vi.nv];
            }
        }
        for &(r, a, bi) in &vi.b {
            for &(c, b, bj) in &vj.b {
                out[r + c * ni] += q * bi * bj * w[a + b * vi.nv];
            }
        }
    }
}

/// `out += u1 (B_j D_vj)' + (B_i D_vi) u2' + q g_i g_j'`: the terms of block `(i,j)` that do
/// not involve `P_ij`, from `s = Cov(x_i, y_{j-1})` (`None` for `j = 0`), `r = Cov(x_j, y_{i-1})`
/// and `σ` (`None`/unused for `i = 0`), and `g = B μ_v`.
pub(crate) fn known_terms(
    vi: &KernelVehicle,
    vj: &KernelVehicle,
    q: f64,
    s: Option<&[f64]>,
    r: Option<&[f64]>,
    sigma: f64,
    g_i: &[f64],
    g_j: &[f64],
    sc: &mut Scratch,
    out: &mut [f64],
) {
    let (ni, nj) = (vi.n, vj.n);
    if q != 0.0 {
        for c in 0..nj {
            if g_j[c] != 0.0 {
                for r in 0..ni {
                    out[r + c * ni] += q * g_i[r] * g_j[c];
                }
            }
        }
    }
    if let Some(s) = s {
        let u1 = zeroed(&mut sc.u1, ni);
        apply(&vi.alpha, s, u1);
        for x in u1.iter_mut() {
            *x *= vj.p;
        }
        if q != 0.0 {
            let cs = zeroed(&mut sc.small, vi.nv);
            apply(&vi.c_v, s, cs);
            for &(r, a, b) in &vi.b {
                u1[r] += q * b * cs[a];
            }
        }
        if r.is_some() {
            let f = sigma * (vi.p * vj.p + q);
            for row in 0..ni {
                u1[row] += f * vi.bdv[row];
            }
        }
        for c in 0..nj {
            if vj.bdv[c] != 0.0 {
                for r in 0..ni {
                    out[r + c * ni] += u1[r] * vj.bdv[c];
                }
            }
        }
    }
    if let Some(rv) = r {
        let u2 = zeroed(&mut sc.u2, nj);
        apply(&vj.alpha, rv, u2);
        for x in u2.iter_mut() {
            *x *= vi.p;
        }
        if q != 0.0 {
            let cr = zeroed(&mut sc.small, vj.nv);
            apply(&vj.c_v, rv, cr);
            for &(c, b, val) in &vj.b {
                u2[c] += q * val * cr[b];
            }
        }
        for row in 0..ni {
            if vi.bdv[row] != 0.0 {
                for c in 0..nj {
                    out[row + c * ni] += vi.bdv[row] * u2[c];
                }
            }
        }
    }
}
