//! Docs that cannot rot: every relative link of README.md and docs/ resolves (files, and
//! headings where a link names one), every command of the README's tour runs and prints what
//! the README shows, and the CI recipes of docs/ci.md run.

use crate::common::{root, scratch};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The Markdown files the links are checked in: README.md, ARCHITECTURE.md and docs/**.
fn markdown_files() -> Vec<PathBuf> {
    let mut out = vec![root().join("README.md"), root().join("ARCHITECTURE.md")];
    let mut stack = vec![root().join("docs")];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "md") {
                out.push(p);
            }
        }
    }
    out
}

/// `[label](target)` targets of a Markdown text, outside code blocks and code spans, and the
/// `src="…"` of its HTML images.
fn link_targets(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        // Code spans hold no links.
        let mut plain = String::new();
        for (i, part) in line.split('`').enumerate() {
            if i % 2 == 0 {
                plain.push_str(part);
            }
        }
        let mut rest = plain.as_str();
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            let end = after.find(')').unwrap_or(after.len());
            out.push(after[..end].trim().to_string());
            rest = &after[end..];
        }
        let mut rest = plain.as_str();
        while let Some(at) = rest.find("src=\"") {
            let after = &rest[at + 5..];
            let end = after.find('"').unwrap_or(after.len());
            out.push(after[..end].to_string());
            rest = &after[end..];
        }
    }
    out
}

/// GitHub's anchor of a heading: lower case, punctuation but `-` and `_` dropped, spaces to
/// hyphens.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == '-' || *c == '_' || *c == ' ')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

fn anchors(text: &str) -> Vec<String> {
    let mut fenced = false;
    text.lines()
        .filter(|l| {
            if l.trim_start().starts_with("```") {
                fenced = !fenced;
            }
            !fenced && l.starts_with('#')
        })
        .map(|l| slug(l.trim_start_matches('#')))
        .collect()
}

/// Every relative link of the docs names a file that exists, and a heading of it that
/// exists where it names one. Not vacuous: the README alone has dozens of links, and a
/// broken one is reported with its file.
#[test]
fn every_relative_link_resolves() {
    let mut checked = 0;
    let mut broken = Vec::new();
    for file in markdown_files() {
        let text = std::fs::read_to_string(&file).unwrap();
        for target in link_targets(&text) {
            if target.contains("://") || target.starts_with("mailto:") || target.is_empty() {
                continue;
            }
            let (path, anchor) = match target.split_once('#') {
                Some((p, a)) => (p, Some(a)),
                None => (target.as_str(), None),
            };
            let resolved: PathBuf = if path.is_empty() {
                file.clone()
            } else {
                file.parent().unwrap().join(path)
            };
            checked += 1;
            if !resolved.exists() {
                broken.push(format!("{}: {target} (no such file)", file.display()));
                continue;
            }
            if let Some(a) = anchor {
                if resolved.extension().is_some_and(|x| x == "md") {
                    let t = std::fs::read_to_string(&resolved).unwrap();
                    if !anchors(&t).iter().any(|h| h == a) {
                        broken.push(format!("{}: {target} (no such heading)", file.display()));
                    }
                }
            }
        }
    }
    assert!(checked > 50, "only {checked} links found");
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

/// The commands of the README's tour: each `$ platoon …` line of its code blocks with the
/// output lines the README shows under it (up to a line `...` or the block's end), and each
/// `platoon …` line of its `sh` blocks (continuations joined). What a command prints is
/// compared with its stdout and stderr together, as a terminal shows them.
fn tour() -> Vec<(String, Vec<String>)> {
    let text = std::fs::read_to_string(root().join("README.md")).unwrap();
    let tour = text
        .split("## A five-minute tour")
        .nth(1)
        .expect("the README has its tour")
        .split("\n## ")
        .next()
        .unwrap();
    let mut out: Vec<(String, Vec<String>)> = Vec::new();
    let mut fenced = false;
    let mut shown = false;
    let mut pending = String::new();
    for line in tour.lines() {
        if line.starts_with("```") {
            fenced = !fenced;
            shown = false;
            continue;
        }
        if !fenced {
            continue;
        }
        if let Some(cmd) = line.strip_prefix("$ ") {
            out.push((cmd.to_string(), Vec::new()));
            shown = true;
        } else if shown {
            if line.trim() == "..." {
                shown = false;
            } else if let Some(last) = out.last_mut() {
                last.1.push(line.to_string());
            }
        } else if line.starts_with("platoon ") || !pending.is_empty() {
            pending.push_str(line.trim_end_matches('\\').trim());
            pending.push(' ');
            if !line.ends_with('\\') {
                out.push((pending.trim().to_string(), Vec::new()));
                pending.clear();
            }
        }
    }
    out
}

/// Throughputs change from run to run: `<x> M vehicle-steps/s` is compared without its
/// number. Every other figure (radii, coverages, verdicts) must be the README's exactly.
fn steady(line: &str) -> String {
    let words: Vec<&str> = line.split(' ').collect();
    (0..words.len())
        .map(|i| {
            let throughput = words.get(i + 1) == Some(&"M")
                && words
                    .get(i + 2)
                    .is_some_and(|w| w.starts_with("vehicle-steps/s"));
            if throughput {
                "#"
            } else {
                words[i]
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// Every command of the README's tour runs from the repository root and succeeds, with its
/// `out/` folders sent to a scratch folder, and prints every line the README shows under it
/// (figures that vary from run to run, the throughputs, are compared as words). The analyze
/// output and the verdicts are the paper's, so the README cannot drift from the tool.
#[test]
fn the_readme_tour_runs_and_prints_what_it_shows() {
    let dir = scratch("readme-tour");
    let bin = env!("CARGO_BIN_EXE_platoon");
    let commands = tour();
    let names: Vec<&str> = commands
        .iter()
        .filter_map(|(c, _)| c.split_whitespace().nth(1))
        .collect();
    for verb in [
        "analyze", "predict", "simulate", "cosim", "check", "sweep", "bench",
    ] {
        assert!(
            names.contains(&verb),
            "the tour has no `platoon {verb}`: {names:?}"
        );
    }
    let out = format!("{}/", dir.display());
    for (cmd, shown) in &commands {
        let line = cmd
            .replacen("platoon ", &format!("{bin} "), 1)
            .replace("out/", &out);
        let run = Command::new("bash")
            .args(["-c", &line])
            .current_dir(root())
            .output()
            .unwrap();
        // What the user sees: the results on stdout, the "wrote …" lines on stderr.
        let stdout = format!(
            "{}{}",
            String::from_utf8_lossy(&run.stdout),
            String::from_utf8_lossy(&run.stderr)
        );
        assert!(run.status.success(), "{cmd}: {stdout}");
        let got: Vec<String> = stdout.lines().map(steady).collect();
        for want in shown {
            let want = steady(&want.replace("out/", &out));
            assert!(
                got.contains(&want),
                "{cmd}: the README shows\n  {want}\nwhich it did not print:\n{stdout}"
            );
        }
    }
}

/// The README tour's Python: each `python` block runs in the project's `.venv` (where
/// `tools/setup-python-api.sh` built `import platoon`), and prints what its `# comments` show after
/// each `print(...)`, in order.
#[test]
fn the_readme_tour_python_runs_and_prints_what_it_shows() {
    let text = std::fs::read_to_string(root().join("README.md")).unwrap();
    let blocks: Vec<&str> = text
        .split("```python\n")
        .skip(1)
        .map(|b| b.split("```").next().unwrap())
        .collect();
    assert!(!blocks.is_empty(), "the README's tour has Python");
    for code in blocks {
        let run = Command::new(crate::common::python())
            .args(["-c", code])
            .current_dir(root())
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&run.stdout);
        assert!(
            run.status.success(),
            "{code}\n{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let shown: Vec<&str> = code
            .lines()
            .filter(|l| l.starts_with("print("))
            .filter_map(|l| l.split_once("# ").map(|(_, c)| c.trim()))
            .collect();
        let printed: Vec<&str> = out.lines().map(str::trim).collect();
        assert_eq!(printed, shown, "{code}");
    }
}

/// The shell commands of the CI recipes in docs/ci.md: GitHub's `run: |` blocks and GitLab's
/// `script:` list, in order, and the `SCENARIOS` each sets.
fn recipes() -> Vec<(String, String, Vec<String>)> {
    let text = std::fs::read_to_string(root().join("docs/ci.md")).unwrap();
    let mut out = Vec::new();
    for (i, block) in text.split("```yaml").skip(1).enumerate() {
        let yaml = block.split("```").next().unwrap();
        let scenarios = yaml
            .lines()
            .find_map(|l| l.trim().strip_prefix("SCENARIOS: "))
            .expect("the recipe sets SCENARIOS")
            .to_string();
        let mut cmds = Vec::new();
        let mut run_indent: Option<usize> = None;
        let mut script = false;
        for l in yaml.lines() {
            let indent = l.len() - l.trim_start().len();
            if let Some(ri) = run_indent {
                if indent > ri && !l.trim().is_empty() {
                    cmds.push(l.trim().to_string());
                    continue;
                }
                run_indent = None;
            }
            if script {
                if let Some(c) = l.trim().strip_prefix("- ") {
                    if indent >= 4 {
                        cmds.push(c.to_string());
                        continue;
                    }
                }
                script = false;
            }
            if l.trim() == "run: |" {
                run_indent = Some(indent);
            } else if l.trim() == "script:" {
                script = true;
            }
        }
        let name = if i == 0 {
            "GitHub Actions"
        } else {
            "GitLab CI"
        };
        out.push((name.to_string(), scenarios, cmds));
    }
    out
}

/// Both recipes run: their commands in order (`bash -e`), with their `SCENARIOS`, from the
/// repository root (docs/ci.md says why not a copy), `out/ci` sent to a scratch folder, and
/// `cargo build --release` taken as done (this test runs the binary `cargo test` built with
/// that profile; a nested cargo would wait on the lock of the build this test is part of).
/// Then the JUnit report must exist and report no failure, for the same number of scenarios
/// as the glob names.
#[test]
fn the_ci_recipes_run() {
    let recipes = recipes();
    assert_eq!(
        recipes.len(),
        2,
        "docs/ci.md has a GitHub and a GitLab recipe"
    );
    for (name, scenarios, cmds) in recipes {
        assert!(
            cmds.iter().any(|c| c.contains("tools/setup-venv.sh"))
                && cmds.iter().any(|c| c.contains("platoon check")),
            "{name}: {cmds:?}"
        );
        let dir = scratch(&format!("ci-recipe-{}", name.replace(' ', "-")));
        let bin = env!("CARGO_BIN_EXE_platoon");
        let script: Vec<String> = cmds
            .iter()
            .filter(|c| c.trim() != "cargo build --release")
            .map(|c| {
                c.replace("target/release/platoon", bin)
                    .replace("out/ci", dir.to_str().unwrap())
            })
            .collect();
        let run = Command::new("bash")
            .args(["-e", "-c", &script.join("\n")])
            .env("SCENARIOS", &scenarios)
            .current_dir(root())
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{name}: {}\n{}",
            String::from_utf8_lossy(&run.stdout),
            String::from_utf8_lossy(&run.stderr)
        );
        let junit = std::fs::read_to_string(dir.join("junit.xml")).unwrap();
        let files = glob_count(&root(), &scenarios);
        assert!(files > 0);
        assert!(
            junit.contains(&format!("tests=\"{files}\""))
                || junit.matches("<testcase").count() >= files,
            "{name}: {junit}"
        );
        assert!(junit.contains("failures=\"0\""), "{name}: {junit}");
    }
}

/// How many files a `dir/*.ext` glob names.
fn glob_count(root: &Path, pattern: &str) -> usize {
    let (dir, file) = pattern.rsplit_once('/').unwrap();
    let ext = file.strip_prefix("*.").unwrap();
    std::fs::read_dir(root.join(dir))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == ext)
        })
        .count()
}
