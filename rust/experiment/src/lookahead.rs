//! The analysis of a look-ahead platoon (Plexe's presets; docs/lookahead.md, docs/plexe.md),
//! as values: the per-vehicle conditions, the zeros at z = 1 from the steady state behind a
//! cruising leader, the stationary values, and Lemma 2 over the scenario's horizon. The
//! analogue of [`crate::analysis`] for the paper's loops.

use crate::budget::{
    memory_budget, time_budget, BudgetError, Prefix, PrefixReason, SECONDS_PER_WORK,
};
use crate::outcome::{Head, RunError, Summary};
use nalgebra::DVector;
use platoon_channel::MarkovLinks;
use platoon_mss::lookahead::{
    conditions, fourth_moment_radii, moments, steady, LookAheadPlatoon, Radii,
};
use platoon_mss::{Decision, StationaryBudget};
use platoon_scenario::{LinkChannel, LookAheadScenario};
use platoon_sim::compare::{compare, tail_growth, Comparison};
use platoon_sim::SimResult;
use serde::Serialize;
use std::collections::BTreeMap;

mod stationary;
mod string;
use stationary::{bursty_stationary, stationary_seconds};
pub use string::{LeaderStringReport, LeaderStringVehicle, LEADER_STRING_DEFINITION};

/// One link into a follower.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LinkReport {
    /// 0 is the leader.
    pub sender: usize,
    pub p: f64,
    /// What the receiver does with a lost beacon, for the `linear` preset (Plexe's presets
    /// hold; a custom loop's is in its matrices).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compensation: Option<&'static str>,
}

/// One follower's numbers.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FollowerReport {
    pub index: usize,
    pub preset: &'static str,
    pub parameters: BTreeMap<&'static str, f64>,
    pub engine_lag: f64,
    pub links: Vec<LinkReport>,
    /// `ρ(α_i)`; `None` where the eigenvalue iteration failed.
    pub rho_mean: Option<f64>,
    /// The radius of its second-moment operator.
    pub rho_second_moment: Option<f64>,
    /// The zeros at z = 1 of its spacing error's mean (`M_11`'s row): 0, 1 or 2 (at least 2);
    /// `None` where no steady state exists (a vehicle ahead, or itself, has `ρ(α) ≥ 1`).
    pub mean_zeros: Option<usize>,
    /// The least over its links of the zeros at z = 1 of what they gate (`M_21`'s row).
    pub link_zeros: Option<usize>,
    /// The stationary mean and variance of the spacing error behind a leader at constant
    /// speed (its initial one), where they exist [m, m²].
    pub stationary_mean: Option<f64>,
    pub stationary_variance: Option<f64>,
}

/// Everything `analyze` reports for a look-ahead platoon (`analyze --json`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LookAheadReport {
    pub name: String,
    pub topology: &'static str,
    pub followers: usize,
    pub links: usize,
    pub channels: String,
    /// The leader speed the stationary values are for [m/s].
    pub cruise_speed: f64,
    pub mean_converges: Option<bool>,
    pub variance_converges: Option<bool>,
    pub mss: Option<bool>,
    pub rho_mean: Option<f64>,
    pub rho_second_moment: Option<f64>,
    /// One sentence per failed or undetermined condition.
    pub failed: Vec<String>,
    pub vehicles: Vec<FollowerReport>,
    /// Where the stationary variances stop, and why (`None`: every one that exists is there).
    pub stationary_limit: Option<String>,
    /// String stability with the leader as the input (docs/lookahead.md, "String stability
    /// with a leader input").
    pub string_stability: LeaderStringReport,
    /// Over bursty links: the radii and verdict the paper's theory gives at the same marginal
    /// rates, as if the losses were independent in time (burstiness alone can flip the
    /// verdict); the zero conditions are not part of it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bursty: Option<IndependentInTime>,
    /// What this analysis does not give yet for look-ahead platoons.
    pub not_computed: Vec<&'static str>,
}

/// `bursty.independent_in_time`'s radii and their verdict.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct IndependentInTime {
    pub rho_mean: Option<f64>,
    pub rho_second_moment: Option<f64>,
    /// Both radii below 1.
    pub mss: Option<bool>,
}

/// What the look-ahead analysis leaves out, said in every report.
pub const NOT_COMPUTED: [&str; 1] =
    ["over bursty (Markov) links: the mean-square string gains and the fourth-moment radii (so the variance checks are one-sided there)"];

fn channels(s: &LookAheadScenario) -> String {
    match &s.channel {
        LinkChannel::Independent => "independent".into(),
        LinkChannel::CommonShock { shock } => format!("common-shock (shock = {shock})"),
        LinkChannel::Markov {
            links,
            gilbert_elliott,
        } => format!(
            "{} ({})",
            if *gilbert_elliott {
                "gilbert-elliott"
            } else {
                "markov"
            },
            if links.shared {
                "one chain shared by every link"
            } else {
                "one chain per link"
            }
        ),
    }
}

/// The analysis of `s`: the verdict for every follower, the steady state behind its leader's
/// initial speed, and the stationary variances within `budget`.
pub fn report(s: &LookAheadScenario, budget: &StationaryBudget) -> LookAheadReport {
    let platoon = s.platoon();
    let n = platoon.vehicles.len();
    // Where an eigenvalue iteration fails (never seen), every vehicle is undetermined.
    let markov = s.markov();
    let radii: Vec<Option<Radii>> = match markov.map_or_else(
        || conditions(&platoon),
        |m| platoon_mss::lookahead::markov::radii(&platoon, m),
    ) {
        Ok(r) => r.into_iter().map(Some).collect(),
        Err(_) => vec![None; n],
    };
    // Over bursty links the means are the lifted platoon's (per mode of the chains), whose
    // steady state gives the zeros of every per-mode gated mean and the stationary means.
    let means = markov.map(|m| platoon_mss::lookahead::markov::lifted(&platoon, m));
    let mean_platoon = means.as_ref().unwrap_or(&platoon);
    let mean_d: Vec<Decision> = radii
        .iter()
        .map(|r| Decision::radius_below_one(r.map(|r| r.mean)))
        .collect();
    let var_d: Vec<Decision> = radii
        .iter()
        .map(|r| Decision::radius_below_one(r.map(|r| r.second_moment)))
        .collect();
    // The steady state exists for the followers up to the first whose mean loop is not stable.
    let stable = mean_d.iter().take_while(|d| **d == Decision::Holds).count();
    let v0 = s.leader.initial_speed();
    let (s0, s1) = s.cruise_signals(v0);
    let head_own;
    let head: &LookAheadPlatoon = match stable == n {
        true => mean_platoon,
        false => {
            head_own = mean_platoon.prefix(stable);
            &head_own
        }
    };
    // The whole platoon's, computed once for the scenario (a platoon formed in motion has it
    // from its load); a prefix's or the lifted loops' here.
    let own;
    let st = match (markov, stable == n) {
        (None, true) => s.cruise_steady_state().ok(),
        _ => {
            own = steady::steady_state(head, &s0, &s1).ok();
            own.as_ref()
        }
    };
    let mut failed = Vec::new();
    let mut vehicles = Vec::with_capacity(n);
    for (i, f) in s.followers.iter().enumerate() {
        let sv = st.as_ref().and_then(|st| st.vehicles.get(i));
        vehicles.push(FollowerReport {
            index: f.index,
            preset: f.preset.name(),
            parameters: f.preset.parameters().into_iter().collect(),
            engine_lag: f.engine_lag,
            links: f
                .links
                .iter()
                .map(|l| LinkReport {
                    sender: l.sender,
                    p: l.p,
                    compensation: matches!(f.preset, platoon_scenario::Preset::Linear(_))
                        .then(|| l.compensation.name()),
                })
                .collect(),
            rho_mean: radii[i].map(|r| r.mean),
            rho_second_moment: radii[i].map(|r| r.second_moment),
            mean_zeros: sv.map(|v| v.mean_zeros()),
            link_zeros: sv.map(|v| v.link_zeros()),
            stationary_mean: sv.filter(|v| v.zeta_drift.is_zero()).map(|v| {
                match v.zeta_constant.is_zero() {
                    true => 0.0,
                    false => v.zeta_constant.value,
                }
            }),
            stationary_variance: None,
        });
    }
    // The conditions, vehicle by vehicle, as Theorem 1 has them.
    let mut mean_all = Vec::new();
    let mut var_all = Vec::new();
    for (i, v) in vehicles.iter().enumerate() {
        let mz = match v.mean_zeros {
            Some(z) if z >= 1 => Decision::Holds,
            Some(_) => Decision::Fails,
            None => Decision::Undetermined,
        };
        let lz = match v.link_zeros {
            Some(z) if z >= 1 => Decision::Holds,
            Some(_) => Decision::Fails,
            None => Decision::Undetermined,
        };
        let who = format!("vehicle {} ({})", i + 1, v.preset);
        match mean_d[i] {
            Decision::Fails => failed.push(format!(
                "{who}: the mean diverges, ρ(α) = {:.6} ≥ 1",
                v.rho_mean.unwrap_or(f64::NAN)
            )),
            Decision::Undetermined => {
                failed.push(format!("{who}: ρ(α) is too close to 1 to decide"))
            }
            Decision::Holds => {}
        }
        match var_d[i] {
            Decision::Fails => failed.push(format!(
                "{who}: the variance diverges, its second-moment radius is {:.6} ≥ 1",
                v.rho_second_moment.unwrap_or(f64::NAN)
            )),
            Decision::Undetermined => failed.push(format!(
                "{who}: the second-moment radius is too close to 1 to decide"
            )),
            Decision::Holds => {}
        }
        if mz == Decision::Fails {
            failed.push(format!("{who}: its mean spacing error drifts behind a leader at constant speed (no zero at z = 1)"));
        }
        if lz == Decision::Fails {
            failed.push(format!("{who}: what a link gates drifts behind a leader at constant speed (no zero at z = 1), so the variance grows"));
        }
        mean_all.push(Decision::all([mean_d[i], mz]));
        var_all.push(Decision::all([mean_d[i], mz, var_d[i], lz]));
    }
    let mean = Decision::all(mean_all.iter().copied());
    let variance = Decision::all(var_all.iter().copied());
    // The stationary variances: every follower up to the first whose variance does not
    // converge, within the budget.
    let converging = var_all
        .iter()
        .take_while(|d| **d == Decision::Holds)
        .count();
    let mut limit = None;
    if let Some(m) = markov {
        let (var, why) = bursty_stationary(s, &platoon, m, st, &radii, converging, budget);
        for (v, x) in vehicles.iter_mut().zip(var) {
            v.stationary_variance = Some(x);
        }
        limit = why;
    } else if let Some(st) = &st {
        // Zero without a solve (hold's innovations vanish at cruise): every one, at no cost.
        let mut k = converging.min(budget.vehicles);
        while k > 0 && !st.variance_vanishes(k) && stationary_seconds(&platoon, k) > budget.seconds
        {
            k /= 2;
        }
        if k < converging {
            limit = Some(format!(
                "the stationary variances of vehicles {}..{converging} are not computed: {} (estimated {:.0} s for all, budget {} s; `--stationary all`)",
                k + 1,
                if k < budget.vehicles.min(converging) { "beyond the time budget" } else { "beyond `--stationary first K`" },
                stationary_seconds(&platoon, converging),
                budget.seconds
            ));
        }
        match steady::stationary_variance(head, st, k) {
            Ok(var) => {
                for (v, x) in vehicles.iter_mut().zip(var) {
                    v.stationary_variance = Some(x);
                }
            }
            Err(e) => limit = Some(e.to_string()),
        }
    }
    // The radii already computed, where they are the Bernoulli conditions the gains need.
    let known: Option<Vec<Radii>> = match markov {
        None => radii.iter().copied().collect(),
        Some(_) => None,
    };
    // Over bursty links, the chains' radii: the lifted loops' mean radii are their `ρ(Λ1_i)`.
    let bursty_radii: Option<Vec<Radii>> = markov.and_then(|_| radii.iter().copied().collect());
    let string_stability = LeaderStringReport::of(
        &platoon,
        known.as_deref(),
        means.as_ref().map(|m| (m, bursty_radii.as_deref())),
        s.step_length,
        &vehicles,
    );
    // What the paper's theory (losses independent in time) says at the same marginal rates.
    let bursty = markov.map(|_| {
        let r = conditions(&platoon).ok();
        let max = |f: fn(&Radii) -> f64| r.as_ref().map(|r| r.iter().map(f).fold(0.0, f64::max));
        IndependentInTime {
            rho_mean: max(|r| r.mean),
            rho_second_moment: max(|r| r.second_moment),
            mss: r
                .as_ref()
                .map(|r| r.iter().all(|r| r.mean < 1.0 && r.second_moment < 1.0)),
        }
    });
    LookAheadReport {
        name: s.name.clone(),
        topology: "look-ahead",
        followers: n,
        links: platoon.p.len(),
        channels: channels(s),
        cruise_speed: v0,
        mean_converges: mean.as_bool(),
        variance_converges: variance.as_bool(),
        mss: Decision::all([mean, variance]).as_bool(),
        rho_mean: max(radii.iter().map(|r| r.map(|r| r.mean))),
        rho_second_moment: max(radii.iter().map(|r| r.map(|r| r.second_moment))),
        failed,
        vehicles,
        stationary_limit: limit,
        string_stability,
        bursty,
        not_computed: NOT_COMPUTED.to_vec(),
    }
}

fn max(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let mut out = Some(0.0f64);
    for v in values {
        out = out.zip(v).map(|(a, b)| a.max(b));
    }
    out
}

/// The exact moments' bytes for the first `k` followers: two generations of pair blocks; over
/// bursty links the per-mode moments of the joint state of their links' chains.
pub fn memory_bytes(platoon: &LookAheadPlatoon, markov: Option<&MarkovLinks>, k: usize) -> f64 {
    if let Some(m) = markov {
        return platoon_mss::lookahead::markov::cost(platoon, m, k).1;
    }
    let dims: Vec<f64> = platoon.vehicles[..k]
        .iter()
        .map(|v| v.n_x() as f64)
        .collect();
    let total: f64 = dims.iter().sum();
    total * total * 8.0
}

/// The work of one step for the first `k` followers, in the units of
/// [`crate::budget::SECONDS_PER_WORK`] (multiply-adds): per pair, every pair of the two rows'
/// blocks through a pair block.
pub fn step_work(platoon: &LookAheadPlatoon, markov: Option<&MarkovLinks>, k: usize) -> f64 {
    if let Some(m) = markov {
        return platoon_mss::lookahead::markov::cost(platoon, m, k).2;
    }
    let rows: Vec<(f64, f64)> = platoon.vehicles[..k]
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let senders = v.links.iter().filter(|l| l.sender > 0).count() + usize::from(i > 0);
            (v.n_x() as f64, (senders + 1) as f64)
        })
        .collect();
    let mut work = 0.0;
    for (i, (ni, ti)) in rows.iter().enumerate() {
        for (nj, tj) in &rows[..=i] {
            work += ti * tj * 2.0 * ni * nj * (ni + nj);
        }
    }
    work
}

/// Lemma 2 for the first `k` followers over the scenario's horizon, from its start:
/// `[step][vehicle] = (mean, variance)` of the spacing error.
pub fn predict(s: &LookAheadScenario, k: usize) -> Vec<Vec<(f64, f64)>> {
    let pts = predict_points(s, k);
    (0..pts.steps)
        .map(|t| {
            (0..pts.vehicles)
                .map(|i| {
                    let p = pts.point(t, i);
                    (p.mean, p.variance)
                })
                .collect()
        })
        .collect()
}

/// [`predict`] with each point's round-off scales: the look-ahead Lemma 2, or over bursty links
/// its per-mode form ([`platoon_mss::lookahead::markov::moments`]).
pub fn predict_points(s: &LookAheadScenario, k: usize) -> platoon_mss::Moments {
    let platoon = s.platoon();
    let head = platoon.prefix(k);
    let x0 = s
        .initial_states(&platoon)
        .expect("a cruise start is validated against the steady state");
    let x0 = &x0[..head.vehicles.len()];
    match s.markov() {
        None => moments::predict_points(&head, &s.leader_signals(), x0),
        Some(m) => {
            let stacked = DVector::from_iterator(
                x0.iter().map(|x| x.len()).sum(),
                x0.iter().flat_map(|x| x.iter().copied()),
            );
            // The prefix's links' chains.
            let m = m.prefix(head.p.len());
            let rows =
                platoon_mss::lookahead::markov::moments(&head, &m, &s.leader_signals(), &stacked);
            platoon_mss::Moments::from_points(
                head.vehicles.len(),
                rows.into_iter().flatten().collect(),
            )
        }
    }
}

/// The followers whose exact moments over `steps` steps fit `bytes` and `seconds`: the
/// largest prefix (the moments of the first `k` followers do not depend on those behind).
pub fn prediction_prefix(
    platoon: &LookAheadPlatoon,
    markov: Option<&MarkovLinks>,
    bytes: f64,
    seconds: f64,
    steps: usize,
) -> Prefix {
    let of = platoon.vehicles.len();
    let by_memory = |k: usize| memory_bytes(platoon, markov, k) <= bytes;
    let by_time =
        |k: usize| step_work(platoon, markov, k) * steps as f64 * SECONDS_PER_WORK <= seconds;
    let largest = |fits: &dyn Fn(usize) -> bool| {
        let (mut lo, mut hi) = (0, of);
        while lo < hi {
            let mid = (lo + hi).div_ceil(2);
            match fits(mid) {
                true => lo = mid,
                false => hi = mid - 1,
            }
        }
        lo
    };
    let memory = largest(&by_memory);
    let both = largest(&|k| by_memory(k) && by_time(k));
    let reason = if both == of {
        None
    } else if both < memory {
        Some(PrefixReason::Time {
            budget: seconds,
            needed: step_work(platoon, markov, of) * steps as f64 * SECONDS_PER_WORK,
        })
    } else {
        Some(PrefixReason::Memory { budget: bytes })
    };
    Prefix {
        vehicles: both,
        of,
        reason,
    }
}

/// The runs' own storage for `points` points (as [`crate::budget::run_bytes`] counts it): the
/// streaming moments, the comparison's points and the test's group sums, per point, and the
/// kept rows.
fn run_bytes(runs: usize, keep: usize, points: usize) -> f64 {
    let groups = platoon_sim::check::groups_for(runs, points) as f64;
    points as f64 * (40.0 + 160.0 + 80.0 * groups) + keep.min(runs) as f64 * points as f64 * 48.0
}

/// What `simulate` of `s` with `runs` runs, `keep` of them kept, can do: enough runs, within the
/// memory budget (half of it for the prediction, as for the paper's loops), and the followers
/// whose prediction is exact; or the error that names the field.
pub fn check_runs(s: &LookAheadScenario, runs: usize, keep: usize) -> Result<Prefix, RunError> {
    if runs < 2 {
        return Err(RunError::TooFewRuns(runs));
    }
    let budget = memory_budget()?;
    let seconds = time_budget()?;
    let platoon = s.platoon();
    let steps = s.steps + 1;
    let prefix = prediction_prefix(&platoon, s.markov(), budget / 2.0, seconds, steps);
    let file = s.path.display().to_string();
    if prefix.vehicles == 0 {
        return Err(BudgetError::TooLarge {
            file,
            field: "steps",
            needed: memory_bytes(&platoon, s.markov(), 1),
            budget: budget / 2.0,
            way_out: "not even the first vehicle's prediction fits the memory and time budgets; give fewer steps, or raise PLATOON_MEMORY or PLATOON_TIME".into(),
        }
        .into());
    }
    let points = steps * platoon.vehicles.len();
    let runs_part = run_bytes(runs, 0, points);
    let keep_part = run_bytes(runs, keep, points) - runs_part;
    let needed = runs_part + keep_part + memory_bytes(&platoon, s.markov(), prefix.vehicles);
    if needed > budget {
        let (field, way_out) = match keep_part > runs_part {
            true => (
                "--keep-trajectories",
                "keep fewer trajectories (--keep-trajectories)",
            ),
            false => ("steps", "give fewer steps, or fewer vehicles"),
        };
        return Err(BudgetError::TooLarge {
            file,
            field,
            needed,
            budget,
            way_out: format!("{way_out}, or raise PLATOON_MEMORY"),
        }
        .into());
    }
    Ok(prefix)
}

/// A look-ahead platoon's runs beside its prediction: the analogue of [`crate::Outcome`].
pub struct LookAheadOutcome {
    pub sim: SimResult,
    pub cmp: Comparison,
    pub rep: LookAheadReport,
    /// Per-follower kurtosis growth factor ([`tail_growth`]).
    pub growth: Vec<f64>,
    pub prefix: Prefix,
    pub assumptions: Vec<String>,
}

impl LookAheadOutcome {
    /// `summary.json`, with the same keys as the paper's loops'.
    pub fn summary(&self, s: &LookAheadScenario) -> Summary {
        Summary::of_parts(
            Head {
                name: &s.name,
                seed: s.seed,
                step_length: s.step_length,
                channel_model: s.channel_model().name(),
                verdict: verdict(self.rep.mss).to_string(),
                assumptions: self.assumptions.clone(),
            },
            &self.sim,
            &self.cmp,
            &self.growth,
            &self.prefix,
            false,
        )
    }
}

/// The analysis verdict as `summary.json` words it.
pub fn verdict(mss: Option<bool>) -> &'static str {
    match mss {
        Some(true) => "mss",
        Some(false) => "not-mss",
        None => "undetermined",
    }
}

/// Everything the comparison of a look-ahead platoon's runs needs from the theory: the
/// analysis, Lemma 2's points for the followers of `prefix`, and the kurtosis growth of each
/// follower's loop ([`platoon_mss::lookahead::fourth_moment_radii`]), which decides where
/// variance checks are one-sided.
#[derive(Clone)]
pub struct LookAheadPrediction {
    pub rep: LookAheadReport,
    pub prefix: Prefix,
    pub pred: platoon_mss::Moments,
    pub growth: Vec<f64>,
    /// The calibrated test's level and the seed of its resamples (the scenario's).
    pub alpha: f64,
    pub seed: u64,
    assumptions: Vec<String>,
}

impl LookAheadPrediction {
    /// The prediction of `s` from its start, for the followers of `prefix` ([`check_runs`]).
    pub fn of(s: &LookAheadScenario, prefix: Prefix) -> Self {
        let platoon = s.platoon();
        let x0 = s
            .initial_states(&platoon)
            .expect("a cruise start is validated against the steady state");
        let rep = report(s, &crate::analysis::DEFAULT_STATIONARY);
        let _ = x0;
        let pred = predict_points(s, prefix.vehicles);
        let r2: Vec<Option<f64>> = rep.vehicles.iter().map(|v| v.rho_second_moment).collect();
        // Over bursty links the fourth moments are not computed: every variance check is
        // one-sided there (conservative: the test can only be less able to reject).
        let r4 = match s.markov() {
            None => fourth_moment_radii(&platoon),
            Some(_) => vec![None; platoon.vehicles.len()],
        };
        let nonzero: Vec<bool> = rep
            .vehicles
            .iter()
            .map(|v| v.stationary_variance.is_some_and(|x| x > 0.0))
            .collect();
        Self {
            rep,
            prefix,
            pred,
            growth: tail_growth(&r2, &r4, &nonzero),
            alpha: crate::DEFAULT_ALPHA,
            seed: s.seed,
            assumptions: s.channel_model().declared().broken_assumptions,
        }
    }

    /// The same prediction, tested at level `alpha`.
    pub fn with_alpha(self, alpha: f64) -> Self {
        Self { alpha, ..self }
    }

    /// The same prediction, its test's resamples drawn from `seed`.
    pub fn with_seed(self, seed: u64) -> Self {
        Self { seed, ..self }
    }

    /// Every variance multiplied by `factor`: a wrong prediction, for measuring the test's
    /// power.
    pub fn scaled_variance(mut self, factor: f64) -> Self {
        self.pred.scale_variance(factor);
        self
    }

    /// Lemma 2's point, NaN beyond the prefix (simulated only).
    pub fn point(&self, k: usize, i: usize) -> platoon_mss::Point {
        match i < self.prefix.vehicles {
            true => *self.pred.point(k, i),
            false => platoon_mss::Point {
                mean: f64::NAN,
                variance: f64::NAN,
                mean_scale: f64::NAN,
                variance_scale: f64::NAN,
            },
        }
    }

    /// The runs against this prediction: point by point, and decided by the calibrated test,
    /// exactly as for the paper's loops ([`platoon_sim::compare::compare`]).
    pub fn compare(self, sim: SimResult) -> LookAheadOutcome {
        let cmp = compare(
            &sim,
            &|k, i| self.point(k, i),
            &self.growth,
            self.alpha,
            self.seed,
        );
        LookAheadOutcome {
            sim,
            cmp,
            rep: self.rep,
            growth: self.growth,
            prefix: self.prefix,
            assumptions: self.assumptions,
        }
    }
}

/// `runs` Monte-Carlo runs of `s` (from its start, its seed;
/// [`platoon_sim::lookahead::simulate`]) beside its prediction ([`LookAheadPrediction`]),
/// computed side by side, compared at level `alpha`. The first `keep` runs' rows are kept;
/// `progress` is called with the runs done. `prefix` is [`check_runs`]'s.
pub fn simulate_and_compare(
    s: &LookAheadScenario,
    prefix: Prefix,
    runs: usize,
    keep: usize,
    alpha: f64,
    progress: &(dyn Fn(usize) + Sync),
) -> LookAheadOutcome {
    let (sim, prediction) = rayon::join(
        || simulate(s, runs, keep, progress),
        || LookAheadPrediction::of(s, prefix).with_alpha(alpha),
    );
    prediction.compare(sim)
}

/// `runs` runs of `s` from its start, drawn from its seed.
pub fn simulate(
    s: &LookAheadScenario,
    runs: usize,
    keep: usize,
    progress: &(dyn Fn(usize) + Sync),
) -> SimResult {
    let platoon = s.platoon();
    let x0 = s
        .initial_states(&platoon)
        .expect("a cruise start is validated against the steady state");
    platoon_sim::lookahead::simulate(
        &platoon,
        &s.channel_model(),
        s.seed,
        &s.leader_signals(),
        &x0,
        runs,
        keep,
        progress,
    )
}
