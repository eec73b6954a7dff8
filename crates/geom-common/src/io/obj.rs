//! Wavefront OBJ, read with `tobj`.
//!
//! `tobj` parses the file, but it renumbers vertices per object in order of
//! first use (dropping unreferenced vertices and splitting vertices shared by
//! two groups), reports errors without line numbers, and overflows on some
//! out-of-range relative indices. So before `tobj` runs, a scan of the face
//! records checks every index and remembers, per face, the file's own vertex
//! and texture indices and its line. `tobj` then reads the file with one
//! extra group appended that touches every `v` and `vt` in file order, which
//! yields all positions and texture coordinates unrenumbered; the faces
//! `tobj` returns are checked against the scan, corner by corner.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use nalgebra::{Vector2, Vector3};

use super::{Exact, RawMesh, create, parse_error, read_text};
use crate::error::{Error, Result};
use crate::mesh::{TexCoords, TriMesh};

/// The name of the group appended to the file to list every vertex.
const ALL_VERTICES_GROUP: &str = "dreb-geom-common-all-vertices";

/// Reads an OBJ file as a validated mesh.
///
/// Objects and groups merge into one mesh (OBJ indices are global to the
/// file, so no offsets are needed); faces must be triangles; texture
/// coordinates are kept when every face has them; normals and materials are
/// ignored.
pub fn read_obj(path: impl AsRef<Path>) -> Result<TriMesh> {
    let path = path.as_ref();
    read_obj_raw(path)?.try_into_mesh_of(path)
}

/// Writes `mesh` as OBJ: `v` lines with exactly round-tripping coordinates,
/// `vt` lines and `f a/ta b/tb c/tc` when the mesh has texture coordinates,
/// otherwise `f a b c`.
pub fn write_obj(path: impl AsRef<Path>, mesh: &TriMesh) -> Result<()> {
    let path = path.as_ref();
    let mut text = String::new();
    // Writing into a String cannot fail.
    let _ = writeln!(
        text,
        "# written by dreb geom-common: {} vertices, {} faces",
        mesh.num_vertices(),
        mesh.num_faces()
    );
    for p in mesh.positions() {
        let _ = writeln!(text, "v {} {} {}", Exact(p.x), Exact(p.y), Exact(p.z));
    }
    match mesh.tex_coords() {
        Some(tex) => {
            for uv in &tex.uvs {
                let _ = writeln!(text, "vt {} {}", Exact(uv.x), Exact(uv.y));
            }
            for (f, t) in mesh.faces().iter().zip(&tex.faces) {
                let _ = writeln!(
                    text,
                    "f {}/{} {}/{} {}/{}",
                    f[0] + 1,
                    t[0] + 1,
                    f[1] + 1,
                    t[1] + 1,
                    f[2] + 1,
                    t[2] + 1
                );
            }
        }
        None => {
            for f in mesh.faces() {
                let _ = writeln!(text, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
            }
        }
    }
    let mut out = create(path)?;
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(|e| Error::io(path, e))
}

/// What the scan of the face records found.
struct FaceScan {
    /// Number of `v`, `vt` and `vn` records.
    num_positions: usize,
    num_uvs: usize,
    /// Faces with the file's 0-based vertex indices.
    faces: Vec<[usize; 3]>,
    /// Per face, its texture indices, if any face has them (then all do).
    tex_faces: Option<Vec<[usize; 3]>>,
    /// Per face, its 1-based line.
    lines: Vec<usize>,
}

/// Reads an OBJ file without validating the mesh.
pub(super) fn read_obj_raw(path: &Path) -> Result<RawMesh> {
    let text = read_text(path)?;
    let scan = scan_faces(path, &text)?;
    // The update names the fields that exist only with tobj's `merging` and
    // `reordering` features, which another crate may switch on.
    #[allow(clippy::needless_update)]
    let options = tobj::LoadOptions {
        single_index: false,
        triangulate: false,
        ignore_points: false,
        ignore_lines: false,
        ..Default::default()
    };

    let text_len = text.len();
    let mut input = text;
    append_all_vertices_group(&mut input, scan.num_positions, scan.num_uvs);
    let (mut models, _) = tobj::load_obj_buf(&mut input.as_bytes(), &options, ignore_materials)
        .map_err(|e| match locate_tobj_error(&input[..text_len], &options) {
            Some((line, record)) => {
                parse_error(path, format!("line {line}"), format!("{e}: `{record}`"))
            }
            None => parse_error(path, "the file", e.to_string()),
        })?;

    let inconsistent = |location: String, what: &str| {
        parse_error(
            path,
            location,
            format!("tobj and the face scan disagree: {what} (please report this file)"),
        )
    };
    let (positions, uvs) = if scan.num_positions == 0 {
        (Vec::new(), Vec::new())
    } else {
        let all = models
            .pop()
            .filter(|m| m.name == ALL_VERTICES_GROUP)
            .ok_or_else(|| inconsistent("the file".into(), "vertex list missing"))?;
        let positions: Vec<Vector3<f64>> = all
            .mesh
            .positions
            .chunks_exact(3)
            .map(|c| Vector3::new(c[0], c[1], c[2]))
            .collect();
        let uvs: Vec<Vector2<f64>> = all
            .mesh
            .texcoords
            .chunks_exact(2)
            .map(|c| Vector2::new(c[0], c[1]))
            .collect();
        if positions.len() != scan.num_positions || uvs.len() != scan.num_uvs {
            return Err(inconsistent("the file".into(), "vertex count"));
        }
        (positions, uvs)
    };

    // Corner k of the models, concatenated, is corner k % 3 of face k / 3.
    let mut corner = 0;
    for model in &models {
        let mesh = &model.mesh;
        for (k, &local) in mesh.indices.iter().enumerate() {
            let (face, c) = (corner / 3, corner % 3);
            let Some(&line) = scan.lines.get(face) else {
                return Err(inconsistent("the file".into(), "more faces"));
            };
            let local = local as usize;
            let global = scan.faces[face][c];
            if mesh.positions.get(3 * local..3 * local + 3)
                != Some(
                    &[
                        positions[global].x,
                        positions[global].y,
                        positions[global].z,
                    ][..],
                )
            {
                return Err(inconsistent(format!("line {line}"), "vertex position"));
            }
            if let Some(tex_faces) = &scan.tex_faces {
                let t = mesh.texcoord_indices.get(k).map(|&t| 2 * t as usize);
                let uv = uvs[tex_faces[face][c]];
                if t.and_then(|t| mesh.texcoords.get(t..t + 2)) != Some(&[uv.x, uv.y][..]) {
                    return Err(inconsistent(format!("line {line}"), "texture coordinate"));
                }
            }
            corner += 1;
        }
    }
    if corner != 3 * scan.faces.len() {
        return Err(inconsistent("the file".into(), "fewer faces"));
    }

    let tex_coords = scan.tex_faces.map(|faces| TexCoords { uvs, faces });
    Ok(RawMesh {
        positions,
        faces: scan.faces,
        tex_coords,
    })
}

/// MTL files are not read: materials mean nothing to the solvers.
fn ignore_materials(_: &Path) -> tobj::MTLLoadResult {
    Ok(Default::default())
}

/// Appends a group of point faces `f i/j` that uses every position and
/// texture coordinate once, in file order.
fn append_all_vertices_group(input: &mut String, num_positions: usize, num_uvs: usize) {
    if num_positions == 0 {
        return;
    }
    let _ = writeln!(input, "\ng {ALL_VERTICES_GROUP}");
    for i in 1..=num_positions.max(num_uvs) {
        let v = i.min(num_positions);
        if num_uvs == 0 {
            let _ = writeln!(input, "f {v}");
        } else {
            let _ = writeln!(input, "f {v}/{}", i.min(num_uvs));
        }
    }
}

/// The first line that `tobj` rejects when read on its own, with its text
/// (shortened). Face lines are skipped: the scan checked them, and alone
/// they refer to nothing.
fn locate_tobj_error<'t>(text: &'t str, options: &tobj::LoadOptions) -> Option<(usize, &'t str)> {
    text.lines().enumerate().find_map(|(i, line)| {
        let keyword = line.split_whitespace().next()?;
        if keyword == "f" {
            return None;
        }
        let record = line.trim();
        let shortened = record
            .char_indices()
            .nth(80)
            .map_or(record, |(end, _)| &record[..end]);
        tobj::load_obj_buf(&mut line.as_bytes(), options, ignore_materials)
            .is_err()
            .then_some((i + 1, shortened))
    })
}

/// Checks every face record and collects the faces with the file's indices.
fn scan_faces(path: &Path, text: &str) -> Result<FaceScan> {
    let mut counts = [0usize; 3];
    let mut faces = Vec::new();
    let mut tex_faces = Vec::new();
    let mut lines = Vec::new();
    // Whether the first face has texture coordinates, and its line.
    let mut textured: Option<(bool, usize)> = None;
    for (i, line) in text.lines().enumerate() {
        let number = i + 1;
        let error = |message: String| parse_error(path, format!("line {number}"), message);
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => counts[0] += 1,
            Some("vt") => counts[1] += 1,
            Some("vn") => counts[2] += 1,
            Some("l") => {
                return Err(error(
                    "polyline (`l`) records are not supported in a triangle mesh".into(),
                ));
            }
            Some("f") => {
                let face = faces.len();
                let corners: Vec<&str> = words.collect();
                if corners.len() != 3 {
                    return Err(error(format!(
                        "face {face} has {} corners; only triangles are read \
                         (triangulate the mesh first)",
                        corners.len()
                    )));
                }
                let mut vertices = [0; 3];
                let mut uvs = [None; 3];
                for (c, token) in corners.iter().enumerate() {
                    let parts: Vec<&str> = token.split('/').collect();
                    if parts.len() > 3 {
                        return Err(error(format!(
                            "face {face}: corner `{token}` has more than three indices"
                        )));
                    }
                    let resolve = |part: usize, kind: usize, what: &str| {
                        resolve_index(parts[part], counts[kind], what)
                            .map_err(|m| error(format!("face {face}: corner `{token}`: {m}")))
                    };
                    if parts[0].is_empty() {
                        return Err(error(format!(
                            "face {face}: corner `{token}` has no vertex index"
                        )));
                    }
                    vertices[c] = resolve(0, 0, "vertex")?;
                    if parts.get(1).is_some_and(|p| !p.is_empty()) {
                        uvs[c] = Some(resolve(1, 1, "texture coordinate")?);
                    }
                    if parts.get(2).is_some_and(|p| !p.is_empty()) {
                        resolve(2, 2, "normal")?;
                    }
                }
                let has_uvs = uvs.iter().all(Option::is_some);
                if !has_uvs && uvs.iter().any(Option::is_some) {
                    return Err(error(format!(
                        "face {face} has texture coordinates on some corners only"
                    )));
                }
                match textured {
                    None => textured = Some((has_uvs, number)),
                    Some((first, first_line)) if first != has_uvs => {
                        return Err(error(format!(
                            "face {face} {} texture coordinates but face 0 (line {first_line}) {}",
                            if has_uvs { "has" } else { "lacks" },
                            if first { "has" } else { "does not" },
                        )));
                    }
                    Some(_) => {}
                }
                faces.push(vertices);
                tex_faces.push(uvs.map(|t| t.unwrap_or(0)));
                lines.push(number);
            }
            _ => {}
        }
    }
    let textured = textured.is_some_and(|(t, _)| t);
    Ok(FaceScan {
        num_positions: counts[0],
        num_uvs: counts[1],
        faces,
        tex_faces: textured.then_some(tex_faces),
        lines,
    })
}

/// The 0-based index of an OBJ index token, among `defined` records of its
/// kind so far: `1..=defined` counts from the first, `-1..=-defined` back
/// from the last.
fn resolve_index(token: &str, defined: usize, what: &str) -> std::result::Result<usize, String> {
    let index: i64 = token
        .parse()
        .map_err(|_| format!("{what} index `{token}` is not an integer"))?;
    let resolved = match index {
        0 => {
            return Err(format!(
                "{what} index 0 is invalid (OBJ indices start at 1)"
            ));
        }
        i if i > 0 => usize::try_from(i - 1).ok().filter(|&i| i < defined),
        i => usize::try_from(i.unsigned_abs())
            .ok()
            .and_then(|back| defined.checked_sub(back)),
    };
    resolved.ok_or_else(|| {
        format!("{what} index {index} is out of range: {defined} defined before this line")
    })
}
