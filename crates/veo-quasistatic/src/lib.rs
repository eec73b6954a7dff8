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
//!   Adam over log μ, log λ.
//!
//! All errors are variants of [`VeoError`].
//!
//! ## References
//! - \[Chen2022\] H. Chen, *Discrete Representation of Elastic Bodies for
//!   Physical Simulation*, PhD dissertation, 2022 ("thesis" in doc comments).
//! - \[Müller2004\] M. Müller et al., *Point based animation of elastic,
//!   plastic and melting objects*, SCA 2004 (MLS deformation gradients).
#![warn(missing_docs, rustdoc::broken_intra_doc_links)]

pub mod error;
pub mod forward;
pub mod learning;
pub mod material;
pub mod neo_hookean;
pub mod object;

pub use error::{Result, VeoError};
pub use forward::{ForwardOptions, ForwardReport, HessianKind, Loads, Simulator, VeoEnergy};
pub use learning::{
    GradientMethod, Grouping, Learner, LearningOptions, LearningReport, LossGradient, Observation,
};
pub use material::{LameField, LameParameters};
pub use object::{ElasticObject, ObjectOptions};
