//! The assembled energy E = E_NH + E_W + E_A against finite differences;
//! rest state; rigid motions; the mixed derivative ∂²E/∂y∂θ.

use geom_common::assembly::{Assembler, HessianPattern, assemble_gradient};
use geom_common::testing::{check_energy_gradient, check_energy_hessian, random_direction};
use nalgebra::Vector3;
use veo_quasistatic::forward::{flatten, unflatten};
use veo_quasistatic::learning::mixed_contractions;
use veo_quasistatic::{HessianKind, LameField, Loads, Simulator};

use super::{clamped_block, end_forces, random_rotation, tight};

/// A perturbed state: rest positions plus a smooth bend and noise.
fn deformed(sim: &Simulator, seed: u64) -> Vec<Vector3<f64>> {
    let d = random_direction(3 * sim.object().len(), seed, None);
    sim.object()
        .rest_positions()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            p + Vector3::new(0.0, 0.0, 0.02 * p.x * p.x)
                + Vector3::new(d[3 * i], d[3 * i + 1], d[3 * i + 2]) * 0.3
        })
        .collect()
}

fn heterogeneous(n: usize) -> LameField {
    let mu = (0..n).map(|i| 0.5 + 0.01 * i as f64).collect();
    let lambda = (0..n).map(|i| 2.0 - 0.01 * i as f64).collect();
    LameField::try_new(mu, lambda).unwrap()
}

#[test]
fn energy_gradient_and_hessian_match_finite_differences() {
    let sim = Simulator::try_new(clamped_block(5, 3, 3, 1), tight()).unwrap();
    let n = sim.object().len();
    let forces = end_forces(&sim, 0.1, -0.05);
    let targets = [
        (n - 1, Vector3::new(4.5, 2.0, 2.5)),
        (n - 4, Vector3::new(4.0, 1.0, 1.5)),
    ];
    let loads = sim
        .resolve_loads(
            &Loads {
                forces: &forces,
                targets: &targets,
            },
            0,
        )
        .unwrap();
    let lame = heterogeneous(n);
    let energy = sim.energy(&lame, &loads, HessianKind::Exact);
    for seed in 0..3 {
        let x = flatten(&deformed(&sim, seed));
        // Non-polynomial energy summed over ~45 stencils: 1e-6 relative to
        // max(‖∇E‖, 1) is well below the h = 1e-2 truncation error.
        check_energy_gradient(&energy, sim.pattern(), &x, seed).assert_ok(1e-6);
        check_energy_hessian(&energy, sim.pattern(), &x, seed).assert_ok(1e-6);
    }
}

#[test]
fn rest_state_has_zero_energy_and_gradient() {
    let sim = Simulator::try_new(clamped_block(5, 3, 3, 2), tight()).unwrap();
    let n = sim.object().len();
    let loads = sim
        .resolve_loads(
            &Loads {
                forces: &vec![Vector3::zeros(); n],
                targets: &[],
            },
            0,
        )
        .unwrap();
    let lame = heterogeneous(n);
    let energy = sim.energy(&lame, &loads, HessianKind::Exact);
    let x = flatten(sim.object().rest_positions());
    let mut assembler = Assembler::new(sim.pattern().clone());
    assert!(assembler.value(&energy, &x).abs() < 1e-13);
    let g = assemble_gradient(&energy, &x);
    assert!(
        g.iter().all(|v| v.abs() < 1e-12),
        "max {:e}",
        g.iter().fold(0.0f64, |m, v| m.max(v.abs()))
    );
}

#[test]
fn elastic_energy_is_invariant_under_rigid_motions() {
    let sim = Simulator::try_new(clamped_block(5, 3, 3, 3), tight()).unwrap();
    let n = sim.object().len();
    let loads = sim
        .resolve_loads(
            &Loads {
                forces: &vec![Vector3::zeros(); n],
                targets: &[],
            },
            0,
        )
        .unwrap();
    let lame = heterogeneous(n);
    let energy = sim.energy(&lame, &loads, HessianKind::Exact);
    // Without fixed DOFs, so that all points may move.
    let pattern = HessianPattern::new(&energy, 3 * n);
    let mut assembler = Assembler::new(pattern);
    for seed in 0..3 {
        let y = deformed(&sim, seed + 10);
        let r = random_rotation(seed);
        let t = Vector3::new(1.0, -2.0, 0.5);
        let moved: Vec<Vector3<f64>> = y.iter().map(|p| r * p + t).collect();
        let (a, b) = (
            assembler.value(&energy, &flatten(&y)),
            assembler.value(&energy, &flatten(&moved)),
        );
        assert!(a > 1e-3);
        assert!((a - b).abs() < 1e-12 * a, "{a} vs {b}");
        // Rigidly moved rest state: zero energy and zero elastic forces.
        let rest: Vec<Vector3<f64>> = sim
            .object()
            .rest_positions()
            .iter()
            .map(|p| r * p + t)
            .collect();
        let x = flatten(&rest);
        assert!(assembler.value(&energy, &x).abs() < 1e-12);
        let mut g = vec![0.0; 3 * n];
        assembler.gradient_into(&energy, &x, &mut g);
        assert!(g.iter().all(|v| v.abs() < 1e-11));
    }
}

#[test]
fn mixed_derivative_matches_finite_differences_of_the_gradient() {
    let sim = Simulator::try_new(clamped_block(5, 3, 3, 4), tight()).unwrap();
    let n = sim.object().len();
    let forces = end_forces(&sim, 0.1, -0.05);
    let loads = sim
        .resolve_loads(
            &Loads {
                forces: &forces,
                targets: &[],
            },
            0,
        )
        .unwrap();
    let lame = heterogeneous(n);
    let y = deformed(&sim, 5);
    let x = flatten(&y);
    let a_flat = random_direction(3 * n, 6, None);
    let mut a = vec![Vector3::zeros(); n];
    unflatten(&a_flat, &mut a);
    let (d_mu, d_lambda) = mixed_contractions(&sim, &y, &a, None);
    let grad_dot_a = |lame: &LameField| -> f64 {
        let energy = sim.energy(lame, &loads, HessianKind::Exact);
        let g = assemble_gradient(&energy, &x);
        g.iter().zip(&a_flat).map(|(g, a)| g * a).sum()
    };
    let h = 1e-5;
    for i in [0, n / 2, n - 1] {
        for which in 0..2 {
            let perturbed = |s: f64| {
                let (mut mu, mut lambda) = (lame.mu().to_vec(), lame.lambda().to_vec());
                if which == 0 {
                    mu[i] += s
                } else {
                    lambda[i] += s
                }
                LameField::try_new(mu, lambda).unwrap()
            };
            let fd = (grad_dot_a(&perturbed(h)) - grad_dot_a(&perturbed(-h))) / (2.0 * h);
            let analytic = if which == 0 { d_mu[i] } else { d_lambda[i] };
            // ∇E is linear in (μᵢ, λᵢ): only rounding (~1e-10) remains.
            assert!(analytic.abs() > 1e-4, "vacuous check at point {i}");
            assert!(
                (fd - analytic).abs() < 1e-8 * analytic.abs().max(1.0),
                "point {i}: {fd} vs {analytic}"
            );
        }
    }
}

#[test]
fn contact_penalty_matches_finite_differences() {
    use geom_common::sdf::Obstacle;
    use veo_quasistatic::{Contact, ForwardOptions};
    // A sphere cutting into the free end, and a plane under the bar.
    let contacts = vec![
        Contact {
            obstacle: Obstacle::sphere(Vector3::new(4.0, 1.0, 2.8), 1.2).unwrap(),
            stiffness: 50.0,
        },
        Contact {
            obstacle: Obstacle::plane(Vector3::new(0.0, 0.0, 0.3), Vector3::new(0.0, 0.0, 1.0))
                .unwrap(),
            stiffness: 20.0,
        },
    ];
    let options = ForwardOptions {
        contacts,
        ..tight()
    };
    let sim = Simulator::try_new(clamped_block(5, 3, 3, 7), options).unwrap();
    let n = sim.object().len();
    let loads = sim
        .resolve_loads(
            &Loads {
                forces: &vec![Vector3::zeros(); n],
                targets: &[],
            },
            0,
        )
        .unwrap();
    let lame = heterogeneous(n);
    let energy = sim.energy(&lame, &loads, HessianKind::Exact);
    let x = flatten(&deformed(&sim, 8));
    let penetrating = sim
        .object()
        .rest_positions()
        .iter()
        .filter(|p| p.z < 0.3)
        .count();
    assert!(penetrating > 0);
    // Piecewise smooth (the penalty switches on at d = 0); the random state
    // keeps every point away from d = 0 by more than the largest step.
    check_energy_gradient(&energy, sim.pattern(), &x, 9).assert_ok(1e-6);
    check_energy_hessian(&energy, sim.pattern(), &x, 9).assert_ok(1e-6);
}
