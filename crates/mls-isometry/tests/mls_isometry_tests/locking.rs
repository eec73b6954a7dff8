//! The locking square of thesis Fig. 3.1, small: a square sheet pinned at
//! two corners of one edge falls under gravity for 0.2 s, and relaxes with
//! damping to its hanging equilibrium.

use geom_common::laplacian::CotanLaplacian;
use mls_isometry::constraints::{ConstraintSet, max_violation};
use mls_isometry::{
    EdgeConstraints, IsometryForm, ProjectionOptions, QuadraticBending, Simulation, StepOptions,
    bending_modulus,
};

use super::*;

const SIZE: f64 = 0.5;
const TOLERANCE: f64 = 1e-2;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Mls,
    Edges,
    WarpWeft,
}

#[derive(Debug)]
struct Outcome {
    /// Height of the free edge's midpoint below the pins.
    drop: f64,
    /// Height of the free edge's midpoint below its two corners.
    edge_sag: f64,
    /// Height of the pinned edge's midpoint below the pins.
    sag: f64,
    /// Largest principal strain of the MLS fit (2-ring) at the end.
    strain: f64,
    mean_iterations: f64,
}

fn run(cells: usize, jitter: f64, kind: Kind, steps: usize) -> Outcome {
    run_damped(cells, jitter, kind, steps, None)
}

fn run_damped(
    cells: usize,
    jitter: f64,
    kind: Kind,
    steps: usize,
    damping_time: Option<f64>,
) -> Outcome {
    let form = IsometryForm::TraceDeterminant;
    run_with(
        cells,
        jitter,
        kind,
        steps,
        damping_time,
        form,
        Default::default(),
    )
}

fn run_with(
    cells: usize,
    jitter: f64,
    kind: Kind,
    steps: usize,
    damping_time: Option<f64>,
    form: IsometryForm,
    projection: ProjectionOptions,
) -> Outcome {
    let mesh = sheet(SIZE, cells, jitter, 21);
    let (samples, mls_constraints) = mls(&mesh, 2);
    let constraints: Box<dyn ConstraintSet> = match kind {
        Kind::Mls => Box::new(mls_constraints.clone().with_form(form)),
        Kind::Edges => Box::new(EdgeConstraints::from_mesh(&mesh).unwrap()),
        Kind::WarpWeft => {
            Box::new(EdgeConstraints::warp_weft(mesh.positions(), cells, cells).unwrap())
        }
    };
    let k = bending_modulus(1e6, 1e-3, 0.3);
    let bending = QuadraticBending::new(k, &CotanLaplacian::new(&mesh), samples.areas()).unwrap();
    let options = StepOptions {
        projection: ProjectionOptions {
            tolerance: TOLERANCE,
            ..projection
        },
        damping_time,
        ..Default::default()
    };
    let mut sim = Simulation::new(
        samples.rest_positions().to_vec(),
        samples.masses().to_vec(),
        constraints,
        Some(bending),
        &[0, cells],
        options,
    )
    .unwrap();
    let mut iterations = 0;
    for _ in 0..steps {
        iterations += sim.step().unwrap().projection.iterations;
    }
    let x = sim.positions();
    let mid = |j: usize| {
        let row = j * (cells + 1);
        0.5 * (x[row + cells / 2].z + x[row + cells.div_ceil(2)].z)
    };
    let last = cells * (cells + 1);
    Outcome {
        drop: -mid(cells),
        edge_sag: 0.5 * (x[last].z + x[last + cells].z) - mid(cells),
        sag: -mid(0),
        strain: max_violation(&mls_constraints, x).0,
        mean_iterations: iterations as f64 / steps as f64,
    }
}

#[test]
fn mls_agrees_across_samplings_where_edge_baselines_strain() {
    let regular = run(10, 0.0, Kind::Mls, 200);
    let jittered = run(10, 0.3, Kind::Mls, 200);
    let warp_weft = run(10, 0.0, Kind::WarpWeft, 200);
    let edges = run(10, 0.3, Kind::Edges, 200);
    // MLS: the free edge falls by the same amount on both samplings (5 %),
    // the constraints hold to the tolerance, in ≤ 3 iterations per step.
    assert!(
        (regular.drop / jittered.drop - 1.0).abs() < 0.05,
        "{regular:?} {jittered:?}"
    );
    for o in [&regular, &jittered] {
        assert!(o.strain <= TOLERANCE, "{o:?}");
        assert!(o.mean_iterations <= 3.0, "{o:?}");
    }
    // Warp/weft edges leave the diagonals free: the sheet shears (MLS strain
    // far above the tolerance) and the pinned edge sags far more.
    assert!(warp_weft.strain > 5.0 * TOLERANCE, "{warp_weft:?}");
    assert!(
        warp_weft.sag > 3.0 * regular.sag.abs().max(jittered.sag.abs()),
        "{warp_weft:?} {regular:?}"
    );
    // Per-edge constraints on the irregular mesh hold their own tolerance
    // only by distorting the neighbourhoods: MLS strain ≫ tolerance.
    assert!(edges.strain > 10.0 * TOLERANCE, "{edges:?}");
    // The deviator pair with the velocity projection agrees across the
    // samplings too (5 %; measured 0.265 / 0.274 m), holds the tolerance,
    // and falls as far as the pair of eq. 3.2 (within 10 %).
    let projected = |jitter| {
        let form = IsometryForm::TraceDeviator;
        let projection = ProjectionOptions {
            velocity_projection: true,
            ..Default::default()
        };
        run_with(10, jitter, Kind::Mls, 200, None, form, projection)
    };
    let (p_regular, p_jittered) = (projected(0.0), projected(0.3));
    assert!(
        (p_regular.drop / p_jittered.drop - 1.0).abs() < 0.05,
        "{p_regular:?} {p_jittered:?}"
    );
    for o in [&p_regular, &p_jittered] {
        assert!(o.strain <= TOLERANCE, "{o:?}");
    }
    assert!(
        (p_regular.drop / regular.drop - 1.0).abs() < 0.1,
        "{p_regular:?} {regular:?}"
    );
}

#[test]
fn geometric_stiffness_keeps_the_motion_and_the_agreement_across_samplings() {
    // With the geometric stiffness (and the stationarity residual) the MLS
    // sheet falls as with Fast Projections alone (within 5 %; measured
    // 0.277 / 0.277 m against 0.267 / 0.270 m), the two samplings agree
    // (within 5 %), and each step holds the tolerance in ≤ 3 iterations on
    // average (measured 1.19 / 1.27).
    let stiff = |jitter| {
        let projection = ProjectionOptions {
            geometric_stiffness: true,
            ..Default::default()
        };
        let form = IsometryForm::TraceDeterminant;
        run_with(10, jitter, Kind::Mls, 200, None, form, projection)
    };
    let (regular, jittered) = (stiff(0.0), stiff(0.3));
    let plain = run(10, 0.0, Kind::Mls, 200);
    assert!(
        (regular.drop / jittered.drop - 1.0).abs() < 0.05,
        "{regular:?} {jittered:?}"
    );
    assert!(
        (regular.drop / plain.drop - 1.0).abs() < 0.05,
        "{regular:?} {plain:?}"
    );
    for o in [&regular, &jittered] {
        assert!(o.strain <= TOLERANCE, "{o:?}");
        assert!(o.mean_iterations <= 3.0, "{o:?}");
    }
}

#[test]
fn relaxed_sheet_hangs_flat_below_its_pinned_edge_for_every_sampling() {
    // With damping the sheet comes to rest (τ = 0.09 s ≈ 1/(2ω) for the
    // compound pendulum ω² = 3g/(2 SIZE); 1.2 s, 8 × 8 cells). The pins are one edge
    // length apart, so the equilibrium is the flat sheet hanging vertically
    // from its straight pinned edge: the free edge's midpoint SIZE below the
    // pins (to 2 %: the tolerance lets the sheet stretch by 1 %), the free
    // edge straight (sag below its corners under 1 % of SIZE), on the regular
    // and the jittered sampling alike (2 % apart). A hinge about the pinned
    // edge is an isometry of every mesh, so per-edge constraints on the
    // jittered mesh reach the same state: this geometry does not show
    // locking at rest.
    let tau = Some(0.09);
    let regular = run_damped(8, 0.0, Kind::Mls, 1200, tau);
    let jittered = run_damped(8, 0.3, Kind::Mls, 1200, tau);
    let edges = run_damped(8, 0.3, Kind::Edges, 1200, tau);
    for o in [&regular, &jittered, &edges] {
        assert!((o.drop / SIZE - 1.0).abs() < 0.02, "{o:?}");
        assert!(o.edge_sag.abs() < 0.01 * SIZE, "{o:?}");
    }
    assert!(
        (regular.drop / jittered.drop - 1.0).abs() < 0.02,
        "{regular:?} {jittered:?}"
    );
    // Undamped, the same 1.2 s ends mid-swing, far from the hanging state.
    let swinging = run(8, 0.0, Kind::Mls, 1200);
    assert!((swinging.drop / SIZE - 1.0).abs() > 0.1, "{swinging:?}");
}

/// Kinetic + gravitational + bending energy of the sheet (0 at the flat
/// start at rest).
fn total_energy(sim: &Simulation, gravity: Vector3<f64>) -> f64 {
    let kinetic: f64 = sim
        .velocities()
        .iter()
        .zip(sim.masses())
        .map(|(v, m)| 0.5 * m * v.norm_squared())
        .sum();
    let potential: f64 = sim
        .positions()
        .iter()
        .zip(sim.masses())
        .map(|(x, m)| -m * gravity.dot(x))
        .sum();
    kinetic + potential + sim.bending_energy()
}

/// Total energy every 0.1 s of the damped regular 8 × 8 square (τ = 0.09 s)
/// hanging from two adjacent corners, over `steps` steps.
fn energy_history(form: IsometryForm, projection: ProjectionOptions, steps: usize) -> Vec<f64> {
    let cells = 8;
    let mesh = sheet(SIZE, cells, 0.0, 21);
    let (samples, constraints) = mls(&mesh, 2);
    let constraints = constraints.with_form(form);
    let k = bending_modulus(1e6, 1e-3, 0.3);
    let bending = QuadraticBending::new(k, &CotanLaplacian::new(&mesh), samples.areas()).unwrap();
    let options = StepOptions {
        projection,
        damping_time: Some(0.09),
        ..Default::default()
    };
    let gravity = options.gravity;
    let mut sim = Simulation::new(
        samples.rest_positions().to_vec(),
        samples.masses().to_vec(),
        Box::new(constraints),
        Some(bending),
        &[0, cells],
        options,
    )
    .unwrap();
    let mut history = Vec::new();
    for s in 1..=steps {
        sim.step().unwrap();
        if s % 100 == 0 {
            history.push(total_energy(&sim, gravity));
        }
    }
    history
}

#[test]
fn velocity_projection_stops_fast_projections_from_adding_energy() {
    // The damped 8 × 8 square (τ = 0.09 s) hanging from two adjacent corners
    // can only lose energy: it starts flat at rest (total 0) and hangs at
    // −0.123 J. With the deviator pair and Fast Projections alone it gains
    // energy (+0.19 to +0.36 J at 0.1 s intervals over 1 s, measured): each
    // projection corrects the residual the last one left inside the
    // tolerance band, and `v = (x − xₙ)/Δt` turns that into velocity. With
    // the velocity projection the energy stays below +0.05 J (measured at
    // most +0.03 J) and ends below −0.08 J (measured −0.104 J at 1 s).
    let history = |velocity_projection| {
        let projection = ProjectionOptions {
            tolerance: TOLERANCE,
            velocity_projection,
            ..Default::default()
        };
        energy_history(IsometryForm::TraceDeviator, projection, 1000)
    };
    let plain = history(false);
    let projected = history(true);
    let max = |h: &[f64]| h.iter().copied().fold(f64::MIN, f64::max);
    assert!(max(&plain) > 0.1, "{plain:?}");
    assert!(max(&projected) < 0.05, "{projected:?}");
    assert!(projected[projected.len() - 1] < -0.08, "{projected:?}");
}
