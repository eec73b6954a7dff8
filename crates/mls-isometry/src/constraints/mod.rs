//! Constraint sets enforced by the projection.
//!
//! Every set is a list of *groups* of `rows()` scalar constraints each, on a
//! few samples (the group's *nodes*): an MLS neighbourhood with its two
//! isometry constraints (thesis eq. 3.2), an edge with one length constraint,
//! a coupling target with three, an obstacle contact with one. The
//! projection only sees this trait, so all kinds are folded into one
//! constraint-space system.
//!
//! **Local layout.** The Jacobian of group `g` is written row-major,
//! `rows() × 3n` for its `n` nodes in the order of [`ConstraintSet::nodes`]:
//! entry `(r, 3a + k)` is `∂g_r / ∂y_{a,k}`. Local Hessians use the same
//! `3n` ordering.

mod contact;
mod coupling;
mod edges;
mod mls;

pub use contact::ContactConstraints;
pub use coupling::CouplingConstraints;
pub use edges::EdgeConstraints;
pub use mls::{DEVIATOR_SMOOTHING, IsometryConstraints, IsometryForm};

use nalgebra::{DMatrixViewMut, SymmetricEigen, Vector3};

/// A set of groups of constraints `g(y) = 0` on sample positions `y`.
pub trait ConstraintSet: Sync {
    /// Number of groups.
    fn num_groups(&self) -> usize;
    /// Scalar constraints per group.
    fn rows(&self) -> usize;
    /// The samples group `g` depends on, in local order.
    fn nodes(&self, g: usize) -> &[usize];
    /// Writes the `rows()` constraint values of group `g` into `values` and
    /// its local Jacobian (row-major, `rows() × 3n`) into `jacobian`.
    fn evaluate(&self, g: usize, y: &[Vector3<f64>], values: &mut [f64], jacobian: &mut [f64]);
    /// Writes `Σ_r λ_r ∇²g_r` of group `g` (local, `3n × 3n`) into `hessian`.
    fn hessian(
        &self,
        g: usize,
        y: &[Vector3<f64>],
        multipliers: &[f64],
        hessian: DMatrixViewMut<'_, f64>,
    );
    /// Writes the geometric stiffness of group `g` under multipliers `λ`
    /// (local, `3n × 3n`, positive semidefinite) into `stiffness`: the part of
    /// `Σ_r λ_r ∇²g_r` the projection keeps (Tournier et al. 2015). By
    /// default it is `Σ_r λ_r ∇²g_r` with its negative eigenvalues dropped.
    fn geometric_stiffness(
        &self,
        g: usize,
        y: &[Vector3<f64>],
        multipliers: &[f64],
        mut stiffness: DMatrixViewMut<'_, f64>,
    ) {
        self.hessian(g, y, multipliers, stiffness.as_view_mut());
        let mut eigen = SymmetricEigen::new(stiffness.clone_owned());
        if eigen.eigenvalues.iter().all(|&l| l >= 0.0) {
            return;
        }
        eigen.eigenvalues.apply(|l| *l = l.max(0.0));
        stiffness.copy_from(&eigen.recompose());
    }
    /// The violation of group `g` as a relative strain (dimensionless, 0 when
    /// the group's constraints hold).
    fn violation(&self, g: usize, y: &[Vector3<f64>]) -> f64;
}

/// Every constraint value of a set, group after group.
pub fn constraint_values<C: ConstraintSet + ?Sized>(set: &C, y: &[Vector3<f64>]) -> Vec<f64> {
    let rows = set.rows();
    let mut values = vec![0.0; rows * set.num_groups()];
    let mut jac = Vec::new();
    for (g, v) in values.chunks_exact_mut(rows).enumerate() {
        jac.resize(rows * 3 * set.nodes(g).len(), 0.0);
        set.evaluate(g, y, v, &mut jac);
    }
    values
}

/// The largest violation over all groups and the group attaining it
/// (`(0.0, 0)` for an empty set).
pub fn max_violation<C: ConstraintSet + ?Sized>(set: &C, y: &[Vector3<f64>]) -> (f64, usize) {
    use rayon::prelude::*;
    (0..set.num_groups())
        .into_par_iter()
        .map(|g| (set.violation(g, y), g))
        .reduce(
            || (0.0, 0),
            |a, b| {
                if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
                    b
                } else {
                    a
                }
            },
        )
}

/// The dense global Jacobian (`rows()·num_groups() × 3N`) of a set, for
/// diagnostics on small problems (rank, null-space dimension).
pub fn dense_jacobian<C: ConstraintSet + ?Sized>(
    set: &C,
    y: &[Vector3<f64>],
) -> nalgebra::DMatrix<f64> {
    let rows = set.rows();
    let mut j = nalgebra::DMatrix::zeros(rows * set.num_groups(), 3 * y.len());
    let mut values = vec![0.0; rows];
    let mut local = Vec::new();
    for g in 0..set.num_groups() {
        let nodes = set.nodes(g);
        local.resize(rows * 3 * nodes.len(), 0.0);
        set.evaluate(g, y, &mut values, &mut local);
        for r in 0..rows {
            for (a, &node) in nodes.iter().enumerate() {
                for k in 0..3 {
                    j[(rows * g + r, 3 * node + k)] += local[r * 3 * nodes.len() + 3 * a + k];
                }
            }
        }
    }
    j
}
