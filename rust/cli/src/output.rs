//! Printing, and where the project is. The files themselves are written by
//! [`platoon_report::files`], never half-written.

use anyhow::Result;
pub use platoon_report::files::{ensure_dir, write_atomic};
use std::io::Write;

/// Prints to standard output; a closed pipe (`platoon analyze ... | head`) is not an error.
pub fn print(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}

/// The project folder this binary was built from (the bridge, `tools/` and the `.venv` are
/// found there). The one place that derives it.
pub fn project_root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}
