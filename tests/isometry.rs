//! `dreb run` on a small isometric locking square (thesis Fig. 3.1).

use dreb_tests::{dreb, repo_root, run_report, test_scene};

fn run(out: &std::path::Path, sets: &[&str]) -> serde_json::Value {
    let scene = repo_root().join("tests/scenes/isometry_square.toml");
    run_report(&scene, out, &["--record", "none"], sets)
}

#[test]
fn locking_square_runs_and_holds_its_constraints() {
    let dir = tempfile::tempdir().unwrap();
    let report = run(dir.path(), &[]);
    assert_falls_within_tolerance(&report);
    // Converged in ≤ 3 iterations per step on average.
    let solver = &report["result"]["solver"];
    assert!(
        solver["projection_iterations_mean"].as_f64().unwrap() <= 3.0,
        "{solver}"
    );
    assert!(dir.path().join("final.obj").exists());
}

/// The square ran its 100 steps, holds the tolerance 0.01, and its free edge
/// fell (0.1 s of gravity: about 5 cm for a free body; asserted > 2 cm).
fn assert_falls_within_tolerance(report: &serde_json::Value) {
    assert_eq!(report["status"], "completed", "{report}");
    assert_eq!(report["result"]["solver"]["steps_done"], 100);
    let analysis = &report["result"]["analysis"];
    assert!(
        analysis["max_principal_strain"].as_f64().unwrap() <= 1e-2,
        "{analysis}"
    );
    assert!(
        analysis["last_row_midpoint_sag"].as_f64().unwrap() > 0.02,
        "{analysis}"
    );
}

#[test]
fn geometric_stiffness_runs_from_the_scene_and_is_reported() {
    // `projection.geometric_stiffness = true`: the square runs its 100 steps
    // within the tolerance, falls like the default run (the free edge more
    // than 2 cm), and `result.solver` counts the factorisations of M + Δt² K̃
    // (none without the option).
    let dir = tempfile::tempdir().unwrap();
    let report = run(dir.path(), &["projection.geometric_stiffness=true"]);
    assert_falls_within_tolerance(&report);
    let solver = &report["result"]["solver"];
    assert!(
        solver["stiffness_factorisations"].as_u64().unwrap() > 0,
        "{solver}"
    );
    let plain = tempfile::tempdir().unwrap();
    let report = run(plain.path(), &[]);
    assert_eq!(report["result"]["solver"]["stiffness_factorisations"], 0);
}

#[test]
fn warp_weft_baseline_shears() {
    let dir = tempfile::tempdir().unwrap();
    let report = run(dir.path(), &["sheet.constraints=\"warp_weft\""]);
    assert_eq!(report["status"], "completed", "{report}");
    // Quad edges leave the diagonals free: after 0.1 s the MLS strain of the
    // result (measured 0.024) exceeds the tolerance 0.01 the edges are held
    // to, where the MLS run stays within it.
    let strain = report["result"]["analysis"]["max_principal_strain"]
        .as_f64()
        .unwrap();
    assert!(strain > 1.5e-2, "{strain}");
}

#[test]
fn sheet_dropped_on_a_ball_stays_outside() {
    let dir = tempfile::tempdir().unwrap();
    let scene = repo_root().join("tests/scenes/isometry_ball.toml");
    dreb(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
        "--force",
        "--record",
        "none",
    ])
    .expect_code(0);
    let text = std::fs::read_to_string(dir.path().join("report.json")).unwrap();
    let report: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(report["status"], "completed", "{report}");
    // Free fall for 0.15 s would drop the sheet by 0.11 m; the ball's top is
    // 0.02 m below it, so the sheet's centre stops there (the rim falls on).
    let mesh = std::fs::read_to_string(dir.path().join("final.obj")).unwrap();
    let centre: Vec<f64> = mesh
        .lines()
        .filter(|l| l.starts_with("v "))
        .nth(9 * 4 + 4)
        .unwrap()
        .split_whitespace()
        .skip(1)
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(centre[2] > -0.025 && centre[2] < 0.0, "{centre:?}");
}

/// `dreb run` of a scene in `scenes/` with overrides; the report.
fn run_scene(name: &str, out: &std::path::Path, sets: &[&str]) -> serde_json::Value {
    let scene = repo_root().join("scenes").join(format!("{name}.toml"));
    let report = run_report(&scene, out, &["--record", "none"], sets);
    assert_eq!(report["status"], "completed", "{report}");
    report
}

fn number(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("`{key}` is not a number in {v}"))
}

/// Vertex positions of an OBJ file.
fn obj_vertices(path: &std::path::Path) -> Vec<[f64; 3]> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            let c: Vec<f64> = l.split_whitespace().map(|v| v.parse().unwrap()).collect();
            [c[0], c[1], c[2]]
        })
        .collect()
}

#[test]
fn locking_square_pins_its_two_corners_at_any_resolution() {
    for n in ["6", "9"] {
        let dir = tempfile::tempdir().unwrap();
        let nx = format!("mesh.nx={n}");
        let ny = format!("mesh.ny={n}");
        let report = run_scene(
            "locking_square",
            dir.path(),
            &[&nx, &ny, "time.duration=0.05"],
        );
        let analysis = &report["result"]["analysis"];
        assert_eq!(analysis["pinned_samples"], 2, "{analysis}");
        // The pinned corners stay; the free edge falls (0.05 s of free fall
        // is 1.2 cm).
        let x = obj_vertices(&dir.path().join("final.obj"));
        let nx: usize = n.parse().unwrap();
        assert_eq!(x[0], [0.0, 0.0, 0.0]);
        assert_eq!(x[nx], [1.0, 0.0, 0.0]);
        assert!(
            number(analysis, "last_row_midpoint_sag") > 5e-3,
            "{analysis}"
        );
        assert!(number(analysis, "max_step_violation") <= 1e-2, "{analysis}");
    }
}

#[test]
fn drape_stays_outside_the_ball_and_falls() {
    let dir = tempfile::tempdir().unwrap();
    let report = run_scene(
        "drape_coarse_fine",
        dir.path(),
        &["mesh.nx=8", "mesh.ny=8", "time.duration=0.12"],
    );
    let analysis = &report["result"]["analysis"];
    // The contact constraints hold penetration to the tolerance (0.01) times
    // the mean edge length.
    let spacing = number(analysis, "mean_edge_length");
    assert!(
        number(analysis, "max_penetration") <= 1e-2 * spacing,
        "{analysis}"
    );
    // The ball's top is 2 cm below the sheet; in 0.12 s of free fall the
    // sheet would fall 7 cm: the centre stops on the ball, the rim falls on.
    assert!(number(analysis, "mean_height_change") < -0.02, "{analysis}");
    let x = obj_vertices(&dir.path().join("final.obj"));
    let centre = x[4 * 9 + 4];
    assert!(centre[2] > -0.03 && centre[2] < -0.01, "{centre:?}");
}

#[test]
fn cylinder_crush_closes_the_plates_within_tolerance() {
    // Ten steps of a 16 × 9 tube at tolerance 0.01, with the scene's deviator
    // pair (a full run at 10⁻³ needs the fallback every step once the tube
    // buckles: docs/isometry.md).
    let dir = tempfile::tempdir().unwrap();
    let report = run_scene(
        "cylinder_crush",
        dir.path(),
        &[
            "mesh.around=16",
            "mesh.along=8",
            "time.duration=0.01",
            "projection.tolerance=0.01",
        ],
    );
    let analysis = &report["result"]["analysis"];
    let offsets = analysis["obstacle_offsets"].as_array().unwrap();
    let gap = 1.0 + offsets[1][2].as_f64().unwrap() - offsets[0][2].as_f64().unwrap();
    // Two plates closing at 0.25 m/s each for 0.01 s.
    assert!((gap - 0.995).abs() < 1e-9, "{gap}");
    assert!(number(analysis, "max_step_violation") <= 1e-2, "{analysis}");
    let spacing = number(analysis, "mean_edge_length");
    let tol = 1e-2 * spacing;
    assert!(number(analysis, "max_penetration") <= tol, "{analysis}");
    // Every sample lies between the plates.
    let x = obj_vertices(&dir.path().join("final.obj"));
    assert!(
        x.iter()
            .all(|p| p[2] >= 0.0025 - tol && p[2] <= 0.9975 + tol)
    );
}

#[test]
fn clamped_cylinder_crush_holds_one_ring_and_moves_the_other() {
    // Ten steps of a 16 × 9 tube with its end rings in two pin groups: the
    // bottom ring stays at z = 0, the top one moves down at 0.5 m/s for
    // 0.01 s, to z = 0.995, exactly (pins are not projected).
    let dir = tempfile::tempdir().unwrap();
    let report = run_scene(
        "cylinder_crush_clamped",
        dir.path(),
        &["mesh.around=16", "mesh.along=8", "time.duration=0.01"],
    );
    let analysis = &report["result"]["analysis"];
    assert_eq!(number(analysis, "pinned_samples"), 32.0, "{analysis}");
    assert!(number(analysis, "max_step_violation") <= 1e-2, "{analysis}");
    let x = obj_vertices(&dir.path().join("final.obj"));
    let at = |z: f64| x.iter().filter(|p| (p[2] - z).abs() < 1e-12).count();
    assert_eq!(at(0.0), 16);
    assert_eq!(at(0.995), 16);
}

/// Length of the polyline through `points`.
fn polyline_length(points: &[[f64; 3]]) -> f64 {
    points
        .windows(2)
        .map(|w| {
            let d = [w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        })
        .sum()
}

#[test]
fn skin_on_a_compressed_substrate_wrinkles_across_the_compression() {
    // The whole scene (Fig. 3.6, uniaxial): the substrate shortens the
    // 0.2 m skin along x by 20 %.
    let dir = tempfile::tempdir().unwrap();
    let scene = repo_root().join("scenes/skin_wrinkles.toml");
    let report = run_report(
        &scene,
        dir.path(),
        &["--record", "frames", "--every", "100000"],
        &[],
    );
    assert_eq!(report["status"], "completed", "{report}");
    let analysis = &report["result"]["analysis"];
    assert!(
        number(analysis, "max_step_violation") <= 1.5e-2,
        "{analysis}"
    );
    // No triangle is stretched to twice its rest length (before the
    // 1-ring neighbourhoods and the 5 cm coupling lattice, single samples
    // spiked out and triangles stretched 8–24×).
    assert!(number(analysis, "max_triangle_stretch") < 1.0, "{analysis}");
    let rest = obj_vertices(&dir.path().join("frames/step_000000.obj"));
    let x = obj_vertices(&dir.path().join("final.obj"));
    let n = 25;
    assert_eq!(x.len(), n * n);
    // Straight wrinkles: the height depends on x only, so the column means
    // (over y) carry almost all of the height variance; a crumpled sheet
    // would leave them about 1/25 of it.
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let variance = |v: &[f64]| {
        let m = mean(v);
        v.iter().map(|z| (z - m) * (z - m)).sum::<f64>() / v.len() as f64
    };
    let z: Vec<f64> = x.iter().map(|p| p[2]).collect();
    let columns: Vec<f64> = (0..n)
        .map(|i| mean(&(0..n).map(|j| z[j * n + i]).collect::<Vec<_>>()))
        .collect();
    let ratio = variance(&columns) / variance(&z);
    assert!(ratio > 0.9, "column-mean variance ratio {ratio}");
    assert!(
        variance(&z).sqrt() > 4e-3,
        "wrinkle height {}",
        variance(&z).sqrt()
    );
    // Each row (a line along x) spans 80 % of its rest extent (± 0.02) but
    // keeps its rest length within 5 %: the compression went into wrinkles,
    // not strain (a flat compressed row would measure 0.8; single edges may
    // stretch more than the 1 % tolerance that holds for neighbourhood
    // averages, and the row measured 1.030 on 13 Dec 2026). The extent is
    // taken between the means of the two samples at each end: the couplings
    // hold the averages of 1-ring patches, not the end samples, which wrinkle
    // off them by round-off-dependent amounts (single end samples: 0.76–0.81
    // over the 25 rows in two runs that differ only in round-off; two-sample
    // ends: 0.792–0.814).
    let ends = |row: &[[f64; 3]]| 0.5 * (row[n - 1][0] + row[n - 2][0] - row[0][0] - row[1][0]);
    for j in [6, 12, 18] {
        let row = &x[j * n..(j + 1) * n];
        let rest_row = &rest[j * n..(j + 1) * n];
        let extent = ends(row) / ends(rest_row);
        assert!(
            (extent - 0.8).abs() < 0.02,
            "row {j}: extent ratio {extent}"
        );
        let length = polyline_length(row) / polyline_length(rest_row);
        assert!(
            (length - 1.0).abs() < 0.05,
            "row {j}: length ratio {length}"
        );
    }
}

#[test]
fn tshirt_hanger_turns_the_collar_as_prescribed() {
    // Five steps of the spin-up (ramp 0.5 s): the pinned collar samples have
    // turned by ω t²/(2 ramp) = 2π · 2.5e-5 rad about z, the rest within
    // the tolerance. (The projection stalls at step 9: docs/isometry.md.)
    let dir = tempfile::tempdir().unwrap();
    let report = run_scene("tshirt_spin", dir.path(), &["time.duration=0.005"]);
    let analysis = &report["result"]["analysis"];
    assert!(number(analysis, "max_step_violation") <= 1e-2, "{analysis}");
    let rest = obj_vertices(&repo_root().join("scenes/meshes/arcsim_tshirt.obj"));
    let x = obj_vertices(&dir.path().join("final.obj"));
    let in_box =
        |p: &[f64; 3]| p[0].abs() <= 0.2 && p[1].abs() <= 0.2 && (p[2] - 0.35).abs() <= 0.015;
    let pins: Vec<usize> = (0..rest.len()).filter(|&a| in_box(&rest[a])).collect();
    assert_eq!(pins.len() as f64, number(analysis, "pinned_samples"));
    let angle = std::f64::consts::TAU * 0.005 * 0.005 / (2.0 * 0.5);
    let (c, s) = (angle.cos(), angle.sin());
    for &a in &pins {
        let r = rest[a];
        let expected = [c * r[0] - s * r[1], s * r[0] + c * r[1], r[2]];
        for k in 0..3 {
            assert!(
                (x[a][k] - expected[k]).abs() < 1e-5,
                "{a}: {:?} vs {expected:?}",
                x[a]
            );
        }
    }
}

#[test]
fn dress_hangs_from_its_straps() {
    let dir = tempfile::tempdir().unwrap();
    // Ten steps of the pattern blend (longer runs stall in the projection at
    // step 15: docs/isometry.md).
    let report = run_scene("dress_drape", dir.path(), &["time.duration=0.01"]);
    let analysis = &report["result"]["analysis"];
    assert!(number(analysis, "pinned_samples") > 0.0, "{analysis}");
    assert!(number(analysis, "max_step_violation") <= 1e-2, "{analysis}");
    assert!(number(analysis, "mean_height_change") < 0.0, "{analysis}");
}

/// `dreb run` that must fail; its standard error.
fn run_error(scene: &std::path::Path, sets: &[&str]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let mut args = vec![
        "run",
        scene.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
        "--force",
        "--record",
        "none",
    ];
    for s in sets {
        args.extend(["--set", s]);
    }
    let out = dreb(&args);
    out.expect_code(1);
    out.stderr
}

#[test]
fn garment_without_pattern_names_the_file() {
    let err = run_error(&test_scene("isometry_no_pattern.toml"), &[]);
    assert!(err.contains("arcsim_square.obj"), "{err}");
    assert!(err.contains("no texture coordinates"), "{err}");
}

#[test]
fn too_few_neighbours_names_the_sample() {
    let err = run_error(
        &test_scene("isometry_square.toml"),
        &["sheet.neighbourhood={ type = \"radius\", radius = 0.01 }"],
    );
    assert!(err.contains("sample 0 has 0 neighbours"), "{err}");
}

#[test]
fn bad_scene_keys_are_named() {
    let square = test_scene("isometry_square.toml");
    let err = run_error(
        &square,
        &["sheet.pin_regions=[{ shape = \"sphere\", centre = [2.0, 2.0, 0.0], radius = 0.1 }]"],
    );
    assert!(err.contains("sheet.pin_regions[0]"), "{err}");
    let corner = "{ region = { shape = \"sphere\", centre = [0.5, 0.5, 0.0], radius = 0.01 } }";
    let err = run_error(
        &square,
        &[&format!("sheet.pin_groups=[{corner}, {corner}]")],
    );
    assert!(err.contains("sheet.pin_groups[1].region"), "{err}");
    assert!(err.contains("earlier group pins too"), "{err}");
    let err = run_error(
        &square,
        &[
            "sheet.pin_groups=[{ region = { shape = \"sphere\", centre = [0.0, 0.0, 0.0], \
           radius = 0.01 }, motion = { type = \"translation\", velocity = [0.0, 0.0, 1.0], \
           ramp = -1.0 } }]",
        ],
    );
    assert!(err.contains("sheet.pin_groups[0].motion.ramp"), "{err}");
    let err = run_error(&square, &["sheet.obstacle_velocities=[[0.0, 0.0, 1.0]]"]);
    assert!(err.contains("sheet.obstacle_velocities"), "{err}");
    let err = run_error(
        &square,
        &["sheet.rest_ramp=0.1", "sheet.constraints=\"edges\""],
    );
    assert!(err.contains("sheet.rest_ramp"), "{err}");
    for bad in ["-0.1", "nan"] {
        let set = format!("relaxation.damping_time={bad}");
        let err = run_error(&square, &[&set]);
        assert!(err.contains("relaxation.damping_time"), "{err}");
    }
}

#[test]
fn damped_square_relaxes_to_the_hanging_state_and_stops_at_rest() {
    // The 0.5 m square, damped critically for its swing about the pinned
    // edge (τ = 0.09 s), after 1.5 s: the free edge's midpoint hangs 0.5 m
    // below the pins (2 %, the tolerance 0.01 lets it stretch by 1 %) and is
    // straight (5 mm).
    let dir = tempfile::tempdir().unwrap();
    let report = run(
        dir.path(),
        &["time.duration=1.5", "relaxation.damping_time=0.09"],
    );
    let analysis = &report["result"]["analysis"];
    assert!(
        (number(analysis, "last_row_midpoint_sag") / 0.5 - 1.0).abs() < 0.02,
        "{analysis}"
    );
    assert!(
        number(analysis, "last_row_midpoint_sag_below_corners").abs() < 5e-3,
        "{analysis}"
    );
    // Per-edge constraints hold every triangle: its principal stretches stay
    // within 3 % (edges to the tolerance 0.01).
    let dir = tempfile::tempdir().unwrap();
    let report = run(
        dir.path(),
        &[
            "time.duration=0.5",
            "relaxation.damping_time=0.09",
            "sheet.constraints=\"edges\"",
        ],
    );
    let analysis = &report["result"]["analysis"];
    assert!(
        number(analysis, "max_triangle_stretch") < 0.03,
        "{analysis}"
    );
    assert!(
        number(analysis, "max_triangle_compression") > -0.03,
        "{analysis}"
    );
    assert!(number(analysis, "max_triangle_stretch") > 0.0, "{analysis}");
    // Without gravity the sheet does not move: the run stops at rest once
    // the 0.2 s window is full (step 200 of 1000).
    let dir = tempfile::tempdir().unwrap();
    let report = run(
        dir.path(),
        &[
            "time.duration=1.0",
            "sheet.gravity=[0.0, 0.0, 0.0]",
            "relaxation.rest_speed=1e-6",
        ],
    );
    let relaxation = &report["result"]["relaxation"];
    assert_eq!(relaxation["at_rest"], true, "{relaxation}");
    assert_eq!(report["result"]["solver"]["steps_done"], 200, "{report}");
    assert!((number(relaxation, "rest_time") - 0.2).abs() < 1e-9);
}
