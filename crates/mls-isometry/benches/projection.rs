//! Time per step of the locking square (thesis Fig. 3.1): a sheet pinned at
//! two corners under gravity, Δt = 10⁻³ s, MLS constraints on mesh 2-rings.
//!
//! `cargo bench -p mls-isometry --bench projection`; the mean Fast
//! Projections iterations per step are printed before each benchmark.

use criterion::{Criterion, criterion_group, criterion_main};
use geom_common::generators::{DiagonalPattern, grid, jitter_interior};
use geom_common::laplacian::CotanLaplacian;
use mls_isometry::{
    IsometryConstraints, NeighbourhoodRule, ProjectionOptions, QuadraticBending, Samples,
    Simulation, StepOptions, bending_modulus,
};

fn locking_square(cells: usize, tolerance: f64) -> Simulation {
    let mesh = grid(1.0, 1.0, cells, cells, DiagonalPattern::Alternating).unwrap();
    let mesh = jitter_interior(&mesh, 0.3, 1).unwrap();
    let samples = Samples::from_mesh(&mesh, NeighbourhoodRule::MeshRing(2), 0.2).unwrap();
    let constraints =
        IsometryConstraints::new(samples.rest_coordinates(), samples.masses()).unwrap();
    let bending = QuadraticBending::new(
        bending_modulus(1e6, 1e-3, 0.3),
        &CotanLaplacian::new(&mesh),
        samples.areas(),
    )
    .unwrap();
    Simulation::new(
        samples.rest_positions().to_vec(),
        samples.masses().to_vec(),
        Box::new(constraints),
        Some(bending),
        &[0, cells],
        StepOptions {
            projection: ProjectionOptions {
                tolerance,
                ..Default::default()
            },
            ..Default::default()
        },
    )
    .unwrap()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("locking_square_step");
    group.sample_size(10);
    for (cells, tolerance, warmup) in [(40, 1e-2, 50), (122, 1e-2, 5)] {
        let mut sim = locking_square(cells, tolerance);
        let mut iterations = 0;
        for _ in 0..warmup {
            iterations += sim.step().unwrap().projection.iterations;
        }
        eprintln!(
            "{} samples, tol {tolerance:e}: {:.2} projection iterations per step (first {warmup} steps)",
            (cells + 1) * (cells + 1),
            iterations as f64 / warmup as f64
        );
        group.bench_function(
            format!("{}_samples_tol_{tolerance:e}", (cells + 1) * (cells + 1)),
            |b| b.iter(|| sim.step().unwrap()),
        );
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
