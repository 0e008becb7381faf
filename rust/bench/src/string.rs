//! `platoon bench --only string`: the string-stability figures (issue 23) of heterogeneous
//! platoons over independent links, every follower its own loop ([`synthetic_platoon`]): at N = 100 beside the brute
//! force a researcher would write (each H∞ norm as the maximum of `|T(e^{jω})|` over a grid of
//! 20,000 frequencies, evaluated on the same state space), and at N = 10,000 alone (the issue's
//! target: the verdict in under 2 s). The figures are the three of `platoon_mss::string`: the
//! ideal and mean H∞ norms and the mean-square gain.

use super::*;

/// The brute force: `max_j |C (e^{jω_j} I − A)^{-1} B|` over a uniform grid of `points`.
fn grid_norm(
    a: &nalgebra::DMatrix<f64>,
    b: &nalgebra::DVector<f64>,
    c: &nalgebra::RowDVector<f64>,
    points: usize,
) -> f64 {
    let response = platoon_mss::string::Response::new(a, b, c);
    (0..=points)
        .map(|j| {
            response
                .at(std::f64::consts::PI * j as f64 / points as f64)
                .norm()
        })
        .fold(0.0, f64::max)
}

/// The same loops and arrival rates over independent links, where the mean-square gains
/// bound the string (with the synthetic platoon's common shock they are not computed).
fn independent(p: platoon_mss::Platoon) -> Result<platoon_mss::Platoon> {
    Ok(platoon_mss::Platoon::independent(
        p.vehicles().to_vec(),
        p.p().to_vec(),
    )?)
}

/// The brute force of the mean-square gain: `max_j Γ(ω_j)` over the same grid.
fn grid_gain(g: &platoon_mss::string::SecondMoment, points: usize) -> f64 {
    (0..=points)
        .map(|j| g.at(std::f64::consts::PI * j as f64 / points as f64).sqrt())
        .fold(0.0, f64::max)
}

pub(super) fn string(rows: &mut Vec<Row>, reps: usize) -> Result<()> {
    let small = independent(synthetic_platoon(100, Strategy::HoldErrorAndControl, 23))?;
    let ours = time(reps, || platoon_mss::string_stability(&small));
    let brute = time(1, || {
        (0..small.len())
            .map(|i| {
                let (f, t) = (small.vehicle(i), small.terms(i));
                let p = small.p()[i];
                let second =
                    platoon_mss::string::SecondMoment::new(f, p, small.p_theta().get(i, i))
                        .map_or(0.0, |g| grid_gain(&g, 20_000));
                grid_norm(&f.alpha(1.0), &f.beta(1.0), &f.c_y, 20_000)
                    .max(grid_norm(&t.alpha, &t.beta, &f.c_y, 20_000))
                    .max(second)
            })
            .fold(0.0, f64::max)
    });
    // The same figures, or the comparison means nothing: the grid can only fall short.
    let s = platoon_mss::string_stability(&small);
    let exact = s
        .vehicles
        .iter()
        .flat_map(|v| [v.ideal, v.mean, v.second_moment])
        .flat_map(Result::ok)
        .map(|p| p.value)
        .fold(0.0, f64::max);
    let gains = s
        .vehicles
        .iter()
        .filter(|v| v.second_moment.is_ok())
        .count();
    if gains == 0 {
        anyhow::bail!("no follower of the benchmark platoon has a mean-square gain: the comparison leaves it out");
    }
    let grid = (0..small.len())
        .map(|i| {
            let f = small.vehicle(i);
            let second =
                platoon_mss::string::SecondMoment::new(f, small.p()[i], small.p_theta().get(i, i))
                    .map_or(0.0, |g| grid_gain(&g, 20_000));
            grid_norm(&f.alpha(1.0), &f.beta(1.0), &f.c_y, 20_000).max(second)
        })
        .fold(0.0, f64::max);
    if grid > exact * (1.0 + 1e-9) {
        anyhow::bail!("the grid found a larger norm ({grid}) than the certified one ({exact}): the comparison is void");
    }
    println!(
        "string stability N = 100 ({gains} mean-square gains): certified {:.3} ms, grid of 20,000 frequencies {brute:.2} s",
        ours * 1e3
    );
    rows.push(Row::vs(
        "string stability (H-inf per loop) vs a 20,000-frequency grid",
        100,
        ours,
        brute,
    ));
    let big = independent(synthetic_platoon(10_000, Strategy::HoldErrorAndControl, 24))?;
    let t = time(reps, || platoon_mss::string_stability(&big));
    let st = platoon_mss::string_stability(&big);
    println!(
        "string stability N = 10,000 distinct loops ({} mean-square gains): {t:.3} s",
        st.vehicles
            .iter()
            .filter(|v| v.second_moment.is_ok())
            .count()
    );
    rows.push(Row::alone(
        "string stability (H-inf per loop), every loop distinct",
        10_000,
        t,
    ));
    Ok(())
}
