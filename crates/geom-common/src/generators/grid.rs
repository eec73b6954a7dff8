//! Structured triangulations of a rectangle.

use nalgebra::Vector3;

use super::{require_at_least, require_positive};
use crate::error::Result;
use crate::mesh::TriMesh;

/// How [`grid`] splits each rectangular cell into two triangles.
///
/// Cell `(i, j)` (column `i`, row `j`) has corners `(i, j)`, `(i + 1, j)`,
/// `(i + 1, j + 1)` and `(i, j + 1)` in grid coordinates. It is split along
/// one of two diagonals:
/// - the *rising* diagonal from its lower-left corner `(i, j)` to its
///   upper-right corner `(i + 1, j + 1)` (direction (+1, +1)), or
/// - the *falling* diagonal from its lower-right corner `(i + 1, j)` to its
///   upper-left corner `(i, j + 1)` (direction (−1, +1)).
///
/// On an unbounded lattice [`Alternating`](Self::Alternating) and
/// [`UnionJack`](Self::UnionJack) are the same checkerboard shifted by one
/// cell; on a finite grid they differ in where the valence-8 vertices sit
/// (at odd or at even grid coordinates).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DiagonalPattern {
    /// Every cell is split along its rising diagonal. All interior vertices
    /// have valence 6 and every edge has one of three directions.
    Fixed,
    /// Checkerboard: cell `(i, j)` uses the falling diagonal when `i + j` is
    /// even and the rising one when it is odd. The four cells of each 2 × 2
    /// block starting at even `(i, j)` form a diamond around the block centre;
    /// interior vertices alternate between valence 4 and 8.
    Alternating,
    /// Criss-cross: within each 2 × 2 block of cells starting at even `(i, j)`,
    /// the four diagonals meet at the block centre (grid point
    /// `(i + 1, j + 1)`). Equivalently cell `(i, j)` uses the rising diagonal
    /// when `i + j` is even and the falling one when it is odd. No vertices are
    /// added.
    UnionJack,
}

impl DiagonalPattern {
    /// Whether cell `(i, j)` is split along its rising diagonal
    /// `(i, j)`–`(i + 1, j + 1)`.
    pub fn is_rising(self, i: usize, j: usize) -> bool {
        match self {
            DiagonalPattern::Fixed => true,
            DiagonalPattern::Alternating => !(i + j).is_multiple_of(2),
            DiagonalPattern::UnionJack => (i + j).is_multiple_of(2),
        }
    }
}

/// A triangulated rectangle \[0, `width`\] × \[0, `height`\] in z = 0 with
/// `nx` × `ny` cells, each split into two triangles according to `pattern`.
///
/// Grid point `(i, j)`, `0 ≤ i ≤ nx`, `0 ≤ j ≤ ny`, is vertex `j (nx + 1) + i`
/// at `(i · width / nx, j · height / ny, 0)`. Cell `(i, j)` gives faces
/// `2 (j nx + i)` and `2 (j nx + i) + 1`, both counter-clockwise seen from +z:
/// for a rising diagonal `[a, b, c]` and `[a, c, d]`, for a falling one
/// `[a, b, d]` and `[b, c, d]`, where `a, b, c, d` are the corners
/// `(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)`.
///
/// The mesh has (nx + 1)(ny + 1) vertices, 2 nx ny faces,
/// 3 nx ny + nx + ny edges and one boundary loop.
///
/// Fails with [`crate::Error::InvalidParameter`] if a size is not finite and
/// positive or a resolution is zero.
pub fn grid(
    width: f64,
    height: f64,
    nx: usize,
    ny: usize,
    pattern: DiagonalPattern,
) -> Result<TriMesh> {
    require_positive("width", width)?;
    require_positive("height", height)?;
    require_at_least("nx", nx, 1, "the grid needs at least one cell per row")?;
    require_at_least("ny", ny, 1, "the grid needs at least one cell per column")?;

    let mut positions = Vec::with_capacity((nx + 1) * (ny + 1));
    for j in 0..=ny {
        // Dividing the index product keeps the far side exactly at `height`.
        let y = j as f64 * height / ny as f64;
        for i in 0..=nx {
            positions.push(Vector3::new(i as f64 * width / nx as f64, y, 0.0));
        }
    }
    let vertex = |i: usize, j: usize| j * (nx + 1) + i;
    let mut faces = Vec::with_capacity(2 * nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (
                vertex(i, j),
                vertex(i + 1, j),
                vertex(i + 1, j + 1),
                vertex(i, j + 1),
            );
            if pattern.is_rising(i, j) {
                faces.push([a, b, c]);
                faces.push([a, c, d]);
            } else {
                faces.push([a, b, d]);
                faces.push([b, c, d]);
            }
        }
    }
    TriMesh::try_new(positions, faces)
}
