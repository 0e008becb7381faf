//! The leader-input gains against independent computations: the paper-model figures of
//! [`crate::string`] (grid-free) on predecessor-following cascades, the dense whole-platoon
//! covariance recursion by Parseval, and a dense uniform grid.

use super::*;
use crate::lookahead::plexe::{self, *};
use crate::lookahead::{Dense, LookAheadVehicle};
use crate::vehicle::{paper_family, Strategy, VehicleModel};
use platoon_channel::Covariance;

fn paper_loop(h: f64) -> VehicleModel {
    let b = paper_family(1.0, 1.35, -0.88, 0.79, h, Strategy::HoldErrorAndControl).unwrap();
    VehicleModel::from_blocks(&b)
}

/// `n` copies of the paper's loop as one-link look-ahead loops, each hearing the one ahead.
fn paper_cascade(f: &VehicleModel, p: f64, n: usize, cov: Option<f64>) -> LookAheadPlatoon {
    let vehicles: Vec<LookAheadVehicle> =
        (0..n).map(|i| LookAheadVehicle::from_paper(f, i)).collect();
    let q = p * (1.0 - p);
    let cov = match cov {
        None => Covariance::Diagonal(vec![q; n]),
        Some(rho) => Covariance::Dense(DMatrix::from_fn(
            n,
            n,
            |a, b| {
                if a == b {
                    q
                } else {
                    rho * q
                }
            },
        )),
    };
    LookAheadPlatoon::new(1, vehicles, vec![p; n], cov).unwrap()
}

fn plexe_mix(n: usize, p: f64, shock: Option<f64>) -> LookAheadPlatoon {
    let (dt, tau) = (0.1, 0.5);
    let vehicles: Vec<LookAheadVehicle> = (1..=n)
        .map(|i| match i % 4 {
            1 => cacc(&Cacc::default(), dt, tau, i),
            2 => ploeg(&Ploeg::default(), dt, tau, i),
            3 => flatbed(&Flatbed::default(), dt, tau, i),
            _ => cacc(&Cacc::default(), dt, tau, i),
        })
        .collect();
    let links: usize = vehicles.iter().map(|v| v.links.len()).sum();
    let ps = vec![p; links];
    let diag = ps.iter().map(|p| p * (1.0 - p)).collect();
    let cov = match shock {
        None => Covariance::Diagonal(diag),
        Some(s) => Covariance::CommonShock {
            diag,
            p: ps.clone(),
            scale: 1.0 / s - 1.0,
        },
    };
    LookAheadPlatoon::new(plexe::SIGNALS, vehicles, ps, cov).unwrap()
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs())
}

/// Homogeneous predecessor-following: `T_{0i} = T^i`, so the ideal and mean gains are the
/// loop's grid-free norms ([`crate::string::hinf`]) to the power `i`, and the verdicts are the
/// paper model's; the mean-square gains are at least the mean ones. Both the paper's
/// string-unstable `h = 4` and a stable `h = 6`.
#[test]
fn predecessor_following_gains_are_the_paper_models() {
    for (h, p) in [(4.0, 0.9), (6.0, 0.95), (4.0, 0.97)] {
        let f = paper_loop(h);
        let la = paper_cascade(&f, p, 4, None);
        let s = leader_string(
            &la,
            None,
            &[DVector::from_element(1, 1.0)],
            1.0,
            None,
            BUDGET,
        );
        let ideal = crate::string::hinf(&f.alpha(1.0), &f.beta(1.0), &f.c_y).unwrap();
        let mean = crate::string::hinf(&f.alpha(p), &f.beta(p), &f.c_y).unwrap();
        let gamma = crate::string::second_moment_gain(&f, p, p * (1.0 - p)).unwrap();
        for v in &s.vehicles {
            let i = v.index as i32;
            let (gi, gm) = (v.ideal.unwrap(), v.mean.unwrap());
            assert!(
                close(gi.value, ideal.value.powi(i), 1e-9),
                "h {h}: {v:?} vs {ideal:?}"
            );
            assert!(
                close(gm.value, mean.value.powi(i), 1e-9),
                "h {h}: {v:?} vs {mean:?}"
            );
            let g2 = v.second_moment.unwrap().value;
            assert!(g2 >= gm.value * (1.0 - 1e-12), "{v:?} vs {gamma:?}");
        }
        let paper = crate::string::string_stability(
            &crate::Platoon::independent(vec![f.clone(); 4], vec![p; 4]).unwrap(),
        );
        assert_eq!(s.ideal_string_stable, paper.ideal_string_stable, "h {h}");
        assert_eq!(s.mean_string_stable, paper.mean_string_stable, "h {h}");
    }
}

/// `Σ_k E a_i(k)²` for the leader `y_0`, by the dense whole-platoon recursion (Lemma 2 on
/// `X` of the loops with their lagged positions, the accelerations read from it): independent
/// of the Gramians and of the frequency domain.
fn energy(
    la: &LookAheadPlatoon,
    taps: &[DVector<f64>],
    ts: f64,
    y0: &[f64],
    steps: usize,
) -> Vec<f64> {
    let lagged = with_lags(la);
    let d = Dense::of(&lagged);
    let tx = d.m_bar.nrows();
    let mut out_rows = DMatrix::zeros(la.vehicles.len(), tx);
    let mut at = 0;
    for (i, (v, c)) in lagged
        .vehicles
        .iter()
        .zip(acceleration_rows(la, ts))
        .enumerate()
    {
        out_rows.view_mut((i, at), (1, v.n_x())).copy_from(&c);
        at += v.n_x();
    }
    let b: Vec<DMatrix<f64>> = d
        .n_link
        .iter()
        .map(|n| n.columns(0, tx).into_owned())
        .collect();
    let (mut m, mut p) = (DVector::zeros(tx), DMatrix::zeros(tx, tx));
    let mut e = vec![0.0; la.vehicles.len()];
    let y = |k: isize| {
        if k >= 0 && (k as usize) < y0.len() {
            y0[k as usize]
        } else {
            0.0
        }
    };
    for k in 0..steps {
        let mean = &out_rows * &m;
        let var = &out_rows * &p * out_rows.transpose();
        for i in 0..e.len() {
            e[i] += mean[i] * mean[i] + var[(i, i)];
        }
        let mut s = DVector::zeros(taps[0].len());
        for (dly, t) in taps.iter().enumerate() {
            s += t * y(k as isize - dly as isize);
        }
        let mut z = DVector::zeros(tx + s.len());
        z.rows_mut(0, tx).copy_from(&m);
        z.rows_mut(tx, s.len()).copy_from(&s);
        let g: Vec<DVector<f64>> = d.n_link.iter().map(|n| n * &z).collect();
        let mut next = &d.m_bar * &p * d.m_bar.transpose();
        for l in 0..b.len() {
            for q in 0..b.len() {
                let c = d.cov[(l, q)];
                if c != 0.0 {
                    next += c * (&b[l] * &p * b[q].transpose() + &g[l] * g[q].transpose());
                }
            }
        }
        m = &d.m_bar * &m + &d.u_bar * &s;
        p = next;
    }
    e
}

/// The same energies by Parseval from `Γ_i(ω)²`: `(1/π) ∫_0^π Γ_i² |A_0|² dω` with
/// `A_0 = D Y_0` the leader's acceleration, by the trapezoidal rule (exponentially accurate
/// for a smooth periodic integrand).
fn parseval(la: &LookAheadPlatoon, taps: &[DVector<f64>], ts: f64, y0: &[f64]) -> Vec<f64> {
    let lagged = with_lags(la);
    let sys = System::new(&lagged, taps);
    let n = la.vehicles.len();
    let gram = Gramians::new(&lagged, &sys.rows, n, &acceleration_rows(la, ts));
    let m = 4096;
    let mut e = vec![0.0; n];
    for j in 0..=m {
        let w = PI * j as f64 / m as f64;
        let y: C = y0
            .iter()
            .enumerate()
            .map(|(k, v)| C::from_polar(*v, -w * k as f64))
            .sum();
        let weight = if j == 0 || j == m { 0.5 } else { 1.0 } / m as f64;
        let d2 = ((2.0 - 2.0 * w.cos()) / (ts * ts)).powi(2);
        for (i, g) in sys.squares(w, n, Some((&gram, ts))).into_iter().enumerate() {
            e[i] += weight * g * d2 * y.norm_sqr();
        }
    }
    e
}

/// The mean-square gain's symbol is the energy: for a leader manoeuvre of finite energy, the
/// dense time-domain sum and Parseval's integral of `Γ_i²` agree to 1e-8, for a Plexe mix
/// with independent and with correlated (common-shock) links, and for a paper cascade with a
/// dense correlation, and at scales 1e±3 of the manoeuvre (the energy scales by 1e±6).
#[test]
fn the_second_moment_gain_is_the_energy() {
    let y0: Vec<f64> = (0..40)
        .map(|k| ((k as f64) * 0.37).sin() * (1.0 + 0.1 * k as f64))
        .collect();
    let cases: Vec<(LookAheadPlatoon, Vec<DVector<f64>>, f64)> = vec![
        (plexe_mix(4, 0.7, None), beacon_taps(0.1), 0.1),
        (plexe_mix(4, 0.7, Some(0.8)), beacon_taps(0.1), 0.1),
        (
            paper_cascade(&paper_loop(6.0), 0.95, 3, Some(0.4)),
            vec![DVector::from_element(1, 1.0)],
            1.0,
        ),
    ];
    for (la, taps, ts) in &cases {
        for scale in [1e-3, 1.0, 1e3] {
            let y: Vec<f64> = y0.iter().map(|v| v * scale).collect();
            let (t, f) = (energy(la, taps, *ts, &y, 3000), parseval(la, taps, *ts, &y));
            for i in 0..t.len() {
                assert!(
                    close(t[i], f[i], 1e-8),
                    "follower {}: {} vs {} ({t:?})",
                    i + 1,
                    t[i],
                    f[i]
                );
            }
        }
    }
}

/// Every peak is at least the maximum of a uniform grid of 20,000 frequencies, and is the value
/// of the response at its own frequency: on Plexe mixes, independent and correlated, and on
/// the three-link linear controllers' two-predecessor platoon.
#[test]
fn peaks_are_the_maxima() {
    for la in [plexe_mix(6, 0.8, None), plexe_mix(5, 0.6, Some(0.7))] {
        let taps = beacon_taps(0.1);
        let s = leader_string(&la, None, &taps, 0.1, None, BUDGET);
        let mean = System::new(&la, &taps);
        let lagged = with_lags(&la);
        let var = System::new(&lagged, &taps);
        let gram = Gramians::new(
            &lagged,
            &var.rows,
            la.vehicles.len(),
            &acceleration_rows(&la, 0.1),
        );
        let gram = Some((&gram, 0.1));
        let pts = 20_000;
        let n = la.vehicles.len();
        let mut best = vec![[0.0f64; 2]; n];
        for j in 0..=pts {
            let w = PI * j as f64 / pts as f64;
            let (m, g) = (mean.squares(w, n, None), var.squares(w, n, gram));
            for i in 0..n {
                best[i][0] = best[i][0].max(m[i].sqrt());
                best[i][1] = best[i][1].max(g[i].sqrt());
            }
        }
        for (i, v) in s.vehicles.iter().enumerate() {
            let (m, g) = (v.mean.unwrap(), v.second_moment.unwrap());
            assert!(
                m.value >= best[i][0] * (1.0 - 1e-12),
                "{v:?} vs {:?}",
                best[i]
            );
            assert!(
                g.value >= best[i][1] * (1.0 - 1e-12),
                "{v:?} vs {:?}",
                best[i]
            );
            assert!(close(
                mean.squares(m.omega, n, None)[i].sqrt(),
                m.value,
                1e-12
            ));
            assert!(close(
                var.squares(g.omega, n, gram)[i].sqrt(),
                g.value,
                1e-12
            ));
            assert!(g.value >= m.value * (1.0 - 1e-12));
        }
        assert!(s.limit.is_none());
    }
}

/// What does not exist is said: a loop unstable with perfect links makes it and everything
/// behind it infinite, named by the first; a budget too small computes nothing and says so.
#[test]
fn missing_figures_are_said() {
    let f = paper_loop(4.0);
    let mut bad = f.clone();
    bad.a *= 1.5;
    let vehicles = vec![
        LookAheadVehicle::from_paper(&f, 0),
        LookAheadVehicle::from_paper(&bad, 1),
        LookAheadVehicle::from_paper(&f, 2),
    ];
    let q = 0.09;
    let la =
        LookAheadPlatoon::new(1, vehicles, vec![0.9; 3], Covariance::Diagonal(vec![q; 3])).unwrap();
    let s = leader_string(
        &la,
        None,
        &[DVector::from_element(1, 1.0)],
        1.0,
        None,
        BUDGET,
    );
    assert!(s.vehicles[0].ideal.is_ok());
    assert_eq!(s.vehicles[1].ideal, Err(Missing::UnstableWithPerfectLinks));
    assert_eq!(s.vehicles[2].ideal, Err(Missing::UnstableWithPerfectLinks));
    assert_eq!(s.ideal_string_stable, Some(false));
    assert_eq!(
        s.ideal_reason.as_deref(),
        Some("the loop of vehicle 2 is unstable with perfect links")
    );
    // The paper's h = 6 loop at p = 0.8 is not mean-square stable (radius 1.018): the
    // mean-square gains are infinite, the others finite.
    let la = paper_cascade(&paper_loop(6.0), 0.8, 3, None);
    let s = leader_string(
        &la,
        None,
        &[DVector::from_element(1, 1.0)],
        1.0,
        None,
        BUDGET,
    );
    assert!(s
        .vehicles
        .iter()
        .all(|v| v.mean.is_ok() && v.second_moment == Err(Missing::VarianceDiverges)));
    assert_eq!(s.variance_string_stable, Some(false));
    assert_eq!(
        s.variance_reason.as_deref(),
        Some("the variance diverges at vehicle 1")
    );
    let none = leader_string(
        &plexe_mix(3, 0.8, None),
        None,
        &beacon_taps(0.1),
        0.1,
        None,
        0.0,
    );
    assert!(none
        .vehicles
        .iter()
        .all(|v| v.ideal == Err(Missing::NotComputed)));
    assert_eq!(none.verdict(), None);
    assert!(none.limit.unwrap().contains("first 0 of 3"));
}
