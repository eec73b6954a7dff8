//! Benchmarks of the data-side kernels: the eq. 4.14 warp of render samples,
//! the air-stream forces and SDF-grid evaluation, on the default bar.

use criterion::{Criterion, criterion_group, criterion_main};
use geom_common::sdf::{Obstacle, SdfGrid, SignedDistance};
use nalgebra::Vector3;
use std::hint::black_box;
use veo_quasistatic::bar::{Bar, add_noise};
use veo_quasistatic::warp::Warp;

fn benches(c: &mut Criterion) {
    let bar = Bar::new(0).expect("default bar");
    let deformed: Vec<Vector3<f64>> = bar
        .positions
        .iter()
        .map(|p| p + Vector3::new(0.0, 0.0, 2.0 * p.x * p.x))
        .collect();
    // Render samples: the deformed cloud with 1 mm noise, 23k points.
    let samples = add_noise(&deformed, 1e-3, 1).expect("noise");
    let warp = Warp::new(&bar.positions, &deformed).expect("warp");
    c.bench_function("warp_all 23k samples, 23k points, K = 5", |b| {
        b.iter(|| black_box(warp.warp_all(black_box(&samples))))
    });

    let cases = bar.load_cases().expect("load cases");
    c.bench_function("air-stream forces on the bar (23k points)", |b| {
        b.iter(|| black_box(bar.forces(black_box(&cases[10])).expect("forces")))
    });

    let sphere = Obstacle::sphere(Vector3::new(0.1, 0.0, 0.0), 0.05).expect("sphere");
    let grid = SdfGrid::from_fn(
        Vector3::new(0.0, -0.1, -0.1),
        Vector3::repeat(0.0025),
        [81, 81, 81],
        |p| sphere.distance(p),
    )
    .expect("grid");
    c.bench_function("SDF grid (φ, ∇φ, ∇²φ) at 23k points", |b| {
        b.iter(|| {
            let mut sum = 0.0;
            for p in &deformed {
                let (d, g, h) = grid.evaluate(black_box(p));
                sum += d + g.x + h[(0, 1)];
            }
            black_box(sum)
        })
    });
}

criterion_group!(veo_data, benches);
criterion_main!(veo_data);
