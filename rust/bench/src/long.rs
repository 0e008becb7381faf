//! Long platoons and long horizons (issue 27's targets): `platoon analyze` and `platoon
//! predict` run as this binary's own child processes on the paper's homogeneous example
//! scaled up, each timed with its peak resident memory read from `/proc/<pid>/status`
//! (`VmHWM`, polled every 5 ms until the process ends). Figures of this project alone: no
//! baseline can hold these sizes (the dense Kronecker forms of N = 10,000 have 10^10 entries).

use super::Row;
use anyhow::{Context, Result};
use std::path::Path;
use std::time::{Duration, Instant};

/// Seconds and peak resident megabytes of `platoon ARGS`, which must succeed.
pub(super) fn measured(args: &[&str]) -> Result<(f64, f64)> {
    let exe = crate::platoon_exe()?;
    let started = Instant::now();
    let mut child = std::process::Command::new(exe)
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .context("starting platoon")?;
    let status_file = format!("/proc/{}/status", child.id());
    let mut peak_kb = 0.0f64;
    let status = loop {
        if let Ok(s) = std::fs::read_to_string(&status_file) {
            if let Some(kb) = s
                .lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
            {
                peak_kb = peak_kb.max(kb);
            }
        }
        if let Some(s) = child.try_wait()? {
            break s;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let seconds = started.elapsed().as_secs_f64();
    if !status.success() {
        let mut err = String::new();
        use std::io::Read;
        child.stderr.take().map(|mut e| e.read_to_string(&mut err));
        anyhow::bail!("platoon {} failed ({status}): {err}", args.join(" "));
    }
    Ok((seconds, peak_kb / 1024.0))
}

/// `sumo_scenarios/paper/homogeneous-p090.toml` with `count` followers over `steps` steps,
/// written into `dir`.
pub(super) fn scaled(dir: &Path, count: usize, steps: usize) -> Result<std::path::PathBuf> {
    let text = std::fs::read_to_string("sumo_scenarios/paper/homogeneous-p090.toml").context(
        "sumo_scenarios/paper/homogeneous-p090.toml (run the bench from the repository root)",
    )?;
    let text = text
        .replace("count = 10\n", &format!("count = {count}\n"))
        .replace("steps = 200\n", &format!("steps = {steps}\n"));
    anyhow::ensure!(
        text.contains(&format!("count = {count}\n"))
            && text.contains(&format!("steps = {steps}\n")),
        "homogeneous-p090.toml no longer has `count = 10` and `steps = 200` to scale"
    );
    let file = dir.join(format!("homogeneous-p090-n{count}-k{steps}.toml"));
    std::fs::write(&file, text)?;
    Ok(file)
}

/// The rows: analyze at N = 10,000 (every stationary value) and 100,000 (the default
/// budget), predict at N = 10 over `predict_steps` steps. Each row's `n` is the followers;
/// the peak memory is in the row's name, beside the target.
pub(super) fn long(rows: &mut Vec<Row>, out: &Path, predict_steps: usize) -> Result<()> {
    let dir = out.join("long");
    std::fs::create_dir_all(&dir)?;
    for (n, stationary, target) in [
        (10_000usize, "all", "target: < 60 s, < 1 GB"),
        (100_000, "default", "target: verdict < 5 s, < 1 GB"),
    ] {
        let file = scaled(&dir, n, 200)?;
        let mut args = vec!["analyze", file.to_str().unwrap(), "--json"];
        if stationary == "all" {
            args.extend(["--stationary", "all"]);
        }
        let (s, mb) = measured(&args)?;
        println!("analyze N = {n} (stationary: {stationary}): {s:.2} s, peak {mb:.0} MB");
        rows.push(Row::alone(
            format!(
                "analyze, {} stationary, peak {mb:.0} MB ({target})",
                if stationary == "all" {
                    "every"
                } else {
                    "default-budget"
                }
            ),
            n,
            s,
        ));
    }
    let file = scaled(&dir, 10, predict_steps)?;
    let pred_out = dir.join("predict");
    let (s, mb) = measured(&[
        "predict",
        file.to_str().unwrap(),
        "--out",
        pred_out.to_str().unwrap(),
    ])?;
    println!("predict N = 10, K = {predict_steps}: {s:.1} s, peak {mb:.0} MB");
    rows.push(Row::alone(
        format!("predict, K = {predict_steps} steps streamed, peak {mb:.0} MB (target: < 200 MB)"),
        10,
        s,
    ));
    // The CSV is the product, but at K = 10^7 it is 5 GB: not kept.
    let _ = std::fs::remove_dir_all(&pred_out);
    Ok(())
}
