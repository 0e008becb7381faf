//! Fuzzing the scenario parser, with a fixed budget (3,000 seeded cases a run): mutated
//! versions of valid scenario files must give a scenario or an error, never a panic; the ones
//! that parse must analyse without a panic too. Mutations: a number replaced by an extreme or
//! odd value, a line deleted or duplicated, a random string spliced in, the text cut short.

use platoon_scenario::Scenario;
use std::path::Path;

const BASE: &str = r#"name = "fuzz"
step_length = 1.0
steps = 20

[leader]
initial_speed = 0.0
segments = [ { until = 5.0, accel = 2.0 }, { until = 10.0, accel = 0.0 } ]

[[vehicles]]
count = 2
plant = { zeros = [], poles = [1.0], gain = 1.0 }
controller = { zeros = [0.0, 0.88], poles = [1.0, -0.79, 0.8], gain = 0.27 }
headway = 4.0
strategy = "hold-error-and-control"
p = 0.9

[[vehicles]]
plant = { num = [1.0], den = [1.0, -1.0] }
controller = { zeros = [[0.5, 0.2]], poles = [1.0, [0.1, 0.3]], gain = 0.2 }
headway = 2.0
strategy = "hold-measurement"
p = 0.8
gain_schedule_window = 2

[channels]
model = "common-shock"
shock = 0.95
seed = 3
"#;

const ODD: &[&str] = &[
    "0",
    "-0.0",
    "1",
    "-1",
    "1e308",
    "-1e308",
    "1e-320",
    "nan",
    "inf",
    "-inf",
    "0.9999999999",
    "1.0000000001",
    "4294967297",
    "-9223372036854775808",
    "\"x\"",
    "[]",
    "{}",
    "[1.0, 2.0]",
    "true",
    "1000000",
];

fn mutate(text: &str, kind: u8, at: usize, pick: usize, junk: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    if lines.is_empty() {
        return text.to_string();
    }
    let i = at % lines.len();
    match kind % 5 {
        // A number token replaced by an odd value.
        0 | 1 => {
            let mut spans = Vec::new();
            let b = text.as_bytes();
            let mut j = 0;
            while j < b.len() {
                if b[j].is_ascii_digit() {
                    let s = j;
                    while j < b.len()
                        && (b[j].is_ascii_digit() || b[j] == b'.' || b[j] == b'e' || b[j] == b'-')
                    {
                        j += 1;
                    }
                    spans.push((s, j));
                } else {
                    j += 1;
                }
            }
            let Some(&(s, e)) = spans.get(at % spans.len().max(1)) else {
                return text.to_string();
            };
            format!("{}{}{}", &text[..s], ODD[pick % ODD.len()], &text[e..])
        }
        2 => lines
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != i)
            .map(|(_, l)| *l)
            .collect::<Vec<_>>()
            .join("\n"),
        3 => {
            let mut v = lines.clone();
            v.insert(i, lines[i]);
            v.join("\n")
        }
        _ => {
            let cut = text
                .char_indices()
                .nth(at % text.chars().count())
                .map_or(0, |(c, _)| c);
            if pick.is_multiple_of(2) {
                text[..cut].to_string()
            } else {
                format!("{}{}{}", &text[..cut], junk, &text[cut..])
            }
        }
    }
}

/// SplitMix64, so that the budget and the cases are the same on every run.
struct Mix(u64);

impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

#[test]
fn mutated_scenarios_never_panic() {
    let mut rng = Mix(2026);
    let (mut parsed, mut rejected) = (0, 0);
    for _ in 0..3000 {
        let mut text = BASE.to_string();
        for _ in 0..1 + rng.next() % 3 {
            let junk: String = (0..rng.next() % 12)
                .map(|_| (b' ' + (rng.next() % 95) as u8) as char)
                .collect();
            let (kind, at, pick) = (
                rng.next() as u8,
                rng.next() as usize % 10_000,
                rng.next() as usize % 100,
            );
            text = mutate(&text, kind, at, pick, &junk);
            if text.is_empty() {
                text.push('x');
            }
        }
        match Scenario::parse(&text, Path::new("fuzz.toml")) {
            Ok(s) => {
                parsed += 1;
                if s.vehicles.len() <= 64 && s.steps <= 10_000 {
                    let an = platoon_mss::analyze(&s.platoon());
                    let _ = an.mss;
                }
            }
            Err(e) => {
                rejected += 1;
                // An error always says where and what.
                assert!(!e.message.is_empty() && !e.file.is_empty(), "{e:?}");
            }
        }
    }
    // Not vacuous: many mutants still parse, and many do not.
    assert!(
        parsed > 300 && rejected > 300,
        "{parsed} parsed, {rejected} rejected"
    );
}

/// Found by the fuzz above: a leader profile whose last segment ends at t = 1e300 s parsed
/// for ever (the final speed was computed step by step). It now takes no time.
#[test]
fn a_very_long_leader_profile_parses_at_once() {
    let text = BASE.replace(
        "{ until = 10.0, accel = 0.0 }",
        "{ until = 1e300, accel = 0.0 }",
    );
    let s = Scenario::parse(&text, Path::new("fuzz.toml")).unwrap();
    assert_eq!(s.leader.final_slope(1.0), 10.0);
}
