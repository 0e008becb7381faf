//! Co-simulated runs as an experiment: the prediction they are compared with (from the
//! leader's recorded trajectory when SUMO drives it), the comparison of the experiment layer
//! ([`platoon_experiment::Prediction::compare`]), the tracking errors recorded beside the
//! prediction, and what SUMO did that the linear model does not (`departures.json`), with the
//! bridge's timings (`timing.json`). Values only: the binary writes the files.

use crate::record::Recorder;
use crate::{RunResult, Timing};
use platoon_experiment::{Outcome, Prediction};
use platoon_mss::Platoon;
use platoon_scenario::{Leader, Scenario};
use platoon_sim::check::GroupSums;
use platoon_sim::stats::Moments;
use platoon_sim::{SimResult, TrajectoryRow};
use std::collections::BTreeMap;

/// A leader on a scenario profile that SUMO did not realise: its recorded trajectory beside
/// the profile, and the prediction computed from it (the prediction's input is the leader's
/// real motion), to show beside the one from the profile.
#[derive(Debug, Clone, PartialEq)]
pub struct RealisedLeader {
    /// `y0(k)` of the profile.
    pub profile: Vec<f64>,
    /// The recorded `y0(k)`, mean and standard deviation over the runs that have it (NaN where
    /// none has: the leader left the network).
    pub mean: Vec<f64>,
    pub sd: Vec<f64>,
    /// The first step where the mean differs from the profile by more than 1e-6 m.
    pub departs_at: usize,
    /// Lemma 2 from the recorded mean trajectory, `[k][i]`; NaN where the mean is.
    pub predicted_mean: Vec<Vec<f64>>,
    pub predicted_variance: Vec<Vec<f64>>,
}

/// [`RealisedLeader`] for a profile leader whose recorded trajectory departs from the
/// profile; `None` when it follows it (or SUMO drives it, and the prediction already uses
/// the recording).
pub fn realised_leader(
    s: &Scenario,
    platoon: &Platoon,
    results: &[RunResult],
) -> Option<RealisedLeader> {
    if matches!(s.leader, Leader::Sumo { .. }) || results.is_empty() {
        return None;
    }
    let profile = s.leader_trajectory();
    let steps = s.steps + 1;
    let (mut mean, mut sd) = (vec![f64::NAN; steps], vec![f64::NAN; steps]);
    for k in 0..steps {
        let x: Vec<f64> = results
            .iter()
            .map(|r| r.leader[k])
            .filter(|v| v.is_finite())
            .collect();
        if !x.is_empty() {
            let m = x.iter().sum::<f64>() / x.len() as f64;
            mean[k] = m;
            sd[k] = (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt();
        }
    }
    let departs_at = (0..steps).find(|&k| !(mean[k] - profile[k]).abs().le(&1e-6))?;
    // Held at its last recorded value where no run has it; those steps are NaN below.
    let mut held = mean.clone();
    for k in 1..steps {
        if !held[k].is_finite() {
            held[k] = held[k - 1];
        }
    }
    let p = Prediction::with_leader(s, platoon, &held);
    let n = s.vehicles.len();
    let at = |k: usize, f: &dyn Fn(usize) -> f64| -> Vec<f64> {
        (0..n)
            .map(|i| if mean[k].is_finite() { f(i) } else { f64::NAN })
            .collect()
    };
    let predicted_mean = (0..steps).map(|k| at(k, &|i| p.mean(k, i))).collect();
    let predicted_variance = (0..steps).map(|k| at(k, &|i| p.variance(k, i))).collect();
    Some(RealisedLeader {
        profile,
        mean,
        sd,
        departs_at,
        predicted_mean,
        predicted_variance,
    })
}

/// The co-simulated ensemble beside its prediction.
pub struct CosimOutcome {
    pub outcome: Outcome,
    /// Broken assumptions and what SUMO did, as sentences for `summary.json`.
    pub notes: Vec<String>,
    /// What SUMO did differently, per kind, from the first step on.
    pub departures: platoon_experiment::SumoDepartures,
    pub events: Vec<RunEvent>,
    pub timing: Option<TimingSummary>,
    /// A profile leader that SUMO did not realise, with the prediction from its real motion.
    pub leader: Option<RealisedLeader>,
}

/// The prediction for `results`: for a leader driven by SUMO, from its recorded trajectory
/// (the mean over runs; its spread across runs is a broken assumption of the deterministic
/// leader, said in the notes returned).
pub fn prediction(
    s: &Scenario,
    platoon: &Platoon,
    results: &[RunResult],
) -> (Prediction, Vec<String>) {
    let mut notes = Vec::new();
    if !matches!(s.leader, Leader::Sumo { .. }) {
        return (Prediction::of(s, platoon), notes);
    }
    let steps = s.steps + 1;
    let runs = results.len() as f64;
    let mean: Vec<f64> = (0..steps)
        .map(|k| results.iter().map(|r| r.leader[k]).sum::<f64>() / runs)
        .collect();
    let (mut worst, mut at) = (0.0f64, 0);
    for k in 0..steps {
        let var = results
            .iter()
            .map(|r| (r.leader[k] - mean[k]).powi(2))
            .sum::<f64>()
            / runs;
        if var.sqrt() > worst {
            (worst, at) = (var.sqrt(), k);
        }
    }
    notes.push("The leader is driven by SUMO: the prediction uses its recorded trajectory (the mean over runs)".to_string());
    if worst > 1e-6 {
        notes.push(format!(
            "Deterministic leader (Lemma 2): the leader's trajectory differs across runs, by up to {worst:.3} m (standard deviation, step {at})"
        ));
    }
    (Prediction::with_leader(s, platoon, &mean), notes)
}

/// Records each run's tracking errors beside the prediction (the same for every run), and
/// ends the recording.
pub fn record_tracking(
    mut rec: Recorder,
    s: &Scenario,
    results: &[RunResult],
    prediction: &Prediction,
) -> Result<(), mcap::McapError> {
    let n = s.vehicles.len();
    let predicted: Vec<(Vec<f64>, Vec<f64>)> = (0..=s.steps)
        .map(|k| {
            (
                (0..n).map(|i| prediction.mean(k, i)).collect(),
                (0..n).map(|i| prediction.variance(k, i)).collect(),
            )
        })
        .collect();
    for r in results {
        for (k, (mean, var)) in predicted.iter().enumerate() {
            rec.tracking(r.run, k as u64, &r.zeta[k], mean, var)?;
        }
    }
    let views = rec.views;
    for r in results.iter().filter(|r| (r.run as usize) < views) {
        for (k, z) in r.zeta.iter().enumerate() {
            rec.run_tracking(r.run, k as u64, z)?;
        }
    }
    // The ensemble beside the prediction, step by step: the simulated mean and variance over
    // the runs with a finite ζ there.
    for (k, (mean, var)) in predicted.iter().enumerate() {
        let (mut m, mut v) = (vec![f64::NAN; n], vec![f64::NAN; n]);
        for i in 0..n {
            let z: Vec<f64> = results
                .iter()
                .map(|r| r.zeta[k][i])
                .filter(|z| z.is_finite())
                .collect();
            let mo = platoon_sim::stats::Moments::of(&z);
            if mo.n >= 1.0 {
                m[i] = mo.mean;
            }
            if mo.n >= 2.0 {
                v[i] = mo.variance();
            }
        }
        rec.ensemble(k as u64, results.len(), mean, var, (&m, &v))?;
    }
    rec.finish()
}

/// The co-simulated runs as the simulator's statistics, compared with `prediction`; the
/// first `keep` runs' trajectories kept. `failure` names a run that failed and is left out,
/// of `asked` runs.
pub fn compare(
    s: &Scenario,
    platoon: &Platoon,
    results: &[RunResult],
    prediction: Prediction,
    mut notes: Vec<String>,
    keep: usize,
    failure: Option<(&str, usize)>,
) -> CosimOutcome {
    let (steps, n) = (s.steps + 1, s.vehicles.len());
    let mut moments = Vec::with_capacity(steps * n);
    let mut no_data = 0usize;
    let mut sample = Vec::with_capacity(results.len());
    for k in 0..steps {
        for i in 0..n {
            // Runs where the vehicle (or one ahead of it) went missing in SUMO have no finite
            // ζ from then on; the statistics use the runs that do.
            sample.clear();
            sample.extend(
                results
                    .iter()
                    .map(|r| r.zeta[k][i])
                    .filter(|z| z.is_finite()),
            );
            no_data += (sample.len() < 2) as usize;
            moments.push(Moments::of(&sample));
        }
    }
    let trajectories: Vec<TrajectoryRow> = results
        .iter()
        .take(keep)
        .flat_map(|r| r.rows.iter().copied())
        .collect();
    // The calibrated test's groups: every run its own up to the limit, as in `simulate`.
    let mut groups = GroupSums::new(results.len(), steps * n);
    for (r, run) in results.iter().enumerate() {
        for (k, z) in run.zeta.iter().enumerate() {
            for (i, v) in z.iter().enumerate() {
                groups.add(r, k * n + i, *v);
            }
        }
    }
    let outcome = prediction.compare(SimResult {
        runs: results.len(),
        steps,
        vehicles: n,
        moments,
        trajectories,
        groups,
    });
    if no_data > 0 {
        notes.push(format!(
            "{no_data} (step, vehicle) points have fewer than two runs with data (members missing in SUMO): they have no simulated statistics (empty in stats.csv) and are left out of the coverage"
        ));
    }
    if let Some((why, asked)) = failure {
        notes.push(format!(
            "A run failed and is left out of the statistics: {why}. {} runs completed and are compared here, of {asked} asked for",
            results.len(),
        ));
    }
    let departures = departures_summary(results);
    notes.extend(departure_notes(&departures));
    let leader = realised_leader(s, platoon, results);
    if let Some(l) = &leader {
        notes.push(format!(
            "Leader (Lemma 2's input): SUMO did not realise the leader's profile from step {}; the prediction from the leader's recorded trajectory (mean over runs) is in prediction_realised_leader.csv and drawn beside the one from the profile; leader.csv has both trajectories",
            l.departs_at
        ));
    }
    CosimOutcome {
        leader,
        outcome,
        departures,
        notes,
        events: run_events(results),
        timing: TimingSummary::of(results, n + 1),
    }
}

/// One kind of SUMO event for one member in one run: `departures.json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunEvent {
    pub run: u64,
    pub kind: &'static str,
    /// 0 is the leader, i the i-th follower.
    pub vehicle: usize,
    pub first_step: usize,
    pub steps: usize,
}

/// The kinds of SUMO event, by name in `departures.json`, with a phrase for reports.
pub const KINDS: [(&str, &str); 12] = [
    (
        "lane_end",
        "blocked at a lane end (no connection to the next edge)",
    ),
    ("emergency_stop", "stopped by SUMO (emergency braking)"),
    (
        "vtype_limit",
        "limited by the vehicle type's acceleration, deceleration or top speed",
    ),
    ("red_light", "stopped or slowed at a red light"),
    (
        "vehicle_ahead",
        "slowed for a vehicle ahead or for right of way",
    ),
    ("left_network", "left the network at the end of the route"),
    (
        "not_realised",
        "commands not realised, cause unknown (the route displacement differs from v·Ts)",
    ),
    ("lane_change", "lane changes"),
    (
        "clipped",
        "commands clipped (a negative speed, or a vehicle limit applied)",
    ),
    ("collided", "collisions"),
    ("teleported", "teleports"),
    ("missing", "members missing from the simulation"),
];

/// Each event of a run as (kind, step, vehicle), in the order of [`KINDS`].
fn events_of(r: &RunResult) -> Vec<(&'static str, usize, usize)> {
    let d = &r.departures;
    let mut out = Vec::new();
    for (kind, _) in KINDS {
        let named = platoon_wire::motion::NAMES.iter().find(|(_, n)| *n == kind);
        if let Some((code, _)) = named {
            out.extend(
                d.motion
                    .iter()
                    .filter(|e| e.2 == *code)
                    .map(|e| (kind, e.0, e.1)),
            );
            continue;
        }
        let list = match kind {
            "lane_change" => &d.lane_changed,
            "clipped" => &d.clipped,
            "collided" => &d.collided,
            "teleported" => &d.teleported,
            _ => &d.missing,
        };
        out.extend(list.iter().map(|&(k, i)| (kind, k, i)));
    }
    out
}

/// Every run's SUMO events, per kind and member with the first step and the number of
/// steps: the facts of each run, in run order.
pub fn run_events(results: &[RunResult]) -> Vec<RunEvent> {
    let mut out = Vec::new();
    for r in results {
        let mut per: BTreeMap<(usize, usize), (usize, usize)> = BTreeMap::new();
        for (kind, k, i) in events_of(r) {
            let order = KINDS.iter().position(|(n, _)| *n == kind).unwrap_or(0);
            let e = per.entry((order, i)).or_insert((k, 0));
            e.0 = e.0.min(k);
            e.1 += 1;
        }
        out.extend(
            per.into_iter()
                .map(|((order, vehicle), (first_step, steps))| RunEvent {
                    run: r.run,
                    kind: KINDS[order].0,
                    vehicle,
                    first_step,
                    steps,
                }),
        );
    }
    out
}

/// What SUMO did differently, over all runs: per kind, how often and where first, ordered by
/// the first step (the `sumo_departures` of `summary.json`).
pub fn departures_summary(results: &[RunResult]) -> platoon_experiment::SumoDepartures {
    // Every run's events once, as (kind, step, run, vehicle).
    let events: Vec<(&str, usize, u64, usize)> = results
        .iter()
        .flat_map(|r| {
            events_of(r)
                .into_iter()
                .map(move |(kind, k, i)| (kind, k, r.run, i))
        })
        .collect();
    let mut kinds: Vec<platoon_experiment::DepartureKind> = Vec::new();
    for (kind, what) in KINDS {
        let all: Vec<(usize, u64, usize)> = events
            .iter()
            .filter(|e| e.0 == kind)
            .map(|&(_, k, run, i)| (k, run, i))
            .collect();
        if let Some(&(first_step, run, vehicle)) = all.iter().min() {
            let mut runs: Vec<u64> = all.iter().map(|e| e.1).collect();
            runs.sort_unstable();
            runs.dedup();
            kinds.push(platoon_experiment::DepartureKind {
                kind: kind.to_string(),
                what: what.to_string(),
                events: all.len(),
                runs: runs.len(),
                first_step,
                run,
                vehicle,
            });
        }
    }
    kinds.sort_by_key(|k| (k.first_step, k.run, k.vehicle));
    platoon_experiment::SumoDepartures {
        first_step: kinds.first().map(|k| k.first_step),
        kinds,
    }
}

/// Sentences for what SUMO did that the linear model does not, from the earliest kind on.
pub fn departure_notes(d: &platoon_experiment::SumoDepartures) -> Vec<String> {
    d.kinds
        .iter()
        .map(|k| {
            format!(
                "SUMO departed from the linear model: {} {}; the earliest at step {} (run {}, vehicle {})",
                k.events, k.what, k.first_step, k.run, k.vehicle
            )
        })
        .collect()
}

/// Median and 99th percentile of a pooled set of per-step times, in µs.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Quantiles {
    pub steps: usize,
    pub median: f64,
    pub p99: f64,
}

impl Quantiles {
    fn of_ns(mut v: Vec<u64>) -> Self {
        v.sort_unstable();
        let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize] as f64 / 1e3;
        Self {
            steps: v.len(),
            median: q(0.5),
            p99: q(0.99),
        }
    }
}

/// `timing.json`: wall-clock figures, not reproducible, so kept apart from the outputs that
/// are byte-identical for a seed.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TimingSummary {
    pub what: &'static str,
    /// The runs the timings cover (a batch's timings cover its runs).
    pub runs_with_timing: usize,
    /// The most runs one SUMO stepped at once (`--batch`): a step's figures are those of a
    /// step of every run of its batch.
    pub largest_batch: usize,
    pub round_trip_us: Quantiles,
    pub sumo_step_us: Quantiles,
    /// The whole step as the bridge sees it: round trip plus SUMO step.
    pub step_us: Quantiles,
    /// Vehicles (leader included) times steps, over the summed step times.
    pub vehicle_steps_per_second: f64,
}

impl TimingSummary {
    /// The pooled timings of the runs that have them; `vehicles` counts the leader.
    pub fn of(results: &[RunResult], vehicles: usize) -> Option<Self> {
        let with: Vec<&Timing> = results.iter().filter_map(|r| r.timing.as_ref()).collect();
        let pooled = |f: fn(&Timing) -> &Vec<u64>| -> Vec<u64> {
            with.iter().flat_map(|t| f(t).iter().copied()).collect()
        };
        let (rt, st) = (pooled(|t| &t.round_trip_ns), pooled(|t| &t.sumo_step_ns));
        let step: Vec<u64> = with
            .iter()
            .flat_map(|t| {
                t.round_trip_ns
                    .iter()
                    .zip(&t.sumo_step_ns)
                    .map(|(a, b)| a + b)
            })
            .collect();
        if rt.is_empty() || st.is_empty() || step.is_empty() {
            return None;
        }
        let total_s = step.iter().sum::<u64>() as f64 / 1e9;
        let run_steps: usize = with.iter().map(|t| t.runs * t.round_trip_ns.len()).sum();
        Some(Self {
            what: "per step, measured by the bridge: round_trip from encoding state k to holding the decoded command k (Zenoh both ways, both encodings, the controller's work), without the SUMO step; sumo_step: applying the commands, stepping SUMO and reading the state back; step: the two together. Microseconds, wall clock. A step of a batch moves all its runs (largest_batch).",
            runs_with_timing: with.iter().map(|t| t.runs).sum(),
            largest_batch: with.iter().map(|t| t.runs).max().unwrap_or(1),
            vehicle_steps_per_second: (vehicles * run_steps) as f64 / total_s,
            round_trip_us: Quantiles::of_ns(rt),
            sumo_step_us: Quantiles::of_ns(st),
            step_us: Quantiles::of_ns(step),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Departures;

    fn result(run: u64, d: Departures) -> RunResult {
        RunResult {
            run,
            zeta: vec![],
            rows: vec![],
            departures: d,
            states: vec![],
            commands: vec![],
            leader: vec![],
            timing: None,
            geometry: None,
        }
    }

    #[test]
    fn events_are_per_run_member_and_kind_with_the_first_step() {
        let mut d = Departures::default();
        d.add(7, &[0, platoon_wire::flags::CLIPPED, 0]);
        d.add(
            5,
            &[
                0,
                platoon_wire::flags::CLIPPED,
                platoon_wire::flags::COLLIDED,
            ],
        );
        let e = run_events(&[result(4, d)]);
        assert_eq!(
            e,
            vec![
                RunEvent {
                    run: 4,
                    kind: "clipped",
                    vehicle: 1,
                    first_step: 5,
                    steps: 2
                },
                RunEvent {
                    run: 4,
                    kind: "collided",
                    vehicle: 2,
                    first_step: 5,
                    steps: 1
                },
            ]
        );
        let notes = departure_notes(&departures_summary(&[
            result(4, Departures::default()),
            result(9, {
                let mut d = Departures::default();
                d.add(3, &[platoon_wire::flags::TELEPORTED]);
                d
            }),
        ]));
        assert_eq!(notes, vec!["SUMO departed from the linear model: 1 teleports; the earliest at step 3 (run 9, vehicle 0)".to_string()]);
        // Motion kinds by name, ordered by their first step.
        let mut d = Departures::default();
        d.add(
            9,
            &[platoon_wire::flags::with_motion(
                0,
                platoon_wire::motion::LANE_END,
            )],
        );
        d.add(4, &[platoon_wire::flags::LANE_CHANGED]);
        let s = departures_summary(&[result(2, d)]);
        assert_eq!(s.first_step, Some(4));
        assert_eq!(
            s.kinds
                .iter()
                .map(|k| (k.kind.as_str(), k.first_step))
                .collect::<Vec<_>>(),
            vec![("lane_change", 4), ("lane_end", 9)]
        );
    }

    #[test]
    fn timing_quantiles_pool_the_runs() {
        let mut r = result(0, Departures::default());
        r.timing = Some(Timing {
            round_trip_ns: (1..=100).map(|x| x * 1000).collect(),
            sumo_step_ns: vec![1000; 100],
            runs: 1,
        });
        let t = TimingSummary::of(&[r.clone(), result(1, Departures::default())], 3).unwrap();
        assert_eq!((t.runs_with_timing, t.largest_batch), (1, 1));
        assert_eq!(t.round_trip_us.steps, 100);
        assert_eq!(t.round_trip_us.median, 51.0);
        assert_eq!(t.round_trip_us.p99, 99.0);
        assert_eq!(t.sumo_step_us.median, 1.0);
        // 300 vehicle-steps over the summed step times (5,050 + 100 ms... in µs: 5,150 µs).
        assert!((t.vehicle_steps_per_second - 300.0 / 5.15e-3).abs() < 1e-6);
        // A batch of four runs: the same step times moved four times the vehicles.
        r.timing.as_mut().unwrap().runs = 4;
        let t = TimingSummary::of(&[r], 3).unwrap();
        assert_eq!((t.runs_with_timing, t.largest_batch), (4, 4));
        assert!((t.vehicle_steps_per_second - 1200.0 / 5.15e-3).abs() < 1e-6);
    }
}
