//! `dreb run` on a small isometric locking square (thesis Fig. 3.1).

use dreb_tests::{dreb, repo_root, run_report};

fn run(out: &std::path::Path, sets: &[&str]) -> serde_json::Value {
    let scene = repo_root().join("tests/scenes/isometry_square.toml");
    run_report(&scene, out, &["--record", "none"], sets)
}

#[test]
fn locking_square_runs_and_holds_its_constraints() {
    let dir = tempfile::tempdir().unwrap();
    let report = run(dir.path(), &[]);
    assert_eq!(report["status"], "completed", "{report}");
    let solver = &report["result"]["solver"];
    let analysis = &report["result"]["analysis"];
    assert_eq!(solver["steps_done"], 100);
    // Converged to the tolerance 0.01 in ≤ 3 iterations per step on average.
    assert!(
        solver["projection_iterations_mean"].as_f64().unwrap() <= 3.0,
        "{solver}"
    );
    assert!(
        analysis["max_principal_strain"].as_f64().unwrap() <= 1e-2,
        "{analysis}"
    );
    // The free edge falls (0.1 s of gravity: about 5 cm for a free body).
    assert!(
        analysis["last_row_midpoint_sag"].as_f64().unwrap() > 0.02,
        "{analysis}"
    );
    assert!(dir.path().join("final.obj").exists());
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
