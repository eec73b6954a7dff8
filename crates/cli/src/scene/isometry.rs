//! `kind = "isometry"`: MLS isometric shells (thesis chapter 3).

use std::path::Path;

use anyhow::Result;
use geom_common::sdf::ObstacleSpec;
use serde::{Deserialize, Serialize};

use super::time::TimeStepping;
use super::{Geometry, MeshSource, check};

/// An isometric-shell scene; the samples are the vertices of `mesh`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct IsometryScene {
    /// `[mesh]`: the flat-at-rest sheet whose vertices are the samples.
    pub mesh: MeshSource,
    /// `[material]`.
    pub material: SheetMaterial,
    /// `[time]`.
    pub time: TimeStepping,
    /// `[projection]`.
    #[serde(default)]
    pub projection: Projection,
    /// `[sheet]`: sampling, constraints, pins, gravity.
    #[serde(default)]
    pub sheet: Sheet,
}

/// `[sheet]`: how the sheet is sampled and constrained.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Sheet {
    /// Neighbourhoods: `{ type = "ring", k = 2 }` (mesh k-ring),
    /// `{ type = "knn", k = 8 }` or `{ type = "radius", radius = 0.05 }`.
    #[serde(default)]
    pub neighbourhood: Neighbourhood,
    /// Rest coordinates: "plane_fit" (default) or "pattern" (the mesh's
    /// texture coordinates, a garment's sewing pattern).
    #[serde(default)]
    pub rest: RestCoordinatesFrom,
    /// "mls" (thesis eq. 3.2, default), "edges" (every mesh edge) or
    /// "warp_weft" (grid edges without diagonals; needs a grid mesh).
    #[serde(default)]
    pub constraints: ConstraintKind,
    /// Samples held fixed.
    #[serde(default)]
    pub pins: Vec<usize>,
    /// Gravitational acceleration in m/s².
    #[serde(default = "default_gravity")]
    pub gravity: [f64; 3],
    /// `[[sheet.obstacles]]`: analytic obstacles the samples stay out of,
    /// e.g. `{ shape = "sphere", centre = [0.5, 0.5, -0.3], radius = 0.25 }`.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
}

impl Default for Sheet {
    fn default() -> Self {
        Self {
            neighbourhood: Neighbourhood::default(),
            rest: RestCoordinatesFrom::default(),
            constraints: ConstraintKind::default(),
            pins: Vec::new(),
            gravity: default_gravity(),
            obstacles: Vec::new(),
        }
    }
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

/// `sheet.neighbourhood`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Neighbourhood {
    /// Mesh vertices within `k` edge hops.
    Ring {
        /// Hops.
        k: usize,
    },
    /// The `k` nearest samples.
    Knn {
        /// Neighbours.
        k: usize,
    },
    /// Samples within a rest distance.
    Radius {
        /// Distance in metres.
        radius: f64,
    },
}

impl Default for Neighbourhood {
    fn default() -> Self {
        Neighbourhood::Ring { k: 2 }
    }
}

/// `sheet.rest`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RestCoordinatesFrom {
    /// Tangent-plane fit of the rest positions.
    #[default]
    PlaneFit,
    /// The mesh's texture coordinates.
    Pattern,
}

/// `sheet.constraints`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ConstraintKind {
    /// Two MLS isometry constraints per sample.
    #[default]
    Mls,
    /// One length constraint per mesh edge.
    Edges,
    /// Warp and weft edges of a grid (Goldenthal et al. 2007).
    WarpWeft,
}

/// `[material]` of an inextensible sheet: the bending stiffness follows from
/// E h³.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SheetMaterial {
    /// Thickness h in metres.
    pub thickness: f64,
    /// Young's modulus E in pascals.
    pub young: f64,
    /// Density ρ in kg/m³.
    pub density: f64,
    /// Poisson's ratio ν of the bending modulus E h³ / (12 (1 − ν²)).
    #[serde(default = "default_poisson")]
    pub poisson: f64,
}

fn default_poisson() -> f64 {
    0.3
}

/// `[projection]`: Fast Projections settings.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Projection {
    /// Largest allowed constraint violation as a relative strain, in (0, 1].
    pub tolerance: f64,
    /// Fast Projections iterations per step before the fallback.
    pub max_iterations: usize,
    /// Block-diagonal geometric-stiffness regularisation.
    #[serde(default)]
    pub geometric_stiffness: bool,
    /// Augmented-Lagrangian fallback when Fast Projections stalls.
    #[serde(default = "default_true")]
    pub fallback: bool,
}

fn default_true() -> bool {
    true
}

impl Default for Projection {
    fn default() -> Self {
        Self {
            tolerance: 1e-3,
            max_iterations: 10,
            geometric_stiffness: false,
            fallback: true,
        }
    }
}

impl IsometryScene {
    /// Makes file paths absolute.
    pub fn resolve_paths(&mut self, base: &Path) {
        self.mesh.resolve_paths(base);
        for o in &mut self.sheet.obstacles {
            o.resolve_paths(base);
        }
    }

    /// Range-checks every value.
    pub fn check(&self) -> Result<()> {
        self.mesh.check("mesh")?;
        check::positive("material.thickness", self.material.thickness)?;
        check::positive("material.young", self.material.young)?;
        check::positive("material.density", self.material.density)?;
        check::in_half_open("material.poisson", self.material.poisson, 0.0, 0.5)?;
        match self.sheet.neighbourhood {
            Neighbourhood::Ring { k } => check::at_least("sheet.neighbourhood.k", k, 1)?,
            Neighbourhood::Knn { k } => check::at_least("sheet.neighbourhood.k", k, 2)?,
            Neighbourhood::Radius { radius } => {
                check::positive("sheet.neighbourhood.radius", radius)?
            }
        }
        if self.sheet.constraints == ConstraintKind::WarpWeft
            && !matches!(self.mesh, MeshSource::Grid { .. })
        {
            anyhow::bail!("key `sheet.constraints` = \"warp_weft\" needs a `grid` mesh");
        }
        self.time.check()?;
        check::in_open_closed("projection.tolerance", self.projection.tolerance, 0.0, 1.0)?;
        check::at_least(
            "projection.max_iterations",
            self.projection.max_iterations,
            1,
        )
    }

    /// Loads the sheet.
    pub fn load_geometry(&self) -> Result<Geometry> {
        Ok(Geometry::Mesh(Box::new(self.mesh.load()?)))
    }
}
