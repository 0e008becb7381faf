//! `platoon report DIR`: rebuilds `report.html` from the files of a `simulate` output
//! folder ([`platoon_report::html`]); a co-simulation folder can be rebuilt from its recording alone
//! ([`crate::experiments::rebuild_cosim`]).

use anyhow::Result;
use std::path::Path;

pub fn run(dir: &Path, from_recording: bool, alpha: f64) -> Result<()> {
    let only_recording = !dir.join("stats.csv").exists() && dir.join("cosim.mcap").exists();
    if from_recording || only_recording {
        crate::experiments::rebuild_cosim(dir, alpha)
    } else {
        platoon_report::write_report(dir)
    }
}
