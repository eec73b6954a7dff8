//! Self-contact primitives: distances against brute force, derivatives
//! against finite differences, the barrier, CCD, the broad phase and the
//! crossing count.

use geom_common::assembly::ElementEnergy;
use geom_common::contact::distance::{squared_distance, squared_distance_derivatives};
use geom_common::contact::{
    Barrier, ContactPair, PairKind, SelfContact, additive_ccd, candidate_pairs, edge_face_crossings,
};
use geom_common::generators::{self, DiagonalPattern};
use geom_common::testing::{check_element_gradient, check_element_hessian, check_gradient};
use nalgebra::{Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn random_pair(rng: &mut Pcg64) -> [f64; 12] {
    std::array::from_fn(|_| rng.random_range(-1.0..1.0))
}

fn point(x: &[f64; 12], k: usize) -> Vector3<f64> {
    Vector3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2])
}

/// The smallest squared distance between points sampled on a 300 × 300
/// parameter grid of the two primitives.
fn sampled_squared_distance(kind: PairKind, x: &[f64; 12]) -> f64 {
    let n = 300;
    let mut best = f64::INFINITY;
    for i in 0..=n {
        for j in 0..=n {
            let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
            let (p, q) = match kind {
                PairKind::PointTriangle => {
                    if u + v > 1.0 {
                        continue;
                    }
                    let q = point(x, 1) * (1.0 - u - v) + point(x, 2) * u + point(x, 3) * v;
                    (point(x, 0), q)
                }
                PairKind::EdgeEdge => (
                    point(x, 0) * (1.0 - u) + point(x, 1) * u,
                    point(x, 2) * (1.0 - v) + point(x, 3) * v,
                ),
            };
            best = best.min((p - q).norm_squared());
        }
    }
    best
}

#[test]
fn squared_distances_are_the_closest_points_of_the_primitives() {
    let mut rng = Pcg64::seed_from_u64(3);
    for kind in [PairKind::PointTriangle, PairKind::EdgeEdge] {
        let mut kinds = std::collections::HashSet::new();
        for _ in 0..60 {
            let x = random_pair(&mut rng);
            let formula = kind.classify(&x);
            kinds.insert(std::mem::discriminant(&formula));
            let exact = squared_distance(formula, &x);
            let sampled = sampled_squared_distance(kind, &x);
            // The samples are never closer than the exact distance, and a
            // 1/300 grid on primitives of size ≤ 3.5 is within 0.012 of it.
            assert!(
                exact <= sampled + 1e-12,
                "{kind:?} {formula:?}: {exact} > {sampled}"
            );
            assert!(
                sampled.sqrt() - exact.sqrt() < 0.012,
                "{kind:?} {formula:?}: {} vs {}",
                exact.sqrt(),
                sampled.sqrt()
            );
        }
        // Random pairs reach every formula of their kind but the rarest.
        assert!(
            kinds.len() >= 3,
            "{kind:?}: only {} formulas met",
            kinds.len()
        );
    }
}

#[test]
fn distance_derivatives_match_finite_differences() {
    let mut rng = Pcg64::seed_from_u64(11);
    for (seed, kind) in (0..40).zip([PairKind::PointTriangle, PairKind::EdgeEdge].iter().cycle()) {
        let x = random_pair(&mut rng);
        let formula = kind.classify(&x);
        let d = squared_distance_derivatives(formula, &x);
        assert!((d.value - squared_distance(formula, &x)).abs() < 1e-14);
        let value = |y: &[f64]| squared_distance(formula, &std::array::from_fn(|i| y[i]));
        let gradient = |y: &[f64]| {
            squared_distance_derivatives(formula, &std::array::from_fn(|i| y[i]))
                .gradient
                .as_slice()
                .to_vec()
        };
        check_gradient(value, gradient, &x, seed).assert_ok(1e-6);
        let hessian_times = |y: &[f64], dir: &[f64]| {
            let h = squared_distance_derivatives(formula, &std::array::from_fn(|i| y[i])).hessian;
            (h * nalgebra::SVector::<f64, 12>::from_column_slice(dir))
                .as_slice()
                .to_vec()
        };
        geom_common::testing::check_hessian(gradient, hessian_times, &x, None, seed)
            .assert_ok(1e-6);
    }
}

#[test]
fn the_barrier_is_smooth_at_activation_and_infinite_at_contact() {
    let barrier = Barrier::new(0.1);
    assert_eq!(barrier.value(0.0), f64::INFINITY);
    assert_eq!(barrier.value(0.0101), 0.0);
    assert_eq!(barrier.derivatives(0.02), (0.0, 0.0, 0.0));
    // Just inside d̂ (r = 1 − 10⁻⁶) all three nearly vanish: b ~ 10⁻¹⁸,
    // db/ds ~ 10⁻¹²/ŝ and d²b/ds² ~ 6·10⁻⁶/ŝ² = 0.06 for ŝ = 10⁻²; the
    // bounds leave room above those.
    let (b, db, ddb) = barrier.derivatives(0.01 * (1.0 - 1e-6));
    assert!(b.abs() < 1e-15 && db.abs() < 1e-9 && ddb.abs() < 1e-3 * 1e4);
    for s in [1e-5, 1e-3, 4e-3, 9e-3] {
        let (b, db, ddb) = barrier.derivatives(s);
        let h = 1e-6 * s;
        let fd = (barrier.value(s + h) - barrier.value(s - h)) / (2.0 * h);
        let fd2 = (barrier.derivatives(s + h).1 - barrier.derivatives(s - h).1) / (2.0 * h);
        assert!(b > 0.0 && db < 0.0 && ddb > 0.0);
        assert!((fd - db).abs() < 1e-6 * db.abs(), "s = {s}: {fd} vs {db}");
        assert!(
            (fd2 - ddb).abs() < 1e-5 * ddb.abs(),
            "s = {s}: {fd2} vs {ddb}"
        );
    }
}

/// One pair of each kind within the activation distance 0.2: a point 0.1
/// above a tilted triangle, and two skew edges 0.15 apart.
fn close_pairs() -> (SelfContact, Vec<[f64; 12]>) {
    let mut contact = SelfContact::new(0.2, 3.0);
    contact.set_pairs(vec![
        ContactPair {
            kind: PairKind::PointTriangle,
            vertices: [0, 1, 2, 3],
        },
        ContactPair {
            kind: PairKind::EdgeEdge,
            vertices: [4, 5, 6, 7],
        },
    ]);
    let pt = [
        0.2, 0.25, 0.1, 0.0, 0.0, 0.0, 1.0, 0.1, 0.0, 0.0, 1.0, -0.05,
    ];
    let ee = [
        -0.5, 0.0, 0.0, 0.5, 0.1, 0.0, 0.05, -0.5, 0.15, -0.1, 0.5, 0.17,
    ];
    (contact, vec![pt, ee])
}

#[test]
fn contact_energy_derivatives_match_finite_differences() {
    let (contact, xs) = close_pairs();
    for (e, x) in xs.iter().enumerate() {
        assert!(contact.element_value(e, x) > 0.0, "pair {e} is inside d̂");
        check_element_gradient(&contact, e, x, 5 + e as u64).assert_ok(1e-6);
        check_element_hessian(&contact, e, x, 9 + e as u64).assert_ok(1e-6);
    }
}

#[test]
fn contact_energy_is_invariant_under_rigid_motions_and_relabelling() {
    let (contact, xs) = close_pairs();
    let rotation = Rotation3::from_euler_angles(0.3, -1.1, 2.0);
    let shift = Vector3::new(1.0, -2.0, 0.5);
    for (e, x) in xs.iter().enumerate() {
        let moved: [f64; 12] = std::array::from_fn(|i| {
            let p = rotation * point(x, i / 3) + shift;
            p[i % 3]
        });
        let reference = contact.element_value(e, x);
        assert!((contact.element_value(e, &moved) - reference).abs() < 1e-12 * reference);
        // The triangle's vertices cycled, or the edges swapped and reversed.
        let order = if e == 0 { [0, 2, 3, 1] } else { [3, 2, 1, 0] };
        let relabelled: [f64; 12] = std::array::from_fn(|i| x[3 * order[i / 3] + i % 3]);
        assert!((contact.element_value(e, &relabelled) - reference).abs() < 1e-12 * reference);
    }
}

#[test]
fn ccd_stops_before_contact_and_passes_free_motions() {
    let mut rng = Pcg64::seed_from_u64(21);
    for _ in 0..200 {
        // A point above the unit triangle moving straight through it at
        // time t_hit, with some lateral drift and triangle motion.
        let start = Vector3::new(rng.random_range(0.1..0.4), rng.random_range(0.1..0.4), 0.5);
        let t_hit = rng.random_range(0.1..0.9);
        let drift = Vector3::new(
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.05..0.05),
            0.0,
        );
        let x = [
            start.x, start.y, start.z, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0,
        ];
        let mut dx = [0.0; 12];
        dx[..3].copy_from_slice((drift - Vector3::z() * (0.5 / t_hit)).as_slice());
        let t = additive_ccd(PairKind::PointTriangle, &x, &dx, 0.0, 1.0);
        assert!(t > 0.0 && t < t_hit, "t = {t}, contact at {t_hit}");
        let moved: [f64; 12] = std::array::from_fn(|i| x[i] + t * dx[i]);
        let s = squared_distance(PairKind::PointTriangle.classify(&moved), &moved);
        // Stopped with at least a tenth of the start gap (0.5) left.
        assert!(s.sqrt() >= 0.05 - 1e-12, "gap {} left", s.sqrt());
    }
    // Two edges sliding past each other in parallel planes never meet.
    let x = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.5, -0.5, 0.1, 0.5, 0.5, 0.1];
    let mut dx = [0.0; 12];
    dx[6] = 2.0;
    dx[9] = 2.0;
    assert_eq!(additive_ccd(PairKind::EdgeEdge, &x, &dx, 0.0, 1.0), 1.0);
    // A pair already within the thickness may not move at all.
    assert_eq!(additive_ccd(PairKind::EdgeEdge, &x, &dx, 0.2, 1.0), 0.0);
}

/// A 6 × 6 grid crumpled by random offsets, flat positions.
fn crumpled_grid(seed: u64) -> (geom_common::TriMesh, Vec<f64>) {
    let mesh = generators::grid(1.0, 1.0, 6, 6, DiagonalPattern::Alternating).unwrap();
    let mut rng = Pcg64::seed_from_u64(seed);
    let x = mesh
        .positions()
        .iter()
        .flat_map(|p| {
            [
                p.x + rng.random_range(-0.1..0.1),
                p.y + rng.random_range(-0.1..0.1),
                rng.random_range(-0.3..0.3),
            ]
        })
        .collect();
    (mesh, x)
}

#[test]
fn the_broad_phase_finds_every_pair_closer_than_the_distance() {
    for seed in 0..4 {
        let (mesh, x) = crumpled_grid(seed);
        let (faces, edges) = (mesh.faces(), mesh.topology().edges());
        let distance = 0.08;
        let found = candidate_pairs(faces, edges, &x, &x, distance);
        let mut close = Vec::new();
        let local =
            |v: [usize; 4]| -> [f64; 12] { std::array::from_fn(|i| x[3 * v[i / 3] + i % 3]) };
        for v in 0..mesh.num_vertices() {
            for f in faces.iter().filter(|f| !f.contains(&v)) {
                let vertices = [v, f[0], f[1], f[2]];
                let a = local(vertices);
                if squared_distance(PairKind::PointTriangle.classify(&a), &a) < distance * distance
                {
                    close.push(ContactPair {
                        kind: PairKind::PointTriangle,
                        vertices,
                    });
                }
            }
        }
        for (i, e) in edges.iter().enumerate() {
            for g in edges[i + 1..]
                .iter()
                .filter(|g| !g.iter().any(|v| e.contains(v)))
            {
                let vertices = [e[0], e[1], g[0], g[1]];
                let a = local(vertices);
                if squared_distance(PairKind::EdgeEdge.classify(&a), &a) < distance * distance {
                    close.push(ContactPair::edge_edge(*e, *g));
                }
            }
        }
        assert!(
            close.len() > 10,
            "seed {seed}: only {} close pairs",
            close.len()
        );
        for p in &close {
            assert!(found.binary_search(p).is_ok(), "seed {seed}: {p:?} missed");
        }
        assert!(found.windows(2).all(|w| w[0] < w[1]), "sorted, no repeats");
    }
}

#[test]
fn a_flat_mesh_has_no_pairs_within_a_quarter_edge_and_no_crossings() {
    let mesh = generators::grid(1.0, 1.0, 8, 8, DiagonalPattern::Alternating).unwrap();
    let x = mesh.flat_positions();
    let (faces, edges) = (mesh.faces(), mesh.topology().edges());
    let mut contact = SelfContact::new(0.25 / 8.0, 1.0);
    assert!(!contact.update_for_motion(faces, edges, &x, &x));
    assert!(contact.pairs().is_empty());
    assert!(edge_face_crossings(faces, edges, &x).is_empty());
}

#[test]
fn an_edge_through_a_face_is_a_crossing() {
    // Two triangles through each other: the second's edge 3–4 pierces the
    // first, whose edge 1–2 pierces the second.
    let mesh = geom_common::TriMesh::try_new(
        vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.2, 0.2, -0.5),
            Vector3::new(0.2, 0.2, 0.5),
            Vector3::new(0.9, 0.9, 0.5),
        ],
        vec![[0, 1, 2], [3, 4, 5]],
    )
    .unwrap();
    let x = mesh.flat_positions();
    let edges = mesh.topology().edges();
    let crossings = edge_face_crossings(mesh.faces(), edges, &x);
    let mut found: Vec<([usize; 2], usize)> =
        crossings.iter().map(|&(e, f)| (edges[e], f)).collect();
    found.sort();
    assert_eq!(found, vec![([1, 2], 1), ([3, 4], 0)]);
    // The missed pairs are the ones the contact list lacks.
    let mut contact = SelfContact::new(0.1, 1.0);
    let mut lifted = x.clone();
    for v in 3..6 {
        lifted[3 * v + 2] += 2.0;
    }
    assert!(
        contact
            .missing_pairs(mesh.faces(), edges, &lifted, &lifted)
            .is_empty()
    );
    let missing = contact.missing_pairs(mesh.faces(), edges, &lifted, &x);
    assert!(
        !missing.is_empty(),
        "the motion down through the face comes within d̂"
    );
    contact.set_pairs(missing);
    assert!(
        contact
            .missing_pairs(mesh.faces(), edges, &lifted, &x)
            .is_empty()
    );
    // The pairs through which the crossings came: for edge 3–4 through face
    // 0, its two vertex–face pairs and three edge–edge pairs (likewise for
    // edge 1–2 through face 1), less those already listed.
    let empty = SelfContact::new(0.1, 1.0);
    let through = empty.pairs_of_crossings(mesh.faces(), edges, &x);
    // Edges 1–2 and 3–4 make one pair however they were found.
    assert_eq!(through.len(), 9);
    for vertices in [[3, 0, 1, 2], [4, 0, 1, 2], [1, 3, 4, 5], [2, 3, 4, 5]] {
        let p = ContactPair {
            kind: PairKind::PointTriangle,
            vertices,
        };
        assert!(through.contains(&p), "{p:?}");
    }
    assert!(through.contains(&ContactPair::edge_edge([4, 3], [2, 1])));
    assert_eq!(
        ContactPair::edge_edge([4, 3], [2, 1]).vertices,
        [1, 2, 3, 4]
    );
    let listed = contact.pairs_of_crossings(mesh.faces(), edges, &x);
    assert!(
        listed
            .iter()
            .all(|p| contact.pairs().binary_search(p).is_err())
    );
    assert!(listed.len() < through.len());
}
