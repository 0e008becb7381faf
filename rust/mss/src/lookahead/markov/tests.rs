//! Bursty look-ahead links against independent computations: the Bernoulli model (a chain
//! whose states all deliver alike), and the product-chain operators and per-mode mean
//! recursion of the whole platoon, formed densely.

use super::*;
use crate::lookahead::plexe::{self, *};
use crate::lookahead::tests::Lcg;
use crate::lookahead::{conditions, moments as bernoulli, Dense};
use platoon_channel::{Covariance, MarkovChain};

fn ge(gb: f64, bg: f64) -> MarkovChain {
    MarkovChain::gilbert_elliott(gb, bg).unwrap()
}

/// A Plexe mix, its links' chains (per link, or shared), and the platoon at the marginals.
fn plexe_mix(
    n: usize,
    shared: bool,
    arrival: impl Fn(usize) -> Vec<f64>,
) -> (LookAheadPlatoon, MarkovLinks) {
    let (dt, tau) = (0.1, 0.5);
    let vehicles: Vec<LookAheadVehicle> = (1..=n)
        .map(|i| match i % 3 {
            1 => cacc(&Cacc::default(), dt, tau, i),
            2 => ploeg(&Ploeg::default(), dt, tau, i),
            _ => flatbed(&Flatbed::default(), dt, tau, i),
        })
        .collect();
    let links: usize = vehicles.iter().map(|v| v.links.len()).sum();
    let chains = MarkovLinks {
        chains: match shared {
            true => vec![ge(0.05, 0.3)],
            false => (0..links)
                .map(|l| ge(0.02 + 0.01 * l as f64, 0.2 + 0.05 * l as f64))
                .collect(),
        },
        shared,
        arrival: (0..links).map(&arrival).collect(),
    };
    let p: Vec<f64> = (0..links).map(|l| chains.marginal(l)).collect();
    let la =
        LookAheadPlatoon::new(plexe::SIGNALS, vehicles, p, chains.marginal_covariance()).unwrap();
    (la, chains)
}

/// Tiny random look-ahead loops (two states, one signal), each follower hearing its
/// predecessor and, from the second on, the leader.
fn tiny(n: usize, shared: bool, rng: &mut Lcg) -> (LookAheadPlatoon, MarkovLinks) {
    let mut vehicles = Vec::new();
    for i in 1..=n {
        let senders: Vec<usize> = if i == 1 { vec![0] } else { vec![i - 1, 0] };
        vehicles.push(LookAheadVehicle {
            a: rng.matrix(2, 2, 0.6),
            g: DMatrix::zeros(2, 1),
            links: senders
                .iter()
                .map(|&s| Link {
                    sender: s,
                    b: rng.matrix(2, 1, 0.5),
                    c: rng.matrix(1, 2, 0.5),
                    d: rng.matrix(1, 1, 1.0),
                })
                .collect(),
            s: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
            c_zeta: RowDVector::from_row_slice(&[1.0, -0.5]),
            d_zeta: RowDVector::from_row_slice(&[0.3]),
        });
    }
    let links: usize = vehicles.iter().map(|v| v.links.len()).sum();
    let chains = MarkovLinks {
        chains: match shared {
            true => vec![MarkovChain::new(DMatrix::from_row_slice(
                3,
                3,
                &[0.8, 0.15, 0.05, 0.2, 0.7, 0.1, 0.3, 0.3, 0.4],
            ))
            .unwrap()],
            false => (0..links)
                .map(|_| ge(rng.between(0.05, 0.4), rng.between(0.1, 0.6)))
                .collect(),
        },
        shared,
        arrival: (0..links)
            .map(|_| match shared {
                true => vec![
                    rng.between(0.8, 1.0),
                    rng.between(0.3, 0.8),
                    rng.between(0.0, 0.3),
                ],
                false => vec![rng.between(0.8, 1.0), rng.between(0.0, 0.5)],
            })
            .collect(),
    };
    let p: Vec<f64> = (0..links).map(|l| chains.marginal(l)).collect();
    let la = LookAheadPlatoon::new(1, vehicles, p, chains.marginal_covariance()).unwrap();
    (la, chains)
}

fn close(a: f64, b: f64, scale: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * scale.max(a.abs()).max(b.abs())
}

/// A chain whose states all deliver with the same probability is the Bernoulli channel: the
/// radii are the Bernoulli ones, the lifted means and the bursty Lemma 2 are the Bernoulli
/// Lemma 2, per link and shared, to 1e-9 of the numbers' scale.
#[test]
fn equal_arrival_in_every_state_is_the_bernoulli_channel() {
    for shared in [false, true] {
        let (la, chains) = plexe_mix(4, shared, |l| vec![0.7 + 0.02 * l as f64; 2]);
        let want = conditions(&la).unwrap();
        let got = radii(&la, &chains).unwrap();
        for (w, g) in want.iter().zip(&got) {
            assert!(close(w.mean, g.mean, 1.0, 1e-9), "{w:?} vs {g:?}");
            assert!(
                close(w.second_moment, g.second_moment, 1.0, 1e-9),
                "{w:?} vs {g:?}"
            );
        }
        let s0: Vec<DVector<f64>> = (0..300)
            .map(|k| {
                let t = k as f64 * 0.1;
                DVector::from_vec(vec![
                    27.0 * t + (t * 0.7).sin(),
                    27.0 + 0.7 * (t * 0.7).cos(),
                    -0.49 * (t * 0.7).sin(),
                ])
            })
            .collect();
        let x0: Vec<DVector<f64>> = la.zero_states();
        let b = bernoulli::predict(&la, &s0, &x0);
        let lifted = lifted(&la, &chains);
        let lx0: Vec<DVector<f64>> = lifted.zero_states();
        let lm = bernoulli::predict(&lifted, &s0, &lx0);
        let tx: usize = la.vehicles.iter().map(|v| v.n_x()).sum();
        let m = moments(&la, &chains, &s0, &DVector::zeros(tx));
        let (mscale, vscale) = b
            .iter()
            .flatten()
            .fold((0.0f64, 0.0f64), |a, p| (a.0.max(p.0.abs()), a.1.max(p.1)));
        for k in 0..s0.len() {
            for i in 0..la.vehicles.len() {
                assert!(
                    close(b[k][i].0, lm[k][i].0, mscale, 1e-9),
                    "k {k} i {i}: {:?} vs {:?}",
                    b[k][i],
                    lm[k][i]
                );
                assert!(close(b[k][i].0, m[k][i].mean, mscale, 1e-9), "k {k} i {i}");
                assert!(
                    close(b[k][i].1, m[k][i].variance, vscale, 1e-9),
                    "k {k} i {i}: {} vs {}",
                    b[k][i].1,
                    m[k][i].variance
                );
            }
        }
    }
}

/// `x ↦ (P' ⊗ I) diag_σ(E[M ⊗ M | σ])` and its mean analogue for the whole platoon over the
/// joint state of all its links' chains, dense: the largest per-vehicle radius is the whole
/// platoon's, per link (two followers, 8 joint states) and shared (three followers).
#[test]
fn per_vehicle_radii_are_the_platoons() {
    let mut rng = Lcg(7);
    for (shared, n) in [(false, 2), (true, 3), (false, 2), (true, 3)] {
        let (la, chains) = tiny(n, shared, &mut rng);
        let d = Dense::of(&la);
        let tx = d.m_bar.nrows();
        let links = d.n_link.len();
        let ids: Vec<usize> = (0..links).collect();
        let j = Joint::of(&chains, &ids);
        let s = j.states();
        let bl: Vec<DMatrix<f64>> = d
            .n_link
            .iter()
            .map(|m| m.columns(0, tx).into_owned())
            .collect();
        let mut l1 = DMatrix::zeros(tx * s, tx * s);
        let mut l2 = DMatrix::zeros(tx * tx * s, tx * tx * s);
        for sig in 0..s {
            let mut m = d.m_bar.clone();
            let mut second = DMatrix::zeros(tx * tx, tx * tx);
            for l in 0..links {
                let a = j.arrival(sig, l);
                m += (a - la.p[l]) * &bl[l];
                second += a * (1.0 - a) * bl[l].kronecker(&bl[l]);
            }
            second += m.kronecker(&m);
            for t in 0..s {
                let w = j.transition(sig, t);
                l1.view_mut((t * tx, sig * tx), (tx, tx))
                    .copy_from(&(&m * w));
                l2.view_mut((t * tx * tx, sig * tx * tx), (tx * tx, tx * tx))
                    .copy_from(&(&second * w));
            }
        }
        let (w1, w2) = (radius(&l1).unwrap(), radius(&l2).unwrap());
        let per = radii(&la, &chains).unwrap();
        let (g1, g2) = per.iter().fold((0.0f64, 0.0f64), |a, r| {
            (a.0.max(r.mean), a.1.max(r.second_moment))
        });
        assert!(close(w1, g1, 1.0, 1e-9), "shared {shared}: {w1} vs {g1}");
        assert!(close(w2, g2, 1.0, 1e-9), "shared {shared}: {w2} vs {g2}");
        // Not the Bernoulli radii at the same marginal rates: the bursts matter here.
        let b = conditions(&la).unwrap();
        assert!(
            per.iter()
                .zip(&b)
                .any(|(m, b)| (m.second_moment - b.second_moment).abs() > 1e-3),
            "{per:?} vs {b:?}"
        );
    }
}

/// The per-mode means of the whole platoon, dense over the joint state of all its links'
/// chains (`q_τ(k+1) = Σ_σ P(σ, τ) (M(σ) q_σ + π_σ U(σ) s_0)`), against the lifted platoon's
/// means and the bursty Lemma 2's, per link and shared, with genuinely bursty chains.
#[test]
fn the_means_are_the_product_chains() {
    let mut rng = Lcg(11);
    for (shared, n) in [(false, 2), (true, 3)] {
        let (la, chains) = tiny(n, shared, &mut rng);
        let d = Dense::of(&la);
        let tx = d.m_bar.nrows();
        let links = d.n_link.len();
        let ids: Vec<usize> = (0..links).collect();
        let j = Joint::of(&chains, &ids);
        let s = j.states();
        let s0: Vec<DVector<f64>> = (0..200)
            .map(|k| DVector::from_element(1, (k as f64 * 0.3).sin() + 0.05 * k as f64))
            .collect();
        let mut q: Vec<DVector<f64>> = vec![DVector::zeros(tx); s];
        let mut dense = Vec::new();
        for s0k in &s0 {
            let x: DVector<f64> = q.iter().fold(DVector::zeros(tx), |a, b| a + b);
            dense.push(&d.c_zeta * &x + &d.d_zeta * s0k);
            let mut next = vec![DVector::zeros(tx); s];
            for sig in 0..s {
                let mut m = d.m_bar.clone();
                let mut u = d.u_bar.clone();
                for l in 0..links {
                    let da = j.arrival(sig, l) - la.p[l];
                    m += da * d.n_link[l].columns(0, tx);
                    u += da * d.n_link[l].columns(tx, 1);
                }
                let y = &m * &q[sig] + &u * s0k * j.pi(sig);
                for (t, nt) in next.iter_mut().enumerate() {
                    *nt += &y * j.transition(sig, t);
                }
            }
            q = next;
        }
        let lifted = lifted(&la, &chains);
        let lx0: Vec<DVector<f64>> = lifted.zero_states();
        let lm = bernoulli::predict(&lifted, &s0, &lx0);
        let m = moments(&la, &chains, &s0, &DVector::zeros(tx));
        let scale = dense.iter().map(|v| v.amax()).fold(0.0, f64::max);
        for k in 0..s0.len() {
            for i in 0..n {
                assert!(
                    close(dense[k][i], lm[k][i].0, scale, 1e-10),
                    "shared {shared}, k {k}, i {i}: {} vs {}",
                    dense[k][i],
                    lm[k][i].0
                );
                assert!(
                    close(dense[k][i], m[k][i].mean, scale, 1e-10),
                    "shared {shared}, k {k}, i {i}"
                );
                assert!(lm[k][i].1 == 0.0);
            }
        }
    }
}

/// Mixing one factor at a time is the product chain's matrix.
#[test]
fn mixing_is_the_product_chain() {
    let mut rng = Lcg(3);
    let (la, chains) = tiny(2, false, &mut rng);
    let ids: Vec<usize> = (0..la.p.len()).collect();
    let j = Joint::of(&chains, &ids);
    let s = j.states();
    let x: Vec<DMatrix<f64>> = (0..s).map(|_| rng.matrix(2, 2, 1.0)).collect();
    let mut got = x.clone();
    j.mix(&mut got);
    for t in 0..s {
        let want = (0..s).fold(DMatrix::zeros(2, 2), |a, sig| {
            a + &x[sig] * j.transition(sig, t)
        });
        assert!((&want - &got[t]).amax() < 1e-14, "{t}");
    }
    let total: f64 = (0..s).map(|sig| j.pi(sig)).sum();
    assert!((total - 1.0).abs() < 1e-14);
    let _ = Covariance::Diagonal(vec![]);
}

/// Memoryless chains (both rows of `P` alike: `p_gb + p_bg = 1`) make the losses independent
/// in time. Over them the stationary variances of random stable look-ahead platoons behind a
/// constant leader (`topologies`, both shapes; chains per link and shared) equal the Bernoulli
/// model's at the same marginals: `steady::stationary_variance`'s pair Stein solves, which
/// share nothing with the recursion. Over bursty chains at the same marginals the limit is
/// where [`moments`] goes over three times the steps it took, and differs from the
/// Bernoulli one. At scales 1e-3, 1 and 1e3 of the signals. Relative tolerance 1e-7 of the
/// largest variance: the stopping rule leaves at most `STATIONARY_TOLERANCE` = 1e-9 of each,
/// the Stein solves ~1e-13 (the structured tests' figure).
#[test]
fn stationary_variances_over_bursty_links() {
    use crate::lookahead::steady;
    use crate::lookahead::tests::topologies;
    let mut g = Lcg(41);
    let (mut checked, mut bursty_differs) = (0, 0);
    for unit in [1e-3, 1.0, 1e3] {
        for _ in 0..3 {
            for base in topologies(&mut g, 0.25) {
                let links = base.p.len();
                for (shared, memoryless) in
                    [(false, true), (true, true), (false, false), (true, false)]
                {
                    let chain = |l: usize| {
                        let gb = 0.1 + 0.05 * l as f64;
                        match memoryless {
                            true => ge(gb, 1.0 - gb),
                            false => ge(0.3 * gb, 0.15),
                        }
                    };
                    let chains = MarkovLinks {
                        chains: match shared {
                            true => vec![chain(0)],
                            false => (0..links).map(chain).collect(),
                        },
                        shared,
                        arrival: (0..links)
                            .map(|l| vec![0.95, 0.2 + 0.05 * l as f64])
                            .collect(),
                    };
                    let p: Vec<f64> = (0..links).map(|l| chains.marginal(l)).collect();
                    let la = LookAheadPlatoon::new(
                        2,
                        base.vehicles.clone(),
                        p,
                        chains.marginal_covariance(),
                    )
                    .unwrap();
                    let worst = |r: &[Radii]| {
                        r.iter()
                            .map(|r| r.mean.max(r.second_moment))
                            .fold(0.0, f64::max)
                    };
                    let rate = worst(&radii(&la, &chains).unwrap());
                    if rate >= 0.9 || worst(&conditions(&la).unwrap()) >= 0.9 {
                        continue;
                    }
                    let sigma0 = DVector::from_vec(vec![unit, -0.5 * unit]);
                    let zero = DVector::zeros(2);
                    let st = steady::steady_state(&la, &sigma0, &zero).unwrap();
                    let bern = steady::stationary_variance(&la, &st, usize::MAX).unwrap();
                    let x0 = DVector::from_iterator(
                        la.vehicles.iter().map(|v| v.n_x()).sum(),
                        st.constant_state.iter().flat_map(|x| x.iter().copied()),
                    );
                    let got =
                        stationary_variance(&la, &chains, &x0, (&sigma0, &zero), rate, 100_000)
                            .unwrap();
                    let want = match memoryless {
                        true => bern.clone(),
                        false => {
                            let long =
                                moments(&la, &chains, &vec![sigma0.clone(); 3 * got.steps], &x0);
                            long.last().unwrap().iter().map(|p| p.variance).collect()
                        }
                    };
                    let scale = want.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                    assert!(scale > 1e-6 * unit * unit, "not vacuous: {want:?}");
                    for (i, (a, b)) in got.variance.iter().zip(&want).enumerate() {
                        assert!(
                            (a - b).abs() <= 1e-7 * scale,
                            "unit {unit} shared {shared} memoryless {memoryless} vehicle {i}: {a} against {b}"
                        );
                    }
                    if !memoryless {
                        bursty_differs += usize::from(
                            got.variance
                                .iter()
                                .zip(&bern)
                                .any(|(a, b)| (a - b).abs() > 1e-3 * scale),
                        );
                    }
                    checked += 1;
                }
            }
        }
    }
    assert!(checked >= 24, "{checked} cases");
    assert!(
        bursty_differs > 0,
        "the bursts change the stationary variances"
    );
}

/// A link of its own chain whose states all deliver alike adds no factor to the joint state
/// ([`Joint`]): over `tiny` platoons with some such links (an ns-3 fit's ideal and Bernoulli
/// links), the radii, the stationary per-mode means and Lemma 2 over 300 steps equal those of
/// the same links driven by one shared chain, the product of every link's chain formed by
/// hand here, which keeps every factor (a shared chain is never reduced). At scales 1e-3, 1
/// and 1e3 of the signals; relative tolerance 1e-10 of the largest figure (the two sum the
/// same terms in another order, ~1e-13 apart in the structured tests).
#[test]
fn links_that_deliver_alike_in_every_state_add_no_state() {
    let mut rng = Lcg(57);
    for unit in [1e-3, 1.0, 1e3] {
        let (la, mut chains) = tiny(3, false, &mut rng);
        let links = chains.links();
        // Links 1, 2 and 4 deliver alike in both states: ideal, and two at 0.8 and 0.35.
        chains.arrival[1] = vec![1.0, 1.0];
        chains.arrival[2] = vec![0.8, 0.8];
        chains.arrival[4] = vec![0.35, 0.35];
        let reduced = Joint::of(&chains, &(0..links).collect::<Vec<_>>());
        assert_eq!(reduced.states(), 4, "two bursty links left of {links}");
        // The product chain of every link's chain, by hand: link `l` reads digit `l` (the
        // first link the most significant).
        let mut p = DMatrix::from_element(1, 1, 1.0);
        for c in &chains.chains {
            p = p.kronecker(c.transition());
        }
        let states = p.nrows();
        let digit = |s: usize, l: usize| (s >> (links - 1 - l)) & 1;
        let product = MarkovLinks {
            chains: vec![MarkovChain::new(p).unwrap()],
            shared: true,
            arrival: (0..links)
                .map(|l| {
                    (0..states)
                        .map(|s| chains.arrival[l][digit(s, l)])
                        .collect()
                })
                .collect(),
        };
        let p: Vec<f64> = (0..links).map(|l| chains.marginal(l)).collect();
        for (l, &pl) in p.iter().enumerate() {
            assert!((pl - product.marginal(l)).abs() < 1e-14);
        }
        let la = LookAheadPlatoon::new(1, la.vehicles, p, chains.marginal_covariance()).unwrap();
        let (a, b) = (radii(&la, &chains).unwrap(), radii(&la, &product).unwrap());
        for (x, y) in a.iter().zip(&b) {
            assert!(close(x.mean, y.mean, 1.0, 1e-10), "{x:?} vs {y:?}");
            assert!(
                close(x.second_moment, y.second_moment, 1.0, 1e-10),
                "{x:?} vs {y:?}"
            );
        }
        let s0: Vec<DVector<f64>> = (0..300)
            .map(|k| DVector::from_element(1, unit * (1.0 + (k as f64 * 0.07).sin())))
            .collect();
        let x0 = DVector::zeros(la.vehicles.iter().map(|v| v.n_x()).sum());
        let (m, w) = (
            moments(&la, &chains, &s0, &x0),
            moments(&la, &product, &s0, &x0),
        );
        let scale = |f: &dyn Fn(&crate::Point) -> f64| {
            w.iter().flatten().map(|q| f(q).abs()).fold(0.0, f64::max)
        };
        let (sm, sv) = (scale(&|q| q.mean), scale(&|q| q.variance));
        assert!(sv > 0.0, "the losses give a variance");
        for (k, (x, y)) in m.iter().zip(&w).enumerate() {
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                assert!(
                    close(x.mean, y.mean, sm, 1e-10),
                    "{unit} k {k} i {i}: {x:?} vs {y:?}"
                );
                assert!(
                    close(x.variance, y.variance, sv, 1e-10),
                    "{unit} k {k} i {i}: {x:?} vs {y:?}"
                );
            }
        }
    }
}
