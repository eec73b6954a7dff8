//! Tests of the `neighborhood` module.

use geom_common::neighborhood::Neighborhoods;
use geom_common::testing::with_threads;
use geom_common::{Error, MeshTopology};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn random_points(n: usize, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| Vector3::new(rng.random(), rng.random(), rng.random()))
        .collect()
}

/// Integer lattice: every distance is exact and ties are everywhere.
fn lattice(m: usize) -> Vec<Vector3<f64>> {
    let mut points = Vec::new();
    for z in 0..m {
        for y in 0..m {
            for x in 0..m {
                points.push(Vector3::new(x as f64, y as f64, z as f64));
            }
        }
    }
    points
}

/// All other points of `i` sorted by (squared distance, index), with the
/// same distance expression as the implementation.
fn brute_sorted(points: &[Vector3<f64>], i: usize) -> Vec<(f64, usize)> {
    let mut all: Vec<(f64, usize)> = (0..points.len())
        .filter(|&j| j != i)
        .map(|j| ((points[j] - points[i]).norm_squared(), j))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    all
}

fn brute_knn(points: &[Vector3<f64>], k: usize) -> Vec<Vec<usize>> {
    (0..points.len())
        .map(|i| {
            brute_sorted(points, i)
                .into_iter()
                .take(k)
                .map(|(_, j)| j)
                .collect()
        })
        .collect()
}

fn brute_radius(points: &[Vector3<f64>], r: f64) -> Vec<Vec<usize>> {
    (0..points.len())
        .map(|i| {
            brute_sorted(points, i)
                .into_iter()
                .filter(|&(d2, _)| d2 <= r * r)
                .map(|(_, j)| j)
                .collect()
        })
        .collect()
}

fn as_lists(nb: &Neighborhoods) -> Vec<Vec<usize>> {
    nb.iter().map(|(_, list)| list.to_vec()).collect()
}

#[test]
fn k_nearest_matches_brute_force_on_random_points() {
    let points = random_points(400, 1);
    for k in [1, 6, 13] {
        let nb = Neighborhoods::k_nearest(&points, k).unwrap();
        assert_eq!(nb.len(), points.len());
        assert_eq!(nb.num_pairs(), k * points.len());
        assert_eq!(as_lists(&nb), brute_knn(&points, k), "k = {k}");
    }
}

#[test]
fn k_nearest_breaks_lattice_ties_by_index() {
    // On a 6³ lattice an interior point has 6 neighbours at distance 1 and 12
    // at √2; k = 10 cuts through the √2 shell, so which 4 of the 12 are kept
    // is decided by the index tie-break alone.
    let points = lattice(6);
    let nb = Neighborhoods::k_nearest(&points, 10).unwrap();
    assert_eq!(as_lists(&nb), brute_knn(&points, 10));
    // Point (1,1,1) = index 43: the six axis neighbours in index order,
    // then the four lowest-index diagonal neighbours.
    let i = 1 + 6 + 36;
    assert_eq!(
        nb.neighbours(i),
        &[
            i - 36,
            i - 6,
            i - 1,
            i + 1,
            i + 6,
            i + 36,
            i - 36 - 6,
            i - 36 - 1,
            i - 36 + 1,
            i - 36 + 6
        ]
    );
}

#[test]
fn neighbourhoods_do_not_depend_on_thread_count() {
    let points = random_points(500, 2);
    let grid = lattice(5);
    let run = || {
        (
            Neighborhoods::k_nearest(&points, 8).unwrap(),
            Neighborhoods::k_nearest(&grid, 9).unwrap(),
            Neighborhoods::within_radius(&points, 0.15).unwrap(),
            Neighborhoods::within_radius(&grid, 1.5).unwrap(),
        )
    };
    let one = with_threads(1, run);
    let two = with_threads(2, run);
    assert_eq!(one, two);
}

#[test]
fn within_radius_matches_brute_force() {
    let points = random_points(300, 3);
    for r in [0.0, 0.1, 0.25] {
        let nb = Neighborhoods::within_radius(&points, r).unwrap();
        assert_eq!(as_lists(&nb), brute_radius(&points, r), "r = {r}");
    }
    // Inclusive boundary: lattice neighbours at exactly distance 1 are kept.
    let grid = lattice(4);
    let nb = Neighborhoods::within_radius(&grid, 1.0).unwrap();
    assert_eq!(as_lists(&nb), brute_radius(&grid, 1.0));
    assert_eq!(nb.neighbours(0), &[1, 4, 16]);
    let nb = Neighborhoods::within_radius(&grid, 1.5).unwrap();
    assert_eq!(as_lists(&nb), brute_radius(&grid, 1.5));
    assert_eq!(nb.neighbours(0), &[1, 4, 16, 5, 17, 20]);
}

/// 3×3 vertices `v = 3 row + col` at `(col, row)`, two triangles per square
/// split along the diagonal `(row, col) – (row + 1, col + 1)`.
fn grid_topology() -> MeshTopology {
    let mut faces = Vec::new();
    for r in 0..2 {
        for c in 0..2 {
            let a = 3 * r + c;
            faces.push([a, a + 1, a + 4]);
            faces.push([a, a + 4, a + 3]);
        }
    }
    MeshTopology::try_new(&faces, 9).unwrap()
}

#[test]
fn mesh_k_ring_on_grid_is_exact() {
    let topology = grid_topology();
    let one = Neighborhoods::mesh_k_ring(&topology, 1);
    assert_eq!(one.neighbours(4), &[0, 1, 3, 5, 7, 8]);
    assert_eq!(one.neighbours(0), &[1, 3, 4]);
    assert_eq!(one.neighbours(2), &[1, 5]);
    for v in 0..9 {
        assert_eq!(one.neighbours(v), topology.vertex_neighbours(v));
    }
    // Two hops: the one-ring first, then the second ring, each by index.
    let two = Neighborhoods::mesh_k_ring(&topology, 2);
    assert_eq!(two.neighbours(0), &[1, 3, 4, 2, 5, 6, 7, 8]);
    assert_eq!(two.neighbours(4), &[0, 1, 3, 5, 7, 8, 2, 6]);
    assert_eq!(two.neighbours(2), &[1, 5, 0, 4, 8]);
    // The corner 2 lies on no diagonal, so the opposite corner 6 is 4 hops
    // away; beyond the mesh's diameter nothing is added. No hops, nothing.
    let three = Neighborhoods::mesh_k_ring(&topology, 3);
    assert_eq!(three.neighbours(2), &[1, 5, 0, 4, 8, 3, 7]);
    let four = Neighborhoods::mesh_k_ring(&topology, 4);
    assert_eq!(four.neighbours(2), &[1, 5, 0, 4, 8, 3, 7, 6]);
    assert_eq!(Neighborhoods::mesh_k_ring(&topology, 9), four);
    let zero = Neighborhoods::mesh_k_ring(&topology, 0);
    assert_eq!(zero.num_pairs(), 0);
    assert_eq!(zero.len(), 9);
}

#[test]
fn mesh_rings_take_each_vertex_its_own_hop_count() {
    let topology = grid_topology();
    let hops = |v: usize| v % 3;
    let mixed = Neighborhoods::mesh_rings(&topology, hops);
    for v in 0..9 {
        let own = Neighborhoods::mesh_k_ring(&topology, hops(v));
        assert_eq!(mixed.neighbours(v), own.neighbours(v), "vertex {v}");
    }
    assert!(mixed.neighbours(0).is_empty() && mixed.neighbours(4).len() == 6);
}

#[test]
fn mesh_k_ring_leaves_unreferenced_vertices_empty() {
    let topology = MeshTopology::try_new(&[[0, 1, 2]], 4).unwrap();
    let nb = Neighborhoods::mesh_k_ring(&topology, 2);
    assert_eq!(nb.neighbours(0), &[1, 2]);
    assert!(nb.neighbours(3).is_empty());
}

#[test]
fn coincident_points_are_rejected() {
    let mut points = random_points(50, 4);
    points[31] = points[7];
    let err = Neighborhoods::k_nearest(&points, 4).unwrap_err();
    assert!(
        matches!(
            err,
            Error::DuplicatePoints {
                first: 7,
                second: 31
            }
        ),
        "{err:?}"
    );
    let err = Neighborhoods::within_radius(&points, 0.2).unwrap_err();
    assert!(
        matches!(
            err,
            Error::DuplicatePoints {
                first: 7,
                second: 31
            }
        ),
        "{err:?}"
    );
    // More coincident copies than k + 1: still detected.
    let same = vec![Vector3::new(1.0, 2.0, 3.0); 6];
    assert!(matches!(
        Neighborhoods::k_nearest(&same, 2),
        Err(Error::DuplicatePoints {
            first: 0,
            second: 1
        })
    ));
}

#[test]
fn k_nearest_needs_more_than_k_points() {
    let points = random_points(5, 5);
    assert!(matches!(
        Neighborhoods::k_nearest(&points, 5),
        Err(Error::TooFewNeighbours {
            point: 0,
            found: 4,
            required: 5
        })
    ));
    let nb = Neighborhoods::k_nearest(&points, 4).unwrap();
    assert_eq!(nb.max_len(), 4);
    assert!(Neighborhoods::k_nearest(&[], 3).unwrap().is_empty());
}

#[test]
fn iteration_and_csr_agree() {
    let nb = Neighborhoods::from_lists(vec![vec![2, 1], vec![], vec![0]]);
    assert_eq!(nb.offsets(), &[0, 2, 2, 3]);
    assert_eq!(nb.indices(), &[2, 1, 0]);
    let collected: Vec<(usize, Vec<usize>)> =
        (&nb).into_iter().map(|(i, l)| (i, l.to_vec())).collect();
    assert_eq!(collected, vec![(0, vec![2, 1]), (1, vec![]), (2, vec![0])]);
    assert_eq!(nb.iter().len(), 3);
}

#[test]
#[should_panic(expected = "contains itself")]
fn from_lists_rejects_self_neighbour() {
    Neighborhoods::from_lists(vec![vec![0]]);
}
