//! `platoon design`: the search of `platoon-design` with a progress bar, then its files:
//! `best.toml` and `front-NN.toml` (scenario files every other command reads), `design.csv`
//! (every point evaluated), `front.csv`, `design.json` and `report.html`. Everything is
//! computed before anything is written, so bad input leaves the folder as it was.

use crate::output::{ensure_dir, print, write_atomic};
use crate::InputError;
use anyhow::Result;
use platoon_design::{Choices, Designed, Figures, Objective, Outcome};
use platoon_scenario::Document;
use serde_json::json;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

pub fn run(scenario: &Path, out: &Path, choices: &Choices) -> Result<()> {
    let s = match Document::load(scenario)? {
        Document::Paper(s) => *s,
        Document::LookAhead(_) => {
            return Err(InputError(format!(
                "{}: design of look-ahead presets (`controller = {{ preset = ... }}`) is not built yet; it takes the paper's loops (docs/design.md)",
                scenario.display()
            ))
            .into())
        }
    };
    if let Some(why) = s.no_chain_to("design") {
        return Err(InputError(why).into());
    }
    let started = Instant::now();
    // The budget is known once the space is: the bar starts at the default and is resized.
    let bar = crate::files::progress_bar_of(
        choices
            .evaluations
            .unwrap_or(platoon_design::space::DEFAULT_EVALUATIONS),
        "design",
        "evaluations",
    );
    let o = platoon_design::design(&s, choices, &|done, total| {
        bar.set_length(total.max(done) as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    ensure_dir(out)?;
    // Front files of an earlier design in the folder would read as this one's.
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
    write_atomic(out, "design.csv", |w| {
        w.write_all(design_csv(&o).as_bytes())
    })?;
    write_atomic(out, "front.csv", |w| w.write_all(front_csv(&o).as_bytes()))?;
    let json = design_json(&s.name, scenario, &o, seconds);
    write_atomic(out, "design.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &json)?;
        Ok(writeln!(w)?)
    })?;
    let summary = summary_lines(&s.name, &o, seconds);
    let html = report(&s.name, &o, &summary)?;
    write_atomic(out, "report.html", |w| w.write_all(html.as_bytes()))?;
    let mut text = summary.join("\n");
    text.push('\n');
    for (what, a, b) in comparison(&o) {
        writeln!(text, "  {what:<34} {a:>26} {b:>26}")?;
    }
    writeln!(
        text,
        "wrote {}: best.toml, {} front designs, design.csv, front.csv, design.json, report.html",
        out.display(),
        o.front.len()
    )?;
    print(&text)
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

fn strategy_name(s: Option<platoon_mss::Strategy>) -> &'static str {
    s.map_or("custom", |s| s.name())
}

fn design_csv(o: &Outcome) -> String {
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

fn front_csv(o: &Outcome) -> String {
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

fn design_json(name: &str, path: &Path, o: &Outcome, seconds: f64) -> serde_json::Value {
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
            "strategy": o.space.file_strategy.map_or("custom", |s| s.name()),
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
fn comparison(o: &Outcome) -> Vec<(String, String, String)> {
    let (a, b) = (&o.file, &o.best.figures);
    let best = &o.search.evaluations[o.best.evaluation];
    let mut rows = vec![(
        "strategy".to_string(),
        o.space
            .file_strategy
            .map_or("custom", |s| s.name())
            .to_string(),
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

fn summary_lines(name: &str, o: &Outcome, seconds: f64) -> Vec<String> {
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
    let plot = platoon_report::design::FrontPlot {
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
    platoon_report::design::report_html(name, summary, &comparison(o), &plot, &rows, &header)
}
