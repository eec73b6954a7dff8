//! Rigid alignment of corresponding point sets (Kabsch), for comparing a
//! simulated shape with an exact one up to rigid motion.

use nalgebra::{Matrix3, Rotation3, Vector3};

/// A rotation and translation mapping `source` points onto `target` points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidTransform {
    /// The rotation (proper: det = +1).
    pub rotation: Rotation3<f64>,
    /// The translation applied after the rotation.
    pub translation: Vector3<f64>,
}

impl RigidTransform {
    /// Applies the transform to `p`.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }
}

/// The rigid motion minimising Σ ‖R sᵢ + t − tᵢ‖² over rotations R and
/// translations t (the Kabsch algorithm: SVD of the cross-covariance,
/// with the sign of the last singular vector fixed so det R = +1).
///
/// # Panics
/// If the two sets differ in length or are empty.
#[track_caller]
pub fn rigid_alignment(source: &[Vector3<f64>], target: &[Vector3<f64>]) -> RigidTransform {
    assert_eq!(source.len(), target.len(), "point sets differ in length");
    assert!(!source.is_empty(), "nothing to align");
    let n = source.len() as f64;
    let cs = source.iter().sum::<Vector3<f64>>() / n;
    let ct = target.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for (s, t) in source.iter().zip(target) {
        cov += (t - ct) * (s - cs).transpose();
    }
    let svd = cov.svd(true, true);
    let (u, v_t) = (svd.u.expect("requested"), svd.v_t.expect("requested"));
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let rotation = Rotation3::from_matrix_unchecked(u * d * v_t);
    RigidTransform {
        rotation,
        translation: ct - rotation * cs,
    }
}

/// Root-mean-square and largest distance between `target` and `source`
/// after the best rigid alignment of `source` onto it.
pub fn aligned_distances(source: &[Vector3<f64>], target: &[Vector3<f64>]) -> (f64, f64) {
    let fit = rigid_alignment(source, target);
    let (mut sum, mut max) = (0.0, 0.0f64);
    for (s, t) in source.iter().zip(target) {
        let d = (fit.apply(s) - t).norm();
        sum += d * d;
        max = max.max(d);
    }
    ((sum / source.len() as f64).sqrt(), max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_rigid_motion_and_measures_residuals() {
        let pts: Vec<Vector3<f64>> = (0..20)
            .map(|i| {
                let t = i as f64;
                Vector3::new(t.sin(), (1.7 * t).cos(), 0.1 * t)
            })
            .collect();
        let rot = Rotation3::from_euler_angles(0.4, -2.0, 1.2);
        let shift = Vector3::new(1.0, -3.0, 0.5);
        let moved: Vec<_> = pts.iter().map(|p| rot * p + shift).collect();
        let fit = rigid_alignment(&pts, &moved);
        assert!((fit.rotation.matrix() - rot.matrix()).norm() < 1e-12);
        assert!((fit.translation - shift).norm() < 1e-12);
        let (rms, max) = aligned_distances(&pts, &moved);
        assert!(rms < 1e-12 && max < 1e-12);
        // A reflection is not a rigid motion: the residual stays positive.
        let mirrored: Vec<_> = pts.iter().map(|p| Vector3::new(-p.x, p.y, p.z)).collect();
        let (rms, _) = aligned_distances(&pts, &mirrored);
        assert!(rms > 0.1, "{rms}");
    }
}
