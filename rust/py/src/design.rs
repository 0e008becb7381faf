//! `platoon.design`: `platoon design` from Python, the same search and the same files
//! (`platoon_report::design`), so the CLI's `design.json` and this call's `json` are one
//! computation.

use crate::progress;
use crate::scenario_error;
use crate::PyScenario;
use pyo3::prelude::*;

/// A design's results: `json` (design.json's content, as a dict), `best` (best.toml's text),
/// `front` (the front files' texts, in order), `evaluations` (design.csv as a pandas table),
/// `summary` (the CLI's summary lines) and `write(out)` (every file the CLI writes).
#[pyclass(module = "platoon", frozen)]
pub struct Design {
    outcome: platoon_design::Outcome,
    name: String,
    path: std::path::PathBuf,
    seconds: f64,
}

#[pymethods]
impl Design {
    /// design.json's content.
    #[getter]
    fn json<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = platoon_report::design::design_json(
            &self.name,
            &self.path,
            &self.outcome,
            self.seconds,
        );
        py.import("json")?.call_method1(
            "loads",
            (serde_json::to_string(&v).map_err(scenario_error)?,),
        )
    }

    /// best.toml's text.
    #[getter]
    fn best(&self) -> String {
        self.outcome.best.text.clone()
    }

    /// Whether best.toml meets mean-square stability and the constraints (else it is the
    /// design closest to them).
    #[getter]
    fn best_feasible(&self) -> bool {
        self.outcome.best_feasible
    }

    /// The front's files' texts, front-01 first.
    #[getter]
    fn front(&self) -> Vec<String> {
        self.outcome.front.iter().map(|d| d.text.clone()).collect()
    }

    /// Every point evaluated (design.csv) as a pandas DataFrame.
    #[getter]
    fn evaluations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let csv = platoon_report::design::design_csv(&self.outcome);
        let io = py.import("io")?.call_method1("StringIO", (csv,))?;
        py.import("pandas")?.call_method1("read_csv", (io,))
    }

    /// The summary the CLI prints first.
    #[getter]
    fn summary(&self) -> Vec<String> {
        platoon_report::design::summary_lines(&self.name, &self.outcome, self.seconds)
    }

    /// Writes the CLI's files into `out`: best.toml, front-NN.toml, design.csv, front.csv,
    /// design.json and report.html.
    fn write(&self, out: std::path::PathBuf) -> PyResult<()> {
        platoon_report::design::write(&out, &self.name, &self.path, &self.outcome, self.seconds)
            .map(|_| ())
            .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("{e:#}")))
    }
}

/// `platoon design` (docs/design.md): search the scenario's free numbers and compensation
/// strategy for `objective` under `constraints`, and the Pareto front of the two objectives of
/// `front`; each `None` takes the file's `[design]` table, then the defaults. `progress`: a bar
/// over the evaluations for a long call, when tqdm is installed.
#[pyfunction]
#[pyo3(signature = (scenario, objective = None, front = None, constraints = None, seed = None, evaluations = None, starts = None, progress = true))]
pub fn design(
    py: Python<'_>,
    scenario: &PyScenario,
    objective: Option<String>,
    front: Option<(String, String)>,
    constraints: Option<Vec<String>>,
    seed: Option<u64>,
    evaluations: Option<usize>,
    starts: Option<usize>,
    progress: bool,
) -> PyResult<Design> {
    let doc = match scenario.lookahead_drawn("design")? {
        Some(la) => platoon_scenario::Document::LookAhead(Box::new(la.clone())),
        None => platoon_scenario::Document::Paper(Box::new(scenario.drawn("design")?.clone())),
    };
    let (name, path) = match &doc {
        platoon_scenario::Document::Paper(s) => (s.name.clone(), s.path.clone()),
        platoon_scenario::Document::LookAhead(s) => (s.name.clone(), s.path.clone()),
    };
    let choices = platoon_design::Choices {
        objective,
        front: front.map(|(a, b)| [a, b]),
        constraints,
        seed,
        evaluations,
        starts,
    };
    let total = evaluations.unwrap_or(platoon_design::space::DEFAULT_EVALUATIONS) as u64;
    let started = std::time::Instant::now();
    let outcome = progress::run(py, progress, total, "evaluation", |done| {
        platoon_design::design(&doc, &choices, &|n, _| done.set(n as u64))
    })?
    .map_err(scenario_error)?;
    Ok(Design {
        outcome,
        name,
        path,
        seconds: started.elapsed().as_secs_f64(),
    })
}
