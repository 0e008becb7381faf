//! The files the CLI writes, read back as pandas tables: `read(out_dir)` for an output folder
//! of `platoon simulate` or `platoon cosim`, `read_recording(path)` for a co-simulation's MCAP
//! recording (through the reader `platoon report --from-recording` uses), and `report(out_dir)`,
//! which rebuilds the folder's `report.html` with the CLI's report builder.
//!
//! CSV numbers are read by pandas' parser, which from pandas 3 reads back exactly the shortest
//! representation the CLI writes: the numbers written, bit for bit (the tests check this against
//! Python's own `float`).

use numpy::IntoPyArray;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};

/// An output folder's files: `summary` and `analysis` (dicts), `stats` and, when the folder
/// has them, `trajectories`, `departures` (the per-run events of `departures.json`), `leader`
/// (`leader.csv`) and `timing` (`timing.json`); `recording` (a [`Recording`]) when the folder
/// holds `cosim.mcap`, with every completed run's tracking errors. `None` for a file the folder
/// does not have.
#[pyclass(module = "platoon", frozen)]
pub struct Outputs {
    #[pyo3(get)]
    dir: PathBuf,
    #[pyo3(get)]
    summary: Py<PyAny>,
    #[pyo3(get)]
    analysis: Option<Py<PyAny>>,
    #[pyo3(get)]
    stats: Py<PyAny>,
    #[pyo3(get)]
    trajectories: Option<Py<PyAny>>,
    #[pyo3(get)]
    departures: Option<Py<PyAny>>,
    #[pyo3(get)]
    leader: Option<Py<PyAny>>,
    #[pyo3(get)]
    timing: Option<Py<PyAny>>,
    #[pyo3(get)]
    recording: Option<Py<Recording>>,
}

#[pymethods]
impl Outputs {
    fn __repr__(&self) -> String {
        format!("Outputs({})", self.dir.display())
    }
}

fn bad(path: &Path, why: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("{}: {why}", path.display()))
}

fn read_json<'py>(py: Python<'py>, path: &Path) -> PyResult<Bound<'py, PyAny>> {
    let text =
        std::fs::read_to_string(path).map_err(|e| bad(path, format!("cannot read ({e})")))?;
    py.import("json")?
        .call_method1("loads", (text,))
        .map_err(|e| bad(path, format!("not valid JSON ({e})")))
}

fn read_csv<'py>(py: Python<'py>, path: &Path) -> PyResult<Bound<'py, PyAny>> {
    py.import("pandas")?
        .call_method1("read_csv", (path,))
        .map_err(|e| bad(path, format!("not a readable CSV table ({e})")))
}

/// The outputs of `platoon simulate` or `platoon cosim` in `out_dir`, as pandas tables and
/// dicts. Needs pandas.
#[pyfunction]
pub fn read(py: Python<'_>, out_dir: PathBuf) -> PyResult<Outputs> {
    let summary_path = out_dir.join("summary.json");
    if !summary_path.is_file() {
        return Err(bad(
            &summary_path,
            "cannot read (no such file); is this an output folder of `platoon simulate` or `platoon cosim`?",
        ));
    }
    let optional = |name: &str| Some(out_dir.join(name)).filter(|p| p.is_file());
    let csv = |name: &str| -> PyResult<Option<Py<PyAny>>> {
        optional(name)
            .map(|p| read_csv(py, &p).map(Bound::unbind))
            .transpose()
    };
    let json = |name: &str| -> PyResult<Option<Bound<'_, PyAny>>> {
        optional(name).map(|p| read_json(py, &p)).transpose()
    };
    let stats = csv("stats.csv")?.ok_or_else(|| {
        bad(
            &out_dir.join("stats.csv"),
            "cannot read (no such file); is the run complete?",
        )
    })?;
    let departures = match json("departures.json")? {
        Some(d) => {
            let columns = ["run", "kind", "vehicle", "first_step", "steps"];
            let kw = PyDict::new(py);
            kw.set_item("columns", columns.to_vec())?;
            Some(
                py.import("pandas")?
                    .getattr("DataFrame")?
                    .call((d.get_item("events")?,), Some(&kw))?
                    .unbind(),
            )
        }
        None => None,
    };
    let recording = optional("cosim.mcap")
        .map(|p| read_recording(py, p).and_then(|r| Py::new(py, r)))
        .transpose()?;
    Ok(Outputs {
        summary: read_json(py, &summary_path)?.unbind(),
        analysis: json("analysis.json")?.map(Bound::unbind),
        stats,
        trajectories: csv("trajectories.csv")?,
        departures,
        leader: csv("leader.csv")?,
        timing: json("timing.json")?.map(Bound::unbind),
        recording,
        dir: out_dir,
    })
}

/// A co-simulation's recording (`cosim.mcap`) read back: the recorded scenario, and for every
/// completed run its tracking errors (`tracking`: run, step, vehicle, zeta), the leader's
/// trajectory in the paper's frame (`leader`: run, step, y0) and its SUMO events (`events`:
/// run, kind, vehicle, first_step, steps, as in `departures.json`). A run is complete when it
/// has a tracking message at every step of the recorded scenario.
#[pyclass(module = "platoon", frozen)]
pub struct Recording {
    #[pyo3(get)]
    scenario_text: String,
    #[pyo3(get)]
    scenario_file: PathBuf,
    /// The completed runs, in run order.
    #[pyo3(get)]
    runs: Vec<u64>,
    #[pyo3(get)]
    tracking: Py<PyAny>,
    #[pyo3(get)]
    leader: Py<PyAny>,
    #[pyo3(get)]
    events: Py<PyAny>,
}

#[pymethods]
impl Recording {
    /// The recorded scenario, read against the recorded file's folder (its network must be
    /// where it was, as for `platoon report --from-recording`).
    fn scenario(&self) -> PyResult<crate::PyScenario> {
        platoon_scenario::Document::parse(&self.scenario_text, &self.scenario_file)
            .map(|doc| crate::PyScenario { doc })
            .map_err(crate::scenario_error)
    }

    fn __repr__(&self) -> String {
        format!(
            "Recording({}: {} completed runs)",
            self.scenario_file.display(),
            self.runs.len()
        )
    }
}

/// Reads a co-simulation's MCAP recording. Needs pandas.
#[pyfunction]
pub fn read_recording(py: Python<'_>, path: PathBuf) -> PyResult<Recording> {
    let read = py.detach(|| -> Result<_, String> {
        let bytes = std::fs::read(&path).map_err(|e| format!("cannot read ({e})"))?;
        let recording = platoon_cosim::record::read(&bytes).map_err(|e| e.to_string())?;
        let (text, file) = (recording.text.clone(), recording.file.clone());
        // The steps of a complete run: the recorded scenario's, or, where it cannot be read
        // here (its network is not where it was), the longest run's.
        let steps = match platoon_scenario::Document::parse(&text, &file) {
            Ok(platoon_scenario::Document::Paper(s)) => s.steps + 1,
            Ok(platoon_scenario::Document::LookAhead(s)) => s.steps + 1,
            Err(_) => recording
                .runs
                .values()
                .map(|r| r.zeta.len())
                .max()
                .unwrap_or(0),
        };
        Ok((text, file, recording.completed_runs(steps)))
    });
    let (text, file, results) = read.map_err(|e| bad(&path, e))?;
    let pd = py.import("pandas")?;
    let frame = |d: Bound<'_, PyDict>| pd.getattr("DataFrame")?.call1((d,)).map(Bound::unbind);
    let (mut run, mut step, mut vehicle, mut zeta) = (vec![], vec![], vec![], vec![]);
    let (mut lrun, mut lstep, mut y0) = (vec![], vec![], vec![]);
    for r in &results {
        for (k, row) in r.zeta.iter().enumerate() {
            for (i, z) in row.iter().enumerate() {
                run.push(r.run);
                step.push(k as u64);
                vehicle.push(i as u64 + 1);
                zeta.push(*z);
            }
        }
        for (k, y) in r.leader.iter().enumerate() {
            lrun.push(r.run);
            lstep.push(k as u64);
            y0.push(*y);
        }
    }
    let tracking = PyDict::new(py);
    tracking.set_item("run", run.into_pyarray(py))?;
    tracking.set_item("step", step.into_pyarray(py))?;
    tracking.set_item("vehicle", vehicle.into_pyarray(py))?;
    tracking.set_item("zeta", zeta.into_pyarray(py))?;
    let leader = PyDict::new(py);
    leader.set_item("run", lrun.into_pyarray(py))?;
    leader.set_item("step", lstep.into_pyarray(py))?;
    leader.set_item("y0", y0.into_pyarray(py))?;
    let ev = platoon_cosim::compare::run_events(&results);
    let events = PyDict::new(py);
    let column = |f: fn(&platoon_cosim::compare::RunEvent) -> u64| {
        ev.iter().map(f).collect::<Vec<u64>>().into_pyarray(py)
    };
    events.set_item("run", column(|e| e.run))?;
    events.set_item("kind", ev.iter().map(|e| e.kind).collect::<Vec<_>>())?;
    events.set_item("vehicle", column(|e| e.vehicle as u64))?;
    events.set_item("first_step", column(|e| e.first_step as u64))?;
    events.set_item("steps", column(|e| e.steps as u64))?;
    Ok(Recording {
        scenario_text: text,
        scenario_file: file,
        runs: results.iter().map(|r| r.run).collect(),
        tracking: frame(tracking)?,
        leader: frame(leader)?,
        events: frame(events)?,
    })
}

/// Rebuilds `report.html` in `out_dir` from the folder's files (`summary.json`,
/// `analysis.json`, `stats.csv`), as `platoon report DIR` does for a folder with `stats.csv`;
/// returns its path.
#[pyfunction]
pub fn report(py: Python<'_>, out_dir: PathBuf) -> PyResult<PathBuf> {
    py.detach(|| platoon_report::write_report(&out_dir))
        .map_err(|e| PyValueError::new_err(format!("{e:#}")))?;
    Ok(out_dir.join("report.html"))
}
