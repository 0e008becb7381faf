//! Markov-modulated (bursty) links: a finite-state chain `s(k)` behind the losses, and given
//! the state, each link's packet arrives with that state's probability, independently of the
//! other links. Gilbert–Elliott is the two-state case (state 0 good, state 1 bad).
//!
//! * per link (`shared = false`): every link has its own chain, the chains are independent;
//! * shared (`shared = true`): one chain drives every link, as a common interferer does.
//!
//! Chains start in their stationary distribution, so the marginal arrival rates hold from
//! step 0. [`MarkovChain::new`] is the one place where a transition matrix is validated.

use nalgebra::{DMatrix, DVector};

/// The most states a chain may have (the samplers keep a state in one byte).
pub const MAX_STATES: usize = 255;

/// Row sums may differ from 1 by this much (decimal input such as `0.1, 0.2, 0.7`).
pub const ROW_SUM_TOL: f64 = 1e-9;

/// Why a transition matrix is not an irreducible stochastic matrix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChainError {
    #[error("expected a non-empty square matrix, got {rows}x{cols}")]
    Shape { rows: usize, cols: usize },
    #[error("entry [{row}][{col}] = {value} is not a probability in [0, 1]")]
    Entry { row: usize, col: usize, value: f64 },
    #[error("row {row} sums to {sum}, not 1 (rows are Pr(next state | this state))")]
    RowSum { row: usize, sum: f64 },
    #[error("{states} states: at most {MAX_STATES} are supported")]
    TooManyStates { states: usize },
    #[error(
        "the chain is reducible: state {to} cannot be reached from state {from}, so it has no \
         unique stationary distribution to start from"
    )]
    Reducible { from: usize, to: usize },
}

/// A finite-state Markov chain with `p_ij = Pr(s(k+1) = j | s(k) = i)`.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkovChain {
    transition: DMatrix<f64>,
    stationary: DVector<f64>,
    /// Per state: the targets in sampling order with cumulative probabilities.
    cumulative: Vec<Vec<(usize, f64)>>,
    /// The initial draw's targets and cumulative stationary probabilities.
    initial: Vec<(usize, f64)>,
}

impl MarkovChain {
    /// Validates `transition` (row-stochastic, irreducible) and finds its stationary
    /// distribution `π' P = π'`.
    pub fn new(transition: DMatrix<f64>) -> Result<Self, ChainError> {
        let s = transition.nrows();
        if s == 0 || transition.ncols() != s {
            return Err(ChainError::Shape {
                rows: s,
                cols: transition.ncols(),
            });
        }
        if s > MAX_STATES {
            return Err(ChainError::TooManyStates { states: s });
        }
        for row in 0..s {
            for col in 0..s {
                let value = transition[(row, col)];
                if !(value.is_finite() && (0.0..=1.0).contains(&value)) {
                    return Err(ChainError::Entry { row, col, value });
                }
            }
            let sum: f64 = transition.row(row).iter().sum();
            if (sum - 1.0).abs() > ROW_SUM_TOL {
                return Err(ChainError::RowSum { row, sum });
            }
        }
        // Irreducible: every state reaches every other one along positive entries.
        for from in 0..s {
            let mut seen = vec![false; s];
            let mut stack = vec![from];
            seen[from] = true;
            while let Some(i) = stack.pop() {
                for j in 0..s {
                    if transition[(i, j)] > 0.0 && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
            if let Some(to) = seen.iter().position(|x| !x) {
                return Err(ChainError::Reducible { from, to });
            }
        }
        let stationary = stationary_distribution(&transition);
        // Sampling order: from state i, the states after i cyclically, i itself last, so a
        // two-state chain moves to the other state iff u < p_i,other (Gilbert–Elliott's rule).
        let order = |i: usize| (1..=s).map(move |d| (i + d) % s);
        let cumulative = (0..s)
            .map(|i| {
                let mut acc = 0.0;
                order(i)
                    .map(|j| {
                        acc += transition[(i, j)];
                        (j, acc)
                    })
                    .collect()
            })
            .collect();
        let mut acc = 0.0;
        let initial = order(0)
            .map(|j| {
                acc += stationary[j];
                (j, acc)
            })
            .collect();
        Ok(Self {
            transition,
            stationary,
            cumulative,
            initial,
        })
    }

    /// The Gilbert–Elliott chain: state 0 good, state 1 bad.
    pub fn gilbert_elliott(p_good_to_bad: f64, p_bad_to_good: f64) -> Result<Self, ChainError> {
        Self::new(DMatrix::from_row_slice(
            2,
            2,
            &[
                1.0 - p_good_to_bad,
                p_good_to_bad,
                p_bad_to_good,
                1.0 - p_bad_to_good,
            ],
        ))
    }

    pub fn states(&self) -> usize {
        self.transition.nrows()
    }

    /// `P`, with `p_ij = Pr(s(k+1) = j | s(k) = i)`.
    pub fn transition(&self) -> &DMatrix<f64> {
        &self.transition
    }

    /// `π`, the stationary distribution the chain starts in.
    pub fn stationary(&self) -> &DVector<f64> {
        &self.stationary
    }

    /// Mean time spent in state `i` per visit [steps].
    pub fn mean_sojourn(&self, i: usize) -> f64 {
        1.0 / (1.0 - self.transition[(i, i)])
    }

    /// The state after `from`, for a uniform `u` in `[0, 1)`.
    #[inline]
    pub fn next(&self, from: usize, u: f64) -> usize {
        pick(&self.cumulative[from], u, from)
    }

    /// The initial state for a uniform `u`: distributed as `π`.
    #[inline]
    pub fn initial(&self, u: f64) -> usize {
        pick(&self.initial, u, 0)
    }
}

#[inline]
fn pick(table: &[(usize, f64)], u: f64, last: usize) -> usize {
    for &(j, c) in &table[..table.len() - 1] {
        if u < c {
            return j;
        }
    }
    // Round-off in the cumulative sum: the last target takes the rest.
    table.last().map_or(last, |&(j, _)| j)
}

/// `π' P = π'`, `Σ π = 1`: closed form for two states, else a linear solve with one balance
/// equation replaced by the normalisation (unique for an irreducible chain).
fn stationary_distribution(p: &DMatrix<f64>) -> DVector<f64> {
    let s = p.nrows();
    if s == 1 {
        return DVector::from_element(1, 1.0);
    }
    if s == 2 {
        let (a, b) = (p[(0, 1)], p[(1, 0)]);
        let bad = a / (a + b);
        return DVector::from_vec(vec![1.0 - bad, bad]);
    }
    let mut m = p.transpose() - DMatrix::identity(s, s);
    let mut rhs = DVector::zeros(s);
    for j in 0..s {
        m[(s - 1, j)] = 1.0;
    }
    rhs[s - 1] = 1.0;
    let pi = m
        .lu()
        .solve(&rhs)
        .unwrap_or_else(|| DVector::from_element(s, 1.0 / s as f64));
    let pi = pi.map(|x| x.max(0.0));
    let total = pi.sum();
    pi / total
}

/// The chains behind the links of a platoon and the arrival probabilities per state.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkovLinks {
    /// One chain per link (independent chains), or one chain for every link (`shared`).
    pub chains: Vec<MarkovChain>,
    pub shared: bool,
    /// `arrival[link][state]`: the arrival probability of the link in that state.
    pub arrival: Vec<Vec<f64>>,
}

impl MarkovLinks {
    pub fn links(&self) -> usize {
        self.arrival.len()
    }

    /// The chains of the first `links` links, in the same order: those of a platoon's leading
    /// followers (a prefix of the platoon has a prefix of its links).
    pub fn prefix(&self, links: usize) -> Self {
        let links = links.min(self.links());
        Self {
            chains: match self.shared {
                true => self.chains.clone(),
                false => self.chains[..links].to_vec(),
            },
            shared: self.shared,
            arrival: self.arrival[..links].to_vec(),
        }
    }

    /// The chain that drives `link`.
    pub fn chain_of(&self, link: usize) -> &MarkovChain {
        &self.chains[if self.shared { 0 } else { link }]
    }

    /// The stationary arrival rate `p_i = Σ_s π_s a_i(s)` of `link`.
    pub fn marginal(&self, link: usize) -> f64 {
        let pi = self.chain_of(link).stationary();
        pi.iter().zip(&self.arrival[link]).map(|(p, a)| p * a).sum()
    }

    /// The stationary covariance of `Θ(k)` (one step, marginally): `p_i (1 - p_i)` on the
    /// diagonal; for a shared chain `Σ_s π_s a_i(s) a_j(s) - p_i p_j` off it (independent
    /// chains are uncorrelated).
    pub fn marginal_covariance(&self) -> crate::Covariance {
        let n = self.links();
        let p: Vec<f64> = (0..n).map(|i| self.marginal(i)).collect();
        let diag = p.iter().map(|x| x * (1.0 - x)).collect();
        if self.shared {
            crate::Covariance::SharedChain {
                diag,
                pi: self.chains[0].stationary().iter().copied().collect(),
                arrival: self.arrival.clone(),
                p,
            }
        } else {
            crate::Covariance::Diagonal(diag)
        }
    }

    /// Whether every link's arrival probability is the same in all states: then `θ` is
    /// Bernoulli and independent in time, whatever the chain does.
    pub fn is_memoryless(&self) -> bool {
        self.arrival
            .iter()
            .all(|a| a.iter().all(|x| x.to_bits() == a[0].to_bits()))
    }
}
