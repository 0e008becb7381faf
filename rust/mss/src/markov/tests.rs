//! The structured Markov results against the product-chain MJLS on the full platoon matrices
//! ([`super::dense`]), on small heterogeneous platoons with mixed strategies, per-link and
//! shared chains.
//!
//! Tolerances. The radii: the dense operators have `S^N (N n)²` rows and repeated,
//! non-normal eigenvalues (the per-vehicle spectra reappear in every pair block), where a
//! backward-stable eigen-solver moves an eigenvalue by about `eps κ`; as in
//! `tests/structured_vs_dense.rs`, 1e-7 relative for the mean operator and 1e-5 for the
//! second-moment one. The moments: the dense recursion carries raw moments, whose variance is
//! a difference of terms of size `E ζ²`, so the comparison is relative to the largest second
//! moment, at 1e-9. A missing cross term or a wrong mode weight moves these by 1e-3 or more.

use super::dense::DenseMjls;
use super::moments::max_exact_vehicles;
use super::*;
use crate::conditions::Decision;
use crate::vehicle::{paper_family, Strategy};
use nalgebra::DMatrix;
use proptest::prelude::*;
use proptest::strategy::Strategy as _;

fn vehicle(g: f64, k: f64, h: f64, strategy: Strategy) -> VehicleModel {
    VehicleModel::from_blocks(&paper_family(g, k, -0.88, 0.79, h, strategy).unwrap())
}

/// A Gilbert–Elliott chain with its arrival probabilities (good, bad).
fn ge(p_gb: f64, p_bg: f64, loss_bad: f64) -> (MarkovChain, Vec<f64>) {
    (
        MarkovChain::gilbert_elliott(p_gb, p_bg).unwrap(),
        vec![1.0, 1.0 - loss_bad],
    )
}

#[derive(Debug, Clone)]
struct Case {
    vehicles: Vec<(f64, f64, f64, Strategy)>,
    chains: Vec<(f64, f64, f64)>,
    shared: bool,
}

fn case(max_n: usize) -> impl proptest::strategy::Strategy<Value = Case> {
    (1..=max_n, any::<bool>()).prop_flat_map(|(n, shared)| {
        let veh = prop::collection::vec(
            (
                0.9f64..1.1,
                1.2f64..1.45,
                3.5f64..4.5,
                prop::sample::select(Strategy::ALL.to_vec()),
            ),
            n,
        );
        let chains = prop::collection::vec((0.02f64..0.3, 0.1f64..0.6, 0.2f64..0.7), n);
        (veh, chains).prop_map(move |(vehicles, chains)| Case {
            vehicles,
            chains,
            shared,
        })
    })
}

fn build(c: &Case) -> (Platoon, MarkovLinks) {
    let vehicles: Vec<VehicleModel> = c
        .vehicles
        .iter()
        .map(|&(g, k, h, s)| vehicle(g, k, h, s))
        .collect();
    let n = vehicles.len();
    let links = if c.shared {
        let (chain, _) = ge(c.chains[0].0, c.chains[0].1, 0.0);
        MarkovLinks {
            chains: vec![chain],
            shared: true,
            arrival: c.chains.iter().map(|x| vec![1.0, 1.0 - x.2]).collect(),
        }
    } else {
        let (chains, arrival) = c.chains.iter().map(|x| ge(x.0, x.1, x.2)).unzip();
        MarkovLinks {
            chains,
            shared: false,
            arrival,
        }
    };
    assert_eq!(links.links(), n);
    (Platoon::markov(vehicles, links.clone()).unwrap(), links)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / (1.0 + a.abs().max(b.abs()))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10, ..ProptestConfig::default() })]

    /// `ρ(Λ) = max_i ρ(Λ2_i)` and `ρ(Λ_mean) = max_i ρ(Λ1_i)`: the per-vehicle radii against
    /// the product-chain operators (two followers, so the dense second-moment operator stays
    /// below 1,000 rows per mode pair).
    #[test]
    fn radii_are_the_largest_per_vehicle_ones(c in case(2)) {
        let (pl, links) = build(&c);
        let an = analyze(&pl, &links);
        let dense = DenseMjls::new(&pl, &links);
        let (r1, r2) = (dense.rho_mean().unwrap(), dense.rho_variance().unwrap());
        prop_assert!(rel(an.rho_mean.unwrap(), r1) < 1e-7, "{:?} vs {r1}", an.rho_mean);
        prop_assert!(rel(an.rho_variance.unwrap(), r2) < 1e-5, "{:?} vs {r2}", an.rho_variance);
    }

    /// The structured Lemma 2 against the product-chain recursion, 30 steps of a leader
    /// that accelerates, then cruises.
    #[test]
    fn moments_match_the_product_chain(c in case(3)) {
        let (pl, links) = build(&c);
        let y0: Vec<f64> = (0..30).map(|k| {
            let k = k as f64;
            if k < 10.0 { 0.05 * k * k } else { 5.0 + (k - 10.0) }
        }).collect();
        let got = crate::predict(&pl, &y0, &|_| {}).unwrap();
        let (mean, var) = DenseMjls::new(&pl, &links).moments(&y0);
        let n = pl.len();
        let top = var.iter().cloned().fold(1.0, f64::max);
        let mtop = mean.iter().map(|x| x.abs()).fold(1.0, f64::max);
        for k in 0..y0.len() {
            for i in 0..n {
                let (m, v) = (got.mean(k, i), got.variance(k, i));
                prop_assert!((m - mean[k * n + i]).abs() <= 1e-10 * mtop,
                    "mean k={k} i={i}: {m} vs {}", mean[k * n + i]);
                prop_assert!((v - var[k * n + i]).abs() <= 1e-9 * top,
                    "variance k={k} i={i}: {v} vs {}", var[k * n + i]);
            }
        }
    }

    /// The same from a platoon formed in motion (`Platoon::cruising`): the per-mode means start
    /// at `π_s x̄`, the product chain's raw moments at `π_s x̄` and `π_s x̄ x̄ᵀ`; a leader that
    /// cruises at the start's speed, then brakes. The reference's variance is a difference of
    /// raw second moments of states the size of the positions `Y` (up to 900 m here, not 25 m
    /// as from rest), so its round-off is about `ε Y²` times the steps and the norms of `C_ζ`
    /// (a few hundred): `1e-13 Y²` is added to the tolerance from rest.
    #[test]
    fn moments_from_a_cruise_start_match_the_product_chain(c in case(3), v in 5.0f64..30.0) {
        let (pl, links) = build(&c);
        let pl = pl.cruising(v).unwrap();
        let mut y0 = vec![0.0; 30];
        let mut speed = v;
        for k in 1..30 {
            y0[k] = y0[k - 1] + speed;
            if k > 12 {
                speed = (speed - 1.5f64).max(0.0);
            }
        }
        let got = crate::predict(&pl, &y0, &|_| {}).unwrap();
        let (mean, var) = DenseMjls::new(&pl, &links).moments(&y0);
        let n = pl.len();
        let y = y0.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        let top = var.iter().cloned().fold(1.0, f64::max) + 1e-4 * y * y;
        let mtop = mean.iter().map(|x| x.abs()).fold(1.0, f64::max);
        for k in 0..y0.len() {
            for i in 0..n {
                let (m, va) = (got.mean(k, i), got.variance(k, i));
                prop_assert!((m - mean[k * n + i]).abs() <= 1e-10 * mtop,
                    "mean k={k} i={i}: {m} vs {}", mean[k * n + i]);
                prop_assert!((va - var[k * n + i]).abs() <= 1e-9 * top,
                    "variance k={k} i={i}: {va} vs {}", var[k * n + i]);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// The running sums of `memory_bytes` and `step_work` against the double sum over pairs it stands for,
    /// for every prefix, with per-link and shared chains (and, with one state, the Bernoulli
    /// count): the pair blocks' numbers are integers below 2^53, so the two are equal.
    #[test]
    fn memory_bytes_is_the_sum_over_pairs(c in case(6)) {
        let (pl, links) = build(&c);
        let states = links.chains[0].states() as f64;
        for k in 0..=pl.len() {
            let dims: Vec<f64> = (0..k).map(|i| pl.vehicle(i).n_x() as f64).collect();
            let modes = |i: usize, j: usize| if links.shared { states } else { states.powi((j - i + 1) as i32) };
            let (mut numbers, mut work) = (0.0, 0.0);
            for i in 0..k {
                for j in i..k {
                    numbers += modes(i, j) * (2.0 * dims[i] * dims[j] + dims[i] + dims[j] + 1.0);
                    work += modes(i, j) * dims[i] * dims[j] * (dims[i] + dims[j]);
                }
                numbers += 4.0 * dims[i] * modes(i, i);
            }
            let blocks: f64 = (0..k).flat_map(|i| (i..k).map(move |j| (i, j))).map(|(i, j)| modes(i, j)).sum();
            let direct = 8.0 * numbers + 208.0 * blocks + 4096.0 * k as f64;
            let work = work + 330.0 * blocks;
            prop_assert_eq!(crate::memory_bytes(&pl, k), direct, "k = {}", k);
            prop_assert_eq!(crate::step_work(&pl, k), work, "k = {}", k);
        }
        let budget = crate::memory_bytes(&pl, pl.len() / 2) + 1.0;
        let fits = crate::predictable_vehicles(&pl, budget, f64::INFINITY);
        prop_assert!(crate::memory_bytes(&pl, fits) <= budget);
        prop_assert!(fits == max_exact_vehicles(&links).min(pl.len()) || crate::memory_bytes(&pl, fits + 1) > budget);
    }
}

/// The symmetric restriction of `Λ2_i` has the radius of the full Kronecker form.
#[test]
fn symmetric_restriction_keeps_the_markov_radius() {
    for strategy in Strategy::ALL {
        let f = vehicle(1.0, 1.35, 4.0, strategy);
        let (chain, arrival) = ge(0.05, 0.2, 0.6);
        let bcv = &f.b * &f.c_v;
        let blocks: Vec<DMatrix<f64>> = arrival
            .iter()
            .map(|&a| {
                let al = f.alpha(a);
                al.kronecker(&al) + bcv.kronecker(&bcv) * (a * (1.0 - a))
            })
            .collect();
        let full = spectral_radius(&mix_blocks(&chain, &blocks, 2)).unwrap();
        let sym = radii(&f, &chain, &arrival).1.unwrap();
        assert!(rel(full, sym) < 1e-9, "{strategy:?}: {full} vs {sym}");
    }
}

/// A chain whose states all deliver with the same probability is the Bernoulli channel:
/// the same verdict, radii, zeros, stationary values and Lemma 2 curves.
#[test]
fn equal_arrival_in_every_state_is_the_bernoulli_channel() {
    let vehicles: Vec<VehicleModel> = [
        Strategy::ALL[0],
        Strategy::ALL[2 % Strategy::ALL.len()],
        Strategy::ALL[Strategy::ALL.len() - 1],
    ]
    .iter()
    .enumerate()
    .map(|(i, &s)| vehicle(1.0 - 0.03 * i as f64, 1.35, 4.0 + 0.2 * i as f64, s))
    .collect();
    let p = [0.9, 0.85, 0.95];
    for shared in [false, true] {
        let chain = MarkovChain::gilbert_elliott(0.05, 0.2).unwrap();
        let links = MarkovLinks {
            chains: if shared { vec![chain] } else { vec![chain; 3] },
            shared,
            arrival: p.iter().map(|&x| vec![x, x]).collect(),
        };
        let mk = Platoon::markov(vehicles.clone(), links).unwrap();
        let bern = Platoon::independent(vehicles.clone(), p.to_vec()).unwrap();
        let (a, b) = (crate::analyze(&mk), crate::analyze(&bern));
        assert_eq!(a.mss, b.mss, "{:#?}\n{:#?}", a, b);
        assert_eq!((a.mean, a.variance), (b.mean, b.variance));
        assert!(rel(a.rho_mean.unwrap(), b.rho_mean.unwrap()) < 1e-10);
        assert!(rel(a.rho_variance.unwrap(), b.rho_variance.unwrap()) < 1e-10);
        for (x, y) in a.verdicts.iter().zip(&b.verdicts) {
            let cap = |z: ZeroCount| z.value().map(|v| v.min(3));
            assert_eq!(cap(x.m11_zeros), cap(y.m11_zeros));
            assert_eq!(cap(x.m21_zeros), cap(y.m21_zeros));
            assert_eq!((x.mean, x.variance), (y.mean, y.variance));
        }
        let (sa, sb) = (
            crate::stationary(&mk, &a, 35.0),
            crate::stationary(&bern, &b, 35.0),
        );
        for i in 0..3 {
            match (sa.mean[i], sb.mean[i]) {
                (Some(x), Some(y)) => assert!(rel(x, y) < 1e-9, "mean {i}: {x} vs {y}"),
                (x, y) => assert_eq!(x, y),
            }
            match (sa.variance[i], sb.variance[i]) {
                (Some(x), Some(y)) => assert!(rel(x, y) < 1e-9, "variance {i}: {x} vs {y}"),
                (x, y) => assert_eq!(x, y),
            }
        }
        let y0: Vec<f64> = (0..150).map(|k| 35.0 * k as f64).collect();
        let (pa, pb) = (
            crate::predict(&mk, &y0, &|_| {}).unwrap(),
            crate::predict(&bern, &y0, &|_| {}).unwrap(),
        );
        for k in 0..y0.len() {
            for i in 0..3 {
                assert!(rel(pa.mean(k, i), pb.mean(k, i)) < 1e-9);
                let (va, vb) = (pa.variance(k, i), pb.variance(k, i));
                assert!(
                    (va - vb).abs() <= 1e-9 * (1.0 + vb),
                    "k={k} i={i}: {va} vs {vb}"
                );
            }
        }
    }
}

/// Corollary 1 for Markov links: the stationary values are where the exact recursion ends
/// up after a long run with a ramp leader.
#[test]
fn stationary_values_are_the_limit_of_the_recursion() {
    let strategies = Strategy::ALL;
    for shared in [false, true] {
        for strategy in strategies {
            let vehicles: Vec<VehicleModel> = (0..3)
                .map(|i| vehicle(1.0, 1.35 - 0.05 * i as f64, 4.0, strategy))
                .collect();
            let links = if shared {
                MarkovLinks {
                    chains: vec![MarkovChain::gilbert_elliott(0.1, 0.4).unwrap()],
                    shared,
                    arrival: vec![vec![0.99, 0.7]; 3],
                }
            } else {
                MarkovLinks {
                    chains: vec![MarkovChain::gilbert_elliott(0.1, 0.4).unwrap(); 3],
                    shared,
                    arrival: vec![vec![0.99, 0.7], vec![1.0, 0.8], vec![0.98, 0.75]],
                }
            };
            let pl = Platoon::markov(vehicles, links).unwrap();
            let an = crate::analyze(&pl);
            let st = crate::stationary(&pl, &an, 2.0);
            let y0: Vec<f64> = (0..3000).map(|k| 2.0 * k as f64).collect();
            let m = crate::predict(&pl, &y0, &|_| {}).unwrap();
            let last = y0.len() - 1;
            for i in 0..3 {
                if let Some(mu) = st.mean[i] {
                    assert!(
                        (m.mean(last, i) - mu).abs() <= 1e-6 * (1.0 + mu.abs()),
                        "{strategy:?} shared={shared} mean {i}: {} vs {mu}",
                        m.mean(last, i)
                    );
                }
                if let Some(v) = st.variance[i] {
                    assert!(
                        (m.variance(last, i) - v).abs() <= 1e-6 * (1.0 + v),
                        "{strategy:?} shared={shared} variance {i}: {} vs {v}",
                        m.variance(last, i)
                    );
                } else {
                    assert_ne!(an.verdicts[i].variance, Decision::Holds);
                }
            }
        }
    }
}

/// With per-link chains the rows of `M_11` are the per-vehicle `M_a` in series with the
/// `T̄_k` ahead: the cascade's Taylor coefficients give the same zeros.
#[test]
fn per_link_rows_are_the_series_of_per_vehicle_ones() {
    for strategy in Strategy::ALL {
        let vehicles: Vec<VehicleModel> = (0..4)
            .map(|i| vehicle(1.0, 1.3 + 0.03 * i as f64, 4.0, strategy))
            .collect();
        let (chains, arrival) = (0..4).map(|i| ge(0.05, 0.2 + 0.05 * i as f64, 0.5)).unzip();
        let links = MarkovLinks {
            chains,
            shared: false,
            arrival,
        };
        let pl = Platoon::markov(vehicles, links.clone()).unwrap();
        let conds: Vec<VehicleConditions> = (0..4)
            .map(|i| vehicle_conditions_markov(pl.vehicle(i), links.chain_of(i), &links.arrival[i]))
            .collect();
        let series = crate::conditions::series_rows(&conds);
        let exact = cascade_rows(&pl, &links);
        for i in 0..4 {
            let (a, b) = (series[i].m11_zeros.value(), exact[i].0.zeros.value());
            assert_eq!(
                a.map(|x| x.min(3)),
                b.map(|x| x.min(3)),
                "{strategy:?} row {i}"
            );
            assert!(rel(series[i].m11_at_1.unwrap(), exact[i].0.at_1.unwrap()) < 1e-9);
        }
    }
}

/// Exact moments of per-link chains stop at the mode budget, with the reason.
#[test]
fn too_many_per_link_modes_are_refused() {
    let n = 14;
    let vehicles: Vec<VehicleModel> = (0..n)
        .map(|_| vehicle(1.0, 1.35, 4.0, Strategy::ALL[0]))
        .collect();
    let (chains, arrival) = (0..n).map(|_| ge(0.05, 0.3, 0.5)).unzip();
    let links = MarkovLinks {
        chains,
        shared: false,
        arrival,
    };
    assert_eq!(max_exact_vehicles(&links), 11);
    let pl = Platoon::markov(vehicles, links).unwrap();
    let err = crate::predict(&pl, &[0.0; 5], &|_| {}).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("at most 11 followers") && text.contains("shared = true"),
        "{text}"
    );
    // The verdict and the stationary means are exact at any length; the variances stop.
    let an = crate::analyze(&pl);
    let st = crate::stationary(&pl, &an, 1.0);
    if an.variance == Decision::Holds {
        assert_eq!(
            st.variance_limit,
            Some(crate::stationary::VarianceLimit {
                from: 11,
                reason: crate::stationary::LimitReason::MarkovModes
            })
        );
        assert!(st.variance[10].is_some() && st.variance[11].is_none());
    }
}
