//! The bridge's own channel in the wire contract: the ns-3 parameters a scene carries
//! ([`Ns3Channel`]) and the link outcomes a version-3 [`crate::State`] carries back
//! ([`LinkOutcomes`]).

use serde::{Deserialize, Serialize};

/// Per member of a [`State`], its link from the predecessor in this step, as the bridge's
/// channel (ns-3) had it. Index 0 is the leader's, which has no link: received 1, NaN values.
/// On SUMO's CC model `received` is the member's mask of its links (bit `b`, its `b`-th
/// sender's beacon), and the power and distance are those of its first link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkOutcomes {
    /// 1: the predecessor's beacon of this step was received; 0: lost.
    pub received: Vec<u8>,
    /// The beacon's received power [dBm]; NaN when lost.
    #[serde(with = "nan_as_null")]
    pub rssi_dbm: Vec<f64>,
    /// Antenna to antenna [m], as the channel placed them.
    #[serde(with = "nan_as_null")]
    pub distance_m: Vec<f64>,
}

/// JSON has no NaN: it is written `null` and read back as NaN.
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter().map(|x| x.is_finite().then_some(*x)))
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        let v: Vec<Option<f64>> = Vec::deserialize(d)?;
        Ok(v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
    }
}

/// `[channels] model = "ns3"`: ns-3 802.11p in the bridge (`bridge/platoon_bridge/ns3channel.py`),
/// every member a node at its SUMO position, one broadcast beacon each per step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ns3Channel {
    /// `3gpp-v2v-highway`, `3gpp-v2v-urban` (3GPP TR 37.885, spatially correlated shadowing,
    /// line of sight), `nakagami` (three-log-distance path loss with Nakagami fading) or
    /// `log-distance`.
    pub propagation: String,
    /// Nakagami fast fading on top of the 3GPP models' shadowing.
    pub fading: bool,
    pub tx_power_dbm: f64,
    /// An 802.11p OFDM rate on 10 MHz [Mb/s]: 3, 4.5, 6, 9, 12, 18, 24 or 27.
    pub data_rate_mbps: f64,
    pub beacon_bytes: u32,
    /// How many of the nearest other SUMO vehicles also beacon (load and collisions).
    pub interferers: u32,
    pub antenna_height_m: f64,
    /// ns-3's seed; each run has its own random streams within it.
    pub seed: u64,
}

/// The propagation models of [`Ns3Channel::propagation`].
pub const NS3_PROPAGATION: [&str; 4] = [
    "3gpp-v2v-highway",
    "3gpp-v2v-urban",
    "nakagami",
    "log-distance",
];
/// 802.11p's OFDM rates on a 10 MHz channel [Mb/s].
pub const NS3_RATES: [f64; 8] = [3.0, 4.5, 6.0, 9.0, 12.0, 18.0, 24.0, 27.0];
