//! Monte Carlo of a look-ahead platoon (Plexe's presets; `platoon_mss::lookahead`): every run
//! steps each follower's loop with its links' outcomes drawn by the channel model over the
//! platoon's links (counter-based: a pure function of seed, run, step and link, as for the
//! paper's loops), in batches of [`crate::LANES`] runs, batches in parallel, the moments of
//! every spacing error streamed and merged in batch order: the numbers do not depend on the
//! thread count. `platoon simulate` runs it for a preset file (`platoon_experiment::lookahead`).

use crate::stats::Moments;
use crate::{check, SimResult, TrajectoryRow};
use nalgebra::{DMatrix, DVector};
use platoon_channel::{ChannelModel, ChannelSampler};
use platoon_mss::lookahead::LookAheadPlatoon;

/// `M`'s nonzeros `(row, column, value)`: the presets' matrices are mostly zeros (memories,
/// plant rows), and a product by a nonzero list costs its length.
fn nonzeros(m: &DMatrix<f64>) -> Vec<(usize, usize, f64)> {
    let mut out = Vec::new();
    for r in 0..m.nrows() {
        for c in 0..m.ncols() {
            if m[(r, c)] != 0.0 {
                out.push((r, c, m[(r, c)]));
            }
        }
    }
    out
}

/// One follower's equation, as nonzero lists: `x⁺ = A x + G s_pred + Σ_ℓ θ_ℓ (B_ℓC_ℓ x +
/// B_ℓD_ℓ s_sender)`, its signals `S x` and `ζ = c_ζ x + d_ζ s_pred`.
struct Loop {
    n: usize,
    signals: usize,
    a: Vec<(usize, usize, f64)>,
    g: Vec<(usize, usize, f64)>,
    /// Per link: its index among all links, its sender (0 the leader), `B C` and `B D`.
    links: Vec<(
        usize,
        usize,
        Vec<(usize, usize, f64)>,
        Vec<(usize, usize, f64)>,
    )>,
    s: Vec<(usize, usize, f64)>,
    c_zeta: Vec<(usize, f64)>,
    d_zeta: Vec<(usize, f64)>,
    /// The link of the predecessor's beacon, whose outcome a kept row records.
    predecessor_link: Option<usize>,
}

impl Loop {
    fn of(platoon: &LookAheadPlatoon) -> Vec<Self> {
        platoon
            .vehicles
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let ids: Vec<usize> = platoon.links_of(i).collect();
                Loop {
                    n: v.n_x(),
                    signals: v.s.nrows(),
                    a: nonzeros(&v.a),
                    g: nonzeros(&v.g),
                    links: v
                        .links
                        .iter()
                        .zip(&ids)
                        .map(|(l, &id)| {
                            (
                                id,
                                l.sender,
                                nonzeros(&(&l.b * &l.c)),
                                nonzeros(&(&l.b * &l.d)),
                            )
                        })
                        .collect(),
                    s: nonzeros(&v.s),
                    c_zeta: v
                        .c_zeta
                        .iter()
                        .copied()
                        .enumerate()
                        .filter(|x| x.1 != 0.0)
                        .collect(),
                    d_zeta: v
                        .d_zeta
                        .iter()
                        .copied()
                        .enumerate()
                        .filter(|x| x.1 != 0.0)
                        .collect(),
                    predecessor_link: v
                        .links
                        .iter()
                        .zip(&ids)
                        .find(|(l, _)| l.sender == i)
                        .map(|(_, &id)| id),
                }
            })
            .collect()
    }
}

/// What every batch reads.
struct Setup<'a> {
    loops: Vec<Loop>,
    channel: &'a ChannelModel,
    seed: u64,
    s0: &'a [DVector<f64>],
    x0: &'a [DVector<f64>],
    groups: check::GroupSums,
}

/// `runs` runs over the steps of `s0` (the leader's signals), every run from the
/// deterministic state `x0`, the links drawn by `channel` in the platoon's link order from
/// `seed`: the moments of every `ζ_i(k)` (`[k * N + i]`), the calibrated test's group sums,
/// and the rows of the first `keep` runs. A kept row's `position` is the vehicle's first
/// signal (Plexe's presets: `y`, in the paper's frame), `theta` the outcome of its
/// predecessor's beacon (1 where it hears none: ACC's radar loses nothing), and `command` its
/// last signal after the step (the presets: `u(k)`, which a beacon of step `k + 1` carries).
/// `progress` is called with the runs done.
///
/// # Panics
/// If `channel` does not have one link per link of the platoon, or cannot be sampled.
#[allow(clippy::too_many_arguments)]
pub fn simulate(
    platoon: &LookAheadPlatoon,
    channel: &ChannelModel,
    seed: u64,
    s0: &[DVector<f64>],
    x0: &[DVector<f64>],
    runs: usize,
    keep: usize,
    progress: &(dyn Fn(usize) + Sync),
) -> SimResult {
    assert_eq!(
        channel.links(),
        platoon.p.len(),
        "one channel link per platoon link"
    );
    let n = platoon.vehicles.len();
    let steps = s0.len();
    let groups = check::GroupSums::new(runs, steps * n);
    let setup = Setup {
        loops: Loop::of(platoon),
        channel,
        seed,
        s0,
        x0,
        groups: groups.layout(),
    };
    crate::in_batches(runs, steps, n, groups, progress, |first, lanes| {
        batch(&setup, first, lanes, keep)
    })
}

/// `out[r] += Σ v x[c]` over the lanes, for a nonzero list and lane-major rows.
#[inline]
fn gemv_lanes(out: &mut [f64], nz: &[(usize, usize, f64)], x: &[f64], lanes: usize, scale: &[f64]) {
    for &(r, c, v) in nz {
        let (o, xc) = (
            &mut out[r * lanes..(r + 1) * lanes],
            &x[c * lanes..(c + 1) * lanes],
        );
        match scale.is_empty() {
            true => o.iter_mut().zip(xc).for_each(|(o, x)| *o += v * x),
            false => o
                .iter_mut()
                .zip(xc)
                .zip(scale)
                .for_each(|((o, x), t)| *o += t * (v * x)),
        }
    }
}

/// One batch of `lanes` runs from run `first`: its moments per point, its kept rows and its
/// share of the group sums. States are lane-major (`x_i[r * lanes + lane]`), so every product
/// is a loop over the lanes.
fn batch(
    setup: &Setup,
    first: usize,
    lanes: usize,
    keep: usize,
) -> (Vec<Moments>, Vec<TrajectoryRow>, check::BatchGroups) {
    let loops = &setup.loops;
    let n = loops.len();
    let links = setup.channel.links();
    let mut sampler = ChannelSampler::new(setup.channel, setup.seed, first as u64, lanes);
    let mut theta = vec![0.0; links * lanes];
    let mut x: Vec<Vec<f64>> = loops
        .iter()
        .zip(setup.x0)
        .map(|(l, x0)| (0..l.n * lanes).map(|j| x0[j / lanes]).collect())
        .collect();
    let mut next: Vec<Vec<f64>> = loops.iter().map(|l| vec![0.0; l.n * lanes]).collect();
    // sig[j]: follower j's signals (0-based j), lane-major.
    let mut sig: Vec<Vec<f64>> = loops.iter().map(|l| vec![0.0; l.signals * lanes]).collect();
    let mut lead = Vec::new();
    let mut zeta = vec![0.0; lanes];
    let mut out = Vec::with_capacity(setup.s0.len() * n);
    let mut sums = setup.groups.for_batch(first, lanes);
    let kept = keep.saturating_sub(first).min(lanes);
    let mut rows = Vec::new();
    for (k, s_lead) in setup.s0.iter().enumerate() {
        // The leader's signals, the same in every lane.
        lead.clear();
        lead.extend(s_lead.iter().flat_map(|&v| std::iter::repeat_n(v, lanes)));
        for (j, l) in loops.iter().enumerate() {
            sig[j].fill(0.0);
            gemv_lanes(&mut sig[j], &l.s, &x[j], lanes, &[]);
        }
        sampler.draw(k as u64, None, &mut theta);
        for (i, l) in loops.iter().enumerate() {
            let pred: &[f64] = if i == 0 { &lead } else { &sig[i - 1] };
            zeta.fill(0.0);
            for &(c, v) in &l.c_zeta {
                zeta.iter_mut()
                    .zip(&x[i][c * lanes..(c + 1) * lanes])
                    .for_each(|(z, x)| *z += v * x);
            }
            for &(c, v) in &l.d_zeta {
                zeta.iter_mut()
                    .zip(&pred[c * lanes..(c + 1) * lanes])
                    .for_each(|(z, x)| *z += v * x);
            }
            let m = Moments::of(&zeta);
            out.push(m);
            sums.add_lanes(first, out.len() - 1, &zeta);
            let xn = &mut next[i];
            xn.fill(0.0);
            gemv_lanes(xn, &l.a, &x[i], lanes, &[]);
            gemv_lanes(xn, &l.g, pred, lanes, &[]);
            for (id, sender, bc, bd) in &l.links {
                let t = &theta[id * lanes..(id + 1) * lanes];
                let from: &[f64] = if *sender == 0 {
                    &lead
                } else {
                    &sig[sender - 1]
                };
                gemv_lanes(xn, bc, &x[i], lanes, t);
                gemv_lanes(xn, bd, from, lanes, t);
            }
            for lane in 0..kept {
                let signal = |r: usize, x: &[f64]| -> f64 {
                    l.s.iter()
                        .filter(|e| e.0 == r)
                        .map(|&(_, c, v)| v * x[c * lanes + lane])
                        .sum()
                };
                rows.push(TrajectoryRow {
                    run: (first + lane) as u64,
                    step: k,
                    vehicle: i + 1,
                    position: signal(0, &x[i]),
                    zeta: zeta[lane],
                    theta: l
                        .predecessor_link
                        .map_or(1.0, |id| theta[id * lanes + lane]),
                    command: signal(l.signals - 1, &next[i]),
                });
            }
        }
        std::mem::swap(&mut x, &mut next);
    }
    (out, rows, sums)
}

#[cfg(test)]
mod tests {
    use super::*;
    use platoon_mss::lookahead::{moments, plexe, Covariance};

    /// The sample moments `got` (`[k * n + i]`) of `runs` runs against the predicted
    /// `(mean, variance)` of every point: normal limits at 6 standard errors, the mean within
    /// `6 σ/√R`, the variance within `6 √((μ4 − σ⁴)/R)` (`μ4` the sample fourth central
    /// moment), plus the round-off of the positions the errors are computed from (1e-12 of
    /// the leader's position `s0[k][0]`). `other` is a second prediction the runs should tell
    /// apart. Returns the points whose predicted variance exceeds 1e-4 and those where
    /// `other`'s variance falls outside the limits.
    fn check_moments(
        got: &[Moments],
        want: &[Vec<(f64, f64)>],
        other: Option<&[Vec<(f64, f64)>]>,
        s0: &[DVector<f64>],
        runs: usize,
        what: &str,
    ) -> (usize, usize) {
        let r = runs as f64;
        let n = want.first().map_or(0, Vec::len);
        let (mut varied, mut other_off) = (0, 0);
        for (k, row) in want.iter().enumerate() {
            for (i, &(m, v)) in row.iter().enumerate() {
                let s = &got[k * n + i];
                let floor = 1e-12 * (1.0 + s0[k][0].abs());
                assert!(
                    (s.mean - m).abs() <= 6.0 * (v / r).sqrt() + floor,
                    "{what}k {k} vehicle {i}: mean {} against {m}",
                    s.mean
                );
                let var = s.variance();
                let sd = ((s.m4 / s.n - var * var).max(0.0) / r).sqrt();
                assert!(
                    (var - v).abs() <= 6.0 * sd + floor * floor,
                    "{what}k {k} vehicle {i}: variance {var} against {v} (sd {sd})"
                );
                varied += usize::from(v > 1e-4);
                if let Some(o) = other {
                    other_off += usize::from((var - o[k][i].1).abs() > 6.0 * sd + floor * floor);
                }
            }
        }
        (varied, other_off)
    }

    /// The leader's beacons `[y, v, u]` over `steps` steps of `dt`: at 20 m/s, it brakes at
    /// 2 m/s² from step 20 for 2 s, then speeds up at 1 m/s² for 4 s; `u(k)` is the
    /// acceleration that took it from step `k − 1` to `k`.
    fn brake_and_recover(steps: usize, dt: f64) -> Vec<DVector<f64>> {
        let accel = |k: usize| match k {
            20..=39 => -2.0,
            40..=79 => 1.0,
            _ => 0.0,
        };
        let (mut y, mut v) = (0.0, 20.0);
        (0..steps)
            .map(|k| {
                let u = if k == 0 { 0.0 } else { accel(k - 1) };
                let s = DVector::from_vec(vec![y, v, u]);
                y += v * dt;
                v += accel(k) * dt;
                s
            })
            .collect()
    }

    /// A CACC, PLOEG, FLATBED, CACC platoon behind a leader that brakes and speeds up, every
    /// link received with probability 0.7: the sample moments of 20,000 runs against Lemma 2
    /// block by block (`moments::predict`), a computation that shares nothing with the runs,
    /// within [`check_moments`]' limits: over the 4 × 120 points a false failure has
    /// probability below 1e-6, and the runs are seeded.
    #[test]
    fn the_runs_have_lemma_2s_moments() {
        let (dt, tau) = (0.1, 0.5);
        let vehicles = vec![
            plexe::cacc(&plexe::Cacc::default(), dt, tau, 1),
            plexe::ploeg(&plexe::Ploeg::default(), dt, tau, 2),
            plexe::flatbed(&plexe::Flatbed::default(), dt, tau, 3),
            plexe::cacc(&plexe::Cacc::default(), dt, tau, 4),
        ];
        let links: usize = vehicles.iter().map(|v| v.links.len()).sum();
        let p = vec![0.7; links];
        let cov = Covariance::Diagonal(p.iter().map(|p| p * (1.0 - p)).collect());
        let la = LookAheadPlatoon::new(plexe::SIGNALS, vehicles, p.clone(), cov).unwrap();
        let s0 = brake_and_recover(120, dt);
        let x0: Vec<DVector<f64>> = la.zero_states();
        let runs = 20_000;
        let got = simulate(
            &la,
            &ChannelModel::Independent { p },
            35,
            &s0,
            &x0,
            runs,
            0,
            &|_| {},
        )
        .moments;
        let want = moments::predict(&la, &s0, &x0);
        let (varied, _) = check_moments(&got, &want, None, &s0, runs, "");
        assert!(varied > 100, "the losses leave variances ({varied} points)");
    }

    /// Bursty links: the same platoon over Gilbert–Elliott chains, one per link and one shared
    /// (bursts of 2–5 steps losing 60–90 %), from a cruise: the sample moments of 20,000 runs
    /// against the bursty Lemma 2 (`lookahead::markov::moments`, on the whole platoon's
    /// per-mode moments), with the same limits as above; and the same runs reject the
    /// Bernoulli prediction at the same marginal rates somewhere (burstiness matters).
    #[test]
    fn the_runs_have_the_bursty_moments() {
        use platoon_channel::{MarkovChain, MarkovLinks};
        use platoon_mss::lookahead::markov;
        let (dt, tau) = (0.1, 0.5);
        let vehicles = vec![
            plexe::cacc(&plexe::Cacc::default(), dt, tau, 1),
            plexe::ploeg(&plexe::Ploeg::default(), dt, tau, 2),
            plexe::cacc(&plexe::Cacc::default(), dt, tau, 3),
        ];
        let links: usize = vehicles.iter().map(|v| v.links.len()).sum();
        for shared in [false, true] {
            let chains = MarkovLinks {
                chains: match shared {
                    true => vec![MarkovChain::gilbert_elliott(0.08, 0.25).unwrap()],
                    false => (0..links)
                        .map(|l| {
                            MarkovChain::gilbert_elliott(
                                0.05 + 0.02 * l as f64,
                                0.2 + 0.05 * l as f64,
                            )
                            .unwrap()
                        })
                        .collect(),
                },
                shared,
                arrival: (0..links)
                    .map(|l| vec![0.98, 0.1 + 0.05 * l as f64])
                    .collect(),
            };
            let p: Vec<f64> = (0..links).map(|l| chains.marginal(l)).collect();
            let la = LookAheadPlatoon::new(
                plexe::SIGNALS,
                vehicles.clone(),
                p.clone(),
                chains.marginal_covariance(),
            )
            .unwrap();
            let s0 = brake_and_recover(150, dt);
            let x0: Vec<DVector<f64>> = la.zero_states();
            let runs = 20_000;
            let model = ChannelModel::Markov {
                links: chains.clone(),
                gilbert_elliott: true,
            };
            let got = simulate(&la, &model, 41, &s0, &x0, runs, 0, &|_| {}).moments;
            let tx: usize = la.vehicles.iter().map(|v| v.n_x()).sum();
            let want = markov::moments(&la, &chains, &s0, &DVector::zeros(tx));
            let bern = moments::predict(&la, &s0, &x0);
            let want: Vec<Vec<(f64, f64)>> = want
                .iter()
                .map(|row| row.iter().map(|w| (w.mean, w.variance)).collect())
                .collect();
            let what = format!("shared {shared}, ");
            let (varied, bernoulli_off) = check_moments(&got, &want, Some(&bern), &s0, runs, &what);
            assert!(varied > 100, "the losses leave variances ({varied} points)");
            assert!(
                bernoulli_off > 0,
                "shared {shared}: the runs cannot tell the bursts from independent losses"
            );
        }
    }

    /// The same seed gives the same numbers, whatever the batching's parallelism.
    #[test]
    fn runs_are_reproducible() {
        let la = LookAheadPlatoon::new(
            plexe::SIGNALS,
            vec![plexe::cacc(&plexe::Cacc::default(), 0.1, 0.5, 1)],
            vec![0.8],
            Covariance::Diagonal(vec![0.16]),
        )
        .unwrap();
        let s0: Vec<DVector<f64>> = (0..30)
            .map(|k| DVector::from_vec(vec![k as f64 * 0.1 * (1.0 + 0.01 * k as f64), 1.0, 0.1]))
            .collect();
        let x0 = vec![DVector::zeros(la.vehicles[0].n_x())];
        let model = ChannelModel::Independent { p: vec![0.8] };
        let a = simulate(&la, &model, 7, &s0, &x0, 600, 3, &|_| {});
        let b = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| simulate(&la, &model, 7, &s0, &x0, 600, 3, &|_| {}));
        assert_eq!(a.moments, b.moments);
        assert_eq!(a.groups, b.groups);
        assert_eq!(a.trajectories, b.trajectories);
        assert_eq!(a.trajectories.len(), 3 * 30);
        assert!(a.moments.iter().any(|m| m.variance() > 0.0));
    }
}
