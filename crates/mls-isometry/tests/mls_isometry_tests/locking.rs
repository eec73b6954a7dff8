//! The locking square of thesis Fig. 3.1, small and short: a square sheet
//! pinned at two corners of one edge falls under gravity for 0.2 s.

use geom_common::laplacian::CotanLaplacian;
use mls_isometry::constraints::{ConstraintSet, max_violation};
use mls_isometry::{
    EdgeConstraints, ProjectionOptions, QuadraticBending, Simulation, StepOptions, bending_modulus,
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
    /// Height of the pinned edge's midpoint below the pins.
    sag: f64,
    /// Largest principal strain of the MLS fit (2-ring) at the end.
    strain: f64,
    mean_iterations: f64,
}

fn run(cells: usize, jitter: f64, kind: Kind, steps: usize) -> Outcome {
    let mesh = sheet(SIZE, cells, jitter, 21);
    let (samples, mls_constraints) = mls(&mesh, 2);
    let constraints: Box<dyn ConstraintSet> = match kind {
        Kind::Mls => Box::new(mls_constraints.clone()),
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
            ..Default::default()
        },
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
    Outcome {
        drop: -mid(cells),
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
}
