//! The Markov jump linear system on the full platoon matrices and the product chain: the
//! reference that the structured Markov results are checked against (tests) and measured
//! against (benchmarks). With per-link chains the mode is the joint state of all links,
//! `S^N` modes, and the second-moment operator has `S^N (N n)²` rows: small platoons only.
//!
//! `x(k+1) = (A_0 + Σ_i θ_i G_i) x + θ_1 g_l y_0(k)`, with `A_0 = diag(A_i)`,
//! `G_i = E_i B_i V_i` (`V_i` reads `C_vi x_i + D_vi C_y,i-1 x_{i-1}`) and `g_l = E_1 B_1 D_v1`.
//! Given the mode `σ`, the `θ_i` are independent Bernoulli(`a_i(σ_i)`); Costa, Fragoso and
//! Marques (2005), chapter 3: `Q_σ'(k+1) = Σ_σ p_σσ' E[M Q_σ M' | σ]`, raw moments, with the
//! leader carried as an extra coordinate.

use crate::platoon::Platoon;
use crate::spectral::{spectral_radius, NoConvergence};
use nalgebra::{DMatrix, DVector};
use platoon_channel::MarkovLinks;

/// The platoon as one MJLS over the product chain.
#[derive(Debug, Clone)]
pub struct DenseMjls {
    /// Per mode, the state of every link's chain.
    pub modes: Vec<Vec<usize>>,
    /// `p_σσ'` of the product chain.
    pub transition: DMatrix<f64>,
    /// The product chain's stationary distribution.
    pub stationary: Vec<f64>,
    pub a0: DMatrix<f64>,
    pub g: Vec<DMatrix<f64>>,
    pub g_leader: DVector<f64>,
    pub c_zeta: DMatrix<f64>,
    pub d_zeta: f64,
    /// `arrival[link][state]`.
    pub arrival: Vec<Vec<f64>>,
    /// The stacked deterministic initial state (zero at rest).
    pub x0: DVector<f64>,
}

impl DenseMjls {
    pub fn new(platoon: &Platoon, links: &MarkovLinks) -> Self {
        let n = platoon.len();
        let dims: Vec<usize> = platoon.vehicles().iter().map(|f| f.n_x()).collect();
        let off = crate::dense::offsets(&dims);
        let total: usize = dims.iter().sum();
        let mut a0 = DMatrix::zeros(total, total);
        let mut c_zeta = DMatrix::zeros(n, total);
        let mut g = Vec::with_capacity(n);
        let mut g_leader = DVector::zeros(total);
        for i in 0..n {
            let f = platoon.vehicle(i);
            a0.view_mut((off[i], off[i]), (dims[i], dims[i]))
                .copy_from(&f.a);
            c_zeta
                .view_mut((i, off[i]), (1, dims[i]))
                .copy_from(&f.c_zeta);
            // V_i: n_v x total.
            let mut v = DMatrix::zeros(f.n_v(), total);
            v.view_mut((0, off[i]), (f.n_v(), dims[i]))
                .copy_from(&f.c_v);
            if i > 0 {
                let prev = &platoon.vehicle(i - 1).c_y;
                c_zeta
                    .view_mut((i, off[i - 1]), (1, dims[i - 1]))
                    .copy_from(&(prev * f.d_zeta));
                v.view_mut((0, off[i - 1]), (f.n_v(), dims[i - 1]))
                    .copy_from(&(&f.d_v * prev));
            } else {
                g_leader
                    .rows_mut(off[0], dims[0])
                    .copy_from(&(&f.b * &f.d_v));
            }
            let mut gi = DMatrix::zeros(total, total);
            gi.view_mut((off[i], 0), (dims[i], total))
                .copy_from(&(&f.b * v));
            g.push(gi);
        }
        let s = links.chains[0].states();
        let (modes, transition, stationary) = if links.shared {
            let c = &links.chains[0];
            (
                (0..s).map(|st| vec![st; n]).collect(),
                c.transition().clone(),
                c.stationary().iter().copied().collect(),
            )
        } else {
            let count = s.pow(n as u32);
            let modes: Vec<Vec<usize>> = (0..count)
                .map(|mut idx| {
                    let mut m = vec![0; n];
                    for i in (0..n).rev() {
                        m[i] = idx % s;
                        idx /= s;
                    }
                    m
                })
                .collect();
            let t = DMatrix::from_fn(count, count, |a, b| {
                (0..n)
                    .map(|i| links.chains[i].transition()[(modes[a][i], modes[b][i])])
                    .product()
            });
            let pi = modes
                .iter()
                .map(|m| (0..n).map(|i| links.chains[i].stationary()[m[i]]).product())
                .collect();
            (modes, t, pi)
        };
        let mut x0 = DVector::zeros(total);
        for i in 0..n {
            x0.rows_mut(off[i], dims[i])
                .copy_from(&platoon.initial_state(i));
        }
        Self {
            x0,
            modes,
            transition,
            stationary,
            a0,
            g,
            g_leader,
            c_zeta,
            d_zeta: platoon.vehicle(0).d_zeta,
            arrival: links.arrival.clone(),
        }
    }

    fn rate(&self, mode: usize, i: usize) -> f64 {
        self.arrival[i][self.modes[mode][i]]
    }

    /// `E[A(Θ) | σ] = A_0 + Σ_i a_i(σ) G_i`.
    fn mean_matrix(&self, mode: usize) -> DMatrix<f64> {
        let mut a = self.a0.clone();
        for (i, g) in self.g.iter().enumerate() {
            a += g * self.rate(mode, i);
        }
        a
    }

    /// `ρ((P' ⊗ I) diag_σ E[A | σ])`.
    pub fn rho_mean(&self) -> Result<f64, NoConvergence> {
        let (m, d) = (self.modes.len(), self.a0.nrows());
        let mut op = DMatrix::zeros(m * d, m * d);
        for from in 0..m {
            let a = self.mean_matrix(from);
            for to in 0..m {
                let w = self.transition[(from, to)];
                if w != 0.0 {
                    op.view_mut((to * d, from * d), (d, d)).copy_from(&(&a * w));
                }
            }
        }
        spectral_radius(&op)
    }

    /// `ρ(Λ)`, `Λ = (P' ⊗ I) diag_σ(E[A ⊗ A | σ])`, on the full Kronecker coordinates.
    pub fn rho_variance(&self) -> Result<f64, NoConvergence> {
        let (m, d) = (self.modes.len(), self.a0.nrows());
        let dd = d * d;
        let mut op = DMatrix::zeros(m * dd, m * dd);
        for from in 0..m {
            let a = self.mean_matrix(from);
            let mut l = a.kronecker(&a);
            for (i, g) in self.g.iter().enumerate() {
                let p = self.rate(from, i);
                l += g.kronecker(g) * (p * (1.0 - p));
            }
            for to in 0..m {
                let w = self.transition[(from, to)];
                if w != 0.0 {
                    op.view_mut((to * dd, from * dd), (dd, dd))
                        .copy_from(&(&l * w));
                }
            }
        }
        spectral_radius(&op)
    }

    /// Lemma 2 on the product chain, raw per-mode moments: `(mean, variance)` of `ζ_i(k)`,
    /// step-major. The states at `x0`, chains stationary at `k = 0`.
    pub fn moments(&self, y0: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (m, d) = (self.modes.len(), self.a0.nrows());
        let n = self.c_zeta.nrows();
        // Augmented coordinates [x; y0]: the leader enters like a state.
        let aug = |mode: usize| -> (DMatrix<f64>, Vec<(f64, DMatrix<f64>)>) {
            let mut a = DMatrix::zeros(d, d + 1);
            a.view_mut((0, 0), (d, d))
                .copy_from(&self.mean_matrix(mode));
            a.view_mut((0, d), (d, 1))
                .copy_from(&(&self.g_leader * self.rate(mode, 0)));
            let noise = self
                .g
                .iter()
                .enumerate()
                .map(|(i, g)| {
                    let mut gt = DMatrix::zeros(d, d + 1);
                    gt.view_mut((0, 0), (d, d)).copy_from(g);
                    if i == 0 {
                        gt.view_mut((0, d), (d, 1)).copy_from(&self.g_leader);
                    }
                    let p = self.rate(mode, i);
                    (p * (1.0 - p), gt)
                })
                .collect();
            (a, noise)
        };
        let ops: Vec<_> = (0..m).map(aug).collect();
        let mut q: Vec<DVector<f64>> = (0..m).map(|s| &self.x0 * self.stationary[s]).collect();
        let xx = &self.x0 * self.x0.transpose();
        let mut big: Vec<DMatrix<f64>> = (0..m).map(|s| &xx * self.stationary[s]).collect();
        let mut cz = DMatrix::zeros(n, d + 1);
        cz.view_mut((0, 0), (n, d)).copy_from(&self.c_zeta);
        cz[(0, d)] = self.d_zeta;
        let (mut mean, mut var) = (Vec::new(), Vec::new());
        for (k, &y) in y0.iter().enumerate() {
            // Augmented per-mode moments.
            let mut total_m = DMatrix::zeros(d + 1, d + 1);
            let mut total_q = DVector::zeros(d + 1);
            let mut aug_m = Vec::with_capacity(m);
            let mut aug_q = Vec::with_capacity(m);
            for s in 0..m {
                let pr = self.stationary[s];
                let mut mm = DMatrix::zeros(d + 1, d + 1);
                mm.view_mut((0, 0), (d, d)).copy_from(&big[s]);
                mm.view_mut((0, d), (d, 1)).copy_from(&(&q[s] * y));
                mm.view_mut((d, 0), (1, d))
                    .copy_from(&(q[s].transpose() * y));
                mm[(d, d)] = pr * y * y;
                let mut qq = DVector::zeros(d + 1);
                qq.rows_mut(0, d).copy_from(&q[s]);
                qq[d] = pr * y;
                total_m += &mm;
                total_q += &qq;
                aug_m.push(mm);
                aug_q.push(qq);
            }
            let ez = &cz * &total_q;
            let ezz = &cz * &total_m * cz.transpose();
            for i in 0..n {
                mean.push(ez[i]);
                var.push(ezz[(i, i)] - ez[i] * ez[i]);
            }
            if k + 1 == y0.len() {
                break;
            }
            let mut nq = vec![DVector::zeros(d); m];
            let mut nb = vec![DMatrix::zeros(d, d); m];
            for from in 0..m {
                let (a, noise) = &ops[from];
                let mq = a * &aug_q[from];
                let mut mb = a * &aug_m[from] * a.transpose();
                for (w, g) in noise {
                    if *w != 0.0 {
                        mb += g * &aug_m[from] * g.transpose() * *w;
                    }
                }
                for to in 0..m {
                    let t = self.transition[(from, to)];
                    if t != 0.0 {
                        nq[to] += &mq * t;
                        nb[to] += &mb * t;
                    }
                }
            }
            q = nq;
            big = nb;
        }
        (mean, var)
    }
}
