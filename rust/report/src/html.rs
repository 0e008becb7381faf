//! The self-contained HTML report (inline SVG, no scripts, no external
//! files), built from the files of an output folder only: `summary.json`, `analysis.json`
//! and `stats.csv`. `simulate`, `cosim` and `platoon report` all write it here, so they agree.

use crate::files::write_atomic;
use anyhow::{Context, Result};
use platoon_experiment::InputError;
use plotters::prelude::*;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::Path;

mod sections;
use sections::{lookahead_analysis, ns3_channel, string_norms, write_linear_until};

/// One row of stats.csv.
#[derive(Debug, Clone, Copy)]
struct Row {
    step: usize,
    vehicle: usize,
    pm: f64,
    pv: f64,
    sm: f64,
    sv: f64,
    mlo: f64,
    mhi: f64,
    vlo: f64,
    vhi: f64,
}

fn read_json(dir: &Path, name: &str) -> Result<Value> {
    let path = dir.join(name);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        InputError(format!(
            "{}: cannot read ({e}); is this an output folder of `platoon simulate`?",
            path.display()
        ))
    })?;
    serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))
}

fn read_stats(dir: &Path) -> Result<Vec<Row>> {
    let path = dir.join("stats.csv");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| InputError(format!("{}: cannot read ({e})", path.display())))?;
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let bad = || {
            InputError(format!(
                "{}:{}: expected 10 numeric columns",
                path.display(),
                n + 1
            ))
        };
        if f.len() != 10 {
            return Err(bad().into());
        }
        // An empty simulated field: no data at this point (members missing in SUMO).
        let num = |i: usize| {
            if i >= 4 && f[i].is_empty() {
                Ok(f64::NAN)
            } else {
                f[i].parse::<f64>().map_err(|_| bad())
            }
        };
        rows.push(Row {
            step: f[0].parse().map_err(|_| bad())?,
            vehicle: f[1].parse().map_err(|_| bad())?,
            pm: num(2)?,
            pv: num(3)?,
            sm: num(4)?,
            sv: num(5)?,
            mlo: num(6)?,
            mhi: num(7)?,
            vlo: num(8)?,
            vhi: num(9)?,
        });
    }
    Ok(rows)
}

const W: u32 = 720;
const H: u32 = 300;

type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

/// A vertical marker on the plots of time: the first step of one kind of SUMO event, or where
/// the calibrated test first finds the prediction departing.
#[derive(Debug, Clone, PartialEq)]
struct Mark {
    step: f64,
    label: String,
    color: RGBColor,
    dashed: bool,
}

/// The colours of the SUMO event kinds, in the order they first happened.
const KIND_COLORS: [RGBColor; 6] = [
    RGBColor(230, 120, 0),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// A line chart with an optional band, as an SVG string. `log` plots on a log scale
/// (non-positive values are lifted to the smallest positive one); `marks` are vertical lines
/// (the first step of each kind of SUMO event, and where the test finds a departure).
fn chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    lines: &[Series],
    band: Option<(&[(f64, f64)], &[(f64, f64)])>,
    log: bool,
    marks: &[Mark],
) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (W, H)).into_drawing_area();
        root.fill(&WHITE)?;
        let all = lines
            .iter()
            .flat_map(|l| l.2.iter())
            .chain(band.into_iter().flat_map(|(a, b)| a.iter().chain(b.iter())));
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        let mut min_pos = f64::INFINITY;
        for &(x, y) in all {
            if !y.is_finite() {
                continue;
            }
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
            if y > 0.0 {
                min_pos = min_pos.min(y);
            }
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        // A log axis shows at most 40 decades below the top: a settled platoon's variance
        // decays to round-off (1e-300 and below, subnormal even), where plotters' key
        // points would take minutes, and nothing that far below the top is visible anyway.
        let min_pos = min_pos.max(y1 * 1e-40);
        let lift = |y: f64| if log { y.max(min_pos.min(1e300)) } else { y };
        let caption = (title, ("sans-serif", 16));
        let mut b = ChartBuilder::on(&root);
        b.caption(caption.0, caption.1)
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(72);
        if log && min_pos.is_finite() {
            let top = y1.max(min_pos * 10.0);
            let mut c = b.build_cartesian_2d(x0..x1, (min_pos..top).log_scale())?;
            c.configure_mesh()
                .x_desc(x_label)
                .y_desc(y_label)
                .x_label_formatter(&|x| format!("{x:.0}"))
                .y_label_formatter(&|y| format!("{y:.0e}"))
                .light_line_style(WHITE.mix(0.0))
                .draw()?;
            if let Some((lo, hi)) = band {
                draw_band(&mut c, lo, hi, &lift)?;
            }
            for (name, color, pts) in lines {
                let col = *color;
                c.draw_series(LineSeries::new(
                    pts.iter().map(|&(x, y)| (x, lift(y))),
                    col.stroke_width(2),
                ))?
                .label(*name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], col.stroke_width(2))
                });
            }
            for m in marks {
                draw_mark(&mut c, m, min_pos, top)?;
            }
            c.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
        } else {
            let pad = ((y1 - y0).abs() * 0.05).max(1e-9);
            let mut c = b.build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))?;
            c.configure_mesh()
                .x_desc(x_label)
                .y_desc(y_label)
                .x_label_formatter(&|x| format!("{x:.0}"))
                .light_line_style(WHITE.mix(0.0))
                .draw()?;
            if let Some((lo, hi)) = band {
                draw_band(&mut c, lo, hi, &|y| y)?;
            }
            for (name, color, pts) in lines {
                let col = *color;
                c.draw_series(LineSeries::new(pts.iter().copied(), col.stroke_width(2)))?
                    .label(*name)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], col.stroke_width(2))
                    });
            }
            for m in marks {
                draw_mark(&mut c, m, y0 - pad, y1 + pad)?;
            }
            c.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
        }
        root.present()?;
    }
    Ok(svg)
}

/// A vertical line at the mark's step, dashed or solid, with its label in the legend.
fn draw_mark<DB: DrawingBackend, CT: CoordTranslate<From = (f64, f64)>>(
    c: &mut ChartContext<DB, CT>,
    m: &Mark,
    lo: f64,
    hi: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (k, style) = (m.step, m.color.stroke_width(2));
    let dashes = if m.dashed { 24 } else { 1 };
    let span = hi - lo;
    let ink = if m.dashed { 0.5 } else { 1.0 };
    let pieces = (0..dashes).map(|j| {
        let a = lo + span * j as f64 / dashes as f64;
        PathElement::new(vec![(k, a), (k, a + span * ink / dashes as f64)], style)
    });
    c.draw_series(pieces)?
        .label(format!("{} (step {k:.0})", m.label))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
    Ok(())
}

/// The 99% interval: a shaded band where it is two-sided; where it is one-sided (upper end
/// infinite) only its lower bound, dotted, so the plot does not suggest a bound it lacks.
fn draw_band<DB: DrawingBackend, CT: CoordTranslate<From = (f64, f64)>>(
    c: &mut ChartContext<DB, CT>,
    lo: &[(f64, f64)],
    hi: &[(f64, f64)],
    lift: &dyn Fn(f64) -> f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let fill = RGBColor(31, 119, 180).mix(0.2);
    // Contiguous runs of two-sided points.
    let mut start = 0;
    while start < hi.len() {
        if !hi[start].1.is_finite() {
            start += 1;
            continue;
        }
        let mut end = start;
        while end < hi.len() && hi[end].1.is_finite() {
            end += 1;
        }
        let poly: Vec<(f64, f64)> = hi[start..end]
            .iter()
            .map(|&(x, y)| (x, lift(y)))
            .chain(lo[start..end].iter().rev().map(|&(x, y)| (x, lift(y))))
            .collect();
        c.draw_series(std::iter::once(Polygon::new(poly, fill)))?;
        start = end;
    }
    let one_sided: Vec<(f64, f64)> = lo
        .iter()
        .zip(hi)
        .filter(|(_, h)| !h.1.is_finite())
        .map(|(l, _)| (l.0, lift(l.1)))
        .collect();
    if !one_sided.is_empty() {
        c.draw_series(
            one_sided
                .iter()
                .map(|&p| Circle::new(p, 1, RGBColor(31, 119, 180).filled())),
        )?
        .label("99% lower bound (one-sided)")
        .legend(|(x, y)| Circle::new((x + 8, y), 2, RGBColor(31, 119, 180).filled()));
    }
    Ok(())
}

/// "What SUMO did differently", for a co-simulation: from the first step where SUMO did not
/// do what the linear model does, each kind of event with its count and first occurrence.
/// Returns the first step of each kind, to mark on the plots.
fn write_departures(html: &mut String, d: &Value) -> Result<Vec<Mark>> {
    if !d.is_object() {
        return Ok(vec![]);
    }
    let Some(first) = d["first_step"].as_u64() else {
        html.push_str("<h3>What SUMO did differently</h3><p>Nothing: in every run SUMO realised every command exactly, with no lane change, collision, teleport or missing member.</p>");
        return Ok(vec![]);
    };
    write!(
        html,
        "<h3>What SUMO did differently</h3><p class=\"note\">From <b>step {first}</b> on, SUMO did not do what the linear model does \
         (the dashed lines on the plots mark the first step of each kind): from there the simulated statistics are those of a different system, and \
         a difference from the prediction is not evidence against the theory. Per run and member: <code>departures.json</code>.</p>\
         <table><tr><th>what</th><th>events</th><th>runs</th><th>first step</th><th>run</th><th>vehicle</th></tr>"
    )?;
    let mut marks = vec![];
    for (j, k) in d["kinds"].as_array().into_iter().flatten().enumerate() {
        if let (Some(step), Some(color)) = (k["first_step"].as_f64(), KIND_COLORS.get(j)) {
            marks.push(Mark {
                step,
                label: k["kind"].as_str().unwrap_or("").replace('_', " "),
                color: *color,
                dashed: true,
            });
        }
        write!(
            html,
            "<tr><td style=\"text-align:left\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(k["what"].as_str().unwrap_or("")),
            k["events"],
            k["runs"],
            k["first_step"],
            k["run"],
            if k["vehicle"] == 0 { "leader".to_string() } else { k["vehicle"].to_string() },
        )?;
    }
    html.push_str("</table>");
    Ok(marks)
}

/// A number in three significant digits, scientific where it is far from 1.
fn sci(v: &Value) -> String {
    match v.as_f64() {
        Some(0.0) => "0".into(),
        Some(x) if (1e-3..1e4).contains(&x.abs()) => format!("{x:.3}"),
        Some(x) => format!("{x:.2e}"),
        None => "-".into(),
    }
}

/// `s` with `&`, `<` and `>` escaped for HTML text (every report of this crate).
pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn fmt(v: &Value) -> String {
    match v {
        Value::Null => "–".into(),
        Value::Number(n) => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            if x == x.trunc() && x.abs() < 1e6 {
                format!("{x}")
            } else {
                format!("{x:.5}")
            }
        }
        Value::Bool(b) => b.to_string(),
        Value::String(s) => esc(s),
        other => esc(&other.to_string()),
    }
}

const PRED: RGBColor = RGBColor(214, 39, 40);
const SIM: RGBColor = RGBColor(31, 119, 180);
const REALISED: RGBColor = RGBColor(44, 160, 44);

/// `prediction_profile.csv`, when the co-simulation wrote one: (step, vehicle) → (mean,
/// variance) predicted from the leader's profile, which SUMO did not realise.
fn read_realised_leader(dir: &Path) -> std::collections::BTreeMap<(usize, usize), (f64, f64)> {
    let Ok(text) = std::fs::read_to_string(dir.join("prediction_profile.csv")) else {
        return Default::default();
    };
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let (m, v) = (f.get(2)?.parse().ok()?, f.get(3)?.parse().ok()?);
            Some(((f[0].parse().ok()?, f[1].parse().ok()?), (m, v)))
        })
        .collect()
}

/// "Mean and variance over time" for the first, middle and last vehicle: the prediction, the
/// simulated statistics with their 99% band, the prediction from the profile where SUMO's
/// leader departs from it, and the first SUMO departure marked.
fn over_time(
    html: &mut String,
    rows: &[Row],
    realised: &std::collections::BTreeMap<(usize, usize), (f64, f64)>,
    conditional: bool,
    n: usize,
    marks: &[Mark],
) -> Result<()> {
    // Selected vehicles: first, middle, last.
    let mut chosen = vec![1, n.div_ceil(2), n];
    // Where only the first vehicles are predicted, the last predicted one too.
    if let Some(last) = rows
        .iter()
        .filter(|r| r.pm.is_finite())
        .map(|r| r.vehicle)
        .max()
        .filter(|&v| v < n)
    {
        chosen.insert(2, last);
        chosen.sort_unstable();
    }
    chosen.dedup();
    chosen.retain(|&v| v >= 1);
    html.push_str("<h2>Mean and variance over time</h2><p>");
    html.push_str(if conditional {
        "Red: prediction given each run's recorded leader (Lemma 2 per run), as the ensemble's mixture: the mean of the runs' means, and the mean of their variances plus the spread of their means."
    } else {
        "Red: prediction (Lemma 2)."
    });
    html.push_str(" Blue: simulated, with its 99% interval as the band.");
    if !realised.is_empty() {
        html.push_str(
            " Green: the prediction from the leader's profile, which SUMO did not realise.",
        );
    }
    html.push_str("</p>");
    for v in chosen {
        let mine: Vec<&Row> = rows.iter().filter(|r| r.vehicle == v).collect();
        let xs = |f: fn(&Row) -> f64| -> Vec<(f64, f64)> {
            mine.iter().map(|r| (r.step as f64, f(r))).collect()
        };
        // The prediction from the profile, where SUMO did not realise it.
        let from_leader = |pick: fn(&(f64, f64)) -> f64| -> Vec<(f64, f64)> {
            mine.iter()
                .filter_map(|r| realised.get(&(r.step, v)).map(|p| (r.step as f64, pick(p))))
                .collect()
        };
        let mut mean_lines = vec![
            ("predicted", PRED, xs(|r| r.pm)),
            ("simulated", SIM, xs(|r| r.sm)),
        ];
        let mut var_lines = vec![
            ("predicted", PRED, xs(|r| r.pv)),
            ("simulated", SIM, xs(|r| r.sv)),
        ];
        if !realised.is_empty() {
            mean_lines.push(("predicted from the profile", REALISED, from_leader(|p| p.0)));
            var_lines.push(("predicted from the profile", REALISED, from_leader(|p| p.1)));
        }
        let m = chart(
            &format!("vehicle {v}: mean of ζ"),
            "step k",
            "m",
            &mean_lines,
            Some((&xs(|r| r.mlo), &xs(|r| r.mhi))),
            false,
            marks,
        )?;
        let pos: Vec<f64> = mine
            .iter()
            .flat_map(|r| [r.pv, r.sv])
            .filter(|x| *x > 0.0)
            .collect();
        let (lo, hi) = pos
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(*x), b.max(*x)));
        let log = hi > 0.0 && hi / lo > 100.0;
        let vchart = chart(
            &format!(
                "vehicle {v}: variance of ζ{}",
                if log { " (log scale)" } else { "" }
            ),
            "step k",
            "m²",
            &var_lines,
            Some((&xs(|r| r.vlo), &xs(|r| r.vhi))),
            log,
            marks,
        )?;
        write!(html, "<div>{m}</div><div>{vchart}</div>")?;
    }
    Ok(())
}

/// Writes `report.html` in `dir` from the output files there.
/// The page's head and title, with the report's styles.
fn page_head(html: &mut String, name: &str) -> Result<()> {
    write!(
        html,
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>{t} — predicted vs simulated</title>\
         <style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}}table{{border-collapse:collapse;font-size:13px}}\
         td,th{{border:1px solid #ccc;padding:3px 6px;text-align:right}}th{{background:#f3f3f3}}.ok{{color:#197a19}}.bad{{color:#b00}}.unsure{{color:#a66a00}}\
         .note{{background:#fff6db;border-left:4px solid #e0a800;padding:6px 10px}}</style></head><body>\
         <h1>{t}</h1>",
        t = esc(name)
    )?;
    Ok(())
}

/// `report.html` of an ensemble whose channel gives the theory no chain (a link that never
/// delivered): `why` in place of a verdict, and the channel's section from `fit.json`.
pub fn write_channel_report(dir: &Path, name: &str, why: &str) -> Result<()> {
    let fit = read_json(dir, "fit.json")?;
    let mut html = String::new();
    page_head(&mut html, name)?;
    write!(
        html,
        "<h2 class=\"bad\">No verdict</h2><p class=\"note\">{}.</p>",
        esc(why)
    )?;
    ns3_channel(&mut html, &fit, false)?;
    html.push_str("</body></html>\n");
    write_atomic(dir, "report.html", |w| w.write_all(html.as_bytes()))?;
    Ok(())
}

pub fn write_report(dir: &Path) -> Result<()> {
    let summary = read_json(dir, "summary.json")?;
    let analysis = read_json(dir, "analysis.json")?;
    let rows = read_stats(dir)?;
    let realised = read_realised_leader(dir);
    let n = rows.iter().map(|r| r.vehicle).max().unwrap_or(0);
    let mut html = String::new();
    let name = summary["name"].as_str().unwrap_or("scenario");
    page_head(&mut html, name)?;
    let class = match summary["decision"].as_str() {
        Some("inconclusive") => "unsure",
        _ if summary["confirmed"].as_bool().unwrap_or(false) => "ok",
        _ => "bad",
    };
    write!(
        html,
        "<h2 class=\"{}\">{}</h2><p>{} runs, seed {}, channel model <b>{}</b>. Mean coverage <b>{:.4}</b>, variance coverage <b>{:.4}</b> \
         (fraction of (step, vehicle) points where the prediction lies inside the simulated 99% interval; differences within the round-off of a point, 2<sup>12</sup> ε of the scale it was computed from and here at most {} m and {} m², are not misses). \
         Analysis verdict: <b>{}</b>.</p>",
        class,
        esc(summary["conclusion"].as_str().unwrap_or("")),
        summary["runs"],
        summary["seed"],
        fmt(&summary["channel_model"]),
        summary["mean_coverage"].as_f64().unwrap_or(f64::NAN),
        summary["variance_coverage"].as_f64().unwrap_or(f64::NAN),
        sci(&summary["mean_floor"]),
        sci(&summary["variance_floor"]),
        fmt(match analysis["verdict"].is_null() {
            true => &summary["verdict"],
            false => &analysis["verdict"],
        }),
    )?;
    if let Some(alpha) = summary["alpha"].as_f64() {
        write!(
            html,
            "<p>The decision is a calibrated test ({}): the largest studentised deviation over all points is <b>{}</b> against the bootstrap critical value \
             <b>{:.2}</b> (p = {:.3}; {} resamples of {} groups of runs). A correct prediction is called rejected with probability at most α = {alpha} \
             over all steps and vehicles at once. See docs/monte-carlo.md for what it can and cannot see.</p>",
            esc(summary["test"].as_str().unwrap_or("")),
            match summary["test_statistic"].as_f64() {
                Some(t) if t < 1e6 => format!("{t:.2}"),
                Some(_) => "unbounded (a point the prediction makes deterministic departs)".to_string(),
                None => "-".to_string(),
            },
            summary["critical_value"].as_f64().unwrap_or(f64::NAN),
            summary["p_value"].as_f64().unwrap_or(f64::NAN),
            summary["bootstrap_replicates"],
            summary["bootstrap_groups"],
        )?;
    }
    if let Some(d) = summary["detectable"]["sentence"].as_str() {
        write!(
            html,
            "<p><b>What {} runs can see.</b> {}{}. These are the smallest errors the test would detect with probability 0.9, at the points named \
             (the variance where the runs see it best, the mean at a typical point); below them, a wrong prediction would pass as well as a right one.</p>",
            summary["runs"],
            esc(&d[..1].to_uppercase()),
            esc(&d[1..]),
        )?;
    }
    let assumptions = summary["assumptions"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    for a in &assumptions {
        write!(
            html,
            "<p class=\"note\"><b>Broken assumption.</b> {}</p>",
            fmt(a)
        )?;
    }
    match summary["traffic"].as_str() {
        Some("same") => html.push_str(
            "<p>Traffic: <b>same</b> in every run (sumo.traffic): the runs see the same SUMO draws and differ only through the channel.</p>",
        ),
        Some("per-run") => html.push_str(
            "<p>Traffic: <b>per run</b> (sumo.traffic): each run draws its own background traffic, so the ensemble spans the traffic's randomness too.</p>",
        ),
        _ => {}
    }
    if let Some(only) = summary["simulated_only"].as_str() {
        write!(
            html,
            "<p class=\"note\"><b>Partly predicted.</b> {}{}; the vehicles behind are simulated and shown, \
             but not tested (their predicted columns in <code>stats.csv</code> are NaN).</p>",
            esc(&only[..1].to_uppercase()),
            esc(&only[1..]),
        )?;
    }
    let mut marks = write_departures(&mut html, &summary["sumo_departures"])?;
    if let Some(m) = write_linear_until(&mut html, &summary)? {
        marks.push(m);
    }
    if let Some(step) = summary["first_departure"]["step"].as_f64() {
        marks.push(Mark {
            step,
            label: "test: prediction departs".into(),
            color: BLACK,
            dashed: false,
        });
    }
    let tail = summary["tail_limited_fraction"].as_f64().unwrap_or(0.0);
    if tail > 0.0 {
        write!(
            html,
            "<p class=\"note\"><b>Heavy tails.</b> For {:.0}% of the points the variance was checked one-sided: the fourth moment of the tracking \
             error grows faster than the square of the second (see <code>kurtosis_growth</code> below), so the variance is carried by rare long \
             loss bursts that {} runs rarely contain. The simulation can show the variance is not smaller than predicted, but cannot bound it from above; \
             the simulated variance typically lies below the prediction there. This is a property of the loop, not an error of the theory.</p>",
            100.0 * tail,
            summary["runs"]
        )?;
    }
    // The verdict table from `analyze`.
    let bursty = &analysis["bursty"];
    if analysis["topology"].as_str() == Some("look-ahead") {
        lookahead_analysis(&mut html, &analysis, &summary)?;
    } else if bursty.is_object() {
        let twin = &bursty["independent_in_time"];
        let flips = twin["verdict"] != analysis["verdict"];
        write!(
            html,
            "<h2>Analysis</h2><p>Bursty losses: {} {}-state Markov chain{} (mean burst up to {:.1} steps), analysed exactly as a \
             Markov jump linear system: ρ(Λ_mean) = max ρ(Λ1_i) = {}, ρ(Λ) = max ρ(Λ2_i) = {}; verdict <b>{}</b>.</p>\
             <p class=\"note\"><b>If the losses were independent in time</b> at the same marginal rates (the paper's Assumption 2), \
             the verdict would be <b>{}</b> (ρ(A) = {}, ρ(A⊗A+Δ) = {}).{}</p>",
            if bursty["shared"].as_bool() == Some(true) { "one shared" } else { "an independent" },
            bursty["states"],
            if bursty["shared"].as_bool() == Some(true) { " for all links" } else { " per link" },
            bursty["longest_burst"].as_f64().unwrap_or(f64::NAN),
            fmt(&analysis["rho_mean"]),
            fmt(&analysis["rho_variance"]),
            fmt(&analysis["verdict"]),
            fmt(&twin["verdict"]),
            fmt(&twin["rho_mean"]),
            fmt(&twin["rho_variance"]),
            if flips { " Burstiness alone changes the verdict." } else { "" },
        )?;
    } else {
        write!(
            html,
            "<h2>Analysis</h2><p>rho(A) = {}, rho(A⊗A+Δ) = {}.</p>",
            fmt(&analysis["rho_mean"]),
            fmt(&analysis["rho_variance"])
        )?;
    }
    let sv = summary["vehicles"].as_array().cloned().unwrap_or_default();
    if analysis["topology"].as_str() != Some("look-ahead") {
        for f in analysis["failed"].as_array().cloned().unwrap_or_default() {
            write!(html, "<p class=\"bad\">{}</p>", fmt(&f))?;
        }
        let (r1, r2) = if bursty.is_object() {
            ("ρ(Λ1_i)", "ρ(Λ2_i)")
        } else {
            ("ρ(α)", "ρ(α⊗α+δ)")
        };
        write!(html, "<table><tr><th>i</th><th>strategy</th><th>p</th><th>{r1}</th><th>{r2}</th><th>M_a zeros</th><th>M_b zeros</th><th>mean conv.</th><th>var. conv.</th><th>stationary mean</th><th>stationary var.</th><th>mean cov.</th><th>var. cov.</th><th>kurtosis growth</th></tr>")?;
        for (i, v) in analysis["vehicles"]
            .as_array()
            .cloned()
            .unwrap_or_default()
            .iter()
            .enumerate()
        {
            let s = sv.get(i).cloned().unwrap_or(Value::Null);
            write!(
            html,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            fmt(&v["index"]),
            fmt(&v["strategy"]),
            fmt(&v["p"]),
            fmt(&v["rho_alpha"]),
            fmt(&v["rho_second_moment"]),
            fmt(&v["ma_zeros_at_1"]),
            fmt(&v["mb_zeros_at_1"]),
            fmt(&v["mean_converges"]),
            fmt(&v["variance_converges"]),
            fmt(&v["stationary_mean"]),
            fmt(&v["stationary_variance"]),
            fmt(&s["mean_coverage"]),
            fmt(&s["variance_coverage"]),
            fmt(&s["kurtosis_growth"]),
        )?;
        }
        html.push_str("</table>");
    }

    // An ns-3 co-simulation: the channel the chains were fitted to.
    if dir.join("fit.json").exists() && dir.join("traces.csv").exists() {
        let fit = read_json(dir, "fit.json")?;
        let rejected = summary["decision"].as_str() == Some("rejected");
        ns3_channel(&mut html, &fit, rejected)?;
    }
    over_time(
        &mut html,
        &rows,
        &realised,
        summary["leader_conditional"].as_bool() == Some(true),
        n,
        &marks,
    )?;
    // String (in)stability: peaks against the vehicle index.
    let peak = |key: &str| -> Vec<(f64, f64)> {
        sv.iter()
            .map(|v| {
                (
                    v["index"].as_f64().unwrap_or(0.0),
                    v[key].as_f64().unwrap_or(0.0),
                )
            })
            .collect()
    };
    let pm = chart(
        "peak |mean of ζ| along the string",
        "vehicle i",
        "m",
        &[
            ("predicted", PRED, peak("peak_predicted_abs_mean")),
            ("simulated", SIM, peak("peak_simulated_abs_mean")),
        ],
        None,
        false,
        &[],
    )?;
    let pv = chart(
        "peak variance of ζ along the string",
        "vehicle i",
        "m²",
        &[
            ("predicted", PRED, peak("peak_predicted_variance")),
            ("simulated", SIM, peak("peak_simulated_variance")),
        ],
        None,
        false,
        &[],
    )?;
    write!(html, "<h2>Along the string</h2><p>Peaks that grow with the vehicle index show string instability (the paper's Fig. plot:ho_string).</p><div>{pm}</div><div>{pv}</div>")?;
    string_norms(&mut html, &analysis["string_stability"])?;
    html.push_str("<p style=\"color:#777;font-size:12px\">Generated by platoon report from summary.json, analysis.json and stats.csv.</p></body></html>\n");
    write_atomic(dir, "report.html", |w| w.write_all(html.as_bytes()))?;
    Ok(())
}
