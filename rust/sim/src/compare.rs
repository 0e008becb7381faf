//! Predicted against simulated: every `(step, vehicle)` point with its 99% intervals and the
//! coverage figures, which describe, and the calibrated test ([`crate::check`]), which decides
//! whether the prediction is confirmed and where it fails.

use crate::stats::{mean_interval, variance_interval, Interval};
use crate::SimResult;
use platoon_mss::Point as Predicted;

/// The round-off of `ζ` relative to the size of the positions and states it is computed from
/// ([`platoon_mss::Point::mean_scale`]), and of `Var ζ` relative to the size of its terms
/// ([`platoon_mss::Point::variance_scale`]): `2¹² ε ≈ 9.1e-13`.
///
/// Derivation. `ζ_i = y_{i-1} - (1+h) y_i + h y_i(k-1)` (or `C_ζ x + D_ζ y_{i-1}`) is a
/// difference of positions of size `|y|`, so a computed `ζ` carries an absolute error of a few
/// rounding errors of `|y|` however small `ζ` is: each of its 4 operations rounds once, and
/// each position carries the rounding of the plant's last update. Errors of earlier steps are
/// corrected by the loop like any disturbance and add at most the loop's ℓ1 gain from an input
/// to `ζ` times one rounding per step; for the paper's loops that gain is below 10 (the
/// impulse responses decay within about 30 steps with peaks near 1). So `|ζ_computed - ζ| ≤
/// c ε S` with `c` of order `4 + 2·10`; the simulator, the co-simulation and Lemma 2 each
/// carry such an error, independently. `2¹²` leaves a factor of about 100 above that sum, and
/// is still below `1e-12 S`: a hundred thousand times below the spread of any point whose
/// variance the runs can measure. Measured: the largest `|mean_sim - mean_pred| / (ε S)` over
/// every deterministic point of the paper's examples with perfect links, also at 4 times their
/// horizon and with the geometry scaled by 1e±3, is in `tests::roundoff_is_within_its_bound`.
///
/// The variance: `Var ζ` is a sum of position covariances that cancel where the positions move
/// together, so its round-off is relative to the sum of their absolute values. Each covariance
/// entry carries the rounding of the recursion that computed it, which contracts for an MSS
/// platoon (errors of earlier steps decay at `ρ(A ⊗ A + Δ)`) and grows only as fast as the
/// entries themselves otherwise. Beside it, a computed `ζ` off by `e ≤ ε_ζ` shifts the second
/// moment about the prediction by at most `2 σ e + e²`.
pub const ROUNDOFF_RELATIVE: f64 = 4096.0 * f64::EPSILON;

/// The round-off tolerances of one point: how far a simulated mean may differ from the
/// predicted one, and a simulated variance from the predicted one, by rounding alone.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Roundoff {
    /// `ε_ζ = ROUNDOFF_RELATIVE · mean_scale` [m].
    pub mean: f64,
    /// `ROUNDOFF_RELATIVE · variance_scale + 2 σ ε_ζ + ε_ζ²` [m²].
    pub variance: f64,
    /// `ROUNDOFF_RELATIVE · variance_scale + ε_ζ²` [m²]: the variance rounding alone can give
    /// a point whose runs are all the same (its spread at most `ε_ζ`).
    pub deterministic: f64,
}

impl Roundoff {
    /// The tolerances of a predicted point ([`ROUNDOFF_RELATIVE`]).
    pub fn of(p: &platoon_mss::Point) -> Self {
        let mean = ROUNDOFF_RELATIVE * p.mean_scale;
        let sd = p.variance.max(0.0).sqrt();
        let floor = ROUNDOFF_RELATIVE * p.variance_scale + mean * mean;
        Self {
            mean,
            variance: floor + 2.0 * sd * mean,
            deterministic: floor,
        }
    }

    /// Whether a predicted variance `variance` is zero up to round-off: the point is
    /// deterministic, and the runs must agree with it exactly, up to [`Self::mean`]. That
    /// needs the predicted spread itself within the round-off, `σ² ≤ R S_var + ε_ζ²`: a
    /// point whose `σ` is a few `ε_ζ` (a variance decaying towards zero) has runs that scatter
    /// by more than `ε_ζ`, and is tested statistically (measured: PLOEG at 20 runs, `σ ≈
    /// 2.2 ε_ζ` near step 574, departed as "deterministic" when `2 σ ε_ζ` counted here too).
    pub fn deterministic(&self, variance: f64) -> bool {
        variance <= self.deterministic
    }
}

/// `|x|` less the round-off tolerance `tol`, with the sign of `x` (0 within the tolerance): the
/// part of a difference that rounding cannot explain.
pub fn beyond(x: f64, tol: f64) -> f64 {
    x.signum() * (x.abs() - tol).max(0.0)
}

/// A variance point is *tail-limited* when the kurtosis of `ζ` is predicted to have grown by
/// more than `runs / TAIL_RUNS_PER_KURTOSIS` since the start (see [`tail_growth`]): then the
/// loss patterns that carry the variance are too rare for the runs to sample, the sample
/// variance falls below the truth in most simulations, and its fourth-moment interval is
/// too narrow. Such points are checked one-sided: the simulation can show that the variance
/// is not smaller than predicted, but no finite number of runs bounds it from above.
pub const TAIL_RUNS_PER_KURTOSIS: f64 = 100.0;

/// Per-step growth factor of the kurtosis of `ζ_i`, from the radii of the second and fourth
/// moments (`ρ2`, `ρ4`) of the vehicles up to `i`: `max(ρ4, c) / max(ρ2, c)²` with `c = 1`
/// where the stationary variance is non-zero (the moments then settle) and 0 where it is zero
/// or diverges (the ratio of the decay or growth rates then compounds).
pub fn tail_growth(
    rho2: &[Option<f64>],
    rho4: &[Option<f64>],
    stationary_nonzero: &[bool],
) -> Vec<f64> {
    let mut out = Vec::with_capacity(rho2.len());
    let mut worst = 1.0f64;
    for i in 0..rho2.len() {
        let c = if stationary_nonzero[i] { 1.0 } else { 0.0 };
        let g = match (rho2[i], rho4[i]) {
            (Some(r2), Some(r4)) if r2 > 0.0 => r4.max(c) / r2.max(c).powi(2),
            _ => f64::INFINITY,
        };
        worst = worst.max(g);
        out.push(worst);
    }
    out
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub predicted_mean: f64,
    pub predicted_variance: f64,
    pub simulated_mean: f64,
    pub simulated_variance: f64,
    pub mean_ci: Interval,
    pub variance_ci: Interval,
    pub mean_covered: bool,
    pub variance_covered: bool,
    /// Checked one-sided (see [`TAIL_RUNS_PER_KURTOSIS`]).
    pub tail_limited: bool,
    /// At least two runs have a finite `ζ` here. Without (members missing in SUMO), the point
    /// has no simulated statistics and is left out of the coverage, neither hit nor miss.
    pub has_data: bool,
    /// The prediction is there (a vehicle beyond the exact prefix is simulated only).
    pub has_prediction: bool,
    /// The point's round-off tolerances.
    pub roundoff: Roundoff,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct VehicleCoverage {
    pub index: usize,
    pub mean_coverage: f64,
    pub variance_coverage: f64,
    pub peak_predicted_variance: f64,
    pub peak_simulated_variance: f64,
    pub peak_predicted_abs_mean: f64,
    pub peak_simulated_abs_mean: f64,
}

/// Where a rejected prediction first fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct FirstMiss {
    pub step: usize,
    /// 1-based.
    pub vehicle: usize,
    pub statistic: &'static str,
}

/// The run count could not tell the predicted variance from its double: below this relative
/// error detected with probability [`DETECTION_PROBABILITY`], a prediction that is not rejected
/// is *inconclusive*, not confirmed.
pub const INCONCLUSIVE_VARIANCE_ERROR: f64 = 1.0;

/// The probability with which the [`Detectable`] errors would be detected.
pub const DETECTION_PROBABILITY: f64 = 0.9;

/// `Φ⁻¹(0.9)`.
const Z90: f64 = 1.281_551_565_544_600_5;

/// What this run count can detect: the smallest errors of the prediction that the calibrated
/// test would reject with probability [`DETECTION_PROBABILITY`].
///
/// At a point with `R` runs, kurtosis `κ` (the sample's, at least 3) and the test's critical
/// value `c`, the variance statistic of a prediction `σ²` against runs of variance `(1 + δ) σ²`
/// is about `δ / s + (1 + δ) Z`, `s = √((κ − 1)/R)`, `Z` standard normal. It exceeds `c` with
/// probability 0.9 from `δ = (c + z₀.₉) s / (1 − z₀.₉ s)` on (none when `z₀.₉ s ≥ 1`). This
/// is a prediction too small by `δ`, the harder direction, and the one a one-sided point sees.
/// A variance error of the whole prediction (a wrong loss rate or gain scales it everywhere) is
/// seen first at the point where `δ` is smallest: that point and its `δ` are reported, so a
/// uniform error below it goes unnoticed, and an error at other points needs more.
///
/// The mean statistic is studentised, about `Δ √R / σ + Z`: a mean error is detected from
/// `(c + z₀.₉) / √R` standard deviations at every point, `Δ = (c + z₀.₉) σ / √R` metres. The
/// metres are reported at a typical point, the one of median predicted variance (the largest
/// variance can be astronomically large where the variance diverges). These are single-point
/// figures; an error spread over many points is detected somewhat earlier than they say.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Detectable {
    pub probability: f64,
    /// The smallest relative error of the predicted variance detected (a prediction too small
    /// by this fraction), at its point (0-based step, 1-based vehicle); `None` when no error of
    /// the variance would be.
    pub variance_relative: Option<f64>,
    pub variance_step: usize,
    pub variance_vehicle: usize,
    /// The smallest error of the predicted mean detected, in standard deviations of `ζ` (the
    /// same at every point), and in metres at the point of median predicted variance.
    pub mean_sigmas: f64,
    pub mean_metres: f64,
    pub mean_step: usize,
    pub mean_vehicle: usize,
    /// About how many runs would detect a variance error of 50% at the variance's point.
    pub runs_for_half: usize,
}

/// One point's detection figures: `(δ, Δ, runs for δ = 0.5)`.
fn detection(m: &crate::stats::Moments, variance: f64, critical: f64) -> (f64, f64, f64) {
    let n = m.n;
    let kurtosis = if m.m2 > 0.0 {
        (n * m.m4 / (m.m2 * m.m2)).max(3.0)
    } else {
        3.0
    };
    let s = ((kurtosis - 1.0) / n).sqrt();
    let delta = if Z90 * s < 1.0 {
        (critical + Z90) * s / (1.0 - Z90 * s)
    } else {
        f64::INFINITY
    };
    let sigma = m.variance().max(variance).sqrt();
    let s_half = 0.5 / (critical + 1.5 * Z90);
    (
        delta,
        (critical + Z90) * sigma / n.sqrt(),
        (kurtosis - 1.0) / (s_half * s_half),
    )
}

impl Detectable {
    /// Over the points `random` (index `k N + i`), with the simulated moments and the predicted
    /// variances.
    fn of(
        random: &[usize],
        moments: &[crate::stats::Moments],
        variance: &dyn Fn(usize) -> f64,
        critical: f64,
        vehicles: usize,
    ) -> Option<Self> {
        let figures = |p: usize| detection(&moments[p], variance(p), critical);
        let (_, v) = random
            .iter()
            .map(|&p| (figures(p).0, p))
            .min_by(|a, b| a.0.total_cmp(&b.0))?;
        let mut by_variance = random.to_vec();
        by_variance.sort_by(|&a, &b| variance(a).total_cmp(&variance(b)).then(a.cmp(&b)));
        let m = by_variance[by_variance.len() / 2];
        let (delta, _, runs) = figures(v);
        Some(Self {
            probability: DETECTION_PROBABILITY,
            variance_relative: delta.is_finite().then_some(delta),
            variance_step: v / vehicles,
            variance_vehicle: v % vehicles + 1,
            mean_sigmas: (critical + Z90) / moments[m].n.sqrt(),
            mean_metres: figures(m).1,
            mean_step: m / vehicles,
            mean_vehicle: m % vehicles + 1,
            runs_for_half: runs.ceil() as usize,
        })
    }

    /// Whether the run count could not tell the variance from its double.
    pub fn too_few_runs(&self) -> bool {
        self.variance_relative
            .is_none_or(|d| d >= INCONCLUSIVE_VARIANCE_ERROR)
    }

    /// "with 30 runs, a variance error below 120% (step 40, vehicle 3) or a mean error below
    /// 0.87 standard deviations (0.3 m at step 100, vehicle 11) would go unnoticed (about 900
    /// runs would detect a 50% variance error)".
    pub fn sentence(&self, runs: usize) -> String {
        let variance = match self.variance_relative {
            Some(d) => format!("a variance error below {:.0}%", 100.0 * d),
            None => "any variance error".to_string(),
        };
        let mut out = format!(
            "with {runs} runs, {variance} (step {}, vehicle {}) or a mean error below {:.2} standard deviations ({} m at step {}, vehicle {}) would go unnoticed",
            self.variance_step,
            self.variance_vehicle,
            self.mean_sigmas,
            significant(self.mean_metres),
            self.mean_step,
            self.mean_vehicle
        );
        if self.variance_relative.is_none_or(|d| d > 0.5) {
            out += &format!(
                " (about {} runs would detect a 50% variance error)",
                self.runs_for_half
            );
        }
        out
    }
}

/// Two significant digits.
fn significant(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (1 - x.abs().log10().floor() as i32).max(0) as usize;
    format!("{x:.digits$}")
}

/// The test's decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Decision {
    Confirmed,
    Rejected,
    /// Not rejected, but too few runs to calibrate the test at all
    /// ([`crate::check::calibration_floor`]), or to tell the variance from its double
    /// ([`INCONCLUSIVE_VARIANCE_ERROR`]).
    Inconclusive,
}

impl Decision {
    /// As in `summary.json` and `[expect] conclusion`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Decision::Confirmed => "confirmed",
            Decision::Rejected => "rejected",
            Decision::Inconclusive => "inconclusive",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    pub steps: usize,
    pub vehicles: usize,
    pub points: Vec<Point>,
    pub mean_coverage: f64,
    pub variance_coverage: f64,
    pub per_vehicle: Vec<VehicleCoverage>,
    /// Not rejected, and the run count could detect a variance error of
    /// [`INCONCLUSIVE_VARIANCE_ERROR`] ([`Decision::Confirmed`]).
    pub confirmed: bool,
    pub decision: Decision,
    pub first_miss: Option<FirstMiss>,
    /// The earliest step from which every later step has a point above the critical value:
    /// where the departure persists (`None` when it does not persist to the end).
    pub persistent_from: Option<usize>,
    /// What the run count can detect; `None` when no point has a random variance.
    pub detectable: Option<Detectable>,
    /// Fraction of points whose variance was checked one-sided.
    pub tail_limited_fraction: f64,
    /// The calibrated test ([`crate::check`]) that decides `confirmed` and `first_miss`.
    pub test: crate::check::TestResult,
}

impl Comparison {
    pub fn at(&self, k: usize, i: usize) -> &Point {
        &self.points[k * self.vehicles + i]
    }

    /// "prediction confirmed", "prediction rejected at step k for vehicle i (statistic)" (and
    /// "persistently from step j" where that is later), or "inconclusive: ... too few runs".
    pub fn sentence(&self) -> String {
        match (self.decision, self.first_miss) {
            (Decision::Confirmed, _) => "prediction confirmed".to_string(),
            (Decision::Inconclusive, _) if !self.test.calibrated => format!(
                "inconclusive: too few runs to test (a max over {} statistics needs at least {} runs; {} given)",
                self.test.statistics, self.test.min_runs, self.test.groups
            ),
            (Decision::Inconclusive, _) => {
                "inconclusive: not rejected, but too few runs to tell the variance from its double"
                    .to_string()
            }
            (Decision::Rejected, Some(m)) => {
                let mut out = format!(
                    "prediction rejected at step {} for vehicle {} ({})",
                    m.step, m.vehicle, m.statistic
                );
                if let Some(k) = self.persistent_from.filter(|&k| k > m.step) {
                    out += &format!(", persistently from step {k}");
                }
                out
            }
            (Decision::Rejected, None) => "prediction rejected".to_string(),
        }
    }

    /// What the run count can detect, as a sentence (empty without a random point).
    pub fn detectable_sentence(&self, runs: usize) -> String {
        self.detectable
            .map(|d| d.sentence(runs))
            .unwrap_or_default()
    }
}

/// Compares `predicted(k, i)` (the mean, the variance and their round-off scales) with the
/// simulated runs: the calibrated test at family-wise level `alpha` decides (its resamples
/// drawn from `seed`), and the 99% pointwise intervals and their coverage describe.
pub fn compare(
    sim: &SimResult,
    predicted: &dyn Fn(usize, usize) -> Predicted,
    tail_growth: &[f64],
    alpha: f64,
    seed: u64,
) -> Comparison {
    compare_tested(sim, predicted, predicted, tail_growth, alpha, seed)
}

/// [`compare`] where the calibrated test's group sums (`sim.groups`) are of values other than
/// the ones `predicted` describes, and `tested(k, i)` is their prediction: runs centred each on
/// its own prediction given its leader (`ζ_r − μ_r`, tested against mean 0 and the average of
/// the runs' variances), while `predicted` is the ensemble's (the mixture over the runs), which
/// the simulated moments, the intervals and the coverage are compared with.
pub fn compare_tested(
    sim: &SimResult,
    predicted: &dyn Fn(usize, usize) -> Predicted,
    tested: &dyn Fn(usize, usize) -> Predicted,
    tail_growth: &[f64],
    alpha: f64,
    seed: u64,
) -> Comparison {
    let (steps, n) = (sim.steps, sim.vehicles);
    let limit = (sim.runs as f64 / TAIL_RUNS_PER_KURTOSIS).max(1.0).ln();
    let mut points = Vec::with_capacity(steps * n);
    for k in 0..steps {
        for i in 0..n {
            let m = sim.at(k, i);
            let pred = predicted(k, i);
            let (pm, pv) = (pred.mean, pred.variance);
            let roundoff = Roundoff::of(&pred);
            let (mean_ci, mut variance_ci) = (mean_interval(m), variance_interval(m));
            let has_data = m.n >= 2.0 && m.mean.is_finite() && m.m2.is_finite();
            // A vehicle beyond the exact prefix has no prediction: simulated only, and left
            // out of the coverage like a point without data.
            let has_prediction = pm.is_finite() && pv.is_finite();
            let tail_limited = k as f64 * tail_growth[i].ln() > limit;
            if tail_limited {
                variance_ci.hi = f64::INFINITY;
            }
            points.push(Point {
                predicted_mean: pm,
                predicted_variance: pv,
                simulated_mean: m.mean,
                simulated_variance: m.variance(),
                mean_ci,
                variance_ci,
                mean_covered: !(has_data && has_prediction) || mean_ci.contains(pm, roundoff.mean),
                variance_covered: !(has_data && has_prediction)
                    || variance_ci.contains(pv, roundoff.variance),
                tail_limited,
                has_data,
                has_prediction,
                roundoff,
            });
        }
    }
    let frac = |it: &mut dyn Iterator<Item = bool>| {
        let (mut hit, mut all) = (0usize, 0usize);
        for b in it {
            hit += b as usize;
            all += 1;
        }
        if all == 0 {
            1.0
        } else {
            hit as f64 / all as f64
        }
    };
    let per_vehicle: Vec<VehicleCoverage> = (0..n)
        .map(|i| {
            let pts: Vec<&Point> = (0..steps)
                .map(|k| &points[k * n + i])
                .filter(|p| p.has_data && p.has_prediction)
                .collect();
            // No point with a prediction and data: the vehicle's figures are NaN (null in
            // summary.json), not a perfect coverage.
            let peak = |f: fn(&Point) -> f64| {
                if pts.is_empty() {
                    f64::NAN
                } else {
                    pts.iter().map(|p| f(p)).fold(0.0, f64::max)
                }
            };
            let frac = |it: &mut dyn Iterator<Item = bool>| {
                if pts.is_empty() {
                    f64::NAN
                } else {
                    frac(it)
                }
            };
            VehicleCoverage {
                index: i + 1,
                mean_coverage: frac(&mut pts.iter().map(|p| p.mean_covered)),
                variance_coverage: frac(&mut pts.iter().map(|p| p.variance_covered)),
                peak_predicted_variance: peak(|p| p.predicted_variance),
                peak_simulated_variance: peak(|p| p.simulated_variance),
                peak_predicted_abs_mean: peak(|p| p.predicted_mean.abs()),
                peak_simulated_abs_mean: peak(|p| p.simulated_mean.abs()),
            }
        })
        .collect();
    let with_data = || points.iter().filter(|p| p.has_data && p.has_prediction);
    let mean_coverage = frac(&mut with_data().map(|p| p.mean_covered));
    let variance_coverage = frac(&mut with_data().map(|p| p.variance_covered));
    let at: Vec<Predicted> = (0..steps * n).map(|p| tested(p / n, p % n)).collect();
    let mean: Vec<f64> = at.iter().map(|p| p.mean).collect();
    let variance: Vec<f64> = at.iter().map(|p| p.variance).collect();
    let upper: Vec<bool> = points.iter().map(|p| p.tail_limited).collect();
    let roundoff: Vec<Roundoff> = at.iter().map(Roundoff::of).collect();
    let test = crate::check::test(
        &sim.groups,
        &crate::check::Predictions {
            mean: &mean,
            variance: &variance,
            roundoff: &roundoff,
            upper: &upper,
        },
        alpha,
        seed,
    );
    // Where the prediction fails: the earliest point whose statistic is above the critical
    // value (each such point departs with family-wise probability 1 - alpha).
    let first_miss = test
        .rejected
        .then(|| {
            (0..steps * n).find_map(|p| {
                let statistic = if test.mean_departs(p) {
                    "mean"
                } else if test.variance_departs(p) {
                    "variance"
                } else {
                    return None;
                };
                Some(FirstMiss {
                    step: p / n,
                    vehicle: p % n + 1,
                    statistic,
                })
            })
        })
        .flatten();
    let departs_at =
        |k: usize| (0..n).any(|i| test.mean_departs(k * n + i) || test.variance_departs(k * n + i));
    let persistent_from = first_miss.and_then(|_| {
        let mut from = None;
        for k in (0..steps).rev() {
            if !departs_at(k) {
                break;
            }
            from = Some(k);
        }
        from
    });
    let random: Vec<usize> = (0..steps * n)
        .filter(|&p| {
            let pt = &points[p];
            pt.has_data && !pt.roundoff.deterministic(pt.predicted_variance)
        })
        .collect();
    let detectable = Detectable::of(
        &random,
        &sim.moments,
        &|p| points[p].predicted_variance,
        test.critical,
        n,
    );
    let decision = if test.rejected {
        Decision::Rejected
    } else if !test.calibrated || detectable.is_some_and(|d| d.too_few_runs()) {
        Decision::Inconclusive
    } else {
        Decision::Confirmed
    };
    let confirmed = decision == Decision::Confirmed;
    let tail_limited_fraction = frac(&mut points.iter().map(|p| p.tail_limited));
    Comparison {
        steps,
        vehicles: n,
        points,
        mean_coverage,
        variance_coverage,
        per_vehicle,
        confirmed,
        decision,
        first_miss,
        persistent_from,
        detectable,
        tail_limited_fraction,
        test,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::Moments;

    /// Synthetic simulations with known answers: Gaussian samples of known mean and
    /// variance at 300 points, 2000 runs each. The true values are covered at about the
    /// nominal 99% (at least the 0.95 bar); shifted ones are not.
    fn synthetic(shift_mean: f64, scale_var: f64) -> Comparison {
        synthetic_at(2000, 99, shift_mean, scale_var)
    }

    fn synthetic_at(runs: usize, seed: u64, shift_mean: f64, scale_var: f64) -> Comparison {
        shifted_from(runs, seed, shift_mean, 0, scale_var)
    }

    /// The mean shifted by `shift_mean` from step `from` on.
    fn shifted_from(
        runs: usize,
        seed: u64,
        shift_mean: f64,
        from: usize,
        scale_var: f64,
    ) -> Comparison {
        let mut state = seed;
        let mut u = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (steps, n) = (100, 3);
        let mut moments = Vec::new();
        let mut groups =
            crate::check::GroupSums::new(crate::check::groups_for(runs, steps * n), steps * n);
        for k in 0..steps {
            for i in 0..n {
                let (mu, sd) = (k as f64 * 0.1 + i as f64, 1.0 + 0.02 * k as f64);
                let x: Vec<f64> = (0..runs)
                    .map(|_| {
                        let (a, b) = (u(), u());
                        mu + sd * (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
                    })
                    .collect();
                for (r, z) in x.iter().enumerate() {
                    groups.add(r, k * n + i, *z);
                }
                moments.push(Moments::of(&x));
            }
        }
        let sim = SimResult {
            runs,
            steps,
            vehicles: n,
            moments,
            trajectories: vec![],
            groups,
        };
        // Round-off scales as of positions of the size of the means.
        let predicted = |k: usize, i: usize| {
            let mean = k as f64 * 0.1 + i as f64 + if k >= from { shift_mean } else { 0.0 };
            let variance = (1.0 + 0.02 * k as f64).powi(2) * scale_var;
            Predicted {
                mean,
                variance,
                mean_scale: mean.abs() + variance.sqrt(),
                variance_scale: variance,
            }
        };
        compare(&sim, &predicted, &[1.0; 3], 0.05, 1)
    }

    #[test]
    fn true_values_are_covered_and_wrong_ones_rejected() {
        let c = synthetic(0.0, 1.0);
        assert!(
            c.mean_coverage >= 0.95 && c.variance_coverage >= 0.95,
            "{} {}",
            c.mean_coverage,
            c.variance_coverage
        );
        assert!(
            c.mean_coverage < 1.0 || c.variance_coverage < 1.0,
            "99% intervals miss now and then"
        );
        assert!(c.confirmed);
        assert_eq!(c.sentence(), "prediction confirmed");
        assert_eq!(c.tail_limited_fraction, 0.0);
        // A mean off by 0.15 standard deviations (5 standard errors at 2000 runs).
        let m = synthetic(0.15, 1.0);
        assert!(m.mean_coverage < 0.5 && !m.confirmed, "{}", m.mean_coverage);
        assert!(
            m.sentence()
                .starts_with("prediction rejected at step 0 for vehicle "),
            "{}",
            m.sentence()
        );
        // A variance 15% too large (the 99% half-width is about 8%).
        let v = synthetic(0.0, 1.15);
        assert!(
            v.variance_coverage < 0.5 && !v.confirmed,
            "{}",
            v.variance_coverage
        );
    }

    /// The detectable variance error means what it says: a prediction too small by 1.3 times
    /// it is rejected in most of 20 seeds, one too small by a third of it in few. Gaussian
    /// data, 300 points, R = 200.
    #[test]
    fn the_detectable_error_is_what_the_test_detects() {
        let d = synthetic_at(200, 5, 0.0, 1.0)
            .detectable
            .unwrap()
            .variance_relative
            .unwrap();
        assert!(d > 0.2 && d < 1.0, "{d}");
        let rate = |factor: f64| {
            (0..20)
                .filter(|&seed| {
                    synthetic_at(200, 1000 + seed, 0.0, 1.0 / (1.0 + factor * d))
                        .test
                        .rejected
                })
                .count()
        };
        let (big, small) = (rate(1.3), rate(0.33));
        assert!(big >= 16, "δ = {d}: 1.3 δ rejected in {big} of 20");
        assert!(small <= 6, "δ = {d}: δ/3 rejected in {small} of 20");
    }

    /// A departure from step 50 on: rejected there, and persistently from there.
    #[test]
    fn a_persistent_departure_is_located() {
        let c = shifted_from(2000, 4, 0.5, 50, 1.0);
        assert_eq!(c.decision, Decision::Rejected);
        assert_eq!(c.first_miss.map(|m| m.step), Some(50));
        assert_eq!(c.persistent_from, Some(50));
        assert!(
            c.sentence().starts_with("prediction rejected at step 50 "),
            "{}",
            c.sentence()
        );
        assert_eq!(synthetic(0.0, 1.0).persistent_from, None);
    }

    /// Not rejected with too few runs to tell the variance from its double: inconclusive, and
    /// the summary says what would have been seen.
    #[test]
    fn too_few_runs_are_inconclusive_not_confirmed() {
        let c = synthetic_at(12, 3, 0.0, 1.0);
        assert!(!c.test.rejected);
        assert_eq!(c.decision, Decision::Inconclusive);
        assert!(!c.confirmed);
        assert!(c.sentence().starts_with("inconclusive"), "{}", c.sentence());
        let d = c.detectable.unwrap();
        assert!(d.too_few_runs());
        assert!(d.runs_for_half > 12, "{d:?}");
        let text = c.detectable_sentence(12);
        assert!(text.starts_with("with 12 runs, "), "{text}");
        assert!(
            text.contains("runs would detect a 50% variance error"),
            "{text}"
        );
        let c = synthetic(0.0, 1.0);
        assert_eq!(c.decision, Decision::Confirmed);
        assert!(!c.detectable.unwrap().too_few_runs());
    }

    #[test]
    fn kurtosis_growth_combines_down_the_string() {
        // Vehicle 2 has heavy tails (ρ4 > ρ2², zero stationary variance); vehicle 3 inherits.
        let g = tail_growth(
            &[Some(0.7), Some(0.8), Some(0.5)],
            &[Some(0.49), Some(0.8), Some(0.25)],
            &[false, false, false],
        );
        assert!((g[0] - 1.0).abs() < 1e-12);
        assert!((g[1] - 0.8 / 0.64).abs() < 1e-12);
        assert_eq!(g[2], g[1]);
        // A non-zero stationary variance with a converging fourth moment: bounded tails.
        let g = tail_growth(&[Some(0.7)], &[Some(0.9)], &[true]);
        assert_eq!(g[0], 1.0);
    }
}
