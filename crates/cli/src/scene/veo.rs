//! `kind = "veo"`: virtual elastic objects (thesis chapter 4).
//!
//! A scene is one of two tasks:
//! - `task = "learn"`: observed frames (generated from the synthetic bar of
//!   `[bar]`, or read from a sequence folder `data`) → a homogeneous fit and
//!   a learned Lamé field → Table 4.1 on the test frames;
//! - `task = "simulate"` (the default): an object (a field PLY or run folder
//!   `object`, the bar with its ground-truth field, or `[points]` with a
//!   homogeneous `[material]`) under new loads and obstacles, ramped over
//!   `simulate.steps` quasistatic steps.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use geom_common::sdf::ObstacleSpec;
use serde::{Deserialize, Serialize};

use super::{Geometry, PointSource, check};

/// A virtual-elastic-object scene.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct VeoScene {
    /// What the run does.
    #[serde(default)]
    pub task: Task,
    /// `[points]`: a reference point cloud P₀ with a homogeneous
    /// `[material]` (simulate).
    pub points: Option<PointSource>,
    /// A field PLY (μ, λ per point) or a run folder holding `learned.ply`
    /// (simulate).
    pub object: Option<PathBuf>,
    /// A sequence folder (`reference.ply`, `sequence.json`, frames) to learn
    /// from.
    pub data: Option<PathBuf>,
    /// `[bar]`: the synthetic clamped bar (docs/veo-data.md).
    pub bar: Option<BarSpec>,
    /// `[material]`: the homogeneous material of `[points]`, and the start
    /// of the homogeneous fit when learning.
    #[serde(default)]
    pub material: VeoMaterial,
    /// Neighbours per point for the MLS deformation gradient.
    #[serde(default = "default_neighbours")]
    pub neighbours: usize,
    /// `[forward]`: the quasistatic solver.
    #[serde(default)]
    pub forward: ForwardSpec,
    /// `[learn]`: the fits.
    #[serde(default)]
    pub learn: LearnSpec,
    /// `[simulate]`: loads and obstacles of a re-simulation.
    #[serde(default)]
    pub simulate: SimulateSpec,
}

fn default_neighbours() -> usize {
    6
}

/// `task`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// Learn a Lamé field from observed frames and evaluate it.
    Learn,
    /// Re-simulate an object under new loads.
    #[default]
    Simulate,
}

/// `[material]` of an elastic object.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct VeoMaterial {
    /// Young's modulus E in pascals.
    pub young: f64,
    /// Poisson's ratio ν, 0 ≤ ν < 0.5.
    pub poisson: f64,
    /// Density ρ in kg/m³ (gravity acts on ρ Vᵢ).
    #[serde(default)]
    pub density: f64,
}

impl Default for VeoMaterial {
    fn default() -> Self {
        Self {
            young: veo_quasistatic::bar::YOUNG,
            poisson: veo_quasistatic::bar::POISSON,
            density: 0.0,
        }
    }
}

/// `[bar]`: the synthetic clamped bar and its observations.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BarSpec {
    /// Lattice spacing in metres; must divide 0.2 m and 0.04 m.
    #[serde(default = "default_spacing")]
    pub spacing: f64,
    /// Jitter amplitude, a fraction of the spacing in [0, 0.5).
    #[serde(default = "default_jitter")]
    pub jitter: f64,
    /// Seed of the jitter.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Load cases used (2–40), spread evenly over the 40 of the benchmark.
    #[serde(default = "default_load_cases")]
    pub load_cases: usize,
    /// Training frames of the seeded split.
    #[serde(default = "default_train")]
    pub train: usize,
    /// `"seeded"` (random) or `"nozzle"` (train on nozzle x < 140 mm).
    #[serde(default)]
    pub split: Split,
    /// Seed of the seeded split.
    #[serde(default = "default_split_seed")]
    pub split_seed: u64,
    /// `"exact"` (a), `"noisy"` (b) or `"fine"` (c: solved on a 2× finer
    /// bar and transferred).
    #[serde(default)]
    pub observations: Observations,
    /// Standard deviation of the noise of `"noisy"`, m.
    #[serde(default = "default_noise")]
    pub noise: f64,
    /// Seed of the noise (frame t uses seed + t).
    #[serde(default = "default_noise_seed")]
    pub noise_seed: u64,
    /// How the points at x < 5 mm are held: `"attached"` (targets at their
    /// rest positions, eq. 4.7) or `"fixed"` (removed DOFs).
    #[serde(default)]
    pub clamp: Clamp,
}

fn default_spacing() -> f64 {
    0.01
}
fn default_jitter() -> f64 {
    0.2
}
fn default_seed() -> u64 {
    1
}
fn default_load_cases() -> usize {
    veo_quasistatic::bar::NUM_LOAD_CASES
}
fn default_train() -> usize {
    30
}
fn default_split_seed() -> u64 {
    7
}
fn default_noise() -> f64 {
    veo_quasistatic::bar::OBSERVATION_NOISE
}
fn default_noise_seed() -> u64 {
    100
}

impl Default for BarSpec {
    fn default() -> Self {
        Self {
            spacing: default_spacing(),
            jitter: default_jitter(),
            seed: default_seed(),
            load_cases: default_load_cases(),
            train: default_train(),
            split: Split::default(),
            split_seed: default_split_seed(),
            observations: Observations::default(),
            noise: default_noise(),
            noise_seed: default_noise_seed(),
            clamp: Clamp::default(),
        }
    }
}

/// `bar.split`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// A seeded random split.
    #[default]
    Seeded,
    /// Train on nozzle x < 140 mm, test on the rest.
    Nozzle,
}

/// `bar.observations`: variants (a), (b), (c) of the benchmark.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Observations {
    /// (a) the solver's own equilibria.
    #[default]
    Exact,
    /// (b) with Gaussian noise.
    Noisy,
    /// (c) solved on a 2× finer bar, moved onto this one.
    Fine,
}

/// `bar.clamp`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Clamp {
    /// Attraction to the rest positions (fishing lines, eq. 4.7).
    #[default]
    Attached,
    /// Removed DOFs.
    Fixed,
}

/// `[forward]`: the Newton solver of every frame.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ForwardSpec {
    /// Attraction constant α of eq. 4.7 (N/m).
    #[serde(default = "default_attraction")]
    pub attraction: f64,
    /// ‖∇E‖ tolerance relative to the external load.
    #[serde(default = "default_relative_tolerance")]
    pub relative_tolerance: f64,
    /// Newton iterations per frame.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: usize,
    /// Eigenvalue floor of the projected Hessian, relative to μᵢ.
    #[serde(default = "default_projection_floor")]
    pub projection_floor: f64,
    /// When Newton uses the projected Hessian: "always" or
    /// "when_indefinite".
    #[serde(default)]
    pub psd_projection: veo_quasistatic::Projection,
    /// Newton reuses the last factorisation as a conjugate-gradient
    /// preconditioner and factors only when that fails.
    #[serde(default = "default_reuse_factor")]
    pub reuse_factor: bool,
    /// "auto" (two-level conjugate gradients for large clouds), "direct" or
    /// "two_level".
    #[serde(default)]
    pub solver: veo_quasistatic::ForwardSolver,
}

fn default_reuse_factor() -> bool {
    true
}

fn default_attraction() -> f64 {
    1e4
}
fn default_relative_tolerance() -> f64 {
    1e-7
}
fn default_max_iterations() -> usize {
    100
}
fn default_projection_floor() -> f64 {
    1e-4
}

impl Default for ForwardSpec {
    fn default() -> Self {
        Self {
            attraction: default_attraction(),
            relative_tolerance: default_relative_tolerance(),
            max_iterations: default_max_iterations(),
            projection_floor: default_projection_floor(),
            psd_projection: veo_quasistatic::Projection::default(),
            reuse_factor: default_reuse_factor(),
            solver: veo_quasistatic::ForwardSolver::default(),
        }
    }
}

/// `[learn]`: the homogeneous baseline fit and the main fit.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LearnSpec {
    /// Adam epochs of the main fit.
    #[serde(default = "default_epochs")]
    pub epochs: usize,
    /// Adam step in log-parameter space.
    #[serde(default = "default_learning_rate")]
    pub learning_rate: f64,
    /// Step factor per epoch, in (0, 1].
    #[serde(default = "default_learning_rate_decay")]
    pub learning_rate_decay: f64,
    /// `"adjoint"` or `"unrolled"` (thesis eq. 4.11).
    #[serde(default)]
    pub gradient: Gradient,
    /// `"adam"` (the thesis' optimiser), `"lbfgs"` or `"gauss_newton"`,
    /// for both fits.
    #[serde(default)]
    pub optimizer: OptimizerSpec,
    /// `"per_point"`, `"homogeneous"` or `"segments"` (one pair per value
    /// of the reference cloud's `segment` attribute).
    #[serde(default)]
    pub grouping: GroupingSpec,
    /// Weight β of the smoothness term over neighbourhoods.
    #[serde(default)]
    pub smoothness: f64,
    /// Epochs of the homogeneous baseline fit (0: keep `[material]`).
    #[serde(default = "default_homogeneous_epochs")]
    pub homogeneous_epochs: usize,
    /// Adam step of the homogeneous fit.
    #[serde(default = "default_homogeneous_learning_rate")]
    pub homogeneous_learning_rate: f64,
    /// Step factor per epoch of the homogeneous fit.
    #[serde(default = "default_homogeneous_learning_rate_decay")]
    pub homogeneous_learning_rate_decay: f64,
    /// Bounds of μ, Pa.
    #[serde(default = "default_bounds")]
    pub mu_bounds: [f64; 2],
    /// Bounds of λ, Pa.
    #[serde(default = "default_bounds")]
    pub lambda_bounds: [f64; 2],
}

fn default_epochs() -> usize {
    20
}
fn default_learning_rate() -> f64 {
    0.05
}
fn default_learning_rate_decay() -> f64 {
    0.99
}
fn default_homogeneous_epochs() -> usize {
    30
}
fn default_homogeneous_learning_rate() -> f64 {
    0.1
}
fn default_homogeneous_learning_rate_decay() -> f64 {
    0.93
}
fn default_bounds() -> [f64; 2] {
    [1.0, 1e9]
}

impl Default for LearnSpec {
    fn default() -> Self {
        Self {
            epochs: default_epochs(),
            learning_rate: default_learning_rate(),
            learning_rate_decay: default_learning_rate_decay(),
            gradient: Gradient::default(),
            optimizer: OptimizerSpec::default(),
            grouping: GroupingSpec::default(),
            smoothness: 0.0,
            homogeneous_epochs: default_homogeneous_epochs(),
            homogeneous_learning_rate: default_homogeneous_learning_rate(),
            homogeneous_learning_rate_decay: default_homogeneous_learning_rate_decay(),
            mu_bounds: default_bounds(),
            lambda_bounds: default_bounds(),
        }
    }
}

/// `learn.gradient`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Gradient {
    /// Adjoint at the equilibrium.
    #[default]
    Adjoint,
    /// Unrolled Newton iterates (thesis eq. 4.11).
    Unrolled,
}

/// `learn.optimizer`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum OptimizerSpec {
    /// Adam with `learning_rate` and `learning_rate_decay`.
    #[default]
    Adam,
    /// L-BFGS (10 pairs, steps ≤ 0.5 in log space); an epoch is one
    /// iteration.
    Lbfgs,
    /// Gauss–Newton by truncated conjugate gradients (60 products a step,
    /// forcing term 10⁻³, steps ≤ 0.5); an epoch is one step.
    GaussNewton,
}

impl OptimizerSpec {
    /// The learner's optimiser.
    pub fn optimizer(self) -> veo_quasistatic::Optimizer {
        match self {
            Self::Adam => veo_quasistatic::Optimizer::Adam,
            Self::Lbfgs => veo_quasistatic::Optimizer::lbfgs(),
            Self::GaussNewton => veo_quasistatic::Optimizer::gauss_newton(),
        }
    }
}

/// `learn.grouping`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum GroupingSpec {
    /// One (μ, λ) per point.
    #[default]
    PerPoint,
    /// One (μ, λ) for the object.
    Homogeneous,
    /// One (μ, λ) per `segment` label of the reference cloud.
    Segments,
}

/// `[simulate]`: loads ramped linearly over the steps (step k of N applies
/// the fraction k/N of each load and travel).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SimulateSpec {
    /// Quasistatic steps.
    #[serde(default = "default_steps")]
    pub steps: usize,
    /// Gravitational acceleration in m/s² (acts with `material.density`, or
    /// the density of the object).
    #[serde(default)]
    pub gravity: [f64; 3],
    /// Translation of the attached points' targets at the last step, m.
    #[serde(default)]
    pub attached_travel: [f64; 3],
    /// `[[simulate.air_streams]]`: jets on the surface points.
    #[serde(default)]
    pub air_streams: Vec<AirStreamSpec>,
    /// `[[simulate.contacts]]`: obstacles, each moved by its `travel`.
    #[serde(default)]
    pub contacts: Vec<ContactSpec>,
}

fn default_steps() -> usize {
    10
}

impl Default for SimulateSpec {
    fn default() -> Self {
        Self {
            steps: default_steps(),
            gravity: [0.0; 3],
            attached_travel: [0.0; 3],
            air_streams: Vec::new(),
            contacts: Vec::new(),
        }
    }
}

/// An air stream (docs/veo-data.md).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct AirStreamSpec {
    /// Nozzle position, m.
    pub nozzle: [f64; 3],
    /// Jet direction (normalised).
    pub direction: [f64; 3],
    /// Pressure on the axis at the nozzle, Pa.
    pub magnitude: f64,
    /// Gaussian width σ, m.
    pub radius: f64,
    /// Decay length along the axis, m (default: none).
    #[serde(default = "default_decay")]
    pub decay_length: f64,
}

fn default_decay() -> f64 {
    f64::INFINITY
}

/// An obstacle with its penalty and motion.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// The obstacle, e.g. `{ shape = "sphere", centre = […], radius = 0.02 }`.
    pub obstacle: ObstacleSpec,
    /// Translation of the obstacle at the last step, m.
    #[serde(default)]
    pub travel: [f64; 3],
    /// Penalty α_c of eq. 4.12 (Pa/m).
    #[serde(default = "default_contact_stiffness")]
    pub stiffness: f64,
}

fn default_contact_stiffness() -> f64 {
    1e9
}

impl VeoScene {
    /// Makes file paths absolute.
    pub fn resolve_paths(&mut self, base: &Path) {
        let absolute = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        };
        if let Some(p) = &mut self.points {
            p.resolve_paths(base);
        }
        if let Some(p) = &mut self.object {
            absolute(p);
        }
        if let Some(p) = &mut self.data {
            absolute(p);
        }
        for c in &mut self.simulate.contacts {
            c.obstacle.resolve_paths(base);
        }
    }

    /// Range-checks every value and that the task has exactly one source.
    pub fn check(&self) -> Result<()> {
        let sources: Vec<&str> = [
            ("points", self.points.is_some()),
            ("object", self.object.is_some()),
            ("data", self.data.is_some()),
            ("bar", self.bar.is_some()),
        ]
        .into_iter()
        .filter_map(|(k, set)| set.then_some(k))
        .collect();
        let allowed: &[&str] = match self.task {
            Task::Learn => &["data", "bar"],
            Task::Simulate => &["points", "object", "bar"],
        };
        let task = match self.task {
            Task::Learn => "learn",
            Task::Simulate => "simulate",
        };
        if let Some(k) = sources.iter().find(|k| !allowed.contains(k)) {
            bail!(
                "key `{k}` is not used by task = \"{task}\" (it takes one of {})",
                allowed.join(", ")
            );
        }
        if sources.len() != 1 {
            bail!(
                "task = \"{task}\" needs exactly one of {}, found {}",
                allowed.join(", "),
                if sources.is_empty() {
                    "none".to_string()
                } else {
                    sources.join(" and ")
                }
            );
        }
        if let Some(p) = &self.points {
            p.check("points")?;
        }
        check::positive("material.young", self.material.young)?;
        check::in_half_open("material.poisson", self.material.poisson, 0.0, 0.5)?;
        non_negative("material.density", self.material.density)?;
        // A 3×3 MLS gradient needs three non-coplanar neighbours.
        check::at_least("neighbours", self.neighbours, 3)?;
        if let Some(b) = &self.bar {
            check::positive("bar.spacing", b.spacing)?;
            check::in_half_open("bar.jitter", b.jitter, 0.0, 0.5)?;
            let cases = veo_quasistatic::bar::NUM_LOAD_CASES;
            if !(2..=cases).contains(&b.load_cases) {
                bail!(
                    "key `bar.load_cases` = {}: must lie in 2..={cases}",
                    b.load_cases
                );
            }
            if b.split == Split::Seeded && !(1..b.load_cases).contains(&b.train) {
                bail!(
                    "key `bar.train` = {}: must lie in 1..{} (bar.load_cases)",
                    b.train,
                    b.load_cases
                );
            }
            non_negative("bar.noise", b.noise)?;
        }
        let f = &self.forward;
        non_negative("forward.attraction", f.attraction)?;
        non_negative("forward.relative_tolerance", f.relative_tolerance)?;
        check::at_least("forward.max_iterations", f.max_iterations, 1)?;
        check::positive("forward.projection_floor", f.projection_floor)?;
        let l = &self.learn;
        check::positive("learn.learning_rate", l.learning_rate)?;
        check::in_open_closed("learn.learning_rate_decay", l.learning_rate_decay, 0.0, 1.0)?;
        non_negative("learn.smoothness", l.smoothness)?;
        check::positive(
            "learn.homogeneous_learning_rate",
            l.homogeneous_learning_rate,
        )?;
        check::in_open_closed(
            "learn.homogeneous_learning_rate_decay",
            l.homogeneous_learning_rate_decay,
            0.0,
            1.0,
        )?;
        check::ordered_positive(
            "learn.mu_bounds[0]",
            l.mu_bounds[0],
            "learn.mu_bounds[1]",
            l.mu_bounds[1],
        )?;
        check::ordered_positive(
            "learn.lambda_bounds[0]",
            l.lambda_bounds[0],
            "learn.lambda_bounds[1]",
            l.lambda_bounds[1],
        )?;
        let s = &self.simulate;
        check::at_least("simulate.steps", s.steps, 1)?;
        finite3("simulate.gravity", s.gravity)?;
        finite3("simulate.attached_travel", s.attached_travel)?;
        for (i, a) in s.air_streams.iter().enumerate() {
            let k = |f: &str| format!("simulate.air_streams[{i}].{f}");
            finite3(&k("nozzle"), a.nozzle)?;
            finite3(&k("direction"), a.direction)?;
            non_negative(&k("magnitude"), a.magnitude)?;
            check::positive(&k("radius"), a.radius)?;
            if a.decay_length.is_nan() || a.decay_length <= 0.0 {
                bail!(
                    "key `{}` = {}: must be > 0 (inf: no decay)",
                    k("decay_length"),
                    a.decay_length
                );
            }
        }
        for (i, c) in s.contacts.iter().enumerate() {
            finite3(&format!("simulate.contacts[{i}].travel"), c.travel)?;
            non_negative(&format!("simulate.contacts[{i}].stiffness"), c.stiffness)?;
        }
        Ok(())
    }

    /// Loads the reference cloud P₀ of the task's source.
    pub fn load_geometry(&self) -> Result<Geometry> {
        Ok(Geometry::Points(crate::experiments::veo::reference_cloud(
            self,
        )?))
    }
}

fn non_negative(key: &str, value: f64) -> Result<()> {
    if !(value.is_finite() && value >= 0.0) {
        bail!("key `{key}` = {value}: must be a finite number >= 0");
    }
    Ok(())
}

fn finite3(key: &str, v: [f64; 3]) -> Result<()> {
    if !v.iter().all(|c| c.is_finite()) {
        bail!("key `{key}` = {v:?}: must be finite");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_solver_defaults_to_auto_and_parses() {
        let default: ForwardSpec = toml::from_str("").unwrap();
        assert_eq!(default.solver, veo_quasistatic::ForwardSolver::Auto);
        let two: ForwardSpec = toml::from_str("solver = \"two_level\"").unwrap();
        assert_eq!(two.solver, veo_quasistatic::ForwardSolver::TwoLevel);
        let err = toml::from_str::<ForwardSpec>("solver = \"multigrid\"").unwrap_err();
        assert!(err.to_string().contains("two_level"), "{err}");
    }

    #[test]
    fn forward_reuse_factor_defaults_on_and_parses() {
        let default: ForwardSpec = toml::from_str("").unwrap();
        assert!(default.reuse_factor);
        let off: ForwardSpec = toml::from_str("reuse_factor = false").unwrap();
        assert!(!off.reuse_factor);
        let err = toml::from_str::<ForwardSpec>("reuse_factor = \"no\"").unwrap_err();
        assert!(err.to_string().contains("reuse_factor"), "{err}");
    }
}
