//! The look-ahead model against three independent computations: the paper's predecessor-only
//! implementation (Lemma 2 by `predict`, on the one-link case), its own dense platoon operator
//! (the per-vehicle conditions against the whole platoon's radii), and Monte Carlo of the
//! per-vehicle equations (the dense moments, for leader–predecessor and two-ahead topologies
//! with correlated outcomes).

use super::*;
use crate::{Platoon, Strategy, VehicleModel};

/// One CC vehicle as SUMO steps it, `[y, v, a, u]` with `u` the command of the step before:
/// the replica the presets' tests step by hand (`plexe::tests`, `linear::tests`).
#[derive(Clone, Copy, Default, Debug)]
pub(super) struct Car {
    pub(super) y: f64,
    pub(super) v: f64,
    pub(super) a: f64,
    pub(super) u: f64,
}

impl Car {
    /// The command `u`, then the engine lag, then SUMO's Euler step.
    pub(super) fn step(&self, u: f64, dt: f64, tau: f64) -> Car {
        let alpha = dt / (tau + dt);
        let a = alpha * u + (1.0 - alpha) * self.a;
        let v = self.v + dt * a;
        Car {
            y: self.y + dt * v,
            v,
            a,
            u,
        }
    }
}

/// A small deterministic generator (the tests' own; the model has no randomness).
pub(super) struct Lcg(pub(super) u64);

impl Lcg {
    pub(super) fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    pub(super) fn between(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    pub(super) fn matrix(&mut self, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| self.between(-scale, scale))
    }
}

/// Common-shock outcomes `θ_ℓ = s b_ℓ` (`s ~ Bern(shock)`, `b_ℓ ~ Bern(p_ℓ / shock)`):
/// `Cov(θ_ℓ, θ_m) = p_ℓ p_m (1/shock - 1)`, `Var θ_ℓ = p_ℓ (1 - p_ℓ)`.
pub(super) fn common_shock(p: &[f64], shock: f64) -> DMatrix<f64> {
    DMatrix::from_fn(p.len(), p.len(), |l, m| {
        if l == m {
            p[l] * (1.0 - p[l])
        } else {
            p[l] * p[m] * (1.0 / shock - 1.0)
        }
    })
}

/// The paper's loop, one link from the predecessor: the dense look-ahead moments equal
/// Lemma 2 as `predict` computes it (structured, block by block), and the per-vehicle radii
/// equal the paper's `ρ(α_i)` and `ρ(α_i ⊗ α_i + [P_Θ]_ii (B C_v ⊗ B C_v))`. Both sides are
/// accurate to ~`eps κ` of recursions whose operators have radius below 1 (so errors do not
/// grow): the means relative to the positions they come from, the (centred) variances
/// relative to themselves. 1e-10 and 1e-9 are far above what is measured (1.5e-15, 8e-13)
/// and far below any wrong term (1e-3 or more).
#[test]
fn the_paper_model_is_the_one_link_case() {
    let family = [
        (
            1.0,
            1.35,
            -0.88,
            0.79,
            4.0,
            Strategy::HoldErrorAndControl,
            0.9,
        ),
        (0.95, 1.3, -0.86, 0.8, 3.8, Strategy::ZeroError, 0.85),
        (
            1.05,
            1.4,
            -0.89,
            0.77,
            4.2,
            Strategy::ExtrapolateMeasurement,
            0.95,
        ),
    ];
    let models: Vec<VehicleModel> = family
        .iter()
        .map(|&(g, k, c, l, h, s, _)| {
            VehicleModel::from_blocks(&crate::vehicle::paper_family(g, k, c, l, h, s).unwrap())
        })
        .collect();
    let p: Vec<f64> = family.iter().map(|f| f.6).collect();
    let cov = common_shock(&p, 0.97);
    let platoon = Platoon::new(models.clone(), p.clone(), cov.clone()).unwrap();
    let la = LookAheadPlatoon::new(
        1,
        models
            .iter()
            .enumerate()
            .map(|(i, f)| LookAheadVehicle::from_paper(f, i))
            .collect(),
        p,
        cov,
    )
    .unwrap();
    let profile: Vec<f64> = (0..60)
        .map(|k| {
            let t = k as f64;
            if t < 20.0 {
                t * t / 20.0
            } else {
                20.0 + 2.0 * (t - 20.0)
            }
        })
        .collect();
    // The same leader in metres, kilometres and millimetres: the comparison is relative, so
    // it holds at every scale.
    for unit in [1.0, 1e-3, 1e3] {
        let y0: Vec<f64> = profile.iter().map(|y| y * unit).collect();
        let want = crate::predict(&platoon, &y0, &|_| {}).unwrap();
        let got = Dense::of(&la).moments(
            &y0.iter()
                .map(|y| DVector::from_element(1, *y))
                .collect::<Vec<_>>(),
        );
        for (k, row) in got.iter().enumerate() {
            for (i, &(mean, variance)) in row.iter().enumerate() {
                // The mean is computed from positions of size |y0(k)|; the variance from
                // centred moments, so relative to itself. Measured: 1.5e-15 and 8e-13.
                let (m, v) = (want.mean(k, i), want.variance(k, i));
                assert!(
                    (mean - m).abs() <= 1e-10 * y0[k].abs().max(unit),
                    "unit {unit}, k {k} vehicle {i}: mean {mean} against {m}"
                );
                assert!(
                    (variance - v).abs() <= 1e-9 * v,
                    "unit {unit}, k {k} vehicle {i}: variance {variance} against {v}"
                );
            }
        }
        // Not vacuous: the losses leave a variance of the size of the means' changes.
        assert!(
            got[40].iter().all(|&(_, v)| v > 1e-3 * unit * unit),
            "{:?}",
            got[40]
        );
    }
    let radii = conditions(&la).unwrap();
    for (i, r) in radii.iter().enumerate() {
        let t = platoon.terms(i);
        let rho = spectral_radius(&t.alpha).unwrap();
        let rho2 =
            crate::spectral::second_moment_radius(&t.alpha, &t.bcv, platoon.p_theta().get(i, i))
                .unwrap();
        assert!(
            (r.mean - rho).abs() <= 1e-9,
            "{i}: {} against {rho}",
            r.mean
        );
        assert!(
            (r.second_moment - rho2).abs() <= 1e-9,
            "{i}: {} against {rho2}",
            r.second_moment
        );
    }
}

/// A random follower of `n` states hearing `senders` (each link `n_v = 2` inputs of the
/// sender's `n_s = 2` signals), with a radar term on its predecessor.
pub(super) fn vehicle(g: &mut Lcg, n: usize, senders: &[usize], scale: f64) -> LookAheadVehicle {
    LookAheadVehicle {
        a: g.matrix(n, n, scale),
        g: g.matrix(n, 2, 0.3),
        links: senders
            .iter()
            .map(|&sender| Link {
                sender,
                b: g.matrix(n, 2, 0.5),
                c: g.matrix(2, n, scale),
                d: g.matrix(2, 2, 0.5),
            })
            .collect(),
        s: g.matrix(2, n, 1.0),
        c_zeta: RowDVector::from_fn(n, |_, _| g.between(-1.0, 1.0)),
        d_zeta: RowDVector::from_fn(2, |_, _| g.between(-1.0, 1.0)),
    }
}

/// Leader–predecessor (CACC's topology) and predecessor plus two-ahead, each with correlated
/// outcomes.
pub(super) fn topologies(g: &mut Lcg, scale: f64) -> Vec<LookAheadPlatoon> {
    let shapes: [&[&[usize]]; 2] = [&[&[0], &[1, 0], &[2, 0]], &[&[0], &[1, 0], &[2, 1]]];
    shapes
        .iter()
        .map(|shape| {
            let vehicles: Vec<LookAheadVehicle> = shape
                .iter()
                .enumerate()
                .map(|(i, senders)| vehicle(g, 2 + i % 2, senders, scale))
                .collect();
            let links: usize = vehicles.iter().map(|v| v.links.len()).sum();
            let p: Vec<f64> = (0..links).map(|_| g.between(0.55, 0.85)).collect();
            let cov = common_shock(&p, 0.9);
            LookAheadPlatoon::new(2, vehicles, p, cov).unwrap()
        })
        .collect()
}

/// The per-vehicle conditions equal the whole platoon's: `ρ(M̄) = max_i ρ(α_i)` (the platoon
/// matrix is block lower triangular) and the platoon's second-moment radius is the largest
/// per-vehicle one, the pair blocks dominated by the diagonal ones also with several links
/// per vehicle and correlated outcomes. Tolerances as in tests/structured_vs_dense.rs: a
/// dense eigenvalue moves by ~`eps κ`, with `κ` the eigenvector condition, squared on the
/// Kronecker operator; these operators are of size ≤ 64, so 1e-7 and 1e-6 relative.
#[test]
fn per_vehicle_radii_are_the_platoon_radii() {
    let mut g = Lcg(35);
    let mut cases = 0;
    for _ in 0..40 {
        for la in topologies(&mut g, 0.8) {
            let per = conditions(&la).unwrap();
            let whole = Dense::of(&la).radii().unwrap();
            let mean = per.iter().map(|r| r.mean).fold(0.0, f64::max);
            let second = per.iter().map(|r| r.second_moment).fold(0.0, f64::max);
            assert!(
                (mean - whole.mean).abs() <= 1e-7 * whole.mean,
                "{mean} against {}",
                whole.mean
            );
            assert!(
                (second - whole.second_moment).abs() <= 1e-6 * whole.second_moment,
                "{second} against {}",
                whole.second_moment
            );
            cases += 1;
        }
    }
    assert_eq!(cases, 80);
}

/// The dense moments against Monte Carlo of the per-vehicle equations themselves (not the
/// dense matrices), for both topologies, leader signals a ramp in position with a constant
/// speed. With `R` runs, the sample mean of `ζ_i(k)` is within `6 σ/√R` of the true mean and
/// the sample variance within `6 √((μ4 - σ⁴)/R)` of the true variance (normal limits; `μ4`
/// the sample fourth central moment): over the 2 × 3 × 16 points tested, a false failure has
/// probability below 1e-6, and the run is seeded. Ignoring the outcomes' correlation moves the
/// variances by far more than these bounds (checked below).
#[test]
fn dense_moments_match_monte_carlo() {
    let mut g = Lcg(7);
    let steps = 16;
    let runs = 40_000;
    let s0: Vec<DVector<f64>> = (0..steps)
        .map(|k| DVector::from_vec(vec![k as f64, 1.0]))
        .collect();
    for la in topologies(&mut g, 0.6) {
        let want = Dense::of(&la).moments(&s0);
        let uncorrelated = Dense::of(&LookAheadPlatoon {
            cov: Covariance::Diagonal((0..la.p.len()).map(|l| la.cov.get(l, l)).collect()),
            ..la.clone()
        })
        .moments(&s0);
        let n = la.vehicles.len();
        let links: usize = la.p.len();
        // Per point, the runs' values.
        let mut values = vec![Vec::with_capacity(runs); steps * n];
        let mut rng = Lcg(11);
        let shock = 0.9;
        for _ in 0..runs {
            let mut x: Vec<DVector<f64>> = la.zero_states();
            for (k, s_lead) in s0.iter().enumerate() {
                let shared = rng.uniform() < shock;
                let theta: Vec<f64> = (0..links)
                    .map(|l| f64::from(u8::from(shared && rng.uniform() < la.p[l] / shock)))
                    .collect();
                let signals: Vec<DVector<f64>> = std::iter::once(s_lead.clone())
                    .chain(la.vehicles.iter().zip(&x).map(|(v, xi)| &v.s * xi))
                    .collect();
                let mut next = Vec::with_capacity(n);
                for (i, v) in la.vehicles.iter().enumerate() {
                    let zeta = (&v.c_zeta * &x[i])[0] + (&v.d_zeta * &signals[i])[0];
                    values[k * n + i].push(zeta);
                    let mut xn = &v.a * &x[i] + &v.g * &signals[i];
                    for (link, l) in v.links.iter().zip(la.links_of(i)) {
                        xn += theta[l]
                            * &link.b
                            * (&link.c * &x[i] + &link.d * &signals[link.sender]);
                    }
                    next.push(xn);
                }
                x = next;
            }
        }
        let mut moved = 0;
        for k in 1..steps {
            for i in 0..n {
                let v = &values[k * n + i];
                let r = v.len() as f64;
                let m = v.iter().sum::<f64>() / r;
                let var = v.iter().map(|z| (z - m).powi(2)).sum::<f64>() / (r - 1.0);
                let m4 = v.iter().map(|z| (z - m).powi(4)).sum::<f64>() / r;
                let (tm, tv) = want[k][i];
                assert!(
                    (m - tm).abs() <= 6.0 * (tv / r).sqrt() + 1e-12,
                    "k {k} vehicle {i}: mean {m} against {tm}"
                );
                let sd_var = ((m4 - var * var).max(0.0) / r).sqrt();
                assert!(
                    (var - tv).abs() <= 6.0 * sd_var + 1e-12,
                    "k {k} vehicle {i}: variance {var} against {tv} (sd {sd_var})"
                );
                if (uncorrelated[k][i].1 - tv).abs() > 6.0 * sd_var {
                    moved += 1;
                }
            }
        }
        assert!(moved > 0, "the correlation is visible in the variances");
    }
}

/// Bad shapes and a link from behind are refused, naming the vehicle and the link.
#[test]
fn malformed_platoons_are_refused() {
    let mut g = Lcg(3);
    let mut v = vec![vehicle(&mut g, 2, &[0], 0.5), vehicle(&mut g, 2, &[2], 0.5)];
    let err =
        LookAheadPlatoon::new(2, v.clone(), vec![0.9, 0.9], DMatrix::zeros(2, 2)).unwrap_err();
    assert_eq!(
        err,
        LookAheadError::NotAhead {
            vehicle: 2,
            link: 0,
            sender: 2
        }
    );
    v[1].links[0].sender = 1;
    let err = LookAheadPlatoon::new(2, v.clone(), vec![0.9], DMatrix::zeros(2, 2)).unwrap_err();
    assert!(
        matches!(err, LookAheadError::Links { what: "p", .. }),
        "{err}"
    );
    v[1].links[0].d = DMatrix::zeros(2, 3);
    let err = LookAheadPlatoon::new(2, v, vec![0.9, 0.9], DMatrix::zeros(2, 2)).unwrap_err();
    assert!(err.to_string().contains("link 0's D"), "{err}");
}

/// The joint law of a follower's links reproduces the covariance the theory uses: total mass
/// 1, the marginals `p_ℓ`, and `E[θ_ℓ θ_m] − p_ℓ p_m = [P_Θ]_ℓm`, for independent links and a
/// common shock. Exact sums of a few products: 1e-15 relative.
#[test]
fn outcome_patterns_have_the_links_covariance() {
    let mut g = Lcg(4);
    for shared in [false, true] {
        let vehicles = vec![
            vehicle(&mut g, 2, &[0], 0.5),
            vehicle(&mut g, 3, &[1, 0], 0.5),
        ];
        let p = vec![0.8, 0.7, 0.6];
        let cov = match shared {
            false => Covariance::Diagonal(p.iter().map(|p| p * (1.0 - p)).collect()),
            true => Covariance::CommonShock {
                diag: p.iter().map(|p| p * (1.0 - p)).collect(),
                p: p.clone(),
                scale: 1.0 / 0.9 - 1.0,
            },
        };
        let la = LookAheadPlatoon::new(2, vehicles, p.clone(), cov).unwrap();
        for i in 0..2 {
            let pat = la.outcome_patterns(i).unwrap();
            let ids: Vec<usize> = la.links_of(i).collect();
            let total: f64 = pat.iter().map(|x| x.0).sum();
            assert!((total - 1.0).abs() <= 1e-15, "{total}");
            for (a, &l) in ids.iter().enumerate() {
                for (b, &m) in ids.iter().enumerate() {
                    let both: f64 = pat
                        .iter()
                        .filter(|(_, r)| r >> a & 1 == 1 && r >> b & 1 == 1)
                        .map(|x| x.0)
                        .sum();
                    let want = la.cov.get(l, m) + p[l] * p[m];
                    assert!(
                        (both - want).abs() <= 1e-15,
                        "{shared} {i}: {both} vs {want}"
                    );
                }
            }
        }
        // A general covariance has no joint law of its own.
        let general =
            LookAheadPlatoon::new(2, la.vehicles.clone(), p.clone(), common_shock(&p, 0.9))
                .unwrap();
        assert_eq!(general.outcome_patterns(1), None);
        assert_eq!(fourth_moment_radii(&general)[1], None);
    }
}

/// The fourth-moment radius on symmetric 4-tensors equals the radius of the full Kronecker
/// operator `Σ w M⊗M⊗M⊗M` (size n⁴, an independent computation), for followers with two
/// links under a common shock. Both are dense eigenvalues of operators of size ≤ 81:
/// 1e-8 relative.
#[test]
fn fourth_moment_radii_are_the_kronecker_radii() {
    let mut g = Lcg(11);
    for _ in 0..10 {
        let vehicles = vec![
            vehicle(&mut g, 2, &[0], 0.6),
            vehicle(&mut g, 3, &[1, 0], 0.6),
        ];
        let p = vec![0.85, 0.75, 0.65];
        let cov = Covariance::CommonShock {
            diag: p.iter().map(|p| p * (1.0 - p)).collect(),
            p: p.clone(),
            scale: 1.0 / 0.92 - 1.0,
        };
        let la = LookAheadPlatoon::new(2, vehicles, p, cov).unwrap();
        let got = fourth_moment_radii(&la);
        for (i, r) in got.iter().enumerate() {
            let n = la.vehicles[i].n_x();
            let mut full = DMatrix::zeros(n.pow(4), n.pow(4));
            for (w, mask) in la.outcome_patterns(i).unwrap() {
                let m = la.jump_matrix(i, mask);
                full += w * m.kronecker(&m).kronecker(&m).kronecker(&m);
            }
            // The full operator's eigenvalues repeat exactly (it commutes with the permutations
            // of the four factors), where the Schur iteration at tolerance ε can stall: at
            // 1e-13 relative to its norm, it converges, and moves the radius by about that.
            let tol = 1e-13 * full.norm();
            let schur = full.try_schur(tol, 100_000).expect("converges");
            let want = schur
                .complex_eigenvalues()
                .iter()
                .map(|l| l.norm())
                .fold(0.0, f64::max);
            let r = r.unwrap();
            assert!((r - want).abs() <= 1e-8 * want, "{i}: {r} vs {want}");
        }
    }
}
