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

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use num_dual::{Dual2SVec64, DualNum};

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
#[derive(Debug, Clone, PartialEq)]
pub struct EdgeHeightDerivatives {
    /// cₑ.
    pub value: f64,
    /// ∂cₑ/∂x.
    pub gradient: SVector<f64, 12>,
    /// ∂²cₑ/∂x².
    pub hessian: SMatrix<f64, 12, 12>,
}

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

fn pack(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>, q: &Vector3<f64>) -> [f64; 12] {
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
            let x = SVector::<f64, 12>::from_column_slice(&pack(p, a, b, q));
            num_dual::gradient(
                |xd: SVector<num_dual::DualSVec64<12>, 12>| {
                    let arr: [num_dual::DualSVec64<12>; 12] = std::array::from_fn(|k| xd[k]);
                    edge_height_generic(&arr, normals)
                },
                &x,
            )
        }
    }
}

/// Derivatives by second-order forward-mode dual numbers.
pub fn dual_derivatives(x: &[f64; 12], normals: MidEdgeNormals) -> EdgeHeightDerivatives {
    let x = SVector::<f64, 12>::from_column_slice(x);
    let (value, gradient, hessian) = num_dual::hessian(
        |xd: SVector<Dual2SVec64<12>, 12>| {
            let arr: [Dual2SVec64<12>; 12] = std::array::from_fn(|k| xd[k]);
            edge_height_generic(&arr, normals)
        },
        &x,
    );
    EdgeHeightDerivatives {
        value,
        gradient,
        hessian,
    }
}

/// The cross-product matrix [u]× with [u]× w = u × w.
fn skew(u: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -u.z, u.y, u.z, 0.0, -u.x, -u.y, u.x, 0.0)
}

/// Adds the Hessian of the bilinear form duᵀ K dw to `h`, where
/// u = Σ α_s x_s and w = Σ β_t x_t are combinations of the four vertices.
fn add_bilinear(h: &mut SMatrix<f64, 12, 12>, alpha: [f64; 4], beta: [f64; 4], k: &Matrix3<f64>) {
    for (s, &al) in alpha.iter().enumerate() {
        if al == 0.0 {
            continue;
        }
        for (t, &be) in beta.iter().enumerate() {
            if be == 0.0 {
                continue;
            }
            let block = k * (al * be);
            let mut hst = h.fixed_view_mut::<3, 3>(3 * s, 3 * t);
            hst += block;
            let mut hts = h.fixed_view_mut::<3, 3>(3 * t, 3 * s);
            hts += block.transpose();
        }
    }
}

/// Slot coefficients (p, a, b, q) of the difference vectors u₁ = a − b,
/// u₂ = q − b, u₃ = p − a, w₁ = a − p, w₂ = b − p.
const U1: [f64; 4] = [0.0, 1.0, -1.0, 0.0];
const U2: [f64; 4] = [0.0, 0.0, -1.0, 1.0];
const U3: [f64; 4] = [1.0, -1.0, 0.0, 0.0];
const W1: [f64; 4] = [-1.0, 1.0, 0.0, 0.0];
const W2: [f64; 4] = [-1.0, 0.0, 1.0, 0.0];

/// First-order pieces of cₑ = T/L shared by the gradient and the Hessian.
struct FirstOrder {
    triple: f64,
    grad_t: SVector<f64, 12>,
    len: f64,
    normal: Vector3<f64>,
    js: SMatrix<f64, 3, 12>,
    grad_l: SVector<f64, 12>,
}

fn first_order(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    q: &Vector3<f64>,
) -> FirstOrder {
    let (u1, u2, u3) = (a - b, q - b, p - a);
    let (w1, w2) = (a - p, b - p);
    let triple = u3.dot(&u1.cross(&u2));
    let (g1, g2, g3) = (u2.cross(&u3), u3.cross(&u1), u1.cross(&u2));
    let mut grad_t = SVector::<f64, 12>::zeros();
    for s in 0..4 {
        let g = g1 * U1[s] + g2 * U2[s] + g3 * U3[s];
        grad_t.fixed_rows_mut::<3>(3 * s).copy_from(&g);
    }
    // s = n_f + n_g and its Jacobian: d(u × w) = −[w]× du + [u]× dw.
    let s_vec = w1.cross(&w2) + u1.cross(&u2);
    let len = s_vec.norm();
    let normal = s_vec / len;
    let mut js = SMatrix::<f64, 3, 12>::zeros();
    let (sw1, sw2, su1, su2) = (skew(&w1), skew(&w2), skew(&u1), skew(&u2));
    for slot in 0..4 {
        let block = -sw2 * W1[slot] + sw1 * W2[slot] - su2 * U1[slot] + su1 * U2[slot];
        js.fixed_view_mut::<3, 3>(0, 3 * slot).copy_from(&block);
    }
    let grad_l = js.transpose() * normal;
    FirstOrder {
        triple,
        grad_t,
        len,
        normal,
        js,
        grad_l,
    }
}

/// Closed-form value and gradient of cₑ = T/L: ∇c = ∇T/L − T∇L/L².
fn area_weighted_gradient(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    q: &Vector3<f64>,
) -> (f64, SVector<f64, 12>) {
    let f = first_order(p, a, b, q);
    (
        f.triple / f.len,
        f.grad_t / f.len - f.grad_l * (f.triple / (f.len * f.len)),
    )
}

/// Closed-form derivatives of cₑ = T/L, L = |s|, s = n_f + n_g.
///
/// With u₁ = a − b, u₂ = q − b, u₃ = p − a (so T = u₃·(u₁ × u₂)) and
/// w₁ = a − p, w₂ = b − p (so n_f = w₁ × w₂):
/// ∇c = ∇T/L − T∇L/L², ∇L = J_sᵀ n̂,
/// ∇²c = ∇²T/L − (∇T∇Lᵀ + ∇L∇Tᵀ)/L² − T∇²L/L² + 2T∇L∇Lᵀ/L³,
/// ∇²L = J_sᵀ(I − n̂n̂ᵀ)J_s/L + ∇²(n̂·s)|_{n̂ fixed}.
fn area_weighted_derivatives(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    q: &Vector3<f64>,
) -> EdgeHeightDerivatives {
    let f = first_order(p, a, b, q);
    let (u1, u2, u3) = (a - b, q - b, p - a);
    let mut hess_t = SMatrix::<f64, 12, 12>::zeros();
    add_bilinear(&mut hess_t, U1, U2, &(-skew(&u3)));
    add_bilinear(&mut hess_t, U1, U3, &skew(&u2));
    add_bilinear(&mut hess_t, U2, U3, &(-skew(&u1)));
    let projector = Matrix3::identity() - f.normal * f.normal.transpose();
    let mut hess_l = f.js.transpose() * projector * f.js / f.len;
    // ∇²(m·(u × w)) for fixed m: the bilinear form −duᵀ[m]× dw.
    let minus_skew_n = -skew(&f.normal);
    add_bilinear(&mut hess_l, W1, W2, &minus_skew_n);
    add_bilinear(&mut hess_l, U1, U2, &minus_skew_n);

    let (t, len) = (f.triple, f.len);
    let value = t / len;
    let gradient = f.grad_t / len - f.grad_l * (t / (len * len));
    let cross_term = f.grad_t * f.grad_l.transpose();
    let hessian = hess_t / len
        - (cross_term + cross_term.transpose()) / (len * len)
        - hess_l * (t / (len * len))
        + f.grad_l * f.grad_l.transpose() * (2.0 * t / (len * len * len));
    EdgeHeightDerivatives {
        value,
        gradient,
        hessian,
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
