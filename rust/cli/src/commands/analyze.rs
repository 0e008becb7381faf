//! `platoon analyze`: the MSS verdict and the numbers behind it, printed.

use anyhow::Result;
use platoon_experiment::analysis::report;
use platoon_mss::{Decision, ZeroCount};
use platoon_scenario::Scenario;
use std::fmt::Write as _;

fn num(x: Option<f64>) -> String {
    x.map_or_else(|| "-".into(), |v| format!("{v:.5}"))
}

fn zeros(z: ZeroCount) -> String {
    match z {
        ZeroCount::Exact(m) => m.to_string(),
        ZeroCount::AtLeast(m) => format!(">={m}"),
        ZeroCount::PoleAtOne => "pole".into(),
    }
}

fn yes_no(d: Decision) -> &'static str {
    match d {
        Decision::Holds => "converges",
        Decision::Fails => "diverges",
        Decision::Undetermined => "undetermined",
    }
}

pub fn run(s: &Scenario, json: bool, all: bool) -> Result<()> {
    let (rep, an, st) = report(s);
    let mut o = String::new();
    if json {
        writeln!(o, "{}", serde_json::to_string_pretty(&rep)?)?;
        return crate::output::print(&o);
    }
    let n = s.vehicles.len();
    writeln!(
        o,
        "{} — {} follower{}, {} channels",
        s.name,
        n,
        if n == 1 { "" } else { "s" },
        rep.channels
    )?;
    let headline = match an.mss {
        Decision::Holds => "MEAN-SQUARE STABLE",
        Decision::Fails => "NOT mean-square stable",
        Decision::Undetermined => "UNDETERMINED at the numerical tolerance",
    };
    writeln!(
        o,
        "verdict: {headline} (mean {}, variance {})",
        yes_no(an.mean),
        yes_no(an.variance)
    )?;
    if rep.bursty.is_some() {
        writeln!(
            o,
            "  rho(Lambda_mean)      = {}   (max over vehicles of rho(Lambda1_i), per-mode first moment; < 1 needed)",
            num(an.rho_mean)
        )?;
        writeln!(
            o,
            "  rho(Lambda)           = {}   (max over vehicles of rho(Lambda2_i), per-mode second moment; < 1 needed)",
            num(an.rho_variance)
        )?;
    } else {
        writeln!(
            o,
            "  rho(A)                = {}   (max over vehicles of rho(alpha_i); < 1 needed)",
            num(an.rho_mean)
        )?;
        writeln!(
            o,
            "  rho(A kron A + Delta) = {}   (max over vehicles of rho(alpha_i kron alpha_i + delta_i); < 1 needed)", num(an.rho_variance))?;
    }
    let m11_ok = an
        .verdicts
        .iter()
        .all(|v| v.m11_zeros.value().unwrap_or(0) >= 1);
    let m21_ok = an
        .verdicts
        .iter()
        .all(|v| v.m21_zeros.value().unwrap_or(0) >= 1);
    writeln!(
        o,
        "  M11(1) = 0: {}   M21(1) = 0: {}",
        if m11_ok { "yes" } else { "no" },
        if m21_ok { "yes" } else { "no" }
    )?;
    if let Some(b) = &rep.bursty {
        writeln!(
            o,
            "bursty losses: {} {}-state Markov chain{} (mean burst up to {:.1} steps), analysed exactly as a Markov jump linear system",
            if b.shared { "one shared" } else { "an independent" },
            b.states,
            if b.shared { " for all links" } else { " per link" },
            b.longest_burst
        )?;
        let t = &b.independent_in_time;
        writeln!(
            o,
            "  if the losses were independent in time at the same marginal rates: {} (rho(A) = {}, rho(A kron A + Delta) = {}){}",
            match t.mss {
                Some(true) => "MEAN-SQUARE STABLE",
                Some(false) => "NOT mean-square stable",
                None => "UNDETERMINED",
            },
            num(t.rho_mean),
            num(t.rho_variance),
            if t.mss != rep.mss { "  <- burstiness alone changes the verdict" } else { "" }
        )?;
    }
    if !an.failed.is_empty() {
        writeln!(o, "why:")?;
        for f in &an.failed {
            writeln!(o, "  - {f}")?;
        }
    }
    writeln!(o)?;
    writeln!(
        o,
        "{:>5}  {:<24} {:>6} {:>10} {:>10} {:>10} {:>4} {:>4} {:>14} {:>14}",
        "i",
        "strategy",
        "p",
        "rho(alpha)",
        "rho2",
        "rho ideal",
        "M_a",
        "M_b",
        "mean(inf)",
        "var(inf)"
    )?;
    let show = |i: usize| all || n <= 40 || i < 15 || i >= n - 15;
    let mut elided = false;
    for (i, v) in rep.vehicles.iter().enumerate() {
        if !show(i) {
            if !elided {
                writeln!(o, "{:>5}  ... {} more (use --all) ...", "", n - 30)?;
                elided = true;
            }
            continue;
        }
        let c = &an.vehicles[i];
        let limited = st.variance_limited_from.is_some_and(|from| i >= from)
            && an.verdicts[i].variance == Decision::Holds;
        let fmt_stat =
            |x: Option<f64>| x.map_or_else(|| "diverges".to_string(), |v| format!("{v:.6}"));
        let fmt_var = |x: Option<f64>| {
            if limited {
                "n/a (modes)".to_string()
            } else {
                fmt_stat(x)
            }
        };
        writeln!(
            o,
            "{:>5}  {:<24} {:>6.3} {:>10} {:>10} {:>10} {:>4} {:>4} {:>14} {:>14}",
            v.index,
            v.strategy,
            v.p,
            num(c.rho_alpha),
            num(c.rho_second_moment),
            num(c.rho_ideal),
            zeros(c.ma_zeros),
            zeros(c.mb_zeros),
            fmt_stat(st.mean[i]),
            fmt_var(st.variance[i]),
        )?;
    }
    if let Some(from) = st.variance_limited_from {
        writeln!(
            o,
            "n/a (modes): the exact stationary variance behind vehicle {from} needs the joint state of more than {from} independent chains; use shared = true for longer bursty platoons."
        )?;
    }
    writeln!(o)?;
    writeln!(
        o,
        "stationary values for a leader ramp of {:.4} m/step; M_a, M_b: zeros at z=1 (Corollary 1: >= 2 gives zero).",
        rep.leader_final_slope
    )?;
    crate::output::print(&o)
}
