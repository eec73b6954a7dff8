//! Time per step of the isometric sheet cases of
//! [`mls_isometry::benchmark`]: the locking square (thesis Fig. 3.1, 1681
//! samples) and the crushed cylinder (Fig. 3.3, 15000 samples), MLS
//! constraints on mesh rings, Δt = 10⁻³ s.
//!
//! `cargo bench -p mls-isometry --bench projection`; the mean Fast
//! Projections iterations and factorisations per step of the warm-up steps
//! are printed before each benchmark.

use criterion::{Criterion, criterion_group, criterion_main};
use mls_isometry::StepStats;
use mls_isometry::benchmark::{CylinderCrush, locking_square};

/// Runs `warmup` steps and prints their mean iterations per step.
fn warm_up(name: &str, warmup: usize, mut step: impl FnMut() -> StepStats) {
    let (mut iterations, mut factorisations) = (0, 0);
    for _ in 0..warmup {
        let stats = step().projection;
        iterations += stats.iterations;
        factorisations += stats.factorisations;
    }
    eprintln!(
        "{name}: {:.2} projection iterations, {:.2} factorisations per step (first {warmup} steps)",
        iterations as f64 / warmup as f64,
        factorisations as f64 / warmup as f64,
    );
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("isometry_step");
    group.sample_size(10);
    for tolerance in [1e-2, 1e-3] {
        let name = format!("locking_square_1681_tol_{tolerance:e}");
        let mut sim = locking_square(40, 2, tolerance).unwrap();
        warm_up(&name, 50, || sim.step().unwrap());
        group.bench_function(&name, |b| b.iter(|| sim.step().unwrap()));
    }
    for ring in [1, 2] {
        let name = format!("cylinder_crush_15000_ring_{ring}_tol_1e-3");
        let mut crush = CylinderCrush::new(120, 124, ring, 1e-3, 1.0).unwrap();
        warm_up(&name, 5, || crush.step().unwrap());
        group.bench_function(&name, |b| b.iter(|| crush.step().unwrap()));
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
