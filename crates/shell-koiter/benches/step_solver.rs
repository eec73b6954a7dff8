//! Time per implicit Euler step, Newton against L-BFGS, on a cantilever of
//! about 100k faces falling under gravity: a 1 m square (h = 1 mm,
//! E = 10⁶, ν = 0.3, ρ = 1000), its x = 0 edge pinned, Δt = 1 ms, each step
//! solved to 10⁻⁶ of its starting gradient norm. Steps follow each other
//! (the plate keeps falling), so consecutive samples see similar states.
//! The wall time and iteration count of the first step are printed (on a
//! loaded machine `-- --profile-time 1` runs just that and one more step).

use std::num::NonZeroUsize;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use shell_koiter::benchmark;
use shell_koiter::dynamics::{ShellOptions, ShellSimulation};
use shell_koiter::step_solver::StepSolver;

const FACES: usize = 100_000;

fn cantilever(solver: StepSolver) -> ShellSimulation {
    let options = ShellOptions {
        solver,
        ..ShellOptions::default()
    };
    benchmark::cantilever(FACES, options).unwrap()
}

fn solvers() -> [(&'static str, StepSolver); 2] {
    [
        ("newton", StepSolver::Newton),
        (
            "lbfgs",
            StepSolver::Lbfgs {
                memory: NonZeroUsize::new(10).unwrap(),
                max_iterations: 5_000,
            },
        ),
    ]
}

fn time_step(c: &mut Criterion) {
    let dt = 1e-3;
    let mut group = c.benchmark_group("shell_time_step_100k_faces");
    group.sample_size(10);
    for (name, solver) in solvers() {
        let mut sim = cantilever(solver);
        let clock = std::time::Instant::now();
        let first = sim.step(dt).unwrap();
        eprintln!(
            "{name}: first step {:.2} s, {} iterations, {} line-search halvings, ‖∇Φ‖ = {:.2e}",
            clock.elapsed().as_secs_f64(),
            first.newton.iterations,
            first.newton.line_search_steps,
            first.newton.gradient_norm
        );
        group.bench_function(BenchmarkId::new(name, sim.mesh().num_faces()), |b| {
            b.iter(|| sim.step(dt).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, time_step);
criterion_main!(benches);
