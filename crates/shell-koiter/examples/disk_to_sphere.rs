//! The unit disk grown into the sphere of radius ¼ (thesis Fig. 2.2,
//! `scenes/disk_to_sphere.toml`), by static continuation or by damped
//! dynamics along the log-metric ramp, with the shape descriptors of
//! [`DiskToSphereShape`] (interior curvature, rim against the fitted sphere).
//!
//! `cargo run --release -p shell-koiter --example disk_to_sphere -- static
//! RINGS STAGES [GRADIENT_TOL]` or `… -- dynamic RINGS VISCOSITY DT DURATION HALVINGS
//! RAMP_TIME [SWITCH_TIME VISCOSITY_AFTER]` (a damping schedule: the
//! viscosity changes at SWITCH_TIME) prints one JSON line per stage or per 0.05 s of simulated time,
//! then the descriptors. A last argument `flat` prescribes the metric only
//! (b̄ = 0, [`StereographicSphere::metric_rest_forms`]) and starts from the
//! flat disk perturbed by 1e-4 of the mean edge length, as the scenes do.
//! Material and solver settings are the scene's (h = 0.01, E = 1e5,
//! ν = 0.3, ρ = 1000, ‖∇‖ < 1e-6, at most 300 Newton iterations), except
//! that every element Hessian is PSD-projected where the scene projects
//! only when the exact one is indefinite.

use std::time::Instant;

use geom_common::assembly::PsdProjection;
use geom_common::generators;
use geom_common::newton::NewtonOptions;
use nalgebra::Vector3;
use shell_koiter::disk_to_sphere::DiskToSphereShape;
use shell_koiter::dynamics::{ShellOptions, ShellSimulation};
use shell_koiter::growth::{RestForms, RestInterpolation, StereographicSphere};
use shell_koiter::{KoiterShell, MidEdgeNormals, StVK};

const NORMALS: MidEdgeNormals = MidEdgeNormals::AreaWeighted;
const YOUNG: f64 = 1e5;

fn arg<T: std::str::FromStr>(args: &[String], i: usize, name: &str) -> T {
    args.get(i)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("argument {i} ({name}) missing or invalid"))
}

fn main() -> shell_koiter::Result<()> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let flat = args.last().is_some_and(|a| a == "flat");
    if flat {
        args.pop();
    }
    let mode = args.first().map(String::as_str).unwrap_or("static");
    let rings: usize = arg(&args, 1, "RINGS");
    let mesh = generators::disk(1.0, rings)?;
    let n = mesh.num_faces();
    let start = RestForms::no_growth(&mesh, NORMALS)?;
    let sphere = StereographicSphere { radius: 0.25 };
    let target = if flat {
        sphere.metric_rest_forms(&mesh)?
    } else {
        sphere.rest_forms(&mesh)?
    };
    let rest_at = |w: f64| {
        start
            .interpolate(&target, w.clamp(0.0, 1.0), RestInterpolation::Log)?
            .into_rest_state(vec![0.01; n], vec![StVK::new(YOUNG, 0.3); n])
    };
    let mut options = ShellOptions {
        projection: PsdProjection::Clamp(0.0),
        newton: NewtonOptions {
            max_iterations: 300,
            gradient_tolerance: 1e-6,
            ..Default::default()
        },
        ..ShellOptions::default()
    };
    if mode == "static" && args.len() > 3 {
        options.newton.gradient_tolerance = arg(&args, 3, "GRADIENT_TOL");
    }
    if mode == "dynamic" {
        options.damping_time = arg::<f64>(&args, 2, "VISCOSITY") / YOUNG;
        options.max_step_halvings = arg(&args, 5, "HALVINGS");
    }
    let energy = KoiterShell::new(&mesh, rest_at(0.0)?, NORMALS);
    let initial = generators::perturb_along_normals(&mesh, if flat { 1e-4 } else { 0.0 }, 0);
    let mut sim = ShellSimulation::try_new(mesh.clone(), energy, initial, &[], options)?;
    let clock = Instant::now();
    let positions = |sim: &ShellSimulation| -> Vec<Vector3<f64>> {
        sim.positions()
            .chunks_exact(3)
            .map(|c| Vector3::new(c[0], c[1], c[2]))
            .collect()
    };
    let interior = |sim: &ShellSimulation| {
        DiskToSphereShape::measure(&mesh, &positions(sim), NORMALS, rings)
            .map(|s| s.interior_mean_curvature)
            .unwrap_or(f64::NAN)
    };
    let outcome = if mode == "dynamic" {
        let (dt, duration, ramp): (f64, f64, f64) = (
            arg(&args, 3, "DT"),
            arg(&args, 4, "DURATION"),
            arg(&args, 6, "RAMP_TIME"),
        );
        let switch: Option<(f64, f64)> = (args.len() > 8).then(|| {
            (
                arg(&args, 7, "SWITCH_TIME"),
                arg::<f64>(&args, 8, "VISCOSITY_AFTER") / YOUNG,
            )
        });
        let steps = (duration / dt).round() as usize;
        let every = ((0.05 / dt).round() as usize).max(1);
        let mut result = Ok(());
        for k in 1..=steps {
            if let Some((at, tau)) = switch
                && sim.time() >= at
            {
                sim.set_damping_time(tau)?;
            }
            let report = match sim.step_with(dt, |sim, t| {
                sim.set_rest_state(rest_at(t / ramp)?, true);
                Ok(())
            }) {
                Ok(r) => r,
                Err(e) => {
                    result = Err(e);
                    break;
                }
            };
            if k % every == 0 || report.newton.iterations > 50 {
                println!(
                    "{{\"t\": {:.4}, \"H\": {:.4}, \"kinetic\": {:.4e}, \"newton\": {}, \"substeps\": {}, \"wall_s\": {:.1}}}",
                    sim.time(),
                    interior(&sim),
                    report.kinetic,
                    report.newton.iterations,
                    report.substeps,
                    clock.elapsed().as_secs_f64()
                );
            }
        }
        result
    } else {
        let stages: usize = arg(&args, 2, "STAGES");
        let mut result = Ok(());
        for k in 1..=stages {
            sim.set_rest_state(rest_at(k as f64 / stages as f64)?, false);
            match sim.solve_static() {
                Ok(r) => println!(
                    "{{\"stage\": {k}, \"H\": {:.4}, \"newton\": {}, \"wall_s\": {:.1}}}",
                    interior(&sim),
                    r.newton.iterations,
                    clock.elapsed().as_secs_f64()
                ),
                Err(e) => {
                    result = Err(e);
                    break;
                }
            }
        }
        result
    };
    if let Err(e) = &outcome {
        println!(
            "{{\"stopped\": {:?}, \"t\": {}}}",
            e.to_string(),
            sim.time()
        );
    }
    let shape = DiskToSphereShape::measure(&mesh, &positions(&sim), NORMALS, rings)?;
    println!("{shape:#?}");
    Ok(())
}
