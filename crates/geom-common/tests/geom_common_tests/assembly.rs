//! Tests of the `assembly` module.
