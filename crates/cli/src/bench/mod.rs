//! `dreb bench …`: performance measurements, one module per solver.

use std::process::ExitCode;

use clap::Subcommand;

mod isometry;
mod shell;
mod veo;

/// `dreb bench …`.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Koiter shell: assembly throughput and one Newton iteration.
    Shell(shell::ShellBenchArgs),
    /// Virtual elastic objects: forward frames cold and warm, one adjoint
    /// gradient and one learning epoch on the clamped bar.
    Veo(veo::VeoBenchArgs),
    /// Isometric sheet: time per step and projection iterations.
    Isometry(isometry::IsometryBenchArgs),
}

/// Runs the chosen benchmark.
pub fn run(command: &BenchCommand) -> anyhow::Result<ExitCode> {
    match command {
        BenchCommand::Shell(args) => shell::run(args),
        BenchCommand::Veo(args) => veo::run(args),
        BenchCommand::Isometry(args) => isometry::run(args),
    }
}

/// The 1-minute load average of the machine (Linux `/proc/loadavg`).
fn load_average() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

/// The lines every benchmark table starts with: a warning for an
/// unoptimised build and the load average the figures were taken at.
fn print_header(optimized: bool, load_average: Option<f64>) {
    if !optimized {
        println!("warning: built without optimisations; use `cargo run --release`");
    }
    if let Some(load) = load_average {
        println!("load average (1 min): {load:.2}");
    }
}
