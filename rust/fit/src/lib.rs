//! Loss traces and the channel models fitted to them.
//!
//! A trace is, per link, the outcomes of its beacons in time order: `true` received, `false`
//! lost. One link's outcomes are one sequence. A pooled fit takes several sequences (several
//! links, or several runs of one link) as independent draws of one model, each sequence
//! starting in the model's stationary distribution, as the project's chains do
//! (`platoon_channel::markov`).
//!
//! The models, each a maximum-likelihood fit with its full log-likelihood, so that they can be
//! compared by likelihood and by BIC (`k ln n - 2 ln L`, smaller is better):
//! - [`bernoulli`]: independent in time, one arrival probability `p` (the paper's Assumption
//!   2), `k = 1`;
//! - [`gilbert`]: the two-parameter Gilbert model, a two-state chain whose bad state loses
//!   every beacon and whose good state loses none, so the state is seen. Its estimates are
//!   the transition counts' ratios, `k = 2`;
//! - [`hidden`]: a `k`-state hidden chain with a loss probability per state, fitted by EM
//!   (Baum–Welch) with restarts. Two states are Gilbert–Elliott (`p_good_to_bad`,
//!   `p_bad_to_good`, `loss_good`, `loss_bad`, `k = 4`), the bad state the lossier.
//!
//! No I/O: [`trace::parse`] reads a trace's text, which the caller has read, and
//! [`channels_table`] writes a scenario's `[channels]` table as text.

pub mod hidden;
#[cfg(test)]
mod tests;
pub mod trace;

pub use hidden::{hidden, HiddenFit, HiddenOptions};

/// Why a model cannot be fitted to the data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("the trace has no beacons to fit")]
    Empty,
    /// A transition probability with no transition to estimate it from.
    #[error(
        "no {from} is followed by another beacon in the trace, so Pr({what}) cannot be \
         estimated: the trace is too short, or has no {from}, to identify a chain"
    )]
    NoTransitions {
        from: &'static str,
        what: &'static str,
    },
    /// Every beacon has the same outcome: no state can lose more than another.
    #[error(
        "the trace has no {missing}, so a hidden chain's states cannot be told apart by their \
         loss probabilities"
    )]
    OneOutcome { missing: &'static str },
    #[error(
        "{states} hidden states need at least {needed} beacons to be identified; the trace \
         has {beacons}"
    )]
    TooFewBeacons {
        states: usize,
        needed: usize,
        beacons: usize,
    },
    #[error("{field} = {value} is not allowed: {why}")]
    Option {
        field: &'static str,
        value: f64,
        why: &'static str,
    },
}

/// An estimate with its two-sided interval at the fit's confidence level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub estimate: f64,
    pub low: f64,
    pub high: f64,
}

impl Interval {
    pub fn contains(&self, x: f64) -> bool {
        self.low <= x && x <= self.high
    }
}

/// The standard normal quantile `Φ⁻¹(q)`, by bisection on `Φ(z) = 1 - Q(1/2, z²/2)/2` (the
/// regularised incomplete gamma of `platoon_channel`), to the last few bits of a double.
pub fn normal_quantile(q: f64) -> f64 {
    assert!(q > 0.0 && q < 1.0, "a quantile of (0, 1), got {q}");
    let phi = |z: f64| {
        let tail = 0.5 * platoon_channel::gamma_q(0.5, z * z / 2.0);
        if z >= 0.0 {
            1.0 - tail
        } else {
            tail
        }
    };
    let (mut lo, mut hi) = (-40.0_f64, 40.0_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if phi(mid) < q {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 4.0 * f64::EPSILON * mid.abs().max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The Wilson score interval of a binomial proportion, `successes` of `trials`, at
/// `confidence` (two-sided). Unlike the Wald interval it stays in `[0, 1]` and keeps close
/// to its nominal coverage for proportions near 0 or 1, where loss rates and transition
/// probabilities live (Brown, Cai and DasGupta, Statistical Science 16, 2001).
pub fn wilson(successes: u64, trials: u64, confidence: f64) -> Interval {
    assert!(trials > 0 && successes <= trials);
    let z = normal_quantile(0.5 + confidence / 2.0);
    let n = trials as f64;
    let p = successes as f64 / n;
    let z2n = z * z / n;
    let centre = (p + z2n / 2.0) / (1.0 + z2n);
    let half = z / (1.0 + z2n) * (p * (1.0 - p) / n + z2n / (4.0 * n)).sqrt();
    Interval {
        estimate: p,
        // At 0 or n successes one end is the estimate itself; round-off must not cross it.
        low: (centre - half).clamp(0.0, p),
        high: (centre + half).clamp(p, 1.0),
    }
}

/// `p ln p` with `0 ln 0 = 0`, for counts: `n ln(n / total)`.
fn xlogy(n: u64, total: u64) -> f64 {
    if n == 0 {
        0.0
    } else {
        n as f64 * (n as f64 / total as f64).ln()
    }
}

/// BIC, `k ln n - 2 ln L`: smaller is better.
pub fn bic(log_likelihood: f64, parameters: usize, beacons: u64) -> f64 {
    parameters as f64 * (beacons as f64).ln() - 2.0 * log_likelihood
}

/// The counts a Bernoulli or Gilbert fit needs, over every sequence.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    pub beacons: u64,
    pub received: u64,
    /// `transitions[a][b]`: a beacon with outcome `a` followed by one with outcome `b` (0 lost,
    /// 1 received), within a sequence.
    pub transitions: [[u64; 2]; 2],
    /// The first outcome of each sequence: `[lost, received]`.
    pub first: [u64; 2],
}

impl Counts {
    pub fn of(sequences: &[&[bool]]) -> Self {
        let mut c = Counts::default();
        for s in sequences {
            if let Some(&f) = s.first() {
                c.first[f as usize] += 1;
            }
            for w in s.windows(2) {
                c.transitions[w[0] as usize][w[1] as usize] += 1;
            }
            c.beacons += s.len() as u64;
            c.received += s.iter().filter(|&&x| x).count() as u64;
        }
        c
    }
}

/// Independent in time: `Pr(received) = p`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BernoulliFit {
    /// The arrival probability, with its Wilson interval.
    pub p: Interval,
    pub log_likelihood: f64,
    pub beacons: u64,
}

impl BernoulliFit {
    pub const PARAMETERS: usize = 1;
    pub fn bic(&self) -> f64 {
        bic(self.log_likelihood, Self::PARAMETERS, self.beacons)
    }
}

/// The Bernoulli fit: `p̂ = received / beacons`.
pub fn bernoulli(sequences: &[&[bool]], confidence: f64) -> Result<BernoulliFit, FitError> {
    check_confidence(confidence)?;
    let c = Counts::of(sequences);
    if c.beacons == 0 {
        return Err(FitError::Empty);
    }
    Ok(BernoulliFit {
        p: wilson(c.received, c.beacons, confidence),
        log_likelihood: xlogy(c.received, c.beacons) + xlogy(c.beacons - c.received, c.beacons),
        beacons: c.beacons,
    })
}

/// The two-parameter Gilbert model: the state is the outcome, good (received) or bad (lost).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GilbertFit {
    /// `Pr(lost | received before)`, with its Wilson interval over the transitions out of a
    /// reception.
    pub p_good_to_bad: Interval,
    /// `Pr(received | lost before)`, over the transitions out of a loss.
    pub p_bad_to_good: Interval,
    /// With every sequence's first beacon drawn from the chain's stationary distribution.
    pub log_likelihood: f64,
    pub counts: Counts,
}

impl GilbertFit {
    pub const PARAMETERS: usize = 2;
    pub fn bic(&self) -> f64 {
        bic(self.log_likelihood, Self::PARAMETERS, self.counts.beacons)
    }
    /// The stationary arrival rate `b / (a + b)`.
    pub fn arrival_rate(&self) -> f64 {
        let (a, b) = (self.p_good_to_bad.estimate, self.p_bad_to_good.estimate);
        b / (a + b)
    }
}

/// The Gilbert fit from the transition counts: `a = n(received → lost) / n(received → ·)`,
/// `b = n(lost → received) / n(lost → ·)`. These maximise the likelihood of the transitions;
/// the first beacons' stationary term (one per sequence) is left out of the maximisation and
/// kept in the log-likelihood.
pub fn gilbert(sequences: &[&[bool]], confidence: f64) -> Result<GilbertFit, FitError> {
    check_confidence(confidence)?;
    let c = Counts::of(sequences);
    if c.beacons == 0 {
        return Err(FitError::Empty);
    }
    let [[ll, lr], [rl, rr]] = c.transitions;
    if rl + rr == 0 {
        return Err(FitError::NoTransitions {
            from: "reception",
            what: "loss | reception",
        });
    }
    if ll + lr == 0 {
        return Err(FitError::NoTransitions {
            from: "loss",
            what: "reception | loss",
        });
    }
    let a = wilson(rl, rl + rr, confidence);
    let b = wilson(lr, ll + lr, confidence);
    let (pa, pb) = (a.estimate, b.estimate);
    let mut ll_total =
        xlogy(rl, rl + rr) + xlogy(rr, rl + rr) + xlogy(lr, ll + lr) + xlogy(ll, ll + lr);
    // The first beacons: stationary Pr(lost) = a / (a + b). An estimate of 0 (no transition
    // of that kind seen) makes a state absorbing; its stationary share is then 0 or 1.
    let lost = if pa + pb > 0.0 { pa / (pa + pb) } else { 0.5 };
    for (n, q) in [(c.first[0], lost), (c.first[1], 1.0 - lost)] {
        if n > 0 {
            ll_total += n as f64 * q.ln();
        }
    }
    Ok(GilbertFit {
        p_good_to_bad: a,
        p_bad_to_good: b,
        log_likelihood: ll_total,
        counts: c,
    })
}

fn check_confidence(confidence: f64) -> Result<(), FitError> {
    if confidence > 0.0 && confidence < 1.0 {
        Ok(())
    } else {
        Err(FitError::Option {
            field: "confidence",
            value: confidence,
            why: "a confidence level is in (0, 1)",
        })
    }
}

/// How often each run length occurs: `losses[r - 1]` runs of exactly `r` consecutive losses,
/// `receptions[r - 1]` of `r` receptions, over every sequence (a run ends at a change of
/// outcome or at a sequence's end).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RunLengths {
    pub losses: Vec<u64>,
    pub receptions: Vec<u64>,
}

impl RunLengths {
    pub fn of(sequences: &[&[bool]]) -> Self {
        let mut out = RunLengths::default();
        for s in sequences {
            let mut i = 0;
            while i < s.len() {
                let mut j = i + 1;
                while j < s.len() && s[j] == s[i] {
                    j += 1;
                }
                let hist = if s[i] {
                    &mut out.receptions
                } else {
                    &mut out.losses
                };
                let r = j - i;
                if hist.len() < r {
                    hist.resize(r, 0);
                }
                hist[r - 1] += 1;
                i = j;
            }
        }
        out
    }
}

/// A scenario's `[channels]` table for Gilbert–Elliott fits, one per link `1..=N` in order
/// (lists, one entry per link), or one pooled fit for every link (numbers). `None` when the
/// fits are not two-state, or the links are not `1..=N`.
pub fn channels_table(fits: &[(usize, &HiddenFit)], pooled: bool) -> Option<String> {
    if fits.is_empty() || fits.iter().any(|(_, f)| f.states() != 2) {
        return None;
    }
    if !pooled && fits.iter().enumerate().any(|(i, (l, _))| *l != i + 1) {
        return None;
    }
    let field = |get: &dyn Fn(&HiddenFit) -> f64| {
        if pooled {
            format!("{:?}", get(fits[0].1))
        } else {
            let v: Vec<String> = fits.iter().map(|(_, f)| format!("{:?}", get(f))).collect();
            format!("[{}]", v.join(", "))
        }
    };
    Some(format!(
        "[channels]\nmodel = \"gilbert-elliott\"\np_good_to_bad = {}\np_bad_to_good = {}\nloss_good = {}\nloss_bad = {}\n",
        field(&|f| f.transition[0][1]),
        field(&|f| f.transition[1][0]),
        field(&|f| f.loss[0]),
        field(&|f| f.loss[1]),
    ))
}
