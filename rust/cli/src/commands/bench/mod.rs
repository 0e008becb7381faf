//! `platoon bench`: speed figures, each beside a baseline measured in the same run.
//!
//! Analysis: the structured verdict, stationary covariance and Lemma 2 recursion against the
//! paper's dense Kronecker formulas ([`platoon_mss::dense`]) on the same platoons, and the
//! structured path alone at sizes where the dense matrices cannot even be stored. Timings
//! are wall-clock medians of repeated runs; the headline figures are ratios.

mod analysis;
mod cosim;
mod ensemble;
mod monte_carlo;

use anyhow::Result;
use nalgebra::DMatrix;
use platoon_mss::dense::lemma1;
use platoon_mss::{analyze, predict, stationary, Platoon, Strategy, VehicleModel};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

/// Deterministic parameters for synthetic platoons (SplitMix64).
struct Mix(u64);

impl Mix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// A heterogeneous platoon of the paper's section 5.3 family, with every vehicle perturbed,
/// and common-shock correlated channels.
pub fn synthetic_platoon(n: usize, strategy: Strategy, seed: u64) -> Platoon {
    let mut rng = Mix(seed);
    let h = 4.0;
    let mut vehicles = Vec::with_capacity(n);
    let mut p = Vec::with_capacity(n);
    for _ in 0..n {
        let (g, k) = (rng.range(0.95, 1.05), rng.range(1.25, 1.4));
        let (c, lambda) = (rng.range(-0.89, -0.86), rng.range(0.76, 0.82));
        let blocks =
            platoon_mss::vehicle::paper_family(g, k, c, lambda, h, strategy).expect("valid family");
        vehicles.push(VehicleModel::from_blocks(&blocks));
        p.push(rng.range(0.9, 0.97));
    }
    let shock = 0.98;
    let cov = DMatrix::from_fn(n, n, |i, j| {
        if i == j {
            p[i] * (1.0 - p[i])
        } else {
            p[i] * p[j] * (1.0 / shock - 1.0)
        }
    });
    Platoon::new(vehicles, p, cov).unwrap()
}

/// The vehicles of [`synthetic_platoon`] over bursty links: Gilbert–Elliott chains with
/// per-link parameters (marginal arrival 0.9 to 0.97, mean bursts of 2 to 5 steps), one per
/// link or one shared (then with per-link loss in the bad state).
pub fn synthetic_markov(n: usize, shared: bool, seed: u64) -> Platoon {
    use platoon_channel::{MarkovChain, MarkovLinks};
    let base = synthetic_platoon(n, Strategy::HoldErrorAndControl, seed);
    let mut rng = Mix(seed ^ 0x5EED);
    let mut chains = Vec::new();
    let mut arrival = Vec::new();
    let chain = |rng: &mut Mix| {
        let p_bg = rng.range(0.2, 0.5);
        let p_gb = p_bg * rng.range(0.05, 0.15);
        MarkovChain::gilbert_elliott(p_gb, p_bg).expect("valid chain")
    };
    if shared {
        chains.push(chain(&mut rng));
    }
    for _ in 0..n {
        if !shared {
            chains.push(chain(&mut rng));
        }
        arrival.push(vec![1.0, rng.range(0.4, 0.7)]);
    }
    let links = MarkovLinks {
        chains,
        shared,
        arrival,
    };
    Platoon::markov(base.vehicles().to_vec(), links).expect("valid platoon")
}

/// Median wall-clock seconds of `reps` runs.
fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    let mut t: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let start = Instant::now();
            std::hint::black_box(f());
            start.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

#[derive(Debug, Serialize)]
struct Row {
    what: String,
    n: usize,
    structured_s: f64,
    dense_s: Option<f64>,
    speedup: Option<f64>,
}

#[derive(Debug, Serialize)]
struct BenchJson {
    machine: String,
    rows: Vec<Row>,
}

fn ramp(steps: usize, slope: f64) -> Vec<f64> {
    (0..=steps).map(|k| slope * k as f64).collect()
}

/// The Python of the project's virtual environment, where numpy baselines run.
fn venv_python() -> Option<std::path::PathBuf> {
    let root = crate::output::project_root();
    let py = root.join(".venv/bin/python");
    let ok = std::process::Command::new(&py)
        .args(["-c", "import numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    ok.then_some(py)
}

pub fn run(
    out: &Path,
    dense_max: usize,
    numpy_max: usize,
    quick: bool,
    only: &[String],
) -> Result<()> {
    let mut rows = Vec::new();
    let reps = if quick { 1 } else { 3 };
    let part = |p: &str| only.is_empty() || only.iter().any(|o| o == p);
    if part("monte-carlo") {
        monte_carlo::monte_carlo(&mut rows, reps)?;
    }
    if part("cosim") {
        cosim::cosim_four_ways(&mut rows, &[11, 100, 1000])?;
    }
    if part("ensemble") {
        ensemble::ensemble(&mut rows, if quick { 30 } else { 300 })?;
    }
    if part("analysis") {
        analysis::analysis(&mut rows, reps, dense_max, numpy_max);
    }
    if part("markov") {
        analysis::markov(&mut rows, reps);
    }
    print_and_write(out, rows)
}

fn print_and_write(out: &Path, rows: Vec<Row>) -> Result<()> {
    println!(
        "{:<56} {:>6} {:>14} {:>12} {:>10}",
        "what", "N", "structured [s]", "dense [s]", "speed-up"
    );
    for r in &rows {
        println!(
            "{:<56} {:>6} {:>14.6} {:>12} {:>10}",
            r.what,
            r.n,
            r.structured_s,
            r.dense_s.map_or("-".into(), |d| format!("{d:.4}")),
            r.speedup.map_or("-".into(), |x| if x < 10.0 {
                format!("{x:.1}x")
            } else {
                format!("{x:.0}x")
            }),
        );
    }
    crate::output::ensure_dir(out)?;
    let json = BenchJson {
        machine: format!(
            "{} cores",
            std::thread::available_parallelism().map_or(1, |n| n.get())
        ),
        rows,
    };
    crate::output::write_atomic(out, "bench.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &json).map_err(std::io::Error::other)
    })?;
    eprintln!("wrote {}", out.join("bench.json").display());
    Ok(())
}
