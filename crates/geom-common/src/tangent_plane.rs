//! Per-neighbourhood rest coordinates: tangent-plane fit or a given flat pattern.
//!
//! The MLS deformation gradient of neighbourhood 𝒩ᵢ compares current offsets
//! `yⱼ − yᵢ` with rest coordinates `Xⱼⁱ` (thesis §3.2, eq. 3.1; §4.2.3,
//! eq. 4.2). A point usually belongs to several neighbourhoods and may have
//! different rest coordinates in each, so they are stored per pair
//! `(i, j)`, aligned with the CSR layout of [`Neighborhoods`].
//!
//! - Thin plates (rest dimension 2): [`plane_fit`] projects the rest offsets
//!   onto a fitted tangent plane, or [`RestCoordinates::from_pattern`] takes
//!   differences of a flat sewing pattern's coordinates.
//! - Solids (rest dimension 3): [`RestCoordinates::from_offsets`] uses the
//!   rest offsets `xⱼ − xᵢ` themselves.
//!
//! The centre point has coordinates 0 in its own neighbourhood, which is why
//! it is not stored.

use nalgebra::{Matrix3, Matrix3x2, SVector, SymmetricEigen, Vector2, Vector3};
use rayon::prelude::*;

use crate::neighborhood::Neighborhoods;

/// Rest coordinates `Xⱼⁱ ∈ ℝᴰ` of every neighbour `j` of every point `i`,
/// relative to `i`, aligned with a [`Neighborhoods`].
#[derive(Debug, Clone, PartialEq)]
pub struct RestCoordinates<const D: usize> {
    neighbourhoods: Neighborhoods,
    coordinates: Vec<SVector<f64, D>>,
}

impl<const D: usize> RestCoordinates<D> {
    /// Coordinates given per pair, in the order of `neighbourhoods.indices()`.
    ///
    /// # Panics
    /// If `coordinates` does not have one entry per (point, neighbour) pair.
    #[track_caller]
    pub fn from_parts(neighbourhoods: &Neighborhoods, coordinates: Vec<SVector<f64, D>>) -> Self {
        assert_eq!(
            coordinates.len(),
            neighbourhoods.num_pairs(),
            "one rest coordinate per (point, neighbour) pair"
        );
        Self {
            neighbourhoods: neighbourhoods.clone(),
            coordinates,
        }
    }

    /// The neighbourhoods these coordinates belong to (a copy).
    pub fn neighbourhoods(&self) -> &Neighborhoods {
        &self.neighbourhoods
    }

    /// Number of neighbourhoods.
    pub fn len(&self) -> usize {
        self.neighbourhoods.len()
    }

    /// Whether there are no neighbourhoods.
    pub fn is_empty(&self) -> bool {
        self.neighbourhoods.is_empty()
    }

    /// `Xⱼⁱ` for the neighbours `j` of `i`, in the order of
    /// [`Neighborhoods::neighbours`].
    pub fn coordinates(&self, i: usize) -> &[SVector<f64, D>] {
        let offsets = self.neighbourhoods.offsets();
        &self.coordinates[offsets[i]..offsets[i + 1]]
    }

    /// All coordinates, aligned with [`Neighborhoods::indices`].
    pub fn all_coordinates(&self) -> &[SVector<f64, D>] {
        &self.coordinates
    }
}

impl RestCoordinates<3> {
    /// Solid rest coordinates: `Xⱼⁱ = xⱼ − xᵢ` (thesis eq. 4.2, whose sign
    /// convention `xᵢ − xⱼ`, `yᵢ − yⱼ` gives the same F).
    #[track_caller]
    pub fn from_offsets(rest_positions: &[Vector3<f64>], neighbourhoods: &Neighborhoods) -> Self {
        assert_eq!(
            rest_positions.len(),
            neighbourhoods.len(),
            "one position per point"
        );
        let coordinates = neighbourhoods
            .iter()
            .flat_map(|(i, nb)| {
                nb.iter()
                    .map(move |&j| rest_positions[j] - rest_positions[i])
            })
            .collect();
        Self::from_parts(neighbourhoods, coordinates)
    }
}

impl RestCoordinates<2> {
    /// Plate rest coordinates from a flat pattern: `Xⱼⁱ = uvⱼ − uvᵢ`, one
    /// `uv` per point (thesis §3.2: "this parameterization might be given, in
    /// the case of cloth sewing patterns").
    #[track_caller]
    pub fn from_pattern(uvs: &[Vector2<f64>], neighbourhoods: &Neighborhoods) -> Self {
        assert_eq!(uvs.len(), neighbourhoods.len(), "one uv per point");
        let coordinates = neighbourhoods
            .iter()
            .flat_map(|(i, nb)| nb.iter().map(move |&j| uvs[j] - uvs[i]))
            .collect();
        Self::from_parts(neighbourhoods, coordinates)
    }
}

/// An orthonormal tangent frame at a point: `x ↦ origin + tangents · X`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TangentFrame {
    /// The point the frame is attached to (its rest position).
    pub origin: Vector3<f64>,
    /// Two orthonormal tangent directions as columns, largest variance first.
    pub tangents: Matrix3x2<f64>,
    /// Unit normal `t₁ × t₂`.
    pub normal: Vector3<f64>,
}

impl TangentFrame {
    /// 2-D coordinates of the orthogonal projection of `x` onto the plane.
    pub fn to_local(&self, x: &Vector3<f64>) -> Vector2<f64> {
        self.tangents.tr_mul(&(x - self.origin))
    }

    /// The point of the plane with 2-D coordinates `local`.
    pub fn to_world(&self, local: &Vector2<f64>) -> Vector3<f64> {
        self.origin + self.tangents * local
    }

    /// A 3×2 matrix `F` of the plate (2-D rest coordinates) as a 3×3 map of
    /// the tangent plane: `F Tᵀ`, zero along the normal.
    pub fn tangent_map(&self, f: &Matrix3x2<f64>) -> Matrix3<f64> {
        f * self.tangents.transpose()
    }
}

/// Rest coordinates and frames from [`plane_fit`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneFit {
    /// `Xⱼⁱ = Tᵢᵀ (xⱼ − xᵢ)`.
    pub coordinates: RestCoordinates<2>,
    /// One frame per point; `frames[i].to_world(X)` maps back to 3-D.
    pub frames: Vec<TangentFrame>,
}

/// Fits a tangent plane through every point and projects its neighbours'
/// rest offsets onto it.
///
/// The plane of 𝒩ᵢ passes through `xᵢ` (so `Xᵢⁱ = 0`, as the MLS fit
/// assumes) and is spanned by the two leading eigenvectors of the unweighted
/// second moment `Σⱼ (xⱼ − xᵢ)(xⱼ − xᵢ)ᵀ`. Unweighted, because the plane is
/// a property of the sampled surface, not of the MLS weights chosen later;
/// for a neighbourhood that is planar already every weighting gives the same
/// plane, and the projection then preserves all distances exactly.
///
/// Signs are fixed deterministically: each of `t₁` and `n` has its
/// largest-magnitude component (lowest axis on ties) positive, and
/// `t₂ = n × t₁`. Frames of neighbouring points are therefore not
/// consistently oriented; an MLS F computed in another frame differs by a
/// rotation or reflection `Q` of the rest plane (`F' = F Q`), which leaves
/// `FᵀF`'s trace and determinant unchanged. Neighbourhoods with fewer than two
/// non-collinear offsets get an arbitrary (but deterministic) second tangent;
/// the MLS stencils reject them as singular.
#[track_caller]
pub fn plane_fit(rest_positions: &[Vector3<f64>], neighbourhoods: &Neighborhoods) -> PlaneFit {
    assert_eq!(
        rest_positions.len(),
        neighbourhoods.len(),
        "one position per point"
    );
    let frames: Vec<TangentFrame> = (0..neighbourhoods.len())
        .into_par_iter()
        .map(|i| {
            let origin = rest_positions[i];
            let moment = neighbourhoods
                .neighbours(i)
                .iter()
                .map(|&j| {
                    let d = rest_positions[j] - origin;
                    d * d.transpose()
                })
                .fold(Matrix3::zeros(), |a, b| a + b);
            let (t1, normal) = principal_axes(moment);
            let t2 = normal.cross(&t1);
            TangentFrame {
                origin,
                tangents: Matrix3x2::from_columns(&[t1, t2]),
                normal,
            }
        })
        .collect();
    let coordinates = neighbourhoods
        .iter()
        .flat_map(|(i, nb)| {
            let frame = &frames[i];
            nb.iter().map(move |&j| frame.to_local(&rest_positions[j]))
        })
        .collect();
    PlaneFit {
        coordinates: RestCoordinates::from_parts(neighbourhoods, coordinates),
        frames,
    }
}

/// The leading eigenvector and the least eigenvector of a symmetric 3×3
/// matrix, with the sign convention of [`plane_fit`].
fn principal_axes(moment: Matrix3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let eigen = SymmetricEigen::new(moment);
    let mut order = [0, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
    let leading = canonical_sign(eigen.eigenvectors.column(order[0]).into_owned());
    let least = canonical_sign(eigen.eigenvectors.column(order[2]).into_owned());
    // Re-orthogonalise: the eigen solver's vectors are orthogonal only to
    // round-off, and t₂ = n × t₁ must be a unit vector.
    let least = (least - leading * leading.dot(&least)).normalize();
    (leading.normalize(), least)
}

fn canonical_sign(v: Vector3<f64>) -> Vector3<f64> {
    let axis = (0..3).fold(
        0,
        |best, a| if v[a].abs() > v[best].abs() { a } else { best },
    );
    if v[axis] < 0.0 { -v } else { v }
}
