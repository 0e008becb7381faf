//! The linear look-ahead controller's state space against its law written out directly (the
//! module docs' sum, with each link's compensation done by hand), under random losses, on
//! the three topologies and every compensation.

use super::super::structured_tests::assert_structured_is_dense;
use super::super::tests::Car;
use super::super::{conditions, LookAheadPlatoon, LookAheadVehicle};
use super::*;
use nalgebra::DVector;

/// What a follower knows of one sender: the estimate it used at the last step.
#[derive(Clone, Copy, Default, Debug)]
struct Estimate {
    y: f64,
    v: f64,
    u: f64,
}

/// Follower `i`'s links (1-based) in a topology of relative senders (1 the predecessor), those
/// past the leader left out and a repeated sender once; its `r`-th link's compensation is
/// `comps[r % 3]`.
fn links(
    topology: fn(usize) -> Vec<usize>,
    i: usize,
    comps: [Compensation; 3],
) -> Vec<(usize, Compensation)> {
    let mut senders: Vec<usize> = topology(i)
        .into_iter()
        .filter(|k| *k <= i)
        .map(|k| i - k)
        .collect();
    senders.dedup();
    senders
        .into_iter()
        .enumerate()
        .map(|(r, j)| (j, comps[r % 3]))
        .collect()
}

/// Each follower `i` (1-based) hears the senders `topology(i)` (relative: 1 the predecessor);
/// the compensation of its `r`-th link is `comps[r % 3]`.
fn run(topology: fn(usize) -> Vec<usize>, comps: [Compensation; 3], gains: Linear) {
    let (dt, tau, n, p) = (0.1, 0.5, 6, 0.6);
    let links: Vec<Vec<(usize, Compensation)>> =
        (1..=n).map(|i| links(topology, i, comps)).collect();
    let vehicles: Vec<LookAheadVehicle> = (1..=n)
        .map(|i| linear(&gains, dt, tau, i, &links[i - 1]))
        .collect();
    let total: usize = vehicles.iter().map(|v| v.links.len()).sum();
    let la = LookAheadPlatoon::new(
        SIGNALS,
        vehicles,
        vec![p; total],
        DMatrix::zeros(total, total),
    )
    .unwrap();
    let mut seed = 7u64;
    let mut uniform = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut leader = Car::default();
    let mut cars = vec![Car::default(); n];
    let mut est: Vec<Vec<Estimate>> = links
        .iter()
        .map(|l| vec![Estimate::default(); l.len()])
        .collect();
    let mut x: Vec<DVector<f64>> = la.zero_states();
    let mut lost = 0;
    for k in 0..300 {
        let u0 = match k {
            0..=49 => 1.0,
            50..=149 => 0.0,
            150..=199 => -1.5,
            _ => 0.5,
        };
        let theta: Vec<bool> = (0..total).map(|_| uniform() < p).collect();
        lost += theta.iter().filter(|t| !**t).count();
        let car = |j: usize, cars: &[Car]| if j == 0 { leader } else { cars[j - 1] };
        // The direct law.
        let mut next = cars.clone();
        let mut l = 0;
        for i in 1..=n {
            let me = cars[i - 1];
            let mut u = 0.0;
            for (r, &(j, comp)) in links[i - 1].iter().enumerate() {
                let s = car(j, &cars);
                let got = theta[l];
                l += 1;
                let old = est[i - 1][r];
                let pred = match comp {
                    Compensation::Extrapolate => Estimate {
                        y: old.y + dt * old.v,
                        ..old
                    },
                    _ => old,
                };
                let now = if got {
                    Estimate {
                        y: s.y,
                        v: s.v,
                        u: s.u,
                    }
                } else {
                    pred
                };
                est[i - 1][r] = now;
                let gap_h = (i - j) as f64 * gains.h;
                // The predecessor's position and speed from the radar.
                let (yj, vj) = if j + 1 == i {
                    (s.y, s.v)
                } else {
                    (now.y, now.v)
                };
                let pos = gains.kp * (yj - me.y - gap_h * me.v) + gains.kv * (vj - me.v);
                let acc = gains.ka * (now.u - me.a);
                u += match (comp, got, j + 1 == i) {
                    (Compensation::Zero, false, true) => pos,
                    (Compensation::Zero, false, false) => 0.0,
                    (Compensation::Zero, true, _) => pos + gains.ka * (s.u - me.a),
                    _ => pos + acc,
                };
            }
            next[i - 1] = me.step(u, dt, tau);
        }
        // The look-ahead loops.
        let s0 = DVector::from_vec(vec![leader.y, leader.v, leader.u]);
        let signals: Vec<DVector<f64>> = std::iter::once(s0)
            .chain(la.vehicles.iter().zip(&x).map(|(v, xi)| &v.s * xi))
            .collect();
        let mut xn = Vec::with_capacity(n);
        for (i0, v) in la.vehicles.iter().enumerate() {
            let scale = 1.0 + leader.y.abs();
            let zeta = (&v.c_zeta * &x[i0])[0] + (&v.d_zeta * &signals[i0])[0];
            let pred = car(i0, &cars);
            let want = pred.y - cars[i0].y - gains.h * cars[i0].v;
            assert!(
                (zeta - want).abs() <= 1e-12 * scale,
                "step {k}, vehicle {}: ζ {zeta} against {want}",
                i0 + 1
            );
            for (q, w) in [cars[i0].y, cars[i0].v, cars[i0].a, cars[i0].u]
                .iter()
                .enumerate()
            {
                assert!(
                    (x[i0][q] - w).abs() <= 1e-12 * scale,
                    "step {k}, vehicle {}, state {q}: {} against {w}",
                    i0 + 1,
                    x[i0][q]
                );
            }
            let first = la.links_of(i0).start;
            xn.push(v.step(i0 + 1, &x[i0], &signals, |b| theta[first + b]));
        }
        x = xn;
        cars = next;
        leader = leader.step(u0, dt, tau);
    }
    // Not vacuous: beacons were lost, and the platoon moved.
    assert!(lost > 300, "{lost}");
    assert!(cars[n - 1].y > 20.0, "{:?}", cars[n - 1]);
}

fn predecessor(_: usize) -> Vec<usize> {
    vec![1]
}

fn predecessor_leader(i: usize) -> Vec<usize> {
    vec![1, i]
}

fn two_predecessors(_: usize) -> Vec<usize> {
    vec![1, 2]
}

fn three_and_leader(i: usize) -> Vec<usize> {
    vec![1, 2, 3, i]
}

/// Every topology under every compensation, with a time headway and with constant spacing.
#[test]
fn the_state_space_steps_as_the_law() {
    use Compensation::*;
    let headway = Linear {
        h: 0.7,
        ..Linear::default()
    };
    for topology in [
        predecessor,
        predecessor_leader,
        two_predecessors,
        three_and_leader,
    ] {
        for comps in [
            [Hold, Hold, Hold],
            [Extrapolate, Extrapolate, Extrapolate],
            [Zero, Zero, Zero],
            [Hold, Extrapolate, Zero],
            [Zero, Hold, Extrapolate],
        ] {
            run(topology, comps, Linear::default());
            run(topology, comps, headway);
        }
    }
}

/// The defaults are stable with perfect links in the three topologies the docs name, for
/// every compensation (with perfect links all three are the same loop).
#[test]
fn the_defaults_are_stable_with_perfect_links() {
    for topology in [predecessor, predecessor_leader, two_predecessors] {
        let vehicles: Vec<LookAheadVehicle> = (1..=4)
            .map(|i| {
                let hold = [Compensation::Hold; 3];
                linear(&Linear::default(), 0.1, 0.5, i, &links(topology, i, hold))
            })
            .collect();
        let total: usize = vehicles.iter().map(|v| v.links.len()).sum();
        let la = LookAheadPlatoon::new(
            SIGNALS,
            vehicles,
            vec![1.0; total],
            DMatrix::zeros(total, total),
        )
        .unwrap();
        for (i, r) in conditions(&la).unwrap().iter().enumerate() {
            assert!(r.mean < 1.0, "vehicle {}: {}", i + 1, r.mean);
        }
    }
}

/// The linear controller's platoons in the three topologies (and one hearing three
/// predecessors and the leader), every compensation mixed, under common-shock links: Lemma 2
/// block by block and the per-vehicle radii against the dense Kronecker platoon
/// ([`super::super::Dense`]), at 1e-3, 1 and 1e3 m. Tolerances as in `structured_tests`: the
/// two sides sum in different orders over 40 steps, so they differ by ~`k ε` of the largest
/// number in a row (measured ~1e-14); 1e-9 of the scale is far below any wrong term. The
/// radii: the same operators' spectra by two eigen-computations (per vehicle against the
/// whole), agreeing to the iteration's ~1e-12.
#[test]
fn dense_reference() {
    use super::super::{tests::common_shock, Dense};
    use Compensation::*;
    for topology in [
        predecessor,
        predecessor_leader,
        two_predecessors,
        three_and_leader,
    ] {
        for comps in [[Zero, Hold, Extrapolate], [Extrapolate, Zero, Hold]] {
            let vehicles: Vec<LookAheadVehicle> = (1..=4)
                .map(|i| {
                    let l = links(topology, i, comps);
                    let gains = Linear {
                        kp: 0.5,
                        h: 0.4,
                        ..Linear::default()
                    };
                    linear(&gains, 0.1, 0.5, i, &l)
                })
                .collect();
            let total: usize = vehicles.iter().map(|v| v.links.len()).sum();
            let p: Vec<f64> = (0..total).map(|l| 0.55 + 0.07 * (l % 5) as f64).collect();
            let la = LookAheadPlatoon::new(SIGNALS, vehicles, p.clone(), common_shock(&p, 0.95))
                .unwrap();
            let dense = Dense::of(&la);
            let whole = dense.radii().unwrap();
            let per = conditions(&la).unwrap();
            let mean = per.iter().map(|r| r.mean).fold(0.0, f64::max);
            let second = per.iter().map(|r| r.second_moment).fold(0.0, f64::max);
            assert!(
                (whole.mean - mean).abs() <= 1e-9,
                "{} against {mean}",
                whole.mean
            );
            assert!(
                (whole.second_moment - second).abs() <= 1e-9,
                "{} against {second}",
                whole.second_moment
            );
            for unit in [1e-3, 1.0, 1e3] {
                let steps = 40;
                let s0: Vec<DVector<f64>> = (0..steps)
                    .map(|k| {
                        let t = k as f64;
                        DVector::from_vec(vec![unit * t * t * 0.01, unit * 0.02 * t, unit * 0.02])
                    })
                    .collect();
                let x0: Vec<DVector<f64>> = la.zero_states();
                let got = assert_structured_is_dense(&la, &s0, &x0, unit);
                let largest_var = got.iter().flatten().map(|p| p.1).fold(0.0, f64::max);
                // Not vacuous: the losses leave variances.
                assert!(largest_var > 1e-8 * unit * unit, "{largest_var}");
            }
        }
    }
}
