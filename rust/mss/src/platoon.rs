//! The platoon of Lemma 1 (`lema_ss`): heterogeneous vehicles `F_1..F_N` in a
//! predecessor-following cascade, with channel statistics `p_i` and `P_Θ`.
//!
//! The platoon matrices are never formed in the product: every result is computed from
//! per-vehicle terms (`α_i`, `β_i`, ...) and per-pair blocks. [`crate::dense`] forms them, for
//! the tests and the benchmarks that check the structured path against the paper's formulas.

use crate::vehicle::VehicleModel;
use nalgebra::{DMatrix, DVector, RowDVector};
use platoon_channel::{Covariance, MarkovLinks};
use std::collections::HashMap;

/// Why a set of vehicles and channel statistics is not a platoon.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlatoonError {
    #[error("a platoon needs at least one follower")]
    Empty,
    #[error("{expected} vehicles but {got} arrival probabilities")]
    ProbabilityCount { expected: usize, got: usize },
    #[error("p of vehicle {vehicle} must be in (0, 1], got {p}")]
    Probability { vehicle: usize, p: f64 },
    #[error("P_Theta must be {n}x{n}, got {rows}x{cols}")]
    CovarianceShape { n: usize, rows: usize, cols: usize },
    #[error("P_Theta[{i}][{j}] = {value} is not a finite number or not symmetric")]
    CovarianceEntry { i: usize, j: usize, value: f64 },
    #[error("{expected} vehicles but Markov chains for {got} links")]
    ChainCount { expected: usize, got: usize },
    #[error("vehicle {vehicle}'s loop has no equilibrium at a constant speed (it cannot follow a predecessor at constant speed with zero tracking error even with perfect links), so it cannot start cruising")]
    NoCruise { vehicle: usize },
}

/// Per-vehicle terms that every structured computation uses.
#[derive(Debug, Clone)]
pub struct VehicleTerms {
    /// `α_i = A_i + p_i B_i C_vi`.
    pub alpha: DMatrix<f64>,
    /// `β_i = p_i B_i D_vi`, so that `γ_i = β_i C_y,i-1` (Lemma 1).
    pub beta: DVector<f64>,
    /// `B_i C_vi`, the channel's state feedback.
    pub bcv: DMatrix<f64>,
    /// `B_i D_vi`.
    pub bdv: DVector<f64>,
}

/// A platoon: `N` followers, the leader is vehicle 0.
#[derive(Debug, Clone)]
pub struct Platoon {
    vehicles: Vec<VehicleModel>,
    p: Vec<f64>,
    p_theta: Covariance,
    terms: Vec<VehicleTerms>,
    /// Vehicles with the same id have identical `F_i`, `p_i` and `[P_Θ]_ii`, so per-vehicle
    /// results can be shared (long homogeneous platoons cost one vehicle).
    model_id: Vec<usize>,
    n_models: usize,
    /// Bursty links: the chains behind the losses. `p` and `P_Θ` are then their stationary
    /// marginals, and every result is computed for the Markov jump linear system
    /// ([`crate::markov`]).
    markov: Option<MarkovLinks>,
    /// The deterministic initial state `x_i(0)` of every follower; `None`: all zero (the
    /// platoon at rest, the paper's start).
    initial: Option<Vec<DVector<f64>>>,
}

impl Platoon {
    /// `vehicles[i-1]` is `F_i`, `p[i-1]` the arrival probability of the link from `i-1` to
    /// `i`, and `p_theta` the covariance `P_Θ` of `Θ = [θ_1 .. θ_N]` (Assumption 2).
    pub fn new(
        vehicles: Vec<VehicleModel>,
        p: Vec<f64>,
        p_theta: impl Into<Covariance>,
    ) -> Result<Self, PlatoonError> {
        let p_theta = p_theta.into();
        let n = vehicles.len();
        if n == 0 {
            return Err(PlatoonError::Empty);
        }
        if p.len() != n {
            return Err(PlatoonError::ProbabilityCount {
                expected: n,
                got: p.len(),
            });
        }
        for (i, pi) in p.iter().enumerate() {
            if !(pi.is_finite() && *pi > 0.0 && *pi <= 1.0) {
                return Err(PlatoonError::Probability {
                    vehicle: i + 1,
                    p: *pi,
                });
            }
        }
        let (rows, cols) = match &p_theta {
            Covariance::Dense(m) => (m.nrows(), m.ncols()),
            other => (other.len(), other.len()),
        };
        if rows != n || cols != n {
            return Err(PlatoonError::CovarianceShape { n, rows, cols });
        }
        if let Some((i, j, value)) = p_theta.first_bad_entry() {
            return Err(PlatoonError::CovarianceEntry { i, j, value });
        }
        let terms = vehicles
            .iter()
            .zip(&p)
            .map(|(f, &pi)| VehicleTerms {
                alpha: f.alpha(pi),
                beta: f.beta(pi),
                bcv: &f.b * &f.c_v,
                bdv: &f.b * &f.d_v,
            })
            .collect();
        let mut ids: HashMap<Vec<u64>, usize> = HashMap::new();
        let mut model_id = Vec::with_capacity(n);
        for (i, f) in vehicles.iter().enumerate() {
            let key = model_key(f, p[i], p_theta.get(i, i));
            let next = ids.len();
            model_id.push(*ids.entry(key).or_insert(next));
        }
        let n_models = ids.len();
        Ok(Self {
            vehicles,
            p,
            p_theta,
            terms,
            model_id,
            n_models,
            markov: None,
            initial: None,
        })
    }

    /// The platoon over Markov-modulated links: `p` and `P_Θ` are the chains' stationary
    /// marginals ([`MarkovLinks::marginal`], [`MarkovLinks::marginal_covariance`]).
    pub fn markov(vehicles: Vec<VehicleModel>, links: MarkovLinks) -> Result<Self, PlatoonError> {
        if links.links() != vehicles.len() {
            return Err(PlatoonError::ChainCount {
                expected: vehicles.len(),
                got: links.links(),
            });
        }
        let p = (0..links.links()).map(|i| links.marginal(i)).collect();
        let mut out = Self::new(vehicles, p, links.marginal_covariance())?;
        out.markov = Some(links);
        Ok(out)
    }

    /// The Markov chains behind the links, if the losses are bursty.
    pub fn markov_links(&self) -> Option<&MarkovLinks> {
        self.markov.as_ref()
    }

    /// The same platoon with losses independent in time at the same marginal rates and
    /// correlation (the paper's Assumption 2): what the verdict would be without bursts.
    pub fn independent_in_time(&self) -> Self {
        let mut out = self.clone();
        out.markov = None;
        out
    }

    /// Independent channels: `P_Θ = diag(p_i (1 - p_i))` (Assumption 4).
    pub fn independent(vehicles: Vec<VehicleModel>, p: Vec<f64>) -> Result<Self, PlatoonError> {
        let d = Covariance::Diagonal(p.iter().map(|x| x * (1.0 - x)).collect());
        Self::new(vehicles, p, d)
    }

    /// The first `k` followers alone: their moments are those they have in the whole platoon,
    /// since a vehicle's tracking error depends only on the vehicles and links ahead of it.
    pub fn prefix(&self, k: usize) -> Self {
        let k = k.clamp(1, self.len());
        let mut out = self.prefix_models(k);
        out.initial = self.initial.as_ref().map(|x| x[..k].to_vec());
        out
    }

    fn prefix_models(&self, k: usize) -> Self {
        let vehicles = self.vehicles[..k].to_vec();
        match &self.markov {
            Some(links) => {
                let links = MarkovLinks {
                    chains: if links.shared {
                        links.chains.clone()
                    } else {
                        links.chains[..k].to_vec()
                    },
                    shared: links.shared,
                    arrival: links.arrival[..k].to_vec(),
                };
                Self::markov(vehicles, links).expect("a prefix of a valid platoon")
            }
            None => Self::new(vehicles, self.p[..k].to_vec(), self.p_theta.prefix(k))
                .expect("a prefix of a valid platoon"),
        }
    }

    /// The same platoon formed in motion: every follower starts at the ideal loop's cruise
    /// equilibrium ([`VehicleModel::cruise_state`]) behind a leader at `y_0(k) = s k` from
    /// `y_0(0) = 0` (`s = v Ts`, the leader's initial displacement per step), each behind its
    /// predecessor's equilibrium position. Lemma 2 then starts from this deterministic state:
    /// the mean at `x̄`, the covariance at zero.
    pub fn cruising(mut self, s: f64) -> Result<Self, PlatoonError> {
        let mut c = 0.0;
        let mut states = Vec::with_capacity(self.len());
        for (i, f) in self.vehicles.iter().enumerate() {
            let x = f
                .cruise_state(c, s)
                .ok_or(PlatoonError::NoCruise { vehicle: i + 1 })?;
            c = f.c_y.dot(&x.transpose());
            states.push(x);
        }
        self.initial = Some(states);
        Ok(self)
    }

    /// `x_i(0)` of follower `i` (0-based): zero at rest, the cruise equilibrium for a platoon
    /// formed in motion ([`Self::cruising`]).
    pub fn initial_state(&self, i: usize) -> DVector<f64> {
        match &self.initial {
            Some(x) => x[i].clone(),
            None => DVector::zeros(self.vehicles[i].n_x()),
        }
    }

    /// Whether the platoon starts away from rest ([`Self::cruising`]).
    pub fn starts_cruising(&self) -> bool {
        self.initial.is_some()
    }

    /// Number of followers `N`.
    pub fn len(&self) -> usize {
        self.vehicles.len()
    }

    pub fn is_empty(&self) -> bool {
        self.vehicles.is_empty()
    }

    pub fn vehicle(&self, i: usize) -> &VehicleModel {
        &self.vehicles[i]
    }

    pub fn vehicles(&self) -> &[VehicleModel] {
        &self.vehicles
    }

    pub fn terms(&self, i: usize) -> &VehicleTerms {
        &self.terms[i]
    }

    pub fn p(&self) -> &[f64] {
        &self.p
    }

    /// `P_Θ`, in the structure of its channel model (`[P_Θ]_ij` is `p_theta().get(i, j)`).
    pub fn p_theta(&self) -> &Covariance {
        &self.p_theta
    }

    pub fn model_id(&self, i: usize) -> usize {
        self.model_id[i]
    }

    pub fn n_models(&self) -> usize {
        self.n_models
    }

    /// `C_y` of the predecessor of vehicle `i` (0-based), `None` for the first follower,
    /// whose predecessor is the deterministic leader.
    pub fn c_y_prev(&self, i: usize) -> Option<&RowDVector<f64>> {
        (i > 0).then(|| &self.vehicles[i - 1].c_y)
    }
}

fn model_key(f: &VehicleModel, p: f64, p_theta_ii: f64) -> Vec<u64> {
    let mut key = vec![
        f.n_x() as u64,
        f.n_v() as u64,
        p.to_bits(),
        p_theta_ii.to_bits(),
    ];
    let mats: [&[f64]; 7] = [
        f.a.as_slice(),
        f.b.as_slice(),
        f.c_y.as_slice(),
        f.c_zeta.as_slice(),
        f.c_v.as_slice(),
        std::slice::from_ref(&f.d_zeta),
        f.d_v.as_slice(),
    ];
    for m in mats {
        key.extend(m.iter().map(|x| x.to_bits()));
    }
    key
}
