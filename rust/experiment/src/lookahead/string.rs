//! `analyze`'s string stability of a look-ahead platoon, with the leader as the input
//! (`platoon_mss::lookahead::string`; docs/lookahead.md, "String stability with a leader
//! input"): the report's section and its JSON keys.

use super::FollowerReport;
use platoon_mss::lookahead::{LookAheadPlatoon, Radii};
use serde::Serialize;

/// The gains from the leader's acceleration to each follower's (`string_stability`;
/// `platoon_mss::lookahead::string`): `<= 1` for every follower is string stability with a
/// leader input, for every manoeuvre of the leader of finite energy.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LeaderStringReport {
    /// What the figures are, in words.
    pub definition: &'static str,
    /// Every follower's `||T_0i||` with every packet arriving is at most 1 (within the
    /// round-off of the unit gain at ω = 0); `false` when one exceeds `1 + tolerance` or is
    /// infinite (`ideal_reason`); `null` in between or where not computed (`limit`).
    pub ideal_string_stable: Option<bool>,
    /// The same for the mean dynamics under the losses.
    pub mean_string_stable: Option<bool>,
    /// The same for the mean-square gains `γ_0i`: `E‖y_i‖² ≤ ‖y_0‖²` for every manoeuvre.
    pub variance_string_stable: Option<bool>,
    /// All three.
    pub string_stable: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ideal_reason: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_reason: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub variance_reason: Option<String>,
    /// Where the figures stop short of the platoon (the work budget).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limit: Option<String>,
    /// The verdicts' tolerance (relative to 1).
    pub tolerance: f64,
    pub vehicles: Vec<LeaderStringVehicle>,
    /// The figures themselves, for the design's objectives and constraints.
    #[serde(skip)]
    pub figures: platoon_mss::lookahead::string::LeaderString,
}

/// One follower's gains from the leader's acceleration, their frequencies [rad per step], and
/// the reason in words where a gain does not exist.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LeaderStringVehicle {
    pub index: usize,
    pub ideal_gain: Option<f64>,
    pub ideal_gain_frequency: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ideal_gain_reason: Option<&'static str>,
    pub mean_gain: Option<f64>,
    pub mean_gain_frequency: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_gain_reason: Option<&'static str>,
    pub second_moment_gain: Option<f64>,
    pub second_moment_gain_frequency: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub second_moment_gain_reason: Option<&'static str>,
}

/// The definition `string_stability.definition` states.
pub const LEADER_STRING_DEFINITION: &str = "the gain from the leader's acceleration to each follower's (in energy over all time, for every manoeuvre of the leader, a change of speed included): with perfect links, of the mean under the losses, and in mean square (E||a_i||^2 <= gain^2 ||a_0||^2); <= 1 for every follower is string stable with a leader input";

impl LeaderStringReport {
    /// The figures of `platoon`, whose leader's beacons are those of a scenario with step
    /// `ts`; the followers' link zeros say where a change of speed leaves a variance.
    pub fn of(
        platoon: &LookAheadPlatoon,
        radii: Option<&[Radii]>,
        means: Option<(&LookAheadPlatoon, Option<&[Radii]>)>,
        ts: f64,
        vehicles: &[FollowerReport],
    ) -> Self {
        use platoon_mss::lookahead::string::{beacon_taps, leader_string_parts, Parts, BUDGET};
        let one_zero = vehicles
            .iter()
            .position(|v| v.link_zeros.is_some_and(|z| z < 2));
        let taps = beacon_taps(ts);
        // Over bursty links the mean gains are the lifted platoon's (exact, per mode), and the
        // mean-square ones are not derived: the losses are correlated in time. The platoon
        // gives the perfect links' gains alone, then.
        let parts = match means {
            None => Parts::ALL,
            Some(_) => Parts {
                ideal: true,
                mean: false,
                second_moment: false,
            },
        };
        let mut s = leader_string_parts(platoon, radii, &taps, ts, one_zero, BUDGET, parts);
        if let Some((lifted, lifted_radii)) = means {
            let mean_only = Parts {
                ideal: false,
                mean: true,
                second_moment: false,
            };
            // The lifted loops are deterministic: their mean radii are the chains' `ρ(Λ1_i)`,
            // which the report has (their own conditions would solve the lifted loops'
            // second-moment problems, large, for nothing).
            let m =
                leader_string_parts(lifted, lifted_radii, &taps, ts, one_zero, BUDGET, mean_only);
            for (v, w) in s.vehicles.iter_mut().zip(&m.vehicles) {
                v.mean = w.mean;
                v.second_moment = Err(platoon_mss::string::Missing::NotComputed);
            }
            s.mean_string_stable = m.mean_string_stable;
            s.mean_reason = m.mean_reason;
            s.variance_string_stable = None;
            s.variance_reason = None;
            let why = "the mean-square gains over bursty links are not derived (the losses are correlated in time)";
            // Each call's limit, said of its own figures.
            let said = [
                s.limit.take().map(|l| format!("with perfect links, {l}")),
                m.limit
                    .map(|l| format!("of the mean (the lifted loops), {l}")),
                Some(why.to_string()),
            ];
            s.limit = Some(said.into_iter().flatten().collect::<Vec<_>>().join("; "));
        }
        let fig = |f: platoon_mss::string::Figure| {
            (
                f.ok().map(|p| p.value),
                f.ok().map(|p| p.omega),
                f.err().map(crate::analysis::missing_words),
            )
        };
        Self {
            definition: LEADER_STRING_DEFINITION,
            ideal_string_stable: s.ideal_string_stable,
            mean_string_stable: s.mean_string_stable,
            variance_string_stable: s.variance_string_stable,
            string_stable: s.verdict(),
            ideal_reason: s.ideal_reason.clone(),
            mean_reason: s.mean_reason.clone(),
            variance_reason: s.variance_reason.clone(),
            limit: s.limit.clone(),
            tolerance: platoon_mss::string::TOL,
            vehicles: s
                .vehicles
                .iter()
                .map(|v| {
                    let (ideal_gain, ideal_gain_frequency, ideal_gain_reason) = fig(v.ideal);
                    let (mean_gain, mean_gain_frequency, mean_gain_reason) = fig(v.mean);
                    let (
                        second_moment_gain,
                        second_moment_gain_frequency,
                        second_moment_gain_reason,
                    ) = fig(v.second_moment);
                    LeaderStringVehicle {
                        index: v.index,
                        ideal_gain,
                        ideal_gain_frequency,
                        ideal_gain_reason,
                        mean_gain,
                        mean_gain_frequency,
                        mean_gain_reason,
                        second_moment_gain,
                        second_moment_gain_frequency,
                        second_moment_gain_reason,
                    }
                })
                .collect(),
            figures: s,
        }
    }
}
