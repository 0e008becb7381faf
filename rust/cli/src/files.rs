//! The output files of an experiment, shared by `simulate`, `cosim` and `sweep`:
//! `stats.csv`, `trajectories.csv`, `analysis.json`, `summary.json` and `report.html`, the
//! bad-input checks as exit-code errors, and the progress bar over runs.

use crate::output::write_atomic;
use crate::InputError;
use anyhow::Result;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use platoon_experiment::{Outcome, Summary};
use platoon_scenario::Scenario;
use platoon_sim::compare::Comparison;
use platoon_sim::SimResult;
use std::path::Path;

/// Every progress bar of the process, so that nested ones (files in `check`, runs in each)
/// stack instead of overwriting each other.
pub fn bars() -> &'static MultiProgress {
    static BARS: std::sync::OnceLock<MultiProgress> = std::sync::OnceLock::new();
    BARS.get_or_init(MultiProgress::new)
}

/// A bar over `total` runs.
pub fn progress_bar(total: usize, verb: &str) -> ProgressBar {
    progress_bar_of(total, verb, "runs")
}

/// A bar over `total` things called `unit`.
pub fn progress_bar_of(total: usize, verb: &str, unit: &str) -> ProgressBar {
    let bar = bars().add(ProgressBar::new(total as u64));
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{verb} {{bar:40}} {{pos}}/{{len}} {unit} ({{per_sec}}, {{eta}} left)"
        ))
        .expect("template"),
    );
    bar
}

/// Writes stats.csv, trajectories.csv (when runs were kept), analysis.json, summary.json and
/// report.html for an outcome; `extra` are broken assumptions found while running, and
/// `cosim` what SUMO did differently and up to which step each run was the linear model (a
/// co-simulation).
pub fn write_outputs(
    out: &Path,
    s: &Scenario,
    o: &Outcome,
    extra: Vec<String>,
    cosim: Option<(
        platoon_experiment::SumoDepartures,
        platoon_experiment::LinearUntil,
    )>,
) -> Result<Summary> {
    write_stats(out, &o.cmp)?;
    if !o.sim.trajectories.is_empty() {
        write_trajectories(out, &o.sim)?;
    }
    let mut summary = Summary::of(s, o, extra);
    if let Some((departures, linear)) = cosim {
        summary.traffic = s.sumo.as_ref().map(|sumo| sumo.traffic.name());
        summary.sumo_departures = Some(departures);
        summary.linear_until = Some(linear);
    }
    let rep = &o.rep;
    write_atomic(out, "analysis.json", |w| {
        serde_json::to_writer_pretty(&mut *w, rep).map_err(std::io::Error::other)
    })?;
    write_atomic(out, "summary.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &summary).map_err(std::io::Error::other)
    })?;
    platoon_report::write_report(out)?;
    Ok(summary)
}

/// [`write_outputs`] for a look-ahead platoon's runs: the same files, `analysis.json` being
/// the look-ahead analysis (`analyze --json`).
pub fn write_lookahead_outputs(
    out: &Path,
    s: &platoon_scenario::LookAheadScenario,
    o: &platoon_experiment::lookahead::LookAheadOutcome,
    cosim: Option<(
        platoon_experiment::SumoDepartures,
        platoon_experiment::LinearUntil,
        Vec<String>,
    )>,
) -> Result<Summary> {
    write_stats(out, &o.cmp)?;
    if !o.sim.trajectories.is_empty() {
        write_trajectories(out, &o.sim)?;
    }
    let mut summary = o.summary(s);
    if let Some((departures, linear, notes)) = cosim {
        summary.traffic = s.sumo.as_ref().map(|sumo| sumo.traffic.name());
        summary.sumo_departures = Some(departures);
        summary.linear_until = Some(linear);
        summary.assumptions.extend(notes);
    }
    write_atomic(out, "analysis.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &o.rep).map_err(std::io::Error::other)
    })?;
    write_atomic(out, "summary.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &summary).map_err(std::io::Error::other)
    })?;
    platoon_report::write_report(out)?;
    Ok(summary)
}

/// [`platoon_experiment::check_runs`], as bad input.
pub fn check_runs(s: &Scenario, runs: usize) -> Result<()> {
    platoon_experiment::check_runs(s, runs).map_err(|e| InputError(e.to_string()).into())
}

/// [`platoon_experiment::check_memory`], as bad input; says which vehicles are simulated
/// only when the prediction covers the leading ones.
pub fn check_memory(s: &Scenario, runs: usize, keep: usize, runs_held: bool) -> Result<()> {
    let prefix = platoon_experiment::check_memory(s, runs, keep, runs_held)
        .map_err(|e| InputError(e.to_string()))?;
    if !prefix.complete() {
        eprintln!("{}: {}", s.name, prefix.sentence());
    }
    Ok(())
}

/// [`platoon_experiment::check_sampling`], as bad input.
pub fn check_sampling(s: &Scenario, runs: usize) -> Result<()> {
    platoon_experiment::check_sampling(s, runs).map_err(|e| InputError(e.to_string()).into())
}

fn write_stats(out: &Path, c: &Comparison) -> Result<()> {
    write_atomic(out, "stats.csv", |w| {
        writeln!(w, "step,vehicle,predicted_mean,predicted_variance,simulated_mean,simulated_variance,mean_lo,mean_hi,variance_lo,variance_hi")?;
        for k in 0..c.steps {
            for i in 0..c.vehicles {
                let p = c.at(k, i);
                write!(
                    w,
                    "{k},{},{:e},{:e}",
                    i + 1,
                    p.predicted_mean,
                    p.predicted_variance
                )?;
                if p.has_data {
                    writeln!(
                        w,
                        ",{:e},{:e},{:e},{:e},{:e},{:e}",
                        p.simulated_mean,
                        p.simulated_variance,
                        p.mean_ci.lo,
                        p.mean_ci.hi,
                        p.variance_ci.lo,
                        p.variance_ci.hi
                    )?;
                } else {
                    // No simulated statistics here (fewer than two runs with data).
                    writeln!(w, ",,,,,,")?;
                }
            }
        }
        Ok(())
    })
}

fn write_trajectories(out: &Path, sim: &SimResult) -> Result<()> {
    let mut rows = sim.trajectories.clone();
    rows.sort_by_key(|r| (r.run, r.step, r.vehicle));
    write_atomic(out, "trajectories.csv", |w| {
        writeln!(w, "run,step,vehicle,position,zeta,theta,command")?;
        for r in &rows {
            writeln!(
                w,
                "{},{},{},{:e},{:e},{},{:e}",
                r.run, r.step, r.vehicle, r.position, r.zeta, r.theta as u8, r.command
            )?;
        }
        Ok(())
    })
}
