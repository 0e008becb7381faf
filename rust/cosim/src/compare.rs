//! Co-simulated runs as an experiment: the prediction they are compared with (from the
//! leader's recorded trajectory when SUMO drives it), the comparison of the experiment layer
//! ([`platoon_experiment::Prediction::compare`]), the tracking errors recorded beside the
//! prediction, and what SUMO did that the linear model does not (`departures.json`), with the
//! bridge's timings (`timing.json`). Values only: the binary writes the files.

use crate::record::Recorder;
use crate::{RunResult, Timing};
use platoon_experiment::conditional::RecordedRun;
use platoon_experiment::{LinearUntil, Outcome, Prediction};
use platoon_mss::Platoon;
use platoon_scenario::{Leader, Scenario};
use platoon_sim::check::GroupSums;
use platoon_sim::stats::Moments;
use platoon_sim::{SimResult, TrajectoryRow};
use std::collections::BTreeMap;

/// A leader on a scenario profile that SUMO did not realise: its recorded trajectory beside
/// the profile, and the prediction from the profile, drawn beside the leader-conditional one
/// that the runs are tested against.
#[derive(Debug, Clone, PartialEq)]
pub struct RealisedLeader {
    /// `y0(k)` of the profile.
    pub profile: Vec<f64>,
    /// The recorded `y0(k)`, mean and standard deviation over the runs that have it (NaN where
    /// none has: the leader left the network).
    pub mean: Vec<f64>,
    pub sd: Vec<f64>,
    /// The first step where the mean differs from the profile by more than its round-off.
    pub departs_at: usize,
    /// Lemma 2 from the profile, `[k][i]`: what the scenario asked about, which SUMO did not
    /// drive.
    pub predicted_mean: Vec<Vec<f64>>,
    pub predicted_variance: Vec<Vec<f64>>,
}

/// The first step at which any run's recorded leader departs from the profile; `None` when
/// every run realised it (or SUMO drives the leader). A departure is a difference beyond the
/// round-off of positions on the profile's scale: SUMO keeps positions in doubles and the
/// bridge reports them relative to the start, a few ulps of the largest position, bounded by
/// `platoon_sim::compare::ROUNDOFF_RELATIVE` (2^12 ε) of it as every other round-off here.
fn profile_departs_at(s: &Scenario, results: &[RunResult]) -> Option<usize> {
    if matches!(s.leader, Leader::Sumo { .. }) {
        return None;
    }
    let profile = s.leader_trajectory();
    let scale = profile.iter().fold(0.0f64, |a, y| a.max(y.abs()));
    let tol = platoon_sim::compare::ROUNDOFF_RELATIVE * scale;
    (0..=s.steps).find(|&k| {
        results
            .iter()
            .any(|r| r.leader[k].is_finite() && (r.leader[k] - profile[k]).abs() > tol)
    })
}

/// [`RealisedLeader`] for a profile leader whose recorded trajectory departs from the
/// profile; `None` when it follows it (or SUMO drives the leader).
pub fn realised_leader(
    s: &Scenario,
    platoon: &Platoon,
    results: &[RunResult],
) -> Option<RealisedLeader> {
    let departs_at = profile_departs_at(s, results)?;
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
    let p = Prediction::of(s, platoon);
    let n = s.vehicles.len();
    let at = |f: &dyn Fn(usize, usize) -> f64| -> Vec<Vec<f64>> {
        (0..steps)
            .map(|k| (0..n).map(|i| f(k, i)).collect())
            .collect()
    };
    Some(RealisedLeader {
        predicted_mean: at(&|k, i| p.mean(k, i)),
        predicted_variance: at(&|k, i| p.variance(k, i)),
        profile,
        mean,
        sd,
        departs_at,
    })
}

/// The co-simulated ensemble beside its prediction.
pub struct CosimOutcome {
    pub outcome: Outcome,
    /// Broken assumptions and what SUMO did, as sentences for `summary.json`.
    pub notes: Vec<String>,
    /// What SUMO did differently, per kind, from the first step on.
    pub departures: platoon_experiment::SumoDepartures,
    /// Per run, up to which step it was the linear model given its leader.
    pub linear_until: LinearUntil,
    pub events: Vec<RunEvent>,
    pub timing: Option<TimingSummary>,
    /// A profile leader that SUMO did not realise, with the prediction from its profile.
    pub leader: Option<RealisedLeader>,
}

/// The prediction for `results`. Where the leader is recorded and is not the profile (driven
/// by SUMO, or a profile SUMO did not realise), each run is predicted given its own leader
/// ([`Prediction::given_leaders`], `docs/leader-conditional.md`); otherwise every run has the
/// profile's. `each(run, point)` gets every run with its own prediction, `point(k, i)` the
/// predicted mean and variance (for recording them beside the run), in run order.
/// `summary.json`'s `leader_conditional` and the report say which prediction it is.
pub fn prediction(
    s: &Scenario,
    platoon: &Platoon,
    results: &[RunResult],
    each: &mut dyn FnMut(&RunResult, &dyn Fn(usize, usize) -> (f64, f64)),
) -> Prediction {
    let sumo = matches!(s.leader, Leader::Sumo { .. });
    let unrealised = profile_departs_at(s, results);
    if !sumo && unrealised.is_none() {
        let p = Prediction::of(s, platoon);
        for r in results {
            each(r, &|k, i| (p.mean(k, i), p.variance(k, i)));
        }
        return p;
    }
    // Each run's leader, held at its last recorded value where it has none (the run has no
    // data there either).
    let steps = s.steps + 1;
    let held: Vec<Vec<f64>> = results
        .iter()
        .map(|r| {
            let mut y = r.leader.clone();
            y.resize(steps, f64::NAN);
            let mut last = 0.0;
            for v in &mut y {
                if v.is_finite() {
                    last = *v;
                } else {
                    *v = last;
                }
            }
            y
        })
        .collect();
    let runs: Vec<RecordedRun> = results
        .iter()
        .zip(&held)
        .map(|(r, y)| RecordedRun {
            leader: y,
            zeta: &r.zeta,
        })
        .collect();
    Prediction::given_leaders(s, platoon, &runs, &mut |r, m| {
        let n = m.vehicles;
        each(&results[r], &|k, i| {
            if i < n {
                (m.mean(k, i), m.variance(k, i))
            } else {
                (f64::NAN, f64::NAN)
            }
        })
    })
}

/// Records one run's tracking errors beside its own prediction, `point(k, i)` = (mean,
/// variance).
pub fn record_run(
    rec: &mut Recorder,
    r: &RunResult,
    point: &dyn Fn(usize, usize) -> (f64, f64),
) -> Result<(), mcap::McapError> {
    for (k, data) in tracking_messages(r, point) {
        rec.put_tracking(k, &data)?;
    }
    Ok(())
}

/// The tracking messages [`record_run`] writes, by step, built without the recording (so that
/// another thread can build them while the recording compresses the last run's).
pub fn tracking_messages(
    r: &RunResult,
    point: &dyn Fn(usize, usize) -> (f64, f64),
) -> Vec<(u64, Vec<u8>)> {
    let n = r.zeta.first().map_or(0, Vec::len);
    r.zeta
        .iter()
        .enumerate()
        .map(|(k, z)| {
            let (mean, var): (Vec<f64>, Vec<f64>) = (0..n).map(|i| point(k, i)).unzip();
            let data = Recorder::tracking_message(r.run, k as u64, z, &mean, &var);
            (k as u64, data)
        })
        .collect()
}

/// Records the kept runs' own tracking topics, their links where the bridge ran the channel
/// (of `all`, every run of the ensemble: an ns-3 ensemble compares only its test half), and the
/// ensemble beside its prediction, and ends the recording (after every run's [`record_run`]).
pub fn record_ensemble(
    mut rec: Recorder,
    s: &dyn crate::Cosimulated,
    results: &[RunResult],
    all: &[RunResult],
    prediction: &dyn Fn(usize, usize) -> (f64, f64),
) -> Result<(), mcap::McapError> {
    let n = s.followers();
    let views = rec.views;
    for r in results.iter().filter(|r| (r.run as usize) < views) {
        for (k, z) in r.zeta.iter().enumerate() {
            rec.run_tracking(r.run, k as u64, z)?;
        }
    }
    for r in all.iter().filter(|r| (r.run as usize) < views) {
        for st in &r.states {
            if let Some(l) = &st.link {
                rec.run_links(r.run, st.seq, l)?;
            }
        }
    }
    // The ensemble beside the prediction, step by step: the simulated mean and variance over
    // the runs with a finite ζ there.
    for k in 0..=s.steps() {
        let (mean, var): (Vec<f64>, Vec<f64>) = (0..n).map(|i| prediction(k, i)).unzip();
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
        rec.ensemble(k as u64, results.len(), &mean, &var, (&m, &v))?;
    }
    rec.finish()
}

/// Each run's first step at which SUMO did to a follower something the linear model does not
/// (or the leader went missing): [`LinearUntil`]. The leader's own events are its motion, the
/// model's input.
pub fn linear_until(results: &[RunResult], steps: usize) -> LinearUntil {
    let firsts: Vec<Option<usize>> = results
        .iter()
        .map(|r| {
            events_of(r)
                .into_iter()
                .filter(|&(kind, _, i)| i > 0 || kind == "missing" || kind == "left_network")
                .map(|e| e.1)
                .min()
        })
        .collect();
    LinearUntil::of(&firsts, steps)
}

/// The co-simulated runs as the simulator's statistics over `steps` steps and `n` followers:
/// per point the moments over the runs with a finite ζ there (a vehicle, or one ahead of it,
/// missing in SUMO has none from then on), the first `keep` runs' rows, and with `grouped`
/// the calibrated test's groups (every run its own up to the limit, as in `simulate`). With
/// the number of points that have fewer than two runs with data.
pub fn statistics(
    results: &[RunResult],
    steps: usize,
    n: usize,
    keep: usize,
    grouped: bool,
) -> (SimResult, usize) {
    let mut moments = Vec::with_capacity(steps * n);
    let mut no_data = 0usize;
    let mut sample = Vec::with_capacity(results.len());
    for k in 0..steps {
        for i in 0..n {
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
    let mut groups = GroupSums::new(results.len(), steps * n);
    if grouped {
        for (r, run) in results.iter().enumerate() {
            for (k, z) in run.zeta.iter().enumerate() {
                for (i, v) in z.iter().enumerate() {
                    groups.add(r, k * n + i, *v);
                }
            }
        }
    }
    let sim = SimResult {
        runs: results.len(),
        steps,
        vehicles: n,
        moments,
        trajectories,
        groups,
    };
    (sim, no_data)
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
    // Given each run's leader, the prediction holds the runs centred on their own: no groups.
    let (sim, no_data) = statistics(results, steps, n, keep, !prediction.leader_conditional());
    let outcome = prediction.compare(sim);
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
            "Leader (Lemma 2's input): SUMO did not realise the leader's profile from step {}; the runs are predicted from their recorded leaders, and the prediction from the profile is in prediction_profile.csv and drawn beside; leader.csv has both trajectories",
            l.departs_at
        ));
    }
    CosimOutcome {
        linear_until: linear_until(results, steps),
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
    /// The bridge step by phase (`apply`, `step`, `events`, `read` add up to `sumo_step`;
    /// `encode` is part of `round_trip`): where the time goes (`platoon bench --only
    /// ensemble` prints the medians).
    pub phases_us: std::collections::BTreeMap<String, Quantiles>,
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
            what: "per step, measured by the bridge: round_trip from encoding state k to holding the decoded command k (Zenoh both ways, both encodings, the controller's work), without the SUMO step; in a batch of a few hundred vehicles or more, whose states go in two halves so that one half's round trip overlaps SUMO work on the other, the part of it that did not overlap; sumo_step: applying the commands, stepping SUMO and reading the state back; step: the two together (the step's wall time). Microseconds, wall clock. A step of a batch moves all its runs (largest_batch). phases: the bridge step by phase (apply, step = simulationStep alone, events, read add up to sumo_step; encode is part of round_trip).",
            runs_with_timing: with.iter().map(|t| t.runs).sum(),
            largest_batch: with.iter().map(|t| t.runs).max().unwrap_or(1),
            vehicle_steps_per_second: (vehicles * run_steps) as f64 / total_s,
            round_trip_us: Quantiles::of_ns(rt),
            sumo_step_us: Quantiles::of_ns(st),
            step_us: Quantiles::of_ns(step),
            phases_us: {
                let mut by: std::collections::BTreeMap<String, Vec<u64>> = Default::default();
                for t in &with {
                    for (name, v) in &t.phases_ns {
                        by.entry(name.clone()).or_default().extend(v);
                    }
                }
                by.into_iter()
                    .filter(|(_, v)| !v.is_empty())
                    .map(|(k, v)| (k, Quantiles::of_ns(v)))
                    .collect()
            },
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
            phases_ns: Default::default(),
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
