//! `platoon cosim`: the SUMO co-simulation. One SUMO run per realisation, on worker bridges
//! driven in lockstep over Zenoh ([`platoon_cosim::run_ensemble`]), every run recorded to
//! MCAP, and the same predicted-against-simulated outputs as `platoon simulate`
//! ([`crate::experiments::cosim`]).

use crate::experiments::{cosim, ensemble_options, CosimArgs};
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
    a: &CosimArgs,
    out: &Path,
) -> Result<Summary> {
    let s = s.with_seed(seed);
    let o = ensemble_options(&s, runs, keep, a)?;
    cosim(&s, &o, keep, alpha, out)
}
