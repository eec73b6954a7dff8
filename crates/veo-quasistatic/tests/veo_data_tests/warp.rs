//! Tests of the `warp` module (thesis eq. 4.14).

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use veo_quasistatic::data::DataError;
use veo_quasistatic::warp::Warp;

fn random_cloud(n: usize, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)))
        .collect()
}

#[test]
fn rigid_translations_are_reproduced_exactly() {
    let reference = random_cloud(300, 1);
    let t = Vector3::new(0.3, -0.7, 1.1);
    let deformed: Vec<_> = reference.iter().map(|x| x + t).collect();
    let warp = Warp::new(&reference, &deformed).unwrap();
    for p in random_cloud(200, 2) {
        let pc = warp.warp(&p);
        assert!((pc - (p - t)).norm() < 1e-14, "{p:?} ↦ {pc:?}");
    }
}

#[test]
fn the_warp_of_an_undeformed_cloud_is_the_identity() {
    let reference = random_cloud(200, 3);
    let warp = Warp::new(&reference, &reference).unwrap();
    for p in random_cloud(100, 4) {
        assert_eq!(warp.warp(&p), p);
    }
}

#[test]
fn deformed_points_map_to_their_reference_points() {
    let reference = random_cloud(150, 5);
    // A non-rigid deformation.
    let deformed: Vec<_> = reference
        .iter()
        .map(|x| Vector3::new(x.x + 0.2 * x.y * x.y, 1.3 * x.y, x.z + 0.1 * x.x))
        .collect();
    let warp = Warp::new(&reference, &deformed).unwrap();
    for (x, y) in reference.iter().zip(&deformed) {
        assert!((warp.warp(y) - x).norm() < 1e-15);
    }
    let all = warp.warp_all(&deformed);
    assert!(
        all.iter()
            .zip(&reference)
            .all(|(a, b)| (a - b).norm() < 1e-15)
    );
}

#[test]
fn weights_follow_eq_4_14_by_hand() {
    // Three deformed points on the x axis at 1, 2, 4 from p = 0 (K = 3):
    // w' = 1, 1/2, 1/4; w = w' − 1/4 = 3/4, 1/4, 0.
    let deformed = vec![
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(-2.0, 0.0, 0.0),
        Vector3::new(4.0, 0.0, 0.0),
    ];
    let offsets = [
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, 0.0, 2.0),
        Vector3::new(5.0, 5.0, 5.0),
    ];
    let reference: Vec<_> = deformed.iter().zip(&offsets).map(|(y, d)| y + d).collect();
    let warp = Warp::with_neighbours(&reference, &deformed, 3).unwrap();
    let pc = warp.warp(&Vector3::zeros());
    let expected = 0.75 * offsets[0] + 0.25 * offsets[1];
    assert!((pc - expected).norm() < 1e-15, "{pc:?}");
    // K = 5 with three points uses all three.
    let warp5 = Warp::new(&reference, &deformed).unwrap();
    assert!((warp5.warp(&Vector3::zeros()) - expected).norm() < 1e-15);
}

#[test]
fn equidistant_neighbours_are_averaged() {
    let deformed = vec![Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y()];
    let offsets = [1.0, 2.0, 3.0, 6.0].map(|s| Vector3::new(0.0, 0.0, s));
    let reference: Vec<_> = deformed.iter().zip(&offsets).map(|(y, d)| y + d).collect();
    let warp = Warp::new(&reference, &deformed).unwrap();
    let pc = warp.warp(&Vector3::zeros());
    assert!((pc - Vector3::new(0.0, 0.0, 3.0)).norm() < 1e-15, "{pc:?}");
}

#[test]
fn samples_far_from_the_cloud_are_empty_space() {
    let reference = random_cloud(50, 6);
    let warp = Warp::new(&reference, &reference).unwrap();
    let far = Vector3::new(5.0, 0.0, 0.0);
    assert!(warp.distance_to_cloud(&far) > 3.9);
    assert_eq!(warp.warp_within(&far, 0.5), None);
    assert_eq!(warp.warp_within(&reference[3], 0.0), Some(reference[3]));
}

#[test]
fn bad_inputs_are_errors() {
    let a = random_cloud(5, 7);
    assert!(matches!(
        Warp::new(&a, &a[..4]),
        Err(DataError::LengthMismatch {
            found: 4,
            expected: 5,
            ..
        })
    ));
    assert!(matches!(
        Warp::new(&[], &[]),
        Err(DataError::InvalidParameter { .. })
    ));
    assert!(matches!(
        Warp::with_neighbours(&a, &a, 0),
        Err(DataError::InvalidParameter { name: "k", .. })
    ));
    let mut b = a.clone();
    b[2].x = f64::NAN;
    assert!(matches!(
        Warp::new(&a, &b),
        Err(DataError::NonFinitePoint {
            name: "deformed",
            point: 2,
            ..
        })
    ));
}

#[test]
fn ties_among_the_nearest_go_to_the_smaller_index() {
    // The eight corners of a cube around the sample: all equidistant, K = 5
    // takes corners 0..5, whose offsets (0, 0, s) average to s = 2.
    let mut deformed = Vec::new();
    for s in 0..8 {
        let bit = |b: usize| if s & (1 << b) == 0 { -1.0 } else { 1.0 };
        deformed.push(Vector3::new(bit(0), bit(1), bit(2)));
    }
    let reference: Vec<_> = deformed
        .iter()
        .enumerate()
        .map(|(s, y)| y + Vector3::new(0.0, 0.0, s as f64))
        .collect();
    let warp = Warp::new(&reference, &deformed).unwrap();
    assert_eq!(warp.warp(&Vector3::zeros()), Vector3::new(0.0, 0.0, 2.0));
    // Reversing the order reverses the indices: corners 7..3 now average 5.
    let (rev_ref, rev_def): (Vec<_>, Vec<_>) =
        reference.iter().rev().zip(deformed.iter().rev()).unzip();
    let warp = Warp::new(&rev_ref, &rev_def).unwrap();
    assert_eq!(warp.warp(&Vector3::zeros()), Vector3::new(0.0, 0.0, 5.0));
}

#[test]
fn the_warp_is_equivariant_under_rigid_motions_of_everything() {
    // Moving both clouds and the sample by x ↦ Rx + t moves pᶜ the same
    // way: distances, hence neighbours and weights, are unchanged.
    let reference = random_cloud(120, 8);
    let deformed: Vec<_> = reference
        .iter()
        .map(|x| x + Vector3::new(0.1 * x.y.sin(), 0.2 * x.z * x.x, -0.1 * x.x))
        .collect();
    let rotation = nalgebra::Rotation3::from_scaled_axis(Vector3::new(0.3, -1.1, 0.7));
    let t = Vector3::new(2.0, -1.0, 0.5);
    let motion = |p: &Vector3<f64>| rotation * p + t;
    let warp = Warp::new(&reference, &deformed).unwrap();
    let moved = Warp::new(
        &reference.iter().map(motion).collect::<Vec<_>>(),
        &deformed.iter().map(motion).collect::<Vec<_>>(),
    )
    .unwrap();
    for p in random_cloud(100, 9) {
        let expected = motion(&warp.warp(&p));
        assert!((moved.warp(&motion(&p)) - expected).norm() < 1e-12);
    }
}
