//! Faults: a bridge killed mid-run, lost, duplicated and reordered messages (the bridge's
//! test-only fault layer, `PLATOON_BRIDGE_FAULT`), the controller killed mid-ensemble. Each is
//! noticed, named with its run and step, and loses no completed run. Real SUMO, real Zenoh on
//! loopback; every wait is bounded.

use crate::common::{cosim_straight, python, root, scratch};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// `platoon cosim straight --runs R --workers 1 --batch B ...` with the bridge fault `fault`.
fn cosim_with_fault(fault: &str, dir: &Path, runs: &str, batch: &str) -> Output {
    cosim_straight()
        .args([
            "--runs",
            runs,
            "--batch",
            batch,
            "--workers",
            "1",
            "--step-timeout",
            "2",
            "--out",
            dir.to_str().unwrap(),
        ])
        .env("PLATOON_BRIDGE_FAULT", fault)
        .current_dir(root())
        .output()
        .unwrap()
}

/// Messages per topic of an MCAP file, read with the Python `mcap` package's streaming
/// reader, which also reads a file whose writer died (up to its last complete record), and
/// whether the file ended cleanly.
fn mcap_counts(file: &Path) -> serde_json::Value {
    let script = r#"
import json, sys
from collections import Counter
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message, Footer
counts, topics, clean = Counter(), {}, False
with open(sys.argv[1], "rb") as f:
    try:
        for r in StreamReader(f, emit_chunks=False).records:
            if isinstance(r, Channel):
                topics[r.id] = r.topic
            elif isinstance(r, Message):
                json.loads(r.data)
                counts[topics[r.channel_id]] += 1
            elif isinstance(r, Footer):
                clean = True
    except Exception as e:
        print("stopped at:", type(e).__name__, e, file=sys.stderr)
print(json.dumps({"counts": counts, "clean": clean}))
"#;
    let o = Command::new(python())
        .args(["-c", script, file.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The bridge SIGKILLs itself in run 2 at step 50. Its liveliness token goes, so the controller
/// notices at once (not by the step timeout), fails naming the run and the step, and keeps the
/// two completed runs: recorded, compared and reported, with the failed run stated. Alone
/// (`--batch 1`) and in batches of two, where run 2's batch (runs 2 and 3) is lost with it.
#[test]
fn a_killed_bridge_fails_the_run_and_keeps_the_others() {
    for batch in ["1", "2"] {
        let dir = scratch(&format!("fault-kill-{batch}"));
        killed_bridge(&dir, batch);
    }
}

fn killed_bridge(dir: &Path, batch: &str) {
    let out = cosim_with_fault("kill:2:50", dir, "5", batch);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("run 2 (") && err.contains("step 50"), "{err}");
    if batch == "2" {
        assert!(err.contains("batch of runs 2..3"), "{err}");
    }
    assert!(
        err.contains("the bridge is gone"),
        "noticed through liveliness: {err}"
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["runs"], 2);
    let report = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(
        report.contains("A run failed and is left out of the statistics"),
        "the report says so"
    );
    let stats = std::fs::read_to_string(dir.join("stats.csv")).unwrap();
    assert_eq!(stats.lines().count(), 1 + 201 * 10);
    let m = mcap_counts(&dir.join("cosim.mcap"));
    assert_eq!(m["clean"], true);
    assert_eq!(m["counts"]["/platoon/state"], 2 * 201, "{m}");
    assert_eq!(m["counts"]["/platoon/tracking"], 2 * 201, "{m}");
}

/// A lost, a duplicated and a reordered state message: the sequence numbers catch each one, and
/// the run fails loudly with its run and step; alone, in batches of two (run 1 then
/// shares its batch message with run 0, and both are lost: the run before the batch is kept),
/// and in batches sent in two halves per step.
#[test]
fn lost_duplicated_and_reordered_messages_fail_loudly() {
    // (runs, batch, the run the error names, the runs kept, the faults and what each says)
    let cases: [(&str, &str, u64, u64, &[(&str, &str)]); 3] = [
        // In batches of two: run 2's batch (runs 2 and 3) is lost, the batch before is kept.
        (
            "5",
            "2",
            2,
            2,
            &[
                (
                    "drop:2:30",
                    "step 30: batch of runs 2..3: no state from the bridge within 2.0 s",
                ),
                (
                    "duplicate:2:30",
                    "step 31: batch of runs 2..3: states for step 30 arrived at step 31: lockstep broken",
                ),
                (
                    "reorder:2:30",
                    "step 30: batch of runs 2..3: states for step 29 arrived at step 30: lockstep broken",
                ),
            ],
        ),
        // In batches of 30 runs (330 vehicles), whose states go in two halves per step (runs
        // 30..44 and 45..59 of the second batch): a fault in either half is caught, and the
        // first batch is kept.
        (
            "60",
            "30",
            30,
            30,
            &[
                (
                    "drop:50:30",
                    "step 30: batch of runs 30..59: no state from the bridge within 2.0 s",
                ),
                (
                    "duplicate:50:30",
                    "step 31: batch of runs 30..59: states for step 30 arrived at step 31: lockstep broken",
                ),
                (
                    "reorder:50:30",
                    "step 30: batch of runs 30..59: states for step 29 arrived at step 30: lockstep broken",
                ),
                (
                    "duplicate:35:30",
                    "step 30: batch of runs 30..59: the state of run 30 where run 45 belongs",
                ),
            ],
        ),
        // Alone: the run before is kept.
        (
            "3",
            "1",
            1,
            1,
            &[
                ("drop:1:30", "step 30: no state from the bridge within 2.0 s"),
                (
                    "duplicate:1:30",
                    "step 31: state for step 30 arrived at step 31: lockstep broken",
                ),
                (
                    "reorder:1:30",
                    "step 30: state for step 29 arrived at step 30: lockstep broken",
                ),
            ],
        ),
    ];
    for (runs, batch, named, kept, faults) in cases {
        for (fault, says) in faults {
            let dir = scratch(&format!("fault-b{batch}-{}", fault.replace(':', "-")));
            let out = cosim_with_fault(fault, &dir, runs, batch);
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{fault}: {err}");
            assert!(
                err.contains(&format!("run {named} (")) && err.contains(says),
                "{fault}: {err}"
            );
            let summary: serde_json::Value =
                serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
            assert_eq!(summary["runs"], kept, "{fault}: the runs before are kept");
        }
    }
}

/// The processes whose parent is `pid`, with their state letter.
fn children(pid: u32) -> Vec<(u32, char)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else {
            continue;
        };
        // pid (comm) state ppid ...: comm may hold spaces, so split after the last ')'.
        let rest = &stat[stat.rfind(')').unwrap() + 2..];
        let mut f = rest.split(' ');
        let state = f.next().unwrap().chars().next().unwrap();
        let ppid: u32 = f.next().unwrap().parse().unwrap();
        if ppid == pid {
            out.push((p, state));
        }
    }
    out
}

fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| {
            !matches!(
                s[s.rfind(')').unwrap() + 2..].chars().next(),
                Some('Z') | Some('X')
            )
        })
        .unwrap_or(false)
}

/// The controller is SIGKILLed mid-ensemble: its worker bridges notice (the coordinator's and
/// the run's liveliness tokens go) and exit within 2 s, closing SUMO, with no process left
/// behind; and
/// the MCAP file written so far stays readable up to its last completed chunk.
#[test]
fn a_killed_controller_leaves_no_orphans_and_a_readable_recording() {
    let dir = scratch("fault-controller");
    let mut controller = cosim_straight()
        .args([
            "--runs",
            "400",
            "--workers",
            "2",
            "--out",
            dir.to_str().unwrap(),
        ])
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = controller.id();
    let mcap = dir.join("cosim.mcap");
    // Wait until a few runs are recorded (the file grows by one chunk per finished run).
    let end = Instant::now() + Duration::from_secs(60);
    while std::fs::metadata(&mcap).map_or(0, |m| m.len()) < 200_000 {
        assert!(Instant::now() < end, "the co-simulation did not start");
        assert!(
            controller.try_wait().unwrap().is_none(),
            "the controller ended early"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let bridges: Vec<u32> = children(pid).into_iter().map(|(p, _)| p).collect();
    assert_eq!(bridges.len(), 2, "two worker bridges");
    let grandchildren: Vec<u32> = bridges
        .iter()
        .flat_map(|b| children(*b))
        .map(|(p, _)| p)
        .collect();
    controller.kill().unwrap();
    controller.wait().unwrap();
    let killed = Instant::now();
    while bridges.iter().any(|b| alive(*b)) {
        if killed.elapsed() > Duration::from_secs(2) {
            let st: Vec<String> = bridges
                .iter()
                .map(|b| std::fs::read_to_string(format!("/proc/{b}/stat")).unwrap_or_default())
                .collect();
            panic!("the bridges outlived their controller: {st:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // libsumo runs SUMO inside the bridge; nothing the bridges started may survive either.
    for g in grandchildren {
        assert!(!alive(g), "process {g} of a bridge survived");
    }
    let m = mcap_counts(&mcap);
    assert_eq!(m["clean"], false, "the writer died");
    let states = m["counts"]["/platoon/state"].as_u64().unwrap();
    assert!(
        states >= 201 && states.is_multiple_of(201),
        "whole runs only, at least one: {m}"
    );
}

/// SUMO misbehaving is a fact of a run, not a crash: members that reach the end of the road
/// and are removed, and collisions, are listed per run and member with their first step in
/// `departures.json`; the points without data are left out, with no NaN in the files.
#[test]
fn sumo_events_are_reported_per_run() {
    let dir = scratch("events-road-end");
    crate::common::run_ok(
        "cosim",
        "tests/fixtures/scenes/road-end.toml",
        &dir,
        &["--runs", "2"],
    );
    let d: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("departures.json")).unwrap()).unwrap();
    let events = d["events"].as_array().unwrap();
    for run in 0..2 {
        let leader = events
            .iter()
            .find(|e| e["run"] == run && e["kind"] == "missing" && e["vehicle"] == 0)
            .unwrap_or_else(|| panic!("run {run}: the leader leaves the road: {events:?}"));
        // 300 m from the end at 35 m/s: gone within ten steps, and never back.
        let first = leader["first_step"].as_u64().unwrap();
        assert!((5..=12).contains(&first), "{leader}");
        assert_eq!(leader["steps"].as_u64().unwrap(), 61 - first, "{leader}");
    }
    for name in ["stats.csv", "summary.json", "report.html"] {
        let text = std::fs::read_to_string(dir.join(name)).unwrap();
        assert!(!text.to_lowercase().contains("nan"), "{name} has a NaN");
    }
    let summary = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(summary.contains("left out of the coverage"), "{summary}");

    let dir = scratch("events-collisions");
    crate::common::run_ok(
        "cosim",
        "sumo_scenarios/straight/homogeneous-p080.toml",
        &dir,
        &["--runs", "3"],
    );
    let d: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("departures.json")).unwrap()).unwrap();
    let collided: Vec<_> = d["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "collided")
        .collect();
    assert!(
        !collided.is_empty(),
        "collisions at p = 0.8 with the limits off"
    );
    assert!(collided
        .iter()
        .all(|e| e["first_step"].as_u64().unwrap() > 0 && e["steps"].as_u64().unwrap() >= 1));
}

/// A worker that asks for its next run only after the ensemble's last run is done (here half a
/// second late, as a slow worker may) is still told there is no more work, and exits on its
/// own: it is not left asking until it is stopped (which it was, 5 s later, while the pool
/// dropped its answers with the schedule: the intermittent stall of issue 24).
#[test]
fn a_worker_that_asks_late_is_told_there_is_no_more_work() {
    let dir = scratch("fault-late-ask");
    let out = cosim_with_fault("late-ask:0:500", &dir, "4", "2");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(!err.contains("warning: worker bridge"), "{err}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["runs"], 4);
}
