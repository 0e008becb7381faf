//! `platoon simulate`: Monte-Carlo runs of the exact linear model beside the Lemma 2
//! prediction, with 99% intervals, coverage and a report.

use super::analyze;
use crate::output::{ensure_dir, write_atomic};
use crate::InputError;
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use platoon_mss::predict;
use platoon_scenario::Scenario;
use platoon_sim::compare::{compare, tail_growth, Comparison, MEAN_FLOOR, VARIANCE_FLOOR};
use platoon_sim::{simulate, SimResult};
use serde::Serialize;
use std::path::Path;

/// `summary.json`. Keys are a contract: other tools read them.
#[derive(Debug, Serialize)]
pub struct Summary {
    pub name: String,
    pub runs: usize,
    pub seed: u64,
    pub steps: usize,
    pub step_length: f64,
    pub channel_model: String,
    /// The analysis verdict: `"mss"`, `"not-mss"` or `"undetermined"`.
    pub verdict: String,
    pub mean_coverage: f64,
    pub variance_coverage: f64,
    /// "prediction confirmed" or "prediction rejected at step k for vehicle i (...)".
    pub conclusion: String,
    pub confirmed: bool,
    /// Fraction of (step, vehicle) points whose variance was checked one-sided because the
    /// fourth moment outgrows the square of the second (heavy tails).
    pub tail_limited_fraction: f64,
    pub confidence: f64,
    pub mean_floor: f64,
    pub variance_floor: f64,
    pub vehicles: Vec<VehicleSummary>,
    /// Assumptions of the paper the scenario breaks, as sentences; empty when none.
    pub assumptions: Vec<String>,
}

#[derive(Debug, Serialize)]
pub struct VehicleSummary {
    /// `index`, the coverages and the peaks of the vehicle.
    #[serde(flatten)]
    pub coverage: platoon_sim::compare::VehicleCoverage,
    /// Per-step growth factor of the kurtosis of ζ_i (1 or less: bounded tails).
    pub kurtosis_growth: f64,
}

/// The assumptions of the paper a scenario breaks.
pub fn broken_assumptions(s: &Scenario, rep: &analyze::Report) -> Vec<String> {
    let mut out = s.channel.declared().broken_assumptions;
    for v in &rep.vehicles {
        if v.rho_ideal.is_some_and(|r| r >= 1.0) {
            out.push(format!(
                "Assumption 3.1 (T_i stable): vehicle {}'s loop is unstable even with perfect links (rho = {:.5})",
                v.index,
                v.rho_ideal.unwrap()
            ));
        }
    }
    out
}

pub fn progress_bar(total: usize, verb: &str) -> ProgressBar {
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{verb} {{bar:40}} {{pos}}/{{len}} runs ({{per_sec}}, {{eta}} left)"
        ))
        .expect("template"),
    );
    bar
}

/// A simulation beside its prediction.
pub struct Outcome {
    pub sim: SimResult,
    pub cmp: Comparison,
    pub rep: analyze::Report,
    /// Per-vehicle kurtosis growth factor ([`tail_growth`]).
    pub growth: Vec<f64>,
}

/// Simulation and comparison, for reuse (benchmarks).
pub fn simulate_and_compare(s: &Scenario, runs: usize, keep: usize, bar: &ProgressBar) -> Outcome {
    let platoon = s.platoon();
    // The prediction and the fourth-moment radii are single-threaded: run them beside the
    // (parallel) simulation rather than after it.
    let (sim, prepared) = rayon::join(
        || simulate(s, runs, keep, &|d| bar.set_position(d as u64)),
        || Prediction::of(s, &platoon),
    );
    prepared.compare(sim)
}

/// Everything the comparison needs from the theory: the analysis, the Lemma 2 curves and
/// the kurtosis growth per vehicle.
pub struct Prediction {
    rep: analyze::Report,
    pred: platoon_mss::Moments,
    growth: Vec<f64>,
}

impl Prediction {
    pub fn of(s: &Scenario, platoon: &platoon_mss::Platoon) -> Self {
        Self::with_leader(s, platoon, &s.leader_trajectory())
    }

    /// The prediction for a given leader trajectory `y0(k)` (a recorded one, for a leader
    /// driven by SUMO).
    pub fn with_leader(s: &Scenario, platoon: &platoon_mss::Platoon, y0: &[f64]) -> Self {
        let (mut rep, an, st) = analyze::report(s);
        let pred = predict(platoon, y0, &|_| {}).expect("checked by check_sampling");
        let r2: Vec<_> = an.vehicles.iter().map(|v| v.rho_second_moment).collect();
        let r4 = platoon_mss::fourth_moment_radii(platoon);
        for (v, r) in rep.vehicles.iter_mut().zip(&r4) {
            v.rho_fourth_moment = *r;
        }
        let nonzero: Vec<bool> = st
            .variance
            .iter()
            .map(|v| v.is_some_and(|x| x > 0.0))
            .collect();
        let growth = tail_growth(&r2, &r4, &nonzero);
        Self { rep, pred, growth }
    }

    pub fn mean(&self, k: usize, i: usize) -> f64 {
        self.pred.mean(k, i)
    }

    pub fn variance(&self, k: usize, i: usize) -> f64 {
        self.pred.variance(k, i)
    }

    /// The simulated statistics (linear model or SUMO) against this prediction.
    pub fn compare(self, sim: SimResult) -> Outcome {
        let cmp = compare(
            &sim,
            &|k, i| self.pred.mean(k, i),
            &|k, i| self.pred.variance(k, i),
            &self.growth,
        );
        Outcome {
            sim,
            cmp,
            rep: self.rep,
            growth: self.growth,
        }
    }
}

/// Writes stats.csv, trajectories.csv (when runs were kept), analysis.json, summary.json and
/// report.html for an outcome; `extra` are broken assumptions found while running.
pub fn write_outputs(out: &Path, s: &Scenario, o: &Outcome, extra: Vec<String>) -> Result<Summary> {
    let Outcome {
        sim,
        cmp,
        rep,
        growth,
    } = o;
    write_stats(out, cmp)?;
    if !sim.trajectories.is_empty() {
        write_trajectories(out, sim)?;
    }
    let mut assumptions = broken_assumptions(s, rep);
    assumptions.extend(extra);
    let summary = Summary {
        name: s.name.clone(),
        runs: sim.runs,
        seed: s.seed,
        steps: cmp.steps,
        step_length: s.step_length,
        channel_model: s.channel.name().to_string(),
        verdict: rep.verdict.to_string(),
        mean_coverage: cmp.mean_coverage,
        variance_coverage: cmp.variance_coverage,
        conclusion: cmp.sentence(),
        confirmed: cmp.confirmed,
        tail_limited_fraction: cmp.tail_limited_fraction,
        confidence: 0.99,
        mean_floor: MEAN_FLOOR,
        variance_floor: VARIANCE_FLOOR,
        vehicles: cmp
            .per_vehicle
            .iter()
            .map(|v| VehicleSummary {
                coverage: v.clone(),
                kurtosis_growth: growth[v.index - 1],
            })
            .collect(),
        assumptions,
    };
    write_atomic(out, "analysis.json", |w| {
        serde_json::to_writer_pretty(&mut *w, rep).map_err(std::io::Error::other)
    })?;
    write_atomic(out, "summary.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &summary).map_err(std::io::Error::other)
    })?;
    super::report::run(out)?;
    Ok(summary)
}

/// `simulate` needs the checks of [`check_sampling`] and a leader it can compute.
pub fn check_runs(s: &Scenario, runs: usize) -> Result<()> {
    check_sampling(s, runs)?;
    if matches!(s.leader, platoon_scenario::Leader::Sumo { .. }) {
        return Err(InputError(format!(
            "{}: the leader is driven by SUMO (leader.driven_by = \"sumo\"): only `platoon cosim` can run it",
            s.path.display()
        ))
        .into());
    }
    Ok(())
}

/// The checks `simulate` and `cosim` share: enough runs, and a channel model that samples.
pub fn check_sampling(s: &Scenario, runs: usize) -> Result<()> {
    if runs < 2 {
        return Err(InputError(format!(
            "--runs must be at least 2 (a variance needs two runs), got {runs}"
        ))
        .into());
    }
    if !s.channel.can_sample() {
        return Err(InputError(format!(
            "{}: channel model \"{}\" declares P_Theta but has no sampler; use independent, common-shock, gilbert-elliott, markov or distance to simulate",
            s.path.display(),
            s.channel.name()
        ))
        .into());
    }
    platoon_mss::check_predictable(&s.platoon())
        .map_err(|e| InputError(format!("{}: {e}", s.path.display())))?;
    Ok(())
}

pub fn run(s: &Scenario, runs: usize, seed: Option<u64>, keep: usize, out: &Path) -> Result<()> {
    check_runs(s, runs)?;
    let mut s = s.clone();
    if let Some(seed) = seed {
        s.seed = seed;
    }
    let keep = keep.min(runs);
    ensure_dir(out)?;
    let bar = progress_bar(runs, "simulate");
    let started = std::time::Instant::now();
    let outcome = simulate_and_compare(&s, runs, keep, &bar);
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
    Ok(())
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
