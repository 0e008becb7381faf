//! Experiments as files: a Monte-Carlo ensemble or a co-simulated one run with a progress bar
//! (the work is the libraries': [`platoon_experiment`], [`platoon_cosim`]), and its output
//! folder written. Shared by `simulate`, `cosim`, `sweep` and `report`.

mod external;
mod lookahead;

pub use lookahead::{cosim_lookahead, simulate_lookahead};

use crate::files::{progress_bar, write_outputs};
use crate::output::{ensure_dir, write_atomic};
use crate::InputError;
use anyhow::{Context, Result};
use platoon_cosim::compare::{self, CosimOutcome};
use platoon_cosim::record::Recorder;
use platoon_cosim::{run_ensemble, CosimError, EnsembleOptions, Progress};
use platoon_experiment::{simulate_and_compare, Summary};
use platoon_scenario::Scenario;
use std::path::Path;

/// `runs` Monte-Carlo runs of `s` (its seed) beside the prediction, the first `keep` runs'
/// trajectories kept, written to `out`.
pub fn simulate(s: &Scenario, runs: usize, keep: usize, alpha: f64, out: &Path) -> Result<Summary> {
    if let Some(replay) = &s.replay {
        return external::simulate_trace(s, replay, runs, keep, alpha, out);
    }
    crate::files::check_runs(s, runs)?;
    check_alpha(alpha)?;
    let keep = keep.min(runs);
    crate::files::check_memory(s, runs, keep, false)?;
    ensure_dir(out)?;
    let bar = progress_bar(runs, "simulate");
    let started = std::time::Instant::now();
    let outcome = simulate_and_compare(s, runs, keep, alpha, &|d| bar.set_position(d as u64));
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    remove_stale(out, &LEADER_FILES);
    remove_stale(out, &FIT_FILES);
    let summary = write_outputs(out, s, &outcome, vec![], None)?;
    said(
        &summary,
        runs * outcome.cmp.steps * outcome.cmp.vehicles,
        seconds,
        out,
    );
    Ok(summary)
}

/// The line a Monte-Carlo run ends with: its conclusion, coverages and speed, and where the
/// report is.
fn said(summary: &Summary, vehicle_steps: usize, seconds: f64, out: &Path) {
    eprintln!(
        "{}: {} — mean coverage {:.4}, variance coverage {:.4}; {} runs, {:.1} M vehicle-steps/s; wrote {}",
        summary.name,
        summary.conclusion,
        summary.mean_coverage,
        summary.variance_coverage,
        summary.runs,
        vehicle_steps as f64 / seconds / 1e6,
        out.join("report.html").display()
    );
}

/// `run_ensemble` of `s` with a progress bar, a warning for each lingering or lost worker,
/// and `--live`'s messages (its address, the wait for a viewer) and end.
fn run_watched(
    s: &dyn platoon_cosim::Cosimulated,
    o: &EnsembleOptions,
) -> Result<platoon_cosim::pool::Ensemble, CosimError> {
    if let Some(live) = &o.cosim.live {
        eprintln!(
            "live view on ws://{}:{} (in Foxglove: Open connection, Foxglove WebSocket): runs 0..{} as they are computed",
            live.host, live.port, o.cosim.views
        );
        if !live.wait.is_zero() && !live.wait_for_viewer(live.wait) {
            eprintln!(
                "no viewer subscribed within {:.0} s: running anyway",
                live.wait.as_secs_f64()
            );
        }
    }
    let bar = progress_bar(o.runs, "cosim");
    let ensemble = run_ensemble(s, o, &|p| match p {
        Progress::Done { done } => bar.set_position(done as u64),
        Progress::Lingered { worker, how } => {
            bar.suspend(|| eprintln!("warning: worker bridge {worker} {how}"))
        }
        Progress::Requeued { worker, runs, why } => bar.suspend(|| {
            let what = match runs.as_slice() {
                [run] => format!("run {run} goes"),
                [first, .., last] => format!("its batch of runs {first}..={last} goes"),
                [] => "nothing goes".into(),
            };
            eprintln!(
                "warning: worker {worker} of pool {} is gone; {what} back in the queue ({why})",
                o.external_pool.as_deref().unwrap_or_default()
            )
        }),
    });
    bar.finish_and_clear();
    if let Some(live) = &o.cosim.live {
        live.stop();
    }
    ensemble
}

/// A co-simulated ensemble of `s` (its seed) on worker bridges, recorded to `out/cosim.mcap`
/// and compared with the prediction, the first `keep` runs' trajectories kept. A failed run
/// ends the ensemble, but the runs completed before it are kept: recorded, compared and
/// reported, with the failed run named, and then the error says so.
pub fn cosim(
    s: &Scenario,
    o: &EnsembleOptions,
    keep: usize,
    alpha: f64,
    out: &Path,
) -> Result<Summary> {
    crate::files::check_sampling(s, o.runs)?;
    check_alpha(alpha)?;
    crate::files::check_memory(s, o.runs, keep, true)?;
    ensure_dir(out)?;
    if let Some(r) = &s.replay {
        eprintln!("{}: {}", s.name, r.describe(o.runs));
    }
    let o = EnsembleOptions {
        recording: out.join("cosim.mcap"),
        ..o.clone()
    };
    let ensemble = run_watched(s, &o);
    let ensemble = scene_as_input(ensemble, &s.path)?;
    let failure = ensemble.failure.map(|e| e.to_string());
    // ns-3's losses: the trace of every beacon, and the chain the theory predicts from,
    // fitted on one half of the runs; the other half is compared with it.
    let fitted = match s.external_channel() {
        false => {
            remove_stale(out, &FIT_FILES);
            None
        }
        true => Some(external::fit_external(
            s,
            &platoon_cosim::channel::beacons(&ensemble.results),
            out,
            "cosim",
        )?),
    };
    let (s_fit, tested);
    let (s, results): (&Scenario, &[platoon_cosim::RunResult]) = match fitted {
        None => (s, &ensemble.results),
        Some((scenario, fit)) => {
            s_fit = scenario;
            tested = ensemble
                .results
                .iter()
                .filter(|r| fit.test_runs.contains(&r.run))
                .cloned()
                .collect::<Vec<_>>();
            for line in fit.summary() {
                eprintln!("{}: {line}", s.name);
            }
            (&s_fit, &tested)
        }
    };
    let all_runs: &[platoon_cosim::RunResult] = &ensemble.results;
    let platoon = s.platoon();
    // The recording's tracking topics (every run's ζ beside its prediction, then the ensemble)
    // are written on a thread of their own while the calibrated test runs beside them: a
    // third of the time after the last run. One thread writes every message, in the order
    // they were written one after another before, so the file is the same.
    let c = std::thread::scope(|scope| -> Result<CosimOutcome> {
        // (run, its prediction at every (k, i)), in the order the prediction gives them.
        let (tx, rx) = std::sync::mpsc::channel::<(u64, Vec<(f64, f64)>)>();
        let mut rec = ensemble.recorder;
        let n = s.vehicles.len();
        let table = |point: &dyn Fn(usize, usize) -> (f64, f64)| -> Vec<(f64, f64)> {
            (0..=s.steps)
                .flat_map(|k| (0..n).map(move |i| (k, i)))
                .map(|(k, i)| point(k, i))
                .collect()
        };
        // Two stages: one thread builds each run's messages (JSON), the other writes them
        // (zstd), a few runs apart at most.
        let (json_tx, json_rx) = std::sync::mpsc::sync_channel::<Vec<(u64, Vec<u8>)>>(4);
        scope.spawn(move || {
            for (run, points) in rx {
                let r = results
                    .iter()
                    .find(|r| r.run == run)
                    .expect("a run of the ensemble");
                let messages = compare::tracking_messages(r, &|k, i| points[k * n + i]);
                if json_tx.send(messages).is_err() {
                    break; // the writer failed, and says why
                }
            }
        });
        let writer = scope.spawn(move || -> Result<Recorder> {
            for messages in json_rx {
                for (k, data) in messages {
                    rec.put_tracking(k, &data)?;
                }
            }
            Ok(rec)
        });
        let prediction = compare::prediction(s, &platoon, results, &mut |r, p| {
            // The writer ends only when the sender goes: the send cannot fail.
            let _ = tx.send((r.run, table(p)));
        });
        drop(tx);
        let prediction = prediction.with_alpha(alpha);
        let ensemble_points = table(&|k, i| (prediction.mean(k, i), prediction.variance(k, i)));
        let writer = scope.spawn(move || -> Result<()> {
            let rec = writer.join().expect("the recording thread")?;
            compare::record_ensemble(rec, s, results, all_runs, &|k, i| {
                ensemble_points[k * n + i]
            })?;
            Ok(())
        });
        let c = compare::compare(
            s,
            &platoon,
            results,
            prediction,
            Vec::new(),
            keep,
            failure.as_deref().map(|f| (f, o.runs)),
        );
        writer.join().expect("the recording thread")?;
        Ok(c)
    })?;
    let summary = write_cosim(out, s, &c, results.len())?;
    match failure {
        Some(failure) => Err(anyhow::anyhow!(
            "{failure}; the {} completed runs are kept in {} (conclusion there: {})",
            summary.runs,
            out.display(),
            summary.conclusion
        )),
        None => Ok(summary),
    }
}

/// An ensemble's result, a scene SUMO cannot run (`CosimError::Scene`) as bad input naming
/// the file.
fn scene_as_input(
    ensemble: Result<platoon_cosim::Ensemble, CosimError>,
    file: &Path,
) -> Result<platoon_cosim::Ensemble> {
    match ensemble {
        Ok(e) => Ok(e),
        Err(CosimError::Scene { stderr, .. }) => Err(InputError(format!(
            "{}: the scene cannot be run: {stderr}",
            file.display()
        ))
        .into()),
        Err(e) => Err(e.into()),
    }
}

/// `--alpha` as bad input: a probability strictly between 0 and 1.
fn check_alpha(alpha: f64) -> Result<()> {
    if alpha > 0.0 && alpha < 1.0 {
        Ok(())
    } else {
        Err(InputError(format!(
            "--alpha {alpha}: expected a false-rejection rate strictly between 0 and 1, e.g. 0.05"
        ))
        .into())
    }
}

/// `platoon report DIR` for a co-simulation: `stats.csv`, `summary.json`, `analysis.json`,
/// `departures.json` and `report.html` rebuilt from `DIR/cosim.mcap` alone, the same files
/// `platoon cosim` wrote. The scenario is the recorded text, read against the recorded file's
/// folder for its network; the calibrated test is at level `alpha`.
pub fn rebuild_cosim(dir: &Path, alpha: f64) -> Result<()> {
    check_alpha(alpha)?;
    let path = dir.join("cosim.mcap");
    let bytes = std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let bad = |why: String| InputError(format!("{}: {why}", path.display()));
    let recording = platoon_cosim::record::read(&bytes).map_err(|e| bad(e.to_string()))?;
    let (text, file) = (recording.text.clone(), recording.file.clone());
    let doc = platoon_scenario::Document::parse(&text, &file).map_err(|e| {
        bad(format!(
            "the recorded scenario cannot be read against {} (its network must be where it was): {e}",
            file.display()
        ))
    })?;
    // The runs' seed, which `--seed` may have replaced (the calibrated test resamples with it).
    let s = match doc {
        platoon_scenario::Document::Paper(s) => s.with_seed(recording.seed),
        // Presets on SUMO's CC model: their runs against the look-ahead prediction, as
        // `platoon cosim` compared them.
        platoon_scenario::Document::LookAhead(la) => {
            return lookahead::rebuild(dir, &la, recording, alpha);
        }
    };
    // ns-3's losses: the fit on the first half of the runs again, from the recorded link
    // outcomes, and the other half compared with it, as `platoon cosim` did.
    let fitted = match s.external_channel() {
        false => None,
        true => Some(external::fit_external(
            &s,
            &recording.beacons(s.steps + 1),
            dir,
            "cosim",
        )?),
    };
    let mut results = recording.completed_runs(s.steps + 1);
    let s = match fitted {
        None => s,
        Some((fitted, fit)) => {
            results.retain(|r| fit.test_runs.contains(&r.run));
            fitted
        }
    };
    if results.is_empty() {
        return Err(bad("no completed run in the recording".into()).into());
    }
    let platoon = s.platoon();
    let prediction = compare::prediction(&s, &platoon, &results, &mut |_, _| {}).with_alpha(alpha);
    let c = compare::compare(&s, &platoon, &results, prediction, Vec::new(), 0, None);
    write_cosim(dir, &s, &c, results.len()).map(|_| ())
}

/// `timing.json`, when the bridge sent timings, and a line of its medians.
fn write_timing(out: &Path, t: Option<&platoon_cosim::compare::TimingSummary>) -> Result<()> {
    if let Some(t) = t {
        write_atomic(out, "timing.json", |w| {
            serde_json::to_writer_pretty(&mut *w, t)?;
            writeln!(w)
        })?;
        let batches = if t.largest_batch > 1 {
            format!(" of batches of up to {} runs", t.largest_batch)
        } else {
            String::new()
        };
        eprintln!(
            "bridge round trip per step (Zenoh both ways and both encodings, without the SUMO step): median {:.0} µs, p99 {:.0} µs over {} steps{batches}; SUMO step median {:.0} µs; wrote {}",
            t.round_trip_us.median,
            t.round_trip_us.p99,
            t.round_trip_us.steps,
            t.sumo_step_us.median,
            out.join("timing.json").display()
        );
    }
    Ok(())
}

/// The files of a co-simulated ensemble: those of `simulate`, `departures.json` and, when the
/// bridge sent timings, `timing.json`.
fn write_cosim(out: &Path, s: &Scenario, c: &CosimOutcome, runs: usize) -> Result<Summary> {
    // Before the report, which draws them.
    match &c.leader {
        Some(l) => write_leader(out, l)?,
        None => remove_stale(out, &LEADER_FILES),
    }
    let summary = write_outputs(
        out,
        s,
        &c.outcome,
        c.notes.clone(),
        Some((c.departures.clone(), c.linear_until.clone())),
    )?;
    write_atomic(out, "departures.json", |w| {
        serde_json::to_writer_pretty(
            &mut *w,
            &serde_json::json!({
                "what": "per run, kind and member, each SUMO event that the linear model does not have, with its first step and the number of steps: lane_end (blocked at a lane end), emergency_stop, vtype_limit (acceleration, deceleration or top speed of the vehicle type), red_light, vehicle_ahead (or right of way), left_network, not_realised (the route displacement differs from v*Ts, cause unknown), lane_change, clipped, collided, teleported, missing; vehicle 0 is the leader",
                "events": c.events,
            }),
        )?;
        writeln!(w)
    })?;
    write_timing(out, c.timing.as_ref())?;
    eprintln!(
        "{}: {} — mean coverage {:.4}, variance coverage {:.4}; {runs} SUMO runs; wrote {} and {}",
        s.name,
        summary.conclusion,
        summary.mean_coverage,
        summary.variance_coverage,
        out.join("report.html").display(),
        out.join("cosim.mcap").display()
    );
    Ok(summary)
}

/// The files of an ensemble on ns-3 or a replayed trace: its beacons and the chains fitted to
/// them.
const FIT_FILES: [&str; 3] = ["traces.csv", "fit.toml", "fit.json"];

/// The files of a prediction compared with runs.
const OUTCOME_FILES: [&str; 6] = [
    "stats.csv",
    "summary.json",
    "analysis.json",
    "trajectories.csv",
    "departures.json",
    "report.html",
];

/// The files of a co-simulation whose leader departs from its profile.
const LEADER_FILES: [&str; 3] = [
    "leader.csv",
    "prediction_profile.csv",
    "prediction_realised_leader.csv",
];

/// Removes files a previous experiment left in `out` that this one does not write, so that
/// the report is never built from them.
fn remove_stale(out: &Path, names: &[&str]) {
    for n in names {
        let _ = std::fs::remove_file(out.join(n));
    }
}

/// `leader.csv` (the profile beside the recorded leader) and `prediction_profile.csv` (Lemma 2
/// from the profile, which the runs did not have), for a leader SUMO did not drive as its
/// profile says.
/// Steps where no run has the leader have empty fields.
fn write_leader(out: &Path, l: &compare::RealisedLeader) -> Result<()> {
    let num = |x: f64| {
        if x.is_finite() {
            format!("{x:e}")
        } else {
            String::new()
        }
    };
    write_atomic(out, "leader.csv", |w| {
        writeln!(w, "step,profile,realised_mean,realised_sd")?;
        for k in 0..l.profile.len() {
            writeln!(
                w,
                "{k},{:e},{},{}",
                l.profile[k],
                num(l.mean[k]),
                num(l.sd[k])
            )?;
        }
        Ok(())
    })?;
    remove_stale(out, &LEADER_FILES[2..]);
    write_atomic(out, "prediction_profile.csv", |w| {
        writeln!(w, "step,vehicle,predicted_mean,predicted_variance")?;
        for (k, (m, v)) in l
            .predicted_mean
            .iter()
            .zip(&l.predicted_variance)
            .enumerate()
        {
            for i in 0..m.len() {
                writeln!(w, "{k},{},{},{}", i + 1, num(m[i]), num(v[i]))?;
            }
        }
        Ok(())
    })
}

/// How to run co-simulated ensembles: the arguments of `cosim` (and `sweep --cosim`) that are
/// not the scenario's.
#[derive(Debug, Clone)]
pub struct CosimArgs {
    pub workers: usize,
    /// `--batch B`: runs one SUMO steps together; `None`: [`platoon_cosim::pool::default_batch`].
    pub batch: Option<usize>,
    pub gui: bool,
    pub zenoh_config: Option<std::path::PathBuf>,
    pub python: Option<std::path::PathBuf>,
    /// External workers: the pool whose workers (started by hand) take the runs; `None`
    /// spawns `workers` local ones.
    pub pool: Option<String>,
    /// Longest wait for one step's state [s].
    pub step_timeout: f64,
    /// `--live HOST:PORT`: serve the kept runs' views over the Foxglove WebSocket protocol.
    pub live: Option<String>,
    /// With `live`: wait this long for a viewer before the first run [s].
    pub live_wait: f64,
}

/// The ensemble options for `runs` runs of `s`, the first `keep` with world views (recorded,
/// and streamed with `--live`), the arguments checked as bad input.
pub fn ensemble_options(
    s: &Scenario,
    runs: usize,
    keep: usize,
    a: &CosimArgs,
) -> Result<EnsembleOptions> {
    let sumo = scene_of(s.sumo.as_ref(), &s.path, "")?;
    let python = bridge_python(a)?;
    if s.external_channel() {
        external::check_external(s, runs, &python)?;
    }
    // Read once: it parses the route files (450 kB of them on the A10).
    let background = platoon_scenario::background_per_copy(s);
    let members = s.vehicles.len() + 1;
    plan(
        &s.name,
        sumo,
        members,
        background,
        s.ns3.is_some(),
        runs,
        keep,
        a,
        python,
    )
}

/// The ensemble options of a scene of `members` members and `background` background vehicles
/// per copy (`ns3`: its channel is ns-3's), for `runs` runs, the first `keep` with views:
/// the batch size (`--batch`, or the default for the scene's size), the workers or the pool,
/// and the co-simulation's options. Shared by both kinds of scenario file.
#[allow(clippy::too_many_arguments)]
fn plan(
    name: &str,
    sumo: &platoon_scenario::SumoScene,
    members: usize,
    background: usize,
    ns3: bool,
    runs: usize,
    keep: usize,
    a: &CosimArgs,
    python: std::path::PathBuf,
) -> Result<EnsembleOptions> {
    let views = keep.min(runs);
    let batch = match a.batch {
        Some(0) => return Err(InputError("--batch 0: expected a batch size >= 1".into()).into()),
        Some(b) => b,
        // ns-3 costs far more per copy than SUMO, and batching saves it nothing (each copy has
        // its own channel): the runs are spread over the workers, two batches each.
        None if ns3 => platoon_cosim::pool::default_batch(members + background, runs)
            .min(runs.div_ceil(2 * a.workers.max(1)))
            .max(1),
        None => platoon_cosim::pool::default_batch(members + background, runs),
    };
    // Tiled copies in one SUMO share its random stream: with background traffic they cannot
    // all see the same traffic, so `traffic = "same"` runs one run per SUMO.
    let same_traffic = sumo.traffic == platoon_scenario::Traffic::Same;
    let batch = if batch > 1 && same_traffic && background > 0 {
        eprintln!(
            "{name}: sumo.traffic = \"same\" with background traffic: every run sees the same SUMO draws only alone in its SUMO, so the runs are not batched (sumo.traffic = \"per-run\" batches them, each copy with its own traffic)",
        );
        1
    } else {
        batch
    };
    Ok(EnsembleOptions {
        runs,
        batch,
        workers: a.workers,
        external_pool: a.pool.clone(),
        cosim: cosim_options(a, python, members, views, batch)?,
        recording: std::path::PathBuf::new(),
    })
}

/// A file's `[sumo]` scene, or bad input saying there is none (`hint`: where to read how to
/// write one).
fn scene_of<'a>(
    sumo: Option<&'a platoon_scenario::SumoScene>,
    path: &Path,
    hint: &str,
) -> Result<&'a platoon_scenario::SumoScene> {
    sumo.ok_or_else(|| {
        InputError(format!(
            "{}: no [sumo] table: nothing to co-simulate{hint}",
            path.display()
        ))
        .into()
    })
}

/// `--python`, or the project's virtual environment, which must exist.
fn bridge_python(a: &CosimArgs) -> Result<std::path::PathBuf> {
    if !(a.step_timeout.is_finite() && a.step_timeout > 0.0) {
        return Err(InputError(format!(
            "--step-timeout {}: expected a number of seconds > 0",
            a.step_timeout
        ))
        .into());
    }
    let python = a
        .python
        .clone()
        .unwrap_or_else(|| platoon_cosim::default_python(&crate::output::project_root()));
    if !python.exists() {
        return Err(InputError(format!(
            "{}: no Python with the bridge; run `bash tools/setup-venv.sh`, or pass --python",
            python.display()
        ))
        .into());
    }
    Ok(python)
}

/// The co-simulation's options for `members` members in batches of `batch` runs, the first
/// `views` runs with world views (`--live` checked here).
fn cosim_options(
    a: &CosimArgs,
    python: std::path::PathBuf,
    members: usize,
    views: usize,
    batch: usize,
) -> Result<platoon_cosim::CosimOptions> {
    let live = match &a.live {
        None => None,
        Some(_) if views == 0 => {
            return Err(InputError(
                "--live shows the kept runs: give --keep-trajectories M (M >= 1)".into(),
            )
            .into())
        }
        Some(addr) => {
            let (host, port) = addr
                .rsplit_once(':')
                .and_then(|(h, p)| Some((h, p.parse::<u16>().ok()?)))
                .ok_or_else(|| {
                    InputError(format!(
                        "--live {addr}: expected HOST:PORT, e.g. 127.0.0.1:8765 (port 0 picks a free one)"
                    ))
                })?;
            if !(a.live_wait.is_finite() && a.live_wait >= 0.0) {
                return Err(InputError(format!(
                    "--live-wait {}: expected a number of seconds >= 0",
                    a.live_wait
                ))
                .into());
            }
            let wait = std::time::Duration::from_secs_f64(a.live_wait);
            let live =
                platoon_cosim::world::Live::start(host, port, views, wait).map_err(InputError)?;
            Some(std::sync::Arc::new(live))
        }
    };
    Ok(platoon_cosim::CosimOptions {
        low_latency: platoon_cosim::fits_low_latency(members, views > 0, batch),
        views,
        live,
        python,
        zenoh_config: a.zenoh_config.clone(),
        gui: a.gui,
        step_timeout: std::time::Duration::from_secs_f64(a.step_timeout),
        start_timeout: std::time::Duration::from_secs(60),
        run_prefix: format!(
            "cosim-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() % 1_000_000_000)
        ),
    })
}
