//! Bad input gets named errors with the point and frame.

use geom_common::Error as GeomError;
use nalgebra::Vector3;
use veo_quasistatic::{
    ElasticObject, ForwardOptions, LameField, LameParameters, Learner, Loads, ObjectOptions,
    Observation, Simulator, VeoError,
};

use super::{block, clamped_block, end_forces, tight};

fn unit(n: usize) -> LameField {
    LameField::homogeneous(
        n,
        LameParameters {
            mu: 1.0,
            lambda: 1.0,
        },
    )
    .unwrap()
}

#[test]
fn duplicate_points_are_reported() {
    let mut points = block(4, 3, 3, 0.1, 1);
    points[7] = points[20];
    let n = points.len();
    let err = ElasticObject::try_new(points, unit(n), &ObjectOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            VeoError::Geom(GeomError::DuplicatePoints {
                first: 7,
                second: 20
            })
        ),
        "{err}"
    );
}

#[test]
fn coplanar_neighbourhoods_are_singular_moments() {
    // One layer: every neighbourhood lies in the plane z = 0.
    let points: Vec<Vector3<f64>> = block(5, 5, 1, 0.1, 2)
        .into_iter()
        .map(|p| Vector3::new(p.x, p.y, 0.0))
        .collect();
    let n = points.len();
    let err = ElasticObject::try_new(points, unit(n), &ObjectOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            VeoError::Geom(GeomError::SingularMoment { point: 0, .. })
        ),
        "{err}"
    );
}

#[test]
fn non_finite_rest_positions_and_bad_fields_are_reported() {
    let mut points = block(4, 3, 3, 0.1, 3);
    points[5].y = f64::NAN;
    let n = points.len();
    let err = ElasticObject::try_new(points, unit(n), &ObjectOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            VeoError::InvalidValue {
                name: "position",
                point: 5,
                ..
            }
        ),
        "{err}"
    );
    let err = LameField::try_new(vec![1.0, -1.0], vec![1.0, 1.0]).unwrap_err();
    assert!(
        matches!(
            err,
            VeoError::InvalidValue {
                name: "mu",
                point: 1,
                ..
            }
        ),
        "{err}"
    );
    let object = clamped_block(4, 3, 3, 4);
    let err = object.with_volumes(vec![1.0; 3]).unwrap_err();
    assert!(
        matches!(
            err,
            VeoError::FieldLength {
                name: "volume",
                len: 3,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn frame_errors_name_frame_and_point() {
    let sim = Simulator::try_new(clamped_block(5, 3, 3, 5), tight()).unwrap();
    let n = sim.object().len();
    let forces = end_forces(&sim, 0.0, -0.01);
    let rest = sim.object().rest_positions().to_vec();

    // Observed frame with the wrong number of points.
    let short = rest[..n - 2].to_vec();
    let obs = [Observation {
        frame: 3,
        observed: &short,
        loads: Loads {
            forces: &forces,
            targets: &[],
        },
    }];
    let err = Learner::try_new(&sim, &obs).err().unwrap();
    assert!(
        matches!(err, VeoError::FramePointCount { frame: 3, len, expected, .. } if len == n - 2 && expected == n),
        "{err}"
    );

    // NaN observed position.
    let mut bad = rest.clone();
    bad[9].z = f64::NAN;
    let obs = [Observation {
        frame: 4,
        observed: &bad,
        loads: Loads {
            forces: &forces,
            targets: &[],
        },
    }];
    let err = Learner::try_new(&sim, &obs).err().unwrap();
    assert!(
        matches!(
            err,
            VeoError::NonFiniteFrameValue {
                frame: 4,
                point: 9,
                what: "position"
            }
        ),
        "{err}"
    );

    // Target on a point the cloud does not have.
    let targets = [(n + 5, Vector3::zeros())];
    let mut y = rest.clone();
    let err = sim
        .solve(
            sim.object().lame(),
            &Loads {
                forces: &forces,
                targets: &targets,
            },
            6,
            &mut y,
        )
        .unwrap_err();
    assert!(
        matches!(err, VeoError::UnknownPoint { frame: 6, point, .. } if point == n + 5),
        "{err}"
    );

    // Forces not one per point, and a NaN force.
    let err = sim
        .solve(
            sim.object().lame(),
            &Loads {
                forces: &forces[1..],
                targets: &[],
            },
            2,
            &mut y,
        )
        .unwrap_err();
    assert!(
        matches!(
            err,
            VeoError::FramePointCount {
                frame: 2,
                what: "forces",
                ..
            }
        ),
        "{err}"
    );
    let mut nan_forces = forces.clone();
    nan_forces[11].x = f64::INFINITY;
    let err = sim
        .solve(
            sim.object().lame(),
            &Loads {
                forces: &nan_forces,
                targets: &[],
            },
            2,
            &mut y,
        )
        .unwrap_err();
    assert!(
        matches!(
            err,
            VeoError::NonFiniteFrameValue {
                frame: 2,
                point: 11,
                what: "force"
            }
        ),
        "{err}"
    );

    // NaN warm start.
    let mut nan_start = rest.clone();
    nan_start[12].x = f64::NAN;
    let err = sim
        .solve(
            sim.object().lame(),
            &Loads {
                forces: &forces,
                targets: &[],
            },
            8,
            &mut nan_start,
        )
        .unwrap_err();
    assert!(
        matches!(
            err,
            VeoError::NonFiniteFrameValue {
                frame: 8,
                point: 12,
                what: "position"
            }
        ),
        "{err}"
    );

    // No training frames.
    assert!(matches!(
        Learner::try_new(&sim, &[]).err().unwrap(),
        VeoError::NoTrainingFrames
    ));
}

#[test]
fn a_forward_solve_that_does_not_converge_names_its_frame() {
    let object = clamped_block(6, 3, 3, 6);
    let sim = Simulator::try_new(
        object,
        ForwardOptions {
            max_iterations: 1,
            ..tight()
        },
    )
    .unwrap();
    let forces = end_forces(&sim, 0.0, -0.05);
    let mut y = sim.object().rest_positions().to_vec();
    let err = sim
        .solve(
            sim.object().lame(),
            &Loads {
                forces: &forces,
                targets: &[],
            },
            7,
            &mut y,
        )
        .unwrap_err();
    assert!(
        matches!(
            err,
            VeoError::ForwardFailed {
                frame: 7,
                cause: GeomError::NotConverged { .. }
            }
        ),
        "{err}"
    );
    // The cause is in the message, not repeated as a source (an error
    // chain would print it twice).
    let VeoError::ForwardFailed { cause, .. } = &err else {
        unreachable!()
    };
    assert!(err.to_string().ends_with(&cause.to_string()), "{err}");
    assert!(std::error::Error::source(&err).is_none());
}

#[test]
fn coplanar_face_neighbourhoods_are_extended_until_they_span_space() {
    // The benchmark bar at 5 mm keeps boundary coordinates on its faces and
    // jitters the others: the six nearest neighbours of some face points
    // all lie in the face (point 198 of seed 1). Those neighbourhoods take
    // further points instead of failing.
    let bar = veo_quasistatic::bar::Bar::with_spacing(0.005, 0.2, 1).unwrap();
    let n = bar.len();
    let object = ElasticObject::try_new(bar.positions, unit(n), &ObjectOptions::default()).unwrap();
    assert!(
        object.neighbours(198).len() > 6,
        "{:?}",
        object.neighbours(198)
    );
    assert!((0..n).all(|i| object.neighbours(i).len() >= 6));
    assert!((0..n).all(|i| object.stencils().condition(i).is_finite()));
}
