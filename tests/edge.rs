//! Numerical edge cases get honest answers: a spectral radius within the tolerance of 1 is
//! "undetermined at tolerance 1e-9", an (I - alpha) that is nearly singular gives no NaN or
//! inf, and nothing prints NaN or inf as a verdict.

use crate::common::{platoon, root, scratch};
use platoon_scenario::Scenario;
use std::path::Path;

fn case1(p: f64) -> String {
    std::fs::read_to_string(root().join("sumo_scenarios/paper/arrival-rates-case1-p050-p050.toml"))
        .unwrap()
        .replace("p = 0.5\n", &format!("p = {p:?}\n"))
}

fn rho2(p: f64) -> f64 {
    let s = Scenario::parse(&case1(p), Path::new("edge.toml")).unwrap();
    platoon_mss::analyze(&s.platoon()).vehicles[0]
        .rho_second_moment
        .unwrap()
}

/// `analyze` and `analyze --json` on `text`: exit 0, no NaN or inf anywhere.
fn analyze_both(name: &str, text: &str) -> (String, serde_json::Value) {
    let dir = scratch(name);
    let file = dir.join("edge.toml");
    std::fs::write(&file, text).unwrap();
    let out = platoon(&["analyze", file.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let txt = String::from_utf8_lossy(&out.stdout).to_string();
    let js = platoon(&["analyze", file.to_str().unwrap(), "--json"]);
    assert!(js.status.success());
    let js_text = String::from_utf8_lossy(&js.stdout).to_string();
    for t in [&txt, &js_text] {
        // Every word, but the column headings mean(inf) and var(inf) (k -> infinity).
        let low = t
            .to_lowercase()
            .replace("mean(inf)", "")
            .replace("var(inf)", "");
        let bad = low
            .split(|c: char| !c.is_alphanumeric())
            .any(|w| matches!(w, "nan" | "inf" | "infinity"));
        assert!(!bad, "{name}: {t}");
    }
    (txt, serde_json::from_str(&js_text).unwrap())
}

/// p at the MSS boundary of the paper's case 1 (rho2 = 1 at p = 0.20200), found by bisection
/// to within 1e-12 of rho2 = 1: the verdict is undetermined at the tolerance, not a guess.
#[test]
fn a_radius_within_the_tolerance_of_one_is_undetermined() {
    let (mut lo, mut hi) = (0.15, 0.25);
    assert!(rho2(lo) > 1.0 && rho2(hi) < 1.0);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if rho2(mid) > 1.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let p = hi;
    assert!(
        (rho2(p) - 1.0).abs() < 1e-9,
        "bisection reached rho2 = {}",
        rho2(p)
    );
    let (txt, js) = analyze_both("edge-boundary", &case1(p));
    assert!(
        txt.contains("undetermined") && txt.contains("1e-9"),
        "{txt}"
    );
    assert_eq!(js["mss"], serde_json::Value::Null, "{js}");
    assert_eq!(js["variance_converges"], serde_json::Value::Null, "{js}");
    // And a little way off the boundary, decided both ways.
    let (_, below) = analyze_both("edge-below", &case1(p - 1e-4));
    let (_, above) = analyze_both("edge-above", &case1(p + 1e-4));
    assert_eq!(
        (below["mss"].clone(), above["mss"].clone()),
        (false.into(), true.into())
    );
}

/// p = 1e-10: rho(alpha) is within 1e-9 of 1, so (I - alpha) is nearly singular: the mean
/// condition is undetermined at the tolerance (with no NaN or inf for the zeros at z = 1 or
/// the stationary values), while the variance clearly diverges, which decides the verdict.
#[test]
fn a_nearly_singular_i_minus_alpha_is_not_a_guess() {
    let (txt, js) = analyze_both("edge-singular", &case1(1e-10));
    let rho = js["vehicles"][0]["rho_alpha"].as_f64().unwrap();
    assert!((1.0 - rho) < 1e-9, "{rho}");
    assert_eq!(js["mean_converges"], serde_json::Value::Null, "{txt}");
    assert_eq!(js["variance_converges"], false, "{txt}");
    assert_eq!(js["mss"], false, "{txt}");
    assert!(
        txt.contains("undetermined at tolerance 1e-9: rho(alpha)"),
        "{txt}"
    );
    assert!(js["vehicles"][0]["stationary_mean"].is_null(), "{js}");
}
