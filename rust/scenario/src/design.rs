//! The optional `[design]` table: what `platoon design` searches over, for what, and how hard
//! (docs/design.md). Checked here as far as the table alone allows: the names of the
//! objectives, constraints and strategies, and the bounds' shape. Whether each path names a
//! number of the file, and whether a bound is a valid value there, needs the file with the
//! value put in: `platoon-design` checks that with [`crate::Overrides`], naming
//! `design.parameters."PATH"`.

use crate::error::{ScenarioError, Source};
use serde::Deserialize;
use toml::Spanned;

/// `[design]` as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDesign {
    pub objective: Option<Spanned<String>>,
    pub front: Option<Spanned<Vec<String>>>,
    pub constraints: Option<Spanned<Vec<String>>>,
    pub strategies: Option<Spanned<Vec<String>>>,
    pub parameters: Option<Spanned<toml::Table>>,
    pub seed: Option<Spanned<i64>>,
    pub starts: Option<Spanned<i64>>,
    pub evaluations: Option<Spanned<i64>>,
}

/// What the design optimises: each a figure of the exact analysis, with its direction.
pub const OBJECTIVES: [&str; 8] = [
    "loss-tolerance",
    "variance-margin",
    "mean-margin",
    "peak-variance",
    "stationary-variance",
    "ideal-hinf",
    "mean-hinf",
    "gamma",
];

/// The constraints a design may have to meet besides mean-square stability (always required).
pub const CONSTRAINTS: [&str; 3] = [
    "ideal-string-stable",
    "mean-string-stable",
    "variance-string-stable",
];

/// `[design]`, checked: `None` fields take the defaults of `platoon-design`, drawn from the
/// file's own values.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DesignTable {
    pub objective: Option<String>,
    pub front: Option<[String; 2]>,
    pub constraints: Vec<String>,
    /// The compensation strategies to choose among: the paper's names
    /// ([`PAPER_STRATEGIES`]), or for look-ahead presets the compensation of their links
    /// ([`LINK_COMPENSATIONS`]).
    pub strategies: Option<Vec<&'static str>>,
    /// `(path, lo, hi)`, in the file's order.
    pub parameters: Option<Vec<(String, f64, f64)>>,
    pub seed: Option<u64>,
    pub starts: Option<usize>,
    pub evaluations: Option<usize>,
}

/// The paper's compensation strategies, by name (`strategy = ...`).
pub const PAPER_STRATEGIES: [&str; 5] = [
    "extrapolate-measurement",
    "zero-error",
    "hold-error-and-control",
    "zero-measurement",
    "hold-measurement",
];

/// A look-ahead link's compensations (`compensation = ...` of the linear preset).
pub const LINK_COMPENSATIONS: [&str; 3] = ["hold", "extrapolate", "zero"];

/// `strategies` names one of `allowed` each ([`PAPER_STRATEGIES`] or
/// [`LINK_COMPENSATIONS`], by the file's kind).
pub(crate) fn validate_design(
    src: &Source,
    raw: Option<&Spanned<RawDesign>>,
    allowed: &'static [&'static str],
) -> Result<Option<DesignTable>, ScenarioError> {
    let Some(raw) = raw else {
        return Ok(None);
    };
    let r = raw.get_ref();
    let list = |allowed: &[&str]| {
        allowed
            .iter()
            .map(|a| format!("\"{a}\""))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let name = |v: &Spanned<String>, field: &str, allowed: &[&str]| {
        if allowed.contains(&v.get_ref().as_str()) {
            Ok(v.get_ref().clone())
        } else {
            Err(src.error(
                Some(v.span()),
                field,
                format!(
                    "no such {}: \"{}\"; expected one of {}",
                    if allowed == CONSTRAINTS {
                        "constraint"
                    } else {
                        "objective"
                    },
                    v.get_ref(),
                    list(allowed)
                ),
            ))
        }
    };
    let listed = |v: &Spanned<Vec<String>>, field: &str, allowed: &[&str]| {
        v.get_ref()
            .iter()
            .map(|s| {
                if allowed.contains(&s.as_str()) {
                    Ok(s.clone())
                } else {
                    Err(src.error(
                        Some(v.span()),
                        field,
                        format!("no such name: \"{s}\"; expected one of {}", list(allowed)),
                    ))
                }
            })
            .collect::<Result<Vec<String>, ScenarioError>>()
    };
    let objective = r
        .objective
        .as_ref()
        .map(|o| name(o, "design.objective", &OBJECTIVES))
        .transpose()?;
    let front = match &r.front {
        None => None,
        Some(f) => {
            let names = listed(f, "design.front", &OBJECTIVES)?;
            match names.as_slice() {
                [a, b] if a != b => Some([a.clone(), b.clone()]),
                _ => {
                    return Err(src.error(
                        Some(f.span()),
                        "design.front",
                        format!("expected two different objectives, got {}", names.len()),
                    ))
                }
            }
        }
    };
    let constraints = match &r.constraints {
        None => vec![],
        Some(c) => listed(c, "design.constraints", &CONSTRAINTS)?,
    };
    let strategies = match &r.strategies {
        None => None,
        Some(s) => {
            let mut out: Vec<&'static str> = vec![];
            for n in s.get_ref() {
                let st = allowed.iter().copied().find(|a| a == n).ok_or_else(|| {
                    src.error(
                        Some(s.span()),
                        "design.strategies",
                        format!(
                            "unknown strategy \"{n}\"; expected some of {}",
                            list(allowed)
                        ),
                    )
                })?;
                if !out.contains(&st) {
                    out.push(st);
                }
            }
            if out.is_empty() {
                return Err(src.error(
                    Some(s.span()),
                    "design.strategies",
                    "an empty list leaves nothing to choose: give at least one strategy, or drop the key to keep the file's",
                ));
            }
            Some(out)
        }
    };
    let parameters = match &r.parameters {
        None => None,
        Some(t) => {
            let mut out = vec![];
            for (path, bounds) in t.get_ref() {
                let field = format!("design.parameters.\"{path}\"");
                let bad = |m: String| src.error(Some(t.span()), field.clone(), m);
                let pair: Option<Vec<f64>> = bounds.as_array().and_then(|a| {
                    a.iter()
                        .map(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)))
                        .collect()
                });
                match pair.as_deref() {
                    Some(&[lo, hi]) if lo.is_finite() && hi.is_finite() && lo < hi => {
                        out.push((path.clone(), lo, hi))
                    }
                    Some(&[lo, hi]) if lo.is_finite() && hi.is_finite() => {
                        return Err(bad(format!(
                            "expected [lo, hi] with lo < hi, got [{lo}, {hi}]"
                        )))
                    }
                    _ => {
                        return Err(bad(format!(
                            "expected the bounds [lo, hi], two finite numbers, got {bounds}"
                        )))
                    }
                }
            }
            Some(out)
        }
    };
    let count =
        |v: &Option<Spanned<i64>>, field: &str, min: i64| -> Result<Option<i64>, ScenarioError> {
            match v {
                None => Ok(None),
                Some(n) if *n.get_ref() >= min => Ok(Some(*n.get_ref())),
                Some(n) => Err(src.error(
                    Some(n.span()),
                    field,
                    format!("expected a whole number >= {min}, got {}", n.get_ref()),
                )),
            }
        };
    Ok(Some(DesignTable {
        objective,
        front,
        constraints,
        strategies,
        parameters,
        seed: count(&r.seed, "design.seed", 0)?.map(|s| s as u64),
        starts: count(&r.starts, "design.starts", 1)?.map(|s| s as usize),
        evaluations: count(&r.evaluations, "design.evaluations", 1)?.map(|s| s as usize),
    }))
}
