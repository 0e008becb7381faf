//! The pure co-simulation step: from the decoded state that the bridge reports for step `k`
//! to the command for the bridge and the tracking errors, for one run. No Zenoh and no SUMO:
//! [`crate::run_on`] moves the messages, this computes, so it is tested alone (`tests` below
//! feeds it an ideal road and checks it against the simulator).
//!
//! It runs the same code per vehicle as the simulator: the runtime controller
//! ([`platoon_control::ControllerBank`]), the channel draws ([`platoon_channel`]) and
//! [`platoon_control::tracking_error`]; SUMO integrates, so only the plant's remainder
//! `G'(z) = (z-1) G(z)` is stepped here and its output becomes the commanded speed.

use crate::{CosimError, Departures, Row, RunResult, Timing};
use platoon_channel::{ChannelModel, ChannelSampler};
use platoon_control::{BlockBank, ControllerBank};
use platoon_scenario::{Leader, Scenario, Start, VehicleKind};
use platoon_wire::{Command, State};

/// One run's controllers, channel draws and records, stepped one state at a time.
pub struct Stepper {
    run: u64,
    steps: usize,
    ts: f64,
    y0: Vec<f64>,
    driven_by_sumo: bool,
    needs_gaps: bool,
    /// The links' outcomes come from the bridge's channel (ns-3), in each state.
    bridge_channel: bool,
    /// The links' outcomes come from a replayed trace (`model = "trace"`).
    replay: Option<std::sync::Arc<platoon_scenario::Replay>>,
    h: Vec<f64>,
    min_gap: Vec<f64>,
    ctrl: Vec<ControllerBank>,
    remainder: Vec<BlockBank>,
    sampler: ChannelSampler,
    start: Vec<f64>,
    /// Every member's position at `k = 0` in the paper's frame ([`Scenario::start_positions`]).
    base: Vec<f64>,
    y_last: Vec<f64>,
    theta: Vec<f64>,
    gaps: Vec<f64>,
    k: usize,
    zeta: Vec<Vec<f64>>,
    rows: Vec<Row>,
    departures: Departures,
    leader: Vec<f64>,
    states: Vec<State>,
    commands: Vec<Command>,
}

impl Stepper {
    /// Per follower, the runtime controller and the plant remainder `G'`; the channel draws of
    /// run `run`.
    pub fn new(s: &Scenario, run: u64) -> Result<Self, CosimError> {
        let n = s.vehicles.len();
        let (mut ctrl, mut remainder, mut h) = (Vec::new(), Vec::new(), Vec::new());
        // Formed in motion: every follower's state at the cruise equilibrium.
        let platoon = (s.start == Start::Cruise).then(|| s.platoon());
        let base = s.start_positions();
        let mut y_last = vec![0.0; n + 1];
        for v in &s.vehicles {
            let VehicleKind::Blocks { plant, blocks, .. } = &v.kind else {
                return Err(CosimError::Setup(format!("follower {}: a custom F_i has no plant to hand to SUMO; co-simulation needs plant and controller", v.index)));
            };
            let g_prime = plant
                .without_pole(1.0, platoon_mss::vehicle::INTEGRATOR_TOL)
                .ok_or_else(|| {
                    CosimError::Setup(format!(
                        "follower {}: the plant has no pole at z=1",
                        v.index
                    ))
                })?;
            let ss = g_prime
                .realize()
                .map_err(|e| CosimError::Setup(format!("follower {}: G'(z): {e}", v.index)))?;
            let mut c = ControllerBank::new(blocks, 1);
            let mut r = BlockBank::new(&ss, 1);
            if let Some(p) = &platoon {
                let x = platoon_mss::RuntimeState::split(blocks, &p.initial_state(v.index - 1));
                c.set_state(&x);
                y_last[v.index] = x.y_prev;
                // SUMO integrates: G' holds the constant command that moves the vehicle by
                // v·Ts per step, at its own equilibrium (it has no pole at 1).
                let (_, gain) = ss.equilibrium(1.0).ok_or_else(|| {
                    CosimError::Setup(format!(
                        "follower {}: G'(z) has a pole at z=1, so the plant cannot cruise",
                        v.index
                    ))
                })?;
                let (xr, _) = ss.equilibrium(s.cruise_step() / gain).expect("as above");
                r.set_state(xr.as_slice());
            }
            ctrl.push(c);
            remainder.push(r);
            h.push(blocks.h);
        }
        Ok(Self {
            run,
            steps: s.steps,
            ts: s.step_length,
            y0: s.leader_trajectory(),
            driven_by_sumo: matches!(s.leader, Leader::Sumo { .. }),
            needs_gaps: matches!(s.channel, ChannelModel::Distance { .. }),
            bridge_channel: s.ns3.is_some(),
            replay: s.replay.clone(),
            h,
            min_gap: s.vehicles.iter().map(|v| v.min_gap).collect(),
            ctrl,
            remainder,
            sampler: ChannelSampler::new(&s.channel, s.seed, run, 1),
            start: vec![0.0; n + 1],
            base,
            y_last,
            theta: vec![0.0; n],
            gaps: vec![0.0; n],
            k: 0,
            zeta: Vec::with_capacity(s.steps + 1),
            rows: Vec::new(),
            departures: Departures::default(),
            leader: Vec::with_capacity(s.steps + 1),
            states: Vec::with_capacity(s.steps + 1),
            commands: Vec::with_capacity(s.steps),
        })
    }

    /// The step the next state must be for.
    pub fn step_index(&self) -> usize {
        self.k
    }

    /// The last state taken, its followers' tracking errors and the command answered (for the
    /// live views).
    pub fn last(&self) -> Option<(&State, &[f64], Option<&Command>)> {
        let st = self.states.last()?;
        let zeta = self.zeta.last().map_or(&[][..], |z| z.as_slice());
        let cmd = self.commands.get(st.seq as usize);
        Some((st, zeta, cmd))
    }

    /// Takes the state of the current step: records it, computes every follower's tracking
    /// error and command. Returns the command for the bridge, or `None` after the last step.
    /// A state for another step or another platoon size is an error (lockstep broken).
    pub fn step(&mut self, state: State) -> Result<Option<Command>, String> {
        let (k, n) = (self.k, self.h.len());
        if state.seq != k as u64 {
            return Err(format!("state for step {} arrived at step {k}: lockstep broken (lost, repeated or reordered message)", state.seq));
        }
        if state.position.len() != n + 1 {
            return Err(format!(
                "state for {} vehicles, the platoon has {}",
                state.position.len(),
                n + 1
            ));
        }
        let mut state = state;
        self.realised_motion(&mut state);
        self.departures.add(k, &state.flags);
        if k == 0 {
            self.start.copy_from_slice(&state.position);
        }
        // Paper frame: y_i(k) = route position minus start position, plus the start's
        // position in the frame (0 at rest).
        let y: Vec<f64> = state
            .position
            .iter()
            .zip(&self.start)
            .zip(&self.base)
            .map(|((p, s0), b)| p - s0 + b)
            .collect();
        for i in 0..n {
            let g = state.gap[i + 1];
            self.gaps[i] = if g.is_finite() {
                g
            } else {
                platoon_control::gap(y[i], y[i + 1], self.min_gap[i])
            };
        }
        if let Some(r) = &self.replay {
            // θ_i(k) as the trace has it, recorded in the state as the bridge's channel would
            // have sent it (so that replaying an ns-3 run gives its files).
            let Some(link) = r.outcomes(self.run, k) else {
                return Err(format!(
                    "run {} at step {k} is beyond the replayed trace {}",
                    self.run,
                    r.file.display()
                ));
            };
            for (t, rcv) in self.theta.iter_mut().zip(&link.received[1..]) {
                *t = f64::from(u8::from(*rcv != 0));
            }
            state.link = Some(link);
        } else if self.bridge_channel {
            // θ_i(k): whether follower i's radio decoded its predecessor's beacon of step k.
            let Some(link) = &state.link else {
                return Err(format!("state {k} has no link outcomes, but the channel is ns-3 in the bridge (a bridge older than wire version 3?)"));
            };
            for (t, r) in self.theta.iter_mut().zip(&link.received[1..]) {
                *t = f64::from(u8::from(*r != 0));
            }
        } else {
            self.sampler.draw(
                k as u64,
                self.needs_gaps.then_some(&self.gaps[..]),
                &mut self.theta,
            );
        }
        let mut z_k = Vec::with_capacity(n);
        let mut speed = vec![f64::NAN; n + 1];
        // The commanded leader: v(k) = (y0(k+1) - y0(k)) / Ts; NaN leaves it to SUMO.
        speed[0] = if self.driven_by_sumo {
            f64::NAN
        } else if k < self.steps {
            (self.y0[k + 1] - self.y0[k]) / self.ts
        } else {
            0.0
        };
        self.leader.push(y[0]);
        for i in 0..n {
            let (y_pred, y_own) = (y[i], y[i + 1]);
            let zk = platoon_control::tracking_error(self.h[i], y_pred, y_own, self.y_last[i + 1]);
            z_k.push(zk);
            let mut uhat = [0.0];
            self.ctrl[i].step(&[self.theta[i]], &[y_pred], &[y_own], &mut uhat);
            let mut v = [0.0];
            self.remainder[i].output(&uhat, &mut v);
            self.remainder[i].advance(&uhat);
            speed[i + 1] = v[0] / self.ts;
            self.rows.push(Row {
                run: self.run,
                step: k,
                vehicle: i + 1,
                position: y_own,
                zeta: zk,
                theta: self.theta[i],
                command: uhat[0],
            });
        }
        self.y_last.copy_from_slice(&y);
        self.zeta.push(z_k);
        self.states.push(state);
        self.k += 1;
        if k == self.steps {
            return Ok(None);
        }
        let mut theta = vec![1u8];
        theta.extend(self.theta.iter().map(|t| *t as u8));
        let command = Command {
            seq: k as u64,
            run: self.run as u32,
            speed,
            accel: Vec::new(),
            theta,
        };
        self.commands.push(command.clone());
        Ok(Some(command))
    }

    /// The realised-motion check, every step and member: the route displacement since the
    /// last state against the commanded `v·Ts` (a negative command counts as 0, as the bridge
    /// clips it). A difference beyond rounding ([`crate::realised_tolerance`]) that the bridge
    /// gave no cause for is marked [`platoon_wire::motion::NOT_REALISED`] in the state's flags,
    /// so that it is recorded and reported like every other event. Members left to SUMO (a NaN
    /// command) or missing are not checked.
    fn realised_motion(&self, state: &mut State) {
        use platoon_wire::flags::{motion, with_motion, MISSING};
        let (Some(prev), Some(cmd)) = (self.states.last(), self.commands.last()) else {
            return;
        };
        for (i, f) in state.flags.iter_mut().enumerate() {
            let (x0, x1, v) = (prev.position[i], state.position[i], cmd.speed[i]);
            if *f & MISSING != 0 || !(x0.is_finite() && x1.is_finite() && v.is_finite()) {
                continue;
            }
            let step = v.max(0.0) * self.ts;
            let off = (x1 - x0) - step;
            if off.abs() > crate::realised_tolerance(x0, x1, step) && motion(*f) == 0 {
                *f = with_motion(*f, platoon_wire::motion::NOT_REALISED);
            }
        }
    }

    /// The finished run, with the bridge's timings if it sent them.
    pub fn finish_run(
        self,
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

impl crate::RunStepper for Stepper {
    fn step(&mut self, state: State) -> Result<Option<Command>, String> {
        Stepper::step(self, state)
    }
    fn last(&self) -> Option<(&State, &[f64], Option<&Command>)> {
        Stepper::last(self)
    }
    fn finish(
        self: Box<Self>,
        timing: Option<Timing>,
        geometry: Option<platoon_wire::Geometry>,
    ) -> RunResult {
        self.finish_run(timing, geometry)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn scene(stem: &str) -> Scenario {
        Scenario::load(
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../sumo_scenarios/straight")
                .join(format!("{stem}.toml")),
        )
        .unwrap()
    }

    /// An ideal road in place of SUMO: every member moves by exactly its commanded speed
    /// times Ts, so the step must reproduce the simulator's trajectories run by run.
    fn ideal_road(s: &Scenario, run: u64) -> RunResult {
        road(s, run, |_, _, _, _| {})
    }

    /// A road in place of SUMO that moves every member by its command, then lets `sumo`
    /// change step `k`'s positions and flags, as SUMO might.
    fn road(
        s: &Scenario,
        run: u64,
        sumo: impl Fn(usize, &mut Vec<f64>, &[f64], &mut Vec<u8>),
    ) -> RunResult {
        let n = s.vehicles.len();
        let mut st = Stepper::new(s, run).unwrap();
        // Route positions: the leader ahead, each follower a length and a gap behind.
        let mut pos: Vec<f64> = (0..=n).map(|i| 500.0 - 7.0 * i as f64).collect();
        let mut before = pos.clone();
        for k in 0..=s.steps {
            let mut flags = vec![0; n + 1];
            sumo(k, &mut pos, &before, &mut flags);
            let state = State {
                seq: k as u64,
                run: run as u32,
                time: k as f64 * s.step_length,
                position: pos.clone(),
                speed: vec![0.0; n + 1],
                flags,
                ..State::blank(n + 1)
            };
            match st.step(state).unwrap() {
                Some(c) => {
                    before.clone_from(&pos);
                    for (p, v) in pos.iter_mut().zip(&c.speed) {
                        *p += v * s.step_length;
                    }
                }
                None => break,
            }
        }
        st.finish_run(None, None)
    }

    /// The scene formed in motion (`[platoon] start = "cruise"`), far enough into the road for
    /// its 1.5 km at cruise gaps.
    fn cruising(s: &Scenario) -> Scenario {
        let text = format!(
            "{}\n[platoon]\nstart = \"cruise\"\n",
            s.source
                .replace("depart_pos = 200.0", "depart_pos = 1600.0")
        );
        Scenario::parse(&text, &s.path).unwrap()
    }

    #[test]
    fn on_an_ideal_road_the_step_is_the_simulator() {
        for (stem, cruise) in [
            ("straight", false),
            ("bursty", false),
            ("straight", true),
            ("bursty", true),
        ] {
            let s = if cruise {
                cruising(&scene(stem))
            } else {
                scene(stem)
            };
            let stem = format!("{stem}{}", if cruise { " (cruise)" } else { "" });
            let sim = platoon_sim::simulate(&s, 3, 3, &|_| {});
            for run in 0..3u64 {
                let r = ideal_road(&s, run);
                assert_eq!(r.zeta.len(), s.steps + 1);
                let mine: Vec<&Row> = sim.trajectories.iter().filter(|t| t.run == run).collect();
                assert_eq!(mine.len(), r.rows.len());
                for (a, b) in r.rows.iter().zip(mine) {
                    assert_eq!((a.step, a.vehicle, a.theta), (b.step, b.vehicle, b.theta));
                    assert!(
                        (a.zeta - b.zeta).abs() < 1e-9,
                        "{stem} run {run}: {a:?} vs {b:?}"
                    );
                    assert!((a.position - b.position).abs() < 1e-9);
                }
            }
        }
    }

    /// Where SUMO realises every command there is no motion event; where it holds a member
    /// back, the event comes at the step it shows, marked "not realised" unless the bridge
    /// said why, and a cause the bridge gave is kept.
    #[test]
    fn a_command_that_is_not_realised_is_an_event_at_its_step() {
        use platoon_wire::{flags, motion};
        let s = scene("straight");
        let r = ideal_road(&s, 0);
        assert!(r.departures.motion.is_empty(), "{:?}", r.departures.motion);
        // From step 40 the leader stands still, as at a lane end; from step 45 the bridge
        // says why.
        let r = road(&s, 0, |k, pos, before, f| {
            if k >= 40 {
                pos[0] = before[0];
            }
            if k >= 45 {
                f[0] = flags::with_motion(0, motion::LANE_END);
            }
        });
        let leader: Vec<_> = r.departures.motion.iter().filter(|e| e.1 == 0).collect();
        assert_eq!(leader.first(), Some(&&(40, 0, motion::NOT_REALISED)));
        assert!(leader.iter().all(|e| e.0 >= 40));
        assert!(leader.iter().all(|e| e.2
            == if e.0 < 45 {
                motion::NOT_REALISED
            } else {
                motion::LANE_END
            }));
        assert_eq!(r.departures.motion.iter().map(|e| e.0).min(), Some(40));
        // The recorded state carries the mark.
        assert_eq!(flags::motion(r.states[40].flags[0]), motion::NOT_REALISED);
        // A displacement off by one part in 1e12 is rounding, not an event.
        let r = road(&s, 0, |k, pos, _, _| {
            if k == 30 {
                pos[1] *= 1.0 + 1e-14;
            }
        });
        assert!(
            r.departures.motion.iter().all(|e| e.1 != 1),
            "{:?}",
            r.departures.motion
        );
    }

    /// A state for the wrong step or the wrong platoon is refused, with the step named.
    #[test]
    fn a_broken_lockstep_is_an_error() {
        let s = scene("straight");
        let n = s.vehicles.len();
        let state = |seq: u64, m: usize| State {
            seq,
            position: vec![0.0; m],
            speed: vec![0.0; m],
            gap: vec![0.0; m],
            ..State::blank(m)
        };
        let mut st = Stepper::new(&s, 0).unwrap();
        let e = st.step(state(1, n + 1)).unwrap_err();
        assert!(e.contains("state for step 1 arrived at step 0"), "{e}");
        let e = st.step(state(0, n)).unwrap_err();
        assert!(e.contains(&format!("the platoon has {}", n + 1)), "{e}");
        assert!(st.step(state(0, n + 1)).unwrap().is_some());
        assert_eq!(st.step_index(), 1);
    }
}
