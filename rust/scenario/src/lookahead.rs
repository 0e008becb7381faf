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
//! - `[channels]`: `independent`, or `common-shock` over every link of the platoon
//!   (`θ_ℓ = s b_ℓ`, the rule the paper's followers use, now per link). The other models are
//!   not built for links yet and are refused, naming `channels.model`.

use super::*;
use platoon_mss::lookahead::linear::{self, Compensation};
use platoon_mss::lookahead::{plexe, LookAheadPlatoon, LookAheadVehicle};

/// The preset parameter fields of a `controller` table that are set, with their spans
/// (`preset` first).
pub(crate) fn preset_fields(
    t: &RawTf,
) -> impl Iterator<Item = (&'static str, std::ops::Range<usize>)> + '_ {
    let named: [(&'static str, Option<std::ops::Range<usize>>); 15] = [
        ("preset", t.preset.as_ref().map(|s| s.span())),
        ("c1", t.c1.as_ref().map(|s| s.span())),
        ("xi", t.xi.as_ref().map(|s| s.span())),
        ("omega_n", t.omega_n.as_ref().map(|s| s.span())),
        ("h", t.h.as_ref().map(|s| s.span())),
        ("kp", t.kp.as_ref().map(|s| s.span())),
        ("kd", t.kd.as_ref().map(|s| s.span())),
        ("ka", t.ka.as_ref().map(|s| s.span())),
        ("kv", t.kv.as_ref().map(|s| s.span())),
        ("d", t.d.as_ref().map(|s| s.span())),
        ("lambda", t.lambda.as_ref().map(|s| s.span())),
        ("b", t.b.as_ref().map(|s| s.span())),
        ("k_leader", t.k_leader.as_ref().map(|s| s.span())),
        ("k_predecessor", t.k_predecessor.as_ref().map(|s| s.span())),
        ("k_first", t.k_first.as_ref().map(|s| s.span())),
    ];
    named.into_iter().filter_map(|(n, s)| s.map(|s| (n, s)))
}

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
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LinkChannel {
    Independent,
    /// `θ_ℓ = s b_ℓ`, `s ~ Bern(shock)` shared by every link, `b_ℓ ~ Bern(p_ℓ / shock)`.
    CommonShock {
        shock: f64,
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
    /// What `platoon check` expects (`[expect]`: `verdict`, `conclusion`).
    pub expect: Expect,
    /// The SUMO scene `platoon cosim` runs the presets in, on SUMO's own CC model
    /// (`sumo.actuator = "plexe"`).
    pub sumo: Option<SumoScene>,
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

/// The parameter `name` of a preset's table, checked finite and within `ok`.
fn param(
    src: &Source,
    t: &RawTf,
    field: &str,
    name: &str,
    default: f64,
    ok: (fn(f64) -> bool, &'static str),
) -> Result<f64, ScenarioError> {
    let value = match name {
        "c1" => &t.c1,
        "xi" => &t.xi,
        "omega_n" => &t.omega_n,
        "h" => &t.h,
        "kp" => &t.kp,
        "kd" => &t.kd,
        "ka" => &t.ka,
        "kv" => &t.kv,
        "d" => &t.d,
        "lambda" => &t.lambda,
        "b" => &t.b,
        "k_leader" => &t.k_leader,
        "k_predecessor" => &t.k_predecessor,
        "k_first" => &t.k_first,
        _ => unreachable!("a known parameter"),
    };
    let Some(v) = value else {
        return Ok(default);
    };
    let f = format!("{field}.{name}");
    let x = finite(src, v, &f)?;
    if !(ok.0)(x) {
        return Err(src.error(span(v), f, format!("expected {}, got {x}", ok.1)));
    }
    Ok(x)
}

fn preset(
    src: &Source,
    raw: &Spanned<RawTf>,
    field: &str,
    lookahead_loop: Option<&Spanned<RawLoop>>,
) -> Result<Preset, ScenarioError> {
    let t = raw.get_ref();
    if let Some(tf) = [
        ("zeros", t.zeros.is_some()),
        ("poles", t.poles.is_some()),
        ("gain", t.gain.is_some()),
        ("num", t.num.is_some()),
        ("den", t.den.is_some()),
    ]
    .iter()
    .find(|f| f.1)
    {
        return Err(src.error(
            span(raw),
            format!("{field}.{}", tf.0),
            "a preset is the whole controller: give either `preset` and its parameters, or a transfer function",
        ));
    }
    let name_raw = t.preset.as_ref().expect("a preset table");
    let name = name_raw.get_ref().as_str();
    type Check = (fn(f64) -> bool, &'static str);
    let any: Check = (|_| true, "a finite number");
    let positive: Check = (|x| x > 0.0, "a value > 0");
    let nonneg: Check = (|x| x >= 0.0, "a value >= 0");
    let xi_ok: Check = (|x| x >= 1.0, "ξ >= 1 (Plexe's CACC takes √(ξ² − 1))");
    let p = match name {
        "plexe-acc" => {
            let d = plexe::Acc::default();
            Preset::Acc(plexe::Acc {
                h: param(src, t, field, "h", d.h, positive)?,
                lambda: param(src, t, field, "lambda", d.lambda, any)?,
            })
        }
        "plexe-cacc" => {
            let d = plexe::Cacc::default();
            Preset::Cacc(plexe::Cacc {
                c1: param(src, t, field, "c1", d.c1, any)?,
                xi: param(src, t, field, "xi", d.xi, xi_ok)?,
                omega_n: param(src, t, field, "omega_n", d.omega_n, any)?,
            })
        }
        "plexe-ploeg" => {
            let d = plexe::Ploeg::default();
            Preset::Ploeg(plexe::Ploeg {
                h: param(src, t, field, "h", d.h, positive)?,
                kp: param(src, t, field, "kp", d.kp, any)?,
                kd: param(src, t, field, "kd", d.kd, any)?,
            })
        }
        "plexe-flatbed" => {
            let d = plexe::Flatbed::default();
            Preset::Flatbed(plexe::Flatbed {
                ka: param(src, t, field, "ka", d.ka, any)?,
                kv: param(src, t, field, "kv", d.kv, any)?,
                kp: param(src, t, field, "kp", d.kp, any)?,
                h: param(src, t, field, "h", d.h, nonneg)?,
                d: param(src, t, field, "d", d.d, nonneg)?,
            })
        }
        "linear" => {
            let d = linear::Linear::default();
            Preset::Linear(linear::Linear {
                kp: param(src, t, field, "kp", d.kp, any)?,
                kv: param(src, t, field, "kv", d.kv, any)?,
                ka: param(src, t, field, "ka", d.ka, any)?,
                h: param(src, t, field, "h", d.h, nonneg)?,
                d: param(src, t, field, "d", d.d, nonneg)?,
            })
        }
        "custom" => {
            let vehicle = field.trim_end_matches(".controller");
            let Some(l) = lookahead_loop else {
                return Err(src.error(span(raw), format!("{vehicle}.loop"), "missing: preset \"custom\" is the loop given by its matrices, `loop = { a, g, s, c_zeta, d_zeta, links = [{ b, c, d }, ...] }` (one link per entry of `uses`; docs/lookahead.md)"));
            };
            Preset::Custom(Box::new(custom_loop(src, l, &format!("{vehicle}.loop"))?))
        }
        "plexe-consensus" => {
            let d = plexe::Consensus::default();
            Preset::Consensus(plexe::Consensus {
                b: param(src, t, field, "b", d.b, any)?,
                h: param(src, t, field, "h", d.h, nonneg)?,
                k_leader: param(src, t, field, "k_leader", d.k_leader, any)?,
                k_predecessor: param(src, t, field, "k_predecessor", d.k_predecessor, any)?,
                k_first: param(src, t, field, "k_first", d.k_first, any)?,
            })
        }
        other => {
            return Err(src.error(
                span(name_raw),
                format!("{field}.preset"),
                format!(
                    "unknown preset \"{other}\"; expected one of {}",
                    PRESETS.join(", ")
                ),
            ))
        }
    };
    // A parameter the preset does not have.
    let own: Vec<&str> = p.parameters().iter().map(|(n, _)| *n).collect();
    if let Some((n, sp)) = preset_fields(t).find(|(n, _)| *n != "preset" && !own.contains(n)) {
        return Err(src.error(
            Some(sp),
            format!("{field}.{n}"),
            format!(
                "{} has no parameter `{n}`; its parameters are {}",
                p.name(),
                own.join(", ")
            ),
        ));
    }
    Ok(p)
}

/// A `loop` table's matrices as a loop; the senders are set from `uses` per follower, and the
/// shapes are checked with the whole platoon ([`LookAheadPlatoon::new`]).
fn custom_loop(
    src: &Source,
    raw: &Spanned<RawLoop>,
    field: &str,
) -> Result<LookAheadVehicle, ScenarioError> {
    let l = raw.get_ref();
    let sp = span(raw);
    let m =
        |rows: &[Vec<f64>], name: &str| matrix(src, rows, format!("{field}.{name}"), sp.clone());
    let a = m(&l.a, "a")?;
    let s = m(&l.s, "s")?;
    let n = a.nrows();
    let n_pred = l.d_zeta.len();
    let g = match &l.g {
        Some(g) => m(g, "g")?,
        None => DMatrix::zeros(n, n_pred),
    };
    let mut links = Vec::with_capacity(l.links.len());
    for (k, link) in l.links.iter().enumerate() {
        links.push(platoon_mss::lookahead::Link {
            sender: 0,
            b: m(&link.b, &format!("links[{k}].b"))?,
            c: m(&link.c, &format!("links[{k}].c"))?,
            d: m(&link.d, &format!("links[{k}].d"))?,
        });
    }
    for (name, x) in [("a", &l.a), ("s", &l.s)] {
        if x.iter().flatten().any(|v| !v.is_finite()) {
            return Err(src.error(
                sp.clone(),
                format!("{field}.{name}"),
                "every entry must be a finite number",
            ));
        }
    }
    Ok(LookAheadVehicle {
        a,
        g,
        links,
        s,
        c_zeta: nalgebra::RowDVector::from_row_slice(&l.c_zeta),
        d_zeta: nalgebra::RowDVector::from_row_slice(&l.d_zeta),
    })
}

/// A name of `uses` as the sender it names, for follower `i` of `n`; `None` for a
/// `predecessor-K` that reaches past the leader for this follower (the first `K − 1`
/// followers of a two-predecessor platoon hear fewer vehicles, as in the literature's TPF).
fn sender(
    src: &Source,
    name: &Spanned<String>,
    field: &str,
    i: usize,
    n: usize,
) -> Result<Option<usize>, ScenarioError> {
    let text = name.get_ref().as_str();
    let bad = |m: String| src.error(span(name), field, m);
    let j: i64 = match text {
        "predecessor" => i as i64 - 1,
        "leader" => 0,
        _ => {
            if let Some(k) = text.strip_prefix("predecessor-") {
                let k: i64 = k.parse().ok().filter(|k| *k >= 1).ok_or_else(|| {
                    bad(format!("\"{text}\": expected predecessor-K with K >= 1"))
                })?;
                if k as usize > n {
                    return Err(bad(format!("\"{text}\" is beyond the platoon for every follower: it has {n} followers, so K <= {n}")));
                }
                if k as usize > i {
                    return Ok(None);
                }
                i as i64 - k
            } else if let Some(j) = text.strip_prefix("vehicle-") {
                j.parse().map_err(|_| {
                    bad(format!(
                        "\"{text}\": expected vehicle-J with J a vehicle number (0 is the leader)"
                    ))
                })?
            } else {
                return Err(bad(format!("unknown vehicle \"{text}\"; expected predecessor, leader, predecessor-K or vehicle-J")));
            }
        }
    };
    if j < 0 {
        return Err(bad(format!("\"{text}\" of follower {i} would be vehicle {j}, beyond the platoon (the leader is vehicle 0)")));
    }
    if j as usize > n {
        return Err(bad(format!(
            "\"{text}\": vehicle {j} is beyond the platoon of {n} followers"
        )));
    }
    if j as usize >= i {
        return Err(bad(format!("\"{text}\" is vehicle {j}, which is not ahead of follower {i}: information flows backwards only")));
    }
    Ok(Some(j as usize))
}

fn probability(
    src: &Source,
    sp: &Spanned<NumOrList>,
    x: f64,
    field: &str,
) -> Result<f64, ScenarioError> {
    if !(x.is_finite() && x > 0.0 && x <= 1.0) {
        return Err(src.error(
            span(sp),
            field,
            format!("expected an arrival probability in (0, 1], got {x}"),
        ));
    }
    Ok(x)
}

fn follower(
    src: &Source,
    e: usize,
    i: usize,
    n: usize,
    raw: &Spanned<RawVehicle>,
) -> Result<Follower, ScenarioError> {
    let v = raw.get_ref();
    let at = |name: &str| format!("vehicles[{e}].{name}");
    let ctrl = v.controller.as_ref().ok_or_else(|| {
        src.error(span(raw), at("controller"), "missing: the platoon's other followers have look-ahead presets; give this one a preset too (`controller = { preset = \"plexe-cacc\" }`): a paper loop, which beacons only its position, cannot lead a preset that needs speeds and commands")
    })?;
    if ctrl.get_ref().preset.is_none() {
        return Err(src.error(span(ctrl), at("controller.preset"), "missing: the platoon's other followers have look-ahead presets; a paper loop, which beacons only its position, cannot mix with presets that need speeds and commands"));
    }
    let preset = preset(src, ctrl, &at("controller"), v.lookahead_loop.as_ref())?;
    if let (Some(l), false) = (&v.lookahead_loop, matches!(preset, Preset::Custom(_))) {
        return Err(src.error(
            span(l),
            at("loop"),
            format!(
                "goes with `controller = {{ preset = \"custom\" }}` only; {} builds its own loop",
                preset.name()
            ),
        ));
    }
    for (name, given) in [
        ("plant", v.plant.as_ref().map(|s| s.span())),
        ("headway", v.headway.as_ref().map(|s| s.span())),
        ("strategy", v.strategy.as_ref().map(|s| s.span())),
        (
            "gain_schedule_window",
            v.gain_schedule_window.as_ref().map(|s| s.span()),
        ),
        ("custom", v.custom.as_ref().map(|s| s.span())),
    ] {
        if let Some(sp) = given {
            return Err(src.error(Some(sp), at(name), format!("does not go with a preset: {} has its own plant (SUMO's first-order engine lag, `engine_lag`), spacing policy and compensation ({})", preset.name(), if preset.is_plexe() { "hold, as Plexe's" } else { "per link: `compensation`" })));
        }
    }
    if let Preset::Custom(_) = preset {
        for (name, given) in [
            ("engine_lag", v.engine_lag.as_ref().map(|s| s.span())),
            ("compensation", v.compensation.as_ref().map(|s| s.span())),
        ] {
            if let Some(sp) = given {
                return Err(src.error(Some(sp), at(name), "does not go with preset \"custom\": the plant and each link's compensation are in the loop's matrices"));
            }
        }
    }
    let engine_lag = optional_nonneg(src, &v.engine_lag, &at("engine_lag"), 0.5)?;
    let length = optional_nonneg(src, &v.length, &at("length"), DEFAULT_LENGTH)?;
    let min_gap = optional_nonneg(src, &v.min_gap, &at("min_gap"), DEFAULT_MIN_GAP)?;
    // `uses`, in the file's order (which orders `p` and `compensation`): a Plexe preset's
    // set is its controller's; the linear controller's is free (default: the predecessor).
    let roles: Vec<Option<usize>> = match &v.uses {
        None if !preset.is_plexe() => vec![Some(i - 1)],
        None => preset.senders(i).into_iter().map(Some).collect(),
        Some(list) => {
            let mut out = Vec::new();
            for name in list.get_ref() {
                out.push(sender(src, name, &at("uses"), i, n)?);
            }
            if preset.is_plexe() {
                let mut want = preset.senders(i);
                want.sort_unstable();
                let mut got: Vec<usize> = out.iter().flatten().copied().collect();
                got.sort_unstable();
                got.dedup();
                if got != want || (i > 1 && out.len() != want.len()) || out.contains(&None) {
                    let hears = match (preset.has_links(), preset.hears_leader()) {
                        (false, _) => "nothing over the air (radar only)",
                        (true, true) => "its predecessor and the leader",
                        (true, false) => "its predecessor",
                    };
                    return Err(src.error(span(list), at("uses"), format!("{} hears {hears}: uses = [{}] names other vehicles (follower {i} would hear {got:?}, the preset hears {want:?}); a Plexe preset's topology is its controller's (the `linear` preset hears any set)", preset.name(), list.get_ref().iter().map(|s| format!("\"{}\"", s.get_ref())).collect::<Vec<_>>().join(", "))));
                }
            } else if out.iter().all(Option::is_none) {
                return Err(src.error(span(list), at("uses"), format!("follower {i} would hear no vehicle: the linear controller needs at least one ahead of it (add \"predecessor\" or \"leader\")")));
            }
            out
        }
    };
    if let Preset::Custom(c) = &preset {
        let at_uses = v.uses.as_ref().map_or_else(|| span(raw), span);
        let resolved: Vec<usize> = roles.iter().flatten().copied().collect();
        let mut distinct = resolved.clone();
        distinct.sort_unstable();
        distinct.dedup();
        if resolved.len() != roles.len() || distinct.len() != roles.len() {
            return Err(src.error(at_uses, at("uses"), format!("follower {i} would hear {resolved:?} for the {} entries of uses: a custom loop's links are its own matrices, so every entry must name a distinct vehicle for every follower of the entry (give the first followers an entry of their own)", roles.len())));
        }
        if c.links.len() != roles.len() {
            return Err(src.error(
                v.lookahead_loop.as_ref().and_then(span),
                at("loop.links"),
                format!(
                    "{} links for the {} entries of uses: give one `{{ b, c, d }}` per entry",
                    c.links.len(),
                    roles.len()
                ),
            ));
        }
    }
    // The links: one per distinct sender, in the order of first mention (the first
    // follower's predecessor is the leader: one beacon, one link, the first entry's).
    let mut senders: Vec<usize> = Vec::new();
    let mut entry_of: Vec<usize> = Vec::new();
    let order: Vec<usize> = if preset.is_plexe() {
        preset.senders(i)
    } else {
        roles.iter().flatten().copied().collect()
    };
    for s in order {
        if !senders.contains(&s) {
            senders.push(s);
            entry_of.push(
                roles
                    .iter()
                    .position(|r| *r == Some(s))
                    .expect("a sender of `uses`"),
            );
        }
    }
    let entries_text = if v.uses.is_some() {
        "as given"
    } else if preset.is_plexe() {
        "the preset's: predecessor, leader"
    } else {
        "the default: predecessor"
    };
    let ps: Vec<f64> = match &v.p {
        None if senders.is_empty() => vec![],
        None => {
            return Err(src.error(span(raw), at("p"), "missing: the arrival probability of each link (one number for all, or one per entry of `uses`)"))
        }
        Some(sp) if senders.is_empty() => {
            return Err(src.error(span(sp), at("p"), format!("{} hears nothing over the air (radar only): it has no link to give p", preset.name())))
        }
        Some(sp) => match sp.get_ref() {
            NumOrList::One(x) => {
                let x = probability(src, sp, *x, &at("p"))?;
                vec![x; senders.len()]
            }
            NumOrList::Many(list) => {
                if list.len() != roles.len() {
                    return Err(src.error(span(sp), at("p"), format!("{} values for the {} entries of uses ({entries_text}): give one per entry, or one number for every link", list.len(), roles.len())));
                }
                let mut out = Vec::with_capacity(senders.len());
                for k in &entry_of {
                    out.push(probability(src, sp, list[*k], &at("p"))?);
                }
                out
            }
        },
    };
    let comps: Vec<Compensation> = match &v.compensation {
        None => vec![Compensation::Hold; senders.len()],
        Some(c) if preset.is_plexe() => {
            return Err(src.error(span(c), at("compensation"), format!("{} holds a lost beacon, as Plexe does; the compensation is chosen per link for the `linear` preset only", preset.name())))
        }
        Some(c) => {
            let name = |x: &str| {
                Compensation::from_name(x).ok_or_else(|| {
                    src.error(span(c), at("compensation"), format!("unknown compensation \"{x}\"; expected one of {}", Compensation::NAMES.join(", ")))
                })
            };
            match c.get_ref() {
                StrOrList::One(x) => vec![name(x)?; senders.len()],
                StrOrList::Many(list) => {
                    if list.len() != roles.len() {
                        return Err(src.error(span(c), at("compensation"), format!("{} values for the {} entries of uses ({entries_text}): give one per entry, or one name for every link", list.len(), roles.len())));
                    }
                    let mut out = Vec::with_capacity(senders.len());
                    for x in list {
                        name(x)?;
                    }
                    for k in &entry_of {
                        out.push(name(&list[*k])?);
                    }
                    out
                }
            }
        }
    };
    Ok(Follower {
        index: i,
        entry: e,
        preset,
        engine_lag,
        length,
        min_gap,
        links: senders
            .into_iter()
            .zip(ps)
            .zip(comps)
            .map(|((sender, p), compensation)| LinkSpec {
                sender,
                p,
                compensation,
            })
            .collect(),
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
    if let (Some(_), Some(x)) = (expect.string_stable, &raw.expect) {
        let at = x.get_ref().string_stable.as_ref().map(|b| b.span());
        return Err(src.error(
            at,
            "expect.string_stable",
            "string stability is not computed for look-ahead platoons yet (docs/lookahead.md); expect `verdict` or `conclusion`",
        ));
    }
    let mut entries = Vec::new();
    for (e, v) in raw.vehicles.get_ref().iter().enumerate() {
        entries.extend(std::iter::repeat_n(
            (e, v),
            count(src, e, v, entries.len())?,
        ));
    }
    let n = entries.len();
    let mut followers = Vec::with_capacity(n);
    for (idx, (e, v)) in entries.iter().enumerate() {
        followers.push(follower(src, *e, idx + 1, n, v)?);
    }
    let (channel, seed) = match &raw.channels {
        None => (LinkChannel::Independent, 0),
        Some(c) => link_channel(src, c, &followers)?,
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
    let out = LookAheadScenario {
        name,
        expect,
        sumo,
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
    };
    // A platoon formed in motion starts at the steady state behind its leader's initial
    // speed, which every loop must have.
    if let Err(e) = out.initial_states(&out.platoon()) {
        return Err(src.error(
            start_span,
            "platoon.start",
            format!("start = \"cruise\": {e}"),
        ));
    }
    Ok(out)
}

fn link_channel(
    src: &Source,
    raw: &Spanned<RawChannels>,
    followers: &[Follower],
) -> Result<(LinkChannel, u64), ScenarioError> {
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
    if !matches!(model, "independent" | "common-shock") {
        return Err(src.error(model_span, "channels.model", format!("model = \"{model}\" is not built for look-ahead links yet; independent and common-shock are (docs/plexe.md)")));
    }
    channels::check_fields(src, c, model, model_span.clone())?;
    let channel = match model {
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
    Ok((channel, seed))
}

impl LookAheadScenario {
    /// Every link's arrival probability, in the platoon's order (follower by follower).
    pub fn p(&self) -> Vec<f64> {
        self.followers
            .iter()
            .flat_map(|f| f.links.iter().map(|l| l.p))
            .collect()
    }

    /// `Σ_Θ = Cov(θ)` over every link, structured (never a full matrix of every link).
    pub fn covariance(&self) -> platoon_channel::Covariance {
        let p = self.p();
        let diag = p.iter().map(|p| p * (1.0 - p)).collect();
        match self.channel {
            LinkChannel::Independent => platoon_channel::Covariance::Diagonal(diag),
            LinkChannel::CommonShock { shock } => platoon_channel::Covariance::CommonShock {
                diag,
                p,
                scale: 1.0 / shock - 1.0,
            },
        }
    }

    /// The channel model that draws every link's outcome in a run, in the platoon's link
    /// order: its law has the marginals [`Self::p`] and the covariance [`Self::covariance`].
    pub fn channel_model(&self) -> platoon_channel::ChannelModel {
        let p = self.p();
        match self.channel {
            LinkChannel::Independent => platoon_channel::ChannelModel::Independent { p },
            LinkChannel::CommonShock { shock } => {
                platoon_channel::ChannelModel::CommonShock { p, shock }
            }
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
    /// initial speed (every memory holding what the beacons say, every error zero).
    pub fn initial_states(
        &self,
        platoon: &LookAheadPlatoon,
    ) -> Result<Vec<DVector<f64>>, platoon_mss::lookahead::steady::NoSteadyState> {
        match self.start {
            Start::Rest => Ok(platoon
                .vehicles
                .iter()
                .map(|v| DVector::zeros(v.n_x()))
                .collect()),
            Start::Cruise => {
                let (s0, s1) = self.cruise_signals(self.leader.initial_speed());
                Ok(
                    platoon_mss::lookahead::steady::steady_state(platoon, &s0, &s1)?
                        .constant_state
                        .clone(),
                )
            }
        }
    }
}
