//! Discrete-time, single-input single-output LTI blocks.
//!
//! A [`TransferFunction`] is a ratio of polynomials in `z`, given either by its coefficients
//! (descending powers of `z`, as in the scenario files) or in zero-pole-gain form. It can be
//! checked for properness, evaluated anywhere in the complex plane and realised as a
//! [`StateSpace`] system `x(k+1) = A x(k) + B u(k)`, `y(k) = C x(k) + D u(k)`.
//!
//! These are the building blocks of the per-vehicle model `F_i` of the paper (plant `G_i`,
//! controller `K_i`) and of the runtime controller that a vehicle executes, so both are built
//! from the same realisation and cannot disagree.

pub mod hinf;
mod poly;
mod state_space;
mod tf;

pub use nalgebra::Complex;
pub use poly::Polynomial;
pub use state_space::StateSpace;
pub use tf::{Root, TransferFunction};

/// Everything that can be wrong with a transfer function.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LtiError {
    #[error("the denominator is empty or identically zero")]
    ZeroDenominator,
    #[error("the numerator is empty")]
    EmptyNumerator,
    #[error("{what}: a value that is not a finite number")]
    NonFinite { what: &'static str },
    #[error(
        "not proper: numerator degree {num_degree} exceeds denominator degree {den_degree} \
         (the block would need future inputs)"
    )]
    NotProper {
        num_degree: usize,
        den_degree: usize,
    },
    #[error("a complex root pair needs a non-zero imaginary part, got {im}")]
    DegenerateComplexPair { im: f64 },
}
