//! The quadratic bending energy of Bergou et al. 2006 (thesis §3.4), with
//! the cotangent Laplacian of a triangulation or the meshless Laplacian of a
//! point sampling ("computed from a meshless discretization \[113\], or
//! from a triangulation of the input surface").

use geom_common::laplacian::CotanLaplacian;
use geom_common::meshless_laplacian::MeshlessLaplacian;
use nalgebra::Vector3;

use crate::error::{IsometryError, Result};
use crate::sparse::LowerCsc;

/// The plate bending modulus `k = E h³ / (12 (1 − ν²))` of a sheet with
/// Young's modulus `E`, thickness `h` and Poisson ratio `ν` (thesis §3.4:
/// "k is a bending stiffness proportional to the Young's modulus and cubed
/// thickness").
pub fn bending_modulus(young: f64, thickness: f64, poisson: f64) -> f64 {
    young * thickness.powi(3) / (12.0 * (1.0 - poisson * poisson))
}

/// `E_bend = (k/2) ‖L Y‖²_{A⁻¹} = (k/2) Σᵢ ‖(L Y)ᵢ‖² / Aᵢ` (thesis §3.4),
/// with `L` the cotangent Laplacian of the rest mesh and `Aᵢ` the lumped
/// rest areas (the thesis writes the mass matrix; with a uniform areal
/// density the two differ by that density, absorbed in `k`). Valid for
/// isometric deformations of a flat sheet, where it is exact up to
/// boundary terms; its Hessian `Q = k Lᵀ A⁻¹ L` is constant.
#[derive(Debug, Clone)]
pub struct QuadraticBending {
    hessian: LowerCsc,
}

impl QuadraticBending {
    /// The energy of stiffness `k` for Laplacian `laplacian` and areas `areas`.
    ///
    /// # Errors
    /// [`IsometryError::Length`] if the sizes differ,
    /// [`IsometryError::InvalidParameter`] for negative `k` or non-positive
    /// areas of vertices with a Laplacian row.
    pub fn new(stiffness: f64, laplacian: &CotanLaplacian, areas: &[f64]) -> Result<Self> {
        let rows = |i| laplacian.row(i);
        Self::from_rows(
            stiffness,
            laplacian.len(),
            rows,
            areas,
            |_| true,
            |k, a| k / a,
        )
    }

    /// The energy of [`new`](Self::new) for the cotangent Laplacian of
    /// `mesh`, summed over its interior vertices only. A boundary row of `L`
    /// does not vanish at the flat rest state (it is a boundary term of the
    /// discrete Laplacian), so with all rows a flat sheet is pulled in at its
    /// boundary by forces `∝ k / h` that grow under refinement; without them
    /// the energy vanishes at every affine flat state, as in the hinge form of
    /// Bergou et al. (sums over interior edges).
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn interior(stiffness: f64, mesh: &geom_common::TriMesh, areas: &[f64]) -> Result<Self> {
        let mut boundary = vec![false; mesh.num_vertices()];
        for &v in mesh.topology().boundary_loops().iter().flatten() {
            boundary[v] = true;
        }
        let laplacian = CotanLaplacian::new(mesh);
        let rows = |i| laplacian.row(i);
        let keep = |i: usize| !boundary[i];
        Self::from_rows(stiffness, laplacian.len(), rows, areas, keep, |k, a| k / a)
    }

    /// `E_bend = (k/2) Σᵢ Aᵢ ‖(L Y)ᵢ‖²` with the meshless Laplacian
    /// `L ≈ Δ` of the rest coordinates (thesis §3.4 with `L` "computed from
    /// a meshless discretization"), the same energy as [`new`](Self::new)
    /// since the cotangent `L` there is `≈ −A Δ`. Its Hessian
    /// `Q = k Lᵀ A L` is constant and positive semi-definite. Every row,
    /// one-sided ones included, is exact on quadratics, so the energy
    /// vanishes at every affine flat state and approximates `(k/2) ∫ ‖ΔY‖²`
    /// over the whole sheet (O(h²) for a cylinder wrap of a jittered cloud).
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn meshless(stiffness: f64, laplacian: &MeshlessLaplacian, areas: &[f64]) -> Result<Self> {
        let rows = |i| laplacian.row(i);
        Self::from_rows(
            stiffness,
            laplacian.len(),
            rows,
            areas,
            |_| true,
            |k, a| k * a,
        )
    }

    /// The energy of [`meshless`](Self::meshless) summed over the samples
    /// that are not one-sided ([`MeshlessLaplacian::is_one_sided`]: not
    /// inside the convex hull of their neighbours, i.e. on the boundary), as
    /// [`interior`](Self::interior) skips the boundary vertices.
    ///
    /// A one-sided row, unlike a cotangent boundary row, does vanish at flat
    /// states, so skipping it is not needed for consistency. It is a choice:
    /// the one-sided fit is an extrapolation (larger weights, a first-order
    /// curvature estimate that depends on how the edge happens to be
    /// sampled), and without those rows a free edge carries no bending
    /// moment of its own, as in the hinge form of Bergou et al., and the
    /// energy equals the cotangent one on a grid (same rows, same areas).
    /// The price is the energy of a strip about h/2 wide along the boundary:
    /// a bent state's energy converges at O(h) instead of O(h²).
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn meshless_interior(
        stiffness: f64,
        laplacian: &MeshlessLaplacian,
        areas: &[f64],
    ) -> Result<Self> {
        let rows = |i| laplacian.row(i);
        let keep = |i: usize| !laplacian.is_one_sided(i);
        Self::from_rows(stiffness, laplacian.len(), rows, areas, keep, |k, a| k * a)
    }

    /// The energy `(k/2) Σ_{i kept} sᵢ ‖(L Y)ᵢ‖²` with `sᵢ = scale(k, Aᵢ)`.
    fn from_rows<'a>(
        stiffness: f64,
        len: usize,
        row: impl Fn(usize) -> (&'a [usize], &'a [f64]),
        areas: &[f64],
        keep: impl Fn(usize) -> bool,
        scale: impl Fn(f64, f64) -> f64,
    ) -> Result<Self> {
        if !(stiffness.is_finite() && stiffness >= 0.0) {
            return Err(IsometryError::InvalidParameter {
                name: "bending stiffness",
                value: stiffness,
                reason: "must be finite and non-negative",
            });
        }
        if areas.len() != len {
            return Err(IsometryError::Length {
                name: "areas",
                len: areas.len(),
                expected: len,
            });
        }
        let mut triplets = Vec::new();
        for (i, &area) in areas.iter().enumerate() {
            let (cols, vals) = row(i);
            if cols.is_empty() || !keep(i) {
                continue;
            }
            crate::error::positive("area", area)?;
            let scale = scale(stiffness, area);
            for (&a, &la) in cols.iter().zip(vals) {
                for (&b, &lb) in cols.iter().zip(vals) {
                    if a >= b {
                        triplets.push((a, b, scale * la * lb));
                    }
                }
            }
        }
        Ok(Self {
            hessian: LowerCsc::from_triplets(len, triplets),
        })
    }

    /// The energy at positions `y`.
    pub fn energy(&self, y: &[Vector3<f64>]) -> f64 {
        0.5 * self
            .hessian
            .mul(y)
            .iter()
            .zip(y)
            .map(|(a, b)| a.dot(b))
            .sum::<f64>()
    }

    /// The gradient `Q y`.
    pub fn gradient(&self, y: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        self.hessian.mul(y)
    }

    /// The constant Hessian `Q` (per coordinate) as `(row, col, value)`
    /// entries of its lower triangle.
    pub fn hessian_entries(&self) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
        let h = &self.hessian;
        (0..h.n).flat_map(move |c| {
            (h.col_ptr[c]..h.col_ptr[c + 1]).map(move |k| (h.row_idx[k], c, h.values[k]))
        })
    }
}
