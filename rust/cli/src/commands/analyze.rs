//! `platoon analyze`: the MSS verdict and the numbers behind it, printed.

use anyhow::Result;
use platoon_experiment::analysis::{bursty_of, report_of, Report, DEFAULT_STATIONARY};
use platoon_experiment::budget::duration;
use platoon_mss::{
    analyze, Analysis, Decision, LimitReason, Platoon, Stationary, StationaryBudget, ZeroCount,
};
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

/// `--stationary`: `all`, `none`, `first K`, or (none given) the default budget.
pub fn budget(arg: Option<&str>) -> Result<StationaryBudget> {
    let Some(a) = arg else {
        return Ok(DEFAULT_STATIONARY);
    };
    let words: Vec<&str> = a.split_whitespace().collect();
    match words.as_slice() {
        ["all"] => Ok(StationaryBudget::ALL),
        ["none"] => Ok(StationaryBudget {
            vehicles: 0,
            seconds: f64::INFINITY,
        }),
        ["first", k] => k
            .parse::<usize>()
            .map(|vehicles| StationaryBudget {
                vehicles,
                seconds: f64::INFINITY,
            })
            .map_err(|_| {
                crate::InputError(format!(
                    "--stationary: \"first {k}\": K must be a number of vehicles"
                ))
                .into()
            }),
        _ => Err(crate::InputError(format!(
            "--stationary: expected \"all\", \"none\" or \"first K\", got {a:?}"
        ))
        .into()),
    }
}

pub fn run(s: &Scenario, json: bool, all: bool, budget: &StationaryBudget) -> Result<()> {
    // The verdict first: it costs O(N), the stationary variances O(N²).
    let platoon = s.platoon();
    let an = analyze(&platoon);
    let mut o = String::new();
    if !json {
        verdict(&mut o, s, &platoon, &an)?;
        crate::output::print(&o)?;
        o.clear();
    }
    let (rep, st) = report_of(s, &platoon, &an, budget);
    if json {
        writeln!(o, "{}", serde_json::to_string_pretty(&rep)?)?;
        return crate::output::print(&o);
    }
    string_stability(&mut o, &rep.string_stability)?;
    table(&mut o, s, &rep, &an, &st, all)?;
    crate::output::print(&o)
}

/// The string-stability section, after the verdict: the largest H∞ norms along the string,
/// with where they peak and what they mean per vehicle.
fn string_stability(o: &mut String, r: &platoon_experiment::analysis::StringReport) -> Result<()> {
    let word = |v: Option<bool>| match v {
        Some(true) => "string stable",
        Some(false) => "NOT string stable",
        None => "undetermined",
    };
    let worst =
        |f: fn(&platoon_experiment::analysis::StringVehicle) -> (Option<f64>, Option<f64>)| {
            super::largest_figure(&r.vehicles, f, |v| v.index)
        };
    writeln!(o, "string stability (the H∞ norm of each follower's transfer from its predecessor's position to its own; <= 1 needed):")?;
    // A verdict that an infinite figure decides says that fact; the largest finite norm
    // follows where there is one.
    let largest = |what: &str, worst: Option<(f64, f64, usize)>| {
        worst.map_or(String::new(), |(x, w, i)| {
            format!("; the largest finite {what} = {x:.9} at {w:.5} rad/step, vehicle {i}")
        })
    };
    let ideal = worst(|v| (v.ideal_hinf, v.ideal_hinf_frequency));
    match (&r.ideal_reason, ideal) {
        (Some(why), w) => writeln!(
            o,
            "  perfect links: NOT string stable: {why}, so its norm is infinite{}",
            largest("||T_i||", w)
        )?,
        (None, Some((x, w, i))) => writeln!(
            o,
            "  perfect links: {} (largest ||T_i|| = {x:.9} at {w:.5} rad/step, vehicle {i}; product along the string {:.6})",
            word(r.ideal_string_stable),
            r.ideal_product.unwrap_or(f64::NAN)
        )?,
        (None, None) => writeln!(o, "  perfect links: no follower")?,
    }
    match (
        &r.mean_unavailable,
        &r.mean_reason,
        worst(|v| (v.mean_hinf, v.mean_hinf_frequency)),
    ) {
        (Some(why), _, _) => writeln!(o, "  the mean under losses: not computed ({why})")?,
        (None, Some(why), w) => writeln!(
            o,
            "  the mean under losses: NOT string stable: {why}, so its norm is infinite{}",
            largest("||T-bar_i||", w)
        )?,
        (None, None, Some((x, w, i))) => {
            write!(
                o,
                "  the mean under losses: {} (largest ||T-bar_i|| = {x:.9} at {w:.5} rad/step, vehicle {i})",
                word(r.mean_string_stable)
            )?;
            if let (Some(g), Some(d)) = (r.growth_per_vehicle, r.doubling_vehicles) {
                let d = if d < 10.0 {
                    format!("{d:.1}")
                } else {
                    format!("{d:.0}")
                };
                write!(
                    o,
                    ": a mean disturbance at that frequency grows by {:.3}% per vehicle, doubling after {d} vehicles",
                    100.0 * g
                )?;
            }
            writeln!(o)?;
        }
        (None, None, None) => writeln!(o, "  the mean under losses: no follower")?,
    }
    match (
        &r.variance_unavailable,
        &r.variance_reason,
        worst(|v| (v.second_moment_gain, v.second_moment_gain_frequency)),
    ) {
        (Some(why), _, _) => writeln!(o, "  the variance under losses: not computed ({why})")?,
        (None, Some(why), w) => writeln!(
            o,
            "  the variance under losses: NOT string stable: {why}, so its mean-square gain is infinite{}",
            largest("mean-square gain", w)
        )?,
        (None, None, Some((x, w, i))) => writeln!(
            o,
            "  the variance under losses: {} (largest mean-square gain {x:.9} at {w:.5} rad/step, vehicle {i}: E||y_i||^2 <= gain^2 E||y_i-1||^2)",
            match r.variance_string_stable {
                Some(true) => "string stable, for every manoeuvre of the leader",
                Some(false) => "NOT string stable (the energy of some manoeuvre grows along the string)",
                None => "undetermined",
            }
        )?,
        (None, None, None) => writeln!(o, "  the variance under losses: no follower")?,
    }
    let m = &r.manoeuvre;
    let peaks: Vec<(usize, f64)> = r
        .vehicles
        .iter()
        .filter_map(|v| v.variance_peak.map(|p| (v.index, p)))
        .collect();
    if let (Some(first), Some(last)) = (peaks.first(), peaks.last()) {
        let shape = match (m.variance_non_increasing, m.largest_variance_peak_at) {
            (Some(true), Some(at)) => {
                format!("rise to their largest at vehicle {at}, then never rise again")
            }
            (Some(false), _) => format!(
                "still growing at the last vehicle ({:+.3}% per vehicle)",
                100.0 * m.variance_growth_per_vehicle.unwrap_or(f64::NAN)
            ),
            _ => "are all zero".to_string(),
        };
        writeln!(
            o,
            "  this scenario's leader: the variance peaks over the horizon go from {:.4e} (vehicle {}) to {:.4e} (vehicle {}) and {shape}{}",
            first.1,
            first.0,
            last.1,
            last.0,
            if m.vehicles < r.vehicles.len() {
                format!(" (the first {} of {} followers: the rest did not fit the {} s budget)", m.vehicles, r.vehicles.len(), platoon_experiment::analysis::PEAK_SECONDS)
            } else {
                String::new()
            }
        )?;
    }
    writeln!(o)?;
    Ok(())
}

/// The headline: the verdict, its radii and zeros, and why it fails.
fn verdict(o: &mut String, s: &Scenario, platoon: &Platoon, an: &Analysis) -> Result<()> {
    let n = s.vehicles.len();
    writeln!(
        o,
        "{} — {} follower{}, {} channels",
        s.name,
        n,
        if n == 1 { "" } else { "s" },
        s.channel.name()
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
    let bursty = bursty_of(platoon);
    if bursty.is_some() {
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
    if let Some(b) = &bursty {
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
            if t.mss != an.mss.as_bool() { "  <- burstiness alone changes the verdict" } else { "" }
        )?;
    }
    if !an.failed.is_empty() {
        writeln!(o, "why:")?;
        for f in &an.failed {
            writeln!(o, "  - {f}")?;
        }
    }
    writeln!(o)?;
    Ok(())
}

/// The per-vehicle table, with the stationary values as far as they were computed.
fn table(
    o: &mut String,
    s: &Scenario,
    rep: &Report,
    an: &Analysis,
    st: &Stationary,
    all: bool,
) -> Result<()> {
    let n = s.vehicles.len();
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
        let fmt_stat =
            |x: Option<f64>| x.map_or_else(|| "diverges".to_string(), |v| format!("{v:.6}"));
        let fmt_var = |x: Option<f64>| match v.stationary_variance_status {
            "not computed" => "not computed".to_string(),
            _ => fmt_stat(x),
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
    if let Some(l) = st.variance_limit {
        match l.reason {
            LimitReason::MarkovModes => writeln!(
                o,
                "not computed: the exact stationary variance behind vehicle {} needs the joint state of more than {} independent chains; use shared = true for longer bursty platoons.",
                l.from, l.from
            )?,
            LimitReason::Budget { estimated_seconds } => writeln!(
                o,
                "not computed: the stationary variances from vehicle {} on ({}; they need every pair of vehicles ahead, O(N²)): about {} more with --stationary all, or --stationary first K for the first K.",
                l.from + 1,
                rep.stationary.budget,
                duration(estimated_seconds)
            )?,
        }
    }
    writeln!(o)?;
    writeln!(
        o,
        "stationary values for a leader ramp of {:.4} m/step; M_a, M_b: zeros at z=1 (Corollary 1: >= 2 gives zero).",
        rep.leader_final_slope
    )?;
    Ok(())
}
