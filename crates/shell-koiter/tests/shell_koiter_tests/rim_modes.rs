//! The rim's Fourier modes on prescribed lobed shapes: the amplitudes are
//! recovered, they do not change under rigid motions or a relabelling of
//! the vertices, and a closed mesh is a named error.

use geom_common::TriMesh;
use geom_common::generators;
use nalgebra::{Rotation3, Vector3};
use shell_koiter::ShellError;
use shell_koiter::rim_modes::Rim;

const INNER: f64 = 0.01;
const OUTER: f64 = 0.02;
const LIFT: f64 = 1e-3;

/// The annulus with z = LIFT (r/R)² [cos(3θ + 0.4) + 0.3 cos(5θ − 1)]: a
/// triangle with a pentagon on top. Each ring's vertices are evenly spaced,
/// so the lobes have zero mean and the best-fit plane stays z = 0.
fn lobed(mesh: &TriMesh) -> Vec<f64> {
    mesh.positions()
        .iter()
        .flat_map(|p| {
            let (r, t) = (p.xy().norm() / OUTER, p.y.atan2(p.x));
            let z = LIFT * r * r * ((3.0 * t + 0.4).cos() + 0.3 * (5.0 * t - 1.0).cos());
            [p.x, p.y, z]
        })
        .collect()
}

#[test]
fn the_lobes_of_a_prescribed_rim_are_recovered() {
    let mesh = generators::annulus(INNER, OUTER, 8).unwrap();
    let rim = Rim::outer(&mesh).unwrap();
    // The outer circle, not the inner one.
    assert!(
        rim.vertices()
            .iter()
            .all(|&v| (mesh.positions()[v].xy().norm() - OUTER).abs() < 1e-12)
    );
    let modes = rim.modes(&lobed(&mesh), 12);
    // Evenly spaced rim vertices (48 of them) integrate these trigonometric
    // polynomials exactly, so only round-off is left.
    for (n, &a) in modes.amplitudes.iter().enumerate() {
        let expected = match n {
            3 => LIFT,
            5 => 0.3 * LIFT,
            _ => 0.0,
        };
        assert!(
            (a - expected).abs() < 1e-12,
            "mode {n}: amplitude {a:e}, expected {expected:e}"
        );
    }
    assert_eq!(modes.dominant(2).map(|d| d.0), Some(3));
    assert_eq!(modes.dominant(4).map(|d| d.0), Some(5));
    assert_eq!(modes.dominant(13), None);
}

#[test]
fn an_annulus_rolled_about_one_axis_is_mode_two() {
    // Wrapped isometrically onto a cylinder of radius 1.5 cm along y: both
    // ends of the x axis lift, the sides do not.
    let mesh = generators::annulus(INNER, OUTER, 8).unwrap();
    let radius = 0.015;
    let x: Vec<f64> = mesh
        .positions()
        .iter()
        .flat_map(|p| {
            let phi = p.x / radius;
            [radius * phi.sin(), p.y, radius * (1.0 - phi.cos())]
        })
        .collect();
    let modes = Rim::outer(&mesh).unwrap().modes(&x, 12);
    let (n, a) = modes.dominant(2).unwrap();
    assert_eq!(n, 2);
    // The symmetric roll has no odd modes.
    for odd in [1, 3, 5, 7] {
        assert!(modes.amplitudes[odd] < 1e-12 * a, "mode {odd}");
    }
}

#[test]
fn rim_modes_ignore_rigid_motions_and_vertex_labels() {
    let mesh = generators::annulus(INNER, OUTER, 8).unwrap();
    let x = lobed(&mesh);
    let reference = Rim::outer(&mesh).unwrap().modes(&x, 12).amplitudes;

    // A rotation and a translation of the deformed shape.
    let rotation = Rotation3::from_scaled_axis(Vector3::new(0.3, -1.1, 0.7));
    let shift = Vector3::new(0.5, -0.2, 3.0);
    let moved = super::rigidly_moved(&x, rotation, shift);
    let rotated = Rim::outer(&mesh).unwrap().modes(&moved, 12).amplitudes;

    // The same mesh with its vertices numbered backwards (the rim's loop then
    // starts elsewhere and may run the other way).
    let n = mesh.num_vertices();
    let new_index = |v: usize| n - 1 - v;
    let mut positions = vec![Vector3::zeros(); n];
    let mut relabelled_x = vec![0.0; 3 * n];
    for v in 0..n {
        positions[new_index(v)] = mesh.positions()[v];
        relabelled_x[3 * new_index(v)..3 * new_index(v) + 3].copy_from_slice(&x[3 * v..3 * v + 3]);
    }
    let faces = mesh
        .faces()
        .iter()
        .map(|f| [new_index(f[0]), new_index(f[1]), new_index(f[2])])
        .collect();
    let relabelled = TriMesh::try_new(positions, faces).unwrap();
    let renumbered = Rim::outer(&relabelled)
        .unwrap()
        .modes(&relabelled_x, 12)
        .amplitudes;

    for m in 0..=12 {
        for (what, a) in [("rigid motion", rotated[m]), ("relabelling", renumbered[m])] {
            assert!(
                (a - reference[m]).abs() < 1e-12,
                "{what}, mode {m}: {a:e} against {:e}",
                reference[m]
            );
        }
    }
}

#[test]
fn a_tilted_flat_annulus_has_no_lobes() {
    let mesh = generators::annulus(INNER, OUTER, 8).unwrap();
    let x: Vec<f64> = mesh
        .positions()
        .iter()
        .flat_map(|p| [p.x, p.y, 0.4 * p.x - 0.1 * p.y + 0.01])
        .collect();
    let modes = Rim::outer(&mesh).unwrap().modes(&x, 12);
    // The plane fit takes the tilt out; what is left is round-off of
    // heights of order 0.01 m (about 1e-18 m).
    assert!(modes.amplitudes.iter().all(|&a| a < 1e-15), "{modes:?}");
}

#[test]
fn a_closed_mesh_has_no_rim() {
    let sphere = generators::icosphere(1.0, 1).unwrap();
    assert!(matches!(Rim::outer(&sphere), Err(ShellError::NoBoundary)));
}
