//! The world views of a co-simulated run in Foxglove's well-known schemas (the `foxglove`
//! crate, protobuf): the road and the platoon in 3D (`foxglove.SceneUpdate`), a frame per
//! member (`foxglove.FrameTransforms`) and, where the net is geo-referenced, each member on the
//! map (`foxglove.LocationFix`). They are built from the bridge's world geometry (wire version
//! 2), recorded for the kept runs under `/run/<r>/` ([`crate::record`]) and streamed by
//! `cosim --live` ([`Live`]).
//!
//! Frames: `world` is SUMO's network frame (x east, y north, metres); member `i` of run `r`
//! has the frame `run<r>/vehicle<i>` at the centre of its footprint, x forward.

use foxglove::messages::{
    line_primitive, location_fix, Color, CubePrimitive, FrameTransform, FrameTransforms,
    LinePrimitive, LocationFix, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, TextPrimitive,
    Timestamp, Vector3,
};
use foxglove::Encode;
use platoon_wire::{Geometry, State};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

/// SUMO's network frame.
pub const FRAME_WORLD: &str = "world";
/// Height of the members' boxes [m] (SUMO has no height for the 2D model).
pub const BOX_HEIGHT: f64 = 1.5;

/// `/run/<r>/scene`: the road (in the first message) and the platoon, every step.
pub fn topic_scene(run: u64) -> String {
    format!("/run/{run}/scene")
}
/// `/run/<r>/tf`: the members' frames, every step.
pub fn topic_transforms(run: u64) -> String {
    format!("/run/{run}/tf")
}
/// `/run/<r>/vehicle/<i>/fix`: member `i` on the map (geo-referenced nets), every step.
pub fn topic_fix(run: u64, i: usize) -> String {
    format!("/run/{run}/vehicle/{i}/fix")
}
/// Member `i`'s frame in run `r`.
pub fn frame(run: u64, i: usize) -> String {
    format!("run{run}/vehicle{i}")
}

/// One encoded view message: its topic, schema, message encoding and bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewMessage {
    pub topic: String,
    pub schema: foxglove::Schema,
    /// `"protobuf"` (the Foxglove schemas) or `"json"`.
    pub encoding: &'static str,
    pub data: Vec<u8>,
}

fn encode<T: Encode>(topic: String, msg: &T) -> ViewMessage {
    let schema = T::get_schema().expect("the well-known schemas have one");
    let mut data = Vec::new();
    Encode::encode(msg, &mut data).expect("encoding into a Vec cannot fail");
    ViewMessage {
        topic,
        schema,
        encoding: "protobuf",
        data,
    }
}

#[derive(serde::Serialize)]
struct RunTracking<'a> {
    step: u64,
    zeta: &'a [f64],
}

/// Kept run `run`'s tracking errors at step `step`, JSON on `/run/<r>/tracking`: recorded, and
/// streamed live.
pub fn run_tracking(run: u64, step: u64, zeta: &[f64]) -> ViewMessage {
    // Built once: it goes with every message, for the channel made on first use.
    static SCHEMA: std::sync::LazyLock<Vec<u8>> = std::sync::LazyLock::new(|| {
        crate::record::schema(
            "platoon.RunTracking",
            &[("step", "integer"), ("zeta", "number[]")],
        )
    });
    ViewMessage {
        topic: crate::record::topic_run_tracking(run),
        schema: foxglove::Schema::new("platoon.RunTracking", "jsonschema", SCHEMA.as_slice()),
        encoding: "json",
        data: serde_json::to_vec(&RunTracking { step, zeta }).expect("JSON"),
    }
}

/// The simulation time of step `k` as a protobuf timestamp.
pub fn timestamp(k: u64, step_length: f64) -> Timestamp {
    let ns = (k as f64 * step_length * 1e9).round() as u64;
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

/// The leader's colour; a follower's is green when its last packet arrived, red when lost.
const LEADER: (f64, f64, f64) = (0.12, 0.47, 0.71);
const ARRIVED: (f64, f64, f64) = (0.17, 0.63, 0.17);
const LOST: (f64, f64, f64) = (0.84, 0.15, 0.16);

/// A rotation about z by `heading` [rad].
fn yaw(heading: f64) -> Option<Quaternion> {
    let (s, c) = (0.5 * heading).sin_cos();
    Some(Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    })
}

/// The centre of member `i`'s footprint on its lane and its heading, as the bridge reports
/// them. `None` while it is not in the simulation.
pub fn centre(state: &State, i: usize) -> Option<(f64, f64, f64)> {
    let (x, y, h) = (state.x[i], state.y[i], state.heading[i]);
    (x.is_finite() && y.is_finite() && h.is_finite()).then_some((x, y, h))
}

/// The road: every lane of the route as a grey strip of its width, a thin white centre line.
fn road(geometry: &Geometry, stamp: Timestamp) -> SceneEntity {
    let strip = |width: f64, color: Option<Color>, shape: &[[f64; 2]]| LinePrimitive {
        r#type: line_primitive::Type::LineStrip as i32,
        pose: Some(Pose {
            position: Some(Vector3::default()),
            orientation: yaw(0.0),
        }),
        thickness: width,
        scale_invariant: false,
        points: shape
            .iter()
            .map(|p| Point3 {
                x: p[0],
                y: p[1],
                z: 0.0,
            })
            .collect(),
        color,
        ..Default::default()
    };
    let mut lines = Vec::new();
    for l in &geometry.lanes {
        lines.push(strip(l.width, rgba(0.35, 0.35, 0.38, 1.0), &l.shape));
    }
    for l in &geometry.lanes {
        lines.push(strip(0.15, rgba(0.9, 0.9, 0.9, 0.8), &l.shape));
    }
    SceneEntity {
        timestamp: Some(stamp),
        frame_id: FRAME_WORLD.into(),
        id: "road".into(),
        lines,
        ..Default::default()
    }
}

/// The view messages of step `state.seq` of run `run`: the scene (with the road at step 0),
/// the frames and, on geo-referenced nets, one location per member. `theta[i]`: whether the
/// packet into member `i` arrived at this step (`None`: unknown, drawn as arrived); `zeta`: the
/// followers' tracking errors, for the labels.
pub fn step_views(
    run: u64,
    state: &State,
    theta: Option<&[u8]>,
    zeta: &[f64],
    geometry: &Geometry,
    step_length: f64,
) -> Vec<ViewMessage> {
    let stamp = timestamp(state.seq, step_length);
    let mut cubes = Vec::new();
    let mut texts = Vec::new();
    let mut transforms = Vec::new();
    let mut fixes = Vec::new();
    for i in 0..state.position.len() {
        let Some((cx, cy, h)) = centre(state, i) else {
            continue;
        };
        let (r, g, b) = if i == 0 {
            LEADER
        } else if theta.is_some_and(|t| t.get(i) == Some(&0)) {
            LOST
        } else {
            ARRIVED
        };
        let pose = |z: f64| {
            Some(Pose {
                position: Some(Vector3 { x: cx, y: cy, z }),
                orientation: yaw(h),
            })
        };
        cubes.push(CubePrimitive {
            pose: pose(0.5 * BOX_HEIGHT),
            size: Some(Vector3 {
                x: geometry.length.get(i).copied().unwrap_or(5.0),
                y: geometry.width.get(i).copied().unwrap_or(1.8),
                z: BOX_HEIGHT,
            }),
            color: rgba(r, g, b, 0.95),
        });
        let label = match (i, zeta.get(i.wrapping_sub(1))) {
            (0, _) => "leader".to_string(),
            (_, Some(z)) if z.is_finite() => format!("{i}  ζ = {z:+.2} m"),
            _ => format!("{i}"),
        };
        texts.push(TextPrimitive {
            pose: pose(BOX_HEIGHT + 1.5),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: rgba(0.05, 0.05, 0.05, 1.0),
            text: label,
        });
        transforms.push(FrameTransform {
            timestamp: Some(stamp),
            parent_frame_id: FRAME_WORLD.into(),
            child_frame_id: frame(run, i),
            translation: Some(Vector3 {
                x: cx,
                y: cy,
                z: 0.0,
            }),
            rotation: yaw(h),
        });
        let (lon, lat) = (state.lon[i], state.lat[i]);
        if lon.is_finite() && lat.is_finite() {
            fixes.push((
                i,
                LocationFix {
                    timestamp: Some(stamp),
                    frame_id: frame(run, i),
                    latitude: lat,
                    longitude: lon,
                    altitude: 0.0,
                    position_covariance: vec![0.0; 9],
                    position_covariance_type: location_fix::PositionCovarianceType::Unknown as i32,
                    color: rgba(r, g, b, 1.0),
                    ..Default::default()
                },
            ));
        }
    }
    let mut entities = Vec::new();
    if state.seq == 0 {
        entities.push(road(geometry, stamp));
    }
    entities.push(SceneEntity {
        timestamp: Some(stamp),
        frame_id: FRAME_WORLD.into(),
        id: "platoon".into(),
        cubes,
        texts,
        ..Default::default()
    });
    let mut out = vec![
        encode(
            topic_scene(run),
            &SceneUpdate {
                deletions: vec![],
                entities,
            },
        ),
        encode(topic_transforms(run), &FrameTransforms { transforms }),
    ];
    for (i, fix) in fixes {
        out.push(encode(topic_fix(run, i), &fix));
    }
    out
}

/// `cosim --live`: a Foxglove WebSocket server (the `foxglove` crate) that the view messages and
/// the tracking errors of the kept runs are logged to as they are computed, with the simulation
/// time as log time. It has its own context, so nothing else is logged to it, and the recording
/// does not depend on it.
pub struct Live {
    ctx: Arc<foxglove::Context>,
    server: Mutex<Option<foxglove::WebSocketServerHandle>>,
    channels: Mutex<BTreeMap<String, Arc<foxglove::RawChannel>>>,
    /// Where it listens: the host given, and the port really listened on.
    pub host: String,
    pub port: u16,
    /// How long `cosim` waits for a viewer before the first run (`--live-wait`).
    pub wait: std::time::Duration,
}

impl std::fmt::Debug for Live {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Live").field("port", &self.port).finish()
    }
}

impl Live {
    /// Listens on `host:port` (port 0: a free one, read back into [`Live::port`]), with the
    /// scene and frame channels of runs `0..views` advertised at once, so that a viewer can
    /// subscribe before the first step.
    pub fn start(
        host: &str,
        port: u16,
        views: usize,
        wait: std::time::Duration,
    ) -> Result<Self, String> {
        let ctx = foxglove::Context::new();
        let server = foxglove::WebSocketServer::new()
            .name("platoon cosim")
            .context(&ctx)
            .bind(host, port)
            .start_blocking()
            .map_err(|e| format!("--live {host}:{port}: {e}"))?;
        let live = Self {
            host: host.to_string(),
            port: server.port(),
            wait,
            ctx,
            server: Mutex::new(Some(server)),
            channels: Mutex::new(BTreeMap::new()),
        };
        for run in 0..views as u64 {
            live.channel(&topic_scene(run), SceneUpdate::get_schema(), "protobuf");
            live.channel(
                &topic_transforms(run),
                FrameTransforms::get_schema(),
                "protobuf",
            );
            let tracking = run_tracking(run, 0, &[]);
            live.channel(&tracking.topic, Some(tracking.schema), "json");
        }
        Ok(live)
    }

    fn channel(
        &self,
        topic: &str,
        schema: Option<foxglove::Schema>,
        encoding: &str,
    ) -> Arc<foxglove::RawChannel> {
        let mut channels = self.channels.lock().expect("lock");
        channels
            .entry(topic.to_string())
            .or_insert_with(|| {
                self.ctx
                    .channel_builder(topic)
                    .message_encoding(encoding)
                    .schema(schema)
                    .build_raw()
                    .expect("a new topic in a fresh context")
            })
            .clone()
    }

    /// Logs view messages at simulation time `log_time` [ns].
    pub fn log(&self, messages: &[ViewMessage], log_time: u64) {
        for m in messages {
            let ch = self.channel(&m.topic, Some(m.schema.clone()), m.encoding);
            ch.log_with_meta(
                &m.data,
                foxglove::PartialMetadata {
                    log_time: Some(log_time),
                },
            );
        }
    }

    /// Whether a viewer subscribes to run 0's scene within `wait`.
    pub fn wait_for_viewer(&self, wait: std::time::Duration) -> bool {
        let ch = self.channel(&topic_scene(0), SceneUpdate::get_schema(), "protobuf");
        let until = std::time::Instant::now() + wait;
        while !ch.has_sinks() {
            if std::time::Instant::now() >= until {
                return false;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        true
    }

    /// Stops the server (the viewers are disconnected).
    pub fn stop(&self) {
        if let Some(s) = self.server.lock().expect("lock").take() {
            s.stop().wait_blocking();
        }
    }
}

/// Every step's view messages of a finished run, with their steps, for the recording.
pub fn run_views(
    r: &crate::RunResult,
    geometry: &Geometry,
    step_length: f64,
) -> Vec<(u64, ViewMessage)> {
    let mut out = Vec::new();
    for (k, st) in r.states.iter().enumerate() {
        // A member's packet of step k came with command k; the last state has none, and shows
        // the packets of the step before.
        let theta = r
            .commands
            .get(k)
            .or_else(|| r.commands.last())
            .map(|c| c.theta.as_slice());
        let zeta = r.zeta.get(k).map_or(&[][..], |z| z.as_slice());
        for m in step_views(r.run, st, theta, zeta, geometry, step_length) {
            out.push((st.seq, m));
        }
    }
    out
}
