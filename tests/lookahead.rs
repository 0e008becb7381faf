//! Look-ahead platoons from scenario files (Plexe's presets, `sumo_scenarios/plexe/`), through
//! the built binary: `analyze` against the whole platoon's dense operators, `predict` against
//! the dense Lemma 2 recursion, the sweep's region against the radii that hold gives in closed
//! form, `simulate` beside `predict` and `analyze`, and the commands that do not run presets
//! yet refusing them by name.

use crate::common::{analyze_json, platoon, root, scratch};
use nalgebra::DVector;
use platoon_mss::lookahead::Dense;
use platoon_scenario::{Document, LookAheadScenario};
use std::path::Path;

/// A file of `sumo_scenarios/plexe/` (Plexe's presets) or of `sumo_scenarios/lookahead/` (the
/// linear controller's topologies).
fn scenario(stem: &str) -> (String, LookAheadScenario) {
    let mut path = root().join(format!("sumo_scenarios/plexe/{stem}.toml"));
    if !path.exists() {
        path = root().join(format!("sumo_scenarios/lookahead/{stem}.toml"));
    }
    match Document::load(&path).unwrap() {
        Document::LookAhead(s) => (path.display().to_string(), *s),
        Document::Paper(_) => panic!("{stem} is a look-ahead file"),
    }
}

fn json(out: &std::process::Output) -> serde_json::Value {
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Every preset file's verdict and radii from `analyze --json` against the dense platoon
/// operators `M̄` and `M̄ ⊗ M̄ + Σ [Σ_Θ] 𝔅 ⊗ 𝔅` (dense eigenvalues of the whole platoon, not the
/// per-vehicle blocks the command uses). Tolerance 1e-6 relative: a dense eigenvalue of these
/// non-normal operators, of size ≤ 60 and ≤ 3600 with eigenvalues repeated once per follower,
/// moves by up to ~(eps κ)^(1/m) for an m-fold one; measured below 1e-7 here.
#[test]
fn plexe_presets_analyze_as_the_dense_platoon() {
    for stem in ["acc", "cacc", "ploeg", "flatbed", "consensus"] {
        let (path, s) = scenario(stem);
        let r = json(&platoon(&["analyze", &path, "--json"]));
        // The dense operators of the whole platoon grow as (Σ n)²: the first three followers
        // carry every distinct loop (the first, a middle one, and the last's structure).
        let head = s.platoon().prefix(3);
        let dense = Dense::of(&head).radii().unwrap();
        let per: Vec<&serde_json::Value> =
            r["vehicles"].as_array().unwrap().iter().take(3).collect();
        let max = |key: &str| {
            per.iter()
                .map(|v| v[key].as_f64().unwrap())
                .fold(0.0, f64::max)
        };
        let (m, v) = (max("rho_mean"), max("rho_second_moment"));
        assert!(
            (m - dense.mean).abs() <= 1e-6 * dense.mean,
            "{stem}: {m} against {}",
            dense.mean
        );
        assert!(
            (v - dense.second_moment).abs() <= 1e-6 * dense.second_moment,
            "{stem}: {v} against {}",
            dense.second_moment
        );
        assert_eq!(r["mss"], true, "{stem}: {r}");
        assert_eq!(r["followers"], 7);
        for v in r["vehicles"].as_array().unwrap() {
            assert_eq!(v["mean_zeros"], 2, "{stem}");
            assert_eq!(v["stationary_variance"], 0.0, "{stem}");
        }
        // The text says the same and what is left out.
        let text = platoon(&["analyze", &path]);
        let t = String::from_utf8_lossy(&text.stdout);
        assert!(t.contains("verdict: MEAN-SQUARE STABLE"), "{t}");
        assert!(
            t.contains("not computed for look-ahead platoons yet"),
            "{t}"
        );
    }
}

/// The linear controller's three topologies (`sumo_scenarios/lookahead/`): the radii of
/// `analyze --json` against the dense platoon's (as for the presets above), and the stationary
/// mean and variance against the dense Lemma 2 recursion run behind a leader cruising at the
/// file's speed until its transient is gone (2,000 steps: every radius is at most 0.981, and
/// 0.981^2000 < 1e-16). The stationary values are zero with `zero` and `extrapolate`, and
/// not zero where a position is held (the two-predecessor hold file): a held position lags its
/// vehicle by its speed times the beacon's age. Tolerances: the radii 1e-6 relative (as above);
/// the stationary mean 1e-9 of the positions the recursion carries (up to 6e3 m), the variance
/// 1e-6 relative plus that floor's square, far above round-off and far below the values
/// (0.3-0.6 m, 0.05-0.08 m²).
#[test]
fn linear_topologies_analyze_as_the_dense_platoon() {
    for (stem, zeros) in [
        ("linear-predecessor", 2),
        ("linear-predecessor-leader", 2),
        ("linear-two-predecessors", 2),
        ("linear-two-predecessors-hold", 1),
    ] {
        let (path, s) = scenario(stem);
        let r = json(&platoon(&["analyze", &path, "--json"]));
        assert_eq!(r["mss"], true, "{stem}: {r}");
        let head = s.platoon().prefix(4);
        let dense = Dense::of(&head).radii().unwrap();
        let per: Vec<&serde_json::Value> =
            r["vehicles"].as_array().unwrap().iter().take(4).collect();
        let max = |key: &str| {
            per.iter()
                .map(|v| v[key].as_f64().unwrap())
                .fold(0.0, f64::max)
        };
        assert!(
            (max("rho_mean") - dense.mean).abs() <= 1e-6 * dense.mean,
            "{stem}"
        );
        assert!(
            (max("rho_second_moment") - dense.second_moment).abs() <= 1e-6 * dense.second_moment,
            "{stem}"
        );
        // Behind a cruising leader, from the cruise start.
        let x0 = s.initial_states(&head).unwrap();
        let stacked = DVector::from_iterator(
            x0.iter().map(|x| x.len()).sum(),
            x0.iter().flat_map(|x| x.iter().copied()),
        );
        let (s0, s1) = s.cruise_signals(s.leader.initial_speed());
        let long = 2000;
        let leader: Vec<DVector<f64>> = (0..long).map(|k| &s0 + &s1 * k as f64).collect();
        let last = &Dense::of(&head).moments_from(&leader, stacked)[long - 1];
        let floor = 1e-9 * leader[long - 1][0].abs();
        let mut nonzero = 0;
        for (i, v) in per.iter().enumerate() {
            if i > 0 {
                assert_eq!(v["mean_zeros"], zeros, "{stem} vehicle {}", i + 1);
            }
            let (m, var) = last[i];
            let (sm, sv) = (
                v["stationary_mean"].as_f64().unwrap(),
                v["stationary_variance"].as_f64().unwrap(),
            );
            assert!(
                (sm - m).abs() <= floor,
                "{stem} vehicle {}: {sm} against {m}",
                i + 1
            );
            assert!(
                (sv - var).abs() <= 1e-6 * var + floor * floor,
                "{stem} vehicle {}: {sv} against {var}",
                i + 1
            );
            if sm.abs() > 0.1 && sv > 0.01 {
                nonzero += 1;
            }
        }
        // Holding a position leaves a stationary error behind every follower but the first.
        assert_eq!(nonzero, if zeros == 1 { 3 } else { 0 }, "{stem}");
    }
}

/// `predict`'s file against the dense Lemma 2 recursion of the whole platoon from the same
/// start (the cruise equilibrium), over the whole horizon. Both are round-off of the same
/// recursion in different orders: 1e-9 of the largest mean (positions of ~1e3 m enter) and of
/// the largest variance at the step, plus the square of the means' tolerance (the variances'
/// floor before the manoeuvre, where both are round-off of a zero), far above what is measured
/// (~1e-12) and far below the variances themselves (1e-2 m²).
#[test]
fn predict_is_the_dense_recursion() {
    for stem in [
        "cacc",
        "ploeg",
        "flatbed",
        "consensus",
        "linear-predecessor",
        "linear-predecessor-leader",
        "linear-two-predecessors",
        "linear-two-predecessors-hold",
    ] {
        let (path, s) = scenario(stem);
        let dir = scratch(&format!("lookahead-predict-{stem}"));
        let out = platoon(&["predict", &path, "--out", dir.to_str().unwrap()]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let csv = std::fs::read_to_string(dir.join("prediction.csv")).unwrap();
        let la = s.platoon();
        let x0 = s.initial_states(&la).unwrap();
        let stacked = DVector::from_iterator(
            x0.iter().map(|x| x.len()).sum(),
            x0.iter().flat_map(|x| x.iter().copied()),
        );
        let want = Dense::of(&la).moments_from(&s.leader_signals(), stacked);
        let mut rows = 0;
        let mut peak: f64 = 0.0;
        for line in csv.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let (k, i): (usize, usize) = (f[0].parse().unwrap(), f[1].parse().unwrap());
            let (m, v): (f64, f64) = (f[2].parse().unwrap(), f[3].parse().unwrap());
            let row = &want[k];
            let ms = row.iter().map(|p| p.0.abs()).fold(1.0, f64::max);
            let vs = row.iter().map(|p| p.1).fold(0.0, f64::max);
            let (wm, wv) = row[i - 1];
            assert!(
                (m - wm).abs() <= 1e-9 * ms,
                "{stem} k {k} vehicle {i}: mean {m} against {wm}"
            );
            // The variances come from the outer products of what the links gate, whose round-off
            // is the means' (1e-9 ms at most): their floor is its square.
            let floor = (1e-9 * ms).powi(2);
            assert!(
                (v - wv).abs() <= 1e-9 * vs + floor,
                "{stem} k {k} vehicle {i}: variance {v} against {wv}"
            );
            peak = peak.max(v);
            rows += 1;
        }
        assert_eq!(rows, (s.steps + 1) * 7);
        // Not vacuous: the manoeuvre under losses leaves a variance.
        assert!(peak > 1e-3, "{stem}: peak variance {peak}");
    }
}

/// The sweep over CACC's two links' arrival rates: MSS at every point, with `ρ(M)` equal to
/// what hold gives in closed form, `max(ρ_ideal, 1 − p)` over the links, `ρ_ideal` from the
/// dense platoon with perfect links (docs/plexe.md). 1e-6 as in the analysis test. And not
/// string stable with a leader input anywhere, at the file's own gain with perfect links.
#[test]
fn the_cacc_region_is_the_whole_square() {
    let (path, s) = scenario("cacc");
    let dir = scratch("lookahead-sweep");
    let out = platoon(&[
        "sweep",
        &path,
        "--set",
        "vehicles.1.p.1=0.01:1:6",
        "--set",
        "vehicles.1.p.2=0.01:1:6",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut ideal = s.platoon().prefix(3);
    ideal.p.iter_mut().for_each(|p| *p = 1.0);
    ideal.cov = platoon_mss::lookahead::Covariance::Diagonal(vec![0.0; ideal.p.len()]);
    let rho_ideal = Dense::of(&ideal).radii().unwrap().mean;
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    let points = doc["points"].as_array().unwrap();
    assert_eq!(points.len(), 36);
    for p in points {
        let v: Vec<f64> = p["values"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let want = rho_ideal.max(1.0 - v[0]).max(1.0 - v[1]);
        let got = p["rho_mean"].as_f64().unwrap();
        assert!((got - want).abs() <= 1e-6, "{v:?}: {got} against {want}");
        assert_eq!(p["mss"], "holds", "{v:?}");
    }
    assert!(dir.join("mss_region.svg").exists());
    // String stability with a leader input at every point: the perfect links' gain does not
    // depend on the rates, and is what `analyze` says of the file (1.190982 > 1: fails).
    let ideal = analyze_json(Path::new(&path))["string_stability"]["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|v| v["ideal_gain"].as_f64())
        .fold(0.0, f64::max);
    assert!(ideal > 1.0, "{ideal}");
    for p in points {
        let got = p["ideal_hinf"].as_f64().unwrap();
        assert!(
            (got - ideal).abs() <= 1e-9 * ideal,
            "{}: {got} against {ideal}",
            p["values"]
        );
        assert_eq!(p["string_stable"], "fails", "{}", p["values"]);
        assert!(p["mean_hinf"].as_f64().unwrap() > 1.0, "{}", p["values"]);
    }
    assert!(dir.join("string_region.svg").exists());
}

/// The commands that do not run presets yet refuse them as bad input, naming the preset's
/// field and saying which commands read the file, and write nothing.
#[test]
fn commands_without_presets_refuse_them_by_name() {
    let (path, _) = scenario("cacc");
    let args = ["bench", "--scenario", path.as_str(), "--quick"];
    let dir = scratch("lookahead-refused-bench");
    let mut full = args.to_vec();
    full.extend(["--out", dir.to_str().unwrap()]);
    let out = platoon(&full);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.contains("vehicles[0].controller.preset"),
        "{args:?}: {err}"
    );
    assert!(err.contains("platoon analyze"), "{args:?}: {err}");
    let left: Vec<_> =
        std::fs::read_dir(&dir).map_or(vec![], |d| d.map(|e| e.unwrap().file_name()).collect());
    assert!(left.is_empty(), "{args:?} wrote {left:?}");
}

/// `sweep --runs` on a preset file: every grid point is run as `simulate` runs the file, so the
/// point at the file's own values has `simulate`'s `summary.json` and `stats.csv`, byte for
/// byte, and the sweep's CSV carries its coverage and conclusion.
#[test]
fn sweep_runs_presets_as_simulate_does() {
    let (path, _) = scenario("cacc");
    let dir = scratch("lookahead-sweep-runs");
    let out = platoon(&[
        "sweep",
        &path,
        "--set",
        "vehicles.1.p.1=0.5:0.9:2",
        "--runs",
        "100",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sim = scratch("lookahead-sweep-runs-simulate");
    let out = platoon(&[
        "simulate",
        &path,
        "--runs",
        "100",
        "--out",
        sim.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for file in ["summary.json", "stats.csv"] {
        let a = std::fs::read(dir.join("points/00001").join(file)).unwrap();
        let b = std::fs::read(sim.join(file)).unwrap();
        assert!(a == b, "{file} differs");
    }
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sim.join("summary.json")).unwrap()).unwrap();
    let last = csv.lines().nth(2).unwrap();
    assert!(last.contains("points/00001"), "{last}");
    assert!(
        last.contains(summary["conclusion"].as_str().unwrap()),
        "{last} against {}",
        summary["conclusion"]
    );
    // The other point, at p = 0.5 on the predecessor links, was run too.
    assert!(dir.join("points/00000/summary.json").exists());
}

/// `simulate` on a preset file: the same files as for the paper's loops, its predicted columns
/// the numbers `predict` writes, its `analysis.json` what `analyze --json` prints, the kept
/// trajectories, the calibrated test's decision (seeded: the same every time, and the same
/// summary for the same seed), and `--runs 1` refused as bad input with nothing written.
#[test]
fn simulate_runs_presets_beside_the_prediction() {
    let (path, _) = scenario("cacc");
    let dir = scratch("lookahead-simulate");
    let out = platoon(&[
        "simulate",
        &path,
        "--runs",
        "300",
        "--keep-trajectories",
        "2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["decision"], "confirmed", "{summary}");
    assert_eq!(summary["verdict"], "mss");
    assert_eq!(summary["tested_vehicles"], 7);
    assert_eq!(summary["runs"], 300);
    assert!(summary["test_calibrated"].as_bool().unwrap());
    // The predicted columns are `predict`'s numbers.
    let pdir = scratch("lookahead-simulate-predict");
    let p = platoon(&["predict", &path, "--out", pdir.to_str().unwrap()]);
    assert_eq!(p.status.code(), Some(0));
    let predicted = std::fs::read_to_string(pdir.join("prediction.csv")).unwrap();
    let stats = std::fs::read_to_string(dir.join("stats.csv")).unwrap();
    let (mut rows, mut random) = (0, 0);
    for (a, b) in predicted.lines().skip(1).zip(stats.lines().skip(1)) {
        let a: Vec<&str> = a.split(',').collect();
        let b: Vec<&str> = b.split(',').collect();
        assert_eq!(a[..4], b[..4], "{a:?} against {b:?}");
        rows += 1;
        random += usize::from(b[3].parse::<f64>().unwrap() > 1e-6);
    }
    assert_eq!(rows, 601 * 7);
    assert!(random > 3000, "{random} random points");
    let analysis: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("analysis.json")).unwrap()).unwrap();
    assert_eq!(analysis, json(&platoon(&["analyze", &path, "--json"])));
    let kept = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    assert_eq!(kept.lines().count(), 1 + 2 * 601 * 7);
    let report = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(
        report.contains("Look-ahead platoon"),
        "the report's analysis"
    );
    // The same seed, the same summary.
    let again = scratch("lookahead-simulate-again");
    let out = platoon(&[
        "simulate",
        &path,
        "--runs",
        "300",
        "--out",
        again.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0));
    assert_eq!(
        std::fs::read(again.join("summary.json")).unwrap(),
        std::fs::read(dir.join("summary.json")).unwrap()
    );
    // Bad input.
    let none = scratch("lookahead-simulate-one");
    let out = platoon(&[
        "simulate",
        &path,
        "--runs",
        "1",
        "--out",
        none.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--runs"), "{err}");
    assert!(std::fs::read_dir(&none).map_or(true, |mut d| d.next().is_none()));
}

/// `check` on the preset files: each file's `[expect]` (the verdict, and the calibrated test's
/// conclusion at `--runs`, and string stability with a leader input) holds, with a JUnit report; a wrong expectation fails with exit 3,
/// saying what came; `--cosim` on a file without `[sumo]` is refused as bad input, before
/// anything runs.
#[test]
fn check_runs_the_preset_files() {
    let files: Vec<String> = ["acc", "cacc", "ploeg", "flatbed", "consensus"]
        .iter()
        .map(|s| scenario(s).0)
        .collect();
    let dir = scratch("lookahead-check");
    let junit = dir.join("junit.xml");
    let mut args = vec!["check"];
    args.extend(files.iter().map(String::as_str));
    args.extend(["--runs", "300", "--junit", junit.to_str().unwrap()]);
    args.extend(["--out", dir.to_str().unwrap()]);
    let out = platoon(&args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // verdict, string_stable and conclusion for each of the five.
    assert_eq!(stdout.matches("PASS").count(), 15, "{stdout}");
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert_eq!(xml.matches("<testcase").count(), 15, "{xml}");
    assert!(dir.join("cacc/summary.json").exists());
    // A wrong verdict.
    let (path, _) = scenario("cacc");
    let text = std::fs::read_to_string(&path).unwrap();
    let wrong = dir.join("wrong.toml");
    let net = format!(
        "{:?}",
        root().join("sumo_scenarios/straight/straight.net.xml")
    );
    let text = text
        .replace("verdict = \"mss\"", "verdict = \"not-mss\"")
        .replace("string_stable = false", "string_stable = true")
        .replace("\"../straight/straight.net.xml\"", &net);
    std::fs::write(&wrong, text).unwrap();
    let out = platoon(&[
        "check",
        wrong.to_str().unwrap(),
        "--out",
        dir.join("w").to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(3), "{stdout}");
    assert!(
        stdout.contains("FAIL") && stdout.contains("expected not-mss, got mss"),
        "{stdout}"
    );
    assert!(
        stdout.contains("expected string_stable = true, got false (with a leader input: largest gain 1.190981998 with perfect links"),
        "{stdout}"
    );
    assert!(
        stdout.contains("SKIP") && stdout.contains("--runs"),
        "{stdout}"
    );
    // --cosim on a file without a scene.
    let none = scratch("lookahead-check-cosim");
    let acc = dir.join("no-scene.toml");
    let text = std::fs::read_to_string(scenario("acc").0).unwrap();
    std::fs::write(&acc, &text[..text.find("\n[sumo]").unwrap()]).unwrap();
    let out = platoon(&[
        "check",
        acc.to_str().unwrap(),
        "--cosim",
        "--runs",
        "2",
        "--out",
        none.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("`--cosim`") && err.contains("no [sumo] table"),
        "{err}"
    );
    assert!(std::fs::read_dir(&none).map_or(true, |mut d| d.next().is_none()));
}

/// A custom look-ahead loop (`controller = { preset = "custom" }` with its `loop` matrices) is
/// exactly the loop its matrices give: the linear controller's two-predecessor loop written
/// out as a custom loop for followers 2-7 has `analyze`'s radii and zeros and `predict`'s
/// moments bit for bit (the same matrices in the same sums), beside the `linear` preset's file.
/// And a custom loop whose `D` does not take its sender's signals is refused, naming its `loop`.
#[test]
fn a_custom_loop_is_the_loop_its_matrices_give() {
    use platoon_mss::lookahead::linear::{linear, Compensation, Linear};
    let v = linear(
        &Linear::default(),
        0.1,
        0.5,
        3,
        &[
            (2, Compensation::Extrapolate),
            (1, Compensation::Extrapolate),
        ],
    );
    let m = |x: &nalgebra::DMatrix<f64>| {
        let rows: Vec<String> = (0..x.nrows())
            .map(|r| {
                let row: Vec<String> = (0..x.ncols()).map(|c| format!("{:?}", x[(r, c)])).collect();
                format!("[{}]", row.join(", "))
            })
            .collect();
        format!("[{}]", rows.join(", "))
    };
    let row = |x: &nalgebra::RowDVector<f64>| {
        let v: Vec<String> = x.iter().map(|x| format!("{x:?}")).collect();
        format!("[{}]", v.join(", "))
    };
    let links: Vec<String> = v
        .links
        .iter()
        .map(|l| format!("{{ b = {}, c = {}, d = {} }}", m(&l.b), m(&l.c), m(&l.d)))
        .collect();
    let custom = format!(
        "controller = {{ preset = \"custom\" }}\nuses = [\"predecessor\", \"predecessor-2\"]\np = [0.8, 0.7]\nloop = {{ a = {}, g = {}, s = {}, c_zeta = {}, d_zeta = {}, links = [{}] }}\n",
        m(&v.a),
        m(&v.g),
        m(&v.s),
        row(&v.c_zeta),
        row(&v.d_zeta),
        links.join(", ")
    );
    let head = "name = \"custom\"\nstep_length = 0.1\nsteps = 300\n\n[leader]\ninitial_speed = 27.78\nsegments = [{ until = 10.0, accel = 0.0 }, { until = 13.0, accel = -2.0 }, { until = 19.0, accel = 1.0 }]\n\n[platoon]\nstart = \"cruise\"\n\n[[vehicles]]\ncontroller = { preset = \"linear\" }\np = 0.8\ncompensation = \"extrapolate\"\n\n[[vehicles]]\ncount = 6\n";
    let linear_entry = "controller = { preset = \"linear\" }\nuses = [\"predecessor\", \"predecessor-2\"]\np = [0.8, 0.7]\ncompensation = \"extrapolate\"\n";
    let dir = scratch("lookahead-custom");
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b) = (dir.join("custom.toml"), dir.join("linear.toml"));
    std::fs::write(&a, format!("{head}{custom}")).unwrap();
    std::fs::write(&b, format!("{head}{linear_entry}")).unwrap();
    let (ra, rb) = (
        json(&platoon(&["analyze", a.to_str().unwrap(), "--json"])),
        json(&platoon(&["analyze", b.to_str().unwrap(), "--json"])),
    );
    assert_eq!(ra["mss"], true);
    for key in ["rho_mean", "rho_second_moment", "mss"] {
        assert_eq!(ra[key], rb[key], "{key}");
    }
    for (x, y) in ra["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .zip(rb["vehicles"].as_array().unwrap())
    {
        for key in [
            "rho_mean",
            "rho_second_moment",
            "mean_zeros",
            "link_zeros",
            "stationary_mean",
            "stationary_variance",
        ] {
            assert_eq!(x[key], y[key], "vehicle {}: {key}", x["index"]);
        }
    }
    assert_eq!(ra["vehicles"][2]["preset"], "custom");
    let (pa, pb) = (dir.join("pa"), dir.join("pb"));
    for (f, out) in [(&a, &pa), (&b, &pb)] {
        let o = platoon(&[
            "predict",
            f.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    assert_eq!(
        std::fs::read(pa.join("prediction.csv")).unwrap(),
        std::fs::read(pb.join("prediction.csv")).unwrap()
    );
    // A link whose D takes 2 signals where its sender sends 3.
    let bad = format!("{head}{custom}").replacen(
        &format!("d = {}", m(&v.links[1].d)),
        "d = [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]",
        1,
    );
    assert_ne!(bad, format!("{head}{custom}"));
    let c = dir.join("bad.toml");
    std::fs::write(&c, bad).unwrap();
    let o = platoon(&["analyze", c.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("vehicles[1].loop"), "{err}");
}

/// A memoryless chain (`p_good_to_bad + p_bad_to_good = 1`) is the Bernoulli channel at its
/// marginal rate, in `analyze`'s figures of the shipped bursty file (the lifted per-mode loops
/// and the bursty radii on one side, the paper-style Bernoulli loops on the other): the same
/// radii, mean string gains (the lifted loops' mean gains were once all infinite, from the
/// lifted loops' own conditions) and stationary variances, to 1e-9 of their size (both sides
/// are round-off of the same sums in other orders, measured ~1e-14). The file's own bursts
/// have finite mean gains too.
#[test]
fn a_memoryless_chain_analyses_as_bernoulli_links() {
    let bursty = root().join("sumo_scenarios/lookahead/linear-predecessor-leader-bursts.toml");
    let text = std::fs::read_to_string(&bursty).unwrap();
    let dir = scratch("lookahead-memoryless");
    let memoryless = text
        .replace("p_good_to_bad = 0.025", "p_good_to_bad = 0.2")
        .replace("p_bad_to_good = 0.1", "p_bad_to_good = 0.8");
    // π_bad = 0.2 either way: every link arrives with 0.8 × 0.98 + 0.2 × 0.1 = 0.804.
    let a = text.find("[channels]").unwrap();
    let b = text.find("[expect]").unwrap();
    let bernoulli = format!(
        "{}[channels]\nmodel = \"independent\"\nseed = 1\n\n{}",
        &text[..a],
        &text[b..]
    )
    .replace(
        "engine_lag = 0.5\n",
        "engine_lag = 0.5\np = [0.804, 0.804]\n",
    );
    let (m, bern) = (dir.join("memoryless.toml"), dir.join("bernoulli.toml"));
    std::fs::write(&m, memoryless).unwrap();
    std::fs::write(&bern, bernoulli).unwrap();
    let (m, b, own) = (analyze_json(&m), analyze_json(&bern), analyze_json(&bursty));
    let close = |x: &serde_json::Value, y: &serde_json::Value, what: &str| {
        let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
        assert!(
            (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1e-12),
            "{what}: {x} against {y}"
        );
    };
    close(&m["rho_mean"], &b["rho_mean"], "rho_mean");
    close(
        &m["rho_second_moment"],
        &b["rho_second_moment"],
        "rho_second_moment",
    );
    let vehicles = |r: &serde_json::Value| r["vehicles"].as_array().unwrap().clone();
    for (i, (x, y)) in vehicles(&m).iter().zip(&vehicles(&b)).enumerate() {
        close(
            &x["stationary_variance"],
            &y["stationary_variance"],
            &format!("vehicle {} stationary variance", i + 1),
        );
    }
    let gains = |r: &serde_json::Value| {
        r["string_stability"]["vehicles"]
            .as_array()
            .unwrap()
            .clone()
    };
    for (i, (x, y)) in gains(&m).iter().zip(&gains(&b)).enumerate() {
        close(
            &x["mean_gain"],
            &y["mean_gain"],
            &format!("vehicle {} mean gain", i + 1),
        );
        close(
            &x["ideal_gain"],
            &y["ideal_gain"],
            &format!("vehicle {} ideal gain", i + 1),
        );
    }
    // A follower's speed follows the leader's, so its gain at ω = 0 is 1 and every peak is at
    // least 1, up to the round-off of the responses (measured 3e-15).
    for v in gains(&own) {
        let g = v["mean_gain"].as_f64().unwrap();
        assert!(g.is_finite() && g >= 1.0 - 1e-12, "{v}");
    }
}

/// The stationary variances over bursty links on a prefix: `linear-two-predecessors-hold.toml`
/// (held positions: the stationary variances are not zero) over a Gilbert–Elliott chain per
/// link, with 3 and with 8 followers. The 8 followers' 15 links have 2^15 joint states, beyond
/// the default 5 s budget, so `analyze` computes the leading followers that fit, says which are
/// left out, and gives the same values as the 3-follower file for the followers both have (a
/// follower's stationary variance depends on nothing behind it), to 1e-7 of their size: each is
/// the stopping rule's 1e-9 from the limit. (The prefix once took the whole platoon's chains,
/// and panicked.)
#[test]
fn bursty_stationary_variances_stop_at_the_budget() {
    let text = std::fs::read_to_string(
        root().join("sumo_scenarios/lookahead/linear-two-predecessors-hold.toml"),
    )
    .unwrap();
    let a = text.find("[channels]").unwrap();
    let bursty = format!(
        "{}[channels]\nmodel = \"gilbert-elliott\"\np_good_to_bad = 0.025\np_bad_to_good = 0.1\nloss_good = 0.02\nloss_bad = 0.9\nseed = 1\n",
        &text[..a]
    )
    .replace("p = [0.8, 0.7]\n", "");
    assert!(!bursty.contains("p = ["), "the rates come from the chains");
    let dir = scratch("lookahead-bursty-stationary");
    let file = |count: usize| {
        let f = dir.join(format!("hold-bursty-{count}.toml"));
        std::fs::write(&f, bursty.replace("count = 7", &format!("count = {count}"))).unwrap();
        analyze_json(&f)
    };
    let (short, long) = (file(3), file(8));
    let var = |r: &serde_json::Value| -> Vec<Option<f64>> {
        r["vehicles"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v["stationary_variance"].as_f64())
            .collect()
    };
    let (vs, vl) = (var(&short), var(&long));
    assert!(vs.iter().all(Option::is_some), "{vs:?}");
    assert!(
        vs[1].unwrap() > 1.0,
        "held positions leave a variance: {vs:?}"
    );
    let k = vl.iter().take_while(|v| v.is_some()).count();
    assert!((2..8).contains(&k), "{vl:?}");
    assert!(vl[k..].iter().all(Option::is_none), "{vl:?}");
    for i in 0..k.min(3) {
        let (x, y) = (vl[i].unwrap(), vs[i].unwrap());
        assert!(
            (x - y).abs() <= 1e-7 * x.abs().max(y.abs()).max(1e-12),
            "vehicle {}: {x} against {y}",
            i + 1
        );
    }
    let note = long["stationary_limit"].as_str().unwrap();
    assert!(
        note.contains(&format!("vehicles {}..8", k + 1)) && note.contains("time budget"),
        "{note}"
    );
}
