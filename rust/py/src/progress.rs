//! Long calls: the work runs on a thread of its own, off the GIL, while the calling thread
//! shows its progress with tqdm when tqdm is installed (a notebook widget where ipywidgets is),
//! and shows nothing when it is not. The bar appears only for calls that last
//! longer than [`DELAY_S`], so quick calls in a loop print nothing.
//!
//! The work itself never touches Python: it reports how far it got through a [`Counter`],
//! and this thread takes the GIL only to move the bar, every [`POLL`] and once at the end. It
//! waits on the result, not on a clock, so a quick call returns as soon as its work is done.

use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// How often the bar is moved.
const POLL: Duration = Duration::from_millis(100);

/// A call shorter than this shows no bar (tqdm's `delay`) [s].
const DELAY_S: f64 = 0.5;

/// How far the work is, in its own units (runs, grid points, steps).
#[derive(Default)]
pub struct Counter(AtomicU64);

impl Counter {
    /// One more unit done.
    pub fn tick(&self) {
        self.0.fetch_add(1, Ordering::Relaxed);
    }

    /// `n` units done in all.
    pub fn set(&self, n: u64) {
        self.0.fetch_max(n, Ordering::Relaxed);
    }

    fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// Runs `work` without the GIL, with a bar of `total` `unit`s when `show` and tqdm is there.
/// The result is `work`'s, whatever happens to the bar.
pub fn run<T: Send>(
    py: Python<'_>,
    show: bool,
    total: u64,
    unit: &str,
    work: impl FnOnce(&Counter) -> T + Send,
) -> PyResult<T> {
    let bar = if show { bar(py, total, unit) } else { None };
    let counter = Counter::default();
    let out = std::thread::scope(|scope| {
        let (tx, mut rx) = std::sync::mpsc::channel();
        let counting = &counter;
        let worker = scope.spawn(move || {
            // The receiver lives until the result is in: the send cannot fail.
            let _ = tx.send(work(counting));
        });
        let mut shown = 0;
        loop {
            // Returns as soon as the work is done: a quick call does not wait for a poll.
            // (The receiver is moved off the GIL and back: it cannot be shared, only sent.)
            let got;
            (rx, got) = py.detach(move || {
                let got = rx.recv_timeout(POLL);
                (rx, got)
            });
            if let Some(b) = &bar {
                let now = counter.get().min(total);
                if now > shown {
                    // A bar that fails to draw is not the call's failure.
                    let _ = b.call_method1("update", (now - shown,));
                    shown = now;
                }
            }
            match got {
                Ok(v) => break v,
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => continue,
                // The work panicked before sending: pass the panic on.
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => match worker.join() {
                    Err(panic) => std::panic::resume_unwind(panic),
                    Ok(()) => unreachable!("the work ended without its result"),
                },
            }
        }
    });
    if let Some(b) = &bar {
        let _ = b.call_method0("close");
    }
    Ok(out)
}

/// A tqdm bar, or `None` without tqdm: `tqdm.auto`'s (a notebook widget) where ipywidgets is
/// installed, and the text bar otherwise (`tqdm.auto` would warn that it has no widgets).
fn bar<'py>(py: Python<'py>, total: u64, unit: &str) -> Option<Bound<'py, PyAny>> {
    let module = if py.import("ipywidgets").is_ok() {
        "tqdm.auto"
    } else {
        "tqdm"
    };
    let tqdm = py.import(module).ok()?;
    let kw = PyDict::new(py);
    kw.set_item("total", total).ok()?;
    kw.set_item("unit", unit).ok()?;
    kw.set_item("delay", DELAY_S).ok()?;
    kw.set_item("leave", false).ok()?;
    tqdm.getattr("tqdm").ok()?.call((), Some(&kw)).ok()
}
