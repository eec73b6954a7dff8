//! Tests of the `linear_solver` module.

use faer::sparse::SymbolicSparseColMat;
use geom_common::Error;
use geom_common::assembly::{Assembler, HessianPattern, PsdProjection};
use geom_common::linear_solver::{ShiftOptions, ShiftWeights, SparseCholesky};
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use super::assembly::{Profile, spring_system};

/// Hessian values of a spring system at its start state.
fn system(profile: Profile, anchor: f64, seed: u64) -> (HessianPattern, Vec<f64>) {
    let (energy, x) = spring_system(40, 100, profile, anchor, seed);
    let pattern = HessianPattern::new(&energy, x.len());
    let mut values = pattern.new_values();
    Assembler::new(pattern.clone()).hessian_into(&energy, &x, PsdProjection::None, &mut values);
    (pattern, values)
}

fn random_rhs(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// $\|A x - b\| / (\|A\|_F \|x\| + \|b\|)$: a backward-error measure that a
/// stable Cholesky solve keeps near machine precision whatever the
/// conditioning.
fn backward_error(a: &DMatrix<f64>, x: &[f64], b: &[f64]) -> f64 {
    let (x, b) = (DVector::from_column_slice(x), DVector::from_column_slice(b));
    (a * &x - &b).norm() / (a.norm() * x.norm() + b.norm())
}

#[test]
fn solves_spd_system_to_small_residual() {
    // Quartic springs have PSD Hessians; anchors make the sum definite.
    let (pattern, values) = system(Profile::Quartic, 1.0, 1);
    let mut chol = SparseCholesky::from_pattern(&pattern).unwrap();
    assert_eq!(chol.dim(), pattern.num_free());
    chol.factor(&values).unwrap();
    assert!(chol.is_factored());
    let b = random_rhs(chol.dim(), 2);
    let mut x = b.clone();
    chol.solve_in_place(&mut x);
    let mut ax = vec![0.0; x.len()];
    pattern.sym_mul_into(&values, &x, &mut ax);
    let residual = ax
        .iter()
        .zip(&b)
        .map(|(p, q)| (p - q).powi(2))
        .sum::<f64>()
        .sqrt();
    let b_norm = b.iter().map(|v| v * v).sum::<f64>().sqrt();
    // The condition number here is O(1e3), so ε·κ ≈ 1e-13.
    assert!(
        residual <= 1e-12 * b_norm,
        "relative residual {:e}",
        residual / b_norm
    );
}

#[test]
fn symbolic_analysis_is_reused_for_new_values() {
    let (pattern, v1) = system(Profile::Quartic, 1.0, 3);
    // Same pattern, other values: a different anchor weight.
    let (_, v2) = system(Profile::Quartic, 7.0, 3);
    assert_ne!(v1, v2);
    let mut chol = SparseCholesky::from_pattern(&pattern).unwrap();
    for values in [&v1, &v2, &v1] {
        chol.factor(values).unwrap();
        let b = random_rhs(chol.dim(), 4);
        let mut x = b.clone();
        chol.solve_in_place(&mut x);
        assert!(backward_error(&pattern.to_dense(values), &x, &b) < 1e-15);
    }
}

#[test]
fn indefinite_matrix_is_rejected() {
    // Compressed springs with weak anchors: an indefinite Hessian.
    let (pattern, values) = system(Profile::Hookean { rest: 3.0 }, 0.01, 5);
    let eig = SymmetricEigen::new(pattern.to_dense(&values)).eigenvalues;
    assert!(eig.min() < 0.0);
    let mut chol = SparseCholesky::from_pattern(&pattern).unwrap();
    match chol.factor(&values) {
        Err(Error::NotPositiveDefinite { pivot }) => assert!(pivot < chol.dim()),
        other => panic!("expected NotPositiveDefinite, got {other:?}"),
    }
    assert!(!chol.is_factored());
}

#[test]
fn shift_fallback_factors_indefinite_matrix_and_reports_shift() {
    let (pattern, values) = system(Profile::Hookean { rest: 3.0 }, 0.01, 5);
    let dense = pattern.to_dense(&values);
    let lambda_min = SymmetricEigen::new(dense.clone()).eigenvalues.min();
    let mut chol = SparseCholesky::from_pattern(&pattern).unwrap();
    let options = ShiftOptions::default();

    // Caller-given unit weights: the shift is a multiple of the identity, so
    // success needs λ_min + τ > 0, and the previous τ (if any) must have
    // failed, i.e. λ_min + τ/g ≤ 0 up to factorisation rounding.
    let ones = vec![1.0; chol.dim()];
    let out = chol
        .factor_with_shift(&values, ShiftWeights::Given(&ones), &options)
        .unwrap();
    assert!(out.shift > 0.0 && out.factorisations >= 2);
    assert!(lambda_min + out.shift > 0.0);
    if out.shift > options.initial {
        assert!(lambda_min + out.shift / options.growth < 1e-10);
    }
    let shifted = &dense + DMatrix::identity(chol.dim(), chol.dim()) * out.shift;
    let b = random_rhs(chol.dim(), 6);
    let mut x = b.clone();
    chol.solve_in_place(&mut x);
    assert!(backward_error(&shifted, &x, &b) < 1e-14);

    // Default weights |diag H| (floored): the matrix solved is H + τ D.
    let out = chol
        .factor_with_shift(&values, ShiftWeights::AbsDiagonal, &options)
        .unwrap();
    assert!(out.shift > 0.0);
    let d = DMatrix::from_diagonal(&dense.diagonal().map(f64::abs));
    let mut x = b.clone();
    chol.solve_in_place(&mut x);
    assert!(backward_error(&(&dense + d * out.shift), &x, &b) < 1e-14);

    // An SPD matrix needs no shift.
    let (spd_pattern, spd) = system(Profile::Quartic, 1.0, 1);
    let mut chol = SparseCholesky::from_pattern(&spd_pattern).unwrap();
    let out = chol
        .factor_with_shift(&spd, ShiftWeights::AbsDiagonal, &options)
        .unwrap();
    assert_eq!((out.shift, out.factorisations), (0.0, 1));
}

#[test]
fn shift_fallback_reports_exhaustion() {
    let (pattern, values) = system(Profile::Hookean { rest: 3.0 }, 0.01, 5);
    let mut chol = SparseCholesky::from_pattern(&pattern).unwrap();
    let options = ShiftOptions {
        initial: 1e-12,
        growth: 10.0,
        max_attempts: 2,
    };
    match chol.factor_with_shift(&values, ShiftWeights::AbsDiagonal, &options) {
        Err(Error::ShiftFallbackFailed {
            attempts,
            last_shift,
        }) => {
            assert_eq!(attempts, 2);
            assert!((last_shift - 1e-11).abs() < 1e-24);
        }
        other => panic!("expected ShiftFallbackFailed, got {other:?}"),
    }
    assert!(!chol.is_factored());
}

#[test]
fn missing_diagonal_is_a_symbolic_error() {
    // 2×2 lower triangle holding only the (1, 0) entry.
    let s = SymbolicSparseColMat::<usize>::new_checked(2, 2, vec![0, 1, 1], None, vec![1]);
    assert!(matches!(
        SparseCholesky::new(s.as_ref()),
        Err(Error::Symbolic(_))
    ));
}

/// A symmetric matrix on the `m³` grid with the 27-point stencil (`m = 1`:
/// a 1×1 matrix; a thin grid: a banded one), stored with **both** triangles
/// (the upper one must be ignored), diagonally dominant with random entries.
fn grid_matrix(m: usize, layers: usize, seed: u64) -> (SymbolicSparseColMat<usize>, Vec<f64>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let index = |x: usize, y: usize, z: usize| (z * m + y) * m + x;
    let n = m * m * layers;
    let mut entries = std::collections::BTreeMap::new();
    for z in 0..layers {
        for y in 0..m {
            for x in 0..m {
                let i = index(x, y, z);
                for (dx, dy, dz) in stencil_offsets() {
                    let (u, v, w) = (x as i64 + dx, y as i64 + dy, z as i64 + dz);
                    if u < 0
                        || v < 0
                        || w < 0
                        || u >= m as i64
                        || v >= m as i64
                        || w >= layers as i64
                    {
                        continue;
                    }
                    let j = index(u as usize, v as usize, w as usize);
                    if j < i {
                        let value = -1.0 + 0.2 * rng.random_range(-1.0..1.0);
                        entries.insert((i, j), value);
                        entries.insert((j, i), value);
                    }
                }
                entries.insert((i, i), 30.0 + rng.random_range(0.0..1.0));
            }
        }
    }
    let mut col_ptr = vec![0; n + 1];
    let mut row_idx = Vec::new();
    let mut values = Vec::new();
    for (&(i, j), &v) in &entries {
        // BTreeMap order is by (i, j); store column i, row j.
        col_ptr[i + 1] += 1;
        row_idx.push(j);
        values.push(v);
    }
    for c in 0..n {
        col_ptr[c + 1] += col_ptr[c];
    }
    (
        SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx),
        values,
    )
}

fn stencil_offsets() -> Vec<(i64, i64, i64)> {
    let mut offsets = Vec::new();
    for dz in -1..=1 {
        for dy in -1..=1 {
            for dx in -1..=1 {
                if (dx, dy, dz) != (0, 0, 0) {
                    offsets.push((dx, dy, dz));
                }
            }
        }
    }
    offsets
}

#[test]
fn factors_in_the_fill_reducing_order_on_thin_and_thick_grids() {
    // The matrix is permuted to the AMD order once, at the symbolic analysis,
    // and faer factors it in the simplicial (small, banded) or supernodal
    // (3D grid) form: every case solves to a backward error near machine
    // precision (1e-14), with the upper triangle of the storage ignored
    // (its entries differ from the lower ones here: they are doubled).
    for (m, layers) in [(1, 1), (2, 1), (30, 1), (12, 12)] {
        let (structure, mut values) = grid_matrix(m, layers, 9);
        let n = structure.nrows();
        let mut dense = DMatrix::zeros(n, n);
        for c in 0..n {
            let range = structure.col_ptr()[c]..structure.col_ptr()[c + 1];
            for k in range {
                let r = structure.row_idx()[k];
                if r >= c {
                    dense[(r, c)] = values[k];
                    dense[(c, r)] = values[k];
                } else {
                    values[k] *= 2.0;
                }
            }
        }
        let mut chol = SparseCholesky::new(structure.as_ref()).unwrap();
        for round in 0..2 {
            chol.factor(&values).unwrap();
            let b = random_rhs(n, 10 + round);
            let mut x = b.clone();
            chol.solve_in_place(&mut x);
            let error = backward_error(&dense, &x, &b);
            assert!(error < 1e-14, "{m}×{m}×{layers}: {error:e}");
        }
    }
}
