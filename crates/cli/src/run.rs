//! `dreb run` and `dreb validate`.
//!
//! A run gets its own folder holding `scene.toml` (the fully resolved scene)
//! and `report.json` (what ran, wall time, outcome, solver statistics). The
//! report is written whether the run succeeds or fails, so a failed run leaves
//! a record of why.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Instant, SystemTime};

use anyhow::{Context, Result, bail};
use serde::Serialize;

use crate::scene::{self, Geometry, Scene};

/// `dreb validate`: parses, checks and loads the geometry; prints a summary.
pub fn validate(path: &Path, overrides: &[String]) -> Result<ExitCode> {
    let loaded = scene::load(path, overrides)?;
    let geometry = loaded
        .scene
        .load_geometry()
        .with_context(|| format!("{}: cannot load the geometry", path.display()))?;
    println!(
        "{}: valid {} scene `{}` ({})",
        path.display(),
        loaded.scene.kind(),
        loaded.name,
        GeometrySummary::of(&geometry)
    );
    Ok(ExitCode::SUCCESS)
}

/// `dreb run`.
pub fn run(path: &Path, out: Option<&Path>, force: bool, overrides: &[String]) -> Result<ExitCode> {
    let started = SystemTime::now();
    let clock = Instant::now();
    let loaded = scene::load(path, overrides)?;
    let out = match out {
        Some(dir) => dir.to_path_buf(),
        None => default_run_dir(&loaded.name, started),
    };
    prepare_run_dir(&out, force)?;
    let scene_file = out.join("scene.toml");
    std::fs::write(&scene_file, &loaded.resolved)
        .with_context(|| format!("cannot write {}", scene_file.display()))?;

    let mut geometry = None;
    let outcome = loaded.scene.load_geometry().and_then(|g| {
        geometry = Some(GeometrySummary::of(&g));
        solve(&loaded.scene, g, &out)
    });
    let report = Report {
        dreb_version: env!("CARGO_PKG_VERSION"),
        scene: loaded.name.clone(),
        kind: loaded.scene.kind(),
        scene_file: path.display().to_string(),
        started_utc: humantime::format_rfc3339_seconds(started).to_string(),
        wall_time_seconds: clock.elapsed().as_secs_f64(),
        status: if outcome.is_ok() {
            "completed"
        } else {
            "failed"
        },
        error: outcome.as_ref().err().map(|e| format!("{e:#}")),
        geometry,
        result: outcome.as_ref().ok().cloned(),
    };
    let report_file = out.join("report.json");
    let json = serde_json::to_string_pretty(&report).expect("the report serialises");
    std::fs::write(&report_file, json + "\n")
        .with_context(|| format!("cannot write {}", report_file.display()))?;
    match outcome {
        Ok(_) => {
            println!("run finished: {}", out.display());
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Err(e.context(format!("run failed; report in {}", report_file.display()))),
    }
}

/// Hands the loaded geometry to the scene's solver; returns the report's
/// `result` section.
fn solve(scene: &Scene, geometry: Geometry, out: &Path) -> Result<serde_json::Value> {
    match scene {
        Scene::Shell(s) => {
            let Geometry::Mesh(mesh) = geometry else {
                bail!("a shell scene needs a mesh, not a point cloud")
            };
            crate::experiments::shell::run(s, *mesh, out)
        }
        Scene::Isometry(_) => bail!(
            "the `isometry` solver (mls-isometry) is not built yet: `dreb validate` checks this \
             scene, `dreb run` will run it once the solver lands"
        ),
        Scene::Veo(_) => bail!(
            "the `veo` solver (veo-quasistatic) is not built yet: `dreb validate` checks this \
             scene, `dreb run` will run it once the solver lands"
        ),
    }
}

fn default_run_dir(name: &str, started: SystemTime) -> PathBuf {
    // RFC 3339 without colons, which some file systems reject.
    let stamp = humantime::format_rfc3339_seconds(started)
        .to_string()
        .replace(':', "-");
    PathBuf::from("runs").join(name).join(stamp)
}

/// Creates `dir`; an existing folder is refused unless `force`.
fn prepare_run_dir(dir: &Path, force: bool) -> Result<()> {
    if dir.exists() && !force {
        bail!(
            "output folder {} already exists (pass --force to write into it)",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))
}

/// `report.json`.
#[derive(Serialize)]
struct Report {
    dreb_version: &'static str,
    scene: String,
    kind: &'static str,
    scene_file: String,
    started_utc: String,
    wall_time_seconds: f64,
    status: &'static str,
    error: Option<String>,
    geometry: Option<GeometrySummary>,
    result: Option<serde_json::Value>,
}

/// Sizes of the loaded geometry.
#[derive(Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum GeometrySummary {
    Mesh { vertices: usize, faces: usize },
    Points { points: usize },
}

impl GeometrySummary {
    fn of(geometry: &Geometry) -> Self {
        match geometry {
            Geometry::Mesh(m) => GeometrySummary::Mesh {
                vertices: m.num_vertices(),
                faces: m.num_faces(),
            },
            Geometry::Points(p) => GeometrySummary::Points { points: p.len() },
        }
    }
}

impl std::fmt::Display for GeometrySummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GeometrySummary::Mesh { vertices, faces } => {
                write!(f, "mesh with {vertices} vertices and {faces} faces")
            }
            GeometrySummary::Points { points } => write!(f, "{points} points"),
        }
    }
}
