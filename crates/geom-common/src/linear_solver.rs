//! Sparse Cholesky with symbolic reuse and a diagonal-shift fallback.
//!
//! [`SparseCholesky`] runs faer's symbolic analysis (AMD fill-reducing
//! ordering, elimination tree, supernodal or simplicial structure) once per
//! sparsity pattern and then refactors numerically for every new set of
//! values, reusing the factor and workspace memory. The matrix is moved to
//! the AMD order by a map of its entries computed with the analysis, so the
//! numeric factorisation does not permute it again (faer would, each time:
//! 5–9 % of a factorisation of the 2×2-block 2D matrices of the isometric
//! sheets, measured). The factorisation runs
//! sequentially: on the 2-core machines of this project faer's parallel
//! numeric factorisation was measured slower than the sequential one, so
//! parallelism is spent on assembly instead.
//!
//! [`SparseCholesky::factor_with_shift`] is the fallback for indefinite
//! Hessians: it factors $H + \tau D$ with a growing shift $\tau$, $D$ a
//! positive diagonal (by default $|\operatorname{diag} H|$, or a mass-like
//! vector given by the caller).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{LltError, LltRegularization};
use faer::perm::PermRef;
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::utils::{permute_self_adjoint, permute_self_adjoint_scratch};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

use crate::assembly::HessianPattern;
use crate::error::{Error, Result};

/// Sparse $LL^\top$ factorisation of a symmetric matrix given by its lower
/// triangle in CSC form, with the symbolic analysis done once.
///
/// The structure passed to [`new`](Self::new) is copied; every later
/// [`factor`](Self::factor) takes only a values array for that structure
/// (such as the one [`crate::assembly::Assembler::hessian_into`] fills).
/// Entries above the diagonal, if any, are ignored; every column must store
/// its diagonal entry.
pub struct SparseCholesky {
    structure: SymbolicSparseColMat<usize>,
    diagonal: Vec<usize>,
    /// The matrix permuted to the fill-reducing order, in the triangle that
    /// faer's numeric factorisation reads (`factor_side`). Permuting once
    /// here, instead of in every numeric factorisation, saves the
    /// permutation faer would otherwise redo each time.
    factor_structure: SymbolicSparseColMat<usize>,
    factor_side: Side,
    /// For each entry of `factor_structure`, the input entry it is.
    source: Vec<usize>,
    /// Values in the order of `factor_structure`.
    permuted: Vec<f64>,
    /// The fill-reducing order: row `i` of the permuted matrix is row
    /// `perm_fwd[i]` of the input; `perm_inv` is its inverse.
    perm_fwd: Vec<usize>,
    perm_inv: Vec<usize>,
    /// Symbolic analysis of the permuted matrix (identity order).
    symbolic: SymbolicCholesky<usize>,
    factor_values: Vec<f64>,
    factor_stack: MemBuffer,
    solve_stack: MemBuffer,
    /// Right-hand side in the permuted order.
    work: Vec<f64>,
    shifted: Vec<f64>,
    weights: Vec<f64>,
    factored: bool,
}

impl std::fmt::Debug for SparseCholesky {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SparseCholesky")
            .field("dim", &self.dim())
            .field("nnz", &self.nnz())
            .field("factor_len", &self.factor_values.len())
            .field("factored", &self.factored)
            .finish_non_exhaustive()
    }
}

/// Which positive diagonal $D$ the shift $\tau D$ uses.
#[derive(Debug, Clone, Copy, Default)]
pub enum ShiftWeights<'a> {
    /// $D_{ii} = \max(|H_{ii}|, 10^{-8} \max_j |H_{jj}|)$, or $1$ when the
    /// whole diagonal vanishes: the shift scales with each unknown's own
    /// stiffness.
    #[default]
    AbsDiagonal,
    /// Caller-given positive weights (for example a lumped mass matrix), one
    /// per row.
    Given(&'a [f64]),
}

/// How [`SparseCholesky::factor_with_shift`] grows its shift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftOptions {
    /// First shift $\tau_0 > 0$ tried after the unshifted matrix failed.
    pub initial: f64,
    /// Factor $> 1$ by which $\tau$ grows after each failure.
    pub growth: f64,
    /// Shifted factorisations tried before giving up.
    pub max_attempts: usize,
}

impl Default for ShiftOptions {
    /// $\tau_0 = 10^{-4}$, growth $10$, $12$ attempts (last shift $10^{7}$).
    fn default() -> Self {
        Self {
            initial: 1e-4,
            growth: 10.0,
            max_attempts: 12,
        }
    }
}

/// The outcome of a successful [`SparseCholesky::factor_with_shift`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ShiftOutcome {
    /// The shift $\tau$ of the accepted factorisation; `0` if the matrix was
    /// positive definite as given.
    pub shift: f64,
    /// Numeric factorisations performed, the unshifted one included.
    pub factorisations: usize,
}

impl SparseCholesky {
    /// Symbolic analysis of the square matrix structure `structure`.
    ///
    /// # Errors
    /// [`Error::Symbolic`] if the structure is not square, a column lacks its
    /// diagonal entry, or faer's analysis fails.
    pub fn new(structure: SymbolicSparseColMatRef<'_, usize>) -> Result<Self> {
        let n = structure.nrows();
        if structure.ncols() != n {
            return Err(Error::Symbolic(format!(
                "matrix is {n}×{}, not square",
                structure.ncols()
            )));
        }
        let col_ptr = structure.col_ptr();
        let row_idx = structure.row_idx();
        let mut diagonal = Vec::with_capacity(n);
        for j in 0..n {
            let range = col_ptr[j]..col_ptr[j + 1];
            match row_idx[range.clone()].iter().position(|&i| i == j) {
                Some(k) => diagonal.push(range.start + k),
                None => {
                    return Err(Error::Symbolic(format!("column {j} has no diagonal entry")));
                }
            }
        }
        // The AMD order alone (faer's symbolic analysis with AMD would also
        // build the elimination tree and supernodes of the unpermuted matrix,
        // which the analysis below redoes in the new order).
        let (mut perm_fwd, mut perm_inv) = (vec![0usize; n], vec![0usize; n]);
        let mut amd_stack =
            MemBuffer::new(amd::order_maybe_unsorted_scratch::<usize>(n, row_idx.len()));
        amd::order_maybe_unsorted(
            &mut perm_fwd,
            &mut perm_inv,
            structure,
            amd::Control::default(),
            MemStack::new(&mut amd_stack),
        )
        .map_err(|e| Error::Symbolic(format!("{e:?}")))?;
        // faer's symbolic analysis reads the upper triangle when it is given
        // the identity order.
        let (upper, _) = permuted(structure, &perm_fwd, &perm_inv, Side::Upper);
        let symbolic = factorize_symbolic_cholesky(
            upper.as_ref(),
            Side::Upper,
            SymmetricOrdering::Identity,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| Error::Symbolic(format!("{e:?}")))?;
        let factor_side = match symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(_) => Side::Upper,
            SymbolicCholeskyRaw::Supernodal(_) => Side::Lower,
        };
        let (factor_structure, source) = permuted(structure, &perm_fwd, &perm_inv, factor_side);
        let factor_stack = MemBuffer::new(
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
        );
        let solve_stack = MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        let structure =
            SymbolicSparseColMat::new_checked(n, n, col_ptr.to_vec(), None, row_idx.to_vec());
        Ok(Self {
            factor_values: vec![0.0; symbolic.len_val()],
            permuted: vec![0.0; source.len()],
            work: vec![0.0; n],
            shifted: Vec::new(),
            weights: Vec::new(),
            structure,
            diagonal,
            factor_structure,
            factor_side,
            source,
            perm_fwd,
            perm_inv,
            symbolic,
            factor_stack,
            solve_stack,
            factored: false,
        })
    }

    /// Symbolic analysis of a [`HessianPattern`]'s lower triangle.
    ///
    /// # Errors
    /// [`Error::Symbolic`] if faer's analysis fails.
    pub fn from_pattern(pattern: &HessianPattern) -> Result<Self> {
        Self::new(pattern.symbolic())
    }

    /// Size of the matrix.
    pub fn dim(&self) -> usize {
        self.diagonal.len()
    }

    /// Stored entries of the factor (supernodal blocks included).
    pub fn factor_nnz(&self) -> usize {
        self.factor_values.len()
    }

    /// About how many conjugate-gradient iterations preconditioned with the
    /// factor (a solve with $L$ and $L^\top$, $4\,\mathrm{nnz}(L)$ flops, and
    /// a product with $A$, $4\,\mathrm{nnz}(A)$) cost as much as one
    /// numeric factorisation, whose flops are estimated as
    /// $\mathrm{nnz}(L)^2/n$ (every column of $L$ as long as the average).
    pub fn iterations_per_factorisation(&self) -> f64 {
        let n = self.dim().max(1) as f64;
        let factor = self.factor_nnz() as f64;
        factor * factor / n / (4.0 * factor + 4.0 * self.nnz() as f64)
    }

    /// Number of stored entries a values array must have.
    pub fn nnz(&self) -> usize {
        self.structure.row_idx().len()
    }

    /// Whether the last factorisation succeeded, so that
    /// [`solve_in_place`](Self::solve_in_place) may be called.
    pub fn is_factored(&self) -> bool {
        self.factored
    }

    /// Numeric factorisation of the matrix with these values.
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] when a pivot is not positive; `pivot` is
    /// its position **after the fill-reducing permutation**, not a row of the
    /// input.
    #[track_caller]
    pub fn factor(&mut self, values: &[f64]) -> Result<()> {
        assert_eq!(
            values.len(),
            self.nnz(),
            "values do not match the structure"
        );
        self.factored = false;
        self.factor_permuted(values)?;
        self.factored = true;
        Ok(())
    }

    /// Factors $H$, and if it is not positive definite $H + \tau D$ for
    /// $\tau = \tau_0, g\tau_0, g^2\tau_0, \dots$ until one succeeds (the
    /// thesis' fallback for indefinite Hessians).
    ///
    /// # Errors
    /// [`Error::ShiftFallbackFailed`] when all `options.max_attempts` shifts
    /// failed; other errors of [`factor`](Self::factor) are passed through.
    ///
    /// # Panics
    /// If given weights have the wrong length or are not positive and finite,
    /// or the options are unusable (`initial ≤ 0`, `growth ≤ 1`).
    #[track_caller]
    pub fn factor_with_shift(
        &mut self,
        values: &[f64],
        weights: ShiftWeights<'_>,
        options: &ShiftOptions,
    ) -> Result<ShiftOutcome> {
        assert!(
            options.initial > 0.0 && options.growth > 1.0,
            "shift options need initial > 0 and growth > 1"
        );
        match self.factor(values) {
            Ok(()) => {
                return Ok(ShiftOutcome {
                    shift: 0.0,
                    factorisations: 1,
                });
            }
            Err(Error::NotPositiveDefinite { .. }) => {}
            Err(e) => return Err(e),
        }
        let n = self.dim();
        self.weights.clear();
        match weights {
            ShiftWeights::Given(w) => {
                assert_eq!(w.len(), n, "one shift weight per row");
                assert!(
                    w.iter().all(|&v| v > 0.0 && v.is_finite()),
                    "shift weights must be positive and finite"
                );
                self.weights.extend_from_slice(w);
            }
            ShiftWeights::AbsDiagonal => {
                let max = self
                    .diagonal
                    .iter()
                    .map(|&k| values[k].abs())
                    .fold(0.0, f64::max);
                let floor = if max > 0.0 && max.is_finite() {
                    1e-8 * max
                } else {
                    1.0
                };
                self.weights
                    .extend(self.diagonal.iter().map(|&k| values[k].abs().max(floor)));
            }
        }
        self.shifted.clear();
        self.shifted.extend_from_slice(values);
        let mut tau = options.initial;
        for attempt in 1..=options.max_attempts {
            for (j, &k) in self.diagonal.iter().enumerate() {
                self.shifted[k] = values[k] + tau * self.weights[j];
            }
            let shifted = std::mem::take(&mut self.shifted);
            let result = self.factor_permuted(&shifted);
            self.shifted = shifted;
            match result {
                Ok(()) => {
                    self.factored = true;
                    return Ok(ShiftOutcome {
                        shift: tau,
                        factorisations: attempt + 1,
                    });
                }
                Err(Error::NotPositiveDefinite { .. }) if attempt < options.max_attempts => {
                    tau *= options.growth;
                }
                Err(Error::NotPositiveDefinite { .. }) => break,
                Err(e) => return Err(e),
            }
        }
        Err(Error::ShiftFallbackFailed {
            attempts: options.max_attempts,
            last_shift: tau,
        })
    }

    /// Overwrites `rhs` with $A^{-1}\,\mathrm{rhs}$ for the last factored
    /// matrix $A$.
    ///
    /// # Panics
    /// If the last factorisation failed or none was done, or `rhs` has the
    /// wrong length.
    #[track_caller]
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        assert!(
            self.factored,
            "solve_in_place needs a successful factorisation"
        );
        let n = self.dim();
        assert_eq!(rhs.len(), n, "right-hand side has the wrong length");
        for (w, &f) in self.work.iter_mut().zip(&self.perm_fwd) {
            *w = rhs[f];
        }
        LltRef::new(&self.symbolic, &self.factor_values).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut self.work, n, 1),
            Par::Seq,
            MemStack::new(&mut self.solve_stack),
        );
        for (r, &i) in rhs.iter_mut().zip(&self.perm_inv) {
            *r = self.work[i];
        }
    }

    /// Numeric factorisation of the input values `values`, moved to the
    /// permuted order first.
    fn factor_permuted(&mut self, values: &[f64]) -> Result<()> {
        for (p, &k) in self.permuted.iter_mut().zip(&self.source) {
            *p = values[k];
        }
        factor_numeric(
            &self.symbolic,
            SparseColMatRef::new(self.factor_structure.as_ref(), &self.permuted),
            self.factor_side,
            &mut self.factor_values,
            &mut self.factor_stack,
        )
    }
}

/// The structure of `P A Pᵀ` for the lower triangle of `structure` and the
/// order `perm_fwd` (inverse `perm_inv`), stored as triangle `side` with
/// sorted rows, and for each of its entries the input entry it comes from.
fn permuted(
    structure: SymbolicSparseColMatRef<'_, usize>,
    perm_fwd: &[usize],
    perm_inv: &[usize],
    side: Side,
) -> (SymbolicSparseColMat<usize>, Vec<usize>) {
    let n = structure.nrows();
    let nnz = structure.row_idx().len();
    // The input entries' indices as values: faer moves them with the
    // entries (exact in f64 far beyond any matrix here).
    let slots: Vec<f64> = (0..nnz).map(|k| k as f64).collect();
    let (mut values, mut col_ptr, mut row_idx) = (vec![0.0; nnz], vec![0; n + 1], vec![0; nnz]);
    let mut stack = MemBuffer::new(permute_self_adjoint_scratch::<usize>(n));
    permute_self_adjoint(
        &mut values,
        &mut col_ptr,
        &mut row_idx,
        SparseColMatRef::new(structure, &slots),
        PermRef::new_checked(perm_fwd, perm_inv, n),
        Side::Lower,
        side,
        MemStack::new(&mut stack),
    );
    let len = col_ptr[n];
    row_idx.truncate(len);
    let source = values[..len].iter().map(|&v| v as usize).collect();
    (
        SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx),
        source,
    )
}

fn factor_numeric(
    symbolic: &SymbolicCholesky<usize>,
    matrix: SparseColMatRef<'_, usize, f64>,
    side: Side,
    factor_values: &mut [f64],
    stack: &mut MemBuffer,
) -> Result<()> {
    match symbolic.factorize_numeric_llt::<f64>(
        factor_values,
        matrix,
        side,
        LltRegularization::default(),
        Par::Seq,
        MemStack::new(stack),
        Default::default(),
    ) {
        Ok(_) => Ok(()),
        Err(LltError::NonPositivePivot { index }) => {
            Err(Error::NotPositiveDefinite { pivot: index })
        }
    }
}
