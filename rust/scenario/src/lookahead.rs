//! Look-ahead platoons in scenario files (issue 35; docs/plexe.md): followers whose
//! controller is one of Plexe's, `controller = { preset = "plexe-cacc" }`, each hearing the
//! vehicles its controller uses over lossy links of its own, a beacon of `[y, v, u]` per link,
//! held when lost (Plexe's default).
//!
//! ```toml
//! [[vehicles]]
//! count = 7
//! controller = { preset = "plexe-cacc", c1 = 0.5 }   # Plexe's defaults, overridable by name
//! uses = ["predecessor", "leader"]                    # the preset's own set (optional)
//! p = [0.9, 0.8]                                      # one per entry of `uses`, or one number
//! engine_lag = 0.5                                     # τ [s], SUMO's tauEngine
//! ```
//!
//! Choices where the issue is silent, stated in docs/plexe.md:
//! - A preset's topology is its controller's: `uses`, when given, must name exactly the
//!   vehicles the preset hears (in any order), and it orders the list `p`.
//! - The first follower's predecessor is the leader: one beacon, one link, whose arrival
//!   probability is the `predecessor` entry's.
//! - `[channels]`: `independent`; `common-shock` over every link of the platoon (`θ_ℓ = s b_ℓ`,
//!   the rule the paper's followers use, now per link); `gilbert-elliott` or `markov`, a chain
//!   per link in the platoon's link order or one shared; or `ns3`, ns-3 in the bridge deciding
//!   every link's beacon in a co-simulation, which fits a chain per link afterwards. The other
//!   models are not built for links yet and are refused, naming `channels.model`.

use super::*;
use platoon_mss::lookahead::linear::{self, Compensation};
use platoon_mss::lookahead::{plexe, LookAheadPlatoon, LookAheadVehicle};

mod followers;
use followers::follower;
pub(crate) use followers::preset_fields;

/// Plexe's controllers (SUMO's CC model), with their parameters.
#[derive(Debug, Clone, PartialEq)]
pub enum Preset {
    Acc(plexe::Acc),
    Cacc(plexe::Cacc),
    Ploeg(plexe::Ploeg),
    Flatbed(plexe::Flatbed),
    Consensus(plexe::Consensus),
    /// The linear look-ahead controller on any set of vehicles ahead (`uses`), each link
    /// with its own `compensation` ([`linear`]). Not Plexe's: SUMO has no such controller.
    Linear(linear::Linear),
    /// A loop given by its matrices (the `loop` table), its links' senders those of `uses`.
    Custom(Box<LookAheadVehicle>),
}

/// The preset names a file may give.
pub const PRESETS: [&str; 7] = [
    "plexe-acc",
    "plexe-cacc",
    "plexe-ploeg",
    "plexe-flatbed",
    "plexe-consensus",
    "linear",
    "custom",
];

impl Preset {
    pub fn name(&self) -> &'static str {
        match self {
            Preset::Acc(_) => "plexe-acc",
            Preset::Cacc(_) => "plexe-cacc",
            Preset::Ploeg(_) => "plexe-ploeg",
            Preset::Flatbed(_) => "plexe-flatbed",
            Preset::Consensus(_) => "plexe-consensus",
            Preset::Linear(_) => "linear",
            Preset::Custom(_) => "custom",
        }
    }

    /// The parameters by their file names, with their values.
    pub fn parameters(&self) -> Vec<(&'static str, f64)> {
        match self {
            Preset::Acc(a) => vec![("h", a.h), ("lambda", a.lambda)],
            Preset::Cacc(c) => vec![("c1", c.c1), ("xi", c.xi), ("omega_n", c.omega_n)],
            Preset::Ploeg(p) => vec![("h", p.h), ("kp", p.kp), ("kd", p.kd)],
            Preset::Flatbed(f) => vec![
                ("ka", f.ka),
                ("kv", f.kv),
                ("kp", f.kp),
                ("h", f.h),
                ("d", f.d),
            ],
            Preset::Consensus(c) => vec![
                ("b", c.b),
                ("h", c.h),
                ("k_leader", c.k_leader),
                ("k_predecessor", c.k_predecessor),
                ("k_first", c.k_first),
            ],
            Preset::Linear(l) => vec![
                ("kp", l.kp),
                ("kv", l.kv),
                ("ka", l.ka),
                ("h", l.h),
                ("d", l.d),
            ],
            Preset::Custom(_) => vec![],
        }
    }

    /// Whether it is one of Plexe's (SUMO's CC model runs it), or this project's `linear`.
    pub fn is_plexe(&self) -> bool {
        !matches!(self, Preset::Linear(_) | Preset::Custom(_))
    }

    /// Whether it beacons with the leader besides the predecessor.
    fn hears_leader(&self) -> bool {
        matches!(
            self,
            Preset::Cacc(_) | Preset::Flatbed(_) | Preset::Consensus(_)
        )
    }

    /// Whether it has links at all (ACC is radar only).
    fn has_links(&self) -> bool {
        !matches!(self, Preset::Acc(_))
    }

    /// Follower `i`'s loop (1-based), hearing `links` (a Plexe preset's are its own).
    pub fn vehicle(&self, dt: f64, tau: f64, i: usize, links: &[LinkSpec]) -> LookAheadVehicle {
        match self {
            Preset::Linear(l) => {
                let links: Vec<(usize, Compensation)> =
                    links.iter().map(|l| (l.sender, l.compensation)).collect();
                linear::linear(l, dt, tau, i, &links)
            }
            Preset::Custom(v) => {
                let mut v = (**v).clone();
                for (link, spec) in v.links.iter_mut().zip(links) {
                    link.sender = spec.sender;
                }
                v
            }
            Preset::Acc(a) => plexe::acc(a, dt, tau),
            Preset::Cacc(c) => plexe::cacc(c, dt, tau, i),
            Preset::Ploeg(p) => plexe::ploeg(p, dt, tau, i),
            Preset::Flatbed(f) => plexe::flatbed(f, dt, tau, i),
            Preset::Consensus(c) => plexe::consensus(c, dt, tau, i),
        }
    }

    /// The senders of follower `i`'s links, in the loop's link order (a Plexe preset's; the
    /// linear controller's are its `uses`).
    fn senders(&self, i: usize) -> Vec<usize> {
        match (self.has_links(), self.hears_leader(), i) {
            (false, _, _) => vec![],
            (true, _, 1) => vec![0],
            (true, true, _) => vec![i - 1, 0],
            (true, false, _) => vec![i - 1],
        }
    }
}

/// One lossy link into a follower.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkSpec {
    /// 0 is the leader.
    pub sender: usize,
    /// The arrival probability `p_ℓ`.
    pub p: f64,
    /// What the receiver does with a lost beacon (Plexe's presets hold).
    pub compensation: Compensation,
}

/// One follower of a look-ahead platoon.
#[derive(Debug, Clone, PartialEq)]
pub struct Follower {
    pub index: usize,
    /// Which `[[vehicles]]` entry it came from (0-based).
    pub entry: usize,
    pub preset: Preset,
    /// `τ` [s].
    pub engine_lag: f64,
    pub length: f64,
    pub min_gap: f64,
    pub links: Vec<LinkSpec>,
}

/// The outcomes' joint law over every link of the platoon.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkChannel {
    Independent,
    /// `θ_ℓ = s b_ℓ`, `s ~ Bern(shock)` shared by every link, `b_ℓ ~ Bern(p_ℓ / shock)`.
    CommonShock {
        shock: f64,
    },
    /// Bursty links: a Markov chain per link (independent), or one behind every link
    /// (`links.shared`), in the platoon's link order; each link's `p` is its chain's
    /// stationary arrival rate (`platoon_mss::lookahead::markov`).
    Markov {
        links: platoon_channel::MarkovLinks,
        gilbert_elliott: bool,
    },
}

/// A validated look-ahead scenario.
#[derive(Debug, Clone)]
pub struct LookAheadScenario {
    pub name: String,
    pub description: Option<String>,
    pub path: PathBuf,
    pub source: String,
    pub step_length: f64,
    pub steps: usize,
    pub leader: Leader,
    pub start: Start,
    pub followers: Vec<Follower>,
    pub channel: LinkChannel,
    pub seed: u64,
    /// `[channels] model = "ns3"`: ns-3 802.11p in the bridge decides every link's beacon
    /// (`platoon cosim` only); until a chain is fitted on half the runs, the links are ideal
    /// (`p = 1`) and every command that analyses or draws the chain refuses the file
    /// ([`Self::no_chain_to`]).
    pub ns3: Option<platoon_wire::Ns3Channel>,
    /// What `platoon check` expects (`[expect]`: `verdict`, `conclusion`).
    pub expect: Expect,
    /// The SUMO scene `platoon cosim` runs the presets in, on SUMO's own CC model
    /// (`sumo.actuator = "plexe"`).
    pub sumo: Option<SumoScene>,
    /// What `platoon design` searches (`[design]`; its `strategies` are link compensations).
    pub design: Option<crate::DesignTable>,
    /// The whole platoon's steady state behind the leader's initial speed, computed once
    /// ([`Self::cruise_steady_state`]): at load for a platoon formed in motion (which needs it),
    /// else at first use. The other fields are what load validated; a scenario changed in code
    /// is loaded again (`Overrides`), so the cache never goes stale.
    pub cruise: CruiseSteady,
}

/// [`LookAheadScenario::cruise`]: a steady state computed once and shared by the scenario's
/// copies.
#[derive(Clone, Default)]
pub struct CruiseSteady(
    std::sync::Arc<
        std::sync::OnceLock<
            Result<
                platoon_mss::lookahead::steady::SteadyState,
                platoon_mss::lookahead::steady::NoSteadyState,
            >,
        >,
    >,
);

impl std::fmt::Debug for CruiseSteady {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let state = match self.0.get() {
            None => "not computed",
            Some(Ok(_)) => "computed",
            Some(Err(_)) => "none",
        };
        write!(f, "CruiseSteady({state})")
    }
}

/// A scenario file of either kind: the paper's predecessor-following loops, or look-ahead
/// presets.
#[derive(Debug, Clone)]
pub enum Document {
    Paper(Box<Scenario>),
    LookAhead(Box<LookAheadScenario>),
}

impl Document {
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = read(path)?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let src = Source { file: &file, text };
        let raw = parse_raw(&src, text)?;
        match first_preset(&raw) {
            Some(_) => Ok(Document::LookAhead(Box::new(validate_lookahead(
                &src, raw, path,
            )?))),
            None => Ok(Document::Paper(Box::new(validate(&src, raw, path)?))),
        }
    }
}

pub(crate) fn read(path: &Path) -> Result<String, ScenarioError> {
    std::fs::read_to_string(path).map_err(|e| ScenarioError {
        file: path.display().to_string(),
        line: None,
        column: None,
        field: String::new(),
        message: format!("cannot read the file: {e}"),
    })
}

/// The first entry whose controller is a preset, with its span.
pub(crate) fn first_preset(raw: &RawScenario) -> Option<(usize, std::ops::Range<usize>)> {
    raw.vehicles
        .get_ref()
        .iter()
        .enumerate()
        .find_map(|(e, v)| {
            v.get_ref()
                .controller
                .as_ref()
                .and_then(|c| c.get_ref().preset.as_ref())
                .map(|p| (e, p.span()))
        })
}

fn validate_lookahead(
    src: &Source,
    raw: RawScenario,
    path: &Path,
) -> Result<LookAheadScenario, ScenarioError> {
    let (name, step_length, steps, leader) = header(src, &raw)?;
    if let Leader::Sumo { .. } = leader {
        return Err(src.error(span(&raw.leader), "leader.driven_by", "a look-ahead platoon's leader is a commanded profile here: a leader driven by SUMO needs the co-simulation of presets, not built yet"));
    }
    let expect = expect::validate_expect(src, raw.expect.as_ref())?;
    let mut entries = Vec::new();
    for (e, v) in raw.vehicles.get_ref().iter().enumerate() {
        entries.extend(std::iter::repeat_n(
            (e, v),
            count(src, e, v, entries.len())?,
        ));
    }
    let n = entries.len();
    // Over bursty links each link's p is its chain's; a p given must agree with it.
    let bursty = raw.channels.as_ref().is_some_and(|c| {
        c.get_ref()
            .model
            .as_ref()
            .is_some_and(|m| matches!(m.get_ref().as_str(), "gilbert-elliott" | "markov" | "ns3"))
    });
    let mut followers = Vec::with_capacity(n);
    for (idx, (e, v)) in entries.iter().enumerate() {
        followers.push(follower(src, *e, idx + 1, n, v, bursty)?);
    }
    let (channel, seed, ns3) = match &raw.channels {
        None => (LinkChannel::Independent, 0, None),
        Some(c) => link_channel(src, c, &mut followers, &entries)?,
    };
    // A custom loop's shapes against its senders' and its own, with the whole platoon.
    if followers
        .iter()
        .any(|f| matches!(f.preset, Preset::Custom(_)))
    {
        let vehicles = followers
            .iter()
            .map(|f| {
                f.preset
                    .vehicle(step_length, f.engine_lag, f.index, &f.links)
            })
            .collect();
        let p: Vec<f64> = followers
            .iter()
            .flat_map(|f| f.links.iter().map(|l| l.p))
            .collect();
        let cov = platoon_channel::Covariance::Diagonal(p.iter().map(|p| p * (1.0 - p)).collect());
        if let Err(e) = LookAheadPlatoon::new(plexe::SIGNALS, vehicles, p, cov) {
            let at = match &e {
                platoon_mss::lookahead::LookAheadError::Shape { vehicle, .. }
                | platoon_mss::lookahead::LookAheadError::NotAhead { vehicle, .. } => {
                    format!("vehicles[{}].loop", followers[vehicle - 1].entry)
                }
                _ => "vehicles".to_string(),
            };
            return Err(src.error(
                None,
                at,
                format!(
                    "{e} (the leader sends 3 signals, [y, v, u]; a follower sends its `s` rows)"
                ),
            ));
        }
    }
    let sumo = match &raw.sumo {
        None => None,
        Some(r) => Some(sumo::plexe_scene(src, r, path, &followers)?),
    };
    let start = match raw
        .platoon
        .as_ref()
        .and_then(|p| p.get_ref().start.as_ref())
    {
        None => Start::Rest,
        Some(s) => match s.get_ref().as_str() {
            "rest" => Start::Rest,
            "cruise" => Start::Cruise,
            other => {
                return Err(src.error(
                    span(s),
                    "platoon.start",
                    format!("unknown start \"{other}\"; expected rest or cruise"),
                ))
            }
        },
    };
    let start_span = raw
        .platoon
        .as_ref()
        .and_then(|p| p.get_ref().start.as_ref())
        .and_then(span);
    let design = crate::design::validate_design(
        src,
        raw.design.as_ref(),
        &crate::design::LINK_COMPENSATIONS,
    )?;
    let out = LookAheadScenario {
        name,
        expect,
        sumo,
        design,
        description: raw.description,
        path: path.to_path_buf(),
        source: src.text.to_string(),
        step_length,
        steps,
        leader,
        start,
        followers,
        channel,
        seed,
        ns3,
        cruise: CruiseSteady::default(),
    };
    // A platoon formed in motion starts at the steady state behind its leader's initial
    // speed, which every loop must have.
    // (Only then: a platoon at rest has no use for it, and at N = 10,000 it is most of the load.)
    if out.start == Start::Cruise {
        if let Err(e) = out.cruise_steady_state() {
            return Err(src.error(
                start_span,
                "platoon.start",
                format!("start = \"cruise\": {e}"),
            ));
        }
    }
    Ok(out)
}

fn link_channel(
    src: &Source,
    raw: &Spanned<RawChannels>,
    followers: &mut [Follower],
    entries: &[(usize, &Spanned<RawVehicle>)],
) -> Result<(LinkChannel, u64, Option<platoon_wire::Ns3Channel>), ScenarioError> {
    let c = raw.get_ref();
    let model = c
        .model
        .as_ref()
        .map_or("independent", |m| m.get_ref().as_str());
    let model_span = c.model.as_ref().map_or_else(|| span(raw), span);
    let seed = match &c.seed {
        None => 0,
        Some(s) if *s.get_ref() < 0 => {
            return Err(src.error(
                span(s),
                "channels.seed",
                format!("expected a seed >= 0, got {}", s.get_ref()),
            ))
        }
        Some(s) => *s.get_ref() as u64,
    };
    if !matches!(
        model,
        "independent" | "common-shock" | "gilbert-elliott" | "markov" | "ns3"
    ) {
        return Err(src.error(model_span, "channels.model", format!("model = \"{model}\" is not built for look-ahead links yet; independent, common-shock, gilbert-elliott, markov and ns3 are (docs/plexe.md)")));
    }
    channels::check_fields(src, c, model, model_span.clone())?;
    if model == "ns3" {
        return ns3_links(src, c, followers, entries, seed);
    }
    let channel = match model {
        "gilbert-elliott" | "markov" => {
            // One chain per link, in the platoon's link order (follower by follower, each
            // follower's links in the order of its `uses`), or one shared.
            let count: usize = followers.iter().map(|f| f.links.len()).sum();
            let links = channels::validate_markov(src, c, model, count, model_span.clone())?;
            let mut at = 0;
            for f in followers.iter_mut() {
                for l in f.links.iter_mut() {
                    let p = links.marginal(at);
                    if p <= 0.0 {
                        return Err(src.error(model_span.clone(), "channels", format!("follower {}'s link from vehicle {} (link {} of the platoon) never delivers: its arrival probability is 0 in every state its chain visits", f.index, l.sender, at + 1)));
                    }
                    if l.p.is_nan() {
                        l.p = p;
                    } else if (l.p - p).abs() > 1e-6 {
                        let raw = entries[f.index - 1].1;
                        let at_p = raw.get_ref().p.as_ref().map_or_else(|| span(raw), span);
                        return Err(src.error(at_p, format!("vehicles[{}].p", f.entry), format!("p = {}, but the {model} channel gives p = {p:.9} for follower {}'s link from vehicle {}; remove p or make them agree", l.p, f.index, l.sender)));
                    }
                    at += 1;
                }
            }
            LinkChannel::Markov {
                links,
                gilbert_elliott: model == "gilbert-elliott",
            }
        }
        "common-shock" => {
            let (shock, s) = channels::common_shock(src, c, model_span)?;
            for f in followers {
                if let Some(l) = f.links.iter().find(|l| l.p > shock) {
                    return Err(src.error(span(s), "channels.shock", format!("shock = {shock} is below p = {} of follower {}'s link from vehicle {}: theta = s b needs p <= shock", l.p, f.index, l.sender)));
                }
            }
            LinkChannel::CommonShock { shock }
        }
        _ => LinkChannel::Independent,
    };
    Ok((channel, seed, None))
}

/// `model = "ns3"` over look-ahead links: ns-3 decides every link's beacon, so no `p` is
/// given, and the links hold `p = 1` until a chain is fitted after the co-simulation.
/// `channels.calibration` (an earlier fit's chains) is the paper path's only.
fn ns3_links(
    src: &Source,
    c: &RawChannels,
    followers: &mut [Follower],
    entries: &[(usize, &Spanned<RawVehicle>)],
    seed: u64,
) -> Result<(LinkChannel, u64, Option<platoon_wire::Ns3Channel>), ScenarioError> {
    if let Some(cal) = &c.calibration {
        return Err(src.error(span(cal), "channels.calibration", "is not built for look-ahead links yet: a look-ahead co-simulation on ns-3 fits its chains on half its runs (docs/plexe.md)"));
    }
    for f in followers.iter_mut() {
        if let Some(sp) = entries[f.index - 1].1.get_ref().p.as_ref() {
            return Err(src.error(span(sp), format!("vehicles[{}].p", f.entry), "does not go with channels.model = \"ns3\": ns-3 decides every beacon, and the arrival rates are fitted after the run"));
        }
        for l in f.links.iter_mut() {
            l.p = 1.0;
        }
    }
    let ns3 = crate::external::validate_ns3(src, c, seed)?;
    Ok((LinkChannel::Independent, seed, Some(ns3)))
}

impl LookAheadScenario {
    /// Every link's arrival probability, in the platoon's order (follower by follower).
    pub fn p(&self) -> Vec<f64> {
        self.followers
            .iter()
            .flat_map(|f| f.links.iter().map(|l| l.p))
            .collect()
    }

    /// Each follower's number of links, in order: how the platoon's links (follower by
    /// follower, [`Self::p`]'s order) split among them.
    pub fn link_counts(&self) -> Vec<usize> {
        self.followers.iter().map(|f| f.links.len()).collect()
    }

    /// `Σ_Θ = Cov(θ)` over every link, structured (never a full matrix of every link).
    pub fn covariance(&self) -> platoon_channel::Covariance {
        let p = self.p();
        let diag = p.iter().map(|p| p * (1.0 - p)).collect();
        match &self.channel {
            LinkChannel::Independent => platoon_channel::Covariance::Diagonal(diag),
            LinkChannel::CommonShock { shock } => platoon_channel::Covariance::CommonShock {
                diag,
                p,
                scale: 1.0 / shock - 1.0,
            },
            LinkChannel::Markov { links, .. } => links.marginal_covariance(),
        }
    }

    /// The channel model that draws every link's outcome in a run, in the platoon's link
    /// order: its law has the marginals [`Self::p`] and the covariance [`Self::covariance`].
    pub fn channel_model(&self) -> platoon_channel::ChannelModel {
        let p = self.p();
        match &self.channel {
            LinkChannel::Independent => platoon_channel::ChannelModel::Independent { p },
            LinkChannel::CommonShock { shock } => {
                platoon_channel::ChannelModel::CommonShock { p, shock: *shock }
            }
            LinkChannel::Markov {
                links,
                gilbert_elliott,
            } => platoon_channel::ChannelModel::Markov {
                links: links.clone(),
                gilbert_elliott: *gilbert_elliott,
            },
        }
    }

    /// The chains behind the links, over bursty links.
    pub fn markov(&self) -> Option<&platoon_channel::MarkovLinks> {
        match &self.channel {
            LinkChannel::Markov { links, .. } => Some(links),
            _ => None,
        }
    }

    /// Why a command that analyses or draws the chain (`verb`: "analyse", "sweep", ...) cannot
    /// run on it: ns-3 gives its losses, and no chain exists before a co-simulation fits one.
    pub fn no_chain_to(&self, verb: &str) -> Option<String> {
        self.ns3.as_ref()?;
        Some(format!(
            "{}: channels.model = \"ns3\": the losses come from ns-3 inside a co-simulation, so there is no chain to {verb} before one runs. Run `platoon cosim {}` (it fits a chain per link on half the runs, tests the prediction on the others, and writes fit.toml), then put fit.toml's [channels] table in the scenario",
            self.path.display(),
            self.path.display()
        ))
    }

    /// The same scenario with its `[channels]` table replaced by `table` (a `[channels]` table,
    /// as a co-simulation's fit writes it), read again as a whole file: the chains the theory
    /// predicts from after an ns-3 co-simulation.
    pub fn with_channels(&self, table: &str) -> Result<Self, ScenarioError> {
        let bad = |message: String| ScenarioError {
            file: self.path.display().to_string(),
            line: None,
            column: None,
            field: "channels".to_string(),
            message,
        };
        let mut doc: toml::Table =
            toml::from_str(&self.source).map_err(|e| bad(e.message().trim().to_string()))?;
        let mut new: toml::Table =
            toml::from_str(table).map_err(|e| bad(e.message().trim().to_string()))?;
        let channels = new
            .remove("channels")
            .ok_or_else(|| bad("the table has no [channels]".into()))?;
        doc.insert("channels".into(), channels);
        let text = toml::to_string(&doc).map_err(|e| bad(e.to_string()))?;
        match Document::parse(&text, &self.path)? {
            Document::LookAhead(s) => Ok(Self {
                seed: self.seed,
                ..*s
            }),
            Document::Paper(_) => Err(bad("the platoon is no longer a look-ahead one".into())),
        }
    }

    /// The same scenario with its seed replaced by `seed` (`--seed`), when one is given.
    pub fn with_seed(&self, seed: Option<u64>) -> Self {
        let mut s = self.clone();
        if let Some(seed) = seed {
            s.seed = seed;
        }
        s
    }

    /// The platoon of look-ahead loops.
    pub fn platoon(&self) -> LookAheadPlatoon {
        let vehicles = self
            .followers
            .iter()
            .map(|f| {
                f.preset
                    .vehicle(self.step_length, f.engine_lag, f.index, &f.links)
            })
            .collect();
        LookAheadPlatoon::new(plexe::SIGNALS, vehicles, self.p(), self.covariance())
            .expect("validated scenarios form valid platoons")
    }

    /// The leader's beacons `s_0(k) = [y_0, v_0, u_0]`, `k = 0..=steps` ([`Leader::signals`]).
    pub fn leader_signals(&self) -> Vec<DVector<f64>> {
        self.leader
            .signals(self.step_length, self.steps)
            .into_iter()
            .map(|s| DVector::from_row_slice(&s))
            .collect()
    }

    /// A constant-speed leader's beacons at its initial speed `v`: `σ_0 + σ_1 k` with
    /// `σ_0 = [0, v, 0]`, `σ_1 = [v Ts, 0, 0]`.
    pub fn cruise_signals(&self, v: f64) -> (DVector<f64>, DVector<f64>) {
        (
            DVector::from_vec(vec![0.0, v, 0.0]),
            DVector::from_vec(vec![v * self.step_length, 0.0, 0.0]),
        )
    }

    /// `x_i(0)`: zero at rest; formed in motion, the steady state behind the leader at its
    /// initial speed (every memory holding what the beacons say, every error zero). `platoon` is
    /// the scenario's platoon ([`Self::platoon`]) or a prefix of it.
    pub fn initial_states(
        &self,
        platoon: &LookAheadPlatoon,
    ) -> Result<Vec<DVector<f64>>, platoon_mss::lookahead::steady::NoSteadyState> {
        match self.start {
            Start::Rest => Ok(platoon.zero_states()),
            // A prefix's steady state is the whole platoon's first followers' (nothing behind
            // a follower reaches it).
            Start::Cruise => {
                let n = platoon.vehicles.len();
                debug_assert!(n <= self.followers.len());
                Ok(self.cruise_steady_state()?.constant_state[..n].to_vec())
            }
        }
    }

    /// The whole platoon's steady state behind a leader at its initial speed
    /// ([`Self::cruise_signals`]), computed once for the scenario and its copies.
    pub fn cruise_steady_state(
        &self,
    ) -> Result<
        &platoon_mss::lookahead::steady::SteadyState,
        platoon_mss::lookahead::steady::NoSteadyState,
    > {
        self.cruise
            .0
            .get_or_init(|| {
                let (s0, s1) = self.cruise_signals(self.leader.initial_speed());
                platoon_mss::lookahead::steady::steady_state(&self.platoon(), &s0, &s1)
            })
            .as_ref()
            .map_err(Clone::clone)
    }
}
