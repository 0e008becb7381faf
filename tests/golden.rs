//! The shipped scenarios' outputs, bit for bit: every `sumo_scenarios/**/*.toml` through
//! `analyze --json`, `predict` and `simulate --runs 200 --keep-trajectories 3`, each output
//! file's SHA-256 against `tests/golden/outputs.sha256`.
//!
//! This guards the promise that a change which adds to the model (issue 35's look-ahead
//! topologies and presets) leaves every existing file's numbers as they were. The numbers
//! themselves are checked elsewhere, against independent computations (the dense Kronecker
//! reference, Monte Carlo, the paper's verdicts); this test only says that they did not move.
//! A change that moves them on purpose records the digests again with
//! `PLATOON_GOLDEN=record cargo test --release -p platoon-cli --test tests golden`, and its
//! commit says why (docs/testing.md). `report.html` is left out: its SVG text depends on the
//! fonts of the machine.

use crate::common::{platoon, root, scratch};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const MANIFEST: &str = "tests/golden/outputs.sha256";

/// Every scenario file below `sumo_scenarios/`, sorted, relative to the project root.
fn scenarios() -> Vec<String> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "toml") {
                out.push(p);
            }
        }
    }
    let root = root();
    let mut all = Vec::new();
    walk(&root.join("sumo_scenarios"), &mut all);
    let mut names: Vec<String> = all
        .iter()
        .map(|p| p.strip_prefix(&root).unwrap().display().to_string())
        .collect();
    names.sort();
    names
}

fn digest(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// `scenario/what -> digest` for every output; a command that refuses the scenario (an
/// external channel, a scene's route) is recorded as its exit code.
fn outputs() -> BTreeMap<String, String> {
    let dir = scratch("golden");
    let mut m = BTreeMap::new();
    for (n, s) in scenarios().iter().enumerate() {
        let a = platoon(&["analyze", s, "--json"]);
        match a.status.code() {
            Some(0) => m.insert(format!("{s}/analyze.json"), digest(&a.stdout)),
            c => m.insert(format!("{s}/analyze"), format!("exit {c:?}")),
        };
        let runs: [(&str, Vec<&str>, &[&str]); 2] = [
            ("predict", vec![], &["prediction.csv", "prediction.json"]),
            (
                "simulate",
                vec!["--runs", "200", "--keep-trajectories", "3"],
                &[
                    "stats.csv",
                    "summary.json",
                    "analysis.json",
                    "trajectories.csv",
                ],
            ),
        ];
        for (verb, args, files) in runs {
            let out = dir.join(format!("{n:03}-{verb}"));
            let o = out.to_str().unwrap();
            let mut all = vec![verb, s.as_str()];
            all.extend(&args);
            all.extend(["--out", o]);
            let r = platoon(&all);
            if r.status.code() != Some(0) {
                m.insert(format!("{s}/{verb}"), format!("exit {:?}", r.status.code()));
                continue;
            }
            for f in files {
                let bytes = std::fs::read(out.join(f))
                    .unwrap_or_else(|e| panic!("{s}: {verb} wrote no {f}: {e}"));
                m.insert(format!("{s}/{verb}/{f}"), digest(&bytes));
            }
        }
    }
    m
}

#[test]
fn the_shipped_scenarios_give_the_recorded_outputs() {
    let got = outputs();
    let text: String = got.iter().map(|(k, v)| format!("{v}  {k}\n")).collect();
    let path = root().join(MANIFEST);
    if std::env::var("PLATOON_GOLDEN").as_deref() == Ok("record") {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &text).unwrap();
        eprintln!("recorded {} digests in {}", got.len(), path.display());
        return;
    }
    let want: BTreeMap<String, String> = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| {
            let (v, k) = l.split_once("  ").expect("digest  name");
            (k.to_string(), v.to_string())
        })
        .collect();
    let mut moved = Vec::new();
    for k in got.keys().chain(want.keys()) {
        if got.get(k) != want.get(k) && !moved.contains(k) {
            moved.push(k.clone());
        }
    }
    assert!(
        moved.is_empty(),
        "{} outputs differ from {MANIFEST} (recorded, or new, or gone):\n  {}\nIf the change is meant to move them, record them again (PLATOON_GOLDEN=record, see tests/golden.rs) and say why in the commit.",
        moved.len(),
        moved.join("\n  ")
    );
    // Not vacuous: every analysable scenario is in it, each with its files.
    assert!(got.keys().filter(|k| k.ends_with("/stats.csv")).count() >= 30);
}
