//! A `k`-state hidden Markov chain behind the losses, fitted by EM (Baum–Welch).
//!
//! The model: a chain `s(t)` with `P_ij = Pr(s(t+1) = j | s(t) = i)`, and given the state,
//! the beacon at `t` is lost with probability `e_s`, independently of everything else. Each
//! sequence starts in the chain's stationary distribution `π` (`π' P = π'`), as the project's
//! chains do. Two states are Gilbert–Elliott: state 0 good, state 1 bad, `e_0 ≤ e_1`.
//!
//! EM (Rabiner, Proc. IEEE 77, 1989, with the scaled forward and backward variables):
//! - E step: per sequence, `α_t(j) ∝ Σ_i α_{t-1}(i) P_ij b_j(o_t)` scaled to sum 1 by `c_t`,
//!   `β_t(i) = Σ_j P_ij b_j(o_{t+1}) β_{t+1}(j) / c_{t+1}`, so that `ln L = Σ_t ln c_t` and the
//!   state and transition posteriors are `γ_t = α_t β_t` and
//!   `ξ_t(i, j) = α_t(i) P_ij b_j(o_{t+1}) β_{t+1}(j) / c_{t+1}`;
//! - M step: `P_ij = Σ_t ξ_t(i, j) / Σ_t Σ_j ξ_t(i, j)`, `e_s = Σ_{t lost} γ_t(s) / Σ_t γ_t(s)`.
//!
//! The initial distribution is the current iterate's `π` in the E step and is not maximised
//! over in the M step: its term is one beacon per sequence against the sequence's length of
//! transitions, and the log-likelihood reported is the exact one, with `π`, at the fitted
//! parameters. EM only climbs to a local maximum, so it is started from `restarts` points:
//! one from the data (the Gilbert estimates, softened) and the others drawn from a fixed seed,
//! so that a fit is reproducible. The best final likelihood is kept.

use crate::FitError;
use nalgebra::{DMatrix, DVector};

/// The most hidden states fitted: an EM iteration costs `beacons · k²`, and a trace rarely
/// identifies more than a handful of states.
pub const MAX_STATES: usize = 16;

/// How the EM fit runs.
#[derive(Debug, Clone, PartialEq)]
pub struct HiddenOptions {
    /// Hidden states, at least 2 (2 is Gilbert–Elliott).
    pub states: usize,
    /// Starting points: one from the data, the rest drawn from `seed`.
    pub restarts: usize,
    pub seed: u64,
    /// Stop when an iteration raises `ln L` by less than `tolerance · max(1, |ln L|)`.
    pub tolerance: f64,
    pub max_iterations: usize,
}

impl Default for HiddenOptions {
    fn default() -> Self {
        Self {
            states: 2,
            restarts: 6,
            seed: 1,
            tolerance: 1e-10,
            max_iterations: 2_000,
        }
    }
}

/// A fitted hidden chain, states ordered from the least lossy to the lossiest.
#[derive(Debug, Clone, PartialEq)]
pub struct HiddenFit {
    /// `transition[i][j] = Pr(next state j | state i)`.
    pub transition: Vec<Vec<f64>>,
    /// `loss[s] = Pr(lost | state s)`, ascending.
    pub loss: Vec<f64>,
    pub log_likelihood: f64,
    pub beacons: u64,
    /// Iterations of the best start.
    pub iterations: usize,
    /// Whether the best start met the tolerance before `max_iterations`.
    pub converged: bool,
}

impl HiddenFit {
    pub fn states(&self) -> usize {
        self.loss.len()
    }
    /// Free parameters: `k(k-1)` transition probabilities and `k` loss probabilities.
    pub fn parameters(&self) -> usize {
        let k = self.states();
        k * (k - 1) + k
    }
    pub fn bic(&self) -> f64 {
        crate::bic(self.log_likelihood, self.parameters(), self.beacons)
    }
    /// The stationary distribution of the fitted chain.
    pub fn stationary(&self) -> Vec<f64> {
        stationary(&matrix(&self.transition))
            .iter()
            .copied()
            .collect()
    }
    /// The stationary arrival rate `Σ_s π_s (1 - e_s)`.
    pub fn arrival_rate(&self) -> f64 {
        self.stationary()
            .iter()
            .zip(&self.loss)
            .map(|(p, e)| p * (1.0 - e))
            .sum()
    }
}

fn matrix(rows: &[Vec<f64>]) -> DMatrix<f64> {
    let k = rows.len();
    DMatrix::from_fn(k, k, |i, j| rows[i][j])
}

/// `π' P = π'`, `Σ π = 1`: one balance equation replaced by the normalisation.
fn stationary(p: &DMatrix<f64>) -> DVector<f64> {
    let k = p.nrows();
    let mut m = p.transpose() - DMatrix::identity(k, k);
    for j in 0..k {
        m[(k - 1, j)] = 1.0;
    }
    let mut rhs = DVector::zeros(k);
    rhs[k - 1] = 1.0;
    let pi = m
        .lu()
        .solve(&rhs)
        .unwrap_or_else(|| DVector::from_element(k, 1.0 / k as f64))
        .map(|x| x.max(0.0));
    let total = pi.sum();
    pi / total
}

/// The exact log-likelihood of the sequences under the chain (`transition`, `loss`), each
/// sequence starting in the chain's stationary distribution: the forward recursion alone.
pub fn log_likelihood(sequences: &[&[bool]], transition: &[Vec<f64>], loss: &[f64]) -> f64 {
    let p = matrix(transition);
    let pi = stationary(&p);
    sequences
        .iter()
        .map(|s| forward_backward(s, &p, loss, &pi, None))
        .sum()
}

/// Expected counts of one E step, summed over sequences.
struct Expected {
    /// `Σ_t ξ_t(i, j)`.
    transitions: DMatrix<f64>,
    /// `Σ_t γ_t(s)` over all beacons, and over the lost ones.
    occupancy: Vec<f64>,
    lost: Vec<f64>,
}

/// The scaled forward–backward pass of one sequence: returns `ln L`, and adds the posteriors
/// to `expected` when given.
fn forward_backward(
    s: &[bool],
    p: &DMatrix<f64>,
    loss: &[f64],
    pi: &DVector<f64>,
    expected: Option<&mut Expected>,
) -> f64 {
    let k = loss.len();
    let t_len = s.len();
    if t_len == 0 {
        return 0.0;
    }
    let b = |state: usize, received: bool| {
        if received {
            1.0 - loss[state]
        } else {
            loss[state]
        }
    };
    let mut alpha = vec![0.0; t_len * k];
    let mut scale = vec![0.0; t_len];
    let mut ll = 0.0;
    for t in 0..t_len {
        let mut c = 0.0;
        for j in 0..k {
            let prior = if t == 0 {
                pi[j]
            } else {
                (0..k).map(|i| alpha[(t - 1) * k + i] * p[(i, j)]).sum()
            };
            let a = prior * b(j, s[t]);
            alpha[t * k + j] = a;
            c += a;
        }
        // c = Pr(o_t | o_0..o_{t-1}) > 0 unless the parameters exclude the data.
        let c = c.max(f64::MIN_POSITIVE);
        for j in 0..k {
            alpha[t * k + j] /= c;
        }
        scale[t] = c;
        ll += c.ln();
    }
    let Some(ex) = expected else {
        return ll;
    };
    let mut beta = vec![1.0; k];
    let mut next = vec![0.0; k];
    for t in (0..t_len).rev() {
        // γ_t = α_t β_t (already normalised by the scaling).
        for i in 0..k {
            let g = alpha[t * k + i] * beta[i];
            ex.occupancy[i] += g;
            if !s[t] {
                ex.lost[i] += g;
            }
        }
        if t == 0 {
            break;
        }
        // ξ_{t-1}(i, j) = α_{t-1}(i) P_ij b_j(o_t) β_t(j) / c_t, and β_{t-1}.
        for j in 0..k {
            next[j] = b(j, s[t]) * beta[j] / scale[t];
        }
        for i in 0..k {
            let a = alpha[(t - 1) * k + i];
            let mut bt = 0.0;
            for j in 0..k {
                let w = p[(i, j)] * next[j];
                ex.transitions[(i, j)] += a * w;
                bt += w;
            }
            beta[i] = bt;
        }
    }
    ll
}

/// The EM fit of a hidden chain with `options.states` states.
pub fn hidden(sequences: &[&[bool]], options: &HiddenOptions) -> Result<HiddenFit, FitError> {
    let k = options.states;
    if k < 2 {
        return Err(FitError::Option {
            field: "states",
            value: k as f64,
            why: "a hidden chain has at least 2 states (1 state is the Bernoulli fit)",
        });
    }
    if k > MAX_STATES {
        return Err(FitError::Option {
            field: "states",
            value: k as f64,
            why: "at most 16 hidden states are fitted (each EM step costs beacons x states^2)",
        });
    }
    if options.restarts == 0 {
        return Err(FitError::Option {
            field: "restarts",
            value: 0.0,
            why: "EM needs at least one starting point",
        });
    }
    if !(options.tolerance > 0.0 && options.tolerance.is_finite()) {
        return Err(FitError::Option {
            field: "tolerance",
            value: options.tolerance,
            why: "a positive number",
        });
    }
    let c = crate::Counts::of(sequences);
    if c.beacons == 0 {
        return Err(FitError::Empty);
    }
    let parameters = k * (k - 1) + k;
    if c.beacons <= parameters as u64 {
        return Err(FitError::TooFewBeacons {
            states: k,
            needed: parameters + 1,
            beacons: c.beacons as usize,
        });
    }
    if c.received == 0 || c.received == c.beacons {
        return Err(FitError::OneOutcome {
            missing: if c.received == 0 { "reception" } else { "loss" },
        });
    }
    let mut best: Option<HiddenFit> = None;
    for start in 0..options.restarts {
        let (p0, e0) = starting_point(&c, k, start, options.seed);
        let fit = climb(sequences, p0, e0, options, c.beacons);
        if best
            .as_ref()
            .is_none_or(|b| fit.log_likelihood > b.log_likelihood)
        {
            best = Some(fit);
        }
    }
    Ok(best.expect("at least one start"))
}

/// Start 0 from the data: the Gilbert estimates spread over `k` states of rising loss; the
/// others drawn from `seed` (rows and losses uniform, then sorted).
fn starting_point(
    c: &crate::Counts,
    k: usize,
    start: usize,
    seed: u64,
) -> (DMatrix<f64>, Vec<f64>) {
    use platoon_channel::rng::{key, uniform, Stream};
    if start == 0 {
        let [[ll, lr], [rl, rr]] = c.transitions;
        let stay_good = (rr as f64 + 1.0) / ((rl + rr) as f64 + 2.0);
        let stay_bad = (ll as f64 + 1.0) / ((ll + lr) as f64 + 2.0);
        let mut p = DMatrix::from_element(k, k, 0.0);
        for i in 0..k {
            let stay = if i == 0 { stay_good } else { stay_bad };
            for j in 0..k {
                p[(i, j)] = if i == j {
                    stay
                } else {
                    (1.0 - stay) / (k - 1) as f64
                };
            }
        }
        let loss = (0..k)
            .map(|s| 0.02 + 0.96 * s as f64 / (k - 1) as f64)
            .collect();
        return (p, loss);
    }
    let draw = |i: usize| uniform(key(seed, start as u64, i as u64, Stream::Link), 0);
    let mut p = DMatrix::from_fn(k, k, |i, j| {
        // Mostly staying: bursts are what the hidden states are for.
        let u = 0.05 + draw(i * k + j);
        if i == j {
            u + 2.0 * k as f64
        } else {
            u
        }
    });
    for i in 0..k {
        let sum: f64 = p.row(i).sum();
        for j in 0..k {
            p[(i, j)] /= sum;
        }
    }
    let mut loss: Vec<f64> = (0..k).map(|s| 0.01 + 0.98 * draw(k * k + s)).collect();
    loss.sort_by(f64::total_cmp);
    (p, loss)
}

/// EM from one starting point.
fn climb(
    sequences: &[&[bool]],
    mut p: DMatrix<f64>,
    mut loss: Vec<f64>,
    options: &HiddenOptions,
    beacons: u64,
) -> HiddenFit {
    let k = loss.len();
    let mut previous = f64::NEG_INFINITY;
    let mut iterations = 0;
    let mut converged = false;
    while iterations < options.max_iterations {
        let pi = stationary(&p);
        let mut ex = Expected {
            transitions: DMatrix::zeros(k, k),
            occupancy: vec![0.0; k],
            lost: vec![0.0; k],
        };
        let ll: f64 = sequences
            .iter()
            .map(|s| forward_backward(s, &p, &loss, &pi, Some(&mut ex)))
            .sum();
        iterations += 1;
        if ll - previous <= options.tolerance * ll.abs().max(1.0) {
            converged = true;
            break;
        }
        previous = ll;
        for i in 0..k {
            let out: f64 = ex.transitions.row(i).sum();
            if out > 0.0 {
                for j in 0..k {
                    p[(i, j)] = ex.transitions[(i, j)] / out;
                }
            }
            if ex.occupancy[i] > 0.0 {
                loss[i] = ex.lost[i] / ex.occupancy[i];
            }
        }
    }
    // States from the least lossy to the lossiest (Gilbert–Elliott: good, then bad).
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| loss[a].total_cmp(&loss[b]));
    let transition: Vec<Vec<f64>> = order
        .iter()
        .map(|&i| order.iter().map(|&j| p[(i, j)]).collect())
        .collect();
    let loss: Vec<f64> = order.iter().map(|&s| loss[s]).collect();
    let log_likelihood = log_likelihood(sequences, &transition, &loss);
    HiddenFit {
        transition,
        loss,
        log_likelihood,
        beacons,
        iterations,
        converged,
    }
}

/// Intervals for a Gilbert–Elliott fit's four parameters (`p_good_to_bad`, `p_bad_to_good`,
/// `loss_good`, `loss_bad`, in that order) at level `confidence`, from the observed
/// information: the log-likelihood's Hessian at the fit, by central differences of the exact
/// forward recursion, on the logit scale of each parameter (where the likelihood is closer to
/// quadratic, and the interval mapped back stays inside (0, 1)). `None` when the fit is not
/// two-state, a parameter sits on the boundary (0 or 1: no curvature to measure there), or the
/// Hessian is not negative definite (the trace does not identify the four parameters).
///
/// The difference step is `1e-3` in logit units: the truncation error of a central second
/// difference is `O(h²)` relative to the curvature, 1e-6 here, and the round-off is
/// `ε |ln L| / h²`, about 1e-10 · |ln L|, against a curvature of order the number of
/// transitions: both far below the curvature they measure.
pub fn intervals(
    sequences: &[&[bool]],
    fit: &HiddenFit,
    confidence: f64,
) -> Option<[crate::Interval; 4]> {
    if fit.states() != 2 {
        return None;
    }
    let theta = [
        fit.transition[0][1],
        fit.transition[1][0],
        fit.loss[0],
        fit.loss[1],
    ];
    // Clear of the boundary: logit finite with room for the differences.
    if theta.iter().any(|p| !(*p > 1e-9 && *p < 1.0 - 1e-9)) {
        return None;
    }
    let logit = |p: f64| (p / (1.0 - p)).ln();
    let expit = |x: f64| 1.0 / (1.0 + (-x).exp());
    let x0: Vec<f64> = theta.iter().map(|p| logit(*p)).collect();
    let ll = |x: &[f64]| {
        let (a, b) = (expit(x[0]), expit(x[1]));
        log_likelihood(
            sequences,
            &[vec![1.0 - a, a], vec![b, 1.0 - b]],
            &[expit(x[2]), expit(x[3])],
        )
    };
    let h = 1e-3;
    let f0 = ll(&x0);
    let mut hess = DMatrix::zeros(4, 4);
    let at = |d: &[(usize, f64)]| {
        let mut x = x0.clone();
        for (i, dx) in d {
            x[*i] += dx;
        }
        ll(&x)
    };
    for i in 0..4 {
        hess[(i, i)] = (at(&[(i, h)]) - 2.0 * f0 + at(&[(i, -h)])) / (h * h);
        for j in 0..i {
            let v = (at(&[(i, h), (j, h)]) - at(&[(i, h), (j, -h)]) - at(&[(i, -h), (j, h)])
                + at(&[(i, -h), (j, -h)]))
                / (4.0 * h * h);
            hess[(i, j)] = v;
            hess[(j, i)] = v;
        }
    }
    // Information = -Hessian; its inverse is the asymptotic covariance on the logit scale.
    let info = -hess;
    let chol = info.cholesky()?;
    let cov = chol.inverse();
    let z = crate::normal_quantile(0.5 + confidence / 2.0);
    let out: Vec<crate::Interval> = (0..4)
        .map(|i| {
            let se = cov[(i, i)].max(0.0).sqrt();
            crate::Interval {
                estimate: theta[i],
                low: expit(x0[i] - z * se),
                high: expit(x0[i] + z * se),
            }
        })
        .collect();
    out.try_into().ok()
}
