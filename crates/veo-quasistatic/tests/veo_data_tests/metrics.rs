//! Tests of the `metrics` module (thesis Table 4.1).

use nalgebra::Vector3;
use veo_quasistatic::data::DataError;
use veo_quasistatic::metrics::{Table41, frame_distances, percentile_95, table_4_1};

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

#[test]
fn table_of_hand_checkable_frames() {
    // Three points; points 0 and 2 are on the surface, point 1 is interior
    // and ignored (it is far off).
    let observed = vec![vec![v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(2.0, 0.0, 0.0)]; 5];
    // Surface distances per frame: (3, 5), (0, 2), (4, 4), (1, 1), (6, 8)
    // → frame averages 4, 1, 4, 1, 7.
    let offsets = [(3.0, 5.0), (0.0, 2.0), (4.0, 4.0), (1.0, 1.0), (6.0, 8.0)];
    let simulated: Vec<Vec<Vector3<f64>>> = offsets
        .iter()
        .map(|&(a, b)| vec![v(0.0, a, 0.0), v(100.0, 0.0, 0.0), v(2.0, 0.0, b)])
        .collect();
    let table = table_4_1(&simulated, &observed, &[0, 2]).unwrap();
    // Sorted averages 1, 1, 4, 4, 7: r = 0.95 · 4 = 3.8 → 4 + 0.8 · 3 = 6.4.
    let expected = Table41 {
        average: 17.0 / 5.0,
        p95_of_frame_averages: 6.4,
        maximum: 8.0,
    };
    assert!(
        (table.average - expected.average).abs() < 1e-14,
        "{table:?}"
    );
    assert!((table.p95_of_frame_averages - expected.p95_of_frame_averages).abs() < 1e-14);
    assert_eq!(table.maximum, expected.maximum);
}

#[test]
fn percentile_interpolates_between_order_statistics() {
    assert_eq!(percentile_95(&[2.5]), 2.5);
    // n = 21: r = 19 exactly.
    let values: Vec<f64> = (0..21).rev().map(f64::from).collect();
    assert_eq!(percentile_95(&values), 19.0);
    // n = 2: r = 0.95.
    assert!((percentile_95(&[10.0, 0.0]) - 9.5).abs() < 1e-14);
}

#[test]
fn distances_are_euclidean() {
    let d = frame_distances(&[v(1.0, 2.0, 2.0)], &[v(0.0, 0.0, 0.0)], &[0]).unwrap();
    assert_eq!(d, vec![3.0]);
}

#[test]
fn bad_inputs_are_errors() {
    let one = vec![vec![v(0.0, 0.0, 0.0)]];
    assert!(matches!(
        table_4_1(&one, &[], &[0]),
        Err(DataError::LengthMismatch { .. })
    ));
    assert!(matches!(
        table_4_1(&one, &one, &[]),
        Err(DataError::InvalidParameter {
            name: "surface",
            ..
        })
    ));
    assert!(matches!(
        table_4_1(&one, &one, &[1]),
        Err(DataError::InvalidParameter {
            name: "surface",
            ..
        })
    ));
    assert!(matches!(
        table_4_1(&one, &[vec![]], &[0]),
        Err(DataError::LengthMismatch {
            name: "observed",
            ..
        })
    ));
}
