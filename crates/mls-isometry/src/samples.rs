//! Samples of a flat-at-rest sheet: rest positions, neighbourhoods, rest
//! coordinates and lumped masses (thesis §3.2).

use geom_common::TriMesh;
use geom_common::laplacian::barycentric_areas;
use geom_common::neighborhood::Neighborhoods;
use geom_common::tangent_plane::{RestCoordinates, plane_fit};
use nalgebra::{Matrix2, Vector2, Vector3};

use crate::constraints::IsometryConstraints;
use crate::error::{IsometryError, Result};

/// How the neighbourhoods 𝒩ᵢ are chosen (thesis §3.2: "a threshold
/// distance … graph distance on a user-provided input triangle mesh").
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NeighbourhoodRule {
    /// The `k` nearest other samples.
    KNearest(usize),
    /// All samples within this rest distance.
    Radius(f64),
    /// The mesh vertices within `k` edge hops (needs a mesh).
    MeshRing(usize),
    /// The mesh vertices within `interior` edge hops, and within `boundary`
    /// hops for a vertex on the mesh's boundary, whose ring the boundary cuts
    /// (needs a mesh).
    MeshRingBoundary {
        /// Hops for interior vertices.
        interior: usize,
        /// Hops for boundary vertices.
        boundary: usize,
    },
}

/// The samples of a sheet, ready for the constraints and the dynamics.
#[derive(Debug, Clone)]
pub struct Samples {
    rest: Vec<Vector3<f64>>,
    areas: Vec<f64>,
    masses: Vec<f64>,
    coordinates: RestCoordinates<2>,
    mesh: Option<TriMesh>,
}

impl Samples {
    /// The vertices of a flat-at-rest mesh as samples: rest coordinates by a
    /// tangent-plane fit of each neighbourhood, masses `ρ_A · Aᵢ` from the
    /// barycentric areas and the areal density `ρ_A` (kg/m²).
    ///
    /// # Errors
    /// [`IsometryError::InvalidParameter`] for a non-positive density or
    /// radius, and neighbourhood errors (coincident vertices).
    pub fn from_mesh(mesh: &TriMesh, rule: NeighbourhoodRule, areal_density: f64) -> Result<Self> {
        crate::error::positive("areal_density", areal_density)?;
        let neighbourhoods = neighbourhoods(mesh.positions(), Some(mesh), rule)?;
        let coordinates = plane_fit(mesh.positions(), &neighbourhoods).coordinates;
        let areas = barycentric_areas(mesh);
        Ok(Self::assemble(
            mesh.positions().to_vec(),
            areas,
            areal_density,
            coordinates,
            Some(mesh.clone()),
        ))
    }

    /// A garment: the mesh's vertices as samples, rest coordinates from its
    /// flat sewing pattern (texture coordinates, in metres), `Xⱼⁱ = uvⱼ −
    /// uvᵢ` (thesis §3.2). A vertex on a seam has several pattern
    /// coordinates; neighbourhoods that contain one fall back to the plane fit
    /// of the (sewn) rest positions. Masses from the barycentric areas.
    ///
    /// # Errors
    /// [`IsometryError::MissingPattern`] if the mesh has no texture
    /// coordinates, [`IsometryError::UnpatternedVertex`] if a vertex has
    /// none, and the errors of [`Samples::from_mesh`].
    pub fn from_garment(
        mesh: &TriMesh,
        rule: NeighbourhoodRule,
        areal_density: f64,
    ) -> Result<Self> {
        crate::error::positive("areal_density", areal_density)?;
        let tex = mesh.tex_coords().ok_or(IsometryError::MissingPattern)?;
        let n = mesh.num_vertices();
        let mut uv: Vec<Option<Vector2<f64>>> = vec![None; n];
        let mut seam = vec![false; n];
        for (face, tface) in mesh.faces().iter().zip(&tex.faces) {
            for (&v, &t) in face.iter().zip(tface) {
                match uv[v] {
                    None => uv[v] = Some(tex.uvs[t]),
                    Some(existing) if existing != tex.uvs[t] => seam[v] = true,
                    Some(_) => {}
                }
            }
        }
        let uv: Vec<Vector2<f64>> = uv
            .into_iter()
            .enumerate()
            .map(|(vertex, u)| u.ok_or(IsometryError::UnpatternedVertex { vertex }))
            .collect::<Result<_>>()?;
        let neighbourhoods = neighbourhoods(mesh.positions(), Some(mesh), rule)?;
        let fitted = plane_fit(mesh.positions(), &neighbourhoods).coordinates;
        let coordinates = neighbourhoods
            .iter()
            .flat_map(|(i, nb)| {
                let on_seam = seam[i] || nb.iter().any(|&j| seam[j]);
                let fitted = fitted.coordinates(i);
                let uv = &uv;
                nb.iter().enumerate().map(
                    move |(a, &j)| {
                        if on_seam { fitted[a] } else { uv[j] - uv[i] }
                    },
                )
            })
            .collect();
        let coordinates = RestCoordinates::from_parts(&neighbourhoods, coordinates);
        Ok(Self::assemble(
            mesh.positions().to_vec(),
            barycentric_areas(mesh),
            areal_density,
            coordinates,
            Some(mesh.clone()),
        ))
    }

    /// A bare point cloud sampling a flat-at-rest sheet of total rest area
    /// `area`: every sample gets the area `area / N`; rest coordinates by
    /// plane fit.
    ///
    /// # Errors
    /// [`IsometryError::InvalidParameter`] for [`NeighbourhoodRule::MeshRing`]
    /// and [`NeighbourhoodRule::MeshRingBoundary`] (no mesh) or non-positive
    /// parameters, and neighbourhood errors.
    pub fn from_point_cloud(
        points: &[Vector3<f64>],
        rule: NeighbourhoodRule,
        area: f64,
        areal_density: f64,
    ) -> Result<Self> {
        crate::error::positive("area", area)?;
        crate::error::positive("areal_density", areal_density)?;
        let neighbourhoods = neighbourhoods(points, None, rule)?;
        let coordinates = plane_fit(points, &neighbourhoods).coordinates;
        let areas = vec![area / points.len() as f64; points.len()];
        Ok(Self::assemble(
            points.to_vec(),
            areas,
            areal_density,
            coordinates,
            None,
        ))
    }

    fn assemble(
        rest: Vec<Vector3<f64>>,
        areas: Vec<f64>,
        areal_density: f64,
        coordinates: RestCoordinates<2>,
        mesh: Option<TriMesh>,
    ) -> Self {
        let masses = areas.iter().map(|a| a * areal_density).collect();
        Self {
            rest,
            areas,
            masses,
            coordinates,
            mesh,
        }
    }

    /// Number of samples N.
    pub fn len(&self) -> usize {
        self.rest.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.rest.is_empty()
    }

    /// Rest positions.
    pub fn rest_positions(&self) -> &[Vector3<f64>] {
        &self.rest
    }

    /// Lumped rest areas Aᵢ.
    pub fn areas(&self) -> &[f64] {
        &self.areas
    }

    /// Lumped masses mᵢ.
    pub fn masses(&self) -> &[f64] {
        &self.masses
    }

    /// Per-neighbourhood rest coordinates Xⱼⁱ.
    pub fn rest_coordinates(&self) -> &RestCoordinates<2> {
        &self.coordinates
    }

    /// The neighbourhoods 𝒩ᵢ.
    pub fn neighbourhoods(&self) -> &Neighborhoods {
        self.coordinates.neighbourhoods()
    }

    /// The mesh the samples came from, if any.
    pub fn mesh(&self) -> Option<&TriMesh> {
        self.mesh.as_ref()
    }
}

/// Rest coordinates in which `positions` is exactly isometric: each
/// neighbourhood's `Xⱼⁱ` mapped by `Cᵢ^{1/2}`, `Cᵢ = FᵢᵀFᵢ` with `Fᵢ` the MLS
/// gradient of `positions` in `rest`, turns that gradient into
/// `Fᵢ Cᵢ^{-1/2}`, whose `FᵀF = I` (eq. 3.2 holds exactly). A plane fit of
/// a curved rest state (a tube, a sewn garment) leaves an `O(κ²h²)` strain
/// there, which this removes; on a flat sheet it changes nothing.
///
/// # Errors
/// The errors of [`IsometryConstraints::new`], [`IsometryError::Length`]
/// for `positions` of the wrong length, and
/// [`IsometryError::SingularMoment`] for a sample whose `Fᵢ` has rank < 2.
pub fn calibrated(
    rest: &RestCoordinates<2>,
    masses: &[f64],
    positions: &[Vector3<f64>],
) -> Result<RestCoordinates<2>> {
    if positions.len() != rest.len() {
        return Err(IsometryError::Length {
            name: "positions",
            len: positions.len(),
            expected: rest.len(),
        });
    }
    let mls = IsometryConstraints::new(rest, masses)?;
    let mut coordinates = Vec::with_capacity(rest.all_coordinates().len());
    for i in 0..rest.len() {
        let f = mls.deformation_gradient(i, positions);
        let eigen = (f.transpose() * f).symmetric_eigen();
        let smallest = eigen.eigenvalues.min();
        if smallest.is_nan() || smallest <= 0.0 {
            return Err(IsometryError::SingularMoment {
                sample: i,
                condition: f64::INFINITY,
            });
        }
        let root = eigen.eigenvectors
            * Matrix2::from_diagonal(&eigen.eigenvalues.map(f64::sqrt))
            * eigen.eigenvectors.transpose();
        coordinates.extend(rest.coordinates(i).iter().map(|x| root * x));
    }
    Ok(RestCoordinates::from_parts(
        rest.neighbourhoods(),
        coordinates,
    ))
}

fn neighbourhoods(
    points: &[Vector3<f64>],
    mesh: Option<&TriMesh>,
    rule: NeighbourhoodRule,
) -> Result<Neighborhoods> {
    Ok(match rule {
        NeighbourhoodRule::KNearest(k) => Neighborhoods::k_nearest(points, k)?,
        NeighbourhoodRule::Radius(r) => {
            crate::error::positive("radius", r)?;
            Neighborhoods::within_radius(points, r)?
        }
        NeighbourhoodRule::MeshRing(k) => {
            Neighborhoods::mesh_k_ring(ring_mesh(mesh, k)?.topology(), k)
        }
        NeighbourhoodRule::MeshRingBoundary { interior, boundary } => {
            let topology = ring_mesh(mesh, interior)?.topology();
            let on_boundary = topology.boundary_vertices();
            Neighborhoods::mesh_rings(
                topology,
                |v| {
                    if on_boundary[v] { boundary } else { interior }
                },
            )
        }
    })
}

/// The mesh a ring rule needs; a point cloud has none.
fn ring_mesh(mesh: Option<&TriMesh>, k: usize) -> Result<&TriMesh> {
    mesh.ok_or(IsometryError::InvalidParameter {
        name: "mesh ring",
        value: k as f64,
        reason: "a point cloud has no mesh; use k-nearest or radius neighbourhoods",
    })
}
