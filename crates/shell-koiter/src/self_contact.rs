//! Self-contact of the shell: the barrier energy of
//! [`geom_common::contact`] added to every step's incremental potential
//! (thesis §2.5, "Inverted Triangles", names a minimum distance kept by
//! continuous collision detection as the remedy for faces folding onto each
//! other; this is that remedy, after Li et al. 2020).
//!
//! Pairs are vertex–face and edge–edge pairs without a common vertex, so a
//! face folding over its neighbour meets the neighbour's far vertex. The
//! barrier acts below a distance d̂ and is infinite at contact; each Newton
//! step is shortened by continuous collision detection so that no pair
//! touches, and each step's pairs are chosen for the motion from the last
//! state to the explicit guess and checked against the state that came out:
//! pairs that came within d̂ on the straight path, or an edge through a face,
//! send the step back to be solved with them
//! ([`crate::dynamics::ShellSimulation`]).

use crate::error::{Result, ShellError};
use crate::rest_state::ShellRestState;

/// The default activation distance is at most this fraction of the shortest
/// rest edge: a vertex is √3/2 of an edge from the nearest face it does not
/// belong to on a regular mesh, and the barrier must not act at rest.
const DISTANCE_PER_EDGE: f64 = 0.25;

/// Self-contact settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelfContactOptions {
    /// Activation distance d̂ (m): pairs closer than this repel.
    pub distance: f64,
    /// Barrier stiffness κ (J).
    pub stiffness: f64,
}

impl SelfContactOptions {
    /// Checks that both values are finite and positive.
    ///
    /// # Errors
    /// [`ShellError::InvalidParameter`] naming `self_contact.distance` or
    /// `self_contact.stiffness`.
    pub fn validated(self) -> Result<Self> {
        for (name, value) in [
            ("self_contact.distance", self.distance),
            ("self_contact.stiffness", self.stiffness),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ShellError::InvalidParameter {
                    name: name.into(),
                    value,
                    reason: "must be finite and > 0",
                });
            }
        }
        Ok(self)
    }

    /// The defaults for a rest state: d̂ = min(h_max, ¼ of the shortest rest
    /// edge measured in ā) and κ = the largest bending stiffness
    /// D = E h³ / (12 (1 − ν²)) = (α + 2β) h³ / 12 over the faces.
    pub fn defaults_for(rest: &ShellRestState) -> Self {
        let mut thickness: f64 = 0.0;
        let mut edge = f64::INFINITY;
        let mut stiffness: f64 = 0.0;
        for f in 0..rest.num_faces() {
            let a = rest.a_bar(f);
            let h = rest.thickness(f);
            let m = rest.material(f);
            thickness = thickness.max(h);
            stiffness = stiffness.max((m.alpha + 2.0 * m.beta) * h.powi(3) / 12.0);
            for l2 in [
                a[(0, 0)],
                a[(1, 1)],
                a[(0, 0)] - 2.0 * a[(0, 1)] + a[(1, 1)],
            ] {
                edge = edge.min(l2.sqrt());
            }
        }
        Self {
            distance: thickness.min(DISTANCE_PER_EDGE * edge),
            stiffness,
        }
    }
}
