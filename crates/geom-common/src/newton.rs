//! Newton minimisation with a backtracking line search.
//!
//! Each iteration assembles the gradient $g$ and the (reduced) Hessian $H$,
//! factors $H$ (when it is not positive definite, falling back to
//! $H + \tau D$, see [`SparseCholesky::factor_with_shift`], or first to the
//! objective's per-element projected Hessian, see [`IndefiniteHessian`]),
//! solves $H\,\delta = -g$ and
//! backtracks along $\delta$ from $\alpha_0 = \min(1, \theta\,t_{\max})$, with
//! $t_{\max}$ the objective's largest feasible step and $\theta$
//! [`NewtonOptions::max_step_fraction`], halving $\alpha$ until the Armijo
//! condition
//! $E(x + \alpha\delta) \le E(x) + c_1 \alpha\, g^\top\delta$ holds with a
//! finite energy. Infeasible trial points (energy $+\infty$) and NaNs are
//! thus rejected. Removed (pinned) DOFs of the objective's
//! [`HessianPattern`] never move.
//!
//! The solver object [`Newton`] keeps the symbolic factorisation and all
//! buffers, so repeated solves on one pattern (load stepping) reuse them.
//!
//! With [`NewtonSolve::ReuseFactor`] it also keeps the last numeric factor:
//! an iteration solves $H\,\delta = -g$ with the current, exact $H$ by
//! conjugate gradients preconditioned with that factor
//! ([`crate::conjugate_gradient`]), and factors $H$ only when that does not
//! converge within the iteration budget, meets negative curvature or gives
//! no descent direction, or when the last solve needed more than half its
//! budget (the factor has aged). The budget is at most half the cost of a
//! factorisation ([`SparseCholesky::iterations_per_factorisation`]), and
//! systems where that is less than two iterations always factor.
//! Consecutive time steps of a dynamic simulation have nearly the same
//! Hessian, so most steps then do no factorisation at all. Their first
//! corrections are alike too: the first solve of a run starts from the
//! previous run's first direction, scaled to its best multiple
//! ([`CgStart::Guess`]); later solves start from δ = 0.
//!
//! With [`NewtonSolve::TwoLevel`] an iteration solves by conjugate gradients
//! preconditioned with a two-level cycle ([`crate::two_level`], given by
//! [`Newton::set_two_level`]) and never factors unless the cycle cannot be
//! formed or the solve fails. The first iteration of a run forms the coarse
//! operator; later ones keep it and take only the new matrix into the
//! smoother, until a solve needs more iterations per decade of residual
//! reduction than the first solve after the last coarse update. An exact Hessian found not positive definite (a non-positive
//! diagonal entry, a coarse operator that does not factor, or negative
//! curvature in the iteration) is replaced by the projected one as with
//! [`IndefiniteHessian::Project`].
//!
//! The solves are inexact Newton steps. The first iteration of a solve aims
//! at a residual of half the gradient threshold, so that a step that can
//! converge in one iteration (a small time step) does; later ones aim at
//! the forcing term of Eisenstat and Walker (1996, choice 2),
//! $\eta_k = 0.9\,(\|g_k\|/\|g_{k-1}\|)^2$ relative to $\|g_k\|$, capped
//! at $\eta_{\max}$ and again not below half the threshold. A two-level run's
//! first iteration aims at $\eta_{\max}$ instead (or the threshold if that
//! is looser): it is no time step that one iteration may finish. A solve that
//! misses its aim within the budget is still used if its residual is below
//! $\eta_{\max}\|g_k\|$, unless it started from a guess (then the factor
//! is refactored at once).

use crate::assembly::{Assembler, ElementEnergy, HessianPattern, PsdProjection};
use crate::conjugate_gradient::{CgStart, CgStop, ConjugateGradient, PreconditionedOperator};
use crate::error::{Error, Result};
use crate::linear_solver::{ShiftOptions, ShiftOutcome, ShiftWeights, SparseCholesky};
use crate::two_level::TwoLevel;

/// What Newton's method minimises: value, gradient and Hessian values on a
/// fixed [`HessianPattern`].
///
/// Vectors `x`, `grad` and `dx` are full length
/// ([`HessianPattern::num_dofs`]); Hessian values are the pattern's lower
/// triangle of the reduced Hessian. Methods take `&mut self` so
/// implementations can keep workspaces such as an [`Assembler`].
pub trait Objective {
    /// The Hessian pattern, including which DOFs are removed.
    fn pattern(&self) -> &HessianPattern;

    /// $E(x)$; `+∞` if `x` is infeasible.
    fn value(&mut self, x: &[f64]) -> f64;

    /// Writes $\nabla E(x)$ into `grad`.
    fn gradient_into(&mut self, x: &[f64], grad: &mut [f64]);

    /// Writes the Hessian values at `x` into `values`.
    fn hessian_into(&mut self, x: &[f64], values: &mut [f64]);

    /// $E(x)$, with the gradient into `grad` and the Hessian values into
    /// `values`, in one pass that shares work between them, if the objective
    /// has one; `None` (the default) otherwise. Newton starts with it.
    fn value_gradient_hessian_into(
        &mut self,
        _x: &[f64],
        _grad: &mut [f64],
        _values: &mut [f64],
    ) -> Option<f64> {
        None
    }

    /// Writes the Hessian at `x` assembled from element blocks projected as
    /// `projection` says, and returns `true`; returns `false` (the default)
    /// if the objective has no per-element form to project.
    fn projected_hessian_into(
        &mut self,
        _x: &[f64],
        _projection: PsdProjection,
        _values: &mut [f64],
    ) -> bool {
        false
    }

    /// Largest $t$ such that $x + s\,dx$ is feasible for all $0 \le s < t$;
    /// `+∞` (the default) when there is no constraint.
    fn max_step(&mut self, _x: &[f64], _dx: &[f64]) -> f64 {
        f64::INFINITY
    }
}

/// An [`ElementEnergy`] assembled on its pattern: the direct way to hand an
/// energy to [`Newton`].
#[derive(Debug, Clone)]
pub struct EnergyObjective<E> {
    /// The energy.
    pub energy: E,
    /// Projection applied to element Hessians at assembly.
    pub projection: PsdProjection,
    assembler: Assembler,
}

impl<E: ElementEnergy> EnergyObjective<E> {
    /// Wraps `energy` with the pattern built from it.
    ///
    /// # Panics
    /// If the pattern was built for a different number of elements.
    #[track_caller]
    pub fn new(energy: E, pattern: HessianPattern, projection: PsdProjection) -> Self {
        assert_eq!(energy.num_elements(), pattern.num_elements());
        Self {
            energy,
            projection,
            assembler: Assembler::new(pattern),
        }
    }

    /// The assembler (for evaluations outside Newton).
    pub fn assembler(&mut self) -> &mut Assembler {
        &mut self.assembler
    }
}

impl<E: ElementEnergy> Objective for EnergyObjective<E> {
    fn pattern(&self) -> &HessianPattern {
        self.assembler.pattern()
    }
    fn value(&mut self, x: &[f64]) -> f64 {
        self.assembler.value(&self.energy, x)
    }
    fn gradient_into(&mut self, x: &[f64], grad: &mut [f64]) {
        self.assembler.gradient_into(&self.energy, x, grad)
    }
    fn hessian_into(&mut self, x: &[f64], values: &mut [f64]) {
        self.assembler
            .hessian_into(&self.energy, x, self.projection, values)
    }
    fn value_gradient_hessian_into(
        &mut self,
        x: &[f64],
        grad: &mut [f64],
        values: &mut [f64],
    ) -> Option<f64> {
        Some(self.assembler.value_gradient_hessian_into(
            &self.energy,
            x,
            self.projection,
            grad,
            values,
        ))
    }
    fn projected_hessian_into(
        &mut self,
        x: &[f64],
        projection: PsdProjection,
        values: &mut [f64],
    ) -> bool {
        self.assembler
            .hessian_into(&self.energy, x, projection, values);
        true
    }
    fn max_step(&mut self, x: &[f64], dx: &[f64]) -> f64 {
        self.assembler.max_step(&self.energy, x, dx)
    }
}

/// Backtracking line search settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineSearchOptions {
    /// Armijo constant $c_1 \in (0, 1)$.
    pub armijo_c1: f64,
    /// Halvings tried before the line search fails.
    pub max_halvings: usize,
    /// Energy increase tolerated as rounding noise, relative to $|E(x)|$:
    /// near a minimum the predicted decrease falls below the rounding error
    /// of $E$ and the exact Armijo test would reject every step.
    pub relative_energy_noise: f64,
}

impl Default for LineSearchOptions {
    /// $c_1 = 10^{-4}$, 40 halvings, noise $16\varepsilon_{\text{mach}}$.
    fn default() -> Self {
        Self {
            armijo_c1: 1e-4,
            max_halvings: 40,
            relative_energy_noise: 16.0 * f64::EPSILON,
        }
    }
}

/// What Newton does in an iteration whose Hessian is not positive definite.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum IndefiniteHessian {
    /// Factor $H + \tau D$ for growing $\tau$
    /// ([`SparseCholesky::factor_with_shift`]).
    #[default]
    Shift,
    /// Use the objective's Hessian with every element block projected
    /// ([`Objective::projected_hessian_into`]), shifted in turn if that is
    /// not positive definite either. Iterations whose exact Hessian is
    /// positive definite keep it, so the convergence near a stable
    /// equilibrium stays quadratic; projecting in every iteration instead
    /// (the objective's own projection) changes the Hessian also there and
    /// can make the convergence linear.
    Project(PsdProjection),
}

/// How a Newton iteration solves $H\,\delta = -g$.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum NewtonSolve {
    /// Factor the Hessian of every iteration.
    #[default]
    Factor,
    /// Conjugate gradients on the exact Hessian, preconditioned by the last
    /// factorisation (module docs); the Hessian is factored when they fail.
    ReuseFactor {
        /// Conjugate-gradient iterations before the solve gives up and
        /// factors.
        max_iterations: usize,
        /// Largest forcing term $\eta_{\max}$: the relative residual an
        /// iteration far from convergence may stop at.
        max_forcing: f64,
    },
    /// Conjugate gradients on the Hessian preconditioned by the solver's
    /// two-level cycle ([`Newton::set_two_level`], [`crate::two_level`]),
    /// for systems too large to factor in every iteration (module docs).
    TwoLevel {
        /// Conjugate-gradient iterations before the solve gives up (and the
        /// iteration factors the Hessian after all).
        max_iterations: usize,
        /// Largest forcing term $\eta_{\max}$, as for
        /// [`NewtonSolve::ReuseFactor`].
        max_forcing: f64,
    },
}

impl NewtonSolve {
    /// [`NewtonSolve::ReuseFactor`] with 10 iterations and
    /// $\eta_{\max} = 10^{-2}$.
    pub const REUSE_FACTOR: Self = Self::ReuseFactor {
        max_iterations: 10,
        max_forcing: 1e-2,
    };

    /// [`NewtonSolve::TwoLevel`] with 200 iterations and
    /// $\eta_{\max} = 10^{-1}$. The loose cap pays where the nonlinearity,
    /// not the linear solve, sets the Newton iteration count: for ten load
    /// cases of the 23k-point bar, each from the last one's equilibrium,
    /// 10⁻³, 10⁻² and 10⁻¹ took 13, 13 and 14 iterations on the sixth case,
    /// and the ten took 23.8 s at 10⁻² against 19.2 s at 10⁻¹.
    pub const TWO_LEVEL: Self = Self::TwoLevel {
        max_iterations: 200,
        max_forcing: 1e-1,
    };

    fn max_forcing(&self) -> Option<f64> {
        match *self {
            Self::Factor => None,
            Self::ReuseFactor { max_forcing, .. } | Self::TwoLevel { max_forcing, .. } => {
                Some(max_forcing)
            }
        }
    }
}

/// Newton settings. Convergence is declared when
/// $\|g_{\text{free}}\|_2 \le \max(\text{abs}, \text{rel}\cdot\text{scale})$ or
/// when an accepted step satisfies
/// $\|\alpha\delta\|_\infty \le \text{step\_tolerance}\,(1 + \|x\|_\infty)$.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonOptions {
    /// Newton steps allowed.
    pub max_iterations: usize,
    /// Absolute gradient tolerance.
    pub gradient_tolerance: f64,
    /// Gradient tolerance relative to [`gradient_scale`](Self::gradient_scale).
    pub relative_gradient_tolerance: f64,
    /// Caller-given force scale for the relative test, e.g. the norm of the
    /// external load; `0` disables the relative test.
    pub gradient_scale: f64,
    /// Also converged when $\|g\| \le$ this fraction of the gradient norm
    /// at the starting point (a time step's own scale); `0` disables it.
    pub start_relative_tolerance: f64,
    /// Step-size tolerance; `0` disables the step test.
    pub step_tolerance: f64,
    /// Fraction $\theta$ of the largest feasible step the line search may
    /// start from.
    pub max_step_fraction: f64,
    /// Line search settings.
    pub line_search: LineSearchOptions,
    /// Shift fallback for indefinite Hessians.
    pub shift: ShiftOptions,
    /// What to do when the Hessian is not positive definite.
    pub indefinite: IndefiniteHessian,
    /// How each iteration solves for its direction.
    pub solve: NewtonSolve,
}

impl Default for NewtonOptions {
    /// 100 iterations, gradient tolerance $10^{-8}$ (absolute only), step
    /// tolerance $10^{-14}$, $\theta = 0.9$, shift fallback.
    fn default() -> Self {
        Self {
            max_iterations: 100,
            gradient_tolerance: 1e-8,
            relative_gradient_tolerance: 0.0,
            gradient_scale: 0.0,
            start_relative_tolerance: 0.0,
            step_tolerance: 1e-14,
            max_step_fraction: 0.9,
            line_search: LineSearchOptions::default(),
            shift: ShiftOptions::default(),
            indefinite: IndefiniteHessian::Shift,
            solve: NewtonSolve::Factor,
        }
    }
}

impl NewtonOptions {
    /// The gradient-norm threshold $\max(\text{abs}, \text{rel}\cdot\text{scale})$
    /// known before the solve (without the start-relative test).
    pub fn gradient_threshold(&self) -> f64 {
        self.gradient_tolerance
            .max(self.relative_gradient_tolerance * self.gradient_scale)
    }

    /// The threshold of a solve whose starting gradient norm is
    /// `start_gradient`: [`Self::gradient_threshold`] or, if larger,
    /// [`Self::start_relative_tolerance`] × `start_gradient`.
    pub fn threshold_from_start(&self, start_gradient: f64) -> f64 {
        self.gradient_threshold()
            .max(self.start_relative_tolerance * start_gradient)
    }
}

/// Why Newton's method stopped successfully.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Convergence {
    /// The gradient norm fell below the threshold.
    Gradient,
    /// The accepted step fell below the step tolerance.
    StepSize,
}

/// One iterate of a Newton run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationRecord {
    /// Energy at the iterate.
    pub energy: f64,
    /// $\|g_{\text{free}}\|_2$ at the iterate.
    pub gradient_norm: f64,
    /// Accepted step length $\alpha$ from this iterate (`0` for the last).
    pub step_length: f64,
    /// Directional derivative $g^\top d$ along this iterate's search
    /// direction $d$ (`0` for the last): $-g^\top d$ is the energy decrease
    /// the full step predicts to first order.
    pub slope: f64,
    /// Diagonal shift $\tau$ used for this iterate's Hessian (`0` if none).
    pub shift: f64,
    /// Whether this iterate's Hessian was the projected one.
    pub projected: bool,
}

/// The outcome of a converged Newton run.
#[derive(Debug, Clone, PartialEq)]
pub struct NewtonReport {
    /// Newton steps taken.
    pub iterations: usize,
    /// Final energy.
    pub energy: f64,
    /// Final $\|g_{\text{free}}\|_2$.
    pub gradient_norm: f64,
    /// Halvings done by the line search, summed over iterations.
    pub line_search_steps: usize,
    /// Iterations whose Hessian needed a diagonal shift.
    pub shifts_used: usize,
    /// Iterations that used the projected Hessian
    /// ([`IndefiniteHessian::Project`]).
    pub projections_used: usize,
    /// Largest shift used.
    pub max_shift: f64,
    /// Numeric Cholesky factorisations, shifted ones included.
    pub factorisations: usize,
    /// Conjugate-gradient iterations ([`NewtonSolve::ReuseFactor`],
    /// [`NewtonSolve::TwoLevel`]), those of solves that gave up included.
    pub cg_iterations: usize,
    /// Coarse operators formed and factored ([`NewtonSolve::TwoLevel`]).
    pub coarse_updates: usize,
    /// Which criterion stopped the run.
    pub converged: Convergence,
    /// Every iterate, the final one included.
    pub history: Vec<IterationRecord>,
}

/// A Newton minimiser for one [`HessianPattern`], holding the symbolic
/// factorisation and all work vectors.
#[derive(Debug)]
pub struct Newton {
    /// Built on first use: a [`NewtonSolve::TwoLevel`] run may never factor.
    cholesky: Option<SparseCholesky>,
    two_level: Option<TwoLevel>,
    /// Conjugate-gradient iterations per decade of residual reduction of the
    /// first solve after the last coarse update.
    two_level_rate: f64,
    /// The coarse operator has aged: form it again in the next iteration.
    two_level_stale: bool,
    values: Vec<f64>,
    grad: Vec<f64>,
    grad_free: Vec<f64>,
    dx_free: Vec<f64>,
    dx: Vec<f64>,
    trial: Vec<f64>,
    rhs: Vec<f64>,
    cg: ConjugateGradient,
    /// The last run's first search direction (reduced; empty before any).
    first_direction: Vec<f64>,
    /// The factor in `cholesky` has aged: refactor in the next iteration.
    stale: bool,
}

impl Newton {
    /// Prepares a minimiser for objectives on `pattern`. The symbolic
    /// factorisation is done when the first iteration needs it.
    ///
    /// # Errors
    /// None today; the `Result` is kept for symbolic work done up front.
    pub fn new(pattern: &HessianPattern) -> Result<Self> {
        let (n, m) = (pattern.num_dofs(), pattern.num_free());
        Ok(Self {
            cholesky: None,
            two_level: None,
            two_level_rate: f64::INFINITY,
            two_level_stale: true,
            values: pattern.new_values(),
            grad: vec![0.0; n],
            grad_free: vec![0.0; m],
            dx_free: vec![0.0; m],
            dx: vec![0.0; n],
            trial: vec![0.0; n],
            rhs: vec![0.0; m],
            cg: ConjugateGradient::new(),
            first_direction: Vec::new(),
            stale: false,
        })
    }

    /// Minimises `objective` from `x`, which holds the final iterate on
    /// return (also on error: the last accepted iterate).
    ///
    /// # Errors
    /// - [`Error::NonFinite`] if the starting energy is not finite
    ///   (`what = "energy"`), or the gradient, the Hessian values or the
    ///   search direction contain NaN or ±∞ (`index` is the DOF, the values
    ///   slot, or the reduced row).
    /// - [`Error::LineSearchFailed`] if no step length in
    ///   `max_halvings` halvings satisfies the Armijo condition.
    /// - [`Error::ShiftFallbackFailed`] if no shifted Hessian could be
    ///   factored.
    /// - [`Error::NotConverged`] after `max_iterations` steps.
    ///
    /// # Panics
    /// If `x` or the objective's pattern does not match this solver's.
    #[track_caller]
    pub fn minimize<O: Objective + ?Sized>(
        &mut self,
        objective: &mut O,
        x: &mut [f64],
        options: &NewtonOptions,
    ) -> Result<NewtonReport> {
        let pattern = objective.pattern();
        assert_eq!(x.len(), self.grad.len(), "x has the wrong length");
        assert_eq!(pattern.num_dofs(), self.grad.len(), "pattern mismatch");
        assert_eq!(pattern.nnz(), self.values.len(), "pattern mismatch");
        let mut threshold = options.gradient_threshold();
        let ls = &options.line_search;
        if matches!(options.solve, NewtonSolve::TwoLevel { .. }) && self.two_level.is_none() {
            return Err(Error::InvalidParameter {
                name: "solve",
                value: "TwoLevel".into(),
                reason: "needs a preconditioner (Newton::set_two_level)",
            });
        }

        // The first iteration's value, gradient and Hessian in one pass if
        // the objective has one.
        let (mut energy, mut hessian_at_x) =
            match objective.value_gradient_hessian_into(x, &mut self.grad, &mut self.values) {
                Some(energy) => (energy, true),
                None => (objective.value(x), false),
            };
        if !energy.is_finite() {
            return Err(Error::NonFinite {
                what: "energy",
                index: 0,
            });
        }
        let mut report = NewtonReport {
            iterations: 0,
            energy,
            gradient_norm: f64::NAN,
            line_search_steps: 0,
            shifts_used: 0,
            projections_used: 0,
            max_shift: 0.0,
            factorisations: 0,
            cg_iterations: 0,
            coarse_updates: 0,
            converged: Convergence::Gradient,
            history: Vec::new(),
        };
        // Each run forms its own coarse operator in its first iteration: the
        // last one may be of another problem.
        self.two_level_stale = true;
        let mut previous_gradient_norm = f64::NAN;
        let mut step_converged = false;
        for iteration in 0..=options.max_iterations {
            if hessian_at_x {
                gather_free_gradient(objective.pattern(), &self.grad, &mut self.grad_free)?;
            } else {
                free_gradient(objective, x, &mut self.grad, &mut self.grad_free)?;
            }
            let gradient_norm = norm2(&self.grad_free);
            if iteration == 0 {
                threshold = options.threshold_from_start(gradient_norm);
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
            tracing::debug!(iteration, energy, gradient_norm, "newton iterate");
            if gradient_norm <= threshold || step_converged {
                report.converged = if gradient_norm <= threshold {
                    Convergence::Gradient
                } else {
                    Convergence::StepSize
                };
                return Ok(report);
            }
            if iteration == options.max_iterations {
                break;
            }

            if !hessian_at_x {
                objective.hessian_into(x, &mut self.values);
            }
            hessian_at_x = false;
            check_hessian(&self.values)?;
            let forcing = forcing_term(options, gradient_norm, previous_gradient_norm, threshold);
            previous_gradient_norm = gradient_norm;
            let (mut outcome, mut projected) = (ShiftOutcome::default(), false);
            let solved = match self.two_level_solve(objective, x, options, forcing, &mut report)? {
                Some(used_projection) => {
                    projected = used_projection;
                    report.projections_used += usize::from(projected);
                    true
                }
                None => self.reuse_factor(
                    objective.pattern(),
                    options,
                    forcing,
                    iteration == 0,
                    &mut report,
                ),
            };
            if !solved {
                (outcome, projected) = self.factor(objective, x, options)?;
                self.stale = false;
                report.factorisations += outcome.factorisations;
                report.projections_used += usize::from(projected);
                if outcome.shift > 0.0 {
                    report.shifts_used += 1;
                    report.max_shift = report.max_shift.max(outcome.shift);
                }
                for (d, g) in self.dx_free.iter_mut().zip(&self.grad_free) {
                    *d = -g;
                }
                self.cholesky
                    .as_mut()
                    .expect("factored above")
                    .solve_in_place(&mut self.dx_free);
            }
            if let Some(i) = self.dx_free.iter().position(|d| !d.is_finite()) {
                return Err(Error::NonFinite {
                    what: "search direction",
                    index: i,
                });
            }
            if iteration == 0 && matches!(options.solve, NewtonSolve::ReuseFactor { .. }) {
                self.first_direction.clone_from(&self.dx_free);
            }
            let slope = dot(&self.grad_free, &self.dx_free);
            let fail = |steps| Error::LineSearchFailed {
                iteration,
                steps,
                energy,
                gradient_norm,
            };
            if slope.is_nan() || slope >= 0.0 {
                return Err(fail(0));
            }
            self.dx.fill(0.0);
            objective
                .pattern()
                .scatter_free(&self.dx_free, &mut self.dx);

            let t_max = objective.max_step(x, &self.dx);
            let mut alpha = 1.0f64.min(options.max_step_fraction * t_max);
            if alpha.is_nan() || alpha <= 0.0 {
                return Err(fail(0));
            }
            let noise = ls.relative_energy_noise * energy.abs();
            let mut accepted = None;
            for halvings in 0..=ls.max_halvings {
                for ((t, &xi), &di) in self.trial.iter_mut().zip(x.iter()).zip(&self.dx) {
                    *t = xi + alpha * di;
                }
                let e = objective.value(&self.trial);
                if e.is_finite() && e <= energy + ls.armijo_c1 * alpha * slope + noise {
                    accepted = Some((e, halvings));
                    break;
                }
                alpha *= 0.5;
            }
            let Some((new_energy, halvings)) = accepted else {
                return Err(fail(ls.max_halvings));
            };
            report.line_search_steps += halvings;
            if let Some(last) = report.history.last_mut() {
                last.step_length = alpha;
                last.slope = slope;
                last.shift = outcome.shift;
                last.projected = projected;
            }
            x.copy_from_slice(&self.trial);
            energy = new_energy;
            let step = alpha * norm_inf(&self.dx);
            step_converged = step <= options.step_tolerance * (1.0 + norm_inf(x));
        }
        Err(Error::NotConverged {
            iterations: options.max_iterations,
            gradient_norm: report.gradient_norm,
            tolerance: threshold,
        })
    }
}

impl Newton {
    /// With [`NewtonSolve::ReuseFactor`] and a factor at hand, solves
    /// $H\,\delta = -g$ (Hessian values in `self.values`) by conjugate
    /// gradients preconditioned with it, to relative residual `forcing`,
    /// into `self.dx_free`; returns whether that gave a descent direction.
    /// The `first` iteration of a run starts from the last run's first
    /// direction.
    fn reuse_factor(
        &mut self,
        pattern: &HessianPattern,
        options: &NewtonOptions,
        forcing: f64,
        first: bool,
        report: &mut NewtonReport,
    ) -> bool {
        let NewtonSolve::ReuseFactor {
            max_iterations,
            max_forcing,
        } = options.solve
        else {
            return false;
        };
        // A solve that gives up should cost at most half a factorisation;
        // where that allows fewer than two iterations (small or narrow
        // systems, cheap to factor), factoring is the better deal.
        let Some(cholesky) = self.cholesky.as_mut().filter(|c| c.is_factored()) else {
            return false;
        };
        let max_iterations =
            max_iterations.min((0.5 * cholesky.iterations_per_factorisation()) as usize);
        if max_iterations < 2 || self.stale {
            return false;
        }
        for (b, g) in self.rhs.iter_mut().zip(&self.grad_free) {
            *b = -g;
        }
        let mut operator = FactorPreconditioned {
            pattern,
            values: &self.values,
            cholesky,
        };
        let start = if first && !self.first_direction.is_empty() {
            self.dx_free.copy_from_slice(&self.first_direction);
            CgStart::Guess
        } else {
            CgStart::Zero
        };
        let outcome = self.cg.solve(
            &mut operator,
            &self.rhs,
            &mut self.dx_free,
            start,
            forcing,
            max_iterations,
        );
        report.cg_iterations += outcome.iterations;
        // A solve that needed more than half its budget says the factor has
        // aged: the next iteration refactors.
        self.stale = !outcome.converged() || 2 * outcome.iterations > max_iterations;
        let usable = match outcome.stop {
            CgStop::Converged => true,
            // From a guess, the residual bound may owe more to the guess than
            // to the iteration; and the factor is refactored next iteration
            // anyway, so factoring now gives the better step for the same cost.
            CgStop::MaxIterations => {
                outcome.relative_residual <= max_forcing && start != CgStart::Guess
            }
            CgStop::WorseThanZero | CgStop::NonPositiveCurvature => false,
        };
        usable && dot(&self.grad_free, &self.dx_free) < 0.0
    }

    /// Factors the Hessian in `self.values` as `options.indefinite` says;
    /// returns the factorisation's outcome (the projected attempt's
    /// factorisation counted) and whether the projected Hessian was used.
    fn factor<O: Objective + ?Sized>(
        &mut self,
        objective: &mut O,
        x: &[f64],
        options: &NewtonOptions,
    ) -> Result<(ShiftOutcome, bool)> {
        self.cholesky(objective.pattern())?;
        let cholesky = self.cholesky.as_mut().expect("built above");
        if let IndefiniteHessian::Project(projection) = options.indefinite {
            match cholesky.factor(&self.values) {
                Ok(()) => {
                    let exact = ShiftOutcome {
                        shift: 0.0,
                        factorisations: 1,
                    };
                    return Ok((exact, false));
                }
                Err(Error::NotPositiveDefinite { .. }) => {}
                Err(e) => return Err(e),
            }
            if objective.projected_hessian_into(x, projection, &mut self.values) {
                check_hessian(&self.values)?;
                let mut outcome = cholesky.factor_with_shift(
                    &self.values,
                    ShiftWeights::AbsDiagonal,
                    &options.shift,
                )?;
                outcome.factorisations += 1;
                return Ok((outcome, true));
            }
        }
        let outcome =
            cholesky.factor_with_shift(&self.values, ShiftWeights::AbsDiagonal, &options.shift)?;
        Ok((outcome, false))
    }

    /// The Cholesky solver of `pattern`, its symbolic analysis done on first
    /// use.
    fn cholesky(&mut self, pattern: &HessianPattern) -> Result<&mut SparseCholesky> {
        if self.cholesky.is_none() {
            self.cholesky = Some(SparseCholesky::from_pattern(pattern)?);
        }
        Ok(self.cholesky.as_mut().expect("built above"))
    }

    /// Gives [`NewtonSolve::TwoLevel`] its preconditioner, built on this
    /// solver's pattern.
    ///
    /// # Panics
    /// If `two_level` is of a system of another size.
    #[track_caller]
    pub fn set_two_level(&mut self, two_level: TwoLevel) {
        assert_eq!(two_level.dim(), self.grad_free.len(), "pattern mismatch");
        self.two_level = Some(two_level);
        self.two_level_stale = true;
    }

    /// The two-level preconditioner, if one was set.
    pub fn two_level(&self) -> Option<&TwoLevel> {
        self.two_level.as_ref()
    }

    /// The two-level preconditioner, if one was set, for solves of the
    /// caller's own (an adjoint system at the converged point). The next
    /// [`minimize`](Self::minimize) forms its coarse operator again anyway.
    pub fn two_level_mut(&mut self) -> Option<&mut TwoLevel> {
        self.two_level.as_mut()
    }

    /// With [`NewtonSolve::TwoLevel`], solves $H\,\delta = -g$ (Hessian
    /// values in `self.values`) by conjugate gradients preconditioned with the
    /// two-level cycle, to relative residual `forcing`, into `self.dx_free`.
    /// The coarse operator is formed again only when it has aged (module
    /// docs). An exact Hessian that is not positive definite (a non-positive
    /// diagonal entry, coarse operator or curvature) is replaced by the
    /// projected one if `options.indefinite` allows. Returns whether the
    /// projected Hessian was used, or `None` if no descent direction was found
    /// this way (the iteration then factors).
    fn two_level_solve<O: Objective + ?Sized>(
        &mut self,
        objective: &mut O,
        x: &[f64],
        options: &NewtonOptions,
        forcing: f64,
        report: &mut NewtonReport,
    ) -> Result<Option<bool>> {
        let NewtonSolve::TwoLevel {
            max_iterations,
            max_forcing,
        } = options.solve
        else {
            return Ok(None);
        };
        let Some(two_level) = self.two_level.as_mut() else {
            return Ok(None);
        };
        for (b, g) in self.rhs.iter_mut().zip(&self.grad_free) {
            *b = -g;
        }
        let mut projected = false;
        let mut full = self.two_level_stale || !two_level.is_ready();
        // At most: the exact Hessian with the old and then a new coarse
        // operator, then the projected one.
        for _ in 0..3 {
            let update = if full {
                report.coarse_updates += 1;
                two_level.update(&self.values)
            } else {
                two_level.update_fine(&self.values)
            };
            let indefinite = match update {
                Ok(()) => {
                    let outcome = self.cg.solve(
                        two_level,
                        &self.rhs,
                        &mut self.dx_free,
                        CgStart::Zero,
                        forcing,
                        max_iterations,
                    );
                    report.cg_iterations += outcome.iterations;
                    let usable = outcome.converged()
                        || (outcome.stop == CgStop::MaxIterations
                            && outcome.relative_residual <= max_forcing);
                    if usable && dot(&self.grad_free, &self.dx_free) < 0.0 {
                        // Iterations per decade of reduction; a solve that
                        // needs more than the first one after the coarse
                        // update says the coarse operator has aged (forming it
                        // again at once beat waiting for half again as many:
                        // 21.1–21.5 s against 24.6–24.9 s for six frames of
                        // the 23k-point bar).
                        let decades = -outcome.relative_residual.max(1e-16).log10();
                        let rate = outcome.iterations as f64 / decades.max(0.5);
                        if full {
                            self.two_level_rate = rate;
                        }
                        self.two_level_stale = rate > self.two_level_rate;
                        return Ok(Some(projected));
                    }
                    outcome.stop == CgStop::NonPositiveCurvature
                }
                Err(Error::NotPositiveDefinite { .. }) => true,
                Err(e) => return Err(e),
            };
            if indefinite && !projected {
                let IndefiniteHessian::Project(projection) = options.indefinite else {
                    break;
                };
                if !objective.projected_hessian_into(x, projection, &mut self.values) {
                    break;
                }
                check_hessian(&self.values)?;
                projected = true;
            } else if full {
                break;
            }
            full = true;
        }
        self.two_level_stale = true;
        Ok(None)
    }
}

/// The relative residual a conjugate-gradient solve of this iteration aims
/// at (module docs): half the gradient threshold relative to $\|g\|$ (at
/// most $\eta_{\max}$) in the first iteration; in later ones the
/// Eisenstat–Walker term, capped at $\eta_{\max}$ and raised to that half
/// threshold if below it.
fn forcing_term(options: &NewtonOptions, gradient: f64, previous: f64, threshold: f64) -> f64 {
    let Some(max_forcing) = options.solve.max_forcing() else {
        return 0.0;
    };
    let floor = 0.5 * threshold / gradient;
    if previous.is_finite() && previous > 0.0 {
        (0.9 * (gradient / previous).powi(2))
            .min(max_forcing)
            .max(floor)
    } else if matches!(options.solve, NewtonSolve::TwoLevel { .. }) {
        // Not a time step that one exact iteration may finish: the first
        // iteration is as far from the solution as any.
        max_forcing.max(floor)
    } else {
        floor.min(max_forcing)
    }
}

/// The reduced Hessian with its last factorisation as preconditioner.
struct FactorPreconditioned<'a> {
    pattern: &'a HessianPattern,
    values: &'a [f64],
    cholesky: &'a mut SparseCholesky,
}

impl PreconditionedOperator for FactorPreconditioned<'_> {
    fn apply(&mut self, x: &[f64], y: &mut [f64]) {
        self.pattern.sym_mul_into(self.values, x, y);
    }

    fn precondition(&mut self, r: &mut [f64]) {
        self.cholesky.solve_in_place(r);
    }
}

/// [`Error::NonFinite`] naming the first Hessian slot that is NaN or ±∞.
fn check_hessian(values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFinite {
            what: "Hessian",
            index,
        }),
        None => Ok(()),
    }
}

/// One-shot [`Newton::minimize`] (does the symbolic analysis each call).
///
/// # Errors
/// As [`Newton::new`] and [`Newton::minimize`].
pub fn minimize<O: Objective + ?Sized>(
    objective: &mut O,
    x: &mut [f64],
    options: &NewtonOptions,
) -> Result<NewtonReport> {
    Newton::new(objective.pattern())?.minimize(objective, x, options)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm2(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

fn norm_inf(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, v| m.max(v.abs()))
}

/// The gradient at `x` into `grad` and its free part into `grad_free`,
/// checked finite.
pub(crate) fn free_gradient<O: Objective + ?Sized>(
    objective: &mut O,
    x: &[f64],
    grad: &mut [f64],
    grad_free: &mut [f64],
) -> Result<()> {
    objective.gradient_into(x, grad);
    gather_free_gradient(objective.pattern(), grad, grad_free)
}

/// The free part of `grad` into `grad_free`, checked finite.
fn gather_free_gradient(
    pattern: &HessianPattern,
    grad: &[f64],
    grad_free: &mut [f64],
) -> Result<()> {
    pattern.gather_free(grad, grad_free);
    if let Some(i) = grad_free.iter().position(|g| !g.is_finite()) {
        return Err(Error::NonFinite {
            what: "gradient",
            index: pattern.free_dofs()[i],
        });
    }
    Ok(())
}
