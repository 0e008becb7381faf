//! The fits against independent computations: the likelihood by enumerating every state
//! path, the estimates' coverage over synthetic traces drawn by `platoon_channel`'s own
//! samplers (the draws the simulator and the co-simulation use), and the maximum-likelihood
//! property (a fit is at least as likely as the truth).

use super::*;
use platoon_channel::markov::{MarkovChain, MarkovLinks};
use platoon_channel::{ChannelModel, ChannelSampler};

/// One link's outcomes over `steps`, drawn as `platoon simulate` draws them (run 0).
fn draw(model: &ChannelModel, seed: u64, steps: u64) -> Vec<bool> {
    let mut s = ChannelSampler::new(model, seed, 0, 1);
    let mut theta = [0.0];
    (0..steps)
        .map(|k| {
            s.draw(k, None, &mut theta);
            theta[0] == 1.0
        })
        .collect()
}

fn gilbert_elliott(a: f64, b: f64, loss_good: f64, loss_bad: f64) -> ChannelModel {
    ChannelModel::Markov {
        links: MarkovLinks {
            chains: vec![MarkovChain::gilbert_elliott(a, b).unwrap()],
            shared: false,
            arrival: vec![vec![1.0 - loss_good, 1.0 - loss_bad]],
        },
        gilbert_elliott: true,
    }
}

/// The lowest coverage accepted over `trials` intervals of nominal level `level`: three
/// binomial standard deviations below the level, less the worst deficit of the Wilson
/// interval's own coverage at these sample sizes (about 0.02 for n of a few hundred and
/// proportions down to 0.05: Brown, Cai and DasGupta 2001, figures 4 and 5).
fn lowest_coverage(level: f64, trials: usize) -> f64 {
    level - 0.02 - 3.0 * (level * (1.0 - level) / trials as f64).sqrt()
}

#[test]
fn the_normal_quantile_inverts_the_normal_distribution() {
    // Φ(1.959963984540054) = 0.975 and Φ(-2.326347874040841) = 0.01 (tabulated values).
    assert!((normal_quantile(0.975) - 1.959_963_984_540_054).abs() < 1e-12);
    assert!((normal_quantile(0.01) + 2.326_347_874_040_841).abs() < 1e-12);
    assert!(normal_quantile(0.5).abs() < 1e-12);
}

#[test]
fn the_wilson_interval_brackets_its_estimate_within_zero_and_one() {
    for (k, n) in [(0, 10), (10, 10), (3, 7), (999, 1000), (1, 1_000_000)] {
        let i = wilson(k, n, 0.95);
        assert!(0.0 <= i.low && i.low <= i.estimate && i.estimate <= i.high && i.high <= 1.0);
        assert!(i.high > i.low, "{k}/{n}: {i:?}");
    }
    // Wider at a higher level, narrower with more trials.
    assert!(wilson(30, 100, 0.99).low < wilson(30, 100, 0.95).low);
    assert!(
        wilson(300, 1000, 0.95).high - wilson(300, 1000, 0.95).low
            < wilson(30, 100, 0.95).high - wilson(30, 100, 0.95).low
    );
}

/// Over 200 seeds of 400 beacons at p = 0.9, the interval holds p as often as it says.
#[test]
fn the_bernoulli_interval_covers_p_as_often_as_its_level() {
    let p = 0.9;
    let model = ChannelModel::Independent { p: vec![p] };
    let trials = 200;
    let covered = (0..trials)
        .filter(|&seed| {
            let s = draw(&model, seed as u64 + 1, 400);
            let fit = bernoulli(&[&s], 0.95).unwrap();
            let c = Counts::of(&[&s]);
            assert_eq!(fit.p.estimate, c.received as f64 / c.beacons as f64);
            fit.p.contains(p)
        })
        .count();
    let coverage = covered as f64 / trials as f64;
    eprintln!("Bernoulli p = {p}: 95% Wilson interval coverage {coverage} over {trials} seeds");
    assert!(
        coverage >= lowest_coverage(0.95, trials),
        "coverage {coverage}"
    );
    assert!(coverage < 1.0, "the interval is not vacuous: {coverage}");
}

/// The two-parameter Gilbert model is Gilbert–Elliott with `loss_good = 0`, `loss_bad = 1`:
/// over 100 seeds of 3,000 beacons, its intervals hold both transition probabilities as
/// often as they say.
#[test]
fn the_gilbert_fit_recovers_known_chains() {
    let (a, b) = (0.05, 0.3);
    let model = gilbert_elliott(a, b, 0.0, 1.0);
    let trials = 100;
    let (mut cover_a, mut cover_b) = (0, 0);
    for seed in 1..=trials as u64 {
        let s = draw(&model, seed, 3_000);
        let fit = gilbert(&[&s], 0.95).unwrap();
        cover_a += fit.p_good_to_bad.contains(a) as usize;
        cover_b += fit.p_bad_to_good.contains(b) as usize;
        // The log-likelihood is the exact one of the chain with the fitted parameters, which
        // the hidden chain's forward recursion computes independently.
        let (pa, pb) = (fit.p_good_to_bad.estimate, fit.p_bad_to_good.estimate);
        let exact = hidden::log_likelihood(
            &[&s],
            &[vec![1.0 - pa, pa], vec![pb, 1.0 - pb]],
            &[0.0, 1.0],
        );
        assert!(
            (fit.log_likelihood - exact).abs() <= 1e-9 * exact.abs(),
            "{} vs {exact}",
            fit.log_likelihood
        );
    }
    for (name, covered) in [("a", cover_a), ("b", cover_b)] {
        let coverage = covered as f64 / trials as f64;
        eprintln!("Gilbert {name}: 95% Wilson interval coverage {coverage} over {trials} seeds");
        assert!(
            coverage >= lowest_coverage(0.95, trials),
            "{name}: coverage {coverage}"
        );
    }
}

/// The forward recursion's likelihood equals the sum over every state path, `Σ_paths π(s_0)
/// Π_t b_{s_t}(o_t) Π_t P_{s_t s_{t+1}}`, enumerated (2^9 and 3^7 paths).
#[test]
fn the_forward_likelihood_is_the_sum_over_every_state_path() {
    let cases: [(Vec<Vec<f64>>, Vec<f64>, Vec<bool>); 2] = [
        (
            vec![vec![0.9, 0.1], vec![0.3, 0.7]],
            vec![0.05, 0.8],
            vec![true, true, false, false, true, false, true, true, true],
        ),
        (
            vec![
                vec![0.8, 0.15, 0.05],
                vec![0.2, 0.7, 0.1],
                vec![0.1, 0.3, 0.6],
            ],
            vec![0.01, 0.4, 0.95],
            vec![false, true, true, false, false, false, true],
        ),
    ];
    for (p, e, obs) in cases {
        let k = e.len();
        let m = nalgebra::DMatrix::from_fn(k, k, |i, j| p[i][j]);
        let pi = MarkovChain::new(m).unwrap().stationary().clone();
        let t = obs.len();
        let mut total = 0.0;
        for code in 0..k.pow(t as u32) {
            let path: Vec<usize> = (0..t).map(|i| code / k.pow(i as u32) % k).collect();
            let mut w = pi[path[0]];
            for i in 0..t {
                w *= if obs[i] { 1.0 - e[path[i]] } else { e[path[i]] };
                if i + 1 < t {
                    w *= p[path[i]][path[i + 1]];
                }
            }
            total += w;
        }
        let ll = hidden::log_likelihood(&[&obs], &p, &e);
        assert!((ll - total.ln()).abs() < 1e-12, "{ll} vs {}", total.ln());
    }
}

/// EM on Gilbert–Elliott traces (20 seeds of 20,000 beacons): the fit is at least as likely as
/// the chain that drew the trace (a maximum-likelihood fit can only be more likely, up to the
/// stopping tolerance), its states are ordered good then bad, and it is near the truth.
#[test]
fn the_gilbert_elliott_fit_is_at_least_as_likely_as_the_truth() {
    let (a, b, eg, eb) = (0.02, 0.15, 0.03, 0.75);
    let model = gilbert_elliott(a, b, eg, eb);
    let truth = [vec![1.0 - a, a], vec![b, 1.0 - b]];
    let options = HiddenOptions::default();
    for seed in 1..=20 {
        let s = draw(&model, seed, 20_000);
        let fit = hidden(&[&s], &options).unwrap();
        let at_truth = hidden::log_likelihood(&[&s], &truth, &[eg, eb]);
        // Stopping tolerance: an iteration that raised ln L by less than 1e-10 |ln L| ends
        // the climb; allow one such step.
        let slack = options.tolerance * at_truth.abs();
        assert!(
            fit.log_likelihood >= at_truth - slack,
            "seed {seed}: {} < {at_truth}: {fit:?}",
            fit.log_likelihood
        );
        assert!(fit.converged, "seed {seed}: {fit:?}");
        assert!(fit.loss[0] <= fit.loss[1]);
        // Near the truth: the stationary arrival rate within a few of its standard errors
        // (bursts inflate the i.i.d. error by about (1 + ρ)/(1 - ρ) ≈ 10 here, whence 0.05).
        let rate = 1.0 - (a * eb + b * eg) / (a + b);
        assert!(
            (fit.arrival_rate() - rate).abs() < 0.05,
            "seed {seed}: {fit:?}"
        );
        assert!((fit.loss[1] - eb).abs() < 0.15, "seed {seed}: {fit:?}");
    }
}

/// BIC tells the models apart: on independent losses it keeps the one-parameter model, on
/// bursty ones the hidden chain.
#[test]
fn bic_prefers_the_model_that_drew_the_trace() {
    let bursty = gilbert_elliott(0.02, 0.15, 0.03, 0.75);
    let iid = ChannelModel::Independent { p: vec![0.8] };
    let options = HiddenOptions {
        restarts: 3,
        ..HiddenOptions::default()
    };
    let mut gilbert_over_bernoulli = 0;
    for seed in 1..=20 {
        let s = draw(&iid, seed, 5_000);
        let (b, g, h) = (
            bernoulli(&[&s], 0.95).unwrap(),
            gilbert(&[&s], 0.95).unwrap(),
            hidden(&[&s], &options).unwrap(),
        );
        // 3 more parameters cost 3 ln 5000 ≈ 25.6 in BIC; twice the log-likelihood gained by
        // them is of order 3 on independent data.
        assert!(b.bic() < h.bic(), "seed {seed}: {} vs {}", b.bic(), h.bic());
        gilbert_over_bernoulli += (g.bic() < b.bic()) as usize;
        let s = draw(&bursty, seed, 5_000);
        let (b, h) = (
            bernoulli(&[&s], 0.95).unwrap(),
            hidden(&[&s], &options).unwrap(),
        );
        assert!(h.bic() < b.bic(), "seed {seed}: {} vs {}", h.bic(), b.bic());
    }
    // One more parameter costs ln 5000 ≈ 8.5; the likelihood ratio is about χ²(1), above 8.5
    // with probability 0.0035, so 3 or more of 20 would happen with probability 1e-4.
    assert!(
        gilbert_over_bernoulli <= 2,
        "{gilbert_over_bernoulli} of 20"
    );
}

/// A pooled fit of several links is the fit of their counts together.
#[test]
fn a_pooled_fit_adds_the_links_counts() {
    let model = gilbert_elliott(0.05, 0.3, 0.0, 1.0);
    let (s1, s2) = (draw(&model, 1, 1_000), draw(&model, 2, 1_500));
    let pooled = gilbert(&[&s1, &s2], 0.95).unwrap();
    let (c1, c2) = (Counts::of(&[&s1]), Counts::of(&[&s2]));
    let c = pooled.counts;
    assert_eq!(c.beacons, c1.beacons + c2.beacons);
    for i in 0..2 {
        for j in 0..2 {
            assert_eq!(
                c.transitions[i][j],
                c1.transitions[i][j] + c2.transitions[i][j]
            );
        }
    }
    // No transition joins the end of one link to the start of another.
    assert_eq!(c.transitions.iter().flatten().sum::<u64>(), c.beacons - 2);
    let l1 = gilbert(&[&s1], 0.95).unwrap();
    assert!(pooled.log_likelihood < l1.log_likelihood);
}

#[test]
fn run_lengths_count_every_run() {
    let s = [true, true, false, true, false, false, false, true];
    let r = RunLengths::of(&[&s]);
    assert_eq!(r.receptions, vec![2, 1]);
    assert_eq!(r.losses, vec![1, 0, 1]);
    let model = gilbert_elliott(0.05, 0.3, 0.0, 1.0);
    let long = draw(&model, 3, 10_000);
    let r = RunLengths::of(&[&long, &s]);
    let weighted = |h: &[u64]| {
        h.iter()
            .enumerate()
            .map(|(i, n)| (i as u64 + 1) * n)
            .sum::<u64>()
    };
    assert_eq!(weighted(&r.losses) + weighted(&r.receptions), 10_008);
}

#[test]
fn what_cannot_be_fitted_is_said() {
    let all = vec![true; 50];
    assert_eq!(bernoulli(&[], 0.95), Err(FitError::Empty));
    let e = gilbert(&[&all], 0.95).unwrap_err();
    assert!(
        e.to_string()
            .contains("no loss is followed by another beacon"),
        "{e}"
    );
    let e = hidden(&[&all], &HiddenOptions::default()).unwrap_err();
    assert_eq!(e, FitError::OneOutcome { missing: "loss" }, "{e}");
    assert!(e.to_string().contains("the trace has no loss"), "{e}");
    let short = [true, false, true];
    let e = hidden(&[&short], &HiddenOptions::default()).unwrap_err();
    assert!(e.to_string().contains("at least 5 beacons"), "{e}");
    let e = bernoulli(&[&short], 1.5).unwrap_err();
    assert!(e.to_string().contains("confidence = 1.5"), "{e}");
    let one = HiddenOptions {
        states: 1,
        ..HiddenOptions::default()
    };
    let e = hidden(&[&all], &one).unwrap_err();
    assert!(e.to_string().contains("states = 1"), "{e}");
    let many = HiddenOptions {
        states: 17,
        ..HiddenOptions::default()
    };
    let e = hidden(&[&all], &many).unwrap_err();
    assert!(e.to_string().contains("states = 17"), "{e}");
}

/// The Gilbert–Elliott intervals (observed information, logit scale) cover each of the four
/// true parameters as often as their level, over 100 synthetic traces drawn by the
/// simulator's own sampler. The accepted coverage is the level less three binomial standard
/// deviations of a coverage over 100 trials (0.065 at 95 %): at 30,000 beacons a trace holds
/// about 500 sojourns in the bad state, where the likelihood is close to quadratic in the
/// logits, so the intervals' own deficit is small against that sampling spread.
#[test]
fn the_gilbert_elliott_intervals_cover_the_truth_as_often_as_their_level() {
    let (a, b, eg, eb) = (0.02, 0.15, 0.03, 0.75);
    let model = gilbert_elliott(a, b, eg, eb);
    let truth = [a, b, eg, eb];
    let options = HiddenOptions {
        restarts: 2,
        ..HiddenOptions::default()
    };
    let (trials, level) = (100, 0.95);
    let mut covered = [0usize; 4];
    let mut widths = [0.0f64; 4];
    for seed in 1..=trials as u64 {
        let s = draw(&model, 1000 + seed, 30_000);
        let fit = hidden(&[&s], &options).unwrap();
        let iv = hidden::intervals(&[&s], &fit, level).expect("an identified chain");
        for j in 0..4 {
            assert!(
                iv[j].low <= iv[j].estimate && iv[j].estimate <= iv[j].high,
                "{iv:?}"
            );
            covered[j] += usize::from(iv[j].contains(truth[j]));
            widths[j] += (iv[j].high - iv[j].low) / trials as f64;
        }
    }
    let floor = level - 3.0 * (level * (1.0 - level) / trials as f64).sqrt();
    for (j, name) in ["p_good_to_bad", "p_bad_to_good", "loss_good", "loss_bad"]
        .iter()
        .enumerate()
    {
        let c = covered[j] as f64 / trials as f64;
        eprintln!(
            "Gilbert–Elliott {name} = {}: 95% interval coverage {c} over {trials} seeds, mean width {:.4}",
            truth[j], widths[j]
        );
        assert!(c >= floor, "{name}: coverage {c} < {floor}");
        assert!(c < 1.0 || widths[j] < truth[j], "{name}: not vacuous");
    }
}
