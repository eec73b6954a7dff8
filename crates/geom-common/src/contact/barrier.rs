//! The log barrier of Incremental Potential Contact (Li et al. 2020, eq. 6),
//! in the squared distance and made dimensionless.
//!
//! With ŝ = d̂² the squared activation distance and r = s/ŝ,
//!
//! b(s) = −(r − 1)² ln r  for 0 < s < ŝ,   0 for s ≥ ŝ,   +∞ for s ≤ 0.
//!
//! It is C² at s = ŝ (value, slope and curvature vanish there), positive and
//! decreasing inside, and infinite at contact, so a line search that keeps
//! the energy finite keeps every pair apart. A stiffness κ (joules) scales it.

/// The barrier b(s) for a given activation distance d̂.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Barrier {
    activation: f64,
    squared_activation: f64,
}

impl Barrier {
    /// The barrier that acts below distance `activation` = d̂ > 0.
    pub fn new(activation: f64) -> Self {
        Self {
            activation,
            squared_activation: activation * activation,
        }
    }

    /// d̂.
    pub fn activation(&self) -> f64 {
        self.activation
    }

    /// ŝ = d̂².
    pub fn squared_activation(&self) -> f64 {
        self.squared_activation
    }

    /// b(s).
    pub fn value(&self, s: f64) -> f64 {
        if s <= 0.0 {
            return f64::INFINITY;
        }
        let r = s / self.squared_activation;
        if r >= 1.0 {
            0.0
        } else {
            -(r - 1.0) * (r - 1.0) * r.ln()
        }
    }

    /// (b, db/ds, d²b/ds²) at `s` > 0; all zero for s ≥ ŝ.
    pub fn derivatives(&self, s: f64) -> (f64, f64, f64) {
        let r = s / self.squared_activation;
        if r >= 1.0 {
            return (0.0, 0.0, 0.0);
        }
        let (u, ln) = (r - 1.0, r.ln());
        let value = -u * u * ln;
        let slope = -2.0 * u * ln - u * u / r;
        let curvature = -2.0 * ln - 4.0 * u / r + u * u / (r * r);
        let inv = 1.0 / self.squared_activation;
        (value, slope * inv, curvature * inv * inv)
    }
}
