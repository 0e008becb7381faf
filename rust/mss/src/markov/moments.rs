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

use super::{cascade_rows, vehicle_ids, CascadeRow};
use crate::blocks::{known_terms, self_terms, KernelVehicle, Scratch};
use crate::conditions::{Analysis, Decision};
use crate::moments::Point;
use crate::platoon::Platoon;
use crate::stationary::{LimitReason, Stationary, StationaryBudget, VarianceLimit};
use crate::zeros::ZeroCount;
use nalgebra::{DMatrix, DVector};
use platoon_channel::MarkovLinks;
use std::borrow::Cow;
use std::collections::HashMap;

/// Largest number of (block, mode) pairs of an exact per-link computation.
pub const MAX_BLOCK_MODES: usize = 8192;

/// Platoon length from which rows of blocks are stepped on several threads.
const PARALLEL_FROM: usize = 16;

/// Stationary blocks up to this many unknowns are solved directly, larger ones iteratively.
const DIRECT_MAX: usize = 600;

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

/// The modes a quantity is tracked over: the states of chains `lo..lo+len` (per-link), or
/// the shared chain's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Axes {
    lo: usize,
    len: usize,
}

struct Layout<'a> {
    links: &'a MarkovLinks,
    s: usize,
    pow: Vec<usize>,
}

impl<'a> Layout<'a> {
    fn new(links: &'a MarkovLinks, n: usize) -> Self {
        let s = links.chains[0].states();
        let pow = (0..=n + 1).map(|k| s.pow(k as u32)).collect();
        Self { links, s, pow }
    }

    fn block(&self, a: usize, b: usize) -> Axes {
        if self.links.shared {
            Axes { lo: 0, len: 1 }
        } else {
            Axes {
                lo: a,
                len: b - a + 1,
            }
        }
    }

    /// Axes of `E[e_v 1{...}]` starting at chain `lo <= v + 1` (`lo = v + 1`: the plain mean).
    fn first(&self, v: usize, lo: usize) -> Axes {
        if self.links.shared {
            Axes { lo: 0, len: 1 }
        } else {
            Axes {
                lo,
                len: v + 1 - lo,
            }
        }
    }

    fn count(&self, ax: Axes) -> usize {
        self.pow[ax.len]
    }

    /// The state of vehicle `v`'s link in mode `idx` (chain `lo` is the most significant digit).
    fn state(&self, ax: Axes, idx: usize, v: usize) -> usize {
        if self.links.shared {
            idx
        } else {
            (idx / self.pow[ax.lo + ax.len - 1 - v]) % self.s
        }
    }

    /// `Pr(σ)` under the stationary distributions.
    fn prob(&self, ax: Axes, idx: usize) -> f64 {
        let mut p = 1.0;
        let mut rest = idx;
        for t in (0..ax.len).rev() {
            let chain = &self.links.chains[if self.links.shared { 0 } else { ax.lo + t }];
            p *= chain.stationary()[rest % self.s];
            rest /= self.s;
        }
        p
    }

    /// Re-expresses `src` (entries of size `d` per mode of `from`) on the modes of `to`:
    /// chains of `from` before `to.lo` are summed out, chains of `to` after `from`'s last are
    /// independent of the quantity and enter with their stationary probabilities.
    fn project<'s>(&self, from: Axes, to: Axes, src: &'s [f64], d: usize) -> Cow<'s, [f64]> {
        if from == to {
            return Cow::Borrowed(src);
        }
        let h1 = from.lo as isize + from.len as isize - 1;
        let h2 = to.lo as isize + to.len as isize - 1;
        debug_assert!(from.len == 0 || from.lo <= to.lo);
        debug_assert!(h1 <= h2);
        let ov = (h1 - to.lo as isize + 1).max(0) as usize;
        let front = from.len - ov;
        let back = to.len - ov;
        let (nf, no, nb) = (self.pow[front], self.pow[ov], self.pow[back]);
        let first_back = (h2 + 1) as usize - back;
        let weights: Vec<f64> = (0..nb)
            .map(|idx| {
                self.prob(
                    Axes {
                        lo: first_back,
                        len: back,
                    },
                    idx,
                )
            })
            .collect();
        let mut out = vec![0.0; no * nb * d];
        let mut summed = vec![0.0; d];
        for m in 0..no {
            summed.fill(0.0);
            for f in 0..nf {
                let s = &src[(f * no + m) * d..(f * no + m + 1) * d];
                for (a, b) in summed.iter_mut().zip(s) {
                    *a += b;
                }
            }
            for (b, w) in weights.iter().enumerate() {
                let o = &mut out[(m * nb + b) * d..(m * nb + b + 1) * d];
                for (a, x) in o.iter_mut().zip(&summed) {
                    *a = x * w;
                }
            }
        }
        Cow::Owned(out)
    }

    /// One step of every chain of `ax`: `new(σ') = Σ_σ Π_c p_c(σ_c, σ'_c) old(σ)`.
    fn mix(&self, ax: Axes, data: &mut Vec<f64>, d: usize, tmp: &mut Vec<f64>) {
        let count = self.count(ax);
        for t in 0..ax.len {
            let chain = &self.links.chains[if self.links.shared { 0 } else { ax.lo + t }];
            let p = chain.transition();
            let stride = self.pow[ax.len - 1 - t];
            tmp.clear();
            tmp.resize(count * d, 0.0);
            for idx in 0..count {
                let digit = (idx / stride) % self.s;
                let base = idx - digit * stride;
                let src = &data[idx * d..(idx + 1) * d];
                for to in 0..self.s {
                    let w = p[(digit, to)];
                    if w != 0.0 {
                        let o = base + to * stride;
                        for (a, x) in tmp[o * d..(o + 1) * d].iter_mut().zip(src) {
                            *a += w * x;
                        }
                    }
                }
            }
            std::mem::swap(data, tmp);
        }
    }
}

/// The per-mode moments of `e` at one step: blocks `x[a][b-a]` (modes × `n_a n_b`,
/// column-major per mode), first moments `f[v][j]` (`j` = first chain `lo` for per-link
/// chains, `0` for a shared one; modes × `n_v`) and the plain means `E e_v`.
#[derive(Clone)]
struct State {
    x: Vec<Vec<Vec<f64>>>,
    f: Vec<Vec<Vec<f64>>>,
    mean: Vec<Vec<f64>>,
}

/// `X C_y,b'`, `X' C_y,a'` and `C_y,a X C_y,b'` per mode, for every block.
struct Positions {
    pc: Vec<Vec<Vec<f64>>>,
    cp: Vec<Vec<Vec<f64>>>,
    yy: Vec<Vec<Vec<f64>>>,
}

/// The deterministic additive terms at one step: `g_v = B_v μ_vv` and `f_v`.
struct Forcing {
    g: Vec<Vec<f64>>,
    f0: Vec<Vec<f64>>,
}

/// What every block of a step reads of the per-mode means, computed once per step: per
/// vehicle and state the additive part `c = a(s) g + f`, and with a shared chain (where every
/// block carries the same modes) `h(s) = ᾱ(s) E[e 1{s}] + β(s) E[y_prev 1{s}]`,
/// and `w(s) = B (C_v E[e 1{s}] + D_v E[y_prev 1{s}])`.
struct ModeMeans {
    c: Vec<Vec<Vec<f64>>>,
    shared: Option<SharedMeans>,
}

struct SharedMeans {
    h: Vec<Vec<f64>>,
    w: Vec<Vec<f64>>,
}

struct Engine<'a> {
    platoon: &'a Platoon,
    links: &'a MarkovLinks,
    lay: Layout<'a>,
    /// `kv[v][state]`: vehicle `v`'s kernels at that state's arrival rate.
    kv: Vec<Vec<KernelVehicle>>,
    dims: Vec<usize>,
    /// Vehicles handled (a prefix of the platoon).
    n: usize,
}

impl<'a> Engine<'a> {
    fn new(platoon: &'a Platoon, links: &'a MarkovLinks, n: usize) -> Self {
        let kv = (0..n)
            .map(|v| {
                links.arrival[v]
                    .iter()
                    .map(|&a| KernelVehicle::new(platoon.vehicle(v), a))
                    .collect()
            })
            .collect();
        Self {
            platoon,
            links,
            lay: Layout::new(links, n),
            kv,
            dims: (0..n).map(|v| platoon.vehicle(v).n_x()).collect(),
            n,
        }
    }

    fn zero_state(&self) -> State {
        let n = self.n;
        let x = (0..n)
            .map(|a| {
                (a..n)
                    .map(|b| {
                        vec![
                            0.0;
                            self.lay.count(self.lay.block(a, b)) * self.dims[a] * self.dims[b]
                        ]
                    })
                    .collect()
            })
            .collect();
        let f = (0..n)
            .map(|v| {
                let firsts = if self.links.shared { 1 } else { v + 1 };
                (0..firsts)
                    .map(|lo| vec![0.0; self.lay.count(self.lay.first(v, lo)) * self.dims[v]])
                    .collect()
            })
            .collect();
        let mean = self.dims.iter().map(|&d| vec![0.0; d]).collect();
        State { x, f, mean }
    }

    fn positions(&self, st: &State) -> Positions {
        let n = self.n;
        let mut pos = Positions {
            pc: (0..n).map(|a| vec![Vec::new(); n - a]).collect(),
            cp: (0..n).map(|a| vec![Vec::new(); n - a]).collect(),
            yy: (0..n).map(|a| vec![Vec::new(); n - a]).collect(),
        };
        self.refresh_positions(st, &mut pos);
        pos
    }

    /// Recomputes every block's positions into `pos`, rows in parallel, reusing its buffers.
    fn refresh_positions(&self, st: &State, pos: &mut Positions) {
        use rayon::prelude::*;
        let row = |(a, ((pc, cp), yy)): (
            usize,
            ((&mut Vec<Vec<f64>>, &mut Vec<Vec<f64>>), &mut Vec<Vec<f64>>),
        )| {
            for off in 0..pc.len() {
                self.block_position(
                    &st.x[a][off],
                    a,
                    a + off,
                    &mut pc[off],
                    &mut cp[off],
                    &mut yy[off],
                );
            }
        };
        if self.n >= PARALLEL_FROM {
            pos.pc
                .par_iter_mut()
                .zip(pos.cp.par_iter_mut())
                .zip(pos.yy.par_iter_mut())
                .enumerate()
                .for_each(row);
        } else {
            pos.pc
                .iter_mut()
                .zip(pos.cp.iter_mut())
                .zip(pos.yy.iter_mut())
                .enumerate()
                .for_each(row);
        }
    }

    /// [`Engine::block_position`] stored into `pos`.
    fn block_positions(&self, x: &[f64], a: usize, b: usize, pos: &mut Positions) {
        let (pc, cp, yy) = (
            &mut pos.pc[a][b - a],
            &mut pos.cp[a][b - a],
            &mut pos.yy[a][b - a],
        );
        self.block_position(x, a, b, pc, cp, yy);
    }

    /// `X C_y,b'`, `X' C_y,a'` and `C_y,a X C_y,b'` of block `(a,b)`, per mode.
    fn block_position(
        &self,
        x: &[f64],
        a: usize,
        b: usize,
        vpc: &mut Vec<f64>,
        vcp: &mut Vec<f64>,
        vyy: &mut Vec<f64>,
    ) {
        let (na, nb) = (self.dims[a], self.dims[b]);
        let (cya, cyb) = (&self.kv[a][0].c_y, &self.kv[b][0].c_y);
        let modes = x.len() / (na * nb);
        for (v, len) in [
            (&mut *vpc, modes * na),
            (&mut *vcp, modes * nb),
            (&mut *vyy, modes),
        ] {
            v.clear();
            v.resize(len, 0.0);
        }
        for m in 0..modes {
            let xm = &x[m * na * nb..(m + 1) * na * nb];
            for c in 0..nb {
                let col = &xm[c * na..(c + 1) * na];
                let w = cyb[c];
                if w != 0.0 {
                    for r in 0..na {
                        vpc[m * na + r] += col[r] * w;
                    }
                }
                vcp[m * nb + c] = dot(cya, col);
            }
            vyy[m] = dot(&vcp[m * nb..(m + 1) * nb], cyb);
        }
    }

    /// `E[e_v 1{σ}]` on the modes `to` (`to.lo <= v + 1`).
    fn first_on<'s>(&self, st: &'s State, v: usize, to: Axes) -> Cow<'s, [f64]> {
        let d = self.dims[v];
        if self.links.shared {
            return Cow::Borrowed(&st.f[v][0]);
        }
        if to.lo <= v {
            self.lay
                .project(self.lay.first(v, to.lo), to, &st.f[v][to.lo], d)
        } else {
            self.lay
                .project(Axes { lo: to.lo, len: 0 }, to, &st.mean[v], d)
        }
    }

    fn mode_means(&self, st: &State, fo: &Forcing) -> ModeMeans {
        let c = (0..self.n)
            .map(|v| {
                self.kv[v]
                    .iter()
                    .map(|k| {
                        (0..self.dims[v])
                            .map(|r| k.p * fo.g[v][r] + fo.f0[v][r])
                            .collect()
                    })
                    .collect()
            })
            .collect();
        let shared = self.links.shared.then(|| {
            let mut sc = Scratch::default();
            let s = self.lay.s;
            let (mut h, mut w) = (Vec::new(), Vec::new());
            for v in 0..self.n {
                let d = self.dims[v];
                let f = &st.f[v][0];
                let y: Vec<f64> = (0..s)
                    .map(|m| {
                        if v == 0 {
                            0.0
                        } else {
                            let dp = self.dims[v - 1];
                            dot(
                                &self.kv[v - 1][0].c_y,
                                &st.f[v - 1][0][m * dp..(m + 1) * dp],
                            )
                        }
                    })
                    .collect();
                let (mut hv, mut wv) = (vec![0.0; s * d], vec![0.0; s * d]);
                for m in 0..s {
                    let k = &self.kv[v][m];
                    k.mean_step(&f[m * d..(m + 1) * d], y[m], &mut hv[m * d..(m + 1) * d]);
                    k.input_step(
                        &f[m * d..(m + 1) * d],
                        y[m],
                        &mut sc,
                        &mut wv[m * d..(m + 1) * d],
                    );
                }
                h.push(hv);
                w.push(wv);
            }
            SharedMeans { h, w }
        });
        ModeMeans { c, shared }
    }

    /// `E e_v`.
    fn expectation(&self, st: &State, v: usize) -> Vec<f64> {
        if self.links.shared {
            let d = self.dims[v];
            let mut out = vec![0.0; d];
            for chunk in st.f[v][0].chunks(d) {
                for (a, x) in out.iter_mut().zip(chunk) {
                    *a += x;
                }
            }
            out
        } else {
            st.mean[v].clone()
        }
    }

    /// The terms of block `(a,b)` before the chains move that do not involve the block
    /// itself, for every mode.
    fn block_known(
        &self,
        st: &State,
        pos: &Positions,
        fo: &Forcing,
        mm: &ModeMeans,
        a: usize,
        b: usize,
        sc: &mut Scratch,
        out: &mut [f64],
    ) {
        let lay = &self.lay;
        let t = lay.block(a, b);
        let (na, nb) = (self.dims[a], self.dims[b]);
        let d = na * nb;
        let modes = lay.count(t);
        // s = E[e_a y_{b-1} 1σ], r = E[y_{a-1} e_b' 1σ]', yy = E[y_{a-1} y_{b-1} 1σ].
        let s = if b == 0 {
            None
        } else if a < b {
            Some(lay.project(lay.block(a, b - 1), t, &pos.pc[a][b - 1 - a], na))
        } else {
            Some(lay.project(lay.block(a - 1, a), t, &pos.cp[a - 1][1], na))
        };
        let r = (a > 0).then(|| lay.project(lay.block(a - 1, b), t, &pos.cp[a - 1][b - a + 1], nb));
        let yy = (a > 0).then(|| lay.project(lay.block(a - 1, b - 1), t, &pos.yy[a - 1][b - a], 1));
        // Per mode: h_a, h_b (the means' part of the conditional next state) and w_a (the
        // channel input's), from the step's shared means or computed on this block's modes.
        let (h_a, h_b, w_a): (Cow<[f64]>, Cow<[f64]>, Cow<[f64]>) = match &mm.shared {
            Some(sh) => (
                Cow::Borrowed(&sh.h[a]),
                Cow::Borrowed(&sh.h[b]),
                Cow::Borrowed(&sh.w[a]),
            ),
            None => {
                let m_a = self.first_on(st, a, t);
                let m_b = self.first_on(st, b, t);
                let my = |v: usize| -> Vec<f64> {
                    if v == 0 {
                        return vec![0.0; modes];
                    }
                    let e = self.first_on(st, v - 1, t);
                    let dv = self.dims[v - 1];
                    (0..modes)
                        .map(|m| dot(&self.kv[v - 1][0].c_y, &e[m * dv..(m + 1) * dv]))
                        .collect()
                };
                let (my_a, my_b) = (my(a), my(b));
                let (mut ha, mut hb, mut wa) = (
                    vec![0.0; modes * na],
                    vec![0.0; modes * nb],
                    vec![0.0; modes * na],
                );
                for m in 0..modes {
                    let (ka, kb) = (
                        &self.kv[a][lay.state(t, m, a)],
                        &self.kv[b][lay.state(t, m, b)],
                    );
                    let (ra, rb) = (m * na..(m + 1) * na, m * nb..(m + 1) * nb);
                    ka.mean_step(&m_a[ra.clone()], my_a[m], &mut ha[ra.clone()]);
                    kb.mean_step(&m_b[rb.clone()], my_b[m], &mut hb[rb]);
                    if a == b {
                        ka.input_step(&m_a[ra.clone()], my_a[m], sc, &mut wa[ra]);
                    }
                }
                (Cow::Owned(ha), Cow::Owned(hb), Cow::Owned(wa))
            }
        };
        let mut ga = vec![0.0; na];
        for m in 0..modes {
            let (sa, sb) = (lay.state(t, m, a), lay.state(t, m, b));
            let (ka, kb) = (&self.kv[a][sa], &self.kv[b][sb]);
            let q = if a == b { ka.p * (1.0 - ka.p) } else { 0.0 };
            let pr = lay.prob(t, m);
            let o = &mut out[m * d..(m + 1) * d];
            for (x, g) in ga.iter_mut().zip(&fo.g[a]) {
                *x = g * pr;
            }
            known_terms(
                ka,
                kb,
                q,
                s.as_ref().map(|v| &v[m * na..(m + 1) * na]),
                r.as_ref().map(|v| &v[m * nb..(m + 1) * nb]),
                yy.as_ref().map_or(0.0, |v| v[m]),
                &ga,
                &fo.g[b],
                sc,
                o,
            );
            // The per-mode means: h = E[ē' 1σ] without the additive part, c the additive part.
            let (ha, hb) = (&h_a[m * na..(m + 1) * na], &h_b[m * nb..(m + 1) * nb]);
            let (ca, cb) = (&mm.c[a][sa], &mm.c[b][sb]);
            for c in 0..nb {
                let (hbc, cbc) = (hb[c], cb[c]);
                let col = &mut o[c * na..(c + 1) * na];
                for r in 0..na {
                    col[r] += ha[r] * cbc + ca[r] * (hbc + pr * cbc);
                }
            }
            if q != 0.0 {
                // Var(θ) E[z z' 1σ] has the cross terms of w = C_v e + D_v y with g.
                let wa = &w_a[m * na..(m + 1) * na];
                let g = &fo.g[a];
                for c in 0..na {
                    for r in 0..na {
                        o[r + c * na] += q * (wa[r] * g[c] + g[r] * wa[c]);
                    }
                }
            }
        }
    }

    /// `α_a X α_b' + q B C_v X C_v' B'` per mode, before the chains move.
    fn block_self(&self, x: &[f64], a: usize, b: usize, sc: &mut Scratch) -> Vec<f64> {
        let mut out = Vec::new();
        self.block_self_into(x, a, b, sc, &mut out);
        out
    }

    /// [`Engine::block_self`] into `out` (resized).
    fn block_self_into(&self, x: &[f64], a: usize, b: usize, sc: &mut Scratch, out: &mut Vec<f64>) {
        let lay = &self.lay;
        let t = lay.block(a, b);
        let d = self.dims[a] * self.dims[b];
        out.clear();
        out.resize(x.len(), 0.0);
        for m in 0..lay.count(t) {
            let (ka, kb) = (
                &self.kv[a][lay.state(t, m, a)],
                &self.kv[b][lay.state(t, m, b)],
            );
            let q = if a == b { ka.p * (1.0 - ka.p) } else { 0.0 };
            self_terms(
                ka,
                kb,
                q,
                &x[m * d..(m + 1) * d],
                sc,
                &mut out[m * d..(m + 1) * d],
            );
        }
    }

    /// The additive part of first moment `(v, lo)` before the chains move.
    fn first_known(&self, st: &State, fo: &Forcing, v: usize, lo: usize) -> Vec<f64> {
        let lay = &self.lay;
        let t = lay.first(v, lo);
        let dv = self.dims[v];
        let modes = lay.count(t);
        let e_prev = (v > 0).then(|| self.first_on(st, v - 1, t));
        let mut out = vec![0.0; modes * dv];
        for m in 0..modes {
            let k = &self.kv[v][lay.state(t, m, v)];
            let y = e_prev.as_ref().map_or(0.0, |e| {
                dot(
                    &self.kv[v - 1][0].c_y,
                    &e[m * self.dims[v - 1]..(m + 1) * self.dims[v - 1]],
                )
            });
            let pr = lay.prob(t, m);
            let o = &mut out[m * dv..(m + 1) * dv];
            for r in 0..dv {
                o[r] = k.p * k.bdv_at(r) * y + pr * (k.p * fo.g[v][r] + fo.f0[v][r]);
            }
        }
        out
    }

    /// `α_v m` per mode.
    fn first_self(&self, f: &[f64], v: usize, lo: usize) -> Vec<f64> {
        let lay = &self.lay;
        let t = lay.first(v, lo);
        let dv = self.dims[v];
        let mut out = vec![0.0; f.len()];
        for m in 0..lay.count(t) {
            let k = &self.kv[v][lay.state(t, m, v)];
            k.mean_step(
                &f[m * dv..(m + 1) * dv],
                0.0,
                &mut out[m * dv..(m + 1) * dv],
            );
        }
        out
    }

    /// The moments at `k+1` (into `next`) from those at `k`, their positions `pos` and the
    /// additive terms at `k`.
    /// Every block reads only the moments at `k`, so rows of blocks are computed in parallel
    /// (the same code on the same inputs: the numbers do not depend on the thread count), into
    /// the buffers of `next`.
    fn step(&self, st: &State, fo: &Forcing, pos: &Positions, next: &mut State) {
        use rayon::prelude::*;
        let mm = self.mode_means(st, fo);
        let row = |sc: &mut (Scratch, Vec<f64>), (a, out): (usize, &mut Vec<Vec<f64>>)| {
            let (sc, tmp) = sc;
            for (off, out) in out.iter_mut().enumerate() {
                let b = a + off;
                self.block_self_into(&st.x[a][off], a, b, sc, out);
                self.block_known(st, pos, fo, &mm, a, b, sc, out);
                self.lay
                    .mix(self.lay.block(a, b), out, self.dims[a] * self.dims[b], tmp);
                if a == b {
                    symmetrise(out, self.dims[a]);
                }
            }
        };
        let init = || (Scratch::default(), Vec::new());
        if self.n >= PARALLEL_FROM {
            next.x.par_iter_mut().enumerate().for_each_init(init, row);
        } else {
            let mut sc = init();
            next.x.iter_mut().enumerate().for_each(|r| row(&mut sc, r));
        }
        let mut tmp = Vec::new();
        for v in 0..self.n {
            for lo in 0..st.f[v].len() {
                let mut out = self.first_self(&st.f[v][lo], v, lo);
                for (o, k) in out.iter_mut().zip(self.first_known(st, fo, v, lo)) {
                    *o += k;
                }
                self.lay
                    .mix(self.lay.first(v, lo), &mut out, self.dims[v], &mut tmp);
                next.f[v][lo] = out;
            }
        }
        self.refresh_means(next);
    }

    fn refresh_means(&self, st: &mut State) {
        if !self.links.shared {
            for v in 0..self.n {
                let d = self.dims[v];
                let mut m = vec![0.0; d];
                for chunk in st.f[v][v].chunks(d) {
                    for (a, x) in m.iter_mut().zip(chunk) {
                        *a += x;
                    }
                }
                st.mean[v] = m;
            }
        }
    }

    /// `Var ζ_i` from the moments of `e` (whose mean is zero up to round-off, subtracted),
    /// the size of the terms it sums ([`crate::moments::Point::variance_scale`]), and the
    /// standard deviations' part of [`crate::moments::Point::mean_scale`],
    /// `|C_ζ| sd x_i + |D_ζ| sd y_{i-1}`.
    fn zeta_variance(&self, st: &State, pos: &Positions, i: usize) -> (f64, f64, f64) {
        let f = self.platoon.vehicle(i);
        let n = self.dims[i];
        let cz: Vec<f64> = f.c_zeta.iter().copied().collect();
        let sum = |v: &[f64], d: usize| -> Vec<f64> {
            let mut out = vec![0.0; d];
            for chunk in v.chunks(d) {
                for (a, x) in out.iter_mut().zip(chunk) {
                    *a += x;
                }
            }
            out
        };
        let p = sum(&st.x[i][0], n * n);
        let (mut second, mut scale, mut sd) = (0.0, 0.0, 0.0);
        for c in 0..n {
            second += cz[c] * dot(&cz, &p[c * n..(c + 1) * n]);
            for r in 0..n {
                scale += (cz[c] * p[c * n + r] * cz[r]).abs();
            }
            sd += cz[c].abs() * p[c * n + c].max(0.0).sqrt();
        }
        let mut mean = dot(&cz, &self.expectation(st, i));
        if i > 0 {
            let s = sum(&pos.cp[i - 1][1], n);
            let yy: f64 = pos.yy[i - 1][0].iter().sum();
            second += 2.0 * f.d_zeta * dot(&cz, &s) + f.d_zeta * f.d_zeta * yy;
            scale +=
                2.0 * f.d_zeta.abs() * cz.iter().zip(&s).map(|(a, b)| (a * b).abs()).sum::<f64>()
                    + f.d_zeta * f.d_zeta * yy.abs();
            sd += f.d_zeta.abs() * yy.max(0.0).sqrt();
            mean += f.d_zeta * dot(&self.kv[i - 1][0].c_y, &self.expectation(st, i - 1));
        }
        ((second - mean * mean).max(0.0), scale + mean * mean, sd)
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Makes each mode's `n x n` block exactly symmetric.
fn symmetrise(x: &mut [f64], n: usize) {
    for m in x.chunks_mut(n * n) {
        for c in 0..n {
            for r in c + 1..n {
                let v = 0.5 * (m[r + c * n] + m[c + r * n]);
                m[r + c * n] = v;
                m[c + r * n] = v;
            }
        }
    }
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

/// Corollary 1 for Markov-modulated links, for a leader that converges to a ramp of slope
/// `m0`: the mean from the cascade's Taylor coefficients, the variance as the fixed point of
/// the deviation's moments with the additive terms at their limits, block by block in
/// lexicographic order (per-link chains: for the vehicles within [`MAX_BLOCK_MODES`];
/// `Stationary::variance_limited_from` says where that stops).
pub fn stationary(
    platoon: &Platoon,
    links: &MarkovLinks,
    analysis: &Analysis,
    m0: f64,
    budget: &StationaryBudget,
) -> Stationary {
    let n = platoon.len();
    let rows = cascade_rows(platoon, links);
    let mut mean = vec![None; n];
    let mut mean_v = vec![None; n];
    let limit = |row: &CascadeRow| -> Option<f64> {
        match row.zeros {
            ZeroCount::Exact(1) => row.slope.map(|s| m0 * s),
            z if z.value().unwrap_or(0) >= 2 => Some(0.0),
            _ => None,
        }
    };
    // Per vehicle and state, the limit of E[v 1{s}] (None where it does not settle).
    let mut v_hat: Vec<Option<Vec<Vec<f64>>>> = vec![None; n];
    for i in 0..n {
        if analysis.verdicts[i].mean == Decision::Holds {
            mean[i] = limit(&rows[i].0);
        }
        let hat: Option<Vec<Vec<f64>>> = rows[i]
            .1
            .iter()
            .map(|comps| comps.iter().map(limit).collect::<Option<Vec<f64>>>())
            .collect();
        if let Some(h) = &hat {
            let nv = platoon.vehicle(i).n_v();
            mean_v[i] = Some(DVector::from_fn(nv, |c, _| h.iter().map(|st| st[c]).sum()));
        }
        v_hat[i] = hat;
    }
    let n_var = analysis
        .verdicts
        .iter()
        .zip(&v_hat)
        .take_while(|(v, h)| v.variance == Decision::Holds && h.is_some())
        .count();
    let exact = max_exact_vehicles(links).min(n);
    let count = n_var.min(exact);
    let target = count.min(budget.vehicles);
    let mut variance = vec![None; n];
    // The fixed point is solved for the first `k` vehicles at once; within the time budget,
    // `k` grows from a first 32 to what the time of the last solve says fits (the cost grows
    // as `k²` pair blocks), so the budget is kept to about twice its length.
    let started = std::time::Instant::now();
    let mut k = target.min(32);
    let mut done = 0;
    let mut per_block = 0.0;
    while k > done {
        let t0 = std::time::Instant::now();
        if let Some(v) = stationary_variances(platoon, links, &v_hat, k) {
            for (i, x) in v.into_iter().enumerate() {
                variance[i] = Some(x);
            }
        }
        done = k;
        per_block = t0.elapsed().as_secs_f64() / (k * (k + 1) / 2) as f64;
        let left = budget.seconds - started.elapsed().as_secs_f64();
        if k == target || left <= 0.0 {
            break;
        }
        let fits = (2.0 * left / per_block.max(1e-12)).sqrt() as usize;
        k = target.min(fits.max(k));
    }
    let pairs = |k: usize| (k * (k + 1) / 2) as f64;
    let variance_limit = if count < n_var {
        Some(VarianceLimit {
            from: count,
            reason: LimitReason::MarkovModes,
        })
    } else if done < n_var {
        Some(VarianceLimit {
            from: done,
            reason: LimitReason::Budget {
                estimated_seconds: (pairs(n_var) - pairs(done)) * per_block,
            },
        })
    } else {
        None
    };
    Stationary {
        mean,
        variance,
        mean_v,
        variance_limit,
    }
}

/// The stationary variances of the first `count` vehicles (each must converge, with a settling
/// mean channel input `v_hat`).
fn stationary_variances(
    platoon: &Platoon,
    links: &MarkovLinks,
    v_hat: &[Option<Vec<Vec<f64>>>],
    count: usize,
) -> Option<Vec<f64>> {
    let eng = Engine::new(platoon, links, count);
    // The additive terms at their limits: g = B Σ_s v̂(s), f = -Σ_s a(s) B v̂(s).
    let mut fo = Forcing {
        g: Vec::new(),
        f0: Vec::new(),
    };
    for v in 0..count {
        let f = platoon.vehicle(v);
        let hat = v_hat[v].as_ref().expect("checked by the caller");
        let bv = |x: &[f64]| (&f.b * DVector::from_column_slice(x)).as_slice().to_vec();
        let total: Vec<f64> = (0..f.n_v())
            .map(|c| hat.iter().map(|st| st[c]).sum())
            .collect();
        fo.g.push(bv(&total));
        let mut f0 = vec![0.0; f.n_x()];
        for (st, h) in hat.iter().enumerate() {
            let a = links.arrival[v][st];
            for (x, y) in f0.iter_mut().zip(bv(h)) {
                *x -= a * y;
            }
        }
        fo.f0.push(f0);
    }
    let st = eng.solve_stationary(&fo, &vehicle_ids(platoon, links))?;
    let pos = eng.positions(&st);
    Some(
        (0..count)
            .map(|i| eng.zeta_variance(&st, &pos, i).0)
            .collect(),
    )
}

impl Engine<'_> {
    /// The fixed point of [`Engine::step`] with constant additive terms, solved one first
    /// moment and one block at a time in the order the string reads them.
    fn solve_stationary(&self, fo: &Forcing, ids: &[usize]) -> Option<State> {
        let mut st = self.zero_state();
        let mut sc = Scratch::default();
        let mut tmp = Vec::new();
        let mut cache: HashMap<Vec<usize>, nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>> =
            HashMap::new();
        for v in 0..self.n {
            for lo in 0..st.f[v].len() {
                let mut rhs = self.first_known(&st, fo, v, lo);
                let ax = self.lay.first(v, lo);
                self.lay.mix(ax, &mut rhs, self.dims[v], &mut tmp);
                let key = if self.links.shared {
                    vec![0, ids[v]]
                } else {
                    [vec![0], ids[lo..=v].to_vec()].concat()
                };
                let op = |x: &[f64], tmp: &mut Vec<f64>| {
                    let mut out = self.first_self(x, v, lo);
                    self.lay.mix(ax, &mut out, self.dims[v], tmp);
                    out
                };
                st.f[v][lo] = fixed_point(&op, &rhs, key, &mut cache, &mut tmp)?;
            }
            self.refresh_means(&mut st);
        }
        let mut pos = self.positions(&st);
        let mm = self.mode_means(&st, fo);
        for a in 0..self.n {
            for b in a..self.n {
                let ax = self.lay.block(a, b);
                let d = self.dims[a] * self.dims[b];
                let mut rhs = vec![0.0; st.x[a][b - a].len()];
                self.block_known(&st, &pos, fo, &mm, a, b, &mut sc, &mut rhs);
                self.lay.mix(ax, &mut rhs, d, &mut tmp);
                // The operator depends on the two vehicles and the chains between them.
                let key = if self.links.shared {
                    vec![1, (a == b) as usize, ids[a], ids[b]]
                } else {
                    [vec![1, (a == b) as usize], ids[a..=b].to_vec()].concat()
                };
                let op = |x: &[f64], tmp: &mut Vec<f64>| {
                    let mut sc = Scratch::default();
                    let mut out = self.block_self(x, a, b, &mut sc);
                    self.lay.mix(ax, &mut out, d, tmp);
                    out
                };
                let mut x = fixed_point(&op, &rhs, key, &mut cache, &mut tmp)?;
                if a == b {
                    symmetrise(&mut x, self.dims[a]);
                }
                self.block_positions(&x, a, b, &mut pos);
                st.x[a][b - a] = x;
            }
        }
        Some(st)
    }
}

/// `x = L x + rhs` for the linear map `op = L` (spectral radius below 1): directly by LU of
/// `I - L` (cached by `key`: the same vehicles give the same `L`) for small sizes, else by
/// iteration to a relative change of 1e-15.
fn fixed_point(
    op: &dyn Fn(&[f64], &mut Vec<f64>) -> Vec<f64>,
    rhs: &[f64],
    key: Vec<usize>,
    cache: &mut HashMap<Vec<usize>, nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>>,
    tmp: &mut Vec<f64>,
) -> Option<Vec<f64>> {
    let m = rhs.len();
    if m <= DIRECT_MAX {
        if !cache.contains_key(&key) {
            let mut l = DMatrix::identity(m, m);
            let mut e = vec![0.0; m];
            for j in 0..m {
                e[j] = 1.0;
                let col = op(&e, tmp);
                e[j] = 0.0;
                for i in 0..m {
                    l[(i, j)] -= col[i];
                }
            }
            cache.insert(key.clone(), l.lu());
        }
        let sol = cache[&key].solve(&DVector::from_column_slice(rhs))?;
        return Some(sol.as_slice().to_vec());
    }
    let mut x = rhs.to_vec();
    for _ in 0..1_000_000 {
        let mut next = op(&x, tmp);
        for (a, b) in next.iter_mut().zip(rhs) {
            *a += b;
        }
        let change = next
            .iter()
            .zip(&x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let size = next.iter().map(|a| a.abs()).fold(0.0, f64::max);
        x = next;
        if change <= 1e-15 * size || size == 0.0 {
            return Some(x);
        }
    }
    None
}
