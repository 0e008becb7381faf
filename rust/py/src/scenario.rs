//! `Scenario`: a validated scenario, loaded, parsed or built from a dict, and changed by the
//! paths of `--set`.

use crate::scenario_error;
use platoon_scenario::overrides::Overrides;
use platoon_scenario::Document;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// A validated scenario (`Scenario.load(path)`, `Scenario.from_toml(text)`,
/// `Scenario.from_dict(d)`): the paper's predecessor-following loops, or look-ahead presets
/// (Plexe's, or the linear controller on any topology).
#[pyclass(name = "Scenario", module = "platoon", frozen)]
#[derive(Clone)]
pub struct PyScenario {
    pub(crate) doc: Document,
}

impl PyScenario {
    fn of(doc: Document) -> Self {
        Self { doc }
    }

    /// The look-ahead scenario, if it is one.
    pub(crate) fn lookahead(&self) -> Option<&platoon_scenario::LookAheadScenario> {
        match &self.doc {
            Document::LookAhead(s) => Some(s),
            Document::Paper(_) => None,
        }
    }

    /// The look-ahead scenario, if it is one, for a call that analyses or draws its chain
    /// (`verb`); a `ValueError` where ns-3 gives its losses (no chain before a fit).
    pub(crate) fn lookahead_drawn(
        &self,
        verb: &str,
    ) -> PyResult<Option<&platoon_scenario::LookAheadScenario>> {
        match self.lookahead() {
            Some(s) => match s.no_chain_to(verb) {
                Some(why) => Err(pyo3::exceptions::PyValueError::new_err(why)),
                None => Ok(Some(s)),
            },
            None => Ok(None),
        }
    }

    /// The paper's scenario, for a call (`verb`) that look-ahead presets do not have in the
    /// API yet: a `ScenarioError` naming the field that makes it one.
    pub(crate) fn paper(&self, verb: &str) -> PyResult<&platoon_scenario::Scenario> {
        match &self.doc {
            Document::Paper(s) => Ok(s),
            Document::LookAhead(s) => Err(scenario_error(format!(
                "{}: field `vehicles[0].controller.preset`: {verb} look-ahead presets is not in the Python API yet (analyze, predict, simulate and sweep without runs are)",
                s.path.display()
            ))),
        }
    }

    /// The paper's scenario, for a call that analyses or draws its chain (`verb`); a
    /// `ValueError` where its losses come from ns-3 or a trace (no chain before a fit).
    pub(crate) fn drawn(&self, verb: &str) -> PyResult<&platoon_scenario::Scenario> {
        let s = self.paper(verb)?;
        match s.no_chain_to(verb) {
            Some(why) => Err(pyo3::exceptions::PyValueError::new_err(why)),
            None => Ok(s),
        }
    }
}

#[pymethods]
impl PyScenario {
    /// Reads and validates a scenario file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        Document::load(&path).map(Self::of).map_err(scenario_error)
    }

    /// Validates scenario text. `path` names it in errors and anchors its relative paths
    /// (SUMO networks); by default `<string>` in the working directory.
    #[staticmethod]
    #[pyo3(signature = (text, path = None))]
    fn from_toml(text: &str, path: Option<PathBuf>) -> PyResult<Self> {
        let path = path.unwrap_or_else(|| PathBuf::from("<string>"));
        Document::parse(text, &path)
            .map(Self::of)
            .map_err(scenario_error)
    }

    /// Validates a scenario given as a dict with the keys of the scenario file (nested dicts
    /// for its tables, lists for its arrays): the same checks and messages as a file's.
    /// `path` as for `from_toml`.
    #[staticmethod]
    #[pyo3(signature = (d, path = None))]
    fn from_dict(d: &Bound<'_, PyDict>, path: Option<PathBuf>) -> PyResult<Self> {
        let table = to_table(d, "")?;
        let text = toml::to_string(&table).map_err(|e| scenario_error(format!("<dict>: {e}")))?;
        let path = path.unwrap_or_else(|| PathBuf::from("<dict>"));
        Document::parse(&text, &path)
            .map(Self::of)
            .map_err(scenario_error)
    }

    /// The scenario with numbers replaced, by the paths of `--set`:
    /// `s.with_(**{"vehicles.1.p": 0.8})`, or `s.with_(vehicles__1__p=0.8)` (`__` for `.`).
    /// Validated as a whole file.
    #[pyo3(signature = (**overrides))]
    fn with_(&self, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut sets: Vec<(String, f64)> = Vec::new();
        if let Some(d) = overrides {
            for (k, v) in d.iter() {
                let key: String = k.extract()?;
                let value: f64 = v
                    .extract()
                    .map_err(|_| scenario_error(format!("{key}: the value must be a number")))?;
                sets.push((key.replace("__", "."), value));
            }
        }
        let refs: Vec<(&str, f64)> = sets.iter().map(|(k, v)| (k.as_str(), *v)).collect();
        match &self.doc {
            Document::Paper(s) => {
                let o = Overrides::of(s).map_err(scenario_error)?;
                o.apply(&refs)
                    .map(|s| Self::of(Document::Paper(Box::new(s))))
                    .map_err(scenario_error)
            }
            Document::LookAhead(s) => {
                let o = Overrides::of_source(&s.source, &s.path).map_err(scenario_error)?;
                o.apply_lookahead(&refs)
                    .map(|s| Self::of(Document::LookAhead(Box::new(s))))
                    .map_err(scenario_error)
            }
        }
    }

    #[getter]
    fn name(&self) -> String {
        match &self.doc {
            Document::Paper(s) => s.name.clone(),
            Document::LookAhead(s) => s.name.clone(),
        }
    }

    #[getter]
    fn steps(&self) -> usize {
        match &self.doc {
            Document::Paper(s) => s.steps,
            Document::LookAhead(s) => s.steps,
        }
    }

    #[getter]
    fn step_length(&self) -> f64 {
        match &self.doc {
            Document::Paper(s) => s.step_length,
            Document::LookAhead(s) => s.step_length,
        }
    }

    /// The number of followers.
    #[getter]
    fn followers(&self) -> usize {
        match &self.doc {
            Document::Paper(s) => s.vehicles.len(),
            Document::LookAhead(s) => s.followers.len(),
        }
    }

    /// `"paper"` (predecessor-following loops, the paper's model) or `"look-ahead"` (presets).
    #[getter]
    fn kind(&self) -> &'static str {
        match &self.doc {
            Document::Paper(_) => "paper",
            Document::LookAhead(_) => "look-ahead",
        }
    }

    /// The file the scenario was read from (or the `path` it was given).
    #[getter]
    fn path(&self) -> PathBuf {
        match &self.doc {
            Document::Paper(s) => s.path.clone(),
            Document::LookAhead(s) => s.path.clone(),
        }
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario({:?}: {} followers{}, {} steps of {} s)",
            self.name(),
            self.followers(),
            if self.lookahead().is_some() {
                ", look-ahead"
            } else {
                ""
            },
            self.steps(),
            self.step_length()
        )
    }
}

/// A dict as a TOML table; `at` is the dotted path of keys so far, for errors.
fn to_table(d: &Bound<'_, PyDict>, at: &str) -> PyResult<toml::Table> {
    let mut t = toml::Table::new();
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| scenario_error(format!("{at}: every key must be a string, not {k}")))?;
        let here = if at.is_empty() {
            key.clone()
        } else {
            format!("{at}.{key}")
        };
        t.insert(key, to_value(&v, &here)?);
    }
    Ok(t)
}

/// A Python value as a TOML value: dicts, lists and tuples, str, bool, int and float
/// (numpy scalars and arrays too, through `tolist`).
fn to_value(v: &Bound<'_, PyAny>, at: &str) -> PyResult<toml::Value> {
    use pyo3::types::{PyBool, PyFloat, PyInt, PyList, PyString, PyTuple};
    if let Ok(d) = v.cast::<PyDict>() {
        return to_table(d, at).map(toml::Value::Table);
    }
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        let i: i64 = v
            .extract()
            .map_err(|_| scenario_error(format!("{at}: {v} does not fit a 64-bit integer")))?;
        return Ok(toml::Value::Integer(i));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items = v
            .try_iter()?
            .enumerate()
            .map(|(i, x)| to_value(&x?, &format!("{at}[{i}]")))
            .collect::<PyResult<Vec<_>>>()?;
        return Ok(toml::Value::Array(items));
    }
    if v.hasattr("tolist")? {
        // numpy scalars and arrays: their Python equivalents.
        return to_value(&v.call_method0("tolist")?, at);
    }
    let kind = v.get_type().name()?;
    Err(scenario_error(format!(
        "{at}: a {kind} is not a value a scenario file can hold (a number, string, bool, list or dict)"
    )))
}
