//! The scene message: what the bridge loads and inserts for a run (JSON under
//! [`crate::keys::scene`]), mirrored by `bridge/platoon_bridge/scene.py`'s `SceneConfig`.

use crate::Ns3Channel;
use serde::{Deserialize, Serialize};

/// The scene the controller hands the bridge once per run, as JSON under
/// [`crate::keys::scene`]: what SUMO must load and whom to insert. Read by
/// `bridge/platoon_bridge/scene.py` (`SceneConfig.from_json`); both sides are tested on
/// `tests/fixtures/wire/scene-v1.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneMessage {
    /// Commanded steps of the run (states `0..=steps`).
    pub steps: usize,
    pub run: u64,
    pub scene: Scene,
    /// A batch's runs, in order, when this is the scene of a batch (`cosim --batch B`): one
    /// SUMO steps them together on as many disjoint copies of the network, run `batch[j]` on
    /// copy `j`. Empty for a single run (`run`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub batch: Vec<u64>,
}

/// The road scene and the platoon, for SUMO.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// A path, or `sumo:<path>` inside the installed SUMO package.
    pub net: String,
    pub routes: Vec<String>,
    pub additional: Vec<String>,
    /// The edges the platoon drives, in order.
    pub route: Vec<String>,
    /// Where the leader's front starts on the first edge [m].
    pub depart_pos: f64,
    pub depart_lane: u32,
    /// Whether SUMO may change the platoon's lanes to follow the route.
    #[serde(default)]
    pub lane_changes: LaneChanges,
    /// SUMO time at which the platoon is inserted [s].
    pub begin: f64,
    pub step_length: f64,
    /// false: commands are realised exactly; true: the vehicle type's limits apply.
    pub respect_limits: bool,
    pub vtype: VehicleType,
    /// Extra SUMO options, as argv.
    pub options: Vec<String>,
    pub seed: u64,
    /// The leader first, then the followers in order.
    pub members: Vec<Member>,
    pub leader_driven_by_sumo: bool,
    /// Report the world geometry: the geometry message before the first state, and states of
    /// wire version 2 with every member's world position and heading. Without, the bridge
    /// sends version-1 states, smaller and cheaper (only runs with views need it).
    #[serde(default)]
    pub world: bool,
    /// Every member's speed at insertion [m/s]: 0 at rest, the leader's initial speed for a
    /// platoon formed in motion.
    #[serde(default)]
    pub depart_speed: f64,
    /// The channel the bridge runs, when the losses come from a network simulator and not
    /// from the controller's draws (`[channels] model = "ns3"`); absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<Ns3Channel>,
    /// The followers' Plexe presets on SUMO's CC model (`sumo.actuator = "plexe"`), one per
    /// follower in order; absent when the controller commands their speeds. Then a command's
    /// `theta[i]` is a bit mask of follower `i`'s links that arrived at the step, bit `b` for
    /// `links[b]`, and its `speed[i]` is NaN (SUMO's CC model drives it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plexe: Option<Vec<PlexeFollower>>,
}

/// One follower on SUMO's CC model: its controller (`ccac`), the CC model's parameters to set
/// (`carFollowModel.<key>`), its engine lag and the senders of its beacons.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlexeFollower {
    /// SUMO's active-controller code: 2 CACC, 4 PLOEG, 6 FLATBED.
    pub controller: u8,
    /// `(key, value)`: `ccc1`, `ccxi`, `ccon`, `ccph`, `ccpkp`, `ccpkd`, `ccfka`, ...
    pub parameters: Vec<(String, f64)>,
    /// `tauEngine` [s].
    pub engine_lag: f64,
    /// The senders of its links, in link order: 0 the leader, `j` follower `j`. A beacon
    /// from the predecessor goes to `ccpsa`, from the leader to `cclsa`; the first follower's
    /// one link (its predecessor is the leader) fills both.
    pub links: Vec<usize>,
    /// Attributes of its vehicle type that no TraCI key sets (ACC's `lambda`), the same for
    /// every follower that gives one.
    pub vtype: Vec<(String, f64)>,
    /// Its controller runs in the controller process (the `linear` preset): SUMO's CC model
    /// applies each command's [`crate::Command::accel`] as its fixed acceleration (`ccfa`), through
    /// the engine lag, and no beacon is relayed to it.
    #[serde(default)]
    pub commanded: bool,
}

/// `sumo.lane_changes`: whether SUMO may change the platoon's lanes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LaneChanges {
    /// No lane changes: each member drives the lane sequence that the connections give from
    /// `depart_lane`, which must reach the end of the route.
    #[default]
    Off,
    /// Strategic changes only, to follow the route (SUMO lane change mode 1); each one is
    /// reported ([`crate::flags::LANE_CHANGED`]).
    Strategic,
}

/// The limits of the platoon's vehicle type in SUMO.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleType {
    pub accel: f64,
    pub decel: f64,
    pub max_speed: f64,
}

/// One platoon member in SUMO.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Member {
    pub id: String,
    /// [m]
    pub length: f64,
    /// Standstill gap to the vehicle ahead [m].
    pub min_gap: f64,
    /// The gap to the vehicle ahead at insertion [m]: `min_gap` for a platoon at rest, the
    /// spacing policy's `min_gap + h v` for one formed in motion. Absent: `min_gap`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_gap: Option<f64>,
}
