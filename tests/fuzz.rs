//! A bounded fuzz of the input path: a few hundred mutants of the committed scenario files
//! (numbers replaced by extreme values, counts and horizons made huge, lines deleted or
//! doubled, bytes flipped) run through `analyze`, `predict` and `simulate` under an address
//! space limit. Each must end with exit 0, or with exit 2 and a message that says what is
//! wrong; never a signal (an abort, the OOM killer), a panic, or a timeout, and never a
//! half-written file.
//!
//! The mutants are drawn from a fixed seed, so a failure reproduces; the failing file is
//! left in the scratch folder and named in the message. The budgets are lowered
//! (`PLATOON_MEMORY=1G`, `PLATOON_TIME=1s`, `--stationary` as by default, 5 s) and the limit
//! is 6 GB of address space, so that a budget that does not hold shows as an abort here
//! rather than on a user's machine; with these budgets every command ends within seconds.

use crate::common::{root, scratch, Lcg};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

/// The committed scenarios the mutants start from: the paper's, the checks', and the
/// look-ahead files (Plexe's presets and the linear controller's topologies, about a third of
/// the mutants; these three commands do not read their SUMO scenes). The road scenes need
/// SUMO for anything but `analyze`, and their SUMO files are covered by the co-simulation
/// tests.
fn seeds() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for dir in [
        "sumo_scenarios/paper",
        "sumo_scenarios/checks",
        "sumo_scenarios/plexe",
        "sumo_scenarios/lookahead",
    ] {
        for e in std::fs::read_dir(root().join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}

const EXTREMES: [&str; 14] = [
    "0",
    "-1",
    "1e308",
    "-1e308",
    "1e-308",
    "nan",
    "inf",
    "3.5",
    "\"x\"",
    "[]",
    "200000",
    "10000000",
    "1e15",
    "0.999999999999",
];

/// One mutant of `text`.
fn mutate(text: &str, rng: &mut Lcg) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let pick = |rng: &mut Lcg| rng.below(lines.len());
    let set = |key: &str, value: &str| -> String {
        let mut done = false;
        let out: Vec<String> = lines
            .iter()
            .map(|l| {
                if !done && l.trim_start().starts_with(&format!("{key} =")) {
                    done = true;
                    format!("{key} = {value}")
                } else {
                    l.to_string()
                }
            })
            .collect();
        if done {
            out.join("\n")
        } else {
            format!("{key} = {value}\n{text}")
        }
    };
    match rng.below(8) {
        // Huge, tiny or wrong horizons.
        0 => set(
            "steps",
            ["0", "1", "100000000", "1000000000", "1e9", "-5", "5000"][rng.below(7)],
        ),
        // Long platoons: the budgets' cases.
        1 => {
            let count = ["3000", "200001", "1000000", "0", "-3"][rng.below(5)];
            if text.contains("count = ") {
                set("count", count)
            } else {
                text.replacen("[[vehicles]]", &format!("[[vehicles]]\ncount = {count}"), 1)
            }
        }
        // A number somewhere replaced by an extreme value.
        2 | 3 => {
            let numbered: Vec<usize> = (0..lines.len())
                .filter(|&i| {
                    lines[i].contains(" = ") && lines[i].bytes().any(|b| b.is_ascii_digit())
                })
                .collect();
            if numbered.is_empty() {
                return text.to_string();
            }
            let i = numbered[rng.below(numbered.len())];
            let (key, _) = lines[i].split_once(" = ").unwrap();
            let value = EXTREMES[rng.below(EXTREMES.len())];
            let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
            out[i] = format!("{key} = {value}");
            out.join("\n")
        }
        // A line deleted.
        4 => {
            let i = pick(rng);
            let mut out = lines.clone();
            out.remove(i);
            out.join("\n")
        }
        // A line doubled (a duplicate key or table).
        5 => {
            let i = pick(rng);
            let mut out = lines.clone();
            out.insert(i, lines[i]);
            out.join("\n")
        }
        // A byte flipped.
        6 => {
            let mut bytes = text.as_bytes().to_vec();
            let i = rng.below(bytes.len());
            bytes[i] ^= 1 << rng.below(8);
            String::from_utf8_lossy(&bytes).into_owned()
        }
        // Truncated.
        _ => text[..text.len() * rng.below(100) / 100].to_string(),
    }
}

/// Whether one command on one mutant answered (exit 0) or refused clearly (exit 2), or what
/// went wrong.
fn run_one(file: &Path, verb: &str, out: &Path) -> Result<bool, String> {
    let _ = std::fs::remove_dir_all(out);
    let mut args: Vec<String> = vec![verb.into(), file.display().to_string()];
    match verb {
        "predict" => args.extend(["--out".into(), out.display().to_string()]),
        "simulate" => args.extend([
            "--runs".into(),
            "4".into(),
            "--out".into(),
            out.display().to_string(),
        ]),
        _ => {}
    }
    // 6 GB of address space: the budgets (1 GB) hold with room for the threads' stacks
    // and the allocator's arenas, an estimate that is off by a large factor does not.
    let mut child = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 6000000 && exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_platoon"))
        .args(&args)
        .env("PLATOON_MEMORY", "1G")
        .env("PLATOON_TIME", "1s")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    let deadline = started + Duration::from_secs(60);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!("{verb}: still running after 60 s"));
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    if started.elapsed() > Duration::from_secs(2) {
        eprintln!(
            "slow: {verb} {} took {:.1?}",
            file.display(),
            started.elapsed()
        );
    }
    let mut err = String::new();
    use std::io::Read;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let partial = std::fs::read_dir(out).ok().and_then(|d| {
        d.filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .find(|n| n.ends_with(".partial"))
    });
    match status.code() {
        _ if err.contains("panicked") => Err(format!("{verb}: panicked: {err}")),
        _ if partial.is_some() => Err(format!("{verb}: left {partial:?} behind")),
        Some(0) => Ok(true),
        Some(2) if err.contains("error: ") => Ok(false),
        Some(2) => Err(format!("{verb}: exit 2 without a message: {err:?}")),
        code => Err(format!("{verb}: exit {code:?} (signal if None): {err}")),
    }
}

/// 240 mutants (a fixed seed), each through the three commands, two at a time.
#[test]
fn mutated_scenarios_get_an_answer_or_a_clear_error() {
    const MUTANTS: usize = 240;
    let dir = scratch("fuzz");
    let seeds = seeds();
    let texts: Vec<String> = seeds
        .iter()
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    let mut rng = Lcg(20261217);
    let files: Vec<PathBuf> = (0..MUTANTS)
        .map(|m| {
            let which = rng.below(texts.len());
            let text = mutate(&texts[which], &mut rng);
            // Kept beside its origin's name, so a failure says where it came from.
            let stem = seeds[which].file_stem().unwrap().to_string_lossy();
            let file = dir.join(format!("m{m:03}-{stem}.toml"));
            std::fs::write(&file, text).unwrap();
            file
        })
        .collect();
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    let (exits, answered) = (AtomicUsize::new(0), AtomicUsize::new(0));
    std::thread::scope(|scope| {
        for worker in 0..2 {
            let (files, next, failures, dir) = (&files, &next, &failures, &dir);
            let (exits, answered) = (&exits, &answered);
            scope.spawn(move || loop {
                let m = next.fetch_add(1, Ordering::Relaxed);
                let Some(file) = files.get(m) else { break };
                for verb in ["analyze", "predict", "simulate"] {
                    let out = dir.join(format!("out-{worker}"));
                    match run_one(file, verb, &out) {
                        Ok(answer) => {
                            exits.fetch_add(1, Ordering::Relaxed);
                            answered.fetch_add(answer as usize, Ordering::Relaxed);
                        }
                        Err(why) => failures
                            .lock()
                            .unwrap()
                            .push(format!("{}: {why}", file.display())),
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert_eq!(exits.load(Ordering::Relaxed), 3 * MUTANTS);
    // Not vacuous: the mutants are not all rejected at parse time (about a third of the
    // mutations leave a valid file).
    assert!(
        answered.load(Ordering::Relaxed) > MUTANTS / 2,
        "only {} answers",
        answered.load(Ordering::Relaxed)
    );
}
