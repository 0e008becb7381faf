//! `[sumo]`: the road scene of a co-simulation, its files and the route, checked against
//! the network before anything runs.

use super::*;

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
    /// Whether SUMO may change the platoon's lanes to follow the route (`"off"` by default:
    /// the route must then be drivable lane by lane from `depart_lane`).
    pub lane_changes: platoon_wire::LaneChanges,
    /// Which background traffic the runs of an ensemble see (`"same"` by default).
    pub traffic: Traffic,
    /// SUMO time at which the platoon is inserted (warm-up for traffic) [s].
    pub begin: f64,
    /// false: commands are realised exactly; true: the vehicle type's limits apply.
    pub respect_limits: bool,
    pub accel: f64,
    pub decel: f64,
    pub max_speed: f64,
    /// Extra SUMO options, passed as argv (never through a shell).
    pub options: Vec<String>,
    /// Who drives the followers in SUMO (`sumo.actuator`).
    pub actuator: Actuator,
}

/// `sumo.actuator`: who drives the followers in SUMO.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Actuator {
    /// The controller process commands every follower's speed (the paper's loops).
    #[default]
    Speed,
    /// SUMO's own CC model (Plexe's controllers) drives the followers with their preset; the
    /// controller process decides which beacons arrive (look-ahead presets).
    Plexe,
}

/// `sumo.actuator` as given, or `default`; the value's span for errors.
pub(crate) fn actuator(
    src: &Source,
    raw: &Spanned<RawSumo>,
    default: Actuator,
) -> Result<(Actuator, Option<std::ops::Range<usize>>), ScenarioError> {
    match &raw.get_ref().actuator {
        None => Ok((default, span(raw))),
        Some(a) => match a.get_ref().as_str() {
            "speed" => Ok((Actuator::Speed, span(a))),
            "plexe" => Ok((Actuator::Plexe, span(a))),
            other => Err(src.error(
                span(a),
                "sumo.actuator",
                format!("\"{other}\": expected \"speed\" (the controller commands each follower's speed) or \"plexe\" (SUMO's CC model runs the followers' Plexe presets)"),
            )),
        },
    }
}

/// `sumo.traffic`: which SUMO random draws (departures, driver imperfection, routing) the runs
/// of an ensemble share.
///
/// `Same` (the default) gives every run the scenario's SUMO seed, so the runs differ only
/// through the channel: the ensemble answers "what do the losses do in this traffic", which is
/// the question a Monte-Carlo check of the channel theory asks. `PerRun` gives run `r` its own
/// seed, derived from `(seed, r)`, so the ensemble also spans the traffic's randomness. Tiled
/// copies of a scene in one SUMO share one random stream and cannot see the same traffic, so
/// a batched ensemble with background traffic and `Same` runs unbatched.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Traffic {
    #[default]
    Same,
    PerRun,
}

impl Traffic {
    /// The name in the scenario file and in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            Traffic::Same => "same",
            Traffic::PerRun => "per-run",
        }
    }

    /// SUMO's `--seed` for run `run` of an ensemble seeded `seed`: the scenario's own for
    /// `Same`; for `PerRun` a SplitMix64 mix of both, within SUMO's non-negative 31-bit seeds.
    pub fn sumo_seed(self, seed: u64, run: u64) -> u64 {
        match self {
            Traffic::Same => seed,
            Traffic::PerRun => {
                let mut z = seed ^ run.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                (z ^ (z >> 31)) & 0x7FFF_FFFF
            }
        }
    }
}

/// SUMO options that the bridge sets itself; a scene may not give them (the wire contract).
pub use platoon_wire::BRIDGE_SUMO_OPTIONS;

pub(crate) fn sumo_file(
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
/// to the next (a `<connection>` from one to the other); without lane changes, the lanes too
/// ([`crate::lanes`]). A `sumo:` network is checked by the bridge when it loads it, the same
/// way. The error is the field at fault and the message.
pub(crate) fn check_route(
    net: &Path,
    route: &[String],
    depart_lane: u32,
    lane_changes: platoon_wire::LaneChanges,
) -> Result<(), (&'static str, String)> {
    let edges = |m: String| ("sumo.route", m);
    let text = std::fs::read_to_string(net)
        .map_err(|e| edges(format!("cannot read the net {}: {e}", net.display())))?;
    let doc = roxmltree::Document::parse(&text)
        .map_err(|e| edges(format!("the net {} is not valid XML: {e}", net.display())))?;
    check_edges(&doc, net, route).map_err(edges)?;
    if lane_changes == platoon_wire::LaneChanges::Off {
        crate::lanes::LaneGraph::of(&doc).check(route, depart_lane)?;
    }
    Ok(())
}

fn check_edges(doc: &roxmltree::Document, net: &Path, route: &[String]) -> Result<(), String> {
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

pub(crate) fn validate_sumo(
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
    let lane_changes = match &r.lane_changes {
        None => platoon_wire::LaneChanges::Off,
        Some(l) => match l.get_ref().as_str() {
            "off" => platoon_wire::LaneChanges::Off,
            "strategic" => platoon_wire::LaneChanges::Strategic,
            other => {
                return Err(src.error(
                    span(l),
                    "sumo.lane_changes",
                    format!("\"{other}\": expected \"off\" or \"strategic\""),
                ))
            }
        },
    };
    let traffic = match &r.traffic {
        None => Traffic::Same,
        Some(t) => match t.get_ref().as_str() {
            "same" => Traffic::Same,
            "per-run" => Traffic::PerRun,
            other => {
                return Err(src.error(
                    span(t),
                    "sumo.traffic",
                    format!("\"{other}\": expected \"same\" or \"per-run\""),
                ))
            }
        },
    };
    if let SumoFile::Path(net_path) = &net {
        check_route(net_path, &route, depart_lane, lane_changes).map_err(|(field, m)| {
            let at = if field == "sumo.depart_lane" {
                r.depart_lane
                    .as_ref()
                    .and_then(span)
                    .or_else(|| span(&r.route))
            } else {
                span(&r.route)
            };
            src.error(at, field, m)
        })?;
    }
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
        lane_changes,
        traffic,
        begin,
        respect_limits: r.respect_limits.unwrap_or(false),
        accel,
        decel,
        max_speed,
        options,
        actuator: Actuator::Speed,
    })
}

/// The background vehicles one copy of the scene of `s` holds at most, for the default batch
/// size: what its route files put on the road by the end of the run, or, for files only the
/// bridge can read (`sumo:`), [`ASSUMED_BACKGROUND`].
pub fn background_per_copy(s: &crate::Scenario) -> usize {
    let Some(sumo) = &s.sumo else { return 0 };
    let until = sumo.begin + s.steps as f64 * s.step_length;
    background_vehicles(sumo, until).unwrap_or(ASSUMED_BACKGROUND)
}

/// Background vehicles assumed per copy when the route files cannot be read here: about the
/// motorway scene's 150.
pub const ASSUMED_BACKGROUND: usize = 150;

/// How many background vehicles a scene's route files put on the road up to SUMO time
/// `until` [s] (each copy of the scene has as many in a batch): explicit vehicles and trips
/// departing by then, and what each flow emits by then (`number`, `vehsPerHour`/`perHour`,
/// `period`, or `probability` per second). An upper bound on the vehicles there at once. `None`
/// when a file cannot be read here (a `sumo:` file of the SUMO package, which only the
/// bridge resolves, or unreadable XML).
pub fn background_vehicles(scene: &SumoScene, until: f64) -> Option<usize> {
    let mut total = 0.0;
    for f in &scene.routes {
        let SumoFile::Path(path) = f else {
            return None;
        };
        let text = std::fs::read_to_string(path).ok()?;
        let doc = roxmltree::Document::parse(&text).ok()?;
        for el in doc.descendants().filter(|e| e.is_element()) {
            let num = |name: &str| {
                el.attribute(name)
                    .and_then(|v| v.trim().parse::<f64>().ok())
            };
            match el.tag_name().name() {
                "vehicle" | "trip" if num("depart").is_none_or(|d| d <= until) => total += 1.0,
                "flow" => {
                    let begin = num("begin").unwrap_or(0.0);
                    let end = num("end").unwrap_or(f64::INFINITY).min(until);
                    let span = (end - begin).max(0.0);
                    let by_rate = num("vehsPerHour")
                        .or_else(|| num("perHour"))
                        .map(|r| r * span / 3600.0)
                        .or_else(|| num("period").filter(|p| *p > 0.0).map(|p| span / p))
                        .or_else(|| num("probability").map(|p| p * span));
                    let emitted = match (num("number"), by_rate) {
                        (Some(n), Some(r)) => n.min(r),
                        (Some(n), None) => n,
                        (None, Some(r)) => r,
                        (None, None) => 0.0,
                    };
                    total += emitted.ceil();
                }
                _ => {}
            }
        }
    }
    Some(total as usize)
}

/// `[sumo]` of a file of presets: the scene, with SUMO's CC model as the actuator (the
/// default here; `"speed"` is refused); one minimum gap and one ACC `λ` for all followers
/// (their vehicle type's); CONSENSUS with Plexe's compiled-in gains, at most 8 cars; and
/// SUMO's default Euler update (the presets' discretisation).
pub(crate) fn plexe_scene(
    src: &Source,
    raw: &Spanned<RawSumo>,
    path: &Path,
    followers: &[crate::Follower],
) -> Result<SumoScene, ScenarioError> {
    let (actuator, at) = actuator(src, raw, Actuator::Plexe)?;
    // The linear controller runs in the controller process, SUMO's CC model as its plant
    // (`ccfa`); it cannot share a platoon with Plexe's presets there, whose commands SUMO
    // computes and does not report at full precision.
    if let Some(f) = followers
        .iter()
        .find(|f| matches!(f.preset, crate::Preset::Custom(_)))
    {
        return Err(src.error(at, "sumo.actuator", format!("vehicles[{}]: a custom loop's state need not be SUMO's [y, v, a, u], so the controller process cannot run it on SUMO's CC model: analyse, predict and simulate it without [sumo]", f.entry)));
    }
    if followers.iter().any(|f| !f.preset.is_plexe()) {
        if let Some(f) = followers.iter().find(|f| f.preset.is_plexe()) {
            return Err(src.error(None, format!("vehicles[{}].controller.preset", f.entry), format!("{} beside `linear` followers: co-simulated, a platoon is all Plexe presets (SUMO's controllers) or all `linear` (the controller process's), not both", f.preset.name())));
        }
    }
    if actuator == Actuator::Speed {
        return Err(src.error(at, "sumo.actuator", "\"speed\" would have the controller command the followers' speeds, and a preset is SUMO's own CC model's to run: use \"plexe\" (the default for presets)"));
    }
    let mut scene = validate_sumo(src, raw, path)?;
    scene.actuator = actuator;
    for f in followers {
        if let crate::Preset::Acc(a) = &f.preset {
            // λ is an attribute of the followers' one vehicle type in SUMO.
            let first = followers.iter().find_map(|g| match &g.preset {
                crate::Preset::Acc(b) => Some(b.lambda),
                _ => None,
            });
            if first != Some(a.lambda) {
                return Err(src.error(None, format!("vehicles[{}].controller.lambda", f.entry), format!("{} where the first ACC follower has {}: SUMO's CC model takes λ from the followers' vehicle type, one for the platoon", a.lambda, first.unwrap_or(a.lambda))));
            }
        }
        if let crate::Preset::Consensus(c) = &f.preset {
            if *c != platoon_mss::lookahead::plexe::Consensus::default() {
                return Err(src.error(None, format!("vehicles[{}].controller", f.entry), "SUMO's CONSENSUS has Plexe's gains compiled in (no TraCI key sets b, h or K): co-simulated, it would not run the file's; drop the overrides, or analyse and simulate them without [sumo]"));
            }
            if followers.len() + 1 > 8 {
                return Err(src.error(None, format!("vehicles[{}].count", f.entry), format!("SUMO's CONSENSUS holds at most 8 cars (MAX_N_CARS), the leader included; this platoon has {}", followers.len() + 1)));
            }
        }
        if f.min_gap != followers[0].min_gap {
            return Err(src.error(
                None,
                format!("vehicles[{}].min_gap", f.entry),
                format!("{} where follower 1 has {}: SUMO's CC model measures every gap with its vehicle type's minGap, one for the platoon", f.min_gap, followers[0].min_gap),
            ));
        }
    }
    if let Some(o) = scene
        .options
        .iter()
        .find(|o| o.starts_with("--step-method.ballistic"))
    {
        return Err(src.error(
            raw.get_ref().options.as_ref().and_then(span),
            "sumo.options",
            format!("{o}: the presets are discretised as SUMO's default Euler update steps them; the ballistic update is not modelled"),
        ));
    }
    Ok(scene)
}
