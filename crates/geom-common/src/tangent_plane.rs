//! Per-neighbourhood rest coordinates: tangent-plane fit or a given flat pattern.
