//! String stability along the platoon (the paper's section 5.5, "String Stability
//! discussion"): whether a disturbance grows from vehicle to vehicle, beyond mean-square
//! stability, which says only that the errors converge in time.
//!
//! Two figures per follower, each the H∞ norm of a transfer from the predecessor's position
//! `y_{i-1}` to the own `y_i`, computed without a grid ([`platoon_lti::hinf::peak`]: every
//! stationary point of `|T(e^{jω})|²` as a root of one polynomial, so no narrow peak and no peak
//! near `ω = 0` is missed; accurate to the round-off of evaluating `T`):
//!
//! - **ideal**: `T_i(z) = C_y (zI − α_i(1))^{-1} β_i(1)`, the loop with every packet arriving
//!   (Lemma 1 at `p_i = 1`). `‖T_i‖∞ ≤ 1` for every `i` is the deterministic string stability of
//!   Ploeg, van de Wouw and Nijmeijer (IEEE TCST 2014, L2 string stability of a cascade of
//!   identical or heterogeneous SISO loops), and the product along the string bounds the
//!   amplification from the leader to vehicle `i`.
//! - **mean**: `T̄_i(z) = C_y (zI − α_i)^{-1} β_i` with `α_i = A_i + p_i B_i C_vi` and
//!   `β_i = p_i B_i D_vi`: the exact dynamics of the mean `E x_i(k+1) = α_i E x_i + β_i E y_{i-1}`
//!   under Bernoulli links, spatially correlated or not (the first moment sees only `p_i`,
//!   since `θ_i(k)` is independent of `x_i(k)`), so the means form a cascade of these transfers
//!   and `‖T̄_i‖∞ ≤ 1` is the string stability of the mean (the first half of the paper's
//!   requirement that "both the mean and variance of the tracking error must be required to
//!   behave in string stable fashion"). Over Markov links the first moments are per mode of
//!   the chain, `q_i(s) = E[x_i 1{s_i = s}]`, stepped by `Λ1_i` (docs/markov.md). With an
//!   independent chain per link, link i's chain is independent of everything ahead of it, so
//!   `E[y_{i-1} 1{s_i = s}] = π_s E y_{i-1}` (chains stationary) and the means are again a
//!   cascade, of the augmented transfer
//!   `T̄_i(z) = [C_y … C_y] (zI − Λ1_i)^{-1} b_i`, with block `(s', s)` of `Λ1_i` equal to
//!   `P_{s s'} (A_i + a_i(s) B_i C_vi)` and block `s'` of `b_i` equal to
//!   `Σ_s P_{s s'} π_s a_i(s) B_i D_vi` ([`markov_mean`]). With one chain shared by all links
//!   the predecessor's output is per mode too, so the cascade is of `S × S` transfers between
//!   per-mode means, not of scalars; not computed (`mean_unavailable` says so).
//!
//! Integrating loops have `T(1) = 1` exactly, so the norm is at least 1 and a string-stable
//! loop has its peak of exactly 1 at `ω = 0`. A verdict compares the largest norm with 1: above
//! `1 + TOL` string unstable, within the round-off of 1 (or below) stable, undetermined in
//! between.

use crate::platoon::Platoon;
use crate::spectral::{second_moment_operator_sym, spectral_radius};
use crate::vehicle::VehicleModel;
use nalgebra::{Complex, DMatrix, DVector, RowDVector};
use platoon_channel::Covariance;
pub use platoon_lti::hinf::Peak;
use platoon_lti::hinf::{characteristic_polynomial, peak, peak_of_squares};
use platoon_lti::Polynomial;

/// The relative accuracy a verdict is decided at (the issue's 1e-9): the norms are computed
/// to the round-off of evaluating `T` on the unit circle, far below it.
pub const TOL: f64 = 1e-9;

/// Why one follower's figure does not exist. The first three are facts about the loop that
/// make the gain infinite, so the verdict they lead to is "not string stable"; the last is a
/// limit of the theory for these links, and leaves the verdict open.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Missing {
    /// `ρ(α_i(1)) ≥ 1`: the loop is unstable even with every packet arriving (Lemma 1 at
    /// `p_i = 1`), so `T_i` has a pole on or outside the unit circle and no finite norm.
    UnstableWithPerfectLinks,
    /// `ρ(α_i) ≥ 1` (over Markov links `ρ(Λ1_i) ≥ 1`): the mean diverges (Theorem 1).
    MeanDiverges,
    /// The second-moment operator's radius is at least 1 (Theorem 2): the variance diverges,
    /// and the energy with it.
    VarianceDiverges,
    /// Not derived for these links; the platoon's `mean_unavailable` or
    /// `variance_unavailable` says why.
    NotComputed,
}

impl Missing {
    /// Whether the figure is infinite (a fact of the loop), not merely not computed.
    pub fn is_infinite(self) -> bool {
        self != Missing::NotComputed
    }

    /// The reason in words, for vehicle `index` (1-based).
    pub fn words(self, index: usize) -> String {
        match self {
            Missing::UnstableWithPerfectLinks => {
                format!("the loop of vehicle {index} is unstable with perfect links")
            }
            Missing::MeanDiverges => format!("the mean diverges at vehicle {index}"),
            Missing::VarianceDiverges => format!("the variance diverges at vehicle {index}"),
            Missing::NotComputed => format!("not computed for vehicle {index}'s links"),
        }
    }
}

/// A figure: its peak, or why it does not exist.
pub type Figure = Result<Peak, Missing>;

/// One follower's figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleString {
    /// 1-based.
    pub index: usize,
    /// `‖T_i‖∞` with every packet arriving, and its frequency [rad per sample];
    /// [`Missing::UnstableWithPerfectLinks`] where the ideal loop is not stable.
    pub ideal: Figure,
    /// `‖T̄_i‖∞` of the mean dynamics under losses; [`Missing::MeanDiverges`] where the mean
    /// loop is not stable, [`Missing::NotComputed`] where (one shared Markov chain) it is not a
    /// cascade.
    pub mean: Figure,
    /// `γ_i`, the mean-square ℓ2 gain from the predecessor's position to the own under the
    /// losses ([`second_moment_gain`]), and its frequency; [`Missing::MeanDiverges`] or
    /// [`Missing::VarianceDiverges`] where the loop is not mean-square stable,
    /// [`Missing::NotComputed`] where the links are not independent Bernoulli ones.
    pub second_moment: Figure,
}

/// The string-stability figures of a platoon.
#[derive(Debug, Clone, PartialEq)]
pub struct StringStability {
    pub vehicles: Vec<VehicleString>,
    /// `false` also where a follower's ideal loop is unstable (its norm is infinite):
    /// `ideal_reason` says so.
    pub ideal_string_stable: Option<bool>,
    /// `false` also where a follower's mean diverges (`mean_reason`).
    pub mean_string_stable: Option<bool>,
    /// `Π_i ‖T_i‖∞` and `Π_i ‖T̄_i‖∞` over the string: bounds on the leader-to-last
    /// amplification; `None` where a factor is infinite or not computed (the reasons say which).
    pub ideal_product: Option<f64>,
    pub mean_product: Option<f64>,
    /// Why the ideal figures are infinite, where one is: the first follower whose figure
    /// does not exist, in words ("the loop of vehicle 1 is unstable with perfect links").
    pub ideal_reason: Option<String>,
    /// The same for the mean figures ("the mean diverges at vehicle 3").
    pub mean_reason: Option<String>,
    /// The same for the second-moment gains ("the variance diverges at vehicle 1").
    pub variance_reason: Option<String>,
    /// The largest mean norm less 1 where it exceeds 1: a disturbance at its frequency grows
    /// by this fraction per vehicle.
    pub growth_per_vehicle: Option<f64>,
    /// Why the mean figures are not given, where they are not.
    pub mean_unavailable: Option<String>,
    /// `γ_i ≤ 1` for every follower: mean-square ℓ2 string stability, for every manoeuvre of
    /// the leader (`E‖ỹ_i‖² ≤ E‖ỹ_{i-1}‖²`, [`second_moment_gain`]); the same tolerance as the
    /// other verdicts.
    pub variance_string_stable: Option<bool>,
    /// `Π_i γ_i`: the bound on the leader-to-last mean-square amplification.
    pub second_moment_product: Option<f64>,
    /// Why the second-moment gains are not given, where they are not.
    pub variance_unavailable: Option<String>,
}

impl StringStability {
    /// The platoon's string-stability verdict: `Some(false)` when any verdict that applies
    /// fails, `Some(true)` when every one holds, `None` otherwise. The ideal loop's always
    /// applies; the mean's and the variance's where the links make them bound the string
    /// (`mean_unavailable`, `variance_unavailable` say where not).
    pub fn verdict(&self) -> Option<bool> {
        let verdicts = [
            Some(self.ideal_string_stable),
            self.mean_unavailable
                .is_none()
                .then_some(self.mean_string_stable),
            self.variance_unavailable
                .is_none()
                .then_some(self.variance_string_stable),
        ];
        if verdicts.contains(&Some(Some(false))) {
            Some(false)
        } else if verdicts.iter().flatten().all(|v| *v == Some(true)) {
            Some(true)
        } else {
            None
        }
    }
}

/// The mean-square ℓ2 gain of follower `i`'s loop under Bernoulli losses, manoeuvre-
/// independent (docs/string-stability.md, "The second-moment gain"). With `θ` Bernoulli(`p`)
/// and independent of the past, and a deterministic input `u = y_{i-1}` of finite energy, the
/// loop `x(k+1) = A x + θ B (C_v x + D_v u)`, `y = C_y x`, from rest, has
///
/// ```text
/// E Σ_k |y(k)|² = (1/2π) ∫ Γ(ω)² |U(e^{jω})|² dω,
/// Γ(ω)² = |T̄(e^{jω})|² + V̄(e^{jω})* K V̄(e^{jω}),   K = q B' P B,
/// ```
///
/// with `T̄ = C_y (zI − α)^{-1} β` the mean transfer, `V̄ = C_v (zI − α)^{-1} β + D_v` the
/// transfer to the mean of what the channel carries, `q = [P_Θ]_ii = p (1 − p)`, and `P` the
/// solution of `P = α' P α + q (B C_v)' P (B C_v) + C_y' C_y` (the observability Gramian of
/// the second-moment operator `α ⊗ α + δ_i`, which exists iff that operator's radius is below
/// 1: Theorem 2's second condition). Derivation: the centred state `e = x − E x` obeys
/// `e(k+1) = α e + (θ − p) B v`, whose last term is white with covariance `q B E[v v'] B'`
/// and uncorrelated with `e(k)`, so the variance energy `Σ_k C_y Σ(k) C_y'` sums to
/// `Σ_k tr(q B E[v v'] B' P)`, and `E[v v']` is `v̄ v̄'` plus `C_v Σ C_v'`, whose own energy
/// `P` already counts. So `γ_i = sup_ω Γ(ω)` is the exact ℓ2-to-mean-square gain (a Toeplitz
/// operator's norm is its symbol's supremum), computed without a grid by
/// [`platoon_lti::hinf::peak_of_squares`] on `K`'s eigen-directions.
///
/// Along the string, with independent links `θ_i` is independent of everything ahead of `i`,
/// so conditioning on the predecessor's whole trajectory gives
/// `E‖ỹ_i‖² ≤ γ_i² E‖ỹ_{i-1}‖²`, its own losses included. With correlated links it does not
/// (`θ_i` depends on the losses that shaped `y_{i-1}`), and the bound is not claimed.
///
/// `None` when `ρ(α) ≥ 1` or the second-moment operator's radius is `≥ 1` (the energy is
/// infinite). With `q = 0` it is `‖T̄_i‖∞`.
pub fn second_moment_gain(f: &VehicleModel, p: f64, q: f64) -> Option<Peak> {
    let gain = SecondMoment::new(f, p, q)?;
    let den = characteristic_polynomial(&gain.alpha);
    // The numerator of `c (zI − α)^{-1} β + d` over `det(zI − α)`, by the determinant lemma.
    let numerator = |c: &RowDVector<f64>, d: f64| -> Polynomial {
        characteristic_polynomial(&(&gain.alpha - &gain.beta * c)).add(&den.scale(d - 1.0))
    };
    let mut nums = vec![(1.0, numerator(&f.c_y, 0.0))];
    for (w, c, d) in &gain.directions {
        nums.push((*w, numerator(c, *d)));
    }
    let refs: Vec<(f64, &Polynomial)> = nums.iter().map(|(w, n)| (*w, n)).collect();
    Some(peak_of_squares(&refs, &den, &|w| gain.at(w)))
}

/// `Γ(ω)²` of [`second_moment_gain`], evaluated on the state space (what it maximises; the
/// tests evaluate the same on a grid).
pub struct SecondMoment {
    alpha: DMatrix<f64>,
    beta: DVector<f64>,
    /// `(w_r, u_r' C_v, u_r' D_v)` for the eigenpairs `(w_r, u_r)` of `K` with `w_r > 0`.
    directions: Vec<(f64, RowDVector<f64>, f64)>,
    mean: Response,
    /// `(w_r, response of u_r' C_v (zI − α)^{-1} β)`.
    channel: Vec<(f64, Response, f64)>,
}

impl SecondMoment {
    /// `None` where the gain is infinite (the loop or its second moment not stable).
    pub fn new(f: &VehicleModel, p: f64, q: f64) -> Option<Self> {
        let alpha = f.alpha(p);
        let beta = f.beta(p);
        if !spectral_radius(&alpha).is_ok_and(|r| r < 1.0) {
            return None;
        }
        let n = alpha.nrows();
        let bcv = &f.b * &f.c_v;
        // P = α' P α + q (B C_v)' P (B C_v) + C_y' C_y on symmetric matrices (coordinates of
        // the upper triangle: X_rs for r ≤ s).
        let op = second_moment_operator_sym(&alpha.transpose(), &bcv.transpose(), q);
        if !spectral_radius(&op).is_ok_and(|r| r < 1.0) {
            return None;
        }
        let cc = f.c_y.transpose() * &f.c_y;
        let pairs: Vec<(usize, usize)> = (0..n).flat_map(|r| (r..n).map(move |s| (r, s))).collect();
        let rhs = DVector::from_iterator(pairs.len(), pairs.iter().map(|&(r, s)| cc[(r, s)]));
        let x = (DMatrix::identity(pairs.len(), pairs.len()) - op)
            .lu()
            .solve(&rhs)?;
        let mut pm = DMatrix::<f64>::zeros(n, n);
        for (k, &(r, s)) in pairs.iter().enumerate() {
            pm[(r, s)] = x[k];
            pm[(s, r)] = x[k];
        }
        let k = (f.b.transpose() * &pm * &f.b) * q;
        let k = (&k + k.transpose()) * 0.5;
        let eig = k.symmetric_eigen();
        let directions: Vec<(f64, RowDVector<f64>, f64)> = (0..eig.eigenvalues.len())
            .filter(|&r| eig.eigenvalues[r] > 0.0)
            .map(|r| {
                let u = eig.eigenvectors.column(r);
                (eig.eigenvalues[r], u.transpose() * &f.c_v, u.dot(&f.d_v))
            })
            .collect();
        let channel = directions
            .iter()
            .map(|(w, c, d)| (*w, Response::new(&alpha, &beta, c), *d))
            .collect();
        Some(Self {
            mean: Response::new(&alpha, &beta, &f.c_y),
            alpha,
            beta,
            directions,
            channel,
        })
    }

    /// `Γ(ω)²` at `ω` [rad per sample].
    pub fn at(&self, w: f64) -> f64 {
        self.mean.at(w).norm_sqr()
            + self
                .channel
                .iter()
                .map(|(k, r, d)| k * (r.at(w) + Complex::new(*d, 0.0)).norm_sqr())
                .sum::<f64>()
    }
}

/// Why the second-moment gains do not bound the string, where they do not (`None`: they do).
fn variance_cascade(platoon: &Platoon) -> Option<String> {
    if platoon.markov_links().is_some() {
        return Some("Markov links: the losses are not independent in time, so the centred noise is not white and the gain of docs/string-stability.md does not apply; not derived".into());
    }
    let independent = match platoon.p_theta() {
        Covariance::Diagonal(_) => true,
        c => (0..c.len()).all(|i| (0..i).all(|j| c.get(i, j) == 0.0)),
    };
    (!independent).then(|| "correlated links: a follower's losses depend on those that shaped its predecessor's trajectory, so conditioning on that trajectory does not leave them Bernoulli and the per-vehicle gains do not bound the string; not computed".into())
}

/// The mean dynamics of follower `i` over its own independent Markov link (module doc): the
/// augmented `(Λ1_i, b_i, c_i)` of the per-mode first moments, input `E y_{i-1}`, output
/// `E y_i`.
pub fn markov_mean(
    platoon: &Platoon,
    i: usize,
) -> Option<(DMatrix<f64>, DVector<f64>, RowDVector<f64>)> {
    let links = platoon.markov_links()?;
    if links.shared {
        return None;
    }
    let f = platoon.vehicle(i);
    let chain = links.chain_of(i);
    let (p, pi, a) = (chain.transition(), chain.stationary(), &links.arrival[i]);
    let (n, states) = (f.n_x(), chain.states());
    let bcv = &f.b * &f.c_v;
    let bdv = &f.b * &f.d_v;
    let mut lambda = DMatrix::<f64>::zeros(n * states, n * states);
    let mut b = DVector::<f64>::zeros(n * states);
    for to in 0..states {
        for from in 0..states {
            let w = p[(from, to)];
            if w == 0.0 {
                continue;
            }
            let block = (&f.a + &bcv * a[from]) * w;
            lambda
                .view_mut((to * n, from * n), (n, n))
                .copy_from(&block);
            let mut rows = b.rows_mut(to * n, n);
            rows += &bdv * (w * pi[from] * a[from]);
        }
    }
    let mut c = RowDVector::<f64>::zeros(n * states);
    for s in 0..states {
        c.columns_mut(s * n, n).copy_from(&f.c_y);
    }
    Some((lambda, b, c))
}

/// `‖C (zI − A)^{-1} B‖∞` (SISO) with its frequency; `None` when `ρ(A) ≥ 1`.
pub fn hinf(a: &DMatrix<f64>, b: &DVector<f64>, c: &RowDVector<f64>) -> Option<Peak> {
    if !spectral_radius(a).is_ok_and(|r| r < 1.0) {
        return None;
    }
    let den = characteristic_polynomial(a);
    // Matrix determinant lemma: det(zI − A + B C) = det(zI − A) (1 + C (zI − A)^{-1} B).
    let num = characteristic_polynomial(&(a - b * c)).add(&den.scale(-1.0));
    let response = Response::new(a, b, c);
    Some(peak(&num, &den, &|w| response.at(w).norm_sqr()))
}

/// The frequency response `C (e^{jω} I − A)^{-1} B` of a SISO state space, evaluated by a
/// complex solve (what [`hinf`] maximises; the bench's grid and the tests evaluate the same).
pub struct Response {
    a: DMatrix<Complex<f64>>,
    b: DVector<Complex<f64>>,
    c: RowDVector<Complex<f64>>,
}

impl Response {
    pub fn new(a: &DMatrix<f64>, b: &DVector<f64>, c: &RowDVector<f64>) -> Self {
        let cx = |x: &f64| Complex::new(*x, 0.0);
        Self {
            a: a.map(|x| cx(&x)),
            b: b.map(|x| cx(&x)),
            c: c.map(|x| cx(&x)),
        }
    }

    /// At `ω` [rad per sample]; infinite on a pole.
    pub fn at(&self, w: f64) -> Complex<f64> {
        let n = self.a.nrows();
        let m = DMatrix::<Complex<f64>>::identity(n, n) * Complex::new(w.cos(), w.sin()) - &self.a;
        match m.lu().solve(&self.b) {
            Some(x) => (&self.c * x)[0],
            None => Complex::new(f64::INFINITY, 0.0),
        }
    }
}

/// The round-off of a norm: `2^12 ε` of it, the project's bound for a computed quantity
/// against the size of its terms. A norm within it of 1 is the structural unit gain at `ω = 0`.
const ROUNDOFF: f64 = 4096.0 * f64::EPSILON;

/// Stable when every norm is at most `1 + ROUNDOFF`, unstable when one exceeds `1 + TOL` or
/// is infinite (a loop unstable, a moment diverging: [`Missing::is_infinite`]), undetermined in
/// between or where a norm is not computed.
fn verdict(peaks: &[Figure]) -> Option<bool> {
    let mut stable = Some(true);
    for p in peaks {
        match p {
            Err(m) if m.is_infinite() => return Some(false),
            Err(_) => stable = None,
            Ok(p) if p.value > 1.0 + TOL => return Some(false),
            Ok(p) if p.value > 1.0 + ROUNDOFF => stable = None,
            Ok(_) => {}
        }
    }
    stable
}

/// The first follower whose figure is infinite, in words (`None`: every one is finite or not
/// computed).
fn reason(vehicles: &[VehicleString], figure: fn(&VehicleString) -> Figure) -> Option<String> {
    vehicles.iter().find_map(|v| match figure(v) {
        Err(m) if m.is_infinite() => Some(m.words(v.index)),
        _ => None,
    })
}

/// The figures of every follower, computed once per distinct loop (a homogeneous platoon of
/// any length costs one vehicle).
pub fn string_stability(platoon: &Platoon) -> StringStability {
    use rayon::prelude::*;
    let n = platoon.len();
    let markov = platoon.markov_links().is_some();
    let shared = platoon.markov_links().is_some_and(|l| l.shared);
    // The first vehicle of every distinct loop, computed in parallel (with per-link chains
    // every link is its own: the chains differ).
    let distinct = |i: usize| if markov { i } else { platoon.model_id(i) };
    let mut first = vec![usize::MAX; if markov { n } else { platoon.n_models() }];
    for i in (0..n).rev() {
        first[distinct(i)] = i;
    }
    let variance_unavailable = variance_cascade(platoon);
    let cascade = variance_unavailable.is_none();
    let by_model: Vec<[Figure; 3]> = first
        .par_iter()
        .map(|&i| {
            let f = platoon.vehicle(i);
            let t = platoon.terms(i);
            let ideal =
                hinf(&f.alpha(1.0), &f.beta(1.0), &f.c_y).ok_or(Missing::UnstableWithPerfectLinks);
            let mean = if shared {
                Err(Missing::NotComputed)
            } else if markov {
                markov_mean(platoon, i)
                    .and_then(|(l, b, c)| hinf(&l, &b, &c))
                    .ok_or(Missing::MeanDiverges)
            } else {
                hinf(&t.alpha, &t.beta, &f.c_y).ok_or(Missing::MeanDiverges)
            };
            let second = if !cascade {
                Err(Missing::NotComputed)
            } else if !spectral_radius(&t.alpha).is_ok_and(|r| r < 1.0) {
                Err(Missing::MeanDiverges)
            } else {
                second_moment_gain(f, platoon.p()[i], platoon.p_theta().get(i, i))
                    .ok_or(Missing::VarianceDiverges)
            };
            [ideal, mean, second]
        })
        .collect();
    let vehicles: Vec<VehicleString> = (0..n)
        .map(|i| {
            let [ideal, mean, second_moment] = by_model[distinct(i)];
            VehicleString {
                index: i + 1,
                ideal,
                mean,
                second_moment,
            }
        })
        .collect();
    let second: Vec<Figure> = vehicles.iter().map(|v| v.second_moment).collect();
    let ideal: Vec<Figure> = vehicles.iter().map(|v| v.ideal).collect();
    let mean: Vec<Figure> = vehicles.iter().map(|v| v.mean).collect();
    let product = |ps: &[Figure]| -> Option<f64> {
        ps.iter()
            .try_fold(0.0f64, |acc, p| p.ok().map(|p| acc + p.value.ln()))
            .map(f64::exp)
    };
    // The largest finite mean norm; a diverging mean is said by `mean_reason`, not as growth.
    let worst_mean = mean.iter().flatten().map(|p| p.value).fold(0.0, f64::max);
    StringStability {
        ideal_string_stable: verdict(&ideal),
        mean_string_stable: if shared { None } else { verdict(&mean) },
        ideal_product: product(&ideal),
        mean_product: if shared { None } else { product(&mean) },
        ideal_reason: reason(&vehicles, |v| v.ideal),
        mean_reason: reason(&vehicles, |v| v.mean),
        variance_reason: reason(&vehicles, |v| v.second_moment),
        growth_per_vehicle: (worst_mean > 1.0 + TOL).then_some(worst_mean - 1.0),
        mean_unavailable: shared.then(|| {
            "one Markov chain shared by all links: the predecessor's mean is per mode of the chain too, so the means are a cascade of per-mode (S x S) transfers, not of scalar ones; not computed".to_string()
        }),
        variance_string_stable: if cascade { verdict(&second) } else { None },
        second_moment_product: if cascade { product(&second) } else { None },
        variance_unavailable,
        vehicles,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dense::lemma1;
    use crate::vehicle::{paper_family, Strategy, VehicleModel};

    fn paper(h: f64, p: f64, n: usize) -> Platoon {
        let b = paper_family(1.0, 1.35, -0.88, 0.79, h, Strategy::HoldErrorAndControl).unwrap();
        let m = VehicleModel::from_blocks(&b);
        Platoon::independent(vec![m; n], vec![p; n]).unwrap()
    }

    /// `|T(e^{jω})|` of the paper's family from its blocks, `T = G K / (1 + G K H)` with
    /// `H(z) = (1 + h) − h z^{-1}` (section 2): independent of `F_i`'s state space.
    fn from_blocks(h: f64, w: f64) -> f64 {
        let z = Complex::new(w.cos(), w.sin());
        let one = Complex::new(1.0, 0.0);
        let (k, c, lam) = (1.35, -0.88, 0.79);
        let g = one / (z - one);
        let kk = z * (z + c) * (k / (1.0 + h)) / ((z - one) * (z + lam) * (z - h / (1.0 + h)));
        let hh = one * (1.0 + h) - one * h / z;
        (g * kk / (one + g * kk * hh)).norm()
    }

    /// The paper's loops of sections 5.2 (h = 4) and 5.5 (h = 3): the ideal norm against the
    /// blocks' own transfer, maximised on a grid of 200,000 frequencies refined by golden
    /// section, to 1e-9. Both peak just above ω = 0 and slightly above 1: with perfect links
    /// neither is string stable in the H∞ sense (by 0.069% and 1.9% per vehicle).
    #[test]
    fn the_papers_examples() {
        for (h, p, n) in [(4.0, 0.9, 10), (3.0, 0.95, 15)] {
            let s = string_stability(&paper(h, p, n));
            let ideal = s.vehicles[0].ideal.unwrap();
            let f = |w: f64| from_blocks(h, w);
            let pts = 200_000;
            let step = std::f64::consts::PI / pts as f64;
            let (want, at) = brute_max(&f, pts);
            assert!(
                (ideal.value - want).abs() <= 1e-9 * want,
                "h = {h}: {ideal:?} vs {want}"
            );
            assert!(
                (ideal.omega - at).abs() < 2.0 * step,
                "h = {h}: {ideal:?} vs {at}"
            );
            assert_eq!(s.ideal_string_stable, Some(false), "h = {h}");
            assert!(s.vehicles.iter().all(|v| v.ideal == Ok(ideal)));
            let product = s.ideal_product.unwrap();
            assert!((product.ln() - n as f64 * ideal.value.ln()).abs() < 1e-12);
        }
    }

    /// A loop that is string stable: the same controller with a longer headway (h = 6) has
    /// its peak at the structural unit gain of ω = 0.
    #[test]
    fn a_longer_headway_is_string_stable() {
        let b = paper_family(1.0, 1.35, -0.88, 0.79, 6.0, Strategy::HoldErrorAndControl).unwrap();
        let m = VehicleModel::from_blocks(&b);
        let s = string_stability(&Platoon::independent(vec![m; 3], vec![0.9; 3]).unwrap());
        let ideal = s.vehicles[0].ideal.unwrap();
        assert!((ideal.value - 1.0).abs() <= ROUNDOFF, "{ideal:?}");
        assert_eq!(s.ideal_string_stable, Some(true), "{s:?}");
    }

    /// The Markov mean transfer against the exact Markov Lemma 2 (`crate::markov`'s mean
    /// cascade, another code path): a leader `y_0(k) = cos(ω k)` at ω = 2π m / 200, the mean
    /// tracking error's steady state projected on `e^{jωk}` over whole periods after the
    /// transient (ρ(Λ1)^600 < 1e-20), which is `(1 − H(e^{jω}) T̄(e^{jω}))` times the leader's
    /// (`H(z) = (1 + h) − h z^{-1}`), so `T̄` follows and must equal the augmented transfer.
    #[test]
    fn the_markov_mean_transfer_is_the_markov_mean_recursion() {
        use platoon_channel::{MarkovChain, MarkovLinks};
        let b = paper_family(1.0, 1.35, -0.88, 0.79, 4.0, Strategy::HoldErrorAndControl).unwrap();
        let m = VehicleModel::from_blocks(&b);
        let chain = MarkovChain::gilbert_elliott(0.05, 0.3).unwrap();
        let links = MarkovLinks {
            chains: vec![chain],
            shared: false,
            arrival: vec![vec![1.0, 0.4]],
        };
        let pl = Platoon::markov(vec![m], links).unwrap();
        let (l, bb, c) = markov_mean(&pl, 0).unwrap();
        let s = string_stability(&pl);
        let peak = s.vehicles[0].mean.unwrap();
        let response = Response::new(&l, &bb, &c);
        let tbar = |w: f64| response.at(w);
        assert!((tbar(peak.omega).norm() - peak.value).abs() <= 1e-12 * peak.value);
        for m in [1usize, 3, 7, 20] {
            let w = 2.0 * std::f64::consts::PI * m as f64 / 200.0;
            let y0: Vec<f64> = (0..800).map(|k| (w * k as f64).cos()).collect();
            let got = crate::predict(&pl, &y0, &|_| {}).unwrap();
            let mut proj = Complex::new(0.0, 0.0);
            for k in 600..800 {
                proj += Complex::new(0.0, -w * k as f64).exp() * got.mean(k, 0);
            }
            // cos = (e^{jwk} + e^{-jwk})/2: the projection over whole periods is half the
            // response's complex amplitude.
            let zeta = proj / 100.0;
            let z = Complex::new(w.cos(), w.sin());
            let h = Complex::new(5.0, 0.0) - Complex::new(4.0, 0.0) / z;
            let from_recursion = (Complex::new(1.0, 0.0) - zeta) / h;
            assert!(
                (from_recursion - tbar(w)).norm() <= 1e-9 * tbar(w).norm(),
                "m = {m}: {from_recursion} vs {}",
                tbar(w)
            );
        }
    }

    /// The mean transfer against the dense Lemma 1 mean matrices: vehicle 1's block of `A` and
    /// `B` (`α_1`, `β_1`) give the same `|T̄(e^{jω})|` at the reported peak, and no frequency
    /// of a fine grid exceeds it.
    #[test]
    fn the_mean_figures_are_the_dense_mean_dynamics() {
        for (h, p) in [(4.0, 0.9), (3.0, 0.95), (2.5, 0.8)] {
            let pl = paper(h, p, 2);
            let s = string_stability(&pl);
            let d = lemma1(&pl);
            let nx = pl.vehicle(0).n_x();
            let a = d.a.view((0, 0), (nx, nx)).into_owned();
            let b = d.b.rows(0, nx).into_owned();
            let response = Response::new(&a, &b, &pl.vehicle(0).c_y);
            let at = |w: f64| response.at(w).norm();
            let m = s.vehicles[0].mean.unwrap();
            assert!(
                (at(m.omega) - m.value).abs() <= 1e-12 * m.value,
                "h = {h}: {m:?}"
            );
            let grid = (0..=100_000)
                .map(|j| at(std::f64::consts::PI * j as f64 / 100_000.0))
                .fold(0.0, f64::max);
            assert!(
                grid <= m.value * (1.0 + 1e-12),
                "h = {h}: grid {grid} above {m:?}"
            );
        }
    }

    /// `E Σ_k |y(k)|²` of the stacked positions `y_i = C_yi x_i` of every follower, by the
    /// paper's dense Lemma 2 (`lemma1`'s `A`, `B`, `calB`, `P_Θ`): the brute force the
    /// second-moment gain is checked against. One entry per follower.
    fn dense_energy(pl: &Platoon, u: &[f64]) -> Vec<f64> {
        let d = lemma1(pl);
        let n = d.a.nrows();
        let mut rows = Vec::new();
        let mut at = 0;
        for f in pl.vehicles() {
            let mut r = RowDVector::<f64>::zeros(n);
            r.columns_mut(at, f.n_x()).copy_from(&f.c_y);
            rows.push(r);
            at += f.n_x();
        }
        let mut mu = DVector::<f64>::zeros(n);
        let mut p = DMatrix::<f64>::zeros(n, n);
        let mut energy = vec![0.0; pl.len()];
        for &y in u {
            for (e, r) in energy.iter_mut().zip(&rows) {
                *e += (r * &mu)[0].powi(2) + (r * &p * r.transpose())[0];
            }
            let mu_v = &d.c_v * &mu + &d.d_v * y;
            let second_v = &d.c_v * &p * d.c_v.transpose() + &mu_v * mu_v.transpose();
            p = &d.a * &p * d.a.transpose()
                + &d.cal_b * d.p_theta_v.component_mul(&second_v) * d.cal_b.transpose();
            mu = &d.a * &mu + &d.b * y;
        }
        energy
    }

    /// A deterministic input of finite energy: `len` pseudo-random values, then zeros up to
    /// `total` steps (long enough for every response to have died out: `ρ^total < 1e-30`).
    fn burst(seed: u64, len: usize, total: usize) -> Vec<f64> {
        let mut x = seed;
        (0..total)
            .map(|k| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                if k < len {
                    (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// The second-moment gain's formula against the dense Lemma 2: for one follower and a
    /// deterministic burst `u`, `E Σ_k |y(k)|²` by the dense recursion equals
    /// `(1/2π) ∫ Γ(ω)² |U(e^{jω})|² dω` (periodic trapezoid rule on 4096 points: the integrand
    /// is analytic and periodic, so the rule's error is below ρ^4096 of it), to 1e-9; and no
    /// input's ratio `E‖y‖² / ‖u‖²` exceeds `γ²`, while a long windowed sinusoid at the peak
    /// frequency comes within 1e-3 of it (the gain is tight). `p = 1` gives the mean norm.
    #[test]
    fn the_second_moment_gain_is_the_dense_energy_gain() {
        for (h, p, st) in [
            (3.0, 0.95, Strategy::HoldErrorAndControl),
            (4.0, 0.9, Strategy::HoldErrorAndControl),
            (6.0, 0.8, Strategy::ZeroError),
            (4.0, 0.85, Strategy::ExtrapolateMeasurement),
        ] {
            let b = paper_family(1.0, 1.35, -0.88, 0.79, h, st).unwrap();
            let m = VehicleModel::from_blocks(&b);
            let pl = Platoon::independent(vec![m.clone()], vec![p]).unwrap();
            let gain = SecondMoment::new(&m, p, p * (1.0 - p)).unwrap();
            let gamma = second_moment_gain(&m, p, p * (1.0 - p)).unwrap();
            for seed in 1..4 {
                let u = burst(seed, 60, 6000);
                let dense = dense_energy(&pl, &u)[0];
                let points = 4096;
                let spectral: f64 = (0..points)
                    .map(|j| {
                        let w = 2.0 * std::f64::consts::PI * j as f64 / points as f64;
                        let uw: Complex<f64> = u
                            .iter()
                            .take(60)
                            .enumerate()
                            .map(|(k, x)| Complex::new(0.0, -w * k as f64).exp() * *x)
                            .sum();
                        gain.at(w) * uw.norm_sqr()
                    })
                    .sum::<f64>()
                    / points as f64;
                assert!(
                    (dense - spectral).abs() <= 1e-9 * dense,
                    "h = {h}, p = {p}: dense {dense} vs spectral {spectral}"
                );
                let energy: f64 = u.iter().map(|x| x * x).sum();
                assert!(dense <= gamma.value.powi(2) * energy * (1.0 + 1e-12));
            }
            // Near the supremum: a Hann-windowed cosine at the peak frequency.
            let len = 4000;
            let u: Vec<f64> = (0..len + 3000)
                .map(|k| {
                    if k < len {
                        let t = k as f64 / len as f64;
                        (std::f64::consts::PI * t).sin().powi(2) * (gamma.omega * k as f64).cos()
                    } else {
                        0.0
                    }
                })
                .collect();
            let ratio = dense_energy(&pl, &u)[0] / u.iter().map(|x| x * x).sum::<f64>();
            assert!(
                ratio <= gamma.value.powi(2) * (1.0 + 1e-12)
                    && ratio >= gamma.value.powi(2) * (1.0 - 1e-3),
                "h = {h}, p = {p}: ratio {ratio} vs γ² = {}",
                gamma.value.powi(2)
            );
            let ideal = second_moment_gain(&m, 1.0, 0.0).unwrap();
            let hinf1 = hinf(&m.alpha(1.0), &m.beta(1.0), &m.c_y).unwrap();
            assert!((ideal.value - hinf1.value).abs() <= 1e-12 * hinf1.value);
        }
    }

    /// The gain against an independent maximisation of `Γ²` on a grid refined by golden
    /// section ([`brute_max`]), to 1e-9: loops peaking inside the band, at ω = 0, and one
    /// near the second-moment stability edge, where the peak is large and narrow.
    #[test]
    fn the_second_moment_gain_is_the_supremum() {
        for (h, p) in [
            (3.0, 0.95),
            (4.0, 0.9),
            (6.0, 0.9),
            (4.0, 0.86),
            (2.5, 0.97),
        ] {
            let b = paper_family(1.0, 1.35, -0.88, 0.79, h, Strategy::HoldErrorAndControl).unwrap();
            let m = VehicleModel::from_blocks(&b);
            let q = p * (1.0 - p);
            let Some(gain) = SecondMoment::new(&m, p, q) else {
                continue;
            };
            let got = second_moment_gain(&m, p, q).unwrap();
            let (want, at) = brute_max(&|w| gain.at(w).sqrt(), 200_000);
            assert!(
                (got.value - want).abs() <= 1e-9 * want,
                "h = {h}, p = {p}: {got:?} vs {want} at {at}"
            );
        }
    }

    /// Along the string: with independent links the second follower's energy is at most
    /// `γ_2²` times the first's (its own losses included), by the dense Lemma 2 of the
    /// two-vehicle platoon, for random bursts and heterogeneous loops.
    #[test]
    fn the_second_moment_gain_bounds_the_next_vehicle() {
        let f = |h: f64, st| {
            VehicleModel::from_blocks(&paper_family(1.0, 1.35, -0.88, 0.79, h, st).unwrap())
        };
        let pl = Platoon::independent(
            vec![
                f(3.0, Strategy::HoldErrorAndControl),
                f(4.0, Strategy::ZeroError),
            ],
            vec![0.9, 0.93],
        )
        .unwrap();
        let s = string_stability(&pl);
        let g2 = s.vehicles[1].second_moment.unwrap().value;
        for seed in 1..6 {
            let e = dense_energy(&pl, &burst(seed, 80, 6000));
            assert!(
                e[1] <= g2 * g2 * e[0] * (1.0 + 1e-12),
                "seed {seed}: {e:?}, γ_2 = {g2}"
            );
        }
    }

    /// `max_ω f(ω)` over `[0, π]` and where: a grid of `points`, then golden section around
    /// the best point. The independent computation the norms are tested against.
    fn brute_max(f: &dyn Fn(f64) -> f64, points: usize) -> (f64, f64) {
        // A NaN (the tracking-error form's 0/0 at ω = 0) never wins a comparison.
        let (mut best, mut at) = (f64::NEG_INFINITY, 0.0);
        for j in 0..=points {
            let w = std::f64::consts::PI * j as f64 / points as f64;
            if f(w) > best {
                (best, at) = (f(w), w);
            }
        }
        let step = std::f64::consts::PI / points as f64;
        let (mut a, mut b) = ((at - step).max(0.0), (at + step).min(std::f64::consts::PI));
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..200 {
            let (x1, x2) = (b - g * (b - a), a + g * (b - a));
            if f(x1) > f(x2) {
                b = x2;
            } else {
                a = x1;
            }
        }
        let mid = 0.5 * (a + b);
        if f(mid) > best {
            (f(mid), mid)
        } else {
            (best, at)
        }
    }
}
