//! Tests of the `two_level` and `coarsening` modules and of Newton's
//! `NewtonSolve::TwoLevel`.
//!
//! The fixture is a jittered cubic block of points joined by linear axial
//! springs to their nearest neighbours, clamped on the face `x < 0.5`: its
//! reduced stiffness matrix is symmetric positive definite, sparse and
//! ill-conditioned like an elastic body's.

use std::collections::BTreeSet;

use geom_common::Error;
use geom_common::assembly::{Assembler, ElementEnergy, EnergySum, HessianPattern, PsdProjection};
use geom_common::coarsening::{grid_subsample, linear_prolongation};
use geom_common::conjugate_gradient::{
    CgOutcome, CgStart, CgStop, ConjugateGradient, PreconditionedOperator,
};
use geom_common::neighborhood::Neighborhoods;
use geom_common::newton::{
    Convergence, EnergyObjective, Newton, NewtonOptions, NewtonSolve, Objective,
};
use geom_common::testing::with_threads;
use geom_common::two_level::{Prolongation, TwoLevel, TwoLevelOptions};
use nalgebra::{DMatrix, DMatrixViewMut, Matrix3, SymmetricEigen, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

// ---------------------------------------------------------------------------
// Fixtures
// ---------------------------------------------------------------------------

/// Points `(i, j, k)` of an `n × n × n` block with spacing 1 (index
/// `(i n + j) n + k`), each coordinate moved by a uniform offset in
/// `±jitter` (seeded).
fn jittered_block(n: usize, jitter: f64, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut points = Vec::with_capacity(n * n * n);
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let mut p = Vector3::new(i as f64, j as f64, k as f64);
                if jitter > 0.0 {
                    p += Vector3::from_fn(|_, _| rng.random_range(-jitter..jitter));
                }
                points.push(p);
            }
        }
    }
    points
}

/// Linear axial springs $\tfrac12 k\,((x_i - x_j - (X_i - X_j))\cdot n)^2$,
/// $n$ the unit rest direction, between every point and its `neighbours`
/// nearest ones (each pair once).
#[derive(Debug, Clone)]
struct AxialSprings {
    dofs: Vec<[usize; 6]>,
    rest: Vec<Vector3<f64>>,
    directions: Vec<Vector3<f64>>,
    stiffness: f64,
}

impl AxialSprings {
    fn new(points: &[Vector3<f64>], neighbours: usize, stiffness: f64) -> Self {
        let neighbourhoods = Neighborhoods::k_nearest(points, neighbours).unwrap();
        let pairs: BTreeSet<(usize, usize)> = (0..points.len())
            .flat_map(|i| {
                neighbourhoods
                    .neighbours(i)
                    .iter()
                    .map(move |&j| (i.min(j), i.max(j)))
            })
            .collect();
        let mut springs = Self {
            dofs: Vec::new(),
            rest: Vec::new(),
            directions: Vec::new(),
            stiffness,
        };
        for (i, j) in pairs {
            let rest = points[i] - points[j];
            springs
                .dofs
                .push([3 * i, 3 * i + 1, 3 * i + 2, 3 * j, 3 * j + 1, 3 * j + 2]);
            springs.directions.push(rest.normalize());
            springs.rest.push(rest);
        }
        springs
    }

    /// The stretch $(x_i - x_j - (X_i - X_j))\cdot n$ of spring `e`.
    fn stretch(&self, e: usize, x_e: &[f64]) -> f64 {
        let d = Vector3::new(x_e[0] - x_e[3], x_e[1] - x_e[4], x_e[2] - x_e[5]);
        (d - self.rest[e]).dot(&self.directions[e])
    }
}

impl ElementEnergy for AxialSprings {
    fn num_elements(&self) -> usize {
        self.dofs.len()
    }
    fn element_dofs(&self, e: usize) -> &[usize] {
        &self.dofs[e]
    }
    fn element_value(&self, e: usize, x_e: &[f64]) -> f64 {
        0.5 * self.stiffness * self.stretch(e, x_e).powi(2)
    }
    fn element_gradient_into(&self, e: usize, x_e: &[f64], grad: &mut [f64]) {
        let g = self.directions[e] * (self.stiffness * self.stretch(e, x_e));
        for c in 0..3 {
            grad[c] = g[c];
            grad[c + 3] = -g[c];
        }
    }
    fn element_hessian_into(&self, e: usize, _x_e: &[f64], mut hess: DMatrixViewMut<'_, f64>) {
        let n = self.directions[e];
        let block = n * n.transpose() * self.stiffness;
        for a in 0..3 {
            for b in 0..3 {
                hess[(a, b)] = block[(a, b)];
                hess[(a + 3, b + 3)] = block[(a, b)];
                hess[(a, b + 3)] = -block[(a, b)];
                hess[(a + 3, b)] = -block[(a, b)];
            }
        }
    }
}

/// Per point, $\tfrac14 c\,\|x_i - X_i\|^4 - f\cdot(x_i - X_i)$: a convex
/// stiffening term and a uniform load.
#[derive(Debug, Clone)]
struct QuarticAndLoad {
    dofs: Vec<[usize; 3]>,
    rest: Vec<Vector3<f64>>,
    coefficient: f64,
    load: Vector3<f64>,
}

impl QuarticAndLoad {
    fn displacement(&self, e: usize, x_e: &[f64]) -> Vector3<f64> {
        Vector3::new(x_e[0], x_e[1], x_e[2]) - self.rest[e]
    }
}

impl ElementEnergy for QuarticAndLoad {
    fn num_elements(&self) -> usize {
        self.dofs.len()
    }
    fn element_dofs(&self, e: usize) -> &[usize] {
        &self.dofs[e]
    }
    fn element_value(&self, e: usize, x_e: &[f64]) -> f64 {
        let u = self.displacement(e, x_e);
        0.25 * self.coefficient * u.norm_squared().powi(2) - self.load.dot(&u)
    }
    fn element_gradient_into(&self, e: usize, x_e: &[f64], grad: &mut [f64]) {
        let u = self.displacement(e, x_e);
        let g = u * (self.coefficient * u.norm_squared()) - self.load;
        grad.copy_from_slice(g.as_slice());
    }
    fn element_hessian_into(&self, e: usize, x_e: &[f64], mut hess: DMatrixViewMut<'_, f64>) {
        let u = self.displacement(e, x_e);
        let h =
            (Matrix3::identity() * u.norm_squared() + u * u.transpose() * 2.0) * self.coefficient;
        for a in 0..3 {
            for b in 0..3 {
                hess[(a, b)] = h[(a, b)];
            }
        }
    }
}

/// All three DOFs of every point with `x < 0.5` (the clamped face).
fn clamped_dofs(points: &[Vector3<f64>]) -> Vec<usize> {
    points
        .iter()
        .enumerate()
        .filter(|(_, p)| p.x < 0.5)
        .flat_map(|(i, _)| [3 * i, 3 * i + 1, 3 * i + 2])
        .collect()
}

fn flat(points: &[Vector3<f64>]) -> Vec<f64> {
    points.iter().flat_map(|p| [p.x, p.y, p.z]).collect()
}

/// The spring block: points, energy, pattern with the clamped face removed,
/// the stiffness values at rest and the prolongation of a `cell = 2` grid
/// subsample with `k = 8`.
struct Block {
    points: Vec<Vector3<f64>>,
    springs: AxialSprings,
    pattern: HessianPattern,
    values: Vec<f64>,
    prolongation: Prolongation,
}

/// Nearest neighbours per point of the springs: enough bars for a rigid
/// framework (a generic 3D framework needs about 3 per point).
const NEIGHBOURS: usize = 10;

fn block(n: usize, seed: u64) -> Block {
    block_with_removed(n, seed, clamped_dofs)
}

/// [`block`] with the DOFs `removed(points)` removed instead of the clamped
/// face's.
fn block_with_removed(
    n: usize,
    seed: u64,
    removed: impl Fn(&[Vector3<f64>]) -> Vec<usize>,
) -> Block {
    let points = jittered_block(n, 0.2, seed);
    let springs = AxialSprings::new(&points, NEIGHBOURS, 1.0);
    let pattern = HessianPattern::with_removed_dofs(&springs, 3 * points.len(), &removed(&points));
    let mut values = pattern.new_values();
    Assembler::new(pattern.clone()).hessian_into(
        &springs,
        &flat(&points),
        PsdProjection::None,
        &mut values,
    );
    let coarse = grid_subsample(&points, 2.0).unwrap();
    let prolongation = linear_prolongation(&points, &coarse, 8).unwrap();
    Block {
        points,
        springs,
        pattern,
        values,
        prolongation,
    }
}

impl Block {
    /// The block with its stiffness values perturbed by uniform values in
    /// ±0.1 (seeded) and its diagonal raised by 10, more than any row's sum
    /// of perturbations, so it stays positive definite. The springs' 3×3
    /// blocks are symmetric; these are not, which exposes a block used
    /// transposed.
    fn with_unsymmetric_blocks(mut self, seed: u64) -> Self {
        let mut rng = Pcg64::seed_from_u64(seed);
        for v in &mut self.values {
            *v += rng.random_range(-0.1..0.1);
        }
        for &slot in self.pattern.diagonal_slots() {
            self.values[slot] += 10.0;
        }
        self
    }

    /// The two-level preconditioner of the block, updated with its values.
    fn two_level(&self) -> TwoLevel {
        let mut two_level = TwoLevel::new(
            &self.pattern,
            3,
            &self.prolongation,
            TwoLevelOptions::default(),
        )
        .unwrap();
        two_level.update(&self.values).unwrap();
        two_level
    }

    fn random_vector(&self, seed: u64) -> Vec<f64> {
        random_vector(self.pattern.num_free(), seed)
    }
}

fn random_vector(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// One V-cycle applied to `r`.
fn precondition(two_level: &mut TwoLevel, r: &[f64]) -> Vec<f64> {
    let mut z = r.to_vec();
    two_level.precondition(&mut z);
    z
}

/// The reduced matrix with the Jacobi (diagonal) preconditioner.
struct Jacobi<'a> {
    pattern: &'a HessianPattern,
    values: &'a [f64],
    inv_diagonal: Vec<f64>,
}

impl<'a> Jacobi<'a> {
    fn new(pattern: &'a HessianPattern, values: &'a [f64]) -> Self {
        let inv_diagonal = pattern
            .diagonal_slots()
            .iter()
            .map(|&s| 1.0 / values[s])
            .collect();
        Self {
            pattern,
            values,
            inv_diagonal,
        }
    }
}

impl PreconditionedOperator for Jacobi<'_> {
    fn apply(&mut self, x: &[f64], y: &mut [f64]) {
        self.pattern.sym_mul_into(self.values, x, y);
    }
    fn precondition(&mut self, r: &mut [f64]) {
        for (r, d) in r.iter_mut().zip(&self.inv_diagonal) {
            *r *= d;
        }
    }
}

/// Conjugate gradients from zero on `b` to relative residual `tolerance`.
fn cg<O: PreconditionedOperator>(operator: &mut O, b: &[f64], tolerance: f64) -> CgOutcome {
    let mut x = vec![0.0; b.len()];
    ConjugateGradient::new().solve(operator, b, &mut x, CgStart::Zero, tolerance, 2000)
}

/// The clamped face's DOFs and the z DOF of the point nearest (2, 2, 2):
/// the free DOFs are no longer whole points.
fn clamped_and_one_z(points: &[Vector3<f64>]) -> Vec<usize> {
    let mut removed = clamped_dofs(points);
    let interior = points
        .iter()
        .position(|p| (p - Vector3::new(2.0, 2.0, 2.0)).norm() < 0.5)
        .unwrap();
    removed.push(3 * interior + 2);
    removed
}

/// The dense prolongation over reduced fine DOFs, its coarse DOFs numbered
/// as `TwoLevel` numbers them: those reached by some free DOF, in the order
/// of their global index `dofs_per_point · q + c`.
fn dense_prolongation(
    pattern: &HessianPattern,
    prolongation: &Prolongation,
    dofs_per_point: usize,
) -> DMatrix<f64> {
    let mut entries = Vec::new();
    let mut reached = vec![false; dofs_per_point * prolongation.num_coarse()];
    for (r, &dof) in pattern.free_dofs().iter().enumerate() {
        let (p, c) = (dof / dofs_per_point, dof % dofs_per_point);
        for (q, w) in prolongation.row(p) {
            reached[dofs_per_point * q + c] = true;
            entries.push((r, dofs_per_point * q + c, w));
        }
    }
    let index: Vec<usize> = reached
        .iter()
        .scan(0, |next, &r| {
            let i = *next;
            *next += usize::from(r);
            Some(i)
        })
        .collect();
    let m = reached.iter().filter(|&&r| r).count();
    let mut p = DMatrix::zeros(pattern.num_free(), m);
    for (r, a, w) in entries {
        p[(r, index[a])] += w;
    }
    p
}

// ---------------------------------------------------------------------------
// The coarse operator
// ---------------------------------------------------------------------------

#[test]
fn the_coarse_operator_is_the_galerkin_product_of_the_prolongation_and_the_matrix() {
    // By 3×3 blocks (whole points free) and by scalar entries (not).
    assert_galerkin_product(&block(5, 1).with_unsymmetric_blocks(2));
    let block = block_with_removed(5, 1, clamped_and_one_z).with_unsymmetric_blocks(2);
    assert_eq!(block.pattern.num_free() % 3, 2);
    assert_galerkin_product(&block);
}

fn assert_galerkin_product(block: &Block) {
    let two_level = block.two_level();
    let a = block.pattern.to_dense(&block.values);
    let p = dense_prolongation(&block.pattern, &block.prolongation, 3);
    let galerkin = p.transpose() * &a * &p;
    let m = galerkin.nrows();
    assert_eq!(two_level.coarse_dim(), m);
    let structure = two_level.coarse_structure();
    assert_eq!((structure.nrows(), structure.ncols()), (m, m));
    let (col_ptr, row_idx) = (structure.col_ptr(), structure.row_idx());
    let values = two_level.coarse_values();
    assert_eq!(values.len(), row_idx.len());
    // Summation order differs (sparse by columns against dense products);
    // 1e-12 of the largest entry is far above the rounding of these sums of
    // a few hundred terms and far below any misplaced weight.
    let scale = galerkin.amax();
    let mut stored = DMatrix::from_element(m, m, false);
    for b in 0..m {
        let rows = &row_idx[col_ptr[b]..col_ptr[b + 1]];
        assert!(rows.windows(2).all(|w| w[0] < w[1]), "column {b} unsorted");
        assert!(rows.first() == Some(&b), "column {b} lacks its diagonal");
        for (&a, &v) in rows.iter().zip(&values[col_ptr[b]..col_ptr[b + 1]]) {
            stored[(a, b)] = true;
            let expected = galerkin[(a, b)];
            assert!(
                (v - expected).abs() <= 1e-12 * scale,
                "A_c[{a}, {b}] = {v}, PᵀAP has {expected}"
            );
        }
    }
    // Entries outside the structure are sums of products with a zero
    // factor: exactly zero.
    for b in 0..m {
        for a in b..m {
            assert!(
                stored[(a, b)] || galerkin[(a, b)] == 0.0,
                "PᵀAP[{a}, {b}] = {} is not in the structure",
                galerkin[(a, b)]
            );
        }
    }
}

#[test]
fn the_product_with_the_matrix_equals_the_patterns_symmetric_product() {
    let block = block(5, 2).with_unsymmetric_blocks(4);
    let two_level = block.two_level();
    let x = block.random_vector(3);
    let (mut y, mut expected) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    two_level.mul(&x, &mut y);
    block.pattern.sym_mul_into(&block.values, &x, &mut expected);
    let difference: Vec<f64> = y.iter().zip(&expected).map(|(a, b)| a - b).collect();
    // Rows against columns: the two sum each entry's terms in other orders;
    // 1e-13 relative is some hundred roundings of O(10)-term sums.
    assert!(norm(&difference) <= 1e-13 * norm(&expected));
}

// ---------------------------------------------------------------------------
// The V-cycle as a preconditioner
// ---------------------------------------------------------------------------

#[test]
fn the_v_cycle_is_a_symmetric_positive_definite_operator() {
    let block = block(8, 4);
    let mut two_level = block.two_level();
    for seed in 0..4 {
        let u = block.random_vector(10 + seed);
        let v = block.random_vector(20 + seed);
        let (bu, bv) = (
            precondition(&mut two_level, &u),
            precondition(&mut two_level, &v),
        );
        let (buv, ubv) = (dot(&bu, &v), dot(&u, &bv));
        // The cycle is symmetric in exact arithmetic; rounding in the
        // products and the coarse solve leaves ~1e-14 of ‖Bu‖‖v‖, and 1e-10
        // still catches any asymmetric step (an unmatched smoother, a
        // missing transpose), which is O(1).
        assert!(
            (buv - ubv).abs() <= 1e-10 * norm(&bu) * norm(&v),
            "⟨Bu, v⟩ = {buv}, ⟨u, Bv⟩ = {ubv}"
        );
        assert!(dot(&bu, &u) > 0.0);
    }
}

#[test]
fn the_preconditioned_spectrum_lies_in_the_unit_interval() {
    // For a symmetric two-grid cycle whose smoother converges in the energy
    // norm, I − BA is A-positive semi-definite with norm < 1, so the
    // eigenvalues of BA lie in (0, 1] (up to rounding); a λ_max estimate too
    // low for the Chebyshev interval would push some above 1 (or below 0).
    let block = block(5, 5);
    let mut two_level = block.two_level();
    let a = block.pattern.to_dense(&block.values);
    let n = a.nrows();
    let mut b = DMatrix::zeros(n, n);
    for j in 0..n {
        let mut e = vec![0.0; n];
        e[j] = 1.0;
        two_level.precondition(&mut e);
        b.set_column(j, &nalgebra::DVector::from_vec(e));
    }
    // The same rounding argument as for the random vectors above, entrywise.
    let asymmetry = (&b - b.transpose()).amax();
    assert!(asymmetry <= 1e-10 * b.amax(), "asymmetry {asymmetry:e}");
    let l = a.clone().cholesky().expect("A is positive definite").l();
    let similar = l.transpose() * &b * &l;
    let similar = (&similar + similar.transpose()) * 0.5;
    let eigenvalues = SymmetricEigen::new(similar).eigenvalues;
    let (min, max) = (eigenvalues.min(), eigenvalues.max());
    assert!(min > 0.0, "λ_min(BA) = {min:e}");
    // BA has the eigenvalue 1 on the coarse space. The cycle's products use
    // A rounded to single precision while A_c is formed in double, which
    // moves it by O(ε_f32) (measured 1 + 2.4e-7; 1 + 5e-15 with products in
    // double); 1e-5 allows for that and still fails for a smoother interval
    // that misses the top of the spectrum, which costs O(0.1).
    assert!(max <= 1.0 + 1e-5, "λ_max(BA) = {max}");
    // Measured λ_min(BA) ≈ 0.62 (κ ≈ 1.6); 0.3 leaves a factor 2 and still
    // fails for a coarse space that misses the smooth modes (Jacobi's
    // λ_min is O(λ_min(A)/λ_max(A))).
    assert!(min >= 0.3, "λ_min(BA) = {min:e}");
    // The smoother's interval [λ/κ_s, 1.1 λ] must reach the top of the
    // spectrum of D⁻¹A: the estimate λ is a Rayleigh quotient, so at most
    // λ_max, and must be within its 10 % margin of it.
    let inv_sqrt_diagonal = a.diagonal().map(|d| 1.0 / d.sqrt());
    let scaled = DMatrix::from_fn(n, n, |i, j| {
        a[(i, j)] * inv_sqrt_diagonal[i] * inv_sqrt_diagonal[j]
    });
    let lambda_max = SymmetricEigen::new(scaled).eigenvalues.max();
    let estimate = two_level.lambda_max();
    // 1e-12: rounding of the Rayleigh quotient and of the dense eigensolver.
    assert!(
        estimate <= lambda_max * (1.0 + 1e-12) && 1.1 * estimate >= lambda_max,
        "estimate {estimate}, λ_max(D⁻¹A) = {lambda_max}"
    );
}

#[test]
fn conjugate_gradients_converge_in_far_fewer_iterations_with_the_v_cycle_than_with_jacobi() {
    let block = block(12, 6);
    let b = block.random_vector(7);
    let mut two_level = block.two_level();
    let with_two_level = cg(&mut two_level, &b, 1e-8);
    let with_jacobi = cg(&mut Jacobi::new(&block.pattern, &block.values), &b, 1e-8);
    assert_eq!(with_two_level.stop, CgStop::Converged, "{with_two_level:?}");
    assert_eq!(with_jacobi.stop, CgStop::Converged, "{with_jacobi:?}");
    // Measured: 11 iterations with the V-cycle (969 coarse DOFs), 224 with
    // Jacobi on this 12³ block (4752 DOFs). A fifth of Jacobi's count and
    // 25 leave a factor 2 or more over the measurement.
    assert!(
        5 * with_two_level.iterations <= with_jacobi.iterations,
        "two-level {with_two_level:?}, Jacobi {with_jacobi:?}"
    );
    assert!(with_two_level.iterations <= 25, "{with_two_level:?}");
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let block = block(8, 8);
    let r = block.random_vector(9);
    let run = |threads| {
        with_threads(threads, || {
            let mut two_level = block.two_level();
            let z = precondition(&mut two_level, &r);
            (
                two_level.coarse_values().to_vec(),
                two_level.lambda_max(),
                z,
            )
        })
    };
    let one = run(1);
    for threads in [2, 3] {
        let other = run(threads);
        assert_eq!(one.0, other.0, "coarse values, {threads} threads");
        assert_eq!(
            one.1.to_bits(),
            other.1.to_bits(),
            "λ_max, {threads} threads"
        );
        assert_eq!(one.2, other.2, "preconditioned vector, {threads} threads");
    }
}

#[test]
fn updating_only_the_fine_matrix_keeps_the_coarse_operator_and_still_preconditions() {
    let block = block(8, 11);
    let mut two_level = block.two_level();
    let coarse = two_level.coarse_values().to_vec();
    let lambda = two_level.lambda_max();
    let scaled: Vec<f64> = block.values.iter().map(|v| 2.0 * v).collect();
    two_level.update_fine(&scaled).unwrap();
    assert!(two_level.is_ready());
    assert_eq!(two_level.coarse_values(), coarse.as_slice());
    // D⁻¹A is unchanged by the scaling: the estimate continues the power
    // iterations from the last eigenvector, whose D-Rayleigh quotients never
    // decrease (D⁻¹A is D-self-adjoint and positive semi-definite); 1e-12
    // allows for rounding. It stays within the smoother's 10 % margin
    // (measured 2.127 → 2.193: 15 power iterations are 3 % short).
    let lambda_fine = two_level.lambda_max();
    assert!(
        lambda_fine >= lambda * (1.0 - 1e-12) && lambda_fine <= 1.1 * lambda,
        "{lambda} → {lambda_fine}"
    );
    // Products use the new values.
    let x = block.random_vector(12);
    let (mut y, mut expected) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    two_level.mul(&x, &mut y);
    block.pattern.sym_mul_into(&scaled, &x, &mut expected);
    let difference: Vec<f64> = y.iter().zip(&expected).map(|(a, b)| a - b).collect();
    // As in the unscaled product test.
    assert!(norm(&difference) <= 1e-13 * norm(&expected));
    // The coarse correction is now off by a factor 2, the cycle still a
    // good preconditioner of 2A.
    let b = block.random_vector(13);
    let outcome = cg(&mut two_level, &b, 1e-8);
    assert_eq!(outcome.stop, CgStop::Converged, "{outcome:?}");
    let reference = cg(&mut block.two_level(), &b, 1e-8);
    // Measured: 15 iterations on 2A with the old coarse operator, 11 with a
    // fresh one; twice the fresh count allows for the mismatch and fails
    // for a coarse correction that no longer helps (Jacobi needs ~20×).
    assert!(
        outcome.iterations <= 2 * reference.iterations,
        "{outcome:?} against {reference:?}"
    );
    // Solved for 2A: the solution of A x = b halved.
    let mut x = vec![0.0; b.len()];
    ConjugateGradient::new().solve(&mut two_level, &b, &mut x, CgStart::Zero, 1e-10, 500);
    let mut ax = vec![0.0; b.len()];
    block.pattern.sym_mul_into(&block.values, &x, &mut ax);
    let residual: Vec<f64> = ax.iter().zip(&b).map(|(ax, b)| 2.0 * ax - b).collect();
    // The solve's own tolerance, with a factor 10 for the different
    // summation order of the check.
    assert!(norm(&residual) <= 1e-9 * norm(&b));
}

#[test]
fn updating_only_the_fine_matrix_before_any_update_forms_the_coarse_operator() {
    let block = block(5, 14);
    let mut fine_first = TwoLevel::new(
        &block.pattern,
        3,
        &block.prolongation,
        TwoLevelOptions::default(),
    )
    .unwrap();
    assert!(!fine_first.is_ready());
    fine_first.update_fine(&block.values).unwrap();
    assert!(fine_first.is_ready());
    let reference = block.two_level();
    assert_eq!(fine_first.coarse_values(), reference.coarse_values());
    assert!(fine_first.coarse_values().iter().any(|&v| v != 0.0));
}

// ---------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------

#[test]
fn update_rejects_a_non_positive_diagonal_entry_and_a_non_finite_value() {
    let block = block(5, 15);
    let mut two_level = block.two_level();
    let row = 17;
    let slot = block.pattern.diagonal_slots()[row];
    for bad in [0.0, -1.0] {
        let mut values = block.values.clone();
        values[slot] = bad;
        let result = two_level.update(&values);
        assert!(
            matches!(result, Err(Error::NotPositiveDefinite { pivot }) if pivot == row),
            "{result:?}"
        );
        assert!(!two_level.is_ready());
    }
    // An off-diagonal slot: the first entry below the diagonal of column 0.
    let off_diagonal = block.pattern.diagonal_slots()[0] + 1;
    for bad in [f64::NAN, f64::INFINITY] {
        let mut values = block.values.clone();
        values[off_diagonal] = bad;
        let result = two_level.update(&values);
        assert!(
            matches!(result, Err(Error::NonFinite { index, .. }) if index == off_diagonal),
            "{result:?}"
        );
        assert!(!two_level.is_ready());
        let result = two_level.update_fine(&values);
        assert!(
            matches!(result, Err(Error::NonFinite { index, .. }) if index == off_diagonal),
            "{result:?}"
        );
    }
    // A good update makes it usable again.
    two_level.update(&block.values).unwrap();
    assert!(two_level.is_ready());
}

#[test]
#[should_panic(expected = "successful update")]
fn preconditioning_after_a_failed_update_panics() {
    let block = block(5, 16);
    let mut two_level = block.two_level();
    let mut values = block.values.clone();
    values[0] = f64::NAN;
    assert!(two_level.update(&values).is_err());
    let mut r = block.random_vector(17);
    two_level.precondition(&mut r);
}

#[test]
fn an_indefinite_matrix_fails_at_the_coarse_factorisation() {
    let block = block(5, 18);
    let mut two_level = block.two_level();
    // The diagonal kept and the off-diagonal entries tripled: the diagonal
    // stays positive (so the smoother's setup passes), but smooth fields,
    // with vᵀAv ≈ 0, i.e. vᵀOv ≈ −vᵀDv, get the energy ≈ 2vᵀOv < 0, and
    // the coarse space holds them.
    let mut values = block.values.clone();
    let diagonal: BTreeSet<usize> = block.pattern.diagonal_slots().iter().copied().collect();
    for (s, v) in values.iter_mut().enumerate() {
        if !diagonal.contains(&s) {
            *v *= 3.0;
        }
    }
    let dense = block.pattern.to_dense(&values);
    assert!(dense.cholesky().is_none(), "the fixture must be indefinite");
    let result = two_level.update(&values);
    assert!(
        matches!(result, Err(Error::NotPositiveDefinite { .. })),
        "{result:?}"
    );
    assert!(!two_level.is_ready());
}

#[test]
fn new_rejects_unusable_options_and_a_prolongation_of_another_size() {
    let block = block(5, 19);
    let new = |options| TwoLevel::new(&block.pattern, 3, &block.prolongation, options);
    let default = TwoLevelOptions::default();
    assert!(new(default).is_ok());
    let cases = [
        (
            "chebyshev_degree",
            TwoLevelOptions {
                chebyshev_degree: 0,
                ..default
            },
        ),
        (
            "smoothing_range",
            TwoLevelOptions {
                smoothing_range: 1.0,
                ..default
            },
        ),
        (
            "smoothing_range",
            TwoLevelOptions {
                smoothing_range: 0.5,
                ..default
            },
        ),
        (
            "smoothing_range",
            TwoLevelOptions {
                smoothing_range: f64::NAN,
                ..default
            },
        ),
        (
            "smoothing_range",
            TwoLevelOptions {
                smoothing_range: f64::INFINITY,
                ..default
            },
        ),
        (
            "power_iterations",
            TwoLevelOptions {
                power_iterations: 0,
                ..default
            },
        ),
    ];
    for (expected, options) in cases {
        let result = new(options);
        assert!(
            matches!(&result, Err(Error::InvalidParameter { name, .. }) if *name == expected),
            "{options:?}: {result:?}"
        );
    }
    // Degree 1 (a damped Jacobi step) is allowed.
    assert!(
        new(TwoLevelOptions {
            chebyshev_degree: 1,
            ..default
        })
        .is_ok()
    );
    // A prolongation with one fine point too few, or the wrong DOFs per point.
    let n = block.points.len();
    let short = Prolongation::new(1, vec![0; n], Vec::new(), Vec::new()).unwrap();
    let result = TwoLevel::new(&block.pattern, 3, &short, default);
    assert!(
        matches!(
            &result,
            Err(Error::InvalidParameter {
                name: "dofs_per_point",
                ..
            })
        ),
        "{result:?}"
    );
    for dofs_per_point in [0, 2] {
        let result = TwoLevel::new(&block.pattern, dofs_per_point, &block.prolongation, default);
        assert!(
            matches!(
                &result,
                Err(Error::InvalidParameter {
                    name: "dofs_per_point",
                    ..
                })
            ),
            "{result:?}"
        );
    }
}

#[test]
fn prolongation_new_rejects_bad_offsets_coarse_indices_and_weights() {
    let is_invalid = |result: Result<Prolongation, Error>| {
        matches!(
            result,
            Err(Error::InvalidParameter {
                name: "prolongation",
                ..
            })
        )
    };
    let good = Prolongation::new(3, vec![0, 2, 3], vec![0, 2, 1], vec![0.5, 0.5, 1.0]).unwrap();
    assert_eq!((good.num_fine(), good.num_coarse()), (2, 3));
    assert_eq!(good.row(0).collect::<Vec<_>>(), vec![(0, 0.5), (2, 0.5)]);
    assert_eq!(good.row(1).collect::<Vec<_>>(), vec![(1, 1.0)]);
    // Offsets not from 0, not to the number of entries, decreasing, empty.
    let w = || vec![0.5, 0.5, 1.0];
    assert!(is_invalid(Prolongation::new(
        3,
        vec![1, 2, 3],
        vec![0, 2, 1],
        w()
    )));
    assert!(is_invalid(Prolongation::new(
        3,
        vec![0, 2, 2],
        vec![0, 2, 1],
        w()
    )));
    assert!(is_invalid(Prolongation::new(
        3,
        vec![0, 2, 1, 3],
        vec![0, 2, 1],
        w()
    )));
    assert!(is_invalid(Prolongation::new(3, vec![], vec![], vec![])));
    // Entries and weights of different lengths.
    assert!(is_invalid(Prolongation::new(
        3,
        vec![0, 2, 3],
        vec![0, 2, 1],
        vec![0.5, 0.5]
    )));
    // A coarse index out of range.
    assert!(is_invalid(Prolongation::new(
        2,
        vec![0, 2, 3],
        vec![0, 2, 1],
        w()
    )));
    // Non-finite weights.
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert!(is_invalid(Prolongation::new(
            3,
            vec![0, 2, 3],
            vec![0, 2, 1],
            vec![0.5, bad, 1.0]
        )));
    }
    // No fine points at all is a valid (empty) prolongation.
    assert_eq!(
        Prolongation::new(0, vec![0], vec![], vec![])
            .unwrap()
            .num_fine(),
        0
    );
}

// ---------------------------------------------------------------------------
// Coarsening
// ---------------------------------------------------------------------------

#[test]
fn grid_subsample_keeps_the_point_nearest_each_occupied_cells_centre() {
    // Cells of side 1; coordinates are dyadic so that the tie is exact.
    let points = [
        Vector3::new(0.9, 0.9, 0.9),    // 0: cell (0,0,0), d² = 0.48
        Vector3::new(1.625, 0.5, 0.5),  // 1: cell (1,0,0), d² = 0.015625
        Vector3::new(0.45, 0.55, 0.5),  // 2: cell (0,0,0), d² = 0.005
        Vector3::new(-0.5, 0.5, 0.625), // 3: cell (-1,0,0), alone
        Vector3::new(1.5, 0.5, 0.5),    // 4: cell (1,0,0), at the centre
        Vector3::new(0.5, 2.5, 0.75),   // 5: cell (0,2,0), d² = 0.0625
        Vector3::new(0.5, 2.5, 0.25),   // 6: cell (0,2,0), d² = 0.0625: tie
        Vector3::new(0.1, 0.1, 0.1),    // 7: cell (0,0,0), d² = 0.48
    ];
    assert_eq!(grid_subsample(&points, 1.0).unwrap(), vec![2, 3, 4, 5]);
    // Cells of side 8: point 3 alone in (-1, 0, 0), the others in
    // (0, 0, 0), whose centre (4, 4, 4) is nearest to point 5.
    assert_eq!(grid_subsample(&points, 8.0).unwrap(), vec![3, 5]);
}

#[test]
fn grid_subsample_of_a_lattice_keeps_one_point_per_cell_in_increasing_order() {
    let points = jittered_block(8, 0.0, 0);
    let coarse = grid_subsample(&points, 2.0).unwrap();
    assert_eq!(coarse.len(), 64);
    assert!(coarse.windows(2).all(|w| w[0] < w[1]));
    // The centres of the cells [2m, 2m + 2)³ are the lattice points with
    // odd coordinates.
    for &c in &coarse {
        assert!(points[c].iter().all(|&x| x % 2.0 == 1.0), "{}", points[c]);
    }
    // Jittered, still one per occupied cell.
    let jittered = jittered_block(8, 0.2, 21);
    let coarse = grid_subsample(&jittered, 2.0).unwrap();
    let cells: BTreeSet<[i64; 3]> = jittered
        .iter()
        .map(|p| [p.x, p.y, p.z].map(|c| (c / 2.0).floor() as i64))
        .collect();
    assert_eq!(coarse.len(), cells.len());
    assert!(coarse.windows(2).all(|w| w[0] < w[1]));
}

#[test]
fn grid_subsample_rejects_an_unusable_cell_and_non_finite_points() {
    let points = jittered_block(3, 0.2, 22);
    for cell in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let result = grid_subsample(&points, cell);
        assert!(
            matches!(result, Err(Error::InvalidParameter { name: "cell", .. })),
            "{cell}: {result:?}"
        );
    }
    let mut bad = points.clone();
    bad[4].y = f64::NAN;
    let result = grid_subsample(&bad, 1.0);
    assert!(
        matches!(result, Err(Error::NonFinite { index: 4, .. })),
        "{result:?}"
    );
}

/// Asserts that every row of `prolongation` has weights summing to 1 and
/// interpolates a random affine field exactly.
fn assert_reproduces_affine_fields(
    points: &[Vector3<f64>],
    coarse: &[usize],
    prolongation: &Prolongation,
    seed: u64,
) {
    assert_eq!(prolongation.num_fine(), points.len());
    assert_eq!(prolongation.num_coarse(), coarse.len());
    let mut rng = Pcg64::seed_from_u64(seed);
    let a = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let t = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let u = |x: &Vector3<f64>| a * x + t;
    for (p, x) in points.iter().enumerate() {
        let sum: f64 = prolongation.row(p).map(|(_, w)| w).sum();
        // A 4×4 solve of a moment matrix with condition ≤ 1e10 (the
        // coplanarity limit) but O(10) here: rounding is ~1e-15.
        assert!((sum - 1.0).abs() <= 1e-12, "point {p}: Σw = {sum}");
        let interpolated: Vector3<f64> = prolongation
            .row(p)
            .map(|(q, w)| u(&points[coarse[q]]) * w)
            .sum();
        // The field is O(10) on the block: 1e-10 leaves 1e4 roundings.
        assert!(
            (interpolated - u(x)).norm() <= 1e-10,
            "point {p}: {interpolated} against {}",
            u(x)
        );
    }
}

#[test]
fn linear_prolongation_reproduces_affine_fields_on_a_jittered_block() {
    let points = jittered_block(8, 0.2, 23);
    let coarse = grid_subsample(&points, 2.0).unwrap();
    let prolongation = linear_prolongation(&points, &coarse, 8).unwrap();
    assert_reproduces_affine_fields(&points, &coarse, &prolongation, 24);
    for p in 0..points.len() {
        // The jitter leaves no coplanar neighbourhoods: every row has k.
        let row: Vec<(usize, f64)> = prolongation.row(p).collect();
        assert_eq!(row.len(), 8, "point {p}");
        let distinct: BTreeSet<usize> = row.iter().map(|&(q, _)| q).collect();
        assert_eq!(distinct.len(), 8);
    }
}

#[test]
fn linear_prolongation_enlarges_the_neighbourhoods_of_points_whose_nearest_are_coplanar() {
    // A lattice without jitter: its coarse points are those with odd
    // coordinates, and on the face x = 7 the four nearest coarse points of
    // (7, 4, 4) are (7, 3|5, 3|5), all in that face (the next are at
    // distance √6, not √2).
    let points = jittered_block(8, 0.0, 0);
    let coarse = grid_subsample(&points, 2.0).unwrap();
    let prolongation = linear_prolongation(&points, &coarse, 4).unwrap();
    assert_reproduces_affine_fields(&points, &coarse, &prolongation, 25);
    let face_point = (7 * 8 + 4) * 8 + 4;
    assert_eq!(points[face_point], Vector3::new(7.0, 4.0, 4.0));
    let row: Vec<(usize, f64)> = prolongation.row(face_point).collect();
    assert!(row.len() > 4, "{row:?}");
    assert!(
        row.iter().any(|&(q, _)| points[coarse[q]].x < 7.0),
        "{row:?}"
    );
    // Only such points are enlarged: where the four nearest span a volume
    // (e.g. the coarse points' own rows, which start at distance 0), the
    // row keeps four entries.
    let lengths: Vec<usize> = (0..points.len())
        .map(|p| prolongation.row(p).count())
        .collect();
    let kept = lengths.iter().filter(|&&l| l == 4).count();
    assert!(kept > 0 && kept < points.len(), "{kept} rows of four");
    assert!(
        lengths
            .iter()
            .all(|&l| l == 4 || l == 8 || l == 16 || l == 32)
    );
    // The same with k = 8 works too.
    let prolongation = linear_prolongation(&points, &coarse, 8).unwrap();
    assert_reproduces_affine_fields(&points, &coarse, &prolongation, 26);
}

#[test]
fn linear_prolongation_of_a_flat_cloud_is_a_singular_moment() {
    let points: Vec<Vector3<f64>> = jittered_block(8, 0.2, 27)
        .into_iter()
        .map(|p| Vector3::new(p.x, p.y, 0.0))
        .collect();
    let coarse = grid_subsample(&points, 2.0).unwrap();
    assert!(coarse.len() >= 8);
    let result = linear_prolongation(&points, &coarse, 8);
    assert!(
        matches!(result, Err(Error::SingularMoment { point: 0, .. })),
        "{result:?}"
    );
}

#[test]
fn linear_prolongation_needs_at_least_four_and_at_least_k_coarse_points() {
    let points = jittered_block(4, 0.2, 28);
    let coarse = grid_subsample(&points, 2.0).unwrap();
    for k in [0, 1, 3] {
        let result = linear_prolongation(&points, &coarse, k);
        assert!(
            matches!(result, Err(Error::TooFewNeighbours { .. })),
            "k = {k}: {result:?}"
        );
    }
    let result = linear_prolongation(&points, &coarse[..5], 6);
    assert!(
        matches!(result, Err(Error::TooFewNeighbours { found: 5, .. })),
        "{result:?}"
    );
    let mut out_of_range = coarse.clone();
    out_of_range.push(points.len());
    let result = linear_prolongation(&points, &out_of_range, 4);
    assert!(
        matches!(result, Err(Error::InvalidParameter { name: "coarse", .. })),
        "{result:?}"
    );
    // Exactly four non-coplanar coarse points suffice.
    let tetrahedron = [0, 3, 12, 48];
    let prolongation = linear_prolongation(&points, &tetrahedron, 4).unwrap();
    assert_reproduces_affine_fields(&points, &tetrahedron, &prolongation, 29);
}

// ---------------------------------------------------------------------------
// Newton with the two-level preconditioner
// ---------------------------------------------------------------------------

type BlockEnergy = EnergySum<AxialSprings, QuarticAndLoad>;

/// The spring block with a quartic stiffening term and a load along z, at
/// rest, with its prolongation.
fn loaded_block(n: usize, seed: u64) -> (EnergyObjective<BlockEnergy>, Vec<f64>, Prolongation) {
    let Block {
        points,
        springs,
        prolongation,
        ..
    } = block(n, seed);
    let terms = QuarticAndLoad {
        dofs: (0..points.len())
            .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
            .collect(),
        rest: points.clone(),
        coefficient: 1.0,
        load: Vector3::new(0.0, 0.0, -0.05),
    };
    let energy = EnergySum::new(springs, terms);
    let pattern =
        HessianPattern::with_removed_dofs(&energy, 3 * points.len(), &clamped_dofs(&points));
    let objective = EnergyObjective::new(energy, pattern, PsdProjection::None);
    (objective, flat(&points), prolongation)
}

#[test]
fn newton_with_the_two_level_solve_finds_the_factored_minimiser_without_factoring() {
    let (mut objective, rest, prolongation) = loaded_block(8, 30);
    let options = NewtonOptions {
        gradient_tolerance: 1e-9,
        ..Default::default()
    };
    let mut direct = rest.clone();
    let factored = Newton::new(objective.pattern())
        .unwrap()
        .minimize(&mut objective, &mut direct, &options)
        .unwrap();

    let mut newton = Newton::new(objective.pattern()).unwrap();
    let two_level = TwoLevel::new(
        objective.pattern(),
        3,
        &prolongation,
        TwoLevelOptions::default(),
    )
    .unwrap();
    newton.set_two_level(two_level);
    assert!(newton.two_level().is_some());
    let mut iterative = rest.clone();
    let two_level_options = NewtonOptions {
        solve: NewtonSolve::TWO_LEVEL,
        ..options
    };
    let report = newton
        .minimize(&mut objective, &mut iterative, &two_level_options)
        .unwrap();

    for r in [&factored, &report] {
        assert_eq!(r.converged, Convergence::Gradient, "{r:?}");
        assert!(r.gradient_norm <= 1e-9);
    }
    // The quartic term makes the problem nonlinear: Newton needs several
    // iterations (measured: 6 factored; 6 two-level with 26 CG iterations
    // and 2 coarse updates).
    assert!(factored.iterations >= 4, "{factored:?}");
    assert_eq!(report.factorisations, 0, "{report:?}");
    assert!(
        report.cg_iterations > 0 && report.coarse_updates >= 1,
        "{report:?}"
    );
    assert!(report.coarse_updates <= report.iterations);
    // The two minimisers differ by at most (‖g₁‖ + ‖g₂‖)/λ_min(H), and
    // H ≥ K (the quartic term is convex) with λ_min(K) ≈ 9.9e-3 measured
    // (dense eigenvalues) for this clamped block; half of it is a safe
    // lower bound.
    let difference: Vec<f64> = direct.iter().zip(&iterative).map(|(a, b)| a - b).collect();
    let bound = (factored.gradient_norm + report.gradient_norm) / 5e-3;
    assert!(
        norm(&difference) <= bound,
        "‖Δx‖ = {:e} > {bound:e}",
        norm(&difference)
    );
    // Both moved far from rest, so the comparison is not vacuous.
    let moved: Vec<f64> = direct.iter().zip(&rest).map(|(a, b)| a - b).collect();
    assert!(norm(&moved) > 1e3 * bound, "{:e}", norm(&moved));
    // The pinned face did not move.
    for d in (0..rest.len()).filter(|&d| rest[d - d % 3] < 0.5) {
        assert_eq!(iterative[d], rest[d]);
    }
}

#[test]
fn newton_with_the_two_level_solve_but_no_preconditioner_is_an_invalid_parameter() {
    let (mut objective, rest, _) = loaded_block(5, 31);
    let mut x = rest.clone();
    let options = NewtonOptions {
        solve: NewtonSolve::TWO_LEVEL,
        ..Default::default()
    };
    let result =
        Newton::new(objective.pattern())
            .unwrap()
            .minimize(&mut objective, &mut x, &options);
    assert!(
        matches!(result, Err(Error::InvalidParameter { name: "solve", .. })),
        "{result:?}"
    );
    assert_eq!(x, rest, "x stays where it was");
}

#[test]
fn linear_prolongation_breaks_ties_at_the_kth_distance_by_index() {
    let points = jittered_block(8, 0.0, 0);
    let coarse = grid_subsample(&points, 2.0).unwrap();
    let prolongation = linear_prolongation(&points, &coarse, 4).unwrap();
    // Point 75 = (1, 1, 3) is coarse point 1; coarse points 0, 2, 5, 17 =
    // (1,1,1), (1,1,5), (1,3,3), (3,1,3) are all at distance 2: the smallest
    // indices, 0, 2 and 5, complete the four, in (distance, index) order.
    // Those four lie in the plane x = 1, so the row was enlarged to eight.
    assert_eq!(points[75], Vector3::new(1.0, 1.0, 3.0));
    let row: Vec<usize> = prolongation.row(75).map(|(q, _)| q).collect();
    assert_eq!(row[..4], [1, 0, 2, 5], "{row:?}");
    assert_eq!(row.len(), 8, "{row:?}");
}

#[test]
fn a_point_with_only_some_dofs_removed_falls_back_to_scalar_rows_and_still_preconditions() {
    // The clamped face plus the z DOF of one interior point: the free DOFs
    // are no longer whole points, so the products use scalar rows instead of
    // 3×3 blocks.
    let block = block_with_removed(8, 9, clamped_and_one_z);
    assert_eq!(block.pattern.num_free() % 3, 2);
    let (pattern, values) = (&block.pattern, &block.values);
    let mut two_level = block.two_level();
    let x = random_vector(pattern.num_free(), 10);
    let (mut y, mut expected) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    two_level.mul(&x, &mut y);
    pattern.sym_mul_into(values, &x, &mut expected);
    let difference: Vec<f64> = y.iter().zip(&expected).map(|(a, b)| a - b).collect();
    // As for whole points: the same entries summed in another order.
    assert!(norm(&difference) <= 1e-13 * norm(&expected));
    let outcome = cg(&mut two_level, &x, 1e-8);
    // The whole-point 12³ block takes 11 iterations; 25 leaves a factor
    // two for the scalar storage of this 8³ one.
    assert_eq!(outcome.stop, CgStop::Converged, "{outcome:?}");
    assert!(outcome.iterations <= 25, "{outcome:?}");
}
