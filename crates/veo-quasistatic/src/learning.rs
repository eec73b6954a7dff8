//! Learning the Lamé field from observed frames (thesis eq. 4.8–4.11).
//!
//! The loss of frame t is $L_t = \sum_{i\in\partial\Omega}
//! \|y_{t,i} - x^*_{t,i}\|^2$ (eq. 4.8) over the surface points, with
//! $y_t$ the forward equilibrium; training minimises $\sum_{t\in T} L_t$
//! (eq. 4.9), plus an optional smoothness term, with Adam (the thesis'
//! optimiser, default), L-BFGS or Gauss–Newton ([`Optimizer`]) over
//! $\theta = (\log\mu, \log\lambda)$ per parameter group.
//!
//! ## Gradients
//! - [`GradientMethod::Adjoint`]: at an equilibrium $\nabla_y E(y,\theta) = 0$,
//!   so $dy/d\theta = -H^{-1}\,\partial\nabla_y E/\partial\theta$ and
//!   $dL/d\theta = -a^\top \partial\nabla_y E/\partial\theta$ with
//!   $H a = \partial L/\partial y$ (one solve per frame). $H$ is the
//!   **exact** Hessian at the converged state, which is the derivative the
//!   implicit function theorem asks for; it is positive definite at a strict
//!   local minimum of a constrained object. Only when its Cholesky
//!   factorisation fails (an equilibrium that is not a strict minimum) is
//!   the projected Newton Hessian used instead; such frames are counted in
//!   [`LossGradient::projected_adjoints`], since their gradient is then an
//!   approximation.
//! - [`GradientMethod::Unrolled`]: the thesis' approximate derivative of the
//!   Newton iterates (eq. 4.11 with the higher-order terms dropped), in
//!   reverse mode: with Newton steps $s_k = y_k - y_{k-1} = \alpha_k\delta_k$,
//!   $dL/d\theta \approx -\sum_k a_k^\top(\alpha_k\,\partial g/\partial\theta +
//!   \partial H/\partial\theta\, s_k)$ at $y_{k-1}$, with
//!   $H_{k-1} a_k = \partial L/\partial y_K$ (the projected Hessian Newton
//!   used). The start $y_0$ is taken independent of θ, so each frame starts
//!   from P₀: a warm start from the previous epoch would leave almost no
//!   steps to differentiate.
//!
//! Both need only per-neighbourhood contractions: since ∂F/∂y is constant,
//! $a^\top\partial\nabla E/\partial\mu_i = V_i\,
//! \partial P/\partial\mu(F_i) : F_i(a)$ where $F_i(a)$ is the MLS
//! "deformation gradient" of the vector field a.
//!
//! Frames are solved in parallel (rayon); each keeps its own warm start
//! across epochs (adjoint method). A Newton workspace carries its last
//! factorisation and first direction from one solve to the next (factor
//! reuse), so which frames share one must not depend on scheduling: the
//! learner's frames are cut into [`WORKSPACE_LANES`] runs of consecutive
//! frames (neighbouring loads, whose factors and directions are alike), each
//! run always solved in its own workspace, in order, the runs in parallel.
//! Sums run in frame order. Results are therefore the same for any number of
//! threads.

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::Instant;

use geom_common::conjugate_gradient::{CgStart, CgStop, ConjugateGradient};
use geom_common::linear_solver::SparseCholesky;
use geom_common::two_level::TwoLevel;
use nalgebra::{Matrix3, SVector, Vector3};
use rayon::prelude::*;

use crate::error::{Result, VeoError};
use crate::forward::{
    ForwardSolver, HessianKind, Loads, ResolvedLoads, Simulator, Workspace, flatten, unflatten,
};
use crate::gauss_newton;
use crate::lbfgs::Lbfgs;
use crate::line_search::{Evaluated, backtrack, cap_step};
use crate::material::LameField;
use crate::neo_hookean;

/// How the loss gradient is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GradientMethod {
    /// Adjoint at the equilibrium (exact).
    #[default]
    Adjoint,
    /// Unrolled Newton iterates, higher-order terms dropped (thesis eq. 4.11).
    Unrolled,
}

/// Which points share parameters.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Grouping {
    /// One (μ, λ) per point.
    #[default]
    PerPoint,
    /// One (μ, λ) for the whole object (the homogeneous baseline).
    Homogeneous,
    /// One (μ, λ) per label; `labels[i]` is point i's group.
    Labels(Vec<usize>),
}

/// The optimiser of [`Learner::learn`], over θ = (log μ, log λ) per group.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Optimizer {
    /// Adam (the thesis' optimiser): one step per epoch with
    /// [`LearningOptions::learning_rate`], decayed by
    /// [`LearningOptions::learning_rate_decay`] after every epoch.
    #[default]
    Adam,
    /// Limited-memory BFGS (Nocedal & Wright, Alg. 7.4–7.5) on the same
    /// loss and adjoint gradient, with a backtracking Armijo line search.
    /// An "epoch" is one iteration (one accepted step; a rejected trial costs
    /// one more loss-gradient pass). The first step, taken along −∇, and every
    /// step after are capped at `max_step` in the ∞-norm of θ (a factor
    /// e^max_step on any μᵢ or λᵢ), so the forward solves stay in reach of
    /// their warm starts; a trial whose forward solve fails is backtracked
    /// like one that increases the loss. The run stops early when no step
    /// length in 20 halvings decreases the loss.
    Lbfgs {
        /// Correction pairs kept (m, typically 5–20).
        memory: usize,
        /// Largest change of any log parameter in one step.
        max_step: f64,
    },
    /// Gauss–Newton on the least-squares loss, Hessian-free: the step solves
    /// $G p = -\nabla L$ with $G = 2\sum_t J_t^\top J_t$ (plus the
    /// smoothness term's Hessian) by conjugate gradients, each product
    /// $Gv$ costing two linear solves per frame
    /// ([`Learner::gauss_newton_product`]); then the same cap and
    /// backtracking line search as L-BFGS. An "epoch" is one accepted step.
    /// $G$ is the loss Hessian where the residuals vanish, so on data the
    /// model can explain the steps converge almost quadratically.
    GaussNewton {
        /// Products with G (conjugate-gradient iterations) per step.
        max_products: usize,
        /// Forcing term: conjugate gradients stop at
        /// ‖Gp + ∇L‖ ≤ `tolerance` ‖∇L‖ (in (0, 1)).
        tolerance: f64,
        /// Largest change of any log parameter in one step.
        max_step: f64,
    },
}

impl Optimizer {
    /// L-BFGS with 10 pairs and steps of at most 0.5 in log space.
    pub fn lbfgs() -> Self {
        Self::Lbfgs {
            memory: 10,
            max_step: 0.5,
        }
    }

    /// Gauss–Newton with at most 60 products per step, forcing term 10⁻³
    /// and steps of at most 0.5 in log space. On the 10 mm bar benchmark
    /// (docs/veo.md) 10 products and 0.1 end 40 steps at 400 times the
    /// loss of 60 and 10⁻³ (2·10⁻⁶ against 6·10⁻⁹ m²), in half the time.
    pub fn gauss_newton() -> Self {
        Self::GaussNewton {
            max_products: 60,
            tolerance: 1e-3,
            max_step: 0.5,
        }
    }
}

/// Options of [`Learner::learn`].
#[derive(Debug, Clone, PartialEq)]
pub struct LearningOptions {
    /// Iterations: Adam steps (each one pass over all training frames) or
    /// L-BFGS iterations.
    pub epochs: usize,
    /// Adam step size in log-parameter space.
    pub learning_rate: f64,
    /// Factor applied to the step size after every epoch (1: constant). A
    /// constant Adam step keeps oscillating at its own size around the
    /// optimum; a decay lets it settle.
    pub learning_rate_decay: f64,
    /// Adam β₁.
    pub beta1: f64,
    /// Adam β₂.
    pub beta2: f64,
    /// Adam ε, relative to the root-mean-square gradient.
    pub epsilon: f64,
    /// Bounds `[min, max]` of μ.
    pub mu_bounds: [f64; 2],
    /// Bounds `[min, max]` of λ.
    pub lambda_bounds: [f64; 2],
    /// Weight β of the smoothness term
    /// $\beta\sum_i\sum_{j\in\mathcal N_i}\|\theta_i - \theta_j\|^2$ over
    /// per-point log parameters (0: none).
    pub smoothness: f64,
    /// Parameter groups.
    pub grouping: Grouping,
    /// Gradient method.
    pub gradient: GradientMethod,
    /// Stop when the loss falls below this value.
    pub loss_tolerance: f64,
    /// The optimiser (Adam by default).
    pub optimizer: Optimizer,
}

impl Default for LearningOptions {
    /// 100 epochs, step 0.05 without decay, β = (0.9, 0.999), ε = 10⁻⁸, wide bounds, no
    /// smoothness, per-point parameters, adjoint gradients, Adam.
    fn default() -> Self {
        Self {
            epochs: 100,
            learning_rate: 0.05,
            learning_rate_decay: 1.0,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
            mu_bounds: [1e-12, 1e12],
            lambda_bounds: [1e-12, 1e12],
            smoothness: 0.0,
            grouping: Grouping::PerPoint,
            gradient: GradientMethod::Adjoint,
            loss_tolerance: 0.0,
            optimizer: Optimizer::Adam,
        }
    }
}

/// One observed frame: its loads and the observed positions $x^*_t$ of all
/// points (only surface points enter the loss).
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// Frame index (for errors).
    pub frame: usize,
    /// Observed positions, one per reference point.
    pub observed: &'a [Vector3<f64>],
    /// Applied forces and attraction targets.
    pub loads: Loads<'a>,
}

/// Loss and its gradient with respect to per-point μ and λ.
#[derive(Debug, Clone, PartialEq)]
pub struct LossGradient {
    /// $\sum_t L_t$ (without the smoothness term).
    pub loss: f64,
    /// $L_t$ per frame, in frame order.
    pub frame_losses: Vec<f64>,
    /// dL/dμᵢ.
    pub d_mu: Vec<f64>,
    /// dL/dλᵢ.
    pub d_lambda: Vec<f64>,
    /// Frames whose adjoint used the projected Hessian (exact one not
    /// positive definite).
    pub projected_adjoints: usize,
    /// Newton iterations summed over frames.
    pub newton_iterations: usize,
}

/// The outcome of [`Learner::learn`].
#[derive(Debug, Clone, PartialEq)]
pub struct LearningReport {
    /// The learned field.
    pub lame: LameField,
    /// Training loss (with smoothness term) per epoch, before each step, and
    /// after the last step.
    pub loss_history: Vec<f64>,
    /// Epochs done.
    pub epochs: usize,
    /// Wall time in seconds.
    pub wall_seconds: f64,
    /// Whether the observer of [`Learner::learn_with`] stopped the run
    /// before its epochs or its loss tolerance were reached.
    pub stopped_early: bool,
}

/// What the observer of [`Learner::learn_with`] sees after each epoch.
#[derive(Debug, Clone, Copy)]
pub struct EpochState<'a> {
    /// Epochs done: 0 for the initial parameters, then 1, 2, ….
    pub epoch: usize,
    /// The training loss (with smoothness term) at `lame`, as in
    /// [`LearningReport::loss_history`]`[epoch]`.
    pub loss: f64,
    /// The current field.
    pub lame: &'a LameField,
}

struct TrainingFrame<'a> {
    observation: Observation<'a>,
    loads: ResolvedLoads,
    warm: Mutex<Vec<Vector3<f64>>>,
    /// The Hessian at `warm`, factored for the Gauss–Newton products.
    linearisation: Mutex<Option<Linearisation>>,
}

/// A frame's Hessian prepared for solves, and the evaluation
/// ([`Learner::evaluations`]) whose equilibrium it was built at.
struct Linearisation {
    evaluation: usize,
    solver: FrameSolver,
}

/// How a frame's linear solves are done: as Newton's (module docs of
/// [`crate::forward`], "Large objects").
enum FrameSolver {
    Factor(Box<SparseCholesky>),
    TwoLevel(Box<TwoLevel>),
}

/// Evaluates the training loss and its gradient, and runs Adam.
pub struct Learner<'s> {
    simulator: &'s Simulator,
    frames: Vec<TrainingFrame<'s>>,
    /// Workspace `l` solves frames `l·p .. (l+1)·p`, p = `frames_per_lane`
    /// (module docs).
    lanes: Vec<Mutex<Workspace>>,
    frames_per_lane: usize,
    /// Loss evaluations so far: each moves the warm starts, and with them
    /// the states the Gauss–Newton linearisations are valid at.
    evaluations: AtomicUsize,
    /// Whether the Gauss–Newton products factor every frame's Hessian
    /// (decided on first use, [`Learner::new_frame_solver`]).
    gauss_newton_factors: OnceLock<bool>,
}

/// Number of Newton workspaces a [`Learner`] spreads its frames over (at
/// most one per frame): the parallelism of a learning pass, and its memory,
/// each workspace holding two factorisations of the object's Hessian. Fixed,
/// not the thread count, so that results do not depend on the latter.
pub const WORKSPACE_LANES: usize = 4;

impl<'s> Learner<'s> {
    /// A learner on `observations`, validated against the simulator's object.
    ///
    /// # Errors
    /// [`VeoError::NoTrainingFrames`] for an empty list;
    /// [`VeoError::FramePointCount`] / [`VeoError::NonFiniteFrameValue`] for
    /// observed positions of the wrong length or not finite; the load
    /// errors of [`Simulator::resolve_loads`].
    pub fn try_new(simulator: &'s Simulator, observations: &[Observation<'s>]) -> Result<Self> {
        if observations.is_empty() {
            return Err(VeoError::NoTrainingFrames);
        }
        let n = simulator.object().len();
        let mut frames = Vec::with_capacity(observations.len());
        for obs in observations {
            if obs.observed.len() != n {
                return Err(VeoError::FramePointCount {
                    frame: obs.frame,
                    what: "positions",
                    len: obs.observed.len(),
                    expected: n,
                });
            }
            if let Some(point) = obs
                .observed
                .iter()
                .position(|p| !p.iter().all(|c| c.is_finite()))
            {
                return Err(VeoError::NonFiniteFrameValue {
                    frame: obs.frame,
                    point,
                    what: "position",
                });
            }
            frames.push(TrainingFrame {
                observation: *obs,
                loads: simulator.resolve_loads(&obs.loads, obs.frame)?,
                warm: Mutex::new(simulator.object().rest_positions().to_vec()),
                linearisation: Mutex::new(None),
            });
        }
        // As many lanes as runs of `frames_per_lane`, so none stays idle.
        let frames_per_lane = frames.len().div_ceil(WORKSPACE_LANES);
        let lanes = (0..frames.len().div_ceil(frames_per_lane))
            .into_par_iter()
            .map(|_| simulator.new_workspace().map(Mutex::new))
            .collect::<Result<_>>()?;
        Ok(Self {
            simulator,
            frames,
            lanes,
            frames_per_lane,
            evaluations: AtomicUsize::new(0),
            gauss_newton_factors: OnceLock::new(),
        })
    }

    /// `f` on every frame, each in its own lane's workspace (module docs);
    /// the results in frame order.
    fn map_frames<T: Send>(
        &self,
        f: impl Fn(&mut Workspace, &TrainingFrame<'s>) -> Result<T> + Sync,
    ) -> Vec<Result<T>> {
        let results: Vec<Vec<Result<T>>> = (self.lanes.par_iter())
            .zip(self.frames.par_chunks(self.frames_per_lane))
            .map(|(ws, frames)| {
                let mut ws = ws.lock().expect("workspace lane");
                frames.iter().map(|frame| f(&mut ws, frame)).collect()
            })
            .collect();
        results.into_iter().flatten().collect()
    }

    /// Number of training frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether there are no frames (never, after construction).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The loss $\sum_t L_t$ at `lame` (forward solves only).
    ///
    /// # Errors
    /// As [`Simulator::solve`].
    pub fn loss(&self, lame: &LameField) -> Result<f64> {
        // The warm starts are P₀ or earlier solutions: only `lame` needs
        // checking.
        self.simulator
            .check_state(lame, 0, self.simulator.object().rest_positions())?;
        self.evaluations.fetch_add(1, Ordering::Relaxed);
        let losses = self.map_frames(|ws, f| {
            let mut y = f.warm.lock().expect("warm start").clone();
            self.simulator
                .newton_solve(ws, lame, &f.loads, f.observation.frame, &mut y, None)?;
            let loss = self.frame_loss(f, &y);
            *f.warm.lock().expect("warm start") = y;
            Ok(loss)
        });
        losses.into_iter().sum()
    }

    /// The loss and its gradient with respect to per-point μ and λ, by
    /// `method`.
    ///
    /// # Errors
    /// As [`Simulator::solve`]; [`VeoError::AdjointFailed`] if neither the
    /// exact nor the projected Hessian could be factored.
    pub fn loss_gradient(&self, lame: &LameField, method: GradientMethod) -> Result<LossGradient> {
        self.simulator
            .check_state(lame, 0, self.simulator.object().rest_positions())?;
        self.evaluations.fetch_add(1, Ordering::Relaxed);
        let results = self.map_frames(|ws, f| match method {
            GradientMethod::Adjoint => self.adjoint_frame(ws, lame, f),
            GradientMethod::Unrolled => self.unrolled_frame(ws, lame, f),
        });
        let n = self.simulator.object().len();
        let mut total = LossGradient {
            loss: 0.0,
            frame_losses: Vec::with_capacity(self.frames.len()),
            d_mu: vec![0.0; n],
            d_lambda: vec![0.0; n],
            projected_adjoints: 0,
            newton_iterations: 0,
        };
        for r in results {
            let r = r?;
            total.loss += r.loss;
            total.frame_losses.push(r.loss);
            for i in 0..n {
                total.d_mu[i] += r.d_mu[i];
                total.d_lambda[i] += r.d_lambda[i];
            }
            total.projected_adjoints += usize::from(r.projected);
            total.newton_iterations += r.iterations;
        }
        Ok(total)
    }

    /// The Gauss–Newton product $2\sum_t J_t^\top J_t\,v$ of the loss
    /// with respect to per-point (μ, λ), for $v$ = (`d_mu`, `d_lambda`), at
    /// the frames' current equilibria: those of the last
    /// [`loss`](Self::loss) or [`loss_gradient`](Self::loss_gradient) call,
    /// which must have been made with `lame` (the products of one step are
    /// taken where its gradient was; solving again could only move the
    /// states by the forward tolerance, and a solve that had stopped on its
    /// step size can fail to restart). With
    /// $J_t = S\,dy_t/d\theta = -S H_t^{-1} B_t$ (S: the surface points,
    /// $H_t$ the exact Hessian, $B_t = \partial\nabla_y E/\partial(\mu,\lambda)$,
    /// module docs) the product is $2\sum_t B_t^\top H_t^{-1} S H_t^{-1} B_t v$:
    /// two solves per frame. Where the residuals vanish it is the loss
    /// Hessian itself.
    ///
    /// # Errors
    /// [`VeoError::FieldLength`] if `d_mu` or `d_lambda` is not one value
    /// per point; as [`loss_gradient`](Self::loss_gradient).
    pub fn gauss_newton_product(
        &self,
        lame: &LameField,
        d_mu: &[f64],
        d_lambda: &[f64],
    ) -> Result<(Vec<f64>, Vec<f64>)> {
        let n = self.simulator.object().len();
        for (name, v) in [("d_mu", d_mu), ("d_lambda", d_lambda)] {
            if v.len() != n {
                return Err(VeoError::FieldLength {
                    name,
                    len: v.len(),
                    expected: n,
                });
            }
        }
        self.simulator
            .check_state(lame, 0, self.simulator.object().rest_positions())?;
        let object = self.simulator.object();
        let surface = object.surface();
        let pattern = self.simulator.pattern();
        let results = self.map_frames(|ws, f| {
            let y = f.warm.lock().expect("warm start").clone();
            let x = flatten(&y);
            let mut cache = f.linearisation.lock().expect("linearisation");
            let evaluation = self.evaluations.load(Ordering::Relaxed);
            if !matches!(&*cache, Some(l) if l.evaluation == evaluation) {
                let solver = match cache.take() {
                    Some(l) => l.solver,
                    None => self.new_frame_solver()?,
                };
                *cache = Some(Linearisation {
                    evaluation,
                    solver: self.linearise(ws, lame, f, &x, solver)?,
                });
            }
            let solver = &mut cache.as_mut().expect("set above").solver;
            let mut w = vec![0.0; pattern.num_free()];
            let forces = parameter_forces(object, &y, d_mu, d_lambda);
            pattern.gather_free(&flatten(&forces), &mut w);
            // −dy = H⁻¹ B v, then the surface rows of it (Sᵀ S), then H⁻¹.
            self.linearised_solve(ws, solver, lame, f, &x, &mut w)?;
            let mut dy = self.scatter_positions(&w);
            for (d, &s) in dy.iter_mut().zip(surface) {
                if !s {
                    *d = Vector3::zeros();
                }
            }
            pattern.gather_free(&flatten(&dy), &mut w);
            self.linearised_solve(ws, solver, lame, f, &x, &mut w)?;
            Ok(mixed_contractions(
                self.simulator,
                &y,
                &self.scatter_positions(&w),
                None,
            ))
        });
        let (mut g_mu, mut g_lambda) = (vec![0.0; n], vec![0.0; n]);
        for r in results {
            let (m, l) = r?;
            for i in 0..n {
                g_mu[i] += 2.0 * m[i];
                g_lambda[i] += 2.0 * l[i];
            }
        }
        Ok((g_mu, g_lambda))
    }

    /// [`gauss_newton_product`](Self::gauss_newton_product) in θ
    /// (log parameters per group), plus the smoothness term's Hessian.
    fn parameter_gauss_newton_product(
        &self,
        groups: &ParameterGroups,
        lame: &LameField,
        options: &LearningOptions,
        v: &[f64],
        out: &mut [f64],
    ) -> Result<()> {
        let (d_mu, d_lambda) = groups.spread(lame, v);
        let (g_mu, g_lambda) = self.gauss_newton_product(lame, &d_mu, &d_lambda)?;
        out.copy_from_slice(&groups.chain(lame, &g_mu, &g_lambda));
        groups.add_smoothness_product(self.simulator, options.smoothness, v, out);
        Ok(())
    }

    /// Minimises the loss from `initial` (thesis eq. 4.9) with
    /// [`LearningOptions::optimizer`].
    ///
    /// # Errors
    /// [`VeoError::InvalidParameter`] for unusable options or labels of the
    /// wrong length; the errors of [`loss_gradient`](Self::loss_gradient)
    /// (with L-BFGS, a failed forward solve at a line-search trial is
    /// backtracked instead).
    pub fn learn(&self, initial: &LameField, options: &LearningOptions) -> Result<LearningReport> {
        self.learn_with(initial, options, |_| ControlFlow::Continue(()))
    }

    /// [`learn`](Self::learn), calling `observer` with the initial state
    /// (epoch 0) and after every epoch. When it returns
    /// [`ControlFlow::Break`], the run stops there and reports the field
    /// and losses so far, with [`LearningReport::stopped_early`] set.
    ///
    /// # Errors
    /// As [`learn`](Self::learn).
    pub fn learn_with(
        &self,
        initial: &LameField,
        options: &LearningOptions,
        mut observer: impl FnMut(&EpochState<'_>) -> ControlFlow<()>,
    ) -> Result<LearningReport> {
        let start = Instant::now();
        let n = self.simulator.object().len();
        let groups = ParameterGroups::new(&options.grouping, n)?;
        check_options(options)?;
        let bounds = [
            [options.mu_bounds[0].ln(), options.mu_bounds[1].ln()],
            [options.lambda_bounds[0].ln(), options.lambda_bounds[1].ln()],
        ];
        let clamp = |theta: &mut [f64]| {
            for (k, t) in theta.iter_mut().enumerate() {
                *t = t.clamp(bounds[k % 2][0], bounds[k % 2][1]);
            }
        };
        let mut theta = groups.initial(initial);
        clamp(&mut theta);
        let evaluate = |theta: &[f64]| -> Result<(f64, Vec<f64>, LameField)> {
            let lame = groups.field(theta)?;
            let gradient = self.loss_gradient(&lame, options.gradient)?;
            let mut d_theta = groups.chain(&lame, &gradient.d_mu, &gradient.d_lambda);
            let smooth =
                groups.add_smoothness(self.simulator, &lame, options.smoothness, &mut d_theta);
            Ok((gradient.loss + smooth, d_theta, lame))
        };
        let mut loss_history = Vec::with_capacity(options.epochs + 1);
        let mut epochs = 0;
        let (mut loss, mut d_theta, mut lame) = evaluate(&theta)?;
        loss_history.push(loss);
        let mut observe = |epoch: usize, loss: f64, lame: &LameField| {
            observer(&EpochState { epoch, loss, lame }).is_break()
        };
        let mut stopped_early = observe(0, loss, &lame);
        let mut adam = Adam::new(theta.len());
        let mut rate = options.learning_rate;
        let mut lbfgs = match options.optimizer {
            Optimizer::Lbfgs { memory, .. } => Some(Lbfgs::new(memory)),
            _ => None,
        };
        // A line-search trial: clamped to the bounds, rejected (None) if a
        // forward solve fails.
        let trial = |t: &[f64]| -> Result<Option<Evaluated<LameField>>> {
            let mut t = t.to_vec();
            clamp(&mut t);
            match evaluate(&t) {
                Ok(v) => Ok(Some((t, v))),
                Err(VeoError::ForwardFailed { .. }) => Ok(None),
                Err(e) => Err(e),
            }
        };
        while !stopped_early && epochs < options.epochs && loss > options.loss_tolerance {
            let accepted = match (&mut lbfgs, options.optimizer) {
                (Some(memory), Optimizer::Lbfgs { max_step, .. }) => {
                    memory.iterate(&theta, loss, &d_theta, max_step, trial)?
                }
                (
                    _,
                    Optimizer::GaussNewton {
                        max_products,
                        tolerance,
                        max_step,
                    },
                ) => {
                    let mut direction =
                        gauss_newton::direction(&d_theta, tolerance, max_products, |v, out| {
                            self.parameter_gauss_newton_product(&groups, &lame, options, v, out)
                        })?;
                    cap_step(&mut direction, max_step);
                    backtrack(&theta, loss, &d_theta, &direction, trial)?
                }
                _ => {
                    adam.step(&mut theta, &d_theta, options, rate);
                    rate *= options.learning_rate_decay;
                    clamp(&mut theta);
                    Some((theta.clone(), evaluate(&theta)?))
                }
            };
            let Some(accepted) = accepted else {
                break;
            };
            (theta, (loss, d_theta, lame)) = accepted;
            loss_history.push(loss);
            epochs += 1;
            stopped_early = observe(epochs, loss, &lame);
        }
        let stopped_early =
            stopped_early && epochs < options.epochs && loss > options.loss_tolerance;
        Ok(LearningReport {
            lame,
            loss_history,
            epochs,
            wall_seconds: start.elapsed().as_secs_f64(),
            stopped_early,
        })
    }

    fn frame_loss(&self, f: &TrainingFrame<'_>, y: &[Vector3<f64>]) -> f64 {
        let surface = self.simulator.object().surface();
        y.iter()
            .zip(f.observation.observed)
            .zip(surface)
            .filter(|(_, s)| **s)
            .map(|((y, x), _)| (y - x).norm_squared())
            .sum()
    }

    /// ∂L_t/∂y over the free DOFs.
    fn loss_gradient_free(&self, f: &TrainingFrame<'_>, y: &[Vector3<f64>]) -> Vec<f64> {
        let surface = self.simulator.object().surface();
        let full: Vec<f64> = y
            .iter()
            .zip(f.observation.observed)
            .zip(surface)
            .flat_map(|((y, x), &s)| {
                let r = if s { (y - x) * 2.0 } else { Vector3::zeros() };
                [r.x, r.y, r.z]
            })
            .collect();
        let pattern = self.simulator.pattern();
        let mut free = vec![0.0; pattern.num_free()];
        pattern.gather_free(&full, &mut free);
        free
    }

    fn adjoint_frame(
        &self,
        ws: &mut Workspace,
        lame: &LameField,
        f: &TrainingFrame<'_>,
    ) -> Result<FrameGradient> {
        let frame = f.observation.frame;
        let mut y = f.warm.lock().expect("warm start").clone();
        let (report, _) = self
            .simulator
            .newton_solve(ws, lame, &f.loads, frame, &mut y, None)?;
        *f.warm.lock().expect("warm start") = y.clone();
        let loss = self.frame_loss(f, &y);
        let mut rhs = self.loss_gradient_free(f, &y);
        let x = flatten(&y);
        let projected = self.adjoint_solve(ws, lame, &f.loads, frame, &x, &mut rhs)?;
        let a = self.scatter_positions(&rhs);
        let (d_mu, d_lambda) = mixed_contractions(self.simulator, &y, &a, None);
        Ok(FrameGradient {
            loss,
            d_mu: d_mu.into_iter().map(|v| -v).collect(),
            d_lambda: d_lambda.into_iter().map(|v| -v).collect(),
            projected,
            iterations: report.iterations,
        })
    }

    fn unrolled_frame(
        &self,
        ws: &mut Workspace,
        lame: &LameField,
        f: &TrainingFrame<'_>,
    ) -> Result<FrameGradient> {
        let frame = f.observation.frame;
        let object = self.simulator.object();
        let mut y = object.rest_positions().to_vec();
        let mut iterates = Vec::new();
        let (report, steps) =
            self.simulator
                .newton_solve(ws, lame, &f.loads, frame, &mut y, Some(&mut iterates))?;
        let loss = self.frame_loss(f, &y);
        let rhs = self.loss_gradient_free(f, &y);
        let n = object.len();
        let (mut d_mu, mut d_lambda) = (vec![0.0; n], vec![0.0; n]);
        let floor = self.simulator.options().projection_floor;
        let final_x = flatten(&y);
        for (k, x_prev) in iterates.iter().enumerate() {
            let x_next = iterates.get(k + 1).unwrap_or(&final_x);
            let alpha = steps[k];
            let mut a = rhs.clone();
            self.assemble_hessian(ws, lame, &f.loads, x_prev, HessianKind::Projected { floor });
            ws.factor_values()
                .map_err(|cause| VeoError::AdjointFailed { frame, cause })?
                .solve_in_place(&mut a);
            let a = self.scatter_positions(&a);
            let mut y_prev = vec![Vector3::zeros(); n];
            unflatten(x_prev, &mut y_prev);
            let step: Vec<Vector3<f64>> = x_next
                .chunks_exact(3)
                .zip(&y_prev)
                .map(|(c, p)| Vector3::new(c[0], c[1], c[2]) - p)
                .collect();
            let (gm, gl) = mixed_contractions(self.simulator, &y_prev, &a, Some((&step, alpha)));
            for i in 0..n {
                d_mu[i] -= gm[i];
                d_lambda[i] -= gl[i];
            }
        }
        Ok(FrameGradient {
            loss,
            d_mu,
            d_lambda,
            projected: false,
            iterations: report.iterations,
        })
    }

    /// The Hessians an adjoint solve tries, in order, each with whether it
    /// is the projected one: the exact Hessian, then the projected one.
    fn adjoint_hessians(&self) -> [(HessianKind, bool); 2] {
        let floor = self.simulator.options().projection_floor;
        [
            (HessianKind::Exact, false),
            (HessianKind::Projected { floor }, true),
        ]
    }

    /// Assembles the `kind` Hessian of the frame `loads` at `x` into
    /// `ws.values`.
    fn assemble_hessian(
        &self,
        ws: &mut Workspace,
        lame: &LameField,
        loads: &ResolvedLoads,
        x: &[f64],
        kind: HessianKind,
    ) {
        let energy = self.simulator.energy(lame, loads, kind);
        ws.assembler.hessian_into(
            &energy,
            x,
            geom_common::assembly::PsdProjection::None,
            &mut ws.values,
        );
    }

    /// Overwrites `rhs` with $H^{-1}\,$`rhs` for the exact Hessian $H$ at
    /// `x`, or the projected one if the exact one is not positive definite;
    /// returns whether the projected one was used. With the two-level
    /// solver (forward module docs, "Large objects") by its conjugate
    /// gradients to [`ADJOINT_TOLERANCE`], falling back to a factorisation
    /// if they do not converge in [`ADJOINT_MAX_ITERATIONS`]; otherwise by
    /// the factorisation.
    fn adjoint_solve(
        &self,
        ws: &mut Workspace,
        lame: &LameField,
        loads: &ResolvedLoads,
        frame: usize,
        x: &[f64],
        rhs: &mut [f64],
    ) -> Result<bool> {
        let b = rhs.to_vec();
        for (kind, projected) in self.adjoint_hessians() {
            self.assemble_hessian(ws, lame, loads, x, kind);
            if let Some(two_level) = ws.newton.two_level_mut() {
                match two_level.update(&ws.values) {
                    Ok(()) => {
                        let outcome = ConjugateGradient::new().solve(
                            two_level,
                            &b,
                            rhs,
                            CgStart::Zero,
                            ADJOINT_TOLERANCE,
                            ADJOINT_MAX_ITERATIONS,
                        );
                        match outcome.stop {
                            CgStop::Converged => return Ok(projected),
                            // Not definite: the projected Hessian next.
                            CgStop::NonPositiveCurvature if !projected => continue,
                            _ => {}
                        }
                    }
                    Err(geom_common::Error::NotPositiveDefinite { .. }) if !projected => continue,
                    Err(_) => {}
                }
                rhs.copy_from_slice(&b);
            }
            match ws.factor_values() {
                Ok(cholesky) => {
                    cholesky.solve_in_place(rhs);
                    return Ok(projected);
                }
                Err(cause) if projected => {
                    return Err(VeoError::AdjointFailed { frame, cause });
                }
                Err(_) => {}
            }
        }
        unreachable!("the loop returns on its second pass")
    }

    /// A frame's solver for the Gauss–Newton products. Under
    /// [`ForwardSolver::Auto`] a factorisation if one per frame fits in
    /// [`GAUSS_NEWTON_FACTOR_BYTES`] (or if Newton has no two-level solver),
    /// else the two-level solver; otherwise the solver the options name. A
    /// product costs two solves per frame, and a step takes tens of
    /// products, so a factor (triangular solves) pays for itself where
    /// two-level conjugate gradients (tens of iterations per solve) do not;
    /// but on the 23k-point bar one factor has 110M entries.
    fn new_frame_solver(&self) -> Result<FrameSolver> {
        let cholesky = || SparseCholesky::from_pattern(self.simulator.pattern());
        // The symbolic analysis that sizes the factor, kept if it is used.
        let mut analysed = None;
        let factor_fits = match (
            self.simulator.options().solver,
            self.gauss_newton_factors.get(),
        ) {
            (ForwardSolver::Direct, _) => true,
            (ForwardSolver::TwoLevel, _) => false,
            (ForwardSolver::Auto, Some(&fits)) => fits,
            (ForwardSolver::Auto, None) => {
                let symbolic = analysed.insert(cholesky()?);
                let fits = self.frames.len() * symbolic.factor_nnz() * std::mem::size_of::<f64>()
                    <= GAUSS_NEWTON_FACTOR_BYTES;
                *self.gauss_newton_factors.get_or_init(|| fits)
            }
        };
        if !factor_fits && let Some(two_level) = self.simulator.new_two_level()? {
            return Ok(FrameSolver::TwoLevel(Box::new(two_level)));
        }
        let symbolic = analysed.map_or_else(cholesky, Ok)?;
        Ok(FrameSolver::Factor(Box::new(symbolic)))
    }

    /// Prepares `solver` for the exact Hessian at `x`, or the projected one
    /// if the exact one is found not positive definite (as
    /// [`adjoint_solve`](Self::adjoint_solve)).
    fn linearise(
        &self,
        ws: &mut Workspace,
        lame: &LameField,
        f: &TrainingFrame<'_>,
        x: &[f64],
        mut solver: FrameSolver,
    ) -> Result<FrameSolver> {
        for (kind, projected) in self.adjoint_hessians() {
            self.assemble_hessian(ws, lame, &f.loads, x, kind);
            let prepared = match &mut solver {
                FrameSolver::Factor(cholesky) => cholesky.factor(&ws.values),
                FrameSolver::TwoLevel(two_level) => two_level.update(&ws.values),
            };
            match prepared {
                Ok(()) => return Ok(solver),
                Err(geom_common::Error::NotPositiveDefinite { .. }) if !projected => {}
                Err(cause) => {
                    return Err(VeoError::AdjointFailed {
                        frame: f.observation.frame,
                        cause,
                    });
                }
            }
        }
        unreachable!("the loop returns on its second pass")
    }

    /// Overwrites `rhs` with $H^{-1}$`rhs` by a prepared `solver`; if its
    /// conjugate gradients do not converge (an indefinite exact Hessian the
    /// two-level update did not detect), by
    /// [`adjoint_solve`](Self::adjoint_solve) instead.
    fn linearised_solve(
        &self,
        ws: &mut Workspace,
        solver: &mut FrameSolver,
        lame: &LameField,
        f: &TrainingFrame<'_>,
        x: &[f64],
        rhs: &mut [f64],
    ) -> Result<()> {
        match solver {
            FrameSolver::Factor(cholesky) => cholesky.solve_in_place(rhs),
            FrameSolver::TwoLevel(two_level) => {
                let b = rhs.to_vec();
                let outcome = ConjugateGradient::new().solve(
                    two_level.as_mut(),
                    &b,
                    rhs,
                    CgStart::Zero,
                    ADJOINT_TOLERANCE,
                    ADJOINT_MAX_ITERATIONS,
                );
                if !outcome.converged() {
                    rhs.copy_from_slice(&b);
                    self.adjoint_solve(ws, lame, &f.loads, f.observation.frame, x, rhs)?;
                }
            }
        }
        Ok(())
    }

    fn scatter_positions(&self, free: &[f64]) -> Vec<Vector3<f64>> {
        let pattern = self.simulator.pattern();
        let mut full = vec![0.0; pattern.num_dofs()];
        pattern.scatter_free(free, &mut full);
        let mut a = vec![Vector3::zeros(); full.len() / 3];
        unflatten(&full, &mut a);
        a
    }
}

/// Memory the Gauss–Newton products may spend on one Cholesky factor per
/// training frame (4 GiB); beyond it they solve by two-level conjugate
/// gradients, if Newton uses them.
pub const GAUSS_NEWTON_FACTOR_BYTES: usize = 4 << 30;

/// Relative residual of the two-level adjoint solves: the loss gradient is
/// then accurate to far better than the optimiser needs.
pub const ADJOINT_TOLERANCE: f64 = 1e-10;

/// Conjugate-gradient iterations an adjoint solve may take before it
/// factors instead (near an equilibrium of the 23k-point bar: 38 to 10⁻⁸).
pub const ADJOINT_MAX_ITERATIONS: usize = 500;

/// Per point i, $a^\top\,\partial(\nabla_y E)/\partial\mu_i$ and
/// $a^\top\,\partial(\nabla_y E)/\partial\lambda_i$ at positions `y`
/// ($= V_i\,\partial P/\partial(\mu,\lambda)(F_i) : F_i(a)$, the mixed
/// derivative ∂²E/∂y∂θ applied to a). With `step = Some((s, α))` the first
/// part is scaled by α and $a^\top(\partial H/\partial\theta_i)s$ is added
/// (the unrolled derivative).
#[allow(non_snake_case)]
pub fn mixed_contractions(
    simulator: &Simulator,
    y: &[Vector3<f64>],
    a: &[Vector3<f64>],
    step: Option<(&[Vector3<f64>], f64)>,
) -> (Vec<f64>, Vec<f64>) {
    let object = simulator.object();
    let stencils = object.stencils();
    let volumes = object.volumes();
    let per_point: Vec<[f64; 2]> = (0..object.len())
        .into_par_iter()
        .map(|i| {
            let F = stencils.deformation_gradient(i, y);
            let Fa = stencils.deformation_gradient(i, a);
            let [dp_mu, dp_lambda] = neo_hookean::stress_parameter_derivatives(&F);
            let scale = step.map_or(1.0, |(_, alpha)| alpha);
            let mut out = [
                scale * dp_mu.dot(&Fa) * volumes[i],
                scale * dp_lambda.dot(&Fa) * volumes[i],
            ];
            if let Some((s, _)) = step {
                let Fs: Matrix3<f64> = stencils.deformation_gradient(i, s);
                let va = SVector::<f64, 9>::from_column_slice(Fa.as_slice());
                let vs = SVector::<f64, 9>::from_column_slice(Fs.as_slice());
                let [pa, pb] = neo_hookean::stiffness_parts(&F);
                out[0] += volumes[i] * va.dot(&(pa * vs));
                out[1] += volumes[i] * va.dot(&(pb * vs));
            }
            out
        })
        .collect();
    per_point.into_iter().map(|[m, l]| (m, l)).unzip()
}

/// $B v = \partial\nabla_y E/\partial(\mu,\lambda)\,v$ for the per-point
/// changes v = (`d_mu`, `d_lambda`) at positions `y`: the
/// internal forces of the stress change $V_i\,(\partial P/\partial\mu\,
/// d\mu_i + \partial P/\partial\lambda\,d\lambda_i)(F_i)$ of every
/// neighbourhood, per point (the transpose of [`mixed_contractions`]).
#[allow(non_snake_case)]
fn parameter_forces(
    object: &crate::object::ElasticObject,
    y: &[Vector3<f64>],
    d_mu: &[f64],
    d_lambda: &[f64],
) -> Vec<Vector3<f64>> {
    let stencils = object.stencils();
    let volumes = object.volumes();
    let stresses: Vec<Matrix3<f64>> = (0..object.len())
        .into_par_iter()
        .map(|i| {
            let F = stencils.deformation_gradient(i, y);
            let [dp_mu, dp_lambda] = neo_hookean::stress_parameter_derivatives(&F);
            (dp_mu * d_mu[i] + dp_lambda * d_lambda[i]) * volumes[i]
        })
        .collect();
    let mut forces = vec![Vector3::zeros(); object.len()];
    for (i, P) in stresses.iter().enumerate() {
        stencils.add_gradient_to(i, P, &mut forces);
    }
    forces
}

struct FrameGradient {
    loss: f64,
    d_mu: Vec<f64>,
    d_lambda: Vec<f64>,
    projected: bool,
    iterations: usize,
}

/// Map from points to parameter groups; θ = (log μ_g, log λ_g) interleaved.
struct ParameterGroups {
    of_point: Vec<usize>,
    count: usize,
}

impl ParameterGroups {
    fn new(grouping: &Grouping, n: usize) -> Result<Self> {
        let of_point = match grouping {
            Grouping::PerPoint => (0..n).collect(),
            Grouping::Homogeneous => vec![0; n],
            Grouping::Labels(labels) => {
                if labels.len() != n {
                    return Err(VeoError::FieldLength {
                        name: "labels",
                        len: labels.len(),
                        expected: n,
                    });
                }
                labels.clone()
            }
        };
        let count = of_point.iter().max().map_or(0, |m| m + 1);
        Ok(Self { of_point, count })
    }

    /// Group means of log μ and log λ.
    fn initial(&self, lame: &LameField) -> Vec<f64> {
        let mut theta = vec![0.0; 2 * self.count];
        let mut counts = vec![0usize; self.count];
        for (i, &g) in self.of_point.iter().enumerate() {
            theta[2 * g] += lame.mu()[i].ln();
            theta[2 * g + 1] += lame.lambda()[i].ln();
            counts[g] += 1;
        }
        for (g, &c) in counts.iter().enumerate() {
            let c = c.max(1) as f64;
            theta[2 * g] /= c;
            theta[2 * g + 1] /= c;
        }
        theta
    }

    fn field(&self, theta: &[f64]) -> Result<LameField> {
        let mu = self.of_point.iter().map(|&g| theta[2 * g].exp()).collect();
        let lambda = self
            .of_point
            .iter()
            .map(|&g| theta[2 * g + 1].exp())
            .collect();
        LameField::try_new(mu, lambda)
    }

    /// dL/dθ_g = Σ_{i∈g} (μᵢ dL/dμᵢ, λᵢ dL/dλᵢ), the transpose of
    /// [`spread`](Self::spread).
    fn chain(&self, lame: &LameField, d_mu: &[f64], d_lambda: &[f64]) -> Vec<f64> {
        let mut d = vec![0.0; 2 * self.count];
        for (i, &g) in self.of_point.iter().enumerate() {
            d[2 * g] += lame.mu()[i] * d_mu[i];
            d[2 * g + 1] += lame.lambda()[i] * d_lambda[i];
        }
        d
    }

    /// The per-point changes (dμᵢ, dλᵢ) = (μᵢ v_{2g}, λᵢ v_{2g+1}) of a
    /// change v of θ (g the group of point i).
    fn spread(&self, lame: &LameField, v: &[f64]) -> (Vec<f64>, Vec<f64>) {
        self.of_point
            .iter()
            .enumerate()
            .map(|(i, &g)| (lame.mu()[i] * v[2 * g], lame.lambda()[i] * v[2 * g + 1]))
            .unzip()
    }

    /// Adds the smoothness term's (constant) Hessian times v to `out`.
    fn add_smoothness_product(&self, simulator: &Simulator, beta: f64, v: &[f64], out: &mut [f64]) {
        if beta == 0.0 {
            return;
        }
        let object = simulator.object();
        for i in 0..object.len() {
            let gi = self.of_point[i];
            for &j in object.neighbours(i) {
                let gj = self.of_point[j];
                for c in 0..2 {
                    let diff = v[2 * gi + c] - v[2 * gj + c];
                    out[2 * gi + c] += 2.0 * beta * diff;
                    out[2 * gj + c] -= 2.0 * beta * diff;
                }
            }
        }
    }

    /// Adds the gradient of $\beta\sum_i\sum_{j\in\mathcal N_i}
    /// \|\theta_i - \theta_j\|^2$ (per-point log parameters) and returns
    /// its value.
    fn add_smoothness(
        &self,
        simulator: &Simulator,
        lame: &LameField,
        beta: f64,
        d_theta: &mut [f64],
    ) -> f64 {
        if beta == 0.0 {
            return 0.0;
        }
        let object = simulator.object();
        let logs = |i: usize| [lame.mu()[i].ln(), lame.lambda()[i].ln()];
        let mut value = 0.0;
        for i in 0..object.len() {
            let ti = logs(i);
            for &j in object.neighbours(i) {
                let tj = logs(j);
                for c in 0..2 {
                    let diff = ti[c] - tj[c];
                    value += beta * diff * diff;
                    d_theta[2 * self.of_point[i] + c] += 2.0 * beta * diff;
                    d_theta[2 * self.of_point[j] + c] -= 2.0 * beta * diff;
                }
            }
        }
        value
    }
}

/// Adam (Kingma & Ba 2015) state.
struct Adam {
    m: Vec<f64>,
    v: Vec<f64>,
    t: i32,
}

impl Adam {
    fn new(n: usize) -> Self {
        Self {
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    fn step(&mut self, theta: &mut [f64], grad: &[f64], options: &LearningOptions, rate: f64) {
        self.t += 1;
        let (b1, b2) = (options.beta1, options.beta2);
        let rms = (grad.iter().map(|g| g * g).sum::<f64>() / grad.len().max(1) as f64).sqrt();
        let eps = options.epsilon * rms.max(f64::MIN_POSITIVE);
        for ((t, &g), (m, v)) in theta
            .iter_mut()
            .zip(grad)
            .zip(self.m.iter_mut().zip(self.v.iter_mut()))
        {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            let m_hat = *m / (1.0 - b1.powi(self.t));
            let v_hat = *v / (1.0 - b2.powi(self.t));
            *t -= rate * m_hat / (v_hat.sqrt() + eps);
        }
    }
}

fn check_options(options: &LearningOptions) -> Result<()> {
    let positive = |name, value: f64| {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(VeoError::InvalidParameter {
                name,
                value,
                reason: "must be finite and > 0",
            })
        }
    };
    positive("learning_rate", options.learning_rate)?;
    positive("epsilon", options.epsilon)?;
    if !(options.learning_rate_decay > 0.0 && options.learning_rate_decay <= 1.0) {
        return Err(VeoError::InvalidParameter {
            name: "learning_rate_decay",
            value: options.learning_rate_decay,
            reason: "must lie in (0, 1]",
        });
    }
    for (name, value) in [("beta1", options.beta1), ("beta2", options.beta2)] {
        if !(0.0..1.0).contains(&value) {
            return Err(VeoError::InvalidParameter {
                name,
                value,
                reason: "must lie in [0, 1)",
            });
        }
    }
    for (name, [lo, hi]) in [
        ("mu_bounds", options.mu_bounds),
        ("lambda_bounds", options.lambda_bounds),
    ] {
        positive(name, lo)?;
        if !(hi.is_finite() && hi >= lo) {
            return Err(VeoError::InvalidParameter {
                name,
                value: hi,
                reason: "upper bound must be finite and ≥ the lower bound",
            });
        }
    }
    if let Optimizer::Lbfgs { memory, max_step } = options.optimizer {
        if memory == 0 {
            return Err(VeoError::InvalidParameter {
                name: "memory",
                value: 0.0,
                reason: "L-BFGS needs at least one correction pair",
            });
        }
        positive("max_step", max_step)?;
    }
    if let Optimizer::GaussNewton {
        max_products,
        tolerance,
        max_step,
    } = options.optimizer
    {
        if max_products == 0 {
            return Err(VeoError::InvalidParameter {
                name: "max_products",
                value: 0.0,
                reason: "Gauss–Newton needs at least one product per step",
            });
        }
        if !(tolerance > 0.0 && tolerance < 1.0) {
            return Err(VeoError::InvalidParameter {
                name: "tolerance",
                value: tolerance,
                reason: "the forcing term must lie in (0, 1)",
            });
        }
        positive("max_step", max_step)?;
    }
    if !(options.smoothness.is_finite() && options.smoothness >= 0.0) {
        return Err(VeoError::InvalidParameter {
            name: "smoothness",
            value: options.smoothness,
            reason: "must be finite and ≥ 0",
        });
    }
    Ok(())
}
