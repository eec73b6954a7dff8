//! `dreb run` on shell scenes with an `[environment]`: moisture diffusing
//! through a paper strip swells its rest state (thesis §2.3–2.4, Fig. 2.5),
//! and bad `[environment]` input is rejected with its key path.

use dreb_tests::{dreb, repo_root, run_report, test_scene};

/// Runs a test scene into a fresh folder and returns its report.
fn run(scene: &str, out: &std::path::Path, sets: &[&str]) -> serde_json::Value {
    run_report(&test_scene(scene), out, &["--record", "mcap"], sets)
}

#[test]
fn painted_paper_strip_curls_away_from_the_wet_face_then_uncurls() {
    let dir = tempfile::tempdir().unwrap();
    let report = run("paper_strip_short.toml", dir.path(), &[]);
    assert_eq!(report["status"], "completed");
    let env = &report["result"]["analysis"]["environment"];
    let get = |k: &str| env[k].as_f64().unwrap_or_else(|| panic!("{k} in {env}"));

    // Water in: the flux 5e-5 m/s over the 5 cm × 1 cm top face for 0.5 s
    // adds 1.25e-8 (percent · m³); nothing leaves. The diffusion follows the
    // swollen rest metric, which moves ∫ m dV by O(μ m) ≈ 1e-5 relative.
    let injected = 5e-5 * 0.05 * 0.01 * 0.5;
    let total = get("final_total");
    assert!(
        (total - injected).abs() < 1e-3 * injected,
        "{total} vs {injected}"
    );

    // Sign: the wet top face (the side of the +z face normals) swells, so
    // its metric ḡ⁺ exceeds ḡ⁻ and b̄ ≈ (ḡ⁻ − ḡ⁺)/(2h) < 0; the top becomes
    // the convex side, the strip curls away from it, and with the crate's
    // b = −drᵀdn̂ the mean curvature is negative (like a sphere with outward
    // normals).
    let peak = get("peak_mean_curvature");
    assert!(peak < 0.0, "curls away from the wet face: {peak}");

    // Size: along the fibres b̄ₓₓ ≈ −μ Δm / h and across them −μ⊥ Δm / h,
    // so H ≈ −(μ + μ⊥) Δm / (2h), Δm = m⁺ − m⁻. At the peak time the series
    // gives the mean Δm; the free strip reaches most of that curvature
    // (measured ≈ 0.8 of it), and the bound allows 0.5 to 1.1.
    let series = env["series"].as_array().unwrap();
    let t_peak = get("peak_mean_curvature_time");
    let at_peak = series
        .iter()
        .min_by(|a, b| {
            let d = |s: &serde_json::Value| (s[0].as_f64().unwrap() - t_peak).abs();
            d(a).total_cmp(&d(b))
        })
        .unwrap();
    let dm = at_peak[2].as_f64().unwrap() - at_peak[3].as_f64().unwrap();
    let predicted = -(0.0025 + 0.001) * dm / (2.0 * 1e-4);
    let ratio = peak / predicted;
    assert!((0.5..1.1).contains(&ratio), "H {peak} vs {predicted}");

    // Timing: the curvature grows while water goes in (until 0.5 s) and
    // peaks around the end of painting, not later than one relaxation time
    // h²/(12 D) ≈ 0.83 s after it.
    assert!(
        (0.3..=1.4).contains(&t_peak),
        "peak at {t_peak} s (painting ends at 0.5 s)"
    );

    // Uncurling: 3.5 s after painting (≈ 4 relaxation times, e^-4 ≈ 0.02)
    // the through-thickness difference and with it the curvature have
    // mostly gone (measured 2 % of the peak); allow a tenth.
    let last = get("final_mean_curvature");
    assert!(last.abs() < 0.1 * peak.abs(), "final {last} vs peak {peak}");
    assert!(last <= 0.0, "does not curl the other way: {last}");

    // The run wrote the full time series.
    let csv = std::fs::read_to_string(dir.path().join("environment.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 1 + 200, "header, t = 0, 200 steps");
}

#[test]
fn the_thinnest_drying_annulus_lifts_its_rim_into_a_triangle_and_back_into_a_roll() {
    // Thesis Fig. 2.11 and §2.7.3: the rim of a drying annulus lifts into
    // n-gons, n falling over time. The scene at 0.05 mm (8 rings, 2.8 s of
    // the 12 s) reports the dominant rim mode over time: a roll about one
    // axis (mode 2) from the first steps, a three-lobed rim from 0.42 s, and
    // the roll again from 2.46 s (measured; the same sequence at 16 and 24
    // rings, docs/shell.md "Rim lobes over time").
    let dir = tempfile::tempdir().unwrap();
    let report = run_report(
        &repo_root().join("scenes/annulus_drying.toml"),
        dir.path(),
        &["--record", "none"],
        &["material.thickness=5e-5", "time.duration=2.8"],
    );
    assert_eq!(report["status"], "completed");
    let lobes = &report["result"]["analysis"]["environment"]["rim_lobes"];
    // A run counts once the rim's lift exceeds the sheet's thickness.
    let lift = lobes["lift_threshold"].as_f64().unwrap();
    assert!((lift - 5e-5).abs() < 1e-12, "{lift}");
    let runs = lobes["runs"].as_array().unwrap();
    let field = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap();
    // The lasting shapes, longer than 0.1 s (the first few steps pass
    // briefly through modes 6 and 3 as the flat sheet starts to curl).
    let lasting: Vec<(u64, f64, f64)> = runs
        .iter()
        .filter(|r| field(r, "to") - field(r, "from") > 0.1)
        .map(|r| {
            (
                r["mode"].as_u64().unwrap(),
                field(r, "from"),
                field(r, "to"),
            )
        })
        .collect();
    let modes: Vec<u64> = lasting.iter().map(|r| r.0).collect();
    assert_eq!(modes, [2, 3, 2], "{runs:?}");
    let (_, from, to) = lasting[1];
    assert!((0.3..0.6).contains(&from), "triangle from {from} s");
    assert!((2.0..2.7).contains(&to), "triangle until {to} s");
    // The triangle's lobes stand well clear of the sheet: millimetres.
    let triangle = runs
        .iter()
        .find(|r| r["mode"] == 3 && field(r, "to") == to)
        .unwrap();
    assert!(field(triangle, "peak_amplitude") > 2e-3, "{triangle}");

    // The CSV carries the rim columns.
    let csv = std::fs::read_to_string(dir.path().join("environment.csv")).unwrap();
    assert!(
        csv.lines()
            .next()
            .unwrap()
            .ends_with(",rim_mode,rim_amplitude")
    );
}

#[test]
fn environment_keys_are_checked_with_their_path() {
    let path = test_scene("environment_unknown_key.toml");
    let path = path.to_str().unwrap();
    let out = dreb(&["validate", path]);
    out.expect_code(1);
    assert!(
        out.stderr.contains("environment.sources[0]") && out.stderr.contains("stop"),
        "{}",
        out.stderr
    );

    let fixed = ["--set", "environment.sources=[]"];
    for (set, key) in [
        ("environment.diffusion=-1.0", "environment.diffusion"),
        ("environment.swelling.mu=nan", "environment.swelling.mu"),
        (
            "environment.regions=[{region = {type = \"ball\", center = [0.0, 0.0, 0.0], radius = 0.0}}]",
            "environment.regions[0].region.radius",
        ),
        (
            "environment.regions=[{region = {type = \"faces\", list = [999]}, thickness = 2e-4}]",
            "environment.regions[0].region.list",
        ),
        ("solve.mode=static", "dynamic"),
    ] {
        let out = dreb(&["validate", path, fixed[0], fixed[1], "--set", set]);
        out.expect_code(1);
        assert!(out.stderr.contains(key), "{set}: {}", out.stderr);
    }
    let out = dreb(&["validate", path, fixed[0], fixed[1]]);
    out.expect_code(0);
}

#[test]
fn a_mesh_with_valence_3_vertices_validates() {
    // libigl's bunny has 9 valence-3 vertices: next to each, one vertex is
    // opposite two edges of a face and shares one stencil slot.
    let scene = dreb_tests::repo_root().join("scenes/plastic_bunny_heat.toml");
    let scene = scene.to_str().unwrap();
    dreb(&[
        "validate",
        scene,
        "--set",
        "mesh.path=meshes/libigl_bunny.off",
    ])
    .expect_code(0);
    dreb(&["validate", scene]).expect_code(0);
}
