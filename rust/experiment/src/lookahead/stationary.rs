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
/// whose estimated time fits the budget and whose per-mode moments fit the memory budget
/// (`PLATOON_MEMORY`); and what is left out, said.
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
    let first_k = |k: usize| {
        (k < converging).then(|| {
            format!(
                "the stationary variances of vehicles {}..{converging} over bursty links are not computed: beyond `--stationary first K` (`--stationary all`)",
                k + 1
            )
        })
    };
    if st.variance_vanishes(wanted) {
        return (vec![0.0; wanted], first_k(wanted));
    }
    // The rate of the prefix's recursion, its state's size, and the time and memory of the
    // recursion's steps to the stopping rule.
    let rate = |k: usize| {
        radii[..k]
            .iter()
            .map(|r| r.map_or(1.0, |r| r.mean.max(r.second_moment)))
            .fold(0.0, f64::max)
    };
    let states = |k: usize| platoon.vehicles[..k].iter().map(|v| v.n_x()).sum::<usize>();
    let steps = |k: usize| markov::stationary_steps(rate(k), k, states(k));
    let seconds = |k: usize| markov::cost(platoon, m, k).2 * steps(k) * SECONDS_PER_WORK;
    let bytes = |k: usize| markov::cost(platoon, m, k).1;
    let memory = memory_budget().unwrap_or(f64::INFINITY);
    let mut k = wanted;
    // One follower at a time: with a chain per link the cost doubles per link.
    while k > 0 && (seconds(k) > budget.seconds || bytes(k) > memory) {
        k -= 1;
    }
    let said = |k: usize| {
        if k >= wanted {
            return first_k(k);
        }
        Some(format!(
            "the stationary variances of vehicles {}..{converging} over bursty links are not computed: beyond the {} budget (estimated {:.0} s and {:.0} MB for all, budget {} s and {:.0} MB; `--stationary all` lifts the time budget, `PLATOON_MEMORY` the memory budget)",
            k + 1,
            if bytes(wanted) > memory { "memory" } else { "time" },
            seconds(converging),
            bytes(converging) / 1e6,
            budget.seconds,
            memory / 1e6
        ))
    };
    if k == 0 {
        return (Vec::new(), said(0));
    }
    let head = platoon.prefix(k);
    let chains = m.prefix(head.p.len());
    let (s0, s1) = s.cruise_signals(s.leader.initial_speed());
    let tx = states(k);
    // The mean steady state at the marginal rates: near the bursty one, so few steps go to
    // the mean's transient; the limit does not depend on it.
    let x0 = steady::steady_state(&head, &s0, &s1).map_or(DVector::zeros(tx), |st| {
        DVector::from_iterator(tx, st.constant_state.iter().flat_map(|x| x.iter().copied()))
    });
    let max_steps = (4.0 * steps(k)).min(1e7) as usize;
    match markov::stationary_variance(&head, &chains, &x0, (&s0, &s1), rate(k), max_steps) {
        Ok(v) => (v.variance, said(k)),
        Err(e) => {
            let why = format!("the stationary variances over bursty links are not computed: {e}");
            let rest = said(k).map_or(String::new(), |r| format!("; {r}"));
            (Vec::new(), Some(format!("{why}{rest}")))
        }
    }
}
