//! A meshless Laplacian of a flat-at-rest sheet sampled by points.
//!
//! The quadratic bending energy of thesis §3.4 needs "the Laplace–Beltrami
//! operator (computed from a meshless discretization \[113\], or from a
//! triangulation of the input surface)". This module is the meshless one:
//! for every sample `i` with neighbours `j ∈ 𝒩ᵢ` and rest coordinates
//! `Xⱼⁱ ∈ ℝ²` ([`RestCoordinates`], `Xᵢⁱ = 0`), weights `wᵢⱼ` with
//!
//! `(L f)ᵢ = Σⱼ wᵢⱼ (fⱼ − fᵢ) ≈ Δf(Xᵢ)`,
//!
//! so `Σ_{j∈𝒩ᵢ∪{i}} wᵢⱼ = 0` (the diagonal is `wᵢᵢ = −Σⱼ wᵢⱼ`). With lumped
//! rest areas `Aᵢ` as quadrature weights, `Σᵢ Aᵢ ‖(L Y)ᵢ‖² ≈ ∫ ‖ΔY‖² dA`.
//! Note the sign: `L ≈ +Δ`, while the cotangent Laplacian of
//! [`crate::laplacian`] is `≈ −A Δ`.
//!
//! ## Construction: weighted least-squares quadratic reproduction
//! Around sample `i`, fit the quadratic `q(X) = c · p(X)`,
//! `p = (1, X₁, X₂, X₁², X₁X₂, X₂²)`, to the values `fⱼ` (the centre
//! included) by weighted least squares, and take its Laplacian
//! `Δq = 2 (c₃ + c₅)`. This is linear in the values, which gives the weights
//! `wᵢⱼ = θⱼ p(Xⱼ)ᵀ M⁻¹ b`, `M = Σ_{j∈𝒩ᵢ∪{i}} θⱼ p(Xⱼ) p(Xⱼ)ᵀ`,
//! `b = Δp(0) = (0, 0, 0, 2, 0, 2)` (generalized moving least squares;
//! equivalently the weights of smallest `Σ wⱼ²/θⱼ` among those exact on all
//! quadratics). Every polynomial of degree ≤ 2 is reproduced exactly, on any
//! sampling, also at a boundary sample whose neighbours lie on one side.
//!
//! *Relation to Petronetto et al. 2013* (thesis ref. \[113\]): they write the
//! operator in the same form `Σⱼ wᵢⱼ (fⱼ − fᵢ)` in a tangent plane, with
//! weights from a smoothed-particle-hydrodynamics kernel approximation of
//! the Laplacian times per-point area elements that they estimate by an
//! optimisation, which makes the operator robust to changes of sampling
//! density and suited to eigen-analysis. Here the rest coordinates of the
//! flat sheet are already known (the MLS constraints use the same ones), and
//! the bending energy needs consistency more than symmetry: exact
//! reproduction of quadratics makes `L Y` vanish exactly at every affine
//! flat state and converge to `ΔY` on jittered samplings without any area
//! estimate, and costs one 6 × 6 solve per sample. The price is a
//! non-symmetric `L` with weights of both signs, which the energy does not
//! mind (its Hessian `Lᵀ A L` is positive semi-definite whatever `L` is).
//!
//! ## Weight kernel and conditioning
//! `θⱼ = φ(‖Xⱼⁱ‖ / hᵢ)` with Wendland's C² kernel `φ(q) = (1 − q)⁴ (4q + 1)`
//! ([`WendlandWeights::profile`], the same as the MLS fits) and the support
//! `hᵢ = s · ρᵢ`, `ρᵢ = maxⱼ ‖Xⱼⁱ‖`, `s > 1` (default 1.5, so the farthest
//! neighbour keeps the weight `φ(2/3) ≈ 0.045`); the centre weighs
//! `φ(0) = 1`. The fit runs in the scaled coordinates `Xⱼⁱ / ρᵢ`, which
//! makes every entry of `M` O(1) whatever the sample spacing, and the
//! normal equations are equilibrated by their diagonal before the Cholesky
//! solve; the 2-norm condition number of the equilibrated matrix is checked
//! against [`MeshlessOptions::max_condition`].
//!
//! ## One-sided neighbourhoods
//! A sample is *one-sided* when its neighbours' directions leave an angular
//! gap of at least π, i.e. the sample is not inside the convex hull of its
//! neighbours (a boundary sample). Its row is still exact on quadratics, but
//! the fit there is an extrapolation; [`MeshlessLaplacian::is_one_sided`]
//! lets the caller decide what to do with such rows.

use nalgebra::{SMatrix, SVector, SymmetricEigen, Vector2};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::laplacian::LaplacianRows;
use crate::mls::WendlandWeights;
use crate::tangent_plane::RestCoordinates;

/// Number of monomials of degree ≤ 2 in two variables.
const BASIS: usize = 6;

/// Neighbours needed at least: with the centre, one sample per monomial.
pub const MIN_NEIGHBOURS: usize = BASIS - 1;

/// Angular slack of the one-sided test: a gap of at least π − this (radians)
/// counts as one-sided, so samples on a straight boundary are recognised
/// despite round-off in their rest coordinates.
const GAP_SLACK: f64 = 1e-9;

type Moment = SMatrix<f64, BASIS, BASIS>;
type Basis = SVector<f64, BASIS>;

/// Parameters of [`MeshlessLaplacian::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshlessOptions {
    /// The kernel support relative to the farthest neighbour, `s > 1`.
    pub support_scale: f64,
    /// Largest accepted condition number of the equilibrated normal
    /// equations. Default `1e8`, as for the MLS fits: well-spread
    /// neighbourhoods stay below 10³ (about 180 for 10 nearest neighbours on
    /// a jittered grid, corners included).
    pub max_condition: f64,
}

impl Default for MeshlessOptions {
    fn default() -> Self {
        Self {
            support_scale: WendlandWeights::DEFAULT_SUPPORT_SCALE,
            max_condition: 1e8,
        }
    }
}

/// The meshless Laplacian `L ≈ Δ` of a flat-at-rest sheet in compressed
/// rows; each row lists its diagonal entry and the sample's neighbours,
/// columns sorted (as [`crate::laplacian::CotanLaplacian`]).
#[derive(Debug, Clone, PartialEq)]
pub struct MeshlessLaplacian {
    rows: LaplacianRows,
    one_sided: Vec<bool>,
    conditions: Vec<f64>,
}

/// One row before compression.
struct Row {
    entries: Vec<(usize, f64)>,
    one_sided: bool,
    condition: f64,
}

impl MeshlessLaplacian {
    /// The Laplacian of the samples with rest coordinates `rest`, built in
    /// parallel (the result does not depend on the number of threads).
    ///
    /// # Errors
    /// Reporting the lowest failing sample:
    /// - [`Error::InvalidParameter`] for `support_scale ≤ 1` or
    ///   `max_condition < 1` (or NaN);
    /// - [`Error::TooFewNeighbours`] for fewer than [`MIN_NEIGHBOURS`]
    ///   neighbours;
    /// - [`Error::DuplicatePoints`] for a zero rest offset;
    /// - [`Error::DegenerateQuadraticFit`] when the normal equations are
    ///   singular, too badly conditioned or not finite (the sample and its
    ///   neighbours on one line, two lines or another conic).
    pub fn new(rest: &RestCoordinates<2>, options: &MeshlessOptions) -> Result<Self> {
        if !(options.support_scale.is_finite() && options.support_scale > 1.0) {
            return Err(Error::InvalidParameter {
                name: "support_scale",
                value: options.support_scale.to_string(),
                reason: "must be finite and > 1",
            });
        }
        if options.max_condition.is_nan() || options.max_condition < 1.0 {
            return Err(Error::InvalidParameter {
                name: "max_condition",
                value: options.max_condition.to_string(),
                reason: "must be ≥ 1",
            });
        }
        let neighbourhoods = rest.neighbourhoods();
        let rows: Vec<Result<Row>> = (0..rest.len())
            .into_par_iter()
            .map(|i| {
                row(
                    i,
                    neighbourhoods.neighbours(i),
                    rest.coordinates(i),
                    options,
                )
            })
            .collect();
        let mut offsets = Vec::with_capacity(rest.len() + 1);
        let mut columns = Vec::with_capacity(neighbourhoods.num_pairs() + rest.len());
        let mut values = Vec::with_capacity(columns.capacity());
        let mut one_sided = Vec::with_capacity(rest.len());
        let mut conditions = Vec::with_capacity(rest.len());
        offsets.push(0);
        for r in rows {
            let r = r?;
            for (c, v) in r.entries {
                columns.push(c);
                values.push(v);
            }
            offsets.push(columns.len());
            one_sided.push(r.one_sided);
            conditions.push(r.condition);
        }
        Ok(Self {
            rows: LaplacianRows {
                offsets,
                columns,
                values,
            },
            one_sided,
            conditions,
        })
    }

    /// Whether sample `i`'s neighbours leave an angular gap of at least π
    /// around it (it is not inside their convex hull: a boundary sample).
    pub fn is_one_sided(&self, i: usize) -> bool {
        self.one_sided[i]
    }

    /// The condition number of sample `i`'s equilibrated normal equations
    /// (1 for a sample without neighbours).
    pub fn condition(&self, i: usize) -> f64 {
        self.conditions[i]
    }
}

impl std::ops::Deref for MeshlessLaplacian {
    type Target = LaplacianRows;

    /// The rows; `apply` gives `(L y)ᵢ ≈ Δy(Xᵢ)` for every sample.
    fn deref(&self) -> &LaplacianRows {
        &self.rows
    }
}

/// The monomials `(1, u, v, u², uv, v²)` at `u`.
fn basis(u: &Vector2<f64>) -> Basis {
    Basis::from([1.0, u.x, u.y, u.x * u.x, u.x * u.y, u.y * u.y])
}

/// The weights of sample `i`.
fn row(
    i: usize,
    neighbours: &[usize],
    coordinates: &[Vector2<f64>],
    options: &MeshlessOptions,
) -> Result<Row> {
    if neighbours.is_empty() {
        return Ok(Row {
            entries: Vec::new(),
            one_sided: false,
            condition: 1.0,
        });
    }
    if neighbours.len() < MIN_NEIGHBOURS {
        return Err(Error::TooFewNeighbours {
            point: i,
            found: neighbours.len(),
            required: MIN_NEIGHBOURS,
        });
    }
    if let Some(a) = coordinates.iter().position(|x| *x == Vector2::zeros()) {
        let j = neighbours[a];
        return Err(Error::DuplicatePoints {
            first: i.min(j),
            second: i.max(j),
        });
    }
    let degenerate = |condition: f64| Error::DegenerateQuadraticFit {
        point: i,
        condition,
    };
    let rho = coordinates.iter().map(|x| x.norm()).fold(0.0, f64::max);
    if !rho.is_finite() {
        return Err(degenerate(f64::INFINITY));
    }
    let support = options.support_scale;
    let kernel = |x: &Vector2<f64>| WendlandWeights::profile(x.norm() / (support * rho));
    // The centre: p(0) = e₀ with weight φ(0) = 1.
    let mut moment = Moment::zeros();
    moment[(0, 0)] = 1.0;
    for x in coordinates {
        let p = basis(&(x / rho));
        moment += p * p.transpose() * kernel(x);
    }
    // Diagonal equilibration: M̃ = D M D with D = diag(1/√Mₖₖ).
    let scale = moment.diagonal().map(|d| 1.0 / d.sqrt());
    let equilibrated = Moment::from_fn(|r, c| moment[(r, c)] * scale[r] * scale[c]);
    let eigenvalues = SymmetricEigen::new(equilibrated).eigenvalues;
    let (lo, hi) = (eigenvalues.min(), eigenvalues.max());
    // NaN eigenvalues fail `lo > 0` too.
    let condition = if lo > 0.0 { hi / lo } else { f64::INFINITY };
    if condition > options.max_condition {
        return Err(degenerate(condition));
    }
    let cholesky = equilibrated
        .cholesky()
        .ok_or_else(|| degenerate(condition))?;
    // b = Δp(0) in unscaled coordinates: ∂²(u²)/∂X₁² = 2/ρ², likewise v².
    let mut rhs = Basis::zeros();
    rhs[3] = 2.0 / (rho * rho);
    rhs[5] = 2.0 / (rho * rho);
    let z = cholesky
        .solve(&rhs.component_mul(&scale))
        .component_mul(&scale);

    let mut entries: Vec<(usize, f64)> = neighbours
        .iter()
        .zip(coordinates)
        .map(|(&j, x)| (j, kernel(x) * basis(&(x / rho)).dot(&z)))
        .collect();
    let diagonal = -entries.iter().map(|&(_, w)| w).sum::<f64>();
    if !(diagonal.is_finite() && entries.iter().all(|&(_, w)| w.is_finite())) {
        return Err(degenerate(condition));
    }
    entries.push((i, diagonal));
    entries.sort_unstable_by_key(|&(c, _)| c);
    Ok(Row {
        entries,
        one_sided: one_sided(coordinates),
        condition,
    })
}

/// Whether the directions of `coordinates` leave an angular gap ≥ π.
fn one_sided(coordinates: &[Vector2<f64>]) -> bool {
    let mut angles: Vec<f64> = coordinates.iter().map(|x| x.y.atan2(x.x)).collect();
    angles.sort_unstable_by(f64::total_cmp);
    let wrap = angles[0] + std::f64::consts::TAU - angles[angles.len() - 1];
    let gap = angles.windows(2).map(|w| w[1] - w[0]).fold(wrap, f64::max);
    gap >= std::f64::consts::PI - GAP_SLACK
}
