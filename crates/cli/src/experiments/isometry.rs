//! Runs a `kind = "isometry"` scene (thesis chapter 3): samples the sheet,
//! builds the MLS isometry constraints (or an edge baseline), the quadratic
//! bending and the pins, steps in time with Fast Projections, and writes
//! `final.obj`.
//!
//! Pins come from `sheet.pins` and `sheet.pin_regions`, which may follow
//! `sheet.pin_motion`, and from `sheet.pin_groups`, each with its own
//! motion; obstacles may move at `sheet.obstacle_velocities`; a
//! `[substrate]` adds coupling constraints whose targets follow its
//! compression. `[relaxation]` damps the motion (mass-proportional, time
//! constant `damping_time`) and ends the run once no sample has moved
//! more than `rest_speed` × `rest_window` over the last `rest_window`
//! seconds.
//!
//! It records step 0 (the rest mesh and pins) and then every step's scalars
//! (projection iterations, violation, fallback, bending energy) with the mesh
//! every `--every` steps and at the last step. Ctrl-c ends the run after the
//! current step.

use std::path::Path;

use anyhow::{Context, Result};
use geom_common::meshless_laplacian::{MeshlessLaplacian, MeshlessOptions};
use geom_common::sdf::{Obstacle, SignedDistance};
use geom_common::tangent_plane::{RestCoordinates, plane_fit};
use geom_common::{TriMesh, io};
use mls_isometry::constraints::{ConstraintSet, max_violation};
use mls_isometry::samples::calibrated;
use mls_isometry::{
    CouplingConstraints, EdgeConstraints, IsometryConstraints, NeighbourhoodRule, PinMotion,
    ProjectionOptions, QuadraticBending, Samples, Simulation, StepOptions, bending_modulus,
};
use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use serde_json::json;

use super::shell::Solved;
use crate::progress::Progress;
use crate::recording::{Interrupt, MESH_PATH, Recording};
use crate::scene::IsometryScene;
use crate::scene::MeshSource;
use crate::scene::isometry::{
    ConstraintKind, LaplacianKind, Neighbourhood, PinMotionSpec, RestCoordinatesFrom, Substrate,
};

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
        Neighbourhood::Ring {
            k,
            boundary_k: None,
        } => NeighbourhoodRule::MeshRing(k),
        Neighbourhood::Ring {
            k,
            boundary_k: Some(boundary),
        } => NeighbourhoodRule::MeshRingBoundary {
            interior: k,
            boundary,
        },
        Neighbourhood::Knn { k } => NeighbourhoodRule::KNearest(k),
        Neighbourhood::Radius { radius } => NeighbourhoodRule::Radius(radius),
    };
    let areal_density = m.density * m.thickness;
    let samples = match (scene.sheet.rest, &scene.mesh) {
        (RestCoordinatesFrom::PlaneFit, _) => Samples::from_mesh(&mesh, rule, areal_density)?,
        (RestCoordinatesFrom::Pattern, source) => Samples::from_garment(&mesh, rule, areal_density)
            .with_context(|| match source {
                MeshSource::File { path } => format!("garment mesh {}", path.display()),
                _ => "the generated mesh".to_string(),
            })?,
    };
    // The plane fit, calibrated so that the initial mesh satisfies the
    // constraints exactly (a curved rest state has O(κ²h²) strain otherwise).
    let fitted = calibrated(
        &plane_fit(samples.rest_positions(), samples.neighbourhoods()).coordinates,
        samples.masses(),
        samples.rest_positions(),
    )?;
    let target = match scene.sheet.rest {
        RestCoordinatesFrom::PlaneFit => &fitted,
        RestCoordinatesFrom::Pattern => samples.rest_coordinates(),
    };
    let form = scene.sheet.isometry.form();
    let mls = IsometryConstraints::new(target, samples.masses())?.with_form(form);
    let ramp = scene.sheet.rest_ramp;
    let constraints: Box<dyn ConstraintSet> = match (scene.sheet.constraints, &scene.mesh) {
        (ConstraintKind::Mls, _) if ramp > 0.0 => {
            Box::new(IsometryConstraints::new(&fitted, samples.masses())?.with_form(form))
        }
        (ConstraintKind::Mls, _) => Box::new(mls.clone()),
        (ConstraintKind::Edges, _) => Box::new(EdgeConstraints::from_mesh(&mesh)?),
        (ConstraintKind::WarpWeft, MeshSource::Grid { nx, ny, .. }) => {
            Box::new(EdgeConstraints::warp_weft(mesh.positions(), *nx, *ny)?)
        }
        (ConstraintKind::WarpWeft, _) => anyhow::bail!("warp_weft constraints need a grid mesh"),
    };
    let k = bending_modulus(m.young, m.thickness, m.poisson);
    let bending = match scene.bending.laplacian {
        LaplacianKind::Cotan => QuadraticBending::interior(k, &mesh, samples.areas())?,
        LaplacianKind::Meshless => {
            let laplacian = MeshlessLaplacian::new(target, &MeshlessOptions::default())
                .context("key `bending.laplacian` = \"meshless\"")?;
            QuadraticBending::meshless_interior(k, &laplacian, samples.areas())?
        }
    };
    let p = &scene.projection;
    let options = StepOptions {
        dt: scene.time.dt,
        gravity: Vector3::from(scene.sheet.gravity),
        projection: ProjectionOptions {
            tolerance: p.tolerance,
            max_iterations: p.max_iterations,
            geometric_stiffness: p.geometric_stiffness,
            fallback: p.fallback,
            velocity_projection: p.velocity_projection,
            post_stabilisation: p.post_stabilisation,
            accept_stalled: p.accept_stalled,
            ..ProjectionOptions::default()
        },
        damping_time: scene.relaxation.damping_time,
    };
    let pinned = pinned_samples(scene, samples.rest_positions())?;
    let pins = &pinned.all;
    let mut sim = Simulation::new(
        samples.rest_positions().to_vec(),
        samples.masses().to_vec(),
        constraints,
        Some(bending),
        pins,
        options,
    )?;

    // Penetration, coupling offsets and perturbations are measured relative
    // to the mean rest edge length.
    let spacing = mesh.mean_edge_length();
    let obstacles = obstacles(&scene.sheet.obstacles, "sheet.obstacles")?;
    if !obstacles.is_empty() {
        let boxed = obstacles
            .iter()
            .map(|o| -> Box<dyn SignedDistance> { Box::new(o.clone()) })
            .collect();
        sim.set_obstacles(boxed, spacing)?;
        if !scene.sheet.obstacle_velocities.is_empty() {
            let v = scene.sheet.obstacle_velocities.iter();
            sim.set_obstacle_velocities(v.map(|&v| Vector3::from(v)).collect())?;
        }
    }
    if let Some(p) = &scene.sheet.perturbation {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(p.seed);
        let scale = p.amplitude * spacing;
        let x = sim
            .positions()
            .iter()
            .zip(sim.free())
            .map(|(x, &free)| {
                let d = Vector3::from_fn(|_, _| rng.random_range(-1.0..=1.0));
                if free { x + d * scale } else { *x }
            })
            .collect();
        sim.set_positions(x)?;
    }
    let ungrouped = scene
        .sheet
        .pin_motion
        .map(|m| (pinned.ungrouped.clone(), pin_motion(m)));
    let grouped = pinned
        .groups
        .iter()
        .zip(&scene.sheet.pin_groups)
        .filter_map(|(samples, group)| Some((samples.clone(), pin_motion(group.motion?))));
    sim.set_pin_motions(ungrouped.into_iter().chain(grouped).collect())?;
    let substrate = match &scene.substrate {
        Some(s) => {
            let (coupling, rest_targets, centre) =
                substrate_coupling(s, &samples, sim.positions(), spacing)?;
            sim.set_coupling(Some(coupling));
            Some((s, rest_targets, centre))
        }
        None => None,
    };
    let rest_heights: Vec<f64> = sim.positions().iter().map(|p| p.z).collect();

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
    let mut stalled = 0;
    // Factorisations and conjugate-gradient iterations of the
    // constraint-space systems, positions and velocities together.
    let (mut factorisations, mut solver_iterations) = (0, 0);
    // Factorisations of M + Δt² K̃ (geometric stiffness).
    let mut stiffness_factorisations = 0;
    let mut interrupted = false;
    let progress = Progress::new(steps as u64);
    let mut max_step_violation: f64 = 0.0;
    // Positions at each step of the last `rest_window` seconds, and when
    // every sample's mean speed over the window first fell below
    // `rest_speed`.
    let mut window: std::collections::VecDeque<(f64, Vec<Vector3<f64>>)> =
        std::collections::VecDeque::from([(0.0, sim.positions().to_vec())]);
    let mut at_rest: Option<f64> = None;
    // (t, largest speed, kinetic energy) every 0.1 s of simulated time.
    let mut history: Vec<[f64; 3]> = Vec::new();
    let every = (0.1 / scene.time.dt).round().max(1.0) as usize;
    for step in 0..steps {
        if let (Some((s, rest_targets, centre)), Some(coupling)) = (&substrate, sim.coupling_mut())
        {
            let t = (step + 1) as f64 * scene.time.dt;
            for (c, p) in rest_targets.iter().enumerate() {
                coupling.set_target(c, Vector3::from(s.displaced(*p, *centre, t)));
            }
        }
        let t = (step + 1) as f64 * scene.time.dt;
        if ramp > 0.0 && t - scene.time.dt < ramp {
            let blend = (t / ramp).min(1.0);
            let coordinates = fitted
                .all_coordinates()
                .iter()
                .zip(target.all_coordinates())
                .map(|(a, b)| a + (b - a) * blend)
                .collect();
            let rest = RestCoordinates::from_parts(samples.neighbourhoods(), coordinates);
            let blended = IsometryConstraints::new(&rest, samples.masses())
                .with_context(|| format!("rest coordinates at t = {t:.6e} s"))?
                .with_form(form);
            sim.set_constraints(Box::new(blended));
        }
        let stats = sim
            .step()
            .with_context(|| format!("time step {step} (t = {:.6e} s)", sim.time()))?;
        let pr = stats.projection;
        iterations += pr.iterations;
        max_iterations = max_iterations.max(pr.iterations);
        fallbacks += usize::from(pr.fallback);
        stalled += usize::from(!pr.converged);
        factorisations += pr.factorisations + stats.velocity.factorisations;
        solver_iterations += pr.solver_iterations + stats.velocity.solver_iterations;
        stiffness_factorisations += pr.stiffness_factorisations;
        max_step_violation = max_step_violation.max(pr.violation);
        done = step + 1;
        if done % every == 0 {
            history.push([
                sim.time(),
                max_speed(sim.velocities()),
                kinetic_energy(&sim),
            ]);
        }
        if let Some(limit) = scene.relaxation.rest_speed {
            let t = sim.time();
            let span = scene.relaxation.window();
            while window.len() > 1 && window[1].0 <= t - span + 0.5 * scene.time.dt {
                window.pop_front();
            }
            let (t0, x0) = &window[0];
            if t - t0 >= span - 0.5 * scene.time.dt
                && max_distance(sim.positions(), x0) < limit * (t - t0)
            {
                at_rest = Some(t);
            }
            window.push_back((t, sim.positions().to_vec()));
        }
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
        let last = done == steps || at_rest.is_some();
        let frame = last || interrupted || recording.is_frame(done as u64);
        if frame {
            recording
                .recorder()
                .log_mesh(MESH_PATH, &flat(sim.positions()), mesh.faces())?;
        }
        recording.flush(frame)?;
        progress.step(sim.time(), done as u64);
        if interrupted || at_rest.is_some() {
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
    let stretch = triangle_stretch_range(mesh.faces(), rest, &x);
    let fastest = (0..x.len()).max_by(|&a, &b| {
        let v = sim.velocities();
        v[a].norm_squared().total_cmp(&v[b].norm_squared())
    });
    let max_drop = x
        .iter()
        .zip(rest)
        .map(|(a, b)| b.z - a.z)
        .fold(f64::NEG_INFINITY, f64::max);
    let heights: Vec<f64> = x.iter().map(|p| p.z).collect();
    let penetration = obstacles
        .iter()
        .zip(sim.obstacle_offsets())
        .flat_map(|(o, offset)| {
            let o = o.translated(*offset);
            x.iter().map(move |p| -o.distance(p))
        })
        .fold(0.0, f64::max);
    let mut analysis = json!({
        "samples": samples.len(),
        "pinned_samples": pins.len(),
        "max_principal_strain": max_violation(&mls, &x).0,
        "max_step_violation": max_step_violation,
        "max_drop": max_drop,
        "mean_height_change": mean(&heights) - mean(&rest_heights),
        "initial_height_variance": variance(&rest_heights),
        "height_variance": variance(&heights),
        "max_penetration": penetration,
        "mean_edge_length": spacing,
        "obstacle_offsets": sim.obstacle_offsets().iter().map(|o| [o.x, o.y, o.z]).collect::<Vec<_>>(),
        "bending_modulus": k,
        "max_triangle_stretch": stretch.1,
        "max_triangle_compression": stretch.0,
        "max_speed": max_speed(sim.velocities()),
        "max_speed_rest_position": fastest.map(|a| [rest[a].x, rest[a].y, rest[a].z]),
        "kinetic_energy": kinetic_energy(&sim),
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
        // The free edge's midpoint against the straight line between its
        // corners: the sag of the hanging edge itself.
        let last = ny * (nx + 1);
        let chord = (x[last].z + x[last + nx].z) / 2.0;
        let midpoint = (x[last + nx / 2].z + x[last + nx.div_ceil(2)].z) / 2.0;
        analysis["last_row_midpoint_sag_below_corners"] = json!(chord - midpoint);
        let drop = |a: usize| rest[a].z - x[a].z;
        analysis["corner_drops"] = json!([drop(0), drop(*nx), drop(last), drop(last + nx)]);
    }
    if let Some(coupling) = sim.coupling_mut() {
        let c: &CouplingConstraints = coupling;
        let worst = (0..c.num_groups())
            .map(|g| c.violation(g, &x))
            .fold(0.0, f64::max);
        analysis["couplings"] = json!(c.num_groups());
        analysis["max_coupling_violation"] = json!(worst);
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
                "stalled_steps": stalled,
                "factorisations": factorisations,
                "solver_iterations": solver_iterations,
                "stiffness_factorisations": stiffness_factorisations,
                "wall_time_per_step_seconds": seconds / done.max(1) as f64,
            },
            "relaxation": {
                "damping_time": scene.relaxation.damping_time,
                "rest_speed": scene.relaxation.rest_speed,
                "rest_window": scene.relaxation.rest_speed.map(|_| scene.relaxation.window()),
                "at_rest": at_rest.is_some(),
                "rest_time": at_rest,
                "history_time_max_speed_kinetic_energy": history,
            },
            "analysis": analysis,
        }),
        interrupted,
    })
}

/// The pinned samples of a scene.
struct Pins {
    /// All of them, sorted and without repeats.
    all: Vec<usize>,
    /// `sheet.pins` and the samples inside a `sheet.pin_regions` shape.
    ungrouped: Vec<usize>,
    /// The samples inside each `sheet.pin_groups` region.
    groups: Vec<Vec<usize>>,
}

/// The pinned samples: `sheet.pins`, and those whose rest position lies
/// inside a `sheet.pin_regions` or `sheet.pin_groups` shape. A region that
/// contains no sample, and a sample of a group that is pinned otherwise
/// too, are errors naming the key.
fn pinned_samples(scene: &IsometryScene, rest: &[Vector3<f64>]) -> Result<Pins> {
    let inside = |region: &Obstacle, key: String| -> Result<Vec<usize>> {
        let samples: Vec<usize> = (0..rest.len())
            .filter(|&a| region.distance(&rest[a]) <= 0.0)
            .collect();
        if samples.is_empty() {
            anyhow::bail!("key `{key}` contains no sample");
        }
        Ok(samples)
    };
    let regions = obstacles(&scene.sheet.pin_regions, "sheet.pin_regions")?;
    let mut ungrouped = scene.sheet.pins.clone();
    for (r, region) in regions.iter().enumerate() {
        ungrouped.extend(inside(region, format!("sheet.pin_regions[{r}]"))?);
    }
    ungrouped.sort_unstable();
    ungrouped.dedup();
    let mut all = ungrouped.clone();
    let mut groups = Vec::new();
    for (g, group) in scene.sheet.pin_groups.iter().enumerate() {
        let key = format!("sheet.pin_groups[{g}].region");
        let region = Obstacle::try_from(group.region.clone()).with_context(|| key.clone())?;
        let samples = inside(&region, key.clone())?;
        if let Some(a) = samples.iter().find(|a| all.binary_search(a).is_ok()) {
            anyhow::bail!(
                "key `{key}` contains sample {a}, which `sheet.pins`, `sheet.pin_regions` or an \
                 earlier group pins too"
            );
        }
        all.extend(&samples);
        all.sort_unstable();
        groups.push(samples);
    }
    Ok(Pins {
        all,
        ungrouped,
        groups,
    })
}

/// The obstacles of `specs`; errors name `key[i]`.
fn obstacles(specs: &[geom_common::sdf::ObstacleSpec], key: &str) -> Result<Vec<Obstacle>> {
    specs
        .iter()
        .enumerate()
        .map(|(i, spec)| Obstacle::try_from(spec.clone()).with_context(|| format!("{key}[{i}]")))
        .collect()
}

fn pin_motion(spec: PinMotionSpec) -> PinMotion {
    match spec {
        PinMotionSpec::Translation { velocity, ramp } => PinMotion::Translation {
            velocity: velocity.into(),
            ramp,
        },
        PinMotionSpec::Rotation {
            centre,
            axis,
            angular_velocity,
            ramp,
        } => PinMotion::Rotation {
            centre: centre.into(),
            axis: axis.into(),
            angular_velocity,
            ramp,
        },
    }
}

/// Couplings at the samples nearest to a lattice of spacing
/// `substrate.spacing` over the sheet's rest bounding box: each holds the
/// mass-weighted average of the sample and its mesh neighbours where it is
/// at the start (`initial`, the perturbed positions). Returns the couplings,
/// their initial targets and the compression centre.
fn substrate_coupling(
    substrate: &Substrate,
    samples: &Samples,
    initial: &[Vector3<f64>],
    length_scale: f64,
) -> Result<(CouplingConstraints, Vec<[f64; 3]>, [f64; 2])> {
    let rest = samples.rest_positions();
    let mesh = samples.mesh().context("a substrate needs a sheet mesh")?;
    let (lo, hi) = rest.iter().fold(
        (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    );
    let centroid = rest.iter().sum::<Vector3<f64>>() / rest.len() as f64;
    let centre = substrate.centre.unwrap_or([centroid.x, centroid.y]);
    let h = substrate.spacing;
    let count = |a: f64, b: f64| ((b - a) / h).floor() as usize + 1;
    let mut chosen = Vec::new();
    for i in 0..count(lo.x, hi.x) {
        for j in 0..count(lo.y, hi.y) {
            let q = Vector2::new(lo.x + i as f64 * h, lo.y + j as f64 * h);
            let nearest = (0..rest.len())
                .min_by(|&a, &b| {
                    let da = (rest[a].xy() - q).norm_squared();
                    let db = (rest[b].xy() - q).norm_squared();
                    da.total_cmp(&db)
                })
                .context("the sheet has no samples")?;
            chosen.push(nearest);
        }
    }
    chosen.sort_unstable();
    chosen.dedup();
    let topology = mesh.topology();
    let masses = samples.masses();
    let nodes: Vec<Vec<usize>> = chosen
        .iter()
        .map(|&a| {
            std::iter::once(a)
                .chain(topology.vertex_neighbours(a).iter().copied())
                .collect()
        })
        .collect();
    let weights: Vec<Vec<f64>> = nodes
        .iter()
        .map(|ns| ns.iter().map(|&n| masses[n]).collect())
        .collect();
    let targets: Vec<Vector3<f64>> = nodes
        .iter()
        .zip(&weights)
        .map(|(ns, ws)| {
            let sum: f64 = ws.iter().sum();
            ns.iter()
                .zip(ws)
                .map(|(&n, &w)| initial[n] * w)
                .sum::<Vector3<f64>>()
                / sum
        })
        .collect();
    let rest_targets = targets.iter().map(|t| [t.x, t.y, t.z]).collect();
    let coupling = CouplingConstraints::new(rest.len(), nodes, weights, targets, length_scale)?;
    Ok((coupling, rest_targets, centre))
}

/// The largest sample speed.
fn max_speed(v: &[Vector3<f64>]) -> f64 {
    v.iter().map(|v| v.norm()).fold(0.0, f64::max)
}

/// The largest distance between corresponding samples of `a` and `b`.
fn max_distance(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max)
}

/// The smallest and largest principal stretch minus 1 over the triangles
/// of `faces` at `x` against `rest` (the square roots of the eigenvalues of
/// `G⁻¹ g`, with `G`, `g` the rest and current metrics of two edges).
fn triangle_stretch_range(
    faces: &[[usize; 3]],
    rest: &[Vector3<f64>],
    x: &[Vector3<f64>],
) -> (f64, f64) {
    let metric = |p: &[Vector3<f64>], [a, b, c]: [usize; 3]| {
        let (e1, e2) = (p[b] - p[a], p[c] - p[a]);
        nalgebra::Matrix2::new(e1.dot(&e1), e1.dot(&e2), e1.dot(&e2), e2.dot(&e2))
    };
    faces
        .iter()
        .filter_map(|&f| {
            let m = metric(rest, f).try_inverse()? * metric(x, f);
            // Eigenvalues of the 2 × 2 product: real and non-negative, as
            // it is similar to a symmetric positive semi-definite matrix.
            let (half_trace, det) = (0.5 * m.trace(), m.determinant());
            let root = (half_trace * half_trace - det).max(0.0).sqrt();
            let low = (half_trace - root).max(0.0).sqrt() - 1.0;
            let high = (half_trace + root).sqrt() - 1.0;
            Some((low, high))
        })
        .fold((0.0, 0.0), |(lo, hi), (l, h)| {
            (f64::min(lo, l), f64::max(hi, h))
        })
}

/// `½ Σ m |v|²`.
fn kinetic_energy(sim: &Simulation) -> f64 {
    sim.velocities()
        .iter()
        .zip(sim.masses())
        .map(|(v, m)| 0.5 * m * v.norm_squared())
        .sum()
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len().max(1) as f64
}

fn variance(values: &[f64]) -> f64 {
    let m = mean(values);
    values.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / values.len().max(1) as f64
}
