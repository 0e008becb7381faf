//! Isolation and load: co-simulations started at the same time on one machine do not see each
//! other (run ids and pools namespace every key), many at once all complete, and the Monte
//! Carlo's memory does not grow with the number of runs.

use crate::common::{cosim_straight, root, scratch};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn spawn_cosim(dir: &std::path::Path, runs: &str) -> std::process::Child {
    cosim_straight()
        .args([
            "--runs",
            runs,
            "--workers",
            "1",
            "--out",
            dir.to_str().unwrap(),
        ])
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits for every child, within a bound; returns their outputs.
fn wait_all(children: Vec<std::process::Child>, bound: Duration) -> Vec<std::process::Output> {
    let end = Instant::now() + bound;
    let mut children: Vec<Option<std::process::Child>> = children.into_iter().map(Some).collect();
    loop {
        if children
            .iter_mut()
            .all(|c| c.as_mut().is_none_or(|c| c.try_wait().unwrap().is_some()))
        {
            break;
        }
        if Instant::now() > end {
            for c in children.iter_mut().flatten() {
                let _ = c.kill();
            }
            panic!("co-simulations still running after {bound:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    children
        .into_iter()
        .map(|c| c.unwrap().wait_with_output().unwrap())
        .collect()
}

/// Two co-simulations of the same scenario, started together: both complete, and their files
/// are byte-identical to each other (same seed), so neither saw the other's messages.
#[test]
fn two_cosimulations_at_once_do_not_interfere() {
    let (a, b) = (scratch("isolation-a"), scratch("isolation-b"));
    let outs = wait_all(
        vec![spawn_cosim(&a, "8"), spawn_cosim(&b, "8")],
        Duration::from_secs(180),
    );
    for o in &outs {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    for name in ["stats.csv", "summary.json", "cosim.mcap", "report.html"] {
        assert!(
            std::fs::read(a.join(name)).unwrap() == std::fs::read(b.join(name)).unwrap(),
            "{name}"
        );
    }
}

/// Eight co-simulations at once on this 2-core machine all complete, with the default step
/// timeout.
#[test]
fn eight_cosimulations_at_once_all_complete() {
    let dirs: Vec<_> = (0..8).map(|j| scratch(&format!("load-{j}"))).collect();
    let outs = wait_all(
        dirs.iter().map(|d| spawn_cosim(d, "2")).collect(),
        Duration::from_secs(300),
    );
    for (j, o) in outs.iter().enumerate() {
        assert!(
            o.status.success(),
            "co-simulation {j}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(dirs[j].join("summary.json").exists());
    }
}

/// Peak memory of `platoon simulate` with 100 and with 10,000 runs (`/usr/bin/time`): the
/// statistics are streamed, so 100 times the runs may not take more than 1.5 times the memory.
#[test]
fn simulate_memory_does_not_grow_with_runs() {
    let time = std::path::Path::new("/usr/bin/time");
    assert!(
        time.exists(),
        "/usr/bin/time is needed (Debian package `time`)"
    );
    let peak = |runs: &str| -> u64 {
        let dir = scratch(&format!("memory-{runs}"));
        let o = Command::new(time)
            .args([
                "-f",
                "peak-kb %M",
                env!("CARGO_BIN_EXE_platoon"),
                "simulate",
            ])
            .arg(root().join("sumo_scenarios/paper/homogeneous-p090.toml"))
            .args(["--runs", runs, "--out", dir.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        err.lines()
            .find_map(|l| l.strip_prefix("peak-kb "))
            .unwrap_or_else(|| panic!("no peak in {err}"))
            .trim()
            .parse()
            .unwrap()
    };
    let (small, large) = (peak("100"), peak("10000"));
    assert!(
        (large as f64) < 1.5 * small as f64,
        "peak memory {small} kB at 100 runs, {large} kB at 10,000"
    );
}
