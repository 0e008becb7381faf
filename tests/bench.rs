//! `platoon bench` cannot lie: a baseline that fails fails the bench, every baseline script
//! reads the files the bench gives it, and `--compare` flags a fallen ratio. No timings are
//! asserted: the ratios themselves are the bench's business, not the tests'.

use crate::common::{platoon, python, root, scratch};
use std::process::Command;

/// A baseline that cannot read its scenario fails the bench, naming the baseline and its error,
/// and no figure is written: the numpy Monte Carlo has no Gilbert–Elliott channel.
#[test]
fn a_failing_baseline_fails_the_bench() {
    let _ = python();
    let dir = scratch("bench-broken-baseline");
    let out = platoon(&[
        "bench",
        "--only",
        "monte-carlo",
        "--quick",
        "--scenario",
        "sumo_scenarios/checks/gilbert-elliott-bursts.toml",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the bench passed: {err}");
    assert!(
        err.contains("baseline numpy Monte Carlo (tuned)") && err.contains("p_good_to_bad"),
        "{err}"
    );
    assert!(!dir.join("bench.json").exists());
}

/// Every baseline script runs on the files the bench hands it, `[expect]` tables and `[sumo]`
/// scenes included, and prints its figure: the numpy Monte Carlo on the paper's examples, the
/// co-simulation baselines on the straight road and the motorway (a few steps of real SUMO).
#[test]
fn every_baseline_reads_the_benchs_files() {
    let py = python();
    let script = root().join("tools/numpy_mc_baseline.py");
    for file in [
        "sumo_scenarios/paper/homogeneous-p090.toml",
        "sumo_scenarios/paper/to-hold.toml",
        "sumo_scenarios/straight/straight.toml",
    ] {
        let o = Command::new(&py)
            .arg(&script)
            .arg(root().join(file))
            .args(["--runs", "20", "--steps", "5"])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{file}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert!(v["seconds"].as_f64().is_some_and(|s| s > 0.0), "{v}");
    }
    let script = root().join("tools/cosim_baselines.py");
    for file in [
        "sumo_scenarios/straight/straight.toml",
        "sumo_scenarios/motorway/motorway.toml",
    ] {
        for lp in ["traci-subscribe", "libsumo"] {
            let o = Command::new(&py)
                .arg(&script)
                .arg(root().join(file))
                .args(["--loop", lp, "--steps", "3", "--runs", "2"])
                .output()
                .unwrap();
            assert!(
                o.status.success(),
                "{file} {lp}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let text = String::from_utf8_lossy(&o.stdout);
            let last = text.lines().last().unwrap_or("");
            assert!(
                serde_json::from_str::<serde_json::Value>(last).is_ok(),
                "{file} {lp}: {text}"
            );
        }
    }
}

/// `--compare` against a reference: a ratio far above today's is reported as fallen and fails
/// the bench; one far below passes. The committed reference parses and is compared row by row.
#[test]
fn compare_flags_a_fallen_ratio() {
    let _ = python();
    let dir = scratch("bench-compare");
    let reference = |speedup: f64| {
        let file = dir.join(format!("reference-{speedup}.json"));
        let doc = serde_json::json!({"machine": "test", "rows": [
            {"what": "calibrated test vs the simulation it tests (s)", "n": 10,
             "structured_s": 1.0, "dense_s": speedup, "speedup": speedup, "baseline_ran": true}]});
        std::fs::write(&file, doc.to_string()).unwrap();
        file
    };
    let bench = |compare: &std::path::Path| {
        platoon(&[
            "bench",
            "--only",
            "monte-carlo",
            "--quick",
            "--compare",
            compare.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ])
    };
    let high = bench(&reference(1e6));
    let text = String::from_utf8_lossy(&high.stdout);
    assert!(!high.status.success(), "{text}");
    assert!(
        text.contains("1 of 1 ratios fell by more than 25%")
            && text.contains("calibrated test vs the simulation it tests (s) (N = 10)"),
        "{text}"
    );
    let low = bench(&reference(1e-6));
    let text = String::from_utf8_lossy(&low.stdout);
    assert!(
        low.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&low.stderr)
    );
    assert!(
        text.contains("1 ratios against the reference, none fell"),
        "{text}"
    );
    // The bench.json written carries, row by row, whether the baseline ran.
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("bench.json")).unwrap()).unwrap();
    let rows = written["rows"].as_array().unwrap();
    assert!(rows.len() >= 5);
    assert!(rows.iter().all(|r| r["baseline_ran"] == true), "{written}");
    // The committed reference is a bench.json the comparison reads.
    let committed = root().join("docs/bench/reference.json");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&committed).unwrap()).unwrap();
    assert!(r["rows"].as_array().is_some_and(|rows| rows
        .iter()
        .any(|x| x["what"] == "Monte Carlo engine vs numpy loop, tuned (s)")));
    let bad = dir.join("not-a-bench.json");
    std::fs::write(&bad, "{}").unwrap();
    let o = bench(&bad);
    assert_eq!(o.status.code(), Some(2), "bad input: exit 2");
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a bench.json"));
}
