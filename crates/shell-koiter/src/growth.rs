//! Rest fundamental forms from growth and swelling laws (thesis §2.3,
//! "Choosing rest fundamental forms").
//!
//! Every constructor returns [`RestForms`]: one (ā, b̄) pair per face, each a
//! symmetric 2×2 matrix in the face's barycentric basis e₁ = v₁ − v₀,
//! e₂ = v₂ − v₀ of the rest mesh, with ā positive definite. Combine them with
//! thickness and material through [`RestForms::into_rest_state`].
//!
//! | law | constructor | thesis |
//! |---|---|---|
//! | no growth, ā = a⁰, b̄ = b⁰ | [`RestForms::no_growth`] | §2.3 |
//! | fields in (x, y) pulled back, ā = Tᵀā^{xy}T | [`pullback`] | §2.3 "Pullback Forms" |
//! | ā = e^{2s} a⁰ | [`isotropic_growth`] | §2.3 "Isotropic Growth" |
//! | ā = (1 + m̄μ)² a⁰ from mean moisture or heat | [`isotropic_swelling`] | §2.3 "Isotropic Growth" |
//! | radial metric dρ² + φ(ρ)²dθ² of constant K on a disk | [`RadialMetric`] | §2.7.2 "Radial Swelling of Disk" |
//! | moisture linear through the thickness | [`linear_swelling`] | §2.3 "Linear Differential Swelling" |
//! | bilayer, piecewise-constant moisture | [`bilayer_swelling`] | §2.3 "Piecewise Constant Differential Swelling" |
//! | anisotropic swelling along fibres | [`machine_direction_swelling`] | §2.3 "… with Machine Direction" |
//! | per-face values from JSON | [`RestForms::from_json_str`], [`RestForms::read_json`] | §2.3 (ā any SPD matrix) |
//! | a ramp between two rest states, linear or in log-metric | [`RestForms::interpolate`] | — |
//!
//! ## Through-thickness model
//! Offsetting the midsurface r by z along its normal n̂ gives the metric
//! g(z) = a − 2z b + O(z²) with b = −drᵀdn̂ (the crate's convention, see the
//! crate docs), so the top face z = h/2 (the side n̂ points to) has metric
//! a − h b and the bottom face a + h b. The swelling laws prescribe grown
//! metrics ḡ⁺ on top and ḡ⁻ at the bottom and read the rest forms off the
//! linear profile ā − 2z b̄ that they define:
//! ā = (ḡ⁺ + ḡ⁻)/2 and b̄ = (ḡ⁻ − ḡ⁺)/(2h) for a linear moisture profile;
//! b̄ = 3(ḡ⁻ − ḡ⁺)/(4h) for a bilayer, the least-squares linear fit of a
//! metric that jumps from ḡ⁻ to ḡ⁺ at z = 0 (van Rees et al., cited in the
//! thesis). Positive b̄ bends a face toward its normal, so swelling the top
//! (m⁺ > m⁻) gives b̄ < 0: the sheet curls away from its wetter side.
//!
//! The constructors evaluate the expanded formulas, in which b⁰ enters
//! through ḡ∓ multiplied by h and a⁰ through their difference divided by h,
//! rather than forming ḡ± first: the expansion avoids losing the small h b⁰
//! term to cancellation against a⁰ when h is much smaller than the radii of
//! curvature.
//!
//! ## Errata checked
//! The formulas of §2.3 are consistent with each other as printed: the
//! expanded ā, b̄ of linear and bilayer swelling follow from their ḡ±, the
//! bilayer's ⅔ factors make zero moisture return ā = a⁰, b̄ = b⁰, and the
//! machine-direction law with μ = μ⊥ is linear swelling. One inconsistency
//! is physical, not algebraic: the text says fibres swell more across than
//! along their direction (μ⊥ > μ) while Table 2.1 lists μ = 0.0025 >
//! μ⊥ = 0.001. The code applies μ along **d** and μ⊥ across it as the
//! formula states; which value goes where is the caller's choice. For the
//! disk-to-sphere benchmark of §2.7.1 see [`StereographicSphere`].

use std::path::Path;

use geom_common::TriMesh;
use nalgebra::{Matrix2, Matrix3x2, Vector2, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::checks::{
    check_len, check_rest_curvature, check_rest_metric, check_thickness, is_symmetric, row_major,
};
use crate::error::{Result, ShellError};
use crate::fundamental_forms::first_fundamental_form;
use crate::koiter_energy::ShapeOperator;
use crate::material::StVK;
use crate::midedge::MidEdgeNormals;
use crate::rest_state::{ShellRestState, rest_forms_of};

/// Largest |z| of a vertex, relative to the diagonal of the mesh's (x, y)
/// bounding box, that [`pullback`] accepts as lying in the plane z = 0.
///
/// Dropping z changes a face's metric by the square of its slope, so even
/// this tolerance's square (10⁻¹⁸) is far below round-off of the forms; it
/// only lets meshes whose z went through a file's decimal round trip pass.
pub const FLATNESS_TOLERANCE: f64 = 1e-9;

/// A world-space fibre direction is rejected when its projection into a face
/// is shorter than this fraction of it: the in-plane direction would then be
/// decided by noise in a nearly normal vector.
const PROJECTION_TOLERANCE: f64 = 1e-8;

/// Per-face rest forms (ā, b̄), validated: ā symmetric positive definite, b̄
/// symmetric and finite, one of each per face.
#[derive(Debug, Clone, PartialEq)]
pub struct RestForms {
    a_bar: Vec<Matrix2<f64>>,
    b_bar: Vec<Matrix2<f64>>,
}

impl RestForms {
    /// Rest forms from per-face matrices.
    ///
    /// Fails with [`ShellError::FieldLength`] (`b_bar`) if the lengths differ,
    /// [`ShellError::RestMetricNotSpd`] or [`ShellError::RestCurvatureInvalid`]
    /// naming the first bad face.
    pub fn try_new(a_bar: Vec<Matrix2<f64>>, b_bar: Vec<Matrix2<f64>>) -> Result<Self> {
        check_len("b_bar", b_bar.len(), a_bar.len())?;
        for (face, (a, b)) in a_bar.iter().zip(&b_bar).enumerate() {
            check_rest_metric(face, a)?;
            check_rest_curvature(face, b)?;
        }
        Ok(Self { a_bar, b_bar })
    }

    /// "No growth": the forms of the rest mesh itself, ā = a⁰ and b̄ = b⁰
    /// (thesis §2.3). Also the reference (a⁰, b⁰) the growth laws start from.
    ///
    /// Fails only if b⁰ is not finite (two faces folded onto each other make
    /// a mid-edge normal undefined).
    pub fn no_growth(mesh: &TriMesh, normals: MidEdgeNormals) -> Result<Self> {
        let (a0, b0) = rest_forms_of(mesh, normals);
        Self::try_new(a0, b0)
    }

    /// The rest forms a fraction `w` ∈ [0, 1] of the way from `self` to
    /// `target`, face by face: a growth ramp (w = 0 gives `self`, w = 1
    /// `target`).
    ///
    /// - [`RestInterpolation::Linear`]: ā_w = (1 − w)ā₀ + wā₁,
    ///   b̄_w = (1 − w)b̄₀ + wb̄₁.
    /// - [`RestInterpolation::Log`]: the geodesic of SPD matrices,
    ///   ā_w = ā₀^{½}(ā₀^{−½}ā₁ā₀^{−½})^w ā₀^{½}, so that a conformal target
    ///   ā₁ = λ²ā₀ is reached through λ^{2w}ā₀ (every length changes at a
    ///   constant logarithmic rate instead of the last few percent of the
    ///   ramp doing most of a strong shrinking), and
    ///   b̄_w = (1 − w)b̄₀ + w·sym(ā_w ā₁⁻¹ b̄₁): the target shape operator
    ///   ā₁⁻¹b̄₁ carried over to the metric ā_w (for b̄₁ = ā₁/R that is
    ///   b̄_w = wā_w/R, mean curvature w/R, when b̄₀ = 0).
    ///
    /// # Errors
    /// [`ShellError::FieldLength`] if the face counts differ,
    /// [`ShellError::InvalidParameter`] (`w`) outside [0, 1].
    pub fn interpolate(&self, target: &Self, w: f64, how: RestInterpolation) -> Result<Self> {
        check_len("target rest forms", target.num_faces(), self.num_faces())?;
        if !(0.0..=1.0).contains(&w) {
            return Err(ShellError::InvalidParameter {
                name: "w".into(),
                value: w,
                reason: "the interpolation fraction must lie in [0, 1]",
            });
        }
        let faces = self.a_bar.par_iter().zip(&self.b_bar);
        let (a_bar, b_bar) = faces
            .zip(target.a_bar.par_iter().zip(&target.b_bar))
            .map(|((a0, b0), (a1, b1))| match how {
                RestInterpolation::Linear => (a0 * (1.0 - w) + a1 * w, b0 * (1.0 - w) + b1 * w),
                RestInterpolation::Log => {
                    let root = spd_power(a0, 0.5);
                    let inv_root = spd_power(a0, -0.5);
                    let a_w = symmetrised(root * spd_power(&(inv_root * a1 * inv_root), w) * root);
                    let a1_inv = a1.try_inverse().expect("validated SPD");
                    let carried = symmetrised(a_w * a1_inv * b1);
                    (a_w, b0 * (1.0 - w) + carried * w)
                }
            })
            .unzip();
        Self::try_new(a_bar, b_bar)
    }

    /// "No growth" for any shape operator: ā = a⁰ and b̄ the rest mesh's
    /// second form as `operator` measures it (zero director angles, see
    /// [`crate::midedge_director::rest_state_from_rest_mesh`]; rest hinge
    /// heights from a⁰ for the hinge operator), so the rest mesh has zero
    /// energy.
    pub fn no_growth_for(mesh: &TriMesh, operator: ShapeOperator) -> Result<Self> {
        let (a0, b0) = match operator {
            ShapeOperator::AveragedMidEdge(normals) => rest_forms_of(mesh, normals),
            ShapeOperator::Hinge => crate::hinge::hinge_rest_forms_of(mesh),
            ShapeOperator::MidEdgeTan | ShapeOperator::MidEdgeSin => {
                let variant = operator.director().expect("director operator");
                let angles = vec![0.0; mesh.topology().edges().len()];
                crate::midedge_director::rest_forms_of(mesh, variant, &angles)
            }
        };
        Self::try_new(a0, b0)
    }

    /// Number of faces.
    pub fn num_faces(&self) -> usize {
        self.a_bar.len()
    }

    /// ā per face.
    pub fn a_bar(&self) -> &[Matrix2<f64>] {
        &self.a_bar
    }

    /// b̄ per face.
    pub fn b_bar(&self) -> &[Matrix2<f64>] {
        &self.b_bar
    }

    /// The per-face (ā, b̄) vectors.
    pub fn into_parts(self) -> (Vec<Matrix2<f64>>, Vec<Matrix2<f64>>) {
        (self.a_bar, self.b_bar)
    }

    /// A [`ShellRestState`] with these forms and per-face `thickness` and
    /// `material` (see [`ShellRestState::try_new`] for the checks).
    pub fn into_rest_state(
        self,
        thickness: Vec<f64>,
        material: Vec<StVK>,
    ) -> Result<ShellRestState> {
        ShellRestState::try_new(self.a_bar, self.b_bar, thickness, material)
    }

    /// Rest forms from a JSON document for a mesh of `num_faces` faces.
    ///
    /// Schema: an object with exactly two fields, each an array with one
    /// row-major 2×2 matrix per face,
    /// `{"a_bar": [[a11, a12, a21, a22], …], "b_bar": [[b11, b12, b21, b22], …]}`.
    ///
    /// Errors: [`ShellError::Json`] for malformed JSON or unknown fields;
    /// [`ShellError::FieldLength`] naming `a_bar` or `b_bar` for the wrong
    /// number of faces, or `a_bar[f]`/`b_bar[f]` for a matrix without four
    /// entries; [`ShellError::InvalidValue`] for a `null` entry (how
    /// serialisers write NaN, which JSON lacks), with the face;
    /// [`ShellError::RestMetricNotSpd`] / [`ShellError::RestCurvatureInvalid`]
    /// with the face.
    pub fn from_json_str(json: &str, num_faces: usize) -> Result<Self> {
        Self::parse_json(json, num_faces, "<string>")
    }

    /// [`Self::from_json_str`] on the contents of the file at `path`.
    pub fn read_json(path: impl AsRef<Path>, num_faces: usize) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|cause| geom_common::Error::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::parse_json(&text, num_faces, &path.display().to_string())
    }

    /// The forms as JSON in the schema of [`Self::from_json_str`].
    pub fn to_json_string(&self) -> String {
        let file = RestFormsFileOut {
            a_bar: self.a_bar.iter().map(row_major).collect(),
            b_bar: self.b_bar.iter().map(row_major).collect(),
        };
        serde_json::to_string(&file).expect("finite numbers always serialise")
    }

    /// Writes [`Self::to_json_string`] to `path`.
    pub fn write_json(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        std::fs::write(path, self.to_json_string()).map_err(|cause| {
            geom_common::Error::Io {
                path: path.to_path_buf(),
                cause,
            }
            .into()
        })
    }

    fn parse_json(json: &str, num_faces: usize, origin: &str) -> Result<Self> {
        let file: RestFormsFileIn =
            serde_json::from_str(json).map_err(|cause| ShellError::Json {
                origin: origin.to_owned(),
                cause,
            })?;
        let a_bar = matrices_from_json("a_bar", &file.a_bar, num_faces)?;
        let b_bar = matrices_from_json("b_bar", &file.b_bar, num_faces)?;
        Self::try_new(a_bar, b_bar)
    }
}

/// The JSON schema as read: entries may be `null` and rows of any length, so
/// that both become errors naming the face instead of a parser position.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RestFormsFileIn {
    a_bar: Vec<Vec<Option<f64>>>,
    b_bar: Vec<Vec<Option<f64>>>,
}

/// The JSON schema as written.
#[derive(Serialize)]
struct RestFormsFileOut {
    a_bar: Vec<[f64; 4]>,
    b_bar: Vec<[f64; 4]>,
}

fn matrices_from_json(
    name: &'static str,
    rows: &[Vec<Option<f64>>],
    num_faces: usize,
) -> Result<Vec<Matrix2<f64>>> {
    check_len(name, rows.len(), num_faces)?;
    rows.iter()
        .enumerate()
        .map(|(face, row)| {
            if row.len() != 4 {
                return Err(ShellError::FieldLength {
                    name: format!("{name}[{face}]"),
                    len: row.len(),
                    expected: 4,
                });
            }
            let entry = |i: usize| {
                row[i].ok_or(ShellError::InvalidValue {
                    name: name.into(),
                    index: face,
                    value: f64::NAN,
                    reason: "entry is null (JSON cannot hold NaN or infinity)",
                })
            };
            Ok(Matrix2::new(entry(0)?, entry(1)?, entry(2)?, entry(3)?))
        })
        .collect()
}

/// Rest forms from fields ā^{xy}, b̄^{xy} prescribed in the Euclidean (x, y)
/// coordinates of a flat rest mesh, pulled back to each face:
/// ā = Tᵀ ā^{xy}(ξ) T, b̄ = Tᵀ b̄^{xy}(ξ) T, T = [v₁⁰ − v₀⁰, v₂⁰ − v₀⁰] (x, y
/// components), ξ the face centroid (thesis §2.3, "Pullback Forms").
///
/// The fields must return finite symmetric matrices; the results are
/// symmetrised to remove round-off. Fails with [`ShellError::NotFlat`] if a
/// vertex is off the plane z = 0 (relative [`FLATNESS_TOLERANCE`]),
/// [`ShellError::InvalidValue`] (`a_bar_xy` or `b_bar_xy`, face index) if a
/// field value is not finite and symmetric, and as [`RestForms::try_new`] if
/// a pulled-back ā is not positive definite.
pub fn pullback<A, B>(mesh: &TriMesh, a_bar_xy: A, b_bar_xy: B) -> Result<RestForms>
where
    A: Fn(Vector2<f64>) -> Matrix2<f64>,
    B: Fn(Vector2<f64>) -> Matrix2<f64>,
{
    check_flat(mesh)?;
    let x = mesh.positions();
    let mut a_bar = Vec::with_capacity(mesh.num_faces());
    let mut b_bar = Vec::with_capacity(mesh.num_faces());
    for (face, corners) in mesh.faces().iter().enumerate() {
        let p = corners.map(|i| x[i].xy());
        let t = Matrix2::from_columns(&[p[1] - p[0], p[2] - p[0]]);
        let centroid = (p[0] + p[1] + p[2]) / 3.0;
        let a_xy = checked_field("a_bar_xy", face, a_bar_xy(centroid))?;
        let b_xy = checked_field("b_bar_xy", face, b_bar_xy(centroid))?;
        a_bar.push(symmetrised(t.transpose() * a_xy * t));
        b_bar.push(symmetrised(t.transpose() * b_xy * t));
    }
    RestForms::try_new(a_bar, b_bar)
}

/// The (x, y) field s²I of uniform isotropic growth by the length factor
/// `scale`, for [`pullback`]; on a flat mesh it pulls back to s² a⁰.
pub fn uniform_growth_xy(scale: f64) -> impl Fn(Vector2<f64>) -> Matrix2<f64> + Copy {
    move |_| Matrix2::identity() * (scale * scale)
}

/// The (x, y) field κ d̂ d̂ᵀ of a cylinder bent along the unit vector d̂ of
/// `direction` (its axis is perpendicular to d̂), for [`pullback`]:
/// diag(κ, 0) for d̂ = x̂. With the crate's b = −drᵀdn̂, κ > 0 bends the
/// sheet toward +z, around an axis on the +z side at distance 1/|κ|.
#[track_caller]
pub fn cylinder_curvature_xy(
    curvature: f64,
    direction: Vector2<f64>,
) -> impl Fn(Vector2<f64>) -> Matrix2<f64> + Copy {
    let d = direction
        .try_normalize(0.0)
        .expect("cylinder bending direction must be non-zero and finite");
    move |_| d * d.transpose() * curvature
}

/// The flat metric I in (x, y), for [`pullback`] (pulls back to a⁰).
pub fn identity_xy(_: Vector2<f64>) -> Matrix2<f64> {
    Matrix2::identity()
}

/// The zero form in (x, y), for [`pullback`] (no rest curvature).
pub fn zero_xy(_: Vector2<f64>) -> Matrix2<f64> {
    Matrix2::zeros()
}

/// The sphere of radius R stereographically projected onto the plane, as
/// (x, y) fields for the disk-to-sphere benchmark (thesis §2.7.1, "Isotropic
/// Growth", with Figure 2.2: R = 1/4 over the unit disk).
///
/// Projecting from the north pole onto the equatorial plane maps the sphere
/// conformally with metric λ²(dx² + dy²),
/// λ(ρ) = 2R² / (R² + ρ²), ρ² = x² + y²;
/// for R = 1/4 this is λ = 2/(1 + 16ρ²), and the unit disk covers the sphere
/// minus a polar cap of angular radius 2 arctan R (≈ 28° for R = 1/4). The thesis
/// gives only the radius; this formula follows from the projection: a point
/// at polar angle φ from the north pole lands at ρ = R cot(φ/2), so
/// dρ = −R dφ / (2 sin²(φ/2)) and the sphere's R dφ and R sin φ dθ become
/// λ dρ and λ ρ dθ with the λ above. Its Gaussian curvature by the formula
/// for a conformal metric, K = −Δ(ln λ)/λ², is 1/R² (−Δ ln λ =
/// Δ ln(R² + ρ²) = 4R²/(R² + ρ²)²). Projecting onto the tangent plane at the
/// south pole instead gives λ = 4R²/(4R² + ρ²), the same sphere over a disk
/// twice as large; it is not the formula λ = 2/(1 + 16ρ²).
///
/// The rest curvature is umbilic, b̄ = ā/R, so the disk closes toward +z
/// (centre on the side of its +z normal, given b = −drᵀdn̂); negate it for
/// the other side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereographicSphere {
    /// The sphere's radius R.
    pub radius: f64,
}

impl StereographicSphere {
    /// The conformal factor λ = 2R²/(R² + ρ²) at `p`.
    pub fn conformal_factor(&self, p: Vector2<f64>) -> f64 {
        let r2 = self.radius * self.radius;
        2.0 * r2 / (r2 + p.norm_squared())
    }

    /// ā^{xy} = λ² I at `p`.
    pub fn metric_xy(&self, p: Vector2<f64>) -> Matrix2<f64> {
        Matrix2::identity() * self.conformal_factor(p).powi(2)
    }

    /// b̄^{xy} = λ² I / R at `p`.
    pub fn curvature_xy(&self, p: Vector2<f64>) -> Matrix2<f64> {
        self.metric_xy(p) / self.radius
    }

    /// The rest forms of a flat `mesh` (usually the unit disk) that grows
    /// into this sphere: [`pullback`] of [`Self::metric_xy`] and
    /// [`Self::curvature_xy`].
    pub fn rest_forms(&self, mesh: &TriMesh) -> Result<RestForms> {
        pullback(mesh, |p| self.metric_xy(p), |p| self.curvature_xy(p))
    }

    /// The same metric with a flat rest curvature, b̄ = 0: the reading of
    /// thesis §2.7.1 in which only ā is set "per the conformal factor". The
    /// sphere then minimises the stretching term alone and costs bending,
    /// which the rim lowers by flaring outward, as the thesis describes.
    pub fn metric_rest_forms(&self, mesh: &TriMesh) -> Result<RestForms> {
        pullback(mesh, |p| self.metric_xy(p), zero_xy)
    }
}

/// A radially varying rest metric of constant Gaussian curvature K on a flat
/// (punctured) disk centred at the origin, after the non-Euclidean plates of
/// Sharon and Efrati (thesis §2.7.2, "Radial Swelling of Disk", Fig. 2.8).
///
/// In polar coordinates (ρ, θ) the metric is ā = dρ² + φ(ρ)² dθ²: radial
/// lengths keep their rest value and circles of radius ρ take the length
/// 2π φ(ρ). Its Gaussian curvature is K = −φ''/φ (the formula for a
/// geodesic polar metric), so φ(ρ) = sin(√K ρ)/√K for K > 0 (circles shorter
/// than 2πρ: the rim shrinks relative to the centre, a spherical cap of
/// radius 1/√K), φ = ρ for K = 0 and φ(ρ) = sinh(√−K ρ)/√−K for K < 0 (the
/// rim grows: saddles and wavy edges). Pulled back to (x, y),
/// ā^{xy} = ρ̂ρ̂ᵀ + (φ/ρ)² θ̂θ̂ᵀ, which tends to I at the centre; b̄ = 0, so the
/// flat state is an unstable equilibrium that a perturbation must break.
/// The thesis does not give its two profiles; this family has one
/// parameter K per disk and an exact curvature to measure against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadialMetric {
    /// The prescribed Gaussian curvature K.
    pub gaussian_curvature: f64,
}

impl RadialMetric {
    /// φ(ρ)/ρ, evaluated without cancellation near ρ = 0.
    pub fn circle_ratio(&self, rho: f64) -> f64 {
        let k = self.gaussian_curvature;
        let x2 = k.abs() * rho * rho;
        if x2 < 1e-6 {
            // sin x / x = 1 − x²/6 + x⁴/120, sinh x / x = 1 + x²/6 + x⁴/120.
            return 1.0 - k * rho * rho / 6.0 + x2 * x2 / 120.0;
        }
        let x = x2.sqrt();
        if k > 0.0 { x.sin() / x } else { x.sinh() / x }
    }

    /// ā^{xy} at `p`.
    pub fn metric_xy(&self, p: Vector2<f64>) -> Matrix2<f64> {
        let rho = p.norm();
        if rho == 0.0 {
            return Matrix2::identity();
        }
        let radial = p / rho;
        let ratio = self.circle_ratio(rho);
        let tangential = Vector2::new(-radial.y, radial.x);
        radial * radial.transpose() + tangential * tangential.transpose() * (ratio * ratio)
    }

    /// The rest forms of a flat `mesh` centred at the origin.
    ///
    /// Fails with [`ShellError::InvalidParameter`] if K is not finite or
    /// some face centroid lies at √K ρ ≥ π, where φ vanishes (K > 0: the
    /// disk would cover more than the sphere), and as [`pullback`].
    pub fn rest_forms(&self, mesh: &TriMesh) -> Result<RestForms> {
        let k = self.gaussian_curvature;
        let reach = mesh
            .positions()
            .iter()
            .map(|p| p.xy().norm())
            .fold(0.0, f64::max);
        if !k.is_finite() || (k > 0.0 && k.sqrt() * reach >= std::f64::consts::PI) {
            return Err(ShellError::InvalidParameter {
                name: "gaussian_curvature".into(),
                value: k,
                reason: "must be finite, with √K · (largest radius) < π",
            });
        }
        pullback(mesh, |p| self.metric_xy(p), zero_xy)
    }
}

/// Isotropic growth uniform through the thickness: ā = e^{2s} a⁰, b̄ = b⁰
/// for a per-face conformal factor s (thesis §2.3, "Isotropic Growth");
/// s > 0 grows, s < 0 shrinks.
///
/// `reference` holds (a⁰, b⁰), e.g. from [`RestForms::no_growth`]. Fails with
/// [`ShellError::FieldLength`] (`s`) or [`ShellError::InvalidValue`] (`s`,
/// face index) for a non-finite s.
pub fn isotropic_growth(reference: &RestForms, s: &[f64]) -> Result<RestForms> {
    check_len("s", s.len(), reference.num_faces())?;
    check_finite("s", s)?;
    let a_bar = reference
        .a_bar
        .iter()
        .zip(s)
        .map(|(a0, &s)| a0 * (2.0 * s).exp())
        .collect();
    RestForms::try_new(a_bar, reference.b_bar.clone())
}

/// Isotropic swelling uniform through the thickness from the mean moisture
/// (or temperature) m̄ = (m⁺ + m⁻)/2 of each face: ā = (1 + m̄μ)² a⁰,
/// b̄ = b⁰ — [`isotropic_growth`] with e^s = 1 + m̄μ (thesis §2.3,
/// "Isotropic Growth": plastic shrinking when heated has μ < 0).
///
/// Fails with [`ShellError::InvalidValue`] (`mu`) for a non-finite μ,
/// [`ShellError::FieldLength`] (`moisture`) for the wrong number of faces and
/// [`ShellError::SwellingFactorNotPositive`] if 1 + m̄μ ≤ 0 on a face.
pub fn isotropic_swelling(
    reference: &RestForms,
    moisture: &FaceMoisture,
    mu: f64,
) -> Result<RestForms> {
    check_finite("mu", &[mu])?;
    check_len("moisture", moisture.num_faces(), reference.num_faces())?;
    let a_bar = reference
        .a_bar
        .iter()
        .enumerate()
        .map(|(face, a0)| {
            let mean = 0.5 * (moisture.plus[face] + moisture.minus[face]);
            let factor = swelling_factor(mean, mu, face, "1 + m̄μ")?;
            Ok(a0 * (factor * factor))
        })
        .collect::<Result<Vec<_>>>()?;
    RestForms::try_new(a_bar, reference.b_bar.clone())
}

/// Moisture (or temperature) at the top (m⁺, the side of the face normal)
/// and bottom (m⁻) of the shell, one value per face.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceMoisture {
    plus: Vec<f64>,
    minus: Vec<f64>,
}

impl FaceMoisture {
    /// Per-face values from per-vertex m⁺, m⁻: each face takes the mean of
    /// its three vertices (thesis §2.3, "Linear Differential Swelling").
    ///
    /// Fails with [`ShellError::FieldLength`] (`m_plus`/`m_minus`, expected
    /// the vertex count) or [`ShellError::InvalidValue`] (vertex index) for a
    /// non-finite value.
    pub fn from_vertices(mesh: &TriMesh, m_plus: &[f64], m_minus: &[f64]) -> Result<Self> {
        for (name, m) in [("m_plus", m_plus), ("m_minus", m_minus)] {
            check_len(name, m.len(), mesh.num_vertices())?;
            check_finite(name, m)?;
        }
        let mean = |m: &[f64]| -> Vec<f64> {
            mesh.faces()
                .iter()
                .map(|f| (m[f[0]] + m[f[1]] + m[f[2]]) / 3.0)
                .collect()
        };
        Ok(Self {
            plus: mean(m_plus),
            minus: mean(m_minus),
        })
    }

    /// Per-face values given directly; fails like [`Self::from_vertices`]
    /// (lengths must agree, indices are faces).
    pub fn from_faces(plus: Vec<f64>, minus: Vec<f64>) -> Result<Self> {
        check_len("m_minus", minus.len(), plus.len())?;
        check_finite("m_plus", &plus)?;
        check_finite("m_minus", &minus)?;
        Ok(Self { plus, minus })
    }

    /// The same m⁺, m⁻ on all `num_faces` faces.
    pub fn uniform(num_faces: usize, plus: f64, minus: f64) -> Result<Self> {
        Self::from_faces(vec![plus; num_faces], vec![minus; num_faces])
    }

    /// Number of faces.
    pub fn num_faces(&self) -> usize {
        self.plus.len()
    }

    /// m⁺ per face.
    pub fn plus(&self) -> &[f64] {
        &self.plus
    }

    /// m⁻ per face.
    pub fn minus(&self) -> &[f64] {
        &self.minus
    }
}

/// Linear differential swelling: moisture varying linearly through the
/// thickness swells the top and bottom metrics to
/// ḡ⁺ = (1 + m⁺μ)² (a⁰ − h b⁰), ḡ⁻ = (1 + m⁻μ)² (a⁰ + h b⁰), so
/// ā = [(1+m⁺μ)² + (1+m⁻μ)²]/2 · a⁰ + h [(1+m⁻μ)² − (1+m⁺μ)²]/2 · b⁰,
/// b̄ = [(1+m⁻μ)² − (1+m⁺μ)²]/(2h) · a⁰ + [(1+m⁺μ)² + (1+m⁻μ)²]/2 · b⁰
/// (thesis §2.3, "Linear Differential Swelling").
///
/// `mu` is the moisture expansion coefficient μ, `thickness` the per-face h.
/// Fails with [`ShellError::FieldLength`] / [`ShellError::InvalidValue`] for
/// mismatched or invalid inputs (h must be finite and > 0, μ finite) and
/// [`ShellError::SwellingFactorNotPositive`] if 1 + m±μ ≤ 0 on a face.
pub fn linear_swelling(
    reference: &RestForms,
    moisture: &FaceMoisture,
    mu: f64,
    thickness: &[f64],
) -> Result<RestForms> {
    check_finite("mu", &[mu])?;
    isotropic_layers(reference, moisture, (mu, mu), thickness, Profile::Linear)
}

/// The expansion coefficients μ⁺ (top layer) and μ⁻ (bottom layer) of a
/// bilayer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bilayer {
    /// μ⁺ of the top layer.
    pub mu_plus: f64,
    /// μ⁻ of the bottom layer.
    pub mu_minus: f64,
}

/// Piecewise-constant (bilayer) differential swelling after van Rees et al.:
/// layer metrics ḡ⁺ = (1 + m⁺μ⁺)² (a⁰ − ⅔ h b⁰), ḡ⁻ = (1 + m⁻μ⁻)² (a⁰ + ⅔ h b⁰)
/// and the energetically equivalent linear profile ā = (ḡ⁺ + ḡ⁻)/2,
/// b̄ = 3(ḡ⁻ − ḡ⁺)/(4h), i.e.
/// ā = [(1+m⁺μ⁺)² + (1+m⁻μ⁻)²]/2 · a⁰ + h [(1+m⁻μ⁻)² − (1+m⁺μ⁺)²]/3 · b⁰,
/// b̄ = 3 [(1+m⁻μ⁻)² − (1+m⁺μ⁺)²]/(4h) · a⁰ + [(1+m⁺μ⁺)² + (1+m⁻μ⁻)²]/2 · b⁰
/// (thesis §2.3, "Piecewise Constant Differential Swelling").
///
/// The ⅔ is what makes zero moisture reproduce ā = a⁰, b̄ = b⁰ through the
/// 3/(4h) fit. Per-face `thickness` lets ribs be thicker than the sheet.
/// Fails like [`linear_swelling`].
pub fn bilayer_swelling(
    reference: &RestForms,
    moisture: &FaceMoisture,
    coefficients: Bilayer,
    thickness: &[f64],
) -> Result<RestForms> {
    check_finite("mu_plus", &[coefficients.mu_plus])?;
    check_finite("mu_minus", &[coefficients.mu_minus])?;
    isotropic_layers(
        reference,
        moisture,
        (coefficients.mu_plus, coefficients.mu_minus),
        thickness,
        Profile::Bilayer,
    )
}

/// The expansion coefficients along (μ) and across (μ⊥) the fibre direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MachineDirection {
    /// μ along the machine direction **d**.
    pub mu: f64,
    /// μ⊥ along **d**⊥.
    pub mu_perp: f64,
}

/// Linear differential swelling with a machine direction (thesis §2.3,
/// "Linear Differential Swelling with Machine Direction"):
/// ḡ± = Tᵀ M± T⁻ᵀ (a⁰ ∓ h b⁰) T⁻¹ M± T, ā = (ḡ⁺ + ḡ⁻)/2,
/// b̄ = (ḡ⁻ − ḡ⁺)/(2h), with T = [**d** **d**⊥]⁻¹,
/// M± = diag(1 + m±μ, 1 + m±μ⊥) and **d**⊥ the a⁰-orthogonal direction,
/// **d**ᵀ a⁰ **d**⊥ = 0 (taken as J a⁰ **d**, J the rotation by 90°).
///
/// T⁻¹M±T is the growth map: it stretches **d** by 1 + m±μ and **d**⊥ by
/// 1 + m±μ⊥ in barycentric coordinates, and ḡ± is (a⁰ ∓ h b⁰) pulled back by
/// it. Rescaling **d** or **d**⊥ leaves it unchanged, so `directions` (one
/// barycentric vector per face) need not be normalised. With μ = μ⊥ the map
/// is (1 + m±μ) I and this is [`linear_swelling`].
///
/// Fails like [`linear_swelling`], plus [`ShellError::InvalidValue`]
/// (`directions`, face index) for a zero or non-finite direction.
pub fn machine_direction_swelling(
    reference: &RestForms,
    moisture: &FaceMoisture,
    coefficients: MachineDirection,
    directions: &[Vector2<f64>],
    thickness: &[f64],
) -> Result<RestForms> {
    let n = reference.num_faces();
    check_inputs(moisture, thickness, n)?;
    check_len("directions", directions.len(), n)?;
    check_finite("mu", &[coefficients.mu])?;
    check_finite("mu_perp", &[coefficients.mu_perp])?;
    let mut a_bar = Vec::with_capacity(n);
    let mut b_bar = Vec::with_capacity(n);
    for face in 0..n {
        let (a0, b0) = (&reference.a_bar[face], &reference.b_bar[face]);
        let d = directions[face];
        let d_perp = Matrix2::new(0.0, -1.0, 1.0, 0.0) * a0 * d;
        let frame = Matrix2::from_columns(&[d, d_perp]);
        // det [d, J a⁰ d] = dᵀ a⁰ d, positive for any non-zero finite d.
        let frame_inv = frame
            .try_inverse()
            .filter(|_| d.iter().all(|c| c.is_finite()) && d.dot(&(a0 * d)) > 0.0)
            .ok_or(ShellError::InvalidValue {
                name: "directions".into(),
                index: face,
                value: d.norm(),
                reason: "machine direction must be finite and non-zero",
            })?;
        let (m_plus, m_minus) = (moisture.plus[face], moisture.minus[face]);
        let stretch = |m: f64, names: [&'static str; 2]| -> Result<Matrix2<f64>> {
            let along = swelling_factor(m, coefficients.mu, face, names[0])?;
            let across = swelling_factor(m, coefficients.mu_perp, face, names[1])?;
            Ok(frame * Matrix2::new(along, 0.0, 0.0, across) * frame_inv)
        };
        let (f_plus, f_minus) = (
            stretch(m_plus, ["1 + m⁺μ", "1 + m⁺μ⊥"])?,
            stretch(m_minus, ["1 + m⁻μ", "1 + m⁻μ⊥"])?,
        );
        let (a, b) = layered(a0, b0, &f_plus, &f_minus, thickness[face], Profile::Linear);
        a_bar.push(a);
        b_bar.push(b);
    }
    RestForms::try_new(a_bar, b_bar)
}

/// Per-face machine directions, in barycentric coordinates, from a
/// world-space direction field evaluated at each face's rest centroid and
/// projected into the face: **d** = (a⁰)⁻¹ Tᵀ w with T = [e₁ e₂] (3×2), the
/// least-squares solution of T **d** ≈ w.
///
/// Fails with [`ShellError::InvalidValue`] (`directions`, face index) if w is
/// not finite or its projection is shorter than 10⁻⁸ |w| (w normal to the
/// face).
pub fn fibre_directions_from_world<F>(mesh: &TriMesh, direction: F) -> Result<Vec<Vector2<f64>>>
where
    F: Fn(Vector3<f64>) -> Vector3<f64>,
{
    let x = mesh.positions();
    mesh.faces()
        .iter()
        .enumerate()
        .map(|(face, corners)| {
            let v = corners.map(|i| x[i]);
            let t = Matrix3x2::from_columns(&[v[1] - v[0], v[2] - v[0]]);
            let w = direction((v[0] + v[1] + v[2]) / 3.0);
            let a0_inv = first_fundamental_form(&v)
                .try_inverse()
                .expect("a valid mesh has no degenerate faces");
            let d = a0_inv * t.transpose() * w;
            let projected = (t * d).norm();
            let w_norm = w.norm();
            if w_norm.is_finite() && projected > PROJECTION_TOLERANCE * w_norm {
                Ok(d)
            } else {
                Err(ShellError::InvalidValue {
                    name: "directions".into(),
                    index: face,
                    value: if w_norm > 0.0 {
                        projected / w_norm
                    } else {
                        0.0
                    },
                    reason: "world direction must be finite and not normal to the face",
                })
            }
        })
        .collect()
}

/// How moisture varies through the thickness: the offset c of the layer
/// metrics ḡ± = F±ᵀ(a⁰ ∓ c h b⁰)F± and the slope k of b̄ = k (ḡ⁻ − ḡ⁺)/h.
#[derive(Debug, Clone, Copy)]
enum Profile {
    /// c = 1, k = ½ (linear moisture profile).
    Linear,
    /// c = ⅔, k = ¾ (piecewise constant, van Rees).
    Bilayer,
}

impl Profile {
    fn offset_and_slope(self) -> (f64, f64) {
        match self {
            Profile::Linear => (1.0, 0.5),
            Profile::Bilayer => (2.0 / 3.0, 0.75),
        }
    }

    /// Names of the top and bottom swelling factors, for errors.
    fn factor_names(self) -> [&'static str; 2] {
        match self {
            Profile::Linear => ["1 + m⁺μ", "1 + m⁻μ"],
            Profile::Bilayer => ["1 + m⁺μ⁺", "1 + m⁻μ⁻"],
        }
    }
}

/// ā, b̄ of one face from growth maps F⁺, F⁻ of the two layers, expanded as
/// ā = (A⁺ + A⁻)/2 + (c h/2)(B⁻ − B⁺), b̄ = (k/h)(A⁻ − A⁺) + k c (B⁺ + B⁻) with
/// A± = F±ᵀa⁰F±, B± = F±ᵀb⁰F± (k c = ½ in both profiles).
fn layered(
    a0: &Matrix2<f64>,
    b0: &Matrix2<f64>,
    f_plus: &Matrix2<f64>,
    f_minus: &Matrix2<f64>,
    h: f64,
    profile: Profile,
) -> (Matrix2<f64>, Matrix2<f64>) {
    let (c, k) = profile.offset_and_slope();
    let pull = |f: &Matrix2<f64>, m: &Matrix2<f64>| symmetrised(f.transpose() * m * f);
    let (a_plus, a_minus) = (pull(f_plus, a0), pull(f_minus, a0));
    let (b_plus, b_minus) = (pull(f_plus, b0), pull(f_minus, b0));
    let a = (a_plus + a_minus) * 0.5 + (b_minus - b_plus) * (0.5 * c * h);
    let b = (a_minus - a_plus) * (k / h) + (b_plus + b_minus) * (k * c);
    (a, b)
}

/// Linear or bilayer swelling with isotropic factors (1 + m±μ±) I.
fn isotropic_layers(
    reference: &RestForms,
    moisture: &FaceMoisture,
    (mu_plus, mu_minus): (f64, f64),
    thickness: &[f64],
    profile: Profile,
) -> Result<RestForms> {
    let n = reference.num_faces();
    check_inputs(moisture, thickness, n)?;
    let names = profile.factor_names();
    let mut a_bar = Vec::with_capacity(n);
    let mut b_bar = Vec::with_capacity(n);
    for (face, &h) in thickness.iter().enumerate() {
        let top = swelling_factor(moisture.plus[face], mu_plus, face, names[0])?;
        let bottom = swelling_factor(moisture.minus[face], mu_minus, face, names[1])?;
        let (a, b) = layered(
            &reference.a_bar[face],
            &reference.b_bar[face],
            &(Matrix2::identity() * top),
            &(Matrix2::identity() * bottom),
            h,
            profile,
        );
        a_bar.push(a);
        b_bar.push(b);
    }
    RestForms::try_new(a_bar, b_bar)
}

/// 1 + mμ, which must be positive (a layer cannot shrink to nothing).
fn swelling_factor(m: f64, mu: f64, face: usize, factor_name: &'static str) -> Result<f64> {
    let factor = 1.0 + m * mu;
    if factor > 0.0 && factor.is_finite() {
        Ok(factor)
    } else {
        Err(ShellError::SwellingFactorNotPositive {
            face,
            factor_name,
            factor,
        })
    }
}

/// Moisture and thickness have one entry per face; thickness finite, > 0.
fn check_inputs(moisture: &FaceMoisture, thickness: &[f64], num_faces: usize) -> Result<()> {
    check_len("moisture", moisture.num_faces(), num_faces)?;
    check_len("thickness", thickness.len(), num_faces)?;
    check_thickness(thickness)
}

fn check_finite(name: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(ShellError::InvalidValue {
            name: name.into(),
            index,
            value: values[index],
            reason: "must be finite",
        }),
        None => Ok(()),
    }
}

/// Every vertex within [`FLATNESS_TOLERANCE`] of z = 0, relative to the
/// diagonal of the (x, y) bounding box.
fn check_flat(mesh: &TriMesh) -> Result<()> {
    let (lo, hi) = mesh.bounding_box();
    let scale = (hi - lo).xy().norm();
    match mesh
        .positions()
        .iter()
        .position(|p| p.z.abs() > FLATNESS_TOLERANCE * scale)
    {
        Some(vertex) => Err(ShellError::NotFlat {
            vertex,
            z: mesh.positions()[vertex].z,
        }),
        None => Ok(()),
    }
}

/// How [`RestForms::interpolate`] blends two rest states.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RestInterpolation {
    /// Entry by entry.
    #[default]
    Linear,
    /// Along the geodesic of SPD metrics (log-metric), with the target shape
    /// operator carried along.
    Log,
}

/// M^p of a symmetric positive definite 2×2 matrix, by its eigenvectors.
fn spd_power(m: &Matrix2<f64>, p: f64) -> Matrix2<f64> {
    let eig = m.symmetric_eigen();
    let d = Matrix2::from_diagonal(&eig.eigenvalues.map(|l| l.powf(p)));
    eig.eigenvectors * d * eig.eigenvectors.transpose()
}

/// A field value at face `face`'s centroid must be finite and symmetric.
fn checked_field(name: &str, face: usize, m: Matrix2<f64>) -> Result<Matrix2<f64>> {
    if is_symmetric(&m) {
        Ok(m)
    } else {
        Err(ShellError::InvalidValue {
            name: name.into(),
            index: face,
            value: m[(0, 1)] - m[(1, 0)],
            reason: "field value at the face centroid must be finite and symmetric",
        })
    }
}

fn symmetrised(m: Matrix2<f64>) -> Matrix2<f64> {
    let off = 0.5 * (m[(0, 1)] + m[(1, 0)]);
    Matrix2::new(m[(0, 0)], off, off, m[(1, 1)])
}
