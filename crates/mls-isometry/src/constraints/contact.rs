//! Frictionless contacts with obstacles given by signed distances.

use geom_common::sdf::SignedDistance;
use nalgebra::{DMatrixViewMut, Vector3};

use super::ConstraintSet;

/// One constraint `φ(y_a) / ℓ = 0` per active contact: sample `a` held on
/// the surface of an obstacle with signed distance φ (negative inside). The
/// inequality `φ ≥ 0` is handled by an active set: the time step activates
/// the samples that penetrate and projects them onto the surface
/// (frictionless; a sample that moves away is released at the next step).
/// `ℓ` (e.g. the sample spacing) makes the violation a relative measure.
pub struct ContactConstraints<'a> {
    obstacles: &'a [Box<dyn SignedDistance>],
    /// (sample, obstacle) of each active contact.
    contacts: Vec<([usize; 1], usize)>,
    length_scale: f64,
}

impl<'a> ContactConstraints<'a> {
    /// Contacts `(sample, obstacle index)`.
    pub fn new(
        obstacles: &'a [Box<dyn SignedDistance>],
        contacts: &[(usize, usize)],
        length_scale: f64,
    ) -> Self {
        Self {
            obstacles,
            contacts: contacts.iter().map(|&(a, o)| ([a], o)).collect(),
            length_scale,
        }
    }

    /// The samples of `y` inside some obstacle, with the obstacle (the first
    /// that contains the sample).
    pub fn penetrating(
        obstacles: &[Box<dyn SignedDistance>],
        y: &[Vector3<f64>],
    ) -> Vec<(usize, usize)> {
        y.iter()
            .enumerate()
            .filter_map(|(a, p)| {
                obstacles
                    .iter()
                    .position(|o| o.distance(p) < 0.0)
                    .map(|o| (a, o))
            })
            .collect()
    }
}

impl ConstraintSet for ContactConstraints<'_> {
    fn num_groups(&self) -> usize {
        self.contacts.len()
    }

    fn rows(&self) -> usize {
        1
    }

    fn nodes(&self, g: usize) -> &[usize] {
        &self.contacts[g].0
    }

    fn evaluate(&self, g: usize, y: &[Vector3<f64>], values: &mut [f64], jacobian: &mut [f64]) {
        let ([a], o) = self.contacts[g];
        let (phi, grad, _) = self.obstacles[o].evaluate(&y[a]);
        values[0] = phi / self.length_scale;
        jacobian.copy_from_slice((grad / self.length_scale).as_slice());
    }

    fn hessian(
        &self,
        g: usize,
        y: &[Vector3<f64>],
        multipliers: &[f64],
        mut hessian: DMatrixViewMut<'_, f64>,
    ) {
        let ([a], o) = self.contacts[g];
        let h = self.obstacles[o].hessian(&y[a]) * (multipliers[0] / self.length_scale);
        hessian.copy_from(&h);
    }

    fn violation(&self, g: usize, y: &[Vector3<f64>]) -> f64 {
        let ([a], o) = self.contacts[g];
        (-self.obstacles[o].distance(&y[a])).max(0.0) / self.length_scale
    }
}
