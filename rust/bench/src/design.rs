//! `platoon bench --only design`: issue 36's targets, measured. The paper's section 5.2
//! setting (N = 10, h = 4, G = 1/(z − 1), the structured K free in its gain, zeros and poles,
//! the five strategies): the largest loss tolerance under γ ≤ 1, in under 60 s, beside a
//! random search of the same number of evaluations (the baseline: the same exact figures at
//! uniformly drawn points and strategies, what one would write without an optimiser), the time
//! and the best tolerance each finds. The bursty example (`gilbert-elliott-bursts.toml`): the
//! largest stationary loss rate at its burstiness.

use super::*;
use platoon_design::{Choices, Needs, Space};

fn load(rel: &str) -> Result<platoon_scenario::Document> {
    Ok(platoon_scenario::Document::load(
        &crate::project_root().join(rel),
    )?)
}

/// `n` uniformly drawn points (and strategies) of `space`: the best feasible value of the
/// space's objective found, and how many points were feasible.
fn random_search(s: &platoon_scenario::Document, space: &Space, n: usize) -> Result<(f64, usize)> {
    use platoon_channel::rng::{mix, uniform};
    use rayon::prelude::*;
    let platoon_scenario::Document::Paper(s) = s else {
        anyhow::bail!("the random search baseline runs on the paper's loops");
    };
    let base = platoon_scenario::Overrides::of(s)?.portable();
    let needs: Needs = space.needs();
    let found: Vec<Option<f64>> = (0..n)
        .into_par_iter()
        .map(|k| {
            let key = mix(0xba5e ^ k as u64);
            let x: Vec<f64> = space
                .parameters
                .iter()
                .enumerate()
                .map(|(j, p)| p.lo + (p.hi - p.lo) * uniform(mix(key ^ j as u64), 1))
                .collect();
            let strategy = space.strategies[(uniform(key, 2) * space.strategies.len() as f64)
                as usize
                % space.strategies.len()];
            let words = space.words(strategy);
            let words: Vec<(&str, &str)> = words.iter().map(|(p, w)| (p.as_str(), *w)).collect();
            let f = platoon_design::figures::figures(
                &base,
                &space.losses,
                &needs,
                &space.sets(&x),
                &words,
            )
            .ok()?;
            platoon_design::search::miss(space, &f)
                .is_none()
                .then(|| space.objective.cost(&f))
        })
        .collect();
    let feasible = found.iter().flatten().count();
    let best = found.into_iter().flatten().fold(f64::INFINITY, f64::min);
    Ok((
        if space.objective.maximised() {
            -best
        } else {
            best
        },
        feasible,
    ))
}

pub(super) fn design(rows: &mut Vec<Row>) -> Result<()> {
    let paper = load("sumo_scenarios/paper/homogeneous-p090.toml")?;
    let choices = Choices {
        constraints: Some(vec!["variance-string-stable".into()]),
        ..Choices::default()
    };
    let started = Instant::now();
    let o = platoon_design::design(&paper, &choices, &|_, _| {})?;
    let ours = started.elapsed().as_secs_f64();
    let evaluated = o.search.evaluations.len();
    let best = &o.best.figures;
    let p_star = best.loss_tolerance.map_or(f64::NAN, |t| 1.0 - t.loss);
    let gamma = best.gamma.unwrap_or(f64::INFINITY);
    let met =
        o.best_feasible && p_star <= 0.5 && gamma <= 1.0 + platoon_mss::string::TOL && ours < 60.0;
    println!(
        "design, paper 5.2 (N = 10, 5 free numbers, 5 strategies), max loss tolerance s.t. gamma <= 1: {evaluated} evaluations in {ours:.1} s; best.toml with p* = {p_star:.4}, gamma = {gamma:.12}; target (MSS at p <= 0.5, gamma <= 1, under 60 s) {}; the file's design: p* = {:.4}, gamma = {:.6}",
        if met { "met" } else { "NOT met" },
        o.file.loss_tolerance.map_or(f64::NAN, |t| 1.0 - t.loss),
        o.file.gamma.unwrap_or(f64::NAN),
    );
    rows.push(Row::alone(
        "design (paper 5.2, max loss tolerance s.t. gamma <= 1)",
        10,
        ours,
    ));
    // The quality of the search where the objective does not saturate: the smallest peak
    // variance of the manoeuvre among the string-stable designs, against a random search of
    // as many evaluations.
    let choices = Choices {
        objective: Some("peak-variance".into()),
        constraints: Some(vec!["variance-string-stable".into()]),
        ..Choices::default()
    };
    let started = Instant::now();
    let o = platoon_design::design(&paper, &choices, &|_, _| {})?;
    let ours = started.elapsed().as_secs_f64();
    let evaluated = o.search.evaluations.len();
    let peak = o.best.figures.peak_variance.unwrap_or(f64::NAN);
    let started = Instant::now();
    let (random_best, random_feasible) = random_search(&paper, &o.space, evaluated)?;
    let baseline = started.elapsed().as_secs_f64();
    println!(
        "design, paper 5.2, min peak variance s.t. gamma <= 1: {evaluated} evaluations in {ours:.1} s, best {peak:.4} m^2 (the file's design {:.4}, not string stable); a random search of as many evaluations: {baseline:.1} s, {random_feasible} feasible, best {random_best:.4} m^2 ({:.2}x the design's)",
        o.file.peak_variance.unwrap_or(f64::NAN),
        random_best / peak
    );
    rows.push(Row::vs(
        "design (paper 5.2, min peak variance s.t. gamma <= 1) vs a random search of as many evaluations",
        10,
        ours,
        baseline,
    ));
    let bursty = load("sumo_scenarios/checks/gilbert-elliott-bursts.toml")?;
    let started = Instant::now();
    let o = platoon_design::design(&bursty, &Choices::default(), &|_, _| {})?;
    let t = started.elapsed().as_secs_f64();
    let b = &o.best.figures;
    println!(
        "design, gilbert-elliott-bursts (per-link chains, mean bad run 20 steps): {} evaluations in {t:.1} s; the file's design MSS: {}, best.toml MSS: {} with the largest stationary loss rate {:.4} at this burstiness (strategy {})",
        o.search.evaluations.len(),
        o.file.mss,
        b.mss,
        b.loss_tolerance.map_or(f64::NAN, |t| t.loss),
        o.search.evaluations[o.best.evaluation]
            .strategy
            .unwrap_or("the file's"),
    );
    rows.push(Row::alone(
        "design (gilbert-elliott-bursts, max stationary loss rate at its burstiness)",
        10,
        t,
    ));
    Ok(())
}
