//! Developer probe: vehicle-steps per second of the Monte-Carlo engine on a scenario.
//! `cargo run --release -p platoon-sim --example mc_speed -- SCENARIO RUNS [REPS]`
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let path = std::path::Path::new(&a[1]);
    let runs: usize = a[2].parse().unwrap();
    let reps: usize = a.get(3).map_or(5, |r| r.parse().unwrap());
    let text = std::fs::read_to_string(path).unwrap();
    let s = platoon_scenario::Scenario::parse(&text, path).unwrap();
    let work = (runs * (s.steps + 1) * s.vehicles.len()) as f64;
    let mut best = f64::INFINITY;
    let mut check = 0.0;
    for _ in 0..reps {
        let t = std::time::Instant::now();
        let r = platoon_sim::simulate(&s, runs, 0, &|_| {});
        best = best.min(t.elapsed().as_secs_f64());
        check = r.moments.iter().map(|m| m.m2).sum::<f64>();
    }
    println!(
        "{:.1} M vehicle-steps/s (best of {reps}), checksum {check:.17e}",
        work / best / 1e6
    );
}
