//! `platoon bench`: speed figures, each beside a baseline measured in the same run. The
//! benchmark's own room, outside the CLI's handlers: the CLI parses the arguments into
//! [`Options`] and calls [`run`].
//!
//! Analysis: the structured verdict, stationary covariance and Lemma 2 recursion against the
//! paper's dense Kronecker formulas ([`platoon_mss::dense`]) on the same platoons, and the
//! structured path alone at sizes where the dense matrices cannot even be stored. Timings
//! are wall-clock medians of repeated runs; the headline figures are ratios.

mod analysis;
mod conditional;
mod cosim;
mod design;
mod ensemble;
mod fit;
mod long;
mod lookahead;
mod monte_carlo;
mod ns3;
mod string;

use anyhow::Result;
use nalgebra::DMatrix;
use platoon_mss::dense::lemma1;
use platoon_mss::{analyze, predict, stationary, Platoon, Strategy, VehicleModel};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

/// The project folder (the bridge, `tools/`, `sumo_scenarios/` and the `.venv` are found
/// there), from where this crate was built.
pub fn project_root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The `platoon` binary whose verbs (`cosim`, `predict`) the bench times as processes: the
/// binary running the bench, since [`run`] is called by `platoon bench` only.
fn platoon_exe() -> Result<std::path::PathBuf> {
    let exe = std::env::current_exe().map_err(|e| anyhow::anyhow!("the platoon binary: {e}"))?;
    anyhow::ensure!(
        exe.file_stem().is_some_and(|s| s == "platoon"),
        "the bench times the verbs of the `platoon` binary, and runs inside it only (not {})",
        exe.display()
    );
    Ok(exe)
}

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

/// One figure: this project's seconds, and its baseline's measured in the same run.
#[derive(Debug, Serialize, serde::Deserialize)]
struct Row {
    what: String,
    n: usize,
    structured_s: f64,
    dense_s: Option<f64>,
    /// Baseline seconds over ours: the figure that holds across machines.
    speedup: Option<f64>,
    /// Whether the row has a baseline and it ran (a baseline that fails fails the bench, so a
    /// row with a baseline always has it); `false`: a figure of this project alone.
    #[serde(default)]
    baseline_ran: bool,
}

impl Row {
    /// Ours against a baseline that ran.
    fn vs(what: impl Into<String>, n: usize, ours: f64, baseline: f64) -> Self {
        Self {
            what: what.into(),
            n,
            structured_s: ours,
            dense_s: Some(baseline),
            speedup: Some(baseline / ours),
            baseline_ran: true,
        }
    }

    /// A figure without a baseline (sizes where no baseline can run).
    fn alone(what: impl Into<String>, n: usize, ours: f64) -> Self {
        Self {
            what: what.into(),
            n,
            structured_s: ours,
            dense_s: None,
            speedup: None,
            baseline_ran: false,
        }
    }
}

/// A `bench.json` read back (`--compare`).
#[derive(Debug, serde::Deserialize)]
struct BenchJson {
    rows: Vec<Row>,
}

/// Runs a baseline (or one of this project's own processes timed as a figure) to its end:
/// its output, or an error that names it, with its exit status and what it printed. A
/// baseline that fails never becomes a figure.
fn run_checked(name: &str, cmd: &mut std::process::Command) -> Result<std::process::Output> {
    let o = cmd
        .output()
        .map_err(|e| anyhow::anyhow!("baseline {name}: could not start {cmd:?}: {e}"))?;
    if !o.status.success() {
        anyhow::bail!(
            "baseline {name} failed ({}): {}",
            o.status,
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    Ok(o)
}

/// The JSON object a baseline prints on the last line of its standard output.
fn baseline_json(name: &str, cmd: &mut std::process::Command) -> Result<serde_json::Value> {
    let o = run_checked(name, cmd)?;
    let text = String::from_utf8_lossy(&o.stdout);
    let line = text
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("");
    serde_json::from_str(line).map_err(|e| {
        anyhow::anyhow!("baseline {name} printed no JSON figure ({e}); its output: {text:?}")
    })
}

/// The finite number `key` (a path of object keys) of a baseline's JSON, or an error naming
/// the baseline.
fn figure(v: &serde_json::Value, path: &[&str], name: &str) -> Result<f64> {
    let mut at = v;
    for key in path {
        at = &at[*key];
    }
    at.as_f64()
        .filter(|x| x.is_finite())
        .ok_or_else(|| anyhow::anyhow!("baseline {name} printed no figure {}", path.join(".")))
}

fn ramp(steps: usize, slope: f64) -> Vec<f64> {
    (0..=steps).map(|k| slope * k as f64).collect()
}

/// The Python of the project's virtual environment, where the baselines run; an error, not
/// a skipped figure, without it.
fn venv_python() -> Result<std::path::PathBuf> {
    let root = crate::project_root();
    let py = root.join(".venv/bin/python");
    run_checked(
        "python (the project's .venv, with numpy and the bridge: bash tools/setup-venv.sh)",
        std::process::Command::new(&py).args(["-c", "import numpy, platoon_bridge"]),
    )?;
    Ok(py)
}

/// What `platoon bench` measures.
pub struct Options {
    pub dense_max: usize,
    pub numpy_max: usize,
    pub quick: bool,
    pub only: Vec<String>,
    pub scenario: Option<std::path::PathBuf>,
    pub compare: Option<std::path::PathBuf>,
}

pub fn run(out: &Path, o: &Options) -> Result<()> {
    // Read the reference first: a bad file is bad input, before minutes of measuring.
    let reference = o.compare.as_deref().map(read_reference).transpose()?;
    let mut rows = Vec::new();
    let reps = if o.quick { 1 } else { 3 };
    let part = |p: &str| o.only.is_empty() || o.only.iter().any(|x| x == p);
    if part("monte-carlo") {
        monte_carlo::monte_carlo(&mut rows, reps, o.scenario.as_deref())?;
    }
    if part("cosim") {
        cosim::cosim_four_ways(&mut rows, &[11, 100, 1000])?;
    }
    if part("ensemble") {
        ensemble::ensemble(&mut rows, if o.quick { 30 } else { 300 }, reps)?;
    }
    if part("fit") {
        fit::fit(&mut rows, reps)?;
    }
    if part("ns3") {
        ns3::ns3(&mut rows, if o.quick { 20 } else { 60 }, reps)?;
    }
    if part("analysis") {
        analysis::analysis(&mut rows, reps, o.dense_max, o.numpy_max)?;
    }
    if part("markov") {
        analysis::markov(&mut rows, reps);
    }
    if part("conditional") {
        conditional::conditional(&mut rows, if o.quick { 30 } else { 300 })?;
    }
    if part("string") {
        string::string(&mut rows, reps)?;
    }
    if part("design") {
        design::design(&mut rows)?;
    }
    if part("lookahead") {
        lookahead::lookahead(&mut rows, out, o.quick)?;
    }
    if part("long") {
        long::long(&mut rows, out, if o.quick { 100_000 } else { 10_000_000 })?;
    }
    print_and_write(out, &rows)?;
    match reference {
        Some(r) => compare(&rows, &r),
        None => Ok(()),
    }
}

/// The largest fall of a ratio against the reference that `--compare` lets pass.
pub const ALLOWED_FALL: f64 = 0.25;

fn read_reference(path: &Path) -> Result<BenchJson> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        platoon_experiment::InputError(format!("--compare {}: {e}", path.display()))
    })?;
    serde_json::from_str(&text).map_err(|e| {
        platoon_experiment::InputError(format!(
            "--compare {}: not a bench.json: {e}",
            path.display()
        ))
        .into()
    })
}

/// `--compare`: every ratio of this run against the reference's row of the same name and N.
/// Ratios, not seconds: both sides of a ratio are measured in the same run, so it holds across
/// machines much better than a time does.
fn compare(rows: &[Row], reference: &BenchJson) -> Result<()> {
    let (mut fell, mut compared) = (Vec::new(), 0);
    for r in rows {
        let Some(now) = r.speedup else { continue };
        let Some(then) = reference
            .rows
            .iter()
            .find(|x| x.what == r.what && x.n == r.n)
            .and_then(|x| x.speedup)
        else {
            continue;
        };
        compared += 1;
        if now < (1.0 - ALLOWED_FALL) * then {
            fell.push(format!(
                "  {} (N = {}): {now:.2}x, against {then:.2}x in the reference ({:+.0}%)",
                r.what,
                r.n,
                100.0 * (now / then - 1.0)
            ));
        }
    }
    if fell.is_empty() {
        println!(
            "--compare: {compared} ratios against the reference, none fell by more than {:.0}%",
            100.0 * ALLOWED_FALL
        );
        return Ok(());
    }
    println!(
        "--compare: {} of {compared} ratios fell by more than {:.0}% against the reference:",
        fell.len(),
        100.0 * ALLOWED_FALL
    );
    for line in &fell {
        println!("{line}");
    }
    anyhow::bail!(
        "{} ratios fell by more than {:.0}% against the reference",
        fell.len(),
        100.0 * ALLOWED_FALL
    )
}

fn print_and_write(out: &Path, rows: &[Row]) -> Result<()> {
    println!(
        "{:<56} {:>6} {:>14} {:>12} {:>10}",
        "what", "N", "structured [s]", "dense [s]", "speed-up"
    );
    for r in rows {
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
    platoon_report::files::ensure_dir(out)?;
    #[derive(Serialize)]
    struct Out<'a> {
        machine: String,
        /// When it ran (seconds since 1970) and how, to date the figures quoted from it.
        unix_time: u64,
        command: String,
        rows: &'a [Row],
    }
    let json = Out {
        machine: format!(
            "{} cores",
            std::thread::available_parallelism().map_or(1, |n| n.get())
        ),
        unix_time: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
        command: std::env::args().skip(1).collect::<Vec<_>>().join(" "),
        rows,
    };
    platoon_report::files::write_atomic(out, "bench.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &json).map_err(std::io::Error::other)
    })?;
    eprintln!("wrote {}", out.join("bench.json").display());
    Ok(())
}
