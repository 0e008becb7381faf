//! `platoon sweep`: the paper's two MSS-region cases (section 5.1), against the thresholds that
//! the independent numpy script `tools/paper_readings.py` computes (docs/paper-readings.md,
//! section 4), every grid point against `platoon analyze` of the same file, and bad input.

use crate::common::{analyze_json, platoon, root, scratch};
use std::path::Path;

/// `(p1, p2, mss)` of `sweep.csv`.
fn region(dir: &Path) -> Vec<(f64, f64, bool)> {
    let text = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "vehicles.1.p,vehicles.2.p,rho_mean,rho_variance,mean,variance,mss,ideal_hinf,mean_hinf,second_moment_gain,string_stable,string_reason"
    );
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[6] == "holds",
            )
        })
        .collect()
}

/// `platoon sweep SCENE --out DIR`, each `PATH=...` of `sets` as a `--set`, other words as
/// they are.
fn sweep(scene: &str, dir: &Path, sets: &[&str]) -> std::process::Output {
    let file = root().join(scene);
    let mut args = vec![
        "sweep",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ];
    for s in sets {
        if s.contains('=') {
            args.extend(["--set", s]);
        } else {
            args.push(s);
        }
    }
    platoon(&args)
}

const GRID: [&str; 2] = ["vehicles.1.p=0.05:1.0:20", "vehicles.2.p=0.05:1.0:20"];

/// Case 1, independent channels and K1 = K2 = K_VA: the rectangle p1, p2 > 0.20200.
#[test]
fn case1_region_is_the_rectangle() {
    let dir = scratch("sweep-case1");
    let out = sweep(
        "sumo_scenarios/paper/arrival-rates-case1-p050-p050.toml",
        &dir,
        &GRID,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = region(&dir);
    assert_eq!(r.len(), 400);
    for (p1, p2, mss) in r {
        assert_eq!(mss, p1 > 0.20200 && p2 > 0.20200, "p1 = {p1}, p2 = {p2}");
    }
    for f in [
        "sweep.json",
        "rho_mean.svg",
        "rho_variance.svg",
        "mss_region.svg",
        "string_region.svg",
        "report.html",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
}

/// Case 2, K1 = K_VA/p1 and K2 = 2 K_VA/(p1+p2): p1 > 0.57117 and p2 > p2*(p1), the threshold
/// moving with p1 (the interplay of the paper's figure).
#[test]
fn case2_region_has_the_interplay() {
    let dir = scratch("sweep-case2");
    let out = sweep(
        "sumo_scenarios/paper/arrival-rates-case2-p050-p090.toml",
        &dir,
        &GRID,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let threshold = [
        (0.6, 0.54839),
        (0.7, 0.47526),
        (0.8, 0.41283),
        (0.9, 0.36208),
        (1.0, 0.32236),
    ];
    let mut checked = 0;
    for (p1, p2, mss) in region(&dir) {
        if p1 < 0.57117 {
            assert!(!mss, "p1 = {p1} is below vehicle 1's threshold, p2 = {p2}");
        }
        if let Some((_, t)) = threshold.iter().find(|(a, _)| (a - p1).abs() < 1e-9) {
            assert_eq!(mss, p2 > *t, "p1 = {p1}, p2 = {p2}, p2* = {t}");
            checked += 1;
        }
    }
    assert_eq!(checked, 5 * 20);
}

/// Each grid point is the scenario file with the values put in: its radii equal those of
/// `platoon analyze` on that file, written out by hand, to the last digit.
#[test]
fn a_grid_point_equals_analyze_of_the_edited_file() {
    let dir = scratch("sweep-point");
    let scene = "sumo_scenarios/paper/arrival-rates-case1-p050-p050.toml";
    let out = sweep(
        scene,
        &dir,
        &["vehicles.2.p=0.3:0.3:1", "vehicles.1.headway=2.5:2.5:1"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    let point = &json["points"][0];
    // The same edit by text: the second `p = 0.5` and the first `headway`.
    let text = std::fs::read_to_string(root().join(scene)).unwrap();
    let first_p = text.find("\np = 0.5").unwrap();
    let second_p = first_p + 1 + text[first_p + 1..].find("\np = 0.5").unwrap();
    let mut edited = format!("{}\np = 0.3{}", &text[..second_p], &text[second_p + 8..]);
    let h = edited.find("headway = ").unwrap();
    let end = h + edited[h..].find('\n').unwrap();
    edited.replace_range(h..end, "headway = 2.5");
    let file = dir.join("edited.toml");
    std::fs::write(&file, edited).unwrap();
    let a = analyze_json(&file);
    assert_eq!(a["vehicles"][1]["p"], 0.3);
    assert_eq!(point["rho_mean"], a["rho_mean"]);
    assert_eq!(point["rho_variance"], a["rho_variance"]);
    // The string-stability columns too: the largest norms along the string, and the verdict.
    let largest = |key: &str| {
        a["string_stability"]["vehicles"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v[key].as_f64().unwrap())
            .fold(0.0, f64::max)
    };
    assert_eq!(point["ideal_hinf"].as_f64().unwrap(), largest("ideal_hinf"));
    assert_eq!(point["mean_hinf"].as_f64().unwrap(), largest("mean_hinf"));
    assert_eq!(
        point["second_moment_gain"].as_f64().unwrap(),
        largest("second_moment_gain")
    );
    let ss = &a["string_stability"];
    let keys = [
        "ideal_string_stable",
        "mean_string_stable",
        "variance_string_stable",
    ];
    let want = if keys.iter().any(|k| ss[k] == false) {
        "fails"
    } else if keys.iter().all(|k| ss[k] == true) {
        "holds"
    } else {
        "undetermined"
    };
    assert_eq!(point["string_stable"], want);
    // Not vacuous: the edit changed the verdict's numbers.
    let base = analyze_json(&root().join(scene));
    assert_ne!(point["rho_variance"], base["rho_variance"]);
    assert_ne!(
        point["ideal_hinf"].as_f64(),
        base["string_stability"]["vehicles"][0]["ideal_hinf"].as_f64()
    );
}

/// Bad axes and bad values: exit code 2, the field named, nothing written.
#[test]
fn sweep_input_errors() {
    let scene = "sumo_scenarios/paper/arrival-rates-case1-p050-p050.toml";
    for (set, says) in [
        ("vehicles.3.p=0.1:1:3", "index 3"),
        ("vehicles.1.q=0.1:1:3", "q"),
        ("vehicles.1.p=0.0:1:3", "p"),
        ("vehicles.1.p=0.1:1", "LO:HI:N"),
        ("vehicles.1.p=0.1:x:3", "HI"),
        ("steps=1.5:1.5:1", "integer"),
        ("vehicles.1.strategy=1:2:2", "not a number"),
    ] {
        let dir = scratch("sweep-errors");
        let out = sweep(scene, &dir, &[set]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{set}: {err}");
        assert!(err.contains(says), "{set}: {err}");
        assert!(!dir.join("sweep.csv").exists(), "{set}");
    }
}

/// `--runs R`: every grid point is also run, in points/<index>/. Point 0 of this axis is the
/// file itself, so its Monte-Carlo files equal those of `platoon simulate` on the file, to the
/// byte; `--cosim` does the same in SUMO.
#[test]
fn sweep_runs_every_grid_point() {
    let scene = "sumo_scenarios/paper/arrival-rates-case1-p050-p050.toml";
    let dir = scratch("sweep-runs");
    let out = sweep(scene, &dir, &["vehicles.1.p=0.5:0.9:2", "--runs", "200"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let direct = scratch("sweep-runs-direct");
    crate::common::run_ok("simulate", scene, &direct, &["--runs", "200"]);
    assert!(
        std::fs::read(dir.join("points/00000/stats.csv")).unwrap()
            == std::fs::read(direct.join("stats.csv")).unwrap()
    );
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(lines
        .next()
        .unwrap()
        .ends_with(",runs_folder,mean_coverage,variance_coverage,conclusion"));
    for (j, line) in lines.enumerate() {
        assert!(line.contains(&format!("points/{j:05}")), "{line}");
        assert!(line.contains("\"prediction "), "{line}");
    }

    let dir = scratch("sweep-cosim");
    let out = sweep(
        "sumo_scenarios/straight/straight.toml",
        &dir,
        &["vehicles.1.p=0.9:1.0:2", "--runs", "3", "--cosim"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for j in 0..2 {
        assert!(dir.join(format!("points/{j:05}/cosim.mcap")).exists());
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(json["points"][1]["ensemble"]["folder"], "points/00001");
}

/// Burstiness at a fixed loss rate: the MSS region in the (p_good_to_bad, p_bad_to_good)
/// plane of `checks/bursty-region.toml` (loss rate 10%). Points where no loss_bad in [0, 1]
/// gives 10% (pi_bad < 0.1) are skipped, exactly those; long rare bursts are unstable, short
/// or frequent ones are not; a point equals `analyze` of the hand-edited file. Without
/// --skip-invalid the first such point is bad input.
#[test]
fn burstiness_region_at_a_fixed_loss_rate() {
    let dir = scratch("sweep-bursty");
    let scene = "sumo_scenarios/checks/bursty-region.toml";
    let grid = [
        "channels.p_good_to_bad=0.01:0.3:12",
        "channels.p_bad_to_good=0.02:0.8:12",
    ];
    let out = sweep(scene, &dir, &[grid[0], grid[1], "--skip-invalid"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    let points = json["points"].as_array().unwrap();
    assert_eq!(points.len(), 144);
    let (mut holds, mut fails) = (0, 0);
    for p in points {
        let (gb, bg) = (
            p["values"][0].as_f64().unwrap(),
            p["values"][1].as_f64().unwrap(),
        );
        let pi_bad = gb / (gb + bg);
        if (pi_bad - 0.1).abs() < 1e-9 {
            continue; // on the boundary either way is right
        }
        assert_eq!(
            p["mss"] == "invalid",
            pi_bad < 0.1,
            "{gb} {bg}: {}",
            p["mss"]
        );
        if p["mss"] == "invalid" {
            assert!(p["invalid"]
                .as_str()
                .unwrap()
                .contains("channels.loss_rate"));
        }
        holds += (p["mss"] == "holds") as usize;
        fails += (p["mss"] == "fails") as usize;
    }
    assert!(holds > 20 && fails > 3, "{holds} {fails}");
    // Frequent short bursts are stable, rare long ones are not (both at 10% loss).
    let at = |gb: f64, bg: f64| {
        points
            .iter()
            .min_by(|a, b| {
                let d = |p: &serde_json::Value| {
                    (p["values"][0].as_f64().unwrap() - gb).abs()
                        + (p["values"][1].as_f64().unwrap() - bg).abs()
                };
                d(a).total_cmp(&d(b))
            })
            .unwrap()
            .clone()
    };
    assert_eq!(at(0.3, 0.8)["mss"], "holds");
    assert_eq!(at(0.03, 0.1)["mss"], "fails");
    // One point against analyze of the same file written by hand.
    let p = at(0.03, 0.1);
    let (gb, bg) = (
        p["values"][0].as_f64().unwrap(),
        p["values"][1].as_f64().unwrap(),
    );
    let text = std::fs::read_to_string(root().join(scene))
        .unwrap()
        .replace("p_good_to_bad = 0.01", &format!("p_good_to_bad = {gb}"))
        .replace("p_bad_to_good = 0.05", &format!("p_bad_to_good = {bg}"));
    let file = dir.join("point.toml");
    std::fs::write(&file, text).unwrap();
    let a = analyze_json(&file);
    assert_eq!(a["rho_variance"].as_f64(), p["rho_variance"].as_f64());
    assert_eq!(a["verdict"], "not-mss");
    // Without --skip-invalid: exit 2, the point and the field named.
    let out = sweep(scene, &scratch("sweep-bursty-strict"), &grid);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("at grid point") && err.contains("channels.loss_rate"),
        "{err}"
    );
}
