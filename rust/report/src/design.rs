//! `platoon design`'s report: the Pareto front of the two front objectives over every
//! feasible point evaluated (an SVG scatter, plotters), and the side-by-side table of the
//! file's design and the best one. Plain data in, HTML out: the numbers come from
//! `platoon-design`, analysed from the written files.

use anyhow::Result;
use plotters::prelude::*;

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
        let all: Vec<(f64, f64)> = p
            .evaluated
            .iter()
            .chain(&p.front)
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
            let pad = ((hi - lo).abs() * 0.05).max(hi.abs().max(1e-12) * 1e-3);
            (lo - pad, hi + pad)
        };
        let (x0, x1) = range(&mut all.iter().map(|q| q.0));
        let (y0, y1) = range(&mut all.iter().map(|q| q.1));
        let mut c = ChartBuilder::on(&root)
            .caption(
                "Pareto front over every feasible design evaluated",
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        c.configure_mesh()
            .x_desc(p.x_label.as_str())
            .y_desc(p.y_label.as_str())
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        let grey = RGBColor(170, 170, 170);
        c.draw_series(
            p.evaluated
                .iter()
                .map(|&(x, y)| Circle::new((x, y), 2, grey.filled())),
        )?
        .label("evaluated, feasible")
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
    let esc = |t: &str| {
        t.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
    };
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
