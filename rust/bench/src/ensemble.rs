//! `platoon bench --only ensemble`: whole co-simulated ensembles, the figure a user compares
//! when choosing a tool. R runs of the 11-vehicle paper platoon on the straight road and of
//! the motorway scene (6 vehicles, background traffic, limits on), timed end to end, in
//! run-steps and vehicle-steps per second:
//!
//! 1. this project unbatched (`platoon cosim --batch 1 --workers 1`: every run alone in its SUMO
//!    of a worker bridge);
//! 2. this project batched (the default `--batch`: about 1,000 vehicles per SUMO), one worker,
//!    and with as many workers as cores;
//! 3. a TraCI ensemble that reuses one `sumo` through `traci.load` with subscriptions;
//! 4. an in-process libsumo ensemble with the control law in Python, one run after another
//!    (`tools/cosim_baselines.py --runs R`);
//! 5. SUMO's floor: the same batches of copies in one SUMO, and per step only one `setSpeed`,
//!    `getDistance` and `getSpeed` per vehicle and `simulationStep` (`--loop floor --batch B`):
//!    what any design that commands and reads every vehicle through libsumo pays at least.
//!
//! Every row is also given as a fraction of the floor (the floor's seconds over the row's), and
//! the batched one-worker run's `timing.json` says where its bridge step goes, phase by phase.
//! The baselines use one core; this project's one-worker figures are the per-core comparison.
//! On the straight road the quick rows (batched, in-process, floor) are the median of three
//! rounds run in turn (one with `--quick`), because this shared machine drifts by up to 2×
//! over minutes and one round of each can land in different phases of it.

use super::*;

pub(super) fn ensemble(rows: &mut Vec<Row>, runs: usize, reps: usize) -> Result<()> {
    let root = crate::project_root();
    let py = venv_python()?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    // The straight road's quick rows (a few seconds each) are the median of `reps` rounds,
    // interleaved so that the machine's drift hits every row alike; the slow ones (the
    // unbatched and TraCI rows, the motorway: up to a minute each) run once.
    for (name, file, reps) in [
        (
            "straight road",
            "sumo_scenarios/straight/straight.toml",
            reps,
        ),
        (
            "motorway with traffic",
            "sumo_scenarios/motorway/motorway.toml",
            1,
        ),
    ] {
        scene(rows, runs, cores, &py, &root.join(file), name, reps)?;
    }
    Ok(())
}

fn scene(
    rows: &mut Vec<Row>,
    runs: usize,
    cores: usize,
    py: &std::path::Path,
    scene: &std::path::Path,
    name: &str,
    reps: usize,
) -> Result<()> {
    let root = crate::project_root();
    let s = platoon_scenario::Scenario::load(scene)?;
    let (steps, vehicles) = (s.steps, s.vehicles.len() + 1);
    let batch = platoon_cosim::pool::default_batch(
        vehicles + platoon_scenario::background_per_copy(&s),
        runs,
    );
    let tmp = std::env::temp_dir().join(format!("platoon-bench-ensemble-{}", std::process::id()));
    let exe = crate::platoon_exe()?;
    // Wall clock of a command from start to end; an error naming it when it fails.
    let timed = |mut cmd: std::process::Command, what: &str| -> Result<f64> {
        let started = std::time::Instant::now();
        run_checked(&format!("{what} ({name})"), &mut cmd)?;
        Ok(started.elapsed().as_secs_f64())
    };
    // This project, end to end: the process, its bridges, every run, the files written.
    let ours = |workers: usize, batch: usize| -> Result<f64> {
        let mut cmd = std::process::Command::new(&exe);
        cmd.arg("cosim")
            .arg(scene)
            .args(["--runs", &runs.to_string()])
            .args(["--workers", &workers.to_string()])
            .args(["--batch", &batch.to_string(), "--out"])
            .arg(tmp.join(format!("w{workers}-b{batch}")));
        timed(
            cmd,
            &format!("platoon cosim, {workers} workers, batches of {batch}"),
        )
    };
    let baseline = |lp: &str| -> Result<f64> {
        let mut cmd = std::process::Command::new(py);
        cmd.arg(root.join("tools/cosim_baselines.py"))
            .arg(scene)
            .args(["--loop", lp, "--runs", &runs.to_string()])
            .args(["--batch", &batch.to_string()]);
        timed(cmd, &format!("tools/cosim_baselines.py --loop {lp}"))
    };
    // `sumo.traffic = "same"` with background traffic runs every run alone whatever `--batch`
    // says (`platoon cosim` tells why): the rows say so rather than name batches never made.
    let alone = s
        .sumo
        .as_ref()
        .is_some_and(|x| x.traffic == platoon_scenario::Traffic::Same)
        && platoon_scenario::background_per_copy(&s) > 0;
    let batched = if alone {
        format!("--batch {batch}, run alone (same traffic)")
    } else {
        format!("batches of {batch}")
    };
    let unbatched = ours(1, 1)?;
    let traci = baseline("traci-subscribe")?;
    // The quick rows, round by round: batched on 1 worker and on every core, in-process, floor.
    let mut quick: [Vec<f64>; 4] = Default::default();
    for _ in 0..reps.max(1) {
        quick[0].push(ours(1, batch)?);
        quick[1].push(ours(cores, batch)?);
        quick[2].push(baseline("libsumo")?);
        quick[3].push(baseline("floor")?);
    }
    let [one, every, inproc, fl] = quick.map(|mut t| {
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    });
    let measured = [
        ("this project unbatched, 1 worker".to_string(), unbatched),
        (format!("this project, {batched}, 1 worker"), one),
        (format!("this project, {batched}, {cores} workers"), every),
        (
            "TraCI ensemble (traci.load, subscriptions)".to_string(),
            traci,
        ),
        (
            "in-process libsumo ensemble, law in Python".to_string(),
            inproc,
        ),
        (
            format!("SUMO's floor: set, step, get, batches of {batch}"),
            fl,
        ),
    ];
    let phases = phases(&tmp.join(format!("w1-b{batch}")).join("timing.json"));
    let _ = std::fs::remove_dir_all(&tmp);
    let run_steps = (runs * steps) as f64;
    let how = if reps > 1 {
        format!("; batched, in-process and floor rows the median of {reps} interleaved rounds")
    } else {
        String::new()
    };
    println!(
        "ensemble, {name}: {runs} runs x {steps} steps of {vehicles} vehicles, wall clock from start to end{how}"
    );
    println!(
        "{:<62} {:>9} {:>16} {:>18} {:>9}",
        "", "seconds", "run-steps/s", "vehicle-steps/s", "of floor"
    );
    let floor = measured[5].1;
    for (what, t) in &measured {
        println!(
            "{what:<62} {t:>9.2} {:>16.0} {:>18.0} {:>8.0}%",
            run_steps / t,
            run_steps * vehicles as f64 / t,
            100.0 * floor / t
        );
    }
    if let Some(p) = &phases {
        println!(
            "  where the batched bridge step goes (1 worker, median per step of a batch): {p}"
        );
    }
    // Per core: this project's one-worker figures against the one-core baselines and each
    // other (`speedup` = baseline seconds / ours).
    for (ours_at, base_at, what) in [
        (1, 0, "batched vs unbatched"),
        (1, 3, "batched vs TraCI ensemble"),
        (1, 4, "batched vs in-process libsumo ensemble"),
        (0, 3, "unbatched vs TraCI ensemble"),
    ] {
        rows.push(Row::vs(
            format!("ensemble of {runs}, {name}, 1 worker, {what} (s)"),
            vehicles,
            measured[ours_at].1,
            measured[base_at].1,
        ));
    }
    // Against the floor: the "speed-up" is the fraction of SUMO's floor reached.
    for (at, what) in [
        (1, "this project batched, 1 worker"),
        (2, "this project batched, every worker"),
        (4, "in-process libsumo ensemble"),
    ] {
        rows.push(Row::vs(
            format!(
                "ensemble of {runs}, {name}, fraction of SUMO's set/get/step floor: {what} (s)"
            ),
            vehicles,
            measured[at].1,
            floor,
        ));
    }
    Ok(())
}

/// The median of every phase in a `timing.json` (`TimingSummary::phases_us`), as one line;
/// `None` when the file or the phases are not there.
fn phases(file: &std::path::Path) -> Option<String> {
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(file).ok()?).ok()?;
    phases_of(&t)
}

/// [`phases`] of a `timing.json` already read.
pub(super) fn phases_of(t: &serde_json::Value) -> Option<String> {
    let p = t["phases_us"].as_object()?;
    let order = ["apply", "step", "events", "read", "encode"];
    let parts: Vec<String> = order
        .iter()
        .filter_map(|k| {
            Some(format!(
                "{k} {:.2} ms",
                p.get(*k)?["median"].as_f64()? / 1e3
            ))
        })
        .collect();
    let rt = t["round_trip_us"]["median"].as_f64()?;
    (!parts.is_empty()).then(|| {
        format!(
            "{}; round trip (where not overlapped) {:.2} ms",
            parts.join(", "),
            rt / 1e3
        )
    })
}
