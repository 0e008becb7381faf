//! A prediction beside simulated runs: the Lemma 2 curves of a scenario, their comparison
//! with runs of the linear model or of SUMO ([`platoon_sim::compare`]), and `summary.json`,
//! the contract other tools read.

use crate::analysis::{report, Report};
use crate::budget::{check_run, memory_budget, run_prefix, time_budget, BudgetError, Prefix};
use platoon_mss::predict;
use platoon_scenario::{Leader, Scenario};
use platoon_sim::compare::{
    compare, compare_tested, tail_growth, Comparison, Decision, Detectable, ROUNDOFF_RELATIVE,
};
use platoon_sim::{simulate, SimResult};
use serde::Serialize;

/// Why a scenario cannot be run and compared: bad input (exit code 2 in the CLI).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    #[error("--runs must be at least 2 (a variance needs two runs), got {0}")]
    TooFewRuns(usize),
    #[error("{file}: channel model \"{model}\" declares P_Theta but has no sampler; use independent, common-shock, gilbert-elliott, markov or distance to simulate")]
    NoSampler { file: String, model: String },
    #[error("{0}: the leader is driven by SUMO (leader.driven_by = \"sumo\"): only `platoon cosim` can run it")]
    SumoLeader(String),
    #[error(transparent)]
    Budget(#[from] crate::budget::BudgetError),
}

/// The checks `simulate` and `cosim` share: enough runs and a channel model that samples.
/// The prediction is exact for every vehicle, or for the leading ones the budget and the
/// channel allow ([`check_memory`]); the others are simulated only.
pub fn check_sampling(s: &Scenario, runs: usize) -> Result<(), RunError> {
    let file = s.path.display().to_string();
    if runs < 2 {
        return Err(RunError::TooFewRuns(runs));
    }
    if !s.channel.can_sample() {
        return Err(RunError::NoSampler {
            file,
            model: s.channel.name().to_string(),
        });
    }
    Ok(())
}

/// What a run of `runs` runs (keeping `keep` trajectories; `runs_held`: every run's record
/// kept until the end, as `cosim` does) will hold, against the memory budget: the vehicles
/// whose prediction is exact, or the error that names the field.
pub fn check_memory(
    s: &Scenario,
    runs: usize,
    keep: usize,
    runs_held: bool,
) -> Result<Prefix, RunError> {
    let budget = memory_budget()?;
    time_budget()?;
    let platoon = s.platoon();
    let prefix = run_prefix(&platoon, s.steps + 1);
    if prefix.vehicles == 0 {
        return Err(BudgetError::TooLarge {
            file: s.path.display().to_string(),
            field: "steps",
            needed: platoon_mss::memory_bytes(&platoon, 1),
            budget,
            way_out: "not even the first vehicle's prediction fits the memory and time budgets; give fewer steps, or raise PLATOON_MEMORY or PLATOON_TIME".into(),
        }
        .into());
    }
    check_run(s, &platoon, runs, keep, prefix.vehicles, runs_held, budget)?;
    Ok(prefix)
}

/// `simulate` needs the checks of [`check_sampling`] and a leader it can compute.
pub fn check_runs(s: &Scenario, runs: usize) -> Result<(), RunError> {
    check_sampling(s, runs)?;
    if matches!(s.leader, Leader::Sumo { .. }) {
        return Err(RunError::SumoLeader(s.path.display().to_string()));
    }
    Ok(())
}

/// `summary.json`. Keys are a contract: other tools read them.
#[derive(Debug, Serialize)]
pub struct Summary {
    pub name: String,
    pub runs: usize,
    pub seed: u64,
    pub steps: usize,
    pub step_length: f64,
    pub channel_model: String,
    /// The analysis verdict: `"mss"`, `"not-mss"` or `"undetermined"`.
    pub verdict: String,
    pub mean_coverage: f64,
    pub variance_coverage: f64,
    /// "prediction confirmed" or "prediction rejected at step k for vehicle i (...)", decided
    /// by the calibrated test below.
    pub conclusion: String,
    /// `decision == "confirmed"`.
    pub confirmed: bool,
    /// `"confirmed"`, `"rejected"`, or `"inconclusive"`: not rejected, but the runs could not
    /// tell the predicted variance from its double (see `detectable`).
    pub decision: Decision,
    /// A rejection: the earliest point above the critical value (0-based step, 1-based
    /// vehicle, `"mean"` or `"variance"`); `null` otherwise.
    pub first_departure: Option<platoon_sim::compare::FirstMiss>,
    /// A rejection: the earliest step from which every later step departs (`null` when the
    /// departure does not persist to the end).
    pub persistent_from: Option<usize>,
    /// What this run count can detect with probability 0.9, at the point of the largest
    /// predicted variance; `null` when no point is random.
    pub detectable: Option<DetectableSummary>,
    /// The calibrated test: its family-wise false-rejection rate, its method, the largest
    /// studentised statistic over all points, the bootstrap critical value and p-value, and
    /// the resamples and groups of runs it used.
    pub alpha: f64,
    pub test: String,
    pub test_statistic: f64,
    pub critical_value: f64,
    pub p_value: f64,
    pub bootstrap_replicates: usize,
    pub bootstrap_groups: usize,
    /// Whether the runs can calibrate the test at all: the bootstrap over `bootstrap_groups`
    /// units can reach the critical value of a max over `test_statistics` statistics
    /// (`platoon_sim::check::calibration_floor`). `false`: "inconclusive: too few runs to
    /// test", never "rejected" (except by a deterministic point off its prediction).
    pub test_calibrated: bool,
    /// The pointwise statistics in the max (mean and variance at every random point).
    pub test_statistics: usize,
    /// The fewest runs that can calibrate a test of this many statistics.
    pub min_runs: usize,
    /// Fraction of (step, vehicle) points whose variance was checked one-sided because the
    /// fourth moment outgrows the square of the second (heavy tails).
    pub tail_limited_fraction: f64,
    pub confidence: f64,
    /// The largest round-off tolerance of a mean [m] and of a variance [m²] at any point:
    /// differences below a point's tolerance are rounding, not misses. Each point's tolerance
    /// is relative to the size of the terms its prediction was computed from
    /// (`roundoff_relative` times it; `platoon_sim::compare::Roundoff`).
    pub mean_floor: f64,
    pub variance_floor: f64,
    pub roundoff_relative: f64,
    pub vehicles: Vec<VehicleSummary>,
    /// The vehicles whose prediction is exact, so compared and tested: 1 to `tested_vehicles`
    /// (all, unless a channel or the memory budget limits the exact moments).
    pub tested_vehicles: usize,
    /// Why the vehicles behind `tested_vehicles` are simulated only; `null` when none is.
    pub simulated_only: Option<String>,
    /// Assumptions of the paper the scenario breaks, as sentences; empty when none.
    pub assumptions: Vec<String>,
    /// A co-simulation: what SUMO did differently from the linear model, from the first step
    /// where it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sumo_departures: Option<SumoDepartures>,
    /// A co-simulation: which background traffic the runs saw, `"same"` (every run the same
    /// SUMO draws) or `"per-run"` (each run its own), from `sumo.traffic`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub traffic: Option<&'static str>,
    /// Whether each run was predicted given its own recorded leader (a leader driven by SUMO,
    /// or a profile SUMO did not realise): the curves are then the mixture over the runs, and
    /// the test centres each run on its own prediction (`docs/leader-conditional.md`).
    pub leader_conditional: bool,
    /// A co-simulation: per run, up to which step it was the linear model given its leader.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub linear_until: Option<LinearUntil>,
}

/// Per run, the first step at which SUMO did something to a follower that the linear model
/// does not (any kind of `sumo_departures` on vehicles 1..N, or the leader going missing):
/// before it, the run is the linear model given its leader, and the prediction is exact there.
/// The leader's own events are not departures: it is the model's input.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinearUntil {
    /// `steps` (the horizon plus one) for a run that was linear throughout.
    pub per_run: Vec<usize>,
    /// The earliest over the runs: every run is the linear model before it.
    pub first_step: usize,
    /// Of the run-steps before `first_step`, and from it on, the fraction that were linear.
    pub fraction_before: f64,
    pub fraction_after: f64,
}

impl LinearUntil {
    /// From each run's first non-linear step (`None`: linear throughout) over `steps` steps.
    pub fn of(firsts: &[Option<usize>], steps: usize) -> Self {
        let per_run: Vec<usize> = firsts
            .iter()
            .map(|f| f.unwrap_or(steps).min(steps))
            .collect();
        let first_step = per_run.iter().copied().min().unwrap_or(steps);
        let after = ((steps - first_step) * per_run.len()) as f64;
        let linear_after: usize = per_run.iter().map(|&u| u - first_step).sum();
        Self {
            fraction_before: if first_step == 0 { f64::NAN } else { 1.0 },
            fraction_after: if after == 0.0 {
                f64::NAN
            } else {
                linear_after as f64 / after
            },
            per_run,
            first_step,
        }
    }
}

/// [`Detectable`] and its sentence.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectableSummary {
    #[serde(flatten)]
    pub figures: Detectable,
    pub sentence: String,
}

/// What SUMO did that the linear model does not, over all runs of a co-simulation.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SumoDepartures {
    /// The earliest step with any event (the statistics from there on are not the model's).
    pub first_step: Option<usize>,
    /// One entry per kind that happened, ordered by its first step.
    pub kinds: Vec<DepartureKind>,
}

/// One kind of SUMO event over all runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DepartureKind {
    /// As in `departures.json`: `lane_end`, `emergency_stop`, `vtype_limit`, `red_light`,
    /// `vehicle_ahead`, `left_network`, `not_realised`, `lane_change`, `clipped`, `collided`,
    /// `teleported`, `missing`.
    pub kind: String,
    pub what: String,
    /// (step, vehicle, run) events in all.
    pub events: usize,
    /// Runs with at least one.
    pub runs: usize,
    /// The earliest, and where.
    pub first_step: usize,
    pub run: u64,
    pub vehicle: usize,
}

#[derive(Debug, Serialize)]
pub struct VehicleSummary {
    /// `index`, the coverages and the peaks of the vehicle.
    #[serde(flatten)]
    pub coverage: platoon_sim::compare::VehicleCoverage,
    /// Per-step growth factor of the kurtosis of ζ_i (1 or less: bounded tails).
    pub kurtosis_growth: f64,
}

/// The assumptions of the paper a scenario breaks.
pub fn broken_assumptions(s: &Scenario, rep: &Report) -> Vec<String> {
    let mut out = s.channel.declared().broken_assumptions;
    for v in &rep.vehicles {
        if v.rho_ideal.is_some_and(|r| r >= 1.0) {
            out.push(format!(
                "Assumption 3.1 (T_i stable): vehicle {}'s loop is unstable even with perfect links (rho = {:.5})",
                v.index,
                v.rho_ideal.unwrap()
            ));
        }
    }
    out
}

/// A simulation beside its prediction.
pub struct Outcome {
    pub sim: SimResult,
    pub cmp: Comparison,
    pub rep: Report,
    /// Per-vehicle kurtosis growth factor ([`tail_growth`]).
    pub growth: Vec<f64>,
    /// The vehicles compared and tested (those whose prediction is exact); the others are
    /// simulated only.
    pub prefix: Prefix,
    /// Whether each run was predicted given its own recorded leader ([`crate::conditional`]).
    pub leader_conditional: bool,
}

/// Simulation and comparison. `progress` is called with the number of runs done. The
/// scenario must pass [`check_runs`].
pub fn simulate_and_compare(
    s: &Scenario,
    runs: usize,
    keep: usize,
    alpha: f64,
    progress: &(dyn Fn(usize) + Sync),
) -> Outcome {
    beside_prediction(s, alpha, || simulate(s, runs, keep, progress))
}

/// [`simulate_and_compare`] with the links' outcomes replayed from a trace
/// ([`platoon_sim::Given`]): `s` is the scenario with the chain fitted to the trace, which the
/// prediction is from.
pub fn simulate_and_compare_given(
    s: &Scenario,
    given: platoon_sim::Given,
    keep: usize,
    alpha: f64,
    progress: &(dyn Fn(usize) + Sync),
) -> Outcome {
    beside_prediction(s, alpha, || {
        platoon_sim::simulate_given(s, given, keep, progress)
    })
}

/// `sim` compared with the prediction of `s`. The prediction and the fourth-moment radii are
/// single-threaded: they run beside the (parallel) simulation rather than after it.
fn beside_prediction(s: &Scenario, alpha: f64, sim: impl FnOnce() -> SimResult + Send) -> Outcome {
    let platoon = s.platoon();
    let (sim, prepared) = rayon::join(sim, || Prediction::of(s, &platoon).with_alpha(alpha));
    prepared.compare(sim)
}

/// Everything the comparison needs from the theory: the analysis, the Lemma 2 curves and
/// the kurtosis growth per vehicle.
#[derive(Clone)]
pub struct Prediction {
    pub(crate) rep: Report,
    /// The vehicles whose moments are exact (all, or the leading ones: [`Prefix`]); `pred`
    /// holds those.
    pub(crate) prefix: Prefix,
    /// The ensemble's curves: Lemma 2 for one leader, or the mixture over the runs of their
    /// leader-conditional predictions ([`crate::conditional`]).
    pub(crate) pred: platoon_mss::Moments,
    pub(crate) growth: Vec<f64>,
    /// The calibrated test's family-wise level, and the seed of its resamples (the
    /// scenario's, so the same seed gives the same conclusion).
    pub(crate) alpha: f64,
    pub(crate) seed: u64,
    /// Given each run's recorded leader: the runs centred on their own predictions, which the
    /// test decides on, in place of the moments about `pred`.
    pub(crate) conditional: Option<std::sync::Arc<crate::conditional::Centred>>,
}

/// The calibrated test's default family-wise false-rejection rate (`--alpha`).
pub const DEFAULT_ALPHA: f64 = 0.05;

impl Prediction {
    pub fn of(s: &Scenario, platoon: &platoon_mss::Platoon) -> Self {
        Self::with_leader(s, platoon, &s.leader_trajectory())
    }

    /// The prediction for a given leader trajectory `y0(k)`, the same for every run.
    pub fn with_leader(s: &Scenario, platoon: &platoon_mss::Platoon, y0: &[f64]) -> Self {
        let mut p = Self::theory(s, platoon, y0.len());
        let exact = platoon.prefix(p.prefix.vehicles.max(1));
        p.pred = predict(&exact, y0, &|_| {}).expect("within the exact prefix");
        p
    }

    /// Everything but the curves: the analysis, the exact prefix for `steps` steps and the
    /// kurtosis growth.
    pub(crate) fn theory(s: &Scenario, platoon: &platoon_mss::Platoon, steps: usize) -> Self {
        let (mut rep, an, st) = report(s);
        let prefix = run_prefix(platoon, steps);
        let r2: Vec<_> = an.vehicles.iter().map(|v| v.rho_second_moment).collect();
        let r4 = platoon_mss::fourth_moment_radii(platoon);
        for (v, r) in rep.vehicles.iter_mut().zip(&r4) {
            v.rho_fourth_moment = *r;
        }
        let nonzero: Vec<bool> = st
            .variance
            .iter()
            .map(|v| v.is_some_and(|x| x > 0.0))
            .collect();
        let growth = tail_growth(&r2, &r4, &nonzero);
        Self {
            rep,
            prefix,
            pred: platoon_mss::Moments::from_points(platoon.len(), Vec::new()),
            growth,
            alpha: DEFAULT_ALPHA,
            seed: s.seed,
            conditional: None,
        }
    }

    /// Whether the test centres each run on its own prediction given its recorded leader
    /// ([`Self::given_leaders`]).
    pub fn leader_conditional(&self) -> bool {
        self.conditional.is_some()
    }

    /// The same prediction with every variance multiplied by `factor`: a wrong prediction, for
    /// measuring the test's power.
    pub fn scaled_variance(mut self, factor: f64) -> Self {
        self.pred.scale_variance(factor);
        self
    }

    /// The same prediction, its test's resamples drawn from `seed` (a scenario's seed, for
    /// the runs of that seed).
    pub fn with_seed(self, seed: u64) -> Self {
        Self { seed, ..self }
    }

    /// The same prediction, tested at family-wise level `alpha`.
    pub fn with_alpha(self, alpha: f64) -> Self {
        Self { alpha, ..self }
    }

    /// The predicted point, NaN beyond the exact prefix ([`Self::prefix`]).
    pub fn point(&self, k: usize, i: usize) -> platoon_mss::Point {
        if i < self.prefix.vehicles {
            *self.pred.point(k, i)
        } else {
            platoon_mss::Point {
                mean: f64::NAN,
                variance: f64::NAN,
                mean_scale: f64::NAN,
                variance_scale: f64::NAN,
            }
        }
    }

    pub fn mean(&self, k: usize, i: usize) -> f64 {
        self.point(k, i).mean
    }

    pub fn variance(&self, k: usize, i: usize) -> f64 {
        self.point(k, i).variance
    }

    /// The vehicles whose prediction is exact.
    pub fn prefix(&self) -> &Prefix {
        &self.prefix
    }

    /// The simulated statistics (linear model or SUMO) against this prediction.
    pub fn compare(self, mut sim: SimResult) -> Outcome {
        let cmp = match &self.conditional {
            None => compare(
                &sim,
                &|k, i| self.point(k, i),
                &self.growth,
                self.alpha,
                self.seed,
            ),
            Some(c) => {
                // The test decides on the runs centred on their own predictions.
                sim.groups = c.groups.clone();
                compare_tested(
                    &sim,
                    &|k, i| self.point(k, i),
                    &|k, i| c.point(k, i, self.prefix.vehicles),
                    &self.growth,
                    self.alpha,
                    self.seed,
                )
            }
        };
        Outcome {
            sim,
            cmp,
            leader_conditional: self.conditional.is_some(),
            rep: self.rep,
            growth: self.growth,
            prefix: self.prefix,
        }
    }
}

/// `x`, or `big` for an infinite value (a deterministic point that departs), so that
/// `summary.json` stays JSON.
fn finite_or(x: f64, big: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        big
    }
}

/// What `summary.json` says of the scenario, beside the runs and their comparison.
pub struct Head<'a> {
    pub name: &'a str,
    pub seed: u64,
    pub step_length: f64,
    pub channel_model: &'a str,
    /// The analysis verdict: `"mss"`, `"not-mss"` or `"undetermined"`.
    pub verdict: String,
    pub assumptions: Vec<String>,
}

impl Summary {
    /// `summary.json` of an outcome; `extra` are broken assumptions found while running.
    pub fn of(s: &Scenario, o: &Outcome, extra: Vec<String>) -> Self {
        let mut assumptions = broken_assumptions(s, &o.rep);
        assumptions.extend(extra);
        Self::of_parts(
            Head {
                name: &s.name,
                seed: s.seed,
                step_length: s.step_length,
                channel_model: s.channel.name(),
                verdict: o.rep.verdict.to_string(),
                assumptions,
            },
            &o.sim,
            &o.cmp,
            &o.growth,
            &o.prefix,
            o.leader_conditional,
        )
    }

    /// `summary.json` from its parts: any loop's runs beside its prediction (the paper's, or a
    /// look-ahead platoon's: [`crate::lookahead::simulate_and_compare`]).
    pub fn of_parts(
        head: Head,
        sim: &SimResult,
        cmp: &Comparison,
        growth: &[f64],
        prefix: &Prefix,
        leader_conditional: bool,
    ) -> Self {
        Summary {
            name: head.name.to_string(),
            runs: sim.runs,
            seed: head.seed,
            steps: cmp.steps,
            step_length: head.step_length,
            channel_model: head.channel_model.to_string(),
            verdict: head.verdict,
            mean_coverage: cmp.mean_coverage,
            variance_coverage: cmp.variance_coverage,
            conclusion: cmp.sentence(),
            confirmed: cmp.confirmed,
            decision: cmp.decision,
            first_departure: cmp.first_miss,
            persistent_from: cmp.persistent_from,
            detectable: cmp.detectable.map(|figures| DetectableSummary {
                figures,
                sentence: figures.sentence(sim.runs),
            }),
            alpha: cmp.test.alpha,
            test: platoon_sim::check::METHOD.to_string(),
            test_statistic: finite_or(cmp.test.statistic, 1e300),
            critical_value: cmp.test.critical,
            p_value: cmp.test.p_value,
            bootstrap_replicates: cmp.test.replicates,
            bootstrap_groups: cmp.test.groups,
            test_calibrated: cmp.test.calibrated,
            test_statistics: cmp.test.statistics,
            min_runs: cmp.test.min_runs,
            tail_limited_fraction: cmp.tail_limited_fraction,
            confidence: platoon_sim::stats::CONFIDENCE,
            mean_floor: cmp
                .points
                .iter()
                .map(|p| p.roundoff.mean)
                .fold(0.0, f64::max),
            variance_floor: cmp
                .points
                .iter()
                .map(|p| p.roundoff.variance)
                .fold(0.0, f64::max),
            roundoff_relative: ROUNDOFF_RELATIVE,
            vehicles: cmp
                .per_vehicle
                .iter()
                .map(|v| VehicleSummary {
                    coverage: v.clone(),
                    kurtosis_growth: growth[v.index - 1],
                })
                .collect(),
            tested_vehicles: prefix.vehicles,
            simulated_only: (!prefix.complete()).then(|| prefix.sentence()),
            assumptions: head.assumptions,
            sumo_departures: None,
            traffic: None,
            leader_conditional,
            linear_until: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn scenario(stem: &str) -> Scenario {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../sumo_scenarios")
            .join(format!("{stem}.toml"));
        Scenario::load(&path).unwrap()
    }

    /// What cannot be run is said before anything runs, as a typed error naming the file.
    #[test]
    fn runs_that_cannot_be_compared_are_refused_with_the_reason() {
        let s = scenario("paper/homogeneous-p090");
        assert_eq!(check_runs(&s, 1), Err(RunError::TooFewRuns(1)));
        assert_eq!(check_runs(&s, 2), Ok(()));
        let leader = scenario("motorway/motorway");
        assert!(
            matches!(check_runs(&leader, 10), Err(RunError::SumoLeader(f)) if f.contains("motorway"))
        );
        assert_eq!(check_sampling(&leader, 10), Ok(()));
        // Per-link bursty chains behind 14 followers: runnable, the first 11 exactly.
        let long = Scenario::parse(
            &std::fs::read_to_string(scenario("checks/gilbert-elliott-bursts").path)
                .unwrap()
                .replace("count = 10", "count = 14"),
            Path::new("long.toml"),
        )
        .unwrap();
        assert_eq!(check_runs(&long, 10), Ok(()));
        let prefix = check_memory(&long, 10, 0, false).unwrap();
        assert_eq!((prefix.vehicles, prefix.of), (11, 14));
        assert_eq!(
            prefix.reason,
            Some(crate::budget::PrefixReason::MarkovModes)
        );
    }

    /// `summary.json` is built from the outcome alone: the same runs give the same summary,
    /// and it carries the comparison's numbers.
    #[test]
    fn the_summary_is_the_comparison() {
        let s = scenario("paper/to-hold");
        let o = simulate_and_compare(&s, 200, 0, DEFAULT_ALPHA, &|_| {});
        let a = Summary::of(&s, &o, vec!["extra".into()]);
        assert_eq!(a.runs, 200);
        assert_eq!(a.mean_coverage, o.cmp.mean_coverage);
        assert_eq!(a.confirmed, o.cmp.confirmed);
        assert_eq!(a.vehicles.len(), s.vehicles.len());
        assert_eq!(a.assumptions.last().map(String::as_str), Some("extra"));
        let again = simulate_and_compare(&s, 200, 0, DEFAULT_ALPHA, &|_| {});
        let b = Summary::of(&s, &again, vec!["extra".into()]);
        assert_eq!(
            serde_json::to_string(&a).unwrap(),
            serde_json::to_string(&b).unwrap()
        );
    }
}
