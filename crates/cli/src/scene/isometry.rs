//! `kind = "isometry"`: MLS isometric shells (thesis chapter 3).

use std::path::Path;

use anyhow::Result;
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
}

/// `[projection]`: Fast Projections settings.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Projection {
    /// Largest allowed constraint violation as a relative strain, in (0, 1].
    pub tolerance: f64,
    /// Projection iterations per step at most.
    pub max_iterations: usize,
}

impl Default for Projection {
    fn default() -> Self {
        Self {
            tolerance: 1e-3,
            max_iterations: 10,
        }
    }
}

impl IsometryScene {
    /// Makes file paths absolute.
    pub fn resolve_paths(&mut self, base: &Path) {
        self.mesh.resolve_paths(base);
    }

    /// Range-checks every value.
    pub fn check(&self) -> Result<()> {
        self.mesh.check("mesh")?;
        check::positive("material.thickness", self.material.thickness)?;
        check::positive("material.young", self.material.young)?;
        check::positive("material.density", self.material.density)?;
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
