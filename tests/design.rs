//! `platoon design` (docs/design.md): the figures it optimises are `analyze`'s, the loss
//! tolerance is the boundary a fine sweep of `analyze` draws, the design Monte Carlo confirms,
//! a fixed seed gives the same front, and bad input names the field.

use crate::common::{analyze_json, platoon, root, scratch};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn paper() -> PathBuf {
    root().join("sumo_scenarios/paper/homogeneous-p090.toml")
}

/// `platoon design FILE --out DIR ARGS...`, which must succeed; its design.json.
fn design(file: &Path, dir: &Path, args: &[&str]) -> Value {
    let mut all = vec![
        "design",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ];
    all.extend(args);
    let out = platoon(&all);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(dir.join("design.json")).unwrap()).unwrap()
}

/// The loss tolerance of the paper's section 5.2 controller, found by bisection on the exact
/// verdict, is the critical arrival probability of a sweep of `analyze` at steps of 1e-4, to
/// the bisection's stated tolerance plus the sweep's step: the smallest p that the sweep finds
/// mean-square stable is within them of `1 - loss`, every p below `1 - unstable_from` fails,
/// and every p from the bisection's stable end up holds.
#[test]
fn the_loss_tolerance_is_the_critical_p_of_a_fine_sweep() {
    let dir = scratch("design-bisection");
    let d = design(&paper(), &dir, &["--evaluations", "12"]);
    let tol = d["bisection_tolerance"].as_f64().unwrap();
    let t = &d["file_design"]["figures"]["loss_tolerance"];
    let (stable_p, unstable_p) = (
        1.0 - t["loss"].as_f64().unwrap(),
        1.0 - t["unstable_from"].as_f64().unwrap(),
    );
    assert!(stable_p - unstable_p <= tol * (1.0 + 1e-12), "{t}");
    let sweep = dir.join("sweep");
    let out = platoon(&[
        "sweep",
        paper().to_str().unwrap(),
        "--set",
        "vehicles.1.p=0.80:0.83:301",
        "--out",
        sweep.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(sweep.join("sweep.csv")).unwrap();
    let points: Vec<(f64, bool)> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[5] == "holds")
        })
        .collect();
    let critical = points.iter().find(|p| p.1).unwrap().0;
    assert!(
        (critical - stable_p).abs() <= tol + 1e-4 + 1e-12,
        "sweep {critical} against bisection {stable_p}"
    );
    for &(p, holds) in &points {
        if p < unstable_p - 1e-12 {
            assert!(!holds, "p = {p} below the bisection's unstable end holds");
        }
        if p > stable_p + 1e-12 {
            assert!(holds, "p = {p} above the bisection's stable end fails");
        }
    }
}

/// The design for the largest loss tolerance among the string-stable ones (γ ≤ 1): its
/// figures in design.json are those `analyze` gives of best.toml, bit for bit; it is string
/// stable in all three senses and mean-square stable at p = 0.5 or lower (issue 36's target,
/// also in the bench); the calibrated test confirms it by Monte Carlo (`platoon check best.toml --runs 2000`, the
/// expectations the design wrote); a fixed seed gives the same front and the same points.
#[test]
fn the_design_is_what_analyze_and_monte_carlo_say_of_its_file() {
    let dir = scratch("design-string-stable");
    let args = [
        "--constraints",
        "variance-string-stable",
        "--evaluations",
        "1000",
        "--seed",
        "5",
    ];
    let d = design(&paper(), &dir, &args);
    assert_eq!(d["best_feasible"], Value::Bool(true), "{}", d["best"]);
    let f = &d["best"]["figures"];
    let a = analyze_json(&dir.join("best.toml"));
    assert_eq!(f["rho_mean"], a["rho_mean"]);
    assert_eq!(f["rho_variance"], a["rho_variance"]);
    let s = &a["string_stability"];
    let largest = |key: &str| {
        s["vehicles"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v[key].as_f64().unwrap())
            .fold(0.0, f64::max)
    };
    assert_eq!(f["gamma"].as_f64().unwrap(), largest("second_moment_gain"));
    assert_eq!(f["ideal_hinf"].as_f64().unwrap(), largest("ideal_hinf"));
    for key in [
        "ideal_string_stable",
        "mean_string_stable",
        "variance_string_stable",
    ] {
        assert_eq!(f[key], s[key], "{key}");
        assert_eq!(f[key], Value::Bool(true), "{key}");
    }
    assert!(
        1.0 - f["loss_tolerance"]["loss"].as_f64().unwrap() <= 0.5,
        "{f}"
    );
    // The file's own design is not string stable (its gamma is 1.125, section 5.2).
    assert!(d["file_design"]["figures"]["gamma"].as_f64().unwrap() > 1.1);
    let check = platoon(&[
        "check",
        dir.join("best.toml").to_str().unwrap(),
        "--runs",
        "2000",
        "--out",
        dir.join("check").to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&check.stdout);
    assert!(
        check.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&check.stderr)
    );
    assert!(
        text.contains("conclusion: expected confirmed, got confirmed"),
        "{text}"
    );
    // Determinism.
    let again = scratch("design-string-stable-again");
    design(&paper(), &again, &args);
    for file in ["front.csv", "design.csv", "best.toml"] {
        assert_eq!(
            std::fs::read(dir.join(file)).unwrap(),
            std::fs::read(again.join(file)).unwrap(),
            "{file}"
        );
    }
}

/// Bad input: exit 2, the field named, nothing written.
#[test]
fn bad_design_input_names_the_field() {
    let text = std::fs::read_to_string(paper()).unwrap();
    let cases = [
        (
            "bound",
            "[design.parameters]\n\"vehicles.1.p\" = [0.5, 1.5]\n",
            "design.parameters.\"vehicles.1.p\"",
            "not a valid value",
        ),
        (
            "no-number",
            "[design.parameters]\n\"vehicles.1.strategy\" = [0.0, 1.0]\n",
            "design.parameters.\"vehicles.1.strategy\"",
            "names no number",
        ),
        (
            "empty",
            "[design]\nstrategies = [\"zero-error\"]\n[design.parameters]\n",
            "design.parameters",
            "the design space is empty",
        ),
        (
            "objective",
            "[design]\nobjective = \"speed\"\n",
            "design.objective",
            "no such objective",
        ),
        (
            "order",
            "[design.parameters]\n\"vehicles.1.controller.gain\" = [0.5, 0.1]\n",
            "design.parameters.\"vehicles.1.controller.gain\"",
            "lo < hi",
        ),
    ];
    for (name, table, field, words) in cases {
        let dir = scratch(&format!("design-bad-{name}"));
        let file = dir.join("bad.toml");
        std::fs::write(&file, format!("{text}\n{table}")).unwrap();
        let out_dir = dir.join("out");
        let out = platoon(&[
            "design",
            file.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(field) && err.contains(words), "{name}: {err}");
        assert!(!out_dir.exists(), "{name}: nothing written");
    }
    // An objective that does not exist, on the command line.
    let out = platoon(&[
        "design",
        paper().to_str().unwrap(),
        "--out",
        "/nonexistent",
        "--objective",
        "speed",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--objective"));
}

/// The search is free of the scenario's units: the paper's file with its positions scaled by
/// 1e3 and by 1e-3 (the leader's speed, the lengths and the gaps) gives the same designs, the
/// same strategies and values, and a peak variance scaled by 1e6 and 1e-6 to the round-off
/// of computing it (the costs are normalised by the file's own design's value, docs/design.md).
#[test]
fn the_design_is_the_same_at_any_scale() {
    let text = std::fs::read_to_string(paper()).unwrap();
    let fronts: Vec<(f64, Vec<String>, f64)> = [1.0, 1e3, 1e-3]
        .iter()
        .map(|&scale| {
            let dir = scratch(&format!("design-scale-{scale}"));
            let file = dir.join("scaled.toml");
            let scaled = text
                .replace("speed = 35.0", &format!("speed = {:?}", 35.0 * scale))
                .replace("length = 5.0", &format!("length = {:?}", 5.0 * scale))
                .replace("min_gap = 2.0", &format!("min_gap = {:?}", 2.0 * scale));
            std::fs::write(&file, scaled).unwrap();
            let d = design(
                &file,
                &dir.join("out"),
                &[
                    "--objective",
                    "peak-variance",
                    "--evaluations",
                    "300",
                    "--seed",
                    "2",
                ],
            );
            let front = std::fs::read_to_string(dir.join("out/front.csv")).unwrap();
            // The designs: file, strategy and the free numbers (the first 7 columns).
            let designs = front
                .lines()
                .map(|l| l.split(',').take(7).collect::<Vec<_>>().join(","))
                .collect();
            let peak = d["best"]["figures"]["peak_variance"].as_f64().unwrap();
            (scale, designs, peak)
        })
        .collect();
    let (_, base, peak) = &fronts[0];
    assert!(base.len() > 2, "{base:?}");
    for (scale, designs, p) in &fronts[1..] {
        assert_eq!(designs, base, "scale {scale}");
        let want = peak * scale * scale;
        assert!(
            (p - want).abs() <= 1e-9 * want,
            "scale {scale}: {p} against {want}"
        );
    }
}

/// A preset's gains are a design space too: Plexe's PLOEG (`sumo_scenarios/plexe/ploeg.toml`)
/// frees its kp and kd (the headway kept), within a factor of 4; the design is what `analyze`
/// says of best.toml, its peak variance no larger than the file's own; and the mean-square gain
/// from the leader (string stability with a leader input) as the objective.
#[test]
fn a_presets_gains_are_designed() {
    let file = root().join("sumo_scenarios/plexe/ploeg.toml");
    let dir = scratch("design-ploeg");
    let d = design(
        &file,
        &dir,
        &[
            "--objective",
            "peak-variance",
            "--evaluations",
            "40",
            "--seed",
            "3",
        ],
    );
    let paths: Vec<&str> = d["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["path"].as_str().unwrap())
        .collect();
    assert_eq!(
        paths,
        ["vehicles.1.controller.kd", "vehicles.1.controller.kp"]
    );
    let f = &d["best"]["figures"];
    let a = analyze_json(&dir.join("best.toml"));
    assert_eq!(f["rho_mean"], a["rho_mean"]);
    assert_eq!(f["rho_variance"], a["rho_second_moment"]);
    assert_eq!(a["mss"], Value::Bool(true));
    let own = d["file_design"]["figures"]["peak_variance"]
        .as_f64()
        .unwrap();
    assert!(f["peak_variance"].as_f64().unwrap() <= own, "{f}");
    // String stability with a leader input is an objective too: the mean-square gain of
    // best.toml is what `analyze` says of it, and no worse than the file's own.
    let dir = scratch("design-ploeg-gamma");
    let d = design(
        &file,
        &dir,
        &["--objective", "gamma", "--evaluations", "40", "--seed", "3"],
    );
    let a = analyze_json(&dir.join("best.toml"));
    let largest = a["string_stability"]["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["second_moment_gain"].as_f64().unwrap())
        .fold(0.0, f64::max);
    let f = &d["best"]["figures"];
    assert_eq!(f["gamma"].as_f64().unwrap(), largest, "{f}");
    let own = d["file_design"]["figures"]["gamma"].as_f64().unwrap();
    assert!(largest <= own, "{largest} against the file's {own}");
}
