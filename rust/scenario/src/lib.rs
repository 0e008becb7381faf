//! Scenario files: one TOML file describes one experiment, for analysis, simulation and
//! co-simulation alike.
//!
//! The file is parsed with serde into a raw form ([`raw`], with spans), then validated into
//! the typed [`Scenario`]; no other crate sees unvalidated input. Every error names the file,
//! the line and the field ([`ScenarioError`]).
//!
//! Frame and units follow the paper (NOTES.md item 4): positions in metres, one step of
//! `step_length` seconds, the paper's headway `h_i = headway / step_length` in steps, and the
//! leader `y_0(k)` in metres. All states start at zero in the paper's frame.

mod error;
pub mod overrides;
mod raw;

pub use error::ScenarioError;
pub use overrides::{OverrideError, Overrides};

use error::Source;
use nalgebra::{DMatrix, DVector, RowDVector};
use platoon_channel::{ChainError, ChannelModel, Distance, MarkovChain, MarkovLinks};
use platoon_lti::{Root, TransferFunction};
use platoon_mss::{Platoon, Strategy, VehicleBlocks, VehicleModel};
use raw::{
    ListOrLists, NumOrList, RawChannels, RawLeader, RawRoot, RawScenario, RawSumo, RawTf,
    RawVehicle,
};
use std::path::{Path, PathBuf};
use toml::Spanned;

/// The leader's trajectory.
#[derive(Debug, Clone, PartialEq)]
pub enum Leader {
    /// `y_0(k) = speed * Ts * k`.
    Constant { speed: f64 },
    /// Piecewise constant acceleration from `initial_speed`:
    /// `y_0(k+1) = y_0(k) + v(k) Ts`, `v(k+1) = max(0, v(k) + a(k Ts) Ts)`, with `a(t)` the
    /// acceleration of the first segment with `t < until`, and 0 after the last one.
    Profile {
        initial_speed: f64,
        segments: Vec<Segment>,
    },
    /// Driven by SUMO's own car-following in the co-simulation (`driven_by = "sumo"`): the
    /// prediction then uses the recorded trajectory. `nominal_speed` (the optional `speed`)
    /// stands in for it where no run exists (`analyze`, `predict`).
    Sumo { nominal_speed: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub until: f64,
    pub accel: f64,
}

impl Leader {
    fn accel(&self, t: f64) -> f64 {
        match self {
            Leader::Constant { .. } | Leader::Sumo { .. } => 0.0,
            Leader::Profile { segments, .. } => segments
                .iter()
                .find(|s| t < s.until)
                .map_or(0.0, |s| s.accel),
        }
    }

    fn initial_speed(&self) -> f64 {
        match self {
            Leader::Constant { speed } => *speed,
            Leader::Sumo { nominal_speed } => *nominal_speed,
            Leader::Profile { initial_speed, .. } => *initial_speed,
        }
    }

    /// `y_0(k)` for `k = 0..=steps` [m].
    pub fn trajectory(&self, ts: f64, steps: usize) -> Vec<f64> {
        let mut y = Vec::with_capacity(steps + 1);
        let (mut pos, mut v) = (0.0, self.initial_speed());
        for k in 0..=steps {
            y.push(pos);
            pos += v * ts;
            v = (v + self.accel(k as f64 * ts) * ts).max(0.0);
        }
        y
    }

    /// The slope `m_0` [m/step] of the ramp the leader converges to (Assumption 3.3).
    pub fn final_slope(&self, ts: f64) -> f64 {
        let end = match self {
            Leader::Constant { .. } | Leader::Sumo { .. } => 0.0,
            Leader::Profile { segments, .. } => segments.last().map_or(0.0, |s| s.until),
        };
        let k_end = (end / ts).ceil() + 1.0;
        let mut v = self.initial_speed();
        if k_end <= 1e7 {
            // Step by step, as the trajectory does.
            for k in 0..=k_end as usize {
                v = (v + self.accel(k as f64 * ts) * ts).max(0.0);
            }
        } else if let Leader::Profile { segments, .. } = self {
            // A profile far longer than any horizon: segment by segment, so that it takes
            // no time (the speed is linear in a segment, and once clamped at 0 by a braking
            // segment it stays there until the segment ends).
            let mut from = 0.0f64;
            for seg in segments {
                let steps = ((seg.until / ts).ceil() - (from / ts).ceil()).max(0.0);
                v = (v + seg.accel * ts * steps).max(0.0);
                from = seg.until;
            }
        }
        v * ts
    }
}

/// A file of a SUMO scene: a path (resolved against the scenario's folder) or a file inside
/// the installed SUMO package (`sumo:<path>`, resolved by the bridge).
#[derive(Debug, Clone, PartialEq)]
pub enum SumoFile {
    Path(PathBuf),
    Package(String),
}

impl SumoFile {
    /// The form the bridge takes: an absolute path, or `sumo:<path>`.
    pub fn to_bridge(&self) -> String {
        match self {
            SumoFile::Path(p) => p.display().to_string(),
            SumoFile::Package(p) => format!("sumo:{p}"),
        }
    }
}

/// The `[sumo]` table: the road scene of a co-simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct SumoScene {
    pub net: SumoFile,
    pub routes: Vec<SumoFile>,
    pub additional: Vec<SumoFile>,
    /// The edges the platoon drives, in order.
    pub route: Vec<String>,
    /// Where the leader's front starts on the first edge [m].
    pub depart_pos: f64,
    pub depart_lane: u32,
    /// SUMO time at which the platoon is inserted (warm-up for traffic) [s].
    pub begin: f64,
    /// false: commands are realised exactly; true: the vehicle type's limits apply.
    pub respect_limits: bool,
    pub accel: f64,
    pub decel: f64,
    pub max_speed: f64,
    /// Extra SUMO options, passed as argv (never through a shell).
    pub options: Vec<String>,
}

/// SUMO options that the bridge sets itself; a scene may not give them.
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

/// How a follower's loop is described.
#[derive(Debug, Clone, PartialEq)]
pub enum VehicleKind {
    /// Plant, controller, headway and a named strategy. The controller here already
    /// includes the gain schedule, if any.
    Blocks {
        plant: TransferFunction,
        controller: TransferFunction,
        blocks: VehicleBlocks,
    },
    /// `F_i` given directly.
    Custom(VehicleModel),
}

/// One follower, `index` = 1..N.
#[derive(Debug, Clone, PartialEq)]
pub struct Vehicle {
    pub index: usize,
    /// Which `[[vehicles]]` entry it came from (0-based).
    pub entry: usize,
    pub kind: VehicleKind,
    pub model: VehicleModel,
    pub strategy: Option<Strategy>,
    pub headway: f64,
    pub p: f64,
    pub length: f64,
    pub min_gap: f64,
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub description: Option<String>,
    pub path: PathBuf,
    /// The file's text, kept for records.
    pub source: String,
    pub step_length: f64,
    pub steps: usize,
    pub leader: Leader,
    pub vehicles: Vec<Vehicle>,
    /// The channel model, with the arrival probabilities `p_i` it implies.
    pub channel: ChannelModel,
    pub seed: u64,
    /// The road scene, for co-simulation.
    pub sumo: Option<SumoScene>,
}

const MAX_FOLLOWERS: usize = 1_000_000;
const MAX_STEPS: usize = 100_000_000;

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            file: path.display().to_string(),
            line: None,
            column: None,
            field: String::new(),
            message: format!("cannot read the file: {e}"),
        })?;
        Self::parse(&text, path)
    }

    /// Validates scenario text; `path` names the file in errors and anchors relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let src = Source { file: &file, text };
        let raw: RawScenario = toml::from_str(text).map_err(|e| {
            let span = e.span();
            let field = span
                .as_ref()
                .map(|s| src.field_at(s.start))
                .unwrap_or_default();
            src.error(span, field, e.message().trim().to_string())
        })?;
        validate(&src, raw, path)
    }

    /// `y_0(k)`, `k = 0..=steps`.
    pub fn leader_trajectory(&self) -> Vec<f64> {
        self.leader.trajectory(self.step_length, self.steps)
    }

    /// `P_Θ` as the analysis needs it: the model's declared covariance.
    pub fn p_theta(&self) -> DMatrix<f64> {
        self.channel.declared().p_theta
    }

    /// The platoon of Lemma 1; over Markov-modulated links, the Markov jump linear system
    /// (its `p_i` and `P_Θ` are the chains' stationary marginals).
    pub fn platoon(&self) -> Platoon {
        let models = || self.vehicles.iter().map(|v| v.model.clone()).collect();
        if let ChannelModel::Markov { links, .. } = &self.channel {
            return Platoon::markov(models(), links.clone())
                .expect("validated scenarios form valid platoons");
        }
        let p: Vec<f64> = self.vehicles.iter().map(|v| v.p).collect();
        Platoon::new(
            self.vehicles.iter().map(|v| v.model.clone()).collect(),
            p,
            self.p_theta(),
        )
        .expect("validated scenarios form valid platoons")
    }
}

/// Vehicle length [m] when the scenario does not give one.
pub const DEFAULT_LENGTH: f64 = 5.0;
/// Standstill gap [m] when the scenario does not give one.
pub const DEFAULT_MIN_GAP: f64 = 2.0;

fn optional_nonneg(
    src: &Source,
    x: &Option<Spanned<f64>>,
    field: &str,
    default: f64,
) -> Result<f64, ScenarioError> {
    match x {
        None => Ok(default),
        Some(s) => {
            let val = finite(src, s, field)?;
            if val < 0.0 {
                Err(src.error(span(s), field, format!("expected a value >= 0, got {val}")))
            } else {
                Ok(val)
            }
        }
    }
}

fn span<T>(s: &Spanned<T>) -> Option<std::ops::Range<usize>> {
    Some(s.span())
}

fn finite(src: &Source, v: &Spanned<f64>, field: &str) -> Result<f64, ScenarioError> {
    let x = *v.get_ref();
    if x.is_finite() {
        Ok(x)
    } else {
        Err(src.error(span(v), field, format!("expected a finite number, got {x}")))
    }
}

fn validate(src: &Source, raw: RawScenario, path: &Path) -> Result<Scenario, ScenarioError> {
    let name = raw.name.get_ref().trim().to_string();
    if name.is_empty() {
        return Err(src.error(span(&raw.name), "name", "expected a non-empty name"));
    }
    let step_length = finite(src, &raw.step_length, "step_length")?;
    if step_length <= 0.0 {
        return Err(src.error(
            span(&raw.step_length),
            "step_length",
            format!("expected a sample period > 0 s, got {step_length}"),
        ));
    }
    let steps = *raw.steps.get_ref();
    if steps < 1 || steps as u64 > MAX_STEPS as u64 {
        return Err(src.error(
            span(&raw.steps),
            "steps",
            format!("expected a horizon of 1..={MAX_STEPS} steps, got {steps}"),
        ));
    }
    let leader = validate_leader(src, &raw.leader)?;

    // Expand the entries into followers, then build their loops (a gain schedule needs
    // every p first).
    let mut expanded: Vec<(usize, &Spanned<RawVehicle>)> = Vec::new();
    if raw.vehicles.get_ref().is_empty() {
        return Err(src.error(
            span(&raw.vehicles),
            "vehicles",
            "expected at least one [[vehicles]] entry",
        ));
    }
    for (e, v) in raw.vehicles.get_ref().iter().enumerate() {
        let count = match &v.get_ref().count {
            None => 1,
            Some(c) => {
                let n = *c.get_ref();
                if n < 1 || n as u64 > MAX_FOLLOWERS as u64 {
                    return Err(src.error(
                        span(c),
                        format!("vehicles[{e}].count"),
                        format!("expected a count of 1..={MAX_FOLLOWERS}, got {n}"),
                    ));
                }
                n as usize
            }
        };
        if expanded.len() + count > MAX_FOLLOWERS {
            return Err(src.error(
                span(v),
                format!("vehicles[{e}].count"),
                format!("more than {MAX_FOLLOWERS} followers in all"),
            ));
        }
        expanded.extend(std::iter::repeat_n((e, v), count));
    }
    // The arrival probabilities given per vehicle, then the channel model, which may imply them.
    let mut given_p = Vec::with_capacity(expanded.len());
    let mut nominal_gap = Vec::with_capacity(expanded.len());
    let final_speed = leader.final_slope(step_length) / step_length;
    for (e, v) in &expanded {
        let f = format!("vehicles[{e}].p");
        let p = match &v.get_ref().p {
            None => None,
            Some(sp) => {
                let p = finite(src, sp, &f)?;
                if !(p > 0.0 && p <= 1.0) {
                    return Err(src.error(
                        span(sp),
                        f,
                        format!("expected an arrival probability in (0, 1], got {p}"),
                    ));
                }
                Some(p)
            }
        };
        given_p.push(p);
        let vr = v.get_ref();
        let min_gap = optional_nonneg(
            src,
            &vr.min_gap,
            &format!("vehicles[{e}].min_gap"),
            DEFAULT_MIN_GAP,
        )?;
        let headway = optional_nonneg(src, &vr.headway, &format!("vehicles[{e}].headway"), 0.0)?;
        nominal_gap.push(min_gap + headway * final_speed);
    }
    let (channel, seed) = validate_channels(
        src,
        raw.channels.as_ref(),
        &expanded,
        &given_p,
        &nominal_gap,
    )?;
    let ps = channel.declared().mean;
    let mut vehicles = Vec::with_capacity(expanded.len());
    let mut cache: Option<(usize, f64, Vehicle)> = None;
    for (idx, (e, v)) in expanded.iter().enumerate() {
        let window = v.get_ref().gain_schedule_window.as_ref();
        let tau = match window {
            None => 1.0,
            Some(w) => {
                let n = *w.get_ref();
                if n < 1 {
                    return Err(src.error(
                        span(w),
                        format!("vehicles[{e}].gain_schedule_window"),
                        format!("expected a window of at least 1 link, got {n}"),
                    ));
                }
                let lo = (idx + 1).saturating_sub(n as usize);
                ps[lo..=idx].iter().sum::<f64>() / (idx + 1 - lo) as f64
            }
        };
        // Followers repeated from one entry without a schedule share one validated loop.
        if let Some((ce, ctau, veh)) = &cache {
            if *ce == *e && *ctau == tau {
                let mut veh = veh.clone();
                veh.index = idx + 1;
                vehicles.push(veh);
                continue;
            }
        }
        let veh = validate_vehicle(src, *e, idx + 1, v, step_length, ps[idx], tau)?;
        cache = Some((*e, tau, veh.clone()));
        vehicles.push(veh);
    }
    Ok(Scenario {
        name,
        description: raw.description,
        path: path.to_path_buf(),
        source: src.text.to_string(),
        step_length,
        steps: steps as usize,
        leader,
        vehicles,
        channel,
        seed,
        sumo: match &raw.sumo {
            None => None,
            Some(s) => Some(validate_sumo(src, s, path)?),
        },
    })
}

fn validate_leader(src: &Source, raw: &Spanned<RawLeader>) -> Result<Leader, ScenarioError> {
    let l = raw.get_ref();
    match l.driven_by.as_ref().map(|d| (d.get_ref().as_str(), d)) {
        None | Some(("commanded", _)) => {}
        Some(("sumo", d)) => {
            if let Some(s) = &l.segments {
                return Err(src.error(
                    span(s),
                    "leader.segments",
                    "a leader driven by SUMO has no commanded profile",
                ));
            }
            let nominal_speed = match &l.speed {
                None => 0.0,
                Some(s) => finite(src, s, "leader.speed")?.max(0.0),
            };
            let _ = d;
            return Ok(Leader::Sumo { nominal_speed });
        }
        Some((other, d)) => {
            return Err(src.error(
                span(d),
                "leader.driven_by",
                format!("unknown value \"{other}\"; expected \"commanded\" or \"sumo\""),
            ));
        }
    }
    match (&l.speed, &l.segments) {
        (Some(s), None) => {
            if let Some(i) = &l.initial_speed {
                return Err(src.error(
                    span(i),
                    "leader.initial_speed",
                    "goes with `segments`, not with `speed`",
                ));
            }
            let speed = finite(src, s, "leader.speed")?;
            if speed < 0.0 {
                return Err(src.error(
                    span(s),
                    "leader.speed",
                    format!("expected a speed >= 0 m/s, got {speed}"),
                ));
            }
            Ok(Leader::Constant { speed })
        }
        (None, Some(segs)) => {
            let initial_speed = match &l.initial_speed {
                Some(i) => finite(src, i, "leader.initial_speed")?,
                None => 0.0,
            };
            if initial_speed < 0.0 {
                return Err(src.error(
                    span(l.initial_speed.as_ref().unwrap()),
                    "leader.initial_speed",
                    format!("expected a speed >= 0 m/s, got {initial_speed}"),
                ));
            }
            let mut segments = Vec::new();
            let mut last = 0.0;
            for (k, s) in segs.get_ref().iter().enumerate() {
                let until = finite(
                    src,
                    &s.get_ref().until,
                    &format!("leader.segments[{k}].until"),
                )?;
                let accel = finite(
                    src,
                    &s.get_ref().accel,
                    &format!("leader.segments[{k}].accel"),
                )?;
                if until <= last {
                    return Err(src.error(span(&s.get_ref().until), format!("leader.segments[{k}].until"), format!("expected a time after {last} s (segments in increasing order), got {until}")));
                }
                last = until;
                segments.push(Segment { until, accel });
            }
            Ok(Leader::Profile {
                initial_speed,
                segments,
            })
        }
        (Some(_), Some(s)) => Err(src.error(
            span(s),
            "leader.segments",
            "give either `speed` or `segments`, not both",
        )),
        (None, None) => Err(src.error(
            span(raw),
            "leader",
            "expected `speed = ...` or `segments = [...]`",
        )),
    }
}

fn roots(list: &[RawRoot]) -> Vec<Root> {
    list.iter()
        .map(|r| match r {
            RawRoot::Real(x) => Root::Real(*x),
            RawRoot::Pair([re, im]) => Root::Pair { re: *re, im: *im },
        })
        .collect()
}

fn transfer_function(
    src: &Source,
    raw: &Spanned<RawTf>,
    field: &str,
) -> Result<TransferFunction, ScenarioError> {
    let t = raw.get_ref();
    let err = |m: String| src.error(span(raw), field, m);
    let zpk = t.zeros.is_some() || t.poles.is_some() || t.gain.is_some();
    let coef = t.num.is_some() || t.den.is_some();
    let tf = match (zpk, coef) {
        (true, false) => {
            let poles = t
                .poles
                .as_ref()
                .ok_or_else(|| err("zero-pole-gain form needs `poles`".into()))?;
            TransferFunction::from_zpk(
                &roots(t.zeros.as_deref().unwrap_or(&[])),
                &roots(poles),
                t.gain.unwrap_or(1.0),
            )
        }
        (false, true) => {
            let (Some(num), Some(den)) = (&t.num, &t.den) else {
                return Err(err("coefficient form needs both `num` and `den`".into()));
            };
            TransferFunction::from_coefficients(num, den)
        }
        (true, true) => {
            return Err(err(
                "give either { zeros, poles, gain } or { num, den }, not both".into(),
            ))
        }
        (false, false) => {
            return Err(err("expected { zeros, poles, gain } or { num, den }".into()))
        }
    };
    tf.map_err(|e| err(e.to_string()))
}

fn matrix(
    src: &Source,
    rows: &[Vec<f64>],
    field: String,
    span: Option<std::ops::Range<usize>>,
) -> Result<DMatrix<f64>, ScenarioError> {
    let r = rows.len();
    let c = rows.first().map_or(0, |x| x.len());
    if rows.iter().any(|x| x.len() != c) {
        return Err(src.error(span, field, "rows of different lengths"));
    }
    Ok(DMatrix::from_fn(r, c, |i, j| rows[i][j]))
}

fn validate_vehicle(
    src: &Source,
    e: usize,
    index: usize,
    raw: &Spanned<RawVehicle>,
    step_length: f64,
    p: f64,
    tau: f64,
) -> Result<Vehicle, ScenarioError> {
    let v = raw.get_ref();
    let at = |name: &str| format!("vehicles[{e}].{name}");
    let nonneg = |x: &Option<Spanned<f64>>, name: &str, default: f64| {
        optional_nonneg(src, x, &at(name), default)
    };
    let length = nonneg(&v.length, "length", DEFAULT_LENGTH)?;
    let min_gap = nonneg(&v.min_gap, "min_gap", DEFAULT_MIN_GAP)?;
    let strategy_name = v.strategy.get_ref().as_str();
    if strategy_name == "custom" {
        let Some(c) = &v.custom else {
            return Err(src.error(span(&v.strategy), at("custom"), "strategy \"custom\" needs a `custom = { a, b, c_y, c_zeta, c_v, d_zeta, d_v }` table"));
        };
        let cs = span(c);
        let cr = c.get_ref();
        let model = VehicleModel::custom(
            matrix(src, &cr.a, at("custom.a"), cs.clone())?,
            matrix(src, &cr.b, at("custom.b"), cs.clone())?,
            RowDVector::from_row_slice(&cr.c_y),
            RowDVector::from_row_slice(&cr.c_zeta),
            matrix(src, &cr.c_v, at("custom.c_v"), cs.clone())?,
            cr.d_zeta,
            DVector::from_row_slice(&cr.d_v),
        )
        .map_err(|err| src.error(cs, at("custom"), format!("follower {index}: {err}")))?;
        let headway = nonneg(&v.headway, "headway", 0.0)?;
        return Ok(Vehicle {
            index,
            entry: e,
            kind: VehicleKind::Custom(model.clone()),
            model,
            strategy: None,
            headway,
            p,
            length,
            min_gap,
        });
    }
    if let Some(c) = &v.custom {
        return Err(src.error(
            span(c),
            at("custom"),
            "goes with strategy = \"custom\" only",
        ));
    }
    let strategy = Strategy::from_name(strategy_name).ok_or_else(|| {
        let names: Vec<&str> = Strategy::ALL.iter().map(|s| s.name()).collect();
        src.error(
            span(&v.strategy),
            at("strategy"),
            format!(
                "unknown strategy \"{strategy_name}\"; expected one of {}, custom",
                names.join(", ")
            ),
        )
    })?;
    let plant_raw = v
        .plant
        .as_ref()
        .ok_or_else(|| src.error(span(raw), at("plant"), "missing: the plant G_i(z)"))?;
    let ctrl_raw = v.controller.as_ref().ok_or_else(|| {
        src.error(
            span(raw),
            at("controller"),
            "missing: the controller K_i(z)",
        )
    })?;
    let head_raw = v
        .headway
        .as_ref()
        .ok_or_else(|| src.error(span(raw), at("headway"), "missing: the time headway [s]"))?;
    let plant = transfer_function(src, plant_raw, &at("plant"))?;
    let controller = transfer_function(src, ctrl_raw, &at("controller"))?.scaled(1.0 / tau);
    let headway = finite(src, head_raw, &at("headway"))?;
    if headway < 0.0 {
        return Err(src.error(
            span(head_raw),
            at("headway"),
            format!("expected a headway >= 0 s, got {headway}"),
        ));
    }
    let h = headway / step_length;
    let blocks = VehicleBlocks::new(&plant, &controller, h, strategy).map_err(|err| {
        use platoon_mss::ModelError as M;
        let (field, s) = match err {
            M::Plant(_) | M::PlantNotStrictlyProper { .. } | M::PlantWithoutIntegrator => {
                (at("plant"), span(plant_raw))
            }
            M::Headway(_) => (at("headway"), span(head_raw)),
            _ => (at("controller"), span(ctrl_raw)),
        };
        src.error(s, field, format!("follower {index}: {err}"))
    })?;
    let model = VehicleModel::from_blocks(&blocks);
    Ok(Vehicle {
        index,
        entry: e,
        kind: VehicleKind::Blocks {
            plant,
            controller,
            blocks,
        },
        model,
        strategy: Some(strategy),
        headway,
        p,
        length,
        min_gap,
    })
}

fn sumo_file(
    src: &Source,
    value: &str,
    sp: Option<std::ops::Range<usize>>,
    field: &str,
    base: &Path,
) -> Result<SumoFile, ScenarioError> {
    if let Some(inner) = value.strip_prefix("sumo:") {
        if inner.is_empty() || inner.contains("..") {
            return Err(src.error(
                sp,
                field,
                format!("\"{value}\": expected sumo:<path inside the SUMO package>"),
            ));
        }
        return Ok(SumoFile::Package(inner.to_string()));
    }
    let p = base.join(value);
    if !p.is_file() {
        return Err(src.error(sp, field, format!("file not found: {}", p.display())));
    }
    Ok(SumoFile::Path(p.canonicalize().unwrap_or(p)))
}

/// The route against the network: every edge is a normal edge of the net, and each one leads
/// to the next (a `<connection>` from one to the other). A `sumo:` network is checked by SUMO
/// itself when the bridge loads it.
fn check_route(net: &Path, route: &[String]) -> Result<(), String> {
    let text = std::fs::read_to_string(net)
        .map_err(|e| format!("cannot read the net {}: {e}", net.display()))?;
    let doc = roxmltree::Document::parse(&text)
        .map_err(|e| format!("the net {} is not valid XML: {e}", net.display()))?;
    let mut edges = std::collections::HashSet::new();
    let mut connected = std::collections::HashSet::new();
    for node in doc.root_element().children().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "edge" if node.attribute("function") != Some("internal") => {
                if let Some(id) = node.attribute("id") {
                    edges.insert(id);
                }
            }
            "connection" => {
                if let (Some(a), Some(b)) = (node.attribute("from"), node.attribute("to")) {
                    connected.insert((a, b));
                }
            }
            _ => {}
        }
    }
    if edges.is_empty() {
        return Err(format!(
            "the net {} has no edges: is it a SUMO network?",
            net.display()
        ));
    }
    for e in route {
        if !edges.contains(e.as_str()) {
            return Err(format!("edge \"{e}\" is not in the net {}", net.display()));
        }
    }
    for w in route.windows(2) {
        if !connected.contains(&(w[0].as_str(), w[1].as_str())) {
            return Err(format!(
                "the route is not connected: no connection from edge \"{}\" to edge \"{}\" in the net {}",
                w[0],
                w[1],
                net.display()
            ));
        }
    }
    Ok(())
}

fn validate_sumo(
    src: &Source,
    raw: &Spanned<RawSumo>,
    path: &Path,
) -> Result<SumoScene, ScenarioError> {
    let r = raw.get_ref();
    let base = path.parent().unwrap_or(Path::new("."));
    let net = sumo_file(src, r.net.get_ref(), span(&r.net), "sumo.net", base)?;
    let list =
        |v: &Option<Spanned<Vec<String>>>, field: &str| -> Result<Vec<SumoFile>, ScenarioError> {
            match v {
                None => Ok(vec![]),
                Some(l) => l
                    .get_ref()
                    .iter()
                    .map(|f| sumo_file(src, f, span(l), field, base))
                    .collect(),
            }
        };
    let routes = list(&r.routes, "sumo.routes")?;
    let additional = list(&r.additional, "sumo.additional")?;
    let route = r.route.get_ref().clone();
    if route.is_empty() || route.iter().any(|e| e.trim().is_empty()) {
        return Err(src.error(
            span(&r.route),
            "sumo.route",
            "expected the platoon's edges, in order",
        ));
    }
    if let SumoFile::Path(net_path) = &net {
        check_route(net_path, &route).map_err(|m| src.error(span(&r.route), "sumo.route", m))?;
    }
    let depart_pos = finite(src, &r.depart_pos, "sumo.depart_pos")?;
    if depart_pos < 0.0 {
        return Err(src.error(
            span(&r.depart_pos),
            "sumo.depart_pos",
            format!("expected a position >= 0 m, got {depart_pos}"),
        ));
    }
    let depart_lane = match &r.depart_lane {
        None => 0,
        Some(l) if *l.get_ref() >= 0 => *l.get_ref() as u32,
        Some(l) => {
            return Err(src.error(
                span(l),
                "sumo.depart_lane",
                format!("expected a lane index >= 0, got {}", l.get_ref()),
            ))
        }
    };
    let begin = match &r.begin {
        None => 0.0,
        Some(b) => {
            let v = finite(src, b, "sumo.begin")?;
            if v < 0.0 {
                return Err(src.error(
                    span(b),
                    "sumo.begin",
                    format!("expected a time >= 0 s, got {v}"),
                ));
            }
            v
        }
    };
    let vt = r.vtype.as_ref();
    let positive = |x: Option<f64>, name: &str, default: f64| -> Result<f64, ScenarioError> {
        let v = x.unwrap_or(default);
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(src.error(
                vt.and_then(span),
                format!("sumo.vtype.{name}"),
                format!("expected a value > 0, got {v}"),
            ))
        }
    };
    let (accel, decel, max_speed) = match vt {
        None => (2.6, 4.5, 50.0),
        Some(v) => {
            let v = v.get_ref();
            (
                positive(v.accel, "accel", 2.6)?,
                positive(v.decel, "decel", 4.5)?,
                positive(v.max_speed, "max_speed", 50.0)?,
            )
        }
    };
    let options = r
        .options
        .as_ref()
        .map_or_else(Vec::new, |o| o.get_ref().clone());
    for opt in &options {
        let name = opt.split('=').next().unwrap_or(opt);
        if BRIDGE_SUMO_OPTIONS.contains(&name) {
            return Err(src.error(
                r.options.as_ref().and_then(span),
                "sumo.options",
                format!("{name} is set by the bridge itself; remove it"),
            ));
        }
    }
    Ok(SumoScene {
        net,
        routes,
        additional,
        route,
        depart_pos,
        depart_lane,
        begin,
        respect_limits: r.respect_limits.unwrap_or(false),
        accel,
        decel,
        max_speed,
        options,
    })
}

/// Values of a per-link parameter: one for all links or one per link, each in `[lo, hi]`.
fn per_link(
    src: &Source,
    raw: &Option<Spanned<NumOrList>>,
    field: &str,
    n: usize,
    lo: f64,
    hi: f64,
) -> Result<Vec<f64>, ScenarioError> {
    let full = format!("channels.{field}");
    let Some(r) = raw else {
        return Err(src.error(None, full, "missing: needed by this channel model"));
    };
    let values = match r.get_ref() {
        NumOrList::One(x) => vec![*x; n],
        NumOrList::Many(v) if v.len() == n => v.clone(),
        NumOrList::Many(v) => {
            return Err(src.error(
                span(r),
                full,
                format!(
                    "expected one number, or one per link ({n}), got {}",
                    v.len()
                ),
            ));
        }
    };
    if let Some(bad) = values
        .iter()
        .find(|x| !(x.is_finite() && **x >= lo && **x <= hi))
    {
        return Err(src.error(
            span(r),
            full,
            format!("expected values in [{lo}, {hi}], got {bad}"),
        ));
    }
    Ok(values)
}

fn validate_channels(
    src: &Source,
    raw: Option<&Spanned<RawChannels>>,
    followers: &[(usize, &Spanned<RawVehicle>)],
    given_p: &[Option<f64>],
    default_gap: &[f64],
) -> Result<(ChannelModel, u64), ScenarioError> {
    let n = followers.len();
    let p_field = |i: usize| format!("vehicles[{}].p", followers[i].0);
    let p_span = |i: usize| {
        followers[i]
            .1
            .get_ref()
            .p
            .as_ref()
            .map_or_else(|| span(followers[i].1), span)
    };
    // Models that take p from the vehicles need every one of them.
    let required_p = || -> Result<Vec<f64>, ScenarioError> {
        (0..n)
            .map(|i| {
                given_p[i].ok_or_else(|| {
                    src.error(
                        span(followers[i].1),
                        p_field(i),
                        "missing: the arrival probability of the link from the vehicle ahead",
                    )
                })
            })
            .collect()
    };
    // Models that imply p: a p given on a vehicle must agree.
    let check_implied = |p: &[f64], model: &str| -> Result<(), ScenarioError> {
        for i in 0..n {
            if let Some(g) = given_p[i] {
                if (g - p[i]).abs() > 1e-6 {
                    return Err(src.error(p_span(i), p_field(i), format!("p = {g}, but the {model} channel parameters give p = {:.9} for this link; remove p or make them agree", p[i])));
                }
            }
        }
        Ok(())
    };
    let Some(raw) = raw else {
        return Ok((ChannelModel::Independent { p: required_p()? }, 0));
    };
    let c = raw.get_ref();
    let seed = match &c.seed {
        None => 0,
        Some(s) => {
            let v = *s.get_ref();
            if v < 0 {
                return Err(src.error(
                    span(s),
                    "channels.seed",
                    format!("expected a seed >= 0, got {v}"),
                ));
            }
            v as u64
        }
    };
    let model = c
        .model
        .as_ref()
        .map_or("independent", |m| m.get_ref().as_str());
    let model_span = c.model.as_ref().map_or_else(|| span(raw), span);
    // Fields each model takes; any other present field is an error.
    let present: [(&str, Option<std::ops::Range<usize>>); 17] = [
        ("loss_rate", c.loss_rate.as_ref().and_then(span)),
        ("shared", c.shared.as_ref().and_then(span)),
        ("transition", c.transition.as_ref().and_then(span)),
        ("arrival", c.arrival.as_ref().and_then(span)),
        ("shock", c.shock.as_ref().and_then(span)),
        ("covariance", c.covariance.as_ref().and_then(span)),
        ("p_good_to_bad", c.p_good_to_bad.as_ref().and_then(span)),
        ("p_bad_to_good", c.p_bad_to_good.as_ref().and_then(span)),
        ("loss_good", c.loss_good.as_ref().and_then(span)),
        ("loss_bad", c.loss_bad.as_ref().and_then(span)),
        ("tx_power_dbm", c.tx_power_dbm.as_ref().and_then(span)),
        (
            "reference_loss_db",
            c.reference_loss_db.as_ref().and_then(span),
        ),
        (
            "reference_distance_m",
            c.reference_distance_m.as_ref().and_then(span),
        ),
        (
            "path_loss_exponent",
            c.path_loss_exponent.as_ref().and_then(span),
        ),
        ("nakagami_m", c.nakagami_m.as_ref().and_then(span)),
        ("sensitivity_dbm", c.sensitivity_dbm.as_ref().and_then(span)),
        ("nominal_gap", c.nominal_gap.as_ref().and_then(span)),
    ];
    let allowed: &[&str] = match model {
        "independent" => &[],
        "common-shock" => &["shock"],
        "covariance" => &["covariance"],
        "gilbert-elliott" => &[
            "p_good_to_bad",
            "p_bad_to_good",
            "loss_good",
            "loss_bad",
            "loss_rate",
            "shared",
        ],
        "markov" => &["transition", "arrival", "shared"],
        "distance" => &[
            "tx_power_dbm",
            "reference_loss_db",
            "reference_distance_m",
            "path_loss_exponent",
            "nakagami_m",
            "sensitivity_dbm",
            "nominal_gap",
        ],
        other => {
            return Err(src.error(model_span, "channels.model", format!("unknown channel model \"{other}\"; expected independent, common-shock, covariance, gilbert-elliott, markov or distance")));
        }
    };
    for (name, sp) in &present {
        if sp.is_some() && !allowed.contains(name) {
            return Err(src.error(
                sp.clone(),
                format!("channels.{name}"),
                format!("does not go with model = \"{model}\""),
            ));
        }
    }
    let channel = match model {
        "independent" => ChannelModel::Independent { p: required_p()? },
        "common-shock" => {
            let p = required_p()?;
            let s = c.shock.as_ref().ok_or_else(|| src.error(model_span.clone(), "channels.shock", "model = \"common-shock\" needs `shock`, the probability that the shared link state is up"))?;
            let shock = finite(src, s, "channels.shock")?;
            if !(shock > 0.0 && shock <= 1.0) {
                return Err(src.error(
                    span(s),
                    "channels.shock",
                    format!("expected a probability in (0, 1], got {shock}"),
                ));
            }
            if let Some((i, pi)) = p.iter().enumerate().find(|(_, pi)| **pi > shock) {
                return Err(src.error(span(s), "channels.shock", format!("shock = {shock} is below p = {pi} of follower {}: theta_i = s b_i needs p_i <= shock", i + 1)));
            }
            ChannelModel::CommonShock { p, shock }
        }
        "covariance" => {
            let p = required_p()?;
            let cov = c.covariance.as_ref().ok_or_else(|| {
                src.error(
                    model_span.clone(),
                    "channels.covariance",
                    "model = \"covariance\" needs `covariance`, the N x N matrix P_Theta",
                )
            })?;
            let m = matrix(src, cov.get_ref(), "channels.covariance".into(), span(cov))?;
            check_bernoulli_covariance(&m, &p)
                .map_err(|msg| src.error(span(cov), "channels.covariance", msg))?;
            ChannelModel::Covariance { p, p_theta: m }
        }
        "gilbert-elliott" | "markov" => {
            let links = validate_markov(src, c, model, n, model_span.clone())?;
            let p: Vec<f64> = (0..n).map(|i| links.marginal(i)).collect();
            check_implied(&p, model)?;
            ChannelModel::Markov {
                links,
                gilbert_elliott: model == "gilbert-elliott",
            }
        }
        "distance" => {
            let num = |x: &Option<Spanned<f64>>,
                       name: &str,
                       default: f64|
             -> Result<f64, ScenarioError> {
                x.as_ref()
                    .map_or(Ok(default), |s| finite(src, s, &format!("channels.{name}")))
            };
            let positive = |x: &Option<Spanned<f64>>,
                            name: &str,
                            default: f64|
             -> Result<f64, ScenarioError> {
                let v = num(x, name, default)?;
                if v > 0.0 {
                    Ok(v)
                } else {
                    Err(src.error(
                        x.as_ref().and_then(span),
                        format!("channels.{name}"),
                        format!("expected a value > 0, got {v}"),
                    ))
                }
            };
            let model = Distance {
                tx_power_dbm: num(&c.tx_power_dbm, "tx_power_dbm", 20.0)?,
                reference_loss_db: num(&c.reference_loss_db, "reference_loss_db", 47.86)?,
                reference_distance_m: positive(
                    &c.reference_distance_m,
                    "reference_distance_m",
                    1.0,
                )?,
                path_loss_exponent: positive(&c.path_loss_exponent, "path_loss_exponent", 2.75)?,
                nakagami_m: {
                    let m = positive(&c.nakagami_m, "nakagami_m", 1.5)?;
                    if m < 0.5 {
                        return Err(src.error(
                            c.nakagami_m.as_ref().and_then(span),
                            "channels.nakagami_m",
                            format!("expected m >= 0.5 (Nakagami's definition), got {m}"),
                        ));
                    }
                    m
                },
                sensitivity_dbm: num(&c.sensitivity_dbm, "sensitivity_dbm", -92.0)?,
            };
            let nominal_gap = match &c.nominal_gap {
                None => default_gap.to_vec(),
                Some(_) => per_link(src, &c.nominal_gap, "nominal_gap", n, 0.0, f64::MAX)?,
            };
            let p: Vec<f64> = nominal_gap.iter().map(|d| model.arrival(*d)).collect();
            if let Some(i) = p.iter().position(|x| *x <= 0.0) {
                return Err(src.error(
                    model_span,
                    "channels.nominal_gap",
                    format!(
                        "at the nominal gap {:.1} m link {} would never deliver a packet (p = 0)",
                        nominal_gap[i],
                        i + 1
                    ),
                ));
            }
            check_implied(&p, "distance")?;
            ChannelModel::Distance { model, nominal_gap }
        }
        _ => unreachable!("checked above"),
    };
    Ok((channel, seed))
}

/// The chains of a `gilbert-elliott` or `markov` channel model: validated transition matrices
/// (row-stochastic, irreducible) and arrival probabilities in `[0, 1]`, one chain per link or
/// one shared (`shared = true`). Gilbert–Elliott is the two-state chain with state 0 good and
/// state 1 bad, arrival `1 - loss`.
fn validate_markov(
    src: &Source,
    c: &RawChannels,
    model: &str,
    n: usize,
    model_span: Option<std::ops::Range<usize>>,
) -> Result<MarkovLinks, ScenarioError> {
    let shared = c.shared.as_ref().is_some_and(|s| *s.get_ref());
    let chain_error =
        |e: ChainError, field: &str, sp| src.error(sp, field.to_string(), e.to_string());
    let (chains, arrival) = if model == "gilbert-elliott" {
        let gb = per_link(src, &c.p_good_to_bad, "p_good_to_bad", n, 0.0, 1.0)?;
        let bg = per_link(src, &c.p_bad_to_good, "p_bad_to_good", n, 0.0, 1.0)?;
        let lg = per_link(src, &c.loss_good, "loss_good", n, 0.0, 1.0)?;
        let lb = match (&c.loss_bad, &c.loss_rate) {
            (Some(_), Some(r)) => {
                return Err(src.error(
                    span(r),
                    "channels.loss_rate",
                    "give loss_bad or loss_rate, not both",
                ))
            }
            (_, Some(r)) => {
                // loss_bad from the stationary loss rate: L = π_G loss_good + π_B loss_bad.
                let rate = per_link(src, &c.loss_rate, "loss_rate", n, 0.0, 1.0)?;
                let mut lb = Vec::with_capacity(n);
                for i in 0..n {
                    let pb = gb[i] / (gb[i] + bg[i]);
                    let need = (rate[i] - (1.0 - pb) * lg[i]) / pb;
                    if !(pb > 0.0 && (0.0..=1.0 + 1e-12).contains(&need)) {
                        return Err(src.error(
                            span(r),
                            "channels.loss_rate",
                            format!(
                                "link {}: the bad state holds {:.2}% of the time (p_good_to_bad = {}, p_bad_to_good = {}), so a loss rate of {} with loss_good = {} needs loss_bad = {need:.4}, outside [0, 1]",
                                i + 1,
                                100.0 * pb,
                                gb[i],
                                bg[i],
                                rate[i],
                                lg[i]
                            ),
                        ));
                    }
                    lb.push(need.min(1.0));
                }
                lb
            }
            _ => per_link(src, &c.loss_bad, "loss_bad", n, 0.0, 1.0)?,
        };
        let gb_span = c.p_good_to_bad.as_ref().and_then(span);
        let count = if shared { 1 } else { n };
        if shared {
            for (field, v, raw) in [
                ("p_good_to_bad", &gb, &c.p_good_to_bad),
                ("p_bad_to_good", &bg, &c.p_bad_to_good),
            ] {
                if v.iter().any(|x| x.to_bits() != v[0].to_bits()) {
                    return Err(src.error(
                        raw.as_ref().and_then(span),
                        format!("channels.{field}"),
                        "shared = true: one chain drives every link, so give one number",
                    ));
                }
            }
        }
        let mut chains = Vec::with_capacity(count);
        for i in 0..count {
            if gb[i] + bg[i] <= 0.0 {
                return Err(src.error(
                    gb_span,
                    "channels.p_good_to_bad",
                    "p_good_to_bad + p_bad_to_good must be > 0 (the chain must move)",
                ));
            }
            chains.push(
                MarkovChain::gilbert_elliott(gb[i], bg[i])
                    .map_err(|e| chain_error(e, "channels.p_good_to_bad", gb_span.clone()))?,
            );
        }
        let arrival = (0..n).map(|i| vec![1.0 - lg[i], 1.0 - lb[i]]).collect();
        (chains, arrival)
    } else {
        let t = c.transition.as_ref().ok_or_else(|| {
            src.error(
                model_span.clone(),
                "channels.transition",
                "model = \"markov\" needs `transition`, the S x S matrix of Pr(next state | state) (rows sum to 1)",
            )
        })?;
        let t_span = span(t);
        let m = matrix(
            src,
            t.get_ref(),
            "channels.transition".into(),
            t_span.clone(),
        )?;
        let chain =
            MarkovChain::new(m).map_err(|e| chain_error(e, "channels.transition", t_span))?;
        let states = chain.states();
        let a = c.arrival.as_ref().ok_or_else(|| {
            src.error(
                model_span.clone(),
                "channels.arrival",
                format!("model = \"markov\" needs `arrival`: the arrival probability in each of the {states} states, or one such list per link"),
            )
        })?;
        let a_span = span(a);
        let arrival: Vec<Vec<f64>> = match a.get_ref() {
            ListOrLists::One(v) => vec![v.clone(); n],
            ListOrLists::Many(v) if v.len() == n => v.clone(),
            ListOrLists::Many(v) => {
                return Err(src.error(
                    a_span,
                    "channels.arrival",
                    format!(
                        "expected one list for all links, or one per link ({n}), got {} lists",
                        v.len()
                    ),
                ))
            }
        };
        for (i, row) in arrival.iter().enumerate() {
            if row.len() != states {
                return Err(src.error(
                    a_span,
                    "channels.arrival",
                    format!(
                        "link {}: expected one probability per state ({states}), got {}",
                        i + 1,
                        row.len()
                    ),
                ));
            }
            if let Some(bad) = row
                .iter()
                .find(|x| !(x.is_finite() && (0.0..=1.0).contains(*x)))
            {
                return Err(src.error(
                    a_span,
                    "channels.arrival",
                    format!(
                        "link {}: arrival probability {bad} is outside [0, 1]",
                        i + 1
                    ),
                ));
            }
        }
        let chains = vec![chain; if shared { 1 } else { n }];
        (chains, arrival)
    };
    let links = MarkovLinks {
        chains,
        shared,
        arrival,
    };
    if let Some(i) = (0..n).find(|&i| links.marginal(i) <= 0.0) {
        let field = if model == "markov" {
            "arrival"
        } else {
            "loss_bad"
        };
        let sp = if model == "markov" {
            c.arrival.as_ref().and_then(span)
        } else {
            c.loss_bad.as_ref().and_then(span)
        };
        return Err(src.error(
            sp,
            format!("channels.{field}"),
            format!("link {} would never deliver a packet (p = 0)", i + 1),
        ));
    }
    Ok(links)
}

/// Necessary conditions for `m` to be the covariance of a Bernoulli vector with means `p`:
/// size, symmetry, `p_i (1 - p_i)` on the diagonal, the pairwise Fréchet bounds
/// `max(0, p_i + p_j - 1) <= E θ_i θ_j <= min(p_i, p_j)`, and positive semidefiniteness.
pub fn check_bernoulli_covariance(m: &DMatrix<f64>, p: &[f64]) -> Result<(), String> {
    let n = p.len();
    if m.nrows() != n || m.ncols() != n {
        return Err(format!(
            "expected a {n}x{n} matrix (one row per follower), got {}x{}",
            m.nrows(),
            m.ncols()
        ));
    }
    for i in 0..n {
        for j in 0..n {
            let v = m[(i, j)];
            if !v.is_finite() {
                return Err(format!("entry [{i}][{j}] = {v} is not a finite number"));
            }
            if (v - m[(j, i)]).abs() > 1e-12 {
                return Err(format!(
                    "not symmetric: [{i}][{j}] = {v} but [{j}][{i}] = {}",
                    m[(j, i)]
                ));
            }
            if i == j {
                let want = p[i] * (1.0 - p[i]);
                if (v - want).abs() > 1e-9 {
                    return Err(format!("diagonal [{i}][{i}] = {v}, but a Bernoulli({}) link has variance p(1-p) = {want}", p[i]));
                }
            } else {
                let lo = (p[i] + p[j] - 1.0).max(0.0) - p[i] * p[j];
                let hi = p[i].min(p[j]) - p[i] * p[j];
                if v < lo - 1e-12 || v > hi + 1e-12 {
                    return Err(format!("entry [{i}][{j}] = {v} is outside [{lo}, {hi}], the range any two Bernoulli links with these p can have"));
                }
            }
        }
    }
    let eig = m.clone().symmetric_eigenvalues();
    let min = eig.iter().cloned().fold(f64::INFINITY, f64::min);
    if min < -1e-10 {
        return Err(format!(
            "not positive semidefinite: smallest eigenvalue {min}"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests;
