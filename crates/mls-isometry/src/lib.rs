//! Point-cloud isometric shells.
//!
//! This crate will hold the solver of chapter 3 of Chen (2022): per-sample
//! moving-least-squares deformation gradients Fᵢ (3×2), the two isometry
//! constraints tr(FᵢᵀFᵢ) = 2 and det(FᵢᵀFᵢ) = 1 per neighbourhood (thesis
//! eq. 3.2), enforced by Fast Projections, with a quadratic bending energy, pins
//! and coupling constraints.
//!
//! Nothing is implemented yet; neighbourhoods and MLS deformation gradients live
//! in [`geom_common`].
