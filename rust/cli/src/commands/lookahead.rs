//! `platoon analyze` and `platoon predict` on a look-ahead platoon (Plexe's presets): the same
//! verbs and files as for the paper's loops, from `platoon_experiment::lookahead`.

use crate::commands::predict::{finish, Finished, JSON_MAX_POINTS};
use crate::output::{ensure_dir, write_atomic};
use crate::InputError;
use anyhow::Result;
use platoon_experiment::budget::{duration, memory_budget, size, time_budget, SECONDS_PER_WORK};
use platoon_experiment::lookahead::{memory_bytes, predict as moments, report, step_work};
use platoon_mss::StationaryBudget;
use platoon_scenario::LookAheadScenario;
use std::fmt::Write as _;
use std::path::Path;

fn num(x: Option<f64>) -> String {
    x.map_or_else(|| "-".into(), |v| format!("{v:.5}"))
}

fn word(x: Option<bool>, yes: &str, no: &str) -> String {
    match x {
        Some(true) => yes.into(),
        Some(false) => no.into(),
        None => "undetermined".into(),
    }
}

/// `x` to 6 significant digits, without trailing zeros.
fn trim(x: f64) -> String {
    let digits = (5 - x.abs().log10().floor().max(-10.0) as i32).max(0) as usize;
    let s = format!("{x:.digits$}");
    match s.contains('.') {
        true => s.trim_end_matches('0').trim_end_matches('.').to_string(),
        false => s,
    }
}

fn zeros(z: Option<usize>) -> String {
    match z {
        Some(2) => ">=2".into(),
        Some(z) => z.to_string(),
        None => "-".into(),
    }
}

/// Consecutive followers with the same preset and links' rates, as `vehicles 2-7`.
fn groups(r: &platoon_experiment::lookahead::LookAheadReport) -> Vec<String> {
    let mut out: Vec<(usize, usize, String)> = Vec::new();
    for v in &r.vehicles {
        let links: Vec<String> = v
            .links
            .iter()
            .map(|l| {
                let from = match (l.sender, v.index) {
                    (0, 1) => "leader (its predecessor)".to_string(),
                    (0, _) => "leader".to_string(),
                    (s, i) if s + 1 == i => "predecessor".to_string(),
                    (s, i) => format!("predecessor-{}", i - s),
                };
                // Over bursty links p is the chain's stationary rate, shown to 6 digits.
                let p = match r.bursty.is_some() {
                    true => format!("{} (stationary)", trim(l.p)),
                    false => l.p.to_string(),
                };
                match l.compensation {
                    Some(c) => format!("{from} p = {p} ({c})"),
                    None => format!("{from} p = {p}"),
                }
            })
            .collect();
        let key = format!(
            "{}{}",
            v.preset,
            if links.is_empty() {
                " (radar only)".to_string()
            } else {
                format!(" hearing {}", links.join(", "))
            }
        );
        match out.last_mut() {
            Some((_, end, k)) if *k == key && *end + 1 == v.index => *end = v.index,
            _ => out.push((v.index, v.index, key)),
        }
    }
    out.into_iter()
        .map(|(a, b, k)| match a == b {
            true => format!("vehicle {a}: {k}"),
            false => format!("vehicles {a}-{b}: {k}"),
        })
        .collect()
}

/// The string-stability section: the largest gain from the leader's position to a
/// follower's, with perfect links, of the mean, and in mean square, and the verdicts.
fn leader_string(
    o: &mut String,
    r: &platoon_experiment::lookahead::LeaderStringReport,
) -> Result<()> {
    use platoon_experiment::lookahead::LeaderStringVehicle as V;
    let largest = |f: fn(&V) -> (Option<f64>, Option<f64>)| {
        super::largest_figure(&r.vehicles, f, |v| v.index)
    };
    writeln!(o, "string stability with a leader input (the gain from the leader's acceleration to each follower's; <= 1 for every follower needed):")?;
    let rows: [(
        &str,
        Option<bool>,
        &Option<String>,
        Option<(f64, f64, usize)>,
    ); 3] = [
        (
            "perfect links",
            r.ideal_string_stable,
            &r.ideal_reason,
            largest(|v| (v.ideal_gain, v.ideal_gain_frequency)),
        ),
        (
            "the mean under losses",
            r.mean_string_stable,
            &r.mean_reason,
            largest(|v| (v.mean_gain, v.mean_gain_frequency)),
        ),
        (
            "mean square under losses",
            r.variance_string_stable,
            &r.variance_reason,
            largest(|v| (v.second_moment_gain, v.second_moment_gain_frequency)),
        ),
    ];
    for (what, verdict, why, worst) in rows {
        let largest = worst.map_or(String::new(), |(x, w, i)| {
            format!("largest gain {x:.9} at {w:.5} rad/step, vehicle {i}")
        });
        match why {
            Some(why) => writeln!(
                o,
                "  {what}: NOT string stable: {why}, so its gain is infinite{}",
                if largest.is_empty() {
                    String::new()
                } else {
                    format!("; among the finite ones the {largest}")
                }
            )?,
            None if largest.is_empty() && verdict.is_none() => {
                writeln!(o, "  {what}: not computed (the note below says why)")?
            }
            None => writeln!(
                o,
                "  {what}: {} ({})",
                word(verdict, "string stable", "NOT string stable"),
                if largest.is_empty() {
                    "no gain computed".to_string()
                } else {
                    largest
                }
            )?,
        }
    }
    for note in r.limit.iter() {
        writeln!(o, "  note: {note}")?;
    }
    Ok(())
}

pub fn analyze(
    s: &LookAheadScenario,
    json: bool,
    all: bool,
    budget: &StationaryBudget,
) -> Result<()> {
    let r = report(s, budget);
    let mut o = String::new();
    if json {
        writeln!(o, "{}", serde_json::to_string_pretty(&r)?)?;
        return crate::output::print(&o);
    }
    writeln!(
        o,
        "{} — {} follower{}, look-ahead ({}), {} lossy link{}, {} channels",
        r.name,
        r.followers,
        if r.followers == 1 { "" } else { "s" },
        if s.followers.iter().all(|f| f.preset.is_plexe()) {
            "Plexe's presets"
        } else {
            "presets"
        },
        r.links,
        if r.links == 1 { "" } else { "s" },
        r.channels
    )?;
    for g in groups(&r) {
        writeln!(o, "  {g}")?;
    }
    writeln!(
        o,
        "verdict: {} (mean {}, variance {})",
        match r.mss {
            Some(true) => "MEAN-SQUARE STABLE",
            Some(false) => "NOT mean-square stable",
            None => "UNDETERMINED at the numerical tolerance",
        },
        word(r.mean_converges, "converges", "diverges"),
        word(r.variance_converges, "converges", "diverges")
    )?;
    writeln!(
        o,
        "  rho(M)              = {}   (max over vehicles of rho(alpha_i), alpha_i = A_i + sum over its links of p B C; < 1 needed)",
        num(r.rho_mean)
    )?;
    writeln!(
        o,
        "  rho(second moment)  = {}   (max over vehicles of the radius of alpha_i kron alpha_i + its links' joint outcome covariance terms; < 1 needed)",
        num(r.rho_second_moment)
    )?;
    if let Some(b) = &r.bursty {
        writeln!(
            o,
            "  independent in time at the same rates (the paper's theory): {} (rho(M) = {}, rho(second moment) = {})",
            match b.mss {
                Some(true) => "mean-square stable",
                Some(false) => "NOT mean-square stable",
                None => "undetermined",
            },
            num(b.rho_mean),
            num(b.rho_second_moment)
        )?;
    }
    let every = |f: fn(&platoon_experiment::lookahead::FollowerReport) -> Option<usize>| {
        r.vehicles.iter().map(f).min().flatten()
    };
    writeln!(
        o,
        "  zeros at z = 1 behind a leader at {} m/s: spacing errors {}, what the links gate {}   (>= 1 each: the stationary values exist; >= 2: they are zero)",
        r.cruise_speed,
        zeros(every(|v| v.mean_zeros)),
        zeros(every(|v| v.link_zeros))
    )?;
    if !r.failed.is_empty() {
        writeln!(o, "why:")?;
        for f in &r.failed {
            writeln!(o, "  - {f}")?;
        }
    }
    leader_string(&mut o, &r.string_stability)?;
    writeln!(o)?;
    writeln!(
        o,
        "{:>7}  {:<15} {:>5}  {:>9}  {:>9}  {:>5}  {:>5}  {:>12}  {:>12}  {:>9}  {:>9}  {:>9}",
        "vehicle",
        "preset",
        "links",
        "rho_mean",
        "rho_2nd",
        "M11",
        "M21",
        "stat. mean",
        "stat. var",
        "gain",
        "mean gain",
        "ms gain"
    )?;
    let show: Vec<usize> = match all || r.vehicles.len() <= 20 {
        true => (0..r.vehicles.len()).collect(),
        false => (0..5)
            .chain(r.vehicles.len() - 5..r.vehicles.len())
            .collect(),
    };
    let mut last = None;
    for i in show {
        if last.is_some_and(|l: usize| l + 1 != i) {
            writeln!(
                o,
                "{:>7}  ({} more; --all lists every vehicle)",
                "...",
                i - last.unwrap_or(0) - 1
            )?;
        }
        last = Some(i);
        let v = &r.vehicles[i];
        let opt = |x: Option<f64>| x.map_or_else(|| "-".into(), |v| format!("{v:.4e}"));
        let g = &r.string_stability.vehicles[i];
        let gain = |x: Option<f64>, why: Option<&str>| match (x, why) {
            (Some(x), _) => format!("{x:.6}"),
            (None, Some(w)) if w.starts_with("not computed") => "-".into(),
            (None, Some(_)) => "inf".into(),
            (None, None) => "-".into(),
        };
        writeln!(
            o,
            "{:>7}  {:<15} {:>5}  {:>9}  {:>9}  {:>5}  {:>5}  {:>12}  {:>12}  {:>9}  {:>9}  {:>9}",
            v.index,
            v.preset,
            v.links.len(),
            num(v.rho_mean),
            num(v.rho_second_moment),
            zeros(v.mean_zeros),
            zeros(v.link_zeros),
            opt(v.stationary_mean),
            opt(v.stationary_variance),
            gain(g.ideal_gain, g.ideal_gain_reason),
            gain(g.mean_gain, g.mean_gain_reason),
            gain(g.second_moment_gain, g.second_moment_gain_reason)
        )?;
    }
    if let Some(l) = &r.stationary_limit {
        writeln!(o, "note: {l}")?;
    }
    writeln!(
        o,
        "not computed for look-ahead platoons yet: {}",
        r.not_computed.join("; ")
    )?;
    crate::output::print(&o)
}

/// The followers whose exact moments fit the memory and time budgets.
fn prefix(s: &LookAheadScenario) -> Result<(usize, Option<String>)> {
    let platoon = s.platoon();
    let budget = memory_budget().map_err(|e| InputError(e.to_string()))?;
    let seconds = time_budget().map_err(|e| InputError(e.to_string()))?;
    let steps = (s.steps + 1) as f64;
    let n = platoon.vehicles.len();
    let fits = |k: usize| {
        memory_bytes(&platoon, s.markov(), k) <= budget
            && step_work(&platoon, s.markov(), k) * steps * SECONDS_PER_WORK <= seconds
    };
    if !fits(1) {
        return Err(InputError(format!(
            "{}: `steps`: the prediction of even the first vehicle would hold {} or take {} (the budgets are {}, PLATOON_MEMORY, and {}, PLATOON_TIME): give fewer steps",
            s.path.display(),
            size(memory_bytes(&platoon, s.markov(), 1)),
            duration(step_work(&platoon, s.markov(), 1) * steps * SECONDS_PER_WORK),
            size(budget),
            duration(seconds)
        ))
        .into());
    }
    let (mut lo, mut hi) = (1, n);
    while lo < hi {
        let mid = (lo + hi).div_ceil(2);
        match fits(mid) {
            true => lo = mid,
            false => hi = mid - 1,
        }
    }
    let why = (lo < n).then(|| {
        format!(
            "the exact moments of all {n} followers would hold {} and take {} (budgets {} and {}: PLATOON_MEMORY, PLATOON_TIME); predicted: the first {lo}, which nothing behind them changes",
            size(memory_bytes(&platoon, s.markov(), n)),
            duration(step_work(&platoon, s.markov(), n) * steps * SECONDS_PER_WORK),
            size(budget),
            duration(seconds)
        )
    });
    Ok((lo, why))
}

pub fn predict(s: &LookAheadScenario, out: &Path) -> Result<()> {
    let (n, stopped_at) = prefix(s)?;
    let rows = moments(s, n);
    let steps = rows.len();
    ensure_dir(out)?;
    write_atomic(out, "prediction.csv", |w| {
        writeln!(w, "step,vehicle,mean,variance")?;
        for (k, row) in rows.iter().enumerate() {
            for (i, (m, v)) in row.iter().enumerate() {
                writeln!(w, "{k},{},{m:e},{v:e}", i + 1)?;
            }
        }
        Ok(())
    })?;
    let json = steps.saturating_mul(n) <= JSON_MAX_POINTS;
    let by_vehicle = |f: fn(&(f64, f64)) -> f64| -> Vec<Vec<f64>> {
        match json {
            true => (0..n)
                .map(|i| rows.iter().map(|r| f(&r[i])).collect())
                .collect(),
            false => Vec::new(),
        }
    };
    let (means, vars) = (by_vehicle(|p| p.0), by_vehicle(|p| p.1));
    let y0: Vec<f64> = s.leader_signals().iter().map(|x| x[0]).collect();
    finish(
        out,
        Finished {
            name: &s.name,
            step_length: s.step_length,
            steps,
            vehicles: n,
            leader: &y0,
            series: json.then_some((&means[..], &vars[..])),
            stopped_at,
        },
    )
}
