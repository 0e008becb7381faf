//! The mode layout of the pair blocks: which chains' joint state a quantity is tracked over
//! ([`Axes`]: the states of chains `lo..lo+len` for per-link chains, the shared chain's state
//! otherwise), and [`Layout`], which indexes those modes, gives their stationary
//! probabilities, re-expresses a quantity on the modes of another block and moves the chains
//! one step.

use platoon_channel::MarkovLinks;
use std::borrow::Cow;

/// The modes a quantity is tracked over: the states of chains `lo..lo+len` (per-link), or
/// the shared chain's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Axes {
    pub(super) lo: usize,
    pub(super) len: usize,
}

pub(super) struct Layout<'a> {
    links: &'a MarkovLinks,
    pub(super) s: usize,
    pow: Vec<usize>,
}

impl<'a> Layout<'a> {
    pub(super) fn new(links: &'a MarkovLinks, n: usize) -> Self {
        let s = links.chains[0].states();
        let pow = (0..=n + 1).map(|k| s.pow(k as u32)).collect();
        Self { links, s, pow }
    }

    pub(super) fn block(&self, a: usize, b: usize) -> Axes {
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
    pub(super) fn first(&self, v: usize, lo: usize) -> Axes {
        if self.links.shared {
            Axes { lo: 0, len: 1 }
        } else {
            Axes {
                lo,
                len: v + 1 - lo,
            }
        }
    }

    pub(super) fn count(&self, ax: Axes) -> usize {
        self.pow[ax.len]
    }

    /// The state of vehicle `v`'s link in mode `idx` (chain `lo` is the most significant digit).
    pub(super) fn state(&self, ax: Axes, idx: usize, v: usize) -> usize {
        if self.links.shared {
            idx
        } else {
            (idx / self.pow[ax.lo + ax.len - 1 - v]) % self.s
        }
    }

    /// `Pr(σ)` under the stationary distributions.
    pub(super) fn prob(&self, ax: Axes, idx: usize) -> f64 {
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
    pub(super) fn project<'s>(
        &self,
        from: Axes,
        to: Axes,
        src: &'s [f64],
        d: usize,
    ) -> Cow<'s, [f64]> {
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
    pub(super) fn mix(&self, ax: Axes, data: &mut Vec<f64>, d: usize, tmp: &mut Vec<f64>) {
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
