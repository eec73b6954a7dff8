//! What self-contact costs where nothing touches: an implicit Euler step of
//! the falling cantilever (`shell_koiter::benchmark::cantilever`, 10k
//! faces, Δt = 1 ms) without and with self-contact (d̂ = 1 mm,
//! κ = 10⁻⁴ J), which adds two broad phases and a CCD bound per solve. Also
//! the broad phase alone on the flat 100k-face plate.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use geom_common::contact::candidate_pairs;
use shell_koiter::benchmark;
use shell_koiter::dynamics::ShellOptions;
use shell_koiter::self_contact::SelfContactOptions;

fn time_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("shell_time_step_self_contact");
    group.sample_size(10);
    for (name, self_contact) in [
        ("without", None),
        (
            "with",
            Some(SelfContactOptions {
                distance: 1e-3,
                stiffness: 1e-4,
            }),
        ),
    ] {
        let options = ShellOptions {
            self_contact,
            ..ShellOptions::default()
        };
        let mut sim = benchmark::cantilever(10_000, options).unwrap();
        sim.step(1e-3).unwrap();
        group.bench_function(BenchmarkId::new(name, sim.mesh().num_faces()), |b| {
            b.iter(|| sim.step(1e-3).unwrap())
        });
    }
    group.finish();
}

fn broad_phase(c: &mut Criterion) {
    let sim = benchmark::cantilever(100_000, ShellOptions::default()).unwrap();
    let mesh = sim.mesh();
    let x = sim.positions().to_vec();
    let mut group = c.benchmark_group("contact_broad_phase");
    group.sample_size(10);
    group.bench_function(BenchmarkId::new("flat_plate", mesh.num_faces()), |b| {
        b.iter(|| candidate_pairs(mesh.faces(), mesh.topology().edges(), &x, &x, 1e-3))
    });
    group.finish();
}

criterion_group!(benches, time_step, broad_phase);
criterion_main!(benches);
