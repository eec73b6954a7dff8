//! Tests of the `assembly` module.
//!
//! The toy energies defined here (springs between point pairs and quadratic
//! anchors, 3 DOFs per point) are reused by the `linear_solver` and `newton`
//! tests.

use geom_common::assembly::{
    Assembler, ElementEnergy, EnergySum, HessianPattern, PsdProjection, assemble_gradient,
    assemble_value,
};
use geom_common::testing::{
    check_element_gradient, check_element_hessian, check_energy_gradient, check_energy_hessian,
};
use nalgebra::{DMatrix, DMatrixViewMut, Matrix3, SymmetricEigen, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Energy profile $\psi(l)$ of a spring of length $l$.
#[derive(Debug, Clone, Copy)]
pub enum Profile {
    /// $\tfrac{k}{2}(l - L)^2$: nonconvex when compressed.
    Hookean { rest: f64 },
    /// $\tfrac{k}{4} l^4$: convex, not quadratic.
    Quartic,
}

/// Springs between point pairs; element `e` has DOFs
/// `[3i, 3i+1, 3i+2, 3j, 3j+1, 3j+2]` for its pair `(i, j)`.
#[derive(Debug, Clone)]
pub struct Springs {
    pub dofs: Vec<[usize; 6]>,
    pub stiffness: f64,
    pub profile: Profile,
}

impl Springs {
    pub fn new(pairs: &[(usize, usize)], stiffness: f64, profile: Profile) -> Self {
        let dofs = pairs
            .iter()
            .map(|&(i, j)| [3 * i, 3 * i + 1, 3 * i + 2, 3 * j, 3 * j + 1, 3 * j + 2])
            .collect();
        Self {
            dofs,
            stiffness,
            profile,
        }
    }

    /// $(\psi, \psi', \psi'')$ at length `l`.
    fn psi(&self, l: f64) -> (f64, f64, f64) {
        let k = self.stiffness;
        match self.profile {
            Profile::Hookean { rest } => (0.5 * k * (l - rest).powi(2), k * (l - rest), k),
            Profile::Quartic => (0.25 * k * l.powi(4), k * l.powi(3), 3.0 * k * l * l),
        }
    }
}

fn spring_vector(x_e: &[f64]) -> Vector3<f64> {
    Vector3::new(x_e[0] - x_e[3], x_e[1] - x_e[4], x_e[2] - x_e[5])
}

impl ElementEnergy for Springs {
    fn num_elements(&self) -> usize {
        self.dofs.len()
    }
    fn element_dofs(&self, e: usize) -> &[usize] {
        &self.dofs[e]
    }
    fn element_value(&self, _e: usize, x_e: &[f64]) -> f64 {
        self.psi(spring_vector(x_e).norm()).0
    }
    fn element_gradient_into(&self, _e: usize, x_e: &[f64], grad: &mut [f64]) {
        let d = spring_vector(x_e);
        let l = d.norm();
        let g = d * (self.psi(l).1 / l);
        for k in 0..3 {
            grad[k] = g[k];
            grad[k + 3] = -g[k];
        }
    }
    fn element_hessian_into(&self, _e: usize, x_e: &[f64], mut hess: DMatrixViewMut<'_, f64>) {
        let d = spring_vector(x_e);
        let l = d.norm();
        let u = d / l;
        let (_, dpsi, ddpsi) = self.psi(l);
        let uu = u * u.transpose();
        let block: Matrix3<f64> = uu * ddpsi + (Matrix3::identity() - uu) * (dpsi / l);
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

/// Quadratic anchors $\tfrac{w}{2}\|x_i - p_i\|^2$ of points to targets.
#[derive(Debug, Clone)]
pub struct Anchors {
    pub dofs: Vec<[usize; 3]>,
    pub targets: Vec<[f64; 3]>,
    pub weight: f64,
}

impl Anchors {
    pub fn new(points: &[usize], targets: Vec<[f64; 3]>, weight: f64) -> Self {
        Self {
            dofs: points
                .iter()
                .map(|&i| [3 * i, 3 * i + 1, 3 * i + 2])
                .collect(),
            targets,
            weight,
        }
    }
}

impl ElementEnergy for Anchors {
    fn num_elements(&self) -> usize {
        self.dofs.len()
    }
    fn element_dofs(&self, e: usize) -> &[usize] {
        &self.dofs[e]
    }
    fn element_value(&self, e: usize, x_e: &[f64]) -> f64 {
        let p = self.targets[e];
        0.5 * self.weight * (0..3).map(|k| (x_e[k] - p[k]).powi(2)).sum::<f64>()
    }
    fn element_gradient_into(&self, e: usize, x_e: &[f64], grad: &mut [f64]) {
        for k in 0..3 {
            grad[k] = self.weight * (x_e[k] - self.targets[e][k]);
        }
    }
    fn element_hessian_into(&self, _e: usize, _x_e: &[f64], mut hess: DMatrixViewMut<'_, f64>) {
        for k in 0..3 {
            hess[(k, k)] = self.weight;
        }
    }
}

/// `num_pairs` distinct random pairs of `num_points` points.
pub fn random_pairs(num_points: usize, num_pairs: usize, rng: &mut Pcg64) -> Vec<(usize, usize)> {
    let mut pairs = Vec::with_capacity(num_pairs);
    while pairs.len() < num_pairs {
        let (i, j) = (
            rng.random_range(0..num_points),
            rng.random_range(0..num_points),
        );
        if i != j && !pairs.contains(&(i, j)) && !pairs.contains(&(j, i)) {
            pairs.push((i, j));
        }
    }
    pairs
}

pub fn random_positions(num_points: usize, rng: &mut Pcg64) -> Vec<f64> {
    (0..3 * num_points)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect()
}

/// Springs between random pairs plus anchors of every point to its start
/// position: a typical small test system.
pub fn spring_system(
    num_points: usize,
    num_pairs: usize,
    profile: Profile,
    anchor_weight: f64,
    seed: u64,
) -> (EnergySum<Springs, Anchors>, Vec<f64>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let pairs = random_pairs(num_points, num_pairs, &mut rng);
    let x = random_positions(num_points, &mut rng);
    let points: Vec<usize> = (0..num_points).collect();
    let targets = (0..num_points)
        .map(|i| [x[3 * i], x[3 * i + 1], x[3 * i + 2]])
        .collect();
    let energy = EnergySum::new(
        Springs::new(&pairs, 2.0, profile),
        Anchors::new(&points, targets, anchor_weight),
    );
    (energy, x)
}

/// Dense full Hessian by looping over elements: the reference assembly.
pub fn dense_hessian<E: ElementEnergy>(energy: &E, x: &[f64]) -> DMatrix<f64> {
    let n = x.len();
    let mut h = DMatrix::zeros(n, n);
    for e in 0..energy.num_elements() {
        let dofs = energy.element_dofs(e);
        let x_e: Vec<f64> = dofs.iter().map(|&d| x[d]).collect();
        let mut h_e = DMatrix::zeros(dofs.len(), dofs.len());
        energy.element_hessian_into(e, &x_e, h_e.as_view_mut());
        for (a, &da) in dofs.iter().enumerate() {
            for (b, &db) in dofs.iter().enumerate() {
                h[(da, db)] += h_e[(a, b)];
            }
        }
    }
    h
}

fn dense_gradient<E: ElementEnergy>(energy: &E, x: &[f64]) -> Vec<f64> {
    let mut g = vec![0.0; x.len()];
    for e in 0..energy.num_elements() {
        let dofs = energy.element_dofs(e);
        let x_e: Vec<f64> = dofs.iter().map(|&d| x[d]).collect();
        let mut g_e = vec![0.0; dofs.len()];
        energy.element_gradient_into(e, &x_e, &mut g_e);
        for (a, &d) in dofs.iter().enumerate() {
            g[d] += g_e[a];
        }
    }
    g
}

/// Relative max-norm difference of two matrices.
fn rel_diff(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).amax() / b.amax().max(1.0)
}

fn perturbed(x: &[f64], seed: u64, scale: f64) -> Vec<f64> {
    let mut rng = Pcg64::seed_from_u64(seed);
    x.iter()
        .map(|v| v + scale * rng.random_range(-1.0..1.0))
        .collect()
}

// FD tolerances: central differences of these O(1)-scaled energies reach
// about 1e-9 relative at the best h (truncation ~h², rounding ~ε/h), so 1e-6
// catches any wrong derivative term while leaving margin.
const FD_TOL: f64 = 1e-6;

#[test]
fn element_derivatives_match_finite_differences() {
    let springs = Springs::new(&[(0, 1)], 1.5, Profile::Hookean { rest: 0.7 });
    let quartic = Springs::new(&[(0, 1)], 1.5, Profile::Quartic);
    let x_e = [0.3, -0.2, 0.5, -0.4, 0.1, 0.9];
    for (k, energy) in [springs, quartic].iter().enumerate() {
        let g = check_element_gradient(energy, 0, &x_e, 11 + k as u64);
        g.assert_ok(FD_TOL);
        assert!(g.second_order_observed(), "{g:?}");
        let h = check_element_hessian(energy, 0, &x_e, 12 + k as u64);
        h.assert_ok(FD_TOL);
        assert!(h.second_order_observed(), "{h:?}");
    }
}

#[test]
fn assembled_derivatives_match_finite_differences_and_dense_reference() {
    let (energy, x0) = spring_system(12, 30, Profile::Hookean { rest: 0.8 }, 0.5, 1);
    let pattern = HessianPattern::new(&energy, x0.len());
    let mut assembler = Assembler::new(pattern.clone());
    let mut values = pattern.new_values();
    let mut grad = vec![0.0; x0.len()];
    // One pattern, several refills at different states.
    for (k, x) in [x0.clone(), perturbed(&x0, 2, 0.3), perturbed(&x0, 3, 0.6)]
        .iter()
        .enumerate()
    {
        check_energy_gradient(&energy, &pattern, x, 20 + k as u64).assert_ok(FD_TOL);
        check_energy_hessian(&energy, &pattern, x, 30 + k as u64).assert_ok(FD_TOL);

        assembler.hessian_into(&energy, x, PsdProjection::None, &mut values);
        // Same terms, possibly different summation order: 1e-13 relative.
        assert!(rel_diff(&pattern.to_dense(&values), &dense_hessian(&energy, x)) < 1e-13);

        assembler.gradient_into(&energy, x, &mut grad);
        let reference = dense_gradient(&energy, x);
        for (a, b) in grad.iter().zip(&reference) {
            assert!((a - b).abs() <= 1e-13 * (1.0 + b.abs()));
        }
        assert_eq!(grad, assemble_gradient(&energy, x));

        let direct: f64 = (0..energy.num_elements())
            .map(|e| {
                let x_e: Vec<f64> = energy.element_dofs(e).iter().map(|&d| x[d]).collect();
                energy.element_value(e, &x_e)
            })
            .sum();
        let value = assembler.value(&energy, x);
        assert!((value - direct).abs() <= 1e-13 * direct.abs());
        assert_eq!(value.to_bits(), assemble_value(&energy, x).to_bits());
    }
}

#[test]
fn pattern_is_lower_triangle_with_diagonal_and_union_of_stencils() {
    let (energy, x) = spring_system(10, 15, Profile::Quartic, 1.0, 4);
    let pattern = HessianPattern::new(&energy, x.len());
    let s = pattern.symbolic();
    let dense = dense_hessian(&energy, &x);
    let mut count = 0;
    for j in 0..pattern.num_free() {
        let rows = &s.row_idx()[s.col_ptr()[j]..s.col_ptr()[j + 1]];
        assert_eq!(rows[0], j, "column {j} starts with its diagonal");
        assert!(
            rows.windows(2).all(|w| w[0] < w[1]),
            "rows sorted and unique"
        );
        count += rows.len();
    }
    // Exactly the lower-triangle entries that some element touches.
    let structural = (0..x.len())
        .flat_map(|j| (j..x.len()).map(move |i| (i, j)))
        .filter(|&(i, j)| i == j || dense[(i, j)] != 0.0)
        .count();
    assert_eq!(count, structural);
    assert_eq!(pattern.nnz(), count);
}

#[test]
fn assembly_is_bitwise_identical_for_one_and_two_threads() {
    // 3000 springs: far above the 64-element leaves, so the work is split.
    let (energy, x) = spring_system(400, 3000, Profile::Hookean { rest: 0.5 }, 0.1, 5);
    let pattern = HessianPattern::with_removed_dofs(&energy, x.len(), &[0, 1, 2, 50]);
    let run = |threads: usize, cap: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut assembler = Assembler::with_hessian_buffer(pattern.clone(), cap);
            let mut values = pattern.new_values();
            let mut grad = vec![0.0; x.len()];
            assembler.hessian_into(&energy, &x, PsdProjection::Abs, &mut values);
            assembler.gradient_into(&energy, &x, &mut grad);
            let value = assembler.value(&energy, &x);
            // The one-pass variant: the same values, the energy summed per
            // batch.
            let (mut fused_values, mut fused_grad) = (pattern.new_values(), vec![0.0; x.len()]);
            let fused = assembler.value_gradient_hessian_into(
                &energy,
                &x,
                PsdProjection::Abs,
                &mut fused_grad,
                &mut fused_values,
            );
            assert_eq!(fused_values, values);
            assert_eq!(fused_grad, grad);
            assert!((fused - value).abs() <= 1e-13 * value.abs());
            if cap == usize::MAX {
                assert_eq!(fused.to_bits(), value.to_bits());
            }
            (values, grad, value.to_bits(), fused.to_bits())
        })
    };
    let one = run(1, usize::MAX);
    let two = run(2, usize::MAX);
    let bits = |v: &[f64]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&one.0), bits(&two.0), "Hessian values differ");
    assert_eq!(bits(&one.1), bits(&two.1), "gradients differ");
    assert_eq!(one.2, two.2, "energies differ");
    // Batching the element Hessians (here ~100 elements per batch) does not
    // change the scatter order either.
    let batched = run(2, 36 * 100);
    assert_eq!(bits(&one.0), bits(&batched.0));
    assert_eq!(one.3, two.3, "one-pass energies differ");
    assert_eq!(batched.3, run(1, 36 * 100).3, "batched energies differ");
}

#[test]
fn removed_dofs_drop_rows_and_columns() {
    let (energy, x) = spring_system(8, 14, Profile::Hookean { rest: 0.6 }, 0.3, 6);
    // Pin point 0 entirely and the z DOF of point 3 (given unsorted, repeated).
    let removed = [2, 0, 11, 1, 0];
    let pattern = HessianPattern::with_removed_dofs(&energy, x.len(), &removed);
    assert_eq!(pattern.num_dofs(), 24);
    assert_eq!(pattern.num_free(), 20);
    assert_eq!(pattern.reduced_index(0), None);
    assert_eq!(pattern.reduced_index(11), None);
    assert_eq!(pattern.reduced_index(3), Some(0));
    assert_eq!(pattern.reduced_index(12), Some(8));
    let free = pattern.free_dofs().to_vec();
    assert!(free.windows(2).all(|w| w[0] < w[1]));

    let mut assembler = Assembler::new(pattern.clone());
    let mut values = pattern.new_values();
    assembler.hessian_into(&energy, &x, PsdProjection::None, &mut values);
    let full = dense_hessian(&energy, &x);
    let reduced = DMatrix::from_fn(free.len(), free.len(), |i, j| full[(free[i], free[j])]);
    assert!(rel_diff(&pattern.to_dense(&values), &reduced) < 1e-13);

    // Symmetric mat-vec on the lower triangle equals the dense product.
    let v: Vec<f64> = (0..free.len()).map(|i| (i as f64 * 0.7).sin()).collect();
    let mut y = vec![0.0; free.len()];
    pattern.sym_mul_into(&values, &v, &mut y);
    let dense_y = &reduced * nalgebra::DVector::from_column_slice(&v);
    for (a, b) in y.iter().zip(dense_y.iter()) {
        assert!((a - b).abs() <= 1e-13 * (1.0 + b.abs()));
    }

    // The gradient stays full length (pinned entries are reaction forces).
    let mut grad = vec![0.0; x.len()];
    assembler.gradient_into(&energy, &x, &mut grad);
    assert_eq!(grad, assemble_gradient(&energy, &x));
    check_energy_hessian(&energy, &pattern, &perturbed(&x, 7, 0.2), 40).assert_ok(FD_TOL);
}

#[test]
fn psd_projection_makes_element_blocks_semidefinite() {
    // Compressed Hookean springs (rest length 3 > all current lengths) have
    // negative transverse curvature: the exact Hessian is indefinite.
    let (energy, x) = spring_system(10, 20, Profile::Hookean { rest: 3.0 }, 0.0, 8);
    let pattern = HessianPattern::new(&energy, x.len());
    let mut assembler = Assembler::new(pattern.clone());
    let mut values = pattern.new_values();
    let min_eig = |values: &[f64]| {
        SymmetricEigen::new(pattern.to_dense(values))
            .eigenvalues
            .min()
    };
    assembler.hessian_into(&energy, &x, PsdProjection::None, &mut values);
    assert!(min_eig(&values) < -0.1, "test needs an indefinite Hessian");
    let scale = pattern.to_dense(&values).amax();
    // Eigen-decomposition rounding: ~1e-13 of the entry scale.
    for projection in [PsdProjection::Abs, PsdProjection::Clamp(0.0)] {
        assembler.hessian_into(&energy, &x, projection, &mut values);
        assert!(min_eig(&values) >= -1e-12 * scale, "{projection:?}");
    }
    // A clamp floor shows up in every element block: the smallest
    // eigenvalue of one projected spring block is the floor.
    let single = Springs::new(&[(0, 1)], 2.0, Profile::Hookean { rest: 3.0 });
    let x_e = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0];
    let p = HessianPattern::new(&single, 6);
    let mut a = Assembler::new(p.clone());
    let mut v = p.new_values();
    a.hessian_into(&single, &x_e, PsdProjection::Clamp(0.25), &mut v);
    let eig = SymmetricEigen::new(p.to_dense(&v)).eigenvalues;
    assert!((eig.min() - 0.25).abs() < 1e-12, "{eig}");
    // A PSD block is left exactly as it was.
    let stretched = [0.0, 0.0, 0.0, 5.0, 0.0, 0.0];
    let mut exact = p.new_values();
    a.hessian_into(&single, &stretched, PsdProjection::None, &mut exact);
    a.hessian_into(&single, &stretched, PsdProjection::Abs, &mut v);
    assert_eq!(exact, v);
}

#[test]
fn energy_sum_concatenates_elements() {
    let (energy, x) = spring_system(6, 8, Profile::Quartic, 1.0, 9);
    assert_eq!(energy.num_elements(), 8 + 6);
    assert_eq!(energy.element_dofs(8), &[0, 1, 2]);
    let total = assemble_value(&energy, &x);
    let parts = assemble_value(&energy.first, &x) + assemble_value(&energy.second, &x);
    assert!((total - parts).abs() <= 1e-14 * parts.abs());
    // A reference implements the trait too, so terms can be borrowed.
    let borrowed = EnergySum::new(&energy.first, &energy.second);
    assert_eq!(
        assemble_gradient(&borrowed, &x),
        assemble_gradient(&energy, &x)
    );
}
