//! ns-3 802.11p as the co-simulation's channel (issue 34): a real ns-3 (the pip wheel, through
//! cppyy) in the bridge, beside a real SUMO, over a real Zenoh session on loopback.
//!
//! Every scene here is the straight road with `log-distance` propagation and no fading, whose
//! received power is a deterministic function of the distance: at 40 dBm a link of 142 m
//! receives about -71 dBm, 30 dB above what 6 Mb/s needs, and one of 3,000 m about -111 dBm,
//! 10 dB below the radio's sensitivity (-101 dBm). So which beacons arrive is known without
//! ns-3, and the tests check that the co-simulation does what that says.

use crate::common::{platoon, python, root, run_ok, run_scene, scratch};
use std::path::{Path, PathBuf};

/// A straight-road scene of `followers` followers, `steps` steps, formed in motion at 35 m/s
/// (gaps 2 m + 4 s × 35 m/s = 142 m), follower `far` (if any) 3,000 m behind its
/// predecessor, with the `[channels]` table `channels`, written to `dir/name.toml`.
fn scene(dir: &Path, name: &str, steps: usize, far: Option<usize>, channels: &str) -> PathBuf {
    let net = root().join("sumo_scenarios/straight/straight.net.xml");
    let vehicle = |count: usize, min_gap: f64, p: &str| {
        format!(
            "[[vehicles]]\ncount = {count}\nplant = {{ zeros = [], poles = [1.0], gain = 1.0 }}\ncontroller = {{ zeros = [0.0, 0.88], poles = [1.0, -0.79, 0.8], gain = 0.27 }}\nheadway = 4.0\nstrategy = \"hold-error-and-control\"\nlength = 5.0\nmin_gap = {min_gap:?}\n{p}\n"
        )
    };
    let p = if channels.contains("independent") {
        "p = 1.0"
    } else {
        ""
    };
    let vehicles = match far {
        None => vehicle(3, 2.0, p),
        Some(f) => [
            vehicle(f - 1, 2.0, p),
            vehicle(1, 3000.0, p),
            vehicle(3 - f, 2.0, p),
        ]
        .iter()
        .filter(|v| !v.starts_with("[[vehicles]]\ncount = 0"))
        .cloned()
        .collect(),
    };
    let text = format!(
        "name = \"{name}\"\nstep_length = 1.0\nsteps = {steps}\n\n[platoon]\nstart = \"cruise\"\n\n[leader]\nspeed = 35.0\n\n{vehicles}\n{channels}\n\n[sumo]\nnet = \"{}\"\nroute = [\"road\"]\ndepart_pos = 4000.0\nrespect_limits = false\n",
        net.display()
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

const PERFECT: &str = "[channels]\nmodel = \"ns3\"\npropagation = \"log-distance\"\nfading = false\ntx_power_dbm = 40.0\nseed = 3";

/// Each of `names` is the same, byte for byte, in `a` and `b`; `what` says what `b` is.
fn same_files(a: &Path, b: &Path, names: &[&str], what: &str) {
    for name in names {
        assert!(
            std::fs::read(a.join(name)).unwrap() == std::fs::read(b.join(name)).unwrap(),
            "{name} of {what} ({}) differs from {}",
            b.display(),
            a.display()
        );
    }
}

/// The header and the rows of runs 2 and 3 of a `trajectories.csv`: the test half of an
/// ensemble of 4, as an ns-3 co-simulation keeps them.
pub(crate) fn tested_half(trajectories: &str) -> Vec<&str> {
    trajectories
        .lines()
        .enumerate()
        .filter(|(i, l)| *i == 0 || l.starts_with("2,") || l.starts_with("3,"))
        .map(|(_, l)| l)
        .collect()
}

/// `traces.csv` as (run, step, link, received) rows.
pub(crate) fn traces(dir: &Path) -> Vec<(u64, u64, usize, u8)> {
    std::fs::read_to_string(dir.join("traces.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
            )
        })
        .collect()
}

/// Power high enough that nothing is lost: every beacon arrives, and the co-simulation is the
/// ideal-link one (θ ≡ 1) to the byte, its trajectories and its statistics.
#[test]
fn perfect_links_give_the_ideal_link_cosim() {
    let _ = python();
    let dir = scratch("ns3-perfect");
    let ns3 = scene(&dir, "perfect", 30, None, PERFECT);
    let ideal = scene(
        &dir,
        "ideal",
        30,
        None,
        "[channels]\nmodel = \"independent\"\nseed = 3",
    );
    let (a, b) = (dir.join("out-ns3"), dir.join("out-ideal"));
    let args = ["--runs", "4", "--keep-trajectories", "4", "--workers", "1"];
    run_ok("cosim", ns3.to_str().unwrap(), &a, &args);
    run_ok("cosim", ideal.to_str().unwrap(), &b, &args);
    let t = traces(&a);
    assert_eq!(
        t.len(),
        4 * 31 * 3,
        "every run, step and link has its beacon"
    );
    assert!(t.iter().all(|r| r.3 == 1), "every beacon received");
    // The prediction is from the chain fitted on runs 0 and 1, and runs 2 and 3 are compared
    // with it: theirs are the trajectories kept, which are the ideal-link cosim's runs 2 and 3.
    let ta = std::fs::read_to_string(a.join("trajectories.csv")).unwrap();
    let tb = std::fs::read_to_string(b.join("trajectories.csv")).unwrap();
    assert_eq!(ta.lines().count(), 2 * 31 * 3 + 1);
    let tested = tested_half(&tb);
    assert!(
        ta.lines().eq(tested.iter().copied()),
        "the ns-3 runs' trajectories are the ideal-link ones"
    );
    // The recording: every state with its link outcomes, and each kept run's links on topics
    // of their own, every message with every beacon received.
    let script = r#"
import json, sys
from collections import Counter
from mcap.reader import make_reader
counts, received, states_with_links = Counter(), set(), 0
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        counts[channel.topic] += 1
        if channel.message_encoding != "json":
            continue  # the kept runs' world views (protobuf)
        m = json.loads(message.data)
        if "/link/" in channel.topic:
            received.add(m["received"])
        if channel.topic == "/platoon/state" and m.get("link"):
            states_with_links += 1
print(json.dumps({"counts": counts, "received": sorted(received), "states": states_with_links}))
"#;
    let o = std::process::Command::new(python())
        .args(["-c", script, a.join("cosim.mcap").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["states"], 4 * 31, "{v}");
    for run in 0..4 {
        for link in 1..=3 {
            assert_eq!(v["counts"][format!("/run/{run}/link/{link}")], 31, "{v}");
        }
    }
    assert_eq!(v["received"], serde_json::json!([1]));
    // The ns-3 Foxglove layout plots the link topics of run 0, which such a recording has.
    let layout: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("docs/foxglove/ns3-layout.json")).unwrap(),
    )
    .unwrap();
    for plot in ["Plot!links", "Plot!rssi"] {
        for p in layout["configById"][plot]["paths"].as_array().unwrap() {
            let topic = p["value"].as_str().unwrap().split('.').next().unwrap();
            assert!(
                v["counts"][topic].as_u64().unwrap_or(0) > 0,
                "the layout plots {topic}, not in the recording: {v}"
            );
        }
    }
    let fit = std::fs::read_to_string(a.join("fit.toml")).unwrap();
    assert!(fit.contains("loss_bad = [0.0, 0.0, 0.0]"), "{fit}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["runs"], 2, "half the runs are tested");
}

/// A follower 3,000 m behind its predecessor is beyond radio range: its link loses every
/// beacon and the others lose none. With no chain for that link there is no prediction: the
/// run says which link, and so does its report (the channel's section alone, no verdict),
/// exits non-zero, and keeps the trace.
#[test]
fn a_link_beyond_range_loses_every_beacon() {
    let _ = python();
    let dir = scratch("ns3-lost-link");
    let f = scene(&dir, "lost", 20, Some(2), PERFECT);
    let out = dir.join("out");
    let o = run_scene(
        "cosim",
        f.to_str().unwrap(),
        &out,
        &["--runs", "4", "--workers", "1"],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("link 2 (vehicle 2 from vehicle 1) received none of its 42 beacons"),
        "{err}"
    );
    assert!(err.contains("report.html says so"), "{err}");
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("No verdict"), "{html}");
    assert!(
        html.contains("link 2 (vehicle 2 from vehicle 1) received none of its 42 beacons"),
        "{html}"
    );
    assert!(html.contains("never received: no chain"), "{html}");
    let fit: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("fit.json")).unwrap()).unwrap();
    assert_eq!(fit["never_received"], serde_json::json!([2]));
    for f in ["fit.toml", "summary.json", "stats.csv"] {
        assert!(
            !out.join(f).exists(),
            "{f}: there is no chain to predict from"
        );
    }
    let t = traces(&out);
    assert_eq!(t.len(), 4 * 21 * 3);
    for (run, step, link, received) in t {
        assert_eq!(
            received,
            u8::from(link != 2),
            "run {run} step {step} link {link}"
        );
    }
}

/// The same seed gives the same files with 1 and 2 workers and with batches of 1 and 4: every
/// run has its own ns-3 streams, whatever ran before it in its worker and whatever copies
/// share its SUMO.
#[test]
fn ns3_results_do_not_depend_on_the_batch_or_the_worker_count() {
    let _ = python();
    let dir = scratch("ns3-batches");
    // Power where about a beacon in seven is lost at 142 m.
    let f = scene(
        &dir,
        "lossy",
        40,
        None,
        "[channels]\nmodel = \"ns3\"\ntx_power_dbm = 20.0\nseed = 5",
    );
    let configs = [("1", "1"), ("4", "1"), ("2", "2")];
    let dirs: Vec<PathBuf> = configs
        .iter()
        .map(|(b, w)| {
            let d = dir.join(format!("b{b}-w{w}"));
            run_ok(
                "cosim",
                f.to_str().unwrap(),
                &d,
                &["--runs", "4", "--batch", b, "--workers", w],
            );
            d
        })
        .collect();
    let lost = traces(&dirs[0]).iter().filter(|r| r.3 == 0).count();
    assert!(lost > 0, "the channel loses beacons");
    for d in &dirs[1..] {
        same_files(
            &dirs[0],
            d,
            &[
                "traces.csv",
                "fit.toml",
                "stats.csv",
                "summary.json",
                "cosim.mcap",
                "report.html",
            ],
            "another batch or worker count",
        );
    }
    // Replaying the run's trace (`model = "trace"`, the controller reading each beacon from
    // traces.csv, no ns-3) gives its files byte for byte: the trace, the fit, the statistics,
    // the summary, the report. Only cosim.mcap differs, as it holds the scenario's text.
    // The same name in a folder of its own: the name is in the summary and the report.
    let own = dir.join("replay-scene");
    std::fs::create_dir_all(&own).unwrap();
    let replay = scene(
        &own,
        "lossy",
        40,
        None,
        &format!(
            "[channels]\nmodel = \"trace\"\nfile = \"{}\"",
            dirs[0].join("traces.csv").display()
        ),
    );
    let replayed = dir.join("replayed");
    run_ok(
        "cosim",
        replay.to_str().unwrap(),
        &replayed,
        &["--runs", "4"],
    );
    same_files(
        &dirs[0],
        &replayed,
        &[
            "traces.csv",
            "fit.toml",
            "fit.json",
            "stats.csv",
            "summary.json",
            "report.html",
            "departures.json",
        ],
        "the replay",
    );
    // ns-3 again, on another seed, tested against the chains fitted above
    // (`channels.calibration`): no run fitted, both runs tested.
    let calibrated = scene(
        &own,
        "calibrated",
        40,
        None,
        &format!(
            "[channels]\nmodel = \"ns3\"\ntx_power_dbm = 20.0\nseed = 6\ncalibration = \"{}\"",
            dirs[0].join("fit.toml").display()
        ),
    );
    let tested = dir.join("calibrated");
    run_ok(
        "cosim",
        calibrated.to_str().unwrap(),
        &tested,
        &["--runs", "2"],
    );
    let fit: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tested.join("fit.json")).unwrap()).unwrap();
    assert_eq!(fit["fit_runs"], serde_json::json!([]));
    assert_eq!(fit["test_runs"], serde_json::json!([0, 1]));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tested.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["runs"], 2, "every run is tested");
    assert_eq!(traces(&tested).len(), 2 * 41 * 3);
    // More runs than the trace holds: bad input, before any run.
    let o = run_scene(
        "cosim",
        replay.to_str().unwrap(),
        &dir.join("too-many"),
        &["--runs", "5"],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("holds 4 runs"), "{err}");
    // The recording alone rebuilds the files: the fit from the recorded link outcomes, the
    // test on the other half, byte for byte.
    let again = dir.join("rebuilt");
    std::fs::create_dir_all(&again).unwrap();
    std::fs::copy(dirs[0].join("cosim.mcap"), again.join("cosim.mcap")).unwrap();
    let o = platoon(&["report", again.to_str().unwrap(), "--from-recording"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_files(
        &dirs[0],
        &again,
        &[
            "traces.csv",
            "fit.toml",
            "fit.json",
            "stats.csv",
            "summary.json",
            "report.html",
        ],
        "the rebuild from the recording",
    );
}

/// The commands that analyse or draw a channel refuse an ns-3 one, with what to do (a sweep
/// too: its region would be of the ideal links that stand in before a fit); cosim
/// refuses fewer than 4 runs (a half to fit, and at least 2 runs to test).
#[test]
fn ns3_scenarios_are_refused_where_there_is_no_chain() {
    let dir = scratch("ns3-refused");
    let f = scene(&dir, "refused", 10, None, PERFECT);
    let path = f.to_str().unwrap();
    for args in [
        vec!["analyze", path],
        vec!["predict", path, "--out", dir.join("p").to_str().unwrap()],
        vec![
            "simulate",
            path,
            "--runs",
            "10",
            "--out",
            dir.join("s").to_str().unwrap(),
        ],
        vec![
            "sweep",
            path,
            "--set",
            "vehicles.1.headway=0.5:1.0:2",
            "--out",
            dir.join("w").to_str().unwrap(),
        ],
    ] {
        let o = platoon(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("channels.model = \"ns3\""), "{err}");
        assert!(err.contains("platoon cosim"), "{err}");
    }
    let o = run_scene("cosim", path, &dir.join("c"), &["--runs", "3"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("at least 4 runs"), "{err}");
    assert!(!dir.join("c").exists(), "nothing written");
}
