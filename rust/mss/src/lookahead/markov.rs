//! Bursty (Markov) links for look-ahead platoons (docs/lookahead.md, "Bursty links"): a
//! finite-state chain behind each link (independent chains), or one chain behind every link
//! (shared); given the chains' state, each link's packet arrives with its state's probability,
//! independently of the other links (docs/markov.md for the paper's loops).
//!
//! Everything here is exact:
//!
//! - **The verdict, per vehicle.** Follower `i`'s links are driven by the joint state `σ` of
//!   the chains behind them ([`Joint`]: the product of its links' chains, or the one shared
//!   chain). Its per-mode operators are `Λ1_i = (P' ⊗ I) diag_σ(ᾱ_i(σ))` and
//!   `Λ2_i = (P' ⊗ I) diag_σ(ᾱ_i(σ) ⊗ ᾱ_i(σ) + Σ_ℓ q_ℓ(σ) F_ℓ ⊗ F_ℓ)`, with
//!   `ᾱ_i(σ) = A_i + Σ_ℓ a_ℓ(σ) F_ℓ`, `F_ℓ = B_ℓ C_ℓ`, `q = a(1 − a)`. The whole platoon's
//!   operators are block triangular over vehicles (pairs), and docs/markov.md's argument
//!   carries over link by link: `ρ(Λ) = max_i ρ(Λ2_i)` ([`radii`]; a test checks it against
//!   the product-chain operator of the whole platoon).
//! - **The means, at any N.** The per-mode means `q_i(σ) = E[x_i 1{σ_i = σ}]` are themselves a
//!   look-ahead cascade, deterministic, of the lifted loops ([`lifted`]): with chains per link
//!   a follower's chains are independent of everything ahead, so it reads the senders' means
//!   (`E[s_c 1{σ}] = π_σ E s_c`); with a shared chain it reads their per-mode means. So the
//!   steady state, the zeros at z = 1 (now of every per-mode gated mean) and the stationary
//!   means come from [`super::steady`] on the lifted platoon, unchanged.
//! - **Lemma 2 over time** ([`moments`]): the per-mode moments of the deviation from the mean,
//!   `d_σ = E[e 1{σ}]` and `E_σ = E[e e' 1{σ}]`, `e = X − E X`, on the whole prefix, over the
//!   joint state of all its links' chains (module docs of [`moments`]). With a shared chain
//!   that is the chain's `S` states at any `N`; with chains per link it is `Π S_ℓ`, so the
//!   exact moments are for the leading followers whose links' joint state fits the budget.

use super::{radius, Link, LookAheadPlatoon, LookAheadVehicle, Radii};
use crate::spectral::{congruences_sym, NoConvergence};
use nalgebra::{DMatrix, DVector, RowDVector};
use platoon_channel::MarkovLinks;

/// The joint state of the chains behind a set of links: the product of independent factors
/// (one per link, or the one shared chain), the first factor the most significant digit.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Per factor: `P` and `π`.
    factors: Vec<(DMatrix<f64>, DVector<f64>)>,
    /// Per link of the set: its factor and its arrival probability per state of the factor.
    links: Vec<(usize, Vec<f64>)>,
}

impl Joint {
    /// The chains behind the links `ids` (indices into `chains`' links).
    pub fn of(chains: &MarkovLinks, ids: &[usize]) -> Self {
        let mut factors = Vec::new();
        let mut links = Vec::new();
        for (k, &id) in ids.iter().enumerate() {
            let f = match chains.shared {
                true => 0,
                false => k,
            };
            if f == factors.len() {
                let c = chains.chain_of(id);
                factors.push((c.transition().clone(), c.stationary().clone()));
            }
            links.push((f, chains.arrival[id].clone()));
        }
        Self { factors, links }
    }

    pub fn states(&self) -> usize {
        self.factors.iter().map(|f| f.1.len()).product()
    }

    /// The state of factor `f` in the joint state `s`.
    fn digit(&self, s: usize, f: usize) -> usize {
        let below: usize = self.factors[f + 1..].iter().map(|x| x.1.len()).product();
        (s / below) % self.factors[f].1.len()
    }

    /// `π(s)`.
    pub fn pi(&self, s: usize) -> f64 {
        (0..self.factors.len())
            .map(|f| self.factors[f].1[self.digit(s, f)])
            .product()
    }

    /// The arrival probability of the set's `k`-th link in the joint state `s`.
    pub fn arrival(&self, s: usize, k: usize) -> f64 {
        let (f, a) = &self.links[k];
        a[self.digit(s, *f)]
    }

    /// `Pr(s(k+1) = t | s(k) = s)`.
    pub fn transition(&self, s: usize, t: usize) -> f64 {
        (0..self.factors.len())
            .map(|f| self.factors[f].0[(self.digit(s, f), self.digit(t, f))])
            .product()
    }

    /// `x_t ← Σ_s P(s, t) x_s` over the joint states, one factor at a time (the product
    /// chain's matrix is never formed).
    pub fn mix(&self, x: &mut [DMatrix<f64>]) {
        let mut below = self.states();
        for (p, pi) in &self.factors {
            let size = pi.len();
            below /= size;
            let block = size * below;
            let mut out: Vec<DMatrix<f64>> = x.iter().map(|m| m * 0.0).collect();
            for (at, o) in out.iter_mut().enumerate() {
                let (base, t, low) = (at - at % block, (at / below) % size, at % below);
                for s in 0..size {
                    let w = p[(s, t)];
                    if w != 0.0 {
                        *o += &x[base + s * below + low] * w;
                    }
                }
            }
            x.clone_from_slice(&out);
        }
    }
}

/// The chains behind the platoon's links must be one per link or one shared, with an arrival
/// list per link.
fn check(platoon: &LookAheadPlatoon, chains: &MarkovLinks) {
    assert_eq!(chains.links(), platoon.p.len(), "one arrival list per link");
}

/// Follower `i`'s (0-based) per-mode operators' radii `(ρ(Λ1_i), ρ(Λ2_i))`, `Λ2_i` on
/// symmetric matrices per mode (its radius is attained there: the map is positive on the
/// per-mode semidefinite cone and commutes with transposition).
pub fn vehicle_radii(
    platoon: &LookAheadPlatoon,
    chains: &MarkovLinks,
    i: usize,
) -> Result<Radii, NoConvergence> {
    check(platoon, chains);
    let v = &platoon.vehicles[i];
    let ids: Vec<usize> = platoon.links_of(i).collect();
    let j = Joint::of(chains, &ids);
    let (n, s) = (v.n_x(), j.states());
    let f: Vec<DMatrix<f64>> = v.links.iter().map(|l| &l.b * &l.c).collect();
    let alpha = |sig: usize| {
        let mut a = v.a.clone();
        for (k, fk) in f.iter().enumerate() {
            a += j.arrival(sig, k) * fk;
        }
        a
    };
    let m = n * (n + 1) / 2;
    let mut l1 = DMatrix::zeros(n * s, n * s);
    let mut l2 = DMatrix::zeros(m * s, m * s);
    for sig in 0..s {
        let a = alpha(sig);
        let mut terms = vec![(1.0, a.clone())];
        for (k, fk) in f.iter().enumerate() {
            let x = j.arrival(sig, k);
            if x * (1.0 - x) > 0.0 {
                terms.push((x * (1.0 - x), fk.clone()));
            }
        }
        let refs: Vec<(f64, &DMatrix<f64>)> = terms.iter().map(|(w, t)| (*w, t)).collect();
        let op = congruences_sym(&refs);
        for t in 0..s {
            let w = j.transition(sig, t);
            if w != 0.0 {
                l1.view_mut((t * n, sig * n), (n, n)).copy_from(&(&a * w));
                l2.view_mut((t * m, sig * m), (m, m)).copy_from(&(&op * w));
            }
        }
    }
    Ok(Radii {
        mean: radius(&l1)?,
        second_moment: radius(&l2)?,
    })
}

/// Every follower's radii; a follower with the loop and the chains of the one before it
/// shares its radii (a homogeneous platoon costs a few eigenvalue problems).
pub fn radii(
    platoon: &LookAheadPlatoon,
    chains: &MarkovLinks,
) -> Result<Vec<Radii>, NoConvergence> {
    let key = |i: usize| {
        let ids: Vec<usize> = platoon.links_of(i).collect();
        (&platoon.vehicles[i], Joint::of(chains, &ids))
    };
    let mut out: Vec<Radii> = Vec::with_capacity(platoon.vehicles.len());
    for i in 0..platoon.vehicles.len() {
        let r = match i > 0 && key(i) == key(i - 1) {
            true => out[i - 1],
            false => vehicle_radii(platoon, chains, i)?,
        };
        out.push(r);
    }
    Ok(out)
}

/// The lifted platoon of the per-mode means (module docs): deterministic (every lifted link
/// arrives), with follower `i`'s state `[q_i(σ)]_σ`, and its signals the mean ones
/// `Σ_σ S_i q_i(σ)` (so position first), followed, with a shared chain, by the per-mode ones
/// `S_i q_i(σ)`. Each link `ℓ` becomes one lifted link per mode `σ`, gating
/// `E[v_ℓ 1{σ}] = C_ℓ q_i(σ) + D_ℓ E[s_snd 1{σ}]` into `Σ_τ P(σ, τ) a_ℓ(σ) B_ℓ` (block
/// `τ`), so the steady state's link zeros are those of every per-mode gated mean.
pub fn lifted(platoon: &LookAheadPlatoon, chains: &MarkovLinks) -> LookAheadPlatoon {
    check(platoon, chains);
    let shared = chains.shared;
    let n_sig = |c: usize| platoon.vehicles[c].s.nrows();
    let joints: Vec<Joint> = (0..platoon.vehicles.len())
        .map(|i| {
            let ids: Vec<usize> = platoon.links_of(i).collect();
            match (shared, ids.is_empty()) {
                // A follower without links still has its per-mode means with a shared chain.
                (true, true) => Joint::of(chains, &[0]).without_links(),
                _ => Joint::of(chains, &ids),
            }
        })
        .collect();
    let mut vehicles = Vec::with_capacity(platoon.vehicles.len());
    for (i, v) in platoon.vehicles.iter().enumerate() {
        let j = &joints[i];
        let (n, s, ns) = (v.n_x(), j.states(), n_sig(i));
        // The columns of sender `snd`'s lifted signals that hold its mean (`None`) or its
        // mode-`σ` signals, and its count; the leader's are its own, deterministic.
        let sender = |snd: usize, mode: Option<usize>| -> (usize, usize, f64) {
            match (snd, mode) {
                (0, Some(sig)) => (0, platoon.leader_signals, j.pi(sig)),
                (0, None) => (0, platoon.leader_signals, 1.0),
                (c, None) => (0, n_sig(c - 1), 1.0),
                (c, Some(sig)) => (n_sig(c - 1) * (1 + sig), n_sig(c - 1), 1.0),
            }
        };
        let width = |snd: usize| match snd {
            0 => platoon.leader_signals,
            c if shared => n_sig(c - 1) * (1 + joints[c - 1].states()),
            c => n_sig(c - 1),
        };
        let mut a = DMatrix::zeros(n * s, n * s);
        let mut g = DMatrix::zeros(n * s, width(i));
        let mut links = Vec::new();
        for sig in 0..s {
            // The radar reads the predecessor: its mode-σ signals with a shared chain, else
            // π_σ times its mean ones.
            let (col, cnt, w0) = match shared {
                true => sender(i, Some(sig)),
                false => {
                    let (c, k, _) = sender(i, None);
                    (c, k, j.pi(sig))
                }
            };
            for t in 0..s {
                let w = j.transition(sig, t);
                if w != 0.0 {
                    a.view_mut((t * n, sig * n), (n, n)).copy_from(&(&v.a * w));
                    let mut gv = g.view_mut((t * n, col), (n, cnt));
                    gv += &v.g * (w * w0);
                }
            }
            for (k, l) in v.links.iter().enumerate() {
                let nv = l.b.ncols();
                let mut b = DMatrix::zeros(n * s, nv);
                for t in 0..s {
                    let w = j.transition(sig, t) * j.arrival(sig, k);
                    if w != 0.0 {
                        b.view_mut((t * n, 0), (n, nv)).copy_from(&(&l.b * w));
                    }
                }
                let mut c = DMatrix::zeros(nv, n * s);
                c.view_mut((0, sig * n), (nv, n)).copy_from(&l.c);
                let (col, cnt, w) = match shared {
                    true => sender(l.sender, Some(sig)),
                    false => {
                        let (c, k, _) = sender(l.sender, None);
                        (c, k, j.pi(sig))
                    }
                };
                let mut d = DMatrix::zeros(nv, width(l.sender));
                d.view_mut((0, col), (nv, cnt)).copy_from(&(&l.d * w));
                links.push(Link {
                    sender: l.sender,
                    b,
                    c,
                    d,
                });
            }
        }
        let rows = if shared { ns * (1 + s) } else { ns };
        let mut sm = DMatrix::zeros(rows, n * s);
        let mut c_zeta = RowDVector::zeros(n * s);
        for sig in 0..s {
            sm.view_mut((0, sig * n), (ns, n)).copy_from(&v.s);
            if shared {
                sm.view_mut((ns * (1 + sig), sig * n), (ns, n))
                    .copy_from(&v.s);
            }
            c_zeta.columns_mut(sig * n, n).copy_from(&v.c_zeta);
        }
        let mut d_zeta = RowDVector::zeros(width(i));
        d_zeta.columns_mut(0, v.d_zeta.len()).copy_from(&v.d_zeta);
        vehicles.push(LookAheadVehicle {
            a,
            g,
            links,
            s: sm,
            c_zeta,
            d_zeta,
        });
    }
    let count: usize = vehicles.iter().map(|v| v.links.len()).sum();
    LookAheadPlatoon::new(
        platoon.leader_signals,
        vehicles,
        vec![1.0; count],
        platoon_channel::Covariance::Diagonal(vec![0.0; count]),
    )
    .expect("the lifted loops are a look-ahead platoon")
}

impl Joint {
    /// The same chains, no link: a follower without links under a shared chain.
    fn without_links(mut self) -> Self {
        self.links.clear();
        self
    }
}

/// What [`moments`] will hold and do per step for the first `k` followers: the joint states
/// of their links' chains, and `(states, bytes, operations per step)`.
pub fn cost(platoon: &LookAheadPlatoon, chains: &MarkovLinks, k: usize) -> (f64, f64, f64) {
    let k = k.min(platoon.vehicles.len());
    let ids: Vec<usize> = (0..platoon.first_link[k]).collect();
    let states = match chains.shared {
        true => chains.chains[0].states() as f64,
        false => ids
            .iter()
            .map(|&l| chains.chain_of(l).states() as f64)
            .product(),
    };
    let n: f64 = platoon.vehicles[..k]
        .iter()
        .map(|v| v.n_x() as f64)
        .sum::<f64>()
        + 1.0;
    let bytes = 2.0 * states * n * n * 8.0;
    let work = states * (4.0 * n * n * n + ids.len() as f64 * 4.0 * n * n);
    (states, bytes, work)
}

/// Lemma 2 over bursty links, from the deterministic state `x0` with the chains stationary:
/// `[k][i]` = follower `i`'s point at step `k`, `k = 0..s0.len()`. On the prefix's dense
/// matrices ([`super::Dense`] at the marginal rates `p_ℓ = Σ_σ π_σ a_ℓ(σ)`), over the joint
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
    check(platoon, chains);
    let d = super::Dense::of(platoon);
    let tx = d.m_bar.nrows();
    let ns0 = d.u_bar.ncols();
    let links = d.n_link.len();
    let ids: Vec<usize> = (0..links).collect();
    let j = Joint::of(chains, &ids);
    let s = j.states();
    let p = &platoon.p;
    let bl: Vec<DMatrix<f64>> = d
        .n_link
        .iter()
        .map(|m| m.columns(0, tx).into_owned())
        .collect();
    // The rows each link's term lives in (its receiver's block).
    let mut rows_of = Vec::with_capacity(links);
    let mut at = 0;
    for v in &platoon.vehicles {
        for _ in &v.links {
            rows_of.push((at, v.n_x()));
        }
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
    let mut mu = x0.clone();
    let mut w: Vec<DMatrix<f64>> = (0..s)
        .map(|sig| {
            let mut x = DMatrix::zeros(tx + 1, tx + 1);
            x[(tx, tx)] = modes[sig].2;
            x
        })
        .collect();
    let mut out = Vec::with_capacity(s0.len());
    let cz = d.c_zeta.abs();
    let mut blocks = Vec::with_capacity(platoon.vehicles.len());
    let mut at = 0;
    for v in &platoon.vehicles {
        blocks.push((at, v.n_x()));
        at += v.n_x();
    }
    for s0k in s0 {
        let total = w.iter().fold(DMatrix::zeros(tx, tx), |acc, x| {
            acc + x.view((0, 0), (tx, tx))
        });
        let mean = &d.c_zeta * &mu + &d.d_zeta * s0k;
        let var = &d.c_zeta * &total * d.c_zeta.transpose();
        // The round-off scales of `moments::predict_points`: per vehicle block `c` that `ζ_i`
        // reads, `‖z_ic‖₁ (‖μ_c‖∞ + max sd x_c)`, plus `‖z_i0‖₁ ‖s_0‖∞` (the size of every state
        // `ζ_i` is computed from, not only of the entries it reads); and the sum of the absolute
        // values of the terms of `Var ζ_i`.
        let size = DVector::from_fn(platoon.vehicles.len(), |i, _| {
            let mut out = d.d_zeta.row(i).abs().sum() * s0k.amax();
            for &(at, nc) in &blocks {
                let z = cz.view((i, at), (1, nc)).sum();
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
        let vscale = &cz * total.abs() * cz.transpose();
        out.push(
            (0..platoon.vehicles.len())
                .map(|i| crate::Point {
                    mean: mean[i],
                    variance: var[(i, i)],
                    mean_scale: size[i],
                    variance_scale: vscale[(i, i)],
                })
                .collect(),
        );
        let mut z = DVector::zeros(tx + ns0);
        z.rows_mut(0, tx).copy_from(&mu);
        z.rows_mut(tx, ns0).copy_from(s0k);
        let g: Vec<DVector<f64>> = d.n_link.iter().map(|n| n * &z).collect();
        let mut c = DVector::zeros(tx);
        for (sig, (m, _, _)) in modes.iter().enumerate() {
            c += m * w[sig].view((0, tx), (tx, 1));
        }
        for (sig, (m, a, _)) in modes.iter().enumerate() {
            let mut gbar = -&c;
            for l in 0..links {
                if a[l] != p[l] {
                    gbar += (a[l] - p[l]) * &g[l];
                }
            }
            let mut n = DMatrix::zeros(tx, tx + 1);
            n.columns_mut(0, tx).copy_from(m);
            n.column_mut(tx).copy_from(&gbar);
            let nw = &n * &w[sig];
            let mut next = DMatrix::zeros(tx + 1, tx + 1);
            next.view_mut((0, 0), (tx, tx))
                .copy_from(&(&nw * n.transpose()));
            for l in 0..links {
                let q = a[l] * (1.0 - a[l]);
                if q == 0.0 {
                    continue;
                }
                let (r0, nr) = rows_of[l];
                let mut rl = DMatrix::zeros(nr, tx + 1);
                rl.columns_mut(0, tx).copy_from(&bl[l].rows(r0, nr));
                rl.column_mut(tx).copy_from(&g[l].rows(r0, nr));
                let t = &rl * &w[sig] * rl.transpose() * q;
                let mut blk = next.view_mut((r0, r0), (nr, nr));
                blk += t;
            }
            let dcol = nw.column(tx).into_owned();
            next.view_mut((0, tx), (tx, 1)).copy_from(&dcol);
            next.view_mut((tx, 0), (1, tx)).copy_from(&dcol.transpose());
            next[(tx, tx)] = modes[sig].2;
            let top = next.view((0, 0), (tx, tx)).into_owned();
            next.view_mut((0, 0), (tx, tx))
                .copy_from(&((&top + top.transpose()) * 0.5));
            w[sig] = next;
        }
        j.mix(&mut w);
        mu = &d.m_bar * &mu + &d.u_bar * s0k + c;
    }
    out
}

#[cfg(test)]
mod tests;
