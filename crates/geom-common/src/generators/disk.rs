//! Disks and (half) annuli triangulated between concentric vertex rings.

use std::cmp::Ordering;
use std::f64::consts::{PI, TAU};

use nalgebra::Vector3;

use super::{require_at_least, require_positive};
use crate::error::{Error, Result};
use crate::mesh::TriMesh;

/// A disk of `radius` centred at the origin in z = 0, triangulated by
/// hexagonal rings.
///
/// Vertex 0 is the centre; ring `k = 1..=rings` holds vertices
/// `1 + 3k(k − 1) ..< 1 + 3k(k + 1)`, 6k of them at radius `k · radius / rings`
/// and angles `2π t / (6k)`, `t = 0..6k`, counter-clockwise from +x. Ring 1 is
/// joined to the centre by a fan; consecutive rings are joined by the strip
/// described in [`annulus`], which here reproduces the classic hexagonal
/// pattern (six sectors, ring vertices interleaving). Faces are
/// counter-clockwise seen from +z.
///
/// The mesh has 1 + 3 rings (rings + 1) vertices, 6 rings² faces and one
/// boundary loop (the 6 · rings vertices of the outer ring). Its area is that
/// of the inscribed polygons, π r² (1 − O(rings⁻²)).
///
/// Fails with [`Error::InvalidParameter`] if `radius` is not finite and
/// positive or `rings` is zero.
pub fn disk(radius: f64, rings: usize) -> Result<TriMesh> {
    require_positive("radius", radius)?;
    require_at_least("rings", rings, 1, "the disk needs at least one ring")?;

    let mut positions = vec![Vector3::zeros()];
    let mut ring_starts = vec![0];
    for k in 1..=rings {
        ring_starts.push(positions.len());
        push_ring(
            &mut positions,
            k as f64 * radius / rings as f64,
            6 * k,
            RingShape::Full,
        );
    }
    let mut faces = Vec::with_capacity(6 * rings * rings);
    for t in 0..6 {
        faces.push([0, 1 + t, 1 + (t + 1) % 6]);
    }
    for k in 2..=rings {
        let inner: Vec<usize> = (ring_starts[k - 1]..ring_starts[k]).collect();
        let outer: Vec<usize> = (ring_starts[k]..ring_starts[k] + 6 * k).collect();
        zip_rings(&positions, &inner, &outer, RingShape::Full, &mut faces);
    }
    TriMesh::try_new(positions, faces)
}

/// An annulus `r_inner ≤ |x| ≤ r_outer` in z = 0 with `rings` layers of
/// near-equilateral triangles.
///
/// The radial spacing is `h = (r_outer − r_inner) / rings`; vertex ring
/// `k = 0..=rings` lies at radius `r_k = r_inner + k h` and has
/// `n_k = max(3, round(6 r_k / h))` vertices at angles `2π t / n_k`,
/// `t = 0..n_k`, so the vertices per ring grow with the circumference and the
/// spacing along a ring is about `(π/3) h ≈ 1.05 h`, the density of the
/// hexagonal [`disk`] (for `r_inner → 0` the counts become exactly `6k`).
/// Rings are stored inner to outer, each counter-clockwise from +x.
///
/// Consecutive rings are joined by a strip of `n_k + n_{k+1}` triangles
/// built by walking both rings counter-clockwise together and always
/// advancing along the ring whose next vertex has the smaller angle; where
/// both next vertices have the same angle the quad is split along its shorter
/// diagonal. Faces are counter-clockwise seen from +z.
///
/// Because the ring counts are proportional to the radii, the inner and
/// outer polygons miss the same area to leading order, (π³/54) h², so for
/// radii where `6 r / h` is an integer the area error is O(h⁴), not O(h²).
///
/// The mesh has Σ n_k vertices, Σ_{k < rings} (n_k + n_{k+1}) faces, Euler
/// characteristic 0 and two boundary loops. A punctured disk is an annulus
/// with a small `r_inner`.
///
/// Fails with [`Error::InvalidParameter`] if a radius is not finite and
/// positive, `r_inner ≥ r_outer`, or `rings` is zero.
pub fn annulus(r_inner: f64, r_outer: f64, rings: usize) -> Result<TriMesh> {
    annulus_with_shape(r_inner, r_outer, rings, RingShape::Full)
}

/// The half `y ≥ 0` of an [`annulus`]: a "C"-shaped strip, the shape of the
/// bilayer pasta experiments.
///
/// Vertex ring `k = 0..=rings` at radius `r_k = r_inner + k h`,
/// `h = (r_outer − r_inner) / rings`, has `n_k + 1` vertices at angles
/// `π t / n_k`, `t = 0..=n_k`, with `n_k = max(2, round(3 r_k / h))` (the
/// spacing of [`annulus`]); the end points lie exactly on the x axis.
/// Consecutive rings are joined as in [`annulus`]. Faces are
/// counter-clockwise seen from +z.
///
/// The mesh has Σ (n_k + 1) vertices, Σ_{k < rings} (n_k + n_{k+1}) faces and
/// one boundary loop (it is a topological disk). Its area tends to
/// π (r_outer² − r_inner²) / 2.
///
/// Fails like [`annulus`].
pub fn half_annulus(r_inner: f64, r_outer: f64, rings: usize) -> Result<TriMesh> {
    annulus_with_shape(r_inner, r_outer, rings, RingShape::Half)
}

/// Whether a ring is a closed circle or the half circle y ≥ 0.
#[derive(Clone, Copy, PartialEq, Eq)]
enum RingShape {
    Full,
    Half,
}

fn annulus_with_shape(
    r_inner: f64,
    r_outer: f64,
    rings: usize,
    shape: RingShape,
) -> Result<TriMesh> {
    require_positive("r_inner", r_inner)?;
    require_positive("r_outer", r_outer)?;
    if r_inner >= r_outer {
        return Err(Error::InvalidParameter {
            name: "r_inner",
            value: r_inner.to_string(),
            reason: "must be smaller than r_outer",
        });
    }
    require_at_least("rings", rings, 1, "the annulus needs at least one ring")?;

    let h = (r_outer - r_inner) / rings as f64;
    let mut positions = Vec::new();
    let mut ring_vertices: Vec<Vec<usize>> = Vec::with_capacity(rings + 1);
    for k in 0..=rings {
        // The outer radius is set exactly instead of accumulating `h`.
        let radius = if k == rings {
            r_outer
        } else {
            r_inner + k as f64 * h
        };
        let segments = match shape {
            RingShape::Full => ((6.0 * radius / h).round() as usize).max(3),
            RingShape::Half => ((3.0 * radius / h).round() as usize).max(2),
        };
        let start = positions.len();
        push_ring(&mut positions, radius, segments, shape);
        ring_vertices.push((start..positions.len()).collect());
    }
    let mut faces = Vec::new();
    for pair in ring_vertices.windows(2) {
        zip_rings(&positions, &pair[0], &pair[1], shape, &mut faces);
    }
    TriMesh::try_new(positions, faces)
}

/// Appends a ring of `segments` segments at `radius`: `segments` vertices
/// around the full circle, or `segments + 1` from angle 0 to π for a half ring.
fn push_ring(positions: &mut Vec<Vector3<f64>>, radius: f64, segments: usize, shape: RingShape) {
    match shape {
        RingShape::Full => {
            for t in 0..segments {
                let angle = TAU * t as f64 / segments as f64;
                positions.push(Vector3::new(
                    radius * angle.cos(),
                    radius * angle.sin(),
                    0.0,
                ));
            }
        }
        RingShape::Half => {
            positions.push(Vector3::new(radius, 0.0, 0.0));
            for t in 1..segments {
                let angle = PI * t as f64 / segments as f64;
                positions.push(Vector3::new(
                    radius * angle.cos(),
                    radius * angle.sin(),
                    0.0,
                ));
            }
            // Exactly on the axis, so the two straight sides are straight.
            positions.push(Vector3::new(-radius, 0.0, 0.0));
        }
    }
}

/// Triangulates the strip between two concentric rings whose vertices are
/// evenly spaced in angle from angle 0 (see [`push_ring`]), appending
/// counter-clockwise faces (the inner ring has the smaller radius).
///
/// Both rings are walked counter-clockwise; each step advances along the ring
/// whose next vertex has the smaller angle, comparing the angle fractions
/// `(a + 1) / m` and `(b + 1) / n` exactly in integers. When both next
/// vertices have the same angle, the quad they close is split along its
/// shorter diagonal (this makes the hexagonal disk's sector corners valence 6).
fn zip_rings(
    positions: &[Vector3<f64>],
    inner: &[usize],
    outer: &[usize],
    shape: RingShape,
    faces: &mut Vec<[usize; 3]>,
) {
    let (m, n) = match shape {
        RingShape::Full => (inner.len(), outer.len()),
        RingShape::Half => (inner.len() - 1, outer.len() - 1),
    };
    let at = |ring: &[usize], index: usize| ring[index % ring.len()];
    let (mut a, mut b) = (0, 0);
    while a < m || b < n {
        let advance_outer = if a == m {
            true
        } else if b == n {
            false
        } else {
            match ((b + 1) * m).cmp(&((a + 1) * n)) {
                Ordering::Less => true,
                Ordering::Greater => false,
                Ordering::Equal => {
                    let to_outer = positions[at(outer, b + 1)] - positions[at(inner, a)];
                    let to_inner = positions[at(inner, a + 1)] - positions[at(outer, b)];
                    to_outer.norm_squared() < to_inner.norm_squared()
                }
            }
        };
        if advance_outer {
            faces.push([at(inner, a), at(outer, b), at(outer, b + 1)]);
            b += 1;
        } else {
            faces.push([at(inner, a), at(outer, b), at(inner, a + 1)]);
            a += 1;
        }
    }
}
