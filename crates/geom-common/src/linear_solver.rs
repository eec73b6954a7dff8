//! Sparse Cholesky with symbolic reuse and a diagonal-shift fallback.
