//! Fast Projections onto the constraints (Goldenthal et al. 2007, thesis
//! §3.4), with geometric-stiffness regularisation and an
//! augmented-Lagrangian fallback.
//!
//! From the unconstrained step `x₀`, Fast Projections iterates
//!
//! `(Δt² J M⁻¹ Jᵀ) δλ = C(x_j)`, `x_{j+1} = x_j − Δt² M⁻¹ Jᵀ δλ`,
//!
//! until the largest violation (a relative strain) is below the tolerance.
//! With [`ProjectionOptions::geometric_stiffness`] every iteration after the
//! first also keeps the constraints' geometric stiffness (Tournier et al.
//! 2015) and the stationarity residual of the true projection: it is a
//! Newton-type step towards the M-projection of `x₀` ([`geometric_stiffness`]).
//! It is off by default: in the measured scenes it moved the sheet as Fast
//! Projections does but cost more per step and, at larger time steps, more
//! iterations (docs/isometry.md). Pinned samples do not move.
//!
//! When the violation stops decreasing, or after `max_iterations`, the
//! projection switches to a true projection `min ½‖x − x₀‖²_M s.t. C(x) = 0`
//! by the augmented Lagrangian method with exact-Hessian Newton subproblems
//! ([`augmented_lagrangian`]).
//!
//! The matrix's sparsity pattern (constraints sharing a free sample) and
//! its symbolic Cholesky analysis are computed once and reused as long as
//! the groups and pins do not change. Its numeric factor is reused too, over
//! iterations and time steps ([`ProjectionOptions::reuse_factor`]): each
//! system `A δλ = C` with the current `A` is solved by conjugate gradients
//! preconditioned with the last factor, and `A` is refactored only when that
//! does not converge within [`ProjectionOptions::max_solver_iterations`]
//! (or took more than half of them the previous time). The iterates are
//! those of Fast Projections with inexact solves (relative residual
//! [`ProjectionOptions::solver_tolerance`]). Reductions are summed in fixed
//! chunks, so the result does not depend on the number of threads.

mod augmented_lagrangian;
mod geometric_stiffness;
mod lagrangian;

use geom_common::conjugate_gradient::{
    CgOutcome, CgStart, ConjugateGradient, PreconditionedOperator,
};
use geom_common::linear_solver::{ShiftOptions, ShiftWeights, SparseCholesky};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use crate::constraints::ConstraintSet;
use crate::error::{IsometryError, Result};
use geometric_stiffness::StiffnessPoint;

/// Consecutive Fast Projections iterations that do not decrease the
/// violation after which it counts as stalled. (The first iteration may
/// increase it: near a flat state the constraints are quadratic in the normal
/// displacement, and Newton-type steps then converge linearly with rate ½.)
const STALL_ITERATIONS: usize = 2;

/// Halvings of a Fast Projections step that increases the violation.
const BACKTRACKS: usize = 3;

/// Options of [`Projector::project`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectionOptions {
    /// Largest accepted violation, as a relative strain (thesis: 0.1 to
    /// 0.001).
    pub tolerance: f64,
    /// Fast Projections iterations before the fallback.
    pub max_iterations: usize,
    /// Keep the geometric stiffness and the stationarity residual of the
    /// projection in the iterations after the first (Tournier et al. 2015):
    /// Newton-type steps towards the M-projection of `x₀`
    /// ([`geometric_stiffness`]). Default off (Fast Projections as in the
    /// thesis): in the locking square it gave the same motion at 1.3–2.5×
    /// the cost per step (docs/isometry.md).
    pub geometric_stiffness: bool,
    /// Fall back to the augmented Lagrangian when Fast Projections stalls
    /// (default on). Without it a stalled projection is returned as is,
    /// with [`ProjectionStats::converged`] false.
    pub fallback: bool,
    /// Outer (multiplier) iterations of the fallback.
    pub max_fallback_iterations: usize,
    /// Relative compliance ε: the constraint-space matrix is
    /// `A + ε diag(A)`, `A = Δt² J M̃⁻¹ Jᵀ` (default 0). At the isometric
    /// state the two gradients of eq. 3.2 coincide (`adj(C) = I` at
    /// `C = I`), so `A` has eigenvalues of the order of the squared
    /// deviatoric strain; any fixed ε suppresses those corrections (ε = 10⁻⁶
    /// changed the 0.2 s drop of the small locking square from 0.267 m to
    /// 0.206 m), so it is off unless asked for.
    pub regularisation: f64,
    /// Reuse the Cholesky factor of `A` over iterations and time steps
    /// (default on): each system is solved by conjugate gradients on the
    /// current `A`, preconditioned by the last factor, and refactored only
    /// when that does not converge within `max_solver_iterations`.
    pub reuse_factor: bool,
    /// Preconditioned conjugate-gradient iterations before refactoring.
    pub max_solver_iterations: usize,
    /// Relative residual `‖A δλ − C‖ / ‖C‖` of the iterative solves.
    pub solver_tolerance: f64,
    /// After each step, project the velocity onto the isometry constraints'
    /// tangent space at the new positions ([`Projector::project_velocity`];
    /// default off, as in the thesis). Use it with
    /// [`crate::IsometryForm::TraceDeviator`]: at the isometric state the two
    /// gradients of eq. 3.2 coincide, and in the tolerance band their
    /// difference points in a direction set by where in the band the state
    /// is, so the projection removes velocities that depend on the sampling
    /// (docs/isometry.md, "Velocity projection").
    pub velocity_projection: bool,
    /// Post-stabilisation (Cline and Pai 2003): the velocity that is
    /// projected is the unconstrained step's, `(x₀ − xₙ)/Δt`, instead of
    /// `(x − xₙ)/Δt`, so that the position corrections of the projection
    /// move the samples without entering their velocity. Implies
    /// [`Self::velocity_projection`] (default off). A correction of a
    /// residual left in the tolerance band then adds no kinetic energy;
    /// the price is that the constraint forces of the step act on the
    /// velocity only through the projection.
    pub post_stabilisation: bool,
    /// A projection that stops above the tolerance, after Fast Projections
    /// and (when on) the fallback, is accepted as not converged
    /// ([`ProjectionStats::converged`] false) when its violation is at most
    /// this multiple (≥ 1) of the tolerance, and is an error beyond it
    /// (default 1.5). The next step starts from the accepted state and
    /// corrects its residual; runs report how many steps ended above the
    /// tolerance and the largest violation. Without the band a run ends
    /// when the fallback stops at, say, 1.0002 × the tolerance, which is
    /// a stall, not a divergence.
    pub accept_stalled: f64,
}

impl Default for ProjectionOptions {
    fn default() -> Self {
        Self {
            tolerance: 1e-2,
            max_iterations: 10,
            geometric_stiffness: false,
            fallback: true,
            max_fallback_iterations: 30,
            regularisation: 0.0,
            reuse_factor: true,
            max_solver_iterations: 20,
            solver_tolerance: 1e-3,
            velocity_projection: false,
            post_stabilisation: false,
            accept_stalled: 1.5,
        }
    }
}

/// What one projection did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ProjectionStats {
    /// Fast Projections iterations (linear solves).
    pub iterations: usize,
    /// Largest violation before projecting.
    pub initial_violation: f64,
    /// Largest violation after projecting.
    pub violation: f64,
    /// The group with the largest final violation.
    pub worst_group: usize,
    /// Whether the augmented-Lagrangian fallback ran.
    pub fallback: bool,
    /// Gauss–Newton iterations of the fallback.
    pub fallback_iterations: usize,
    /// Whether the final violation is within the tolerance.
    pub converged: bool,
    /// Active obstacle contacts (filled by [`crate::Simulation::project`]).
    pub contacts: usize,
    /// Numeric factorisations of the constraint-space matrix in Fast
    /// Projections (with the geometric stiffness, also those of its
    /// multiplier estimate).
    pub factorisations: usize,
    /// Numeric factorisations of `M + Δt² K̃` (geometric stiffness).
    pub stiffness_factorisations: usize,
    /// Preconditioned conjugate-gradient iterations in Fast Projections,
    /// including those of attempts that failed and were followed by a
    /// factorisation.
    pub solver_iterations: usize,
}

/// One group of the combined system: set, group in the set, and whether it
/// has a free node (groups on pinned samples only are left out).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct GroupRef {
    set: usize,
    group: usize,
}

/// A pair of groups `g ≤ h` sharing free samples.
#[derive(Debug, Clone, Copy)]
struct Pair {
    h: usize,
    shared: (usize, usize),
    slots: usize,
}

/// The sparsity pattern of `J M̃⁻¹ Jᵀ` and its symbolic factorisation.
struct Layout {
    groups: Vec<GroupRef>,
    rows: Vec<usize>,
    row_base: Vec<usize>,
    node_off: Vec<usize>,
    nodes: Vec<usize>,
    jac_off: Vec<usize>,
    /// Per sample, `(group, local index)` of every group using it.
    node_group_off: Vec<usize>,
    node_groups: Vec<(usize, usize)>,
    pair_off: Vec<usize>,
    pairs: Vec<Pair>,
    /// `(local in g, local in h, sample)`.
    shared: Vec<(usize, usize, usize)>,
    /// Relative to the value chunk of g; `usize::MAX` above the diagonal.
    slots: Vec<usize>,
    col_ptr: Vec<usize>,
    diagonal: Vec<usize>,
    cholesky: SparseCholesky,
    /// The structure, for [`Layout::estimate`].
    structure: faer::sparse::SymbolicSparseColMat<usize>,
    /// Factor of the multiplier estimate's matrix (geometric stiffness),
    /// analysed at its first use.
    estimate: Option<SparseCholesky>,
    free: Vec<bool>,
}

/// Reusable state of the projection: the cached pattern, buffers, and the
/// multipliers of the last projection.
#[derive(Default)]
pub struct Projector {
    layout: Option<Layout>,
    lambda: Vec<f64>,
    values: Vec<f64>,
    jacobian: Vec<f64>,
    matrix: Vec<f64>,
    inverse_mass: Vec<Matrix3<f64>>,
    shift: Vec<f64>,
    cg: ConjugateGradient,
    /// Per-sample work vector of [`ProjectionOperator`].
    cg_work: Vec<Vector3<f64>>,
    /// The factor is of a matrix too far from the current one (or of the
    /// fallback's): refactor at the next solve.
    stale: bool,
    /// The Lagrangian's Hessian system for the current layout (fallback and
    /// geometric stiffness), built at its first use.
    lagrangian: Option<lagrangian::LagrangianSystem>,
}

impl std::fmt::Debug for Projector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Projector")
            .field("constraints", &self.values.len())
            .finish_non_exhaustive()
    }
}

/// Splits `buf` into consecutive chunks at `offsets` (`offsets[0] = 0`,
/// last = `buf.len()`).
fn split_at_offsets<'a>(mut buf: &'a mut [f64], offsets: &[usize]) -> Vec<&'a mut [f64]> {
    let mut chunks = Vec::with_capacity(offsets.len().saturating_sub(1));
    for w in offsets.windows(2) {
        let (head, tail) = std::mem::take(&mut buf).split_at_mut(w[1] - w[0]);
        chunks.push(head);
        buf = tail;
    }
    chunks
}

impl Layout {
    fn new(sets: &[&dyn ConstraintSet], free: &[bool]) -> Result<Self> {
        let n = free.len();
        let mut groups = Vec::new();
        let mut rows = Vec::new();
        let mut row_base = vec![0];
        let mut node_off = vec![0];
        let mut nodes = Vec::new();
        let mut jac_off = vec![0];
        for (s, set) in sets.iter().enumerate() {
            for g in 0..set.num_groups() {
                let gn = set.nodes(g);
                if let Some(&index) = gn.iter().find(|&&a| a >= n) {
                    return Err(IsometryError::SampleOutOfRange {
                        what: "constraint",
                        index,
                        num_samples: n,
                    });
                }
                if !gn.iter().any(|&a| free[a]) {
                    continue;
                }
                groups.push(GroupRef { set: s, group: g });
                rows.push(set.rows());
                row_base.push(row_base.last().copied().unwrap_or(0) + set.rows());
                nodes.extend_from_slice(gn);
                node_off.push(nodes.len());
                jac_off.push(jac_off.last().copied().unwrap_or(0) + set.rows() * 3 * gn.len());
            }
        }
        let num_groups = groups.len();
        // Sample → groups incidence (free samples only).
        let mut counts = vec![0usize; n + 1];
        for g in 0..num_groups {
            for &a in &nodes[node_off[g]..node_off[g + 1]] {
                if free[a] {
                    counts[a + 1] += 1;
                }
            }
        }
        for a in 0..n {
            counts[a + 1] += counts[a];
        }
        let node_group_off = counts.clone();
        let mut node_groups = vec![(0, 0); node_group_off[n]];
        let mut fill = counts;
        for g in 0..num_groups {
            for (l, &a) in nodes[node_off[g]..node_off[g + 1]].iter().enumerate() {
                if free[a] {
                    node_groups[fill[a]] = (g, l);
                    fill[a] += 1;
                }
            }
        }
        // Pairs g ≤ h sharing free samples, and the CSC structure.
        let mut pair_off = vec![0];
        let mut pairs = Vec::new();
        let mut shared = Vec::new();
        let mut slots = Vec::new();
        let num_rows = *row_base.last().unwrap_or(&0);
        let mut col_ptr = vec![0usize; num_rows + 1];
        let mut row_idx = Vec::new();
        let mut diagonal = vec![0; num_rows];
        let mut touching: Vec<(usize, usize, usize, usize)> = Vec::new();
        for g in 0..num_groups {
            touching.clear();
            for (lg, &a) in nodes[node_off[g]..node_off[g + 1]].iter().enumerate() {
                if !free[a] {
                    continue;
                }
                for &(h, lh) in &node_groups[node_group_off[a]..node_group_off[a + 1]] {
                    if h >= g {
                        touching.push((h, lg, lh, a));
                    }
                }
            }
            touching.sort_unstable();
            let chunk_start = row_idx.len();
            let first_pair = pairs.len();
            let mut k = 0;
            while k < touching.len() {
                let h = touching[k].0;
                let start = shared.len();
                while k < touching.len() && touching[k].0 == h {
                    let (_, lg, lh, a) = touching[k];
                    shared.push((lg, lh, a));
                    k += 1;
                }
                pairs.push(Pair {
                    h,
                    shared: (start, shared.len()),
                    slots: 0,
                });
            }
            // Column r of g holds, for each pair in order of h, rows
            // row_base[h] + s (s ≥ r when h = g): ascending.
            let mut pair_slots: Vec<Vec<usize>> = pairs[first_pair..]
                .iter()
                .map(|p| vec![usize::MAX; rows[g] * rows[p.h]])
                .collect();
            for r in 0..rows[g] {
                let c = row_base[g] + r;
                for (p, ps) in pairs[first_pair..].iter().zip(&mut pair_slots) {
                    let s0 = if p.h == g { r } else { 0 };
                    for s in s0..rows[p.h] {
                        let row = row_base[p.h] + s;
                        if row == c {
                            diagonal[c] = row_idx.len();
                        }
                        ps[r * rows[p.h] + s] = row_idx.len() - chunk_start;
                        row_idx.push(row);
                    }
                }
                col_ptr[c + 1] = row_idx.len();
            }
            for (p, ps) in pairs[first_pair..].iter_mut().zip(pair_slots) {
                p.slots = slots.len();
                slots.extend(ps);
            }
            pair_off.push(pairs.len());
        }
        let structure = faer::sparse::SymbolicSparseColMat::new_checked(
            num_rows,
            num_rows,
            col_ptr.clone(),
            None,
            row_idx,
        );
        let cholesky = SparseCholesky::new(structure.as_ref())?;
        Ok(Self {
            groups,
            rows,
            row_base,
            node_off,
            nodes,
            jac_off,
            node_group_off,
            node_groups,
            pair_off,
            pairs,
            shared,
            slots,
            col_ptr,
            diagonal,
            cholesky,
            structure,
            estimate: None,
            free: free.to_vec(),
        })
    }

    /// Whether this layout still describes `sets` with pins `free`.
    fn matches(&self, sets: &[&dyn ConstraintSet], free: &[bool]) -> bool {
        if self.free != free {
            return false;
        }
        let mut k = 0;
        for (s, set) in sets.iter().enumerate() {
            for g in 0..set.num_groups() {
                let gn = set.nodes(g);
                if !gn.iter().any(|&a| a < free.len() && free[a]) {
                    continue;
                }
                if k >= self.groups.len()
                    || self.groups[k] != (GroupRef { set: s, group: g })
                    || &self.nodes[self.node_off[k]..self.node_off[k + 1]] != gn
                {
                    return false;
                }
                k += 1;
            }
        }
        k == self.groups.len()
    }

    fn num_rows(&self) -> usize {
        *self.row_base.last().unwrap_or(&0)
    }

    fn group_nodes(&self, g: usize) -> &[usize] {
        &self.nodes[self.node_off[g]..self.node_off[g + 1]]
    }

    /// Constraint values and local Jacobians of every group, in parallel.
    fn evaluate(
        &self,
        sets: &[&dyn ConstraintSet],
        y: &[Vector3<f64>],
        values: &mut Vec<f64>,
        jacobian: &mut Vec<f64>,
    ) {
        values.resize(self.num_rows(), 0.0);
        jacobian.resize(*self.jac_off.last().unwrap_or(&0), 0.0);
        let vs = split_at_offsets(values, &self.row_base);
        let js = split_at_offsets(jacobian, &self.jac_off);
        vs.into_par_iter()
            .zip(js)
            .zip(&self.groups)
            .for_each(|((v, j), gr)| sets[gr.set].evaluate(gr.group, y, v, j));
    }

    /// The largest violation over the groups, and the group.
    fn violation(&self, sets: &[&dyn ConstraintSet], y: &[Vector3<f64>]) -> (f64, usize) {
        self.groups
            .par_iter()
            .enumerate()
            .map(|(g, gr)| {
                let v = sets[gr.set].violation(gr.group, y);
                (if v.is_nan() { f64::INFINITY } else { v }, g)
            })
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

    /// `scale · J Minv Jᵀ + shift · I` into `matrix`.
    fn assemble(
        &self,
        jacobian: &[f64],
        inverse_mass: &[Matrix3<f64>],
        scale: f64,
        shift: f64,
        matrix: &mut Vec<f64>,
    ) {
        matrix.resize(*self.col_ptr.last().unwrap_or(&0), 0.0);
        let chunk_off: Vec<usize> = self.row_base.iter().map(|&r| self.col_ptr[r]).collect();
        let chunks = split_at_offsets(matrix, &chunk_off);
        chunks.into_par_iter().enumerate().for_each(|(g, chunk)| {
            chunk.fill(0.0);
            let (rg, ng) = (self.rows[g], self.group_nodes(g).len());
            let jg = &jacobian[self.jac_off[g]..self.jac_off[g + 1]];
            for p in &self.pairs[self.pair_off[g]..self.pair_off[g + 1]] {
                let (rh, nh) = (self.rows[p.h], self.group_nodes(p.h).len());
                let jh = &jacobian[self.jac_off[p.h]..self.jac_off[p.h + 1]];
                for &(lg, lh, a) in &self.shared[p.shared.0..p.shared.1] {
                    let minv = &inverse_mass[a];
                    for r in 0..rg {
                        let o = r * 3 * ng + 3 * lg;
                        let u = minv * Vector3::new(jg[o], jg[o + 1], jg[o + 2]);
                        for s in 0..rh {
                            let slot = self.slots[p.slots + r * rh + s];
                            if slot == usize::MAX {
                                continue;
                            }
                            let o = s * 3 * nh + 3 * lh;
                            chunk[slot] +=
                                scale * (u.x * jh[o] + u.y * jh[o + 1] + u.z * jh[o + 2]);
                        }
                    }
                }
            }
            if shift != 0.0 {
                for r in 0..rg {
                    chunk[self.diagonal[self.row_base[g] + r] - self.col_ptr[self.row_base[g]]] +=
                        shift;
                }
            }
        });
    }

    /// `Jᵀ μ` per sample (zero at pinned samples).
    fn transpose_mul(&self, jacobian: &[f64], mu: &[f64], n: usize) -> Vec<Vector3<f64>> {
        let mut out = vec![Vector3::zeros(); n];
        self.transpose_mul_into(jacobian, mu, &mut out);
        out
    }

    /// `Jᵀ μ` per sample into `out` (zero at pinned samples).
    fn transpose_mul_into(&self, jacobian: &[f64], mu: &[f64], out: &mut [Vector3<f64>]) {
        out.par_iter_mut().enumerate().for_each(|(a, u)| {
            *u = Vector3::zeros();
            for &(g, l) in &self.node_groups[self.node_group_off[a]..self.node_group_off[a + 1]] {
                let ng = self.group_nodes(g).len();
                let jg = &jacobian[self.jac_off[g]..];
                for r in 0..self.rows[g] {
                    let o = r * 3 * ng + 3 * l;
                    *u += Vector3::new(jg[o], jg[o + 1], jg[o + 2]) * mu[self.row_base[g] + r];
                }
            }
        });
    }

    /// `J v` per constraint row.
    fn mul(&self, jacobian: &[f64], v: &[Vector3<f64>], out: &mut [f64]) {
        let outs = split_at_offsets(out, &self.row_base);
        outs.into_par_iter().enumerate().for_each(|(g, o)| {
            let gn = self.group_nodes(g);
            let jg = &jacobian[self.jac_off[g]..self.jac_off[g + 1]];
            for (r, value) in o.iter_mut().enumerate() {
                *value = gn
                    .iter()
                    .enumerate()
                    .map(|(l, &a)| {
                        let k = r * 3 * gn.len() + 3 * l;
                        jg[k] * v[a].x + jg[k + 1] * v[a].y + jg[k + 2] * v[a].z
                    })
                    .sum();
            }
        });
    }

    /// The diagonal of `scale · J Minv Jᵀ`, per constraint row.
    fn row_diagonal(
        &self,
        jacobian: &[f64],
        inverse_mass: &[Matrix3<f64>],
        scale: f64,
        out: &mut [f64],
    ) {
        let outs = split_at_offsets(out, &self.row_base);
        outs.into_par_iter().enumerate().for_each(|(g, o)| {
            let gn = self.group_nodes(g);
            let jg = &jacobian[self.jac_off[g]..self.jac_off[g + 1]];
            for (r, value) in o.iter_mut().enumerate() {
                *value = scale
                    * gn.iter()
                        .enumerate()
                        .map(|(l, &a)| {
                            let k = r * 3 * gn.len() + 3 * l;
                            let j = Vector3::new(jg[k], jg[k + 1], jg[k + 2]);
                            j.dot(&(inverse_mass[a] * j))
                        })
                        .sum::<f64>();
            }
        });
    }

    /// `out = scale · J Minv Jᵀ v + shift ∘ v`, matrix-free (`u` is a
    /// per-sample workspace).
    #[allow(clippy::too_many_arguments)]
    fn apply(
        &self,
        jacobian: &[f64],
        inverse_mass: &[Matrix3<f64>],
        scale: f64,
        shift: &[f64],
        v: &[f64],
        u: &mut [Vector3<f64>],
        out: &mut [f64],
    ) {
        self.transpose_mul_into(jacobian, v, u);
        u.par_iter_mut()
            .zip(inverse_mass)
            .for_each(|(x, minv)| *x = minv * *x);
        self.mul(jacobian, u, out);
        out.par_iter_mut()
            .zip(v)
            .zip(shift)
            .for_each(|((o, v), d)| *o = scale * *o + d * v);
    }

    fn factor(&mut self, matrix: &[f64]) -> Result<()> {
        factor_constraint_matrix(&mut self.cholesky, matrix)
    }
}

/// `scale · J M̃⁻¹ Jᵀ + diag(shift)` at the current Jacobian, preconditioned
/// by the layout's last factor (of the same operator at an earlier
/// iterate).
struct ProjectionOperator<'a> {
    layout: &'a mut Layout,
    jacobian: &'a [f64],
    inverse_mass: &'a [Matrix3<f64>],
    scale: f64,
    shift: &'a [f64],
    work: &'a mut [Vector3<f64>],
}

impl PreconditionedOperator for ProjectionOperator<'_> {
    fn apply(&mut self, x: &[f64], y: &mut [f64]) {
        self.layout.apply(
            self.jacobian,
            self.inverse_mass,
            self.scale,
            self.shift,
            x,
            self.work,
            y,
        );
    }

    fn precondition(&mut self, r: &mut [f64]) {
        self.layout.cholesky.solve_in_place(r);
    }
}

/// Conjugate gradients on `operator` from its preconditioned start, to the
/// options' tolerance and iteration cap, counted in `stats`.
fn preconditioned_solve(
    cg: &mut ConjugateGradient,
    operator: &mut impl PreconditionedOperator,
    b: &[f64],
    x: &mut [f64],
    options: &ProjectionOptions,
    stats: &mut ProjectionStats,
) -> CgOutcome {
    let outcome = cg.solve(
        operator,
        b,
        x,
        CgStart::Preconditioned,
        options.solver_tolerance,
        options.max_solver_iterations,
    );
    stats.solver_iterations += outcome.iterations;
    outcome
}

/// Factors a constraint-space matrix `J M⁻¹ Jᵀ` (+ diagonal), shifting it by
/// a tiny multiple of its diagonal where it is singular (redundant
/// constraints).
fn factor_constraint_matrix(factor: &mut SparseCholesky, matrix: &[f64]) -> Result<()> {
    factor.factor_with_shift(
        matrix,
        ShiftWeights::AbsDiagonal,
        &ShiftOptions {
            initial: 1e-12,
            growth: 100.0,
            max_attempts: 8,
        },
    )?;
    Ok(())
}

fn plain_inverse_mass(masses: &[f64], free: &[bool], out: &mut [Matrix3<f64>]) {
    for ((minv, &m), &f) in out.iter_mut().zip(masses).zip(free) {
        *minv = if f {
            Matrix3::identity() / m
        } else {
            Matrix3::zeros()
        };
    }
}

impl Projector {
    /// A projector with nothing cached.
    pub fn new() -> Self {
        Self::default()
    }

    /// The accumulated Fast Projections multipliers `λ = Σ δλ` of the last
    /// projection, one per constraint row of the groups with a free sample
    /// (empty before the first projection).
    pub fn multipliers(&self) -> &[f64] {
        &self.lambda
    }

    /// Forgets the multipliers of the last projection (after the
    /// constraints changed).
    pub fn reset_multipliers(&mut self) {
        self.lambda.clear();
    }

    /// Projects `x` (the unconstrained step `x₀` on entry) onto `sets` with
    /// time step `dt`. Samples with `free[a] = false` do not move.
    ///
    /// # Errors
    /// [`IsometryError::ProjectionDiverged`] when the iterates become
    /// non-finite, or the fallback is on and ends above
    /// [`ProjectionOptions::accept_stalled`] × the tolerance;
    /// [`IsometryError::Length`] for mismatched inputs.
    #[allow(clippy::too_many_arguments)]
    pub fn project(
        &mut self,
        sets: &[&dyn ConstraintSet],
        x: &mut [Vector3<f64>],
        masses: &[f64],
        free: &[bool],
        dt: f64,
        options: &ProjectionOptions,
        step: usize,
    ) -> Result<ProjectionStats> {
        let lengths = [("masses", masses.len()), ("free", free.len())];
        self.with_layout(sets, free, x.len(), &lengths, |p, layout| {
            p.project_with(layout, sets, x, masses, free, dt, options, step)
        })
    }

    /// Checks that every `(name, len)` of `lengths` is `n`, builds the layout
    /// of `sets` with pins `free` unless the cached one matches, and runs
    /// `f` with it.
    fn with_layout<R>(
        &mut self,
        sets: &[&dyn ConstraintSet],
        free: &[bool],
        n: usize,
        lengths: &[(&'static str, usize)],
        f: impl FnOnce(&mut Self, &mut Layout) -> Result<R>,
    ) -> Result<R> {
        if let Some(&(name, len)) = lengths.iter().find(|(_, len)| *len != n) {
            return Err(IsometryError::Length {
                name,
                len,
                expected: n,
            });
        }
        if !self.layout.as_ref().is_some_and(|l| l.matches(sets, free)) {
            self.layout = Some(Layout::new(sets, free)?);
            self.lambda.clear();
            self.lagrangian = None;
        }
        let mut layout = self.layout.take().expect("layout was just set");
        let result = f(self, &mut layout);
        self.layout = Some(layout);
        result
    }

    #[allow(clippy::too_many_arguments)]
    fn project_with(
        &mut self,
        layout: &mut Layout,
        sets: &[&dyn ConstraintSet],
        x: &mut [Vector3<f64>],
        masses: &[f64],
        free: &[bool],
        dt: f64,
        options: &ProjectionOptions,
        step: usize,
    ) -> Result<ProjectionStats> {
        let n = x.len();
        let dt2 = dt * dt;
        let num_rows = layout.num_rows();
        if self.lambda.len() != num_rows {
            self.lambda = vec![0.0; num_rows];
        }
        self.inverse_mass.resize(n, Matrix3::zeros());
        let x0 = x.to_vec();
        let (initial, mut worst) = layout.violation(sets, x);
        let mut stats = ProjectionStats {
            initial_violation: initial,
            violation: initial,
            worst_group: worst,
            ..Default::default()
        };
        let diverged = |iterations, violation, worst| IsometryError::ProjectionDiverged {
            step,
            iterations,
            violation,
            tolerance: options.tolerance,
            sample: worst,
        };
        if !initial.is_finite() {
            return Err(diverged(0, initial, worst));
        }
        let mut violation = initial;
        let mut lambda_step = vec![0.0; num_rows];
        // Consecutive iterations that did not decrease the violation.
        let mut increases = 0;
        while violation > options.tolerance && stats.iterations < options.max_iterations {
            layout.evaluate(sets, x, &mut self.values, &mut self.jacobian);
            plain_inverse_mass(masses, free, &mut self.inverse_mass);
            self.set_shift(layout, dt2, options);
            let mut dlambda = vec![0.0; num_rows];
            // With no multipliers yet the geometric stiffness vanishes and
            // the step is the Fast Projections step.
            let dx = if options.geometric_stiffness && lambda_step.iter().any(|&l| l != 0.0) {
                let point = StiffnessPoint { x, x0: &x0, masses };
                self.stiff_step(
                    layout,
                    sets,
                    &point,
                    &mut lambda_step,
                    dt2,
                    &mut dlambda,
                    options,
                    &mut stats,
                )?
            } else {
                let values = std::mem::take(&mut self.values);
                let solved = self.solve(layout, dt2, &values, &mut dlambda, options, &mut stats);
                self.values = values;
                solved?;
                let u = layout.transpose_mul(&self.jacobian, &dlambda, n);
                (0..n)
                    .into_par_iter()
                    .map(|a| self.inverse_mass[a] * u[a] * -dt2)
                    .collect()
            };
            // Step control: halve the step while that lowers the violation.
            let start = x.to_vec();
            let (mut t, mut v, mut w) = (1.0, f64::INFINITY, 0);
            for _ in 0..=BACKTRACKS {
                for a in 0..n {
                    x[a] = start[a] + dx[a] * t;
                }
                let (vt, wt) = layout.violation(sets, x);
                if vt < v {
                    (v, w) = (vt, wt);
                } else {
                    t *= 2.0;
                    break;
                }
                if vt < violation {
                    break;
                }
                t *= 0.5;
            }
            for a in 0..n {
                x[a] = start[a] + dx[a] * t;
            }
            lambda_step
                .iter_mut()
                .zip(&dlambda)
                .for_each(|(l, d)| *l += t * d);
            stats.iterations += 1;

            if !v.is_finite() {
                return Err(diverged(stats.iterations, v, w));
            }
            worst = w;
            if v < violation {
                increases = 0;
            } else {
                increases += 1;
                if increases >= STALL_ITERATIONS {
                    violation = v;
                    break;
                }
            }
            violation = v;
        }
        self.lambda = lambda_step;
        if violation > options.tolerance && options.fallback {
            stats.fallback = true;
            // The fallback factors its own matrices.
            self.stale = true;
            plain_inverse_mass(masses, free, &mut self.inverse_mass);
            let (v, w, it) = self.augmented_lagrangian(layout, sets, x, &x0, masses, options)?;
            stats.fallback_iterations = it;
            violation = v;
            worst = w;
            if violation.is_nan() || violation > options.accept_stalled * options.tolerance {
                return Err(diverged(stats.iterations + it, violation, worst));
            }
        }
        stats.violation = violation;
        stats.worst_group = worst;
        stats.converged = violation <= options.tolerance;
        Ok(stats)
    }

    /// Solves `(Δt² J M̃⁻¹ Jᵀ + diag(shift)) x = b` with the current
    /// Jacobian, inverse masses and shift: by conjugate gradients
    /// preconditioned with the last factor when it may be reused, else by
    /// assembling and factoring the matrix.
    fn solve(
        &mut self,
        layout: &mut Layout,
        dt2: f64,
        b: &[f64],
        x: &mut [f64],
        options: &ProjectionOptions,
        stats: &mut ProjectionStats,
    ) -> Result<()> {
        let reuse = options.reuse_factor && !self.stale && layout.cholesky.is_factored();
        if reuse {
            self.cg_work
                .resize(self.inverse_mass.len(), Vector3::zeros());
            let mut operator = ProjectionOperator {
                layout: &mut *layout,
                jacobian: &self.jacobian,
                inverse_mass: &self.inverse_mass,
                scale: dt2,
                shift: &self.shift,
                work: &mut self.cg_work,
            };
            // Near the isometric state `A` is nearly singular and its
            // near-null space moves with `J`: an old factor may start worse
            // than δλ = 0, and then the matrix is refactored.
            let outcome = preconditioned_solve(&mut self.cg, &mut operator, b, x, options, stats);
            if outcome.converged() {
                // Slow convergence: the factor is getting old.
                self.stale = 2 * outcome.iterations > options.max_solver_iterations;
                return Ok(());
            }
        }
        self.refactor(layout, dt2, stats)?;
        x.copy_from_slice(b);
        layout.cholesky.solve_in_place(x);
        Ok(())
    }

    /// Assembles `Δt² J M⁻¹ Jᵀ + diag(shift)` at the current Jacobian and
    /// factors it.
    fn refactor(
        &mut self,
        layout: &mut Layout,
        dt2: f64,
        stats: &mut ProjectionStats,
    ) -> Result<()> {
        layout.assemble(
            &self.jacobian,
            &self.inverse_mass,
            dt2,
            0.0,
            &mut self.matrix,
        );
        for (&k, d) in layout.diagonal.iter().zip(&self.shift) {
            self.matrix[k] += d;
        }
        layout.factor(&self.matrix)?;
        stats.factorisations += 1;
        self.stale = false;
        Ok(())
    }

    /// The Lagrangian's system for `layout`, built at its first use.
    fn lagrangian_system(
        &mut self,
        layout: &Layout,
        sets: &[&dyn ConstraintSet],
    ) -> Result<&mut lagrangian::LagrangianSystem> {
        if self.lagrangian.is_none() {
            self.lagrangian = Some(lagrangian::LagrangianSystem::new(layout, sets)?);
        }
        Ok(self.lagrangian.as_mut().expect("the system was just built"))
    }

    /// The diagonal compliance `ε diag(Δt² J M⁻¹ Jᵀ)` of
    /// [`ProjectionOptions::regularisation`] into `shift`.
    fn set_shift(&mut self, layout: &Layout, dt2: f64, options: &ProjectionOptions) {
        self.shift.resize(layout.num_rows(), 0.0);
        if options.regularisation == 0.0 {
            self.shift.fill(0.0);
        } else {
            layout.row_diagonal(&self.jacobian, &self.inverse_mass, dt2, &mut self.shift);
            self.shift
                .iter_mut()
                .for_each(|d| *d *= options.regularisation);
        }
    }

    /// Removes from the velocities `v` their component normal to the
    /// constraints of the first `projected_sets` of `sets` at `x`, in the
    /// mass metric: `v ← v − M⁻¹ Jᵀ μ` with `(J M⁻¹ Jᵀ) μ = J v` on their
    /// rows and `0` on the rows of the other sets, whose rates (a moving
    /// coupling target, an obstacle) are left as they are. Pinned samples
    /// keep their velocity, and enter `J v`.
    ///
    /// This is the velocity half of a RATTLE-type step. Fast Projections
    /// stops anywhere inside the tolerance band, and the next projection
    /// corrects what is left; with `v = (x − xₙ)/Δt` that correction becomes
    /// velocity normal to the constraints, which adds kinetic energy of
    /// about `½ cᵀ A⁻¹ c / Δt²` for a residual `c` (docs/isometry.md,
    /// "Velocity projection"). As an `M`-orthogonal projection it can only lower the
    /// kinetic energy. Returns the conjugate-gradient iterations and
    /// factorisations it used.
    ///
    /// # Errors
    /// [`IsometryError::Length`] for mismatched inputs; a factorisation
    /// error of the constraint-space matrix.
    #[allow(clippy::too_many_arguments)]
    pub fn project_velocity(
        &mut self,
        sets: &[&dyn ConstraintSet],
        x: &[Vector3<f64>],
        v: &mut [Vector3<f64>],
        masses: &[f64],
        free: &[bool],
        dt: f64,
        options: &ProjectionOptions,
        projected_sets: usize,
    ) -> Result<ProjectionStats> {
        let lengths = [
            ("masses", masses.len()),
            ("free", free.len()),
            ("velocities", v.len()),
        ];
        self.with_layout(sets, free, x.len(), &lengths, |p, layout| {
            p.project_velocity_with(
                layout,
                sets,
                x,
                v,
                masses,
                free,
                dt,
                options,
                projected_sets,
            )
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn project_velocity_with(
        &mut self,
        layout: &mut Layout,
        sets: &[&dyn ConstraintSet],
        x: &[Vector3<f64>],
        v: &mut [Vector3<f64>],
        masses: &[f64],
        free: &[bool],
        dt: f64,
        options: &ProjectionOptions,
        projected_sets: usize,
    ) -> Result<ProjectionStats> {
        let mut stats = ProjectionStats::default();
        let n = x.len();
        let num_rows = layout.num_rows();
        let dt2 = dt * dt;
        layout.evaluate(sets, x, &mut self.values, &mut self.jacobian);
        self.inverse_mass.resize(n, Matrix3::zeros());
        plain_inverse_mass(masses, free, &mut self.inverse_mass);
        self.set_shift(layout, dt2, options);
        // Right-hand side Δt J v, so that μ has the units of δλ and the
        // matrix is the one of Fast Projections (its factor is reused).
        let mut rate = vec![0.0; num_rows];
        layout.mul(&self.jacobian, v, &mut rate);
        for (g, gr) in layout.groups.iter().enumerate() {
            let rows = &mut rate[layout.row_base[g]..layout.row_base[g + 1]];
            if gr.set < projected_sets {
                rows.iter_mut().for_each(|r| *r *= dt);
            } else {
                rows.fill(0.0);
            }
        }
        if rate.iter().all(|&r| r == 0.0) {
            return Ok(stats);
        }
        let mut mu = vec![0.0; num_rows];
        self.solve(layout, dt2, &rate, &mut mu, options, &mut stats)?;
        let u = layout.transpose_mul(&self.jacobian, &mu, n);
        v.par_iter_mut()
            .zip(&u)
            .zip(&self.inverse_mass)
            .for_each(|((v, u), minv)| *v -= minv * u * dt);
        Ok(stats)
    }

    /// The fallback ([`augmented_lagrangian`]) with `ρ` from the scale of
    /// `J M⁻¹ Jᵀ` (`1/ρ` is 10⁻³ of its mean diagonal). Returns the final
    /// violation, the worst group and the Newton iterations done.
    fn augmented_lagrangian(
        &mut self,
        layout: &mut Layout,
        sets: &[&dyn ConstraintSet],
        x: &mut [Vector3<f64>],
        x0: &[Vector3<f64>],
        masses: &[f64],
        options: &ProjectionOptions,
    ) -> Result<(f64, usize, usize)> {
        let num_rows = layout.num_rows();
        layout.evaluate(sets, x, &mut self.values, &mut self.jacobian);
        self.shift.resize(num_rows, 0.0);
        layout.row_diagonal(&self.jacobian, &self.inverse_mass, 1.0, &mut self.shift);
        let mean_diag = self.shift.iter().sum::<f64>() / num_rows.max(1) as f64;
        let rho = 1e3 / mean_diag.max(f64::MIN_POSITIVE);
        let system = self.lagrangian_system(layout, sets)?;
        augmented_lagrangian::project(
            system,
            layout,
            sets,
            x,
            x0,
            masses,
            options.tolerance,
            options.max_fallback_iterations,
            rho,
        )
    }
}
