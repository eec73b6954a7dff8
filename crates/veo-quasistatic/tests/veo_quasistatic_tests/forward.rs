//! Forward equilibrium solves.

use geom_common::assembly::assemble_gradient;
use nalgebra::Vector3;
use veo_quasistatic::forward::flatten;
use veo_quasistatic::{ForwardOptions, HessianKind, Loads, Projection, Simulator};

use super::{clamped_block, end_forces, tight};

#[test]
fn equilibrium_balances_the_load_and_warm_starts_save_iterations() {
    let sim = Simulator::try_new(clamped_block(8, 3, 3, 1), tight()).unwrap();
    let lame = sim.object().lame().clone();
    let forces = end_forces(&sim, 0.0, -0.02);
    let loads = Loads {
        forces: &forces,
        targets: &[],
    };
    let mut y = sim.object().rest_positions().to_vec();
    let cold = sim.solve(&lame, &loads, 0, &mut y).unwrap();
    // Converged on the gradient, or stopped by the step test with the
    // gradient at its rounding floor: the Armijo test cannot resolve energy
    // decreases g²/(2k) below the line search's noise allowance
    // 16 ε_mach |E| ≈ 4e-16 (|E| ≈ 0.12), so with the softest stiffness
    // k ≈ 1e-2 of this bending block g stalls near √(2k · 4e-16) ≈ 3e-9
    // (the run stops between 1e-10 and 2e-9 depending on round-off).
    assert!(
        cold.gradient_norm <= cold.tolerance || (cold.stopped_on_step && cold.gradient_norm < 5e-9),
        "{cold:?}"
    );
    // The free end bends down; the clamped points did not move.
    let rest = sim.object().rest_positions();
    let tip = (0..rest.len())
        .max_by(|&a, &b| rest[a].x.total_cmp(&rest[b].x))
        .unwrap();
    assert!(
        y[tip].z - rest[tip].z < -0.05,
        "tip moved {}",
        y[tip].z - rest[tip].z
    );
    for (i, f) in sim.object().fixed().iter().enumerate() {
        if *f {
            assert_eq!(y[i], rest[i]);
        }
    }
    // Gradient of the exact energy vanishes at the solution (free DOFs).
    let resolved = sim.resolve_loads(&loads, 0).unwrap();
    let g = assemble_gradient(
        &sim.energy(&lame, &resolved, HessianKind::Exact),
        &flatten(&y),
    );
    let free: f64 = sim
        .pattern()
        .free_dofs()
        .iter()
        .map(|&d| g[d] * g[d])
        .sum::<f64>()
        .sqrt();
    assert!(free <= cold.gradient_norm * 1.0001 + 1e-15);
    // A nearby load from the previous solution converges faster.
    let forces2 = end_forces(&sim, 0.0, -0.021);
    let warm = sim
        .solve(
            &lame,
            &Loads {
                forces: &forces2,
                targets: &[],
            },
            1,
            &mut y,
        )
        .unwrap();
    assert!(
        warm.iterations < cold.iterations,
        "{} vs {}",
        warm.iterations,
        cold.iterations
    );
}

#[test]
fn small_loads_respond_linearly_and_gravity_acts_like_a_force() {
    let sim = Simulator::try_new(clamped_block(6, 3, 3, 2), tight()).unwrap();
    let lame = sim.object().lame().clone();
    let tip_displacement = |scale: f64| {
        let forces = end_forces(&sim, 0.0, -1e-4 * scale);
        let mut y = sim.object().rest_positions().to_vec();
        sim.solve(
            &lame,
            &Loads {
                forces: &forces,
                targets: &[],
            },
            0,
            &mut y,
        )
        .unwrap();
        let r = sim.object().rest_positions();
        y.iter()
            .zip(r)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max)
    };
    let (d1, d2) = (tip_displacement(1.0), tip_displacement(2.0));
    // Geometric non-linearity is O(d) relative: below 1 % at d ≈ 1e-3.
    assert!(d1 > 1e-5);
    assert!((d2 / d1 - 2.0).abs() < 2e-2, "ratio {}", d2 / d1);

    // Gravity ρ V g equals applying those forces by hand.
    let g = Vector3::new(0.0, -9.81, 0.0);
    let with_gravity = Simulator::try_new(
        sim.object().clone(),
        ForwardOptions {
            gravity: g,
            density: 1e-3,
            ..tight()
        },
    )
    .unwrap();
    let n = sim.object().len();
    let mut y1 = sim.object().rest_positions().to_vec();
    with_gravity
        .solve(
            &lame,
            &Loads {
                forces: &vec![Vector3::zeros(); n],
                targets: &[],
            },
            0,
            &mut y1,
        )
        .unwrap();
    let by_hand: Vec<Vector3<f64>> = sim
        .object()
        .volumes()
        .iter()
        .map(|v| g * (1e-3 * v))
        .collect();
    let mut y2 = sim.object().rest_positions().to_vec();
    sim.solve(
        &lame,
        &Loads {
            forces: &by_hand,
            targets: &[],
        },
        0,
        &mut y2,
    )
    .unwrap();
    let diff = y1
        .iter()
        .zip(&y2)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    let moved = y1
        .iter()
        .zip(sim.object().rest_positions())
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    // Both solves stop at a gradient of ~1e-10 of the load; the softest
    // modes turn that into ~1e-6 of the displacement.
    assert!(moved > 1e-4 && diff < 1e-5 * moved, "{diff} of {moved}");
}

#[test]
fn attraction_pulls_attached_points_to_their_targets() {
    let sim = Simulator::try_new(clamped_block(6, 3, 3, 3), tight()).unwrap();
    let lame = sim.object().lame().clone();
    let n = sim.object().len();
    let tip = n - 1;
    let target = sim.object().rest_positions()[tip] + Vector3::new(0.0, 0.3, 0.0);
    let mut y = sim.object().rest_positions().to_vec();
    sim.solve(
        &lame,
        &Loads {
            forces: &vec![Vector3::zeros(); n],
            targets: &[(tip, target)],
        },
        0,
        &mut y,
    )
    .unwrap();
    // α = 10⁴ against a stiffness of order μ h = 1: within 1e-3 of the target.
    assert!(
        (y[tip] - target).norm() < 1e-3,
        "{}",
        (y[tip] - target).norm()
    );
    assert!((y[tip] - target).norm() > 0.0);
}

#[test]
fn a_pushed_bar_rests_on_an_obstacle_plane() {
    use geom_common::sdf::Obstacle;
    use veo_quasistatic::Contact;
    let plane_z = -0.4;
    let contacts = vec![Contact {
        obstacle: Obstacle::plane(Vector3::new(0.0, 0.0, plane_z), Vector3::new(0.0, 0.0, 1.0))
            .unwrap(),
        stiffness: 1e4,
    }];
    let free = Simulator::try_new(clamped_block(8, 3, 3, 9), tight()).unwrap();
    let blocked = Simulator::try_new(
        free.object().clone(),
        ForwardOptions {
            contacts,
            ..tight()
        },
    )
    .unwrap();
    let lame = free.object().lame().clone();
    let forces = end_forces(&free, 0.0, -0.05);
    let loads = Loads {
        forces: &forces,
        targets: &[],
    };
    let lowest = |sim: &Simulator| {
        let mut y = sim.object().rest_positions().to_vec();
        sim.solve(&lame, &loads, 0, &mut y).unwrap();
        y.iter().map(|p| p.z).fold(f64::MAX, f64::min)
    };
    let (z_free, z_blocked) = (lowest(&free), lowest(&blocked));
    // Without the plane the tip sinks well below it; with it, penetration
    // is of order f / (α_c V) ≈ 0.05 / 1e4.
    assert!(z_free < plane_z - 0.2, "free tip at {z_free}");
    assert!(
        z_blocked > plane_z - 1e-2 && z_blocked < plane_z,
        "blocked tip at {z_blocked}"
    );
}

#[test]
fn one_simulator_with_moving_obstacles_and_ramped_gravity_matches_rebuilding_it() {
    use geom_common::sdf::Obstacle;
    use veo_quasistatic::Contact;
    let object = clamped_block(6, 3, 3, 21);
    let lame = object.lame().clone();
    let forces = vec![Vector3::zeros(); object.len()];
    let loads = Loads {
        forces: &forces,
        targets: &[],
    };
    // A sphere pressed down into the top of the free end, gravity along −z
    // ramped up, over four quasistatic steps.
    let sphere = Obstacle::sphere(Vector3::new(4.5, 1.0, 3.1), 1.0).unwrap();
    let options_at = |fraction: f64| ForwardOptions {
        gravity: Vector3::new(0.0, 0.0, -0.5) * fraction,
        density: 1.0,
        contacts: vec![Contact {
            obstacle: sphere.translated(Vector3::new(0.0, 0.0, -0.6) * fraction),
            stiffness: 1e3,
        }],
        ..tight()
    };
    let steps = 4;
    let mut reused = Simulator::try_new(object.clone(), options_at(0.0)).unwrap();
    let (mut y_reused, mut y_rebuilt) = (
        object.rest_positions().to_vec(),
        object.rest_positions().to_vec(),
    );
    let mut moved = 0.0f64;
    for step in 1..=steps {
        let fraction = step as f64 / steps as f64;
        let options = options_at(fraction);
        reused.set_gravity(options.gravity).unwrap();
        reused.set_contacts(options.contacts.clone()).unwrap();
        reused.solve(&lame, &loads, step, &mut y_reused).unwrap();
        let rebuilt = Simulator::try_new(object.clone(), options).unwrap();
        rebuilt.solve(&lame, &loads, step, &mut y_rebuilt).unwrap();
        let difference = y_reused
            .iter()
            .zip(&y_rebuilt)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        moved = y_reused
            .iter()
            .zip(object.rest_positions())
            .map(|(a, b)| (a - b).norm())
            .fold(moved, f64::max);
        // Same equations, same warm starts: equal to round-off.
        assert!(difference < 1e-12, "step {step}: differ by {difference:e}");
    }
    assert!(moved > 0.1, "vacuous: the loads moved the block by {moved}");
    // The setters validate like the constructor.
    assert!(
        reused
            .set_gravity(Vector3::new(f64::NAN, 0.0, 0.0))
            .is_err()
    );
    assert!(
        reused
            .set_contacts(vec![Contact {
                obstacle: sphere,
                stiffness: -1.0,
            }])
            .is_err()
    );
}

#[test]
fn a_free_object_set_on_a_plane_converges_without_the_shift_fallback() {
    use super::block;
    use geom_common::sdf::Obstacle;
    use veo_quasistatic::{Contact, ElasticObject, ObjectOptions};
    // An unattached block under gravity whose only support is the plane's
    // contact penalty: its horizontal translations have no stiffness at
    // all (and its turn about the vertical only the projection floor's).
    let points = block(4, 4, 4, 0.15, 21);
    let n = points.len();
    let lame = super::unit_lame(n);
    let object = ElasticObject::try_new(points, lame.clone(), &ObjectOptions::default()).unwrap();
    let lowest = |y: &[Vector3<f64>]| y.iter().map(|p| p.z).fold(f64::MAX, f64::min);
    // The plane starts above the lowest points, as in scenes/veo_drop_plane.toml.
    let plane_z = lowest(object.rest_positions()) + 0.05;
    let sim = Simulator::try_new(
        object,
        ForwardOptions {
            gravity: Vector3::new(0.0, 0.0, -0.02),
            density: 1.0,
            contacts: vec![Contact {
                obstacle: Obstacle::plane(
                    Vector3::new(0.0, 0.0, plane_z),
                    Vector3::new(0.0, 0.0, 1.0),
                )
                .unwrap(),
                stiffness: 1e3,
            }],
            ..ForwardOptions::default()
        },
    )
    .unwrap();
    let rest = sim.object().rest_positions().to_vec();
    let mut y = rest.clone();
    let forces = vec![Vector3::zeros(); n];
    let report = sim
        .solve(
            &lame,
            &Loads {
                forces: &forces,
                targets: &[],
            },
            0,
            &mut y,
        )
        .unwrap();
    // The Newton Hessian is positive definite as assembled: no diagonal
    // shift (which would also damp the physical modes), few iterations.
    assert_eq!(report.shifts_used, 0, "{report:?}");
    assert!(report.iterations <= 12, "{report:?}");
    // The free modes move by no more than the deformation: horizontal
    // displacements stay below the vertical ones (Poisson bulging only).
    let largest = |c: usize| {
        y.iter()
            .zip(&rest)
            .map(|(a, b)| (a - b)[c].abs())
            .fold(0.0, f64::max)
    };
    let sideways = largest(0).max(largest(1));
    assert!(sideways < largest(2), "{sideways} against {}", largest(2));
    // It rests on the plane: lowest point within the penalty's penetration.
    let z = lowest(&y);
    assert!(z < plane_z && z > plane_z - 0.05, "{z} against {plane_z}");
}

#[test]
fn projecting_only_indefinite_iterations_reaches_the_same_equilibrium_in_fewer_iterations() {
    // Five loads within ±0.1 % of each other. The iteration counts of one
    // load depend on round-off: whether the exact Hessian factors in an early
    // iteration turns on eigenvalues near zero (the rotation modes), and a
    // load changed by 1e-9 moved them from 21 / 7 to 15 / 11 (measured). So
    // the counts are summed over the loads.
    let (mut always_total, mut adaptive_total) = (0, 0);
    for scale in [1.0, 1.0 + 1e-9, 1.0 - 1e-9, 1.001, 0.999] {
        let solve = |projection| {
            // Exact Newton steps (each iteration factored), whose rates differ.
            let options = ForwardOptions {
                projection,
                reuse_factor: false,
                ..tight()
            };
            let sim = Simulator::try_new(clamped_block(8, 3, 3, 1), options).unwrap();
            let lame = sim.object().lame().clone();
            let forces = end_forces(&sim, 0.01 * scale, -0.02 * scale);
            let loads = Loads {
                forces: &forces,
                targets: &[],
            };
            let mut y = sim.object().rest_positions().to_vec();
            let report = sim.solve(&lame, &loads, 0, &mut y).unwrap();
            (report, y)
        };
        let (always, y_always) = solve(Projection::Always);
        let (adaptive, y_adaptive) = solve(Projection::WhenIndefinite);
        // Same equilibrium: both solves are converged to a relative 1e-10, so
        // their positions agree far below the tip's 5 cm deflection.
        let gap = y_always
            .iter()
            .zip(&y_adaptive)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        assert!(gap < 1e-6, "positions differ by {gap}");
        always_total += always.iterations;
        adaptive_total += adaptive.iterations;
    }
    // The projected Hessian in every iteration converges linearly near the
    // equilibrium; the exact one (definite there) quadratically. Measured 81
    // against 48 iterations in all (88 against 41 before the factorisation
    // was pre-permuted, the same round-off lottery); asserted: at most 2/3.
    assert!(
        3 * adaptive_total <= 2 * always_total,
        "{adaptive_total} vs {always_total}"
    );
}

#[test]
fn a_free_tall_block_set_on_a_plane_stays_upright_in_a_stable_equilibrium() {
    use geom_common::alignment::rigid_alignment;
    use geom_common::assembly::{Assembler, PsdProjection};
    use geom_common::sdf::Obstacle;
    use nalgebra::Rotation3;
    use veo_quasistatic::{Contact, ElasticObject, ObjectOptions};
    // A free 2 × 2 × 6 column (3 × 3 × 7 jittered points) with a flat base,
    // set down on a plane under gravity along −z: held only by the contact
    // penalty, like the bunny of scenes/veo_drop_plane.toml.
    let mut points = super::block(3, 3, 7, 0.15, 5);
    for p in points.iter_mut().filter(|p| p.z < 0.5) {
        p.z = 0.0;
    }
    let n = points.len();
    let lame = super::unit_lame(n);
    let object = ElasticObject::try_new(points, lame.clone(), &ObjectOptions::default()).unwrap();
    let plane_z = 0.05;
    let solve = |projection, start: &[Vector3<f64>]| {
        let options = ForwardOptions {
            gravity: Vector3::new(0.0, 0.0, -0.0075),
            density: 1.0,
            projection,
            contacts: vec![Contact {
                obstacle: Obstacle::plane(Vector3::new(0.0, 0.0, plane_z), Vector3::z()).unwrap(),
                stiffness: 1e3,
            }],
            ..ForwardOptions::default()
        };
        let sim = Simulator::try_new(object.clone(), options).unwrap();
        let forces = vec![Vector3::zeros(); n];
        let loads = Loads {
            forces: &forces,
            targets: &[],
        };
        let mut y = start.to_vec();
        let report = sim.solve(&lame, &loads, 0, &mut y).unwrap();
        (sim, report, y)
    };
    let rest = object.rest_positions().to_vec();
    let tilt = |y: &[Vector3<f64>]| {
        let up = rigid_alignment(&rest, y).rotation * Vector3::z();
        up.z.clamp(-1.0, 1.0).acos().to_degrees()
    };
    let (sim, adaptive, y) = solve(Projection::WhenIndefinite, &rest);
    let (_, always, y_always) = solve(Projection::Always, &rest);
    // Upright: the base is flat and the centre of mass above its middle.
    // The jittered cloud leans a little under its weight, more than in
    // proportion to the load as it nears self-weight buckling (Greenhill:
    // g ≈ 7.84 E I / (ρ A h³) ≈ 0.03 for this column, E = 2.5): measured
    // 0.04°, 0.23°, 0.37° and 1.8° at g = 0.001, 0.005, 0.0075 and 0.02.
    assert!(tilt(&y) < 1.0, "tilted by {}°", tilt(&y));
    // The same equilibrium either way, up to the free in-plane rigid motion:
    // compare shapes after rigid alignment.
    let fit = rigid_alignment(&y_always, &y);
    let gap = y_always
        .iter()
        .zip(&y)
        .map(|(a, b)| (fit.apply(a) - b).norm())
        .fold(0.0, f64::max);
    assert!(gap < 1e-5, "shapes differ by {gap}");
    // The damped exact Hessian converges quadratically, the projected one
    // linearly: measured 3 against 9 iterations; asserted at most half.
    assert!(
        2 * adaptive.iterations <= always.iterations,
        "{adaptive:?} vs {always:?}"
    );
    // Stable: the exact Hessian at the solution is positive definite but for
    // the three rigid motions that leave the energy unchanged (translations
    // along the plane, the turn about its normal).
    let forces = vec![Vector3::zeros(); n];
    let resolved = sim
        .resolve_loads(
            &Loads {
                forces: &forces,
                targets: &[],
            },
            0,
        )
        .unwrap();
    let energy = sim.energy(&lame, &resolved, HessianKind::Exact);
    let mut assembler = Assembler::new(sim.pattern().clone());
    let mut values = sim.pattern().new_values();
    assembler.hessian_into(&energy, &flatten(&y), PsdProjection::None, &mut values);
    let mut eigenvalues: Vec<f64> = sim
        .pattern()
        .to_dense(&values)
        .symmetric_eigenvalues()
        .iter()
        .copied()
        .collect();
    eigenvalues.sort_by(f64::total_cmp);
    let largest = eigenvalues[eigenvalues.len() - 1];
    assert!(
        eigenvalues[..3].iter().all(|l| l.abs() < 1e-8 * largest),
        "{:?}",
        &eigenvalues[..4]
    );
    // Measured: 6·10⁻¹¹ for the third, 0.016 for the fourth (the tilt).
    assert!(
        eigenvalues[3] > 1e6 * eigenvalues[2].abs(),
        "{:?}",
        &eigenvalues[..4]
    );
    // A 3° tilt about the base's edge direction comes back upright.
    let centre = y.iter().sum::<Vector3<f64>>() / n as f64;
    let turn = Rotation3::from_axis_angle(&Vector3::x_axis(), 3f64.to_radians());
    let tilted: Vec<_> = y.iter().map(|p| centre + turn * (p - centre)).collect();
    assert!(tilt(&tilted) > 2.5);
    let (_, _, back) = solve(Projection::WhenIndefinite, &tilted);
    assert!(
        (tilt(&back) - tilt(&y)).abs() < 0.05,
        "{}° against {}°",
        tilt(&back),
        tilt(&y)
    );
}
