//! The calibrated test of a prediction against runs, measured: its false-rejection rate where
//! the prediction is exact (the linear model's own runs against Lemma 2), and its power against
//! wrong predictions. Fixed seeds, budgets that fit CI; `--ignored` runs the README's tables.

use platoon_experiment::Prediction;
use platoon_scenario::{Overrides, Scenario};
use platoon_sim::simulate;
use std::path::{Path, PathBuf};

fn file(stem: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../sumo_scenarios")
        .join(format!("{stem}.toml"))
}

/// The fraction of `seeds` seeds at which `R` runs of `runs_of` reject the prediction made by
/// `predict` (from the same seed's scenario).
fn rejection_rate(
    runs_of: &Scenario,
    predict: &dyn Fn(&Scenario) -> Prediction,
    runs: usize,
    seeds: u64,
) -> f64 {
    let mut rejected = 0;
    for seed in 1..=seeds {
        let s = runs_of.with_seed(Some(1000 + seed));
        let sim = simulate(&s, runs, 0, &|_| {});
        rejected += predict(&s).compare(sim).cmp.test.rejected as usize;
    }
    rejected as f64 / seeds as f64
}

/// α plus three standard errors of a rate estimated from `seeds` seeds.
fn bar(alpha: f64, seeds: u64) -> f64 {
    alpha + 3.0 * (alpha * (1.0 - alpha) / seeds as f64).sqrt()
}

fn exact(s: &Scenario) -> Prediction {
    Prediction::of(s, &s.platoon())
}

const CALIBRATION: [&str; 3] = [
    "paper/to-hold",
    "paper/homogeneous-p090",
    "paper/common-shock-heterogeneous",
];

/// Where the prediction is exact, "rejected" comes at most at the rate α (0.05), within three
/// standard errors: 200 seeds at R = 30 and 100 seeds at R = 300, on to-hold, the heavy-tailed
/// p = 0.9 homogeneous case (strategy c) and a correlated heterogeneous platoon.
#[test]
fn a_correct_prediction_is_rejected_at_most_at_rate_alpha() {
    for stem in CALIBRATION {
        let s = Scenario::load(&file(stem)).unwrap();
        for (runs, seeds) in [(30, 200), (300, 100)] {
            let rate = rejection_rate(&s, &exact, runs, seeds);
            assert!(
                rate <= bar(0.05, seeds),
                "{stem}, R = {runs}: rejected at {rate}"
            );
        }
    }
}

/// A wrong prediction for the runs of a scenario.
type Wrong = Box<dyn Fn(&Scenario) -> Prediction>;

/// The wrong predictions, by name, each with the scenario whose runs it is tested against:
/// the p = 0.97 prediction against p = 0.9 runs, the variance scaled by 1.5 (on p = 0.9 and on
/// to-hold) and a leader 1% faster than the runs' leader.
fn wrong_predictions() -> Vec<(&'static str, Scenario, Wrong)> {
    let (base, p090) = Overrides::load(&file("paper/homogeneous-p090")).unwrap();
    let hold = Scenario::load(&file("paper/to-hold")).unwrap();
    let optimistic: Wrong = Box::new(move |r: &Scenario| {
        let mut w = base.apply(&[("vehicles.1.p", 0.97)]).unwrap();
        w.seed = r.seed;
        Prediction::of(&w, &w.platoon())
    });
    let wide = || -> Wrong {
        Box::new(|r: &Scenario| Prediction::of(r, &r.platoon()).scaled_variance(1.5))
    };
    let fast: Wrong = Box::new(|r: &Scenario| {
        let y0: Vec<f64> = r.leader_trajectory().iter().map(|y| y * 1.01).collect();
        Prediction::with_leader(r, &r.platoon(), &y0)
    });
    vec![
        ("p = 0.97 against p = 0.9", p090.clone(), optimistic),
        ("variance x 1.5, p = 0.9", p090.clone(), wide()),
        ("variance x 1.5, to-hold", hold, wide()),
        ("leader 1% fast, p = 0.9", p090, fast),
    ]
}

/// Wrong predictions are rejected: the p = 0.97 prediction against p = 0.9 runs, and a
/// leader 1% faster than the runs' leader, on the heavy-tailed p = 0.9 platoon; the variance
/// scaled by 1.5 on to-hold, whose tails are bounded. (On the p = 0.9 platoon the variance is
/// carried by rare bursts from step 40 or so: there only a variance above the prediction is
/// evidence, and a prediction too large is seen only with many runs; see `tables`.)
#[test]
fn wrong_predictions_are_rejected() {
    for (what, runs_of, predict) in wrong_predictions() {
        let runs = match what {
            "p = 0.97 against p = 0.9" => 300,
            "variance x 1.5, to-hold" => 1000,
            "leader 1% fast, p = 0.9" => 100,
            _ => continue,
        };
        let rate = rejection_rate(&runs_of, &predict, runs, 20);
        assert!(rate >= 0.9, "{what}, R = {runs}: rejected at {rate} only");
    }
}

/// The README's tables: calibration at R = 10 to 1,000, power at R = 30, 100 and 1,000.
/// `POWER_ONLY=<part of a name>` runs one power row only.
#[test]
#[ignore]
fn tables() {
    let only: Option<String> = std::env::var("POWER_ONLY").ok();
    for stem in CALIBRATION.iter().filter(|_| only.is_none()) {
        let s = Scenario::load(&file(stem)).unwrap();
        for (runs, seeds) in [(10, 200), (30, 200), (100, 200), (300, 100), (1000, 50)] {
            println!(
                "calibration {stem} R={runs}: {:.3} of {seeds} seeds",
                rejection_rate(&s, &exact, runs, seeds)
            );
        }
    }
    for (what, runs_of, predict) in wrong_predictions() {
        if only.as_ref().is_some_and(|o| !what.contains(o.as_str())) {
            continue;
        }
        for runs in [30, 100, 1000] {
            println!(
                "power {what} R={runs}: {:.3} of 50 seeds",
                rejection_rate(&runs_of, &predict, runs, 50)
            );
        }
    }
}
