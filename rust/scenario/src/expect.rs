//! The optional `[expect]` table: what `platoon check` compares a scenario's results with.

use crate::error::{ScenarioError, Source};
use crate::raw::RawExpect;
use toml::Spanned;

/// What a scenario is expected to give.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Expect {
    /// The analysis verdict: `"mss"` or `"not-mss"`.
    pub verdict: Option<String>,
    /// The calibrated test's decision, when simulated or co-simulated: `"confirmed"`,
    /// `"rejected"` or `"inconclusive"`.
    pub conclusion: Option<String>,
    /// String stability: with perfect links and, under Bernoulli links, for the mean under
    /// the losses (`analyze`'s `string_stability`: both `true` for `true`, one `false` for
    /// `false`).
    pub string_stable: Option<bool>,
}

impl Expect {
    /// No expectation at all (no `[expect]` table).
    pub fn is_empty(&self) -> bool {
        self.verdict.is_none() && self.conclusion.is_none() && self.string_stable.is_none()
    }
}

/// The values an expected analysis verdict may take.
pub const VERDICTS: [&str; 2] = ["mss", "not-mss"];
/// The values an expected conclusion may take.
pub const CONCLUSIONS: [&str; 3] = ["confirmed", "rejected", "inconclusive"];

pub(crate) fn validate_expect(
    src: &Source,
    raw: Option<&Spanned<RawExpect>>,
) -> Result<Expect, ScenarioError> {
    let Some(raw) = raw else {
        return Ok(Expect::default());
    };
    let one_of = |v: &Option<Spanned<String>>, field: &str, allowed: &[&str]| match v {
        None => Ok(None),
        Some(s) if allowed.contains(&s.get_ref().as_str()) => Ok(Some(s.get_ref().clone())),
        Some(s) => Err(src.error(
            Some(s.span()),
            field,
            format!(
                "expected one of {}, got \"{}\"",
                allowed
                    .iter()
                    .map(|a| format!("\"{a}\""))
                    .collect::<Vec<_>>()
                    .join(", "),
                s.get_ref()
            ),
        )),
    };
    let r = raw.get_ref();
    let e = Expect {
        verdict: one_of(&r.verdict, "expect.verdict", &VERDICTS)?,
        conclusion: one_of(&r.conclusion, "expect.conclusion", &CONCLUSIONS)?,
        string_stable: r.string_stable.as_ref().map(|b| *b.get_ref()),
    };
    if e.is_empty() {
        return Err(src.error(
            Some(raw.span()),
            "expect",
            "expected at least one of `verdict`, `conclusion` and `string_stable`",
        ));
    }
    Ok(e)
}
