//! Lemma 2 (`lema_statistics`) for Markov-modulated links: the exact mean and variance of
//! every `ζ_i(k)`, for any leader trajectory, and their stationary values (Corollary 1).
//!
//! **The mean** is the per-mode first-moment cascade `q_i(s) = E[x_i 1{s}]` (module
//! [`super`]). **The variance** is computed on the deviation `e = x - E x`, so no moment grows
//! with the positions. With `g_i = B_i μ_vi` (the mean channel input) and
//! `f_i = -B_i Σ_s a_i(s) E[v_i 1{s}]` (both deterministic),
//!
//! ```text
//! e_i(k+1) = (A_i + θ_i B_i C_vi) e_i + θ_i B_i D_vi C_y,i-1 e_{i-1} + θ_i g_i + f_i
//! ```
//!
//! an MJLS with additive terms. Its per-mode moments `E[e_a e_b' 1{σ}]` are stepped pair
//! block by pair block with the kernels of [`crate::blocks`], at each state's arrival rate,
//! plus the terms of the per-mode means `E[e 1{σ}]` (zero in sum, not per mode). The modes
//! `σ` of block `(a,b)`:
//!
//! * one shared chain: its state. Any `N`;
//! * independent per-link chains: the joint state of links `a..=b`, because `x_b` depends on
//!   every chain ahead of it (`S^{b-a+1}` modes; chains outside the range are independent of
//!   the block and are summed out or factor as `π`). Exact up to [`MAX_BLOCK_MODES`] in all,
//!   which is `N = 11` for two-state chains; beyond that [`predict`] refuses.
//!
//! Diagonal blocks are kept exactly symmetric: the second-moment map is positive only on
//! symmetric matrices, and a skew round-off component would not decay.
//!
//! The mode layout is in `layout.rs`, the stepping of the deviation's moments in `engine.rs`,
//! and the stationary values (Corollary 1) in `limit.rs`.

use super::engine::{dot, Engine, Forcing};
use crate::blocks::{KernelVehicle, Scratch};
use crate::moments::Point;
use crate::platoon::Platoon;
use platoon_channel::MarkovLinks;

pub use super::limit::stationary;

/// Largest number of (block, mode) pairs of an exact per-link computation.
pub const MAX_BLOCK_MODES: usize = 8192;
/// Why exact moments cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MarkovError {
    #[error(
        "exact moments for {vehicles} followers on independent per-link Markov chains need the \
         joint state of every link ahead ({modes} block-modes, above the limit of {limit}): \
         this is possible for at most {max_vehicles} followers with {states}-state chains. The \
         MSS verdict and the stationary means are exact at any length; for the moments over \
         time use `shared = true` (one chain for all links: any length) or a shorter platoon"
    )]
    TooManyModes {
        vehicles: usize,
        modes: usize,
        limit: usize,
        max_vehicles: usize,
        states: usize,
    },
}

/// Block-modes of the first `n` vehicles with per-link chains of `s` states.
fn block_modes(n: usize, s: usize) -> usize {
    let mut total = 0usize;
    for d in 0..n {
        let m = s.saturating_pow(d as u32 + 1);
        total = total.saturating_add((n - d).saturating_mul(m));
    }
    total
}

/// The most vehicles whose exact moments fit [`MAX_BLOCK_MODES`].
pub fn max_exact_vehicles(links: &MarkovLinks) -> usize {
    if links.shared {
        return usize::MAX;
    }
    let s = links.chains.first().map_or(1, |c| c.states());
    (0..=links.links())
        .take_while(|&n| block_modes(n, s) <= MAX_BLOCK_MODES)
        .last()
        .unwrap_or(0)
}
/// The exact mean of every vehicle's state, per mode: `q_v(s) = E[x_v 1{s_v = s}]`, stepped
/// with the leader position; gives the mean `ζ` and the additive terms of the deviation.
struct MeanCascade<'a> {
    platoon: &'a Platoon,
    links: &'a MarkovLinks,
    kv: &'a [Vec<KernelVehicle>],
    q: Vec<Vec<f64>>,
}

impl<'a> MeanCascade<'a> {
    /// `E[y_{v-1} 1{s_v = s}]` for every state of link `v`'s chain.
    fn predecessor(&self, v: usize, y0: f64) -> Vec<f64> {
        let chain = self.links.chain_of(v);
        let s = chain.states();
        if v == 0 {
            return chain.stationary().iter().map(|p| p * y0).collect();
        }
        let cy = &self.kv[v - 1][0].c_y;
        let np = cy.len();
        let qp = &self.q[v - 1];
        if self.links.shared {
            (0..s)
                .map(|st| dot(cy, &qp[st * np..(st + 1) * np]))
                .collect()
        } else {
            let y: f64 = qp.chunks(np).map(|c| dot(cy, c)).sum();
            chain.stationary().iter().map(|p| p * y).collect()
        }
    }

    /// `E ζ_v`, the size of its terms (`|C_ζ| |E x_v| + |D_ζ| |E y_{v-1}|`) and the additive
    /// terms `g_v`, `f_v` at this step.
    fn outputs(
        &self,
        y0: f64,
        zeta: &mut [f64],
        scale: &mut [f64],
        fo: &mut Forcing,
        sc: &mut Scratch,
    ) {
        for v in 0..self.kv.len() {
            let f = self.platoon.vehicle(v);
            let n = f.n_x();
            let yhat = self.predecessor(v, y0);
            let q = &self.q[v];
            let mut mean = vec![0.0; n];
            for chunk in q.chunks(n) {
                for (a, x) in mean.iter_mut().zip(chunk) {
                    *a += x;
                }
            }
            let ey: f64 = yhat.iter().sum();
            zeta[v] = dot(f.c_zeta.as_slice(), &mean) + f.d_zeta * ey;
            scale[v] = f
                .c_zeta
                .iter()
                .zip(&mean)
                .map(|(c, m)| (c * m).abs())
                .sum::<f64>()
                + (f.d_zeta * ey).abs();
            // g = B (C_v E x + D_v E y), f = -Σ_s a(s) B (C_v q(s) + D_v E[y 1{s}]).
            let mut g = vec![0.0; n];
            self.kv[v][0].input_step(&mean, ey, sc, &mut g);
            let mut f0 = vec![0.0; n];
            let mut w = vec![0.0; n];
            for (st, k) in self.kv[v].iter().enumerate() {
                k.input_step(&q[st * n..(st + 1) * n], yhat[st], sc, &mut w);
                for (a, x) in f0.iter_mut().zip(&w) {
                    *a -= k.p * x;
                }
            }
            fo.g[v] = g;
            fo.f0[v] = f0;
        }
    }

    fn advance(&mut self, y0: f64, tmp: &mut Vec<f64>) {
        let mut next = Vec::with_capacity(self.q.len());
        for v in 0..self.kv.len() {
            let chain = self.links.chain_of(v);
            let n = self.platoon.vehicle(v).n_x();
            let yhat = self.predecessor(v, y0);
            let q = &self.q[v];
            let mut out = vec![0.0; q.len()];
            for (st, k) in self.kv[v].iter().enumerate() {
                k.mean_step(
                    &q[st * n..(st + 1) * n],
                    yhat[st],
                    &mut out[st * n..(st + 1) * n],
                );
            }
            // Mix with P: out(s') = Σ_s p(s, s') out(s).
            let p = chain.transition();
            tmp.clear();
            tmp.resize(out.len(), 0.0);
            for from in 0..chain.states() {
                for to in 0..chain.states() {
                    let w = p[(from, to)];
                    if w != 0.0 {
                        for r in 0..n {
                            tmp[to * n + r] += w * out[from * n + r];
                        }
                    }
                }
            }
            next.push(tmp.clone());
        }
        self.q = next;
    }
}

/// Whether [`predict`] can give exact moments for these links (module docs).
pub fn check_exact(links: &MarkovLinks) -> Result<(), MarkovError> {
    let n = links.links();
    let exact = max_exact_vehicles(links);
    if exact < n {
        let s = links.chains[0].states();
        return Err(MarkovError::TooManyModes {
            vehicles: n,
            modes: block_modes(n, s),
            limit: MAX_BLOCK_MODES,
            max_vehicles: exact,
            states: s,
        });
    }
    Ok(())
}

/// Lemma 2 for Markov-modulated links, step by step ([`crate::moments::predict_each`]):
/// `E ζ_i(k)` and `Var ζ_i(k)` for the leader positions `y0`, all states zero and the chains
/// stationary at `k = 0`.
pub fn predict_each(
    platoon: &Platoon,
    links: &MarkovLinks,
    y0: &mut dyn Iterator<Item = f64>,
    sink: &mut dyn FnMut(usize, &[Point]),
) -> Result<(), MarkovError> {
    check_exact(links)?;
    let n = platoon.len();
    let eng = Engine::new(platoon, links, n);
    let mut mc = MeanCascade {
        platoon,
        links,
        kv: &eng.kv,
        // A deterministic initial state, the chains at their stationary law:
        // `q_v(s) = π_s x_v(0)`, and the deviation's moments zero.
        q: (0..n)
            .map(|v| {
                let x0 = platoon.initial_state(v);
                links
                    .chain_of(v)
                    .stationary()
                    .iter()
                    .flat_map(|p| x0.iter().map(move |x| p * x))
                    .collect()
            })
            .collect(),
    };
    let mut st = eng.zero_state();
    let mut next = eng.zero_state();
    let mut pos = eng.positions(&st);
    let mut fo = Forcing {
        g: eng.dims.iter().map(|&d| vec![0.0; d]).collect(),
        f0: eng.dims.iter().map(|&d| vec![0.0; d]).collect(),
    };
    let mut sc = Scratch::default();
    let mut tmp = Vec::new();
    let mut row = vec![Point::default(); n];
    let (mut zeta, mut scale) = (vec![0.0; n], vec![0.0; n]);
    let mut y0 = y0.peekable();
    let mut k = 0;
    while let Some(y0k) = y0.next() {
        mc.outputs(y0k, &mut zeta, &mut scale, &mut fo, &mut sc);
        eng.refresh_positions(&st, &mut pos);
        for i in 0..n {
            let (variance, variance_scale, sd) = eng.zeta_variance(&st, &pos, i);
            row[i] = Point {
                mean: zeta[i],
                variance,
                mean_scale: scale[i] + sd,
                variance_scale,
            };
        }
        sink(k, &row);
        if y0.peek().is_some() {
            eng.step(&st, &fo, &pos, &mut next);
            std::mem::swap(&mut st, &mut next);
            mc.advance(y0k, &mut tmp);
        }
        k += 1;
    }
    Ok(())
}
