//! `platoon bench --only conditional`: the leader-conditional prediction (issue 22) at the
//! issue's size, R = 300 recorded leaders, N = 11 followers, K = 200 steps: the structured
//! Lemma 2 per run with the mixture and the test's centred groups
//! ([`platoon_experiment::Prediction::given_leaders`]), against the brute force a researcher
//! would write, the dense Kronecker Lemma 2 ([`platoon_mss::dense::Lemma1::moments`]) once per
//! run, on the same leaders in the same process.

use super::*;
use platoon_experiment::conditional::RecordedRun;
use platoon_experiment::Prediction;
use platoon_scenario::Scenario;

/// `R` leaders as SUMO drives them in traffic: cruising at about 30 m/s with speed changes
/// of their own per run (SplitMix64, so every bench measures the same leaders).
fn leaders(runs: usize, steps: usize) -> Vec<Vec<f64>> {
    let mut rng = Mix(22);
    (0..runs)
        .map(|_| {
            let (mut y, mut v) = (vec![0.0; steps + 1], rng.range(25.0, 35.0));
            for k in 1..=steps {
                y[k] = y[k - 1] + v;
                v = (v + rng.range(-1.0, 1.0)).max(0.0);
            }
            y
        })
        .collect()
}

pub(super) fn conditional(rows: &mut Vec<Row>, runs: usize) -> Result<()> {
    let (n, steps) = (11, 200);
    let path = crate::project_root().join("sumo_scenarios/paper/homogeneous-p090.toml");
    let text = std::fs::read_to_string(&path)?
        .replace("count = 10", &format!("count = {n}"))
        .replace("steps = 200", &format!("steps = {steps}"));
    let s = Scenario::parse(&text, &path).map_err(|e| anyhow::anyhow!("{e}"))?;
    let platoon = s.platoon();
    let ys = leaders(runs, steps);
    let zeta = vec![vec![0.0; n]; steps + 1];
    let recorded: Vec<RecordedRun> = ys
        .iter()
        .map(|y| RecordedRun {
            leader: y,
            zeta: &zeta,
        })
        .collect();
    let ours = time(1, || {
        Prediction::given_leaders(&s, &platoon, &recorded, &mut |_, _| {})
    });
    let dense = lemma1(&platoon);
    let brute = time(1, || {
        ys.iter().map(|y| dense.moments(y).len()).sum::<usize>()
    });
    let one = time(3, || predict(&platoon, &ys[0], &|_| {}));
    let whole = time(1, || Prediction::of(&s, &platoon));
    println!(
        "leader-conditional prediction, R = {runs}, N = {n}, K = {steps}: structured {ours:.3} s ({:.2} ms per run; one Lemma 2 pass {:.2} ms; the analysis and one pass, as for a deterministic leader, {:.3} s), dense per run {brute:.2} s",
        1e3 * ours / runs as f64,
        1e3 * one,
        whole
    );
    rows.push(Row::vs(
        format!("leader-conditional prediction, R = {runs}, K = {steps} vs dense Lemma 2 per run"),
        n,
        ours,
        brute,
    ));
    rows.push(Row::alone(
        format!("one Lemma 2 pass, K = {steps} (the deterministic leader's cost)"),
        n,
        one,
    ));
    Ok(())
}
