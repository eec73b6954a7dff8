//! Recordings of solver runs: what a solver logs step by step, written
//! incrementally to files a viewer or a script can open while the run goes
//! on or after it was killed.
//!
//! A solver talks to a [`Recorder`]: it sets the time ([`Recorder::set_time`])
//! and logs meshes, point sets, per-vertex scalar fields, marked vertices and
//! named scalar series against it. The backends are
//!
//! - [`McapRecorder`]: an MCAP file with one JSON channel per stream (schemas
//!   in JSON Schema), log time = simulated time in nanoseconds;
//! - `RerunRecorder` (feature `rerun`): a Rerun `.rrd` file with the
//!   timelines `step` and `sim_time`;
//! - [`FramesRecorder`]: one OBJ file per logged mesh state;
//! - [`MultiRecorder`]: fans every call out to several of the above.
//!
//! ## Layout of the arguments
//! Positions are flat, `[x₀, y₀, z₀, x₁, …]`, as the solvers hold them;
//! faces are vertex-index triples. Entity paths are `/`-separated names
//! without a leading slash (`world/shell`); MCAP topics add the slash.
//!
//! ## Surviving a kill
//! Every backend writes as it goes. After [`Recorder::flush`] returns, all
//! that was logged before it is on disk in a form the readers accept: MCAP
//! closes its current chunk (a file without summary is read by a linear
//! scan), Rerun writes whole messages (a stream cut at a message boundary
//! verifies), frames are renamed into place only when complete. A run
//! killed with SIGKILL therefore loses at most what it logged since its last
//! flush. [`Recorder::finish`] writes the indexes and footers.
//!
//! ## Features
//! The module needs the feature `record` (MCAP and frames, a few small
//! crates); `RerunRecorder` needs `rerun` (the Rerun SDK without viewer,
//! still about 400 crates), so solvers and tools that do not record stay
//! lean.

mod frames;
mod mcap_file;
#[cfg(feature = "rerun")]
mod rrd;

use std::path::PathBuf;

use crate::Result;

pub use frames::FramesRecorder;
pub use mcap_file::McapRecorder;
#[cfg(feature = "rerun")]
pub use rrd::RerunRecorder;

/// A sink for what a solver shows of its run.
///
/// Every logging call records at the time of the last [`Recorder::set_time`]
/// (step 0, time 0 before the first). I/O failures are
/// [`crate::Error::Io`] or [`crate::Error::Recording`] naming the file;
/// after [`Recorder::finish`], further calls are errors or no-ops, never
/// panics.
pub trait Recorder {
    /// Sets the time of what is logged next: the step index and the
    /// simulated time in seconds.
    fn set_time(&mut self, step: u64, sim_time: f64) -> Result<()>;

    /// A triangle mesh at `path` in its current shape. The faces are taken
    /// as fixed: backends may store them once, with the first state.
    fn log_mesh(&mut self, path: &str, positions: &[f64], faces: &[[usize; 3]]) -> Result<()>;

    /// A point set at `path`, drawn with `radius` (world units) if given.
    fn log_points(&mut self, path: &str, positions: &[f64], radius: Option<f64>) -> Result<()>;

    /// A per-vertex scalar field `name` on the mesh logged at `mesh_path`,
    /// coloured over `range` = [low, high] (values outside are clamped).
    fn log_scalar_field(
        &mut self,
        mesh_path: &str,
        name: &str,
        values: &[f64],
        range: [f64; 2],
    ) -> Result<()>;

    /// Named scalars of this step (energies, iteration counts, residuals).
    fn log_scalars(&mut self, values: &[(&str, f64)]) -> Result<()>;

    /// Vertices `indices` of a point set with `positions` (e.g. the pinned
    /// vertices of a mesh), highlighted at `path`.
    fn log_marked(&mut self, path: &str, positions: &[f64], indices: &[usize]) -> Result<()>;

    /// Key–value metadata of the whole run (the resolved scene, the program
    /// version), under `name`.
    fn log_metadata(&mut self, name: &str, entries: &[(&str, &str)]) -> Result<()>;

    /// Puts everything logged so far on disk in readable form.
    fn flush(&mut self) -> Result<()>;

    /// Flushes and closes the file (indexes, footers). Idempotent.
    fn finish(&mut self) -> Result<()>;

    /// The files or folders this recorder writes.
    fn outputs(&self) -> Vec<PathBuf>;
}

/// Fans every call out to several recorders, in order; the first error
/// stops the call.
#[derive(Default)]
pub struct MultiRecorder {
    recorders: Vec<Box<dyn Recorder>>,
}

impl MultiRecorder {
    /// No recorders yet: every call succeeds and records nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a recorder.
    pub fn push(&mut self, recorder: Box<dyn Recorder>) {
        self.recorders.push(recorder);
    }

    /// Whether no recorder was added.
    pub fn is_empty(&self) -> bool {
        self.recorders.is_empty()
    }

    fn each(&mut self, mut f: impl FnMut(&mut dyn Recorder) -> Result<()>) -> Result<()> {
        self.recorders.iter_mut().try_for_each(|r| f(r.as_mut()))
    }
}

impl Recorder for MultiRecorder {
    fn set_time(&mut self, step: u64, sim_time: f64) -> Result<()> {
        self.each(|r| r.set_time(step, sim_time))
    }

    fn log_mesh(&mut self, path: &str, positions: &[f64], faces: &[[usize; 3]]) -> Result<()> {
        self.each(|r| r.log_mesh(path, positions, faces))
    }

    fn log_points(&mut self, path: &str, positions: &[f64], radius: Option<f64>) -> Result<()> {
        self.each(|r| r.log_points(path, positions, radius))
    }

    fn log_scalar_field(
        &mut self,
        mesh_path: &str,
        name: &str,
        values: &[f64],
        range: [f64; 2],
    ) -> Result<()> {
        self.each(|r| r.log_scalar_field(mesh_path, name, values, range))
    }

    fn log_scalars(&mut self, values: &[(&str, f64)]) -> Result<()> {
        self.each(|r| r.log_scalars(values))
    }

    fn log_marked(&mut self, path: &str, positions: &[f64], indices: &[usize]) -> Result<()> {
        self.each(|r| r.log_marked(path, positions, indices))
    }

    fn log_metadata(&mut self, name: &str, entries: &[(&str, &str)]) -> Result<()> {
        self.each(|r| r.log_metadata(name, entries))
    }

    fn flush(&mut self) -> Result<()> {
        self.each(|r| r.flush())
    }

    /// Finishes every recorder even if one fails; returns the first error.
    fn finish(&mut self) -> Result<()> {
        let mut first = Ok(());
        for r in &mut self.recorders {
            let result = r.finish();
            if first.is_ok() {
                first = result;
            }
        }
        first
    }

    fn outputs(&self) -> Vec<PathBuf> {
        self.recorders.iter().flat_map(|r| r.outputs()).collect()
    }
}

/// Points `indices` of flat `positions`, as triples; indices out of range
/// are skipped.
fn select_points(positions: &[f64], indices: &[usize]) -> Vec<[f64; 3]> {
    indices
        .iter()
        .filter_map(|&i| positions.get(3 * i..3 * i + 3))
        .map(|p| [p[0], p[1], p[2]])
        .collect()
}

/// Flat positions as triples.
fn triples(positions: &[f64]) -> impl Iterator<Item = [f64; 3]> + '_ {
    positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]])
}

/// The colour of `value` on a blue–green–yellow ramp over `range`
/// (a piecewise-linear approximation of viridis); NaN is grey.
#[cfg_attr(not(feature = "rerun"), allow(dead_code))]
fn ramp_colour(value: f64, range: [f64; 2]) -> [u8; 3] {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    if value.is_nan() {
        return [128, 128, 128];
    }
    let width = range[1] - range[0];
    let t = if width > 0.0 {
        ((value - range[0]) / width).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let w = x - i as f64;
    let mix = |d: usize| (STOPS[i][d] * (1.0 - w) + STOPS[i + 1][d] * w).round() as u8;
    [mix(0), mix(1), mix(2)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_ends_and_clamps() {
        assert_eq!(ramp_colour(0.0, [0.0, 1.0]), [68, 1, 84]);
        assert_eq!(ramp_colour(1.0, [0.0, 1.0]), [253, 231, 37]);
        assert_eq!(ramp_colour(7.0, [0.0, 1.0]), [253, 231, 37]);
        assert_eq!(ramp_colour(0.5, [1.0, 1.0]), [68, 1, 84]);
        assert_eq!(ramp_colour(f64::NAN, [0.0, 1.0]), [128, 128, 128]);
    }

    #[test]
    fn selected_points_skip_out_of_range() {
        let x = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(select_points(&x, &[1, 9]), vec![[3.0, 4.0, 5.0]]);
    }
}
