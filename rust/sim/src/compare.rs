//! Predicted against simulated: every `(step, vehicle)` point with its 99% intervals and the
//! coverage figures, which describe, and the calibrated test ([`crate::check`]), which decides
//! whether the prediction is confirmed and where it fails.

use crate::stats::{mean_interval, variance_interval, Interval};
use crate::SimResult;

/// Differences below a micrometre (mean) or 1e-9 m² (variance) are not misses: points that
/// are zero in both, up to round-off of positions of order 1e4 m, count as covered.
pub const MEAN_FLOOR: f64 = 1e-6;
pub const VARIANCE_FLOOR: f64 = 1e-9;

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
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FirstMiss {
    pub step: usize,
    /// 1-based.
    pub vehicle: usize,
    pub statistic: &'static str,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    pub steps: usize,
    pub vehicles: usize,
    pub points: Vec<Point>,
    pub mean_coverage: f64,
    pub variance_coverage: f64,
    pub per_vehicle: Vec<VehicleCoverage>,
    pub confirmed: bool,
    pub first_miss: Option<FirstMiss>,
    /// Fraction of points whose variance was checked one-sided.
    pub tail_limited_fraction: f64,
    /// The calibrated test ([`crate::check`]) that decides `confirmed` and `first_miss`.
    pub test: crate::check::TestResult,
}

impl Comparison {
    pub fn at(&self, k: usize, i: usize) -> &Point {
        &self.points[k * self.vehicles + i]
    }

    /// "prediction confirmed", or "prediction rejected at step k for vehicle i".
    pub fn sentence(&self) -> String {
        match (self.confirmed, self.first_miss) {
            (true, _) => "prediction confirmed".to_string(),
            (false, Some(m)) => format!(
                "prediction rejected at step {} for vehicle {} ({})",
                m.step, m.vehicle, m.statistic
            ),
            (false, None) => "prediction rejected".to_string(),
        }
    }
}

/// Compares `predicted` (`mean(k, i)`, `variance(k, i)`) with the simulated runs: the
/// calibrated test at family-wise level `alpha` decides (its resamples drawn from `seed`), and
/// the 99% pointwise intervals and their coverage describe.
pub fn compare(
    sim: &SimResult,
    predicted_mean: &dyn Fn(usize, usize) -> f64,
    predicted_variance: &dyn Fn(usize, usize) -> f64,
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
            let (pm, pv) = (predicted_mean(k, i), predicted_variance(k, i));
            let (mean_ci, mut variance_ci) = (mean_interval(m), variance_interval(m));
            let has_data = m.n >= 2.0 && m.mean.is_finite() && m.m2.is_finite();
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
                mean_covered: !has_data || mean_ci.contains(pm, MEAN_FLOOR),
                variance_covered: !has_data || variance_ci.contains(pv, VARIANCE_FLOOR),
                tail_limited,
                has_data,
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
                .filter(|p| p.has_data)
                .collect();
            let peak = |f: fn(&Point) -> f64| pts.iter().map(|p| f(p)).fold(0.0, f64::max);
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
    let with_data = || points.iter().filter(|p| p.has_data);
    let mean_coverage = frac(&mut with_data().map(|p| p.mean_covered));
    let variance_coverage = frac(&mut with_data().map(|p| p.variance_covered));
    let mean: Vec<f64> = points.iter().map(|p| p.predicted_mean).collect();
    let variance: Vec<f64> = points.iter().map(|p| p.predicted_variance).collect();
    let upper: Vec<bool> = points.iter().map(|p| p.tail_limited).collect();
    let test = crate::check::test(&sim.groups, &mean, &variance, &upper, alpha, seed);
    let confirmed = !test.rejected;
    // Where the prediction fails: the earliest point whose statistic is above the critical
    // value (each such point departs with family-wise probability 1 - alpha).
    let first_miss = (!confirmed)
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
    let tail_limited_fraction = frac(&mut points.iter().map(|p| p.tail_limited));
    Comparison {
        steps,
        vehicles: n,
        points,
        mean_coverage,
        variance_coverage,
        per_vehicle,
        confirmed,
        first_miss,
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
        let mut state = 99u64;
        let mut u = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (steps, n, runs) = (100, 3, 2000);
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
        let mean = |k: usize, i: usize| k as f64 * 0.1 + i as f64 + shift_mean;
        let var = |k: usize, _i: usize| (1.0 + 0.02 * k as f64).powi(2) * scale_var;
        compare(&sim, &mean, &var, &[1.0; 3], 0.05, 1)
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
