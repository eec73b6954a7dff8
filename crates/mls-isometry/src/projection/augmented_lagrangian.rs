//! The fallback of the projection: the true projection
//! `min ½‖x − x₀‖²_M s.t. C(x) = 0` (thesis §3.4) by the augmented
//! Lagrangian method, each subproblem minimised by Newton's method with the
//! exact Hessian.
//!
//! The subproblem for multipliers `μ` and penalty `ρ` is
//!
//! `Φ(x) = ½‖x − x₀‖²_M + Σ_r (μ_r C_r(x) + (ρ/2) C_r(x)²)`,
//!
//! with gradient `M(x − x₀) + Jᵀw`, `w = μ + ρC`, and Hessian
//! `M + ρJᵀJ + Σ_r w_r ∇²C_r`. The last term matters: when the projection
//! must buckle the sheet (a compressed tube), the unbuckled state is a saddle
//! of `‖C‖²` whose escape direction only that term sees, and a Gauss–Newton
//! step (`M + ρJᵀJ`) stays on the saddle. Where the Hessian is indefinite,
//! geom-common's Newton shifts it until it factors and the line search on `Φ`
//! follows the descent. The Hessian has one block per constraint group, on
//! the group's free samples, assembled by geom-common's `Assembler`
//! ([`super::lagrangian`]).

use geom_common::assembly::{Assembler, HessianPattern, PsdProjection};
use geom_common::newton::{NewtonOptions, Objective};

use nalgebra::Vector3;

use super::Layout;
use super::lagrangian::{GroupPenalty, LagrangianSystem};
use crate::constraints::ConstraintSet;
use crate::error::Result;

/// Newton iterations per subproblem: the multiplier update does not need an
/// exact minimiser.
const INNER_ITERATIONS: usize = 8;

/// `Φ` as a Newton objective over the flattened positions.
struct Merit<'a> {
    penalty: GroupPenalty<'a>,
    assembler: &'a mut Assembler,
    x0: &'a [Vector3<f64>],
    masses: &'a [f64],
}

impl Merit<'_> {
    fn set_positions(&mut self, x: &[f64]) {
        for (p, c) in self.penalty.y.iter_mut().zip(x.chunks_exact(3)) {
            *p = Vector3::new(c[0], c[1], c[2]);
        }
    }
}

impl Objective for Merit<'_> {
    fn pattern(&self) -> &HessianPattern {
        self.assembler.pattern()
    }

    fn value(&mut self, x: &[f64]) -> f64 {
        self.set_positions(x);
        let kinetic: f64 = (0..self.masses.len())
            .filter(|&a| self.penalty.layout.free[a])
            .map(|a| 0.5 * self.masses[a] * (self.penalty.y[a] - self.x0[a]).norm_squared())
            .sum();
        let value = kinetic + self.assembler.value(&self.penalty, x);
        if value.is_nan() { f64::INFINITY } else { value }
    }

    fn gradient_into(&mut self, x: &[f64], grad: &mut [f64]) {
        self.set_positions(x);
        self.assembler.gradient_into(&self.penalty, x, grad);
        for a in 0..self.masses.len() {
            let d = (self.penalty.y[a] - self.x0[a]) * self.masses[a];
            for k in 0..3 {
                grad[3 * a + k] += d[k];
            }
        }
    }

    fn hessian_into(&mut self, x: &[f64], values: &mut [f64]) {
        self.set_positions(x);
        self.assembler
            .hessian_into(&self.penalty, x, PsdProjection::None, values);
        let pattern = self.assembler.pattern();
        for (r, &d) in pattern.free_dofs().iter().enumerate() {
            values[pattern.diagonal_slots()[r]] += self.masses[d / 3];
        }
    }
}

/// Runs the fallback on `x` (the Fast Projections iterate on entry) towards
/// the projection of `x0`, from penalty `rho`, for at most `max_outer`
/// multiplier updates, with `system` built for `layout`. Returns the final
/// violation, the worst group and the Newton iterations done.
#[allow(clippy::too_many_arguments)]
pub(super) fn project(
    system: &mut LagrangianSystem,
    layout: &Layout,
    sets: &[&dyn ConstraintSet],
    x: &mut [Vector3<f64>],
    x0: &[Vector3<f64>],
    masses: &[f64],
    tolerance: f64,
    max_outer: usize,
    rho: f64,
) -> Result<(f64, usize, usize)> {
    let LagrangianSystem {
        dof_off,
        dofs,
        assembler,
        newton,
        ..
    } = system;
    let mut merit = Merit {
        penalty: GroupPenalty {
            sets,
            layout,
            dof_off,
            dofs,
            y: x.to_vec(),
            mu: vec![0.0; layout.num_rows()],
            rho,
            geometric: false,
        },
        assembler,
        x0,
        masses,
    };
    let mut flat: Vec<f64> = x.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    let (mut violation, mut worst) = layout.violation(sets, x);
    let options = NewtonOptions {
        max_iterations: INNER_ITERATIONS,
        gradient_tolerance: 0.0,
        ..NewtonOptions::default()
    };
    let mut iterations = 0;
    let mut values = vec![0.0; layout.num_rows()];
    let mut jacobian = Vec::new();
    let mut previous = f64::INFINITY;
    for _ in 0..max_outer {
        match newton.minimize(&mut merit, &mut flat, &options) {
            Ok(report) => iterations += report.iterations,
            // An inexact subproblem solve is enough for the multiplier
            // update; the last accepted iterate is in `flat`.
            Err(geom_common::Error::NotConverged { .. }) => iterations += INNER_ITERATIONS,
            Err(geom_common::Error::LineSearchFailed { .. }) => iterations += 1,
            Err(e) => return Err(e.into()),
        }
        for (p, c) in x.iter_mut().zip(flat.chunks_exact(3)) {
            *p = Vector3::new(c[0], c[1], c[2]);
        }
        (violation, worst) = layout.violation(sets, x);
        if !violation.is_finite() || violation <= tolerance {
            break;
        }
        layout.evaluate(sets, x, &mut values, &mut jacobian);
        // The penalty grows when the constraint values (not the strain, which
        // is their square root at a double root of eq. 3.2) fall too slowly.
        let largest = values.iter().fold(0.0, |m: f64, c| m.max(c.abs()));
        let penalty = &mut merit.penalty;
        let rho = penalty.rho;
        penalty
            .mu
            .iter_mut()
            .zip(&values)
            .for_each(|(m, c)| *m += rho * c);
        if largest > 0.25 * previous {
            penalty.rho *= 10.0;
        }
        previous = largest;
    }
    Ok((violation, worst, iterations))
}
