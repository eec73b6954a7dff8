//! Limited-memory BFGS (L-BFGS) minimisation for problems too large to
//! factor (Nocedal & Wright, *Numerical Optimization*, 2nd ed., Alg. 7.4–7.5).
//!
//! The search direction $d = -H_k g$ applies the inverse-Hessian estimate of
//! the last $m$ pairs $s_i = x_{i+1} - x_i$, $y_i = g_{i+1} - g_i$ by the
//! two-loop recursion, starting from $H_k^0 = \gamma_k D^{-1}$ with
//! $\gamma_k = s^\top y / (y^\top D^{-1} y)$ of the newest pair and $D$ the
//! identity ([`InitialScaling::Scalar`]) or the absolute Hessian diagonal at
//! the starting point ([`InitialScaling::HessianDiagonal`], a Jacobi
//! preconditioner that takes care of the very different stiffness of
//! stretching and bending). The step length comes from the same Armijo
//! backtracking as [`Newton`](crate::newton::Newton)'s
//! ([`LineSearchOptions`]): trial energies that are `+∞` or NaN are
//! rejected, and the first trial is capped by the objective's
//! [`max_step`](Objective::max_step). A pair with
//! $s^\top y \le \epsilon\,\|s\|\|y\|$ (no positive curvature along the step,
//! which backtracking alone does not guarantee) is not stored, so $H_k$ stays
//! positive definite; if the direction is nevertheless not a descent
//! direction, the memory is cleared and the step restarts from $H_k^0$.
//!
//! Only [`Objective::value`] and [`Objective::gradient_into`] are evaluated
//! per iteration; [`Objective::hessian_into`] is called once per
//! [`Lbfgs::minimize`] for the diagonal scaling. Removed (pinned) DOFs of the
//! pattern never move.

use std::num::NonZeroUsize;

use crate::assembly::HessianPattern;
use crate::error::{Error, Result};
use crate::newton::{
    Convergence, IterationRecord, LineSearchOptions, NewtonOptions, NewtonReport, Objective,
    free_gradient,
};

/// The initial inverse-Hessian estimate $H^0 = \gamma D^{-1}$.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InitialScaling {
    /// $D = I$ (the classical choice).
    Scalar,
    /// $D = |\operatorname{diag} \nabla^2 E(x_0)|$, entries below
    /// $10^{-12}\max_i D_{ii}$ raised to that floor.
    #[default]
    HessianDiagonal,
}

/// L-BFGS settings. Convergence is declared when
/// $\|g_{\text{free}}\|_2 \le \max(\text{abs}, \text{rel}\cdot\text{scale})$,
/// as for [`NewtonOptions`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LbfgsOptions {
    /// Number $m$ of stored $(s, y)$ pairs.
    pub memory: NonZeroUsize,
    /// Iterations allowed.
    pub max_iterations: usize,
    /// Absolute gradient tolerance.
    pub gradient_tolerance: f64,
    /// Gradient tolerance relative to [`gradient_scale`](Self::gradient_scale).
    pub relative_gradient_tolerance: f64,
    /// Caller-given force scale of the relative test; `0` disables it.
    pub gradient_scale: f64,
    /// Also converged below this fraction of the starting gradient norm
    /// (`0` disables it), as [`NewtonOptions::start_relative_tolerance`].
    pub start_relative_tolerance: f64,
    /// Fraction $\theta$ of the largest feasible step the line search may
    /// start from.
    pub max_step_fraction: f64,
    /// Armijo backtracking settings.
    pub line_search: LineSearchOptions,
    /// Initial inverse-Hessian estimate.
    pub scaling: InitialScaling,
}

impl Default for LbfgsOptions {
    /// $m = 10$, 10 000 iterations, gradient tolerance $10^{-8}$ (absolute
    /// only), $\theta = 0.9$, Hessian-diagonal scaling.
    fn default() -> Self {
        Self {
            memory: NonZeroUsize::new(10).expect("10 > 0"),
            max_iterations: 10_000,
            gradient_tolerance: 1e-8,
            relative_gradient_tolerance: 0.0,
            gradient_scale: 0.0,
            start_relative_tolerance: 0.0,
            max_step_fraction: 0.9,
            line_search: LineSearchOptions::default(),
            scaling: InitialScaling::HessianDiagonal,
        }
    }
}

impl LbfgsOptions {
    /// The tolerances and line search of `newton`, with `memory` pairs and
    /// `max_iterations` iterations.
    pub fn from_newton(
        newton: &NewtonOptions,
        memory: NonZeroUsize,
        max_iterations: usize,
    ) -> Self {
        Self {
            memory,
            max_iterations,
            gradient_tolerance: newton.gradient_tolerance,
            relative_gradient_tolerance: newton.relative_gradient_tolerance,
            gradient_scale: newton.gradient_scale,
            start_relative_tolerance: newton.start_relative_tolerance,
            max_step_fraction: newton.max_step_fraction,
            line_search: newton.line_search,
            scaling: InitialScaling::default(),
        }
    }

    /// The gradient-norm threshold $\max(\text{abs}, \text{rel}\cdot\text{scale})$.
    pub fn gradient_threshold(&self) -> f64 {
        self.gradient_tolerance
            .max(self.relative_gradient_tolerance * self.gradient_scale)
    }
}

/// The outcome of a converged L-BFGS run.
#[derive(Debug, Clone, PartialEq)]
pub struct LbfgsReport {
    /// Iterations (accepted steps) taken.
    pub iterations: usize,
    /// Final energy.
    pub energy: f64,
    /// Final $\|g_{\text{free}}\|_2$.
    pub gradient_norm: f64,
    /// Energy evaluations, line-search trials included.
    pub value_evaluations: usize,
    /// Gradient evaluations.
    pub gradient_evaluations: usize,
    /// Halvings done by the line search, summed over iterations.
    pub line_search_steps: usize,
    /// Pairs not stored for lack of positive curvature.
    pub skipped_updates: usize,
    /// Times the memory was cleared because $d$ was not a descent direction.
    pub restarts: usize,
    /// Every iterate, the final one included (`shift` is always 0).
    pub history: Vec<IterationRecord>,
}

impl From<LbfgsReport> for NewtonReport {
    /// The report in Newton's shape, for callers that take either solver:
    /// no factorisations, shifts or projections.
    fn from(r: LbfgsReport) -> Self {
        NewtonReport {
            iterations: r.iterations,
            energy: r.energy,
            gradient_norm: r.gradient_norm,
            line_search_steps: r.line_search_steps,
            shifts_used: 0,
            projections_used: 0,
            max_shift: 0.0,
            factorisations: 0,
            cg_iterations: 0,
            coarse_updates: 0,
            converged: Convergence::Gradient,
            history: r.history,
        }
    }
}

/// An L-BFGS minimiser for one [`HessianPattern`], holding the pair memory
/// and all work vectors (reused across calls).
#[derive(Debug)]
pub struct Lbfgs {
    /// `s` pairs, ring buffer of `memory` reduced vectors.
    s: Vec<Vec<f64>>,
    /// `y` pairs, same order.
    y: Vec<Vec<f64>>,
    /// 1 / (sᵀy) per stored pair.
    rho: Vec<f64>,
    /// Two-loop coefficients.
    alpha: Vec<f64>,
    /// Index of the oldest stored pair and number stored.
    head: usize,
    stored: usize,
    /// Diagonal D⁻¹ of the initial estimate (reduced).
    inv_diagonal: Vec<f64>,
    /// Whether D = I ([`InitialScaling::Scalar`]).
    scalar: bool,
    values: Vec<f64>,
    grad: Vec<f64>,
    grad_free: Vec<f64>,
    grad_free_new: Vec<f64>,
    dir_free: Vec<f64>,
    dx: Vec<f64>,
    trial: Vec<f64>,
}

impl Lbfgs {
    /// Prepares a minimiser for objectives on `pattern` with `memory` pairs.
    pub fn new(pattern: &HessianPattern, memory: NonZeroUsize) -> Self {
        let (n, m, k) = (pattern.num_dofs(), pattern.num_free(), memory.get());
        Self {
            s: vec![vec![0.0; m]; k],
            y: vec![vec![0.0; m]; k],
            rho: vec![0.0; k],
            alpha: vec![0.0; k],
            head: 0,
            stored: 0,
            inv_diagonal: vec![1.0; m],
            scalar: true,
            values: Vec::new(),
            grad: vec![0.0; n],
            grad_free: vec![0.0; m],
            grad_free_new: vec![0.0; m],
            dir_free: vec![0.0; m],
            dx: vec![0.0; n],
            trial: vec![0.0; n],
        }
    }

    /// The memory $m$.
    pub fn memory(&self) -> usize {
        self.s.len()
    }

    /// Minimises `objective` from `x`, which holds the final iterate on
    /// return (also on error: the last accepted iterate). The pair memory
    /// starts empty.
    ///
    /// # Errors
    /// - [`Error::NonFinite`] if the starting energy is not finite
    ///   (`what = "energy"`), or the gradient, the Hessian diagonal or the
    ///   search direction contain NaN or ±∞ (`index` is the DOF, the
    ///   reduced row, or the reduced row).
    /// - [`Error::LineSearchFailed`] if no step length in `max_halvings`
    ///   halvings satisfies the Armijo condition, from the quasi-Newton
    ///   direction and again from the restarted one.
    /// - [`Error::NotConverged`] after `max_iterations` iterations.
    ///
    /// # Panics
    /// If `x`, the objective's pattern or `options.memory` do not match this
    /// solver's.
    #[track_caller]
    pub fn minimize<O: Objective + ?Sized>(
        &mut self,
        objective: &mut O,
        x: &mut [f64],
        options: &LbfgsOptions,
    ) -> Result<LbfgsReport> {
        let pattern = objective.pattern();
        assert_eq!(x.len(), self.grad.len(), "x has the wrong length");
        assert_eq!(pattern.num_dofs(), self.grad.len(), "pattern mismatch");
        assert_eq!(pattern.num_free(), self.grad_free.len(), "pattern mismatch");
        assert_eq!(options.memory.get(), self.memory(), "memory mismatch");
        let mut threshold = options.gradient_threshold();
        let ls = &options.line_search;
        self.head = 0;
        self.stored = 0;

        let mut energy = objective.value(x);
        if !energy.is_finite() {
            return Err(Error::NonFinite {
                what: "energy",
                index: 0,
            });
        }
        let mut report = LbfgsReport {
            iterations: 0,
            energy,
            gradient_norm: f64::NAN,
            value_evaluations: 1,
            gradient_evaluations: 0,
            line_search_steps: 0,
            skipped_updates: 0,
            restarts: 0,
            history: Vec::new(),
        };
        self.initial_diagonal(objective, x, options.scaling)?;
        free_gradient(objective, x, &mut self.grad, &mut self.grad_free)?;
        report.gradient_evaluations += 1;

        for iteration in 0..=options.max_iterations {
            let gradient_norm = norm2(&self.grad_free);
            if iteration == 0 {
                threshold = threshold.max(options.start_relative_tolerance * gradient_norm);
            }
            report.iterations = iteration;
            report.energy = energy;
            report.gradient_norm = gradient_norm;
            report.history.push(IterationRecord {
                energy,
                gradient_norm,
                step_length: 0.0,
                slope: 0.0,
                shift: 0.0,
                projected: false,
            });
            tracing::trace!(iteration, energy, gradient_norm, "l-bfgs iterate");
            if gradient_norm <= threshold {
                return Ok(report);
            }
            if iteration == options.max_iterations {
                break;
            }
            let fail = |steps| Error::LineSearchFailed {
                iteration,
                steps,
                energy,
                gradient_norm,
            };

            // A quasi-Newton step; on failure, one restart from H⁰.
            let mut accepted = None;
            for attempt in 0..2 {
                if attempt == 1 {
                    if self.stored == 0 {
                        break;
                    }
                    self.head = 0;
                    self.stored = 0;
                    report.restarts += 1;
                }
                self.direction();
                if let Some(i) = self.dir_free.iter().position(|d| !d.is_finite()) {
                    return Err(Error::NonFinite {
                        what: "search direction",
                        index: i,
                    });
                }
                let slope = dot(&self.grad_free, &self.dir_free);
                if slope.is_nan() || slope >= 0.0 {
                    continue;
                }
                self.dx.fill(0.0);
                objective
                    .pattern()
                    .scatter_free(&self.dir_free, &mut self.dx);
                let t_max = objective.max_step(x, &self.dx);
                let mut alpha = 1.0f64.min(options.max_step_fraction * t_max);
                if alpha.is_nan() || alpha <= 0.0 {
                    return Err(fail(0));
                }
                let noise = ls.relative_energy_noise * energy.abs();
                for halvings in 0..=ls.max_halvings {
                    for ((t, &xi), &di) in self.trial.iter_mut().zip(x.iter()).zip(&self.dx) {
                        *t = xi + alpha * di;
                    }
                    let e = objective.value(&self.trial);
                    report.value_evaluations += 1;
                    if e.is_finite() && e <= energy + ls.armijo_c1 * alpha * slope + noise {
                        accepted = Some((e, alpha, halvings, slope));
                        break;
                    }
                    alpha *= 0.5;
                }
                if accepted.is_some() {
                    break;
                }
            }
            let Some((new_energy, alpha, halvings, slope)) = accepted else {
                return Err(fail(ls.max_halvings));
            };
            report.line_search_steps += halvings;
            if let Some(last) = report.history.last_mut() {
                last.step_length = alpha;
                last.slope = slope;
            }
            free_gradient(
                objective,
                &self.trial,
                &mut self.grad,
                &mut self.grad_free_new,
            )?;
            report.gradient_evaluations += 1;
            x.copy_from_slice(&self.trial);
            energy = new_energy;
            if !self.store_pair(alpha) {
                report.skipped_updates += 1;
            }
            std::mem::swap(&mut self.grad_free, &mut self.grad_free_new);
        }
        Err(Error::NotConverged {
            iterations: options.max_iterations,
            gradient_norm: report.gradient_norm,
            tolerance: threshold,
        })
    }

    /// Fills `inv_diagonal` with D⁻¹.
    fn initial_diagonal<O: Objective + ?Sized>(
        &mut self,
        objective: &mut O,
        x: &[f64],
        scaling: InitialScaling,
    ) -> Result<()> {
        self.scalar = scaling == InitialScaling::Scalar;
        match scaling {
            InitialScaling::Scalar => self.inv_diagonal.fill(1.0),
            InitialScaling::HessianDiagonal => {
                let pattern = objective.pattern();
                if self.values.len() != pattern.nnz() {
                    self.values = pattern.new_values();
                }
                objective.hessian_into(x, &mut self.values);
                let slots = objective.pattern().diagonal_slots();
                for (r, (d, &slot)) in self.inv_diagonal.iter_mut().zip(slots).enumerate() {
                    let v = self.values[slot];
                    if !v.is_finite() {
                        return Err(Error::NonFinite {
                            what: "Hessian diagonal",
                            index: r,
                        });
                    }
                    *d = v.abs();
                }
                let largest = self.inv_diagonal.iter().fold(0.0f64, |m, &d| m.max(d));
                let floor = if largest > 0.0 { 1e-12 * largest } else { 1.0 };
                for d in &mut self.inv_diagonal {
                    *d = 1.0 / d.max(floor);
                }
            }
        }
        Ok(())
    }

    /// `dir_free = −H g` by the two-loop recursion (Nocedal & Wright,
    /// Alg. 7.4).
    fn direction(&mut self) {
        let k = self.s.len();
        let q = &mut self.dir_free;
        q.copy_from_slice(&self.grad_free);
        for j in (0..self.stored).rev() {
            let i = (self.head + j) % k;
            let a = self.rho[i] * dot(&self.s[i], q);
            self.alpha[i] = a;
            axpy(-a, &self.y[i], q);
        }
        let gamma = if self.stored > 0 {
            let newest = (self.head + self.stored - 1) % k;
            let y = &self.y[newest];
            let y_dy: f64 = y
                .iter()
                .zip(&self.inv_diagonal)
                .map(|(y, d)| y * y * d)
                .sum();
            1.0 / (self.rho[newest] * y_dy)
        } else if self.scalar {
            // No curvature information yet: a first step of at most unit
            // length.
            1.0 / norm2(&self.grad_free).max(1.0)
        } else {
            // The Jacobi step.
            1.0
        };
        for (r, d) in q.iter_mut().zip(&self.inv_diagonal) {
            *r *= gamma * d;
        }
        for j in 0..self.stored {
            let i = (self.head + j) % k;
            let b = self.rho[i] * dot(&self.y[i], q);
            axpy(self.alpha[i] - b, &self.s[i], q);
        }
        for r in q.iter_mut() {
            *r = -*r;
        }
    }

    /// Stores s = α d, y = g_new − g if sᵀy > ε‖s‖‖y‖; returns whether it
    /// did.
    fn store_pair(&mut self, alpha: f64) -> bool {
        let k = self.s.len();
        let slot = if self.stored < k {
            (self.head + self.stored) % k
        } else {
            self.head
        };
        let (s, y) = (&mut self.s[slot], &mut self.y[slot]);
        for (si, &di) in s.iter_mut().zip(&self.dir_free) {
            *si = alpha * di;
        }
        for ((yi, &gn), &g) in y.iter_mut().zip(&self.grad_free_new).zip(&self.grad_free) {
            *yi = gn - g;
        }
        let sy = dot(s, y);
        if sy.is_nan() || sy <= 1e-12 * norm2(s) * norm2(y) {
            return false;
        }
        self.rho[slot] = 1.0 / sy;
        if self.stored < k {
            self.stored += 1;
        } else {
            self.head = (self.head + 1) % k;
        }
        true
    }
}

/// One-shot [`Lbfgs::minimize`].
///
/// # Errors
/// As [`Lbfgs::minimize`].
pub fn minimize<O: Objective + ?Sized>(
    objective: &mut O,
    x: &mut [f64],
    options: &LbfgsOptions,
) -> Result<LbfgsReport> {
    Lbfgs::new(objective.pattern(), options.memory).minimize(objective, x, options)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm2(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}
