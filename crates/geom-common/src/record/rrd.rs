//! [`RerunRecorder`]: a Rerun `.rrd` file.

use std::path::{Path, PathBuf};

use rerun::{
    Color, Mesh3D, Points3D, RecordingStream, RecordingStreamBuilder, Scalars, TextDocument,
    ViewCoordinates,
};

use super::{Recorder, ramp_colour, select_points, triples};
use crate::{Error, Result};

/// Radius of marked points, in screen points (UI units), so they show at
/// any mesh size.
const MARKED_RADIUS_UI: f32 = 4.0;

/// Writes a recording for the Rerun viewer (SDK 0.36): open it with
/// `rerun FILE`.
///
/// Timelines: `step` (sequence) and `sim_time` (duration, seconds).
/// Entities, for a logging path `p`:
///
/// - `p`: `Mesh3D` ([`Recorder::log_mesh`]); the triangles with the first
///   state, then the vertex positions; per-vertex colours from
///   [`Recorder::log_scalar_field`], whose range is the `TextDocument` at
///   `p/name`;
/// - `p`: `Points3D` ([`Recorder::log_points`]; [`Recorder::log_marked`]
///   draws the marked points in red);
/// - `scalars/name`: `Scalars`, one series per name ([`Recorder::log_scalars`]);
/// - `metadata/name/key`: static `TextDocument`s ([`Recorder::log_metadata`]).
///
/// The view is right-handed with +z up. Rerun stores positions as `f32`.
///
/// The SDK batches messages on a thread and a file-writer thread appends
/// them; [`Recorder::flush`] waits until both are on disk. A file cut at a
/// message boundary passes `rerun rrd verify`.
pub struct RerunRecorder {
    path: PathBuf,
    stream: Option<RecordingStream>,
    meshes: Vec<String>,
}

impl RerunRecorder {
    /// Creates (truncates) `path`, as application `application_id` with
    /// the recording named `recording_name`.
    pub fn create(
        path: impl Into<PathBuf>,
        application_id: &'static str,
        recording_name: &str,
    ) -> Result<Self> {
        let path = path.into();
        let stream = RecordingStreamBuilder::new(application_id)
            .recording_name(recording_name)
            .save(&path)
            .map_err(|e| recording_error(&path, e))?;
        let recorder = Self {
            path,
            stream: Some(stream),
            meshes: Vec::new(),
        };
        let path = recorder.path.clone();
        recorder
            .stream()?
            .log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(|e| recording_error(&path, e))?;
        Ok(recorder)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn stream(&self) -> Result<&RecordingStream> {
        self.stream.as_ref().ok_or_else(|| Error::Recording {
            path: self.path.clone(),
            message: "the recording is already finished".into(),
        })
    }

    fn log(&self, path: &str, what: &impl rerun::AsComponents) -> Result<()> {
        self.stream()?
            .log(path, what)
            .map_err(|e| recording_error(&self.path, e))
    }
}

impl Recorder for RerunRecorder {
    fn set_time(&mut self, step: u64, sim_time: f64) -> Result<()> {
        let stream = self.stream()?;
        stream.set_time_sequence("step", i64::try_from(step).unwrap_or(i64::MAX));
        stream.set_duration_secs("sim_time", sim_time);
        Ok(())
    }

    fn log_mesh(&mut self, path: &str, positions: &[f64], faces: &[[usize; 3]]) -> Result<()> {
        let points = to_f32(positions);
        if self.meshes.iter().any(|p| p == path) {
            self.log(path, &Mesh3D::update_fields().with_vertex_positions(points))
        } else {
            let triangles = faces.iter().map(|f| f.map(|v| v as u32));
            self.log(path, &Mesh3D::new(points).with_triangle_indices(triangles))?;
            self.meshes.push(path.to_owned());
            Ok(())
        }
    }

    fn log_points(&mut self, path: &str, positions: &[f64], radius: Option<f64>) -> Result<()> {
        let mut points = Points3D::new(to_f32(positions));
        if let Some(r) = radius {
            points = points.with_radii([r as f32]);
        }
        self.log(path, &points)
    }

    fn log_scalar_field(
        &mut self,
        mesh_path: &str,
        name: &str,
        values: &[f64],
        range: [f64; 2],
    ) -> Result<()> {
        let colours = values.iter().map(|&v| {
            let [r, g, b] = ramp_colour(v, range);
            Color::from_rgb(r, g, b)
        });
        self.log(
            mesh_path,
            &Mesh3D::update_fields().with_vertex_colors(colours),
        )?;
        let legend = format!(
            "**{name}**: dark blue = {:e}, yellow = {:e} (viridis ramp, clamped)",
            range[0], range[1]
        );
        self.log(
            &format!("{mesh_path}/{name}"),
            &TextDocument::from_markdown(legend),
        )
    }

    fn log_scalars(&mut self, values: &[(&str, f64)]) -> Result<()> {
        for &(name, value) in values {
            self.log(&format!("scalars/{name}"), &Scalars::single(value))?;
        }
        Ok(())
    }

    fn log_marked(&mut self, path: &str, positions: &[f64], indices: &[usize]) -> Result<()> {
        let points: Vec<[f32; 3]> = select_points(positions, indices)
            .into_iter()
            .map(|p| p.map(|c| c as f32))
            .collect();
        self.log(
            path,
            &Points3D::new(points)
                .with_colors([Color::from_rgb(220, 40, 40)])
                .with_radii([rerun::Radius::new_ui_points(MARKED_RADIUS_UI)]),
        )
    }

    fn log_metadata(&mut self, name: &str, entries: &[(&str, &str)]) -> Result<()> {
        for &(key, value) in entries {
            self.stream()?
                .log_static(format!("metadata/{name}/{key}"), &TextDocument::new(value))
                .map_err(|e| recording_error(&self.path, e))?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        self.stream()?
            .flush_blocking()
            .map_err(|e| recording_error(&self.path, e))
    }

    fn finish(&mut self) -> Result<()> {
        let Some(stream) = self.stream.take() else {
            return Ok(());
        };
        stream
            .flush_blocking()
            .map_err(|e| recording_error(&self.path, e))?;
        // Dropping the last handle closes the sink: its thread writes the
        // footer and is joined.
        drop(stream);
        Ok(())
    }

    fn outputs(&self) -> Vec<PathBuf> {
        vec![self.path.clone()]
    }
}

fn to_f32(positions: &[f64]) -> Vec<[f32; 3]> {
    triples(positions).map(|p| p.map(|c| c as f32)).collect()
}

fn recording_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Recording {
        path: path.to_owned(),
        message: e.to_string(),
    }
}
