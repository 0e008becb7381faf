//! `platoon bench --only ensemble`: whole co-simulated ensembles, the figure a user compares
//! when choosing a tool. R runs of the 11-vehicle paper platoon on the straight road, timed
//! end to end, in run-steps and vehicle-steps per second: this project (`platoon cosim`, one
//! worker bridge and the default number), a TraCI ensemble that reuses one `sumo` through
//! `traci.load` with subscriptions, and an in-process libsumo ensemble with the control law in
//! Python, one run after another (`tools/cosim_baselines.py --runs R`). The baselines use one
//! core; this project's one-worker figure is the per-core comparison.

use super::*;

pub(super) fn ensemble(rows: &mut Vec<Row>, runs: usize) -> Result<()> {
    let root = crate::output::project_root();
    let Some(py) = venv_python() else {
        eprintln!("ensemble: skipped (no .venv with the bridge)");
        return Ok(());
    };
    let scene = root.join("sumo_scenarios/straight/straight.toml");
    let s = platoon_scenario::Scenario::load(&scene)?;
    let (steps, vehicles) = (s.steps, s.vehicles.len() + 1);
    let tmp = std::env::temp_dir().join(format!("platoon-bench-ensemble-{}", std::process::id()));
    let exe = std::env::current_exe()?;
    // Wall clock of a command from start to end; `None` (with its error printed) on failure.
    let timed = |mut cmd: std::process::Command, what: &str| -> Option<f64> {
        let started = std::time::Instant::now();
        let o = cmd.output().ok()?;
        let t = started.elapsed().as_secs_f64();
        if !o.status.success() {
            eprintln!(
                "ensemble ({what}): {}",
                String::from_utf8_lossy(&o.stderr).trim()
            );
            return None;
        }
        Some(t)
    };
    // This project, end to end: the process, its bridges, every run, the files written.
    let ours = |workers: usize| -> Option<f64> {
        let mut cmd = std::process::Command::new(&exe);
        cmd.args(["cosim", scene.to_str()?, "--runs", &runs.to_string()])
            .args(["--workers", &workers.to_string(), "--out"])
            .arg(tmp.join(format!("w{workers}")));
        timed(cmd, &format!("{workers} workers"))
    };
    let baseline = |lp: &str| -> Option<f64> {
        let mut cmd = std::process::Command::new(&py);
        cmd.arg(root.join("tools/cosim_baselines.py")).args([
            scene.to_str()?,
            "--loop",
            lp,
            "--runs",
            &runs.to_string(),
        ]);
        timed(cmd, &format!("baseline {lp}"))
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let measured = [
        ("this project, 1 worker".to_string(), ours(1)),
        (format!("this project, {cores} workers"), ours(cores)),
        (
            "TraCI ensemble (traci.load, subscriptions)".to_string(),
            baseline("traci-subscribe"),
        ),
        (
            "in-process libsumo ensemble, law in Python".to_string(),
            baseline("libsumo"),
        ),
    ];
    let _ = std::fs::remove_dir_all(&tmp);
    let run_steps = (runs * steps) as f64;
    println!(
        "ensemble: {runs} runs x {steps} steps of {vehicles} vehicles on the straight road, wall clock from start to end"
    );
    println!(
        "{:<46} {:>9} {:>16} {:>18}",
        "", "seconds", "run-steps/s", "vehicle-steps/s"
    );
    for (what, t) in &measured {
        match t {
            Some(t) => println!(
                "{what:<46} {t:>9.2} {:>16.0} {:>18.0}",
                run_steps / t,
                run_steps * vehicles as f64 / t
            ),
            None => println!("{what:<46} {:>9}", "-"),
        }
    }
    let one = measured[0].1;
    for (i, what) in [(2, "TraCI ensemble"), (3, "in-process libsumo ensemble")] {
        if let Some(m) = one {
            let b = measured[i].1;
            rows.push(Row {
                what: format!("ensemble of {runs}, this project (1 worker) vs {what} (s)"),
                n: vehicles,
                structured_s: m,
                dense_s: b,
                speedup: b.map(|b| b / m),
            });
        }
    }
    Ok(())
}
