//! Prescribed motions: moving pins and obstacles; calibrated rest
//! coordinates of a curved rest state; the mesh-ring neighbourhood rules.

use geom_common::generators::{self, cylinder};
use geom_common::sdf::{Obstacle, SignedDistance};
use geom_common::tangent_plane::plane_fit;
use mls_isometry::constraints::max_violation;
use mls_isometry::samples::calibrated;
use mls_isometry::{
    IsometryConstraints, IsometryError, NeighbourhoodRule, PinMotion, Samples, Simulation,
    StepOptions,
};
use nalgebra::Vector3;

use super::*;

fn simulation(mesh: &TriMesh, pins: &[usize], gravity: Vector3<f64>) -> Simulation {
    let (samples, c) = mls(mesh, 2);
    Simulation::new(
        samples.rest_positions().to_vec(),
        samples.masses().to_vec(),
        Box::new(c),
        None,
        pins,
        StepOptions {
            gravity,
            ..StepOptions::default()
        },
    )
    .unwrap()
}

#[test]
fn pin_motion_follows_the_ramp() {
    // s(t) = t²/(2 ramp) during the ramp, t − ramp/2 after it.
    let v = Vector3::new(1.0, 0.0, 0.0);
    let motion = PinMotion::Translation {
        velocity: v,
        ramp: 0.2,
    };
    let p = Vector3::new(0.0, 1.0, 0.0);
    assert!((motion.apply(&p, 0.1) - (p + v * 0.025)).norm() < 1e-15);
    assert!((motion.apply(&p, 0.5) - (p + v * 0.4)).norm() < 1e-15);
    // A quarter turn about z through (1, 0, 0) after s = π/2 / ω.
    let w = 2.0;
    let turn = PinMotion::Rotation {
        centre: Vector3::new(1.0, 0.0, 0.0),
        axis: Vector3::new(0.0, 0.0, 3.0),
        angular_velocity: w,
        ramp: 0.0,
    };
    let q = turn.apply(
        &Vector3::new(2.0, 0.0, 5.0),
        std::f64::consts::FRAC_PI_2 / w,
    );
    assert!((q - Vector3::new(1.0, 1.0, 5.0)).norm() < 1e-12, "{q}");
}

#[test]
fn rotating_pins_turn_the_sheet_rigidly_without_gravity() {
    // All samples of one edge pinned and spun about the edge's normal axis:
    // the sheet turns along, the pins exactly on their circle and the
    // constraints within the tolerance.
    let cells = 4;
    let mesh = sheet(0.4, cells, 0.0, 1);
    let pins: Vec<usize> = (0..=cells).collect();
    let mut sim = simulation(&mesh, &pins, Vector3::zeros());
    let w = 2.0;
    sim.set_pin_motion(Some(PinMotion::Rotation {
        centre: Vector3::new(0.2, 0.0, 0.0),
        axis: Vector3::z(),
        angular_velocity: w,
        ramp: 0.05,
    }))
    .unwrap();
    let rest = sim.positions().to_vec();
    let tolerance = sim.options().projection.tolerance;
    for _ in 0..100 {
        let stats = sim.step().unwrap();
        assert!(stats.projection.violation <= tolerance, "{stats:?}");
    }
    // After 0.1 s: angle ω (t − ramp/2) = 0.15 rad.
    let angle: f64 = w * (0.1 - 0.025);
    let x = sim.positions();
    for &p in &pins {
        let r = rest[p] - Vector3::new(0.2, 0.0, 0.0);
        let expected = Vector3::new(
            0.2 + r.x * angle.cos() - r.y * angle.sin(),
            r.x * angle.sin() + r.y * angle.cos(),
            0.0,
        );
        assert!((x[p] - expected).norm() < 1e-12, "{p}: {}", x[p]);
    }
    // The far corner has turned too (its azimuth about the centre grew).
    let far = rest.len() - 1;
    let before = (rest[far].y).atan2(rest[far].x - 0.2);
    let after = (x[far].y).atan2(x[far].x - 0.2);
    assert!(after - before > 0.05, "{before} → {after}");
}

#[test]
fn pin_groups_follow_their_own_motions_and_ungrouped_pins_stay() {
    // A 4 × 4 sheet without gravity: the edge y = 0 is pinned in no group
    // and stays; the two far corners are each a group, one rising and one
    // sinking (a twist, which needs no stretching).
    let cells = 4;
    let mesh = sheet(0.4, cells, 0.0, 1);
    let held: Vec<usize> = (0..=cells).collect();
    let (left, right) = ((cells + 1) * cells, (cells + 1) * (cells + 1) - 1);
    let mut pins = held.clone();
    pins.extend([left, right]);
    let mut sim = simulation(&mesh, &pins, Vector3::zeros());
    let rest = sim.positions().to_vec();
    let speed = 0.1;
    let motion = |v: f64| PinMotion::Translation {
        velocity: Vector3::new(0.0, 0.0, v),
        ramp: 0.0,
    };
    sim.set_pin_motions(vec![
        (vec![left], motion(speed)),
        (vec![right], motion(-speed)),
    ])
    .unwrap();
    let tolerance = sim.options().projection.tolerance;
    for _ in 0..50 {
        let stats = sim.step().unwrap();
        assert!(stats.projection.violation <= tolerance, "{stats:?}");
    }
    // After 50 steps of 1 ms at full speed: 5 mm each way.
    let x = sim.positions();
    let shift = Vector3::new(0.0, 0.0, speed * 0.05);
    assert!(
        (x[left] - (rest[left] + shift)).norm() < 1e-12,
        "{}",
        x[left]
    );
    assert!(
        (x[right] - (rest[right] - shift)).norm() < 1e-12,
        "{}",
        x[right]
    );
    for &p in &held {
        assert_eq!(x[p], rest[p], "pinned sample {p} moved");
    }
}

#[test]
fn pin_groups_of_free_repeated_or_unknown_samples_are_named_errors() {
    let mesh = sheet(0.4, 4, 0.0, 1);
    let mut sim = simulation(&mesh, &[0, 1], Vector3::zeros());
    let still = PinMotion::Translation {
        velocity: Vector3::zeros(),
        ramp: 0.0,
    };
    let err = sim.set_pin_motions(vec![(vec![0, 2], still)]).unwrap_err();
    assert!(
        matches!(err, IsometryError::PinGroup { group: 0, sample: 2, reason } if reason.contains("not pinned")),
        "{err}"
    );
    let err = sim
        .set_pin_motions(vec![(vec![0], still), (vec![1, 0], still)])
        .unwrap_err();
    assert!(
        matches!(
            err,
            IsometryError::PinGroup {
                group: 1,
                sample: 0,
                ..
            }
        ),
        "{err}"
    );
    let err = sim.set_pin_motions(vec![(vec![1, 1], still)]).unwrap_err();
    assert!(
        matches!(err, IsometryError::PinGroup { group: 0, sample: 1, reason } if reason.contains("twice")),
        "{err}"
    );
    let err = sim.set_pin_motions(vec![(vec![99], still)]).unwrap_err();
    assert!(
        matches!(err, IsometryError::SampleOutOfRange { index: 99, .. }),
        "{err}"
    );
}

#[test]
fn a_moving_plate_pushes_the_sheet() {
    // A free flat sheet at z = 0 and a plate (half-space z < −0.01) rising at
    // 0.5 m/s, no gravity: after 0.1 s the plate is at z = 0.04 and the
    // sheet rides on it, within the contact tolerance (0.01 × 0.1 deep) and
    // not launched ahead of it (inelastic contact).
    let mesh = sheet(0.4, 4, 0.2, 2);
    let mut sim = simulation(&mesh, &[], Vector3::zeros());
    let plate = Obstacle::plane(Vector3::new(0.0, 0.0, -0.01), Vector3::z()).unwrap();
    sim.set_obstacles(vec![Box::new(plate.clone())], 0.1)
        .unwrap();
    sim.set_obstacle_velocities(vec![Vector3::new(0.0, 0.0, 0.5)])
        .unwrap();
    for _ in 0..100 {
        sim.step().unwrap();
    }
    let offset = sim.obstacle_offsets()[0];
    assert!((offset.z - 0.05).abs() < 1e-12, "{offset}");
    let moved = plate.translated(offset);
    for p in sim.positions() {
        let d = moved.distance(p);
        assert!((-1e-3..1e-3).contains(&d), "{p}: {d}");
    }
}

#[test]
fn bad_motions_are_named_errors() {
    let mesh = sheet(0.4, 4, 0.0, 1);
    let mut sim = simulation(&mesh, &[0], Vector3::zeros());
    let err = sim
        .set_pin_motion(Some(PinMotion::Rotation {
            centre: Vector3::zeros(),
            axis: Vector3::zeros(),
            angular_velocity: 1.0,
            ramp: 0.0,
        }))
        .unwrap_err();
    assert!(
        matches!(err, IsometryError::InvalidParameter { name, .. } if name == "pin rotation axis length"),
        "{err}"
    );
    let err = sim
        .set_pin_motion(Some(PinMotion::Translation {
            velocity: Vector3::x(),
            ramp: -1.0,
        }))
        .unwrap_err();
    assert!(
        matches!(err, IsometryError::InvalidParameter { .. }),
        "{err}"
    );
    let err = sim.set_obstacle_velocities(vec![Vector3::x()]).unwrap_err();
    assert!(
        matches!(
            err,
            IsometryError::Length {
                name: "obstacle velocities",
                len: 1,
                expected: 0
            }
        ),
        "{err}"
    );
}

#[test]
fn calibrated_plane_fit_makes_a_curved_rest_state_isometric() {
    // A coarse tube: the plain plane fit leaves a strain of order (h/R)²
    // at the rim samples, whose neighbourhoods are one-sided; calibrated
    // coordinates satisfy eq. 3.2 to round-off.
    let tube = cylinder(0.25, 0.5, 12, 4).unwrap();
    let samples = Samples::from_mesh(&tube, NeighbourhoodRule::MeshRing(2), 0.2).unwrap();
    let rest = samples.rest_positions();
    let plain = IsometryConstraints::new(samples.rest_coordinates(), samples.masses()).unwrap();
    let (before, _) = max_violation(&plain, rest);
    assert!(before > 1e-3, "{before}");
    let fitted = plane_fit(rest, samples.neighbourhoods()).coordinates;
    let coordinates = calibrated(&fitted, samples.masses(), rest).unwrap();
    let exact = IsometryConstraints::new(&coordinates, samples.masses()).unwrap();
    let (after, _) = max_violation(&exact, rest);
    assert!(after < 1e-12, "{after}");
    // On a flat sheet it changes nothing.
    let flat = sheet(0.4, 4, 0.3, 3);
    let (s, _) = mls(&flat, 2);
    let c = calibrated(s.rest_coordinates(), s.masses(), s.rest_positions()).unwrap();
    for (a, b) in c
        .all_coordinates()
        .iter()
        .zip(s.rest_coordinates().all_coordinates())
    {
        assert!((a - b).norm() < 1e-12 * b.norm().max(1e-3), "{a} vs {b}");
    }
}

#[test]
fn boundary_samples_can_take_a_wider_ring() {
    // 1-rings inside, 2-rings on the boundary: each sample's neighbourhood
    // is the k-ring of its kind, and a point cloud has no rings at all.
    let mesh = generators::grid(1.0, 1.0, 6, 6, generators::DiagonalPattern::Alternating).unwrap();
    let rule = NeighbourhoodRule::MeshRingBoundary {
        interior: 1,
        boundary: 2,
    };
    let mixed = Samples::from_mesh(&mesh, rule, 0.2).unwrap();
    let ring = |k| Samples::from_mesh(&mesh, NeighbourhoodRule::MeshRing(k), 0.2).unwrap();
    let (one, two) = (ring(1), ring(2));
    let on_boundary = mesh.topology().boundary_vertices();
    assert_eq!(on_boundary.iter().filter(|&&b| b).count(), 24);
    for (i, &b) in on_boundary.iter().enumerate() {
        let expected = if b { &two } else { &one };
        assert_eq!(
            mixed.neighbourhoods().neighbours(i),
            expected.neighbourhoods().neighbours(i),
            "sample {i}"
        );
    }
    assert!(matches!(
        Samples::from_point_cloud(mesh.positions(), rule, 1.0, 0.2),
        Err(IsometryError::InvalidParameter {
            name: "mesh ring",
            ..
        })
    ));
}
