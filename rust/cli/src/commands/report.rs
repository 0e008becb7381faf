//! `platoon report DIR`: rebuilds `report.html` from the files of a `simulate` output
//! folder ([`crate::html`]); a co-simulation folder can be rebuilt from its recording alone
//! ([`super::cosim::rebuild`]).

use anyhow::Result;
use std::path::Path;

pub fn run(dir: &Path) -> Result<()> {
    crate::html::write_report(dir)
}
