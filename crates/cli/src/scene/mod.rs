//! Scene files: TOML selecting a solver with `kind`, parsed strictly.
//!
//! Loading goes in three steps, so that every error names its key path:
//! 1. the file is parsed as a TOML table (syntax errors carry line and column);
//! 2. `--set key.path=value` overrides are applied to the table;
//! 3. the table is deserialised into the typed scene of its `kind`, rejecting
//!    unknown keys, and every value is range-checked.
//!
//! Relative paths in a scene are relative to the scene file's folder; the
//! resolved scene (written into each run folder) holds absolute paths, so it
//! runs from anywhere.

mod check;
mod geometry;
pub mod isometry;
pub mod shell;
mod time;
pub mod veo;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use serde::de::DeserializeOwned;

pub use geometry::{Geometry, MeshSource, PointSource};
pub use isometry::IsometryScene;
pub use shell::ShellScene;
pub use veo::VeoScene;

/// The solver a scene selects, with its typed parameters.
#[derive(Debug, Clone)]
pub enum Scene {
    /// `kind = "shell"`: the discrete Koiter shell.
    Shell(ShellScene),
    /// `kind = "isometry"`: MLS isometric point-cloud shells.
    Isometry(IsometryScene),
    /// `kind = "veo"`: virtual elastic objects.
    Veo(VeoScene),
}

impl Scene {
    /// The `kind` string of this scene.
    pub fn kind(&self) -> &'static str {
        match self {
            Scene::Shell(_) => "shell",
            Scene::Isometry(_) => "isometry",
            Scene::Veo(_) => "veo",
        }
    }

    /// Loads (and validates) the scene's mesh or point cloud.
    pub fn load_geometry(&self) -> Result<Geometry> {
        match self {
            Scene::Shell(s) => s.load_geometry(),
            Scene::Isometry(s) => s.load_geometry(),
            Scene::Veo(s) => s.load_geometry(),
        }
    }
}

/// A scene read from a file, with overrides applied and values checked.
#[derive(Debug, Clone)]
pub struct LoadedScene {
    /// The scene's name: its `name` key, or the file stem.
    pub name: String,
    /// The typed scene.
    pub scene: Scene,
    /// The fully resolved scene (defaults filled in, paths absolute) as TOML.
    pub resolved: String,
}

const KINDS: [&str; 3] = ["shell", "isometry", "veo"];

/// Reads, overrides, deserialises and checks the scene at `path`.
pub fn load(path: &Path, overrides: &[String]) -> Result<LoadedScene> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read scene file {}", path.display()))?;
    let mut table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| anyhow!("{}: invalid TOML: {}", path.display(), e))?;
    for item in overrides {
        apply_override(&mut table, item)
            .with_context(|| format!("{}: in `--set {item}`", path.display()))?;
    }
    let base = path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let base = std::path::absolute(&base).unwrap_or(base);
    let kind = match table.remove("kind") {
        None => bail!(
            "{}: missing key `kind` (one of {})",
            path.display(),
            KINDS.join(", ")
        ),
        Some(toml::Value::String(kind)) => kind,
        Some(other) => bail!(
            "{}: key `kind` must be a string, found {}",
            path.display(),
            other.type_str()
        ),
    };
    let name = match table.remove("name") {
        None => path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scene".into()),
        Some(toml::Value::String(name)) if check::is_file_name(&name) => name,
        Some(other) => bail!(
            "{}: key `name` must be a non-empty string usable as a folder name, found {other}",
            path.display()
        ),
    };
    let context = || format!("{}: scene of kind `{kind}`", path.display());
    let (scene, resolved) = match kind.as_str() {
        "shell" => {
            let mut s: ShellScene = typed(table).with_context(context)?;
            s.resolve_paths(&base);
            s.check().with_context(context)?;
            let resolved = resolved_toml(&kind, &name, &s)?;
            (Scene::Shell(s), resolved)
        }
        "isometry" => {
            let mut s: IsometryScene = typed(table).with_context(context)?;
            s.resolve_paths(&base);
            s.check().with_context(context)?;
            let resolved = resolved_toml(&kind, &name, &s)?;
            (Scene::Isometry(s), resolved)
        }
        "veo" => {
            let mut s: VeoScene = typed(table).with_context(context)?;
            s.resolve_paths(&base);
            s.check().with_context(context)?;
            let resolved = resolved_toml(&kind, &name, &s)?;
            (Scene::Veo(s), resolved)
        }
        other => bail!(
            "{}: unknown kind `{other}` (expected one of {})",
            path.display(),
            KINDS.join(", ")
        ),
    };
    Ok(LoadedScene {
        name,
        scene,
        resolved,
    })
}

/// Deserialises a table, naming the key path of the first error.
fn typed<T: DeserializeOwned>(table: toml::Table) -> Result<T> {
    serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
        let path = e.path().to_string();
        // The value deserialiser may append "\nin `key`"; keep one line.
        let message = e.into_inner().to_string().trim().replace('\n', " ");
        if path == "." {
            anyhow!("{message}")
        } else {
            anyhow!("key `{path}`: {message}")
        }
    })
}

fn resolved_toml<T: serde::Serialize>(kind: &str, name: &str, scene: &T) -> Result<String> {
    // `kind` and `name` lead the file, as users write them; the body's own
    // top-level values come before its tables, so the two texts concatenate.
    let mut head = toml::Table::new();
    head.insert("kind".into(), kind.into());
    head.insert("name".into(), name.into());
    let body = toml::to_string(scene).context("cannot serialise the resolved scene")?;
    Ok(format!("{}{body}", toml::to_string(&head)?))
}

/// Applies `key.path=value` to `table`. The value is parsed as a TOML value
/// (`1e-4`, `true`, `[1, 2]`, `"text"`); anything else is taken as a string.
fn apply_override(table: &mut toml::Table, item: &str) -> Result<()> {
    let (key, raw) = item
        .split_once('=')
        .ok_or_else(|| anyhow!("expected KEY.PATH=VALUE"))?;
    let key = key.trim();
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        bail!("empty component in key path `{key}`");
    }
    let value = format!("v = {raw}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.trim().to_string()));
    let (last, init) = parts.split_last().expect("split gives at least one part");
    let mut current = table;
    for (depth, part) in init.iter().enumerate() {
        let entry = current
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        current = entry.as_table_mut().ok_or_else(|| {
            anyhow!(
                "`{}` is not a table, so `{key}` cannot be set",
                parts[..=depth].join(".")
            )
        })?;
    }
    current.insert(last.to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn override_creates_and_replaces_nested_keys() {
        let mut t: toml::Table = "[material]\nthickness = 1.0\n".parse().unwrap();
        apply_override(&mut t, "material.thickness=2e-3").unwrap();
        apply_override(&mut t, "time.dt = 0.5").unwrap();
        apply_override(&mut t, "mesh.path=meshes/a.obj").unwrap();
        assert_eq!(t["material"]["thickness"].as_float(), Some(2e-3));
        assert_eq!(t["time"]["dt"].as_float(), Some(0.5));
        assert_eq!(t["mesh"]["path"].as_str(), Some("meshes/a.obj"));
    }

    #[test]
    fn override_rejects_malformed_items() {
        let mut t: toml::Table = "x = 1\n".parse().unwrap();
        assert!(apply_override(&mut t, "novalue").is_err());
        assert!(apply_override(&mut t, "a..b=1").is_err());
        let err = apply_override(&mut t, "x.y=1").unwrap_err().to_string();
        assert!(err.contains("`x` is not a table"), "{err}");
    }
}
