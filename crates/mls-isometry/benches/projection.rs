//! Time per step of the isometric sheet cases of
//! [`mls_isometry::benchmark`]: the locking square (thesis Fig. 3.1) with
//! 1681 and 15129 samples, MLS constraints on mesh rings, Δt = 10⁻³ s. (The
//! crushed cylinder fails at its first step at tolerance 10⁻³ and is only in
//! `dreb bench isometry`, which reports the error.)
//!
//! `cargo bench -p mls-isometry --bench projection`; the mean Fast
//! Projections iterations and factorisations per step of the warm-up steps
//! are printed before each benchmark.

use criterion::{Criterion, criterion_group, criterion_main};
use mls_isometry::StepStats;
use mls_isometry::benchmark::{Formulation, locking_square};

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
        let mut sim = locking_square(40, 2, tolerance, Formulation::THESIS).unwrap();
        warm_up(&name, 50, || sim.step().unwrap());
        group.bench_function(&name, |b| b.iter(|| sim.step().unwrap()));
    }
    // The 15129-sample square: its first ten steps need no projection.
    let name = "locking_square_15129_ring_1_tol_1e-3";
    let mut sim = locking_square(122, 1, 1e-3, Formulation::THESIS).unwrap();
    warm_up(name, 12, || sim.step().unwrap());
    group.bench_function(name, |b| b.iter(|| sim.step().unwrap()));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
