//! `platoon simulate`: Monte-Carlo runs of the exact linear model beside the Lemma 2
//! prediction, with 99% intervals, coverage and a report: the runs and the comparison come
//! from the experiment layer ([`platoon_experiment`]); this writes the files.

use crate::files::{check_runs, progress_bar, write_outputs};
use crate::output::ensure_dir;
use anyhow::Result;
use platoon_experiment::{simulate_and_compare, Summary};
use platoon_scenario::Scenario;
use std::path::Path;

pub fn run(
    s: &Scenario,
    runs: usize,
    seed: Option<u64>,
    keep: usize,
    out: &Path,
) -> Result<Summary> {
    check_runs(s, runs)?;
    let mut s = s.clone();
    if let Some(seed) = seed {
        s.seed = seed;
    }
    let keep = keep.min(runs);
    ensure_dir(out)?;
    let bar = progress_bar(runs, "simulate");
    let started = std::time::Instant::now();
    let outcome = simulate_and_compare(&s, runs, keep, &|d| bar.set_position(d as u64));
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    let summary = write_outputs(out, &s, &outcome, vec![])?;
    let steps = runs * outcome.cmp.steps * outcome.cmp.vehicles;
    eprintln!(
        "{}: {} — mean coverage {:.4}, variance coverage {:.4}; {runs} runs, {:.1} M vehicle-steps/s; wrote {}",
        s.name,
        summary.conclusion,
        summary.mean_coverage,
        summary.variance_coverage,
        steps as f64 / seconds / 1e6,
        out.join("report.html").display()
    );
    Ok(summary)
}
