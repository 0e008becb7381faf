//! `[[vehicles]]`: each follower's loop `F_i` (Lemma 1), from plant, controller, headway and
//! strategy, or from its matrices.

use super::*;

/// How a follower's loop is described.
#[derive(Debug, Clone, PartialEq)]
pub enum VehicleKind {
    /// Plant, controller, headway and a named strategy. The controller here already
    /// includes the gain schedule, if any.
    Blocks {
        plant: TransferFunction,
        controller: TransferFunction,
        blocks: VehicleBlocks,
    },
    /// `F_i` given directly.
    Custom(VehicleModel),
}

/// One follower, `index` = 1..N.
#[derive(Debug, Clone, PartialEq)]
pub struct Vehicle {
    pub index: usize,
    /// Which `[[vehicles]]` entry it came from (0-based).
    pub entry: usize,
    pub kind: VehicleKind,
    pub model: VehicleModel,
    pub strategy: Option<Strategy>,
    pub headway: f64,
    pub p: f64,
    pub length: f64,
    pub min_gap: f64,
}

pub(crate) fn roots(list: &[RawRoot]) -> Vec<Root> {
    list.iter()
        .map(|r| match r {
            RawRoot::Real(x) => Root::Real(*x),
            RawRoot::Pair([re, im]) => Root::Pair { re: *re, im: *im },
        })
        .collect()
}

pub(crate) fn transfer_function(
    src: &Source,
    raw: &Spanned<RawTf>,
    field: &str,
) -> Result<TransferFunction, ScenarioError> {
    let t = raw.get_ref();
    let err = |m: String| src.error(span(raw), field, m);
    if let Some((name, sp)) = crate::lookahead::preset_fields(t).next() {
        return Err(src.error(
            Some(sp),
            format!("{field}.{name}"),
            "belongs to a look-ahead preset (`controller = { preset = \"plexe-cacc\", ... }`), not to a transfer function",
        ));
    }
    let zpk = t.zeros.is_some() || t.poles.is_some() || t.gain.is_some();
    let coef = t.num.is_some() || t.den.is_some();
    let tf = match (zpk, coef) {
        (true, false) => {
            let poles = t
                .poles
                .as_ref()
                .ok_or_else(|| err("zero-pole-gain form needs `poles`".into()))?;
            TransferFunction::from_zpk(
                &roots(t.zeros.as_deref().unwrap_or(&[])),
                &roots(poles),
                t.gain.unwrap_or(1.0),
            )
        }
        (false, true) => {
            let (Some(num), Some(den)) = (&t.num, &t.den) else {
                return Err(err("coefficient form needs both `num` and `den`".into()));
            };
            TransferFunction::from_coefficients(num, den)
        }
        (true, true) => {
            return Err(err(
                "give either { zeros, poles, gain } or { num, den }, not both".into(),
            ))
        }
        (false, false) => {
            return Err(err("expected { zeros, poles, gain } or { num, den }".into()))
        }
    };
    tf.map_err(|e| err(e.to_string()))
}

pub(crate) fn validate_vehicle(
    src: &Source,
    e: usize,
    index: usize,
    raw: &Spanned<RawVehicle>,
    step_length: f64,
    p: f64,
    tau: f64,
) -> Result<Vehicle, ScenarioError> {
    let v = raw.get_ref();
    let at = |name: &str| format!("vehicles[{e}].{name}");
    let nonneg = |x: &Option<Spanned<f64>>, name: &str, default: f64| {
        optional_nonneg(src, x, &at(name), default)
    };
    let length = nonneg(&v.length, "length", DEFAULT_LENGTH)?;
    let min_gap = nonneg(&v.min_gap, "min_gap", DEFAULT_MIN_GAP)?;
    let Some(strategy_raw) = v.strategy.as_ref() else {
        return Err(src.error(
            span(raw),
            at("strategy"),
            "missing: the compensation strategy (a paper controller needs one; look-ahead presets, `controller = { preset = ... }`, hold)",
        ));
    };
    for (name, given) in [
        ("uses", v.uses.as_ref().map(|u| u.span())),
        ("engine_lag", v.engine_lag.as_ref().map(|x| x.span())),
        ("compensation", v.compensation.as_ref().map(|x| x.span())),
        ("loop", v.lookahead_loop.as_ref().map(|x| x.span())),
    ] {
        if let Some(sp) = given {
            return Err(src.error(Some(sp), at(name), "goes with a look-ahead preset (`controller = { preset = \"plexe-cacc\" }`, ...) only"));
        }
    }
    let strategy_name = strategy_raw.get_ref().as_str();
    if strategy_name == "custom" {
        let Some(c) = &v.custom else {
            return Err(src.error(span(strategy_raw), at("custom"), "strategy \"custom\" needs a `custom = { a, b, c_y, c_zeta, c_v, d_zeta, d_v }` table"));
        };
        let cs = span(c);
        let cr = c.get_ref();
        let model = VehicleModel::custom(
            matrix(src, &cr.a, at("custom.a"), cs.clone())?,
            matrix(src, &cr.b, at("custom.b"), cs.clone())?,
            RowDVector::from_row_slice(&cr.c_y),
            RowDVector::from_row_slice(&cr.c_zeta),
            matrix(src, &cr.c_v, at("custom.c_v"), cs.clone())?,
            cr.d_zeta,
            DVector::from_row_slice(&cr.d_v),
        )
        .map_err(|err| src.error(cs, at("custom"), format!("follower {index}: {err}")))?;
        let headway = nonneg(&v.headway, "headway", 0.0)?;
        return Ok(Vehicle {
            index,
            entry: e,
            kind: VehicleKind::Custom(model.clone()),
            model,
            strategy: None,
            headway,
            p,
            length,
            min_gap,
        });
    }
    if let Some(c) = &v.custom {
        return Err(src.error(
            span(c),
            at("custom"),
            "goes with strategy = \"custom\" only",
        ));
    }
    let strategy = Strategy::from_name(strategy_name).ok_or_else(|| {
        let names: Vec<&str> = Strategy::ALL.iter().map(|s| s.name()).collect();
        src.error(
            span(strategy_raw),
            at("strategy"),
            format!(
                "unknown strategy \"{strategy_name}\"; expected one of {}, custom",
                names.join(", ")
            ),
        )
    })?;
    let plant_raw = v
        .plant
        .as_ref()
        .ok_or_else(|| src.error(span(raw), at("plant"), "missing: the plant G_i(z)"))?;
    let ctrl_raw = v.controller.as_ref().ok_or_else(|| {
        src.error(
            span(raw),
            at("controller"),
            "missing: the controller K_i(z)",
        )
    })?;
    let head_raw = v
        .headway
        .as_ref()
        .ok_or_else(|| src.error(span(raw), at("headway"), "missing: the time headway [s]"))?;
    let plant = transfer_function(src, plant_raw, &at("plant"))?;
    let controller = transfer_function(src, ctrl_raw, &at("controller"))?.scaled(1.0 / tau);
    let headway = finite(src, head_raw, &at("headway"))?;
    if headway < 0.0 {
        return Err(src.error(
            span(head_raw),
            at("headway"),
            format!("expected a headway >= 0 s, got {headway}"),
        ));
    }
    let h = headway / step_length;
    let blocks = VehicleBlocks::new(&plant, &controller, h, strategy).map_err(|err| {
        use platoon_mss::ModelError as M;
        let (field, s) = match err {
            M::Plant(_) | M::PlantNotStrictlyProper { .. } | M::PlantWithoutIntegrator => {
                (at("plant"), span(plant_raw))
            }
            M::Headway(_) => (at("headway"), span(head_raw)),
            _ => (at("controller"), span(ctrl_raw)),
        };
        src.error(s, field, format!("follower {index}: {err}"))
    })?;
    let model = VehicleModel::from_blocks(&blocks);
    Ok(Vehicle {
        index,
        entry: e,
        kind: VehicleKind::Blocks {
            plant,
            controller,
            blocks,
        },
        model,
        strategy: Some(strategy),
        headway,
        p,
        length,
        min_gap,
    })
}
