//! Look-ahead platoons at scale (issue 35's cost target: leader–predecessor within 2× of
//! predecessor-following): `platoon analyze` and `platoon predict` as child processes on Plexe's
//! CACC file (`sumo_scenarios/plexe/cacc.toml`, two links per follower) scaled up, each beside
//! the paper's homogeneous example (`homogeneous-p090.toml`, one link) at the same N and horizon
//! as the baseline, timed with its peak resident memory ([`super::long::measured`]). The ratio
//! is the baseline's time over the look-ahead's: below 0.5 the target is missed.

use super::long::{measured, scaled};
use super::Row;
use anyhow::{Context, Result};
use std::path::Path;

/// `sumo_scenarios/plexe/cacc.toml` with `count` followers over `steps` steps, into `dir`.
fn cacc(dir: &Path, count: usize, steps: usize) -> Result<std::path::PathBuf> {
    let text = std::fs::read_to_string("sumo_scenarios/plexe/cacc.toml")
        .context("sumo_scenarios/plexe/cacc.toml (run the bench from the repository root)")?;
    let text = text
        .replace("count = 7\n", &format!("count = {count}\n"))
        .replace("steps = 600\n", &format!("steps = {steps}\n"));
    anyhow::ensure!(
        text.contains(&format!("count = {count}\n"))
            && text.contains(&format!("steps = {steps}\n")),
        "cacc.toml no longer has `count = 7` and `steps = 600` to scale"
    );
    // The scene is for `cosim` and names its network relative to the shipped file: the
    // analysis does not read it, so the copy leaves it out.
    let text = match (text.find("\n[sumo]"), text.find("\n[expect]")) {
        (Some(a), Some(b)) if a < b => format!("{}{}", &text[..a], &text[b..]),
        _ => text,
    };
    let file = dir.join(format!("cacc-n{count}-k{steps}.toml"));
    std::fs::write(&file, text)?;
    Ok(file)
}

/// The rows: analyze at N = 1,000 and 10,000, predict at N = 1,000 (and 100 with `quick`) over
/// 200 steps, each against the paper's loop at the same N.
pub(super) fn lookahead(rows: &mut Vec<Row>, out: &Path, quick: bool) -> Result<()> {
    let dir = out.join("lookahead");
    std::fs::create_dir_all(&dir)?;
    let steps = 200;
    for n in [1_000usize, 10_000] {
        let (la, paper) = (cacc(&dir, n, steps)?, scaled(&dir, n, steps)?);
        let (s, mb) = measured(&["analyze", la.to_str().unwrap(), "--json"])?;
        let (b, bmb) = measured(&["analyze", paper.to_str().unwrap(), "--json"])?;
        println!("analyze N = {n}: leader-predecessor CACC {s:.2} s, peak {mb:.0} MB; predecessor-following {b:.2} s, peak {bmb:.0} MB");
        rows.push(Row::vs(
            format!("analyze, CACC leader-predecessor (baseline: the paper's predecessor-following at the same N), peak {mb:.0} MB against {bmb:.0} MB (target: ratio >= 0.5)"),
            n,
            s,
            b,
        ));
    }
    let n = if quick { 100 } else { 1_000 };
    let (la, paper) = (cacc(&dir, n, steps)?, scaled(&dir, n, steps)?);
    let (o1, o2) = (dir.join("predict-la"), dir.join("predict-paper"));
    let (s, mb) = measured(&[
        "predict",
        la.to_str().unwrap(),
        "--out",
        o1.to_str().unwrap(),
    ])?;
    let (b, bmb) = measured(&[
        "predict",
        paper.to_str().unwrap(),
        "--out",
        o2.to_str().unwrap(),
    ])?;
    println!("predict N = {n}, K = {steps}: leader-predecessor CACC {s:.1} s, peak {mb:.0} MB; predecessor-following {b:.1} s, peak {bmb:.0} MB");
    rows.push(Row::vs(
        format!("predict K = {steps}, CACC leader-predecessor (baseline: predecessor-following at the same N), peak {mb:.0} MB against {bmb:.0} MB (target: ratio >= 0.5)"),
        n,
        s,
        b,
    ));
    let _ = std::fs::remove_dir_all(&o1);
    let _ = std::fs::remove_dir_all(&o2);
    Ok(())
}
