//! `import platoon`: the Python API, a thin layer over the crates that do the work. Nothing of
//! the theory is re-implemented here: a `Scenario` is `platoon_scenario::Scenario`, `analyze`
//! is the report `platoon analyze --json` prints (`platoon_experiment::analysis::report`),
//! `predict` is Lemma 2 (`platoon_mss::predict_each`) over the leading vehicles whose
//! moments fit the budgets, as `platoon predict` computes them, and `simulate` is
//! `platoon_experiment::simulate_and_compare`, as `platoon simulate` runs it. `read` and
//! `read_recording` give an output folder's files and a co-simulation's recording as pandas
//! tables, and `report` rebuilds a folder's `report.html` (`platoon_report`). Long calls
//! release the GIL and show their progress ([`progress`]).
//! Arrays are numpy arrays (`steps × vehicles`), with no per-element Python objects.
//!
//! Names follow the CLI and the paper. Bad input raises `platoon.ScenarioError` (a
//! `ValueError`) with the CLI's own message, which names the file and the field.

use numpy::PyArray2;
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};

create_exception!(
    platoon,
    ScenarioError,
    PyValueError,
    "A scenario that is not valid: the message names the file and the field, as the CLI's does."
);

pub(crate) fn scenario_error(e: impl std::fmt::Display) -> PyErr {
    ScenarioError::new_err(e.to_string())
}

mod analysis;
mod design;
mod outputs;
mod progress;
mod scenario;
mod simulation;
mod sweep;

pub use scenario::PyScenario;

/// A pandas table in the layout of the CLI's per-point CSVs: `step`, `vehicle` (1-based),
/// then one column per `steps × followers` array, step-major.
pub(crate) fn long_table<'py>(
    py: Python<'py>,
    columns: &[(&str, &Py<PyArray2<f64>>)],
) -> PyResult<Bound<'py, PyAny>> {
    let np = py.import("numpy")?;
    let pd = py.import("pandas")?;
    let (steps, n): (usize, usize) = columns[0].1.bind(py).getattr("shape")?.extract()?;
    let d = PyDict::new(py);
    d.set_item(
        "step",
        np.call_method1("repeat", (np.call_method1("arange", (steps,))?, n))?,
    )?;
    d.set_item(
        "vehicle",
        np.call_method1("tile", (np.call_method1("arange", (1usize, n + 1))?, steps))?,
    )?;
    for (name, a) in columns {
        d.set_item(*name, a.bind(py).call_method1("reshape", (-1,))?)?;
    }
    pd.call_method1("DataFrame", (d,))
}

/// The paper's examples and the other scenarios shipped with the project, where they are
/// (`sumo_scenarios/` beside this package's sources); `None` when installed elsewhere.
#[pyfunction]
fn scenarios_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../sumo_scenarios");
    dir.canonicalize().ok()
}

#[pymodule]
fn platoon(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScenario>()?;
    m.add_class::<analysis::Analysis>()?;
    m.add_class::<analysis::Prediction>()?;
    m.add_class::<simulation::Simulation>()?;
    m.add_class::<sweep::Sweep>()?;
    m.add_class::<design::Design>()?;
    m.add_class::<outputs::Outputs>()?;
    m.add_class::<outputs::Recording>()?;
    m.add_function(wrap_pyfunction!(analysis::analyze, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::predict, m)?)?;
    m.add_function(wrap_pyfunction!(simulation::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep, m)?)?;
    m.add_function(wrap_pyfunction!(design::design, m)?)?;
    m.add_function(wrap_pyfunction!(outputs::read, m)?)?;
    m.add_function(wrap_pyfunction!(outputs::read_recording, m)?)?;
    m.add_function(wrap_pyfunction!(outputs::report, m)?)?;
    m.add_function(wrap_pyfunction!(scenarios_dir, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::_report_seconds, m)?)?;
    m.add("ScenarioError", m.py().get_type::<ScenarioError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
