//! The output room: files that are never half-written ([`files`]), the self-contained HTML
//! report of a `simulate` or `cosim` output folder, built from that folder's files alone
//! ([`html`]), and the sweep's figures and report ([`sweep`]).
//!
//! Both front ends use it: the `platoon` binary writes the reports after its runs and in
//! `platoon report DIR`, and the Python API's `platoon.report(out_dir)` rebuilds the same file.
//! Nothing here computes theory: every number drawn is read from the files (or the sweep's
//! points) the experiment layer produced.

pub mod design;
pub mod files;
pub mod html;
pub mod sweep;

pub use html::{write_channel_report, write_report};
