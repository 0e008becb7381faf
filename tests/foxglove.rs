//! Foxglove-native recordings and the live view, read by independent implementations: the
//! Python `mcap` reader with `mcap-protobuf-support` and the official Foxglove protobuf schemas
//! from PyPI (`tests/foxglove_check.py`), and a WebSocket client speaking the Foxglove protocol
//! (`tests/foxglove_live.py`).

use crate::common::{python, root, run_ok, scratch};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn check(recording: &std::path::Path, net: Option<&std::path::Path>) -> serde_json::Value {
    let mut cmd = Command::new(python());
    cmd.arg(root().join("tests/foxglove_check.py"))
        .arg(recording);
    if let Some(n) = net {
        cmd.arg(n);
    }
    let o = cmd.output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&o.stderr)));
    assert!(o.status.success(), "{v}");
    v
}

/// The SUMO package's copy of a `sumo:` net, found through the project's Python.
fn package_file(rel: &str) -> std::path::PathBuf {
    let o = Command::new(python())
        .args(["-c", "import sumo; print(sumo.SUMO_HOME)"])
        .output()
        .unwrap();
    std::path::PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()).join(rel)
}

/// The A10 scene (a real, geo-referenced OSM net): every view message of the two kept runs
/// decodes with the official schemas, every box lies on the recorded lane shapes within
/// 0.5 m, and every LocationFix lies inside the net's geo box.
#[test]
fn a10_views_decode_lie_on_the_road_and_on_the_map() {
    let dir = scratch("foxglove-a10");
    run_ok(
        "cosim",
        "sumo_scenarios/real/a10-motorway.toml",
        &dir,
        &["--runs", "3", "--keep-trajectories", "2"],
    );
    let net = package_file("tools/game/A10KW/osm.net.xml");
    let v = check(&dir.join("cosim.mcap"), Some(&net));
    let steps = 81; // states 0..=80 of each run
    assert_eq!(v["counts"]["foxglove.SceneUpdate"], 2 * steps, "{v}");
    assert_eq!(v["counts"]["foxglove.FrameTransforms"], 2 * steps, "{v}");
    // 5 members (the leader and 4 followers) in each kept run, every step on the map.
    assert_eq!(v["counts"]["foxglove.LocationFix"], 2 * steps * 5, "{v}");
    assert_eq!(v["boxes"], 2 * steps * 5, "{v}");
    assert!(v["worst_box_off_lane_m"].as_f64().unwrap() <= 0.5, "{v}");
    assert!(v["box"].is_array(), "{v}");
    // The shipped layout shows topics that such a recording has.
    let layout: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("docs/foxglove/platoon-layout.json")).unwrap(),
    )
    .unwrap();
    let topics: Vec<&str> = v["topics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_str().unwrap())
        .collect();
    let mut used = vec![layout["configById"]["map!platoon"]["followTopic"]
        .as_str()
        .unwrap()
        .to_string()];
    used.extend(
        layout["configById"]["3D!platoon"]["topics"]
            .as_object()
            .unwrap()
            .keys()
            .cloned(),
    );
    for plot in ["Plot!mean", "Plot!variance"] {
        for p in layout["configById"][plot]["paths"].as_array().unwrap() {
            used.push(
                p["value"]
                    .as_str()
                    .unwrap()
                    .split('.')
                    .next()
                    .unwrap()
                    .to_string(),
            );
        }
    }
    for t in &used {
        assert!(
            topics.contains(&t.as_str()),
            "the layout shows {t}, not in {topics:?}"
        );
    }
}

/// The straight road (no geo-reference): boxes and frames, no LocationFix, and the per-run and
/// ensemble plot topics beside them.
#[test]
fn straight_views_and_plot_topics() {
    let dir = scratch("foxglove-straight");
    run_ok(
        "cosim",
        "sumo_scenarios/straight/straight.toml",
        &dir,
        &["--runs", "3", "--keep-trajectories", "1"],
    );
    let v = check(&dir.join("cosim.mcap"), None);
    assert_eq!(v["counts"]["foxglove.SceneUpdate"], 201, "{v}");
    assert!(v["counts"].get("foxglove.LocationFix").is_none(), "{v}");
    assert_eq!(v["boxes"], 201 * 11, "{v}");
    let script = r#"
import json, sys
from collections import Counter
from mcap.reader import make_reader
counts, last = Counter(), None
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        counts[channel.topic] += 1
        if channel.topic == "/ensemble/statistics":
            last = json.loads(message.data)
print(json.dumps({"counts": counts, "last": last}))
"#;
    let o = Command::new(python())
        .args(["-c", script, dir.join("cosim.mcap").to_str().unwrap()])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["counts"]["/run/0/tracking"], 201, "{v}");
    assert!(v["counts"].get("/run/1/tracking").is_none(), "{v}");
    assert_eq!(v["counts"]["/ensemble/statistics"], 201, "{v}");
    let last = &v["last"];
    assert_eq!(last["runs"], 3);
    for key in [
        "predicted_mean",
        "predicted_lo",
        "predicted_hi",
        "simulated_mean",
        "simulated_variance",
    ] {
        assert_eq!(last[key].as_array().unwrap().len(), 10, "{key}");
    }
    let (lo, hi) = (
        last["predicted_lo"][9].as_f64().unwrap(),
        last["predicted_hi"][9].as_f64().unwrap(),
    );
    assert!(lo < hi, "{last}");
}

/// `--live`: a WebSocket client subscribes to run 0's scene and receives scene updates with
/// the platoon's boxes (11 on the straight road; Plexe's 8 cars on SUMO's CC model) while the
/// ensemble runs; the recording is byte-identical to one made without `--live`.
#[test]
fn live_view_streams_scene_updates_and_leaves_the_recording_alone() {
    live_view_of("sumo_scenarios/straight/straight.toml", 11, "foxglove-live");
    live_view_of("sumo_scenarios/plexe/cacc.toml", 8, "foxglove-live-plexe");
}

/// The live-view check of [`live_view_streams_scene_updates_and_leaves_the_recording_alone`]
/// on `file`, whose platoon has `boxes` members.
fn live_view_of(file: &str, boxes: u64, tag: &str) {
    let dir = scratch(tag);
    let mut child = Command::new(env!("CARGO_BIN_EXE_platoon"))
        .args([
            "cosim",
            root().join(file).to_str().unwrap(),
            "--runs",
            "2",
            "--keep-trajectories",
            "1",
            "--live",
            "127.0.0.1:0",
            "--live-wait",
            "60",
            "--out",
            dir.join("live").to_str().unwrap(),
        ])
        .current_dir(root())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The port is printed before the runs start.
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    let port = loop {
        let line = rx
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            .expect("cosim prints the live address within 60 s");
        if let Some(rest) = line.split("ws://127.0.0.1:").nth(1) {
            break rest.split_whitespace().next().unwrap().to_string();
        }
    };
    let client = Command::new(python())
        .args([
            root().join("tests/foxglove_live.py").to_str().unwrap(),
            &port,
            "/run/0/scene",
            "20",
        ])
        .output()
        .unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "{file}");
    let v: serde_json::Value = serde_json::from_slice(&client.stdout)
        .unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&client.stderr)));
    assert!(client.status.success(), "{file}: {v}");
    assert!(v["received"].as_u64().unwrap() >= 20, "{file}: {v}");
    assert_eq!(v["boxes"], boxes, "{file}: {v}");
    run_ok(
        "cosim",
        file,
        &dir.join("plain"),
        &["--runs", "2", "--keep-trajectories", "1"],
    );
    assert_eq!(
        std::fs::read(dir.join("live/cosim.mcap")).unwrap(),
        std::fs::read(dir.join("plain/cosim.mcap")).unwrap(),
        "{file}: the recording does not depend on --live"
    );
}
