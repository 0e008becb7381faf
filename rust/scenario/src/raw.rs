//! The scenario file as written: serde structures with spans, before any validation.
//! Nothing outside this crate sees these types.

use serde::Deserialize;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawScenario {
    pub name: Spanned<String>,
    pub description: Option<String>,
    pub step_length: Spanned<f64>,
    pub steps: Spanned<i64>,
    pub leader: Spanned<RawLeader>,
    pub vehicles: Spanned<Vec<Spanned<RawVehicle>>>,
    pub channels: Option<Spanned<RawChannels>>,
    pub sumo: Option<Spanned<RawSumo>>,
    pub expect: Option<Spanned<RawExpect>>,
    pub platoon: Option<Spanned<RawPlatoon>>,
    pub design: Option<Spanned<crate::design::RawDesign>>,
}

/// The `[platoon]` table: how the platoon starts.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPlatoon {
    pub start: Option<Spanned<String>>,
}

/// The `[expect]` table: what `platoon check` compares with.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawExpect {
    pub verdict: Option<Spanned<String>>,
    pub conclusion: Option<Spanned<String>>,
    pub string_stable: Option<Spanned<bool>>,
}

/// The `[sumo]` table of a co-simulation scenario.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSumo {
    pub net: Spanned<String>,
    pub routes: Option<Spanned<Vec<String>>>,
    pub additional: Option<Spanned<Vec<String>>>,
    pub route: Spanned<Vec<String>>,
    pub depart_pos: Spanned<f64>,
    pub depart_lane: Option<Spanned<i64>>,
    pub lane_changes: Option<Spanned<String>>,
    pub traffic: Option<Spanned<String>>,
    pub begin: Option<Spanned<f64>>,
    pub respect_limits: Option<bool>,
    pub vtype: Option<Spanned<RawVtype>>,
    pub options: Option<Spanned<Vec<String>>>,
    /// Who drives the followers in SUMO: `"speed"` (the controller's commanded speeds, the
    /// default for the paper's loops) or `"plexe"` (SUMO's own CC model, for presets).
    pub actuator: Option<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawVtype {
    pub accel: Option<f64>,
    pub decel: Option<f64>,
    pub max_speed: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLeader {
    pub driven_by: Option<Spanned<String>>,
    pub speed: Option<Spanned<f64>>,
    pub initial_speed: Option<Spanned<f64>>,
    pub segments: Option<Spanned<Vec<Spanned<RawSegment>>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSegment {
    pub until: Spanned<f64>,
    pub accel: Spanned<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawVehicle {
    pub count: Option<Spanned<i64>>,
    pub plant: Option<Spanned<RawTf>>,
    pub controller: Option<Spanned<RawTf>>,
    pub headway: Option<Spanned<f64>>,
    /// The paper's strategy; look-ahead presets (`controller.preset`) hold, as Plexe does.
    pub strategy: Option<Spanned<String>>,
    /// One arrival probability, or (look-ahead) one per entry of `uses`.
    pub p: Option<Spanned<NumOrList>>,
    /// Look-ahead: the vehicles it hears (`predecessor`, `leader`, `predecessor-K`,
    /// `vehicle-J`).
    pub uses: Option<Spanned<Vec<Spanned<String>>>>,
    /// Look-ahead presets: the engine's first-order lag `τ` [s].
    pub engine_lag: Option<Spanned<f64>>,
    /// Look-ahead `linear` controller: what each link does with a lost beacon (`hold`,
    /// `extrapolate`, `zero`), one for all or one per entry of `uses`.
    pub compensation: Option<Spanned<StrOrList>>,
    pub length: Option<Spanned<f64>>,
    pub min_gap: Option<Spanned<f64>>,
    pub gain_schedule_window: Option<Spanned<i64>>,
    pub custom: Option<Spanned<RawCustom>>,
    /// Look-ahead `custom` preset: the loop's matrices.
    #[serde(rename = "loop")]
    pub lookahead_loop: Option<Spanned<RawLoop>>,
}

/// A root: a real number, or `[re, im]` for the conjugate pair `re ± i im`.
#[derive(Debug)]
pub enum RawRoot {
    Real(f64),
    Pair([f64; 2]),
}

impl<'de> Deserialize<'de> for RawRoot {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Root;
        const WANT: &str = "a root: a number, or [re, im] for the pair re ± i im";
        impl<'de> serde::de::Visitor<'de> for Root {
            type Value = RawRoot;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(WANT)
            }
            fn visit_f64<E>(self, v: f64) -> Result<RawRoot, E> {
                Ok(RawRoot::Real(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<RawRoot, E> {
                Ok(RawRoot::Real(v as f64))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<RawRoot, A::Error> {
                use serde::de::Error;
                let re: f64 = a
                    .next_element()?
                    .ok_or_else(|| A::Error::invalid_length(0, &WANT))?;
                let im: f64 = a
                    .next_element()?
                    .ok_or_else(|| A::Error::invalid_length(1, &WANT))?;
                if a.next_element::<f64>()?.is_some() {
                    return Err(A::Error::invalid_length(3, &WANT));
                }
                Ok(RawRoot::Pair([re, im]))
            }
        }
        d.deserialize_any(Root)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTf {
    pub zeros: Option<Vec<RawRoot>>,
    pub poles: Option<Vec<RawRoot>>,
    pub gain: Option<f64>,
    pub num: Option<Vec<f64>>,
    pub den: Option<Vec<f64>>,
    /// A look-ahead controller by name (`plexe-cacc`, ...) instead of a transfer function,
    /// with its parameters overridden by name below (`lookahead.rs` checks which belong).
    pub preset: Option<Spanned<String>>,
    pub c1: Option<Spanned<f64>>,
    pub xi: Option<Spanned<f64>>,
    pub omega_n: Option<Spanned<f64>>,
    pub h: Option<Spanned<f64>>,
    pub kp: Option<Spanned<f64>>,
    pub kd: Option<Spanned<f64>>,
    pub ka: Option<Spanned<f64>>,
    pub kv: Option<Spanned<f64>>,
    pub d: Option<Spanned<f64>>,
    pub lambda: Option<Spanned<f64>>,
    pub b: Option<Spanned<f64>>,
    pub k_leader: Option<Spanned<f64>>,
    pub k_predecessor: Option<Spanned<f64>>,
    pub k_first: Option<Spanned<f64>>,
}

/// Assumption 3's general class: the seven matrices of `F_i`, rows as arrays.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCustom {
    pub a: Vec<Vec<f64>>,
    pub b: Vec<Vec<f64>>,
    pub c_y: Vec<f64>,
    pub c_zeta: Vec<f64>,
    pub c_v: Vec<Vec<f64>>,
    pub d_zeta: f64,
    pub d_v: Vec<f64>,
}

/// A look-ahead loop's own matrices (`controller = { preset = "custom" }`, the `loop` table),
/// rows as arrays, after `platoon_mss::lookahead::LookAheadVehicle`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLoop {
    pub a: Vec<Vec<f64>>,
    /// The lossless on-board measurement of the predecessor's signals (default zero).
    pub g: Option<Vec<Vec<f64>>>,
    pub s: Vec<Vec<f64>>,
    pub c_zeta: Vec<f64>,
    pub d_zeta: Vec<f64>,
    /// One per entry of `uses`.
    pub links: Vec<RawLoopLink>,
}

/// One link's `B`, `C`, `D`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLoopLink {
    pub b: Vec<Vec<f64>>,
    pub c: Vec<Vec<f64>>,
    pub d: Vec<Vec<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawChannels {
    pub model: Option<Spanned<String>>,
    pub shock: Option<Spanned<f64>>,
    pub covariance: Option<Spanned<Vec<Vec<f64>>>>,
    pub seed: Option<Spanned<i64>>,
    // gilbert-elliott: a number for every link, or one per link
    pub p_good_to_bad: Option<Spanned<NumOrList>>,
    pub p_bad_to_good: Option<Spanned<NumOrList>>,
    pub loss_good: Option<Spanned<NumOrList>>,
    pub loss_bad: Option<Spanned<NumOrList>>,
    /// Instead of `loss_bad`: the stationary loss rate it must give.
    pub loss_rate: Option<Spanned<NumOrList>>,
    // gilbert-elliott and markov: one chain for all links (`true`) or one per link
    pub shared: Option<Spanned<bool>>,
    // markov: the transition matrix, and the arrival probability per state
    pub transition: Option<Spanned<Vec<Vec<f64>>>>,
    pub arrival: Option<Spanned<ListOrLists>>,
    // distance
    pub tx_power_dbm: Option<Spanned<f64>>,
    pub reference_loss_db: Option<Spanned<f64>>,
    pub reference_distance_m: Option<Spanned<f64>>,
    pub path_loss_exponent: Option<Spanned<f64>>,
    pub nakagami_m: Option<Spanned<f64>>,
    pub sensitivity_dbm: Option<Spanned<f64>>,
    pub nominal_gap: Option<Spanned<NumOrList>>,
    // ns3 (tx_power_dbm above too)
    pub propagation: Option<Spanned<String>>,
    pub fading: Option<Spanned<bool>>,
    pub data_rate_mbps: Option<Spanned<f64>>,
    pub beacon_bytes: Option<Spanned<i64>>,
    pub interferers: Option<Spanned<i64>>,
    pub antenna_height_m: Option<Spanned<f64>>,
    // trace: the loss trace replayed, and how the runs take it (a trace run each, or
    // segments of `steps + 1` beacons)
    pub file: Option<Spanned<String>>,
    pub segments: Option<Spanned<bool>>,
    // ns3 and trace: the chains of an earlier ensemble (its fit.toml), which every run is then
    // tested against instead of a fit on half the runs
    pub calibration: Option<Spanned<String>>,
    /// The `[channels]` table of another file (a fit's `fit.toml`), in place of this one.
    pub from_fit: Option<Spanned<String>>,
}

/// A file that holds a `[channels]` table (`platoon fit`'s and `platoon cosim`'s `fit.toml`),
/// read for `channels.from_fit`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawIncluded {
    pub channels: Option<Spanned<RawChannels>>,
}

/// One list for every link, or a list of lists with one per link.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum ListOrLists {
    One(Vec<f64>),
    Many(Vec<Vec<f64>>),
}

/// One name for every link, or a list with one per link.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum StrOrList {
    One(String),
    Many(Vec<String>),
}

/// One number for every link, or a list with one per link.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum NumOrList {
    One(f64),
    Many(Vec<f64>),
}
