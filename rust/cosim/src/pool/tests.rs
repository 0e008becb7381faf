//! The scheduler with a fake transport, and the recording in run order.

use super::*;
use crate::record::Recorder;
use crate::{CosimError, Departures, RunResult};
use platoon_wire::{Command, State};
use std::path::Path;
use std::sync::Mutex;
use std::time::Duration;

fn run(id: u64) -> RunResult {
    let state = |k: u64| State {
        seq: k,
        run: id as u32,
        time: k as f64,
        position: vec![id as f64, 0.0],
        speed: vec![0.0; 2],
        gap: vec![0.0; 2],
        ..State::blank(2)
    };
    RunResult {
        run: id,
        zeta: vec![vec![id as f64]; 2],
        rows: Vec::new(),
        departures: Departures::default(),
        states: vec![state(0), state(1)],
        commands: vec![Command {
            seq: 0,
            run: id as u32,
            speed: vec![1.0; 2],
            accel: Vec::new(),
            theta: vec![1, 1],
        }],
        leader: vec![0.0; 2],
        timing: None,
        geometry: None,
    }
}

fn recorder(name: &str) -> (Recorder, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("platoon-pool-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("t.mcap");
    (
        Recorder::create(&path, "x", Path::new("x.toml"), 1.0, 0).unwrap(),
        path,
    )
}

/// The order the recording holds the runs in, from its state messages.
fn recorded_runs(path: &Path) -> Vec<u64> {
    let r = crate::record::read(&std::fs::read(path).unwrap()).unwrap();
    let mut order = Vec::new();
    for m in mcap::MessageStream::new(&std::fs::read(path).unwrap()).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == crate::record::TOPIC_STATE {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let run = v["run"].as_u64().unwrap();
            if order.last() != Some(&run) {
                order.push(run);
            }
        }
    }
    assert_eq!(r.runs.len(), order.len());
    order
}

#[test]
fn runs_finishing_out_of_order_are_recorded_in_order() {
    let (rec, path) = recorder("order");
    let mut o = InOrder::new(rec, 4);
    for id in [2u64, 0, 3, 1] {
        o.add(id as usize, run(id)).unwrap();
    }
    let (done, rec) = o.into_done().unwrap();
    rec.finish().unwrap();
    assert_eq!(
        done.iter().map(|r| r.run).collect::<Vec<_>>(),
        vec![0, 1, 2, 3]
    );
    assert_eq!(recorded_runs(&path), vec![0, 1, 2, 3]);
}

#[test]
fn after_a_failure_the_completed_runs_are_kept_in_order() {
    let (rec, path) = recorder("failed");
    let mut o = InOrder::new(rec, 5);
    // Run 1 failed: 0 is recorded at once, 3 and 2 wait behind the gap.
    for id in [3u64, 0, 2] {
        o.add(id as usize, run(id)).unwrap();
    }
    let (done, rec) = o.into_completed().unwrap();
    rec.finish().unwrap();
    assert_eq!(
        done.iter().map(|r| r.run).collect::<Vec<_>>(),
        vec![0, 2, 3]
    );
    assert_eq!(recorded_runs(&path), vec![0, 2, 3]);
}

/// When a fake worker's run fails.
#[derive(Clone, Copy, PartialEq)]
enum Fail {
    Never,
    /// Its first batch, whichever batch that is.
    FirstRun,
    /// The batch with this run, as a whole.
    At(usize),
    /// This run alone, the rest of its batch done.
    OnItsOwn(usize),
}

/// A fake transport: workers that serve runs from a script, with no Zenoh and no SUMO.
struct Fake {
    id: String,
    fail: Fail,
    /// Whether the worker is gone after its failed run (it died) or still there.
    dies: bool,
    started: usize,
    ran: std::sync::Arc<Mutex<Vec<(String, usize)>>>,
    gone: bool,
    finished: bool,
}

impl Worker for Fake {
    fn id(&self) -> &str {
        &self.id
    }
    fn run(&mut self, runs: &[usize]) -> Result<Vec<Result<RunResult, CosimError>>, CosimError> {
        self.started += 1;
        let r = runs[0];
        // Batches take different times, so that they finish out of order.
        std::thread::sleep(Duration::from_millis(5 + (r as u64 * 7) % 5));
        let fails = match self.fail {
            Fail::Never | Fail::OnItsOwn(_) => false,
            Fail::FirstRun => self.started == 1,
            Fail::At(x) => runs.contains(&x),
        };
        if fails {
            self.gone = self.dies;
            return Err(CosimError::Run {
                run: r as u64,
                run_id: format!("x-{r}"),
                step: 3,
                message: "the bridge is gone".into(),
            });
        }
        Ok(runs
            .iter()
            .map(|&r| {
                if self.fail == Fail::OnItsOwn(r) {
                    return Err(CosimError::Run {
                        run: r as u64,
                        run_id: format!("x-{r}"),
                        step: 5,
                        message: "bad state message".into(),
                    });
                }
                self.ran.lock().unwrap().push((self.id.clone(), r));
                Ok(run(r as u64))
            })
            .collect())
    }
    fn went_away(&mut self) -> bool {
        self.gone
    }
    fn finish(&mut self) {
        self.finished = true;
    }
}

struct FakePool {
    /// Workers still to join, one per call to `arrived`.
    joining: Vec<Fake>,
    exhausted: Option<String>,
}

impl Workers for FakePool {
    type W = Fake;
    fn arrived(&mut self, _wait: Duration) -> Result<Vec<Fake>, CosimError> {
        Ok(self.joining.pop().into_iter().collect())
    }
    fn exhausted(&mut self) -> Option<String> {
        self.exhausted.clone()
    }
}

fn fake(
    id: &str,
    fail: Fail,
    dies: bool,
    ran: &std::sync::Arc<Mutex<Vec<(String, usize)>>>,
) -> Fake {
    Fake {
        id: id.into(),
        fail,
        dies,
        started: 0,
        ran: ran.clone(),
        gone: false,
        finished: false,
    }
}

fn policy(requeue: bool) -> Policy {
    Policy {
        requeue,
        start_timeout: Duration::from_secs(5),
        pool: "p".into(),
    }
}

#[test]
fn a_run_whose_worker_dies_is_requeued_and_counted_once_in_run_order() {
    let ran = std::sync::Arc::new(Mutex::new(Vec::new()));
    let mut pool = FakePool {
        // "a" joins first, then "b", which dies during the first run it takes.
        joining: vec![
            fake("b", Fail::FirstRun, true, &ran),
            fake("a", Fail::Never, false, &ran),
        ],
        exhausted: None,
    };
    let (rec, path) = recorder("requeue");
    let ordered = Mutex::new(InOrder::new(rec, 8));
    let events = Mutex::new(Vec::new());
    // In batches of two: the dying worker loses both runs of its batch.
    let failure = schedule(&mut pool, batches(8, 0, 2), &policy(true), &ordered, &|p| {
        events.lock().unwrap().push(p)
    });
    assert!(failure.is_none(), "{failure:?}");
    let (done, rec) = ordered.into_inner().unwrap().into_done().unwrap();
    rec.finish().unwrap();
    assert_eq!(
        done.iter().map(|r| r.run).collect::<Vec<_>>(),
        (0..8).collect::<Vec<_>>()
    );
    assert_eq!(recorded_runs(&path), (0..8).collect::<Vec<_>>());
    let events = events.into_inner().unwrap();
    let requeued: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            Progress::Requeued { worker, runs, why } => Some((worker, runs, why)),
            _ => None,
        })
        .collect();
    assert_eq!(requeued.len(), 1, "{events:?}");
    let (worker, lost, why) = &requeued[0];
    assert_eq!(*worker, "b");
    assert_eq!(lost.len(), 2);
    assert_eq!(lost[1], lost[0] + 1);
    assert_eq!(
        *why,
        &format!(
            "run {} (x-{}): step 3: the bridge is gone",
            lost[0], lost[0]
        )
    );
    // Every run completed exactly once; the lost one by the worker that stayed.
    let mut ran = ran.lock().unwrap().clone();
    ran.sort_by_key(|(_, r)| *r);
    assert_eq!(
        ran.iter().map(|(_, r)| *r).collect::<Vec<_>>(),
        (0..8).collect::<Vec<_>>()
    );
    assert!(ran.iter().all(|(w, _)| w == "a"));
    // The progress counts each run once, up to 8.
    let counts: Vec<usize> = events
        .iter()
        .filter_map(|e| match e {
            Progress::Done { done } => Some(*done),
            _ => None,
        })
        .collect();
    assert_eq!(counts, (1..=8).collect::<Vec<_>>());
}

#[test]
fn a_failing_local_worker_ends_the_ensemble_and_keeps_the_completed_runs() {
    let ran = std::sync::Arc::new(Mutex::new(Vec::new()));
    // Without requeueing, even a worker that went away is a failure, reported.
    let mut pool = FakePool {
        joining: vec![fake("w0", Fail::At(2), true, &ran)],
        exhausted: None,
    };
    let (rec, path) = recorder("local");
    let ordered = Mutex::new(InOrder::new(rec, 6));
    let failure = schedule(
        &mut pool,
        batches(6, 0, 1),
        &policy(false),
        &ordered,
        &|_| {},
    );
    let failure = failure.expect("the run failed");
    assert!(failure.to_string().starts_with("run 2 "), "{failure}");
    let (done, rec) = ordered.into_inner().unwrap().into_completed().unwrap();
    rec.finish().unwrap();
    assert_eq!(done.iter().map(|r| r.run).collect::<Vec<_>>(), vec![0, 1]);
    assert_eq!(recorded_runs(&path), vec![0, 1]);
}

#[test]
fn a_run_that_fails_on_its_own_keeps_the_other_runs_of_its_batch() {
    let ran = std::sync::Arc::new(Mutex::new(Vec::new()));
    let mut pool = FakePool {
        joining: vec![fake("w0", Fail::OnItsOwn(3), false, &ran)],
        exhausted: None,
    };
    let (rec, path) = recorder("own");
    let ordered = Mutex::new(InOrder::new(rec, 6));
    let failure = schedule(
        &mut pool,
        batches(6, 0, 2),
        &policy(true),
        &ordered,
        &|_| {},
    );
    let failure = failure.expect("run 3 failed");
    assert!(failure.to_string().starts_with("run 3 "), "{failure}");
    let (done, rec) = ordered.into_inner().unwrap().into_completed().unwrap();
    rec.finish().unwrap();
    // Run 2, in the same batch as 3, is kept; nothing is requeued.
    assert_eq!(
        done.iter().map(|r| r.run).collect::<Vec<_>>(),
        vec![0, 1, 2]
    );
    assert_eq!(recorded_runs(&path), vec![0, 1, 2]);
}

#[test]
fn batches_are_consecutive_runs_after_the_runs_with_views() {
    assert_eq!(
        batches(7, 2, 3),
        vec![vec![0], vec![1], vec![2, 3, 4], vec![5, 6]]
    );
    assert_eq!(batches(3, 0, 1), vec![vec![0], vec![1], vec![2]]);
    assert_eq!(batches(2, 5, 4), vec![vec![0], vec![1]]);
    assert_eq!(batches(0, 0, 4), Vec::<Vec<usize>>::new());
    // About 1,000 vehicles a SUMO, the batches even.
    assert_eq!(default_batch(11, 300), 75);
    assert_eq!(default_batch(11, 30), 30);
    assert_eq!(default_batch(1001, 10), 1);
    assert_eq!(default_batch(6, 1000), 143);
    for (m, r) in [(3, 17), (11, 300), (50, 999), (2, 1)] {
        let b = default_batch(m, r);
        assert!(
            b * m <= VEHICLES_PER_SUMO.max(m) && b <= r.max(1),
            "{m} {r} {b}"
        );
    }
}

#[test]
fn a_run_that_fails_with_its_worker_still_there_is_not_requeued() {
    let ran = std::sync::Arc::new(Mutex::new(Vec::new()));
    let mut pool = FakePool {
        joining: vec![fake("a", Fail::At(1), false, &ran)],
        exhausted: None,
    };
    let (rec, _) = recorder("stays");
    let ordered = Mutex::new(InOrder::new(rec, 4));
    let failure = schedule(
        &mut pool,
        batches(4, 0, 1),
        &policy(true),
        &ordered,
        &|_| {},
    );
    assert!(failure.expect("fails").to_string().starts_with("run 1 "));
}

#[test]
fn workers_that_all_exit_or_never_come_are_a_setup_error() {
    let (rec, _) = recorder("exhausted");
    let ordered = Mutex::new(InOrder::new(rec, 3));
    let mut pool = FakePool {
        joining: vec![],
        exhausted: Some("ModuleNotFoundError: libsumo".into()),
    };
    let e = schedule(
        &mut pool,
        batches(3, 0, 1),
        &policy(false),
        &ordered,
        &|_| {},
    )
    .expect("fails");
    assert_eq!(
        e.to_string(),
        "every worker bridge exited before the runs were done: ModuleNotFoundError: libsumo"
    );
    let (rec, _) = recorder("timeout");
    let ordered = Mutex::new(InOrder::new(rec, 3));
    let mut pool = FakePool {
        joining: vec![],
        exhausted: None,
    };
    let p = Policy {
        start_timeout: Duration::from_millis(200),
        ..policy(true)
    };
    let e = schedule(&mut pool, batches(3, 0, 1), &p, &ordered, &|_| {}).expect("fails");
    assert!(
        e.to_string()
            .starts_with("no worker in pool 'p' for 0 s (0 of 3 runs done)"),
        "{e}"
    );
}
