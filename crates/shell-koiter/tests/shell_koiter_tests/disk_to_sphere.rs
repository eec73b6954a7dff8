//! The disk-to-sphere shape descriptors on exact spherical caps, a cap with
//! its rim pushed out, and bad input.

use geom_common::TriMesh;
use geom_common::generators;
use nalgebra::Vector3;
use shell_koiter::disk_to_sphere::DiskToSphereShape;
use shell_koiter::{MidEdgeNormals, ShellError};

const NORMALS: MidEdgeNormals = MidEdgeNormals::AreaWeighted;
const RADIUS: f64 = 0.4;

/// The unit disk wrapped isometrically along its radii onto the sphere of
/// radius `RADIUS` centred at (0, 0, R), bending toward +z: rest radius r
/// goes to polar angle r/R from the south pole.
fn cap(mesh: &TriMesh) -> Vec<Vector3<f64>> {
    mesh.positions()
        .iter()
        .map(|p| {
            let (r, phi) = (p.xy().norm(), p.y.atan2(p.x));
            let theta = r / RADIUS;
            RADIUS
                * Vector3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    1.0 - theta.cos(),
                )
        })
        .collect()
}

#[test]
fn an_exact_cap_has_curvature_one_over_r_and_no_flare() {
    let rings = 16;
    let mesh = generators::disk(1.0, rings).unwrap();
    let s = DiskToSphereShape::measure(&mesh, &cap(&mesh), NORMALS, rings).unwrap();
    // Every vertex is on the sphere: the fit is exact to round-off.
    assert!(
        (s.sphere_radius - RADIUS).abs() < 1e-12,
        "{}",
        s.sphere_radius
    );
    assert!((s.sphere_centre - Vector3::new(0.0, 0.0, RADIUS)).norm() < 1e-12);
    assert!(s.interior_rms_deviation < 1e-12);
    assert!(s.rim_deviation.abs() < 1e-12 && s.rim_deviation_range[1].abs() < 1e-12);
    // Inward normals (the disk is counter-clockwise from +z and bends toward
    // +z): curvatures +1/R = 2.5. Measured in the interior H, κ_r, κ_θ =
    // 2.517, 2.525, 2.507 (asserted within 2 %); in the rim band κ_θ = 2.59
    // but κ_r = 1.23: its boundary edges contribute nothing to b, which
    // halves the radial bending of the last faces on an exact cap.
    let k = 1.0 / RADIUS;
    for c in [
        s.interior_mean_curvature,
        s.interior_radial_curvature,
        s.interior_circumferential_curvature,
    ] {
        assert!((c / k - 1.0).abs() < 0.02, "{c} vs {k}");
    }
    assert!((s.rim_circumferential_curvature / k - 1.0).abs() < 0.05);
    assert!((s.rim_radial_curvature / k - 0.5).abs() < 0.05);
    assert_eq!(s.vertex_bands.len(), rings + 1);
    assert_eq!(s.face_bands.len(), rings);
    assert_eq!(
        s.vertex_bands.iter().map(|b| b.count).sum::<usize>(),
        mesh.num_vertices()
    );
    assert_eq!(
        s.face_bands.iter().map(|b| b.count).sum::<usize>(),
        mesh.num_faces()
    );
    assert_eq!(s.rim_faces, 6 * (2 * rings - 1));
}

#[test]
fn a_rim_bent_outward_has_positive_deviation() {
    // The last ring of the cap moved away from the sphere's centre by 2 % of
    // R: a flare; moved toward it: a rim curled in.
    let rings = 8;
    let mesh = generators::disk(1.0, rings).unwrap();
    let centre = Vector3::new(0.0, 0.0, RADIUS);
    for push in [0.02, -0.02] {
        let x: Vec<Vector3<f64>> = cap(&mesh)
            .iter()
            .zip(mesh.positions())
            .map(|(x, p)| {
                if p.xy().norm() > 1.0 - 1e-9 {
                    x + (x - centre).normalize() * push * RADIUS
                } else {
                    *x
                }
            })
            .collect();
        let s = DiskToSphereShape::measure(&mesh, &x, NORMALS, rings).unwrap();
        assert!(
            (s.rim_deviation / (push * RADIUS) - 1.0).abs() < 1e-9,
            "{}",
            s.rim_deviation
        );
        // A flare turns the rim band's radial curvature below the interior's.
        if push > 0.0 {
            assert!(s.rim_radial_curvature < s.interior_radial_curvature);
        }
    }
}

#[test]
fn bad_input_is_a_named_error() {
    let mesh = generators::disk(1.0, 4).unwrap();
    let x = cap(&mesh);
    let flat = mesh.positions().to_vec();
    assert!(matches!(
        DiskToSphereShape::measure(&mesh, &flat, NORMALS, 4),
        Err(ShellError::SphereFitDegenerate { .. })
    ));
    assert!(matches!(
        DiskToSphereShape::measure(&mesh, &x[1..], NORMALS, 4),
        Err(ShellError::FieldLength { len, .. }) if len == x.len() - 1
    ));
    let mut nan = x.clone();
    nan[5].y = f64::NAN;
    assert!(matches!(
        DiskToSphereShape::measure(&mesh, &nan, NORMALS, 4),
        Err(ShellError::InvalidValue { index: 5, .. })
    ));
    assert!(matches!(
        DiskToSphereShape::measure(&mesh, &x, NORMALS, 0),
        Err(ShellError::InvalidParameter { .. })
    ));
    let mut lifted = mesh.clone();
    let mut p = flat.clone();
    p[3].z = 0.1;
    lifted.set_positions(p).unwrap();
    assert!(matches!(
        DiskToSphereShape::measure(&lifted, &x, NORMALS, 4),
        Err(ShellError::NotFlat { vertex: 3, .. })
    ));
}
