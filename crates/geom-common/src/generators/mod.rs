//! Deterministic mesh generators with resolution parameters, and seeded
//! perturbations of their vertices.
//!
//! Every generator returns a validated [`TriMesh`] (built by
//! [`TriMesh::try_new`]) and rejects unusable parameters with
//! [`Error::InvalidParameter`]. The same parameters always give the same
//! vertex order, face order and bit-identical positions.
//!
//! Orientation: flat meshes lie in z = 0 with counter-clockwise faces seen
//! from +z (normals along +z); closed and tubular meshes have outward normals.
//!
//! | generator | domain | vertices | faces |
//! |---|---|---|---|
//! | [`grid`] | \[0, w\] × \[0, h\] | (nx + 1)(ny + 1) | 2 nx ny |
//! | [`disk`] | disk of radius r | 1 + 3 n (n + 1) | 6 n² |
//! | [`annulus`], [`half_annulus`] | (half) ring | see [`annulus`] | see [`annulus`] |
//! | [`cylinder`] | open tube along z | n_around (n_along + 1) | 2 n_around n_along |
//! | [`icosphere`] | sphere of radius r | 10 · 4ˢ + 2 | 20 · 4ˢ |

mod cylinder;
mod disk;
mod grid;
mod icosphere;
mod jitter;

pub use cylinder::cylinder;
pub use disk::{annulus, disk, half_annulus};
pub use grid::{DiagonalPattern, grid};
pub use icosphere::icosphere;
pub use jitter::{MIN_AREA_FRACTION, jitter_interior, perturb_along_normals};

#[cfg(doc)]
use crate::TriMesh;
use crate::error::{Error, Result};

/// Fails unless `value` is finite and strictly positive.
fn require_positive(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value: value.to_string(),
            reason: "must be finite and positive",
        })
    }
}

/// Fails unless `value >= min`; `reason` states the requirement.
fn require_at_least(
    name: &'static str,
    value: usize,
    min: usize,
    reason: &'static str,
) -> Result<()> {
    if value >= min {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value: value.to_string(),
            reason,
        })
    }
}
