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
