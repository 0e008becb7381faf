//! Monte-Carlo simulation of the exact linear platoon model.
//!
//! Each run drives every follower's runtime controller ([`platoon_control`], the code the
//! co-simulation also runs) and its plant `G_i` with channel outcomes drawn by the scenario's
//! channel model ([`platoon_channel`]). Runs are simulated in batches of [`LANES`] runs
//! at once, structure-of-arrays, batches in parallel; statistics are streamed
//! ([`stats::Moments`]) and merged in batch order, so memory does not grow with the number of
//! runs and the numbers do not depend on the thread count.
//!
//! The frame is the paper's (NOTES.md item 5): positions start at zero and
//! `ζ_i = y_{i-1} - (1+h_i) y_i(k) + h_i y_i(k-1)`. The distance channel model sees the
//! real gap `y_{i-1} - y_i + min_gap_i`.

pub mod check;
pub mod compare;
pub mod lookahead;
pub mod stats;

use nalgebra::DVector;
use platoon_channel::{ChannelModel, ChannelSampler, LinkStep};
use platoon_control::{BlockBank, ControllerBank, W};
use platoon_mss::VehicleModel;
use platoon_scenario::{Scenario, VehicleKind};
use rayon::prelude::*;
use stats::Moments;

/// Runs simulated together in one batch.
pub const LANES: usize = 256;

/// One recorded row of a kept trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryRow {
    pub run: u64,
    pub step: usize,
    /// 1-based follower index.
    pub vehicle: usize,
    pub position: f64,
    pub zeta: f64,
    pub theta: f64,
    pub command: f64,
}

/// The simulated statistics of `ζ_i(k)`, `[k * N + i]`.
#[derive(Debug, Clone)]
pub struct SimResult {
    pub runs: usize,
    pub steps: usize,
    pub vehicles: usize,
    pub moments: Vec<Moments>,
    pub trajectories: Vec<TrajectoryRow>,
    /// Per group of runs and point, the power sums the calibrated test resamples
    /// ([`check::test`]).
    pub groups: check::GroupSums,
}

impl SimResult {
    pub fn at(&self, k: usize, i: usize) -> &Moments {
        &self.moments[k * self.vehicles + i]
    }
}

/// A vehicle's dynamics for a batch: a runtime controller and its plant, or a given `F_i`.
enum Dynamics {
    Blocks {
        h: f64,
        controller: Box<ControllerBank>,
        plant: BlockBank,
    },
    Custom(Custom),
}

impl Dynamics {
    fn new(kind: &VehicleKind, model: &VehicleModel, lanes: usize) -> Self {
        match kind {
            VehicleKind::Blocks { blocks, .. } => Dynamics::Blocks {
                h: blocks.h,
                controller: Box::new(ControllerBank::new(blocks, lanes)),
                plant: BlockBank::new(&blocks.plant, lanes),
            },
            VehicleKind::Custom(_) => Dynamics::Custom(Custom {
                model: model.clone(),
                x: (0..lanes).map(|_| DVector::zeros(model.n_x())).collect(),
            }),
        }
    }
}

/// A vehicle given by its `F_i` (Lemma 1's state space), one state per lane.
struct Custom {
    model: VehicleModel,
    x: Vec<DVector<f64>>,
}

impl Custom {
    /// `y_i(k)` for every lane.
    fn position(&self, y: &mut [f64]) {
        for (l, xl) in self.x.iter().enumerate() {
            y[l] = self.model.c_y.dot(&xl.transpose());
        }
    }

    /// Tracking error, command and the step to `k+1`, given the predecessor position and
    /// the channel outcomes.
    fn step(&mut self, y_pred: &[f64], theta: &[f64], zeta: &mut [f64], cmd: &mut [f64]) {
        let model = &self.model;
        for (l, xl) in self.x.iter_mut().enumerate() {
            zeta[l] = model.c_zeta.dot(&xl.transpose()) + model.d_zeta * y_pred[l];
            let v = &model.c_v * &*xl + &model.d_v * y_pred[l];
            cmd[l] = theta[l] * v[0];
            *xl = &model.a * &*xl + &model.b * v * theta[l];
        }
    }
}

/// Link outcomes given instead of drawn, from a replayed loss trace (`[channels] model =
/// "trace"`): simulated run `j` takes the outcomes of the trace's ensemble run `runs[j]`
/// ([`platoon_scenario::Replay::received`]).
#[derive(Clone, Copy)]
pub struct Given<'a> {
    pub replay: &'a platoon_scenario::Replay,
    pub runs: &'a [u64],
}

/// What a batch needs from the scenario.
struct Setup<'a> {
    scenario: &'a Scenario,
    y0: Vec<f64>,
    model: ChannelModel,
    /// The calibrated test's grouping of runs (no sums): each batch fills its share.
    groups: check::GroupSums,
    /// Every follower's `x_i(0)` where the platoon starts away from rest.
    initial: Option<Vec<DVector<f64>>>,
    given: Option<Given<'a>>,
}

/// What one batch gives back: per-point moments, kept rows, the group sums of its runs.
pub(crate) type BatchOut = (Vec<Moments>, Vec<TrajectoryRow>, check::BatchGroups);

/// Simulates `runs_in_batch` runs starting at run `first_run`; returns the per-point moments
/// of the batch and the rows of kept runs (`run < keep`).
///
/// The same code is compiled for AVX-512 and AVX2 besides the portable build, and picked by
/// what the CPU has. None of them fuses a multiply and an add, so all three give the same
/// bits.
#[allow(unsafe_code)]
fn batch(setup: &Setup, first_run: u64, lanes: usize, keep: u64) -> BatchOut {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx512dq") {
            // SAFETY: the CPU has the features the function is compiled for.
            return unsafe { batch_avx512(setup, first_run, lanes, keep) };
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: as above.
            return unsafe { batch_avx2(setup, first_run, lanes, keep) };
        }
    }
    batch_lanes(setup, first_run, lanes, keep)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq")]
fn batch_avx512(s: &Setup, first: u64, lanes: usize, keep: u64) -> BatchOut {
    batch_lanes(s, first, lanes, keep)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn batch_avx2(s: &Setup, first: u64, lanes: usize, keep: u64) -> BatchOut {
    batch_lanes(s, first, lanes, keep)
}

/// One vehicle of the block form, one step, for the `M` lanes from `off`: the channel draw,
/// `ζ_i(k)`, the runtime controller and the plant, fused so that the lanes' values stay in
/// registers. `y_pred` holds `y_{i-1}(k)`, `y_last` `y_i(k-1)`; `given`, where the outcomes
/// are replayed, every lane's `θ_i(k)` in place of the draw. Writes `y_i(k)` to `own` and
/// `ζ`, `θ` and the command to `out`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn blocks_at<const M: usize>(
    h: f64,
    min_gap: f64,
    controller: &mut ControllerBank,
    plant: &mut BlockBank,
    sampler: &mut ChannelSampler,
    ls: &LinkStep,
    given: Option<&[f64]>,
    off: usize,
    y_pred: &[f64],
    y_last: &[f64],
    own: &mut [f64],
    out: &mut VehicleOut,
) {
    let r = off..off + M;
    let y_own = plant.state_output_at::<M>(off);
    let yp: &[f64; M] = y_pred[r.clone()].try_into().unwrap();
    let yl: &[f64; M] = y_last[r.clone()].try_into().unwrap();
    let mut gaps = [0.0; M];
    for k in 0..M {
        gaps[k] = platoon_control::gap(yp[k], y_own[k], min_gap);
    }
    let theta: [f64; M] = match given {
        Some(t) => t[r.clone()].try_into().unwrap(),
        None => sampler.draw_at::<M>(ls, off, &gaps),
    };
    let mut zeta = [0.0; M];
    for k in 0..M {
        zeta[k] = platoon_control::tracking_error(h, yp[k], y_own[k], yl[k]);
    }
    let cmd = controller.step_at::<M>(off, &theta, yp, &y_own);
    plant.advance_at::<M>(off, &cmd);
    own[r.clone()].copy_from_slice(&y_own);
    out.zeta[r.clone()].copy_from_slice(&zeta);
    if out.keep {
        out.theta[r.clone()].copy_from_slice(&theta);
        out.cmd[r].copy_from_slice(&cmd);
    }
}

/// The per-lane results of one vehicle at one step (`θ` and the command only when trajectories
/// are kept).
struct VehicleOut {
    keep: bool,
    zeta: Vec<f64>,
    theta: Vec<f64>,
    cmd: Vec<f64>,
}

#[inline(always)]
fn batch_lanes(setup: &Setup, first_run: u64, lanes: usize, keep: u64) -> BatchOut {
    let s = setup.scenario;
    let n = s.vehicles.len();
    let steps = setup.y0.len();
    let mut dyn_: Vec<Dynamics> = s
        .vehicles
        .iter()
        .map(|v| Dynamics::new(&v.kind, &v.model, lanes))
        .collect();
    let mut sampler = ChannelSampler::new(&setup.model, s.seed, first_run, lanes);
    let mut pos = vec![0.0; n * lanes];
    let mut last = vec![0.0; n * lanes];
    if let Some(x0) = &setup.initial {
        for (i, (d, x)) in dyn_.iter_mut().zip(x0).enumerate() {
            match (d, &s.vehicles[i].kind) {
                (
                    Dynamics::Blocks {
                        controller, plant, ..
                    },
                    VehicleKind::Blocks { blocks, .. },
                ) => {
                    let rs = platoon_mss::RuntimeState::split(blocks, x);
                    controller.set_state(&rs);
                    plant.set_state(&rs.plant);
                    last[i * lanes..(i + 1) * lanes].fill(rs.y_prev);
                }
                // A given F_i computes ζ from its own state.
                (Dynamics::Custom(c), _) => c.x.iter_mut().for_each(|xl| xl.copy_from(x)),
                _ => unreachable!("a vehicle's dynamics follow its kind"),
            }
        }
    }
    let kept = keep.saturating_sub(first_run).min(lanes as u64) as usize;
    let mut vo = VehicleOut {
        keep: kept > 0,
        zeta: vec![0.0; lanes],
        theta: vec![0.0; lanes],
        cmd: vec![0.0; lanes],
    };
    let mut leader_now = vec![0.0; lanes];
    let mut given = setup.given.map(|g| (g, vec![0.0; lanes]));
    let mut out = Vec::with_capacity(steps * n);
    let mut sums = setup.groups.for_batch(first_run as usize, lanes);
    let mut rows = Vec::new();
    for k in 0..steps {
        leader_now.fill(setup.y0[k]);
        for i in 0..n {
            let ls = sampler.link_step(k as u64, i);
            let given_theta = match &mut given {
                Some((g, theta)) => {
                    for (l, t) in theta.iter_mut().enumerate() {
                        let run = g.runs[first_run as usize + l] as usize;
                        *t = f64::from(u8::from(g.replay.received(run, k, i + 1)));
                    }
                    Some(&theta[..])
                }
                None => None,
            };
            let (before, rest) = pos.split_at_mut(i * lanes);
            let own = &mut rest[..lanes];
            let y_pred = if i == 0 {
                &leader_now[..]
            } else {
                &before[(i - 1) * lanes..]
            };
            let y_last = &last[i * lanes..(i + 1) * lanes];
            let min_gap = s.vehicles[i].min_gap;
            match &mut dyn_[i] {
                Dynamics::Blocks {
                    h,
                    controller,
                    plant,
                } => {
                    let mut off = 0;
                    while off + W <= lanes {
                        blocks_at::<W>(
                            *h,
                            min_gap,
                            controller,
                            plant,
                            &mut sampler,
                            &ls,
                            given_theta,
                            off,
                            y_pred,
                            y_last,
                            own,
                            &mut vo,
                        );
                        off += W;
                    }
                    for l in off..lanes {
                        blocks_at::<1>(
                            *h,
                            min_gap,
                            controller,
                            plant,
                            &mut sampler,
                            &ls,
                            given_theta,
                            l,
                            y_pred,
                            y_last,
                            own,
                            &mut vo,
                        );
                    }
                    controller.commit();
                    plant.commit();
                }
                Dynamics::Custom(c) => {
                    c.position(own);
                    for l in 0..lanes {
                        let gap = platoon_control::gap(y_pred[l], own[l], min_gap);
                        vo.theta[l] = match given_theta {
                            Some(t) => t[l],
                            None => sampler.draw_at::<1>(&ls, l, &[gap])[0],
                        };
                    }
                    c.step(y_pred, &vo.theta, &mut vo.zeta, &mut vo.cmd);
                }
            }
            let m = Moments::of(&vo.zeta);
            out.push(m);
            sums.add_lanes(first_run as usize, out.len() - 1, &vo.zeta);
            for l in 0..kept {
                rows.push(TrajectoryRow {
                    run: first_run + l as u64,
                    step: k,
                    vehicle: i + 1,
                    position: own[l],
                    zeta: vo.zeta[l],
                    theta: vo.theta[l],
                    command: vo.cmd[l],
                });
            }
        }
        // `pos` is rewritten at the next step: swap instead of copying.
        std::mem::swap(&mut last, &mut pos);
    }
    (out, rows, sums)
}

/// Runs `runs` realisations of the scenario's platoon over steps `0..=K`, keeping the
/// trajectories of the first `keep` runs. `progress` is called with the number of runs done.
pub fn simulate(
    scenario: &Scenario,
    runs: usize,
    keep: usize,
    progress: &(dyn Fn(usize) + Sync),
) -> SimResult {
    simulate_runs(scenario, runs, keep, progress, None)
}

/// [`simulate`] with the links' outcomes given: `given.runs.len()` runs, run `j` on the
/// outcomes of the trace's run `given.runs[j]`, and each kept row named by that run. The
/// scenario's channel is not drawn.
pub fn simulate_given(
    scenario: &Scenario,
    given: Given,
    keep: usize,
    progress: &(dyn Fn(usize) + Sync),
) -> SimResult {
    let mut r = simulate_runs(scenario, given.runs.len(), keep, progress, Some(given));
    for row in &mut r.trajectories {
        row.run = given.runs[row.run as usize];
    }
    r
}

fn simulate_runs(
    scenario: &Scenario,
    runs: usize,
    keep: usize,
    progress: &(dyn Fn(usize) + Sync),
    given: Option<Given>,
) -> SimResult {
    let n = scenario.vehicles.len();
    let y0 = scenario.leader_trajectory();
    let steps = y0.len();
    let groups = check::GroupSums::new(runs, steps * n);
    // A platoon formed in motion starts every run at its cruise equilibrium.
    let initial = match scenario.start {
        platoon_scenario::Start::Rest => None,
        platoon_scenario::Start::Cruise => {
            let platoon = scenario.platoon();
            Some((0..n).map(|i| platoon.initial_state(i)).collect())
        }
    };
    let setup = Setup {
        scenario,
        y0,
        // Given outcomes draw nothing: ideal links keep the sampler idle.
        model: match given {
            Some(_) => platoon_channel::ChannelModel::Independent { p: vec![1.0; n] },
            None => scenario.channel.clone(),
        },
        groups: groups.layout(),
        initial,
        given,
    };
    in_batches(runs, steps, n, groups, progress, |first, lanes| {
        batch(&setup, first as u64, lanes, keep as u64)
    })
}

/// `runs` runs over `steps` steps of `n` followers, `batch(first, lanes)` simulating runs
/// `first..first + lanes` (at most [`LANES`]): batches in parallel, a few per thread at a time
/// (bounded memory), their moments, group sums and kept rows merged in batch order, so the
/// numbers do not depend on the thread count. `progress` is called with the runs done.
pub(crate) fn in_batches(
    runs: usize,
    steps: usize,
    n: usize,
    mut groups: check::GroupSums,
    progress: &(dyn Fn(usize) + Sync),
    batch: impl Fn(usize, usize) -> BatchOut + Sync,
) -> SimResult {
    let batches = runs.div_ceil(LANES);
    let mut total = vec![Moments::default(); steps * n];
    let mut trajectories = Vec::new();
    let group = 4 * rayon::current_num_threads().max(1);
    let done = std::sync::atomic::AtomicUsize::new(0);
    for g0 in (0..batches).step_by(group) {
        let results: Vec<BatchOut> = (g0..(g0 + group).min(batches))
            .into_par_iter()
            .map(|b| {
                let first = b * LANES;
                let lanes = LANES.min(runs - first);
                let r = batch(first, lanes);
                let d = done.fetch_add(lanes, std::sync::atomic::Ordering::Relaxed) + lanes;
                progress(d);
                r
            })
            .collect();
        for (m, rows, sums) in results {
            for (t, b) in total.iter_mut().zip(&m) {
                *t = t.merge(b);
            }
            groups.merge_batch(&sums, &m);
            trajectories.extend(rows);
        }
    }
    SimResult {
        runs,
        steps,
        vehicles: n,
        moments: total,
        trajectories,
        groups,
    }
}

#[cfg(test)]
mod tests;
