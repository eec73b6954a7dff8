//! The hinge-based shape operator (thesis §2.6, after Gingold et al. 2004).
//!
//! Gingold's operator sums, over the three edges of a face, rank-one terms
//! that carry the hinge (dihedral) angle θₑ of each edge. Written as a second
//! form in the face's barycentric basis, with wₑ the normal of edge e in the
//! canonical triangle (|wₑ| = its parameter length), ℓ̄ₑ = √(dₑᵀ ā dₑ) the rest
//! length of the edge (dₑ its parameter direction) and √det ā = 2Ā,
//!
//! b_H = Σₑ 2 tan(θₑ/2) (√det ā / ℓ̄ₑ) wₑ wₑᵀ.
//!
//! Because w₀w₀ᵀ, w₁w₁ᵀ, w₂w₂ᵀ are exactly the matrices Bₑ of
//! [`crate::fundamental_forms::SECOND_FORM_BASIS`], this is the mid-edge
//! formula b = 2 [[c₀ + c₁, c₀], [c₀, c₀ + c₂]] with the edge heights replaced
//! by
//!
//! cₑᴴ = h̄ₑ tan(θₑ/2), h̄ₑ = √det ā / ℓ̄ₑ,
//!
//! h̄ₑ being the rest height of the face over edge e. The mid-edge height is
//! cₑ = hₑ sin(θₑ/2) (current height, area-weighted bisector), so the two
//! operators agree to first order in θ; they differ in which height they use
//! and in higher-order terms. On a boundary edge θₑ = 0.
//!
//! ## Relation to the printed formula
//! The thesis prints S_H = Σᵢ tan(θᵢ/2) √(wᵢᵀāwᵢ) / (‖wᵢ‖² √det ā) wᵢwᵢᵀ as the
//! replacement of ā⁻¹(b − b̄). At ā = I (where it should reduce to Gingold's
//! operator) it is exactly half of b_H above, the same factor of two as the
//! erratum of the mid-edge formula, and for a general ā its weight
//! √(wᵀāw) = √det ā · √(dᵀā⁻¹d) is not a rest edge length. We use b_H, which
//! is consistent with the mid-edge operator to first order and reproduces
//! ā⁻¹b → −I/R on a fine mesh of a sphere with near-equilateral faces (tested).
//!
//! ## Rest hinge angles
//! The three rank-one terms span the symmetric 2×2 matrices, so a prescribed
//! b̄ is represented exactly by rest tangents tan(θ̄ₑ/2) = c̄ₑ / h̄ₑ, with
//! c̄₀ = b̄₁₂/2, c̄₁ = b̄₁₁/2 − c̄₀, c̄₂ = b̄₂₂/2 − c̄₀ (the "three linear
//! equations" of §2.6). Each face solves with its own b̄, so the two faces of
//! an edge keep their own rest angle, as non-Euclidean rest shapes need.
//! Using b̄ in the energy is therefore the same as using S_H(θ̄).
//!
//! ## Sign and layout
//! The hinge `[p, a, b, q]` is laid out as in [`crate::midedge`]: (a, b) is
//! the edge as face (p, a, b) traverses it and q the opposite vertex of the
//! neighbour (b, a, q). With face normals n_f = (a − p) × (b − p) and
//! n_g = (a − b) × (q − b) and ê = (b − a)/|b − a|,
//!
//! tan(θ/2) = −(n_f × n_g)·ê / (|n_f| |n_g| + n_f·n_g),
//!
//! signed like the mid-edge heights: negative where the surface bends away
//! from its normal (a sphere with outward normals).

use geom_common::TriMesh;
use geom_common::autodiff::{derivatives_12, gradient_12};
use nalgebra::{Matrix2, SVector, Vector3};
use num_dual::DualNum;

use crate::fundamental_forms::{first_fundamental_form, second_form_from_heights};
use crate::midedge::{EdgeHeightDerivatives, pack};

/// tan(θ/2) of the hinge `x` = `[p, a, b, q]`, for any scalar type.
pub fn half_angle_tangent_generic<D: DualNum + Copy>(x: &[D; 12]) -> D {
    let v = |k: usize| [x[3 * k], x[3 * k + 1], x[3 * k + 2]];
    let (p, a, b, q) = (v(0), v(1), v(2), v(3));
    let sub = |u: [D; 3], w: [D; 3]| [u[0] - w[0], u[1] - w[1], u[2] - w[2]];
    let cross = |u: [D; 3], w: [D; 3]| {
        [
            u[1] * w[2] - u[2] * w[1],
            u[2] * w[0] - u[0] * w[2],
            u[0] * w[1] - u[1] * w[0],
        ]
    };
    let dot = |u: [D; 3], w: [D; 3]| u[0] * w[0] + u[1] * w[1] + u[2] * w[2];
    let n_f = cross(sub(a, p), sub(b, p));
    let n_g = cross(sub(a, b), sub(q, b));
    let edge = sub(b, a);
    let sine = dot(cross(n_f, n_g), edge) / dot(edge, edge).sqrt();
    -sine / (dot(n_f, n_f).sqrt() * dot(n_g, n_g).sqrt() + dot(n_f, n_g))
}

/// tan(θ/2) of the interior hinge (p, a, b, q).
pub fn half_angle_tangent(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    q: &Vector3<f64>,
) -> f64 {
    half_angle_tangent_generic(&pack(p, a, b, q))
}

/// tan(θ/2) with its gradient and Hessian in the layout `[p, a, b, q]`, by
/// second-order forward-mode dual numbers (exact to round-off).
pub fn half_angle_tangent_derivatives(x: &[f64; 12]) -> EdgeHeightDerivatives {
    derivatives_12(half_angle_tangent_generic, x)
}

/// tan(θ/2) with its gradient only (first-order dual numbers).
pub fn half_angle_tangent_gradient(x: &[f64; 12]) -> (f64, SVector<f64, 12>) {
    gradient_12(half_angle_tangent_generic, x)
}

/// The rest heights h̄ₑ = √det ā / ℓ̄ₑ of a face over its three edges (edge e
/// opposite vertex e), with ℓ̄₀² = ā₁₁ − 2ā₁₂ + ā₂₂, ℓ̄₁² = ā₂₂, ℓ̄₂² = ā₁₁.
pub fn rest_heights(a_bar: &Matrix2<f64>) -> [f64; 3] {
    let root = a_bar.determinant().sqrt();
    let lengths_sq = [
        a_bar[(0, 0)] - 2.0 * a_bar[(0, 1)] + a_bar[(1, 1)],
        a_bar[(1, 1)],
        a_bar[(0, 0)],
    ];
    lengths_sq.map(|l2| root / l2.sqrt())
}

/// The hinge edge heights cₑᴴ = h̄ₑ tan(θₑ/2) of face `v` whose neighbours
/// across its edges have opposite vertices `opposite` (zero on a boundary
/// edge), for rest metric `a_bar`.
pub fn hinge_edge_heights(
    v: &[Vector3<f64>; 3],
    opposite: &[Option<Vector3<f64>>; 3],
    a_bar: &Matrix2<f64>,
) -> [f64; 3] {
    let h = rest_heights(a_bar);
    std::array::from_fn(|e| match &opposite[e] {
        Some(q) => h[e] * half_angle_tangent(&v[e], &v[(e + 1) % 3], &v[(e + 2) % 3], q),
        None => 0.0,
    })
}

/// The rest tangents tan(θ̄ₑ/2) that make b_H equal to the prescribed `b_bar`
/// of a face with rest metric `a_bar` (§2.6, "Solving for hinge angles").
pub fn rest_half_angle_tangents(a_bar: &Matrix2<f64>, b_bar: &Matrix2<f64>) -> [f64; 3] {
    let c0 = 0.5 * b_bar[(0, 1)];
    let c = [c0, 0.5 * b_bar[(0, 0)] - c0, 0.5 * b_bar[(1, 1)] - c0];
    let h = rest_heights(a_bar);
    std::array::from_fn(|e| c[e] / h[e])
}

/// The first form a⁰ and the hinge second form b⁰_H of every face of `mesh`
/// (rest metric ā = a⁰): the "no growth" rest state of the hinge operator,
/// at which its energy vanishes.
pub fn hinge_rest_forms_of(mesh: &TriMesh) -> (Vec<Matrix2<f64>>, Vec<Matrix2<f64>>) {
    let x = mesh.positions();
    mesh.faces()
        .iter()
        .zip(mesh.topology().opposite_vertices())
        .map(|(face, opp)| {
            let v: [Vector3<f64>; 3] = face.map(|i| x[i]);
            let q = opp.map(|o| o.map(|i| x[i]));
            let a = first_fundamental_form(&v);
            let b = second_form_from_heights(&hinge_edge_heights(&v, &q, &a));
            (a, b)
        })
        .unzip()
}
