//! Virtual elastic objects.
//!
//! This crate will hold the solver of chapter 4 of Chen (2022): a meshless
//! quasistatic Neo-Hookean solver on point clouds (thesis eq. 4.4–4.7) with
//! per-point Lamé parameters, contact penalties (eq. 4.12–4.13), and learning of
//! the Lamé field from observed point-cloud sequences by adjoint gradients.
//!
//! Nothing is implemented yet; neighbourhoods, MLS deformation gradients, assembly
//! and the Newton minimiser it will use live in [`geom_common`].
