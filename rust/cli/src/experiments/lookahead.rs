//! The look-ahead platoons' (Plexe's presets') Monte Carlo and co-simulation on SUMO's CC
//! model: [`simulate_lookahead`], [`cosim_lookahead`] and the rebuild of its recording.

use super::{
    bridge_python, check_alpha, plan, remove_stale, run_watched, said, scene_as_input, scene_of,
    write_timing, CosimArgs, FIT_FILES, LEADER_FILES,
};
use crate::files::progress_bar;
use crate::output::{ensure_dir, write_atomic};
use crate::InputError;
use anyhow::Result;
use platoon_cosim::compare;
use platoon_cosim::EnsembleOptions;
use platoon_experiment::Summary;
use std::path::Path;

/// The level, the kept runs (at most `runs`) and the predicted prefix of an ensemble of
/// `runs`, or bad input saying which is wrong: what `simulate` and `cosim` check first.
fn checked(
    s: &platoon_scenario::LookAheadScenario,
    runs: usize,
    keep: usize,
    alpha: f64,
) -> Result<(usize, platoon_experiment::budget::Prefix)> {
    check_alpha(alpha)?;
    let keep = keep.min(runs);
    let prefix = platoon_experiment::lookahead::check_runs(s, runs, keep)
        .map_err(|e| InputError(e.to_string()))?;
    Ok((keep, prefix))
}

/// `runs` Monte-Carlo runs of a look-ahead platoon (Plexe's presets; its seed) beside the
/// prediction, the first `keep` runs' trajectories kept, written to `out`: the files of
/// [`simulate`].
pub fn simulate_lookahead(
    s: &platoon_scenario::LookAheadScenario,
    runs: usize,
    keep: usize,
    alpha: f64,
    out: &Path,
) -> Result<Summary> {
    let (keep, prefix) = checked(s, runs, keep, alpha)?;
    if !prefix.complete() {
        eprintln!("{}: {}", s.name, prefix.sentence());
    }
    ensure_dir(out)?;
    let bar = progress_bar(runs, "simulate");
    let started = std::time::Instant::now();
    let outcome =
        platoon_experiment::lookahead::simulate_and_compare(s, prefix, runs, keep, alpha, &|d| {
            bar.set_position(d as u64)
        });
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    remove_stale(out, &LEADER_FILES);
    remove_stale(out, &FIT_FILES);
    let summary = crate::files::write_lookahead_outputs(out, s, &outcome, None)?;
    said(
        &summary,
        runs * outcome.cmp.steps * outcome.cmp.vehicles,
        seconds,
        out,
    );
    Ok(summary)
}

/// A co-simulated ensemble of a look-ahead platoon on SUMO's own CC model (`sumo.actuator =
/// "plexe"`, [`platoon_cosim::plexe`]): `runs` runs in batches per SUMO (`--batch`, the default
/// batch, or alone with `--keep-trajectories`' views), on local or external workers, recorded to
/// `out/cosim.mcap`, compared with the presets' prediction as `simulate` compares its runs,
/// with what SUMO did that the linear model does not (its caps) in the summary.
pub fn cosim_lookahead(
    s: &platoon_scenario::LookAheadScenario,
    runs: usize,
    keep: usize,
    alpha: f64,
    a: &CosimArgs,
    out: &Path,
) -> Result<Summary> {
    let (keep, mut prefix) = checked(s, runs, keep, alpha)?;
    let hint = " (docs/plexe.md: a scene for SUMO's CC model)";
    let sumo = scene_of(s.sumo.as_ref(), &s.path, hint)?;
    let python = bridge_python(a)?;
    if s.ns3.is_some() {
        super::external::check_ns3(&s.path, runs, &python)?;
    }
    let until = sumo.begin + s.steps as f64 * s.step_length;
    let background = platoon_scenario::background_vehicles(sumo, until)
        .unwrap_or(platoon_scenario::ASSUMED_BACKGROUND);
    let members = s.followers.len() + 1;
    ensure_dir(out)?;
    let o = EnsembleOptions {
        recording: out.join("cosim.mcap"),
        ..plan(
            &s.name, sumo, members, background, false, runs, keep, a, python,
        )?
    };
    let ensemble = run_watched(s, &o);
    let ensemble = scene_as_input(ensemble, &s.path)?;
    let all_runs = &ensemble.results;
    let failure = ensemble.failure.map(|e| e.to_string());
    let mut extra = Vec::new();
    if let Some(f) = &failure {
        extra.push(format!("A run failed and is left out of the statistics: {f}. {} runs completed and are compared here, of {runs} asked for", all_runs.len()));
    }
    // ns-3's losses: a chain per link fitted on one half of the runs (traces.csv, fit.toml,
    // fit.json); the other half is compared with its prediction.
    let fitted = match s.ns3.is_some() {
        false => None,
        true => {
            let beacons = platoon_cosim::channel::link_beacons(all_runs, &s.link_counts());
            let (fitted, fit) = super::external::fit_lookahead(s, &beacons, out, "cosim")?;
            for line in fit.summary() {
                eprintln!("{}: {line}", s.name);
            }
            let tested: Vec<_> = all_runs
                .iter()
                .filter(|r| fit.test_runs.contains(&r.run))
                .cloned()
                .collect();
            prefix = platoon_experiment::lookahead::check_runs(&fitted, tested.len(), 0)
                .map_err(|e| InputError(e.to_string()))?;
            extra.push(ns3_note(&fit));
            Some((fitted, tested))
        }
    };
    let (s, results) = match &fitted {
        None => (s, all_runs),
        Some((fitted, tested)) => (fitted, tested),
    };
    let mut rec = ensemble.recorder;
    // The ensemble's plots go in the recording before the files that point at it.
    // Every run's tracking errors beside the prediction (what `report --from-recording`
    // reads back), then the ensemble's plots.
    let record = |outcome: &platoon_experiment::lookahead::LookAheadOutcome| -> Result<()> {
        let point = |k: usize, i: usize| {
            if k >= outcome.cmp.steps || i >= outcome.cmp.vehicles {
                return (f64::NAN, f64::NAN); // beyond the predicted prefix
            }
            let p = outcome.cmp.at(k, i);
            (p.predicted_mean, p.predicted_variance)
        };
        for r in results {
            for (k, data) in compare::tracking_messages(r, &point) {
                rec.put_tracking(k, &data)?;
            }
        }
        rec.flush()?;
        compare::record_ensemble(rec, s, results, all_runs, &point)?;
        Ok(())
    };
    let summary = lookahead_cosim_outputs(
        out,
        s,
        prefix,
        results,
        keep,
        alpha,
        extra,
        fitted.is_none(),
        record,
    )?;
    let timing = compare::TimingSummary::of(all_runs, members);
    write_timing(out, timing.as_ref())?;
    eprintln!(
        "{}: {} — mean coverage {:.4}, variance coverage {:.4}; {} runs on SUMO's CC model; wrote {}",
        s.name,
        summary.conclusion,
        summary.mean_coverage,
        summary.variance_coverage,
        results.len(),
        out.join("report.html").display()
    );
    match failure {
        Some(f) => Err(anyhow::anyhow!(
            "{f}; the {} completed runs are kept in {}",
            results.len(),
            out.display()
        )),
        None => Ok(summary),
    }
}

/// The note of an ns-3 ensemble: which runs fitted the chains, which are tested.
fn ns3_note(fit: &platoon_cosim::channel::ChannelFit) -> String {
    // The halves are runs of consecutive ids, said as ranges.
    let runs = |r: &[u64]| match (r.first(), r.last()) {
        (Some(a), Some(b)) if (b - a) as usize + 1 == r.len() => format!("{a}..={b}"),
        _ => format!("{r:?}"),
    };
    format!(
        "The losses are ns-3's (802.11p in the bridge). The chains the prediction is from were fitted, one per link of the platoon, to runs {} (fit.toml, fit.json); runs {} are tested against them.",
        runs(&fit.fit_runs),
        runs(&fit.test_runs)
    )
}

/// The files of a co-simulated look-ahead ensemble from its completed runs (by
/// [`cosim_lookahead`], or read back from its recording by [`rebuild_cosim`]): those of
/// `simulate`, and `departures.json`; `extra` notes go in the summary, and `before_files` runs
/// on the outcome before any file is written. `stale_fit`: the channel's files of an earlier
/// ns-3 run in `out` are removed (the channel is the scenario's own).
#[allow(clippy::too_many_arguments)]
fn lookahead_cosim_outputs(
    out: &Path,
    s: &platoon_scenario::LookAheadScenario,
    prefix: platoon_experiment::budget::Prefix,
    results: &[platoon_cosim::RunResult],
    keep: usize,
    alpha: f64,
    extra: Vec<String>,
    stale_fit: bool,
    before_files: impl FnOnce(&platoon_experiment::lookahead::LookAheadOutcome) -> Result<()>,
) -> Result<Summary> {
    let n = s.followers.len();
    let (sim, no_data) = compare::statistics(results, s.steps + 1, n, keep, true);
    let prediction =
        platoon_experiment::lookahead::LookAheadPrediction::of(s, prefix).with_alpha(alpha);
    let outcome = prediction.compare(sim);
    let departures = compare::departures_summary(results);
    let mut notes = compare::departure_notes(&departures);
    if no_data > 0 {
        notes.push(format!("{no_data} (step, vehicle) points have fewer than two runs with data (members missing in SUMO): they have no simulated statistics"));
    }
    notes.extend(extra);
    before_files(&outcome)?;
    remove_stale(out, &LEADER_FILES);
    if stale_fit {
        remove_stale(out, &FIT_FILES);
    }
    let summary = crate::files::write_lookahead_outputs(
        out,
        s,
        &outcome,
        Some((
            departures,
            compare::linear_until(results, s.steps + 1),
            notes,
        )),
    )?;
    write_atomic(out, "departures.json", |w| {
        serde_json::to_writer_pretty(
            &mut *w,
            &serde_json::json!({
                "what": "per run, kind and member, each SUMO event that the linear model does not have, with its first step and the number of steps; on SUMO's CC model, clipped marks a follower that SUMO's caps (the vehicle type's accel, decel or top speed) may have bound; vehicle 0 is the leader",
                "events": compare::run_events(results),
            }),
        )?;
        writeln!(w)
    })?;
    Ok(summary)
}

/// `platoon report DIR` of a look-ahead co-simulation: its files rebuilt from the recording's
/// completed runs, as [`cosim_lookahead`] wrote them.
pub(super) fn rebuild(
    dir: &Path,
    la: &platoon_scenario::LookAheadScenario,
    recording: platoon_cosim::record::Recording,
    alpha: f64,
) -> Result<()> {
    let path = dir.join("cosim.mcap");
    let la = la.with_seed(recording.seed);
    // ns-3's losses: the fit on the first half of the runs again, from the recorded link
    // outcomes, and the other half compared with it, as `platoon cosim` did.
    let mut extra = Vec::new();
    let fitted = match la.ns3.is_some() {
        false => None,
        true => {
            let beacons = recording.link_beacons(la.steps + 1, &la.link_counts());
            let (fitted, fit) = super::external::fit_lookahead(&la, &beacons, dir, "cosim")?;
            extra.push(ns3_note(&fit));
            Some((fitted, fit.test_runs))
        }
    };
    let mut results = recording.completed_runs(la.steps + 1);
    let stale_fit = fitted.is_none();
    let la = match fitted {
        None => la,
        Some((fitted, test_runs)) => {
            results.retain(|r| test_runs.contains(&r.run));
            fitted
        }
    };
    if results.is_empty() {
        return Err(InputError(format!(
            "{}: no completed run in the recording",
            path.display()
        ))
        .into());
    }
    let prefix = platoon_experiment::lookahead::check_runs(&la, results.len(), 0)
        .map_err(|e| InputError(e.to_string()))?;
    let summary = lookahead_cosim_outputs(
        dir,
        &la,
        prefix,
        &results,
        0,
        alpha,
        extra,
        stale_fit,
        |_| Ok(()),
    )?;
    eprintln!(
        "{}: {} — rebuilt from {} ({} runs)",
        la.name,
        summary.conclusion,
        path.display(),
        results.len()
    );
    Ok(())
}
