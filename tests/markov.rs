//! Bursty (Markov-modulated) links through the command line: the exact verdicts of the
//! check scenarios, the Gilbert–Elliott and `markov` spellings of one model, and what is
//! refused where exact moments would be too large.

use crate::common::{analyze_json, platoon, root, run_ok, scratch};

fn check(stem: &str) -> std::path::PathBuf {
    root()
        .join("sumo_scenarios/checks")
        .join(format!("{stem}.toml"))
}

/// The three check scenarios: the bursts flip the paper's verdict at the same p, short bursts
/// and a shared chain keep the platoon stable, and the report carries the comparison.
#[test]
fn check_scenarios_have_their_exact_verdicts() {
    let bursts = analyze_json(&check("gilbert-elliott-bursts"));
    assert_eq!(bursts["verdict"], "not-mss");
    assert_eq!(bursts["variance_converges"], false);
    assert_eq!(bursts["mean_converges"], true);
    assert_eq!(bursts["bursty"]["independent_in_time"]["verdict"], "mss");
    assert!(bursts["rho_variance"].as_f64().unwrap() > 1.0);
    assert!(
        bursts["bursty"]["independent_in_time"]["rho_variance"]
            .as_f64()
            .unwrap()
            < 1.0
    );
    for (stem, shared, states) in [
        ("bursty-per-link-mss", false, 2),
        ("bursty-shared-chain", true, 3),
    ] {
        let a = analyze_json(&check(stem));
        assert_eq!(a["verdict"], "mss", "{stem}");
        assert_eq!(a["bursty"]["shared"], shared);
        assert_eq!(a["bursty"]["states"], states);
        // The bursts cost stability margin against the same marginals independent in time.
        assert!(
            a["rho_variance"].as_f64().unwrap()
                > a["bursty"]["independent_in_time"]["rho_variance"]
                    .as_f64()
                    .unwrap(),
            "{stem}"
        );
        for v in a["vehicles"].as_array().unwrap() {
            assert!(v["stationary_variance"].as_f64().is_some(), "{stem}");
        }
    }
    // A Bernoulli scenario has no bursty section.
    let plain = analyze_json(&root().join("sumo_scenarios/paper/homogeneous-p090.toml"));
    assert!(plain.get("bursty").is_none());
}

/// `model = "markov"` written out from Gilbert–Elliott parameters is the same model: the same
/// analysis and, from the same seed, the same simulated statistics, byte for byte.
#[test]
fn gilbert_elliott_and_its_markov_chain_give_identical_results() {
    let dir = scratch("markov-spellings");
    let ge = std::fs::read_to_string(check("gilbert-elliott-bursts")).unwrap();
    let (p_gb, p_bg, loss_bad) = (0.01, 0.05, 0.6);
    let spelled = ge.replace(
        "model = \"gilbert-elliott\"\np_good_to_bad = 0.01\np_bad_to_good = 0.05\nloss_good = 0.0\nloss_bad = 0.6",
        &format!(
            "model = \"markov\"\ntransition = [[{}, {p_gb}], [{p_bg}, {}]]\narrival = [1.0, {}]",
            1.0 - p_gb,
            1.0 - p_bg,
            1.0 - loss_bad
        ),
    );
    assert_ne!(ge, spelled, "the channel table was rewritten");
    let (a, b) = (dir.join("ge.toml"), dir.join("markov.toml"));
    std::fs::write(&a, &ge).unwrap();
    std::fs::write(&b, &spelled).unwrap();
    let (mut ja, mut jb) = (analyze_json(&a), analyze_json(&b));
    assert_eq!(ja["channels"], "gilbert-elliott");
    assert_eq!(jb["channels"], "markov");
    ja["channels"] = serde_json::Value::Null;
    jb["channels"] = serde_json::Value::Null;
    assert_eq!(ja, jb);
    for (file, out) in [(&a, "sim-ge"), (&b, "sim-markov")] {
        run_ok(
            "simulate",
            file.to_str().unwrap(),
            &dir.join(out),
            &["--runs", "64"],
        );
    }
    assert_eq!(
        std::fs::read(dir.join("sim-ge/stats.csv")).unwrap(),
        std::fs::read(dir.join("sim-markov/stats.csv")).unwrap()
    );
}

/// The bursty checks are confirmed by 2,000 simulated runs against the exact prediction.
#[test]
fn bursty_predictions_are_confirmed_by_simulation() {
    for stem in ["bursty-per-link-mss", "bursty-shared-chain"] {
        let dir = scratch(&format!("markov-sim-{stem}"));
        run_ok(
            "simulate",
            check(stem).to_str().unwrap(),
            &dir,
            &["--runs", "2000"],
        );
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(s["confirmed"], true, "{stem}: {}", s["conclusion"]);
        assert!(s["mean_coverage"].as_f64().unwrap() >= 0.95, "{stem}");
        assert!(s["variance_coverage"].as_f64().unwrap() >= 0.95, "{stem}");
    }
}

/// Beyond the exact size for independent per-link chains, the moments are predicted for
/// the first vehicles only (the exact ones), and the rest are simulated but not tested:
/// the verdict is still given for all, every output says which vehicles were predicted.
#[test]
fn long_per_link_platoons_are_predicted_for_their_first_vehicles() {
    let dir = scratch("markov-long");
    let text = std::fs::read_to_string(check("gilbert-elliott-bursts"))
        .unwrap()
        .replace("count = 10", "count = 14");
    let file = dir.join("long.toml");
    std::fs::write(&file, text).unwrap();
    let a = analyze_json(&file);
    assert_eq!(a["vehicles"].as_array().unwrap().len(), 14);
    assert_eq!(a["verdict"], "not-mss");
    let said = "the prediction is exact for vehicles 1 to 11 only; vehicles 12 to 14";
    // predict: the first 11 vehicles, every step, and the reason on stderr.
    let out_dir = dir.join("predict");
    let out = platoon(&[
        "predict",
        file.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stderr).contains(said));
    let csv = std::fs::read_to_string(out_dir.join("prediction.csv")).unwrap();
    let vehicles: std::collections::BTreeSet<u32> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(vehicles, (1..=11).collect());
    // simulate: all 14 simulated, the first 11 tested, the summary names the rest.
    let out_dir = dir.join("simulate");
    run_ok(
        "simulate",
        file.to_str().unwrap(),
        &out_dir,
        &["--runs", "200"],
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["tested_vehicles"], 11);
    assert!(
        s["simulated_only"].as_str().unwrap().contains(said),
        "{}",
        s["simulated_only"]
    );
    assert_eq!(s["confirmed"], true, "{}", s["conclusion"]);
    let stats = std::fs::read_to_string(out_dir.join("stats.csv")).unwrap();
    let header: Vec<&str> = stats.lines().next().unwrap().split(',').collect();
    let vehicle = header.iter().position(|h| *h == "vehicle").unwrap();
    assert!(stats
        .lines()
        .skip(1)
        .any(|l| l.split(',').nth(vehicle) == Some("14")));
    // One shared chain has no such limit.
    let shared = std::fs::read_to_string(check("bursty-shared-chain"))
        .unwrap()
        .replace("count = 10", "count = 40");
    let file = dir.join("long-shared.toml");
    std::fs::write(&file, shared).unwrap();
    run_ok("predict", file.to_str().unwrap(), &dir.join("shared"), &[]);
}
