//! `platoon`: mean-square stability analysis, prediction and simulation of vehicle platoons
//! over lossy V2V channels.
//!
//! This binary stays thin: argument parsing ([`cli`]), one handler per verb
//! ([`commands`]), and the one place where errors become exit codes ([`main`]).

mod cli;
mod commands;
mod experiments;
mod files;
mod output;

use clap::Parser;
use std::process::ExitCode;

/// Bad input (a scenario that cannot be used, bad arguments): exit code 2.
pub use platoon_experiment::InputError;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match commands::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            let input = err.chain().any(|e| {
                e.downcast_ref::<InputError>().is_some()
                    || e.downcast_ref::<platoon_scenario::ScenarioError>()
                        .is_some()
            });
            let failed = err.chain().any(|e| {
                e.downcast_ref::<commands::check::ExpectationsFailed>()
                    .is_some()
            });
            ExitCode::from(if input {
                2
            } else if failed {
                3
            } else {
                1
            })
        }
    }
}
