//! The MLS isometry constraints of thesis eq. 3.2.

use geom_common::mls::{MlsOptions, PlateStencils, PointWeights};
use geom_common::tangent_plane::RestCoordinates;
use nalgebra::{DMatrixViewMut, Matrix2, Matrix3x2, SMatrix, Vector3};

use super::ConstraintSet;
use crate::error::{IsometryError, Result};

/// Which second constraint accompanies `g_tr = tr(C) − 2`, `C = FᵀF`.
///
/// Both pairs vanish exactly when `C = I`. They differ in how the second
/// constraint grows with the deviatoric strain `d = |dev C|`, the half
/// difference of the eigenvalues of `C`: `g_det = det C − 1` is
/// `−d² + O(tr)` when `g_tr = 0`, so at the isometric state its gradient
/// equals that of `g_tr` (`adj C = I`) and the pair is rank one there, while
/// `g_dev` grows like `d` and its gradient is orthogonal to that of `g_tr`
/// in strain space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IsometryForm {
    /// `g_det = det(C) − 1` (thesis eq. 3.2).
    #[default]
    TraceDeterminant,
    /// `g_dev = √(d² + δ²) − δ` with `d² = ((C₁₁ − C₂₂)/2)² + C₁₂²` and
    /// `δ =` [`DEVIATOR_SMOOTHING`], which makes it smooth at `d = 0`.
    TraceDeviator,
}

/// The smoothing `δ` of [`IsometryForm::TraceDeviator`]: below this
/// deviatoric strain the constraint is quadratic.
pub const DEVIATOR_SMOOTHING: f64 = 1e-6;

/// Two constraints per sample `i` on its MLS deformation gradient `Fᵢ`
/// (thesis §3.3, mass weights `W = diag(mⱼ)`):
///
/// `g_tr = tr(FᵢᵀFᵢ) − 2 = 0`, `g_det = det(FᵢᵀFᵢ) − 1 = 0` (eq. 3.2),
///
/// which together say that the averaged strain `FᵢᵀFᵢ − I` vanishes. Their
/// gradients, `∂g_tr/∂F = 2F` and `∂g_det/∂F = 2F (FᵀF)^adj`, become
/// `2F (XWXᵀ)⁻¹XW` and `2F (FᵀF)^adj (XWXᵀ)⁻¹XW` in the positions through
/// the constant MLS coefficients (eq. 3.2, second display).
#[derive(Debug, Clone)]
pub struct IsometryConstraints {
    stencils: PlateStencils,
    form: IsometryForm,
    /// Per sample: itself, then its neighbours (the stencil's local order).
    nodes: Vec<usize>,
    offsets: Vec<usize>,
}

impl IsometryConstraints {
    /// Stencils from rest coordinates `Xⱼⁱ` and lumped masses `mⱼ`.
    ///
    /// # Errors
    /// [`IsometryError::TooFewNeighbours`] (fewer than 2),
    /// [`IsometryError::SingularMoment`] (collinear neighbours, singular
    /// `XWXᵀ`), [`IsometryError::CoincidentSamples`], naming the lowest failing
    /// sample; [`IsometryError::Length`] / [`IsometryError::InvalidParameter`]
    /// for masses of the wrong length or not positive.
    pub fn new(rest: &RestCoordinates<2>, masses: &[f64]) -> Result<Self> {
        if masses.len() != rest.len() {
            return Err(IsometryError::Length {
                name: "masses",
                len: masses.len(),
                expected: rest.len(),
            });
        }
        for &m in masses {
            crate::error::positive("mass", m)?;
        }
        let stencils = PlateStencils::try_new(rest, &PointWeights(masses), &MlsOptions::default())
            .map_err(IsometryError::from_stencil)?;
        let mut nodes = Vec::with_capacity(stencils.neighbourhoods().num_pairs() + rest.len());
        let mut offsets = Vec::with_capacity(rest.len() + 1);
        offsets.push(0);
        for i in 0..stencils.len() {
            nodes.extend(stencils.stencil_nodes(i));
            offsets.push(nodes.len());
        }
        Ok(Self {
            stencils,
            form: IsometryForm::TraceDeterminant,
            nodes,
            offsets,
        })
    }

    /// The same constraints with the second one of `form`.
    pub fn with_form(mut self, form: IsometryForm) -> Self {
        self.form = form;
        self
    }

    /// The pair of constraints in use.
    pub fn form(&self) -> IsometryForm {
        self.form
    }

    /// The MLS stencils.
    pub fn stencils(&self) -> &PlateStencils {
        &self.stencils
    }

    /// `Fᵢ` at positions `y`.
    pub fn deformation_gradient(&self, i: usize, y: &[Vector3<f64>]) -> Matrix3x2<f64> {
        self.stencils.deformation_gradient(i, y)
    }

    /// The principal stretches `√μ` of `FᵢᵀFᵢ`, smaller first.
    pub fn principal_stretches(&self, i: usize, y: &[Vector3<f64>]) -> [f64; 2] {
        principal_stretches(&self.deformation_gradient(i, y))
    }
}

/// `(FᵀF)^adj` of a symmetric 2×2 matrix: `tr(C) I − C`.
#[allow(non_snake_case)]
fn adjugate(C: &Matrix2<f64>) -> Matrix2<f64> {
    Matrix2::identity() * C.trace() - C
}

#[allow(non_snake_case)]
fn principal_stretches(F: &Matrix3x2<f64>) -> [f64; 2] {
    let C = F.tr_mul(F);
    let mean = 0.5 * C.trace();
    let dev = (0.25 * (C[(0, 0)] - C[(1, 1)]).powi(2) + C[(0, 1)] * C[(1, 0)]).sqrt();
    [(mean - dev).max(0.0).sqrt(), (mean + dev).sqrt()]
}

/// `∂²g_det/∂vec(F)²` (6×6, column-major vec): the derivative of
/// `2F adj(C)` along `dF` is `2 dF adj(C) + 2F (tr(dC) I − dC)` with
/// `dC = dFᵀF + FᵀdF`.
#[allow(non_snake_case)]
pub(crate) fn det_hessian(F: &Matrix3x2<f64>) -> SMatrix<f64, 6, 6> {
    let C = F.tr_mul(F);
    let adj = adjugate(&C);
    let mut h = SMatrix::<f64, 6, 6>::zeros();
    for col in 0..6 {
        let mut dF = Matrix3x2::zeros();
        dF[(col % 3, col / 3)] = 1.0;
        let dC = dF.tr_mul(F) + F.tr_mul(&dF);
        let d = dF * adj * 2.0 + F * (Matrix2::identity() * dC.trace() - dC) * 2.0;
        h.column_mut(col).copy_from_slice(d.as_slice());
    }
    h
}

/// `g_dev` of [`IsometryForm::TraceDeviator`] and `∂g_dev/∂C`
/// (symmetric): `(1/2r) [[s, t], [t, −s]]` with `s = (C₁₁ − C₂₂)/2`,
/// `t = C₁₂`, `r = √(s² + t² + δ²)`.
#[allow(non_snake_case)]
fn deviator(C: &Matrix2<f64>) -> (f64, Matrix2<f64>) {
    let (s, t) = (0.5 * (C[(0, 0)] - C[(1, 1)]), 0.5 * (C[(0, 1)] + C[(1, 0)]));
    let r = (s * s + t * t + DEVIATOR_SMOOTHING * DEVIATOR_SMOOTHING).sqrt();
    (
        r - DEVIATOR_SMOOTHING,
        Matrix2::new(s, t, t, -s) / (2.0 * r),
    )
}

/// `∂²g_dev/∂vec(F)²` (6×6, column-major vec): the derivative of `2F G`,
/// `G = ∂g_dev/∂C`, along `dF` is `2 dF G + 2F dG`, with `dG` from
/// `d(s/r) = ds/r − s (s ds + t dt)/r³` and likewise for `t`.
#[allow(non_snake_case)]
fn deviator_hessian(F: &Matrix3x2<f64>) -> SMatrix<f64, 6, 6> {
    let C = F.tr_mul(F);
    let (s, t) = (0.5 * (C[(0, 0)] - C[(1, 1)]), 0.5 * (C[(0, 1)] + C[(1, 0)]));
    let r = (s * s + t * t + DEVIATOR_SMOOTHING * DEVIATOR_SMOOTHING).sqrt();
    let G = Matrix2::new(s, t, t, -s) / (2.0 * r);
    let mut h = SMatrix::<f64, 6, 6>::zeros();
    for col in 0..6 {
        let mut dF = Matrix3x2::zeros();
        dF[(col % 3, col / 3)] = 1.0;
        let dC = dF.tr_mul(F) + F.tr_mul(&dF);
        let (ds, dt) = (
            0.5 * (dC[(0, 0)] - dC[(1, 1)]),
            0.5 * (dC[(0, 1)] + dC[(1, 0)]),
        );
        let common = (s * ds + t * dt) / (r * r * r);
        let (dsr, dtr) = (ds / r - s * common, dt / r - t * common);
        let dG = Matrix2::new(dsr, dtr, dtr, -dsr) * 0.5;
        let d = dF * G * 2.0 + F * dG * 2.0;
        h.column_mut(col).copy_from_slice(d.as_slice());
    }
    h
}

impl ConstraintSet for IsometryConstraints {
    fn num_groups(&self) -> usize {
        self.stencils.len()
    }

    fn rows(&self) -> usize {
        2
    }

    fn nodes(&self, g: usize) -> &[usize] {
        &self.nodes[self.offsets[g]..self.offsets[g + 1]]
    }

    #[allow(non_snake_case)]
    fn evaluate(&self, g: usize, y: &[Vector3<f64>], values: &mut [f64], jacobian: &mut [f64]) {
        let F = self.deformation_gradient(g, y);
        let C = F.tr_mul(&F);
        values[0] = C.trace() - 2.0;
        let (tr_row, second_row) = jacobian.split_at_mut(jacobian.len() / 2);
        self.stencils.gradient_into(g, &(F * 2.0), tr_row);
        let dg_dC = match self.form {
            IsometryForm::TraceDeterminant => {
                values[1] = C.determinant() - 1.0;
                adjugate(&C)
            }
            IsometryForm::TraceDeviator => {
                let (value, gradient) = deviator(&C);
                values[1] = value;
                gradient
            }
        };
        self.stencils
            .gradient_into(g, &(F * dg_dC * 2.0), second_row);
    }

    #[allow(non_snake_case)]
    fn hessian(
        &self,
        g: usize,
        y: &[Vector3<f64>],
        multipliers: &[f64],
        hessian: DMatrixViewMut<'_, f64>,
    ) {
        let F = self.deformation_gradient(g, y);
        let second = match self.form {
            IsometryForm::TraceDeterminant => det_hessian(&F),
            IsometryForm::TraceDeviator => deviator_hessian(&F),
        };
        let h = second * multipliers[1] + SMatrix::<f64, 6, 6>::identity() * (2.0 * multipliers[0]);
        self.stencils.hessian_into(g, &h, hessian);
    }

    /// The stress stiffness of the membrane stress `S = Σ_r λ_r ∂g_r/∂C`
    /// (the multipliers' force on `F` is `2F S`) with its negative
    /// eigenvalues dropped: `dF ↦ 2 dF S₊`, the term of `Σ λ ∇²g` with `S`
    /// held fixed. The dropped term `2F dS` carries `λ_det` alone, which the
    /// constraint force does not determine at the isometric state
    /// (`∂g_det/∂C = adj(C) = I = ∂g_tr/∂C` there).
    #[allow(non_snake_case)]
    fn geometric_stiffness(
        &self,
        g: usize,
        y: &[Vector3<f64>],
        multipliers: &[f64],
        stiffness: DMatrixViewMut<'_, f64>,
    ) {
        let F = self.deformation_gradient(g, y);
        let C = F.tr_mul(&F);
        let dg_dC = match self.form {
            IsometryForm::TraceDeterminant => adjugate(&C),
            IsometryForm::TraceDeviator => deviator(&C).1,
        };
        let stress = Matrix2::identity() * multipliers[0] + dg_dC * multipliers[1];
        let eigen = stress.symmetric_eigen();
        let stress = eigen.eigenvectors
            * Matrix2::from_diagonal(&eigen.eigenvalues.map(|l| l.max(0.0)))
            * eigen.eigenvectors.transpose();
        // 2 dF S on column-major vec(F): entry (i + 3b, i + 3a) is 2 S_ab.
        let mut h = SMatrix::<f64, 6, 6>::zeros();
        for a in 0..2 {
            for b in 0..2 {
                for i in 0..3 {
                    h[(i + 3 * b, i + 3 * a)] = 2.0 * stress[(a, b)];
                }
            }
        }
        self.stencils.hessian_into(g, &h, stiffness);
    }

    fn violation(&self, g: usize, y: &[Vector3<f64>]) -> f64 {
        let [a, b] = self.principal_stretches(g, y);
        (a - 1.0).abs().max((b - 1.0).abs())
    }
}
