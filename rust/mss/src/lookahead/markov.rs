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
///
/// A link of its own chain (not shared) whose every state has the same arrival probability
/// `a` gets no factor: its outcomes are Bernoulli(`a`), independent in time and of every
/// other link, whatever state its chain is in, so summing the moments over its chain's
/// states is exact and leaves a recursion of the same form without them (the ideal and
/// Bernoulli links of an ns-3 fit, two-state chains with equal losses, are such). The
/// radii are unchanged too: the dropped factor's operator is `P_ℓ' ⊗ Λ`, of radius
/// `ρ(P_ℓ) ρ(Λ) = ρ(Λ)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Per factor: `P` and `π`.
    factors: Vec<(DMatrix<f64>, DVector<f64>)>,
    /// Per link of the set: its factor (`None`: a constant arrival probability) and its
    /// arrival probability per state of the factor.
    links: Vec<(Option<usize>, Vec<f64>)>,
}

impl Joint {
    /// The chains behind the links `ids` (indices into `chains`' links).
    pub fn of(chains: &MarkovLinks, ids: &[usize]) -> Self {
        let mut factors = Vec::new();
        let mut links = Vec::new();
        for &id in ids {
            let a = &chains.arrival[id];
            let f = match chains.shared {
                true => Some(0),
                false if a.iter().all(|x| *x == a[0]) => None,
                false => Some(factors.len()),
            };
            if f == Some(factors.len()) {
                let c = chains.chain_of(id);
                factors.push((c.transition().clone(), c.stationary().clone()));
            }
            links.push((f, a.clone()));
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
        match &self.links[k] {
            (Some(f), a) => a[self.digit(s, *f)],
            (None, a) => a[0],
        }
    }

    /// `Pr(s(k+1) = t | s(k) = s)`.
    pub fn transition(&self, s: usize, t: usize) -> f64 {
        (0..self.factors.len())
            .map(|f| self.factors[f].0[(self.digit(s, f), self.digit(t, f))])
            .product()
    }

    /// `x_t ← Σ_s P(s, t) x_s` over the joint states, one factor at a time (the product
    /// chain's matrix is never formed), in place: per factor, the `size` matrices that differ
    /// only in its digit are copied aside and mixed into their places, each entry's sum in the
    /// order of `s` (the products and sums of the matrix form, so the same bits).
    pub fn mix(&self, x: &mut [DMatrix<f64>]) {
        let mut below = self.states();
        let mut old: Vec<Vec<f64>> = Vec::new();
        for (p, pi) in &self.factors {
            let size = pi.len();
            below /= size;
            let block = size * below;
            for base in (0..x.len()).step_by(block) {
                for low in 0..below {
                    let at = |s: usize| base + s * below + low;
                    old.resize_with(size, Vec::new);
                    for (s, o) in old.iter_mut().enumerate() {
                        o.clear();
                        o.extend_from_slice(x[at(s)].as_slice());
                    }
                    for t in 0..size {
                        let out = x[at(t)].as_mut_slice();
                        out.fill(0.0);
                        for (s, o) in old.iter().enumerate() {
                            let w = p[(s, t)];
                            if w != 0.0 {
                                for (y, v) in out.iter_mut().zip(o) {
                                    *y += v * w;
                                }
                            }
                        }
                    }
                }
            }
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
    // The radii read the own loop (not whom its links hear) and its links' chains.
    let chains_of = |i: usize| {
        let ids: Vec<usize> = platoon.links_of(i).collect();
        Joint::of(chains, &ids)
    };
    let mut out: Vec<Radii> = Vec::with_capacity(platoon.vehicles.len());
    for i in 0..platoon.vehicles.len() {
        let same = i > 0 && platoon.same_loop(i, i - 1) && chains_of(i) == chains_of(i - 1);
        let r = match same {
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
        // As many as `Joint` keeps: a link of constant arrival probability adds none.
        false => ids
            .iter()
            .filter(|&&l| chains.arrival[l].iter().any(|x| *x != chains.arrival[l][0]))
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

mod moments;
pub use moments::{
    moments, stationary_steps, stationary_variance, stationary_window, Recursion, Stationary,
    STATIONARY_TOLERANCE,
};

#[cfg(test)]
mod tests;
