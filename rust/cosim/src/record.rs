//! Recording of co-simulation runs to MCAP: chunked, zstd-compressed, JSON messages with
//! JSON-schema channels, which Foxglove plots without plugins.
//!
//! Topics: `/platoon/scenario` (the scenario text, once), `/platoon/state` (what the bridge
//! reported), `/platoon/command` (speeds and channel outcomes), `/platoon/tracking` (the
//! tracking errors with the prediction for that step). Log times are simulation times, so
//! the same scenario and seed give the same payloads. The writer flushes a chunk every
//! [`FLUSH_EVERY`] messages, so a crash of this process loses at most the last chunk.

use platoon_wire::{Command, State};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

pub const FLUSH_EVERY: u64 = 200;

fn schema(title: &str, props: &[(&str, &str)]) -> Vec<u8> {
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
                &[("text", "string"), ("file", "string")],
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
        let scen = w.add_channel(s_scen, "/platoon/scenario", "json", &none)?;
        let state = w.add_channel(s_state, "/platoon/state", "json", &none)?;
        let command = w.add_channel(s_cmd, "/platoon/command", "json", &none)?;
        let tracking = w.add_channel(s_track, "/platoon/tracking", "json", &none)?;
        let file = scenario_file.display().to_string();
        let msg = serde_json::to_vec(&serde_json::json!({"text": scenario_text, "file": file}))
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
        })
    }

    fn put(&mut self, channel: u16, step: u64, data: &[u8]) -> McapResult<()> {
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
        if self.count.is_multiple_of(FLUSH_EVERY) {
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
        };
        let data = serde_json::to_vec(&m).expect("JSON");
        self.put(self.state, s.seq, &data)
    }

    pub fn command(&mut self, run: u64, c: &Command) -> McapResult<()> {
        let data = serde_json::to_vec(&CommandMsg {
            run,
            step: c.seq,
            speed: &c.speed,
            theta: &c.theta,
        })
        .expect("JSON");
        self.put(self.command, c.seq, &data)
    }

    pub fn tracking(
        &mut self,
        run: u64,
        step: u64,
        zeta: &[f64],
        mean: &[f64],
        variance: &[f64],
    ) -> McapResult<()> {
        let data = serde_json::to_vec(&TrackingMsg {
            run,
            step,
            zeta,
            predicted_mean: mean,
            predicted_variance: variance,
        })
        .expect("JSON");
        self.put(self.tracking, step, &data)
    }

    /// Ends the current chunk: everything so far survives a crash.
    pub fn flush(&mut self) -> McapResult<()> {
        self.w.flush()
    }

    pub fn finish(mut self) -> McapResult<()> {
        self.w.finish().map(|_| ())
    }
}
