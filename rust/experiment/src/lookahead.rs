//! The analysis of a look-ahead platoon (Plexe's presets; docs/lookahead.md, docs/plexe.md),
//! as values: the per-vehicle conditions, the zeros at z = 1 from the steady state behind a
//! cruising leader, the stationary values, and Lemma 2 over the scenario's horizon. The
//! analogue of [`crate::analysis`] for the paper's loops.

use platoon_mss::lookahead::{conditions, moments, steady, LookAheadPlatoon, Radii};
use platoon_mss::{Decision, StationaryBudget};
use platoon_scenario::{LinkChannel, LookAheadScenario};
use serde::Serialize;
use std::collections::BTreeMap;

/// One link into a follower.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LinkReport {
    /// 0 is the leader.
    pub sender: usize,
    pub p: f64,
}

/// One follower's numbers.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FollowerReport {
    pub index: usize,
    pub preset: &'static str,
    pub parameters: BTreeMap<&'static str, f64>,
    pub engine_lag: f64,
    pub links: Vec<LinkReport>,
    /// `ρ(α_i)`; `None` where the eigenvalue iteration failed.
    pub rho_mean: Option<f64>,
    /// The radius of its second-moment operator.
    pub rho_second_moment: Option<f64>,
    /// The zeros at z = 1 of its spacing error's mean (`M_11`'s row): 0, 1 or 2 (at least 2);
    /// `None` where no steady state exists (a vehicle ahead, or itself, has `ρ(α) ≥ 1`).
    pub mean_zeros: Option<usize>,
    /// The least over its links of the zeros at z = 1 of what they gate (`M_21`'s row).
    pub link_zeros: Option<usize>,
    /// The stationary mean and variance of the spacing error behind a leader at constant
    /// speed (its initial one), where they exist [m, m²].
    pub stationary_mean: Option<f64>,
    pub stationary_variance: Option<f64>,
}

/// Everything `analyze` reports for a look-ahead platoon (`analyze --json`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LookAheadReport {
    pub name: String,
    pub topology: &'static str,
    pub followers: usize,
    pub links: usize,
    pub channels: String,
    /// The leader speed the stationary values are for [m/s].
    pub cruise_speed: f64,
    pub mean_converges: Option<bool>,
    pub variance_converges: Option<bool>,
    pub mss: Option<bool>,
    pub rho_mean: Option<f64>,
    pub rho_second_moment: Option<f64>,
    /// One sentence per failed or undetermined condition.
    pub failed: Vec<String>,
    pub vehicles: Vec<FollowerReport>,
    /// Where the stationary variances stop, and why (`None`: every one that exists is there).
    pub stationary_limit: Option<String>,
    /// What this analysis does not give yet for look-ahead platoons.
    pub not_computed: Vec<&'static str>,
}

/// What the look-ahead analysis leaves out, said in every report.
pub const NOT_COMPUTED: [&str; 2] = [
    "string stability with a leader input (docs/lookahead.md: not built yet)",
    "bursty (Markov) links: not built for look-ahead links yet",
];

fn channels(s: &LookAheadScenario) -> String {
    match s.channel {
        LinkChannel::Independent => "independent".into(),
        LinkChannel::CommonShock { shock } => format!("common-shock (shock = {shock})"),
    }
}

/// The pair Stein solves' time: an LU of size `n_i n_j` per pair, `(n_i n_j)³ / 1.5`
/// floating-point operations, at 1e9 per second (a round figure for one core of this
/// machine's class; the budget is a guard against hours, not a promise of seconds).
fn stationary_seconds(platoon: &LookAheadPlatoon, k: usize) -> f64 {
    let dims: Vec<f64> = platoon.vehicles[..k]
        .iter()
        .map(|v| v.n_x() as f64)
        .collect();
    let mut flops = 0.0;
    for (i, a) in dims.iter().enumerate() {
        for b in &dims[..=i] {
            flops += (a * b).powi(3) / 1.5;
        }
    }
    flops / 1e9
}

/// The analysis of `s`: the verdict for every follower, the steady state behind its leader's
/// initial speed, and the stationary variances within `budget`.
pub fn report(s: &LookAheadScenario, budget: &StationaryBudget) -> LookAheadReport {
    let platoon = s.platoon();
    let n = platoon.vehicles.len();
    // Where an eigenvalue iteration fails (never seen), every vehicle is undetermined.
    let radii: Vec<Option<Radii>> = match conditions(&platoon) {
        Ok(r) => r.into_iter().map(Some).collect(),
        Err(_) => vec![None; n],
    };
    let mean_d: Vec<Decision> = radii
        .iter()
        .map(|r| Decision::radius_below_one(r.map(|r| r.mean)))
        .collect();
    let var_d: Vec<Decision> = radii
        .iter()
        .map(|r| Decision::radius_below_one(r.map(|r| r.second_moment)))
        .collect();
    // The steady state exists for the followers up to the first whose mean loop is not stable.
    let stable = mean_d.iter().take_while(|d| **d == Decision::Holds).count();
    let v0 = s.leader.initial_speed();
    let (s0, s1) = s.cruise_signals(v0);
    let head = platoon.prefix(stable);
    let st = steady::steady_state(&head, &s0, &s1).ok();
    let mut failed = Vec::new();
    let mut vehicles = Vec::with_capacity(n);
    for (i, f) in s.followers.iter().enumerate() {
        let sv = st.as_ref().and_then(|st| st.vehicles.get(i));
        vehicles.push(FollowerReport {
            index: f.index,
            preset: f.preset.name(),
            parameters: f.preset.parameters().into_iter().collect(),
            engine_lag: f.engine_lag,
            links: f
                .links
                .iter()
                .map(|l| LinkReport {
                    sender: l.sender,
                    p: l.p,
                })
                .collect(),
            rho_mean: radii[i].map(|r| r.mean),
            rho_second_moment: radii[i].map(|r| r.second_moment),
            mean_zeros: sv.map(|v| v.mean_zeros()),
            link_zeros: sv.map(|v| v.link_zeros()),
            stationary_mean: sv.filter(|v| v.zeta_drift.is_zero()).map(|v| {
                match v.zeta_constant.is_zero() {
                    true => 0.0,
                    false => v.zeta_constant.value,
                }
            }),
            stationary_variance: None,
        });
    }
    // The conditions, vehicle by vehicle, as Theorem 1 has them.
    let mut mean_all = Vec::new();
    let mut var_all = Vec::new();
    for (i, v) in vehicles.iter().enumerate() {
        let mz = match v.mean_zeros {
            Some(z) if z >= 1 => Decision::Holds,
            Some(_) => Decision::Fails,
            None => Decision::Undetermined,
        };
        let lz = match v.link_zeros {
            Some(z) if z >= 1 => Decision::Holds,
            Some(_) => Decision::Fails,
            None => Decision::Undetermined,
        };
        let who = format!("vehicle {} ({})", i + 1, v.preset);
        match mean_d[i] {
            Decision::Fails => failed.push(format!(
                "{who}: the mean diverges, ρ(α) = {:.6} ≥ 1",
                v.rho_mean.unwrap_or(f64::NAN)
            )),
            Decision::Undetermined => {
                failed.push(format!("{who}: ρ(α) is too close to 1 to decide"))
            }
            Decision::Holds => {}
        }
        match var_d[i] {
            Decision::Fails => failed.push(format!(
                "{who}: the variance diverges, its second-moment radius is {:.6} ≥ 1",
                v.rho_second_moment.unwrap_or(f64::NAN)
            )),
            Decision::Undetermined => failed.push(format!(
                "{who}: the second-moment radius is too close to 1 to decide"
            )),
            Decision::Holds => {}
        }
        if mz == Decision::Fails {
            failed.push(format!("{who}: its mean spacing error drifts behind a leader at constant speed (no zero at z = 1)"));
        }
        if lz == Decision::Fails {
            failed.push(format!("{who}: what a link gates drifts behind a leader at constant speed (no zero at z = 1), so the variance grows"));
        }
        mean_all.push(Decision::all([mean_d[i], mz]));
        var_all.push(Decision::all([mean_d[i], mz, var_d[i], lz]));
    }
    let mean = Decision::all(mean_all.iter().copied());
    let variance = Decision::all(var_all.iter().copied());
    // The stationary variances: every follower up to the first whose variance does not
    // converge, within the budget.
    let converging = var_all
        .iter()
        .take_while(|d| **d == Decision::Holds)
        .count();
    let mut limit = None;
    if let Some(st) = &st {
        // Zero without a solve (hold's innovations vanish at cruise): every one, at no cost.
        let mut k = converging.min(budget.vehicles);
        while k > 0 && !st.variance_vanishes(k) && stationary_seconds(&platoon, k) > budget.seconds
        {
            k /= 2;
        }
        if k < converging {
            limit = Some(format!(
                "the stationary variances of vehicles {}..{converging} are not computed: {} (estimated {:.0} s for all, budget {} s; `--stationary all`)",
                k + 1,
                if k < budget.vehicles.min(converging) { "beyond the time budget" } else { "beyond `--stationary first K`" },
                stationary_seconds(&platoon, converging),
                budget.seconds
            ));
        }
        match steady::stationary_variance(&head, st, k) {
            Ok(var) => {
                for (v, x) in vehicles.iter_mut().zip(var) {
                    v.stationary_variance = Some(x);
                }
            }
            Err(e) => limit = Some(e.to_string()),
        }
    }
    LookAheadReport {
        name: s.name.clone(),
        topology: "look-ahead",
        followers: n,
        links: platoon.p.len(),
        channels: channels(s),
        cruise_speed: v0,
        mean_converges: mean.as_bool(),
        variance_converges: variance.as_bool(),
        mss: Decision::all([mean, variance]).as_bool(),
        rho_mean: max(radii.iter().map(|r| r.map(|r| r.mean))),
        rho_second_moment: max(radii.iter().map(|r| r.map(|r| r.second_moment))),
        failed,
        vehicles,
        stationary_limit: limit,
        not_computed: NOT_COMPUTED.to_vec(),
    }
}

fn max(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let mut out = Some(0.0f64);
    for v in values {
        out = out.zip(v).map(|(a, b)| a.max(b));
    }
    out
}

/// The exact moments' bytes for the first `k` followers: two generations of pair blocks.
pub fn memory_bytes(platoon: &LookAheadPlatoon, k: usize) -> f64 {
    let dims: Vec<f64> = platoon.vehicles[..k]
        .iter()
        .map(|v| v.n_x() as f64)
        .collect();
    let total: f64 = dims.iter().sum();
    total * total * 8.0
}

/// The work of one step for the first `k` followers, in the units of
/// [`crate::budget::SECONDS_PER_WORK`] (multiply-adds): per pair, every pair of the two rows'
/// blocks through a pair block.
pub fn step_work(platoon: &LookAheadPlatoon, k: usize) -> f64 {
    let rows: Vec<(f64, f64)> = platoon.vehicles[..k]
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let senders = v.links.iter().filter(|l| l.sender > 0).count() + usize::from(i > 0);
            (v.n_x() as f64, (senders + 1) as f64)
        })
        .collect();
    let mut work = 0.0;
    for (i, (ni, ti)) in rows.iter().enumerate() {
        for (nj, tj) in &rows[..=i] {
            work += ti * tj * 2.0 * ni * nj * (ni + nj);
        }
    }
    work
}

/// Lemma 2 for the first `k` followers over the scenario's horizon, from its start:
/// `[step][vehicle] = (mean, variance)` of the spacing error.
pub fn predict(s: &LookAheadScenario, k: usize) -> Vec<Vec<(f64, f64)>> {
    let platoon = s.platoon();
    let head = platoon.prefix(k);
    let x0 = s
        .initial_states(&platoon)
        .expect("a cruise start is validated against the steady state");
    moments::predict(&head, &s.leader_signals(), &x0[..head.vehicles.len()])
}
