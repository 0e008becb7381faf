//! Where the links' outcomes come from when no model in the scenario draws them: ns-3 in the
//! bridge (`model = "ns3"`), or a loss trace replayed by the controller (`model = "trace"`).
//! Either way the theory's chain is fitted after the runs (docs/ns3.md).

use super::*;
use platoon_wire::Ns3Channel;

/// `model = "ns3"`: ns-3 802.11p in the bridge. Defaults are those of a Plexe/Veins beaconing
/// set-up (docs/ns3.md): 3GPP highway propagation with Nakagami fading, 20 dBm, 6 Mb/s,
/// 200-byte beacons, antennas at 1.5 m, no interferers.
pub(crate) fn validate_ns3(
    src: &Source,
    c: &RawChannels,
    seed: u64,
) -> Result<Ns3Channel, ScenarioError> {
    let propagation = match &c.propagation {
        None => "3gpp-v2v-highway".to_string(),
        Some(p) => {
            let v = p.get_ref();
            if !platoon_wire::NS3_PROPAGATION.contains(&v.as_str()) {
                return Err(src.error(
                    span(p),
                    "channels.propagation",
                    format!(
                        "unknown propagation model \"{v}\"; expected one of {}",
                        platoon_wire::NS3_PROPAGATION.join(", ")
                    ),
                ));
            }
            v.clone()
        }
    };
    let number = |f: &Option<Spanned<f64>>, name: &str, default: f64, lo: f64, hi: f64| match f {
        None => Ok(default),
        Some(x) => {
            let v = *x.get_ref();
            if v.is_finite() && v >= lo && v <= hi {
                Ok(v)
            } else {
                Err(src.error(
                    span(x),
                    format!("channels.{name}"),
                    format!("expected a number in [{lo}, {hi}], got {v}"),
                ))
            }
        }
    };
    let count = |f: &Option<Spanned<i64>>, name: &str, default: i64, lo: i64, hi: i64| match f {
        None => Ok(default),
        Some(x) => {
            let v = *x.get_ref();
            if (lo..=hi).contains(&v) {
                Ok(v)
            } else {
                Err(src.error(
                    span(x),
                    format!("channels.{name}"),
                    format!("expected a whole number in [{lo}, {hi}], got {v}"),
                ))
            }
        }
    };
    let data_rate_mbps = number(&c.data_rate_mbps, "data_rate_mbps", 6.0, 0.0, 1e3)?;
    if !platoon_wire::NS3_RATES.contains(&data_rate_mbps) {
        return Err(src.error(
            c.data_rate_mbps.as_ref().and_then(span),
            "channels.data_rate_mbps",
            format!("{data_rate_mbps} Mb/s is not an 802.11p rate; expected 3, 4.5, 6, 9, 12, 18, 24 or 27"),
        ));
    }
    Ok(Ns3Channel {
        propagation,
        fading: c.fading.as_ref().is_none_or(|f| *f.get_ref()),
        tx_power_dbm: number(&c.tx_power_dbm, "tx_power_dbm", 20.0, -60.0, 60.0)?,
        data_rate_mbps,
        beacon_bytes: count(&c.beacon_bytes, "beacon_bytes", 200, 1, 2304)? as u32,
        interferers: count(&c.interferers, "interferers", 0, 0, 1000)? as u32,
        antenna_height_m: number(&c.antenna_height_m, "antenna_height_m", 1.5, 0.0, 100.0)?,
        seed,
    })
}

/// Where the links' outcomes come from when no model draws them: ns-3 in the bridge, or a
/// loss trace replayed by the controller. Either way the theory's chain is fitted after the
/// runs (docs/ns3.md).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct External {
    pub ns3: Option<Ns3Channel>,
    pub replay: Option<std::sync::Arc<Replay>>,
    pub calibration: Option<Calibration>,
}

/// `channels.calibration = "calib/fit.toml"`: the chains of an earlier ensemble on the same
/// kind of channel (its `fit.toml`, or any file with a `[channels]` table of an independent,
/// Gilbert–Elliott or Markov model), which the theory predicts from for every run, instead of
/// a chain fitted on half of them. Checked against the platoon when the scenario is read
/// ([`crate::Scenario::calibrated`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub file: std::path::PathBuf,
    /// The file's text: its `[channels]` table.
    pub table: String,
    /// Where the scenario names it, for errors.
    pub(crate) span: Option<std::ops::Range<usize>>,
}

/// `channels.calibration`, read (relative to the scenario); its table is checked once the
/// scenario is built.
pub(crate) fn read_calibration(
    src: &Source,
    c: &RawChannels,
    dir: &std::path::Path,
) -> Result<Option<Calibration>, ScenarioError> {
    let Some(f) = &c.calibration else {
        return Ok(None);
    };
    let file = dir.join(f.get_ref());
    let table = std::fs::read_to_string(&file).map_err(|e| {
        src.error(
            span(f),
            "channels.calibration",
            format!("cannot read {}: {e}", file.display()),
        )
    })?;
    Ok(Some(Calibration {
        file,
        table,
        span: span(f),
    }))
}

/// `model = "trace"`: a loss trace (`platoon cosim`'s `traces.csv`, or the plain format of
/// `platoon fit`) replayed. Ensemble run `r` takes the trace's `r`-th piece, step `k` of the
/// run that piece's `k`-th beacon. A piece is a whole trace run (by run id, ascending), or
/// with `segments = true` (the default for a trace of one run, such as one long field
/// measurement) a segment of `steps + 1` consecutive beacons, cut from each trace run in turn.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    pub file: std::path::PathBuf,
    /// Ensemble run `r` replays `pieces[r]`.
    pub pieces: Vec<Piece>,
    links: usize,
    steps: usize,
    /// `[(piece · steps + step) · links + link - 1]`.
    received: Vec<u8>,
    rssi_dbm: Vec<f64>,
    distance_m: Vec<f64>,
}

/// What of the trace one ensemble run replays: trace run `run`, from its beacon `first`
/// (0 unless the trace is cut into segments).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Piece {
    pub run: u64,
    pub first: usize,
}

impl Replay {
    /// The number of ensemble runs the trace can give.
    pub fn runs(&self) -> usize {
        self.pieces.len()
    }

    /// Whether the runs replay segments of the trace's runs rather than whole runs.
    pub fn segmented(&self) -> bool {
        self.pieces.iter().any(|p| p.first > 0)
    }

    /// What `runs` ensemble runs replay, in a sentence: "runs 0..=9 replay runs 0..=9 of
    /// the trace F" or "... replay beacons 0..=400, 401..=801, ... of trace run 0 of F".
    pub fn describe(&self, runs: usize) -> String {
        let k = self.steps;
        let used = &self.pieces[..runs.min(self.pieces.len())];
        let what = if self.segmented() {
            let one =
                |p: &Piece| format!("{}..={} of trace run {}", p.first, p.first + k - 1, p.run);
            match used {
                [a] => format!("beacons {}", one(a)),
                [a, b] => format!("beacons {} and {}", one(a), one(b)),
                [a, .., z] => format!("beacons {}, then the next {}, …, to {}", one(a), k, one(z)),
                [] => "nothing".into(),
            }
        } else {
            let ids: Vec<u64> = used.iter().map(|p| p.run).collect();
            match ids.as_slice() {
                [a] => format!("trace run {a}"),
                [a, .., z] if (z - a) as usize + 1 == ids.len() => format!("trace runs {a}..={z}"),
                _ => format!("trace runs {ids:?}"),
            }
        };
        format!(
            "runs 0..={} replay {what} of {}, one for each run, in order",
            runs.saturating_sub(1),
            self.file.display()
        )
    }

    /// Whether ensemble run `run`'s follower `link` (1-based) received its beacon of `step`.
    /// Panics beyond the trace, which validation rules out for the scenario's steps.
    pub fn received(&self, run: usize, step: usize, link: usize) -> bool {
        self.received[(run * self.steps + step) * self.links + link - 1] != 0
    }

    /// The outcomes of ensemble run `run` at `step`, as the bridge's channel would report them
    /// (index 0, the leader, received with NaN values); `None` beyond the trace.
    pub fn outcomes(&self, run: u64, step: usize) -> Option<platoon_wire::LinkOutcomes> {
        let r = run as usize;
        if r >= self.pieces.len() || step >= self.steps {
            return None;
        }
        let at = (r * self.steps + step) * self.links;
        let mut received = vec![1u8];
        let mut rssi_dbm = vec![f64::NAN];
        let mut distance_m = vec![f64::NAN];
        received.extend_from_slice(&self.received[at..at + self.links]);
        rssi_dbm.extend_from_slice(&self.rssi_dbm[at..at + self.links]);
        distance_m.extend_from_slice(&self.distance_m[at..at + self.links]);
        Some(platoon_wire::LinkOutcomes {
            received,
            rssi_dbm,
            distance_m,
        })
    }
}

/// The trace of `model = "trace"`, read and checked against the platoon: links `1..=N` in
/// every run, each from step 0 (where the trace has steps) over at least the scenario's
/// `steps + 1` beacons, or with `segments`, cut into pieces of that many. Errors name
/// `channels.file` (or `channels.segments`), and the trace's own line where there is one.
pub(crate) fn validate_replay(
    src: &Source,
    c: &RawChannels,
    model_span: Option<std::ops::Range<usize>>,
    dir: &std::path::Path,
    n: usize,
    steps: usize,
) -> Result<Replay, ScenarioError> {
    let Some(f) = &c.file else {
        return Err(src.error(
            model_span,
            "channels.file",
            "model = \"trace\" needs `file`, the loss trace to replay (run, step, link, received)",
        ));
    };
    let fsp = span(f);
    let path = dir.join(f.get_ref());
    let err = |m: String| src.error(fsp.clone(), "channels.file", m);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| err(format!("cannot read {}: {e}", path.display())))?;
    let trace = platoon_fit::trace::parse(&text, &path.display().to_string())
        .map_err(|e| err(e.to_string()))?;
    if let Some(&l) = trace.links().iter().find(|l| **l > n) {
        return Err(err(format!(
            "the trace has link {l}, which this platoon of {n} followers does not (links 1..={n})"
        )));
    }
    let mut runs: Vec<u64> = trace.sequences.keys().map(|(r, _)| *r).collect();
    runs.dedup();
    let segments = match &c.segments {
        Some(s) => *s.get_ref(),
        None => runs.len() == 1,
    };
    let k = steps + 1;
    let mut pieces = Vec::new();
    let mut per: Vec<(&Vec<bool>, &Vec<(f64, f64)>)> = Vec::with_capacity(n);
    let mut sources = Vec::with_capacity(runs.len());
    for &run in &runs {
        per.clear();
        for link in 1..=n {
            let (Some(seq), Some(m)) = (
                trace.sequences.get(&(run, link)),
                trace.measured.get(&(run, link)),
            ) else {
                return Err(err(format!("run {run} of the trace has no beacons of link {link}: each run replayed needs every link 1..={n}")));
            };
            if let Some(&first) = trace.first_step.get(&(run, link)) {
                if first != 0 && !segments {
                    return Err(err(format!("run {run}, link {link} of the trace starts at step {first}: a replayed run starts at step 0 (or set channels.segments = true to cut the trace into segments of {k} beacons)")));
                }
            }
            if seq.len() < k && !segments {
                return Err(err(format!("run {run}, link {link} of the trace has {} beacons; the scenario's {steps} steps need {k} (steps 0..={steps})", seq.len())));
            }
            per.push((seq, m));
        }
        // With segments, the links of a run cut together: as many as the shortest link holds.
        let len = per.iter().map(|(seq, _)| seq.len()).min().unwrap_or(0);
        let count = if segments { len / k } else { 1 };
        pieces.extend((0..count).map(|j| Piece { run, first: j * k }));
        sources.push(per.clone());
    }
    if pieces.is_empty() {
        let sp = c.segments.as_ref().and_then(span).or(fsp.clone());
        return Err(src.error(
            sp,
            if c.segments.is_some() {
                "channels.segments"
            } else {
                "channels.file"
            },
            format!(
                "no run of the trace holds a segment of {k} beacons (the scenario's {steps} steps)"
            ),
        ));
    }
    let total = pieces.len() * k * n;
    let (mut received, mut rssi_dbm, mut distance_m) = (
        Vec::with_capacity(total),
        Vec::with_capacity(total),
        Vec::with_capacity(total),
    );
    for p in &pieces {
        let per = &sources[runs
            .binary_search(&p.run)
            .expect("a piece's run is the trace's")];
        for step in p.first..p.first + k {
            for (seq, m) in per {
                received.push(u8::from(seq[step]));
                rssi_dbm.push(m[step].0);
                distance_m.push(m[step].1);
            }
        }
    }
    Ok(Replay {
        file: path,
        pieces,
        links: n,
        steps: k,
        received,
        rssi_dbm,
        distance_m,
    })
}
