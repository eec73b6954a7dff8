//! Input checks shared by the rest state, the growth laws and diffusion;
//! each names the field and the face or vertex it rejects.

use nalgebra::Matrix2;

use crate::error::{Result, ShellError};

/// Relative tolerance for the symmetry of a prescribed 2×2 form.
const SYMMETRY_TOLERANCE: f64 = 1e-12;

/// `len == expected`, else [`ShellError::FieldLength`] naming `name`.
pub(crate) fn check_len(name: &str, len: usize, expected: usize) -> Result<()> {
    if len == expected {
        Ok(())
    } else {
        Err(ShellError::FieldLength {
            name: name.into(),
            len,
            expected,
        })
    }
}

/// Whether `m` is finite and symmetric up to [`SYMMETRY_TOLERANCE`].
pub(crate) fn is_symmetric(m: &Matrix2<f64>) -> bool {
    m.iter().all(|x| x.is_finite())
        && (m[(0, 1)] - m[(1, 0)]).abs() <= SYMMETRY_TOLERANCE * m.abs().max()
}

/// `m` as a row-major array, for error messages.
pub(crate) fn row_major(m: &Matrix2<f64>) -> [f64; 4] {
    [m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]]
}

/// ā of face `face` is symmetric positive definite.
pub(crate) fn check_rest_metric(face: usize, a: &Matrix2<f64>) -> Result<()> {
    if is_symmetric(a) && a[(0, 0)] > 0.0 && a.determinant() > 0.0 {
        Ok(())
    } else {
        Err(ShellError::RestMetricNotSpd {
            face,
            a_bar: row_major(a),
        })
    }
}

/// b̄ of face `face` is finite and symmetric.
pub(crate) fn check_rest_curvature(face: usize, b: &Matrix2<f64>) -> Result<()> {
    if is_symmetric(b) {
        Ok(())
    } else {
        Err(ShellError::RestCurvatureInvalid {
            face,
            b_bar: row_major(b),
        })
    }
}

/// Every thickness is finite and positive.
pub(crate) fn check_thickness(thickness: &[f64]) -> Result<()> {
    match thickness.iter().position(|h| !(h.is_finite() && *h > 0.0)) {
        Some(face) => Err(ShellError::InvalidValue {
            name: "thickness".into(),
            index: face,
            value: thickness[face],
            reason: "must be finite and > 0",
        }),
        None => Ok(()),
    }
}
