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
use serde::{Deserialize, Serialize};

use crate::diffusion::{Diffusion, Source};
use crate::dynamics::{ShellSimulation, StepReport};
use crate::error::Result;
use crate::error::ShellError;
use crate::growth::{
    Bilayer, FaceMoisture, MachineDirection, RestForms, bilayer_swelling, isotropic_swelling,
    linear_swelling, machine_direction_swelling,
};
use crate::material::StVK;

/// How moisture changes the rest forms (thesis §2.3).
#[derive(Debug, Clone, PartialEq)]
pub enum SwellingLaw {
    /// Isotropic swelling uniform through the thickness from the mean
    /// m̄ = (m⁺ + m⁻)/2: ā = (1 + m̄μ)² a⁰, b̄ = b⁰ (heat-shrinking plastic has
    /// μ < 0).
    Isotropic {
        /// Expansion coefficient μ.
        mu: f64,
    },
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
            SwellingLaw::Isotropic { mu } => isotropic_swelling(reference, moisture, *mu),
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

/// Swelling laws assigned per face: face f follows `laws[face_law[f]]`
/// (ribs of a different material, say). A single law applies everywhere.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceSwelling {
    laws: Vec<SwellingLaw>,
    /// Per face, the index of its law; `None` when there is one law.
    face_law: Option<Vec<usize>>,
}

impl From<SwellingLaw> for FaceSwelling {
    fn from(law: SwellingLaw) -> Self {
        Self {
            laws: vec![law],
            face_law: None,
        }
    }
}

impl FaceSwelling {
    /// Face f follows `laws[face_law[f]]`.
    ///
    /// # Errors
    /// [`ShellError::IndexOutOfRange`] (`face_law`) naming a law that does
    /// not exist. A machine-direction law keeps its `directions` for the
    /// whole mesh (indexed by face).
    pub fn try_new(laws: Vec<SwellingLaw>, face_law: Vec<usize>) -> Result<Self> {
        if let Some(&index) = face_law.iter().find(|&&l| l >= laws.len()) {
            return Err(ShellError::IndexOutOfRange {
                name: "face_law".into(),
                index,
                len: laws.len(),
            });
        }
        Ok(Self {
            laws,
            face_law: Some(face_law),
        })
    }

    /// The rest forms for per-face `moisture`: each law is evaluated on
    /// its own faces only, so a swelling factor that is out of range
    /// somewhere else does not matter.
    pub fn rest_forms(
        &self,
        reference: &RestForms,
        moisture: &FaceMoisture,
        thickness: &[f64],
    ) -> Result<RestForms> {
        let Some(face_law) = &self.face_law else {
            return self.laws[0].rest_forms(reference, moisture, thickness);
        };
        let n = reference.num_faces();
        crate::checks::check_len("face_law", face_law.len(), n)?;
        let mut a_bar = reference.a_bar().to_vec();
        let mut b_bar = reference.b_bar().to_vec();
        for (index, law) in self.laws.iter().enumerate() {
            let faces: Vec<usize> = (0..n).filter(|&f| face_law[f] == index).collect();
            if faces.is_empty() {
                continue;
            }
            let pick = |x: &[f64]| faces.iter().map(|&f| x[f]).collect::<Vec<_>>();
            let sub_reference = RestForms::try_new(
                faces.iter().map(|&f| reference.a_bar()[f]).collect(),
                faces.iter().map(|&f| reference.b_bar()[f]).collect(),
            )?;
            let sub_moisture =
                FaceMoisture::from_faces(pick(moisture.plus()), pick(moisture.minus()))?;
            let sub_law = match law {
                SwellingLaw::MachineDirection {
                    coefficients,
                    directions,
                } => {
                    crate::checks::check_len("directions", directions.len(), n)?;
                    SwellingLaw::MachineDirection {
                        coefficients: *coefficients,
                        directions: faces.iter().map(|&f| directions[f]).collect(),
                    }
                }
                other => other.clone(),
            };
            let forms = sub_law
                .rest_forms(&sub_reference, &sub_moisture, &pick(thickness))
                .map_err(|e| renumber_face(e, &faces))?;
            for (k, &f) in faces.iter().enumerate() {
                a_bar[f] = forms.a_bar()[k];
                b_bar[f] = forms.b_bar()[k];
            }
        }
        RestForms::try_new(a_bar, b_bar)
    }
}

/// An error about face `k` of a subset, renamed to the mesh face `faces[k]`.
fn renumber_face(error: ShellError, faces: &[usize]) -> ShellError {
    match error {
        ShellError::SwellingFactorNotPositive {
            face,
            factor_name,
            factor,
        } => ShellError::SwellingFactorNotPositive {
            face: faces[face],
            factor_name,
            factor,
        },
        ShellError::InvalidValue {
            name,
            index,
            value,
            reason,
        } if index < faces.len() => ShellError::InvalidValue {
            name,
            index: faces[index],
            value,
            reason,
        },
        ShellError::RestMetricNotSpd { face, a_bar } if face < faces.len() => {
            ShellError::RestMetricNotSpd {
                face: faces[face],
                a_bar,
            }
        }
        ShellError::RestCurvatureInvalid { face, b_bar } if face < faces.len() => {
            ShellError::RestCurvatureInvalid {
                face: faces[face],
                b_bar,
            }
        }
        other => other,
    }
}

/// Which moisture (or temperature) the rest state follows.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SwellingMemory {
    /// The current face averages: the swelling is reversible (paper that
    /// dries flattens again).
    #[default]
    Current,
    /// The largest face average each face has seen, per side: the swelling
    /// is permanent. A heat-shrink plastic shrinks once it has been warm
    /// and keeps that shrinkage when it cools (thesis §2.4, Fig. 2.4 and
    /// 2.10, describe the plastic's shape only at its hottest).
    Peak,
}

/// A shell whose rest state follows a diffusing moisture or heat field.
pub struct EnvironmentalShell {
    sim: ShellSimulation,
    diffusion: Diffusion,
    reference: RestForms,
    swelling: FaceSwelling,
    thickness: Vec<f64>,
    material: Vec<StVK>,
    sources: Vec<Source>,
    update_masses: bool,
    memory: SwellingMemory,
    /// Per face, the largest m⁺ and m⁻ averages so far ([`SwellingMemory::Peak`]).
    peak: Option<(Vec<f64>, Vec<f64>)>,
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
        swelling: impl Into<FaceSwelling>,
        thickness: Vec<f64>,
        material: Vec<StVK>,
        sources: Vec<Source>,
        update_masses: bool,
    ) -> Self {
        Self {
            sim,
            diffusion,
            reference,
            swelling: swelling.into(),
            thickness,
            material,
            sources,
            update_masses,
            memory: SwellingMemory::Current,
            peak: None,
        }
    }

    /// Sets which moisture the rest state follows (from the next rest-state
    /// update on; [`SwellingMemory::Peak`] starts from the current values).
    pub fn set_memory(&mut self, memory: SwellingMemory) {
        self.memory = memory;
        self.peak = None;
    }

    /// Which moisture the rest state follows.
    pub fn memory(&self) -> SwellingMemory {
        self.memory
    }

    /// The per-face m⁺, m⁻ the rest state follows: the current face
    /// averages, or with [`SwellingMemory::Peak`] their largest values so
    /// far (including the current ones).
    pub fn effective_moisture(&self) -> (Vec<f64>, Vec<f64>) {
        let averages = self.diffusion.face_averages();
        match (&self.memory, &self.peak) {
            (SwellingMemory::Peak, Some((top, bottom))) => {
                let max = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x.max(*y)).collect();
                (max(&averages.top, top), max(&averages.bottom, bottom))
            }
            _ => (averages.top, averages.bottom),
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

    /// The moisture or heat field, to set initial values or per-face
    /// diffusivities.
    pub fn diffusion_mut(&mut self) -> &mut Diffusion {
        &mut self.diffusion
    }

    /// The mechanics, to change options between steps.
    pub fn simulation_mut(&mut self) -> &mut ShellSimulation {
        &mut self.sim
    }

    /// The rest forms for the [effective moisture](Self::effective_moisture),
    /// without stepping (the rest state the first step starts from when the
    /// initial moisture is not 0).
    ///
    /// # Errors
    /// As [`FaceSwelling::rest_forms`].
    pub fn current_rest_forms(&self) -> Result<RestForms> {
        let (top, bottom) = self.effective_moisture();
        self.rest_forms_for(top, bottom)
    }

    /// The rest forms for per-face m⁺ `top` and m⁻ `bottom`.
    fn rest_forms_for(&self, top: Vec<f64>, bottom: Vec<f64>) -> Result<RestForms> {
        let moisture = FaceMoisture::from_faces(top, bottom)?;
        self.swelling
            .rest_forms(&self.reference, &moisture, &self.thickness)
    }

    /// Applies [`current_rest_forms`](Self::current_rest_forms) to the
    /// mechanics and the diffusion without stepping.
    ///
    /// # Errors
    /// As [`FaceSwelling::rest_forms`] and [`ShellRestState::try_new`](crate::ShellRestState::try_new).
    pub fn sync_rest_state(&mut self) -> Result<()> {
        let (top, bottom) = self.effective_moisture();
        let forms = self.rest_forms_for(top.clone(), bottom.clone())?;
        if self.memory == SwellingMemory::Peak {
            self.peak = Some((top, bottom));
        }
        self.diffusion
            .set_rest_forms(forms.a_bar(), &self.thickness)?;
        let rest = forms.into_rest_state(self.thickness.clone(), self.material.clone())?;
        self.sim.set_rest_state(rest, self.update_masses);
        Ok(())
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
        self.sync_rest_state()?;
        self.sim.step(dt)
    }

    /// The mesh the shell was built on.
    pub fn mesh(&self) -> &TriMesh {
        self.sim.mesh()
    }
}
