//! Results do not depend on the number of rayon threads.

use geom_common::assembly::{Assembler, HessianPattern, PsdProjection};
use geom_common::generators;
use nalgebra::Vector3;
use shell_koiter::dynamics::{ShellOptions, ShellSimulation};
use shell_koiter::{KoiterShell, MidEdgeNormals, ShellRestState, StVK};

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// The unit icosphere (level 3, 642 vertices) with its interior jittered by
/// `seed`, and its own rest state: h = 0.02, E = 10⁴, ν = 0.3.
fn jittered_sphere(seed: u64) -> (geom_common::TriMesh, ShellRestState) {
    let mesh =
        generators::jitter_interior(&generators::icosphere(1.0, 3).unwrap(), 0.3, seed).unwrap();
    let rest = ShellRestState::from_rest_mesh(
        &mesh,
        MidEdgeNormals::AreaWeighted,
        0.02,
        StVK::new(1e4, 0.3),
    )
    .unwrap();
    (mesh, rest)
}

#[test]
fn assembly_and_time_steps_are_bitwise_identical_for_one_and_two_threads() {
    let (mesh, rest) = jittered_sphere(4);
    let x: Vec<f64> = mesh
        .positions()
        .iter()
        .flat_map(|p| [1.1 * p.x, p.y + 0.2 * p.x * p.z, 0.9 * p.z])
        .collect();
    let assemble = || {
        let energy = KoiterShell::new(&mesh, rest.clone(), MidEdgeNormals::AreaWeighted);
        let pattern = HessianPattern::new(&energy, x.len());
        let mut values = pattern.new_values();
        let mut grad = vec![0.0; x.len()];
        let mut assembler = Assembler::new(pattern);
        let e = assembler.value(&energy, &x);
        assembler.gradient_into(&energy, &x, &mut grad);
        assembler.hessian_into(&energy, &x, PsdProjection::None, &mut values);
        let (mut one_values, mut one_grad) = (values.clone(), grad.clone());
        let one = assembler.value_gradient_hessian_into(
            &energy,
            &x,
            PsdProjection::None,
            &mut one_grad,
            &mut one_values,
        );
        (
            e.to_bits(),
            one.to_bits(),
            one_grad.iter().map(|g| g.to_bits()).collect::<Vec<_>>(),
            one_values.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            grad.iter().map(|g| g.to_bits()).collect::<Vec<_>>(),
            values.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        )
    };
    assert_eq!(in_pool(1, assemble), in_pool(2, assemble));

    let steps = || {
        let options = ShellOptions {
            gravity: Vector3::new(0.0, 0.0, -9.81),
            damping_time: 1e-3,
            ..ShellOptions::default()
        };
        let energy = KoiterShell::new(&mesh, rest.clone(), MidEdgeNormals::AreaWeighted);
        let mut sim =
            ShellSimulation::try_new(mesh.clone(), energy, x.clone(), &[0, 1], options).unwrap();
        for _ in 0..3 {
            sim.step(1e-2).unwrap();
        }
        sim.positions()
            .iter()
            .map(|p| p.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(in_pool(1, steps), in_pool(2, steps));
}

#[test]
fn time_steps_reusing_the_factor_match_factoring_and_the_thread_count() {
    use geom_common::newton::{NewtonOptions, NewtonSolve};
    // A damped, jittered sphere falling from a squashed state, pinned at two
    // vertices: 642 vertices, enough fill that the factor is worth reusing.
    let (mesh, rest) = jittered_sphere(5);
    let x: Vec<f64> = mesh
        .positions()
        .iter()
        .flat_map(|p| [1.05 * p.x, p.y, 0.95 * p.z])
        .collect();
    let run = |solve| {
        let options = ShellOptions {
            gravity: Vector3::new(0.0, 0.0, -9.81),
            damping_time: 1e-3,
            newton: NewtonOptions {
                solve,
                ..NewtonOptions::default()
            },
            ..ShellOptions::default()
        };
        let energy = KoiterShell::new(&mesh, rest.clone(), MidEdgeNormals::AreaWeighted);
        let mut sim =
            ShellSimulation::try_new(mesh.clone(), energy, x.clone(), &[0, 1], options).unwrap();
        let (mut factorisations, mut cg) = (0, 0);
        for _ in 0..8 {
            let r = sim.step(2e-3).unwrap();
            factorisations += r.newton.factorisations;
            cg += r.newton.cg_iterations;
        }
        (sim.positions().to_vec(), factorisations, cg)
    };
    let (direct, direct_factorisations, _) = in_pool(2, || run(NewtonSolve::Factor));
    let (reused, factorisations, cg) = in_pool(1, || run(NewtonSolve::REUSE_FACTOR));
    assert!(
        cg > 0 && factorisations < direct_factorisations,
        "{factorisations} {cg}"
    );
    // Each step is solved to 10⁻⁶ of its starting gradient either way, so
    // the two trajectories agree to far below the displacement.
    let moved = direct
        .iter()
        .zip(&x)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    let diff = direct
        .iter()
        .zip(&reused)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(moved > 1e-3 && diff < 1e-4 * moved, "{diff:e} of {moved:e}");
    let bits = |v: &[f64]| v.iter().map(|p| p.to_bits()).collect::<Vec<_>>();
    let (two_threads, ..) = in_pool(2, || run(NewtonSolve::REUSE_FACTOR));
    assert_eq!(bits(&reused), bits(&two_threads));
}
