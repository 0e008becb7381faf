//! Mean-square stability of heterogeneous predecessor-following platoons over lossy,
//! possibly spatially correlated Bernoulli channels, after Gordon, Vargas and Peters,
//! *Mean square stability conditions for platoons with lossy inter-vehicle communication
//! channels*.
//!
//! Pure computation: no I/O, no async. The pieces, in the paper's order:
//!
//! * [`vehicle`]: the per-vehicle loop `F_i` (Lemma 1) from plant, controller, headway and a
//!   compensation strategy, or given directly (Assumption 3).
//! * [`platoon`]: the cascade with `p_i` and `P_Θ`.
//! * [`conditions`]: Theorem 1 / Theorem 2 / Corollary 2 in structured form.
//! * [`stationary`]: Corollary 1, block by block.
//! * [`moments`]: the Lemma 2 recursions.
//! * [`dense`]: the same results from the dense Kronecker formulas, for checking.
//! * [`lookahead`]: beyond the paper, look-ahead topologies (a vehicle hears several ahead of
//!   it, each link lossy on its own): the model, its per-vehicle conditions and a dense
//!   reference (docs/lookahead.md).
//! * [`markov`]: beyond the paper, bursty links driven by Markov chains: the platoon as a
//!   Markov jump linear system, with the same results, exactly.

pub mod blocks;
pub mod conditions;
pub mod dense;
pub mod lookahead;
pub mod markov;
pub mod moments;
pub mod platoon;
pub mod spectral;
pub mod stationary;
pub mod string;
pub mod vehicle;
pub mod zeros;

pub use conditions::{
    analyze, fourth_moment_radii, Analysis, Decision, VehicleConditions, VehicleVerdict,
};
pub use markov::MarkovError;
pub use moments::{
    check_predictable, cost_each, memory_bytes, predict, predict_each, predictable_vehicles,
    step_work, Moments, Point,
};
pub use platoon::{Platoon, PlatoonError};
pub use stationary::{
    stationary, stationary_within, LimitReason, Stationary, StationaryBudget, VarianceLimit,
};
pub use string::{string_stability, StringStability, VehicleString};
pub use vehicle::{ModelError, RuntimeState, Strategy, VehicleBlocks, VehicleModel};
pub use zeros::ZeroCount;
