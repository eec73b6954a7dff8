//! Discrete Koiter thin shells whose rest shape changes with moisture or heat.
//!
//! The solver of chapter 2 of \[Chen2022\]: a triangle mesh carries per-face
//! first and second fundamental forms (a, b) and rest forms (ā, b̄); the elastic
//! energy is the discrete Koiter energy (thesis eq. 2.2 and its discrete form in
//! §2.3), with the second form from mid-edge normals.
//!
//! - [`material`]: the St.Venant–Kirchhoff norm ‖M‖²_SV and its derivatives.
//! - [`fundamental_forms`]: the first form a of a face and the mid-edge second
//!   form b, with their derivatives.
//! - [`midedge`]: the per-edge "heights" cₑ from which b is built, with
//!   gradients and Hessians, for area-weighted and unit-average mid-edge
//!   normals.
//! - [`midedge_director`]: edge heights of the mid-edge operators with one
//!   director angle per edge (tan and sin variants, \[Grinspun2006\]), which
//!   stay consistent on meshes where the averaged operator is not.
//! - [`rest_state`]: per-face ā, b̄, thickness and material.
//! - [`growth`]: rest forms ā, b̄ from growth and swelling laws and JSON files.
//! - [`dynamics`]: lumped masses, implicit Euler with Kelvin–Voigt damping,
//!   static equilibrium, pinned vertices; [`step_solver`]: Newton or L-BFGS
//!   per solve; [`ground`]: a ground plane by penalty; [`self_contact`]:
//!   the shell kept from passing through itself.
//! - [`environment`]: diffusion coupled to the rest state and the mechanics.
//! - [`koiter_energy`]: [`KoiterShell`], the elastic energy as an
//!   [`geom_common::assembly::ElementEnergy`], with a choice of
//!   [`ShapeOperator`].
//! - [`benchmark`]: the performance cases of the energy (assembly
//!   throughput, one Newton iteration), for the bench and `dreb bench shell`.
//! - [`disk_to_sphere`]: shape descriptors of the disk grown into a sphere
//!   (interior curvature, the rim against the fitted sphere).
//! - [`rim_modes`]: Fourier modes of a sheet's rim height, the lobes of a
//!   curling annulus.
//! - [`diffusion`]: moisture or heat diffusion through the thickness and along
//!   the sheet (thesis eqs. 2.4–2.5).
//!
//! ## Conventions
//! Faces are counter-clockwise; the face normal is (v₁ − v₀) × (v₂ − v₀) and
//! mid-edge normals follow it. With this orientation b = −drᵀdn̂, so a sphere
//! of radius R with outward normals has ā⁻¹b → −I/R, and a cylinder has
//! eigenvalues {−1/R, 0}.
//!
//! ## References
//! - \[Chen2022\] H. Chen, *Discrete Representation of Elastic Bodies for
//!   Physical Simulation*, PhD dissertation, 2022 ("thesis").
//! - \[Grinspun2006\] E. Grinspun, Y. Gingold, J. Reisman, D. Zorin, *Computing
//!   discrete shape operators on general meshes*, Eurographics 2006.
//! - \[Li2020\] M. Li, Z. Ferguson, T. Schneider, T. Langlois, D. Zorin,
//!   D. Panozzo, C. Jiang, D. Kaufman, *Incremental Potential Contact*,
//!   SIGGRAPH 2020.
#![warn(missing_docs, rustdoc::broken_intra_doc_links)]

pub mod benchmark;
mod checks;
pub mod diffusion;
pub mod disk_to_sphere;
pub mod dynamics;
pub mod environment;
pub mod error;
pub mod fundamental_forms;
pub mod ground;
pub mod growth;
pub mod hinge;
pub mod koiter_energy;
pub mod material;
pub mod midedge;
pub mod midedge_director;
pub mod rest_state;
pub mod rim_modes;
pub mod self_contact;
pub mod step_solver;

pub use error::{Result, ShellError};
pub use koiter_energy::{BendingHessian, KoiterShell, ShapeOperator};
pub use material::StVK;
pub use midedge::MidEdgeNormals;
pub use midedge_director::DirectorVariant;
pub use rest_state::ShellRestState;
