//! Virtual elastic objects.
//!
//! This crate will hold the solver of chapter 4 of Chen (2022): a meshless
//! quasistatic Neo-Hookean solver on point clouds (thesis eq. 4.4–4.7) with
//! per-point Lamé parameters, contact penalties (eq. 4.12–4.13), and learning of
//! the Lamé field from observed point-cloud sequences by adjoint gradients.
//!
//! Neighbourhoods, MLS deformation gradients, assembly and the Newton
//! minimiser it uses live in [`geom_common`]; obstacles' signed distances in
//! [`geom_common::sdf`].
//!
//! Data and evaluation:
//! - [`data`]: observed sequences (frames Pₜ, forces, attached targets,
//!   train/test split) and their files.
//! - [`airstream`]: the air-stream load model (forces fᵢ of eq. 4.6).
//! - [`warp`]: the inverse-distance-weighted backward warp of eq. 4.14.
//! - [`metrics`]: the distances of Table 4.1.
//! - [`bar`]: the synthetic clamped-bar benchmark (cloud, flags, Young's
//!   field, load cases, splits, observation noise).
#![warn(missing_docs, rustdoc::broken_intra_doc_links)]

pub mod airstream;
pub mod bar;
pub mod data;
pub mod metrics;
pub mod warp;
