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
use crate::stationary::zeta_variance_and_scale;
use nalgebra::DVector;
use rayon::prelude::*;

/// Platoon length from which the covariance step runs on several threads.
const PARALLEL_FROM: usize = 24;

/// One predicted point: `E ζ_i(k)`, `Var ζ_i(k)`, and the sizes of the terms each was
/// computed from. A computed mean or variance is exact up to round-off relative to those sizes,
/// not to its own value, because the terms cancel: `ζ` is a difference of positions of order
/// `|y|`, and its variance a difference of position covariances. So the sizes say where a
/// mean is zero "up to round-off" and a variance is zero, that is, the point deterministic
/// (`platoon_sim::compare::Roundoff`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Point {
    pub mean: f64,
    pub variance: f64,
    /// `|C_ζi| (|E x_i| + sd x_i) + |D_ζi| (|E y_{i-1}| + sd y_{i-1})`, entrywise, with the
    /// standard deviations from the diagonal of the covariance: the size of the states and
    /// positions that `ζ_i(k)` is computed from, in the prediction and (to a few standard
    /// deviations) in every run.
    pub mean_scale: f64,
    /// The sum of the absolute values of the terms of `Var ζ_i(k)` (`C_ζ P C_ζ'` and the
    /// position covariances, entrywise).
    pub variance_scale: f64,
}

/// Predicted statistics of `ζ_i(k)`, `k = 0..steps-1`, stored step-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Moments {
    pub vehicles: usize,
    pub steps: usize,
    points: Vec<Point>,
}

impl Moments {
    /// Collects the rows of [`predict_each`].
    fn collect(
        vehicles: usize,
        steps: usize,
        each: impl FnOnce(&mut dyn FnMut(usize, &[Point])),
    ) -> Self {
        let mut points = Vec::with_capacity(steps * vehicles);
        each(&mut |_, row| points.extend_from_slice(row));
        Self {
            vehicles,
            steps: points.len() / vehicles.max(1),
            points,
        }
    }

    /// `E ζ_i(k)`, vehicle `i` 0-based.
    pub fn mean(&self, k: usize, i: usize) -> f64 {
        self.points[k * self.vehicles + i].mean
    }

    /// `Var ζ_i(k)`.
    pub fn variance(&self, k: usize, i: usize) -> f64 {
        self.points[k * self.vehicles + i].variance
    }

    /// The whole point, with its round-off scales.
    pub fn point(&self, k: usize, i: usize) -> &Point {
        &self.points[k * self.vehicles + i]
    }

    /// Multiplies every variance by `factor` (a deliberately wrong prediction, to measure how
    /// well a test of it against runs rejects it).
    pub fn scale_variance(&mut self, factor: f64) {
        for p in &mut self.points {
            p.variance *= factor;
            p.variance_scale *= factor;
        }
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
    check_predictable(platoon)?;
    Ok(Moments::collect(platoon.len(), y0.len(), |sink| {
        predict_each(platoon, &mut y0.iter().copied(), &mut |k, row| {
            sink(k, row);
            progress(k + 1);
        })
        .expect("checked above")
    }))
}

/// Lemma 2 step by step: `sink(k, points)` gets step `k`'s points, vehicles in order, as soon
/// as they are computed, for the leader positions `y0` (one per step, as many steps as it
/// gives). Memory does not grow with the steps.
pub fn predict_each(
    platoon: &Platoon,
    y0: &mut dyn Iterator<Item = f64>,
    sink: &mut dyn FnMut(usize, &[Point]),
) -> Result<(), crate::markov::MarkovError> {
    if let Some(links) = platoon.markov_links() {
        return crate::markov::predict_each(platoon, links, y0, sink);
    }
    predict_bernoulli(platoon, y0, sink);
    Ok(())
}

/// Whether [`predict`] can give the exact moments of this platoon (always, for Bernoulli
/// links; see [`crate::markov::check_exact`]).
pub fn check_predictable(platoon: &Platoon) -> Result<(), crate::markov::MarkovError> {
    platoon
        .markov_links()
        .map_or(Ok(()), crate::markov::check_exact)
}

/// `Σ_j |c_j| (|m_j| + sd_j)` over a state mean `m` and covariance `p`: the size of `c · x`'s
/// terms ([`Point::mean_scale`]).
pub(crate) fn abs_scale(c: &[f64], m: &[f64], p: &nalgebra::DMatrix<f64>) -> f64 {
    c.iter()
        .enumerate()
        .map(|(j, cj)| cj.abs() * (m[j].abs() + p[(j, j)].max(0.0).sqrt()))
        .sum()
}

fn predict_bernoulli(
    platoon: &Platoon,
    y0: &mut dyn Iterator<Item = f64>,
    sink: &mut dyn FnMut(usize, &[Point]),
) {
    let n = platoon.len();
    let kernel = Kernel::new(platoon);
    let dims: Vec<usize> = (0..n).map(|i| platoon.vehicle(i).n_x()).collect();
    let mut p = SymBlocks::zeros(&dims);
    let mut next = SymBlocks::zeros(&dims);
    let mut pos = PositionCov::zeros(&dims);
    let mut m: Vec<DVector<f64>> = dims.iter().map(|&d| DVector::zeros(d)).collect();
    let mut row = vec![Point::default(); n];
    let mut y_prev = vec![0.0; n];
    let mut g: Vec<Vec<f64>> = dims.iter().map(|&d| vec![0.0; d]).collect();
    let p_theta = platoon.p_theta();
    // Below this many vehicles a step is too little work to share between threads; the
    // result is the same either way (each block is computed by the same code).
    let parallel = n >= PARALLEL_FROM;

    let mut y0 = y0.peekable();
    let mut k = 0;
    while let Some(y0k) = y0.next() {
        // Means at step k: ȳ_{i-1}, μ_ζ, and g_i = B_i μ_vi.
        for i in 0..n {
            let f = platoon.vehicle(i);
            y_prev[i] = if i == 0 {
                y0k
            } else {
                platoon.vehicle(i - 1).c_y.dot(&m[i - 1].transpose())
            };
            row[i].mean = f.c_zeta.dot(&m[i].transpose()) + f.d_zeta * y_prev[i];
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
            let f = platoon.vehicle(i);
            (row[i].variance, row[i].variance_scale) =
                zeta_variance_and_scale(&kernel, platoon, &p, &pos, i);
            let sd_prev = if i == 0 {
                0.0
            } else {
                pos.sigma(&kernel, i, i).max(0.0).sqrt()
            };
            row[i].mean_scale = abs_scale(f.c_zeta.as_slice(), m[i].as_slice(), p.upper(i, i))
                + f.d_zeta.abs() * (y_prev[i].abs() + sd_prev);
        }
        sink(k, &row);
        if y0.peek().is_none() {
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
        k += 1;
    }
}
