//! The cotangent Laplacian of a triangle mesh and barycentric vertex areas.
//!
//! For vertices `i ≠ j` joined by an edge with opposite angles α and β,
//! `L_ij = −½ (cot α + cot β)` (one term on boundary edges), and
//! `L_ii = −Σ_{j≠i} L_ij`, so `L` is symmetric positive semi-definite with
//! `L 1 = 0`. With the barycentric lumped areas `Aᵢ` (a third of the area of
//! every face at `i`), `(L y)ᵢ / Aᵢ ≈ −Δy` at interior vertices, and
//! `(L y)ᵢ` is twice the integrated mean-curvature normal of a surface `y`.
//! This is the discrete Laplace–Beltrami operator of the quadratic bending
//! energy of Bergou et al. 2006 (thesis §3.4).

use nalgebra::Vector3;

use crate::mesh::TriMesh;

/// A sparse operator on per-vertex (or per-sample) values in compressed
/// rows, columns sorted within each row: the storage of the cotangent and the
/// meshless Laplacians, which both dereference to it.
#[derive(Debug, Clone, PartialEq)]
pub struct LaplacianRows {
    pub(crate) offsets: Vec<usize>,
    pub(crate) columns: Vec<usize>,
    pub(crate) values: Vec<f64>,
}

impl LaplacianRows {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Columns and values of row `i`, columns ascending (the diagonal among
    /// them); empty for a vertex or sample without neighbours.
    pub fn row(&self, i: usize) -> (&[usize], &[f64]) {
        let range = self.offsets[i]..self.offsets[i + 1];
        (&self.columns[range.clone()], &self.values[range])
    }

    /// `(L y)ᵢ` for every row.
    pub fn apply(&self, y: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        (0..self.len())
            .map(|i| {
                let (cols, vals) = self.row(i);
                cols.iter().zip(vals).map(|(&c, &v)| y[c] * v).sum()
            })
            .collect()
    }
}

/// The cotangent Laplacian of a mesh's rest positions in compressed rows;
/// each row lists its diagonal entry and its edge neighbours, columns sorted.
/// Its rows, `(L y)ᵢ` and sizes are those of [`LaplacianRows`].
#[derive(Debug, Clone, PartialEq)]
pub struct CotanLaplacian {
    rows: LaplacianRows,
}

impl std::ops::Deref for CotanLaplacian {
    type Target = LaplacianRows;

    fn deref(&self) -> &LaplacianRows {
        &self.rows
    }
}

impl CotanLaplacian {
    /// The Laplacian of `mesh` at its current positions. Vertices no face
    /// uses get an empty row.
    pub fn new(mesh: &TriMesh) -> Self {
        let n = mesh.num_vertices();
        let p = mesh.positions();
        let mut entries: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        for face in mesh.faces() {
            for corner in 0..3 {
                let (k, i, j) = (face[corner], face[(corner + 1) % 3], face[(corner + 2) % 3]);
                let (a, b) = (p[i] - p[k], p[j] - p[k]);
                // The mesh validation rejects degenerate faces, so the cross
                // product does not vanish.
                let half = 0.5 * a.dot(&b) / a.cross(&b).norm();
                entries[i].push((j, -half));
                entries[j].push((i, -half));
                entries[i].push((i, half));
                entries[j].push((j, half));
            }
        }
        let mut offsets = Vec::with_capacity(n + 1);
        let mut columns = Vec::new();
        let mut values = Vec::new();
        offsets.push(0);
        for mut row in entries {
            row.sort_by_key(|&(c, _)| c);
            let start = columns.len();
            for (c, v) in row {
                match values.last_mut() {
                    Some(last) if columns.len() > start && columns[columns.len() - 1] == c => {
                        *last += v;
                    }
                    _ => {
                        columns.push(c);
                        values.push(v);
                    }
                }
            }
            offsets.push(columns.len());
        }
        Self {
            rows: LaplacianRows {
                offsets,
                columns,
                values,
            },
        }
    }
}

/// Barycentric lumped vertex areas: a third of the area of every face at the
/// vertex. They sum to the mesh area.
pub fn barycentric_areas(mesh: &TriMesh) -> Vec<f64> {
    let mut areas = vec![0.0; mesh.num_vertices()];
    for (f, face) in mesh.faces().iter().enumerate() {
        let third = mesh.face_area(f) / 3.0;
        for &v in face {
            areas[v] += third;
        }
    }
    areas
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generators::{DiagonalPattern, grid, icosphere, jitter_interior};

    #[test]
    fn rows_sum_to_zero_and_matrix_is_symmetric() {
        let mesh = jitter_interior(
            &grid(1.0, 1.0, 5, 4, DiagonalPattern::Alternating).unwrap(),
            0.3,
            7,
        )
        .unwrap();
        let l = CotanLaplacian::new(&mesh);
        for i in 0..l.len() {
            let (cols, vals) = l.row(i);
            assert!(vals.iter().sum::<f64>().abs() < 1e-12);
            for (&c, &v) in cols.iter().zip(vals) {
                let (cc, cv) = l.row(c);
                let k = cc.iter().position(|&x| x == i).unwrap();
                assert!((cv[k] - v).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn linear_functions_are_harmonic_inside_and_dirichlet_energy_is_exact() {
        // On a flat mesh, L annihilates linear functions at interior vertices,
        // and yᵀ L y = ∫|∇y|² = area · |g|² for y = g · x.
        let mesh = jitter_interior(
            &grid(2.0, 1.0, 6, 5, DiagonalPattern::Fixed).unwrap(),
            0.3,
            3,
        )
        .unwrap();
        let l = CotanLaplacian::new(&mesh);
        let g = Vector3::new(0.3, -1.1, 0.0);
        let y: Vec<Vector3<f64>> = mesh
            .positions()
            .iter()
            .map(|p| Vector3::new(g.dot(p), 0.0, 0.0))
            .collect();
        let ly = l.apply(&y);
        let boundary: std::collections::BTreeSet<usize> = mesh
            .topology()
            .boundary_loops()
            .iter()
            .flatten()
            .copied()
            .collect();
        for (i, v) in ly.iter().enumerate() {
            if !boundary.contains(&i) {
                assert!(v.norm() < 1e-12, "vertex {i}: {v}");
            }
        }
        let energy: f64 = y.iter().zip(&ly).map(|(a, b)| a.dot(b)).sum();
        assert!((energy - 2.0 * g.norm_squared()).abs() < 1e-12, "{energy}");
    }

    #[test]
    fn areas_sum_to_mesh_area_and_sphere_dirichlet_energy() {
        // Unit sphere: Σᵢ yᵢ·(L y)ᵢ → ∫ |∇_S y|² = 2 · 4π for the embedding
        // (to 1 % at subdivision 3), and (L y)ᵢ points along yᵢ (the mean
        // curvature normal, to 0.05 rad).
        let mesh = icosphere(1.0, 3).unwrap();
        let areas = barycentric_areas(&mesh);
        assert!((areas.iter().sum::<f64>() - mesh.area()).abs() < 1e-12);
        let ly = CotanLaplacian::new(&mesh).apply(mesh.positions());
        let energy: f64 = ly.iter().zip(mesh.positions()).map(|(a, b)| a.dot(b)).sum();
        let expected = 8.0 * std::f64::consts::PI;
        assert!(
            (energy / expected - 1.0).abs() < 0.01,
            "{energy} vs {expected}"
        );
        for (i, (v, p)) in ly.iter().zip(mesh.positions()).enumerate() {
            assert!(v.angle(p) < 0.05, "vertex {i}: {v} vs {p}");
        }
    }
}
