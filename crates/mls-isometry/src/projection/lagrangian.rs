//! The Hessian of the projection's Lagrangian, shared by the
//! augmented-Lagrangian fallback and the geometric stiffness: the function
//! `Σ_r w_r C_r(x) + (ρ/2) Σ_r C_r(x)²` as one element per constraint group,
//! with weights `w`, and its Hessian `Σ_r w_r ∇²C_r + ρ JᵀJ` on a pattern
//! with one block per group on the group's free samples (thesis §3.4,
//! Tournier et al. 2015).

use geom_common::assembly::{Assembler, ElementEnergy, HessianPattern};
use geom_common::linear_solver::SparseCholesky;
use geom_common::newton::Newton;
use std::cell::RefCell;

use nalgebra::{DMatrixViewMut, Vector3};

use super::Layout;
use crate::constraints::ConstraintSet;
use crate::error::Result;

/// `Σ_r (μ_r C_r + (ρ/2) C_r²)`, one element per constraint group, with
/// weights `w = μ + ρC` in its gradient `Jᵀw` and Hessian
/// `Σ_r w_r ∇²C_r + ρJᵀJ`. Elements read the positions from `y`, which the
/// caller sets to the iterate before every assembly (the iterate's gathered
/// local coordinates are the same numbers).
pub(super) struct GroupPenalty<'a> {
    pub(super) sets: &'a [&'a dyn ConstraintSet],
    pub(super) layout: &'a Layout,
    /// Per group, the three DOFs of each node.
    pub(super) dof_off: &'a [usize],
    pub(super) dofs: &'a [usize],
    pub(super) y: Vec<Vector3<f64>>,
    pub(super) mu: Vec<f64>,
    pub(super) rho: f64,
    /// Element Hessians are the groups' geometric stiffness
    /// ([`ConstraintSet::geometric_stiffness`] with weights `μ`, `ρ` unused)
    /// instead of the exact `Σ w ∇²C + ρJᵀJ`.
    pub(super) geometric: bool,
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
        if self.geometric {
            let mu = &self.mu[self.layout.row_base[e]..self.layout.row_base[e + 1]];
            self.sets[gr.set].geometric_stiffness(gr.group, &self.y, mu, hess);
            return;
        }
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

/// The Lagrangian's assembler on its pattern (one block per group on its free
/// samples), with the fallback's Newton solver and the geometric stiffness's
/// Cholesky factorisation on that pattern, built once per layout.
pub(super) struct LagrangianSystem {
    pub(super) dof_off: Vec<usize>,
    pub(super) dofs: Vec<usize>,
    pub(super) assembler: Assembler,
    pub(super) newton: Newton,
    /// Factor of `M + Δt² K̃`, analysed at the geometric stiffness's first
    /// use (the fallback does not need it).
    pub(super) cholesky: Option<SparseCholesky>,
    /// Values of the last assembled Hessian.
    pub(super) values: Vec<f64>,
}

impl LagrangianSystem {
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
            geometric: false,
        };
        let pattern = HessianPattern::with_removed_dofs(&shape, 3 * n, &removed);
        let newton = Newton::new(&pattern)?;
        let values = pattern.new_values();
        Ok(Self {
            dof_off,
            dofs,
            assembler: Assembler::new(pattern),
            newton,
            cholesky: None,
            values,
        })
    }
}
