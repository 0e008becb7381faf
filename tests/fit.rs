//! `platoon fit` end to end: a trace drawn from a known Gilbert–Elliott chain is fitted, the
//! fitted chain's `[channels]` table is analysed as a scenario, and bad traces are refused
//! with the line or the column named and nothing written.

use crate::common::{platoon, root, scratch, Lcg};
use std::path::Path;

/// `runs` runs of links 1 and 2, `steps` beacons each, from the chain (a, b, loss_good,
/// loss_bad), in the project's `traces.csv` columns (and one more the fit reads past).
fn write_trace(path: &Path, runs: u64, steps: u64, chain: (f64, f64, f64, f64)) {
    let (a, b, eg, eb) = chain;
    let mut rng = Lcg(20261220);
    let mut text = String::from("run,step,link,received,rssi_dbm\n");
    for run in 0..runs {
        for link in 1..=2 {
            // Start in the stationary distribution, as the fit assumes.
            let mut bad = rng.uniform() < a / (a + b);
            for step in 0..steps {
                let lost = rng.uniform() < if bad { eb } else { eg };
                text.push_str(&format!("{run},{step},{link},{},-85.0\n", u8::from(!lost)));
                bad = if bad {
                    rng.uniform() >= b
                } else {
                    rng.uniform() < a
                };
            }
        }
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn a_fitted_chain_is_found_and_its_table_is_analysed() {
    let dir = scratch("fit-known-chain");
    let trace = dir.join("trace.csv");
    let truth = (0.02, 0.15, 0.03, 0.75);
    write_trace(&trace, 4, 5_000, truth);
    let out = dir.join("out");
    let run = platoon(&[
        "fit",
        trace.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        stdout.contains("2 links, 4 runs, 40000 beacons"),
        "{stdout}"
    );
    let fit: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
    let (a, b, eg, eb) = truth;
    let rate = 1.0 - (a * eb + b * eg) / (a + b);
    for g in fit["fits"].as_array().unwrap() {
        assert_eq!(g["best_by_bic"], "Gilbert–Elliott", "{g}");
        let h = &g["hidden"];
        // 20,000 beacons per link: the arrival rate's standard error is about 0.008 with
        // these bursts (about ten times the independent one), so 0.03 is under four of them.
        let got = h["arrival_rate"].as_f64().unwrap();
        assert!((got - rate).abs() < 0.03, "{got} vs {rate}: {g}");
        let loss_bad = h["loss"][1].as_f64().unwrap();
        assert!((loss_bad - eb).abs() < 0.1, "{g}");
        // The Bernoulli fit is the plain count: its interval holds the trace's own rate.
        let p = &g["bernoulli"]["p"];
        assert!(p["low"].as_f64().unwrap() <= p["estimate"].as_f64().unwrap());
    }
    // The fitted table in a scenario: the paper's two followers, their `p` left out.
    let paper = std::fs::read_to_string(
        root().join("sumo_scenarios/paper/arrival-rates-case1-p050-p050.toml"),
    )
    .unwrap();
    let table = std::fs::read_to_string(out.join("fit.toml")).unwrap();
    let head = paper
        .split("[channels]")
        .next()
        .unwrap()
        .replace("p = 0.5\n", "");
    let scenario = dir.join("fitted.toml");
    std::fs::write(&scenario, format!("{head}{table}seed = 1\n")).unwrap();
    let run = platoon(&["analyze", scenario.to_str().unwrap(), "--json"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let fitted: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(fitted["bursty"]["states"], 2, "{fitted}");
    // The same scenario with the chain that drew the trace. Its radius is 0.14 below 1, and
    // a fit within the tolerances above moves it by far less, so the verdicts agree.
    let truth_table = format!(
        "[channels]\nmodel = \"gilbert-elliott\"\np_good_to_bad = {a:?}\np_bad_to_good = {b:?}\nloss_good = {eg:?}\nloss_bad = {eb:?}\nseed = 1\n"
    );
    let truth_file = dir.join("truth.toml");
    std::fs::write(&truth_file, format!("{head}{truth_table}")).unwrap();
    let run = platoon(&["analyze", truth_file.to_str().unwrap(), "--json"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let exact: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(exact["verdict"], "mss", "{exact}");
    assert_eq!(fitted["verdict"], exact["verdict"], "{fitted}");
    let (rf, rt) = (
        fitted["rho_variance"].as_f64().unwrap(),
        exact["rho_variance"].as_f64().unwrap(),
    );
    assert!((rf - rt).abs() < 0.05, "fitted {rf}, truth {rt}");
    // Included instead of pasted (`channels.from_fit`, relative to the scenario): the same
    // analysis, to the byte.
    std::fs::copy(out.join("fit.toml"), dir.join("included-fit.toml")).unwrap();
    let included = dir.join("included.toml");
    std::fs::write(
        &included,
        format!("{head}[channels]\nfrom_fit = \"included-fit.toml\"\nseed = 1\n"),
    )
    .unwrap();
    let a = platoon(&["analyze", scenario.to_str().unwrap(), "--json"]);
    let b = platoon(&["analyze", included.to_str().unwrap(), "--json"]);
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    assert_eq!(
        a.stdout, b.stdout,
        "pasted and included tables analyse alike"
    );
    // What goes wrong names the field: another field beside from_fit, a missing file, and an
    // error inside the included table, which names that file and its line.
    for (table, field, wants) in [
        (
            "from_fit = \"included-fit.toml\"\nmodel = \"independent\"\n",
            "channels.model",
            "does not go with channels.from_fit",
        ),
        (
            "from_fit = \"no-such-fit.toml\"\n",
            "channels.from_fit",
            "cannot read",
        ),
        (
            "from_fit = \"broken-fit.toml\"\n",
            "channels.loss_bad",
            "broken-fit.toml:3:",
        ),
    ] {
        std::fs::write(
            dir.join("broken-fit.toml"),
            "[channels]\nmodel = \"gilbert-elliott\"\nloss_bad = 1.5\np_good_to_bad = 0.1\np_bad_to_good = 0.1\nloss_good = 0.0\n",
        )
        .unwrap();
        let f = dir.join("bad-include.toml");
        std::fs::write(&f, format!("{head}[channels]\n{table}")).unwrap();
        let o = platoon(&["analyze", f.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{table}: {err}");
        assert!(err.contains(&format!("`{field}`")), "{table}: {err}");
        assert!(err.contains(wants), "{table}: {err}");
    }
}

/// Each bad trace: exit 2, a message naming the line or the column, and no output files.
#[test]
fn bad_traces_are_refused_naming_the_line_or_the_column() {
    let dir = scratch("fit-bad");
    let cases = [
        ("step,link\n0,1\n", "no `received` column"),
        (
            "step,link,received\n0,1,1\n1,1,2\n",
            "line 3: `received` = \"2\"",
        ),
        (
            "step,link,received\n0,1,1\n2,1,0\n",
            "step 0 is followed by step 2 (line 3)",
        ),
        ("step,link,received\n0,0,1\n", "line 2: `link` = \"0\""),
        (
            "step,link,received\n0,1,1\n0,1,0\n",
            "link 1 at step 0 is also on line 2",
        ),
        ("step,link,received\n", "a header and no beacons"),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let trace = dir.join(format!("bad{i}.csv"));
        std::fs::write(&trace, text).unwrap();
        let out = dir.join(format!("out{i}"));
        let run = platoon(&[
            "fit",
            trace.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{text}: {err}");
        assert!(err.contains(want), "{text}: expected {want:?} in {err}");
        assert!(!out.exists(), "{text}: {} was written", out.display());
    }
    let good = dir.join("good.csv");
    std::fs::write(&good, "step,link,received\n0,1,1\n1,1,0\n").unwrap();
    for (flag, value) in [("--states", "1"), ("--confidence", "1.5")] {
        let run = platoon(&["fit", good.to_str().unwrap(), flag, value]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{flag}: {err}");
        assert!(err.contains(&format!("{flag} = {value}")), "{flag}: {err}");
    }
}

/// A link that never loses a beacon: the Bernoulli fit says p = 1, and the chains are said to
/// be unidentified (not a NaN).
#[test]
fn a_trace_without_losses_says_why_no_chain_is_fitted() {
    let dir = scratch("fit-no-loss");
    let trace = dir.join("all.csv");
    let rows: String = (0..100).map(|k| format!("{k},1,1\n")).collect();
    std::fs::write(&trace, format!("step,link,received\n{rows}")).unwrap();
    let run = platoon(&["fit", trace.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("Bernoulli p = 1.0000"), "{stdout}");
    assert!(
        stdout.contains("not fitted: Gilbert: no loss is followed by another beacon"),
        "{stdout}"
    );
    assert!(
        stdout.contains("not fitted: 2-state hidden chain"),
        "{stdout}"
    );
    assert!(!stdout.contains("NaN"), "{stdout}");
}

/// The paper's two followers on a Gilbert–Elliott channel (`channels`: the table's body), the
/// file's own `p`s and `[expect]` left out.
fn two_followers(channels: &str, steps: usize) -> String {
    let text = std::fs::read_to_string(
        root().join("sumo_scenarios/paper/arrival-rates-case1-p050-p050.toml"),
    )
    .unwrap();
    let head = &text[..text.find("[channels]").unwrap()];
    let head = head
        .lines()
        .filter(|l| !l.starts_with("p = "))
        .map(|l| match l.starts_with("steps = ") {
            true => format!("steps = {steps}\n"),
            false => format!("{l}\n"),
        })
        .collect::<String>();
    format!("{head}[channels]\n{channels}seed = 1\n")
}

/// `simulate` replays a trace. The trace of the outcomes that a Gilbert–Elliott simulation
/// drew (its kept θ) gives, in the runs it tests (the second half; the first fits the chain),
/// that simulation's trajectories byte for byte, since the dynamics are the same code and
/// only the draws are replaced. Cut from one long run into segments of `steps + 1` beacons,
/// the same trace gives the same files. The fit and the channel section are written, and
/// asking for more runs than the trace holds, or a segment longer than it, is refused.
#[test]
fn simulate_replays_a_trace_as_the_runs_that_drew_it() {
    let dir = scratch("fit-replay");
    let steps = 200;
    let ge = dir.join("ge.toml");
    std::fs::write(
        &ge,
        two_followers(
            "model = \"gilbert-elliott\"\np_good_to_bad = 0.05\np_bad_to_good = 0.3\nloss_good = 0.05\nloss_bad = 0.8\n",
            steps,
        ),
    )
    .unwrap();
    let sim = |scenario: &Path, runs: &str, out: &Path| {
        platoon(&[
            "simulate",
            scenario.to_str().unwrap(),
            "--runs",
            runs,
            "--keep-trajectories",
            runs,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let ok = |o: &std::process::Output| {
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(o.status.success(), "{err}");
        err
    };
    ok(&sim(&ge, "40", &dir.join("drawn")));
    let drawn = std::fs::read_to_string(dir.join("drawn/trajectories.csv")).unwrap();
    // run,step,vehicle,position,zeta,theta,command
    let (mut trace, mut long) = (
        String::from("run,step,link,received\n"),
        String::from("step,link,received\n"),
    );
    for line in drawn.lines().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        let (run, step): (usize, usize) = (c[0].parse().unwrap(), c[1].parse().unwrap());
        let theta = c[5].parse::<f64>().unwrap();
        trace.push_str(&format!("{run},{step},{},{theta}\n", c[2]));
        long.push_str(&format!("{},{},{theta}\n", run * (steps + 1) + step, c[2]));
    }
    std::fs::write(dir.join("trace.csv"), trace).unwrap();
    std::fs::write(dir.join("long.csv"), long).unwrap();
    let replay = |name: &str, file: &str, extra: &str, steps: usize| {
        let p = dir.join(name);
        std::fs::write(
            &p,
            two_followers(
                &format!("model = \"trace\"\nfile = \"{file}\"\n{extra}"),
                steps,
            ),
        )
        .unwrap();
        p
    };
    let by_run = replay("by-run.toml", "trace.csv", "", steps);
    let err = ok(&sim(&by_run, "40", &dir.join("by-run")));
    assert!(
        err.contains("runs 0..=39 replay trace runs 0..=39 of"),
        "{err}"
    );
    let header = drawn.lines().next().unwrap();
    let tested: Vec<&str> = std::iter::once(header)
        .chain(
            drawn
                .lines()
                .skip(1)
                .filter(|l| l.split(',').next().unwrap().parse::<usize>().unwrap() >= 20),
        )
        .collect();
    let replayed = std::fs::read_to_string(dir.join("by-run/trajectories.csv")).unwrap();
    assert_eq!(replayed.lines().count(), 20 * (steps + 1) * 2 + 1);
    assert!(
        replayed.lines().eq(tested.iter().copied()),
        "the replayed runs 20..=39 are the drawn ones"
    );
    let fit: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("by-run/fit.json")).unwrap())
            .unwrap();
    assert_eq!(
        fit["fit_runs"],
        serde_json::json!((0..20).collect::<Vec<_>>())
    );
    assert_eq!(
        fit["test_runs"],
        serde_json::json!((20..40).collect::<Vec<_>>())
    );
    let html = std::fs::read_to_string(dir.join("by-run/report.html")).unwrap();
    assert!(html.contains("The channel the chains are fitted to"));
    assert!(html.contains("no antenna distances"));
    let summary = std::fs::read_to_string(dir.join("by-run/summary.json")).unwrap();
    assert!(summary.contains("The losses are replayed"), "{summary}");

    // Tested against a calibration (the chains by-run fitted, its fit.toml): no run is fitted,
    // every one is tested, and the prediction is the same, bit for bit, as from the fit.
    let calibrated = replay(
        "calibrated.toml",
        "trace.csv",
        "calibration = \"by-run/fit.toml\"\n",
        steps,
    );
    ok(&sim(&calibrated, "40", &dir.join("calibrated")));
    let fit: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("calibrated/fit.json")).unwrap())
            .unwrap();
    assert_eq!(fit["fit_runs"], serde_json::json!([]));
    assert_eq!(
        fit["test_runs"],
        serde_json::json!((0..40).collect::<Vec<_>>())
    );
    assert!(fit["calibration"]
        .as_str()
        .unwrap()
        .ends_with("by-run/fit.toml"));
    assert_eq!(
        std::fs::read_to_string(dir.join("calibrated/trajectories.csv")).unwrap(),
        drawn,
        "every run is tested, on the outcomes it drew"
    );
    // step,vehicle,predicted_mean,predicted_variance,...
    let predicted = |d: &str| -> Vec<String> {
        std::fs::read_to_string(dir.join(d).join("stats.csv"))
            .unwrap()
            .lines()
            .map(|l| l.split(',').take(4).collect::<Vec<_>>().join(","))
            .collect()
    };
    assert_eq!(predicted("calibrated"), predicted("by-run"));
    let html = std::fs::read_to_string(dir.join("calibrated/report.html")).unwrap();
    assert!(html.contains("The prediction above is from the chains of the calibration"));

    // One long run, cut into segments (the default for a trace of one run).
    let segments = replay("segments.toml", "long.csv", "", steps);
    let err = ok(&sim(&segments, "40", &dir.join("segments")));
    assert!(
        err.contains("replay beacons 0..=200 of trace run 0, then the next 201"),
        "{err}"
    );
    // fit.toml's first line names the trace file, the rest is the fitted table.
    let body = |d: &str, f: &str| {
        let t = std::fs::read_to_string(dir.join(d).join(f)).unwrap();
        match f {
            "fit.toml" => t.lines().skip(1).collect::<Vec<_>>().join("\n"),
            _ => t,
        }
    };
    for f in ["trajectories.csv", "stats.csv", "fit.toml"] {
        assert_eq!(
            body("by-run", f),
            body("segments", f),
            "{f}: segments of one run replay as the runs"
        );
    }

    // Link 2 never delivers: no chain for it, so no verdict, and the report says why.
    let lost: String = std::fs::read_to_string(dir.join("trace.csv"))
        .unwrap()
        .lines()
        .map(|l| match l.split(',').nth(2) {
            Some("2") => format!("{},0\n", &l[..l.rfind(',').unwrap()]),
            _ => format!("{l}\n"),
        })
        .collect();
    std::fs::write(dir.join("lost.csv"), lost).unwrap();
    let lost = replay("lost.toml", "lost.csv", "", steps);
    let o = sim(&lost, "40", &dir.join("lost"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let why = "link 2 (vehicle 2 from vehicle 1) received none of its 4020 beacons in the fit runs";
    assert!(err.contains(why), "{err}");
    let html = std::fs::read_to_string(dir.join("lost/report.html")).unwrap();
    assert!(html.contains("No verdict") && html.contains(why), "{html}");
    assert!(!dir.join("lost/summary.json").exists());

    // Refused, with nothing written: more runs than segments, one run asked for 40 (the
    // trace is one run without segments), and a segment longer than the trace.
    let refused = |o: std::process::Output, want: &str, out: &str| {
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(want), "expected {want:?} in {err}");
        assert!(!dir.join(out).exists(), "{out} was written");
    };
    refused(
        sim(&segments, "41", &dir.join("r1")),
        "holds 40 segments of the scenario's steps, and --runs 41 asks for more",
        "r1",
    );
    let whole = replay("whole.toml", "long.csv", "segments = false\n", steps);
    refused(
        sim(&whole, "40", &dir.join("r2")),
        "holds 1 run, and --runs 40 asks for more",
        "r2",
    );
    let missing = replay(
        "missing.toml",
        "trace.csv",
        "calibration = \"nowhere/fit.toml\"\n",
        steps,
    );
    refused(
        sim(&missing, "40", &dir.join("r4")),
        "field `channels.calibration`: cannot read",
        "r4",
    );
    std::fs::write(
        dir.join("distance.toml"),
        "[channels]\nmodel = \"distance\"\n",
    )
    .unwrap();
    let not_a_fit = replay(
        "not-a-fit.toml",
        "trace.csv",
        "calibration = \"distance.toml\"\n",
        steps,
    );
    refused(
        sim(&not_a_fit, "40", &dir.join("r5")),
        "the calibration is a distance channel",
        "r5",
    );
    let too_long = replay("too-long.toml", "long.csv", "segments = true\n", 9000);
    refused(
        sim(&too_long, "4", &dir.join("r3")),
        "field `channels.segments`: no run of the trace holds a segment of 9001 beacons",
        "r3",
    );
}
