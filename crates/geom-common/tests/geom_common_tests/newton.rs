//! Tests of the `newton` module.

use std::sync::atomic::{AtomicUsize, Ordering};

use geom_common::Error;
use geom_common::assembly::{ElementEnergy, HessianPattern, PsdProjection};
use geom_common::newton::{
    Convergence, EnergyObjective, IndefiniteHessian, Newton, NewtonOptions, NewtonSolve, Objective,
    minimize,
};
use nalgebra::DMatrixViewMut;

use super::assembly::{Profile, spring_system};

/// $E(x) = -\ln(1 - x_0) - 2x_0 + (x_1^2 - 1)^2$, `+∞` for $x_0 \ge 1$:
/// nonconvex in $x_1$ (double well), with an infeasible half-plane. Minima
/// at $(1/2, \pm 1)$. Counts evaluations at infeasible points.
struct Barrier {
    declares_max_step: bool,
    infeasible_evaluations: AtomicUsize,
}

impl Barrier {
    fn new(declares_max_step: bool) -> Self {
        Self {
            declares_max_step,
            infeasible_evaluations: AtomicUsize::new(0),
        }
    }
}

impl ElementEnergy for Barrier {
    fn num_elements(&self) -> usize {
        1
    }
    fn element_dofs(&self, _e: usize) -> &[usize] {
        &[0, 1]
    }
    fn element_value(&self, _e: usize, x: &[f64]) -> f64 {
        if x[0] >= 1.0 {
            self.infeasible_evaluations.fetch_add(1, Ordering::Relaxed);
            return f64::INFINITY;
        }
        -(1.0 - x[0]).ln() - 2.0 * x[0] + (x[1] * x[1] - 1.0).powi(2)
    }
    fn element_gradient_into(&self, _e: usize, x: &[f64], g: &mut [f64]) {
        g[0] = 1.0 / (1.0 - x[0]) - 2.0;
        g[1] = 4.0 * x[1] * (x[1] * x[1] - 1.0);
    }
    fn element_hessian_into(&self, _e: usize, x: &[f64], mut h: DMatrixViewMut<'_, f64>) {
        h[(0, 0)] = (1.0 - x[0]).powi(-2);
        h[(1, 1)] = 12.0 * x[1] * x[1] - 4.0;
    }
    fn element_max_step(&self, _e: usize, x: &[f64], dx: &[f64]) -> f64 {
        if self.declares_max_step && dx[0] > 0.0 {
            (1.0 - x[0]) / dx[0]
        } else {
            f64::INFINITY
        }
    }
}

/// $E = x_0^2$ with a deliberately wrong gradient $2x_0 + 1$ (and optionally
/// a NaN in the gradient of $x_1$).
struct Broken {
    nan_gradient: bool,
}

impl ElementEnergy for Broken {
    fn num_elements(&self) -> usize {
        1
    }
    fn element_dofs(&self, _e: usize) -> &[usize] {
        &[0, 1]
    }
    fn element_value(&self, _e: usize, x: &[f64]) -> f64 {
        x[0] * x[0] + x[1] * x[1]
    }
    fn element_gradient_into(&self, _e: usize, x: &[f64], g: &mut [f64]) {
        g[0] = 2.0 * x[0] + 1.0;
        g[1] = if self.nan_gradient {
            f64::NAN
        } else {
            2.0 * x[1]
        };
    }
    fn element_hessian_into(&self, _e: usize, _x: &[f64], mut h: DMatrixViewMut<'_, f64>) {
        h[(0, 0)] = 2.0;
        h[(1, 1)] = 2.0;
    }
}

/// Two elements on one DOF: $-x^2$ (concave) and $2x^2 + (x - 1)^4$. Their
/// sum $x^2 + (x - 1)^4$ is strictly convex, with curvature $2 + 12(x-1)^2$,
/// but projecting each element alone drops the first one's $-2$, so the
/// projected curvature is too large by 2 and Newton's iteration on it only
/// contracts linearly.
struct ConcavePlusConvex;

impl ElementEnergy for ConcavePlusConvex {
    fn num_elements(&self) -> usize {
        2
    }
    fn element_dofs(&self, _e: usize) -> &[usize] {
        &[0]
    }
    fn element_value(&self, e: usize, x: &[f64]) -> f64 {
        match e {
            0 => -x[0] * x[0],
            _ => 2.0 * x[0] * x[0] + (x[0] - 1.0).powi(4),
        }
    }
    fn element_gradient_into(&self, e: usize, x: &[f64], g: &mut [f64]) {
        g[0] = match e {
            0 => -2.0 * x[0],
            _ => 4.0 * x[0] + 4.0 * (x[0] - 1.0).powi(3),
        };
    }
    fn element_hessian_into(&self, e: usize, x: &[f64], mut h: DMatrixViewMut<'_, f64>) {
        h[(0, 0)] = match e {
            0 => -2.0,
            _ => 4.0 + 12.0 * (x[0] - 1.0).powi(2),
        };
    }
}

fn objective<E: ElementEnergy>(energy: E, num_dofs: usize) -> EnergyObjective<E> {
    let pattern = HessianPattern::new(&energy, num_dofs);
    EnergyObjective::new(energy, pattern, PsdProjection::None)
}

#[test]
fn converges_quadratically_on_strictly_convex_problem() {
    // Quartic springs (convex, not quadratic) + anchors (strictly convex).
    let (energy, x0) = spring_system(30, 80, Profile::Quartic, 0.5, 1);
    let mut objective = objective(energy, x0.len());
    // Start away from the anchors so that the springs matter.
    let mut x: Vec<f64> = x0.iter().map(|v| 2.0 * v).collect();
    let options = NewtonOptions {
        gradient_tolerance: 1e-11,
        ..Default::default()
    };
    let report = minimize(&mut objective, &mut x, &options).unwrap();
    assert_eq!(report.converged, Convergence::Gradient);
    assert!(report.gradient_norm <= 1e-11);
    assert_eq!(report.shifts_used, 0, "convex problem needs no shift");
    let g: Vec<f64> = report.history.iter().map(|r| r.gradient_norm).collect();
    assert_eq!(g.len(), report.iterations + 1);
    // Quadratic convergence: once in the basin (full steps, g_k ≤ 1e-2), the
    // next norm is at most C·g_k² with C = 10, a generous bound on
    // ‖H⁻¹‖·‖∇³E‖/2 for this O(1)-scaled problem.
    let tail: Vec<(f64, f64)> = g
        .windows(2)
        .zip(&report.history)
        .filter(|(w, r)| r.step_length == 1.0 && w[0] <= 1e-2)
        .map(|(w, _)| (w[0], w[1]))
        .collect();
    assert!(tail.len() >= 2, "too few steps in the basin: {g:?}");
    for &(gk, gk1) in &tail {
        assert!(
            gk1 <= 10.0 * gk * gk,
            "not quadratic: {gk:e} -> {gk1:e} in {g:?}"
        );
    }
    // Each record keeps the slope gᵀd of its descent direction (0 for the
    // last); near the solution a full Newton step lowers the energy by about
    // −gᵀd/2.
    let (last, steps) = report.history.split_last().unwrap();
    assert_eq!(last.slope, 0.0);
    assert!(steps.iter().all(|r| r.slope < 0.0));
    let mut checked = 0;
    for (r, next) in steps.iter().zip(&report.history[1..]) {
        if r.step_length == 1.0 && r.gradient_norm <= 1e-2 && r.gradient_norm > 1e-6 {
            checked += 1;
            let decrease = r.energy - next.energy;
            assert!(
                (decrease / (-0.5 * r.slope) - 1.0).abs() < 0.1,
                "{decrease:e} against {:e}",
                -0.5 * r.slope
            );
        }
    }
    assert!(checked >= 1, "{:?}", report.history);
}

#[test]
fn line_search_backs_off_from_infeasible_region_and_shifts_indefinite_hessian() {
    let barrier = Barrier::new(false);
    let mut objective = objective(barrier, 2);
    let mut x = vec![-30.0, 0.2];
    let report = minimize(&mut objective, &mut x, &NewtonOptions::default()).unwrap();
    // x₁ starts on the concave top of the double well: a shift is needed.
    assert!(report.shifts_used >= 1 && report.max_shift > 0.0);
    // Even shifted (τ = 10 scales the x₀ curvature by 11), the first Newton
    // step in x₀ is about +170 and lands in x₀ ≥ 1.
    assert!(
        objective
            .energy
            .infeasible_evaluations
            .load(Ordering::Relaxed)
            > 0
    );
    assert!(report.line_search_steps > 0);
    assert!(
        (x[0] - 0.5).abs() < 1e-9 && (x[1].abs() - 1.0).abs() < 1e-9,
        "{x:?}"
    );
}

#[test]
fn max_step_keeps_trial_points_feasible() {
    let mut objective = objective(Barrier::new(true), 2);
    let mut x = vec![-30.0, 0.2];
    let report = minimize(&mut objective, &mut x, &NewtonOptions::default()).unwrap();
    assert_eq!(
        objective
            .energy
            .infeasible_evaluations
            .load(Ordering::Relaxed),
        0
    );
    assert_eq!(report.converged, Convergence::Gradient);
    assert!(
        (x[0] - 0.5).abs() < 1e-9 && (x[1].abs() - 1.0).abs() < 1e-9,
        "{x:?}"
    );
    // The first step was capped (at 0.9 of the distance to the wall).
    assert!(report.history[0].step_length < 1.0);
}

#[test]
fn pinned_dofs_stay_fixed_and_solver_is_reusable() {
    let (energy, x0) = spring_system(20, 50, Profile::Hookean { rest: 0.4 }, 0.2, 2);
    let removed = [0, 1, 2, 30, 31, 32];
    let pattern = HessianPattern::with_removed_dofs(&energy, x0.len(), &removed);
    let mut newton = Newton::new(&pattern).unwrap();
    let mut objective = EnergyObjective::new(energy, pattern, PsdProjection::None);
    // Two solves with one solver (load stepping): move the pinned points.
    let mut x = x0.clone();
    for shift in [0.3, 0.6] {
        for &d in &removed {
            x[d] = x0[d] + shift;
        }
        let pinned: Vec<f64> = removed.iter().map(|&d| x[d]).collect();
        let report = newton
            .minimize(&mut objective, &mut x, &NewtonOptions::default())
            .unwrap();
        assert!(report.gradient_norm <= 1e-8);
        assert_eq!(removed.iter().map(|&d| x[d]).collect::<Vec<_>>(), pinned);
        let mut g = vec![0.0; x.len()];
        objective.gradient_into(&x, &mut g);
        let free_norm = objective
            .pattern()
            .free_dofs()
            .iter()
            .map(|&d| g[d] * g[d])
            .sum::<f64>()
            .sqrt();
        assert!(free_norm <= 1e-8);
    }
}

#[test]
fn iteration_cap_gives_not_converged() {
    let (energy, x0) = spring_system(30, 80, Profile::Quartic, 0.5, 1);
    let mut objective = objective(energy, x0.len());
    let mut x: Vec<f64> = x0.iter().map(|v| 2.0 * v).collect();
    let options = NewtonOptions {
        max_iterations: 1,
        ..Default::default()
    };
    match minimize(&mut objective, &mut x, &options) {
        Err(Error::NotConverged {
            iterations,
            gradient_norm,
            tolerance,
        }) => {
            assert_eq!(iterations, 1);
            assert!(gradient_norm > tolerance);
            assert_eq!(tolerance, options.gradient_threshold());
        }
        other => panic!("expected NotConverged, got {other:?}"),
    }
}

#[test]
fn relative_gradient_tolerance_uses_caller_scale() {
    let options = NewtonOptions {
        gradient_tolerance: 1e-10,
        relative_gradient_tolerance: 1e-6,
        gradient_scale: 1e3,
        ..Default::default()
    };
    assert_eq!(options.gradient_threshold(), 1e-3);
    let (energy, x0) = spring_system(30, 80, Profile::Quartic, 0.5, 1);
    let mut objective = objective(energy, x0.len());
    let mut x: Vec<f64> = x0.iter().map(|v| 2.0 * v).collect();
    let report = minimize(&mut objective, &mut x, &options).unwrap();
    assert!(report.gradient_norm <= 1e-3 && report.gradient_norm > 1e-10);
}

#[test]
fn start_relative_tolerance_scales_with_the_starting_gradient() {
    let (energy, x0) = spring_system(30, 80, Profile::Quartic, 0.5, 1);
    let start: Vec<f64> = x0.iter().map(|v| 2.0 * v).collect();
    let solve = |start_relative_tolerance| {
        let mut objective = objective(energy.clone(), x0.len());
        let mut x = start.clone();
        let options = NewtonOptions {
            gradient_tolerance: 1e-12,
            start_relative_tolerance,
            ..Default::default()
        };
        minimize(&mut objective, &mut x, &options).unwrap()
    };
    let tight = solve(0.0);
    let g0 = tight.history[0].gradient_norm;
    let loose = solve(1e-3);
    assert_eq!(loose.history[0].gradient_norm, g0);
    assert!(loose.gradient_norm <= 1e-3 * g0, "{loose:?}");
    assert!(loose.iterations < tight.iterations);
    assert!(tight.gradient_norm <= 1e-12);
}

#[test]
fn nan_gradient_is_a_named_error() {
    let mut objective = objective(Broken { nan_gradient: true }, 2);
    let mut x = vec![1.0, 1.0];
    match minimize(&mut objective, &mut x, &NewtonOptions::default()) {
        Err(Error::NonFinite { what, index }) => assert_eq!((what, index), ("gradient", 1)),
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

#[test]
fn infeasible_start_is_a_named_error() {
    let mut objective = objective(Barrier::new(false), 2);
    let mut x = vec![2.0, 0.0];
    assert!(matches!(
        minimize(&mut objective, &mut x, &NewtonOptions::default()),
        Err(Error::NonFinite { what: "energy", .. })
    ));
}

#[test]
fn inconsistent_gradient_makes_line_search_fail() {
    // The wrong gradient points uphill along x₀ from the minimum: no step
    // length satisfies Armijo.
    let mut objective = objective(
        Broken {
            nan_gradient: false,
        },
        2,
    );
    let mut x = vec![0.0, 0.0];
    match minimize(&mut objective, &mut x, &NewtonOptions::default()) {
        Err(Error::LineSearchFailed {
            iteration, steps, ..
        }) => {
            assert_eq!((iteration, steps), (0, 40));
        }
        other => panic!("expected LineSearchFailed, got {other:?}"),
    }
    assert_eq!(x, vec![0.0, 0.0], "a failed line search leaves x in place");
}

#[test]
fn projecting_only_indefinite_iterations_keeps_quadratic_convergence() {
    let options = NewtonOptions {
        gradient_tolerance: 1e-12,
        ..Default::default()
    };
    let run = |projection, indefinite| {
        let pattern = HessianPattern::new(&ConcavePlusConvex, 1);
        let mut objective = EnergyObjective::new(ConcavePlusConvex, pattern, projection);
        let mut x = vec![3.0];
        let report = minimize(
            &mut objective,
            &mut x,
            &NewtonOptions {
                indefinite,
                ..options
            },
        )
        .unwrap();
        (report, x[0])
    };
    let clamp = PsdProjection::Clamp(0.0);
    // The exact Hessian is positive definite everywhere: the fallback never
    // triggers and Newton converges quadratically.
    let (adaptive, x_adaptive) = run(PsdProjection::None, IndefiniteHessian::Project(clamp));
    assert_eq!((adaptive.projections_used, adaptive.shifts_used), (0, 0));
    assert!(adaptive.iterations <= 10, "{adaptive:?}");
    // Projected in every iteration, the same problem converges linearly
    // (contraction 1 − 6.2/8.2 ≈ 0.24 at the minimum x ≈ 0.41; measured 24
    // iterations against 9): more than twice the iterations. The minimiser
    // is the same.
    let (always, x_always) = run(clamp, IndefiniteHessian::Shift);
    assert!(
        always.iterations > 2 * adaptive.iterations,
        "{} vs {}",
        always.iterations,
        adaptive.iterations
    );
    assert!(
        (x_adaptive - x_always).abs() < 1e-10,
        "{x_adaptive} {x_always}"
    );
}

#[test]
fn indefinite_iterations_use_the_projected_hessian_and_need_no_shift() {
    let mut objective = objective(Barrier::new(false), 2);
    let mut x = vec![0.0, 0.2];
    let options = NewtonOptions {
        indefinite: IndefiniteHessian::Project(PsdProjection::Abs),
        ..Default::default()
    };
    let report = minimize(&mut objective, &mut x, &options).unwrap();
    // x₁ = 0.2 is on the concave top of the double well (curvature
    // 12·0.04 − 4 < 0): the first iteration is projected; |λ| keeps the
    // projected Hessian definite, so no shift is needed.
    assert!(report.history[0].projected, "{:?}", report.history);
    assert!(report.projections_used >= 1);
    assert_eq!(report.shifts_used, 0);
    // Near the minimum (1/2, ±1) the exact Hessian is definite again and
    // is used.
    let last_step = &report.history[report.iterations - 1];
    assert!(!last_step.projected, "{:?}", report.history);
    assert!(
        (x[0] - 0.5).abs() < 1e-8 && (x[1].abs() - 1.0).abs() < 1e-8,
        "{x:?}"
    );
    // The factorisation count includes the failed exact attempts.
    assert!(report.factorisations >= report.iterations + report.projections_used);
}

#[test]
fn reusing_the_factor_finds_the_same_minimum_with_fewer_factorisations() {
    // Five solves on one solver: the first from far away, then each from the
    // last minimiser displaced a little, as consecutive time steps start.
    // Enough springs that the factor fills in and a factorisation costs
    // more than a few conjugate-gradient iterations.
    let (energy, x0) = spring_system(60, 900, Profile::Quartic, 0.5, 3);
    let run = |solve| {
        let mut objective = objective(energy.clone(), x0.len());
        let cholesky =
            geom_common::linear_solver::SparseCholesky::from_pattern(objective.pattern());
        // Newton's budget is half this estimate; at 8 it allows 4 iterations,
        // enough for the displaced starts below.
        assert!(cholesky.unwrap().iterations_per_factorisation() >= 8.0);
        let mut newton = Newton::new(objective.pattern()).unwrap();
        let options = NewtonOptions {
            gradient_tolerance: 1e-10,
            solve,
            ..Default::default()
        };
        let mut x: Vec<f64> = x0.iter().map(|v| 2.0 * v).collect();
        let mut reports = Vec::new();
        for k in 0..5 {
            if k > 0 {
                for (i, v) in x.iter_mut().enumerate() {
                    *v += 1e-3 * ((i * (k + 2)) as f64).sin();
                }
            }
            reports.push(newton.minimize(&mut objective, &mut x, &options).unwrap());
        }
        (reports, x)
    };
    let (direct, x_direct) = run(NewtonSolve::Factor);
    let (reused, x_reused) = run(NewtonSolve::REUSE_FACTOR);
    for r in direct.iter().chain(&reused) {
        assert!(r.gradient_norm <= 1e-10, "{r:?}");
    }
    let max_diff = x_direct
        .iter()
        .zip(&x_reused)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(max_diff < 1e-9, "{max_diff:e}");
    assert!(direct.iter().all(|r| r.cg_iterations == 0));
    // Every direct iteration factors; the reusing solver factors in the first
    // solve only as often as its conjugate gradients give up, and the later
    // solves (starting near the last factor's point) not at all.
    let factorisations = |reports: &[geom_common::newton::NewtonReport]| {
        reports.iter().map(|r| r.factorisations).sum::<usize>()
    };
    assert!(
        factorisations(&reused) < factorisations(&direct),
        "{} vs {}",
        factorisations(&reused),
        factorisations(&direct)
    );
    assert!(
        reused[1..].iter().all(|r| r.factorisations == 0),
        "{reused:?}"
    );
    assert!(
        reused[1..].iter().all(|r| r.cg_iterations > 0),
        "{reused:?}"
    );
}

#[test]
fn a_run_starts_its_conjugate_gradients_from_the_last_runs_first_direction() {
    // Runs from the minimiser displaced along d, each converging in one
    // Newton iteration (loose start-relative tolerance). The first run
    // factors. A repeat of its start, or twice its displacement (nearly the
    // same correction, doubled: the energy is close to quadratic there),
    // starts from that direction scaled and needs no conjugate-gradient
    // iteration; a displacement along another direction does need some.
    let (energy, x0) = spring_system(60, 900, Profile::Quartic, 0.5, 3);
    let mut objective = objective(energy, x0.len());
    let mut minimum = x0.clone();
    let exact = NewtonOptions {
        gradient_tolerance: 1e-13,
        ..Default::default()
    };
    minimize(&mut objective, &mut minimum, &exact).unwrap();
    let options = NewtonOptions {
        gradient_tolerance: 0.0,
        start_relative_tolerance: 1e-3,
        solve: NewtonSolve::REUSE_FACTOR,
        ..Default::default()
    };
    let displaced = |scale: f64, k: usize| -> Vec<f64> {
        (minimum.iter().enumerate())
            .map(|(i, v)| v + scale * 1e-5 * ((i * k) as f64).sin())
            .collect()
    };
    let mut newton = Newton::new(objective.pattern()).unwrap();
    let mut run = |start: Vec<f64>| {
        let mut x = start;
        newton.minimize(&mut objective, &mut x, &options).unwrap()
    };
    let first = run(displaced(1.0, 3));
    assert_eq!(
        (first.iterations, first.factorisations),
        (1, 1),
        "{first:?}"
    );
    for start in [displaced(1.0, 3), displaced(2.0, 3)] {
        let report = run(start);
        assert_eq!(report.iterations, 1, "{report:?}");
        assert_eq!(
            (report.factorisations, report.cg_iterations),
            (0, 0),
            "{report:?}"
        );
    }
    let other = run(displaced(1.0, 7));
    assert_eq!(other.factorisations, 0, "{other:?}");
    assert!(other.cg_iterations > 0, "{other:?}");
}

#[test]
fn a_reused_factor_falls_back_to_the_projection_where_the_hessian_is_indefinite() {
    // The double well of `Barrier` on DOFs 0 and 1 of a filled-in spring
    // system (anchor curvature 1 against the well's −4 at its top).
    let (springs, x0) = spring_system(60, 900, Profile::Quartic, 0.5, 4);
    let energy = geom_common::assembly::EnergySum::new(springs, Barrier::new(false));
    let mut objective = objective(energy, x0.len());
    let mut newton = Newton::new(objective.pattern()).unwrap();
    let options = NewtonOptions {
        gradient_tolerance: 1e-9,
        indefinite: IndefiniteHessian::Project(PsdProjection::Abs),
        solve: NewtonSolve::REUSE_FACTOR,
        ..Default::default()
    };
    // A first solve leaves the factor of a definite Hessian at a minimum.
    let mut x = x0.clone();
    (x[0], x[1]) = (0.0, 0.9);
    newton.minimize(&mut objective, &mut x, &options).unwrap();
    // From the concave top of the well, conjugate gradients on the exact,
    // indefinite Hessian are tried first; they meet the negative curvature
    // or point uphill, and the iteration factors the projected Hessian.
    (x[0], x[1]) = (0.0, 0.05);
    let report = newton.minimize(&mut objective, &mut x, &options).unwrap();
    assert!(report.cg_iterations > 0, "{report:?}");
    assert!(report.history[0].projected, "{:?}", report.history);
    assert!(report.gradient_norm <= 1e-9);
}

#[test]
fn small_systems_factor_instead_of_reusing() {
    // Two DOFs: a factorisation costs less than two conjugate-gradient
    // iterations, so none is tried.
    let mut objective = objective(Barrier::new(false), 2);
    let mut x = vec![0.0, 0.2];
    let options = NewtonOptions {
        solve: NewtonSolve::REUSE_FACTOR,
        ..Default::default()
    };
    let report = minimize(&mut objective, &mut x, &options).unwrap();
    assert_eq!(report.cg_iterations, 0);
    // Every iteration factored (the shifted ones more than once).
    assert!(report.factorisations >= report.iterations, "{report:?}");
}
