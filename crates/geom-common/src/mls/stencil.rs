//! Precomputed MLS stencils: the constant linear maps y ↦ Fᵢ(y).

use nalgebra::{DMatrix, DMatrixViewMut, Dim, Matrix, RawStorage, SMatrix, SVector, Vector3};
use rayon::prelude::*;

use super::MlsOptions;
use super::weights::WeightFn;
use crate::error::{Error, Result};
use crate::neighborhood::Neighborhoods;
use crate::tangent_plane::RestCoordinates;

/// MLS stencils of a thin plate: 2-D rest coordinates, 3×2 deformation
/// gradients (thesis ch. 3).
pub type PlateStencils = MlsStencils<2>;

/// MLS stencils of a solid: 3-D rest coordinates, 3×3 deformation gradients
/// (thesis §4.2.3).
pub type SolidStencils = MlsStencils<3>;

/// Per point `i`, the coefficients `cⱼ = wⱼ (X W Xᵀ)⁻¹ Xⱼ` of its
/// neighbours, so that `Fᵢ = Σⱼ (yⱼ − yᵢ) cⱼᵀ` (thesis closed form below
/// eq. 3.1; eq. 4.3).
///
/// See the [module docs](crate::mls) for the local DOF layout (centre
/// first, then neighbours in stored order) and the vec(F) convention
/// (column-major).
#[derive(Debug, Clone, PartialEq)]
pub struct MlsStencils<const D: usize> {
    neighbourhoods: Neighborhoods,
    /// Aligned with `neighbourhoods.indices()`.
    coefficients: Vec<SVector<f64, D>>,
    /// `−Σⱼ cⱼ` per point.
    centre_coefficients: Vec<SVector<f64, D>>,
    conditions: Vec<f64>,
}

/// One point's stencil, before concatenation.
struct Stencil<const D: usize> {
    coefficients: Vec<SVector<f64, D>>,
    centre: SVector<f64, D>,
    condition: f64,
}

impl<const D: usize> MlsStencils<D> {
    /// Builds every stencil from rest coordinates and weights, in parallel.
    ///
    /// Fails, reporting the lowest failing point, with
    /// - [`Error::TooFewNeighbours`] if a point has fewer than D neighbours;
    /// - [`Error::DuplicatePoints`] if a rest offset `Xⱼⁱ` is exactly zero;
    /// - [`Error::InvalidWeight`] if a weight is negative or not finite;
    /// - [`Error::SingularMoment`] if `X W Xᵀ` is singular or its condition
    ///   number exceeds [`MlsOptions::max_condition`] (collinear neighbours
    ///   for D = 2, coplanar for D = 3).
    ///
    /// # Panics
    /// If `options.max_condition` is not ≥ 1 (NaN included).
    #[track_caller]
    pub fn try_new<W: WeightFn<D>>(
        rest: &RestCoordinates<D>,
        weights: &W,
        options: &MlsOptions,
    ) -> Result<Self> {
        assert!(
            options.max_condition >= 1.0,
            "max_condition must be ≥ 1, got {}",
            options.max_condition
        );
        let neighbourhoods = rest.neighbourhoods();
        let stencils: Vec<Result<Stencil<D>>> = (0..rest.len())
            .into_par_iter()
            .map(|i| {
                build_stencil(
                    i,
                    neighbourhoods.neighbours(i),
                    rest.coordinates(i),
                    weights,
                    options,
                )
            })
            .collect();
        let mut coefficients = Vec::with_capacity(neighbourhoods.num_pairs());
        let mut centre_coefficients = Vec::with_capacity(rest.len());
        let mut conditions = Vec::with_capacity(rest.len());
        for stencil in stencils {
            let stencil = stencil?;
            coefficients.extend(stencil.coefficients);
            centre_coefficients.push(stencil.centre);
            conditions.push(stencil.condition);
        }
        Ok(Self {
            neighbourhoods: neighbourhoods.clone(),
            coefficients,
            centre_coefficients,
            conditions,
        })
    }

    /// Number of stencils (= points).
    pub fn len(&self) -> usize {
        self.centre_coefficients.len()
    }

    /// Whether there are no stencils.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The neighbourhoods the stencils were built on.
    pub fn neighbourhoods(&self) -> &Neighborhoods {
        &self.neighbourhoods
    }

    /// The neighbours of point `i`, in stored order.
    pub fn neighbours(&self, i: usize) -> &[usize] {
        self.neighbourhoods.neighbours(i)
    }

    /// `cⱼ` for the neighbours of `i`, in stored order: `∂Fᵢ/∂yⱼ = e ⊗ cⱼ`.
    pub fn coefficients(&self, i: usize) -> &[SVector<f64, D>] {
        let offsets = self.neighbourhoods.offsets();
        &self.coefficients[offsets[i]..offsets[i + 1]]
    }

    /// `cᵢ = −Σⱼ cⱼ`: `∂Fᵢ/∂yᵢ = e ⊗ cᵢ`.
    pub fn centre_coefficient(&self, i: usize) -> SVector<f64, D> {
        self.centre_coefficients[i]
    }

    /// The condition number `λ_max / λ_min` of the moment matrix `X W Xᵀ`
    /// of point `i`.
    pub fn condition(&self, i: usize) -> f64 {
        self.conditions[i]
    }

    /// The stencil's nodes in local DOF order: `i`, then its neighbours.
    pub fn stencil_nodes(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        std::iter::once(i).chain(self.neighbours(i).iter().copied())
    }

    /// Length `3 (n + 1)` of the local DOF vector of stencil `i`.
    pub fn num_local_dofs(&self, i: usize) -> usize {
        3 * (self.neighbours(i).len() + 1)
    }

    /// `Fᵢ = Σⱼ (yⱼ − yᵢ) cⱼᵀ` from all current positions.
    #[allow(non_snake_case)]
    pub fn deformation_gradient(&self, i: usize, positions: &[Vector3<f64>]) -> SMatrix<f64, 3, D> {
        let yi = positions[i];
        let mut F = SMatrix::<f64, 3, D>::zeros();
        for (&j, c) in self.neighbours(i).iter().zip(self.coefficients(i)) {
            F += (positions[j] - yi) * c.transpose();
        }
        F
    }

    /// `Fᵢ` from the local DOF vector of stencil `i` (centre first, then
    /// neighbours, three coordinates each).
    ///
    /// # Panics
    /// If `local.len() != 3 (n + 1)`.
    #[track_caller]
    #[allow(non_snake_case)]
    pub fn deformation_gradient_from_local(&self, i: usize, local: &[f64]) -> SMatrix<f64, 3, D> {
        assert_eq!(
            local.len(),
            self.num_local_dofs(i),
            "local DOF vector length"
        );
        let node = |a: usize| Vector3::new(local[3 * a], local[3 * a + 1], local[3 * a + 2]);
        let yi = node(0);
        let mut F = SMatrix::<f64, 3, D>::zeros();
        for (a, c) in self.coefficients(i).iter().enumerate() {
            F += (node(a + 1) - yi) * c.transpose();
        }
        F
    }

    /// All deformation gradients, computed in parallel.
    pub fn deformation_gradients(&self, positions: &[Vector3<f64>]) -> Vec<SMatrix<f64, 3, D>> {
        (0..self.len())
            .into_par_iter()
            .map(|i| self.deformation_gradient(i, positions))
            .collect()
    }

    /// The constant Jacobian `∂ vec(Fᵢ) / ∂y_local`, a `3D × 3(n + 1)`
    /// matrix: entry `(k + 3l, 3a + m)` is `δ_{km} c_{a,l}`, with node
    /// `a = 0` the centre.
    pub fn jacobian(&self, i: usize) -> DMatrix<f64> {
        let cs = self.local_coefficients(i);
        let mut jac = DMatrix::zeros(3 * D, 3 * cs.len());
        for (a, c) in cs.iter().enumerate() {
            for l in 0..D {
                for k in 0..3 {
                    jac[(k + 3 * l, 3 * a + k)] = c[l];
                }
            }
        }
        jac
    }

    /// Chain rule for the gradient: writes `∂ψ/∂y_a = P c_a` for every node
    /// `a` of stencil `i` into `grad` (local DOF layout), given
    /// `P = ∂ψ/∂Fᵢ` (3×D).
    ///
    /// # Panics
    /// If `grad.len() != 3 (n + 1)`.
    #[track_caller]
    #[allow(non_snake_case)]
    pub fn gradient_into(&self, i: usize, P: &SMatrix<f64, 3, D>, grad: &mut [f64]) {
        assert_eq!(grad.len(), self.num_local_dofs(i), "local gradient length");
        let centre = std::iter::once(&self.centre_coefficients[i]);
        for (g, c) in grad
            .chunks_exact_mut(3)
            .zip(centre.chain(self.coefficients(i)))
        {
            g.copy_from_slice((P * c).as_slice());
        }
    }

    /// Chain rule for the gradient, accumulated into a per-point global
    /// gradient: `global[a] += P c_a` for every node `a` of stencil `i`.
    #[allow(non_snake_case)]
    pub fn add_gradient_to(&self, i: usize, P: &SMatrix<f64, 3, D>, global: &mut [Vector3<f64>]) {
        global[i] += P * self.centre_coefficients[i];
        for (&j, c) in self.neighbours(i).iter().zip(self.coefficients(i)) {
            global[j] += P * c;
        }
    }

    /// Chain rule for the Hessian: writes the `3(n + 1)` square block
    /// `Jᵀ H J` of stencil `i` into `hess` (local DOF layout), given
    /// `H = ∂²ψ/∂vec(F)²`, a `3D × 3D` matrix over column-major vec(F).
    ///
    /// Block `(a, b)` is `K_{km} = Σ_{l,q} H_{k+3l, m+3q} c_{a,l} c_{b,q}`.
    /// Exact because F is linear in y (no second-derivative term).
    ///
    /// # Panics
    /// If `h` is not `3D × 3D` or `hess` not `3(n + 1)` square.
    #[track_caller]
    pub fn hessian_into<R: Dim, C: Dim, S: RawStorage<f64, R, C>>(
        &self,
        i: usize,
        h: &Matrix<f64, R, C, S>,
        mut hess: DMatrixViewMut<'_, f64>,
    ) {
        assert_eq!(h.shape(), (3 * D, 3 * D), "∂²ψ/∂F² must be 3D × 3D");
        let n = self.num_local_dofs(i);
        assert_eq!(
            hess.shape(),
            (n, n),
            "local Hessian must be 3(n + 1) square"
        );
        let cs = self.local_coefficients(i);
        let mut hc = vec![[0.0; 3]; 3 * D];
        for (b, cb) in cs.iter().enumerate() {
            // hc[r][m] = Σ_q H[r, m + 3q] c_{b,q}
            for (r, row) in hc.iter_mut().enumerate() {
                for (m, value) in row.iter_mut().enumerate() {
                    *value = (0..D).map(|q| h[(r, m + 3 * q)] * cb[q]).sum();
                }
            }
            for (a, ca) in cs.iter().enumerate() {
                for k in 0..3 {
                    for m in 0..3 {
                        hess[(3 * a + k, 3 * b + m)] =
                            (0..D).map(|l| ca[l] * hc[k + 3 * l][m]).sum();
                    }
                }
            }
        }
    }

    /// The coefficients in local node order: centre, then neighbours.
    fn local_coefficients(&self, i: usize) -> Vec<SVector<f64, D>> {
        std::iter::once(self.centre_coefficients[i])
            .chain(self.coefficients(i).iter().copied())
            .collect()
    }
}

/// The stencil of point `i` (thesis closed form below eq. 3.1).
fn build_stencil<const D: usize, W: WeightFn<D>>(
    i: usize,
    neighbours: &[usize],
    rest: &[SVector<f64, D>],
    weights: &W,
    options: &MlsOptions,
) -> Result<Stencil<D>> {
    if neighbours.len() < D {
        return Err(Error::TooFewNeighbours {
            point: i,
            found: neighbours.len(),
            required: D,
        });
    }
    let mut w = Vec::with_capacity(neighbours.len());
    let mut moment = SMatrix::<f64, D, D>::zeros();
    for (&j, x) in neighbours.iter().zip(rest) {
        if x.iter().all(|&c| c == 0.0) {
            return Err(Error::DuplicatePoints {
                first: i.min(j),
                second: i.max(j),
            });
        }
        let weight = weights.weight(i, j, x);
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(Error::InvalidWeight {
                point: i,
                neighbour: j,
                weight,
            });
        }
        moment += x * x.transpose() * weight;
        w.push(weight);
    }
    let condition = condition_number(&moment);
    if condition.is_nan() || condition > options.max_condition {
        return Err(Error::SingularMoment {
            point: i,
            condition,
        });
    }
    let cholesky = moment.cholesky().ok_or(Error::SingularMoment {
        point: i,
        condition: f64::INFINITY,
    })?;
    let coefficients: Vec<SVector<f64, D>> = rest
        .iter()
        .zip(&w)
        .map(|(x, &weight)| cholesky.solve(x) * weight)
        .collect();
    let centre = -coefficients.iter().sum::<SVector<f64, D>>();
    Ok(Stencil {
        coefficients,
        centre,
        condition,
    })
}

/// `λ_max / λ_min` of a symmetric positive semi-definite matrix; ∞ when
/// `λ_min ≤ 0`.
fn condition_number<const D: usize>(moment: &SMatrix<f64, D, D>) -> f64 {
    // The dynamic eigen solver avoids the DimSub bounds a generic const D
    // would need; this runs once per point at rest.
    let eigenvalues = DMatrix::from_column_slice(D, D, moment.as_slice()).symmetric_eigenvalues();
    let (min, max) = (eigenvalues.min(), eigenvalues.max());
    if min > 0.0 { max / min } else { f64::INFINITY }
}
