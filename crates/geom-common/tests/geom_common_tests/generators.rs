//! Tests of the `generators` module.
