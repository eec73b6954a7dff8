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
//! the group's free samples, assembled by geom-common's [`Assembler`].

use geom_common::assembly::{Assembler, ElementEnergy, HessianPattern, PsdProjection};
use geom_common::newton::{Newton, NewtonOptions, Objective};
use std::cell::RefCell;

use nalgebra::{DMatrixViewMut, Vector3};

use super::Layout;
use crate::constraints::ConstraintSet;
use crate::error::Result;

/// Newton iterations per subproblem: the multiplier update does not need an
/// exact minimiser.
const INNER_ITERATIONS: usize = 8;

/// The constraint part of `Φ`, one element per constraint group. Elements
/// read the positions from `y`, which [`Merit`] sets to the iterate before
/// every assembly (the iterate's gathered local coordinates are the same
/// numbers).
struct GroupPenalty<'a> {
    sets: &'a [&'a dyn ConstraintSet],
    layout: &'a Layout,
    /// Per group, the three DOFs of each node.
    dof_off: &'a [usize],
    dofs: &'a [usize],
    y: Vec<Vector3<f64>>,
    mu: Vec<f64>,
    rho: f64,
}

/// Per-thread workspace of one group: values, local Jacobian, weights.
#[derive(Default)]
struct Local {
    values: Vec<f64>,
    jacobian: Vec<f64>,
    weights: Vec<f64>,
}

thread_local! {
    static LOCAL: RefCell<Local> = RefCell::new(Local::default());
}

impl GroupPenalty<'_> {
    /// Calls `f` with the values `C`, the local Jacobian and the weights
    /// `w = μ + ρC` of group `e` (workspaces reused per thread).
    fn with_local<R>(&self, e: usize, f: impl FnOnce(&[f64], &[f64], &[f64]) -> R) -> R {
        let gr = self.layout.groups[e];
        let rows = self.layout.rows[e];
        let n = self.layout.group_nodes(e).len();
        LOCAL.with_borrow_mut(|local| {
            let Local {
                values,
                jacobian,
                weights,
            } = local;
            values.resize(rows, 0.0);
            jacobian.resize(rows * 3 * n, 0.0);
            self.sets[gr.set].evaluate(gr.group, &self.y, values, jacobian);
            let mu = &self.mu[self.layout.row_base[e]..self.layout.row_base[e + 1]];
            weights.clear();
            weights.extend(values.iter().zip(mu).map(|(c, m)| m + self.rho * c));
            f(values, jacobian, weights)
        })
    }
}

impl ElementEnergy for GroupPenalty<'_> {
    fn num_elements(&self) -> usize {
        self.layout.groups.len()
    }

    fn element_dofs(&self, e: usize) -> &[usize] {
        &self.dofs[self.dof_off[e]..self.dof_off[e + 1]]
    }

    fn element_value(&self, e: usize, _x_e: &[f64]) -> f64 {
        self.with_local(e, |c, _, w| {
            // μ C + (ρ/2) C² = (w − (ρ/2) C) C.
            c.iter()
                .zip(w)
                .map(|(c, w)| (w - 0.5 * self.rho * c) * c)
                .sum()
        })
    }

    fn element_gradient_into(&self, e: usize, _x_e: &[f64], grad: &mut [f64]) {
        self.with_local(e, |_, jac, w| {
            let m = grad.len();
            for (r, wr) in w.iter().enumerate() {
                for (g, j) in grad.iter_mut().zip(&jac[r * m..(r + 1) * m]) {
                    *g += wr * j;
                }
            }
        });
    }

    fn element_hessian_into(&self, e: usize, _x_e: &[f64], mut hess: DMatrixViewMut<'_, f64>) {
        let gr = self.layout.groups[e];
        self.with_local(e, |_, jac, w| {
            self.sets[gr.set].hessian(gr.group, &self.y, w, hess.as_view_mut());
            let m = hess.nrows();
            for r in 0..w.len() {
                let row = &jac[r * m..(r + 1) * m];
                for b in 0..m {
                    for a in 0..m {
                        hess[(a, b)] += self.rho * row[a] * row[b];
                    }
                }
            }
        });
    }
}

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

/// The fallback's assembler on its Hessian pattern (one block per group on
/// its free samples) and Newton's symbolic factorisation, built once per
/// layout.
pub(super) struct FallbackSystem {
    dof_off: Vec<usize>,
    dofs: Vec<usize>,
    assembler: Assembler,
    newton: Newton,
}

impl FallbackSystem {
    pub(super) fn new(layout: &Layout, sets: &[&dyn ConstraintSet]) -> Result<Self> {
        let n = layout.free.len();
        let mut dof_off = vec![0];
        let mut dofs = Vec::new();
        for g in 0..layout.groups.len() {
            let nodes = layout.group_nodes(g);
            dofs.extend(nodes.iter().flat_map(|&a| [3 * a, 3 * a + 1, 3 * a + 2]));
            dof_off.push(dofs.len());
        }
        let removed: Vec<usize> = (0..n)
            .filter(|&a| !layout.free[a])
            .flat_map(|a| [3 * a, 3 * a + 1, 3 * a + 2])
            .collect();
        let shape = GroupPenalty {
            sets,
            layout,
            dof_off: &dof_off,
            dofs: &dofs,
            y: Vec::new(),
            mu: Vec::new(),
            rho: 0.0,
        };
        let pattern = HessianPattern::with_removed_dofs(&shape, 3 * n, &removed);
        let newton = Newton::new(&pattern)?;
        Ok(Self {
            dof_off,
            dofs,
            assembler: Assembler::new(pattern),
            newton,
        })
    }
}

/// Runs the fallback on `x` (the Fast Projections iterate on entry) towards
/// the projection of `x0`, from penalty `rho`, for at most `max_outer`
/// multiplier updates, with `system` built for `layout`. Returns the final
/// violation, the worst group and the Newton iterations done.
#[allow(clippy::too_many_arguments)]
pub(super) fn project(
    system: &mut FallbackSystem,
    layout: &Layout,
    sets: &[&dyn ConstraintSet],
    x: &mut [Vector3<f64>],
    x0: &[Vector3<f64>],
    masses: &[f64],
    tolerance: f64,
    max_outer: usize,
    rho: f64,
) -> Result<(f64, usize, usize)> {
    let FallbackSystem {
        dof_off,
        dofs,
        assembler,
        newton,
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
