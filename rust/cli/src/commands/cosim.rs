//! `platoon cosim`: the SUMO co-simulation. One SUMO run per realisation, the Python bridge
//! spawned and driven in lockstep over Zenoh, every run recorded to MCAP, and the same
//! predicted-against-simulated outputs as `platoon simulate`.

use crate::files::{check_sampling, progress_bar, write_outputs};
use crate::output::ensure_dir;
use crate::InputError;
use anyhow::{Context, Result};
use platoon_cosim::pool::InOrder;
use platoon_cosim::record::Recorder;
use platoon_cosim::CosimError;
use platoon_cosim::{
    open_session, run_on, BridgeProcess, CosimOptions, PoolWatch, RunResult, WorkerHandle,
};
use platoon_experiment::{Prediction, Summary};
use platoon_scenario::Scenario;
use platoon_sim::stats::Moments;
use platoon_sim::{SimResult, TrajectoryRow};
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub struct Args {
    pub runs: usize,
    pub workers: usize,
    pub seed: Option<u64>,
    pub keep: usize,
    pub gui: bool,
    pub zenoh_config: Option<PathBuf>,
    pub python: Option<PathBuf>,
    /// External workers: the pool whose workers (started by hand) take the runs; `None`
    /// spawns `workers` local ones.
    pub pool: Option<String>,
    /// Longest wait for one step's state [s].
    pub step_timeout: f64,
    pub out: PathBuf,
}

/// Median and 99th percentile of a pooled set of per-step times.
#[derive(Debug, serde::Serialize)]
struct Quantiles {
    steps: usize,
    median: f64,
    p99: f64,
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
#[derive(Debug, serde::Serialize)]
struct TimingSummary {
    what: &'static str,
    runs_with_timing: usize,
    round_trip_us: Quantiles,
    sumo_step_us: Quantiles,
    /// The whole step as the bridge sees it: round trip plus SUMO step.
    step_us: Quantiles,
    /// Vehicles (leader included) times steps, over the summed step times.
    vehicle_steps_per_second: f64,
}

fn timing_summary(results: &[RunResult], vehicles: usize) -> Option<TimingSummary> {
    let with: Vec<_> = results.iter().filter_map(|r| r.timing.as_ref()).collect();
    let pooled = |f: fn(&platoon_cosim::Timing) -> &Vec<u64>| -> Vec<u64> {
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
    Some(TimingSummary {
        what: "per step, measured by the bridge: round_trip from encoding state k to holding the decoded command k (Zenoh both ways, both encodings, the controller's work), without the SUMO step; sumo_step: applying the commands, stepping SUMO and reading the state back; step: the two together. Microseconds, wall clock.",
        runs_with_timing: with.len(),
        vehicle_steps_per_second: (vehicles * step.len()) as f64 / total_s,
        round_trip_us: Quantiles::of_ns(rt),
        sumo_step_us: Quantiles::of_ns(st),
        step_us: Quantiles::of_ns(step),
    })
}

/// Sentences for what SUMO did that the linear model does not.
/// One kind of SUMO event for one member in one run: `departures.json`.
#[derive(Debug, serde::Serialize)]
struct RunEvent {
    run: u64,
    kind: &'static str,
    /// 0 is the leader, i the i-th follower.
    vehicle: usize,
    first_step: usize,
    steps: usize,
}

/// Every run's SUMO events (clipped commands, collisions, teleports, missing members), per
/// member with the first step: the facts of each run, in run order.
fn run_events(results: &[RunResult]) -> Vec<RunEvent> {
    let mut out = Vec::new();
    for r in results {
        let d = &r.departures;
        for (kind, list) in [
            ("clipped", &d.clipped),
            ("collided", &d.collided),
            ("teleported", &d.teleported),
            ("missing", &d.missing),
        ] {
            let mut per: BTreeMap<usize, (usize, usize)> = BTreeMap::new();
            for &(k, i) in list {
                let e = per.entry(i).or_insert((k, 0));
                e.0 = e.0.min(k);
                e.1 += 1;
            }
            out.extend(
                per.into_iter()
                    .map(|(vehicle, (first_step, steps))| RunEvent {
                        run: r.run,
                        kind,
                        vehicle,
                        first_step,
                        steps,
                    }),
            );
        }
    }
    out
}

fn departures(results: &[RunResult]) -> Vec<String> {
    let kinds: [(&str, fn(&RunResult) -> &[(usize, usize)]); 4] = [
        (
            "commands clipped (a negative speed, or a vehicle limit applied)",
            |r| &r.departures.clipped,
        ),
        ("collisions", |r| &r.departures.collided),
        ("teleports", |r| &r.departures.teleported),
        ("members missing from the simulation", |r| {
            &r.departures.missing
        }),
    ];
    let mut out = Vec::new();
    for (what, get) in kinds {
        let n: usize = results.iter().map(|r| get(r).len()).sum();
        // The earliest step over all runs.
        let first = results
            .iter()
            .flat_map(|r| get(r).iter().map(move |&(k, i)| (k, r.run, i)))
            .min();
        if let Some((k, run, i)) = first {
            out.push(format!("SUMO departed from the linear model: {n} {what}; the earliest at step {k} (run {run}, vehicle {i})"));
        }
    }
    out
}

pub fn run(s: &Scenario, a: Args) -> Result<Summary> {
    check_sampling(s, a.runs)?;
    if !(a.step_timeout.is_finite() && a.step_timeout > 0.0) {
        return Err(InputError(format!(
            "--step-timeout {}: expected a number of seconds > 0",
            a.step_timeout
        ))
        .into());
    }
    if s.sumo.is_none() {
        return Err(InputError(format!(
            "{}: no [sumo] table: nothing to co-simulate",
            s.path.display()
        ))
        .into());
    }
    let mut s = s.clone();
    if let Some(seed) = a.seed {
        s.seed = seed;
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
    ensure_dir(&a.out)?;
    let opts = CosimOptions {
        low_latency: platoon_cosim::fits_low_latency(s.vehicles.len() + 1),
        python,
        zenoh_config: a.zenoh_config.clone(),
        gui: a.gui,
        step_timeout: Duration::from_secs_f64(a.step_timeout),
        start_timeout: Duration::from_secs(60),
        run_prefix: format!(
            "cosim-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() % 1_000_000_000)
        ),
    };
    let (session, endpoint) = open_session(&opts)?;
    let mcap_path = a.out.join("cosim.mcap");
    let rec = Recorder::create(&mcap_path, &s.source, &s.path, s.step_length)
        .with_context(|| format!("cannot write {}", mcap_path.display()))?;
    let platoon = s.platoon();
    let bar = progress_bar(a.runs, "cosim");
    // Runs go to a pool of worker bridges, each serving run after run (Python, Zenoh and the
    // SUMO library load once per worker): `workers` local ones spawned here, or, with
    // `--external-workers`, whatever workers join the pool through the Zenoh configuration
    // (a router). Each worker that announces itself gets a driver thread. A run whose worker
    // dies goes back in the queue and is done again elsewhere, counted once. Finished runs are
    // recorded in run order (so the files do not depend on the workers), each run's chunk
    // flushed as soon as it and every run before it are done.
    let pool = a.pool.clone().unwrap_or_else(|| opts.run_prefix.clone());
    // The workers spawned here go when this token goes (this process exiting, or killed).
    let _coordinator = platoon_cosim::declare_coordinator(&session, &pool)?;
    let requeue = a.pool.is_some();
    let mut local = Vec::new();
    if a.pool.is_none() {
        for w in 0..a.workers.clamp(1, a.runs) {
            let id = format!("w{w}");
            local.push(BridgeProcess::spawn(
                &endpoint,
                &["--worker", "--once", "--pool", &pool, "--worker-id", &id],
                &opts,
            )?);
        }
    }
    let mut watch = PoolWatch::new(&session, &pool)?;
    let queue: Mutex<VecDeque<usize>> = Mutex::new((0..a.runs).collect());
    let done = AtomicUsize::new(0);
    let active = AtomicUsize::new(0);
    let failed: Mutex<Option<CosimError>> = Mutex::new(None);
    let ordered = Mutex::new(InOrder::new(rec, a.runs));
    let retired: Mutex<Vec<WorkerHandle>> = Mutex::new(Vec::new());
    let fail = |e: CosimError| {
        failed.lock().expect("lock").get_or_insert(e);
    };
    let over = || failed.lock().expect("lock").is_some() || done.load(Ordering::SeqCst) >= a.runs;
    std::thread::scope(|scope| {
        let mut last_worker = Instant::now();
        while !over() {
            for id in watch.arrived(Duration::from_millis(50)) {
                last_worker = Instant::now();
                active.fetch_add(1, Ordering::SeqCst);
                let (s, session, opts, pool) = (&s, &session, &opts, &pool);
                let (queue, done, active, ordered, bar, fail, over, retired) = (
                    &queue, &done, &active, &ordered, &bar, &fail, &over, &retired,
                );
                scope.spawn(move || {
                    drive(
                        s, session, opts, pool, &id, queue, ordered, done, bar, fail, over,
                        retired, requeue,
                    );
                    active.fetch_sub(1, Ordering::SeqCst);
                });
            }
            if over() {
                break;
            }
            // Local workers that all exited before the work was done: say why.
            if !local.is_empty()
                && active.load(Ordering::SeqCst) == 0
                && local.iter_mut().all(|b| b.exited().is_some())
            {
                let why: Vec<String> = local
                    .iter()
                    .map(BridgeProcess::stderr_text)
                    .filter(|t| !t.is_empty())
                    .collect();
                fail(CosimError::Setup(format!(
                    "every worker bridge exited before the runs were done: {}",
                    why.join(" | ")
                )));
                break;
            }
            if active.load(Ordering::SeqCst) == 0 && last_worker.elapsed() > opts.start_timeout {
                fail(CosimError::Setup(format!(
                    "no worker in pool '{pool}' for {:.0} s ({} of {} runs done); start workers with `python -m platoon_bridge --connect ENDPOINT --worker --pool {pool}`",
                    opts.start_timeout.as_secs_f64(),
                    done.load(Ordering::SeqCst),
                    a.runs
                )));
                break;
            }
        }
    });
    // Local workers exit once told there is no more work.
    let t = Instant::now();
    while local.iter_mut().any(|b| b.exited().is_none()) && t.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(10));
    }
    // A worker that stopped on the scene itself (exit::SCENE: a route SUMO cannot drive, a
    // file it cannot load): bad input, said as such.
    let scene_error = local.iter_mut().find_map(|b| {
        (b.exited().and_then(|s| s.code()) == Some(platoon_cosim::platoon_wire::exit::SCENE))
            .then(|| b.stderr_text())
    });
    drop(local);
    drop(retired);
    bar.finish_and_clear();
    drop(session);
    // A failed run ends the ensemble, but the runs completed before it are kept: recorded,
    // compared and reported, with the failed run named, and then the exit is non-zero.
    let failure = failed.into_inner().expect("lock");
    if let (Some(_), Some(why)) = (&failure, scene_error) {
        // Nothing ran: no recording that looks like one.
        drop(ordered);
        let _ = std::fs::remove_file(&mcap_path);
        return Err(InputError(format!(
            "{}: the scene cannot be run: {why}",
            s.path.display()
        ))
        .into());
    }
    let ordered = ordered.into_inner().expect("lock");
    if let Some(e) = failure {
        let (results, rec) = ordered.into_completed()?;
        if results.is_empty() {
            rec.finish()?;
            return Err(e.into());
        }
        let failure = e.to_string();
        let summary = finish(
            &s,
            &a,
            results,
            Some(rec),
            &platoon,
            Some(&failure),
            &mcap_path,
        )?;
        return Err(anyhow::anyhow!(
            "{failure}; the {} completed runs are kept in {} (conclusion there: {})",
            summary.runs,
            a.out.display(),
            summary.conclusion
        ));
    }
    let (results, rec) = ordered.into_done();
    finish(&s, &a, results, Some(rec), &platoon, None, &mcap_path)
}

/// The comparison, the report and the files, from the completed runs; `failure` names a run
/// that failed and is left out.
fn finish(
    s: &Scenario,
    a: &Args,
    results: Vec<RunResult>,
    rec: Option<Recorder>,
    platoon: &platoon_mss::Platoon,
    failure: Option<&str>,
    mcap_path: &Path,
) -> Result<Summary> {
    // The prediction: for a leader driven by SUMO, from its recorded trajectory (the mean
    // over runs; its spread across runs is a broken assumption of the deterministic leader).
    let mut extra = Vec::new();
    let prediction = if matches!(s.leader, platoon_scenario::Leader::Sumo { .. }) {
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
        extra.push("The leader is driven by SUMO: the prediction uses its recorded trajectory (the mean over runs)".to_string());
        if worst > 1e-6 {
            extra.push(format!(
                "Deterministic leader (Lemma 2): the leader's trajectory differs across runs, by up to {worst:.3} m (standard deviation, step {at})"
            ));
        }
        Prediction::with_leader(s, platoon, &mean)
    } else {
        Prediction::of(s, platoon)
    };
    let n = s.vehicles.len();
    // The prediction is the same for every run: one row of means and variances per step.
    let predicted: Vec<(Vec<f64>, Vec<f64>)> = (0..=s.steps)
        .map(|k| {
            (
                (0..n).map(|i| prediction.mean(k, i)).collect(),
                (0..n).map(|i| prediction.variance(k, i)).collect(),
            )
        })
        .collect();
    // (A rebuild from the recording has no recorder: the file is there already.)
    if let Some(mut rec) = rec {
        for r in &results {
            for (k, (mean, var)) in predicted.iter().enumerate() {
                rec.tracking(r.run, k as u64, &r.zeta[k], mean, var)?;
            }
        }
        rec.finish()?;
    }

    // The co-simulated runs as the simulator's statistics, then the shared comparison.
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
        .take(a.keep)
        .flat_map(|r| r.rows.iter().copied())
        .collect();
    let sim = SimResult {
        runs: results.len(),
        steps,
        vehicles: n,
        moments,
        trajectories,
    };
    let outcome = prediction.compare(sim);
    if no_data > 0 {
        extra.push(format!(
            "{no_data} (step, vehicle) points have fewer than two runs with data (members missing in SUMO): they have no simulated statistics (empty in stats.csv) and are left out of the coverage"
        ));
    }
    if let Some(why) = failure {
        extra.push(format!(
            "A run failed and is left out of the statistics: {why}. {} runs completed and are compared here, of {} asked for",
            results.len(),
            a.runs
        ));
    }
    extra.extend(departures(&results));
    let summary = write_outputs(&a.out, s, &outcome, extra)?;
    let events = run_events(&results);
    crate::output::write_atomic(&a.out, "departures.json", |w| {
        serde_json::to_writer_pretty(
            &mut *w,
            &serde_json::json!({
                "what": "per run and member, each kind of SUMO event that the linear model does not have: clipped commands, collisions, teleports, missing members; vehicle 0 is the leader",
                "events": events,
            }),
        )?;
        writeln!(w)
    })?;
    if let Some(t) = timing_summary(&results, s.vehicles.len() + 1) {
        crate::output::write_atomic(&a.out, "timing.json", |w| {
            serde_json::to_writer_pretty(&mut *w, &t)?;
            writeln!(w)
        })?;
        eprintln!(
            "bridge round trip per step (Zenoh both ways and both encodings, without the SUMO step): median {:.0} µs, p99 {:.0} µs over {} steps; SUMO step median {:.0} µs; wrote {}",
            t.round_trip_us.median,
            t.round_trip_us.p99,
            t.round_trip_us.steps,
            t.sumo_step_us.median,
            a.out.join("timing.json").display()
        );
    }
    eprintln!(
        "{}: {} — mean coverage {:.4}, variance coverage {:.4}; {} SUMO runs; wrote {} and {}",
        s.name,
        summary.conclusion,
        summary.mean_coverage,
        summary.variance_coverage,
        results.len(),
        a.out.join("report.html").display(),
        mcap_path.display()
    );
    Ok(summary)
}

/// Drives one worker of the pool: runs from the queue until every run is done. When an
/// external worker dies mid-run (its liveliness token goes), the run goes back in the queue;
/// a local one (`requeue` false) that fails ends the ensemble with the run and step named.
#[allow(clippy::too_many_arguments)]
fn drive(
    s: &Scenario,
    session: &platoon_cosim::zenoh::Session,
    opts: &CosimOptions,
    pool: &str,
    id: &str,
    queue: &Mutex<VecDeque<usize>>,
    ordered: &Mutex<InOrder>,
    done: &AtomicUsize,
    bar: &indicatif::ProgressBar,
    fail: &(dyn Fn(CosimError) + Sync),
    over: &(dyn Fn() -> bool + Sync),
    retired: &Mutex<Vec<WorkerHandle>>,
    requeue: bool,
) {
    let mut worker = match WorkerHandle::new(session, pool, id) {
        Ok(w) => w,
        Err(e) => return fail(e),
    };
    while !over() {
        let Some(run) = queue.lock().expect("lock").pop_front() else {
            // Every run is out; one may come back from a worker that dies.
            std::thread::sleep(Duration::from_millis(10));
            continue;
        };
        match run_on(s, run as u64, session, opts, &mut worker) {
            Ok(r) => {
                if let Err(e) = ordered.lock().expect("lock").add(run, r) {
                    fail(CosimError::Setup(format!("recording: {e}")));
                }
                done.fetch_add(1, Ordering::SeqCst);
                bar.inc(1);
            }
            Err(e) if !requeue => {
                // A worker of our own that dies is a failure to report, not to hide.
                fail(e);
                break;
            }
            Err(e) => {
                // The worker's own token goes a moment after the run's.
                let t = Instant::now();
                while !worker.is_gone() && t.elapsed() < Duration::from_secs(3) {
                    std::thread::sleep(Duration::from_millis(20));
                }
                if worker.is_gone() {
                    bar.suspend(|| {
                        eprintln!(
                            "warning: worker {id} of pool {pool} is gone; run {run} goes back in the queue ({e})"
                        )
                    });
                    queue.lock().expect("lock").push_front(run);
                } else {
                    fail(e);
                }
                break;
            }
        }
    }
    // Kept until the end, so that the worker gets its "no more work" answer.
    worker.finish();
    retired.lock().expect("lock").push(worker);
}

/// `platoon report DIR` for a co-simulation: `stats.csv`, `summary.json`, `analysis.json`,
/// `departures.json` and `report.html` rebuilt from `DIR/cosim.mcap` alone, the same files
/// `platoon cosim` wrote. The scenario is the recorded text, read against the recorded file's
/// folder for its network.
pub fn rebuild(dir: &Path) -> Result<()> {
    let path = dir.join("cosim.mcap");
    let bytes = std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let bad = |why: String| InputError(format!("{}: {why}", path.display()));
    let platoon_cosim::record::Recording { text, file, runs } =
        platoon_cosim::record::read(&bytes).map_err(|e| bad(e.to_string()))?;
    let s = Scenario::parse(&text, &file).map_err(|e| {
        bad(format!(
            "the recorded scenario cannot be read against {} (its network must be where it was): {e}",
            file.display()
        ))
    })?;
    let steps = s.steps + 1;
    let mut results = Vec::new();
    for (
        run,
        platoon_cosim::record::RecordedRun {
            zeta,
            leader,
            departures,
        },
    ) in runs
    {
        if zeta.len() != steps {
            continue; // a run without its tracking messages: not completed
        }
        let start = leader.get(&0).copied().unwrap_or(0.0);
        results.push(RunResult {
            run,
            zeta: zeta.into_values().collect(),
            rows: Vec::new(),
            departures,
            states: Vec::new(),
            commands: Vec::new(),
            leader: (0..steps as u64)
                .map(|k| leader.get(&k).map_or(f64::NAN, |p| p - start))
                .collect(),
            timing: None,
        });
    }
    if results.is_empty() {
        return Err(bad("no completed run in the recording".into()).into());
    }
    let args = Args {
        runs: results.len(),
        workers: 1,
        seed: None,
        keep: 0,
        gui: false,
        zenoh_config: None,
        python: None,
        pool: None,
        step_timeout: 10.0,
        out: dir.to_path_buf(),
    };
    let platoon = s.platoon();
    finish(&s, &args, results, None, &platoon, None, &path).map(|_| ())
}
