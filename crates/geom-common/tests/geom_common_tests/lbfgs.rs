//! Tests of the `lbfgs` module.

use std::num::NonZeroUsize;
use std::sync::atomic::{AtomicUsize, Ordering};

use geom_common::Error;
use geom_common::assembly::{ElementEnergy, HessianPattern, PsdProjection};
use geom_common::lbfgs::{InitialScaling, Lbfgs, LbfgsOptions, minimize};
use geom_common::newton::{self, EnergyObjective, NewtonOptions, Objective};
use nalgebra::{DMatrix, DMatrixViewMut, DVector};

use super::assembly::{Profile, spring_system};

/// The Rosenbrock function summed over consecutive pairs,
/// $\sum_i 100(x_{i+1} - x_i^2)^2 + (1 - x_i)^2$: minimum 0 at all ones.
struct Rosenbrock {
    dofs: Vec<[usize; 2]>,
}

impl Rosenbrock {
    fn new(n: usize) -> Self {
        Self {
            dofs: (0..n - 1).map(|i| [i, i + 1]).collect(),
        }
    }
}

impl ElementEnergy for Rosenbrock {
    fn num_elements(&self) -> usize {
        self.dofs.len()
    }
    fn element_dofs(&self, e: usize) -> &[usize] {
        &self.dofs[e]
    }
    fn element_value(&self, _e: usize, x: &[f64]) -> f64 {
        100.0 * (x[1] - x[0] * x[0]).powi(2) + (1.0 - x[0]).powi(2)
    }
    fn element_gradient_into(&self, _e: usize, x: &[f64], g: &mut [f64]) {
        let r = x[1] - x[0] * x[0];
        g[0] = -400.0 * x[0] * r - 2.0 * (1.0 - x[0]);
        g[1] = 200.0 * r;
    }
    fn element_hessian_into(&self, _e: usize, x: &[f64], mut h: DMatrixViewMut<'_, f64>) {
        h[(0, 0)] = 1200.0 * x[0] * x[0] - 400.0 * x[1] + 2.0;
        h[(0, 1)] = -400.0 * x[0];
        h[(1, 0)] = -400.0 * x[0];
        h[(1, 1)] = 200.0;
    }
}

/// $\tfrac12 x^\top A x - b^\top x$ with $A$ a badly scaled SPD chain
/// (diagonal weights spanning four decades) as springs between neighbours.
struct Quadratic {
    dofs: Vec<[usize; 2]>,
    weight: Vec<f64>,
    load: Vec<f64>,
}

impl Quadratic {
    fn new(n: usize) -> Self {
        Self {
            dofs: (0..n - 1).map(|i| [i, i + 1]).collect(),
            weight: (0..n)
                .map(|i| 10f64.powf(4.0 * i as f64 / n as f64))
                .collect(),
            load: (0..n).map(|i| (i as f64 * 0.7).sin()).collect(),
        }
    }

    /// The dense A and b of the same energy.
    fn dense(&self) -> (DMatrix<f64>, DVector<f64>) {
        let n = self.weight.len();
        let mut a = DMatrix::zeros(n, n);
        for (e, &[i, j]) in self.dofs.iter().enumerate() {
            a[(i, i)] += 1.0;
            a[(j, j)] += 1.0;
            a[(i, j)] -= 1.0;
            a[(j, i)] -= 1.0;
            a[(i, i)] += self.weight[e];
            if e + 1 == self.dofs.len() {
                a[(j, j)] += self.weight[j];
            }
        }
        (a, DVector::from_vec(self.load.clone()))
    }

    fn local(&self, e: usize) -> ([f64; 2], [f64; 2]) {
        let [i, j] = self.dofs[e];
        let last = e + 1 == self.dofs.len();
        let diag = [self.weight[i], if last { self.weight[j] } else { 0.0 }];
        let load = [self.load[i], if last { self.load[j] } else { 0.0 }];
        (diag, load)
    }
}

impl ElementEnergy for Quadratic {
    fn num_elements(&self) -> usize {
        self.dofs.len()
    }
    fn element_dofs(&self, e: usize) -> &[usize] {
        &self.dofs[e]
    }
    fn element_value(&self, e: usize, x: &[f64]) -> f64 {
        let (d, b) = self.local(e);
        0.5 * (x[0] - x[1]).powi(2) + 0.5 * (d[0] * x[0] * x[0] + d[1] * x[1] * x[1])
            - b[0] * x[0]
            - b[1] * x[1]
    }
    fn element_gradient_into(&self, e: usize, x: &[f64], g: &mut [f64]) {
        let (d, b) = self.local(e);
        g[0] = (x[0] - x[1]) + d[0] * x[0] - b[0];
        g[1] = (x[1] - x[0]) + d[1] * x[1] - b[1];
    }
    fn element_hessian_into(&self, e: usize, _x: &[f64], mut h: DMatrixViewMut<'_, f64>) {
        let (d, _) = self.local(e);
        h[(0, 0)] = 1.0 + d[0];
        h[(1, 1)] = 1.0 + d[1];
        h[(0, 1)] = -1.0;
        h[(1, 0)] = -1.0;
    }
}

/// $-\ln(1 - x_0) - 2x_0 + x_1^2$, `+∞` for $x_0 \ge 1$ (minimum at
/// $(1/2, 0)$), counting evaluations at infeasible points.
struct Barrier {
    infeasible_evaluations: AtomicUsize,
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
        -(1.0 - x[0]).ln() - 2.0 * x[0] + x[1] * x[1]
    }
    fn element_gradient_into(&self, _e: usize, x: &[f64], g: &mut [f64]) {
        g[0] = 1.0 / (1.0 - x[0]) - 2.0;
        g[1] = 2.0 * x[1];
    }
    fn element_hessian_into(&self, _e: usize, x: &[f64], mut h: DMatrixViewMut<'_, f64>) {
        h[(0, 0)] = (1.0 - x[0]).powi(-2);
        h[(1, 1)] = 2.0;
    }
}

/// $x_0^2 + x_1^2$, `+∞` for $x_0 < 1/2$; or with a NaN in the gradient of
/// $x_1$; or with the wrong gradient $2x_0 + 1$.
enum Faulty {
    Wall,
    NanGradient,
    WrongGradient,
}

impl ElementEnergy for Faulty {
    fn num_elements(&self) -> usize {
        1
    }
    fn element_dofs(&self, _e: usize) -> &[usize] {
        &[0, 1]
    }
    fn element_value(&self, _e: usize, x: &[f64]) -> f64 {
        match self {
            Faulty::Wall if x[0] < 0.5 => f64::INFINITY,
            _ => x[0] * x[0] + x[1] * x[1],
        }
    }
    fn element_gradient_into(&self, _e: usize, x: &[f64], g: &mut [f64]) {
        g[0] = 2.0 * x[0];
        g[1] = 2.0 * x[1];
        match self {
            Faulty::NanGradient => g[1] = f64::NAN,
            Faulty::WrongGradient => g[0] += 1.0,
            Faulty::Wall => {}
        }
    }
    fn element_hessian_into(&self, _e: usize, _x: &[f64], mut h: DMatrixViewMut<'_, f64>) {
        h[(0, 0)] = 2.0;
        h[(1, 1)] = 2.0;
    }
}

fn objective<E: ElementEnergy>(energy: E, num_dofs: usize) -> EnergyObjective<E> {
    let pattern = HessianPattern::new(&energy, num_dofs);
    EnergyObjective::new(energy, pattern, PsdProjection::None)
}

fn options(scaling: InitialScaling, tolerance: f64) -> LbfgsOptions {
    LbfgsOptions {
        gradient_tolerance: tolerance,
        scaling,
        ..Default::default()
    }
}

#[test]
fn rosenbrock_reaches_its_minimum_with_both_scalings() {
    for scaling in [InitialScaling::Scalar, InitialScaling::HessianDiagonal] {
        let n = 10;
        let mut obj = objective(Rosenbrock::new(n), n);
        let mut x: Vec<f64> = (0..n)
            .map(|i| if i % 2 == 0 { -1.2 } else { 1.0 })
            .collect();
        let report = minimize(&mut obj, &mut x, &options(scaling, 1e-10)).unwrap();
        assert!(report.gradient_norm <= 1e-10);
        // Near the minimum E ≈ ½ δᵀHδ with λ_min(H) > 0.3, so ‖δ‖ ≲ ‖g‖/0.3.
        let err = x.iter().map(|v| (v - 1.0).abs()).fold(0.0, f64::max);
        assert!(err < 1e-8, "{scaling:?}: max |x − 1| = {err:e}");
        assert!(
            report.energy < 1e-18,
            "{scaling:?}: E = {:e}",
            report.energy
        );
        assert_eq!(report.history.len(), report.iterations + 1);
        assert!(
            report.iterations < 500,
            "{scaling:?}: {}",
            report.iterations
        );
    }
}

#[test]
fn quadratic_matches_the_direct_solve() {
    let n = 60;
    let energy = Quadratic::new(n);
    let (a, b) = energy.dense();
    let exact = a.clone().cholesky().unwrap().solve(&b);
    let mut obj = objective(energy, n);
    for scaling in [InitialScaling::Scalar, InitialScaling::HessianDiagonal] {
        let mut x = vec![0.0; n];
        let report = minimize(&mut obj, &mut x, &options(scaling, 1e-10)).unwrap();
        // ‖x − x*‖ ≤ ‖A⁻¹‖ ‖g‖ ≤ ‖g‖ (λ_min(A) ≥ 1 here).
        let err = (DVector::from_vec(x) - &exact).norm();
        assert!(err <= 1e-10, "{scaling:?}: ‖x − x*‖ = {err:e}");
        assert!(
            report.skipped_updates == 0,
            "a convex quadratic always has sᵀy > 0"
        );
    }
}

#[test]
fn jacobi_scaling_needs_fewer_iterations_on_a_badly_scaled_problem() {
    let n = 60;
    let mut obj = objective(Quadratic::new(n), n);
    let mut iterations = Vec::new();
    for scaling in [InitialScaling::Scalar, InitialScaling::HessianDiagonal] {
        let mut x = vec![0.0; n];
        iterations.push(
            minimize(&mut obj, &mut x, &options(scaling, 1e-10))
                .unwrap()
                .iterations,
        );
    }
    assert!(iterations[1] < iterations[0], "{iterations:?}");
}

#[test]
fn agrees_with_newton_and_keeps_pinned_dofs() {
    let (energy, x0) = spring_system(30, 80, Profile::Quartic, 0.5, 3);
    let pinned = [4, 5, 6, 40];
    let pattern = HessianPattern::with_removed_dofs(&energy, x0.len(), &pinned);
    let mut obj = EnergyObjective::new(energy, pattern, PsdProjection::None);
    let start: Vec<f64> = x0.iter().map(|v| 1.5 * v + 0.1).collect();
    let mut x_newton = start.clone();
    let newton_options = NewtonOptions {
        gradient_tolerance: 1e-11,
        ..Default::default()
    };
    newton::minimize(&mut obj, &mut x_newton, &newton_options).unwrap();
    let memory = NonZeroUsize::new(5).unwrap();
    let lbfgs_options = LbfgsOptions::from_newton(&newton_options, memory, 5000);
    let mut solver = Lbfgs::new(obj.pattern(), memory);
    // Solved twice with the same solver: the memory is reset between runs.
    for _ in 0..2 {
        let mut x = start.clone();
        let report = solver.minimize(&mut obj, &mut x, &lbfgs_options).unwrap();
        assert!(report.gradient_norm <= 1e-11);
        let diff = x
            .iter()
            .zip(&x_newton)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // Strictly convex (anchors of weight ½): ‖δ‖ ≤ 2‖g‖ for each.
        assert!(diff < 1e-10, "max |x_lbfgs − x_newton| = {diff:e}");
        for &d in &pinned {
            assert_eq!(x[d], start[d], "pinned DOF {d} moved");
        }
    }
}

#[test]
fn infinite_trial_energies_are_rejected() {
    let mut hits = 0;
    for scaling in [InitialScaling::Scalar, InitialScaling::HessianDiagonal] {
        let energy = Barrier {
            infeasible_evaluations: AtomicUsize::new(0),
        };
        let mut obj = objective(energy, 2);
        let mut x = vec![-3.0, 2.0];
        let report = minimize(&mut obj, &mut x, &options(scaling, 1e-10)).unwrap();
        assert!(report.history.iter().all(|r| r.energy.is_finite()));
        assert!(
            (x[0] - 0.5).abs() < 1e-9 && x[1].abs() < 1e-9,
            "{scaling:?}: {x:?}"
        );
        hits += obj.energy.infeasible_evaluations.load(Ordering::Relaxed);
    }
    // The Jacobi start overshoots into x₀ ≥ 1, so the rejection path ran.
    assert!(hits > 0, "no trial point was infeasible");
}

#[test]
fn failures_are_named_errors() {
    let opts = options(InitialScaling::Scalar, 1e-12);
    let mut x = vec![1.0, 1.0];
    match minimize(&mut objective(Faulty::NanGradient, 2), &mut x, &opts) {
        Err(Error::NonFinite { what, index }) => assert_eq!((what, index), ("gradient", 1)),
        other => panic!("expected NonFinite, got {other:?}"),
    }
    let mut x = vec![0.0, 1.0];
    assert!(matches!(
        minimize(&mut objective(Faulty::Wall, 2), &mut x, &opts),
        Err(Error::NonFinite { what: "energy", .. })
    ));
    let mut x = vec![1.0, 1.0];
    assert!(matches!(
        minimize(&mut objective(Faulty::WrongGradient, 2), &mut x, &opts),
        Err(Error::LineSearchFailed { .. })
    ));
    let n = 10;
    let mut x = vec![-1.2; n];
    let capped = LbfgsOptions {
        max_iterations: 3,
        ..opts
    };
    match minimize(&mut objective(Rosenbrock::new(n), n), &mut x, &capped) {
        Err(Error::NotConverged { iterations, .. }) => assert_eq!(iterations, 3),
        other => panic!("expected NotConverged, got {other:?}"),
    }
}

#[test]
fn relative_tolerance_uses_the_caller_scale() {
    let n = 10;
    let mut obj = objective(Rosenbrock::new(n), n);
    let mut x = vec![-1.2; n];
    let opts = LbfgsOptions {
        gradient_tolerance: 1e-14,
        relative_gradient_tolerance: 1e-3,
        gradient_scale: 100.0,
        ..Default::default()
    };
    let report = minimize(&mut obj, &mut x, &opts).unwrap();
    assert!(report.gradient_norm <= 0.1);
    assert!(
        report.gradient_norm > 1e-6,
        "stopped at the relative threshold"
    );
}
