//! Per-edge length constraints: the locking baselines of thesis §3.3.

use nalgebra::{DMatrixViewMut, Vector3};

use super::ConstraintSet;
use crate::error::{IsometryError, Result};

/// One constraint per edge `(a, b)` with rest length `L`:
/// `g = ‖y_b − y_a‖² / L² − 1 = 0`.
///
/// On all edges of a triangle mesh this is the "most obvious" isometry
/// discretisation, which locks (thesis §3.3: |E| ≈ 3|V| constraints); on
/// the warp and weft edges of a quad grid only, it is the constraint set of
/// Goldenthal et al. 2007, which leaves the diagonals free to shear.
#[derive(Debug, Clone)]
pub struct EdgeConstraints {
    edges: Vec<[usize; 2]>,
    rest_lengths: Vec<f64>,
}

impl EdgeConstraints {
    /// Constraints on `edges` with rest lengths from `rest`.
    ///
    /// # Errors
    /// [`IsometryError::SampleOutOfRange`] for an edge end past `rest`,
    /// [`IsometryError::DegenerateEdge`] for a zero rest length.
    pub fn new(rest: &[Vector3<f64>], edges: Vec<[usize; 2]>) -> Result<Self> {
        let mut rest_lengths = Vec::with_capacity(edges.len());
        for (e, &[a, b]) in edges.iter().enumerate() {
            for index in [a, b] {
                if index >= rest.len() {
                    return Err(IsometryError::SampleOutOfRange {
                        what: "edge",
                        index,
                        num_samples: rest.len(),
                    });
                }
            }
            let length = (rest[b] - rest[a]).norm();
            if length <= 0.0 || !length.is_finite() {
                return Err(IsometryError::DegenerateEdge { edge: e, a, b });
            }
            rest_lengths.push(length);
        }
        Ok(Self {
            edges,
            rest_lengths,
        })
    }

    /// All edges of a triangle mesh.
    pub fn from_mesh(mesh: &geom_common::TriMesh) -> Result<Self> {
        Self::new(mesh.positions(), mesh.topology().edges().to_vec())
    }

    /// The warp and weft edges of an `(nx + 1) × (ny + 1)` vertex lattice
    /// numbered row by row (vertex `j (nx + 1) + i`, as
    /// [`geom_common::generators::grid`] numbers them), without diagonals
    /// (Goldenthal et al. 2007).
    pub fn warp_weft(rest: &[Vector3<f64>], nx: usize, ny: usize) -> Result<Self> {
        let v = |i: usize, j: usize| j * (nx + 1) + i;
        let mut edges = Vec::with_capacity(2 * nx * ny + nx + ny);
        for j in 0..=ny {
            for i in 0..=nx {
                if i < nx {
                    edges.push([v(i, j), v(i + 1, j)]);
                }
                if j < ny {
                    edges.push([v(i, j), v(i, j + 1)]);
                }
            }
        }
        Self::new(rest, edges)
    }

    /// The edges.
    pub fn edges(&self) -> &[[usize; 2]] {
        &self.edges
    }
}

impl ConstraintSet for EdgeConstraints {
    fn num_groups(&self) -> usize {
        self.edges.len()
    }

    fn rows(&self) -> usize {
        1
    }

    fn nodes(&self, g: usize) -> &[usize] {
        &self.edges[g]
    }

    fn evaluate(&self, g: usize, y: &[Vector3<f64>], values: &mut [f64], jacobian: &mut [f64]) {
        let [a, b] = self.edges[g];
        let l2 = self.rest_lengths[g].powi(2);
        let d = y[b] - y[a];
        values[0] = d.norm_squared() / l2 - 1.0;
        let grad = d * (2.0 / l2);
        jacobian[..3].copy_from_slice((-grad).as_slice());
        jacobian[3..].copy_from_slice(grad.as_slice());
    }

    fn hessian(
        &self,
        g: usize,
        _: &[Vector3<f64>],
        multipliers: &[f64],
        mut hessian: DMatrixViewMut<'_, f64>,
    ) {
        let c = 2.0 * multipliers[0] / self.rest_lengths[g].powi(2);
        hessian.fill(0.0);
        for k in 0..3 {
            hessian[(k, k)] = c;
            hessian[(k + 3, k + 3)] = c;
            hessian[(k, k + 3)] = -c;
            hessian[(k + 3, k)] = -c;
        }
    }

    fn violation(&self, g: usize, y: &[Vector3<f64>]) -> f64 {
        let [a, b] = self.edges[g];
        ((y[b] - y[a]).norm() / self.rest_lengths[g] - 1.0).abs()
    }
}
