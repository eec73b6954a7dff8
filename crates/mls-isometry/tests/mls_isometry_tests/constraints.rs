//! Constraint values and derivatives (thesis eq. 3.2) against finite
//! differences; invariance; the isometric cylinder.

use geom_common::testing::{check_gradient, check_hessian};
use mls_isometry::constraints::{ConstraintSet, constraint_values, max_violation};
use mls_isometry::{EdgeConstraints, IsometryForm};
use nalgebra::{DMatrix, Vector3};

use super::*;

/// The global gradient of `Σ_r w_r g_r` of group `g`.
fn weighted_gradient(set: &dyn ConstraintSet, g: usize, y: &[Vector3<f64>], w: &[f64]) -> Vec<f64> {
    let nodes = set.nodes(g);
    let rows = set.rows();
    let mut values = vec![0.0; rows];
    let mut jac = vec![0.0; rows * 3 * nodes.len()];
    set.evaluate(g, y, &mut values, &mut jac);
    let mut out = vec![0.0; 3 * y.len()];
    for r in 0..rows {
        for (a, &node) in nodes.iter().enumerate() {
            for k in 0..3 {
                out[3 * node + k] += w[r] * jac[r * 3 * nodes.len() + 3 * a + k];
            }
        }
    }
    out
}

fn weighted_value(set: &dyn ConstraintSet, g: usize, y: &[Vector3<f64>], w: &[f64]) -> f64 {
    let nodes = set.nodes(g);
    let mut values = vec![0.0; set.rows()];
    let mut jac = vec![0.0; set.rows() * 3 * nodes.len()];
    set.evaluate(g, y, &mut values, &mut jac);
    values.iter().zip(w).map(|(v, w)| v * w).sum()
}

fn hessian_times(
    set: &dyn ConstraintSet,
    g: usize,
    y: &[Vector3<f64>],
    w: &[f64],
    d: &[f64],
) -> Vec<f64> {
    let nodes = set.nodes(g);
    let mut h = DMatrix::zeros(3 * nodes.len(), 3 * nodes.len());
    set.hessian(g, y, w, h.as_view_mut());
    let local: Vec<f64> = nodes
        .iter()
        .flat_map(|&a| [d[3 * a], d[3 * a + 1], d[3 * a + 2]])
        .collect();
    let hd = h * nalgebra::DVector::from_vec(local);
    let mut out = vec![0.0; d.len()];
    for (a, &node) in nodes.iter().enumerate() {
        for k in 0..3 {
            out[3 * node + k] += hd[3 * a + k];
        }
    }
    out
}

/// Checks every row of a few groups: gradient and Hessian to 1e-6 relative.
fn check_set(set: &dyn ConstraintSet, y: &[Vector3<f64>], groups: &[usize]) {
    let x = flatten(y);
    for &g in groups {
        for r in 0..set.rows() {
            let mut w = vec![0.0; set.rows()];
            w[r] = 1.0;
            check_gradient(
                |x| weighted_value(set, g, &unflatten(x), &w),
                |x| weighted_gradient(set, g, &unflatten(x), &w),
                &x,
                17 + g as u64,
            )
            .assert_ok(1e-6);
        }
        let w = [0.7, -1.3, 0.4];
        let w = &w[..set.rows()];
        check_hessian(
            |x| weighted_gradient(set, g, &unflatten(x), w),
            |x, d| hessian_times(set, g, &unflatten(x), w, d),
            &x,
            None,
            31 + g as u64,
        )
        .assert_ok(1e-6);
    }
}

#[test]
fn mls_gradients_and_hessians_match_finite_differences() {
    let mesh = sheet(1.0, 5, 0.3, 3);
    let (samples, c) = mls(&mesh, 1);
    let y = perturbed(&onto_cylinder(samples.rest_positions(), 0.4), 0.03, 5);
    // corner, edge and interior samples
    check_set(&c, &y, &[0, 3, 14, 20, 35]);
}

#[test]
fn deviator_form_gradients_and_hessians_match_finite_differences() {
    let mesh = sheet(1.0, 5, 0.3, 3);
    let (samples, c) = mls(&mesh, 1);
    let c = c.with_form(IsometryForm::TraceDeviator);
    let y = perturbed(&onto_cylinder(samples.rest_positions(), 0.4), 0.03, 5);
    check_set(&c, &y, &[0, 3, 14, 20, 35]);
}

#[test]
fn deviator_form_has_the_same_zero_set_and_a_regular_second_constraint() {
    // On a uniaxial stretch F = diag(1 + e, 1) (embedded), g_det grows like
    // e while g_tr = 0 is violated; on a pure shear of the strain (principal
    // stretches 1 ± e with tr fixed to first order) g_det = O(e²) but g_dev
    // = O(e): its slope at the isometric state does not vanish.
    let mesh = sheet(1.0, 4, 0.0, 1);
    let (samples, thesis) = mls(&mesh, 1);
    let deviator = thesis.clone().with_form(IsometryForm::TraceDeviator);
    let rest = samples.rest_positions();
    let second = |set: &dyn ConstraintSet, y: &[Vector3<f64>]| {
        constraint_values(set, y)
            .chunks(2)
            .map(|g| g[1].abs())
            .fold(0.0, f64::max)
    };
    for set in [&thesis as &dyn ConstraintSet, &deviator] {
        assert!(constraint_values(set, rest).iter().all(|g| g.abs() < 1e-12));
        let (v, _) = max_violation(set, &rigid(rest));
        assert!(v < 1e-12);
    }
    let sheared = |e: f64| -> Vec<Vector3<f64>> {
        rest.iter()
            .map(|p| Vector3::new(p.x * (1.0 + e), p.y * (1.0 - e), p.z))
            .collect()
    };
    let (small, large) = (sheared(1e-4), sheared(1e-3));
    let rate = |set: &dyn ConstraintSet| (second(set, &large) / second(set, &small)).log10();
    // Ten times the strain: g_det (thesis eq. 3.2) ≈ 100×, g_dev ≈ 10×.
    assert!(
        (rate(&thesis) - 2.0).abs() < 0.05,
        "g_det rate {}",
        rate(&thesis)
    );
    assert!(
        (rate(&deviator) - 1.0).abs() < 0.05,
        "g_dev rate {}",
        rate(&deviator)
    );
}

#[test]
fn mls_gradient_is_the_closed_form_of_eq_3_2() {
    // ∇g_tr = 2F (XWXᵀ)⁻¹XW: for neighbour j the column is 2F (XWXᵀ)⁻¹ X_j m_j.
    let mesh = sheet(1.0, 4, 0.2, 9);
    let (samples, c) = mls(&mesh, 1);
    let y = perturbed(samples.rest_positions(), 0.05, 2);
    let i = 12;
    let nb = samples.neighbourhoods().neighbours(i);
    let xs = samples.rest_coordinates().coordinates(i);
    let m = samples.masses();
    let mut moment = nalgebra::Matrix2::zeros();
    for (a, &j) in nb.iter().enumerate() {
        moment += xs[a] * xs[a].transpose() * m[j];
    }
    let inv = moment.try_inverse().unwrap();
    let f = c.deformation_gradient(i, &y);
    let cc = f.transpose() * f;
    let adj = nalgebra::Matrix2::new(cc[(1, 1)], -cc[(0, 1)], -cc[(1, 0)], cc[(0, 0)]);
    let mut values = [0.0; 2];
    let mut jac = vec![0.0; 2 * 3 * (nb.len() + 1)];
    c.evaluate(i, &y, &mut values, &mut jac);
    let row = 3 * (nb.len() + 1);
    for (a, &j) in nb.iter().enumerate() {
        let tr = f * inv * xs[a] * (2.0 * m[j]);
        let det = f * adj * inv * xs[a] * (2.0 * m[j]);
        for k in 0..3 {
            assert!((jac[3 * (a + 1) + k] - tr[k]).abs() < 1e-12);
            assert!((jac[row + 3 * (a + 1) + k] - det[k]).abs() < 1e-12);
        }
    }
    assert!((values[0] - (cc.trace() - 2.0)).abs() < 1e-12);
    assert!((values[1] - (cc.determinant() - 1.0)).abs() < 1e-12);
}

#[test]
fn edge_gradients_and_hessians_match_finite_differences() {
    let mesh = sheet(1.0, 4, 0.3, 3);
    let c = EdgeConstraints::from_mesh(&mesh).unwrap();
    let y = perturbed(mesh.positions(), 0.05, 8);
    check_set(&c, &y, &[0, 7, 20]);
}

#[test]
fn constraints_vanish_under_rigid_motions_and_are_invariant() {
    let mesh = sheet(1.0, 6, 0.3, 4);
    let (samples, c) = mls(&mesh, 2);
    let e = EdgeConstraints::from_mesh(&mesh).unwrap();
    let moved = rigid(samples.rest_positions());
    for set in [&c as &dyn ConstraintSet, &e] {
        let (v, _) = max_violation(set, &moved);
        assert!(v < 1e-12, "violation at a rigid motion {v}");
        assert!(
            constraint_values(set, &moved)
                .iter()
                .all(|g| g.abs() < 1e-12)
        );
        // At a deformed state, values do not change under a rigid motion.
        let y = perturbed(samples.rest_positions(), 0.05, 1);
        let a = constraint_values(set, &y);
        let b = constraint_values(set, &rigid(&y));
        for (p, q) in a.iter().zip(&b) {
            assert!((p - q).abs() < 1e-12);
        }
    }
}

/// Largest MLS and edge violations of the isometric cylinder wrap of an
/// irregular sheet with `cells` cells.
fn cylinder_violations(cells: usize) -> (f64, f64) {
    let mesh = sheet(1.0, cells, 0.3, 11);
    let (samples, c) = mls(&mesh, 1);
    let y = onto_cylinder(samples.rest_positions(), 0.5);
    let e = EdgeConstraints::from_mesh(&mesh).unwrap();
    (max_violation(&c, &y).0, max_violation(&e, &y).0)
}

#[test]
fn isometric_cylinder_leaves_mls_constraints_at_second_order() {
    // Halving h divides the MLS violation by ≈ 4: asserted > 3 (observed in
    // docs/isometry.md).
    let (coarse, _) = cylinder_violations(8);
    let (fine, _) = cylinder_violations(16);
    let rate = (coarse / fine).log2();
    assert!(rate > 1.6, "rate {rate}: {coarse:e} → {fine:e}");
}

/// The local `3n × 3n` matrix of `f` for group `g`.
fn local(
    set: &dyn ConstraintSet,
    g: usize,
    f: impl FnOnce(nalgebra::DMatrixViewMut<'_, f64>),
) -> DMatrix<f64> {
    let m = 3 * set.nodes(g).len();
    let mut h = DMatrix::zeros(m, m);
    f(h.as_view_mut());
    h
}

/// Symmetric, positive semidefinite, and zero on rigid translations (1e-10
/// relative).
fn assert_psd_and_translation_free(k: &DMatrix<f64>) {
    let scale = k.amax().max(f64::MIN_POSITIVE);
    assert!((k - k.transpose()).amax() < 1e-12 * scale);
    let smallest = k.clone().symmetric_eigen().eigenvalues.min();
    assert!(smallest > -1e-10 * scale, "eigenvalue {smallest:e}");
    for axis in 0..3 {
        let t = DMatrix::from_fn(k.nrows(), 1, |i, _| if i % 3 == axis { 1.0 } else { 0.0 });
        assert!((k * t).amax() < 1e-10 * scale);
    }
}

#[test]
fn geometric_stiffness_is_the_psd_part_the_constraint_forces_determine() {
    let mesh = sheet(1.0, 6, 0.3, 4);
    let (samples, c) = mls(&mesh, 2);
    let y = perturbed(&onto_cylinder(samples.rest_positions(), 0.7), 0.02, 3);
    let g = 17;
    // λ_det = 0, λ_tr ≥ 0: S = λ_tr I and ∂²g_tr/∂F² = 2I, so the stress
    // stiffness is the whole weighted Hessian (1e-12 relative); λ_tr < 0
    // (compression) gives zero.
    let exact = local(&c, g, |h| c.hessian(g, &y, &[3.0, 0.0], h));
    let stiff = local(&c, g, |h| c.geometric_stiffness(g, &y, &[3.0, 0.0], h));
    assert!(
        (&stiff - &exact).amax() < 1e-12 * exact.amax(),
        "{stiff} {exact}"
    );
    let compressed = local(&c, g, |h| c.geometric_stiffness(g, &y, &[-3.0, 0.0], h));
    assert_eq!(compressed.amax(), 0.0);
    // At an isometric state only λ_tr + λ_det is determined by the force
    // (∂g_det/∂C = adj(C) = I = ∂g_tr/∂C), and the stiffness depends on
    // nothing else: λ = (5, −2) gives the same matrix as (3, 0).
    let iso = rigid(samples.rest_positions());
    let split = local(&c, g, |h| c.geometric_stiffness(g, &iso, &[5.0, -2.0], h));
    let sum = local(&c, g, |h| c.geometric_stiffness(g, &iso, &[3.0, 0.0], h));
    assert!((&split - &sum).amax() < 1e-10 * sum.amax());
    // The weighted Hessian itself does depend on the split there.
    let h_split = local(&c, g, |h| c.hessian(g, &iso, &[5.0, -2.0], h));
    let h_sum = local(&c, g, |h| c.hessian(g, &iso, &[3.0, 0.0], h));
    assert!((&h_split - &h_sum).amax() > 1e-3 * h_sum.amax());
    // Any multipliers, both forms: symmetric, PSD, translation free.
    for form in [IsometryForm::TraceDeterminant, IsometryForm::TraceDeviator] {
        let c = c.clone().with_form(form);
        for (g, lambda) in [(0, [6.0, -2.0]), (17, [-1.0, 4.0]), (30, [0.5, 0.5])] {
            let k = local(&c, g, |h| c.geometric_stiffness(g, &y, &lambda, h));
            assert!(k.amax() > 0.0, "{form:?} {g}");
            assert_psd_and_translation_free(&k);
        }
    }
    // Edges: the default is Σ λ ∇²g with negative eigenvalues dropped, so
    // the Hessian itself under tension and zero under compression.
    let e = EdgeConstraints::from_mesh(&mesh).unwrap();
    let y = perturbed(mesh.positions(), 0.05, 8);
    let tension = local(&e, 7, |h| e.geometric_stiffness(7, &y, &[2.0], h));
    let exact = local(&e, 7, |h| e.hessian(7, &y, &[2.0], h));
    assert!((&tension - &exact).amax() < 1e-12 * exact.amax());
    assert_psd_and_translation_free(&tension);
    let compression = local(&e, 7, |h| e.geometric_stiffness(7, &y, &[-2.0], h));
    assert!(compression.amax() < 1e-12 * exact.amax());
}
