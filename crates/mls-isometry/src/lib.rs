//! Point-cloud isometric thin shells (chapter 3 of \[Chen2022\]).
//!
//! A flat-at-rest sheet is sampled at N points; each sample `i` has a
//! neighbourhood 𝒩ᵢ with rest coordinates `Xⱼⁱ ∈ ℝ²` and a lumped mass
//! (thesis §3.2). Membrane stiffness is replaced by two hard constraints per
//! sample on the MLS deformation gradient `Fᵢ`: `tr(FᵢᵀFᵢ) = 2` and
//! `det(FᵢᵀFᵢ) = 1` (thesis eq. 3.2), which leave about N degrees of freedom
//! for isometric bending where per-edge constraints on a triangle mesh leave
//! almost none (membrane locking, §3.3). Bending is the quadratic energy of
//! Bergou et al.; each step is implicit Euler followed by Fast Projections
//! onto the constraints (§3.4).
//!
//! - [`samples`]: samples from a mesh, a point cloud or a garment's sewing
//!   pattern; neighbourhoods, rest coordinates, masses.
//! - [`constraints`]: the [`ConstraintSet`] trait; the MLS isometry
//!   constraints ([`IsometryConstraints`]), per-edge and warp/weft baselines
//!   ([`EdgeConstraints`]), coupling constraints ([`CouplingConstraints`]),
//!   frictionless obstacle contacts ([`constraints::ContactConstraints`]).
//! - [`bending`]: the quadratic bending energy and the bending modulus.
//! - [`projection`]: Fast Projections with geometric stiffness and the
//!   augmented-Lagrangian fallback.
//! - [`dynamics`]: [`Simulation`], the time stepper with pins, couplings and
//!   obstacles.
//!
//! ## References
//! - \[Chen2022\] H. Chen, *Discrete Representation of Elastic Bodies for
//!   Physical Simulation*, PhD dissertation, 2022 ("thesis").
//! - Goldenthal, Harmon, Fattal, Bercovier, Grinspun, *Efficient simulation
//!   of inextensible cloth*, SIGGRAPH 2007 (Fast Projections, warp/weft).
//! - Tournier, Nesme, Gilles, Faure, *Stable constrained dynamics*,
//!   SIGGRAPH 2015 (geometric stiffness).
//! - Bergou, Wardetzky, Harmon, Zorin, Grinspun, *A quadratic bending model
//!   for inextensible surfaces*, SGP 2006.
#![warn(missing_docs, rustdoc::broken_intra_doc_links)]

pub mod benchmark;
pub mod bending;
pub mod constraints;
pub mod dynamics;
pub mod error;
pub mod projection;
pub mod samples;
mod sparse;

pub use bending::{QuadraticBending, bending_modulus};
pub use constraints::{
    ConstraintSet, CouplingConstraints, EdgeConstraints, IsometryConstraints, IsometryForm,
};
pub use dynamics::{PinMotion, Simulation, StepOptions, StepStats};
pub use error::{IsometryError, Result};
pub use projection::{ProjectionOptions, ProjectionStats, Projector};
pub use samples::{NeighbourhoodRule, Samples};
