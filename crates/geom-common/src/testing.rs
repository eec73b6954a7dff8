//! Finite-difference derivative checks for tests (feature `test-utils`).
