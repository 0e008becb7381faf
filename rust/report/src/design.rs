//! `platoon design`'s files, for the CLI and the Python API alike ([`write`]): the designs as
//! scenario files, `design.csv` (every point evaluated), `front.csv`, `design.json`, and
//! `report.html` with the Pareto front (an SVG scatter, plotters) and the side-by-side table of
//! the file's design and the best one. The numbers come from `platoon-design`, analysed from
//! the written files' text.

use crate::files::{ensure_dir, write_atomic};
use anyhow::Result;
use platoon_design::{Designed, Figures, Objective, Outcome};
use plotters::prelude::*;
use serde_json::json;
use std::path::Path;

/// Writes every file of a design into `out` (front files of an earlier design there are
/// removed first: they would read as this one's) and returns the summary's lines.
pub fn write(
    out: &Path,
    name: &str,
    scenario: &Path,
    o: &Outcome,
    seconds: f64,
) -> Result<Vec<String>> {
    ensure_dir(out)?;
    for entry in std::fs::read_dir(out)?.flatten() {
        let n = entry.file_name().to_string_lossy().to_string();
        if n.starts_with("front-") && n.ends_with(".toml") {
            std::fs::remove_file(entry.path())?;
        }
    }
    write_atomic(out, "best.toml", |w| w.write_all(o.best.text.as_bytes()))?;
    for d in &o.front {
        write_atomic(out, &format!("{}.toml", d.stem), |w| {
            w.write_all(d.text.as_bytes())
        })?;
    }
    write_atomic(out, "design.csv", |w| w.write_all(design_csv(o).as_bytes()))?;
    write_atomic(out, "front.csv", |w| w.write_all(front_csv(o).as_bytes()))?;
    let json = design_json(name, scenario, o, seconds);
    write_atomic(out, "design.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &json)?;
        writeln!(w)
    })?;
    let summary = summary_lines(name, o, seconds);
    let html = report(name, o, &summary)?;
    write_atomic(out, "report.html", |w| w.write_all(html.as_bytes()))?;
    Ok(summary)
}

/// What the front figure shows, in the objectives' own units (larger-is-better ones as they
/// are, not negated).
pub struct FrontPlot {
    pub x_label: String,
    pub y_label: String,
    /// Every feasible evaluated point.
    pub evaluated: Vec<(f64, f64)>,
    /// The front's designs, in order along it.
    pub front: Vec<(f64, f64)>,
    /// The file's own design, where it is feasible.
    pub file: Option<(f64, f64)>,
    pub best: Option<(f64, f64)>,
}

/// The front as an SVG string.
pub fn front_svg(p: &FrontPlot) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (820, 480)).into_drawing_area();
        root.fill(&WHITE)?;
        // The axes frame the front and the two marked designs: points evaluated near a
        // stability edge have variances many decades larger, and would flatten the front.
        let framed: Vec<(f64, f64)> = p
            .front
            .iter()
            .chain(p.file.iter())
            .chain(p.best.iter())
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        let range = |v: &mut dyn Iterator<Item = f64>| {
            let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            });
            if !lo.is_finite() {
                return (0.0, 1.0);
            }
            let pad = ((hi - lo).abs() * 0.25).max(hi.abs().max(1e-12) * 1e-3);
            (lo - pad, hi + pad)
        };
        let (x0, x1) = range(&mut framed.iter().map(|q| q.0));
        let (y0, y1) = range(&mut framed.iter().map(|q| q.1));
        let inside = |&(x, y): &(f64, f64)| x >= x0 && x <= x1 && y >= y0 && y <= y1;
        let evaluated: Vec<(f64, f64)> = p.evaluated.iter().copied().filter(inside).collect();
        let label = |v: &f64| {
            if v.abs() >= 1e4 || (v.abs() < 1e-3 && *v != 0.0) {
                format!("{v:.2e}")
            } else {
                format!("{v:.4}")
            }
        };
        let mut c = ChartBuilder::on(&root)
            .caption(
                "The Pareto front among the feasible designs evaluated",
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        c.configure_mesh()
            .x_desc(p.x_label.as_str())
            .y_desc(p.y_label.as_str())
            .x_label_formatter(&label)
            .y_label_formatter(&label)
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        let grey = RGBColor(170, 170, 170);
        c.draw_series(
            evaluated
                .iter()
                .map(|&(x, y)| Circle::new((x, y), 2, grey.filled())),
        )?
        .label("evaluated, feasible (within these axes)")
        .legend(move |(x, y)| Circle::new((x + 8, y), 3, grey.filled()));
        let red = RGBColor(214, 39, 40);
        c.draw_series(LineSeries::new(
            p.front.iter().copied(),
            red.stroke_width(2),
        ))?;
        c.draw_series(
            p.front
                .iter()
                .map(|&(x, y)| Circle::new((x, y), 4, red.filled())),
        )?
        .label("front (front-NN.toml)")
        .legend(move |(x, y)| Circle::new((x + 8, y), 4, red.filled()));
        let blue = RGBColor(31, 119, 180);
        if let Some(f) = p.file {
            c.draw_series(std::iter::once(TriangleMarker::new(f, 8, blue.filled())))?
                .label("the file's design")
                .legend(move |(x, y)| TriangleMarker::new((x + 8, y), 6, blue.filled()));
        }
        if let Some(b) = p.best {
            c.draw_series(std::iter::once(Cross::new(b, 8, BLACK.stroke_width(3))))?
                .label("best.toml")
                .legend(move |(x, y)| Cross::new((x + 8, y), 6, BLACK.stroke_width(2)));
        }
        c.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    Ok(svg)
}

/// The report page: the summary lines, the comparison table (rows of figure, the file's
/// value, the best's value) and the front.
pub fn report_html(
    name: &str,
    summary: &[String],
    table: &[(String, String, String)],
    front: &FrontPlot,
    front_rows: &[Vec<String>],
    front_header: &[String],
) -> Result<String> {
    use crate::html::esc;
    let mut h = String::new();
    h.push_str("<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>");
    h.push_str(&esc(name));
    h.push_str(" — design</title><style>body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}td:first-child,th:first-child{text-align:left}</style></head><body>");
    h.push_str(&format!(
        "<h1>{} — design from the conditions</h1>",
        esc(name)
    ));
    for line in summary {
        h.push_str(&format!("<p>{}</p>", esc(line)));
    }
    h.push_str("<h2>The file's design against the best</h2><table><tr><th>figure</th><th>the file's design</th><th>best.toml</th></tr>");
    for (what, a, b) in table {
        h.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(what),
            esc(a),
            esc(b)
        ));
    }
    h.push_str("</table><p>Every figure is computed by the exact analysis from the written file (never by simulation); a figure that does not exist says why.</p>");
    h.push_str("<h2>The Pareto front</h2>");
    h.push_str(&front_svg(front)?);
    h.push_str("<table><tr>");
    for c in front_header {
        h.push_str(&format!("<th>{}</th>", esc(c)));
    }
    h.push_str("</tr>");
    for r in front_rows {
        h.push_str("<tr>");
        for c in r {
            h.push_str(&format!("<td>{}</td>", esc(c)));
        }
        h.push_str("</tr>");
    }
    h.push_str("</table><p>The numbers are in <code>front.csv</code>, <code>design.csv</code> (every point evaluated) and <code>design.json</code>.</p></body></html>\n");
    Ok(h)
}

fn num(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v}"))
}

fn word(x: Option<bool>) -> &'static str {
    match x {
        Some(true) => "true",
        Some(false) => "false",
        None => "undetermined",
    }
}

/// The figures' CSV columns, after the point's own.
const FIGURE_COLUMNS: &str = "mss,rho_mean,rho_variance,loss_tolerance,loss_unstable_from,peak_variance,stationary_variance,ideal_hinf,mean_hinf,gamma,ideal_string_stable,mean_string_stable,variance_string_stable,reasons";

fn figure_cells(f: &Figures) -> String {
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},\"{}\"",
        f.mss,
        f.rho_mean,
        f.rho_variance,
        num(f.loss_tolerance.map(|t| t.loss)),
        num(f.loss_tolerance.map(|t| t.unstable_from)),
        num(f.peak_variance),
        num(f.stationary_variance),
        num(f.ideal_hinf),
        num(f.mean_hinf),
        num(f.gamma),
        word(f.ideal_string_stable),
        word(f.mean_string_stable),
        word(f.variance_string_stable),
        f.reasons.join("; ").replace('"', "'")
    )
}

/// A design's strategy (or link compensation), or "the file's" where it keeps the file's
/// own (a `custom` loop, a preset without a choice).
fn strategy_name(s: Option<&'static str>) -> &'static str {
    s.unwrap_or("the file's")
}

pub fn design_csv(o: &Outcome) -> String {
    let mut t = String::from("phase,run,strategy,");
    for p in &o.space.parameters {
        t += &format!("{},", p.path);
    }
    t += "valid,feasible,";
    t += FIGURE_COLUMNS;
    t.push('\n');
    for e in &o.search.evaluations {
        t += &format!("{},{},{},", e.phase, e.run, strategy_name(e.strategy));
        for v in &e.values {
            t += &format!("{v},");
        }
        match &e.figures {
            Ok(f) => t += &format!("true,{},{}\n", e.feasible, figure_cells(f)),
            Err(why) => {
                t += &format!(
                    "false,false,{}\"{}\"\n",
                    ",".repeat(FIGURE_COLUMNS.split(',').count() - 1),
                    why.replace('"', "'")
                )
            }
        }
    }
    t
}

pub fn front_csv(o: &Outcome) -> String {
    let mut t = String::from("file,strategy,");
    for p in &o.space.parameters {
        t += &format!("{},", p.path);
    }
    t += "feasible,";
    t += FIGURE_COLUMNS;
    t.push('\n');
    for d in &o.front {
        let e = &o.search.evaluations[d.evaluation];
        t += &format!("{}.toml,{},", d.stem, strategy_name(e.strategy));
        for v in &e.values {
            t += &format!("{v},");
        }
        t += &format!("{},{}\n", d.feasible, figure_cells(&d.figures));
    }
    t
}

fn designed_json(o: &Outcome, d: &Designed) -> serde_json::Value {
    let e = &o.search.evaluations[d.evaluation];
    json!({
        "file": format!("{}.toml", d.stem),
        "strategy": strategy_name(e.strategy),
        "values": o.space.parameters.iter().zip(&e.values).map(|(p, v)| (p.path.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
        "feasible": d.feasible,
        "figures": d.figures,
    })
}

pub fn design_json(name: &str, path: &Path, o: &Outcome, seconds: f64) -> serde_json::Value {
    let sp = &o.space;
    json!({
        "scenario": name,
        "file": path.display().to_string(),
        "objective": sp.objective.name(),
        "maximised": sp.objective.maximised(),
        "front_objectives": sp.front.map(Objective::name),
        "constraints": sp.constraints.iter().map(|c| c.name()).collect::<Vec<_>>(),
        "always": "mean-square stable at the file's own channel",
        "parameters": sp.parameters.iter().map(|p| json!({"path": p.path, "lo": p.lo, "hi": p.hi, "file": p.initial})).collect::<Vec<_>>(),
        "strategies": sp.strategies.iter().map(|s| strategy_name(*s)).collect::<Vec<_>>(),
        "seed": sp.seed,
        "starts": sp.starts,
        "budget": sp.evaluations,
        "evaluated": o.search.evaluations.len(),
        "feasible_evaluated": o.search.evaluations.iter().filter(|e| e.feasible).count(),
        "bisection_tolerance": platoon_design::BISECTION_TOL,
        "seconds": seconds,
        "file_design": {
            "strategy": strategy_name(o.space.file_strategy),
            "values": sp.parameters.iter().map(|p| (p.path.clone(), json!(p.initial))).collect::<serde_json::Map<_, _>>(),
            "feasible": platoon_design::search::miss(sp, &o.file).is_none(),
            "figures": o.file,
        },
        "best_feasible": o.best_feasible,
        "best": designed_json(o, &o.best),
        "front": o.front.iter().map(|d| designed_json(o, d)).collect::<Vec<_>>(),
    })
}

/// An objective's value as read (the tolerance, the margins as they are).
fn show(obj: Objective, f: &Figures) -> String {
    match (obj, obj.value(f)) {
        (Objective::LossTolerance, Some(v)) => match f.loss_tolerance {
            Some(t) if t.unstable_from > t.loss => {
                format!("{v:.4} (unstable from {:.4})", t.unstable_from)
            }
            _ => format!("{v:.4} (stable at every rate of this channel)"),
        },
        (_, Some(v)) => format!("{v:.6}"),
        (_, None) => {
            let key = match obj {
                Objective::LossTolerance => "loss_tolerance",
                Objective::PeakVariance => "peak_variance",
                Objective::StationaryVariance => "stationary_variance",
                Objective::IdealHinf => "ideal_hinf",
                Objective::MeanHinf => "mean_hinf",
                Objective::Gamma => "gamma",
                _ => "",
            };
            f.reasons
                .iter()
                .find_map(|r| r.strip_prefix(&format!("{key}: ")))
                .map_or("none".into(), |r| format!("none: {r}"))
        }
    }
}

/// The side-by-side rows: figure, the file's design, the best.
pub fn comparison(o: &Outcome) -> Vec<(String, String, String)> {
    let (a, b) = (&o.file, &o.best.figures);
    let best = &o.search.evaluations[o.best.evaluation];
    let mut rows = vec![(
        o.space.choice_key.to_string(),
        strategy_name(o.space.file_strategy).to_string(),
        strategy_name(best.strategy).to_string(),
    )];
    for (p, v) in o.space.parameters.iter().zip(&best.values) {
        rows.push((p.path.clone(), format!("{}", p.initial), format!("{v:.6}")));
    }
    rows.push((
        "mean-square stable".into(),
        a.mss.to_string(),
        b.mss.to_string(),
    ));
    for obj in Objective::ALL {
        rows.push((obj.name().to_string(), show(obj, a), show(obj, b)));
    }
    if o.space.lookahead {
        rows.push((
            "string stable (ideal, mean, variance)".into(),
            "not computed for look-ahead platoons yet".into(),
            "not computed for look-ahead platoons yet".into(),
        ));
        return rows;
    }
    rows.push((
        "string stable (ideal, mean, variance)".into(),
        format!(
            "{}, {}, {}",
            word(a.ideal_string_stable),
            word(a.mean_string_stable),
            word(a.variance_string_stable)
        ),
        format!(
            "{}, {}, {}",
            word(b.ideal_string_stable),
            word(b.mean_string_stable),
            word(b.variance_string_stable)
        ),
    ));
    rows
}

pub fn summary_lines(name: &str, o: &Outcome, seconds: f64) -> Vec<String> {
    let sp = &o.space;
    let mut constraints = vec!["mean-square stable at the file's channel".to_string()];
    constraints.extend(sp.constraints.iter().map(|c| c.name().to_string()));
    let mut lines = vec![
        format!(
            "design of {name}: {} {}, subject to {}",
            if sp.objective.maximised() { "maximise" } else { "minimise" },
            sp.objective.name(),
            constraints.join(", ")
        ),
        format!(
            "  {} free numbers, {} strategies; {} evaluations ({} feasible), seed {}, in {seconds:.1} s; loss tolerance by bisection to {}",
            sp.parameters.len(),
            sp.strategies.len(),
            o.search.evaluations.len(),
            o.search.evaluations.iter().filter(|e| e.feasible).count(),
            sp.seed,
            platoon_design::BISECTION_TOL
        ),
    ];
    if o.best_feasible {
        lines.push(format!(
            "  best.toml: {} = {}, analysed again from the file",
            sp.objective.name(),
            show(sp.objective, &o.best.figures)
        ));
    } else {
        let miss = platoon_design::search::miss(sp, &o.best.figures).unwrap_or(0.0);
        lines.push(format!(
            "  no design in the space meets the constraints: best.toml is the closest, missing by {miss:.3e} (the sum of rho - 1 where a condition fails and of each norm - 1 past the constraint); {}",
            o.best.figures.reasons.join("; ")
        ));
    }
    lines.push(format!(
        "  front: {} designs of {} against {} (front.csv, front-NN.toml, report.html)",
        o.front.len(),
        sp.front[0].name(),
        sp.front[1].name()
    ));
    lines
}

fn report(name: &str, o: &Outcome, summary: &[String]) -> Result<String> {
    let [a, b] = o.space.front;
    let xy = |f: &Figures| Some((a.value(f)?, b.value(f)?));
    let plot = FrontPlot {
        x_label: a.name().into(),
        y_label: b.name().into(),
        evaluated: o
            .search
            .evaluations
            .iter()
            .filter(|e| e.feasible)
            .filter_map(|e| xy(e.figures.as_ref().ok()?))
            .collect(),
        front: o.front.iter().filter_map(|d| xy(&d.figures)).collect(),
        file: platoon_design::search::miss(&o.space, &o.file)
            .is_none()
            .then(|| xy(&o.file))
            .flatten(),
        best: o.best_feasible.then(|| xy(&o.best.figures)).flatten(),
    };
    let header: Vec<String> = ["file", "strategy", a.name(), b.name()]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let rows: Vec<Vec<String>> = o
        .front
        .iter()
        .map(|d| {
            vec![
                format!("{}.toml", d.stem),
                strategy_name(o.search.evaluations[d.evaluation].strategy).into(),
                show(a, &d.figures),
                show(b, &d.figures),
            ]
        })
        .collect();
    report_html(name, summary, &comparison(o), &plot, &rows, &header)
}
