//! `analyze` (the `analyze --json` report) and `predict` (Lemma 2's moments as arrays).

use crate::{long_table, PyScenario};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// What `analyze` found: the verdict and the radii as attributes, and `to_dict()`, which is
/// exactly the object `platoon analyze --json` prints.
#[pyclass(module = "platoon", frozen)]
pub struct Analysis {
    json: String,
    #[pyo3(get)]
    verdict: String,
    /// `True`, `False`, or `None` where undetermined at the tolerance.
    #[pyo3(get)]
    mss: Option<bool>,
    #[pyo3(get)]
    rho_mean: Option<f64>,
    #[pyo3(get)]
    rho_variance: Option<f64>,
}

#[pymethods]
impl Analysis {
    /// The `analyze --json` object, as Python dicts and lists.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        py.import("json")?
            .call_method1("loads", (self.json.as_str(),))
    }

    /// The same as JSON text.
    fn to_json(&self) -> String {
        self.json.clone()
    }

    fn __repr__(&self) -> String {
        let num = |x: Option<f64>| x.map_or("None".to_string(), |x| format!("{x:.5}"));
        format!(
            "Analysis(verdict={:?}, rho_mean={}, rho_variance={})",
            self.verdict,
            num(self.rho_mean),
            num(self.rho_variance)
        )
    }
}

/// The MSS verdict and the numbers behind it (`platoon analyze`): the radii, the zeros at
/// z = 1, the stationary values within the default budget, string stability.
#[pyfunction]
pub fn analyze(py: Python<'_>, scenario: &PyScenario) -> PyResult<Analysis> {
    let fields = |v: serde_json::Value, verdict: String, rho_variance: &str| {
        (
            verdict,
            v["mss"].as_bool(),
            v["rho_mean"].as_f64(),
            v[rho_variance].as_f64(),
            serde_json::to_string_pretty(&v).unwrap_or_default(),
        )
    };
    let json = match scenario.lookahead_drawn("analyse")? {
        // A look-ahead platoon: `analyze --json`'s look-ahead report; its second-moment
        // radius is `rho_variance`.
        Some(la) => {
            let la = la.clone();
            py.detach(move || {
                use platoon_experiment::lookahead::{report, verdict};
                let rep = report(&la, &platoon_experiment::analysis::DEFAULT_STATIONARY);
                let word = verdict(rep.mss).to_string();
                serde_json::to_value(&rep).map(|v| fields(v, word, "rho_second_moment"))
            })
        }
        None => {
            let s = scenario.drawn("analyse")?.clone();
            py.detach(move || {
                let (rep, _, _) = platoon_experiment::analysis::report(&s);
                serde_json::to_value(&rep).map(|v| {
                    let word = v["verdict"].as_str().unwrap_or_default().to_string();
                    fields(v, word, "rho_variance")
                })
            })
        }
    }
    .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let (verdict, mss, rho_mean, rho_variance, json) = json;
    Ok(Analysis {
        json,
        verdict,
        mss,
        rho_mean,
        rho_variance,
    })
}

/// Lemma 2's mean and variance of every tracking error (`platoon predict`): `mean[k, i]`
/// and `variance[k, i]` for step `k = 0..steps` and follower `i + 1`, and the leader's
/// positions.
#[pyclass(module = "platoon", frozen)]
pub struct Prediction {
    #[pyo3(get)]
    mean: Py<PyArray2<f64>>,
    #[pyo3(get)]
    variance: Py<PyArray2<f64>>,
    #[pyo3(get)]
    leader: Py<PyArray1<f64>>,
    #[pyo3(get)]
    step_length: f64,
    /// Where the prediction stops short of the platoon and why (`None`: every vehicle).
    #[pyo3(get)]
    stopped_at: Option<String>,
}

#[pymethods]
impl Prediction {
    /// A long table with the columns of `prediction.csv`: step, vehicle (1-based), mean,
    /// variance, step-major. Needs pandas.
    fn to_pandas<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        long_table(py, &[("mean", &self.mean), ("variance", &self.variance)])
    }
}

/// Lemma 2 over the scenario's horizon, for the leading vehicles that fit the budgets
/// (`PLATOON_MEMORY`, `PLATOON_TIME`), as `platoon predict`.
/// `progress`: a bar over the steps for a long call, when tqdm is installed.
#[pyfunction]
#[pyo3(signature = (scenario, progress = true))]
pub fn predict(py: Python<'_>, scenario: &PyScenario, progress: bool) -> PyResult<Prediction> {
    if let Some(la) = scenario.lookahead_drawn("predict from")? {
        return predict_lookahead(py, la);
    }
    let s = scenario.drawn("predict from")?.clone();
    let total = s.steps as u64 + 1;
    let out = crate::progress::run(
        py,
        progress,
        total,
        "step",
        move |done| -> Result<_, String> {
            use platoon_experiment::budget::{memory_budget, prediction_prefix, time_budget};
            let platoon = s.platoon();
            let bytes = memory_budget().map_err(|e| e.to_string())?;
            let seconds = time_budget().map_err(|e| e.to_string())?;
            let steps = s.steps + 1;
            let prefix = prediction_prefix(&platoon, bytes, seconds, steps);
            if prefix.vehicles == 0 {
                return Err(format!(
                "{}: `steps`: the prediction of even the first vehicle does not fit the budgets: give fewer steps",
                s.path.display()
            ));
            }
            let exact = platoon.prefix(prefix.vehicles);
            let n = prefix.vehicles;
            let (mut mean, mut var) =
                (Vec::with_capacity(steps * n), Vec::with_capacity(steps * n));
            platoon_mss::predict_each(
                &exact,
                &mut s.leader.positions(s.step_length, s.steps),
                &mut |_, row| {
                    done.tick();
                    for p in row {
                        mean.push(p.mean);
                        var.push(p.variance);
                    }
                },
            )
            .map_err(|e| e.to_string())?;
            let rows = mean.len() / n;
            let stopped = (!prefix.complete()).then(|| prefix.sentence());
            Ok((mean, var, rows, n, s.leader_trajectory(), stopped))
        },
    )?;
    let (mean, var, rows, n, leader, stopped_at) = out.map_err(PyValueError::new_err)?;
    let shape = |v: Vec<f64>| {
        Array2::from_shape_vec((rows, n), v).map_err(|e| PyValueError::new_err(e.to_string()))
    };
    Ok(Prediction {
        mean: shape(mean)?.into_pyarray(py).unbind(),
        variance: shape(var)?.into_pyarray(py).unbind(),
        leader: leader.into_pyarray(py).unbind(),
        step_length: scenario.paper("predict from")?.step_length,
        stopped_at,
    })
}

/// [`predict`] of a look-ahead platoon: Lemma 2 of its spacing errors from its start, for
/// the followers that fit the budgets, as `platoon predict` writes them.
fn predict_lookahead(
    py: Python<'_>,
    s: &platoon_scenario::LookAheadScenario,
) -> PyResult<Prediction> {
    use platoon_experiment::budget::{memory_budget, time_budget};
    use platoon_experiment::lookahead::{predict, prediction_prefix};
    let s = s.clone();
    let out = py.detach(move || -> Result<_, String> {
        let bytes = memory_budget().map_err(|e| e.to_string())?;
        let seconds = time_budget().map_err(|e| e.to_string())?;
        let steps = s.steps + 1;
        let prefix = prediction_prefix(&s.platoon(), s.markov(), bytes, seconds, steps);
        if prefix.vehicles == 0 {
            return Err(format!(
                "{}: `steps`: the prediction of even the first vehicle does not fit the budgets: give fewer steps",
                s.path.display()
            ));
        }
        let rows = predict(&s, prefix.vehicles);
        let n = prefix.vehicles;
        let mean: Vec<f64> = rows.iter().flat_map(|r| r.iter().map(|p| p.0)).collect();
        let var: Vec<f64> = rows.iter().flat_map(|r| r.iter().map(|p| p.1)).collect();
        let leader: Vec<f64> = s.leader_signals().iter().map(|x| x[0]).collect();
        let stopped = (!prefix.complete()).then(|| prefix.sentence());
        Ok((mean, var, rows.len(), n, leader, stopped, s.step_length))
    });
    let (mean, var, rows, n, leader, stopped_at, step_length) =
        out.map_err(PyValueError::new_err)?;
    let shape = |v: Vec<f64>| {
        Array2::from_shape_vec((rows, n), v).map_err(|e| PyValueError::new_err(e.to_string()))
    };
    Ok(Prediction {
        mean: shape(mean)?.into_pyarray(py).unbind(),
        variance: shape(var)?.into_pyarray(py).unbind(),
        leader: numpy::ndarray::Array1::from(leader)
            .into_pyarray(py)
            .unbind(),
        step_length,
        stopped_at,
    })
}

/// The median time [s] of `reps` calls of the Rust report `analyze` wraps, measured in Rust
/// with nothing of Python around it: the baseline of the API's overhead
/// (`tools/bench_python_api.py`).
#[pyfunction]
pub fn _report_seconds(py: Python<'_>, scenario: &PyScenario, reps: usize) -> f64 {
    let Ok(s) = scenario.paper("time") else {
        return f64::NAN;
    };
    let s = s.clone();
    py.detach(move || {
        let mut t: Vec<f64> = (0..reps.max(1))
            .map(|_| {
                let started = std::time::Instant::now();
                std::hint::black_box(platoon_experiment::analysis::report(&s));
                started.elapsed().as_secs_f64()
            })
            .collect();
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    })
}
