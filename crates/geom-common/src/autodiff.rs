//! Exact derivatives of scalar functions of twelve coordinates (four points,
//! flat `[x₀, y₀, z₀, …, z₃]`) by forward-mode dual numbers (`num-dual`):
//! the local stencils of hinges, mid-edge heights and contact pairs.
//!
//! A function is written once, generic over the scalar, and evaluated on
//! first-order duals for its gradient or second-order duals for its Hessian;
//! both are exact to round-off.

use nalgebra::{SMatrix, SVector};
use num_dual::{Dual2SVec64, DualSVec64};

/// The scalar of a Hessian evaluation.
pub type Dual2x12 = Dual2SVec64<12>;
/// The scalar of a gradient evaluation.
pub type Dual1x12 = DualSVec64<12>;

/// A value with its gradient and Hessian in twelve coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Derivatives12 {
    /// The value.
    pub value: f64,
    /// The gradient.
    pub gradient: SVector<f64, 12>,
    /// The Hessian.
    pub hessian: SMatrix<f64, 12, 12>,
}

/// `f(x)` with its gradient and Hessian.
pub fn derivatives_12(f: impl Fn(&[Dual2x12; 12]) -> Dual2x12, x: &[f64; 12]) -> Derivatives12 {
    let (value, gradient, hessian) = num_dual::hessian(
        |xd: SVector<Dual2x12, 12>| f(&std::array::from_fn(|k| xd[k])),
        &SVector::<f64, 12>::from_column_slice(x),
    );
    Derivatives12 {
        value,
        gradient,
        hessian,
    }
}

/// `f(x)` with its gradient.
pub fn gradient_12(
    f: impl Fn(&[Dual1x12; 12]) -> Dual1x12,
    x: &[f64; 12],
) -> (f64, SVector<f64, 12>) {
    num_dual::gradient(
        |xd: SVector<Dual1x12, 12>| f(&std::array::from_fn(|k| xd[k])),
        &SVector::<f64, 12>::from_column_slice(x),
    )
}
