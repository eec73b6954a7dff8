//! The ground-plane penalty: derivatives, bad input, and a shell falling
//! onto it.

use geom_common::generators::{self, DiagonalPattern};
use geom_common::testing::{check_gradient, check_hessian};
use nalgebra::{DMatrix, DVector, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use shell_koiter::dynamics::{ShellOptions, ShellSimulation};
use shell_koiter::ground::GroundPlane;
use shell_koiter::{KoiterShell, MidEdgeNormals, ShellError, ShellRestState, StVK};

fn tilted() -> GroundPlane {
    GroundPlane::try_new(Vector3::new(0.3, -0.2, 2.0), 0.1, 50.0).unwrap()
}

#[test]
fn gradient_and_hessian_match_finite_differences() {
    let ground = tilted();
    let mut rng = Pcg64::seed_from_u64(7);
    let mut in_contact = 0;
    for seed in 0..20 {
        let x: Vec<f64> = (0..3).map(|_| rng.random_range(-0.5..0.5)).collect();
        // Away from the kink |c − n·x| = 0, where the Hessian jumps.
        let gap = ground.height() - ground.normal().dot(&Vector3::from_column_slice(&x));
        if gap.abs() < 0.05 {
            continue;
        }
        let grad = |x: &[f64]| {
            let mut g = vec![0.0; 3];
            ground.add_gradient(x, &mut g);
            g
        };
        if gap < 0.0 {
            // Above the plane: no force, no stiffness.
            assert_eq!((ground.value(&x), grad(&x)), (0.0, vec![0.0; 3]));
            continue;
        }
        in_contact += 1;
        check_gradient(|x| ground.value(x), grad, &x, seed).assert_ok(1e-6);
        let hess = |x: &[f64], d: &[f64]| {
            let mut h = DMatrix::zeros(3, 3);
            ground.add_hessian(x, &mut h.as_view_mut());
            (h * DVector::from_column_slice(d)).as_slice().to_vec()
        };
        check_hessian(grad, hess, &x, None, seed).assert_ok(1e-6);
    }
    assert!(in_contact >= 3, "only {in_contact} samples in contact");
}

#[test]
fn energy_is_zero_above_the_plane_and_quadratic_below() {
    let ground = GroundPlane::try_new(Vector3::new(0.0, 0.0, 3.0), -1.0, 8.0).unwrap();
    assert_eq!(ground.value(&[0.4, 2.0, -0.5]), 0.0);
    assert!((ground.value(&[0.4, 2.0, -1.25]) - 0.5 * 8.0 * 0.0625).abs() < 1e-15);
    assert!((ground.max_penetration(&[0.0, 0.0, 1.0, 5.0, 5.0, -1.5]) - 0.5).abs() < 1e-15);
}

#[test]
fn bad_parameters_are_named_errors() {
    let name = |r: Result<GroundPlane, ShellError>| match r {
        Err(ShellError::InvalidParameter { name, .. }) => name,
        other => panic!("expected InvalidParameter, got {other:?}"),
    };
    let z = Vector3::z();
    assert_eq!(
        name(GroundPlane::try_new(Vector3::zeros(), 0.0, 1.0)),
        "ground.normal"
    );
    assert_eq!(
        name(GroundPlane::try_new(z * f64::NAN, 0.0, 1.0)),
        "ground.normal"
    );
    assert_eq!(
        name(GroundPlane::try_new(z, f64::INFINITY, 1.0)),
        "ground.height"
    );
    assert_eq!(name(GroundPlane::try_new(z, 0.0, 0.0)), "ground.stiffness");
    assert_eq!(
        name(GroundPlane::try_new(z, 0.0, f64::NAN)),
        "ground.stiffness"
    );
}

/// A 0.2 m square plate (6 × 6 cells, h = 1 mm, E = 10⁶, ρ = 1000) held
/// `drop` above the ground z = 0 (stiffness k), under gravity.
fn falling_plate(drop: f64, stiffness: f64) -> ShellSimulation {
    let mesh = generators::grid(0.2, 0.2, 6, 6, DiagonalPattern::Fixed).unwrap();
    let rest = ShellRestState::from_rest_mesh(
        &mesh,
        MidEdgeNormals::AreaWeighted,
        1e-3,
        StVK::new(1e6, 0.3),
    )
    .unwrap();
    let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
    let options = ShellOptions {
        gravity: Vector3::new(0.0, 0.0, -9.81),
        damping_time: 1e-3,
        ground: Some(GroundPlane::try_new(Vector3::z(), 0.0, stiffness).unwrap()),
        ..ShellOptions::default()
    };
    let initial: Vec<f64> = mesh
        .positions()
        .iter()
        .flat_map(|p| [p.x, p.y, drop])
        .collect();
    ShellSimulation::try_new(mesh, energy, initial, &[], options).unwrap()
}

#[test]
fn a_falling_plate_comes_to_rest_on_the_ground() {
    let k = 1e3;
    let mut sim = falling_plate(0.05, k);
    let mut min_height = f64::INFINITY;
    for _ in 0..60 {
        sim.step(1e-2).unwrap();
        let z = sim
            .positions()
            .chunks_exact(3)
            .map(|p| p[2])
            .fold(f64::INFINITY, f64::min);
        min_height = min_height.min(z);
    }
    let g = 9.81;
    let heaviest = sim.masses().iter().fold(0.0f64, |m, &v| m.max(v));
    // At rest every vertex carries at most its weight plus what bending
    // passes on from its neighbours; the plate is flat, so the weight.
    let rest_penetration = heaviest * g / k;
    let ground = GroundPlane::try_new(Vector3::z(), 0.0, k).unwrap();
    let penetration = ground.max_penetration(sim.positions());
    assert!(penetration > 0.0, "the plate never touched the ground");
    assert!(
        penetration < 1.5 * rest_penetration,
        "penetration {penetration:e} against the static {rest_penetration:e}"
    );
    // It did not tunnel through on impact (1 m/s) either.
    assert!(
        min_height > -10.0 * rest_penetration,
        "lowest point {min_height:e}"
    );
    // At rest: the speed is far below the impact speed, and the contact
    // forces Σ k pᵢ carry the weight M g to 1 %.
    let speed = sim.velocities().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(speed < 1e-3, "still moving at {speed:e} m/s");
    let weight: f64 = sim.masses().iter().sum::<f64>() * g;
    let support: f64 = sim
        .positions()
        .chunks_exact(3)
        .map(|p| k * ground.penetration(p))
        .sum();
    assert!(
        (support - weight).abs() < 1e-2 * weight,
        "{support} vs {weight}"
    );
}

#[test]
fn the_static_support_balances_the_weight_exactly() {
    let k = 1e3;
    let mut sim = falling_plate(0.0, k);
    sim.solve_static().unwrap();
    let ground = GroundPlane::try_new(Vector3::z(), 0.0, k).unwrap();
    let weight: f64 = sim.masses().iter().sum::<f64>() * 9.81;
    let support: f64 = sim
        .positions()
        .chunks_exact(3)
        .map(|p| k * ground.penetration(p))
        .sum();
    // Elastic forces sum to zero (translation invariance), so the contact
    // forces equal the weight up to the gradient tolerance 10⁻⁸.
    assert!((support - weight).abs() < 1e-7, "{support} vs {weight}");
}
