//! The structured computations against the paper's dense Kronecker formulas, on small
//! heterogeneous platoons with spatially correlated channels.
//!
//! Tolerances are relative, and set by the dense side, which is the less accurate one:
//!
//! * Eigenvalues. A general eigen-solver is backward stable, so an eigenvalue moves by about
//!   `eps κ`, with `κ` the eigenvector condition number. The companion-form loops have
//!   `κ(α_i)` up to ~1e4, and `κ(A ⊗ A) = κ(A)²`, so the dense `ρ(A ⊗ A + Δ)` carries errors up
//!   to ~1e-7 relative (4e-7 was seen), while the per-vehicle radii are computed on matrices
//!   of size 28 with `κ(α_i)` only. Loops with close eigenvalue pairs (seen with
//!   zero-measurement, whose `α_i = A_i`) lose far more, up to 1e-3: those cases are
//!   detected (the dense radius of the transposed operator disagrees) and skipped. `ρ(A)` is
//!   compared at 1e-7 and `ρ(A ⊗ A + Δ)` at 1e-5.
//! * Linear solves and recursions: LU on `I - A ⊗ A - Δ` and the dense recursion are accurate
//!   to ~`eps κ(I - L)` with `κ` modest for MSS platoons; 1e-8 relative to the largest value.
//!
//! A wrong term (a missing cross-covariance, `p` for `p(1-p)`, a wrong block of `P_Θ`) moves
//! these numbers by 1e-3 or more, far outside every tolerance.

use nalgebra::DMatrix;
use platoon_mss::dense::lemma1;
use platoon_mss::spectral::spectral_radius;
use platoon_mss::{analyze, predict, stationary, Decision, Platoon, Strategy, VehicleModel};
use proptest::prelude::*;

/// One vehicle of the paper's controller family (section 5.3):
/// `G = g/(z-1)`, `K = (k/(1+h)) z (z+c) / ((z-1)(z+λ)(z-h/(1+h)))`.
#[derive(Debug, Clone)]
struct Params {
    g: f64,
    k: f64,
    c: f64,
    lambda: f64,
    p: f64,
    h: f64,
    strategy: Strategy,
}

fn model(par: &Params) -> VehicleModel {
    let b =
        platoon_mss::vehicle::paper_family(par.g, par.k, par.c, par.lambda, par.h, par.strategy)
            .unwrap();
    VehicleModel::from_blocks(&b)
}

fn strategy() -> impl Strategy_<Value = Strategy> {
    prop::sample::select(Strategy::ALL.to_vec())
}
use proptest::strategy::Strategy as Strategy_;

/// Heterogeneous headways too: the controller pole `h/(1+h)` then differs between vehicles,
/// so the platoon matrices have distinct eigenvalues, where dense eigen-solvers are accurate
/// (repeated ones are checked separately below).
fn params() -> impl Strategy_<Value = Params> {
    (
        0.9f64..1.1,
        1.2f64..1.45,
        -0.9f64..-0.84,
        0.74f64..0.84,
        0.86f64..1.0,
        3.5f64..4.5,
        strategy(),
    )
        .prop_map(|(g, k, c, lambda, p, h, strategy)| Params {
            g,
            k,
            c,
            lambda,
            p,
            h,
            strategy,
        })
}

/// Common-shock correlation: `θ_i = s b_i`, `Cov(θ_i, θ_j) = p_i p_j (1/shock - 1)`.
fn common_shock(p: &[f64], shock: f64) -> DMatrix<f64> {
    let n = p.len();
    DMatrix::from_fn(n, n, |i, j| {
        if i == j {
            p[i] * (1.0 - p[i])
        } else {
            p[i] * p[j] * (1.0 / shock - 1.0)
        }
    })
}

fn platoon(pars: &[Params], shock_gap: f64) -> Platoon {
    let p: Vec<f64> = pars.iter().map(|x| x.p).collect();
    let pmax = p.iter().cloned().fold(0.0, f64::max);
    let shock = pmax + (1.0 - pmax) * shock_gap;
    let vehicles = pars.iter().map(model).collect();
    Platoon::new(vehicles, p.clone(), common_shock(&p, shock)).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / (1.0 + a.abs().max(b.abs()))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    /// Theorem 1 radii: `ρ(A) = max ρ(α_i)` and `ρ(A ⊗ A + Δ) = max_i ρ(L_ii)` whatever the
    /// spatial correlation (NOTES.md), and the rows of `M_11(1)`, `M_21(1)`.
    #[test]
    fn radii_and_m_at_one_match_dense(pars in prop::collection::vec(params(), 2..4), gap in 0.0f64..1.0) {
        let pl = platoon(&pars, gap);
        let an = analyze(&pl);
        let dense = lemma1(&pl);
        let (rho_a, rho_2) = dense.radii().unwrap();
        prop_assert!(rel(an.rho_mean.unwrap(), rho_a) < 1e-7, "rho(A) {} vs {}", an.rho_mean.unwrap(), rho_a);
        // The dense reference is trusted only where it agrees with itself under an exact
        // similarity (the transpose has the same spectrum): clustered spectra of these
        // non-normal operators can throw the dense eigen-solver off by 1e-3 (seen; numpy's
        // LAPACK agrees with the structured value there), and such cases say nothing.
        let rho_2t = spectral_radius(&dense.second_moment_operator().transpose()).unwrap();
        prop_assume!(rel(rho_2, rho_2t) < 1e-7);
        prop_assert!(rel(an.rho_variance.unwrap(), rho_2) < 1e-5, "rho2 {} vs {}", an.rho_variance.unwrap(), rho_2);
        let (m11, m21) = dense.m_at_1().unwrap();
        let mut row = 0;
        for (i, v) in an.verdicts.iter().enumerate() {
            prop_assert!((v.m11_at_1.unwrap() - m11[i]).abs() < 1e-8, "M11 row {i}");
            for b in &v.m21_at_1 {
                prop_assert!((b.unwrap() - m21[row]).abs() < 1e-8, "M21 row {row}");
                row += 1;
            }
        }
    }

    /// Every off-diagonal pair operator `L_ij` has radius at most `max(ρ(L_ii), ρ(L_jj))`.
    #[test]
    fn pair_blocks_are_dominated_by_their_diagonal(pars in prop::collection::vec(params(), 2..3), gap in 0.0f64..1.0) {
        let pl = platoon(&pars, gap);
        let q = pl.p_theta();
        let l = |i: usize, j: usize| {
            let (ti, tj) = (pl.terms(i), pl.terms(j));
            spectral_radius(&(tj.alpha.kronecker(&ti.alpha) + tj.bcv.kronecker(&ti.bcv) * q.get(i, j))).unwrap()
        };
        let bound = l(0, 0).max(l(1, 1));
        prop_assert!(l(0, 1) <= bound * (1.0 + 1e-9), "{} > {}", l(0, 1), bound);
    }

    /// Corollary 1: structured stationary mean and variance against the Kronecker solve.
    #[test]
    fn stationary_matches_dense(mut pars in prop::collection::vec(params(), 2..4), gap in 0.0f64..1.0, m0 in 5.0f64..40.0) {
        // One zero at 1 in the first vehicle: non-zero stationary statistics all the way down.
        pars[0].strategy = Strategy::HoldMeasurement;
        pars[0].p = 0.93 + 0.04 * gap;
        let pl = platoon(&pars, gap);
        let an = analyze(&pl);
        prop_assume!(an.mss == Decision::Holds);
        let st = stationary(&pl, &an, m0);
        let zero_v = an.verdicts.iter().all(|v| v.m21_zeros.value().unwrap() >= 2);
        let (mu, var) = lemma1(&pl).stationary(m0, zero_v).unwrap();
        prop_assert!(var[0] > 1e-3, "the first vehicle's variance is non-zero: {}", var[0]);
        for i in 0..pl.len() {
            let (sm, sv) = (st.mean[i].unwrap(), st.variance[i].unwrap());
            prop_assert!((sm - mu[i]).abs() <= 1e-8 * (1.0 + mu[i].abs()), "mean {i}: {sm} vs {}", mu[i]);
            prop_assert!((sv - var[i]).abs() <= 1e-8 * (1.0 + var[i].abs()), "var {i}: {sv} vs {}", var[i]);
        }
    }

    /// Lemma 2: the block recursion against the dense one, for an accelerating leader.
    #[test]
    fn moments_match_dense(pars in prop::collection::vec(params(), 2..4), gap in 0.0f64..1.0) {
        let pl = platoon(&pars, gap);
        let steps = 80;
        let mut y0 = vec![0.0; steps];
        let mut v = 0.0;
        for k in 1..steps {
            y0[k] = y0[k - 1] + v;
            v = if k < 20 { v + 1.5 } else if k > 50 { (v - 1.0f64).max(0.0) } else { v };
        }
        let got = predict(&pl, &y0, &|_| {}).expect("Bernoulli links");
        let want = lemma1(&pl).moments(&y0);
        let scale_m = want.iter().map(|(m, _)| m.amax()).fold(1.0, f64::max);
        let scale_v = want.iter().map(|(_, v)| v.amax()).fold(1.0, f64::max);
        for (k, (m, var)) in want.iter().enumerate() {
            for i in 0..pl.len() {
                prop_assert!((got.mean(k, i) - m[i]).abs() <= 1e-9 * scale_m, "mean k={k} i={i}");
                prop_assert!((got.variance(k, i) - var[i]).abs() <= 1e-8 * scale_v, "var k={k} i={i}: {} vs {}", got.variance(k, i), var[i]);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    /// A platoon formed in motion: Lemma 2 from the cruise equilibrium, block recursion
    /// against the dense one started at the same stacked `x(0)`, for a leader that cruises and
    /// then brakes. Tolerances as for the start from rest.
    #[test]
    fn cruise_start_moments_match_dense(pars in prop::collection::vec(params(), 2..4), gap in 0.0f64..1.0, v in 5.0f64..35.0) {
        let pl = platoon(&pars, gap).cruising(v).unwrap();
        let steps = 80;
        let mut y0 = vec![0.0; steps];
        let mut speed = v;
        for k in 1..steps {
            y0[k] = y0[k - 1] + speed;
            if k > 30 {
                speed = (speed - 0.8f64).max(0.0);
            }
        }
        let got = predict(&pl, &y0, &|_| {}).expect("Bernoulli links");
        let want = lemma1(&pl).moments(&y0);
        let scale_m = want.iter().map(|(m, _)| m.amax()).fold(1.0, f64::max);
        let scale_v = want.iter().map(|(_, v)| v.amax()).fold(1.0, f64::max);
        for (k, (m, var)) in want.iter().enumerate() {
            for i in 0..pl.len() {
                prop_assert!((got.mean(k, i) - m[i]).abs() <= 1e-9 * scale_m, "mean k={k} i={i}");
                prop_assert!((got.variance(k, i) - var[i]).abs() <= 1e-8 * scale_v, "var k={k} i={i}: {} vs {}", got.variance(k, i), var[i]);
            }
        }
    }

    /// The cruise equilibrium is one: with every packet arriving (`p = 1`) and the leader at
    /// constant speed, the platoon stays there, `ζ_i(k) = 0` to the round-off of its terms
    /// (`mean_scale`, 2^12 ε of it) and no variance; at scales 1e-3 to 1e3 of the speed.
    #[test]
    fn a_cruising_platoon_with_perfect_links_stays_at_equilibrium(mut pars in prop::collection::vec(params(), 1..4), v in 5.0f64..35.0, scale in prop::sample::select(vec![1e-3, 1.0, 1e3])) {
        for x in &mut pars {
            x.p = 1.0;
        }
        let s = v * scale;
        let pl = platoon(&pars, 0.0).cruising(s).unwrap();
        let y0: Vec<f64> = (0..120).map(|k| s * k as f64).collect();
        let got = predict(&pl, &y0, &|_| {}).unwrap();
        for k in 0..y0.len() {
            for i in 0..pl.len() {
                let p = got.point(k, i);
                prop_assert!(p.mean.abs() <= 4096.0 * f64::EPSILON * p.mean_scale, "k={k} i={i}: {} (scale {})", p.mean, p.mean_scale);
                prop_assert!(p.variance == 0.0);
            }
        }
    }
}

/// The homogeneous example of section 5.2 with the corrected controller (NOTES.md item 1):
/// per vehicle `ρ(α) = 0.85541`, `ρ(α ⊗ α + δ) = 0.84905`, two zeros at 1 in `M_a` and `M_b`.
#[test]
fn homogeneous_paper_example() {
    let par = Params {
        g: 1.0,
        k: 1.35,
        c: -0.88,
        lambda: 0.79,
        p: 0.9,
        h: 4.0,
        strategy: Strategy::HoldErrorAndControl,
    };
    let pl = Platoon::independent(vec![model(&par); 10], vec![0.9; 10]).unwrap();
    let an = analyze(&pl);
    assert_eq!(an.mss, Decision::Holds);
    assert!(
        (an.rho_mean.unwrap() - 0.85541).abs() < 5e-6,
        "{:?}",
        an.rho_mean
    );
    assert!(
        (an.rho_variance.unwrap() - 0.84905).abs() < 5e-6,
        "{:?}",
        an.rho_variance
    );
    assert_eq!(an.vehicles[0].ma_zeros.value(), Some(2));
    assert_eq!(an.vehicles[0].mb_zeros.value(), Some(2));
    let st = stationary(&pl, &an, 35.0);
    assert!(st.mean.iter().all(|m| *m == Some(0.0)));
    assert!(st.variance.iter().all(|v| *v == Some(0.0)));
}

/// NOTES.md: with identical followers every eigenvalue repeats `N` times in a non-normal
/// `A`, and a dense eigen-solver loses digits, while the per-vehicle radius stays exact.
/// Here `ρ(α) = 0.85541` for each of ten vehicles.
#[test]
fn repeated_eigenvalues_are_exact_in_the_structured_path() {
    let par = Params {
        g: 1.0,
        k: 1.35,
        c: -0.88,
        lambda: 0.79,
        p: 0.9,
        h: 4.0,
        strategy: Strategy::HoldErrorAndControl,
    };
    let single = Platoon::independent(vec![model(&par)], vec![0.9]).unwrap();
    let ten = Platoon::independent(vec![model(&par); 10], vec![0.9; 10]).unwrap();
    let exact = spectral_radius(&single.terms(0).alpha).unwrap();
    assert_eq!(analyze(&ten).rho_mean.unwrap(), exact);
    let dense = spectral_radius(&lemma1(&ten).a).unwrap();
    // The dense value is off in the third or fourth digit (NOTES.md: 0.8590 for 0.85541).
    assert!(rel(dense, exact) > 1e-4, "dense {dense} vs exact {exact}");
}
