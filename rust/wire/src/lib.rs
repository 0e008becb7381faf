//! The wire contract of the co-simulation, one module for both directions, mirrored by
//! `bridge/platoon_bridge/wire.py`. The fixtures under `tests/fixtures/wire/` are decoded by
//! both test suites.
//!
//! Lockstep, one message per direction per step, with the step index `k` as the sequence
//! number: the bridge publishes [`State`] of step `k`; the controller answers with
//! [`Command`] of step `k`; the bridge applies it and steps SUMO.
//!
//! Encoding (version 2), all little-endian, so Python decodes the arrays with
//! `array('d').frombytes` and no per-field work:
//!
//! ```text
//! header   16 bytes  magic "PLTN" | version u16 | kind u16 | seq u64
//! State    n u32 | run u32 | time f64 | position f64[n] | speed f64[n] | gap f64[n]
//!          | x f64[n] | y f64[n] | heading f64[n] | lon f64[n] | lat f64[n]      (version 2)
//!          | rssi f64[n] | distance f64[n]                                           (version 3)
//!          | between u32[n] | flags u8[n] | received u8[n] (version 3) | zero padding to 8
//! Command  n u32 | run u32 | speed f64[n] | accel f64[n] (version 3) | theta u8[n]
//!          | zero padding to a multiple of 8
//! Batch    count u32 | zero u32 | count × (len u32 | zero u32 | one State or Command, len bytes)
//! ```
//!
//! A batch (kind 3) carries the states, or the commands, of the B runs that one SUMO steps
//! together (`cosim --batch B`): B × N members, each run's message whole with its own run id,
//! in the order of the batch's runs; its header's `seq` is the step. A single run's messages
//! are not wrapped: B = 1 is the plain State and Command. A step's states may come in
//! several batch messages, each of the next consecutive runs (a large batch sends two halves,
//! `bridge/platoon_bridge/link.py`, `parts`), and the controller answers each with one batch
//! of the commands of its runs, so that one half's round trip overlaps SUMO work on the other.
//!
//! Vehicle 0 is the leader, 1..N the followers. `position` is the route position (odometer
//! plus start offset) [m], `gap` the bumper-to-bumper distance to the predecessor [m] (NaN
//! for the leader or when unknown), `between` the number of other vehicles between the
//! predecessor and the vehicle. A command speed of NaN leaves the vehicle to SUMO.
//!
//! Version 2 adds the world geometry from SUMO: the network coordinates `x`, `y` [m] of the
//! centre of each member's footprint on its lane (the lane's shape half a length behind the
//! front), the `heading` [rad, counter-clockwise from the x axis], and the centre's WGS84
//! longitude and latitude [deg] where the net is geo-referenced (NaN where it is not, or the
//! member is missing). Version 1 messages (and recordings) still decode, with those arrays NaN;
//! commands are the same in both versions.
//!
//! Version 3 adds the link outcomes of a channel outside the controller (`[channels] model =
//! "ns3"`: ns-3 802.11p in the bridge, `bridge/platoon_bridge/ns3channel.py`): per member,
//! whether it received its predecessor's beacon of this step (`received`, 1 for the leader),
//! the beacon's received power [dBm] (NaN when lost) and the antenna distance [m] (NaN for the
//! leader). On SUMO's CC model (`scene.plexe`) `received` is each follower's mask of its links
//! instead, bit `b` its `b`-th sender's beacon (`PlexeFollower::links`' order, the command's
//! `theta`'s), and the power and distance are its first link's; with the default links, each
//! follower hearing its predecessor, the mask is the 0/1 above.
//! A state carries them ([`State::link`]) only when the scene's channel is ns-3, and is
//! then encoded as version 3; otherwise as version 2 (or 1, from the bridge, without the world
//! geometry), as before. Batch headers are still written as version 2.
//!
//! A command of version 3 adds `accel`: the commanded acceleration of each member whose
//! controller runs in the controller process and which SUMO's CC model drives as its fixed
//! acceleration (`ccfa`; the `linear` look-ahead preset, docs/lookahead.md), NaN for the others.
//! A command carries it ([`Command::accel`] non-empty) only then, and is written as version 3;
//! otherwise as version 2, as before.

use serde::{Deserialize, Serialize};

mod channel;
mod scene;
pub use channel::{LinkOutcomes, Ns3Channel, NS3_PROPAGATION, NS3_RATES};
pub use scene::{LaneChanges, Member, PlexeFollower, Scene, SceneMessage, VehicleType};

pub const MAGIC: [u8; 4] = *b"PLTN";
pub const VERSION: u16 = 3;
/// The version commands and batch headers are written in (unchanged since version 2), and
/// states without link outcomes.
pub const COMMAND_VERSION: u16 = 2;
/// The oldest version this build decodes.
pub const OLDEST_VERSION: u16 = 1;
const HEADER: usize = 16;

/// Status bits of a vehicle in a [`State`].
///
/// Bits 0–3 are events SUMO reports; bit 4 is a lane change; bits 5–7 hold a [`motion`] kind:
/// why the member's realised motion over the last step differs from the command. The bridge
/// sets the kind when libsumo tells it the cause; the controller sets
/// [`motion::NOT_REALISED`] when the realised route displacement differs from `v·Ts` and the
/// bridge gave no cause, so that no departure is silent. Files of version 1 written before
/// these bits existed have them zero, and read the same.
pub mod flags {
    pub const COLLIDED: u8 = 1;
    pub const TELEPORTED: u8 = 2;
    /// The previous command was clipped (negative speed, or a limit applied).
    pub const CLIPPED: u8 = 4;
    /// The vehicle is not in the simulation (not inserted yet, or removed).
    pub const MISSING: u8 = 8;
    /// The vehicle changed lanes in the last step (only with `sumo.lane_changes =
    /// "strategic"`; a lane change by the connection at a junction is not one).
    pub const LANE_CHANGED: u8 = 16;
    /// Where the [`super::motion`] kind sits.
    pub const MOTION_SHIFT: u8 = 5;
    pub const MOTION_MASK: u8 = 0b1110_0000;

    /// The motion kind of a member's flags (0: realised as commanded).
    pub fn motion(f: u8) -> u8 {
        (f & MOTION_MASK) >> MOTION_SHIFT
    }

    /// `f` with the motion kind `kind`.
    pub fn with_motion(f: u8, kind: u8) -> u8 {
        (f & !MOTION_MASK) | ((kind << MOTION_SHIFT) & MOTION_MASK)
    }
}

/// Why a member's realised motion over the last step differs from its command: the values
/// of bits 5–7 of its [`flags`]. 0 is "realised as commanded".
pub mod motion {
    /// The realised route displacement differs from `v·Ts` and the bridge knows no cause.
    pub const NOT_REALISED: u8 = 1;
    /// SUMO stopped the vehicle at the end of its lane: the lane has no connection to the
    /// next edge of the route (lane changes off, or a change that did not happen in time).
    pub const LANE_END: u8 = 2;
    /// SUMO stopped the vehicle with an emergency brake for another reason.
    pub const EMERGENCY_STOP: u8 = 3;
    /// The vehicle type's acceleration, deceleration or top speed limited the command
    /// (`respect_limits = true`).
    pub const VTYPE_LIMIT: u8 = 4;
    /// The vehicle slowed for a red or yellow traffic light (`respect_limits = true`).
    pub const RED_LIGHT: u8 = 5;
    /// The vehicle slowed for a vehicle ahead, or for right of way at a junction.
    pub const VEHICLE_AHEAD: u8 = 6;
    /// The vehicle reached the end of its route and left the network.
    pub const LEFT_NETWORK: u8 = 7;

    /// The kinds by value, with their names in `departures.json` and `contract.json`.
    pub const NAMES: [(u8, &str); 7] = [
        (NOT_REALISED, "not_realised"),
        (LANE_END, "lane_end"),
        (EMERGENCY_STOP, "emergency_stop"),
        (VTYPE_LIMIT, "vtype_limit"),
        (RED_LIGHT, "red_light"),
        (VEHICLE_AHEAD, "vehicle_ahead"),
        (LEFT_NETWORK, "left_network"),
    ];
}

/// Message kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u16)]
pub enum Kind {
    State = 1,
    Command = 2,
    /// The messages of the runs of a batch ([`encode_batch`]).
    Batch = 3,
}

/// The SUMO side of step `seq`, bridge to controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub seq: u64,
    pub run: u32,
    /// SUMO time [s].
    pub time: f64,
    pub position: Vec<f64>,
    pub speed: Vec<f64>,
    pub gap: Vec<f64>,
    /// Network coordinates of the centre of the footprint on its lane [m] (version 2; NaN when
    /// unknown).
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// Heading [rad], counter-clockwise from the network's x axis (version 2).
    pub heading: Vec<f64>,
    /// WGS84 longitude and latitude [deg] where the net is geo-referenced (version 2).
    pub lon: Vec<f64>,
    pub lat: Vec<f64>,
    pub between: Vec<u32>,
    pub flags: Vec<u8>,
    /// The link outcomes of a channel outside the controller (version 3; `None` otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkOutcomes>,
}

/// The controller's answer for step `seq`, controller to bridge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Command {
    pub seq: u64,
    pub run: u32,
    /// Commanded speed [m/s]; NaN leaves the vehicle to SUMO.
    pub speed: Vec<f64>,
    /// Commanded acceleration [m/s²] (version 3): SUMO's CC model applies it as the member's
    /// fixed acceleration (`ccfa`), through its engine lag; NaN leaves the member to its own
    /// controller. Empty when no member is commanded so (written as version 2).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub accel: Vec<f64>,
    /// Channel outcomes of the links into each vehicle (1 arrived, 0 lost; 1 for the leader).
    pub theta: Vec<u8>,
}

/// Why bytes are not a valid message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("message of {len} bytes is shorter than its {need}-byte layout")]
    Short { len: usize, need: usize },
    #[error("bad magic {0:?}: not a platoon message")]
    Magic([u8; 4]),
    #[error("wire version {got}, this build speaks versions {OLDEST_VERSION} to {VERSION}")]
    Version { got: u16 },
    #[error("message kind {got}, expected {expected}")]
    Kind { got: u16, expected: u16 },
    #[error("message of {len} bytes, but its layout for n = {n} takes {need}")]
    Length { len: usize, n: usize, need: usize },
    #[error("vehicle count {0} exceeds the limit of 1,000,000")]
    TooMany(u32),
    #[error("arrays of different lengths")]
    Ragged,
    #[error("batch of {count} messages: {why}")]
    Batch { count: usize, why: String },
}

fn pad8(x: usize) -> usize {
    x.div_ceil(8) * 8
}

/// The encoded size of a [`State`] without link outcomes for `n` vehicles [bytes].
pub fn state_len(n: usize) -> usize {
    state_len_of(COMMAND_VERSION, n)
}

/// [`state_len`] in wire version `version`.
pub fn state_len_in(version: u16, n: usize) -> usize {
    state_len_of(version, n)
}

fn state_len_of(version: u16, n: usize) -> usize {
    let world = if version >= 2 { 5 * 8 } else { 0 };
    let link = if version >= 3 { 8 + 8 + 1 } else { 0 };
    HEADER + pad8(8 + 8 + n * (8 + 8 + 8 + world + link + 4 + 1))
}

fn command_len(version: u16, n: usize) -> usize {
    let accel = if version >= 3 { 8 } else { 0 };
    HEADER + pad8(8 + n * (8 + accel + 1))
}

fn header(out: &mut Vec<u8>, version: u16, kind: Kind, seq: u64) {
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(kind as u16).to_le_bytes());
    out.extend_from_slice(&seq.to_le_bytes());
}

/// Checks the header (and that the counts after it are there); returns `(version, seq)`.
fn open_header(b: &[u8], kind: Kind) -> Result<(u16, u64), WireError> {
    if b.len() < HEADER + 8 {
        return Err(WireError::Short {
            len: b.len(),
            need: HEADER + 8,
        });
    }
    let magic: [u8; 4] = b[0..4].try_into().expect("4 bytes");
    if magic != MAGIC {
        return Err(WireError::Magic(magic));
    }
    let version = u16::from_le_bytes([b[4], b[5]]);
    if !(OLDEST_VERSION..=VERSION).contains(&version) {
        return Err(WireError::Version { got: version });
    }
    let k = u16::from_le_bytes([b[6], b[7]]);
    if k != kind as u16 {
        return Err(WireError::Kind {
            got: k,
            expected: kind as u16,
        });
    }
    Ok((
        version,
        u64::from_le_bytes(b[8..16].try_into().expect("8 bytes")),
    ))
}

/// Checks the header and the length; returns `(version, seq, n, run)`.
fn open(
    b: &[u8],
    kind: Kind,
    layout: fn(u16, usize) -> usize,
) -> Result<(u16, u64, usize, u32), WireError> {
    let (version, seq) = open_header(b, kind)?;
    let n = u32::from_le_bytes(b[16..20].try_into().expect("4 bytes"));
    if n > 1_000_000 {
        return Err(WireError::TooMany(n));
    }
    let run = u32::from_le_bytes(b[20..24].try_into().expect("4 bytes"));
    let need = layout(version, n as usize);
    if b.len() != need {
        return Err(WireError::Length {
            len: b.len(),
            n: n as usize,
            need,
        });
    }
    Ok((version, seq, n as usize, run))
}

fn f64s(b: &[u8], at: &mut usize, n: usize) -> Vec<f64> {
    let v = b[*at..*at + 8 * n]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    *at += 8 * n;
    v
}

impl State {
    /// A state of `n` members at step 0 with nothing known: positions, speeds, gaps and the
    /// world geometry NaN, no flags. For building states field by field
    /// (`State { seq, position, ..State::blank(n) }`).
    pub fn blank(n: usize) -> Self {
        let nan = || vec![f64::NAN; n];
        Self {
            seq: 0,
            run: 0,
            time: 0.0,
            position: nan(),
            speed: nan(),
            gap: nan(),
            x: nan(),
            y: nan(),
            heading: nan(),
            lon: nan(),
            lat: nan(),
            between: vec![0; n],
            flags: vec![0; n],
            link: None,
        }
    }

    pub fn encode(&self) -> Result<Vec<u8>, WireError> {
        let n = self.position.len();
        if [
            self.speed.len(),
            self.gap.len(),
            self.x.len(),
            self.y.len(),
            self.heading.len(),
            self.lon.len(),
            self.lat.len(),
            self.between.len(),
            self.flags.len(),
        ]
        .iter()
        .any(|l| *l != n)
        {
            return Err(WireError::Ragged);
        }
        if let Some(l) = &self.link {
            if [l.received.len(), l.rssi_dbm.len(), l.distance_m.len()]
                .iter()
                .any(|x| *x != n)
            {
                return Err(WireError::Ragged);
            }
        }
        let version = if self.link.is_some() {
            VERSION
        } else {
            COMMAND_VERSION
        };
        let mut out = Vec::with_capacity(state_len_of(version, n));
        header(&mut out, version, Kind::State, self.seq);
        out.extend_from_slice(&(n as u32).to_le_bytes());
        out.extend_from_slice(&self.run.to_le_bytes());
        out.extend_from_slice(&self.time.to_le_bytes());
        for arr in [
            &self.position,
            &self.speed,
            &self.gap,
            &self.x,
            &self.y,
            &self.heading,
            &self.lon,
            &self.lat,
        ]
        .into_iter()
        .chain(self.link.iter().flat_map(|l| [&l.rssi_dbm, &l.distance_m]))
        {
            for x in arr.iter() {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
        for x in &self.between {
            out.extend_from_slice(&x.to_le_bytes());
        }
        out.extend_from_slice(&self.flags);
        if let Some(l) = &self.link {
            out.extend_from_slice(&l.received);
        }
        out.resize(state_len_of(version, n), 0);
        Ok(out)
    }

    pub fn decode(b: &[u8]) -> Result<Self, WireError> {
        let (version, seq, n, run) = open(b, Kind::State, state_len_of)?;
        let mut at = HEADER + 8;
        let time = f64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"));
        at += 8;
        let position = f64s(b, &mut at, n);
        let speed = f64s(b, &mut at, n);
        let gap = f64s(b, &mut at, n);
        let mut world = || {
            if version >= 2 {
                f64s(b, &mut at, n)
            } else {
                vec![f64::NAN; n]
            }
        };
        let (x, y, heading, lon, lat) = (world(), world(), world(), world(), world());
        let link_arrays = (version >= 3).then(|| (f64s(b, &mut at, n), f64s(b, &mut at, n)));
        let between = b[at..at + 4 * n]
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect();
        at += 4 * n;
        let flags = b[at..at + n].to_vec();
        at += n;
        let link = link_arrays.map(|(rssi_dbm, distance_m)| LinkOutcomes {
            received: b[at..at + n].to_vec(),
            rssi_dbm,
            distance_m,
        });
        Ok(Self {
            seq,
            run,
            time,
            position,
            speed,
            gap,
            x,
            y,
            heading,
            lon,
            lat,
            between,
            flags,
            link,
        })
    }
}

impl Command {
    pub fn encode(&self) -> Result<Vec<u8>, WireError> {
        let n = self.speed.len();
        if self.theta.len() != n || !(self.accel.is_empty() || self.accel.len() == n) {
            return Err(WireError::Ragged);
        }
        let version = if self.accel.is_empty() {
            COMMAND_VERSION
        } else {
            3
        };
        let mut out = Vec::with_capacity(command_len(version, n));
        header(&mut out, version, Kind::Command, self.seq);
        out.extend_from_slice(&(n as u32).to_le_bytes());
        out.extend_from_slice(&self.run.to_le_bytes());
        for x in self.speed.iter().chain(&self.accel) {
            out.extend_from_slice(&x.to_le_bytes());
        }
        out.extend_from_slice(&self.theta);
        out.resize(command_len(version, n), 0);
        Ok(out)
    }

    pub fn decode(b: &[u8]) -> Result<Self, WireError> {
        let (version, seq, n, run) = open(b, Kind::Command, command_len)?;
        let mut at = HEADER + 8;
        let speed = f64s(b, &mut at, n);
        let accel = if version >= 3 {
            f64s(b, &mut at, n)
        } else {
            Vec::new()
        };
        let theta = b[at..at + n].to_vec();
        Ok(Self {
            seq,
            run,
            speed,
            accel,
            theta,
        })
    }
}

/// A batch of step `seq`: the encoded messages `parts` (states or commands, each a multiple of
/// 8 bytes long), in the order of the batch's runs.
pub fn encode_batch(seq: u64, parts: &[Vec<u8>]) -> Vec<u8> {
    let len = HEADER + 8 + parts.iter().map(|p| 8 + p.len()).sum::<usize>();
    let mut out = Vec::with_capacity(len);
    header(&mut out, COMMAND_VERSION, Kind::Batch, seq);
    out.extend_from_slice(&(parts.len() as u32).to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    for p in parts {
        out.extend_from_slice(&(p.len() as u32).to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        out.extend_from_slice(p);
    }
    out
}

/// The step and the messages of a batch ([`encode_batch`]), undecoded: each is checked when
/// it is decoded as a [`State`] or a [`Command`].
pub fn decode_batch(b: &[u8]) -> Result<(u64, Vec<&[u8]>), WireError> {
    let (_, seq) = open_header(b, Kind::Batch)?;
    let count = u32::from_le_bytes(b[16..20].try_into().expect("4 bytes")) as usize;
    let mut parts = Vec::with_capacity(count.min(1 << 16));
    let mut at = HEADER + 8;
    for i in 0..count {
        let Some(head) = b.get(at..at + 8) else {
            let why = format!("ends before message {i}");
            return Err(WireError::Batch { count, why });
        };
        let len = u32::from_le_bytes(head[0..4].try_into().expect("4 bytes")) as usize;
        at += 8;
        let Some(part) = b.get(at..at + len) else {
            let why = format!("message {i} of {len} bytes runs past the end");
            return Err(WireError::Batch { count, why });
        };
        parts.push(part);
        at += len;
    }
    if at != b.len() {
        let why = format!("{} bytes after the last message", b.len() - at);
        return Err(WireError::Batch { count, why });
    }
    Ok((seq, parts))
}

/// The bridge process's exit codes, which the controller reads to tell a scene SUMO cannot
/// run (bad input) from a lost peer or a protocol fault.
pub mod exit {
    pub const OK: i32 = 0;
    /// A malformed or out-of-order message.
    pub const PROTOCOL: i32 = 3;
    /// The controller (or the coordinator of a pool) is gone.
    pub const GONE: i32 = 4;
    /// No scene, command or run within the timeout.
    pub const TIMEOUT: i32 = 5;
    /// SUMO cannot run the scene: a route it cannot drive, a file it cannot load.
    pub const SCENE: i32 = 6;
}

/// SUMO options that the bridge sets itself; a scene's extra options may not give them.
pub const BRIDGE_SUMO_OPTIONS: &[&str] = &[
    "-n",
    "--net-file",
    "-r",
    "--route-files",
    "-a",
    "--additional-files",
    "--step-length",
    "--seed",
    "--time-to-teleport",
    "--collision.action",
    "--no-step-log",
    "--begin",
    "-b",
    "--start",
    "--quit-on-end",
    "--remote-port",
];

/// The contract the Python bridge reads instead of retyping it:
/// `bridge/platoon_bridge/contract.json`, generated from these constants and the key
/// functions (placeholders `{run}`, `{pool}`, `{worker}`). A test keeps the file current.
pub fn contract_json() -> serde_json::Value {
    serde_json::json!({
        "what": "generated by `cargo test -p platoon-wire -- --ignored regenerate_fixtures` from rust/wire; do not edit",
        "wire_version": VERSION,
        "command_version": COMMAND_VERSION,
        "ns3_propagation": NS3_PROPAGATION,
        "ns3_rates": NS3_RATES,
        "flags": {
            "collided": flags::COLLIDED,
            "teleported": flags::TELEPORTED,
            "clipped": flags::CLIPPED,
            "missing": flags::MISSING,
            "lane_changed": flags::LANE_CHANGED,
            "motion_shift": flags::MOTION_SHIFT,
            "motion_mask": flags::MOTION_MASK,
        },
        "motion": motion::NAMES.iter().map(|(v, n)| (n.to_string(), serde_json::json!(v))).collect::<serde_json::Map<_, _>>(),
        "exit_codes": {
            "ok": exit::OK,
            "protocol": exit::PROTOCOL,
            "gone": exit::GONE,
            "timeout": exit::TIMEOUT,
            "scene": exit::SCENE,
        },
        "bridge_sumo_options": BRIDGE_SUMO_OPTIONS,
        "keys": {
            "state": keys::state("{run}"),
            "command": keys::command("{run}"),
            "bridge_alive": keys::bridge_alive("{run}"),
            "controller_alive": keys::controller_alive("{run}"),
            "scene": keys::scene("{run}"),
            "timing": keys::timing("{run}"),
            "geometry": keys::geometry("{run}"),
            "pool_worker": keys::pool_worker("{pool}", "{worker}"),
            "pool_coordinator": keys::pool_coordinator("{pool}"),
            "pool_next": keys::pool_next("{pool}", "{worker}"),
        },
    })
}

/// Key expressions, all under `platoon/<run-id>/`, so that two co-simulations on one machine
/// never see each other's messages.
pub mod keys {
    /// Bridge to controller: [`super::State`].
    pub fn state(run_id: &str) -> String {
        format!("platoon/{run_id}/state")
    }
    /// Controller to bridge: [`super::Command`].
    pub fn command(run_id: &str) -> String {
        format!("platoon/{run_id}/command")
    }
    /// Liveliness tokens.
    pub fn bridge_alive(run_id: &str) -> String {
        format!("platoon/{run_id}/alive/bridge")
    }
    pub fn controller_alive(run_id: &str) -> String {
        format!("platoon/{run_id}/alive/controller")
    }
    /// Controller to bridge, once: the scene to load (JSON).
    pub fn scene(run_id: &str) -> String {
        format!("platoon/{run_id}/scene")
    }
    /// A worker bridge's liveliness token in a pool: `platoon/pool/<pool>/workers/<id>`.
    pub fn pool_worker(pool: &str, id: &str) -> String {
        format!("platoon/pool/{pool}/workers/{id}")
    }
    /// Every worker token of a pool.
    pub fn pool_workers(pool: &str) -> String {
        format!("platoon/pool/{pool}/workers/*")
    }
    /// The coordinator's liveliness token: the workers it spawned exit when it goes.
    pub fn pool_coordinator(pool: &str) -> String {
        format!("platoon/pool/{pool}/coordinator")
    }
    /// Worker to coordinator, a query before each run: the reply is the next run id, or empty
    /// when there is no more work.
    pub fn pool_next(pool: &str, id: &str) -> String {
        format!("platoon/pool/{pool}/workers/{id}/next")
    }
    /// Bridge to controller, once after the last state: the bridge's wall-clock timings
    /// (JSON `{"round_trip_ns": [..], "sumo_step_ns": [..]}`, one entry per step).
    pub fn timing(run_id: &str) -> String {
        format!("platoon/{run_id}/timing")
    }
    /// Bridge to controller, once before the first state: [`super::Geometry`] (JSON).
    pub fn geometry(run_id: &str) -> String {
        format!("platoon/{run_id}/geometry")
    }
}

/// The road and the platoon as SUMO has them, bridge to controller once per run (JSON under
/// [`keys::geometry`], sent before the first state), for the recording's 3D and map views.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Geometry {
    /// Every lane of the route's edges, and the junction lanes that connect them.
    pub lanes: Vec<LaneShape>,
    /// The members' length and width [m], leader first.
    pub length: Vec<f64>,
    pub width: Vec<f64>,
    /// The net's geo-reference, where it has one (OSM nets do).
    pub geo: Option<GeoReference>,
}

/// A lane's centre line in network coordinates [m], and its width [m].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaneShape {
    pub id: String,
    pub width: f64,
    pub shape: Vec<[f64; 2]>,
}

/// The net's `<location>`: its projection (PROJ string), the offset from projected to network
/// coordinates, and its WGS84 bounding box `[lon_min, lat_min, lon_max, lat_max]`. The bridge
/// converts member positions with SUMO's own projection (`simulation.convertGeo`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeoReference {
    pub proj: String,
    pub net_offset: [f64; 2],
    pub bounds: [f64; 4],
}

#[cfg(test)]
mod tests;
