//! Plexe's presets co-simulated on SUMO's own CC model (`sumo.actuator = "plexe"`,
//! docs/plexe.md): SUMO's `MSCFModel_CC` drives every follower with its preset's controller,
//! and this side of the lockstep decides, from the scenario's channel, which beacons arrive.
//! Each step the controller draws every link's outcome (the same counter-based draws as
//! `platoon simulate`'s run of the same number: a pure function of seed, run, step and link),
//! commands the leader's speed, and sends each follower a bit mask of its links that arrived;
//! the bridge relays those beacons to SUMO (`ccpsa`, `cclsa`) and leaves the others held, as
//! Plexe does. The tracking errors are computed from SUMO's positions and speeds.
//!
//! With `[channels] model = "ns3"` the bridge's ns-3 decides instead: each state carries,
//! per follower, the mask of its links whose beacons ns-3 decoded in that step's round
//! (`received`, in the same bit order), and the command sends it back as the mask to relay.

use crate::{CosimError, Cosimulated, Departures, Row, RunResult, RunStepper, Timing};
use nalgebra::DVector;
use platoon_channel::ChannelSampler;
use platoon_mss::lookahead::LookAheadVehicle;
use platoon_scenario::{LookAheadScenario, Preset, Start};
use platoon_wire::{Command, Member, PlexeFollower, SceneMessage, State};
use std::path::Path;

/// A follower's spacing policy on SUMO's gap: `ζ = gap − standstill − h v` (the presets'
/// spacing errors, `platoon_mss::lookahead::plexe`), with SUMO's radar gap
/// `x_{i−1} − L_{i−1} − x_i − minGap`; CONSENSUS, which has no radar, measures the gap between
/// the bumpers, without the minimum gap (`radar`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spacing {
    pub standstill: f64,
    pub headway: f64,
    pub radar: bool,
}

/// The spacing policy of a preset on SUMO's CC model: CACC's constant 5 m (`caccSpacing`),
/// PLOEG's `2 m + h v`, FLATBED's `d` at equal speeds.
pub fn spacing(p: &Preset) -> Spacing {
    match p {
        Preset::Cacc(_) => Spacing {
            standstill: 5.0,
            headway: 0.0,
            radar: true,
        },
        Preset::Ploeg(x) => Spacing {
            standstill: 2.0,
            headway: x.h,
            radar: true,
        },
        Preset::Flatbed(f) => Spacing {
            standstill: f.d,
            headway: 0.0,
            radar: true,
        },
        Preset::Acc(a) => Spacing {
            standstill: 2.0,
            headway: a.h,
            radar: true,
        },
        Preset::Consensus(c) => Spacing {
            standstill: 15.0,
            headway: c.h,
            radar: false,
        },
        Preset::Custom(_) => unreachable!("the scenario refuses [sumo] for custom loops"),
        // The linear controller's spacing: the radar's gap at `d + h v`.
        Preset::Linear(l) => Spacing {
            standstill: l.d,
            headway: l.h,
            radar: true,
        },
    }
}

/// SUMO's active-controller code and the CC model's parameter keys of a preset
/// (docs/research/plexe-cc.md, the keys' table).
pub fn cc_controller(p: &Preset) -> (u8, Vec<(String, f64)>) {
    let keyed = |code: u8, kv: &[(&str, f64)]| {
        (code, kv.iter().map(|(k, v)| (k.to_string(), *v)).collect())
    };
    match p {
        Preset::Acc(a) => keyed(1, &[("ccaht", a.h)]),
        Preset::Cacc(c) => keyed(2, &[("ccc1", c.c1), ("ccxi", c.xi), ("ccon", c.omega_n)]),
        Preset::Ploeg(x) => keyed(4, &[("ccph", x.h), ("ccpkp", x.kp), ("ccpkd", x.kd)]),
        Preset::Consensus(_) => keyed(5, &[]),
        // Any active controller: the fixed acceleration (`ccfa`) the controller process
        // commands replaces its law.
        Preset::Linear(_) => keyed(1, &[]),
        Preset::Custom(_) => unreachable!("the scenario refuses [sumo] for custom loops"),
        Preset::Flatbed(f) => keyed(
            6,
            &[
                ("ccfka", f.ka),
                ("ccfkv", f.kv),
                ("ccfkp", f.kp),
                ("ccfh", f.h),
                ("ccfd", f.d),
            ],
        ),
    }
}

/// The leader's length: the platoon's cars are alike (Plexe's examples), so the first
/// follower's.
fn leader_length(s: &LookAheadScenario) -> f64 {
    s.followers
        .first()
        .map_or(platoon_scenario::DEFAULT_LENGTH, |f| f.length)
}

impl Cosimulated for LookAheadScenario {
    fn steps(&self) -> usize {
        self.steps
    }
    fn step_length(&self) -> f64 {
        self.step_length
    }
    fn followers(&self) -> usize {
        self.followers.len()
    }
    fn source(&self) -> &str {
        &self.source
    }
    fn seed(&self) -> u64 {
        self.seed
    }
    fn path(&self) -> &Path {
        &self.path
    }

    /// The scene: the leader commanded by its profile, every follower a CC vehicle with its
    /// preset, placed at its spacing policy's gap (at the leader's initial speed when formed
    /// in motion).
    fn scene_message(&self, run: u64, world: bool) -> Result<SceneMessage, CosimError> {
        let sumo = self.sumo.as_ref().ok_or_else(|| {
            CosimError::Setup(format!(
                "{}: no [sumo] table: nothing to co-simulate",
                self.path.display()
            ))
        })?;
        let v0 = match self.start {
            Start::Rest => 0.0,
            Start::Cruise => self.leader.initial_speed(),
        };
        let mut members = vec![Member {
            id: "leader".into(),
            length: leader_length(self),
            min_gap: 0.0,
            start_gap: None,
        }];
        let mut plexe = Vec::with_capacity(self.followers.len());
        // Each follower's spacing error at the start: zero for Plexe's presets; the mean steady
        // state's where a held position lags (the `linear` preset under hold, formed in motion).
        let platoon = self.platoon();
        let x0 = self
            .initial_states(&platoon)
            .map_err(|e| CosimError::Setup(format!("{}: {e}", self.path.display())))?;
        let signals = self.leader_signals();
        let mut sent = signals
            .first()
            .cloned()
            .unwrap_or_else(|| nalgebra::DVector::zeros(3));
        for (f, (v, x)) in self.followers.iter().zip(platoon.vehicles.iter().zip(&x0)) {
            let zeta0 = (&v.c_zeta * x)[0] + (&v.d_zeta * &sent)[0];
            sent = &v.s * x;
            let sp = spacing(&f.preset);
            let radar_gap = if sp.radar { f.min_gap } else { 0.0 };
            members.push(Member {
                id: format!("f{}", f.index),
                length: f.length,
                min_gap: f.min_gap,
                start_gap: Some(radar_gap + sp.standstill + sp.headway * v0 + zeta0),
            });
            let (controller, parameters) = cc_controller(&f.preset);
            plexe.push(PlexeFollower {
                controller,
                parameters,
                engine_lag: f.engine_lag,
                // Every follower's senders, for ns-3 to report on; the linear controller's
                // beacons are the controller process's to apply (`commanded`: none relayed).
                links: f.links.iter().map(|l| l.sender).collect(),
                vtype: match &f.preset {
                    Preset::Acc(a) => vec![("lambda".to_string(), a.lambda)],
                    _ => vec![],
                },
                commanded: !f.preset.is_plexe(),
            });
        }
        let mut scene = crate::sumo_scene(sumo, self.step_length, self.seed, run, members, world);
        scene.depart_speed = v0;
        scene.plexe = Some(plexe);
        // ns-3 in the bridge decides every link's beacon (its runs' streams from the seed).
        scene.channel = self.ns3.clone().map(|c| platoon_wire::Ns3Channel {
            seed: self.seed,
            ..c
        });
        Ok(SceneMessage {
            steps: self.steps,
            run,
            scene,
            batch: Vec::new(),
        })
    }

    fn stepper(&self, run: u64) -> Result<Box<dyn RunStepper>, CosimError> {
        Ok(Box::new(PlexeStepper::new(self, run)?))
    }
}

/// One run of presets on SUMO's CC model, stepped one state at a time: the links' draws, the
/// leader's command, the tracking errors from SUMO's state.
pub struct PlexeStepper {
    run: u64,
    steps: usize,
    ts: f64,
    /// The leader's positions `y_0(k)`, `k = 0..=steps`, in the model's frame.
    y0: Vec<f64>,
    spacing: Vec<Spacing>,
    /// `L_{i−1} + minGap_i`, follower by follower.
    offset: Vec<f64>,
    /// Each follower's links, among the platoon's.
    links: Vec<std::ops::Range<usize>>,
    sampler: ChannelSampler,
    /// The links' outcomes come from the bridge's ns-3 (each state's `link.received`: a mask
    /// per follower, bit `b` its `b-th` link), not from the sampler.
    bridge_channel: bool,
    theta: Vec<f64>,
    /// Every follower's position in the model's frame at `k = 0`.
    base: Vec<f64>,
    start: Vec<f64>,
    k: usize,
    zeta: Vec<Vec<f64>>,
    rows: Vec<Row>,
    departures: Departures,
    leader: Vec<f64>,
    states: Vec<State>,
    commands: Vec<Command>,
    /// The `linear` followers' loops, which this process runs ([`Commanded`]).
    commanded: Option<Commanded>,
}

/// The followers whose controller runs here (the `linear` preset): each one's loop and state,
/// stepped with [`LookAheadVehicle::step`] from SUMO's positions and speeds, its acceleration
/// the change of its speed over the step (SUMO's Euler step: `v(k) = v(k−1) + dt a(k)`), and
/// its own last command. The command `u(k)` is the next state's fourth entry; SUMO's CC model
/// applies it through the engine lag (`ccfa`).
struct Commanded {
    loops: Vec<LookAheadVehicle>,
    x: Vec<DVector<f64>>,
    /// The leader's command at the start, and every member's speed at the last state.
    u0: f64,
    speed: Vec<f64>,
}

impl Commanded {
    /// The commands of step `k` (NaN for the leader), from state `k`'s model-frame positions
    /// `y` and speeds `v`, and the links' outcomes.
    fn commands(
        &mut self,
        k: usize,
        ts: f64,
        y: &[f64],
        v: &[f64],
        links: &[std::ops::Range<usize>],
        theta: &[f64],
    ) -> Vec<f64> {
        let n = self.loops.len();
        let rate = |j: usize, first: f64| {
            if k == 0 {
                first
            } else {
                (v[j] - self.speed[j]) / ts
            }
        };
        // Every member's signals `[y, v, u]`: a follower's `u` is its last command.
        let mut signals = vec![DVector::from_vec(vec![y[0], v[0], rate(0, self.u0)])];
        for i in 0..n {
            signals.push(DVector::from_vec(vec![y[i + 1], v[i + 1], self.x[i][3]]));
        }
        let mut accel = vec![f64::NAN; n + 1];
        for i in 0..n {
            let mut x = self.x[i].clone();
            x[0] = y[i + 1];
            x[1] = v[i + 1];
            x[2] = rate(i + 1, x[2]);
            let next =
                self.loops[i].step(i + 1, &x, &signals, |b| theta[links[i].start + b] != 0.0);
            accel[i + 1] = next[3];
            self.x[i] = next;
        }
        self.speed.copy_from_slice(v);
        accel
    }
}

impl PlexeStepper {
    pub fn new(s: &LookAheadScenario, run: u64) -> Result<Self, CosimError> {
        let platoon = s.platoon();
        let x0 = s
            .initial_states(&platoon)
            .map_err(|e| CosimError::Setup(format!("{}: {e}", s.path.display())))?;
        let n = s.followers.len();
        let mut offset = Vec::with_capacity(n);
        let mut prev_length = leader_length(s);
        for f in &s.followers {
            let radar_gap = if spacing(&f.preset).radar {
                f.min_gap
            } else {
                0.0
            };
            offset.push(prev_length + radar_gap);
            prev_length = f.length;
        }
        let signals = s.leader_signals();
        let mut base = vec![signals.first().map_or(0.0, |x| x[0])];
        base.extend(x0.iter().map(|x| x[0]));
        let commanded = s
            .followers
            .iter()
            .any(|f| !f.preset.is_plexe())
            .then(|| Commanded {
                loops: platoon.vehicles.clone(),
                x: x0.clone(),
                u0: signals.first().map_or(0.0, |x| x[2]),
                speed: vec![0.0; n + 1],
            });
        Ok(Self {
            run,
            steps: s.steps,
            ts: s.step_length,
            y0: signals.iter().map(|x| x[0]).collect(),
            spacing: s.followers.iter().map(|f| spacing(&f.preset)).collect(),
            offset,
            links: (0..n).map(|i| platoon.links_of(i)).collect(),
            sampler: ChannelSampler::new(&s.channel_model(), s.seed, run, 1),
            bridge_channel: s.ns3.is_some(),
            theta: vec![0.0; platoon.p.len()],
            base,
            start: vec![0.0; n + 1],
            k: 0,
            zeta: Vec::with_capacity(s.steps + 1),
            rows: Vec::new(),
            departures: Departures::default(),
            leader: Vec::with_capacity(s.steps + 1),
            states: Vec::with_capacity(s.steps + 1),
            commands: Vec::with_capacity(s.steps),
            commanded,
        })
    }
}

impl RunStepper for PlexeStepper {
    fn step(&mut self, state: State) -> Result<Option<Command>, String> {
        let (k, n) = (self.k, self.spacing.len());
        if state.seq != k as u64 {
            return Err(format!("state for step {} arrived at step {k}: lockstep broken (lost, repeated or reordered message)", state.seq));
        }
        if state.position.len() != n + 1 || state.speed.len() != n + 1 {
            return Err(format!(
                "state for {} vehicles, the platoon has {}",
                state.position.len(),
                n + 1
            ));
        }
        self.departures.add(k, &state.flags);
        if k == 0 {
            self.start.copy_from_slice(&state.position);
        }
        match &state.link {
            // ns-3's outcomes: follower i's mask, bit b its b-th link (`received`).
            Some(l) if self.bridge_channel => {
                if l.received.len() != n + 1 {
                    return Err(format!(
                        "link outcomes for {} vehicles, the platoon has {}",
                        l.received.len(),
                        n + 1
                    ));
                }
                for i in 0..n {
                    for (b, at) in self.links[i].clone().enumerate() {
                        self.theta[at] = f64::from((l.received[i + 1] >> b) & 1);
                    }
                }
            }
            None if self.bridge_channel => {
                return Err(format!("state for step {k} carries no link outcomes, but channels.model = \"ns3\" has the bridge's ns-3 decide them"));
            }
            _ => self.sampler.draw(k as u64, None, &mut self.theta),
        }
        let (x, v) = (&state.position, &state.speed);
        self.leader.push(x[0] - self.start[0] + self.base[0]);
        let mut z_k = Vec::with_capacity(n);
        let mut theta = vec![1u8];
        for i in 0..n {
            let sp = self.spacing[i];
            let zk = (x[i] - x[i + 1]) - self.offset[i] - sp.standstill - sp.headway * v[i + 1];
            z_k.push(zk);
            let mut mask = 0u8;
            for (b, l) in self.links[i].clone().enumerate() {
                mask |= u8::from(self.theta[l] != 0.0) << b;
            }
            theta.push(mask);
            // The predecessor's beacon's outcome (1 where there is no link).
            let pred = self.links[i].clone().next().map_or(1.0, |l| self.theta[l]);
            self.rows.push(Row {
                run: self.run,
                step: k,
                vehicle: i + 1,
                position: x[i + 1] - self.start[i + 1] + self.base[i + 1],
                zeta: zk,
                theta: pred,
                command: f64::NAN,
            });
        }
        self.zeta.push(z_k);
        // The commands of the followers whose controller runs here, from this state.
        let accel = match &mut self.commanded {
            Some(c) if k < self.steps => {
                let y: Vec<f64> = (0..=n)
                    .map(|j| x[j] - self.start[j] + self.base[j])
                    .collect();
                c.commands(k, self.ts, &y, v, &self.links, &self.theta)
            }
            _ => Vec::new(),
        };
        self.states.push(state);
        self.k += 1;
        if k == self.steps {
            return Ok(None);
        }
        let mut speed = vec![f64::NAN; n + 1];
        speed[0] = (self.y0[k + 1] - self.y0[k]) / self.ts;
        let command = Command {
            seq: k as u64,
            run: self.run as u32,
            speed,
            accel,
            theta,
        };
        self.commands.push(command.clone());
        Ok(Some(command))
    }

    fn last(&self) -> Option<(&State, &[f64], Option<&Command>)> {
        let st = self.states.last()?;
        let zeta = self.zeta.last().map_or(&[][..], |z| z.as_slice());
        Some((st, zeta, self.commands.get(st.seq as usize)))
    }

    fn finish(
        self: Box<Self>,
        timing: Option<Timing>,
        geometry: Option<platoon_wire::Geometry>,
    ) -> RunResult {
        RunResult {
            timing,
            geometry,
            run: self.run,
            zeta: self.zeta,
            rows: self.rows,
            departures: self.departures,
            states: self.states,
            commands: self.commands,
            leader: self.leader,
        }
    }
}
