//! The two-level solver of large clouds (forward module docs, "Large
//! objects") against the direct one, on blocks small enough to factor.

use geom_common::testing::with_threads;
use nalgebra::Vector3;
use veo_quasistatic::{
    ElasticObject, ForwardOptions, ForwardReport, ForwardSolver, GradientMethod, Learner, Loads,
    ObjectOptions, Simulator, VeoError,
};

use super::{block, clamped_block, end_forces, observations, tight, unit_lame};

/// A 12 × 6 × 6 clamped block: its coarse grid (cells of three spacings)
/// has 4 × 2 × 2 cells, enough for the linear interpolation.
fn block_simulator(solver: ForwardSolver) -> Simulator {
    let options = ForwardOptions { solver, ..tight() };
    Simulator::try_new(clamped_block(12, 6, 6, 21), options).unwrap()
}

fn bend(sim: &Simulator, pull: f64, down: f64) -> (ForwardReport, Vec<Vector3<f64>>) {
    let forces = end_forces(sim, pull, down);
    let lame = sim.object().lame().clone();
    let mut y = sim.object().rest_positions().to_vec();
    let loads = Loads {
        forces: &forces,
        targets: &[],
    };
    let report = sim.solve(&lame, &loads, 0, &mut y).unwrap();
    (report, y)
}

fn largest_gap(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max)
}

#[test]
fn the_two_level_solver_reaches_the_direct_equilibrium_without_factoring() {
    let direct = block_simulator(ForwardSolver::Direct);
    let two_level = block_simulator(ForwardSolver::TwoLevel);
    assert!(!direct.uses_two_level() && two_level.uses_two_level());
    let (_, y_direct) = bend(&direct, 0.02, -0.03);
    let (report, y_two) = bend(&two_level, 0.02, -0.03);
    assert_eq!(report.factorisations, 0, "{report:?}");
    assert!(
        report.cg_iterations > 0 && report.coarse_updates >= 1,
        "{report:?}"
    );
    let rest = direct.object().rest_positions();
    let deflection = largest_gap(&y_direct, rest);
    // Both solves reach ‖∇E‖ ≤ 1e-10 of the load, so their equilibria agree
    // to far below the deflection (≈ 2 lattice spacings).
    assert!(deflection > 0.5, "vacuous: deflection {deflection}");
    let gap = largest_gap(&y_direct, &y_two);
    assert!(
        gap < 1e-6 * deflection,
        "gap {gap}, deflection {deflection}"
    );
}

#[test]
fn below_the_size_threshold_auto_keeps_the_direct_solver() {
    // 432 points, 1.3k free DOFs: far below TWO_LEVEL_MIN_DOFS.
    assert!(!block_simulator(ForwardSolver::Auto).uses_two_level());
}

#[test]
fn two_level_solves_do_not_depend_on_the_thread_count() {
    let solve = |threads| {
        with_threads(threads, || {
            bend(&block_simulator(ForwardSolver::TwoLevel), 0.0, -0.03)
        })
    };
    let (one, y_one) = solve(1);
    let (two, y_two) = solve(2);
    assert_eq!(one, two);
    assert_eq!(y_one, y_two);
}

#[test]
fn adjoint_gradients_and_gauss_newton_products_with_the_two_level_solver_match_the_direct_ones() {
    let direct = block_simulator(ForwardSolver::Direct);
    let two_level = block_simulator(ForwardSolver::TwoLevel);
    let n = direct.object().len();
    let forces = [
        end_forces(&direct, 0.0, -0.03),
        end_forces(&direct, 0.02, 0.01),
    ];
    // Observations of a stiffer block, so the loss gradient is not small.
    let truth = veo_quasistatic::LameField::try_new(vec![1.5; n], vec![1.2; n]).unwrap();
    let observed: Vec<Vec<Vector3<f64>>> = forces
        .iter()
        .map(|f| {
            let mut y = direct.object().rest_positions().to_vec();
            let loads = Loads {
                forces: f,
                targets: &[],
            };
            direct.solve(&truth, &loads, 0, &mut y).unwrap();
            y
        })
        .collect();
    let observations = observations(&forces, &observed);
    let lame = direct.object().lame().clone();
    // The gradient, and the Gauss–Newton product along it.
    let gradient = |sim: &Simulator| {
        let learner = Learner::try_new(sim, &observations).unwrap();
        let g = learner
            .loss_gradient(&lame, GradientMethod::Adjoint)
            .unwrap();
        let product = learner
            .gauss_newton_product(&lame, &g.d_mu, &g.d_lambda)
            .unwrap();
        (g, [product.0, product.1].concat())
    };
    let ((g_direct, p_direct), (g_two, p_two)) = (gradient(&direct), gradient(&two_level));
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let difference: Vec<f64> = g_direct
        .d_mu
        .iter()
        .zip(&g_two.d_mu)
        .chain(g_direct.d_lambda.iter().zip(&g_two.d_lambda))
        .map(|(a, b)| a - b)
        .collect();
    let scale = norm(&g_direct.d_mu).hypot(norm(&g_direct.d_lambda));
    assert!(scale > 1e-6, "vacuous: gradient norm {scale}");
    // Forward solves to 1e-10 of the load and adjoint solves to a relative
    // residual of 1e-10 (ADJOINT_TOLERANCE): the gradients agree to 1e-6.
    assert!(
        norm(&difference) < 1e-6 * scale,
        "difference {} against {scale}",
        norm(&difference)
    );
    assert!((g_direct.loss - g_two.loss).abs() < 1e-9 * g_direct.loss);
    let difference: Vec<f64> = p_direct.iter().zip(&p_two).map(|(a, b)| a - b).collect();
    assert!(
        norm(&difference) < 1e-6 * norm(&p_direct),
        "products differ by {} against {}",
        norm(&difference),
        norm(&p_direct)
    );
}

#[test]
fn a_cloud_too_flat_for_the_coarse_interpolation_is_a_named_error() {
    // A plate of two layers of an exact lattice, shifted so that every
    // coarse cell (of three spacings) holds 3 × 3 × 2 points: the coarse
    // points, nearest the cells' centres, all lie in the upper layer, so no
    // linear interpolation exists.
    let mut points = block(12, 12, 2, 0.15, 4);
    points
        .iter_mut()
        .for_each(|p| *p = p.map(|c| c.round() + 0.5));
    let fixed = points.iter().map(|p| p.x < 0.5).collect();
    let object = ElasticObject::try_new(
        points.clone(),
        unit_lame(points.len()),
        &ObjectOptions::default(),
    )
    .unwrap()
    .with_fixed(fixed)
    .unwrap();
    let options = ForwardOptions {
        solver: ForwardSolver::TwoLevel,
        ..ForwardOptions::default()
    };
    let Err(err) = Simulator::try_new(object, options) else {
        panic!("a flat cloud was accepted");
    };
    assert!(
        matches!(
            err,
            VeoError::Geom(geom_common::Error::SingularMoment { .. })
        ),
        "{err:?}"
    );
}
