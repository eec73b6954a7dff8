//! `kind = "shell"`: the discrete Koiter shell (thesis chapter 2).

use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::time::TimeStepping;
use super::{Geometry, MeshSource, check};

/// A shell scene.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ShellScene {
    /// `[mesh]`: the rest mesh.
    pub mesh: MeshSource,
    /// `[material]`.
    pub material: ShellMaterial,
    /// `[time]`.
    pub time: TimeStepping,
}

/// `[material]` of a shell: homogeneous thickness and St.Venant–Kirchhoff
/// parameters.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ShellMaterial {
    /// Thickness h in metres.
    pub thickness: f64,
    /// Young's modulus E in pascals.
    pub young: f64,
    /// Poisson's ratio ν, 0 ≤ ν < 0.5.
    pub poisson: f64,
    /// Density ρ in kg/m³.
    pub density: f64,
}

impl ShellScene {
    /// Makes file paths absolute.
    pub fn resolve_paths(&mut self, base: &Path) {
        self.mesh.resolve_paths(base);
    }

    /// Range-checks every value.
    pub fn check(&self) -> Result<()> {
        self.mesh.check("mesh")?;
        check::positive("material.thickness", self.material.thickness)?;
        check::positive("material.young", self.material.young)?;
        check::in_half_open("material.poisson", self.material.poisson, 0.0, 0.5)?;
        check::positive("material.density", self.material.density)?;
        self.time.check()
    }

    /// Loads the rest mesh.
    pub fn load_geometry(&self) -> Result<Geometry> {
        Ok(Geometry::Mesh(Box::new(self.mesh.load()?)))
    }
}
