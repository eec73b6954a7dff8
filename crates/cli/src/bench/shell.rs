//! `dreb bench shell`: value + gradient + Hessian assembly throughput of the
//! Koiter energy on 10k- and 100k-face meshes, the time of one Newton
//! iteration (assembly, factorisation, solve) on the 4921-vertex disk, and
//! the time per implicit Euler step of the globe (the same disk growing into
//! a sphere, Δt = 10⁻⁴ s) with Newton factoring every iteration and reusing
//! the factor; each with one thread and with all threads. The cases are
//! [`shell_koiter::benchmark`]'s, the same as `cargo bench -p shell-koiter`.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use geom_common::assembly::{Assembler, HessianPattern, PsdProjection};
use geom_common::newton::NewtonSolve;
use serde::Serialize;
use shell_koiter::benchmark::{Globe, NewtonIteration, bent_grid, newton_disk};

/// Options of `dreb bench shell`.
#[derive(Debug, clap::Args)]
pub struct ShellBenchArgs {
    /// Timed repetitions of each measurement; the fastest is reported.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..))]
    repeats: u32,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// One assembly measurement.
#[derive(Debug, Serialize)]
struct Assembly {
    faces: usize,
    threads: usize,
    seconds: f64,
    faces_per_second: f64,
}

/// One Newton iteration measurement.
#[derive(Debug, Serialize)]
struct Iteration {
    vertices: usize,
    threads: usize,
    seconds: f64,
}

/// Globe time steps: the median over the timed steps (robust to the bursts
/// of other load a shared machine has).
#[derive(Debug, Serialize)]
struct GlobeSteps {
    /// "factor" or "reuse_factor".
    solve: &'static str,
    threads: usize,
    steps: usize,
    seconds_per_step: f64,
    newton_iterations: usize,
    factorisations: usize,
    cg_iterations: usize,
}

/// Untimed globe steps before the timed ones (the first steps from the flat
/// disk include the first factorisation).
const GLOBE_WARMUP_STEPS: usize = 5;
/// Timed globe steps.
const GLOBE_STEPS: usize = 20;

#[derive(Debug, Serialize)]
struct Report {
    /// Whether the binary was built with optimisations.
    optimized: bool,
    /// The 1-minute load average when the run started (other processes
    /// share the cores and slow every figure down).
    load_average: Option<f64>,
    assembly: Vec<Assembly>,
    newton_iteration: Vec<Iteration>,
    globe_step: Vec<GlobeSteps>,
}

/// Runs the measurements and prints them.
pub fn run(args: &ShellBenchArgs) -> Result<ExitCode> {
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut thread_counts = vec![1];
    if all > 1 {
        thread_counts.push(all);
    }
    let pools = thread_counts
        .iter()
        .map(|&n| rayon::ThreadPoolBuilder::new().num_threads(n).build())
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let mut report = Report {
        optimized: !cfg!(debug_assertions),
        load_average: super::load_average(),
        assembly: Vec::new(),
        newton_iteration: Vec::new(),
        globe_step: Vec::new(),
    };

    for faces in [10_000, 100_000] {
        let case = bent_grid(faces)?;
        let pattern = HessianPattern::new(&case.energy, case.x.len());
        let mut values = pattern.new_values();
        let mut grad = vec![0.0; case.x.len()];
        let mut assembler = Assembler::new(pattern);
        for (pool, &threads) in pools.iter().zip(&thread_counts) {
            let seconds = fastest(args.repeats, || {
                pool.install(|| {
                    assembler.value_gradient_hessian_into(
                        &case.energy,
                        &case.x,
                        PsdProjection::None,
                        &mut grad,
                        &mut values,
                    );
                });
                Ok(())
            })?;
            report.assembly.push(Assembly {
                faces: case.faces,
                threads,
                seconds,
                faces_per_second: case.faces as f64 / seconds,
            });
        }
    }

    let case = newton_disk()?;
    let mut iteration = NewtonIteration::new(&case)?;
    for (pool, &threads) in pools.iter().zip(&thread_counts) {
        let seconds = fastest(args.repeats, || {
            pool.install(|| iteration.run(&case))?;
            Ok(())
        })?;
        report.newton_iteration.push(Iteration {
            vertices: case.vertices,
            threads,
            seconds,
        });
    }

    for (name, solve) in [
        ("factor", NewtonSolve::Factor),
        ("reuse_factor", NewtonSolve::REUSE_FACTOR),
    ] {
        for (pool, &threads) in pools.iter().zip(&thread_counts) {
            let steps = pool.install(|| globe_steps(name, solve, threads))?;
            report.globe_step.push(steps);
        }
    }

    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report);
    }
    Ok(ExitCode::SUCCESS)
}

/// [`GLOBE_STEPS`] steps of a new globe after [`GLOBE_WARMUP_STEPS`].
fn globe_steps(name: &'static str, solve: NewtonSolve, threads: usize) -> Result<GlobeSteps> {
    let mut globe = Globe::new(solve)?;
    for _ in 0..GLOBE_WARMUP_STEPS {
        globe.step()?;
    }
    let (mut newton_iterations, mut factorisations, mut cg_iterations) = (0, 0, 0);
    let mut seconds = Vec::with_capacity(GLOBE_STEPS);
    for _ in 0..GLOBE_STEPS {
        let start = Instant::now();
        let r = globe.step()?.newton;
        seconds.push(start.elapsed().as_secs_f64());
        newton_iterations += r.iterations;
        factorisations += r.factorisations;
        cg_iterations += r.cg_iterations;
    }
    seconds.sort_by(f64::total_cmp);
    Ok(GlobeSteps {
        solve: name,
        threads,
        steps: GLOBE_STEPS,
        seconds_per_step: seconds[GLOBE_STEPS / 2],
        newton_iterations,
        factorisations,
        cg_iterations,
    })
}

/// The fastest of `repeats` timed calls, after one untimed warm-up call.
fn fastest(repeats: u32, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    f()?;
    let mut best = f64::INFINITY;
    for _ in 0..repeats {
        let start = Instant::now();
        f()?;
        best = best.min(start.elapsed().as_secs_f64());
    }
    Ok(best)
}

fn print_table(report: &Report) {
    super::print_header(report.optimized, report.load_average);
    println!("Koiter value + gradient + Hessian assembly (one pass, into the CSR matrix)");
    println!(
        "{:>8} {:>8} {:>12} {:>14}",
        "faces", "threads", "time [ms]", "faces/s"
    );
    for a in &report.assembly {
        println!(
            "{:>8} {:>8} {:>12.2} {:>14.0}",
            a.faces,
            a.threads,
            1e3 * a.seconds,
            a.faces_per_second
        );
    }
    println!("One Newton iteration (assembly + numeric factorisation + solve)");
    println!("{:>8} {:>8} {:>12}", "vertices", "threads", "time [ms]");
    for i in &report.newton_iteration {
        println!(
            "{:>8} {:>8} {:>12.2}",
            i.vertices,
            i.threads,
            1e3 * i.seconds
        );
    }
    println!(
        "Globe time step (4921 vertices, dt = 1e-4 s; median of {GLOBE_STEPS} steps after {GLOBE_WARMUP_STEPS}; \
         thesis Table 2.4: 0.5 s on one thread)"
    );
    println!(
        "{:>14} {:>8} {:>14} {:>8} {:>10} {:>8}",
        "solve", "threads", "time/step [ms]", "newton", "factorise", "cg"
    );
    for g in &report.globe_step {
        println!(
            "{:>14} {:>8} {:>14.1} {:>8} {:>10} {:>8}",
            g.solve,
            g.threads,
            1e3 * g.seconds_per_step,
            g.newton_iterations,
            g.factorisations,
            g.cg_iterations
        );
    }
}
