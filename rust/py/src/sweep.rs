//! `sweep`: the verdict over a grid of scenario fields, as `platoon sweep` computes it.

use crate::{scenario_error, PyScenario};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{IntoPyDict, PyDict};

/// The verdict over a grid of scenario fields (`platoon sweep`): per grid point (arrays shaped
/// by the axes, the first varying slowest) the radii, the decisions and the string-stability
/// figures of `sweep.csv`; with `runs`, the simulated check at every point too, as
/// `platoon sweep --runs`.
#[pyclass(module = "platoon", frozen)]
pub struct Sweep {
    /// `[(path, values)]`, one per axis.
    #[pyo3(get)]
    axes: Vec<(String, Vec<f64>)>,
    /// `rho_mean`, `rho_variance`, `ideal_hinf`, `mean_hinf`, `second_moment_gain` (`inf`
    /// where a loop is unstable or a moment diverges, NaN where not computed for the links),
    /// `mean`, `variance`, `mss`, `string_stable` ("holds", "fails", "undetermined"), and
    /// `string_reason` (why a figure is infinite, in words; "" where none is): numpy arrays
    /// shaped by the axes. With `runs`, also `mean_coverage`,
    /// `variance_coverage` and `conclusion` (the calibrated test's, as in `summary.json`).
    #[pyo3(get)]
    columns: Py<PyDict>,
    /// Whether the columns hold the simulated check.
    simulated: bool,
}

#[pymethods]
impl Sweep {
    fn __getitem__<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        self.columns
            .bind(py)
            .get_item(key)?
            .ok_or_else(|| pyo3::exceptions::PyKeyError::new_err(key.to_string()))
    }

    /// A long table with the columns of `sweep.csv`: one per axis, then the figures. Needs
    /// pandas.
    fn to_pandas<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let np = py.import("numpy")?;
        let pd = py.import("pandas")?;
        let d = PyDict::new(py);
        let values: Vec<Bound<'py, PyAny>> = self
            .axes
            .iter()
            .map(|(_, v)| np.call_method1("asarray", (v.clone(),)))
            .collect::<PyResult<_>>()?;
        let mesh = np.getattr("meshgrid")?.call(
            pyo3::types::PyTuple::new(py, values)?,
            Some(&[("indexing", "ij")].into_py_dict(py)?),
        )?;
        for ((path, _), m) in self.axes.iter().zip(mesh.try_iter()?) {
            d.set_item(path, m?.call_method1("reshape", (-1,))?)?;
        }
        let checked = if self.simulated { &CHECKED[..] } else { &[] };
        for name in COLUMNS.iter().chain(checked) {
            d.set_item(
                name,
                self.columns
                    .bind(py)
                    .get_item(name)?
                    .unwrap()
                    .call_method1("reshape", (-1,))?,
            )?;
        }
        pd.call_method1("DataFrame", (d,))
    }
}

/// The columns of `sweep.csv --runs`'s check (its `runs_folder` aside: nothing is written).
const CHECKED: [&str; 3] = ["mean_coverage", "variance_coverage", "conclusion"];

const COLUMNS: [&str; 10] = [
    "rho_mean",
    "rho_variance",
    "mean",
    "variance",
    "mss",
    "ideal_hinf",
    "mean_hinf",
    "second_moment_gain",
    "string_stable",
    "string_reason",
];

/// The verdict at every point of a grid (`platoon sweep`): `axes` maps `--set` paths to
/// their values, e.g. `{"vehicles.1.p": numpy.linspace(0.01, 1, 101)}`. `runs`: also run the
/// linear model that many times at every point and apply the calibrated test at level
/// `alpha` (`platoon sweep --runs`; each point with its scenario's seed, so the same numbers
/// as the CLI). `progress`: a bar over the grid's points (and their runs) for a long call,
/// when tqdm is installed.
#[pyfunction]
#[pyo3(signature = (scenario, axes, runs = None, alpha = 0.05, progress = true))]
pub fn sweep(
    py: Python<'_>,
    scenario: &PyScenario,
    axes: &Bound<'_, PyDict>,
    runs: Option<usize>,
    alpha: f64,
    progress: bool,
) -> PyResult<Sweep> {
    use platoon_experiment::sweep::{Axis, Grid};
    let mut list = Vec::new();
    for (k, v) in axes.iter() {
        let path: String = k.extract()?;
        let values: Vec<f64> = v
            .call_method0("tolist")
            .unwrap_or(v.clone())
            .extract()
            .map_err(|_| {
                scenario_error(format!("{path}: the values must be a sequence of numbers"))
            })?;
        list.push(Axis {
            path: path.replace("__", "."),
            values,
        });
    }
    let base = match scenario.lookahead_drawn("sweep")? {
        Some(la) => platoon_scenario::overrides::Overrides::of_source(&la.source, &la.path),
        None => platoon_scenario::overrides::Overrides::of(scenario.drawn("sweep")?),
    }
    .map_err(scenario_error)?;
    let grid = Grid::from_axes(&base, list).map_err(|e| scenario_error(e.0))?;
    let total = grid.total as u64;
    let lookahead = scenario.lookahead().is_some();
    let (points, scenarios) = crate::progress::run(py, progress, total, "point", |done| {
        if lookahead {
            grid.analyze_lookahead(&base, false, &|| done.tick())
                .map(|p| {
                    let (s, p): (Vec<_>, Vec<_>) = p.into_iter().unzip();
                    (p, Points::LookAhead(s))
                })
        } else {
            grid.analyze(&base, false, &|| done.tick()).map(|p| {
                let (s, p): (Vec<_>, Vec<_>) = p.into_iter().unzip();
                (p, Points::Paper(s))
            })
        }
    })?
    .map_err(|e| scenario_error(e.0))?;
    let checks = match runs {
        Some(runs) => Some(check_every_point(
            py, &grid, &points, &scenarios, runs, alpha, progress,
        )?),
        None => None,
    };
    let shape: Vec<usize> = grid.axes.iter().map(|a| a.values.len()).collect();
    let np = py.import("numpy")?;
    let columns = PyDict::new(py);
    let num = |f: fn(&platoon_experiment::sweep::Point) -> Option<f64>| -> Vec<f64> {
        points.iter().map(|p| f(p).unwrap_or(f64::NAN)).collect()
    };
    let word = |f: fn(&platoon_experiment::sweep::Point) -> &'static str| -> Vec<&'static str> {
        points.iter().map(f).collect()
    };
    let put = |name: &str, a: Bound<'_, PyAny>| -> PyResult<()> {
        columns.set_item(name, a.call_method1("reshape", (shape.clone(),))?)
    };
    put("rho_mean", num(|p| p.rho_mean).into_pyarray(py).into_any())?;
    put(
        "rho_variance",
        num(|p| p.rho_variance).into_pyarray(py).into_any(),
    )?;
    put(
        "ideal_hinf",
        num(|p| p.ideal_hinf).into_pyarray(py).into_any(),
    )?;
    put(
        "mean_hinf",
        num(|p| p.mean_hinf).into_pyarray(py).into_any(),
    )?;
    put(
        "second_moment_gain",
        num(|p| p.second_moment_gain).into_pyarray(py).into_any(),
    )?;
    put("mean", np.call_method1("array", (word(|p| p.mean),))?)?;
    put(
        "variance",
        np.call_method1("array", (word(|p| p.variance),))?,
    )?;
    put("mss", np.call_method1("array", (word(|p| p.mss),))?)?;
    put(
        "string_stable",
        np.call_method1("array", (word(|p| p.string_stable),))?,
    )?;
    let reasons: Vec<&str> = points
        .iter()
        .map(|p| p.string_reason.as_deref().unwrap_or(""))
        .collect();
    put("string_reason", np.call_method1("array", (reasons,))?)?;
    if let Some(c) = &checks {
        let (mean, var, words): (Vec<f64>, Vec<f64>, Vec<String>) = c.iter().fold(
            (vec![], vec![], vec![]),
            |(mut m, mut v, mut w), (a, b, text)| {
                m.push(*a);
                v.push(*b);
                w.push(text.clone());
                (m, v, w)
            },
        );
        put("mean_coverage", mean.into_pyarray(py).into_any())?;
        put("variance_coverage", var.into_pyarray(py).into_any())?;
        put("conclusion", np.call_method1("array", (words,))?)?;
    }
    Ok(Sweep {
        simulated: checks.is_some(),
        axes: grid
            .axes
            .iter()
            .map(|a| (a.path.clone(), a.values.clone()))
            .collect(),
        columns: columns.unbind(),
    })
}

/// `runs` runs of the linear model at every grid point, one point after another (each parallel
/// inside), with the calibrated test at level `alpha`: per point the mean and variance
/// coverage and the conclusion, as `platoon sweep --runs` writes them.
fn check_every_point(
    py: Python<'_>,
    grid: &platoon_experiment::sweep::Grid,
    points: &[platoon_experiment::sweep::Point],
    scenarios: &Points,
    runs: usize,
    alpha: f64,
    progress: bool,
) -> PyResult<Vec<(f64, f64, String)>> {
    use pyo3::exceptions::PyValueError;
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(PyValueError::new_err(format!(
            "alpha = {alpha}: expected a false-rejection rate strictly between 0 and 1, e.g. 0.05"
        )));
    }
    // Every point checked before minutes of running.
    let at = |j: usize, e: &dyn std::fmt::Display| {
        PyValueError::new_err(format!(
            "at grid point {}: {e}",
            grid.describe(&points[j].values)
        ))
    };
    let mut prefixes = Vec::new();
    match scenarios {
        Points::Paper(list) => {
            for (j, s) in list.iter().enumerate() {
                let Some(s) = s else { continue };
                platoon_experiment::check_runs(s, runs)
                    .and_then(|()| platoon_experiment::check_memory(s, runs, 0, false))
                    .map_err(|e| at(j, &e))?;
            }
        }
        Points::LookAhead(list) => {
            for (j, s) in list.iter().enumerate() {
                prefixes.push(match s {
                    Some(s) => Some(
                        platoon_experiment::lookahead::check_runs(s, runs, 0)
                            .map_err(|e| at(j, &e))?,
                    ),
                    None => None,
                });
            }
        }
    }
    let total = (points.len() * runs) as u64;
    let words = |summary: platoon_experiment::Summary| {
        (
            summary.mean_coverage,
            summary.variance_coverage,
            summary.conclusion.to_string(),
        )
    };
    let none = || (f64::NAN, f64::NAN, String::new());
    crate::progress::run(py, progress, total, "run", |done| match scenarios {
        Points::Paper(list) => list
            .iter()
            .enumerate()
            .map(|(j, s)| {
                let Some(s) = s else { return none() };
                let before = (j * runs) as u64;
                let o = platoon_experiment::simulate_and_compare(s, runs, 0, alpha, &|d| {
                    done.set(before + d as u64)
                });
                words(platoon_experiment::Summary::of(s, &o, vec![]))
            })
            .collect(),
        Points::LookAhead(list) => list
            .iter()
            .zip(&prefixes)
            .enumerate()
            .map(|(j, (s, prefix))| {
                let (Some(s), Some(prefix)) = (s, prefix) else {
                    return none();
                };
                let before = (j * runs) as u64;
                let o = platoon_experiment::lookahead::simulate_and_compare(
                    s,
                    *prefix,
                    runs,
                    0,
                    alpha,
                    &|d| done.set(before + d as u64),
                );
                words(o.summary(s))
            })
            .collect(),
    })
}

/// Every grid point's scenario (`None` where invalid), of either kind.
enum Points {
    Paper(Vec<Option<platoon_scenario::Scenario>>),
    LookAhead(Vec<Option<platoon_scenario::LookAheadScenario>>),
}
