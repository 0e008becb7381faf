//! The search: Nelder–Mead (argmin) from several starts per strategy, on the figures of the
//! exact analysis, with the constraints as a penalty that ranks every infeasible point below
//! every feasible one; then the Pareto front of two objectives by Chebyshev scalarisations
//! (which reach the non-convex parts of a front, unlike weighted sums), every point evaluated
//! kept, and the front taken over all of them (docs/design.md).
//!
//! Deterministic: each run's start is a pure function of the seed and the run's index
//! (`platoon_channel::rng`), runs go in parallel but their evaluations are kept in run order,
//! and Nelder–Mead is deterministic given its start.

use crate::figures::{figures, Figures};
use crate::space::{Objective, Space};
use argmin::core::{CostFunction, Error, Executor};
use argmin::solver::neldermead::NelderMead;
use platoon_scenario::Overrides;
use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// One evaluated point.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Which part of the search asked for it: `"objective"`, `"front-second"` or
    /// `"front w=0.50"`.
    pub phase: String,
    /// The run within the search (each a Nelder–Mead from one start).
    pub run: usize,
    pub strategy: Option<&'static str>,
    /// The free numbers, in the space's order, inside the bounds.
    pub values: Vec<f64>,
    /// `Err`: the point is not a valid scenario (the validation's message).
    pub figures: Result<Figures, String>,
    /// Mean-square stable at the file's channel and every constraint met.
    pub feasible: bool,
}

/// The search's result.
#[derive(Debug, Clone)]
pub struct Search {
    pub evaluations: Vec<Evaluation>,
    /// The feasible evaluation best on the objective (`None`: no feasible point).
    pub best: Option<usize>,
    /// The evaluation that misses the constraints least, where none is feasible.
    pub closest: Option<usize>,
    /// The non-dominated feasible evaluations on the two front objectives, ordered by the
    /// first.
    pub front: Vec<usize>,
}

/// What a feasible point's cost is normalised by: each objective's value at the file's own
/// design, so that the stopping tolerance and the front's scalarisation are free of the
/// scenario's units (a file scaled by 1e3 searches alike).
#[derive(Debug, Clone, Copy)]
struct Scale {
    of: [f64; 8],
}

impl Scale {
    fn new(file: &Result<Figures, String>) -> Self {
        let mut of = [1.0; 8];
        if let Ok(f) = file {
            for (j, o) in Objective::ALL.iter().enumerate() {
                let c = o.cost(f).abs();
                if c.is_finite() && c > 0.0 {
                    of[j] = c;
                }
            }
        }
        Self { of }
    }

    fn cost(&self, o: Objective, f: &Figures) -> f64 {
        let j = Objective::ALL.iter().position(|x| *x == o).unwrap_or(0);
        o.cost(f) / self.of[j]
    }
}

/// What a run minimises.
#[derive(Debug, Clone, Copy)]
enum Goal {
    Single(Objective),
    /// `max_j w_j (c_j − z_j) / s_j` over the two front objectives (normalised costs).
    Chebyshev {
        w: f64,
        ideal: [f64; 2],
        span: [f64; 2],
    },
}

/// Every infeasible point costs more than this plus its miss; feasible ones are below it.
const INFEASIBLE: f64 = 1e6;

/// `sign(c) ln(1 + |c|)`: keeps the order, tames the blow-ups near a stability edge.
fn symlog(c: f64) -> f64 {
    c.signum() * c.abs().ln_1p()
}

struct Ctx<'a> {
    space: &'a Space,
    needs: crate::figures::Needs,
    base: &'a Overrides,
    scale: Scale,
    done: &'a AtomicUsize,
    progress: &'a (dyn Fn(usize, usize) + Sync),
    total: usize,
}

impl Ctx<'_> {
    fn evaluate(
        &self,
        strategy: Option<&'static str>,
        x: &[f64],
    ) -> (Result<Figures, String>, bool) {
        let sets = self.space.sets(x);
        let words = self.space.words(strategy);
        let words: Vec<(&str, &str)> = words.iter().map(|(p, w)| (p.as_str(), *w)).collect();
        let f = figures(self.base, &self.space.losses, &self.needs, &sets, &words);
        let feasible = f.as_ref().is_ok_and(|f| miss(self.space, f).is_none());
        let n = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        (self.progress)(n, self.total);
        (f, feasible)
    }

    fn cost(&self, goal: &Goal, f: &Result<Figures, String>) -> f64 {
        let Ok(f) = f else {
            return 2.0 * INFEASIBLE;
        };
        if let Some(m) = miss(self.space, f) {
            return INFEASIBLE + symlog(m).min(INFEASIBLE / 2.0);
        }
        let c = match goal {
            Goal::Single(o) => self.scale.cost(*o, f),
            Goal::Chebyshev { w, ideal, span } => {
                let [a, b] = self.space.front;
                let ca = (self.scale.cost(a, f) - ideal[0]) / span[0];
                let cb = (self.scale.cost(b, f) - ideal[1]) / span[1];
                (w * ca).max((1.0 - w) * cb)
            }
        };
        symlog(c).clamp(-INFEASIBLE / 2.0, INFEASIBLE / 2.0)
    }
}

/// By how much `f` misses mean-square stability and the constraints (`None`: it meets them).
pub fn miss(space: &Space, f: &Figures) -> Option<f64> {
    let mut m = 0.0;
    if !f.mss {
        m += (f.rho_mean.max(f.rho_variance) - 1.0).clamp(f64::EPSILON, 1e6);
    }
    for c in &space.constraints {
        if let Some(x) = c.miss(f) {
            m += x.min(1e6);
        }
    }
    (m > 0.0).then_some(m)
}

/// One Nelder–Mead run's problem: the point clamped into the bounds (the distance outside
/// added, in box widths, so the simplex comes back), every evaluation logged.
struct Run<'a, 'b> {
    ctx: &'a Ctx<'b>,
    goal: Goal,
    strategy: Option<&'static str>,
    phase: String,
    run: usize,
    /// This run's share of the budget: past it, the cost is an error and argmin stops (per
    /// run, so that which runs stop where does not depend on the threads' timing).
    cap: usize,
    log: &'a Mutex<Vec<Evaluation>>,
}

impl CostFunction for Run<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, x: &Vec<f64>) -> Result<f64, Error> {
        if self.log.lock().expect("no evaluation panics").len() >= self.cap {
            return Err(Error::msg(
                "this run's share of the evaluation budget is spent",
            ));
        }
        let mut outside = 0.0;
        let clamped: Vec<f64> = self
            .ctx
            .space
            .parameters
            .iter()
            .zip(x)
            .map(|(p, v)| {
                let c = v.clamp(p.lo, p.hi);
                outside += (v - c).abs() / (p.hi - p.lo);
                c
            })
            .collect();
        let (f, feasible) = self.ctx.evaluate(self.strategy, &clamped);
        let cost = self.ctx.cost(&self.goal, &f) + outside;
        self.log
            .lock()
            .expect("no evaluation panics")
            .push(Evaluation {
                phase: self.phase.clone(),
                run: self.run,
                strategy: self.strategy,
                values: clamped,
                figures: f,
                feasible,
            });
        Ok(cost)
    }
}

/// A run to start: its strategy, start and goal.
struct Start {
    strategy: Option<&'static str>,
    x0: Vec<f64>,
    goal: Goal,
    phase: String,
}

/// Runs `starts` in parallel, each to `cap` evaluations, and returns their evaluations in run
/// order.
fn runs(ctx: &Ctx, starts: Vec<Start>, first: usize, cap: usize) -> Vec<Evaluation> {
    let logs: Vec<Vec<Evaluation>> = starts
        .into_par_iter()
        .enumerate()
        .map(|(j, s)| {
            let log = Mutex::new(vec![]);
            let run = Run {
                ctx,
                goal: s.goal,
                strategy: s.strategy,
                phase: s.phase,
                run: first + j,
                cap,
                log: &log,
            };
            if ctx.space.parameters.is_empty() {
                let _ = run.cost(&vec![]);
            } else {
                let simplex = simplex(ctx.space, &s.x0);
                let solver = NelderMead::new(simplex)
                    .with_sd_tolerance(1e-9)
                    .expect("a non-negative tolerance");
                // A run stops at its cap (an error from the cost, by design) or when its
                // simplex has collapsed; either way it keeps what it evaluated.
                let _ = Executor::new(run, solver)
                    .configure(|st| st.max_iters(cap as u64))
                    .run();
            }
            log.into_inner().expect("no evaluation panics")
        })
        .collect();
    logs.into_iter().flatten().collect()
}

/// The start and a step of a tenth of each box width from it (inwards at the upper bound).
fn simplex(space: &Space, x0: &[f64]) -> Vec<Vec<f64>> {
    let mut s = vec![x0.to_vec()];
    for (j, p) in space.parameters.iter().enumerate() {
        let mut x = x0.to_vec();
        let step = 0.1 * (p.hi - p.lo);
        x[j] = if x[j] + step <= p.hi {
            x[j] + step
        } else {
            x[j] - step
        };
        s.push(x);
    }
    s
}

/// A point drawn uniformly in the bounds, a pure function of `(seed, run)`.
fn random_start(space: &Space, seed: u64, run: usize) -> Vec<f64> {
    use platoon_channel::rng::{mix, uniform};
    let key = mix(seed ^ 0x6465_7369_676e);
    space
        .parameters
        .iter()
        .enumerate()
        .map(|(j, p)| p.lo + (p.hi - p.lo) * uniform(mix(key ^ j as u64), run as u64))
        .collect()
}

/// The whole search on the file `base` (progress: evaluations done, the budget).
pub fn search(space: &Space, base: &Overrides, progress: &(dyn Fn(usize, usize) + Sync)) -> Search {
    let done = AtomicUsize::new(0);
    let needs = space.needs();
    let file = figures(base, &space.losses, &needs, &[], &[]);
    let ctx = Ctx {
        space,
        needs,
        base,
        scale: Scale::new(&file),
        done: &done,
        progress,
        total: space.evaluations,
    };
    let strategies = &space.strategies;
    let weights = [0.2, 0.35, 0.5, 0.65, 0.8];
    let n_runs = strategies.len() * (space.starts + 1 + weights.len());
    // A run gets at least its simplex and one step (argmin evaluates the simplex whole).
    let cap = (space.evaluations / n_runs.max(1)).max(space.parameters.len() + 2);
    // Phase 1: the objective, from the file's design and random starts, per strategy.
    let mut starts = vec![];
    for (si, s) in strategies.iter().enumerate() {
        for k in 0..space.starts {
            let x0 = if k == 0 {
                space.initial()
            } else {
                random_start(space, space.seed, si * space.starts + k)
            };
            starts.push(Start {
                strategy: *s,
                x0,
                goal: Goal::Single(space.objective),
                phase: "objective".into(),
            });
        }
    }
    let mut all = runs(&ctx, starts, 0, cap);
    // Phase 2: each front objective not yet searched, from each strategy's best so far.
    let mut next = all.iter().map(|e| e.run).max().map_or(0, |r| r + 1);
    for o in space.front {
        if o == space.objective {
            continue;
        }
        let starts = strategies
            .iter()
            .map(|s| Start {
                strategy: *s,
                x0: best_start(&ctx, &all, *s, &Goal::Single(o)).unwrap_or_else(|| space.initial()),
                goal: Goal::Single(o),
                phase: format!("front {}", o.name()),
            })
            .collect();
        let more = runs(&ctx, starts, next, cap);
        next += strategies.len();
        all.extend(more);
    }
    // Phase 3: Chebyshev scalarisations between the two, normalised by the ideal and nadir
    // of the feasible points so far.
    if let Some((ideal, span)) = ideal_and_span(&ctx, &all) {
        let mut starts = vec![];
        for w in weights {
            let goal = Goal::Chebyshev { w, ideal, span };
            for s in strategies {
                starts.push(Start {
                    strategy: *s,
                    x0: best_start(&ctx, &all, *s, &goal).unwrap_or_else(|| space.initial()),
                    goal,
                    phase: format!("front w={w:.2}"),
                });
            }
        }
        all.extend(runs(&ctx, starts, next, cap));
    }
    let cost = |e: &Evaluation| match &e.figures {
        Ok(f) if e.feasible => space.objective.cost(f),
        _ => f64::INFINITY,
    };
    // The best objective; among the points within its round-off (2^12 ε: a string-stable
    // loop's γ is 1 to round-off wherever it is stable, so many points tie), the one best on
    // the front's other objective.
    let lowest = (0..all.len())
        .filter(|&i| all[i].feasible)
        .map(|i| cost(&all[i]))
        .fold(f64::INFINITY, f64::min);
    let other = if space.front[0] == space.objective {
        space.front[1]
    } else {
        space.front[0]
    };
    let tie = 4096.0 * f64::EPSILON * lowest.abs().max(f64::MIN_POSITIVE);
    let other_cost = |e: &Evaluation| e.figures.as_ref().map_or(f64::INFINITY, |f| other.cost(f));
    let best = (0..all.len())
        .filter(|&i| all[i].feasible && cost(&all[i]) <= lowest + tie)
        .min_by(|&a, &b| other_cost(&all[a]).total_cmp(&other_cost(&all[b])));
    let closest = (0..all.len())
        .filter_map(|i| match &all[i].figures {
            Ok(f) => miss(space, f).map(|m| (i, m)),
            Err(_) => None,
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i);
    let front = pareto(space, &all);
    Search {
        evaluations: all,
        best,
        closest: if best.is_some() { None } else { closest },
        front,
    }
}

/// The values of `strategy`'s evaluation with the lowest cost for `goal` (feasible first).
fn best_start(
    ctx: &Ctx,
    all: &[Evaluation],
    strategy: Option<&'static str>,
    goal: &Goal,
) -> Option<Vec<f64>> {
    all.iter()
        .filter(|e| e.strategy == strategy)
        .map(|e| (ctx.cost(goal, &e.figures), e))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, e)| e.values.clone())
}

/// The ideal point (each front objective's best feasible normalised cost) and the span to
/// the nadir of the two single-objective optima; `None` without a feasible point.
fn ideal_and_span(ctx: &Ctx, all: &[Evaluation]) -> Option<([f64; 2], [f64; 2])> {
    let [a, b] = ctx.space.front;
    let feasible: Vec<&Figures> = all
        .iter()
        .filter(|e| e.feasible)
        .filter_map(|e| e.figures.as_ref().ok())
        .collect();
    let best_of = |o: Objective| {
        feasible
            .iter()
            .min_by(|x, y| ctx.scale.cost(o, x).total_cmp(&ctx.scale.cost(o, y)))
            .copied()
    };
    let (fa, fb) = (best_of(a)?, best_of(b)?);
    let ideal = [ctx.scale.cost(a, fa), ctx.scale.cost(b, fb)];
    let nadir = [ctx.scale.cost(a, fb), ctx.scale.cost(b, fa)];
    if !ideal.iter().chain(&nadir).all(|c| c.is_finite()) {
        return None;
    }
    let span = [
        (nadir[0] - ideal[0]).abs().max(1e-12),
        (nadir[1] - ideal[1]).abs().max(1e-12),
    ];
    Some((ideal, span))
}

/// The feasible evaluations no other feasible one dominates on the two front objectives
/// (both costs lower or equal, one lower), ordered by the first; equal points once.
pub fn pareto(space: &Space, all: &[Evaluation]) -> Vec<usize> {
    let [a, b] = space.front;
    let mut pts: Vec<(f64, f64, usize)> = all
        .iter()
        .enumerate()
        .filter(|(_, e)| e.feasible)
        .filter_map(|(i, e)| {
            let f = e.figures.as_ref().ok()?;
            let (ca, cb) = (a.cost(f), b.cost(f));
            (ca.is_finite() && cb.is_finite()).then_some((ca, cb, i))
        })
        .collect();
    pts.sort_by(|x, y| {
        x.0.total_cmp(&y.0)
            .then(x.1.total_cmp(&y.1))
            .then(x.2.cmp(&y.2))
    });
    let mut front: Vec<(f64, f64, usize)> = vec![];
    let mut best_b = f64::INFINITY;
    for (ca, cb, i) in pts {
        if cb < best_b {
            best_b = cb;
            front.push((ca, cb, i));
        }
    }
    // Within the round-off of the first cost (2^12 ε of it), points are equal on it: keep
    // the one better on the second (a string-stable γ is 1 to round-off, at many points).
    let tie = |a: f64, b: f64| (a - b).abs() <= 4096.0 * f64::EPSILON * a.abs().max(b.abs());
    let kept: Vec<usize> = (0..front.len())
        .filter(|&j| {
            !front
                .iter()
                .any(|k| tie(k.0, front[j].0) && k.1 < front[j].1)
        })
        .map(|j| front[j].2)
        .collect();
    kept
}
