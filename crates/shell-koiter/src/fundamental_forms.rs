//! Discrete first and second fundamental forms of a face (thesis §2.3).
//!
//! Each face f = (v₀, v₁, v₂) is parameterised over the canonical triangle by
//! r(u₁, u₂) = v₀ + u₁ e₁ + u₂ e₂, e₁ = v₁ − v₀, e₂ = v₂ − v₀, so its first
//! form is a = [[e₁·e₁, e₁·e₂], [e₁·e₂, e₂·e₂]]; the second form b comes from
//! the mid-edge normals (see [`crate::midedge`]).

use nalgebra::{Matrix2, Vector3};

use crate::midedge::{MidEdgeNormals, edge_height};

/// The first fundamental form a = [[e₁·e₁, e₁·e₂], [e₁·e₂, e₂·e₂]] of the
/// triangle `v`.
pub fn first_fundamental_form(v: &[Vector3<f64>; 3]) -> Matrix2<f64> {
    let e1 = v[1] - v[0];
    let e2 = v[2] - v[0];
    let off = e1.dot(&e2);
    Matrix2::new(e1.norm_squared(), off, off, e2.norm_squared())
}

/// The three edge heights c₀, c₁, c₂ of a face: cₑ for the edge opposite vₑ,
/// zero on a boundary edge (`opposite[e]` is `None`).
pub fn edge_heights(
    v: &[Vector3<f64>; 3],
    opposite: &[Option<Vector3<f64>>; 3],
    normals: MidEdgeNormals,
) -> [f64; 3] {
    std::array::from_fn(|e| match &opposite[e] {
        Some(q) => edge_height(&v[e], &v[(e + 1) % 3], &v[(e + 2) % 3], q, normals),
        None => 0.0,
    })
}

/// The second form from the edge heights: b = 2 [[c₀ + c₁, c₀], [c₀, c₀ + c₂]].
pub fn second_form_from_heights(c: &[f64; 3]) -> Matrix2<f64> {
    Matrix2::new(
        2.0 * (c[0] + c[1]),
        2.0 * c[0],
        2.0 * c[0],
        2.0 * (c[0] + c[2]),
    )
}

/// The mid-edge second fundamental form b of face `v` whose neighbours
/// across its edges have opposite vertices `opposite`.
pub fn second_fundamental_form(
    v: &[Vector3<f64>; 3],
    opposite: &[Option<Vector3<f64>>; 3],
    normals: MidEdgeNormals,
) -> Matrix2<f64> {
    second_form_from_heights(&edge_heights(v, opposite, normals))
}

/// ∂b/∂cₑ: b is linear in the heights, b = 2 Σₑ cₑ Bₑ.
pub const SECOND_FORM_BASIS: [[f64; 4]; 3] = [
    [2.0, 2.0, 2.0, 2.0],
    [2.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 2.0],
];

/// ∂a/∂(a₁₁, a₁₂, a₂₂): the symmetric basis the first form is written in.
pub const FIRST_FORM_BASIS: [[f64; 4]; 3] = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// A row-major 2×2 array as a matrix.
pub fn matrix(m: &[f64; 4]) -> Matrix2<f64> {
    Matrix2::new(m[0], m[1], m[2], m[3])
}
