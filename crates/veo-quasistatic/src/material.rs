//! Lamé parameters per point and their conversion from Young's modulus and
//! Poisson's ratio.
//!
//! The thesis parameterises the Neo-Hookean material by a pair of Lamé
//! parameters $(\mu_i, \lambda_i)$ per point (thesis §4.2.3, eq. 4.4). With
//! Young's modulus $E$ and Poisson's ratio $\nu$,
//! $\mu = E / (2(1+\nu))$ and $\lambda = E\nu / ((1+\nu)(1-2\nu))$; conversely
//! $E = \mu(3\lambda + 2\mu)/(\lambda + \mu)$ and
//! $\nu = \lambda / (2(\lambda + \mu))$.

use crate::error::{Result, VeoError};

/// The Lamé parameters of one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LameParameters {
    /// Shear modulus μ.
    pub mu: f64,
    /// First Lamé parameter λ.
    pub lambda: f64,
}

impl LameParameters {
    /// From Young's modulus `young` and Poisson's ratio `poisson`.
    ///
    /// # Errors
    /// [`VeoError::InvalidParameter`] unless `young > 0` and
    /// `−1 < poisson < 0.5`, all finite.
    pub fn from_young_poisson(young: f64, poisson: f64) -> Result<Self> {
        if !(young.is_finite() && young > 0.0) {
            return Err(VeoError::InvalidParameter {
                name: "young",
                value: young,
                reason: "must be finite and > 0",
            });
        }
        if !(poisson > -1.0 && poisson < 0.5) {
            return Err(VeoError::InvalidParameter {
                name: "poisson",
                value: poisson,
                reason: "must lie in (-1, 0.5)",
            });
        }
        Ok(Self {
            mu: young / (2.0 * (1.0 + poisson)),
            lambda: young * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson)),
        })
    }

    /// Young's modulus $E = \mu(3\lambda + 2\mu)/(\lambda + \mu)$.
    pub fn young(&self) -> f64 {
        self.mu * (3.0 * self.lambda + 2.0 * self.mu) / (self.lambda + self.mu)
    }

    /// Poisson's ratio $\nu = \lambda / (2(\lambda + \mu))$.
    pub fn poisson(&self) -> f64 {
        self.lambda / (2.0 * (self.lambda + self.mu))
    }
}

/// Lamé parameters of every point of a reference cloud, validated: all
/// finite and positive.
#[derive(Debug, Clone, PartialEq)]
pub struct LameField {
    mu: Vec<f64>,
    lambda: Vec<f64>,
}

impl LameField {
    /// A field from per-point μ and λ.
    ///
    /// # Errors
    /// [`VeoError::FieldLength`] if the lengths differ;
    /// [`VeoError::InvalidValue`] (lowest point) if a value is not finite
    /// and positive.
    pub fn try_new(mu: Vec<f64>, lambda: Vec<f64>) -> Result<Self> {
        if lambda.len() != mu.len() {
            return Err(VeoError::FieldLength {
                name: "lambda",
                len: lambda.len(),
                expected: mu.len(),
            });
        }
        for (name, values) in [("mu", &mu), ("lambda", &lambda)] {
            if let Some((point, &value)) = values
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && **v > 0.0))
            {
                return Err(VeoError::InvalidValue {
                    name,
                    point,
                    value,
                    reason: "Lamé parameters must be finite and > 0",
                });
            }
        }
        Ok(Self { mu, lambda })
    }

    /// The same parameters at `len` points.
    ///
    /// # Errors
    /// As [`try_new`](Self::try_new).
    pub fn homogeneous(len: usize, lame: LameParameters) -> Result<Self> {
        Self::try_new(vec![lame.mu; len], vec![lame.lambda; len])
    }

    /// Per-point Young's modulus and Poisson's ratio.
    ///
    /// # Errors
    /// As [`try_new`](Self::try_new) and
    /// [`LameParameters::from_young_poisson`].
    pub fn from_young_poisson(young: &[f64], poisson: &[f64]) -> Result<Self> {
        if poisson.len() != young.len() {
            return Err(VeoError::FieldLength {
                name: "poisson",
                len: poisson.len(),
                expected: young.len(),
            });
        }
        let (mut mu, mut lambda) = (Vec::with_capacity(young.len()), Vec::new());
        for (&e, &nu) in young.iter().zip(poisson) {
            let p = LameParameters::from_young_poisson(e, nu)?;
            mu.push(p.mu);
            lambda.push(p.lambda);
        }
        Self::try_new(mu, lambda)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.mu.len()
    }

    /// Whether the field is empty.
    pub fn is_empty(&self) -> bool {
        self.mu.is_empty()
    }

    /// μ per point.
    pub fn mu(&self) -> &[f64] {
        &self.mu
    }

    /// λ per point.
    pub fn lambda(&self) -> &[f64] {
        &self.lambda
    }

    /// The parameters of point `i`.
    pub fn get(&self, i: usize) -> LameParameters {
        LameParameters {
            mu: self.mu[i],
            lambda: self.lambda[i],
        }
    }

    /// Young's modulus per point.
    pub fn young_moduli(&self) -> Vec<f64> {
        (0..self.len()).map(|i| self.get(i).young()).collect()
    }
}
