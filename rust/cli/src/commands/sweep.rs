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
//! `rho_variance.svg`, `mss_region.svg`, `string_region.svg` and `report.html`, which shows
//! them.
//!
//! With an [`Ensemble`] (`--runs R`, and `--cosim` for SUMO), every grid point is also run:
//! `R` Monte-Carlo runs of the linear model, or `R` co-simulation runs over the workers, one
//! point after another, each in `points/<index>/` with the files of `simulate` or `cosim`; the
//! sweep's CSV and JSON then carry each point's coverage and conclusion.

use crate::output::{ensure_dir, write_atomic};
use crate::InputError;
use anyhow::{Context, Result};
use platoon_experiment::sweep::{Axis, Checked, Grid, Point, SweepError};
use platoon_report::sweep::Radii;
use platoon_scenario::Overrides;
use serde::Serialize;
use std::path::Path;

/// Runs at every grid point besides the analysis.
pub struct Ensemble {
    pub runs: usize,
    /// `Some`: co-simulate in SUMO with these options; `None`: Monte Carlo on the linear model.
    pub cosim: Option<crate::experiments::CosimArgs>,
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
    if let platoon_scenario::Document::LookAhead(la) = platoon_scenario::Document::load(scenario)? {
        let la = super::drawn_lookahead(la, "sweep")?;
        let base = Overrides::of_source(&la.source, &la.path)?;
        let grid = Grid::new(&base, sets).map_err(|e| InputError(e.0))?;
        ensure_dir(out)?;
        let bar = crate::files::progress_bar(grid.total, "sweep");
        let analysed = grid.analyze_lookahead(&base, skip_invalid, &|| bar.inc(1));
        bar.finish_and_clear();
        let (scenarios, mut points): (Vec<_>, Vec<_>) =
            analysed.map_err(|e| InputError(e.0))?.into_iter().unzip();
        if let Some(e) = &ensemble {
            // The presets' ensembles, as `simulate` (or `cosim` on SUMO's CC model) runs them.
            run_points(&grid, out, &mut points, &scenarios, |s, dir| {
                match &e.cosim {
                    None => crate::experiments::simulate_lookahead(
                        s,
                        e.runs,
                        0,
                        platoon_experiment::DEFAULT_ALPHA,
                        dir,
                    ),
                    Some(args) => crate::experiments::cosim_lookahead(
                        s,
                        e.runs,
                        0,
                        platoon_experiment::DEFAULT_ALPHA,
                        args,
                        dir,
                    ),
                }
            })?;
        }
        return write_outputs(
            scenario,
            out,
            &grid.axes,
            &points,
            ensemble.is_some(),
            &la.name,
            Radii::LookAhead,
        );
    }
    let (base, base_scenario) = Overrides::load(scenario)?;
    // The grid's verdicts are the chain's: with ns-3 or a trace there is none before a fit
    // (an ensemble at every point would fit its own, but the region would still be of none).
    if let Some(why) = base_scenario.no_chain_to("sweep") {
        return Err(InputError(why).into());
    }
    let bad = |e: SweepError| InputError(e.0);
    let grid = Grid::new(&base, sets).map_err(bad)?;
    let (axes, total) = (&grid.axes, grid.total);
    ensure_dir(out)?;
    let bar = crate::files::progress_bar(total, "sweep");
    let analysed = grid.analyze(&base, skip_invalid, &|| bar.inc(1));
    bar.finish_and_clear();
    let (scenarios, mut points): (Vec<_>, Vec<_>) = analysed.map_err(bad)?.into_iter().unzip();

    if let Some(e) = &ensemble {
        run_points(&grid, out, &mut points, &scenarios, |s, dir| {
            match &e.cosim {
                None => crate::experiments::simulate(
                    s,
                    e.runs,
                    0,
                    platoon_experiment::DEFAULT_ALPHA,
                    dir,
                ),
                Some(args) => {
                    crate::experiments::ensemble_options(s, e.runs, 0, args).and_then(|o| {
                        crate::experiments::cosim(s, &o, 0, platoon_experiment::DEFAULT_ALPHA, dir)
                    })
                }
            }
        })?;
    }
    let radii = match base_scenario.platoon().markov_links() {
        Some(_) => Radii::Markov,
        None => Radii::Paper,
    };
    write_outputs(
        scenario,
        out,
        axes,
        &points,
        ensemble.is_some(),
        &base_scenario.name,
        radii,
    )
}

/// The ensembles, one grid point after another (each one parallel inside), each in
/// `points/<index>/`, its coverage and conclusion put in the point.
fn run_points<S>(
    grid: &Grid,
    out: &Path,
    points: &mut [Point],
    scenarios: &[Option<S>],
    run: impl Fn(&S, &Path) -> Result<platoon_experiment::Summary>,
) -> Result<()> {
    for (j, (p, s)) in points.iter_mut().zip(scenarios).enumerate() {
        let Some(s) = s else { continue };
        let folder = format!("points/{j:05}");
        let at = grid.describe(&p.values);
        eprintln!("grid point {} of {}: {at}", j + 1, grid.total);
        let summary = run(s, &out.join(&folder)).with_context(|| format!("at grid point {at}"))?;
        p.ensemble = Some(Checked {
            folder,
            mean_coverage: summary.mean_coverage,
            variance_coverage: summary.variance_coverage,
            conclusion: summary.conclusion,
        });
    }
    Ok(())
}

/// `sweep.csv`, `sweep.json`, and for one or two axes the figures and `report.html` (without
/// the string-stability region for look-ahead platoons, where it is not computed yet).
fn write_outputs(
    scenario: &Path,
    out: &Path,
    axes: &[Axis],
    points: &[Point],
    ensemble: bool,
    name: &str,
    radii: Radii,
) -> Result<()> {
    let total = points.len();
    write_atomic(out, "sweep.csv", |w| {
        for a in axes {
            write!(w, "{},", a.path)?;
        }
        write!(
            w,
            "rho_mean,rho_variance,mean,variance,mss,ideal_hinf,mean_hinf,second_moment_gain,string_stable,string_reason"
        )?;
        if ensemble {
            write!(w, ",runs_folder,mean_coverage,variance_coverage,conclusion")?;
        }
        writeln!(w)?;
        let num = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
        for p in points {
            for v in &p.values {
                write!(w, "{v},")?;
            }
            write!(
                w,
                "{},{},{},{},{},{},{},{},{},{}",
                num(p.rho_mean),
                num(p.rho_variance),
                p.mean,
                p.variance,
                p.mss,
                num(p.ideal_hinf),
                num(p.mean_hinf),
                num(p.second_moment_gain),
                p.string_stable,
                p.string_reason
                    .as_ref()
                    .map_or(String::new(), |r| format!("\"{r}\""))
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
        axes,
        what: "per grid point: rho_mean = rho(A) (Theorem 1, mean), rho_variance = rho(A kron A + Delta) (second moment) (for bursty links the radii of the per-mode operators, max rho(Lambda1_i) and max rho(Lambda2_i)), and the decisions of analyze (mean, variance, mss: holds, fails or undetermined at the tolerance; invalid, with the reason, for points skipped by --skip-invalid); ideal_hinf and mean_hinf, the largest H-inf norm along the string of the transfer from a predecessor's position to the own with perfect links and for the mean under the losses, second_moment_gain, the largest mean-square gain (the same with the losses' variance, independent Bernoulli links), and string_stable (holds when every one that applies is at most 1; fails when one is inf: a loop unstable with perfect links, or a moment diverging, which string_reason says in words); for a look-ahead platoon (Plexe's presets) rho_mean is the largest rho(alpha_i), rho_variance the largest per-vehicle second-moment radius, and the string-stability columns are string stability with a leader input (ideal_hinf, mean_hinf and second_moment_gain the largest gains from the leader's acceleration to a follower's, with perfect links, of the mean and in mean square; docs/lookahead.md); the first axis varies slowest",
        points,
    };
    write_atomic(out, "sweep.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &json)?;
        writeln!(w)
    })?;
    let holds = points.iter().filter(|p| p.mss == "holds").count();
    let invalid = points.iter().filter(|p| p.invalid.is_some()).count();
    let mut written = vec!["sweep.csv".to_string(), "sweep.json".to_string()];
    if axes.len() <= 2 {
        let figures: Vec<(String, String)> = platoon_report::sweep::figures(axes, points, radii)?;
        for (name, svg) in &figures {
            write_atomic(out, name, |w| w.write_all(svg.as_bytes()))?;
            written.push(name.clone());
        }
        let html = platoon_report::sweep::report_html(name, radii, axes, points, &figures);
        write_atomic(out, "report.html", |w| w.write_all(html.as_bytes()))?;
        written.push("report.html".into());
    }
    eprintln!(
        "{}: {total} grid points{}, MSS at {holds} ({:.1}%); wrote {} in {}",
        name,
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
