//! Bad input gets named errors with the index.

use geom_common::TriMesh;
use geom_common::neighborhood::Neighborhoods;
use geom_common::tangent_plane::RestCoordinates;
use mls_isometry::{
    IsometryConstraints, IsometryError, NeighbourhoodRule, ProjectionOptions, Projector, Samples,
};
use nalgebra::{Vector2, Vector3};

use super::*;

#[test]
fn too_few_neighbours_names_the_sample() {
    let nb = Neighborhoods::from_lists(vec![vec![1, 2], vec![0, 2], vec![0]]);
    let x = [Vector2::new(1.0, 0.0), Vector2::new(0.0, 1.0)];
    let coords = vec![x[0], x[1], -x[0], x[1] - x[0], -x[0]];
    let rest = RestCoordinates::from_parts(&nb, coords);
    let err = IsometryConstraints::new(&rest, &[1.0; 3]).unwrap_err();
    assert!(
        matches!(
            err,
            IsometryError::TooFewNeighbours {
                sample: 2,
                found: 1
            }
        ),
        "{err}"
    );
}

#[test]
fn collinear_neighbours_are_a_singular_moment() {
    let points: Vec<Vector3<f64>> = (0..5).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
    let samples =
        Samples::from_point_cloud(&points, NeighbourhoodRule::KNearest(2), 1.0, 1.0).unwrap();
    let err = IsometryConstraints::new(samples.rest_coordinates(), samples.masses()).unwrap_err();
    assert!(
        matches!(err, IsometryError::SingularMoment { sample: 0, .. }),
        "{err}"
    );
}

#[test]
fn garment_without_pattern_is_rejected() {
    let mesh = sheet(1.0, 2, 0.0, 0);
    let err = Samples::from_garment(&mesh, NeighbourhoodRule::MeshRing(1), 0.2).unwrap_err();
    assert!(matches!(err, IsometryError::MissingPattern), "{err}");
}

#[test]
fn garment_pattern_coordinates_are_used() {
    // The pattern of a sheet folded in 3-D: rest coordinates come from the
    // flat uv layout, so the folded rest state violates nothing while a
    // plane fit of the folded positions would.
    let flat = sheet(1.0, 4, 0.0, 0);
    let uvs: Vec<Vector2<f64>> = flat.positions().iter().map(|p| p.xy()).collect();
    let folded = onto_cylinder(flat.positions(), 0.3);
    let mesh = TriMesh::try_new(folded.clone(), flat.faces().to_vec())
        .unwrap()
        .with_tex_coords(geom_common::TexCoords {
            uvs,
            faces: flat.faces().to_vec(),
        })
        .unwrap();
    let samples = Samples::from_garment(&mesh, NeighbourhoodRule::MeshRing(1), 0.2).unwrap();
    let c = IsometryConstraints::new(samples.rest_coordinates(), samples.masses()).unwrap();
    let unfolded = mls_isometry::constraints::max_violation(&c, flat.positions()).0;
    assert!(unfolded < 1e-12, "{unfolded}");
}

#[test]
fn diverging_projection_is_a_named_error() {
    // A sheet crushed to a tenth of its size cannot be projected back in two
    // Fast Projections iterations and one fallback iteration.
    let mesh = sheet(1.0, 4, 0.2, 1);
    let (samples, c) = mls(&mesh, 1);
    let mut x: Vec<Vector3<f64>> = samples.rest_positions().iter().map(|p| p * 0.1).collect();
    let options = ProjectionOptions {
        tolerance: 1e-3,
        max_iterations: 2,
        max_fallback_iterations: 1,
        ..Default::default()
    };
    let free = vec![true; x.len()];
    let err = Projector::new()
        .project(&[&c], &mut x, samples.masses(), &free, 1e-3, &options, 7)
        .unwrap_err();
    assert!(
        matches!(err, IsometryError::ProjectionDiverged { step: 7, .. }),
        "{err}"
    );
}

#[test]
fn a_stalled_projection_is_kept_only_within_the_acceptance_band() {
    // The crushed sheet of the test above ends its fallback at some
    // violation v above the tolerance. With a band just above v / tolerance
    // the same projection is kept and reported as not converged; with a band
    // just below it, it is the named error.
    let mesh = sheet(1.0, 4, 0.2, 1);
    let (samples, c) = mls(&mesh, 1);
    let crushed: Vec<Vector3<f64>> = samples.rest_positions().iter().map(|p| p * 0.1).collect();
    let free = vec![true; crushed.len()];
    let project = |accept_stalled: f64| {
        let options = ProjectionOptions {
            tolerance: 1e-3,
            max_iterations: 2,
            max_fallback_iterations: 1,
            accept_stalled,
            ..Default::default()
        };
        let mut x = crushed.clone();
        Projector::new()
            .project(&[&c], &mut x, samples.masses(), &free, 1e-3, &options, 3)
            .map(|stats| (stats, x))
    };
    let violation = match project(1.0) {
        Err(IsometryError::ProjectionDiverged { violation, .. }) => violation,
        other => panic!("expected a stall above the tolerance, got {other:?}"),
    };
    assert!(violation > 1e-3 && violation.is_finite(), "{violation}");
    let band = violation / 1e-3;
    let (stats, x) = project(band * 1.01).expect("within the band");
    assert!(!stats.converged && stats.fallback);
    assert_eq!(stats.violation, violation);
    assert!(
        x.iter().zip(&crushed).any(|(a, b)| a != b),
        "the state moved"
    );
    assert!(matches!(
        project(band * 0.99),
        Err(IsometryError::ProjectionDiverged { step: 3, .. })
    ));
}

#[test]
fn pins_out_of_range_are_rejected() {
    let mesh = sheet(1.0, 2, 0.0, 0);
    let (samples, c) = mls(&mesh, 1);
    let err = mls_isometry::Simulation::new(
        samples.rest_positions().to_vec(),
        samples.masses().to_vec(),
        Box::new(c),
        None,
        &[99],
        Default::default(),
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            IsometryError::SampleOutOfRange {
                what: "pin",
                index: 99,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn an_acceptance_band_below_one_is_rejected() {
    let mesh = sheet(1.0, 2, 0.0, 0);
    let (samples, c) = mls(&mesh, 1);
    let mut options = mls_isometry::StepOptions::default();
    options.projection.accept_stalled = 0.5;
    let err = mls_isometry::Simulation::new(
        samples.rest_positions().to_vec(),
        samples.masses().to_vec(),
        Box::new(c),
        None,
        &[],
        options,
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            IsometryError::InvalidParameter {
                name: "accept_stalled",
                ..
            }
        ),
        "{err}"
    );
}
