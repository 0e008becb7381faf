//! The bridge's channel (ns-3, `[channels] model = "ns3"`) seen from the controller: the link
//! outcomes that every state carried (wire version 3) as a loss trace (`traces.csv`), and the
//! chain the theory predicts from, fitted on one half of the runs so that the calibrated test
//! on the other half is honest (issue 34).
//!
//! The split is by run id: the first `⌈R/2⌉` runs of the ensemble fit, the others are tested.
//! Each link gets its own Gilbert–Elliott chain, fitted by maximum likelihood
//! ([`platoon_fit::hidden`], two states). A link that received every beacon of the fit half is
//! an ideal link (the chain that never loses); one whose outcomes cannot identify two states
//! (no transition between received and lost) gets its Bernoulli fit as a one-state chain; one
//! that received none cannot be predicted (the theory needs an arrival probability above 0),
//! and is said so, by link.

use crate::RunResult;
use platoon_fit::{hidden, FitError, HiddenFit, HiddenOptions, RunLengths};

/// One beacon of a link: run, step, link `i` (from vehicle `i-1` to vehicle `i`), outcome,
/// received power [dBm] (NaN when lost) and antenna distance [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beacon {
    pub run: u64,
    pub step: u64,
    pub link: usize,
    pub received: bool,
    pub rssi_dbm: f64,
    pub distance_m: f64,
}

/// Every beacon that the runs' states carry, in run, step and link order.
pub fn beacons(results: &[RunResult]) -> Vec<Beacon> {
    each_state(results, push_beacons)
}

/// `push(out, run, step, outcomes)` for every state that carries link outcomes, in run and
/// step order.
fn each_state(
    results: &[RunResult],
    mut push: impl FnMut(&mut Vec<Beacon>, u64, u64, &platoon_wire::LinkOutcomes),
) -> Vec<Beacon> {
    let mut out = Vec::new();
    for r in results {
        for st in &r.states {
            if let Some(l) = &st.link {
                push(&mut out, r.run, st.seq, l);
            }
        }
    }
    out
}

/// The beacons of one state's link outcomes (link `i` into vehicle `i`; the leader has none).
pub fn push_beacons(out: &mut Vec<Beacon>, run: u64, step: u64, l: &platoon_wire::LinkOutcomes) {
    for i in 1..l.received.len() {
        out.push(Beacon {
            run,
            step,
            link: i,
            received: l.received[i] != 0,
            rssi_dbm: l.rssi_dbm[i],
            distance_m: l.distance_m[i],
        });
    }
}

/// Every beacon that the runs' states carry over a look-ahead topology ([`push_link_beacons`];
/// `counts[i]`, follower `i + 1`'s number of links), in run, step and link order.
pub fn link_beacons(results: &[RunResult], counts: &[usize]) -> Vec<Beacon> {
    each_state(results, |out, run, step, l| {
        push_link_beacons(out, run, step, l, counts)
    })
}

/// The beacons of one state's link outcomes over a look-ahead topology: follower `i`'s
/// `received[i]` is a mask, bit `b` its `b`-th link (`counts[i − 1]` of them), and the links
/// are numbered from 1 in the platoon's order (follower by follower, each one's in the order
/// of its `uses`), as the scenario's per-link channel lists are. The wire carries the received
/// power and antenna distance of each follower's first link only: the others' are NaN.
pub fn push_link_beacons(
    out: &mut Vec<Beacon>,
    run: u64,
    step: u64,
    l: &platoon_wire::LinkOutcomes,
    counts: &[usize],
) {
    let mut link = 0;
    for (i, &c) in counts.iter().enumerate() {
        let mask = l.received.get(i + 1).copied().unwrap_or(0);
        for b in 0..c {
            link += 1;
            let first = b == 0;
            out.push(Beacon {
                run,
                step,
                link,
                received: (mask >> b) & 1 != 0,
                rssi_dbm: if first { l.rssi_dbm[i + 1] } else { f64::NAN },
                distance_m: if first { l.distance_m[i + 1] } else { f64::NAN },
            });
        }
    }
}

/// `traces.csv`: one row per beacon, in the format `platoon fit` reads (`run`, `step`, `link`,
/// `received`; the other columns are for readers). Empty values are NaN.
pub fn traces_csv(beacons: &[Beacon]) -> String {
    let num = |x: f64| {
        if x.is_finite() {
            format!("{x}")
        } else {
            String::new()
        }
    };
    let mut s = String::from("run,step,link,received,rssi_dbm,distance_m\n");
    for b in beacons {
        s.push_str(&format!(
            "{},{},{},{},{},{}\n",
            b.run,
            b.step,
            b.link,
            u8::from(b.received),
            num(b.rssi_dbm),
            num(b.distance_m)
        ));
    }
    s
}

/// How one link was fitted.
#[derive(Debug, Clone)]
pub struct LinkFit {
    pub link: usize,
    /// Beacons and receptions in the fit half.
    pub beacons: u64,
    pub received: u64,
    /// The chain predicted from (two states; one state repeated for a Bernoulli link).
    pub chain: HiddenFit,
    /// How: `gilbert-elliott`, `bernoulli` (no transition to identify two states), `ideal`,
    /// or `never` (no beacon received in the fit runs: no chain, see [`ChannelFit::never`]).
    pub how: &'static str,
    /// 95 % intervals of a Gilbert–Elliott fit's `p_good_to_bad`, `p_bad_to_good`,
    /// `loss_good`, `loss_bad` ([`platoon_fit::hidden::intervals`]); `None` where a parameter
    /// sits on the boundary or the fit runs do not identify them.
    pub intervals: Option<[platoon_fit::Interval; 4]>,
    /// The observed mean loss and reception run lengths [beacons], over all runs.
    pub mean_loss_run: f64,
    pub mean_reception_run: f64,
}

/// The fitted channel of an ns-3 ensemble.
#[derive(Debug, Clone)]
pub struct ChannelFit {
    pub fit_runs: Vec<u64>,
    pub test_runs: Vec<u64>,
    /// The links that received no beacon in the fit runs: out of radio range. The theory has
    /// no chain for a link that never delivers (its arrival probability must be above 0), so
    /// with any, `table` is empty and there is no prediction; the report says why
    /// ([`ChannelFit::never_sentence`]).
    pub never: Vec<usize>,
    pub links: Vec<LinkFit>,
    /// The scenario's `[channels]` table of the fitted chains.
    pub table: String,
    /// Over a look-ahead topology, each link's `(receiver, sender)` (link `ℓ` at `ℓ − 1`), so
    /// that what is said of a link names its vehicles; `None`: link `i` is vehicle `i`'s
    /// from vehicle `i − 1`, the paper's.
    pub ends: Option<Vec<(usize, usize)>>,
    /// The correlation of adjacent links' losses at the same step, over every run: the
    /// largest in magnitude and the mean (the theory's per-link chains are independent).
    pub max_adjacent_correlation: f64,
    pub mean_adjacent_correlation: f64,
    /// Per pair of adjacent links `(i, i+1)`, `i = 1..N-1`, that correlation (NaN where a link
    /// never or always loses).
    pub adjacent_correlation: Vec<f64>,
    /// Loss-run lengths in the test runs, every link pooled: `observed_loss_runs[r-1]` runs of
    /// exactly `r` losses.
    pub observed_loss_runs: Vec<u64>,
    /// The same distribution under the fitted chains (their mixture over the links, each
    /// weighted by the rate at which it starts loss runs), `Pr(length = r)` for `r` up to the
    /// longest observed run or 20, whichever is longer.
    pub model_loss_runs: Vec<f64>,
    /// Loss against the antenna distance, every run: bins of equal width between the shortest
    /// and the longest distance.
    pub loss_by_distance: Vec<Bin>,
    /// Loss against time, every run: the steps in four quarters.
    pub loss_by_step: Vec<Bin>,
}

/// Beacons and losses in `[lo, hi)` of a quantity (the last bin includes `hi`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bin {
    pub lo: f64,
    pub hi: f64,
    pub beacons: u64,
    pub lost: u64,
}

impl Bin {
    pub fn loss_rate(&self) -> f64 {
        self.lost as f64 / self.beacons as f64
    }
}

/// At most `bins` bins of equal width, and at least `min_width` wide, over the range of
/// `value` among `all` (empty bins dropped).
fn binned(all: &[Beacon], bins: usize, min_width: f64, value: impl Fn(&Beacon) -> f64) -> Vec<Bin> {
    let (lo, hi) = all
        .iter()
        .map(&value)
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let width = ((hi - lo) / bins as f64).max(min_width);
    let bins = (((hi - lo) / width).ceil() as usize).clamp(1, bins);
    let mut out: Vec<Bin> = (0..bins)
        .map(|j| Bin {
            lo: lo + j as f64 * width,
            hi: if j + 1 == bins {
                hi
            } else {
                lo + (j + 1) as f64 * width
            },
            beacons: 0,
            lost: 0,
        })
        .collect();
    for b in all {
        let v = value(b);
        if !v.is_finite() {
            continue;
        }
        let j = (((v - lo) / width) as usize).min(bins - 1);
        out[j].beacons += 1;
        out[j].lost += u64::from(!b.received);
    }
    out.retain(|b| b.beacons > 0);
    out
}

/// The loss-run length distribution of a stationary hidden chain: `Pr(length = r)`,
/// `r = 1..=r_max`, of a run of losses (a loss after a reception, until the next reception).
/// With `T` the transition matrix, `L = diag(loss)`, `R = I - L` and `π` stationary, runs of
/// exactly `r` losses start at a step with rate `π R (T L)^r T R 1`; their sum over `r` is
/// the rate of runs, `π R T L 1`. Returns the distribution and that rate.
pub fn loss_run_pmf(chain: &HiddenFit, r_max: usize) -> (Vec<f64>, f64) {
    let s = chain.loss.len();
    let pi = chain.stationary();
    let t = &chain.transition;
    let end: Vec<f64> = (0..s)
        .map(|i| (0..s).map(|j| t[i][j] * (1.0 - chain.loss[j])).sum())
        .collect();
    let mut v: Vec<f64> = (0..s).map(|i| pi[i] * (1.0 - chain.loss[i])).collect();
    let mut pmf = Vec::with_capacity(r_max);
    for _ in 0..r_max {
        v = (0..s)
            .map(|j| (0..s).map(|i| v[i] * t[i][j]).sum::<f64>() * chain.loss[j])
            .collect();
        pmf.push(v.iter().zip(&end).map(|(a, b)| a * b).sum::<f64>());
    }
    let rate: f64 = (0..s)
        .map(|i| {
            pi[i] * (1.0 - chain.loss[i]) * (0..s).map(|j| t[i][j] * chain.loss[j]).sum::<f64>()
        })
        .sum();
    if rate > 0.0 {
        pmf.iter_mut().for_each(|p| *p /= rate);
    }
    (pmf, rate)
}

impl ChannelFit {
    /// What `platoon cosim` says of the fit on stderr: which runs fitted and which are tested,
    /// and the adjacent links' loss correlation (the per-link figures are in the report).
    pub fn summary(&self) -> [String; 2] {
        let range = |r: &[u64]| match (r.first(), r.last()) {
            (Some(a), Some(b)) => format!("{a}..={b}"),
            _ => "none".into(),
        };
        [
            format!(
                "The prediction is from a chain fitted per link to the losses of runs {} (fit.toml, traces.csv); the runs compared with it are the other ones, {}.",
                range(&self.fit_runs),
                range(&self.test_runs)
            ),
            format!(
                "Adjacent links' losses at the same step are correlated by {:.3} on average (largest {:.3}); the fitted chains are independent of each other.",
                self.mean_adjacent_correlation, self.max_adjacent_correlation
            ),
        ]
    }

    /// Link `link`'s `(receiver, sender)`.
    pub fn ends_of(&self, link: usize) -> (usize, usize) {
        match &self.ends {
            Some(e) => e[link - 1],
            None => (link, link - 1),
        }
    }

    /// Why there is no prediction when links never delivered (`None` when every link did).
    pub fn never_sentence(&self) -> Option<String> {
        let what: Vec<String> = self
            .links
            .iter()
            .filter(|l| l.how == "never")
            .map(|l| {
                let (to, from) = self.ends_of(l.link);
                format!(
                    "link {} (vehicle {to} from vehicle {from}) received none of its {} beacons in the fit runs",
                    l.link, l.beacons
                )
            })
            .collect();
        (!what.is_empty()).then(|| {
            format!(
                "{}: out of radio range. The theory has no chain for a link that never delivers (its arrival probability must be above 0), so there is no prediction and no verdict",
                what.join("; ")
            )
        })
    }
}

/// Why no chain can be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChannelFitError {
    #[error("an ns-3 ensemble needs at least 4 completed runs: one half fits the chain, the other (at least 2 runs for a variance) is tested against it; got {0}")]
    TooFewRuns(usize),
    #[error("an ensemble tested against a calibration needs at least 2 completed runs for a variance; got {0}")]
    TooFewTested(usize),
    #[error("link {link}: {why}")]
    Fit { link: usize, why: String },
}

/// The chains of the `links` links fitted on the first half of the runs of `all` (by run id).
pub fn fit(all: &[Beacon], links: usize) -> Result<ChannelFit, ChannelFitError> {
    fit_with(all, links, None)
}

/// A link's chain given, not fitted: its transition matrix and its loss probability per state.
pub type GivenChain = (Vec<Vec<f64>>, Vec<f64>);

/// [`fit`] with the chains given by a calibration (`channels.calibration`: an earlier
/// ensemble's fit): no run is fitted, and every run of `all` is tested against them; the
/// report's figures of the channel are those of all the runs.
pub fn fit_calibrated(
    all: &[Beacon],
    links: usize,
    chains: &[GivenChain],
) -> Result<ChannelFit, ChannelFitError> {
    fit_with(all, links, Some(chains))
}

fn fit_with(
    all: &[Beacon],
    links: usize,
    calibration: Option<&[GivenChain]>,
) -> Result<ChannelFit, ChannelFitError> {
    let mut runs: Vec<u64> = all.iter().map(|b| b.run).collect();
    runs.sort_unstable();
    runs.dedup();
    let (fit_runs, test_runs) = match calibration {
        Some(_) if runs.len() < 2 => return Err(ChannelFitError::TooFewTested(runs.len())),
        Some(_) => (Vec::new(), runs.clone()),
        None if runs.len() < 4 => return Err(ChannelFitError::TooFewRuns(runs.len())),
        None => {
            let half = runs.len().div_ceil(2);
            (runs[..half].to_vec(), runs[half..].to_vec())
        }
    };
    // seqs[link][run index] = outcomes in step order (true: received).
    let mut by_run: std::collections::BTreeMap<u64, Vec<Vec<bool>>> = Default::default();
    for b in all {
        by_run
            .entry(b.run)
            .or_insert_with(|| vec![Vec::new(); links + 1])[b.link]
            .push(b.received);
    }
    let mut fitted = Vec::with_capacity(links);
    for link in 1..=links {
        // The runs the chain is fitted to, or with a calibration the tested ones, which the
        // counts are then of.
        let counted = match calibration {
            Some(_) => &test_runs,
            None => &fit_runs,
        };
        let seqs: Vec<&[bool]> = counted
            .iter()
            .filter_map(|r| by_run.get(r).map(|v| v[link].as_slice()))
            .collect();
        let every: Vec<&[bool]> = by_run.values().map(|v| v[link].as_slice()).collect();
        let beacons: u64 = seqs.iter().map(|s| s.len() as u64).sum();
        let received: u64 = seqs
            .iter()
            .map(|s| s.iter().filter(|x| **x).count() as u64)
            .sum();
        let chain = |loss_good: f64, loss_bad: f64| HiddenFit {
            transition: vec![vec![0.5, 0.5], vec![0.5, 0.5]],
            loss: vec![loss_good, loss_bad],
            log_likelihood: f64::NAN,
            beacons,
            iterations: 0,
            converged: true,
        };
        let (chain, how) = if let Some(given) = calibration {
            let (transition, loss) = given[link - 1].clone();
            (
                HiddenFit {
                    transition,
                    loss,
                    ..chain(0.0, 0.0)
                },
                "calibration",
            )
        } else if received == 0 {
            (chain(1.0, 1.0), "never")
        } else if received == beacons {
            (chain(0.0, 0.0), "ideal")
        } else {
            match hidden(
                &seqs,
                &HiddenOptions {
                    states: 2,
                    ..HiddenOptions::default()
                },
            ) {
                Ok(h) => (h, "gilbert-elliott"),
                Err(FitError::NoTransitions { .. } | FitError::TooFewBeacons { .. }) => {
                    let q = 1.0 - received as f64 / beacons as f64;
                    (chain(q, q), "bernoulli")
                }
                Err(e) => {
                    return Err(ChannelFitError::Fit {
                        link,
                        why: e.to_string(),
                    })
                }
            }
        };
        let rl = RunLengths::of(&every);
        let mean = |h: &[u64]| {
            let (n, s) = h.iter().enumerate().fold((0u64, 0u64), |(n, s), (r, c)| {
                (n + c, s + c * (r as u64 + 1))
            });
            if n == 0 {
                f64::NAN
            } else {
                s as f64 / n as f64
            }
        };
        let intervals = (how == "gilbert-elliott")
            .then(|| platoon_fit::hidden::intervals(&seqs, &chain, 0.95))
            .flatten();
        fitted.push(LinkFit {
            link,
            beacons,
            received,
            chain,
            how,
            intervals,
            mean_loss_run: mean(&rl.losses),
            mean_reception_run: mean(&rl.receptions),
        });
    }
    let never: Vec<usize> = fitted
        .iter()
        .filter(|l| l.how == "never")
        .map(|l| l.link)
        .collect();
    let pairs: Vec<(usize, &HiddenFit)> = fitted.iter().map(|l| (l.link, &l.chain)).collect();
    let table = match never.is_empty() && calibration.is_none() {
        true => platoon_fit::channels_table(&pairs, false).expect("two-state fits for links 1..=N"),
        false => String::new(),
    };
    let (per_pair, mean_c, max_c) = adjacent_correlation(&by_run, links);
    // Held-out runs: the observed bursts the fitted chains are compared with (a link that never
    // delivers has one burst as long as the run, and no chain to compare it with).
    let tested: Vec<&[bool]> = test_runs
        .iter()
        .filter_map(|r| by_run.get(r))
        .flat_map(|v| {
            v.iter()
                .enumerate()
                .skip(1)
                .filter(|(i, _)| !never.contains(i))
                .map(|(_, s)| s.as_slice())
        })
        .collect();
    let observed = RunLengths::of(&tested).losses;
    let r_max = observed.len().max(20);
    let mut model = vec![0.0; r_max];
    let mut total = 0.0;
    for l in fitted.iter().filter(|l| l.how != "never") {
        let (pmf, rate) = loss_run_pmf(&l.chain, r_max);
        for (m, p) in model.iter_mut().zip(&pmf) {
            *m += rate * p;
        }
        total += rate;
    }
    if total > 0.0 {
        model.iter_mut().for_each(|m| *m /= total);
    }
    Ok(ChannelFit {
        fit_runs,
        test_runs,
        never,
        links: fitted,
        table,
        ends: None,
        max_adjacent_correlation: max_c,
        mean_adjacent_correlation: mean_c,
        adjacent_correlation: per_pair,
        observed_loss_runs: observed,
        model_loss_runs: model,
        // Distances within a metre are one distance for the radio.
        loss_by_distance: binned(all, 12, 1.0, |b| b.distance_m),
        loss_by_step: binned(all, 4, 1.0, |b| b.step as f64),
    })
}

/// The Pearson correlation of the loss indicators of links `i` and `i+1` at the same step over
/// every run, per pair: `(mean, largest in magnitude)`; NaN pairs (a link that never or always
/// loses) are left out.
fn adjacent_correlation(
    by_run: &std::collections::BTreeMap<u64, Vec<Vec<bool>>>,
    links: usize,
) -> (Vec<f64>, f64, f64) {
    let mut cs = Vec::new();
    let mut per_pair = Vec::new();
    for i in 1..links {
        let (mut n, mut sa, mut sb, mut sab) = (0f64, 0f64, 0f64, 0f64);
        for v in by_run.values() {
            for (a, b) in v[i].iter().zip(&v[i + 1]) {
                let (a, b) = (f64::from(u8::from(!a)), f64::from(u8::from(!b)));
                n += 1.0;
                sa += a;
                sb += b;
                sab += a * b;
            }
        }
        let (ma, mb) = (sa / n, sb / n);
        let cov = sab / n - ma * mb;
        let c = cov / ((ma * (1.0 - ma)) * (mb * (1.0 - mb))).sqrt();
        per_pair.push(c);
        if c.is_finite() {
            cs.push(c);
        }
    }
    if cs.is_empty() {
        return (per_pair, f64::NAN, f64::NAN);
    }
    let mean = cs.iter().sum::<f64>() / cs.len() as f64;
    let max = cs
        .iter()
        .copied()
        .fold(0.0f64, |m, c| if c.abs() > m.abs() { c } else { m });
    (per_pair, mean, max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The loss-run distribution of a Gilbert–Elliott chain against the run lengths of a long
    /// path drawn from it (counted, independent of the formula), and the Bernoulli case in
    /// closed form: `Pr(length = r) = q^(r-1) (1 - q)` at a run rate `(1 - q) q`.
    #[test]
    fn loss_run_distribution_matches_counted_runs() {
        let chain = HiddenFit {
            transition: vec![vec![0.95, 0.05], vec![0.3, 0.7]],
            loss: vec![0.05, 0.8],
            log_likelihood: f64::NAN,
            beacons: 0,
            iterations: 0,
            converged: true,
        };
        let (pmf, _) = loss_run_pmf(&chain, 10);
        let mut x: u64 = 12345;
        let mut u = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut state, mut path) = (0usize, Vec::with_capacity(2_000_000));
        for _ in 0..2_000_000 {
            path.push(u() >= chain.loss[state]);
            let up = u();
            state = if state == 0 {
                usize::from(up < chain.transition[0][1])
            } else {
                usize::from(up >= chain.transition[1][0])
            };
        }
        let counted = RunLengths::of(&[&path[..]]).losses;
        let n: u64 = counted.iter().sum();
        for r in 0..5 {
            let f = counted[r] as f64 / n as f64;
            // The binomial standard error of a frequency over n runs; 5 of them.
            let se = (pmf[r] * (1.0 - pmf[r]) / n as f64).sqrt();
            assert!(
                (f - pmf[r]).abs() < 5.0 * se,
                "r = {}: counted {f}, formula {}",
                r + 1,
                pmf[r]
            );
        }
        let q = 0.3;
        let bern = HiddenFit {
            loss: vec![q, q],
            ..chain
        };
        let (pmf, rate) = loss_run_pmf(&bern, 6);
        assert!((rate - (1.0 - q) * q).abs() < 1e-15);
        for (r, p) in pmf.iter().enumerate() {
            let want = q.powi(r as i32) * (1.0 - q);
            assert!(
                (p - want).abs() < 1e-14,
                "r = {}: {p} against {want}",
                r + 1
            );
        }
    }
}
