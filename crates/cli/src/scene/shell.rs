//! `kind = "shell"`: the discrete Koiter shell (thesis chapter 2).

pub mod environment;

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use geom_common::assembly::PsdProjection;
use geom_common::newton::{IndefiniteHessian, NewtonSolve};
use serde::{Deserialize, Serialize};

use super::time::TimeStepping;
use super::{Geometry, MeshSource, check};
use environment::{EnvironmentSpec, RegionSpec, SourceSpec};

/// A shell scene.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ShellScene {
    /// Mid-edge normals of the averaged operator: "area_weighted" (default)
    /// or "unit_average".
    #[serde(default)]
    pub normals: shell_koiter::MidEdgeNormals,
    /// The discrete shape operator: "averaged" (default), "director_tan",
    /// "director_sin" or "hinge".
    #[serde(default)]
    pub shape_operator: ShapeOperatorSpec,
    /// `[mesh]`: the rest mesh.
    pub mesh: MeshSource,
    /// `[material]`.
    pub material: ShellMaterial,
    /// `[rest]`: how ā and b̄ are chosen.
    #[serde(default)]
    pub rest: RestSpec,
    /// `[solve]`.
    #[serde(default)]
    pub solve: SolveSpec,
    /// `[time]`: required for dynamic solves.
    pub time: Option<TimeStepping>,
    /// `[pins]`: vertices held fixed.
    #[serde(default)]
    pub pins: Pins,
    /// `[environment]`: moisture or heat that swells the rest state
    /// (dynamic solves only).
    pub environment: Option<Box<EnvironmentSpec>>,
    /// `[ground]`: a ground plane enforced by penalty.
    pub ground: Option<GroundSpec>,
    /// `[self_contact]`: the shell kept from passing through itself.
    pub self_contact: Option<SelfContactSpec>,
}

/// `[self_contact]`: a barrier between vertex–face and edge–edge pairs that
/// acts below `distance` and is infinite at contact. An empty table takes the
/// defaults of `shell_koiter::self_contact::SelfContactOptions::defaults_for`.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SelfContactSpec {
    /// Activation distance d̂ (m); default min(h, ¼ of the shortest rest
    /// edge).
    pub distance: Option<f64>,
    /// Barrier stiffness κ (J); default the bending stiffness E h³/(12(1 − ν²)).
    pub stiffness: Option<f64>,
}

/// `[ground]`: the plane n·x = height, vertices kept on the side n points
/// to by the penalty (k/2) max(0, height − n·x)².
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GroundSpec {
    /// Height c of the plane along n (m).
    #[serde(default)]
    pub height: f64,
    /// Normal n (any nonzero length).
    #[serde(default = "z_axis")]
    pub normal: [f64; 3],
    /// Penalty stiffness k per vertex (N/m).
    pub stiffness: f64,
}

fn z_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

/// `solve.solver`: the minimiser of each step or static solve.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SolverKind {
    /// Newton with the sparse Cholesky.
    #[default]
    Newton,
    /// L-BFGS (meshes too large to factor).
    Lbfgs,
}

/// `solve.psd_projection`: when Newton uses the element Hessians projected
/// to positive semi-definite (eigenvalues clamped at 0).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HessianProjection {
    /// The exact Hessian; a diagonal shift when it is not positive definite.
    Never,
    /// The projected Hessian in every iteration.
    Always,
    /// The exact Hessian, and the projected one in the iterations where the
    /// exact one is not positive definite.
    #[default]
    WhenIndefinite,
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
    /// Kelvin–Voigt viscosity η in Pa·s (0: no damping).
    #[serde(default)]
    pub viscosity: f64,
}

/// `[rest]`: the rest fundamental forms (thesis §2.3, "Choosing rest
/// fundamental forms").
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum RestSpec {
    /// ā, b̄ of the mesh as given: no growth.
    #[default]
    Mesh,
    /// ā = s² I, b̄ = 0 on a flat mesh in z = 0 (pulled back per face).
    UniformGrowth {
        /// Linear growth factor s.
        scale: f64,
    },
    /// ā = I, b̄ = κ d dᵀ on a flat mesh: a cylinder of radius 1/κ whose
    /// axis is orthogonal to the unit direction d in the plane.
    Cylinder {
        /// Curvature κ.
        curvature: f64,
        /// In-plane direction d of curvature.
        #[serde(default = "x_axis")]
        direction: [f64; 2],
    },
    /// The stereographic metric of a sphere of radius R on a flat disk, with
    /// b̄ = ā/R (or b̄ = 0): the disk grows into the sphere.
    Sphere {
        /// Sphere radius R.
        radius: f64,
        /// The rest curvature b̄.
        #[serde(default)]
        second_form: SphereSecondForm,
    },
    /// The radial metric dρ² + φ(ρ)² dθ² of constant Gaussian curvature K
    /// on a flat disk centred at the origin, b̄ = 0 (Sharon–Efrati).
    Radial {
        /// Gaussian curvature K.
        gaussian_curvature: f64,
    },
    /// Per-face ā, b̄ from a JSON file.
    File {
        /// Path, relative to the scene file.
        path: PathBuf,
    },
}

/// `rest.second_form` of a `sphere` rest state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SphereSecondForm {
    /// b̄ = ā/R, the sphere's own: it has zero energy.
    #[default]
    Sphere,
    /// b̄ = 0: only the metric is prescribed (thesis §2.7.1), and the sphere
    /// costs bending energy.
    Flat,
}

/// `shape_operator`: how b is discretised (see `shell_koiter::ShapeOperator`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeOperatorSpec {
    /// Mid-edge normals averaged from the two faces (with `normals`).
    #[default]
    Averaged,
    /// One director angle per edge, heights −h tan ψ.
    DirectorTan,
    /// One director angle per edge, heights −h sin ψ.
    DirectorSin,
    /// Hinge angles (thesis §2.6).
    Hinge,
}

impl ShellScene {
    /// The shape operator of the scene.
    pub fn shape_operator(&self) -> shell_koiter::ShapeOperator {
        use shell_koiter::ShapeOperator;
        match self.shape_operator {
            ShapeOperatorSpec::Averaged => ShapeOperator::AveragedMidEdge(self.normals),
            ShapeOperatorSpec::DirectorTan => ShapeOperator::MidEdgeTan,
            ShapeOperatorSpec::DirectorSin => ShapeOperator::MidEdgeSin,
            ShapeOperatorSpec::Hinge => ShapeOperator::Hinge,
        }
    }
}

fn x_axis() -> [f64; 2] {
    [1.0, 0.0]
}

/// `[solve]`: static equilibrium or dynamics, and Newton's settings; every
/// key has a default.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolveSpec {
    /// "static" or "dynamic".
    pub mode: SolveMode,
    /// Gravitational acceleration (m/s²).
    pub gravity: [f64; 3],
    /// Newton iterations per solve at most.
    pub max_iterations: usize,
    /// Newton stops when ‖∇E‖ falls below this.
    pub gradient_tolerance: f64,
    /// A time step's Newton also stops when ‖∇Φ‖ is below this fraction of
    /// its value at the explicit-step guess.
    pub step_relative_tolerance: f64,
    /// When element Hessians are projected to positive semi-definite.
    pub psd_projection: HessianProjection,
    /// Bending Hessian: "exact" or "gauss_newton" (thesis §2.5).
    pub bending_hessian: shell_koiter::BendingHessian,
    /// "newton" or "lbfgs".
    pub solver: SolverKind,
    /// Newton solves each iteration by conjugate gradients preconditioned
    /// with the last factorisation and factors only when they fail
    /// (`geom_common::newton::NewtonSolve::ReuseFactor`); `false`: it
    /// factors every iteration. By default on for dynamic solves, whose
    /// consecutive steps have nearly the same Hessian, and off for static
    /// ones, whose iterates move too far for an old factor to help.
    pub reuse_factor: Option<bool>,
    /// L-BFGS memory m (pairs).
    pub lbfgs_memory: usize,
    /// L-BFGS iterations per solve at most.
    pub lbfgs_max_iterations: usize,
    /// Dynamic solves blend the rest forms from the mesh's own (a⁰, b⁰) to
    /// the prescribed (ā, b̄) over this many seconds (0: the prescribed forms
    /// from the start).
    pub rest_ramp_time: f64,
    /// Static solves follow the same blend in this many equal steps of w,
    /// one static solve each, each starting from the last (continuation;
    /// 0: one solve with the prescribed forms).
    pub rest_ramp_steps: usize,
    /// How the ramp blends: "linear" (entry by entry) or "log" (along the
    /// geodesic of SPD metrics, see `RestForms::interpolate`).
    pub rest_ramp: shell_koiter::growth::RestInterpolation,
    /// A time step whose Newton solve fails is retried as two half steps, at
    /// most this many times in a row (0: the run fails).
    pub max_step_halvings: usize,
    /// Random out-of-plane perturbation of the initial (and rest) mesh,
    /// relative to the mean edge length, to break the symmetry of flat
    /// shells; by default 1e-4 when the rest state is flat (b̄ = 0), else 0.
    pub perturbation: Option<f64>,
    /// Seed of the perturbation.
    pub seed: u64,
}

impl Default for SolveSpec {
    fn default() -> Self {
        Self {
            mode: SolveMode::Static,
            gravity: [0.0; 3],
            max_iterations: 200,
            gradient_tolerance: 1e-9,
            step_relative_tolerance: 1e-6,
            psd_projection: HessianProjection::WhenIndefinite,
            bending_hessian: shell_koiter::BendingHessian::Exact,
            solver: SolverKind::Newton,
            reuse_factor: None,
            lbfgs_memory: 10,
            lbfgs_max_iterations: 10_000,
            rest_ramp_time: 0.0,
            rest_ramp_steps: 0,
            rest_ramp: shell_koiter::growth::RestInterpolation::Linear,
            max_step_halvings: 0,
            perturbation: None,
            seed: 0,
        }
    }
}

impl SolveSpec {
    /// The step solver these keys select (`lbfgs_memory` checked ≥ 1).
    /// The per-iteration projection and Newton's fallback for indefinite
    /// Hessians that `psd_projection` stands for.
    pub fn hessian_projection(&self) -> (PsdProjection, IndefiniteHessian) {
        let clamp = PsdProjection::Clamp(0.0);
        match self.psd_projection {
            HessianProjection::Never => (PsdProjection::None, IndefiniteHessian::Shift),
            HessianProjection::Always => (clamp, IndefiniteHessian::Shift),
            HessianProjection::WhenIndefinite => {
                (PsdProjection::None, IndefiniteHessian::Project(clamp))
            }
        }
    }

    /// How Newton solves for its step (`reuse_factor`, by default on for
    /// dynamic solves only).
    pub fn newton_solve(&self) -> NewtonSolve {
        if self.reuse_factor.unwrap_or(self.mode == SolveMode::Dynamic) {
            NewtonSolve::REUSE_FACTOR
        } else {
            NewtonSolve::Factor
        }
    }

    /// The minimiser `solver` and its settings stand for.
    pub fn step_solver(&self) -> shell_koiter::step_solver::StepSolver {
        match self.solver {
            SolverKind::Newton => shell_koiter::step_solver::StepSolver::Newton,
            SolverKind::Lbfgs => shell_koiter::step_solver::StepSolver::Lbfgs {
                memory: std::num::NonZeroUsize::new(self.lbfgs_memory.max(1)).expect("≥ 1"),
                max_iterations: self.lbfgs_max_iterations,
            },
        }
    }
}

/// How the shell is solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveMode {
    /// Minimise elastic plus gravitational energy.
    Static,
    /// Implicit Euler over `[time]`.
    Dynamic,
}

/// `[pins]`: vertices held where they start.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Pins {
    /// Vertex indices.
    #[serde(default)]
    pub vertices: Vec<usize>,
}

impl ShellScene {
    /// Makes file paths absolute.
    pub fn resolve_paths(&mut self, base: &Path) {
        self.mesh.resolve_paths(base);
        if let RestSpec::File { path } = &mut self.rest
            && path.is_relative()
        {
            *path = base.join(&*path);
        }
    }

    /// Range-checks every value.
    pub fn check(&self) -> Result<()> {
        self.mesh.check("mesh")?;
        check::positive("material.thickness", self.material.thickness)?;
        check::positive("material.young", self.material.young)?;
        check::in_half_open("material.poisson", self.material.poisson, 0.0, 0.5)?;
        check::positive("material.density", self.material.density)?;
        check::in_half_open(
            "material.viscosity",
            self.material.viscosity,
            0.0,
            f64::INFINITY,
        )?;
        match &self.rest {
            RestSpec::Mesh | RestSpec::File { .. } => {}
            RestSpec::UniformGrowth { scale } => check::positive("rest.scale", *scale)?,
            RestSpec::Cylinder {
                curvature,
                direction,
            } => {
                if !curvature.is_finite() {
                    bail!("key `rest.curvature` = {curvature}: must be finite");
                }
                let norm = (direction[0].powi(2) + direction[1].powi(2)).sqrt();
                if !(norm.is_finite() && norm > 0.0) {
                    bail!("key `rest.direction` = {direction:?}: must be a non-zero vector");
                }
            }
            RestSpec::Sphere { radius, .. } => check::positive("rest.radius", *radius)?,
            RestSpec::Radial { gaussian_curvature } => {
                if !gaussian_curvature.is_finite() {
                    bail!("key `rest.gaussian_curvature` = {gaussian_curvature}: must be finite");
                }
            }
        }
        let s = &self.solve;
        if !s.gravity.iter().all(|g| g.is_finite()) {
            bail!("key `solve.gravity` = {:?}: must be finite", s.gravity);
        }
        check::at_least("solve.max_iterations", s.max_iterations, 1)?;
        check::at_least("solve.lbfgs_memory", s.lbfgs_memory, 1)?;
        check::at_least("solve.lbfgs_max_iterations", s.lbfgs_max_iterations, 1)?;
        if let Some(g) = &self.ground {
            if !g.height.is_finite() {
                bail!("key `ground.height` = {}: must be finite", g.height);
            }
            let norm = g.normal.iter().map(|c| c * c).sum::<f64>().sqrt();
            if !(norm.is_finite() && norm > 0.0) {
                bail!(
                    "key `ground.normal` = {:?}: must be a non-zero vector",
                    g.normal
                );
            }
            check::positive("ground.stiffness", g.stiffness)?;
        }
        if let Some(c) = &self.self_contact {
            if let Some(d) = c.distance {
                check::positive("self_contact.distance", d)?;
            }
            if let Some(k) = c.stiffness {
                check::positive("self_contact.stiffness", k)?;
            }
        }
        check::positive("solve.gradient_tolerance", s.gradient_tolerance)?;
        check::in_half_open(
            "solve.step_relative_tolerance",
            s.step_relative_tolerance,
            0.0,
            1.0,
        )?;
        check::in_half_open("solve.rest_ramp_time", s.rest_ramp_time, 0.0, f64::INFINITY)?;
        if s.max_step_halvings > 30 {
            bail!(
                "key `solve.max_step_halvings` = {}: at most 30 (Δt / 2^30)",
                s.max_step_halvings
            );
        }
        if s.rest_ramp_time > 0.0 && s.mode == SolveMode::Static {
            bail!(
                "key `solve.rest_ramp_time` applies to dynamic solves; a static solve ramps with \
                 `solve.rest_ramp_steps`"
            );
        }
        if s.rest_ramp_steps > 0 && s.mode == SolveMode::Dynamic {
            bail!(
                "key `solve.rest_ramp_steps` applies to static solves; a dynamic solve ramps with \
                 `solve.rest_ramp_time`"
            );
        }
        if let Some(p) = s.perturbation {
            check::in_half_open("solve.perturbation", p, 0.0, 0.1)?;
        }
        if let Some(env) = &self.environment {
            if s.mode != SolveMode::Dynamic {
                bail!("an [environment] needs `solve.mode = \"dynamic\"`");
            }
            if s.rest_ramp_time > 0.0 || s.rest_ramp_steps > 0 {
                bail!(
                    "key `solve.rest_ramp_time` must be 0 with an [environment] \
                     (the environment drives the rest state)"
                );
            }
            env.check()?;
        }
        match (s.mode, &self.time) {
            (SolveMode::Dynamic, None) => {
                bail!("`solve.mode = \"dynamic\"` needs a [time] section with dt and duration")
            }
            (_, Some(time)) => time.check()?,
            (SolveMode::Static, None) => {}
        }
        Ok(())
    }

    /// Loads the rest mesh and checks the keys that refer to it.
    pub fn load_geometry(&self) -> Result<Geometry> {
        let mesh = self.mesh.load()?;
        if let Some(&v) = self
            .pins
            .vertices
            .iter()
            .find(|&&v| v >= mesh.num_vertices())
        {
            bail!(
                "key `pins.vertices` names vertex {v}, but the mesh has {} vertices",
                mesh.num_vertices()
            );
        }
        // The bending element of a face holds its three vertices and its
        // opposite vertices; an opposite vertex that is a vertex of the face
        // itself (two faces on the same three vertices) has no bending hinge.
        let opposite = mesh.topology().opposite_vertices();
        for (f, face) in mesh.faces().iter().enumerate() {
            if let Some(&v) = opposite[f].iter().flatten().find(|v| face.contains(v)) {
                bail!(
                    "face {f} of the mesh has its own vertex {v} opposite one of its edges (two \
                     faces on the same three vertices): the bending stencil is degenerate"
                );
            }
        }
        if let Some(env) = &self.environment {
            let (nv, nf) = (mesh.num_vertices(), mesh.num_faces());
            let regions = env
                .regions
                .iter()
                .enumerate()
                .map(|(i, r)| (format!("environment.regions[{i}].region"), &r.region));
            let sources = env.sources.iter().enumerate().filter_map(|(i, s)| match s {
                SourceSpec::Flux { region, .. } | SourceSpec::Exchange { region, .. } => {
                    Some((format!("environment.sources[{i}].region"), region))
                }
                SourceSpec::Heat { .. } => None,
            });
            for (key, region) in regions.chain(sources) {
                let (list, len, what) = match region {
                    RegionSpec::Faces { list } => (list, nf, "faces"),
                    RegionSpec::Vertices { list } => (list, nv, "vertices"),
                    _ => continue,
                };
                if let Some(&i) = list.iter().find(|&&i| i >= len) {
                    bail!("key `{key}.list` names index {i}, but the mesh has {len} {what}");
                }
            }
        }
        Ok(Geometry::Mesh(Box::new(mesh)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = r#"
[mesh]
type = "grid"
width = 1.0
height = 1.0
nx = 4
ny = 4

[material]
thickness = 0.01
young = 1e5
poisson = 0.3
density = 100.0
"#;

    fn parse(extra: &str) -> Result<ShellScene> {
        let scene: ShellScene = toml::from_str(&format!("{BASE}{extra}"))?;
        scene.check()?;
        Ok(scene)
    }

    #[test]
    fn self_contact_keys_parse_and_bad_ones_are_named() {
        assert!(parse("").unwrap().self_contact.is_none());
        let c = parse("[self_contact]\n").unwrap().self_contact.unwrap();
        assert_eq!((c.distance, c.stiffness), (None, None));
        let c = parse("[self_contact]\ndistance = 1e-3\nstiffness = 2.0\n")
            .unwrap()
            .self_contact
            .unwrap();
        assert_eq!((c.distance, c.stiffness), (Some(1e-3), Some(2.0)));
        let err = parse("[self_contact]\ndistance = -1.0\n").unwrap_err();
        assert!(err.to_string().contains("self_contact.distance"), "{err}");
        let err = parse("[self_contact]\nradius = 1.0\n").unwrap_err();
        assert!(err.to_string().contains("radius"), "{err}");
    }

    #[test]
    fn solver_ground_and_mass_keys_parse() {
        let scene = parse(
            "[solve]\nsolver = \"lbfgs\"\nlbfgs_memory = 7\n\
             [ground]\nheight = -0.5\nstiffness = 1e3\n",
        )
        .unwrap();
        assert_eq!(
            scene.solve.step_solver(),
            shell_koiter::step_solver::StepSolver::Lbfgs {
                memory: std::num::NonZeroUsize::new(7).unwrap(),
                max_iterations: 10_000,
            }
        );
        let ground = scene.ground.unwrap();
        assert_eq!((ground.height, ground.normal), (-0.5, [0.0, 0.0, 1.0]));
        let defaults = parse("").unwrap();
        assert_eq!(
            defaults.solve.step_solver(),
            shell_koiter::step_solver::StepSolver::Newton
        );
        assert!(defaults.ground.is_none());
    }

    #[test]
    fn factor_reuse_defaults_to_dynamic_solves() {
        use geom_common::newton::NewtonSolve;
        let time = "[time]\ndt = 1e-3\nduration = 1e-2\n";
        let solve = |extra: &str| parse(extra).unwrap().solve.newton_solve();
        assert_eq!(solve(""), NewtonSolve::Factor);
        assert_eq!(
            solve(&format!("[solve]\nmode = \"dynamic\"\n{time}")),
            NewtonSolve::REUSE_FACTOR
        );
        assert_eq!(
            solve(&format!(
                "[solve]\nmode = \"dynamic\"\nreuse_factor = false\n{time}"
            )),
            NewtonSolve::Factor
        );
        assert_eq!(
            solve("[solve]\nreuse_factor = true\n"),
            NewtonSolve::REUSE_FACTOR
        );
        let err = format!("{:#}", parse("[solve]\nreuse_factor = 1\n").unwrap_err());
        assert!(err.contains("reuse_factor"), "{err}");
    }

    #[test]
    fn bad_solver_and_ground_keys_name_the_key() {
        let err = |extra: &str| format!("{:#}", parse(extra).unwrap_err());
        assert!(err("[solve]\nsolver = \"cg\"\n").contains("unknown variant `cg`"));
        assert!(err("[solve]\nlbfgs_memory = 0\n").contains("solve.lbfgs_memory"));
        assert!(err("[ground]\nstiffness = 0.0\n").contains("ground.stiffness"));
        assert!(
            err("[ground]\nstiffness = 1.0\nnormal = [0.0, 0.0, 0.0]\n").contains("ground.normal")
        );
        assert!(err("[ground]\nheight = 1.0\n").contains("stiffness"));
    }

    #[test]
    fn the_sphere_rest_curvature_defaults_to_the_spheres_own() {
        let second_form = |extra: &str| {
            parse(&format!(
                "[rest]\ntype = \"sphere\"\nradius = 0.25\n{extra}"
            ))
            .map(|scene| match scene.rest {
                RestSpec::Sphere { second_form, .. } => second_form,
                other => panic!("not a sphere: {other:?}"),
            })
        };
        assert_eq!(second_form("").unwrap(), SphereSecondForm::Sphere);
        assert_eq!(
            second_form("second_form = \"flat\"").unwrap(),
            SphereSecondForm::Flat
        );
        let err = format!(
            "{:#}",
            second_form("second_form = \"cylinder\"").unwrap_err()
        );
        assert!(err.contains("unknown variant `cylinder`"), "{err}");
    }

    #[test]
    fn environment_memory_parses_and_rejects_unknown_values() {
        let env = |memory: &str| {
            parse(&format!(
                "[solve]\nmode = \"dynamic\"\n[time]\ndt = 0.01\nduration = 0.1\n\
                 [environment]\ndiffusion = 1e-9\n{memory}\n\
                 [environment.swelling]\nlaw = \"isotropic\"\nmu = -0.003\n"
            ))
        };
        let memory = |scene: ShellScene| scene.environment.unwrap().memory;
        use shell_koiter::environment::SwellingMemory;
        assert_eq!(memory(env("").unwrap()), SwellingMemory::Current);
        assert_eq!(
            memory(env("memory = \"peak\"").unwrap()),
            SwellingMemory::Peak
        );
        let err = format!("{:#}", env("memory = \"forever\"").unwrap_err());
        assert!(err.contains("unknown variant `forever`"), "{err}");
    }
}
