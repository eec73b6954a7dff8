//! Element energies and sparse assembly with a fixed pattern.
//!
//! An energy is a sum of per-element terms $E(x) = \sum_e E_e(x|_e)$ where
//! $x|_e$ collects the global degrees of freedom (DOFs) listed by
//! [`ElementEnergy::element_dofs`]. The shell's stretching and bending terms,
//! the meshless solid's neighbourhood terms and a per-vertex gravity term all
//! fit this shape; [`EnergySum`] adds several of them.
//!
//! The sparsity of the Hessian only depends on the DOF stencils, which are
//! fixed at rest, so a [`HessianPattern`] is built **once**: it stores the
//! lower triangle of the (reduced) Hessian in faer's compressed sparse column
//! (CSC) form and, for every element, the position ("slot") of each of its
//! local entries in the values array. An [`Assembler`] then refills values
//! without sorting or allocating.
//!
//! ## Determinism
//! Element quantities are computed in parallel (rayon) into per-element
//! buffers that are allocated once, and are then scattered into the global
//! arrays sequentially in element order. Every global entry is therefore a sum
//! of the same terms in the same order whatever the number of threads, and
//! results are bitwise identical for 1 or N threads. Energy values are summed
//! over a fixed binary tree of element ranges whose shape depends only on the
//! number of elements, so they are deterministic too.

use std::cell::RefCell;

use faer::diag::DiagMut;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{ComputeEigenvectors, self_adjoint_evd, self_adjoint_evd_scratch};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat, SymbolicSparseColMatRef};
use faer::{MatMut, MatRef, Par};
use nalgebra::{DMatrix, DMatrixViewMut};
use rayon::prelude::*;

/// A sum of per-element terms $E(x) = \sum_e E_e(x|_e)$.
///
/// The local vector `x_e` of element `e` holds `x[d]` for `d` in
/// `element_dofs(e)`, in that order; local gradients and Hessians use the same
/// order. Implementations must be [`Sync`] because elements are evaluated in
/// parallel.
pub trait ElementEnergy: Sync {
    /// Number of elements.
    fn num_elements(&self) -> usize;

    /// Global DOF indices of element `e`. The order fixes the local layout;
    /// an element must not list a DOF twice. The stencil must not change after
    /// a [`HessianPattern`] was built from it.
    fn element_dofs(&self, e: usize) -> &[usize];

    /// Energy of element `e` at local coordinates `x_e`; `+∞` if `x_e` is
    /// infeasible (for example an inverted element).
    fn element_value(&self, e: usize, x_e: &[f64]) -> f64;

    /// Writes $\partial E_e / \partial x_e$ into `grad` (zeroed by the caller,
    /// length `x_e.len()`).
    fn element_gradient_into(&self, e: usize, x_e: &[f64], grad: &mut [f64]);

    /// Writes the dense local Hessian $\partial^2 E_e / \partial x_e^2$ into
    /// `hess` (zeroed by the caller, `x_e.len()` square, column-major). Both
    /// triangles should be written; assembly reads the lower one.
    fn element_hessian_into(&self, e: usize, x_e: &[f64], hess: DMatrixViewMut<'_, f64>);

    /// Energy, gradient and Hessian of element `e` in one call: returns
    /// [`element_value`](Self::element_value) and writes what
    /// [`element_gradient_into`](Self::element_gradient_into) and
    /// [`element_hessian_into`](Self::element_hessian_into) write (`grad` and
    /// `hess` zeroed by the caller). The default calls the three; energies
    /// whose derivatives share intermediates override it.
    fn element_value_gradient_hessian_into(
        &self,
        e: usize,
        x_e: &[f64],
        grad: &mut [f64],
        hess: DMatrixViewMut<'_, f64>,
    ) -> f64 {
        self.element_gradient_into(e, x_e, grad);
        self.element_hessian_into(e, x_e, hess);
        self.element_value(e, x_e)
    }

    /// Largest $t$ such that $x_e + s\,dx_e$ stays feasible for all
    /// $0 \le s < t$ (libshell's `find_max_step`); `+∞` when the element has
    /// no feasibility constraint, which is the default.
    fn element_max_step(&self, _e: usize, _x_e: &[f64], _dx_e: &[f64]) -> f64 {
        f64::INFINITY
    }
}

impl<E: ElementEnergy + ?Sized> ElementEnergy for &E {
    fn num_elements(&self) -> usize {
        (**self).num_elements()
    }
    fn element_dofs(&self, e: usize) -> &[usize] {
        (**self).element_dofs(e)
    }
    fn element_value(&self, e: usize, x_e: &[f64]) -> f64 {
        (**self).element_value(e, x_e)
    }
    fn element_gradient_into(&self, e: usize, x_e: &[f64], grad: &mut [f64]) {
        (**self).element_gradient_into(e, x_e, grad)
    }
    fn element_hessian_into(&self, e: usize, x_e: &[f64], hess: DMatrixViewMut<'_, f64>) {
        (**self).element_hessian_into(e, x_e, hess)
    }
    fn element_value_gradient_hessian_into(
        &self,
        e: usize,
        x_e: &[f64],
        grad: &mut [f64],
        hess: DMatrixViewMut<'_, f64>,
    ) -> f64 {
        (**self).element_value_gradient_hessian_into(e, x_e, grad, hess)
    }
    fn element_max_step(&self, e: usize, x_e: &[f64], dx_e: &[f64]) -> f64 {
        (**self).element_max_step(e, x_e, dx_e)
    }
}

/// The sum of two energies over the same DOFs, itself an [`ElementEnergy`].
///
/// Elements of `first` come first (indices `0..first.num_elements()`), then
/// those of `second`. Nest it for more terms, e.g. stretching + bending +
/// gravity as `EnergySum::new(EnergySum::new(stretching, bending), gravity)`;
/// the pattern of the sum is the union of the terms' patterns.
#[derive(Debug, Clone)]
pub struct EnergySum<A, B> {
    /// The first term.
    pub first: A,
    /// The second term.
    pub second: B,
}

impl<A: ElementEnergy, B: ElementEnergy> EnergySum<A, B> {
    /// Bundles two energies.
    pub fn new(first: A, second: B) -> Self {
        Self { first, second }
    }
}

impl<A: ElementEnergy, B: ElementEnergy> ElementEnergy for EnergySum<A, B> {
    fn num_elements(&self) -> usize {
        self.first.num_elements() + self.second.num_elements()
    }
    fn element_dofs(&self, e: usize) -> &[usize] {
        let n = self.first.num_elements();
        if e < n {
            self.first.element_dofs(e)
        } else {
            self.second.element_dofs(e - n)
        }
    }
    fn element_value(&self, e: usize, x_e: &[f64]) -> f64 {
        let n = self.first.num_elements();
        if e < n {
            self.first.element_value(e, x_e)
        } else {
            self.second.element_value(e - n, x_e)
        }
    }
    fn element_gradient_into(&self, e: usize, x_e: &[f64], grad: &mut [f64]) {
        let n = self.first.num_elements();
        if e < n {
            self.first.element_gradient_into(e, x_e, grad)
        } else {
            self.second.element_gradient_into(e - n, x_e, grad)
        }
    }
    fn element_hessian_into(&self, e: usize, x_e: &[f64], hess: DMatrixViewMut<'_, f64>) {
        let n = self.first.num_elements();
        if e < n {
            self.first.element_hessian_into(e, x_e, hess)
        } else {
            self.second.element_hessian_into(e - n, x_e, hess)
        }
    }
    fn element_value_gradient_hessian_into(
        &self,
        e: usize,
        x_e: &[f64],
        grad: &mut [f64],
        hess: DMatrixViewMut<'_, f64>,
    ) -> f64 {
        let n = self.first.num_elements();
        if e < n {
            self.first
                .element_value_gradient_hessian_into(e, x_e, grad, hess)
        } else {
            self.second
                .element_value_gradient_hessian_into(e - n, x_e, grad, hess)
        }
    }
    fn element_max_step(&self, e: usize, x_e: &[f64], dx_e: &[f64]) -> f64 {
        let n = self.first.num_elements();
        if e < n {
            self.first.element_max_step(e, x_e, dx_e)
        } else {
            self.second.element_max_step(e - n, x_e, dx_e)
        }
    }
}

/// Projection of each element Hessian onto (nearly) positive semi-definite
/// matrices, applied at assembly through a symmetric eigen-decomposition
/// $H_e = U \Lambda U^\top$ of the local block.
///
/// A block whose eigenvalues all reach the floor ($\varepsilon$ for
/// `Clamp`, $0$ for `Abs`) up to rounding, $16\,\varepsilon_{\text{mach}}
/// \max|\lambda|$, is left exactly as it was.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum PsdProjection {
    /// Use the exact element Hessians.
    #[default]
    None,
    /// Replace each eigenvalue $\lambda$ by $\max(\lambda, \varepsilon)$.
    Clamp(f64),
    /// Replace each eigenvalue $\lambda$ by $|\lambda|$.
    Abs,
}

/// Marks a removed DOF in the reduced index map and a dropped local entry in
/// the slot map.
const REMOVED: usize = usize::MAX;
const NO_SLOT: u32 = u32::MAX;

/// The fixed sparsity structure of an energy's Hessian, built once from the
/// elements' DOF stencils.
///
/// ## Reduced system
/// DOFs passed as removed (pinned vertices, for instance) have their rows and
/// columns dropped. The remaining *free* DOFs are numbered `0..num_free()` in
/// increasing order of their global index: [`free_dofs`](Self::free_dofs) maps
/// reduced → global and [`reduced_index`](Self::reduced_index) global →
/// reduced. Gradients stay full length; use [`gather_free`](Self::gather_free)
/// and [`scatter_free`](Self::scatter_free) to move between the two.
///
/// ## Storage
/// Only the **lower triangle** (row ≥ column) of the symmetric reduced
/// Hessian is stored, in faer's CSC form with sorted row indices; that is what
/// [`crate::linear_solver::SparseCholesky`] reads. Every column holds its
/// diagonal entry, even for a DOF that no element touches. Use
/// [`sym_mul_into`](Self::sym_mul_into) for products with the full symmetric
/// matrix.
#[derive(Debug, Clone)]
pub struct HessianPattern {
    num_dofs: usize,
    reduced: Vec<usize>,
    free: Vec<usize>,
    symbolic: SymbolicSparseColMat<usize>,
    diagonal: Vec<usize>,
    /// Prefix sums of element DOF counts `n_e`.
    dof_offsets: Vec<usize>,
    /// Prefix sums of `n_e²` (dense local Hessian sizes).
    hess_offsets: Vec<usize>,
    /// Prefix sums of `n_e (n_e + 1) / 2` (local lower triangles).
    slot_offsets: Vec<usize>,
    /// For each element, the values-array slot of each local lower-triangle
    /// entry `(a, b)`, `a ≥ b`, enumerated column by column; `NO_SLOT` if it
    /// touches a removed DOF.
    slots: Vec<u32>,
    /// For each element, the range `[min, max + 1)` of its slots other than
    /// `NO_SLOT` (`[0, 0)` if it has none), so that a scatter over part of
    /// the values array skips the elements that do not reach it.
    slot_spans: Vec<[u32; 2]>,
}

impl HessianPattern {
    /// Builds the pattern of `energy` over `num_dofs` DOFs, all of them free.
    #[track_caller]
    pub fn new<E: ElementEnergy + ?Sized>(energy: &E, num_dofs: usize) -> Self {
        Self::with_removed_dofs(energy, num_dofs, &[])
    }

    /// Builds the pattern of `energy` over `num_dofs` DOFs with the DOFs in
    /// `removed` (any order, duplicates allowed) dropped from the system.
    ///
    /// # Panics
    /// If an element lists a DOF `≥ num_dofs` or the same DOF twice, or a
    /// removed index is out of range.
    #[track_caller]
    pub fn with_removed_dofs<E: ElementEnergy + ?Sized>(
        energy: &E,
        num_dofs: usize,
        removed: &[usize],
    ) -> Self {
        let num_elements = energy.num_elements();
        let mut reduced = vec![0; num_dofs];
        for &d in removed {
            assert!(
                d < num_dofs,
                "removed DOF {d} out of range (num_dofs {num_dofs})"
            );
            reduced[d] = REMOVED;
        }
        let mut free = Vec::with_capacity(num_dofs);
        for (d, r) in reduced.iter_mut().enumerate() {
            if *r != REMOVED {
                *r = free.len();
                free.push(d);
            }
        }
        let n = free.len();

        let mut dof_offsets = Vec::with_capacity(num_elements + 1);
        let mut hess_offsets = Vec::with_capacity(num_elements + 1);
        let mut slot_offsets = Vec::with_capacity(num_elements + 1);
        let (mut od, mut oh, mut os) = (0usize, 0usize, 0usize);
        dof_offsets.push(0);
        hess_offsets.push(0);
        slot_offsets.push(0);
        for e in 0..num_elements {
            let dofs = energy.element_dofs(e);
            for (a, &d) in dofs.iter().enumerate() {
                assert!(
                    d < num_dofs,
                    "element {e} lists DOF {d} >= num_dofs {num_dofs}"
                );
                assert!(!dofs[..a].contains(&d), "element {e} lists DOF {d} twice");
            }
            let ne = dofs.len();
            od += ne;
            oh += ne * ne;
            os += ne * (ne + 1) / 2;
            dof_offsets.push(od);
            hess_offsets.push(oh);
            slot_offsets.push(os);
        }

        // Free DOF -> elements incidence, in element order (counting sort).
        let mut inc_ptr = vec![0usize; n + 1];
        for e in 0..num_elements {
            for &d in energy.element_dofs(e) {
                if reduced[d] != REMOVED {
                    inc_ptr[reduced[d] + 1] += 1;
                }
            }
        }
        for i in 0..n {
            inc_ptr[i + 1] += inc_ptr[i];
        }
        let mut fill = inc_ptr.clone();
        let mut inc = vec![0usize; inc_ptr[n]];
        for e in 0..num_elements {
            for &d in energy.element_dofs(e) {
                if reduced[d] != REMOVED {
                    inc[fill[reduced[d]]] = e;
                    fill[reduced[d]] += 1;
                }
            }
        }

        // Column c of the lower triangle: every free row r >= c that shares
        // an element with c, plus the diagonal.
        let mut col_ptr = Vec::with_capacity(n + 1);
        col_ptr.push(0usize);
        let mut row_idx = Vec::new();
        let mut marker = vec![REMOVED; n];
        for c in 0..n {
            let start = row_idx.len();
            marker[c] = c;
            row_idx.push(c);
            for &e in &inc[inc_ptr[c]..inc_ptr[c + 1]] {
                for &d in energy.element_dofs(e) {
                    let r = reduced[d];
                    if r != REMOVED && r > c && marker[r] != c {
                        marker[r] = c;
                        row_idx.push(r);
                    }
                }
            }
            row_idx[start..].sort_unstable();
            col_ptr.push(row_idx.len());
        }
        let nnz = row_idx.len();
        assert!(
            nnz < NO_SLOT as usize,
            "Hessian pattern too large: {nnz} entries"
        );
        let diagonal = col_ptr[..n].to_vec();

        let mut slots = vec![NO_SLOT; os];
        for (e, &first_slot) in slot_offsets[..num_elements].iter().enumerate() {
            let dofs = energy.element_dofs(e);
            let ne = dofs.len();
            let mut k = first_slot;
            for b in 0..ne {
                for a in b..ne {
                    let (ra, rb) = (reduced[dofs[a]], reduced[dofs[b]]);
                    if ra != REMOVED && rb != REMOVED {
                        let (row, col) = (ra.max(rb), ra.min(rb));
                        let range = col_ptr[col]..col_ptr[col + 1];
                        let pos = row_idx[range.clone()]
                            .binary_search(&row)
                            .expect("pattern holds every element entry");
                        slots[k] = (range.start + pos) as u32;
                    }
                    k += 1;
                }
            }
        }
        let slot_spans = slot_offsets
            .windows(2)
            .map(|w| {
                let valid = slots[w[0]..w[1]].iter().filter(|&&s| s != NO_SLOT);
                match valid.clone().min().zip(valid.max()) {
                    Some((&lo, &hi)) => [lo, hi + 1],
                    None => [0, 0],
                }
            })
            .collect();

        let symbolic = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        Self {
            num_dofs,
            reduced,
            free,
            symbolic,
            diagonal,
            dof_offsets,
            hess_offsets,
            slot_offsets,
            slots,
            slot_spans,
        }
    }

    /// Number of global DOFs (free and removed).
    pub fn num_dofs(&self) -> usize {
        self.num_dofs
    }

    /// Number of free DOFs: the size of the reduced Hessian.
    pub fn num_free(&self) -> usize {
        self.free.len()
    }

    /// Number of elements the pattern was built from.
    pub fn num_elements(&self) -> usize {
        self.dof_offsets.len() - 1
    }

    /// Number of stored (lower-triangle) entries: the length of a values array.
    pub fn nnz(&self) -> usize {
        self.symbolic.row_idx().len()
    }

    /// Global indices of the free DOFs, in reduced order.
    pub fn free_dofs(&self) -> &[usize] {
        &self.free
    }

    /// Reduced index of global DOF `dof`, or `None` if it was removed.
    pub fn reduced_index(&self, dof: usize) -> Option<usize> {
        let r = self.reduced[dof];
        (r != REMOVED).then_some(r)
    }

    /// The lower-triangle CSC structure of the reduced Hessian.
    pub fn symbolic(&self) -> SymbolicSparseColMatRef<'_, usize> {
        self.symbolic.as_ref()
    }

    /// Positions of the diagonal entries in a values array, by reduced index.
    pub fn diagonal_slots(&self) -> &[usize] {
        &self.diagonal
    }

    /// A zeroed values array for this pattern.
    pub fn new_values(&self) -> Vec<f64> {
        vec![0.0; self.nnz()]
    }

    /// The lower-triangle sparse matrix with the given values, for faer.
    #[track_caller]
    pub fn matrix<'a>(&'a self, values: &'a [f64]) -> SparseColMatRef<'a, usize, f64> {
        SparseColMatRef::new(self.symbolic.as_ref(), values)
    }

    /// Copies the free entries of the full-length `full` into `reduced`.
    #[track_caller]
    pub fn gather_free(&self, full: &[f64], reduced: &mut [f64]) {
        assert_eq!(full.len(), self.num_dofs);
        assert_eq!(reduced.len(), self.num_free());
        for (r, &d) in reduced.iter_mut().zip(&self.free) {
            *r = full[d];
        }
    }

    /// Writes `reduced` into the free entries of `full`; removed entries are
    /// left untouched.
    #[track_caller]
    pub fn scatter_free(&self, reduced: &[f64], full: &mut [f64]) {
        assert_eq!(full.len(), self.num_dofs);
        assert_eq!(reduced.len(), self.num_free());
        for (&r, &d) in reduced.iter().zip(&self.free) {
            full[d] = r;
        }
    }

    /// $y = A x$ for the full symmetric matrix $A$ whose lower triangle is
    /// `values` (reduced vectors). Sequential and deterministic.
    #[track_caller]
    pub fn sym_mul_into(&self, values: &[f64], x: &[f64], y: &mut [f64]) {
        let n = self.num_free();
        assert_eq!(values.len(), self.nnz());
        assert_eq!(x.len(), n);
        assert_eq!(y.len(), n);
        y.fill(0.0);
        let col_ptr = self.symbolic.col_ptr();
        let row_idx = self.symbolic.row_idx();
        for j in 0..n {
            let mut yj = 0.0;
            for k in col_ptr[j]..col_ptr[j + 1] {
                let i = row_idx[k];
                let v = values[k];
                if i == j {
                    yj += v * x[j];
                } else {
                    y[i] += v * x[j];
                    yj += v * x[i];
                }
            }
            y[j] += yj;
        }
    }

    /// The full symmetric reduced matrix as a dense matrix (for tests and
    /// small problems).
    #[track_caller]
    pub fn to_dense(&self, values: &[f64]) -> DMatrix<f64> {
        assert_eq!(values.len(), self.nnz());
        let n = self.num_free();
        let mut m = DMatrix::zeros(n, n);
        let col_ptr = self.symbolic.col_ptr();
        let row_idx = self.symbolic.row_idx();
        for j in 0..n {
            for k in col_ptr[j]..col_ptr[j + 1] {
                m[(row_idx[k], j)] = values[k];
                m[(j, row_idx[k])] = values[k];
            }
        }
        m
    }

    /// Adds the lower triangles of the dense element Hessians of elements
    /// `start..end` (consecutive in `h_buf`) into `values`.
    ///
    /// The values array is cut into one contiguous range per rayon thread;
    /// each thread walks all elements in order and adds the entries that land
    /// in its range. Every entry thus receives its terms in element order,
    /// whatever the number of ranges, so the result is bitwise the same for
    /// any thread count.
    fn scatter_hessians(&self, start: usize, end: usize, h_buf: &[f64], values: &mut [f64]) {
        let parts = rayon::current_num_threads().max(1);
        let chunk = values.len().div_ceil(parts).max(1);
        values
            .par_chunks_mut(chunk)
            .enumerate()
            .for_each(|(i, part)| {
                let lo = i * chunk;
                let hi = lo + part.len();
                let base = self.hess_offsets[start];
                for e in start..end {
                    let [first, last] = self.slot_spans[e];
                    if (last as usize) <= lo || (first as usize) >= hi {
                        continue;
                    }
                    let n = self.dof_offsets[e + 1] - self.dof_offsets[e];
                    let h_off = self.hess_offsets[e] - base;
                    let h_e = &h_buf[h_off..h_off + n * n];
                    let mut slots =
                        self.slots[self.slot_offsets[e]..self.slot_offsets[e + 1]].iter();
                    for b in 0..n {
                        for a in b..n {
                            let s = *slots.next().expect("slot count matches");
                            // NO_SLOT (u32::MAX) lands outside every range.
                            let local = (s as usize).wrapping_sub(lo);
                            if local < part.len() {
                                part[local] += h_e[a + b * n];
                            }
                        }
                    }
                }
            });
    }

    #[track_caller]
    fn check_energy<E: ElementEnergy + ?Sized>(&self, energy: &E, x: &[f64]) {
        assert_eq!(
            energy.num_elements(),
            self.num_elements(),
            "energy and pattern have different element counts"
        );
        assert_eq!(x.len(), self.num_dofs, "x has the wrong length");
    }
}

/// Default cap on the dense element-Hessian buffer: 2²³ doubles (64 MiB).
pub const DEFAULT_HESSIAN_BUFFER: usize = 1 << 23;

/// Elements per sequential leaf of the parallel recursion.
const LEAF: usize = 64;

/// Evaluates energies on a [`HessianPattern`] with reusable buffers.
///
/// Holds per-element buffers for local coordinates and gradients (all
/// elements) and for dense local Hessians (as many elements at a time as fit
/// in the Hessian buffer cap; batches are processed in element order, so the
/// cap does not change results). Buffers are allocated in [`new`](Self::new)
/// and reused by every call.
#[derive(Debug, Clone)]
pub struct Assembler {
    pattern: HessianPattern,
    x_buf: Vec<f64>,
    g_buf: Vec<f64>,
    h_buf: Vec<f64>,
}

impl Assembler {
    /// An assembler with the default Hessian buffer cap
    /// ([`DEFAULT_HESSIAN_BUFFER`]).
    pub fn new(pattern: HessianPattern) -> Self {
        Self::with_hessian_buffer(pattern, DEFAULT_HESSIAN_BUFFER)
    }

    /// An assembler whose dense element-Hessian buffer holds at most
    /// `max_entries` doubles (but always at least one element).
    pub fn with_hessian_buffer(pattern: HessianPattern, max_entries: usize) -> Self {
        let total = *pattern.dof_offsets.last().unwrap_or(&0);
        let h_len = batches(&pattern.hess_offsets, max_entries)
            .map(|(s, e)| pattern.hess_offsets[e] - pattern.hess_offsets[s])
            .max()
            .unwrap_or(0);
        Self {
            x_buf: vec![0.0; total],
            g_buf: vec![0.0; total],
            h_buf: vec![0.0; h_len],
            pattern,
        }
    }

    /// The pattern this assembler fills.
    pub fn pattern(&self) -> &HessianPattern {
        &self.pattern
    }

    /// Takes the pattern back.
    pub fn into_pattern(self) -> HessianPattern {
        self.pattern
    }

    /// Total energy $\sum_e E_e$ at `x` (full length); `+∞` if any element is
    /// infeasible.
    #[track_caller]
    pub fn value<E: ElementEnergy + ?Sized>(&mut self, energy: &E, x: &[f64]) -> f64 {
        self.pattern.check_energy(energy, x);
        let offsets = &self.pattern.dof_offsets;
        let ne = offsets.len() - 1;
        let f = |e: usize, [x_e]: [&mut [f64]; 1]| {
            gather(energy.element_dofs(e), x, x_e);
            energy.element_value(e, x_e)
        };
        par_for(0, ne, [Pieces::new(offsets, &mut self.x_buf)], &f, sum)
    }

    /// Full-length gradient at `x` into `grad` (removed DOFs included: their
    /// entries are the reaction forces).
    #[track_caller]
    pub fn gradient_into<E: ElementEnergy + ?Sized>(
        &mut self,
        energy: &E,
        x: &[f64],
        grad: &mut [f64],
    ) {
        self.pattern.check_energy(energy, x);
        assert_eq!(grad.len(), x.len());
        let offsets = &self.pattern.dof_offsets;
        let ne = offsets.len() - 1;
        let f = |e: usize, [x_e, g_e]: [&mut [f64]; 2]| {
            gather(energy.element_dofs(e), x, x_e);
            g_e.fill(0.0);
            energy.element_gradient_into(e, x_e, g_e);
            0.0
        };
        par_for(
            0,
            ne,
            [
                Pieces::new(offsets, &mut self.x_buf),
                Pieces::new(offsets, &mut self.g_buf),
            ],
            &f,
            ignore,
        );
        grad.fill(0.0);
        for e in 0..ne {
            let g_e = &self.g_buf[offsets[e]..offsets[e + 1]];
            for (&d, &g) in energy.element_dofs(e).iter().zip(g_e) {
                grad[d] += g;
            }
        }
    }

    /// Lower-triangle values of the reduced Hessian at `x` into `values`
    /// (length [`HessianPattern::nnz`]), each element block projected as
    /// `projection` says.
    #[track_caller]
    pub fn hessian_into<E: ElementEnergy + ?Sized>(
        &mut self,
        energy: &E,
        x: &[f64],
        projection: PsdProjection,
        values: &mut [f64],
    ) {
        self.pattern.check_energy(energy, x);
        let p = &self.pattern;
        assert_eq!(values.len(), p.nnz());
        values.fill(0.0);
        let cap = self.h_buf.len();
        for (start, end) in batches(&p.hess_offsets, cap) {
            let x_buf = &mut self.x_buf[p.dof_offsets[start]..p.dof_offsets[end]];
            let h_buf = &mut self.h_buf[..p.hess_offsets[end] - p.hess_offsets[start]];
            let f = |e: usize, [x_e, h_e]: [&mut [f64]; 2]| {
                gather(energy.element_dofs(e), x, x_e);
                let n = x_e.len();
                h_e.fill(0.0);
                energy.element_hessian_into(e, x_e, DMatrixViewMut::from_slice(h_e, n, n));
                project(h_e, n, projection);
                0.0
            };
            let bufs = [
                Pieces::new(&p.dof_offsets, x_buf),
                Pieces::new(&p.hess_offsets, h_buf),
            ];
            par_for(start, end, bufs, &f, ignore);
            p.scatter_hessians(start, end, &self.h_buf, values);
        }
    }

    /// Energy, full-length gradient and reduced Hessian values at `x` in
    /// one pass over the elements ([`ElementEnergy::element_value_gradient_hessian_into`]):
    /// returns what [`value`](Self::value) returns and writes what
    /// [`gradient_into`](Self::gradient_into) and
    /// [`hessian_into`](Self::hessian_into) write, up to round-off (the
    /// energy is summed per Hessian batch). Deterministic like them.
    #[track_caller]
    pub fn value_gradient_hessian_into<E: ElementEnergy + ?Sized>(
        &mut self,
        energy: &E,
        x: &[f64],
        projection: PsdProjection,
        grad: &mut [f64],
        values: &mut [f64],
    ) -> f64 {
        self.pattern.check_energy(energy, x);
        let p = &self.pattern;
        assert_eq!(grad.len(), x.len());
        assert_eq!(values.len(), p.nnz());
        values.fill(0.0);
        let cap = self.h_buf.len();
        let mut energy_sum = 0.0;
        for (start, end) in batches(&p.hess_offsets, cap) {
            let range = p.dof_offsets[start]..p.dof_offsets[end];
            let x_buf = &mut self.x_buf[range.clone()];
            let g_buf = &mut self.g_buf[range];
            let h_buf = &mut self.h_buf[..p.hess_offsets[end] - p.hess_offsets[start]];
            let f = |e: usize, [x_e, g_e, h_e]: [&mut [f64]; 3]| {
                gather(energy.element_dofs(e), x, x_e);
                let n = x_e.len();
                g_e.fill(0.0);
                h_e.fill(0.0);
                let hess = DMatrixViewMut::from_slice(h_e, n, n);
                let v = energy.element_value_gradient_hessian_into(e, x_e, g_e, hess);
                project(h_e, n, projection);
                v
            };
            let bufs = [
                Pieces::new(&p.dof_offsets, x_buf),
                Pieces::new(&p.dof_offsets, g_buf),
                Pieces::new(&p.hess_offsets, h_buf),
            ];
            energy_sum += par_for(start, end, bufs, &f, sum);
            p.scatter_hessians(start, end, &self.h_buf, values);
        }
        grad.fill(0.0);
        let offsets = &p.dof_offsets;
        for e in 0..offsets.len() - 1 {
            let g_e = &self.g_buf[offsets[e]..offsets[e + 1]];
            for (&d, &g) in energy.element_dofs(e).iter().zip(g_e) {
                grad[d] += g;
            }
        }
        energy_sum
    }

    /// Largest feasible step along `dx` from `x` (both full length): the
    /// minimum of the elements' [`ElementEnergy::element_max_step`].
    #[track_caller]
    pub fn max_step<E: ElementEnergy + ?Sized>(
        &mut self,
        energy: &E,
        x: &[f64],
        dx: &[f64],
    ) -> f64 {
        self.pattern.check_energy(energy, x);
        assert_eq!(dx.len(), x.len());
        let offsets = &self.pattern.dof_offsets;
        let ne = offsets.len() - 1;
        if ne == 0 {
            return f64::INFINITY;
        }
        let f = |e: usize, [x_e, dx_e]: [&mut [f64]; 2]| {
            let dofs = energy.element_dofs(e);
            gather(dofs, x, x_e);
            gather(dofs, dx, dx_e);
            energy.element_max_step(e, x_e, dx_e)
        };
        let bufs = [
            Pieces::new(offsets, &mut self.x_buf),
            Pieces::new(offsets, &mut self.g_buf),
        ];
        par_for(0, ne, bufs, &f, f64::min)
    }
}

/// Energy at `x` without a pattern (allocates its buffers; for tests and
/// one-off evaluations). Same summation order as [`Assembler::value`].
pub fn assemble_value<E: ElementEnergy + ?Sized>(energy: &E, x: &[f64]) -> f64 {
    let offsets = dof_offsets(energy);
    let mut x_buf = vec![0.0; *offsets.last().unwrap_or(&0)];
    let f = |e: usize, [x_e]: [&mut [f64]; 1]| {
        gather(energy.element_dofs(e), x, x_e);
        energy.element_value(e, x_e)
    };
    par_for(
        0,
        offsets.len() - 1,
        [Pieces::new(&offsets, &mut x_buf)],
        &f,
        sum,
    )
}

/// Full-length gradient at `x` without a pattern (allocates; for tests and
/// one-off evaluations). Same summation order as [`Assembler::gradient_into`].
pub fn assemble_gradient<E: ElementEnergy + ?Sized>(energy: &E, x: &[f64]) -> Vec<f64> {
    let offsets = dof_offsets(energy);
    let total = *offsets.last().unwrap_or(&0);
    let (mut x_buf, mut g_buf) = (vec![0.0; total], vec![0.0; total]);
    let ne = offsets.len() - 1;
    let f = |e: usize, [x_e, g_e]: [&mut [f64]; 2]| {
        gather(energy.element_dofs(e), x, x_e);
        energy.element_gradient_into(e, x_e, g_e);
        0.0
    };
    let bufs = [
        Pieces::new(&offsets, &mut x_buf),
        Pieces::new(&offsets, &mut g_buf),
    ];
    par_for(0, ne, bufs, &f, ignore);
    let mut grad = vec![0.0; x.len()];
    for e in 0..ne {
        for (&d, &g) in energy
            .element_dofs(e)
            .iter()
            .zip(&g_buf[offsets[e]..offsets[e + 1]])
        {
            grad[d] += g;
        }
    }
    grad
}

fn dof_offsets<E: ElementEnergy + ?Sized>(energy: &E) -> Vec<usize> {
    let mut offsets = Vec::with_capacity(energy.num_elements() + 1);
    offsets.push(0);
    let mut o = 0;
    for e in 0..energy.num_elements() {
        o += energy.element_dofs(e).len();
        offsets.push(o);
    }
    offsets
}

#[inline]
fn gather(dofs: &[usize], x: &[f64], x_e: &mut [f64]) {
    debug_assert_eq!(dofs.len(), x_e.len());
    for (xi, &d) in x_e.iter_mut().zip(dofs) {
        *xi = x[d];
    }
}

/// Consecutive element ranges whose dense Hessians fit in `cap` doubles (at
/// least one element each).
fn batches(hess_offsets: &[usize], cap: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
    let ne = hess_offsets.len() - 1;
    let mut start = 0;
    std::iter::from_fn(move || {
        if start >= ne {
            return None;
        }
        let mut end = start + 1;
        while end < ne && hess_offsets[end + 1] - hess_offsets[start] <= cap {
            end += 1;
        }
        let range = (start, end);
        start = end;
        Some(range)
    })
}

/// Per-element pieces of one buffer: element `e`'s piece has length
/// `offsets[e + 1] - offsets[e]`, and the pieces of consecutive elements
/// follow each other from the start of `buf`.
struct Pieces<'a> {
    offsets: &'a [usize],
    buf: &'a mut [f64],
}

impl<'a> Pieces<'a> {
    fn new(offsets: &'a [usize], buf: &'a mut [f64]) -> Self {
        Self { offsets, buf }
    }

    /// The pieces of elements `start..mid` and those after.
    fn split(self, start: usize, mid: usize) -> (Self, Self) {
        let (a, b) = self
            .buf
            .split_at_mut(self.offsets[mid] - self.offsets[start]);
        (Self::new(self.offsets, a), Self::new(self.offsets, b))
    }

    /// Removes and returns the first piece, element `e`'s.
    fn take_front(&mut self, e: usize) -> &'a mut [f64] {
        let (piece, rest) =
            std::mem::take(&mut self.buf).split_at_mut(self.offsets[e + 1] - self.offsets[e]);
        self.buf = rest;
        piece
    }
}

/// Calls `f(e, pieces_e)` for `e` in `start..end` in parallel, handing each
/// element its disjoint piece of every buffer in `bufs` (whose first piece
/// is element `start`'s), and reduces the returned numbers with `combine`.
/// The recursion splits at fixed midpoints into leaves of [`LEAF`]
/// elements, so the reduction tree depends only on the range and the result
/// is the same for any number of threads.
fn par_for<const K: usize, F>(
    start: usize,
    end: usize,
    bufs: [Pieces<'_>; K],
    f: &F,
    combine: fn(f64, f64) -> f64,
) -> f64
where
    F: Fn(usize, [&mut [f64]; K]) -> f64 + Sync,
{
    if end - start <= LEAF {
        let mut bufs = bufs;
        let mut acc: Option<f64> = None;
        for e in start..end {
            let v = f(e, std::array::from_fn(|i| bufs[i].take_front(e)));
            acc = Some(acc.map_or(v, |a| combine(a, v)));
        }
        acc.unwrap_or(0.0)
    } else {
        let mid = start + (end - start) / 2;
        let mut halves = bufs.map(|p| {
            let (a, b) = p.split(start, mid);
            (Some(a), Some(b))
        });
        let first: [Pieces<'_>; K] =
            std::array::from_fn(|i| halves[i].0.take().expect("split once"));
        let second: [Pieces<'_>; K] =
            std::array::from_fn(|i| halves[i].1.take().expect("split once"));
        let (a, b) = rayon::join(
            || par_for(start, mid, first, f, combine),
            || par_for(mid, end, second, f, combine),
        );
        combine(a, b)
    }
}

fn sum(a: f64, b: f64) -> f64 {
    a + b
}

fn ignore(_: f64, _: f64) -> f64 {
    0.0
}

/// Per-thread workspace of the eigen-decomposition, grown on demand so that
/// projecting an element allocates nothing once warm.
#[derive(Default)]
struct PsdScratch {
    dim: usize,
    eigenvalues: Vec<f64>,
    eigenvectors: Vec<f64>,
    stack: Option<MemBuffer>,
}

thread_local! {
    static PSD_SCRATCH: RefCell<PsdScratch> = RefCell::new(PsdScratch::default());
}

/// Projects the dense symmetric `n × n` column-major block `h` in place.
/// Non-finite blocks are left alone so the caller's finiteness check sees them.
fn project(h: &mut [f64], n: usize, projection: PsdProjection) {
    let floor = match projection {
        PsdProjection::None => return,
        PsdProjection::Clamp(eps) => eps,
        PsdProjection::Abs => 0.0,
    };
    if n == 0 || h.iter().any(|v| !v.is_finite()) {
        return;
    }
    PSD_SCRATCH.with(|cell| {
        let mut guard = cell.borrow_mut();
        let s = &mut *guard;
        if s.dim < n || s.stack.is_none() {
            s.dim = s.dim.max(n);
            s.eigenvalues = vec![0.0; s.dim];
            s.eigenvectors = vec![0.0; s.dim * s.dim];
            s.stack = Some(MemBuffer::new(self_adjoint_evd_scratch::<f64>(
                s.dim,
                ComputeEigenvectors::Yes,
                Par::Seq,
                Default::default(),
            )));
        }
        let lambda = &mut s.eigenvalues[..n];
        let u = &mut s.eigenvectors[..n * n];
        let stack = s.stack.as_mut().expect("allocated above");
        let result = self_adjoint_evd(
            MatRef::from_column_major_slice(h, n, n),
            DiagMut::from_slice_mut(lambda),
            Some(MatMut::from_column_major_slice_mut(u, n, n)),
            Par::Seq,
            MemStack::new(stack),
            Default::default(),
        );
        if result.is_err() {
            return;
        }
        // Blocks already at or above the floor up to rounding keep their
        // exact entries (a PSD block with a zero eigenvalue computed as -1e-16
        // must not be rebuilt from its eigenvectors).
        let noise = 16.0 * f64::EPSILON * lambda.iter().fold(0.0f64, |m, l| m.max(l.abs()));
        if lambda.iter().all(|&l| l >= floor - noise) {
            return;
        }
        for l in lambda.iter_mut() {
            *l = match projection {
                PsdProjection::Clamp(_) => l.max(floor),
                _ => l.abs(),
            };
        }
        for j in 0..n {
            for i in j..n {
                let mut v = 0.0;
                for k in 0..n {
                    v += u[i + k * n] * lambda[k] * u[j + k * n];
                }
                h[i + j * n] = v;
                h[j + i * n] = v;
            }
        }
    });
}
