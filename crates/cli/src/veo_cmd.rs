//! `dreb veo …`: the virtual-elastic-object pipeline step by step (thesis
//! chapter 4): generate the synthetic bar sequence, learn a Lamé field,
//! re-simulate an object, warp sample points back to the reference cloud
//! (eq. 4.14).
//!
//! `learn` and `simulate` build a `kind = "veo"` scene and run it like
//! `dreb run` (run folder with `scene.toml`, `report.json` and recordings).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use geom_common::PointCloud;
use geom_common::io::{PlyEncoding, write_point_cloud_ply};
use veo_quasistatic::warp::Warp;

use crate::experiments::veo::{self as experiment, field_file, read_cloud};
use crate::recording::{Backend, Interrupt, RecordOptions};
use crate::scene::veo::{
    BarSpec, Gradient, GroupingSpec, Observations, OptimizerSpec, Split, Task, VeoMaterial,
    VeoScene,
};
use crate::scene::{self, LoadedScene, Scene};

/// `dreb veo …`.
#[derive(Debug, Subcommand)]
pub enum VeoCommand {
    /// Write the synthetic clamped-bar sequence (reference.ply,
    /// ground_truth.ply, sequence.json, frame PLYs) into a folder. Ctrl-c
    /// stops it after the current frame, keeping the frames written (exit
    /// code 130).
    Generate(GenerateArgs),
    /// Learn a Lamé field from a sequence folder: homogeneous fit, main fit,
    /// Table 4.1 on the test frames.
    Learn(LearnArgs),
    /// Re-simulate an object (a field PLY or a run folder) under the loads
    /// and obstacles of a `task = "simulate"` scene.
    Simulate(SimulateArgs),
    /// Map sample points in a deformed frame back to the reference cloud
    /// (thesis eq. 4.14).
    Warp(WarpArgs),
}

/// Recordings and run-folder options shared by `learn` and `simulate`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Run folder (default: runs/<name>/<UTC timestamp>/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write into a folder that already exists.
    #[arg(long)]
    force: bool,
    /// Recordings, as for `dreb run --record`.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "rrd,mcap",
        value_name = "BACKENDS"
    )]
    record: Vec<Backend>,
    /// Record points every N steps, as for `dreb run --every`.
    #[arg(long, default_value_t = 1, value_name = "N",
          value_parser = clap::value_parser!(u64).range(1..))]
    every: u64,
}

/// `dreb veo generate`.
#[derive(Debug, clap::Args)]
pub struct GenerateArgs {
    /// A veo scene whose `[bar]` (and `[forward]`, `neighbours`) to use;
    /// default: the defaults of `[bar]`.
    scene: Option<PathBuf>,
    /// Override a scene value, as for `dreb run`. Repeatable.
    #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
    overrides: Vec<String>,
    /// Lattice spacing in metres (bar.spacing).
    #[arg(long)]
    spacing: Option<f64>,
    /// Observations: exact (a), noisy (b) or fine (c) (bar.observations).
    #[arg(long, value_enum)]
    observations: Option<Observations>,
    /// Train/test split (bar.split).
    #[arg(long, value_enum)]
    split: Option<Split>,
    /// Load cases used, 2–40 (bar.load_cases).
    #[arg(long)]
    load_cases: Option<usize>,
    /// Training frames of the seeded split (bar.train).
    #[arg(long)]
    train: Option<usize>,
    /// The sequence folder to write.
    #[arg(long)]
    out: PathBuf,
    /// Write into a folder that already exists.
    #[arg(long)]
    force: bool,
}

/// `dreb veo learn`.
#[derive(Debug, clap::Args)]
pub struct LearnArgs {
    /// The sequence folder (reference.ply, sequence.json, frames).
    #[arg(long)]
    data: PathBuf,
    /// Epochs of the main fit.
    #[arg(long)]
    epochs: Option<usize>,
    /// Adam step of the main fit.
    #[arg(long)]
    lr: Option<f64>,
    /// Step factor per epoch of the main fit.
    #[arg(long)]
    lr_decay: Option<f64>,
    /// Gradient method.
    #[arg(long, value_enum)]
    gradient: Option<Gradient>,
    /// Optimiser of both fits.
    #[arg(long, value_enum)]
    optimizer: Option<OptimizerSpec>,
    /// Parameter grouping.
    #[arg(long, value_enum)]
    grouping: Option<GroupingSpec>,
    /// Smoothness weight β.
    #[arg(long)]
    smoothness: Option<f64>,
    /// Epochs of the homogeneous baseline fit (0: none).
    #[arg(long)]
    homogeneous_epochs: Option<usize>,
    /// Young's modulus of the starting material, Pa.
    #[arg(long)]
    young: Option<f64>,
    /// Poisson's ratio of the starting material.
    #[arg(long)]
    poisson: Option<f64>,
    #[command(flatten)]
    run: RunArgs,
}

/// `dreb veo simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// A `kind = "veo"`, `task = "simulate"` scene: loads, obstacles, steps.
    #[arg(long)]
    scene: PathBuf,
    /// The object: a field PLY (μ, λ per point) or a run folder holding
    /// learned.ply; replaces the scene's object.
    #[arg(long)]
    object: Option<PathBuf>,
    /// Override a scene value, as for `dreb run`. Repeatable.
    #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
    overrides: Vec<String>,
    #[command(flatten)]
    run: RunArgs,
}

/// `dreb veo warp`.
#[derive(Debug, clap::Args)]
pub struct WarpArgs {
    /// The reference cloud: a field PLY, a run folder (learned.ply) or a
    /// sequence folder (reference.ply).
    #[arg(long)]
    object: PathBuf,
    /// The deformed points (PLY), one per reference point, in order.
    #[arg(long)]
    deformed: PathBuf,
    /// The sample points to warp (PLY).
    #[arg(long)]
    points: PathBuf,
    /// Where to write the warped points (PLY, with attribute `distance` to
    /// the deformed cloud).
    #[arg(long)]
    out: PathBuf,
    /// Neighbours K of eq. 4.14.
    #[arg(long, default_value_t = veo_quasistatic::warp::WARP_NEIGHBOURS)]
    neighbours: usize,
}

/// Runs a `dreb veo` subcommand.
pub fn run(command: &VeoCommand) -> Result<ExitCode> {
    match command {
        VeoCommand::Generate(args) => generate(args),
        VeoCommand::Learn(args) => learn(args),
        VeoCommand::Simulate(args) => simulate(args),
        VeoCommand::Warp(args) => warp(args),
    }
}

/// A scene of `task` with defaults everywhere and no source.
fn blank_scene(task: Task) -> VeoScene {
    VeoScene {
        task,
        points: None,
        object: None,
        data: None,
        bar: None,
        material: VeoMaterial::default(),
        neighbours: 6,
        forward: Default::default(),
        learn: Default::default(),
        simulate: Default::default(),
    }
}

/// The scene as `dreb run` would have resolved it.
fn loaded(name: &str, scene: VeoScene) -> Result<LoadedScene> {
    scene.check()?;
    let mut head = toml::Table::new();
    head.insert("kind".into(), "veo".into());
    head.insert("name".into(), name.into());
    let body = toml::to_string(&scene).context("cannot serialise the scene")?;
    Ok(LoadedScene {
        name: name.into(),
        resolved: format!("{}{body}", toml::to_string(&head)?),
        scene: Scene::Veo(scene),
    })
}

fn veo_scene(loaded: LoadedScene, path: &Path) -> Result<(String, VeoScene)> {
    match loaded.scene {
        Scene::Veo(s) => Ok((loaded.name, s)),
        other => bail!(
            "{}: a `veo` scene is needed, this one is of kind `{}`",
            path.display(),
            other.kind()
        ),
    }
}

fn absolute(path: &Path) -> PathBuf {
    std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf())
}

fn record_options(run: &RunArgs) -> RecordOptions {
    RecordOptions {
        backends: run.record.clone(),
        every: run.every,
    }
}

fn generate(args: &GenerateArgs) -> Result<ExitCode> {
    let mut scene = match &args.scene {
        Some(path) => veo_scene(scene::load(path, &args.overrides)?, path)?.1,
        None => {
            if !args.overrides.is_empty() {
                bail!("--set needs a scene file");
            }
            blank_scene(Task::Learn)
        }
    };
    let mut bar = scene.bar.take().unwrap_or_else(BarSpec::default);
    if let Some(v) = args.spacing {
        bar.spacing = v;
    }
    if let Some(v) = args.observations {
        bar.observations = v;
    }
    if let Some(v) = args.split {
        bar.split = v;
    }
    if let Some(v) = args.load_cases {
        bar.load_cases = v;
    }
    if let Some(v) = args.train {
        bar.train = v;
    }
    scene.task = Task::Learn;
    scene.points = None;
    scene.object = None;
    scene.data = None;
    scene.bar = Some(bar.clone());
    scene.check()?;
    if args.out.exists() && !args.force {
        bail!(
            "output folder {} already exists (pass --force to write into it)",
            args.out.display()
        );
    }
    let interrupt = Interrupt::install();
    let generated = experiment::generate(&scene, &bar, &args.out, &interrupt)?;
    println!(
        "{}",
        serde_json::to_string_pretty(&generated.summary).expect("the summary serialises")
    );
    if generated.interrupted {
        eprintln!(
            "generation interrupted: {} of {} frames written into {}; its sequence.json \
             lists them, with the split restricted to them",
            generated.summary["frames"],
            generated.summary["frames_planned"],
            args.out.display()
        );
        return Ok(ExitCode::from(Interrupt::EXIT_CODE));
    }
    Ok(ExitCode::SUCCESS)
}

fn learn(args: &LearnArgs) -> Result<ExitCode> {
    if !args.data.is_dir() {
        bail!("data folder {} does not exist", args.data.display());
    }
    let mut scene = blank_scene(Task::Learn);
    scene.data = Some(absolute(&args.data));
    let l = &mut scene.learn;
    if let Some(v) = args.epochs {
        l.epochs = v;
    }
    if let Some(v) = args.lr {
        l.learning_rate = v;
    }
    if let Some(v) = args.lr_decay {
        l.learning_rate_decay = v;
    }
    if let Some(v) = args.gradient {
        l.gradient = v;
    }
    if let Some(v) = args.optimizer {
        l.optimizer = v;
    }
    if let Some(v) = args.grouping {
        l.grouping = v;
    }
    if let Some(v) = args.smoothness {
        l.smoothness = v;
    }
    if let Some(v) = args.homogeneous_epochs {
        l.homogeneous_epochs = v;
    }
    if let Some(v) = args.young {
        scene.material.young = v;
    }
    if let Some(v) = args.poisson {
        scene.material.poisson = v;
    }
    let loaded = loaded("veo_learn", scene)?;
    crate::run::run_loaded(
        &args.data,
        &loaded,
        args.run.out.as_deref(),
        args.run.force,
        &record_options(&args.run),
    )
}

fn simulate(args: &SimulateArgs) -> Result<ExitCode> {
    let (name, mut scene) = veo_scene(scene::load(&args.scene, &args.overrides)?, &args.scene)?;
    if scene.task != Task::Simulate {
        bail!(
            "{}: `dreb veo simulate` needs task = \"simulate\"",
            args.scene.display()
        );
    }
    if let Some(object) = &args.object {
        if !object.exists() {
            bail!("object {} does not exist", object.display());
        }
        scene.object = Some(absolute(object));
        scene.bar = None;
        scene.points = None;
    }
    let loaded = loaded(&name, scene)?;
    crate::run::run_loaded(
        &args.scene,
        &loaded,
        args.run.out.as_deref(),
        args.run.force,
        &record_options(&args.run),
    )
}

fn warp(args: &WarpArgs) -> Result<ExitCode> {
    let reference_file = field_file(&args.object);
    let reference = read_cloud(&reference_file)?;
    let deformed = read_cloud(&args.deformed)?;
    let samples = read_cloud(&args.points)?;
    let warp = Warp::with_neighbours(reference.positions(), deformed.positions(), args.neighbours)
        .with_context(|| {
            format!(
                "warp from {} to {}",
                args.deformed.display(),
                reference_file.display()
            )
        })?;
    let warped = warp.warp_all(samples.positions());
    let distances = samples
        .positions()
        .iter()
        .map(|p| warp.distance_to_cloud(p))
        .collect();
    let mut out = PointCloud::try_new(warped)?;
    out.set_attribute("distance", distances)?;
    write_point_cloud_ply(&args.out, &out, PlyEncoding::BinaryLittleEndian)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    println!(
        "warped {} points into {}",
        samples.len(),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
