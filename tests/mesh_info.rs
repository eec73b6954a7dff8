//! `dreb mesh info` on every mesh shipped in `scenes/meshes/`.
//!
//! Vertex, face and boundary-loop counts are those of `scenes/meshes/SOURCES.md`
//! (the meshes' published sizes). Genus is known from what each object is (a
//! bunny is a sphere, a torus has genus 1, a shirt is a sphere with four
//! holes), and edge counts follow from Euler's formula, E = V + F − χ with
//! χ = 2c − 2g − b, so they check the edge extraction independently.

use dreb_tests::{dreb, mesh, mesh_info_json};

struct Expected {
    file: &'static str,
    vertices: u64,
    faces: u64,
    boundary_loops: u64,
    genus: i64,
    unreferenced: u64,
}

const VALID: &[Expected] = &[
    Expected {
        file: "libigl_bunny.off",
        vertices: 3485,
        faces: 6966,
        boundary_loops: 0,
        genus: 0,
        unreferenced: 0,
    },
    Expected {
        file: "libigl_armadillo.obj",
        vertices: 43243,
        faces: 86482,
        boundary_loops: 0,
        genus: 0,
        unreferenced: 0,
    },
    Expected {
        file: "pbd_bunny_10k.obj",
        vertices: 5002,
        faces: 10000,
        boundary_loops: 0,
        genus: 0,
        unreferenced: 0,
    },
    Expected {
        file: "pbd_torus.obj",
        vertices: 400,
        faces: 800,
        boundary_loops: 0,
        genus: 1,
        unreferenced: 0,
    },
    Expected {
        file: "pbd_sphere.obj",
        vertices: 382,
        faces: 760,
        boundary_loops: 0,
        genus: 0,
        unreferenced: 0,
    },
    Expected {
        file: "pbd_plane_30x30.obj",
        vertices: 961,
        faces: 1800,
        boundary_loops: 1,
        genus: 0,
        unreferenced: 0,
    },
    Expected {
        file: "pbd_plane_50x50.obj",
        vertices: 2601,
        faces: 5000,
        boundary_loops: 1,
        genus: 0,
        unreferenced: 0,
    },
    Expected {
        file: "c3d_stanford-bunny.obj",
        vertices: 35947,
        faces: 69451,
        boundary_loops: 5,
        genus: 0,
        unreferenced: 1113,
    },
    Expected {
        file: "c3d_spot.obj",
        vertices: 2930,
        faces: 5856,
        boundary_loops: 0,
        genus: 0,
        unreferenced: 0,
    },
    Expected {
        file: "arcsim_square.obj",
        vertices: 88,
        faces: 150,
        boundary_loops: 1,
        genus: 0,
        unreferenced: 0,
    },
    Expected {
        file: "arcsim_disk.obj",
        vertices: 103,
        faces: 144,
        boundary_loops: 1,
        genus: 0,
        unreferenced: 0,
    },
    Expected {
        file: "arcsim_tshirt.obj",
        vertices: 330,
        faces: 604,
        boundary_loops: 4,
        genus: 0,
        unreferenced: 0,
    },
    Expected {
        file: "arcsim_dress3.obj",
        vertices: 248,
        faces: 428,
        boundary_loops: 4,
        genus: 0,
        unreferenced: 0,
    },
];

#[test]
fn valid_meshes_report_their_published_counts() {
    for e in VALID {
        let (code, info) = mesh_info_json(&mesh(e.file));
        assert_eq!(code, Some(0), "{}: {info:#}", e.file);
        assert_eq!(info["valid"], true, "{}", e.file);
        assert_eq!(info["vertices"], e.vertices, "{}", e.file);
        assert_eq!(info["faces"], e.faces, "{}", e.file);
        assert_eq!(info["unreferenced_vertices"], e.unreferenced, "{}", e.file);
        let t = &info["topology"];
        let loops = t["boundary_loops"].as_array().expect("loops").len() as u64;
        assert_eq!(loops, e.boundary_loops, "{}", e.file);
        assert_eq!(t["genus"], e.genus, "{}", e.file);
        let components = t["components"].as_i64().expect("components");
        let chi = 2 * components - 2 * e.genus - e.boundary_loops as i64;
        let referenced = (e.vertices - e.unreferenced) as i64;
        assert_eq!(
            t["edges"].as_i64(),
            Some(referenced + e.faces as i64 - chi),
            "{}: edge count against Euler's formula",
            e.file
        );
    }
}

#[test]
fn single_component_meshes_are_one_piece() {
    for file in [
        "libigl_bunny.off",
        "pbd_torus.obj",
        "arcsim_tshirt.obj",
        "pbd_sphere.obj",
    ] {
        let (_, info) = mesh_info_json(&mesh(file));
        assert_eq!(info["topology"]["components"], 1, "{file}");
    }
}

#[test]
fn closed_meshes_enclose_positive_volume() {
    // Outward orientation gives a positive divergence-theorem volume; the
    // sphere has radius 1, so its inscribed polyhedron's volume is just
    // below 4π/3.
    let (_, info) = mesh_info_json(&mesh("pbd_sphere.obj"));
    let volume = info["topology"]["volume"]
        .as_f64()
        .expect("closed mesh has a volume");
    let ball = 4.0 * std::f64::consts::PI / 3.0;
    assert!(volume < ball && volume > 0.95 * ball, "volume {volume}");
}

#[test]
fn garments_keep_their_sewing_patterns() {
    for file in ["arcsim_tshirt.obj", "arcsim_dress3.obj"] {
        let (_, info) = mesh_info_json(&mesh(file));
        let uvs = info["texture_coordinates"].as_u64().unwrap_or(0);
        assert!(uvs > 0, "{file} lost its texture coordinates");
    }
}

#[test]
fn robe_is_reported_non_manifold_with_exit_code_1() {
    let (code, info) = mesh_info_json(&mesh("arcsim_robe.obj"));
    assert_eq!(code, Some(1));
    assert_eq!(info["valid"], false);
    assert_eq!(info["vertices"], 523);
    assert_eq!(info["faces"], 940);
    let problems: Vec<&str> = info["problems"]
        .as_array()
        .expect("problems")
        .iter()
        .map(|p| p.as_str().expect("string"))
        .collect();
    let non_manifold = problems
        .iter()
        .filter(|p| p.contains("non-manifold"))
        .count();
    assert_eq!(non_manifold, 5, "{problems:#?}");
    assert!(
        problems.iter().all(|p| p.starts_with("vertex ")),
        "{problems:#?}"
    );
}

#[test]
fn text_report_names_problems_and_exits_1() {
    let out = dreb(&["mesh", "info", mesh("arcsim_robe.obj").to_str().unwrap()]);
    out.expect_code(1);
    assert!(
        out.stdout
            .contains("valid:                 no (5 problems)"),
        "{}",
        out.stdout
    );
    assert!(out.stdout.contains("is non-manifold"), "{}", out.stdout);
}

#[test]
fn text_report_of_a_valid_mesh() {
    let out = dreb(&["mesh", "info", mesh("pbd_torus.obj").to_str().unwrap()]);
    out.expect_code(0);
    for line in [
        "vertices:              400",
        "edges:                 1200",
        "genus:                 1",
        "valid:                 yes",
    ] {
        assert!(
            out.stdout.contains(line),
            "missing `{line}` in\n{}",
            out.stdout
        );
    }
}

#[test]
fn unreadable_files_give_a_clear_error() {
    let out = dreb(&["mesh", "info", "no/such/mesh.obj"]);
    out.expect_code(1);
    assert!(out.stderr.starts_with("error: "), "{}", out.stderr);
    assert!(out.stderr.contains("no/such/mesh.obj"), "{}", out.stderr);

    let out = dreb(&["mesh", "info", mesh("SOURCES.md").to_str().unwrap()]);
    out.expect_code(1);
    assert!(out.stderr.contains("SOURCES.md"), "{}", out.stderr);
}
