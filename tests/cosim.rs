//! The co-simulation end to end: the built `platoon`, the Python bridge from the project's
//! `.venv` (made by `bash tools/setup-venv.sh`), a real headless SUMO and a real Zenoh session
//! on loopback.

use crate::common::{assert_same_files, platoon, python, root, run_ok, run_scene, scratch};
use std::path::Path;
use std::process::Command;

fn rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// Co-simulates and simulates two runs of `scene`; the largest difference of positions,
/// tracking errors and commands between the two [m], after checking that the channel draws
/// are the same.
fn cosim_against_simulate(scene: &str, tag: &str) -> (std::path::PathBuf, f64) {
    let (c, s) = (
        scratch(&format!("cosim-{tag}")),
        scratch(&format!("cosim-{tag}-sim")),
    );
    run_ok(
        "cosim",
        scene,
        &c,
        &["--runs", "2", "--keep-trajectories", "2"],
    );
    run_ok(
        "simulate",
        scene,
        &s,
        &["--runs", "2", "--keep-trajectories", "2"],
    );
    let (a, b) = (
        rows(&c.join("trajectories.csv")),
        rows(&s.join("trajectories.csv")),
    );
    assert_eq!(a.len(), 2 * 201 * 10);
    assert_eq!(a.len(), b.len());
    let mut worst: f64 = 0.0;
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x[..3], y[..3], "run, step, vehicle");
        assert_eq!(x[5], y[5], "theta");
        for col in [3, 4, 6] {
            worst =
                worst.max((x[col].parse::<f64>().unwrap() - y[col].parse::<f64>().unwrap()).abs());
        }
    }
    (c, worst)
}

/// Bursty losses (one shared three-state chain) on the ideal road: the controller process
/// draws the same bursts as the simulator, run by run.
#[test]
fn straight_road_bursty_cosim_equals_simulate() {
    let _ = python();
    let (c, worst) = cosim_against_simulate("sumo_scenarios/straight/bursty.toml", "bursty");
    assert!(worst < 1e-6, "largest difference {worst} m");
    // Not vacuous: the links really lose packets in runs of consecutive steps.
    let lost: Vec<(String, String, String)> = rows(&c.join("trajectories.csv"))
        .into_iter()
        .filter(|r| r[5].parse::<f64>().unwrap() == 0.0)
        .map(|r| (r[0].clone(), r[1].clone(), r[2].clone()))
        .collect();
    let burst = lost.iter().any(|(run, step, v)| {
        let next = (step.parse::<usize>().unwrap() + 1).to_string();
        lost.contains(&(run.clone(), next, v.clone()))
    });
    assert!(lost.len() > 20 && burst, "{} losses", lost.len());
}

/// The exactness check: on the ideal straight road, SUMO realises the commands exactly, so
/// co-simulated and simulated trajectories agree within 1e-6 m, with the same channel draws.
#[test]
fn straight_road_cosim_equals_simulate() {
    let _ = python();
    let (c, worst) = cosim_against_simulate("sumo_scenarios/straight/straight.toml", "straight");
    assert!(worst < 1e-6, "largest difference {worst} m");
    for name in [
        "stats.csv",
        "summary.json",
        "analysis.json",
        "report.html",
        "cosim.mcap",
        "timing.json",
    ] {
        assert!(c.join(name).exists(), "{name}");
    }
    // The bridge's timings: one round trip and one SUMO step per commanded step of each run
    // (their values are wall clock and are benchmarked, not tested).
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(c.join("timing.json")).unwrap()).unwrap();
    assert_eq!(t["runs_with_timing"], 2);
    assert_eq!(t["round_trip_us"]["steps"], 2 * 200);
    assert_eq!(t["sumo_step_us"]["steps"], 2 * 200);
    let (median, p99) = (
        t["round_trip_us"]["median"].as_f64().unwrap(),
        t["round_trip_us"]["p99"].as_f64().unwrap(),
    );
    assert!(median > 0.0 && p99 >= median, "{t}");
    // The profile of the bridge step: every phase, one entry per step, and the four of the
    // SUMO step no larger in median than the SUMO step's p99 (they are its parts).
    let phases = t["phases_us"].as_object().expect("phases_us");
    for name in ["apply", "step", "events", "read", "encode"] {
        assert_eq!(phases[name]["steps"], 2 * 200, "{name}: {t}");
        assert!(
            phases[name]["median"].as_f64().unwrap()
                <= t["sumo_step_us"]["p99"].as_f64().unwrap()
                    + t["round_trip_us"]["p99"].as_f64().unwrap(),
            "{name}: {t}"
        );
    }
}

/// A platoon formed in motion (`[platoon] start = "cruise"`): SUMO inserts every follower at
/// the leader's 35 m/s with the spacing policy's gaps, the controllers start at equilibrium,
/// and the co-simulation is the simulator within 1e-6 m, as from rest; with perfect links at
/// step 0 no follower has a tracking error, and SUMO departs from nothing.
#[test]
fn straight_road_cruise_cosim_equals_simulate() {
    let _ = python();
    let dir = scratch("cosim-cruise-file");
    let net = root().join("sumo_scenarios/straight/straight.net.xml");
    let text = std::fs::read_to_string(root().join("sumo_scenarios/straight/straight.toml"))
        .unwrap()
        .replace(
            "\"straight.net.xml\"",
            &format!("{:?}", net.to_str().unwrap()),
        )
        .replace("depart_pos = 200.0", "depart_pos = 1600.0")
        + "\n[platoon]\nstart = \"cruise\"\n";
    let file = dir.join("cruise.toml");
    std::fs::write(&file, text).unwrap();
    let (c, worst) = cosim_against_simulate(file.to_str().unwrap(), "cruise");
    assert!(worst < 1e-6, "largest difference {worst} m");
    let traj = rows(&c.join("trajectories.csv"));
    // Moving from the start: every follower's first command is the cruise's, not zero.
    for r in traj.iter().filter(|r| r[1] == "0") {
        assert!(
            r[4].parse::<f64>().unwrap().abs() < 1e-6,
            "ζ at k = 0: {r:?}"
        );
        assert!(
            r[6].parse::<f64>().unwrap() > 1.0,
            "command at k = 0: {r:?}"
        );
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(c.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        s["sumo_departures"]["first_step"],
        serde_json::Value::Null,
        "{s}"
    );
    assert_eq!(s["linear_until"]["first_step"], 201, "{s}");
    assert_eq!(s["leader_conditional"], false, "{s}");
}

/// The MCAP file is read by the Python `mcap` package: the topics, and one message per step
/// and run (commands: one fewer, none after the last state).
#[test]
fn mcap_has_the_topics_and_message_counts() {
    let py = python();
    let dir = scratch("cosim-mcap");
    run_ok(
        "cosim",
        "sumo_scenarios/straight/straight.toml",
        &dir,
        &["--runs", "2"],
    );
    let script = r#"
import json, sys
from collections import Counter
from mcap.reader import make_reader
counts, encodings = Counter(), set()
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        counts[channel.topic] += 1
        encodings.add((schema.encoding, channel.message_encoding))
        json.loads(message.data)
print(json.dumps({"counts": counts, "encodings": sorted(encodings)}))
"#;
    let o = Command::new(&py)
        .args(["-c", script, dir.join("cosim.mcap").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let c = &v["counts"];
    assert_eq!(c["/platoon/scenario"], 1);
    assert_eq!(c["/platoon/state"], 2 * 201);
    assert_eq!(c["/platoon/tracking"], 2 * 201);
    assert_eq!(c["/platoon/command"], 2 * 200);
    assert_eq!(c["/ensemble/statistics"], 201);
    // No kept run: no per-run topics and no world views.
    assert_eq!(c.as_object().unwrap().len(), 5, "{c}");
    assert_eq!(v["encodings"], serde_json::json!([["jsonschema", "json"]]));
}

/// A scenario without a [sumo] table, and a missing Python, are clear errors (exit 2).
#[test]
fn cosim_input_errors() {
    let dir = scratch("cosim-errors");
    let out = run_scene(
        "cosim",
        "sumo_scenarios/paper/homogeneous-p090.toml",
        &dir,
        &["--runs", "2"],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no [sumo] table"));
    let out = run_scene(
        "cosim",
        "sumo_scenarios/straight/straight.toml",
        &dir,
        &["--runs", "2", "--python", "/no/python"],
    );
    assert_eq!(out.status.code(), Some(2));
}

/// The motorway scene: background traffic, an on-ramp, the leader driven by SUMO and the
/// vehicle limits on, the platoon formed in motion. The run completes, predicted given each
/// run's leader, and the report says up to which step each run was the linear model.
#[test]
fn motorway_reports_its_departures_from_the_model() {
    let _ = python();
    let dir = scratch("cosim-motorway");
    run_ok(
        "cosim",
        "sumo_scenarios/motorway/motorway.toml",
        &dir,
        &["--runs", "2"],
    );
    let file = root().join("sumo_scenarios/motorway/motorway.toml");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    // SUMO drives the leader: each run is predicted given its own, and the report says so,
    // with up to which step each run was the linear model.
    assert_eq!(s["leader_conditional"], true, "{s}");
    assert_eq!(
        s["linear_until"]["per_run"].as_array().unwrap().len(),
        2,
        "{s}"
    );
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("Predicted given each run's leader"));
    assert!(html.contains("The linear model, run by run"));
    // `simulate` cannot run a leader that only SUMO drives.
    let out = platoon(&[
        "simulate",
        file.to_str().unwrap(),
        "--runs",
        "2",
        "--out",
        dir.join("sim").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
}

/// Neither the batch size nor the worker count changes anything on the ideal road: the same
/// scenario and seed give byte-identical statistics, summary, recording, report and kept
/// trajectories run alone (`--batch 1`, the scene's own net), in batches of 3 or 5 runs per
/// SUMO on tiled copies of the net, and in the default batch, with one to three workers. So
/// batched trajectories equal the unbatched ones exactly (bit for bit, well within 1e-9 m).
/// The timings show the batches were really used.
#[test]
fn results_do_not_depend_on_the_batch_or_the_worker_count() {
    let _ = python();
    let configs = [("1", "1"), ("3", "2"), ("5", "1"), ("", "3")];
    let dirs: Vec<_> = configs
        .iter()
        .map(|(b, w)| {
            let dir = scratch(&format!("cosim-batch-{b}-workers-{w}"));
            let mut args = vec!["--runs", "7", "--workers", w, "--keep-trajectories", "2"];
            if !b.is_empty() {
                args.extend(["--batch", b]);
            }
            run_ok(
                "cosim",
                "sumo_scenarios/straight/straight.toml",
                &dir,
                &args,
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
    // Runs 0 and 1 (kept, with views) alone; the other five in batches of B.
    for (dir, largest) in dirs.iter().zip([1, 3, 5, 5]) {
        let t: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("timing.json")).unwrap()).unwrap();
        assert_eq!(t["largest_batch"], largest, "{}", dir.display());
        assert_eq!(t["runs_with_timing"], 7, "{}", dir.display());
    }
}

/// With background traffic a run's traffic depends on the batch it is in (SUMO draws every
/// vehicle's randomness from streams the copies share: docs/cosim.md, "Batched ensembles"), so the
/// files are reproducible for a seed and a batch size, whatever the workers, and differ
/// between batch sizes. Checked so that docs/cosim.md stays true.
#[test]
fn with_traffic_the_files_depend_on_the_batch_size_not_the_workers() {
    let _ = python();
    // `traffic = "per-run"`: each copy of a batch draws its own traffic from the batch's SUMO.
    let dir = scratch("cosim-motorway-per-run");
    let base = root().join("sumo_scenarios/motorway");
    let text = std::fs::read_to_string(base.join("motorway.toml"))
        .unwrap()
        .replace(
            "net = \"motorway.net.xml\"",
            &format!(
                "net = {:?}",
                base.join("motorway.net.xml").to_str().unwrap()
            ),
        )
        .replace(
            "routes = [\"traffic.rou.xml\"]",
            &format!(
                "routes = [{:?}]\ntraffic = \"per-run\"",
                base.join("traffic.rou.xml").to_str().unwrap()
            ),
        );
    let per_run = dir.join("motorway-per-run.toml");
    std::fs::write(&per_run, text).unwrap();
    let run = |scene: &Path, b: &str, w: &str| {
        let tag = scene.file_stem().unwrap().to_string_lossy();
        let dir = scratch(&format!("cosim-{tag}-batch-{b}-workers-{w}"));
        run_ok(
            "cosim",
            scene.to_str().unwrap(),
            &dir,
            &["--runs", "6", "--batch", b, "--workers", w],
        );
        dir
    };
    let (a, b, c) = (
        run(&per_run, "3", "1"),
        run(&per_run, "3", "2"),
        run(&per_run, "1", "2"),
    );
    for name in ["stats.csv", "summary.json", "cosim.mcap"] {
        let read = |d: &Path| std::fs::read(d.join(name)).unwrap();
        assert!(
            read(&a) == read(&b),
            "{name}: batches of 3, one worker or two"
        );
        assert!(
            read(&a) != read(&c),
            "{name}: batches of 3 against runs alone"
        );
    }
    // `traffic = "same"` (the default): every run alone in its SUMO with the scenario's
    // seed, whatever --batch says, so the files do not depend on it.
    let same = root().join("sumo_scenarios/motorway/motorway.toml");
    let (d, e) = (run(&same, "3", "1"), run(&same, "1", "1"));
    let traffic = |x: &Path| -> serde_json::Value {
        serde_json::from_str::<serde_json::Value>(
            &std::fs::read_to_string(x.join("summary.json")).unwrap(),
        )
        .unwrap()["traffic"]
            .clone()
    };
    assert_eq!(traffic(&a), "per-run");
    assert_eq!(traffic(&d), "same");
    for name in ["stats.csv", "summary.json", "cosim.mcap"] {
        let read = |x: &Path| std::fs::read(x.join(name)).unwrap();
        assert!(
            read(&d) == read(&e),
            "{name}: same traffic, batches of 3 or 1"
        );
    }
}

/// A route on a network from the SUMO package (`sumo:`) is checked when SUMO loads it: an edge
/// that is not there, or two edges that do not connect, is bad input (exit 2) naming
/// `sumo.route`, and leaves no file behind.
#[test]
fn a_bad_route_on_a_package_network_is_bad_input() {
    let _ = python();
    let text =
        std::fs::read_to_string(root().join("sumo_scenarios/real/a10-motorway.toml")).unwrap();
    for (name, from, to, says) in [
        (
            "edge",
            "route = [\"264306385\"",
            "route = [\"nowhere\"",
            "edge 'nowhere' is not in the net",
        ),
        (
            "gap",
            "route = [\"264306385\", \"264308375\"",
            "route = [\"264306385\", \"151495017\"",
            "the route is not connected",
        ),
    ] {
        assert!(text.contains(from));
        let dir = scratch(&format!("cosim-bad-route-{name}"));
        // Its files are all `sumo:` paths, so the copy may live anywhere.
        let file = dir.join("bad-route.toml");
        std::fs::write(&file, text.replacen(from, to, 1)).unwrap();
        let out_dir = dir.join("out");
        let o = platoon(&[
            "cosim",
            file.to_str().unwrap(),
            "--runs",
            "2",
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains("sumo.route") && err.contains(says),
            "{name}: {err}"
        );
        let left: Vec<_> = std::fs::read_dir(&out_dir)
            .map_or(vec![], |d| d.map(|e| e.unwrap().file_name()).collect());
        assert!(left.is_empty(), "{name}: {left:?}");
    }
}

/// `platoon report DIR` with only the recording there rebuilds every file of the
/// co-simulation from `cosim.mcap` alone, byte for byte, also for a leader driven by SUMO
/// (whose recorded trajectory is the prediction's) and with SUMO's departures.
#[test]
fn the_recording_alone_rebuilds_the_report() {
    let _ = python();
    for scene in [
        "sumo_scenarios/straight/homogeneous-p080.toml",
        "sumo_scenarios/motorway/motorway.toml",
    ] {
        let name = Path::new(scene)
            .file_stem()
            .unwrap()
            .to_str()
            .unwrap()
            .to_string();
        let (a, b) = (
            scratch(&format!("rebuild-{name}")),
            scratch(&format!("rebuild-{name}-copy")),
        );
        run_ok("cosim", scene, &a, &["--runs", "3"]);
        std::fs::copy(a.join("cosim.mcap"), b.join("cosim.mcap")).unwrap();
        let o = platoon(&["report", b.to_str().unwrap()]);
        assert!(
            o.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        for f in [
            "stats.csv",
            "summary.json",
            "analysis.json",
            "departures.json",
            "report.html",
        ] {
            assert!(
                std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
                "{name}: {f} differs"
            );
        }
    }
}

/// A platoon longer than the exact Markov prediction reaches (independent two-state chains
/// per link, 14 followers): SUMO drives all 14, the first 11 are tested against the exact
/// prediction, and the summary says which vehicles were simulated only.
#[test]
fn a_long_bursty_platoon_is_tested_on_its_predicted_vehicles() {
    let _ = python();
    let dir = scratch("cosim-long-bursty");
    let net = root().join("sumo_scenarios/straight/straight.net.xml");
    let text = std::fs::read_to_string(root().join("sumo_scenarios/straight/bursty.toml"))
        .unwrap()
        .replace("count = 10", "count = 14")
        .replace(
            "\"straight.net.xml\"",
            &format!("{:?}", net.to_str().unwrap()),
        );
    let start = text.find("[channels]").unwrap();
    let end = text.find("[sumo]").unwrap();
    let text = format!(
        "{}[channels]\nmodel = \"gilbert-elliott\"\np_good_to_bad = 0.01\np_bad_to_good = 0.05\n\
         loss_good = 0.0\nloss_bad = 0.6\nseed = 1\n\n{}",
        &text[..start],
        &text[end..]
    );
    let file = dir.join("long.toml");
    std::fs::write(&file, text).unwrap();
    let out = dir.join("out");
    run_ok("cosim", file.to_str().unwrap(), &out, &["--runs", "3"]);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["tested_vehicles"], 11, "{s}");
    assert!(
        s["simulated_only"]
            .as_str()
            .unwrap()
            .contains("vehicles 12 to 14"),
        "{s}"
    );
    let stats = rows(&out.join("stats.csv"));
    assert!(stats.iter().any(|r| r[1] == "14" && r[2] == "NaN"));
    assert!(stats.iter().any(|r| r[1] == "11" && r[2] != "NaN"));
}
