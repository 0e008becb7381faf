//! Recording of co-simulation runs to MCAP: chunked, zstd-compressed.
//!
//! Topics, JSON with JSON-schema channels: `/platoon/scenario` (the scenario text, once),
//! `/platoon/state` (what the bridge reported), `/platoon/command` (speeds and channel
//! outcomes), `/platoon/tracking` (the tracking errors with the prediction for that step).
//! For Foxglove, beside them: the world views of the kept runs in Foxglove's protobuf schemas
//! (`/run/<r>/scene`, `/run/<r>/tf`, `/run/<r>/vehicle/<i>/fix`, [`crate::world`]), each kept
//! run's tracking errors on its own topic (`/run/<r>/tracking`, so that one run plots
//! cleanly), and `/ensemble/statistics`: per step, the predicted mean with its ±2σ band and the
//! simulated mean and variance over the runs. Log times are simulation times, so the same
//! scenario and seed give the same payloads. States and commands are recorded run by
//! run, the chunk ended after each whole run ([`crate::pool::InOrder`]), so a crash of this
//! process leaves whole runs; the tracking messages, written at the end, end a chunk every
//! [`FLUSH_EVERY`] messages, so a crash loses at most the last chunk of them.

use platoon_wire::{Command, State};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

pub const FLUSH_EVERY: u64 = 200;

/// The scenario text and file, once per recording.
pub const TOPIC_SCENARIO: &str = "/platoon/scenario";
/// What the bridge reported, per run and step.
pub const TOPIC_STATE: &str = "/platoon/state";
/// Speeds and channel outcomes, per run and step.
pub const TOPIC_COMMAND: &str = "/platoon/command";
/// Tracking errors with the prediction for the step.
pub const TOPIC_TRACKING: &str = "/platoon/tracking";
/// Per step, for every vehicle: the prediction with its ±2σ band and the simulated statistics.
pub const TOPIC_ENSEMBLE: &str = "/ensemble/statistics";
/// Kept run `r`'s tracking errors.
pub fn topic_run_tracking(run: u64) -> String {
    format!("/run/{run}/tracking")
}

/// A kept run's link `i` (into vehicle `i`) where the bridge ran the channel (ns-3).
pub fn topic_run_link(run: u64, link: usize) -> String {
    format!("/run/{run}/link/{link}")
}

/// A JSON schema of an object with the given `(property, type)` pairs (`"number[]"` and
/// `"integer[]"` for arrays).
pub(crate) fn schema(title: &str, props: &[(&str, &str)]) -> Vec<u8> {
    let mut properties = serde_json::Map::new();
    for (name, ty) in props {
        let v: serde_json::Value = match *ty {
            "number[]" => {
                serde_json::json!({"type": "array", "items": {"type": ["number", "null"]}})
            }
            "integer[]" => serde_json::json!({"type": "array", "items": {"type": "integer"}}),
            t => serde_json::json!({"type": t}),
        };
        properties.insert(name.to_string(), v);
    }
    serde_json::to_vec(
        &serde_json::json!({"title": title, "type": "object", "properties": properties}),
    )
    .expect("JSON")
}

pub struct Recorder {
    w: mcap::Writer<BufWriter<File>>,
    state: u16,
    command: u16,
    tracking: u16,
    count: u64,
    step_length: f64,
    /// Runs `0..views` get the world views and their own tracking topic.
    pub views: usize,
    /// Schemas and channels added as their first message comes, by name and topic.
    schemas: BTreeMap<String, u16>,
    channels: BTreeMap<String, u16>,
}

#[derive(Serialize)]
struct EnsembleMsg<'a> {
    step: u64,
    runs: usize,
    predicted_mean: &'a [f64],
    predicted_variance: &'a [f64],
    predicted_lo: &'a [f64],
    predicted_hi: &'a [f64],
    simulated_mean: &'a [f64],
    simulated_variance: &'a [f64],
}

#[derive(Serialize)]
struct StateMsg<'a> {
    run: u64,
    step: u64,
    time: f64,
    position: &'a [f64],
    speed: &'a [f64],
    gap: &'a [f64],
    between: &'a [u32],
    flags: &'a [u8],
    /// The link outcomes of the bridge's ns-3 channel; absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    link: Option<&'a platoon_wire::LinkOutcomes>,
}

#[derive(Serialize)]
struct CommandMsg<'a> {
    run: u64,
    step: u64,
    speed: &'a [f64],
    theta: &'a [u8],
}

#[derive(Serialize)]
struct TrackingMsg<'a> {
    run: u64,
    step: u64,
    zeta: &'a [f64],
    predicted_mean: &'a [f64],
    predicted_variance: &'a [f64],
}

type McapResult<T> = Result<T, mcap::McapError>;

impl Recorder {
    /// A new recording at `path` of the scenario `scenario_text`, read from `scenario_file`
    /// (recorded too, so that `platoon report` can find the scenario's network again).
    pub fn create(
        path: &Path,
        scenario_text: &str,
        scenario_file: &Path,
        step_length: f64,
        seed: u64,
    ) -> McapResult<Self> {
        let file = File::create(path).map_err(mcap::McapError::from)?;
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(256 * 1024))
            .compression_threads(0)
            .profile("")
            .create(BufWriter::new(file))?;
        let none = BTreeMap::new();
        let s_scen = w.add_schema(
            "platoon.Scenario",
            "jsonschema",
            &schema(
                "platoon.Scenario",
                &[("text", "string"), ("file", "string"), ("seed", "integer")],
            ),
        )?;
        let s_state = w.add_schema(
            "platoon.State",
            "jsonschema",
            &schema(
                "platoon.State",
                &[
                    ("run", "integer"),
                    ("step", "integer"),
                    ("time", "number"),
                    ("position", "number[]"),
                    ("speed", "number[]"),
                    ("gap", "number[]"),
                    ("between", "integer[]"),
                    ("flags", "integer[]"),
                    ("link", "object"),
                ],
            ),
        )?;
        let s_cmd = w.add_schema(
            "platoon.Command",
            "jsonschema",
            &schema(
                "platoon.Command",
                &[
                    ("run", "integer"),
                    ("step", "integer"),
                    ("speed", "number[]"),
                    ("theta", "integer[]"),
                ],
            ),
        )?;
        let s_track = w.add_schema(
            "platoon.Tracking",
            "jsonschema",
            &schema(
                "platoon.Tracking",
                &[
                    ("run", "integer"),
                    ("step", "integer"),
                    ("zeta", "number[]"),
                    ("predicted_mean", "number[]"),
                    ("predicted_variance", "number[]"),
                ],
            ),
        )?;
        let scen = w.add_channel(s_scen, TOPIC_SCENARIO, "json", &none)?;
        let state = w.add_channel(s_state, TOPIC_STATE, "json", &none)?;
        let command = w.add_channel(s_cmd, TOPIC_COMMAND, "json", &none)?;
        let tracking = w.add_channel(s_track, TOPIC_TRACKING, "json", &none)?;
        let file = scenario_file.display().to_string();
        // The seed the runs drew from (`--seed` may replace the file's), so that a rebuild
        // from the recording resamples the calibrated test as the run did.
        let msg = serde_json::to_vec(
            &serde_json::json!({"text": scenario_text, "file": file, "seed": seed}),
        )
        .expect("JSON");
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: scen,
                sequence: 0,
                log_time: 0,
                publish_time: 0,
            },
            &msg,
        )?;
        // Channel records live inside chunks: close this one so they survive any crash.
        w.flush()?;
        Ok(Self {
            w,
            state,
            command,
            tracking,
            count: 0,
            step_length,
            views: 0,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
        })
    }

    /// The step length [s]: log times are `step × step_length`.
    pub fn step_length(&self) -> f64 {
        self.step_length
    }

    /// The recording with the world views of runs `0..views`.
    pub fn with_views(self, views: usize) -> Self {
        Self { views, ..self }
    }

    /// The channel of `topic`, added with its schema on first use.
    fn channel_for(
        &mut self,
        topic: &str,
        schema: (&str, &str, &[u8]),
        encoding: &str,
    ) -> McapResult<u16> {
        if let Some(c) = self.channels.get(topic) {
            return Ok(*c);
        }
        let sid = match self.schemas.get(schema.0) {
            Some(id) => *id,
            None => {
                let id = self.w.add_schema(schema.0, schema.1, schema.2)?;
                self.schemas.insert(schema.0.to_string(), id);
                id
            }
        };
        let c = self.w.add_channel(sid, topic, encoding, &BTreeMap::new())?;
        self.channels.insert(topic.to_string(), c);
        Ok(c)
    }

    /// A world view message ([`crate::world`]) of step `step`. Not flushed mid-run, like the
    /// states: a crash leaves whole runs.
    pub fn view(&mut self, step: u64, m: &crate::world::ViewMessage) -> McapResult<()> {
        self.put_message(step, m, false)
    }

    fn put_message(
        &mut self,
        step: u64,
        m: &crate::world::ViewMessage,
        periodic: bool,
    ) -> McapResult<()> {
        let c = self.channel_for(
            &m.topic,
            (&m.schema.name, &m.schema.encoding, &m.schema.data),
            m.encoding,
        )?;
        self.put(c, step, &m.data, periodic)
    }

    /// Kept run `run`'s link outcomes at step `step` (the bridge's ns-3 channel), one topic per
    /// link ([`topic_run_link`]): received, the received power and the antenna distance.
    pub fn run_links(
        &mut self,
        run: u64,
        step: u64,
        l: &platoon_wire::LinkOutcomes,
    ) -> McapResult<()> {
        static SCHEMA: std::sync::LazyLock<Vec<u8>> = std::sync::LazyLock::new(|| {
            schema(
                "platoon.Link",
                &[
                    ("step", "integer"),
                    ("received", "integer"),
                    ("rssi_dbm", "number"),
                    ("distance_m", "number"),
                ],
            )
        });
        for i in 1..l.received.len() {
            let num = |x: f64| x.is_finite().then_some(x);
            let m = crate::world::ViewMessage {
                topic: topic_run_link(run, i),
                schema: foxglove::Schema::new("platoon.Link", "jsonschema", SCHEMA.as_slice()),
                encoding: "json",
                data: serde_json::to_vec(&serde_json::json!({
                    "step": step,
                    "received": l.received[i],
                    "rssi_dbm": num(l.rssi_dbm[i]),
                    "distance_m": num(l.distance_m[i]),
                }))
                .expect("JSON"),
            };
            self.put_message(step, &m, true)?;
        }
        Ok(())
    }

    /// Kept run `run`'s tracking errors at step `step`, on its own topic.
    pub fn run_tracking(&mut self, run: u64, step: u64, zeta: &[f64]) -> McapResult<()> {
        self.put_message(step, &crate::world::run_tracking(run, step, zeta), true)
    }

    /// The ensemble's statistics at step `step`: the prediction (`mean`, `variance`) and the
    /// simulated mean and variance over `runs` runs.
    pub fn ensemble(
        &mut self,
        step: u64,
        runs: usize,
        mean: &[f64],
        variance: &[f64],
        simulated: (&[f64], &[f64]),
    ) -> McapResult<()> {
        static SCHEMA: std::sync::LazyLock<Vec<u8>> = std::sync::LazyLock::new(|| {
            schema(
                "platoon.EnsembleStatistics",
                &[
                    ("step", "integer"),
                    ("runs", "integer"),
                    ("predicted_mean", "number[]"),
                    ("predicted_variance", "number[]"),
                    ("predicted_lo", "number[]"),
                    ("predicted_hi", "number[]"),
                    ("simulated_mean", "number[]"),
                    ("simulated_variance", "number[]"),
                ],
            )
        });
        let c = self.channel_for(
            TOPIC_ENSEMBLE,
            ("platoon.EnsembleStatistics", "jsonschema", &SCHEMA),
            "json",
        )?;
        let band = |sign: f64| -> Vec<f64> {
            mean.iter()
                .zip(variance)
                .map(|(m, v)| m + sign * 2.0 * v.max(0.0).sqrt())
                .collect()
        };
        let (lo, hi) = (band(-1.0), band(1.0));
        let data = serde_json::to_vec(&EnsembleMsg {
            step,
            runs,
            predicted_mean: mean,
            predicted_variance: variance,
            predicted_lo: &lo,
            predicted_hi: &hi,
            simulated_mean: simulated.0,
            simulated_variance: simulated.1,
        })
        .expect("JSON");
        self.put(c, step, &data, true)
    }

    /// Writes one message; `periodic`: also end the chunk every [`FLUSH_EVERY`] messages.
    /// States and commands are not flushed mid-run: the pool ends the chunk after each whole
    /// run, so a crash leaves whole runs (a run larger than a chunk, 256 KiB, may still span
    /// two).
    fn put(&mut self, channel: u16, step: u64, data: &[u8], periodic: bool) -> McapResult<()> {
        let t = (step as f64 * self.step_length * 1e9).round() as u64;
        self.w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: step as u32,
                log_time: t,
                publish_time: t,
            },
            data,
        )?;
        self.count += 1;
        if periodic && self.count.is_multiple_of(FLUSH_EVERY) {
            self.w.flush()?;
        }
        Ok(())
    }

    pub fn state(&mut self, run: u64, s: &State) -> McapResult<()> {
        let m = StateMsg {
            run,
            step: s.seq,
            time: s.time,
            position: &s.position,
            speed: &s.speed,
            gap: &s.gap,
            between: &s.between,
            flags: &s.flags,
            link: s.link.as_ref(),
        };
        let data = serde_json::to_vec(&m).expect("JSON");
        self.put(self.state, s.seq, &data, false)
    }

    pub fn command(&mut self, run: u64, c: &Command) -> McapResult<()> {
        let data = serde_json::to_vec(&CommandMsg {
            run,
            step: c.seq,
            speed: &c.speed,
            theta: &c.theta,
        })
        .expect("JSON");
        self.put(self.command, c.seq, &data, false)
    }

    pub fn tracking(
        &mut self,
        run: u64,
        step: u64,
        zeta: &[f64],
        mean: &[f64],
        variance: &[f64],
    ) -> McapResult<()> {
        let data = Self::tracking_message(run, step, zeta, mean, variance);
        self.put_tracking(step, &data)
    }

    /// The `/platoon/tracking` message of [`Recorder::tracking`], built apart from the
    /// recording (on another thread), for [`Recorder::put_tracking`].
    pub fn tracking_message(
        run: u64,
        step: u64,
        zeta: &[f64],
        mean: &[f64],
        variance: &[f64],
    ) -> Vec<u8> {
        serde_json::to_vec(&TrackingMsg {
            run,
            step,
            zeta,
            predicted_mean: mean,
            predicted_variance: variance,
        })
        .expect("JSON")
    }

    /// Writes a [`Recorder::tracking_message`] of step `step`.
    pub fn put_tracking(&mut self, step: u64, data: &[u8]) -> McapResult<()> {
        self.put(self.tracking, step, data, true)
    }

    /// Ends the current chunk: everything so far survives a crash.
    pub fn flush(&mut self) -> McapResult<()> {
        self.w.flush()
    }

    pub fn finish(mut self) -> McapResult<()> {
        self.w.finish().map(|_| ())
    }
}

/// One run as a recording has it: `ζ` and the leader position by step, and its SUMO events.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordedRun {
    pub zeta: BTreeMap<u64, Vec<f64>>,
    pub leader: BTreeMap<u64, f64>,
    pub departures: crate::Departures,
    /// The link outcomes of the bridge's channel (ns-3), by step, where the states had them.
    pub link: BTreeMap<u64, platoon_wire::LinkOutcomes>,
}

/// What [`read`] gives back of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The scenario text and the file it was read from.
    pub text: String,
    pub file: std::path::PathBuf,
    /// The seed the runs drew from (recordings before it was recorded: `None`, the file's).
    pub seed: Option<u64>,
    pub runs: BTreeMap<u64, RecordedRun>,
}

impl Recording {
    /// Every beacon of the runs whose states carry the link outcomes of all `steps` steps
    /// (`0..=K`), in run, step and link order: the trace the co-simulation wrote, read back.
    pub fn beacons(&self, steps: usize) -> Vec<crate::channel::Beacon> {
        self.each_link(steps, crate::channel::push_beacons)
    }

    /// [`Self::beacons`] over a look-ahead topology ([`crate::channel::push_link_beacons`]:
    /// `counts[i]`, follower `i + 1`'s number of links).
    pub fn link_beacons(&self, steps: usize, counts: &[usize]) -> Vec<crate::channel::Beacon> {
        self.each_link(steps, |out, run, step, l| {
            crate::channel::push_link_beacons(out, run, step, l, counts)
        })
    }

    /// `push(out, run, step, outcomes)` for every step of the runs that hold all `steps`.
    fn each_link(
        &self,
        steps: usize,
        mut push: impl FnMut(&mut Vec<crate::channel::Beacon>, u64, u64, &platoon_wire::LinkOutcomes),
    ) -> Vec<crate::channel::Beacon> {
        let mut out = Vec::new();
        for (run, r) in &self.runs {
            if r.link.len() != steps {
                continue;
            }
            for (step, l) in &r.link {
                push(&mut out, *run, *step, l);
            }
        }
        out
    }

    /// The runs that completed (a tracking message at each of the `steps` steps, `0..=K`), as
    /// the co-simulation returned them: `ζ`, the SUMO events and the leader's trajectory in
    /// the paper's frame (its position less the first). What `platoon report --from-recording`
    /// compares and the Python API's `read_recording` tabulates, read the one way.
    pub fn completed_runs(self, steps: usize) -> Vec<crate::RunResult> {
        let mut results = Vec::new();
        for (run, r) in self.runs {
            if r.zeta.len() != steps {
                continue; // a run without its tracking messages: not completed
            }
            let start = r.leader.get(&0).copied().unwrap_or(0.0);
            results.push(crate::RunResult {
                run,
                zeta: r.zeta.into_values().collect(),
                rows: Vec::new(),
                departures: r.departures,
                states: Vec::new(),
                commands: Vec::new(),
                leader: (0..steps as u64)
                    .map(|k| r.leader.get(&k).map_or(f64::NAN, |p| p - start))
                    .collect(),
                timing: None,
                geometry: None,
            });
        }
        results
    }
}

/// Why a recording cannot be read back.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReadError {
    #[error("not a readable MCAP file: {0}")]
    NotMcap(String),
    #[error("unreadable record: {0}")]
    Record(String),
    #[error("a message is not JSON: {0}")]
    NotJson(String),
    #[error("no {TOPIC_SCENARIO} message with the scenario text and file")]
    NoScenario,
}

/// Reads a recording written by [`Recorder`]: the scenario, and per run the tracking errors,
/// the leader's position and the SUMO events (decoded from the state flags).
pub fn read(bytes: &[u8]) -> Result<Recording, ReadError> {
    let nums = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
            .unwrap_or_default()
    };
    let (mut text, mut file, mut seed) = (None, None, None);
    let mut runs: BTreeMap<u64, RecordedRun> = BTreeMap::new();
    let stream = mcap::MessageStream::new(bytes).map_err(|e| ReadError::NotMcap(e.to_string()))?;
    for m in stream {
        let m = m.map_err(|e| ReadError::Record(e.to_string()))?;
        // The views and the per-run and ensemble topics are for viewers: not read back.
        if ![TOPIC_SCENARIO, TOPIC_TRACKING, TOPIC_STATE].contains(&m.channel.topic.as_str()) {
            continue;
        }
        let v: serde_json::Value =
            serde_json::from_slice(&m.data).map_err(|e| ReadError::NotJson(e.to_string()))?;
        let (run, step) = (
            v["run"].as_u64().unwrap_or(0),
            v["step"].as_u64().unwrap_or(0),
        );
        match m.channel.topic.as_str() {
            TOPIC_SCENARIO => {
                text = v["text"].as_str().map(str::to_string);
                file = v["file"].as_str().map(std::path::PathBuf::from);
                seed = v["seed"].as_u64();
            }
            TOPIC_TRACKING => {
                runs.entry(run)
                    .or_default()
                    .zeta
                    .insert(step, nums(&v["zeta"]));
            }
            TOPIC_STATE => {
                let e = runs.entry(run).or_default();
                if let Some(p0) = nums(&v["position"]).first() {
                    e.leader.insert(step, *p0);
                }
                let flags: Vec<u8> = v["flags"]
                    .as_array()
                    .map(|a| {
                        a.iter()
                            .filter_map(|x| x.as_u64())
                            .map(|x| x as u8)
                            .collect()
                    })
                    .unwrap_or_default();
                e.departures.add(step as usize, &flags);
                if let Some(l) = v.get("link").filter(|l| !l.is_null()) {
                    let l = serde_json::from_value(l.clone())
                        .map_err(|e| ReadError::NotJson(format!("link outcomes: {e}")))?;
                    e.link.insert(step, l);
                }
            }
            _ => {}
        }
    }
    match (text, file) {
        (Some(text), Some(file)) => Ok(Recording {
            text,
            file,
            seed,
            runs,
        }),
        _ => Err(ReadError::NoScenario),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use platoon_wire::{flags, Command, State};

    /// Write a recording, read it back: the scenario, every run's tracking errors, leader
    /// positions and flag events come back as they went in.
    #[test]
    fn a_recording_reads_back_what_was_written() {
        let dir = std::env::temp_dir().join(format!("platoon-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.mcap");
        let mut rec =
            Recorder::create(&path, "name = \"x\"", Path::new("/s/x.toml"), 0.5, 0).unwrap();
        for run in [3u64, 7] {
            for step in 0..4u64 {
                let mut f = vec![0u8; 3];
                if run == 7 && step == 2 {
                    f[1] = flags::CLIPPED | flags::COLLIDED;
                    f[2] = flags::MISSING;
                }
                let st = State {
                    seq: step,
                    run: run as u32,
                    time: 0.5 * step as f64,
                    position: vec![10.0 * step as f64 + run as f64, 1.0, 2.0],
                    speed: vec![1.0; 3],
                    gap: vec![0.0; 3],
                    flags: f,
                    ..State::blank(3)
                };
                rec.state(run, &st).unwrap();
                let cmd = Command {
                    seq: step,
                    run: run as u32,
                    speed: vec![1.0; 3],
                    accel: Vec::new(),
                    theta: vec![1, 1, 0],
                };
                rec.command(run, &cmd).unwrap();
                let z = [step as f64, -(step as f64)];
                rec.tracking(run, step, &z, &[0.0, 0.0], &[1.0, 1.0])
                    .unwrap();
            }
        }
        rec.finish().unwrap();
        let r = read(&std::fs::read(&path).unwrap()).unwrap();
        assert_eq!(r.text, "name = \"x\"");
        assert_eq!(r.file, Path::new("/s/x.toml"));
        assert_eq!(r.runs.keys().copied().collect::<Vec<_>>(), vec![3, 7]);
        for (run, rr) in &r.runs {
            assert_eq!(rr.zeta.len(), 4);
            assert_eq!(rr.zeta[&2], vec![2.0, -2.0]);
            assert_eq!(rr.leader[&3], 30.0 + *run as f64);
        }
        let d = &r.runs[&7].departures;
        assert_eq!(d.clipped, vec![(2, 1)]);
        assert_eq!(d.collided, vec![(2, 1)]);
        assert_eq!(d.missing, vec![(2, 2)]);
        assert!(d.teleported.is_empty());
        assert_eq!(r.runs[&3].departures, crate::Departures::default());
        // Not a recording: said, not a panic.
        assert!(matches!(
            read(b"not mcap"),
            Err(ReadError::NotMcap(_) | ReadError::Record(_))
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
