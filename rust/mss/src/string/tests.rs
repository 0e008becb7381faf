//! The string-stability figures against independent computations: the paper family's own
//! transfer, the dense Lemma 1 mean and energy recursions, a grid-and-golden-section search.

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

/// An infinite figure (a loop unstable, a moment diverging) decides "not string stable";
/// one not computed for the links leaves the verdict open; the reasons name the first
/// vehicle whose figure is infinite.
#[test]
fn an_infinite_figure_decides_and_a_missing_one_does_not() {
    let one = Ok(Peak {
        value: 1.0,
        omega: 0.0,
    });
    assert_eq!(verdict(&[one, one]), Some(true));
    assert_eq!(verdict(&[one, Err(Missing::NotComputed)]), None);
    for m in [
        Missing::UnstableWithPerfectLinks,
        Missing::MeanDiverges,
        Missing::VarianceDiverges,
    ] {
        assert_eq!(
            verdict(&[Err(Missing::NotComputed), Err(m)]),
            Some(false),
            "{m:?}"
        );
    }
    let vehicles: Vec<VehicleString> = [one, Err(Missing::VarianceDiverges)]
        .into_iter()
        .enumerate()
        .map(|(i, f)| VehicleString {
            index: i + 1,
            ideal: one,
            mean: one,
            second_moment: f,
        })
        .collect();
    assert_eq!(
        reason(&vehicles, |v| v.second_moment).as_deref(),
        Some("the variance diverges at vehicle 2")
    );
    assert_eq!(reason(&vehicles, |v| v.ideal), None);
}
