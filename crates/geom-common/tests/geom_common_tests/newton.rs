//! Tests of the `newton` module.
