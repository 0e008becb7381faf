//! Sections of `report.html` that stand on their own: what the co-simulation says about the
//! linear model run by run (`summary.json`, `linear_until`) and the string-stability norms
//! along the string (`analysis.json`, `string_stability`), and a look-ahead platoon's analysis.

use super::{chart, esc, fmt, Mark, PRED};
use anyhow::Result;
use plotters::prelude::*;
use serde_json::Value;
use std::fmt::Write as _;

/// "The linear model, run by run": up to which step each run was the linear model given its
/// leader (`summary.json`, `linear_until`), and what a rejection before or after that step
/// means; the step marked on the plots.
pub(super) fn write_linear_until(html: &mut String, summary: &Value) -> Result<Option<Mark>> {
    let l = &summary["linear_until"];
    let Some(first) = l["first_step"].as_u64() else {
        return Ok(None);
    };
    let per_run: Vec<u64> = l["per_run"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_u64).collect())
        .unwrap_or_default();
    let steps = summary["steps"].as_u64().unwrap_or(0);
    let whole = per_run.iter().filter(|&&u| u >= steps).count();
    let mut list: Vec<String> = per_run
        .iter()
        .enumerate()
        .take(12)
        .map(|(r, &u)| {
            if u >= steps {
                format!("run {r}: throughout")
            } else {
                format!("run {r}: until step {u}")
            }
        })
        .collect();
    if per_run.len() > 12 {
        list.push(format!("… ({} runs in summary.json)", per_run.len()));
    }
    if summary["leader_conditional"].as_bool() == Some(true) {
        html.push_str(
            "<p><b>Predicted given each run's leader.</b> The leader's motion is recorded and is not its profile (SUMO drives it, or did not realise the profile),              so every run is predicted by Lemma 2 with its own leader as the input, and the test centres each run on its own prediction.              The curves are the ensemble's mixture: the mean of the runs' means, and the mean of their variances plus the spread of their means.              Exact while the leader's motion does not depend on the platoon's packet losses (docs/leader-conditional.md).</p>",
        );
    }
    write!(
        html,
        "<h3>The linear model, run by run</h3><p>Every run was the linear model given its leader up to step <b>{first}</b>: before it, no run had          a SUMO event on a follower (the leader's own motion is the model's input, not a departure), so there the prediction is exact.          {whole} of {} runs were linear throughout",
        per_run.len()
    )?;
    if let Some(f) = l["fraction_after"].as_f64() {
        write!(
            html,
            "; from step {first} on, {:.0}% of the run-steps still were",
            100.0 * f
        )?;
    }
    write!(html, ". {}.</p>", esc(&list.join("; ")))?;
    if let Some(step) = summary["first_departure"]["step"].as_u64() {
        html.push_str(&if step < first {
            format!("<p class=\"note\"><b>Rejected before any run left the linear model</b> (step {step} &lt; {first}): with a correct theory, this happens with probability at most α.</p>")
        } else {
            format!("<p>The test rejects at step {step}, where runs had left the linear model (from step {first}): the rejection measures what SUMO did there, not an error of the theory before it.</p>")
        });
    }
    Ok(Some(Mark {
        step: first as f64,
        label: "linear model until".into(),
        color: RGBColor(120, 120, 120),
        dashed: true,
    }))
}

/// The string-stability norms along the string (`analysis.json`, `string_stability`): each
/// follower's `‖T_i‖∞` with perfect links and of the mean under the losses, against 1, with the
/// verdicts in words.
pub(super) fn string_norms(html: &mut String, ss: &Value) -> Result<()> {
    let Some(vs) = ss["vehicles"].as_array() else {
        return Ok(());
    };
    let line = |key: &str| -> Vec<(f64, f64)> {
        vs.iter()
            .filter_map(|v| Some((v["index"].as_f64()?, v[key].as_f64()?)))
            .collect()
    };
    let (ideal, mean, second) = (
        line("ideal_hinf"),
        line("mean_hinf"),
        line("second_moment_gain"),
    );
    if ideal.is_empty() && mean.is_empty() {
        return Ok(());
    }
    let n = vs.len() as f64;
    let one = vec![(1.0, 1.0), (n.max(2.0), 1.0)];
    let svg = chart(
        "‖T_i‖∞ and γ_i along the string (≤ 1: disturbances do not grow)",
        "vehicle i",
        "gain",
        &[
            ("perfect links", RGBColor(90, 90, 90), ideal),
            ("mean under losses", PRED, mean),
            ("mean square under losses", RGBColor(200, 120, 30), second),
            ("1", RGBColor(180, 180, 180), one),
        ],
        None,
        false,
        &[],
    )?;
    let word = |v: &Value| match v.as_bool() {
        Some(true) => "string stable",
        Some(false) => "<b>not string stable</b>",
        None => "undetermined",
    };
    // A verdict an infinite figure decides says that fact ("the loop of vehicle 1 is
    // unstable with perfect links").
    let because = |key: &str| {
        ss[key]
            .as_str()
            .map_or(String::new(), |why| format!(": {}", esc(why)))
    };
    let mut text = format!(
        "With perfect links the platoon is {}{}; the mean under the losses is {}{}",
        word(&ss["ideal_string_stable"]),
        because("ideal_reason"),
        word(&ss["mean_string_stable"]),
        because("mean_reason")
    );
    if let (Some(g), Some(d)) = (
        ss["growth_per_vehicle"].as_f64(),
        ss["doubling_vehicles"].as_f64(),
    ) {
        text += &format!(
            ": a mean disturbance at the peak's frequency grows by {:.3}% per vehicle and doubles after {d:.1} vehicles",
            100.0 * g
        );
    }
    if let Some(why) = ss["mean_unavailable"].as_str() {
        text += &format!(" ({})", esc(why));
    }
    text += &format!(
        "; the mean square under the losses (every manoeuvre of the leader at once) is {}{}",
        word(&ss["variance_string_stable"]),
        because("variance_reason")
    );
    if let Some(why) = ss["variance_unavailable"].as_str() {
        text += &format!(" ({})", esc(why));
    }
    write!(
        html,
        "<p>{text}. Each follower's H∞ norm of the transfer from its predecessor's position to its own, and its mean-square gain γ_i (the same with the losses' variance: E‖y_i‖² ≤ γ_i² E‖y_{{i-1}}‖²), computed without a frequency grid (docs/string-stability.md).</p><div>{svg}</div>"
    )?;
    Ok(())
}

/// The channel of an ns-3 co-simulation, from `fit.json` (`platoon cosim` writes it beside
/// `traces.csv`): which runs fitted the chains and which were tested, the chain per link, the
/// loss rate against the antenna distance and over time, the fitted and the observed loss
/// bursts of the tested runs, and the adjacent links' loss correlation. `conclusion` is the
/// test's: where it rejects, the measured candidates are said.
pub(super) fn ns3_channel(html: &mut String, fit: &Value, rejected: bool) -> Result<()> {
    let num = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    let runs = |v: &Value| {
        let r: Vec<u64> = v
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_u64).collect())
            .unwrap_or_default();
        match (r.first(), r.last()) {
            (Some(a), Some(b)) => format!("{a}..={b} ({} runs)", r.len()),
            _ => "none".into(),
        }
    };
    let never: Vec<String> = fit["never_received"]
        .as_array()
        .map(|a| a.iter().map(|l| l.to_string()).collect())
        .unwrap_or_default();
    if let Some(cal) = fit["calibration"].as_str() {
        write!(
            html,
            "<h2>The channel the chains are tested on</h2><p>Every beacon's outcome is in <code>traces.csv</code>, from ns-3 or a replayed trace (the scenario's <code>channels.model</code>). \
             The prediction above is from the chains of the calibration, <code>{}</code> (an earlier ensemble's fit, copied to <code>fit.toml</code>); no run here was fitted, and every one is tested: {}.</p>",
            esc(cal),
            runs(&fit["test_runs"]),
        )?;
    } else if !never.is_empty() {
        write!(
            html,
            "<h2>The channel the chains are fitted to</h2><p>Every beacon's outcome is in <code>traces.csv</code>, from ns-3 or a replayed trace (the scenario's <code>channels.model</code>). Runs {} were to fit a Gilbert–Elliott chain per link, \
             and runs {} to test the prediction from it; link {} delivered nothing in the fit runs, so no chain was fitted (<code>fit.json</code>).</p>",
                    runs(&fit["fit_runs"]),
            runs(&fit["test_runs"]),
            never.join(", "),
        )?;
    } else {
        write!(
        html,
        "<h2>The channel the chains are fitted to</h2><p>Every beacon's outcome is in <code>traces.csv</code>, from ns-3 or a replayed trace (the scenario's <code>channels.model</code>). The prediction above is from a \
         Gilbert–Elliott chain per link fitted by maximum likelihood to the losses of runs {} (<code>fit.toml</code>, <code>fit.json</code>); \
         the runs compared with it, and tested, are the others: {}. The halves are disjoint, so the test does not see the runs the chain was fitted to.</p>",
        runs(&fit["fit_runs"]),
        runs(&fit["test_runs"]),
    )?;
    }
    write!(
        html,
        "<table><tr><th>link</th><th>received ({} runs)</th><th>model</th><th>p_good_to_bad</th><th>p_bad_to_good</th><th>loss_good</th><th>loss_bad</th><th>mean loss burst (observed)</th></tr>",
        if fit["calibration"].is_string() { "tested" } else { "fit" }
    )?;
    // A value a chain does not have (a one-state, Bernoulli calibration): a dash.
    let cell = |v: &Value, digits: usize, sci: bool| match v.as_f64() {
        Some(x) if sci => format!("{x:.digits$e}"),
        Some(x) => format!("{x:.digits$}"),
        None => "—".to_string(),
    };
    for l in fit["links"].as_array().cloned().unwrap_or_default() {
        // A look-ahead link names its vehicles (the paper's link i is vehicle i's from i − 1).
        let label = match (l["receiver"].as_u64(), l["sender"].as_u64()) {
            (Some(to), Some(from)) => format!("{} ({to} from {from})", l["link"]),
            _ => l["link"].to_string(),
        };
        if l["model"] == "never" {
            write!(
                html,
                "<tr><td>{}</td><td>{} / {} (0)</td><td>never received: no chain</td><td>—</td><td>—</td><td>—</td><td>—</td><td>—</td></tr>",
                label, l["received"], l["beacons"],
            )?;
            continue;
        }
        let t = &l["transition"];
        write!(
            html,
            "<tr><td>{}</td><td>{} / {} ({:.4})</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.2}</td></tr>",
            label,
            l["received"],
            l["beacons"],
            num(&l["received"]) / num(&l["beacons"]),
            esc(l["model"].as_str().unwrap_or("")),
            cell(&t[0][1], 3, true),
            cell(&t[1][0], 3, true),
            cell(&l["loss"][0], 4, false),
            cell(&l["loss"][1], 4, false),
            num(&l["observed_mean_loss_run"]),
        )?;
    }
    html.push_str("</table>");
    let rate = |bins: &Value| -> Vec<(f64, f64)> {
        bins.as_array()
            .map(|a| {
                a.iter()
                    .map(|b| {
                        (
                            0.5 * (num(&b["lo"]) + num(&b["hi"])),
                            num(&b["lost"]) / num(&b["beacons"]),
                        )
                    })
                    .collect()
            })
            .unwrap_or_default()
    };
    let distance = rate(&fit["loss_by_distance_m"]);
    let by_distance = if distance.is_empty() {
        "<p>The trace gives no antenna distances (no <code>distance_m</code> column), so the loss rate is not drawn against the gap.</p>".to_string()
    } else {
        chart(
            "loss rate against the antenna distance (every run, every link)",
            "distance to the predecessor [m]",
            "loss rate",
            &[("observed", RGBColor(31, 119, 180), distance)],
            None,
            false,
            &[],
        )?
    };
    let by_step = rate(&fit["loss_by_step"]);
    let observed: Vec<f64> = fit["loss_runs"]["observed"]
        .as_array()
        .map(|a| a.iter().map(num).collect())
        .unwrap_or_default();
    let total: f64 = observed.iter().sum();
    let model: Vec<f64> = fit["loss_runs"]["model"]
        .as_array()
        .map(|a| a.iter().map(num).collect())
        .unwrap_or_default();
    // The complementary distributions Pr(length >= r): the tail is what bursts are about.
    let tail = |pmf: &[f64]| -> Vec<(f64, f64)> {
        let mut acc = 1.0;
        pmf.iter()
            .enumerate()
            .map(|(r, p)| {
                let here = acc;
                acc -= p;
                ((r + 1) as f64, here.max(0.0))
            })
            .collect()
    };
    let observed_pmf: Vec<f64> = observed.iter().map(|c| c / total).collect();
    let bursts = chart(
        "loss bursts in the tested runs: Pr(length ≥ r)",
        "r [beacons]",
        "Pr(length ≥ r)",
        &[
            ("observed", RGBColor(31, 119, 180), tail(&observed_pmf)),
            ("fitted chains", PRED, tail(&model)),
        ],
        None,
        true,
        &[],
    )?;
    write!(html, "<div>{by_distance}</div><div>{bursts}</div>")?;
    let corr = &fit["adjacent_loss_correlation"];
    let per_pair: Vec<String> = corr["per_pair"]
        .as_array()
        .map(|a| {
            a.iter()
                .enumerate()
                .map(|(i, c)| match c.as_f64() {
                    Some(c) => format!("{}–{}: {c:.3}", i + 1, i + 2),
                    None => format!("{}–{}: —", i + 1, i + 2),
                })
                .collect()
        })
        .unwrap_or_default();
    let quarters: Vec<String> = by_step.iter().map(|(_, r)| format!("{r:.4}")).collect();
    write!(
        html,
        "<p><b>Measured.</b> Loss rate by quarter of the run: {} (a stationary channel keeps it level). \
         Correlation of adjacent links' losses at the same step (the fitted chains are independent, so the theory takes it as 0): \
         mean {}, largest {}; per pair {}.</p>",
        quarters.join(", "),
        corr["mean"].as_f64().map_or("—".into(), |c| format!("{c:.3}")),
        corr["largest"].as_f64().map_or("—".into(), |c| format!("{c:.3}")),
        per_pair.join(", "),
    )?;
    if rejected {
        let level = by_step
            .iter()
            .map(|(_, r)| *r)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
                (a.min(r), b.max(r))
            });
        write!(
            html,
            "<p class=\"note\"><b>Why the prediction can fail on this channel.</b> The theory holds for the fitted chains: \
             stationary, and independent from link to link. Measured here: the loss rate ranges from {:.4} to {:.4} over the quarters of the run \
             (not stationary if these differ by more than their sampling spread), and adjacent links' losses correlate by {} at most. \
             The departures from the linear model, if any, are listed above.</p>",
            level.0,
            level.1,
            corr["largest"].as_f64().map_or("—".into(), |c| format!("{c:.3}")),
        )?;
    }
    Ok(())
}

/// The analysis of a look-ahead platoon (`analyze --json` of a preset file): its radii, zeros
/// and stationary values per follower, beside the runs' coverage.
pub(super) fn lookahead_analysis(
    html: &mut String,
    analysis: &Value,
    summary: &Value,
) -> Result<()> {
    write!(
        html,
        "<h2>Analysis</h2><p>Look-ahead platoon, {} lossy links, {} channels: ρ(M) = max ρ(α_i) = {}, \
         the largest second-moment radius = {}; verdict <b>{}</b>.</p>",
        fmt(&analysis["links"]),
        fmt(&analysis["channels"]),
        fmt(&analysis["rho_mean"]),
        fmt(&analysis["rho_second_moment"]),
        fmt(&summary["verdict"]),
    )?;
    for f in analysis["failed"].as_array().cloned().unwrap_or_default() {
        write!(html, "<p class=\"bad\">{}</p>", fmt(&f))?;
    }
    html.push_str("<table><tr><th>i</th><th>preset</th><th>hears (sender: p)</th><th>ρ(α_i)</th><th>ρ(2nd moment)</th><th>spacing zeros</th><th>link zeros</th><th>stationary mean</th><th>stationary var.</th><th>mean cov.</th><th>var. cov.</th><th>kurtosis growth</th></tr>");
    let sv = summary["vehicles"].as_array().cloned().unwrap_or_default();
    for (i, v) in analysis["vehicles"]
        .as_array()
        .cloned()
        .unwrap_or_default()
        .iter()
        .enumerate()
    {
        let s = sv.get(i).cloned().unwrap_or(Value::Null);
        let links: Vec<String> = v["links"]
            .as_array()
            .cloned()
            .unwrap_or_default()
            .iter()
            .map(|l| {
                let at = match l["sender"].as_u64() {
                    Some(0) => format!("leader: {}", fmt(&l["p"])),
                    _ => format!("{}: {}", fmt(&l["sender"]), fmt(&l["p"])),
                };
                match l["compensation"].as_str() {
                    Some(c) => format!("{at} ({c})"),
                    None => at,
                }
            })
            .collect();
        write!(
            html,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            fmt(&v["index"]),
            fmt(&v["preset"]),
            match links.is_empty() {
                true => "radar only".to_string(),
                false => esc(&links.join(", ")),
            },
            fmt(&v["rho_mean"]),
            fmt(&v["rho_second_moment"]),
            fmt(&v["mean_zeros"]),
            fmt(&v["link_zeros"]),
            fmt(&v["stationary_mean"]),
            fmt(&v["stationary_variance"]),
            fmt(&s["mean_coverage"]),
            fmt(&s["variance_coverage"]),
            fmt(&s["kurtosis_growth"]),
        )?;
    }
    html.push_str("</table><p style=\"font-size:13px\">Spacing zeros and link zeros: the zeros at z = 1 of each follower's mean spacing error and of what its links gate (2 means at least 2: the stationary values are zero). See docs/lookahead.md.</p>");
    let missing: Vec<String> = analysis["not_computed"]
        .as_array()
        .cloned()
        .unwrap_or_default()
        .iter()
        .filter_map(|x| x.as_str().map(esc))
        .collect();
    if !missing.is_empty() {
        write!(
            html,
            "<p class=\"note\">Not computed for look-ahead platoons yet: {}.</p>",
            missing.join("; ")
        )?;
    }
    Ok(())
}
