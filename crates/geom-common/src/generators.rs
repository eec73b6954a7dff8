//! Deterministic mesh generators with resolution parameters.
