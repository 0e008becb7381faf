//! The stationary variances' budgets and, over bursty links, their computation.

use super::*;

/// The pair Stein solves' time: an LU of size `n_i n_j` per pair, `(n_i n_j)³ / 1.5`
/// floating-point operations, at 1e9 per second (a round figure for one core of this
/// machine's class; the budget is a guard against hours, not a promise of seconds).
pub(super) fn stationary_seconds(platoon: &LookAheadPlatoon, k: usize) -> f64 {
    let dims: Vec<f64> = platoon.vehicles[..k]
        .iter()
        .map(|v| v.n_x() as f64)
        .collect();
    let mut flops = 0.0;
    for (i, a) in dims.iter().enumerate() {
        for b in &dims[..=i] {
            flops += (a * b).powi(3) / 1.5;
        }
    }
    flops / 1e9
}

/// The stationary variances over bursty links of the first `converging` followers (those
/// whose mean and variance converge, every per-mode gated mean without drift), within
/// `budget`: exactly zero where no link's gated mean has a constant part in any mode (`st`,
/// the lifted platoon's steady state), else the limit of the bursty Lemma 2 behind the cruising
/// leader ([`markov::stationary_variance`], from the mean steady state), on the longest prefix
/// whose estimated work fits the budget; and what is left out, said.
pub(super) fn bursty_stationary(
    s: &LookAheadScenario,
    platoon: &LookAheadPlatoon,
    m: &MarkovLinks,
    st: Option<&steady::SteadyState>,
    radii: &[Option<Radii>],
    converging: usize,
    budget: &StationaryBudget,
) -> (Vec<f64>, Option<String>) {
    use platoon_mss::lookahead::markov;
    let Some(st) = st else {
        return (Vec::new(), None);
    };
    let wanted = converging.min(budget.vehicles);
    if st.variance_vanishes(wanted) {
        return (vec![0.0; wanted], None);
    }
    // The rate of the prefix's recursion, and the steps to the stopping rule: the window of
    // `1 / (1 − r)` steps after the increments' tail is below the tolerance.
    let rate = |k: usize| {
        radii[..k]
            .iter()
            .map(|r| r.map_or(1.0, |r| r.mean.max(r.second_moment)))
            .fold(0.0, f64::max)
    };
    let steps = |r: f64| -> f64 {
        let tol = markov::STATIONARY_TOLERANCE * (1.0 - r) / r.max(f64::MIN_POSITIVE);
        (tol.ln() / r.ln()).max(0.0) + 1.0 / (1.0 - r) + 1.0
    };
    let seconds = |k: usize| markov::cost(platoon, m, k).2 * steps(rate(k)) * SECONDS_PER_WORK;
    let mut k = wanted;
    while k > 0 && seconds(k) > budget.seconds {
        k /= 2;
    }
    let said = |k: usize, why: &str| {
        (k < converging).then(|| {
            format!(
                "the stationary variances of vehicles {}..{converging} over bursty links are not computed: {why} (estimated {:.0} s for all, budget {} s; `--stationary all`)",
                k + 1,
                seconds(converging),
                budget.seconds
            )
        })
    };
    let why = if k < wanted {
        "beyond the time budget"
    } else {
        "beyond `--stationary first K`"
    };
    if k == 0 {
        return (Vec::new(), said(0, why));
    }
    let head = platoon.prefix(k);
    let (s0, s1) = s.cruise_signals(s.leader.initial_speed());
    let tx: usize = head.vehicles.iter().map(|v| v.n_x()).sum();
    // The mean steady state at the marginal rates: near the bursty one, so few steps go to
    // the mean's transient; the limit does not depend on it.
    let x0 = steady::steady_state(&head, &s0, &s1).map_or(DVector::zeros(tx), |st| {
        DVector::from_iterator(tx, st.constant_state.iter().flat_map(|x| x.iter().copied()))
    });
    let max_steps = (4.0 * steps(rate(k))).min(1e7) as usize;
    match markov::stationary_variance(&head, m, &x0, (&s0, &s1), rate(k), max_steps) {
        Ok(v) => (v.variance, said(k, why)),
        Err(e) => (
            Vec::new(),
            Some(format!(
                "the stationary variances over bursty links are not computed: {e}"
            )),
        ),
    }
}
