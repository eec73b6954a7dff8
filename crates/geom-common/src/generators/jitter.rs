//! Seeded perturbations of a mesh's vertices: in the tangent plane (interior
//! vertices) or along the normals (symmetry breaking of flat shells).

use std::f64::consts::TAU;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::error::{Error, Result};
use crate::mesh::TriMesh;

/// A moved face must keep at least this fraction of its area measured along
/// its original normal; below it the face counts as (nearly) inverted and the
/// offsets of its vertices are halved. Keeps jittered meshes far from the
/// degeneracy tolerance of [`TriMesh::validate`].
pub const MIN_AREA_FRACTION: f64 = 0.1;

/// Halvings of the offsets of a failing face's vertices before they are
/// reset to zero.
const MAX_HALVINGS: usize = 20;

/// Moves every interior vertex of `mesh` by a seeded random offset in its
/// tangent plane; boundary and unreferenced vertices stay where they are.
///
/// The offset of interior vertex `v` is `amplitude · ℓ_v · ρ (cos θ e₁ + sin θ e₂)`
/// with `ℓ_v` the length of the shortest edge at `v`, `(ρ, θ)` uniform in the
/// unit disk and `e₁, e₂` an orthonormal basis of the plane normal to the
/// area-weighted vertex normal. For a flat mesh in z = 0 the basis is exactly
/// {±y, ∓x}, so the mesh stays exactly flat; on a curved mesh vertices leave
/// the surface by O(amplitude² ℓ² / R) for curvature radius R.
///
/// The generator is [`Pcg64`] seeded with `seed`, drawing two numbers per
/// vertex in vertex order (also for vertices that do not move), so the
/// offset of a vertex depends only on the seed, its index and the mesh.
///
/// No face is inverted: while some face keeps less than
/// [`MIN_AREA_FRACTION`] of its area along its original normal, the offsets
/// of its vertices are halved; after 20 halvings they are set to zero, which
/// restores the face. Topology and texture coordinates are kept.
///
/// Fails with [`Error::InvalidParameter`] unless `0 ≤ amplitude < 1`.
pub fn jitter_interior(mesh: &TriMesh, amplitude: f64, seed: u64) -> Result<TriMesh> {
    if !(amplitude.is_finite() && (0.0..1.0).contains(&amplitude)) {
        return Err(Error::InvalidParameter {
            name: "amplitude",
            value: amplitude.to_string(),
            reason: "must lie in [0, 1) (a fraction of the shortest edge at each vertex)",
        });
    }
    let topology = mesh.topology();
    let positions = mesh.positions();
    let fixed = topology.boundary_vertices();

    let mut rng = Pcg64::seed_from_u64(seed);
    let mut offsets = vec![Vector3::zeros(); mesh.num_vertices()];
    for (v, offset) in offsets.iter_mut().enumerate() {
        let rho = rng.random::<f64>().sqrt();
        let theta = TAU * rng.random::<f64>();
        if fixed[v] || topology.vertex_faces(v).is_empty() {
            continue;
        }
        let normal: Vector3<f64> = topology
            .vertex_faces(v)
            .iter()
            .map(|&f| mesh.face_area_normal(f))
            .sum();
        let Some((e1, e2)) = tangent_basis(&normal) else {
            continue;
        };
        let shortest = topology
            .vertex_neighbours(v)
            .iter()
            .map(|&u| (positions[u] - positions[v]).norm())
            .fold(f64::INFINITY, f64::min);
        *offset = amplitude * shortest * rho * (theta.cos() * e1 + theta.sin() * e2);
    }

    let rest_normals: Vec<Vector3<f64>> = (0..mesh.num_faces())
        .map(|f| mesh.face_area_normal(f))
        .collect();
    let mut scale = vec![1.0_f64; mesh.num_vertices()];
    let mut rounds = 0;
    loop {
        let moved: Vec<Vector3<f64>> = positions
            .iter()
            .zip(&offsets)
            .zip(&scale)
            .map(|((p, d), s)| p + *s * d)
            .collect();
        let failing: Vec<usize> = (0..mesh.num_faces())
            .filter(|&f| {
                let [a, b, c] = mesh.faces()[f].map(|v| moved[v]);
                let n = (b - a).cross(&(c - a));
                let n0 = &rest_normals[f];
                // n · n̂₀ ≥ α |n₀|, written without the square root; a NaN
                // comparison counts as failing.
                let keeps_area = n.dot(n0) >= MIN_AREA_FRACTION * n0.norm_squared();
                !keeps_area
            })
            .collect();
        if failing.is_empty() {
            let mut jittered = mesh.clone();
            jittered.set_positions(moved)?;
            return Ok(jittered);
        }
        rounds += 1;
        for f in failing {
            for v in mesh.faces()[f] {
                scale[v] = if rounds > MAX_HALVINGS {
                    0.0
                } else {
                    0.5 * scale[v]
                };
            }
        }
    }
}

/// The flat positions of `mesh` with every vertex moved along its
/// area-weighted normal by a seeded random offset of at most `amplitude`
/// times the mean edge length: the small perturbation that breaks the
/// symmetry of a shell that is flat at rest (thesis §2.5).
///
/// The offset of vertex `v` is `amplitude · ℓ̄ · u n̂_v`, `ℓ̄` the mean edge
/// length and `u` uniform in [−1, 1), drawn from [`Pcg64`] seeded with
/// `seed` in vertex order; vertices without a normal (unreferenced) stay and
/// draw nothing. `amplitude = 0` returns the positions unchanged.
pub fn perturb_along_normals(mesh: &TriMesh, amplitude: f64, seed: u64) -> Vec<f64> {
    let mut x = mesh.flat_positions();
    if amplitude == 0.0 {
        return x;
    }
    let mean_edge = mesh.mean_edge_length();
    let mut normals = vec![Vector3::zeros(); mesh.num_vertices()];
    for (f, face) in mesh.faces().iter().enumerate() {
        let n = mesh.face_area_normal(f);
        for &v in face {
            normals[v] += n;
        }
    }
    let mut rng = Pcg64::seed_from_u64(seed);
    for (v, n) in normals.iter().enumerate() {
        let Some(n) = n.try_normalize(0.0) else {
            continue;
        };
        let offset = n * (amplitude * mean_edge * rng.random_range(-1.0..1.0));
        for d in 0..3 {
            x[3 * v + d] += offset[d];
        }
    }
    x
}

/// An orthonormal basis of the plane normal to `normal`, or `None` if it
/// vanishes. Crossing with the coordinate axis least aligned with the normal
/// keeps the construction exact for axis-aligned normals.
fn tangent_basis(normal: &Vector3<f64>) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let n = normal.try_normalize(0.0)?;
    let axis = n.iamin();
    let e1 = n.cross(&Vector3::ith(axis, 1.0)).normalize();
    let e2 = n.cross(&e1);
    Some((e1, e2))
}
