//! `platoon predict`: the Lemma 2 mean and variance of every tracking error over time.

use crate::output::{ensure_dir, write_atomic};
use crate::InputError;
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use platoon_mss::{predict, Moments};
use platoon_scenario::Scenario;
use serde::Serialize;
use std::path::Path;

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
}

/// Runs Lemma 2 with a progress bar on a terminal.
pub fn moments(s: &Scenario) -> Result<(Vec<f64>, Moments)> {
    let platoon = s.platoon();
    platoon_mss::check_predictable(&platoon)
        .map_err(|e| InputError(format!("{}: {e}", s.path.display())))?;
    let y0 = s.leader_trajectory();
    let bar = ProgressBar::new(y0.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("predict {bar:40} {pos}/{len} steps ({eta} left)")
            .expect("static template"),
    );
    let m = predict(&platoon, &y0, &|k| bar.set_position(k as u64))
        .map_err(|e| InputError(format!("{}: {e}", s.path.display())))?;
    bar.finish_and_clear();
    Ok((y0, m))
}

pub fn run(s: &Scenario, out: &Path) -> Result<()> {
    let (y0, m) = moments(s)?;
    ensure_dir(out)?;
    let n = m.vehicles;
    write_atomic(out, "prediction.csv", |w| {
        writeln!(w, "step,vehicle,mean,variance")?;
        for k in 0..m.steps {
            for i in 0..n {
                writeln!(w, "{k},{},{:e},{:e}", i + 1, m.mean(k, i), m.variance(k, i))?;
            }
        }
        Ok(())
    })?;
    let means: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..m.steps).map(|k| m.mean(k, i)).collect())
        .collect();
    let vars: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..m.steps).map(|k| m.variance(k, i)).collect())
        .collect();
    let json = PredictionJson {
        name: &s.name,
        step_length: s.step_length,
        steps: m.steps,
        leader: &y0,
        series: (0..n)
            .map(|i| Series {
                vehicle: i + 1,
                mean: &means[i],
                variance: &vars[i],
            })
            .collect(),
    };
    write_atomic(out, "prediction.json", |w| {
        serde_json::to_writer(&mut *w, &json).map_err(std::io::Error::other)?;
        writeln!(w)
    })?;
    eprintln!(
        "wrote {} and {} ({} steps x {} vehicles)",
        out.join("prediction.csv").display(),
        out.join("prediction.json").display(),
        m.steps,
        n
    );
    Ok(())
}
