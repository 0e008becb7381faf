//! `platoon simulate`: Monte-Carlo runs of the exact linear model beside the Lemma 2
//! prediction, with 99% intervals, coverage and a report: the runs and the comparison come
//! from the experiment layer ([`platoon_experiment`]); [`crate::experiments::simulate`]
//! writes the files.

use anyhow::Result;
use platoon_experiment::Summary;
use platoon_scenario::Scenario;
use std::path::Path;

pub fn run(
    s: &Scenario,
    runs: usize,
    seed: Option<u64>,
    keep: usize,
    alpha: f64,
    out: &Path,
) -> Result<Summary> {
    crate::experiments::simulate(&s.with_seed(seed), runs, keep, alpha, out)
}
