//! `dreb mesh info FILE`: counts, topology and every validation problem.

use std::path::Path;
use std::process::ExitCode;

use anyhow::Result;
use geom_common::{TriMesh, io};
use serde::Serialize;

/// What `mesh info` reports. Topological quantities are present only for a
/// valid mesh.
#[derive(Debug, Serialize)]
struct MeshInfo {
    file: String,
    vertices: usize,
    faces: usize,
    unreferenced_vertices: usize,
    texture_coordinates: Option<usize>,
    valid: bool,
    problems: Vec<String>,
    topology: Option<TopologyInfo>,
}

#[derive(Debug, Serialize)]
struct TopologyInfo {
    edges: usize,
    components: usize,
    boundary_loops: Vec<usize>,
    euler_characteristic: i64,
    genus: i64,
    bounding_box: [[f64; 3]; 2],
    area: f64,
    /// Enclosed volume, for closed meshes.
    volume: Option<f64>,
}

/// Prints the report; exit code 1 when the mesh is invalid.
pub fn mesh_info(path: &Path, json: bool) -> Result<ExitCode> {
    let raw = io::read_mesh_unvalidated(path)?;
    let validation = TriMesh::validate(&raw.positions, &raw.faces);
    let mut info = MeshInfo {
        file: path.display().to_string(),
        vertices: raw.positions.len(),
        faces: raw.faces.len(),
        unreferenced_vertices: validation.unreferenced_vertices.len(),
        texture_coordinates: raw.tex_coords.as_ref().map(|t| t.uvs.len()),
        valid: validation.is_valid() && !raw.faces.is_empty(),
        problems: validation
            .problems
            .iter()
            .map(ToString::to_string)
            .collect(),
        topology: None,
    };
    if raw.faces.is_empty() {
        info.problems.push("the mesh has no faces".into());
    }
    if info.valid {
        let mesh = TriMesh::try_new(raw.positions, raw.faces)?;
        let topology = mesh.topology();
        let (lo, hi) = mesh.bounding_box();
        let closed = topology.boundary_loops().is_empty();
        info.topology = Some(TopologyInfo {
            edges: topology.edges().len(),
            components: topology.num_components(),
            boundary_loops: topology.boundary_loops().iter().map(Vec::len).collect(),
            euler_characteristic: topology.euler_characteristic(),
            genus: topology.genus(),
            bounding_box: [[lo.x, lo.y, lo.z], [hi.x, hi.y, hi.z]],
            area: mesh.area(),
            volume: closed.then(|| mesh.signed_volume()),
        });
    }
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&info).expect("the report serialises")
        );
    } else {
        print_text(&info);
    }
    Ok(if info.valid {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Problems printed in text mode before the rest is summarised.
const MAX_PRINTED_PROBLEMS: usize = 50;

fn print_text(info: &MeshInfo) {
    println!("file:                  {}", info.file);
    println!("vertices:              {}", info.vertices);
    println!("faces:                 {}", info.faces);
    if let Some(t) = &info.topology {
        println!("edges:                 {}", t.edges);
        println!("components:            {}", t.components);
        let loops: Vec<String> = t.boundary_loops.iter().map(ToString::to_string).collect();
        if loops.is_empty() {
            println!("boundary loops:        0 (closed)");
        } else {
            println!(
                "boundary loops:        {} (vertices per loop: {})",
                loops.len(),
                loops.join(", ")
            );
        }
        println!("euler characteristic:  {}", t.euler_characteristic);
        println!("genus:                 {}", t.genus);
        println!(
            "bounding box:          [{:.6}, {:.6}, {:.6}] to [{:.6}, {:.6}, {:.6}]",
            t.bounding_box[0][0],
            t.bounding_box[0][1],
            t.bounding_box[0][2],
            t.bounding_box[1][0],
            t.bounding_box[1][1],
            t.bounding_box[1][2]
        );
        println!("area:                  {:.6e}", t.area);
        if let Some(v) = t.volume {
            println!("volume:                {v:.6e}");
        }
    }
    match info.texture_coordinates {
        Some(n) => println!("texture coordinates:   {n}"),
        None => println!("texture coordinates:   none"),
    }
    if info.unreferenced_vertices > 0 {
        println!(
            "warning: {} unreferenced vertices (dropped by solvers on request)",
            info.unreferenced_vertices
        );
    }
    if info.valid {
        println!("valid:                 yes");
    } else {
        println!(
            "valid:                 no ({} problems)",
            info.problems.len()
        );
        for p in info.problems.iter().take(MAX_PRINTED_PROBLEMS) {
            println!("  problem: {p}");
        }
        if info.problems.len() > MAX_PRINTED_PROBLEMS {
            println!(
                "  … and {} more (use --json for all)",
                info.problems.len() - MAX_PRINTED_PROBLEMS
            );
        }
    }
}
