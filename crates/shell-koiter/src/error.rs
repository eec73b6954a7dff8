//! The error type of `shell-koiter`.

/// Result with [`ShellError`].
pub type Result<T, E = ShellError> = std::result::Result<T, E>;

/// Errors of the shell solver; each names the face, vertex or step involved.
/// A wrapped `cause` is part of the message and not returned by `source()`,
/// so that an error chain (`anyhow`'s `{:#}`) prints it once.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ShellError {
    /// A rest first fundamental form is not symmetric positive definite.
    #[error(
        "rest first fundamental form ā of face {face} is not symmetric positive definite: {a_bar:?}"
    )]
    RestMetricNotSpd {
        /// Face index.
        face: usize,
        /// The offending ā, row-major.
        a_bar: [f64; 4],
    },
    /// A rest second fundamental form is not symmetric or not finite.
    #[error(
        "rest second fundamental form b̄ of face {face} is not a finite symmetric matrix: {b_bar:?}"
    )]
    RestCurvatureInvalid {
        /// Face index.
        face: usize,
        /// The offending b̄, row-major.
        b_bar: [f64; 4],
    },
    /// A per-face or per-vertex field has the wrong length.
    #[error("field `{name}` has {len} values, expected {expected}")]
    FieldLength {
        /// Field name.
        name: String,
        /// Its length.
        len: usize,
        /// Expected length.
        expected: usize,
    },
    /// A field value is NaN, infinite or out of range.
    #[error("field `{name}` at index {index} is invalid ({value}): {reason}")]
    InvalidValue {
        /// Field name.
        name: String,
        /// Face or vertex index.
        index: usize,
        /// The value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// An error from the shared geometry and numerics crate.
    #[error(transparent)]
    Geom(#[from] geom_common::Error),
    /// A scalar parameter (a coefficient, time step, rate or width) is NaN,
    /// infinite or out of range.
    #[error("parameter `{name}` is invalid ({value}): {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: String,
        /// The value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// An index (a vertex or face of a region, say) is out of range.
    #[error("`{name}` holds index {index}, but only {len} exist")]
    IndexOutOfRange {
        /// What the index refers to.
        name: String,
        /// The offending index.
        index: usize,
        /// Number of valid indices.
        len: usize,
    },
    /// Rest forms given in (x, y) coordinates need a mesh in the plane z = 0.
    #[error(
        "pulled-back rest forms need a mesh in the plane z = 0, but vertex {vertex} has z = {z:e}"
    )]
    NotFlat {
        /// The first vertex off the plane.
        vertex: usize,
        /// Its z coordinate.
        z: f64,
    },
    /// A swelling factor 1 + mμ of a face is not positive, so the grown
    /// metric would collapse or flip.
    #[error("swelling factor {factor_name} = {factor} of face {face} is not positive")]
    SwellingFactorNotPositive {
        /// Face index.
        face: usize,
        /// Which factor, e.g. `1 + m⁺μ`.
        factor_name: &'static str,
        /// Its value.
        factor: f64,
    },
    /// A rest-forms JSON document is malformed.
    #[error("{origin}: invalid rest-forms JSON: {cause}")]
    Json {
        /// The file, or `<string>` for in-memory input.
        origin: String,
        /// The parser's error, with line and column.
        cause: serde_json::Error,
    },
    /// The points given to a sphere fit lie on a plane or a line (or are
    /// too few), so no sphere fits them.
    #[error("no sphere fits the {vertices} interior vertices (coplanar or too few)")]
    SphereFitDegenerate {
        /// Number of points fitted.
        vertices: usize,
    },
    /// A closed mesh has no boundary loop, so no rim to measure.
    #[error("the mesh has no boundary loop, so it has no rim")]
    NoBoundary,
    /// Newton's steps fell below its step tolerance while the gradient was
    /// still above the gradient tolerance: a stall, not a solution (its
    /// residual force would change the momentum).
    #[error(
        "Newton stalled after {iterations} iterations: its steps became negligible \
         at gradient norm {gradient_norm:e} (tolerance {tolerance:e})"
    )]
    Stalled {
        /// Iterations done.
        iterations: usize,
        /// Gradient norm where it stalled.
        gradient_norm: f64,
        /// The gradient tolerance of the solve.
        tolerance: f64,
    },
    /// Two primitives of the shell touch (or intersect) in the state a
    /// self-contact simulation starts from.
    #[error(
        "self-contact: the {kind} pair of vertices {vertices:?} is {distance:e} apart at the start, \
         where the barrier is infinite"
    )]
    SelfContactAtStart {
        /// "vertex–face" or "edge–edge".
        kind: &'static str,
        /// The pair's vertices (the vertex first, or the two edges).
        vertices: [usize; 4],
        /// Their distance.
        distance: f64,
    },
    /// A step's solve kept ending where pairs outside its contact list came
    /// within the activation distance, after `rounds` enlargements of the
    /// list.
    #[error(
        "self-contact: after {rounds} enlargements of the contact list the solve still ended \
         with {missing} pairs within the activation distance that the list did not hold"
    )]
    SelfContactMissed {
        /// Solves tried.
        rounds: usize,
        /// Pairs missed in the last.
        missing: usize,
    },
    /// L-BFGS reached its iteration limit.
    #[error(
        "L-BFGS did not converge in {iterations} iterations \
         (gradient norm {gradient_norm:e}, tolerance {tolerance:e})"
    )]
    LbfgsNotConverged {
        /// Iterations done.
        iterations: usize,
        /// Final gradient norm.
        gradient_norm: f64,
        /// Requested tolerance.
        tolerance: f64,
    },
    /// L-BFGS's line search found no acceptable step, from the quasi-Newton
    /// direction or from the restarted one.
    #[error(
        "line search failed at L-BFGS iteration {iteration}: no decrease after {steps} halvings \
         (energy {energy:e}, gradient norm {gradient_norm:e})"
    )]
    LbfgsLineSearchFailed {
        /// L-BFGS iteration.
        iteration: usize,
        /// Halvings tried.
        steps: usize,
        /// Energy at the current iterate.
        energy: f64,
        /// Gradient norm at the current iterate.
        gradient_norm: f64,
    },
}

impl ShellError {
    /// Whether the error is a failed solve of a step (Newton's or L-BFGS's)
    /// rather than bad input, so that a smaller step may succeed.
    pub fn is_solver_failure(&self) -> bool {
        matches!(
            self,
            Self::Geom(_)
                | Self::Stalled { .. }
                | Self::SelfContactMissed { .. }
                | Self::LbfgsNotConverged { .. }
                | Self::LbfgsLineSearchFailed { .. }
        )
    }
}
