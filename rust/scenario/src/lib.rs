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

mod channels;
mod design;
mod error;
mod expect;
mod external;
mod lanes;
mod leader;
pub mod lookahead;
pub mod overrides;
mod raw;
mod sumo;
mod vehicles;

pub use channels::check_bernoulli_covariance;
use channels::validate_channels;
pub use design::{DesignTable, CONSTRAINTS, LINK_COMPENSATIONS, OBJECTIVES, PAPER_STRATEGIES};
pub use error::ScenarioError;
pub use expect::{Expect, CONCLUSIONS, VERDICTS};
pub use external::{Calibration, External, Piece, Replay};
use leader::validate_leader;
pub use leader::{Leader, Segment};
pub use lookahead::{Document, Follower, LinkChannel, LinkSpec, LookAheadScenario, Preset};
pub use overrides::{OverrideError, Overrides};
use sumo::validate_sumo;
pub use sumo::{
    background_per_copy, background_vehicles, Actuator, SumoFile, SumoScene, Traffic,
    ASSUMED_BACKGROUND, BRIDGE_SUMO_OPTIONS,
};
use vehicles::validate_vehicle;
pub use vehicles::{Vehicle, VehicleKind};

use error::Source;
use nalgebra::{DMatrix, DVector, RowDVector};
use platoon_channel::{ChainError, ChannelModel, Distance, MarkovChain, MarkovLinks};
use platoon_lti::{Root, TransferFunction};
use platoon_mss::{Platoon, Strategy, VehicleBlocks, VehicleModel};
use raw::{
    ListOrLists, NumOrList, RawChannels, RawLeader, RawLoop, RawRoot, RawScenario, RawSumo, RawTf,
    RawVehicle, StrOrList,
};
use std::path::{Path, PathBuf};
use toml::Spanned;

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
    /// What `platoon check` expects (`[expect]`; empty without the table).
    pub expect: Expect,
    /// How the platoon starts (`[platoon] start`).
    pub start: Start,
    /// What `platoon design` searches (`[design]`; `None` without the table: the defaults).
    pub design: Option<DesignTable>,
    /// `[channels] model = "ns3"`: ns-3 decides every beacon in the co-simulation, and
    /// `channel` holds ideal links until a fitted chain replaces it
    /// ([`Scenario::with_channels`]); the front ends refuse to analyse or simulate it before.
    pub ns3: Option<platoon_wire::Ns3Channel>,
    /// `[channels] model = "trace"`: a loss trace the controller replays, run by run; as for
    /// ns-3, `channel` holds ideal links until a fitted chain replaces it.
    pub replay: Option<std::sync::Arc<Replay>>,
    /// `channels.calibration`: with ns-3 or a trace, the chains every run is tested against.
    pub calibration: Option<std::sync::Arc<Calibration>>,
}

/// `[platoon] start`: how the platoon is formed at `k = 0`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Start {
    /// Every follower standing at its standstill gap, every state zero: the paper's start.
    #[default]
    Rest,
    /// Formed in motion, as real platoons (and Plexe) are: every follower at the leader's
    /// initial speed `v`, at the equilibrium gap of the spacing policy (`min_gap + h v`), its
    /// controller at equilibrium ([`platoon_mss::Platoon::cruising`]).
    Cruise,
}

impl Start {
    /// The name in the scenario file.
    pub fn name(self) -> &'static str {
        match self {
            Start::Rest => "rest",
            Start::Cruise => "cruise",
        }
    }
}

/// The longest platoon a file may describe. The model alone holds about 4 kB per follower
/// (the parsed vehicle and its `F_i` terms, measured at 3.9 kB for the paper's seven-state
/// loops), so 200,000 followers (about 1,000 km of road) stay within 1 GB before any
/// computation, and every longer computation is budgeted from there
/// (`platoon_experiment::budget`).
pub const MAX_FOLLOWERS: usize = 200_000;
const MAX_STEPS: usize = 100_000_000;

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        Self::parse(&lookahead::read(path)?, path)
    }

    /// Validates scenario text; `path` names the file in errors and anchors relative paths.
    /// A file of look-ahead presets is refused here, naming the preset: [`Document`] reads
    /// both kinds, for the commands that run both.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let src = Source { file: &file, text };
        let raw = parse_raw(&src, text)?;
        if let Some((e, sp)) = lookahead::first_preset(&raw) {
            return Err(src.error(
                Some(sp),
                format!("vehicles[{e}].controller.preset"),
                "a look-ahead platoon (Plexe's presets): `platoon analyze`, `predict`, `simulate`, `sweep`, `check`, `design`, `cosim` (SUMO's CC model) and the Python API read it; `bench --scenario` runs the paper's predecessor-following loops only, as its numpy baselines do (docs/plexe.md)",
            ));
        }
        validate(&src, raw, path)
    }

    /// The same scenario with its seed replaced by `seed` (`--seed`), when one is given.
    pub fn with_seed(&self, seed: Option<u64>) -> Scenario {
        let mut s = self.clone();
        if let Some(seed) = seed {
            s.seed = seed;
        }
        s
    }

    /// `y_0(k)`, `k = 0..=steps`.
    pub fn leader_trajectory(&self) -> Vec<f64> {
        self.leader.trajectory(self.step_length, self.steps)
    }

    /// `P_Θ` as the analysis needs it: the model's declared covariance.
    pub fn p_theta(&self) -> platoon_channel::Covariance {
        self.channel.declared().p_theta
    }

    /// The platoon of Lemma 1; over Markov-modulated links, the Markov jump linear system
    /// (its `p_i` and `P_Θ` are the chains' stationary marginals).
    /// Formed in motion (`[platoon] start = "cruise"`), it starts at the cruise equilibrium
    /// for the leader's initial speed.
    pub fn platoon(&self) -> Platoon {
        let p = self.platoon_at_rest();
        match self.start {
            Start::Rest => p,
            Start::Cruise => p
                .cruising(self.cruise_step())
                .expect("validated scenarios can start cruising"),
        }
    }

    /// Every member's position at `k = 0` in the paper's frame, the leader first at 0: all
    /// zero at rest; formed in motion, each follower `h_i v Ts` behind its predecessor's
    /// (the cruise equilibrium's `C_y x̄_i`), so that the real gap at insertion is
    /// `min_gap + h v`.
    pub fn start_positions(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.vehicles.len() + 1];
        if self.start == Start::Cruise {
            let p = self.platoon();
            for (i, v) in self.vehicles.iter().enumerate() {
                out[i + 1] = v.model.c_y.dot(&p.initial_state(i).transpose());
            }
        }
        out
    }

    /// The leader's displacement per step at `k = 0`, `v Ts`: what a cruise start holds.
    pub fn cruise_step(&self) -> f64 {
        self.leader.initial_speed() * self.step_length
    }

    fn platoon_at_rest(&self) -> Platoon {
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

fn parse_raw(src: &Source, text: &str) -> Result<RawScenario, ScenarioError> {
    toml::from_str(text).map_err(|e| {
        let span = e.span();
        let field = span
            .as_ref()
            .map(|s| src.field_at(s.start))
            .unwrap_or_default();
        src.error(span, field, e.message().trim().to_string())
    })
}

/// The top of every scenario: its name, step length, horizon and leader.
fn header(src: &Source, raw: &RawScenario) -> Result<(String, f64, usize, Leader), ScenarioError> {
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
    if raw.vehicles.get_ref().is_empty() {
        return Err(src.error(
            span(&raw.vehicles),
            "vehicles",
            "expected at least one [[vehicles]] entry",
        ));
    }
    Ok((name, step_length, steps as usize, leader))
}

/// How many followers entry `e` stands for, `so_far` before it.
fn count(
    src: &Source,
    e: usize,
    v: &Spanned<RawVehicle>,
    so_far: usize,
) -> Result<usize, ScenarioError> {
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
    if so_far + count > MAX_FOLLOWERS {
        return Err(src.error(
            span(v),
            format!("vehicles[{e}].count"),
            format!("more than {MAX_FOLLOWERS} followers in all"),
        ));
    }
    Ok(count)
}

fn validate(src: &Source, raw: RawScenario, path: &Path) -> Result<Scenario, ScenarioError> {
    let (name, step_length, steps, leader) = header(src, &raw)?;

    // Expand the entries into followers, then build their loops (a gain schedule needs
    // every p first).
    let mut expanded: Vec<(usize, &Spanned<RawVehicle>)> = Vec::new();
    for (e, v) in raw.vehicles.get_ref().iter().enumerate() {
        expanded.extend(std::iter::repeat_n(
            (e, v),
            count(src, e, v, expanded.len())?,
        ));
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
                let NumOrList::One(x) = sp.get_ref() else {
                    return Err(src.error(span(sp), f, "a list gives one arrival probability per link of `uses`, for look-ahead controllers (`controller.preset`); this follower has one link: give one number"));
                };
                let p = finite(src, &Spanned::new(sp.span(), *x), &f)?;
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
    // `channels.from_fit`: the table of another file, validated against that file's text.
    let dir = path.parent().unwrap_or(Path::new("."));
    let included = match raw.channels.as_ref() {
        Some(c) => match &c.get_ref().from_fit {
            Some(from) => Some((
                channels::read_from_fit(src, c.get_ref(), from, dir)?,
                c.get_ref().seed.as_ref().map(|s| (*s.get_ref(), span(s))),
                span(from),
            )),
            None => None,
        },
        None => None,
    };
    let included_raw;
    let included_src;
    let (csrc, craw) = match &included {
        None => (src, raw.channels.as_ref()),
        Some(((file, text), _, from_span)) => {
            included_src = error::Source { file, text };
            let r: raw::RawIncluded = toml::from_str(text).map_err(|e| {
                let sp = e.span();
                let field = sp
                    .as_ref()
                    .map(|s| included_src.field_at(s.start))
                    .unwrap_or_default();
                included_src.error(sp, field, e.message().trim().to_string())
            })?;
            included_raw = r.channels.ok_or_else(|| {
                src.error(
                    from_span.clone(),
                    "channels.from_fit",
                    format!("{file} has no [channels] table"),
                )
            })?;
            if included_raw.get_ref().from_fit.is_some() {
                return Err(included_src.error(
                    included_raw.get_ref().from_fit.as_ref().and_then(span),
                    "channels.from_fit",
                    "an included table cannot include another",
                ));
            }
            (&included_src, Some(&included_raw))
        }
    };
    let (channel, seed, external) = validate_channels(
        csrc,
        src,
        craw,
        &expanded,
        &given_p,
        &nominal_gap,
        dir,
        steps,
    )?;
    // The scenario's own seed, beside `from_fit`, wins over the file's.
    let seed = match included.as_ref().and_then(|i| i.1.clone()) {
        Some((v, sp)) if v < 0 => {
            return Err(src.error(
                sp,
                "channels.seed",
                format!("expected a seed >= 0, got {v}"),
            ))
        }
        Some((v, _)) => v as u64,
        None => seed,
    };
    let ns3 = external.ns3;
    if ns3.is_some() && raw.sumo.is_none() {
        let model = raw
            .channels
            .as_ref()
            .and_then(|c| c.get_ref().model.as_ref());
        return Err(src.error(
            model.and_then(span),
            "channels.model",
            "model = \"ns3\" runs in a co-simulation: it needs a [sumo] table (a trace, model = \"trace\", is replayed by `simulate` too)",
        ));
    }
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
    Scenario {
        name,
        description: raw.description,
        path: path.to_path_buf(),
        source: src.text.to_string(),
        step_length,
        steps,
        leader,
        vehicles,
        channel,
        seed,
        sumo: match &raw.sumo {
            None => None,
            Some(s) => {
                if let (sumo::Actuator::Plexe, at) = sumo::actuator(src, s, sumo::Actuator::Speed)? {
                    return Err(src.error(at, "sumo.actuator", "\"plexe\" runs SUMO's own CC model with Plexe's controllers, and these followers have none: give them a preset (`controller = { preset = \"plexe-cacc\" }`, docs/plexe.md), or drop `actuator` to command their speeds"));
                }
                Some(validate_sumo(src, s, path)?)
            }
        },
        expect: expect::validate_expect(src, raw.expect.as_ref())?,
        design: design::validate_design(src, raw.design.as_ref(), &design::PAPER_STRATEGIES)?,
        start: Start::Rest,
        ns3,
        replay: external.replay,
        calibration: None,
    }
    .with_start(
        src,
        raw.platoon.as_ref(),
        raw.sumo
            .as_ref()
            .and_then(|s| span(&s.get_ref().depart_pos)),
    )?
    .with_calibration(src, external.calibration)
}

impl Scenario {
    /// Whether the links' outcomes come from outside the controller's draws (ns-3, or a
    /// replayed trace), so that the theory's chain is fitted after the runs.
    pub fn external_channel(&self) -> bool {
        self.ns3.is_some() || self.replay.is_some()
    }

    /// `channels.calibration` checked: its table must be a valid `[channels]` table of an
    /// independent, Gilbert–Elliott or Markov model for this platoon.
    fn with_calibration(
        mut self,
        src: &Source,
        cal: Option<Calibration>,
    ) -> Result<Self, ScenarioError> {
        let Some(cal) = cal else { return Ok(self) };
        let err = |m: String| src.error(cal.span.clone(), "channels.calibration", m);
        let calibrated = self
            .with_channels(&cal.table)
            .map_err(|e| err(format!("{}: {e}", cal.file.display())))?;
        if !matches!(
            calibrated.channel,
            ChannelModel::Independent { .. } | ChannelModel::Markov { .. }
        ) {
            return Err(err(format!(
                "{}: the calibration is a {} channel; expected the chains of a fit (independent, gilbert-elliott or markov)",
                cal.file.display(),
                calibrated.channel.name()
            )));
        }
        self.calibration = Some(std::sync::Arc::new(cal));
        Ok(self)
    }

    /// The scenario with the calibration's chains in place of the external channel, and
    /// each link's chain (`transition`, `loss` per state) as the fit's report draws it; `None`
    /// without `channels.calibration`.
    pub fn calibrated(&self) -> Option<(Scenario, Vec<(Vec<Vec<f64>>, Vec<f64>)>)> {
        let cal = self.calibration.as_ref()?;
        let s = self
            .with_channels(&cal.table)
            .expect("checked when the scenario was read");
        let n = self.vehicles.len();
        let chains = match &s.channel {
            ChannelModel::Independent { p } => {
                p.iter().map(|p| (vec![vec![1.0]], vec![1.0 - p])).collect()
            }
            ChannelModel::Markov { links, .. } => (0..n)
                .map(|i| {
                    let t = links.chain_of(i).transition();
                    (
                        (0..t.nrows())
                            .map(|r| t.row(r).iter().copied().collect())
                            .collect(),
                        links.arrival[i].iter().map(|a| 1.0 - a).collect(),
                    )
                })
                .collect(),
            _ => unreachable!("checked when the scenario was read"),
        };
        Some((s, chains))
    }

    /// Why a command that analyses or draws the scenario's chain (`verb`: "analyse",
    /// "sweep", ...) cannot run on it: its losses come from ns-3 or a trace, and no chain
    /// exists before one is fitted. `None` when the chain is the scenario's own.
    pub fn no_chain_to(&self, verb: &str) -> Option<String> {
        let (model, from) = match (&self.ns3, &self.replay) {
            (Some(_), _) => ("ns3", "from ns-3 inside a co-simulation"),
            (None, Some(_)) => (
                "trace",
                "from a replayed trace, in `simulate` or a co-simulation",
            ),
            (None, None) => return None,
        };
        Some(format!(
            "{}: channels.model = \"{model}\": the losses come {from}, so there is no chain to {verb} before one runs. Run `platoon cosim {}` (or `platoon simulate` on a trace: it fits a chain per link on half the runs and tests the theory on the others, and writes fit.toml), or put a fitted [channels] table (`platoon fit traces.csv --out DIR`, then channels.from_fit = \"DIR/fit.toml\") in the scenario",
            self.path.display(),
            self.path.display()
        ))
    }

    /// `[platoon] start`, checked: a cruise start needs every loop to have a cruise
    /// equilibrium.
    fn with_start(
        mut self,
        src: &Source,
        raw: Option<&Spanned<raw::RawPlatoon>>,
        depart_pos: Option<std::ops::Range<usize>>,
    ) -> Result<Self, ScenarioError> {
        let Some(start) = raw.and_then(|p| p.get_ref().start.as_ref()) else {
            return Ok(self);
        };
        self.start = match start.get_ref().as_str() {
            "rest" => Start::Rest,
            "cruise" => Start::Cruise,
            other => {
                return Err(src.error(
                    span(start),
                    "platoon.start",
                    format!("\"{other}\": expected \"rest\" or \"cruise\""),
                ))
            }
        };
        if self.start == Start::Cruise {
            if let Err(e) = self.platoon_at_rest().cruising(self.cruise_step()) {
                return Err(src.error(span(start), "platoon.start", e.to_string()));
            }
            if let Some(sumo) = &self.sumo {
                // Formed in motion, the platoon is inserted with the spacing policy's gaps:
                // its last follower must still be on the route.
                let y = self.start_positions();
                let mut back = 0.0;
                let mut ahead = DEFAULT_LENGTH;
                for v in &self.vehicles {
                    back += ahead + v.min_gap + y[v.index - 1] - y[v.index];
                    ahead = v.length;
                }
                if back > sumo.depart_pos {
                    return Err(src.error(
                        depart_pos,
                        "sumo.depart_pos",
                        format!(
                            "the platoon formed in motion (platoon.start = \"cruise\") is {back:.1} m long at insertion, with the spacing policy's gaps min_gap + h v at v = {:.2} m/s, but sumo.depart_pos = {} puts the leader's front only {} m into the route: set depart_pos to at least {back:.1}",
                            self.leader.initial_speed(),
                            sumo.depart_pos,
                            sumo.depart_pos
                        ),
                    ));
                }
            }
        }
        Ok(self)
    }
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

#[cfg(test)]
mod tests;
