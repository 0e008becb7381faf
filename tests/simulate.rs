//! `platoon simulate` and `platoon report`: the output files, their reproducibility, and the
//! check rejecting a scenario that breaks the paper's assumptions.

use crate::common::{platoon, run_ok, run_scene, scratch};
use serde_json::Value;
use std::path::Path;

fn simulate(stem: &str, dir: &Path, extra: &[&str]) {
    run_ok("simulate", stem, dir, extra);
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn simulate_writes_stats_summary_trajectories_and_report() {
    let dir = scratch("simulate-files");
    simulate(
        "sumo_scenarios/paper/homogeneous-p090.toml",
        &dir,
        &["--runs", "400", "--keep-trajectories", "2"],
    );
    let stats = std::fs::read_to_string(dir.join("stats.csv")).unwrap();
    let mut lines = stats.lines();
    assert_eq!(
        lines.next(),
        Some("step,vehicle,predicted_mean,predicted_variance,simulated_mean,simulated_variance,mean_lo,mean_hi,variance_lo,variance_hi")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 201 * 10);
    for r in &rows {
        assert!(
            r[6] <= r[4] && r[4] <= r[7],
            "the mean interval contains the simulated mean: {r:?}"
        );
        assert!(
            r[8] <= r[5] && r[5] <= r[9],
            "the variance interval contains the simulated variance: {r:?}"
        );
    }
    let s = json(&dir.join("summary.json"));
    for key in [
        "runs",
        "seed",
        "mean_coverage",
        "variance_coverage",
        "vehicles",
        "assumptions",
        "conclusion",
    ] {
        assert!(!s[key].is_null(), "summary.json has {key}");
    }
    assert_eq!(s["runs"], 400);
    assert_eq!(s["assumptions"].as_array().unwrap().len(), 0);
    let v0 = &s["vehicles"][0];
    for key in [
        "index",
        "mean_coverage",
        "variance_coverage",
        "peak_predicted_variance",
        "peak_simulated_variance",
    ] {
        assert!(!v0[key].is_null(), "vehicles[0] has {key}");
    }
    let traj = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    assert_eq!(
        traj.lines().next(),
        Some("run,step,vehicle,position,zeta,theta,command")
    );
    assert_eq!(traj.lines().count(), 1 + 2 * 201 * 10);
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("<svg") && html.contains(s["conclusion"].as_str().unwrap()));
    assert!(!html.contains("<script"), "self-contained, no scripts");
}

#[test]
fn same_seed_gives_identical_files_and_report_regenerates() {
    let (a, b, c) = (
        scratch("simulate-seed-a"),
        scratch("simulate-seed-b"),
        scratch("simulate-seed-c"),
    );
    let file = "sumo_scenarios/paper/common-shock-heterogeneous.toml";
    simulate(file, &a, &["--runs", "300", "--seed", "5"]);
    simulate(file, &b, &["--runs", "300", "--seed", "5"]);
    simulate(file, &c, &["--runs", "300", "--seed", "6"]);
    for name in ["stats.csv", "summary.json", "analysis.json", "report.html"] {
        assert_eq!(
            std::fs::read(a.join(name)).unwrap(),
            std::fs::read(b.join(name)).unwrap(),
            "{name}"
        );
    }
    assert_ne!(
        std::fs::read(a.join("stats.csv")).unwrap(),
        std::fs::read(c.join("stats.csv")).unwrap()
    );
    let before = std::fs::read(a.join("report.html")).unwrap();
    std::fs::remove_file(a.join("report.html")).unwrap();
    let out = platoon(&["report", a.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(std::fs::read(a.join("report.html")).unwrap(), before);
}

/// Bursty losses are predicted exactly (the Markov jump system), not through the marginals:
/// on 20-step bursts at the paper's p = 0.9 the simulation confirms the Markov prediction,
/// whose verdict is the opposite of the paper's theory at the same p, and the report says so.
#[test]
fn bursty_losses_are_predicted_exactly() {
    let dir = scratch("simulate-ge");
    simulate(
        "sumo_scenarios/checks/gilbert-elliott-bursts.toml",
        &dir,
        &["--runs", "2000"],
    );
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["confirmed"], true, "{}", s["conclusion"]);
    assert!(s["variance_coverage"].as_f64().unwrap() >= 0.95);
    assert_eq!(s["verdict"], "not-mss");
    let a = s["assumptions"].as_array().unwrap();
    assert!(
        !a.iter()
            .any(|x| x.as_str().unwrap().contains("Assumption 2")),
        "{a:?}"
    );
    let an = json(&dir.join("analysis.json"));
    assert_eq!(an["bursty"]["independent_in_time"]["verdict"], "mss");
    assert!(an["rho_variance"].as_f64().unwrap() > 1.2);
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("If the losses were independent in time"));
    assert!(html.contains("Burstiness alone changes the verdict"));
}

#[test]
fn simulate_rejects_bad_arguments_with_exit_code_2() {
    let dir = scratch("simulate-bad");
    let out = run_scene(
        "simulate",
        "sumo_scenarios/paper/homogeneous-p090.toml",
        &dir,
        &["--runs", "1"],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--runs"));
    assert!(
        std::fs::read_dir(&dir).unwrap().next().is_none(),
        "nothing written"
    );
    let out = platoon(&["report", dir.to_str().unwrap()]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
