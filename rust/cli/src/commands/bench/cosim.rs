//! `platoon bench --only cosim`: the co-simulation four ways.

use super::*;

/// The co-simulation run four ways on the same scene and control law (the straight road, the
/// paper's homogeneous platoon, `leader + N-1` followers): this project (`platoon cosim`, one
/// worker bridge over Zenoh; per step the bridge's round trip plus its SUMO step), and the
/// Python loops of `tools/cosim_baselines.py`: TraCI with one call per command and per read,
/// TraCI with subscriptions, and in-process libsumo with the control law in Python. Also the
/// round trip on Zenoh's low-latency transport against its default one, at 11 vehicles.
/// Skipped without the bridge's `.venv`.
pub(super) fn cosim_four_ways(rows: &mut Vec<Row>, sizes: &[usize]) -> Result<()> {
    let root = crate::output::project_root();
    let Some(py) = venv_python() else {
        eprintln!("co-simulation: skipped (no .venv with the bridge)");
        return Ok(());
    };
    let tmp = std::env::temp_dir().join(format!("platoon-bench-cosim-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let base = std::fs::read_to_string(root.join("sumo_scenarios/straight/straight.toml"))?;
    let net = root
        .join("sumo_scenarios/straight/straight.net.xml")
        .canonicalize()?;
    let exe = std::env::current_exe()?;
    let timing = |scene: &Path, name: &str, extra: &[&str]| -> Option<serde_json::Value> {
        let dir = tmp.join(name);
        let o = std::process::Command::new(&exe)
            .args([
                "cosim",
                scene.to_str()?,
                "--runs",
                "3",
                "--workers",
                "1",
                "--out",
            ])
            .arg(&dir)
            .args(extra)
            .output()
            .ok()?;
        if !o.status.success() {
            eprintln!(
                "co-simulation ({name}): {}",
                String::from_utf8_lossy(&o.stderr).trim()
            );
            return None;
        }
        serde_json::from_str(&std::fs::read_to_string(dir.join("timing.json")).ok()?).ok()
    };
    let baseline = |scene: &Path, lp: &str, steps: usize| -> Option<serde_json::Value> {
        let o = std::process::Command::new(&py)
            .arg(root.join("tools/cosim_baselines.py"))
            .args([scene.to_str()?, "--loop", lp, "--steps", &steps.to_string()])
            .output()
            .ok()?;
        if !o.status.success() {
            eprintln!(
                "baseline {lp}: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            );
            return None;
        }
        let text = String::from_utf8_lossy(&o.stdout);
        serde_json::from_str(text.lines().last()?).ok()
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
        let ours = timing(&scene, &format!("ours-{n}"), &[]);
        let traci_steps = if n >= 1000 { 15 } else { steps };
        let loops: Vec<Option<serde_json::Value>> = ["traci", "traci-subscribe", "libsumo"]
            .iter()
            .map(|lp| {
                baseline(
                    &scene,
                    lp,
                    if lp.starts_with("traci") {
                        traci_steps
                    } else {
                        steps
                    },
                )
            })
            .collect();
        let med =
            |v: &Option<serde_json::Value>, key: &str| v.as_ref().and_then(|v| v[key].as_f64());
        let ours_med = ours.as_ref().and_then(|t| t["step_us"]["median"].as_f64());
        let ours_p99 = ours.as_ref().and_then(|t| t["step_us"]["p99"].as_f64());
        let cell = |m: Option<f64>, p: Option<f64>| match (m, p) {
            (Some(m), Some(p)) => format!("{m:.0} (p99 {p:.0})"),
            _ => "-".into(),
        };
        let ratio = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a / b);
        println!(
            "{:<10} {:>22} {:>22} {:>22} {:>22} {:>9} {:>9}",
            n,
            cell(ours_med, ours_p99),
            cell(med(&loops[0], "median_us"), med(&loops[0], "p99_us")),
            cell(med(&loops[1], "median_us"), med(&loops[1], "p99_us")),
            cell(med(&loops[2], "median_us"), med(&loops[2], "p99_us")),
            ratio(med(&loops[0], "median_us"), ours_med).map_or("-".into(), |r| format!("{r:.1}x")),
            ratio(ours_med, med(&loops[2], "median_us")).map_or("-".into(), |r| format!("{r:.1}x")),
        );
        if let Some(m) = ours_med {
            for (lp, what) in [
                (0, "TraCI loop"),
                (1, "TraCI subscriptions"),
                (2, "in-process libsumo loop"),
            ] {
                let b = med(&loops[lp], "median_us");
                rows.push(Row {
                    what: format!("cosim step, this project vs {what} (s)"),
                    n,
                    structured_s: m * 1e-6,
                    dense_s: b.map(|b| b * 1e-6),
                    speedup: b.map(|b| b / m),
                });
            }
        }
        if let Some(t) = &ours {
            println!(
                "           this project: round trip {:.0} µs + SUMO step {:.0} µs (medians), {:.0} vehicle-steps/s; libsumo loop {} vehicle-steps/s",
                t["round_trip_us"]["median"].as_f64().unwrap_or(f64::NAN),
                t["sumo_step_us"]["median"].as_f64().unwrap_or(f64::NAN),
                t["vehicle_steps_per_second"].as_f64().unwrap_or(f64::NAN),
                med(&loops[2], "vehicle_steps_per_second").map_or("-".into(), |v| format!("{v:.0}"))
            );
        }
        if n == 11 {
            let plain = tmp.join("default-transport.json5");
            std::fs::write(
                &plain,
                r#"{ mode: "peer", scouting: { multicast: { enabled: false } }, listen: { endpoints: ["tcp/127.0.0.1:0"] } }"#,
            )?;
            let fast = ours
                .as_ref()
                .and_then(|t| t["round_trip_us"]["median"].as_f64());
            let slow = timing(
                &scene,
                "default-transport",
                &["--zenoh-config", plain.to_str().unwrap()],
            )
            .and_then(|t| t["round_trip_us"]["median"].as_f64());
            if let Some(f) = fast {
                println!(
                    "           round trip without the SUMO step: {f:.0} µs on the low-latency transport, {} on Zenoh's default",
                    slow.map_or("-".into(), |s| format!("{s:.0} µs"))
                );
                rows.push(Row {
                    what: "cosim round trip/step, low-latency vs default (s)".into(),
                    n,
                    structured_s: f * 1e-6,
                    dense_s: slow.map(|s| s * 1e-6),
                    speedup: slow.map(|s| s / f),
                });
            }
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(())
}
