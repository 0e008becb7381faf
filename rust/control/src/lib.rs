//! The code a vehicle runs: its data-loss compensation strategy and its controller `K_i`,
//! executed step by step from the received predecessor position (or "lost") and the own
//! measured position, producing the command to the plant.
//!
//! It is built from the same [`VehicleBlocks`] as the analysis model `F_i`
//! ([`platoon_mss::VehicleModel::from_blocks`]), and a test checks that the two agree to
//! round-off. The Monte-Carlo simulator and the SUMO co-simulation both run this code.
//!
//! Everything works on *lanes*: `L` independent runs of the same vehicle at once, stored as
//! structure-of-arrays (`state[j * L + l]`), so that one call advances a whole ensemble and the
//! inner loops vectorise. A single vehicle is one lane ([`VehicleController`]).

use platoon_lti::StateSpace;
use platoon_mss::{Strategy, VehicleBlocks};

/// The tracking error of section 2, `ζ_i(k) = y_{i-1}(k) - (1 + h_i) y_i(k) + h_i y_i(k-1)`
/// (`y_{i-1} - w_i` with the constant-time-headway spacing `w_i`), in the paper's frame. The
/// simulator and the co-simulation both compute it here, in this order of operations.
#[inline(always)]
pub fn tracking_error(h: f64, y_pred: f64, y_own: f64, y_last: f64) -> f64 {
    y_pred - (1.0 + h) * y_own + h * y_last
}

/// The real gap to the predecessor, `y_{i-1} - y_i + min_gap_i`: the paper's frame shifts
/// each position by the lengths and standstill gaps ahead of it (NOTES.md item 5).
#[inline(always)]
pub fn gap(y_pred: f64, y_own: f64, min_gap: f64) -> f64 {
    y_pred - y_own + min_gap
}

/// Lanes advanced together by the `*_at` kernels: one AVX-512 register of `f64`, two AVX2
/// ones. The slice methods run whole chunks of `W` lanes, then the rest one by one; the
/// arithmetic of a lane is the same either way, to the bit.
pub const W: usize = 16;

/// A SISO state-space block for `L` lanes: `x+ = A x + B u`, `y = C x + D u`.
///
/// Only the nonzero entries are kept, in their order: a lane does the arithmetic of the dense
/// products with the zero terms skipped.
#[derive(Debug, Clone)]
pub struct BlockBank {
    lanes: usize,
    rows: Vec<Row>,
    /// Nonzero `(j, C_j)`.
    c: Vec<(usize, f64)>,
    d: f64,
    x: Vec<f64>,
    next: Vec<f64>,
}

/// One row of `x+ = A x + B u`.
#[derive(Debug, Clone)]
enum Row {
    /// `x_r+ = x_c`, as in the shift rows of the companion realisation: a copy.
    Shift(usize),
    /// `x_r+ = B_r u + Σ A_rc x_c` over the nonzero `A_rc`; `b` is `None` when `B_r = 0`.
    Sum {
        b: Option<f64>,
        terms: Vec<(usize, f64)>,
    },
}

impl BlockBank {
    pub fn new(ss: &StateSpace, lanes: usize) -> Self {
        let n = ss.order();
        let rows = (0..n)
            .map(|r| {
                let terms: Vec<(usize, f64)> = (0..n)
                    .map(|c| (c, ss.a[(r, c)]))
                    .filter(|&(_, a)| a != 0.0)
                    .collect();
                match (ss.b[r], terms.as_slice()) {
                    (b, &[(c, a)]) if b == 0.0 && a == 1.0 => Row::Shift(c),
                    (b, _) => Row::Sum {
                        b: (b != 0.0).then_some(b),
                        terms,
                    },
                }
            })
            .collect();
        Self {
            lanes,
            rows,
            c: (0..n)
                .map(|j| (j, ss.c[j]))
                .filter(|&(_, c)| c != 0.0)
                .collect(),
            d: ss.d,
            x: vec![0.0; n * lanes],
            next: vec![0.0; n * lanes],
        }
    }

    pub fn lanes(&self) -> usize {
        self.lanes
    }

    /// Back to the zero state.
    pub fn reset(&mut self) {
        self.x.fill(0.0);
    }

    /// Every lane at the state `x` (one entry per state of the block): a start away from
    /// rest.
    pub fn set_state(&mut self, x: &[f64]) {
        let l = self.lanes;
        assert_eq!(x.len() * l, self.x.len(), "one value per state");
        for (j, v) in x.iter().enumerate() {
            self.x[j * l..(j + 1) * l].fill(*v);
        }
    }

    /// `y = C x + D u` for every lane.
    pub fn output(&self, u: &[f64], y: &mut [f64]) {
        let l = self.lanes;
        let (u, y) = (&u[..l], &mut y[..l]);
        let mut off = 0;
        while off + W <= l {
            let v = self.output_at::<W>(off, u[off..off + W].try_into().unwrap());
            y[off..off + W].copy_from_slice(&v);
            off += W;
        }
        for k in off..l {
            y[k] = self.output_at::<1>(k, &[u[k]])[0];
        }
    }

    /// `y = C x` (strictly proper blocks, or the part of the output without the input).
    pub fn state_output(&self, y: &mut [f64]) {
        let l = self.lanes;
        let y = &mut y[..l];
        let mut off = 0;
        while off + W <= l {
            y[off..off + W].copy_from_slice(&self.state_output_at::<W>(off));
            off += W;
        }
        for k in off..l {
            y[k] = self.state_output_at::<1>(k)[0];
        }
    }

    /// `x = A x + B u` for every lane.
    pub fn advance(&mut self, u: &[f64]) {
        let l = self.lanes;
        let u = &u[..l];
        let mut off = 0;
        while off + W <= l {
            self.advance_at::<W>(off, u[off..off + W].try_into().unwrap());
            off += W;
        }
        for k in off..l {
            self.advance_at::<1>(k, &[u[k]]);
        }
        self.commit();
    }

    /// `C x` for the `M` lanes from `off`.
    #[inline(always)]
    pub fn state_output_at<const M: usize>(&self, off: usize) -> [f64; M] {
        let l = self.lanes;
        let mut y = [0.0; M];
        for &(j, cj) in &self.c {
            let xj: &[f64; M] = self.x[j * l + off..j * l + off + M].try_into().unwrap();
            for k in 0..M {
                y[k] += cj * xj[k];
            }
        }
        y
    }

    /// `C x + D u` for the `M` lanes from `off`.
    #[inline(always)]
    pub fn output_at<const M: usize>(&self, off: usize, u: &[f64; M]) -> [f64; M] {
        let mut y = self.state_output_at::<M>(off);
        if self.d != 0.0 {
            for k in 0..M {
                y[k] += self.d * u[k];
            }
        }
        y
    }

    /// `A x + B u` for the `M` lanes from `off`, written to the next state. It takes effect at
    /// [`commit`](Self::commit), which must follow once every lane has been advanced.
    #[inline(always)]
    pub fn advance_at<const M: usize>(&mut self, off: usize, u: &[f64; M]) {
        let l = self.lanes;
        let (x, next) = (&self.x, &mut self.next);
        let lane = |j: usize| -> &[f64; M] { x[j * l + off..j * l + off + M].try_into().unwrap() };
        for (r, row) in self.rows.iter().enumerate() {
            // Accumulated in a local, so that the lanes stay in registers.
            let mut acc = [0.0; M];
            match row {
                Row::Shift(c) => acc = *lane(*c),
                Row::Sum { b, terms } => {
                    if let Some(b) = b {
                        for k in 0..M {
                            acc[k] = b * u[k];
                        }
                    }
                    for &(c, a) in terms {
                        let xc = lane(c);
                        for k in 0..M {
                            acc[k] += a * xc[k];
                        }
                    }
                }
            }
            next[r * l + off..r * l + off + M].copy_from_slice(&acc);
        }
    }

    /// Makes the states written by [`advance_at`](Self::advance_at) current.
    #[inline]
    pub fn commit(&mut self) {
        std::mem::swap(&mut self.x, &mut self.next);
    }
}

/// One vehicle's strategy and controller, for `L` lanes.
#[derive(Debug, Clone)]
pub struct ControllerBank {
    strategy: Strategy,
    h: f64,
    lanes: usize,
    controller: BlockBank,
    /// `y_i(k-1)`, the own previous position.
    y_prev: Vec<f64>,
    /// Strategy memories: `ŷ(k-1)` or `ê(k-1)`.
    m1: Vec<f64>,
    /// `ŷ(k-2)` or `u(k-1)`.
    m2: Vec<f64>,
}

impl ControllerBank {
    pub fn new(blocks: &VehicleBlocks, lanes: usize) -> Self {
        Self {
            strategy: blocks.strategy,
            h: blocks.h,
            lanes,
            controller: BlockBank::new(&blocks.controller, lanes),
            y_prev: vec![0.0; lanes],
            m1: vec![0.0; lanes],
            m2: vec![0.0; lanes],
        }
    }

    pub fn lanes(&self) -> usize {
        self.lanes
    }

    pub fn strategy(&self) -> Strategy {
        self.strategy
    }

    /// Every lane at the state `x` of `F_i`, split as the runtime holds it (a platoon formed
    /// in motion: [`platoon_mss::Platoon::cruising`]).
    pub fn set_state(&mut self, x: &platoon_mss::RuntimeState) {
        self.controller.set_state(&x.controller);
        self.y_prev.fill(x.y_prev);
        self.m1.fill(x.memories.first().copied().unwrap_or(0.0));
        self.m2.fill(x.memories.get(1).copied().unwrap_or(0.0));
    }

    /// Back to the initial state: every state and memory zero (`y_i(-1) = y_i(0) = 0`).
    pub fn reset(&mut self) {
        self.controller.reset();
        for v in [&mut self.y_prev, &mut self.m1, &mut self.m2] {
            v.fill(0.0);
        }
    }

    /// One step for every lane.
    ///
    /// `theta[l]` is 1.0 when the predecessor's packet arrived and 0.0 when it was lost;
    /// `y_rx[l]` is the received position (any finite value when lost); `y_own[l]` is the
    /// vehicle's own measured position `y_i(k)`. Writes the plant command to `command`.
    pub fn step(&mut self, theta: &[f64], y_rx: &[f64], y_own: &[f64], command: &mut [f64]) {
        let l = self.lanes;
        let (theta, y_rx, y_own, command) =
            (&theta[..l], &y_rx[..l], &y_own[..l], &mut command[..l]);
        let mut off = 0;
        while off + W <= l {
            let r = off..off + W;
            let c = self.step_at::<W>(
                off,
                theta[r.clone()].try_into().unwrap(),
                y_rx[r.clone()].try_into().unwrap(),
                y_own[r.clone()].try_into().unwrap(),
            );
            command[r].copy_from_slice(&c);
            off += W;
        }
        for k in off..l {
            command[k] = self.step_at::<1>(k, &[theta[k]], &[y_rx[k]], &[y_own[k]])[0];
        }
        self.commit();
    }

    /// One step for the `M` lanes from `off`; the arguments and the result as in
    /// [`step`](Self::step). The controller's new state takes effect at
    /// [`commit`](Self::commit), once every lane has stepped.
    #[inline(always)]
    pub fn step_at<const M: usize>(
        &mut self,
        off: usize,
        theta: &[f64; M],
        y_rx: &[f64; M],
        y_own: &[f64; M],
    ) -> [f64; M] {
        let h = self.h;
        let r = off..off + M;
        let y_prev: &mut [f64; M] = (&mut self.y_prev[r.clone()]).try_into().unwrap();
        let m1: &mut [f64; M] = (&mut self.m1[r.clone()]).try_into().unwrap();
        let m2: &mut [f64; M] = (&mut self.m2[r]).try_into().unwrap();
        let mut e = [0.0; M];
        let mut command = [0.0; M];
        // w = (1 + h) y_i(k) - h y_i(k-1), the headway-weighted own position.
        let mut w = [0.0; M];
        for k in 0..M {
            w[k] = (1.0 + h) * y_own[k] - h * y_prev[k];
            y_prev[k] = y_own[k];
        }
        match self.strategy {
            Strategy::HoldErrorAndControl => {
                // ê(k) = θ (e(k) - ê(k-1)) + ê(k-1); û(k) = θ (u(k) - u(k-1)) + u(k-1),
                // u = K[ê] strictly proper: u(k) depends on the state only.
                let u = self.controller.state_output_at::<M>(off);
                for k in 0..M {
                    let ek = y_rx[k] - w[k];
                    let ehat = theta[k] * (ek - m1[k]) + m1[k];
                    command[k] = theta[k] * (u[k] - m2[k]) + m2[k];
                    e[k] = ehat;
                    m1[k] = ehat;
                    m2[k] = u[k];
                }
            }
            // ê = θ e, e = y_{i-1} - w.
            Strategy::ZeroError => {
                for k in 0..M {
                    e[k] = theta[k] * (y_rx[k] - w[k]);
                }
            }
            // ŷ = θ y_{i-1}.
            Strategy::ZeroMeasurement => {
                for k in 0..M {
                    e[k] = theta[k] * y_rx[k] - w[k];
                }
            }
            // ŷ = θ (y_{i-1} - ŷ(k-1)) + ŷ(k-1).
            Strategy::HoldMeasurement => {
                for k in 0..M {
                    let yhat = theta[k] * (y_rx[k] - m1[k]) + m1[k];
                    m1[k] = yhat;
                    e[k] = yhat - w[k];
                }
            }
            // ŷ = θ (y_{i-1} - η) + η, η = 2 ŷ(k-1) - ŷ(k-2).
            Strategy::ExtrapolateMeasurement => {
                for k in 0..M {
                    let eta = 2.0 * m1[k] - m2[k];
                    let yhat = theta[k] * (y_rx[k] - eta) + eta;
                    m2[k] = m1[k];
                    m1[k] = yhat;
                    e[k] = yhat - w[k];
                }
            }
        }
        if self.strategy != Strategy::HoldErrorAndControl {
            command = self.controller.output_at::<M>(off, &e);
        }
        self.controller.advance_at::<M>(off, &e);
        command
    }

    /// Makes the controller states written by [`step_at`](Self::step_at) current.
    #[inline]
    pub fn commit(&mut self) {
        self.controller.commit();
    }
}

/// The controller of one vehicle in one run.
#[derive(Debug, Clone)]
pub struct VehicleController {
    bank: ControllerBank,
}

impl VehicleController {
    pub fn new(blocks: &VehicleBlocks) -> Self {
        Self {
            bank: ControllerBank::new(blocks, 1),
        }
    }

    /// One step: `received` is the predecessor's position when its packet arrived, `None`
    /// when it was lost; `y_own` the own measured position. Returns the plant command.
    pub fn step(&mut self, received: Option<f64>, y_own: f64) -> f64 {
        let (theta, y) = match received {
            Some(y) => (1.0, y),
            None => (0.0, 0.0),
        };
        let mut cmd = [0.0];
        self.bank.step(&[theta], &[y], &[y_own], &mut cmd);
        cmd[0]
    }

    pub fn reset(&mut self) {
        self.bank.reset();
    }
}

#[cfg(test)]
mod tests;
