//! `kind = "veo"`: virtual elastic objects (thesis chapter 4).

use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::{Geometry, PointSource, check};

/// A virtual-elastic-object scene.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct VeoScene {
    /// `[points]`: the reference point cloud P₀.
    pub points: PointSource,
    /// `[material]`: the homogeneous starting material.
    pub material: VeoMaterial,
    /// Neighbours per point for the MLS deformation gradient.
    #[serde(default = "default_neighbours")]
    pub neighbours: usize,
}

fn default_neighbours() -> usize {
    6
}

/// `[material]` of an elastic object.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct VeoMaterial {
    /// Young's modulus E in pascals.
    pub young: f64,
    /// Poisson's ratio ν, 0 ≤ ν < 0.5.
    pub poisson: f64,
}

impl VeoScene {
    /// Makes file paths absolute.
    pub fn resolve_paths(&mut self, base: &Path) {
        self.points.resolve_paths(base);
    }

    /// Range-checks every value.
    pub fn check(&self) -> Result<()> {
        self.points.check("points")?;
        check::positive("material.young", self.material.young)?;
        check::in_half_open("material.poisson", self.material.poisson, 0.0, 0.5)?;
        // A 3×3 MLS gradient needs three non-coplanar neighbours.
        check::at_least("neighbours", self.neighbours, 3)
    }

    /// Loads the reference cloud.
    pub fn load_geometry(&self) -> Result<Geometry> {
        Ok(Geometry::Points(self.points.load()?))
    }
}
