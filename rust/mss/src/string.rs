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
    /// A link ahead (or its own) has one zero at z = 1: a loss changes what it carries even at
    /// constant speed, so after a change of the leader's speed a variance remains that never
    /// decays, and the mean-square gain from the leader's acceleration is infinite
    /// ([`crate::lookahead::string`]).
    CruiseVariance,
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
            Missing::CruiseVariance => format!("a loss at vehicle {index} changes what a link carries even at constant speed, so a change of speed leaves a variance that never decays"),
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
pub(crate) fn verdict(peaks: &[Figure]) -> Option<bool> {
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
mod tests;
