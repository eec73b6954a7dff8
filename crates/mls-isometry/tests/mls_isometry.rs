//! Integration tests of `mls-isometry`.

mod mls_isometry_tests;
