//! The hinge-based shape operator of §2.6: derivatives of tan(θ/2), its
//! symmetry and invariances, rest angles recovered from b̄, and consistency
//! with the mid-edge operator on curved meshes.

use geom_common::TriMesh;
use geom_common::assembly::{Assembler, ElementEnergy, HessianPattern};
use geom_common::generators::{self, DiagonalPattern};
use geom_common::testing::{
    check_element_gradient, check_element_hessian, check_energy_gradient, check_energy_hessian,
    check_gradient, check_hessian,
};
use nalgebra::{Matrix2, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use shell_koiter::fundamental_forms::{
    edge_heights, first_fundamental_form, second_form_from_heights,
};
use shell_koiter::hinge::{
    half_angle_tangent, half_angle_tangent_derivatives, half_angle_tangent_generic,
    half_angle_tangent_gradient, hinge_edge_heights, hinge_rest_forms_of, rest_half_angle_tangents,
    rest_heights,
};
use shell_koiter::{KoiterShell, MidEdgeNormals, ShapeOperator, ShellRestState, StVK};

use super::koiter_energy::{
    FD_TOLERANCE, deformed, gather, perturbed_rest, shape_operator_eigenvalues_of, sheet,
};

/// A random non-degenerate hinge `[p, a, b, q]` folded by up to ±1.2 rad.
fn random_hinge(rng: &mut Pcg64) -> [f64; 12] {
    let a = Vector3::new(0.0, 0.0, 0.0);
    let b = Vector3::new(1.0, rng.random_range(-0.2..0.2), 0.0);
    let p = Vector3::new(rng.random_range(0.2..0.8), rng.random_range(0.5..1.2), 0.0);
    let fold = rng.random_range(-1.2..1.2);
    let depth = rng.random_range(0.5..1.2);
    let q = Vector3::new(
        rng.random_range(0.2..0.8),
        -depth * f64::cos(fold),
        -depth * f64::sin(fold),
    );
    let jitter = |v: Vector3<f64>, rng: &mut Pcg64| {
        v + Vector3::from_fn(|_, _| rng.random_range(-0.05..0.05))
    };
    let pts = [
        jitter(p, rng),
        jitter(a, rng),
        jitter(b, rng),
        jitter(q, rng),
    ];
    std::array::from_fn(|k| pts[k / 3][k % 3])
}

fn vertices(x: &[f64; 12]) -> [Vector3<f64>; 4] {
    std::array::from_fn(|k| Vector3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2]))
}

#[test]
fn half_angle_tangent_derivatives_match_finite_differences() {
    let mut rng = Pcg64::seed_from_u64(7);
    for seed in 0..20 {
        let x = random_hinge(&mut rng);
        let value = |y: &[f64]| half_angle_tangent_generic(&<[f64; 12]>::try_from(y).unwrap());
        let gradient = |y: &[f64]| {
            half_angle_tangent_derivatives(&y.try_into().unwrap())
                .gradient
                .as_slice()
                .to_vec()
        };
        check_gradient(value, gradient, &x, seed).assert_ok(FD_TOLERANCE);
        let hessian_times = |y: &[f64], d: &[f64]| {
            let h = half_angle_tangent_derivatives(&y.try_into().unwrap()).hessian;
            (h * nalgebra::SVector::<f64, 12>::from_column_slice(d))
                .as_slice()
                .to_vec()
        };
        check_hessian(gradient, hessian_times, &x, None, seed).assert_ok(FD_TOLERANCE);
        let (v, g) = half_angle_tangent_gradient(&x);
        let full = half_angle_tangent_derivatives(&x);
        assert!((v - full.value).abs() < 1e-15);
        assert!((g - full.gradient).norm() < 1e-12 * g.norm());
    }
}

#[test]
fn half_angle_tangent_is_the_dihedral_angle_and_invariant() {
    let mut rng = Pcg64::seed_from_u64(3);
    for _ in 0..20 {
        let x = random_hinge(&mut rng);
        let [p, a, b, q] = vertices(&x);
        let t = half_angle_tangent(&p, &a, &b, &q);
        // The angle between the two face normals, signed as the mid-edge
        // heights (negative when the neighbour bends away from the normal).
        let n_f = (a - p).cross(&(b - p)).normalize();
        let n_g = (a - b).cross(&(q - b)).normalize();
        let angle = n_f.dot(&n_g).clamp(-1.0, 1.0).acos();
        assert!(((t.abs()) - (0.5 * angle).tan()).abs() < 1e-12);
        let midedge =
            shell_koiter::midedge::edge_height(&p, &a, &b, &q, MidEdgeNormals::UnitAverage);
        assert_eq!(t.signum(), midedge.signum());
        // The neighbour sees the same hinge: (q, b, a, p).
        assert!((half_angle_tangent(&q, &b, &a, &p) - t).abs() < 1e-12);
        // Rigid motions and uniform scaling leave angles unchanged.
        let rot = Rotation3::from_euler_angles(0.3, -1.1, 2.0);
        let shift = Vector3::new(0.4, -2.0, 1.5);
        let m = |v: Vector3<f64>| 2.5 * (rot * v) + shift;
        assert!((half_angle_tangent(&m(p), &m(a), &m(b), &m(q)) - t).abs() < 1e-12);
    }
}

#[test]
fn rest_angles_from_a_prescribed_second_form_reproduce_it() {
    let mut rng = Pcg64::seed_from_u64(11);
    for _ in 0..50 {
        let s = rng.random_range(0.5..2.0);
        let shear = rng.random_range(-0.3..0.3);
        let a_bar = Matrix2::new(s, shear, shear, rng.random_range(0.5..2.0));
        let off = rng.random_range(-1.0..1.0);
        let b_bar = Matrix2::new(
            rng.random_range(-1.0..1.0),
            off,
            off,
            rng.random_range(-1.0..1.0),
        );
        let t = rest_half_angle_tangents(&a_bar, &b_bar);
        let h = rest_heights(&a_bar);
        let c: [f64; 3] = std::array::from_fn(|e| h[e] * t[e]);
        assert!((second_form_from_heights(&c) - b_bar).norm() < 1e-12);
    }
}

#[test]
fn rest_heights_are_the_heights_of_the_rest_triangle() {
    let v = [
        Vector3::new(0.1, 0.2, 0.0),
        Vector3::new(1.3, -0.1, 0.2),
        Vector3::new(0.4, 0.9, -0.3),
    ];
    let area = 0.5 * (v[1] - v[0]).cross(&(v[2] - v[0])).norm();
    let h = rest_heights(&first_fundamental_form(&v));
    for e in 0..3 {
        let edge = (v[(e + 2) % 3] - v[(e + 1) % 3]).norm();
        assert!((h[e] - 2.0 * area / edge).abs() < 1e-12);
    }
}

/// Eigenvalues (smaller, larger) of a⁻¹b_H for every face with three
/// neighbours, at rest metric ā = a.
fn hinge_eigenvalues(mesh: &TriMesh) -> Vec<(f64, f64)> {
    shape_operator_eigenvalues_of(mesh, |v, q, a| {
        second_form_from_heights(&hinge_edge_heights(v, q, a))
    })
}

#[test]
fn hinge_operator_tends_to_minus_identity_over_r_on_icospheres() {
    // Outward normals: ā⁻¹b_H → −I/R. Measured mean relative eigenvalue error
    // at subdivision levels 3, 4, 5: 6.2 %, 3.5 %, 2.0 % (first order; the
    // averaged mid-edge operator measures 9.0 %, 5.2 %, 2.9 %).
    let r = 2.0;
    let mut errors = Vec::new();
    for level in [3, 4, 5] {
        let eig = hinge_eigenvalues(&generators::icosphere(r, level).unwrap());
        let err = eig
            .iter()
            .map(|(s, l)| (s * r + 1.0).abs().max((l * r + 1.0).abs()))
            .sum::<f64>()
            / eig.len() as f64;
        errors.push(err);
    }
    assert!(
        errors[2] < 0.03 && errors[2] < errors[1] && errors[1] < errors[0],
        "{errors:?}"
    );
}

#[test]
fn hinge_and_midedge_heights_agree_to_first_order() {
    // cᴴ = h̄ tan(θ/2) and c = h sin(θ/2) differ by O(θ³) when the rest and
    // current heights agree (ā = a): the relative difference falls like θ²,
    // i.e. by about 4 when the cylinder mesh is refined twice around
    // (measured: worst 2.0 % at 16 around, 0.48 % at 32).
    let relative_gap = |around: usize| {
        let mesh = generators::cylinder(0.5, 1.0, around, 8).unwrap();
        let x = mesh.positions();
        let mut worst: f64 = 0.0;
        for (face, opp) in mesh.faces().iter().zip(mesh.topology().opposite_vertices()) {
            let v = face.map(|i| x[i]);
            let q = opp.map(|o| o.map(|i| x[i]));
            let a = first_fundamental_form(&v);
            let hinge = hinge_edge_heights(&v, &q, &a);
            let mid = edge_heights(&v, &q, MidEdgeNormals::UnitAverage);
            for e in 0..3 {
                if mid[e].abs() > 1e-12 {
                    worst = worst.max((hinge[e] / mid[e] - 1.0).abs());
                }
            }
        }
        worst
    };
    let (coarse, fine) = (relative_gap(16), relative_gap(32));
    assert!(fine < 0.3 * coarse && fine < 0.01, "{coarse} {fine}");
}

#[test]
fn hinge_energy_derivatives_match_finite_differences() {
    // Boundary and interior faces, non-Euclidean ā and non-zero b̄.
    let mesh = sheet();
    let energy =
        KoiterShell::with_shape_operator(&mesh, perturbed_rest(&mesh, 21), ShapeOperator::Hinge);
    let x = deformed(&mesh, 22);
    for e in 0..energy.num_elements() {
        let x_e = gather(&energy, e, &x);
        check_element_gradient(&energy, e, &x_e, e as u64).assert_ok(FD_TOLERANCE);
        check_element_hessian(&energy, e, &x_e, e as u64).assert_ok(FD_TOLERANCE);
    }
    let pattern = HessianPattern::new(&energy, x.len());
    check_energy_gradient(&energy, &pattern, &x, 5).assert_ok(FD_TOLERANCE);
    check_energy_hessian(&energy, &pattern, &x, 6).assert_ok(FD_TOLERANCE);
}

#[test]
fn hinge_energy_vanishes_at_its_rest_state_and_is_invariant() {
    let mesh =
        generators::jitter_interior(&generators::icosphere(1.0, 2).unwrap(), 0.3, 4).unwrap();
    let (a0, b0) = hinge_rest_forms_of(&mesh);
    let n = a0.len();
    let material = StVK::new(1.0, 0.3);
    let rest = ShellRestState::try_new(a0, b0, vec![0.05; n], vec![material; n]).unwrap();
    let energy = KoiterShell::with_shape_operator(&mesh, rest, ShapeOperator::Hinge);
    let x: Vec<f64> = mesh
        .positions()
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .collect();
    let (s, b) = energy.energies(&x);
    assert!(s.abs() < 1e-20 && b.abs() < 1e-20, "{s} {b}");
    let pattern = HessianPattern::new(&energy, x.len());
    let mut assembler = Assembler::new(pattern);
    let mut g = vec![0.0; x.len()];
    assembler.gradient_into(&energy, &x, &mut g);
    assert!(g.iter().all(|v| v.abs() < 1e-12));
    // A deformed state: the energy is unchanged by a rigid motion.
    let y = deformed(&mesh, 9);
    let rot = Rotation3::from_euler_angles(0.4, 1.0, -0.7);
    let moved: Vec<f64> = y
        .chunks(3)
        .flat_map(|p| {
            let q = rot * Vector3::new(p[0], p[1], p[2]) + Vector3::new(1.0, -2.0, 0.5);
            [q.x, q.y, q.z]
        })
        .collect();
    let (e0, e1) = (energy.energies(&y), energy.energies(&moved));
    assert!(((e0.0 + e0.1) - (e1.0 + e1.1)).abs() < 1e-10 * (e0.0 + e0.1));
}

#[test]
fn hinge_bending_energy_of_cylinders_on_fixed_and_alternating_grids() {
    // Bending energy of the unit square bent isometrically onto a cylinder
    // of radius ½ whose axis makes θ with the y axis, over the continuum
    // (h³/12)(α/2 + β)κ². Measured at 32 / 64 cells per side:
    //   fixed,       θ = 0:   0.969 0.985 → 1 (boundary layer, O(h))
    //   fixed,       θ = π/4: 1.000 at 64
    //   alternating, θ = π/4: 1.625 1.638
    // The hinge operator agrees with the averaged mid-edge operator to first
    // order, and inherits its inconsistency on checkerboard grids (the
    // mid-edge operator measures 1.625 1.637 there).
    let ratio = |pattern: DiagonalPattern, n: usize, theta: f64| {
        let (axis, across) = ((theta.cos(), theta.sin()), (-theta.sin(), theta.cos()));
        let (r, h, material) = (0.5, 0.01, StVK::new(1.0, 0.3));
        let continuum = h * h * h / 12.0 * (0.5 * material.alpha + material.beta) / (r * r);
        let mesh = generators::grid(1.0, 1.0, n, n, pattern).unwrap();
        let (a0, b0) = hinge_rest_forms_of(&mesh);
        let m = a0.len();
        let rest = ShellRestState::try_new(a0, b0, vec![h; m], vec![material; m]).unwrap();
        let energy = KoiterShell::with_shape_operator(&mesh, rest, ShapeOperator::Hinge);
        let x: Vec<f64> = mesh
            .positions()
            .iter()
            .flat_map(|p| {
                let (px, py) = (p.x - 0.5, p.y - 0.5);
                let u = px * across.0 + py * across.1;
                let v = px * axis.0 + py * axis.1;
                let s = r * (u / r).sin();
                [
                    s * across.0 + v * axis.0,
                    s * across.1 + v * axis.1,
                    r * (1.0 - (u / r).cos()),
                ]
            })
            .collect();
        energy.energies(&x).1 / continuum
    };
    let (coarse, fine) = (
        ratio(DiagonalPattern::Fixed, 32, 0.0),
        ratio(DiagonalPattern::Fixed, 64, 0.0),
    );
    assert!(
        (fine - 1.0).abs() < 0.02 && (fine - 1.0).abs() < (coarse - 1.0).abs(),
        "fixed: {coarse} {fine}"
    );
    let (coarse, fine) = (
        ratio(
            DiagonalPattern::Alternating,
            32,
            std::f64::consts::FRAC_PI_4,
        ),
        ratio(
            DiagonalPattern::Alternating,
            64,
            std::f64::consts::FRAC_PI_4,
        ),
    );
    assert!((fine - 1.64).abs() < 0.01, "alternating: {coarse} {fine}");
}
