//! Scenario errors that name the file, the line and the field.

use std::fmt;
use std::ops::Range;

/// A scenario file that cannot be used, with where and why.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// The file, as given by the user.
    pub file: String,
    /// 1-based line and column, where known.
    pub line: Option<usize>,
    pub column: Option<usize>,
    /// The field, as a path: `vehicles[2].controller`, `channels.shock`.
    pub field: String,
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
            if let Some(col) = self.column {
                write!(f, ":{col}")?;
            }
        }
        if self.field.is_empty() {
            write!(f, ": {}", self.message)
        } else {
            write!(f, ": field `{}`: {}", self.field, self.message)
        }
    }
}

impl std::error::Error for ScenarioError {}

/// Turns byte spans into line numbers and finds the field at a position, for errors.
pub(crate) struct Source<'a> {
    pub file: &'a str,
    pub text: &'a str,
}

impl Source<'_> {
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        let before = &self.text[..offset];
        let line = before.matches('\n').count() + 1;
        let col = before.rfind('\n').map_or(offset, |nl| offset - nl - 1) + 1;
        (line, col)
    }

    pub fn error(
        &self,
        span: Option<Range<usize>>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> ScenarioError {
        let (line, column) = match span {
            Some(s) => {
                let (l, c) = self.line_col(s.start);
                (Some(l), Some(c))
            }
            None => (None, None),
        };
        ScenarioError {
            file: self.file.to_string(),
            line,
            column,
            field: field.into(),
            message: message.into(),
        }
    }

    /// The dotted path of the key at `offset`, from the enclosing `[table]` or
    /// `[[array]]` header (with the entry index) and the nearest `key =` before it on its
    /// line. Used for the parser's own errors, which carry a span but no field.
    pub fn field_at(&self, offset: usize) -> String {
        let offset = offset.min(self.text.len());
        let mut header = String::new();
        let mut counts: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
        let mut line_start = 0;
        for line in self.text[..offset].split_inclusive('\n') {
            let end = line_start + line.len();
            if end <= offset && line.ends_with('\n') {
                let t = line.trim();
                if let Some(name) = t.strip_prefix("[[").and_then(|r| r.split("]]").next()) {
                    let name = name.trim().to_string();
                    let c = counts.entry(name.clone()).or_insert(0);
                    header = format!("{name}[{c}]");
                    *c += 1;
                } else if let Some(name) = t.strip_prefix('[').and_then(|r| r.split(']').next()) {
                    header = name.trim().to_string();
                }
                line_start = end;
            }
        }
        // The key: the last `name =` before the offset on the error's line, behind the keys
        // of the inline tables still open there (`controller = { zeros = [...`).
        let line = &self.text[line_start..offset];
        let is_key = |k: &str| {
            !k.is_empty()
                && k.chars()
                    .all(|c| c.is_alphanumeric() || c == '_' || c == '-' || c == '.')
        };
        let (mut open, mut last, mut chunk, mut in_str) = (Vec::new(), None, String::new(), false);
        for c in line.chars() {
            match c {
                '"' => {
                    in_str = !in_str;
                    chunk.push(c);
                }
                _ if in_str => chunk.push(c),
                '=' => {
                    let k = chunk.trim().trim_matches('"').to_string();
                    last = is_key(&k).then_some(k);
                    chunk.clear();
                }
                '{' => {
                    if let Some(k) = last.take() {
                        open.push(k);
                    }
                    chunk.clear();
                }
                '}' => {
                    open.pop();
                    last = None;
                    chunk.clear();
                }
                ',' | '[' | ']' => chunk.clear(),
                _ => chunk.push(c),
            }
        }
        let key = last
            .or_else(|| {
                // An unknown key: the span points at the key itself.
                let rest = &self.text[offset..];
                let k: String = rest
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == '-')
                    .collect();
                (!k.is_empty()).then_some(k)
            })
            .map(|k| {
                open.push(k);
                open.join(".")
            })
            .or_else(|| (!open.is_empty()).then(|| open.join(".")));
        match (header.is_empty(), key) {
            (true, Some(k)) => k,
            (false, Some(k)) => format!("{header}.{k}"),
            (_, None) => header,
        }
    }
}
