//! Tests of the `generators` module.

use std::collections::BTreeSet;
use std::f64::consts::PI;

use geom_common::generators::{
    DiagonalPattern, annulus, cylinder, disk, grid, half_annulus, icosphere, jitter_interior,
    perturb_along_normals,
};
use geom_common::{Error, TriMesh};
use nalgebra::Vector3;

const PATTERNS: [DiagonalPattern; 3] = [
    DiagonalPattern::Fixed,
    DiagonalPattern::Alternating,
    DiagonalPattern::UnionJack,
];

/// Positions are built from a handful of flops each, so geometric identities
/// hold to a few ulps; 1e-12 (relative) leaves a wide margin.
const GEOMETRY_TOL: f64 = 1e-12;

#[track_caller]
fn assert_invalid_parameter(result: geom_common::Result<TriMesh>, expected_name: &str) {
    match result {
        Err(Error::InvalidParameter { name, .. }) => assert_eq!(name, expected_name),
        other => panic!("expected InvalidParameter({expected_name}), got {other:?}"),
    }
}

/// Every face of a flat mesh lies in z = 0 and is counter-clockwise from +z.
#[track_caller]
fn assert_flat_ccw(mesh: &TriMesh) {
    assert!(mesh.positions().iter().all(|p| p.z == 0.0));
    for f in 0..mesh.num_faces() {
        let n = mesh.face_area_normal(f);
        assert!(n.z > 0.0, "face {f} has normal {n:?}");
    }
}

/// Ratio of the longest to the shortest edge over all faces, and the
/// smallest angle in degrees.
fn quality(mesh: &TriMesh) -> (f64, f64) {
    let mut worst_ratio: f64 = 1.0;
    let mut min_angle: f64 = 180.0;
    for tri in mesh.faces() {
        let p = tri.map(|v| mesh.positions()[v]);
        let len = [0, 1, 2].map(|i| (p[(i + 1) % 3] - p[(i + 2) % 3]).norm());
        let (lo, hi) = (
            len.iter().copied().fold(f64::INFINITY, f64::min),
            len.iter().copied().fold(0.0, f64::max),
        );
        worst_ratio = worst_ratio.max(hi / lo);
        for i in 0..3 {
            let (a, b) = (p[(i + 1) % 3] - p[i], p[(i + 2) % 3] - p[i]);
            min_angle = min_angle.min(a.angle(&b).to_degrees());
        }
    }
    (worst_ratio, min_angle)
}

/// Errors of a sequence of refinements whose error should fall like h²:
/// successive ratios at the finest levels must be 4 within `tol`.
#[track_caller]
fn assert_second_order(errors: &[f64], tol: f64) {
    assert!(errors.iter().all(|&e| e > 0.0), "{errors:?}");
    let ratios: Vec<f64> = errors.windows(2).map(|w| w[0] / w[1]).collect();
    let last = *ratios.last().unwrap();
    assert!((last - 4.0).abs() < tol, "error ratios {ratios:?}");
}

// ----- grid ---------------------------------------------------------------

#[test]
fn grid_counts_topology_and_geometry() {
    for pattern in PATTERNS {
        for (nx, ny) in [(1, 1), (2, 2), (3, 2), (5, 7)] {
            let mesh = grid(2.0, 3.0, nx, ny, pattern).unwrap();
            let topology = mesh.topology();
            assert_eq!(mesh.num_vertices(), (nx + 1) * (ny + 1));
            assert_eq!(mesh.num_faces(), 2 * nx * ny);
            assert_eq!(topology.edges().len(), 3 * nx * ny + nx + ny);
            assert_eq!(topology.boundary_loops().len(), 1);
            assert_eq!(topology.boundary_loops()[0].len(), 2 * (nx + ny));
            assert_eq!(topology.euler_characteristic(), 1);
            assert_eq!(topology.genus(), 0);
            assert_eq!(topology.num_components(), 1);
            assert_flat_ccw(&mesh);
            assert!((mesh.area() - 6.0).abs() < GEOMETRY_TOL * 6.0);
            // Vertex (i, j) is j (nx + 1) + i; the far corner is exact.
            assert_eq!(mesh.positions()[nx], Vector3::new(2.0, 0.0, 0.0));
            assert_eq!(
                mesh.positions()[(nx + 1) * (ny + 1) - 1],
                Vector3::new(2.0, 3.0, 0.0)
            );
            let p = mesh.positions()[nx + 2];
            assert!((p.x - 2.0 / nx as f64).abs() < GEOMETRY_TOL);
            assert!((p.y - 3.0 / ny as f64).abs() < GEOMETRY_TOL);
        }
    }
}

/// The diagonal edges of a 2 × 2 grid (vertices 0..9, centre 4), as sorted pairs.
fn diagonals(pattern: DiagonalPattern) -> (BTreeSet<[usize; 2]>, TriMesh) {
    let mesh = grid(2.0, 2.0, 2, 2, pattern).unwrap();
    let p = mesh.positions();
    let set = mesh
        .topology()
        .edges()
        .iter()
        .filter(|&&[a, b]| p[a].x != p[b].x && p[a].y != p[b].y)
        .copied()
        .collect();
    (set, mesh)
}

#[test]
fn diagonal_patterns_on_a_two_by_two_grid() {
    // Grid points:  6 7 8
    //               3 4 5
    //               0 1 2
    let (fixed, mesh) = diagonals(DiagonalPattern::Fixed);
    assert_eq!(fixed, BTreeSet::from([[0, 4], [1, 5], [3, 7], [4, 8]]));
    assert_eq!(mesh.topology().vertex_neighbours(4), &[0, 1, 3, 5, 7, 8]);
    assert_eq!(mesh.faces()[..2], [[0, 1, 4], [0, 4, 3]]);

    let (alternating, mesh) = diagonals(DiagonalPattern::Alternating);
    assert_eq!(
        alternating,
        BTreeSet::from([[1, 3], [1, 5], [3, 7], [5, 7]])
    );
    assert_eq!(mesh.topology().vertex_neighbours(4), &[1, 3, 5, 7]);
    assert_eq!(mesh.faces()[..2], [[0, 1, 3], [1, 4, 3]]);

    let (union_jack, mesh) = diagonals(DiagonalPattern::UnionJack);
    assert_eq!(union_jack, BTreeSet::from([[0, 4], [2, 4], [4, 6], [4, 8]]));
    assert_eq!(
        mesh.topology().vertex_neighbours(4),
        &[0, 1, 2, 3, 5, 6, 7, 8]
    );
}

#[test]
fn diagonal_pattern_valences_on_a_larger_grid() {
    // Interior vertex valences: 6 everywhere for Fixed, 4 and 8 for the two
    // checkerboards.
    for (pattern, expected) in [
        (DiagonalPattern::Fixed, BTreeSet::from([6])),
        (DiagonalPattern::Alternating, BTreeSet::from([4, 8])),
        (DiagonalPattern::UnionJack, BTreeSet::from([4, 8])),
    ] {
        let mesh = grid(1.0, 1.0, 6, 6, pattern).unwrap();
        let boundary: BTreeSet<usize> = mesh
            .topology()
            .boundary_loops()
            .iter()
            .flatten()
            .copied()
            .collect();
        let valences: BTreeSet<usize> = (0..mesh.num_vertices())
            .filter(|v| !boundary.contains(v))
            .map(|v| mesh.topology().vertex_neighbours(v).len())
            .collect();
        assert_eq!(valences, expected, "{pattern:?}");
    }
    // The two checkerboards put their valence-8 vertices on opposite parities.
    let at = |pattern| {
        grid(1.0, 1.0, 2, 2, pattern)
            .unwrap()
            .topology()
            .vertex_neighbours(4)
            .len()
    };
    assert_eq!(at(DiagonalPattern::UnionJack), 8);
    assert_eq!(at(DiagonalPattern::Alternating), 4);
}

#[test]
fn grid_rejects_bad_parameters() {
    use DiagonalPattern::Fixed;
    assert_invalid_parameter(grid(0.0, 1.0, 1, 1, Fixed), "width");
    assert_invalid_parameter(grid(f64::NAN, 1.0, 1, 1, Fixed), "width");
    assert_invalid_parameter(grid(1.0, -1.0, 1, 1, Fixed), "height");
    assert_invalid_parameter(grid(1.0, f64::INFINITY, 1, 1, Fixed), "height");
    assert_invalid_parameter(grid(1.0, 1.0, 0, 1, Fixed), "nx");
    assert_invalid_parameter(grid(1.0, 1.0, 1, 0, Fixed), "ny");
}

// ----- disk and annuli ----------------------------------------------------

#[test]
fn disk_counts_and_rings() {
    for rings in 1..=6 {
        let mesh = disk(2.0, rings).unwrap();
        let topology = mesh.topology();
        assert_eq!(mesh.num_vertices(), 1 + 3 * rings * (rings + 1));
        assert_eq!(mesh.num_faces(), 6 * rings * rings);
        assert_eq!(topology.euler_characteristic(), 1);
        assert_eq!(topology.genus(), 0);
        assert_eq!(topology.boundary_loops().len(), 1);
        assert_eq!(topology.boundary_loops()[0].len(), 6 * rings);
        assert_flat_ccw(&mesh);
        assert_eq!(mesh.positions()[0], Vector3::zeros());
        for k in 1..=rings {
            let start = 1 + 3 * k * (k - 1);
            let r = k as f64 * 2.0 / rings as f64;
            for v in start..start + 6 * k {
                assert!((mesh.positions()[v].norm() - r).abs() < GEOMETRY_TOL);
            }
        }
        // The hexagonal lattice: every interior vertex has valence 6.
        let boundary: BTreeSet<usize> = topology.boundary_loops()[0].iter().copied().collect();
        for v in (0..mesh.num_vertices()).filter(|v| !boundary.contains(v)) {
            assert_eq!(topology.vertex_neighbours(v).len(), 6, "vertex {v}");
        }
        assert_eq!(topology.vertex_neighbours(0).len(), 6);
    }
}

#[test]
fn disk_area_converges_quadratically() {
    let r = 1.5;
    let mut errors = Vec::new();
    for rings in [4, 8, 16, 32] {
        let mesh = disk(r, rings).unwrap();
        // A flat mesh covering the inscribed regular 6n-gon exactly.
        let polygon = 3.0 * rings as f64 * r * r * (PI / (3.0 * rings as f64)).sin();
        assert!((mesh.area() - polygon).abs() < GEOMETRY_TOL * polygon);
        errors.push(PI * r * r - mesh.area());
    }
    // Polygon deficit (π³/54) r² n⁻² + O(n⁻⁴): at n = 32 the ratio is 4 within 0.25 %.
    assert_second_order(&errors, 0.01);
}

#[test]
fn disk_triangles_are_near_equilateral() {
    let (ratio, min_angle) = quality(&disk(1.0, 12).unwrap());
    // Rings on circles rather than hexagons stretch the triangles next to the
    // sector corners (1.42 measured at 12 rings); equilateral would be 1.
    assert!(ratio < 1.5, "edge ratio {ratio}");
    // 44.9° measured at 12 rings; equilateral would be 60°.
    assert!(min_angle > 40.0, "min angle {min_angle}");
}

/// Vertex counts of the annulus rings, as documented.
fn annulus_ring_counts(r_inner: f64, r_outer: f64, rings: usize, half: bool) -> Vec<usize> {
    let h = (r_outer - r_inner) / rings as f64;
    (0..=rings)
        .map(|k| {
            let r = if k == rings {
                r_outer
            } else {
                r_inner + k as f64 * h
            };
            if half {
                ((3.0 * r / h).round() as usize).max(2) + 1
            } else {
                ((6.0 * r / h).round() as usize).max(3)
            }
        })
        .collect()
}

#[test]
fn annulus_counts_topology_and_orientation() {
    for (r_inner, r_outer, rings) in [(0.5, 1.0, 1), (0.5, 1.0, 4), (0.1, 2.0, 7), (1.0, 1.2, 3)] {
        let mesh = annulus(r_inner, r_outer, rings).unwrap();
        let counts = annulus_ring_counts(r_inner, r_outer, rings, false);
        let topology = mesh.topology();
        assert_eq!(mesh.num_vertices(), counts.iter().sum::<usize>());
        let faces: usize = counts.windows(2).map(|w| w[0] + w[1]).sum();
        assert_eq!(mesh.num_faces(), faces);
        assert_eq!(topology.euler_characteristic(), 0);
        assert_eq!(topology.genus(), 0);
        assert_eq!(topology.boundary_loops().len(), 2);
        assert_eq!(topology.boundary_loops()[0].len(), counts[0]);
        assert_eq!(topology.boundary_loops()[1].len(), counts[rings]);
        assert_flat_ccw(&mesh);
        for p in mesh.positions() {
            let r = p.norm();
            assert!(r > r_inner * (1.0 - GEOMETRY_TOL) && r < r_outer * (1.0 + GEOMETRY_TOL));
        }
        // Near-equilateral by construction wherever the hole is not smaller
        // than the spacing h (a ring of 3 around a tiny hole cannot be).
        if r_inner >= (r_outer - r_inner) / rings as f64 {
            let (ratio, min_angle) = quality(&mesh);
            assert!(
                ratio < 2.0 && min_angle > 30.0,
                "{r_inner} {r_outer} {rings}: {ratio} {min_angle}"
            );
        }
    }
}

#[test]
fn punctured_disk_has_hexagonal_ring_counts() {
    // With r_inner ≪ h the ring counts are round(6k + 6 r_inner / h) = 6k.
    let (rings, h) = (5, 0.2);
    let mesh = annulus(0.01, 0.01 + rings as f64 * h, rings).unwrap();
    let counts = annulus_ring_counts(0.01, 0.01 + rings as f64 * h, rings, false);
    assert_eq!(counts, [3, 6, 12, 18, 24, 30]);
    assert_eq!(mesh.num_vertices(), 93);
    assert_eq!(mesh.topology().genus(), 0);
}

fn annulus_area_errors(r_inner: f64, r_outer: f64, levels: &[usize]) -> Vec<f64> {
    let exact = PI * (r_outer * r_outer - r_inner * r_inner);
    levels
        .iter()
        .map(|&rings| {
            let mesh = annulus(r_inner, r_outer, rings).unwrap();
            let counts = annulus_ring_counts(r_inner, r_outer, rings, false);
            let polygon = |r: f64, n: usize| 0.5 * n as f64 * r * r * (2.0 * PI / n as f64).sin();
            let expected = polygon(r_outer, counts[rings]) - polygon(r_inner, counts[0]);
            assert!((mesh.area() - expected).abs() < GEOMETRY_TOL * expected);
            exact - mesh.area()
        })
        .collect()
}

#[test]
fn annulus_area_converges() {
    // 6 r / h is an integer on both rings: the O(h²) polygon deficits of the
    // two boundaries cancel and the error is O(h⁴); at h = 0.025 the next
    // term is below 0.1 %, so the ratio is 16 within 1 %.
    let errors = annulus_area_errors(0.4, 1.0, &[3, 6, 12, 24]);
    let ratios: Vec<f64> = errors.windows(2).map(|w| w[0] / w[1]).collect();
    assert!((ratios[2] - 16.0).abs() < 0.16, "{ratios:?}");
    // Rounded counts break the cancellation (the error may take either
    // sign), but each boundary still misses at most about (π³/54) h², so
    // |error| ≤ (π³/27) h²: second order at worst.
    let levels = [3, 6, 12, 24, 48];
    let errors = annulus_area_errors(0.37, 1.0, &levels);
    for (rings, error) in levels.iter().zip(&errors) {
        let h = 0.63 / *rings as f64;
        assert!(error.abs() <= PI.powi(3) / 27.0 * h * h, "{errors:?}");
    }
}

#[test]
fn half_annulus_counts_and_shape() {
    for (r_inner, r_outer, rings) in [(0.5, 1.0, 1), (0.5, 1.0, 4), (0.2, 1.0, 6)] {
        let mesh = half_annulus(r_inner, r_outer, rings).unwrap();
        let counts = annulus_ring_counts(r_inner, r_outer, rings, true);
        let topology = mesh.topology();
        assert_eq!(mesh.num_vertices(), counts.iter().sum::<usize>());
        // A ring of n + 1 vertices has n segments.
        let faces: usize = counts.windows(2).map(|w| w[0] + w[1] - 2).sum();
        assert_eq!(mesh.num_faces(), faces);
        assert_eq!(topology.euler_characteristic(), 1);
        assert_eq!(topology.genus(), 0);
        assert_eq!(topology.boundary_loops().len(), 1);
        assert_flat_ccw(&mesh);
        assert!(mesh.positions().iter().all(|p| p.y >= 0.0));
        // The straight sides lie exactly on the x axis.
        let on_axis = mesh.positions().iter().filter(|p| p.y == 0.0).count();
        assert_eq!(on_axis, 2 * (rings + 1));
        let (ratio, min_angle) = quality(&mesh);
        assert!(ratio < 2.0 && min_angle > 30.0, "{ratio} {min_angle}");
    }
}

#[test]
fn half_annulus_area_converges() {
    // 3 r / h is an integer on both arcs (see `annulus_area_converges`):
    // fourth order, ratio 16 within 1 %.
    let (r_inner, r_outer) = (0.5, 1.0);
    let exact = 0.5 * PI * (r_outer * r_outer - r_inner * r_inner);
    let errors: Vec<f64> = [4, 8, 16, 32]
        .iter()
        .map(|&rings| exact - half_annulus(r_inner, r_outer, rings).unwrap().area())
        .collect();
    let ratios: Vec<f64> = errors.windows(2).map(|w| w[0] / w[1]).collect();
    assert!(
        errors[3] > 0.0 && (ratios[2] - 16.0).abs() < 0.16,
        "{ratios:?}"
    );
}

#[test]
fn annuli_reject_bad_parameters() {
    for make in [annulus, half_annulus] {
        assert_invalid_parameter(make(0.0, 1.0, 2), "r_inner");
        assert_invalid_parameter(make(-0.5, 1.0, 2), "r_inner");
        assert_invalid_parameter(make(1.0, 1.0, 2), "r_inner");
        assert_invalid_parameter(make(2.0, 1.0, 2), "r_inner");
        assert_invalid_parameter(make(0.5, f64::NAN, 2), "r_outer");
        assert_invalid_parameter(make(0.5, 1.0, 0), "rings");
    }
    assert_invalid_parameter(disk(0.0, 2), "radius");
    assert_invalid_parameter(disk(1.0, 0), "rings");
}

// ----- cylinder -----------------------------------------------------------

#[test]
fn cylinder_counts_topology_and_normals() {
    for (n_around, n_along) in [(3, 1), (8, 3), (17, 5)] {
        let (radius, length) = (0.7, 2.5);
        let mesh = cylinder(radius, length, n_around, n_along).unwrap();
        let topology = mesh.topology();
        assert_eq!(mesh.num_vertices(), n_around * (n_along + 1));
        assert_eq!(mesh.num_faces(), 2 * n_around * n_along);
        assert_eq!(topology.edges().len(), n_around * (3 * n_along + 1));
        assert_eq!(topology.euler_characteristic(), 0);
        assert_eq!(topology.genus(), 0);
        assert_eq!(topology.boundary_loops().len(), 2);
        for cycle in topology.boundary_loops() {
            assert_eq!(cycle.len(), n_around);
            let z = mesh.positions()[cycle[0]].z;
            assert!(z == 0.0 || z == length);
            assert!(cycle.iter().all(|&v| mesh.positions()[v].z == z));
        }
        for p in mesh.positions() {
            assert!((p.xy().norm() - radius).abs() < GEOMETRY_TOL);
            assert!((0.0..=length).contains(&p.z));
        }
        for (f, tri) in mesh.faces().iter().enumerate() {
            let centroid: Vector3<f64> = tri
                .iter()
                .map(|&v| mesh.positions()[v])
                .sum::<Vector3<f64>>()
                / 3.0;
            let radial = Vector3::new(centroid.x, centroid.y, 0.0);
            let n = mesh.face_area_normal(f);
            assert!(n.dot(&radial) > 0.0, "face {f} points inwards");
            assert!(n.z.abs() < GEOMETRY_TOL, "face {f} is not vertical");
        }
    }
}

#[test]
fn cylinder_area_converges_quadratically() {
    let (radius, length) = (1.0, 3.0);
    let exact = 2.0 * PI * radius * length;
    let mut errors = Vec::new();
    for n in [8, 16, 32, 64] {
        let mesh = cylinder(radius, length, n, 4).unwrap();
        // Inscribed prism: perimeter of the regular n-gon times the length.
        let prism = 2.0 * n as f64 * radius * (PI / n as f64).sin() * length;
        assert!((mesh.area() - prism).abs() < GEOMETRY_TOL * prism);
        errors.push(exact - mesh.area());
    }
    assert_second_order(&errors, 0.01);
}

#[test]
fn cylinder_rejects_bad_parameters() {
    assert_invalid_parameter(cylinder(0.0, 1.0, 8, 2), "radius");
    assert_invalid_parameter(cylinder(1.0, -1.0, 8, 2), "length");
    assert_invalid_parameter(cylinder(1.0, 1.0, 2, 2), "n_around");
    assert_invalid_parameter(cylinder(1.0, 1.0, 8, 0), "n_along");
}

// ----- icosphere ----------------------------------------------------------

#[test]
fn icosphere_counts_topology_and_orientation() {
    let radius = 2.5;
    for s in 0..=4u32 {
        let mesh = icosphere(radius, s as usize).unwrap();
        let topology = mesh.topology();
        let four = 4usize.pow(s);
        assert_eq!(mesh.num_vertices(), 10 * four + 2);
        assert_eq!(mesh.num_faces(), 20 * four);
        assert_eq!(topology.edges().len(), 30 * four);
        assert!(topology.boundary_loops().is_empty());
        assert_eq!(topology.euler_characteristic(), 2);
        assert_eq!(topology.genus(), 0);
        assert_eq!(topology.num_components(), 1);
        for p in mesh.positions() {
            assert!((p.norm() - radius).abs() < GEOMETRY_TOL * radius);
        }
        assert!(mesh.signed_volume() > 0.0);
        for (f, tri) in mesh.faces().iter().enumerate() {
            let centroid: Vector3<f64> = tri.iter().map(|&v| mesh.positions()[v]).sum();
            assert!(
                mesh.face_area_normal(f).dot(&centroid) > 0.0,
                "face {f} points inwards"
            );
        }
    }
    // The 12 icosahedron vertices have valence 5, all others 6.
    let mesh = icosphere(1.0, 2).unwrap();
    for v in 0..mesh.num_vertices() {
        let expected = if v < 12 { 5 } else { 6 };
        assert_eq!(mesh.topology().vertex_neighbours(v).len(), expected);
    }
}

#[test]
fn icosphere_area_and_volume_converge_quadratically() {
    let radius = 1.0;
    let (mut area_errors, mut volume_errors) = (Vec::new(), Vec::new());
    for s in 1..=5 {
        let mesh = icosphere(radius, s).unwrap();
        area_errors.push(4.0 * PI * radius * radius - mesh.area());
        volume_errors.push(4.0 / 3.0 * PI * radius.powi(3) - mesh.signed_volume());
    }
    // Edge lengths halve only asymptotically (projection stretches the
    // triangles unevenly), so the ratio approaches 4 from below: 2 %.
    assert_second_order(&area_errors, 0.08);
    assert_second_order(&volume_errors, 0.08);
}

#[test]
fn icosphere_rejects_bad_parameters() {
    assert_invalid_parameter(icosphere(0.0, 1), "radius");
    assert_invalid_parameter(icosphere(-1.0, 1), "radius");
    assert_invalid_parameter(icosphere(1.0, 13), "subdivisions");
}

#[test]
fn generators_are_deterministic() {
    let pairs = [
        (
            grid(1.0, 2.0, 4, 3, DiagonalPattern::UnionJack),
            grid(1.0, 2.0, 4, 3, DiagonalPattern::UnionJack),
        ),
        (disk(1.0, 5), disk(1.0, 5)),
        (annulus(0.3, 1.0, 4), annulus(0.3, 1.0, 4)),
        (half_annulus(0.3, 1.0, 4), half_annulus(0.3, 1.0, 4)),
        (cylinder(1.0, 2.0, 9, 4), cylinder(1.0, 2.0, 9, 4)),
        (icosphere(1.0, 3), icosphere(1.0, 3)),
    ];
    for (a, b) in pairs {
        assert_eq!(a.unwrap(), b.unwrap());
    }
}

// ----- jitter -------------------------------------------------------------

fn boundary_vertices(mesh: &TriMesh) -> BTreeSet<usize> {
    mesh.topology()
        .boundary_loops()
        .iter()
        .flatten()
        .copied()
        .collect()
}

/// Shortest edge at each vertex.
fn shortest_edges(mesh: &TriMesh) -> Vec<f64> {
    (0..mesh.num_vertices())
        .map(|v| {
            mesh.topology()
                .vertex_neighbours(v)
                .iter()
                .map(|&u| (mesh.positions()[u] - mesh.positions()[v]).norm())
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

#[test]
fn jitter_moves_only_interior_vertices_within_the_amplitude() {
    for pattern in PATTERNS {
        let mesh = grid(1.0, 1.0, 8, 8, pattern).unwrap();
        let amplitude = 0.3;
        let jittered = jitter_interior(&mesh, amplitude, 7).unwrap();
        let boundary = boundary_vertices(&mesh);
        let bounds = shortest_edges(&mesh);
        for (v, bound) in bounds.iter().enumerate() {
            let (p, q) = (mesh.positions()[v], jittered.positions()[v]);
            if boundary.contains(&v) {
                assert_eq!(p, q, "boundary vertex {v} moved");
            } else {
                assert_ne!(p, q, "interior vertex {v} did not move");
                assert!((q - p).norm() <= amplitude * bound * (1.0 + GEOMETRY_TOL));
            }
            // Exactly flat: the tangent basis of a +z normal is {y, −x}.
            assert_eq!(q.z, 0.0);
        }
        assert_eq!(jittered.faces(), mesh.faces());
        assert!(TriMesh::validate(jittered.positions(), jittered.faces()).is_valid());
        assert_flat_ccw(&jittered);
        // Only interior vertices move and the boundary is fixed: area is kept.
        assert!((jittered.area() - 1.0).abs() < GEOMETRY_TOL);
    }
}

#[test]
fn large_jitter_never_inverts_faces() {
    // Near the upper limit a third of the offsets would invert a face; the
    // halving safeguard must catch every one.
    for seed in 0..20 {
        let mesh = grid(1.0, 1.0, 10, 10, DiagonalPattern::Alternating).unwrap();
        let jittered = jitter_interior(&mesh, 0.99, seed).unwrap();
        for f in 0..mesh.num_faces() {
            let (n0, n) = (mesh.face_area_normal(f), jittered.face_area_normal(f));
            // At least 10 % of the area is kept (MIN_AREA_FRACTION); the tiny
            // margin absorbs the round-off of recomputing the normal.
            assert!(
                n.z >= 0.1 * n0.z * (1.0 - 1e-9),
                "seed {seed}: face {f} {n:?} vs {n0:?}"
            );
        }
        assert!(TriMesh::validate(jittered.positions(), jittered.faces()).is_valid());
    }
}

#[test]
fn jitter_on_a_closed_mesh_moves_every_vertex_tangentially() {
    let mesh = icosphere(1.0, 2).unwrap();
    let jittered = jitter_interior(&mesh, 0.2, 3).unwrap();
    for v in 0..mesh.num_vertices() {
        let (p, q) = (mesh.positions()[v], jittered.positions()[v]);
        assert_ne!(p, q);
        // In the tangent plane of the vertex normal, which for the icosphere
        // is radial up to O(h²) asymmetry of the fan: ≤ 5 % of the offset.
        assert!((q - p).dot(&p.normalize()).abs() <= 0.05 * (q - p).norm());
    }
    for f in 0..mesh.num_faces() {
        assert!(jittered.face_area_normal(f).dot(&mesh.face_area_normal(f)) > 0.0);
    }
    assert!(jittered.signed_volume() > 0.0);
}

#[test]
fn jitter_is_deterministic_and_seeded() {
    let mesh = disk(1.0, 6).unwrap();
    let a = jitter_interior(&mesh, 0.4, 11).unwrap();
    let b = jitter_interior(&mesh, 0.4, 11).unwrap();
    let c = jitter_interior(&mesh, 0.4, 12).unwrap();
    assert_eq!(a, b);
    assert_ne!(a.positions(), c.positions());
    assert_eq!(jitter_interior(&mesh, 0.0, 11).unwrap(), mesh);
}

#[test]
fn jitter_rejects_bad_amplitudes() {
    let mesh = grid(1.0, 1.0, 3, 3, DiagonalPattern::Fixed).unwrap();
    for amplitude in [-0.1, 1.0, 2.0, f64::NAN, f64::INFINITY] {
        assert_invalid_parameter(jitter_interior(&mesh, amplitude, 0), "amplitude");
    }
}

#[test]
fn normal_perturbation_of_a_flat_disk_moves_vertices_only_out_of_its_plane() {
    let mesh = disk(1.0, 6).unwrap();
    let p = mesh.positions();
    let mean_edge = mesh.mean_edge_length();
    let x = perturb_along_normals(&mesh, 1e-2, 5);
    let mut moved = 0;
    for (v, q) in x.chunks_exact(3).enumerate() {
        assert_eq!((q[0], q[1]), (p[v].x, p[v].y));
        assert!(q[2].abs() < 1e-2 * mean_edge);
        moved += usize::from(q[2] != 0.0);
    }
    assert!(moved > mesh.num_vertices() / 2, "{moved}");
    assert_eq!(x, perturb_along_normals(&mesh, 1e-2, 5));
    assert_ne!(x, perturb_along_normals(&mesh, 1e-2, 6));
    assert_eq!(perturb_along_normals(&mesh, 0.0, 5), mesh.flat_positions());
}
