//! ns-3 802.11p as the channel of a look-ahead platoon on SUMO's own CC model: a real ns-3 (the
//! pip wheel, through cppyy) in the bridge decides each (receiver, sender) link's beacon, the
//! controller relays what arrived to SUMO's Plexe CACC, and a chain is fitted per link.
//!
//! The scenes are Plexe's CACC (uses = predecessor and leader) on the straight road, formed in
//! motion, with `log-distance` propagation and no fading. There the received power is
//! `P − 46.6777 − 30 log10(d)` dBm, and ns-3 decodes a beacon exactly when that is at least
//! -82 dBm, its preamble-detection threshold (measured: every beacon at -81.1 dBm arrives,
//! none at -82.6 dBm). CACC's gaps are its constant spacing, so the antennas stand 10 m apart
//! (4 m cars, `min_gap` 1 m, 5 m spacing) and follower i's leader link is 10 i m long. Which
//! beacons arrive is known without ns-3, and the tests check that each link's outcome reaches
//! the right bit of the right follower, the trace and the fit.

use crate::common::{platoon, python, root, run_scene, scratch};
use crate::ns3::{tested_half, traces};
use std::path::{Path, PathBuf};

/// A CACC platoon of 5 followers, `steps` steps of 0.1 s behind a leader at 27.78 m/s (with
/// `segments`, starting at that speed), the `[channels]` table `channels`, written to
/// `dir/name.toml`.
fn cacc(dir: &Path, name: &str, steps: usize, segments: &str, channels: &str) -> PathBuf {
    let leader = match segments {
        "" => "speed = 27.78".to_string(),
        s => format!("initial_speed = 27.78\n{s}"),
    };
    let net = root().join("sumo_scenarios/straight/straight.net.xml");
    let text = format!(
        "name = \"{name}\"\nstep_length = 0.1\nsteps = {steps}\n\n[leader]\n{leader}\n\n[platoon]\nstart = \"cruise\"\n\n[[vehicles]]\ncount = 5\ncontroller = {{ preset = \"plexe-cacc\" }}\nuses = [\"predecessor\", \"leader\"]\nengine_lag = 0.5\nlength = 4.0\nmin_gap = 1.0\n\n{channels}\n\n[sumo]\nnet = \"{}\"\nroute = [\"road\"]\ndepart_pos = 500.0\nactuator = \"plexe\"\n",
        net.display()
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// `[channels]` of ns-3 at `dbm` on log-distance without fading.
fn ns3(dbm: f64) -> String {
    format!("[channels]\nmodel = \"ns3\"\npropagation = \"log-distance\"\nfading = false\ntx_power_dbm = {dbm:?}\nseed = 3")
}

/// The platoon's links, in its order: follower 1's one (its predecessor is the leader), then
/// each follower's predecessor and leader links.
const ENDS: [(u64, u64); 9] = [
    (1, 0),
    (2, 1),
    (2, 0),
    (3, 2),
    (3, 0),
    (4, 3),
    (4, 0),
    (5, 4),
    (5, 0),
];

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// At 11 dBm ns-3 decodes out to 35.1 m: every predecessor link (10 m) and the leader links
/// of followers 2 and 3 (20 m, 30 m: 7.9 and 2.0 dB above the threshold) reach their
/// receivers; those of followers 4 and 5 (40 m, 50 m: 1.7 and 4.6 dB below) never do. So
/// links 7 and 9 of the platoon, and they alone, lose every beacon, in every run. The others
/// lose a few: the leader and followers 4 and 5 cannot hear each other, so now and then their
/// beacons of a step overlap in the air at a receiver between them (hidden terminals, which
/// ns-3's 802.11p has), and the weaker is lost. With no chain for links 7 and 9 there is no
/// prediction, and the error, fit.json and the report name those links by their vehicles.
#[test]
fn each_look_ahead_link_gets_its_own_ns3_outcome() {
    let _ = python();
    let dir = scratch("ns3-lookahead-links");
    let f = cacc(&dir, "links", 20, "", &ns3(11.0));
    let out = dir.join("out");
    let o = run_scene(
        "cosim",
        f.to_str().unwrap(),
        &out,
        &["--runs", "4", "--workers", "1"],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    for (link, to) in [(7, 4), (9, 5)] {
        let said =
            format!("link {link} (vehicle {to} from vehicle 0) received none of its 42 beacons");
        assert!(err.contains(&said), "{err}");
    }
    let t = traces(&out);
    assert_eq!(
        t.len(),
        4 * 21 * 9,
        "every run, step and link has its beacon"
    );
    let mut got = [0usize; 9];
    for &(_, _, link, received) in &t {
        got[link - 1] += usize::from(received);
    }
    for (l, &g) in got.iter().enumerate() {
        let link = l + 1;
        match link {
            7 | 9 => assert_eq!(g, 0, "link {link} {:?}: {got:?}", ENDS[l]),
            // Collisions of hidden terminals cost a few (see above), never most.
            _ => assert!(g >= 4 * 21 * 3 / 4, "link {link} {:?}: {got:?}", ENDS[l]),
        }
    }
    // What the controller sent back to relay is, step by step, the masks ns-3 gave: the
    // recording's commands against its states.
    let script = r#"
import json, sys
from mcap.reader import make_reader
states, commands = {}, {}
with open(sys.argv[1], "rb") as f:
    for _, channel, message in make_reader(f).iter_messages():
        m = json.loads(message.data)
        if channel.topic == "/platoon/state":
            states[(m["run"], m["step"])] = m["link"]["received"]
        elif channel.topic == "/platoon/command":
            commands[(m["run"], m["step"])] = m["theta"]
assert commands and set(commands) <= set(states), (len(commands), len(states))
bad = [(k, states[k], t) for k, t in commands.items() if states[k] != t]
print(json.dumps({"commands": len(commands), "bad": bad[:3], "masks": sorted({tuple(t) for t in commands.values()})}))
"#;
    let o = std::process::Command::new(python())
        .args(["-c", script, out.join("cosim.mcap").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["commands"], 4 * 20, "{v}");
    assert_eq!(v["bad"], serde_json::json!([]), "{v}");
    // Followers 4 and 5 (members 4, 5) never have their leader bit (bit 1).
    for m in v["masks"].as_array().unwrap() {
        assert!(
            m[4].as_u64().unwrap() & 2 == 0 && m[5].as_u64().unwrap() & 2 == 0,
            "{v}"
        );
    }
    let fit = json(&out.join("fit.json"));
    assert_eq!(fit["never_received"], serde_json::json!([7, 9]));
    let links = fit["links"].as_array().unwrap();
    assert_eq!(links.len(), 9);
    for (l, (to, from)) in links.iter().zip(ENDS) {
        assert_eq!(
            (l["receiver"].as_u64(), l["sender"].as_u64()),
            (Some(to), Some(from)),
            "{l}"
        );
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("No verdict"), "{html}");
    assert!(html.contains("<td>7 (4 from 0)</td>"), "{html}");
    for gone in ["fit.toml", "summary.json", "stats.csv"] {
        assert!(!out.join(gone).exists(), "{gone}: no chain to predict from");
    }
}

/// At 30 dBm every link of the platoon arrives (the longest, 50 m, is 14.4 dB above the
/// threshold): each link's fitted chain is the ideal one, and the runs tested (2 and 3) are
/// those of the same platoon on ideal links drawn by the controller, trajectory for
/// trajectory, through a leader's braking. `platoon report --from-recording` rebuilds the
/// comparison from the recording alone: its fit per link, its test half, the same summary.
#[test]
fn perfect_ns3_links_give_the_presets_ideal_link_cosim() {
    let _ = python();
    let dir = scratch("ns3-lookahead-perfect");
    let brake =
        "segments = [\n  { until = 1.0, accel = 0.0 },\n  { until = 2.0, accel = -2.0 },\n]";
    let a = cacc(&dir, "perfect", 30, brake, &ns3(30.0));
    let b = cacc(
        &dir,
        "ideal",
        30,
        brake,
        "[channels]\nmodel = \"independent\"\nseed = 3",
    );
    // The independent file needs each link's p: every one 1.
    let text = std::fs::read_to_string(&b)
        .unwrap()
        .replace("min_gap = 1.0\n", "min_gap = 1.0\np = 1.0\n");
    std::fs::write(&b, text).unwrap();
    let (oa, ob) = (dir.join("out-ns3"), dir.join("out-ideal"));
    let args = ["--runs", "4", "--keep-trajectories", "4", "--workers", "1"];
    for (f, o) in [(&a, &oa), (&b, &ob)] {
        let r = run_scene("cosim", f.to_str().unwrap(), o, &args);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    let t = traces(&oa);
    assert_eq!(t.len(), 4 * 31 * 9);
    assert!(t.iter().all(|r| r.3 == 1), "every beacon received");
    let fit = std::fs::read_to_string(oa.join("fit.toml")).unwrap();
    assert!(
        fit.contains(&format!("loss_bad = [{}]", ["0.0"; 9].join(", "))),
        "{fit}"
    );
    let s = json(&oa.join("summary.json"));
    assert_eq!(s["runs"], 2, "half the runs are tested");
    assert_eq!(s["channel_model"], "gilbert-elliott", "{s}");
    // The kept trajectories are the tested runs', the ideal-link cosim's runs 2 and 3.
    let ta = std::fs::read_to_string(oa.join("trajectories.csv")).unwrap();
    let tb = std::fs::read_to_string(ob.join("trajectories.csv")).unwrap();
    let tested = tested_half(&tb);
    assert_eq!(ta.lines().count(), 2 * 31 * 5 + 1);
    assert!(
        ta.lines().eq(tested.iter().copied()),
        "the ns-3 runs' trajectories are the ideal-link ones"
    );
    // Not vacuous: the leader braked and the spacing errors moved.
    let zeta: f64 = ta
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(3).unwrap().parse::<f64>().unwrap().abs())
        .fold(0.0, f64::max);
    assert!(zeta > 1e-3, "largest |ζ| {zeta}");
    // Rebuilt from the recording: the same summary, statistics and fit.
    let keep: Vec<(String, Vec<u8>)> = ["summary.json", "stats.csv", "fit.toml", "fit.json"]
        .iter()
        .map(|f| (f.to_string(), std::fs::read(oa.join(f)).unwrap()))
        .collect();
    for (f, _) in &keep {
        std::fs::remove_file(oa.join(f)).unwrap();
    }
    let o = platoon(&["report", oa.to_str().unwrap(), "--from-recording"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (f, bytes) in keep {
        assert!(
            std::fs::read(oa.join(&f)).unwrap() == bytes,
            "{f} rebuilt differs"
        );
    }
}

/// What has no chain before a co-simulation refuses a look-ahead ns-3 file, naming the model
/// and what to do; `p` and `channels.calibration` are refused by name; cosim needs 4 runs.
#[test]
fn look_ahead_ns3_files_are_refused_where_there_is_no_chain() {
    let dir = scratch("ns3-lookahead-refused");
    let f = cacc(&dir, "refused", 10, "", &ns3(20.0));
    let path = f.to_str().unwrap();
    let out = |d: &str| dir.join(d).to_str().unwrap().to_string();
    for args in [
        vec!["analyze".to_string(), path.into()],
        vec!["predict".into(), path.into(), "--out".into(), out("p")],
        vec![
            "simulate".into(),
            path.into(),
            "--runs".into(),
            "10".into(),
            "--out".into(),
            out("s"),
        ],
        vec![
            "sweep".into(),
            path.into(),
            "--set".into(),
            "vehicles.1.engine_lag=0.4:0.6:2".into(),
            "--out".into(),
            out("w"),
        ],
        vec!["check".into(), path.into(), "--out".into(), out("k")],
        vec!["design".into(), path.into(), "--out".into(), out("d")],
    ] {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = platoon(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("channels.model = \"ns3\""), "{args:?}: {err}");
        assert!(err.contains("platoon cosim"), "{args:?}: {err}");
    }
    for d in ["p", "s", "w", "k", "d"] {
        assert!(!dir.join(d).exists(), "{d}: nothing written");
    }
    let o = run_scene("cosim", path, &dir.join("c"), &["--runs", "3"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("at least 4 runs"), "{err}");
    assert!(!dir.join("c").exists(), "nothing written");
    let text = std::fs::read_to_string(&f).unwrap();
    for (edit, field) in [
        (
            text.replace("min_gap = 1.0\n", "min_gap = 1.0\np = 0.9\n"),
            "vehicles[0].p",
        ),
        (
            text.replace("seed = 3", "seed = 3\ncalibration = \"fit.toml\""),
            "channels.calibration",
        ),
    ] {
        let g = dir.join("bad.toml");
        std::fs::write(&g, edit).unwrap();
        let o = platoon(&["analyze", g.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{field}: {err}");
        assert!(err.contains(&format!("field `{field}`")), "{field}: {err}");
    }
}
