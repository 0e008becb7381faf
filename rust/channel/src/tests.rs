//! The samplers against the statistics they declare.
//!
//! Outcomes of different runs are independent, so at a fixed step the `R` lanes are an
//! i.i.d. sample of `Θ(k)`. Each estimate is compared with its declared value within
//! `Z = 4.9` standard errors: a two-sided normal tail of 1e-6, so over the few hundred
//! comparisons below a false alarm has probability below 1e-3.

use super::*;

const Z: f64 = 4.9;

/// Sample means and covariance of `Θ(k)` over `runs` lanes at each of `steps` steps, pooled
/// over the steps (the marginal is the same at every step for these models).
fn check(model: &ChannelModel, runs: usize, steps: u64) {
    let d = model.declared();
    let n = model.links();
    let mut s = ChannelSampler::new(model, 11, 0, runs);
    let mut theta = vec![0.0; n * runs];
    let total = runs as f64 * steps as f64;
    let mut sum = vec![0.0; n];
    let mut prod = DMatrix::<f64>::zeros(n, n);
    for k in 0..steps {
        s.draw(k, None, &mut theta);
        for l in 0..runs {
            for i in 0..n {
                let ti = theta[i * runs + l];
                sum[i] += ti;
                for j in 0..n {
                    prod[(i, j)] += ti * theta[j * runs + l];
                }
            }
        }
    }
    let mean: Vec<f64> = sum.iter().map(|x| x / total).collect();
    for i in 0..n {
        let se = (d.mean[i] * (1.0 - d.mean[i]) / total).sqrt();
        assert!(
            (mean[i] - d.mean[i]).abs() <= Z * se + 1e-12,
            "mean of link {i}: {} vs {}",
            mean[i],
            d.mean[i]
        );
        for j in 0..n {
            let cov = prod[(i, j)] / total - mean[i] * mean[j];
            // Var of the product of two centred Bernoulli variables is at most 1/16 + ...;
            // bound it by E[(θ_i - p_i)² (θ_j - p_j)²] <= p_i(1-p_i) (max over values 1).
            let var_prod = d.mean[i] * (1.0 - d.mean[i]);
            let se = (var_prod / total).sqrt();
            assert!(
                (cov - d.p_theta.get(i, j)).abs() <= Z * se + 1e-12,
                "cov [{i}][{j}]: {cov} vs {}",
                d.p_theta.get(i, j)
            );
        }
    }
}

#[test]
fn independent_matches_its_declared_statistics() {
    check(
        &ChannelModel::Independent {
            p: vec![0.9, 0.5, 0.99, 0.3],
        },
        20_000,
        20,
    );
}

#[test]
fn common_shock_matches_its_declared_correlation() {
    let m = ChannelModel::CommonShock {
        p: vec![0.9, 0.8, 0.85],
        shock: 0.92,
    };
    check(&m, 20_000, 20);
    // The correlation is really there: Cov = p_i p_j (1/shock - 1) = 0.0626 for (0, 1).
    assert!(m.declared().p_theta.get(0, 1) > 0.06);
}

/// Gilbert–Elliott parameters as the scenario gives them.
fn gilbert_elliott(p_gb: f64, p_bg: f64, loss_good: f64, loss_bad: f64, n: usize) -> MarkovLinks {
    MarkovLinks {
        chains: vec![MarkovChain::gilbert_elliott(p_gb, p_bg).unwrap(); n],
        shared: false,
        arrival: vec![vec![1.0 - loss_good, 1.0 - loss_bad]; n],
    }
}

#[test]
fn gilbert_elliott_matches_its_marginals_and_bursts() {
    let (p_gb, p_bg, loss_good, loss_bad) = (0.02, 0.1, 0.01, 0.7);
    let m = ChannelModel::Markov {
        links: gilbert_elliott(p_gb, p_bg, loss_good, loss_bad, 2),
        gilbert_elliott: true,
    };
    // One step: draws of one run at different steps are correlated, so steps are not pooled.
    check(&m, 200_000, 1);
    // Bursts: P(θ(k+1) = 0 | θ(k) = 0) is far above the marginal loss rate.
    let runs = 50_000;
    let mut s = ChannelSampler::new(&m, 3, 0, runs);
    let (mut a, mut b) = (vec![0.0; 2 * runs], vec![0.0; 2 * runs]);
    s.draw(0, None, &mut a);
    s.draw(1, None, &mut b);
    let lost_then_lost = (0..runs).filter(|&l| a[l] == 0.0 && b[l] == 0.0).count() as f64;
    let lost = (0..runs).filter(|&l| a[l] == 0.0).count() as f64;
    let cond = lost_then_lost / lost;
    // Exact: P(bad | lost) ≈ 0.9597, then stays bad w.p. 0.9 and loses w.p. 0.7, etc.
    let pb = p_gb / (p_gb + p_bg);
    let p_lost = pb * loss_bad + (1.0 - pb) * loss_good;
    let p_bad_given_lost = pb * loss_bad / p_lost;
    let next_loss_bad = (1.0 - p_bg) * loss_bad + p_bg * loss_good;
    let next_loss_good = p_gb * loss_bad + (1.0 - p_gb) * loss_good;
    let want = p_bad_given_lost * next_loss_bad + (1.0 - p_bad_given_lost) * next_loss_good;
    let se = (want * (1.0 - want) / lost).sqrt();
    assert!((cond - want).abs() <= Z * se, "{cond} vs {want}");
    assert!(cond > 3.0 * p_lost);
}

/// One three-state chain behind three links: the links are correlated at each step (the
/// declared marginal covariance is what the sampler gives), and the state occupancy is `π`.
#[test]
fn shared_chain_matches_its_marginal_covariance() {
    let p =
        nalgebra::DMatrix::from_row_slice(3, 3, &[0.9, 0.08, 0.02, 0.1, 0.8, 0.1, 0.05, 0.15, 0.8]);
    let chain = MarkovChain::new(p.clone()).unwrap();
    let pi = chain.stationary().clone();
    assert!((pi.transpose() * &p - pi.transpose()).amax() < 1e-15);
    let links = MarkovLinks {
        chains: vec![chain],
        shared: true,
        arrival: vec![
            vec![0.99, 0.6, 0.1],
            vec![0.95, 0.5, 0.2],
            vec![1.0, 0.7, 0.0],
        ],
    };
    let cov = links.marginal_covariance();
    assert!(
        cov.get(0, 1) > 0.05,
        "the shared state correlates the links: {cov:?}"
    );
    let m = ChannelModel::Markov {
        links,
        gilbert_elliott: false,
    };
    check(&m, 200_000, 1);
}

/// The two parametrisations give the same draws: a `markov` chain written out from
/// Gilbert–Elliott parameters is the same model.
#[test]
fn gilbert_elliott_is_the_two_state_markov_chain() {
    let ge = gilbert_elliott(0.1, 0.3, 0.05, 0.6, 3);
    let general = MarkovLinks {
        chains: vec![
            MarkovChain::new(nalgebra::DMatrix::from_row_slice(
                2,
                2,
                &[0.9, 0.1, 0.3, 0.7]
            ))
            .unwrap();
            3
        ],
        shared: false,
        arrival: vec![vec![1.0 - 0.05, 1.0 - 0.6]; 3],
    };
    let draws = |links: MarkovLinks, gilbert_elliott| {
        let m = ChannelModel::Markov {
            links,
            gilbert_elliott,
        };
        let mut s = ChannelSampler::new(&m, 4, 17, 100);
        let mut theta = vec![0.0; 300];
        (0..50)
            .flat_map(|k| {
                s.draw(k, None, &mut theta);
                theta.clone()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(draws(ge, true), draws(general, false));
}

#[test]
fn invalid_chains_are_named() {
    use nalgebra::DMatrix;
    let e = |v: &[f64], n| MarkovChain::new(DMatrix::from_row_slice(n, n, v)).unwrap_err();
    assert!(matches!(
        e(&[0.5, 0.4, 0.0, 1.0], 2),
        ChainError::RowSum { row: 0, .. }
    ));
    assert!(matches!(
        e(&[1.2, -0.2, 0.5, 0.5], 2),
        ChainError::Entry { row: 0, col: 0, .. }
    ));
    assert!(matches!(
        e(&[1.0, 0.0, 0.5, 0.5], 2),
        ChainError::Reducible { from: 0, to: 1 }
    ));
    assert!(matches!(
        MarkovChain::new(DMatrix::zeros(2, 3)).unwrap_err(),
        ChainError::Shape { .. }
    ));
    // More states than a sampler can hold: refused, not a panic later.
    let big = DMatrix::from_element(256, 256, 1.0 / 256.0);
    assert!(matches!(
        MarkovChain::new(big).unwrap_err(),
        ChainError::TooManyStates { states: 256 }
    ));
}

#[test]
fn distance_model_matches_its_arrival_curve() {
    let model = Distance {
        tx_power_dbm: 20.0,
        reference_loss_db: 47.86,
        reference_distance_m: 1.0,
        path_loss_exponent: 2.75,
        nakagami_m: 1.5,
        sensitivity_dbm: -92.0,
    };
    let m = ChannelModel::Distance {
        model,
        nominal_gap: vec![50.0, 400.0, 800.0],
    };
    check(&m, 20_000, 10);
    // Arrival falls with distance.
    assert!(model.arrival(10.0) > model.arrival(300.0));
    assert!(model.arrival(300.0) > model.arrival(1500.0));
    // Gaps given per lane are used.
    let mut s = ChannelSampler::new(&m, 5, 0, 1000);
    let gaps: Vec<f64> = (0..3 * 1000)
        .map(|x| if x < 1000 { 5_000.0 } else { 10.0 })
        .collect();
    let mut th = vec![0.0; 3000];
    s.draw(0, Some(&gaps), &mut th);
    let far: f64 = th[..1000].iter().sum();
    let near: f64 = th[1000..].iter().sum();
    assert!(far < 0.1 * near, "{far} vs {near}");
}

#[test]
fn incomplete_gamma_matches_closed_forms() {
    for &x in &[0.01, 0.5, 1.0, 2.5, 7.0, 30.0] {
        assert!((gamma_q(1.0, x) - (-x).exp()).abs() < 1e-14, "Q(1,{x})");
        assert!(
            (gamma_q(2.0, x) - (-x).exp() * (1.0 + x)).abs() < 1e-14,
            "Q(2,{x})"
        );
        assert!(
            (gamma_q(3.0, x) - (-x).exp() * (1.0 + x + x * x / 2.0)).abs() < 1e-13,
            "Q(3,{x})"
        );
    }
    assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-14);
    assert!((ln_gamma(10.0) - 362_880f64.ln()).abs() < 1e-12);
}

#[test]
fn draws_do_not_depend_on_batching() {
    let m = ChannelModel::Markov {
        links: gilbert_elliott(0.1, 0.3, 0.05, 0.6, 3),
        gilbert_elliott: true,
    };
    let mut whole = ChannelSampler::new(&m, 9, 0, 64);
    let mut halves = [
        ChannelSampler::new(&m, 9, 0, 32),
        ChannelSampler::new(&m, 9, 32, 32),
    ];
    let mut a = vec![0.0; 3 * 64];
    let mut b = vec![0.0; 3 * 32];
    for k in 0..30 {
        whole.draw(k, None, &mut a);
        for (h, s) in halves.iter_mut().enumerate() {
            s.draw(k, None, &mut b);
            for i in 0..3 {
                for l in 0..32 {
                    assert_eq!(a[i * 64 + h * 32 + l], b[i * 32 + l]);
                }
            }
        }
    }
}

/// The chunked draws are the definition `θ = [bits53(key(seed, step, link), run) < p 2^53]`
/// (and `S = [bits53(shock key, run) < shock 2^53]`), to the bit, for runs inside and outside
/// whole chunks and an offset first run.
#[test]
fn draws_are_the_counter_definition() {
    use rng::bits53;
    let (seed, first, lanes) = (5, 1_000_003u64, 2 * LANE_CHUNK + 5);
    let p = vec![0.9, 0.37, 1.0];
    for model in [
        ChannelModel::Independent { p: p.clone() },
        ChannelModel::CommonShock {
            p: p.iter().map(|x| x * 0.95).collect(),
            shock: 0.95,
        },
    ] {
        let mut s = ChannelSampler::new(&model, seed, first, lanes);
        let mut theta = vec![0.0; 3 * lanes];
        for step in 0..20 {
            s.draw(step, None, &mut theta);
            for i in 0..3 {
                for l in 0..lanes {
                    let run = first + l as u64;
                    let arrive = |p: f64, stream| {
                        (bits53(
                            key(
                                seed,
                                step,
                                if stream == Stream::Shock { 0 } else { i as u64 },
                                stream,
                            ),
                            run,
                        ) as f64)
                            < threshold(p)
                    };
                    let want = match &model {
                        ChannelModel::Independent { p } => arrive(p[i], Stream::Link),
                        ChannelModel::CommonShock { p, shock } => {
                            arrive(p[i] / shock, Stream::Link) && arrive(*shock, Stream::Shock)
                        }
                        _ => unreachable!(),
                    };
                    assert_eq!(
                        theta[i * lanes + l],
                        want as u8 as f64,
                        "{} step {step} link {i} lane {l}",
                        model.name()
                    );
                }
            }
        }
    }
}
