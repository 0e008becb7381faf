//! The figures and the HTML page of a sweep (`platoon sweep`, one or two axes): `ρ` heat maps
//! or line plots on a scale centred on the stability boundary, and the MSS region, drawn with
//! plotters as SVG.

use anyhow::Result;
use platoon_experiment::sweep::{Axis, Point};
use plotters::prelude::*;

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
pub fn figures(axes: &[Axis], points: &[Point], radii: Radii) -> Result<Vec<(String, String)>> {
    let mut out = Vec::new();
    type Pick = fn(&Point) -> Option<f64>;
    let (mean_title, var_title) = match radii {
        Radii::Markov => (
            "ρ(Λ_mean): mean (bursty links, per-mode first moment)",
            "ρ(Λ): second moment (bursty links, per-mode)",
        ),
        Radii::Paper => ("ρ(A): mean (Theorem 1)", "ρ(A⊗A+Δ): second moment"),
        Radii::LookAhead => (
            "ρ(M): mean (look-ahead, max over vehicles of ρ(α_i))",
            "second moment (look-ahead, max over vehicles)",
        ),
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
        out.push((
            "string_region.svg".into(),
            heat_map(
                axes,
                points,
                match radii {
                    Radii::LookAhead => "String-stable region with a leader input (green: every gain from the leader's acceleration ≤ 1)",
                    _ => "String-stable region (green: every ‖T_i‖∞ ≤ 1, perfect links and the mean)",
                },
                |p| region_colour(p.string_stable),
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

/// Which conditions a sweep's radii are: the paper's (Theorems 1 and 2), the Markov jump linear
/// system's (bursty links), or a look-ahead platoon's per-vehicle conditions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Radii {
    Paper,
    Markov,
    LookAhead,
}

pub fn report_html(
    name: &str,
    radii: Radii,
    axes: &[Axis],
    points: &[Point],
    figures: &[(String, String)],
) -> String {
    use crate::html::esc;
    let holds = points.iter().filter(|p| p.mss == "holds").count();
    let undetermined = points.iter().filter(|p| p.mss == "undetermined").count();
    let mut h = String::new();
    h.push_str("<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>");
    h.push_str(&esc(name));
    h.push_str(" — sweep</title><style>body{font-family:sans-serif;max-width:1340px;margin:2em auto}figure{display:inline-block;margin:0 1em 1em 0}</style></head><body>");
    h.push_str(&format!(
        "<h1>{} — MSS over a parameter grid</h1>",
        esc(name)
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
        ".</p><p>MSS ({}) holds at {holds} of {} grid points ({:.1}%); undetermined at the tolerance at {undetermined}. ",
        match radii {
            Radii::LookAhead => "the per-vehicle conditions of docs/lookahead.md, with the zeros at z = 1",
            _ => "Theorems 1 and 2",
        },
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
