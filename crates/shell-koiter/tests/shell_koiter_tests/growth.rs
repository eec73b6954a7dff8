//! Rest forms from growth and swelling laws (`shell_koiter::growth`).
//!
//! Tolerances: "exact" cases use inputs that are dyadic rationals, so every
//! product is exact and the results compare with `==`. Elsewhere a formula is
//! compared with an algebraically equal evaluation in a different order; each
//! entry then carries a few roundings of the largest term, so the checks use
//! `ROUNDOFF` = 1e-13 relative to the largest entry of the matrices compared
//! (about 500 ulp, far below any modelling error and far above the 1e-16 a
//! single rounding makes).

use geom_common::TriMesh;
use geom_common::generators::{DiagonalPattern, disk, grid, icosphere, jitter_interior};
use nalgebra::{Matrix2, Vector2, Vector3};
use shell_koiter::growth::{
    Bilayer, FaceMoisture, MachineDirection, RadialMetric, RestForms, StereographicSphere,
    bilayer_swelling, cylinder_curvature_xy, fibre_directions_from_world, identity_xy,
    isotropic_growth, linear_swelling, machine_direction_swelling, pullback, uniform_growth_xy,
    zero_xy,
};
use shell_koiter::rest_state::rest_forms_of;
use shell_koiter::{MidEdgeNormals, ShellError, StVK};

const ROUNDOFF: f64 = 1e-13;
const NORMALS: MidEdgeNormals = MidEdgeNormals::AreaWeighted;

#[track_caller]
fn assert_close(actual: &Matrix2<f64>, expected: &Matrix2<f64>, rel: f64, what: &str) {
    let scale = actual
        .abs()
        .max()
        .max(expected.abs().max())
        .max(f64::MIN_POSITIVE);
    let err = (actual - expected).abs().max();
    assert!(
        err <= rel * scale,
        "{what}: |Δ| = {err:e} > {rel:e} · {scale:e}\nactual {actual}\nexpected {expected}"
    );
}

/// A flat grid whose coordinates are multiples of 1/8 (exact in binary).
fn dyadic_grid() -> TriMesh {
    grid(1.0, 0.5, 4, 2, DiagonalPattern::Alternating).unwrap()
}

/// A flat grid with irregular triangles.
fn jittered_grid() -> TriMesh {
    let mesh = grid(1.0, 0.7, 6, 5, DiagonalPattern::UnionJack).unwrap();
    jitter_interior(&mesh, 0.3, 7).unwrap()
}

/// A closed curved mesh, so b⁰ ≠ 0 on every face.
fn sphere() -> TriMesh {
    icosphere(0.8, 2).unwrap()
}

/// Per-face values varying over the faces, in [lo, hi].
fn spread(n: usize, lo: f64, hi: f64) -> Vec<f64> {
    (0..n)
        .map(|f| lo + (hi - lo) * ((f * 37 % 101) as f64 / 100.0))
        .collect()
}

fn reference(mesh: &TriMesh) -> RestForms {
    RestForms::no_growth(mesh, NORMALS).unwrap()
}

// ----- no growth, isotropic growth -----------------------------------------

#[test]
fn no_growth_is_the_rest_mesh_forms() {
    let mesh = sphere();
    let forms = reference(&mesh);
    let (a0, b0) = rest_forms_of(&mesh, NORMALS);
    assert_eq!(forms.a_bar(), &a0[..]);
    assert_eq!(forms.b_bar(), &b0[..]);
    assert!(
        b0.iter().all(|b| b.abs().max() > 0.0),
        "curved mesh has b⁰ ≠ 0"
    );
    let n = forms.num_faces();
    let rest = forms
        .into_rest_state(vec![0.01; n], vec![StVK::new(1.0, 0.3); n])
        .unwrap();
    assert_eq!(rest.a_bar(3), &a0[3]);
}

#[test]
fn isotropic_growth_scales_the_metric_by_exp_2s() {
    let mesh = jittered_grid();
    let a0 = reference(&mesh);
    let s = spread(mesh.num_faces(), -0.4, 0.6);
    let grown = isotropic_growth(&a0, &s).unwrap();
    for (f, s) in s.iter().enumerate() {
        let expected = a0.a_bar()[f] * (2.0 * s).exp();
        assert_close(&grown.a_bar()[f], &expected, ROUNDOFF, "ā = e^{2s} a⁰");
        assert_eq!(grown.b_bar()[f], Matrix2::zeros(), "flat mesh keeps b̄ = 0");
    }
}

#[test]
fn isotropic_growth_keeps_b0_of_a_curved_mesh() {
    let mesh = sphere();
    let a0 = reference(&mesh);
    let grown = isotropic_growth(&a0, &vec![0.2; mesh.num_faces()]).unwrap();
    assert_eq!(grown.b_bar(), a0.b_bar());
}

// ----- pullback -------------------------------------------------------------

#[test]
fn pullback_of_uniform_growth_is_exactly_s2_a0_on_a_flat_mesh() {
    let mesh = dyadic_grid();
    let a0 = reference(&mesh);
    let forms = pullback(&mesh, uniform_growth_xy(1.5), zero_xy).unwrap();
    for f in 0..mesh.num_faces() {
        assert_eq!(forms.a_bar()[f], a0.a_bar()[f] * 2.25, "face {f}");
        assert_eq!(forms.b_bar()[f], Matrix2::zeros());
    }
    // Irregular triangles: the same identity up to round-off.
    let mesh = jittered_grid();
    let a0 = reference(&mesh);
    let forms = pullback(&mesh, uniform_growth_xy(0.7), zero_xy).unwrap();
    let flat = pullback(&mesh, identity_xy, zero_xy).unwrap();
    for f in 0..mesh.num_faces() {
        assert_close(
            &forms.a_bar()[f],
            &(a0.a_bar()[f] * 0.49),
            ROUNDOFF,
            "s² a⁰",
        );
        assert_close(&flat.a_bar()[f], &a0.a_bar()[f], ROUNDOFF, "I ↦ a⁰");
    }
}

#[test]
fn pullback_of_a_cylinder_curvature() {
    let mesh = dyadic_grid();
    let kappa = 4.0;
    let forms = pullback(
        &mesh,
        identity_xy,
        cylinder_curvature_xy(kappa, Vector2::new(2.0, 0.0)),
    )
    .unwrap();
    let x = mesh.positions();
    for (f, face) in mesh.faces().iter().enumerate() {
        // diag(κ, 0) pulls back to κ (e₁ₓ, e₂ₓ)ᵀ(e₁ₓ, e₂ₓ).
        let ex = Vector2::new(x[face[1]].x - x[face[0]].x, x[face[2]].x - x[face[0]].x);
        assert_eq!(forms.b_bar()[f], ex * ex.transpose() * kappa, "face {f}");
    }
}

#[test]
fn pullback_samples_the_field_at_the_face_centroid() {
    let mesh = jittered_grid();
    let field = |p: Vector2<f64>| Matrix2::new(1.0 + p.x, 0.3 * p.y, 0.3 * p.y, 2.0 - p.x * p.y);
    let forms = pullback(&mesh, field, zero_xy).unwrap();
    let x = mesh.positions();
    for (f, face) in mesh.faces().iter().enumerate() {
        let p = face.map(|i| x[i].xy());
        let t = Matrix2::from_columns(&[p[1] - p[0], p[2] - p[0]]);
        let xi = (p[0] + p[1] + p[2]) / 3.0;
        assert_close(
            &forms.a_bar()[f],
            &(t.transpose() * field(xi) * t),
            ROUNDOFF,
            "Tᵀ ā^{xy}(ξ) T",
        );
    }
}

#[test]
fn pullback_rejects_a_mesh_off_the_plane() {
    let mut mesh = dyadic_grid();
    let mut x = mesh.positions().to_vec();
    x[7].z = 1e-3;
    mesh.set_positions(x).unwrap();
    match pullback(&mesh, identity_xy, zero_xy) {
        Err(ShellError::NotFlat { vertex: 7, z }) => assert_eq!(z, 1e-3),
        other => panic!("expected NotFlat at vertex 7, got {other:?}"),
    }
    let err = pullback(&sphere(), identity_xy, zero_xy).unwrap_err();
    assert!(matches!(err, ShellError::NotFlat { .. }), "{err}");
}

#[test]
fn pullback_rejects_nan_and_non_spd_fields() {
    let mesh = dyadic_grid();
    let x = mesh.positions();
    let first_right = mesh
        .faces()
        .iter()
        .position(|f| f.iter().map(|&i| x[i].x).sum::<f64>() / 3.0 > 0.5)
        .unwrap();
    let nan_right = |p: Vector2<f64>| {
        if p.x > 0.5 {
            Matrix2::identity() * f64::NAN
        } else {
            Matrix2::identity()
        }
    };
    match pullback(&mesh, identity_xy, nan_right) {
        Err(ShellError::InvalidValue { name, index, .. }) => {
            assert_eq!((name.as_str(), index), ("b_bar_xy", first_right));
        }
        other => panic!("expected InvalidValue, got {other:?}"),
    }
    let indefinite = |_| Matrix2::new(1.0, 0.0, 0.0, -1.0);
    let err = pullback(&mesh, indefinite, zero_xy).unwrap_err();
    assert!(
        matches!(err, ShellError::RestMetricNotSpd { face: 0, .. }),
        "{err}"
    );
    let asymmetric = |_| Matrix2::new(1.0, 0.5, 0.0, 1.0);
    let err = pullback(&mesh, asymmetric, zero_xy).unwrap_err();
    assert!(
        matches!(&err, ShellError::InvalidValue { name, index: 0, .. } if name == "a_bar_xy"),
        "{err}"
    );
}

// ----- disk to sphere ---------------------------------------------------------

/// K = −Δ(ln λ)/λ² of the conformal metric λ²I by the 5-point Laplacian.
fn brioschi_curvature(lambda: impl Fn(Vector2<f64>) -> f64, p: Vector2<f64>, h: f64) -> f64 {
    let ln = |q: Vector2<f64>| lambda(q).ln();
    let (dx, dy) = (Vector2::new(h, 0.0), Vector2::new(0.0, h));
    let laplacian = (ln(p + dx) + ln(p - dx) + ln(p + dy) + ln(p - dy) - 4.0 * ln(p)) / (h * h);
    -laplacian / lambda(p).powi(2)
}

#[test]
fn stereographic_metric_has_curvature_one_over_r_squared() {
    let sphere = StereographicSphere { radius: 0.25 };
    // The thesis benchmark: R = 1/4 over the unit disk gives λ = 2/(1 + 16ρ²).
    for p in [
        Vector2::new(0.0, 0.0),
        Vector2::new(0.3, -0.4),
        Vector2::new(-0.6, 0.8),
    ] {
        let expected = 2.0 / (1.0 + 16.0 * p.norm_squared());
        assert!((sphere.conformal_factor(p) - expected).abs() <= 1e-15 * expected);
    }
    // Step 1e-4: truncation (h/R)² ≈ 2e-7, round-off 4ε/(h² K λ²) ≤ 2e-7 on
    // the unit disk (λ ≥ 2/17); 1e-5 leaves a wide margin. The other radius
    // checks that K follows R, not the benchmark's constants.
    for radius in [0.25, 1.3] {
        let sphere = StereographicSphere { radius };
        for p in [
            Vector2::new(0.0, 0.0),
            Vector2::new(0.3, 0.1),
            Vector2::new(-0.5, 0.7),
            Vector2::new(0.9, -0.2),
        ] {
            let k = brioschi_curvature(|q| sphere.conformal_factor(q), p, 1e-4);
            let expected = 1.0 / (radius * radius);
            assert!(
                (k - expected).abs() <= 1e-5 * expected,
                "R = {radius}, p = {p:?}: K = {k}, expected {expected}"
            );
        }
    }
    // Control: the tangent-plane projection of a sphere of radius 1/8 has the
    // same 16ρ² but is a different sphere (K = 64), so the check above
    // discriminates between readings of the formula.
    let k = brioschi_curvature(
        |q| 1.0 / (1.0 + 16.0 * q.norm_squared()),
        Vector2::new(0.3, 0.1),
        1e-4,
    );
    assert!((k - 64.0).abs() <= 1e-5 * 64.0, "K = {k}");
}

#[test]
fn disk_to_sphere_rest_forms() {
    let sphere = StereographicSphere { radius: 0.25 };
    let area = |rings: usize| {
        let mesh = disk(1.0, rings).unwrap();
        let a0 = reference(&mesh);
        let forms = sphere.rest_forms(&mesh).unwrap();
        let x = mesh.positions();
        for (f, face) in mesh.faces().iter().enumerate() {
            let xi = face.iter().map(|&i| x[i].xy()).sum::<Vector2<f64>>() / 3.0;
            let lambda2 = sphere.conformal_factor(xi).powi(2);
            assert_close(
                &forms.a_bar()[f],
                &(a0.a_bar()[f] * lambda2),
                ROUNDOFF,
                "λ² a⁰",
            );
            assert_close(
                &forms.b_bar()[f],
                &(forms.a_bar()[f] * 4.0),
                ROUNDOFF,
                "b̄ = ā/R",
            );
        }
        (0..mesh.num_faces())
            .map(|f| 0.5 * forms.a_bar()[f].determinant().sqrt())
            .sum::<f64>()
    };
    // The unit disk covers 4πR² ρ²/(R² + ρ²) at ρ = 1 of the sphere; the
    // centroid rule on inscribed polygons is second order, so the error must
    // drop about fourfold when the rings double. Measured ratios 5.8, 4.6,
    // 4.2 for 16→32→64→128 rings: 32→64 is close enough to the asymptote for
    // the bracket [3.5, 5].
    let exact = 4.0 * std::f64::consts::PI * 0.0625 / (0.0625 + 1.0);
    let (coarse, fine) = ((area(32) - exact).abs(), (area(64) - exact).abs());
    assert!(fine < 1e-4 * exact, "area error {fine:e}");
    let ratio = coarse / fine;
    assert!((3.5..5.0).contains(&ratio), "convergence ratio {ratio}");
}

#[test]
fn the_metric_only_sphere_keeps_the_metric_and_flattens_the_curvature() {
    let mesh = disk(1.0, 6).unwrap();
    let sphere = StereographicSphere { radius: 0.25 };
    let full = sphere.rest_forms(&mesh).unwrap();
    let metric = sphere.metric_rest_forms(&mesh).unwrap();
    assert_eq!(metric.a_bar(), full.a_bar());
    assert!(metric.b_bar().iter().all(|b| *b == Matrix2::zeros()));
    // The full forms' curvature is b̄ = ā/R, never zero.
    for (b, a) in full.b_bar().iter().zip(full.a_bar()) {
        assert!((b - a * 4.0).norm() <= 1e-12 * b.norm() && b.norm() > 0.0);
    }
}

// ----- linear and bilayer swelling -------------------------------------------

#[test]
fn face_moisture_averages_the_vertices() {
    let mesh = dyadic_grid();
    let plus: Vec<f64> = (0..mesh.num_vertices()).map(|v| v as f64).collect();
    let minus: Vec<f64> = plus.iter().map(|m| -2.0 * m).collect();
    let moisture = FaceMoisture::from_vertices(&mesh, &plus, &minus).unwrap();
    for (f, face) in mesh.faces().iter().enumerate() {
        let mean = face.iter().map(|&v| v as f64).sum::<f64>() / 3.0;
        assert_eq!(moisture.plus()[f], mean);
        assert_eq!(moisture.minus()[f], -2.0 * mean);
    }
}

#[test]
fn equal_moisture_swells_both_forms_uniformly() {
    let mesh = sphere();
    let a0 = reference(&mesh);
    let n = mesh.num_faces();
    let m = spread(n, 0.0, 60.0);
    let h = spread(n, 0.01, 0.05);
    let mu = 0.0025;
    let moisture = FaceMoisture::from_faces(m.clone(), m.clone()).unwrap();
    let linear = linear_swelling(&a0, &moisture, mu, &h).unwrap();
    let bilayer = Bilayer {
        mu_plus: mu,
        mu_minus: mu,
    };
    let bilayer = bilayer_swelling(&a0, &moisture, bilayer, &h).unwrap();
    for (f, m) in m.iter().enumerate() {
        let p = (1.0 + m * mu).powi(2);
        for (forms, law) in [(&linear, "linear"), (&bilayer, "bilayer")] {
            assert_close(&forms.a_bar()[f], &(a0.a_bar()[f] * p), ROUNDOFF, law);
            assert_close(&forms.b_bar()[f], &(a0.b_bar()[f] * p), ROUNDOFF, law);
        }
    }
}

#[test]
fn differential_moisture_bends_a_flat_sheet() {
    let mesh = jittered_grid();
    let a0 = reference(&mesh);
    let n = mesh.num_faces();
    let h = spread(n, 0.001, 0.004);
    let (mu, mu_plus, mu_minus) = (0.0025, 0.004, 0.001);
    let moisture = FaceMoisture::from_faces(spread(n, 10.0, 40.0), spread(n, -5.0, 5.0)).unwrap();
    let linear = linear_swelling(&a0, &moisture, mu, &h).unwrap();
    let bilayer = Bilayer { mu_plus, mu_minus };
    let bilayer = bilayer_swelling(&a0, &moisture, bilayer, &h).unwrap();
    for (f, &h) in h.iter().enumerate() {
        let (mp, mm, a) = (moisture.plus()[f], moisture.minus()[f], a0.a_bar()[f]);
        let (p, q) = ((1.0 + mp * mu).powi(2), (1.0 + mm * mu).powi(2));
        assert_close(
            &linear.a_bar()[f],
            &(a * (0.5 * (p + q))),
            ROUNDOFF,
            "linear ā",
        );
        assert_close(
            &linear.b_bar()[f],
            &(a * ((q - p) / (2.0 * h))),
            ROUNDOFF,
            "linear b̄",
        );
        let (p, q) = ((1.0 + mp * mu_plus).powi(2), (1.0 + mm * mu_minus).powi(2));
        assert_close(
            &bilayer.a_bar()[f],
            &(a * (0.5 * (p + q))),
            ROUNDOFF,
            "bilayer ā",
        );
        let expected = a * (3.0 * (q - p) / (4.0 * h));
        assert_close(&bilayer.b_bar()[f], &expected, ROUNDOFF, "bilayer b̄");
        // The wetter top swells, so the sheet curls away from its normal.
        assert!(linear.b_bar()[f].trace() < 0.0);
    }
}

#[test]
fn swelling_matches_the_thesis_closed_forms_on_a_curved_mesh() {
    let mesh = sphere();
    let a0 = reference(&mesh);
    let n = mesh.num_faces();
    let h = spread(n, 0.01, 0.08);
    let moisture = FaceMoisture::from_faces(spread(n, 0.0, 80.0), spread(n, -30.0, 10.0)).unwrap();
    let (mu, mu_plus, mu_minus) = (0.003, 0.004, 0.002);
    let linear = linear_swelling(&a0, &moisture, mu, &h).unwrap();
    let bilayer = bilayer_swelling(&a0, &moisture, Bilayer { mu_plus, mu_minus }, &h).unwrap();
    for f in 0..n {
        let (a, b, h) = (a0.a_bar()[f], a0.b_bar()[f], h[f]);
        let (mp, mm) = (moisture.plus()[f], moisture.minus()[f]);
        // Thesis §2.3, linear: from ḡ⁺ = p(a⁰ − hb⁰), ḡ⁻ = q(a⁰ + hb⁰).
        let (p, q) = ((1.0 + mp * mu).powi(2), (1.0 + mm * mu).powi(2));
        let (gp, gm) = ((a - b * h) * p, (a + b * h) * q);
        assert_close(&linear.a_bar()[f], &((gp + gm) * 0.5), ROUNDOFF, "linear ā");
        assert_close(
            &linear.b_bar()[f],
            &((gm - gp) / (2.0 * h)),
            ROUNDOFF,
            "linear b̄",
        );
        // Bilayer: from ḡ± with ⅔ h b⁰ and b̄ = 3(ḡ⁻ − ḡ⁺)/(4h).
        let (p, q) = ((1.0 + mp * mu_plus).powi(2), (1.0 + mm * mu_minus).powi(2));
        let (gp, gm) = ((a - b * (2.0 * h / 3.0)) * p, (a + b * (2.0 * h / 3.0)) * q);
        assert_close(
            &bilayer.a_bar()[f],
            &((gp + gm) * 0.5),
            ROUNDOFF,
            "bilayer ā",
        );
        assert_close(
            &bilayer.b_bar()[f],
            &((gm - gp) * (0.75 / h)),
            ROUNDOFF,
            "bilayer b̄",
        );
    }
    // Zero moisture returns the rest mesh for both profiles.
    let dry = FaceMoisture::uniform(n, 0.0, 0.0).unwrap();
    let bilayer = bilayer_swelling(&a0, &dry, Bilayer { mu_plus, mu_minus }, &h).unwrap();
    for f in 0..n {
        assert_close(
            &bilayer.a_bar()[f],
            &a0.a_bar()[f],
            ROUNDOFF,
            "dry bilayer ā",
        );
        assert_close(
            &bilayer.b_bar()[f],
            &a0.b_bar()[f],
            ROUNDOFF,
            "dry bilayer b̄",
        );
    }
}

// ----- machine direction -------------------------------------------------------

#[test]
fn machine_direction_with_equal_coefficients_is_linear_swelling() {
    let mesh = sphere();
    let a0 = reference(&mesh);
    let n = mesh.num_faces();
    let h = vec![0.02; n];
    let moisture = FaceMoisture::from_faces(spread(n, 0.0, 50.0), spread(n, -20.0, 20.0)).unwrap();
    let directions: Vec<Vector2<f64>> = (0..n)
        .map(|f| Vector2::new((f as f64).cos(), 0.3 + (f as f64).sin()))
        .collect();
    let mu = 0.0025;
    let coefficients = MachineDirection { mu, mu_perp: mu };
    let machine =
        machine_direction_swelling(&a0, &moisture, coefficients, &directions, &h).unwrap();
    let linear = linear_swelling(&a0, &moisture, mu, &h).unwrap();
    for f in 0..n {
        assert_close(&machine.a_bar()[f], &linear.a_bar()[f], ROUNDOFF, "ā");
        assert_close(&machine.b_bar()[f], &linear.b_bar()[f], ROUNDOFF, "b̄");
    }
}

#[test]
fn machine_direction_stretches_along_the_fibres() {
    let mesh = jittered_grid();
    let a0 = reference(&mesh);
    let n = mesh.num_faces();
    let (m, mu, mu_perp) = (40.0, 0.0025, 0.001);
    let moisture = FaceMoisture::uniform(n, m, m).unwrap();
    let fibre = Vector3::new(0.6, 0.8, 0.0);
    let directions = fibre_directions_from_world(&mesh, |_| fibre).unwrap();
    let coefficients = MachineDirection { mu, mu_perp };
    let forms =
        machine_direction_swelling(&a0, &moisture, coefficients, &directions, &vec![0.01; n])
            .unwrap();
    let (along, across) = ((1.0 + m * mu).powi(2), (1.0 + m * mu_perp).powi(2));
    let x = mesh.positions();
    for (f, face) in mesh.faces().iter().enumerate() {
        let a = a0.a_bar()[f];
        let d = directions[f];
        let d_perp = Matrix2::new(0.0, -1.0, 1.0, 0.0) * a * d;
        assert!(d.dot(&(a * d_perp)).abs() <= ROUNDOFF * a.abs().max() * d.norm() * d_perp.norm());
        // d is in the barycentric basis: its world image is the fibre.
        let t =
            nalgebra::Matrix3x2::from_columns(&[x[face[1]] - x[face[0]], x[face[2]] - x[face[0]]]);
        assert!(((t * d) - fibre).norm() <= 1e-12, "world image of d");
        // Eigenvectors of (a⁰)⁻¹ā are d and d⊥ with the squared factors.
        let m_rel = a.try_inverse().unwrap() * forms.a_bar()[f];
        assert!((m_rel * d - d * along).norm() <= ROUNDOFF * d.norm() * along);
        assert!((m_rel * d_perp - d_perp * across).norm() <= ROUNDOFF * d_perp.norm() * along);
        assert!(
            forms.b_bar()[f].abs().max() <= ROUNDOFF * a.abs().max(),
            "m⁺ = m⁻: no bending"
        );
    }
    // On a flat sheet this is the pullback of the (x, y) metric that stretches
    // the fibre direction ĉ by (1 + mμ)² and its normal by (1 + mμ⊥)².
    let c = Vector2::new(0.6, 0.8);
    let c_perp = Vector2::new(-0.8, 0.6);
    let metric = c * c.transpose() * along + c_perp * c_perp.transpose() * across;
    let pulled = pullback(&mesh, |_| metric, zero_xy).unwrap();
    for f in 0..n {
        assert_close(
            &forms.a_bar()[f],
            &pulled.a_bar()[f],
            ROUNDOFF,
            "machine = pullback",
        );
    }
}

// ----- coordinate independence ----------------------------------------------

/// The same mesh with every face's vertex list rotated, [i, j, k] → [j, k, i].
fn relabelled(mesh: &TriMesh) -> TriMesh {
    let faces = mesh.faces().iter().map(|&[i, j, k]| [j, k, i]).collect();
    TriMesh::try_new(mesh.positions().to_vec(), faces).unwrap()
}

/// Trace and determinant of (a⁰)⁻¹ ā: the invariants of its eigenvalues.
fn invariants(a0: &Matrix2<f64>, m: &Matrix2<f64>) -> [f64; 2] {
    let rel = a0.try_inverse().unwrap() * m;
    [rel.trace(), rel.determinant()]
}

#[test]
fn cyclic_relabelling_changes_forms_by_the_basis_change_only() {
    // New basis e₁' = e₂ − e₁, e₂' = −e₁: coordinates map back by P.
    let p = Matrix2::new(-1.0, -1.0, 1.0, 0.0);
    let mesh = jitter_interior(&icosphere(0.8, 2).unwrap(), 0.2, 3).unwrap();
    let other = relabelled(&mesh);
    let n = mesh.num_faces();
    let thickness = spread(n, 0.01, 0.03);
    let plus = spread(mesh.num_vertices(), 0.0, 60.0);
    let minus = spread(mesh.num_vertices(), -20.0, 0.0);
    let fibre = |c: Vector3<f64>| Vector3::new(-c.y, c.x, 0.3);
    let build = |mesh: &TriMesh| -> Vec<RestForms> {
        let a0 = reference(mesh);
        let moisture = FaceMoisture::from_vertices(mesh, &plus, &minus).unwrap();
        let directions = fibre_directions_from_world(mesh, fibre).unwrap();
        let coefficients = MachineDirection {
            mu: 0.0025,
            mu_perp: 0.001,
        };
        let bilayer = Bilayer {
            mu_plus: 0.003,
            mu_minus: 0.001,
        };
        vec![
            isotropic_growth(&a0, &spread(n, -0.3, 0.3)).unwrap(),
            linear_swelling(&a0, &moisture, 0.0025, &thickness).unwrap(),
            bilayer_swelling(&a0, &moisture, bilayer, &thickness).unwrap(),
            machine_direction_swelling(&a0, &moisture, coefficients, &directions, &thickness)
                .unwrap(),
            a0,
        ]
    };
    let (original, rotated) = (build(&mesh), build(&other));
    let a0 = &original[4];
    let a0_rot = &rotated[4];
    for (law, (x, y)) in ["isotropic", "linear", "bilayer", "machine", "none"]
        .iter()
        .zip(original.iter().zip(&rotated))
    {
        for f in 0..n {
            let (a, b) = (x.a_bar()[f], x.b_bar()[f]);
            assert_close(&y.a_bar()[f], &(p.transpose() * a * p), ROUNDOFF, law);
            assert_close(&y.b_bar()[f], &(p.transpose() * b * p), 1e-12, law);
            let (i, j) = (
                invariants(&a0.a_bar()[f], &a),
                invariants(&a0_rot.a_bar()[f], &y.a_bar()[f]),
            );
            for (u, v) in i.iter().zip(&j) {
                assert!(
                    (u - v).abs() <= ROUNDOFF * u.abs(),
                    "{law}: eigenvalues {i:?} vs {j:?}"
                );
            }
        }
    }
}

// ----- input errors -----------------------------------------------------------

#[test]
fn swelling_inputs_are_checked_with_indices() {
    let mesh = dyadic_grid();
    let a0 = reference(&mesh);
    let n = mesh.num_faces();
    let h = vec![0.01; n];
    let dry = FaceMoisture::uniform(n, 0.0, 0.0).unwrap();

    let err =
        FaceMoisture::from_vertices(&mesh, &[0.0; 3], &vec![0.0; mesh.num_vertices()]).unwrap_err();
    assert!(
        matches!(&err, ShellError::FieldLength { name, len: 3, .. } if name == "m_plus"),
        "{err}"
    );
    let mut minus = vec![0.0; mesh.num_vertices()];
    minus[4] = f64::NAN;
    let err =
        FaceMoisture::from_vertices(&mesh, &vec![0.0; mesh.num_vertices()], &minus).unwrap_err();
    assert!(
        matches!(&err, ShellError::InvalidValue { name, index: 4, .. } if name == "m_minus"),
        "{err}"
    );

    let err = linear_swelling(&a0, &dry, 0.01, &h[1..]).unwrap_err();
    assert!(
        matches!(&err, ShellError::FieldLength { name, .. } if name == "thickness"),
        "{err}"
    );
    let mut bad_h = h.clone();
    bad_h[2] = 0.0;
    let err = linear_swelling(&a0, &dry, 0.01, &bad_h).unwrap_err();
    assert!(
        matches!(&err, ShellError::InvalidValue { name, index: 2, .. } if name == "thickness"),
        "{err}"
    );
    let short = FaceMoisture::uniform(n - 1, 0.0, 0.0).unwrap();
    let err = linear_swelling(&a0, &short, 0.01, &h).unwrap_err();
    assert!(
        matches!(&err, ShellError::FieldLength { name, .. } if name == "moisture"),
        "{err}"
    );

    let mut minus = vec![0.0; n];
    minus[5] = -100.0; // 1 + m⁻μ = 1 − 100 · 0.01 = 0
    let wet = FaceMoisture::from_faces(vec![0.0; n], minus).unwrap();
    match linear_swelling(&a0, &wet, 0.01, &h) {
        Err(ShellError::SwellingFactorNotPositive {
            face: 5,
            factor_name,
            factor,
        }) => {
            assert_eq!((factor_name, factor), ("1 + m⁻μ", 0.0));
        }
        other => panic!("expected SwellingFactorNotPositive, got {other:?}"),
    }
    let bilayer = Bilayer {
        mu_plus: 0.0,
        mu_minus: 0.02,
    };
    let err = bilayer_swelling(&a0, &wet, bilayer, &h).unwrap_err();
    assert!(
        matches!(err, ShellError::SwellingFactorNotPositive { face: 5, .. }),
        "{err}"
    );
    let coefficients = MachineDirection {
        mu: 0.0,
        mu_perp: 0.01,
    };
    let directions = vec![Vector2::new(1.0, 0.0); n];
    match machine_direction_swelling(&a0, &wet, coefficients, &directions, &h) {
        Err(ShellError::SwellingFactorNotPositive {
            face: 5,
            factor_name,
            ..
        }) => {
            assert_eq!(factor_name, "1 + m⁻μ⊥");
        }
        other => panic!("expected SwellingFactorNotPositive, got {other:?}"),
    }
    let err = linear_swelling(&a0, &dry, f64::NAN, &h).unwrap_err();
    assert!(
        matches!(&err, ShellError::InvalidValue { name, .. } if name == "mu"),
        "{err}"
    );

    let mut zero_dir = directions.clone();
    zero_dir[3] = Vector2::zeros();
    let coefficients = MachineDirection {
        mu: 0.01,
        mu_perp: 0.0,
    };
    let err = machine_direction_swelling(&a0, &dry, coefficients, &zero_dir, &h).unwrap_err();
    assert!(
        matches!(&err, ShellError::InvalidValue { name, index: 3, .. } if name == "directions"),
        "{err}"
    );
    let err =
        machine_direction_swelling(&a0, &dry, coefficients, &directions[1..], &h).unwrap_err();
    assert!(
        matches!(&err, ShellError::FieldLength { name, .. } if name == "directions"),
        "{err}"
    );
    let err = fibre_directions_from_world(&mesh, |_| Vector3::z()).unwrap_err();
    assert!(
        matches!(&err, ShellError::InvalidValue { name, index: 0, .. } if name == "directions"),
        "{err}"
    );

    let mut s = vec![0.0; n];
    s[6] = f64::INFINITY;
    let err = isotropic_growth(&a0, &s).unwrap_err();
    assert!(
        matches!(&err, ShellError::InvalidValue { name, index: 6, .. } if name == "s"),
        "{err}"
    );
    let err = isotropic_growth(&a0, &s[1..]).unwrap_err();
    assert!(
        matches!(&err, ShellError::FieldLength { name, .. } if name == "s"),
        "{err}"
    );
}

#[test]
fn swelling_that_inverts_a_layer_metric_is_rejected() {
    // A thickness larger than the sphere's radius makes a⁰ − h b⁰ indefinite
    // through the expanded ā: the named SPD error, not a silent rest state.
    let mesh = sphere();
    let a0 = reference(&mesh);
    let n = mesh.num_faces();
    let moisture = FaceMoisture::uniform(n, -300.0, 0.0).unwrap();
    let err = linear_swelling(&a0, &moisture, 0.003, &vec![3.0; n]).unwrap_err();
    assert!(matches!(err, ShellError::RestMetricNotSpd { .. }), "{err}");
}

// ----- JSON ---------------------------------------------------------------------

#[test]
fn json_round_trip() {
    let mesh = sphere();
    let a0 = reference(&mesh);
    let n = mesh.num_faces();
    let moisture = FaceMoisture::uniform(n, 30.0, -10.0).unwrap();
    let forms = linear_swelling(&a0, &moisture, 0.0025, &vec![0.02; n]).unwrap();
    // serde_json without `float_roundtrip` may parse a shortest-digits float
    // one ulp off, so compare to 4ε rather than bitwise.
    let check = |back: &RestForms| {
        for f in 0..n {
            assert_close(&back.a_bar()[f], &forms.a_bar()[f], 4.0 * f64::EPSILON, "ā");
            assert_close(&back.b_bar()[f], &forms.b_bar()[f], 4.0 * f64::EPSILON, "b̄");
        }
    };
    check(&RestForms::from_json_str(&forms.to_json_string(), n).unwrap());
    let path = std::env::temp_dir().join(format!(
        "shell_koiter_rest_forms_{}.json",
        std::process::id()
    ));
    forms.write_json(&path).unwrap();
    let back = RestForms::read_json(&path, n);
    std::fs::remove_file(&path).unwrap();
    check(&back.unwrap());
    // The documented schema, written by hand.
    let json = r#"{"a_bar": [[2, 0.5, 0.5, 1]], "b_bar": [[0, 0, 0, -1]]}"#;
    let forms = RestForms::from_json_str(json, 1).unwrap();
    assert_eq!(forms.a_bar()[0], Matrix2::new(2.0, 0.5, 0.5, 1.0));
    assert_eq!(forms.b_bar()[0], Matrix2::new(0.0, 0.0, 0.0, -1.0));
}

#[test]
fn json_errors_name_the_field_and_face() {
    let id = "[1, 0, 0, 1]";
    let zero = "[0, 0, 0, 0]";
    let doc = |a: &str, b: &str| format!(r#"{{"a_bar": [{a}], "b_bar": [{b}]}}"#);

    let err = RestForms::from_json_str(&doc(&format!("{id}, {id}"), &format!("{zero}, {zero}")), 3)
        .unwrap_err();
    assert!(
        matches!(&err, ShellError::FieldLength { name, len: 2, expected: 3 } if name == "a_bar"),
        "{err}"
    );
    let err = RestForms::from_json_str(&doc(&format!("{id}, {id}"), zero), 2).unwrap_err();
    assert!(
        matches!(&err, ShellError::FieldLength { name, len: 1, expected: 2 } if name == "b_bar"),
        "{err}"
    );
    let err = RestForms::from_json_str(
        &doc(&format!("{id}, [1, 0, 1]"), &format!("{zero}, {zero}")),
        2,
    )
    .unwrap_err();
    assert!(
        matches!(&err, ShellError::FieldLength { name, len: 3, expected: 4 } if name == "a_bar[1]"),
        "{err}"
    );
    let err = RestForms::from_json_str(
        &doc(&format!("{id}, {id}"), &format!("{zero}, [0, null, 0, 0]")),
        2,
    )
    .unwrap_err();
    assert!(
        matches!(&err, ShellError::InvalidValue { name, index: 1, .. } if name == "b_bar"),
        "{err}"
    );
    let err = RestForms::from_json_str(
        &doc(&format!("{id}, [1, 2, 2, 1]"), &format!("{zero}, {zero}")),
        2,
    )
    .unwrap_err();
    assert!(
        matches!(err, ShellError::RestMetricNotSpd { face: 1, .. }),
        "{err}"
    );
    let err = RestForms::from_json_str(&doc(id, "[0, 1, 0, 0]"), 1).unwrap_err();
    assert!(
        matches!(err, ShellError::RestCurvatureInvalid { face: 0, .. }),
        "{err}"
    );
    let err = RestForms::from_json_str(
        r#"{"a_bar": [[1, 0, 0, 1]], "b_bar": [[0, 0, 0, 0]], "abar": []}"#,
        1,
    )
    .unwrap_err();
    assert!(
        matches!(&err, ShellError::Json { origin, .. } if origin == "<string>"),
        "{err}"
    );
    let err = RestForms::from_json_str("{\"a_bar\": [", 1).unwrap_err();
    assert!(matches!(err, ShellError::Json { .. }), "{err}");
    let err = RestForms::read_json("/nonexistent/rest_forms.json", 1).unwrap_err();
    assert!(
        matches!(err, ShellError::Geom(geom_common::Error::Io { .. })),
        "{err}"
    );
}

/// The metric of a sphere of radius R = 1/√K in geodesic polar coordinates
/// (polar angle ρ/R, azimuth θ) at the point (x, y) = ρ(cos θ, sin θ),
/// pulled back by a central-difference Jacobian of the embedding.
fn geodesic_polar_sphere_metric(k: f64, p: Vector2<f64>) -> Matrix2<f64> {
    let r = 1.0 / k.sqrt();
    let embed = |q: Vector2<f64>| {
        let (rho, theta) = (q.norm(), q.y.atan2(q.x));
        Vector3::new(
            r * (rho / r).sin() * theta.cos(),
            r * (rho / r).sin() * theta.sin(),
            r * (rho / r).cos(),
        )
    };
    let h = 1e-6;
    let dx = (embed(p + Vector2::new(h, 0.0)) - embed(p - Vector2::new(h, 0.0))) / (2.0 * h);
    let dy = (embed(p + Vector2::new(0.0, h)) - embed(p - Vector2::new(0.0, h))) / (2.0 * h);
    Matrix2::new(dx.dot(&dx), dx.dot(&dy), dy.dot(&dx), dy.dot(&dy))
}

#[test]
fn radial_metric_of_positive_curvature_is_the_spherical_cap() {
    // K = 4 (R = 1/2): ā^{xy} must equal the sphere's metric in geodesic
    // polar coordinates, up to the O(h²) ≈ 1e-12 of the central differences
    // (tolerance 1e-8 relative).
    let metric = RadialMetric {
        gaussian_curvature: 4.0,
    };
    for p in [
        Vector2::new(0.3, 0.1),
        Vector2::new(-0.7, 0.5),
        Vector2::new(0.01, -1.2),
    ] {
        let expected = geodesic_polar_sphere_metric(4.0, p);
        assert_close(&metric.metric_xy(p), &expected, 1e-8, "cap metric");
    }
    // At the centre the metric is Euclidean, and the series branch agrees
    // with the closed form where they meet.
    assert_eq!(metric.metric_xy(Vector2::zeros()), Matrix2::identity());
    let near: f64 = 4.99e-4;
    let closed = (2.0 * near).sin() / (2.0 * near);
    assert!((metric.circle_ratio(near) - closed).abs() < 1e-14);
}

#[test]
fn radial_metric_of_negative_curvature_has_k_equal_minus_phi_second_over_phi() {
    // φ(ρ) = ρ · circle_ratio(ρ); K = −φ''/φ by second differences
    // (h = 1e-4: error ≈ h² φ''''/12 ≈ 1e-9; tolerance 1e-5 relative).
    let metric = RadialMetric {
        gaussian_curvature: -3.0,
    };
    let phi = |rho: f64| rho * metric.circle_ratio(rho);
    let h = 1e-4;
    for rho in [0.2, 0.6, 1.0] {
        let second = (phi(rho + h) - 2.0 * phi(rho) + phi(rho - h)) / (h * h);
        let k = -second / phi(rho);
        assert!((k + 3.0).abs() < 3e-5, "K = {k} at ρ = {rho}");
    }
    // Circles grow faster than 2πρ.
    assert!(metric.circle_ratio(1.0) > 1.0);
}

#[test]
fn radial_metric_rejects_a_disk_larger_than_the_sphere() {
    // K = 16 and the unit disk: √K · 1 = 4 > π.
    let mesh = disk(1.0, 4).unwrap();
    let err = RadialMetric {
        gaussian_curvature: 16.0,
    }
    .rest_forms(&mesh)
    .unwrap_err();
    assert!(
        matches!(err, ShellError::InvalidParameter { ref name, .. } if name == "gaussian_curvature"),
        "{err}"
    );
    assert!(
        RadialMetric {
            gaussian_curvature: 4.0
        }
        .rest_forms(&mesh)
        .is_ok()
    );
}

#[test]
fn log_ramp_follows_the_conformal_factor_and_checks_its_fraction() {
    // ā₁ = λ²ā₀ with b̄₀ = 0, b̄₁ = ā₁/R: the log ramp gives λ^{2w}ā₀ and
    // b̄_w = w ā_w / R; the linear ramp is the entry-wise blend.
    let mesh = disk(1.0, 3).unwrap();
    let start = RestForms::no_growth(&mesh, shell_koiter::MidEdgeNormals::AreaWeighted).unwrap();
    let target = StereographicSphere { radius: 0.25 }
        .rest_forms(&mesh)
        .unwrap();
    let how = shell_koiter::growth::RestInterpolation::Log;
    let w = 0.3;
    let ramp = start.interpolate(&target, w, how).unwrap();
    let x = mesh.positions();
    for (f, face) in mesh.faces().iter().enumerate() {
        let c = face.iter().map(|&v| x[v]).sum::<Vector3<f64>>() / 3.0;
        let lambda = StereographicSphere { radius: 0.25 }.conformal_factor(c.xy());
        let expected = start.a_bar()[f] * lambda.powf(2.0 * w);
        assert!(
            (ramp.a_bar()[f] - expected).norm() < 1e-12 * expected.norm(),
            "face {f}"
        );
        let b = ramp.a_bar()[f] * (w / 0.25);
        assert!((ramp.b_bar()[f] - b).norm() < 1e-12 * b.norm(), "face {f}");
    }
    let linear = shell_koiter::growth::RestInterpolation::Linear;
    let mid = start.interpolate(&target, 0.5, linear).unwrap();
    assert!((mid.a_bar()[0] - (start.a_bar()[0] + target.a_bar()[0]) * 0.5).norm() < 1e-15);
    for bad in [-0.1, 1.5, f64::NAN] {
        assert!(matches!(
            start.interpolate(&target, bad, how),
            Err(shell_koiter::ShellError::InvalidParameter { .. })
        ));
    }
    let other = RestForms::no_growth(
        &disk(1.0, 2).unwrap(),
        shell_koiter::MidEdgeNormals::AreaWeighted,
    )
    .unwrap();
    assert!(matches!(
        start.interpolate(&other, w, how),
        Err(shell_koiter::ShellError::FieldLength { .. })
    ));
}
