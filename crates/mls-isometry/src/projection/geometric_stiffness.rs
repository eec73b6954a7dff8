//! Geometric stiffness (Tournier et al. 2015) in the projection: each
//! iteration after the first is a Newton-type step on the optimality
//! conditions of the true projection `min ½‖x − x₀‖²_M s.t. C(x) = 0`
//! (thesis §3.4), with the constraints' geometric stiffness kept.
//!
//! With the multipliers scaled as in Fast Projections (`x = x₀ − Δt² M⁻¹ Jᵀλ`
//! at the solution), the conditions are `r = M(x − x₀) + Δt² Jᵀλ = 0` and
//! `C(x) = 0`, and the step solves
//!
//! `[M̃, Δt² Jᵀ; J, 0] [δx; δλ] = −[r; C]`, `M̃ = M + Δt² K̃`,
//!
//! with `K̃` the constraints' geometric stiffness
//! ([`ConstraintSet::geometric_stiffness`]), positive semidefinite per group,
//! so `M̃` stays positive definite (Tournier et al.'s condition). For the MLS
//! pair it is the stress stiffness `dF ↦ 2 dF S₊` of the membrane stress `S`
//! the multipliers exert.
//!
//! **Multipliers.** Both the MLS pair (degenerate at the isometric state)
//! and per-edge constraints (about 3V edges for 3V − 6 degrees of freedom)
//! are redundant, so `Jᵀ` has a (near) null space along which the
//! multipliers accumulated by Fast Projections are arbitrary: the force
//! `Jᵀλ` does not see them, `K̃` does (measured: 10⁵× too stiff, the
//! locking square rose above its pins; docs/isometry.md). So each step
//! starts from the multipliers that best explain the displacement so far,
//! the regularised least-squares estimate
//! `(A + ε diag(A)) λ = −J (x − x₀)`, `A = Δt² J M⁻¹ Jᵀ`, `ε` =
//! [`ESTIMATE_REGULARISATION`] (a standard SQP multiplier estimate; `ε`
//! damps the near-null directions).
//!
//! **Solve.** Eliminating `δx`,
//! `(Δt² J M̃⁻¹ Jᵀ) δλ = C − J M̃⁻¹ r`, `δx = −M̃⁻¹ (r + Δt² Jᵀδλ)`.
//! `M̃` has one block per constraint group; it is assembled on the
//! fallback's pattern and factored once per iteration. `J M̃⁻¹ Jᵀ` is
//! dense, so the constraint-space system is solved by conjugate gradients
//! that apply `M̃⁻¹` with that factor, preconditioned by the factor of Fast
//! Projections' `Δt² J M⁻¹ Jᵀ`.
//!
//! With `K̃ = 0` and `r = 0` the step is the Fast Projections step. `r` pulls
//! the iterates towards the M-projection of `x₀` (up to the estimate's
//! regularisation), the point the fallback seeks. `K̃` maps rigid
//! translations to zero (the constraints do not change under them), so
//! `1ᵀM̃ = 1ᵀM` and every step keeps the total momentum `Σ m (x − x₀)` at
//! zero.

use geom_common::assembly::{HessianPattern, PsdProjection};
use geom_common::conjugate_gradient::{CgOutcome, PreconditionedOperator};
use geom_common::linear_solver::SparseCholesky;
use nalgebra::Vector3;
use rayon::prelude::*;

use super::lagrangian::{GroupPenalty, LagrangianSystem};
use super::{
    Layout, ProjectionOptions, ProjectionStats, Projector, factor_constraint_matrix,
    preconditioned_solve,
};
use crate::constraints::ConstraintSet;
use crate::error::Result;

/// The iterate of a projection with geometric stiffness.
pub(super) struct StiffnessPoint<'a> {
    /// Current positions.
    pub(super) x: &'a [Vector3<f64>],
    /// The unconstrained step.
    pub(super) x0: &'a [Vector3<f64>],
    pub(super) masses: &'a [f64],
}

/// Relative Tikhonov weight `ε` of the multiplier estimate. The locking
/// square's motion hardly depends on it (free-edge drop 0.268–0.280 m for
/// `ε` from 10⁻⁶ to 10⁻¹, both samplings; docs/isometry.md).
const ESTIMATE_REGULARISATION: f64 = 1e-3;

/// `u ← M̃⁻¹ u` per sample with the factor of `M̃` on `pattern` (pinned
/// samples get zero).
fn apply_inverse(
    pattern: &HessianPattern,
    factor: &mut SparseCholesky,
    u: &mut [Vector3<f64>],
    full: &mut Vec<f64>,
    reduced: &mut Vec<f64>,
) {
    full.clear();
    full.extend(u.iter().flat_map(|p| [p.x, p.y, p.z]));
    reduced.resize(pattern.num_free(), 0.0);
    pattern.gather_free(full, reduced);
    factor.solve_in_place(reduced);
    full.fill(0.0);
    pattern.scatter_free(reduced, full);
    for (p, c) in u.iter_mut().zip(full.chunks_exact(3)) {
        *p = Vector3::new(c[0], c[1], c[2]);
    }
}

/// `scale · J M̃⁻¹ Jᵀ + diag(shift)`, preconditioned by the layout's factor
/// of `scale · J M⁻¹ Jᵀ + diag(shift)`.
struct StiffOperator<'a> {
    layout: &'a mut Layout,
    jacobian: &'a [f64],
    pattern: &'a HessianPattern,
    factor: &'a mut SparseCholesky,
    scale: f64,
    shift: &'a [f64],
    work: &'a mut [Vector3<f64>],
    full: Vec<f64>,
    reduced: Vec<f64>,
}

impl PreconditionedOperator for StiffOperator<'_> {
    fn apply(&mut self, x: &[f64], y: &mut [f64]) {
        self.layout.transpose_mul_into(self.jacobian, x, self.work);
        apply_inverse(
            self.pattern,
            self.factor,
            self.work,
            &mut self.full,
            &mut self.reduced,
        );
        self.layout.mul(self.jacobian, self.work, y);
        y.par_iter_mut()
            .zip(x)
            .zip(self.shift)
            .for_each(|((o, v), d)| *o = self.scale * *o + d * v);
    }

    fn precondition(&mut self, r: &mut [f64]) {
        self.layout.cholesky.solve_in_place(r);
    }
}

impl Projector {
    /// The Newton step `δx` (returned) and `δλ` (into `dlambda`) at `point`,
    /// with the Jacobian, constraint values and shift of the iterate already
    /// in `self`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn stiff_step(
        &mut self,
        layout: &mut Layout,
        sets: &[&dyn ConstraintSet],
        point: &StiffnessPoint<'_>,
        lambda: &mut [f64],
        dt2: f64,
        dlambda: &mut [f64],
        options: &ProjectionOptions,
        stats: &mut ProjectionStats,
    ) -> Result<Vec<Vector3<f64>>> {
        let n = point.x.len();
        self.estimate_multipliers(layout, point, dt2, lambda, stats)?;
        let fresh = !options.reuse_factor || self.stale || !layout.cholesky.is_factored();
        if fresh {
            self.refactor(layout, dt2, stats)?;
        }
        let system = self.lagrangian_system(layout, sets)?;
        if system.cholesky.is_none() {
            system.cholesky = Some(SparseCholesky::from_pattern(system.assembler.pattern())?);
        }
        let LagrangianSystem {
            dof_off,
            dofs,
            assembler,
            cholesky,
            values,
            ..
        } = self.lagrangian.as_mut().expect("the system was just built");
        let penalty = GroupPenalty {
            sets,
            layout,
            dof_off,
            dofs,
            y: point.x.to_vec(),
            mu: lambda.iter().map(|l| dt2 * l).collect(),
            rho: 0.0,
            geometric: true,
        };
        let flat: Vec<f64> = point.x.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        assembler.hessian_into(&penalty, &flat, PsdProjection::None, values);
        drop(penalty);
        let pattern = assembler.pattern();
        for (r, &d) in pattern.free_dofs().iter().enumerate() {
            values[pattern.diagonal_slots()[r]] += point.masses[d / 3];
        }
        let cholesky = cholesky.as_mut().expect("analysed above");
        cholesky.factor(values)?;
        stats.stiffness_factorisations += 1;

        // r = M(x − x₀) + Δt² Jᵀλ on the free samples.
        let mut residual = layout.transpose_mul(&self.jacobian, lambda, n);
        residual.par_iter_mut().enumerate().for_each(|(a, r)| {
            *r = if layout.free[a] {
                (point.x[a] - point.x0[a]) * point.masses[a] + *r * dt2
            } else {
                Vector3::zeros()
            };
        });
        let (mut full, mut reduced) = (Vec::new(), Vec::new());
        let mut w = residual.clone();
        apply_inverse(pattern, cholesky, &mut w, &mut full, &mut reduced);
        let mut rhs = vec![0.0; layout.num_rows()];
        layout.mul(&self.jacobian, &w, &mut rhs);
        rhs.iter_mut()
            .zip(&self.values)
            .for_each(|(b, c)| *b = c - *b);

        let mut outcome = self.stiff_solve(layout, dt2, &rhs, dlambda, options, stats);
        if !outcome.converged() && !fresh {
            // The preconditioner is too old: refactor it at this Jacobian
            // and try again.
            self.refactor(layout, dt2, stats)?;
            outcome = self.stiff_solve(layout, dt2, &rhs, dlambda, options, stats);
        }
        // An unconverged solve is still used: the step control checks it.
        self.stale = !outcome.converged() || 2 * outcome.iterations > options.max_solver_iterations;

        // δx = −M̃⁻¹ (r + Δt² Jᵀδλ).
        let LagrangianSystem {
            assembler,
            cholesky,
            ..
        } = self.lagrangian.as_mut().expect("the system was built");
        let mut dx = layout.transpose_mul(&self.jacobian, dlambda, n);
        dx.par_iter_mut()
            .zip(&residual)
            .for_each(|(d, r)| *d = -(r + *d * dt2));
        apply_inverse(
            assembler.pattern(),
            cholesky.as_mut().expect("factored above"),
            &mut dx,
            &mut full,
            &mut reduced,
        );
        Ok(dx)
    }

    /// Replaces `lambda` by the multipliers that best explain the
    /// displacement so far: `min ‖Δt² M⁻¹Jᵀλ + (x − x₀)‖²_M + ε ‖λ‖²_D`, i.e.
    /// `(A + ε D) λ = −J (x − x₀)` with `A = Δt² J M⁻¹ Jᵀ`, `D = diag(A)`.
    fn estimate_multipliers(
        &mut self,
        layout: &mut Layout,
        point: &StiffnessPoint<'_>,
        dt2: f64,
        lambda: &mut [f64],
        stats: &mut ProjectionStats,
    ) -> Result<()> {
        let displacement: Vec<Vector3<f64>> =
            point.x.iter().zip(point.x0).map(|(x, x0)| x - x0).collect();
        layout.mul(&self.jacobian, &displacement, lambda);
        lambda.iter_mut().for_each(|l| *l = -*l);
        layout.assemble(
            &self.jacobian,
            &self.inverse_mass,
            dt2,
            0.0,
            &mut self.matrix,
        );
        for &k in &layout.diagonal {
            self.matrix[k] *= 1.0 + ESTIMATE_REGULARISATION;
        }
        if layout.estimate.is_none() {
            layout.estimate = Some(SparseCholesky::new(layout.structure.as_ref())?);
        }
        let factor = layout.estimate.as_mut().expect("just built");
        factor_constraint_matrix(factor, &self.matrix)?;
        stats.factorisations += 1;
        factor.solve_in_place(lambda);
        Ok(())
    }

    /// Solves `(Δt² J M̃⁻¹ Jᵀ + diag(shift)) x = b` by preconditioned
    /// conjugate gradients with the current factors.
    fn stiff_solve(
        &mut self,
        layout: &mut Layout,
        dt2: f64,
        b: &[f64],
        x: &mut [f64],
        options: &ProjectionOptions,
        stats: &mut ProjectionStats,
    ) -> CgOutcome {
        let LagrangianSystem {
            assembler,
            cholesky,
            ..
        } = self.lagrangian.as_mut().expect("the system was built");
        self.cg_work.resize(layout.free.len(), Vector3::zeros());
        let mut operator = StiffOperator {
            layout,
            jacobian: &self.jacobian,
            pattern: assembler.pattern(),
            factor: cholesky.as_mut().expect("factored in stiff_step"),
            scale: dt2,
            shift: &self.shift,
            work: &mut self.cg_work,
            full: Vec::new(),
            reduced: Vec::new(),
        };
        preconditioned_solve(&mut self.cg, &mut operator, b, x, options, stats)
    }
}
