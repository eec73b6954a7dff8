//! Projection and time stepping: momentum, pins, DOF counts.

use geom_common::laplacian::CotanLaplacian;
use mls_isometry::constraints::{ConstraintSet, dense_jacobian};
use mls_isometry::{
    CouplingConstraints, EdgeConstraints, ProjectionOptions, Projector, QuadraticBending,
    Simulation, StepOptions, bending_modulus,
};
use nalgebra::Vector3;

use super::*;

fn momentum(x: &[Vector3<f64>], m: &[f64]) -> Vector3<f64> {
    x.iter().zip(m).map(|(p, &w)| p * w).sum()
}

#[test]
fn one_projection_conserves_linear_momentum() {
    // No pins, no gravity: every constraint is translation invariant, so
    // Σ m Δx = −Δt² Σ_a (Jᵀδλ)_a = 0 (to round-off, 1e-12 relative), with or
    // without the compliance shift, and with the geometric stiffness (whose
    // steps keep Σ m (x − x₀) = 0 because it maps translations to zero).
    let mesh = sheet(1.0, 6, 0.3, 2);
    let (samples, c) = mls(&mesh, 1);
    let m = samples.masses();
    let start = perturbed(&onto_cylinder(samples.rest_positions(), 0.6), 0.01, 4);
    let total: f64 = m.iter().sum();
    for (regularisation, geometric_stiffness) in [(0.0, false), (1e-6, false), (0.0, true)] {
        let mut p = Projector::new();
        let options = ProjectionOptions {
            tolerance: 1e-3,
            fallback: false,
            regularisation,
            geometric_stiffness,
            ..Default::default()
        };
        // The second projection starts from the same state with the last
        // factor of the first, which it tries as a preconditioner first.
        for _ in 0..2 {
            let mut x = start.clone();
            let stats = p
                .project(&[&c], &mut x, m, &vec![true; m.len()], 1e-3, &options, 0)
                .unwrap();
            assert!(
                stats.iterations >= 1 && stats.violation < stats.initial_violation,
                "{stats:?}"
            );
            assert_eq!(stats.stiffness_factorisations > 0, geometric_stiffness);
            let moved: f64 = x
                .iter()
                .zip(&start)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            let drift = (momentum(&x, m) - momentum(&start, m)).norm();
            assert!(
                drift < 1e-12 * total * moved.max(1.0),
                "ε = {regularisation}: drift {drift:e}"
            );
        }
    }
}

#[test]
fn projections_with_geometric_stiffness_do_not_depend_on_the_thread_count() {
    // The stiffness assembly, its factorisation and the conjugate gradients
    // on J M̃⁻¹ Jᵀ: bitwise equal positions with one and with three threads.
    let mesh = sheet(1.0, 8, 0.3, 2);
    let (samples, c) = mls(&mesh, 1);
    let m = samples.masses();
    let start = perturbed(&onto_cylinder(samples.rest_positions(), 0.6), 0.01, 4);
    let options = ProjectionOptions {
        tolerance: 1e-3,
        fallback: false,
        geometric_stiffness: true,
        ..Default::default()
    };
    let run = |threads: usize| {
        geom_common::testing::with_threads(threads, || {
            let mut x = start.clone();
            let stats = Projector::new()
                .project(&[&c], &mut x, m, &vec![true; m.len()], 1e-3, &options, 0)
                .unwrap();
            (x, stats.stiffness_factorisations)
        })
    };
    let (one, factorisations) = run(1);
    assert!(factorisations > 0);
    assert_eq!(one, run(3).0);
}

#[test]
fn pins_and_couplings_hold() {
    // A sheet with one pinned corner and a coupling holding the average of
    // the opposite corner's cell at a moving target.
    let cells = 6;
    let mesh = sheet(0.5, cells, 0.2, 5);
    let (samples, c) = mls(&mesh, 2);
    let n = samples.len();
    let corner = n - 1;
    let nodes = vec![vec![corner, corner - 1, corner - cells - 1]];
    let start = nodes[0]
        .iter()
        .map(|&a| samples.rest_positions()[a])
        .sum::<Vector3<f64>>()
        / 3.0;
    let coupling =
        CouplingConstraints::new(n, nodes, vec![vec![1.0, 1.0, 1.0]], vec![start], 0.05).unwrap();
    let bending = QuadraticBending::new(
        bending_modulus(1e6, 1e-3, 0.3),
        &CotanLaplacian::new(&mesh),
        samples.areas(),
    )
    .unwrap();
    let mut sim = Simulation::new(
        samples.rest_positions().to_vec(),
        samples.masses().to_vec(),
        Box::new(c),
        Some(bending),
        &[0],
        StepOptions::default(),
    )
    .unwrap();
    sim.set_coupling(Some(coupling));
    for s in 0..100 {
        let target = start + Vector3::new(0.0, 0.0, 0.03 * (s as f64 / 100.0));
        sim.coupling_mut().unwrap().set_target(0, target);
        let stats = sim.step().unwrap();
        assert!(stats.projection.converged);
    }
    let coupling = sim.coupling_mut().unwrap().clone();
    let x = sim.positions();
    assert_eq!(x[0], samples.rest_positions()[0]);
    let residual = (coupling.average(0, x) - coupling.target(0)).norm() / 0.05;
    assert!(residual <= 1e-2, "{residual}");
}

/// `dim null(J) − 6` by SVD, singular values below 1e-9 σ_max counted as 0.
fn free_modes(set: &dyn ConstraintSet, y: &[Vector3<f64>]) -> usize {
    let j = dense_jacobian(set, y);
    let svd = j.clone().svd(false, false);
    let max = svd.singular_values.max();
    let rank = svd
        .singular_values
        .iter()
        .filter(|&&s| s > 1e-9 * max)
        .count();
    3 * y.len() - rank - 6
}

#[test]
fn dof_count_is_about_n_for_mls_and_the_boundary_for_edges() {
    // At a generic curved state (a cylinder wrap of an irregular sheet plus
    // noise), MLS leaves ≈ N free modes (2N constraints on 3N DOFs), per-edge
    // constraints about as many as there are boundary vertices (|E| = 3N −
    // B − 3).
    let mesh = sheet(1.0, 6, 0.3, 6);
    let n = mesh.num_vertices();
    let boundary = mesh.topology().boundary_loops()[0].len();
    let (samples, c) = mls(&mesh, 1);
    let y = perturbed(&onto_cylinder(samples.rest_positions(), 0.7), 0.02, 3);
    let e = EdgeConstraints::from_mesh(&mesh).unwrap();
    let mls_modes = free_modes(&c, &y);
    let edge_modes = free_modes(&e, &y);
    assert!(
        mls_modes + 6 >= n && mls_modes <= n + 6,
        "{mls_modes} vs N = {n}"
    );
    assert!(
        edge_modes + 6 >= boundary && edge_modes <= boundary + 6,
        "{edge_modes} vs boundary = {boundary}"
    );
}

#[test]
fn sheet_falls_onto_a_sphere_and_stays_outside() {
    // A free sheet dropped on a ball of radius 0.15 below its centre: after
    // 0.25 s no sample is inside by more than the tolerance times the
    // contact length scale, and the sample above the ball's top has landed
    // (within 1 cm; it bounces a little, nothing is damped).
    use geom_common::sdf::{Obstacle, SignedDistance};
    let mesh = sheet(0.5, 8, 0.2, 3);
    let (samples, c) = mls(&mesh, 2);
    let bending = QuadraticBending::new(
        bending_modulus(1e6, 1e-3, 0.3),
        &CotanLaplacian::new(&mesh),
        samples.areas(),
    )
    .unwrap();
    let mut sim = Simulation::new(
        samples.rest_positions().to_vec(),
        samples.masses().to_vec(),
        Box::new(c),
        Some(bending),
        &[],
        StepOptions::default(),
    )
    .unwrap();
    let ball = Obstacle::sphere(Vector3::new(0.25, 0.25, -0.17), 0.15).unwrap();
    let scale = 0.5 / 8.0;
    sim.set_obstacles(vec![Box::new(ball.clone())], scale)
        .unwrap();
    let mut contacts = 0;
    for _ in 0..250 {
        let stats = sim.step().unwrap();
        contacts = contacts.max(stats.projection.contacts);
    }
    assert!(contacts > 0);
    let deepest = sim
        .positions()
        .iter()
        .map(|p| ball.distance(p))
        .fold(f64::INFINITY, f64::min);
    assert!(deepest > -1e-2 * scale, "deepest {deepest}");
    let centre = sim.positions()[(8 + 1) * 4 + 4];
    let gap = ball.distance(&centre);
    assert!((-1e-2 * scale..1e-2).contains(&gap), "{centre}: {gap}");
}

#[test]
fn steps_do_not_depend_on_the_thread_count() {
    // Factor reuse (conjugate gradients preconditioned by the last factor,
    // with chunked reductions) and refactorisation: the
    // positions after 80 steps of a 21 × 21 locking square at tolerance 1e-2
    // are bitwise equal with one and with three threads.
    let run = |threads: usize| {
        geom_common::testing::with_threads(threads, || {
            let mut sim =
                mls_isometry::benchmark::locking_square(20, 2, 1e-2, Default::default()).unwrap();
            let (mut iterations, mut factorisations) = (0, 0);
            for _ in 0..80 {
                let stats = sim.step().unwrap().projection;
                iterations += stats.iterations;
                factorisations += stats.factorisations;
            }
            (sim.positions().to_vec(), (iterations, factorisations))
        })
    };
    let (one, (iterations, _)) = run(1);
    let (three, _) = run(3);
    assert!(iterations > 0, "nothing was projected");
    assert_eq!(one, three);
}

#[test]
fn interior_bending_vanishes_at_flat_states_where_all_rows_do_not() {
    // An affine flat image of a jittered sheet (stretched, sheared, rotated,
    // moved): the interior energy and its gradient vanish (1e-12 relative to
    // the all-rows energy's gradient), the all-rows energy pulls the
    // boundary; a bent state has interior energy.
    let mesh = sheet(1.0, 8, 0.3, 7);
    let areas = geom_common::laplacian::barycentric_areas(&mesh);
    let k = bending_modulus(1e6, 1e-3, 0.3);
    let all = QuadraticBending::new(k, &CotanLaplacian::new(&mesh), &areas).unwrap();
    let interior = QuadraticBending::interior(k, &mesh, &areas).unwrap();
    let a = nalgebra::Matrix3::new(1.2, 0.3, 0.0, -0.1, 0.9, 0.0, 0.0, 0.0, 1.0);
    let y: Vec<Vector3<f64>> = rigid(mesh.positions()).iter().map(|p| a * p).collect();
    let norm = |g: &[Vector3<f64>]| g.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let reference = norm(&all.gradient(&y));
    assert!(reference > 0.0 && all.energy(&y) > 0.0);
    assert!(norm(&interior.gradient(&y)) < 1e-12 * reference);
    assert!(interior.energy(&y).abs() < 1e-12 * all.energy(&y));
    // It still bends: a cylinder wrap has interior energy.
    assert!(interior.energy(&onto_cylinder(mesh.positions(), 0.5)) > 0.0);
}

#[test]
fn fallback_alone_reaches_the_tolerance_with_the_deviator_pair() {
    // Fast Projections skipped: the augmented-Lagrangian fallback takes a
    // perturbed bent sheet (strain 0.13) to the tolerance 1e-3, and the
    // sheet's centre of mass moves less than 1e-6 of the largest
    // displacement (every constraint is translation invariant, so the
    // stationarity of each subproblem conserves momentum; the subproblems
    // are solved inexactly). With the pair of eq. 3.2 the same run stalls
    // at a strain of 1.5e-3: its constraint values there are the squared
    // deviatoric strain (4e-6), which the penalty hardly sees.
    let mesh = sheet(1.0, 6, 0.3, 2);
    let (samples, c) = mls(&mesh, 1);
    let c = c.with_form(mls_isometry::IsometryForm::TraceDeviator);
    let m = samples.masses();
    let x0 = perturbed(&onto_cylinder(samples.rest_positions(), 0.6), 0.01, 4);
    let mut x = x0.clone();
    let options = ProjectionOptions {
        tolerance: 1e-3,
        max_iterations: 0,
        ..Default::default()
    };
    let stats = Projector::new()
        .project(&[&c], &mut x, m, &vec![true; m.len()], 1e-3, &options, 0)
        .unwrap();
    assert!(
        stats.fallback && stats.converged && stats.violation <= 1e-3,
        "{stats:?}"
    );
    let moved = x
        .iter()
        .zip(&x0)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    let total: f64 = m.iter().sum();
    let drift = (momentum(&x, m) - momentum(&x0, m)).norm() / total;
    assert!(
        drift < 1e-6 * moved,
        "centre of mass moved {drift:e} (largest {moved:e})"
    );
}

#[test]
fn velocity_projection_removes_exactly_the_normal_velocity() {
    // A bent, perturbed sheet (deviator pair) with random velocities. After
    // the projection J v vanishes, pinned samples' velocities included
    // (below 1e-8 of ‖J v‖ before: the factor is fresh, so the solve is
    // direct), and projecting again changes nothing (idempotent to 1e-8).
    // A pinned sample keeps its velocity. Without pins the kinetic energy
    // has fallen, the correction is M-orthogonal to the result (a
    // projection, not just any correction: 1e-8 of the kinetic energy), and
    // linear momentum is conserved (every constraint is translation
    // invariant, so Σ m δv = −Δt Σ Jᵀμ = 0). (With a moving pin, J v = 0
    // asks the free samples to follow it, which is not orthogonal.)
    let mesh = sheet(1.0, 6, 0.3, 2);
    let (samples, c) = mls(&mesh, 1);
    let c = c.with_form(mls_isometry::IsometryForm::TraceDeviator);
    let m = samples.masses();
    let x = perturbed(&onto_cylinder(samples.rest_positions(), 0.6), 0.01, 4);
    let v0 = perturbed(&vec![Vector3::zeros(); x.len()], 1.0, 9);
    let kinetic = |v: &[Vector3<f64>]| -> f64 {
        v.iter()
            .zip(m)
            .map(|(v, m)| 0.5 * m * v.norm_squared())
            .sum()
    };
    let rate = |v: &[Vector3<f64>]| {
        (dense_jacobian(&c, &x) * nalgebra::DVector::from_vec(flatten(v))).norm()
    };
    let options = ProjectionOptions::default();
    for pinned in [None, Some(5)] {
        let mut free = vec![true; x.len()];
        if let Some(p) = pinned {
            free[p] = false;
        }
        let mut projector = Projector::new();
        let mut v = v0.clone();
        projector
            .project_velocity(&[&c], &x, &mut v, m, &free, 1e-3, &options, 1)
            .unwrap();
        assert!(rate(&v) < 1e-8 * rate(&v0), "{} of {}", rate(&v), rate(&v0));
        let cross: f64 = v
            .iter()
            .zip(&v0)
            .zip(m)
            .map(|((v, v0), m)| m * v.dot(&(v0 - v)))
            .sum();
        let mut again = v.clone();
        projector
            .project_velocity(&[&c], &x, &mut again, m, &free, 1e-3, &options, 1)
            .unwrap();
        let change = again
            .iter()
            .zip(&v)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        assert!(change < 1e-8, "{change:e}");
        match pinned {
            Some(p) => assert_eq!(v[p], v0[p]),
            None => {
                assert!(kinetic(&v) < kinetic(&v0));
                assert!(cross.abs() < 1e-8 * kinetic(&v0), "{cross:e}");
                let drift = (momentum(&v, m) - momentum(&v0, m)).norm();
                assert!(
                    drift < 1e-10 * momentum(&v0, m).norm().max(1.0),
                    "{drift:e}"
                );
            }
        }
    }
}

#[test]
fn post_stabilisation_keeps_position_corrections_out_of_the_velocity() {
    // A bent sheet pushed off the constraints (deviator pair), with no
    // gravity and no bending: the unconstrained step stays where the sheet
    // is, and the projection moves it back onto the constraints. Taken as
    // v = (x − xₙ)/Δt that correction becomes velocity, and the velocity
    // projection keeps its tangential part. Post-stabilisation projects the
    // unconstrained step's velocity instead: from rest it stays exactly at
    // rest (to round-off), with the same positions; from a random velocity it is the
    // tangential part of that velocity at the new positions (J v = 0).
    let mesh = sheet(1.0, 6, 0.3, 2);
    let (samples, c) = mls(&mesh, 1);
    let c = c.with_form(mls_isometry::IsometryForm::TraceDeviator);
    let m = samples.masses().to_vec();
    let start = perturbed(&onto_cylinder(samples.rest_positions(), 0.6), 0.01, 4);
    let kinetic = |v: &[Vector3<f64>]| -> f64 {
        v.iter()
            .zip(&m)
            .map(|(v, m)| 0.5 * m * v.norm_squared())
            .sum()
    };
    let step = |velocity_projection: bool, post_stabilisation: bool, v0: Vec<Vector3<f64>>| {
        let options = StepOptions {
            gravity: Vector3::zeros(),
            projection: ProjectionOptions {
                tolerance: 1e-3,
                velocity_projection,
                post_stabilisation,
                ..ProjectionOptions::default()
            },
            ..StepOptions::default()
        };
        let mut sim = Simulation::new(
            start.clone(),
            m.clone(),
            Box::new(c.clone()),
            None,
            &[],
            options,
        )
        .unwrap();
        sim.set_velocities(v0).unwrap();
        let stats = sim.step().unwrap();
        assert!(
            stats.projection.iterations >= 1,
            "the projection moved the sheet"
        );
        (sim.positions().to_vec(), sim.velocities().to_vec())
    };
    let rest = vec![Vector3::zeros(); start.len()];
    let (x_thesis, v_thesis) = step(false, false, rest.clone());
    let (_, v_projected) = step(true, false, rest.clone());
    let (x_post, v_post) = step(false, true, rest.clone());
    assert_eq!(x_post, x_thesis);
    assert!(kinetic(&v_thesis) > 0.0 && kinetic(&v_projected) > 0.0);
    // At rest up to the round-off of the unconstrained solve M x₀ = M xₙ.
    let fastest = |v: &[Vector3<f64>]| v.iter().map(|v| v.norm()).fold(0.0, f64::max);
    assert!(
        fastest(&v_post) < 1e-9 * fastest(&v_projected),
        "{:e} against {:e}",
        fastest(&v_post),
        fastest(&v_projected)
    );

    let v0 = perturbed(&rest, 1.0, 9);
    let (x, v) = step(false, true, v0.clone());
    let rate = |v: &[Vector3<f64>]| {
        (dense_jacobian(&c, &x) * nalgebra::DVector::from_vec(flatten(v))).norm()
    };
    assert!(rate(&v) < 1e-8 * rate(&v0), "{} of {}", rate(&v), rate(&v0));
    assert!(kinetic(&v) < kinetic(&v0));
}
