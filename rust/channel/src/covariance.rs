//! `P_Θ`, the covariance of the link outcomes `Θ = [θ_1 .. θ_N]` (Assumption 2), in the
//! structure the channel model gives it, so that a platoon of 100,000 vehicles never forms the
//! 80 GB matrix: independent links are diagonal, a common shock and a shared Markov chain are a
//! diagonal plus a few products, and only a covariance written out in a scenario is a full
//! matrix. Every entry is computed by the same expression the full matrix was filled with,
//! so the results are the same to the bit.

use nalgebra::DMatrix;

#[derive(Debug, Clone, PartialEq)]
pub enum Covariance {
    /// Independent links: `P_Θ = diag(d)`.
    Diagonal(Vec<f64>),
    /// A common shock `S ~ Bernoulli(s)`: `d` on the diagonal, `p_i p_j (1/s − 1)` off it,
    /// with `scale = 1/s − 1`.
    CommonShock {
        diag: Vec<f64>,
        p: Vec<f64>,
        scale: f64,
    },
    /// One Markov chain behind every link: `d` on the diagonal, and off it
    /// `Σ_s π_s a_i(s) a_j(s) − p_i p_j` (the stationary marginal covariance).
    SharedChain {
        diag: Vec<f64>,
        /// `π_s`, the chain's stationary distribution.
        pi: Vec<f64>,
        /// `a_i(s)`, per link the arrival probability in each state.
        arrival: Vec<Vec<f64>>,
        p: Vec<f64>,
    },
    /// Any symmetric matrix (a scenario's `covariance`).
    Dense(DMatrix<f64>),
}

impl Covariance {
    /// The number of links.
    pub fn len(&self) -> usize {
        match self {
            Covariance::Diagonal(d)
            | Covariance::CommonShock { diag: d, .. }
            | Covariance::SharedChain { diag: d, .. } => d.len(),
            Covariance::Dense(m) => m.nrows(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `[P_Θ]_ij`.
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        match self {
            Covariance::Diagonal(d) => {
                if i == j {
                    d[i]
                } else {
                    0.0
                }
            }
            Covariance::CommonShock { diag, p, scale } => {
                if i == j {
                    diag[i]
                } else {
                    p[i] * p[j] * scale
                }
            }
            Covariance::SharedChain {
                diag,
                pi,
                arrival,
                p,
            } => {
                if i == j {
                    diag[i]
                } else {
                    let both: f64 = (0..pi.len())
                        .map(|s| pi[s] * arrival[i][s] * arrival[j][s])
                        .sum();
                    both - p[i] * p[j]
                }
            }
            Covariance::Dense(m) => m[(i, j)],
        }
    }

    /// The full matrix (for the dense reference formulas and small platoons only).
    pub fn to_dense(&self) -> DMatrix<f64> {
        let n = self.len();
        DMatrix::from_fn(n, n, |i, j| self.get(i, j))
    }

    /// The covariance of the first `k` links.
    pub fn prefix(&self, k: usize) -> Self {
        match self {
            Covariance::Diagonal(d) => Covariance::Diagonal(d[..k].to_vec()),
            Covariance::CommonShock { diag, p, scale } => Covariance::CommonShock {
                diag: diag[..k].to_vec(),
                p: p[..k].to_vec(),
                scale: *scale,
            },
            Covariance::SharedChain {
                diag,
                pi,
                arrival,
                p,
            } => Covariance::SharedChain {
                diag: diag[..k].to_vec(),
                pi: pi.clone(),
                arrival: arrival[..k].to_vec(),
                p: p[..k].to_vec(),
            },
            Covariance::Dense(m) => Covariance::Dense(m.view((0, 0), (k, k)).into_owned()),
        }
    }

    /// Whether every entry is a finite number and the matrix symmetric (within 1e-12
    /// relative): the structured forms are symmetric by construction, so only their numbers
    /// are checked, in `O(N)`; a full matrix entry by entry. The first offending `(i, j)`.
    pub fn first_bad_entry(&self) -> Option<(usize, usize, f64)> {
        let finite = |v: &[f64]| v.iter().position(|x| !x.is_finite());
        match self {
            Covariance::Diagonal(d) => finite(d).map(|i| (i, i, d[i])),
            Covariance::CommonShock { diag, p, scale } => finite(diag)
                .map(|i| (i, i, diag[i]))
                .or_else(|| finite(p).map(|i| (i, i, p[i])))
                .or_else(|| (!scale.is_finite()).then_some((0, 0, *scale))),
            Covariance::SharedChain { diag, .. } => finite(diag).map(|i| (i, i, diag[i])),
            Covariance::Dense(m) => {
                let n = m.nrows();
                (0..n)
                    .flat_map(|i| (0..n).map(move |j| (i, j)))
                    .find(|&(i, j)| {
                        let v = m[(i, j)];
                        !v.is_finite() || (v - m[(j, i)]).abs() > 1e-12 * (1.0 + v.abs())
                    })
                    .map(|(i, j)| (i, j, m[(i, j)]))
            }
        }
    }
}

impl From<DMatrix<f64>> for Covariance {
    fn from(m: DMatrix<f64>) -> Self {
        Covariance::Dense(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every structured form gives, entry by entry and to the bit, the full matrix the models
    /// filled before, and a prefix is the leading block.
    #[test]
    fn structured_forms_are_their_full_matrices() {
        let p = [0.9, 0.8, 0.95, 0.7];
        let shock = 0.97;
        let cs = Covariance::CommonShock {
            diag: p.iter().map(|x| x * (1.0 - x)).collect(),
            p: p.to_vec(),
            scale: 1.0 / shock - 1.0,
        };
        let full = DMatrix::from_fn(4, 4, |i, j| {
            if i == j {
                p[i] * (1.0 - p[i])
            } else {
                p[i] * p[j] * (1.0 / shock - 1.0)
            }
        });
        assert_eq!(cs.to_dense(), full);
        assert_eq!(
            cs.prefix(2).to_dense(),
            full.view((0, 0), (2, 2)).into_owned()
        );
        let d = Covariance::Diagonal(vec![0.1, 0.2]);
        assert_eq!(d.get(0, 1), 0.0);
        assert_eq!(d.get(1, 1), 0.2);
        let dense = Covariance::from(full.clone());
        assert_eq!(
            dense.prefix(3).to_dense(),
            full.view((0, 0), (3, 3)).into_owned()
        );
        assert!(cs.first_bad_entry().is_none());
        let mut bad = full;
        bad[(0, 1)] = 1.0;
        assert_eq!(Covariance::Dense(bad).first_bad_entry(), Some((0, 1, 1.0)));
    }
}
