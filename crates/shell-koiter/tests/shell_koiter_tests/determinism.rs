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

#[test]
fn assembly_and_time_steps_are_bitwise_identical_for_one_and_two_threads() {
    let mesh =
        generators::jitter_interior(&generators::icosphere(1.0, 3).unwrap(), 0.3, 4).unwrap();
    let rest = ShellRestState::from_rest_mesh(
        &mesh,
        MidEdgeNormals::AreaWeighted,
        0.02,
        StVK::new(1e4, 0.3),
    )
    .unwrap();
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
