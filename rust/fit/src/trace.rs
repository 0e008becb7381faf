//! Loss traces as text: the columns, the checks, and the sequences they give.
//!
//! A trace is a CSV file with a header line. Its columns, in any order:
//! - `link`: the link, a positive integer (link `i` carries vehicle `i-1`'s beacon to vehicle
//!   `i`, as in a scenario);
//! - `received`: `1` if the beacon arrived, `0` if it was lost;
//! - `step` (an integer) or `time` (seconds): the beacon's place in time;
//! - `run` (optional, default 0): which run of an ensemble the row belongs to.
//!
//! Other columns (`rssi_dbm`, `distance_m`, …) are read past. The rows may come in any order:
//! each (run, link) pair is one sequence, sorted by its step or time. With `step`, a sequence
//! must list every step from its first to its last, since a missing row would be a beacon
//! neither received nor lost. Every error names the line and the column.

use std::collections::BTreeMap;

/// Why a trace cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TraceError {
    #[error("{file}: the trace is empty: expected a header line naming its columns")]
    NoHeader { file: String },
    #[error("{file}: line 1: no `{column}` column ({why}); the columns are: {found}")]
    MissingColumn {
        file: String,
        column: &'static str,
        why: &'static str,
        found: String,
    },
    #[error("{file}: line {line}: expected {expected} fields as the header has, got {got}")]
    Fields {
        file: String,
        line: usize,
        expected: usize,
        got: usize,
    },
    #[error("{file}: line {line}: `{column}` = {value:?}: {why}")]
    Value {
        file: String,
        line: usize,
        column: &'static str,
        value: String,
        why: &'static str,
    },
    #[error("{file}: line {line}: run {run}, link {link} at {at} is also on line {first}")]
    Duplicate {
        file: String,
        line: usize,
        first: usize,
        run: u64,
        link: usize,
        at: String,
    },
    #[error(
        "{file}: run {run}, link {link}: step {from} is followed by step {to} (line {line}): a \
         trace lists every beacon of a link, received or not"
    )]
    Gap {
        file: String,
        run: u64,
        link: usize,
        from: i64,
        to: i64,
        line: usize,
    },
    #[error("{file}: the trace has a header and no beacons")]
    NoRows { file: String },
}

/// The outcomes of a trace, by run and link, each in time order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trace {
    /// `(run, link) -> outcomes`, `true` received.
    pub sequences: BTreeMap<(u64, usize), Vec<bool>>,
    /// `(run, link) -> (rssi_dbm, distance_m)` beside each outcome, where the trace has those
    /// columns (the project's `traces.csv`); NaN where a value is empty or the column absent.
    pub measured: BTreeMap<(u64, usize), Vec<(f64, f64)>>,
    /// `(run, link) -> ` the step of the sequence's first beacon, where the trace has `step`.
    pub first_step: BTreeMap<(u64, usize), i64>,
}

impl Trace {
    /// The links, ascending.
    pub fn links(&self) -> Vec<usize> {
        let mut l: Vec<usize> = self.sequences.keys().map(|&(_, l)| l).collect();
        l.sort_unstable();
        l.dedup();
        l
    }
    pub fn runs(&self) -> usize {
        let mut r: Vec<u64> = self.sequences.keys().map(|&(r, _)| r).collect();
        r.dedup();
        r.len()
    }
    pub fn beacons(&self) -> usize {
        self.sequences.values().map(Vec::len).sum()
    }
    /// Every run's sequence of `link`.
    pub fn of_link(&self, link: usize) -> Vec<&[bool]> {
        self.sequences
            .iter()
            .filter(|((_, l), _)| *l == link)
            .map(|(_, s)| s.as_slice())
            .collect()
    }
    /// Every sequence of the trace.
    pub fn all(&self) -> Vec<&[bool]> {
        self.sequences.values().map(Vec::as_slice).collect()
    }
}

/// Where in time a row is: a step, or a time in seconds.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
enum At {
    Step(i64),
    Time(f64),
}

impl At {
    fn show(self) -> String {
        match self {
            At::Step(s) => format!("step {s}"),
            At::Time(t) => format!("time {t}"),
        }
    }
}

/// Reads a trace. `file` names it in the errors.
pub fn parse(text: &str, file: &str) -> Result<Trace, TraceError> {
    let file = file.to_string();
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(TraceError::NoHeader { file });
    };
    let names: Vec<String> = header.split(',').map(|c| c.trim().to_lowercase()).collect();
    let find = |c: &str| names.iter().position(|n| n == c);
    let found = names.join(", ");
    let missing = |column, why| TraceError::MissingColumn {
        file: file.clone(),
        column,
        why,
        found: found.clone(),
    };
    let link_col = find("link").ok_or_else(|| missing("link", "which link a beacon crossed"))?;
    let received_col = find("received").ok_or_else(|| missing("received", "1 received, 0 lost"))?;
    let (at_col, by_step) = match (find("step"), find("time")) {
        (Some(c), _) => (c, true),
        (None, Some(c)) => (c, false),
        (None, None) => return Err(missing("step", "or `time`: when the beacon was sent")),
    };
    let run_col = find("run");
    let (rssi_col, distance_col) = (find("rssi_dbm"), find("distance_m"));
    // (run, link) -> [(at, received, line, (rssi, distance))]
    type Row = (At, bool, usize, (f64, f64));
    let mut rows: BTreeMap<(u64, usize), Vec<Row>> = BTreeMap::new();
    for (i, line) in lines {
        let n = i + 1;
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != names.len() {
            return Err(TraceError::Fields {
                file,
                line: n,
                expected: names.len(),
                got: fields.len(),
            });
        }
        let bad = |column: &'static str, value: &str, why: &'static str| TraceError::Value {
            file: file.clone(),
            line: n,
            column,
            value: value.to_string(),
            why,
        };
        let link = fields[link_col]
            .parse::<usize>()
            .ok()
            .filter(|&l| l >= 1)
            .ok_or_else(|| bad("link", fields[link_col], "a link is a positive integer"))?;
        let received = match fields[received_col] {
            "1" => true,
            "0" => false,
            v => return Err(bad("received", v, "an outcome is 1 (received) or 0 (lost)")),
        };
        let at = if by_step {
            At::Step(
                fields[at_col]
                    .parse::<i64>()
                    .map_err(|_| bad("step", fields[at_col], "a step is an integer"))?,
            )
        } else {
            At::Time(
                fields[at_col]
                    .parse::<f64>()
                    .ok()
                    .filter(|t| t.is_finite())
                    .ok_or_else(|| bad("time", fields[at_col], "a time is a finite number"))?,
            )
        };
        let run = match run_col {
            Some(c) => fields[c]
                .parse::<u64>()
                .map_err(|_| bad("run", fields[c], "a run is a non-negative integer"))?,
            None => 0,
        };
        let number = |col: Option<usize>, column: &'static str| match col {
            None => Ok(f64::NAN),
            Some(c) if fields[c].is_empty() => Ok(f64::NAN),
            Some(c) => fields[c]
                .parse::<f64>()
                .map_err(|_| bad(column, fields[c], "a number, or empty")),
        };
        let extra = (
            number(rssi_col, "rssi_dbm")?,
            number(distance_col, "distance_m")?,
        );
        rows.entry((run, link))
            .or_default()
            .push((at, received, n, extra));
    }
    if rows.is_empty() {
        return Err(TraceError::NoRows { file });
    }
    let mut trace = Trace::default();
    for ((run, link), mut r) in rows {
        r.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap().then(a.2.cmp(&b.2)));
        for w in r.windows(2) {
            let ((a, _, first, _), (b, _, line, _)) = (w[0], w[1]);
            if a == b {
                return Err(TraceError::Duplicate {
                    file,
                    line: line.max(first),
                    first: line.min(first),
                    run,
                    link,
                    at: a.show(),
                });
            }
            if let (At::Step(from), At::Step(to)) = (a, b) {
                if to != from + 1 {
                    return Err(TraceError::Gap {
                        file,
                        run,
                        link,
                        from,
                        to,
                        line,
                    });
                }
            }
        }
        if let At::Step(first) = r[0].0 {
            trace.first_step.insert((run, link), first);
        }
        trace
            .measured
            .insert((run, link), r.iter().map(|row| row.3).collect());
        trace
            .sequences
            .insert((run, link), r.into_iter().map(|(_, x, _, _)| x).collect());
    }
    Ok(trace)
}
