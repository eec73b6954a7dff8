//! Self-intersections of a triangle mesh: edges that pass through faces they
//! do not share a vertex with. A mesh with none is free of transversal
//! self-intersections (coplanar overlaps are not counted), which is what
//! self-contact keeps and what a test can check.

use nalgebra::Vector3;

use super::candidates::overlapping_edge_faces;

/// Relative size of a determinant below which an edge counts as parallel to
/// a face (and not crossing it).
const PARALLEL: f64 = 1e-12;

/// The (edge, face) pairs of the mesh at `x` (flat positions) where the edge
/// crosses the face's interior, by the Möller–Trumbore test; sorted.
pub fn edge_face_crossings(
    faces: &[[usize; 3]],
    edges: &[[usize; 2]],
    x: &[f64],
) -> Vec<(usize, usize)> {
    let point = |v: usize| Vector3::new(x[3 * v], x[3 * v + 1], x[3 * v + 2]);
    overlapping_edge_faces(faces, edges, x, 0.0)
        .into_iter()
        .filter(|&(e, f)| {
            let [p, q] = edges[e].map(point);
            let [a, b, c] = faces[f].map(point);
            segment_crosses_triangle(&p, &q, &a, &b, &c)
        })
        .collect()
}

/// Whether the segment p–q crosses triangle a, b, c at a point inside both.
fn segment_crosses_triangle(
    p: &Vector3<f64>,
    q: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    c: &Vector3<f64>,
) -> bool {
    let dir = q - p;
    let (e1, e2) = (b - a, c - a);
    let pvec = dir.cross(&e2);
    let det = e1.dot(&pvec);
    if det.abs() <= PARALLEL * dir.norm() * e1.norm() * e2.norm() {
        return false;
    }
    let tvec = p - a;
    let u = tvec.dot(&pvec) / det;
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let qvec = tvec.cross(&e1);
    let v = dir.dot(&qvec) / det;
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let t = e2.dot(&qvec) / det;
    t > 0.0 && t < 1.0
}
