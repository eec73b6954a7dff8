//! Tests of `TriMesh` validation and `MeshTopology`.

use geom_common::generators::annulus;
use geom_common::{Error, MeshProblem, TriMesh};
use nalgebra::Vector3;

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

/// The unit square split along its diagonal (0, 2).
fn square_positions() -> Vec<Vector3<f64>> {
    vec![
        v(0.0, 0.0, 0.0),
        v(1.0, 0.0, 0.0),
        v(1.0, 1.0, 0.0),
        v(0.0, 1.0, 0.0),
    ]
}

fn problems(positions: &[Vector3<f64>], faces: &[[usize; 3]]) -> Vec<MeshProblem> {
    TriMesh::validate(positions, faces).problems
}

/// `try_new` must fail with `expected` as the first problem.
#[track_caller]
fn assert_rejected(positions: Vec<Vector3<f64>>, faces: Vec<[usize; 3]>, expected: &MeshProblem) {
    match TriMesh::try_new(positions, faces) {
        Err(Error::InvalidMesh { problem, .. }) => assert_eq!(&problem, expected),
        other => panic!("expected InvalidMesh({expected:?}), got {other:?}"),
    }
}

#[test]
fn mean_edge_length_counts_each_edge_once() {
    // Four unit sides and the diagonal (0, 2), which both faces share.
    let mesh = TriMesh::try_new(square_positions(), vec![[0, 1, 2], [0, 2, 3]]).unwrap();
    let expected = (4.0 + 2.0_f64.sqrt()) / 5.0;
    assert!((mesh.mean_edge_length() - expected).abs() < 1e-15);
}

#[test]
fn index_out_of_range() {
    let expected = MeshProblem::IndexOutOfRange {
        face: 1,
        index: 4,
        num_vertices: 4,
    };
    let faces = vec![[0, 1, 2], [0, 2, 4]];
    assert_eq!(
        problems(&square_positions(), &faces),
        std::slice::from_ref(&expected)
    );
    assert_rejected(square_positions(), faces, &expected);
}

#[test]
fn repeated_vertex() {
    for (tri, vertex) in [([0, 0, 1], 0), ([0, 1, 0], 0), ([2, 1, 1], 1)] {
        let expected = MeshProblem::RepeatedVertex { face: 0, vertex };
        assert_eq!(
            problems(&square_positions(), &[tri]),
            std::slice::from_ref(&expected)
        );
        assert_rejected(square_positions(), vec![tri], &expected);
    }
}

#[test]
fn degenerate_collinear_face() {
    let positions = vec![v(0.0, 0.0, 0.0), v(1.0, 1.0, 1.0), v(3.0, 3.0, 3.0)];
    let found = problems(&positions, &[[0, 1, 2]]);
    assert_eq!(found.len(), 1);
    match found[0] {
        // Collinear integer coordinates give an exactly zero cross product.
        MeshProblem::DegenerateFace { face: 0, area } => assert_eq!(area, 0.0),
        ref other => panic!("expected a degenerate face, got {other:?}"),
    }
    // A thin but honest sliver (sine of its largest angle ~1e-6) is accepted.
    let sliver = vec![v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.5, 1e-6, 0.0)];
    assert!(TriMesh::try_new(sliver, vec![[0, 1, 2]]).is_ok());
}

#[test]
fn non_finite_coordinate() {
    let mut positions = square_positions();
    positions[3].y = f64::NAN;
    let found = problems(&positions, &[[0, 1, 2], [0, 2, 3]]);
    assert!(matches!(
        found[0],
        MeshProblem::NonFiniteCoordinate { vertex: 3, .. }
    ));
    // The message names the vertex and the property.
    let text = found[0].to_string();
    assert!(
        text.contains("vertex 3") && text.contains("y = NaN"),
        "{text}"
    );
    positions[3].y = f64::INFINITY;
    assert!(matches!(
        TriMesh::try_new(positions, vec![[0, 1, 2], [0, 2, 3]]),
        Err(Error::InvalidMesh {
            problem: MeshProblem::NonFiniteCoordinate { vertex: 3, .. },
            ..
        })
    ));
}

#[test]
fn non_manifold_edge() {
    // Three fins on the edge (0, 1).
    let positions = vec![
        v(0.0, 0.0, 0.0),
        v(1.0, 0.0, 0.0),
        v(0.5, 1.0, 0.0),
        v(0.5, -1.0, 0.0),
        v(0.5, 0.0, 1.0),
    ];
    let faces = vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]];
    let found = problems(&positions, &faces);
    assert!(
        found.contains(&MeshProblem::NonManifoldEdge {
            edge: [0, 1],
            faces: vec![0, 1, 2],
        }),
        "{found:?}"
    );
    assert!(TriMesh::try_new(positions, faces).is_err());
}

#[test]
fn non_manifold_vertex_bow_tie() {
    let positions = vec![
        v(0.0, 0.0, 0.0),
        v(1.0, 0.0, 0.0),
        v(1.0, 1.0, 0.0),
        v(-1.0, 0.0, 0.0),
        v(-1.0, -1.0, 0.0),
    ];
    let faces = vec![[0, 1, 2], [0, 3, 4]];
    let expected = MeshProblem::NonManifoldVertex { vertex: 0, fans: 2 };
    assert_eq!(
        problems(&positions, &faces),
        std::slice::from_ref(&expected)
    );
    assert_rejected(positions, faces, &expected);
}

#[test]
fn inconsistent_orientation() {
    let faces = vec![[0, 1, 2], [0, 3, 2]];
    let expected = MeshProblem::InconsistentOrientation {
        edge: [0, 2],
        faces: [0, 1],
    };
    assert_eq!(
        problems(&square_positions(), &faces),
        std::slice::from_ref(&expected)
    );
    assert_rejected(square_positions(), faces, &expected);
}

#[test]
fn empty_mesh() {
    assert!(matches!(
        TriMesh::try_new(square_positions(), vec![]),
        Err(Error::EmptyMesh)
    ));
}

#[test]
fn several_problems_are_counted() {
    let mut positions = square_positions();
    positions[1].x = f64::NAN;
    let faces = vec![[0, 1, 2], [0, 2, 7]];
    let found = problems(&positions, &faces);
    // The NaN vertex, the face through it (NaN area) and the bad index.
    assert_eq!(found.len(), 3, "{found:?}");
    match TriMesh::try_new(positions, faces) {
        Err(Error::InvalidMesh { num_problems, .. }) => assert_eq!(num_problems, 3),
        other => panic!("expected InvalidMesh, got {other:?}"),
    }
}

#[test]
fn unreferenced_vertices_are_reported_and_dropped() {
    let mut positions = square_positions();
    positions.insert(2, v(5.0, 5.0, 5.0));
    positions.push(v(-5.0, 0.0, 0.0));
    // Square corners are now 0, 1, 3, 4; vertices 2 and 5 are unused.
    let faces = vec![[0, 1, 3], [0, 3, 4]];
    let validation = TriMesh::validate(&positions, &faces);
    assert!(validation.is_valid());
    assert_eq!(validation.unreferenced_vertices, [2, 5]);

    let mesh = TriMesh::try_new(positions, faces).unwrap();
    assert_eq!(mesh.num_vertices(), 6);
    assert_eq!(mesh.topology().num_referenced_vertices(), 4);
    // χ counts referenced vertices only: 4 − 5 + 2.
    assert_eq!(mesh.topology().euler_characteristic(), 1);
    let (compact, map) = mesh.without_unreferenced_vertices();
    assert_eq!(map, [Some(0), Some(1), None, Some(2), Some(3), None]);
    assert_eq!(compact.positions(), square_positions().as_slice());
    assert_eq!(compact.faces(), &[[0, 1, 2], [0, 2, 3]]);
    assert!(
        TriMesh::validate(compact.positions(), compact.faces())
            .unreferenced_vertices
            .is_empty()
    );
}

#[test]
fn two_triangle_square_topology() {
    let mesh = TriMesh::try_new(square_positions(), vec![[0, 1, 2], [0, 2, 3]]).unwrap();
    let topology = mesh.topology();
    assert_eq!(topology.edges(), &[[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]);
    // Local edge i is opposite local vertex i.
    assert_eq!(topology.face_edges(), &[[3, 1, 0], [4, 2, 1]]);
    assert_eq!(
        topology.edge_faces(),
        &[
            [Some(0), None],
            [Some(0), Some(1)],
            [Some(1), None],
            [Some(0), None],
            [Some(1), None],
        ]
    );
    assert!(!topology.is_boundary_edge(1));
    assert!(topology.is_boundary_edge(0));
    assert_eq!(
        topology.face_neighbours(),
        &[[None, Some(1), None], [None, None, Some(0)]]
    );
    // The bending stencil: across the diagonal, face 0 sees vertex 3 and
    // face 1 sees vertex 1.
    assert_eq!(
        topology.opposite_vertices(),
        &[[None, Some(3), None], [None, None, Some(1)]]
    );
    assert_eq!(topology.boundary_loops(), &[vec![0, 1, 2, 3]]);
    assert_eq!(topology.vertex_faces(0), &[0, 1]);
    assert_eq!(topology.vertex_faces(1), &[0]);
    assert_eq!(topology.vertex_faces(3), &[1]);
    assert_eq!(topology.vertex_neighbours(0), &[1, 2, 3]);
    assert_eq!(topology.vertex_neighbours(1), &[0, 2]);
    assert_eq!(topology.vertex_neighbours(2), &[0, 1, 3]);
    assert_eq!(topology.num_components(), 1);
    assert_eq!(topology.euler_characteristic(), 1);
    assert_eq!(topology.genus(), 0);
    assert_eq!(mesh.area(), 1.0);
}

/// Signed area of a closed polygon in the xy plane (shoelace formula).
fn loop_signed_area(mesh: &TriMesh, cycle: &[usize]) -> f64 {
    let p = mesh.positions();
    (0..cycle.len())
        .map(|i| {
            let (a, b) = (p[cycle[i]], p[cycle[(i + 1) % cycle.len()]]);
            0.5 * (a.x * b.y - b.x * a.y)
        })
        .sum()
}

#[test]
fn square_frame_boundary_loops() {
    // A 3 × 3 square with a 1 × 1 hole: outer corners 0..4, inner 4..8.
    let positions = vec![
        v(0.0, 0.0, 0.0),
        v(3.0, 0.0, 0.0),
        v(3.0, 3.0, 0.0),
        v(0.0, 3.0, 0.0),
        v(1.0, 1.0, 0.0),
        v(2.0, 1.0, 0.0),
        v(2.0, 2.0, 0.0),
        v(1.0, 2.0, 0.0),
    ];
    let faces = vec![
        [0, 1, 5],
        [0, 5, 4],
        [1, 2, 6],
        [1, 6, 5],
        [2, 3, 7],
        [2, 7, 6],
        [3, 0, 4],
        [3, 4, 7],
    ];
    let mesh = TriMesh::try_new(positions, faces).unwrap();
    let topology = mesh.topology();
    // Outer loop counter-clockwise, hole clockwise, each from its smallest
    // vertex.
    assert_eq!(
        topology.boundary_loops(),
        &[vec![0, 1, 2, 3], vec![4, 7, 6, 5]]
    );
    assert_eq!(topology.euler_characteristic(), 0);
    assert_eq!(topology.genus(), 0);
    assert_eq!(mesh.area(), 8.0);
}

#[test]
fn generated_annulus_boundary_loops() {
    let mesh = annulus(0.5, 1.0, 3).unwrap();
    let loops = mesh.topology().boundary_loops();
    assert_eq!(loops.len(), 2);
    // Inner ring vertices come first, so the hole's loop is listed first.
    let (inner, outer) = (&loops[0], &loops[1]);
    let radius = |v: usize| mesh.positions()[v].norm();
    // Radii are computed from cos/sin of exact radii: 1e-15 relative.
    assert!(inner.iter().all(|&v| (radius(v) - 0.5).abs() < 1e-14));
    assert!(outer.iter().all(|&v| (radius(v) - 1.0).abs() < 1e-14));
    assert!(loop_signed_area(&mesh, inner) < 0.0);
    assert!(loop_signed_area(&mesh, outer) > 0.0);
    // Exactly the vertices of the two rims are boundary vertices.
    let on_boundary = mesh.topology().boundary_vertices();
    for (v, &b) in on_boundary.iter().enumerate() {
        let rim = (radius(v) - 0.5).abs() < 1e-14 || (radius(v) - 1.0).abs() < 1e-14;
        assert_eq!(b, rim, "vertex {v} at radius {}", radius(v));
    }
}

#[test]
fn set_positions_checks_length_and_finiteness() {
    let mut mesh = TriMesh::try_new(square_positions(), vec![[0, 1, 2], [0, 2, 3]]).unwrap();
    assert!(matches!(
        mesh.set_positions(vec![Vector3::zeros(); 3]),
        Err(Error::AttributeLength {
            len: 3,
            expected: 4,
            ..
        })
    ));
    let mut moved = square_positions();
    moved[0].z = f64::NAN;
    assert!(mesh.set_positions(moved).is_err());
    let scaled: Vec<_> = square_positions().iter().map(|p| 2.0 * p).collect();
    mesh.set_positions(scaled).unwrap();
    assert_eq!(mesh.area(), 4.0);
    assert_eq!(
        mesh.flat_positions(),
        [0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 2.0, 2.0, 0.0, 0.0, 2.0, 0.0]
    );
}
