//! Shape descriptors of a flat disk grown into a sphere (thesis §2.7.1,
//! Fig. 2.2): the curvature of the interior against 1/R, and whether the rim
//! flares away from the sphere the interior forms.
//!
//! Curvatures use the averaged mid-edge second form b of the deformed mesh
//! and its first form a, in the face's barycentric basis: the mean curvature
//! H = ½ tr(a⁻¹b) and the normal curvature κ(u) = uᵀbu / uᵀau along the
//! direction u of the rest disk's radius (κ_r) and along its circles (κ_θ).
//! Their sign follows b (positive toward the side a positive b̄ bends to), so
//! a disk grown toward its normal into a sphere has H ≈ κ_r ≈ κ_θ ≈ 1/R > 0,
//! and a rim that bends back out has κ_r below that, negative if it turns.

use geom_common::TriMesh;
use nalgebra::{Matrix2, Matrix4, Vector2, Vector3, Vector4};

use crate::error::{Result, ShellError};
use crate::midedge::MidEdgeNormals;
use crate::rest_state::rest_forms_of;

/// A band of vertices or faces at about the same rest radius.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Rest radius of the band's centre.
    pub rest_radius: f64,
    /// Number of vertices or faces in it.
    pub count: usize,
    /// Mean signed distance |x − c| − R to the fitted sphere (vertex bands)
    /// or mean H (face bands).
    pub value: f64,
    /// Mean radial normal curvature κ_r (face bands; 0 for vertex bands).
    pub radial_curvature: f64,
    /// Mean circumferential normal curvature κ_θ (face bands; 0 for vertex
    /// bands).
    pub circumferential_curvature: f64,
}

/// Descriptors of a disk (rest mesh in z = 0, centred at the origin) and its
/// deformed shape; "interior" is the rest radius below half the rim's.
#[derive(Debug, Clone, PartialEq)]
pub struct DiskToSphereShape {
    /// Largest rest radius of a vertex.
    pub rim_radius: f64,
    /// Mean H of the faces whose rest centroid is in the interior.
    pub interior_mean_curvature: f64,
    /// Their mean κ_r.
    pub interior_radial_curvature: f64,
    /// Their mean κ_θ.
    pub interior_circumferential_curvature: f64,
    /// Number of interior faces.
    pub interior_faces: usize,
    /// Mean H of the rim band: the faces with a boundary vertex.
    pub rim_mean_curvature: f64,
    /// Their mean κ_r.
    pub rim_radial_curvature: f64,
    /// Their mean κ_θ.
    pub rim_circumferential_curvature: f64,
    /// Number of rim-band faces.
    pub rim_faces: usize,
    /// Centre c of the sphere fitted (algebraic least squares) to the
    /// deformed interior vertices.
    pub sphere_centre: Vector3<f64>,
    /// Its radius R.
    pub sphere_radius: f64,
    /// Root mean square of |x − c| − R over the interior vertices.
    pub interior_rms_deviation: f64,
    /// Mean of |x − c| − R over the boundary vertices: positive if the rim
    /// lies outside the fitted sphere (a flare), negative inside.
    pub rim_deviation: f64,
    /// Smallest and largest |x − c| − R over the boundary vertices.
    pub rim_deviation_range: [f64; 2],
    /// Vertex bands centred at rest radii k·rim/bands, k = 0..=bands, each
    /// with its mean distance to the fitted sphere.
    pub vertex_bands: Vec<Band>,
    /// Face bands between rest radii k·rim/bands and (k+1)·rim/bands, by
    /// rest centroid, with their mean H, κ_r and κ_θ.
    pub face_bands: Vec<Band>,
}

impl DiskToSphereShape {
    /// Measures `deformed` (positions of the vertices of `rest`) with
    /// `bands` radial bands (the disk's ring count suits a ring mesh).
    ///
    /// Fails with [`ShellError::NotFlat`] if the rest mesh is not in z = 0,
    /// [`ShellError::FieldLength`] if `deformed` has the wrong length,
    /// [`ShellError::InvalidValue`] for a non-finite position or a
    /// degenerate deformed face, [`ShellError::InvalidParameter`] if `bands`
    /// is zero, and [`ShellError::SphereFitDegenerate`] if the interior
    /// vertices do not determine a sphere.
    pub fn measure(
        rest: &TriMesh,
        deformed: &[Vector3<f64>],
        normals: MidEdgeNormals,
        bands: usize,
    ) -> Result<Self> {
        let x0 = rest.positions();
        if let Some(v) = x0.iter().position(|p| p.z != 0.0) {
            return Err(ShellError::NotFlat {
                vertex: v,
                z: x0[v].z,
            });
        }
        if deformed.len() != x0.len() {
            return Err(ShellError::FieldLength {
                name: "deformed positions".into(),
                len: deformed.len(),
                expected: x0.len(),
            });
        }
        if let Some(v) = deformed
            .iter()
            .position(|p| !p.iter().all(|c| c.is_finite()))
        {
            return Err(ShellError::InvalidValue {
                name: "deformed positions".into(),
                index: v,
                value: deformed[v].norm(),
                reason: "must be finite",
            });
        }
        if bands == 0 {
            return Err(ShellError::InvalidParameter {
                name: "bands".into(),
                value: 0.0,
                reason: "at least one band",
            });
        }
        let rim = x0.iter().map(|p| p.xy().norm()).fold(0.0, f64::max);
        let interior = |r: f64| r < 0.5 * rim;

        let (centre, radius) = fit_sphere(
            x0.iter()
                .zip(deformed)
                .filter(|(p, _)| interior(p.xy().norm()))
                .map(|(_, x)| x),
        )?;
        let deviation = |x: &Vector3<f64>| (x - centre).norm() - radius;

        let mut shape = rest.clone();
        shape.set_positions(deformed.to_vec())?;
        let (a, b) = rest_forms_of(&shape, normals);
        let mut on_boundary = vec![false; x0.len()];
        for &v in rest.topology().boundary_loops().iter().flatten() {
            on_boundary[v] = true;
        }

        let width = rim / bands as f64;
        let mut face_bands: Vec<Band> = (0..bands)
            .map(|k| Band::at((k as f64 + 0.5) * width))
            .collect();
        let (mut inner, mut outer) = (Band::at(0.0), Band::at(rim));
        for (f, face) in rest.faces().iter().enumerate() {
            let a_inv = a[f].try_inverse().ok_or(ShellError::InvalidValue {
                name: "deformed face area".into(),
                index: f,
                value: a[f].determinant(),
                reason: "deformed faces must be non-degenerate",
            })?;
            let p = face.map(|v| x0[v].xy());
            let centroid = (p[0] + p[1] + p[2]) / 3.0;
            // Rest directions in the face's barycentric basis: T u = d with
            // T = [e₁ e₂] of the rest face.
            let t = Matrix2::from_columns(&[p[1] - p[0], p[2] - p[0]]);
            let t_inv = t.try_inverse().ok_or(ShellError::InvalidValue {
                name: "rest face area".into(),
                index: f,
                value: t.determinant(),
                reason: "rest faces must be non-degenerate",
            })?;
            let radial = centroid.try_normalize(0.0).unwrap_or(Vector2::x());
            let normal_curvature = |d: Vector2<f64>| {
                let u = t_inv * d;
                (u.transpose() * b[f] * u)[0] / (u.transpose() * a[f] * u)[0]
            };
            let sample = [
                0.5 * (a_inv * b[f]).trace(),
                normal_curvature(radial),
                normal_curvature(Vector2::new(-radial.y, radial.x)),
            ];
            let r = centroid.norm();
            face_bands[((r / width) as usize).min(bands - 1)].add(sample);
            if interior(r) {
                inner.add(sample);
            }
            if face.iter().any(|&v| on_boundary[v]) {
                outer.add(sample);
            }
        }

        let mut vertex_bands: Vec<Band> = (0..=bands).map(|k| Band::at(k as f64 * width)).collect();
        let (mut squares, mut count) = (0.0, 0usize);
        let mut rim_deviations = Vec::new();
        for (p, x) in x0.iter().zip(deformed) {
            let (r, d) = (p.xy().norm(), deviation(x));
            vertex_bands[((r / width).round() as usize).min(bands)].add([d, 0.0, 0.0]);
            if interior(r) {
                squares += d * d;
                count += 1;
            }
        }
        for (v, x) in deformed.iter().enumerate() {
            if on_boundary[v] {
                rim_deviations.push(deviation(x));
            }
        }
        for band in face_bands.iter_mut().chain(&mut vertex_bands) {
            band.finish();
        }
        inner.finish();
        outer.finish();
        let rim_mean = rim_deviations.iter().sum::<f64>() / rim_deviations.len().max(1) as f64;
        let (lo, hi) = rim_deviations
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &d| {
                (lo.min(d), hi.max(d))
            });
        Ok(Self {
            rim_radius: rim,
            interior_mean_curvature: inner.value,
            interior_radial_curvature: inner.radial_curvature,
            interior_circumferential_curvature: inner.circumferential_curvature,
            interior_faces: inner.count,
            rim_mean_curvature: outer.value,
            rim_radial_curvature: outer.radial_curvature,
            rim_circumferential_curvature: outer.circumferential_curvature,
            rim_faces: outer.count,
            sphere_centre: centre,
            sphere_radius: radius,
            interior_rms_deviation: (squares / count.max(1) as f64).sqrt(),
            rim_deviation: rim_mean,
            rim_deviation_range: [lo, hi],
            vertex_bands,
            face_bands,
        })
    }
}

impl Band {
    fn at(rest_radius: f64) -> Self {
        Self {
            rest_radius,
            count: 0,
            value: 0.0,
            radial_curvature: 0.0,
            circumferential_curvature: 0.0,
        }
    }

    fn add(&mut self, [value, radial, circumferential]: [f64; 3]) {
        self.count += 1;
        self.value += value;
        self.radial_curvature += radial;
        self.circumferential_curvature += circumferential;
    }

    /// Turns the sums into means.
    fn finish(&mut self) {
        let n = self.count.max(1) as f64;
        self.value /= n;
        self.radial_curvature /= n;
        self.circumferential_curvature /= n;
    }
}

/// The sphere |x − c|² = R² minimising Σ (|x|² − 2c·x − d)² with
/// d = R² − |c|² (a linear least-squares problem in (c, d)).
fn fit_sphere<'a>(points: impl Iterator<Item = &'a Vector3<f64>>) -> Result<(Vector3<f64>, f64)> {
    let (mut normal, mut rhs, mut count) = (Matrix4::zeros(), Vector4::zeros(), 0usize);
    for x in points {
        let row = Vector4::new(2.0 * x.x, 2.0 * x.y, 2.0 * x.z, 1.0);
        normal += row * row.transpose();
        rhs += row * x.norm_squared();
        count += 1;
    }
    let degenerate = ShellError::SphereFitDegenerate { vertices: count };
    let solution = normal.cholesky().ok_or(degenerate)?.solve(&rhs);
    let centre = solution.xyz();
    let r2 = solution[3] + centre.norm_squared();
    if !(r2 > 0.0 && r2.is_finite()) {
        return Err(ShellError::SphereFitDegenerate { vertices: count });
    }
    Ok((centre, r2.sqrt()))
}
