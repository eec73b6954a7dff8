//! Environmental shells: diffusion coupled to the rest state and the
//! mechanics, one step at a time (thesis §2.3–2.4).
//!
//! Each step diffuses the moisture (or temperature) m⁺, m⁻ through and along
//! the sheet (thesis eq. 2.5), averages it per face, rebuilds the rest forms
//! ā, b̄ from the reference forms (a⁰, b⁰) with a swelling law, and then takes
//! one implicit Euler step of the shell with the new rest state. Diffusion
//! follows the swollen rest metric ā.

use geom_common::TriMesh;
use nalgebra::{Vector2, Vector3};

use crate::diffusion::{Diffusion, Source};
use crate::dynamics::{ShellSimulation, StepReport};
use crate::error::Result;
use crate::growth::{
    Bilayer, FaceMoisture, MachineDirection, RestForms, bilayer_swelling, linear_swelling,
    machine_direction_swelling,
};
use crate::material::StVK;

/// How moisture changes the rest forms (thesis §2.3).
#[derive(Debug, Clone, PartialEq)]
pub enum SwellingLaw {
    /// Linear differential swelling with coefficient μ.
    Linear {
        /// Swelling coefficient μ.
        mu: f64,
    },
    /// Piecewise-constant bilayer swelling (van Rees) with μ⁺, μ⁻.
    Bilayer(Bilayer),
    /// Anisotropic swelling with (μ, μ⊥) along per-face fibre directions
    /// (barycentric coordinates, one per face).
    MachineDirection {
        /// The two coefficients.
        coefficients: MachineDirection,
        /// Fibre direction per face.
        directions: Vec<Vector2<f64>>,
    },
}

impl SwellingLaw {
    /// The rest forms for per-face moisture `moisture`.
    pub fn rest_forms(
        &self,
        reference: &RestForms,
        moisture: &FaceMoisture,
        thickness: &[f64],
    ) -> Result<RestForms> {
        match self {
            SwellingLaw::Linear { mu } => linear_swelling(reference, moisture, *mu, thickness),
            SwellingLaw::Bilayer(c) => bilayer_swelling(reference, moisture, *c, thickness),
            SwellingLaw::MachineDirection {
                coefficients,
                directions,
            } => machine_direction_swelling(
                reference,
                moisture,
                *coefficients,
                directions,
                thickness,
            ),
        }
    }
}

/// A shell whose rest state follows a diffusing moisture or heat field.
pub struct EnvironmentalShell {
    sim: ShellSimulation,
    diffusion: Diffusion,
    reference: RestForms,
    law: SwellingLaw,
    thickness: Vec<f64>,
    material: Vec<StVK>,
    sources: Vec<Source>,
    update_masses: bool,
}

impl EnvironmentalShell {
    /// Couples `sim` (built on the reference forms) with `diffusion`.
    ///
    /// `reference` holds (a⁰, b⁰); `thickness` and `material` are per face;
    /// `update_masses` recomputes lumped masses as ā swells (moisture adds
    /// mass, heat-shrinking plastic keeps it).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        sim: ShellSimulation,
        diffusion: Diffusion,
        reference: RestForms,
        law: SwellingLaw,
        thickness: Vec<f64>,
        material: Vec<StVK>,
        sources: Vec<Source>,
        update_masses: bool,
    ) -> Self {
        Self {
            sim,
            diffusion,
            reference,
            law,
            thickness,
            material,
            sources,
            update_masses,
        }
    }

    /// The mechanics.
    pub fn simulation(&self) -> &ShellSimulation {
        &self.sim
    }

    /// The moisture or heat field.
    pub fn diffusion(&self) -> &Diffusion {
        &self.diffusion
    }

    /// Diffuse, rebuild the rest state, step the mechanics.
    pub fn step(&mut self, dt: f64) -> Result<StepReport> {
        let positions: Vec<Vector3<f64>> = self
            .sim
            .positions()
            .chunks_exact(3)
            .map(|c| Vector3::new(c[0], c[1], c[2]))
            .collect();
        // Heat sources measure distances from the current shape.
        self.diffusion.set_positions(&positions)?;
        self.diffusion.step(dt, &self.sources, self.sim.time())?;
        let averages = self.diffusion.face_averages();
        let moisture = FaceMoisture::from_faces(averages.top, averages.bottom)?;
        let forms = self
            .law
            .rest_forms(&self.reference, &moisture, &self.thickness)?;
        self.diffusion
            .set_rest_forms(forms.a_bar(), &self.thickness)?;
        let rest = forms.into_rest_state(self.thickness.clone(), self.material.clone())?;
        self.sim.set_rest_state(rest, self.update_masses);
        self.sim.step(dt)
    }

    /// The mesh the shell was built on.
    pub fn mesh(&self) -> &TriMesh {
        self.sim.mesh()
    }
}
