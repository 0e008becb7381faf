//! The exact mean and variance of every tracking error over time (Lemma 2,
//! `lema_statistics`), for any deterministic leader trajectory `y_0(k)`:
//!
//! ```text
//! μ_x(k+1) = A μ_x(k) + B y_0(k)                                     (ec:media_estado_lg)
//! P_x(k+1) = A P_x A' + B [P_Θ ∘ (P_v(k) + μ_v μ_v')] B'             (ec:varianza_estado_lg)
//! ```
//!
//! The mean runs vehicle by vehicle down the bidiagonal `A`; the covariance is stepped
//! block by block ([`crate::blocks`]), rows in parallel, in `O(N² n³)` per step instead of
//! the `O((N n)³)` of the dense form. All states start at zero.

use crate::blocks::{Kernel, PositionCov, Scratch, SymBlocks};
use crate::platoon::Platoon;
use crate::stationary::zeta_variance;
use nalgebra::DVector;
use rayon::prelude::*;

/// Platoon length from which the covariance step runs on several threads.
const PARALLEL_FROM: usize = 24;

/// Predicted statistics of `ζ_i(k)`, `k = 0..steps-1`, stored step-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Moments {
    pub vehicles: usize,
    pub steps: usize,
    mean: Vec<f64>,
    variance: Vec<f64>,
}

impl Moments {
    /// From step-major `mean[k * vehicles + i]` and `variance[..]`.
    pub(crate) fn from_parts(
        vehicles: usize,
        steps: usize,
        mean: Vec<f64>,
        variance: Vec<f64>,
    ) -> Self {
        Self {
            vehicles,
            steps,
            mean,
            variance,
        }
    }

    /// `E ζ_i(k)`, vehicle `i` 0-based.
    pub fn mean(&self, k: usize, i: usize) -> f64 {
        self.mean[k * self.vehicles + i]
    }

    /// `Var ζ_i(k)`.
    /// Multiplies every variance by `factor` (a deliberately wrong prediction, to measure how
    /// well a test of it against runs rejects it).
    pub fn scale_variance(&mut self, factor: f64) {
        for v in &mut self.variance {
            *v *= factor;
        }
    }

    pub fn variance(&self, k: usize, i: usize) -> f64 {
        self.variance[k * self.vehicles + i]
    }
}

/// Lemma 2 for the leader trajectory `y0[k]`, `k = 0..y0.len()-1`. `progress` is called
/// with the number of completed steps. For Markov-modulated links this is
/// [`crate::markov::predict`], which refuses platoons whose exact moments are too large.
pub fn predict(
    platoon: &Platoon,
    y0: &[f64],
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Moments, crate::markov::MarkovError> {
    if let Some(links) = platoon.markov_links() {
        return crate::markov::predict(platoon, links, y0, progress);
    }
    Ok(predict_bernoulli(platoon, y0, progress))
}

/// Whether [`predict`] can give the exact moments of this platoon (always, for Bernoulli
/// links; see [`crate::markov::check_exact`]).
pub fn check_predictable(platoon: &Platoon) -> Result<(), crate::markov::MarkovError> {
    platoon
        .markov_links()
        .map_or(Ok(()), crate::markov::check_exact)
}

fn predict_bernoulli(platoon: &Platoon, y0: &[f64], progress: &(dyn Fn(usize) + Sync)) -> Moments {
    let n = platoon.len();
    let steps = y0.len();
    let kernel = Kernel::new(platoon);
    let dims: Vec<usize> = (0..n).map(|i| platoon.vehicle(i).n_x()).collect();
    let mut p = SymBlocks::zeros(&dims);
    let mut next = SymBlocks::zeros(&dims);
    let mut pos = PositionCov::zeros(&dims);
    let mut m: Vec<DVector<f64>> = dims.iter().map(|&d| DVector::zeros(d)).collect();
    let mut mean = vec![f64::NAN; steps * n];
    let mut variance = vec![f64::NAN; steps * n];
    let mut y_prev = vec![0.0; n];
    let mut g: Vec<Vec<f64>> = dims.iter().map(|&d| vec![0.0; d]).collect();
    let p_theta = platoon.p_theta();
    // Below this many vehicles a step is too little work to share between threads; the
    // result is the same either way (each block is computed by the same code).
    let parallel = n >= PARALLEL_FROM;

    for k in 0..steps {
        // Means at step k: ȳ_{i-1}, μ_ζ, and g_i = B_i μ_vi.
        for i in 0..n {
            let f = platoon.vehicle(i);
            y_prev[i] = if i == 0 {
                y0[k]
            } else {
                platoon.vehicle(i - 1).c_y.dot(&m[i - 1].transpose())
            };
            mean[k * n + i] = f.c_zeta.dot(&m[i].transpose()) + f.d_zeta * y_prev[i];
            let mu_v = &f.c_v * &m[i] + &f.d_v * y_prev[i];
            g[i].copy_from_slice((&f.b * mu_v).as_slice());
        }
        // Position covariances of P(k), then the tracking-error variances.
        let position_row =
            |(i, (pc, cp)): (usize, (&mut Vec<DVector<f64>>, &mut Vec<DVector<f64>>))| {
                for off in 0..pc.len() {
                    kernel.position_cov(
                        i,
                        i + off,
                        p.upper(i, i + off),
                        &mut pc[off],
                        &mut cp[off],
                    );
                }
            };
        if parallel {
            pos.pc
                .par_iter_mut()
                .zip(pos.cp.par_iter_mut())
                .enumerate()
                .for_each(position_row);
        } else {
            pos.pc
                .iter_mut()
                .zip(pos.cp.iter_mut())
                .enumerate()
                .for_each(position_row);
        }
        for i in 0..n {
            variance[k * n + i] = zeta_variance(&kernel, platoon, &p, &pos, i);
        }
        if k + 1 == steps {
            progress(k + 1);
            break;
        }
        // Covariance at step k+1, rows in parallel.
        let step_row = |sc: &mut Scratch, (i, row): (usize, &mut Vec<nalgebra::DMatrix<f64>>)| {
            for (off, out) in row.iter_mut().enumerate() {
                let j = i + off;
                let q = p_theta[(i, j)];
                kernel.self_terms(i, j, q, p.upper(i, j).as_slice(), sc, out.as_mut_slice());
                kernel.add_known(i, j, q, Some(&pos), &g[i], &g[j], sc, out.as_mut_slice());
            }
        };
        if parallel {
            next.rows
                .par_iter_mut()
                .enumerate()
                .for_each_init(Scratch::default, step_row);
        } else {
            let mut sc = Scratch::default();
            next.rows
                .iter_mut()
                .enumerate()
                .for_each(|x| step_row(&mut sc, x));
        }
        std::mem::swap(&mut p, &mut next);
        // Means at step k+1.
        for i in 0..n {
            let t = platoon.terms(i);
            m[i] = &t.alpha * &m[i] + &t.beta * y_prev[i];
        }
        progress(k + 1);
    }
    Moments {
        vehicles: n,
        steps,
        mean,
        variance,
    }
}
