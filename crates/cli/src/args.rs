//! Command-line arguments of `dreb`.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// Discrete Representation of Elastic Bodies: run shell, isometric-shell and
/// elastic-object scenes, check them, inspect meshes.
#[derive(Debug, Parser)]
#[command(name = "dreb", version, about, propagate_version = true)]
pub struct Cli {
    /// More log output (-v: debug, -vv: trace).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// Only errors.
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    pub quiet: bool,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scene file.
    Run {
        /// The scene (TOML).
        scene: PathBuf,
        /// Output folder (default: runs/<scene name>/<UTC timestamp>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write into an output folder that already exists.
        #[arg(long)]
        force: bool,
        /// Override a scene value, e.g. `--set material.thickness=1e-4`
        /// (the value is TOML; bare words are strings). Repeatable.
        #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
        overrides: Vec<String>,
        /// Recordings to write into the output folder, comma-separated:
        /// `rrd` (recording.rrd, for the Rerun viewer), `mcap`
        /// (recording.mcap, for scripts), `frames` (frames/step_NNNNNN.obj),
        /// or `none`.
        #[arg(
            long,
            value_enum,
            value_delimiter = ',',
            default_value = "rrd,mcap",
            value_name = "BACKENDS"
        )]
        record: Vec<crate::recording::Backend>,
        /// Record positions (and frames) every N steps; the first and last
        /// states are always recorded, scalars every step.
        #[arg(long, default_value_t = 1, value_name = "N",
              value_parser = clap::value_parser!(u64).range(1..))]
        every: u64,
    },
    /// Draw figures of a recorded run from its `recording.mcap`: energies,
    /// Newton iterations and line-search steps, residuals, losses.
    Plot {
        /// The run folder (holding `recording.mcap`).
        run_dir: PathBuf,
        /// Folder for the figures (default: RUN_DIR/plots).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Image formats, comma-separated.
        #[arg(long, value_enum, value_delimiter = ',', default_value = "png")]
        format: Vec<crate::plot::Format>,
    },
    /// Run a scene over a Cartesian grid of values: one resolved scene per
    /// point, run in parallel here, a Slurm job-array script for a cluster,
    /// and summary.csv.
    Sweep {
        /// The base scene (TOML).
        scene: PathBuf,
        /// A grid axis: a key path and its values, e.g.
        /// `--grid material.young=1e5,1e6` (values are TOML, as for
        /// `run --set`). Repeatable; every combination is run.
        #[arg(long, required = true, value_name = "KEY.PATH=V1,V2,…")]
        grid: Vec<String>,
        /// Sweep folder (default: runs/<scene name>/sweep-<UTC timestamp>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write into a sweep folder that already exists.
        #[arg(long)]
        force: bool,
        /// Runs at a time (default: the number of cores).
        #[arg(long, value_name = "N",
              value_parser = clap::value_parser!(u32).range(1..))]
        jobs: Option<u32>,
        /// Only write the scenes, the Slurm script and the index.
        #[arg(long)]
        dry_run: bool,
        /// Recordings of each run, as for `run --record`.
        #[arg(
            long,
            value_enum,
            value_delimiter = ',',
            default_value = "mcap",
            value_name = "BACKENDS"
        )]
        record: Vec<crate::recording::Backend>,
    },
    /// Rewrite summary.csv of a sweep folder from its runs' reports (after
    /// running its Slurm array, say).
    SweepSummary {
        /// The sweep folder (holding sweep.json).
        dir: PathBuf,
    },
    /// Parse and check a scene without running it: keys, ranges, and the
    /// geometry it loads.
    Validate {
        /// The scene (TOML).
        scene: PathBuf,
        /// Override a scene value, as for `run`. Repeatable.
        #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
        overrides: Vec<String>,
    },
    /// Koiter shell utilities.
    Shell {
        /// What to do.
        #[command(subcommand)]
        command: ShellCommand,
    },
    /// Mesh utilities.
    Mesh {
        /// What to do with the mesh.
        #[command(subcommand)]
        command: MeshCommand,
    },
    /// Virtual elastic objects: generate the bar benchmark, learn a Lamé
    /// field, re-simulate, warp sample points.
    Veo {
        /// What to do.
        #[command(subcommand)]
        command: crate::veo_cmd::VeoCommand,
    },
    /// Performance measurements.
    Bench {
        /// Which solver to measure.
        #[command(subcommand)]
        command: crate::bench::BenchCommand,
    },
}

/// `dreb mesh …`.
#[derive(Debug, Subcommand)]
pub enum MeshCommand {
    /// Print counts, boundary loops, genus, bounding box and every validation
    /// problem; exit code 1 if the mesh is invalid.
    Info {
        /// An OBJ, PLY or OFF file.
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Which mid-edge normals the shell energy uses.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum NormalsArg {
    /// Normalised sum of the two faces' cross products (the default).
    AreaWeighted,
    /// Normalised sum of the two faces' unit normals.
    UnitAverage,
}

/// `dreb shell …`.
#[derive(Debug, Subcommand)]
pub enum ShellCommand {
    /// Evaluate the discrete Koiter energy of a deformed mesh against a rest
    /// mesh (same connectivity): stretching, bending and total.
    Energy(EnergyArgs),
}

/// Inputs of `dreb shell energy`.
#[derive(Debug, clap::Args)]
pub struct EnergyArgs {
    /// The rest mesh (gives ā, b̄ unless --rest-forms is given).
    #[arg(long)]
    pub rest: PathBuf,
    /// The deformed mesh.
    #[arg(long)]
    pub deformed: PathBuf,
    /// Thickness h.
    #[arg(long)]
    pub thickness: f64,
    /// Young's modulus E.
    #[arg(long)]
    pub young: f64,
    /// Poisson's ratio ν.
    #[arg(long)]
    pub poisson: f64,
    /// Per-face rest forms ā, b̄ from a JSON file instead of the rest mesh.
    #[arg(long)]
    pub rest_forms: Option<PathBuf>,
    /// Mid-edge normals.
    #[arg(long, value_enum, default_value = "area-weighted")]
    pub normals: NormalsArg,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Also write the energy gradient, one vertex per line (x y z).
    #[arg(long)]
    pub gradient: Option<PathBuf>,
}
