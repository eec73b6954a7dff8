//! Tests of the `meshless_laplacian` module.

use geom_common::Error;
use geom_common::generators::{DiagonalPattern, grid, jitter_interior};
use geom_common::laplacian::{CotanLaplacian, barycentric_areas};
use geom_common::meshless_laplacian::{MeshlessLaplacian, MeshlessOptions};
use geom_common::neighborhood::Neighborhoods;
use geom_common::tangent_plane::{RestCoordinates, plane_fit};
use nalgebra::{Rotation2, Rotation3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// The vertices of a jittered `n × n` grid of the unit square (interior
/// vertices moved by up to 0.35 of the spacing), as points in z = 0.
fn jittered_square(n: usize, seed: u64) -> Vec<Vector3<f64>> {
    let mesh = grid(1.0, 1.0, n, n, DiagonalPattern::Alternating).unwrap();
    jitter_interior(&mesh, 0.35, seed)
        .unwrap()
        .positions()
        .to_vec()
}

fn uvs(points: &[Vector3<f64>]) -> Vec<Vector2<f64>> {
    points.iter().map(|p| p.xy()).collect()
}

fn laplacian(rest: &RestCoordinates<2>) -> MeshlessLaplacian {
    MeshlessLaplacian::new(rest, &MeshlessOptions::default()).unwrap()
}

#[test]
fn quadratics_are_reproduced_exactly_on_jittered_points() {
    // Every sample, boundary and corner included: (L f)ᵢ = Δf = 2 (c₁₁ + c₂₂)
    // for random quadratics f (one per coordinate), to round-off (1e-9
    // relative to the weights' size 1/h²), and every row sums to zero.
    let points = jittered_square(9, 5);
    let nb = Neighborhoods::k_nearest(&points, 10).unwrap();
    let l = laplacian(&RestCoordinates::from_pattern(&uvs(&points), &nb));
    let mut rng = Pcg64::seed_from_u64(11);
    let mut c = [[0.0; 6]; 3];
    for row in &mut c {
        for v in row.iter_mut() {
            *v = rng.random_range(-2.0..2.0);
        }
    }
    let f = |c: &[f64; 6], p: &Vector3<f64>| {
        c[0] + c[1] * p.x + c[2] * p.y + c[3] * p.x * p.x + c[4] * p.x * p.y + c[5] * p.y * p.y
    };
    let y: Vec<Vector3<f64>> = points
        .iter()
        .map(|p| Vector3::new(f(&c[0], p), f(&c[1], p), f(&c[2], p)))
        .collect();
    let expected = Vector3::from_fn(|k, _| 2.0 * (c[k][3] + c[k][5]));
    for (i, ly) in l.apply(&y).iter().enumerate() {
        let (_, vals) = l.row(i);
        let size: f64 = vals.iter().map(|v| v.abs()).sum();
        assert!(
            (ly - expected).norm() < 1e-9 * size.max(1.0),
            "sample {i}: {ly} vs {expected}"
        );
        assert!(vals.iter().sum::<f64>().abs() < 1e-12 * size, "row {i}");
        // Well-spread neighbourhoods, corners included, are far from the
        // default limit 1e8 (the worst here is about 180).
        assert!(l.condition(i) < 1e3, "sample {i}: {:e}", l.condition(i));
    }
}

/// The largest `|(L f)ᵢ + (L_cot f)ᵢ / Aᵢ|` over the interior vertices of a
/// regular `n × n` grid of the unit square (fixed diagonals: the cotangent
/// Laplacian is the five-point stencil there), neighbourhoods of radius
/// 2.01 h (12 neighbours inside, 5 at a corner).
fn grid_difference(n: usize, f: impl Fn(&Vector3<f64>) -> f64) -> f64 {
    let mesh = grid(1.0, 1.0, n, n, DiagonalPattern::Fixed).unwrap();
    let points = mesh.positions();
    let nb = Neighborhoods::within_radius(points, 2.01 / n as f64).unwrap();
    let meshless = laplacian(&RestCoordinates::from_pattern(&uvs(points), &nb));
    let cotan = CotanLaplacian::new(&mesh);
    let areas = barycentric_areas(&mesh);
    let y: Vec<Vector3<f64>> = points
        .iter()
        .map(|p| Vector3::new(f(p), 0.0, 0.0))
        .collect();
    let (lm, lc) = (meshless.apply(&y), cotan.apply(&y));
    let mut worst: f64 = 0.0;
    for i in 0..points.len() {
        let (gx, gy) = (i % (n + 1), i / (n + 1));
        if gx == 0 || gy == 0 || gx == n || gy == n {
            assert!(meshless.is_one_sided(i), "boundary vertex {i}");
            continue;
        }
        assert!(!meshless.is_one_sided(i), "interior vertex {i}");
        worst = worst.max((lm[i].x + lc[i].x / areas[i]).abs());
    }
    worst
}

#[test]
fn grid_interior_agrees_with_cotan_laplacian_over_area() {
    // Both stencils are exact on quadratics, so they agree there to
    // round-off; on a smooth function (|Δf| up to 13) both are O(h²)
    // accurate, and so is their difference (under 0.5 at h = 1/12): it must
    // shrink by more than 3 (4 for O(h²)) from h = 1/12 to h = 1/24.
    let quadratic = grid_difference(8, |p| 1.0 + p.x - 2.0 * p.y + 3.0 * p.x * p.x - p.x * p.y);
    assert!(quadratic < 1e-9, "{quadratic:e}");
    let smooth = |p: &Vector3<f64>| (2.0 * p.x).sin() * (3.0 * p.y).cos();
    let coarse = grid_difference(12, smooth);
    let fine = grid_difference(24, smooth);
    assert!(coarse < 0.5, "{coarse:e}");
    assert!(coarse / fine > 3.0, "{coarse:e} → {fine:e}");
}

fn assert_same_weights(a: &MeshlessLaplacian, b: &MeshlessLaplacian) {
    assert_eq!(a.len(), b.len());
    for i in 0..a.len() {
        let ((ca, va), (cb, vb)) = (a.row(i), b.row(i));
        assert_eq!(ca, cb);
        let size: f64 = va.iter().map(|v| v.abs()).sum();
        for (x, y) in va.iter().zip(vb) {
            assert!((x - y).abs() < 1e-10 * size, "row {i}: {x} vs {y}");
        }
        assert_eq!(a.is_one_sided(i), b.is_one_sided(i));
    }
}

#[test]
fn weights_are_invariant_under_rigid_motions_of_the_rest_coordinates() {
    // Rotating, reflecting or translating the flat pattern, or moving the
    // sheet rigidly in space before the plane fit, leaves every weight
    // unchanged (to 1e-10 of the row size).
    let points = jittered_square(8, 2);
    let nb = Neighborhoods::k_nearest(&points, 9).unwrap();
    let reference = laplacian(&RestCoordinates::from_pattern(&uvs(&points), &nb));
    let rotation = Rotation2::new(0.7);
    let t = Vector2::new(3.0, -1.5);
    let moved: Vec<Vector2<f64>> = uvs(&points).iter().map(|u| rotation * u + t).collect();
    assert_same_weights(
        &reference,
        &laplacian(&RestCoordinates::from_pattern(&moved, &nb)),
    );
    let mirrored: Vec<Vector2<f64>> = uvs(&points)
        .iter()
        .map(|u| Vector2::new(-u.x, u.y) + t)
        .collect();
    assert_same_weights(
        &reference,
        &laplacian(&RestCoordinates::from_pattern(&mirrored, &nb)),
    );
    let r3 = Rotation3::from_euler_angles(0.4, -1.1, 2.3);
    let shift = Vector3::new(-0.2, 5.0, 1.0);
    let in_space: Vec<Vector3<f64>> = points.iter().map(|p| r3 * p + shift).collect();
    assert_same_weights(
        &reference,
        &laplacian(&plane_fit(&in_space, &nb).coordinates),
    );
}

/// A 5 × 5 lattice of spacing 1 in z = 0 (point `5 y + x`).
fn lattice() -> Vec<Vector3<f64>> {
    (0..25)
        .map(|i| Vector3::new((i % 5) as f64, (i / 5) as f64, 0.0))
        .collect()
}

#[test]
fn bad_neighbourhoods_are_named_errors_with_the_sample() {
    let points = lattice();
    let uv = uvs(&points);
    // Too few neighbours: four cannot determine six coefficients.
    let nb = Neighborhoods::k_nearest(&points, 4).unwrap();
    let e = MeshlessLaplacian::new(
        &RestCoordinates::from_pattern(&uv, &nb),
        &Default::default(),
    );
    assert!(
        matches!(
            e,
            Err(Error::TooFewNeighbours {
                point: 0,
                found: 4,
                required: 5
            })
        ),
        "{e:?}"
    );

    // The centre sample 12 sees only the two lattice lines through it: the
    // quadratic x y vanishes at all its samples, so Δ is not determined.
    let good = Neighborhoods::k_nearest(&points, 8).unwrap();
    let mut lists: Vec<Vec<usize>> = good.iter().map(|(_, nb)| nb.to_vec()).collect();
    lists[12] = vec![10, 11, 13, 14, 2, 7, 17, 22];
    let cross = Neighborhoods::from_lists(lists.clone());
    let e = MeshlessLaplacian::new(
        &RestCoordinates::from_pattern(&uv, &cross),
        &Default::default(),
    );
    assert!(
        matches!(e, Err(Error::DegenerateQuadraticFit { point: 12, .. })),
        "{e:?}"
    );

    // Sample 7 sees its own lattice row and one sample below it: the
    // product of the two lines through it vanishes at all six samples.
    lists[12] = good.neighbours(12).to_vec();
    lists[7] = vec![5, 6, 8, 9, 2];
    let e = MeshlessLaplacian::new(
        &RestCoordinates::from_pattern(&uv, &Neighborhoods::from_lists(lists)),
        &Default::default(),
    );
    assert!(
        matches!(e, Err(Error::DegenerateQuadraticFit { point: 7, .. })),
        "{e:?}"
    );

    // Collinear samples.
    let line: Vec<Vector3<f64>> = (0..8).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
    let nb = Neighborhoods::k_nearest(&line, 6).unwrap();
    let e = MeshlessLaplacian::new(
        &RestCoordinates::from_pattern(&uvs(&line), &nb),
        &Default::default(),
    );
    assert!(
        matches!(e, Err(Error::DegenerateQuadraticFit { point: 0, .. })),
        "{e:?}"
    );

    // A zero rest offset: two samples at the same pattern position.
    let mut coincident = uv.clone();
    coincident[13] = coincident[12];
    let e = MeshlessLaplacian::new(
        &RestCoordinates::from_pattern(&coincident, &good),
        &Default::default(),
    );
    assert!(
        matches!(
            e,
            Err(Error::DuplicatePoints {
                first: 12,
                second: 13
            })
        ),
        "{e:?}"
    );

    let rest = RestCoordinates::from_pattern(&uv, &good);
    for options in [
        MeshlessOptions {
            support_scale: 1.0,
            ..Default::default()
        },
        MeshlessOptions {
            max_condition: f64::NAN,
            ..Default::default()
        },
    ] {
        let e = MeshlessLaplacian::new(&rest, &options);
        assert!(matches!(e, Err(Error::InvalidParameter { .. })), "{e:?}");
    }
    assert!(MeshlessLaplacian::new(&rest, &Default::default()).is_ok());
}

#[test]
fn weights_do_not_depend_on_the_number_of_threads() {
    let points = jittered_square(12, 8);
    let nb = Neighborhoods::k_nearest(&points, 10).unwrap();
    let rest = RestCoordinates::from_pattern(&uvs(&points), &nb);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| laplacian(&rest))
    };
    assert_eq!(run(1), run(3));
}
