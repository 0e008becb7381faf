//! The pool room: the runs of an ensemble handed to worker bridges and back in run order.
//!
//! - [`schedule`](fn@schedule) (`schedule.rs`) is the policy, with no transport: a queue of
//!   batches of runs ([`batches`]), one driver per worker as workers join, a batch whose
//!   worker dies put back in the queue and done again elsewhere (each run counted once), a run
//!   that fails on its own reported without losing the other runs of its batch, and a failure
//!   that ends the ensemble with the runs completed so far kept. It is unit-tested with a fake
//!   transport (`tests.rs`).
//! - [`InOrder`] (`ensemble.rs`): runs that finish in any order are recorded and returned in
//!   run order, so the files do not depend on the workers.
//! - [`run_ensemble`] (`ensemble.rs`): the same policy over Zenoh workers: spawned here
//!   (`workers` local bridges), or external ones that join the pool through a router.

mod ensemble;
mod schedule;

pub use ensemble::{run_ensemble, Ensemble, EnsembleOptions, InOrder};
pub use schedule::{
    batches, default_batch, schedule, Policy, Progress, Worker, Workers, LINGER, VEHICLES_PER_SUMO,
};

#[cfg(test)]
mod tests;
