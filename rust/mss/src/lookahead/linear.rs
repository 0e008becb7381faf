//! The linear look-ahead controller of the information-flow-topology literature (Zheng, Li,
//! Wang, Cao and Li, "Stability and scalability of homogeneous vehicular platoon: study on the
//! influence of information flow topologies", IEEE T-ITS 17(1), 2016), on any set of
//! vehicles ahead (`uses`): predecessor-following, predecessor–leader, two-predecessor, or any
//! other. Follower `i` sums one term per vehicle `j` it hears,
//!
//! ```text
//! u_i(k) = Σ_{j ∈ uses} kp (ŷ_j − y_i − (i − j) h v_i) + kv (v̂_j − v_i) + ka (û_j − a_i)
//! ```
//!
//! with the same plant as Plexe's presets (the first-order engine lag, SUMO's Euler step:
//! [`super::plexe`]), its own acceleration on board, and `h = 0` a constant spacing (Zheng et
//! al.'s policy) or `h > 0` a time headway of `h` per vehicle between them. A beacon carries
//! `[y, v, u]`, `u` the command of the step before (Plexe's `useControllerAcceleration`). The
//! predecessor's gap and speed come from the radar (lossless, as in every Plexe preset), so
//! its link carries only its command; every other vehicle's position, speed and command cross
//! its link. Each link has its own compensation ([`Compensation`]): hold the last beacon,
//! extrapolate its position by its speed, or leave the vehicle's term out while its beacons
//! are lost.

use super::plexe::{command, signal_rows, spacing_error, Plant, SIGNALS};
use super::{Link, LookAheadVehicle};
use nalgebra::{DMatrix, Matrix3};

/// What a follower does with a link's lost beacon.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compensation {
    /// The last beacon's values (Plexe's default): `ŝ(k) = ŝ(k−1)`.
    Hold,
    /// The last beacon's position advanced by its speed each step, its speed and command held:
    /// `ŷ(k) = ŷ(k−1) + dt v̂(k−1)` (what SUMO's CONSENSUS does with a beacon's age). On the
    /// predecessor's link, which carries only a command, the same as `Hold`.
    Extrapolate,
    /// The vehicle's whole term left out of the sum while its beacon is lost (the radar's part
    /// of the predecessor's term stays): no memory.
    Zero,
}

impl Compensation {
    pub const NAMES: [&'static str; 3] = ["hold", "extrapolate", "zero"];

    pub fn name(&self) -> &'static str {
        match self {
            Compensation::Hold => "hold",
            Compensation::Extrapolate => "extrapolate",
            Compensation::Zero => "zero",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "hold" => Some(Compensation::Hold),
            "extrapolate" => Some(Compensation::Extrapolate),
            "zero" => Some(Compensation::Zero),
            _ => None,
        }
    }
}

/// The gains (module docs). The defaults are this project's: a loop that is mean-square
/// stable in predecessor-following, predecessor–leader and two-predecessor topologies at
/// 0.1 s steps with a 0.5 s engine lag, at every loss rate the shipped files use
/// (docs/lookahead.md, "The linear look-ahead controller").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linear {
    pub kp: f64,
    pub kv: f64,
    pub ka: f64,
    pub h: f64,
    /// The standstill distance beyond the vehicle's minimum gap [m]: the desired gap to the
    /// predecessor is `min_gap + d + h v` on the road (SUMO's radar gap). The model's frame is
    /// shifted by it, so it enters no equation here, only the co-simulation's placement and
    /// its spacing errors.
    pub d: f64,
}

impl Default for Linear {
    fn default() -> Self {
        Self {
            kp: 0.5,
            kv: 1.0,
            ka: 0.3,
            h: 0.0,
            d: 5.0,
        }
    }
}

/// Follower `i` (1-based) at step `dt` with engine lag `tau`, hearing `links` (sender, 0 the
/// leader, and compensation) in that order, which is its links' order. State `[y, v, a, u]`,
/// then each link's memory in order: `û` for the predecessor's, `[ŷ, v̂, û]` for another's
/// (none under [`Compensation::Zero`]). `ζ = y_{i−1} − y_i − h v_i`.
pub fn linear(
    l: &Linear,
    dt: f64,
    tau: f64,
    i: usize,
    links: &[(usize, Compensation)],
) -> LookAheadVehicle {
    let plant = Plant::new(dt, tau);
    let e = plant.e();
    let memory = |&(j, c): &(usize, Compensation)| match (c, j + 1 == i) {
        (Compensation::Zero, _) => 0,
        (_, true) => 1,
        (_, false) => SIGNALS,
    };
    let n = 4 + links.iter().map(memory).sum::<usize>();
    let mut a = DMatrix::zeros(n, n);
    plant.homogeneous(&mut a);
    // The command's coefficients on the own state (`row`) and on the radar's `s_{i−1}`.
    let mut row = vec![0.0; n];
    let mut radar = [0.0; SIGNALS];
    let mut out = Vec::with_capacity(links.len());
    let mut m = 4;
    for link in links {
        let (j, comp) = *link;
        let gap_h = (i - j) as f64 * l.h;
        // −O_j x: the own part of the term.
        let own = [l.kp, l.kp * gap_h + l.kv, l.ka];
        let k = [l.kp, l.kv, l.ka];
        let size = memory(link);
        if j + 1 == i {
            // Radar: the predecessor's position and speed, lossless.
            radar[0] += l.kp;
            radar[1] += l.kv;
            row[0] -= own[0];
            row[1] -= own[1];
            let mut b = DMatrix::zeros(n, 1);
            let mut c = DMatrix::zeros(1, n);
            let mut d = DMatrix::zeros(1, SIGNALS);
            command(&mut b, &e, &[l.ka]);
            d[(0, 2)] = 1.0;
            if comp == Compensation::Zero {
                // θ ka (u_{i−1} − a_i).
                c[(0, 2)] = -1.0;
            } else {
                // û ← û + θ (u_{i−1} − û); the command reads ka (û − a_i).
                row[2] -= l.ka;
                a[(m, m)] = 1.0;
                row[m] += l.ka;
                b[(m, 0)] = 1.0;
                c[(0, m)] = -1.0;
            }
            out.push(Link { sender: j, b, c, d });
        } else if comp == Compensation::Zero {
            // θ (K s_j − O x).
            let mut b = DMatrix::zeros(n, 1);
            command(&mut b, &e, &[1.0]);
            let mut c = DMatrix::zeros(1, n);
            for (col, o) in own.iter().enumerate() {
                c[(0, col)] = -o;
            }
            let d = DMatrix::from_row_slice(1, SIGNALS, &k);
            out.push(Link { sender: j, b, c, d });
        } else {
            // The memory holds ŝ(k−1); its prediction is π = P ŝ(k−1), and
            // ŝ(k) = π + θ (s_j − π): A's block is P, B = I, C = −P, D = I, and the command
            // reads K ŝ(k) − O x.
            let dt_x = if comp == Compensation::Extrapolate {
                dt
            } else {
                0.0
            };
            let p = Matrix3::new(1.0, dt_x, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
            for (col, o) in own.iter().enumerate() {
                row[col] -= o;
            }
            let mut b = DMatrix::zeros(n, SIGNALS);
            command(&mut b, &e, &k);
            let mut c = DMatrix::zeros(SIGNALS, n);
            for r in 0..SIGNALS {
                b[(m + r, r)] = 1.0;
                for q in 0..SIGNALS {
                    a[(m + r, m + q)] = p[(r, q)];
                    c[(r, m + q)] = -p[(r, q)];
                    row[m + q] += k[r] * p[(r, q)];
                }
            }
            out.push(Link {
                sender: j,
                b,
                c,
                d: DMatrix::identity(SIGNALS, SIGNALS),
            });
        }
        m += size;
    }
    command(&mut a, &e, &row);
    let mut g = DMatrix::zeros(n, SIGNALS);
    command(&mut g, &e, &radar);
    let (c_zeta, d_zeta) = spacing_error(n, l.h);
    LookAheadVehicle {
        a,
        g,
        links: out,
        s: signal_rows(n),
        c_zeta,
        d_zeta,
    }
}

#[cfg(test)]
mod tests;
