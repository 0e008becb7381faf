use super::*;

const VALID: &str = r#"
name = "t"
step_length = 0.5
steps = 20

[leader]
speed = 10.0

[[vehicles]]
count = 3
plant = { zeros = [], poles = [1.0], gain = 1.0 }
controller = { zeros = [0.0, 0.88], poles = [1.0, -0.79, 0.8], gain = 0.27 }
headway = 2.0
strategy = "hold-error-and-control"
p = 0.9

[channels]
model = "common-shock"
shock = 0.97
seed = 7
"#;

fn parse(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::parse(text, Path::new("s.toml"))
}

/// Replaces the first occurrence of `from` in the valid scenario.
fn with(from: &str, to: &str) -> String {
    assert!(VALID.contains(from), "{from}");
    VALID.replacen(from, to, 1)
}

fn err(text: &str) -> ScenarioError {
    parse(text).expect_err("should be rejected")
}

#[test]
fn valid_scenario_expands_and_converts_units() {
    let s = parse(VALID).unwrap();
    assert_eq!(s.vehicles.len(), 3);
    assert_eq!(s.seed, 7);
    let VehicleKind::Blocks { blocks, .. } = &s.vehicles[2].kind else {
        panic!()
    };
    assert_eq!(blocks.h, 4.0, "h = headway / step_length");
    let y = s.leader_trajectory();
    assert_eq!(y.len(), 21);
    assert!((y[4] - 10.0 * 0.5 * 4.0).abs() < 1e-12);
    assert!((s.leader.final_slope(0.5) - 5.0).abs() < 1e-12);
    let pt = s.p_theta();
    assert!((pt.get(0, 1) - 0.81 * (1.0 / 0.97 - 1.0)).abs() < 1e-15);
}

#[test]
fn profile_leader_follows_the_discretisation() {
    let text = with(
        "speed = 10.0",
        "segments = [ { until = 2.0, accel = 2.0 }, { until = 3.0, accel = -10.0 } ]",
    );
    let s = parse(&text).unwrap();
    let y = s.leader_trajectory();
    // v: 0, 1, 2, 3, 4 (t < 2), then decelerate at -10 clipped at 0.
    let ts = 0.5;
    let mut v = 0.0f64;
    let mut pos = 0.0;
    for k in 0..=20 {
        assert!((y[k] - pos).abs() < 1e-12, "k={k}");
        pos += v * ts;
        let t = k as f64 * ts;
        let a = if t < 2.0 {
            2.0
        } else if t < 3.0 {
            -10.0
        } else {
            0.0
        };
        v = (v + a * ts).max(0.0);
    }
    assert_eq!(s.leader.final_slope(ts), 0.0);
}

#[test]
fn errors_name_the_field_and_line() {
    let cases: &[(&str, &str, &str)] = &[
        ("p = 0.9", "p = 1.5", "vehicles[0].p"),
        ("p = 0.9", "p = 0.0", "vehicles[0].p"),
        ("p = 0.9", "p = nan", "vehicles[0].p"),
        ("p = 0.9", "p = \"high\"", "vehicles[0].p"),
        ("step_length = 0.5", "step_length = -1.0", "step_length"),
        ("steps = 20", "steps = 0", "steps"),
        ("count = 3", "count = 0", "vehicles[0].count"),
        (
            "strategy = \"hold-error-and-control\"",
            "strategy = \"hold-everything\"",
            "vehicles[0].strategy",
        ),
        ("shock = 0.97", "shock = 0.5", "channels.shock"),
        (
            "headway = 2.0",
            "headway = 2.0\nwheels = 4",
            "vehicles[0].wheels",
        ),
        (
            "poles = [1.0], gain = 1.0",
            "poles = [0.5], gain = 1.0",
            "vehicles[0].plant",
        ),
        (
            "zeros = [], poles = [1.0]",
            "zeros = [0.3], poles = [1.0]",
            "vehicles[0].plant",
        ),
        (
            "zeros = [0.0, 0.88], poles",
            "zeros = [0.0, 0.88, 0.1], poles",
            "vehicles[0].controller",
        ),
        (
            "zeros = [0.0, 0.88], poles",
            "zeros = [0.0, \"x\"], poles",
            "vehicles[0].controller.zeros",
        ),
        (
            "model = \"common-shock\"",
            "model = \"rayleigh\"",
            "channels.model",
        ),
    ];
    for (from, to, field) in cases {
        let e = err(&with(from, to));
        assert_eq!(e.field, *field, "{to}: {e}");
        assert!(e.line.is_some(), "{to}: {e}");
        assert_eq!(e.file, "s.toml");
        let shown = e.to_string();
        assert!(shown.starts_with("s.toml:"), "{shown}");
        assert!(shown.contains(field), "{shown}");
    }
}

#[test]
fn errors_point_at_the_right_line() {
    let e = err(&with("p = 0.9", "p = 2.0"));
    let line = VALID
        .lines()
        .position(|l| l.starts_with("p = 0.9"))
        .unwrap()
        + 1;
    assert_eq!(e.line, Some(line));
}

#[test]
fn missing_required_fields_are_named() {
    let e = err(&VALID.replacen("name = \"t\"\n", "", 1));
    assert!(e.message.contains("name"), "{e}");
    let e = err(&with("headway = 2.0\n", ""));
    assert_eq!(e.field, "vehicles[0].headway", "{e}");
}

#[test]
fn covariance_must_be_one_a_bernoulli_vector_can_have() {
    let base = VALID.replacen(
        "model = \"common-shock\"\nshock = 0.97",
        "model = \"covariance\"\ncovariance = COV",
        1,
    );
    let ok = "[[0.09, 0.01, 0.01], [0.01, 0.09, 0.01], [0.01, 0.01, 0.09]]";
    assert!(parse(&base.replace("COV", ok)).is_ok());
    for bad in [
        "[[0.09, 0.5, 0.0], [0.5, 0.09, 0.0], [0.0, 0.0, 0.09]]", // outside the Fréchet bounds
        "[[0.1, 0.0, 0.0], [0.0, 0.09, 0.0], [0.0, 0.0, 0.09]]",  // wrong variance
        "[[0.09, 0.09, -0.09], [0.09, 0.09, 0.09], [-0.09, 0.09, 0.09]]", // not PSD
        "[[0.09, 0.0], [0.0, 0.09]]",                             // wrong size
    ] {
        let e = err(&base.replace("COV", bad));
        assert_eq!(e.field, "channels.covariance", "{bad}: {e}");
    }
}

#[test]
fn gain_schedule_divides_by_the_mean_arrival_rate() {
    let text = with("count = 3\n", "").replacen("p = 0.9", "p = 0.8\ngain_schedule_window = 2", 1);
    let text = text.replacen(
        "[channels]\nmodel = \"common-shock\"\nshock = 0.97",
        "[channels]\nmodel = \"independent\"",
        1,
    );
    let mut text2 = text.clone();
    // A second follower with p = 0.6.
    let entry_start = text.find("[[vehicles]]").unwrap();
    let entry_end = text.find("[channels]").unwrap();
    let entry = text[entry_start..entry_end].replacen("p = 0.8", "p = 0.6", 1);
    text2.insert_str(entry_end, &entry);
    let s = parse(&text2).unwrap();
    let gain = |i: usize| match &s.vehicles[i].kind {
        VehicleKind::Blocks { controller, .. } => controller.num().leading(),
        _ => unreachable!(),
    };
    assert!((gain(0) - 0.27 / 0.8).abs() < 1e-12);
    assert!((gain(1) - 0.27 / 0.7).abs() < 1e-12);
}

#[test]
fn gilbert_elliott_implies_p_and_checks_a_given_one() {
    let ge = "[channels]\nmodel = \"gilbert-elliott\"\np_good_to_bad = 0.02\np_bad_to_good = 0.1\nloss_good = 0.0\nloss_bad = 0.6\nseed = 7";
    let base = VALID.replacen(
        "[channels]\nmodel = \"common-shock\"\nshock = 0.97\nseed = 7",
        ge,
        1,
    );
    // p given and equal to the stationary arrival 1 - (0.02/0.12) 0.6 = 0.9.
    let s = parse(&base).unwrap();
    assert_eq!(s.channel.name(), "gilbert-elliott");
    assert!((s.vehicles[0].p - 0.9).abs() < 1e-12);
    // p left out: implied.
    let s = parse(&base.replacen("p = 0.9\n", "", 1)).unwrap();
    assert!((s.vehicles[2].p - 0.9).abs() < 1e-12);
    // p given and different: an error that names it and gives the implied value.
    let e = err(&base.replacen("p = 0.9", "p = 0.8", 1));
    assert_eq!(e.field, "vehicles[0].p", "{e}");
    assert!(e.message.contains("0.9"), "{e}");
    // A per-link list of the wrong length.
    let e = err(&base.replacen("loss_bad = 0.6", "loss_bad = [0.6, 0.6]", 1));
    assert_eq!(e.field, "channels.loss_bad", "{e}");
}

#[test]
fn distance_model_defaults_the_nominal_gap_from_headway_and_speed() {
    let d = "[channels]\nmodel = \"distance\"\npath_loss_exponent = 2.0\nseed = 7";
    let base = VALID
        .replacen(
            "[channels]\nmodel = \"common-shock\"\nshock = 0.97\nseed = 7",
            d,
            1,
        )
        .replacen("p = 0.9\n", "", 1);
    let s = parse(&base).unwrap();
    let platoon_channel::ChannelModel::Distance { model, nominal_gap } = &s.channel else {
        panic!()
    };
    // min_gap 2 m + headway 2 s x 10 m/s.
    assert!((nominal_gap[0] - 22.0).abs() < 1e-12);
    assert!((s.vehicles[0].p - model.arrival(22.0)).abs() < 1e-15);
    let e = err(&base.replacen("path_loss_exponent = 2.0", "path_loss_exponent = -1.0", 1));
    assert_eq!(e.field, "channels.path_loss_exponent", "{e}");
    let e = err(&base.replacen("path_loss_exponent = 2.0", "shock = 0.9", 1));
    assert_eq!(e.field, "channels.shock", "{e}");
}

#[test]
fn models_that_take_p_from_the_vehicles_need_it() {
    let e = err(&with("p = 0.9\n", ""));
    assert_eq!(e.field, "vehicles[0].p", "{e}");
    assert!(e.line.is_some());
}

/// `[expect]` is validated like every other table: allowed values, known keys, not empty.
#[test]
fn expectations_are_validated_with_the_field_named() {
    let s = parse(&format!(
        "{VALID}\n[expect]\nverdict = \"mss\"\nconclusion = \"confirmed\"\n"
    ))
    .unwrap();
    assert_eq!(s.expect.verdict.as_deref(), Some("mss"));
    assert_eq!(s.expect.conclusion.as_deref(), Some("confirmed"));
    assert!(parse(VALID).unwrap().expect.is_empty());
    for (table, field, says) in [
        (
            "verdict = \"stable\"",
            "expect.verdict",
            "\"mss\", \"not-mss\"",
        ),
        (
            "conclusion = \"ok\"",
            "expect.conclusion",
            "\"confirmed\", \"rejected\"",
        ),
        (
            "verdict = \"mss\"\nruns = 3",
            "expect.runs",
            "unknown field",
        ),
        ("", "expect", "at least one of"),
    ] {
        let e = err(&format!("{VALID}\n[expect]\n{table}\n"));
        assert_eq!(e.field, field, "{table}: {e}");
        assert!(e.line.is_some(), "{table}: {e}");
        assert!(e.to_string().contains(says), "{table}: {e}");
    }
}

/// The background traffic of the committed scenes, as the default batch size counts it: the
/// motorway's two flows (1,800 and 500 veh/h) over its 240 s, the urban arterial's four
/// 400 veh/h side streets; none on the straight road; `None` for a file of the SUMO package.
#[test]
fn background_traffic_is_counted_from_the_route_files() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../sumo_scenarios");
    let count = |file: &str| {
        let s = Scenario::load(&dir.join(file)).unwrap();
        let sumo = s.sumo.as_ref().unwrap();
        background_vehicles(sumo, sumo.begin + s.steps as f64 * s.step_length)
    };
    assert_eq!(count("motorway/motorway.toml"), Some(120 + 34));
    assert_eq!(count("urban/urban.toml"), Some(4 * 27));
    assert_eq!(count("straight/straight.toml"), Some(0));
    assert_eq!(count("real/a10-motorway.toml"), None);
}
