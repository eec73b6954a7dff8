//! Subdivided icosahedra.

use std::collections::HashMap;

use nalgebra::Vector3;

use super::require_positive;
use crate::error::{Error, Result};
use crate::mesh::TriMesh;

/// Level 12 already has 1.7 · 10⁸ vertices (4 GB of positions); a larger
/// level is a mistake, rejected before it exhausts memory.
const MAX_SUBDIVISIONS: usize = 12;

/// A sphere of `radius` centred at the origin: an icosahedron whose faces are
/// split `subdivisions` times into four, with every new vertex projected
/// radially onto the sphere. Normals point outwards.
///
/// The first 12 vertices are the icosahedron's; each subdivision appends the
/// edge midpoints in the order the faces first meet them. The mesh has
/// 10 · 4ˢ + 2 vertices, 20 · 4ˢ faces and 30 · 4ˢ edges, genus 0, no
/// boundary. Its area converges to 4π r² and its volume to (4/3) π r³ with
/// error O(4⁻ˢ) (quadratic in the edge length).
///
/// Fails with [`Error::InvalidParameter`] if `radius` is not finite and
/// positive or `subdivisions > 12`.
pub fn icosphere(radius: f64, subdivisions: usize) -> Result<TriMesh> {
    require_positive("radius", radius)?;
    if subdivisions > MAX_SUBDIVISIONS {
        return Err(Error::InvalidParameter {
            name: "subdivisions",
            value: subdivisions.to_string(),
            reason: "at most 12 subdivisions are supported",
        });
    }
    // The golden ratio puts the 12 vertices on three orthogonal golden
    // rectangles.
    let phi = 0.5 * (1.0 + 5.0_f64.sqrt());
    let mut unit: Vec<Vector3<f64>> = [
        [-1.0, phi, 0.0],
        [1.0, phi, 0.0],
        [-1.0, -phi, 0.0],
        [1.0, -phi, 0.0],
        [0.0, -1.0, phi],
        [0.0, 1.0, phi],
        [0.0, -1.0, -phi],
        [0.0, 1.0, -phi],
        [phi, 0.0, -1.0],
        [phi, 0.0, 1.0],
        [-phi, 0.0, -1.0],
        [-phi, 0.0, 1.0],
    ]
    .iter()
    .map(|p| Vector3::from(*p).normalize())
    .collect();
    let mut faces: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        // Keyed by the sorted edge, so both faces of an edge share its
        // midpoint; the map is only queried, never iterated, so the vertex
        // order does not depend on hashing.
        let mut midpoints: HashMap<[usize; 2], usize> = HashMap::new();
        let mut midpoint = |a: usize, b: usize, unit: &mut Vec<Vector3<f64>>| {
            *midpoints.entry([a.min(b), a.max(b)]).or_insert_with(|| {
                unit.push((unit[a] + unit[b]).normalize());
                unit.len() - 1
            })
        };
        let mut refined = Vec::with_capacity(4 * faces.len());
        for &[a, b, c] in &faces {
            let ab = midpoint(a, b, &mut unit);
            let bc = midpoint(b, c, &mut unit);
            let ca = midpoint(c, a, &mut unit);
            refined.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = refined;
    }
    let positions = unit.into_iter().map(|p| p * radius).collect();
    TriMesh::try_new(positions, faces)
}
