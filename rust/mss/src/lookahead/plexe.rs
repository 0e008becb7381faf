//! Plexe's controllers (ACC, CACC, PLOEG, FLATBED, CONSENSUS) as look-ahead loops: SUMO's car-following model `CC` (`MSCFModel_CC`),
//! linear where nothing saturates, discretised as SUMO steps it (docs/research/plexe-cc.md,
//! pinned by `bridge/tests/test_plexe_cc.py`): in one step of `dt`,
//!
//! ```text
//! u(k)   = the control law at step k          (stored: a beacon of step k+1 carries it)
//! a(k+1) = α u(k) + (1 − α) a(k),   α = dt / (τ + dt)      (FirstOrderLagModel)
//! v(k+1) = v(k) + dt a(k+1)
//! y(k+1) = y(k) + dt v(k+1)                                  (Euler, SUMO's default)
//! ```
//!
//! A follower's signals are `s = [y, v, u(k−1)]`: what SUMO's `ccsa` gives after a step, and
//! so what a beacon carries; the leader's `s_0` likewise. The radar (the gap and the
//! predecessor's speed) is on board and lossless. A lost beacon is held (Plexe's default): the
//! values of the last one received, a memory per beaconed signal. Positions are in the paper's
//! frame (NOTES.md item 5), shifted by each vehicle's standstill spacing (lengths, SUMO's
//! `minGap`, and the controller's standstill distance), so that the spacing errors read
//! `y_{i−1} − y_i` for CACC's constant spacing and `y_{i−1} − y_i − h v_i` for PLOEG's time
//! headway.

use super::{Link, LookAheadVehicle};
use nalgebra::{DMatrix, RowDVector};

/// The signals a CC vehicle sends: `[y, v, u]`, `u` the command of the step before.
pub const SIGNALS: usize = 3;

/// CACC (Rajamani's, Plexe's `ccac = 2`), Plexe's defaults: `C1 = 0.5`, `ξ = 1`, `ωn = 0.2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cacc {
    pub c1: f64,
    pub xi: f64,
    pub omega_n: f64,
}

impl Default for Cacc {
    fn default() -> Self {
        Self {
            c1: 0.5,
            xi: 1.0,
            omega_n: 0.2,
        }
    }
}

impl Cacc {
    /// `α1 … α5` as `MSCFModel_CC` computes them from `C1`, `ξ`, `ωn`.
    pub fn gains(&self) -> [f64; 5] {
        let (c1, xi, wn) = (self.c1, self.xi, self.omega_n);
        let root = (xi * xi - 1.0).sqrt();
        [
            1.0 - c1,
            c1,
            -(2.0 * xi - c1 * (xi + root)) * wn,
            -(xi + root) * wn * c1,
            -wn * wn,
        ]
    }
}

/// PLOEG (Plexe's `ccac = 4`), Plexe's defaults: `h = 0.5 s`, `kp = 0.2`, `kd = 0.7`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ploeg {
    pub h: f64,
    pub kp: f64,
    pub kd: f64,
}

impl Default for Ploeg {
    fn default() -> Self {
        Self {
            h: 0.5,
            kp: 0.2,
            kd: 0.7,
        }
    }
}

/// FLATBED (Plexe's `ccac = 6`), Plexe's defaults: `ka = 2.4`, `kv = 0.6`, `kp = 12`,
/// `h = 4 s`, `d = 5 m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flatbed {
    pub ka: f64,
    pub kv: f64,
    pub kp: f64,
    pub h: f64,
    pub d: f64,
}

impl Default for Flatbed {
    fn default() -> Self {
        Self {
            ka: 2.4,
            kv: 0.6,
            kp: 12.0,
            h: 4.0,
            d: 5.0,
        }
    }
}

/// ACC (Plexe's `ccac = 1`, Rajamani's Eq. 6.18), Plexe's defaults: `h = 1.5 s`
/// (`accHeadwayTime`), `λ = 0.1`. Radar only: nothing to lose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Acc {
    pub h: f64,
    pub lambda: f64,
}

impl Default for Acc {
    fn default() -> Self {
        Self {
            h: 1.5,
            lambda: 0.1,
        }
    }
}

/// CONSENSUS (Santini et al., Plexe's `ccac = 5`), Plexe's defaults (`CC_VehicleVariables`'s
/// `defaultB`, `defaultH`, `defaultK`, `defaultL`): `b = 1800`, `h = 0.8 s`, and the gains on
/// the leader (80) and the predecessor (860) for followers 2 on, 460 on the leader for the
/// first, whose predecessor it is. SUMO's model takes none of them from TraCI (they are
/// compile-time defaults): a file that overrides them is analysed, not run by SUMO as given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Consensus {
    pub b: f64,
    pub h: f64,
    pub k_leader: f64,
    pub k_predecessor: f64,
    pub k_first: f64,
}

impl Default for Consensus {
    fn default() -> Self {
        Self {
            b: 1800.0,
            h: 0.8,
            k_leader: 80.0,
            k_predecessor: 860.0,
            k_first: 460.0,
        }
    }
}

/// The plant and engine rows shared by every preset: the state starts `[y, v, a, u]`, and
/// `e` is how a command `u(k)` enters them.
pub(super) struct Plant {
    dt: f64,
    alpha: f64,
}

impl Plant {
    pub(super) fn new(dt: f64, tau: f64) -> Self {
        Self {
            dt,
            alpha: dt / (tau + dt),
        }
    }

    /// `x(k+1)`'s first four rows without the command: `[y + dt v + dt²(1−α) a, v + dt(1−α) a,
    /// (1−α) a, 0]`, into `a` (n × n).
    pub(super) fn homogeneous(&self, a: &mut DMatrix<f64>) {
        let (dt, k) = (self.dt, 1.0 - self.alpha);
        a[(0, 0)] = 1.0;
        a[(0, 1)] = dt;
        a[(0, 2)] = dt * dt * k;
        a[(1, 1)] = 1.0;
        a[(1, 2)] = dt * k;
        a[(2, 2)] = k;
    }

    /// How the command enters `[y, v, a, u]` at the next step.
    pub(super) fn e(&self) -> [f64; 4] {
        let (dt, al) = (self.dt, self.alpha);
        [dt * dt * al, dt * al, al, 1.0]
    }
}

/// Adds `e ⊗ row` (the command's coefficients `row`) to rows 0..4 of `m`.
pub(super) fn command(m: &mut DMatrix<f64>, e: &[f64; 4], row: &[f64]) {
    for (r, er) in e.iter().enumerate() {
        for (c, x) in row.iter().enumerate() {
            m[(r, c)] += er * x;
        }
    }
}

/// The signals `[y, v, u]` of a state that starts `[y, v, a, u]`.
pub(super) fn signal_rows(n: usize) -> DMatrix<f64> {
    let mut s = DMatrix::zeros(SIGNALS, n);
    s[(0, 0)] = 1.0;
    s[(1, 1)] = 1.0;
    s[(2, 3)] = 1.0;
    s
}

/// `ζ = y_{i−1} − y_i − h v_i` (`h = 0`: a constant spacing) as `(C_ζ, D_ζ)` for a state
/// that starts `[y, v, …]`.
pub(super) fn spacing_error(n: usize, h: f64) -> (RowDVector<f64>, RowDVector<f64>) {
    let mut c_zeta = RowDVector::zeros(n);
    c_zeta[0] = -1.0;
    c_zeta[1] = -h;
    let mut d_zeta = RowDVector::zeros(SIGNALS);
    d_zeta[0] = 1.0;
    (c_zeta, d_zeta)
}

/// CACC follower `i` (1-based) at step `dt` with engine lag `tau`: it uses its predecessor's
/// and the leader's beaconed speed and command (held when lost) and the radar's gap. The first
/// follower's predecessor is the leader: one beacon, one link. State `[y, v, a, u, held v_p,
/// held u_p(, held v_0, held u_0)]`; `ζ = y_{i−1} − y_i`, the spacing error.
pub fn cacc(c: &Cacc, dt: f64, tau: f64, i: usize) -> LookAheadVehicle {
    let [a1, a2, a3, a4, a5] = c.gains();
    let plant = Plant::new(dt, tau);
    let e = plant.e();
    let first = i == 1;
    let n = if first { 6 } else { 8 };
    let mut a = DMatrix::zeros(n, n);
    plant.homogeneous(&mut a);
    // u = α1 û_p + α2 û_0 + α3 (v − v̂_p) + α4 (v − v̂_0) + α5 (spacing − gap), with
    // gap − spacing = y_{i−1} − y_i; the held values are the memories, and what a received
    // beacon adds to them enters through the links.
    let mut row = vec![0.0; n];
    row[0] = a5;
    row[1] = a3 + a4;
    let mut g = DMatrix::zeros(n, SIGNALS);
    command(&mut g, &e, &[-a5, 0.0, 0.0]);
    let mut links = Vec::new();
    let mut link = |sender: usize, memory: usize, du: [f64; 2]| {
        // v_ℓ = [v_snd − held v, u_snd − held u]; the memories take a received beacon.
        let mut b = DMatrix::zeros(n, 2);
        command(&mut b, &e, &du);
        b[(memory, 0)] = 1.0;
        b[(memory + 1, 1)] = 1.0;
        let mut cm = DMatrix::zeros(2, n);
        cm[(0, memory)] = -1.0;
        cm[(1, memory + 1)] = -1.0;
        let mut d = DMatrix::zeros(2, SIGNALS);
        d[(0, 1)] = 1.0;
        d[(1, 2)] = 1.0;
        links.push(Link {
            sender,
            b,
            c: cm,
            d,
        });
    };
    if first {
        row[4] = -(a3 + a4);
        row[5] = a1 + a2;
        link(0, 4, [-(a3 + a4), a1 + a2]);
    } else {
        row[4] = -a3;
        row[5] = a1;
        row[6] = -a4;
        row[7] = a2;
        link(i - 1, 4, [-a3, a1]);
        link(0, 6, [-a4, a2]);
    }
    for m in 4..n {
        a[(m, m)] = 1.0;
    }
    command(&mut a, &e, &row);
    let (c_zeta, d_zeta) = spacing_error(n, 0.0);
    LookAheadVehicle {
        a,
        g,
        links,
        s: signal_rows(n),
        c_zeta,
        d_zeta,
    }
}

/// FLATBED follower `i` (1-based):
/// `u(k) = −ka a + kv (v̂_p − v) + kp (gap − d − h (v − v̂_0))`, with its own acceleration and
/// the gap on board, and the predecessor's and the leader's speeds beaconed (held when lost);
/// the first follower's are one beacon, the leader's. State `[y, v, a, u, held v_p(, held
/// v_0)]`; `ζ = y_{i−1} − y_i`, the spacing error at equal speeds (`d` is in the shift).
pub fn flatbed(f: &Flatbed, dt: f64, tau: f64, i: usize) -> LookAheadVehicle {
    let plant = Plant::new(dt, tau);
    let e = plant.e();
    let first = i == 1;
    let n = if first { 5 } else { 6 };
    let mut a = DMatrix::zeros(n, n);
    plant.homogeneous(&mut a);
    for m in 4..n {
        a[(m, m)] = 1.0;
    }
    // u = −ka a − (kv + kp h) v − kp y + kp y_p + kv v̂_p + kp h v̂_0.
    let mut row = vec![0.0; n];
    row[0] = -f.kp;
    row[1] = -(f.kv + f.kp * f.h);
    row[2] = -f.ka;
    let mut links = Vec::new();
    // v_ℓ = v_snd − held v: the command's gain on it, and the memory takes it when received.
    let mut link = |sender: usize, memory: usize, gain: f64| {
        let mut b = DMatrix::zeros(n, 1);
        command(&mut b, &e, &[gain]);
        b[(memory, 0)] = 1.0;
        let mut cm = DMatrix::zeros(1, n);
        cm[(0, memory)] = -1.0;
        let mut d = DMatrix::zeros(1, SIGNALS);
        d[(0, 1)] = 1.0;
        links.push(Link {
            sender,
            b,
            c: cm,
            d,
        });
    };
    if first {
        row[4] = f.kv + f.kp * f.h;
        link(0, 4, f.kv + f.kp * f.h);
    } else {
        row[4] = f.kv;
        row[5] = f.kp * f.h;
        link(i - 1, 4, f.kv);
        link(0, 5, f.kp * f.h);
    }
    command(&mut a, &e, &row);
    let mut g = DMatrix::zeros(n, SIGNALS);
    command(&mut g, &e, &[f.kp, 0.0, 0.0]);
    let (c_zeta, d_zeta) = spacing_error(n, 0.0);
    LookAheadVehicle {
        a,
        g,
        links,
        s: signal_rows(n),
        c_zeta,
        d_zeta,
    }
}

/// PLOEG follower `i` (1-based): it integrates its command,
/// `u(k) = u(k−1) + dt/h (−u(k−1) + kp (gap − 2 − h v) + kd (v_p − v − h a) + û_p)`, with the
/// gap and the predecessor's speed `v_p` from the radar and only the predecessor's command
/// beaconed (held when lost). State `[y, v, a, u, held u_p]`; `ζ = y_{i−1} − y_i − h v_i`, the
/// time-headway spacing error.
pub fn ploeg(p: &Ploeg, dt: f64, tau: f64, i: usize) -> LookAheadVehicle {
    let plant = Plant::new(dt, tau);
    let e = plant.e();
    let n = 5;
    let w = dt / p.h;
    let mut a = DMatrix::zeros(n, n);
    plant.homogeneous(&mut a);
    a[(4, 4)] = 1.0;
    // u = u_prev + w (−u_prev + kp (y_p − y − h v) + kd (v_p − v − h a) + û_p).
    let row = [
        -w * p.kp,
        -w * (p.kp * p.h + p.kd),
        -w * p.kd * p.h,
        1.0 - w,
        w,
    ];
    command(&mut a, &e, &row);
    let mut g = DMatrix::zeros(n, SIGNALS);
    command(&mut g, &e, &[w * p.kp, w * p.kd, 0.0]);
    let mut b = DMatrix::zeros(n, 1);
    command(&mut b, &e, &[w]);
    b[(4, 0)] = 1.0;
    let mut cm = DMatrix::zeros(1, n);
    cm[(0, 4)] = -1.0;
    let mut d = DMatrix::zeros(1, SIGNALS);
    d[(0, 2)] = 1.0;
    let (c_zeta, d_zeta) = spacing_error(n, p.h);
    LookAheadVehicle {
        a,
        g,
        links: vec![Link {
            sender: i - 1,
            b,
            c: cm,
            d,
        }],
        s: signal_rows(n),
        c_zeta,
        d_zeta,
    }
}

/// CONSENSUS follower `i` (1-based), SUMO's `_consensus` on a straight road:
///
/// ```text
/// u(k) = [−b (v − v̂_0) + Σ_j K_ij (x̂_j − (y + dt v) − (i − j) h v̂_0) / Σ_j L_ij] / 1000
/// ```
///
/// over the vehicles it hears, `j ∈ {i−1, 0}` (the leader only for the first follower), in
/// the frame shifted by each vehicle's standstill distance (its predecessor's length and
/// SUMO's hard-coded 15 m). Nothing comes from the radar: every other vehicle's position and
/// speed are beaconed, time-stamped, and SUMO extrapolates a beacon to the time of actuation,
/// `x̂_j = x_b + (t_k + dt − t_b) v_b`, its own position by `dt v`. That extrapolation is
/// linear in a memory per link: `e`, the beacon's position extrapolated to the current step,
/// and `v̂`, its speed. When a beacon arrives, `e = y_j(k)` and `v̂ = v_j(k)`; else they are
/// held, and `x̂_j = e + dt v̂` either way; then `e(k+1) = e + dt v̂`. State `[y, v, a, u, e_p,
/// v̂_p(, e_0, v̂_0)]`. `ζ = y_{i−1} − y_i − h v_i`: the time-headway spacing error, which equals
/// the controller's own error (its desired gap `h v_0`) at equal speeds.
pub fn consensus(c: &Consensus, dt: f64, tau: f64, i: usize) -> LookAheadVehicle {
    let plant = Plant::new(dt, tau);
    let e = plant.e();
    let first = i == 1;
    let n = if first { 6 } else { 8 };
    let beta = c.b / 1000.0;
    let mut a = DMatrix::zeros(n, n);
    plant.homogeneous(&mut a);
    // The memories: `e(k+1) = e + dt v̂`, `v̂(k+1) = v̂` when nothing arrives.
    for m in (4..n).step_by(2) {
        a[(m, m)] = 1.0;
        a[(m, m + 1)] = dt;
        a[(m + 1, m + 1)] = 1.0;
    }
    let mut row = vec![0.0; n];
    let mut links = Vec::new();
    // A link's memory at `memory`, what the command takes from its `[x̂ − e, v̂ − held v̂]`.
    let mut link = |sender: usize, memory: usize, du: [f64; 2]| {
        let mut b = DMatrix::zeros(n, 2);
        command(&mut b, &e, &du);
        b[(memory, 0)] = 1.0;
        b[(memory, 1)] = dt;
        b[(memory + 1, 1)] = 1.0;
        let mut cm = DMatrix::zeros(2, n);
        cm[(0, memory)] = -1.0;
        cm[(1, memory + 1)] = -1.0;
        let mut d = DMatrix::zeros(2, SIGNALS);
        d[(0, 0)] = 1.0;
        d[(1, 1)] = 1.0;
        links.push(Link {
            sender,
            b,
            c: cm,
            d,
        });
    };
    if first {
        let w = c.k_first / 1000.0;
        row[0] = -w;
        row[1] = -beta - w * dt;
        row[4] = w;
        row[5] = beta + w * dt - w * c.h;
        link(0, 4, [row[4], row[5]]);
    } else {
        // Σ_j L_ij = 2: the predecessor and the leader.
        let (wp, w0) = (c.k_predecessor / 2000.0, c.k_leader / 2000.0);
        row[0] = -(wp + w0);
        row[1] = -beta - (wp + w0) * dt;
        row[4] = wp;
        row[5] = wp * dt;
        row[6] = w0;
        row[7] = beta + w0 * dt - (wp + w0 * i as f64) * c.h;
        link(i - 1, 4, [row[4], row[5]]);
        link(0, 6, [row[6], row[7]]);
    }
    command(&mut a, &e, &row);
    let (c_zeta, d_zeta) = spacing_error(n, c.h);
    LookAheadVehicle {
        a,
        g: DMatrix::zeros(n, SIGNALS),
        links,
        s: signal_rows(n),
        c_zeta,
        d_zeta,
    }
}

/// ACC follower: `u(k) = −(1/h)(v − v_p + λ(h v − (gap − 2)))`, the gap and the predecessor's
/// speed from the radar (SUMO's `_acc`; the cruise-control branch `min(cc, acc)` is the
/// nonlinearity the linear model leaves out, as the speed caps). No links. State `[y, v, a, u]`;
/// `ζ = y_{i−1} − y_i − h v_i` (the 2 m standstill gap is in the shift).
pub fn acc(c: &Acc, dt: f64, tau: f64) -> LookAheadVehicle {
    let plant = Plant::new(dt, tau);
    let e = plant.e();
    let n = 4;
    let mut a = DMatrix::zeros(n, n);
    plant.homogeneous(&mut a);
    let k = c.lambda / c.h;
    command(&mut a, &e, &[-k, -(1.0 / c.h + c.lambda), 0.0, 0.0]);
    let mut g = DMatrix::zeros(n, SIGNALS);
    command(&mut g, &e, &[k, 1.0 / c.h, 0.0]);
    let (c_zeta, d_zeta) = spacing_error(n, c.h);
    LookAheadVehicle {
        a,
        g,
        links: Vec::new(),
        s: signal_rows(n),
        c_zeta,
        d_zeta,
    }
}

#[cfg(test)]
mod tests;
