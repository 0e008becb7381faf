//! One handler per verb.

mod analyze;
pub(crate) mod check;
mod cosim;
mod design;
mod fit;
mod lookahead;
mod predict;
mod report;
mod simulate;
mod sweep;

use crate::cli::{Cli, Command};
use crate::experiments::CosimArgs;
use anyhow::Result;
use platoon_scenario::{Document, Scenario};
use std::path::Path;

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Analyze {
            scenario,
            json,
            all,
            stationary,
        } => {
            let budget = analyze::budget(stationary.as_deref())?;
            match Document::load(&scenario)? {
                Document::LookAhead(s) => {
                    lookahead::analyze(&*drawn_lookahead(s, "analyse")?, json, all, &budget)
                }
                Document::Paper(s) => analyze::run(&drawn(*s, "analyse")?, json, all, &budget),
            }
        }
        Command::Predict { scenario, out } => match Document::load(&scenario)? {
            Document::LookAhead(s) => {
                lookahead::predict(&*drawn_lookahead(s, "predict from")?, &out)
            }
            Document::Paper(s) => predict::run(&drawn(*s, "predict from")?, &out),
        },
        Command::Fit {
            trace,
            pooled,
            states,
            confidence,
            out,
        } => fit::run(&trace, pooled, states, confidence, out.as_deref()),
        Command::Simulate { run } => match Document::load(&run.scenario)? {
            Document::LookAhead(s) => crate::experiments::simulate_lookahead(
                &drawn_lookahead(s, "simulate")?.with_seed(run.seed),
                run.runs,
                run.keep_trajectories,
                run.alpha,
                &run.out,
            )
            .map(|_| ()),
            Document::Paper(s) => simulate::run(
                &replayable(*s)?,
                run.runs,
                run.seed,
                run.keep_trajectories,
                run.alpha,
                &run.out,
            )
            .map(|_| ()),
        },
        Command::Report {
            dir,
            from_recording,
            alpha,
        } => report::run(&dir, from_recording, alpha),
        Command::Sweep {
            scenario,
            set,
            out,
            runs,
            cosim,
            workers,
            batch,
            zenoh_config,
            skip_invalid,
        } => {
            let ensemble = runs.map(|runs| sweep::Ensemble {
                runs,
                cosim: cosim.then(|| CosimArgs {
                    workers: workers.unwrap_or_else(cores),
                    batch,
                    gui: false,
                    zenoh_config,
                    python: None,
                    pool: None,
                    step_timeout: 10.0,
                    live: None,
                    live_wait: 0.0,
                }),
            });
            sweep::run(&scenario, &set, &out, ensemble, skip_invalid)
        }
        Command::Cosim {
            run,
            workers,
            batch,
            gui,
            zenoh_config,
            python,
            external_workers,
            pool,
            step_timeout,
            live,
            live_wait,
        } => {
            let args = CosimArgs {
                workers: workers.unwrap_or_else(cores),
                batch,
                gui,
                zenoh_config,
                python,
                pool: external_workers.then_some(pool),
                step_timeout,
                live,
                live_wait,
            };
            match Document::load(&run.scenario)? {
                Document::LookAhead(s) => crate::experiments::cosim_lookahead(
                    &s.with_seed(run.seed),
                    run.runs,
                    run.keep_trajectories,
                    run.alpha,
                    &args,
                    &run.out,
                )
                .map(|_| ()),
                Document::Paper(s) => cosim::run(
                    &s,
                    run.runs,
                    run.seed,
                    run.keep_trajectories,
                    run.alpha,
                    &args,
                    &run.out,
                )
                .map(|_| ()),
            }
        }

        Command::Check {
            scenarios,
            runs,
            cosim,
            seed,
            alpha,
            junit,
            out,
            workers,
            batch,
        } => check::run(
            &scenarios,
            &check::CheckOptions {
                runs,
                cosim: cosim.then(|| CosimArgs {
                    workers: workers.unwrap_or_else(cores),
                    batch,
                    gui: false,
                    zenoh_config: None,
                    python: None,
                    pool: None,
                    step_timeout: 10.0,
                    live: None,
                    live_wait: 0.0,
                }),
                seed,
                alpha,
                junit,
                out,
            },
        ),
        Command::Design {
            scenario,
            out,
            objective,
            front,
            constraints,
            seed,
            evaluations,
            starts,
        } => design::run(
            &scenario,
            &out,
            &platoon_design::Choices {
                objective,
                front: (front.len() == 2).then(|| [front[0].clone(), front[1].clone()]),
                constraints,
                seed,
                evaluations,
                starts,
            },
        ),
        Command::Router { listen, config } => router(&listen, config.as_deref()),
        Command::Bench {
            out,
            dense_max,
            numpy_max,
            quick,
            only,
            scenario,
            compare,
        } => platoon_bench::run(
            &out,
            &platoon_bench::Options {
                dense_max,
                numpy_max,
                quick,
                only,
                scenario,
                compare,
            },
        ),
    }
}

/// `platoon router`: Zenoh's own router mode, listening where told, multicast scouting off.
fn router(listen: &[String], config: Option<&Path>) -> Result<()> {
    let session = platoon_cosim::open_router(listen, config)?;
    for l in &session.1 {
        crate::output::print(&format!("router listening on {l}\n"))?;
    }
    loop {
        std::thread::park();
    }
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// A scenario for `simulate`, which draws the scenario's chain or replays a trace (`model =
/// "trace"`): a scenario whose losses come from ns-3 has no chain before a co-simulation fits
/// one, and is refused as bad input, with what to do ([`drawn`]).
fn replayable(s: Scenario) -> Result<Scenario> {
    match s.replay.is_some() {
        true => Ok(s),
        false => drawn(s, "simulate"),
    }
}

/// A look-ahead scenario for a command that analyses or draws its chain (`verb`): refused as
/// bad input, with what to do, where ns-3 gives its losses (no chain before a fit).
pub(crate) fn drawn_lookahead(
    s: Box<platoon_scenario::LookAheadScenario>,
    verb: &str,
) -> Result<Box<platoon_scenario::LookAheadScenario>> {
    match s.no_chain_to(verb) {
        Some(why) => Err(crate::InputError(why).into()),
        None => Ok(s),
    }
}

fn drawn(s: Scenario, verb: &str) -> Result<Scenario> {
    match s.no_chain_to(verb) {
        Some(why) => Err(crate::InputError(why).into()),
        None => Ok(s),
    }
}

/// The largest figure of `rows` where both it and its frequency are given (`f`), with its
/// frequency and its vehicle (`index`): the string sections' "largest gain ... at ... rad/step,
/// vehicle i".
fn largest_figure<T>(
    rows: &[T],
    f: impl Fn(&T) -> (Option<f64>, Option<f64>),
    index: impl Fn(&T) -> usize,
) -> Option<(f64, f64, usize)> {
    rows.iter()
        .filter_map(|v| match f(v) {
            (Some(x), Some(w)) => Some((x, w, index(v))),
            _ => None,
        })
        .reduce(|a, b| if b.0 > a.0 { b } else { a })
}
