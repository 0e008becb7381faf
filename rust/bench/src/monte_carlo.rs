//! `platoon bench --only monte-carlo`.

use super::*;

/// Monte Carlo: the simulation engine, and the whole `platoon simulate` process (analysis,
/// prediction, statistics, report), each against the numpy script vectorised over runs
/// (`tools/numpy_mc_baseline.py`) on the same work: 10,000 runs x N vehicles x 401 steps of
/// `scenario` (default: the paper's homogeneous p = 0.9 example, `steps` doubled to 400). The
/// numpy script reads the same file; if it cannot, the bench fails with its error.
pub(super) fn monte_carlo(rows: &mut Vec<Row>, reps: usize, scenario: Option<&Path>) -> Result<()> {
    let root = crate::project_root();
    let default = root.join("sumo_scenarios/paper/homogeneous-p090.toml");
    let file = scenario.unwrap_or(&default);
    let mut text = std::fs::read_to_string(file)?;
    if scenario.is_none() {
        text = text.replace("steps = 200", "steps = 400");
    }
    let tmp = std::env::temp_dir().join(format!("platoon-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let scenario_file = tmp.join("monte-carlo.toml");
    std::fs::write(&scenario_file, &text)?;
    let s = platoon_scenario::Scenario::parse(&text, &scenario_file)?;
    let n = s.vehicles.len();
    let runs = 10_000;
    let work = (runs * (s.steps + 1) * n) as f64;
    let py = venv_python()?;
    let engine = time(reps, || platoon_sim::simulate(&s, runs, 0, &|_| {}));
    // The calibrated test on the same runs (platoon_sim::check), against the engine's time.
    let sim = platoon_sim::simulate(&s, runs, 0, &|_| {});
    let pred = platoon_mss::predict(&s.platoon(), &s.leader_trajectory(), &|_| {})?;
    let points = sim.steps * n;
    let mean: Vec<f64> = (0..points).map(|p| pred.mean(p / n, p % n)).collect();
    let variance: Vec<f64> = (0..points).map(|p| pred.variance(p / n, p % n)).collect();
    let upper = vec![false; points];
    let roundoff: Vec<_> = (0..points)
        .map(|p| platoon_sim::compare::Roundoff::of(pred.point(p / n, p % n)))
        .collect();
    let test = time(reps, || {
        platoon_sim::check::test(
            &sim.groups,
            &platoon_sim::check::Predictions {
                mean: &mean,
                variance: &variance,
                roundoff: &roundoff,
                upper: &upper,
            },
            0.05,
            1,
        )
    });
    println!(
        "calibrated test at R = 10,000, {n} vehicles, {} steps: {:.3} s, {:.0}% of the simulation's {:.3} s ({} resamples of {} groups)",
        s.steps + 1,
        test,
        100.0 * test / engine,
        engine,
        platoon_sim::check::REPLICATES,
        sim.groups.groups
    );
    rows.push(Row::vs(
        "calibrated test vs the simulation it tests (s)",
        n,
        test,
        engine,
    ));
    let mut whole_err = None;
    let whole = time(reps, || {
        let r = run_checked(
            "platoon simulate (this project's whole process)",
            std::process::Command::new(std::env::current_exe().expect("own path")).args([
                "simulate",
                scenario_file.to_str().unwrap(),
                "--runs",
                "10000",
                "--out",
                tmp.join("sim").to_str().unwrap(),
            ]),
        );
        if let Err(e) = r {
            whole_err = Some(e);
        }
    });
    if let Some(e) = whole_err {
        return Err(e);
    }
    // The numpy script in both of its styles (tools/numpy_mc_baseline.py): tuned, with
    // in-place operations, and plain, the equations as they read. Its own timing of the loop
    // is the engine's baseline, the process's wall clock the whole process's.
    let script = root.join("tools/numpy_mc_baseline.py");
    for style in ["tuned", "plain"] {
        let name = format!("numpy Monte Carlo ({style}), tools/numpy_mc_baseline.py");
        let mut inner = Vec::new();
        let mut failure = None;
        let np_whole = time(reps, || {
            let r = baseline_json(
                &name,
                std::process::Command::new(&py).args([
                    script.to_str().unwrap(),
                    scenario_file.to_str().unwrap(),
                    "--runs",
                    "10000",
                    "--style",
                    style,
                ]),
            )
            .and_then(|v| figure(&v, &["seconds"], &name));
            match r {
                Ok(t) => inner.push(t),
                Err(e) => failure = Some(e),
            }
        });
        if let Some(e) = failure {
            return Err(e);
        }
        inner.sort_by(f64::total_cmp);
        let np_engine = inner[inner.len() / 2];
        println!(
            "Monte Carlo, {n} vehicles, 10,000 runs x {} steps: engine {:.1} M vehicle-steps/s, numpy ({style}) {:.1} M vehicle-steps/s",
            s.steps + 1,
            work / engine / 1e6,
            work / np_engine / 1e6
        );
        rows.push(Row::vs(
            format!("Monte Carlo engine vs numpy loop, {style} (s)"),
            n,
            engine,
            np_engine,
        ));
        rows.push(Row::vs(
            format!("whole simulate process vs numpy script, {style} (s)"),
            n,
            whole,
            np_whole,
        ));
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(())
}
