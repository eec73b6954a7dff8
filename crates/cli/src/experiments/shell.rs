//! Runs a `kind = "shell"` scene: builds the rest state, solves statically or
//! dynamically, writes `rest.obj`, `rest_forms.json` and `final.obj`, and
//! measures the analytic benchmarks of
//! thesis §2.7.1 where the rest state has an exact solution.
//!
//! It records (see `docs/recordings.md`): step 0 is the initial state, with
//! the mesh and its pinned vertices; in dynamic mode step k is the state
//! after k time steps, with the per-step scalars every step and the mesh
//! (and its displacement field) every `--every` steps and at the last step;
//! in static mode step 1 is the equilibrium. Ctrl-c ends a dynamic run after
//! the current step.
//!
//! With an `[environment]`, every step diffuses moisture or heat and swells
//! the rest state first ([`environment`]); the run also records the field on
//! the mesh and its time series, and writes `environment.csv`.

pub mod environment;

use std::path::Path;

use anyhow::{Context, Result};
use geom_common::alignment::aligned_distances;
use geom_common::newton::NewtonOptions;
use geom_common::{TriMesh, contact, generators, io};
use nalgebra::{Vector2, Vector3};
use serde_json::{Value, json};
use shell_koiter::disk_to_sphere::DiskToSphereShape;
use shell_koiter::dynamics::{ShellOptions, ShellSimulation, StepReport};
use shell_koiter::environment::EnvironmentalShell;
use shell_koiter::ground::GroundPlane;
use shell_koiter::growth::{self, RadialMetric, RestForms, StereographicSphere};
use shell_koiter::self_contact::SelfContactOptions;
use shell_koiter::{KoiterShell, StVK};

use crate::progress::Progress;
use crate::recording::{Interrupt, MESH_PATH, Recording};
use crate::scene::MeshSource;
use crate::scene::ShellScene;
use crate::scene::shell::{RestSpec, SolveMode, SphereSecondForm};

/// Default symmetry-breaking amplitude for rest-flat shells, relative to the
/// mean edge length (thesis §2.5, "Symmetry-Breaking").
const FLAT_PERTURBATION: f64 = 1e-4;

/// Logging path of the pinned vertices.
const PINS_PATH: &str = "world/shell/pinned";

/// What a shell run returns to `dreb run`.
pub struct Solved {
    /// The report's `solver` and `analysis` sections.
    pub result: Value,
    /// Whether ctrl-c stopped it before the end.
    pub interrupted: bool,
}

/// Runs the scene on `mesh`, writing into `out` and logging into
/// `recording`; returns the report's `solver` and `analysis` sections.
pub fn run(
    scene: &ShellScene,
    mesh: TriMesh,
    out: &Path,
    recording: &mut Recording,
    interrupt: &Interrupt,
) -> Result<Solved> {
    let n = mesh.num_faces();
    let forms = rest_forms(scene, &mesh)?;
    let flat_rest = forms.b_bar().iter().all(|b| b.iter().all(|&x| x == 0.0));
    // The rest mesh and forms, so `dreb shell energy` can re-evaluate the run.
    io::write_mesh(out.join("rest.obj"), &mesh)?;
    forms.write_json(out.join("rest_forms.json"))?;
    let m = &scene.material;
    let env_fields = scene
        .environment
        .as_ref()
        .map(|spec| environment::face_fields(spec, m, &mesh));
    let (thickness, material) = match &env_fields {
        Some(f) => (f.thickness.clone(), f.material.clone()),
        None => (vec![m.thickness; n], vec![StVK::new(m.young, m.poisson); n]),
    };
    let operator = scene.shape_operator();
    let ramp = scene.solve.rest_ramp_time;
    let ramp_steps = scene.solve.rest_ramp_steps;
    let start_forms = if ramp > 0.0 || ramp_steps > 0 {
        Some((RestForms::no_growth_for(&mesh, operator)?, forms.clone()))
    } else {
        None
    };
    let how = scene.solve.rest_ramp;
    let ramped = |w: f64| -> shell_koiter::Result<shell_koiter::ShellRestState> {
        let (start, target) = start_forms.as_ref().expect("a ramp has start forms");
        start
            .interpolate(target, w.clamp(0.0, 1.0), how)?
            .into_rest_state(thickness.clone(), material.clone())
    };
    let reference = forms.clone();
    let rest = match &start_forms {
        Some((start, _)) => start.clone(),
        None => forms,
    }
    .into_rest_state(thickness.clone(), material.clone())?;
    let amplitude =
        scene
            .solve
            .perturbation
            .unwrap_or(if flat_rest { FLAT_PERTURBATION } else { 0.0 });
    let initial = generators::perturb_along_normals(&mesh, amplitude, scene.solve.seed);
    let (projection, indefinite) = scene.solve.hessian_projection();
    let self_contact = match &scene.self_contact {
        None => None,
        Some(spec) => {
            // With a ramp, the defaults hold for the start and the target.
            let mut defaults = SelfContactOptions::defaults_for(&rest);
            if start_forms.is_some() {
                let target = SelfContactOptions::defaults_for(
                    &reference
                        .clone()
                        .into_rest_state(thickness.clone(), material.clone())?,
                );
                defaults.distance = defaults.distance.min(target.distance);
                defaults.stiffness = defaults.stiffness.max(target.stiffness);
            }
            Some(SelfContactOptions {
                distance: spec.distance.unwrap_or(defaults.distance),
                stiffness: spec.stiffness.unwrap_or(defaults.stiffness),
            })
        }
    };
    let options = ShellOptions {
        density: m.density,
        gravity: Vector3::from(scene.solve.gravity),
        damping_time: m.viscosity / m.young,
        newton: NewtonOptions {
            max_iterations: scene.solve.max_iterations,
            gradient_tolerance: scene.solve.gradient_tolerance,
            indefinite,
            solve: scene.solve.newton_solve(),
            ..NewtonOptions::default()
        },
        step_relative_tolerance: scene.solve.step_relative_tolerance,
        projection,
        solver: scene.solve.step_solver(),
        ground: scene
            .ground
            .as_ref()
            .map(|g| GroundPlane::try_new(Vector3::from(g.normal), g.height, g.stiffness))
            .transpose()?,
        self_contact,
        max_step_halvings: scene.solve.max_step_halvings,
    };
    let energy = KoiterShell::with_shape_operator(&mesh, rest, operator)
        .with_bending_hessian(scene.solve.bending_hessian);
    let sim =
        ShellSimulation::try_new(mesh.clone(), energy, initial, &scene.pins.vertices, options)?;
    let mut driver = match (&scene.environment, &env_fields) {
        (Some(spec), Some(fields)) => Driver::Environment(
            Box::new(environment::build(spec, fields, sim, &mesh, reference)?),
            environment::EnvironmentLog::new(
                spec.quantity.name(),
                &mesh,
                fields.thickness.iter().sum::<f64>() / fields.thickness.len().max(1) as f64,
            ),
        ),
        _ => Driver::Plain(Box::new(sim)),
    };

    let rest_positions = mesh.flat_positions();
    let mut log = StateLogger {
        recording,
        mesh: &mesh,
        rest: &rest_positions,
    };
    log.initial(driver.sim().positions(), &scene.pins.vertices)?;
    if let Driver::Environment(shell, env_log) = &mut driver {
        log.environment(shell, env_log, true)?;
    }
    let mut interrupted = false;

    let clock = std::time::Instant::now();
    let solver = match (scene.solve.mode, &scene.time) {
        (SolveMode::Dynamic, Some(time)) => {
            let steps = (time.duration / time.dt).round().max(1.0) as usize;
            let mut iterations = Vec::with_capacity(steps);
            let (mut substeps, mut min_dt) = (0, time.dt);
            let (mut shifts, mut projections) = (0, 0);
            let (mut factorisations, mut cg_iterations) = (0, 0);
            let mut last = None;
            let mut done = 0;
            let mut closest = f64::INFINITY;
            let progress = Progress::new(steps as u64);
            for step in 0..steps {
                let stepped = match (&start_forms, &mut driver) {
                    (Some(_), Driver::Plain(sim)) => sim.step_with(time.dt, |sim, t| {
                        // Growth changes the mass with the rest area.
                        sim.set_rest_state(ramped(t / ramp)?, true);
                        Ok(())
                    }),
                    _ => driver.step(time.dt),
                };
                let r = match stepped {
                    Ok(r) => r,
                    Err(e) => {
                        // Keep the last good state: a failed step leaves the
                        // simulation where it was.
                        let last_good = out.join("last_good.obj");
                        write_shape(&mesh, driver.sim().positions(), &last_good)?;
                        if let Driver::Environment(_, env_log) = &driver {
                            env_log.write_csv(&out.join("environment.csv"))?;
                        }
                        return Err(anyhow::Error::new(e).context(format!(
                            "time step {step} (t = {:.6e} s); the state before it is in {}",
                            driver.sim().time(),
                            last_good.display()
                        )));
                    }
                };
                iterations.push(r.newton.iterations);
                shifts += r.newton.shifts_used;
                projections += r.newton.projections_used;
                factorisations += r.newton.factorisations;
                cg_iterations += r.newton.cg_iterations;
                substeps += r.substeps;
                min_dt = min_dt.min(r.min_dt);
                done = step + 1;
                interrupted = interrupt.is_set();
                let frame = done == steps || interrupted || log.recording.is_frame(done as u64);
                let sim = driver.sim();
                if let Some((_, d)) = sim
                    .self_contact()
                    .and_then(|c| c.closest_pair(sim.positions()))
                {
                    closest = closest.min(d);
                }
                log.step(done as u64, sim.time(), &r, frame.then(|| sim.positions()))?;
                if let Driver::Environment(shell, env_log) = &mut driver {
                    log.environment(shell, env_log, frame)?;
                }
                progress.step(driver.sim().time(), done as u64);
                last = Some(r);
                if interrupted {
                    break;
                }
            }
            progress.finish();
            let last = last.expect("at least one step");
            json!({
                "mode": "dynamic",
                "steps": steps,
                "steps_done": done,
                "dt": time.dt,
                "simulated_time": driver.sim().time(),
                "newton_iterations_total": iterations.iter().sum::<usize>(),
                "newton_iterations_max": iterations.iter().max(),
                "hessian_shifts_total": shifts,
                "hessian_projections_total": projections,
                "factorisations_total": factorisations,
                "cg_iterations_total": cg_iterations,
                "substeps": substeps,
                "min_dt": min_dt,
                "wall_time_per_step_seconds": clock.elapsed().as_secs_f64() / done.max(1) as f64,
                "closest_contact_distance": driver.sim().self_contact().map(|_| closest),
                "final": step_json(&last),
            })
        }
        _ => {
            let Driver::Plain(sim) = &mut driver else {
                unreachable!("scene checks allow [environment] in dynamic mode only")
            };
            // Continuation: static solves along the ramp, each from the last.
            let stages = ramp_steps.max(1);
            let mut iterations = 0;
            let mut r = None;
            for k in 1..=stages {
                if ramp_steps > 0 {
                    sim.set_rest_state(ramped(k as f64 / stages as f64)?, false);
                }
                let solved = sim
                    .solve_static()
                    .with_context(|| format!("static solve {k} of {stages}"))?;
                iterations += solved.newton.iterations;
                log.step(k as u64, sim.time(), &solved, Some(sim.positions()))?;
                r = Some(solved);
            }
            let r = r.expect("at least one static solve");
            json!({
                "mode": "static",
                "continuation_steps": ramp_steps,
                "newton_iterations_total": iterations,
                "wall_time_seconds": clock.elapsed().as_secs_f64(),
                "final": step_json(&r),
            })
        }
    };

    let deformed = write_shape(&mesh, driver.sim().positions(), &out.join("final.obj"))?;
    let analysis = match &driver {
        Driver::Environment(_, env_log) => {
            env_log.write_csv(&out.join("environment.csv"))?;
            json!({ "environment": env_log.summary() })
        }
        Driver::Plain(_) => analysis(scene, &mesh, &deformed),
    };
    let contact = driver.sim().self_contact().map(|c| {
        let x = driver.sim().positions();
        json!({
            "distance": c.activation(),
            "stiffness": c.stiffness(),
            "pairs": c.pairs().len(),
            "active_pairs": c.active_pairs(x),
            "closest_distance": c.closest_pair(x).map(|(_, d)| d),
            "pattern_rebuilds": driver.sim().contact_counts().pattern_rebuilds,
            "repeated_solves": driver.sim().contact_counts().repeated_solves,
        })
    });
    let crossings = contact::edge_face_crossings(
        deformed.faces(),
        deformed.topology().edges(),
        driver.sim().positions(),
    );
    Ok(Solved {
        result: json!({
            "solver": solver,
            "perturbation": amplitude,
            "analysis": analysis,
            "self_contact": contact,
            "edge_face_crossings": crossings.len(),
        }),
        interrupted,
    })
}

/// What advances the shell: the plain simulation, or one coupled to an
/// environment (with its time series).
enum Driver {
    Plain(Box<ShellSimulation>),
    Environment(Box<EnvironmentalShell>, environment::EnvironmentLog),
}

impl Driver {
    fn sim(&self) -> &ShellSimulation {
        match self {
            Driver::Plain(sim) => sim,
            Driver::Environment(shell, _) => shell.simulation(),
        }
    }

    fn step(&mut self, dt: f64) -> shell_koiter::Result<StepReport> {
        match self {
            Driver::Plain(sim) => sim.step(dt),
            Driver::Environment(shell, _) => shell.step(dt),
        }
    }
}

/// Logs the shell's states into the run's recording.
struct StateLogger<'a> {
    recording: &'a mut Recording,
    mesh: &'a TriMesh,
    rest: &'a [f64],
}

impl StateLogger<'_> {
    /// Step 0: the initial shape and the pinned vertices (which stay put).
    fn initial(&mut self, x: &[f64], pinned: &[usize]) -> Result<()> {
        self.recording.recorder().set_time(0, 0.0)?;
        self.shape(x)?;
        self.recording.recorder().log_marked(PINS_PATH, x, pinned)?;
        self.recording.flush(true)
    }

    /// Step `step` at time `t`: the scalars of `r`, and the shape `x` if
    /// given (then the files are flushed).
    fn step(&mut self, step: u64, t: f64, r: &StepReport, x: Option<&[f64]>) -> Result<()> {
        let recorder = self.recording.recorder();
        recorder.set_time(step, t)?;
        recorder.log_scalars(&[
            ("stretching_energy", r.stretching),
            ("bending_energy", r.bending),
            ("kinetic_energy", r.kinetic),
            ("newton_iterations", r.newton.iterations as f64),
            ("line_search_steps", r.newton.line_search_steps as f64),
            ("gradient_norm", r.newton.gradient_norm),
            ("hessian_shifts", r.newton.shifts_used as f64),
            ("hessian_projections", r.newton.projections_used as f64),
            ("substeps", r.substeps as f64),
        ])?;
        if let Some(x) = x {
            self.shape(x)?;
        }
        self.recording.flush(x.is_some())
    }

    /// The environment's scalars at the current time, and its fields on the
    /// mesh if `frame` (the mesh was just logged); flushed like a step.
    fn environment(
        &mut self,
        shell: &EnvironmentalShell,
        env_log: &mut environment::EnvironmentLog,
        frame: bool,
    ) -> Result<()> {
        let scalars = env_log.sample(shell)?;
        let named: Vec<(&str, f64)> = scalars.iter().map(|(k, v)| (k.as_str(), *v)).collect();
        let recorder = self.recording.recorder();
        recorder.log_scalars(&named)?;
        if frame {
            let (fields, range) = env_log.fields(shell);
            for (name, values) in &fields {
                recorder.log_scalar_field(MESH_PATH, name, values, range)?;
            }
        }
        self.recording.flush(frame)
    }

    /// The mesh at `x` coloured by its displacement from the rest mesh.
    fn shape(&mut self, x: &[f64]) -> Result<()> {
        let displacement: Vec<f64> = x
            .chunks_exact(3)
            .zip(self.rest.chunks_exact(3))
            .map(|(p, q)| {
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
            })
            .collect();
        let max = displacement.iter().copied().fold(0.0, f64::max);
        let recorder = self.recording.recorder();
        recorder.log_mesh(MESH_PATH, x, self.mesh.faces())?;
        recorder.log_scalar_field(MESH_PATH, "displacement", &displacement, [0.0, max])?;
        Ok(())
    }
}

fn step_json(r: &StepReport) -> Value {
    json!({
        "newton_iterations": r.newton.iterations,
        "gradient_norm": r.newton.gradient_norm,
        "line_search_steps": r.newton.line_search_steps,
        "shifts_used": r.newton.shifts_used,
        "projections_used": r.newton.projections_used,
        "stretching_energy": r.stretching,
        "bending_energy": r.bending,
        "kinetic_energy": r.kinetic,
    })
}

fn rest_forms(scene: &ShellScene, mesh: &TriMesh) -> Result<RestForms> {
    Ok(match &scene.rest {
        RestSpec::Mesh => RestForms::no_growth_for(mesh, scene.shape_operator())?,
        RestSpec::UniformGrowth { scale } => {
            growth::pullback(mesh, growth::uniform_growth_xy(*scale), growth::zero_xy)?
        }
        RestSpec::Cylinder {
            curvature,
            direction,
        } => growth::pullback(
            mesh,
            growth::identity_xy,
            growth::cylinder_curvature_xy(*curvature, Vector2::from(*direction)),
        )?,
        RestSpec::Sphere {
            radius,
            second_form,
        } => {
            let sphere = StereographicSphere { radius: *radius };
            match second_form {
                SphereSecondForm::Sphere => sphere.rest_forms(mesh)?,
                SphereSecondForm::Flat => sphere.metric_rest_forms(mesh)?,
            }
        }
        RestSpec::Radial { gaussian_curvature } => RadialMetric {
            gaussian_curvature: *gaussian_curvature,
        }
        .rest_forms(mesh)?,
        RestSpec::File { path } => RestForms::read_json(path, mesh.num_faces())?,
    })
}

/// Writes `mesh` at positions `x` to `path` and returns it.
fn write_shape(mesh: &TriMesh, x: &[f64], path: &Path) -> Result<TriMesh> {
    let mut shape = mesh.clone();
    shape.set_positions(to_points(x))?;
    io::write_mesh(path, &shape)?;
    Ok(shape)
}

fn to_points(x: &[f64]) -> Vec<Vector3<f64>> {
    x.chunks_exact(3)
        .map(|c| Vector3::new(c[0], c[1], c[2]))
        .collect()
}

/// The analytic benchmarks of thesis §2.7.1 that have an exact answer.
fn analysis(scene: &ShellScene, rest: &TriMesh, deformed: &TriMesh) -> Value {
    let x0 = rest.positions();
    match &scene.rest {
        RestSpec::UniformGrowth { scale } => {
            let exact: Vec<Vector3<f64>> = x0.iter().map(|p| p * *scale).collect();
            let (rms, max) = aligned_distances(deformed.positions(), &exact);
            json!({ "exact": "scaled square", "rms_distance": rms, "max_distance": max })
        }
        RestSpec::Cylinder {
            curvature,
            direction,
        } => {
            // The flat sheet rolled toward +z around an axis orthogonal to d
            // (b̄ = κ d dᵀ bends toward the +z normal).
            let d = Vector2::from(*direction).normalize();
            let u0 = x0.iter().map(|p| p.xy().dot(&d)).sum::<f64>() / x0.len() as f64;
            let (d3, w3) = (Vector3::new(d.x, d.y, 0.0), Vector3::new(-d.y, d.x, 0.0));
            let radius = 1.0 / curvature;
            let exact: Vec<Vector3<f64>> = x0
                .iter()
                .map(|p| {
                    let (u, w) = (p.xy().dot(&d) - u0, p.xy().dot(&Vector2::new(-d.y, d.x)));
                    let angle = curvature * u;
                    d3 * (radius * angle.sin())
                        + w3 * w
                        + Vector3::z() * (radius * (1.0 - angle.cos()))
                })
                .collect();
            let (rms, max) = aligned_distances(deformed.positions(), &exact);
            json!({ "exact": "cylinder", "radius": radius, "rms_distance": rms, "max_distance": max })
        }
        RestSpec::Sphere { radius, .. } => {
            // Interior (rest radius < ½ rim) against 1/R, and the rim against
            // the sphere fitted to the interior; bands follow a ring mesh.
            let bands = match &scene.mesh {
                MeshSource::Disk { rings, .. } => *rings,
                _ => 10,
            };
            let s = match DiskToSphereShape::measure(
                rest,
                deformed.positions(),
                scene.normals,
                bands,
            ) {
                Ok(s) => s,
                Err(e) => return json!({ "exact": "sphere", "error": e.to_string() }),
            };
            let band = |b: &shell_koiter::disk_to_sphere::Band| {
                json!({
                    "rest_radius": b.rest_radius,
                    "count": b.count,
                    "mean": b.value,
                    "radial_curvature": b.radial_curvature,
                    "circumferential_curvature": b.circumferential_curvature,
                })
            };
            json!({
                "exact": "sphere",
                "radius": radius,
                "interior_mean_curvature": s.interior_mean_curvature,
                "interior_mean_curvature_times_radius": s.interior_mean_curvature * radius,
                "interior_radial_curvature": s.interior_radial_curvature,
                "interior_circumferential_curvature": s.interior_circumferential_curvature,
                "interior_faces": s.interior_faces,
                "rim_mean_curvature": s.rim_mean_curvature,
                "rim_radial_curvature": s.rim_radial_curvature,
                "rim_circumferential_curvature": s.rim_circumferential_curvature,
                "rim_faces": s.rim_faces,
                "fitted_sphere_centre": s.sphere_centre.as_slice(),
                "fitted_sphere_radius": s.sphere_radius,
                "interior_rms_deviation": s.interior_rms_deviation,
                "rim_deviation": s.rim_deviation,
                "rim_deviation_range": s.rim_deviation_range,
                "vertex_bands_deviation": s.vertex_bands.iter().map(band).collect::<Vec<_>>(),
                "face_bands_curvature": s.face_bands.iter().map(band).collect::<Vec<_>>(),
            })
        }
        RestSpec::Radial { gaussian_curvature } => {
            let (mean, count) = interior_gaussian_curvature(deformed);
            json!({
                "exact": "constant Gaussian curvature",
                "gaussian_curvature": gaussian_curvature,
                "interior_gaussian_curvature": mean,
                "interior_vertices": count,
            })
        }
        RestSpec::Mesh | RestSpec::File { .. } => Value::Null,
    }
}

/// The mean angle-defect Gaussian curvature Σ(2π − Σθ) / Σ A/3 over the
/// vertices off the boundary and not next to it, and their number.
fn interior_gaussian_curvature(shape: &TriMesh) -> (f64, usize) {
    let topo = shape.topology();
    let x = shape.positions();
    let mut near_boundary = vec![false; shape.num_vertices()];
    for (e, &[a, b]) in topo.edges().iter().enumerate() {
        if topo.is_boundary_edge(e) {
            for v in [a, b] {
                near_boundary[v] = true;
                for &w in topo.vertex_neighbours(v) {
                    near_boundary[w] = true;
                }
            }
        }
    }
    let mut angle = vec![0.0; x.len()];
    let mut area = vec![0.0; x.len()];
    for (f, face) in shape.faces().iter().enumerate() {
        for c in 0..3 {
            let (v, p, q) = (face[c], face[(c + 1) % 3], face[(c + 2) % 3]);
            angle[v] += (x[p] - x[v]).angle(&(x[q] - x[v]));
            area[v] += shape.face_area(f) / 3.0;
        }
    }
    let (mut defect, mut total_area, mut count) = (0.0, 0.0, 0);
    for v in 0..x.len() {
        if !near_boundary[v] && area[v] > 0.0 {
            defect += std::f64::consts::TAU - angle[v];
            total_area += area[v];
            count += 1;
        }
    }
    (defect / total_area.max(f64::MIN_POSITIVE), count)
}
