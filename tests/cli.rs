//! `dreb validate` and `dreb run` on scene files: good scenes pass, bad ones
//! give a clear message and a non-zero exit code, never a panic.

use dreb_tests::{dreb, dreb_in, repo_root, test_scene};

fn validate(scene: &str, extra: &[&str]) -> dreb_tests::Output {
    let path = test_scene(scene);
    let mut args = vec!["validate", path.to_str().expect("UTF-8 path")];
    args.extend_from_slice(extra);
    dreb(&args)
}

#[test]
fn every_shipped_scene_validates() {
    let mut scenes: Vec<_> = std::fs::read_dir(repo_root().join("scenes"))
        .expect("scenes/ exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    scenes.sort();
    assert!(scenes.len() >= 20, "{} scenes", scenes.len());
    for scene in &scenes {
        let out = dreb(&["validate", scene.to_str().expect("UTF-8 path")]);
        out.expect_code(0);
        assert!(
            out.stdout.contains(": valid "),
            "{}: {}",
            scene.display(),
            out.stdout
        );
    }
}

#[test]
fn good_scenes_of_every_kind_validate() {
    let out = validate("shell_grid.toml", &[]);
    out.expect_code(0);
    // An 8 × 4 grid: 9 · 5 vertices, 2 · 32 faces.
    assert!(
        out.stdout
            .contains("valid shell scene `shell_grid` (mesh with 45 vertices and 64 faces)"),
        "{}",
        out.stdout
    );

    let out = validate("isometry_plane.toml", &[]);
    out.expect_code(0);
    assert!(
        out.stdout.contains(
            "valid isometry scene `isometry_plane` (mesh with 961 vertices and 1800 faces)"
        ),
        "{}",
        out.stdout
    );

    let out = validate("veo_sphere.toml", &[]);
    out.expect_code(0);
    let points: f64 = out
        .stdout
        .split("valid veo scene `veo_sphere` (")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no point count in {}", out.stdout));
    // One jittered sample per cell of spacing 0.2 kept inside the unit
    // sphere's inscribed polyhedron: about (4π/3) / 0.2³ ≈ 524 points, with
    // a binomial spread of about √524 ≈ 23; 4σ bounds.
    assert!((430.0..=620.0).contains(&points), "{points} points");
}

/// Runs `validate` on a bad scene and returns its stderr after checking the
/// exit code and the `error:` prefix.
fn rejected(scene: &str, extra: &[&str]) -> String {
    let out = validate(scene, extra);
    out.expect_code(1);
    assert!(out.stderr.starts_with("error: "), "{}", out.stderr);
    assert!(
        out.stderr.contains(scene),
        "the message names the file: {}",
        out.stderr
    );
    out.stderr
}

#[test]
fn malformed_toml_names_the_line() {
    let err = rejected("malformed.toml", &[]);
    assert!(
        err.contains("invalid TOML") && err.contains("line 3"),
        "{err}"
    );
}

/// The operating system's message for a file that does not exist, as
/// `std::io::Error` prints it on this platform.
fn not_found_message(path: &std::path::Path) -> String {
    std::fs::read(path)
        .expect_err("the file does not exist")
        .to_string()
}

#[test]
fn missing_mesh_file_is_named() {
    let err = rejected("missing_mesh.toml", &[]);
    assert!(err.contains("does_not_exist.obj"), "{err}");
    let os = not_found_message(&test_scene("meshes/does_not_exist.obj"));
    assert_eq!(err.matches(&os).count(), 1, "the OS message once: {err}");
}

#[test]
fn missing_input_file_prints_the_os_message_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("x.ply");
    let out = dreb(&["mesh", "info", missing.to_str().unwrap()]);
    out.expect_code(1);
    let os = not_found_message(&missing);
    assert_eq!(
        out.stderr.trim_end(),
        format!("error: {}: {os}", missing.display()),
        "the file once, the OS message once"
    );
}

#[test]
fn nan_in_an_ascii_ply_names_the_file_vertex_and_property() {
    let dir = tempfile::tempdir().unwrap();
    let header = |faces: usize| {
        format!(
            "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
             property float z\n{}end_header\n",
            if faces > 0 {
                format!("element face {faces}\nproperty list uchar int vertex_indices\n")
            } else {
                String::new()
            }
        )
    };
    let write = |name: &str, text: String| std::fs::write(dir.path().join(name), text).unwrap();
    write("points.ply", header(0) + "0 0 0\n1 0 0\n0 1 0\n0 0 nan\n");
    write(
        "mesh.ply",
        header(2) + "0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n",
    );
    let nan_mesh = std::fs::read_to_string(dir.path().join("mesh.ply"))
        .unwrap()
        .replace("1 1 0", "1 NaN 0");
    write("nan_mesh.ply", nan_mesh);
    write(
        "points.toml",
        "kind = \"veo\"\n[points]\ntype = \"file\"\npath = \"points.ply\"\n\
         [material]\nyoung = 5e4\npoisson = 0.3\n"
            .into(),
    );
    let shell = |mesh: &str| {
        format!(
            "kind = \"shell\"\n[mesh]\ntype = \"file\"\npath = \"{mesh}\"\n\
             [material]\nthickness = 1e-3\nyoung = 1e6\npoisson = 0.3\ndensity = 1000.0\n\
             [time]\ndt = 1e-3\nduration = 0.01\n"
        )
    };
    write("mesh.toml", shell("mesh.ply"));
    write("nan_mesh.toml", shell("nan_mesh.ply"));
    let validate = |scene: &str| dreb_in(dir.path(), &["validate", scene]);

    // The same mesh without the NaN is valid: the error is the NaN's.
    validate("mesh.toml").expect_code(0);
    for (scene, file, vertex, property) in [
        ("points.toml", "points.ply", "vertex 3", "z = NaN"),
        ("nan_mesh.toml", "nan_mesh.ply", "vertex 2", "y = NaN"),
    ] {
        let out = validate(scene);
        out.expect_code(1);
        for expected in [file, vertex, property, "non-finite coordinate"] {
            assert!(out.stderr.contains(expected), "{expected}: {}", out.stderr);
        }
    }
}

#[test]
fn non_manifold_mesh_is_rejected_with_the_vertex() {
    let err = rejected("non_manifold.toml", &[]);
    assert!(
        err.contains("arcsim_robe.obj") && err.contains("non-manifold"),
        "{err}"
    );
    assert!(err.contains("and 4 more problems"), "{err}");
}

#[test]
fn out_of_range_values_name_the_key_path() {
    let err = rejected("poisson_out_of_range.toml", &[]);
    assert!(err.contains("`material.poisson` = 0.6"), "{err}");
    let err = rejected("negative_dt.toml", &[]);
    assert!(err.contains("`time.dt` = -0.001"), "{err}");
}

#[test]
fn pins_must_name_existing_vertices() {
    let err = rejected("pin_out_of_range.toml", &[]);
    assert!(
        err.contains("`pins.vertices` names vertex 45, but the mesh has 45 vertices"),
        "{err}"
    );
}

#[test]
fn unknown_keys_are_rejected_with_their_path() {
    let err = rejected("unknown_key.toml", &[]);
    assert!(
        err.contains("key `material.young_modulus`: unknown field `young_modulus`"),
        "{err}"
    );
    let err = rejected("unknown_mesh_key.toml", &[]);
    assert!(
        err.contains("key `mesh`") && err.contains("unknown field `spacing`"),
        "{err}"
    );
    let err = rejected("unknown_kind.toml", &[]);
    assert!(err.contains("unknown kind `membrane`"), "{err}");
}

#[test]
fn overrides_are_applied_and_checked() {
    let out = validate("shell_grid.toml", &["--set", "mesh.nx=10"]);
    out.expect_code(0);
    assert!(
        out.stdout.contains("mesh with 55 vertices and 80 faces"),
        "{}",
        out.stdout
    );

    let err = rejected("shell_grid.toml", &["--set", "material.poisson=0.5"]);
    assert!(err.contains("`material.poisson` = 0.5"), "{err}");
    let err = rejected("shell_grid.toml", &["--set", "material.colour=red"]);
    assert!(err.contains("unknown field `colour`"), "{err}");
    let err = rejected("shell_grid.toml", &["--set", "material.thickness"]);
    assert!(err.contains("KEY.PATH=VALUE"), "{err}");
}

#[test]
fn run_writes_the_resolved_scene_and_a_report() {
    let dir = tempfile::tempdir().expect("temporary folder");
    let out_dir = dir.path().join("run");
    let scene = test_scene("shell_grid.toml");
    let out = dreb(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--set",
        "material.thickness=2e-3",
    ]);
    out.expect_code(0);
    assert!(out.stdout.contains("run finished"), "{}", out.stdout);

    let resolved = std::fs::read_to_string(out_dir.join("scene.toml")).expect("scene.toml");
    assert!(
        resolved.starts_with("kind = \"shell\"\nname = \"shell_grid\""),
        "{resolved}"
    );
    assert!(
        resolved.contains("thickness = 0.002"),
        "override kept: {resolved}"
    );
    assert!(
        resolved.contains("diagonals = \"alternating\""),
        "{resolved}"
    );

    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out_dir.join("report.json")).expect("report"),
    )
    .expect("report.json is JSON");
    assert_eq!(report["status"], "completed");
    assert_eq!(report["kind"], "shell");
    assert_eq!(report["geometry"]["vertices"], 45);
    assert!(report["error"].is_null());
    // The rest mesh is its own equilibrium: the symmetry-breaking
    // perturbation (1e-4 of an edge) relaxes back to zero energy.
    let last = &report["result"]["solver"]["final"];
    let energy =
        last["stretching_energy"].as_f64().unwrap() + last["bending_energy"].as_f64().unwrap();
    assert!(energy < 1e-15, "{energy:e}");

    // The resolved scene is itself a valid scene, runnable from anywhere.
    let out = dreb_in(
        dir.path(),
        &["validate", out_dir.join("scene.toml").to_str().unwrap()],
    );
    out.expect_code(0);

    // The folder now exists: a second run refuses it unless --force.
    let again = dreb(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    again.expect_code(1);
    assert!(again.stderr.contains("already exists"), "{}", again.stderr);
    let forced = dreb(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--force",
    ]);
    forced.expect_code(0);
}

#[test]
fn resolved_paths_are_absolute() {
    let dir = tempfile::tempdir().expect("temporary folder");
    let out_dir = dir.path().join("run");
    let scene = test_scene("isometry_plane.toml");
    dreb(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--set",
        "time.duration=1e-3",
        "--record",
        "none",
    ])
    .expect_code(0);
    let resolved = std::fs::read_to_string(out_dir.join("scene.toml")).expect("scene.toml");
    let table: toml::Table = resolved.parse().expect("resolved scene is TOML");
    let path = table["mesh"]["path"].as_str().expect("mesh.path");
    assert!(std::path::Path::new(path).is_absolute(), "{path}");
    assert!(std::path::Path::new(path).exists(), "{path}");
    // The tolerance default and the given values are all present.
    assert_eq!(table["projection"]["max_iterations"].as_integer(), Some(3));
}
