//! Tests of the data, load, warp, metric and benchmark modules of
//! veo-quasistatic (one binary; topics in `veo_data_tests/`).
mod veo_data_tests;
