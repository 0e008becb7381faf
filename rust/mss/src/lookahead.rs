//! Look-ahead topologies (issue 35; docs/lookahead.md): a follower hears several vehicles ahead
//! of it, each over a lossy link of its own, and may also measure its predecessor on board
//! (radar: lossless). The paper's predecessor-following loop is the special case of one link,
//! from the predecessor, carrying its position.
//!
//! Follower `i` (1-based; the leader is 0) has state `x_i` and exposes the signals
//! `s_i = S_i x_i` (position, speed, acceleration, its last command: whatever the controllers
//! behind it use). The leader's signals `s_0(k)` are given. With `L(i)` the links into `i`,
//! `θ_ℓ(k)` link `ℓ`'s outcome and `snd(ℓ) < i` its sender,
//!
//! ```text
//! x_i(k+1) = A_i x_i + G_i s_{i-1}(k) + Σ_{ℓ∈L(i)} θ_ℓ(k) B_ℓ (C_ℓ x_i + D_ℓ s_snd(ℓ)(k))
//! ζ_i(k)   = C_ζi x_i + D_ζi s_{i-1}(k)
//! ```
//!
//! The paper's `F_i` (Lemma 1, `lema_ss`) is `G_i = 0`, one link from `i-1` with
//! `(B, C, D) = (B_i, C_vi, D_vi)`, and `S = C_y` ([`LookAheadVehicle::from_paper`]). The
//! compensation of each link (hold, zero, extrapolate) is in `A_i`, `B_ℓ`, `C_ℓ`: a held value
//! is a memory state, as in Lemma 1. Signals must be state outputs (no feedthrough of the
//! outcomes), which they are when the command a beacon carries is the one stored at the last
//! step, as Plexe's is.
//!
//! The links' outcomes are Bernoulli with means `p_ℓ` and covariance `Σ_Θ` over all links,
//! independent in time. The whole platoon is then
//! `X(k+1) = M(θ) X + U(θ) s_0(k)`, `M(θ) = M̄ + Σ_ℓ (θ_ℓ - p_ℓ) 𝔅_ℓ`, and since every sender
//! is ahead of its receiver, `M(θ)` is block lower triangular whatever the topology. Hence
//! ([`conditions`]): the mean converges iff every `ρ(α_i) < 1`, `α_i = A_i + Σ_{ℓ∈L(i)} p_ℓ
//! B_ℓ C_ℓ`; and the second moment iff every
//! `ρ(α_i ⊗ α_i + Σ_{ℓ,m∈L(i)} [Σ_Θ]_{ℓm} (B_m C_m) ⊗ (B_ℓ C_ℓ)) < 1`, the analogue of
//! Theorem 2 with the joint outcome covariance of the vehicle's own links (NOTES.md's
//! block-triangular argument: the pair blocks are dominated by their diagonal ones, as the
//! property tests check against [`Dense`]).

pub mod linear;
pub mod markov;
pub mod moments;
pub mod plexe;
pub mod steady;
pub mod string;

use crate::spectral::{spectral_radius, NoConvergence};
use nalgebra::{DMatrix, DVector, RowDVector};
pub use platoon_channel::Covariance;

/// A lossy link into a follower: from the leader (`sender = 0`) or follower `sender`.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    pub sender: usize,
    /// `B_ℓ`: `n_x × n_v`.
    pub b: DMatrix<f64>,
    /// `C_ℓ`: `n_v × n_x`.
    pub c: DMatrix<f64>,
    /// `D_ℓ`: `n_v × n_s` of the sender.
    pub d: DMatrix<f64>,
}

/// One follower's loop with its links (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct LookAheadVehicle {
    pub a: DMatrix<f64>,
    /// `G_i`: the lossless on-board measurement of the predecessor, `n_x × n_s` of `i-1`.
    pub g: DMatrix<f64>,
    pub links: Vec<Link>,
    /// `S_i`: the signals the vehicle sends, `n_s × n_x`.
    pub s: DMatrix<f64>,
    pub c_zeta: RowDVector<f64>,
    /// `n_s` of `i-1`.
    pub d_zeta: RowDVector<f64>,
}

impl LookAheadVehicle {
    /// The paper's `F_i` (Lemma 1): one link from the predecessor carrying its position.
    pub fn from_paper(f: &crate::VehicleModel, predecessor: usize) -> Self {
        let n = f.n_x();
        Self {
            a: f.a.clone(),
            g: DMatrix::zeros(n, 1),
            links: vec![Link {
                sender: predecessor,
                b: f.b.clone(),
                c: f.c_v.clone(),
                d: DMatrix::from_column_slice(f.d_v.len(), 1, f.d_v.as_slice()),
            }],
            s: DMatrix::from_row_slice(1, n, f.c_y.as_slice()),
            c_zeta: f.c_zeta.clone(),
            d_zeta: RowDVector::from_element(1, f.d_zeta),
        }
    }

    pub fn n_x(&self) -> usize {
        self.a.nrows()
    }

    /// One step of follower `i`'s loop (1-based; module docs' equation):
    /// `x_i(k+1) = A x + G s_{i−1} + Σ_ℓ θ_ℓ B_ℓ (C_ℓ x + D_ℓ s_snd(ℓ))`, with `signals[j]` the
    /// signals of vehicle `j` (0 the leader) at step `k` and `arrived(b)` the outcome of the
    /// vehicle's `b`-th link. The co-simulation steps a follower with it from SUMO's state;
    /// the Monte-Carlo engine runs the same equation over many runs at once.
    pub fn step(
        &self,
        i: usize,
        x: &DVector<f64>,
        signals: &[DVector<f64>],
        arrived: impl Fn(usize) -> bool,
    ) -> DVector<f64> {
        let mut next = &self.a * x + &self.g * &signals[i - 1];
        for (b, link) in self.links.iter().enumerate() {
            if arrived(b) {
                next += &link.b * (&link.c * x + &link.d * &signals[link.sender]);
            }
        }
        next
    }
}

/// A look-ahead platoon: its followers, the leader's signal count, and the links' outcome
/// statistics over every link, in the order of the vehicles and of each vehicle's links.
#[derive(Debug, Clone)]
pub struct LookAheadPlatoon {
    pub leader_signals: usize,
    pub vehicles: Vec<LookAheadVehicle>,
    /// `p_ℓ`, every link.
    pub p: Vec<f64>,
    /// `Σ_Θ = Cov(θ)`, every link, in the channel model's structure (never a full matrix of
    /// every link unless a file gives one).
    pub cov: Covariance,
    /// Where each follower's links start among all links (and the total, last).
    first_link: Vec<usize>,
}

/// Why a look-ahead platoon is not well formed; each names the vehicle (1-based) and link.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LookAheadError {
    #[error("vehicle {vehicle}, link {link}: it hears vehicle {sender}, which is not ahead of it (0 is the leader, 1..{vehicle} are ahead)")]
    NotAhead {
        vehicle: usize,
        link: usize,
        sender: usize,
    },
    #[error("vehicle {vehicle}: {what} is {got:?}, expected {want:?}")]
    Shape {
        vehicle: usize,
        what: String,
        got: (usize, usize),
        want: (usize, usize),
    },
    #[error("the outcomes' covariance is not symmetric positive semidefinite (least eigenvalue {least:e})")]
    NotCovariance { least: f64 },
    #[error("{what}: {got} entries for {links} links")]
    Links {
        what: &'static str,
        got: usize,
        links: usize,
    },
}

impl LookAheadPlatoon {
    pub fn new(
        leader_signals: usize,
        vehicles: Vec<LookAheadVehicle>,
        p: Vec<f64>,
        cov: impl Into<Covariance>,
    ) -> Result<Self, LookAheadError> {
        let cov = cov.into();
        let signals = |j: usize| {
            if j == 0 {
                leader_signals
            } else {
                vehicles[j - 1].s.nrows()
            }
        };
        let shape = |m: &DMatrix<f64>| (m.nrows(), m.ncols());
        for (i0, v) in vehicles.iter().enumerate() {
            let (i, n) = (i0 + 1, v.n_x());
            let check = |what: String, got: (usize, usize), want: (usize, usize)| {
                if got == want {
                    Ok(())
                } else {
                    Err(LookAheadError::Shape {
                        vehicle: i,
                        what,
                        got,
                        want,
                    })
                }
            };
            check("A".into(), shape(&v.a), (n, n))?;
            check("G".into(), shape(&v.g), (n, signals(i - 1)))?;
            check("S".into(), shape(&v.s), (v.s.nrows(), n))?;
            check("C_ζ".into(), (1, v.c_zeta.len()), (1, n))?;
            check("D_ζ".into(), (1, v.d_zeta.len()), (1, signals(i - 1)))?;
            for (l, link) in v.links.iter().enumerate() {
                if link.sender >= i {
                    return Err(LookAheadError::NotAhead {
                        vehicle: i,
                        link: l,
                        sender: link.sender,
                    });
                }
                let nv = link.b.ncols();
                check(format!("link {l}'s B"), shape(&link.b), (n, nv))?;
                check(format!("link {l}'s C"), shape(&link.c), (nv, n))?;
                check(
                    format!("link {l}'s D"),
                    shape(&link.d),
                    (nv, signals(link.sender)),
                )?;
            }
        }
        let links: usize = vehicles.iter().map(|v| v.links.len()).sum();
        if p.len() != links {
            return Err(LookAheadError::Links {
                what: "p",
                got: p.len(),
                links,
            });
        }
        if cov.len() != links {
            return Err(LookAheadError::Links {
                what: "the outcome covariance",
                got: cov.len(),
                links,
            });
        }
        // A covariance: symmetric and positive semidefinite, to the round-off of its entries.
        // The structured forms are so by construction (their numbers checked by the scenario);
        // a matrix written out is checked whole.
        if let Some((_, _, bad)) = cov.first_bad_entry() {
            return Err(LookAheadError::NotCovariance { least: bad });
        }
        if let Covariance::Dense(m) = &cov {
            let scale = m.amax().max(f64::MIN_POSITIVE);
            let least = match links {
                0 => 0.0,
                _ => nalgebra::SymmetricEigen::new(m.clone()).eigenvalues.min(),
            };
            if least < -1e-12 * scale {
                return Err(LookAheadError::NotCovariance { least });
            }
        }
        let first_link = first_links(&vehicles);
        Ok(Self {
            leader_signals,
            vehicles,
            p,
            cov,
            first_link,
        })
    }

    /// The first `k` followers, with their links' statistics: exact for them, since nothing
    /// behind a vehicle reaches it.
    pub fn prefix(&self, k: usize) -> Self {
        let k = k.min(self.vehicles.len());
        let links = self.first_link[k];
        Self {
            leader_signals: self.leader_signals,
            vehicles: self.vehicles[..k].to_vec(),
            p: self.p[..links].to_vec(),
            cov: self.cov.prefix(links),
            first_link: self.first_link[..=k].to_vec(),
        }
    }

    /// The indices of follower `i`'s links (0-based `i`) among all links.
    pub fn links_of(&self, i: usize) -> std::ops::Range<usize> {
        self.first_link[i]..self.first_link[i + 1]
    }

    /// Follower `i`'s radii (0-based `i`).
    pub fn vehicle_radii(&self, i: usize) -> Result<Radii, NoConvergence> {
        Ok(Radii {
            mean: radius(&self.alpha(i))?,
            second_moment: self.second_moment_radius(i)?,
        })
    }

    /// Whether follower `i` has follower `j`'s loop (`A`, and each link's `B` and `C`; whom a
    /// link hears does not enter the radii), links' rates and joint outcome covariance: then
    /// its radii are `j`'s. (Comparing the senders too made every follower of a look-ahead
    /// platoon differ from the one before it: `N` eigenvalue problems.)
    fn same_as(&self, i: usize, j: usize) -> bool {
        let (a, b) = (self.links_of(i), self.links_of(j));
        self.same_loop(i, j)
            && self.p[a.clone()] == self.p[b.clone()]
            && a.clone().all(|l| {
                a.clone()
                    .zip(b.clone())
                    .all(|(m, lb)| self.cov.get(l, m) == self.cov.get(l - a.start + b.start, lb))
            })
    }

    /// Whether followers `i` and `j` have the same own loop: `A`, and each link's `B` and `C`
    /// in order (whom the links hear, and what of the sender they read, `D`, may differ).
    fn same_loop(&self, i: usize, j: usize) -> bool {
        let (vi, vj) = (&self.vehicles[i], &self.vehicles[j]);
        vi.a == vj.a
            && vi.links.len() == vj.links.len()
            && vi
                .links
                .iter()
                .zip(&vj.links)
                .all(|(x, y)| x.b == y.b && x.c == y.c)
    }

    /// Every follower's state at zero: a platoon at rest.
    pub fn zero_states(&self) -> Vec<DVector<f64>> {
        self.vehicles
            .iter()
            .map(|v| DVector::zeros(v.n_x()))
            .collect()
    }

    /// `α_i = A_i + Σ_{ℓ∈L(i)} p_ℓ B_ℓ C_ℓ` (0-based `i`).
    pub fn alpha(&self, i: usize) -> DMatrix<f64> {
        let v = &self.vehicles[i];
        let mut a = v.a.clone();
        for (link, l) in v.links.iter().zip(self.links_of(i)) {
            a += self.p[l] * &link.b * &link.c;
        }
        a
    }
}

/// Per follower: `ρ(α_i)` and the radius of its second-moment operator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Radii {
    pub mean: f64,
    pub second_moment: f64,
}

impl LookAheadPlatoon {
    /// The radius of follower `i`'s second-moment operator, on symmetric matrices (of size
    /// `n(n+1)/2`, the same radius by Krein–Rutman: module docs of [`crate::spectral`]). The
    /// links' terms `Σ_{ℓm} [Σ_Θ]_{ℓm} F_ℓ X F_m'` are written as congruences through the
    /// eigen-decomposition of the vehicle's outcome covariance `Q_i = V Λ V'`:
    /// `Σ_r G_r X G_r'`, `G_r = √λ_r Σ_ℓ V_ℓr F_ℓ`, `F_ℓ = B_ℓ C_ℓ`.
    pub fn second_moment_radius(&self, i: usize) -> Result<f64, NoConvergence> {
        let v = &self.vehicles[i];
        let ids: Vec<usize> = self.links_of(i).collect();
        let f: Vec<DMatrix<f64>> = v.links.iter().map(|l| &l.b * &l.c).collect();
        let q = DMatrix::from_fn(ids.len(), ids.len(), |a, b| self.cov.get(ids[a], ids[b]));
        let mut terms = vec![(1.0, self.alpha(i))];
        if !ids.is_empty() {
            let eig = nalgebra::SymmetricEigen::new(q);
            for (r, lambda) in eig.eigenvalues.iter().enumerate() {
                if *lambda > 0.0 {
                    let mut g = DMatrix::zeros(v.n_x(), v.n_x());
                    for (l, fl) in f.iter().enumerate() {
                        g += eig.eigenvectors[(l, r)] * fl;
                    }
                    terms.push((*lambda, g));
                }
            }
        }
        let terms: Vec<(f64, &DMatrix<f64>)> = terms.iter().map(|(w, m)| (*w, m)).collect();
        radius(&crate::spectral::congruences_sym(&terms))
    }
}

/// `ρ(m)`, block by block. The look-ahead loops are cascades (a held signal's memory feeds
/// the controller and not back), whose operators have exactly repeated eigenvalues (every held
/// component of a link decays at `1 − p`), on which the Schur iteration can stall. A
/// permutation that makes `m` block triangular is an exact similarity, and the spectrum is the
/// union of the diagonal blocks' spectra: the blocks are the strongly connected components of
/// the graph with an edge `j → i` wherever `m_ij ≠ 0`.
fn radius(m: &DMatrix<f64>) -> Result<f64, NoConvergence> {
    let mut worst = 0.0f64;
    for block in components(m) {
        let sub = DMatrix::from_fn(block.len(), block.len(), |r, c| m[(block[r], block[c])]);
        worst = worst.max(spectral_radius(&sub)?);
    }
    Ok(worst)
}

/// The strongly connected components of `m`'s nonzero pattern (Tarjan's algorithm, without
/// recursion).
fn components(m: &DMatrix<f64>) -> Vec<Vec<usize>> {
    let n = m.nrows();
    let succ: Vec<Vec<usize>> = (0..n)
        .map(|j| (0..n).filter(|&i| m[(i, j)] != 0.0).collect())
        .collect();
    let (mut index, mut low) = (vec![usize::MAX; n], vec![0; n]);
    let (mut on_stack, mut stack, mut out) = (vec![false; n], Vec::new(), Vec::new());
    let mut next = 0;
    for root in 0..n {
        if index[root] != usize::MAX {
            continue;
        }
        // (node, position in its successor list)
        let mut work = vec![(root, 0usize)];
        index[root] = next;
        low[root] = next;
        next += 1;
        stack.push(root);
        on_stack[root] = true;
        while let Some(&mut (v, ref mut at)) = work.last_mut() {
            if let Some(&w) = succ[v].get(*at) {
                *at += 1;
                if index[w] == usize::MAX {
                    index[w] = next;
                    low[w] = next;
                    next += 1;
                    stack.push(w);
                    on_stack[w] = true;
                    work.push((w, 0));
                } else if on_stack[w] {
                    low[v] = low[v].min(index[w]);
                }
            } else {
                work.pop();
                if let Some(&(u, _)) = work.last() {
                    low[u] = low[u].min(low[v]);
                }
                if low[v] == index[v] {
                    let mut comp = Vec::new();
                    while let Some(w) = stack.pop() {
                        on_stack[w] = false;
                        comp.push(w);
                        if w == v {
                            break;
                        }
                    }
                    out.push(comp);
                }
            }
        }
    }
    out
}

/// The per-vehicle conditions (the analogue of Theorem 2): the platoon's mean converges iff
/// every `mean < 1`, its second moment iff every `second_moment < 1` as well.
/// A follower with the loop, rates and outcome covariance of the one before it shares its
/// radii, so a homogeneous platoon costs `O(N)` comparisons and a few eigenvalue problems.
pub fn conditions(platoon: &LookAheadPlatoon) -> Result<Vec<Radii>, NoConvergence> {
    let mut out: Vec<Radii> = Vec::with_capacity(platoon.vehicles.len());
    for i in 0..platoon.vehicles.len() {
        let r = match i > 0 && platoon.same_as(i, i - 1) {
            true => out[i - 1],
            false => platoon.vehicle_radii(i)?,
        };
        out.push(r);
    }
    Ok(out)
}

/// Per follower, the growth rate of the fourth moment of its own loop, `ρ(E[M_θ^{⊗4}])` with
/// `M_θ = A_i + Σ_{ℓ∈L(i)} θ_ℓ B_ℓ C_ℓ` over the joint outcomes of its links
/// ([`LookAheadPlatoon::outcome_patterns`]); `None` where the channel's joint law is not
/// known from its covariance alone (a general covariance, a shared chain) or the eigenvalue
/// iteration fails. Not an MSS condition: the simulator uses it to decide where variance
/// checks are one-sided, as [`crate::fourth_moment_radii`] does for the paper's loops.
pub fn fourth_moment_radii(platoon: &LookAheadPlatoon) -> Vec<Option<f64>> {
    let mut out: Vec<Option<f64>> = Vec::with_capacity(platoon.vehicles.len());
    for i in 0..platoon.vehicles.len() {
        let r = match i > 0 && platoon.same_as(i, i - 1) {
            true => out[i - 1],
            false => platoon.fourth_moment_radius(i),
        };
        out.push(r);
    }
    out
}

/// The most links of one follower whose joint outcomes are enumerated (`2^16` patterns).
const MAX_PATTERN_LINKS: usize = 16;

impl LookAheadPlatoon {
    /// The joint law of follower `i`'s link outcomes: `(probability, received)`, bit `b` of
    /// `received` for its `b`-th link, over every pattern of positive probability. Known for
    /// independent links (`P_Θ` diagonal: a product of Bernoulli laws) and for a common shock
    /// (`θ_ℓ = S b_ℓ`, `S ~ Bernoulli(s)`, `b_ℓ ~ Bernoulli(p_ℓ / s)` independent); `None`
    /// otherwise, or beyond [`MAX_PATTERN_LINKS`] links.
    pub fn outcome_patterns(&self, i: usize) -> Option<Vec<(f64, u32)>> {
        let ids: Vec<usize> = self.links_of(i).collect();
        if ids.len() > MAX_PATTERN_LINKS {
            return None;
        }
        let product = |q: &[f64]| -> Vec<(f64, u32)> {
            (0..1u32 << q.len())
                .map(|mask| {
                    let w = q
                        .iter()
                        .enumerate()
                        .fold(1.0, |w, (b, q)| match mask >> b & 1 {
                            1 => w * q,
                            _ => w * (1.0 - q),
                        });
                    (w, mask)
                })
                .filter(|(w, _)| *w > 0.0)
                .collect()
        };
        match &self.cov {
            Covariance::Diagonal(_) => {
                let q: Vec<f64> = ids.iter().map(|&l| self.p[l]).collect();
                Some(product(&q))
            }
            Covariance::CommonShock { p, scale, .. } => {
                let shock = 1.0 / (1.0 + scale);
                let q: Vec<f64> = ids.iter().map(|&l| p[l] / shock).collect();
                let mut out: Vec<(f64, u32)> = product(&q)
                    .into_iter()
                    .map(|(w, m)| (shock * w, m))
                    .collect();
                match out.iter_mut().find(|(_, m)| *m == 0) {
                    Some(none) => none.0 += 1.0 - shock,
                    None => out.push((1.0 - shock, 0)),
                }
                Some(out.into_iter().filter(|(w, _)| *w > 0.0).collect())
            }
            _ => None,
        }
    }

    /// Follower `i`'s loop matrix when the links of `received` (bits, as in
    /// [`Self::outcome_patterns`]) arrive: `A_i + Σ_{ℓ received} B_ℓ C_ℓ`.
    pub fn jump_matrix(&self, i: usize, received: u32) -> DMatrix<f64> {
        let v = &self.vehicles[i];
        let mut a = v.a.clone();
        for (b, link) in v.links.iter().enumerate() {
            if received >> b & 1 == 1 {
                a += &link.b * &link.c;
            }
        }
        a
    }

    fn fourth_moment_radius(&self, i: usize) -> Option<f64> {
        let patterns = self.outcome_patterns(i)?;
        let mats: Vec<(f64, DMatrix<f64>)> = patterns
            .iter()
            .map(|&(w, m)| (w, self.jump_matrix(i, m)))
            .collect();
        let terms: Vec<(f64, &DMatrix<f64>)> = mats.iter().map(|(w, m)| (*w, m)).collect();
        radius(&crate::spectral::fourth_moment_operator_of(&terms)).ok()
    }
}

/// Where each follower's links start among all links, and the total.
fn first_links(vehicles: &[LookAheadVehicle]) -> Vec<usize> {
    let mut out = Vec::with_capacity(vehicles.len() + 1);
    let mut at = 0;
    out.push(0);
    for v in vehicles {
        at += v.links.len();
        out.push(at);
    }
    out
}

/// The whole platoon's matrices, dense: `X(k+1) = (M̄ + Σ_ℓ (θ_ℓ - p_ℓ) 𝔅_ℓ) X +
/// (Ū + Σ_ℓ (θ_ℓ - p_ℓ) 𝔥_ℓ) s_0(k)`, and `ζ = C_ζ X + D_ζ s_0` (the first follower's
/// `D_ζ` reads the leader). For checking; sizes grow as `(Σ n_x)²`.
#[derive(Debug, Clone)]
pub struct Dense {
    pub m_bar: DMatrix<f64>,
    pub u_bar: DMatrix<f64>,
    /// Per link: `[𝔅_ℓ | 𝔥_ℓ]`, acting on `[X; s_0]`.
    pub n_link: Vec<DMatrix<f64>>,
    pub c_zeta: DMatrix<f64>,
    pub d_zeta: DMatrix<f64>,
    pub cov: DMatrix<f64>,
}

impl Dense {
    pub fn of(platoon: &LookAheadPlatoon) -> Self {
        let nx: Vec<usize> = platoon.vehicles.iter().map(|v| v.n_x()).collect();
        let ox = crate::dense::offsets(&nx);
        let tx: usize = nx.iter().sum();
        let ns0 = platoon.leader_signals;
        let n = platoon.vehicles.len();
        // The signal rows of sender j (0: the leader, a column block of [X; s_0]) as a
        // `n_s × (tx + ns0)` selector.
        let signal = |j: usize| -> DMatrix<f64> {
            if j == 0 {
                let mut m = DMatrix::zeros(ns0, tx + ns0);
                m.view_mut((0, tx), (ns0, ns0))
                    .copy_from(&DMatrix::identity(ns0, ns0));
                m
            } else {
                let s = &platoon.vehicles[j - 1].s;
                let mut m = DMatrix::zeros(s.nrows(), tx + ns0);
                m.view_mut((0, ox[j - 1]), (s.nrows(), s.ncols()))
                    .copy_from(s);
                m
            }
        };
        let mut whole = DMatrix::zeros(tx, tx + ns0);
        let mut n_link = Vec::new();
        let mut c_zeta = DMatrix::zeros(n, tx);
        let mut d_zeta = DMatrix::zeros(n, ns0);
        for (i0, v) in platoon.vehicles.iter().enumerate() {
            let (i, r) = (i0 + 1, ox[i0]);
            let nxi = nx[i0];
            let mut row = DMatrix::zeros(nxi, tx + ns0);
            row.view_mut((0, r), (nxi, nxi)).copy_from(&v.a);
            row += &v.g * signal(i - 1);
            for (link, l) in v.links.iter().zip(platoon.links_of(i0)) {
                let mut own = DMatrix::zeros(link.c.nrows(), tx + ns0);
                own.view_mut((0, r), (link.c.nrows(), nxi))
                    .copy_from(&link.c);
                let gated = &link.b * (own + &link.d * signal(link.sender));
                row += platoon.p[l] * &gated;
                let mut nl = DMatrix::zeros(tx, tx + ns0);
                nl.view_mut((r, 0), (nxi, tx + ns0)).copy_from(&gated);
                n_link.push(nl);
            }
            whole.view_mut((r, 0), (nxi, tx + ns0)).copy_from(&row);
            // ζ_i = C_ζi x_i + D_ζi s_{i-1}: the predecessor's signals are states of X, or
            // the leader's the input.
            let mut zrow = DMatrix::zeros(1, tx + ns0);
            zrow.view_mut((0, r), (1, nxi)).copy_from(&v.c_zeta);
            zrow += DMatrix::from_row_slice(1, v.d_zeta.len(), v.d_zeta.as_slice()) * signal(i - 1);
            c_zeta.row_mut(i0).copy_from(&zrow.columns(0, tx));
            d_zeta.row_mut(i0).copy_from(&zrow.columns(tx, ns0));
        }
        Self {
            m_bar: whole.columns(0, tx).into_owned(),
            u_bar: whole.columns(tx, ns0).into_owned(),
            n_link,
            c_zeta,
            d_zeta,
            cov: platoon.cov.to_dense(),
        }
    }

    /// `ρ(M̄)` and `ρ(M̄ ⊗ M̄ + Σ_{ℓm} [Σ_Θ]_{ℓm} 𝔅_m ⊗ 𝔅_ℓ)`.
    pub fn radii(&self) -> Result<Radii, NoConvergence> {
        let tx = self.m_bar.nrows();
        let mut op = self.m_bar.kronecker(&self.m_bar);
        let b: Vec<DMatrix<f64>> = self
            .n_link
            .iter()
            .map(|n| n.columns(0, tx).into_owned())
            .collect();
        for l in 0..b.len() {
            for m in 0..b.len() {
                let q = self.cov[(l, m)];
                if q != 0.0 {
                    op += q * b[m].kronecker(&b[l]);
                }
            }
        }
        Ok(Radii {
            mean: radius(&self.m_bar)?,
            second_moment: radius(&op)?,
        })
    }

    /// Lemma 2's moments of every `ζ_i(k)`, `k = 0..s0.len()`, from rest: `[k][i] = (mean,
    /// variance)`. On centred moments (positions grow like `k`, and raw second moments would
    /// cancel): with `z̄ = [E X; s_0]` and `P = Cov X`,
    /// `E X(k+1) = N̄ z̄`, `N̄ = [M̄ | Ū]`, and
    /// `P(k+1) = M̄ P M̄' + Σ_{ℓ,m} [Σ_Θ]_{ℓm} (𝔅_ℓ P 𝔅_m' + g_ℓ g_m')` with `g_ℓ = 𝔑_ℓ z̄`,
    /// which is `E[(M(θ) X + U(θ) s_0)(…)'] − E X(k+1) E X(k+1)'` since `θ(k)` is independent
    /// of `X(k)`.
    pub fn moments(&self, s0: &[DVector<f64>]) -> Vec<Vec<(f64, f64)>> {
        self.moments_from(s0, DVector::zeros(self.m_bar.nrows()))
    }

    /// [`Self::moments`] from the deterministic state `x0` (the covariance starts at zero).
    pub fn moments_from(&self, s0: &[DVector<f64>], x0: DVector<f64>) -> Vec<Vec<(f64, f64)>> {
        let tx = self.m_bar.nrows();
        let ns0 = self.u_bar.ncols();
        let mut n_bar = DMatrix::zeros(tx, tx + ns0);
        n_bar.columns_mut(0, tx).copy_from(&self.m_bar);
        n_bar.columns_mut(tx, ns0).copy_from(&self.u_bar);
        let b: Vec<DMatrix<f64>> = self
            .n_link
            .iter()
            .map(|n| n.columns(0, tx).into_owned())
            .collect();
        let mut m = x0;
        let mut p = DMatrix::zeros(tx, tx);
        let mut out = Vec::with_capacity(s0.len());
        for s in s0 {
            // ζ(k) = C_ζ X + D_ζ s_0.
            let mean = &self.c_zeta * &m + &self.d_zeta * s;
            let cov = &self.c_zeta * &p * self.c_zeta.transpose();
            out.push((0..mean.len()).map(|i| (mean[i], cov[(i, i)])).collect());
            let mut z = DVector::zeros(tx + ns0);
            z.rows_mut(0, tx).copy_from(&m);
            z.rows_mut(tx, ns0).copy_from(s);
            let g: Vec<DVector<f64>> = self.n_link.iter().map(|n| n * &z).collect();
            let mut next = &self.m_bar * &p * self.m_bar.transpose();
            for l in 0..b.len() {
                for k in 0..b.len() {
                    let c = self.cov[(l, k)];
                    if c != 0.0 {
                        next += c * (&b[l] * &p * b[k].transpose() + &g[l] * g[k].transpose());
                    }
                }
            }
            m = &n_bar * &z;
            p = next;
        }
        out
    }
}

#[cfg(test)]
mod structured_tests;
#[cfg(test)]
mod tests;
