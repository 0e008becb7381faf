//! The pool's policies that need no transport: runs that finish in any order are recorded
//! and returned in run order, so the files do not depend on the workers; on a failure, the
//! runs completed so far are kept. The pool itself (workers, queue, requeue) is driven by
//! `platoon cosim`.

use crate::record::Recorder;
use crate::RunResult;
use std::collections::BTreeMap;

/// Finished runs, recorded in run order whatever order they finish in.
pub struct InOrder {
    next: usize,
    pending: BTreeMap<usize, RunResult>,
    done: Vec<RunResult>,
    rec: Recorder,
}

impl InOrder {
    pub fn new(rec: Recorder, runs: usize) -> Self {
        Self {
            next: 0,
            pending: BTreeMap::new(),
            done: Vec::with_capacity(runs),
            rec,
        }
    }

    /// Run `run` (0-based position in the ensemble) is finished: it and every finished run
    /// after it with no gap before are recorded, each run's chunk flushed.
    pub fn add(&mut self, run: usize, r: RunResult) -> Result<(), mcap::McapError> {
        self.pending.insert(run, r);
        while let Some(r) = self.pending.remove(&self.next) {
            record(&mut self.rec, &r)?;
            self.rec.flush()?;
            self.done.push(r);
            self.next += 1;
        }
        Ok(())
    }

    /// The runs recorded in order, and the recorder.
    pub fn into_done(self) -> (Vec<RunResult>, Recorder) {
        (self.done, self.rec)
    }

    /// After a failure: every finished run, the ones waiting behind a gap too (recorded
    /// now, in run order), and the recorder.
    pub fn into_completed(mut self) -> Result<(Vec<RunResult>, Recorder), mcap::McapError> {
        for r in std::mem::take(&mut self.pending).into_values() {
            record(&mut self.rec, &r)?;
            self.done.push(r);
        }
        Ok((self.done, self.rec))
    }
}

fn record(rec: &mut Recorder, r: &RunResult) -> Result<(), mcap::McapError> {
    for (k, st) in r.states.iter().enumerate() {
        rec.state(r.run, st)?;
        if let Some(c) = r.commands.get(k) {
            rec.command(r.run, c)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Departures;
    use platoon_wire::{Command, State};
    use std::path::Path;

    fn run(id: u64) -> RunResult {
        let state = |k: u64| State {
            seq: k,
            run: id as u32,
            time: k as f64,
            position: vec![id as f64, 0.0],
            speed: vec![0.0; 2],
            gap: vec![0.0; 2],
            between: vec![0; 2],
            flags: vec![0; 2],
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
                theta: vec![1, 1],
            }],
            leader: vec![0.0; 2],
            timing: None,
        }
    }

    fn recorder(name: &str) -> (Recorder, std::path::PathBuf) {
        let dir = std::env::temp_dir().join(format!("platoon-pool-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.mcap");
        (
            Recorder::create(&path, "x", Path::new("x.toml"), 1.0).unwrap(),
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
        let (done, rec) = o.into_done();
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
}
