//! `dreb bench isometry`: time per step and projection iterations of the
//! isometric sheet on the 1681- and 15129-sample locking squares and the
//! 15000-sample crushed cylinder, Δt = 10⁻³ s. The cases are
//! [`mls_isometry::benchmark`]'s, the same as `cargo bench -p mls-isometry`.
//! Each case first runs untimed warm-up steps (50 for the small square, 12
//! for the large one, whose first ten steps need no projection; none for
//! the cylinder); a case whose projection fails is reported with the error.

use std::process::ExitCode;

use anyhow::Result;
use mls_isometry::benchmark::{CylinderCrush, Formulation, locking_square};
use mls_isometry::{StepStats, error::Result as IsometryResult};
use serde::Serialize;

/// Options of `dreb bench isometry`.
#[derive(Debug, clap::Args)]
pub struct IsometryBenchArgs {
    /// Timed steps of each case.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..))]
    steps: u32,
    /// Only the cases with at most this many samples.
    #[arg(long)]
    max_samples: Option<usize>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// The deviator pair with the velocity projection (docs/isometry.md)
    /// instead of the thesis' eq. 3.2 with `v = (x − xₙ)/Δt`.
    #[arg(long)]
    deviator_projected: bool,
}

/// One case's measurement.
#[derive(Debug, Serialize)]
struct Case {
    name: String,
    samples: usize,
    ring: usize,
    tolerance: f64,
    /// Timed steps done (fewer than asked if the projection failed).
    steps: usize,
    seconds_per_step: f64,
    /// Process CPU time (user + system, all threads) per step, if
    /// `/proc/self/stat` is readable: less sensitive to other load than the
    /// wall time.
    cpu_seconds_per_step: Option<f64>,
    iterations_per_step: f64,
    factorisations_per_step: f64,
    solver_iterations_per_step: f64,
    /// Timed steps that needed the augmented-Lagrangian fallback.
    fallbacks: usize,
    /// The error that stopped the case, if any.
    error: Option<String>,
}

#[derive(Debug, Serialize)]
struct Report {
    /// Whether the binary was built with optimisations.
    optimized: bool,
    /// The 1-minute load average when the run started.
    load_average: Option<f64>,
    /// "thesis" (eq. 3.2) or "deviator_projected".
    formulation: &'static str,
    cases: Vec<Case>,
}

/// Runs `warmup` untimed and `steps` timed steps of `step` and sums them up.
fn measure(
    name: String,
    samples: usize,
    ring: usize,
    tolerance: f64,
    warmup: usize,
    args: &IsometryBenchArgs,
    mut step: impl FnMut() -> IsometryResult<StepStats>,
) -> Case {
    let mut case = Case {
        name,
        samples,
        ring,
        tolerance,
        steps: 0,
        seconds_per_step: 0.0,
        cpu_seconds_per_step: Some(0.0),
        iterations_per_step: 0.0,
        factorisations_per_step: 0.0,
        solver_iterations_per_step: 0.0,
        fallbacks: 0,
        error: None,
    };
    for s in 0..warmup + args.steps as usize {
        let cpu = cpu_seconds();
        match step() {
            Ok(stats) if s >= warmup => {
                let p = stats.projection;
                case.cpu_seconds_per_step = case
                    .cpu_seconds_per_step
                    .zip(cpu)
                    .zip(cpu_seconds())
                    .map(|((sum, start), end)| sum + end - start);
                case.steps += 1;
                case.seconds_per_step += stats.seconds;
                case.iterations_per_step += p.iterations as f64;
                let v = stats.velocity;
                case.factorisations_per_step += (p.factorisations + v.factorisations) as f64;
                case.solver_iterations_per_step +=
                    (p.solver_iterations + v.solver_iterations) as f64;
                case.fallbacks += usize::from(p.fallback);
            }
            Ok(_) => {}
            Err(e) => {
                case.error = Some(e.to_string());
                break;
            }
        }
    }
    let n = case.steps.max(1) as f64;
    case.seconds_per_step /= n;
    case.cpu_seconds_per_step = case.cpu_seconds_per_step.map(|t| t / n);
    case.iterations_per_step /= n;
    case.factorisations_per_step /= n;
    case.solver_iterations_per_step /= n;
    case
}

/// Runs the measurements and prints them.
pub fn run(args: &IsometryBenchArgs) -> Result<ExitCode> {
    let (formulation, name) = if args.deviator_projected {
        (Formulation::DEVIATOR_PROJECTED, "deviator_projected")
    } else {
        (Formulation::THESIS, "thesis")
    };
    let mut report = Report {
        optimized: !cfg!(debug_assertions),
        load_average: super::load_average(),
        formulation: name,
        cases: Vec::new(),
    };
    let max_samples = args.max_samples.unwrap_or(usize::MAX);
    for (cells, ring, tolerance, warmup) in [
        (40, 2, 1e-2, 50),
        (40, 2, 1e-3, 50),
        (122, 1, 1e-3, 12),
        (122, 2, 1e-3, 12),
    ] {
        if (cells + 1) * (cells + 1) > max_samples {
            continue;
        }
        let mut sim = locking_square(cells, ring, tolerance, formulation)?;
        let samples = sim.positions().len();
        report.cases.push(measure(
            "locking_square".into(),
            samples,
            ring,
            tolerance,
            warmup,
            args,
            || sim.step(),
        ));
    }
    if 120 * 125 <= max_samples {
        let mut crush = CylinderCrush::new(120, 124, 1, 1e-3, 0.1, formulation)?;
        let samples = crush.samples();
        report.cases.push(measure(
            "cylinder_crush".into(),
            samples,
            1,
            1e-3,
            0,
            args,
            || crush.step(),
        ));
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report);
    }
    Ok(ExitCode::SUCCESS)
}

/// User + system CPU time of this process (`/proc/self/stat`, clock ticks
/// of 10 ms).
fn cpu_seconds() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name: state is field 3, utime
    // and stime are fields 14 and 15.
    let fields: Vec<&str> = text.rsplit(')').next()?.split_whitespace().collect();
    let ticks = |i: usize| fields.get(i)?.parse::<f64>().ok();
    Some((ticks(11)? + ticks(12)?) / 100.0)
}

fn print_table(report: &Report) {
    super::print_header(report.optimized, report.load_average);
    println!(
        "Isometric sheet ({}), Δt = 1e-3 s: time and projection work per timed step",
        report.formulation
    );
    println!(
        "{:>15} {:>8} {:>5} {:>6} {:>6} {:>12} {:>12} {:>8} {:>8} {:>8} {:>9}",
        "case",
        "samples",
        "ring",
        "tol",
        "steps",
        "time [ms]",
        "CPU [ms]",
        "iter",
        "factor",
        "cg",
        "fallback"
    );
    for c in &report.cases {
        println!(
            "{:>15} {:>8} {:>5} {:>6.0e} {:>6} {:>12.1} {:>12.0} {:>8.2} {:>8.2} {:>8.2} {:>9}",
            c.name,
            c.samples,
            c.ring,
            c.tolerance,
            c.steps,
            1e3 * c.seconds_per_step,
            1e3 * c.cpu_seconds_per_step.unwrap_or(f64::NAN),
            c.iterations_per_step,
            c.factorisations_per_step,
            c.solver_iterations_per_step,
            c.fallbacks
        );
        if let Some(e) = &c.error {
            println!("{:>15} stopped: {e}", "");
        }
    }
}
