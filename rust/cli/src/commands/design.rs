//! `platoon design`: the search of `platoon-design` with a progress bar, then its files
//! (`platoon_report::design::write`: `best.toml` and `front-NN.toml`, scenario files every
//! other command reads, `design.csv`, `front.csv`, `design.json` and `report.html`) and its
//! summary. Everything is computed before anything is written, so bad input leaves the
//! folder as it was.

use crate::output::print;
use crate::InputError;
use anyhow::Result;
use platoon_design::Choices;
use platoon_scenario::Document;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

pub fn run(scenario: &Path, out: &Path, choices: &Choices) -> Result<()> {
    let doc = Document::load(scenario)?;
    let name = match &doc {
        Document::Paper(s) => {
            if let Some(why) = s.no_chain_to("design") {
                return Err(InputError(why).into());
            }
            s.name.clone()
        }
        Document::LookAhead(s) => {
            if let Some(why) = s.no_chain_to("design") {
                return Err(InputError(why).into());
            }
            s.name.clone()
        }
    };
    let started = Instant::now();
    // The budget is known once the space is: the bar starts at the default and is resized.
    let bar = crate::files::progress_bar_of(
        choices
            .evaluations
            .unwrap_or(platoon_design::space::DEFAULT_EVALUATIONS),
        "design",
        "evaluations",
    );
    let o = platoon_design::design(&doc, choices, &|done, total| {
        bar.set_length(total.max(done) as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    let summary = platoon_report::design::write(out, &name, scenario, &o, seconds)?;
    let mut text = summary.join("\n");
    text.push('\n');
    for (what, a, b) in platoon_report::design::comparison(&o) {
        writeln!(text, "  {what:<34} {a:>26} {b:>26}")?;
    }
    writeln!(
        text,
        "wrote {}: best.toml, {} front designs, design.csv, front.csv, design.json, report.html",
        out.display(),
        o.front.len()
    )?;
    print(&text)
}
