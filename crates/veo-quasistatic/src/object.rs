//! The reference point cloud P₀ of a virtual elastic object: positions,
//! volumes, Lamé parameters, surface / attached / fixed flags and the MLS
//! stencils of its neighbourhoods (thesis §4.2.3, eq. 4.2–4.3).
//!
//! ## Neighbourhoods and weights
//! 𝒩ᵢ holds the `k` nearest neighbours of xᵢ (thesis: k = 6), extended by
//! the next nearest points where those k are coplanar (flat faces of
//! jittered lattices), until they span ℝ³. The weights
//! of `Wᵢ` in eq. 4.3 are Wendland's C² kernel
//! $\varphi(q) = (1-q)^4(4q+1)$, $q = \|x_j - x_i\| / h_i$, with the
//! support $h_i$ = [`ObjectOptions::support_scale`] × the distance of the
//! farthest neighbour ([`geom_common::mls::WendlandWeights`]). Why: the
//! kernel decays smoothly with distance, as Müller et al.'s point-based
//! elasticity prescribes, so close neighbours dominate the strain estimate;
//! and because the support reaches past the farthest neighbour (scale 1.5
//! gives it weight φ(2/3) ≈ 0.045), every neighbour keeps a positive weight
//! and `X W Xᵀ` has the rank of the neighbour offsets. A support equal to
//! the farthest distance would zero that neighbour and, for a neighbour
//! set that spans ℝ³ only with it, make `X W Xᵀ` singular.
//!
//! ## Volumes
//! Unless given, $V_i = \bar d_i^{\,3}$ with $\bar d_i$ the mean distance
//! from xᵢ to its k neighbours: on a cubic lattice of spacing h with k = 6
//! this is exactly the cell volume h³, and on jittered or irregular samples
//! it follows the local spacing, so sparse regions weigh more.

use geom_common::PointCloud;
use geom_common::mls::{MlsOptions, SolidStencils, WendlandWeights};
use geom_common::neighborhood::Neighborhoods;
use geom_common::tangent_plane::RestCoordinates;
use nalgebra::Vector3;

use crate::error::{Result, VeoError};
use crate::material::LameField;

/// How the neighbourhoods and MLS stencils of a reference cloud are built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectOptions {
    /// Neighbours per point, k (thesis: 6).
    pub neighbours: usize,
    /// Wendland support over the farthest neighbour's distance (> 1).
    pub support_scale: f64,
    /// Largest accepted condition number of `X W Xᵀ`
    /// ([`MlsOptions::max_condition`]).
    pub max_condition: f64,
}

impl Default for ObjectOptions {
    /// k = 6, support scale 1.5, condition limit 10⁸.
    fn default() -> Self {
        Self {
            neighbours: 6,
            support_scale: WendlandWeights::DEFAULT_SUPPORT_SCALE,
            max_condition: MlsOptions::default().max_condition,
        }
    }
}

/// The reference cloud P₀ with everything the forward solver needs, built
/// once.
///
/// DOF layout of the whole object: point `i` owns DOFs `3i, 3i+1, 3i+2`.
#[derive(Debug, Clone)]
pub struct ElasticObject {
    rest_positions: Vec<Vector3<f64>>,
    volumes: Vec<f64>,
    lame: LameField,
    surface: Vec<bool>,
    attached: Vec<bool>,
    fixed: Vec<bool>,
    stencils: SolidStencils,
    /// Global DOFs of every stencil (centre, then neighbours), concatenated.
    stencil_dofs: Vec<usize>,
    stencil_offsets: Vec<usize>,
    /// `0, 1, …, 3n − 1`: point `i`'s DOFs are `point_dofs[3i..3i + 3]`.
    point_dofs: Vec<usize>,
}

impl ElasticObject {
    /// Builds neighbourhoods, weights, stencils and volumes of `rest_positions`
    /// with per-point parameters `lame`. All points count as surface points,
    /// none is attached or fixed; see the `with_*` methods.
    ///
    /// # Errors
    /// - [`VeoError::InvalidValue`] for a non-finite position;
    /// - [`VeoError::FieldLength`] if `lame` has the wrong length;
    /// - [`VeoError::InvalidParameter`] for unusable options;
    /// - [`VeoError::Geom`] with [`geom_common::Error::DuplicatePoints`]
    ///   (coincident points), [`geom_common::Error::TooFewNeighbours`] or
    ///   [`geom_common::Error::SingularMoment`] (coplanar neighbourhood).
    pub fn try_new(
        rest_positions: Vec<Vector3<f64>>,
        lame: LameField,
        options: &ObjectOptions,
    ) -> Result<Self> {
        let n = rest_positions.len();
        if let Some(point) = rest_positions
            .iter()
            .position(|p| !p.iter().all(|c| c.is_finite()))
        {
            return Err(VeoError::InvalidValue {
                name: "position",
                point,
                value: rest_positions[point]
                    .iter()
                    .copied()
                    .find(|c| !c.is_finite())
                    .unwrap_or(f64::NAN),
                reason: "rest positions must be finite",
            });
        }
        check_length("lame", lame.len(), n)?;
        if options.neighbours < 3 {
            return Err(VeoError::InvalidParameter {
                name: "neighbours",
                value: options.neighbours as f64,
                reason: "a 3-D deformation gradient needs at least 3 neighbours",
            });
        }
        if !(options.support_scale.is_finite() && options.support_scale > 1.0) {
            return Err(VeoError::InvalidParameter {
                name: "support_scale",
                value: options.support_scale,
                reason: "must be finite and > 1",
            });
        }
        if options.max_condition.is_nan() || options.max_condition < 1.0 {
            return Err(VeoError::InvalidParameter {
                name: "max_condition",
                value: options.max_condition,
                reason: "must be ≥ 1",
            });
        }
        let neighbourhoods = spanning_neighbourhoods(&rest_positions, options.neighbours)?;
        let rest = RestCoordinates::from_offsets(&rest_positions, &neighbourhoods);
        let weights = WendlandWeights::new(&rest, options.support_scale);
        let stencils = SolidStencils::try_new(
            &rest,
            &weights,
            &MlsOptions {
                max_condition: options.max_condition,
            },
        )?;
        let volumes = (0..n)
            .map(|i| {
                let offsets = rest.coordinates(i);
                let mean = offsets.iter().map(|x| x.norm()).sum::<f64>() / offsets.len() as f64;
                mean.powi(3)
            })
            .collect();
        let mut stencil_dofs = Vec::with_capacity(3 * (neighbourhoods.num_pairs() + n));
        let mut stencil_offsets = Vec::with_capacity(n + 1);
        stencil_offsets.push(0);
        for i in 0..n {
            for p in stencils.stencil_nodes(i) {
                stencil_dofs.extend([3 * p, 3 * p + 1, 3 * p + 2]);
            }
            stencil_offsets.push(stencil_dofs.len());
        }
        Ok(Self {
            rest_positions,
            volumes,
            lame,
            surface: vec![true; n],
            attached: vec![false; n],
            fixed: vec![false; n],
            stencils,
            stencil_dofs,
            stencil_offsets,
            point_dofs: (0..3 * n).collect(),
        })
    }

    /// Builds an object from a point cloud (e.g. read with
    /// [`geom_common::io::ply::read_point_cloud_ply`]) with attributes `mu`
    /// and `lambda` (required) and optional `volume`, `surface`, `attached`
    /// and `fixed` (flags: non-zero = set).
    ///
    /// # Errors
    /// [`VeoError::InvalidValue`] naming `mu` if μ or λ is missing, otherwise
    /// as [`try_new`](Self::try_new) and the `with_*` methods.
    pub fn from_point_cloud(cloud: &PointCloud, options: &ObjectOptions) -> Result<Self> {
        let attribute = |name: &'static str| {
            cloud.attribute(name).ok_or(VeoError::InvalidValue {
                name,
                point: 0,
                value: f64::NAN,
                reason: "the point cloud lacks this attribute",
            })
        };
        let lame = LameField::try_new(attribute("mu")?.to_vec(), attribute("lambda")?.to_vec())?;
        let mut object = Self::try_new(cloud.positions().to_vec(), lame, options)?;
        if let Some(v) = cloud.attribute("volume") {
            object = object.with_volumes(v.to_vec())?;
        }
        let flags = |v: &[f64]| v.iter().map(|&x| x != 0.0).collect::<Vec<bool>>();
        if let Some(v) = cloud.attribute("surface") {
            object = object.with_surface(flags(v))?;
        }
        if let Some(v) = cloud.attribute("attached") {
            object = object.with_attached(flags(v))?;
        }
        if let Some(v) = cloud.attribute("fixed") {
            object = object.with_fixed(flags(v))?;
        }
        Ok(object)
    }

    /// Replaces the volumes.
    ///
    /// # Errors
    /// [`VeoError::FieldLength`], or [`VeoError::InvalidValue`] for a volume
    /// that is not finite and positive.
    pub fn with_volumes(mut self, volumes: Vec<f64>) -> Result<Self> {
        check_length("volume", volumes.len(), self.len())?;
        if let Some((point, &value)) = volumes
            .iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && **v > 0.0))
        {
            return Err(VeoError::InvalidValue {
                name: "volume",
                point,
                value,
                reason: "volumes must be finite and > 0",
            });
        }
        self.volumes = volumes;
        Ok(self)
    }

    /// Sets which points are on the surface ∂Ω (the points of the loss,
    /// thesis eq. 4.8).
    ///
    /// # Errors
    /// [`VeoError::FieldLength`].
    pub fn with_surface(mut self, surface: Vec<bool>) -> Result<Self> {
        check_length("surface", surface.len(), self.len())?;
        self.surface = surface;
        Ok(self)
    }

    /// Sets the attached points Q (fishing lines, thesis eq. 4.7).
    ///
    /// # Errors
    /// [`VeoError::FieldLength`].
    pub fn with_attached(mut self, attached: Vec<bool>) -> Result<Self> {
        check_length("attached", attached.len(), self.len())?;
        self.attached = attached;
        Ok(self)
    }

    /// Sets the fixed points (clamped: their DOFs are removed and they stay at
    /// their rest positions).
    ///
    /// # Errors
    /// [`VeoError::FieldLength`].
    pub fn with_fixed(mut self, fixed: Vec<bool>) -> Result<Self> {
        check_length("fixed", fixed.len(), self.len())?;
        self.fixed = fixed;
        Ok(self)
    }

    /// Replaces the Lamé parameters.
    ///
    /// # Errors
    /// [`VeoError::FieldLength`].
    pub fn with_lame(mut self, lame: LameField) -> Result<Self> {
        check_length("lame", lame.len(), self.len())?;
        self.lame = lame;
        Ok(self)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.rest_positions.len()
    }

    /// Whether the cloud is empty.
    pub fn is_empty(&self) -> bool {
        self.rest_positions.is_empty()
    }

    /// Rest positions P₀.
    pub fn rest_positions(&self) -> &[Vector3<f64>] {
        &self.rest_positions
    }

    /// Volumes Vᵢ (eq. 4.5).
    pub fn volumes(&self) -> &[f64] {
        &self.volumes
    }

    /// The object's own Lamé parameters.
    pub fn lame(&self) -> &LameField {
        &self.lame
    }

    /// Surface flags.
    pub fn surface(&self) -> &[bool] {
        &self.surface
    }

    /// Attached flags.
    pub fn attached(&self) -> &[bool] {
        &self.attached
    }

    /// Fixed flags.
    pub fn fixed(&self) -> &[bool] {
        &self.fixed
    }

    /// The MLS stencils (eq. 4.3).
    pub fn stencils(&self) -> &SolidStencils {
        &self.stencils
    }

    /// Neighbours of point `i`.
    pub fn neighbours(&self, i: usize) -> &[usize] {
        self.stencils.neighbours(i)
    }

    /// Global DOFs of stencil `i`: the centre's three, then each neighbour's.
    pub fn stencil_dofs(&self, i: usize) -> &[usize] {
        &self.stencil_dofs[self.stencil_offsets[i]..self.stencil_offsets[i + 1]]
    }

    /// The three DOFs of point `i`.
    pub fn point_dofs(&self, i: usize) -> &[usize] {
        &self.point_dofs[3 * i..3 * i + 3]
    }

    /// DOFs of the fixed points, ascending.
    pub fn fixed_dofs(&self) -> Vec<usize> {
        self.fixed
            .iter()
            .enumerate()
            .filter(|(_, f)| **f)
            .flat_map(|(i, _)| [3 * i, 3 * i + 1, 3 * i + 2])
            .collect()
    }

    /// The cloud with attributes `mu`, `lambda`, `volume`, `surface`,
    /// `attached`, `fixed` and `young` (Young's modulus), ready to be written
    /// as PLY.
    ///
    /// # Errors
    /// [`VeoError::Geom`] only if the positions are not finite, which
    /// construction excludes.
    pub fn to_point_cloud(&self, lame: &LameField) -> Result<PointCloud> {
        let mut cloud = PointCloud::try_new(self.rest_positions.clone())?;
        let flags = |v: &[bool]| v.iter().map(|&b| f64::from(u8::from(b))).collect();
        cloud.set_attribute("mu", lame.mu().to_vec())?;
        cloud.set_attribute("lambda", lame.lambda().to_vec())?;
        cloud.set_attribute("young", lame.young_moduli())?;
        cloud.set_attribute("volume", self.volumes.clone())?;
        cloud.set_attribute("surface", flags(&self.surface))?;
        cloud.set_attribute("attached", flags(&self.attached))?;
        cloud.set_attribute("fixed", flags(&self.fixed))?;
        Ok(cloud)
    }
}

/// The k nearest neighbours of every point, extended, where they are
/// coplanar, by the next nearest points (among the 3k nearest) until they
/// span ℝ³.
///
/// On a jittered lattice whose boundary coordinates stay on the faces, the k
/// = 6 nearest neighbours of a face point can all lie in the face, which
/// makes `X W Xᵀ` exactly singular. A cloud that is coplanar everywhere
/// still fails, with [`geom_common::Error::SingularMoment`].
fn spanning_neighbourhoods(points: &[Vector3<f64>], k: usize) -> Result<Neighborhoods> {
    let base = Neighborhoods::k_nearest(points, k)?;
    let wide_k = (3 * k).min(points.len().saturating_sub(1));
    let wide = Neighborhoods::k_nearest(points, wide_k)?;
    let spans = |i: usize, list: &[usize]| {
        let moment: nalgebra::Matrix3<f64> = list
            .iter()
            .map(|&j| {
                let x = points[j] - points[i];
                x * x.transpose()
            })
            .sum();
        let eigenvalues = moment.symmetric_eigenvalues();
        eigenvalues.min() > 1e-6 * eigenvalues.max()
    };
    let lists = (0..points.len())
        .map(|i| {
            let mut list = base.neighbours(i).to_vec();
            for &j in wide.neighbours(i) {
                if spans(i, &list) {
                    break;
                }
                if !list.contains(&j) {
                    list.push(j);
                }
            }
            list
        })
        .collect();
    Ok(Neighborhoods::from_lists(lists))
}

fn check_length(name: &'static str, len: usize, expected: usize) -> Result<()> {
    if len == expected {
        Ok(())
    } else {
        Err(VeoError::FieldLength {
            name,
            len,
            expected,
        })
    }
}
