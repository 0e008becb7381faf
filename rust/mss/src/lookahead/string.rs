//! String stability of look-ahead platoons, with a leader input (docs/lookahead.md, "String
//! stability with a leader input").
//!
//! A follower that hears the leader is driven by it directly, so the ratio of two neighbours'
//! errors is not a transfer of one loop and the paper-model figures of [`crate::string`] (the
//! gain from `y_{i−1}` to `y_i`) do not exist. What does exist, for every topology, is the gain
//! from the **leader** to each follower: the leader's beacons are a fixed filter of its
//! position (`s_0(k) = Σ_d E_d y_0(k − d)`: `[y, v, u]` as the scenario's leader sends them),
//! so each follower is the output of one LTI system (the mean) or one jump linear system (under
//! losses) driven by the leader. The measure is the **acceleration** (the second difference of
//! the position over `Ts²`), as in the CACC literature's `‖a_i / a_0‖∞` (Ploeg et al., Naus et
//! al.): it admits every manoeuvre of finite energy in acceleration, a change of speed
//! included, and a linear transfer is the same between accelerations as between positions.
//! Per follower `i`:
//!
//! - **ideal**: `‖T_{0i}‖∞`, every packet arriving;
//! - **mean**: `‖T̄_{0i}‖∞` of the mean dynamics under losses, `E x(k+1) = M̄ E x + Ū s_0`
//!   (exact for Bernoulli links, correlated or not: `θ(k)` is independent of `X(k)`);
//! - **second moment**: `γ_{0i} = sup_ω Γ_i(ω)`, the exact mean-square gain
//!   `E‖a_i‖² ≤ γ_{0i}² ‖a_0‖²` over every manoeuvre of the leader, with
//!   `Γ_i(ω)² = |T̄_{0i}|² + Σ_{ℓm} [Σ_Θ]_ℓm w_mᴴ P⁽ⁱ⁾_{r(m) r(ℓ)} w_ℓ / |D(ω)|²`
//!   ([`Gramians`]): `w_ℓ = B_ℓ v̄_ℓ` the mean of what link `ℓ` gates per unit of `y_0`,
//!   `D = (1 − e^{−jω})²/Ts²` the leader's acceleration per unit of `y_0`, and `P⁽ⁱ⁾` the
//!   observability Gramian of the whole prefix's second-moment operator for the output `a_i`
//!   (the loops carry their last two positions for it: [`with_lags`]). Correlated links are
//!   exact here: the whole prefix is one system, with `Σ_Θ` over all its links. Where a link
//!   has one zero at z = 1 (a loss changes what it carries even at constant speed), a change
//!   of speed leaves a variance that never decays and the gain is infinite near `ω = 0`.
//!
//! **String stable with a leader input** means every gain is at most 1: no follower's
//! acceleration has more energy than the leader's, for any manoeuvre, however long the string
//! (leader-to-follower ℓ2 string stability). For a homogeneous predecessor-following platoon
//! `T_{0i} = T^i`, so the ideal and mean verdicts are the paper-model criterion `‖T‖∞ ≤ 1`
//! exactly (a test checks it against [`crate::string::hinf`]); for a heterogeneous one the
//! neighbour criterion implies it. The verdict uses [`crate::string`]'s tolerances.
//!
//! **The supremum over ω.** Every follower's response is evaluated exactly, by forward
//! substitution down the string at each frequency (`O(N n³)` for all followers at once). The
//! peaks are located on a grid placed by the poles, which are known exactly (the union of the
//! eigenvalues of the loops' `α_i`): the step at `ω` is a quarter of the distance from
//! `e^{jω}` to the nearest pole, so a resonance of half-width `δ` (a pole at distance `δ` from
//! the unit circle) gets at least eight samples across it, and the grid has
//! `O(#poles · log(1/δ))` points. A sampled local maximum is then within a few per cent of
//! its peak (a Lorentzian sampled at `δ/4` loses at most `1/65`), so every local maximum
//! within 10 % of the best sample is refined by golden-section search on the exact
//! evaluation, to the round-off of `ω`. This is not grid-free like [`crate::string`]'s
//! polynomial method, which does not scale to a cascade's order; a test checks it against that
//! method on predecessor-following cascades, and against a dense uniform grid on every preset.

use super::moments::{rows, Pairs, Row};
use super::LookAheadPlatoon;
use crate::string::{verdict, Figure, Missing, Peak, VehicleString};
use nalgebra::{Complex, DMatrix, DVector};
use std::collections::HashMap;
use std::f64::consts::PI;

type C = Complex<f64>;

/// The leader-input figures of a look-ahead platoon (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderString {
    /// Per follower, the gains from the leader's position to its own (the paper-model
    /// [`VehicleString`]'s fields, with the leader as the input).
    pub vehicles: Vec<VehicleString>,
    pub ideal_string_stable: Option<bool>,
    pub mean_string_stable: Option<bool>,
    pub variance_string_stable: Option<bool>,
    /// The first follower whose figure is infinite, in words.
    pub ideal_reason: Option<String>,
    pub mean_reason: Option<String>,
    pub variance_reason: Option<String>,
    /// Where the figures stop short of the whole platoon, and why (the work budget).
    pub limit: Option<String>,
}

impl LeaderString {
    /// `Some(false)` when any of the three verdicts fails, `Some(true)` when all hold.
    pub fn verdict(&self) -> Option<bool> {
        let v = [
            self.ideal_string_stable,
            self.mean_string_stable,
            self.variance_string_stable,
        ];
        if v.contains(&Some(false)) {
            Some(false)
        } else if v.iter().all(|v| *v == Some(true)) {
            Some(true)
        } else {
            None
        }
    }
}

/// The work of one forward substitution per follower and frequency, `~ 4 n³` real operations
/// (a complex LU and solve), and of one pair Stein solve, `(n_a n_b)³ / 1.5`: the budget is a
/// count of such operations, at about 1e9 a second on one core of this machine's class.
pub const BUDGET: f64 = 4e9;

/// The figures of `platoon` for a leader whose beacons are `s_0(k) = Σ_d taps[d] y_0(k − d)`,
/// each follower's output being its first signal (its position: `S_i`'s first row), within
/// `budget` operations ([`BUDGET`]): the followers beyond it get [`Missing::NotComputed`],
/// and `limit` says so. `one_zero` is the first follower (0-based) with a link of one zero at
/// z = 1 (`steady::Steady::link_zeros`), where there is one: its mean-square gain and those
/// behind it are [`Missing::CruiseVariance`].
///
/// `radii` are the platoon's per-vehicle conditions where the caller has them
/// ([`super::conditions`], which costs `O(N)` eigenvalue problems for a platoon whose loops all
/// differ); they are computed otherwise.
pub fn leader_string(
    platoon: &LookAheadPlatoon,
    radii: Option<&[super::Radii]>,
    taps: &[DVector<f64>],
    ts: f64,
    one_zero: Option<usize>,
    budget: f64,
) -> LeaderString {
    leader_string_parts(platoon, radii, taps, ts, one_zero, budget, Parts::ALL)
}

/// Which of [`leader_string`]'s three figures to compute; the others are
/// [`Missing::NotComputed`], at no cost. Over bursty links the perfect links' gains are the
/// platoon's and the mean gains the lifted platoon's: each is computed once, on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Parts {
    pub ideal: bool,
    pub mean: bool,
    pub second_moment: bool,
}

impl Parts {
    pub const ALL: Parts = Parts {
        ideal: true,
        mean: true,
        second_moment: true,
    };
}

/// [`leader_string`] of the figures `parts` asks for.
pub fn leader_string_parts(
    platoon: &LookAheadPlatoon,
    radii: Option<&[super::Radii]>,
    taps: &[DVector<f64>],
    ts: f64,
    one_zero: Option<usize>,
    budget: f64,
    parts: Parts,
) -> LeaderString {
    let n = platoon.vehicles.len();
    let links: usize = (0..n).map(|i| platoon.links_of(i).len()).sum();
    let ideal_platoon = LookAheadPlatoon::new(
        platoon.leader_signals,
        platoon.vehicles.clone(),
        vec![1.0; links],
        platoon_channel::Covariance::Diagonal(vec![0.0; links]),
    )
    .expect("the same loops with every packet arriving");
    // The first follower whose mean or second moment diverges: everything behind it is driven
    // by it, so its gain is infinite too (the ideal loops' below, within the budget's prefix).
    // The radii decide where the mean and mean-square figures are infinite: not needed for
    // the perfect links' alone.
    let own;
    let radii = match radii {
        Some(r) => Some(r),
        None if parts.mean || parts.second_moment => {
            own = super::conditions(platoon).ok();
            own.as_deref()
        }
        None => None,
    };
    let first_bad = |bad: &dyn Fn(usize) -> bool| (0..n).find(|&i| bad(i)).unwrap_or(n);
    let mean_bad = first_bad(&|i| !radii.is_some_and(|r| r[i].mean < 1.0));
    let var_bad = first_bad(&|i| {
        !radii.is_some_and(|r| r[i].second_moment < 1.0) || one_zero.is_some_and(|z| i >= z)
    });
    let var_why = |i: usize| match radii.map(|r| r[i].second_moment < 1.0) {
        Some(true) if one_zero.is_some_and(|z| i >= z) => Missing::CruiseVariance,
        _ => Missing::VarianceDiverges,
    };
    // The budget: the grid and refinement cost `~ (points + 60 × maxima) i` substitutions for
    // follower i; the Gramians `Σ_{i} Σ_{a ≤ b ≤ i}` pair solves.
    let work = |k: usize| -> (f64, f64) {
        let n3: f64 = platoon.vehicles[..k]
            .iter()
            .map(|v| 4.0 * (v.n_x() as f64).powi(3))
            .sum::<f64>()
            / k.max(1) as f64;
        let freq = 3.0 * 1500.0 * n3 * (k * (k + 1)) as f64 / 2.0;
        let mut pair = 0.0;
        for b in 0..k {
            for a in 0..=b {
                let s = (platoon.vehicles[a].n_x() * platoon.vehicles[b].n_x()) as f64;
                pair += s.powi(3) / 1.5 + (k - b) as f64 * s * s * 2.0;
            }
        }
        (freq, pair)
    };
    let mut upto = 0;
    while upto < n && work(upto + 1).0 <= budget {
        upto += 1;
    }
    let mut var_upto = match parts.second_moment {
        true => upto.min(var_bad),
        false => 0,
    };
    while var_upto > 0 && work(var_upto).0 + work(var_upto).1 > budget {
        var_upto -= 1;
    }
    // The frequency responses of the followers within the budget only: nothing behind them
    // reaches them, and a whole long platoon in complex form would be most of the memory.
    let ideal = parts
        .ideal
        .then(|| System::new(&ideal_platoon.prefix(upto), taps));
    // An ideal loop unstable within the prefix (beyond it the figures are not computed).
    let ideal_bad = ideal
        .as_ref()
        .and_then(|s| (0..upto).find(|&i| !s.stable[i]))
        .unwrap_or(n);
    let mean = parts.mean.then(|| System::new(&platoon.prefix(upto), taps));
    let head = platoon.prefix(var_upto);
    let lagged = with_lags(&head);
    let var_sys = System::new(&lagged, taps);
    let gramians = Gramians::new(
        &lagged,
        &var_sys.rows,
        var_upto,
        &acceleration_rows(&head, ts),
    );
    let peaks =
        |sys: &System, bad: usize, gram: Option<(&Gramians, f64)>, k: usize| -> Vec<Option<Peak>> {
            sys.peaks(k.min(bad), gram)
        };
    let skipped = vec![None; upto];
    let ideal_peaks = ideal
        .as_ref()
        .map_or_else(|| skipped.clone(), |s| peaks(s, ideal_bad, None, upto));
    let mean_peaks = mean
        .as_ref()
        .map_or(skipped, |s| peaks(s, mean_bad, None, upto));
    let var_peaks = peaks(
        &var_sys,
        mean_bad.min(var_bad),
        Some((&gramians, ts)),
        var_upto,
    );
    let figure = |peaks: &[Option<Peak>], i: usize, bad: usize, why: Missing, k: usize| -> Figure {
        if i >= bad {
            Err(why)
        } else if i >= k {
            Err(Missing::NotComputed)
        } else {
            peaks[i].ok_or(Missing::NotComputed)
        }
    };
    let vehicles: Vec<VehicleString> = (0..n)
        .map(|i| VehicleString {
            index: i + 1,
            ideal: figure(
                &ideal_peaks,
                i,
                ideal_bad,
                Missing::UnstableWithPerfectLinks,
                upto,
            ),
            mean: figure(&mean_peaks, i, mean_bad, Missing::MeanDiverges, upto),
            second_moment: match i >= mean_bad {
                true => Err(Missing::MeanDiverges),
                false => figure(
                    &var_peaks,
                    i,
                    var_bad,
                    var_why(var_bad.min(n - 1)),
                    var_upto,
                ),
            },
        })
        .collect();
    let column =
        |f: fn(&VehicleString) -> Figure| -> Vec<Figure> { vehicles.iter().map(f).collect() };
    let reason = |f: fn(&VehicleString) -> Figure| {
        vehicles.iter().find_map(|v| match f(v) {
            Err(m) if m.is_infinite() => Some(m.words(v.index)),
            _ => None,
        })
    };
    // Beyond the first infinite figure nothing is missing: everything behind it is infinite.
    // Only the parts computed count (a part left out has nothing missing).
    let needed = |asked: bool, bad: usize| if asked { bad } else { 0 };
    let gains_needed = needed(parts.ideal, ideal_bad).max(needed(parts.mean, mean_bad));
    let var_needed = needed(parts.second_moment, var_bad.min(mean_bad));
    let limit = (upto < gains_needed || var_upto < var_needed).then(|| {
        let square = match parts.second_moment {
            true => format!(", the mean-square ones for the first {}", var_upto.min(var_needed)),
            false => String::new(),
        };
        format!(
            "the gains are computed for the first {} of {n} followers{square}: the rest exceed the work budget ({budget:e} operations; the cost grows as N² for the gains and N³ for the Gramians)",
            upto.min(gains_needed),
        )
    });
    LeaderString {
        ideal_string_stable: verdict(&column(|v| v.ideal)),
        mean_string_stable: verdict(&column(|v| v.mean)),
        variance_string_stable: verdict(&column(|v| v.second_moment)),
        ideal_reason: reason(|v| v.ideal),
        mean_reason: reason(|v| v.mean),
        variance_reason: reason(|v| v.second_moment),
        limit,
        vehicles,
    }
}

/// Below this frequency [rad per step] the mean-square gain's Gramian term is evaluated at it
/// (its limit at 0, [`System::squares`]): the innovations `w` and `D` both vanish as `ω²`
/// there, and the cancellation in `w` costs about `ε / ω²` of it, 2e-8 at 1e-4.
pub const OMEGA_MIN: f64 = 1e-4;

/// Each loop with two more states, its position one and two steps before (`[x; y(k−1);
/// y(k−2)]`, `y = S_i`'s first row), which feed nothing: the same platoon, whose states now
/// give the acceleration `(y(k) − 2 y(k−1) + y(k−2)) / Ts²` (SUMO's Euler step makes it the
/// acceleration of the step before exactly).
fn with_lags(platoon: &LookAheadPlatoon) -> LookAheadPlatoon {
    let vehicles = platoon
        .vehicles
        .iter()
        .map(|v| {
            let n = v.n_x();
            let grow = |m: &DMatrix<f64>, rows: usize, cols: usize| {
                let mut g = DMatrix::zeros(m.nrows() + rows, m.ncols() + cols);
                g.view_mut((0, 0), (m.nrows(), m.ncols())).copy_from(m);
                g
            };
            let mut a = grow(&v.a, 2, 2);
            a.view_mut((n, 0), (1, n)).copy_from(&v.s.rows(0, 1));
            a[(n + 1, n)] = 1.0;
            let mut c_zeta = nalgebra::RowDVector::zeros(n + 2);
            c_zeta.columns_mut(0, n).copy_from(&v.c_zeta);
            super::LookAheadVehicle {
                a,
                g: grow(&v.g, 2, 0),
                links: v
                    .links
                    .iter()
                    .map(|l| super::Link {
                        sender: l.sender,
                        b: grow(&l.b, 2, 0),
                        c: grow(&l.c, 0, 2),
                        d: l.d.clone(),
                    })
                    .collect(),
                s: grow(&v.s, 0, 2),
                c_zeta,
                d_zeta: v.d_zeta.clone(),
            }
        })
        .collect();
    LookAheadPlatoon::new(
        platoon.leader_signals,
        vehicles,
        platoon.p.clone(),
        platoon.cov.clone(),
    )
    .expect("the same platoon with two states more per loop")
}

/// The acceleration rows on [`with_lags`]'s states: `(e_y − 2 e_{n} + e_{n+1}) / Ts²`.
fn acceleration_rows(platoon: &LookAheadPlatoon, ts: f64) -> Vec<DMatrix<f64>> {
    platoon
        .vehicles
        .iter()
        .map(|v| {
            let n = v.n_x();
            let mut c = DMatrix::zeros(1, n + 2);
            c.view_mut((0, 0), (1, n)).copy_from(&v.s.rows(0, 1));
            c[(0, n)] = -2.0;
            c[(0, n + 1)] = 1.0;
            c / (ts * ts)
        })
        .collect()
}

/// The leader's beacons `[y, v, u]` as a filter of its position, as the scenario's leader
/// forms them (`platoon_scenario::Leader::signals`): the speed over the step before and its
/// change, `v(k) = (y(k) − y(k−1))/Ts`, `u(k) = (y(k) − 2y(k−1) + y(k−2))/Ts²`.
pub fn beacon_taps(ts: f64) -> Vec<DVector<f64>> {
    vec![
        DVector::from_vec(vec![1.0, 1.0 / ts, 1.0 / (ts * ts)]),
        DVector::from_vec(vec![0.0, -1.0 / ts, -2.0 / (ts * ts)]),
        DVector::from_vec(vec![0.0, 0.0, 1.0 / (ts * ts)]),
    ]
}

/// The eigenvalues of `m`, block by block over its strongly connected components (an exact
/// similarity; the loops' repeated eigenvalues can stall a Schur iteration on the whole),
/// and none of a block whose iteration does not converge (never seen; its poles would then
/// place no grid points of their own).
fn eigenvalues(m: &DMatrix<f64>) -> Vec<C> {
    let mut out = Vec::new();
    for block in super::components(m) {
        let sub = DMatrix::from_fn(block.len(), block.len(), |r, c| m[(block[r], block[c])]);
        if let Some(schur) = sub.try_schur(f64::EPSILON, 10_000) {
            out.extend(schur.complex_eigenvalues().iter().copied());
        }
    }
    out
}

fn cx(m: &DMatrix<f64>) -> DMatrix<C> {
    m.map(|x| C::new(x, 0.0))
}

/// One platoon's mean dynamics in complex form, for its frequency responses.
struct System {
    rows: Vec<Row>,
    /// Per follower, `(c, T_ic)` and `U_i` in complex form.
    t: Vec<Vec<(usize, DMatrix<C>)>>,
    u: Vec<DMatrix<C>>,
    /// Per follower and link: `B_ℓ`, `(c, R_ℓc)`, `R_ℓ0`.
    links: Vec<Vec<(DMatrix<C>, Vec<(usize, DMatrix<C>)>, DMatrix<C>)>>,
    /// The output row (the first signal).
    out: Vec<DMatrix<C>>,
    /// Which distinct `α` each follower has, and those.
    group: Vec<usize>,
    alphas: Vec<DMatrix<C>>,
    /// The poles strictly inside the unit circle, and whether each follower's loop and every
    /// loop ahead of it are stable (all their eigenvalues computed, inside the circle).
    poles: Vec<C>,
    stable: Vec<bool>,
    taps: Vec<DVector<C>>,
}

impl System {
    fn new(platoon: &LookAheadPlatoon, taps: &[DVector<f64>]) -> Self {
        let rows = rows(platoon);
        let mut seen: HashMap<Vec<u64>, usize> = HashMap::new();
        let (mut group, mut alphas, mut poles, mut stable) = (vec![], vec![], vec![], vec![]);
        let mut group_stable = vec![];
        for r in &rows {
            let alpha = &r.t[0].1;
            let key: Vec<u64> = alpha.iter().map(|x| x.to_bits()).collect();
            let g = *seen.entry(key).or_insert_with(|| {
                let eig = eigenvalues(alpha);
                group_stable.push(eig.len() == alpha.nrows() && eig.iter().all(|l| l.norm() < 1.0));
                poles.extend(eig.into_iter().filter(|l| l.norm() < 1.0));
                alphas.push(cx(alpha));
                alphas.len() - 1
            });
            group.push(g);
            // Behind an unstable loop every signal diverges.
            stable.push(group_stable[g] && stable.last().copied().unwrap_or(true));
        }
        Self {
            t: rows
                .iter()
                .map(|r| r.t.iter().map(|(c, m)| (*c, cx(m))).collect())
                .collect(),
            u: rows.iter().map(|r| cx(&r.u)).collect(),
            links: rows
                .iter()
                .map(|r| {
                    r.links
                        .iter()
                        .map(|l| {
                            (
                                cx(&l.b),
                                l.r.iter().map(|(c, m)| (*c, cx(m))).collect(),
                                cx(&l.r0),
                            )
                        })
                        .collect()
                })
                .collect(),
            out: platoon
                .vehicles
                .iter()
                .map(|v| cx(&v.s.rows(0, 1).into_owned()))
                .collect(),
            rows,
            group,
            alphas,
            poles,
            stable,
            taps: taps.iter().map(|t| t.map(|x| C::new(x, 0.0))).collect(),
        }
    }

    /// At `ω`, for the first `k` followers: each one's output, and `w_ℓ = B_ℓ v̄_ℓ` for each of
    /// their links (in the platoon's link order).
    fn respond(&self, w: f64, k: usize) -> (Vec<C>, Vec<DVector<C>>) {
        let z = C::from_polar(1.0, w);
        let zinv = z.conj();
        let mut s0 = DVector::<C>::zeros(self.taps[0].len());
        let mut zd = C::new(1.0, 0.0);
        for tap in &self.taps {
            s0 += tap * zd;
            zd *= zinv;
        }
        let mut lu: Vec<Option<nalgebra::LU<C, nalgebra::Dyn, nalgebra::Dyn>>> =
            vec![None; self.alphas.len()];
        let mut x: Vec<DVector<C>> = Vec::with_capacity(k);
        let (mut y, mut wl) = (Vec::with_capacity(k), Vec::new());
        for i in 0..k {
            let mut rhs = &self.u[i] * &s0;
            for (c, t) in &self.t[i][1..] {
                rhs += t * &x[*c];
            }
            let g = self.group[i];
            let f = lu[g].get_or_insert_with(|| {
                let a = &self.alphas[g];
                (DMatrix::<C>::identity(a.nrows(), a.nrows()) * z - a).lu()
            });
            let xi = f
                .solve(&rhs)
                .unwrap_or_else(|| DVector::from_element(rhs.len(), C::new(f64::INFINITY, 0.0)));
            x.push(xi);
            for (b, r, r0) in &self.links[i] {
                let mut v = r0 * &s0;
                for (c, m) in r {
                    v += m * &x[*c];
                }
                wl.push(b * v);
            }
            y.push((&self.out[i] * &x[i])[0]);
        }
        (y, wl)
    }

    /// `|T_0i(ω)|²`, plus, where a Gramian of the accelerations is given with the step `Ts`,
    /// its term per unit of the leader's acceleration, `w_mᴴ P w_ℓ / |D(ω)|²` with
    /// `D = (1 − e^{−jω})² / Ts²` (module docs), for the first `k` followers. At `ω` below
    /// [`OMEGA_MIN`] the Gramian's term is taken there: its limit at 0 (`w` vanishes as
    /// `D` where the links have two zeros at z = 1), without the 0/0.
    fn squares(&self, w: f64, k: usize, gram: Option<(&Gramians, f64)>) -> Vec<f64> {
        let (y, _) = self.respond(w, k);
        let mut out: Vec<f64> = y.iter().map(|y| y.norm_sqr()).collect();
        if let Some((g, ts)) = gram {
            let (wl, d2) = self.gated(w, k, ts);
            for (i, o) in out.iter_mut().enumerate() {
                *o += g.form(i, &wl) / d2;
            }
        }
        out
    }

    /// Follower `i`'s square alone ([`Self::squares`] of the first `i + 1`, whose Gramian terms
    /// for the others it does not need): what the refinement evaluates.
    fn square(&self, w: f64, i: usize, gram: Option<(&Gramians, f64)>) -> f64 {
        let (y, _) = self.respond(w, i + 1);
        let mut out = y[i].norm_sqr();
        if let Some((g, ts)) = gram {
            let (wl, d2) = self.gated(w, i + 1, ts);
            out += g.form(i, &wl) / d2;
        }
        out
    }

    /// The gated means `w_ℓ` at `max(ω, OMEGA_MIN)` and `|D|²` there.
    fn gated(&self, w: f64, k: usize, ts: f64) -> (Vec<DVector<C>>, f64) {
        let w = w.max(OMEGA_MIN);
        let (_, wl) = self.respond(w, k);
        (wl, ((2.0 - 2.0 * w.cos()) / (ts * ts)).powi(2))
    }

    /// The grid of the module docs, from `ω = 0` to `π`.
    fn grid(&self) -> Vec<f64> {
        let mut out = vec![0.0];
        let mut w = 0.0f64;
        while w < PI {
            let e = C::from_polar(1.0, w);
            let d = self
                .poles
                .iter()
                .map(|p| (e - p).norm())
                .fold(f64::INFINITY, f64::min);
            w = (w + (d / 4.0).clamp(1e-10, PI / 128.0)).min(PI);
            out.push(w);
        }
        out
    }

    /// The supremum of each of the first `k` followers' squares (module docs: grid, then
    /// golden-section search about every sampled maximum within 10 % of the best).
    fn peaks(&self, k: usize, gram: Option<(&Gramians, f64)>) -> Vec<Option<Peak>> {
        if k == 0 {
            return vec![];
        }
        let grid = self.grid();
        let samples: Vec<Vec<f64>> = grid.iter().map(|&w| self.squares(w, k, gram)).collect();
        (0..k)
            .map(|i| {
                let f = |w: f64| self.square(w, i, gram);
                let col: Vec<f64> = samples.iter().map(|s| s[i]).collect();
                let best = col.iter().cloned().fold(0.0, f64::max);
                if !best.is_finite() {
                    return None;
                }
                let mut peak = (best, grid[col.iter().position(|&v| v == best).unwrap_or(0)]);
                for j in 0..col.len() {
                    let left = j == 0 || col[j] >= col[j - 1];
                    let right = j + 1 == col.len() || col[j] >= col[j + 1];
                    if left && right && col[j] >= 0.9 * best {
                        let lo = grid[j.saturating_sub(1)];
                        let hi = grid[(j + 1).min(grid.len() - 1)];
                        let (v, w) = golden(&f, lo, hi);
                        if v > peak.0 {
                            peak = (v, w);
                        }
                    }
                }
                Some(Peak {
                    value: peak.0.sqrt(),
                    omega: peak.1,
                })
            })
            .collect()
    }
}

/// The maximum of `f` on `[lo, hi]` (unimodal there) by golden-section search, with the ends
/// as candidates: `(value, where)`.
fn golden(f: &dyn Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> (f64, f64) {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let mut best = [(f(lo), lo), (f(hi), hi)]
        .into_iter()
        .fold(
            (f64::NEG_INFINITY, lo),
            |a, b| if b.0 > a.0 { b } else { a },
        );
    let (mut a, mut b) = (hi - r * (hi - lo), lo + r * (hi - lo));
    let (mut fa, mut fb) = (f(a), f(b));
    while hi - lo > 4.0 * f64::EPSILON * hi.abs().max(1e-3) {
        if fa >= fb {
            hi = b;
            (b, fb) = (a, fa);
            a = hi - r * (hi - lo);
            fa = f(a);
        } else {
            lo = a;
            (a, fa) = (b, fb);
            b = lo + r * (hi - lo);
            fb = f(b);
        }
    }
    for c in [(fa, a), (fb, b)] {
        if c.0 > best.0 {
            best = c;
        }
    }
    best
}

/// The observability Gramians `P⁽ⁱ⁾` of the second-moment operator, one per output `y_i`
/// (module docs): the fixed point of
/// `P = M̄' P M̄ + Σ_{ℓm} [Σ_Θ]_ℓm 𝔅_ℓ' P 𝔅_m + c_i' c_i`, the adjoint of the covariance step
/// (so `Σ_k c_i Cov X(k) c_i' = Σ_k tr(P⁽ⁱ⁾ W(k))` for the covariance `W(k)` injected at step
/// `k`). It exists iff the second-moment radius is below 1. Both operators are block
/// triangular, so block `(a, b)` reads only blocks `(c, d)` with `c ≥ a`, `d ≥ b`: solved
/// from the last pair to the first, each a Stein equation of size `n_a n_b` by LU (cached:
/// the operator does not depend on `i`).
struct Gramians {
    /// Per output `i < k`: `(ℓ, m, [Σ_Θ]_ℓm, P⁽ⁱ⁾_{r(m) r(ℓ)})` over the prefix's link pairs.
    forms: Vec<Vec<(usize, usize, DMatrix<C>)>>,
}

impl Gramians {
    fn new(platoon: &LookAheadPlatoon, rows: &[Row], k: usize, out: &[DMatrix<f64>]) -> Self {
        let dims: Vec<usize> = platoon.vehicles.iter().map(|v| v.n_x()).collect();
        // Columns: `(row c, T_ca)`, and per link `(ℓ, r(ℓ), B_ℓ R_ℓa)`.
        let mut col_t: Vec<Vec<(usize, &DMatrix<f64>)>> = vec![vec![]; k];
        let mut col_b: Vec<Vec<(usize, usize, DMatrix<f64>)>> = vec![vec![]; k];
        let mut receiver = vec![0; platoon.p.len()];
        for (c, r) in rows.iter().enumerate().take(k) {
            for (a, t) in &r.t {
                col_t[*a].push((c, t));
            }
            for l in &r.links {
                receiver[l.id] = c;
                for (a, m) in &l.r {
                    col_b[*a].push((l.id, c, &l.b * m));
                }
            }
        }
        let cov = &platoon.cov;
        // A pair's operator is its two loops' own transitions and links, and the covariances
        // between their links. Those are the loops' class's (`same_as`: the loop, the rates
        // and the own links' covariance) where the covariance between two vehicles' links is a
        // function of their rates alone (independent links: zero; a common shock:
        // `p_ℓ p_m (1/s − 1)`): then pairs of the same classes share one factorisation, and
        // a homogeneous platoon needs three, not `k²/2`.
        let by_class = matches!(
            cov,
            platoon_channel::Covariance::Diagonal(_)
                | platoon_channel::Covariance::CommonShock { .. }
        );
        let mut class: Vec<usize> = (0..k).collect();
        for i in 1..k {
            if by_class && platoon.same_as(i, i - 1) {
                class[i] = class[i - 1];
            }
        }
        let key = |a: usize, b: usize| (class[a], class[b], a == b);
        let mut lu: HashMap<(usize, usize, bool), nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>> =
            HashMap::new();
        let mut forms = Vec::with_capacity(k);
        for i in 0..k {
            let mut p = Pairs::zeros(&dims[..=i]);
            for a in (0..=i).rev() {
                for b in (a..=i).rev() {
                    // P(c, d) for c, d ≤ i; zero beyond.
                    let get = |p: &Pairs, c: usize, d: usize| p.get(c, d);
                    let mut rhs = DMatrix::<f64>::zeros(dims[a], dims[b]);
                    if a == i && b == i {
                        rhs += out[i].transpose() * &out[i];
                    }
                    for (c, tca) in col_t[a].iter().filter(|(c, _)| *c <= i) {
                        for (d, tdb) in col_t[b].iter().filter(|(d, _)| *d <= i) {
                            if (*c, *d) != (a, b) {
                                rhs += tca.transpose() * get(&p, *c, *d) * *tdb;
                            }
                        }
                    }
                    for (l, rl, ea) in col_b[a].iter().filter(|x| x.1 <= i) {
                        for (m, rm, eb) in col_b[b].iter().filter(|x| x.1 <= i) {
                            let q = cov.get(*l, *m);
                            if q != 0.0 && (*rl, *rm) != (a, b) {
                                rhs += q * ea.transpose() * get(&p, *rl, *rm) * eb;
                            }
                        }
                    }
                    let f = lu.entry(key(a, b)).or_insert_with(|| {
                        // vec(F' X G) = (G' ⊗ F') vec X.
                        let (ta, tb) = (&rows[a].t[0].1, &rows[b].t[0].1);
                        let mut op = -tb.transpose().kronecker(&ta.transpose());
                        for (l, rl, ea) in col_b[a].iter().filter(|x| x.1 == a) {
                            for (m, rm, eb) in col_b[b].iter().filter(|x| x.1 == b) {
                                let _ = (rl, rm);
                                let q = cov.get(*l, *m);
                                if q != 0.0 {
                                    op -= q * eb.transpose().kronecker(&ea.transpose());
                                }
                            }
                        }
                        let s = op.nrows();
                        (op + DMatrix::identity(s, s)).lu()
                    });
                    let v = DVector::from_column_slice(rhs.as_slice());
                    let x = f
                        .solve(&v)
                        .unwrap_or_else(|| DVector::from_element(v.len(), f64::NAN));
                    let mut x = DMatrix::from_column_slice(dims[a], dims[b], x.as_slice());
                    if a == b {
                        x = (&x + x.transpose()) * 0.5;
                    }
                    // Pairs stores c ≥ d: block (b, a) = P_ab'.
                    p.set(b, a, x.transpose());
                }
            }
            let links: Vec<usize> = (0..platoon.first_link[i + 1]).collect();
            let mut form = Vec::new();
            for &l in &links {
                for &m in &links {
                    let q = cov.get(l, m);
                    if q != 0.0 {
                        form.push((l, m, cx(&(q * p.get(receiver[m], receiver[l])))));
                    }
                }
            }
            forms.push(form);
        }
        Self { forms }
    }

    /// `Σ_{ℓm} [Σ_Θ]_ℓm w_mᴴ P⁽ⁱ⁾_{r(m) r(ℓ)} w_ℓ`.
    fn form(&self, i: usize, w: &[DVector<C>]) -> f64 {
        self.forms[i]
            .iter()
            .map(|(l, m, pm)| (w[*m].adjoint() * pm * &w[*l])[0].re)
            .sum()
    }
}

#[cfg(test)]
mod tests;
