//! The structured look-ahead results against independent computations: Lemma 2 block by
//! block ([`moments::predict`]) against the dense platoon recursion ([`Dense::moments_from`]);
//! the steady state and the stationary variance ([`steady`]) against the dense recursion run
//! until it has converged, and, on the paper's one-link case, against the paper's own
//! Corollary 1 and zero counts as `crate::stationary` and `crate::analyze` compute them.

use super::tests::{common_shock, topologies, vehicle, Lcg};
use super::*;
use crate::{Platoon, Strategy, VehicleModel};

/// `moments::predict` from `x0` against the dense recursion from the same stacked state,
/// within the tolerance of [`structured_moments_equal_the_dense_recursion`] (its doc gives the
/// derivation): the means relative to the largest mean or `unit (k + 1)`, the variances
/// relative to the largest variance of the step. Returns the structured moments.
pub(super) fn assert_structured_is_dense(
    la: &LookAheadPlatoon,
    s0: &[DVector<f64>],
    x0: &[DVector<f64>],
    unit: f64,
) -> Vec<Vec<(f64, f64)>> {
    let stacked = DVector::from_iterator(
        x0.iter().map(|x| x.len()).sum(),
        x0.iter().flat_map(|x| x.iter().copied()),
    );
    let want = Dense::of(la).moments_from(s0, stacked);
    let got = moments::predict(la, s0, x0);
    for (k, (w, r)) in want.iter().zip(&got).enumerate() {
        let mscale = w
            .iter()
            .map(|p| p.0.abs())
            .fold(unit * (k as f64 + 1.0), f64::max);
        let vscale = w.iter().map(|p| p.1).fold(0.0, f64::max);
        for (i, (a, b)) in w.iter().zip(r).enumerate() {
            assert!(
                (a.0 - b.0).abs() <= 1e-9 * mscale,
                "unit {unit} k {k} vehicle {i}: mean {} against {}",
                b.0,
                a.0
            );
            assert!(
                (a.1 - b.1).abs() <= 1e-9 * vscale,
                "unit {unit} k {k} vehicle {i}: variance {} against {}",
                b.1,
                a.1
            );
        }
    }
    got
}

/// Both sides compute the same sums in different orders, through recursions of a few dozen
/// steps: their difference is round-off, ~`k eps` of the largest number in a row (the means
/// of size |s_0| and |x0| and what the loops make of them, the variances of the largest
/// variance). 1e-9 relative is far above that (measured ~1e-14) and far below any wrong term.
#[test]
fn structured_moments_equal_the_dense_recursion() {
    let mut g = Lcg(2026);
    let steps = 30;
    for unit in [1e-3, 1.0, 1e3] {
        for _ in 0..10 {
            for la in topologies(&mut g, 0.6) {
                let s0: Vec<DVector<f64>> = (0..steps)
                    .map(|k| DVector::from_vec(vec![unit * k as f64, unit]))
                    .collect();
                let x0: Vec<DVector<f64>> = la
                    .vehicles
                    .iter()
                    .map(|v| DVector::from_fn(v.n_x(), |_, _| unit * g.between(-1.0, 1.0)))
                    .collect();
                let got = assert_structured_is_dense(&la, &s0, &x0, unit);
                // Not vacuous: the outcomes leave variances.
                assert!(got[steps - 1].iter().any(|p| p.1 > 1e-6 * unit * unit));
            }
        }
    }
}

/// Plexe's presets, whose `α_i` are at most half nonzero and whose senders' signals are
/// selectors: the pair step then takes its sparse and thin products (`moments::Sparse`,
/// `add_thin`), which the random platoons above never reach. Against the dense recursion from
/// a random state, every preset in one platoon, over correlated links (a common shock), at
/// 1e-3, 1 and 1e3 m; the tolerance is the one above, for the same reason.
#[test]
fn preset_moments_equal_the_dense_recursion() {
    use plexe::*;
    let (dt, tau, steps) = (0.1, 0.5, 25);
    let mut g = Lcg(35);
    let vehicles = vec![
        cacc(&Cacc::default(), dt, tau, 1),
        cacc(&Cacc::default(), dt, tau, 2),
        ploeg(&Ploeg::default(), dt, tau, 3),
        flatbed(&Flatbed::default(), dt, tau, 4),
        consensus(&Consensus::default(), dt, tau, 5),
        cacc(&Cacc::default(), dt, tau, 6),
    ];
    let links: usize = vehicles.iter().map(|v| v.links.len()).sum();
    let p: Vec<f64> = (0..links).map(|l| 0.6 + 0.05 * (l % 5) as f64).collect();
    let la = LookAheadPlatoon::new(SIGNALS, vehicles, p.clone(), common_shock(&p, 0.9)).unwrap();
    assert!(
        (0..la.vehicles.len()).any(|i| moments::sparse_alpha(&la, i)),
        "no preset takes the sparse products any more: this test would not reach them"
    );
    for unit in [1e-3, 1.0, 1e3] {
        let s0: Vec<DVector<f64>> = (0..steps)
            .map(|k| DVector::from_vec(vec![unit * 2.0 * dt * k as f64, unit * 2.0, 0.0]))
            .collect();
        let x0: Vec<DVector<f64>> = la
            .vehicles
            .iter()
            .map(|v| DVector::from_fn(v.n_x(), |_, _| unit * g.between(-1.0, 1.0)))
            .collect();
        let got = assert_structured_is_dense(&la, &s0, &x0, unit);
        assert!(got[steps - 1].iter().any(|p| p.1 > 1e-6 * unit * unit));
    }
}

/// Random platoons made stable (their `A` scaled down until every radius is below 0.9),
/// behind a leader whose signals are constant: the mean drifts nowhere, the stationary values
/// exist and are not zero, and the dense recursion, run until the transient is below 1e-12 of
/// them (0.9^400 ≈ 5e-19), reaches them. Behind a ramp the mean error drifts by exactly the
/// steady state's drift per step. Relative tolerance 1e-9: both are round-off of O(1) sums
/// through well-conditioned solves (measured ~1e-13).
#[test]
fn the_steady_state_is_where_the_dense_recursion_goes() {
    let mut g = Lcg(36);
    let mut checked = 0;
    for unit in [1e-3, 1.0, 1e3] {
        for _ in 0..8 {
            for la in topologies(&mut g, 0.25) {
                let radii = conditions(&la).unwrap();
                if radii
                    .iter()
                    .any(|r| r.mean >= 0.9 || r.second_moment >= 0.9)
                {
                    continue;
                }
                let sigma0 = DVector::from_vec(vec![unit, -0.5 * unit]);
                let zero = DVector::zeros(2);
                let st = steady::steady_state(&la, &sigma0, &zero).unwrap();
                let var = steady::stationary_variance(&la, &st, usize::MAX).unwrap();
                let long = 400;
                let dense = Dense::of(&la).moments(&vec![sigma0.clone(); long]);
                let last = &dense[long - 1];
                for (i, v) in st.vehicles.iter().enumerate() {
                    assert!(v.zeta_drift.is_zero(), "{:?}", v.zeta_drift);
                    assert_eq!(v.mean_zeros(), 1, "a constant input leaves an error");
                    let (m, s2) = last[i];
                    assert!(
                        (v.zeta_constant.value - m).abs() <= 1e-9 * m.abs().max(unit),
                        "unit {unit} vehicle {i}: stationary mean {} against {m}",
                        v.zeta_constant.value
                    );
                    assert!(
                        (var[i] - s2).abs() <= 1e-9 * s2,
                        "unit {unit} vehicle {i}: stationary variance {} against {s2}",
                        var[i]
                    );
                    assert!(s2 > 1e-8 * unit * unit);
                }
                // Behind a ramp: the drift is the dense mean's change per step.
                let sigma1 = DVector::from_vec(vec![0.1 * unit, 0.0]);
                let ramp = steady::steady_state(&la, &sigma0, &sigma1).unwrap();
                let s0: Vec<DVector<f64>> =
                    (0..long).map(|k| &sigma0 + &sigma1 * k as f64).collect();
                let dense = Dense::of(&la).moments(&s0);
                for (i, v) in ramp.vehicles.iter().enumerate() {
                    let drift = dense[long - 1][i].0 - dense[long - 2][i].0;
                    let size = dense[long - 1][i].0.abs().max(unit);
                    assert!(
                        (v.zeta_drift.value - drift).abs() <= 1e-9 * size,
                        "vehicle {i}: drift {} against {drift}",
                        v.zeta_drift.value
                    );
                    assert!(!v.zeta_drift.is_zero(), "random loops have no zero at 1");
                    assert_eq!(v.mean_zeros(), 0);
                }
                let err = steady::stationary_variance(&la, &ramp, usize::MAX).unwrap_err();
                assert!(matches!(err, steady::NoStationary::Drift { .. }), "{err}");
                checked += 1;
            }
        }
    }
    assert!(checked >= 6, "only {checked} stable platoons drawn");
}

/// The paper's loop as the one-link case: the zeros at z = 1 and the stationary values equal
/// the paper's (`crate::analyze`'s `M_11`/`M_21` zero counts, `crate::stationary`'s
/// Corollary 1), for the three strategy families, behind a leader at constant speed, at
/// 1e-3, 1 and 1e3 m per step. Relative 1e-8: two different exact computations (Taylor
/// coefficients and closed forms there, forward substitution and pair Stein solves here).
#[test]
fn the_paper_case_has_the_papers_stationary_values() {
    let family = [
        (
            1.0,
            1.35,
            -0.88,
            0.79,
            4.0,
            Strategy::HoldErrorAndControl,
            0.9,
        ),
        (0.95, 1.3, -0.86, 0.8, 3.8, Strategy::ZeroError, 0.85),
        (
            1.05,
            1.4,
            -0.89,
            0.77,
            4.2,
            Strategy::ExtrapolateMeasurement,
            0.95,
        ),
        (1.0, 1.35, -0.88, 0.79, 4.0, Strategy::HoldMeasurement, 0.9),
        (1.0, 1.35, -0.88, 0.79, 4.0, Strategy::ZeroMeasurement, 0.95),
    ];
    let mut nonzero = 0;
    for &(gain, k, c, l, h, s, p) in &family {
        let f =
            VehicleModel::from_blocks(&crate::vehicle::paper_family(gain, k, c, l, h, s).unwrap());
        let models = vec![f.clone(), f.clone(), f];
        let ps = vec![p, p - 0.02, p];
        let cov = common_shock(&ps, 0.97);
        let platoon = Platoon::new(models.clone(), ps.clone(), cov.clone()).unwrap();
        let an = crate::analyze(&platoon);
        let la = LookAheadPlatoon::new(
            1,
            models
                .iter()
                .enumerate()
                .map(|(i, f)| LookAheadVehicle::from_paper(f, i))
                .collect(),
            ps,
            cov,
        )
        .unwrap();
        for unit in [1e-3, 1.0, 1e3] {
            let speed = 20.0 * unit;
            let paper = crate::stationary(&platoon, &an, speed);
            let st =
                steady::steady_state(&la, &DVector::zeros(1), &DVector::from_element(1, speed))
                    .unwrap();
            let var = steady::stationary_variance(&la, &st, usize::MAX);
            for (i, v) in st.vehicles.iter().enumerate() {
                let verdict = &an.verdicts[i];
                let want = |z: crate::ZeroCount| z.value().unwrap_or(usize::MAX).min(2);
                assert_eq!(v.mean_zeros(), want(verdict.m11_zeros), "{s:?} vehicle {i}");
                assert_eq!(v.link_zeros(), want(verdict.m21_zeros), "{s:?} vehicle {i}");
                if let Some(m) = paper.mean[i] {
                    assert!(
                        (v.zeta_constant.value - m).abs() <= 1e-8 * speed.max(m.abs()),
                        "{s:?} vehicle {i}: mean {} against {m}",
                        v.zeta_constant.value
                    );
                }
                match (&var, paper.variance[i]) {
                    (Ok(got), Some(want)) => {
                        assert!(
                            (got[i] - want).abs() <= 1e-8 * want.abs().max(1e-300),
                            "{s:?} vehicle {i}: variance {} against {want}",
                            got[i]
                        );
                        if want > 0.0 {
                            nonzero += 1;
                        }
                    }
                    (Err(_), None) => {}
                    (got, want) => panic!("{s:?} vehicle {i}: {got:?} against {want:?}"),
                }
            }
        }
    }
    assert!(nonzero > 0, "some strategy leaves a stationary variance");
}

/// Plexe's presets under hold behind a cruising leader: two zeros at z = 1 everywhere (the
/// spacing error and every held value's innovation vanish), so the stationary mean and
/// variance are zero; and the dense recursion from rest goes there.
#[test]
fn plexe_presets_settle_to_zero() {
    use plexe::*;
    let (dt, tau) = (0.1, 0.5);
    // CONSENSUS in front: its leader term presumes consensus spacing between it and the
    // leader (behind other presets it settles at a spacing error of its own; below).
    let vehicles = vec![
        consensus(&Consensus::default(), dt, tau, 1),
        consensus(&Consensus::default(), dt, tau, 2),
        cacc(&Cacc::default(), dt, tau, 3),
        cacc(&Cacc::default(), dt, tau, 4),
        flatbed(&Flatbed::default(), dt, tau, 5),
        ploeg(&Ploeg::default(), dt, tau, 6),
    ];
    let links: usize = vehicles.iter().map(|v| v.links.len()).sum();
    let p = vec![0.7; links];
    let cov = DMatrix::from_diagonal(&DVector::from_iterator(
        links,
        p.iter().map(|p| p * (1.0 - p)),
    ));
    let la = LookAheadPlatoon::new(SIGNALS, vehicles, p, cov).unwrap();
    for speed in [27.78e-3, 27.78, 27.78e3] {
        let sigma0 = DVector::from_vec(vec![0.0, speed, 0.0]);
        let sigma1 = DVector::from_vec(vec![speed * dt, 0.0, 0.0]);
        let st = steady::steady_state(&la, &sigma0, &sigma1).unwrap();
        for v in &st.vehicles {
            assert_eq!((v.mean_zeros(), v.link_zeros()), (2, 2), "{v:?}");
        }
        let var = steady::stationary_variance(&la, &st, usize::MAX).unwrap();
        assert!(var.iter().all(|v| *v == 0.0));
    }
    // CONSENSUS behind a PLOEG follower, which keeps 0.5 s where CONSENSUS's leader term wants
    // 0.8 s: one zero, and a constant spacing error proportional to the speed. At rest in the
    // moving frame the command is zero: `K_p (g − h v) + K_0 (0.5 v + g − 2 h v) = 0`, so
    // `ζ = g − h v = (h K_0 − 0.5 K_0) v / (K_p + K_0) = 24 / 940 v`.
    let mixed = vec![
        ploeg(&Ploeg::default(), dt, tau, 1),
        consensus(&Consensus::default(), dt, tau, 2),
    ];
    let links: usize = mixed.iter().map(|v| v.links.len()).sum();
    let p = vec![0.7; links];
    let cov = Covariance::Diagonal(p.iter().map(|p| p * (1.0 - p)).collect());
    let la = LookAheadPlatoon::new(SIGNALS, mixed, p, cov).unwrap();
    let mut per_speed = Vec::new();
    for speed in [27.78e-3, 27.78, 27.78e3] {
        let sigma0 = DVector::from_vec(vec![0.0, speed, 0.0]);
        let sigma1 = DVector::from_vec(vec![speed * dt, 0.0, 0.0]);
        let st = steady::steady_state(&la, &sigma0, &sigma1).unwrap();
        let v = &st.vehicles[1];
        assert_eq!(v.mean_zeros(), 1, "{v:?}");
        per_speed.push(v.zeta_constant.value / speed);
    }
    let want = (0.8 - 0.5) * 80.0 / 940.0;
    for r in &per_speed {
        assert!(
            (r - want).abs() <= 1e-9 * want,
            "{per_speed:?} against {want}"
        );
    }
    let _ = vehicle; // the random vehicles are the other tests'
}

/// A long CACC platoon keeps its zeros at z = 1 at every vehicle: the round-off bounds grow as
/// the cascade's errors can, not as the absolute values of its gains compound (which overflow
/// after about 1,100 followers and turned every zero behind them into "no zero"). 3,000
/// followers at 1e-3, 1 and 1e3 m/s; every count is 2, and the bounds stay finite and far
/// below the numbers they guard.
#[test]
fn long_platoons_keep_their_zeros() {
    use plexe::*;
    let (dt, tau) = (0.1, 0.5);
    let n = 3_000;
    let vehicles: Vec<LookAheadVehicle> = (1..=n)
        .map(|i| cacc(&Cacc::default(), dt, tau, i))
        .collect();
    let links: usize = vehicles.iter().map(|v| v.links.len()).sum();
    let p: Vec<f64> = (0..links)
        .map(|l| if l % 2 == 0 { 0.9 } else { 0.8 })
        .collect();
    let cov = Covariance::Diagonal(p.iter().map(|p| p * (1.0 - p)).collect());
    let la = LookAheadPlatoon::new(SIGNALS, vehicles, p, cov).unwrap();
    for speed in [27.78e-3, 27.78, 27.78e3] {
        let sigma0 = DVector::from_vec(vec![0.0, speed, 0.0]);
        let sigma1 = DVector::from_vec(vec![speed * dt, 0.0, 0.0]);
        let st = steady::steady_state(&la, &sigma0, &sigma1).unwrap();
        for (i, v) in st.vehicles.iter().enumerate() {
            assert_eq!(
                (v.mean_zeros(), v.link_zeros()),
                (2, 2),
                "speed {speed}, vehicle {}: {v:?}",
                i + 1
            );
            assert!(
                v.zeta_drift.bound.is_finite() && v.zeta_drift.bound < 1e-6 * speed * dt,
                "{v:?}"
            );
        }
        assert!(st.variance_vanishes(n));
    }
}
