//! Virtual elastic objects (thesis chapter 4).
//!
//! A meshless quasistatic Neo-Hookean solver on point clouds and the
//! learning of a per-point Lamé field from observed deformations:
//!
//! - [`material`]: Lamé parameters per point, E/ν ↔ μ/λ.
//! - [`neo_hookean`]: Ψ of thesis eq. 4.4, its stress, stiffness and
//!   derivatives in (μ, λ).
//! - [`object`]: the reference cloud P₀: volumes, flags, k-nearest
//!   neighbourhoods, Wendland weights and MLS stencils (eq. 4.2–4.3).
//! - [`forward`]: the total energy (eq. 4.5–4.7) and its Newton solve
//!   (eq. 4.1) with per-neighbourhood Hessian projection.
//! - [`learning`]: the loss of eq. 4.8–4.9, its gradient by the adjoint
//!   method or by the thesis' unrolled Newton approximation (eq. 4.11), and
//!   Adam (or L-BFGS) over log μ, log λ.
//!
//!
//! Data and evaluation:
//! - [`data`]: observed sequences (frames Pₜ, forces, attached targets,
//!   train/test split) and their files.
//! - [`airstream`]: the air-stream load model (forces fᵢ of eq. 4.6).
//! - [`warp`]: the inverse-distance-weighted backward warp of eq. 4.14.
//! - [`metrics`]: the distances of Table 4.1.
//! - [`bar`]: the synthetic clamped-bar benchmark (cloud, flags, Young's
//!   field, load cases, splits, observation noise).
//!
//! Neighbourhoods, MLS deformation gradients, assembly and the Newton
//! minimiser live in [`geom_common`]; obstacles' signed distances in
//! [`geom_common::sdf`]. All errors are variants of [`VeoError`].
//!
//! ## References
//! - \[Chen2022\] H. Chen, *Discrete Representation of Elastic Bodies for
//!   Physical Simulation*, PhD dissertation, 2022 ("thesis" in doc comments).
//! - \[Müller2004\] M. Müller et al., *Point based animation of elastic,
//!   plastic and melting objects*, SCA 2004 (MLS deformation gradients).
#![warn(missing_docs, rustdoc::broken_intra_doc_links)]

pub mod airstream;
pub mod bar;
pub mod data;
pub mod error;
pub mod forward;
mod gauss_newton;
mod lbfgs;
pub mod learning;
mod line_search;
pub mod material;
pub mod metrics;
pub mod neo_hookean;
pub mod object;
pub mod warp;

pub use error::{Result, VeoError};
pub use forward::{
    COARSE_CELL_RATIO, COARSE_NEIGHBOURS, Contact, ForwardOptions, ForwardReport, ForwardSolver,
    HessianKind, Loads, Projection, Simulator, TWO_LEVEL_MIN_DOFS, VeoEnergy,
};
pub use learning::{
    EpochState, GradientMethod, Grouping, Learner, LearningOptions, LearningReport, LossGradient,
    Observation, Optimizer, WORKSPACE_LANES,
};
pub use material::{LameField, LameParameters};
pub use object::{ElasticObject, ObjectOptions};
