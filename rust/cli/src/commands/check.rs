//! `platoon check SCENARIO...`: each scenario's results against its `[expect]` table. It
//! analyses every file, and with `--runs` also simulates it (or co-simulates it with `--cosim`),
//! prints one line per check, writes JUnit XML for CI (`--junit`), and exits 3 when an
//! expectation does not hold (2 for bad input, before anything runs).

use crate::experiments::{cosim, ensemble_options, simulate, CosimArgs};
use crate::files::{bars, progress_bar_of};
use crate::InputError;
use anyhow::{Context, Result};
use platoon_scenario::{Document, LookAheadScenario, Scenario};
use quick_junit::{NonSuccessKind, Report, TestCase, TestCaseStatus, TestSuite};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Some expectation did not hold: exit code 3.
#[derive(Debug)]
pub struct ExpectationsFailed(pub usize);

impl std::fmt::Display for ExpectationsFailed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} expectation(s) did not hold", self.0)
    }
}

impl std::error::Error for ExpectationsFailed {}

/// How the files are run.
pub struct CheckOptions {
    pub runs: Option<usize>,
    /// Co-simulate instead of simulating (needs `runs`).
    pub cosim: Option<CosimArgs>,
    pub seed: Option<u64>,
    pub alpha: f64,
    pub junit: Option<PathBuf>,
    pub out: PathBuf,
}

/// One check's result.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    Pass,
    Fail,
    Skip,
}

impl Status {
    /// Pass when the expectation holds, else fail.
    fn of(holds: bool) -> Self {
        if holds {
            Status::Pass
        } else {
            Status::Fail
        }
    }
}

#[derive(Debug, Clone)]
pub struct Check {
    /// `verdict`, `conclusion`, or `expect` (no table).
    pub name: &'static str,
    pub status: Status,
    /// One line: what was expected, what came, and the numbers behind it.
    pub message: String,
    pub seconds: f64,
}

/// A file `check` reads: the paper's loops, or a look-ahead platoon of presets.
enum Item {
    Paper(Box<Scenario>),
    LookAhead(Box<LookAheadScenario>),
}

impl Item {
    fn path(&self) -> &Path {
        match self {
            Item::Paper(s) => &s.path,
            Item::LookAhead(s) => &s.path,
        }
    }

    fn name(&self) -> &str {
        match self {
            Item::Paper(s) => &s.name,
            Item::LookAhead(s) => &s.name,
        }
    }
}

pub fn run(files: &[PathBuf], o: &CheckOptions) -> Result<()> {
    // Every file and option is checked before anything runs or is written.
    let scenarios: Vec<Item> = files
        .iter()
        .map(|f| {
            Ok(match Document::load(f)? {
                Document::Paper(s) => Item::Paper(Box::new(s.with_seed(o.seed))),
                Document::LookAhead(s) => Item::LookAhead(Box::new(
                    super::drawn_lookahead(s, "check")?.with_seed(o.seed),
                )),
            })
        })
        .collect::<Result<_>>()?;
    if files.is_empty() {
        return Err(InputError("no scenario file given".into()).into());
    }
    for item in &scenarios {
        match item {
            Item::Paper(s) => {
                if let Some(runs) = o.runs {
                    if o.cosim.is_some() {
                        crate::files::check_sampling(s, runs)?;
                    } else {
                        crate::files::check_runs(s, runs)?;
                    }
                }
                if let Some(a) = &o.cosim {
                    ensemble_options(s, o.runs.unwrap_or(2), 0, a)?;
                }
            }
            Item::LookAhead(s) => {
                if o.cosim.is_some() && s.sumo.is_none() {
                    return Err(InputError(format!("{}: `--cosim`: no [sumo] table: nothing to co-simulate (docs/plexe.md: a scene for SUMO's CC model)", s.path.display())).into());
                }
                if let Some(runs) = o.runs {
                    platoon_experiment::lookahead::check_runs(s, runs, 0)
                        .map_err(|e| InputError(e.to_string()))?;
                }
            }
        }
    }
    let folders = folders(&scenarios, &o.out);
    let bar = progress_bar_of(scenarios.len(), "check", "files");
    let mut report = Report::new("platoon check");
    let mut failed = 0;
    for (s, dir) in scenarios.iter().zip(&folders) {
        let checks = match s {
            Item::Paper(s) => check_one(s, o, dir)?,
            Item::LookAhead(s) => check_lookahead(s, o, dir)?,
        };
        let mut suite = TestSuite::new(s.path().display().to_string());
        for c in &checks {
            failed += (c.status == Status::Fail) as usize;
            let word = match c.status {
                Status::Pass => "PASS",
                Status::Fail => "FAIL",
                Status::Skip => "SKIP",
            };
            let line = format!("{word} {} {}: {}\n", s.path().display(), c.name, c.message);
            bars().suspend(|| crate::output::print(&line))?;
            suite.add_test_case(junit_case(s, c));
        }
        report.add_test_suite(suite);
        bar.inc(1);
    }
    bar.finish_and_clear();
    if let Some(path) = &o.junit {
        let xml = report
            .to_string()
            .context("cannot serialise the JUnit report")?;
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        crate::output::ensure_dir(dir)?;
        crate::output::write_atomic(
            dir,
            &path
                .file_name()
                .map_or("junit.xml".into(), |n| n.to_string_lossy().into_owned()),
            |w| w.write_all(xml.as_bytes()),
        )?;
    }
    if failed > 0 {
        return Err(ExpectationsFailed(failed).into());
    }
    Ok(())
}

/// One output folder per file under `out`, named by its stem (`-2`, `-3`, ... on a repeat).
fn folders(scenarios: &[Item], out: &Path) -> Vec<PathBuf> {
    let mut seen = std::collections::BTreeMap::<String, usize>::new();
    scenarios
        .iter()
        .map(|s| {
            let stem = s
                .path()
                .file_stem()
                .map_or("scenario".into(), |x| x.to_string_lossy().into_owned());
            let n = seen.entry(stem.clone()).or_default();
            *n += 1;
            out.join(if *n == 1 { stem } else { format!("{stem}-{n}") })
        })
        .collect()
}

fn check_one(s: &Scenario, o: &CheckOptions, dir: &Path) -> Result<Vec<Check>> {
    let e = &s.expect;
    let mut checks = vec![];
    if e.is_empty() {
        checks.push(no_expectations());
        return Ok(checks);
    }
    if let Some(want) = &e.verdict {
        let started = Instant::now();
        // The verdict alone: no stationary values.
        let platoon = s.platoon();
        let an = platoon_mss::analyze(&platoon);
        let none = platoon_mss::StationaryBudget {
            vehicles: 0,
            seconds: 0.0,
        };
        let (rep, _) = platoon_experiment::analysis::report_of(s, &platoon, &an, &none);
        let got = rep.verdict;
        let mut numbers = format!(
            "rho(A) = {}, rho(A kron A + Delta) = {}",
            num(rep.rho_mean),
            num(rep.rho_variance)
        );
        for why in &rep.failed {
            numbers += &format!("; {why}");
        }
        checks.push(Check {
            name: "verdict",
            status: Status::of(got == want),
            message: format!("expected {want}, got {got} ({numbers})"),
            seconds: started.elapsed().as_secs_f64(),
        });
    }
    if let Some(want) = e.string_stable {
        let started = Instant::now();
        let r = platoon_mss::string_stability(&s.platoon());
        let got = r.verdict();
        let worst = |f: fn(&platoon_mss::string::VehicleString) -> platoon_mss::string::Figure| {
            r.vehicles
                .iter()
                .map(|v| match f(v) {
                    Ok(p) => p.value,
                    Err(m) if m.is_infinite() => f64::INFINITY,
                    Err(_) => f64::NAN,
                })
                .fold(f64::NAN, f64::max)
        };
        checks.push(Check {
            name: "string_stable",
            status: Status::of(got == Some(want)),
            message: format!(
                "expected string_stable = {want}, got {} (largest ||T_i|| = {:.9} with perfect links, largest ||T-bar_i|| = {:.9} for the mean under losses, largest mean-square gain {:.9})",
                got.map_or("undetermined".to_string(), |g| g.to_string()),
                worst(|v| v.ideal),
                worst(|v| v.mean),
                worst(|v| v.second_moment),
            ),
            seconds: started.elapsed().as_secs_f64(),
        });
    }
    if let Some(want) = &e.conclusion {
        let Some(runs) = o.runs else {
            checks.push(not_run(want));
            return Ok(checks);
        };
        let started = Instant::now();
        let summary = match &o.cosim {
            Some(a) => {
                let options = ensemble_options(s, runs, 0, a)?;
                cosim(s, &options, 0, o.alpha, dir)?
            }
            None => simulate(s, runs, 0, o.alpha, dir)?,
        };
        let what = match o.cosim.is_some() {
            true => "SUMO",
            false => "Monte-Carlo",
        };
        checks.push(conclusion(want, &summary, runs, what, dir, started));
    }
    Ok(checks)
}

/// [`check_one`] for a look-ahead platoon: its verdict from the look-ahead analysis, and its
/// string stability with a leader input, and its conclusion from `simulate`, or with `--cosim`
/// from SUMO's CC model.
fn check_lookahead(s: &LookAheadScenario, o: &CheckOptions, dir: &Path) -> Result<Vec<Check>> {
    let e = &s.expect;
    if e.is_empty() {
        return Ok(vec![no_expectations()]);
    }
    let mut checks = vec![];
    if let Some(want) = &e.verdict {
        let started = Instant::now();
        let none = platoon_mss::StationaryBudget {
            vehicles: 0,
            seconds: 0.0,
        };
        let rep = platoon_experiment::lookahead::report(s, &none);
        let got = platoon_experiment::lookahead::verdict(rep.mss);
        let mut numbers = format!(
            "rho(M) = {}, rho(second moment) = {}",
            num(rep.rho_mean),
            num(rep.rho_second_moment)
        );
        for why in &rep.failed {
            numbers += &format!("; {why}");
        }
        checks.push(Check {
            name: "verdict",
            status: Status::of(got == want),
            message: format!("expected {want}, got {got} ({numbers})"),
            seconds: started.elapsed().as_secs_f64(),
        });
    }
    if let Some(want) = e.string_stable {
        let started = Instant::now();
        let none = platoon_mss::StationaryBudget {
            vehicles: 0,
            seconds: 0.0,
        };
        let r = platoon_experiment::lookahead::report(s, &none).string_stability;
        let worst = |f: fn(
            &platoon_experiment::lookahead::LeaderStringVehicle,
        ) -> (Option<f64>, Option<&'static str>)| {
            r.vehicles
                .iter()
                .map(|v| match f(v) {
                    (Some(x), _) => x,
                    (None, Some(w)) if !w.starts_with("not computed") => f64::INFINITY,
                    _ => f64::NAN,
                })
                .fold(f64::NAN, f64::max)
        };
        let gain = |x: f64| match x.is_nan() {
            true => "not computed".to_string(),
            false => format!("{x:.9}"),
        };
        checks.push(Check {
            name: "string_stable",
            status: Status::of(r.string_stable == Some(want)),
            message: format!(
                "expected string_stable = {want}, got {} (with a leader input: largest gain {} with perfect links, {} for the mean under losses, {} in mean square)",
                r.string_stable.map_or("undetermined".to_string(), |g| g.to_string()),
                gain(worst(|v| (v.ideal_gain, v.ideal_gain_reason))),
                gain(worst(|v| (v.mean_gain, v.mean_gain_reason))),
                gain(worst(|v| (v.second_moment_gain, v.second_moment_gain_reason))),
            ),
            seconds: started.elapsed().as_secs_f64(),
        });
    }
    if let Some(want) = &e.conclusion {
        let Some(runs) = o.runs else {
            checks.push(not_run(want));
            return Ok(checks);
        };
        let started = Instant::now();
        let (summary, what) = match &o.cosim {
            Some(a) => (
                crate::experiments::cosim_lookahead(s, runs, 0, o.alpha, a, dir)?,
                "SUMO (CC model)",
            ),
            None => (
                crate::experiments::simulate_lookahead(s, runs, 0, o.alpha, dir)?,
                "Monte-Carlo",
            ),
        };
        checks.push(conclusion(want, &summary, runs, what, dir, started));
    }
    Ok(checks)
}

/// A file without `[expect]`: skipped.
fn no_expectations() -> Check {
    Check {
        name: "expect",
        status: Status::Skip,
        message: "no [expect] table: nothing to check".into(),
        seconds: 0.0,
    }
}

/// An expected conclusion without `--runs`: skipped.
fn not_run(want: &str) -> Check {
    Check {
        name: "conclusion",
        status: Status::Skip,
        message: format!(
            "expected {want}: not run (give --runs R to simulate, with --cosim to co-simulate)"
        ),
        seconds: 0.0,
    }
}

/// The conclusion check from a run's summary.
fn conclusion(
    want: &str,
    summary: &platoon_experiment::Summary,
    runs: usize,
    what: &str,
    dir: &Path,
    started: Instant,
) -> Check {
    let got = summary.decision.as_str();
    let mut message = format!(
        "expected {want}, got {got} (\"{}\"; p = {:.3}, critical value {:.2}, alpha = {})",
        summary.conclusion, summary.p_value, summary.critical_value, summary.alpha
    );
    if let Some(d) = &summary.detectable {
        message += &format!("; {}", d.sentence);
    }
    message += &format!("; {runs} {what} runs in {}", dir.display());
    Check {
        name: "conclusion",
        status: Status::of(got == want),
        message,
        seconds: started.elapsed().as_secs_f64(),
    }
}

fn num(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{v:.5}"))
}

fn junit_case(s: &Item, c: &Check) -> TestCase {
    let status = match c.status {
        Status::Pass => TestCaseStatus::success(),
        Status::Fail => {
            let mut st = TestCaseStatus::non_success(NonSuccessKind::Failure);
            st.set_message(c.message.clone())
                .set_type("expectation")
                .set_description(c.message.clone());
            st
        }
        Status::Skip => {
            let mut st = TestCaseStatus::skipped();
            st.set_message(c.message.clone());
            st
        }
    };
    let mut case = TestCase::new(c.name, status);
    case.set_classname(s.name().to_string())
        .set_time(std::time::Duration::from_secs_f64(c.seconds));
    case
}
