//! Lemma 2 over bursty links ([`moments`], one step at a time in [`Recursion`]) and its limit
//! behind a cruising leader, the stationary variances ([`stationary_variance`]).

use super::{check, Joint};
use crate::lookahead::{Dense, LookAheadPlatoon};
use nalgebra::{DMatrix, DVector};
use platoon_channel::MarkovLinks;

/// Lemma 2 over bursty links, from the deterministic state `x0` with the chains stationary:
/// `[k][i]` = follower `i`'s point at step `k`, `k = 0..s0.len()`. On the prefix's dense
/// matrices ([`Dense`] at the marginal rates `p_ℓ = Σ_σ π_σ a_ℓ(σ)`), over the joint
/// state `σ` of all its links' chains:
///
/// ```text
/// μ(k+1)  = M̄ μ + Ū s_0 + c,          c = Σ_σ M(σ) d_σ,   M(σ) = M̄ + Σ_ℓ (a_ℓ(σ) − p_ℓ) 𝔅_ℓ
/// W_σ     = [[E_σ, d_σ], [d_σ', π_σ]],  N(σ) = [M(σ) | ḡ(σ) − c],  𝔑̃_ℓ = [𝔅_ℓ | g_ℓ]
/// before the chains move:  E_σ ← N W_σ N' + Σ_ℓ q_ℓ(σ) 𝔑̃_ℓ W_σ 𝔑̃_ℓ',  d_σ ← N W_σ e_last
/// then  x_τ ← Σ_σ P(σ, τ) x_σ  for both
/// ```
///
/// with `g_ℓ = 𝔑_ℓ [μ; s_0]` the mean of link `ℓ`'s gated term and `ḡ(σ) = Σ_ℓ (a_ℓ(σ) − p_ℓ)
/// g_ℓ`. Derivation: given `σ(k)`, `θ(k)` is Bernoulli(`a(σ)`) per link, independent across
/// links and of the past, so `e(k+1) = N(θ) [e; 1]` with `E[N(θ) | σ] = N(σ)` and per-link
/// variances `q_ℓ(σ)`; and `σ(k+1)` depends on `σ(k)` alone. Centred, as every Lemma 2 here:
/// `e` and `d_σ` never hold the positions. `E ζ = C_ζ μ + D_ζ s_0`,
/// `Var ζ = [C_ζ (Σ_σ E_σ) C_ζ']_ii`.
pub fn moments(
    platoon: &LookAheadPlatoon,
    chains: &MarkovLinks,
    s0: &[DVector<f64>],
    x0: &DVector<f64>,
) -> Vec<Vec<crate::Point>> {
    let mut r = Recursion::new(platoon, chains, x0);
    s0.iter().map(|s| r.step(s)).collect()
}

/// [`moments`]' recursion, one step at a time: its matrices, the mean `μ` and the per-mode
/// second moments `W_σ` of the step it is at.
pub struct Recursion {
    d: Dense,
    j: Joint,
    p: Vec<f64>,
    /// Per link, `𝔅_ℓ` (the state columns of its gated term) and the rows it lives in (its
    /// receiver's block).
    bl: Vec<DMatrix<f64>>,
    rows_of: Vec<(usize, usize)>,
    /// Per joint state: `M(σ)`, the links' arrival probabilities and `π_σ`.
    modes: Vec<(DMatrix<f64>, Vec<f64>, f64)>,
    /// Per vehicle, its block of the state.
    blocks: Vec<(usize, usize)>,
    cz: DMatrix<f64>,
    mu: DVector<f64>,
    w: Vec<DMatrix<f64>>,
}

impl Recursion {
    pub fn new(platoon: &LookAheadPlatoon, chains: &MarkovLinks, x0: &DVector<f64>) -> Self {
        check(platoon, chains);
        let d = Dense::of(platoon);
        let tx = d.m_bar.nrows();
        let links = d.n_link.len();
        let ids: Vec<usize> = (0..links).collect();
        let j = Joint::of(chains, &ids);
        let s = j.states();
        let p = platoon.p.clone();
        let bl: Vec<DMatrix<f64>> = d
            .n_link
            .iter()
            .map(|m| m.columns(0, tx).into_owned())
            .collect();
        let (mut rows_of, mut blocks) = (Vec::with_capacity(links), Vec::new());
        let mut at = 0;
        for v in &platoon.vehicles {
            for _ in &v.links {
                rows_of.push((at, v.n_x()));
            }
            blocks.push((at, v.n_x()));
            at += v.n_x();
        }
        let modes: Vec<(DMatrix<f64>, Vec<f64>, f64)> = (0..s)
            .map(|sig| {
                let a: Vec<f64> = (0..links).map(|l| j.arrival(sig, l)).collect();
                let mut m = d.m_bar.clone();
                for l in 0..links {
                    if a[l] != p[l] {
                        m += (a[l] - p[l]) * &bl[l];
                    }
                }
                (m, a, j.pi(sig))
            })
            .collect();
        let w: Vec<DMatrix<f64>> = (0..s)
            .map(|sig| {
                let mut x = DMatrix::zeros(tx + 1, tx + 1);
                x[(tx, tx)] = modes[sig].2;
                x
            })
            .collect();
        let cz = d.c_zeta.abs();
        Self {
            d,
            j,
            p,
            bl,
            rows_of,
            modes,
            blocks,
            cz,
            mu: x0.clone(),
            w,
        }
    }

    /// The followers' points at this step, the leader's signals being `s0k`; then one step.
    pub fn step(&mut self, s0k: &DVector<f64>) -> Vec<crate::Point> {
        let (d, tx) = (&self.d, self.d.m_bar.nrows());
        let ns0 = d.u_bar.ncols();
        let (mu, w) = (&self.mu, &mut self.w);
        let total = w.iter().fold(DMatrix::zeros(tx, tx), |acc, x| {
            acc + x.view((0, 0), (tx, tx))
        });
        let mean = &d.c_zeta * mu + &d.d_zeta * s0k;
        let var = &d.c_zeta * &total * d.c_zeta.transpose();
        // The round-off scales of `moments::predict_points`: per vehicle block `c` that `ζ_i`
        // reads, `‖z_ic‖₁ (‖μ_c‖∞ + max sd x_c)`, plus `‖z_i0‖₁ ‖s_0‖∞` (the size of every state
        // `ζ_i` is computed from, not only of the entries it reads); and the sum of the absolute
        // values of the terms of `Var ζ_i`.
        let n = self.blocks.len();
        let size = DVector::from_fn(n, |i, _| {
            let mut out = d.d_zeta.row(i).abs().sum() * s0k.amax();
            for &(at, nc) in &self.blocks {
                let z = self.cz.view((i, at), (1, nc)).sum();
                if z > 0.0 {
                    let big = mu.rows(at, nc).amax()
                        + (at..at + nc)
                            .map(|r| total[(r, r)].max(0.0).sqrt())
                            .fold(0.0, f64::max);
                    out += z * big;
                }
            }
            out
        });
        let vscale = &self.cz * total.abs() * self.cz.transpose();
        let points = (0..n)
            .map(|i| crate::Point {
                mean: mean[i],
                variance: var[(i, i)],
                mean_scale: size[i],
                variance_scale: vscale[(i, i)],
            })
            .collect();
        let mut z = DVector::zeros(tx + ns0);
        z.rows_mut(0, tx).copy_from(mu);
        z.rows_mut(tx, ns0).copy_from(s0k);
        let g: Vec<DVector<f64>> = d.n_link.iter().map(|n| n * &z).collect();
        let mut c = DVector::zeros(tx);
        for (sig, (m, _, _)) in self.modes.iter().enumerate() {
            c += m * w[sig].view((0, tx), (tx, 1));
        }
        for (sig, (m, a, _)) in self.modes.iter().enumerate() {
            let mut gbar = -&c;
            for (l, gl) in g.iter().enumerate() {
                if a[l] != self.p[l] {
                    gbar += (a[l] - self.p[l]) * gl;
                }
            }
            let mut nm = DMatrix::zeros(tx, tx + 1);
            nm.columns_mut(0, tx).copy_from(m);
            nm.column_mut(tx).copy_from(&gbar);
            let nw = &nm * &w[sig];
            let mut next = DMatrix::zeros(tx + 1, tx + 1);
            next.view_mut((0, 0), (tx, tx))
                .copy_from(&(&nw * nm.transpose()));
            for (l, gl) in g.iter().enumerate() {
                let q = a[l] * (1.0 - a[l]);
                if q == 0.0 {
                    continue;
                }
                let (r0, nr) = self.rows_of[l];
                let mut rl = DMatrix::zeros(nr, tx + 1);
                rl.columns_mut(0, tx).copy_from(&self.bl[l].rows(r0, nr));
                rl.column_mut(tx).copy_from(&gl.rows(r0, nr));
                let t = &rl * &w[sig] * rl.transpose() * q;
                let mut blk = next.view_mut((r0, r0), (nr, nr));
                blk += t;
            }
            let dcol = nw.column(tx).into_owned();
            next.view_mut((0, tx), (tx, 1)).copy_from(&dcol);
            next.view_mut((tx, 0), (1, tx)).copy_from(&dcol.transpose());
            next[(tx, tx)] = self.modes[sig].2;
            let top = next.view((0, 0), (tx, tx)).into_owned();
            next.view_mut((0, 0), (tx, tx))
                .copy_from(&((&top + top.transpose()) * 0.5));
            w[sig] = next;
        }
        self.j.mix(w);
        self.mu = &d.m_bar * &self.mu + &d.u_bar * s0k + c;
        points
    }
}

/// The stationary variances of [`stationary_variance`], and the steps it took to reach them.
#[derive(Debug, Clone, PartialEq)]
pub struct Stationary {
    pub variance: Vec<f64>,
    pub steps: usize,
}

/// Where [`stationary_variance`] stops: each follower's last increment, carried over the
/// geometric tail `r / (1 − r)`, within `STATIONARY_TOLERANCE` of its size, for a window of
/// [`stationary_window`] steps in a row.
///
/// Derivation. Behind a cruising leader the recursion is a fixed affine map of `(μ − μ*, W)`
/// whose linear part has spectral radius `r = max(ρ(Λ1), ρ(Λ2))` over the prefix (the mean's
/// error enters the second moments through the gated means `g_ℓ`, so the mean's rate counts
/// too). Once that rate dominates, the increments decay as `r^k`, and what is left to add is
/// at most the last increment times `r + r² + … = r / (1 − r)`. The cascade of `N` followers
/// makes the decay `k^{N−1} r^k` at first, whose ratio `r (1 + 1/k)^{N−1}` is below 1 only
/// beyond `k ≈ N / (1 − r)`; so the bound must hold for `N / (1 − r)` steps in a row, and at
/// least the state's dimension (a nilpotent part, `r = 0`, is done after that many steps).
/// The rate is taken as at least 1/2, which only lengthens the window. `1e-9` of the variance
/// (or of the sum of its terms' sizes, `variance_scale`, where that is larger) is far above
/// the round-off of one step (`~ 2⁶ ε` of the scale) and below every figure the report
/// prints (six significant digits).
pub const STATIONARY_TOLERANCE: f64 = 1e-9;

/// The rate the stopping rule uses: the recursion's, at least 1/2.
fn rate_used(rate: f64) -> f64 {
    rate.max(0.5)
}

/// The window of [`STATIONARY_TOLERANCE`]'s rule for `followers` followers of `states` states
/// in all, at rate `rate`.
pub fn stationary_window(rate: f64, followers: usize, states: usize) -> usize {
    let r = rate_used(rate);
    ((followers.max(1) as f64 / (1.0 - r)).ceil() as usize).max(states)
}

/// The steps [`stationary_variance`] is expected to take: the increments' decay from 1 to the
/// tolerance, after the cascade's rise, then the window.
pub fn stationary_steps(rate: f64, followers: usize, states: usize) -> f64 {
    let r = rate_used(rate);
    let tol = STATIONARY_TOLERANCE * (1.0 - r) / r;
    (tol.ln() / r.ln()).max(0.0) + 2.0 * stationary_window(rate, followers, states) as f64
}

/// The stationary variance of every follower's `ζ` over bursty links, behind a leader at
/// constant speed (`s_0(k) = s0 + k s1`), as the limit of [`moments`]' recursion from `x0`
/// (any state: the limit does not depend on it; the mean steady state is the quickest), at
/// rate `rate` (`max(ρ(Λ1), ρ(Λ2))` over the followers, below 1), stopped by
/// [`STATIONARY_TOLERANCE`]'s rule, within `max_steps` steps. `chains` are the platoon's
/// links' ([`MarkovLinks::prefix`] of a longer platoon's). Only meaningful where every
/// follower's mean and second moment converge and no link's gated mean drifts (its zeros at
/// z = 1); an `Err` says it did not settle within the steps.
pub fn stationary_variance(
    platoon: &LookAheadPlatoon,
    chains: &MarkovLinks,
    x0: &DVector<f64>,
    (s0, s1): (&DVector<f64>, &DVector<f64>),
    rate: f64,
    max_steps: usize,
) -> Result<Stationary, String> {
    if !(rate.is_finite() && (0.0..1.0).contains(&rate)) {
        return Err(format!(
            "the rate {rate} is not below 1: the second moment does not converge"
        ));
    }
    let r = rate_used(rate);
    let tail = r / (1.0 - r);
    let states = x0.len();
    let window = stationary_window(rate, platoon.vehicles.len(), states);
    let mut rec = Recursion::new(platoon, chains, x0);
    let mut last: Option<Vec<f64>> = None;
    let mut settled = 0;
    for k in 0..max_steps {
        let points = rec.step(&(s0 + s1 * k as f64));
        let var: Vec<f64> = points.iter().map(|p| p.variance).collect();
        if let Some(prev) = &last {
            let within = points.iter().zip(prev).all(|(p, &v0)| {
                let size = p.variance.abs().max(p.variance_scale);
                (p.variance - v0).abs() * tail <= STATIONARY_TOLERANCE * size
            });
            settled = if within { settled + 1 } else { 0 };
            if settled >= window {
                return Ok(Stationary {
                    variance: var,
                    steps: k + 1,
                });
            }
        }
        last = Some(var);
    }
    Err(format!(
        "the variances did not settle within {max_steps} steps (rate {rate:.6})"
    ))
}
