//! Mid-edge second forms with one director angle per edge (\[Grinspun2006\];
//! libshell's `MidedgeAngleTanFormulation` / `MidedgeAngleSinFormulation`).
//!
//! The averaged operator of [`crate::midedge`] fixes each mid-edge normal to
//! the bisector of its two face normals. That choice is not consistent on
//! meshes whose triangles are not arranged symmetrically (checkerboard
//! grids, valence-5 vertices): the discrete b converges to the wrong limit.
//! Here each edge carries its own unit *director* n̂ₑ ⊥ edge, described by one
//! scalar angle θₑ, so the directors can relax to the surface normal.
//!
//! ## The director seen from one face
//! For face f = (v₀, v₁, v₂) and its edge e opposite vₑ, traversed by f from
//! a = vₑ₊₁ to b = vₑ₊₂, let t = (b − a)/|b − a|, n̂_f the unit face normal
//! and m_f = t × n̂_f the in-plane unit vector orthogonal to the edge,
//! pointing out of f. A unit vector orthogonal to the edge is
//!
//! n̂ₑ = cos ψ n̂_f + sin ψ m_f,
//!
//! the rotation of n̂_f about t by the angle ψ = ψ_{f,e}. Its edge height
//! (see [`crate::midedge`]) is cₑ = n̂ₑ·(vₑ − a) = −hₑ sin ψ, with
//! hₑ = |n_f|/|b − a| the altitude of vₑ over the edge, since vₑ − a has no
//! n̂_f component and the component −hₑ along m_f.
//!
//! ## One angle shared by both faces
//! Let φₑ be the signed dihedral angle about t that rotates n̂_f onto the
//! neighbour's normal n̂_g: sin φₑ = t·(n̂_f × n̂_g), cos φₑ = n̂_f·n̂_g (it is
//! the same number seen from g, whose edge direction is −t). The neighbour
//! sees the same vector n̂ₑ at the angle ψ_{g,e} = φₑ − ψ_{f,e}. Measuring the
//! director from the bisector of the two normals,
//!
//! ψ_{f,e} = φₑ/2 + σ_{f,e} θₑ,
//!
//! with σ_{f,e} = +1 if f traverses the edge from its smaller to its larger
//! vertex index (the direction of `mesh.topology().edges()`) and −1
//! otherwise, makes both faces see one director: the two faces of an edge
//! have opposite σ, so ψ_{f,e} + ψ_{g,e} = φₑ. At θ = 0 the director is the
//! bisector, the unit-average mid-edge normal.
//!
//! ## Tan and sin variants
//! - sin: cₑ = −hₑ sin ψ_{f,e}, the exact edge height of the unit director.
//!   At θ = 0 it equals the averaged operator with unit-average normals.
//! - tan: cₑ = −hₑ tan ψ_{f,e}, the height of the director scaled to unit
//!   component along n̂_f (n̂_f + tan ψ m_f). It agrees with sin to O(ψ³),
//!   grows without bound as a hinge folds towards ψ = ±π/2, and is the
//!   variant of the thesis' reference implementation.
//!
//! Then b = 2 [[c₀ + c₁, c₀], [c₀, c₀ + c₂]] as for the averaged operator.
//! For a smooth surface, directors equal to the surface normal at the edge
//! midpoints make b consistent on any mesh (offsetting the midpoints along
//! the true normal reproduces a − 2εII to first order in the mesh size);
//! minimising the bending energy over θ with positions fixed is how the
//! angles get there. The angles are not geometric gauge: they are DOFs of
//! the energy, solved for jointly with (or, here, in statics tests, after)
//! the positions.
//!
//! ## Stencil
//! A scalar angle cannot be measured from one face alone in a rigid-motion
//! invariant way: the face on the other side needs the dihedral φₑ, which
//! depends on the opposite vertex. So the stencil of face f is its three
//! vertices, the (up to three) opposite vertices and its three edge angles,
//! libshell's 18 + 3 layout. The opposite vertices enter only through φₑ.
//!
//! ## Boundary edges
//! A boundary edge has one face, no dihedral, and ψ_{f,e} = σ_{f,e} θₑ: the
//! angle is a free DOF. Minimising over it imposes the natural boundary
//! condition of a free edge (no bending moment across it) instead of
//! forcing the director to the face normal, which would make cₑ = 0 and
//! leave the O(h) boundary layer of the averaged operator.

use geom_common::TriMesh;
use geom_common::autodiff::{Dual1x12, Dual2x12, derivatives_12, gradient_12};
use nalgebra::{Matrix2, SMatrix, SVector, Vector3};
use num_dual::DualNum;

use crate::error::Result;
use crate::fundamental_forms::{first_fundamental_form, second_form_from_heights};
use crate::material::StVK;
use crate::rest_state::ShellRestState;

/// How the edge height depends on the director angle ψ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DirectorVariant {
    /// cₑ = −hₑ tan ψ.
    Tan,
    /// cₑ = −hₑ sin ψ.
    Sin,
}

impl DirectorVariant {
    /// s(ψ), s′(ψ), s″(ψ) for s = tan or sin.
    pub fn profile(self, psi: f64) -> (f64, f64, f64) {
        match self {
            Self::Tan => {
                let t = psi.tan();
                let d = 1.0 + t * t;
                (t, d, 2.0 * t * d)
            }
            Self::Sin => {
                let (s, c) = psi.sin_cos();
                (s, c, -s)
            }
        }
    }
}

fn sub<D: DualNum + Copy>(u: [D; 3], w: [D; 3]) -> [D; 3] {
    [u[0] - w[0], u[1] - w[1], u[2] - w[2]]
}

fn cross<D: DualNum + Copy>(u: [D; 3], w: [D; 3]) -> [D; 3] {
    [
        u[1] * w[2] - u[2] * w[1],
        u[2] * w[0] - u[0] * w[2],
        u[0] * w[1] - u[1] * w[0],
    ]
}

fn dot<D: DualNum + Copy>(u: [D; 3], w: [D; 3]) -> D {
    u[0] * w[0] + u[1] * w[1] + u[2] * w[2]
}

fn unpack<D: Copy>(x: &[D; 12]) -> [[D; 3]; 4] {
    std::array::from_fn(|k| [x[3 * k], x[3 * k + 1], x[3 * k + 2]])
}

/// The altitude hₑ = |n_f|/|b − a| of p over the edge (a, b); `x` holds
/// `[p, a, b, q]` (q is unused).
pub fn altitude_generic<D: DualNum + Copy>(x: &[D; 12]) -> D {
    let [p, a, b, _] = unpack(x);
    let n_f = cross(sub(a, p), sub(b, p));
    let e = sub(b, a);
    (dot(n_f, n_f) / dot(e, e)).sqrt()
}

/// Half the signed dihedral angle, φₑ/2, of the hinge `[p, a, b, q]`: face
/// f = (p, a, b), neighbour g = (b, a, q).
///
/// With y = t·(n_f × n_g) and x = n_f·n_g (so that y² + x² = |n_f|²|n_g|² =: r²),
/// φ/2 = atan(y/(r + x)), the half-angle formula, smooth for |φ| < π.
pub fn half_dihedral_generic<D: DualNum + Copy>(x: &[D; 12]) -> D {
    let [p, a, b, q] = unpack(x);
    let n_f = cross(sub(a, p), sub(b, p));
    let n_g = cross(sub(a, b), sub(q, b));
    let e = sub(b, a);
    let y = dot(e, cross(n_f, n_g)) / dot(e, e).sqrt();
    let c = dot(n_f, n_g);
    let r = (dot(n_f, n_f) * dot(n_g, n_g)).sqrt();
    (y / (r + c)).atan()
}

/// Inputs of one director edge height: the hinge `[p, a, b, q]` (q ignored
/// on the boundary), the edge angle θₑ and the orientation sign σ_{f,e}.
#[derive(Debug, Clone, Copy)]
pub struct DirectorEdge<'a> {
    /// `[p, a, b, q]`, twelve coordinates.
    pub x: &'a [f64; 12],
    /// θₑ.
    pub theta: f64,
    /// σ_{f,e} = ±1.
    pub sign: f64,
    /// Whether the edge has a second face (q is meaningful).
    pub interior: bool,
}

/// The edge height cₑ = −hₑ s(ψ), ψ = φₑ/2 + σθₑ (φₑ = 0 on the boundary).
pub fn director_edge_height(edge: DirectorEdge<'_>, variant: DirectorVariant) -> f64 {
    let h = altitude_generic(edge.x);
    let half = if edge.interior {
        half_dihedral_generic(edge.x)
    } else {
        0.0
    };
    -h * variant.profile(half + edge.sign * edge.theta).0
}

/// A director edge height with derivatives in the local layout
/// `[p, a, b, q, θₑ]` (13 entries).
#[derive(Debug, Clone, PartialEq)]
pub struct DirectorHeightDerivatives {
    /// cₑ.
    pub value: f64,
    /// ∂cₑ/∂(x, θ).
    pub gradient: SVector<f64, 13>,
    /// ∂²cₑ/∂(x, θ)², zero when only the gradient was asked for.
    pub hessian: SMatrix<f64, 13, 13>,
}

/// Value, gradient and optionally Hessian of a director edge height.
///
/// hₑ and φₑ/2 are differentiated with dual numbers; the angle enters in
/// closed form. With s = s(ψ) and ψ = φ/2 + σθ:
/// ∇ₓc = −s∇h − h s′∇(φ/2), ∂c/∂θ = −σ h s′,
/// ∇ₓ²c = −s∇²h − s′(∇h∇(φ/2)ᵀ + ∇(φ/2)∇hᵀ) − h s″∇(φ/2)∇(φ/2)ᵀ − h s′∇²(φ/2),
/// ∂∇ₓc/∂θ = −σ(s′∇h + h s″∇(φ/2)), ∂²c/∂θ² = −h s″.
pub fn director_edge_height_derivatives(
    edge: DirectorEdge<'_>,
    variant: DirectorVariant,
    with_hessian: bool,
) -> DirectorHeightDerivatives {
    let zero12 = (
        0.0,
        SVector::<f64, 12>::zeros(),
        SMatrix::<f64, 12, 12>::zeros(),
    );
    let (h, dh, hh, half, dhalf, hhalf) = if with_hessian {
        let second = |f: fn(&[Dual2x12; 12]) -> Dual2x12| {
            let d = derivatives_12(f, edge.x);
            (d.value, d.gradient, d.hessian)
        };
        let (h, dh, hh) = second(altitude_generic);
        let (half, dhalf, hhalf) = if edge.interior {
            second(half_dihedral_generic)
        } else {
            zero12
        };
        (h, dh, hh, half, dhalf, hhalf)
    } else {
        let first = |f: fn(&[Dual1x12; 12]) -> Dual1x12| gradient_12(f, edge.x);
        let (h, dh) = first(altitude_generic);
        let (half, dhalf) = if edge.interior {
            first(half_dihedral_generic)
        } else {
            (0.0, SVector::zeros())
        };
        (h, dh, zero12.2, half, dhalf, zero12.2)
    };
    let sigma = edge.sign;
    let (s, s1, s2) = variant.profile(half + sigma * edge.theta);
    let mut gradient = SVector::<f64, 13>::zeros();
    gradient
        .fixed_rows_mut::<12>(0)
        .copy_from(&(-dh * s - dhalf * (h * s1)));
    gradient[12] = -sigma * h * s1;
    let mut hessian = SMatrix::<f64, 13, 13>::zeros();
    if with_hessian {
        let cross_term = dh * dhalf.transpose();
        let hxx = -hh * s
            - (cross_term + cross_term.transpose()) * s1
            - dhalf * dhalf.transpose() * (h * s2)
            - hhalf * (h * s1);
        hessian.fixed_view_mut::<12, 12>(0, 0).copy_from(&hxx);
        let hxt = -(dh * s1 + dhalf * (h * s2)) * sigma;
        hessian.fixed_view_mut::<12, 1>(0, 12).copy_from(&hxt);
        hessian
            .fixed_view_mut::<1, 12>(12, 0)
            .copy_from(&hxt.transpose());
        hessian[(12, 12)] = -h * s2;
    }
    DirectorHeightDerivatives {
        value: -h * s,
        gradient,
        hessian,
    }
}

/// σ_{f,e} for the edge face f traverses from `a` to `b`: +1 if `a < b`.
pub fn edge_sign(a: usize, b: usize) -> f64 {
    if a < b { 1.0 } else { -1.0 }
}

/// The first and second forms (a⁰, b⁰) of every face of `mesh` with the
/// director operator at the angles `angles` (one per edge of
/// `mesh.topology().edges()`).
#[track_caller]
pub fn rest_forms_of(
    mesh: &TriMesh,
    variant: DirectorVariant,
    angles: &[f64],
) -> (Vec<Matrix2<f64>>, Vec<Matrix2<f64>>) {
    let topology = mesh.topology();
    assert_eq!(angles.len(), topology.edges().len(), "one angle per edge");
    let x = mesh.positions();
    mesh.faces()
        .iter()
        .zip(topology.opposite_vertices())
        .zip(topology.face_edges())
        .map(|((face, opp), edges)| {
            let v: [Vector3<f64>; 3] = face.map(|i| x[i]);
            let heights: [f64; 3] = std::array::from_fn(|e| {
                let (a, b) = (face[(e + 1) % 3], face[(e + 2) % 3]);
                let q = opp[e].map_or(x[face[e]], |q| x[q]);
                let mut hinge = [0.0; 12];
                for (k, p) in [x[face[e]], x[a], x[b], q].iter().enumerate() {
                    hinge[3 * k..3 * k + 3].copy_from_slice(p.as_slice());
                }
                director_edge_height(
                    DirectorEdge {
                        x: &hinge,
                        theta: angles[edges[e]],
                        sign: edge_sign(a, b),
                        interior: opp[e].is_some(),
                    },
                    variant,
                )
            });
            (
                first_fundamental_form(&v),
                second_form_from_heights(&heights),
            )
        })
        .unzip()
}

/// "No growth" for a director shell: ā = a⁰, b̄ = b⁰ of `mesh` with all
/// angles zero (every director bisects its two rest normals), so the rest
/// mesh with zero angles has zero energy and zero gradient.
pub fn rest_state_from_rest_mesh(
    mesh: &TriMesh,
    variant: DirectorVariant,
    thickness: f64,
    material: StVK,
) -> Result<ShellRestState> {
    let angles = vec![0.0; mesh.topology().edges().len()];
    let (a0, b0) = rest_forms_of(mesh, variant, &angles);
    let n = a0.len();
    ShellRestState::try_new(a0, b0, vec![thickness; n], vec![material; n])
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::Dual2SVec64;

    const HINGE: [f64; 12] = [
        0.1, -0.9, 0.2, 1.0, 0.1, -0.1, -0.2, 0.8, 0.05, -0.9, -0.3, 0.6,
    ];

    #[test]
    fn derivatives_match_dual_numbers_of_the_whole_height() {
        for variant in [DirectorVariant::Tan, DirectorVariant::Sin] {
            for (interior, sign) in [(true, 1.0), (true, -1.0), (false, -1.0)] {
                let whole = |y: SVector<Dual2SVec64<13>, 13>| {
                    let x: [Dual2SVec64<13>; 12] = std::array::from_fn(|k| y[k]);
                    let h = altitude_generic(&x);
                    let half = if interior {
                        half_dihedral_generic(&x)
                    } else {
                        Dual2SVec64::from_re(0.0)
                    };
                    let psi = half + y[12] * sign;
                    match variant {
                        DirectorVariant::Tan => -h * psi.tan(),
                        DirectorVariant::Sin => -h * psi.sin(),
                    }
                };
                let mut y = SVector::<f64, 13>::zeros();
                y.fixed_rows_mut::<12>(0).copy_from_slice(&HINGE);
                y[12] = 0.2;
                let (value, gradient, hessian) = num_dual::hessian(whole, &y);
                let edge = DirectorEdge {
                    x: &HINGE,
                    theta: 0.2,
                    sign,
                    interior,
                };
                let d = director_edge_height_derivatives(edge, variant, true);
                assert!((d.value - value).abs() < 1e-14);
                assert!((d.value - director_edge_height(edge, variant)).abs() < 1e-15);
                assert!((d.gradient - gradient).norm() < 1e-12 * gradient.norm());
                assert!((d.hessian - hessian).norm() < 1e-11 * hessian.norm());
                let g = director_edge_height_derivatives(edge, variant, false);
                // First- and second-order duals round differently.
                assert!((g.gradient - d.gradient).norm() < 1e-14 * d.gradient.norm());
                assert_eq!(g.hessian, SMatrix::<f64, 13, 13>::zeros());
            }
        }
    }

    #[test]
    fn sin_at_zero_angle_is_the_unit_average_height() {
        use crate::midedge::{MidEdgeNormals, edge_height};
        let v = |k: usize| Vector3::new(HINGE[3 * k], HINGE[3 * k + 1], HINGE[3 * k + 2]);
        let averaged = edge_height(&v(0), &v(1), &v(2), &v(3), MidEdgeNormals::UnitAverage);
        let edge = DirectorEdge {
            x: &HINGE,
            theta: 0.0,
            sign: 1.0,
            interior: true,
        };
        let director = director_edge_height(edge, DirectorVariant::Sin);
        assert!((averaged - director).abs() < 1e-14, "{averaged} {director}");
        assert!(averaged.abs() > 0.1, "the hinge is folded");
    }
}
