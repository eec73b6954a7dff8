//! Open tubes.

use std::f64::consts::TAU;

use nalgebra::Vector3;

use super::{require_at_least, require_positive};
use crate::error::Result;
use crate::mesh::TriMesh;

/// An open tube of `radius` around the z axis from z = 0 to z = `length`,
/// with `n_around` vertices per ring and `n_along` rows of cells.
///
/// Vertex `j · n_around + i` sits at angle `2π i / n_around` (from +x towards
/// +y) and height `j · length / n_along`, `j = 0..=n_along`. Each cell
/// `(i, j)` is split along the diagonal from `(i, j)` to `(i + 1, j + 1)`
/// into `[(i, j), (i + 1, j), (i + 1, j + 1)]` and
/// `[(i, j), (i + 1, j + 1), (i, j + 1)]`, so all normals point away from the
/// axis.
///
/// The mesh has n_around (n_along + 1) vertices, 2 n_around n_along faces,
/// n_around (3 n_along + 1) edges, two boundary loops (at z = 0 and
/// z = `length`), Euler characteristic 0 and genus 0.
///
/// Fails with [`crate::Error::InvalidParameter`] if a size is not finite and
/// positive, `n_around < 3` or `n_along` is zero.
pub fn cylinder(radius: f64, length: f64, n_around: usize, n_along: usize) -> Result<TriMesh> {
    require_positive("radius", radius)?;
    require_positive("length", length)?;
    require_at_least(
        "n_around",
        n_around,
        3,
        "a tube needs at least three vertices around",
    )?;
    require_at_least("n_along", n_along, 1, "a tube needs at least one row")?;

    let mut positions = Vec::with_capacity(n_around * (n_along + 1));
    for j in 0..=n_along {
        let z = j as f64 * length / n_along as f64;
        for i in 0..n_around {
            let angle = TAU * i as f64 / n_around as f64;
            positions.push(Vector3::new(radius * angle.cos(), radius * angle.sin(), z));
        }
    }
    let vertex = |i: usize, j: usize| j * n_around + i % n_around;
    let mut faces = Vec::with_capacity(2 * n_around * n_along);
    for j in 0..n_along {
        for i in 0..n_around {
            let (a, b, c, d) = (
                vertex(i, j),
                vertex(i + 1, j),
                vertex(i + 1, j + 1),
                vertex(i, j + 1),
            );
            faces.push([a, b, c]);
            faces.push([a, c, d]);
        }
    }
    TriMesh::try_new(positions, faces)
}
