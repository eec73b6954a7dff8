//! The quasistatic forward simulator: equilibrium positions
//! $y = \arg\min_y E(y)$ (thesis eq. 4.1) with
//! $E = E_{NH} + E_W + E_A$ (eq. 4.5–4.7), found by Newton's method.
//!
//! ## Energy terms and element layout
//! [`VeoEnergy`] is an [`ElementEnergy`] with `2n` elements over the `3n`
//! DOFs of the object (point `i` owns `3i..3i+3`):
//! - element `i < n`: the neighbourhood term $V_i \Psi_{NH}(F_i)$ of eq. 4.5,
//!   local DOFs = stencil `i` (centre, then its neighbours, three each);
//! - element `n + i`: the point term of point `i`, local DOFs = its three:
//!   $-\mathbf f_i\cdot(\mathbf y_i - \mathbf x_i)$ (eq. 4.6 up to a
//!   constant; `f` is the applied force, so its
//!   potential is $-\mathbf f\cdot\mathbf y$ and the minimum balances
//!   internal forces against `f`), with gravity folded into
//!   $\mathbf f_i \mathrel{+}= \rho V_i \mathbf g$, plus the attraction
//!   $\alpha\|\mathbf y_i - \mathbf x_i^*\|^2$ of eq. 4.7 when the frame
//!   gives a target $\mathbf x_i^*$, plus the contact penalty
//!   $V_i\,\alpha_c\,d(\mathbf y_i)^2$ for $d(\mathbf y_i) < 0$ of every
//!   obstacle (eq. 4.12–4.13), with the obstacle's signed distance `d`.
//!
//! Fixed points are removed DOFs of the [`HessianPattern`]; they stay at
//! their rest positions.
//!
//! ## Hessian projection
//! Newton needs a positive definite Hessian (thesis §4.2.3 projects "per
//! neighbourhood"). The neighbourhood Hessian is $V_i J_i^\top
//! (\partial^2\Psi/\partial F^2) J_i$ with the constant MLS Jacobian $J_i$,
//! so projecting the 9×9 $\partial^2\Psi/\partial F^2$ onto eigenvalues
//! $\ge \varepsilon\mu_i$ already makes the $3(k+1)$-square block positive
//! semi-definite. The eigen-system of the 9×9 matrix is known in closed
//! form from the singular values of F
//! ([`neo_hookean::stiffness_eigensystem`]), so the projection costs a 3×3
//! SVD instead of a 9×9 (or, on the block, a 21×21) numerical
//! eigen-decomposition. A Cholesky test that skips the projection of PSD
//! matrices does not help here: the rotation modes have eigenvalue 0 at rest
//! and ± O(μ · strain) when deformed, so nearly every stencil has an
//! eigenvalue below the floor. The floor is relative to μᵢ because
//! ∂²Ψ/∂F² at rest is $\mu I + \dots$, so ε is a fraction of the local
//! stiffness whatever the units. By default ([`Projection::WhenIndefinite`])
//! Newton factors the exact Hessian first and assembles the projected one
//! only when that is not positive definite: projecting in every iteration
//! changes the Hessian also near the equilibrium, where the exact one is
//! definite, and the convergence becomes linear (7 iterations per frame on
//! the 10 mm bar against 4). The remaining null space (rigid
//! translations) is removed by the fixed points and targets, by contacts in
//! the directions they push, and otherwise as below.
//!
//! ## Rigid modes of a free object
//! An object with neither fixed points nor targets, held only by contact
//! penalties (an object set down on a plane, thesis §4.2.4), keeps rigid
//! motions without stiffness: the translations along the support have none
//! at all, the turn about its normal only the projection floor's. The
//! gradient has no component along them (E_NH is invariant under rigid
//! motions, and gravity and the contact forces of a plane normal to gravity
//! exert no force or torque along them), so every member of that family of
//! equilibria is a solution, but the Newton Hessian H is singular: its
//! factorisation either fails, and the diagonal-shift fallback adds at least
//! 10⁻⁴·|H_jj|, which also damps every soft physical mode (20–50 iterations
//! a step on the bunny of `veo_drop_plane`), or succeeds on round-off and
//! steps arbitrarily far along the null space. The Newton Hessian of such a
//! free solve (no fixed point, no target) therefore carries the
//! Levenberg–Marquardt term δ·diag(H), δ = [`RIGID_MODE_DAMPING`], on
//! whichever Hessian H Newton factors, exact or projected
//! ([`Projection`], as for a held object): the rigid modes get the
//! stiffness δ·H_jj, and a physical mode of eigenvalue λ converges at the
//! rate δ·H_jj/λ per iteration instead of quadratically. The projected H is
//! PSD by construction (H_jj > 0), so H + δ·diag(H) is positive definite.
//! The exact H at a stable equilibrium of a free body is PSD too, with
//! exactly the rigid motions that leave E unchanged as its null space (the
//! translations along the support and the turn about its normal; measured
//! on the bunny of `veo_drop_plane`: three eigenvalues of order 10⁻¹²
//! against ≥ 0.07 for the next), so near the solution the damped exact
//! Hessian factors and Newton converges quadratically; projecting in every
//! iteration instead made the convergence linear (a factor ≈ 0.74 per
//! iteration on that bunny at 10 mm, 49–197 iterations a load step against
//! 6–12, and 81 in the step where it topples). Iterations whose damped
//! exact Hessian does not factor use the damped projected one. The energy
//! and its gradient are unchanged, so the
//! equilibrium is exact. The term is left out when fixed points or targets
//! hold the object: the meshless discretisation has soft non-rigid modes
//! (λ far below H_jj) on which it would slow the tight solves of the adjoint
//! checks to a stall at the energy's rounding floor. A body with no support
//! at all in a direction a load acts along has no equilibrium, and Newton
//! fails on it ([`VeoError::ForwardFailed`]). A soft free body can also lose
//! its upright equilibrium as the load grows (it leans ever more under its
//! weight); Newton then rolls it over to the next minimum in many small
//! descent steps (docs/veo.md, the 10 mm bunny). The adjoint solves use the
//! exact Hessian, without the term.
//!
//! ## Large objects: the two-level solver
//! The Cholesky factor of the Hessian grows much faster than the cloud: on
//! the 23k-point bar of the benchmark (68k DOFs) it has 110M entries and a
//! factorisation takes 5–6 s. Above [`TWO_LEVEL_MIN_DOFS`] free DOFs
//! ([`ForwardSolver::Auto`]) Newton therefore solves each step by
//! conjugate gradients preconditioned with a two-level cycle
//! ([`geom_common::two_level`]): Chebyshev smoothing on the Hessian and an
//! exact solve of its Galerkin projection onto the displacements of a coarse
//! subset of the cloud, one point per cubic cell of [`COARSE_CELL_RATIO`]
//! times the sampling spacing, interpolated to every point by
//! linear moving least squares ([`geom_common::coarsening`]). The coarse space
//! holds every affine displacement, so rigid motions and uniform strains, the
//! modes smoothing cannot reach, are solved exactly there. Measured on that
//! bar near an equilibrium: 38 iterations to a relative residual of 10⁻⁸
//! (0.5–0.7 s), against 5–6 s for one factorisation. The adjoint solves of
//! learning use the same preconditioner. A cloud whose coarse subset is too
//! flat for the linear interpolation (a plate one or two coarse cells thick)
//! keeps the direct solver under `Auto`.
//!
//! ## Convergence
//! A solve stops when $\|\nabla E\|_2$ over the free DOFs falls below
//! [`ForwardOptions::relative_tolerance`] × the norm of the external load
//! (applied forces, gravity and the attraction at the starting point), or
//! below [`ForwardOptions::absolute_tolerance`].

use std::sync::Mutex;

use geom_common::assembly::{Assembler, ElementEnergy, HessianPattern, PsdProjection};
use geom_common::coarsening::{grid_subsample, linear_prolongation};
use geom_common::linear_solver::SparseCholesky;
use geom_common::newton::{
    Convergence, IndefiniteHessian, Newton, NewtonOptions, NewtonSolve, Objective,
};
use geom_common::sdf::{Obstacle, SignedDistance};
use geom_common::two_level::{Prolongation, TwoLevel, TwoLevelOptions};
use nalgebra::{DMatrixViewMut, Matrix3, Vector3};

use crate::error::{Result, VeoError};
use crate::material::LameField;
use crate::neo_hookean;
use crate::object::ElasticObject;

/// The Levenberg–Marquardt factor δ of the Newton Hessian H + δ·diag(H) of
/// a free object (module docs, "Rigid modes of a free object"): small
/// against the physical stiffness, large against round-off (the factored
/// matrix's condition grows as 1/δ).
pub const RIGID_MODE_DAMPING: f64 = 1e-8;

/// Free DOFs from which [`ForwardSolver::Auto`] uses the two-level solver
/// (module docs). `dreb bench veo --solver direct|two_level` on the clamped
/// bar, warm frame and 30-frame epoch, direct against two-level: 2.7k DOFs
/// 0.023 / 0.034 s and 1.3 / 1.6 s; 6.7k DOFs 0.13 / 0.10 s and 7.2 / 5.9 s;
/// 9.7k DOFs 0.29 / 0.12 s and 11.5 / 6.9 s; 18k DOFs 1.07 / 0.29 s and
/// 46 / 14 s.
pub const TWO_LEVEL_MIN_DOFS: usize = 5_000;

/// The coarse grid's cell over the sampling spacing: every 27th point or so
/// is coarse. Ratio 2 gives a coarse system eight times
/// larger for a third fewer iterations; ratio 4 half again as many
/// iterations (23k-point bar, near an equilibrium).
pub const COARSE_CELL_RATIO: f64 = 3.0;

/// Coarse points each point interpolates from (a linear fit in 3D needs
/// four; eight keep it well posed on irregular coarse sets).
pub const COARSE_NEIGHBOURS: usize = 8;

/// How forward solves solve for their Newton steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ForwardSolver {
    /// Two-level conjugate gradients from [`TWO_LEVEL_MIN_DOFS`] free DOFs
    /// on, where the cloud allows it; the direct solver below.
    #[default]
    Auto,
    /// Sparse Cholesky factorisations (reused as preconditioners when
    /// [`ForwardOptions::reuse_factor`] is set).
    Direct,
    /// Two-level conjugate gradients (module docs, "Large objects"); an
    /// error if the cloud does not admit the coarse interpolation.
    TwoLevel,
}

/// Which neighbourhood Hessian an energy assembles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HessianKind {
    /// The exact Hessian (adjoint solves, derivative checks).
    Exact,
    /// ∂²Ψ/∂F² projected onto eigenvalues ≥ `floor · μᵢ` (Newton).
    Projected {
        /// ε, relative to μᵢ.
        floor: f64,
    },
}

/// When a frame's Newton solve uses the projected Hessian
/// ([`HessianKind::Projected`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Projection {
    /// In every iteration.
    Always,
    /// Only in iterations whose exact Hessian is not positive definite: near
    /// a stable equilibrium the exact Hessian is definite, and Newton on it
    /// converges quadratically (measured: 4 iterations per frame on the
    /// clamped bar against 7 with the projection always on).
    #[default]
    WhenIndefinite,
}

/// External loads of one frame.
#[derive(Debug, Clone, Copy)]
pub struct Loads<'a> {
    /// Applied force per point (eq. 4.6); one entry per reference point.
    pub forces: &'a [Vector3<f64>],
    /// Attraction targets $(q, \mathbf x_q^*)$ of attached points (eq. 4.7).
    pub targets: &'a [(usize, Vector3<f64>)],
}

/// A secondary object the VEO must not penetrate (thesis §4.2.4).
#[derive(Debug, Clone)]
pub struct Contact {
    /// The obstacle, by its signed distance (negative inside).
    pub obstacle: Obstacle,
    /// Penalty constant α_c of eq. 4.12.
    pub stiffness: f64,
}

/// Options of the forward solver.
#[derive(Debug, Clone)]
pub struct ForwardOptions {
    /// Gravitational acceleration (direction and magnitude).
    pub gravity: Vector3<f64>,
    /// Mass density ρ; gravity on point `i` is ρ Vᵢ g.
    pub density: f64,
    /// Attraction constant α of eq. 4.7.
    pub attraction: f64,
    /// Eigenvalue floor ε of the Newton Hessian, relative to μᵢ.
    pub projection_floor: f64,
    /// When Newton projects the Hessian.
    pub projection: Projection,
    /// Gradient tolerance relative to the external load.
    pub relative_tolerance: f64,
    /// Absolute gradient tolerance.
    pub absolute_tolerance: f64,
    /// Newton iterations allowed.
    pub max_iterations: usize,
    /// Newton solves each iteration by conjugate gradients preconditioned
    /// with the workspace's last factorisation (of an earlier frame or
    /// iteration) and factors only when they fail
    /// ([`NewtonSolve::ReuseFactor`]); the unrolled derivative's solves
    /// always factor, since eq. 4.11 differentiates exact Newton steps.
    pub reuse_factor: bool,
    /// Direct or two-level solves (module docs, "Large objects").
    pub solver: ForwardSolver,
    /// Obstacles with their contact penalties (eq. 4.12–4.13).
    pub contacts: Vec<Contact>,
}

impl Default for ForwardOptions {
    /// No gravity, ρ = 0, α = 10⁴, ε = 10⁻⁴ (projected when indefinite),
    /// relative tolerance 10⁻⁷ (tighter
    /// runs into the rounding floor of ‖∇E‖, where Newton stops on its step
    /// test after futile line searches),
    /// absolute 10⁻¹², 100 iterations, factor reuse, the solver chosen by
    /// size, no obstacles.
    fn default() -> Self {
        Self {
            gravity: Vector3::zeros(),
            density: 0.0,
            attraction: 1e4,
            projection_floor: 1e-4,
            projection: Projection::WhenIndefinite,
            relative_tolerance: 1e-7,
            absolute_tolerance: 1e-12,
            max_iterations: 100,
            reuse_factor: true,
            solver: ForwardSolver::Auto,
            contacts: Vec::new(),
        }
    }
}

/// Loads of one frame after validation, resolved per point.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedLoads {
    /// Total force per point: applied force plus gravity.
    pub forces: Vec<Vector3<f64>>,
    /// Attraction target per point, if any.
    pub targets: Vec<Option<Vector3<f64>>>,
}

/// The total energy $E = E_{NH} + E_W + E_A$ of one frame (module docs
/// for the element layout).
#[derive(Debug, Clone, Copy)]
pub struct VeoEnergy<'a> {
    /// The object.
    pub object: &'a ElasticObject,
    /// The Lamé parameters.
    pub lame: &'a LameField,
    /// The frame's loads.
    pub loads: &'a ResolvedLoads,
    /// Attraction constant α.
    pub attraction: f64,
    /// Obstacles (eq. 4.12–4.13).
    pub contacts: &'a [Contact],
    /// Which neighbourhood Hessian to assemble.
    pub hessian: HessianKind,
}

impl VeoEnergy<'_> {
    fn n(&self) -> usize {
        self.object.len()
    }

    #[allow(non_snake_case)]
    fn deformation_gradient(&self, i: usize, x_e: &[f64]) -> Matrix3<f64> {
        self.object
            .stencils()
            .deformation_gradient_from_local(i, x_e)
    }
}

impl ElementEnergy for VeoEnergy<'_> {
    fn num_elements(&self) -> usize {
        2 * self.n()
    }

    fn element_dofs(&self, e: usize) -> &[usize] {
        let n = self.n();
        if e < n {
            self.object.stencil_dofs(e)
        } else {
            self.object.point_dofs(e - n)
        }
    }

    #[allow(non_snake_case)]
    fn element_value(&self, e: usize, x_e: &[f64]) -> f64 {
        let n = self.n();
        if e < n {
            let F = self.deformation_gradient(e, x_e);
            self.object.volumes()[e] * neo_hookean::energy_density(&F, self.lame.get(e))
        } else {
            let i = e - n;
            let y = Vector3::new(x_e[0], x_e[1], x_e[2]);
            // Work measured from the rest position: the same gradient as
            // −f·y, but a value of the size of the energy changes, so the
            // line search's Armijo test is not swamped by rounding of large
            // constant terms.
            let mut value = -self.loads.forces[i].dot(&(y - self.object.rest_positions()[i]));
            if let Some(target) = self.loads.targets[i] {
                value += self.attraction * (y - target).norm_squared();
            }
            let v = self.object.volumes()[i];
            for c in self.contacts {
                let d = c.obstacle.distance(&y);
                if d < 0.0 {
                    value += v * c.stiffness * d * d;
                }
            }
            value
        }
    }

    #[allow(non_snake_case)]
    fn element_gradient_into(&self, e: usize, x_e: &[f64], grad: &mut [f64]) {
        let n = self.n();
        if e < n {
            let F = self.deformation_gradient(e, x_e);
            let P = neo_hookean::first_piola(&F, self.lame.get(e)) * self.object.volumes()[e];
            self.object.stencils().gradient_into(e, &P, grad);
        } else {
            let i = e - n;
            let y = Vector3::new(x_e[0], x_e[1], x_e[2]);
            let mut g = -self.loads.forces[i];
            if let Some(target) = self.loads.targets[i] {
                g += (y - target) * (2.0 * self.attraction);
            }
            let v = self.object.volumes()[i];
            for c in self.contacts {
                let d = c.obstacle.distance(&y);
                if d < 0.0 {
                    g += c.obstacle.gradient(&y) * (2.0 * v * c.stiffness * d);
                }
            }
            grad.copy_from_slice(g.as_slice());
        }
    }

    #[allow(non_snake_case)]
    fn element_hessian_into(&self, e: usize, x_e: &[f64], mut hess: DMatrixViewMut<'_, f64>) {
        let n = self.n();
        if e < n {
            let F = self.deformation_gradient(e, x_e);
            let lame = self.lame.get(e);
            let mut h = match self.hessian {
                HessianKind::Exact => neo_hookean::stiffness(&F, lame),
                HessianKind::Projected { floor } => {
                    neo_hookean::projected_stiffness(&F, lame, floor * lame.mu)
                }
            };
            h *= self.object.volumes()[e];
            self.object.stencils().hessian_into(e, &h, hess);
        } else {
            let i = e - n;
            let mut h = Matrix3::zeros();
            if self.loads.targets[i].is_some() {
                h += Matrix3::identity() * (2.0 * self.attraction);
            }
            let y = Vector3::new(x_e[0], x_e[1], x_e[2]);
            let v = self.object.volumes()[i];
            for c in self.contacts {
                let (d, grad_d, hess_d) = c.obstacle.evaluate(&y);
                if d < 0.0 {
                    let k = 2.0 * v * c.stiffness;
                    let mut block = (grad_d * grad_d.transpose() + hess_d * d) * k;
                    // The curvature term d ∇²d is negative for convex
                    // obstacles; Newton gets the Gauss–Newton part only.
                    if matches!(self.hessian, HessianKind::Projected { .. }) {
                        block = grad_d * grad_d.transpose() * k;
                    }
                    h += block;
                }
            }
            for a in 0..3 {
                for b in 0..3 {
                    hess[(a, b)] = h[(a, b)];
                }
            }
        }
    }

    fn element_max_step(&self, _e: usize, _x_e: &[f64], _dx_e: &[f64]) -> f64 {
        // J ≤ 0 is rejected through the infinite energy in the line search;
        // a closed-form bound would need the roots of a cubic per stencil.
        f64::INFINITY
    }
}

/// The outcome of one forward solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForwardReport {
    /// Newton iterations.
    pub iterations: usize,
    /// Final total energy.
    pub energy: f64,
    /// Final ‖∇E‖ over the free DOFs.
    pub gradient_norm: f64,
    /// The gradient threshold used.
    pub tolerance: f64,
    /// Iterations whose Hessian needed a diagonal shift to be factored.
    pub shifts_used: usize,
    /// Whether the run stopped on the step-size test rather than the
    /// gradient test (the gradient then sits at its rounding floor).
    pub stopped_on_step: bool,
    /// Numeric factorisations of the Hessian, shifted ones included.
    pub factorisations: usize,
    /// Conjugate-gradient iterations, with a reused factor
    /// ([`ForwardOptions::reuse_factor`]) or the two-level preconditioner.
    pub cg_iterations: usize,
    /// Coarse operators formed and factored by the two-level solver.
    pub coarse_updates: usize,
}

/// Buffers and factorisations of one solve at a time.
#[derive(Debug)]
pub(crate) struct Workspace {
    pub(crate) assembler: Assembler,
    pub(crate) newton: Newton,
    /// The adjoint solves' factorisation, analysed on first use.
    cholesky: Option<SparseCholesky>,
    pub(crate) values: Vec<f64>,
    x: Vec<f64>,
}

/// The forward simulator of one object: the Hessian pattern is built once,
/// and a pool of workspaces (symbolic factorisations, buffers) is reused by
/// every solve, including solves of several frames in parallel.
#[derive(Debug)]
pub struct Simulator {
    object: ElasticObject,
    options: ForwardOptions,
    pattern: HessianPattern,
    /// The coarse interpolation of the two-level solver, when it is used.
    prolongation: Option<Prolongation>,
    pool: Mutex<Vec<Workspace>>,
}

impl Simulator {
    /// A simulator of `object`.
    ///
    /// # Errors
    /// [`VeoError::InvalidParameter`] for unusable options.
    pub fn try_new(object: ElasticObject, options: ForwardOptions) -> Result<Self> {
        check_options(&options)?;
        let n = object.len();
        let loads = ResolvedLoads {
            forces: vec![Vector3::zeros(); n],
            targets: vec![None; n],
        };
        let template = VeoEnergy {
            object: &object,
            lame: object.lame(),
            loads: &loads,
            attraction: options.attraction,
            contacts: &options.contacts,
            hessian: HessianKind::Exact,
        };
        let pattern = HessianPattern::with_removed_dofs(&template, 3 * n, &object.fixed_dofs());
        let prolongation = match options.solver {
            ForwardSolver::Direct => None,
            ForwardSolver::Auto if pattern.num_free() < TWO_LEVEL_MIN_DOFS => None,
            ForwardSolver::Auto => coarse_prolongation(&object).ok(),
            ForwardSolver::TwoLevel => Some(coarse_prolongation(&object)?),
        };
        Ok(Self {
            object,
            options,
            pattern,
            prolongation,
            pool: Mutex::new(Vec::new()),
        })
    }

    /// Whether Newton solves by two-level conjugate gradients (module docs,
    /// "Large objects").
    pub fn uses_two_level(&self) -> bool {
        self.prolongation.is_some()
    }

    /// The object.
    pub fn object(&self) -> &ElasticObject {
        &self.object
    }

    /// The options.
    pub fn options(&self) -> &ForwardOptions {
        &self.options
    }

    /// The Hessian pattern (fixed points removed).
    pub fn pattern(&self) -> &HessianPattern {
        &self.pattern
    }

    /// Replaces the gravitational acceleration (e.g. ramped over quasistatic
    /// steps). The Hessian pattern and the pooled symbolic factorisations are
    /// kept: gravity only changes the point forces.
    ///
    /// # Errors
    /// [`VeoError::InvalidParameter`] for a non-finite vector.
    pub fn set_gravity(&mut self, gravity: Vector3<f64>) -> Result<()> {
        check_gravity(&gravity)?;
        self.options.gravity = gravity;
        Ok(())
    }

    /// Replaces the obstacles (e.g. moved to their pose of the next step).
    /// The Hessian pattern and the pooled symbolic factorisations are kept:
    /// contact terms live in the per-point 3×3 blocks, which are in the
    /// pattern whatever the obstacles. Applied forces and attraction
    /// targets are per solve ([`Loads`]).
    ///
    /// # Errors
    /// [`VeoError::InvalidParameter`] for a negative or non-finite stiffness.
    pub fn set_contacts(&mut self, contacts: Vec<Contact>) -> Result<()> {
        check_contacts(&contacts)?;
        self.options.contacts = contacts;
        Ok(())
    }

    /// Validates the loads of frame `frame` and resolves them per point.
    ///
    /// # Errors
    /// [`VeoError::FramePointCount`] if there is not one force per point,
    /// [`VeoError::NonFiniteFrameValue`] for a non-finite force or target,
    /// [`VeoError::UnknownPoint`] for a target index out of range.
    pub fn resolve_loads(&self, loads: &Loads<'_>, frame: usize) -> Result<ResolvedLoads> {
        let n = self.object.len();
        if loads.forces.len() != n {
            return Err(VeoError::FramePointCount {
                frame,
                what: "forces",
                len: loads.forces.len(),
                expected: n,
            });
        }
        if let Some(point) = loads.forces.iter().position(|f| !is_finite(f)) {
            return Err(VeoError::NonFiniteFrameValue {
                frame,
                point,
                what: "force",
            });
        }
        let g = self.options.gravity * self.options.density;
        let forces = loads
            .forces
            .iter()
            .zip(self.object.volumes())
            .map(|(f, &v)| f + g * v)
            .collect();
        let mut targets = vec![None; n];
        for &(point, target) in loads.targets {
            if point >= n {
                return Err(VeoError::UnknownPoint {
                    frame,
                    point,
                    num_points: n,
                    what: "target",
                });
            }
            if !is_finite(&target) {
                return Err(VeoError::NonFiniteFrameValue {
                    frame,
                    point,
                    what: "target",
                });
            }
            targets[point] = Some(target);
        }
        Ok(ResolvedLoads { forces, targets })
    }

    /// The energy of frame loads with Lamé parameters `lame`.
    pub fn energy<'a>(
        &'a self,
        lame: &'a LameField,
        loads: &'a ResolvedLoads,
        hessian: HessianKind,
    ) -> VeoEnergy<'a> {
        VeoEnergy {
            object: &self.object,
            lame,
            loads,
            attraction: self.options.attraction,
            contacts: &self.options.contacts,
            hessian,
        }
    }

    /// Solves frame `frame` for its equilibrium, starting from `positions`
    /// (a warm start, e.g. the previous frame's solution or P₀) and leaving
    /// the solution there. Fixed points are reset to their rest positions.
    ///
    /// # Errors
    /// - [`VeoError::FieldLength`] if `lame` does not match the object;
    /// - [`VeoError::FramePointCount`] / [`VeoError::NonFiniteFrameValue`]
    ///   for unusable warm-start positions;
    /// - load errors of [`resolve_loads`](Self::resolve_loads);
    /// - [`VeoError::ForwardFailed`] if Newton's method fails or does not
    ///   converge within [`ForwardOptions::max_iterations`].
    pub fn solve(
        &self,
        lame: &LameField,
        loads: &Loads<'_>,
        frame: usize,
        positions: &mut [Vector3<f64>],
    ) -> Result<ForwardReport> {
        let resolved = self.resolve_loads(loads, frame)?;
        self.solve_resolved(lame, &resolved, frame, positions)
    }

    /// [`solve`](Self::solve) with loads already resolved.
    ///
    /// # Errors
    /// As [`solve`](Self::solve), load errors excepted.
    pub fn solve_resolved(
        &self,
        lame: &LameField,
        loads: &ResolvedLoads,
        frame: usize,
        positions: &mut [Vector3<f64>],
    ) -> Result<ForwardReport> {
        self.check_state(lame, frame, positions)?;
        let mut ws = self.take_workspace()?;
        let result = self.newton_solve(&mut ws, lame, loads, frame, positions, None);
        self.return_workspace(ws);
        result.map(|(report, _)| report)
    }

    pub(crate) fn check_state(
        &self,
        lame: &LameField,
        frame: usize,
        positions: &[Vector3<f64>],
    ) -> Result<()> {
        let n = self.object.len();
        if lame.len() != n {
            return Err(VeoError::FieldLength {
                name: "lame",
                len: lame.len(),
                expected: n,
            });
        }
        if positions.len() != n {
            return Err(VeoError::FramePointCount {
                frame,
                what: "warm-start positions",
                len: positions.len(),
                expected: n,
            });
        }
        if let Some(point) = positions.iter().position(|p| !is_finite(p)) {
            return Err(VeoError::NonFiniteFrameValue {
                frame,
                point,
                what: "position",
            });
        }
        Ok(())
    }

    pub(crate) fn newton_solve(
        &self,
        ws: &mut Workspace,
        lame: &LameField,
        loads: &ResolvedLoads,
        frame: usize,
        positions: &mut [Vector3<f64>],
        iterates: Option<&mut Vec<Vec<f64>>>,
    ) -> Result<(ForwardReport, Vec<f64>)> {
        let rest = self.object.rest_positions();
        for (i, fixed) in self.object.fixed().iter().enumerate() {
            if *fixed {
                positions[i] = rest[i];
            }
        }
        flatten_into(positions, &mut ws.x);
        let scale = self.load_scale(loads, positions);
        let projected = self.energy(
            lame,
            loads,
            HessianKind::Projected {
                floor: self.options.projection_floor,
            },
        );
        let held =
            self.object.fixed().iter().any(|&f| f) || loads.targets.iter().any(Option::is_some);
        let (energy, indefinite) = match self.options.projection {
            Projection::Always => (projected, IndefiniteHessian::Shift),
            Projection::WhenIndefinite => (
                self.energy(lame, loads, HessianKind::Exact),
                // The projection is the stencils' own (of ∂²Ψ/∂F²), done by
                // `projected`; no element-block projection on top.
                IndefiniteHessian::Project(PsdProjection::None),
            ),
        };
        let solve = if self.prolongation.is_some() && iterates.is_none() {
            NewtonSolve::TWO_LEVEL
        } else if self.options.reuse_factor && iterates.is_none() {
            NewtonSolve::REUSE_FACTOR
        } else {
            NewtonSolve::Factor
        };
        let newton_options = NewtonOptions {
            max_iterations: self.options.max_iterations,
            gradient_tolerance: self.options.absolute_tolerance,
            relative_gradient_tolerance: self.options.relative_tolerance,
            gradient_scale: scale,
            indefinite,
            solve,
            ..NewtonOptions::default()
        };
        let mut objective = FrameObjective {
            energy,
            projected,
            assembler: &mut ws.assembler,
            iterates,
            damping: if held { 0.0 } else { RIGID_MODE_DAMPING },
        };
        let outcome = ws
            .newton
            .minimize(&mut objective, &mut ws.x, &newton_options);
        unflatten(&ws.x, positions);
        let report = outcome.map_err(|cause| VeoError::ForwardFailed { frame, cause })?;
        let step_lengths = report.history.iter().map(|r| r.step_length).collect();
        let forward = ForwardReport {
            iterations: report.iterations,
            energy: report.energy,
            gradient_norm: report.gradient_norm,
            tolerance: newton_options.gradient_threshold(),
            shifts_used: report.shifts_used,
            stopped_on_step: report.converged == Convergence::StepSize,
            factorisations: report.factorisations,
            cg_iterations: report.cg_iterations,
            coarse_updates: report.coarse_updates,
        };
        Ok((forward, step_lengths))
    }

    /// ‖f‖ over the free DOFs plus the attraction force at `positions`.
    fn load_scale(&self, loads: &ResolvedLoads, positions: &[Vector3<f64>]) -> f64 {
        let fixed = self.object.fixed();
        let mut sum = 0.0;
        for i in 0..positions.len() {
            if fixed[i] {
                continue;
            }
            let mut f = loads.forces[i];
            if let Some(t) = loads.targets[i] {
                f += (t - positions[i]) * (2.0 * self.options.attraction);
            }
            sum += f.norm_squared();
        }
        sum.sqrt()
    }

    /// A pooled workspace, or a new one if the pool is empty.
    pub(crate) fn take_workspace(&self) -> Result<Workspace> {
        match self.pool.lock().expect("workspace pool").pop() {
            Some(ws) => Ok(ws),
            None => self.new_workspace(),
        }
    }

    /// A new workspace: no factorisation, no Newton direction carried.
    pub(crate) fn new_workspace(&self) -> Result<Workspace> {
        let mut newton = Newton::new(&self.pattern)?;
        if let Some(two_level) = self.new_two_level()? {
            newton.set_two_level(two_level);
        }
        Ok(Workspace {
            assembler: Assembler::new(self.pattern.clone()),
            newton,
            cholesky: None,
            values: self.pattern.new_values(),
            x: vec![0.0; 3 * self.object.len()],
        })
    }

    /// A two-level preconditioner on the simulator's pattern, if Newton
    /// uses one (module docs, "Large objects").
    pub(crate) fn new_two_level(&self) -> Result<Option<TwoLevel>> {
        self.prolongation
            .as_ref()
            .map(|prolongation| {
                TwoLevel::new(&self.pattern, 3, prolongation, TwoLevelOptions::default())
                    .map_err(VeoError::from)
            })
            .transpose()
    }

    pub(crate) fn return_workspace(&self, ws: Workspace) {
        self.pool.lock().expect("workspace pool").push(ws);
    }
}

impl Workspace {
    /// Factors the Hessian in `values` with the adjoint solves' Cholesky
    /// solver (its symbolic analysis done on first use) and returns it.
    pub(crate) fn factor_values(
        &mut self,
    ) -> std::result::Result<&mut SparseCholesky, geom_common::Error> {
        if self.cholesky.is_none() {
            self.cholesky = Some(SparseCholesky::from_pattern(self.assembler.pattern())?);
        }
        let cholesky = self.cholesky.as_mut().expect("built above");
        cholesky.factor(&self.values)?;
        Ok(cholesky)
    }
}

/// The two-level solver's coarse points (one per cell of
/// [`COARSE_CELL_RATIO`] × the spacing, the cube root of the median point
/// volume) and their linear interpolation to every point. The volume gives
/// the lattice spacing of a jittered lattice; the nearest-neighbour distance
/// of jittered points is a fifth shorter and made the coarse set twice as
/// large (2112 against 972 points on the 23k bar) for no fewer iterations.
///
/// # Errors
/// [`VeoError::Geom`] if the coarse points are too few or too flat for the
/// interpolation.
fn coarse_prolongation(object: &ElasticObject) -> Result<Prolongation> {
    let rest = object.rest_positions();
    let mut volumes = object.volumes().to_vec();
    volumes.sort_by(f64::total_cmp);
    let spacing = volumes[volumes.len() / 2].cbrt();
    let coarse = grid_subsample(rest, COARSE_CELL_RATIO * spacing)?;
    Ok(linear_prolongation(rest, &coarse, COARSE_NEIGHBOURS)?)
}

/// An energy assembled with a borrowed [`Assembler`].
struct FrameObjective<'a, 'e> {
    energy: VeoEnergy<'e>,
    /// The same energy with projected stencil Hessians.
    projected: VeoEnergy<'e>,
    assembler: &'a mut Assembler,
    /// When set, every point where a Hessian is assembled (each Newton
    /// iterate but the last) is appended.
    iterates: Option<&'a mut Vec<Vec<f64>>>,
    /// δ of the Newton Hessian H + δ·diag(H) (module docs, "Rigid modes of a
    /// free object"); 0 for a held object.
    damping: f64,
}

impl Objective for FrameObjective<'_, '_> {
    fn pattern(&self) -> &HessianPattern {
        self.assembler.pattern()
    }

    fn value(&mut self, x: &[f64]) -> f64 {
        self.assembler.value(&self.energy, x)
    }

    fn gradient_into(&mut self, x: &[f64], grad: &mut [f64]) {
        self.assembler.gradient_into(&self.energy, x, grad);
    }

    fn hessian_into(&mut self, x: &[f64], values: &mut [f64]) {
        if let Some(iterates) = self.iterates.as_deref_mut() {
            iterates.push(x.to_vec());
        }
        self.assembler
            .hessian_into(&self.energy, x, PsdProjection::None, values);
        self.add_damping(values);
    }

    fn projected_hessian_into(
        &mut self,
        x: &[f64],
        projection: PsdProjection,
        values: &mut [f64],
    ) -> bool {
        self.assembler
            .hessian_into(&self.projected, x, projection, values);
        self.add_damping(values);
        true
    }
}

impl FrameObjective<'_, '_> {
    /// Scales the diagonal by 1 + δ for objects without support.
    fn add_damping(&self, values: &mut [f64]) {
        if self.damping > 0.0 {
            for &k in self.assembler.pattern().diagonal_slots() {
                values[k] *= 1.0 + self.damping;
            }
        }
    }
}

/// Validates [`ForwardOptions`] for [`Simulator::try_new`].
fn check_options(options: &ForwardOptions) -> Result<()> {
    let checks = [
        ("density", options.density, options.density >= 0.0),
        ("attraction", options.attraction, options.attraction >= 0.0),
        (
            "projection_floor",
            options.projection_floor,
            options.projection_floor > 0.0,
        ),
        (
            "relative_tolerance",
            options.relative_tolerance,
            options.relative_tolerance >= 0.0,
        ),
        (
            "absolute_tolerance",
            options.absolute_tolerance,
            options.absolute_tolerance > 0.0,
        ),
    ];
    for (name, value, ok) in checks {
        if !(ok && value.is_finite()) {
            return Err(VeoError::InvalidParameter {
                name,
                value,
                reason: "must be finite and non-negative (floor and absolute tolerance > 0)",
            });
        }
    }
    check_contacts(&options.contacts)?;
    check_gravity(&options.gravity)?;
    Ok(())
}

fn check_contacts(contacts: &[Contact]) -> Result<()> {
    for c in contacts {
        if !(c.stiffness.is_finite() && c.stiffness >= 0.0) {
            return Err(VeoError::InvalidParameter {
                name: "contact stiffness",
                value: c.stiffness,
                reason: "must be finite and ≥ 0",
            });
        }
    }
    Ok(())
}

fn check_gravity(gravity: &Vector3<f64>) -> Result<()> {
    if gravity.iter().all(|g| g.is_finite()) {
        Ok(())
    } else {
        Err(VeoError::InvalidParameter {
            name: "gravity",
            value: gravity.norm(),
            reason: "must be finite",
        })
    }
}

fn is_finite(v: &Vector3<f64>) -> bool {
    v.iter().all(|c| c.is_finite())
}

/// Positions as a flat DOF vector (point `i` at `3i..3i+3`).
pub fn flatten(positions: &[Vector3<f64>]) -> Vec<f64> {
    let mut x = Vec::with_capacity(3 * positions.len());
    flatten_into(positions, &mut x);
    x
}

pub(crate) fn flatten_into(positions: &[Vector3<f64>], x: &mut Vec<f64>) {
    x.clear();
    x.extend(positions.iter().flat_map(|p| [p.x, p.y, p.z]));
}

/// A flat DOF vector back into positions.
pub fn unflatten(x: &[f64], positions: &mut [Vector3<f64>]) {
    for (p, c) in positions.iter_mut().zip(x.chunks_exact(3)) {
        *p = Vector3::new(c[0], c[1], c[2]);
    }
}
