//! `platoon check`: expectations in scenario files, one line per check, exit codes 0/3/2, and
//! JUnit XML validated against the JUnit report schema by an independent reader (Python's
//! `xmlschema`).

use crate::common::{platoon, root, scratch};
use std::path::Path;
use std::process::Command;

/// Validates `xml` against `tests/fixtures/junit/junit.xsd` with Python's `xmlschema`; the
/// error text when it is not valid.
fn junit_errors(xml: &Path) -> Option<String> {
    let out = Command::new(root().join(".venv/bin/python"))
        .args([
            "-c",
            "import sys, xmlschema\n\
             s = xmlschema.XMLSchema(sys.argv[1])\n\
             errors = list(s.iter_errors(sys.argv[2]))\n\
             print('\\n'.join(str(e) for e in errors))\n\
             sys.exit(1 if errors else 0)",
            root()
                .join("tests/fixtures/junit/junit.xsd")
                .to_str()
                .unwrap(),
            xml.to_str().unwrap(),
        ])
        .output()
        .expect("the project's Python runs");
    (!out.status.success()).then(|| {
        format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// The paper's examples carry the paper's verdict, and every one holds: exit 0, one PASS line
/// per file, and a JUnit report with one suite per file that the schema accepts.
#[test]
fn the_papers_examples_pass_with_a_valid_junit_report() {
    let dir = scratch("check-paper");
    let junit = dir.join("reports/junit.xml");
    let files: Vec<String> = std::fs::read_dir(root().join("sumo_scenarios/paper"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| p.display().to_string())
        .collect();
    assert_eq!(files.len(), 20);
    let mut args = vec!["check", "--junit", junit.to_str().unwrap()];
    args.extend(files.iter().map(String::as_str));
    let out = platoon(&args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        stdout.lines().filter(|l| l.starts_with("PASS ")).count(),
        21,
        "{stdout}"
    );
    assert_eq!(stdout.lines().count(), 21, "{stdout}");
    assert_eq!(junit_errors(&junit), None);
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert_eq!(xml.matches("<testsuite ").count(), 20);
    assert!(xml.contains("tests=\"21\" failures=\"0\""), "{xml}");
    // The schema is not vacuous: the same report without a case's name is refused.
    let broken = dir.join("broken.xml");
    std::fs::write(
        &broken,
        xml.replacen("<testcase name=\"verdict\"", "<testcase", 1),
    )
    .unwrap();
    assert!(junit_errors(&broken).is_some_and(|e| e.contains("name")));
}

/// A scenario with a wrong expectation: exit 3, a FAIL line with the numbers, and a JUnit
/// failure with its message; the conclusion is checked on simulated runs, and a file without
/// [expect] is skipped, not passed.
#[test]
fn an_expectation_that_does_not_hold_fails_with_exit_code_3() {
    let dir = scratch("check-fail");
    let text = std::fs::read_to_string(root().join("sumo_scenarios/paper/to-hold.toml")).unwrap();
    let wrong = dir.join("wrong.toml");
    std::fs::write(
        &wrong,
        text.replace(
            "verdict = \"mss\"",
            "verdict = \"not-mss\"\nconclusion = \"rejected\"\nstring_stable = true",
        ),
    )
    .unwrap();
    let plain = dir.join("plain.toml");
    std::fs::write(&plain, text.split("[expect]").next().unwrap()).unwrap();
    let right = dir.join("right.toml");
    std::fs::write(
        &right,
        text.replace(
            "verdict = \"mss\"",
            "verdict = \"mss\"\nconclusion = \"confirmed\"",
        ),
    )
    .unwrap();
    let junit = dir.join("junit.xml");
    let out = platoon(&[
        "check",
        wrong.to_str().unwrap(),
        plain.to_str().unwrap(),
        right.to_str().unwrap(),
        "--runs",
        "400",
        "--junit",
        junit.to_str().unwrap(),
        "--out",
        dir.join("runs").to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(3),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = |prefix: &str| {
        stdout
            .lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no line {prefix}: {stdout}"))
            .to_string()
    };
    let verdict = line(&format!("FAIL {} verdict", wrong.display()));
    assert!(
        verdict.contains("expected not-mss, got mss") && verdict.contains("rho(A) = 0.85406"),
        "{verdict}"
    );
    let conclusion = line(&format!("FAIL {} conclusion", wrong.display()));
    assert!(
        conclusion.contains("expected rejected, got confirmed") && conclusion.contains("p = "),
        "{conclusion}"
    );
    let string = line(&format!("FAIL {} string_stable", wrong.display()));
    assert!(
        string.contains("expected string_stable = true, got false")
            && string.contains("largest ||T_i|| = 1.0006"),
        "{string}"
    );
    assert!(line(&format!("SKIP {} expect", plain.display())).contains("no [expect] table"));
    assert!(line(&format!("PASS {} conclusion", right.display())).contains("400 Monte-Carlo runs"));
    assert!(dir.join("runs/right/summary.json").exists());
    assert_eq!(junit_errors(&junit), None);
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(xml.contains("tests=\"6\" failures=\"3\""), "{xml}");
    assert_eq!(xml.matches("<failure ").count(), 3, "{xml}");
    assert_eq!(xml.matches("<skipped").count(), 1, "{xml}");
    assert!(xml.contains("message=\"expected not-mss, got mss"), "{xml}");
}

/// Bad input is exit 2 with the field named, before anything runs or is written.
#[test]
fn a_bad_expect_table_is_bad_input_and_nothing_is_written() {
    let dir = scratch("check-bad");
    let text = std::fs::read_to_string(root().join("sumo_scenarios/paper/to-hold.toml")).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        text.replace("verdict = \"mss\"", "verdict = \"stable\""),
    )
    .unwrap();
    let junit = dir.join("junit.xml");
    let good = root().join("sumo_scenarios/paper/to-zero.toml");
    let out = platoon(&[
        "check",
        good.to_str().unwrap(),
        bad.to_str().unwrap(),
        "--junit",
        junit.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("expect.verdict") && stderr.contains("\"not-mss\""),
        "{stderr}"
    );
    assert!(
        out.stdout.is_empty(),
        "nothing ran: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(!junit.exists());
}

/// `--cosim`: the conclusion is checked on SUMO runs (real SUMO and Zenoh), here 30 runs of the
/// straight road, which the calibrated test calls inconclusive at that count.
#[test]
fn a_conclusion_is_checked_on_co_simulated_runs() {
    let dir = scratch("check-cosim");
    let text = std::fs::read_to_string(root().join("sumo_scenarios/straight/straight.toml"))
        .unwrap()
        .replace(
            "net = \"straight.net.xml\"",
            &format!(
                "net = {:?}",
                root()
                    .join("sumo_scenarios/straight/straight.net.xml")
                    .display()
                    .to_string()
            ),
        );
    let file = dir.join("straight.toml");
    std::fs::write(
        &file,
        text + "\n[expect]\nverdict = \"mss\"\nconclusion = \"inconclusive\"\n",
    )
    .unwrap();
    let out = platoon(&[
        "check",
        file.to_str().unwrap(),
        "--runs",
        "30",
        "--cosim",
        "--out",
        dir.join("runs").to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("conclusion: expected inconclusive, got inconclusive")
            && stdout.contains("30 SUMO runs"),
        "{stdout}"
    );
    assert!(dir.join("runs/straight/cosim.mcap").exists());
}
