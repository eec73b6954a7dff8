//! The `dreb` command line: runs scene files, validates them, inspects meshes.
//!
//! Errors print as `error: …` with their cause chain and exit with code 1;
//! usage errors exit with code 2 (clap's convention).

mod args;
mod bench;
mod experiments;
mod mesh_info;
mod plot;
mod progress;
mod recording;
mod run;
mod scene;
mod shell_energy;
mod sweep;
mod veo_cmd;

use std::process::ExitCode;

use clap::Parser;

use args::{Cli, Command, MeshCommand, ShellCommand};

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.verbose, cli.quiet);
    progress::init(cli.quiet);
    match dispatch(cli.command) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

fn dispatch(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Run {
            scene,
            out,
            force,
            overrides,
            record,
            every,
        } => run::run(
            &scene,
            out.as_deref(),
            force,
            &overrides,
            &recording::RecordOptions {
                backends: record,
                every,
            },
        ),
        Command::Validate { scene, overrides } => run::validate(&scene, &overrides),
        Command::Plot {
            run_dir,
            out,
            format,
        } => plot::plot(&run_dir, out.as_deref(), &format),
        Command::Sweep {
            scene,
            grid,
            out,
            force,
            jobs,
            dry_run,
            record,
        } => sweep::sweep(&sweep::SweepOptions {
            scene: &scene,
            grid: &grid,
            out: out.as_deref(),
            force,
            jobs: jobs.map(|j| j as usize),
            dry_run,
            record: &record,
        }),
        Command::SweepSummary { dir } => sweep::summarize(&dir),
        Command::Mesh {
            command: MeshCommand::Info { file, json },
        } => mesh_info::mesh_info(&file, json),
        Command::Shell {
            command: ShellCommand::Energy(args),
        } => shell_energy::shell_energy(&args),
        Command::Bench { command } => bench::run(&command),
        Command::Veo { command } => veo_cmd::run(&command),
    }
}

fn init_logging(verbose: u8, quiet: bool) {
    let level = match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "debug",
        (false, _) => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_env("DREB_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(progress::LogWriter)
        .without_time()
        .init();
}
