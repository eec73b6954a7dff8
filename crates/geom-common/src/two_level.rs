//! A two-level preconditioner for the reduced Hessian $A$ of a
//! [`HessianPattern`], for systems too large to factor in every Newton
//! iteration (the 23k-point bar of the VEO benchmark: 68k DOFs, a Cholesky
//! factor of 110M entries).
//!
//! One application is a symmetric two-grid V-cycle on $A z = r$:
//! 1. smoothing $z = S r$;
//! 2. the coarse correction $z \mathrel{+}= P A_c^{-1} P^\top (r - A z)$ with
//!    the Galerkin operator $A_c = P^\top A P$, factored by
//!    [`SparseCholesky`];
//! 3. smoothing again, $z \mathrel{+}= S (r - A z)$.
//!
//! $P$ interpolates the displacement of a few coarse points to the fine ones
//! (a [`Prolongation`] of per-point weights, applied to each of the
//! `dofs_per_point` components alike, e.g. [`crate::coarsening`]). When its
//! weights reproduce affine fields, the coarse space holds every rigid motion
//! and every uniform strain, the modes that smoothing cannot reduce.
//!
//! $S$ is the Chebyshev polynomial of degree $k$ in $D^{-1}A$ ($D$ the
//! diagonal of $A$) that is smallest on
//! $[\lambda_{\max}/\kappa_s,\ 1.1\,\lambda_{\max}]$, with $\lambda_{\max}$ of
//! $D^{-1}A$ estimated by power iterations in each [`TwoLevel::update`]
//! (Adams et al. 2003, "Parallel multigrid smoothing: polynomial versus
//! Gauss–Seidel"). It is symmetric, so the cycle is a symmetric
//! preconditioner, positive definite as long as the interval covers the
//! spectrum's top. Unlike Gauss–Seidel it needs only products with $A$,
//! which run in parallel over rows.
//!
//! Every product and the Galerkin operator are computed row by row (column
//! by column) in a fixed order, so results do not depend on the thread
//! count.

use faer::sparse::{SymbolicSparseColMat, SymbolicSparseColMatRef};
use rayon::prelude::*;

use crate::assembly::HessianPattern;
use crate::conjugate_gradient::PreconditionedOperator;
use crate::error::{Error, Result};
use crate::linear_solver::SparseCholesky;

/// Interpolation weights from coarse to fine points: fine point `p`'s
/// displacement is $\sum_q w_{pq}\,u_q$ over its coarse points `q`.
#[derive(Debug, Clone, PartialEq)]
pub struct Prolongation {
    num_coarse: usize,
    offsets: Vec<usize>,
    coarse: Vec<usize>,
    weights: Vec<f64>,
}

impl Prolongation {
    /// Weights in compressed rows: fine point `p` has the pairs
    /// `(coarse[e], weights[e])` for `offsets[p] <= e < offsets[p + 1]`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if the offsets are not a non-decreasing
    /// cover of the entries, a coarse index is `≥ num_coarse`, or a weight is
    /// not finite.
    pub fn new(
        num_coarse: usize,
        offsets: Vec<usize>,
        coarse: Vec<usize>,
        weights: Vec<f64>,
    ) -> Result<Self> {
        let invalid = |value: String, reason| Error::InvalidParameter {
            name: "prolongation",
            value,
            reason,
        };
        if offsets.first() != Some(&0)
            || offsets.last() != Some(&coarse.len())
            || coarse.len() != weights.len()
            || offsets.windows(2).any(|w| w[0] > w[1])
        {
            return Err(invalid(
                format!("{} offsets, {} entries", offsets.len(), coarse.len()),
                "offsets must rise from 0 to the number of entries",
            ));
        }
        if let Some(e) = coarse.iter().position(|&q| q >= num_coarse) {
            return Err(invalid(
                format!("coarse point {} at entry {e}", coarse[e]),
                "coarse indices must be below the number of coarse points",
            ));
        }
        if let Some(e) = weights.iter().position(|w| !w.is_finite()) {
            return Err(invalid(
                format!("weight {} at entry {e}", weights[e]),
                "weights must be finite",
            ));
        }
        Ok(Self {
            num_coarse,
            offsets,
            coarse,
            weights,
        })
    }

    /// Number of fine points.
    pub fn num_fine(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Number of coarse points.
    pub fn num_coarse(&self) -> usize {
        self.num_coarse
    }

    /// The `(coarse point, weight)` pairs of fine point `p`.
    pub fn row(&self, p: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let range = self.offsets[p]..self.offsets[p + 1];
        self.coarse[range.clone()]
            .iter()
            .copied()
            .zip(self.weights[range].iter().copied())
    }
}

/// Settings of the smoother.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoLevelOptions {
    /// Degree $k$ of the Chebyshev smoother (products with $A$ per
    /// smoothing: $k - 1$).
    pub chebyshev_degree: usize,
    /// $\kappa_s$: the smoother damps the eigenvalues of $D^{-1}A$ in
    /// $[\lambda_{\max}/\kappa_s, 1.1\,\lambda_{\max}]$; the coarse space
    /// must carry the ones below.
    pub smoothing_range: f64,
    /// Power iterations of the first $\lambda_{\max}$ estimate; later
    /// updates start from the last eigenvector and take a third as many.
    pub power_iterations: usize,
}

impl Default for TwoLevelOptions {
    /// Degree 3, $\kappa_s = 30$, 15 power iterations.
    fn default() -> Self {
        Self {
            chebyshev_degree: 3,
            smoothing_range: 30.0,
            power_iterations: 15,
        }
    }
}

/// Compressed rows with `u32` column indices.
#[derive(Debug, Clone, Default)]
struct Rows {
    offsets: Vec<usize>,
    columns: Vec<u32>,
}

impl Rows {
    fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    fn range(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i]..self.offsets[i + 1]
    }
}

/// The two-level preconditioner of one [`HessianPattern`] (module docs).
#[derive(Debug)]
pub struct TwoLevel {
    options: TwoLevelOptions,
    /// $A$ by block rows, with its block size.
    matrix: BlockMatrix,
    inv_diagonal: Vec<f64>,
    diagonal_slots: Vec<usize>,
    /// $P$ by fine block rows and $P^\top$ by coarse block rows, one weight
    /// per pair of blocks for each of their `matrix.block` components.
    p_rows: Rows,
    p_values: Vec<f64>,
    pt_rows: Rows,
    pt_values: Vec<f64>,
    /// The block rows $R \ge Q$ of each coarse block column $Q$ of $A_c$.
    coarse_blocks: Rows,
    /// Lower triangle of $A_c$ (CSC) and its factorisation.
    coarse_structure: SymbolicSparseColMat<usize>,
    coarse_values: Vec<f64>,
    coarse: SparseCholesky,
    lambda_max: f64,
    eigenvector: Vec<f64>,
    updated: bool,
    work: [Vec<f64>; 4],
    coarse_work: Vec<f64>,
}

impl TwoLevel {
    /// Builds the coarse operator's structure and its symbolic factorisation
    /// for `pattern`, whose DOFs are `dofs_per_point` per point of
    /// `prolongation`'s fine points (global DOF `dofs_per_point · p + c` is
    /// component `c` of point `p`). Removed DOFs have no rows in $P$; coarse
    /// DOFs that interpolate to no free DOF are dropped, the others are
    /// numbered in the order of their global index `dofs_per_point · q + c`.
    ///
    /// # Errors
    /// - [`Error::InvalidParameter`] if the DOF counts do not match or an
    ///   option is unusable;
    /// - [`Error::Symbolic`] if the coarse analysis fails.
    pub fn new(
        pattern: &HessianPattern,
        dofs_per_point: usize,
        prolongation: &Prolongation,
        options: TwoLevelOptions,
    ) -> Result<Self> {
        check_options(&options)?;
        let n = pattern.num_free();
        if dofs_per_point == 0 || pattern.num_dofs() != dofs_per_point * prolongation.num_fine() {
            return Err(Error::InvalidParameter {
                name: "dofs_per_point",
                value: format!(
                    "{dofs_per_point} per point of {} points for {} DOFs",
                    prolongation.num_fine(),
                    pattern.num_dofs()
                ),
                reason: "the pattern must have dofs_per_point DOFs per fine point",
            });
        }
        let matrix = BlockMatrix::new(pattern, dofs_per_point);
        let block = matrix.block;
        let num_fine = n / block;
        let (p_rows, p_values, num_coarse) =
            block_prolongation(pattern, dofs_per_point, block, prolongation);
        let (pt_rows, pt_values) = transpose(&p_rows, &p_values, num_coarse);

        let columns: Vec<Vec<u32>> = (0..num_coarse)
            .into_par_iter()
            .map_init(
                || (vec![false; num_fine], vec![false; num_coarse]),
                |(fine_seen, coarse_seen), q| {
                    coarse_block_column(q, &matrix.rows, &p_rows, &pt_rows, fine_seen, coarse_seen)
                },
            )
            .collect();
        let mut coarse_blocks = Rows {
            offsets: vec![0],
            columns: Vec::new(),
        };
        for column in &columns {
            coarse_blocks.columns.extend_from_slice(column);
            coarse_blocks.offsets.push(coarse_blocks.columns.len());
        }
        // Column B·Q + c holds the rows B·R + r ≥ B·Q + c of its blocks.
        let m = block * num_coarse;
        let mut col_ptr = Vec::with_capacity(m + 1);
        col_ptr.push(0);
        let mut row_idx = Vec::new();
        for (q, column) in columns.iter().enumerate() {
            for c in 0..block {
                let b = block * q + c;
                for &r_block in column {
                    row_idx.extend(
                        (0..block)
                            .map(|r| block * r_block as usize + r)
                            .filter(|&a| a >= b),
                    );
                }
                col_ptr.push(row_idx.len());
            }
        }
        let coarse_structure = SymbolicSparseColMat::new_checked(m, m, col_ptr, None, row_idx);
        let coarse = SparseCholesky::new(coarse_structure.as_ref())?;
        Ok(Self {
            options,
            matrix,
            inv_diagonal: vec![0.0; n],
            diagonal_slots: pattern.diagonal_slots().to_vec(),
            p_rows,
            p_values,
            pt_rows,
            pt_values,
            coarse_blocks,
            coarse_values: vec![0.0; coarse_structure.row_idx().len()],
            coarse_structure,
            coarse,
            lambda_max: 0.0,
            eigenvector: Vec::new(),
            updated: false,
            work: std::array::from_fn(|_| vec![0.0; n]),
            coarse_work: vec![0.0; m],
        })
    }

    /// Size of the fine system.
    pub fn dim(&self) -> usize {
        self.inv_diagonal.len()
    }

    /// Size of the coarse system.
    pub fn coarse_dim(&self) -> usize {
        self.coarse.dim()
    }

    /// Stored entries of the coarse operator's factor.
    pub fn coarse_factor_nnz(&self) -> usize {
        self.coarse.factor_nnz()
    }

    /// The structure of the coarse operator's lower triangle.
    pub fn coarse_structure(&self) -> SymbolicSparseColMatRef<'_, usize> {
        self.coarse_structure.as_ref()
    }

    /// The coarse operator's lower-triangle values after the last update.
    pub fn coarse_values(&self) -> &[f64] {
        &self.coarse_values
    }

    /// The estimate of $\lambda_{\max}(D^{-1}A)$ of the last update.
    pub fn lambda_max(&self) -> f64 {
        self.lambda_max
    }

    /// Whether the last [`update`](Self::update) succeeded, so that the
    /// preconditioner may be applied.
    pub fn is_ready(&self) -> bool {
        self.updated
    }

    /// Takes the matrix with lower-triangle `values` (on the pattern given to
    /// [`new`](Self::new)): forms and factors $A_c = P^\top A P$ and
    /// estimates $\lambda_{\max}(D^{-1}A)$.
    ///
    /// # Errors
    /// - [`Error::NonFinite`] for a non-finite value (`index` = its slot);
    /// - [`Error::NotPositiveDefinite`] if a diagonal entry of $A$ is not
    ///   positive (`pivot` = its reduced row) or $A_c$ does not factor (the
    ///   matrix is not positive definite on the coarse space).
    ///
    /// # Panics
    /// If `values` does not match the pattern.
    #[track_caller]
    pub fn update(&mut self, values: &[f64]) -> Result<()> {
        self.updated = false;
        self.take_values(values)?;
        match self.matrix.block {
            1 => self.galerkin::<1>(),
            _ => self.galerkin::<3>(),
        }
        self.coarse.factor(&self.coarse_values)?;
        self.estimate_lambda_max();
        self.updated = true;
        Ok(())
    }

    /// Takes new values of the matrix but keeps the factored coarse
    /// operator of the last [`update`](Self::update): the smoother and the
    /// residuals use the new matrix, the coarse correction the old one. The
    /// cycle stays a symmetric positive definite preconditioner; it only
    /// converges more slowly as the matrix drifts from the one the coarse
    /// operator was formed from (a Newton iteration close to the last).
    ///
    /// Without a factored coarse operator (no successful update yet, or the
    /// last one failed at the coarse factorisation) this is an
    /// [`update`](Self::update).
    ///
    /// # Errors
    /// As [`update`](Self::update).
    ///
    /// # Panics
    /// If `values` does not match the pattern.
    #[track_caller]
    pub fn update_fine(&mut self, values: &[f64]) -> Result<()> {
        if !self.coarse.is_factored() {
            return self.update(values);
        }
        self.updated = false;
        self.take_values(values)?;
        self.estimate_lambda_max();
        self.updated = true;
        Ok(())
    }

    /// Copies `values` into the block storage and inverts the diagonal.
    fn take_values(&mut self, values: &[f64]) -> Result<()> {
        assert!(
            self.matrix
                .slots
                .iter()
                .all(|&s| (s as usize) < values.len()),
            "values do not match the pattern"
        );
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "matrix value",
                index,
            });
        }
        self.matrix.take_values(values);
        for (i, (inv, &slot)) in self
            .inv_diagonal
            .iter_mut()
            .zip(&self.diagonal_slots)
            .enumerate()
        {
            let d = values[slot];
            if d <= 0.0 {
                return Err(Error::NotPositiveDefinite { pivot: i });
            }
            *inv = 1.0 / d;
        }
        Ok(())
    }

    /// $y = A x$ for the matrix of the last update, in parallel over rows.
    ///
    /// # Panics
    /// If `x` or `y` do not have [`dim`](Self::dim) entries.
    #[track_caller]
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        assert_eq!(x.len(), self.dim());
        assert_eq!(y.len(), self.dim());
        self.matrix.mul(x, y);
    }

    /// $A_c \leftarrow P^\top A P$ for blocks of size `B`, by coarse block
    /// columns in parallel: $Y = A P$ for the block column's $B$ columns,
    /// one $B\times B$ block per touched fine block row, then $P^\top Y$.
    fn galerkin<const B: usize>(&mut self) {
        let (num_fine, num_coarse) = (self.matrix.rows.len(), self.coarse_blocks.len());
        let col_ptr = self.coarse_structure.col_ptr();
        let mut columns = Vec::with_capacity(num_coarse);
        let mut rest = self.coarse_values.as_mut_slice();
        for q in 0..num_coarse {
            let (column, tail) = rest.split_at_mut(col_ptr[B * (q + 1)] - col_ptr[B * q]);
            columns.push((q, column));
            rest = tail;
        }
        let BlockMatrix { rows, values, .. } = &self.matrix;
        let (p_rows, p_values) = (&self.p_rows, &self.p_values);
        let (pt_rows, pt_values) = (&self.pt_rows, &self.pt_values);
        let coarse_blocks = &self.coarse_blocks;
        columns.into_par_iter().for_each_init(
            || {
                let y = vec![[[0.0; B]; B]; num_fine];
                (
                    y,
                    vec![false; num_fine],
                    Vec::new(),
                    vec![[[0.0; B]; B]; num_coarse],
                )
            },
            |(y, seen, touched, acc), (q, column)| {
                // Y_i = Σ_j w_jq A_ij over the touched fine block rows i.
                for k in pt_rows.range(q) {
                    let (j, w) = (pt_rows.columns[k] as usize, pt_values[k]);
                    for l in rows.range(j) {
                        let i = rows.columns[l] as usize;
                        if !seen[i] {
                            seen[i] = true;
                            touched.push(i);
                        }
                        // Entry l of block row j is A_ji = A_ijᵀ.
                        let a = &values[B * B * l..B * B * (l + 1)];
                        for (r, y) in y[i].iter_mut().enumerate() {
                            for (c, y) in y.iter_mut().enumerate() {
                                *y += w * a[B * c + r];
                            }
                        }
                    }
                }
                // (Pᵀ Y)_r for block rows r ≥ q.
                for &i in touched.iter() {
                    for k in p_rows.range(i) {
                        let r = p_rows.columns[k] as usize;
                        if r >= q {
                            let w = p_values[k];
                            for (a, y) in acc[r]
                                .as_flattened_mut()
                                .iter_mut()
                                .zip(y[i].as_flattened())
                            {
                                *a += w * y;
                            }
                        }
                    }
                    y[i] = [[0.0; B]; B];
                    seen[i] = false;
                }
                touched.clear();
                let blocks = &coarse_blocks.columns[coarse_blocks.range(q)];
                let mut out = column.iter_mut();
                for c in 0..B {
                    for &r in blocks {
                        for (row, entry) in acc[r as usize].iter().enumerate() {
                            if r as usize > q || row >= c {
                                *out.next().expect("one value per structural entry") = entry[c];
                            }
                        }
                    }
                }
                for &r in blocks {
                    acc[r as usize] = [[0.0; B]; B];
                }
            },
        );
    }

    /// Power iterations on $D^{-1}A$, from the last eigenvector if any.
    fn estimate_lambda_max(&mut self) {
        let n = self.dim();
        let iterations = if self.eigenvector.len() == n {
            self.options.power_iterations.div_ceil(3)
        } else {
            // A fixed, non-smooth start: it has components along the top of
            // the spectrum whatever the matrix.
            self.eigenvector = (0..n)
                .map(|i| 1.0 + 0.5 * ((i as f64) * 0.618_033_988_75).fract())
                .collect();
            self.options.power_iterations
        };
        let [ax, ..] = &mut self.work;
        let mut lambda = 0.0;
        for _ in 0..iterations {
            // Rayleigh quotient of D⁻¹A in the D-inner product: vᵀAv / vᵀDv.
            self.matrix.mul(&self.eigenvector, ax);
            let vav = dot(&self.eigenvector, ax);
            let vdv: f64 = self
                .eigenvector
                .iter()
                .zip(&self.inv_diagonal)
                .map(|(v, inv)| v * v / inv)
                .sum();
            lambda = vav / vdv;
            let mut norm = 0.0;
            for ((v, a), inv) in self
                .eigenvector
                .iter_mut()
                .zip(ax.iter())
                .zip(&self.inv_diagonal)
            {
                *v = a * inv;
                norm += *v * *v;
            }
            let scale = 1.0 / norm.sqrt();
            self.eigenvector.iter_mut().for_each(|v| *v *= scale);
        }
        self.lambda_max = lambda;
    }

    /// Adds $S r$ (the Chebyshev smoother) to `z`; `d` and `res` are work
    /// vectors.
    fn smooth(&self, r: &[f64], z: &mut [f64], d: &mut [f64], res: &mut [f64]) {
        let upper = 1.1 * self.lambda_max;
        let lower = self.lambda_max / self.options.smoothing_range;
        let theta = 0.5 * (upper + lower);
        let delta = 0.5 * (upper - lower);
        let sigma = theta / delta;
        let mut rho = 1.0 / sigma;
        res.copy_from_slice(r);
        for ((d, r), inv) in d.iter_mut().zip(r).zip(&self.inv_diagonal) {
            *d = r * inv / theta;
        }
        z.iter_mut().zip(d.iter()).for_each(|(z, d)| *z += d);
        for _ in 1..self.options.chebyshev_degree {
            // res ← res − A d, without a second buffer: y = A d row by row.
            self.matrix.mul_sub_f32(d, res);
            let rho_next = 1.0 / (2.0 * sigma - rho);
            let (c1, c2) = (rho_next * rho, 2.0 * rho_next / delta);
            for (((d, z), res), inv) in d
                .iter_mut()
                .zip(z.iter_mut())
                .zip(res.iter())
                .zip(&self.inv_diagonal)
            {
                *d = c1 * *d + c2 * inv * res;
                *z += *d;
            }
            rho = rho_next;
        }
    }
}

impl PreconditionedOperator for TwoLevel {
    fn apply(&mut self, x: &[f64], y: &mut [f64]) {
        self.mul(x, y);
    }

    /// One V-cycle (module docs) on `r`, in place.
    ///
    /// # Panics
    /// If the last update failed or none was done.
    #[track_caller]
    fn precondition(&mut self, r: &mut [f64]) {
        assert!(self.updated, "precondition needs a successful update");
        let [mut z, mut d, mut res, mut scratch] = std::mem::take(&mut self.work);
        z.fill(0.0);
        self.smooth(r, &mut z, &mut d, &mut res);
        // Coarse correction of the residual r − A z.
        res.copy_from_slice(r);
        self.matrix.mul_sub_f32(&z, &mut res);
        let block = self.matrix.block;
        restrict(
            block,
            &self.pt_rows,
            &self.pt_values,
            &res,
            &mut self.coarse_work,
        );
        self.coarse.solve_in_place(&mut self.coarse_work);
        interpolate_add(
            block,
            &self.p_rows,
            &self.p_values,
            &self.coarse_work,
            &mut z,
        );
        // Post-smoothing of r − A z.
        scratch.copy_from_slice(r);
        self.matrix.mul_sub_f32(&z, &mut scratch);
        self.smooth(&scratch, &mut z, &mut d, &mut res);
        r.copy_from_slice(&z);
        self.work = [z, d, res, scratch];
    }
}

fn check_options(options: &TwoLevelOptions) -> Result<()> {
    let invalid = |name, value: String, reason| {
        Err(Error::InvalidParameter {
            name,
            value,
            reason,
        })
    };
    if options.chebyshev_degree == 0 {
        return invalid("chebyshev_degree", "0".into(), "must be at least 1");
    }
    if !(options.smoothing_range > 1.0 && options.smoothing_range.is_finite()) {
        return invalid(
            "smoothing_range",
            options.smoothing_range.to_string(),
            "must be finite and > 1",
        );
    }
    if options.power_iterations == 0 {
        return invalid("power_iterations", "0".into(), "must be at least 1");
    }
    Ok(())
}

/// The full symmetric matrix of `pattern` by rows (sorted columns), with the
/// lower-triangle slot of every entry.
fn full_rows(pattern: &HessianPattern) -> (Rows, Vec<u32>) {
    let n = pattern.num_free();
    let symbolic = pattern.symbolic();
    let (col_ptr, row_idx) = (symbolic.col_ptr(), symbolic.row_idx());
    let mut counts = vec![0usize; n + 1];
    for j in 0..n {
        for &i in &row_idx[col_ptr[j]..col_ptr[j + 1]] {
            counts[i + 1] += 1;
            if i != j {
                counts[j + 1] += 1;
            }
        }
    }
    for i in 0..n {
        counts[i + 1] += counts[i];
    }
    let offsets = counts.clone();
    let mut next = counts;
    let mut columns = vec![0u32; offsets[n]];
    let mut slots = vec![0u32; offsets[n]];
    // Row i receives its entries left of and on the diagonal from columns
    // j ≤ i in increasing j; once column i is placed, its rows below the
    // diagonal give row i its entries right of it, in increasing order.
    for j in 0..n {
        let range = col_ptr[j]..col_ptr[j + 1];
        for (slot, &i) in range.clone().zip(&row_idx[range.clone()]) {
            columns[next[i]] = j as u32;
            slots[next[i]] = slot as u32;
            next[i] += 1;
        }
        for (slot, &i) in range.clone().zip(&row_idx[range]) {
            if i != j {
                columns[next[j]] = i as u32;
                slots[next[j]] = slot as u32;
                next[j] += 1;
            }
        }
    }
    (Rows { offsets, columns }, slots)
}

/// $P$ by fine block rows for blocks of size `block` (1 or
/// `dofs_per_point`): a fine block is a free point (or a free DOF), a coarse
/// block a coarse point (or one of its DOFs). Coarse blocks that no free
/// block reaches are dropped, the others numbered in the order of their
/// global index. Returns the rows, their weights and the number of coarse
/// blocks.
fn block_prolongation(
    pattern: &HessianPattern,
    dofs_per_point: usize,
    block: usize,
    prolongation: &Prolongation,
) -> (Rows, Vec<f64>, usize) {
    let free = pattern.free_dofs();
    let key = |i: usize, q: usize| {
        if block == 1 {
            dofs_per_point * q + free[i] % dofs_per_point
        } else {
            q
        }
    };
    let point = |i: usize| free[block * i] / dofs_per_point;
    let num_fine = free.len() / block;
    let mut coarse_index = vec![u32::MAX; prolongation.num_coarse() * dofs_per_point / block];
    for i in 0..num_fine {
        for (q, _) in prolongation.row(point(i)) {
            coarse_index[key(i, q)] = 0;
        }
    }
    let mut num_coarse = 0u32;
    for c in coarse_index.iter_mut().filter(|c| **c == 0) {
        *c = num_coarse;
        num_coarse += 1;
    }
    let mut rows = Rows {
        offsets: vec![0],
        columns: Vec::new(),
    };
    let mut weights = Vec::new();
    for i in 0..num_fine {
        for (q, w) in prolongation.row(point(i)) {
            rows.columns.push(coarse_index[key(i, q)]);
            weights.push(w);
        }
        rows.offsets.push(rows.columns.len());
    }
    (rows, weights, num_coarse as usize)
}

/// Compressed rows of the transpose of an `n`-column matrix.
fn transpose(rows: &Rows, values: &[f64], n: usize) -> (Rows, Vec<f64>) {
    let mut offsets = vec![0usize; n + 1];
    for &c in &rows.columns {
        offsets[c as usize + 1] += 1;
    }
    for c in 0..n {
        offsets[c + 1] += offsets[c];
    }
    let mut next = offsets.clone();
    let mut columns = vec![0u32; rows.columns.len()];
    let mut out = vec![0.0; values.len()];
    for i in 0..rows.offsets.len() - 1 {
        for k in rows.range(i) {
            let c = rows.columns[k] as usize;
            columns[next[c]] = i as u32;
            out[next[c]] = values[k];
            next[c] += 1;
        }
    }
    (Rows { offsets, columns }, out)
}

/// The block rows `r ≥ q` of block column `q` of $P^\top A P$, sorted
/// (`rows`: the block rows of $A$; `p_rows`, `pt_rows`: those of $P$ and
/// $P^\top$).
fn coarse_block_column(
    q: usize,
    rows: &Rows,
    p_rows: &Rows,
    pt_rows: &Rows,
    fine_seen: &mut [bool],
    coarse_seen: &mut [bool],
) -> Vec<u32> {
    let mut fine = Vec::new();
    for k in pt_rows.range(q) {
        for l in rows.range(pt_rows.columns[k] as usize) {
            let i = rows.columns[l] as usize;
            if !fine_seen[i] {
                fine_seen[i] = true;
                fine.push(i);
            }
        }
    }
    let mut column = Vec::new();
    for &i in &fine {
        fine_seen[i] = false;
        for k in p_rows.range(i) {
            let r = p_rows.columns[k];
            if r as usize >= q && !coarse_seen[r as usize] {
                coarse_seen[r as usize] = true;
                column.push(r);
            }
        }
    }
    for &r in &column {
        coarse_seen[r as usize] = false;
    }
    column.sort_unstable();
    column
}

/// Rows per parallel task of the products.
const CHUNK: usize = 512;

/// $A$ by rows of `block`×`block` blocks: 3×3 blocks when the pattern
/// consists of them (three DOFs per point, each point free or removed as a
/// whole: the solids and shells here), else scalar entries. A block row
/// reads one column index per nine values and three contiguous entries of
/// $x$, which makes the product about 1.6 times as fast as by scalar rows
/// (the gathers of $x$, not the values, bound it), and the Galerkin product
/// 3.5 times as fast (0.11 s against 0.03 s on the 23k-point bar). The
/// cycle's products read a single precision copy: the preconditioner only
/// needs to be a fixed symmetric operator close to $A^{-1}$.
#[derive(Debug)]
struct BlockMatrix {
    block: usize,
    /// Block rows; `columns` are block columns.
    rows: Rows,
    /// The `block²` lower-triangle slots of each block, row-major.
    slots: Vec<u32>,
    values: Vec<f64>,
    values_f32: Vec<f32>,
}

impl BlockMatrix {
    fn new(pattern: &HessianPattern, dofs_per_point: usize) -> Self {
        let (rows, slots) = full_rows(pattern);
        let (block, rows, slots) = match (dofs_per_point == 3)
            .then(|| block_rows(pattern, &rows, &slots))
            .flatten()
        {
            Some((rows, slots)) => (3, rows, slots),
            None => (1, rows, slots),
        };
        Self {
            block,
            values: vec![0.0; slots.len()],
            values_f32: vec![0.0; slots.len()],
            rows,
            slots,
        }
    }

    /// Takes the pattern's lower-triangle values.
    fn take_values(&mut self, lower: &[f64]) {
        self.values
            .par_iter_mut()
            .zip(self.values_f32.par_iter_mut())
            .zip(self.slots.par_iter())
            .for_each(|((v, v32), &s)| {
                *v = lower[s as usize];
                *v32 = *v as f32;
            });
    }

    /// $y = A x$.
    fn mul(&self, x: &[f64], y: &mut [f64]) {
        match self.block {
            1 => block_product::<_, 1, false>(&self.rows, &self.values, x, y),
            _ => block_product::<_, 3, false>(&self.rows, &self.values, x, y),
        }
    }

    /// $y \mathrel{-}= \tilde A x$ with the single precision copy.
    fn mul_sub_f32(&self, x: &[f64], y: &mut [f64]) {
        match self.block {
            1 => block_product::<_, 1, true>(&self.rows, &self.values_f32, x, y),
            _ => block_product::<_, 3, true>(&self.rows, &self.values_f32, x, y),
        }
    }
}

/// The 3×3 block rows of the full matrix `rows` (with lower-triangle
/// `slots`), if the free DOFs are whole points and every scalar row of a
/// point has the same whole blocks; `None` otherwise.
fn block_rows(pattern: &HessianPattern, rows: &Rows, slots: &[u32]) -> Option<(Rows, Vec<u32>)> {
    let free = pattern.free_dofs();
    let whole_points = free.len().is_multiple_of(3)
        && free
            .chunks_exact(3)
            .all(|t| t[0].is_multiple_of(3) && t[1] == t[0] + 1 && t[2] == t[0] + 2);
    if !whole_points {
        return None;
    }
    let mut block = Rows {
        offsets: vec![0],
        columns: Vec::new(),
    };
    let mut block_slots = Vec::new();
    for point in 0..free.len() / 3 {
        let scalar: [std::ops::Range<usize>; 3] =
            std::array::from_fn(|a| rows.range(3 * point + a));
        let len = scalar[0].len();
        if !len.is_multiple_of(3) || scalar.iter().any(|r| r.len() != len) {
            return None;
        }
        for e in (0..len).step_by(3) {
            let q = rows.columns[scalar[0].start + e] / 3;
            for range in &scalar {
                for b in 0..3 {
                    if rows.columns[range.start + e + b] != 3 * q + b as u32 {
                        return None;
                    }
                }
            }
            block.columns.push(q);
            for range in &scalar {
                block_slots.extend_from_slice(&slots[range.start + e..range.start + e + 3]);
            }
        }
        block.offsets.push(block.columns.len());
    }
    Some((block, block_slots))
}

/// $y = A x$, or $y \mathrel{-}= A x$ if `SUB`, by `B`×`B` block rows.
fn block_product<V: Copy + Into<f64> + Sync, const B: usize, const SUB: bool>(
    rows: &Rows,
    values: &[V],
    x: &[f64],
    y: &mut [f64],
) {
    y.par_chunks_mut(B * CHUNK).enumerate().for_each(|(c, y)| {
        for (r, yb) in y.chunks_exact_mut(B).enumerate() {
            let mut acc = [0.0f64; B];
            for k in rows.range(c * CHUNK + r) {
                let j = B * rows.columns[k] as usize;
                let x: &[f64; B] = x[j..j + B].try_into().expect("B entries");
                let v = &values[B * B * k..B * B * (k + 1)];
                for (acc, v) in acc.iter_mut().zip(v.chunks_exact(B)) {
                    for (v, x) in v.iter().zip(x) {
                        *acc += (*v).into() * x;
                    }
                }
            }
            for (y, acc) in yb.iter_mut().zip(acc) {
                *y = if SUB { *y - acc } else { acc };
            }
        }
    });
}

/// $r_c = P^\top r$ for blocks of size `block`.
fn restrict(block: usize, pt_rows: &Rows, pt_values: &[f64], r: &[f64], rc: &mut [f64]) {
    rc.par_chunks_mut(block)
        .with_min_len(CHUNK / block)
        .enumerate()
        .for_each(|(q, out)| {
            out.fill(0.0);
            for k in pt_rows.range(q) {
                let (i, w) = (block * pt_rows.columns[k] as usize, pt_values[k]);
                for (out, r) in out.iter_mut().zip(&r[i..i + block]) {
                    *out += w * r;
                }
            }
        });
}

/// $z \mathrel{+}= P e$ for blocks of size `block`.
fn interpolate_add(block: usize, p_rows: &Rows, p_values: &[f64], e: &[f64], z: &mut [f64]) {
    z.par_chunks_mut(block * CHUNK)
        .enumerate()
        .for_each(|(c, z)| {
            for (i, zi) in z.chunks_exact_mut(block).enumerate() {
                for k in p_rows.range(c * CHUNK + i) {
                    let (q, w) = (block * p_rows.columns[k] as usize, p_values[k]);
                    for (z, e) in zi.iter_mut().zip(&e[q..q + block]) {
                        *z += w * e;
                    }
                }
            }
        });
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
