//! A ground plane by penalty (thesis §2.3 lists an optional ground; issue
//! "Dynamics and statics").
//!
//! The plane {x : n·x = c} with unit normal n and height c pushes every
//! vertex back to its positive side with the one-sided quadratic penalty
//!
//! E_ground(xᵢ) = (k/2) max(0, c − n·xᵢ)²,
//!
//! gradient −k max(0, c − n·xᵢ) n and Hessian k n nᵀ while the vertex is
//! below the plane (0 above it). The energy is C¹: its Hessian jumps at
//! contact, which Newton's line search tolerates. A vertex of mass λᵢ resting
//! on the plane under gravity g sinks by λᵢ |g·n| / k, which the stiffness k
//! (N/m per vertex) controls. No friction.

use nalgebra::{DMatrixViewMut, Vector3};

use crate::error::{Result, ShellError};

/// The ground plane n·x ≥ c, enforced per vertex by a penalty of stiffness k.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundPlane {
    normal: Vector3<f64>,
    height: f64,
    stiffness: f64,
}

impl GroundPlane {
    /// The plane n·x = `height` with `normal` (any nonzero length; it is
    /// normalised and points to the free side) and penalty `stiffness` k.
    ///
    /// # Errors
    /// [`ShellError::InvalidParameter`] for a normal that is zero or not
    /// finite (`ground.normal`, its length shown), a height that is not finite
    /// (`ground.height`), or a stiffness that is not finite and > 0
    /// (`ground.stiffness`).
    pub fn try_new(normal: Vector3<f64>, height: f64, stiffness: f64) -> Result<Self> {
        let length = normal.norm();
        if !(length.is_finite() && length > 0.0) {
            return Err(ShellError::InvalidParameter {
                name: "ground.normal".into(),
                value: length,
                reason: "must be finite and nonzero (its length is shown)",
            });
        }
        if !height.is_finite() {
            return Err(ShellError::InvalidParameter {
                name: "ground.height".into(),
                value: height,
                reason: "must be finite",
            });
        }
        if !(stiffness.is_finite() && stiffness > 0.0) {
            return Err(ShellError::InvalidParameter {
                name: "ground.stiffness".into(),
                value: stiffness,
                reason: "must be finite and > 0",
            });
        }
        Ok(Self {
            normal: normal / length,
            height,
            stiffness,
        })
    }

    /// The unit normal n.
    pub fn normal(&self) -> &Vector3<f64> {
        &self.normal
    }

    /// The height c.
    pub fn height(&self) -> f64 {
        self.height
    }

    /// The stiffness k.
    pub fn stiffness(&self) -> f64 {
        self.stiffness
    }

    /// Penetration max(0, c − n·x) of the point `x` (`[x, y, z]`).
    pub fn penetration(&self, x: &[f64]) -> f64 {
        let along = self.normal.x * x[0] + self.normal.y * x[1] + self.normal.z * x[2];
        (self.height - along).max(0.0)
    }

    /// Largest penetration over the flat positions `positions`.
    pub fn max_penetration(&self, positions: &[f64]) -> f64 {
        positions
            .chunks_exact(3)
            .map(|x| self.penetration(x))
            .fold(0.0, f64::max)
    }

    /// E_ground of one vertex at `x`.
    pub fn value(&self, x: &[f64]) -> f64 {
        let p = self.penetration(x);
        0.5 * self.stiffness * p * p
    }

    /// Adds ∇E_ground at `x` to the three entries of `grad`.
    pub fn add_gradient(&self, x: &[f64], grad: &mut [f64]) {
        let p = self.penetration(x);
        for (g, n) in grad.iter_mut().zip(self.normal.iter()) {
            *g -= self.stiffness * p * n;
        }
    }

    /// Adds ∇²E_ground at `x` to the 3×3 block `hess` (k n nᵀ in contact).
    pub fn add_hessian(&self, x: &[f64], hess: &mut DMatrixViewMut<'_, f64>) {
        if self.penetration(x) > 0.0 {
            for r in 0..3 {
                for c in 0..3 {
                    hess[(r, c)] += self.stiffness * self.normal[r] * self.normal[c];
                }
            }
        }
    }
}
