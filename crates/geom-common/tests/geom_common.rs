//! Integration tests of geom-common (one binary; topics in `geom_common_tests/`).
mod geom_common_tests;
