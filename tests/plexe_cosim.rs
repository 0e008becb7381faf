//! Plexe's presets against SUMO's own implementation of them: `platoon cosim` with
//! `sumo.actuator = "plexe"` runs the followers on SUMO's CC model (`MSCFModel_CC`), the
//! controller deciding from the scenario's channel which beacons arrive and the bridge relaying
//! them as Plexe does (docs/plexe.md). A real SUMO from the pip package, a real Zenoh session on
//! loopback.

use crate::common::{assert_same_files, platoon, python, root, scratch};
use std::collections::BTreeMap;
use std::path::Path;

/// `(run, step, vehicle) → (ζ, θ, position)` of a `trajectories.csv`.
fn kept(dir: &Path) -> BTreeMap<(u64, usize, usize), (f64, f64, f64)> {
    let text = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().unwrap();
            (
                (
                    f[0].parse().unwrap(),
                    f[1].parse().unwrap(),
                    f[2].parse().unwrap(),
                ),
                (num(4), num(5), num(3)),
            )
        })
        .collect()
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

/// `cosim` and `simulate` of `file` with `runs` runs (`--keep-trajectories 10 --seed 3`) into
/// scratch folders named after `tag`, and every kept spacing error of the two compared run by
/// run: the same outcomes, and ζ within `2¹² ε` of the four sizes it is computed from (SUMO's
/// route positions, up to the 500 m start plus the distance driven, the model's positions, and
/// the two sides' differences of them). Returns the co-simulation's folder; prints the largest
/// difference against its bound. Not vacuous: beacons were lost and the errors moved.
fn cosim_equals_simulate(file: &Path, runs: &str, tag: &str) -> std::path::PathBuf {
    let file = file.to_str().unwrap();
    let (cos, sim) = (scratch(tag), scratch(&format!("{tag}-sim")));
    let args = ["--runs", runs, "--keep-trajectories", "10", "--seed", "3"];
    for (verb, dir) in [("cosim", &cos), ("simulate", &sim)] {
        let mut all = vec![verb, file, "--out", dir.to_str().unwrap()];
        all.extend(args);
        let out = platoon(&all);
        assert!(
            out.status.success(),
            "{verb} {tag}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let (a, b) = (kept(&cos), kept(&sim));
    assert_eq!(a.len(), 10 * 601 * 7, "{tag}");
    assert_eq!(a.len(), b.len());
    let (mut worst, mut lost, mut moved) = (0.0f64, 0, 0.0f64);
    for (key, (z_cos, t_cos, _)) in &a {
        let (z_sim, t_sim, y_sim) = b[key];
        assert_eq!(*t_cos, t_sim, "{tag} {key:?}: the outcomes differ");
        let tol = 4096.0 * f64::EPSILON * 4.0 * (y_sim.abs() + 500.0);
        let d = (z_cos - z_sim).abs();
        assert!(
            d <= tol,
            "{tag} {key:?}: ζ {z_cos} on SUMO against {z_sim} ({d} > {tol})"
        );
        worst = worst.max(d / tol);
        lost += usize::from(*t_cos == 0.0);
        moved = moved.max(z_sim.abs());
    }
    eprintln!("{tag}: largest |ζ_SUMO − ζ_model| / tolerance {worst:.3e}");
    assert!(lost > 1000, "{tag}: {lost} losses");
    assert!(moved > 0.1, "{tag}: {moved}");
    cos
}

/// SUMO's CC model against the presets' exact linear loops, run by run: 200 co-simulated runs
/// of the shipped CACC and PLOEG files and 20 of CONSENSUS (10 % and 20 % of beacons lost;
/// CONSENSUS's held beacons extrapolated by their age) beside `simulate`'s runs
/// of the same seed, which draw the same outcomes (a pure function of seed, run, step and
/// link). In the 10 kept runs every spacing error of every step equals the simulated one within
/// round-off, with the same outcomes: `2¹² ε` (`ROUNDOFF_RELATIVE`) of the sizes the two sides
/// compute it from (SUMO's route positions, up to the 500 m start plus the distance driven, the
/// model's positions, and the two sides' differences of them: four), measured 2e-11 m against
/// a bound of 8e-9 m. A model one step off (the leader's beacon a step early, as the first
/// version had it) is off by 0.02 m at the first braking step. SUMO never capped a follower
/// (no `clipped` events), and the calibrated test on the 200 runs confirms the prediction.
/// Measured: 2.0e-11 m (CACC), 6.7e-12 m (PLOEG), 6.4e-12 m (CONSENSUS).
#[test]
fn sumos_cc_model_runs_the_presets_exactly() {
    let _ = python();
    // (file, runs, whether the calibrated test must confirm them)
    for (stem, runs, decided) in [
        ("cacc", "200", true),
        ("ploeg", "200", true),
        ("consensus", "20", false),
    ] {
        let file = root().join(format!("sumo_scenarios/plexe/{stem}.toml"));
        let cos = cosim_equals_simulate(&file, runs, &format!("plexe-cosim-{stem}"));
        let s = summary(&cos);
        if decided {
            assert_eq!(s["decision"], "confirmed", "{stem}: {}", s["conclusion"]);
        }
        assert_eq!(
            s["sumo_departures"]["kinds"],
            serde_json::json!([]),
            "{stem}"
        );
        assert_eq!(s["runs"].to_string(), runs);
        assert!(cos.join("cosim.mcap").exists() && cos.join("report.html").exists());
    }
}

/// With every beacon received, SUMO's CC model gives the prediction itself: every point is
/// deterministic, and every run's spacing error equals Lemma 2's mean within its round-off
/// (the test confirms with no spread at all), for ACC (radar only), CACC, PLOEG and CONSENSUS.
#[test]
fn with_perfect_links_sumo_is_the_prediction() {
    let _ = python();
    for stem in ["acc", "cacc", "ploeg", "consensus"] {
        let path = root().join(format!("sumo_scenarios/plexe/{stem}.toml"));
        let text = std::fs::read_to_string(&path)
            .unwrap()
            .replace("p = [0.9, 0.8]", "p = [1.0, 1.0]")
            .replace("p = 0.8", "p = 1.0")
            .replace(
                "\"../straight/straight.net.xml\"",
                &format!(
                    "{:?}",
                    root().join("sumo_scenarios/straight/straight.net.xml")
                ),
            );
        let dir = scratch(&format!("plexe-cosim-ideal-{stem}"));
        let files = scratch(&format!("plexe-cosim-ideal-{stem}-file"));
        std::fs::create_dir_all(&files).unwrap();
        let file = files.join(format!("{stem}.toml"));
        std::fs::write(&file, &text).unwrap();
        let out = platoon(&[
            "cosim",
            file.to_str().unwrap(),
            "--runs",
            "2",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{stem}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s = summary(&dir);
        assert_eq!(s["decision"], "confirmed", "{stem}: {}", s["conclusion"]);
        assert_eq!(s["test_statistics"], 0, "{stem}: every point deterministic");
        let stats = std::fs::read_to_string(dir.join("stats.csv")).unwrap();
        let moved = stats
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(2).unwrap().parse::<f64>().unwrap().abs())
            .fold(0.0, f64::max);
        assert!(
            moved > 0.1,
            "{stem}: the manoeuvre moved the errors by {moved}"
        );
    }
}

/// Neither the batch size nor the worker count changes anything on SUMO's CC model: PLOEG's
/// runs alone (`--batch 1`), in batches of 3 runs per SUMO on tiled copies of the net (each
/// copy's CC followers with their own beacons), and in the default batch, with one or two
/// workers, give byte-identical statistics, summary, report, recording and kept trajectories.
/// The timings show the batches were really used: runs 0 and 1 (kept, with views) alone,
/// the other five in batches.
#[test]
fn batches_change_nothing_on_sumos_cc_model() {
    let _ = python();
    let file = root().join("sumo_scenarios/plexe/ploeg.toml");
    let configs = [("1", "1"), ("3", "2"), ("", "1")];
    let dirs: Vec<_> = configs
        .iter()
        .map(|(b, w)| {
            let dir = scratch(&format!("plexe-cosim-batch-{b}-workers-{w}"));
            let mut args = vec![
                "cosim",
                file.to_str().unwrap(),
                "--runs",
                "7",
                "--workers",
                w,
                "--keep-trajectories",
                "2",
                "--seed",
                "3",
                "--out",
                dir.to_str().unwrap(),
            ];
            if !b.is_empty() {
                args.extend(["--batch", b]);
            }
            let out = platoon(&args);
            assert!(
                out.status.success(),
                "batch {b:?}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            dir
        })
        .collect();
    assert_same_files(
        &dirs,
        &[
            "stats.csv",
            "summary.json",
            "cosim.mcap",
            "report.html",
            "trajectories.csv",
        ],
    );
    for (dir, largest) in dirs.iter().zip([1, 3, 5]) {
        let t: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("timing.json")).unwrap()).unwrap();
        assert_eq!(t["largest_batch"], largest, "{}", dir.display());
        assert_eq!(t["runs_with_timing"], 7, "{}", dir.display());
    }
}

/// Bad input for the co-simulation of presets, before anything runs: a file without [sumo].
#[test]
fn presets_without_a_scene_are_refused() {
    let text = std::fs::read_to_string(root().join("sumo_scenarios/plexe/acc.toml")).unwrap();
    let text = &text[..text.find("\n[sumo]").unwrap()];
    let files = scratch("plexe-cosim-no-scene-file");
    std::fs::create_dir_all(&files).unwrap();
    let file = files.join("acc.toml");
    std::fs::write(&file, text).unwrap();
    let dir = scratch("plexe-cosim-no-scene");
    let out = platoon(&[
        "cosim",
        file.to_str().unwrap(),
        "--runs",
        "2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("no [sumo] table"), "{err}");
    assert!(std::fs::read_dir(&dir).map_or(true, |mut d| d.next().is_none()));
}

/// The linear look-ahead controller on SUMO's CC model as its plant (`sumo_scenarios/lookahead/`):
/// this process computes every command from SUMO's positions and speeds with the loop's own
/// step ([`platoon_mss::lookahead::LookAheadVehicle::step`]), and SUMO applies it through its
/// engine lag (`ccfa`). Run by run, every spacing error of the kept runs equals `simulate`'s
/// run of the same seed within the round-off bound of the presets' test above (measured
/// 1.6e-12 m, 2e-15 of the positions), with the same outcomes, in the three topologies; the
/// two-predecessor file's 200 runs confirm the prediction, with no SUMO event. So do Plexe's
/// CACC's runs on SUMO's own controller over a bursty chain shared by every link
/// (`cacc-interferer`: the bursts drawn here, the beacons held there). Holding the
/// vehicle two ahead's position instead makes SUMO's vehicle limits bind within the first
/// steps, and the co-simulation says so (`clipped`), where the linear model no longer holds.
/// The recording alone rebuilds the two-predecessor ensemble's comparison, byte for byte.
#[test]
fn sumos_cc_model_is_the_linear_controllers_plant() {
    let _ = python();
    for (stem, runs, decided) in [
        ("linear-two-predecessors", "200", true),
        ("linear-predecessor", "20", false),
        ("linear-predecessor-leader", "20", false),
        // Plexe's CACC on SUMO's own CC controller, every link behind one bursty chain.
        ("cacc-interferer", "20", false),
    ] {
        let file = root().join(format!("sumo_scenarios/lookahead/{stem}.toml"));
        let cos = cosim_equals_simulate(&file, runs, &format!("linear-cosim-{stem}"));
        let s = summary(&cos);
        assert_eq!(
            s["sumo_departures"]["kinds"],
            serde_json::json!([]),
            "{stem}"
        );
        if decided {
            assert_eq!(s["decision"], "confirmed", "{stem}: {}", s["conclusion"]);
            // The recording alone gives the same comparison back (`report --from-recording`).
            let (summary_before, stats_before) = (
                std::fs::read(cos.join("summary.json")).unwrap(),
                std::fs::read(cos.join("stats.csv")).unwrap(),
            );
            std::fs::remove_file(cos.join("stats.csv")).unwrap();
            let out = platoon(&["report", cos.to_str().unwrap(), "--from-recording"]);
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            assert!(std::fs::read(cos.join("stats.csv")).unwrap() == stats_before);
            assert!(std::fs::read(cos.join("summary.json")).unwrap() == summary_before);
        }
    }
    // Held positions: SUMO's limits bind early, and the summary says where.
    let file = root().join("sumo_scenarios/lookahead/linear-two-predecessors-hold.toml");
    let dir = scratch("linear-cosim-hold");
    let out = platoon(&[
        "cosim",
        file.to_str().unwrap(),
        "--runs",
        "20",
        "--seed",
        "3",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let kinds = summary(&dir)["sumo_departures"]["kinds"].clone();
    let clipped = kinds
        .as_array()
        .unwrap()
        .iter()
        .find(|k| k["kind"] == "clipped")
        .unwrap_or_else(|| panic!("no clipped steps: {kinds}"));
    assert!(clipped["first_step"].as_u64().unwrap() <= 10, "{clipped}");
}
