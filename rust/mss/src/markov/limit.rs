//! The stationary values for Markov-modulated links (Corollary 1): [`stationary`], the
//! stationary mean from the cascade's Taylor coefficients and the stationary variance as the
//! fixed point of the deviation's moments with the additive terms at their limits
//! ([`Engine::solve_stationary`], solved block by block with [`fixed_point`]).

use super::engine::{symmetrise, Engine, Forcing, State};
use super::moments::max_exact_vehicles;
use super::{cascade_rows, vehicle_ids, CascadeRow};
use crate::blocks::Scratch;
use crate::conditions::{Analysis, Decision};
use crate::platoon::Platoon;
use crate::stationary::{LimitReason, Stationary, StationaryBudget, VarianceLimit};
use crate::zeros::ZeroCount;
use nalgebra::{DMatrix, DVector};
use platoon_channel::MarkovLinks;
use std::collections::HashMap;

/// Stationary blocks up to this many unknowns are solved directly, larger ones iteratively.
const DIRECT_MAX: usize = 600;
/// Corollary 1 for Markov-modulated links, for a leader that converges to a ramp of slope
/// `m0`: the mean from the cascade's Taylor coefficients, the variance as the fixed point of
/// the deviation's moments with the additive terms at their limits, block by block in
/// lexicographic order (per-link chains: for the vehicles within [`MAX_BLOCK_MODES`](super::moments::MAX_BLOCK_MODES);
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
    pub(super) fn solve_stationary(&self, fo: &Forcing, ids: &[usize]) -> Option<State> {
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
