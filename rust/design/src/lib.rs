//! Design from the conditions (the paper's section 6: "using the MSS conditions to properly
//! design controllers and compensation strategies"; docs/design.md).
//!
//! `platoon design` searches the numbers a scenario file frees (`[design.parameters]`, by
//! their `--set` paths, or the controllers' own zeros, poles and gains) and the compensation
//! strategy, for one objective under constraints and for the Pareto front of two, with every
//! figure computed by the exact analysis ([`figures`]). Every design it returns is written as
//! a scenario file and analysed again from that file's text, so the figures reported are the
//! file's, not the optimiser's. Pure: no files, no printing.

pub mod figures;
pub mod search;
pub mod space;

pub use figures::{Figures, Losses, Needs, Tolerance, BISECTION_TOL};
pub use search::{Evaluation, Search};
pub use space::{Choices, Constraint, Objective, Parameter, Space};

use platoon_scenario::{Document, Overrides, ScenarioError};
use std::path::Path;

/// The most front designs written as files: the front is thinned to this many, evenly along
/// it, its two ends kept (`front.csv` lists them; `design.csv` has every point).
pub const FRONT_FILES: usize = 16;

/// A design written out: its scenario file's text and its figures, analysed from that text.
#[derive(Debug, Clone)]
pub struct Designed {
    /// The file's stem: `best`, `front-01`, ….
    pub stem: String,
    /// Its evaluation in [`Search::evaluations`].
    pub evaluation: usize,
    pub text: String,
    /// The figures of `text`, analysed again from it (the certified ones).
    pub figures: Figures,
    /// Whether those figures meet mean-square stability and the constraints.
    pub feasible: bool,
}

/// What `platoon design` gives.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub space: Space,
    pub search: Search,
    /// The file's own design, analysed from the file.
    pub file: Figures,
    /// The best feasible design; where none is feasible, the one closest to feasible
    /// (`best_feasible` false), so that the summary says by how much it misses.
    pub best: Designed,
    pub best_feasible: bool,
    /// The front's designs, ordered by the first front objective.
    pub front: Vec<Designed>,
}

/// Designs `scenario` (the file at `scenario.path`), with the command line's `choices`;
/// `progress(done, budget)` after each evaluation, from any thread. Bad input is a
/// [`ScenarioError`] that names the field.
pub fn design(
    doc: &Document,
    choices: &Choices,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Outcome, ScenarioError> {
    let (name, path, source) = match doc {
        Document::Paper(s) => (&s.name, &s.path, &s.source),
        Document::LookAhead(s) => (&s.name, &s.path, &s.source),
    };
    let scenario = File { name, path };
    let base = Overrides::of_source(source, path)?.portable();
    let space = Space::of(doc, &base, choices)?;
    let bad = |m: String| failure(scenario.path, m);
    let file =
        figures::figures(&base, &space.losses, &figures::Needs::ALL, &[], &[]).map_err(bad)?;
    let search = search::search(&space, &base, progress);
    let (best_i, best_feasible) = match (search.best, search.closest) {
        (Some(b), _) => (b, true),
        (None, Some(c)) => (c, false),
        (None, None) => {
            return Err(bad(
                "no point of the design space is a valid scenario: narrow the bounds of [design.parameters]".into(),
            ))
        }
    };
    let write = |stem: &str, i: usize| -> Result<Designed, ScenarioError> {
        certify(&scenario, &base, &space, &search, stem, i)
    };
    let best = write("best", best_i)?;
    let front = thin(&search.front, FRONT_FILES)
        .into_iter()
        .enumerate()
        .map(|(j, i)| write(&format!("front-{:02}", j + 1), i))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Outcome {
        space,
        search,
        file,
        best,
        best_feasible,
        front,
    })
}

/// An error of the design as a whole (no one field to name), about the file at `path`.
fn failure(path: &Path, message: String) -> ScenarioError {
    ScenarioError {
        file: path.display().to_string(),
        line: None,
        column: None,
        field: String::new(),
        message,
    }
}

/// At most `n` of `items`, evenly spaced, the first and the last kept.
fn thin(items: &[usize], n: usize) -> Vec<usize> {
    if items.len() <= n || n < 2 {
        return items.to_vec();
    }
    let mut out: Vec<usize> = (0..n)
        .map(|j| items[j * (items.len() - 1) / (n - 1)])
        .collect();
    out.dedup();
    out
}

/// The designed file's name and path.
struct File<'a> {
    name: &'a str,
    path: &'a Path,
}

/// The scenario file of evaluation `i` and its figures from that file's text.
fn certify(
    scenario: &File,
    base: &Overrides,
    space: &Space,
    search: &Search,
    stem: &str,
    i: usize,
) -> Result<Designed, ScenarioError> {
    let e = &search.evaluations[i];
    let sets = space.sets(&e.values);
    let words = space.words(e.strategy);
    let name = format!("{}-{stem}", scenario.name);
    let strategy = e.strategy.unwrap_or("the file's own");
    let description = format!(
        "Designed by `platoon design` from {} ({}: {} {}; strategy {strategy}; its figures, analysed again from this file, are in design.json).",
        scenario.path.display(),
        scenario.name,
        if space.objective.maximised() { "maximise" } else { "minimise" },
        space.objective.name(),
    );
    let mut all: Vec<(&str, &str)> = words.iter().map(|(p, w)| (p.as_str(), *w)).collect();
    all.push(("name", &name));
    all.push(("description", &description));
    let bad = |m: String| failure(scenario.path, m);
    let body = base
        .without("expect")
        .text(&sets, &all)
        .map_err(|e| bad(e.to_string()))?;
    let body = format!(
        "# Designed by `platoon design` from {}.\n{body}",
        scenario.path.display()
    );
    let path = scenario
        .path
        .parent()
        .unwrap_or(Path::new("."))
        .join(format!("{stem}.toml"));
    let o = Overrides::of_source(&body, &path)?;
    let figures =
        figures::figures(&o, &space.losses, &figures::Needs::ALL, &[], &[]).map_err(bad)?;
    let feasible = search::miss(space, &figures).is_none();
    // What `platoon check` holds this file to: the certified verdict, and for a stable
    // design the calibrated test's confirmation of it (docs/design.md).
    let mut text = body;
    text += &format!(
        "\n[expect]\nverdict = \"{}\"\n",
        if figures.mss { "mss" } else { "not-mss" }
    );
    if figures.mss {
        text += "conclusion = \"confirmed\"\n";
    }
    Ok(Designed {
        stem: stem.to_string(),
        evaluation: i,
        text,
        figures,
        feasible,
    })
}
