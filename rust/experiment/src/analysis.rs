//! The analysis report: the MSS verdict of a scenario and the numbers behind it, as
//! `analyze --json` prints them and `analysis.json` stores them.

use platoon_mss::{
    analyze, stationary_within, Analysis, Decision, LimitReason, Platoon, Stationary,
    StationaryBudget,
};
use platoon_scenario::Scenario;
use serde::Serialize;

/// The JSON report (`--json`). Keys are a contract: other tools read them.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub name: String,
    /// `true`, `false`, or `null` when undetermined at the numerical tolerance.
    pub mss: Option<bool>,
    pub mean_converges: Option<bool>,
    pub variance_converges: Option<bool>,
    /// `"mss"`, `"not-mss"` or `"undetermined"`.
    pub verdict: &'static str,
    /// `ρ(A) = max_i ρ(α_i)`.
    pub rho_mean: Option<f64>,
    /// `ρ(A ⊗ A + Δ) = max_i ρ(α_i ⊗ α_i + δ_i)`.
    pub rho_variance: Option<f64>,
    pub failed: Vec<String>,
    pub channels: &'static str,
    /// Slope of the leader's final ramp [m/step], used for the stationary values.
    pub leader_final_slope: f64,
    pub tolerance: Tolerances,
    /// Bursty (Markov-modulated) links only: the chains, and what the verdict would be if
    /// the losses were independent in time at the same marginal rates and correlation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bursty: Option<Bursty>,
    /// How far the stationary variances were computed (they cost `O(N²)` pair blocks; the
    /// verdict and the means `O(N)`).
    pub stationary: StationaryCoverage,
    pub vehicles: Vec<VehicleReport>,
    /// Whether disturbances grow along the string (the paper's section 5.5): the H∞ norms of
    /// every follower's ideal-link and mean loops ([`platoon_mss::string`]).
    pub string_stability: StringReport,
}

/// `string_stability` of the analysis report.
#[derive(Debug, Clone, Serialize)]
pub struct StringReport {
    /// `true` when every follower's ideal-link loop has `‖T_i‖∞ ≤ 1` (within the round-off of
    /// the structural unit gain at ω = 0), `false` when one exceeds `1 + 1e-9` or a loop is
    /// unstable with perfect links (its norm is infinite: `ideal_reason` says which), `null`
    /// in between.
    pub ideal_string_stable: Option<bool>,
    /// The same for the mean dynamics under the losses (`α_i`, `β_i`; per mode over Markov
    /// links with a chain per link); `null` with one chain shared by all links
    /// (`mean_unavailable` says why).
    pub mean_string_stable: Option<bool>,
    /// Where the mean is string unstable: the largest `‖T̄_i‖∞ − 1`, the fraction by which a
    /// disturbance at its frequency grows per vehicle.
    pub growth_per_vehicle: Option<f64>,
    /// `ln 2 / ln ‖T̄‖∞`: after how many vehicles such a disturbance has doubled.
    pub doubling_vehicles: Option<f64>,
    /// `Π_i ‖T_i‖∞` and `Π_i ‖T̄_i‖∞`: bounds on the amplification from the leader to the last.
    pub ideal_product: Option<f64>,
    pub mean_product: Option<f64>,
    /// Where an ideal-link norm is infinite, why, in words: "the loop of vehicle 1 is
    /// unstable with perfect links" (then `ideal_product` is `null` and the verdict `false`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ideal_reason: Option<String>,
    /// Where a mean norm is infinite: "the mean diverges at vehicle 3".
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_reason: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_unavailable: Option<String>,
    /// `true` when every follower's mean-square ℓ2 gain `γ_i` (from the predecessor's
    /// position to its own, the losses included: docs/string-stability.md) is at most 1
    /// within the round-off, so that for **every** manoeuvre of the leader the energy
    /// `E Σ_k |ỹ_i(k)|²` of the deviations does not grow along the string; `false` when one
    /// exceeds `1 + 1e-9` or a follower's variance diverges (its gain is infinite:
    /// `variance_reason`); `null` in between, or where the gain does not bound the string
    /// (`variance_unavailable` says why).
    pub variance_string_stable: Option<bool>,
    /// `Π_i γ_i`: the bound on the leader-to-last mean-square amplification.
    pub second_moment_product: Option<f64>,
    /// Where a gain is infinite: "the variance diverges at vehicle 1" (or the mean).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub variance_reason: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub variance_unavailable: Option<String>,
    /// This scenario's manoeuvre: the peaks over the horizon of `|E ζ_i|` and `Var ζ_i`
    /// (`vehicles[].mean_peak`, `variance_peak`), exact by Lemma 2.
    pub manoeuvre: ManoeuvrePeaks,
    /// The verdict's tolerance (relative to 1).
    pub tolerance: f64,
    pub vehicles: Vec<StringVehicle>,
}

/// What the scenario's own leader does along the string (`string_stability.manoeuvre`).
#[derive(Debug, Clone, Serialize)]
pub struct ManoeuvrePeaks {
    /// How many leading followers have their peaks (the others' are `null`): Lemma 2 costs
    /// `O(N²)` per step, so the peaks are computed for the vehicles that fit
    /// [`PEAK_SECONDS`] and the memory budget; every follower of a platoon of a few hundred.
    pub vehicles: usize,
    /// Over the vehicles with peaks: `true` when, beyond the transient, the variance peaks
    /// never grow from one vehicle to the next by more than their round-off (`2^12 ε` of
    /// the peak); the transient is the vehicles up to the largest variance peak when that
    /// vehicle is not the last, so "true" reads "the variance peaks rise to a largest value
    /// and never rise again"; `false` when the last vehicle's peak is the largest and it
    /// grew (the peaks were still growing where the string ends); `null` with fewer than
    /// two vehicles or all peaks zero.
    pub variance_non_increasing: Option<bool>,
    /// The 1-based vehicle with the largest variance peak (the end of the transient).
    pub largest_variance_peak_at: Option<usize>,
    /// The last vehicle's variance peak over its predecessor's, less 1: how fast the peaks
    /// were still changing where the string (or the computed prefix) ends.
    pub variance_growth_per_vehicle: Option<f64>,
}

/// The seconds `analyze` spends on the manoeuvre's peaks at most ([`ManoeuvrePeaks`]).
pub const PEAK_SECONDS: f64 = 1.0;

/// One follower's string-stability figures: the H∞ norms and their frequencies [rad per
/// sample]; `null` where the figure does not exist, with the reason in words beside it
/// (`ideal_hinf_reason`: "the loop is unstable with perfect links"; `mean_hinf_reason`,
/// `second_moment_gain_reason`: "the mean diverges", "the variance diverges", or "not
/// computed for these links").
#[derive(Debug, Clone, Serialize)]
pub struct StringVehicle {
    pub index: usize,
    pub ideal_hinf: Option<f64>,
    pub ideal_hinf_frequency: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ideal_hinf_reason: Option<&'static str>,
    pub mean_hinf: Option<f64>,
    pub mean_hinf_frequency: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_hinf_reason: Option<&'static str>,
    /// `γ_i`, the mean-square ℓ2 gain, and its frequency.
    pub second_moment_gain: Option<f64>,
    pub second_moment_gain_frequency: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub second_moment_gain_reason: Option<&'static str>,
    /// `max_k |E ζ_i(k)|` and `max_k Var ζ_i(k)` over the horizon for the scenario's leader.
    pub mean_peak: Option<f64>,
    pub variance_peak: Option<f64>,
}

impl StringReport {
    /// The figures of `platoon`, with the peaks of the manoeuvre `y0` (the leader's positions
    /// over the horizon).
    pub fn of(platoon: &Platoon, y0: &[f64]) -> Self {
        let s = platoon_mss::string_stability(platoon);
        let peaks = manoeuvre_peaks(platoon, y0);
        let manoeuvre = ManoeuvrePeaks::of(&peaks);
        let worst = s
            .vehicles
            .iter()
            .filter_map(|v| v.mean.ok().map(|p| p.value))
            .fold(f64::NAN, f64::max);
        Self {
            ideal_string_stable: s.ideal_string_stable,
            mean_string_stable: s.mean_string_stable,
            growth_per_vehicle: s.growth_per_vehicle,
            doubling_vehicles: s.growth_per_vehicle.map(|_| 2f64.ln() / worst.ln()),
            ideal_product: s.ideal_product,
            mean_product: s.mean_product,
            ideal_reason: s.ideal_reason,
            mean_reason: s.mean_reason,
            mean_unavailable: s.mean_unavailable,
            variance_string_stable: s.variance_string_stable,
            second_moment_product: s.second_moment_product,
            variance_reason: s.variance_reason,
            variance_unavailable: s.variance_unavailable,
            manoeuvre,
            tolerance: platoon_mss::string::TOL,
            vehicles: s
                .vehicles
                .iter()
                .enumerate()
                .map(|(i, v)| StringVehicle {
                    index: v.index,
                    ideal_hinf: v.ideal.ok().map(|p| p.value),
                    ideal_hinf_frequency: v.ideal.ok().map(|p| p.omega),
                    ideal_hinf_reason: v.ideal.err().map(missing_words),
                    mean_hinf: v.mean.ok().map(|p| p.value),
                    mean_hinf_frequency: v.mean.ok().map(|p| p.omega),
                    mean_hinf_reason: v.mean.err().map(missing_words),
                    second_moment_gain: v.second_moment.ok().map(|p| p.value),
                    second_moment_gain_frequency: v.second_moment.ok().map(|p| p.omega),
                    second_moment_gain_reason: v.second_moment.err().map(missing_words),
                    mean_peak: peaks.get(i).map(|p| p.0),
                    variance_peak: peaks.get(i).map(|p| p.1),
                })
                .collect(),
        }
    }
}

/// A vehicle's missing figure in words, for its row of the tables (the vehicle is the row).
pub fn missing_words(m: platoon_mss::string::Missing) -> &'static str {
    use platoon_mss::string::Missing;
    match m {
        Missing::UnstableWithPerfectLinks => "the loop is unstable with perfect links",
        Missing::MeanDiverges => "the mean diverges",
        Missing::VarianceDiverges => "the variance diverges",
        Missing::CruiseVariance => "a change of speed leaves a variance that never decays",
        Missing::NotComputed => "not computed for these links",
    }
}

/// `(max_k |E ζ_i(k)|, max_k Var ζ_i(k))` of the leading followers whose Lemma 2 fits
/// [`PEAK_SECONDS`] and the memory budget (the default where `PLATOON_MEMORY` is unset or
/// bad: `platoon predict` reports a bad one).
fn manoeuvre_peaks(platoon: &Platoon, y0: &[f64]) -> Vec<(f64, f64)> {
    let bytes = crate::budget::memory_budget().unwrap_or(crate::budget::DEFAULT_MEMORY);
    let prefix = crate::budget::prediction_prefix(platoon, bytes, PEAK_SECONDS, y0.len());
    if prefix.vehicles == 0 || y0.is_empty() {
        return Vec::new();
    }
    let exact = platoon.prefix(prefix.vehicles);
    let mut peaks = vec![(0.0f64, 0.0f64); prefix.vehicles];
    let mut y = y0.iter().copied();
    let ok = platoon_mss::predict_each(&exact, &mut y, &mut |_, row| {
        for (p, pt) in peaks.iter_mut().zip(row) {
            p.0 = p.0.max(pt.mean.abs());
            p.1 = p.1.max(pt.variance);
        }
    });
    if ok.is_err() {
        return Vec::new();
    }
    peaks
}

impl ManoeuvrePeaks {
    fn of(peaks: &[(f64, f64)]) -> Self {
        let v: Vec<f64> = peaks.iter().map(|p| p.1).collect();
        let largest = (0..v.len()).max_by(|&a, &b| v[a].total_cmp(&v[b]));
        let roundoff = 4096.0 * f64::EPSILON;
        let defined = v.len() >= 2 && largest.is_some_and(|l| v[l] > 0.0);
        let variance_non_increasing = defined.then(|| {
            let l = largest.unwrap_or(0);
            l + 1 < v.len() && v[l..].windows(2).all(|w| w[1] <= w[0] * (1.0 + roundoff))
        });
        let growth =
            (v.len() >= 2 && v[v.len() - 2] > 0.0).then(|| v[v.len() - 1] / v[v.len() - 2] - 1.0);
        Self {
            vehicles: peaks.len(),
            variance_non_increasing,
            largest_variance_peak_at: defined.then(|| largest.unwrap_or(0) + 1),
            variance_growth_per_vehicle: growth,
        }
    }
}

/// Which stationary variances a report holds.
#[derive(Debug, Clone, Serialize)]
pub struct StationaryCoverage {
    /// The budget asked for: `"all"`, `"none"`, `"first K"` or `"default (S s)"`.
    pub budget: String,
    /// 1-based: the first vehicle whose variance converges but was not computed; `null` when
    /// every converging variance is there.
    pub not_computed_from: Option<usize>,
    /// Why not: `"budget"` (the rest would take about `estimated_seconds` more) or `"modes"`
    /// (exact values need the joint state of too many independent chains).
    pub reason: Option<&'static str>,
    pub estimated_seconds: Option<f64>,
}

/// The Markov-channel part of the report. With bursty links `rho_mean` and `rho_variance`
/// are the radii of the per-mode moment operators of the Markov jump linear system
/// (`max_i ρ(Λ1_i)`, `max_i ρ(Λ2_i)`), and so are the per-vehicle `rho_alpha` and
/// `rho_second_moment`.
#[derive(Debug, Clone, Serialize)]
pub struct Bursty {
    /// `true`: one chain drives every link; `false`: one independent chain per link.
    pub shared: bool,
    pub states: usize,
    /// The longest mean stay in a state with the lowest arrival probability [steps].
    pub longest_burst: f64,
    pub independent_in_time: Twin,
}

/// The verdict of the paper's theory (Assumption 2) at the same marginals.
#[derive(Debug, Clone, Serialize)]
pub struct Twin {
    pub verdict: &'static str,
    pub mss: Option<bool>,
    pub rho_mean: Option<f64>,
    pub rho_variance: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Tolerances {
    /// Radii within this of 1 are undetermined.
    pub unit_circle: f64,
    /// Relative size below which a Taylor coefficient at z=1 counts as zero.
    pub zero: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct VehicleReport {
    pub index: usize,
    pub strategy: String,
    pub p: f64,
    pub rho_alpha: Option<f64>,
    pub rho_second_moment: Option<f64>,
    /// `ρ(A_i + B_i C_vi)`, the loop with perfect links.
    pub rho_ideal: Option<f64>,
    /// Growth rate of the fourth moment of the vehicle's own loop (not an MSS condition;
    /// see `platoon_mss::spectral::fourth_moment_radius`). Filled in by `simulate` only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rho_fourth_moment: Option<f64>,
    pub ma_zeros_at_1: Option<usize>,
    pub mb_zeros_at_1: Option<usize>,
    pub ma_at_1: Option<f64>,
    pub mb_at_1: Vec<Option<f64>>,
    pub mean_converges: Option<bool>,
    pub variance_converges: Option<bool>,
    pub stationary_mean: Option<f64>,
    /// `null` where the variance diverges or was not computed: `stationary_variance_status`
    /// says which.
    pub stationary_variance: Option<f64>,
    /// `"computed"`, `"diverges"`, or `"not computed"` (see the report's `stationary`).
    pub stationary_variance_status: &'static str,
}

/// The verdict as a word: `"mss"`, `"not-mss"` or `"undetermined"`.
pub fn verdict_word(d: Decision) -> &'static str {
    match d {
        Decision::Holds => "mss",
        Decision::Fails => "not-mss",
        Decision::Undetermined => "undetermined",
    }
}

/// The stationary budget of a report that does not ask for one: every vehicle whose variance
/// takes no more than 5 s in all, the rest reported as not computed with the time they would
/// take. A platoon of a few hundred vehicles is always complete.
pub const DEFAULT_STATIONARY: StationaryBudget = StationaryBudget {
    vehicles: usize::MAX,
    seconds: 5.0,
};

/// Everything `analyze` reports: the report, and the analysis and stationary values behind it,
/// the stationary variances within [`DEFAULT_STATIONARY`].
pub fn report(s: &Scenario) -> (Report, Analysis, Stationary) {
    let platoon = s.platoon();
    let an = analyze(&platoon);
    let (rep, st) = report_of(s, &platoon, &an, &DEFAULT_STATIONARY);
    (rep, an, st)
}

/// The budget as the report names it.
fn budget_name(b: &StationaryBudget) -> String {
    if *b == StationaryBudget::ALL {
        "all".into()
    } else if b.vehicles == 0 {
        "none".into()
    } else if b.seconds.is_infinite() {
        format!("first {}", b.vehicles)
    } else {
        format!("default ({} s)", b.seconds)
    }
}

/// The report of an analysis already made, with the stationary variances within `budget`.
pub fn report_of(
    s: &Scenario,
    platoon: &Platoon,
    an: &Analysis,
    budget: &StationaryBudget,
) -> (Report, Stationary) {
    let m0 = s.leader.final_slope(s.step_length);
    let st = stationary_within(platoon, an, m0, budget);
    let limit = st.variance_limit;
    let vehicles = s
        .vehicles
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let c = &an.vehicles[i];
            let ver = &an.verdicts[i];
            VehicleReport {
                index: v.index,
                strategy: v.strategy.map_or("custom", |s| s.name()).to_string(),
                p: v.p,
                rho_alpha: c.rho_alpha,
                rho_second_moment: c.rho_second_moment,
                rho_ideal: c.rho_ideal,
                rho_fourth_moment: None,
                ma_zeros_at_1: c.ma_zeros.value(),
                mb_zeros_at_1: c.mb_zeros.value(),
                ma_at_1: c.ma_at_1,
                mb_at_1: c.mb_at_1.clone(),
                mean_converges: ver.mean.as_bool(),
                variance_converges: ver.variance.as_bool(),
                stationary_mean: st.mean[i],
                stationary_variance: st.variance[i],
                stationary_variance_status: if st.variance[i].is_some() {
                    "computed"
                } else if limit.is_some_and(|l| i >= l.from) && ver.variance == Decision::Holds {
                    "not computed"
                } else {
                    "diverges"
                },
            }
        })
        .collect();
    let bursty = bursty_of(platoon);
    let report = Report {
        name: s.name.clone(),
        mss: an.mss.as_bool(),
        mean_converges: an.mean.as_bool(),
        variance_converges: an.variance.as_bool(),
        verdict: verdict_word(an.mss),
        rho_mean: an.rho_mean,
        rho_variance: an.rho_variance,
        failed: an.failed.clone(),
        channels: s.channel.name(),
        leader_final_slope: m0,
        tolerance: Tolerances {
            unit_circle: platoon_mss::conditions::UNIT_TOL,
            zero: platoon_mss::zeros::ZERO_TOL,
        },
        bursty,
        string_stability: StringReport::of(
            platoon,
            &s.leader
                .positions(s.step_length, s.steps)
                .collect::<Vec<f64>>(),
        ),
        stationary: StationaryCoverage {
            budget: budget_name(budget),
            not_computed_from: limit.map(|l| l.from + 1),
            reason: limit.map(|l| match l.reason {
                LimitReason::Budget { .. } => "budget",
                LimitReason::MarkovModes => "modes",
            }),
            estimated_seconds: limit.and_then(|l| match l.reason {
                LimitReason::Budget { estimated_seconds } => Some(estimated_seconds),
                LimitReason::MarkovModes => None,
            }),
        },
        vehicles,
    };
    (report, st)
}

/// The Markov-channel part of the report: the chains, and the verdict at the same marginals
/// independent in time (`O(N)`). `None` for Bernoulli links.
pub fn bursty_of(platoon: &Platoon) -> Option<Bursty> {
    platoon.markov_links().map(|links| {
        let twin = analyze(&platoon.independent_in_time());
        let longest_burst = (0..links.links())
            .map(|i| {
                let chain = links.chain_of(i);
                let a = &links.arrival[i];
                let worst = (0..a.len())
                    .min_by(|&x, &y| a[x].total_cmp(&a[y]))
                    .unwrap_or(0);
                chain.mean_sojourn(worst)
            })
            .fold(0.0, f64::max);
        Bursty {
            shared: links.shared,
            states: links.chains[0].states(),
            longest_burst,
            independent_in_time: Twin {
                verdict: verdict_word(twin.mss),
                mss: twin.mss.as_bool(),
                rho_mean: twin.rho_mean,
                rho_variance: twin.rho_variance,
            },
        }
    })
}
