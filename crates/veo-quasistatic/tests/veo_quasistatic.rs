//! Integration tests of `veo-quasistatic`.

mod veo_quasistatic_tests;
