//! Discrete Koiter thin shells whose rest shape changes with moisture or heat.
//!
//! This crate will hold the solver of chapter 2 of Chen (2022), *Discrete
//! Representation of Elastic Bodies for Physical Simulation*: per-face first and
//! second fundamental forms on a triangle mesh, the mid-edge shape operator, the
//! St.Venant–Kirchhoff norm, rest forms (ā, b̄) driven by growth and differential
//! swelling, through-thickness diffusion, Kelvin–Voigt damping and implicit Euler
//! solved by Newton with sparse Cholesky.
//!
//! Nothing is implemented yet; meshes, assembly and the Newton minimiser it will
//! use live in [`geom_common`].
