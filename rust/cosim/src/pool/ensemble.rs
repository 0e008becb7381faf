//! The pool over Zenoh: the options and result of an ensemble, the Zenoh pool and worker that
//! implement the scheduler's [`Workers`] and [`Worker`], [`run_ensemble`] which runs the
//! policy of [`schedule`] on them, and [`InOrder`], which records finished runs in run order.

use super::schedule::{batches, schedule, Policy, Progress, Worker, Workers, LINGER};
use crate::lockstep::{
    declare_coordinator, open_session, run_batch_on, run_on, BridgeProcess, PoolWatch, WorkerHandle,
};
use crate::record::Recorder;
use crate::{CosimError, CosimOptions, Cosimulated, RunResult};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// An ensemble of co-simulated runs.
#[derive(Debug, Clone)]
pub struct EnsembleOptions {
    pub runs: usize,
    /// Runs one SUMO steps together (`--batch B`, [`default_batch`](super::default_batch) unless given); 1 runs
    /// every run alone on the scene's own net.
    pub batch: usize,
    /// Local worker bridges to spawn (at most `runs`); ignored with `external_pool`.
    pub workers: usize,
    /// The pool whose workers (started by hand, reached through the Zenoh configuration) take
    /// the runs; `None` spawns `workers` local ones.
    pub external_pool: Option<String>,
    pub cosim: CosimOptions,
    /// Where the MCAP recording goes.
    pub recording: PathBuf,
}

/// The runs of an ensemble, in run order, recorded (states and commands; the recorder is
/// still open for the tracking errors beside the prediction, [`crate::compare::record_run`] and [`crate::compare::record_ensemble`]).
pub struct Ensemble {
    pub results: Vec<RunResult>,
    pub recorder: Recorder,
    /// The failure that ended the ensemble early; `results` are the runs completed before it.
    pub failure: Option<CosimError>,
}

/// The Zenoh pool: local bridges spawned for it, or external workers that join it.
struct ZenohPool<'a> {
    batched: bool,
    s: &'a dyn Cosimulated,
    session: &'a zenoh::Session,
    opts: &'a CosimOptions,
    pool: String,
    watch: PoolWatch,
    local: Vec<BridgeProcess>,
    /// The workers the schedule is done with. Their `next` queryables must outlive the local
    /// bridges: a worker that asks for its next run after the schedule ended gets "no more
    /// work" only from them (dropped at once, it got no answer and was killed after 5 s).
    retired: Vec<ZenohWorker<'a>>,
}

struct ZenohWorker<'a> {
    s: &'a dyn Cosimulated,
    session: &'a zenoh::Session,
    opts: &'a CosimOptions,
    handle: WorkerHandle,
    /// Batches of the ensemble go to one SUMO on copies of the net (`batch > 1`), even a
    /// last batch of one run, so that every run sees the same copies whatever the run count.
    batched: bool,
}

impl Worker for ZenohWorker<'_> {
    fn id(&self) -> &str {
        &self.handle.id
    }

    fn run(&mut self, runs: &[usize]) -> Result<Vec<Result<RunResult, CosimError>>, CosimError> {
        match runs {
            [run] if !self.batched || *run < self.opts.views => Ok(vec![run_on(
                self.s,
                *run as u64,
                self.session,
                self.opts,
                &mut self.handle,
            )]),
            _ => {
                let ids: Vec<u64> = runs.iter().map(|&r| r as u64).collect();
                run_batch_on(self.s, &ids, self.session, self.opts, &mut self.handle)
            }
        }
    }

    fn went_away(&mut self) -> bool {
        // The worker's own token goes a moment after the run's.
        let t = Instant::now();
        while !self.handle.is_gone() && t.elapsed() < Duration::from_secs(3) {
            std::thread::sleep(Duration::from_millis(20));
        }
        self.handle.is_gone()
    }

    fn finish(&mut self) {
        self.handle.finish();
    }
}

impl<'a> Workers for ZenohPool<'a> {
    type W = ZenohWorker<'a>;

    fn arrived(&mut self, wait: Duration) -> Result<Vec<Self::W>, CosimError> {
        self.watch
            .arrived(wait)
            .into_iter()
            .map(|id| {
                Ok(ZenohWorker {
                    batched: self.batched,
                    s: self.s,
                    session: self.session,
                    opts: self.opts,
                    handle: WorkerHandle::new(self.session, &self.pool, &id)?,
                })
            })
            .collect()
    }

    fn retire(&mut self, workers: Vec<Self::W>) {
        self.retired.extend(workers);
    }

    fn exhausted(&mut self) -> Option<String> {
        if self.local.is_empty() || self.local.iter_mut().any(|b| b.exited().is_none()) {
            return None;
        }
        let why: Vec<String> = self
            .local
            .iter()
            .map(BridgeProcess::stderr_text)
            .filter(|t| !t.is_empty())
            .collect();
        Some(why.join(" | "))
    }
}

/// Runs an ensemble of `o.runs` co-simulated runs of `s` on worker bridges, each serving run
/// after run (Python, Zenoh and the SUMO library load once per worker). Each worker that
/// announces itself gets a driver thread; a run whose external worker dies goes back in the
/// queue and is done again elsewhere, counted once. Finished runs are recorded in run order,
/// each run's chunk ended as soon as it and every run before it are done.
///
/// A worker that stops on the scene itself is [`CosimError::Scene`], and nothing is
/// recorded. A failure after some runs completed is returned in [`Ensemble::failure`] with
/// those runs; with none completed, it is the error.
pub fn run_ensemble(
    s: &dyn Cosimulated,
    o: &EnsembleOptions,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Ensemble, CosimError> {
    let opts = &o.cosim;
    let (session, endpoint) = open_session(opts)?;
    let rec = Recorder::create(
        &o.recording,
        s.source(),
        s.path(),
        s.step_length(),
        s.seed(),
    )
    .map(|r| r.with_views(o.cosim.views))
    .map_err(|e| CosimError::Setup(format!("cannot write {}: {e}", o.recording.display())))?;
    let pool = o
        .external_pool
        .clone()
        .unwrap_or_else(|| opts.run_prefix.clone());
    // The workers spawned here go when this token goes (this process exiting, or killed).
    let coordinator = declare_coordinator(&session, &pool)?;
    let mut local = Vec::new();
    if o.external_pool.is_none() {
        for w in 0..o.workers.clamp(1, o.runs.max(1)) {
            let id = format!("w{w}");
            local.push(BridgeProcess::spawn(
                &endpoint,
                &["--worker", "--once", "--pool", &pool, "--worker-id", &id],
                opts,
            )?);
        }
    }
    let policy = Policy {
        requeue: o.external_pool.is_some(),
        start_timeout: opts.start_timeout,
        pool: pool.clone(),
    };
    let mut zp = ZenohPool {
        batched: o.batch > 1,
        s,
        session: &session,
        opts,
        watch: PoolWatch::new(&session, &pool)?,
        pool,
        local,
        retired: Vec::new(),
    };
    let ordered = Mutex::new(InOrder::new(rec, o.runs));
    let work = batches(o.runs, opts.views, o.batch);
    let failure = schedule(&mut zp, work, &policy, &ordered, progress);
    // Local workers exit once told there is no more work; one that does not is said, then
    // stopped (when `zp` goes).
    let t = Instant::now();
    while zp.local.iter_mut().any(|b| b.exited().is_none()) && t.elapsed() < LINGER {
        std::thread::sleep(Duration::from_millis(10));
    }
    // After a clean ensemble, every local worker has exited with 0 by now: one that has not,
    // or did otherwise, is said (it is a fault of the pool, not of a run).
    for (w, b) in zp
        .local
        .iter_mut()
        .enumerate()
        .filter(|_| failure.is_none())
    {
        let how = match b.exited() {
            None => format!(
                "was still running {} s after the last run, and was stopped",
                LINGER.as_secs()
            ),
            Some(st) if !st.success() => {
                format!("ended with {st} after the last run: {}", b.stderr_text())
            }
            Some(_) => continue,
        };
        progress(Progress::Lingered {
            worker: format!("w{w}"),
            how,
        });
    }
    // A run that failed because its worker died: what the worker said last goes with it (a
    // Python traceback, an ns-3 assertion), so that the failure explains itself.
    let failure = failure.map(|f| match f {
        CosimError::Run {
            run,
            run_id,
            step,
            message,
        } => {
            let said: Vec<String> = zp
                .local
                .iter_mut()
                .filter_map(|b| {
                    let died = b.exited().is_some_and(|st| !st.success());
                    let t = b.stderr_text();
                    (died && !t.is_empty()).then_some(t)
                })
                .collect();
            let message = match said.as_slice() {
                [] => message,
                [t, ..] => {
                    let tail: Vec<&str> = t.lines().rev().take(12).collect();
                    let tail: Vec<&str> = tail.into_iter().rev().collect();
                    format!("{message}; the worker said:\n{}", tail.join("\n"))
                }
            };
            CosimError::Run {
                run,
                run_id,
                step,
                message,
            }
        }
        other => other,
    });
    let scene = zp.local.iter_mut().enumerate().find_map(|(w, b)| {
        (b.exited().and_then(|s| s.code()) == Some(platoon_wire::exit::SCENE)).then(|| {
            CosimError::Scene {
                worker: format!("w{w}"),
                stderr: b.stderr_text(),
            }
        })
    });
    drop(zp);
    drop(coordinator);
    drop(session);
    let ordered = ordered.into_inner().expect("lock");
    match (failure, scene) {
        (Some(_), Some(scene)) => {
            // Nothing ran: no recording that looks like one.
            drop(ordered);
            let _ = std::fs::remove_file(&o.recording);
            Err(scene)
        }
        (Some(e), None) => {
            let (results, recorder) = ordered
                .into_completed()
                .map_err(|e| CosimError::Setup(format!("recording: {e}")))?;
            if results.is_empty() {
                recorder
                    .finish()
                    .map_err(|e| CosimError::Setup(format!("recording: {e}")))?;
                return Err(e);
            }
            Ok(Ensemble {
                results,
                recorder,
                failure: Some(e),
            })
        }
        (None, _) => {
            let (results, recorder) = ordered
                .into_done()
                .map_err(|e| CosimError::Setup(format!("recording: {e}")))?;
            Ok(Ensemble {
                results,
                recorder,
                failure: None,
            })
        }
    }
}

/// Finished runs, recorded in run order whatever order they finish in.
///
/// The recording (JSON and zstd, a tenth of a second per batch of 75 runs) is done on a thread
/// of its own, so that a worker's driver hands the worker its next batch at once instead of
/// leaving SUMO idle while the last batch is written. The recorder thread gets the runs in run
/// order and writes them one after another, as before: the file does not depend on it.
pub struct InOrder {
    next: usize,
    pending: BTreeMap<usize, RunResult>,
    /// To the recorder thread; `None` once it is told to end.
    to_writer: Option<std::sync::mpsc::Sender<RunResult>>,
    writer: Option<std::thread::JoinHandle<Written>>,
    /// Set by the recorder thread when a write failed, so that the next [`InOrder::add`] says so.
    failed: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

/// What the recorder thread gives back: the runs it was sent, in order, the recorder, and the
/// first write that failed (the runs after it are kept, not recorded).
struct Written {
    done: Vec<RunResult>,
    rec: Recorder,
    error: Option<String>,
}

impl InOrder {
    pub fn new(rec: Recorder, runs: usize) -> Self {
        let (tx, rx) = std::sync::mpsc::channel::<RunResult>();
        let failed = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = failed.clone();
        let writer = std::thread::spawn(move || {
            let mut w = Written {
                done: Vec::with_capacity(runs),
                rec,
                error: None,
            };
            for r in rx {
                if w.error.is_none() {
                    if let Err(e) = record(&mut w.rec, &r).and_then(|()| w.rec.flush()) {
                        w.error = Some(e.to_string());
                        flag.store(true, std::sync::atomic::Ordering::SeqCst);
                    }
                }
                w.done.push(r);
            }
            w
        });
        Self {
            next: 0,
            pending: BTreeMap::new(),
            to_writer: Some(tx),
            writer: Some(writer),
            failed,
        }
    }

    /// Run `run` (0-based position in the ensemble) is finished: it and every finished run
    /// after it with no gap before go to the recorder thread, which records each and flushes
    /// its chunk. An error if a write has failed.
    pub fn add(&mut self, run: usize, r: RunResult) -> Result<(), String> {
        self.pending.insert(run, r);
        while let Some(r) = self.pending.remove(&self.next) {
            self.send(r);
            self.next += 1;
        }
        if self.failed.load(std::sync::atomic::Ordering::SeqCst) {
            return Err("a write to the recording failed".into());
        }
        Ok(())
    }

    fn send(&self, r: RunResult) {
        if let Some(tx) = &self.to_writer {
            // The thread ends only when told to (`finish`): the send cannot fail.
            let _ = tx.send(r);
        }
    }

    /// Waits for the recorder thread to write what it was sent.
    fn finish(mut self) -> Result<(Vec<RunResult>, Recorder), String> {
        self.to_writer = None;
        let w = self
            .writer
            .take()
            .expect("joined once")
            .join()
            .map_err(|_| "the recorder thread panicked".to_string())?;
        match w.error {
            Some(e) => Err(e),
            None => Ok((w.done, w.rec)),
        }
    }

    /// The runs recorded in order, and the recorder.
    pub fn into_done(self) -> Result<(Vec<RunResult>, Recorder), String> {
        self.finish()
    }

    /// After a failure: every finished run, the ones waiting behind a gap too (recorded
    /// now, in run order), and the recorder.
    pub fn into_completed(mut self) -> Result<(Vec<RunResult>, Recorder), String> {
        for r in std::mem::take(&mut self.pending).into_values() {
            self.send(r);
        }
        self.finish()
    }
}

impl Drop for InOrder {
    /// Dropped unfinished (an ensemble that recorded nothing worth keeping): the thread ends
    /// before the caller removes its file.
    fn drop(&mut self) {
        self.to_writer = None;
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

fn record(rec: &mut Recorder, r: &RunResult) -> Result<(), mcap::McapError> {
    for (k, st) in r.states.iter().enumerate() {
        rec.state(r.run, st)?;
        if let Some(c) = r.commands.get(k) {
            rec.command(r.run, c)?;
        }
    }
    if (r.run as usize) < rec.views {
        if let Some(g) = &r.geometry {
            for m in crate::world::run_views(r, g, rec.step_length()) {
                rec.view(m.0, &m.1)?;
            }
        }
    }
    Ok(())
}
