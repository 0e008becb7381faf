//! A sweep: the MSS verdict over a grid of scenario parameters, as in the paper's MSS-region
//! figure (`plot:surf_plots`). Each `--set PATH=LO:HI:N` is one [`Axis`]; every grid point is
//! the scenario file with those values put in ([`Overrides`]), validated as a whole file, and
//! analysed (Theorems 1 and 2, or the Markov conditions). Points are analysed in parallel; the
//! result does not depend on the thread count. Values only: the binary writes the files and
//! runs the ensembles at each point.

use platoon_mss::conditions::Decision;
use platoon_mss::StationaryBudget;
use platoon_scenario::{LookAheadScenario, OverrideError, Overrides, Scenario};
use rayon::prelude::*;
use serde::Serialize;

/// Bad input to a sweep, said with the `--set` or the grid point.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct SweepError(pub String);

/// Grid points at most, so that a typo in `N` does not run for hours.
const MAX_POINTS: usize = 4_000_000;

/// One `--set` axis.
#[derive(Debug, Clone, Serialize)]
pub struct Axis {
    pub path: String,
    pub values: Vec<f64>,
}

/// Parses `PATH=LO:HI:N` (or `PATH=V` for a single value).
pub fn parse_axis(spec: &str) -> Result<Axis, SweepError> {
    let bad = |why: &str| {
        SweepError(format!(
            "--set {spec:?}: {why}; expected PATH=LO:HI:N, e.g. vehicles.1.p=0.5:1.0:51"
        ))
    };
    let (path, range) = spec.split_once('=').ok_or_else(|| bad("no '='"))?;
    let path = path.trim();
    if path.is_empty() || path.split('.').any(str::is_empty) {
        return Err(bad("empty field name in the path"));
    }
    let parts: Vec<&str> = range.split(':').map(str::trim).collect();
    let num = |s: &str, what: &str| -> Result<f64, SweepError> {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(&format!("{what} {s:?} is not a finite number")))
    };
    let values = match parts.as_slice() {
        [v] => vec![num(v, "value")?],
        [lo, hi, n] => {
            let (lo, hi) = (num(lo, "LO")?, num(hi, "HI")?);
            let n: usize = n
                .parse()
                .ok()
                .filter(|&n| n >= 1)
                .ok_or_else(|| bad(&format!("N {n:?} is not an integer >= 1")))?;
            if n == 1 {
                vec![lo]
            } else {
                (0..n)
                    .map(|j| lo + (hi - lo) * j as f64 / (n - 1) as f64)
                    .collect()
            }
        }
        _ => return Err(bad("the range has the wrong number of parts")),
    };
    Ok(Axis {
        path: path.to_string(),
        values,
    })
}

/// The grid: the axes, checked against the scenario file; point `j` has the first axis
/// varying slowest.
#[derive(Debug, Clone)]
pub struct Grid {
    pub axes: Vec<Axis>,
    /// The number of points.
    pub total: usize,
}

impl Grid {
    /// The grid of `sets` (`PATH=LO:HI:N` each) over `base`: each path checked once, with its
    /// first value, for a clear error before the grid runs.
    pub fn new(base: &Overrides, sets: &[String]) -> Result<Self, SweepError> {
        if sets.is_empty() {
            return Err(SweepError("give at least one --set PATH=LO:HI:N".into()));
        }
        let axes: Vec<Axis> = sets
            .iter()
            .map(|s| parse_axis(s))
            .collect::<Result<_, _>>()?;
        Self::from_axes(base, axes)
    }

    /// The grid of axes given as values (the Python API's `sweep`), checked as [`Grid::new`]
    /// checks them.
    pub fn from_axes(base: &Overrides, axes: Vec<Axis>) -> Result<Self, SweepError> {
        if axes.is_empty() || axes.iter().any(|a| a.values.is_empty()) {
            return Err(SweepError(
                "give at least one axis with at least one value".into(),
            ));
        }
        if let Some(a) = axes
            .iter()
            .find(|a| a.values.iter().any(|v| !v.is_finite()))
        {
            return Err(SweepError(format!(
                "{}: every value must be a finite number",
                a.path
            )));
        }
        for (j, a) in axes.iter().enumerate() {
            if axes[..j].iter().any(|b| b.path == a.path) {
                return Err(SweepError(format!(
                    "--set {}: the same field twice",
                    a.path
                )));
            }
            base.check(&a.path, a.values[0])
                .map_err(|e| SweepError(format!("--set {e}")))?;
        }
        let total = axes
            .iter()
            .try_fold(1usize, |n, a| n.checked_mul(a.values.len()))
            .filter(|&n| n <= MAX_POINTS)
            .ok_or_else(|| SweepError(format!("the grid has more than {MAX_POINTS} points")))?;
        Ok(Self { axes, total })
    }

    /// The values at point `j`, one per axis.
    pub fn coords(&self, mut j: usize) -> Vec<f64> {
        let mut v = vec![0.0; self.axes.len()];
        for (d, a) in self.axes.iter().enumerate().rev() {
            v[d] = a.values[j % a.values.len()];
            j /= a.values.len();
        }
        v
    }

    /// `PATH = value, ...` at `values`, for messages.
    pub fn describe(&self, values: &[f64]) -> String {
        let at: Vec<String> = self
            .axes
            .iter()
            .zip(values)
            .map(|(a, v)| format!("{} = {v}", a.path))
            .collect();
        at.join(", ")
    }

    /// Every point's scenario and verdict, in point order; `progress` is called once per
    /// point, from any thread. A point whose scenario is not valid is an error naming the
    /// field and the point, or with `skip_invalid` a point marked invalid, with no scenario.
    pub fn analyze(
        &self,
        base: &Overrides,
        skip_invalid: bool,
        progress: &(dyn Fn() + Sync),
    ) -> Result<Vec<(Option<Scenario>, Point)>, SweepError> {
        self.each(
            base,
            skip_invalid,
            progress,
            &|base, sets| base.apply(sets),
            &|values, s| {
                let platoon = s.platoon();
                let an = platoon_mss::analyze(&platoon);
                let st = platoon_mss::string_stability(&platoon);
                Point {
                    values,
                    rho_mean: an.rho_mean,
                    rho_variance: an.rho_variance,
                    mean: word(an.mean),
                    variance: word(an.variance),
                    mss: word(an.mss),
                    ideal_hinf: largest(st.vehicles.iter().map(|v| v.ideal)),
                    mean_hinf: largest(st.vehicles.iter().map(|v| v.mean)),
                    second_moment_gain: largest(st.vehicles.iter().map(|v| v.second_moment)),
                    string_stable: string_word(&st),
                    string_reason: string_reason(&st),
                    invalid: None,
                    ensemble: None,
                }
            },
        )
    }

    /// [`Self::analyze`] for a look-ahead file (Plexe's presets): the verdict of
    /// [`crate::lookahead::report`] at every point. The string columns are string stability
    /// with a leader input (docs/lookahead.md): the largest gain from the leader's
    /// acceleration to a follower's, with perfect links, of the mean and in mean square.
    pub fn analyze_lookahead(
        &self,
        base: &Overrides,
        skip_invalid: bool,
        progress: &(dyn Fn() + Sync),
    ) -> Result<Vec<(Option<LookAheadScenario>, Point)>, SweepError> {
        let none = StationaryBudget {
            vehicles: 0,
            seconds: f64::INFINITY,
        };
        self.each(
            base,
            skip_invalid,
            progress,
            &|base, sets| base.apply_lookahead(sets),
            &|values, s| {
                let r = crate::lookahead::report(s, &none);
                let w = |x: Option<bool>| match x {
                    Some(true) => "holds",
                    Some(false) => "fails",
                    None => "undetermined",
                };
                let ss = &r.string_stability;
                let gains = &ss.figures.vehicles;
                Point {
                    values,
                    rho_mean: r.rho_mean,
                    rho_variance: r.rho_second_moment,
                    mean: w(r.mean_converges),
                    variance: w(r.variance_converges),
                    mss: w(r.mss),
                    ideal_hinf: largest(gains.iter().map(|v| v.ideal)),
                    mean_hinf: largest(gains.iter().map(|v| v.mean)),
                    second_moment_gain: largest(gains.iter().map(|v| v.second_moment)),
                    string_stable: w(ss.string_stable),
                    string_reason: ss
                        .ideal_reason
                        .clone()
                        .or_else(|| ss.mean_reason.clone())
                        .or_else(|| ss.variance_reason.clone()),
                    invalid: None,
                    ensemble: None,
                }
            },
        )
    }

    /// Every point's scenario, from `apply`, and its verdict, from `point`.
    fn each<T: Send>(
        &self,
        base: &Overrides,
        skip_invalid: bool,
        progress: &(dyn Fn() + Sync),
        apply: &(dyn Fn(&Overrides, &[(&str, f64)]) -> Result<T, OverrideError> + Sync),
        point: &(dyn Fn(Vec<f64>, &T) -> Point + Sync),
    ) -> Result<Vec<(Option<T>, Point)>, SweepError> {
        let results: Vec<Result<(Option<T>, Point), String>> = (0..self.total)
            .into_par_iter()
            .map(|j| {
                let values = self.coords(j);
                let sets: Vec<(&str, f64)> = self
                    .axes
                    .iter()
                    .zip(&values)
                    .map(|(a, v)| (a.path.as_str(), *v))
                    .collect();
                // Lines of the edited copy mean nothing to the user: the field and the message.
                let s = match apply(base, &sets) {
                    Ok(s) => s,
                    Err(OverrideError::Path { path, message }) => {
                        return Err(format!("{path}: {message}"))
                    }
                    Err(OverrideError::Invalid(e)) => {
                        let why = format!("field `{}`: {}", e.field, e.message);
                        if !skip_invalid {
                            return Err(format!("{}: {why}", e.file));
                        }
                        progress();
                        return Ok((None, Point::invalid(values, why)));
                    }
                };
                let p = point(values, &s);
                progress();
                Ok((Some(s), p))
            })
            .collect();
        results
            .into_iter()
            .enumerate()
            .map(|(j, r)| {
                r.map_err(|e| {
                    SweepError(format!(
                        "at grid point {}: {e}",
                        self.describe(&self.coords(j))
                    ))
                })
            })
            .collect()
    }
}

/// What an ensemble at one grid point concluded (from its `Summary`).
#[derive(Debug, Clone, Serialize)]
pub struct Checked {
    pub folder: String,
    pub mean_coverage: f64,
    pub variance_coverage: f64,
    pub conclusion: String,
}

/// The verdict at one grid point.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    pub values: Vec<f64>,
    /// `ρ(A)`, Theorem 1's mean condition.
    pub rho_mean: Option<f64>,
    /// `ρ(A ⊗ A + Δ)`, the second-moment condition.
    pub rho_variance: Option<f64>,
    pub mean: &'static str,
    pub variance: &'static str,
    pub mss: &'static str,
    /// The largest `‖T_i‖∞` along the string with perfect links, and of the mean dynamics
    /// under the losses (`platoon_mss::string`); empty where a loop is unstable.
    pub ideal_hinf: Option<f64>,
    pub mean_hinf: Option<f64>,
    /// The largest mean-square ℓ2 gain `γ_i` (`platoon_mss::string::second_moment_gain`);
    /// empty where a loop is not mean-square stable or the links are correlated or bursty.
    pub second_moment_gain: Option<f64>,
    /// `"holds"` when every verdict that applies holds (the ideal loop's; the mean's where it
    /// is a scalar cascade; the variance's where the gains bound the string:
    /// `platoon_mss::StringStability::verdict`), `"fails"` when one fails, `"undetermined"`
    /// otherwise.
    pub string_stable: &'static str,
    /// Where a figure is infinite, why ("the variance diverges at vehicle 1").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub string_reason: Option<String>,
    /// With `--skip-invalid`: why the scenario at this point is not valid (then the decisions
    /// are `"invalid"` and the radii empty).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub invalid: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ensemble: Option<Checked>,
}

/// The largest norm: infinite when any vehicle's is ([`platoon_mss::string::Missing::is_infinite`]:
/// an unstable loop, a diverging moment; `sweep.csv` writes `inf`, `sweep.json` `null` beside
/// `string_reason`), `None` when one is not computed for the links.
fn largest(it: impl Iterator<Item = platoon_mss::string::Figure>) -> Option<f64> {
    let mut worst = 0.0f64;
    for p in it {
        match p {
            Ok(p) => worst = worst.max(p.value),
            Err(m) if m.is_infinite() => return Some(f64::INFINITY),
            Err(_) => return None,
        }
    }
    Some(worst)
}

/// Why a string-stability figure of the point is infinite, in words (the first that is:
/// the ideal loop, the mean, the variance).
fn string_reason(st: &platoon_mss::StringStability) -> Option<String> {
    [&st.ideal_reason, &st.mean_reason, &st.variance_reason]
        .into_iter()
        .find_map(|r| r.clone())
}

fn string_word(st: &platoon_mss::StringStability) -> &'static str {
    match st.verdict() {
        Some(false) => "fails",
        Some(true) => "holds",
        None => "undetermined",
    }
}

fn word(d: Decision) -> &'static str {
    match d {
        Decision::Holds => "holds",
        Decision::Fails => "fails",
        Decision::Undetermined => "undetermined",
    }
}

impl Point {
    fn invalid(values: Vec<f64>, why: String) -> Self {
        Self {
            values,
            rho_mean: None,
            rho_variance: None,
            mean: "invalid",
            variance: "invalid",
            mss: "invalid",
            ideal_hinf: None,
            mean_hinf: None,
            second_moment_gain: None,
            string_stable: "invalid",
            string_reason: None,
            invalid: Some(why),
            ensemble: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_parse_and_say_what_is_wrong() {
        let a = parse_axis("vehicles.1.p=0.5:1.0:3").unwrap();
        assert_eq!(a.path, "vehicles.1.p");
        assert_eq!(a.values, vec![0.5, 0.75, 1.0]);
        assert_eq!(parse_axis("channels.shock=0.2").unwrap().values, vec![0.2]);
        for (spec, why) in [
            ("vehicles.1.p", "no '='"),
            ("vehicles..p=1", "empty field name"),
            ("p=a:1:2", "LO \"a\" is not a finite number"),
            ("p=0:1:0", "N \"0\" is not an integer >= 1"),
            ("p=0:1", "wrong number of parts"),
        ] {
            let e = parse_axis(spec).unwrap_err().to_string();
            assert!(e.contains(why), "{spec}: {e}");
            assert!(e.starts_with(&format!("--set {spec:?}")), "{e}");
        }
    }

    #[test]
    fn the_first_axis_varies_slowest() {
        let g = Grid {
            axes: vec![
                parse_axis("a=0:1:2").unwrap(),
                parse_axis("b=0:2:3").unwrap(),
            ],
            total: 6,
        };
        let all: Vec<Vec<f64>> = (0..6).map(|j| g.coords(j)).collect();
        assert_eq!(
            all,
            vec![
                vec![0.0, 0.0],
                vec![0.0, 1.0],
                vec![0.0, 2.0],
                vec![1.0, 0.0],
                vec![1.0, 1.0],
                vec![1.0, 2.0]
            ]
        );
        assert_eq!(g.describe(&all[4]), "a = 1, b = 1");
    }
}
