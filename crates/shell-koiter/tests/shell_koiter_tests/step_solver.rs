//! L-BFGS as the step solver of `ShellSimulation`, against Newton on the
//! same static and dynamic problems.

use std::num::NonZeroUsize;

use geom_common::TriMesh;
use geom_common::generators::{self, DiagonalPattern};
use nalgebra::{Matrix2, Vector3};
use shell_koiter::dynamics::{ShellOptions, ShellSimulation};
use shell_koiter::step_solver::StepSolver;
use shell_koiter::{KoiterShell, MidEdgeNormals, ShellError, ShellRestState, StVK};

const LBFGS: StepSolver = StepSolver::Lbfgs {
    memory: NonZeroUsize::new(20).unwrap(),
    max_iterations: 20_000,
};

/// A unit square (8 × 8 cells, h = 0.05, E = 10⁵) with the rest curvature
/// b̄ = diag(κ, 0) pulled back, clamped along x = 0 (the first two columns
/// of vertices pinned), so the equilibrium is unique.
fn clamped_square(kappa: f64) -> (TriMesh, ShellRestState, Vec<usize>) {
    let n = 8;
    let mesh = generators::grid(1.0, 1.0, n, n, DiagonalPattern::Fixed).unwrap();
    let x = mesh.positions();
    let b_xy = Matrix2::new(kappa, 0.0, 0.0, 0.0);
    let (a_bar, b_bar): (Vec<_>, Vec<_>) = mesh
        .faces()
        .iter()
        .map(|f| {
            let (e1, e2) = (x[f[1]] - x[f[0]], x[f[2]] - x[f[0]]);
            let t = Matrix2::new(e1.x, e2.x, e1.y, e2.y);
            (t.transpose() * t, t.transpose() * b_xy * t)
        })
        .unzip();
    let nf = mesh.num_faces();
    let rest = ShellRestState::try_new(a_bar, b_bar, vec![0.05; nf], vec![StVK::new(1e5, 0.3); nf])
        .unwrap();
    let pinned = (0..mesh.num_vertices())
        .filter(|&v| x[v].x < 1.5 / n as f64)
        .collect();
    (mesh, rest, pinned)
}

fn simulation(solver: StepSolver, gravity: f64) -> ShellSimulation {
    let (mesh, rest, pinned) = clamped_square(1.0);
    let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
    let options = ShellOptions {
        solver,
        gravity: Vector3::new(0.0, 0.0, gravity),
        newton: geom_common::newton::NewtonOptions {
            gradient_tolerance: 1e-9,
            ..Default::default()
        },
        ..ShellOptions::default()
    };
    let initial = mesh.flat_positions();
    ShellSimulation::try_new(mesh, energy, initial, &pinned, options).unwrap()
}

fn max_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn lbfgs_reaches_newtons_static_equilibrium() {
    let mut newton = simulation(StepSolver::Newton, -9.81);
    let mut lbfgs = simulation(LBFGS, -9.81);
    let rn = newton.solve_static().unwrap();
    let rl = lbfgs.solve_static().unwrap();
    assert!(rl.newton.gradient_norm <= 1e-9);
    assert_eq!(rl.newton.factorisations, 0);
    // The clamped plate rolls up by about a radian: a real deformation.
    let lift = newton
        .positions()
        .chunks_exact(3)
        .map(|p| p[2].abs())
        .fold(0.0, f64::max);
    assert!(lift > 0.2, "tip lift {lift}");
    // Both stop at ‖∇E‖ ≤ 1e-9 on the same strictly convex basin (clamped
    // plate); Newton's last steps are quadratic, so it sits far closer to the
    // minimiser and the difference is L-BFGS's error, bounded by
    // ‖g‖/λ_min. Measured 6e-12 (about 2000 L-BFGS iterations against 13
    // Newton steps); asserted to 1e-8.
    let diff = max_difference(newton.positions(), lbfgs.positions());
    assert!(diff < 1e-8, "max |x_lbfgs − x_newton| = {diff:e}");
    let energy = |r: &shell_koiter::dynamics::StepReport| r.stretching + r.bending;
    assert!((energy(&rn) - energy(&rl)).abs() <= 1e-9 * energy(&rn));
}

#[test]
fn lbfgs_time_steps_follow_newtons() {
    let mut newton = simulation(StepSolver::Newton, 0.0);
    let mut lbfgs = simulation(LBFGS, 0.0);
    for _ in 0..5 {
        newton.step(1e-2).unwrap();
        lbfgs.step(1e-2).unwrap();
    }
    // Each step stops at ‖∇Φ‖ ≤ 10⁻⁶ of its starting value; the mass term
    // λ/Δt² ≈ 6·10³ (λ ≈ 0.6 kg) bounds each step's error by ‖∇Φ‖/(6·10³),
    // so five steps agree to a small fraction of the motion (measured
    // 3e-10 for a motion of 9e-3; asserted to 10⁻⁶ of the motion).
    let diff = max_difference(newton.positions(), lbfgs.positions());
    let moved = max_difference(newton.positions(), &newton.mesh().flat_positions());
    assert!(moved > 1e-3, "the plate moved by {moved}");
    assert!(diff < 1e-6 * moved, "difference {diff:e}");
}

#[test]
fn lbfgs_failures_name_lbfgs() {
    let few = StepSolver::Lbfgs {
        memory: NonZeroUsize::new(5).unwrap(),
        max_iterations: 3,
    };
    let mut sim = simulation(few, -9.81);
    let err = sim.solve_static().unwrap_err();
    assert!(
        matches!(err, ShellError::LbfgsNotConverged { iterations: 3, .. }),
        "{err:?}"
    );
    let message = err.to_string();
    assert!(
        message.starts_with("L-BFGS did not converge in 3 iterations"),
        "{message}"
    );
    assert!(!message.contains("Newton"), "{message}");
    // A failed L-BFGS time step is halved like a failed Newton step, and the
    // last failure keeps its L-BFGS variant; the state is left untouched.
    let (mesh, rest, pinned) = clamped_square(1.0);
    let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
    let options = ShellOptions {
        solver: few,
        gravity: Vector3::new(0.0, 0.0, -9.81),
        max_step_halvings: 2,
        step_relative_tolerance: 1e-12,
        newton: geom_common::newton::NewtonOptions {
            gradient_tolerance: 1e-14,
            ..Default::default()
        },
        ..ShellOptions::default()
    };
    let initial = mesh.flat_positions();
    let mut sim =
        ShellSimulation::try_new(mesh, energy, initial.clone(), &pinned, options).unwrap();
    let err = sim.step(1e-2).unwrap_err();
    assert!(err.is_solver_failure());
    assert!(
        matches!(err, ShellError::LbfgsNotConverged { .. }),
        "{err:?}"
    );
    assert_eq!(sim.positions(), &initial[..]);
    assert_eq!(sim.time(), 0.0);
}
