//! `--set PATH=VALUE`: a scenario with some of its numbers replaced, validated as a whole
//! file. The raw TOML is edited here, in the crate that owns it, so that no other code sees
//! unvalidated input (`platoon sweep` uses it for every grid point).
//!
//! A path names a field of the scenario file: `vehicles.1.p`, `channels.shock`,
//! `vehicles.2.controller.gain`. A number in the path picks an entry of an array of tables,
//! counting from 1 (`vehicles.2` is the second `[[vehicles]]` table). The field must exist
//! already, or its table must (a new field is then checked by the validation like any other).

use crate::{Scenario, ScenarioError};
use std::path::{Path, PathBuf};

/// A scenario file, parsed but not yet validated, that values can be put into.
#[derive(Debug, Clone)]
pub struct Overrides {
    doc: toml::Table,
    path: PathBuf,
}

/// Why a set of overrides does not give a scenario.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverrideError {
    /// The path does not name a number of the file.
    #[error("{path}: {message}")]
    Path { path: String, message: String },
    /// The file with the values put in is not a valid scenario.
    #[error("{0}")]
    Invalid(ScenarioError),
}

impl Overrides {
    /// Reads `path`, which must be a valid scenario as it is; returns it as well.
    pub fn load(path: &Path) -> Result<(Self, Scenario), ScenarioError> {
        let base = Scenario::load(path)?;
        Ok((Self::of(&base)?, base))
    }

    /// The overrides of a scenario already validated (from a file or from text: its
    /// `source` and `path`).
    pub fn of(base: &Scenario) -> Result<Self, ScenarioError> {
        Self::of_source(&base.source, &base.path)
    }

    /// The overrides of a validated file's text, of either kind ([`crate::Document`]).
    pub fn of_source(source: &str, path: &Path) -> Result<Self, ScenarioError> {
        let doc: toml::Table = toml::from_str(source).map_err(|e| ScenarioError {
            file: path.display().to_string(),
            line: None,
            column: None,
            field: String::new(),
            message: e.message().trim().to_string(),
        })?;
        Ok(Self {
            doc,
            path: path.to_path_buf(),
        })
    }

    /// Whether `path` names a number of the file that `value` can replace.
    pub fn check(&self, path: &str, value: f64) -> Result<(), OverrideError> {
        put(&mut self.doc.clone(), path, value).map_err(|message| OverrideError::Path {
            path: path.to_string(),
            message,
        })
    }

    /// The scenario with each `(path, value)` put in, validated as a whole file. Lines in
    /// the errors refer to the edited copy, so use their field and message.
    pub fn apply(&self, sets: &[(&str, f64)]) -> Result<Scenario, OverrideError> {
        Scenario::parse(&self.edited(sets)?, &self.path).map_err(OverrideError::Invalid)
    }

    /// [`Self::apply`] for a look-ahead file (`platoon sweep` over Plexe's presets).
    pub fn apply_lookahead(
        &self,
        sets: &[(&str, f64)],
    ) -> Result<crate::LookAheadScenario, OverrideError> {
        let text = self.edited(sets)?;
        match crate::Document::parse(&text, &self.path).map_err(OverrideError::Invalid)? {
            crate::Document::LookAhead(s) => Ok(*s),
            crate::Document::Paper(_) => {
                unreachable!("a look-ahead file stays one: a value changes no preset")
            }
        }
    }
}

impl Overrides {
    /// The number at `path` in the file as written (`None`: no number there).
    pub fn number(&self, path: &str) -> Option<f64> {
        match get(&self.doc, path)? {
            toml::Value::Float(x) => Some(*x),
            toml::Value::Integer(i) => Some(*i as f64),
            _ => None,
        }
    }

    /// How many entries the array at `path` has (`None`: no array there).
    pub fn entries(&self, path: &str) -> Option<usize> {
        get(&self.doc, path)?.as_array().map(Vec::len)
    }

    /// The string at `path` (a strategy's name, a preset's), `None` where there is none.
    pub fn word(&self, path: &str) -> Option<&str> {
        get(&self.doc, path)?.as_str()
    }

    /// [`Self::apply`] with string fields replaced as well (`(path, word)`: each must be a
    /// string of the file already, such as `vehicles.1.strategy`).
    pub fn apply_words(
        &self,
        sets: &[(&str, f64)],
        words: &[(&str, &str)],
    ) -> Result<Scenario, OverrideError> {
        Scenario::parse(&self.text(sets, words)?, &self.path).map_err(OverrideError::Invalid)
    }

    /// [`Self::apply_words`] for a file of either kind ([`crate::Document`]).
    pub fn apply_document(
        &self,
        sets: &[(&str, f64)],
        words: &[(&str, &str)],
    ) -> Result<crate::Document, OverrideError> {
        crate::Document::parse(&self.text(sets, words)?, &self.path).map_err(OverrideError::Invalid)
    }

    /// The file's text (the TOML re-serialised: comments are not kept) with each
    /// `(path, value)` and `(path, word)` put in: what a designed scenario file holds.
    pub fn text(
        &self,
        sets: &[(&str, f64)],
        words: &[(&str, &str)],
    ) -> Result<String, OverrideError> {
        let mut doc = self.doc.clone();
        for &(path, word) in words {
            let bad = |message: String| OverrideError::Path {
                path: path.to_string(),
                message,
            };
            let t = match path.rsplit_once('.') {
                None => (path, &mut doc),
                Some((table, key)) => (
                    key,
                    get_mut(&mut doc, table)
                        .and_then(toml::Value::as_table_mut)
                        .ok_or_else(|| bad(format!("'{table}' is not a table of the file")))?,
                ),
            };
            let (key, t) = t;
            match t.get_mut(key) {
                Some(v @ toml::Value::String(_)) => *v = toml::Value::String(word.to_string()),
                // A new field of an existing table, checked by the validation like any other.
                None => {
                    t.insert(key.to_string(), toml::Value::String(word.to_string()));
                }
                _ => return Err(bad(format!("'{path}' is not a string field of the file"))),
            }
        }
        for &(path, value) in sets {
            put(&mut doc, path, value).map_err(|message| OverrideError::Path {
                path: path.to_string(),
                message,
            })?;
        }
        toml::to_string(&doc).map_err(|e| OverrideError::Path {
            path: String::new(),
            message: e.to_string(),
        })
    }

    /// The same file with its file paths (`sumo.net`, `sumo.routes`, `sumo.additional`,
    /// `channels.file`) made absolute, resolved against the file's folder as the scenario
    /// resolves them: its text then reads the same from any folder (a designed file
    /// written into an output folder).
    pub fn portable(&self) -> Self {
        let dir = self
            .path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let absolute = |v: &mut toml::Value| {
            if let toml::Value::String(p) = v {
                let full = dir.join(&*p);
                *p = full.canonicalize().unwrap_or(full).display().to_string();
            }
        };
        let mut doc = self.doc.clone();
        for (table, key) in [
            ("sumo", "net"),
            ("sumo", "routes"),
            ("sumo", "additional"),
            ("channels", "file"),
        ] {
            let Some(v) = doc
                .get_mut(table)
                .and_then(toml::Value::as_table_mut)
                .and_then(|t| t.get_mut(key))
            else {
                continue;
            };
            match v {
                toml::Value::Array(items) => items.iter_mut().for_each(absolute),
                v => absolute(v),
            }
        }
        Self {
            doc,
            path: self.path.clone(),
        }
    }

    /// The same file without its top-level table `name` (`expect`: a designed file states
    /// its own).
    pub fn without(&self, name: &str) -> Self {
        let mut doc = self.doc.clone();
        doc.remove(name);
        Self {
            doc,
            path: self.path.clone(),
        }
    }

    /// The file's text with each `(path, value)` put in.
    fn edited(&self, sets: &[(&str, f64)]) -> Result<String, OverrideError> {
        self.text(sets, &[])
    }
}

impl Scenario {
    /// This scenario with its `[channels]` table replaced by the one in `table` (the TOML
    /// text of a `[channels]` table, as `platoon fit` writes it), validated again as a whole
    /// file: the vehicles' loops are built anew at the new arrival rates. For an ns-3
    /// co-simulation, the fitted chain that the theory predicts from.
    pub fn with_channels(&self, table: &str) -> Result<Scenario, ScenarioError> {
        let bad = |field: &str, message: String| ScenarioError {
            file: self.path.display().to_string(),
            line: None,
            column: None,
            field: field.to_string(),
            message,
        };
        let mut doc: toml::Table =
            toml::from_str(&self.source).map_err(|e| bad("", e.message().trim().to_string()))?;
        let mut new: toml::Table =
            toml::from_str(table).map_err(|e| bad("channels", e.message().trim().to_string()))?;
        let channels = new
            .remove("channels")
            .ok_or_else(|| bad("channels", "the table has no [channels]".into()))?;
        doc.insert("channels".into(), channels);
        let text = toml::to_string(&doc).map_err(|e| bad("", e.to_string()))?;
        Scenario::parse(&text, &self.path)
    }
}

/// The value at `path` (array entries counting from 1), if there is one.
fn get<'a>(doc: &'a toml::Table, path: &str) -> Option<&'a toml::Value> {
    let mut parts = path.split('.');
    let mut here = doc.get(parts.next()?)?;
    for part in parts {
        here = match here {
            toml::Value::Array(items) => items.get(part.parse::<usize>().ok()?.checked_sub(1)?)?,
            toml::Value::Table(t) => t.get(part)?,
            _ => return None,
        };
    }
    Some(here)
}

/// [`get`], mutable.
fn get_mut<'a>(doc: &'a mut toml::Table, path: &str) -> Option<&'a mut toml::Value> {
    let mut parts = path.split('.');
    let mut here = doc.get_mut(parts.next()?)?;
    for part in parts {
        here = match here {
            toml::Value::Array(items) => {
                items.get_mut(part.parse::<usize>().ok()?.checked_sub(1)?)?
            }
            toml::Value::Table(t) => t.get_mut(part)?,
            _ => return None,
        };
    }
    Some(here)
}

/// Puts `value` at `path` in the scenario document. The field must exist already or its table
/// must (a new field is then checked by the scenario validation like any other).
fn put(doc: &mut toml::Table, path: &str, value: f64) -> Result<(), String> {
    let parts: Vec<&str> = path.split('.').collect();
    let mut here: &mut toml::Value = doc
        .get_mut(parts[0])
        .ok_or_else(|| format!("the scenario has no field '{}'", parts[0]))?;
    let mut walked = parts[0].to_string();
    for (depth, part) in parts.iter().enumerate().skip(1) {
        let last = depth == parts.len() - 1;
        here = match here {
            toml::Value::Array(items) => {
                let j: usize = part.parse().map_err(|_| {
                    format!("'{walked}' is an array: '{part}' must be an index counting from 1")
                })?;
                let len = items.len();
                items.get_mut(j.wrapping_sub(1)).ok_or_else(|| {
                    format!("'{walked}' has {len} entries; index {j} is not one of them (they count from 1)")
                })?
            }
            toml::Value::Table(t) => {
                if last && !t.contains_key(*part) {
                    t.insert(part.to_string(), toml::Value::Float(value));
                    return Ok(());
                }
                t.get_mut(*part)
                    .ok_or_else(|| format!("'{walked}' has no field '{part}'"))?
            }
            _ => return Err(format!("'{walked}' is a value, not a table or an array")),
        };
        walked = format!("{walked}.{part}");
    }
    *here = match here {
        toml::Value::Integer(_) => {
            if value.fract() != 0.0 || value.abs() > 9.0e15 {
                return Err(format!(
                    "'{path}' is an integer field; {value} is not an integer"
                ));
            }
            toml::Value::Integer(value as i64)
        }
        toml::Value::Float(_) => toml::Value::Float(value),
        _ => return Err(format!("'{path}' is not a number, so it cannot be swept")),
    };
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper(stem: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../sumo_scenarios/paper")
            .join(format!("{stem}.toml"))
    }

    /// A value put in gives the same scenario as the file edited by hand.
    #[test]
    fn an_override_is_the_hand_edited_file() {
        let file = paper("arrival-rates-case2-p050-p090");
        let (o, base) = Overrides::load(&file).unwrap();
        let s = o.apply(&[("vehicles.2.p", 0.7)]).unwrap();
        assert_eq!(s.vehicles[1].p, 0.7);
        assert_ne!(base.vehicles[1].p, 0.7);
        let text = std::fs::read_to_string(&file).unwrap();
        let edited = Scenario::parse(&text.replacen("p = 0.9", "p = 0.7", 1), &file).unwrap();
        assert_eq!(s.vehicles[1].model, edited.vehicles[1].model);
        assert_eq!(s.vehicles[1].p, edited.vehicles[1].p);
        // Integers stay integers; a fraction there is refused.
        assert!(o.apply(&[("steps", 50.0)]).unwrap().steps == 50);
        assert!(matches!(
            o.check("steps", 50.5),
            Err(OverrideError::Path { .. })
        ));
    }

    /// Paths that name no number are refused with what is wrong; values the validation
    /// rejects come back as the scenario error naming the field.
    #[test]
    fn bad_paths_and_values_are_named() {
        let (o, _) = Overrides::load(&paper("homogeneous-p090")).unwrap();
        let path_error = |p: &str| match o.check(p, 1.0) {
            Err(OverrideError::Path { message, .. }) => message,
            other => panic!("{p}: {other:?}"),
        };
        assert!(path_error("nothing").contains("no field 'nothing'"));
        assert!(path_error("vehicles.3.p").contains("index 3"));
        assert!(path_error("vehicles.x.p").contains("counting from 1"));
        assert!(path_error("vehicles.1.strategy").contains("not a number"));
        match o.apply(&[("vehicles.1.p", 1.5)]) {
            Err(OverrideError::Invalid(e)) => assert_eq!(e.field, "vehicles[0].p"),
            other => panic!("{other:?}"),
        }
    }
}
