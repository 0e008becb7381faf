//! Every numerical example of the paper's section 5, as a scenario under
//! `sumo_scenarios/paper/`, gives the paper's verdict. The readings of the printed
//! coefficients are documented in `docs/paper-readings.md`.

use crate::common::{analyze_json, root};
use platoon_mss::{analyze, predict, stationary};
use platoon_scenario::Scenario;
use serde_json::Value;

/// (file stem, mean converges, variance converges), as the paper states them.
const VERDICTS: &[(&str, bool, bool)] = &[
    // Section 5.2: p = 0.9 MSS; p = 0.8 the variance diverges; p = 0.47 neither converges.
    ("homogeneous-p090", true, true),
    ("homogeneous-p080", true, false),
    ("homogeneous-p047", false, false),
    // Section 5.3: p = 0.9 MSS; p = 0.82 vehicle 8 loses the variance; p = 0.55 neither.
    ("heterogeneous-p090", true, true),
    ("heterogeneous-p082", true, false),
    ("heterogeneous-p055", false, false),
    // Correlation changes values, not the verdict (NOTES.md).
    ("common-shock-heterogeneous", true, true),
    // Section 5.1: order L-A-B is MSS, L-B-A is not (variance).
    ("two-follower-lab", true, true),
    ("two-follower-lba", true, false),
    // Section 5.1, influence of the arrival rates: case 1 (no interplay), case 2 (interplay).
    ("arrival-rates-case1-p050-p050", true, true),
    ("arrival-rates-case1-p030-p090", true, true),
    ("arrival-rates-case1-p015-p090", true, false),
    ("arrival-rates-case1-p090-p015", true, false),
    ("arrival-rates-case2-p090-p045", true, true),
    ("arrival-rates-case2-p070-p080", true, true),
    ("arrival-rates-case2-p065-p045", true, false),
    ("arrival-rates-case2-p050-p090", true, false),
    // Section 5.4: to-zero cannot track the ramp; to-hold converges to non-zero values.
    ("to-zero", false, false),
    ("to-hold", true, true),
    // Section 5.5: N = 15, p = 0.95, h = 3 is MSS, yet string unstable.
    ("string-unstable-h3", true, true),
];

fn paper_dir() -> std::path::PathBuf {
    root().join("sumo_scenarios/paper")
}

fn vehicles(v: &Value) -> &Vec<Value> {
    v["vehicles"].as_array().unwrap()
}

#[test]
fn every_paper_scenario_gives_the_papers_verdict() {
    for (stem, mean, var) in VERDICTS {
        let v = analyze_json(&paper_dir().join(format!("{stem}.toml")));
        assert_eq!(
            v["mean_converges"],
            Value::Bool(*mean),
            "{stem}: {:#}",
            v["failed"]
        );
        assert_eq!(
            v["variance_converges"],
            Value::Bool(*var),
            "{stem}: {:#}",
            v["failed"]
        );
        assert_eq!(v["mss"], Value::Bool(*mean && *var), "{stem}");
        assert_eq!(
            v["failed"].as_array().unwrap().is_empty(),
            *mean && *var,
            "{stem}"
        );
    }
}

#[test]
fn every_scenario_in_the_folder_has_an_expected_verdict() {
    for entry in std::fs::read_dir(paper_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let stem = path.file_stem().unwrap().to_str().unwrap().to_string();
            assert!(
                VERDICTS.iter().any(|(s, _, _)| *s == stem),
                "{stem} has no expected verdict here"
            );
        }
    }
}

/// The reference numbers for the corrected homogeneous controller at p = 0.9:
/// per vehicle `ρ(α) = 0.85541`, `ρ(α ⊗ α + δ) = 0.84905`, two zeros at 1, zero statistics.
#[test]
fn homogeneous_p090_reproduces_the_reference_numbers() {
    let v = analyze_json(&paper_dir().join("homogeneous-p090.toml"));
    assert!((v["rho_mean"].as_f64().unwrap() - 0.85541).abs() < 5e-6);
    assert!((v["rho_variance"].as_f64().unwrap() - 0.84905).abs() < 5e-6);
    for veh in vehicles(&v) {
        assert_eq!(veh["ma_zeros_at_1"], 2);
        assert_eq!(veh["mb_zeros_at_1"], 2);
        assert_eq!(veh["stationary_mean"].as_f64(), Some(0.0));
        assert_eq!(veh["stationary_variance"].as_f64(), Some(0.0));
    }
}

/// Section 5.5 beside section 5.2: `analyze --json` has `string_stability` with every
/// follower's norms. The h = 3 platoon is not string stable with perfect links nor in the mean
/// (the growth per vehicle and the doubling length are given and consistent); the h = 4 one is
/// above 1 by less (0.069% per vehicle with the printed coefficients) and peaks at a lower
/// frequency. The norms themselves are checked against the blocks' own transfer in
/// `platoon_mss::string` and against a brute force in `platoon_lti::hinf`.
#[test]
fn string_stability_of_sections_5_2_and_5_5() {
    let h3 = analyze_json(&paper_dir().join("string-unstable-h3.toml"));
    let h4 = analyze_json(&paper_dir().join("homogeneous-p090.toml"));
    let s3 = &h3["string_stability"];
    let s4 = &h4["string_stability"];
    assert_eq!(s3["ideal_string_stable"], Value::Bool(false), "{s3}");
    assert_eq!(s3["mean_string_stable"], Value::Bool(false), "{s3}");
    let vs = s3["vehicles"].as_array().unwrap();
    assert_eq!(vs.len(), 15);
    let n3 = vs[0]["ideal_hinf"].as_f64().unwrap();
    let n4 = s4["vehicles"][0]["ideal_hinf"].as_f64().unwrap();
    assert!(n3 > n4 && n4 > 1.0 + 1e-9, "{n3} {n4}");
    assert!(
        vs[0]["ideal_hinf_frequency"].as_f64().unwrap()
            > s4["vehicles"][0]["ideal_hinf_frequency"].as_f64().unwrap()
    );
    let g = s3["growth_per_vehicle"].as_f64().unwrap();
    let mean = vs[0]["mean_hinf"].as_f64().unwrap();
    assert!((g - (mean - 1.0)).abs() < 1e-15);
    let d = s3["doubling_vehicles"].as_f64().unwrap();
    assert!((mean.powf(d) - 2.0).abs() < 1e-9, "{d}");
    let product = s3["ideal_product"].as_f64().unwrap();
    assert!((product - n3.powi(15)).abs() < 1e-9 * product);
    // The variance: the mean-square gain is at least the mean norm (it adds the losses'
    // variance to the same transfer), above 1 for both, and its verdict is false; h = 4's
    // is far larger than its mean norm (the second moment is near its stability edge,
    // rho = 0.849), at a higher frequency.
    for s in [s3, s4] {
        assert_eq!(s["variance_string_stable"], Value::Bool(false), "{s}");
        let v = &s["vehicles"][0];
        let (g, m) = (
            v["second_moment_gain"].as_f64().unwrap(),
            v["mean_hinf"].as_f64().unwrap(),
        );
        assert!(g >= m * (1.0 - 1e-12) && g > 1.0 + 1e-9, "{g} {m}");
        let sp = s["second_moment_product"].as_f64().unwrap();
        let n = s["vehicles"].as_array().unwrap().len() as i32;
        assert!((sp - g.powi(n)).abs() < 1e-9 * sp);
    }
    assert!(s4["vehicles"][0]["second_moment_gain"].as_f64().unwrap() > 1.1);
    // This scenario's own leader: every follower has its peaks, which are Lemma 2's.
    assert_eq!(s3["manoeuvre"]["vehicles"], 15);
    let sc = Scenario::load(&paper_dir().join("string-unstable-h3.toml")).unwrap();
    let pl = sc.platoon();
    let m = predict(
        &pl,
        &sc.leader
            .positions(sc.step_length, sc.steps)
            .collect::<Vec<f64>>(),
        &|_| {},
    )
    .unwrap();
    for (i, v) in vs.iter().enumerate() {
        let var = (0..m.steps).map(|k| m.variance(k, i)).fold(0.0, f64::max);
        let mean = (0..m.steps).map(|k| m.mean(k, i).abs()).fold(0.0, f64::max);
        assert_eq!(
            v["variance_peak"].as_f64().unwrap(),
            var,
            "vehicle {}",
            i + 1
        );
        assert_eq!(v["mean_peak"].as_f64().unwrap(), mean, "vehicle {}", i + 1);
    }
    // Bursty links, a chain per link: the mean is a cascade of the per-mode (Λ1) transfers;
    // one chain shared by all links: it is not a scalar cascade, and says so.
    let ge = analyze_json(&root().join("sumo_scenarios/checks/gilbert-elliott-bursts.toml"));
    let sg = &ge["string_stability"];
    assert_eq!(sg["ideal_string_stable"], Value::Bool(false));
    assert!(
        sg["vehicles"][0]["mean_hinf"].as_f64().unwrap() > 1.0,
        "{sg}"
    );
    assert!(sg["mean_unavailable"].is_null(), "{sg}");
    let shared = analyze_json(&root().join("sumo_scenarios/checks/bursty-shared-chain.toml"));
    let ss = &shared["string_stability"];
    assert!(ss["mean_string_stable"].is_null(), "{ss}");
    assert!(ss["mean_unavailable"].as_str().unwrap().contains("shared"));
}

/// A figure that does not exist is said in words, never a NaN, and the verdict it decides is
/// given (issue 36): case 2 of section 5.1 at (p1, p2) = (0.5, 0.9) schedules vehicle 1's
/// gain to K_VA/p1, so its loop with perfect links is unstable (its own radius in the
/// analysis, `rho_ideal` = 1.089) and its variance diverges (`rho_second_moment` = 1.129);
/// vehicle 2's figures exist. Both verdicts are "not string stable", with the reason, in the
/// JSON, in the text and in the sweep's table.
#[test]
fn figures_that_do_not_exist_are_said_in_words() {
    let file = paper_dir().join("arrival-rates-case2-p050-p090.toml");
    let a = analyze_json(&file);
    let v1 = &a["vehicles"][0];
    assert!(v1["rho_ideal"].as_f64().unwrap() > 1.0, "{v1}");
    let s = &a["string_stability"];
    assert_eq!(s["ideal_string_stable"], Value::Bool(false), "{s}");
    assert_eq!(s["variance_string_stable"], Value::Bool(false), "{s}");
    assert_eq!(
        s["ideal_reason"],
        "the loop of vehicle 1 is unstable with perfect links"
    );
    assert_eq!(s["variance_reason"], "the variance diverges at vehicle 1");
    assert!(s["ideal_product"].is_null() && s["second_moment_product"].is_null());
    let (w1, w2) = (&s["vehicles"][0], &s["vehicles"][1]);
    assert!(w1["ideal_hinf"].is_null());
    assert_eq!(
        w1["ideal_hinf_reason"],
        "the loop is unstable with perfect links"
    );
    assert_eq!(w1["second_moment_gain_reason"], "the variance diverges");
    assert!(w2["ideal_hinf"].as_f64().is_some() && w2.get("ideal_hinf_reason").is_none());
    let text = crate::common::platoon(&["analyze", file.to_str().unwrap()]);
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(
        !text.contains("NaN") && !text.contains("undetermined"),
        "{text}"
    );
    assert!(text.contains("perfect links: NOT string stable: the loop of vehicle 1 is unstable with perfect links"), "{text}");
    assert!(
        text.contains(
            "the variance under losses: NOT string stable: the variance diverges at vehicle 1"
        ),
        "{text}"
    );
    let dir = crate::common::scratch("sweep-unbounded");
    let out = crate::common::platoon(&[
        "sweep",
        file.to_str().unwrap(),
        "--set",
        "vehicles.1.p=0.5:0.9:2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let row = csv.lines().nth(1).unwrap();
    assert!(
        row.contains(",inf,")
            && row.ends_with(",fails,\"the loop of vehicle 1 is unstable with perfect links\""),
        "{csv}"
    );
}

/// Section 5.3 at p = 0.82: vehicle 8 is the first to lose the variance, and every vehicle
/// behind it loses it too; the mean converges everywhere.
#[test]
fn heterogeneous_p082_loses_the_variance_from_vehicle_8_down() {
    let v = analyze_json(&paper_dir().join("heterogeneous-p082.toml"));
    for veh in vehicles(&v) {
        let i = veh["index"].as_u64().unwrap();
        assert_eq!(veh["mean_converges"], Value::Bool(true), "vehicle {i}");
        assert_eq!(veh["variance_converges"], Value::Bool(i < 8), "vehicle {i}");
        assert_eq!(veh["stationary_variance"].is_null(), i >= 8, "vehicle {i}");
    }
    assert!(
        v["failed"][0].as_str().unwrap().starts_with("vehicle 8:"),
        "{}",
        v["failed"]
    );
}

/// Corollary 1's closed forms against the Lemma 2 recursion run long enough to settle:
/// two independent computations of the same limit (to-hold has non-zero limits).
#[test]
fn to_hold_stationary_values_are_the_limit_of_the_recursion() {
    let path = paper_dir().join("to-hold.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("steps = 200", "steps = 600");
    let s = Scenario::parse(&text, &path).unwrap();
    let platoon = s.platoon();
    let an = analyze(&platoon);
    let st = stationary(&platoon, &an, s.leader.final_slope(s.step_length));
    let m = predict(&platoon, &s.leader_trajectory(), &|_| {}).expect("Bernoulli links");
    let last = m.steps - 1;
    for i in 0..platoon.len() {
        let (mean, var) = (st.mean[i].unwrap(), st.variance[i].unwrap());
        assert!(mean.abs() > 0.1 && var > 1.0, "to-hold has non-zero limits");
        assert!(
            (m.mean(last, i) - mean).abs() < 1e-6 * mean.abs(),
            "vehicle {i}: {} vs {mean}",
            m.mean(last, i)
        );
        assert!(
            (m.variance(last, i) - var).abs() < 1e-6 * var,
            "vehicle {i}: {} vs {var}",
            m.variance(last, i)
        );
    }
}

/// The predicted variance (Lemma 2) shows the verdict: at p = 0.82 vehicles 8-10 keep
/// growing while vehicles 1-7 settle.
#[test]
fn heterogeneous_p082_prediction_grows_behind_vehicle_8() {
    let path = paper_dir().join("heterogeneous-p082.toml");
    let s = Scenario::load(&path).unwrap();
    let m = predict(&s.platoon(), &s.leader_trajectory(), &|_| {}).expect("Bernoulli links");
    let (mid, last) = (m.steps / 2, m.steps - 1);
    for i in 0..10 {
        let growth = m.variance(last, i) / m.variance(mid, i).max(1e-300);
        if i < 7 {
            assert!(growth < 1.0, "vehicle {}: {growth}", i + 1);
        } else {
            assert!(growth > 10.0, "vehicle {}: {growth}", i + 1);
        }
    }
}

/// Every paper example states the paper's verdict in its `[expect]` table, which
/// `platoon check` (run by tests/run.sh) compares with the analysis.
#[test]
fn every_paper_scenario_expects_the_papers_verdict() {
    for (stem, mean, var) in VERDICTS {
        let s = Scenario::load(&paper_dir().join(format!("{stem}.toml"))).unwrap();
        let want = if *mean && *var { "mss" } else { "not-mss" };
        assert_eq!(s.expect.verdict.as_deref(), Some(want), "{stem}");
    }
}

/// `--stationary`: `first K` computes the first K stationary variances and reports the rest
/// as not computed, with the reason and an estimate; their values are those of `all`; `none`
/// computes none (the means and the verdict are always given); a bad value is exit 2.
#[test]
fn the_stationary_budget_says_what_it_left_out() {
    let dir = crate::common::scratch("stationary-budget");
    let text = std::fs::read_to_string(paper_dir().join("to-hold.toml"))
        .unwrap()
        .replace("count = 10\n", "count = 60\n");
    let file = dir.join("to-hold-60.toml");
    std::fs::write(&file, text).unwrap();
    let run = |budget: &str| -> Value {
        let out = crate::common::platoon(&[
            "analyze",
            file.to_str().unwrap(),
            "--json",
            "--stationary",
            budget,
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let (first, all, none) = (run("first 5"), run("all"), run("none"));
    assert_eq!(vehicles(&all).len(), 60);
    assert_eq!(first["stationary"]["not_computed_from"], 6);
    assert_eq!(first["stationary"]["reason"], "budget");
    assert!(first["stationary"]["estimated_seconds"].as_f64().unwrap() > 0.0);
    assert_eq!(all["stationary"]["not_computed_from"], Value::Null);
    for (i, (f, a)) in vehicles(&first).iter().zip(vehicles(&all)).enumerate() {
        assert_eq!(
            a["stationary_variance_status"],
            "computed",
            "vehicle {}",
            i + 1
        );
        assert!(a["stationary_variance"].as_f64().unwrap() > 0.0);
        if i < 5 {
            assert_eq!(
                f["stationary_variance"],
                a["stationary_variance"],
                "vehicle {}",
                i + 1
            );
        } else {
            assert_eq!(f["stationary_variance_status"], "not computed");
            assert_eq!(f["stationary_variance"], Value::Null);
        }
        // The means and the verdict do not depend on the budget.
        assert_eq!(f["stationary_mean"], a["stationary_mean"]);
    }
    assert!(vehicles(&none).iter().all(
        |v| v["stationary_variance_status"] == "not computed" && v["stationary_mean"].is_f64()
    ));
    assert_eq!(none["verdict"], all["verdict"]);
    let out = crate::common::platoon(&["analyze", file.to_str().unwrap(), "--stationary", "later"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--stationary"));
}

/// The string-stability figures at speeds scaled by 1e-3 and 1e3 (the h = 3 platoon of
/// section 5.5 with its leader's speed scaled): the gains do not depend on the scale (they
/// are ratios), the peaks scale by `s` (mean) and `s²` (variance) to 1e-9 of themselves, and
/// the manoeuvre's shape verdict, whose round-off is relative to the peaks, is the same.
#[test]
fn string_figures_are_scale_free() {
    let file = paper_dir().join("string-unstable-h3.toml");
    let base = analyze_json(&file);
    let text = std::fs::read_to_string(&file).unwrap();
    let dir = crate::common::scratch("string-scaled");
    for scale in [1e-3, 1e3] {
        let scaled = text.replace("speed = 35.0", &format!("speed = {:e}", 35.0 * scale));
        assert_ne!(scaled, text);
        let f = dir.join(format!("scaled-{scale:e}.toml"));
        std::fs::write(&f, scaled).unwrap();
        let a = analyze_json(&f);
        let (sa, sb) = (&a["string_stability"], &base["string_stability"]);
        for key in [
            "ideal_string_stable",
            "mean_string_stable",
            "variance_string_stable",
        ] {
            assert_eq!(sa[key], sb[key], "{key} at scale {scale}");
        }
        assert_eq!(
            sa["manoeuvre"]["variance_non_increasing"],
            sb["manoeuvre"]["variance_non_increasing"]
        );
        for (va, vb) in sa["vehicles"]
            .as_array()
            .unwrap()
            .iter()
            .zip(sb["vehicles"].as_array().unwrap())
        {
            assert_eq!(va["second_moment_gain"], vb["second_moment_gain"]);
            let rel = |x: &Value, y: f64| (x.as_f64().unwrap() - y).abs() / y.abs();
            let vp = vb["variance_peak"].as_f64().unwrap() * scale * scale;
            let mp = vb["mean_peak"].as_f64().unwrap() * scale;
            assert!(rel(&va["variance_peak"], vp) < 1e-9, "{va} vs {vp}");
            assert!(rel(&va["mean_peak"], mp) < 1e-9, "{va} vs {mp}");
        }
    }
}
