//! The air-stream load: per-point forces fᵢ of a compressed-air jet on the
//! surface points facing it (the forces of thesis eq. 4.6, §4.3.1).
//!
//! The jet leaves the nozzle at `nozzle` along the unit direction d̂. For a
//! point x, let s = (x − nozzle)·d̂ be its distance along the axis and
//! r = |x − nozzle − s d̂| its distance from the axis. The pressure is
//!
//! $$p(x) = p_0 \exp\!\left(-\frac{r^2}{2\sigma^2}\right) \exp(-s/L)
//! \quad (s > 0), \qquad p(x) = 0 \quad (s \le 0),$$
//!
//! a Gaussian profile of width σ across the axis decaying with length L
//! along it (L = ∞: no decay); nothing acts behind the nozzle. A surface
//! point i with outward unit normal n̂ᵢ and area Aᵢ receives the force
//!
//! $$\mathbf f_i = p(x_i)\, A_i \max(0, -\hat n_i\cdot\hat d)\, \hat d,$$
//!
//! along the jet, scaled by the cosine of the incidence, so points whose
//! normal does not face the nozzle (n̂ᵢ·d̂ ≥ 0) get nothing. There is no
//! shadowing: a facing point behind another part of the object is loaded
//! too. Areas are Aᵢ = Vᵢ^{2/3} on surface points and 0 inside
//! ([`surface_areas`]) unless given otherwise. SI units: p₀ in pascals,
//! lengths in metres, forces in newtons.

use geom_common::neighborhood::Neighborhoods;
use nalgebra::Vector3;
use rayon::prelude::*;

use crate::data::{DataError, DataResult};

/// A compressed-air jet (see the module docs for the pressure and forces).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirStream {
    /// Nozzle position.
    pub nozzle: Vector3<f64>,
    /// Unit jet direction d̂.
    pub direction: Vector3<f64>,
    /// Pressure p₀ on the axis at the nozzle, Pa.
    pub magnitude: f64,
    /// Gaussian width σ of the jet, m.
    pub radius: f64,
    /// Decay length L along the axis, m (`f64::INFINITY`: no decay).
    pub decay_length: f64,
}

impl AirStream {
    /// A jet from `nozzle` along `direction` (normalised here).
    ///
    /// Fails unless the position is finite, the direction finite and
    /// non-zero, `magnitude ≥ 0` finite, `radius > 0` finite and
    /// `decay_length > 0` (infinity allowed).
    pub fn try_new(
        nozzle: Vector3<f64>,
        direction: Vector3<f64>,
        magnitude: f64,
        radius: f64,
        decay_length: f64,
    ) -> DataResult<Self> {
        let invalid = |name, value: String, reason| DataError::InvalidParameter {
            name,
            value,
            reason,
        };
        if !nozzle.iter().all(|c| c.is_finite()) {
            return Err(invalid("nozzle", format!("{nozzle:?}"), "must be finite"));
        }
        let length = direction.norm();
        if !(length.is_finite() && length > 0.0) {
            return Err(invalid(
                "direction",
                format!("{direction:?}"),
                "must be finite and non-zero",
            ));
        }
        if !(magnitude.is_finite() && magnitude >= 0.0) {
            return Err(invalid(
                "magnitude",
                magnitude.to_string(),
                "must be finite and ≥ 0",
            ));
        }
        if !(radius.is_finite() && radius > 0.0) {
            return Err(invalid(
                "radius",
                radius.to_string(),
                "must be finite and > 0",
            ));
        }
        if decay_length.is_nan() || decay_length <= 0.0 {
            return Err(invalid(
                "decay_length",
                decay_length.to_string(),
                "must be > 0 (infinity: no decay)",
            ));
        }
        Ok(Self {
            nozzle,
            direction: direction / length,
            magnitude,
            radius,
            decay_length,
        })
    }

    /// The pressure p(x) of the module docs.
    pub fn pressure(&self, x: &Vector3<f64>) -> f64 {
        let offset = x - self.nozzle;
        let s = offset.dot(&self.direction);
        if s <= 0.0 {
            return 0.0;
        }
        let r2 = (offset - s * self.direction).norm_squared();
        self.magnitude
            * (-r2 / (2.0 * self.radius * self.radius)).exp()
            * (-s / self.decay_length).exp()
    }

    /// The force fᵢ on every point, from positions, outward unit normals and
    /// areas (0 for interior points). Fails if the lengths differ.
    pub fn forces(
        &self,
        positions: &[Vector3<f64>],
        normals: &[Vector3<f64>],
        areas: &[f64],
    ) -> DataResult<Vec<Vector3<f64>>> {
        check_length("normals", normals.len(), positions.len())?;
        check_length("areas", areas.len(), positions.len())?;
        Ok(positions
            .par_iter()
            .zip(normals)
            .zip(areas)
            .map(|((x, n), &area)| {
                let facing = (-n.dot(&self.direction)).max(0.0);
                if facing == 0.0 || area == 0.0 {
                    return Vector3::zeros();
                }
                self.direction * (self.pressure(x) * area * facing)
            })
            .collect())
    }
}

fn check_length(name: &'static str, found: usize, expected: usize) -> DataResult<()> {
    if found == expected {
        Ok(())
    } else {
        Err(DataError::LengthMismatch {
            name,
            found,
            expected,
        })
    }
}

/// Point areas Aᵢ = Vᵢ^{2/3} on surface points and 0 elsewhere.
pub fn surface_areas(volumes: &[f64], surface: &[bool]) -> DataResult<Vec<f64>> {
    check_length("surface", surface.len(), volumes.len())?;
    Ok(volumes
        .iter()
        .zip(surface)
        .map(|(&v, &on_surface)| if on_surface { v.cbrt().powi(2) } else { 0.0 })
        .collect())
}

/// Outward normals of surface points estimated from the cloud: n̂ᵢ is the
/// unit vector from the centroid of the `k` nearest points of the whole
/// cloud to xᵢ (the centroid lies inside the object near its boundary). It
/// is the exact normal of a flat face when the neighbours are symmetric
/// about the normal line, e.g. complete distance shells of a lattice
/// (k = 17 on a cubic lattice), and roughly the bisector on an edge. Interior points, and points whose centroid coincides with
/// them, get a zero normal and so no air-stream force.
pub fn estimate_normals(
    positions: &[Vector3<f64>],
    surface: &[bool],
    k: usize,
) -> DataResult<Vec<Vector3<f64>>> {
    check_length("surface", surface.len(), positions.len())?;
    let neighbourhoods = Neighborhoods::k_nearest(positions, k)?;
    Ok((0..positions.len())
        .into_par_iter()
        .map(|i| {
            let neighbours = neighbourhoods.neighbours(i);
            if !surface[i] || neighbours.is_empty() {
                return Vector3::zeros();
            }
            let centroid = neighbours
                .iter()
                .map(|&j| positions[j])
                .sum::<Vector3<f64>>()
                / neighbours.len() as f64;
            (positions[i] - centroid)
                .try_normalize(0.0)
                .unwrap_or_else(Vector3::zeros)
        })
        .collect())
}
