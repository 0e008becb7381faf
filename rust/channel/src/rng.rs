//! Counter-based random numbers: every draw is a pure function of
//! `(seed, run, step, link, stream)`, so the same scenario and seed give the same channel
//! outcomes bit for bit whatever the batching, the thread count or the process (`simulate`
//! and the co-simulation draw identically).
//!
//! The mixer is the SplitMix64 finaliser (Steele, Lea, Flood 2014), applied twice: once to the
//! `(seed, step, link, stream)` key, once more with the run. It passes BigCrush as a
//! generator; the sampler tests check the statistics the theory needs.

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

#[inline]
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(GOLDEN);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Which use a draw serves, so that draws for different purposes never coincide.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// The per-link Bernoulli draw.
    Link = 1,
    /// The common shock shared by all links of a run at a step.
    Shock = 2,
    /// Gilbert–Elliott state transitions.
    Transition = 3,
    /// Gilbert–Elliott initial states.
    Initial = 4,
}

/// The part of a draw shared by every run: `(seed, step, link, stream)`.
#[inline]
pub fn key(seed: u64, step: u64, link: u64, stream: Stream) -> u64 {
    mix(seed
        ^ mix(step.wrapping_mul(0xD1B5_4A32_D192_ED03)
            ^ link.wrapping_mul(0xABC9_8388_FB8F_AC03)
            ^ (stream as u64).wrapping_mul(0x8CB9_2BA7_2F3D_8DD7)))
}

/// A uniform number in `[0, 1)` with 53 random bits, for one run.
#[inline]
pub fn uniform(key: u64, run: u64) -> f64 {
    bits53(key, run) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// The 53 random bits of a draw, as an integer `m` with `uniform = m 2^-53`.
#[inline]
pub fn bits53(key: u64, run: u64) -> u64 {
    mix(key ^ run.wrapping_mul(RUN_MULTIPLIER)) >> 11
}

/// The odd constant that spreads the run index before mixing.
pub const RUN_MULTIPLIER: u64 = 0x9FB2_1C65_1E98_DF25;

/// `uniform(key, run) < p` without the division: `m 2^-53 < p` iff `m < p 2^53`, exactly,
/// since scaling by a power of two is exact. `threshold(p)` is `p 2^53`.
#[inline]
pub fn threshold(p: f64) -> f64 {
    p * (1u64 << 53) as f64
}
