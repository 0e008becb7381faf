//! The calibrated test on look-ahead platoons (Plexe's presets, `sumo_scenarios/plexe/`): its
//! false-rejection rate at R = 2,000 runs where the prediction is exact (the presets' own runs
//! against Lemma 2), its power against a wrong prediction, and the ideal links' runs equal to
//! the prediction within each point's round-off, at three scales.

use platoon_experiment::lookahead::{check_runs, simulate, LookAheadPrediction};
use platoon_scenario::{Document, LookAheadScenario};
use std::path::{Path, PathBuf};

fn file(stem: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../sumo_scenarios/plexe")
        .join(format!("{stem}.toml"))
}

fn parse(text: &str, path: &Path) -> LookAheadScenario {
    match Document::parse(text, path).unwrap() {
        Document::LookAhead(s) => *s,
        Document::Paper(_) => panic!("{} is a preset file", path.display()),
    }
}

fn load(stem: &str) -> LookAheadScenario {
    let path = file(stem);
    parse(&std::fs::read_to_string(&path).unwrap(), &path)
}

/// The fraction of `seeds` seeds at which `runs` runs reject `prediction` (made once; its test
/// seeded as the runs).
fn rejection_rate(
    s: &LookAheadScenario,
    prediction: &LookAheadPrediction,
    runs: usize,
    seeds: u64,
) -> f64 {
    let mut rejected = 0;
    for seed in 1..=seeds {
        let s = s.with_seed(Some(2000 + seed));
        let sim = simulate(&s, runs, 0, &|_| {});
        rejected += prediction
            .clone()
            .with_seed(s.seed)
            .compare(sim)
            .cmp
            .test
            .rejected as usize;
    }
    rejected as f64 / seeds as f64
}

/// Where the prediction is exact, "rejected" comes at most at the rate α = 0.05, within three
/// standard errors of a rate over 100 seeds (0.05 + 3 √(0.05 · 0.95 / 100) = 0.115), at
/// R = 2,000 on CACC (leader and predecessor links) and PLOEG (the predecessor's command).
/// Measured: docs/plexe.md.
#[test]
fn a_correct_preset_prediction_is_rejected_at_most_at_rate_alpha() {
    for stem in ["cacc", "ploeg"] {
        let s = load(stem);
        let prefix = check_runs(&s, 2000, 0).unwrap();
        assert!(prefix.complete());
        let prediction = LookAheadPrediction::of(&s, prefix);
        let rate = rejection_rate(&s, &prediction, 2000, 100);
        eprintln!("{stem}: rejected at {rate} of 100 seeds");
        assert!(rate <= 0.115, "{stem}, R = 2,000: rejected at {rate}");
    }
}

/// A prediction whose variances are 1.2 times the truth is rejected at R = 2,000 at 9 seeds of
/// 10 or more, on CACC and PLOEG: the test is not blind on these loops (the variance is
/// carried by bounded tails, `kurtosis_growth` 1).
#[test]
fn a_wrong_preset_prediction_is_rejected() {
    for stem in ["cacc", "ploeg"] {
        let s = load(stem);
        let prefix = check_runs(&s, 2000, 0).unwrap();
        let wrong = LookAheadPrediction::of(&s, prefix).scaled_variance(1.2);
        let rate = rejection_rate(&s, &wrong, 2000, 10);
        assert!(
            rate >= 0.9,
            "{stem}: variance x 1.2 rejected at {rate} only"
        );
    }
}

/// With every beacon received, every run is the same: the runs' mean equals Lemma 2's within
/// each point's round-off tolerance (`platoon_sim::compare::Roundoff`, relative to the size of
/// the states the error is computed from), and the test confirms, with the leader's speeds and
/// accelerations (so every position) scaled by 1e-3, 1 and 1e3. A wrong leader (its
/// accelerations 1e-6 larger) departs: the tolerance is not loose.
#[test]
fn ideal_links_equal_the_prediction_within_round_off() {
    for stem in ["cacc", "ploeg", "flatbed", "consensus"] {
        let path = file(stem);
        let text = std::fs::read_to_string(&path).unwrap();
        let ideal = text
            .replace("p = [0.9, 0.8]", "p = [1.0, 1.0]")
            .replace("p = 0.8", "p = 1.0");
        for scale in [1e-3, 1.0, 1e3] {
            let scaled = ideal
                .replace(
                    "initial_speed = 27.78",
                    &format!("initial_speed = {}", 27.78 * scale),
                )
                .replace("accel = -2.0", &format!("accel = {}", -2.0 * scale))
                .replace("accel = 1.0", &format!("accel = {}", 1.0 * scale));
            assert_ne!(scaled, text, "{stem}: the file's fields moved");
            let s = parse(&scaled, &path);
            assert!(s.p().iter().all(|p| *p == 1.0), "{stem}: {:?}", s.p());
            let prefix = check_runs(&s, 20, 0).unwrap();
            let prediction = LookAheadPrediction::of(&s, prefix);
            let o = prediction.clone().compare(simulate(&s, 20, 0, &|_| {}));
            assert!(o.cmp.confirmed, "{stem} x {scale}: {}", o.cmp.sentence());
            let mut worst = 0.0f64;
            for p in &o.cmp.points {
                assert!(
                    p.roundoff.deterministic(p.predicted_variance),
                    "{stem}: random"
                );
                let d = (p.simulated_mean - p.predicted_mean).abs();
                assert!(
                    d <= p.roundoff.mean,
                    "{stem} x {scale}: {d} > {}",
                    p.roundoff.mean
                );
                worst = worst.max(d / p.roundoff.mean);
            }
            eprintln!("{stem} x {scale}: largest |mean difference| / tolerance {worst:.3e}");
            // A leader off by 1e-6 of its accelerations is seen.
            let off = parse(
                &scaled.replace(
                    &format!("accel = {}", -2.0 * scale),
                    &format!("accel = {}", -2.0 * scale * (1.0 + 1e-6)),
                ),
                &path,
            );
            let o = prediction.compare(simulate(&off, 20, 0, &|_| {}));
            assert!(!o.cmp.confirmed, "{stem} x {scale}: a wrong leader passes");
        }
    }
}
