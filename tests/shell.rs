//! `dreb run` on the shell scenes (at coarse resolutions) and
//! `dreb shell energy` on what a run wrote.

use std::path::Path;

use dreb_tests::{dreb, repo_root, run_report};

/// Runs a shipped scene into `out` and returns its report.
fn run_scene(scene: &str, out: &Path, sets: &[&str]) -> serde_json::Value {
    run_report(&repo_root().join("scenes").join(scene), out, &[], sets)
}

#[test]
fn uniform_growth_reaches_the_scaled_square() {
    let dir = tempfile::tempdir().unwrap();
    let report = run_scene(
        "square_growth_uniform.toml",
        dir.path(),
        &["mesh.nx=6", "mesh.ny=6"],
    );
    assert_eq!(report["status"], "completed");
    let analysis = &report["result"]["analysis"];
    // The exact equilibrium is reachable on any mesh: Newton's tolerance
    // (gradient 1e-9) bounds the distance far below 1e-9.
    assert!(
        analysis["max_distance"].as_f64().unwrap() < 1e-9,
        "{analysis}"
    );
    let info = dreb(&[
        "mesh",
        "info",
        "--json",
        dir.path().join("final.obj").to_str().unwrap(),
    ]);
    info.expect_code(0);
    let info: serde_json::Value = serde_json::from_str(&info.stdout).unwrap();
    assert_eq!(info["vertices"], 49);
}

#[test]
fn cylinder_distance_decreases_under_refinement() {
    // First-order convergence (measured rms 3.2e-3, 1.7e-3, 4.4e-4 at 28,
    // 51, 197 cells per side); at 8 and 16 cells the rms distance must drop
    // by at least a third and stay below 2 % of the radius 0.5.
    let mut rms = Vec::new();
    for n in [8, 16] {
        let dir = tempfile::tempdir().unwrap();
        let nx = format!("mesh.nx={n}");
        let ny = format!("mesh.ny={n}");
        let report = run_scene("square_growth_cylinder.toml", dir.path(), &[&nx, &ny]);
        rms.push(
            report["result"]["analysis"]["rms_distance"]
                .as_f64()
                .unwrap(),
        );
    }
    assert!(rms[1] < 0.67 * rms[0] && rms[1] < 0.01, "{rms:?}");
}

#[test]
fn shell_energy_reproduces_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let report = run_scene(
        "square_growth_cylinder.toml",
        dir.path(),
        &["mesh.nx=6", "mesh.ny=6"],
    );
    let f = &report["result"]["solver"]["final"];
    let expected = f["stretching_energy"].as_f64().unwrap() + f["bending_energy"].as_f64().unwrap();
    let path = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let gradient = path("gradient.txt");
    let out = dreb(&[
        "shell",
        "energy",
        "--rest",
        &path("rest.obj"),
        "--deformed",
        &path("final.obj"),
        "--rest-forms",
        &path("rest_forms.json"),
        "--thickness",
        "0.01",
        "--young",
        "1e5",
        "--poisson",
        "0.3",
        "--json",
        "--gradient",
        &gradient,
    ]);
    out.expect_code(0);
    let energy: serde_json::Value = serde_json::from_str(&out.stdout).unwrap();
    let total = energy["total"].as_f64().unwrap();
    // final.obj stores positions exactly, rest_forms.json to a few ulps.
    assert!(
        (total - expected).abs() <= 1e-9 * expected,
        "{total} vs {expected}"
    );
    // At the static equilibrium the elastic gradient is (near) zero.
    let g: Vec<f64> = std::fs::read_to_string(&gradient)
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(g.len(), 3 * 49);
    assert!(g.iter().all(|v| v.abs() < 1e-6), "gradient at equilibrium");

    // The rest mesh against itself stores no energy.
    let out = dreb(&[
        "shell",
        "energy",
        "--rest",
        &path("rest.obj"),
        "--deformed",
        &path("rest.obj"),
        "--thickness",
        "0.01",
        "--young",
        "1e5",
        "--poisson",
        "0.3",
        "--json",
    ]);
    out.expect_code(0);
    let energy: serde_json::Value = serde_json::from_str(&out.stdout).unwrap();
    assert_eq!(energy["total"], 0.0);
}

#[test]
fn shell_energy_rejects_bad_input() {
    let plane = repo_root().join("scenes/meshes/pbd_plane_30x30.obj");
    let square = repo_root().join("scenes/meshes/arcsim_square.obj");
    let out = dreb(&[
        "shell",
        "energy",
        "--rest",
        plane.to_str().unwrap(),
        "--deformed",
        square.to_str().unwrap(),
        "--thickness",
        "0.01",
        "--young",
        "1e5",
        "--poisson",
        "0.3",
    ]);
    out.expect_code(1);
    assert!(
        out.stderr
            .contains("do not have the same vertices and faces"),
        "{}",
        out.stderr
    );
    let out = dreb(&[
        "shell",
        "energy",
        "--rest",
        plane.to_str().unwrap(),
        "--deformed",
        plane.to_str().unwrap(),
        "--thickness",
        "0.01",
        "--young",
        "1e5",
        "--poisson",
        "0.7",
    ]);
    out.expect_code(1);
    assert!(out.stderr.contains("--poisson 0.7"), "{}", out.stderr);
}

#[test]
fn director_cylinder_on_the_checkerboard_grid_beats_the_averaged_operator() {
    // The cylinder of radius ½ at 45° to the lines of an 8 × 8
    // alternating-diagonal grid: the director operator's rms distance to
    // the exact surface is a fifth of the averaged operator's (measured
    // 0.012 against 0.056 in the shell-koiter test of the same case). The
    // exact Hessian is used: with the scene's per-element PSD projection the
    // averaged operator's Newton solve stalls on this grid (gradient 1.4e-4
    // after 200 iterations).
    let rms = |operator: &str| {
        let dir = tempfile::tempdir().unwrap();
        let op = format!("shape_operator=\"{operator}\"");
        let report = run_scene(
            "square_growth_cylinder.toml",
            dir.path(),
            &[
                "mesh.nx=8",
                "mesh.ny=8",
                "mesh.diagonals=\"alternating\"",
                "rest.direction=[1.0, 1.0]",
                "solve.psd_projection=\"never\"",
                &op,
            ],
        );
        report["result"]["analysis"]["rms_distance"]
            .as_f64()
            .unwrap()
    };
    let (director, averaged) = (rms("director_tan"), rms("averaged"));
    assert!(director < 0.02 && averaged > 0.04, "{director} {averaged}");
}

#[test]
fn disk_to_sphere_reports_a_sphere_of_the_target_radius() {
    // The shipped scene (static continuation, 20 log-metric stages) on a
    // 6-ring disk (127 vertices) with gradient tolerance 1e-2 instead of
    // 1e-6: about 2.5 s. Measured here: fitted radius 0.2493 (target
    // R = 0.25), H·R = 1.166 (1.108 at 8 rings, 1.006 at 40), interior rms
    // distance to the fitted sphere 0.0043 (1.7 % of R), rim outside it by
    // 0.018 (7 % of R; 4.2 % at 8 rings, 0.16 % at 40, a coarse-mesh flare);
    // the descriptors differ from the 1e-6 solve's by < 0.3 %. Shorter ramps
    // (5 or 10 stages) end on an inverted branch (H·R < 0) on this mesh,
    // which the sign checks below catch.
    let dir = tempfile::tempdir().unwrap();
    let report = run_report(
        &repo_root().join("scenes/disk_to_sphere.toml"),
        dir.path(),
        &["--record", "none"],
        &["mesh.rings=6", "solve.gradient_tolerance=1e-2"],
    );
    assert_eq!(report["status"], "completed");
    let a = &report["result"]["analysis"];
    let number = |key: &str| {
        let v = a[key]
            .as_f64()
            .unwrap_or_else(|| panic!("`{key}` is no number: {a}"));
        assert!(v.is_finite(), "`{key}` = {v}");
        v
    };
    let target = 0.25;
    assert_eq!(a["exact"], "sphere");
    assert_eq!(number("radius"), target);

    // The sphere fitted to the interior: within 2 % of R.
    let radius = number("fitted_sphere_radius");
    assert!((radius - target).abs() < 0.02 * target, "{radius}");
    let centre: Vec<f64> = a["fitted_sphere_centre"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_f64().unwrap())
        .collect();
    assert!(centre.len() == 3 && centre.iter().all(|c| c.is_finite()));
    // The interior lies on it to within 3 % of R.
    let rms = number("interior_rms_deviation");
    assert!((0.0..0.03 * target).contains(&rms), "{rms}");

    // Curvature toward the normal, H = 1/R to within 30 % on this mesh
    // (the error falls under refinement, see the comment above).
    let h_r = number("interior_mean_curvature_times_radius");
    assert!((0.9..1.3).contains(&h_r), "H·R = {h_r}");
    assert!((number("interior_mean_curvature") * target - h_r).abs() < 1e-12);
    assert!(number("interior_faces") > 0.0 && number("rim_faces") > 0.0);

    // The rim flares outward, by less than 10 % of R at 6 rings, and its
    // mean lies within its range.
    let rim = number("rim_deviation");
    let range: Vec<f64> = a["rim_deviation_range"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_f64().unwrap())
        .collect();
    assert!(0.0 < rim && rim < 0.1 * target, "{rim}");
    assert!(range[0] <= rim && rim <= range[1], "{rim} {range:?}");

    // One vertex band per ring and the centre, one face band per ring.
    assert_eq!(a["vertex_bands_deviation"].as_array().unwrap().len(), 7);
    assert_eq!(a["face_bands_curvature"].as_array().unwrap().len(), 6);
}

#[test]
fn disk_to_sphere_with_only_the_metric_prescribed_flares_and_pays_bending() {
    // `rest.second_form = "flat"`: ā of the sphere, b̄ = 0 (the thesis'
    // reading). The sphere then costs the bending energy
    // A (h³/6)(α + β)/R² (A the sphere's area over the unit disk), which the
    // flared rim lowers. 8 rings, 10 stages, ‖∇E‖ < 1e-4: about 8 s.
    // Measured: H·R = 1.112, bending 0.811 of the sphere's (0.967 at 40
    // rings; with b̄ = ā/R it is 0.067 here and tends to 0), rim 5.2 % of R
    // outside the fitted sphere (1.5 % at 40 rings, where b̄ = ā/R leaves
    // 0.16 %).
    let dir = tempfile::tempdir().unwrap();
    let report = run_report(
        &repo_root().join("scenes/disk_to_sphere.toml"),
        dir.path(),
        &["--record", "none"],
        &[
            "mesh.rings=8",
            "rest.second_form=\"flat\"",
            "solve.rest_ramp_steps=10",
            "solve.gradient_tolerance=1e-4",
            // The scene's values, set here because the bound uses them.
            "rest.radius=0.25",
            "material.thickness=0.01",
            "material.young=1e5",
            "material.poisson=0.3",
        ],
    );
    assert_eq!(report["status"], "completed");
    let a = &report["result"]["analysis"];
    let (radius, h, young, poisson): (f64, f64, f64, f64) = (0.25, 0.01, 1e5, 0.3);
    // Either side: a flat rest curvature does not choose one.
    let h_r = a["interior_mean_curvature_times_radius"].as_f64().unwrap();
    assert!((h_r.abs() - 1.0).abs() < 0.15, "H·R = {h_r}");
    let rim = a["rim_deviation"].as_f64().unwrap();
    assert!(0.0 < rim && rim < 0.1 * radius, "{rim}");

    let alpha = young * poisson / (1.0 - poisson * poisson);
    let beta = young / (2.0 * (1.0 + poisson));
    let r2 = radius * radius;
    let area = 4.0 * std::f64::consts::PI * r2 / (r2 + 1.0);
    let sphere = area * h.powi(3) / 6.0 * (alpha + beta) / r2;
    let bending = report["result"]["solver"]["final"]["bending_energy"]
        .as_f64()
        .unwrap();
    assert!(
        (0.75..1.0).contains(&(bending / sphere)),
        "bending {bending} against the sphere's {sphere}"
    );
}

#[test]
fn formulation_ramp_and_halving_keys_are_checked() {
    let scene = repo_root().join("scenes").join("disk_to_sphere.toml");
    let path = scene.to_str().unwrap();
    dreb(&["validate", path]).expect_code(0);
    for (set, key) in [
        ("solve.max_step_halvings=31", "solve.max_step_halvings"),
        // The scene is static: a time ramp is the dynamic key.
        ("solve.rest_ramp_time=0.5", "solve.rest_ramp_time"),
        ("shape_operator=\"bogus\"", "shape_operator"),
        ("solve.rest_ramp=\"cubic\"", "rest_ramp"),
        // A projection mode, no longer a switch.
        ("solve.psd_projection=true", "psd_projection"),
    ] {
        let out = dreb(&["validate", path, "--set", set]);
        out.expect_code(1);
        assert!(out.stderr.contains(key), "{set}: {}", out.stderr);
    }
}
