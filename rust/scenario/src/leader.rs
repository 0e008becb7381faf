//! `[leader]`: the leader's trajectory `y_0(k)`, from a speed profile or driven by SUMO.

use super::*;

/// The leader's trajectory.
#[derive(Debug, Clone, PartialEq)]
pub enum Leader {
    /// `y_0(k) = speed * Ts * k`.
    Constant { speed: f64 },
    /// Piecewise constant acceleration from `initial_speed`:
    /// `y_0(k+1) = y_0(k) + v(k) Ts`, `v(k+1) = max(0, v(k) + a(k Ts) Ts)`, with `a(t)` the
    /// acceleration of the first segment with `t < until`, and 0 after the last one.
    Profile {
        initial_speed: f64,
        segments: Vec<Segment>,
    },
    /// Driven by SUMO's own car-following in the co-simulation (`driven_by = "sumo"`): the
    /// prediction then uses the recorded trajectory. `nominal_speed` (the optional `speed`)
    /// stands in for it where no run exists (`analyze`, `predict`).
    Sumo { nominal_speed: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub until: f64,
    pub accel: f64,
}

impl Leader {
    fn accel(&self, t: f64) -> f64 {
        match self {
            Leader::Constant { .. } | Leader::Sumo { .. } => 0.0,
            Leader::Profile { segments, .. } => segments
                .iter()
                .find(|s| t < s.until)
                .map_or(0.0, |s| s.accel),
        }
    }

    /// The leader's speed at `k = 0` [m/s]: a cruise start's speed ([`crate::Start`]).
    pub fn initial_speed(&self) -> f64 {
        match self {
            Leader::Constant { speed } => *speed,
            Leader::Sumo { nominal_speed } => *nominal_speed,
            Leader::Profile { initial_speed, .. } => *initial_speed,
        }
    }

    /// `y_0(k)` for `k = 0..=steps` [m].
    pub fn trajectory(&self, ts: f64, steps: usize) -> Vec<f64> {
        self.positions(ts, steps).collect()
    }

    /// [`Self::trajectory`] one step at a time, without holding it: for horizons too long to
    /// keep (`predict` over 10⁷ steps).
    pub fn positions(&self, ts: f64, steps: usize) -> impl Iterator<Item = f64> + '_ {
        let (mut pos, mut v) = (0.0, self.initial_speed());
        (0..=steps).map(move |k| {
            let y = pos;
            pos += v * ts;
            v = (v + self.accel(k as f64 * ts) * ts).max(0.0);
            y
        })
    }

    /// `(y_0(k), v_0(k), a_0(k))` for `k = 0..=steps` as SUMO reports a vehicle after step
    /// `k − 1 → k` (and as a CC vehicle's beacon, Plexe's `[y, v, u]`, carries them): the
    /// position, the speed that brought it there (`y_0(k) = y_0(k−1) + v_0(k) Ts`, Euler), and
    /// the acceleration that gave that speed, `(v_0(k) − v_0(k−1)) / Ts`. At `k = 0` the
    /// leader has cruised: its initial speed, no acceleration. The positions are
    /// [`Self::positions`]'s.
    pub fn signals(&self, ts: f64, steps: usize) -> Vec<[f64; 3]> {
        let (mut pos, mut v) = (0.0, self.initial_speed());
        // What the leader reports at step k: the speed over the step before, and its change.
        let (mut v_then, mut a_then) = (v, 0.0);
        (0..=steps)
            .map(|k| {
                let out = [pos, v_then, a_then];
                a_then = (v - v_then) / ts;
                v_then = v;
                pos += v * ts;
                v = (v + self.accel(k as f64 * ts) * ts).max(0.0);
                out
            })
            .collect()
    }

    /// The slope `m_0` [m/step] of the ramp the leader converges to (Assumption 3.3).
    pub fn final_slope(&self, ts: f64) -> f64 {
        let end = match self {
            Leader::Constant { .. } | Leader::Sumo { .. } => 0.0,
            Leader::Profile { segments, .. } => segments.last().map_or(0.0, |s| s.until),
        };
        let k_end = (end / ts).ceil() + 1.0;
        let mut v = self.initial_speed();
        if k_end <= 1e7 {
            // Step by step, as the trajectory does.
            for k in 0..=k_end as usize {
                v = (v + self.accel(k as f64 * ts) * ts).max(0.0);
            }
        } else if let Leader::Profile { segments, .. } = self {
            // A profile far longer than any horizon: segment by segment, so that it takes
            // no time (the speed is linear in a segment, and once clamped at 0 by a braking
            // segment it stays there until the segment ends).
            let mut from = 0.0f64;
            for seg in segments {
                let steps = ((seg.until / ts).ceil() - (from / ts).ceil()).max(0.0);
                v = (v + seg.accel * ts * steps).max(0.0);
                from = seg.until;
            }
        }
        v * ts
    }
}

pub(crate) fn validate_leader(
    src: &Source,
    raw: &Spanned<RawLeader>,
) -> Result<Leader, ScenarioError> {
    let l = raw.get_ref();
    match l.driven_by.as_ref().map(|d| (d.get_ref().as_str(), d)) {
        None | Some(("commanded", _)) => {}
        Some(("sumo", d)) => {
            if let Some(s) = &l.segments {
                return Err(src.error(
                    span(s),
                    "leader.segments",
                    "a leader driven by SUMO has no commanded profile",
                ));
            }
            let nominal_speed = match &l.speed {
                None => 0.0,
                Some(s) => finite(src, s, "leader.speed")?.max(0.0),
            };
            let _ = d;
            return Ok(Leader::Sumo { nominal_speed });
        }
        Some((other, d)) => {
            return Err(src.error(
                span(d),
                "leader.driven_by",
                format!("unknown value \"{other}\"; expected \"commanded\" or \"sumo\""),
            ));
        }
    }
    match (&l.speed, &l.segments) {
        (Some(s), None) => {
            if let Some(i) = &l.initial_speed {
                return Err(src.error(
                    span(i),
                    "leader.initial_speed",
                    "goes with `segments`, not with `speed`",
                ));
            }
            let speed = finite(src, s, "leader.speed")?;
            if speed < 0.0 {
                return Err(src.error(
                    span(s),
                    "leader.speed",
                    format!("expected a speed >= 0 m/s, got {speed}"),
                ));
            }
            Ok(Leader::Constant { speed })
        }
        (None, Some(segs)) => {
            let initial_speed = match &l.initial_speed {
                Some(i) => finite(src, i, "leader.initial_speed")?,
                None => 0.0,
            };
            if initial_speed < 0.0 {
                return Err(src.error(
                    span(l.initial_speed.as_ref().unwrap()),
                    "leader.initial_speed",
                    format!("expected a speed >= 0 m/s, got {initial_speed}"),
                ));
            }
            let mut segments = Vec::new();
            let mut last = 0.0;
            for (k, s) in segs.get_ref().iter().enumerate() {
                let until = finite(
                    src,
                    &s.get_ref().until,
                    &format!("leader.segments[{k}].until"),
                )?;
                let accel = finite(
                    src,
                    &s.get_ref().accel,
                    &format!("leader.segments[{k}].accel"),
                )?;
                if until <= last {
                    return Err(src.error(span(&s.get_ref().until), format!("leader.segments[{k}].until"), format!("expected a time after {last} s (segments in increasing order), got {until}")));
                }
                last = until;
                segments.push(Segment { until, accel });
            }
            Ok(Leader::Profile {
                initial_speed,
                segments,
            })
        }
        (Some(_), Some(s)) => Err(src.error(
            span(s),
            "leader.segments",
            "give either `speed` or `segments`, not both",
        )),
        (None, None) => Err(src.error(
            span(raw),
            "leader",
            "expected `speed = ...` or `segments = [...]`",
        )),
    }
}
