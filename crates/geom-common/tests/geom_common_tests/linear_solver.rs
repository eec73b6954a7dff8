//! Tests of the `linear_solver` module.
