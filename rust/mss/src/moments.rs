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

    /// Moments from their points, step-major (`points[k * vehicles + i]`): predictions
    /// assembled from others, such as the mixture over runs of the leader-conditional ones.
    pub fn from_points(vehicles: usize, points: Vec<Point>) -> Self {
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

/// About how many bytes [`predict`] holds for the first `k` vehicles of `platoon`, whatever
/// the horizon (the steps stream): the pair blocks of the covariance at two steps, their
/// position covariances, per mode of the channel where the links are bursty (one shared chain:
/// its `S` states; independent per-link chains: the joint states of the links between the
/// pair, `S^(j-i+1)`), their allocations' overhead, and the first moments. `O(k²)`: a
/// prefix is what a memory budget can always give exactly ([`Platoon::prefix`]).
pub fn memory_bytes(platoon: &Platoon, k: usize) -> f64 {
    nth_cost(platoon, k).bytes
}

/// About how much arithmetic one step of [`predict`] does for the first `k` vehicles of
/// `platoon`, in units of `d_i d_j (d_i + d_j)` multiply-adds summed over the pair blocks
/// (`d_i` the state dimension of vehicle `i`; a pair block's update is two products of its
/// `d_i × d_j` block with the loops' matrices) plus a fixed cost per block
/// (`BLOCK_WORK`), per mode as in [`memory_bytes`]. A budget turns it into seconds with a
/// measured rate.
pub fn step_work(platoon: &Platoon, k: usize) -> f64 {
    nth_cost(platoon, k).work
}

/// What [`predict`] holds and does per step for a prefix of the platoon.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Cost {
    /// [`memory_bytes`].
    pub bytes: f64,
    /// [`step_work`].
    pub work: f64,
}

fn nth_cost(platoon: &Platoon, k: usize) -> Cost {
    let k = k.min(platoon.len());
    if k == 0 {
        return Cost::default();
    }
    cost_each(platoon).nth(k - 1).unwrap_or_default()
}

/// The bytes a pair block holds besides its numbers: its two matrices (two steps) and two
/// position vectors each carry a 40- or 32-byte header in their row and a heap allocation
/// with about 16 bytes of allocator bookkeeping, 208 bytes in all. With it the estimate is
/// what the process holds: `predict` of 1,000 six-state followers peaked at 443 MB, estimated
/// 444 MB.
const BLOCK_OVERHEAD: f64 = 208.0;

/// The fixed cost of a pair block's step in [`step_work`]'s units: its position covariances,
/// the variance terms and the bookkeeping, which do not grow with `d_i d_j (d_i + d_j)`.
/// Fitted to `platoon predict` of 440 followers over 201 steps on this project's 2-core
/// machines: per pair and step 0.24 µs for four-state loops (128 units), 0.30 µs for five
/// (250) and 0.54 µs for seven (686), a line of 5.4e-10 s per unit through 0.17 µs, that is
/// 330 units at the budget's 6e-10 s per unit (`platoon_experiment::budget`).
const BLOCK_WORK: f64 = 330.0;

/// [`Cost`] for `k = 1, 2, …` in turn, one vehicle's cost added at each step: `O(1)` per
/// vehicle where the modes of a pair do not depend on its distance (Bernoulli links, one
/// shared chain; the pair sums come from running sums of the dimensions), `O(k)` for
/// independent per-link chains (whose exact prefix is short anyway).
pub fn cost_each(platoon: &Platoon) -> impl Iterator<Item = Cost> + '_ {
    let links = platoon.markov_links();
    let per_link = links
        .filter(|l| !l.shared)
        .map(|l| l.chains[0].states() as f64);
    let common = links.map_or(1.0, |l| l.chains[0].states() as f64);
    let mut dims: Vec<f64> = Vec::new();
    let (mut numbers, mut pair_blocks, mut work, mut sum, mut sum2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    (0..platoon.len()).map(move |k| {
        let d = platoon.vehicle(k).n_x() as f64;
        sum += d;
        sum2 += d * d;
        let (pairs, blocks, pair_work) = match per_link {
            // Σ_{i≤k} S^(k-i+1) (2 d_i d + d_i + d + 1), with d_k = d.
            Some(states) => {
                dims.push(d);
                dims.iter()
                    .enumerate()
                    .fold((0.0, 0.0, 0.0), |(n, b, w), (i, di)| {
                        let m = states.powi((k - i + 1) as i32);
                        (
                            n + m * (2.0 * di * d + di + d + 1.0),
                            b + m,
                            w + m * di * d * (di + d),
                        )
                    })
            }
            // Σ_{i≤k} (2 d_i d + d_i + d + 1) = (2d + 1) Σ_{i≤k} d_i + (k + 1)(d + 1), and
            // Σ_{i≤k} d_i d (d_i + d) = d Σ d_i² + d² Σ d_i.
            None => (
                common * ((2.0 * d + 1.0) * sum + (k as f64 + 1.0) * (d + 1.0)),
                common * (k as f64 + 1.0),
                common * (d * sum2 + d * d * sum),
            ),
        };
        let own = per_link.unwrap_or(common);
        numbers += pairs + 4.0 * d * own;
        pair_blocks += blocks;
        work += pair_work + BLOCK_WORK * blocks;
        Cost {
            bytes: 8.0 * numbers + BLOCK_OVERHEAD * pair_blocks + 4096.0 * (k as f64 + 1.0),
            work,
        }
    })
}

/// The most leading vehicles whose exact moments fit `bytes` ([`memory_bytes`]) and `work`
/// per step ([`step_work`]), and, for independent per-link chains, the joint-state limit
/// ([`crate::markov::check_exact`]).
pub fn predictable_vehicles(platoon: &Platoon, bytes: f64, work: f64) -> usize {
    let exact = platoon
        .markov_links()
        .map_or(platoon.len(), crate::markov::moments::max_exact_vehicles)
        .min(platoon.len());
    cost_each(platoon)
        .take(exact)
        .take_while(|c| c.bytes <= bytes && c.work <= work)
        .count()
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
    // The initial state is deterministic: the mean at it, the covariance zero.
    let mut m: Vec<DVector<f64>> = (0..n).map(|i| platoon.initial_state(i)).collect();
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
                let q = p_theta.get(i, j);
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
