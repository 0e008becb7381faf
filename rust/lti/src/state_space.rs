//! State-space realisations of SISO blocks.

use nalgebra::{DMatrix, DVector, RowDVector};

/// `x(k+1) = A x(k) + B u(k)`, `y(k) = C x(k) + D u(k)`.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    pub a: DMatrix<f64>,
    pub b: DVector<f64>,
    pub c: RowDVector<f64>,
    pub d: f64,
}

impl StateSpace {
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// Output for the current state and input.
    pub fn output(&self, x: &DVector<f64>, u: f64) -> f64 {
        self.c.dot(&x.transpose()) + self.d * u
    }

    /// The equilibrium under the constant input `u`, `x = (I − A)^-1 B u`, and its output
    /// `C x + D u`; `None` when `A` has an eigenvalue at 1 (no such equilibrium).
    pub fn equilibrium(&self, u: f64) -> Option<(DVector<f64>, f64)> {
        let n = self.order();
        if n == 0 {
            return Some((DVector::zeros(0), self.d * u));
        }
        let x = (DMatrix::<f64>::identity(n, n) - &self.a)
            .lu()
            .solve(&(&self.b * u))?;
        let y = self.output(&x, u);
        Some((x, y))
    }

    /// Advance the state by one step in place.
    pub fn advance(&self, x: &mut DVector<f64>, u: f64) {
        let next = &self.a * &*x + &self.b * u;
        x.copy_from(&next);
    }
}
