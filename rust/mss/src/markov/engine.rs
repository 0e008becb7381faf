//! The stepping engine of the deviation's moments: the per-mode moments at one step
//! ([`State`]: the pair blocks, the first moments and the plain means), their positions
//! ([`Positions`]), the additive terms ([`Forcing`]) and the per-mode means a step reads
//! ([`ModeMeans`]), and [`Engine`], which steps them all one step of the chains with the
//! kernels of [`crate::blocks`] and reads `Var ζ_i` from them.

use super::layout::{Axes, Layout};
use crate::blocks::{known_terms, self_terms, KernelVehicle, Scratch};
use crate::platoon::Platoon;
use platoon_channel::MarkovLinks;
use std::borrow::Cow;

/// Platoon length from which rows of blocks are stepped on several threads.
const PARALLEL_FROM: usize = 16;
/// The per-mode moments of `e` at one step: blocks `x[a][b-a]` (modes × `n_a n_b`,
/// column-major per mode), first moments `f[v][j]` (`j` = first chain `lo` for per-link
/// chains, `0` for a shared one; modes × `n_v`) and the plain means `E e_v`.
#[derive(Clone)]
pub(super) struct State {
    pub(super) x: Vec<Vec<Vec<f64>>>,
    pub(super) f: Vec<Vec<Vec<f64>>>,
    mean: Vec<Vec<f64>>,
}

/// `X C_y,b'`, `X' C_y,a'` and `C_y,a X C_y,b'` per mode, for every block.
pub(super) struct Positions {
    pc: Vec<Vec<Vec<f64>>>,
    cp: Vec<Vec<Vec<f64>>>,
    yy: Vec<Vec<Vec<f64>>>,
}

/// The deterministic additive terms at one step: `g_v = B_v μ_vv` and `f_v`.
pub(super) struct Forcing {
    pub(super) g: Vec<Vec<f64>>,
    pub(super) f0: Vec<Vec<f64>>,
}

/// What every block of a step reads of the per-mode means, computed once per step: per
/// vehicle and state the additive part `c = a(s) g + f`, and with a shared chain (where every
/// block carries the same modes) `h(s) = ᾱ(s) E[e 1{s}] + β(s) E[y_prev 1{s}]`,
/// and `w(s) = B (C_v E[e 1{s}] + D_v E[y_prev 1{s}])`.
pub(super) struct ModeMeans {
    c: Vec<Vec<Vec<f64>>>,
    shared: Option<SharedMeans>,
}

struct SharedMeans {
    h: Vec<Vec<f64>>,
    w: Vec<Vec<f64>>,
}

pub(super) struct Engine<'a> {
    platoon: &'a Platoon,
    pub(super) links: &'a MarkovLinks,
    pub(super) lay: Layout<'a>,
    /// `kv[v][state]`: vehicle `v`'s kernels at that state's arrival rate.
    pub(super) kv: Vec<Vec<KernelVehicle>>,
    pub(super) dims: Vec<usize>,
    /// Vehicles handled (a prefix of the platoon).
    pub(super) n: usize,
}

impl<'a> Engine<'a> {
    pub(super) fn new(platoon: &'a Platoon, links: &'a MarkovLinks, n: usize) -> Self {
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

    pub(super) fn zero_state(&self) -> State {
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

    pub(super) fn positions(&self, st: &State) -> Positions {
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
    pub(super) fn refresh_positions(&self, st: &State, pos: &mut Positions) {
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
    pub(super) fn block_positions(&self, x: &[f64], a: usize, b: usize, pos: &mut Positions) {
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

    pub(super) fn mode_means(&self, st: &State, fo: &Forcing) -> ModeMeans {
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
    pub(super) fn block_known(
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
    pub(super) fn block_self(&self, x: &[f64], a: usize, b: usize, sc: &mut Scratch) -> Vec<f64> {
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
    pub(super) fn first_known(&self, st: &State, fo: &Forcing, v: usize, lo: usize) -> Vec<f64> {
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
    pub(super) fn first_self(&self, f: &[f64], v: usize, lo: usize) -> Vec<f64> {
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
    pub(super) fn step(&self, st: &State, fo: &Forcing, pos: &Positions, next: &mut State) {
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

    pub(super) fn refresh_means(&self, st: &mut State) {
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
    pub(super) fn zeta_variance(&self, st: &State, pos: &Positions, i: usize) -> (f64, f64, f64) {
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

pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Makes each mode's `n x n` block exactly symmetric.
pub(super) fn symmetrise(x: &mut [f64], n: usize) {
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
