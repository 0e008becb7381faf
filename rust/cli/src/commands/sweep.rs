//! `platoon sweep`: the MSS verdict over a grid of scenario parameters, as in the paper's
//! MSS-region figure (`plot:surf_plots`).
//!
//! Each `--set PATH=LO:HI:N` is one axis: `N` evenly spaced values from `LO` to `HI` for the
//! field at `PATH` of the scenario file (`vehicles.1.p`, `channels.shock`,
//! `vehicles.2.controller.gain`, ...). A number in the path picks an entry of an array of
//! tables, counting from 1: `vehicles.2` is the second `[[vehicles]]` table. Every grid point is
//! the scenario file with those values put in, validated as a whole file (a bad value is an
//! error that names the field and the point), and analysed (Theorems 1 and 2). Points are
//! analysed in parallel; the output does not depend on the thread count.
//!
//! Outputs: `sweep.csv`, `sweep.json`, and for one or two axes `rho_mean.svg`,
//! `rho_variance.svg`, `mss_region.svg` and `report.html`, which shows them.
//!
//! With an [`Ensemble`] (`--runs R`, and `--cosim` for SUMO), every grid point is also run:
//! `R` Monte-Carlo runs of the linear model, or `R` co-simulation runs over the workers, one
//! point after another, each in `points/<index>/` with the files of `simulate` or `cosim`; the
//! sweep's CSV and JSON then carry each point's coverage and conclusion.

use crate::output::{ensure_dir, write_atomic};
use crate::InputError;
use anyhow::{Context, Result};
use platoon_mss::conditions::Decision;
use platoon_scenario::{OverrideError, Overrides, Scenario};
use plotters::prelude::*;
use rayon::prelude::*;
use serde::Serialize;
use std::path::Path;

/// Grid points at most, so that a typo in `N` does not run for hours.
const MAX_POINTS: usize = 4_000_000;

/// One `--set` axis.
#[derive(Debug, Clone, Serialize)]
pub struct Axis {
    pub path: String,
    pub values: Vec<f64>,
}

/// Parses `PATH=LO:HI:N` (or `PATH=V` for a single value).
pub fn parse_axis(spec: &str) -> Result<Axis, InputError> {
    let bad = |why: &str| {
        InputError(format!(
            "--set {spec:?}: {why}; expected PATH=LO:HI:N, e.g. vehicles.1.p=0.5:1.0:51"
        ))
    };
    let (path, range) = spec.split_once('=').ok_or_else(|| bad("no '='"))?;
    let path = path.trim();
    if path.is_empty() || path.split('.').any(str::is_empty) {
        return Err(bad("empty field name in the path"));
    }
    let parts: Vec<&str> = range.split(':').map(str::trim).collect();
    let num = |s: &str, what: &str| -> Result<f64, InputError> {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(&format!("{what} {s:?} is not a finite number")))
    };
    let values = match parts.as_slice() {
        [v] => vec![num(v, "value")?],
        [lo, hi, n] => {
            let (lo, hi) = (num(lo, "LO")?, num(hi, "HI")?);
            let n: usize = n
                .parse()
                .ok()
                .filter(|&n| n >= 1)
                .ok_or_else(|| bad(&format!("N {n:?} is not an integer >= 1")))?;
            if n == 1 {
                vec![lo]
            } else {
                (0..n)
                    .map(|j| lo + (hi - lo) * j as f64 / (n - 1) as f64)
                    .collect()
            }
        }
        _ => return Err(bad("the range has the wrong number of parts")),
    };
    Ok(Axis {
        path: path.to_string(),
        values,
    })
}

/// Runs at every grid point besides the analysis.
pub struct Ensemble {
    pub runs: usize,
    /// `Some`: co-simulate in SUMO with these options; `None`: Monte Carlo on the linear model.
    pub cosim: Option<super::cosim::Args>,
}

/// What an ensemble at one grid point concluded (from its `summary.json`).
#[derive(Debug, Clone, Serialize)]
struct Checked {
    folder: String,
    mean_coverage: f64,
    variance_coverage: f64,
    conclusion: String,
}

/// The verdict at one grid point.
#[derive(Debug, Clone, Serialize)]
struct Point {
    values: Vec<f64>,
    /// `ρ(A)`, Theorem 1's mean condition.
    rho_mean: Option<f64>,
    /// `ρ(A ⊗ A + Δ)`, the second-moment condition.
    rho_variance: Option<f64>,
    mean: &'static str,
    variance: &'static str,
    mss: &'static str,
    /// With `--skip-invalid`: why the scenario at this point is not valid (then the decisions
    /// are `"invalid"` and the radii empty).
    #[serde(skip_serializing_if = "Option::is_none")]
    invalid: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ensemble: Option<Checked>,
}

fn word(d: Decision) -> &'static str {
    match d {
        Decision::Holds => "holds",
        Decision::Fails => "fails",
        Decision::Undetermined => "undetermined",
    }
}

#[derive(Serialize)]
struct SweepJson<'a> {
    scenario: String,
    axes: &'a [Axis],
    what: &'static str,
    points: &'a [Point],
}

pub fn run(
    scenario: &Path,
    sets: &[String],
    out: &Path,
    ensemble: Option<Ensemble>,
    skip_invalid: bool,
) -> Result<()> {
    // The file itself must be a valid scenario before anything is swept.
    let (base, base_scenario) = Overrides::load(scenario)?;
    if sets.is_empty() {
        return Err(InputError("give at least one --set PATH=LO:HI:N".into()).into());
    }
    let axes: Vec<Axis> = sets
        .iter()
        .map(|s| parse_axis(s))
        .collect::<Result<_, _>>()?;
    for (j, a) in axes.iter().enumerate() {
        if axes[..j].iter().any(|b| b.path == a.path) {
            return Err(InputError(format!("--set {}: the same field twice", a.path)).into());
        }
        // Check the path once, with the first value, for a clear error before the grid runs.
        base.check(&a.path, a.values[0])
            .map_err(|e| InputError(format!("--set {e}")))?;
    }
    let total = axes
        .iter()
        .try_fold(1usize, |n, a| n.checked_mul(a.values.len()))
        .filter(|&n| n <= MAX_POINTS)
        .ok_or_else(|| InputError(format!("the grid has more than {MAX_POINTS} points")))?;
    ensure_dir(out)?;
    let bar = crate::files::progress_bar(total, "sweep");
    // Point j: the first axis varies slowest.
    let coords = |mut j: usize| -> Vec<f64> {
        let mut v = vec![0.0; axes.len()];
        for (d, a) in axes.iter().enumerate().rev() {
            v[d] = a.values[j % a.values.len()];
            j /= a.values.len();
        }
        v
    };
    let results: Vec<Result<(Option<Scenario>, Point), String>> = (0..total)
        .into_par_iter()
        .map(|j| {
            let values = coords(j);
            let sets: Vec<(&str, f64)> = axes
                .iter()
                .zip(&values)
                .map(|(a, v)| (a.path.as_str(), *v))
                .collect();
            // Lines of the edited copy mean nothing to the user: the field and the message.
            let s = match base.apply(&sets) {
                Ok(s) => s,
                Err(OverrideError::Path { path, message }) => {
                    return Err(format!("{path}: {message}"))
                }
                Err(OverrideError::Invalid(e)) => {
                    let why = format!("field `{}`: {}", e.field, e.message);
                    if !skip_invalid {
                        return Err(format!("{}: {why}", e.file));
                    }
                    bar.inc(1);
                    return Ok((
                        None,
                        Point {
                            values,
                            rho_mean: None,
                            rho_variance: None,
                            mean: "invalid",
                            variance: "invalid",
                            mss: "invalid",
                            invalid: Some(why),
                            ensemble: None,
                        },
                    ));
                }
            };
            let an = platoon_mss::analyze(&s.platoon());
            bar.inc(1);
            Ok((
                Some(s),
                Point {
                    values,
                    rho_mean: an.rho_mean,
                    rho_variance: an.rho_variance,
                    mean: word(an.mean),
                    variance: word(an.variance),
                    mss: word(an.mss),
                    invalid: None,
                    ensemble: None,
                },
            ))
        })
        .collect();
    bar.finish_and_clear();
    let mut points = Vec::with_capacity(total);
    let mut scenarios = Vec::with_capacity(total);
    for (j, r) in results.into_iter().enumerate() {
        match r {
            Ok((s, p)) => {
                points.push(p);
                scenarios.push(s);
            }
            Err(e) => {
                let at: Vec<String> = axes
                    .iter()
                    .zip(coords(j))
                    .map(|(a, v)| format!("{} = {v}", a.path))
                    .collect();
                return Err(InputError(format!("at grid point {}: {e}", at.join(", "))).into());
            }
        }
    }

    if let Some(e) = &ensemble {
        // The ensembles, one grid point after another (each one parallel inside).
        for (j, (p, s)) in points.iter_mut().zip(&scenarios).enumerate() {
            let Some(s) = s else { continue };
            let folder = format!("points/{j:05}");
            let dir = out.join(&folder);
            let at: Vec<String> = axes
                .iter()
                .zip(&p.values)
                .map(|(a, v)| format!("{} = {v}", a.path))
                .collect();
            eprintln!("grid point {} of {total}: {}", j + 1, at.join(", "));
            let summary = match &e.cosim {
                None => super::simulate::run(s, e.runs, None, 0, &dir),
                Some(args) => super::cosim::run(
                    s,
                    super::cosim::Args {
                        runs: e.runs,
                        out: dir.clone(),
                        ..args.clone()
                    },
                ),
            }
            .with_context(|| format!("at grid point {}", at.join(", ")))?;
            p.ensemble = Some(Checked {
                folder,
                mean_coverage: summary.mean_coverage,
                variance_coverage: summary.variance_coverage,
                conclusion: summary.conclusion,
            });
        }
    }
    write_atomic(out, "sweep.csv", |w| {
        for a in &axes {
            write!(w, "{},", a.path)?;
        }
        write!(w, "rho_mean,rho_variance,mean,variance,mss")?;
        if ensemble.is_some() {
            write!(w, ",runs_folder,mean_coverage,variance_coverage,conclusion")?;
        }
        writeln!(w)?;
        let num = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
        for p in &points {
            for v in &p.values {
                write!(w, "{v},")?;
            }
            write!(
                w,
                "{},{},{},{},{}",
                num(p.rho_mean),
                num(p.rho_variance),
                p.mean,
                p.variance,
                p.mss
            )?;
            if let Some(c) = &p.ensemble {
                write!(
                    w,
                    ",{},{},{},\"{}\"",
                    c.folder,
                    c.mean_coverage,
                    c.variance_coverage,
                    c.conclusion.replace('"', "'")
                )?;
            }
            writeln!(w)?;
        }
        Ok(())
    })?;
    let json = SweepJson {
        scenario: scenario.display().to_string(),
        axes: &axes,
        what: "per grid point: rho_mean = rho(A) (Theorem 1, mean), rho_variance = rho(A kron A + Delta) (second moment) (for bursty links the radii of the per-mode operators, max rho(Lambda1_i) and max rho(Lambda2_i)), and the decisions of analyze (mean, variance, mss: holds, fails or undetermined at the tolerance; invalid, with the reason, for points skipped by --skip-invalid); the first axis varies slowest",
        points: &points,
    };
    write_atomic(out, "sweep.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &json)?;
        writeln!(w)
    })?;
    let holds = points.iter().filter(|p| p.mss == "holds").count();
    let invalid = points.iter().filter(|p| p.invalid.is_some()).count();
    let mut written = vec!["sweep.csv".to_string(), "sweep.json".to_string()];
    if axes.len() <= 2 {
        let markov = base_scenario.platoon().markov_links().is_some();
        let figures = figures(&axes, &points, markov)?;
        for (name, svg) in &figures {
            write_atomic(out, name, |w| w.write_all(svg.as_bytes()))?;
            written.push(name.clone());
        }
        let html = report_html(&base_scenario, &axes, &points, &figures);
        write_atomic(out, "report.html", |w| w.write_all(html.as_bytes()))?;
        written.push("report.html".into());
    }
    eprintln!(
        "{}: {total} grid points{}, MSS at {holds} ({:.1}%); wrote {} in {}",
        base_scenario.name,
        if invalid > 0 {
            format!(" ({invalid} with no valid scenario, skipped)")
        } else {
            String::new()
        },
        100.0 * holds as f64 / total as f64,
        written.join(", "),
        out.display()
    );
    Ok(())
}

const W: u32 = 640;
const H: u32 = 520;

/// A colour for `ρ` on a scale centred on the stability boundary: blue below 1, red above.
fn rho_colour(rho: Option<f64>, lo: f64, hi: f64) -> RGBColor {
    let Some(r) = rho else {
        return RGBColor(160, 160, 160);
    };
    if r < 1.0 {
        let t = ((r - lo) / (1.0 - lo).max(1e-12)).clamp(0.0, 1.0);
        RGBColor((40.0 + 190.0 * t) as u8, (90.0 + 150.0 * t) as u8, 230)
    } else {
        let t = ((r - 1.0) / (hi - 1.0).max(1e-12)).clamp(0.0, 1.0);
        RGBColor(230, (230.0 - 170.0 * t) as u8, (200.0 - 160.0 * t) as u8)
    }
}

fn region_colour(mss: &str) -> RGBColor {
    match mss {
        "holds" => RGBColor(70, 150, 90),
        "fails" => RGBColor(235, 235, 235),
        "invalid" => RGBColor(150, 150, 170),
        _ => RGBColor(240, 170, 40),
    }
}

/// The figures; `markov`: the radii are those of the per-mode moment operators of bursty
/// links (`ρ(Λ_mean)`, `ρ(Λ)`), and the titles say so.
fn figures(axes: &[Axis], points: &[Point], markov: bool) -> Result<Vec<(String, String)>> {
    let mut out = Vec::new();
    type Pick = fn(&Point) -> Option<f64>;
    let (mean_title, var_title) = if markov {
        (
            "ρ(Λ_mean): mean (bursty links, per-mode first moment)",
            "ρ(Λ): second moment (bursty links, per-mode)",
        )
    } else {
        ("ρ(A): mean (Theorem 1)", "ρ(A⊗A+Δ): second moment")
    };
    let fields: [(&str, &str, Pick); 2] = [
        ("rho_mean.svg", mean_title, |p| p.rho_mean),
        ("rho_variance.svg", var_title, |p| p.rho_variance),
    ];
    for (name, title, pick) in fields {
        let vals: Vec<f64> = points.iter().filter_map(pick).collect();
        let lo = vals.iter().copied().fold(f64::INFINITY, f64::min).min(1.0);
        let hi = vals
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
            .max(1.0);
        let svg = if axes.len() == 2 {
            heat_map(axes, points, title, |p| rho_colour(pick(p), lo, hi))?
        } else {
            line_plot(axes, points, title, pick, lo, hi)?
        };
        out.push((name.to_string(), svg));
    }
    if axes.len() == 2 {
        out.push((
            "mss_region.svg".into(),
            heat_map(
                axes,
                points,
                "MSS region (green: MSS; orange: undetermined; slate: no valid scenario)",
                |p| region_colour(p.mss),
            )?,
        ));
    }
    Ok(out)
}

fn cell_edges(v: &[f64]) -> Vec<f64> {
    if v.len() == 1 {
        return vec![v[0] - 0.5, v[0] + 0.5];
    }
    let mut e = vec![v[0] - (v[1] - v[0]) / 2.0];
    e.extend(v.windows(2).map(|w| (w[0] + w[1]) / 2.0));
    e.push(v[v.len() - 1] + (v[v.len() - 1] - v[v.len() - 2]) / 2.0);
    e
}

fn heat_map(
    axes: &[Axis],
    points: &[Point],
    title: &str,
    colour: impl Fn(&Point) -> RGBColor,
) -> Result<String> {
    let (xa, ya) = (&axes[0], &axes[1]);
    let (xe, ye) = (cell_edges(&xa.values), cell_edges(&ya.values));
    let (x0, x1) = (xe[0].min(xe[xe.len() - 1]), xe[0].max(xe[xe.len() - 1]));
    let (y0, y1) = (ye[0].min(ye[ye.len() - 1]), ye[0].max(ye[ye.len() - 1]));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (W, H)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(xa.path.as_str())
            .y_desc(ya.path.as_str())
            .draw()?;
        let ny = ya.values.len();
        chart.draw_series(points.iter().enumerate().map(|(j, p)| {
            let (ix, iy) = (j / ny, j % ny);
            Rectangle::new(
                [(xe[ix], ye[iy]), (xe[ix + 1], ye[iy + 1])],
                colour(p).filled(),
            )
        }))?;
        root.present()?;
    }
    Ok(svg)
}

fn line_plot(
    axes: &[Axis],
    points: &[Point],
    title: &str,
    pick: fn(&Point) -> Option<f64>,
    lo: f64,
    hi: f64,
) -> Result<String> {
    let xa = &axes[0];
    let (x0, x1) = xa
        .values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let (x0, x1) = if x0 == x1 {
        (x0 - 0.5, x1 + 0.5)
    } else {
        (x0, x1)
    };
    let pad = 0.05 * (hi - lo).max(1e-3);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (W, H)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(x0..x1, (lo - pad)..(hi + pad))?;
        chart
            .configure_mesh()
            .x_desc(xa.path.as_str())
            .y_desc("spectral radius")
            .draw()?;
        chart.draw_series(LineSeries::new([(x0, 1.0), (x1, 1.0)], RED.stroke_width(1)))?;
        chart.draw_series(LineSeries::new(
            points
                .iter()
                .filter_map(|p| pick(p).map(|r| (p.values[0], r))),
            BLUE.stroke_width(2),
        ))?;
        root.present()?;
    }
    Ok(svg)
}

fn report_html(
    s: &Scenario,
    axes: &[Axis],
    points: &[Point],
    figures: &[(String, String)],
) -> String {
    let esc = |t: &str| {
        t.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
    };
    let holds = points.iter().filter(|p| p.mss == "holds").count();
    let undetermined = points.iter().filter(|p| p.mss == "undetermined").count();
    let mut h = String::new();
    h.push_str("<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>");
    h.push_str(&esc(&s.name));
    h.push_str(" — sweep</title><style>body{font-family:sans-serif;max-width:1340px;margin:2em auto}figure{display:inline-block;margin:0 1em 1em 0}</style></head><body>");
    h.push_str(&format!(
        "<h1>{} — MSS over a parameter grid</h1>",
        esc(&s.name)
    ));
    h.push_str("<p>Axes: ");
    let desc: Vec<String> = axes
        .iter()
        .map(|a| {
            format!(
                "<code>{}</code> from {} to {} ({} values)",
                esc(&a.path),
                a.values[0],
                a.values[a.values.len() - 1],
                a.values.len()
            )
        })
        .collect();
    h.push_str(&desc.join("; "));
    h.push_str(&format!(
        ".</p><p>MSS (Theorems 1 and 2) holds at {holds} of {} grid points ({:.1}%); undetermined at the tolerance at {undetermined}. ",
        points.len(),
        100.0 * holds as f64 / points.len() as f64
    ));
    h.push_str("Colours of the radii: blue below 1, white at 1, red above; grey where the radius could not be computed. The numbers are in <code>sweep.csv</code> and <code>sweep.json</code>.</p>");
    for (name, svg) in figures {
        h.push_str(&format!(
            "<figure>{svg}<figcaption>{}</figcaption></figure>",
            esc(name)
        ));
    }
    h.push_str("</body></html>\n");
    h
}
