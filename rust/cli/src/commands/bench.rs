//! `platoon bench`: speed figures, each beside a baseline measured in the same run.
//!
//! Analysis: the structured verdict, stationary covariance and Lemma 2 recursion against the
//! paper's dense Kronecker formulas ([`platoon_mss::dense`]) on the same platoons, and the
//! structured path alone at sizes where the dense matrices cannot even be stored. Timings
//! are wall-clock medians of repeated runs; the headline figures are ratios.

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

/// Monte Carlo: the simulation engine, and the whole `platoon simulate` process (analysis,
/// prediction, statistics, report), each against the numpy script vectorised over runs
/// (`tools/numpy_mc_baseline.py`) on the same work: 10,000 runs x 10 vehicles x 401 steps.
fn monte_carlo(rows: &mut Vec<Row>, reps: usize) -> Result<()> {
    let root = crate::output::project_root();
    let file = root.join("sumo_scenarios/paper/homogeneous-p090.toml");
    let text = std::fs::read_to_string(&file)?.replace("steps = 200", "steps = 400");
    let tmp = std::env::temp_dir().join(format!("platoon-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let scenario_file = tmp.join("homogeneous-p090-400.toml");
    std::fs::write(&scenario_file, &text)?;
    let s = platoon_scenario::Scenario::parse(&text, &scenario_file)?;
    let runs = 10_000;
    let work = (runs * (s.steps + 1) * s.vehicles.len()) as f64;
    let engine = time(reps, || platoon_sim::simulate(&s, runs, 0, &|_| {}));
    let whole = time(reps, || {
        std::process::Command::new(std::env::current_exe().expect("own path"))
            .args([
                "simulate",
                scenario_file.to_str().unwrap(),
                "--runs",
                "10000",
                "--out",
                tmp.join("sim").to_str().unwrap(),
            ])
            .output()
            .expect("platoon simulate runs")
    });
    // The numpy script in both of its styles (tools/numpy_mc_baseline.py): tuned, with
    // in-place operations, and plain, the equations as they read.
    for style in ["tuned", "plain"] {
        let (mut np_engine, mut np_whole) = (None, None);
        if let Some(py) = venv_python() {
            let script = root.join("tools/numpy_mc_baseline.py");
            let mut inner = Vec::new();
            let w = time(reps, || {
                let o = std::process::Command::new(&py)
                    .args([
                        script.to_str().unwrap(),
                        scenario_file.to_str().unwrap(),
                        "--runs",
                        "10000",
                        "--style",
                        style,
                    ])
                    .output()
                    .expect("numpy baseline runs");
                if let Ok(v) = serde_json::from_slice::<serde_json::Value>(&o.stdout) {
                    inner.push(v["seconds"].as_f64().unwrap_or(f64::NAN));
                }
            });
            inner.sort_by(f64::total_cmp);
            np_engine = inner.get(inner.len() / 2).copied();
            np_whole = Some(w);
        }
        println!(
            "Monte Carlo, homogeneous 10 vehicles, 10,000 runs x 401 steps: engine {:.1} M vehicle-steps/s, numpy ({style}) {} M vehicle-steps/s",
            work / engine / 1e6,
            np_engine.map_or("-".to_string(), |t| format!("{:.1}", work / t / 1e6))
        );
        rows.push(Row {
            what: format!("Monte Carlo engine vs numpy loop, {style} (s)"),
            n: 10,
            structured_s: engine,
            dense_s: np_engine,
            speedup: np_engine.map(|t| t / engine),
        });
        rows.push(Row {
            what: format!("whole simulate process vs numpy script, {style} (s)"),
            n: 10,
            structured_s: whole,
            dense_s: np_whole,
            speedup: np_whole.map(|t| t / whole),
        });
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(())
}

/// The co-simulation run four ways on the same scene and control law (the straight road, the
/// paper's homogeneous platoon, `leader + N-1` followers): this project (`platoon cosim`, one
/// worker bridge over Zenoh; per step the bridge's round trip plus its SUMO step), and the
/// Python loops of `tools/cosim_baselines.py`: TraCI with one call per command and per read,
/// TraCI with subscriptions, and in-process libsumo with the control law in Python. Also the
/// round trip on Zenoh's low-latency transport against its default one, at 11 vehicles.
/// Skipped without the bridge's `.venv`.
fn cosim_four_ways(rows: &mut Vec<Row>, sizes: &[usize]) -> Result<()> {
    let root = crate::output::project_root();
    let Some(py) = venv_python() else {
        eprintln!("co-simulation: skipped (no .venv with the bridge)");
        return Ok(());
    };
    let tmp = std::env::temp_dir().join(format!("platoon-bench-cosim-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let base = std::fs::read_to_string(root.join("sumo_scenarios/straight/straight.toml"))?;
    let net = root
        .join("sumo_scenarios/straight/straight.net.xml")
        .canonicalize()?;
    let exe = std::env::current_exe()?;
    let timing = |scene: &Path, name: &str, extra: &[&str]| -> Option<serde_json::Value> {
        let dir = tmp.join(name);
        let o = std::process::Command::new(&exe)
            .args([
                "cosim",
                scene.to_str()?,
                "--runs",
                "3",
                "--workers",
                "1",
                "--out",
            ])
            .arg(&dir)
            .args(extra)
            .output()
            .ok()?;
        if !o.status.success() {
            eprintln!(
                "co-simulation ({name}): {}",
                String::from_utf8_lossy(&o.stderr).trim()
            );
            return None;
        }
        serde_json::from_str(&std::fs::read_to_string(dir.join("timing.json")).ok()?).ok()
    };
    let baseline = |scene: &Path, lp: &str, steps: usize| -> Option<serde_json::Value> {
        let o = std::process::Command::new(&py)
            .arg(root.join("tools/cosim_baselines.py"))
            .args([scene.to_str()?, "--loop", lp, "--steps", &steps.to_string()])
            .output()
            .ok()?;
        if !o.status.success() {
            eprintln!(
                "baseline {lp}: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            );
            return None;
        }
        let text = String::from_utf8_lossy(&o.stdout);
        serde_json::from_str(text.lines().last()?).ok()
    };
    println!(
        "{:<10} {:>22} {:>22} {:>22} {:>22} {:>9} {:>9}",
        "vehicles",
        "this project [µs]",
        "TraCI [µs]",
        "TraCI subscr. [µs]",
        "libsumo loop [µs]",
        "vs TraCI",
        "/libsumo"
    );
    for &n in sizes {
        let steps = if n <= 11 {
            200
        } else if n <= 100 {
            100
        } else {
            40
        };
        let text = base
            .replace("count = 10", &format!("count = {}", n - 1))
            .replace(
                "depart_pos = 200.0",
                &format!("depart_pos = {}.0", 7 * n + 100),
            )
            .replace("steps = 200", &format!("steps = {steps}"))
            .replace(
                "net = \"straight.net.xml\"",
                &format!("net = {:?}", net.display().to_string()),
            );
        let scene = tmp.join(format!("straight-{n}.toml"));
        std::fs::write(&scene, text)?;
        let ours = timing(&scene, &format!("ours-{n}"), &[]);
        let traci_steps = if n >= 1000 { 15 } else { steps };
        let loops: Vec<Option<serde_json::Value>> = ["traci", "traci-subscribe", "libsumo"]
            .iter()
            .map(|lp| {
                baseline(
                    &scene,
                    lp,
                    if lp.starts_with("traci") {
                        traci_steps
                    } else {
                        steps
                    },
                )
            })
            .collect();
        let med =
            |v: &Option<serde_json::Value>, key: &str| v.as_ref().and_then(|v| v[key].as_f64());
        let ours_med = ours.as_ref().and_then(|t| t["step_us"]["median"].as_f64());
        let ours_p99 = ours.as_ref().and_then(|t| t["step_us"]["p99"].as_f64());
        let cell = |m: Option<f64>, p: Option<f64>| match (m, p) {
            (Some(m), Some(p)) => format!("{m:.0} (p99 {p:.0})"),
            _ => "-".into(),
        };
        let ratio = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a / b);
        println!(
            "{:<10} {:>22} {:>22} {:>22} {:>22} {:>9} {:>9}",
            n,
            cell(ours_med, ours_p99),
            cell(med(&loops[0], "median_us"), med(&loops[0], "p99_us")),
            cell(med(&loops[1], "median_us"), med(&loops[1], "p99_us")),
            cell(med(&loops[2], "median_us"), med(&loops[2], "p99_us")),
            ratio(med(&loops[0], "median_us"), ours_med).map_or("-".into(), |r| format!("{r:.1}x")),
            ratio(ours_med, med(&loops[2], "median_us")).map_or("-".into(), |r| format!("{r:.1}x")),
        );
        if let Some(m) = ours_med {
            for (lp, what) in [
                (0, "TraCI loop"),
                (1, "TraCI subscriptions"),
                (2, "in-process libsumo loop"),
            ] {
                let b = med(&loops[lp], "median_us");
                rows.push(Row {
                    what: format!("cosim step, this project vs {what} (s)"),
                    n,
                    structured_s: m * 1e-6,
                    dense_s: b.map(|b| b * 1e-6),
                    speedup: b.map(|b| b / m),
                });
            }
        }
        if let Some(t) = &ours {
            println!(
                "           this project: round trip {:.0} µs + SUMO step {:.0} µs (medians), {:.0} vehicle-steps/s; libsumo loop {} vehicle-steps/s",
                t["round_trip_us"]["median"].as_f64().unwrap_or(f64::NAN),
                t["sumo_step_us"]["median"].as_f64().unwrap_or(f64::NAN),
                t["vehicle_steps_per_second"].as_f64().unwrap_or(f64::NAN),
                med(&loops[2], "vehicle_steps_per_second").map_or("-".into(), |v| format!("{v:.0}"))
            );
        }
        if n == 11 {
            let plain = tmp.join("default-transport.json5");
            std::fs::write(
                &plain,
                r#"{ mode: "peer", scouting: { multicast: { enabled: false } }, listen: { endpoints: ["tcp/127.0.0.1:0"] } }"#,
            )?;
            let fast = ours
                .as_ref()
                .and_then(|t| t["round_trip_us"]["median"].as_f64());
            let slow = timing(
                &scene,
                "default-transport",
                &["--zenoh-config", plain.to_str().unwrap()],
            )
            .and_then(|t| t["round_trip_us"]["median"].as_f64());
            if let Some(f) = fast {
                println!(
                    "           round trip without the SUMO step: {f:.0} µs on the low-latency transport, {} on Zenoh's default",
                    slow.map_or("-".into(), |s| format!("{s:.0} µs"))
                );
                rows.push(Row {
                    what: "cosim round trip/step, low-latency vs default (s)".into(),
                    n,
                    structured_s: f * 1e-6,
                    dense_s: slow.map(|s| s * 1e-6),
                    speedup: slow.map(|s| s / f),
                });
            }
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(())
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
        monte_carlo(&mut rows, reps)?;
    }
    if part("cosim") {
        cosim_four_ways(&mut rows, &[11, 100, 1000])?;
    }
    if part("analysis") {
        analysis(&mut rows, reps, dense_max, numpy_max);
    }
    if part("markov") {
        markov(&mut rows, reps);
    }
    print_and_write(out, rows)
}

/// Structured against dense on the same platoons, and the structured path alone on long ones.
/// The numpy dense verdict (`tools/numpy_dense_mss.py`) on the matrices of Lemma 1 of `pl`:
/// its seconds and radii, or `None` without numpy.
fn numpy_dense(pl: &Platoon) -> Option<(f64, f64, f64)> {
    let py = venv_python()?;
    let l = lemma1(pl);
    let m = |x: &DMatrix<f64>| {
        serde_json::json!({"rows": x.nrows(), "cols": x.ncols(),
            "data": (0..x.nrows()).flat_map(|r| (0..x.ncols()).map(move |c| x[(r, c)])).collect::<Vec<_>>()})
    };
    let doc = serde_json::json!({"a": m(&l.a), "cal_b": m(&l.cal_b), "c_v": m(&l.c_v),
        "p_theta_v": l.p_theta_v.as_slice()});
    let file =
        std::env::temp_dir().join(format!("platoon-bench-lemma1-{}.json", std::process::id()));
    std::fs::write(&file, doc.to_string()).ok()?;
    let root = crate::output::project_root();
    let o = std::process::Command::new(py)
        .arg(root.join("tools/numpy_dense_mss.py"))
        .arg(&file)
        .output()
        .ok()?;
    let _ = std::fs::remove_file(&file);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).ok()?;
    Some((
        v["seconds"].as_f64()?,
        v["rho_mean"].as_f64()?,
        v["rho_variance"].as_f64()?,
    ))
}

fn analysis(rows: &mut Vec<Row>, reps: usize, dense_max: usize, numpy_max: usize) {
    // The numpy dense verdict, what a researcher would write, against the structured one.
    for n in 2..=numpy_max {
        let pl = synthetic_platoon(n, Strategy::HoldErrorAndControl, n as u64);
        let an = analyze(&pl);
        let s = time(reps, || analyze(&pl));
        let Some((d, rm, rv)) = numpy_dense(&pl) else {
            eprintln!("numpy dense verdict: skipped (no numpy in .venv)");
            break;
        };
        // The same numbers, or the comparison means nothing (repeated eigenvalues aside:
        // the synthetic vehicles all differ).
        let (sm, sv) = (
            an.rho_mean.unwrap_or(f64::NAN),
            an.rho_variance.unwrap_or(f64::NAN),
        );
        if (rm - sm).abs() > 1e-6 || (rv - sv).abs() > 1e-6 {
            eprintln!("warning: numpy dense radii {rm:.9} / {rv:.9} differ from the structured {sm:.9} / {sv:.9} at N = {n}");
        }
        println!(
            "MSS verdict N = {n} ({} states): structured {:.3} ms, numpy dense {:.3} s",
            pl.vehicle(0).n_x() * n,
            s * 1e3,
            d
        );
        rows.push(Row {
            what: "MSS verdict (Theorem 1) vs numpy dense eigvals".into(),
            n,
            structured_s: s,
            dense_s: Some(d),
            speedup: Some(d / s),
        });
    }
    // Structured vs dense on the same platoons.
    for n in 2..=dense_max {
        let pl = synthetic_platoon(n, Strategy::HoldErrorAndControl, n as u64);
        let s = time(reps, || analyze(&pl));
        let d = time(1, || lemma1(&pl).radii());
        rows.push(Row {
            what: "MSS verdict (Theorem 1), common-shock".into(),
            n,
            structured_s: s,
            dense_s: Some(d),
            speedup: Some(d / s),
        });
    }
    for n in 2..=dense_max.min(4) {
        let pl = synthetic_platoon(n, Strategy::HoldMeasurement, 10 + n as u64);
        let an = analyze(&pl);
        let s = time(reps, || stationary(&pl, &an, 35.0));
        let d = time(1, || lemma1(&pl).stationary(35.0, false));
        rows.push(Row {
            what: "stationary covariance (Corollary 1), hold-measurement".into(),
            n,
            structured_s: s,
            dense_s: Some(d),
            speedup: Some(d / s),
        });
    }
    for n in [5usize, 10, 30] {
        let pl = synthetic_platoon(n, Strategy::HoldErrorAndControl, 20 + n as u64);
        let y0 = ramp(200, 35.0);
        let s = time(reps, || {
            predict(&pl, &y0, &|_| {}).expect("Bernoulli links")
        });
        let d = time(1, || lemma1(&pl).moments(&y0));
        rows.push(Row {
            what: "Lemma 2 recursion, 200 steps".into(),
            n,
            structured_s: s,
            dense_s: Some(d),
            speedup: Some(d / s),
        });
    }
    {
        // The dense recursion at the prediction target's platoon size, over fewer steps.
        let pl = synthetic_platoon(100, Strategy::HoldErrorAndControl, 100);
        let y0 = ramp(50, 35.0);
        let s = time(1, || predict(&pl, &y0, &|_| {}).expect("Bernoulli links"));
        let d = time(1, || lemma1(&pl).moments(&y0));
        rows.push(Row {
            what: "Lemma 2 recursion, 50 steps".into(),
            n: 100,
            structured_s: s,
            dense_s: Some(d),
            speedup: Some(d / s),
        });
    }
    // The structured path at the sizes the issue asks for.
    for n in [1000usize, 10_000] {
        let pl = synthetic_platoon(n, Strategy::HoldErrorAndControl, n as u64);
        rows.push(Row {
            what: "MSS verdict (Theorem 1), common-shock".into(),
            n,
            structured_s: time(reps, || analyze(&pl)),
            dense_s: None,
            speedup: None,
        });
    }
    // O(N^2) pair blocks: 500 vehicles are 125,250 Stein solves and 25 M stored numbers.
    for n in [200usize, 500] {
        let pl = synthetic_platoon(n, Strategy::HoldMeasurement, n as u64);
        let an = analyze(&pl);
        rows.push(Row {
            what: "stationary covariance (Corollary 1), hold-measurement".into(),
            n,
            structured_s: time(if n > 200 { 1 } else { reps }, || {
                stationary(&pl, &an, 35.0)
            }),
            dense_s: None,
            speedup: None,
        });
    }
    let pl = synthetic_platoon(100, Strategy::HoldErrorAndControl, 100);
    let y0 = ramp(1000, 35.0);
    rows.push(Row {
        what: "Lemma 2 recursion, 1000 steps".into(),
        n: 100,
        structured_s: time(1, || predict(&pl, &y0, &|_| {}).expect("Bernoulli links")),
        dense_s: None,
        speedup: None,
    });
}

/// Bursty links: the structured MJLS results ([`platoon_mss::markov`]) against the dense
/// product-chain MJLS ([`platoon_mss::markov::dense`]) on the same platoons, and alone at the
/// issue's sizes.
fn markov(rows: &mut Vec<Row>, reps: usize) {
    use platoon_mss::markov::dense::DenseMjls;
    // The verdict: per-vehicle radii against the eigenvalues of the product-chain operators.
    for (n, shared) in [(2usize, false), (2, true), (3, true)] {
        let pl = synthetic_markov(n, shared, n as u64);
        let links = pl.markov_links().expect("Markov links").clone();
        let s = time(reps, || analyze(&pl));
        let dense = DenseMjls::new(&pl, &links);
        let d = time(1, || (dense.rho_mean(), dense.rho_variance()));
        rows.push(Row {
            what: format!(
                "Markov verdict, {} chain(s) vs product chain",
                if shared { "shared" } else { "per-link" }
            ),
            n,
            structured_s: s,
            dense_s: Some(d),
            speedup: Some(d / s),
        });
    }
    let n = 1000;
    {
        let pl = synthetic_markov(n, false, n as u64);
        rows.push(Row {
            what: "Markov verdict, per-link heterogeneous chains".into(),
            n,
            structured_s: time(reps, || analyze(&pl)),
            dense_s: None,
            speedup: None,
        });
    }
    // Lemma 2 against the product-chain recursion.
    let y0 = ramp(200, 35.0);
    for shared in [false, true] {
        for n in 2usize..=6 {
            let pl = synthetic_markov(n, shared, 10 + n as u64);
            let links = pl.markov_links().expect("Markov links").clone();
            let s = time(reps, || {
                predict(&pl, &y0, &|_| {}).expect("within the exact size")
            });
            let dense = DenseMjls::new(&pl, &links);
            let d = time(1, || dense.moments(&y0));
            rows.push(Row {
                what: format!(
                    "Markov Lemma 2, 200 steps, {} vs product chain",
                    if shared { "shared" } else { "per-link" }
                ),
                n,
                structured_s: s,
                dense_s: Some(d),
                speedup: Some(d / s),
            });
        }
    }
    let pl = synthetic_markov(8, false, 8);
    rows.push(Row {
        what: "Markov Lemma 2, 200 steps, per-link chains".into(),
        n: 8,
        structured_s: time(1, || {
            predict(&pl, &y0, &|_| {}).expect("within the exact size")
        }),
        dense_s: None,
        speedup: None,
    });
    let pl = synthetic_markov(100, true, 100);
    let y0 = ramp(1000, 35.0);
    rows.push(Row {
        what: "Markov Lemma 2, 1000 steps, shared chain".into(),
        n: 100,
        structured_s: time(1, || predict(&pl, &y0, &|_| {}).expect("shared: any size")),
        dense_s: None,
        speedup: None,
    });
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
