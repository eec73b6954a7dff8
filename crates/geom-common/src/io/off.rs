//! Object File Format (OFF), read strictly.
//!
//! A small hand-written reader: the one crate for OFF (`off-rs`) stores
//! coordinates as `f32`, which would change every coordinate of a file by
//! rounding. The accepted layout, one record per line, with blank lines and
//! `#` comment lines allowed anywhere:
//!
//! ```text
//! OFF
//! <vertices> <faces> [<edges>]
//! x y z                        (one line per vertex)
//! 3 i j k [colour components]  (one line per face, 0-based indices)
//! ```
//!
//! The counts may also follow `OFF` on its line. Variants with other
//! keywords (`COFF`, `NOFF`, `4OFF`, …) and faces that are not triangles are
//! rejected, as is anything after the last face.

use std::path::Path;

use nalgebra::Vector3;

use super::{RawMesh, parse_error, read_text};
use crate::error::Result;
use crate::mesh::TriMesh;

/// Reads an OFF file as a validated mesh (triangles only; colours ignored).
pub fn read_off(path: impl AsRef<Path>) -> Result<TriMesh> {
    let path = path.as_ref();
    read_off_raw(path)?.try_into_mesh_of(path)
}

/// Reads an OFF file without validating the mesh.
pub(super) fn read_off_raw(path: &Path) -> Result<RawMesh> {
    let text = read_text(path)?;
    // Records: (1-based line, its tokens), comments and blank lines dropped.
    let mut records = text
        .lines()
        .enumerate()
        .map(|(i, line)| (i + 1, line.split_whitespace().collect::<Vec<_>>()))
        .filter(|(_, tokens)| tokens.first().is_some_and(|t| !t.starts_with('#')));
    let end_of_file = |what: &str| parse_error(path, "end of file", format!("expected {what}"));

    let (line, header) = records
        .next()
        .ok_or_else(|| end_of_file("the `OFF` header"))?;
    if header[0] != "OFF" {
        return Err(parse_error(
            path,
            format!("line {line}"),
            format!("expected the header `OFF`, found `{}`", header[0]),
        ));
    }
    let (line, counts) = if header.len() > 1 {
        (line, header[1..].to_vec())
    } else {
        records
            .next()
            .ok_or_else(|| end_of_file("the vertex and face counts"))?
    };
    let counts_error = || {
        parse_error(
            path,
            format!("line {line}"),
            "expected `<vertices> <faces> [<edges>]` as non-negative integers",
        )
    };
    if !(2..=3).contains(&counts.len()) {
        return Err(counts_error());
    }
    let counts: Vec<usize> = counts
        .iter()
        .map(|t| t.parse())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| counts_error())?;
    let (num_vertices, num_faces) = (counts[0], counts[1]);

    // Counts come from the file: reserve no more than the text can hold.
    let mut positions = Vec::with_capacity(num_vertices.min(text.len() / 6));
    for vertex in 0..num_vertices {
        let (line, tokens) = records
            .next()
            .ok_or_else(|| end_of_file(&format!("vertex {vertex} of {num_vertices}")))?;
        let error = |message: String| {
            parse_error(
                path,
                format!("line {line}"),
                format!("vertex {vertex}: {message}"),
            )
        };
        if tokens.len() != 3 {
            return Err(error(format!(
                "expected 3 coordinates, found {} values",
                tokens.len()
            )));
        }
        let mut p = [0.0; 3];
        for (c, token) in p.iter_mut().zip(&tokens) {
            *c = token
                .parse()
                .map_err(|_| error(format!("`{token}` is not a number")))?;
        }
        positions.push(Vector3::from(p));
    }

    let mut faces = Vec::with_capacity(num_faces.min(text.len() / 8));
    for face in 0..num_faces {
        let (line, tokens) = records
            .next()
            .ok_or_else(|| end_of_file(&format!("face {face} of {num_faces}")))?;
        let error = |message: String| {
            parse_error(
                path,
                format!("line {line}"),
                format!("face {face}: {message}"),
            )
        };
        match tokens[0].parse::<usize>() {
            Ok(3) if tokens.len() >= 4 => {}
            Ok(3) => return Err(error("expected 3 vertex indices".into())),
            Ok(n) => {
                return Err(error(format!(
                    "has {n} vertices; only triangles are read (triangulate the mesh first)"
                )));
            }
            Err(_) => {
                return Err(error(format!("`{}` is not a vertex count", tokens[0])));
            }
        }
        let mut tri = [0; 3];
        for (v, token) in tri.iter_mut().zip(&tokens[1..4]) {
            *v = token
                .parse::<usize>()
                .ok()
                .filter(|&v| v < num_vertices)
                .ok_or_else(|| {
                    error(format!(
                        "vertex index `{token}` is not in 0..{num_vertices}"
                    ))
                })?;
        }
        faces.push(tri);
    }

    if let Some((line, _)) = records.next() {
        return Err(parse_error(
            path,
            format!("line {line}"),
            format!("unexpected content after the last of {num_faces} faces"),
        ));
    }
    Ok(RawMesh {
        positions,
        faces,
        tex_coords: None,
    })
}
