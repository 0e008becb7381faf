//! The Plexe presets' state spaces against SUMO's step written out directly (the equations
//! `bridge/tests/test_plexe_cc.py` checks against SUMO itself, to the bit, without saturation
//! and with the controllers running from the first step), with beacons lost and held.

use super::super::tests::Car;
use super::super::{LookAheadPlatoon, LookAheadVehicle};
use super::*;
use nalgebra::DVector;

/// What a follower holds of a sender's last beacon: `(v, u)`.
#[derive(Clone, Copy, Default)]
struct Held {
    v: f64,
    u: f64,
}

#[derive(Clone, Copy)]
enum Kind {
    Acc,
    Cacc,
    Ploeg,
    Flatbed,
}

/// CACC, CACC, PLOEG, FLATBED, CACC, ACC behind a leader that speeds up and brakes, every beacon
/// received with probability 0.7: the presets' state spaces, stepped as any look-ahead loop,
/// give the direct step's positions and spacing errors within round-off (1e-12 of the
/// positions).
#[test]
fn presets_step_as_sumo_does() {
    let (dt, tau) = (0.1, 0.5);
    let kinds = [
        Kind::Cacc,
        Kind::Cacc,
        Kind::Ploeg,
        Kind::Flatbed,
        Kind::Cacc,
        Kind::Acc,
    ];
    let (cp, pp, fp) = (Cacc::default(), Ploeg::default(), Flatbed::default());
    let ap = Acc::default();
    let vehicles: Vec<LookAheadVehicle> = kinds
        .iter()
        .enumerate()
        .map(|(i, k)| match k {
            Kind::Cacc => cacc(&cp, dt, tau, i + 1),
            Kind::Ploeg => ploeg(&pp, dt, tau, i + 1),
            Kind::Flatbed => flatbed(&fp, dt, tau, i + 1),
            Kind::Acc => acc(&ap, dt, tau),
        })
        .collect();
    let links: usize = vehicles.iter().map(|v| v.links.len()).sum();
    let la = LookAheadPlatoon::new(
        SIGNALS,
        vehicles,
        vec![0.7; links],
        DMatrix::zeros(links, links),
    )
    .unwrap();
    let [a1, a2, a3, a4, a5] = cp.gains();
    let mut seed = 99u64;
    let mut uniform = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let n = kinds.len();
    let mut leader = Car::default();
    let mut cars = vec![Car::default(); n];
    // held[i] = (predecessor's, leader's)
    let mut held = vec![(Held::default(), Held::default()); n];
    let mut x: Vec<DVector<f64>> = la.zero_states();
    let mut lost = 0;
    for k in 0..400 {
        let u0 = match k {
            0..=49 => 1.0,
            50..=149 => 0.0,
            150..=199 => -1.5,
            _ => 0.5,
        };
        let s0 = DVector::from_vec(vec![leader.y, leader.v, leader.u]);
        // Every link's outcome, in the platoon's link order.
        let theta: Vec<bool> = (0..links).map(|_| uniform() < 0.7).collect();
        lost += theta.iter().filter(|t| !**t).count();
        // The direct step.
        let mut next = cars.clone();
        let mut l = 0;
        for i in 0..n {
            let pred = if i == 0 { leader } else { cars[i - 1] };
            let me = cars[i];
            let u = match kinds[i] {
                Kind::Cacc => {
                    if theta[l] {
                        held[i].0 = Held {
                            v: pred.v,
                            u: pred.u,
                        };
                    }
                    if i == 0 {
                        held[i].1 = held[i].0;
                        l += 1;
                    } else {
                        if theta[l + 1] {
                            held[i].1 = Held {
                                v: leader.v,
                                u: leader.u,
                            };
                        }
                        l += 2;
                    }
                    let (hp, hl) = held[i];
                    a1 * hp.u
                        + a2 * hl.u
                        + a3 * (me.v - hp.v)
                        + a4 * (me.v - hl.v)
                        + a5 * (-(pred.y - me.y))
                }
                Kind::Flatbed => {
                    if theta[l] {
                        held[i].0.v = pred.v;
                    }
                    if i == 0 {
                        held[i].1 = held[i].0;
                        l += 1;
                    } else {
                        if theta[l + 1] {
                            held[i].1.v = leader.v;
                        }
                        l += 2;
                    }
                    let (hp, hl) = held[i];
                    -fp.ka * me.a
                        + fp.kv * (hp.v - me.v)
                        + fp.kp * ((pred.y - me.y) - fp.h * (me.v - hl.v))
                }
                Kind::Acc => {
                    -1.0 / ap.h * (me.v - pred.v + ap.lambda * (-(pred.y - me.y) + ap.h * me.v))
                }
                Kind::Ploeg => {
                    if theta[l] {
                        held[i].0.u = pred.u;
                    }
                    l += 1;
                    me.u + dt / pp.h
                        * (-me.u
                            + pp.kp * (pred.y - me.y - pp.h * me.v)
                            + pp.kd * (pred.v - me.v - pp.h * me.a)
                            + held[i].0.u)
                }
            };
            next[i] = me.step(u, dt, tau);
        }
        // The look-ahead loops.
        let signals: Vec<DVector<f64>> = std::iter::once(s0.clone())
            .chain(la.vehicles.iter().zip(&x).map(|(v, xi)| &v.s * xi))
            .collect();
        let mut xn = Vec::with_capacity(n);
        for (i, v) in la.vehicles.iter().enumerate() {
            let zeta = (&v.c_zeta * &x[i])[0] + (&v.d_zeta * &signals[i])[0];
            let pred = if i == 0 { leader } else { cars[i - 1] };
            let want = match kinds[i] {
                Kind::Cacc | Kind::Flatbed => pred.y - cars[i].y,
                Kind::Ploeg => pred.y - cars[i].y - pp.h * cars[i].v,
                Kind::Acc => pred.y - cars[i].y - ap.h * cars[i].v,
            };
            let scale = 1.0 + pred.y.abs();
            assert!(
                (zeta - want).abs() <= 1e-12 * scale,
                "step {k}, vehicle {}: ζ {zeta} against {want}",
                i + 1
            );
            assert!((x[i][0] - cars[i].y).abs() <= 1e-12 * scale);
            let first = la.links_of(i).start;
            xn.push(v.step(i + 1, &x[i], &signals, |b| theta[first + b]));
        }
        x = xn;
        cars = next;
        leader = leader.step(u0, dt, tau);
    }
    // Not vacuous: beacons were lost, and the platoon moved.
    assert!(lost > 300, "{lost}");
    assert!(cars[n - 1].y > 100.0, "{}", cars[n - 1].y);
}

/// With every beacon received, Plexe's defaults give stable loops (as Plexe's examples run
/// them); the mean radius is the ideal loop's.
#[test]
fn plexe_defaults_are_stable_with_perfect_links() {
    let (dt, tau) = (0.1, 0.5);
    for i in 1..=3 {
        for v in [
            cacc(&Cacc::default(), dt, tau, i),
            ploeg(&Ploeg::default(), dt, tau, i),
            flatbed(&Flatbed::default(), dt, tau, i),
            acc(&Acc::default(), dt, tau),
        ] {
            let links = i.min(2).min(v.links.len());
            let mut vehicles: Vec<LookAheadVehicle> =
                (1..i).map(|j| cacc(&Cacc::default(), dt, tau, j)).collect();
            vehicles.push(v);
            let total: usize = vehicles.iter().map(|v| v.links.len()).sum();
            let la = LookAheadPlatoon::new(
                SIGNALS,
                vehicles,
                vec![1.0; total],
                DMatrix::zeros(total, total),
            )
            .unwrap();
            let r = crate::lookahead::conditions(&la).unwrap();
            let last = r.last().unwrap();
            assert!(
                last.mean < 1.0,
                "vehicle {i} ({links} links): {}",
                last.mean
            );
            assert!((last.second_moment - last.mean * last.mean).abs() < 1e-9);
        }
    }
}

/// With Plexe's hold, a received beacon only refreshes a memory that the vehicle's own state
/// does not feed: the losses never close a loop through the vehicle. So the per-vehicle radii
/// are those of the ideal loop, `ρ(α_i(1))` for the mean and its square for the second moment,
/// or the memories' `1 − p_ℓ` (mean) and `E(1 − θ_ℓ)² = 1 − p_ℓ` (second moment) where those
/// are larger: CACC, PLOEG and FLATBED stay mean-square stable at every arrival rate above 0 on every
/// link, the leader link included. What the losses set is the size of the variance. Checked
/// on a grid of predecessor and leader rates, against the radii computed from the ideal loop.
#[test]
fn with_hold_the_losses_never_destabilise_cacc_ploeg_or_flatbed() {
    let (dt, tau) = (0.1, 0.5);
    let platoon = |kind: usize, pred: f64, leader: f64| {
        let vehicles: Vec<LookAheadVehicle> = (1..=3)
            .map(|i| match kind {
                0 => cacc(&Cacc::default(), dt, tau, i),
                1 => ploeg(&Ploeg::default(), dt, tau, i),
                _ => flatbed(&Flatbed::default(), dt, tau, i),
            })
            .collect();
        let p: Vec<f64> = vehicles
            .iter()
            .enumerate()
            .flat_map(|(i, v)| {
                (0..v.links.len()).map(move |l| if i > 0 && l == 1 { leader } else { pred })
            })
            .collect();
        let cov = DMatrix::from_diagonal(&DVector::from_iterator(
            p.len(),
            p.iter().map(|p| p * (1.0 - p)),
        ));
        LookAheadPlatoon::new(SIGNALS, vehicles, p, cov).unwrap()
    };
    for kind in [0, 1, 2] {
        let ideal = crate::lookahead::conditions(&platoon(kind, 1.0, 1.0)).unwrap();
        for pred in [0.9, 0.5, 0.2, 0.05] {
            for leader in [0.9, 0.5, 0.2, 0.02, 0.005] {
                let la = platoon(kind, pred, leader);
                let got = crate::lookahead::conditions(&la).unwrap();
                for (i, (g, id)) in got.iter().zip(&ideal).enumerate() {
                    let slowest = la.links_of(i).map(|l| 1.0 - la.p[l]).fold(0.0, f64::max);
                    let (mean, second) = (id.mean.max(slowest), (id.mean * id.mean).max(slowest));
                    assert!(
                        (g.mean - mean).abs() <= 1e-9 && (g.second_moment - second).abs() <= 1e-9,
                        "kind {kind}, vehicle {}, rates {pred}/{leader}: {g:?}, expected {mean}/{second}",
                        i + 1
                    );
                    assert!(g.second_moment < 1.0);
                }
            }
        }
    }
}

/// CONSENSUS followers 1 to 5 behind a leader that speeds up and brakes, every beacon received
/// with probability 0.7, against SUMO's `_consensus` written out as `replica3.py` checks it
/// against SUMO (docs/research/plexe-cc.md §4): each held beacon keeps its position, speed and
/// time stamp, and is extrapolated by its age at every step, `x̂ = x_b + (t_k + dt − t_b) v_b`,
/// the ego position by `dt v`, the desired distances from the leader's beaconed speed. The
/// state space (memories extrapolated one step at a time) gives the same positions and spacing
/// errors within round-off (1e-12 of the positions).
#[test]
fn consensus_steps_as_sumo_does() {
    let (dt, tau) = (0.1, 0.5);
    let c = Consensus::default();
    let n = 5;
    let vehicles: Vec<LookAheadVehicle> = (1..=n).map(|i| consensus(&c, dt, tau, i)).collect();
    let links: usize = vehicles.iter().map(|v| v.links.len()).sum();
    assert_eq!(links, 2 * n - 1);
    let la = LookAheadPlatoon::new(
        SIGNALS,
        vehicles,
        vec![0.7; links],
        DMatrix::zeros(links, links),
    )
    .unwrap();
    let mut seed = 5u64;
    let mut uniform = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    /// A beacon as SUMO keeps it: position, speed, the step it was sent at.
    #[derive(Clone, Copy, Default)]
    struct Beacon {
        x: f64,
        v: f64,
        t: usize,
    }
    let mut leader = Car::default();
    let mut cars = vec![Car::default(); n];
    // beacons[i] = (predecessor's, leader's); the first follower's predecessor is the leader.
    let mut beacons = vec![(Beacon::default(), Beacon::default()); n];
    let mut x: Vec<DVector<f64>> = la.zero_states();
    let mut lost = 0;
    for k in 0..400 {
        let u0 = match k {
            0..=49 => 1.0,
            50..=149 => 0.0,
            150..=199 => -1.5,
            _ => 0.5,
        };
        let s0 = DVector::from_vec(vec![leader.y, leader.v, leader.u]);
        let theta: Vec<bool> = (0..links).map(|_| uniform() < 0.7).collect();
        lost += theta.iter().filter(|t| !**t).count();
        let mut next = cars.clone();
        let mut l = 0;
        for i in 0..n {
            let idx = i + 1;
            let pred = if i == 0 { leader } else { cars[i - 1] };
            let me = cars[i];
            if theta[l] {
                beacons[i].0 = Beacon {
                    x: pred.y,
                    v: pred.v,
                    t: k,
                };
            }
            if i == 0 {
                beacons[i].1 = beacons[i].0;
                l += 1;
            } else {
                if theta[l + 1] {
                    beacons[i].1 = Beacon {
                        x: leader.y,
                        v: leader.v,
                        t: k,
                    };
                }
                l += 2;
            }
            let (bp, b0) = beacons[i];
            let ex = me.y + me.v * dt;
            let predicted = |b: Beacon| b.x + (k + 1 - b.t) as f64 * dt * b.v;
            let spd0 = b0.v;
            let se = -c.b * (me.v - spd0);
            let (sum, d_i) = match idx {
                1 => (c.k_first * (predicted(b0) - ex - c.h * spd0), 1.0),
                _ => (
                    c.k_predecessor * (predicted(bp) - ex - c.h * spd0)
                        + c.k_leader * (predicted(b0) - ex - idx as f64 * c.h * spd0),
                    2.0,
                ),
            };
            let u = (se + sum / d_i) / 1000.0;
            next[i] = me.step(u, dt, tau);
        }
        let signals: Vec<DVector<f64>> = std::iter::once(s0.clone())
            .chain(la.vehicles.iter().zip(&x).map(|(v, xi)| &v.s * xi))
            .collect();
        let mut xn = Vec::with_capacity(n);
        for (i, v) in la.vehicles.iter().enumerate() {
            let zeta = (&v.c_zeta * &x[i])[0] + (&v.d_zeta * &signals[i])[0];
            let pred = if i == 0 { leader } else { cars[i - 1] };
            let want = pred.y - cars[i].y - c.h * cars[i].v;
            let scale = 1.0 + pred.y.abs();
            assert!(
                (zeta - want).abs() <= 1e-12 * scale,
                "step {k}, vehicle {}: ζ {zeta} against {want}",
                i + 1
            );
            assert!((x[i][0] - cars[i].y).abs() <= 1e-12 * scale);
            let first = la.links_of(i).start;
            xn.push(v.step(i + 1, &x[i], &signals, |b| theta[first + b]));
        }
        x = xn;
        cars = next;
        leader = leader.step(u0, dt, tau);
    }
    assert!(lost > 300, "{lost}");
    assert!(cars[n - 1].y > 100.0, "{}", cars[n - 1].y);
    // Plexe's defaults are stable with perfect links, and under these losses.
    let r = crate::lookahead::conditions(&la).unwrap();
    assert!(
        r.iter().all(|r| r.mean < 1.0 && r.second_moment < 1.0),
        "{r:?}"
    );
}
