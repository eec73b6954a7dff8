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
