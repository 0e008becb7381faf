//! The per-vehicle loop `F_i` of Lemma 1 (`lema_ss`) and the compensation strategies of
//! section 2.2.1 and section 5.4.
//!
//! Every vehicle `i` is written as
//!
//! ```text
//! x_i(k+1) = A_i x_i(k) + B_i θ_i(k) v_i(k)          (ec:state_single)
//! y_i(k)   = C_yi x_i(k)                              (ec:position_single)
//! ζ_i(k)   = C_ζi x_i(k) + D_ζi y_{i-1}(k)            (ec:error_single)
//! v_i(k)   = C_vi x_i(k) + D_vi y_{i-1}(k)            (ec:canal_single)
//! ```
//!
//! where `θ_i(k) ∈ {0, 1}` is the channel outcome of the link from vehicle `i-1`. The
//! predecessor's position reaches the vehicle only through the channel, while the tracking
//! error `ζ_i = y_{i-1} - w_i`, `w_i = (1+h_i) y_i(k) - h_i y_i(k-1)` (ec:tracking_error), always
//! uses the true positions.
//!
//! The state of a named strategy is laid out as `[x_G, y(k-1), x_K, memories...]`: the plant
//! realisation, the previous own position (for `H_i(z) = (1+h_i) - h_i z^-1`), the controller
//! realisation, and the strategy's hold or extrapolation memories. All start at zero.

use nalgebra::{DMatrix, DVector, RowDVector};
use platoon_lti::{LtiError, StateSpace, TransferFunction};

/// Tolerance used to decide whether the plant has a pole at `z = 1`.
pub const INTEGRATOR_TOL: f64 = 1e-9;

/// The data-loss compensation strategies of the paper, by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Strategy {
    /// Fig. (a): `ŷ(k) = θ y_{i-1}(k) + (1-θ)(2 ŷ(k-1) - ŷ(k-2))`.
    ExtrapolateMeasurement,
    /// Fig. (b), eq. `ec:error_anterior`: `ê(k) = θ e(k)`.
    ZeroError,
    /// Fig. (c), eq. `ec:error_zero` and the line after it:
    /// `ê(k) = θ (e(k) - ê(k-1)) + ê(k-1)` and `û(k) = θ (u(k) - u(k-1)) + u(k-1)`, where `u`
    /// is the controller output (the previous controller output is held, as printed).
    HoldErrorAndControl,
    /// Section 5.4, to-zero: `ŷ(k) = θ y_{i-1}(k)`.
    ZeroMeasurement,
    /// Section 5.4, to-hold: `ŷ(k) = θ y_{i-1}(k) + (1-θ) ŷ(k-1)`.
    HoldMeasurement,
}

impl Strategy {
    pub const ALL: [Strategy; 5] = [
        Strategy::ExtrapolateMeasurement,
        Strategy::ZeroError,
        Strategy::HoldErrorAndControl,
        Strategy::ZeroMeasurement,
        Strategy::HoldMeasurement,
    ];

    /// The name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::ExtrapolateMeasurement => "extrapolate-measurement",
            Strategy::ZeroError => "zero-error",
            Strategy::HoldErrorAndControl => "hold-error-and-control",
            Strategy::ZeroMeasurement => "zero-measurement",
            Strategy::HoldMeasurement => "hold-measurement",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }

    /// Number of memory states the strategy adds after the controller state.
    pub fn memory_states(self) -> usize {
        match self {
            Strategy::ExtrapolateMeasurement => 2,
            Strategy::ZeroError | Strategy::ZeroMeasurement => 0,
            Strategy::HoldErrorAndControl => 2,
            Strategy::HoldMeasurement => 1,
        }
    }
}

/// Why a vehicle's blocks cannot form a valid `F_i`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("the plant G_i: {0}")]
    Plant(LtiError),
    #[error("the controller K_i: {0}")]
    Controller(LtiError),
    #[error(
        "the plant G_i must be strictly proper (the position cannot react to the command in \
         the same step); its relative degree is {relative_degree}"
    )]
    PlantNotStrictlyProper { relative_degree: i64 },
    #[error(
        "the plant G_i has no pole at z=1: the position must integrate the speed \
         (G_i(z) = G'_i(z)/(z-1))"
    )]
    PlantWithoutIntegrator,
    #[error(
        "algebraic loop through the channel: {strategy} feeds the controller output u(k) back \
         into the channel input v(k), so K_i must be strictly proper, but its feedthrough is {feedthrough}"
    )]
    AlgebraicLoop {
        strategy: &'static str,
        feedthrough: f64,
    },
    #[error("the headway must be a finite number >= 0, got {0}")]
    Headway(f64),
    #[error("matrix {name} should be {expected_rows}x{expected_cols}, got {rows}x{cols}")]
    Dimension {
        name: &'static str,
        expected_rows: usize,
        expected_cols: usize,
        rows: usize,
        cols: usize,
    },
    #[error("matrix {name} contains a value that is not a finite number")]
    NonFinite { name: &'static str },
}

/// The block description of one vehicle: plant, controller, headway and strategy, with the
/// realisations that both the analysis model `F_i` and the runtime controller execute.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleBlocks {
    pub plant: StateSpace,
    pub controller: StateSpace,
    /// The paper's `h_i`, in steps.
    pub h: f64,
    pub strategy: Strategy,
}

impl VehicleBlocks {
    /// Validates and realises the blocks. The plant must be strictly proper with a pole at
    /// `z = 1`; the controller proper, and strictly proper where the strategy needs it.
    pub fn new(
        plant: &TransferFunction,
        controller: &TransferFunction,
        h: f64,
        strategy: Strategy,
    ) -> Result<Self, ModelError> {
        if !h.is_finite() || h < 0.0 {
            return Err(ModelError::Headway(h));
        }
        if !plant.is_strictly_proper() {
            return Err(ModelError::PlantNotStrictlyProper {
                relative_degree: plant.relative_degree(),
            });
        }
        if plant.pole_multiplicity(1.0, INTEGRATOR_TOL) == 0 {
            return Err(ModelError::PlantWithoutIntegrator);
        }
        let plant_ss = plant.realize().map_err(ModelError::Plant)?;
        let controller_ss = controller.realize().map_err(ModelError::Controller)?;
        if strategy == Strategy::HoldErrorAndControl && controller_ss.d != 0.0 {
            return Err(ModelError::AlgebraicLoop {
                strategy: strategy.name(),
                feedthrough: controller_ss.d,
            });
        }
        Ok(Self {
            plant: plant_ss,
            controller: controller_ss,
            h,
            strategy,
        })
    }
}

/// The vehicle family of the paper's section 5.3: `G_i(z) = g/(z-1)` and
/// `K_i(z) = (k/(1+h)) z (z+c) / ((z-1)(z+λ)(z-h/(1+h)))`, with headway `h` in steps.
pub fn paper_family(
    g: f64,
    k: f64,
    c: f64,
    lambda: f64,
    h: f64,
    strategy: Strategy,
) -> Result<VehicleBlocks, ModelError> {
    use platoon_lti::Root;
    let plant =
        TransferFunction::from_zpk(&[], &[Root::Real(1.0)], g).map_err(ModelError::Plant)?;
    let controller = TransferFunction::from_zpk(
        &[Root::Real(0.0), Root::Real(-c)],
        &[
            Root::Real(1.0),
            Root::Real(-lambda),
            Root::Real(h / (1.0 + h)),
        ],
        k / (1.0 + h),
    )
    .map_err(ModelError::Controller)?;
    VehicleBlocks::new(&plant, &controller, h, strategy)
}

/// The matrices of `F_i` (Lemma 1).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleModel {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c_y: RowDVector<f64>,
    pub c_zeta: RowDVector<f64>,
    pub c_v: DMatrix<f64>,
    pub d_zeta: f64,
    pub d_v: DVector<f64>,
}

/// State offsets of a named strategy's layout `[x_G, y(k-1), x_K, memories]`.
struct Layout {
    ng: usize,
    my: usize,
    xk: usize,
    nk: usize,
    mem: usize,
    n: usize,
}

impl Layout {
    fn new(blocks: &VehicleBlocks) -> Self {
        let ng = blocks.plant.order();
        let nk = blocks.controller.order();
        let my = ng;
        let xk = ng + 1;
        let mem = xk + nk;
        Self {
            ng,
            my,
            xk,
            nk,
            mem,
            n: mem + blocks.strategy.memory_states(),
        }
    }

    fn unit(&self, k: usize) -> RowDVector<f64> {
        let mut r = RowDVector::zeros(self.n);
        r[k] = 1.0;
        r
    }

    /// The row `W` with `w_i(k) = W x(k) = (1+h) C_G x_G - h y(k-1)`.
    fn headway_row(&self, blocks: &VehicleBlocks) -> RowDVector<f64> {
        let mut w = RowDVector::zeros(self.n);
        for j in 0..self.ng {
            w[j] = (1.0 + blocks.h) * blocks.plant.c[j];
        }
        w[self.my] = -blocks.h;
        w
    }
}

impl VehicleModel {
    /// Builds `F_i` from the realised blocks of a named strategy.
    pub fn from_blocks(blocks: &VehicleBlocks) -> Self {
        let l = Layout::new(blocks);
        let (g, k) = (&blocks.plant, &blocks.controller);
        let n = l.n;
        let w = l.headway_row(blocks);
        let mut c_y = RowDVector::zeros(n);
        for j in 0..l.ng {
            c_y[j] = g.c[j];
        }
        let c_zeta = -&w;

        let mut a = DMatrix::zeros(n, n);
        // Plant dynamics and the previous-position memory are common to every strategy.
        a.view_mut((0, 0), (l.ng, l.ng)).copy_from(&g.a);
        for j in 0..l.ng {
            a[(l.my, j)] = g.c[j];
        }
        a.view_mut((l.xk, l.xk), (l.nk, l.nk)).copy_from(&k.a);

        let (b, c_v, d_v) = match blocks.strategy {
            Strategy::HoldErrorAndControl => {
                // States: [x_G, y(k-1), x_K, ê(k-1), u(k-1)]; v = [e - ê(k-1); u - u(k-1)].
                let me = l.mem;
                let mu = l.mem + 1;
                let mut c_v = DMatrix::zeros(2, n);
                // v_a = y_{i-1} - w - ê(k-1)
                c_v.row_mut(0).copy_from(&(-&w - l.unit(me)));
                // v_b = C_K x_K - u(k-1)   (K strictly proper)
                for j in 0..l.nk {
                    c_v[(1, l.xk + j)] = k.c[j];
                }
                c_v[(1, mu)] = -1.0;
                let d_v = DVector::from_vec(vec![1.0, 0.0]);
                let mut b = DMatrix::zeros(n, 2);
                // ê(k) = θ v_a + ê(k-1) drives the controller and the error memory.
                for j in 0..l.nk {
                    a[(l.xk + j, me)] = k.b[j];
                    b[(l.xk + j, 0)] = k.b[j];
                }
                a[(me, me)] = 1.0;
                b[(me, 0)] = 1.0;
                // û(k) = θ v_b + u(k-1) drives the plant.
                for j in 0..l.ng {
                    a[(j, mu)] = g.b[j];
                    b[(j, 1)] = g.b[j];
                }
                // u(k-1) memory: u(k) = C_K x_K.
                for j in 0..l.nk {
                    a[(mu, l.xk + j)] = k.c[j];
                }
                (b, c_v, d_v)
            }
            strategy => {
                // The controller input is e(k) = q x(k) + θ v(k) for all remaining strategies,
                // with v = y_{i-1} - η x(k) for a measurement estimate ŷ = θ v + η x.
                let (q, c_v_row) = match strategy {
                    Strategy::ZeroError => {
                        // ê = θ (y_{i-1} - w): v = y_{i-1} - w, no state part in ê.
                        (RowDVector::zeros(n), -&w)
                    }
                    Strategy::ZeroMeasurement => {
                        // ŷ = θ y_{i-1}: η = 0.
                        (-&w, RowDVector::zeros(n))
                    }
                    Strategy::HoldMeasurement => {
                        // ŷ = θ (y_{i-1} - ŷ(k-1)) + ŷ(k-1): η = ŷ(k-1).
                        let eta = l.unit(l.mem);
                        a.row_mut(l.mem).copy_from(&eta);
                        (&eta - &w, -eta)
                    }
                    Strategy::ExtrapolateMeasurement => {
                        // η = 2 ŷ(k-1) - ŷ(k-2).
                        let eta = l.unit(l.mem) * 2.0 - l.unit(l.mem + 1);
                        a.row_mut(l.mem).copy_from(&eta);
                        a[(l.mem + 1, l.mem)] = 1.0;
                        (&eta - &w, -eta)
                    }
                    Strategy::HoldErrorAndControl => unreachable!(),
                };
                let mut b = DMatrix::zeros(n, 1);
                // Measurement memories store ŷ(k) = η x + θ v.
                if strategy.memory_states() > 0 {
                    b[(l.mem, 0)] = 1.0;
                }
                // Controller: x_K+ = A_K x_K + B_K e, u = C_K x_K + D_K e, e = q x + θ v.
                for r in 0..l.nk {
                    for c in 0..n {
                        a[(l.xk + r, c)] += k.b[r] * q[c];
                    }
                    b[(l.xk + r, 0)] = k.b[r];
                }
                // Plant: x_G+ = A_G x_G + B_G u.
                for r in 0..l.ng {
                    for c in 0..l.nk {
                        a[(r, l.xk + c)] += g.b[r] * k.c[c];
                    }
                    for c in 0..n {
                        a[(r, c)] += g.b[r] * k.d * q[c];
                    }
                    b[(r, 0)] = g.b[r] * k.d;
                }
                (
                    b,
                    DMatrix::from_rows(&[c_v_row]),
                    DVector::from_vec(vec![1.0]),
                )
            }
        };
        Self {
            a,
            b,
            c_y,
            c_zeta,
            c_v,
            d_zeta: 1.0,
            d_v,
        }
    }

    /// A user-given `F_i` (Assumption 3's general class), checked for consistent sizes.
    pub fn custom(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c_y: RowDVector<f64>,
        c_zeta: RowDVector<f64>,
        c_v: DMatrix<f64>,
        d_zeta: f64,
        d_v: DVector<f64>,
    ) -> Result<Self, ModelError> {
        let n = a.nrows();
        let nv = c_v.nrows();
        let check = |name: &'static str, rows: usize, cols: usize, er: usize, ec: usize| {
            if rows == er && cols == ec {
                Ok(())
            } else {
                Err(ModelError::Dimension {
                    name,
                    expected_rows: er,
                    expected_cols: ec,
                    rows,
                    cols,
                })
            }
        };
        check("a", a.nrows(), a.ncols(), n, n)?;
        if n == 0 {
            return Err(ModelError::Dimension {
                name: "a",
                expected_rows: 1,
                expected_cols: 1,
                rows: 0,
                cols: 0,
            });
        }
        check("b", b.nrows(), b.ncols(), n, nv)?;
        check("c_y", 1, c_y.ncols(), 1, n)?;
        check("c_zeta", 1, c_zeta.ncols(), 1, n)?;
        check("c_v", c_v.nrows(), c_v.ncols(), nv, n)?;
        check("d_v", d_v.nrows(), 1, nv, 1)?;
        let finite = |name: &'static str, values: &[f64]| {
            if values.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(ModelError::NonFinite { name })
            }
        };
        finite("a", a.as_slice())?;
        finite("b", b.as_slice())?;
        finite("c_y", c_y.as_slice())?;
        finite("c_zeta", c_zeta.as_slice())?;
        finite("c_v", c_v.as_slice())?;
        finite("d_zeta", &[d_zeta])?;
        finite("d_v", d_v.as_slice())?;
        Ok(Self {
            a,
            b,
            c_y,
            c_zeta,
            c_v,
            d_zeta,
            d_v,
        })
    }

    pub fn n_x(&self) -> usize {
        self.a.nrows()
    }

    pub fn n_v(&self) -> usize {
        self.c_v.nrows()
    }

    /// `α_i = A_i + p_i B_i C_vi` (Lemma 1, Theorem 2).
    pub fn alpha(&self, p: f64) -> DMatrix<f64> {
        &self.a + (&self.b * &self.c_v) * p
    }

    /// `β_i = p_i B_i D_vi`: how the predecessor's position drives the mean state.
    pub fn beta(&self, p: f64) -> DVector<f64> {
        (&self.b * &self.d_v) * p
    }

    /// The state at which the ideal loop (every packet arrives: `α_i`, `β_i` at `p = 1`)
    /// cruises behind a predecessor at `y_{i-1}(k) = c + s k`: the `x̄` of the affine
    /// solution `x(k) = x̄ + k w` with `ζ_i ≡ 0` and `y_i(k) = C_y x(k)` advancing by `s` per
    /// step (docs/leader-conditional.md, "Platoons formed in motion"). Substituting into
    /// `x(k+1) = α x(k) + β y_{i-1}(k)` for every `k`:
    ///
    /// ```text
    /// (I − α) w = β s,   (I − α) x̄ + w = β c,   C_ζ w + D_ζ s = 0,   C_ζ x̄ + D_ζ c = 0,   C_y w = s
    /// ```
    ///
    /// solved together (least squares, minimum norm: `α` has eigenvalues at 1, the
    /// integrators). `None` when no exact solution exists (the residual exceeds the round-off
    /// of the terms: `2^12 ε` of `‖M‖ ‖z‖ + ‖r‖`): the loop cannot hold a constant speed with
    /// zero tracking error.
    pub fn cruise_state(&self, c: f64, s: f64) -> Option<DVector<f64>> {
        let n = self.n_x();
        let alpha = self.alpha(1.0);
        let beta = self.beta(1.0);
        let i_a = DMatrix::<f64>::identity(n, n) - &alpha;
        let rows = 2 * n + 3;
        let mut m = DMatrix::<f64>::zeros(rows, 2 * n);
        let mut r = DVector::<f64>::zeros(rows);
        m.view_mut((0, n), (n, n)).copy_from(&i_a);
        r.rows_mut(0, n).copy_from(&(&beta * s));
        m.view_mut((n, 0), (n, n)).copy_from(&i_a);
        m.view_mut((n, n), (n, n))
            .copy_from(&DMatrix::<f64>::identity(n, n));
        r.rows_mut(n, n).copy_from(&(&beta * c));
        for j in 0..n {
            m[(2 * n, n + j)] = self.c_zeta[j];
            m[(2 * n + 1, j)] = self.c_zeta[j];
            m[(2 * n + 2, n + j)] = self.c_y[j];
        }
        r[2 * n] = -self.d_zeta * s;
        r[2 * n + 1] = -self.d_zeta * c;
        r[2 * n + 2] = s;
        let svd = m.clone().svd(true, true);
        let z = svd.solve(&r, f64::EPSILON * 4.0 * rows as f64).ok()?;
        let residual = (&m * &z - &r).norm();
        let scale = m.norm() * z.norm() + r.norm();
        (residual <= ROUNDOFF * scale).then(|| z.rows(0, n).into_owned())
    }
}

/// The relative round-off an equilibrium's residual may have: `2^12 ε`, the bound the whole
/// project uses for a computed quantity against the size of the terms it came from
/// (`platoon_sim::compare::ROUNDOFF_RELATIVE`).
const ROUNDOFF: f64 = 4096.0 * f64::EPSILON;

/// A named strategy's state `x` of `F_i` split as the runtime controller holds it: the plant
/// state `x_G`, the own previous position `y_i(k-1)`, the controller state `x_K` and the
/// strategy's memories (`ŷ(k-1)`, `ŷ(k-2)` or `ê(k-1)`, `u(k-1)`, in that order).
#[derive(Debug, Clone, PartialEq)]
pub struct RuntimeState {
    pub plant: Vec<f64>,
    pub y_prev: f64,
    pub controller: Vec<f64>,
    pub memories: Vec<f64>,
}

impl RuntimeState {
    /// `x` in the layout `[x_G, y(k-1), x_K, memories]` of [`VehicleModel::from_blocks`].
    pub fn split(blocks: &VehicleBlocks, x: &DVector<f64>) -> Self {
        let l = Layout::new(blocks);
        assert_eq!(x.len(), l.n, "a state of this vehicle's F_i");
        Self {
            plant: x.rows(0, l.ng).iter().copied().collect(),
            y_prev: x[l.my],
            controller: x.rows(l.xk, l.nk).iter().copied().collect(),
            memories: x.rows(l.mem, l.n - l.mem).iter().copied().collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Complex;
    use platoon_lti::Root;

    fn tf(zeros: &[f64], poles: &[f64], k: f64) -> TransferFunction {
        let z: Vec<Root> = zeros.iter().map(|x| Root::Real(*x)).collect();
        let p: Vec<Root> = poles.iter().map(|x| Root::Real(*x)).collect();
        TransferFunction::from_zpk(&z, &p, k).unwrap()
    }

    /// Transfer from `y_{i-1}` to `y_i` with perfect links: `C_y (zI - A - B C_v)^-1 B D_v`.
    fn ideal_transfer(m: &VehicleModel, z: Complex<f64>) -> Complex<f64> {
        let n = m.n_x();
        let al = m.alpha(1.0).map(|x| Complex::new(x, 0.0));
        let zi = DMatrix::<Complex<f64>>::identity(n, n) * z - al;
        let bd = (&m.b * &m.d_v).map(|x| Complex::new(x, 0.0));
        let x = zi.lu().solve(&bd).unwrap();
        (0..n).map(|j| x[j] * m.c_y[j]).sum()
    }

    /// With perfect communication every strategy reduces to the ideal loop
    /// `T(z) = G K / (1 + G H K)` (eq. `eq:T`): an independent check of each `F_i`.
    #[test]
    fn every_strategy_reduces_to_t_with_perfect_links() {
        let g = tf(&[], &[1.0], 1.0);
        let k = tf(&[0.0, 0.88], &[1.0, -0.79, 0.8], 0.27);
        let k_sp = tf(&[0.88], &[1.0, -0.79, 0.8], 0.27);
        let h = 4.0;
        for strategy in Strategy::ALL {
            let kk = if strategy == Strategy::HoldErrorAndControl {
                &k_sp
            } else {
                &k
            };
            let blocks = VehicleBlocks::new(&g, kk, h, strategy).unwrap();
            let m = VehicleModel::from_blocks(&blocks);
            for z in [
                Complex::new(0.3, 0.9),
                Complex::new(-1.2, 0.4),
                Complex::new(2.0, -0.5),
            ] {
                let gz = g.eval(z);
                let kz = kk.eval(z);
                let hz = (1.0 + h) - h / z;
                let t = gz * kz / (1.0 + gz * hz * kz);
                let got = ideal_transfer(&m, z);
                assert!(
                    (t - got).norm() < 1e-10 * (1.0 + t.norm()),
                    "{}: {t} vs {got}",
                    strategy.name()
                );
            }
        }
    }

    #[test]
    fn invalid_blocks_are_rejected() {
        let g = tf(&[], &[1.0], 1.0);
        // Biproper: direct feedthrough from ê(k) to u(k).
        let k_ft = tf(&[0.0, 0.88, 0.5], &[1.0, -0.79, 0.8], 0.27);
        assert!(matches!(
            VehicleBlocks::new(&g, &k_ft, 4.0, Strategy::HoldErrorAndControl),
            Err(ModelError::AlgebraicLoop { .. })
        ));
        let biproper = tf(&[0.5], &[1.0], 1.0);
        assert!(matches!(
            VehicleBlocks::new(&biproper, &k_ft, 4.0, Strategy::ZeroError),
            Err(ModelError::PlantNotStrictlyProper { .. })
        ));
        let no_int = tf(&[], &[0.5], 1.0);
        assert_eq!(
            VehicleBlocks::new(&no_int, &k_ft, 4.0, Strategy::ZeroError),
            Err(ModelError::PlantWithoutIntegrator)
        );
    }
}
