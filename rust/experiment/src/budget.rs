//! What a run will hold, said before it starts. Everything that grows with the platoon, the
//! horizon or the runs is estimated here; a run whose estimate exceeds the memory budget is
//! refused as bad input that names the field, the estimate and the way out, and never
//! aborted or killed part-way. Where the exact answer exists for the leading vehicles (their
//! moments involve only the vehicles and links ahead of them), a budget gives that prefix
//! instead of a refusal ([`Prefix`]).

use platoon_mss::Platoon;
use platoon_scenario::Scenario;

/// The memory a run may hold when `PLATOON_MEMORY` does not say: 4 GiB, a sixth of this
/// project's 24 GiB machines and below what any CI runner gives a job.
pub const DEFAULT_MEMORY: f64 = 4.0 * GIB;

const GIB: f64 = 1024.0 * 1024.0 * 1024.0;

/// The time a prediction may take when `PLATOON_TIME` does not say: 30 minutes. Lemma 2's
/// cost grows with the pairs of vehicles times the steps, so a long platoon over a long
/// horizon can need days; beyond the budget the prediction covers the leading vehicles that
/// fit ([`Prefix`]), never a computation the user did not see coming.
pub const DEFAULT_TIME: f64 = 1800.0;

/// Seconds per unit of [`platoon_mss::step_work`] and step, on this project's 2-core
/// machines (Lemma 2 runs its pair rows on both): `platoon predict` of 440 followers over 201
/// steps took 0.24, 0.30 and 0.54 µs per pair and step for four-, five- and seven-state loops,
/// 5.4e-10 s per unit of `d_i d_j (d_i + d_j)` plus a fixed cost per block, the CSV written
/// included; at 300 followers the seven-state rate was 0.40 µs (the blocks fit the cache
/// better). Rounded up, so the estimate errs long. A budget needs the order of magnitude,
/// not the last digit.
pub const SECONDS_PER_WORK: f64 = 6e-10;

/// Why a run is refused, or a prediction stops part-way.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BudgetError {
    #[error("PLATOON_MEMORY: expected a size such as 4G, 512M or 1000000000 (bytes), got {0:?}")]
    BadBudget(String),
    #[error("PLATOON_TIME: expected a duration such as 30m, 2h, 90s or 600 (seconds), got {0:?}")]
    BadTime(String),
    #[error("{file}: `{field}`: this run would hold about {} (the budget is {}, PLATOON_MEMORY): {way_out}", size(*needed), size(*budget))]
    TooLarge {
        file: String,
        field: &'static str,
        needed: f64,
        budget: f64,
        way_out: String,
    },
}

/// Bytes as a person reads them.
pub fn size(bytes: f64) -> String {
    if bytes >= GIB {
        format!("{:.1} GB", bytes / GIB)
    } else if bytes >= 1024.0 * 1024.0 {
        format!("{:.0} MB", bytes / (1024.0 * 1024.0))
    } else {
        format!("{:.0} kB", bytes / 1024.0)
    }
}

/// The memory budget: `PLATOON_MEMORY` (bytes, or with a suffix K, M, G, T), else
/// [`DEFAULT_MEMORY`].
pub fn memory_budget() -> Result<f64, BudgetError> {
    match std::env::var("PLATOON_MEMORY") {
        Err(_) => Ok(DEFAULT_MEMORY),
        Ok(v) => parse_size(&v).ok_or(BudgetError::BadBudget(v)),
    }
}

/// The time budget of a prediction: `PLATOON_TIME` (seconds, or with a suffix s, m, h), else
/// [`DEFAULT_TIME`].
pub fn time_budget() -> Result<f64, BudgetError> {
    match std::env::var("PLATOON_TIME") {
        Err(_) => Ok(DEFAULT_TIME),
        Ok(v) => parse_duration(&v).ok_or(BudgetError::BadTime(v)),
    }
}

fn parse_duration(v: &str) -> Option<f64> {
    let v = v.trim();
    let (num, scale) = match v.chars().last()? {
        's' => (&v[..v.len() - 1], 1.0),
        'm' => (&v[..v.len() - 1], 60.0),
        'h' => (&v[..v.len() - 1], 3600.0),
        _ => (v, 1.0),
    };
    let x: f64 = num.trim().parse().ok()?;
    (x.is_finite() && x > 0.0).then_some(x * scale)
}

/// A duration as a person reads it.
pub fn duration(seconds: f64) -> String {
    if seconds >= 2.0 * 86400.0 {
        format!("{:.0} days", seconds / 86400.0)
    } else if seconds >= 2.0 * 3600.0 {
        format!("{:.0} h", seconds / 3600.0)
    } else if seconds >= 120.0 {
        format!("{:.0} min", seconds / 60.0)
    } else {
        format!("{seconds:.0} s")
    }
}

fn parse_size(v: &str) -> Option<f64> {
    let v = v.trim();
    let (num, unit) = match v.char_indices().find(|(_, c)| c.is_ascii_alphabetic()) {
        Some((i, _)) => (&v[..i], v[i..].to_ascii_uppercase()),
        None => (v, String::new()),
    };
    let scale = match unit.trim_end_matches("IB").trim_end_matches('B') {
        "" => 1.0,
        "K" => 1024.0,
        "M" => 1024.0 * 1024.0,
        "G" => GIB,
        "T" => 1024.0 * GIB,
        _ => return None,
    };
    let x: f64 = num.trim().parse().ok()?;
    (x.is_finite() && x > 0.0).then_some(x * scale)
}

/// The leading vehicles whose exact moments a run computes: all of them, or a prefix, and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prefix {
    pub vehicles: usize,
    pub of: usize,
    pub reason: Option<PrefixReason>,
}

/// Why a prediction covers only the leading vehicles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PrefixReason {
    /// Independent per-link Markov chains: the exact moments of vehicle `i` need the joint
    /// state of the `i` links ahead, which is possible up to this many vehicles.
    MarkovModes,
    /// Lemma 2 for more vehicles would hold more than the budget.
    Memory { budget: f64 },
    /// Lemma 2 for every vehicle would take about `needed` seconds, more than the budget.
    Time { budget: f64, needed: f64 },
}

impl Prefix {
    /// Every vehicle exact.
    pub fn complete(&self) -> bool {
        self.vehicles == self.of
    }

    /// "vehicles 12 to 14 are simulated only: ..." (empty when complete).
    pub fn sentence(&self) -> String {
        let Some(reason) = self.reason else {
            return String::new();
        };
        let why = match reason {
            PrefixReason::MarkovModes => format!(
                "their exact moments need the joint state of more than {} independent link chains (one shared chain has no such limit)",
                self.vehicles
            ),
            PrefixReason::Memory { budget } => format!(
                "Lemma 2 for them would hold more than the memory budget of {} (PLATOON_MEMORY)",
                size(budget)
            ),
            PrefixReason::Time { budget, needed } => format!(
                "Lemma 2 for the whole platoon would take about {}, more than the time budget of {} (PLATOON_TIME)",
                duration(needed),
                duration(budget)
            ),
        };
        format!(
            "the prediction is exact for vehicles 1 to {} only; vehicles {} to {}: {why}",
            self.vehicles,
            self.vehicles + 1,
            self.of
        )
    }
}

/// About how many bytes the scenario and its platoon hold before any computation: per
/// follower its parsed vehicle, its `F_i` and the terms every computation shares, three
/// copies of `d × d` matrices and a few vectors with their allocations, `1024 + 64 d²`
/// bytes (measured: 3.9 kB per follower for the paper's seven-state loops, 390 MB for
/// 100,000 of them).
pub fn model_bytes(platoon: &Platoon) -> f64 {
    (0..platoon.len())
        .map(|i| {
            let d = platoon.vehicle(i).n_x() as f64;
            1024.0 + 64.0 * d * d
        })
        .sum()
}

/// The leading vehicles whose exact moments over `steps` steps fit `bytes` and `seconds`
/// ([`SECONDS_PER_WORK`]), and, for per-link chains, the joint-state limit.
pub fn prediction_prefix(platoon: &Platoon, bytes: f64, seconds: f64, steps: usize) -> Prefix {
    let of = platoon.len();
    let exact = platoon
        .markov_links()
        .map_or(of, platoon_mss::markov::moments::max_exact_vehicles)
        .min(of);
    let bytes = bytes - model_bytes(platoon);
    let per_step = seconds / (SECONDS_PER_WORK * steps.max(1) as f64);
    let by_memory = platoon_mss::predictable_vehicles(platoon, bytes, f64::INFINITY);
    let fits = platoon_mss::predictable_vehicles(platoon, bytes, per_step);
    let reason = if fits < by_memory.min(exact) {
        Some(PrefixReason::Time {
            budget: seconds,
            needed: platoon_mss::step_work(platoon, exact) * SECONDS_PER_WORK * steps as f64,
        })
    } else if fits < exact {
        Some(PrefixReason::Memory { budget: bytes })
    } else if exact < of {
        Some(PrefixReason::MarkovModes)
    } else {
        None
    };
    Prefix {
        vehicles: fits.min(exact),
        of,
        reason,
    }
}

/// The prefix a run (`simulate`, `cosim`) predicts: half the memory budget for the
/// prediction, half for the runs and their statistics, and the time budget. Bad budgets were
/// refused before the run ([`crate::check_memory`]); here they fall back to the defaults.
pub fn run_prefix(platoon: &Platoon, steps: usize) -> Prefix {
    prediction_prefix(
        platoon,
        memory_budget().unwrap_or(DEFAULT_MEMORY) / 2.0,
        time_budget().unwrap_or(DEFAULT_TIME),
        steps,
    )
}

/// About how many bytes `simulate` (or, with `runs_held`, `cosim`, which keeps every run's
/// record until the end) holds for `runs` runs of `s` with `keep` kept trajectories and the
/// prediction of `prefix` vehicles, and the field that dominates it.
pub fn run_bytes(
    s: &Scenario,
    platoon: &Platoon,
    runs: usize,
    keep: usize,
    prefix: usize,
    runs_held: bool,
) -> (f64, &'static str) {
    let n = s.vehicles.len() as f64;
    let points = (s.steps as f64 + 1.0) * n;
    let groups = platoon_sim::check::groups_for(runs, points as usize) as f64;
    let parts = [
        // Streaming moments per point, the comparison's points, the test's group sums and its
        // per-group arrays: per (step, vehicle).
        (
            points * (40.0 + 160.0 + 40.0 * groups + 40.0 * groups),
            "steps",
        ),
        // The prediction of the prefix: its points and the pair blocks of Lemma 2.
        (
            (s.steps as f64 + 1.0) * prefix as f64 * 32.0
                + platoon_mss::memory_bytes(platoon, prefix)
                + model_bytes(platoon),
            "vehicles.count",
        ),
        (keep.min(runs) as f64 * points * 48.0, "--keep-trajectories"),
        (
            if runs_held {
                runs as f64 * (s.steps as f64 + 1.0) * (n + 1.0) * 72.0
            } else {
                0.0
            },
            "--runs",
        ),
    ];
    let total = parts.iter().map(|p| p.0).sum();
    let field = parts
        .iter()
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map_or("steps", |p| p.1);
    (total, field)
}

/// [`run_bytes`] against the budget: the error that names the field and the way out.
pub fn check_run(
    s: &Scenario,
    platoon: &Platoon,
    runs: usize,
    keep: usize,
    prefix: usize,
    runs_held: bool,
    budget: f64,
) -> Result<(), BudgetError> {
    let (needed, field) = run_bytes(s, platoon, runs, keep, prefix, runs_held);
    if needed <= budget {
        return Ok(());
    }
    let way_out = match field {
        "steps" => "give fewer steps, or fewer vehicles".to_string(),
        "vehicles.count" => "give fewer vehicles".to_string(),
        "--keep-trajectories" => "keep fewer trajectories (--keep-trajectories)".to_string(),
        _ => "give fewer --runs, or split them over several invocations with --seed".to_string(),
    };
    Err(BudgetError::TooLarge {
        file: s.path.display().to_string(),
        field,
        needed,
        budget,
        way_out: format!("{way_out}, or raise PLATOON_MEMORY"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_their_units() {
        assert_eq!(parse_size("4G"), Some(4.0 * GIB));
        assert_eq!(parse_size("512M"), Some(512.0 * 1024.0 * 1024.0));
        assert_eq!(parse_size("1.5gb"), Some(1.5 * GIB));
        assert_eq!(parse_size("1000"), Some(1000.0));
        assert_eq!(parse_size("lots"), None);
        assert_eq!(parse_size("-1G"), None);
        assert_eq!(size(3.0 * GIB), "3.0 GB");
        assert_eq!(parse_duration("30m"), Some(1800.0));
        assert_eq!(parse_duration("2h"), Some(7200.0));
        assert_eq!(parse_duration("90s"), Some(90.0));
        assert_eq!(parse_duration("600"), Some(600.0));
        assert_eq!(parse_duration("soon"), None);
        assert_eq!(parse_duration("-1m"), None);
        assert_eq!(duration(7200.0), "2 h");
    }
}
