//! Squared distances of contact primitives, by closest feature.
//!
//! A contact pair is four points: a point and a triangle `[p, a, b, c]`, or
//! two edges `[a, b, c, d]`. Their distance is one of four smooth formulas,
//! chosen by where the closest points lie (Li et al. 2020, "Incremental
//! Potential Contact", §4 and their supplement):
//!
//! - point–point `‖p − q‖²`;
//! - point–edge `‖(a − p) × (b − p)‖² / ‖b − a‖²`;
//! - point–plane `((p − a)·n)² / ‖n‖²`, `n = (b − a) × (c − a)`;
//! - line–line `((a − c)·n)² / ‖n‖²`, `n = (b − a) × (d − c)`.
//!
//! Each formula is exact inside its region and the regions meet where the
//! closest points change feature, so the squared distance is continuous and,
//! away from parallel edges, C¹ across them. [`DistanceKind`] names the
//! formula and which of the four points it reads; the classification is made
//! once per evaluation from the current positions and the derivatives are
//! those of the chosen formula (exact, by forward-mode dual numbers).

use nalgebra::Vector3;
use num_dual::DualNum;

use crate::autodiff::{Derivatives12, derivatives_12};

/// Edges whose directions make `‖e₀ × e₁‖² ≤ PARALLEL ‖e₀‖²‖e₁‖²` are treated
/// as parallel: their closest points are taken at an endpoint.
const PARALLEL: f64 = 1e-10;

/// The two kinds of contact pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum PairKind {
    /// A vertex and a triangle not incident to it: points `[p, a, b, c]`.
    PointTriangle,
    /// Two edges without a common vertex: points `[a, b, c, d]`.
    EdgeEdge,
}

impl PairKind {
    /// The distance formula that holds at `x` (the four points, flat).
    pub fn classify(self, x: &[f64; 12]) -> DistanceKind {
        let v = |k: usize| Vector3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2]);
        let points = [v(0), v(1), v(2), v(3)];
        match self {
            Self::PointTriangle => point_triangle_kind(&points),
            Self::EdgeEdge => edge_edge_kind(&points),
        }
    }
}

/// The formula of a pair's squared distance and the points (indices into the
/// pair's four) it reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DistanceKind {
    /// `‖x_i − x_j‖²`.
    PointPoint([usize; 2]),
    /// Point `i` to the line through `j` and `k`.
    PointEdge([usize; 3]),
    /// Point `i` to the plane through `j`, `k`, `l`.
    PointPlane([usize; 4]),
    /// The line through `i`, `j` to the line through `k`, `l`.
    LineLine([usize; 4]),
}

/// The closest feature of triangle `[a, b, c]` to `p`, for points
/// `[p, a, b, c]`, by the Voronoi regions of the triangle's vertices and edges
/// (Ericson, "Real-Time Collision Detection", §5.1.5).
pub fn point_triangle_kind(x: &[Vector3<f64>; 4]) -> DistanceKind {
    let [p, a, b, c] = x;
    let (ab, ac) = (b - a, c - a);
    let ap = p - a;
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return DistanceKind::PointPoint([0, 1]);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return DistanceKind::PointPoint([0, 2]);
    }
    if d1 * d4 - d3 * d2 <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return DistanceKind::PointEdge([0, 1, 2]);
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return DistanceKind::PointPoint([0, 3]);
    }
    if d5 * d2 - d1 * d6 <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return DistanceKind::PointEdge([0, 1, 3]);
    }
    if d3 * d6 - d5 * d4 <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return DistanceKind::PointEdge([0, 2, 3]);
    }
    if ab.cross(&ac).norm_squared() <= PARALLEL * ab.norm_squared() * ac.norm_squared() {
        // A sliver: the plane is ill-defined, the nearest edge is not.
        return nearest_of(x, [[0, 1, 2], [0, 1, 3], [0, 2, 3]]);
    }
    DistanceKind::PointPlane([0, 1, 2, 3])
}

/// The closest features of edges `[a, b]` and `[c, d]`, for points
/// `[a, b, c, d]`, from the clamped closest-point parameters of the two
/// segments (Ericson §5.1.9). Parallel edges take an endpoint.
pub fn edge_edge_kind(x: &[Vector3<f64>; 4]) -> DistanceKind {
    let [a, b, c, d] = x;
    let (e0, e1, r) = (b - a, d - c, a - c);
    let (l0, l1) = (e0.norm_squared(), e1.norm_squared());
    let (cross0, cross1, along) = (e0.dot(&r), e1.dot(&r), e0.dot(&e1));
    let denom = l0 * l1 - along * along;
    let mut s = if denom > PARALLEL * l0 * l1 {
        ((along * cross1 - cross0 * l1) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (along * s + cross1) / l1;
    if t < 0.0 {
        t = 0.0;
        s = (-cross0 / l0).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((along - cross0) / l0).clamp(0.0, 1.0);
    }
    let end = |u: f64, first: usize| if u == 0.0 { first } else { first + 1 };
    let interior = |u: f64| u > 0.0 && u < 1.0;
    match (interior(s), interior(t)) {
        (true, true) if denom > PARALLEL * l0 * l1 => DistanceKind::LineLine([0, 1, 2, 3]),
        (true, true) => nearest_of(x, [[0, 2, 3], [1, 2, 3], [2, 0, 1], [3, 0, 1]]),
        (false, true) => DistanceKind::PointEdge([end(s, 0), 2, 3]),
        (true, false) => DistanceKind::PointEdge([end(t, 2), 0, 1]),
        (false, false) => DistanceKind::PointPoint([end(s, 0), end(t, 2)]),
    }
}

/// The point–edge formula with the smallest value among `options`.
fn nearest_of<const N: usize>(x: &[Vector3<f64>; 4], options: [[usize; 3]; N]) -> DistanceKind {
    let flat: [f64; 12] = std::array::from_fn(|k| x[k / 3][k % 3]);
    let mut best = DistanceKind::PointEdge(options[0]);
    let mut best_value = f64::INFINITY;
    for o in options {
        let kind = DistanceKind::PointEdge(o);
        let value = squared_distance(kind, &flat);
        if value < best_value {
            (best, best_value) = (kind, value);
        }
    }
    best
}

/// The squared distance of formula `kind` at `x` (four points, flat), for any
/// scalar type.
pub fn squared_distance_generic<D: DualNum + Copy>(kind: DistanceKind, x: &[D; 12]) -> D {
    let v = |k: usize| [x[3 * k], x[3 * k + 1], x[3 * k + 2]];
    let sub = |u: [D; 3], w: [D; 3]| [u[0] - w[0], u[1] - w[1], u[2] - w[2]];
    let dot = |u: [D; 3], w: [D; 3]| u[0] * w[0] + u[1] * w[1] + u[2] * w[2];
    let cross = |u: [D; 3], w: [D; 3]| {
        [
            u[1] * w[2] - u[2] * w[1],
            u[2] * w[0] - u[0] * w[2],
            u[0] * w[1] - u[1] * w[0],
        ]
    };
    match kind {
        DistanceKind::PointPoint([i, j]) => {
            let r = sub(v(i), v(j));
            dot(r, r)
        }
        DistanceKind::PointEdge([i, j, k]) => {
            let n = cross(sub(v(j), v(i)), sub(v(k), v(i)));
            let e = sub(v(k), v(j));
            dot(n, n) / dot(e, e)
        }
        DistanceKind::PointPlane([i, j, k, l]) => {
            let n = cross(sub(v(k), v(j)), sub(v(l), v(j)));
            let h = dot(sub(v(i), v(j)), n);
            h * h / dot(n, n)
        }
        DistanceKind::LineLine([i, j, k, l]) => {
            let n = cross(sub(v(j), v(i)), sub(v(l), v(k)));
            let h = dot(sub(v(i), v(k)), n);
            h * h / dot(n, n)
        }
    }
}

/// The squared distance of formula `kind` at `x`.
pub fn squared_distance(kind: DistanceKind, x: &[f64; 12]) -> f64 {
    squared_distance_generic(kind, x)
}

/// The squared distance of formula `kind` at `x` with its gradient and
/// Hessian (exact, by dual numbers).
pub fn squared_distance_derivatives(kind: DistanceKind, x: &[f64; 12]) -> Derivatives12 {
    derivatives_12(|xd| squared_distance_generic(kind, xd), x)
}

/// Edges closer to parallel than sin²θ = `MOLLIFIER_ANGLE` have their
/// contact faded out (Li et al. 2020, §4.3: ε_× = 10⁻³ ‖e₀‖²‖e₁‖²).
const MOLLIFIER_ANGLE: f64 = 1e-3;

/// The edge–edge mollifier m = −r² + 2r for r < 1 and 1 beyond, with
/// r = ‖e₀ × e₁‖² / (ε ‖e₀‖²‖e₁‖²), for points `[a, b, c, d]`: C¹, and 0 at
/// parallel edges, where the edge–edge distance changes formula without a
/// unique gradient; there the vertex–face pairs carry the contact.
pub fn edge_mollifier_generic<D: DualNum<Primitive = f64> + Copy>(x: &[D; 12]) -> D {
    let v = |k: usize| [x[3 * k], x[3 * k + 1], x[3 * k + 2]];
    let sub = |u: [D; 3], w: [D; 3]| [u[0] - w[0], u[1] - w[1], u[2] - w[2]];
    let dot = |u: [D; 3], w: [D; 3]| u[0] * w[0] + u[1] * w[1] + u[2] * w[2];
    let (e0, e1) = (sub(v(1), v(0)), sub(v(3), v(2)));
    let n = [
        e0[1] * e1[2] - e0[2] * e1[1],
        e0[2] * e1[0] - e0[0] * e1[2],
        e0[0] * e1[1] - e0[1] * e1[0],
    ];
    let r = dot(n, n) / (dot(e0, e0) * dot(e1, e1) * MOLLIFIER_ANGLE);
    if r.re() >= 1.0 {
        D::one()
    } else {
        r * (D::one() * 2.0 - r)
    }
}

/// The edge–edge mollifier with its gradient and Hessian.
pub fn edge_mollifier_derivatives(x: &[f64; 12]) -> Derivatives12 {
    derivatives_12(edge_mollifier_generic, x)
}
