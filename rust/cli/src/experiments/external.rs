//! The experiments whose losses come from outside the controller's draws: ns-3 in the bridge,
//! or a replayed trace (docs/ns3.md). Their runs are checked before they start, the theory's
//! chain is fitted after them (or named by `channels.calibration`), and `simulate` replays a
//! trace on the linear model.

use super::*;

/// `simulate` on a replayed trace (`[channels] model = "trace"`): run `r` takes the trace's
/// `r`-th piece ([`platoon_scenario::Replay`]). As in a co-simulation, a Gilbert–Elliott chain
/// per link is fitted to the first half of the runs (`fit.toml`, `fit.json`, `traces.csv` for
/// the report's channel section), and the runs of the other half are simulated on their
/// replayed outcomes and tested against the fitted chain's prediction.
pub(super) fn simulate_trace(
    s: &Scenario,
    replay: &platoon_scenario::Replay,
    runs: usize,
    keep: usize,
    alpha: f64,
    out: &Path,
) -> Result<Summary> {
    check_split(s, runs)?;
    check_alpha(alpha)?;
    ensure_dir(out)?;
    let mut beacons = Vec::with_capacity(runs * (s.steps + 1) * s.vehicles.len());
    for r in 0..runs as u64 {
        for k in 0..=s.steps {
            let l = replay
                .outcomes(r, k)
                .expect("validated: every run holds the steps");
            platoon_cosim::channel::push_beacons(&mut beacons, r, k as u64, &l);
        }
    }
    let which = replay.describe(runs);
    eprintln!("{}: {which}", s.name);
    let (fitted, fit) = fit_external(s, &beacons, out, "simulate")?;
    for line in fit.summary() {
        eprintln!("{}: {line}", s.name);
    }
    let tested = &fit.test_runs;
    crate::files::check_memory(&fitted, tested.len(), keep, false)?;
    let keep = keep.min(tested.len());
    let bar = progress_bar(tested.len(), "simulate");
    let given = platoon_sim::Given {
        replay,
        runs: tested,
    };
    let outcome =
        platoon_experiment::simulate_and_compare_given(&fitted, given, keep, alpha, &|d| {
            bar.set_position(d as u64)
        });
    bar.finish_and_clear();
    remove_stale(out, &LEADER_FILES);
    let note = format!(
        "The losses are replayed: {which}. The chain the prediction is from was fitted to runs {:?} (fit.toml); runs {:?} are simulated on their replayed outcomes and tested.",
        fit.fit_runs, fit.test_runs
    );
    let summary = write_outputs(out, &fitted, &outcome, vec![note], None)?;
    eprintln!(
        "{}: {} on the replayed trace — mean coverage {:.4}, variance coverage {:.4}; {} runs tested; wrote {}",
        s.name,
        summary.conclusion,
        summary.mean_coverage,
        summary.variance_coverage,
        tested.len(),
        out.join("report.html").display()
    );
    Ok(summary)
}

/// The losses of an ensemble on ns-3 or a replayed trace: `traces.csv` (every beacon), the
/// chains fitted on the first half of the runs (`fit.toml`, `fit.json`), and the scenario with
/// them in place of the external channel, which the theory predicts from (`verb`, the command,
/// is named in `fit.toml`). A link that never delivered has no chain: `fit.json` and a report
/// of the channel alone say so, and the error names it.
pub(super) fn fit_external(
    s: &Scenario,
    beacons: &[platoon_cosim::channel::Beacon],
    out: &Path,
    verb: &str,
) -> Result<(Scenario, platoon_cosim::channel::ChannelFit)> {
    let calibrated = s.calibrated();
    let given = calibrated
        .as_ref()
        .map(|(_, chains)| (&**s.calibration.as_ref().expect("calibrated"), &chains[..]));
    let fit = fit_files(&s.name, beacons, s.vehicles.len(), given, None, out)?;
    if let Some((fitted, _)) = calibrated {
        let cal = s.calibration.as_ref().expect("calibrated");
        write_atomic(out, "fit.toml", |w| {
            writeln!(
                w,
                "# The calibration's chains (channels.calibration = {}), which every run here is tested against.",
                cal.file.display()
            )?;
            w.write_all(cal.table.as_bytes())
        })?;
        return Ok((fitted, fit));
    }
    let fitted = s.with_channels(&fit.table).with_context(|| {
        format!(
            "{}: the fitted chain is not a valid [channels] table",
            s.name
        )
    })?;
    write_fit_toml(out, verb, &fit)?;
    Ok((fitted, fit))
}

/// [`fit_external`] for a look-ahead platoon on ns-3: a chain per link of the platoon (link
/// `ℓ` numbered in the platoon's order, [`platoon_cosim::channel::push_link_beacons`]).
pub(super) fn fit_lookahead(
    s: &platoon_scenario::LookAheadScenario,
    beacons: &[platoon_cosim::channel::Beacon],
    out: &Path,
    verb: &str,
) -> Result<(
    platoon_scenario::LookAheadScenario,
    platoon_cosim::channel::ChannelFit,
)> {
    let ends: Vec<(usize, usize)> = s
        .followers
        .iter()
        .flat_map(|f| f.links.iter().map(|l| (f.index, l.sender)))
        .collect();
    let fit = fit_files(&s.name, beacons, ends.len(), None, Some(ends), out)?;
    let fitted = s.with_channels(&fit.table).with_context(|| {
        format!(
            "{}: the fitted chains are not a valid [channels] table",
            s.name
        )
    })?;
    write_fit_toml(out, verb, &fit)?;
    Ok((fitted, fit))
}

/// `fit.toml`: the fitted chains' `[channels]` table, with where they come from.
fn write_fit_toml(out: &Path, verb: &str, fit: &platoon_cosim::channel::ChannelFit) -> Result<()> {
    write_atomic(out, "fit.toml", |w| {
        writeln!(
            w,
            "# Gilbert–Elliott chains fitted by `platoon {verb}` to the losses in traces.csv, runs {:?},\n# one per link; include in a scenario as its [channels] table.",
            fit.fit_runs
        )?;
        w.write_all(fit.table.as_bytes())
    })
}

/// The fit of `links` links to the beacons, and its files: `traces.csv`, `fit.json`; with
/// `given` (a calibration and its chains), the chains are those and every run is tested. A
/// link that never delivered: a report of the channel alone, and the error naming it.
fn fit_files(
    name: &str,
    beacons: &[platoon_cosim::channel::Beacon],
    links: usize,
    given: Option<(
        &platoon_scenario::Calibration,
        &[platoon_cosim::channel::GivenChain],
    )>,
    ends: Option<Vec<(usize, usize)>>,
    out: &Path,
) -> Result<platoon_cosim::channel::ChannelFit> {
    use platoon_cosim::channel;
    // The same words whether ns-3 or a replayed trace gave the losses: replaying an ns-3
    // run's trace gives that run's files byte for byte (docs/ns3.md).
    let losses = "the losses in traces.csv";
    write_atomic(out, "traces.csv", |w| {
        w.write_all(channel::traces_csv(beacons).as_bytes())
    })?;
    let fit = match given {
        None => channel::fit(beacons, links),
        Some((_, chains)) => channel::fit_calibrated(beacons, links, chains),
    }
    .map_err(|e| {
        anyhow::anyhow!(
            "{name}: {e}; every beacon is in {}",
            out.join("traces.csv").display()
        )
    })?;
    let fit = channel::ChannelFit { ends, ..fit };
    let bins = |b: &[channel::Bin]| -> Vec<serde_json::Value> {
        b.iter()
            .map(|b| serde_json::json!({"lo": b.lo, "hi": b.hi, "beacons": b.beacons, "lost": b.lost}))
            .collect()
    };
    write_atomic(out, "fit.json", |w| {
        let links: Vec<serde_json::Value> = fit
            .links
            .iter()
            .map(|l| {
                let mut link = serde_json::json!({
                    "link": l.link,
                    "model": l.how,
                    "beacons": l.beacons,
                    "received": l.received,
                    "transition": l.chain.transition,
                    "loss": l.chain.loss,
                    "intervals_95": l.intervals.as_ref().map(|iv| {
                        let one = |i: &platoon_fit::Interval| serde_json::json!([i.low, i.high]);
                        serde_json::json!({
                            "p_good_to_bad": one(&iv[0]),
                            "p_bad_to_good": one(&iv[1]),
                            "loss_good": one(&iv[2]),
                            "loss_bad": one(&iv[3]),
                        })
                    }),
                    "log_likelihood": l.chain.log_likelihood.is_finite().then_some(l.chain.log_likelihood),
                    "observed_mean_loss_run": l.mean_loss_run.is_finite().then_some(l.mean_loss_run),
                    "observed_mean_reception_run": l.mean_reception_run.is_finite().then_some(l.mean_reception_run),
                });
                // A look-ahead link names its vehicles (the paper's link i is i's from i − 1).
                if fit.ends.is_some() {
                    let (to, from) = fit.ends_of(l.link);
                    link["receiver"] = to.into();
                    link["sender"] = from.into();
                }
                link
            })
            .collect();
        serde_json::to_writer_pretty(
            &mut *w,
            &serde_json::json!({
                "what": match given.map(|(c, _)| c) {
                    None => format!("the chains the prediction is from: one Gilbert-Elliott chain per link, fitted by maximum likelihood to {losses}, runs fit_runs; the calibrated test is on test_runs"),
                    Some(_) => format!("the chains the prediction is from: those of the calibration, an earlier ensemble's fit; the calibrated test is on every run here, test_runs, whose losses are {losses}"),
                },
                "calibration": given.map(|(c, _)| c.file.display().to_string()),
                "never_received": fit.never,
                "fit_runs": fit.fit_runs,
                "test_runs": fit.test_runs,
                "links": links,
                "adjacent_loss_correlation": {
                    "mean": fit.mean_adjacent_correlation.is_finite().then_some(fit.mean_adjacent_correlation),
                    "largest": fit.max_adjacent_correlation.is_finite().then_some(fit.max_adjacent_correlation),
                    "per_pair": fit.adjacent_correlation.iter().map(|c| c.is_finite().then_some(*c)).collect::<Vec<_>>(),
                },
                "loss_runs": {
                    "what": "loss-run lengths r = 1, 2, ...: observed, the number of runs of exactly r losses in the test runs (every link); model, Pr(length = r) under the fitted chains",
                    "observed": fit.observed_loss_runs,
                    "model": fit.model_loss_runs,
                },
                "loss_by_distance_m": bins(&fit.loss_by_distance),
                "loss_by_step": bins(&fit.loss_by_step),
            }),
        )?;
        writeln!(w)
    })?;
    if let Some(why) = fit.never_sentence() {
        // No chain, so no prediction: the files of one are not left from an earlier run, and
        // the report is the channel's alone, saying why.
        remove_stale(out, &OUTCOME_FILES);
        remove_stale(out, &["fit.toml"]);
        platoon_report::write_channel_report(out, name, &why)?;
        return Err(anyhow::anyhow!(
            "{name}: {why}. {} says so; every beacon is in {}",
            out.join("report.html").display(),
            out.join("traces.csv").display()
        ));
    }
    Ok(fit)
}

/// An ns-3 channel, or a replayed trace, is refused before anything starts when the runs
/// cannot be split into a fit half and a test half; a trace when it holds fewer runs than
/// asked; ns-3 when the bridge's Python has no ns-3 (found without importing it: the import
/// itself takes cppyy 17–19 s, paid once per worker when the runs start).
pub(super) fn check_external(s: &Scenario, runs: usize, python: &Path) -> Result<()> {
    check_split(s, runs)?;
    if s.ns3.is_none() {
        return Ok(());
    }
    check_ns3_python(&s.path, python)
}

/// [`check_external`] for a look-ahead platoon on ns-3: runs for a fit half and a test half,
/// and a Python with ns-3.
pub(super) fn check_ns3(path: &Path, runs: usize, python: &Path) -> Result<()> {
    if runs < 4 {
        return Err(InputError(format!(
            "{}: --runs {runs}: channels.model = \"ns3\" needs at least 4 runs: one half fits the chains the theory predicts from, and the other, at least 2 runs for a variance, tests them",
            path.display()
        ))
        .into());
    }
    check_ns3_python(path, python)
}

fn check_ns3_python(path: &Path, python: &Path) -> Result<()> {
    let found = std::process::Command::new(python)
        .args([
            "-c",
            "import importlib.util as u, sys; sys.exit(0 if u.find_spec('ns') and u.find_spec('cppyy') else 3)",
        ])
        .status()
        .is_ok_and(|st| st.success());
    if !found {
        return Err(InputError(format!(
            "{}: channels.model = \"ns3\", but {} has no ns-3 (the ns3 wheel with cppyy); run `bash tools/setup-venv.sh --with-ns3` (tests/run.sh does), which installs it",
            path.display(),
            python.display()
        ))
        .into());
    }
    Ok(())
}

/// The runs of an external channel split into a fit half and a test half, and a trace that
/// holds as many runs as asked.
fn check_split(s: &Scenario, runs: usize) -> Result<()> {
    if s.calibration.is_some() && runs < 2 {
        return Err(InputError(format!(
            "{}: --runs {runs}: an ensemble tested against channels.calibration needs at least 2 runs, for a variance",
            s.path.display()
        ))
        .into());
    }
    if s.calibration.is_none() && runs < 4 {
        return Err(InputError(format!(
            "{}: --runs {runs}: channels.model = \"{}\" needs at least 4 runs: one half fits the chain the theory predicts from, and the other, at least 2 runs for a variance, tests it",
            s.path.display(),
            if s.ns3.is_some() { "ns3" } else { "trace" }
        ))
        .into());
    }
    if let Some(r) = &s.replay {
        if runs > r.runs() {
            return Err(InputError(format!(
                "{}: channels.file: the trace {} holds {} {}, and --runs {runs} asks for more (run r replays the trace's r-th {})",
                s.path.display(),
                r.file.display(),
                r.runs(),
                match (r.segmented(), r.runs()) {
                    (true, 1) => "segment of the scenario's steps",
                    (true, _) => "segments of the scenario's steps",
                    (false, 1) => "run",
                    (false, _) => "runs",
                },
                if r.segmented() { "segment" } else { "run" },
            ))
            .into());
        }
    }
    Ok(())
}
