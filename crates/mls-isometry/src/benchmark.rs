//! The performance cases of the isometric sheet, shared by the criterion
//! bench (`cargo bench -p mls-isometry`) and `dreb bench isometry`.
//!
//! - [`locking_square`]: the locking square of thesis Fig. 3.1, a jittered
//!   1 m sheet pinned at two corners falling under gravity.
//! - [`CylinderCrush`]: the crushed cylinder of thesis Fig. 3.3, a tube
//!   whose bottom ring is fixed and whose top ring is pushed down at a
//!   constant speed.
//!
//! Both use E = 1 MPa, h = 1 mm, ν = 0.3, ρh = 0.2 kg/m², Δt = 10⁻³ s and
//! MLS constraints on mesh k-rings, with the constraint pair and velocity
//! treatment of a [`Formulation`].

use geom_common::TriMesh;
use geom_common::generators::{DiagonalPattern, cylinder, grid, jitter_interior};
use nalgebra::Vector3;

use crate::error::Result;
use crate::{
    IsometryConstraints, IsometryForm, NeighbourhoodRule, ProjectionOptions, QuadraticBending,
    Samples, Simulation, StepOptions, StepStats, bending_modulus,
};

/// The constraint pair and whether the velocity is projected.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Formulation {
    /// The isometry pair.
    pub form: IsometryForm,
    /// [`ProjectionOptions::velocity_projection`].
    pub velocity_projection: bool,
}

impl Formulation {
    /// The thesis: eq. 3.2 and `v = (x − xₙ)/Δt`.
    pub const THESIS: Self = Self {
        form: IsometryForm::TraceDeterminant,
        velocity_projection: false,
    };
    /// The deviator pair with the velocity projection (docs/isometry.md,
    /// "Velocity projection").
    pub const DEVIATOR_PROJECTED: Self = Self {
        form: IsometryForm::TraceDeviator,
        velocity_projection: true,
    };
}

/// Areal density ρh of the cases (kg/m²).
const AREAL_DENSITY: f64 = 0.2;

/// A simulation of an MLS-constrained sheet made from `mesh` (samples at its
/// vertices, neighbourhoods the `ring`-rings, rest coordinates by plane fit)
/// with the interior quadratic bending energy and gravity `gravity`.
fn sheet(
    mesh: &TriMesh,
    ring: usize,
    pins: &[usize],
    tolerance: f64,
    gravity: Vector3<f64>,
    formulation: Formulation,
) -> Result<Simulation> {
    let samples = Samples::from_mesh(mesh, NeighbourhoodRule::MeshRing(ring), AREAL_DENSITY)?;
    let constraints = IsometryConstraints::new(samples.rest_coordinates(), samples.masses())?
        .with_form(formulation.form);
    let bending =
        QuadraticBending::interior(bending_modulus(1e6, 1e-3, 0.3), mesh, samples.areas())?;
    Simulation::new(
        samples.rest_positions().to_vec(),
        samples.masses().to_vec(),
        Box::new(constraints),
        Some(bending),
        pins,
        StepOptions {
            projection: ProjectionOptions {
                tolerance,
                velocity_projection: formulation.velocity_projection,
                ..Default::default()
            },
            gravity,
            ..Default::default()
        },
    )
}

/// The locking square with `cells` × `cells` cells ((cells + 1)² samples;
/// 40 → 1681, 122 → 15129), interior vertices jittered by 0.3 of the
/// spacing, pinned at the two corners of its first edge.
///
/// # Errors
/// Mesh generation (`cells` = 0) and sample errors.
pub fn locking_square(
    cells: usize,
    ring: usize,
    tolerance: f64,
    formulation: Formulation,
) -> Result<Simulation> {
    let mesh = grid(1.0, 1.0, cells, cells, DiagonalPattern::Alternating)?;
    let mesh = jitter_interior(&mesh, 0.3, 1)?;
    sheet(
        &mesh,
        ring,
        &[0, cells],
        tolerance,
        StepOptions::default().gravity,
        formulation,
    )
}

/// A tube of radius 5 cm with `around` samples per ring and square cells,
/// `along` rows of cells, pinned at both rings; each step first moves the
/// top ring down by `speed · Δt` (the crushing plate), then steps.
pub struct CylinderCrush {
    /// The simulation.
    pub simulation: Simulation,
    top: Vec<usize>,
    speed: f64,
}

impl CylinderCrush {
    /// The tube with `around × (along + 1)` samples (120 × 125 = 15000)
    /// crushed at `speed` (m/s).
    ///
    /// # Errors
    /// Mesh generation (`around` < 3, `along` = 0) and sample errors.
    pub fn new(
        around: usize,
        along: usize,
        ring: usize,
        tolerance: f64,
        speed: f64,
        formulation: Formulation,
    ) -> Result<Self> {
        let radius = 0.05;
        let spacing = std::f64::consts::TAU * radius / around as f64;
        let mesh = cylinder(radius, spacing * along as f64, around, along)?;
        let bottom = 0..around;
        let top: Vec<usize> = (along * around..(along + 1) * around).collect();
        let pins: Vec<usize> = bottom.chain(top.iter().copied()).collect();
        // The tube stands upright without gravity: the plates drive it.
        let simulation = sheet(&mesh, ring, &pins, tolerance, Vector3::zeros(), formulation)?;
        Ok(Self {
            simulation,
            top,
            speed,
        })
    }

    /// Number of samples.
    pub fn samples(&self) -> usize {
        self.simulation.positions().len()
    }

    /// Moves the top ring down by `speed · Δt`, then steps.
    ///
    /// # Errors
    /// The step's errors (a diverging projection).
    pub fn step(&mut self) -> Result<StepStats> {
        let dz = self.speed * self.simulation.options().dt;
        let mut x = self.simulation.positions().to_vec();
        for &a in &self.top {
            x[a].z -= dz;
        }
        self.simulation.set_positions(x)?;
        self.simulation.step()
    }
}
