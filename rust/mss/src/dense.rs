//! The paper's dense formulas, on the full platoon matrices of Lemma 1: the reference that
//! the structured path is checked against (property tests) and measured against
//! (benchmarks). Sizes grow as `(N n)²`, so these are for small platoons only.
//!
//! For a vector channel input `v_i` (strategy `hold-error-and-control` has two components),
//! one outcome `θ_i` multiplies every component, so `P_Θ` enters as the expanded matrix
//! with blocks `[P_Θ]_ij 1_{n_vi × n_vj}` (the paper writes `Θ_d = diag(θ_i)` as if `n_v = 1`).

use crate::platoon::Platoon;
use crate::spectral::{spectral_radius, NoConvergence};
use nalgebra::{DMatrix, DVector};

/// The platoon matrices of Lemma 1 (`lema_ss`).
#[derive(Debug, Clone)]
pub struct Lemma1 {
    pub a: DMatrix<f64>,
    pub b: DVector<f64>,
    pub cal_b: DMatrix<f64>,
    pub c_zeta: DMatrix<f64>,
    pub d_zeta: DVector<f64>,
    pub c_v: DMatrix<f64>,
    pub d_v: DVector<f64>,
    /// `P_Θ` expanded to the stacked channel input.
    pub p_theta_v: DMatrix<f64>,
    /// The stacked deterministic initial state `x(0)` (zero at rest).
    pub x0: DVector<f64>,
}

/// Where each block starts when blocks of sizes `dims` are stacked.
pub(crate) fn offsets(dims: &[usize]) -> Vec<usize> {
    dims.iter()
        .scan(0, |s, &d| {
            let o = *s;
            *s += d;
            Some(o)
        })
        .collect()
}

/// Assembles `A, B, calB, C_ζ, D_ζ, C_v, D_v` with `α_i` on the diagonal of `A` and
/// `γ_i = p_i B_i D_vi C_y,i-1` below it.
pub fn lemma1(platoon: &Platoon) -> Lemma1 {
    let n = platoon.len();
    let nx: Vec<usize> = platoon.vehicles().iter().map(|f| f.n_x()).collect();
    let nv: Vec<usize> = platoon.vehicles().iter().map(|f| f.n_v()).collect();
    let (ox, ov) = (offsets(&nx), offsets(&nv));
    let (tx, tv) = (nx.iter().sum::<usize>(), nv.iter().sum::<usize>());
    let mut a = DMatrix::zeros(tx, tx);
    let mut b = DVector::zeros(tx);
    let mut cal_b = DMatrix::zeros(tx, tv);
    let mut c_zeta = DMatrix::zeros(n, tx);
    let mut d_zeta = DVector::zeros(n);
    let mut c_v = DMatrix::zeros(tv, tx);
    let mut d_v = DVector::zeros(tv);
    let mut p_theta_v = DMatrix::zeros(tv, tv);
    for i in 0..n {
        let f = platoon.vehicle(i);
        let t = platoon.terms(i);
        a.view_mut((ox[i], ox[i]), (nx[i], nx[i]))
            .copy_from(&t.alpha);
        cal_b
            .view_mut((ox[i], ov[i]), (nx[i], nv[i]))
            .copy_from(&f.b);
        c_zeta.view_mut((i, ox[i]), (1, nx[i])).copy_from(&f.c_zeta);
        c_v.view_mut((ov[i], ox[i]), (nv[i], nx[i]))
            .copy_from(&f.c_v);
        if i == 0 {
            b.rows_mut(0, nx[0]).copy_from(&t.beta);
            d_zeta[0] = f.d_zeta;
            d_v.rows_mut(0, nv[0]).copy_from(&f.d_v);
        } else {
            let cy = &platoon.vehicle(i - 1).c_y;
            a.view_mut((ox[i], ox[i - 1]), (nx[i], nx[i - 1]))
                .copy_from(&(&t.beta * cy));
            c_zeta
                .view_mut((i, ox[i - 1]), (1, nx[i - 1]))
                .copy_from(&(cy * f.d_zeta));
            c_v.view_mut((ov[i], ox[i - 1]), (nv[i], nx[i - 1]))
                .copy_from(&(&f.d_v * cy));
        }
        for j in 0..n {
            let q = platoon.p_theta().get(i, j);
            p_theta_v.view_mut((ov[i], ov[j]), (nv[i], nv[j])).fill(q);
        }
    }
    let mut x0 = DVector::zeros(tx);
    for i in 0..n {
        x0.rows_mut(ox[i], nx[i])
            .copy_from(&platoon.initial_state(i));
    }
    Lemma1 {
        a,
        b,
        cal_b,
        c_zeta,
        d_zeta,
        c_v,
        d_v,
        p_theta_v,
        x0,
    }
}

impl Lemma1 {
    /// `Δ = (calB ⊗ calB) diag(vec P_Θ) (C_v ⊗ C_v)` (Theorem 1).
    pub fn delta(&self) -> DMatrix<f64> {
        let d = DMatrix::from_diagonal(&DVector::from_column_slice(self.p_theta_v.as_slice()));
        self.cal_b.kronecker(&self.cal_b) * d * self.c_v.kronecker(&self.c_v)
    }

    /// `A ⊗ A + Δ`.
    pub fn second_moment_operator(&self) -> DMatrix<f64> {
        self.a.kronecker(&self.a) + self.delta()
    }

    /// `ρ(A)` and `ρ(A ⊗ A + Δ)` from dense eigenvalues.
    pub fn radii(&self) -> Result<(f64, f64), NoConvergence> {
        Ok((
            spectral_radius(&self.a)?,
            spectral_radius(&self.second_moment_operator())?,
        ))
    }

    /// `M_11(1) = C_ζ (I - A)^-1 B + D_ζ` and `M_21(1) = C_v (I - A)^-1 B + D_v`.
    pub fn m_at_1(&self) -> Option<(DVector<f64>, DVector<f64>)> {
        let n = self.a.nrows();
        let x = (DMatrix::identity(n, n) - &self.a).lu().solve(&self.b)?;
        Some((&self.c_zeta * &x + &self.d_zeta, &self.c_v * &x + &self.d_v))
    }

    /// Corollary 1 with the Kronecker system: stationary `μ_ζ` and `diag P_ζ` for a ramp of
    /// slope `m0`, given that the platoon is MSS. `zero_mean_v` forces `μ_v = 0` (two zeros).
    pub fn stationary(&self, m0: f64, zero_mean_v: bool) -> Option<(DVector<f64>, DVector<f64>)> {
        let n = self.a.nrows();
        let lu = (DMatrix::identity(n, n) - &self.a).lu();
        let b2 = lu.solve(&lu.solve(&self.b)?)?;
        let mu_zeta = -(&self.c_zeta * &b2) * m0;
        let mu_v = if zero_mean_v {
            DVector::zeros(self.c_v.nrows())
        } else {
            -(&self.c_v * &b2) * m0
        };
        let s_mat = &self.cal_b
            * self.p_theta_v.component_mul(&(&mu_v * mu_v.transpose()))
            * self.cal_b.transpose();
        let s = DVector::from_column_slice(s_mat.as_slice());
        let l = self.second_moment_operator();
        let x = (DMatrix::identity(n * n, n * n) - l).lu().solve(&s)?;
        let p_x = DMatrix::from_column_slice(n, n, x.as_slice());
        let p_zeta = &self.c_zeta * p_x * self.c_zeta.transpose();
        Some((mu_zeta, p_zeta.diagonal()))
    }

    /// Lemma 2 with full matrices: `(E ζ(k), diag P_ζ(k))` for `k = 0..y0.len()-1`.
    pub fn moments(&self, y0: &[f64]) -> Vec<(DVector<f64>, DVector<f64>)> {
        let n = self.a.nrows();
        let mut mu = self.x0.clone();
        let mut p = DMatrix::zeros(n, n);
        let mut out = Vec::with_capacity(y0.len());
        for &y in y0 {
            let mu_z = &self.c_zeta * &mu + &self.d_zeta * y;
            let p_z = &self.c_zeta * &p * self.c_zeta.transpose();
            out.push((mu_z, p_z.diagonal()));
            let mu_v = &self.c_v * &mu + &self.d_v * y;
            let second_v = &self.c_v * &p * self.c_v.transpose() + &mu_v * mu_v.transpose();
            p = &self.a * &p * self.a.transpose()
                + &self.cal_b * self.p_theta_v.component_mul(&second_v) * self.cal_b.transpose();
            mu = &self.a * &mu + &self.b * y;
        }
        out
    }
}
