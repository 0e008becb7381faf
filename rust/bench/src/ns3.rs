//! `platoon bench --only ns3`: the cost of ns-3 as the channel (issue 34). The straight-road
//! ensemble with ns-3's losses (`sumo_scenarios/ns3/straight.toml`: 11 vehicles formed in
//! motion, 200 steps) against the same ensemble with losses drawn by the controller at a
//! similar rate (the scene with its `[channels]` table replaced by Bernoulli links at the
//! 15 % loss ns-3 gives there), both end to end with `platoon cosim` on every core, the files
//! written. ns-3's one-time start per worker (`from ns import ns`: cppyy loads every module) is
//! measured apart, by importing it alone, and reported beside.

use super::*;

pub(super) fn ns3(rows: &mut Vec<Row>, runs: usize, reps: usize) -> Result<()> {
    let root = crate::project_root();
    let py = venv_python()?;
    let exe = crate::platoon_exe()?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let scene = root.join("sumo_scenarios/ns3/straight.toml");
    let s = platoon_scenario::Scenario::load(&scene)?;
    let tmp = std::env::temp_dir().join(format!("platoon-bench-ns3-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    // The drawn twin: the same file, its net absolute, Bernoulli links at 15 % loss (a
    // Gilbert–Elliott chain whose two states lose alike needs no `p` on the vehicles).
    let mut doc: toml::Table = toml::from_str(&s.source)?;
    let net = root.join("sumo_scenarios/straight/straight.net.xml");
    doc["sumo"]["net"] = toml::Value::String(net.display().to_string());
    doc.insert(
        "channels".into(),
        toml::from_str::<toml::Table>(
            "model = \"gilbert-elliott\"\np_good_to_bad = 0.5\np_bad_to_good = 0.5\nloss_good = 0.15\nloss_bad = 0.15\nseed = 1\n",
        )?
        .into(),
    );
    let drawn = tmp.join("drawn.toml");
    std::fs::write(&drawn, toml::to_string(&doc)?)?;
    let cosim = |file: &std::path::Path, out: &str| -> Result<f64> {
        let mut cmd = std::process::Command::new(&exe);
        cmd.arg("cosim")
            .arg(file)
            .args(["--runs", &runs.to_string()])
            .args(["--workers", &cores.to_string(), "--out"])
            .arg(tmp.join(out));
        let started = std::time::Instant::now();
        run_checked(&format!("platoon cosim {}", file.display()), &mut cmd)?;
        Ok(started.elapsed().as_secs_f64())
    };
    let import = || -> Result<f64> {
        let mut cmd = std::process::Command::new(&py);
        cmd.args(["-m", "platoon_bridge.ns3channel"]);
        let started = std::time::Instant::now();
        run_checked("python -m platoon_bridge.ns3channel", &mut cmd)?;
        Ok(started.elapsed().as_secs_f64())
    };
    let (mut with_ns3, mut with_draws, mut starts) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..reps.max(1) {
        with_draws.push(cosim(&drawn, "drawn")?);
        with_ns3.push(cosim(&scene, "ns3")?);
        starts.push(import()?);
    }
    let timing: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tmp.join("ns3/timing.json"))?)?;
    let channel_ms = timing["phases_us"]["channel"]["median"]
        .as_f64()
        .unwrap_or(f64::NAN)
        / 1e3;
    let _ = std::fs::remove_dir_all(&tmp);
    let median = |mut t: Vec<f64>| {
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    };
    let (ns3, draws, start) = (median(with_ns3), median(with_draws), median(starts));
    let vehicles = s.vehicles.len() + 1;
    println!(
        "ns-3 as the channel, straight road: {runs} runs x {} steps of {vehicles} vehicles, {cores} workers, wall clock from start to end{}",
        s.steps,
        if reps > 1 { format!(", the median of {reps} rounds") } else { String::new() }
    );
    println!("  losses drawn by the controller (Bernoulli, 15 %)   {draws:>8.2} s");
    println!("  losses from ns-3 (3GPP highway, fading, 20 dBm)    {ns3:>8.2} s");
    println!("  of which ns-3's start in each worker (cppyy, once) {start:>8.2} s");
    println!("  the ns-3 beacon round of a batch, median per step   {channel_ms:>8.2} ms");
    println!(
        "  ns-3 against drawn losses: {:.2}x the time, {:.2}x without the start",
        ns3 / draws,
        (ns3 - start) / draws
    );
    rows.push(Row::vs(
        format!(
            "ensemble of {runs}, straight road, {cores} workers: ns-3 losses vs drawn losses (s)"
        ),
        vehicles,
        ns3,
        draws,
    ));
    rows.push(Row::vs(
        format!("ensemble of {runs}, straight road, {cores} workers: ns-3 losses less its start vs drawn losses (s)"),
        vehicles,
        ns3 - start,
        draws,
    ));
    rows.push(Row::alone(
        "ns-3's start per worker: from ns import ns (s)",
        1,
        start,
    ));
    Ok(())
}
