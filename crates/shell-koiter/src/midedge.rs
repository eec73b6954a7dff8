//! Mid-edge normals and the edge heights cₑ that build the second form.
//!
//! For face f = (v₀, v₁, v₂), let n̂ₑ be the mid-edge normal of the edge
//! opposite vᵥ (thesis §2.3). Offsetting every edge of f along its mid-edge
//! normal by ε moves vertex vᵥ by ε(n̂ₑ₊₁ + n̂ₑ₊₂ − n̂ₑ) and changes the first
//! form by −2ε b + O(ε²), which gives
//!
//! b₁₁ = 2 (n̂₁ − n̂₀)·e₁, b₂₂ = 2 (n̂₂ − n̂₀)·e₂, b₁₂ = b₂₁ = 2 (n̂₁ − n̂₀)·e₂
//!
//! with e₁ = v₁ − v₀, e₂ = v₂ − v₀: the thesis prints ½ where the offset
//! construction gives 2 (erratum). Because n̂ₑ is orthogonal to its edge, each
//! product reduces to one *edge height* cₑ = n̂ₑ·(vₑ − vₑ₊₁), the height of
//! the opposite vertex over the edge measured along n̂ₑ, and
//!
//! b = 2 [[c₀ + c₁, c₀], [c₀, c₀ + c₂]].
//!
//! On a boundary edge n̂ₑ is the face normal, so cₑ = 0 identically.
//!
//! ## Local layout
//! An edge height depends on four vertices, twelve coordinates:
//! `[p, a, b, q]`, where (a, b) is the edge as face f traverses it, p the
//! vertex of f opposite it, and q the vertex opposite it in the neighbouring
//! face (b, a, q).

use geom_common::autodiff::{Derivatives12, derivatives_12, gradient_12};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use num_dual::DualNum;

/// How a mid-edge normal combines the normals of the edge's two faces.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MidEdgeNormals {
    /// Normalise the sum of the two faces' unnormalised normals (cross
    /// products), so larger faces weigh more: the default, as in the paper's
    /// reference implementation.
    #[default]
    AreaWeighted,
    /// Normalise the sum of the two faces' unit normals.
    UnitAverage,
}

/// An edge height with its gradient and Hessian in the local layout
/// `[p, a, b, q]`.
pub type EdgeHeightDerivatives = Derivatives12;

/// The edge height cₑ = n̂ₑ·(p − a) of an interior edge, for any scalar type
/// (plain `f64` or dual numbers). `x` holds `[p, a, b, q]`.
///
/// Since n_f = (a − p) × (b − p) is orthogonal to p − a, only the neighbour's
/// normal n_g = (a − b) × (q − b) contributes to the numerator:
/// cₑ = T / |n_f + n_g| (area-weighted) or cₑ = (T / |n_g|) / |n̂_f + n̂_g|
/// (unit average), with the triple product T = n_g·(p − a).
pub fn edge_height_generic<D: DualNum + Copy>(x: &[D; 12], normals: MidEdgeNormals) -> D {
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
    let triple = dot(n_g, sub(p, a));
    match normals {
        MidEdgeNormals::AreaWeighted => {
            let s = [n_f[0] + n_g[0], n_f[1] + n_g[1], n_f[2] + n_g[2]];
            triple / dot(s, s).sqrt()
        }
        MidEdgeNormals::UnitAverage => {
            let lf = dot(n_f, n_f).sqrt();
            let lg = dot(n_g, n_g).sqrt();
            let s = [
                n_f[0] / lf + n_g[0] / lg,
                n_f[1] / lf + n_g[1] / lg,
                n_f[2] / lf + n_g[2] / lg,
            ];
            triple / lg / dot(s, s).sqrt()
        }
    }
}

/// The edge height of an interior edge from its four vertices.
pub fn edge_height(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    q: &Vector3<f64>,
    normals: MidEdgeNormals,
) -> f64 {
    edge_height_generic(&pack(p, a, b, q), normals)
}

/// The hinge (p, a, b, q) as one 12-vector `[p, a, b, q]`.
pub(crate) fn pack(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    q: &Vector3<f64>,
) -> [f64; 12] {
    let mut x = [0.0; 12];
    for (k, v) in [p, a, b, q].into_iter().enumerate() {
        x[3 * k..3 * k + 3].copy_from_slice(v.as_slice());
    }
    x
}

/// The edge height with its gradient and Hessian.
///
/// Area-weighted normals use the closed forms below; unit-average normals
/// are differentiated with second-order dual numbers (`num-dual`), exact to
/// round-off but slower.
pub fn edge_height_derivatives(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    q: &Vector3<f64>,
    normals: MidEdgeNormals,
) -> EdgeHeightDerivatives {
    match normals {
        MidEdgeNormals::AreaWeighted => area_weighted_derivatives(p, a, b, q),
        MidEdgeNormals::UnitAverage => dual_derivatives(&pack(p, a, b, q), normals),
    }
}

/// The edge height with its gradient only (no Hessian), for gradient
/// assembly.
pub fn edge_height_gradient(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    q: &Vector3<f64>,
    normals: MidEdgeNormals,
) -> (f64, SVector<f64, 12>) {
    match normals {
        MidEdgeNormals::AreaWeighted => area_weighted_gradient(p, a, b, q),
        MidEdgeNormals::UnitAverage => {
            gradient_12(|xd| edge_height_generic(xd, normals), &pack(p, a, b, q))
        }
    }
}

/// Derivatives by second-order forward-mode dual numbers.
pub fn dual_derivatives(x: &[f64; 12], normals: MidEdgeNormals) -> EdgeHeightDerivatives {
    derivatives_12(|xd| edge_height_generic(xd, normals), x)
}

/// The cross-product matrix [u]× with [u]× w = u × w.
fn skew(u: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -u.z, u.y, u.z, 0.0, -u.x, -u.y, u.x, 0.0)
}

/// Slot coefficients (p, a, b, q) of the difference vectors u₁ = a − b,
/// u₂ = q − b, u₃ = p − a, w₁ = a − p, w₂ = b − p.
const U1: [f64; 4] = [0.0, 1.0, -1.0, 0.0];
const U2: [f64; 4] = [0.0, 0.0, -1.0, 1.0];
const U3: [f64; 4] = [1.0, -1.0, 0.0, 0.0];
const W1: [f64; 4] = [-1.0, 1.0, 0.0, 0.0];
const W2: [f64; 4] = [-1.0, 0.0, 1.0, 0.0];

/// αₛβₜ − αₜβₛ: the coefficient of K in block (s, t) of the Hessian of the
/// bilinear form (Σ αₛ dxₛ)ᵀ K (Σ βₜ dxₜ) for a skew-symmetric K.
fn antisym(alpha: &[f64; 4], beta: &[f64; 4], s: usize, t: usize) -> f64 {
    alpha[s] * beta[t] - alpha[t] * beta[s]
}

/// The area-weighted edge height cₑ = T/L with its first-order pieces, per
/// vertex slot of `[p, a, b, q]`.
///
/// With u₁ = a − b, u₂ = q − b, u₃ = p − a (T = u₃·(u₁ × u₂)) and
/// s = n_f + n_g = (a − p) × (b − p) + u₁ × u₂, L = |s|, n̂ = s/L: the
/// Jacobian of s is J_s = [[rₚ]×, [rₐ]×, [r_b]×, [r_q]×] with
/// r = (b − a, p − q, q − p, a − b), so ∇L = J_sᵀn̂ has blocks n̂ × rₛ.
struct AreaWeighted {
    value: f64,
    inv_len: f64,
    normal: Vector3<f64>,
    u: [Vector3<f64>; 3],
    r: [Vector3<f64>; 4],
    /// mₛ = (∇L)ₛ / L.
    m: [Vector3<f64>; 4],
    /// (∇c)ₛ = (∇T)ₛ/L − c mₛ.
    grad: [Vector3<f64>; 4],
}

impl AreaWeighted {
    fn new(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>, q: &Vector3<f64>) -> Self {
        let u = [a - b, q - b, p - a];
        let n_g = u[0].cross(&u[1]);
        let triple = u[2].dot(&n_g);
        let s = (a - p).cross(&(b - p)) + n_g;
        let inv_len = 1.0 / s.norm();
        let normal = s * inv_len;
        let value = triple * inv_len;
        // ∂T/∂u₁ = u₂ × u₃, ∂T/∂u₂ = u₃ × u₁, ∂T/∂u₃ = u₁ × u₂.
        let dt = [u[1].cross(&u[2]), u[2].cross(&u[0]), n_g];
        let r = [b - a, p - q, q - p, a - b];
        let m = r.map(|r| normal.cross(&r) * inv_len);
        let grad = std::array::from_fn(|k| {
            (dt[0] * U1[k] + dt[1] * U2[k] + dt[2] * U3[k]) * inv_len - m[k] * value
        });
        Self {
            value,
            inv_len,
            normal,
            u,
            r,
            m,
            grad,
        }
    }

    fn gradient(&self) -> SVector<f64, 12> {
        let mut g = SVector::<f64, 12>::zeros();
        for (k, gk) in self.grad.iter().enumerate() {
            g.fixed_rows_mut::<3>(3 * k).copy_from(gk);
        }
        g
    }

    /// The Hessian of c = T/L, regrouped as
    ///
    /// ∇²c = (1/L)(∇²T − c ∇²(n̂·s)|_{n̂ fixed}) − (c/L²) J_sᵀJ_s + c m mᵀ − (∇c mᵀ + m ∇cᵀ)
    ///
    /// using ∇²L = J_sᵀ(I − n̂n̂ᵀ)J_s/L + ∇²(n̂·s)|_{n̂ fixed}. The first term
    /// is bilinear in the difference vectors, so its (s, t) block is
    /// [ωₛₜ]×/L; the second has blocks (J_sᵀJ_s)ₛₜ = (rₛ·rₜ)I − rₜrₛᵀ.
    fn hessian(&self) -> SMatrix<f64, 12, 12> {
        let (c, k) = (self.value, self.inv_len);
        let [u1, u2, u3] = &self.u;
        let cn = self.normal * c;
        let mut h = SMatrix::<f64, 12, 12>::zeros();
        for s in 0..4 {
            for t in 0..4 {
                let omega = (cn - u3) * antisym(&U1, &U2, s, t) + u2 * antisym(&U1, &U3, s, t)
                    - u1 * antisym(&U2, &U3, s, t)
                    + cn * antisym(&W1, &W2, s, t);
                let (rs, rt) = (&self.r[s], &self.r[t]);
                let jtj = Matrix3::from_diagonal_element(rs.dot(rt)) - rt * rs.transpose();
                let block = skew(&omega) * k - jtj * (c * k * k)
                    + (self.m[s] * c - self.grad[s]) * self.m[t].transpose()
                    - self.m[s] * self.grad[t].transpose();
                h.fixed_view_mut::<3, 3>(3 * s, 3 * t).copy_from(&block);
            }
        }
        h
    }
}

/// Closed-form value and gradient of cₑ = T/L: ∇c = ∇T/L − T∇L/L².
fn area_weighted_gradient(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    q: &Vector3<f64>,
) -> (f64, SVector<f64, 12>) {
    let f = AreaWeighted::new(p, a, b, q);
    (f.value, f.gradient())
}

/// Closed-form derivatives of cₑ = T/L, L = |s|, s = n_f + n_g
/// (see [`AreaWeighted`]).
fn area_weighted_derivatives(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    q: &Vector3<f64>,
) -> EdgeHeightDerivatives {
    let f = AreaWeighted::new(p, a, b, q);
    EdgeHeightDerivatives {
        value: f.value,
        gradient: f.gradient(),
        hessian: f.hessian(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> [Vector3<f64>; 4] {
        [
            Vector3::new(0.1, -0.9, 0.2),
            Vector3::new(1.0, 0.1, -0.1),
            Vector3::new(-0.2, 0.8, 0.05),
            Vector3::new(-0.9, -0.3, 0.6),
        ]
    }

    #[test]
    fn closed_form_matches_dual_numbers() {
        let [p, a, b, q] = sample();
        let closed = area_weighted_derivatives(&p, &a, &b, &q);
        let dual = dual_derivatives(&pack(&p, &a, &b, &q), MidEdgeNormals::AreaWeighted);
        let (value, gradient) = area_weighted_gradient(&p, &a, &b, &q);
        assert_eq!((value, gradient), (closed.value, closed.gradient));
        let (_, dual_gradient) = edge_height_gradient(&p, &a, &b, &q, MidEdgeNormals::UnitAverage);
        let unit = dual_derivatives(&pack(&p, &a, &b, &q), MidEdgeNormals::UnitAverage);
        assert!((dual_gradient - unit.gradient).norm() < 1e-14 * unit.gradient.norm());
        assert!((closed.value - dual.value).abs() < 1e-14);
        assert!((closed.gradient - dual.gradient).norm() < 1e-12 * dual.gradient.norm());
        assert!((closed.hessian - dual.hessian).norm() < 1e-11 * dual.hessian.norm());
        assert!(
            dual.hessian.norm() > 0.1,
            "the check compares something non-trivial"
        );
    }

    #[test]
    fn height_of_a_flat_hinge_vanishes_and_folding_changes_its_sign() {
        let p = Vector3::new(0.5, -1.0, 0.0);
        let a = Vector3::new(0.0, 0.0, 0.0);
        let b = Vector3::new(1.0, 0.0, 0.0);
        for normals in [MidEdgeNormals::AreaWeighted, MidEdgeNormals::UnitAverage] {
            let flat = edge_height(&p, &a, &b, &Vector3::new(0.5, 1.0, 0.0), normals);
            assert!(flat.abs() < 1e-15);
            let up = edge_height(&p, &a, &b, &Vector3::new(0.5, 1.0, 0.3), normals);
            let down = edge_height(&p, &a, &b, &Vector3::new(0.5, 1.0, -0.3), normals);
            assert!(up * down < 0.0 && (up + down).abs() < 1e-14, "{up} {down}");
        }
    }
}
