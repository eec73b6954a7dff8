//! Runs a `kind = "isometry"` scene (thesis chapter 3): samples the sheet,
//! builds the MLS isometry constraints (or an edge baseline), the quadratic
//! bending and the pins, steps in time with Fast Projections, and writes
//! `final.obj`.
//!
//! It records step 0 (the rest mesh and pins) and then every step's scalars
//! (projection iterations, violation, fallback, bending energy) with the mesh
//! every `--every` steps and at the last step. Ctrl-c ends the run after the
//! current step.

use std::path::Path;

use anyhow::{Context, Result};
use geom_common::laplacian::CotanLaplacian;
use geom_common::sdf::{Obstacle, SignedDistance};
use geom_common::{TriMesh, io};
use mls_isometry::constraints::{ConstraintSet, max_violation};
use mls_isometry::{
    EdgeConstraints, IsometryConstraints, NeighbourhoodRule, ProjectionOptions, QuadraticBending,
    Samples, Simulation, StepOptions, bending_modulus,
};
use nalgebra::Vector3;
use serde_json::json;

use super::shell::Solved;
use crate::progress::Progress;
use crate::recording::{Interrupt, MESH_PATH, Recording};
use crate::scene::IsometryScene;
use crate::scene::MeshSource;
use crate::scene::isometry::{ConstraintKind, Neighbourhood, RestCoordinatesFrom};

/// Logging path of the pinned samples.
const PINS_PATH: &str = "world/sheet/pinned";

/// Runs the scene on `mesh`, writing into `out` and logging into `recording`.
pub fn run(
    scene: &IsometryScene,
    mesh: TriMesh,
    out: &Path,
    recording: &mut Recording,
    interrupt: &Interrupt,
) -> Result<Solved> {
    let m = &scene.material;
    let rule = match scene.sheet.neighbourhood {
        Neighbourhood::Ring { k } => NeighbourhoodRule::MeshRing(k),
        Neighbourhood::Knn { k } => NeighbourhoodRule::KNearest(k),
        Neighbourhood::Radius { radius } => NeighbourhoodRule::Radius(radius),
    };
    let areal_density = m.density * m.thickness;
    let samples = match scene.sheet.rest {
        RestCoordinatesFrom::PlaneFit => Samples::from_mesh(&mesh, rule, areal_density)?,
        RestCoordinatesFrom::Pattern => Samples::from_garment(&mesh, rule, areal_density)?,
    };
    let mls = IsometryConstraints::new(samples.rest_coordinates(), samples.masses())?;
    let constraints: Box<dyn ConstraintSet> = match (scene.sheet.constraints, &scene.mesh) {
        (ConstraintKind::Mls, _) => Box::new(mls.clone()),
        (ConstraintKind::Edges, _) => Box::new(EdgeConstraints::from_mesh(&mesh)?),
        (ConstraintKind::WarpWeft, MeshSource::Grid { nx, ny, .. }) => {
            Box::new(EdgeConstraints::warp_weft(mesh.positions(), *nx, *ny)?)
        }
        (ConstraintKind::WarpWeft, _) => anyhow::bail!("warp_weft constraints need a grid mesh"),
    };
    let k = bending_modulus(m.young, m.thickness, m.poisson);
    let bending = QuadraticBending::new(k, &CotanLaplacian::new(&mesh), samples.areas())?;
    let p = &scene.projection;
    let options = StepOptions {
        dt: scene.time.dt,
        gravity: Vector3::from(scene.sheet.gravity),
        projection: ProjectionOptions {
            tolerance: p.tolerance,
            max_iterations: p.max_iterations,
            geometric_stiffness: p.geometric_stiffness,
            fallback: p.fallback,
            ..ProjectionOptions::default()
        },
    };
    let pins = &scene.sheet.pins;
    let mut sim = Simulation::new(
        samples.rest_positions().to_vec(),
        samples.masses().to_vec(),
        constraints,
        Some(bending),
        pins,
        options,
    )?;

    if !scene.sheet.obstacles.is_empty() {
        let mut obstacles: Vec<Box<dyn SignedDistance>> = Vec::new();
        for (i, spec) in scene.sheet.obstacles.iter().enumerate() {
            let o = Obstacle::try_from(spec.clone())
                .with_context(|| format!("sheet.obstacles[{i}]"))?;
            obstacles.push(Box::new(o));
        }
        // Penetration is measured relative to the mean rest edge length.
        let p = mesh.positions();
        let edges = mesh.topology().edges();
        let spacing = edges
            .iter()
            .map(|&[a, b]| (p[a] - p[b]).norm())
            .sum::<f64>()
            / edges.len() as f64;
        sim.set_obstacles(obstacles, spacing)?;
    }

    let flat =
        |x: &[Vector3<f64>]| -> Vec<f64> { x.iter().flat_map(|p| [p.x, p.y, p.z]).collect() };
    let recorder = recording.recorder();
    recorder.set_time(0, 0.0)?;
    recorder.log_mesh(MESH_PATH, &flat(sim.positions()), mesh.faces())?;
    recorder.log_marked(PINS_PATH, &flat(sim.positions()), pins)?;
    recording.flush(true)?;

    let steps = (scene.time.duration / scene.time.dt).round().max(1.0) as usize;
    let clock = std::time::Instant::now();
    let (mut iterations, mut max_iterations, mut fallbacks, mut done) = (0, 0, 0, 0);
    let mut interrupted = false;
    let progress = Progress::new(steps as u64);
    for step in 0..steps {
        let stats = sim
            .step()
            .with_context(|| format!("time step {step} (t = {:.6e} s)", sim.time()))?;
        let pr = stats.projection;
        iterations += pr.iterations;
        max_iterations = max_iterations.max(pr.iterations);
        fallbacks += usize::from(pr.fallback);
        done = step + 1;
        interrupted = interrupt.is_set();
        let recorder = recording.recorder();
        recorder.set_time(done as u64, sim.time())?;
        recorder.log_scalars(&[
            ("projection_iterations", pr.iterations as f64),
            ("violation", pr.violation),
            ("fallback", f64::from(u8::from(pr.fallback))),
            ("bending_energy", sim.bending_energy()),
            ("contacts", pr.contacts as f64),
        ])?;
        let frame = done == steps || interrupted || recording.is_frame(done as u64);
        if frame {
            recording
                .recorder()
                .log_mesh(MESH_PATH, &flat(sim.positions()), mesh.faces())?;
        }
        recording.flush(frame)?;
        progress.step(sim.time(), done as u64);
        if interrupted {
            break;
        }
    }
    progress.finish();
    let seconds = clock.elapsed().as_secs_f64();

    let x = sim.positions().to_vec();
    let mut shape = mesh.clone();
    shape.set_positions(x.clone())?;
    io::write_mesh(out.join("final.obj"), &shape)?;
    let rest = samples.rest_positions();
    let max_drop = x
        .iter()
        .zip(rest)
        .map(|(a, b)| b.z - a.z)
        .fold(f64::NEG_INFINITY, f64::max);
    let mut analysis = json!({
        "samples": samples.len(),
        "max_principal_strain": max_violation(&mls, &x).0,
        "max_drop": max_drop,
        "bending_modulus": k,
    });
    if let MeshSource::Grid { nx, ny, .. } = &scene.mesh {
        // Midpoints of the first row (y = 0) and the last row (y = height).
        let mid = |j: usize| {
            let row = j * (nx + 1);
            let (a, b) = (row + nx / 2, row + nx.div_ceil(2));
            (rest[a].z + rest[b].z - x[a].z - x[b].z) / 2.0
        };
        analysis["first_row_midpoint_sag"] = json!(mid(0));
        analysis["last_row_midpoint_sag"] = json!(mid(*ny));
    }
    Ok(Solved {
        result: json!({
            "solver": {
                "steps": steps,
                "steps_done": done,
                "dt": scene.time.dt,
                "simulated_time": sim.time(),
                "projection_iterations_total": iterations,
                "projection_iterations_mean": iterations as f64 / done.max(1) as f64,
                "projection_iterations_max": max_iterations,
                "fallbacks": fallbacks,
                "wall_time_per_step_seconds": seconds / done.max(1) as f64,
            },
            "analysis": analysis,
        }),
        interrupted,
    })
}
