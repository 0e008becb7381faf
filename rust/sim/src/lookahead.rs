//! Monte Carlo of a look-ahead platoon (Plexe's presets; `platoon_mss::lookahead`): every run
//! steps each follower's loop with its links' outcomes drawn by the channel model over the
//! platoon's links (counter-based: a pure function of seed, run, step and link, as for the
//! paper's loops), in batches of [`crate::LANES`] runs, batches in parallel, the moments of
//! every spacing error streamed and merged in batch order: the numbers do not depend on the
//! thread count. Not yet wired to `platoon simulate` (docs/lookahead.md).

use crate::stats::Moments;
use crate::LANES;
use nalgebra::DVector;
use platoon_channel::{ChannelModel, ChannelSampler};
use platoon_mss::lookahead::LookAheadPlatoon;
use rayon::prelude::*;

/// The moments of `ζ_i(k)` over `runs` runs, `[k * N + i]`, for `k = 0..s0.len()`, every run
/// from the deterministic state `x0`. `channel` draws the platoon's links, in the platoon's
/// link order.
///
/// # Panics
/// If `channel` does not have one link per link of the platoon, or cannot be sampled.
pub fn simulate(
    platoon: &LookAheadPlatoon,
    channel: &ChannelModel,
    seed: u64,
    s0: &[DVector<f64>],
    x0: &[DVector<f64>],
    runs: usize,
) -> Vec<Moments> {
    assert_eq!(
        channel.links(),
        platoon.p.len(),
        "one channel link per platoon link"
    );
    let batches: Vec<(usize, usize)> = (0..runs)
        .step_by(LANES)
        .map(|first| (first, LANES.min(runs - first)))
        .collect();
    let per_batch: Vec<Vec<Moments>> = batches
        .par_iter()
        .map(|&(first, lanes)| batch(platoon, channel, seed, s0, x0, first, lanes))
        .collect();
    let mut out = per_batch[0].clone();
    for b in &per_batch[1..] {
        for (m, x) in out.iter_mut().zip(b) {
            *m = m.merge(x);
        }
    }
    out
}

/// One batch of `lanes` runs from run `first`.
fn batch(
    platoon: &LookAheadPlatoon,
    channel: &ChannelModel,
    seed: u64,
    s0: &[DVector<f64>],
    x0: &[DVector<f64>],
    first: usize,
    lanes: usize,
) -> Vec<Moments> {
    let n = platoon.vehicles.len();
    let mut sampler = ChannelSampler::new(channel, seed, first as u64, lanes);
    let mut theta = vec![0.0; platoon.p.len() * lanes];
    let mut x: Vec<Vec<DVector<f64>>> = (0..lanes).map(|_| x0.to_vec()).collect();
    let mut zeta = vec![0.0; lanes];
    let mut out = Vec::with_capacity(s0.len() * n);
    for (k, s_lead) in s0.iter().enumerate() {
        sampler.draw(k as u64, None, &mut theta);
        let mut stepped = Vec::with_capacity(lanes);
        for (lane, xl) in x.iter().enumerate() {
            let signals: Vec<DVector<f64>> = std::iter::once(s_lead.clone())
                .chain(platoon.vehicles.iter().zip(xl).map(|(v, xi)| &v.s * xi))
                .collect();
            let mut next = Vec::with_capacity(n);
            for (i, v) in platoon.vehicles.iter().enumerate() {
                let mut xn = &v.a * &xl[i] + &v.g * &signals[i];
                for (link, l) in v.links.iter().zip(platoon.links_of(i)) {
                    if theta[l * lanes + lane] != 0.0 {
                        xn += &link.b * (&link.c * &xl[i] + &link.d * &signals[link.sender]);
                    }
                }
                next.push(xn);
            }
            stepped.push((signals, next));
        }
        for i in 0..n {
            let v = &platoon.vehicles[i];
            for (lane, xl) in x.iter().enumerate() {
                let signals = &stepped[lane].0;
                zeta[lane] = (&v.c_zeta * &xl[i])[0] + (&v.d_zeta * &signals[i])[0];
            }
            out.push(Moments::of(&zeta));
        }
        x = stepped.into_iter().map(|(_, next)| next).collect();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use platoon_mss::lookahead::{moments, plexe, Covariance};

    /// A CACC, PLOEG, FLATBED, CACC platoon behind a leader that brakes and speeds up, every
    /// link received with probability 0.7: the sample moments of 20,000 runs against Lemma 2
    /// block by block (`moments::predict`), a computation that shares nothing with the runs.
    /// Normal limits at 6 standard errors: the mean within `6 σ/√R`, the variance within
    /// `6 √((μ4 − σ⁴)/R)` (`μ4` the sample fourth central moment); over the 4 × 120 points a
    /// false failure has probability below 1e-6, and the runs are seeded. Plus the round-off
    /// of the positions the errors are computed from (1e-12 of 10³ m).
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
        // The leader at 20 m/s brakes at 2 m/s² for 2 s, then speeds up at 1 m/s² for 4 s.
        let (mut y, mut v) = (0.0, 20.0);
        let s0: Vec<DVector<f64>> = (0..120)
            .map(|k| {
                let a = match k {
                    0..=19 => 0.0,
                    20..=39 => -2.0,
                    40..=79 => 1.0,
                    _ => 0.0,
                };
                let prev = if k == 0 { 0.0 } else { a };
                let s = DVector::from_vec(vec![y, v, prev]);
                y += v * dt;
                v += a * dt;
                s
            })
            .collect();
        let x0: Vec<DVector<f64>> = la
            .vehicles
            .iter()
            .map(|v| DVector::zeros(v.n_x()))
            .collect();
        let runs = 20_000;
        let got = simulate(&la, &ChannelModel::Independent { p }, 35, &s0, &x0, runs);
        let want = moments::predict(&la, &s0, &x0);
        let r = runs as f64;
        let n = la.vehicles.len();
        let mut varied = 0;
        for (k, row) in want.iter().enumerate() {
            for (i, &(m, v)) in row.iter().enumerate() {
                let s = &got[k * n + i];
                let floor = 1e-12 * (1.0 + s0[k][0].abs());
                assert!(
                    (s.mean - m).abs() <= 6.0 * (v / r).sqrt() + floor,
                    "k {k} vehicle {i}: mean {} against {m}",
                    s.mean
                );
                let var = s.variance();
                let sd = ((s.m4 / s.n - var * var).max(0.0) / r).sqrt();
                assert!(
                    (var - v).abs() <= 6.0 * sd + floor * floor,
                    "k {k} vehicle {i}: variance {var} against {v} (sd {sd})"
                );
                varied += usize::from(v > 1e-4);
            }
        }
        assert!(varied > 100, "the losses leave variances ({varied} points)");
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
        let a = simulate(&la, &model, 7, &s0, &x0, 600);
        let b = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| simulate(&la, &model, 7, &s0, &x0, 600));
        assert_eq!(a, b);
        assert!(a.iter().any(|m| m.variance() > 0.0));
    }
}
