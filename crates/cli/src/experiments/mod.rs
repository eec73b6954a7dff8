//! Solver runs, one module per scene kind.

pub mod shell;
