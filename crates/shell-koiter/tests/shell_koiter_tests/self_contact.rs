//! Self-contact of the shell: a strip folded into a hairpin whose upper leg
//! falls onto its pinned lower leg. Without contact the leg falls through;
//! with it the leg lands and every edge stays clear of every face.

use geom_common::contact::edge_face_crossings;
use geom_common::generators::{self, DiagonalPattern};
use geom_common::testing::{check_energy_gradient, check_energy_hessian, with_threads};
use nalgebra::Vector3;
use shell_koiter::dynamics::{ShellOptions, ShellSimulation};
use shell_koiter::self_contact::SelfContactOptions;
use shell_koiter::{KoiterShell, MidEdgeNormals, ShellError, ShellRestState, StVK};

/// Legs 0.1 m long, a half-turn of radius 1 cm between them.
const LEG: f64 = 0.1;
const RADIUS: f64 = 0.01;

/// A 5 cm wide strip (24 × 4 cells) bent into a hairpin: the lower leg on
/// z = 0 (pinned), the half-turn, the upper leg at z = 2 cm. The rest state
/// is the bent strip itself (h = 1 mm, E = 10⁴ Pa), so only gravity moves
/// it.
fn hairpin(self_contact: Option<SelfContactOptions>) -> ShellSimulation {
    let length = 2.0 * LEG + std::f64::consts::PI * RADIUS;
    let flat = generators::grid(length, 0.05, 24, 4, DiagonalPattern::Alternating).unwrap();
    let bent: Vec<Vector3<f64>> = flat
        .positions()
        .iter()
        .map(|p| {
            let u = p.x;
            if u <= LEG {
                Vector3::new(u, p.y, 0.0)
            } else if u <= LEG + std::f64::consts::PI * RADIUS {
                let phi = (u - LEG) / RADIUS;
                Vector3::new(LEG + RADIUS * phi.sin(), p.y, RADIUS * (1.0 - phi.cos()))
            } else {
                Vector3::new(
                    LEG - (u - LEG - std::f64::consts::PI * RADIUS),
                    p.y,
                    2.0 * RADIUS,
                )
            }
        })
        .collect();
    let mut mesh = flat.clone();
    mesh.set_positions(bent).unwrap();
    let rest = ShellRestState::from_rest_mesh(
        &mesh,
        MidEdgeNormals::AreaWeighted,
        1e-3,
        StVK::new(1e4, 0.3),
    )
    .unwrap();
    let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
    let pinned: Vec<usize> = (0..mesh.num_vertices())
        .filter(|&v| flat.positions()[v].x <= LEG + 1e-9)
        .collect();
    let options = ShellOptions {
        gravity: Vector3::new(0.0, 0.0, -9.81),
        damping_time: 1e-2,
        self_contact,
        max_step_halvings: 4,
        ..ShellOptions::default()
    };
    let initial = mesh.flat_positions();
    ShellSimulation::try_new(mesh, energy, initial, &pinned, options).unwrap()
}

fn contact() -> SelfContactOptions {
    SelfContactOptions {
        distance: 2e-3,
        stiffness: 1e-4,
    }
}

fn crossings(sim: &ShellSimulation) -> usize {
    let mesh = sim.mesh();
    edge_face_crossings(mesh.faces(), mesh.topology().edges(), sim.positions()).len()
}

/// The lowest point of the upper leg (its rest vertices 2 cm or more from
/// the half-turn).
fn upper_leg_bottom(sim: &ShellSimulation) -> f64 {
    sim.mesh()
        .positions()
        .iter()
        .zip(sim.positions().chunks_exact(3))
        .filter(|(rest, _)| rest.z > 1.5 * RADIUS && rest.x < LEG - 0.02)
        .map(|(_, x)| x[2])
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_falling_leg_passes_through_without_contact_and_lands_with_it() {
    let mut free = hairpin(None);
    for _ in 0..90 {
        free.step(1e-3).unwrap();
    }
    // Free fall over 0.09 s would be 4 cm; the leg starts 2 cm up.
    assert!(
        upper_leg_bottom(&free) < -0.005,
        "without contact the leg falls through the pinned one: lowest z {}",
        upper_leg_bottom(&free)
    );
    assert!(crossings(&free) > 0);
    let mut held = hairpin(Some(contact()));
    for _ in 0..150 {
        held.step(1e-3).unwrap();
    }
    let bottom = upper_leg_bottom(&held);
    assert!(
        bottom > 0.0 && bottom < 0.01,
        "with contact it lands on it: lowest z {bottom}"
    );
    assert_eq!(crossings(&held), 0);
    let c = held.self_contact().unwrap();
    assert!(
        c.active_pairs(held.positions()) > 10,
        "the leg rests on contacts"
    );
    let (_, closest) = c.closest_pair(held.positions()).unwrap();
    assert!(closest > 0.0 && closest < 2e-3);
    // The incremental potential with its contact elements, in contact.
    let pattern = held.hessian_pattern().clone();
    let x = held.dofs().to_vec();
    let phi = held.incremental_potential(1e-3).unwrap();
    check_energy_gradient(&phi, &pattern, &x, 31).assert_ok(1e-6);
    // Hundreds of pairs in contact: the squared distance is only C¹ where the
    // closest features change, and the mollifier's curvature jumps at
    // sin²θ = 10⁻³, so some pair may sit on a switch within the differences'
    // reach (measured 7.6e-6 relative); the element checks in geom-common
    // test the smooth pieces to 1e-6.
    check_energy_hessian(&phi, &pattern, &x, 32).assert_ok(1e-4);
}

#[test]
fn contact_steps_do_not_depend_on_the_thread_count() {
    let run = |threads| {
        with_threads(threads, || {
            let mut sim = hairpin(Some(contact()));
            for _ in 0..80 {
                sim.step(1e-3).unwrap();
            }
            sim.positions().to_vec()
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn bad_contact_settings_and_touching_starts_are_named_errors() {
    for (distance, stiffness, name) in [
        (0.0, 1.0, "self_contact.distance"),
        (f64::NAN, 1.0, "self_contact.distance"),
        (1e-3, -1.0, "self_contact.stiffness"),
    ] {
        let options = SelfContactOptions {
            distance,
            stiffness,
        };
        match options.validated() {
            Err(ShellError::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
            other => panic!("expected InvalidParameter for {name}, got {other:?}"),
        }
    }
    // Two triangles of one mesh, the second's vertex 3 on the first's face.
    let mesh = geom_common::TriMesh::try_new(
        vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.2, 0.2, 0.0),
            Vector3::new(0.2, 0.2, 1.0),
            Vector3::new(0.9, 0.9, 1.0),
        ],
        vec![[0, 1, 2], [3, 4, 5]],
    )
    .unwrap();
    let rest = ShellRestState::from_rest_mesh(
        &mesh,
        MidEdgeNormals::AreaWeighted,
        1e-3,
        StVK::new(1e6, 0.3),
    )
    .unwrap();
    let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
    let options = ShellOptions {
        self_contact: Some(contact()),
        ..ShellOptions::default()
    };
    let initial = mesh.flat_positions();
    match ShellSimulation::try_new(mesh, energy, initial, &[], options) {
        Err(ShellError::SelfContactAtStart {
            vertices, distance, ..
        }) => {
            assert_eq!(vertices, [3, 0, 1, 2]);
            assert_eq!(distance, 0.0);
        }
        other => panic!("expected SelfContactAtStart, got {:?}", other.map(|_| ())),
    }
}

#[test]
fn default_contact_settings_follow_the_rest_state() {
    let mesh = generators::grid(1.0, 1.0, 10, 10, DiagonalPattern::Fixed).unwrap();
    let rest = ShellRestState::from_rest_mesh(
        &mesh,
        MidEdgeNormals::AreaWeighted,
        0.5,
        StVK::new(1.2e4, 0.5),
    )
    .unwrap();
    let d = SelfContactOptions::defaults_for(&rest);
    // A quarter of the 0.1 m edges (the thickness is larger), and
    // D = E h³ / (12 (1 − ν²)).
    assert!((d.distance - 0.025).abs() < 1e-15);
    assert!((d.stiffness - 1.2e4 * 0.125 / (12.0 * 0.75)).abs() < 1e-9);
}
