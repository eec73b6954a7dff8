//! Element energies and sparse assembly with a fixed pattern.
