//! The controller process of the SUMO co-simulation, in three rooms:
//!
//! - [`lockstep`], the transport: the Zenoh session (peer-to-peer on `tcp/127.0.0.1:0` with
//!   multicast scouting off by default, the real port read back and handed to the bridge),
//!   the bridge processes ([`BridgeProcess`]), the pool's workers ([`WorkerHandle`],
//!   [`PoolWatch`]) and one run in lockstep ([`run_on`]): declarations, waits, decoding. Every
//!   wait is under a timeout; the run's and the worker's liveliness tokens tell when the
//!   bridge is gone. Keys are namespaced by run id and pool ([`platoon_wire::keys`]).
//! - [`step`], pure: a decoded state of step `k` in, the speed commands and `ζ_i(k)` out. It
//!   maps real positions into the paper's frame (NOTES.md item 5: each member's route
//!   position minus its start position), draws the channel outcomes with the scenario's
//!   channel model (the same counter-based draws as `platoon simulate`) and runs *the same
//!   per-vehicle runtime controller* ([`platoon_control`]).
//! - [`pool`]: [`run_ensemble`] hands the runs of an ensemble to worker bridges, requeues the
//!   run of a worker that dies, and returns the runs in run order, recorded to MCAP
//!   ([`record`]), with any failure typed ([`CosimError`]).
//!
//! [`compare`] turns the runs into the experiment layer's comparison with the prediction, and
//! into the departures and timings reports.
//!
//! Plant contract: SUMO integrates the speed, `x(k+1) = x(k) + v(k) Ts`, so it realises the
//! integrator of `G_i(z) = G'_i(z)/(z-1)`; this process runs the proper remainder `G'_i` and
//! commands `v = G'_i[û] / Ts`.

pub mod channel;
pub mod compare;
pub mod lockstep;
pub mod plexe;
pub mod pool;
pub mod record;
pub mod step;
pub mod world;

pub use mcap;
pub use platoon_wire;
pub use zenoh;

pub use lockstep::{
    declare_coordinator, open_router, open_session, run_batch_on, run_on, BridgeProcess, PoolWatch,
    WorkerHandle,
};
use platoon_scenario::Scenario;
/// One row of a co-simulated trajectory, in the paper's frame: the simulator's row type, so
/// that the two write the same `trajectories.csv`.
pub use platoon_sim::TrajectoryRow as Row;
use platoon_wire::{Command, State};
pub use pool::{run_ensemble, Ensemble, EnsembleOptions, Progress};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Why a co-simulation run failed.
#[derive(Debug, thiserror::Error)]
pub enum CosimError {
    #[error("{0}")]
    Setup(String),
    /// A worker bridge stopped on the scene itself (exit code [`platoon_wire::exit::SCENE`]:
    /// a route SUMO cannot drive, a file it cannot load): bad input.
    #[error("the scene cannot be run: {stderr}")]
    Scene { worker: String, stderr: String },
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("run {run} ({run_id}): step {step}: {message}")]
    Run {
        run: u64,
        run_id: String,
        step: u64,
        message: String,
    },
}

/// How to start and reach the bridge.
#[derive(Debug, Clone)]
pub struct CosimOptions {
    /// The Python that has `platoon_bridge` installed.
    pub python: PathBuf,
    /// A Zenoh configuration file (JSON5) instead of the loopback default.
    pub zenoh_config: Option<PathBuf>,
    /// Run `sumo-gui`.
    pub gui: bool,
    /// Longest wait for one step's state.
    pub step_timeout: Duration,
    /// Longest wait for the bridge to start SUMO and send state 0.
    pub start_timeout: Duration,
    /// A prefix for run ids, unique per invocation.
    pub run_prefix: String,
    /// Zenoh's low-latency unicast transport on the default loopback session (both ends).
    /// It does not fragment, so a message must fit in one batch: see [`fits_low_latency`].
    pub low_latency: bool,
    /// Runs `0..views` report the world geometry and get the recording's 3D and map views
    /// (`--keep-trajectories`).
    pub views: usize,
    /// `cosim --live`: the Foxglove WebSocket server the views of runs `0..views` stream to.
    pub live: Option<std::sync::Arc<world::Live>>,
}

/// Whether the state messages of a platoon of `vehicles` (leader included) fit in one Zenoh
/// batch (64 KiB, with room for the transport's own framing), as the low-latency transport
/// needs: a run with the world geometry (`world`, wire version 2) alone, and `batch` runs
/// without it in one batch message.
pub fn fits_low_latency(vehicles: usize, world: bool, batch: usize) -> bool {
    let alone = platoon_wire::state_len_in(if world { 2 } else { 1 }, vehicles);
    let batched = 24 + batch * (8 + platoon_wire::state_len_in(1, vehicles));
    // Measured: batches of 48,264 bytes went through, of 50,424 not (the bridge gave up).
    alone <= 60_000 && (batch <= 1 || batched <= 40_000)
}

/// What SUMO reported, or did, that the linear model does not have.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Departures {
    /// (step, vehicle) of each clipped command, collision, teleport, missing member.
    pub clipped: Vec<(usize, usize)>,
    pub collided: Vec<(usize, usize)>,
    pub teleported: Vec<(usize, usize)>,
    pub missing: Vec<(usize, usize)>,
    /// (step, vehicle) of each lane change (`sumo.lane_changes = "strategic"`).
    pub lane_changed: Vec<(usize, usize)>,
    /// (step, vehicle, kind) where the realised motion over the step before differs from the
    /// command; `kind` is a [`platoon_wire::motion`] value.
    pub motion: Vec<(usize, usize, u8)>,
}

impl Departures {
    /// The events of step `k` from the members' state flags: the one decoder of the flag
    /// bits ([`platoon_wire::flags`]), for live runs and recordings alike.
    pub fn add(&mut self, k: usize, flags: &[u8]) {
        use platoon_wire::flags::*;
        for (i, f) in flags.iter().enumerate() {
            for (bit, list) in [
                (CLIPPED, &mut self.clipped),
                (COLLIDED, &mut self.collided),
                (TELEPORTED, &mut self.teleported),
                (MISSING, &mut self.missing),
                (LANE_CHANGED, &mut self.lane_changed),
            ] {
                if f & bit != 0 {
                    list.push((k, i));
                }
            }
            let m = motion(*f);
            if m != 0 {
                self.motion.push((k, i, m));
            }
        }
    }
}

/// How far a member's realised route displacement over one step, from `x0` to `x1`, may differ
/// from the commanded `step = v·Ts` and still count as realised: rounding only. The bridge
/// reports the route position as start offset plus SUMO's odometer, and SUMO advances the
/// odometer by `v·Ts` in double precision, also across lane ends (position minus lane length),
/// so the difference of two positions carries a few rounding errors of the larger of them, and
/// `v·Ts` one of its own: bounded by `64 ε (|x| + |v·Ts|)`, relative to the numbers involved
/// and never an absolute length, so that it means the same at any scale. On SUMO's highway
/// network we measured at most 2.3e-13 m per step at about 1 km (about 1 ε |x|);
/// `tests/departures.rs` finds no step beyond the tolerance on five networks of the SUMO
/// package. Any physical departure (a limit, a stop, a blocked lane) is millimetres or more.
pub fn realised_tolerance(x0: f64, x1: f64, step: f64) -> f64 {
    64.0 * f64::EPSILON * (x0.abs().max(x1.abs()) + step.abs())
}

/// One finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub run: u64,
    /// `ζ_i(k)`, `[k][i]`.
    pub zeta: Vec<Vec<f64>>,
    pub rows: Vec<Row>,
    pub departures: Departures,
    pub states: Vec<State>,
    pub commands: Vec<Command>,
    /// The leader's trajectory in the paper's frame, `y0(k)`.
    pub leader: Vec<f64>,
    /// The bridge's wall-clock timings, when it sent them. Not reproducible: kept out of the
    /// byte-identical outputs.
    pub timing: Option<Timing>,
    /// The road and the members' sizes as SUMO had them (the bridge sends them once per run).
    pub geometry: Option<platoon_wire::Geometry>,
}

/// Wall-clock timings measured by the bridge, one entry per step, in ns.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
pub struct Timing {
    /// From encoding state `k` to holding the decoded command `k`: Zenoh both ways, both
    /// encodings and this process's work, without the SUMO step.
    pub round_trip_ns: Vec<u64>,
    /// The SUMO step with applying the commands and reading the state back.
    pub sumo_step_ns: Vec<u64>,
    /// Where the bridge step goes, per phase (`bridge/platoon_bridge/phases.py`: `apply`,
    /// `step`, `events`, `read`, which add up to `sumo_step_ns`, and `encode`, part of the
    /// round trip); empty from a bridge that does not send them.
    #[serde(default)]
    pub phases_ns: std::collections::BTreeMap<String, Vec<u64>>,
    /// The runs these steps moved at once: a batch's (its first run carries the batch's
    /// timings, the others none); 1 for a run alone.
    #[serde(default = "one")]
    pub runs: usize,
}

fn one() -> usize {
    1
}

/// What the lockstep and the pool need of a scenario: its scene for SUMO, a stepper per run,
/// its size and its time. The paper's loops ([`Scenario`]: the controller commands every
/// follower's speed) and Plexe's presets ([`platoon_scenario::LookAheadScenario`]: SUMO's CC
/// model drives them, [`plexe`]) are both.
pub trait Cosimulated: Sync {
    fn steps(&self) -> usize;
    fn step_length(&self) -> f64;
    fn followers(&self) -> usize;
    /// The scenario's text and file, for the recording.
    fn source(&self) -> &str;
    /// The seed its runs draw from (the file's, or `--seed`'s).
    fn seed(&self) -> u64;
    fn path(&self) -> &Path;
    /// The scene of run `run` (`world`: with the world geometry).
    fn scene_message(
        &self,
        run: u64,
        world: bool,
    ) -> Result<platoon_wire::SceneMessage, CosimError>;
    /// Run `run`'s stepper: state in, command out.
    fn stepper(&self, run: u64) -> Result<Box<dyn RunStepper>, CosimError>;
}

/// One run's controller side of the lockstep ([`step::Stepper`], [`plexe::PlexeStepper`]).
pub trait RunStepper: Send {
    /// Takes step `k`'s state; the command for the bridge, or `None` after the last step.
    fn step(&mut self, state: State) -> Result<Option<Command>, String>;
    /// The last state taken, its followers' tracking errors and the command answered.
    fn last(&self) -> Option<(&State, &[f64], Option<&Command>)>;
    /// The finished run.
    fn finish(
        self: Box<Self>,
        timing: Option<Timing>,
        geometry: Option<platoon_wire::Geometry>,
    ) -> RunResult;
}

impl Cosimulated for Scenario {
    fn steps(&self) -> usize {
        self.steps
    }
    fn step_length(&self) -> f64 {
        self.step_length
    }
    fn followers(&self) -> usize {
        self.vehicles.len()
    }
    fn source(&self) -> &str {
        &self.source
    }
    fn seed(&self) -> u64 {
        self.seed
    }
    fn path(&self) -> &Path {
        &self.path
    }
    fn scene_message(
        &self,
        run: u64,
        world: bool,
    ) -> Result<platoon_wire::SceneMessage, CosimError> {
        scene_message(self, run, world)
    }
    fn stepper(&self, run: u64) -> Result<Box<dyn RunStepper>, CosimError> {
        Ok(Box::new(step::Stepper::new(self, run)?))
    }
}

/// The scene as the bridge takes it (`bridge/platoon_bridge/scene.py`, `SceneConfig`).
/// `world`: the bridge reports the world geometry for this run.
pub fn scene_message(
    s: &Scenario,
    run: u64,
    world: bool,
) -> Result<platoon_wire::SceneMessage, CosimError> {
    use platoon_wire::{Member, SceneMessage};
    let sumo = s.sumo.as_ref().ok_or_else(|| {
        CosimError::Setup(format!(
            "{}: no [sumo] table: nothing to co-simulate",
            s.path.display()
        ))
    })?;
    let mut members = vec![Member {
        id: "leader".into(),
        length: platoon_scenario::DEFAULT_LENGTH,
        min_gap: 0.0,
        start_gap: None,
    }];
    let y = s.start_positions();
    members.extend(s.vehicles.iter().map(|v| {
        Member {
            id: format!("f{}", v.index),
            length: v.length,
            min_gap: v.min_gap,
            // Formed in motion: the paper frame's spacing plus the standstill gap.
            start_gap: (s.start == platoon_scenario::Start::Cruise)
                .then(|| v.min_gap + y[v.index - 1] - y[v.index]),
        }
    }));
    let mut scene = sumo_scene(sumo, s.step_length, s.seed, run, members, world);
    scene.leader_driven_by_sumo = matches!(s.leader, platoon_scenario::Leader::Sumo { .. });
    scene.depart_speed = match s.start {
        platoon_scenario::Start::Rest => 0.0,
        platoon_scenario::Start::Cruise => s.leader.initial_speed(),
    };
    scene.channel = s
        .ns3
        .clone()
        .map(|c| platoon_wire::Ns3Channel { seed: s.seed, ..c });
    Ok(SceneMessage {
        steps: s.steps,
        run,
        scene,
        batch: Vec::new(),
    })
}

/// The bridge's scene of a scenario's `[sumo]` table for run `run` (SUMO's seed from the
/// scenario's `seed` and `sumo.traffic`): a leader that the controller commands, inserted at
/// rest, no channel in the bridge, the controller commanding every follower; the callers set
/// what differs.
pub(crate) fn sumo_scene(
    sumo: &platoon_scenario::SumoScene,
    step_length: f64,
    seed: u64,
    run: u64,
    members: Vec<platoon_wire::Member>,
    world: bool,
) -> platoon_wire::Scene {
    platoon_wire::Scene {
        net: sumo.net.to_bridge(),
        routes: sumo.routes.iter().map(|f| f.to_bridge()).collect(),
        additional: sumo.additional.iter().map(|f| f.to_bridge()).collect(),
        route: sumo.route.clone(),
        depart_pos: sumo.depart_pos,
        depart_lane: sumo.depart_lane,
        lane_changes: sumo.lane_changes,
        begin: sumo.begin,
        step_length,
        respect_limits: sumo.respect_limits,
        vtype: platoon_wire::VehicleType {
            accel: sumo.accel,
            decel: sumo.decel,
            max_speed: sumo.max_speed,
        },
        options: sumo.options.clone(),
        seed: sumo.traffic.sumo_seed(seed, run),
        members,
        leader_driven_by_sumo: false,
        world,
        depart_speed: 0.0,
        channel: None,
        plexe: None,
    }
}

/// The Python of the project's virtual environment.
pub fn default_python(root: &Path) -> PathBuf {
    root.join(".venv/bin/python")
}
