//! Tests of the `airstream` module.

use nalgebra::Vector3;
use veo_quasistatic::airstream::{AirStream, estimate_normals, surface_areas};
use veo_quasistatic::data::DataError;

/// A flat square patch in z = 0 (points (i, j) h for |i|, |j| ≤ m), normals
/// +z, unit areas.
fn patch(m: i32, h: f64) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>, Vec<f64>) {
    let mut positions = Vec::new();
    for j in -m..=m {
        for i in -m..=m {
            positions.push(Vector3::new(i as f64 * h, j as f64 * h, 0.0));
        }
    }
    let n = positions.len();
    (positions, vec![Vector3::z(); n], vec![1.0; n])
}

fn downward(magnitude: f64) -> AirStream {
    AirStream::try_new(
        Vector3::new(0.0, 0.0, 0.05),
        -Vector3::z(),
        magnitude,
        0.01,
        0.1,
    )
    .unwrap()
}

#[test]
fn total_force_scales_with_magnitude() {
    let (x, n, a) = patch(10, 0.002);
    let total = |p: f64| -> Vector3<f64> { downward(p).forces(&x, &n, &a).unwrap().iter().sum() };
    let (one, three) = (total(1.0), total(3.0));
    assert!(one.norm() > 0.0);
    assert!(
        (three - 3.0 * one).norm() < 1e-14 * three.norm(),
        "{one:?} {three:?}"
    );
    assert_eq!(total(0.0), Vector3::zeros());
}

#[test]
fn pressure_follows_the_gaussian_profile_and_decay() {
    let jet = downward(2.0);
    // On the axis at depth s: p₀ exp(−s/L).
    let on_axis = jet.pressure(&Vector3::new(0.0, 0.0, 0.0));
    assert!((on_axis - 2.0 * (-0.05f64 / 0.1).exp()).abs() < 1e-14);
    // At distance σ from the axis: a further factor exp(−1/2).
    let off_axis = jet.pressure(&Vector3::new(0.006, 0.008, 0.0));
    assert!((off_axis / on_axis - (-0.5f64).exp()).abs() < 1e-14);
    // Force = p A cosθ d̂ for a tilted normal.
    let normal = Vector3::new(0.6, 0.0, 0.8);
    let f = jet.forces(&[Vector3::zeros()], &[normal], &[0.5]).unwrap()[0];
    assert!((f - (-Vector3::z()) * on_axis * 0.5 * 0.8).norm() < 1e-15);
}

#[test]
fn no_force_behind_the_nozzle_or_on_points_not_facing_it() {
    let jet = downward(1.0);
    let behind = Vector3::new(0.0, 0.0, 0.06);
    let at_nozzle_plane = Vector3::new(0.001, 0.0, 0.05);
    let ahead = Vector3::new(0.0, 0.0, 0.0);
    let x = [behind, at_nozzle_plane, ahead, ahead, ahead];
    let n = [
        Vector3::z(),
        Vector3::z(),
        -Vector3::z(),               // faces away
        Vector3::x(),                // grazing
        Vector3::new(0.0, 0.6, 0.8), // faces the jet
    ];
    let f = jet.forces(&x, &n, &[1.0; 5]).unwrap();
    for (i, fi) in f.iter().enumerate().take(4) {
        assert_eq!(*fi, Vector3::zeros(), "point {i}");
    }
    assert!(f[4].z < 0.0 && f[4].x == 0.0 && f[4].y == 0.0);
    // Zero area (interior point): no force.
    assert_eq!(
        jet.forces(&[ahead], &[Vector3::z()], &[0.0]).unwrap()[0],
        Vector3::zeros()
    );
}

#[test]
fn symmetric_set_up_gives_symmetric_forces() {
    let m = 8;
    let (x, n, a) = patch(m, 0.003);
    let f = downward(1.0).forces(&x, &n, &a).unwrap();
    let side = (2 * m + 1) as usize;
    let index = |i: usize, j: usize| i + side * j;
    for j in 0..side {
        for i in 0..side {
            let fi = f[index(i, j)];
            for mirror in [index(side - 1 - i, j), index(i, side - 1 - j), index(j, i)] {
                assert!((fi - f[mirror]).norm() <= 1e-15 * fi.norm(), "({i}, {j})");
            }
        }
    }
    let total: Vector3<f64> = f.iter().sum();
    assert!(total.x.abs() < 1e-15 * total.norm() && total.y.abs() < 1e-15 * total.norm());
    assert!(total.z < 0.0);
}

#[test]
fn bad_parameters_and_lengths_are_errors() {
    let o = Vector3::zeros();
    let z = Vector3::z();
    for (result, name) in [
        (AirStream::try_new(o, o, 1.0, 0.01, 0.1), "direction"),
        (AirStream::try_new(o, z, -1.0, 0.01, 0.1), "magnitude"),
        (AirStream::try_new(o, z, 1.0, 0.0, 0.1), "radius"),
        (AirStream::try_new(o, z, 1.0, 0.01, 0.0), "decay_length"),
        (
            AirStream::try_new(Vector3::repeat(f64::NAN), z, 1.0, 0.01, 0.1),
            "nozzle",
        ),
    ] {
        assert!(
            matches!(result, Err(DataError::InvalidParameter { name: n, .. }) if n == name),
            "{name}: {result:?}"
        );
    }
    let jet = AirStream::try_new(o, z * 2.0, 1.0, 0.01, f64::INFINITY).unwrap();
    assert_eq!(jet.direction, z);
    assert!(matches!(
        jet.forces(&[o, o], &[z], &[1.0, 1.0]),
        Err(DataError::LengthMismatch {
            name: "normals",
            found: 1,
            expected: 2
        })
    ));
    assert!(matches!(
        surface_areas(&[1.0], &[true, false]),
        Err(DataError::LengthMismatch { .. })
    ));
}

#[test]
fn areas_are_volume_to_the_two_thirds_on_the_surface() {
    let areas = surface_areas(&[8.0, 8.0, 27.0], &[true, false, true]).unwrap();
    assert!((areas[0] - 4.0).abs() < 1e-14 && areas[1] == 0.0 && (areas[2] - 9.0).abs() < 1e-13);
}

#[test]
fn estimated_normals_of_a_lattice_cube_are_exact_on_faces() {
    let m = 6;
    let mut positions = Vec::new();
    let mut surface = Vec::new();
    let mut expected = Vec::new();
    for k in 0..m {
        for j in 0..m {
            for i in 0..m {
                positions.push(Vector3::new(i as f64, j as f64, k as f64));
                let index = [i, j, k];
                let mut n = Vector3::zeros();
                for axis in 0..3 {
                    if index[axis] == 0 {
                        n[axis] = -1.0;
                    } else if index[axis] == m - 1 {
                        n[axis] = 1.0;
                    }
                }
                // Face points (exactly one boundary axis), away from edges.
                let on_face = n.abs().sum() == 1.0
                    && index
                        .iter()
                        .all(|&c| c == 0 || c == m - 1 || (2..m - 2).contains(&c));
                surface.push(n != Vector3::zeros());
                expected.push(on_face.then_some(n));
            }
        }
    }
    // 17 neighbours are the complete distance shells 1, √2, √3 of a face
    // point, symmetric about its normal.
    let normals = estimate_normals(&positions, &surface, 17).unwrap();
    let mut checked = 0;
    for (i, e) in expected.iter().enumerate() {
        if let Some(e) = e {
            assert!(
                (normals[i] - e).norm() < 1e-12,
                "point {i}: {:?}",
                normals[i]
            );
            checked += 1;
        }
        if !surface[i] {
            assert_eq!(normals[i], Vector3::zeros());
        }
    }
    assert!(checked > 20);
}
