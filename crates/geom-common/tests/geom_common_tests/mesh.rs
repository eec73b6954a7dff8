//! Tests of the `mesh` module.
