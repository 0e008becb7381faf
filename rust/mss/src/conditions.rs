//! The MSS conditions: Theorem 1 (`theo:MSS`), through its structured form.
//!
//! * `ρ(A) = max_i ρ(α_i)`, because `A` is block lower bidiagonal with diagonal blocks `α_i`.
//! * `ρ(A ⊗ A + Δ) = max_i ρ(α_i ⊗ α_i + [P_Θ]_ii (B_i ⊗ B_i)(C_vi ⊗ C_vi))`, for any
//!   spatial correlation: the second-moment operator is block triangular over vehicle pairs,
//!   and each off-diagonal pair's radius is bounded by its two diagonal ones (NOTES.md). For
//!   independent channels this is Theorem 2; the dense formula is in [`crate::dense`].
//! * Row `i` of `M_11(z)` is `M_ai(z) Π_{k<i} T̄_k(z)` and row `i` of `M_21(z)` is
//!   `M_bi(z) Π_{k<i} T̄_k(z)`, where `T̄_k(z) = C_yk (zI - α_k)^-1 β_k` carries the mean
//!   position down the string; so `M_11(1) = 0` iff every row has a zero at 1, and the zero
//!   counts of Corollary 1 add along the string.
//!
//! Radii within [`UNIT_TOL`] of 1 are reported as undetermined rather than decided.

use crate::platoon::Platoon;
use crate::spectral::{fourth_moment_radius, second_moment_radius, spectral_radius};

use crate::zeros::{factor_i_minus, zeros_at_one, ZeroCount};
use rayon::prelude::*;

/// Spectral radii closer than this to 1 are not decided either way.
pub const UNIT_TOL: f64 = 1e-9;

/// The outcome of a condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    Holds,
    Fails,
    /// Too close to the boundary to decide at the numerical tolerance.
    Undetermined,
}

impl Decision {
    /// All of several conditions: one failure decides, then any undetermined one.
    pub fn all(items: impl IntoIterator<Item = Decision>) -> Decision {
        let mut out = Decision::Holds;
        for d in items {
            match d {
                Decision::Fails => return Decision::Fails,
                Decision::Undetermined => out = Decision::Undetermined,
                Decision::Holds => {}
            }
        }
        out
    }

    /// `Some(true)` / `Some(false)`, `None` when undetermined.
    pub fn as_bool(self) -> Option<bool> {
        match self {
            Decision::Holds => Some(true),
            Decision::Fails => Some(false),
            Decision::Undetermined => None,
        }
    }

    /// `ρ < 1`, with the tolerance band around 1.
    pub fn radius_below_one(rho: Option<f64>) -> Decision {
        match rho {
            Some(r) if r < 1.0 - UNIT_TOL => Decision::Holds,
            Some(r) if r > 1.0 + UNIT_TOL => Decision::Fails,
            _ => Decision::Undetermined,
        }
    }

    /// A zero at `z = 1`.
    pub fn has_zero(count: ZeroCount) -> Decision {
        match count {
            ZeroCount::PoleAtOne => Decision::Undetermined,
            c if c.value().unwrap_or(0) >= 1 => Decision::Holds,
            _ => Decision::Fails,
        }
    }
}

/// The per-vehicle numbers of Theorem 2 / Corollary 2 (valid for correlated channels too,
/// with `[P_Θ]_ii` in place of `p_i (1 - p_i)`).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleConditions {
    /// `ρ(α_i)`; `None` where the eigenvalue iteration failed.
    pub rho_alpha: Option<f64>,
    /// `ρ(α_i ⊗ α_i + δ_i)`.
    pub rho_second_moment: Option<f64>,
    /// `ρ(A_i + B_i C_vi)`: the loop with perfect links (Assumption 3.1 asks it to be < 1).
    pub rho_ideal: Option<f64>,
    /// `M_ai(1)`.
    pub ma_at_1: Option<f64>,
    /// `M_bi(1)`, one entry per component of `v_i`.
    pub mb_at_1: Vec<Option<f64>>,
    pub ma_zeros: ZeroCount,
    /// Minimum over the components of `M_bi`.
    pub mb_zeros: ZeroCount,
    /// `T̄_i(1)` and its zeros at 1: the mean position gain from the predecessor.
    pub tbar_at_1: Option<f64>,
    pub tbar_zeros: ZeroCount,
}

/// The verdict for one vehicle's tracking error, including everything ahead of it.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleVerdict {
    pub mean: Decision,
    pub variance: Decision,
    /// Zeros at 1 of row `i` of `M_11` and of `M_21` (minimum over components).
    pub m11_zeros: ZeroCount,
    pub m21_zeros: ZeroCount,
    /// Row `i` of `M_11(1)` and `M_21(1)`.
    pub m11_at_1: Option<f64>,
    pub m21_at_1: Vec<Option<f64>>,
}

/// Theorem 1 for a platoon.
#[derive(Debug, Clone, PartialEq)]
pub struct Analysis {
    pub vehicles: Vec<VehicleConditions>,
    pub verdicts: Vec<VehicleVerdict>,
    /// `ρ(A)`.
    pub rho_mean: Option<f64>,
    /// `ρ(A ⊗ A + Δ)`.
    pub rho_variance: Option<f64>,
    pub mean: Decision,
    pub variance: Decision,
    pub mss: Decision,
    /// Human-readable reasons, one per failed (or undetermined) condition.
    pub failed: Vec<String>,
}

/// Per-vehicle numbers for one distinct vehicle model.
pub fn vehicle_conditions(platoon: &Platoon, i: usize) -> VehicleConditions {
    let f = platoon.vehicle(i);
    let t = platoon.terms(i);
    let q = platoon.p_theta().get(i, i);
    let rho_alpha = spectral_radius(&t.alpha).ok();
    let rho_second_moment = second_moment_radius(&t.alpha, &t.bcv, q).ok();
    let rho_ideal = spectral_radius(&(&f.a + &t.bcv)).ok();
    let lu = factor_i_minus(&t.alpha);
    let (ma_at_1, ma_zeros) = zeros_at_one(lu.as_ref(), &t.beta, &f.c_zeta, f.d_zeta);
    let mut mb_at_1 = Vec::with_capacity(f.n_v());
    let mut mb_zeros: Option<ZeroCount> = None;
    for r in 0..f.n_v() {
        let (m, z) = zeros_at_one(lu.as_ref(), &t.beta, &f.c_v.row(r).into_owned(), f.d_v[r]);
        mb_at_1.push(m);
        mb_zeros = Some(mb_zeros.map_or(z, |acc| acc.min(z)));
    }
    let (tbar_at_1, tbar_zeros) = zeros_at_one(lu.as_ref(), &t.beta, &f.c_y, 0.0);
    VehicleConditions {
        rho_alpha,
        rho_second_moment,
        rho_ideal,
        ma_at_1,
        mb_at_1,
        ma_zeros,
        mb_zeros: mb_zeros.unwrap_or(ZeroCount::AtLeast(usize::MAX / 4)),
        tbar_at_1,
        tbar_zeros,
    }
}

fn max_opt(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let mut out = Some(0.0f64);
    for v in values {
        out = match (out, v) {
            (Some(a), Some(b)) => Some(a.max(b)),
            _ => None,
        };
    }
    out
}

/// Formats 1-based vehicle indices as ranges: `1-3, 7`.
fn ranges(idx: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut k = 0;
    while k < idx.len() {
        let start = idx[k];
        let mut end = start;
        while k + 1 < idx.len() && idx[k + 1] == end + 1 {
            k += 1;
            end = idx[k];
        }
        parts.push(if start == end {
            format!("{start}")
        } else {
            format!("{start}-{end}")
        });
        k += 1;
    }
    let noun = if idx.len() == 1 {
        "vehicle"
    } else {
        "vehicles"
    };
    format!("{noun} {}", parts.join(", "))
}

fn fmt_opt(x: Option<f64>) -> String {
    x.map_or_else(|| "n/a".to_string(), |v| format!("{v:.6}"))
}

/// Theorem 1, evaluated per vehicle and combined down the string. For Markov-modulated
/// links ([`Platoon::markov_links`]) the conditions are those of the Markov jump linear
/// system ([`crate::markov::analyze`]).
pub fn analyze(platoon: &Platoon) -> Analysis {
    if let Some(links) = platoon.markov_links() {
        return crate::markov::analyze(platoon, links);
    }
    let vehicles = per_vehicle(platoon, &|i| vehicle_conditions(platoon, i));
    let rows = series_rows(&vehicles);
    combine(platoon, vehicles, rows, &Wording::BERNOULLI)
}

/// `cond(i)` once per distinct vehicle model, in parallel, spread to every vehicle.
pub(crate) fn per_vehicle<T: Clone + Send>(
    platoon: &Platoon,
    cond: &(dyn Fn(usize) -> T + Sync),
) -> Vec<T> {
    let n = platoon.len();
    let mut first_of_model = vec![usize::MAX; platoon.n_models()];
    for i in 0..n {
        let id = platoon.model_id(i);
        if first_of_model[id] == usize::MAX {
            first_of_model[id] = i;
        }
    }
    let per_model: Vec<T> = first_of_model.par_iter().map(|&i| cond(i)).collect();
    (0..n)
        .map(|i| per_model[platoon.model_id(i)].clone())
        .collect()
}

/// Row `i` of `M_11(z)` and of `M_21(z)`: the value at 1 and the zeros there.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Row {
    pub m11_zeros: ZeroCount,
    pub m11_at_1: Option<f64>,
    pub m21_zeros: ZeroCount,
    pub m21_at_1: Vec<Option<f64>>,
}

/// The rows of `M_11` and `M_21` as `M_ai Π_{k<i} T̄_k` and `M_bi Π_{k<i} T̄_k`.
pub(crate) fn series_rows(vehicles: &[VehicleConditions]) -> Vec<Row> {
    let mut tbar_zeros_ahead = ZeroCount::Exact(0);
    let mut tbar_gain_ahead = Some(1.0);
    vehicles
        .iter()
        .map(|c| {
            let row = Row {
                m11_zeros: c.ma_zeros.in_series(tbar_zeros_ahead),
                m21_zeros: c.mb_zeros.in_series(tbar_zeros_ahead),
                m11_at_1: c.ma_at_1.zip(tbar_gain_ahead).map(|(a, g)| a * g),
                m21_at_1: c
                    .mb_at_1
                    .iter()
                    .map(|b| b.zip(tbar_gain_ahead).map(|(b, g)| b * g))
                    .collect(),
            };
            tbar_zeros_ahead = tbar_zeros_ahead.in_series(c.tbar_zeros);
            tbar_gain_ahead = tbar_gain_ahead.zip(c.tbar_at_1).map(|(a, b)| a * b);
            row
        })
        .collect()
}

/// How the reasons name the operators: the paper's, or the Markov jump system's.
pub(crate) struct Wording {
    pub mean_radius: &'static str,
    pub variance_radius: &'static str,
}

impl Wording {
    pub const BERNOULLI: Wording = Wording {
        mean_radius: "rho(alpha)",
        variance_radius: "rho(alpha kron alpha + delta)",
    };
}

/// The verdicts down the string from per-vehicle conditions and the rows of `M_11`, `M_21`.
pub(crate) fn combine(
    platoon: &Platoon,
    vehicles: Vec<VehicleConditions>,
    rows: Vec<Row>,
    wording: &Wording,
) -> Analysis {
    let n = platoon.len();
    let mut verdicts = Vec::with_capacity(n);
    let mut mean_ahead = Decision::Holds;
    let mut var_ahead = Decision::Holds;
    for (i, (c, row)) in vehicles.iter().zip(rows).enumerate() {
        let stable = Decision::radius_below_one(c.rho_alpha);
        mean_ahead = Decision::all([mean_ahead, stable]);
        let mean = Decision::all([mean_ahead, Decision::has_zero(row.m11_zeros)]);
        // A link that never drops (`[P_Θ]_ii = 0`) injects no noise, so its M_21 row is
        // irrelevant to the variance.
        let noisy = platoon.p_theta().get(i, i) > 0.0;
        let var_zero = if noisy {
            Decision::has_zero(row.m21_zeros)
        } else {
            Decision::Holds
        };
        var_ahead = Decision::all([
            var_ahead,
            stable,
            Decision::radius_below_one(c.rho_second_moment),
            var_zero,
        ]);
        verdicts.push(VehicleVerdict {
            mean,
            variance: var_ahead,
            m11_zeros: row.m11_zeros,
            m21_zeros: row.m21_zeros,
            m11_at_1: row.m11_at_1,
            m21_at_1: row.m21_at_1,
        });
    }
    let rho_mean = max_opt(vehicles.iter().map(|c| c.rho_alpha));
    let rho_variance = max_opt(vehicles.iter().map(|c| c.rho_second_moment));
    let mean = Decision::all(verdicts.iter().map(|v| v.mean));
    let variance = Decision::all(verdicts.iter().map(|v| v.variance));
    let mss = Decision::all([mean, variance]);

    // Reasons, grouped by condition, each listing the vehicles where it fails.
    let mut failed = Vec::new();
    let mut group = |pred: &dyn Fn(usize) -> Option<Decision>,
                     text: &dyn Fn(&[usize]) -> String| {
        let bad: Vec<usize> = (0..n)
            .filter(|&i| pred(i) == Some(Decision::Fails))
            .collect();
        let und: Vec<usize> = (0..n)
            .filter(|&i| pred(i) == Some(Decision::Undetermined))
            .collect();
        if !bad.is_empty() {
            failed.push(format!(
                "{}: {}",
                ranges(&bad.iter().map(|i| i + 1).collect::<Vec<_>>()),
                text(&bad)
            ));
        }
        if !und.is_empty() {
            failed.push(format!(
                "{}: undetermined at tolerance {UNIT_TOL:e}: {}",
                ranges(&und.iter().map(|i| i + 1).collect::<Vec<_>>()),
                text(&und)
            ));
        }
    };
    // The radius of a group: the value, or the largest one and where it is.
    let radius = |idx: &[usize], get: &dyn Fn(usize) -> Option<f64>| -> String {
        let worst = idx
            .iter()
            .copied()
            .max_by(|&a, &b| {
                get(a)
                    .unwrap_or(f64::INFINITY)
                    .total_cmp(&get(b).unwrap_or(f64::INFINITY))
            })
            .unwrap_or(0);
        if idx.len() == 1 {
            fmt_opt(get(worst))
        } else {
            format!("up to {} (vehicle {})", fmt_opt(get(worst)), worst + 1)
        }
    };
    group(
        &|i| Some(Decision::radius_below_one(vehicles[i].rho_alpha)),
        &|idx| {
            format!(
                "{} = {} is not below 1, so the mean diverges here and behind",
                wording.mean_radius,
                radius(idx, &|i| vehicles[i].rho_alpha)
            )
        },
    );
    group(
        &|i| Some(Decision::radius_below_one(vehicles[i].rho_second_moment)),
        &|idx| {
            format!(
                "{} = {} is not below 1, so the variance diverges here and behind",
                wording.variance_radius,
                radius(idx, &|i| vehicles[i].rho_second_moment)
            )
        },
    );
    group(
        &|i| Some(Decision::has_zero(verdicts[i].m11_zeros)),
        &|idx| {
            let i = idx[0];
            format!(
                "M_a has no zero at z=1 (M11(1) row = {}), so the mean tracking error does not \
                 settle while the leader moves",
                fmt_opt(verdicts[i].m11_at_1)
            )
        },
    );
    group(
        &|i| (platoon.p_theta().get(i, i) > 0.0).then(|| Decision::has_zero(verdicts[i].m21_zeros)),
        &|idx| {
            let i = idx[0];
            let vals: Vec<String> = verdicts[i].m21_at_1.iter().map(|x| fmt_opt(*x)).collect();
            format!(
                "M_b has no zero at z=1 (M21(1) row = [{}]), so the channel input's mean grows \
                 and with it the variance",
                vals.join(", ")
            )
        },
    );
    Analysis {
        vehicles,
        verdicts,
        rho_mean,
        rho_variance,
        mean,
        variance,
        mss,
        failed,
    }
}

/// Per-vehicle growth rate of the fourth moment of the vehicle's own loop, with
/// `θ_i ~ Bernoulli(p_i)` ([`fourth_moment_radius`]); one computation per distinct model.
/// Not an MSS condition, and an eigenproblem of size `C(n+3, 4)`, so it is kept out of
/// [`analyze`]: the simulator uses it to decide where variance checks are one-sided.
pub fn fourth_moment_radii(platoon: &Platoon) -> Vec<Option<f64>> {
    if let Some(links) = platoon.markov_links() {
        return crate::markov::fourth_moment_radii(platoon, links);
    }
    per_vehicle(platoon, &|i| {
        let f = platoon.vehicle(i);
        let m1 = &f.a + &platoon.terms(i).bcv;
        fourth_moment_radius(&f.a, &m1, platoon.p()[i]).ok()
    })
}
