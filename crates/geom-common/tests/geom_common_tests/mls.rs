//! Tests of the `mls` module.
