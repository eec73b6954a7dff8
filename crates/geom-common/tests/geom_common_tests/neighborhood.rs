//! Tests of the `neighborhood` module.
