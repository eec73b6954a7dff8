//! [`FramesRecorder`]: one OBJ file per logged mesh state.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::{Recorder, triples};
use crate::{Error, Result, TriMesh, io};

/// Writes `frames/step_000123.obj` (the step number, six digits or more)
/// each time the mesh at one logging path is logged; everything else is
/// ignored. The OBJ files have the rest mesh's faces (and texture
/// coordinates) and are written like every other dreb mesh, with
/// round-tripping coordinates. A frame appears under its name only once it
/// is complete (written beside it, then renamed).
pub struct FramesRecorder {
    dir: PathBuf,
    mesh_path: String,
    template: TriMesh,
    step: u64,
}

impl FramesRecorder {
    /// Records the mesh logged at `mesh_path`, whose connectivity is
    /// `template`'s, into the folder `dir` (created if missing).
    pub fn create(dir: impl Into<PathBuf>, mesh_path: &str, template: TriMesh) -> Result<Self> {
        let dir = dir.into();
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        Ok(Self {
            dir,
            mesh_path: mesh_path.to_owned(),
            template,
            step: 0,
        })
    }

    /// The folder the frames go into.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The file of frame `step`.
    pub fn frame_path(&self, step: u64) -> PathBuf {
        self.dir.join(format!("step_{step:06}.obj"))
    }
}

impl Recorder for FramesRecorder {
    fn set_time(&mut self, step: u64, _sim_time: f64) -> Result<()> {
        self.step = step;
        Ok(())
    }

    fn log_mesh(&mut self, path: &str, positions: &[f64], _faces: &[[usize; 3]]) -> Result<()> {
        if path != self.mesh_path {
            return Ok(());
        }
        self.template
            .set_positions(triples(positions).map(Vector3::from).collect())?;
        let target = self.frame_path(self.step);
        // `.part.obj`, so the mesh writer still sees an OBJ extension.
        let partial = target.with_extension("part.obj");
        io::write_mesh(&partial, &self.template)?;
        std::fs::rename(&partial, &target).map_err(|e| Error::io(&target, e))
    }

    fn log_points(&mut self, _: &str, _: &[f64], _: Option<f64>) -> Result<()> {
        Ok(())
    }

    fn log_scalar_field(&mut self, _: &str, _: &str, _: &[f64], _: [f64; 2]) -> Result<()> {
        Ok(())
    }

    fn log_scalars(&mut self, _: &[(&str, f64)]) -> Result<()> {
        Ok(())
    }

    fn log_marked(&mut self, _: &str, _: &[f64], _: &[usize]) -> Result<()> {
        Ok(())
    }

    fn log_metadata(&mut self, _: &str, _: &[(&str, &str)]) -> Result<()> {
        Ok(())
    }

    /// Frames are complete files as soon as they are logged.
    fn flush(&mut self) -> Result<()> {
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        Ok(())
    }

    fn outputs(&self) -> Vec<PathBuf> {
        vec![self.dir.clone()]
    }
}
