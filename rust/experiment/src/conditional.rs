//! The leader-conditional prediction (`docs/leader-conditional.md`): where the leader's
//! trajectory is recorded and differs across runs or from its profile (a leader driven by
//! SUMO, or a profile SUMO did not realise), each run is predicted given its own leader.
//!
//! Under Assumption L (the leader's trajectory is independent of the platoon's channel
//! draws), conditioning on run `r`'s leader `Y_r` makes it a deterministic input, so Lemma 2
//! (`lema_statistics`) with leader `Y_r` gives the exact conditional mean `μ_r(k)` and variance
//! `σ²_r(k)` of every tracking error, for Bernoulli, correlated and Markov links alike
//! ([`platoon_mss::predict`]). Then:
//!
//! - the test centres each run on its own prediction: `a_r = ζ_r − μ_r` has mean zero, and
//!   `Σ_r (a_r² − σ²_r) = Σ_r a_r² − R σ̄²` has mean zero with `σ̄² = (1/R) Σ_r σ²_r`, so the
//!   calibrated test ([`platoon_sim::check`]) runs unchanged on the group sums of `a_r`,
//!   against mean 0 and variance `σ̄²` ([`Centred`]);
//! - the ensemble's curves are the exact mixture: the sample mean of the runs has expectation
//!   `μ̄ = (1/R) Σ_r μ_r`, and their (R−1)-normalised sample variance
//!   `(1/R) Σ_r σ²_r + (1/(R−1)) Σ_r (μ_r − μ̄)²` (law of total variance, conditional on the
//!   leaders), each over the runs with data at the point.
//!
//! Cost: one Lemma 2 pass per run (in parallel), `O(R K N n²)` for Bernoulli links;
//! `platoon bench --only conditional` measures it at R = 300, N = 11, K = 200.

use crate::outcome::Prediction;
use platoon_mss::{predict, Moments, Platoon, Point};
use platoon_scenario::Scenario;
use platoon_sim::check::GroupSums;
use rayon::prelude::*;

/// One recorded run: its leader's `y0(k)` (held at its last value where it was not recorded)
/// and its tracking errors `ζ[k][i]`, NaN where the run has no data.
pub struct RecordedRun<'a> {
    pub leader: &'a [f64],
    pub zeta: &'a [Vec<f64>],
}

/// The runs centred on their own predictions: what the calibrated test decides on.
#[derive(Debug, Clone, PartialEq)]
pub struct Centred {
    /// The group sums of `ζ_r − μ_r` at the predicted vehicles, of `ζ_r` beyond them (which
    /// have no prediction and are not tested).
    pub groups: GroupSums,
    /// Per point: mean 0, the average conditional variance `σ̄²` over the runs with data, and
    /// the largest round-off scales of any run (each `a_r` is computed from its run's terms).
    points: Vec<Point>,
    vehicles: usize,
}

impl Centred {
    /// What the centred values at `(k, i)` are tested against; NaN beyond the exact prefix
    /// `exact` and where no run has data.
    pub fn point(&self, k: usize, i: usize, exact: usize) -> Point {
        if i < exact {
            self.points[k * self.vehicles + i]
        } else {
            nan_point()
        }
    }
}

fn nan_point() -> Point {
    Point {
        mean: f64::NAN,
        variance: f64::NAN,
        mean_scale: f64::NAN,
        variance_scale: f64::NAN,
    }
}

/// Per point, over the runs with data: the count, the running mean and central sum of squares
/// of `μ_r` (Welford: the spread of means that differ by little stays exact), the sum of
/// `σ²_r` and of the variance scales, and the largest mean scale.
#[derive(Clone, Copy, Default)]
struct Acc {
    n: f64,
    mean: f64,
    m2: f64,
    variance: f64,
    variance_scale: f64,
    mean_scale: f64,
}

impl Acc {
    fn add(&mut self, p: &Point) {
        self.n += 1.0;
        let d = p.mean - self.mean;
        self.mean += d / self.n;
        self.m2 += d * (p.mean - self.mean);
        self.variance += p.variance;
        self.variance_scale += p.variance_scale;
        self.mean_scale = self.mean_scale.max(p.mean_scale);
    }

    /// The mixture's point: `μ̄` and `σ̄² + m2/(n − 1)`.
    fn mixture(&self) -> Point {
        if self.n == 0.0 {
            return nan_point();
        }
        let spread = if self.n > 1.0 {
            self.m2 / (self.n - 1.0)
        } else {
            0.0
        };
        Point {
            mean: self.mean,
            variance: self.variance / self.n + spread,
            mean_scale: self.mean_scale,
            variance_scale: self.variance_scale / self.n,
        }
    }

    fn centred(&self) -> Point {
        if self.n == 0.0 {
            return nan_point();
        }
        Point {
            mean: 0.0,
            variance: self.variance / self.n,
            mean_scale: self.mean_scale,
            variance_scale: self.variance_scale / self.n,
        }
    }
}

/// Runs predicted at once: enough to keep both cores busy, few enough that their moments are
/// small.
const RUNS_AT_ONCE: usize = 32;

impl Prediction {
    /// The leader-conditional prediction of `runs` (module doc): the ensemble's curves are the
    /// mixture over the runs, the test's groups the runs centred on their own predictions.
    /// `each(r, moments)` gets run `r`'s own prediction (for recording it beside the run), in
    /// run order.
    pub fn given_leaders(
        s: &Scenario,
        platoon: &Platoon,
        runs: &[RecordedRun],
        each: &mut dyn FnMut(usize, &Moments),
    ) -> Self {
        let steps = s.steps + 1;
        let mut p = Self::theory(s, platoon, steps);
        let n = s.vehicles.len();
        let m = p.prefix.vehicles.max(1).min(n);
        let exact = platoon.prefix(m.max(1));
        let mut acc = vec![Acc::default(); steps * n];
        let mut groups = GroupSums::new(runs.len(), steps * n);
        for (c, chunk) in runs.chunks(RUNS_AT_ONCE).enumerate() {
            let moments: Vec<Moments> = chunk
                .par_iter()
                .map(|r| predict(&exact, &r.leader[..steps], &|_| {}).expect("exact prefix"))
                .collect();
            for (j, (run, mo)) in chunk.iter().zip(&moments).enumerate() {
                let r = c * RUNS_AT_ONCE + j;
                for k in 0..steps {
                    for i in 0..n {
                        let z = run.zeta[k][i];
                        if i < m {
                            let pt = mo.point(k, i);
                            if z.is_finite() {
                                acc[k * n + i].add(pt);
                            }
                            groups.add(r, k * n + i, z - pt.mean);
                        } else {
                            groups.add(r, k * n + i, z);
                        }
                    }
                }
                each(r, mo);
            }
        }
        let mut mixture = Vec::with_capacity(steps * m);
        for k in 0..steps {
            mixture.extend((0..m).map(|i| acc[k * n + i].mixture()));
        }
        p.pred = Moments::from_points(m, mixture);
        p.conditional = Some(std::sync::Arc::new(Centred {
            groups,
            points: acc.iter().map(Acc::centred).collect(),
            vehicles: n,
        }));
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn scenario(stem: &str, edit: &dyn Fn(String) -> String) -> Scenario {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../sumo_scenarios")
            .join(format!("{stem}.toml"));
        Scenario::parse(&edit(std::fs::read_to_string(&path).unwrap()), &path).unwrap()
    }

    /// Four recorded leaders, as SUMO might drive them: cruising, braking to a stop at
    /// different steps, speeding up; `steps + 1` positions each, from 0.
    fn leaders(steps: usize, v: f64) -> Vec<Vec<f64>> {
        (0..4)
            .map(|r| {
                let mut y = vec![0.0; steps + 1];
                let mut speed = v;
                for k in 1..=steps {
                    y[k] = y[k - 1] + speed;
                    match r {
                        1 if k > 10 => speed = (speed - 2.0f64).max(0.0),
                        2 if k > 25 => speed = (speed - 0.7f64).max(0.0),
                        3 if k > 5 && k < 30 => speed += 0.5,
                        _ => {}
                    }
                }
                y
            })
            .collect()
    }

    /// The brute force: every run's Lemma 2 from the dense Kronecker formulas, then the
    /// mixture by its definition, over the runs with data at each point.
    fn brute_force(
        dense: &dyn Fn(&[f64]) -> (Vec<f64>, Vec<f64>),
        leaders: &[Vec<f64>],
        zeta: &[Vec<Vec<f64>>],
        n: usize,
    ) -> (Vec<f64>, Vec<f64>, Vec<Vec<f64>>) {
        let per_run: Vec<(Vec<f64>, Vec<f64>)> = leaders.iter().map(|y| dense(y)).collect();
        let points = leaders[0].len() * n;
        let (mut mean, mut var) = (vec![f64::NAN; points], vec![f64::NAN; points]);
        for p in 0..points {
            let with: Vec<usize> = (0..leaders.len())
                .filter(|&r| zeta[r][p / n][p % n].is_finite())
                .collect();
            if with.is_empty() {
                continue;
            }
            let r = with.len() as f64;
            let mu = with.iter().map(|&j| per_run[j].0[p]).sum::<f64>() / r;
            let within = with.iter().map(|&j| per_run[j].1[p]).sum::<f64>() / r;
            let spread = if with.len() > 1 {
                with.iter()
                    .map(|&j| (per_run[j].0[p] - mu).powi(2))
                    .sum::<f64>()
                    / (r - 1.0)
            } else {
                0.0
            };
            (mean[p], var[p]) = (mu, within + spread);
        }
        let means = per_run.into_iter().map(|(m, _)| m).collect();
        (mean, var, means)
    }

    /// Synthetic tracking errors: any numbers serve (the prediction depends on them only
    /// through which points have data); run 2 loses its data from step 30 on.
    fn zetas(runs: usize, steps: usize, n: usize) -> Vec<Vec<Vec<f64>>> {
        (0..runs)
            .map(|r| {
                (0..=steps)
                    .map(|k| {
                        (0..n)
                            .map(|i| {
                                if r == 2 && k >= 30 {
                                    f64::NAN
                                } else {
                                    ((r * 31 + k * 7 + i * 3) % 17) as f64 * 0.1 - 0.8
                                }
                            })
                            .collect()
                    })
                    .collect()
            })
            .collect()
    }

    /// Checks [`Prediction::given_leaders`] against [`brute_force`]: the mixture to the
    /// dense reference's accuracy (1e-9 of the largest mean, 1e-8 of the largest variance,
    /// as in `rust/mss/tests/structured_vs_dense.rs`), and the test's groups are the runs
    /// centred on their own dense means.
    fn check(s: &Scenario, dense: &dyn Fn(&[f64]) -> (Vec<f64>, Vec<f64>)) {
        let n = s.vehicles.len();
        let ys = leaders(s.steps, s.leader.initial_speed() * s.step_length);
        let zs = zetas(ys.len(), s.steps, n);
        let runs: Vec<RecordedRun> = ys
            .iter()
            .zip(&zs)
            .map(|(y, z)| RecordedRun { leader: y, zeta: z })
            .collect();
        let mut seen = Vec::new();
        let p = Prediction::given_leaders(s, &s.platoon(), &runs, &mut |r, _| seen.push(r));
        assert_eq!(seen, vec![0, 1, 2, 3]);
        assert!(p.leader_conditional());
        let (mean, var, means) = brute_force(dense, &ys, &zs, n);
        let scale_m = mean.iter().fold(1.0f64, |a, x| a.max(x.abs()));
        let scale_v = var.iter().fold(1.0f64, |a, x| a.max(x.abs()));
        // The leaders' spread across runs is most of the variance: the test would catch a
        // missing term.
        assert!(var.iter().any(|v| *v > 1.0), "{scale_v}");
        for k in 0..=s.steps {
            for i in 0..n {
                let at = k * n + i;
                assert!(
                    (p.mean(k, i) - mean[at]).abs() <= 1e-9 * scale_m,
                    "{}: mean k={k} i={i}: {} vs {}",
                    s.name,
                    p.mean(k, i),
                    mean[at]
                );
                assert!(
                    (p.variance(k, i) - var[at]).abs() <= 1e-8 * scale_v,
                    "{}: variance k={k} i={i}: {} vs {}",
                    s.name,
                    p.variance(k, i),
                    var[at]
                );
            }
        }
        // The groups (every run its own) hold ζ_r − μ_r.
        let c = p.conditional.as_ref().unwrap();
        for (r, z) in zs.iter().enumerate() {
            for (k, row) in z.iter().enumerate() {
                for (i, zk) in row.iter().enumerate() {
                    let m = &c.groups.moments[(k * n + i) * c.groups.groups + r];
                    if zk.is_finite() {
                        let want = zk - means[r][k * n + i];
                        assert!((m.mean - want).abs() <= 1e-9 * scale_m, "run {r} k={k}");
                    } else {
                        assert_eq!(m.n, 0.0);
                    }
                }
            }
        }
    }

    #[test]
    fn the_mixture_is_the_brute_force_over_dense_predictions() {
        // Bernoulli links with a common shock (correlated in space), from rest and formed in
        // motion.
        for start in ["", "\n[platoon]\nstart = \"cruise\"\n"] {
            let s = scenario("paper/common-shock-heterogeneous", &|t| {
                format!("{t}{start}").replace("steps = ", "steps = 60 #")
            });
            let dense = platoon_mss::dense::lemma1(&s.platoon());
            let n = s.vehicles.len();
            check(&s, &|y| {
                let out = dense.moments(y);
                (
                    out.iter().flat_map(|(m, _)| m.iter().copied()).collect(),
                    out.iter().flat_map(|(_, v)| v.iter().copied()).collect(),
                )
            });
            assert_eq!(n, s.vehicles.len());
        }
        // Bursty links (Gilbert-Elliott per link), three followers: the product chain.
        let s = scenario("checks/gilbert-elliott-bursts", &|t| {
            t.replace("count = 10", "count = 3")
                .replace("steps = 200", "steps = 60")
        });
        let pl = s.platoon();
        let dense = platoon_mss::markov::dense::DenseMjls::new(&pl, pl.markov_links().unwrap());
        check(&s, &|y| dense.moments(y));
    }
}
