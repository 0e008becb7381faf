//! `simulate`: the Monte-Carlo check of the prediction, as `platoon simulate` runs it.

use crate::{long_table, PyScenario};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A Monte-Carlo check of the prediction (`platoon simulate`): the statistics as numpy arrays
/// (steps × followers; NaN where fewer than two runs have data), `summary` (the keys of
/// `summary.json`), and the kept runs' trajectories (the columns of `trajectories.csv`).
#[pyclass(module = "platoon", frozen)]
pub struct Simulation {
    #[pyo3(get)]
    predicted_mean: Py<PyArray2<f64>>,
    #[pyo3(get)]
    predicted_variance: Py<PyArray2<f64>>,
    #[pyo3(get)]
    simulated_mean: Py<PyArray2<f64>>,
    #[pyo3(get)]
    simulated_variance: Py<PyArray2<f64>>,
    /// The 99% intervals of the simulated mean and variance.
    #[pyo3(get)]
    mean_lo: Py<PyArray2<f64>>,
    #[pyo3(get)]
    mean_hi: Py<PyArray2<f64>>,
    #[pyo3(get)]
    variance_lo: Py<PyArray2<f64>>,
    #[pyo3(get)]
    variance_hi: Py<PyArray2<f64>>,
    /// `run, step, vehicle, position, zeta, theta, command`: one array each, sorted as the CSV.
    #[pyo3(get)]
    trajectories: Py<PyDict>,
    summary_json: String,
    /// The calibrated test's conclusion: "prediction confirmed", "prediction rejected at …",
    /// or "inconclusive: …".
    #[pyo3(get)]
    conclusion: String,
}

#[pymethods]
impl Simulation {
    /// The `summary.json` object.
    #[getter]
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        py.import("json")?
            .call_method1("loads", (self.summary_json.as_str(),))
    }

    /// A long table with the columns of `stats.csv`. Needs pandas.
    fn to_pandas<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        long_table(
            py,
            &[
                ("predicted_mean", &self.predicted_mean),
                ("predicted_variance", &self.predicted_variance),
                ("simulated_mean", &self.simulated_mean),
                ("simulated_variance", &self.simulated_variance),
                ("mean_lo", &self.mean_lo),
                ("mean_hi", &self.mean_hi),
                ("variance_lo", &self.variance_lo),
                ("variance_hi", &self.variance_hi),
            ],
        )
    }
}

/// `runs` runs of the exact linear model beside the prediction, and the calibrated test
/// (`platoon simulate`): the same seed (the scenario's, or `seed`) gives the same numbers as
/// the CLI, bit for bit. `keep` runs keep their trajectories; `alpha` is the test's
/// family-wise false-rejection rate; `progress`: a bar over the runs for a long call, when tqdm
/// is installed.
#[pyfunction]
#[pyo3(signature = (scenario, runs, seed = None, keep = 0, alpha = 0.05, progress = true))]
pub fn simulate(
    py: Python<'_>,
    scenario: &PyScenario,
    runs: usize,
    seed: Option<u64>,
    keep: usize,
    alpha: f64,
    progress: bool,
) -> PyResult<Simulation> {
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(PyValueError::new_err(format!(
            "alpha = {alpha}: expected a false-rejection rate strictly between 0 and 1, e.g. 0.05"
        )));
    }
    let keep = keep.min(runs);
    let bad = |e: &dyn std::fmt::Display| PyValueError::new_err(e.to_string());
    let (cols, rows, trajectories, summary_json, conclusion) =
        match scenario.lookahead_drawn("simulate")? {
            // Look-ahead presets: the runs of their loops beside Lemma 2, as `platoon simulate`.
            Some(la) => {
                let s = la.with_seed(seed);
                let prefix = platoon_experiment::lookahead::check_runs(&s, runs, keep)
                    .map_err(|e| bad(&e))?;
                crate::progress::run(py, progress, runs as u64, "run", move |done| {
                    let o = platoon_experiment::lookahead::simulate_and_compare(
                        &s,
                        prefix,
                        runs,
                        keep,
                        alpha,
                        &|n| done.set(n as u64),
                    );
                    gathered(&o.cmp, &o.sim, &o.summary(&s))
                })?
            }
            None => {
                let s = scenario.drawn("simulate")?.with_seed(seed);
                platoon_experiment::check_runs(&s, runs).map_err(|e| bad(&e))?;
                platoon_experiment::check_memory(&s, runs, keep, false).map_err(|e| bad(&e))?;
                crate::progress::run(py, progress, runs as u64, "run", move |done| {
                    let o = platoon_experiment::simulate_and_compare(&s, runs, keep, alpha, &|n| {
                        done.set(n as u64)
                    });
                    gathered(
                        &o.cmp,
                        &o.sim,
                        &platoon_experiment::Summary::of(&s, &o, vec![]),
                    )
                })?
            }
        }
        .map_err(|e| bad(&e))?;
    let [pm, pv, sm, sv, ml, mh, vl, vh] = cols;
    let arr = |v: Vec<f64>| -> PyResult<Py<PyArray2<f64>>> {
        Ok(Array2::from_shape_vec(rows, v)
            .map_err(|e| PyValueError::new_err(e.to_string()))?
            .into_pyarray(py)
            .unbind())
    };
    let d = PyDict::new(py);
    type Row = platoon_sim::TrajectoryRow;
    let ints = |f: fn(&Row) -> u64| trajectories.iter().map(f).collect::<Vec<u64>>();
    let floats = |f: fn(&Row) -> f64| trajectories.iter().map(f).collect::<Vec<f64>>();
    d.set_item("run", ints(|r| r.run).into_pyarray(py))?;
    d.set_item("step", ints(|r| r.step as u64).into_pyarray(py))?;
    d.set_item("vehicle", ints(|r| r.vehicle as u64).into_pyarray(py))?;
    d.set_item("position", floats(|r| r.position).into_pyarray(py))?;
    d.set_item("zeta", floats(|r| r.zeta).into_pyarray(py))?;
    d.set_item("theta", floats(|r| r.theta).into_pyarray(py))?;
    d.set_item("command", floats(|r| r.command).into_pyarray(py))?;
    Ok(Simulation {
        predicted_mean: arr(pm)?,
        predicted_variance: arr(pv)?,
        simulated_mean: arr(sm)?,
        simulated_variance: arr(sv)?,
        mean_lo: arr(ml)?,
        mean_hi: arr(mh)?,
        variance_lo: arr(vl)?,
        variance_hi: arr(vh)?,
        trajectories: d.unbind(),
        summary_json,
        conclusion,
    })
}

/// What [`simulate`] returns, from the comparison, the runs and the summary: the eight columns
/// (step-major), their shape, the kept rows sorted as the CSV, `summary.json` and the
/// conclusion.
#[allow(clippy::type_complexity)]
fn gathered(
    c: &platoon_sim::compare::Comparison,
    sim: &platoon_sim::SimResult,
    summary: &platoon_experiment::Summary,
) -> Result<
    (
        [Vec<f64>; 8],
        (usize, usize),
        Vec<platoon_sim::TrajectoryRow>,
        String,
        String,
    ),
    serde_json::Error,
> {
    let mut cols: [Vec<f64>; 8] = Default::default();
    for k in 0..c.steps {
        for i in 0..c.vehicles {
            let p = c.at(k, i);
            let data = |x: f64| if p.has_data { x } else { f64::NAN };
            let row = [
                p.predicted_mean,
                p.predicted_variance,
                data(p.simulated_mean),
                data(p.simulated_variance),
                data(p.mean_ci.lo),
                data(p.mean_ci.hi),
                data(p.variance_ci.lo),
                data(p.variance_ci.hi),
            ];
            for (col, x) in cols.iter_mut().zip(row) {
                col.push(x);
            }
        }
    }
    let mut t = sim.trajectories.clone();
    t.sort_by_key(|r| (r.run, r.step, r.vehicle));
    serde_json::to_string(summary).map(|j| {
        (
            cols,
            (c.steps, c.vehicles),
            t,
            j,
            summary.conclusion.to_string(),
        )
    })
}
