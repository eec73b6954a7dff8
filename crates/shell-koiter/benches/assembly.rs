//! Koiter energy assembly throughput: value + gradient + Hessian in one pass,
//! scattered into the sparse matrix, on 10k- and 100k-face meshes, one thread
//! and two threads; and one Newton iteration (assembly, numeric
//! factorisation, solve) on the 4921-vertex disk. The cases are
//! [`shell_koiter::benchmark`]'s, shared with `dreb bench shell`.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use geom_common::assembly::{Assembler, HessianPattern, PsdProjection};
use shell_koiter::benchmark::{NewtonIteration, bent_grid, newton_disk};

fn assembly(c: &mut Criterion) {
    let mut group = c.benchmark_group("koiter_value_gradient_hessian");
    group.sample_size(10);
    for faces in [10_000, 100_000] {
        let case = bent_grid(faces).unwrap();
        let pattern = HessianPattern::new(&case.energy, case.x.len());
        let mut values = pattern.new_values();
        let mut grad = vec![0.0; case.x.len()];
        let mut assembler = Assembler::new(pattern);
        group.throughput(Throughput::Elements(case.faces as u64));
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            group.bench_with_input(
                BenchmarkId::new(format!("{threads}_threads"), case.faces),
                &threads,
                |b, _| {
                    b.iter(|| {
                        pool.install(|| {
                            assembler.value_gradient_hessian_into(
                                &case.energy,
                                &case.x,
                                PsdProjection::None,
                                &mut grad,
                                &mut values,
                            )
                        })
                    })
                },
            );
        }
    }
    group.finish();
}

fn newton_iteration(c: &mut Criterion) {
    let case = newton_disk().unwrap();
    let mut iteration = NewtonIteration::new(&case).unwrap();
    let mut group = c.benchmark_group("koiter_newton_iteration");
    group.sample_size(10);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        group.bench_function(
            BenchmarkId::new(format!("{threads}_threads"), case.vertices),
            |b| b.iter(|| pool.install(|| iteration.run(&case).unwrap())),
        );
    }
    group.finish();
}

criterion_group!(benches, assembly, newton_iteration);
criterion_main!(benches);
