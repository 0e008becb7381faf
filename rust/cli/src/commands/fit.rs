//! `platoon fit`: loss models fitted to a loss trace, per link or pooled, compared by
//! log-likelihood and BIC (`platoon_fit`). Every fit is made before anything is written, so
//! bad input leaves the output folder as it was.

use crate::output::{ensure_dir, print, write_atomic};
use crate::InputError;
use anyhow::Result;
use platoon_fit::{bernoulli, gilbert, hidden, HiddenFit, HiddenOptions, Interval};
use serde_json::json;
use std::fmt::Write as _;
use std::path::Path;

/// One group's fits: a link's runs, or every sequence of the trace when pooled.
struct Group {
    /// The link, or `None` pooled.
    link: Option<usize>,
    bernoulli: platoon_fit::BernoulliFit,
    gilbert: Option<platoon_fit::GilbertFit>,
    hidden: Option<HiddenFit>,
    /// A Gilbert–Elliott fit's intervals (`p_good_to_bad`, `p_bad_to_good`, `loss_good`,
    /// `loss_bad`), from the observed information; `None` where it cannot identify them.
    intervals: Option<[Interval; 4]>,
    /// Why a model could not be fitted (said, not a NaN).
    unfitted: Vec<String>,
}

fn interval(i: &Interval) -> serde_json::Value {
    json!({"estimate": i.estimate, "low": i.low, "high": i.high})
}

fn show(i: &Interval) -> String {
    format!("{:.4} [{:.4}, {:.4}]", i.estimate, i.low, i.high)
}

pub fn run(
    trace_path: &Path,
    pooled: bool,
    states: usize,
    confidence: f64,
    out: Option<&Path>,
) -> Result<()> {
    let name = trace_path.display().to_string();
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(InputError(format!(
            "--confidence = {confidence}: a confidence level is in (0, 1)"
        ))
        .into());
    }
    let text = std::fs::read_to_string(trace_path)
        .map_err(|e| InputError(format!("{name}: cannot read the trace: {e}")))?;
    let trace = platoon_fit::trace::parse(&text, &name).map_err(|e| InputError(e.to_string()))?;
    let options = HiddenOptions {
        states,
        ..HiddenOptions::default()
    };
    let groups: Vec<(Option<usize>, Vec<&[bool]>)> = if pooled {
        vec![(None, trace.all())]
    } else {
        trace
            .links()
            .into_iter()
            .map(|l| (Some(l), trace.of_link(l)))
            .collect()
    };
    let mut fits = Vec::new();
    for (link, seqs) in groups {
        let what = link.map_or("the pooled links".to_string(), |l| format!("link {l}"));
        let b =
            bernoulli(&seqs, confidence).map_err(|e| InputError(format!("{name}: {what}: {e}")))?;
        let mut unfitted = Vec::new();
        let g = gilbert(&seqs, confidence)
            .map_err(|e| unfitted.push(format!("Gilbert: {e}")))
            .ok();
        let h = match hidden(&seqs, &options) {
            Ok(h) => Some(h),
            Err(e @ platoon_fit::FitError::Option { .. }) => {
                return Err(InputError(format!("--{e}")).into())
            }
            Err(e) => {
                unfitted.push(format!("{states}-state hidden chain: {e}"));
                None
            }
        };
        let intervals = h
            .as_ref()
            .and_then(|h| platoon_fit::hidden::intervals(&seqs, h, confidence));
        fits.push(Group {
            link,
            bernoulli: b,
            gilbert: g,
            hidden: h,
            intervals,
            unfitted,
        });
    }
    let mut text = format!(
        "{name}: {} links, {} runs, {} beacons; {}\n",
        trace.links().len(),
        trace.runs(),
        trace.beacons(),
        if pooled {
            "one fit for every link"
        } else {
            "one fit per link"
        }
    );
    let mut groups_json = Vec::new();
    for f in &fits {
        let who = f.link.map_or("pooled".to_string(), |l| format!("link {l}"));
        let mut models = vec![("Bernoulli", f.bernoulli.log_likelihood, f.bernoulli.bic())];
        writeln!(
            text,
            "{who}: Bernoulli p = {} (ln L {:.2}, BIC {:.2})",
            show(&f.bernoulli.p),
            f.bernoulli.log_likelihood,
            f.bernoulli.bic()
        )?;
        if let Some(g) = &f.gilbert {
            models.push(("Gilbert", g.log_likelihood, g.bic()));
            writeln!(
                text,
                "  Gilbert p_good_to_bad = {}, p_bad_to_good = {} (ln L {:.2}, BIC {:.2})",
                show(&g.p_good_to_bad),
                show(&g.p_bad_to_good),
                g.log_likelihood,
                g.bic()
            )?;
        }
        if let Some(h) = &f.hidden {
            let label = if h.states() == 2 {
                "Gilbert–Elliott"
            } else {
                "hidden chain"
            };
            models.push((label, h.log_likelihood, h.bic()));
            if let (2, Some(iv)) = (h.states(), &f.intervals) {
                writeln!(
                    text,
                    "  Gilbert–Elliott p_good_to_bad = {}, p_bad_to_good = {}, loss_good = {}, loss_bad = {} (ln L {:.2}, BIC {:.2}{})",
                    show(&iv[0]),
                    show(&iv[1]),
                    show(&iv[2]),
                    show(&iv[3]),
                    h.log_likelihood,
                    h.bic(),
                    if h.converged { "" } else { "; EM stopped before converging" }
                )?;
            } else if h.states() == 2 {
                writeln!(
                    text,
                    "  Gilbert–Elliott p_good_to_bad = {:.4}, p_bad_to_good = {:.4}, loss_good = {:.4}, loss_bad = {:.4} (ln L {:.2}, BIC {:.2}{}; no intervals: a parameter on the boundary, or the trace does not identify all four)",
                    h.transition[0][1],
                    h.transition[1][0],
                    h.loss[0],
                    h.loss[1],
                    h.log_likelihood,
                    h.bic(),
                    if h.converged { "" } else { "; EM stopped before converging" }
                )?;
            } else {
                writeln!(
                    text,
                    "  {}-state hidden chain, losses {:?} (ln L {:.2}, BIC {:.2})",
                    h.states(),
                    h.loss,
                    h.log_likelihood,
                    h.bic()
                )?;
            }
        }
        for u in &f.unfitted {
            writeln!(text, "  not fitted: {u}")?;
        }
        let best = models
            .iter()
            .min_by(|a, b| a.2.total_cmp(&b.2))
            .map(|m| m.0)
            .unwrap();
        writeln!(text, "  best by BIC: {best}")?;
        groups_json.push(json!({
            "link": f.link,
            "beacons": f.bernoulli.beacons,
            "best_by_bic": best,
            "bernoulli": {"p": interval(&f.bernoulli.p), "log_likelihood": f.bernoulli.log_likelihood, "bic": f.bernoulli.bic()},
            "gilbert": f.gilbert.as_ref().map(|g| json!({
                "p_good_to_bad": interval(&g.p_good_to_bad),
                "p_bad_to_good": interval(&g.p_bad_to_good),
                "log_likelihood": g.log_likelihood,
                "bic": g.bic(),
            })),
            "hidden": f.hidden.as_ref().map(|h| json!({
                "states": h.states(),
                "transition": h.transition,
                "loss": h.loss,
                "arrival_rate": h.arrival_rate(),
                "log_likelihood": h.log_likelihood,
                "bic": h.bic(),
                "iterations": h.iterations,
                "converged": h.converged,
                "intervals": f.intervals.as_ref().map(|iv| json!({
                    "what": "from the observed information on the logit scale, at the level of confidence",
                    "p_good_to_bad": interval(&iv[0]),
                    "p_bad_to_good": interval(&iv[1]),
                    "loss_good": interval(&iv[2]),
                    "loss_bad": interval(&iv[3]),
                })),
            })),
            "not_fitted": f.unfitted,
        }));
    }
    let hidden: Vec<(usize, &HiddenFit)> = fits
        .iter()
        .filter_map(|f| Some((f.link.unwrap_or(1), f.hidden.as_ref()?)))
        .collect();
    let table = if hidden.len() == fits.len() {
        platoon_fit::channels_table(&hidden, pooled)
    } else {
        None
    };
    if let Some(dir) = out {
        ensure_dir(dir)?;
        let doc = json!({
            "trace": name,
            "pooled": pooled,
            "confidence": confidence,
            "states": states,
            "links": trace.links(),
            "runs": trace.runs(),
            "beacons": trace.beacons(),
            "fits": groups_json,
        });
        write_atomic(dir, "fit.json", |w| {
            serde_json::to_writer_pretty(&mut *w, &doc)?;
            writeln!(w)
        })?;
        match &table {
            Some(t) => {
                let header = format!(
                    "# The Gilbert–Elliott chain fitted by `platoon fit` ({}) to\n# {name}\n# Paste it into a scenario; its vehicles' `p` may be left out (it must equal the\n# chain's stationary arrival rate if given).\n",
                    if pooled { "one chain for every link" } else { "one chain per link, link 1 first" }
                );
                write_atomic(dir, "fit.toml", |w| write!(w, "{header}{t}"))?;
                writeln!(
                    text,
                    "wrote {}/fit.json and {}/fit.toml",
                    dir.display(),
                    dir.display()
                )?;
            }
            None => {
                writeln!(
                    text,
                    "wrote {}/fit.json (no fit.toml: it needs a 2-state fit of every link, and links 1..N unless pooled)",
                    dir.display()
                )?;
            }
        }
    }
    print(&text)
}
