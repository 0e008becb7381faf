//! `platoon bench --only cosim`: the co-simulation four ways.

use super::*;

/// The co-simulation run four ways on the same scene and control law (the straight road, the
/// paper's homogeneous platoon, `leader + N-1` followers): this project (`platoon cosim`, one
/// worker bridge over Zenoh; per step the bridge's round trip plus its SUMO step), and the
/// Python loops of `tools/cosim_baselines.py`: TraCI with one call per command and per read,
/// TraCI with subscriptions, and in-process libsumo with the control law in Python. Also the
/// round trip on Zenoh's low-latency transport against its default one, at 11 vehicles.
/// Every process must succeed and print its figures, or the bench fails naming it.
pub(super) fn cosim_four_ways(rows: &mut Vec<Row>, sizes: &[usize]) -> Result<()> {
    let root = crate::project_root();
    let py = venv_python()?;
    let tmp = std::env::temp_dir().join(format!("platoon-bench-cosim-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let base = std::fs::read_to_string(root.join("sumo_scenarios/straight/straight.toml"))?;
    let net = root
        .join("sumo_scenarios/straight/straight.net.xml")
        .canonicalize()?;
    let exe = crate::platoon_exe()?;
    let timing = |scene: &Path, name: &str, extra: &[&str]| -> Result<serde_json::Value> {
        let dir = tmp.join(name);
        run_checked(
            &format!("platoon cosim ({name})"),
            std::process::Command::new(&exe)
                .arg("cosim")
                .arg(scene)
                .args(["--runs", "3", "--workers", "1", "--out"])
                .arg(&dir)
                .args(extra),
        )?;
        let file = dir.join("timing.json");
        let text = std::fs::read_to_string(&file)
            .map_err(|e| anyhow::anyhow!("platoon cosim ({name}): no {}: {e}", file.display()))?;
        Ok(serde_json::from_str(&text)?)
    };
    let baseline = |scene: &Path, lp: &str, steps: usize| -> Result<serde_json::Value> {
        baseline_json(
            &format!("tools/cosim_baselines.py --loop {lp}"),
            std::process::Command::new(&py)
                .arg(root.join("tools/cosim_baselines.py"))
                .arg(scene)
                .args(["--loop", lp, "--steps", &steps.to_string()]),
        )
    };
    println!(
        "{:<10} {:>22} {:>22} {:>22} {:>22} {:>9} {:>9}",
        "vehicles",
        "this project [µs]",
        "TraCI [µs]",
        "TraCI subscr. [µs]",
        "libsumo loop [µs]",
        "vs TraCI",
        "/libsumo"
    );
    for &n in sizes {
        let steps = if n <= 11 {
            200
        } else if n <= 100 {
            100
        } else {
            40
        };
        let text = base
            .replace("count = 10", &format!("count = {}", n - 1))
            .replace(
                "depart_pos = 200.0",
                &format!("depart_pos = {}.0", 7 * n + 100),
            )
            .replace("steps = 200", &format!("steps = {steps}"))
            .replace(
                "net = \"straight.net.xml\"",
                &format!("net = {:?}", net.display().to_string()),
            );
        let scene = tmp.join(format!("straight-{n}.toml"));
        std::fs::write(&scene, text)?;
        let ours = timing(&scene, &format!("ours-{n}"), &[])?;
        let traci_steps = if n >= 1000 { 15 } else { steps };
        let mut loops = Vec::new();
        for lp in ["traci", "traci-subscribe", "libsumo"] {
            let k = if lp.starts_with("traci") {
                traci_steps
            } else {
                steps
            };
            loops.push((lp, baseline(&scene, lp, k)?));
        }
        let med = |(lp, v): &(&str, serde_json::Value), key: &str| {
            figure(v, &[key], &format!("tools/cosim_baselines.py --loop {lp}"))
        };
        let ours_name = format!("platoon cosim ({n} vehicles)");
        let ours_med = figure(&ours, &["step_us", "median"], &ours_name)?;
        let ours_p99 = figure(&ours, &["step_us", "p99"], &ours_name)?;
        let cell = |m: f64, p: f64| format!("{m:.0} (p99 {p:.0})");
        println!(
            "{:<10} {:>22} {:>22} {:>22} {:>22} {:>9} {:>9}",
            n,
            cell(ours_med, ours_p99),
            cell(med(&loops[0], "median_us")?, med(&loops[0], "p99_us")?),
            cell(med(&loops[1], "median_us")?, med(&loops[1], "p99_us")?),
            cell(med(&loops[2], "median_us")?, med(&loops[2], "p99_us")?),
            format!("{:.1}x", med(&loops[0], "median_us")? / ours_med),
            format!("{:.1}x", ours_med / med(&loops[2], "median_us")?),
        );
        for (lp, what) in [
            (0, "TraCI loop"),
            (1, "TraCI subscriptions"),
            (2, "in-process libsumo loop"),
        ] {
            rows.push(Row::vs(
                format!("cosim step, this project vs {what} (s)"),
                n,
                ours_med * 1e-6,
                med(&loops[lp], "median_us")? * 1e-6,
            ));
        }
        println!(
            "           this project: round trip {:.0} µs + SUMO step {:.0} µs (medians), {:.0} vehicle-steps/s; libsumo loop {:.0} vehicle-steps/s",
            figure(&ours, &["round_trip_us", "median"], &ours_name)?,
            figure(&ours, &["sumo_step_us", "median"], &ours_name)?,
            figure(&ours, &["vehicle_steps_per_second"], &ours_name)?,
            med(&loops[2], "vehicle_steps_per_second")?
        );
        if let Some(p) = super::ensemble::phases_of(&ours) {
            println!("           where the bridge step goes (medians per step): {p}");
        }
        if n == 11 {
            let plain = tmp.join("default-transport.json5");
            std::fs::write(
                &plain,
                r#"{ mode: "peer", scouting: { multicast: { enabled: false } }, listen: { endpoints: ["tcp/127.0.0.1:0"] } }"#,
            )?;
            let fast = figure(&ours, &["round_trip_us", "median"], &ours_name)?;
            let slow = timing(
                &scene,
                "default-transport",
                &["--zenoh-config", plain.to_str().unwrap()],
            )?;
            let slow = figure(
                &slow,
                &["round_trip_us", "median"],
                "platoon cosim (Zenoh's default transport)",
            )?;
            println!(
                "           round trip without the SUMO step: {fast:.0} µs on the low-latency transport, {slow:.0} µs on Zenoh's default"
            );
            rows.push(Row::vs(
                "cosim round trip/step, low-latency vs default (s)",
                n,
                fast * 1e-6,
                slow * 1e-6,
            ));
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(())
}
