//! Ensembles over a Zenoh router: `platoon router`, three worker bridges started by hand
//! (`python -m platoon_bridge --connect ... --worker`), and `platoon cosim --external-workers`.
//! One worker is killed (SIGKILL) in the middle of a run: every run still completes, once, and
//! the statistics equal those of an undisturbed local run with the same seed. The surviving
//! workers then run Plexe's CACC on SUMO's CC model, as a local run does. Everything on
//! loopback, multicast scouting off, every wait under a timeout.

use crate::common::{
    cosim_straight, lines, root, run_ok, scratch, spawn_router, spawn_worker, wait_for, Killed,
};
use std::process::Stdio;
use std::time::{Duration, Instant};

#[test]
fn router_ensemble_survives_a_killed_worker() {
    let python = root().join(".venv/bin/python");
    assert!(python.exists(), "run tools/setup-venv.sh first");
    let runs = "36";

    // The router, on a free loopback port read back from its output.
    let (_router, endpoint) = spawn_router("tcp/127.0.0.1:0", &[]);

    // Three workers of a pool of this test's own.
    let pool = format!("test-{}", std::process::id());
    let mut workers = Vec::new();
    let mut logs = Vec::new();
    for w in 0..3 {
        let (child, log) = spawn_worker(
            &pool,
            &["--connect", &endpoint, "--worker-id", &format!("w{w}")],
        );
        logs.push(log);
        workers.push(child);
    }
    for (w, log) in logs.iter().enumerate() {
        wait_for(log, Duration::from_secs(30), |l| l.contains("ready"))
            .unwrap_or_else(|| panic!("worker w{w} starts"));
    }

    // The coordinator, through the router.
    let dir = scratch("distributed");
    let cfg = dir.join("client.json5");
    std::fs::write(
        &cfg,
        format!(r#"{{ mode: "client", connect: {{ endpoints: ["{endpoint}"] }}, scouting: {{ multicast: {{ enabled: false }} }} }}"#),
    )
    .unwrap();
    let out_dir = dir.join("out");
    let mut coordinator = Killed(
        cosim_straight()
            // Batches of three: twelve batches for three workers, so that each takes several
            // (the pool is first come, first served, not shared out evenly), and the killed
            // worker loses the three runs of the batch it is in.
            .args([
                "--runs",
                runs,
                "--batch",
                "3",
                "--external-workers",
                "--pool",
                &pool,
            ])
            .args([
                "--zenoh-config",
                cfg.to_str().unwrap(),
                "--out",
                out_dir.to_str().unwrap(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let coord_err = lines(coordinator.0.stderr.take().unwrap());

    // Kill worker w0 while it is in its second batch: after one it has finished, so the
    // coordinator keeps what w0 delivered and requeues only what it was running. (Not the
    // third: first come, first served can give a worker only two of twelve on a slow machine.)
    wait_for(&logs[0], Duration::from_secs(60), |l| l.contains(": run "))
        .expect("w0 takes a batch");
    wait_for(&logs[0], Duration::from_secs(60), |l| l.contains(": run "))
        .expect("w0 takes a second batch");
    std::thread::sleep(Duration::from_millis(10));
    workers[0].0.kill().unwrap();

    // The coordinator finishes, within a bound.
    let end = Instant::now() + Duration::from_secs(120);
    let status = loop {
        if let Some(s) = coordinator.0.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < end, "the coordinator did not finish");
        std::thread::sleep(Duration::from_millis(50));
    };
    let said: Vec<String> = coord_err.try_iter().collect();
    assert!(status.success(), "{}", said.join("\n"));
    assert!(
        said.iter().any(|l| l.contains("worker w0")
            && l.contains("its batch of runs")
            && l.contains("goes back in the queue")),
        "the killed worker's batch was requeued: {said:?}"
    );

    // Every run once, and the same numbers as an undisturbed local run with the same seed
    // (in its default batches, all 36 runs in one SUMO).
    let local = dir.join("local");
    run_ok(
        "cosim",
        "sumo_scenarios/straight/straight.toml",
        &local,
        &["--runs", runs],
    );
    for name in ["stats.csv", "summary.json"] {
        let (a, b) = (
            std::fs::read(out_dir.join(name)).unwrap(),
            std::fs::read(local.join(name)).unwrap(),
        );
        assert!(a == b, "{name} differs from the undisturbed run");
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["runs"], 36);
    // The surviving workers are still serving the pool.
    assert!(workers[1].0.try_wait().unwrap().is_none());

    // Plexe's presets on SUMO's CC model through the same pool, in batches of two: the same
    // numbers as a local run in its default batch.
    let (plexe_out, plexe_local) = (dir.join("plexe"), dir.join("plexe-local"));
    let pool_args = [
        "--runs",
        "6",
        "--batch",
        "2",
        "--external-workers",
        "--pool",
        &pool,
        "--zenoh-config",
        cfg.to_str().unwrap(),
    ];
    run_ok(
        "cosim",
        "sumo_scenarios/plexe/cacc.toml",
        &plexe_out,
        &pool_args,
    );
    run_ok(
        "cosim",
        "sumo_scenarios/plexe/cacc.toml",
        &plexe_local,
        &["--runs", "6"],
    );
    for name in ["stats.csv", "summary.json"] {
        assert!(
            std::fs::read(plexe_out.join(name)).unwrap()
                == std::fs::read(plexe_local.join(name)).unwrap(),
            "plexe: {name} differs from the local run"
        );
    }
}
