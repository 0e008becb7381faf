//! `[channels]`: the channel model and the arrival probabilities `p_i` it implies, with
//! the checks each model's parameters need.

use super::*;
use crate::external::{read_calibration, validate_ns3, validate_replay, External};

/// Values of a per-link parameter: one for all links or one per link, each in `[lo, hi]`.
pub(crate) fn per_link(
    src: &Source,
    raw: &Option<Spanned<NumOrList>>,
    field: &str,
    n: usize,
    lo: f64,
    hi: f64,
) -> Result<Vec<f64>, ScenarioError> {
    let full = format!("channels.{field}");
    let Some(r) = raw else {
        return Err(src.error(None, full, "missing: needed by this channel model"));
    };
    let values = match r.get_ref() {
        NumOrList::One(x) => vec![*x; n],
        NumOrList::Many(v) if v.len() == n => v.clone(),
        NumOrList::Many(v) => {
            return Err(src.error(
                span(r),
                full,
                format!(
                    "expected one number, or one per link ({n}), got {}",
                    v.len()
                ),
            ));
        }
    };
    if let Some(bad) = values
        .iter()
        .find(|x| !(x.is_finite() && **x >= lo && **x <= hi))
    {
        return Err(src.error(
            span(r),
            full,
            format!("expected values in [{lo}, {hi}], got {bad}"),
        ));
    }
    Ok(values)
}

pub(crate) fn validate_channels(
    src: &Source,
    vsrc: &Source,
    raw: Option<&Spanned<RawChannels>>,
    followers: &[(usize, &Spanned<RawVehicle>)],
    given_p: &[Option<f64>],
    default_gap: &[f64],
    dir: &std::path::Path,
    steps: usize,
) -> Result<(ChannelModel, u64, External), ScenarioError> {
    let n = followers.len();
    let p_field = |i: usize| format!("vehicles[{}].p", followers[i].0);
    let p_span = |i: usize| {
        followers[i]
            .1
            .get_ref()
            .p
            .as_ref()
            .map_or_else(|| span(followers[i].1), span)
    };
    // Models that take p from the vehicles need every one of them.
    let required_p = || -> Result<Vec<f64>, ScenarioError> {
        (0..n)
            .map(|i| {
                given_p[i].ok_or_else(|| {
                    vsrc.error(
                        span(followers[i].1),
                        p_field(i),
                        "missing: the arrival probability of the link from the vehicle ahead",
                    )
                })
            })
            .collect()
    };
    // Models that imply p: a p given on a vehicle must agree.
    let check_implied = |p: &[f64], model: &str| -> Result<(), ScenarioError> {
        for i in 0..n {
            if let Some(g) = given_p[i] {
                if (g - p[i]).abs() > 1e-6 {
                    return Err(vsrc.error(p_span(i), p_field(i), format!("p = {g}, but the {model} channel parameters give p = {:.9} for this link; remove p or make them agree", p[i])));
                }
            }
        }
        Ok(())
    };
    let Some(raw) = raw else {
        return Ok((
            ChannelModel::Independent { p: required_p()? },
            0,
            External::default(),
        ));
    };
    let c = raw.get_ref();
    let seed = match &c.seed {
        None => 0,
        Some(s) => {
            let v = *s.get_ref();
            if v < 0 {
                return Err(src.error(
                    span(s),
                    "channels.seed",
                    format!("expected a seed >= 0, got {v}"),
                ));
            }
            v as u64
        }
    };
    let model = c
        .model
        .as_ref()
        .map_or("independent", |m| m.get_ref().as_str());
    let model_span = c.model.as_ref().map_or_else(|| span(raw), span);
    check_fields(src, c, model, model_span.clone())?;
    let channel = match model {
        "independent" => ChannelModel::Independent { p: required_p()? },
        "common-shock" => {
            let p = required_p()?;
            let (shock, s) = common_shock(src, c, model_span.clone())?;
            if let Some((i, pi)) = p.iter().enumerate().find(|(_, pi)| **pi > shock) {
                return Err(src.error(span(s), "channels.shock", format!("shock = {shock} is below p = {pi} of follower {}: theta_i = s b_i needs p_i <= shock", i + 1)));
            }
            ChannelModel::CommonShock { p, shock }
        }
        "covariance" => {
            let p = required_p()?;
            let cov = c.covariance.as_ref().ok_or_else(|| {
                src.error(
                    model_span.clone(),
                    "channels.covariance",
                    "model = \"covariance\" needs `covariance`, the N x N matrix P_Theta",
                )
            })?;
            let m = matrix(src, cov.get_ref(), "channels.covariance".into(), span(cov))?;
            check_bernoulli_covariance(&m, &p)
                .map_err(|msg| src.error(span(cov), "channels.covariance", msg))?;
            ChannelModel::Covariance { p, p_theta: m }
        }
        "gilbert-elliott" | "markov" => {
            let links = validate_markov(src, c, model, n, model_span.clone())?;
            let p: Vec<f64> = (0..n).map(|i| links.marginal(i)).collect();
            check_implied(&p, model)?;
            ChannelModel::Markov {
                links,
                gilbert_elliott: model == "gilbert-elliott",
            }
        }
        "distance" => {
            let (model, nominal_gap, p) = validate_distance(src, c, n, model_span, default_gap)?;
            check_implied(&p, "distance")?;
            ChannelModel::Distance { model, nominal_gap }
        }
        "ns3" => {
            // The theory's chain comes from a fit after the co-simulation (`platoon cosim`
            // fits on half the runs); until then the scenario holds ideal links, which every
            // front end refuses to analyse (`Scenario::ns3`).
            if let Some(i) = given_p.iter().position(Option::is_some) {
                return Err(vsrc.error(p_span(i), p_field(i), "does not go with channels.model = \"ns3\": ns-3 decides every beacon, and the arrival rate is fitted after the run"));
            }
            let ns3 = validate_ns3(src, c, seed)?;
            return Ok((
                ChannelModel::Independent { p: vec![1.0; n] },
                seed,
                External {
                    ns3: Some(ns3),
                    replay: None,
                    calibration: read_calibration(src, c, dir)?,
                },
            ));
        }
        "trace" => {
            if let Some(i) = given_p.iter().position(Option::is_some) {
                return Err(vsrc.error(p_span(i), p_field(i), "does not go with channels.model = \"trace\": the trace decides every beacon, and the arrival rate is fitted after the run"));
            }
            let replay = validate_replay(src, c, model_span, dir, n, steps)?;
            return Ok((
                ChannelModel::Independent { p: vec![1.0; n] },
                seed,
                External {
                    ns3: None,
                    replay: Some(std::sync::Arc::new(replay)),
                    calibration: read_calibration(src, c, dir)?,
                },
            ));
        }
        _ => unreachable!("checked above"),
    };
    Ok((channel, seed, External::default()))
}

/// The fields each channel model takes: any other field present is an error naming it, and
/// an unknown model is one too.
/// `channels.shock` of a common-shock model: given, finite and a probability in (0, 1].
pub(crate) fn common_shock<'a>(
    src: &Source,
    c: &'a RawChannels,
    model_span: Option<std::ops::Range<usize>>,
) -> Result<(f64, &'a Spanned<f64>), ScenarioError> {
    let s = c.shock.as_ref().ok_or_else(|| src.error(model_span, "channels.shock", "model = \"common-shock\" needs `shock`, the probability that the shared link state is up"))?;
    let shock = finite(src, s, "channels.shock")?;
    if !(shock > 0.0 && shock <= 1.0) {
        return Err(src.error(
            span(s),
            "channels.shock",
            format!("expected a probability in (0, 1], got {shock}"),
        ));
    }
    Ok((shock, s))
}

/// The fields of `[channels]` that `model` takes, and no other; an unknown model is refused.
pub(crate) fn check_fields(
    src: &Source,
    c: &RawChannels,
    model: &str,
    model_span: Option<std::ops::Range<usize>>,
) -> Result<(), ScenarioError> {
    let present = present_fields(c);
    let allowed: &[&str] = match model {
        "independent" => &[],
        "common-shock" => &["shock"],
        "covariance" => &["covariance"],
        "gilbert-elliott" => &[
            "p_good_to_bad",
            "p_bad_to_good",
            "loss_good",
            "loss_bad",
            "loss_rate",
            "shared",
        ],
        "markov" => &["transition", "arrival", "shared"],
        "distance" => &[
            "tx_power_dbm",
            "reference_loss_db",
            "reference_distance_m",
            "path_loss_exponent",
            "nakagami_m",
            "sensitivity_dbm",
            "nominal_gap",
        ],
        "ns3" => &[
            "propagation",
            "fading",
            "tx_power_dbm",
            "data_rate_mbps",
            "beacon_bytes",
            "interferers",
            "antenna_height_m",
            "calibration",
        ],
        "trace" => &["file", "segments", "calibration"],
        other => {
            return Err(src.error(model_span, "channels.model", format!("unknown channel model \"{other}\"; expected independent, common-shock, covariance, gilbert-elliott, markov, distance, ns3 or trace")));
        }
    };
    for (name, sp) in &present {
        if sp.is_some() && !allowed.contains(name) {
            return Err(src.error(
                sp.clone(),
                format!("channels.{name}"),
                format!("does not go with model = \"{model}\""),
            ));
        }
    }
    Ok(())
}

/// The Nakagami distance model's parameters (defaults where absent) and the arrival
/// probabilities it gives at the nominal gaps.
fn validate_distance(
    src: &Source,
    c: &RawChannels,
    n: usize,
    model_span: Option<std::ops::Range<usize>>,
    default_gap: &[f64],
) -> Result<(Distance, Vec<f64>, Vec<f64>), ScenarioError> {
    let num = |x: &Option<Spanned<f64>>, name: &str, default: f64| -> Result<f64, ScenarioError> {
        x.as_ref()
            .map_or(Ok(default), |s| finite(src, s, &format!("channels.{name}")))
    };
    let positive =
        |x: &Option<Spanned<f64>>, name: &str, default: f64| -> Result<f64, ScenarioError> {
            let v = num(x, name, default)?;
            if v > 0.0 {
                Ok(v)
            } else {
                Err(src.error(
                    x.as_ref().and_then(span),
                    format!("channels.{name}"),
                    format!("expected a value > 0, got {v}"),
                ))
            }
        };
    let model = Distance {
        tx_power_dbm: num(&c.tx_power_dbm, "tx_power_dbm", 20.0)?,
        reference_loss_db: num(&c.reference_loss_db, "reference_loss_db", 47.86)?,
        reference_distance_m: positive(&c.reference_distance_m, "reference_distance_m", 1.0)?,
        path_loss_exponent: positive(&c.path_loss_exponent, "path_loss_exponent", 2.75)?,
        nakagami_m: {
            let m = positive(&c.nakagami_m, "nakagami_m", 1.5)?;
            if m < 0.5 {
                return Err(src.error(
                    c.nakagami_m.as_ref().and_then(span),
                    "channels.nakagami_m",
                    format!("expected m >= 0.5 (Nakagami's definition), got {m}"),
                ));
            }
            m
        },
        sensitivity_dbm: num(&c.sensitivity_dbm, "sensitivity_dbm", -92.0)?,
    };
    let nominal_gap = match &c.nominal_gap {
        None => default_gap.to_vec(),
        Some(_) => per_link(src, &c.nominal_gap, "nominal_gap", n, 0.0, f64::MAX)?,
    };
    let p: Vec<f64> = nominal_gap.iter().map(|d| model.arrival(*d)).collect();
    if let Some(i) = p.iter().position(|x| *x <= 0.0) {
        return Err(src.error(
            model_span,
            "channels.nominal_gap",
            format!(
                "at the nominal gap {:.1} m link {} would never deliver a packet (p = 0)",
                nominal_gap[i],
                i + 1
            ),
        ));
    }
    Ok((model, nominal_gap, p))
}

/// The chains of a `gilbert-elliott` or `markov` channel model: validated transition matrices
/// (row-stochastic, irreducible) and arrival probabilities in `[0, 1]`, one chain per link or
/// one shared (`shared = true`). Gilbert–Elliott is the two-state chain with state 0 good and
/// state 1 bad, arrival `1 - loss`.
pub(crate) fn validate_markov(
    src: &Source,
    c: &RawChannels,
    model: &str,
    n: usize,
    model_span: Option<std::ops::Range<usize>>,
) -> Result<MarkovLinks, ScenarioError> {
    let shared = c.shared.as_ref().is_some_and(|s| *s.get_ref());
    let chain_error =
        |e: ChainError, field: &str, sp| src.error(sp, field.to_string(), e.to_string());
    let (chains, arrival) = if model == "gilbert-elliott" {
        let gb = per_link(src, &c.p_good_to_bad, "p_good_to_bad", n, 0.0, 1.0)?;
        let bg = per_link(src, &c.p_bad_to_good, "p_bad_to_good", n, 0.0, 1.0)?;
        let lg = per_link(src, &c.loss_good, "loss_good", n, 0.0, 1.0)?;
        let lb = match (&c.loss_bad, &c.loss_rate) {
            (Some(_), Some(r)) => {
                return Err(src.error(
                    span(r),
                    "channels.loss_rate",
                    "give loss_bad or loss_rate, not both",
                ))
            }
            (_, Some(r)) => {
                // loss_bad from the stationary loss rate: L = π_G loss_good + π_B loss_bad.
                let rate = per_link(src, &c.loss_rate, "loss_rate", n, 0.0, 1.0)?;
                let mut lb = Vec::with_capacity(n);
                for i in 0..n {
                    let pb = gb[i] / (gb[i] + bg[i]);
                    let need = (rate[i] - (1.0 - pb) * lg[i]) / pb;
                    if !(pb > 0.0 && (0.0..=1.0 + 1e-12).contains(&need)) {
                        return Err(src.error(
                            span(r),
                            "channels.loss_rate",
                            format!(
                                "link {}: the bad state holds {:.2}% of the time (p_good_to_bad = {}, p_bad_to_good = {}), so a loss rate of {} with loss_good = {} needs loss_bad = {need:.4}, outside [0, 1]",
                                i + 1,
                                100.0 * pb,
                                gb[i],
                                bg[i],
                                rate[i],
                                lg[i]
                            ),
                        ));
                    }
                    lb.push(need.min(1.0));
                }
                lb
            }
            _ => per_link(src, &c.loss_bad, "loss_bad", n, 0.0, 1.0)?,
        };
        let gb_span = c.p_good_to_bad.as_ref().and_then(span);
        let count = if shared { 1 } else { n };
        if shared {
            for (field, v, raw) in [
                ("p_good_to_bad", &gb, &c.p_good_to_bad),
                ("p_bad_to_good", &bg, &c.p_bad_to_good),
            ] {
                if v.iter().any(|x| x.to_bits() != v[0].to_bits()) {
                    return Err(src.error(
                        raw.as_ref().and_then(span),
                        format!("channels.{field}"),
                        "shared = true: one chain drives every link, so give one number",
                    ));
                }
            }
        }
        let mut chains = Vec::with_capacity(count);
        for i in 0..count {
            if gb[i] + bg[i] <= 0.0 {
                return Err(src.error(
                    gb_span,
                    "channels.p_good_to_bad",
                    "p_good_to_bad + p_bad_to_good must be > 0 (the chain must move)",
                ));
            }
            chains.push(
                MarkovChain::gilbert_elliott(gb[i], bg[i])
                    .map_err(|e| chain_error(e, "channels.p_good_to_bad", gb_span.clone()))?,
            );
        }
        let arrival = (0..n).map(|i| vec![1.0 - lg[i], 1.0 - lb[i]]).collect();
        (chains, arrival)
    } else {
        let t = c.transition.as_ref().ok_or_else(|| {
            src.error(
                model_span.clone(),
                "channels.transition",
                "model = \"markov\" needs `transition`, the S x S matrix of Pr(next state | state) (rows sum to 1)",
            )
        })?;
        let t_span = span(t);
        let m = matrix(
            src,
            t.get_ref(),
            "channels.transition".into(),
            t_span.clone(),
        )?;
        let chain =
            MarkovChain::new(m).map_err(|e| chain_error(e, "channels.transition", t_span))?;
        let states = chain.states();
        let a = c.arrival.as_ref().ok_or_else(|| {
            src.error(
                model_span.clone(),
                "channels.arrival",
                format!("model = \"markov\" needs `arrival`: the arrival probability in each of the {states} states, or one such list per link"),
            )
        })?;
        let a_span = span(a);
        let arrival: Vec<Vec<f64>> = match a.get_ref() {
            ListOrLists::One(v) => vec![v.clone(); n],
            ListOrLists::Many(v) if v.len() == n => v.clone(),
            ListOrLists::Many(v) => {
                return Err(src.error(
                    a_span,
                    "channels.arrival",
                    format!(
                        "expected one list for all links, or one per link ({n}), got {} lists",
                        v.len()
                    ),
                ))
            }
        };
        for (i, row) in arrival.iter().enumerate() {
            if row.len() != states {
                return Err(src.error(
                    a_span,
                    "channels.arrival",
                    format!(
                        "link {}: expected one probability per state ({states}), got {}",
                        i + 1,
                        row.len()
                    ),
                ));
            }
            if let Some(bad) = row
                .iter()
                .find(|x| !(x.is_finite() && (0.0..=1.0).contains(*x)))
            {
                return Err(src.error(
                    a_span,
                    "channels.arrival",
                    format!(
                        "link {}: arrival probability {bad} is outside [0, 1]",
                        i + 1
                    ),
                ));
            }
        }
        let chains = vec![chain; if shared { 1 } else { n }];
        (chains, arrival)
    };
    let links = MarkovLinks {
        chains,
        shared,
        arrival,
    };
    if let Some(i) = (0..n).find(|&i| links.marginal(i) <= 0.0) {
        let field = if model == "markov" {
            "arrival"
        } else {
            "loss_bad"
        };
        let sp = if model == "markov" {
            c.arrival.as_ref().and_then(span)
        } else {
            c.loss_bad.as_ref().and_then(span)
        };
        return Err(src.error(
            sp,
            format!("channels.{field}"),
            format!("link {} would never deliver a packet (p = 0)", i + 1),
        ));
    }
    Ok(links)
}

/// Necessary conditions for `m` to be the covariance of a Bernoulli vector with means `p`:
/// size, symmetry, `p_i (1 - p_i)` on the diagonal, the pairwise Fréchet bounds
/// `max(0, p_i + p_j - 1) <= E θ_i θ_j <= min(p_i, p_j)`, and positive semidefiniteness.
pub fn check_bernoulli_covariance(m: &DMatrix<f64>, p: &[f64]) -> Result<(), String> {
    let n = p.len();
    if m.nrows() != n || m.ncols() != n {
        return Err(format!(
            "expected a {n}x{n} matrix (one row per follower), got {}x{}",
            m.nrows(),
            m.ncols()
        ));
    }
    for i in 0..n {
        for j in 0..n {
            let v = m[(i, j)];
            if !v.is_finite() {
                return Err(format!("entry [{i}][{j}] = {v} is not a finite number"));
            }
            if (v - m[(j, i)]).abs() > 1e-12 {
                return Err(format!(
                    "not symmetric: [{i}][{j}] = {v} but [{j}][{i}] = {}",
                    m[(j, i)]
                ));
            }
            if i == j {
                let want = p[i] * (1.0 - p[i]);
                if (v - want).abs() > 1e-9 {
                    return Err(format!("diagonal [{i}][{i}] = {v}, but a Bernoulli({}) link has variance p(1-p) = {want}", p[i]));
                }
            } else {
                let lo = (p[i] + p[j] - 1.0).max(0.0) - p[i] * p[j];
                let hi = p[i].min(p[j]) - p[i] * p[j];
                if v < lo - 1e-12 || v > hi + 1e-12 {
                    return Err(format!("entry [{i}][{j}] = {v} is outside [{lo}, {hi}], the range any two Bernoulli links with these p can have"));
                }
            }
        }
    }
    let eig = m.clone().symmetric_eigenvalues();
    let min = eig.iter().cloned().fold(f64::INFINITY, f64::min);
    if min < -1e-10 {
        return Err(format!(
            "not positive semidefinite: smallest eigenvalue {min}"
        ));
    }
    Ok(())
}

/// Every field of `[channels]` but `model` and `seed`, with its span where given.
pub(crate) fn present_fields(
    c: &RawChannels,
) -> [(&'static str, Option<std::ops::Range<usize>>); 27] {
    [
        ("loss_rate", c.loss_rate.as_ref().and_then(span)),
        ("shared", c.shared.as_ref().and_then(span)),
        ("transition", c.transition.as_ref().and_then(span)),
        ("arrival", c.arrival.as_ref().and_then(span)),
        ("shock", c.shock.as_ref().and_then(span)),
        ("covariance", c.covariance.as_ref().and_then(span)),
        ("p_good_to_bad", c.p_good_to_bad.as_ref().and_then(span)),
        ("p_bad_to_good", c.p_bad_to_good.as_ref().and_then(span)),
        ("loss_good", c.loss_good.as_ref().and_then(span)),
        ("loss_bad", c.loss_bad.as_ref().and_then(span)),
        ("tx_power_dbm", c.tx_power_dbm.as_ref().and_then(span)),
        (
            "reference_loss_db",
            c.reference_loss_db.as_ref().and_then(span),
        ),
        (
            "reference_distance_m",
            c.reference_distance_m.as_ref().and_then(span),
        ),
        (
            "path_loss_exponent",
            c.path_loss_exponent.as_ref().and_then(span),
        ),
        ("nakagami_m", c.nakagami_m.as_ref().and_then(span)),
        ("sensitivity_dbm", c.sensitivity_dbm.as_ref().and_then(span)),
        ("nominal_gap", c.nominal_gap.as_ref().and_then(span)),
        ("propagation", c.propagation.as_ref().and_then(span)),
        ("fading", c.fading.as_ref().and_then(span)),
        ("data_rate_mbps", c.data_rate_mbps.as_ref().and_then(span)),
        ("beacon_bytes", c.beacon_bytes.as_ref().and_then(span)),
        ("interferers", c.interferers.as_ref().and_then(span)),
        (
            "antenna_height_m",
            c.antenna_height_m.as_ref().and_then(span),
        ),
        ("file", c.file.as_ref().and_then(span)),
        ("segments", c.segments.as_ref().and_then(span)),
        ("calibration", c.calibration.as_ref().and_then(span)),
        ("from_fit", c.from_fit.as_ref().and_then(span)),
    ]
}

/// `channels.from_fit`: the `[channels]` table of the file it names (relative to the
/// scenario), with the scenario's own `seed` in place of the file's where it gives one. Beside
/// `from_fit` the scenario's table may hold `seed` only. Returns the file's name and text, whose
/// table the scenario then validates (its errors name that file and its lines).
pub(crate) fn read_from_fit(
    src: &Source,
    c: &RawChannels,
    from: &Spanned<String>,
    dir: &std::path::Path,
) -> Result<(String, String), ScenarioError> {
    if c.model.is_some() {
        return Err(src.error(
            c.model.as_ref().and_then(span),
            "channels.model",
            "does not go with channels.from_fit: the table, its model included, comes from the file",
        ));
    }
    for (name, sp) in present_fields(c) {
        if sp.is_some() && name != "from_fit" {
            return Err(src.error(
                sp,
                format!("channels.{name}"),
                "does not go with channels.from_fit: the table comes from the file (only `seed` may stand beside it)",
            ));
        }
    }
    let path = dir.join(from.get_ref());
    let text = std::fs::read_to_string(&path).map_err(|e| {
        src.error(
            span(from),
            "channels.from_fit",
            format!("cannot read {}: {e}", path.display()),
        )
    })?;
    Ok((path.display().to_string(), text))
}
