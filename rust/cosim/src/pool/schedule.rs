//! The transport-free policy of the pool: the [`Worker`] and [`Workers`] a scheduler sees, the
//! batches of runs ([`batches`], [`default_batch`]), and [`schedule`] with its per-worker
//! driver, which hand the batches to the workers as they join, requeue the batch of a worker
//! that went away and end the ensemble on a failure.

use super::InOrder;
use crate::{CosimError, RunResult};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One worker of a pool, as the scheduler sees it.
pub trait Worker: Send {
    fn id(&self) -> &str;
    /// Runs the batch `runs` (0-based positions in the ensemble) to its end: each run's
    /// result, in order, or `Err` when the batch as a whole failed.
    fn run(&mut self, runs: &[usize]) -> Result<Vec<Result<RunResult, CosimError>>, CosimError>;
    /// After a failed batch: whether the worker itself went away (then the batch goes back in
    /// the queue), given a moment to tell.
    fn went_away(&mut self) -> bool;
    /// There is no more work for this worker. It is kept until the ensemble ends, so that it
    /// gets the answer.
    fn finish(&mut self);
}

/// Where a pool's workers come from.
pub trait Workers {
    type W: Worker;
    /// The workers that joined since the last call, waiting up to `wait` for the first one.
    fn arrived(&mut self, wait: Duration) -> Result<Vec<Self::W>, CosimError>;
    /// `Some(why)` once no worker can come any more (every local worker has exited).
    fn exhausted(&mut self) -> Option<String>;
    /// The workers at the end of the schedule, each told there is no more work: the pool
    /// keeps them (and so their answer to a worker still asking) as long as it needs.
    fn retire(&mut self, workers: Vec<Self::W>) {
        drop(workers);
    }
}

/// What the scheduler does with runs and workers.
#[derive(Debug, Clone)]
pub struct Policy {
    /// Put the run of a worker that went away back in the queue (external workers); `false`:
    /// a failing worker of our own is a failure to report, not to hide.
    pub requeue: bool,
    /// Longest time with no worker at all before the ensemble fails.
    pub start_timeout: Duration,
    /// The pool's name, for messages.
    pub pool: String,
}

/// How long the local worker bridges get to exit after the last run.
pub const LINGER: Duration = Duration::from_secs(5);

/// What the ensemble is doing, for progress bars and warnings.
#[derive(Debug, Clone, PartialEq)]
pub enum Progress {
    /// One more run is done: `done` of the ensemble's runs in all.
    Done { done: usize },
    /// The local worker bridge `worker` did not exit cleanly after a clean ensemble (`how`:
    /// still running [`LINGER`] after the last run and stopped, or its exit status): it
    /// should have exited with 0 on being told there is no more work.
    Lingered { worker: String, how: String },
    /// `worker` went away during the batch `runs`, which goes back in the queue.
    Requeued {
        worker: String,
        runs: Vec<usize>,
        why: String,
    },
}

/// The runs `0..runs` in batches of `batch` for one SUMO each, in run order: the first `views`
/// runs (those with world views, which report their own net's coordinates) alone, the others
/// in consecutive groups of `batch` (the last one smaller). A batch's composition depends on
/// `batch` only, never on the workers.
pub fn batches(runs: usize, views: usize, batch: usize) -> Vec<Vec<usize>> {
    let views = views.min(runs);
    let mut out: Vec<Vec<usize>> = (0..views).map(|r| vec![r]).collect();
    let rest: Vec<usize> = (views..runs).collect();
    out.extend(rest.chunks(batch.max(1)).map(<[usize]>::to_vec));
    out
}

/// How many vehicles one SUMO should step at once by default, background traffic included:
/// about where the round trip per step stops dominating and SUMO's own step per vehicle has
/// not yet grown (docs/cosim.md, "Batched ensembles", for the measured optimum).
pub const VEHICLES_PER_SUMO: usize = 1000;

/// The default batch size for `runs` runs of a scene of `members` vehicles per run (the
/// platoon, leader included, and the background traffic of one copy): as many runs as fill
/// [`VEHICLES_PER_SUMO`], spread evenly over the batches that takes (so 300 runs of 11
/// vehicles go in 4 batches of 75, not 90, 90, 90 and 30). It depends on the scenario and the
/// run count only, so the files are the same on any machine and with any number of workers.
pub fn default_batch(members: usize, runs: usize) -> usize {
    let most = (VEHICLES_PER_SUMO / members.max(1)).max(1);
    let count = runs.div_ceil(most).max(1);
    runs.div_ceil(count).max(1)
}

/// Hands the batches of runs to the workers of `pool` as they join, each worker on its own
/// thread, until every run is done or one fails. Finished runs go to `ordered`. Returns the
/// failure that ended the ensemble, if one did.
pub fn schedule<P: Workers>(
    pool: &mut P,
    batches: Vec<Vec<usize>>,
    policy: &Policy,
    ordered: &Mutex<InOrder>,
    progress: &(dyn Fn(Progress) + Sync),
) -> Option<CosimError> {
    let runs = batches.iter().map(Vec::len).sum::<usize>();
    let queue: Mutex<VecDeque<Vec<usize>>> = Mutex::new(batches.into());
    let done = AtomicUsize::new(0);
    let active = AtomicUsize::new(0);
    let failed: Mutex<Option<CosimError>> = Mutex::new(None);
    let retired: Mutex<Vec<P::W>> = Mutex::new(Vec::new());
    let fail = |e: CosimError| {
        failed.lock().expect("lock").get_or_insert(e);
    };
    let over = || failed.lock().expect("lock").is_some() || done.load(Ordering::SeqCst) >= runs;
    std::thread::scope(|scope| {
        let mut last_worker = Instant::now();
        while !over() {
            let joined = match pool.arrived(Duration::from_millis(50)) {
                Ok(w) => w,
                Err(e) => {
                    fail(e);
                    break;
                }
            };
            for mut worker in joined {
                last_worker = Instant::now();
                active.fetch_add(1, Ordering::SeqCst);
                let (queue, done, active, ordered, fail, over, retired) =
                    (&queue, &done, &active, ordered, &fail, &over, &retired);
                scope.spawn(move || {
                    drive(
                        &mut worker,
                        policy,
                        queue,
                        ordered,
                        done,
                        progress,
                        fail,
                        over,
                    );
                    // Kept until the end, so that the worker gets its "no more work" answer.
                    worker.finish();
                    retired.lock().expect("lock").push(worker);
                    active.fetch_sub(1, Ordering::SeqCst);
                });
            }
            if over() {
                break;
            }
            if active.load(Ordering::SeqCst) == 0 {
                if let Some(why) = pool.exhausted() {
                    fail(CosimError::Setup(format!(
                        "every worker bridge exited before the runs were done: {why}"
                    )));
                    break;
                }
                if last_worker.elapsed() > policy.start_timeout {
                    let pool = &policy.pool;
                    fail(CosimError::Setup(format!(
                        "no worker in pool '{pool}' for {:.0} s ({} of {runs} runs done); start workers with `python -m platoon_bridge --connect ENDPOINT --worker --pool {pool}`",
                        policy.start_timeout.as_secs_f64(),
                        done.load(Ordering::SeqCst),
                    )));
                    break;
                }
            }
        }
    });
    pool.retire(retired.into_inner().expect("lock"));
    failed.into_inner().expect("lock")
}

/// Drives one worker: batches from the queue until every run is done or one fails.
#[allow(clippy::too_many_arguments)]
fn drive<W: Worker>(
    worker: &mut W,
    policy: &Policy,
    queue: &Mutex<VecDeque<Vec<usize>>>,
    ordered: &Mutex<InOrder>,
    done: &AtomicUsize,
    progress: &(dyn Fn(Progress) + Sync),
    fail: &(dyn Fn(CosimError) + Sync),
    over: &(dyn Fn() -> bool + Sync),
) {
    while !over() {
        let Some(batch) = queue.lock().expect("lock").pop_front() else {
            // Every run is out; one may come back from a worker that dies.
            std::thread::sleep(Duration::from_millis(10));
            continue;
        };
        match worker.run(&batch) {
            Ok(results) => {
                let mut own_failure = false;
                for (&run, r) in batch.iter().zip(results) {
                    match r {
                        Ok(r) => {
                            if let Err(e) = ordered.lock().expect("lock").add(run, r) {
                                fail(CosimError::Setup(format!("recording: {e}")));
                            }
                            let done = done.fetch_add(1, Ordering::SeqCst) + 1;
                            progress(Progress::Done { done });
                        }
                        // A run that failed on its own: reported, the others of its batch kept.
                        Err(e) => {
                            own_failure = true;
                            fail(e);
                        }
                    }
                }
                if own_failure {
                    return;
                }
            }
            Err(e) if !policy.requeue => {
                fail(e);
                return;
            }
            Err(e) => {
                if worker.went_away() {
                    progress(Progress::Requeued {
                        worker: worker.id().to_string(),
                        runs: batch.clone(),
                        why: e.to_string(),
                    });
                    queue.lock().expect("lock").push_front(batch);
                } else {
                    fail(e);
                }
                return;
            }
        }
    }
}
