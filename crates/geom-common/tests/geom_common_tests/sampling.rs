//! Tests of the `sampling` module.

use geom_common::generators::{DiagonalPattern, grid, icosphere, jitter_interior};
use geom_common::sampling::{
    FACE_ATTRIBUTE, InsideTest, VOLUME_ATTRIBUTE, sample_surface, sample_volume,
};
use geom_common::{Error, TriMesh};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// `|observed − p| ≤ 4σ` for the fraction of `n` Bernoulli(p) trials: fails
/// by chance with probability 6 · 10⁻⁵ (and the seeds are fixed).
#[track_caller]
fn assert_binomial_fraction(hits: usize, n: usize, p: f64) {
    let observed = hits as f64 / n as f64;
    let sigma = (p * (1.0 - p) / n as f64).sqrt();
    assert!(
        (observed - p).abs() <= 4.0 * sigma,
        "fraction {observed} vs {p} (σ = {sigma})"
    );
}

/// The unit cube [0, 1]³ with outward normals; each square face is split
/// along a diagonal whose yz projection is the line y = z or a face edge, so
/// rays towards +x through y = z hit faces exactly on an edge.
fn unit_cube() -> TriMesh {
    let positions = (0..8)
        .map(|i| Vector3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
        .collect();
    let faces = vec![
        [0, 2, 3],
        [0, 3, 1],
        [4, 5, 7],
        [4, 7, 6],
        [0, 1, 5],
        [0, 5, 4],
        [2, 6, 7],
        [2, 7, 3],
        [0, 4, 6],
        [0, 6, 2],
        [1, 3, 7],
        [1, 7, 5],
    ];
    TriMesh::try_new(positions, faces).unwrap()
}

// ----- surface ------------------------------------------------------------

#[test]
fn surface_samples_lie_on_their_faces() {
    let mesh = grid(2.0, 1.0, 5, 3, DiagonalPattern::UnionJack).unwrap();
    let cloud = sample_surface(&mesh, 2000, 1);
    assert_eq!(cloud.len(), 2000);
    let faces = cloud.attribute(FACE_ATTRIBUTE).unwrap();
    assert_eq!(faces.len(), 2000);
    for (p, &f) in cloud.positions().iter().zip(faces) {
        assert_eq!(f.fract(), 0.0);
        let [a, b, c] = mesh.faces()[f as usize].map(|v| mesh.positions()[v]);
        assert_eq!(p.z, 0.0);
        // Barycentric coordinates from sub-areas; the sqrt trick keeps them in
        // [0, 1] up to a few ulps.
        let total = (b - a).cross(&(c - a)).z;
        let l1 = (c - b).cross(&(p - b)).z / total;
        let l2 = (a - c).cross(&(p - c)).z / total;
        let l3 = 1.0 - l1 - l2;
        assert!(
            [l1, l2, l3].iter().all(|&l| l >= -1e-12),
            "{p:?} outside face {f}"
        );
    }
}

#[test]
fn sphere_samples_lie_on_the_mesh() {
    let radius = 1.5;
    let mesh = icosphere(radius, 2).unwrap();
    let cloud = sample_surface(&mesh, 1000, 2);
    for (p, &f) in cloud
        .positions()
        .iter()
        .zip(cloud.attribute(FACE_ATTRIBUTE).unwrap())
    {
        let f = f as usize;
        let a = mesh.positions()[mesh.faces()[f][0]];
        let n = mesh.face_area_normal(f).normalize();
        // Distance to the face's plane: round-off of a convex combination.
        assert!((p - a).dot(&n).abs() < 1e-12 * radius);
        // Between the inscribed and circumscribed spheres of the polytope.
        assert!(p.norm() <= radius * (1.0 + 1e-12) && p.norm() > 0.9 * radius);
    }
}

#[test]
fn surface_sampling_is_area_uniform() {
    // Jittered interior vertices make the face areas unequal and the faces
    // straddle x = 0.5, while the exact fraction of area with x < 0.5 stays
    // 1/2 (the boundary is fixed).
    let mesh = grid(1.0, 1.0, 6, 6, DiagonalPattern::Alternating).unwrap();
    let mesh = jitter_interior(&mesh, 0.45, 5).unwrap();
    let n = 40_000;
    let cloud = sample_surface(&mesh, n, 3);
    let left = cloud.positions().iter().filter(|p| p.x < 0.5).count();
    assert_binomial_fraction(left, n, 0.5);
    // And a region not aligned with anything: the disk of radius 0.3 at the
    // centre covers 0.09 π of the square.
    let centre = Vector3::new(0.5, 0.5, 0.0);
    let inside = cloud
        .positions()
        .iter()
        .filter(|p| (*p - centre).norm() < 0.3)
        .count();
    assert_binomial_fraction(inside, n, 0.09 * std::f64::consts::PI);
    // Per face: the count on one face is binomial in its area fraction.
    let faces = cloud.attribute(FACE_ATTRIBUTE).unwrap();
    let f = 17;
    let on_face = faces.iter().filter(|&&g| g as usize == f).count();
    assert_binomial_fraction(on_face, n, mesh.face_area(f) / mesh.area());
}

#[test]
fn surface_sampling_is_deterministic() {
    let mesh = icosphere(1.0, 1).unwrap();
    let a = sample_surface(&mesh, 500, 9);
    assert_eq!(a, sample_surface(&mesh, 500, 9));
    assert_ne!(a.positions(), sample_surface(&mesh, 500, 10).positions());
    // A longer run starts with the shorter one: draws are per sample.
    assert_eq!(
        &sample_surface(&mesh, 800, 9).positions()[..500],
        a.positions()
    );
    assert!(sample_surface(&mesh, 0, 9).is_empty());
}

// ----- volume -------------------------------------------------------------

#[test]
fn volume_sampling_requires_a_closed_mesh() {
    let mesh = grid(1.0, 1.0, 3, 2, DiagonalPattern::Fixed).unwrap();
    assert!(matches!(
        sample_volume(&mesh, 0.1, 0),
        Err(Error::NotClosed { boundary_edges: 10 })
    ));
    assert!(matches!(
        InsideTest::try_new(&mesh),
        Err(Error::NotClosed { .. })
    ));
}

#[test]
fn volume_sampling_rejects_bad_spacing() {
    let mesh = icosphere(1.0, 1).unwrap();
    for spacing in [0.0, -0.1, f64::NAN, 1e-6] {
        assert!(
            matches!(
                sample_volume(&mesh, spacing, 0),
                Err(Error::InvalidParameter {
                    name: "spacing",
                    ..
                })
            ),
            "spacing {spacing}"
        );
    }
}

#[test]
fn inside_test_agrees_with_the_convex_polytope() {
    // The icosphere is convex: p is inside iff it is behind every face plane.
    let mesh = icosphere(1.0, 3).unwrap();
    let inside = InsideTest::try_new(&mesh).unwrap();
    let planes: Vec<(Vector3<f64>, Vector3<f64>)> = (0..mesh.num_faces())
        .map(|f| {
            (
                mesh.positions()[mesh.faces()[f][0]],
                mesh.face_area_normal(f).normalize(),
            )
        })
        .collect();
    let mut rng = Pcg64::seed_from_u64(4);
    let mut checked = 0;
    for _ in 0..20_000 {
        let p = Vector3::from_fn(|_, _| rng.random_range(-1.2..1.2));
        let depth = planes
            .iter()
            .map(|(a, n)| (p - a).dot(n))
            .fold(f64::NEG_INFINITY, f64::max);
        // Skip points within round-off of the surface, where either answer
        // is allowed.
        if depth.abs() < 1e-9 {
            continue;
        }
        checked += 1;
        assert_eq!(inside.contains(&p), depth < 0.0, "{p:?} (depth {depth})");
    }
    assert!(checked > 19_000);
}

#[test]
fn inside_test_handles_rays_through_edges_and_vertices() {
    let cube = unit_cube();
    // Sums of products of 0s and 1s, divided by 6: exact up to one rounding.
    assert!((cube.signed_volume() - 1.0).abs() < 1e-15);
    let inside = InsideTest::try_new(&cube).unwrap();
    // (y, z) on the face diagonals y = z, on edges of the binning and at
    // a quarter lattice: every ray hits face edges exactly.
    for iy in 1..8 {
        for iz in 1..8 {
            let (y, z) = (iy as f64 / 8.0, iz as f64 / 8.0);
            for ix in 1..8 {
                let x = ix as f64 / 8.0;
                assert!(inside.contains(&Vector3::new(x, y, z)), "({x}, {y}, {z})");
            }
            for x in [-1.0, -1e-3, 1.0 + 1e-3, 2.0] {
                assert!(!inside.contains(&Vector3::new(x, y, z)), "({x}, {y}, {z})");
            }
        }
    }
    // Outside the yz shadow altogether.
    assert!(!inside.contains(&Vector3::new(0.5, 1.5, 0.5)));
    assert!(!inside.contains(&Vector3::new(0.5, 0.5, -0.5)));
}

#[test]
fn inside_test_handles_nested_shells() {
    // A hollow ball: the outer sphere outward, the inner one inward.
    let outer = icosphere(1.0, 2).unwrap();
    let inner = icosphere(0.5, 2).unwrap();
    let n = outer.num_vertices();
    let mut positions = outer.positions().to_vec();
    positions.extend_from_slice(inner.positions());
    let mut faces = outer.faces().to_vec();
    faces.extend(inner.faces().iter().map(|&[a, b, c]| [a + n, c + n, b + n]));
    let shell = TriMesh::try_new(positions, faces).unwrap();
    assert_eq!(shell.topology().num_components(), 2);
    let inside = InsideTest::try_new(&shell).unwrap();
    for r in [0.0, 0.2, 0.45] {
        assert!(!inside.contains(&Vector3::new(r, 0.01, 0.02)), "r = {r}");
    }
    for r in [0.55, 0.7, 0.9, -0.7] {
        assert!(inside.contains(&Vector3::new(r, 0.01, 0.02)), "r = {r}");
    }
    assert!(!inside.contains(&Vector3::new(1.1, 0.0, 0.0)));

    // Samples lie outside the inner polytope, hence beyond its inradius,
    // and inside the outer one, hence within its circumradius 1.
    let inradius = (0..inner.num_faces())
        .map(|f| {
            let a = inner.positions()[inner.faces()[f][0]];
            a.dot(&inner.face_area_normal(f).normalize())
        })
        .fold(f64::INFINITY, f64::min);
    let cloud = sample_volume(&shell, 0.05, 8).unwrap();
    assert!(!cloud.is_empty());
    for p in cloud.positions() {
        assert!(p.norm() > inradius && p.norm() < 1.0, "{p:?}");
    }
}

#[test]
fn volume_samples_fill_the_ball_evenly() {
    let radius = 1.0;
    // The size the sampler is meant for: 20k faces, about 19k points.
    let mesh = icosphere(radius, 5).unwrap();
    assert_eq!(mesh.num_faces(), 20_480);
    let spacing = 0.06;
    let cloud = sample_volume(&mesh, spacing, 21).unwrap();
    let volume = mesh.signed_volume();
    let expected = volume / spacing.powi(3);
    let n = cloud.len();
    // Stratified: the count varies only through the cells cut by the
    // surface, less than a Poisson count of the same mean; 4 √N bounds it.
    assert!(
        (n as f64 - expected).abs() < 4.0 * expected.sqrt(),
        "{n} points, expected {expected}"
    );
    assert!(cloud.positions().iter().all(|p| p.norm() < radius));
    let volumes = cloud.attribute(VOLUME_ATTRIBUTE).unwrap();
    assert!(volumes.iter().all(|&v| v == spacing * spacing * spacing));
    // A half space and an axis-aligned sub-box well inside the ball hold
    // their volume fractions. Stratified sampling has less variance than
    // independent draws, so the binomial 4σ bound is conservative.
    let upper = cloud.positions().iter().filter(|p| p.z > 0.0).count();
    assert_binomial_fraction(upper, n, 0.5);
    let in_box = cloud
        .positions()
        .iter()
        .filter(|p| p.iter().all(|c| (-0.3..0.4).contains(c)))
        .count();
    assert_binomial_fraction(in_box, n, 0.7f64.powi(3) / volume);
}

#[test]
fn volume_sampling_is_deterministic_across_threads() {
    let mesh = icosphere(1.0, 3).unwrap();
    let run = |threads: usize, seed: u64| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| sample_volume(&mesh, 0.1, seed).unwrap())
    };
    let one = run(1, 5);
    assert!(one.len() > 3000);
    assert_eq!(one, run(2, 5));
    assert_eq!(one, run(4, 5));
    assert_ne!(one.positions(), run(2, 6).positions());
}
