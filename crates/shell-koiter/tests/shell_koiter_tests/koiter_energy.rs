//! The Koiter energy: derivatives against finite differences, zero at rest,
//! invariance under rigid motions and relabelling, and the mid-edge second
//! form on cylinders and spheres.

use geom_common::TriMesh;
use geom_common::assembly::{Assembler, ElementEnergy, HessianPattern};
use geom_common::generators::{self, DiagonalPattern};
use geom_common::testing::{
    check_element_gradient, check_element_hessian, check_energy_gradient, check_energy_hessian,
};
use nalgebra::{Matrix2, Rotation3, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use shell_koiter::fundamental_forms::{first_fundamental_form, second_fundamental_form};
use shell_koiter::{KoiterShell, MidEdgeNormals, ShapeOperator, ShellRestState, StVK};

const NORMALS: [MidEdgeNormals; 2] = [MidEdgeNormals::AreaWeighted, MidEdgeNormals::UnitAverage];

/// A small jittered grid: interior and boundary faces, irregular triangles.
pub(super) fn sheet() -> TriMesh {
    let grid = generators::grid(1.0, 0.8, 4, 3, DiagonalPattern::Alternating).unwrap();
    generators::jitter_interior(&grid, 0.3, 5).unwrap()
}

/// A rest state with non-Euclidean ā (random SPD perturbation of a⁰) and a
/// non-zero b̄, thickness 0.1 so stretching and bending are of similar size.
pub(super) fn perturbed_rest(mesh: &TriMesh, seed: u64) -> ShellRestState {
    let mut rng = Pcg64::seed_from_u64(seed);
    let (a0, _) = shell_koiter::rest_state::rest_forms_of(mesh, MidEdgeNormals::AreaWeighted);
    let a_bar: Vec<Matrix2<f64>> = a0
        .iter()
        .map(|a| {
            let s = 1.0 + rng.random_range(-0.2..0.2);
            let shear = rng.random_range(-0.05..0.05) * a.trace();
            a * s + Matrix2::new(0.0, shear, shear, 0.0)
        })
        .collect();
    let b_bar: Vec<Matrix2<f64>> = (0..mesh.num_faces())
        .map(|_| {
            let off = rng.random_range(-0.3..0.3);
            Matrix2::new(
                rng.random_range(-0.5..0.5),
                off,
                off,
                rng.random_range(-0.5..0.5),
            )
        })
        .collect();
    let n = mesh.num_faces();
    let material = StVK::new(1.0, 0.3);
    ShellRestState::try_new(a_bar, b_bar, vec![0.1; n], vec![material; n]).unwrap()
}

/// The sheet's positions bent and randomly perturbed out of plane.
pub(super) fn deformed(mesh: &TriMesh, seed: u64) -> Vec<f64> {
    let mut rng = Pcg64::seed_from_u64(seed);
    mesh.positions()
        .iter()
        .flat_map(|p| {
            let z = 0.3 * (2.0 * p.x).sin() + rng.random_range(-0.05..0.05);
            [
                p.x + rng.random_range(-0.05..0.05),
                p.y + rng.random_range(-0.05..0.05),
                z,
            ]
        })
        .collect()
}

pub(super) fn gather(energy: &KoiterShell, e: usize, x: &[f64]) -> Vec<f64> {
    energy.element_dofs(e).iter().map(|&d| x[d]).collect()
}

// Central differences of a smooth energy of unit-sized coordinates reach
// ~1e-9 relative error at the best step; 1e-6 leaves room for the
// conditioning of the bending term without hiding a wrong derivative (a
// missing term gives errors of order one).
pub(super) const FD_TOLERANCE: f64 = 1e-6;

#[test]
fn element_derivatives_match_finite_differences() {
    let mesh = sheet();
    let x = deformed(&mesh, 1);
    for normals in NORMALS {
        let energy = KoiterShell::new(&mesh, perturbed_rest(&mesh, 2), normals);
        let mut boundary_faces = 0;
        for e in 0..energy.num_elements() {
            let x_e = gather(&energy, e, &x);
            if x_e.len() < 18 {
                boundary_faces += 1;
            }
            let g = check_element_gradient(&energy, e, &x_e, 10 + e as u64);
            g.assert_ok(FD_TOLERANCE);
            assert!(g.second_order_observed(), "face {e}: {g:?}");
            let h = check_element_hessian(&energy, e, &x_e, 20 + e as u64);
            h.assert_ok(FD_TOLERANCE);
            assert!(h.second_order_observed(), "face {e}: {h:?}");
        }
        assert!(boundary_faces > 0, "the sheet has boundary faces to check");
    }
}

#[test]
fn assembled_derivatives_match_finite_differences() {
    let mesh = sheet();
    let x = deformed(&mesh, 3);
    for normals in NORMALS {
        let energy = KoiterShell::new(&mesh, perturbed_rest(&mesh, 4), normals);
        let pattern = HessianPattern::new(&energy, x.len());
        check_energy_gradient(&energy, &pattern, &x, 7).assert_ok(FD_TOLERANCE);
        check_energy_hessian(&energy, &pattern, &x, 8).assert_ok(FD_TOLERANCE);
    }
}

/// A curved, irregular closed surface and an open one with boundary.
pub(super) fn curved_meshes() -> Vec<TriMesh> {
    let sphere = generators::icosphere(1.0, 2).unwrap();
    let cylinder = generators::cylinder(0.5, 1.0, 12, 5).unwrap();
    vec![
        generators::jitter_interior(&sphere, 0.3, 1).unwrap(),
        cylinder,
    ]
}

#[test]
fn energy_and_gradient_vanish_at_rest() {
    for mesh in curved_meshes() {
        for normals in NORMALS {
            let rest =
                ShellRestState::from_rest_mesh(&mesh, normals, 0.05, StVK::new(1.0, 0.3)).unwrap();
            let energy = KoiterShell::new(&mesh, rest, normals);
            let x = mesh.flat_positions();
            let mut assembler = Assembler::new(HessianPattern::new(&energy, x.len()));
            assert!(assembler.value(&energy, &x).abs() < 1e-24);
            let mut g = vec![0.0; x.len()];
            assembler.gradient_into(&energy, &x, &mut g);
            // Gradient entries scale like E h ≈ 0.05 per unit strain; at rest
            // only round-off remains.
            let gmax = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(gmax < 1e-13, "{normals:?}: gradient {gmax:e} at rest");
        }
    }
}

fn total_energy(mesh: &TriMesh, rest: ShellRestState, normals: MidEdgeNormals, x: &[f64]) -> f64 {
    let energy = KoiterShell::new(mesh, rest, normals);
    Assembler::new(HessianPattern::new(&energy, x.len())).value(&energy, x)
}

#[test]
fn energy_is_invariant_under_rigid_motions() {
    let mesh = sheet();
    let x = deformed(&mesh, 5);
    let rotation = Rotation3::from_euler_angles(0.3, -1.1, 2.0);
    let shift = Vector3::new(0.7, -2.0, 5.0);
    let moved = super::rigidly_moved(&x, rotation, shift);
    for normals in NORMALS {
        let e0 = total_energy(&mesh, perturbed_rest(&mesh, 6), normals, &x);
        let e1 = total_energy(&mesh, perturbed_rest(&mesh, 6), normals, &moved);
        assert!(e0 > 1e-3, "a deformed sheet stores energy");
        assert!((e0 - e1).abs() < 1e-12 * e0, "{e0} vs {e1}");
    }
}

#[test]
fn energy_is_invariant_under_relabelling() {
    // Rest forms from a curved rest mesh (so b̄ ≠ 0 and is relabelled
    // consistently), energy at a deformed state; relabelling vertices and
    // rotating each face's corners must not change it.
    let rest_mesh =
        generators::jitter_interior(&generators::icosphere(1.0, 1).unwrap(), 0.3, 2).unwrap();
    let n = rest_mesh.num_vertices();
    let mut rng = Pcg64::seed_from_u64(9);
    let x: Vec<f64> = rest_mesh
        .positions()
        .iter()
        .flat_map(|p| {
            let q = p * 1.1 + Vector3::new(rng.random_range(-0.05..0.05), 0.3 * p.x * p.y, 0.0);
            [q.x, q.y, q.z]
        })
        .collect();
    // A seeded vertex permutation v ↦ perm[v]; faces rotated by f mod 3.
    let mut perm: Vec<usize> = (0..n).collect();
    perm.shuffle(&mut rng);
    let faces: Vec<[usize; 3]> = rest_mesh
        .faces()
        .iter()
        .enumerate()
        .map(|(f, t)| {
            let t = t.map(|v| perm[v]);
            match f % 3 {
                0 => t,
                1 => [t[1], t[2], t[0]],
                _ => [t[2], t[0], t[1]],
            }
        })
        .collect();
    let mut positions = vec![Vector3::zeros(); n];
    let mut y = vec![0.0; 3 * n];
    for v in 0..n {
        positions[perm[v]] = rest_mesh.positions()[v];
        y[3 * perm[v]..3 * perm[v] + 3].copy_from_slice(&x[3 * v..3 * v + 3]);
    }
    let relabelled = TriMesh::try_new(positions, faces).unwrap();
    for normals in NORMALS {
        let material = StVK::new(2.0, 0.25);
        let r0 = ShellRestState::from_rest_mesh(&rest_mesh, normals, 0.1, material).unwrap();
        let r1 = ShellRestState::from_rest_mesh(&relabelled, normals, 0.1, material).unwrap();
        let e0 = total_energy(&rest_mesh, r0, normals, &x);
        let e1 = total_energy(&relabelled, r1, normals, &y);
        assert!(e0 > 1e-3);
        assert!((e0 - e1).abs() < 1e-11 * e0, "{normals:?}: {e0} vs {e1}");
    }
}

/// Eigenvalues (smaller, larger) of a⁻¹b for every face whose stencil is
/// complete, with the mid-edge second form.
fn shape_operator_eigenvalues(mesh: &TriMesh, normals: MidEdgeNormals) -> Vec<(f64, f64)> {
    shape_operator_eigenvalues_of(mesh, |v, q, _| second_fundamental_form(v, q, normals))
}

/// Eigenvalues (smaller, larger) of a⁻¹b for every face whose stencil is
/// complete, with b = `second_form(vertices, opposite vertices, a)`.
pub(super) fn shape_operator_eigenvalues_of(
    mesh: &TriMesh,
    second_form: impl Fn(&[Vector3<f64>; 3], &[Option<Vector3<f64>>; 3], &Matrix2<f64>) -> Matrix2<f64>,
) -> Vec<(f64, f64)> {
    let x = mesh.positions();
    let opposite = mesh.topology().opposite_vertices();
    mesh.faces()
        .iter()
        .zip(opposite)
        .filter(|(_, opp)| opp.iter().all(Option::is_some))
        .map(|(face, opp)| {
            let v = face.map(|i| x[i]);
            let q = opp.map(|o| o.map(|i| x[i]));
            let a = first_fundamental_form(&v);
            let b = second_form(&v, &q, &a);
            // a⁻¹b is similar to the symmetric a^{-1/2} b a^{-1/2}, so its
            // eigenvalues are real: take them from the characteristic
            // polynomial.
            let s = a.try_inverse().unwrap() * b;
            let (tr, det) = (s.trace(), s.determinant());
            let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
            (0.5 * tr - disc, 0.5 * tr + disc)
        })
        .collect()
}

#[test]
fn second_form_of_a_cylinder_has_eigenvalues_minus_one_over_r_and_zero() {
    // On a fixed-diagonal cylinder every face is congruent and its stencil
    // symmetric, and the mid-edge operator is exact face by face: the
    // eigenvalues are −1/R and 0 to round-off at any resolution. With the
    // thesis' printed factor ½ instead of 2 they would be −1/(4R).
    let r = 0.5;
    for (around, along) in [(12, 5), (64, 32)] {
        let mesh = generators::cylinder(r, 1.0, around, along).unwrap();
        for normals in NORMALS {
            for (curved, flat) in shape_operator_eigenvalues(&mesh, normals) {
                assert!((curved + 1.0 / r).abs() < 1e-10, "{normals:?}: {curved}");
                assert!(flat.abs() < 1e-10, "{normals:?}: {flat}");
            }
        }
    }
}

#[test]
fn second_form_of_a_sphere_has_eigenvalue_minus_one_over_r_twice() {
    // Outward normals: b = −drᵀdn̂ = −a/R. On icospheres the face-averaged
    // eigenvalue error halves with each subdivision (first order: measured
    // 9.0 %, 5.2 %, 2.9 % for area-weighted normals at levels 3–5), while
    // the faces around the twelve valence-5 vertices keep an O(1) error of
    // about 24 %: the averaged mid-edge operator is not consistent there.
    // The mean curvature converges faster (0.1 % at level 5).
    let r = 2.0;
    for normals in NORMALS {
        let mut mean_errors = Vec::new();
        for subdivisions in [3, 4, 5] {
            let mesh = generators::icosphere(r, subdivisions).unwrap();
            let eig = shape_operator_eigenvalues(&mesh, normals);
            let n = eig.len() as f64;
            let err: f64 = eig
                .iter()
                .map(|(s, l)| ((s + 1.0 / r).abs()).max((l + 1.0 / r).abs()) * r)
                .sum::<f64>()
                / n;
            let mean_curvature = -eig.iter().map(|(s, l)| 0.5 * (s + l)).sum::<f64>() / n;
            mean_errors.push(err);
            if subdivisions == 5 {
                assert!(
                    (mean_curvature * r - 1.0).abs() < 2e-3,
                    "{normals:?}: H R = {}",
                    mean_curvature * r
                );
            }
        }
        assert!(mean_errors[2] < 0.03, "{normals:?}: {mean_errors:?}");
        assert!(
            mean_errors[1] < 0.65 * mean_errors[0] && mean_errors[2] < 0.65 * mean_errors[1],
            "{normals:?}: {mean_errors:?}"
        );
    }
}

/// Bending energy of the unit square mapped isometrically onto a cylinder
/// of radius ½ whose axis makes `theta` with the x axis, over the
/// continuum value (h³/12)(α/2 + β)κ² · area.
fn cylinder_energy_ratio(pattern: DiagonalPattern, n: usize, theta: f64) -> f64 {
    let (r, h, material) = (0.5, 0.01, StVK::new(1.0, 0.3));
    let continuum = h * h * h / 12.0 * (0.5 * material.alpha + material.beta) / (r * r);
    let mesh = generators::grid(1.0, 1.0, n, n, pattern).unwrap();
    let rest =
        ShellRestState::from_rest_mesh(&mesh, MidEdgeNormals::AreaWeighted, h, material).unwrap();
    let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
    let (axis, across) = ((theta.cos(), theta.sin()), (-theta.sin(), theta.cos()));
    let x: Vec<f64> = mesh
        .positions()
        .iter()
        .flat_map(|p| {
            let (px, py) = (p.x - 0.5, p.y - 0.5);
            let u = px * across.0 + py * across.1;
            let v = px * axis.0 + py * axis.1;
            let (s, c) = ((u / r).sin(), (u / r).cos());
            [
                r * s * across.0 + v * axis.0,
                r * s * across.1 + v * axis.1,
                r * (1.0 - c),
            ]
        })
        .collect();
    energy.energies(&x).1 / continuum
}

#[test]
fn averaged_midedge_bending_is_consistent_on_fixed_grids_only() {
    // Measured ratios at 16/32/64/128 cells per side (area-weighted normals):
    //   fixed,       θ = 0.3: 0.960 0.981 0.990 0.995 → 1 (boundary layer O(h))
    //   fixed,       θ = π/4: 0.999 1.000 1.000 1.000
    //   alternating, θ = 0.3: 1.147 1.177 1.193 1.200 → about 1.21
    //   alternating, θ = π/4: 1.599 1.625 1.637 1.644 → about 1.67
    // The checkerboard grids converge to the wrong energy: the averaged
    // operator is not consistent there, which the director formulations of
    // Grinspun et al. (2006) fix.
    use std::f64::consts::FRAC_PI_4;
    for theta in [0.3, FRAC_PI_4] {
        let coarse = (cylinder_energy_ratio(DiagonalPattern::Fixed, 32, theta) - 1.0).abs();
        let fine = (cylinder_energy_ratio(DiagonalPattern::Fixed, 64, theta) - 1.0).abs();
        assert!(
            fine < 0.011 && fine <= coarse,
            "fixed, θ = {theta}: {coarse} {fine}"
        );
    }
    let skew = cylinder_energy_ratio(DiagonalPattern::Alternating, 64, 0.3);
    assert!((skew - 1.19).abs() < 0.01, "alternating, θ = 0.3: {skew}");
    let diagonal = cylinder_energy_ratio(DiagonalPattern::Alternating, 64, FRAC_PI_4);
    assert!(
        (diagonal - 1.64).abs() < 0.01,
        "alternating, θ = π/4: {diagonal}"
    );
    let jack = cylinder_energy_ratio(DiagonalPattern::UnionJack, 64, FRAC_PI_4);
    assert!((jack - 1.64).abs() < 0.01, "union jack, θ = π/4: {jack}");
}

/// The bending part of element `e`'s Hessian: the energy is h·S + h³·B in
/// the thickness h, so two thicknesses separate B from the stretching S.
fn bending_hessian_of(
    mesh: &TriMesh,
    kind: shell_koiter::BendingHessian,
    e: usize,
    x: &[f64],
) -> nalgebra::DMatrix<f64> {
    let hessian = |h: f64| {
        let rest = perturbed_rest(mesh, 12);
        let n = mesh.num_faces();
        let a_bar = (0..n).map(|f| *rest.a_bar(f)).collect();
        let b_bar = (0..n).map(|f| *rest.b_bar(f)).collect();
        let rest =
            ShellRestState::try_new(a_bar, b_bar, vec![h; n], vec![*rest.material(0); n]).unwrap();
        let energy =
            KoiterShell::new(mesh, rest, MidEdgeNormals::AreaWeighted).with_bending_hessian(kind);
        let x_e = gather(&energy, e, x);
        let mut hess = nalgebra::DMatrix::zeros(x_e.len(), x_e.len());
        energy.element_hessian_into(e, &x_e, hess.as_view_mut());
        hess / h
    };
    let (h1, h2) = (0.1, 0.2);
    (hessian(h2) - hessian(h1)) / (h2 * h2 - h1 * h1)
}

#[test]
fn gauss_newton_bending_hessian_is_positive_semi_definite() {
    use shell_koiter::BendingHessian;
    let mesh = sheet();
    let x = deformed(&mesh, 11);
    let mut indefinite_exact = 0;
    for e in 0..mesh.num_faces() {
        let gn = bending_hessian_of(&mesh, BendingHessian::GaussNewton, e, &x);
        let exact = bending_hessian_of(&mesh, BendingHessian::Exact, e, &x);
        let scale = gn.norm().max(1e-300);
        // Separating B from two thicknesses costs a few digits of round-off.
        let min_gn = gn.symmetric_eigenvalues().min();
        assert!(
            min_gn > -1e-8 * scale,
            "face {e}: λ_min = {min_gn:e} (scale {scale:e})"
        );
        if exact.symmetric_eigenvalues().min() < -1e-6 * exact.norm() {
            indefinite_exact += 1;
        }
    }
    // The check means something: the exact bending Hessian is indefinite on
    // some faces of this bent, non-Euclidean sheet.
    assert!(indefinite_exact > 0);
}

#[test]
fn gauss_newton_bending_reaches_the_same_equilibrium() {
    use geom_common::assembly::PsdProjection;
    use shell_koiter::BendingHessian;
    use shell_koiter::dynamics::{ShellOptions, ShellSimulation};
    // The square rolled by b̄ = diag(2, 0) (see the dynamics tests), solved
    // with the exact and the Gauss–Newton bending Hessian: the Hessian only
    // steers Newton, so both reach the same minimiser to solver tolerance.
    let mesh = generators::grid(1.0, 1.0, 8, 8, DiagonalPattern::Fixed).unwrap();
    let x0 = mesh.positions();
    let (a_bar, b_bar): (Vec<_>, Vec<_>) = mesh
        .faces()
        .iter()
        .map(|f| {
            let (e1, e2) = (x0[f[1]] - x0[f[0]], x0[f[2]] - x0[f[0]]);
            let t = Matrix2::new(e1.x, e2.x, e1.y, e2.y);
            (
                t.transpose() * t,
                t.transpose() * Matrix2::new(2.0, 0.0, 0.0, 0.0) * t,
            )
        })
        .unzip();
    let n = mesh.num_faces();
    let rest =
        ShellRestState::try_new(a_bar, b_bar, vec![0.01; n], vec![StVK::new(1e5, 0.3); n]).unwrap();
    let solve = |kind| {
        let energy = KoiterShell::new(&mesh, rest.clone(), MidEdgeNormals::AreaWeighted)
            .with_bending_hessian(kind);
        let options = ShellOptions {
            projection: PsdProjection::Clamp(0.0),
            ..ShellOptions::default()
        };
        let mut sim =
            ShellSimulation::try_new(mesh.clone(), energy, mesh.flat_positions(), &[], options)
                .unwrap();
        let report = sim.solve_static().unwrap();
        (sim.positions().to_vec(), report.bending)
    };
    let (x_exact, e_exact) = solve(BendingHessian::Exact);
    let (x_gn, e_gn) = solve(BendingHessian::GaussNewton);
    assert!(
        (e_exact - e_gn).abs() < 1e-8 * e_exact,
        "{e_exact} vs {e_gn}"
    );
    let shape = |x: &[f64]| {
        x.chunks_exact(3)
            .map(|c| Vector3::new(c[0], c[1], c[2]))
            .collect::<Vec<_>>()
    };
    let (rms, _) = geom_common::alignment::aligned_distances(&shape(&x_gn), &shape(&x_exact));
    assert!(rms < 1e-6, "{rms:e}");
}

#[test]
fn one_pass_element_derivatives_equal_the_separate_ones() {
    use shell_koiter::{BendingHessian, ShapeOperator};
    let mesh = sheet();
    let positions = deformed(&mesh, 13);
    let operators = [
        ShapeOperator::AveragedMidEdge(MidEdgeNormals::AreaWeighted),
        ShapeOperator::AveragedMidEdge(MidEdgeNormals::UnitAverage),
        ShapeOperator::MidEdgeTan,
        ShapeOperator::MidEdgeSin,
    ];
    let mut rng = Pcg64::seed_from_u64(14);
    for operator in operators {
        for kind in [BendingHessian::Exact, BendingHessian::GaussNewton] {
            let energy =
                KoiterShell::with_shape_operator(&mesh, perturbed_rest(&mesh, 15), operator)
                    .with_bending_hessian(kind);
            let mut x = energy.initial_dofs(&positions);
            for theta in &mut x[positions.len()..] {
                *theta = rng.random_range(-0.3..0.3);
            }
            for e in 0..energy.num_elements() {
                let x_e = gather(&energy, e, &x);
                let n = x_e.len();
                let mut grad = vec![0.0; n];
                let mut hess = nalgebra::DMatrix::zeros(n, n);
                energy.element_gradient_into(e, &x_e, &mut grad);
                energy.element_hessian_into(e, &x_e, hess.as_view_mut());
                let value = energy.element_value(e, &x_e);
                let mut one_grad = vec![0.0; n];
                let mut one_hess = nalgebra::DMatrix::zeros(n, n);
                let one_value = energy.element_value_gradient_hessian_into(
                    e,
                    &x_e,
                    &mut one_grad,
                    one_hess.as_view_mut(),
                );
                // The same formulas; heights computed with or without their
                // Hessian (and first- or second-order dual numbers) round
                // differently, so 1e-12 relative.
                let scale = hess.amax();
                assert!(
                    (&one_hess - &hess).amax() <= 1e-12 * scale,
                    "{operator:?} {e}"
                );
                let g_scale = grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
                for (a, b) in one_grad.iter().zip(&grad) {
                    assert!((a - b).abs() <= 1e-12 * g_scale, "{operator:?} {e}");
                }
                assert!(
                    (one_value - value).abs() <= 1e-12 * value.abs(),
                    "{operator:?} {e}"
                );
            }
        }
    }
}

#[test]
fn pair_derivatives_equal_the_sum_of_the_two_shells() {
    // The damping energy's pattern: the same mesh and operator, another rest
    // state. Its derivatives share the edge heights with the elastic ones.
    let mesh = sheet();
    let positions = deformed(&mesh, 16);
    let operators = [
        ShapeOperator::AveragedMidEdge(MidEdgeNormals::AreaWeighted),
        ShapeOperator::AveragedMidEdge(MidEdgeNormals::UnitAverage),
        ShapeOperator::MidEdgeTan,
        ShapeOperator::MidEdgeSin,
        ShapeOperator::Hinge,
    ];
    let mut rng = Pcg64::seed_from_u64(17);
    for operator in operators {
        let first = KoiterShell::with_shape_operator(&mesh, perturbed_rest(&mesh, 18), operator);
        let mut second = first.clone();
        second.set_rest_state(perturbed_rest(&mesh, 19));
        let mut x = first.initial_dofs(&positions);
        for theta in &mut x[positions.len()..] {
            *theta = rng.random_range(-0.3..0.3);
        }
        for e in 0..first.num_elements() {
            let x_e = gather(&first, e, &x);
            let n = x_e.len();
            let mut grad = vec![0.0; n];
            let mut hess = nalgebra::DMatrix::zeros(n, n);
            let value =
                first.add_element_derivatives(e, &x_e, &mut grad, Some(&mut hess.as_view_mut()))
                    + second.add_element_derivatives(
                        e,
                        &x_e,
                        &mut grad,
                        Some(&mut hess.as_view_mut()),
                    );
            let mut pair_grad = vec![0.0; n];
            let mut pair_hess = nalgebra::DMatrix::zeros(n, n);
            let pair_value = first.add_pair_derivatives(
                Some(&second),
                e,
                &x_e,
                &mut pair_grad,
                Some(&mut pair_hess.as_view_mut()),
            );
            // Sums in another order: 1e-12 relative.
            assert!(
                (&pair_hess - &hess).amax() <= 1e-12 * hess.amax(),
                "{operator:?} {e}"
            );
            let g_scale = grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
            for (a, b) in pair_grad.iter().zip(&grad) {
                assert!((a - b).abs() <= 1e-12 * g_scale, "{operator:?} {e}");
            }
            assert!(
                (pair_value - value).abs() <= 1e-12 * value.abs(),
                "{operator:?} {e}"
            );
        }
    }
}

/// A jittered sheet with a valence-3 vertex: face 0 of the grid split into
/// three around its centroid, so next to the new vertex one vertex is
/// opposite two edges of a face.
fn sheet_with_valence_3_vertex() -> TriMesh {
    let base = sheet();
    let mut positions = base.positions().to_vec();
    let mut faces = base.faces().to_vec();
    let [a, b, c] = faces[0];
    let centre = (positions[a] + positions[b] + positions[c]) / 3.0;
    positions.push(centre);
    let m = positions.len() - 1;
    faces[0] = [a, b, m];
    faces.push([b, c, m]);
    faces.push([c, a, m]);
    TriMesh::try_new(positions, faces).unwrap()
}

#[test]
fn valence_3_vertices_share_a_stencil_slot() {
    let mesh = sheet_with_valence_3_vertex();
    let tetrahedron = TriMesh::try_new(
        vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.1),
            Vector3::new(0.2, 1.0, -0.1),
            Vector3::new(0.3, 0.3, 1.0),
        ],
        vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
    )
    .unwrap();
    for operator in [
        ShapeOperator::AveragedMidEdge(MidEdgeNormals::AreaWeighted),
        ShapeOperator::MidEdgeTan,
        ShapeOperator::Hinge,
    ] {
        let mut rng = Pcg64::seed_from_u64(32);
        let shaken: Vec<f64> = tetrahedron
            .positions()
            .iter()
            .flat_map(|p| [p.x, p.y, p.z])
            .map(|c| c + rng.random_range(-0.1..0.1))
            .collect();
        for (mesh, positions) in [(&mesh, deformed(&mesh, 32)), (&tetrahedron, shaken)] {
            let energy = KoiterShell::with_shape_operator(mesh, perturbed_rest(mesh, 31), operator);
            // Every stencil lists each DOF once (the pattern would panic).
            let x = energy.initial_dofs(&positions);
            let pattern = HessianPattern::new(&energy, x.len());
            check_energy_gradient(&energy, &pattern, &x, 33).assert_ok(FD_TOLERANCE);
            check_energy_hessian(&energy, &pattern, &x, 34).assert_ok(FD_TOLERANCE);
        }
    }
    // In the tetrahedron every face has one opposite vertex for its three
    // edges: 12 position DOFs per element.
    let energy = KoiterShell::new(
        &tetrahedron,
        perturbed_rest(&tetrahedron, 1),
        MidEdgeNormals::AreaWeighted,
    );
    assert!((0..4).all(|f| energy.element_dofs(f).len() == 12));
    // Zero energy and gradient at rest on the split sheet.
    let rest = ShellRestState::from_rest_mesh(
        &mesh,
        MidEdgeNormals::AreaWeighted,
        0.05,
        StVK::new(1.0, 0.3),
    )
    .unwrap();
    let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
    let x: Vec<f64> = mesh
        .positions()
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .collect();
    let (s, b) = energy.energies(&x);
    assert!(s.abs() < 1e-20 && b.abs() < 1e-20, "{s} {b}");
}
