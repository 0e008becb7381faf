//! No silent departures: wherever SUMO does not do what the controller commanded, the
//! co-simulation reports it, with its kind and step (realised-motion check, libsumo's own
//! reports), and routes that SUMO cannot drive lane by lane are bad input before the run.
//! Real SUMO (the pip package, headless) and real Zenoh on loopback, on committed scenes and on
//! networks shipped with SUMO.

use crate::common::{platoon, root, run_ok, run_scene, scratch};
use std::collections::BTreeMap;
use std::path::Path;

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Per run, the earliest step of any event in `departures.json`, and every event.
fn earliest_events(dir: &Path) -> (BTreeMap<u64, u64>, Vec<serde_json::Value>) {
    let d = json(&dir.join("departures.json"));
    let events = d["events"].as_array().unwrap().clone();
    let mut first = BTreeMap::new();
    for e in &events {
        let (run, k) = (
            e["run"].as_u64().unwrap(),
            e["first_step"].as_u64().unwrap(),
        );
        let f = first.entry(run).or_insert(k);
        *f = (*f).min(k);
    }
    (first, events)
}

/// Per run, the first step at which a follower's position in `a` and `b` (two
/// `trajectories.csv`) differs by more than 1e-6 m.
fn first_difference(a: &Path, b: &Path) -> BTreeMap<u64, Option<u64>> {
    let read = |p: &Path| -> BTreeMap<(u64, u64, u64), f64> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (
                    (
                        f[0].parse().unwrap(),
                        f[1].parse().unwrap(),
                        f[2].parse().unwrap(),
                    ),
                    f[3].parse().unwrap(),
                )
            })
            .collect()
    };
    let (a, b) = (read(a), read(b));
    assert_eq!(a.len(), b.len(), "the same rows");
    let mut out: BTreeMap<u64, Option<u64>> = BTreeMap::new();
    for (key, x) in &a {
        let y = b[key];
        let e = out.entry(key.0).or_insert(None);
        if (x - y).abs() > 1e-6 && e.is_none_or(|k| key.1 < k) {
            *e = Some(key.1);
        }
    }
    out
}

/// The invariant for one scenario: for every run, `cosim` equals `simulate` within 1e-6 m,
/// or a reported event sits at or before the first step where they differ. Returns the
/// co-simulation's folder.
fn invariant(tag: &str, file: &Path, runs: &str) -> std::path::PathBuf {
    let (c, s) = (
        scratch(&format!("dep-{tag}")),
        scratch(&format!("dep-{tag}-sim")),
    );
    let f = file.to_str().unwrap();
    for (verb, dir) in [("cosim", &c), ("simulate", &s)] {
        let out = platoon(&[
            verb,
            f,
            "--runs",
            runs,
            "--keep-trajectories",
            runs,
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{verb} {tag}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let diff = first_difference(&c.join("trajectories.csv"), &s.join("trajectories.csv"));
    let (first, events) = earliest_events(&c);
    assert_eq!(diff.len(), runs.parse::<usize>().unwrap());
    for (run, d) in &diff {
        if let Some(d) = d {
            let e = first.get(run).copied();
            assert!(
                e.is_some_and(|e| e <= *d),
                "{tag} run {run}: cosim departs from simulate at step {d}, and the first reported event is {e:?}: {events:?}"
            );
        }
    }
    c
}

/// A scenario in a scratch folder on a network inside the SUMO package.
fn package_scene(tag: &str, sumo: &str, extra_leader: &str) -> std::path::PathBuf {
    let dir = scratch(&format!("dep-scene-{tag}"));
    let text = format!(
        r#"name = "{tag}"
step_length = 1.0
steps = 100

[leader]
{extra_leader}

[[vehicles]]
count = 4
plant = {{ zeros = [], poles = [1.0], gain = 1.0 }}
controller = {{ zeros = [0.0, 0.88], poles = [1.0, -0.79, 0.8], gain = 0.27 }}
headway = 4.0
strategy = "hold-error-and-control"
p = 0.9
length = 5.0
min_gap = 2.0

[channels]
model = "independent"
seed = 5

[sumo]
{sumo}
"#
    );
    let file = dir.join(format!("{tag}.toml"));
    std::fs::write(&file, text).unwrap();
    file
}

/// A lane that ends on the route: with lane changes off the scenario is bad input before
/// the run, with the field, the edge pair, the lane and the fix, on a committed network
/// (checked by the scenario reader) and on one inside the SUMO package (checked by the
/// bridge); with strategic lane changes the platoon drives it, every lane change reported
/// with its step, and the motion stays exactly the model's.
#[test]
fn a_lane_that_ends_on_the_route_is_bad_input_or_driven_with_reported_lane_changes() {
    let off = root().join("sumo_scenarios/checks/lane-end/lanes-off.toml");
    let dir = scratch("dep-lane-end-off");
    let f = off.to_str().unwrap();
    for (verb, args) in [
        ("analyze", vec!["analyze", f]),
        (
            "cosim",
            vec!["cosim", f, "--runs", "2", "--out", dir.to_str().unwrap()],
        ),
    ] {
        let out = platoon(&args);
        assert_eq!(out.status.code(), Some(2), "{verb}");
        let err = String::from_utf8_lossy(&out.stderr);
        for want in [
            "field `sumo.route`",
            "lane \"e2_1\" of edge \"e2\" has no connection to edge \"e3\"",
            "e1_1 -> e2_1",
            "choose depart_lane = 0, or set sumo.lane_changes = \"strategic\"",
        ] {
            assert!(err.contains(want), "{verb}: {want}: {err}");
        }
    }
    // The issue's route on SUMO's own highway network: the bridge says it, exit 2, and no
    // recording is left that looks like a run.
    let dir = scratch("dep-highway-off");
    let out = run_scene(
        "cosim",
        "tests/fixtures/scenes/highway-lanes-off.toml",
        &dir,
        &["--runs", "2"],
    );
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("sumo.route: with lane_changes = \"off\" the platoon cannot drive this route: lane \"E0_0\" of edge \"E0\" has no connection to edge \"191842213\""), "{err}");
    assert!(
        err.contains("set sumo.lane_changes = \"strategic\""),
        "{err}"
    );
    assert!(!dir.join("cosim.mcap").exists());

    for (tag, scene, members) in [
        (
            "lane-end",
            root().join("sumo_scenarios/checks/lane-end/lanes-strategic.toml"),
            6,
        ),
        (
            "highway",
            root().join("tests/fixtures/scenes/highway-lanes-strategic.toml"),
            11,
        ),
    ] {
        let c = invariant(tag, &scene, "2");
        let (_, events) = earliest_events(&c);
        for run in 0..2u64 {
            let changes: Vec<_> = events
                .iter()
                .filter(|e| e["run"] == run && e["kind"] == "lane_change")
                .collect();
            // Every member leaves the lane that ends (the leader too), once.
            assert_eq!(changes.len(), members, "{tag} run {run}: {events:?}");
            assert!(changes
                .iter()
                .all(|e| e["steps"] == 1 && e["first_step"].as_u64().unwrap() >= 1));
        }
        assert!(
            events.iter().all(|e| e["kind"] == "lane_change"),
            "{tag}: nothing but lane changes: {events:?}"
        );
        let s = json(&c.join("summary.json"));
        assert_eq!(
            s["sumo_departures"]["kinds"][0]["kind"], "lane_change",
            "{s}"
        );
        let html = std::fs::read_to_string(c.join("report.html")).unwrap();
        assert!(html.contains("What SUMO did differently"), "{tag}");
    }
}

/// A red light stops a leader whose profile says drive on (limits respected): the
/// realised-motion event comes at the step the leader's realised displacement first differs
/// from its profile (computed here from the recording and the profile), with its kind, and
/// before any collision.
#[test]
fn a_red_light_is_reported_at_the_step_it_holds_the_leader_back() {
    let dir = scratch("dep-red-light");
    run_ok(
        "cosim",
        "tests/fixtures/scenes/red-light.toml",
        &dir,
        &["--runs", "2"],
    );
    let file = root().join("tests/fixtures/scenes/red-light.toml");
    let s = platoon_scenario::Scenario::load(&file).unwrap();
    let y0 = s.leader_trajectory();
    let rec = platoon_cosim::record::read(&std::fs::read(dir.join("cosim.mcap")).unwrap()).unwrap();
    let (_, events) = earliest_events(&dir);
    for (run, r) in &rec.runs {
        let p: Vec<f64> = r.leader.values().copied().collect();
        let held = (1..p.len())
            .find(|&k| ((p[k] - p[k - 1]) - (y0[k] - y0[k - 1])).abs() > 1e-6)
            .expect("the light holds the leader back");
        let leader: Vec<_> = events
            .iter()
            .filter(|e| e["run"] == *run && e["vehicle"] == 0 && e["kind"] != "clipped")
            .collect();
        let first = leader
            .iter()
            .min_by_key(|e| e["first_step"].as_u64().unwrap())
            .unwrap_or_else(|| panic!("run {run}: no leader event: {events:?}"));
        assert_eq!(
            first["first_step"].as_u64(),
            Some(held as u64),
            "run {run}: {first}"
        );
        assert_eq!(first["kind"], "red_light", "run {run}: {first}");
        for e in events
            .iter()
            .filter(|e| e["run"] == *run && e["kind"] == "collided")
        {
            assert!(e["first_step"].as_u64().unwrap() > held as u64, "{e}");
        }
    }
    let summary = json(&dir.join("summary.json"));
    let kinds: Vec<&str> = summary["sumo_departures"]["kinds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k["kind"].as_str().unwrap())
        .collect();
    assert!(kinds.contains(&"red_light"), "{kinds:?}");
    // The profile was not realised: each run is predicted given its recorded leader, the
    // leader's events are its motion (not the followers' departures), and the profile's
    // prediction is kept beside for the report.
    assert_eq!(summary["leader_conditional"], true, "{summary}");
    assert!(dir.join("prediction_profile.csv").exists());
    assert!(dir.join("leader.csv").exists());
    // Per run, the first follower event: the leader's red light does not end the linear model.
    let steps = summary["steps"].as_u64().unwrap();
    for (r, until) in summary["linear_until"]["per_run"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        let follower = events
            .iter()
            .filter(|e| e["run"] == r as u64 && e["vehicle"] != 0)
            .filter_map(|e| e["first_step"].as_u64())
            .min()
            .unwrap_or(steps + 1);
        assert_eq!(until.as_u64(), Some(follower), "run {r}: {summary}");
    }
}

/// The invariant on networks shipped with SUMO, limits off and no traffic: for every run,
/// `cosim` equals `simulate`, or an event is reported at or before the first step where they
/// differ; and no step is "not realised" for an unknown cause, which shows that the bridge's
/// shortcut (speeds not read back where SUMO must realise the command) is safe there. With
/// the limits on and background traffic, the same against the departures.
#[test]
fn cosim_equals_simulate_or_an_event_comes_first_on_real_networks() {
    let constant = "speed = 15.0";
    let gentle = "initial_speed = 0.0\nsegments = [{ until = 15.0, accel = 1.0 }]";
    let nets = [
        (
            "ramp",
            r#"net = "sumo:tools/game/ramp/ramp.net.xml"
route = ["gneE2", "offramp", "gneE3", "gneE7", "gneE8", "gneE11"]
depart_pos = 300.0
depart_lane = 1
respect_limits = false"#,
            constant,
        ),
        (
            "a10",
            r#"net = "sumo:tools/game/A10KW/osm.net.xml"
route = ["264306385", "264308375", "264308383", "4054057", "264308376"]
depart_pos = 300.0
depart_lane = 1
respect_limits = false"#,
            constant,
        ),
        (
            "square",
            r#"net = "sumo:tools/game/square/square.net.xml"
route = ["A0A1", "A1top0", "top0A1", "A1left1", "left1A1", "A1A0", "A0left0", "left0A0", "A0bottom0", "bottom0A0", "A0B0", "B0bottom1"]
depart_pos = 80.0
respect_limits = false"#,
            constant,
        ),
    ];
    // The committed motorway with its background traffic, by absolute path (the scene is
    // written to a scratch folder).
    let m = root().join("sumo_scenarios/motorway");
    let traffic = format!(
        r#"net = "{}"
routes = ["{}"]
route = ["main_in", "main_out"]
depart_pos = 400.0
respect_limits = true
vtype = {{ accel = 2.6, decel = 4.5, max_speed = 40.0 }}"#,
        m.join("motorway.net.xml").display(),
        m.join("traffic.rou.xml").display()
    );
    let nets = nets
        .iter()
        .map(|(t, s, l)| (*t, s.to_string(), *l))
        .chain([("motorway-traffic", traffic, gentle)]);
    for (tag, sumo, leader) in nets {
        let file = package_scene(tag, &sumo, leader);
        let c = invariant(tag, &file, "2");
        if !sumo.contains("respect_limits = true") {
            let (_, events) = earliest_events(&c);
            assert!(
                events.iter().all(|e| e["kind"] != "not_realised"),
                "{tag}: SUMO did not do what was commanded, with no known cause: {events:?}"
            );
        }
    }
}
