//! The figures of one design, each by the exact analysis (never by simulation): the verdict
//! and its radii (Theorems 1 and 2; the Markov operators over bursty links), the loss
//! tolerance by bisection on that verdict, the peak of this manoeuvre's variance (Lemma 2),
//! the stationary variance (Corollary 1) and the string-stability figures
//! ([`platoon_mss::string`]), with the reason where one does not exist.

use platoon_mss::conditions::Decision;
use platoon_mss::Platoon;
use platoon_scenario::{Document, LookAheadScenario, Overrides, Scenario};
use serde::Serialize;

/// The loss rate to which the loss tolerance's bisection brackets the critical one: 14
/// halvings of `p` in `[0, 1]`; for Gilbert–Elliott links, halvings of `g` until the loss
/// rates at the bracket's ends are this close. The verdict itself is exact (decided at the analysis's own
/// tolerance), so the figure is within this of the boundary the verdict draws, where MSS is
/// monotone in the rate (tested against a fine sweep of `analyze` in `tests/design.rs`).
pub const BISECTION_TOL: f64 = 1e-4;

/// How the loss tolerance is found for the file's channel.
#[derive(Debug, Clone, PartialEq)]
pub enum Losses {
    /// Bernoulli links (independent, or a common shock): one arrival probability `p` for
    /// every link (`vehicles.K.p` of every `[[vehicles]]` table, or each entry of a look-ahead
    /// table's list), the correlation as the file gives it. The tolerance is `1 − p*`, `p*`
    /// the smallest `p` at which the platoon is mean-square stable.
    Bernoulli { paths: Vec<String> },
    /// Gilbert–Elliott links at the file's burstiness: the mean bad-state run
    /// `1/p_bad_to_good` and the states' loss probabilities kept, `p_good_to_bad = g` for
    /// every link. The stationary loss rate `L(g) = (g l_bad + b l_good)/(g + b)` grows with
    /// `g`; the tolerance is `L(g*)`, `g*` the largest `g` at which the platoon is
    /// mean-square stable.
    GilbertElliott {
        b: f64,
        loss_good: f64,
        loss_bad: f64,
        /// `Some(n)`: `p_good_to_bad` is a list of `n` links, each set to `g`.
        entries: Option<usize>,
        /// The `p` paths the file gives (a table's, or each entry of a look-ahead table's
        /// list), which must agree with the chain's: set to `1 − L(g)` with it.
        with_p: Vec<String>,
    },
    /// Not defined for this channel model; the reason.
    Unsupported(String),
}

impl Losses {
    /// The paths and values that put a loss rate parameter `x` (`p` or `g`) into the file.
    fn sets(&self, x: f64) -> Vec<(String, f64)> {
        match self {
            Losses::Bernoulli { paths } => paths.iter().map(|p| (p.clone(), x)).collect(),
            Losses::GilbertElliott {
                entries, with_p, ..
            } => {
                let mut sets: Vec<(String, f64)> = match entries {
                    None => vec![("channels.p_good_to_bad".into(), x)],
                    Some(n) => (1..=*n)
                        .map(|j| (format!("channels.p_good_to_bad.{j}"), x))
                        .collect(),
                };
                let p = 1.0 - self.loss_rate(x);
                sets.extend(with_p.iter().map(|k| (k.clone(), p)));
                sets
            }
            Losses::Unsupported(_) => vec![],
        }
    }

    /// `L(g)`, the stationary loss rate of the Gilbert–Elliott chain at `p_good_to_bad = g`.
    fn loss_rate(&self, g: f64) -> f64 {
        match self {
            Losses::GilbertElliott {
                b,
                loss_good,
                loss_bad,
                ..
            } => (g * loss_bad + b * loss_good) / (g + b),
            _ => f64::NAN,
        }
    }
}

/// The loss tolerance, with the bracket the bisection ended on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tolerance {
    /// The largest loss rate (`1 − p*`, or `L(g*)`) at which the platoon is mean-square
    /// stable: a lower end, known stable.
    pub loss: f64,
    /// The loss rate just past it, known not stable (`loss + tolerance` at most; equal to
    /// `loss` when the platoon is stable at every rate the channel can have).
    pub unstable_from: f64,
}

/// One design's figures. Larger is better for the tolerance and the margins, smaller for the
/// rest. `None` where a figure does not exist, with the reason in `reasons`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Figures {
    /// Mean-square stable at the file's own channel (both conditions hold).
    pub mss: bool,
    pub rho_mean: f64,
    pub rho_variance: f64,
    /// `1 − ρ(A)` and `1 − ρ(A ⊗ A + Δ)`: negative where a condition fails.
    pub mean_margin: f64,
    pub variance_margin: f64,
    pub loss_tolerance: Option<Tolerance>,
    /// The largest over the vehicles and the horizon of `Var ζ_i(k)`, this manoeuvre.
    pub peak_variance: Option<f64>,
    /// The largest stationary `Var ζ_i(∞)` (Corollary 1); `None` where one diverges.
    pub stationary_variance: Option<f64>,
    /// The largest `‖T_i‖∞` with perfect links, `‖T̄_i‖∞` of the mean, and `γ_i`.
    pub ideal_hinf: Option<f64>,
    pub mean_hinf: Option<f64>,
    pub gamma: Option<f64>,
    pub ideal_string_stable: Option<bool>,
    pub mean_string_stable: Option<bool>,
    pub variance_string_stable: Option<bool>,
    /// Why a figure is `None`, each in words ("loss_tolerance: ...").
    pub reasons: Vec<String>,
}

/// Which of the costlier figures to compute: the search computes those its objectives and
/// constraints read (Lemma 2 over the horizon and the stationary variances cost a second per
/// point over per-link Markov chains at N = 10); every design written gets them all.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Needs {
    pub tolerance: bool,
    pub peak_variance: bool,
    pub stationary_variance: bool,
}

impl Needs {
    pub const ALL: Needs = Needs {
        tolerance: true,
        peak_variance: true,
        stationary_variance: true,
    };
}

/// What a figure left out by [`Needs`] says.
const NOT_SEARCHED: &str =
    "not computed during the search (no objective or constraint reads it); the designs written have it";

/// The figures of the file `o` with `sets` and `words` put in; `Err` with the validation's
/// message where that is not a valid scenario.
pub fn figures(
    o: &Overrides,
    losses: &Losses,
    needs: &Needs,
    sets: &[(&str, f64)],
    words: &[(&str, &str)],
) -> Result<Figures, String> {
    let doc = o.apply_document(sets, words).map_err(|e| e.to_string())?;
    let mut reasons = vec![];
    // The string figures: the paper model's from the predecessor, a look-ahead platoon's
    // from the leader (docs/lookahead.md), each follower's with the three verdicts.
    let (core, (vehicles, verdicts)) = match &doc {
        Document::Paper(s) => {
            // One platoon for the verdict, the moments and the norms.
            let pl = s.platoon();
            let st = platoon_mss::string_stability(&pl);
            let v = [
                st.ideal_string_stable,
                st.mean_string_stable,
                st.variance_string_stable,
            ];
            (paper_core(s, &pl, needs, &mut reasons), (st.vehicles, v))
        }
        Document::LookAhead(la) => {
            let (core, st) = lookahead_core(la, needs, &mut reasons);
            let v = [
                st.ideal_string_stable,
                st.mean_string_stable,
                st.variance_string_stable,
            ];
            (core, (st.vehicles, v))
        }
    };
    let loss_tolerance = match losses {
        _ if !needs.tolerance => {
            reasons.push(format!("loss_tolerance: {NOT_SEARCHED}"));
            None
        }
        Losses::Unsupported(why) => {
            reasons.push(format!("loss_tolerance: {why}"));
            None
        }
        _ => {
            let t = tolerance(o, losses, sets, words);
            if t.is_none() {
                reasons.push(
                    "loss_tolerance: not mean-square stable at any loss rate of this channel"
                        .into(),
                );
            }
            t
        }
    };
    let largest = |f: fn(&platoon_mss::VehicleString) -> platoon_mss::string::Figure,
                   what: &str,
                   reasons: &mut Vec<String>| {
        let mut worst = 0.0f64;
        for v in &vehicles {
            match f(v) {
                Ok(p) => worst = worst.max(p.value),
                Err(m) => {
                    reasons.push(format!("{what}: {}", m.words(v.index)));
                    return None;
                }
            }
        }
        Some(worst)
    };
    let ideal_hinf = largest(|v| v.ideal, "ideal_hinf", &mut reasons);
    let mean_hinf = largest(|v| v.mean, "mean_hinf", &mut reasons);
    let gamma = largest(|v| v.second_moment, "gamma", &mut reasons);
    Ok(Figures {
        mss: core.mss,
        rho_mean: core.rho_mean,
        rho_variance: core.rho_variance,
        mean_margin: 1.0 - core.rho_mean,
        variance_margin: 1.0 - core.rho_variance,
        loss_tolerance,
        peak_variance: core.peak_variance,
        stationary_variance: core.stationary_variance,
        ideal_hinf,
        mean_hinf,
        gamma,
        ideal_string_stable: verdicts[0],
        mean_string_stable: verdicts[1],
        variance_string_stable: verdicts[2],
        reasons,
    })
}

/// The verdict and the moments' figures, of either kind.
struct Core {
    mss: bool,
    rho_mean: f64,
    rho_variance: f64,
    peak_variance: Option<f64>,
    stationary_variance: Option<f64>,
}

fn paper_core(s: &Scenario, pl: &Platoon, needs: &Needs, reasons: &mut Vec<String>) -> Core {
    let an = platoon_mss::analyze(pl);
    let stationary_variance = if needs.stationary_variance {
        let stationary = platoon_mss::stationary(pl, &an, s.leader.final_slope(s.step_length));
        let v = stationary
            .variance
            .iter()
            .try_fold(0.0f64, |a, v| v.map(|v| a.max(v)));
        if v.is_none() {
            reasons.push("stationary_variance: the variance diverges".into());
        }
        v
    } else {
        reasons.push(format!("stationary_variance: {NOT_SEARCHED}"));
        None
    };
    let peak_variance = if needs.peak_variance {
        let v = peak_variance(s, pl);
        if v.is_none() {
            reasons.push(
                "peak_variance: Lemma 2 is not defined for these links here (docs/bursty-links.md)"
                    .into(),
            );
        }
        v
    } else {
        reasons.push(format!("peak_variance: {NOT_SEARCHED}"));
        None
    };
    Core {
        mss: an.mss == Decision::Holds,
        rho_mean: an.rho_mean.unwrap_or(f64::INFINITY),
        rho_variance: an.rho_variance.unwrap_or(f64::INFINITY),
        peak_variance,
        stationary_variance,
    }
}

/// A look-ahead platoon's (docs/lookahead.md): the per-vehicle conditions, the steady state
/// behind the cruising leader, Lemma 2 over the horizon.
fn lookahead_core(
    la: &LookAheadScenario,
    needs: &Needs,
    reasons: &mut Vec<String>,
) -> (Core, platoon_mss::lookahead::string::LeaderString) {
    let budget = if needs.stationary_variance {
        platoon_mss::StationaryBudget::ALL
    } else {
        platoon_mss::StationaryBudget {
            vehicles: 0,
            seconds: f64::INFINITY,
        }
    };
    let rep = platoon_experiment::lookahead::report(la, &budget);
    let stationary_variance = if needs.stationary_variance {
        let v = rep
            .vehicles
            .iter()
            .try_fold(0.0f64, |a, v| v.stationary_variance.map(|v| a.max(v)));
        if v.is_none() {
            reasons.push(format!(
                "stationary_variance: {}",
                if rep.variance_converges == Some(false) {
                    "the variance diverges"
                } else {
                    "not computed (analyze says why)"
                }
            ));
        }
        v
    } else {
        reasons.push(format!("stationary_variance: {NOT_SEARCHED}"));
        None
    };
    let peak_variance = if needs.peak_variance {
        let m = platoon_experiment::lookahead::predict(la, la.followers.len());
        Some(
            m.iter()
                .flat_map(|row| row.iter().map(|p| p.1))
                .fold(0.0, f64::max),
        )
    } else {
        reasons.push(format!("peak_variance: {NOT_SEARCHED}"));
        None
    };
    let core = Core {
        mss: rep.mss == Some(true),
        rho_mean: rep.rho_mean.unwrap_or(f64::INFINITY),
        rho_variance: rep.rho_second_moment.unwrap_or(f64::INFINITY),
        peak_variance,
        stationary_variance,
    };
    (core, rep.string_stability.figures)
}

/// `max_{i,k} Var ζ_i(k)` over the file's horizon for its leader, by Lemma 2 step by step
/// (memory does not grow with the steps).
fn peak_variance(s: &Scenario, pl: &Platoon) -> Option<f64> {
    let mut peak = 0.0f64;
    let mut y0 = s.leader.positions(s.step_length, s.steps);
    platoon_mss::predict_each(pl, &mut y0, &mut |_, row| {
        for p in row {
            peak = peak.max(p.variance);
        }
    })
    .ok()?;
    Some(peak)
}

/// Whether the file with `sets`, `words` and the loss parameter `x` is mean-square stable.
fn stable_at(
    o: &Overrides,
    losses: &Losses,
    sets: &[(&str, f64)],
    words: &[(&str, &str)],
    x: f64,
) -> bool {
    let extra = losses.sets(x);
    let mut all: Vec<(&str, f64)> = sets.to_vec();
    all.extend(extra.iter().map(|(p, v)| (p.as_str(), *v)));
    match o.apply_document(&all, words) {
        Ok(Document::Paper(s)) => platoon_mss::analyze(&s.platoon()).mss == Decision::Holds,
        Ok(Document::LookAhead(la)) => {
            let none = platoon_mss::StationaryBudget {
                vehicles: 0,
                seconds: f64::INFINITY,
            };
            platoon_experiment::lookahead::report(&la, &none).mss == Some(true)
        }
        Err(_) => false,
    }
}

/// The loss tolerance by bisection on the exact verdict ([`BISECTION_TOL`]); `None` where the
/// platoon is not mean-square stable even at the channel's best rate.
pub fn tolerance(
    o: &Overrides,
    losses: &Losses,
    sets: &[(&str, f64)],
    words: &[(&str, &str)],
) -> Option<Tolerance> {
    let stable = |x: f64| stable_at(o, losses, sets, words, x);
    match losses {
        Losses::Bernoulli { .. } => {
            // Stable at `hi`, not at `lo` (p = 0 delivers nothing: never stable).
            if !stable(1.0) {
                return None;
            }
            let (mut lo, mut hi) = (0.0, 1.0);
            while hi - lo > BISECTION_TOL {
                let mid = 0.5 * (lo + hi);
                if stable(mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            Some(Tolerance {
                loss: 1.0 - hi,
                unstable_from: 1.0 - lo,
            })
        }
        Losses::GilbertElliott { .. } => {
            // Stable at `lo`, not at `hi`; `g` in (0, 1].
            if stable(1.0) {
                let l = losses.loss_rate(1.0);
                return Some(Tolerance {
                    loss: l,
                    unstable_from: l,
                });
            }
            // Halve until the loss rates at the ends are within the tolerance (`L` is
            // steepest near g = 0, so this takes more halvings than for `p`).
            let (mut lo, mut hi) = (0.0, 1.0);
            while losses.loss_rate(hi) - losses.loss_rate(lo) > BISECTION_TOL {
                let mid = 0.5 * (lo + hi);
                if stable(mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            (lo > 0.0).then(|| Tolerance {
                loss: losses.loss_rate(lo),
                unstable_from: losses.loss_rate(hi),
            })
        }
        Losses::Unsupported(_) => None,
    }
}
