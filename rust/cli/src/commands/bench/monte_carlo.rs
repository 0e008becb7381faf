//! `platoon bench --only monte-carlo`.

use super::*;

/// Monte Carlo: the simulation engine, and the whole `platoon simulate` process (analysis,
/// prediction, statistics, report), each against the numpy script vectorised over runs
/// (`tools/numpy_mc_baseline.py`) on the same work: 10,000 runs x 10 vehicles x 401 steps.
pub(super) fn monte_carlo(rows: &mut Vec<Row>, reps: usize) -> Result<()> {
    let root = crate::output::project_root();
    let file = root.join("sumo_scenarios/paper/homogeneous-p090.toml");
    let text = std::fs::read_to_string(&file)?.replace("steps = 200", "steps = 400");
    let tmp = std::env::temp_dir().join(format!("platoon-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let scenario_file = tmp.join("homogeneous-p090-400.toml");
    std::fs::write(&scenario_file, &text)?;
    let s = platoon_scenario::Scenario::parse(&text, &scenario_file)?;
    let runs = 10_000;
    let work = (runs * (s.steps + 1) * s.vehicles.len()) as f64;
    let engine = time(reps, || platoon_sim::simulate(&s, runs, 0, &|_| {}));
    // The calibrated test on the same runs (platoon_sim::check), against the engine's time.
    let sim = platoon_sim::simulate(&s, runs, 0, &|_| {});
    let pred = platoon_mss::predict(&s.platoon(), &s.leader_trajectory(), &|_| {})?;
    let n = s.vehicles.len();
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
        "calibrated test at R = 10,000, 10 vehicles, 401 steps: {:.3} s, {:.0}% of the simulation's {:.3} s ({} resamples of {} groups)",
        test,
        100.0 * test / engine,
        engine,
        platoon_sim::check::REPLICATES,
        sim.groups.groups
    );
    rows.push(Row {
        what: "calibrated test vs the simulation it tests (s)".into(),
        n: 10,
        structured_s: test,
        dense_s: Some(engine),
        speedup: Some(engine / test),
    });
    let whole = time(reps, || {
        std::process::Command::new(std::env::current_exe().expect("own path"))
            .args([
                "simulate",
                scenario_file.to_str().unwrap(),
                "--runs",
                "10000",
                "--out",
                tmp.join("sim").to_str().unwrap(),
            ])
            .output()
            .expect("platoon simulate runs")
    });
    // The numpy script in both of its styles (tools/numpy_mc_baseline.py): tuned, with
    // in-place operations, and plain, the equations as they read.
    for style in ["tuned", "plain"] {
        let (mut np_engine, mut np_whole) = (None, None);
        if let Some(py) = venv_python() {
            let script = root.join("tools/numpy_mc_baseline.py");
            let mut inner = Vec::new();
            let w = time(reps, || {
                let o = std::process::Command::new(&py)
                    .args([
                        script.to_str().unwrap(),
                        scenario_file.to_str().unwrap(),
                        "--runs",
                        "10000",
                        "--style",
                        style,
                    ])
                    .output()
                    .expect("numpy baseline runs");
                if let Ok(v) = serde_json::from_slice::<serde_json::Value>(&o.stdout) {
                    inner.push(v["seconds"].as_f64().unwrap_or(f64::NAN));
                }
            });
            inner.sort_by(f64::total_cmp);
            np_engine = inner.get(inner.len() / 2).copied();
            np_whole = Some(w);
        }
        println!(
            "Monte Carlo, homogeneous 10 vehicles, 10,000 runs x 401 steps: engine {:.1} M vehicle-steps/s, numpy ({style}) {} M vehicle-steps/s",
            work / engine / 1e6,
            np_engine.map_or("-".to_string(), |t| format!("{:.1}", work / t / 1e6))
        );
        rows.push(Row {
            what: format!("Monte Carlo engine vs numpy loop, {style} (s)"),
            n: 10,
            structured_s: engine,
            dense_s: np_engine,
            speedup: np_engine.map(|t| t / engine),
        });
        rows.push(Row {
            what: format!("whole simulate process vs numpy script, {style} (s)"),
            n: 10,
            structured_s: whole,
            dense_s: np_whole,
            speedup: np_whole.map(|t| t / whole),
        });
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(())
}
