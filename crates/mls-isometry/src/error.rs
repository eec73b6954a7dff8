//! The error type of `mls-isometry`.

/// Result with [`IsometryError`].
pub type Result<T, E = IsometryError> = std::result::Result<T, E>;

/// Errors of the isometric-shell solver; each names the sample, edge, pin or
/// step involved.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IsometryError {
    /// A sample's neighbourhood has fewer than two other samples (thesis §3.2
    /// requires |𝒩ᵢ| ≥ 2).
    #[error("sample {sample} has {found} neighbours; the MLS constraints need at least 2")]
    TooFewNeighbours {
        /// Sample index.
        sample: usize,
        /// Neighbours found.
        found: usize,
    },
    /// The moment matrix X W Xᵀ of a sample is singular or badly conditioned:
    /// its neighbours are (nearly) collinear in the rest plane.
    #[error(
        "the moment matrix XWXᵀ of sample {sample} is singular (condition {condition:e}): \
         its neighbours are collinear"
    )]
    SingularMoment {
        /// Sample index.
        sample: usize,
        /// Condition number of X W Xᵀ (∞ when exactly singular).
        condition: f64,
    },
    /// Two samples coincide at rest.
    #[error("samples {first} and {second} coincide")]
    CoincidentSamples {
        /// One sample.
        first: usize,
        /// The other.
        second: usize,
    },
    /// Rest coordinates from the sewing pattern were asked for, but the mesh
    /// has no texture coordinates.
    #[error("the garment mesh has no texture coordinates (flat sewing pattern)")]
    MissingPattern,
    /// A vertex of the garment has no pattern coordinate (no face uses it).
    #[error("garment vertex {vertex} has no pattern coordinate")]
    UnpatternedVertex {
        /// Vertex index.
        vertex: usize,
    },
    /// A rest edge has zero length.
    #[error("edge {edge} ({a}, {b}) has zero rest length")]
    DegenerateEdge {
        /// Edge index.
        edge: usize,
        /// First vertex.
        a: usize,
        /// Second vertex.
        b: usize,
    },
    /// A sample index (pin, coupling node, edge end) is out of range.
    #[error("{what} refers to sample {index}, but there are {num_samples} samples")]
    SampleOutOfRange {
        /// What holds the index.
        what: &'static str,
        /// The index.
        index: usize,
        /// Number of samples.
        num_samples: usize,
    },
    /// A group of [`crate::Simulation::set_pin_motions`] lists a sample that
    /// is not pinned, or one that it or an earlier group lists already.
    #[error("pin-motion group {group} lists sample {sample}, which {reason}")]
    PinGroup {
        /// Index of the group.
        group: usize,
        /// The sample.
        sample: usize,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A per-sample array has the wrong length.
    #[error("`{name}` has {len} entries, expected {expected}")]
    Length {
        /// Array name.
        name: &'static str,
        /// Its length.
        len: usize,
        /// Expected length.
        expected: usize,
    },
    /// A parameter is NaN, infinite or out of range.
    #[error("parameter `{name}` = {value} is invalid: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// The projection onto the constraints failed: neither Fast Projections
    /// nor the augmented-Lagrangian fallback came within the acceptance band
    /// (`ProjectionOptions::accept_stalled` × the tolerance), or the iterates
    /// became non-finite. `sample` is the constraint group with the
    /// largest violation (a sample for MLS constraints, an edge for edge
    /// constraints).
    #[error(
        "projection diverged at step {step}: violation {violation:e} (tolerance {tolerance:e}) \
         after {iterations} iterations, worst at constraint group {sample}"
    )]
    ProjectionDiverged {
        /// Time step index.
        step: usize,
        /// Iterations done (Fast Projections and fallback together).
        iterations: usize,
        /// Largest relative strain at the end.
        violation: f64,
        /// Requested tolerance.
        tolerance: f64,
        /// Group with the largest violation.
        sample: usize,
    },
    /// An error from the shared geometry and numerics crate.
    #[error(transparent)]
    Geom(#[from] geom_common::Error),
}

impl IsometryError {
    /// Maps the MLS stencil errors of `geom_common` to this crate's named
    /// variants; other errors are wrapped.
    pub(crate) fn from_stencil(e: geom_common::Error) -> Self {
        match e {
            geom_common::Error::TooFewNeighbours { point, found, .. } => Self::TooFewNeighbours {
                sample: point,
                found,
            },
            geom_common::Error::SingularMoment { point, condition } => Self::SingularMoment {
                sample: point,
                condition,
            },
            geom_common::Error::DuplicatePoints { first, second } => {
                Self::CoincidentSamples { first, second }
            }
            e => Self::Geom(e),
        }
    }
}

/// Checks that `value` is finite and positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(IsometryError::InvalidParameter {
            name,
            value,
            reason: "must be finite and positive",
        })
    }
}
