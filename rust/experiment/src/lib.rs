//! The experiment layer: a validated scenario in, values out. The analysis report (the MSS
//! verdict and the numbers behind it), the Lemma 2 prediction and its comparison with runs
//! of the linear model or of SUMO, and `summary.json`, the contract other tools read. No
//! files are written here and nothing is printed: the `platoon` binary does that.

pub mod analysis;
pub mod budget;
pub mod conditional;
pub mod lookahead;
pub mod outcome;
pub mod sweep;

pub use analysis::{report, Report};

/// Bad input (a scenario that cannot be used, bad arguments, a folder that is not an output
/// folder): the message names the file and the field. The CLI exits with code 2 on it, and the
/// Python API raises `ValueError`; every front end and library that reads input uses it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputError(pub String);

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}
pub use outcome::{
    broken_assumptions, check_memory, check_runs, check_sampling, simulate_and_compare,
    simulate_and_compare_given, DepartureKind, LinearUntil, Outcome, Prediction, RunError, Summary,
    SumoDepartures, VehicleSummary, DEFAULT_ALPHA,
};
