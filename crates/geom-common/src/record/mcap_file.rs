//! [`McapRecorder`]: JSON messages in an MCAP file.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};
use serde_json::{Value, json};

use super::{Recorder, select_points, triples};
use crate::{Error, Result};

/// Writes a recording as MCAP: zstd-compressed chunks of JSON messages, one
/// channel per stream, each with a JSON Schema.
///
/// Topics (for a logging path `p`; `/` is prepended) and message bodies,
/// all of which carry `step` (integer) and `sim_time` (seconds):
///
/// | topic | schema | written | body besides step, sim_time |
/// |---|---|---|---|
/// | `/p/faces` | `dreb.MeshFaces` | first [`Recorder::log_mesh`] of `p` | `faces`: \[\[i, j, k\], …\] |
/// | `/p/positions` | `dreb.MeshPositions` | every [`Recorder::log_mesh`] | `positions`: \[\[x, y, z\], …\] |
/// | `/p` | `dreb.Points` | [`Recorder::log_points`] | `positions`, `radius` (or null) |
/// | `/p` | `dreb.Marked` | [`Recorder::log_marked`] | `indices`, `positions` of those |
/// | `/p/name` | `dreb.ScalarField` | [`Recorder::log_scalar_field`] | `values`, `range`: \[low, high\] |
/// | `/scalars` | `dreb.Scalars` | [`Recorder::log_scalars`] | `values`: {name: number} |
///
/// Log and publish time are the simulated time in nanoseconds; the
/// sequence number counts messages per channel from 0. Non-finite numbers
/// are written as `null` (JSON has no NaN). [`Recorder::log_metadata`]
/// writes an MCAP metadata record.
///
/// Each [`Recorder::flush`] closes the current chunk and flushes the file,
/// so a file cut after a flush holds every message before it; without its
/// summary (written by [`Recorder::finish`]) readers find them by scanning.
pub struct McapRecorder {
    path: PathBuf,
    writer: Option<Writer<BufWriter<File>>>,
    channels: HashMap<String, Channel>,
    schemas: HashMap<&'static str, u16>,
    faces_written: Vec<String>,
    step: u64,
    sim_time: f64,
}

/// A channel and its message counter.
struct Channel {
    id: u16,
    sequence: u32,
}

impl McapRecorder {
    /// Creates (truncates) the MCAP file at `path`.
    pub fn create(path: impl Into<PathBuf>) -> Result<Self> {
        let path = path.into();
        let file = File::create(&path).map_err(|e| Error::io(&path, e))?;
        let writer = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .library(concat!("dreb geom-common ", env!("CARGO_PKG_VERSION")))
            // The solver owns the cores; compress on the writing thread.
            .compression_threads(0)
            .create(BufWriter::new(file))
            .map_err(|e| recording_error(&path, e))?;
        Ok(Self {
            path,
            writer: Some(writer),
            channels: HashMap::new(),
            schemas: HashMap::new(),
            faces_written: Vec::new(),
            step: 0,
            sim_time: 0.0,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn writer(&mut self) -> Result<&mut Writer<BufWriter<File>>> {
        self.writer.as_mut().ok_or_else(|| Error::Recording {
            path: self.path.clone(),
            message: "the recording is already finished".into(),
        })
    }

    /// Writes `body` (an object; step and time are added) on `topic`.
    fn write(&mut self, topic: &str, schema: &'static str, mut body: Value) -> Result<()> {
        body["step"] = json!(self.step);
        body["sim_time"] = json!(self.sim_time);
        let data = serde_json::to_vec(&body).expect("JSON values serialise");
        let channel = self.channel(topic, schema)?;
        let (id, sequence) = (channel.id, channel.sequence);
        channel.sequence += 1;
        let time = nanoseconds(self.sim_time);
        let header = MessageHeader {
            channel_id: id,
            sequence,
            log_time: time,
            publish_time: time,
        };
        let path = self.path.clone();
        self.writer()?
            .write_to_known_channel(&header, &data)
            .map_err(|e| recording_error(&path, e))
    }

    /// The channel of `topic`, added with its schema on first use.
    fn channel(&mut self, topic: &str, schema: &'static str) -> Result<&mut Channel> {
        if !self.channels.contains_key(topic) {
            let path = self.path.clone();
            let schema_id = match self.schemas.get(schema) {
                Some(&id) => id,
                None => {
                    let text = serde_json::to_vec(&schema_json(schema)).expect("schemas serialise");
                    let id = self
                        .writer()?
                        .add_schema(schema, "jsonschema", &text)
                        .map_err(|e| recording_error(&path, e))?;
                    self.schemas.insert(schema, id);
                    id
                }
            };
            let id = self
                .writer()?
                .add_channel(schema_id, topic, "json", &BTreeMap::new())
                .map_err(|e| recording_error(&path, e))?;
            self.channels
                .insert(topic.to_owned(), Channel { id, sequence: 0 });
        }
        Ok(self.channels.get_mut(topic).expect("just inserted"))
    }
}

impl Recorder for McapRecorder {
    fn set_time(&mut self, step: u64, sim_time: f64) -> Result<()> {
        self.step = step;
        self.sim_time = sim_time;
        Ok(())
    }

    fn log_mesh(&mut self, path: &str, positions: &[f64], faces: &[[usize; 3]]) -> Result<()> {
        if !self.faces_written.iter().any(|p| p == path) {
            self.write(
                &format!("/{path}/faces"),
                "dreb.MeshFaces",
                json!({ "faces": faces }),
            )?;
            self.faces_written.push(path.to_owned());
        }
        let points: Vec<[f64; 3]> = triples(positions).collect();
        self.write(
            &format!("/{path}/positions"),
            "dreb.MeshPositions",
            json!({ "positions": points }),
        )
    }

    fn log_points(&mut self, path: &str, positions: &[f64], radius: Option<f64>) -> Result<()> {
        let points: Vec<[f64; 3]> = triples(positions).collect();
        self.write(
            &format!("/{path}"),
            "dreb.Points",
            json!({ "positions": points, "radius": radius }),
        )
    }

    fn log_scalar_field(
        &mut self,
        mesh_path: &str,
        name: &str,
        values: &[f64],
        range: [f64; 2],
    ) -> Result<()> {
        self.write(
            &format!("/{mesh_path}/{name}"),
            "dreb.ScalarField",
            json!({ "values": values, "range": range }),
        )
    }

    fn log_scalars(&mut self, values: &[(&str, f64)]) -> Result<()> {
        let values: serde_json::Map<String, Value> = values
            .iter()
            .map(|&(name, v)| (name.to_owned(), json!(v)))
            .collect();
        self.write("/scalars", "dreb.Scalars", json!({ "values": values }))
    }

    fn log_marked(&mut self, path: &str, positions: &[f64], indices: &[usize]) -> Result<()> {
        self.write(
            &format!("/{path}"),
            "dreb.Marked",
            json!({ "indices": indices, "positions": select_points(positions, indices) }),
        )
    }

    fn log_metadata(&mut self, name: &str, entries: &[(&str, &str)]) -> Result<()> {
        let metadata = Metadata {
            name: name.to_owned(),
            metadata: entries
                .iter()
                .map(|&(k, v)| (k.to_owned(), v.to_owned()))
                .collect(),
        };
        let path = self.path.clone();
        self.writer()?
            .write_metadata(&metadata)
            .map_err(|e| recording_error(&path, e))
    }

    fn flush(&mut self) -> Result<()> {
        let path = self.path.clone();
        self.writer()?
            .flush()
            .map_err(|e| recording_error(&path, e))
    }

    fn finish(&mut self) -> Result<()> {
        let Some(mut writer) = self.writer.take() else {
            return Ok(());
        };
        writer
            .finish()
            .map_err(|e| recording_error(&self.path, e))?;
        // `finish` flushes the chunk writer but the buffer on top of the
        // file is flushed here, so that its errors are seen.
        let mut file = writer.into_inner();
        std::io::Write::flush(&mut file).map_err(|e| Error::io(&self.path, e))
    }

    fn outputs(&self) -> Vec<PathBuf> {
        vec![self.path.clone()]
    }
}

/// Seconds to whole nanoseconds, clamped at 0 (MCAP times are unsigned).
fn nanoseconds(seconds: f64) -> u64 {
    (seconds * 1e9).round().max(0.0) as u64
}

fn recording_error(path: &Path, e: mcap::McapError) -> Error {
    // `McapError::Io` only says "I/O error …": its source says which
    // (e.g. "No space left on device").
    let mut message = e.to_string();
    let mut source = std::error::Error::source(&e);
    while let Some(cause) = source {
        message = format!("{message}: {cause}");
        source = cause.source();
    }
    Error::Recording {
        path: path.to_owned(),
        message,
    }
}

/// The JSON Schema of each message type.
fn schema_json(name: &str) -> Value {
    let number = json!({ "type": ["number", "null"] });
    let point = json!({ "type": "array", "items": number, "minItems": 3, "maxItems": 3 });
    let points = json!({ "type": "array", "items": point });
    let (description, properties, required): (&str, Value, &[&str]) = match name {
        "dreb.MeshFaces" => (
            "Triangles of a mesh: vertex indices from 0, counter-clockwise",
            json!({ "faces": { "type": "array", "items": {
                "type": "array", "items": { "type": "integer", "minimum": 0 },
                "minItems": 3, "maxItems": 3 } } }),
            &["faces"],
        ),
        "dreb.MeshPositions" => (
            "Vertex positions of a mesh, in the order of its faces' indices",
            json!({ "positions": points }),
            &["positions"],
        ),
        "dreb.Points" => (
            "A point set and its drawing radius",
            json!({ "positions": points, "radius": number }),
            &["positions"],
        ),
        "dreb.Marked" => (
            "Marked vertices (e.g. pinned) of a mesh or point set and their positions",
            json!({
                "indices": { "type": "array", "items": { "type": "integer", "minimum": 0 } },
                "positions": points,
            }),
            &["indices", "positions"],
        ),
        "dreb.ScalarField" => (
            "One value per vertex and the range its colours span",
            json!({
                "values": { "type": "array", "items": number },
                "range": { "type": "array", "items": number, "minItems": 2, "maxItems": 2 },
            }),
            &["values", "range"],
        ),
        "dreb.Scalars" => (
            "Named scalars of one step (energies, iteration counts, residuals)",
            json!({ "values": { "type": "object", "additionalProperties": number } }),
            &["values"],
        ),
        _ => unreachable!("no schema named {name}"),
    };
    let mut properties = properties;
    properties["step"] = json!({ "type": "integer", "minimum": 0 });
    properties["sim_time"] = json!({ "type": "number", "description": "simulated time (s)" });
    let mut required: Vec<&str> = required.to_vec();
    required.extend(["step", "sim_time"]);
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": name,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
    })
}
