//! `platoon predict`: the Lemma 2 mean and variance of every tracking error over time.
//!
//! The steps stream: `prediction.csv` is written as they are computed, into a temporary file
//! renamed at the end (whole or not at all), so the memory does not grow with the horizon.
//! `prediction.json` holds the same numbers by vehicle, so it is kept in memory: it is written
//! up to [`JSON_MAX_POINTS`] points, beyond which the CSV alone has them (and the command says
//! so). A platoon whose exact moments do not fit the memory budget, or that per-link Markov
//! chains limit, is predicted for its leading vehicles, whose moments are exact
//! ([`platoon_experiment::budget::Prefix`]), and the command says where it stopped.

use crate::output::{ensure_dir, write_atomic};
use crate::InputError;
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use platoon_experiment::budget::{
    duration, memory_budget, prediction_prefix, size, time_budget, SECONDS_PER_WORK,
};
use platoon_scenario::Scenario;
use serde::Serialize;
use std::path::Path;

/// The most points (steps times vehicles) `prediction.json` holds: 32 MB of numbers.
pub const JSON_MAX_POINTS: usize = 2_000_000;

#[derive(Serialize)]
struct Series<'a> {
    vehicle: usize,
    mean: &'a [f64],
    variance: &'a [f64],
}

#[derive(Serialize)]
struct PredictionJson<'a> {
    name: &'a str,
    step_length: f64,
    /// Rows per series: steps 0..=K.
    steps: usize,
    leader: &'a [f64],
    series: Vec<Series<'a>>,
    /// Vehicles behind the last series are not predicted (`null`: every vehicle is), and why.
    stopped_at: Option<String>,
}

pub fn run(s: &Scenario, out: &Path) -> Result<()> {
    let platoon = s.platoon();
    let budget = memory_budget().map_err(|e| InputError(e.to_string()))?;
    let seconds = time_budget().map_err(|e| InputError(e.to_string()))?;
    let prefix = prediction_prefix(&platoon, budget, seconds, s.steps + 1);
    if prefix.vehicles == 0 {
        return Err(InputError(format!(
            "{}: `steps`: the prediction of even the first vehicle would hold {} or take {} (the budgets are {}, PLATOON_MEMORY, and {}, PLATOON_TIME): give fewer steps",
            s.path.display(),
            size(platoon_mss::memory_bytes(&platoon, 1)),
            duration(platoon_mss::step_work(&platoon, 1) * SECONDS_PER_WORK * (s.steps + 1) as f64),
            size(budget),
            duration(seconds),
        ))
        .into());
    }
    let exact = platoon.prefix(prefix.vehicles);
    let n = prefix.vehicles;
    let steps = s.steps + 1;
    let json = steps.saturating_mul(n) <= JSON_MAX_POINTS;
    ensure_dir(out)?;
    let bar = ProgressBar::new(steps as u64);
    bar.set_style(
        ProgressStyle::with_template("predict {bar:40} {pos}/{len} steps ({eta} left)")
            .expect("static template"),
    );
    let (mut means, mut vars) = (vec![Vec::new(); n], vec![Vec::new(); n]);
    write_atomic(out, "prediction.csv", |w| {
        writeln!(w, "step,vehicle,mean,variance")?;
        let mut failed = None;
        platoon_mss::predict_each(
            &exact,
            &mut s.leader.positions(s.step_length, s.steps),
            &mut |k, row| {
                if failed.is_some() {
                    return;
                }
                for (i, p) in row.iter().enumerate() {
                    if let Err(e) = writeln!(w, "{k},{},{:e},{:e}", i + 1, p.mean, p.variance) {
                        failed = Some(e);
                        return;
                    }
                    if json {
                        means[i].push(p.mean);
                        vars[i].push(p.variance);
                    }
                }
                if k % 1024 == 0 {
                    bar.set_position(k as u64);
                }
            },
        )
        .expect("within the exact prefix");
        failed.map_or(Ok(()), Err)
    })?;
    bar.finish_and_clear();
    let stopped_at = (!prefix.complete()).then(|| prefix.sentence());
    let y0 = match json {
        true => s.leader_trajectory(),
        false => Vec::new(),
    };
    finish(
        out,
        Finished {
            name: &s.name,
            step_length: s.step_length,
            steps,
            vehicles: n,
            leader: &y0,
            series: json.then_some((&means[..], &vars[..])),
            stopped_at,
        },
    )
}

/// What a prediction ends with: its points by vehicle for `prediction.json` (`None`: too many
/// to hold), and where it stopped.
pub(crate) struct Finished<'a> {
    pub name: &'a str,
    pub step_length: f64,
    pub steps: usize,
    pub vehicles: usize,
    pub leader: &'a [f64],
    pub series: Option<(&'a [Vec<f64>], &'a [Vec<f64>])>,
    pub stopped_at: Option<String>,
}

/// `prediction.json` beside the CSV already written (or a stale one removed), and the lines
/// on standard error that say what was written and where the prediction stopped. Shared with
/// the look-ahead `predict`.
pub(crate) fn finish(out: &Path, f: Finished) -> Result<()> {
    let (steps, n) = (f.steps, f.vehicles);
    match f.series {
        Some((means, vars)) => {
            let doc = PredictionJson {
                name: f.name,
                step_length: f.step_length,
                steps,
                leader: f.leader,
                series: (0..n)
                    .map(|i| Series {
                        vehicle: i + 1,
                        mean: &means[i],
                        variance: &vars[i],
                    })
                    .collect(),
                stopped_at: f.stopped_at.clone(),
            };
            write_atomic(out, "prediction.json", |w| {
                serde_json::to_writer(&mut *w, &doc).map_err(std::io::Error::other)?;
                writeln!(w)
            })?;
        }
        // A stale prediction.json of another run would disagree with the CSV.
        None => {
            let _ = std::fs::remove_file(out.join("prediction.json"));
        }
    }
    eprintln!(
        "wrote {}{} ({steps} steps x {n} vehicles)",
        out.join("prediction.csv").display(),
        match f.series {
            Some(_) => format!(" and {}", out.join("prediction.json").display()),
            None => format!(
                "; prediction.json not written: {} points are more than the {JSON_MAX_POINTS} it holds, the CSV has them all",
                steps * n
            ),
        }
    );
    if let Some(why) = f.stopped_at {
        eprintln!("{}: {why}", f.name);
    }
    Ok(())
}
