//! The error type of `veo-quasistatic`.

/// Result with [`VeoError`].
pub type Result<T, E = VeoError> = std::result::Result<T, E>;

/// Errors of the virtual-elastic-object solver; each names the point and,
/// where one is involved, the frame. A wrapped `cause` is part of the
/// message and not returned by `source()`, so that an error chain
/// (`anyhow`'s `{:#}`) prints it once.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VeoError {
    /// A per-point field (volumes, flags, Lamé parameters, forces) has the
    /// wrong length.
    #[error("field `{name}` has {len} values, expected one per point ({expected})")]
    FieldLength {
        /// Field name.
        name: &'static str,
        /// Its length.
        len: usize,
        /// Expected length (the number of reference points).
        expected: usize,
    },
    /// A per-point value is NaN, infinite or out of range.
    #[error("field `{name}` at point {point} is invalid ({value}): {reason}")]
    InvalidValue {
        /// Field name.
        name: &'static str,
        /// Point index.
        point: usize,
        /// The value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// A scalar option is NaN, infinite or out of range.
    #[error("parameter `{name}` is invalid ({value}): {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// The value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// A frame's positions or forces do not have one entry per reference
    /// point.
    #[error("frame {frame} has {len} {what}, the reference cloud {expected} points")]
    FramePointCount {
        /// Frame index.
        frame: usize,
        /// "positions", "forces" or "warm-start positions".
        what: &'static str,
        /// Points in the frame.
        len: usize,
        /// Points in the reference cloud.
        expected: usize,
    },
    /// A frame position, force or target is NaN or infinite.
    #[error("frame {frame}: {what} of point {point} is not finite")]
    NonFiniteFrameValue {
        /// Frame index.
        frame: usize,
        /// Point index.
        point: usize,
        /// "position", "force" or "target".
        what: &'static str,
    },
    /// A frame refers to a point index the reference cloud does not have.
    #[error("frame {frame}: {what} refers to point {point}, but the cloud has {num_points} points")]
    UnknownPoint {
        /// Frame index.
        frame: usize,
        /// The offending index.
        point: usize,
        /// Number of reference points.
        num_points: usize,
        /// What referred to it ("target", "fixed point", …).
        what: &'static str,
    },
    /// The forward (equilibrium) solve of a frame failed.
    #[error("forward solve of frame {frame} failed: {cause}")]
    ForwardFailed {
        /// Frame index.
        frame: usize,
        /// The Newton failure.
        cause: geom_common::Error,
    },
    /// The equilibrium Hessian of a frame could not be factored for the
    /// adjoint solve.
    #[error("adjoint solve of frame {frame} failed: {cause}")]
    AdjointFailed {
        /// Frame index.
        frame: usize,
        /// The factorisation failure.
        cause: geom_common::Error,
    },
    /// A learning run has no training frames.
    #[error("no training frames")]
    NoTrainingFrames,
    /// An error from the shared geometry and numerics crate (neighbourhoods,
    /// MLS stencils: duplicate points, coplanar neighbourhoods, I/O).
    #[error(transparent)]
    Geom(#[from] geom_common::Error),
}
