//! The drying paper annulus of thesis Fig. 2.11 (`scenes/annulus_drying.toml`)
//! for one thickness, isotropic or with the machine direction along x, with
//! the shape descriptors of docs/shell.md ("Annulus thickness study").
//!
//! `cargo run --release -p shell-koiter --example annulus_drying --
//! THICKNESS md|iso RINGS DT DURATION [lumped|consistent [STEP_TOL
//! [HALVINGS]]]` prints one JSON line (STEP_TOL: the step's relative
//! gradient tolerance, the scene's 1e-4 by default; HALVINGS: how often a
//! failed step may be halved, `solve.max_step_halvings`, 0 by default): the
//! peak |H| and its time, and at the peak and at the end the area-weighted
//! mean curvature H, mean principal curvatures κ₁ ≥ κ₂ (of a⁻¹b per face),
//! mean Gaussian curvature K, the z extent, and the alignment |cos| of the
//! larger principal direction with x on the flat rest sheet (1: bends along
//! x, 0: along y; 2/π ≈ 0.64 for directions spread evenly).
//! Material, diffusion, drying and solver settings are the scene's.

use std::time::Instant;

use geom_common::TriMesh;
use geom_common::assembly::PsdProjection;
use geom_common::generators;
use geom_common::newton::{IndefiniteHessian, NewtonOptions};
use nalgebra::{Matrix2, SymmetricEigen, Vector3};
use shell_koiter::diffusion::{Diffusion, Exchange, MassMatrix, Region, Side, Source, TimeWindow};
use shell_koiter::dynamics::{ShellOptions, ShellSimulation};
use shell_koiter::environment::{EnvironmentalShell, SwellingLaw};
use shell_koiter::growth::{MachineDirection, RestForms, fibre_directions_from_world};
use shell_koiter::rest_state::rest_forms_of;
use shell_koiter::{KoiterShell, MidEdgeNormals, StVK};

const NORMALS: MidEdgeNormals = MidEdgeNormals::AreaWeighted;

/// Shape descriptors of the current positions.
#[derive(Debug, Clone, Copy, Default)]
struct Shape {
    mean_curvature: f64,
    kappa_max: f64,
    kappa_min: f64,
    gaussian: f64,
    height: f64,
    x_alignment: f64,
}

fn shape(mesh: &TriMesh, x: &[f64]) -> Shape {
    let mut current = mesh.clone();
    current
        .set_positions(
            x.chunks_exact(3)
                .map(|c| Vector3::new(c[0], c[1], c[2]))
                .collect(),
        )
        .unwrap();
    let (a, b) = rest_forms_of(&current, NORMALS);
    let p = current.positions();
    let mut s = Shape::default();
    let (mut area_sum, mut align_weight) = (0.0, 0.0);
    for (f, face) in current.faces().iter().enumerate() {
        let (e1, e2) = (p[face[1]] - p[face[0]], p[face[2]] - p[face[0]]);
        let area = 0.5 * e1.cross(&e2).norm();
        // a⁻¹b is self-adjoint in the metric a: with a = LLᵀ, its eigenpairs
        // are those of L⁻¹ b L⁻ᵀ mapped back by L⁻ᵀ.
        let l = a[f].cholesky().unwrap().l();
        let l_inv = l.try_inverse().unwrap();
        let m: Matrix2<f64> = l_inv * b[f] * l_inv.transpose();
        let eig = SymmetricEigen::new(0.5 * (m + m.transpose()));
        let (i_max, i_min) = if eig.eigenvalues[0] >= eig.eigenvalues[1] {
            (0, 1)
        } else {
            (1, 0)
        };
        let (k1, k2) = (eig.eigenvalues[i_max], eig.eigenvalues[i_min]);
        s.mean_curvature += area * 0.5 * (k1 + k2);
        s.kappa_max += area * k1;
        s.kappa_min += area * k2;
        s.gaussian += area * k1 * k2;
        area_sum += area;
        // The direction of the larger |κ| on the flat rest sheet (the
        // material direction; barycentric u mapped by the rest edges).
        let big = if k1.abs() >= k2.abs() { i_max } else { i_min };
        let u = l_inv.transpose() * eig.eigenvectors.column(big);
        let r = mesh.positions();
        let (r1, r2) = (r[face[1]] - r[face[0]], r[face[2]] - r[face[0]]);
        let dir = (r1 * u[0] + r2 * u[1]).normalize();
        let w = area * k1.abs().max(k2.abs());
        s.x_alignment += w * dir.x.abs();
        align_weight += w;
    }
    s.mean_curvature /= area_sum;
    s.kappa_max /= area_sum;
    s.kappa_min /= area_sum;
    s.gaussian /= area_sum;
    s.x_alignment /= align_weight.max(f64::MIN_POSITIVE);
    let z = x.chunks_exact(3).map(|c| c[2]);
    s.height = z.clone().fold(f64::NEG_INFINITY, f64::max) - z.fold(f64::INFINITY, f64::min);
    s
}

fn json(s: &Shape) -> String {
    format!(
        "{{\"H\": {:.4}, \"kappa_max\": {:.4}, \"kappa_min\": {:.4}, \"K\": {:.4}, \"height_mm\": {:.3}, \"x_alignment\": {:.3}}}",
        s.mean_curvature,
        s.kappa_max,
        s.kappa_min,
        s.gaussian,
        1e3 * s.height,
        s.x_alignment
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let h: f64 = args[1].parse().expect("thickness");
    let machine_direction = args[2] == "md";
    let rings: usize = args[3].parse().expect("rings");
    let dt: f64 = args[4].parse().expect("dt");
    let duration: f64 = args[5].parse().expect("duration");
    let lumped = args.get(6).is_some_and(|a| a == "lumped");
    let step_tolerance: f64 = args.get(7).map_or(1e-4, |a| a.parse().expect("tolerance"));
    let halvings: usize = args.get(8).map_or(0, |a| a.parse().expect("halvings"));

    let mesh = generators::annulus(0.01, 0.02, rings).unwrap();
    let n = mesh.num_faces();
    let reference = RestForms::no_growth(&mesh, NORMALS).unwrap();
    let material = vec![StVK::new(2e9, 0.3); n];
    let thickness = vec![h; n];
    let rest = reference
        .clone()
        .into_rest_state(thickness.clone(), material.clone())
        .unwrap();
    // The scene's symmetry-breaking perturbation: 1e-4 mean edge lengths.
    let initial = generators::perturb_along_normals(&mesh, 1e-4, 0);
    let options = ShellOptions {
        density: 250.0,
        damping_time: 5e-13 / 2e9,
        newton: NewtonOptions {
            max_iterations: 100,
            gradient_tolerance: 1e-6,
            indefinite: IndefiniteHessian::Project(PsdProjection::Clamp(0.0)),
            ..NewtonOptions::default()
        },
        step_relative_tolerance: step_tolerance,
        max_step_halvings: halvings,
        ..ShellOptions::default()
    };
    let energy = KoiterShell::new(&mesh, rest, NORMALS);
    let sim = ShellSimulation::try_new(mesh.clone(), energy, initial, &[], options).unwrap();
    let mut diffusion = Diffusion::from_forms(&mesh, reference.a_bar(), &thickness, 3e-10).unwrap();
    if lumped {
        diffusion.set_mass_matrix(MassMatrix::Lumped);
    }
    let nv = mesh.num_vertices();
    diffusion
        .set_values(&vec![5.0; nv], &vec![5.0; nv])
        .unwrap();
    let law = if machine_direction {
        SwellingLaw::MachineDirection {
            coefficients: MachineDirection {
                mu: 0.0025,
                mu_perp: 0.001,
            },
            directions: fibre_directions_from_world(&mesh, |_| Vector3::x()).unwrap(),
        }
    } else {
        SwellingLaw::Linear { mu: 0.0025 }
    };
    let drying = vec![Source::Exchange(Exchange {
        side: Side::Top,
        region: Region::All,
        rate: 2e-5,
        ambient: 0.0,
        window: TimeWindow::ALWAYS,
    })];
    let mut shell = EnvironmentalShell::new(
        sim, diffusion, reference, law, thickness, material, drying, true,
    );
    shell.sync_rest_state().unwrap();

    let steps = (duration / dt).round() as usize;
    let start = Instant::now();
    let (mut peak, mut peak_time) = (Shape::default(), 0.0);
    let mut failure = String::new();
    let (mut iterations, mut max_substeps, mut min_dt) = (0, 1, dt);
    for _ in 0..steps {
        match shell.step(dt) {
            Ok(r) => {
                iterations += r.newton.iterations;
                max_substeps = max_substeps.max(r.substeps);
                min_dt = min_dt.min(r.min_dt);
            }
            Err(e) => {
                failure = format!("{e}");
                break;
            }
        }
        let s = shape(&mesh, shell.simulation().positions());
        if s.mean_curvature.abs() > peak.mean_curvature.abs() {
            (peak, peak_time) = (s, shell.simulation().time());
        }
    }
    let sim = shell.simulation();
    let end = shape(&mesh, sim.positions());
    let d = shell.diffusion();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "{{\"thickness\": {h}, \"machine_direction\": {machine_direction}, \"rings\": {rings}, \"vertices\": {nv}, \"dt\": {dt}, \"t_end\": {:.3}, \"failure\": {:?}, \"newton_iterations\": {iterations}, \"max_substeps\": {max_substeps}, \"min_dt\": {min_dt:e}, \"wall_s\": {:.1}, \"m_top\": {:.3}, \"m_bottom\": {:.3}, \"peak_time\": {peak_time:.3}, \"peak\": {}, \"end\": {}}}",
        sim.time(),
        failure,
        start.elapsed().as_secs_f64(),
        mean(d.top()),
        mean(d.bottom()),
        json(&peak),
        json(&end)
    );
}
