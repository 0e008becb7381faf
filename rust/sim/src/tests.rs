//! The simulator against the theory: Lemma 2's predictions must lie inside the simulated
//! 99% intervals at the quality bar's rate, and runs must be reproducible.

use super::*;
use crate::compare::{compare, Comparison};
use platoon_mss::predict;
use std::path::Path;

fn paper(stem: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../sumo_scenarios/paper")
        .join(format!("{stem}.toml"));
    Scenario::load(&path).unwrap()
}

fn growth(s: &Scenario) -> Vec<f64> {
    let pl = s.platoon();
    let an = platoon_mss::analyze(&pl);
    let st = platoon_mss::stationary(&pl, &an, s.leader.final_slope(s.step_length));
    let r2: Vec<_> = an.vehicles.iter().map(|v| v.rho_second_moment).collect();
    let r4 = platoon_mss::fourth_moment_radii(&pl);
    let nz: Vec<bool> = st
        .variance
        .iter()
        .map(|v| v.is_some_and(|x| x > 0.0))
        .collect();
    crate::compare::tail_growth(&r2, &r4, &nz)
}

fn check(s: &Scenario, runs: usize) -> Comparison {
    let sim = simulate(s, runs, 0, &|_| {});
    let pred = predict(&s.platoon(), &s.leader_trajectory(), &|_| {}).expect("Bernoulli links");
    compare(&sim, &|k, i| *pred.point(k, i), &growth(s), 0.05, 1)
}

#[test]
fn homogeneous_p090_is_confirmed() {
    let c = check(&paper("homogeneous-p090"), 2000);
    // Coverage describes; the calibrated test decides. The log-scale variance interval is
    // asymmetric about s², and at this heavy-tailed case (kurtosis growing 1.45× per step)
    // it covers 0.945 of the two-sided points.
    assert!(
        c.mean_coverage >= 0.95 && c.variance_coverage >= 0.94,
        "{} {}",
        c.mean_coverage,
        c.variance_coverage
    );
    assert!(c.confirmed);
    // Not vacuous: the variance is far from zero somewhere.
    assert!(c
        .per_vehicle
        .iter()
        .all(|v| v.peak_simulated_variance > 1.0));
}

#[test]
fn correlated_heterogeneous_and_to_hold_are_confirmed() {
    for stem in ["common-shock-heterogeneous", "to-hold", "two-follower-lab"] {
        let c = check(&paper(stem), 2000);
        assert!(
            c.confirmed,
            "{stem}: {} {}",
            c.mean_coverage, c.variance_coverage
        );
    }
}

/// A wrong prediction is rejected: the same simulation against the prediction for a
/// slightly different arrival rate.
#[test]
fn a_wrong_prediction_is_rejected() {
    let s = paper("homogeneous-p090");
    let sim = simulate(&s, 2000, 0, &|_| {});
    let wrong = paper("homogeneous-p080");
    let pred =
        predict(&wrong.platoon(), &wrong.leader_trajectory(), &|_| {}).expect("Bernoulli links");
    let c = compare(&sim, &|k, i| *pred.point(k, i), &growth(&s), 0.05, 1);
    assert!(!c.confirmed, "{} {}", c.mean_coverage, c.variance_coverage);
    assert!(c.first_miss.is_some());
}

#[test]
fn same_seed_same_numbers_whatever_the_threads() {
    let s = paper("heterogeneous-p090");
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let a = one.install(|| simulate(&s, 700, 3, &|_| {}));
    let b = simulate(&s, 700, 3, &|_| {});
    assert_eq!(a.moments, b.moments);
    assert_eq!(a.trajectories, b.trajectories);
    assert_eq!(a.trajectories.len(), 3 * 201 * 10);
    let mut other = s.clone();
    other.seed += 1;
    let c = simulate(&other, 700, 0, &|_| {});
    assert_ne!(a.moments, c.moments);
}

/// One-sided variance checks still reject a prediction that is too small: the p = 0.9
/// simulation against the prediction for p = 0.97 (less loss, less variance).
#[test]
fn an_optimistic_variance_prediction_is_rejected() {
    let s = paper("homogeneous-p090");
    let sim = simulate(&s, 2000, 0, &|_| {});
    let text = std::fs::read_to_string(&s.path)
        .unwrap()
        .replace("p = 0.9", "p = 0.97");
    let better = Scenario::parse(&text, &s.path).unwrap();
    let pred =
        predict(&better.platoon(), &better.leader_trajectory(), &|_| {}).expect("Bernoulli links");
    let c = compare(&sim, &|k, i| *pred.point(k, i), &growth(&s), 0.05, 1);
    assert!(c.variance_coverage < 0.95, "{}", c.variance_coverage);
    assert!(!c.confirmed);
    // The honest statement is there: most late points were checked one-sided.
    let honest = check(&s, 2000);
    assert!(
        honest.tail_limited_fraction > 0.5,
        "{}",
        honest.tail_limited_fraction
    );
}

/// Bursty losses: 2,000 runs of the 20-step bursts at the paper's p = 0.9 confirm the exact
/// Markov prediction and reject the paper's prediction at the same marginal p (losses
/// independent in time), which is what the product used before it had the Markov theory.
#[test]
fn bursts_confirm_the_markov_prediction_and_reject_the_marginal_one() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../sumo_scenarios/checks/gilbert-elliott-bursts.toml");
    let s = Scenario::load(&path).unwrap();
    let sim = simulate(&s, 2000, 0, &|_| {});
    let y0 = s.leader_trajectory();
    let markov = s.platoon();
    assert!(markov.markov_links().is_some());
    let exact = predict(&markov, &y0, &|_| {}).unwrap();
    let c = compare(&sim, &|k, i| *exact.point(k, i), &growth(&s), 0.05, 1);
    assert!(c.confirmed, "{} {}", c.mean_coverage, c.variance_coverage);
    let twin = markov.independent_in_time();
    let marginal = predict(&twin, &y0, &|_| {}).unwrap();
    let r2: Vec<_> = platoon_mss::analyze(&twin)
        .vehicles
        .iter()
        .map(|v| v.rho_second_moment)
        .collect();
    let r4 = platoon_mss::fourth_moment_radii(&twin);
    let c = compare(
        &sim,
        &|k, i| *marginal.point(k, i),
        &crate::compare::tail_growth(&r2, &r4, &vec![true; r2.len()]),
        0.05,
        1,
    );
    assert!(!c.confirmed, "{} {}", c.mean_coverage, c.variance_coverage);
}

/// A `custom` vehicle given the matrices of a named strategy's `F_i` simulates like the
/// named one (state-space form against runtime controller and plant, same draws).
#[test]
fn custom_matrices_simulate_like_the_named_strategy() {
    let named = paper("to-hold");
    let f = &named.vehicles[0].model;
    let rows = |m: &nalgebra::DMatrix<f64>| {
        let r: Vec<String> = (0..m.nrows())
            .map(|i| {
                format!(
                    "[{}]",
                    (0..m.ncols())
                        .map(|j| format!("{:e}", m[(i, j)]))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })
            .collect();
        format!("[{}]", r.join(", "))
    };
    let vec = |v: &[f64]| {
        format!(
            "[{}]",
            v.iter()
                .map(|x| format!("{x:e}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let custom = format!(
        "strategy = \"custom\"\ncustom = {{ a = {}, b = {}, c_y = {}, c_zeta = {}, c_v = {}, d_zeta = {:e}, d_v = {} }}\n",
        rows(&f.a),
        rows(&f.b),
        vec(f.c_y.as_slice()),
        vec(f.c_zeta.as_slice()),
        rows(&f.c_v),
        f.d_zeta,
        vec(f.d_v.as_slice()),
    );
    let text = std::fs::read_to_string(&named.path).unwrap();
    let start = text.find("\nplant =").unwrap() + 1;
    let end = text.find("\np = 0.95").unwrap() + 1;
    let text = format!("{}{}{}", &text[..start], custom, &text[end..]);
    let s = Scenario::parse(&text, &named.path).unwrap();
    assert!(matches!(s.vehicles[0].kind, VehicleKind::Custom(_)));
    let a = simulate(&named, 300, 0, &|_| {});
    let b = simulate(&s, 300, 0, &|_| {});
    for (x, y) in a.moments.iter().zip(&b.moments) {
        assert!(
            (x.mean - y.mean).abs() <= 1e-8 * (1.0 + x.mean.abs()),
            "{} vs {}",
            x.mean,
            y.mean
        );
        assert!(
            (x.variance() - y.variance()).abs() <= 1e-7 * (1.0 + x.variance()),
            "{} vs {}",
            x.variance(),
            y.variance()
        );
    }
}

/// The kernel compiled for this CPU's vector units (what `simulate` runs) and the portable
/// build give the same bits, for every strategy and channel model of the paper scenarios and a
/// batch whose size is not a multiple of the chunk (so the one-lane tail runs too).
#[test]
fn vector_kernel_equals_portable_kernel() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../sumo_scenarios");
    let mut files: Vec<_> = std::fs::read_dir(dir.join("paper"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.push(dir.join("checks/gilbert-elliott-bursts.toml"));
    files.sort();
    let mut checked = 0;
    let mut scenarios: Vec<(String, Scenario)> = files
        .iter()
        .map(|f| (f.display().to_string(), Scenario::load(f).unwrap()))
        .collect();
    // The distance model, which reads the gaps inside the kernel.
    let text = std::fs::read_to_string(dir.join("paper/homogeneous-p090.toml"))
        .unwrap()
        .replace("p = 0.9\n", "")
        .replace(
            "model = \"independent\"",
            "model = \"distance\"\nsensitivity_dbm = -80.0",
        );
    let f = dir.join("distance.toml");
    scenarios.push(("distance".into(), Scenario::parse(&text, &f).unwrap()));
    for (f, s) in scenarios {
        if !s.channel.can_sample() {
            continue;
        }
        let setup = Setup {
            scenario: &s,
            y0: s.leader_trajectory(),
            model: s.channel.clone(),
            groups: crate::check::GroupSums::new(300, s.vehicles.len() * (s.steps + 1)),
            initial: None,
            given: None,
        };
        let lanes = 2 * W + 5;
        let (a, ra, ga) = batch(&setup, 77, lanes, 80);
        let (b, rb, gb) = batch_lanes(&setup, 77, lanes, 80);
        assert_eq!(ga, gb, "{f}");
        let bits = |m: &[Moments]| -> Vec<[u64; 5]> {
            m.iter()
                .map(|m| [m.n, m.mean, m.m2, m.m3, m.m4].map(f64::to_bits))
                .collect()
        };
        assert_eq!(bits(&a), bits(&b), "{f}");
        assert_eq!(ra, rb, "{f}");
        checked += 1;
    }
    assert!(checked >= 16, "{checked}");
}

#[test]
#[ignore]
fn debug_top_points() {
    let s = paper("homogeneous-p090");
    let c = check(&s, 2000);
    let n = c.vehicles;
    let mut v: Vec<(f64, usize, &str)> = c
        .test
        .points
        .iter()
        .enumerate()
        .flat_map(|(p, t)| [(t.z_mean.abs(), p, "mean"), (t.z_variance, p, "var")])
        .collect();
    v.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (z, p, w) in v.iter().take(8) {
        let pt = &c.points[*p];
        println!(
            "{w} k={} i={} z={z:.1} pm={:e} pv={:e} sm={:e} sv={:e}",
            p / n,
            p % n + 1,
            pt.predicted_mean,
            pt.predicted_variance,
            pt.simulated_mean,
            pt.simulated_variance
        );
    }
    println!("critical {}", c.test.critical);
}

/// A paper example as a deterministic platoon: every link perfect (`p = 1`, independent),
/// `steps` times `horizon`, the leader's speeds (so every position) times `scale`.
fn deterministic(stem: &str, horizon: usize, scale: f64) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../sumo_scenarios/paper")
        .join(format!("{stem}.toml"));
    let mut text = String::new();
    for line in std::fs::read_to_string(&path).unwrap().lines() {
        let l = line.trim_start();
        let mut out = line.to_string();
        if l.starts_with("p = ") {
            out = "p = 1.0".into();
        } else if l.starts_with("model = ") {
            out = "model = \"independent\"".into();
        } else if l.starts_with("shock = ") || l.starts_with("gain_schedule_window") {
            continue;
        } else if let Some(v) = l.strip_prefix("speed = ") {
            let v: f64 = v.split('#').next().unwrap().trim().parse().unwrap();
            out = format!("speed = {:?}", v * scale);
        } else if let Some(v) = l.strip_prefix("steps = ") {
            out = format!("steps = {}", v.trim().parse::<usize>().unwrap() * horizon);
        }
        text.push_str(&out);
        text.push('\n');
    }
    Scenario::parse(&text, &path).unwrap()
}

/// The largest `|mean_sim - mean_pred| / (ε S)` over the points of a deterministic platoon,
/// with `S` the point's [`platoon_mss::Point::mean_scale`]; every run's `ζ` equal.
fn roundoff_ratio(s: &Scenario) -> f64 {
    let sim = simulate(s, 3, 0, &|_| {});
    let pred = predict(&s.platoon(), &s.leader_trajectory(), &|_| {}).unwrap();
    let mut worst = 0.0f64;
    for k in 0..sim.steps {
        for i in 0..sim.vehicles {
            let (m, p) = (sim.at(k, i), pred.point(k, i));
            assert_eq!(p.variance, 0.0, "perfect links: zero variance");
            // Every run the same: the spread is the rounding of the sample mean only.
            let d = (m.mean - p.mean).abs() + (m.m2 / m.n).sqrt();
            if d > 0.0 {
                worst = worst.max(d / (f64::EPSILON * p.mean_scale));
            }
        }
    }
    worst
}

/// The round-off model of [`crate::compare::ROUNDOFF_RELATIVE`] holds with room to spare: on
/// the paper's examples with perfect links, at their horizon and 4 times it, with every position
/// scaled by 1e-3, 1 and 1e3, the simulated means differ from Lemma 2's by at most a few
/// rounding errors of the positions they are computed from (3.4 ε S measured), far below
/// the tolerance (4096 ε S); and the scaled platoons agree with each other in ulps.
#[test]
fn roundoff_is_within_its_bound() {
    let bound = crate::compare::ROUNDOFF_RELATIVE / f64::EPSILON / 64.0;
    for stem in [
        "homogeneous-p090",
        "to-hold",
        "to-zero",
        "heterogeneous-p090",
        "two-follower-lab",
        "arrival-rates-case1-p050-p050",
    ] {
        for horizon in [1, 4] {
            for scale in [1e-3, 1.0, 1e3] {
                let r = roundoff_ratio(&deterministic(stem, horizon, scale));
                assert!(r <= bound, "{stem} x{horizon} scale {scale}: {r} ε S");
            }
        }
    }
}
