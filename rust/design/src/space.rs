//! The design space, the objectives and the constraints: the file's `[design]` table
//! ([`platoon_scenario::DesignTable`]), the command line's choices over it, and the defaults
//! drawn from the file's own values where both are silent (docs/design.md).

use crate::figures::{Figures, Losses};
use platoon_scenario::{
    Document, OverrideError, Overrides, ScenarioError, LINK_COMPENSATIONS, PAPER_STRATEGIES,
};

/// A figure to optimise, with its direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// The largest loss rate at which the platoon stays mean-square stable (maximised).
    LossTolerance,
    /// `1 − ρ(A ⊗ A + Δ)` at the file's channel (maximised).
    VarianceMargin,
    /// `1 − ρ(A)` (maximised).
    MeanMargin,
    /// The largest `Var ζ_i(k)` over the vehicles and this manoeuvre's horizon (minimised).
    PeakVariance,
    /// The largest stationary variance (minimised).
    StationaryVariance,
    /// The largest `‖T_i‖∞` with perfect links (minimised).
    IdealHinf,
    /// The largest `‖T̄_i‖∞` of the mean (minimised).
    MeanHinf,
    /// The largest mean-square gain `γ_i` (minimised).
    Gamma,
}

impl Objective {
    pub const ALL: [Objective; 8] = [
        Objective::LossTolerance,
        Objective::VarianceMargin,
        Objective::MeanMargin,
        Objective::PeakVariance,
        Objective::StationaryVariance,
        Objective::IdealHinf,
        Objective::MeanHinf,
        Objective::Gamma,
    ];

    /// Its name in files and on the command line (`platoon_scenario::OBJECTIVES`).
    pub fn name(self) -> &'static str {
        match self {
            Objective::LossTolerance => "loss-tolerance",
            Objective::VarianceMargin => "variance-margin",
            Objective::MeanMargin => "mean-margin",
            Objective::PeakVariance => "peak-variance",
            Objective::StationaryVariance => "stationary-variance",
            Objective::IdealHinf => "ideal-hinf",
            Objective::MeanHinf => "mean-hinf",
            Objective::Gamma => "gamma",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|o| o.name() == name)
    }

    /// Larger is better.
    pub fn maximised(self) -> bool {
        matches!(
            self,
            Objective::LossTolerance | Objective::VarianceMargin | Objective::MeanMargin
        )
    }

    /// The figure, where it exists.
    pub fn value(self, f: &Figures) -> Option<f64> {
        match self {
            Objective::LossTolerance => f.loss_tolerance.map(|t| t.loss),
            Objective::VarianceMargin => Some(f.variance_margin),
            Objective::MeanMargin => Some(f.mean_margin),
            Objective::PeakVariance => f.peak_variance,
            Objective::StationaryVariance => f.stationary_variance,
            Objective::IdealHinf => f.ideal_hinf,
            Objective::MeanHinf => f.mean_hinf,
            Objective::Gamma => f.gamma,
        }
    }

    /// What the search minimises: the figure, negated where larger is better; `+∞` where it
    /// does not exist (an infinite norm, a diverging variance, no tolerance).
    pub fn cost(self, f: &Figures) -> f64 {
        match self.value(f) {
            Some(v) if self.maximised() => -v,
            Some(v) => v,
            None => f64::INFINITY,
        }
    }
}

/// A constraint besides mean-square stability at the file's channel, which every design
/// must meet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Constraint {
    /// `‖T_i‖∞ ≤ 1` for every follower, as `analyze`'s verdict decides it.
    IdealStringStable,
    /// `‖T̄_i‖∞ ≤ 1`.
    MeanStringStable,
    /// `γ_i ≤ 1`: the energy of every manoeuvre does not grow along the string.
    VarianceStringStable,
}

impl Constraint {
    pub fn name(self) -> &'static str {
        match self {
            Constraint::IdealStringStable => "ideal-string-stable",
            Constraint::MeanStringStable => "mean-string-stable",
            Constraint::VarianceStringStable => "variance-string-stable",
        }
    }

    fn from_name(name: &str) -> Option<Self> {
        [
            Constraint::IdealStringStable,
            Constraint::MeanStringStable,
            Constraint::VarianceStringStable,
        ]
        .into_iter()
        .find(|c| c.name() == name)
    }

    /// Whether `f` meets it (the verdict `true`: within the round-off of the structural unit
    /// gain), and by how much it misses where not: the figure less 1, or 1 where the figure
    /// is infinite or the verdict undetermined.
    pub fn miss(self, f: &Figures) -> Option<f64> {
        let (verdict, value) = match self {
            Constraint::IdealStringStable => (f.ideal_string_stable, f.ideal_hinf),
            Constraint::MeanStringStable => (f.mean_string_stable, f.mean_hinf),
            Constraint::VarianceStringStable => (f.variance_string_stable, f.gamma),
        };
        match verdict {
            Some(true) => None,
            _ => Some(value.map_or(1.0, |v| (v - 1.0).max(f64::EPSILON))),
        }
    }
}

/// One free number: a `--set` path of the file and its bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    pub path: String,
    pub lo: f64,
    pub hi: f64,
    /// The file's own value (a start of the search, and the comparison's design).
    pub initial: f64,
}

/// What the command line chooses over the `[design]` table (`None`: the table's, then the
/// default).
#[derive(Debug, Clone, Default)]
pub struct Choices {
    pub objective: Option<String>,
    pub front: Option<[String; 2]>,
    pub constraints: Option<Vec<String>>,
    pub seed: Option<u64>,
    pub evaluations: Option<usize>,
    pub starts: Option<usize>,
}

/// The whole design problem, checked.
#[derive(Debug, Clone)]
pub struct Space {
    pub parameters: Vec<Parameter>,
    /// The strategies to choose among, by name, put at `vehicles.K.<choice_key>` of every
    /// table; `[None]` where the file's own is kept (a loop with its own matrices,
    /// `strategy = "custom"`, or look-ahead presets other than the linear one).
    pub strategies: Vec<Option<&'static str>>,
    /// `strategy` for the paper's loops, `compensation` for the linear look-ahead preset.
    pub choice_key: &'static str,
    /// The file's own strategy (the comparison's), where it is one by name for every table.
    pub file_strategy: Option<&'static str>,
    /// A look-ahead file (Plexe's presets, the linear controller): no string-stability
    /// figures yet (docs/lookahead.md).
    pub lookahead: bool,
    /// How many `[[vehicles]]` tables the file has (each table's strategy is set alike).
    pub groups: usize,
    pub objective: Objective,
    pub front: [Objective; 2],
    pub constraints: Vec<Constraint>,
    pub losses: Losses,
    pub seed: u64,
    pub starts: usize,
    pub evaluations: usize,
}

/// Default evaluation budget: the paper's section 5.2 problem (N = 10, five strategies, four
/// free numbers) evaluates about 150 points a second on this project's two-core machine
/// (docs/design.md), so the default stays well under a minute.
pub const DEFAULT_EVALUATIONS: usize = 3000;
/// Default starts per strategy: the file's own design and two random points in the bounds.
pub const DEFAULT_STARTS: usize = 3;

impl Space {
    /// The design problem of `scenario` (its text is `o`): the `[design]` table, `choices`
    /// over it, the defaults where both are silent. Bad input names the field:
    /// `design.parameters."PATH"` for a path that names no number or a bound that is not a
    /// valid value there, `design.objective` for an objective the channel does not define.
    pub fn of(doc: &Document, o: &Overrides, choices: &Choices) -> Result<Space, ScenarioError> {
        let (path, table, file_seed, lookahead) = match doc {
            Document::Paper(s) => (&s.path, s.design.clone(), s.seed, None),
            Document::LookAhead(s) => (&s.path, s.design.clone(), s.seed, Some(&**s)),
        };
        let file = path.display().to_string();
        let bad = |field: &str, message: String| ScenarioError {
            file: file.clone(),
            line: None,
            column: None,
            field: field.to_string(),
            message,
        };
        let table = table.unwrap_or_default();
        let groups = o.entries("vehicles").unwrap_or(0);
        let losses = losses(o, groups);
        // Objectives.
        let objective_field = if choices.objective.is_some() {
            "--objective"
        } else {
            "design.objective"
        };
        let objective = match choices.objective.as_ref().or(table.objective.as_ref()) {
            Some(n) => Objective::from_name(n).ok_or_else(|| {
                bad(
                    objective_field,
                    format!(
                        "no such objective: \"{n}\"; expected one of {}",
                        platoon_scenario::OBJECTIVES.join(", ")
                    ),
                )
            })?,
            None if matches!(losses, Losses::Unsupported(_)) => Objective::VarianceMargin,
            None => Objective::LossTolerance,
        };
        let front_field = if choices.front.is_some() {
            "--front"
        } else {
            "design.front"
        };
        let front = match choices.front.as_ref().or(table.front.as_ref()) {
            Some([a, b]) => {
                let one = |n: &str| {
                    Objective::from_name(n).ok_or_else(|| {
                        bad(
                            front_field,
                            format!(
                                "no such objective: \"{n}\"; expected one of {}",
                                platoon_scenario::OBJECTIVES.join(", ")
                            ),
                        )
                    })
                };
                let (a, b) = (one(a)?, one(b)?);
                if a == b {
                    return Err(bad(front_field, "expected two different objectives".into()));
                }
                [a, b]
            }
            None => {
                // Against the peak variance, except over bursty links, where Lemma 2 over
                // per-link chains costs about a second a point at N = 10: the variance
                // margin there.
                let bursty = matches!(o.word("channels.model"), Some("gilbert-elliott" | "markov"));
                let second = match (bursty, objective) {
                    (false, Objective::PeakVariance) | (true, Objective::VarianceMargin) => {
                        if matches!(losses, Losses::Unsupported(_)) {
                            Objective::MeanMargin
                        } else {
                            Objective::LossTolerance
                        }
                    }
                    (false, _) => Objective::PeakVariance,
                    (true, _) => Objective::VarianceMargin,
                };
                [objective, second]
            }
        };
        if let Losses::Unsupported(why) = &losses {
            for (o, field) in [
                (objective, objective_field),
                (front[0], front_field),
                (front[1], front_field),
            ] {
                if o == Objective::LossTolerance {
                    return Err(bad(
                        field,
                        format!("\"loss-tolerance\" is not defined here: {why}"),
                    ));
                }
            }
        }
        let constraints = match &choices.constraints {
            Some(list) => list
                .iter()
                .map(|c| {
                    Constraint::from_name(c).ok_or_else(|| {
                        bad(
                            "--constraints",
                            format!(
                                "no such constraint: \"{c}\"; expected some of {}",
                                platoon_scenario::CONSTRAINTS.join(", ")
                            ),
                        )
                    })
                })
                .collect::<Result<Vec<_>, _>>()?,
            None => table
                .constraints
                .iter()
                .map(|c| Constraint::from_name(c).expect("checked by the scenario"))
                .collect(),
        };
        // Strategies: by name in every table, or the file's own.
        let (choice_key, allowed): (&'static str, &'static [&'static str]) = match lookahead {
            None => ("strategy", &PAPER_STRATEGIES),
            Some(_) => ("compensation", &LINK_COMPENSATIONS),
        };
        let names: Vec<Option<&'static str>> = (1..=groups)
            .map(|k| {
                let word = o.word(&format!("vehicles.{k}.{choice_key}"));
                match lookahead {
                    None => word.and_then(|w| allowed.iter().copied().find(|a| *a == w)),
                    // The linear preset's links: one compensation for all (or none given:
                    // its default); a list per link, or another preset, keeps the file's.
                    Some(_) => {
                        let linear =
                            o.word(&format!("vehicles.{k}.controller.preset")) == Some("linear");
                        let listed = o.entries(&format!("vehicles.{k}.{choice_key}")).is_some();
                        match (linear && !listed, word) {
                            (false, _) => None,
                            (true, None) => Some("zero"),
                            (true, Some(w)) => allowed.iter().copied().find(|a| *a == w),
                        }
                    }
                }
            })
            .collect();
        let named = groups > 0 && names.iter().all(Option::is_some);
        let file_strategy = names
            .first()
            .copied()
            .flatten()
            .filter(|s| named && names.iter().all(|n| *n == Some(*s)));
        let strategies: Vec<Option<&'static str>> = match &table.strategies {
            Some(list) if !named => {
                return Err(bad(
                    "design.strategies",
                    format!(
                        "{}, so the strategy cannot be chosen; drop `strategies` ({})",
                        if lookahead.is_some() {
                            "a [[vehicles]] table is not the linear preset with one compensation for its links"
                        } else {
                            "a [[vehicles]] table has strategy = \"custom\" (its own matrices)"
                        },
                        list.join(", ")
                    ),
                ))
            }
            Some(list) => list.iter().copied().map(Some).collect(),
            None if named => allowed.iter().copied().map(Some).collect(),
            None => vec![None],
        };
        // Parameters: the table's, checked, or the controllers' own numbers.
        let parameters = match &table.parameters {
            Some(list) => {
                let mut out = vec![];
                for (path, lo, hi) in list {
                    out.push(checked(o, path, *lo, *hi, &bad)?);
                }
                out
            }
            None => match lookahead {
                None => default_parameters(o, groups),
                Some(la) => preset_parameters(o, la),
            },
        };
        if parameters.is_empty() && strategies.len() <= 1 {
            return Err(bad(
                "design.parameters",
                "the design space is empty: no number is free (no [design.parameters], and the controllers have no zero, pole, gain or coefficient to vary) and at most one strategy to choose".into(),
            ));
        }
        Ok(Space {
            parameters,
            strategies,
            choice_key,
            file_strategy,
            lookahead: lookahead.is_some(),
            groups,
            objective,
            front,
            constraints,
            losses,
            seed: choices.seed.or(table.seed).unwrap_or(file_seed),
            starts: choices.starts.or(table.starts).unwrap_or(DEFAULT_STARTS),
            evaluations: choices
                .evaluations
                .or(table.evaluations)
                .unwrap_or(DEFAULT_EVALUATIONS),
        })
    }

    /// The paths and values of a point, for [`Overrides::apply`].
    pub fn sets<'a>(&'a self, x: &[f64]) -> Vec<(&'a str, f64)> {
        self.parameters
            .iter()
            .zip(x)
            .map(|(p, v)| (p.path.as_str(), *v))
            .collect()
    }

    /// The strategy of every table, for [`Overrides::apply_words`].
    pub fn words(&self, strategy: Option<&'static str>) -> Vec<(String, &'static str)> {
        match strategy {
            None => vec![],
            Some(s) => (1..=self.groups)
                .map(|k| (format!("vehicles.{k}.{}", self.choice_key), s))
                .collect(),
        }
    }

    /// The figures the search reads: those of the objective, the front and the constraints.
    pub fn needs(&self) -> crate::figures::Needs {
        let reads = |o: Objective| o == self.objective || self.front.contains(&o);
        crate::figures::Needs {
            tolerance: reads(Objective::LossTolerance),
            peak_variance: reads(Objective::PeakVariance),
            stationary_variance: reads(Objective::StationaryVariance),
        }
    }

    /// The file's own values.
    pub fn initial(&self) -> Vec<f64> {
        self.parameters.iter().map(|p| p.initial).collect()
    }
}

/// A `[design.parameters]` entry, checked against the file: the path names a number, and
/// each bound put in gives a valid scenario.
fn checked(
    o: &Overrides,
    path: &str,
    lo: f64,
    hi: f64,
    bad: &dyn Fn(&str, String) -> ScenarioError,
) -> Result<Parameter, ScenarioError> {
    let field = format!("design.parameters.\"{path}\"");
    let initial = o.number(path).ok_or_else(|| {
        bad(
            &field,
            format!("'{path}' names no number of the file (a --set path: vehicles.1.controller.gain, vehicles.1.controller.zeros.2, vehicles.1.headway)"),
        )
    })?;
    for bound in [lo, hi] {
        match o.apply(&[(path, bound)]) {
            Ok(_) => {}
            Err(OverrideError::Invalid(e)) => {
                return Err(bad(
                    &field,
                    format!(
                        "the bound {bound} is not a valid value of '{path}': {}: {}",
                        e.field, e.message
                    ),
                ))
            }
            Err(e @ OverrideError::Path { .. }) => return Err(bad(&field, e.to_string())),
        }
    }
    Ok(Parameter {
        path: path.to_string(),
        lo,
        hi,
        initial: initial.clamp(lo, hi),
    })
}

/// The controllers' own numbers, each free near its value: a zero-pole-gain controller's
/// gain within a factor 4 (its sign kept), each zero and pole within ±0.5 (inside ±0.99 where
/// it is inside the unit circle; a pole at 1, the controller's integrator, is kept: the zeros
/// at z = 1 that Corollary 1 needs come from it); a coefficient controller's coefficients
/// within ±50% (±0.1 where 0), its leading denominator coefficient kept (the scale).
fn default_parameters(o: &Overrides, groups: usize) -> Vec<Parameter> {
    let mut out = vec![];
    for k in 1..=groups {
        let at = |f: &str| format!("vehicles.{k}.controller.{f}");
        if o.word(&format!("vehicles.{k}.strategy")) == Some("custom") {
            continue;
        }
        if let Some(g) = o.number(&at("gain")) {
            let (lo, hi) = match g {
                g if g > 0.0 => (g / 4.0, 4.0 * g),
                g if g < 0.0 => (4.0 * g, g / 4.0),
                _ => (-1.0, 1.0),
            };
            out.push(Parameter {
                path: at("gain"),
                lo,
                hi,
                initial: g,
            });
        }
        for list in ["zeros", "poles"] {
            for j in 1..=o.entries(&at(list)).unwrap_or(0) {
                let path = at(&format!("{list}.{j}"));
                let Some(v) = o.number(&path) else { continue };
                if list == "poles" && (v - 1.0).abs() < 1e-12 {
                    continue;
                }
                let (mut lo, mut hi) = (v - 0.5, v + 0.5);
                if v.abs() < 1.0 {
                    (lo, hi) = (lo.max(-0.99), hi.min(0.99));
                }
                out.push(Parameter {
                    path,
                    lo,
                    hi,
                    initial: v,
                });
            }
        }
        for list in ["num", "den"] {
            for j in 1..=o.entries(&at(list)).unwrap_or(0) {
                if list == "den" && j == 1 {
                    continue;
                }
                let path = at(&format!("{list}.{j}"));
                let Some(v) = o.number(&path) else { continue };
                let w = if v == 0.0 { 0.1 } else { 0.5 * v.abs() };
                out.push(Parameter {
                    path,
                    lo: v - w,
                    hi: v + w,
                    initial: v,
                });
            }
        }
    }
    out
}

/// Bounds around a positive or negative `v` by a factor: ×¼ to ×4, or the widest of ×½–×2,
/// ÷1.5–×1.5 and ÷1.1–×1.1 whose both ends are valid values of `path` in the file (a preset's
/// gain may have a range of its own, such as CACC's C1 in (0, 1)). `None` where none is.
fn by_factor(o: &Overrides, path: &str, v: f64) -> Option<(f64, f64)> {
    for f in [4.0, 2.0, 1.5, 1.1] {
        let (lo, hi) = if v > 0.0 {
            (v / f, v * f)
        } else {
            (v * f, v / f)
        };
        if o.apply_document(&[(path, lo)], &[]).is_ok()
            && o.apply_document(&[(path, hi)], &[]).is_ok()
        {
            return Some((lo, hi));
        }
    }
    None
}

/// A look-ahead file's presets' own parameters (`platoon analyze`'s `parameters` of each
/// table's first follower, Plexe's defaults where the file gives none), each free within a
/// factor of 4 where the preset allows it ([`by_factor`]); the spacing policy (`h`, `d`) is
/// kept, as the paper's headway is.
fn preset_parameters(o: &Overrides, la: &platoon_scenario::LookAheadScenario) -> Vec<Parameter> {
    let none = platoon_mss::StationaryBudget {
        vehicles: 0,
        seconds: f64::INFINITY,
    };
    let rep = platoon_experiment::lookahead::report(la, &none);
    let mut out = vec![];
    let mut seen = std::collections::BTreeSet::new();
    for (f, v) in la.followers.iter().zip(&rep.vehicles) {
        if !seen.insert(f.entry) {
            continue;
        }
        for (name, value) in &v.parameters {
            if matches!(*name, "h" | "d") || *value == 0.0 {
                continue;
            }
            let path = format!("vehicles.{}.controller.{name}", f.entry + 1);
            if let Some((lo, hi)) = by_factor(o, &path, *value) {
                out.push(Parameter {
                    path,
                    lo,
                    hi,
                    initial: *value,
                });
            }
        }
    }
    out
}

/// How the loss tolerance is defined for the file's channel ([`Losses`]).
fn losses(o: &Overrides, groups: usize) -> Losses {
    let model = o.word("channels.model").unwrap_or("independent");
    match model {
        "independent" | "common-shock" => {
            // Every link's `p`: one per table, or (look-ahead presets) one per link of it.
            let mut paths = vec![];
            for k in 1..=groups {
                let at = format!("vehicles.{k}.p");
                match o.entries(&at) {
                    Some(n) => paths.extend((1..=n).map(|j| format!("{at}.{j}"))),
                    None if o.number(&at).is_some() => paths.push(at),
                    None => {}
                }
            }
            if paths.is_empty() {
                Losses::Unsupported("no link of the platoon is lossy (no `p`): its loss tolerance is not defined".into())
            } else {
                Losses::Bernoulli { paths }
            }
        }
        "gilbert-elliott" => {
            let num = |k: &str| o.number(&format!("channels.{k}"));
            match (num("p_bad_to_good"), num("loss_good"), num("loss_bad")) {
                (Some(b), Some(loss_good), Some(loss_bad)) => Losses::GilbertElliott {
                    b,
                    loss_good,
                    loss_bad,
                    entries: o.entries("channels.p_good_to_bad"),
                    // A `p` given with the chain must agree with it: every one is set, a list
                    // (look-ahead presets) entry by entry.
                    with_p: (1..=o.entries("vehicles").unwrap_or(0))
                        .flat_map(|k| {
                            let at = format!("vehicles.{k}.p");
                            match o.entries(&at) {
                                Some(n) => (1..=n).map(|j| format!("{at}.{j}")).collect(),
                                None if o.number(&at).is_some() => vec![at],
                                None => vec![],
                            }
                        })
                        .collect(),
                },
                _ => Losses::Unsupported("the loss tolerance at the file's burstiness needs one p_bad_to_good, loss_good and loss_bad for every link (lists per link are not varied)".into()),
            }
        }
        "covariance" => Losses::Unsupported("a dense P_Theta fixes the arrival rates with their covariances, so one rate cannot be varied alone".into()),
        "markov" => Losses::Unsupported("a general Markov chain has no one loss-rate parameter at a fixed burstiness; write it as gilbert-elliott, or design for the margin".into()),
        other => Losses::Unsupported(format!("the \"{other}\" channel has no loss rate to vary")),
    }
}
