//! Solver runs, one module per scene kind.

pub mod isometry;
pub mod shell;
pub mod veo;
