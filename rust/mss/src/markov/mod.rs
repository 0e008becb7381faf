//! Bursty links: the platoon over Markov-modulated packet loss is a Markov jump linear system
//! (MJLS). The theory is Costa, Fragoso and Marques, *Discrete-Time Markov Jump Linear
//! Systems* (Springer 2005), chapter 3; `docs/markov.md` has the derivations.
//!
//! With the chain state `s(k)` of a link, the vehicle's loop is
//! `x_i(k+1) = (A_i + θ_i B_i C_vi) x_i + θ_i B_i D_vi y_{i-1}` with `θ_i ~ Bernoulli(a_i(s))`
//! given the state. Per-mode moments `q(s) = E[x 1{s(k)=s}]` evolve by
//!
//! ```text
//! Λ1_i = (P' ⊗ I) diag_s(A_i + a_i(s) B_i C_vi)                             first moment
//! Λ2_i = (P' ⊗ I) diag_s(ᾱ_i(s) ⊗ ᾱ_i(s) + a_i(s)(1-a_i(s)) (B_i C_vi ⊗ B_i C_vi))   second
//! ```
//!
//! and the structure of the paper carries over (NOTES.md, `docs/markov.md`): the second-moment
//! operator of the whole platoon is block triangular over vehicle pairs, a pair block's radius
//! is at most the larger of its two diagonal ones (per-link chains: `ρ(Λ1_a) ρ(Λ1_b)`, since
//! the pair operator is a Kronecker product), so
//! `ρ(Λ) = max_i ρ(Λ2_i)` and `ρ(Λ_mean) = max_i ρ(Λ1_i)`, for independent per-link chains
//! and for one shared chain alike. The verdict costs `O(N)`.
//!
//! * mean: `ρ(Λ1_j) < 1` for `j <= i`, and row `i` of the exact mean transfer function
//!   `M_11(z)` of the per-mode first-moment cascade ([`cascade_rows`]) has a zero at 1;
//! * variance: also `ρ(Λ2_j) < 1` and, for every lossy link `j <= i`, the mean channel input
//!   in every state, `E[v_j 1{s_j = s}]`, settles: its row of `M_21(z)` has a zero at 1. The
//!   deviation from the mean is then a Markov jump system driven by bounded terms
//!   ([`moments`]), which converges in mean square exactly when `ρ(Λ2) < 1`.

pub mod dense;
mod engine;
mod layout;
mod limit;
pub mod moments;

use crate::conditions::{combine, Analysis, Row, VehicleConditions, Wording};
use crate::platoon::Platoon;
use crate::spectral::{
    fourth_moment_operator, second_moment_operator_sym, spectral_radius, NoConvergence,
};
use crate::vehicle::VehicleModel;
use crate::zeros::{factor_i_minus, ZeroCount, ZERO_TOL};
use nalgebra::{DMatrix, DVector, RowDVector};
use platoon_channel::{MarkovChain, MarkovLinks};

pub use limit::stationary;
pub use moments::{check_exact, predict_each, MarkovError};

/// `Λ1 = (P' ⊗ I) diag_s(A + a(s) B C_v)`, coordinates `q(s)` stacked by state.
pub fn first_moment_operator(
    f: &VehicleModel,
    chain: &MarkovChain,
    arrival: &[f64],
) -> DMatrix<f64> {
    let (n, s) = (f.n_x(), chain.states());
    let p = chain.transition();
    let mut op = DMatrix::zeros(n * s, n * s);
    for from in 0..s {
        let alpha = f.alpha(arrival[from]);
        for to in 0..s {
            let w = p[(from, to)];
            if w != 0.0 {
                op.view_mut((to * n, from * n), (n, n))
                    .copy_from(&(&alpha * w));
            }
        }
    }
    op
}

/// `Λ2` on per-mode symmetric matrices ([`second_moment_operator_sym`] coordinates, stacked
/// by state). It maps the per-mode semidefinite cone into itself, so its spectral radius is
/// that of the full Kronecker form (checked in the tests).
pub fn second_moment_operator(
    f: &VehicleModel,
    chain: &MarkovChain,
    arrival: &[f64],
) -> DMatrix<f64> {
    let s = chain.states();
    let bcv = &f.b * &f.c_v;
    let blocks: Vec<DMatrix<f64>> = arrival
        .iter()
        .map(|&a| second_moment_operator_sym(&f.alpha(a), &bcv, a * (1.0 - a)))
        .collect();
    mix_blocks(chain, &blocks, s)
}

/// `(P' ⊗ I) diag(blocks)`.
fn mix_blocks(chain: &MarkovChain, blocks: &[DMatrix<f64>], s: usize) -> DMatrix<f64> {
    let m = blocks[0].nrows();
    let p = chain.transition();
    let mut op = DMatrix::zeros(m * s, m * s);
    for from in 0..s {
        for to in 0..s {
            let w = p[(from, to)];
            if w != 0.0 {
                op.view_mut((to * m, from * m), (m, m))
                    .copy_from(&(&blocks[from] * w));
            }
        }
    }
    op
}

/// `ρ(Λ1_i)` and `ρ(Λ2_i)` of one vehicle on its link's chain.
pub fn radii(
    f: &VehicleModel,
    chain: &MarkovChain,
    arrival: &[f64],
) -> (Result<f64, NoConvergence>, Result<f64, NoConvergence>) {
    (
        spectral_radius(&first_moment_operator(f, chain, arrival)),
        spectral_radius(&second_moment_operator(f, chain, arrival)),
    )
}

/// The input of the per-mode first moment from a mode-independent predecessor position:
/// `b̃ = (P' ⊗ I) [π_s a(s) B D_v]_s`.
fn mean_input(f: &VehicleModel, chain: &MarkovChain, arrival: &[f64]) -> DVector<f64> {
    let (n, s) = (f.n_x(), chain.states());
    let bdv = &f.b * &f.d_v;
    let pi = chain.stationary();
    let p = chain.transition();
    let mut out = DVector::zeros(n * s);
    for from in 0..s {
        for to in 0..s {
            let w = p[(from, to)] * pi[from] * arrival[from];
            if w != 0.0 {
                let mut v = out.rows_mut(to * n, n);
                v += &bdv * w;
            }
        }
    }
    out
}

/// `c (1' ⊗ I)`: a row read from the sum of the per-mode moments.
fn summed(c: &RowDVector<f64>, s: usize) -> RowDVector<f64> {
    let n = c.len();
    RowDVector::from_fn(n * s, |_, j| c[j % n])
}

/// The per-vehicle conditions on the link's chain, for a predecessor position that does not
/// depend on this link's state: `ρ(Λ1_i)`, `ρ(Λ2_i)`, and `M_a`, `T̄` and the per-mode `M_b`
/// (the mean channel input in each state; zeros: the fewest over states and components,
/// value: summed over states) of the per-mode first moment. Exact per link for independent
/// chains; with a shared chain the string couples the modes, and the verdict reads the exact
/// rows of [`cascade_rows`] instead.
pub fn vehicle_conditions_markov(
    f: &VehicleModel,
    chain: &MarkovChain,
    arrival: &[f64],
) -> VehicleConditions {
    let (n, s) = (f.n_x(), chain.states());
    let lam = first_moment_operator(f, chain, arrival);
    let r1 = spectral_radius(&lam);
    let r2 = spectral_radius(&second_moment_operator(f, chain, arrival));
    let orders = 2 * n * s + 2;
    // w[k] = (I - Λ1)^-(k+1) b̃.
    let w: Option<Vec<DVector<f64>>> = factor_i_minus(&lam).and_then(|lu| {
        let mut out = Vec::with_capacity(orders + 1);
        let mut v = mean_input(f, chain, arrival);
        for _ in 0..=orders {
            v = lu.solve(&v)?;
            out.push(v.clone());
        }
        Some(out)
    });
    let row = |c: &RowDVector<f64>, d: f64| match &w {
        None => (None, ZeroCount::PoleAtOne),
        Some(w) => {
            let r = zero_row(&|k| dot_scale(c, &w[k]), d, orders);
            (r.at_1, r.zeros)
        }
    };
    let (ma_at_1, ma_zeros) = row(&summed(&f.c_zeta, s), f.d_zeta);
    let (tbar_at_1, tbar_zeros) = row(&summed(&f.c_y, s), 0.0);
    let mut mb_at_1 = vec![Some(0.0); f.n_v()];
    let mut mb_zeros: Option<ZeroCount> = None;
    for state in 0..s {
        for comp in 0..f.n_v() {
            let mut c = RowDVector::zeros(n * s);
            c.columns_mut(state * n, n).copy_from(&f.c_v.row(comp));
            let (m, z) = row(&c, f.d_v[comp] * chain.stationary()[state]);
            mb_at_1[comp] = mb_at_1[comp].zip(m).map(|(a, b)| a + b);
            mb_zeros = Some(mb_zeros.map_or(z, |acc| acc.min(z)));
        }
    }
    VehicleConditions {
        rho_alpha: r1.ok(),
        rho_second_moment: r2.ok(),
        rho_ideal: spectral_radius(&(&f.a + &f.b * &f.c_v)).ok(),
        ma_at_1,
        mb_at_1,
        ma_zeros,
        mb_zeros: mb_zeros.unwrap_or(ZeroCount::AtLeast(usize::MAX / 4)),
        tbar_at_1,
        tbar_zeros,
    }
}

/// How the reasons name the Markov operators.
const MARKOV_WORDING: Wording = Wording {
    mean_radius: "rho(Lambda1_i) (per-mode first moment)",
    variance_radius: "rho(Lambda2_i) (per-mode second moment)",
};

/// The MSS verdict of the Markov jump linear system (module docs).
pub fn analyze(platoon: &Platoon, links: &MarkovLinks) -> Analysis {
    let ids = vehicle_ids(platoon, links);
    let vehicles = by_id(&ids, &|i| {
        vehicle_conditions_markov(platoon.vehicle(i), links.chain_of(i), &links.arrival[i])
    });
    let rows = cascade_rows(platoon, links)
        .into_iter()
        .map(|(zeta, inputs)| {
            // M_21: every state's mean channel input must settle; reported summed over states.
            let comps = inputs[0].len();
            let m21_at_1 = (0..comps)
                .map(|c| inputs.iter().map(|st| st[c].at_1).sum::<Option<f64>>())
                .collect();
            let m21_zeros = inputs
                .iter()
                .flatten()
                .map(|r| r.zeros)
                .reduce(ZeroCount::min)
                .unwrap_or(ZeroCount::AtLeast(usize::MAX / 4));
            Row {
                m11_zeros: zeta.zeros,
                m11_at_1: zeta.at_1,
                m21_zeros,
                m21_at_1,
            }
        })
        .collect();
    combine(platoon, vehicles, rows, &MARKOV_WORDING)
}

/// Growth rate of the fourth moment of each vehicle's own loop on its chain:
/// `ρ((P' ⊗ I) diag_s E[M_θ^{⊗4} | s])`.
pub fn fourth_moment_radii(platoon: &Platoon, links: &MarkovLinks) -> Vec<Option<f64>> {
    let ids = vehicle_ids(platoon, links);
    by_id(&ids, &|i| {
        let f = platoon.vehicle(i);
        let m1 = &f.a + &f.b * &f.c_v;
        let chain = links.chain_of(i);
        let blocks: Vec<DMatrix<f64>> = links.arrival[i]
            .iter()
            .map(|&a| fourth_moment_operator(&f.a, &m1, a))
            .collect();
        spectral_radius(&mix_blocks(chain, &blocks, chain.states())).ok()
    })
}

/// Vehicles with the same loop, chain and arrival probabilities share an id.
pub(crate) fn vehicle_ids(platoon: &Platoon, links: &MarkovLinks) -> Vec<usize> {
    let mut seen: std::collections::HashMap<Vec<u64>, usize> = Default::default();
    (0..platoon.len())
        .map(|i| {
            let mut key = vec![platoon.model_id(i) as u64];
            key.extend(links.arrival[i].iter().map(|x| x.to_bits()));
            key.extend(links.chain_of(i).transition().iter().map(|x| x.to_bits()));
            let next = seen.len();
            *seen.entry(key).or_insert(next)
        })
        .collect()
}

/// `f(i)` once per id (in parallel), spread to every vehicle.
pub(crate) fn by_id<T: Clone + Send>(ids: &[usize], f: &(dyn Fn(usize) -> T + Sync)) -> Vec<T> {
    use rayon::prelude::*;
    let count = ids.iter().max().map_or(0, |m| m + 1);
    let mut first = vec![usize::MAX; count];
    for (i, &id) in ids.iter().enumerate() {
        if first[id] == usize::MAX {
            first[id] = i;
        }
    }
    let per: Vec<T> = first.par_iter().map(|&i| f(i)).collect();
    ids.iter().map(|&id| per[id].clone()).collect()
}

/// A row of a transfer function from `y_0` of the per-mode first-moment cascade: its value
/// at 1, the zeros there, and the Taylor coefficient of order 1 (`M'(1)`: the stationary
/// value is `m_0 M'(1)` for a ramp of slope `m_0` when there is exactly one zero).
#[derive(Debug, Clone, PartialEq)]
pub struct CascadeRow {
    pub at_1: Option<f64>,
    pub zeros: ZeroCount,
    pub slope: Option<f64>,
}

/// `(I - Λ)^-(k+1) b` for `k = 0..orders`, block by block, for the block-bidiagonal per-mode
/// first-moment cascade `q_i(k+1) = Λ1_i q_i + K_i q_{i-1}` (`K_i` reads `E y_{i-1}` for
/// per-link chains, independent of link `i`'s, and `E[y_{i-1} 1{s}]` mode by mode for a shared
/// chain), with the leader entering vehicle 1 as `b`. `(I - Λ)^-1` is applied by block
/// forward substitution.
pub(crate) struct Cascade {
    /// `w[k][i]`: block `i` of `(I - Λ)^-(k+1) b`.
    pub w: Vec<Vec<DVector<f64>>>,
    /// The first vehicle whose `I - Λ1_i` is singular (`n` when none).
    pub pole_from: usize,
}

pub(crate) fn cascade(platoon: &Platoon, links: &MarkovLinks, orders: usize) -> Cascade {
    let n = platoon.len();
    let ids = vehicle_ids(platoon, links);
    let lus = by_id(&ids, &|i| {
        std::sync::Arc::new(factor_i_minus(&first_moment_operator(
            platoon.vehicle(i),
            links.chain_of(i),
            &links.arrival[i],
        )))
    });
    let mut pole_from = n;
    let mut out: Vec<Vec<DVector<f64>>> = Vec::with_capacity(orders + 1);
    for _ in 0..=orders {
        let mut w: Vec<DVector<f64>> = Vec::with_capacity(n);
        for i in 0..n {
            let f = platoon.vehicle(i);
            let chain = links.chain_of(i);
            let mut rhs = match out.last() {
                Some(prev) => prev[i].clone(),
                None if i == 0 => mean_input(f, chain, &links.arrival[i]),
                None => DVector::zeros(f.n_x() * chain.states()),
            };
            if i > 0 {
                rhs += coupling(platoon, links, i, &w[i - 1]);
            }
            let solved = lus[i].as_ref().as_ref().and_then(|lu| lu.solve(&rhs));
            if solved.is_none() {
                pole_from = pole_from.min(i);
            }
            w.push(solved.unwrap_or_else(|| DVector::zeros(rhs.len())));
        }
        out.push(w);
    }
    Cascade { w: out, pole_from }
}

impl Cascade {
    /// A row `c_i · (w_i, w_{i-1}) + d` of vehicle `i`, from its Taylor coefficients
    /// `(-1)^k c (I - Λ)^-(k+1) b` (plus `d` at order 0), with the zero test of
    /// [`zeros_at_one`].
    pub fn row(
        &self,
        i: usize,
        d: f64,
        read: &dyn Fn(&[DVector<f64>]) -> (f64, f64),
    ) -> CascadeRow {
        if i >= self.pole_from {
            return CascadeRow {
                at_1: None,
                zeros: ZeroCount::PoleAtOne,
                slope: None,
            };
        }
        zero_row(&|k| read(&self.w[k]), d, self.w.len() - 1)
    }
}

/// The value at 1, zeros and slope of a row from `read(k) = (c (I - Λ)^-(k+1) b, its scale)`
/// for `k = 0..=orders`: the Taylor coefficients are `(-1)^k` times those, plus `d` at order 0.
fn zero_row(read: &dyn Fn(usize) -> (f64, f64), d: f64, orders: usize) -> CascadeRow {
    let coeff = |k: usize| {
        let (v, scale) = read(k);
        (if k.is_multiple_of(2) { v } else { -v }, scale)
    };
    let (v0, s0) = coeff(0);
    let at_1 = v0 + d;
    let mut zeros = ZeroCount::AtLeast(orders + 1);
    if at_1.abs() > ZERO_TOL * (s0 + d.abs()) {
        zeros = ZeroCount::Exact(0);
    } else {
        for k in 1..=orders {
            let (v, scale) = coeff(k);
            if v.abs() > ZERO_TOL * scale || (scale == 0.0 && v != 0.0) {
                zeros = ZeroCount::Exact(k);
                break;
            }
        }
    }
    CascadeRow {
        at_1: Some(at_1),
        zeros,
        slope: (orders >= 1).then(|| coeff(1).0),
    }
}

/// Taylor orders computed for the zero counts: as for one vehicle's `M_a` ([`zeros_at_one`]).
fn orders(platoon: &Platoon, links: &MarkovLinks) -> usize {
    2 + 2
        * (0..platoon.len())
            .map(|i| platoon.vehicle(i).n_x() * links.chain_of(i).states())
            .max()
            .unwrap_or(0)
}

/// `E ζ_i` as a row of the cascade: `C_ζ Σ_s q_i(s) + D_ζ C_y,i-1 Σ_s q_{i-1}(s)`.
fn zeta_row(platoon: &Platoon, links: &MarkovLinks, c: &Cascade, i: usize) -> CascadeRow {
    let f = platoon.vehicle(i);
    let cz = summed(&f.c_zeta, links.chain_of(i).states());
    let prev = (i > 0)
        .then(|| summed(&platoon.vehicle(i - 1).c_y, links.chain_of(i - 1).states()) * f.d_zeta);
    let d = if i == 0 { f.d_zeta } else { 0.0 };
    c.row(i, d, &|w| {
        let (mut v, mut scale) = dot_scale(&cz, &w[i]);
        if let Some(p) = &prev {
            let (v2, s2) = dot_scale(p, &w[i - 1]);
            v += v2;
            scale += s2;
        }
        (v, scale)
    })
}

/// `E[v_i,comp 1{s_i = state}]`, the per-mode mean of a channel-input component, as a row:
/// `C_v q_i(s) + D_v E[y_{i-1} 1{s}]`.
fn input_row(
    platoon: &Platoon,
    links: &MarkovLinks,
    c: &Cascade,
    i: usize,
    state: usize,
    comp: usize,
) -> CascadeRow {
    let f = platoon.vehicle(i);
    let n = f.n_x();
    let cv = f.c_v.row(comp).into_owned();
    let dv = f.d_v[comp];
    let pi = links.chain_of(i).stationary()[state];
    let d = if i == 0 { dv * pi } else { 0.0 };
    c.row(i, d, &|w| {
        let (mut v, mut scale) = dot_scale(&cv, &w[i].rows(state * n, n).into_owned());
        if i > 0 {
            let cy = &platoon.vehicle(i - 1).c_y;
            let np = cy.len();
            let sp = links.chain_of(i - 1).states();
            let y: Vec<f64> = if links.shared {
                (0..np).map(|j| cy[j] * w[i - 1][state * np + j]).collect()
            } else {
                (0..sp * np)
                    .map(|j| pi * cy[j % np] * w[i - 1][j])
                    .collect()
            };
            for x in y {
                v += dv * x;
                scale += (dv * x).abs();
            }
        }
        (v, scale)
    })
}

/// The rows of `M_11` (from `E ζ_i`) and of the per-mode channel-input means, per vehicle:
/// `(zeta row, [state][component] input rows)`.
pub(crate) fn cascade_rows(
    platoon: &Platoon,
    links: &MarkovLinks,
) -> Vec<(CascadeRow, Vec<Vec<CascadeRow>>)> {
    let c = cascade(platoon, links, orders(platoon, links));
    (0..platoon.len())
        .map(|i| {
            let inputs = (0..links.chain_of(i).states())
                .map(|s| {
                    (0..platoon.vehicle(i).n_v())
                        .map(|comp| input_row(platoon, links, &c, i, s, comp))
                        .collect()
                })
                .collect();
            (zeta_row(platoon, links, &c, i), inputs)
        })
        .collect()
}

/// `K_i w_{i-1}`: what the predecessor's per-mode first moment feeds into vehicle `i`'s.
fn coupling(
    platoon: &Platoon,
    links: &MarkovLinks,
    i: usize,
    w_prev: &DVector<f64>,
) -> DVector<f64> {
    let f = platoon.vehicle(i);
    let chain = links.chain_of(i);
    let s = chain.states();
    let cy = &platoon.vehicle(i - 1).c_y;
    let np = cy.len();
    if links.shared {
        // E[y_{i-1} 1{s}] per mode, each into its own mode's input.
        let n = f.n_x();
        let bdv = &f.b * &f.d_v;
        let p = chain.transition();
        let mut out = DVector::zeros(n * s);
        for from in 0..s {
            let y = cy.dot(&w_prev.rows(from * np, np).transpose());
            for to in 0..s {
                let c = p[(from, to)] * links.arrival[i][from] * y;
                if c != 0.0 {
                    let mut v = out.rows_mut(to * n, n);
                    v += &bdv * c;
                }
            }
        }
        out
    } else {
        let sp = links.chain_of(i - 1).states();
        let y: f64 = (0..sp)
            .map(|st| cy.dot(&w_prev.rows(st * np, np).transpose()))
            .sum();
        mean_input(f, chain, &links.arrival[i]) * y
    }
}

/// `c · w` and the size it is judged against: the sizes of its terms, plus a round-off floor
/// of `1e-4 |c|_1 |w|_inf` (so that a coefficient counts as zero below `1e-12` of the vector's
/// scale: mixing the modes leaves round-off in entries that are zero in exact arithmetic).
fn dot_scale(c: &RowDVector<f64>, w: &DVector<f64>) -> (f64, f64) {
    let mut s = 0.0;
    let mut scale = 0.0;
    for j in 0..w.len() {
        s += c[j] * w[j];
        scale += (c[j] * w[j]).abs();
    }
    let floor = 1e-4 * c.iter().map(|x| x.abs()).sum::<f64>() * w.amax();
    (s, scale + floor)
}

#[cfg(test)]
mod tests;
