//! Coupling constraints: weighted averages of samples held at moving targets.

use nalgebra::{DMatrixViewMut, Vector3};

use super::ConstraintSet;
use crate::error::{IsometryError, Result};

/// Groups of three constraints `(Σ_a w_a y_a − t) / ℓ = 0`: a weighted
/// average of a few samples follows a target `t` (thesis §3.5, skin coupled
/// to a substrate by "average-position constraints"). The length scale `ℓ`
/// (e.g. the sample spacing) makes the violation a relative strain.
#[derive(Debug, Clone)]
pub struct CouplingConstraints {
    nodes: Vec<Vec<usize>>,
    weights: Vec<Vec<f64>>,
    targets: Vec<Vector3<f64>>,
    length_scale: f64,
}

impl CouplingConstraints {
    /// Couplings of `nodes[c]` with `weights[c]` (normalised to sum 1) at
    /// initial targets `targets[c]`; sample indices are checked against
    /// `num_samples`.
    ///
    /// # Errors
    /// [`IsometryError::Length`] for mismatched lists,
    /// [`IsometryError::SampleOutOfRange`], and
    /// [`IsometryError::InvalidParameter`] for non-positive weight sums or
    /// length scale.
    pub fn new(
        num_samples: usize,
        nodes: Vec<Vec<usize>>,
        mut weights: Vec<Vec<f64>>,
        targets: Vec<Vector3<f64>>,
        length_scale: f64,
    ) -> Result<Self> {
        crate::error::positive("length_scale", length_scale)?;
        for (name, len) in [
            ("coupling weights", weights.len()),
            ("coupling targets", targets.len()),
        ] {
            if len != nodes.len() {
                return Err(IsometryError::Length {
                    name,
                    len,
                    expected: nodes.len(),
                });
            }
        }
        for (ns, ws) in nodes.iter().zip(&mut weights) {
            if ws.len() != ns.len() {
                return Err(IsometryError::Length {
                    name: "coupling weights",
                    len: ws.len(),
                    expected: ns.len(),
                });
            }
            if let Some(&index) = ns.iter().find(|&&n| n >= num_samples) {
                return Err(IsometryError::SampleOutOfRange {
                    what: "coupling",
                    index,
                    num_samples,
                });
            }
            let sum: f64 = ws.iter().sum();
            crate::error::positive("coupling weight sum", sum)?;
            ws.iter_mut().for_each(|w| *w /= sum);
        }
        Ok(Self {
            nodes,
            weights,
            targets,
            length_scale,
        })
    }

    /// The weighted average of coupling `c` at positions `y`.
    pub fn average(&self, c: usize, y: &[Vector3<f64>]) -> Vector3<f64> {
        self.nodes[c]
            .iter()
            .zip(&self.weights[c])
            .map(|(&n, &w)| y[n] * w)
            .sum()
    }

    /// The target of coupling `c`.
    pub fn target(&self, c: usize) -> Vector3<f64> {
        self.targets[c]
    }

    /// Moves the target of coupling `c`.
    pub fn set_target(&mut self, c: usize, target: Vector3<f64>) {
        self.targets[c] = target;
    }
}

impl ConstraintSet for CouplingConstraints {
    fn num_groups(&self) -> usize {
        self.nodes.len()
    }

    fn rows(&self) -> usize {
        3
    }

    fn nodes(&self, g: usize) -> &[usize] {
        &self.nodes[g]
    }

    fn evaluate(&self, g: usize, y: &[Vector3<f64>], values: &mut [f64], jacobian: &mut [f64]) {
        let r = (self.average(g, y) - self.targets[g]) / self.length_scale;
        values.copy_from_slice(r.as_slice());
        let n = self.nodes[g].len();
        jacobian.fill(0.0);
        for (a, &w) in self.weights[g].iter().enumerate() {
            for k in 0..3 {
                jacobian[k * 3 * n + 3 * a + k] = w / self.length_scale;
            }
        }
    }

    fn hessian(
        &self,
        _: usize,
        _: &[Vector3<f64>],
        _: &[f64],
        mut hessian: DMatrixViewMut<'_, f64>,
    ) {
        hessian.fill(0.0);
    }

    fn violation(&self, g: usize, y: &[Vector3<f64>]) -> f64 {
        ((self.average(g, y) - self.targets[g]) / self.length_scale).norm()
    }
}
