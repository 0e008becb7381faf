//! Lossy V2V channel models. Each model both *samples* the outcomes `θ_i(k) ∈ {0, 1}` of the
//! links (seeded, reproducible: [`rng`]) and *declares* the statistics the theory needs: the
//! means `p_i`, the covariance `P_Θ`, and which of the paper's assumptions it breaks.
//!
//! * [`ChannelModel::Independent`], [`ChannelModel::CommonShock`]: exact, i.i.d. in time
//!   (Assumption 2 holds).
//! * [`ChannelModel::Markov`]: bursty losses driven by finite-state Markov chains, one per link
//!   or one shared ([`markov`]); Gilbert–Elliott is the two-state case. Correlated in time, so
//!   Assumption 2 fails; the analysis treats the platoon as a Markov jump linear system
//!   (`platoon_mss::markov`), exactly.
//! * [`ChannelModel::Distance`]: arrival probability from the inter-vehicle distance
//!   (Nakagami-m fading over log-distance path loss). The outcome depends on the state, so
//!   the theory is run at the nominal gaps.

pub mod covariance;
pub mod markov;
pub mod rng;

pub use covariance::Covariance;
pub use markov::{ChainError, MarkovChain, MarkovLinks};

use nalgebra::DMatrix;
use rng::{key, threshold, uniform, Stream};

/// Nakagami-m fading over log-distance path loss: the received power is Gamma distributed
/// with shape `m` around the mean `P_t - PL(d)`, `PL(d) = PL(d_0) + 10 n log10(d / d_0)`; a
/// packet arrives when the received power reaches the sensitivity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Distance {
    pub tx_power_dbm: f64,
    pub reference_loss_db: f64,
    pub reference_distance_m: f64,
    pub path_loss_exponent: f64,
    pub nakagami_m: f64,
    pub sensitivity_dbm: f64,
}

impl Distance {
    /// `P(arrival | d) = Q(m, m · P_sens / Ω(d))`, the regularised upper incomplete gamma
    /// function, with `Ω(d)` the mean received power in mW.
    pub fn arrival(&self, distance_m: f64) -> f64 {
        let d = distance_m.max(self.reference_distance_m);
        let pl = self.reference_loss_db
            + 10.0 * self.path_loss_exponent * (d / self.reference_distance_m).log10();
        let omega = 10f64.powf((self.tx_power_dbm - pl) / 10.0);
        let sens = 10f64.powf(self.sensitivity_dbm / 10.0);
        gamma_q(self.nakagami_m, self.nakagami_m * sens / omega)
    }
}

/// Regularised upper incomplete gamma `Q(a, x)`, by series for `x < a + 1` and by Lentz's
/// continued fraction otherwise (Numerical Recipes, §6.2), to ~1e-15.
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let ln_pre = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        let (mut sum, mut term, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-17 {
                break;
            }
        }
        (1.0 - sum * ln_pre.exp()).clamp(0.0, 1.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (ln_pre.exp() * h).clamp(0.0, 1.0)
    }
}

/// `ln Γ(a)` by the Lanczos approximation (g = 7, 9 terms), accurate to ~1e-15.
pub fn ln_gamma(a: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if a < 0.5 {
        return (std::f64::consts::PI / (std::f64::consts::PI * a).sin()).ln() - ln_gamma(1.0 - a);
    }
    let a = a - 1.0;
    let mut x = G[0];
    for (i, g) in G.iter().enumerate().skip(1) {
        x += g / (a + i as f64);
    }
    let t = a + 7.5;
    0.5 * (2.0 * std::f64::consts::PI).ln() + (a + 0.5) * t.ln() - t + x.ln()
}

/// A channel model for the `N` links of a platoon (link `i` carries vehicle `i-1`'s position
/// to vehicle `i`).
#[derive(Debug, Clone, PartialEq)]
pub enum ChannelModel {
    Independent {
        p: Vec<f64>,
    },
    CommonShock {
        p: Vec<f64>,
        shock: f64,
    },
    /// Bursty losses: Markov chains behind the links. `gilbert_elliott` only names the
    /// scenario's parametrisation (two states, good and bad); the model is the same.
    Markov {
        links: MarkovLinks,
        gilbert_elliott: bool,
    },
    Distance {
        model: Distance,
        nominal_gap: Vec<f64>,
    },
    /// A covariance without a sampler (analysis only).
    Covariance {
        p: Vec<f64>,
        p_theta: DMatrix<f64>,
    },
}

/// What a model tells the theory.
#[derive(Debug, Clone, PartialEq)]
pub struct Declared {
    pub mean: Vec<f64>,
    pub p_theta: Covariance,
    /// Plain sentences: each assumption of the paper the model breaks, and what the theory
    /// does instead. Empty when none.
    pub broken_assumptions: Vec<String>,
}

impl ChannelModel {
    pub fn links(&self) -> usize {
        match self {
            ChannelModel::Independent { p }
            | ChannelModel::CommonShock { p, .. }
            | ChannelModel::Covariance { p, .. } => p.len(),
            ChannelModel::Markov { links, .. } => links.links(),
            ChannelModel::Distance { nominal_gap, .. } => nominal_gap.len(),
        }
    }

    /// The name used in scenario files.
    pub fn name(&self) -> &'static str {
        match self {
            ChannelModel::Independent { .. } => "independent",
            ChannelModel::CommonShock { .. } => "common-shock",
            ChannelModel::Markov {
                gilbert_elliott: true,
                ..
            } => "gilbert-elliott",
            ChannelModel::Markov { .. } => "markov",
            ChannelModel::Distance { .. } => "distance",
            ChannelModel::Covariance { .. } => "covariance",
        }
    }

    /// Whether outcomes can be sampled.
    pub fn can_sample(&self) -> bool {
        !matches!(self, ChannelModel::Covariance { .. })
    }

    /// The means, `P_Θ` and broken assumptions.
    pub fn declared(&self) -> Declared {
        let diag = |p: &[f64]| Covariance::Diagonal(p.iter().map(|x| x * (1.0 - x)).collect());
        match self {
            ChannelModel::Independent { p } => Declared {
                mean: p.clone(),
                p_theta: diag(p),
                broken_assumptions: vec![],
            },
            ChannelModel::CommonShock { p, shock } => Declared {
                mean: p.clone(),
                p_theta: Covariance::CommonShock {
                    diag: p.iter().map(|x| x * (1.0 - x)).collect(),
                    p: p.clone(),
                    scale: 1.0 / shock - 1.0,
                },
                broken_assumptions: vec![],
            },
            ChannelModel::Covariance { p, p_theta } => Declared {
                mean: p.clone(),
                p_theta: Covariance::Dense(p_theta.clone()),
                broken_assumptions: vec![],
            },
            // Exact: the analysis runs on the chains themselves, not on these marginals.
            ChannelModel::Markov { links, .. } => Declared {
                mean: (0..links.links()).map(|i| links.marginal(i)).collect(),
                p_theta: links.marginal_covariance(),
                broken_assumptions: vec![],
            },
            ChannelModel::Distance { model, nominal_gap } => {
                let p: Vec<f64> = nominal_gap.iter().map(|d| model.arrival(*d)).collect();
                Declared {
                    p_theta: diag(&p),
                    mean: p,
                    broken_assumptions: vec![
                        "Assumption 2 (losses independent of the state): arrival depends on the actual gap to the \
                         predecessor; the prediction uses p_i at the nominal gaps"
                            .to_string(),
                    ],
                }
            }
        }
    }
}

/// Draws `θ_i(k)` for a batch of consecutive runs `first_run .. first_run + lanes`.
#[derive(Debug, Clone)]
pub struct ChannelSampler {
    model: ChannelModel,
    seed: u64,
    first_run: u64,
    lanes: usize,
    /// Markov chain states, `[chain * lanes + lane]`, at step `at_step[chain]`.
    state: Vec<u8>,
    at_step: Vec<u64>,
}

/// The link index in the keys of a shared chain's draws (no real link has it).
const SHARED_CHAIN: u64 = u64::MAX;

impl ChannelSampler {
    /// # Panics
    /// For a model without a sampler ([`ChannelModel::can_sample`]).
    pub fn new(model: &ChannelModel, seed: u64, first_run: u64, lanes: usize) -> Self {
        assert!(model.can_sample(), "this channel model has no sampler");
        let (mut state, mut at_step) = (Vec::new(), Vec::new());
        if let ChannelModel::Markov { links, .. } = model {
            // Start in the stationary distribution, so the marginals hold from step 0.
            state = Vec::with_capacity(links.chains.len() * lanes);
            for (c, chain) in links.chains.iter().enumerate() {
                assert!(
                    chain.states() <= u8::MAX as usize,
                    "at most 255 chain states"
                );
                let k = key(seed, 0, chain_key(links, c), Stream::Initial);
                for l in 0..lanes {
                    state.push(chain.initial(uniform(k, first_run + l as u64)) as u8);
                }
            }
            at_step = vec![0; links.chains.len()];
        }
        Self {
            model: model.clone(),
            seed,
            first_run,
            lanes,
            state,
            at_step,
        }
    }

    pub fn links(&self) -> usize {
        self.model.links()
    }

    /// Outcomes at `step` into `theta[link * lanes + lane]` (1.0 arrived, 0.0 lost). The
    /// distance model reads the current gaps `gaps[link * lanes + lane]` [m]; the other
    /// models ignore them. Steps must be drawn in order for Markov chains.
    pub fn draw(&mut self, step: u64, gaps: Option<&[f64]>, theta: &mut [f64]) {
        let lanes = self.lanes;
        for i in 0..self.links() {
            let ls = self.link_step(step, i);
            let r = i * lanes..(i + 1) * lanes;
            let (theta, gaps) = (&mut theta[r.clone()], gaps.map(|g| &g[r]));
            let mut off = 0;
            while off + LANE_CHUNK <= lanes {
                let g = match gaps {
                    Some(g) => g[off..off + LANE_CHUNK].try_into().unwrap(),
                    None => [ls.nominal_gap; LANE_CHUNK],
                };
                theta[off..off + LANE_CHUNK].copy_from_slice(&self.draw_at(&ls, off, &g));
                off += LANE_CHUNK;
            }
            for l in off..lanes {
                let g = gaps.map_or(ls.nominal_gap, |g| g[l]);
                theta[l] = self.draw_at::<1>(&ls, l, &[g])[0];
            }
        }
    }

    /// What every run shares in the draw of `link` at `step`: the keys and thresholds.
    /// `draw_at` with it, for every lane in turn. For Markov chains, steps in order: this
    /// moves the link's chain (a shared chain: at link 0) to `step`.
    #[inline]
    pub fn link_step(&mut self, step: u64, link: usize) -> LinkStep {
        let link_key = key(self.seed, step, link as u64, Stream::Link);
        if let ChannelModel::Markov { links, .. } = &self.model {
            let shared = links.shared;
            if !shared {
                self.advance(link, step);
            } else if link == 0 {
                self.advance(0, step);
            }
        }
        let (mut t, mut second, mut t_second, mut nominal_gap) = (0, 0, 0, 0.0);
        match &self.model {
            ChannelModel::Independent { p } => t = int_threshold(p[link]),
            ChannelModel::CommonShock { p, shock } => {
                // θ_i = S b_i: S shared by the links of a run, b_i ~ Bernoulli(p_i / shock).
                t = int_threshold(p[link] / shock);
                second = key(self.seed, step, 0, Stream::Shock);
                t_second = int_threshold(*shock);
            }
            ChannelModel::Markov { links, .. } => {
                second = if links.shared { 0 } else { link as u64 };
            }
            ChannelModel::Distance { nominal_gap: g, .. } => nominal_gap = g[link],
            ChannelModel::Covariance { .. } => unreachable!("checked in new"),
        }
        LinkStep {
            link,
            link_key,
            t,
            second,
            t_second,
            nominal_gap,
        }
    }

    /// Moves chain `c` of every lane from its step to `step` (one transition per step; the
    /// transition out of step `k` is drawn with the key of `k`).
    fn advance(&mut self, c: usize, step: u64) {
        let ChannelModel::Markov { links, .. } = &self.model else {
            return;
        };
        let chain = &links.chains[c];
        let lanes = self.lanes;
        while self.at_step[c] < step {
            let k = key(
                self.seed,
                self.at_step[c],
                chain_key(links, c),
                Stream::Transition,
            );
            let states = &mut self.state[c * lanes..(c + 1) * lanes];
            for (l, s) in states.iter_mut().enumerate() {
                *s = chain.next(*s as usize, uniform(k, self.first_run + l as u64)) as u8;
            }
            self.at_step[c] += 1;
        }
    }

    /// `θ` of the link of `ls` for the `M` runs `first_run + off ..`, given their gaps to the
    /// predecessor [m] (read by the distance model only).
    #[inline(always)]
    pub fn draw_at<const M: usize>(
        &mut self,
        ls: &LinkStep,
        off: usize,
        gaps: &[f64; M],
    ) -> [f64; M] {
        let run = self.first_run + off as u64;
        let bits = lane_bits::<M>(ls.link_key, run);
        let mut theta = [0.0; M];
        match &self.model {
            ChannelModel::Independent { .. } => {
                for k in 0..M {
                    theta[k] = (bits[k] < ls.t) as u8 as f64;
                }
            }
            ChannelModel::CommonShock { .. } => {
                let shock = lane_bits::<M>(ls.second, run);
                for k in 0..M {
                    theta[k] = ((bits[k] < ls.t) & (shock[k] < ls.t_second)) as u8 as f64;
                }
            }
            ChannelModel::Markov { links, .. } => {
                let arrival = &links.arrival[ls.link];
                let lanes = self.lanes;
                let c = ls.second as usize;
                let state = &self.state[c * lanes + off..c * lanes + off + M];
                for k in 0..M {
                    let t = threshold(arrival[state[k] as usize]);
                    theta[k] = ((bits[k] as f64) < t) as u8 as f64;
                }
            }
            ChannelModel::Distance { model, .. } => {
                for k in 0..M {
                    theta[k] = ((bits[k] as f64) < threshold(model.arrival(gaps[k]))) as u8 as f64;
                }
            }
            ChannelModel::Covariance { .. } => unreachable!("checked in new"),
        }
        theta
    }
}

/// The link index in the keys of chain `c`'s draws: the link's own for per-link chains (the
/// Gilbert–Elliott streams of earlier versions), [`SHARED_CHAIN`] for a shared one.
fn chain_key(links: &MarkovLinks, c: usize) -> u64 {
    if links.shared {
        SHARED_CHAIN
    } else {
        c as u64
    }
}

/// Lanes drawn together by [`ChannelSampler::draw`].
const LANE_CHUNK: usize = 8;

/// The per-(step, link) part of a draw: see [`ChannelSampler::link_step`].
#[derive(Debug, Clone, Copy)]
pub struct LinkStep {
    link: usize,
    link_key: u64,
    /// Integer threshold of the link draw ([`int_threshold`]).
    t: u64,
    /// The common shock's key, or the index of the link's Markov chain.
    second: u64,
    t_second: u64,
    nominal_gap: f64,
}

/// `bits53(key, run + k)` for `k < M`. `run · c` is stepped by additions, which are exact in
/// wrapping arithmetic, so this is [`bits53`] to the bit.
#[inline(always)]
fn lane_bits<const M: usize>(key: u64, run: u64) -> [u64; M] {
    const C: u64 = rng::RUN_MULTIPLIER;
    let base = run.wrapping_mul(C);
    let mut out = [0u64; M];
    for (k, o) in out.iter_mut().enumerate() {
        *o = rng::mix(key ^ base.wrapping_add((k as u64).wrapping_mul(C))) >> 11;
    }
    out
}

/// The integer form of `uniform < p`: for the 53-bit integer `m` of a draw, `m 2^-53 < p`
/// iff `m < ⌈p 2^53⌉`, exactly ([`threshold`] is exact, and `m` is an integer).
fn int_threshold(p: f64) -> u64 {
    threshold(p).ceil() as u64
}

#[cfg(test)]
mod tests;
