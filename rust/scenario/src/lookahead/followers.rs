//! One `[[vehicles]]` entry of a look-ahead file as its followers: the preset and its
//! parameters (Plexe's, the linear controller's, or a custom loop's matrices), the vehicles it
//! hears (`uses`), and each link's arrival probability and compensation.

use super::*;

/// The preset parameter fields of a `controller` table that are set, with their spans
/// (`preset` first).
pub(crate) fn preset_fields(
    t: &RawTf,
) -> impl Iterator<Item = (&'static str, std::ops::Range<usize>)> + '_ {
    let named: [(&'static str, Option<std::ops::Range<usize>>); 15] = [
        ("preset", t.preset.as_ref().map(|s| s.span())),
        ("c1", t.c1.as_ref().map(|s| s.span())),
        ("xi", t.xi.as_ref().map(|s| s.span())),
        ("omega_n", t.omega_n.as_ref().map(|s| s.span())),
        ("h", t.h.as_ref().map(|s| s.span())),
        ("kp", t.kp.as_ref().map(|s| s.span())),
        ("kd", t.kd.as_ref().map(|s| s.span())),
        ("ka", t.ka.as_ref().map(|s| s.span())),
        ("kv", t.kv.as_ref().map(|s| s.span())),
        ("d", t.d.as_ref().map(|s| s.span())),
        ("lambda", t.lambda.as_ref().map(|s| s.span())),
        ("b", t.b.as_ref().map(|s| s.span())),
        ("k_leader", t.k_leader.as_ref().map(|s| s.span())),
        ("k_predecessor", t.k_predecessor.as_ref().map(|s| s.span())),
        ("k_first", t.k_first.as_ref().map(|s| s.span())),
    ];
    named.into_iter().filter_map(|(n, s)| s.map(|s| (n, s)))
}

/// The parameter `name` of a preset's table, checked finite and within `ok`.
fn param(
    src: &Source,
    t: &RawTf,
    field: &str,
    name: &str,
    default: f64,
    ok: (fn(f64) -> bool, &'static str),
) -> Result<f64, ScenarioError> {
    let value = match name {
        "c1" => &t.c1,
        "xi" => &t.xi,
        "omega_n" => &t.omega_n,
        "h" => &t.h,
        "kp" => &t.kp,
        "kd" => &t.kd,
        "ka" => &t.ka,
        "kv" => &t.kv,
        "d" => &t.d,
        "lambda" => &t.lambda,
        "b" => &t.b,
        "k_leader" => &t.k_leader,
        "k_predecessor" => &t.k_predecessor,
        "k_first" => &t.k_first,
        _ => unreachable!("a known parameter"),
    };
    let Some(v) = value else {
        return Ok(default);
    };
    let f = format!("{field}.{name}");
    let x = finite(src, v, &f)?;
    if !(ok.0)(x) {
        return Err(src.error(span(v), f, format!("expected {}, got {x}", ok.1)));
    }
    Ok(x)
}

fn preset(
    src: &Source,
    raw: &Spanned<RawTf>,
    field: &str,
    lookahead_loop: Option<&Spanned<RawLoop>>,
) -> Result<Preset, ScenarioError> {
    let t = raw.get_ref();
    if let Some(tf) = [
        ("zeros", t.zeros.is_some()),
        ("poles", t.poles.is_some()),
        ("gain", t.gain.is_some()),
        ("num", t.num.is_some()),
        ("den", t.den.is_some()),
    ]
    .iter()
    .find(|f| f.1)
    {
        return Err(src.error(
            span(raw),
            format!("{field}.{}", tf.0),
            "a preset is the whole controller: give either `preset` and its parameters, or a transfer function",
        ));
    }
    let name_raw = t.preset.as_ref().expect("a preset table");
    let name = name_raw.get_ref().as_str();
    type Check = (fn(f64) -> bool, &'static str);
    let any: Check = (|_| true, "a finite number");
    let positive: Check = (|x| x > 0.0, "a value > 0");
    let nonneg: Check = (|x| x >= 0.0, "a value >= 0");
    let xi_ok: Check = (|x| x >= 1.0, "ξ >= 1 (Plexe's CACC takes √(ξ² − 1))");
    let p = match name {
        "plexe-acc" => {
            let d = plexe::Acc::default();
            Preset::Acc(plexe::Acc {
                h: param(src, t, field, "h", d.h, positive)?,
                lambda: param(src, t, field, "lambda", d.lambda, any)?,
            })
        }
        "plexe-cacc" => {
            let d = plexe::Cacc::default();
            Preset::Cacc(plexe::Cacc {
                c1: param(src, t, field, "c1", d.c1, any)?,
                xi: param(src, t, field, "xi", d.xi, xi_ok)?,
                omega_n: param(src, t, field, "omega_n", d.omega_n, any)?,
            })
        }
        "plexe-ploeg" => {
            let d = plexe::Ploeg::default();
            Preset::Ploeg(plexe::Ploeg {
                h: param(src, t, field, "h", d.h, positive)?,
                kp: param(src, t, field, "kp", d.kp, any)?,
                kd: param(src, t, field, "kd", d.kd, any)?,
            })
        }
        "plexe-flatbed" => {
            let d = plexe::Flatbed::default();
            Preset::Flatbed(plexe::Flatbed {
                ka: param(src, t, field, "ka", d.ka, any)?,
                kv: param(src, t, field, "kv", d.kv, any)?,
                kp: param(src, t, field, "kp", d.kp, any)?,
                h: param(src, t, field, "h", d.h, nonneg)?,
                d: param(src, t, field, "d", d.d, nonneg)?,
            })
        }
        "linear" => {
            let d = linear::Linear::default();
            Preset::Linear(linear::Linear {
                kp: param(src, t, field, "kp", d.kp, any)?,
                kv: param(src, t, field, "kv", d.kv, any)?,
                ka: param(src, t, field, "ka", d.ka, any)?,
                h: param(src, t, field, "h", d.h, nonneg)?,
                d: param(src, t, field, "d", d.d, nonneg)?,
            })
        }
        "custom" => {
            let vehicle = field.trim_end_matches(".controller");
            let Some(l) = lookahead_loop else {
                return Err(src.error(span(raw), format!("{vehicle}.loop"), "missing: preset \"custom\" is the loop given by its matrices, `loop = { a, g, s, c_zeta, d_zeta, links = [{ b, c, d }, ...] }` (one link per entry of `uses`; docs/lookahead.md)"));
            };
            Preset::Custom(Box::new(custom_loop(src, l, &format!("{vehicle}.loop"))?))
        }
        "plexe-consensus" => {
            let d = plexe::Consensus::default();
            Preset::Consensus(plexe::Consensus {
                b: param(src, t, field, "b", d.b, any)?,
                h: param(src, t, field, "h", d.h, nonneg)?,
                k_leader: param(src, t, field, "k_leader", d.k_leader, any)?,
                k_predecessor: param(src, t, field, "k_predecessor", d.k_predecessor, any)?,
                k_first: param(src, t, field, "k_first", d.k_first, any)?,
            })
        }
        other => {
            return Err(src.error(
                span(name_raw),
                format!("{field}.preset"),
                format!(
                    "unknown preset \"{other}\"; expected one of {}",
                    PRESETS.join(", ")
                ),
            ))
        }
    };
    // A parameter the preset does not have.
    let own: Vec<&str> = p.parameters().iter().map(|(n, _)| *n).collect();
    if let Some((n, sp)) = preset_fields(t).find(|(n, _)| *n != "preset" && !own.contains(n)) {
        return Err(src.error(
            Some(sp),
            format!("{field}.{n}"),
            format!(
                "{} has no parameter `{n}`; its parameters are {}",
                p.name(),
                own.join(", ")
            ),
        ));
    }
    Ok(p)
}

/// A `loop` table's matrices as a loop; the senders are set from `uses` per follower, and the
/// shapes are checked with the whole platoon ([`LookAheadPlatoon::new`]).
fn custom_loop(
    src: &Source,
    raw: &Spanned<RawLoop>,
    field: &str,
) -> Result<LookAheadVehicle, ScenarioError> {
    let l = raw.get_ref();
    let sp = span(raw);
    let m =
        |rows: &[Vec<f64>], name: &str| matrix(src, rows, format!("{field}.{name}"), sp.clone());
    let a = m(&l.a, "a")?;
    let s = m(&l.s, "s")?;
    let n = a.nrows();
    let n_pred = l.d_zeta.len();
    let g = match &l.g {
        Some(g) => m(g, "g")?,
        None => DMatrix::zeros(n, n_pred),
    };
    let mut links = Vec::with_capacity(l.links.len());
    for (k, link) in l.links.iter().enumerate() {
        links.push(platoon_mss::lookahead::Link {
            sender: 0,
            b: m(&link.b, &format!("links[{k}].b"))?,
            c: m(&link.c, &format!("links[{k}].c"))?,
            d: m(&link.d, &format!("links[{k}].d"))?,
        });
    }
    for (name, x) in [("a", &l.a), ("s", &l.s)] {
        if x.iter().flatten().any(|v| !v.is_finite()) {
            return Err(src.error(
                sp.clone(),
                format!("{field}.{name}"),
                "every entry must be a finite number",
            ));
        }
    }
    Ok(LookAheadVehicle {
        a,
        g,
        links,
        s,
        c_zeta: nalgebra::RowDVector::from_row_slice(&l.c_zeta),
        d_zeta: nalgebra::RowDVector::from_row_slice(&l.d_zeta),
    })
}

/// A name of `uses` as the sender it names, for follower `i` of `n`; `None` for a
/// `predecessor-K` that reaches past the leader for this follower (the first `K − 1`
/// followers of a two-predecessor platoon hear fewer vehicles, as in the literature's TPF).
fn sender(
    src: &Source,
    name: &Spanned<String>,
    field: &str,
    i: usize,
    n: usize,
) -> Result<Option<usize>, ScenarioError> {
    let text = name.get_ref().as_str();
    let bad = |m: String| src.error(span(name), field, m);
    let j: i64 = match text {
        "predecessor" => i as i64 - 1,
        "leader" => 0,
        _ => {
            if let Some(k) = text.strip_prefix("predecessor-") {
                let k: i64 = k.parse().ok().filter(|k| *k >= 1).ok_or_else(|| {
                    bad(format!("\"{text}\": expected predecessor-K with K >= 1"))
                })?;
                if k as usize > n {
                    return Err(bad(format!("\"{text}\" is beyond the platoon for every follower: it has {n} followers, so K <= {n}")));
                }
                if k as usize > i {
                    return Ok(None);
                }
                i as i64 - k
            } else if let Some(j) = text.strip_prefix("vehicle-") {
                j.parse().map_err(|_| {
                    bad(format!(
                        "\"{text}\": expected vehicle-J with J a vehicle number (0 is the leader)"
                    ))
                })?
            } else {
                return Err(bad(format!("unknown vehicle \"{text}\"; expected predecessor, leader, predecessor-K or vehicle-J")));
            }
        }
    };
    if j < 0 {
        return Err(bad(format!("\"{text}\" of follower {i} would be vehicle {j}, beyond the platoon (the leader is vehicle 0)")));
    }
    if j as usize > n {
        return Err(bad(format!(
            "\"{text}\": vehicle {j} is beyond the platoon of {n} followers"
        )));
    }
    if j as usize >= i {
        return Err(bad(format!("\"{text}\" is vehicle {j}, which is not ahead of follower {i}: information flows backwards only")));
    }
    Ok(Some(j as usize))
}

fn probability(
    src: &Source,
    sp: &Spanned<NumOrList>,
    x: f64,
    field: &str,
) -> Result<f64, ScenarioError> {
    if !(x.is_finite() && x > 0.0 && x <= 1.0) {
        return Err(src.error(
            span(sp),
            field,
            format!("expected an arrival probability in (0, 1], got {x}"),
        ));
    }
    Ok(x)
}

pub(super) fn follower(
    src: &Source,
    e: usize,
    i: usize,
    n: usize,
    raw: &Spanned<RawVehicle>,
    bursty: bool,
) -> Result<Follower, ScenarioError> {
    let v = raw.get_ref();
    let at = |name: &str| format!("vehicles[{e}].{name}");
    let ctrl = v.controller.as_ref().ok_or_else(|| {
        src.error(span(raw), at("controller"), "missing: the platoon's other followers have look-ahead presets; give this one a preset too (`controller = { preset = \"plexe-cacc\" }`): a paper loop, which beacons only its position, cannot lead a preset that needs speeds and commands")
    })?;
    if ctrl.get_ref().preset.is_none() {
        return Err(src.error(span(ctrl), at("controller.preset"), "missing: the platoon's other followers have look-ahead presets; a paper loop, which beacons only its position, cannot mix with presets that need speeds and commands"));
    }
    let preset = preset(src, ctrl, &at("controller"), v.lookahead_loop.as_ref())?;
    if let (Some(l), false) = (&v.lookahead_loop, matches!(preset, Preset::Custom(_))) {
        return Err(src.error(
            span(l),
            at("loop"),
            format!(
                "goes with `controller = {{ preset = \"custom\" }}` only; {} builds its own loop",
                preset.name()
            ),
        ));
    }
    for (name, given) in [
        ("plant", v.plant.as_ref().map(|s| s.span())),
        ("headway", v.headway.as_ref().map(|s| s.span())),
        ("strategy", v.strategy.as_ref().map(|s| s.span())),
        (
            "gain_schedule_window",
            v.gain_schedule_window.as_ref().map(|s| s.span()),
        ),
        ("custom", v.custom.as_ref().map(|s| s.span())),
    ] {
        if let Some(sp) = given {
            return Err(src.error(Some(sp), at(name), format!("does not go with a preset: {} has its own plant (SUMO's first-order engine lag, `engine_lag`), spacing policy and compensation ({})", preset.name(), if preset.is_plexe() { "hold, as Plexe's" } else { "per link: `compensation`" })));
        }
    }
    if let Preset::Custom(_) = preset {
        for (name, given) in [
            ("engine_lag", v.engine_lag.as_ref().map(|s| s.span())),
            ("compensation", v.compensation.as_ref().map(|s| s.span())),
        ] {
            if let Some(sp) = given {
                return Err(src.error(Some(sp), at(name), "does not go with preset \"custom\": the plant and each link's compensation are in the loop's matrices"));
            }
        }
    }
    let engine_lag = optional_nonneg(src, &v.engine_lag, &at("engine_lag"), 0.5)?;
    let length = optional_nonneg(src, &v.length, &at("length"), DEFAULT_LENGTH)?;
    let min_gap = optional_nonneg(src, &v.min_gap, &at("min_gap"), DEFAULT_MIN_GAP)?;
    // `uses`, in the file's order (which orders `p` and `compensation`): a Plexe preset's
    // set is its controller's; the linear controller's is free (default: the predecessor).
    let roles: Vec<Option<usize>> = match &v.uses {
        None if !preset.is_plexe() => vec![Some(i - 1)],
        None => preset.senders(i).into_iter().map(Some).collect(),
        Some(list) => {
            let mut out = Vec::new();
            for name in list.get_ref() {
                out.push(sender(src, name, &at("uses"), i, n)?);
            }
            if preset.is_plexe() {
                let mut want = preset.senders(i);
                want.sort_unstable();
                let mut got: Vec<usize> = out.iter().flatten().copied().collect();
                got.sort_unstable();
                got.dedup();
                if got != want || (i > 1 && out.len() != want.len()) || out.contains(&None) {
                    let hears = match (preset.has_links(), preset.hears_leader()) {
                        (false, _) => "nothing over the air (radar only)",
                        (true, true) => "its predecessor and the leader",
                        (true, false) => "its predecessor",
                    };
                    return Err(src.error(span(list), at("uses"), format!("{} hears {hears}: uses = [{}] names other vehicles (follower {i} would hear {got:?}, the preset hears {want:?}); a Plexe preset's topology is its controller's (the `linear` preset hears any set)", preset.name(), list.get_ref().iter().map(|s| format!("\"{}\"", s.get_ref())).collect::<Vec<_>>().join(", "))));
                }
            } else if out.iter().all(Option::is_none) {
                return Err(src.error(span(list), at("uses"), format!("follower {i} would hear no vehicle: the linear controller needs at least one ahead of it (add \"predecessor\" or \"leader\")")));
            }
            out
        }
    };
    if let Preset::Custom(c) = &preset {
        let at_uses = v.uses.as_ref().map_or_else(|| span(raw), span);
        let resolved: Vec<usize> = roles.iter().flatten().copied().collect();
        let mut distinct = resolved.clone();
        distinct.sort_unstable();
        distinct.dedup();
        if resolved.len() != roles.len() || distinct.len() != roles.len() {
            return Err(src.error(at_uses, at("uses"), format!("follower {i} would hear {resolved:?} for the {} entries of uses: a custom loop's links are its own matrices, so every entry must name a distinct vehicle for every follower of the entry (give the first followers an entry of their own)", roles.len())));
        }
        if c.links.len() != roles.len() {
            return Err(src.error(
                v.lookahead_loop.as_ref().and_then(span),
                at("loop.links"),
                format!(
                    "{} links for the {} entries of uses: give one `{{ b, c, d }}` per entry",
                    c.links.len(),
                    roles.len()
                ),
            ));
        }
    }
    // The links: one per distinct sender, in the order of first mention (the first
    // follower's predecessor is the leader: one beacon, one link, the first entry's).
    let mut senders: Vec<usize> = Vec::new();
    let mut entry_of: Vec<usize> = Vec::new();
    let order: Vec<usize> = if preset.is_plexe() {
        preset.senders(i)
    } else {
        roles.iter().flatten().copied().collect()
    };
    for s in order {
        if !senders.contains(&s) {
            senders.push(s);
            entry_of.push(
                roles
                    .iter()
                    .position(|r| *r == Some(s))
                    .expect("a sender of `uses`"),
            );
        }
    }
    let entries_text = if v.uses.is_some() {
        "as given"
    } else if preset.is_plexe() {
        "the preset's: predecessor, leader"
    } else {
        "the default: predecessor"
    };
    let ps: Vec<f64> = match &v.p {
        None if senders.is_empty() => vec![],
        // Over bursty links the chain gives p (filled in with the channels).
        None if bursty => vec![f64::NAN; senders.len()],
        None => {
            return Err(src.error(span(raw), at("p"), "missing: the arrival probability of each link (one number for all, or one per entry of `uses`)"))
        }
        Some(sp) if senders.is_empty() => {
            return Err(src.error(span(sp), at("p"), format!("{} hears nothing over the air (radar only): it has no link to give p", preset.name())))
        }
        Some(sp) => match sp.get_ref() {
            NumOrList::One(x) => {
                let x = probability(src, sp, *x, &at("p"))?;
                vec![x; senders.len()]
            }
            NumOrList::Many(list) => {
                if list.len() != roles.len() {
                    return Err(src.error(span(sp), at("p"), format!("{} values for the {} entries of uses ({entries_text}): give one per entry, or one number for every link", list.len(), roles.len())));
                }
                let mut out = Vec::with_capacity(senders.len());
                for k in &entry_of {
                    out.push(probability(src, sp, list[*k], &at("p"))?);
                }
                out
            }
        },
    };
    let comps: Vec<Compensation> = match &v.compensation {
        None => vec![Compensation::Hold; senders.len()],
        Some(c) if preset.is_plexe() => {
            return Err(src.error(span(c), at("compensation"), format!("{} holds a lost beacon, as Plexe does; the compensation is chosen per link for the `linear` preset only", preset.name())))
        }
        Some(c) => {
            let name = |x: &str| {
                Compensation::from_name(x).ok_or_else(|| {
                    src.error(span(c), at("compensation"), format!("unknown compensation \"{x}\"; expected one of {}", Compensation::NAMES.join(", ")))
                })
            };
            match c.get_ref() {
                StrOrList::One(x) => vec![name(x)?; senders.len()],
                StrOrList::Many(list) => {
                    if list.len() != roles.len() {
                        return Err(src.error(span(c), at("compensation"), format!("{} values for the {} entries of uses ({entries_text}): give one per entry, or one name for every link", list.len(), roles.len())));
                    }
                    let mut out = Vec::with_capacity(senders.len());
                    for x in list {
                        name(x)?;
                    }
                    for k in &entry_of {
                        out.push(name(&list[*k])?);
                    }
                    out
                }
            }
        }
    };
    Ok(Follower {
        index: i,
        entry: e,
        preset,
        engine_lag,
        length,
        min_gap,
        links: senders
            .into_iter()
            .zip(ps)
            .zip(comps)
            .map(|((sender, p), compensation)| LinkSpec {
                sender,
                p,
                compensation,
            })
            .collect(),
    })
}
