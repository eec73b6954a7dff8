//! The rest state of a shell: per-face rest forms ā, b̄, thickness and
//! material (thesis §2.3, "Choosing rest fundamental forms").
//!
//! All forms are 2×2 matrices in each face's own barycentric basis
//! (e₁ = v₁ − v₀, e₂ = v₂ − v₀ of the rest mesh). The rest state is immutable;
//! when moisture or heat changes ā and b̄, a new one is built (constructors
//! for growth and swelling live in [`crate::growth`]).

use geom_common::TriMesh;
use nalgebra::{Matrix2, Vector3};

use crate::checks::{check_len, check_rest_curvature, check_rest_metric, check_thickness};
use crate::error::{Result, ShellError};
use crate::fundamental_forms::{first_fundamental_form, second_fundamental_form};
use crate::material::StVK;
use crate::midedge::MidEdgeNormals;

/// Per-face rest forms, thickness and material of a shell.
#[derive(Debug, Clone, PartialEq)]
pub struct ShellRestState {
    a_bar: Vec<Matrix2<f64>>,
    b_bar: Vec<Matrix2<f64>>,
    a_bar_inv: Vec<Matrix2<f64>>,
    thickness: Vec<f64>,
    material: Vec<StVK>,
}

impl ShellRestState {
    /// A rest state from per-face forms, thicknesses and materials.
    ///
    /// Checks that every ā is symmetric positive definite and every b̄
    /// symmetric and finite (named errors with the face index), and that all
    /// fields have one value per face with thickness > 0.
    pub fn try_new(
        a_bar: Vec<Matrix2<f64>>,
        b_bar: Vec<Matrix2<f64>>,
        thickness: Vec<f64>,
        material: Vec<StVK>,
    ) -> Result<Self> {
        let n = a_bar.len();
        check_len("b_bar", b_bar.len(), n)?;
        check_len("thickness", thickness.len(), n)?;
        check_len("material", material.len(), n)?;
        for (face, (a, b)) in a_bar.iter().zip(&b_bar).enumerate() {
            check_rest_metric(face, a)?;
            check_rest_curvature(face, b)?;
        }
        check_thickness(&thickness)?;
        let a_bar_inv = a_bar
            .iter()
            .map(|a| a.try_inverse().expect("positive determinant"))
            .collect();
        for (face, m) in material.iter().enumerate() {
            if !(m.alpha.is_finite() && m.alpha >= 0.0 && m.beta.is_finite() && m.beta > 0.0) {
                return Err(ShellError::InvalidValue {
                    name: "material".into(),
                    index: face,
                    value: m.beta,
                    reason: "needs α ≥ 0 and β > 0 (E > 0, 0 ≤ ν < 0.5)",
                });
            }
        }
        Ok(Self {
            a_bar,
            b_bar,
            a_bar_inv,
            thickness,
            material,
        })
    }

    /// "No growth": ā = a⁰ and b̄ = b⁰ of the mesh as given, with uniform
    /// thickness and material.
    pub fn from_rest_mesh(
        mesh: &TriMesh,
        normals: MidEdgeNormals,
        thickness: f64,
        material: StVK,
    ) -> Result<Self> {
        let (a0, b0) = rest_forms_of(mesh, normals);
        let n = a0.len();
        Self::try_new(a0, b0, vec![thickness; n], vec![material; n])
    }

    /// Number of faces.
    pub fn num_faces(&self) -> usize {
        self.a_bar.len()
    }

    /// ā of face `f`.
    pub fn a_bar(&self, f: usize) -> &Matrix2<f64> {
        &self.a_bar[f]
    }

    /// b̄ of face `f`.
    pub fn b_bar(&self, f: usize) -> &Matrix2<f64> {
        &self.b_bar[f]
    }

    /// ā⁻¹ of face `f` (computed once).
    pub fn a_bar_inv(&self, f: usize) -> &Matrix2<f64> {
        &self.a_bar_inv[f]
    }

    /// Thickness h of face `f`.
    pub fn thickness(&self, f: usize) -> f64 {
        self.thickness[f]
    }

    /// Material of face `f`.
    pub fn material(&self, f: usize) -> &StVK {
        &self.material[f]
    }

    /// Rest area of face `f`, √det ā / 2 (the canonical triangle has area ½).
    pub fn rest_area(&self, f: usize) -> f64 {
        0.5 * self.a_bar[f].determinant().sqrt()
    }
}

/// The first and second fundamental forms (a⁰, b⁰) of every face of `mesh`.
pub fn rest_forms_of(
    mesh: &TriMesh,
    normals: MidEdgeNormals,
) -> (Vec<Matrix2<f64>>, Vec<Matrix2<f64>>) {
    let x = mesh.positions();
    let opposite = mesh.topology().opposite_vertices();
    mesh.faces()
        .iter()
        .zip(opposite)
        .map(|(face, opp)| {
            let v: [Vector3<f64>; 3] = face.map(|i| x[i]);
            let q = opp.map(|o| o.map(|i| x[i]));
            (
                first_fundamental_form(&v),
                second_fundamental_form(&v, &q, normals),
            )
        })
        .unzip()
}
