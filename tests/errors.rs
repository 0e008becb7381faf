//! Bad input gets exit code 2 and a message that names the file, the line and the field.

use crate::common::{platoon, scratch};

fn run_bad(name: &str, text: &str) -> String {
    let dir = scratch(&format!("errors-{name}"));
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, text).unwrap();
    let out = platoon(&["analyze", file.to_str().unwrap()]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{name}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.stdout.is_empty(), "{name}: nothing on stdout");
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        err.contains(file.to_str().unwrap()),
        "{name}: names the file: {err}"
    );
    err
}

const BASE: &str = r#"name = "bad"
step_length = 1.0
steps = 10
[leader]
speed = 35.0
[[vehicles]]
plant = { zeros = [], poles = [1.0], gain = 1.0 }
controller = { zeros = [0.0, 0.88], poles = [1.0, -0.79, 0.8], gain = 0.27 }
headway = 4.0
strategy = "hold-error-and-control"
p = 0.9
"#;

#[test]
fn bad_scenarios_name_file_line_and_field() {
    let cases = [
        (
            "p-range",
            BASE.replace("p = 0.9", "p = 1.2"),
            "vehicles[0].p",
            ":11:",
        ),
        (
            "strategy",
            BASE.replace("hold-error-and-control", "wait-and-see"),
            "vehicles[0].strategy",
            ":10:",
        ),
        (
            "no-integrator",
            BASE.replace("poles = [1.0], gain = 1.0", "poles = [0.9], gain = 1.0"),
            "vehicles[0].plant",
            ":7:",
        ),
        (
            "algebraic-loop",
            BASE.replace("zeros = [0.0, 0.88]", "zeros = [0.0, 0.88, 0.5]"),
            "vehicles[0].controller",
            ":8:",
        ),
        (
            "unknown-field",
            BASE.replace("p = 0.9", "p = 0.9\ncolour = \"red\""),
            "vehicles[0].colour",
            ":12:",
        ),
        (
            "wrong-type",
            BASE.replace("steps = 10", "steps = \"ten\""),
            "steps",
            ":3:",
        ),
    ];
    for (name, text, field, line) in cases {
        let err = run_bad(name, &text);
        assert!(
            err.contains(&format!("`{field}`")),
            "{name}: names the field {field}: {err}"
        );
        assert!(err.contains(line), "{name}: names line {line}: {err}");
    }
}

#[test]
fn missing_file_is_a_clear_error() {
    let out = platoon(&["analyze", "no/such/file.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such/file.toml"));
}

/// The corpus of invalid scenarios, `tests/invalid/*.toml`: each file says what is wrong with
/// it and which field (and line) the error must name (`# expect: field = F, line = L`).
/// `analyze` exits with 2 and names the file, the field and the line, with nothing on
/// standard output; `simulate` (and `cosim` for the SUMO cases) exit with 2 too and leave no
/// output file behind.
#[test]
fn invalid_corpus() {
    let dir = crate::common::root().join("tests/invalid");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 30, "{} files", files.len());
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let expect = text
            .lines()
            .find_map(|l| l.strip_prefix("# expect: field = "))
            .unwrap_or_else(|| panic!("{}: no '# expect:' line", file.display()));
        let (field, line) = match expect.split_once(", line = ") {
            Some((f, l)) => (f, Some(l)),
            None => (expect, None),
        };
        let name = file.file_stem().unwrap().to_str().unwrap();
        let path = file.to_str().unwrap();
        let out = platoon(&["analyze", path]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(out.stdout.is_empty(), "{name}: nothing on stdout");
        assert!(err.contains(path), "{name}: names the file: {err}");
        assert!(
            err.contains(&format!("`{field}`")),
            "{name}: names `{field}`: {err}"
        );
        if let Some(l) = line {
            assert!(
                err.contains(&format!("{path}:{l}:")),
                "{name}: names line {l}: {err}"
            );
        }
        assert!(!err.contains("panicked"), "{name}: {err}");
        let mut verbs = vec!["simulate"];
        if name.starts_with("sumo-") {
            verbs.push("cosim");
        }
        for verb in verbs {
            let out_dir = scratch(&format!("invalid-{name}-{verb}"));
            let o = platoon(&[
                verb,
                path,
                "--runs",
                "10",
                "--out",
                out_dir.to_str().unwrap(),
            ]);
            assert_eq!(
                o.status.code(),
                Some(2),
                "{name} {verb}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let left: Vec<_> = std::fs::read_dir(&out_dir)
                .map_or(vec![], |d| d.map(|e| e.unwrap().file_name()).collect());
            assert!(left.is_empty(), "{name} {verb}: wrote {left:?}");
        }
    }
}
