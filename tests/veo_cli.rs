//! `dreb run` on veo scenes and `dreb veo generate|learn|simulate|warp` on a
//! tiny clamped bar (40 mm spacing, 24 points, 4 load cases).

use std::path::{Path, PathBuf};

use dreb_tests::{Output, dreb, run_report, test_scene};

fn path(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

/// `dreb veo learn` of `data` into `run` (overwriting it, no recording).
fn learn(data: &Path, run: &Path) -> Output {
    dreb(&[
        "veo",
        "learn",
        "--data",
        path(data),
        "--out",
        path(run),
        "--force",
        "--record",
        "none",
    ])
}

/// `dreb veo generate` of the tiny bar into `dir/data`.
fn generate(dir: &Path) -> PathBuf {
    let data = dir.join("data");
    dreb(&[
        "veo",
        "generate",
        path(&test_scene("veo_bar_tiny.toml")),
        "--out",
        path(&data),
    ])
    .expect_code(0);
    data
}

/// The vertices of a PLY file (ASCII or binary little endian, `double` or
/// `float` properties only) as rows of its properties, with their names.
fn read_ply(file: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let bytes = std::fs::read(file).unwrap();
    let end = b"end_header\n";
    let at = bytes
        .windows(end.len())
        .position(|w| w == end)
        .expect("a PLY header");
    let header = std::str::from_utf8(&bytes[..at]).unwrap();
    let mut count = 0;
    let mut names = Vec::new();
    let mut sizes = Vec::new();
    let binary = header.contains("binary_little_endian");
    for line in header.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["element", "vertex", n] => count = n.parse().unwrap(),
            ["property", ty, name] => {
                names.push(name.to_string());
                sizes.push(if *ty == "double" { 8 } else { 4 });
            }
            _ => {}
        }
    }
    let body = &bytes[at + end.len()..];
    let rows = if binary {
        let mut offset = 0;
        (0..count)
            .map(|_| {
                sizes
                    .iter()
                    .map(|&s| {
                        let v = if s == 8 {
                            f64::from_le_bytes(body[offset..offset + 8].try_into().unwrap())
                        } else {
                            f32::from_le_bytes(body[offset..offset + 4].try_into().unwrap()) as f64
                        };
                        offset += s;
                        v
                    })
                    .collect()
            })
            .collect()
    } else {
        std::str::from_utf8(body)
            .unwrap()
            .lines()
            .take(count)
            .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    (names, rows)
}

/// Positions (x, y, z) of a PLY point cloud.
fn positions(file: &Path) -> Vec<[f64; 3]> {
    let (names, rows) = read_ply(file);
    let column = |n: &str| names.iter().position(|m| m == n).unwrap();
    let (x, y, z) = (column("x"), column("y"), column("z"));
    rows.iter().map(|r| [r[x], r[y], r[z]]).collect()
}

/// A binary PLY point cloud with only x y z.
fn write_ply(file: &Path, points: &[[f64; 3]]) {
    let mut bytes = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty double x\n\
         property double y\nproperty double z\nend_header\n",
        points.len()
    )
    .into_bytes();
    for p in points {
        for c in p {
            bytes.extend(c.to_le_bytes());
        }
    }
    std::fs::write(file, bytes).unwrap();
}

fn losses(fit: &serde_json::Value) -> Vec<f64> {
    fit["loss_history"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

fn expect_error(out: &Output, needles: &[&str]) {
    out.expect_code(1);
    for n in needles {
        assert!(out.stderr.contains(n), "`{n}` not in:\n{}", out.stderr);
    }
}

#[test]
fn run_learns_the_bar_and_reports_table_4_1() {
    let dir = tempfile::tempdir().unwrap();
    let report = run_report(
        &test_scene("veo_bar_tiny.toml"),
        dir.path(),
        &["--record", "mcap"],
        &[],
    );
    assert_eq!(report["status"], "completed", "{report}");
    let result = &report["result"];
    assert_eq!(result["data"]["points"], 24, "{result}");
    assert_eq!(result["data"]["train"], 3);
    assert_eq!(result["data"]["test"], 1);
    for fit in ["homogeneous", "learning"] {
        let l = losses(&result[fit]);
        assert!(l.len() == 4 && l[3] < l[0], "{fit}: {l:?}");
    }
    // The homogeneous fit starts at E = 30 kPa and moves towards the base
    // 50 kPa of the ground truth.
    let young = result["homogeneous"]["young"].as_f64().unwrap();
    assert!(young > 35e3 && young < 60e3, "{young}");
    // Any fit explains the test frame better than the rest shape.
    let table = &result["table_4_1"];
    let average = |k: &str| table[k]["average"].as_f64().unwrap();
    assert!(average("learned") < 0.5 * average("rest"), "{table}");
    assert!(average("homogeneous") < 0.5 * average("rest"), "{table}");
    for file in [
        "learned.ply",
        "homogeneous.ply",
        "recording.mcap",
        "data/sequence.json",
        "data/reference.ply",
        "data/ground_truth.ply",
        "data/frame_0003.ply",
    ] {
        assert!(dir.path().join(file).exists(), "{file}");
    }
    // The learned field carries μ and λ per point.
    let (names, rows) = read_ply(&dir.path().join("learned.ply"));
    assert!(names.iter().any(|n| n == "mu") && names.iter().any(|n| n == "lambda"));
    assert_eq!(rows.len(), 24);
    // `dreb plot` draws the loss curve from the recording.
    dreb(&["plot", path(dir.path())]).expect_code(0);
    assert!(dir.path().join("plots/loss.png").exists());
}

/// `dreb veo learn` of `data` into `run`: three epochs of the main fit
/// from E = 40 kPa, no homogeneous fit, plus `extra` arguments; its report.
fn three_epochs(data: &Path, run: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "veo",
        "learn",
        "--data",
        path(data),
        "--epochs",
        "3",
        "--homogeneous-epochs",
        "0",
        "--young",
        "4e4",
        "--out",
        path(run),
    ];
    args.extend_from_slice(extra);
    dreb(&args).expect_code(0);
    serde_json::from_str(&std::fs::read_to_string(run.join("report.json")).unwrap()).unwrap()
}

#[test]
fn generate_then_learn_writes_the_field_and_a_falling_loss() {
    let dir = tempfile::tempdir().unwrap();
    let data = generate(dir.path());
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("sequence.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["frames"].as_array().unwrap().len(), 4);
    // The clamped layer x = 0 (4 points) has attraction targets.
    let (names, rows) = read_ply(&data.join("frame_0000.ply"));
    let attached = names.iter().position(|n| n == "attached").unwrap();
    assert_eq!(rows.iter().filter(|r| r[attached] == 1.0).count(), 4);

    let run = dir.path().join("run");
    let report = three_epochs(&data, &run, &["--record", "mcap"]);
    let l = losses(&report["result"]["learning"]);
    assert!(l.windows(2).all(|w| w[1] < w[0]), "{l:?}");
    assert!(report["result"]["homogeneous"].is_null());
    assert!(run.join("learned.ply").exists() && run.join("recording.mcap").exists());
}

#[test]
fn the_optimizer_is_chosen_on_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let data = generate(dir.path());
    // Three epochs of the main fit from the same start, per optimiser.
    let final_loss = |optimizer: &str| {
        let run = dir.path().join(optimizer);
        let report = three_epochs(&data, &run, &["--optimizer", optimizer, "--record", "none"]);
        let l = losses(&report["result"]["learning"]);
        assert!(l.windows(2).all(|w| w[1] < w[0]), "{optimizer}: {l:?}");
        *l.last().unwrap()
    };
    let adam = final_loss("adam");
    let gauss_newton = final_loss("gauss-newton");
    // Adam's steps are 0.05 in log space; Gauss–Newton's are the model's.
    assert!(gauss_newton < adam, "{gauss_newton} vs Adam {adam}");
    // An unknown optimiser is a usage error (clap's exit code 2).
    let out = dreb(&[
        "veo",
        "learn",
        "--data",
        path(&data),
        "--optimizer",
        "newton",
    ]);
    out.expect_code(2);
    assert!(out.stderr.contains("'newton'"), "{}", out.stderr);
}

#[test]
fn a_pressed_sphere_pushes_the_points_out() {
    let dir = tempfile::tempdir().unwrap();
    let data = generate(dir.path());
    let run = dir.path().join("press");
    dreb(&[
        "veo",
        "simulate",
        "--scene",
        path(&test_scene("veo_press_tiny.toml")),
        "--object",
        path(&data.join("ground_truth.ply")),
        "--out",
        path(&run),
        "--record",
        "mcap",
    ])
    .expect_code(0);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("report.json")).unwrap()).unwrap();
    let contact = &report["result"]["analysis"]["contacts"][0];
    // The sphere ends 4.6 mm deep in the rest cloud; the penalty (α_c =
    // 10⁹ Pa/m) leaves the points less than 0.1 mm inside it.
    assert!(
        contact["min_distance_rest"].as_f64().unwrap() < -4e-3,
        "{contact}"
    );
    assert!(
        contact["min_distance"].as_f64().unwrap() > -1e-4,
        "{contact}"
    );
    assert_eq!(report["result"]["solver"]["steps_done"], 3);
    assert_eq!(positions(&run.join("final.ply")).len(), 24);
}

#[test]
fn warp_maps_frames_back_to_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    let data = generate(dir.path());
    let reference = positions(&data.join("reference.ply"));
    let queries: Vec<[f64; 3]> = vec![[0.05, 0.0, 0.0], [0.11, 0.013, -0.007], [0.3, 0.1, 0.1]];
    let query_file = dir.path().join("queries.ply");
    write_ply(&query_file, &queries);

    // Undeformed: the identity.
    let out = dir.path().join("warped.ply");
    dreb(&[
        "veo",
        "warp",
        "--object",
        path(&data),
        "--deformed",
        path(&data.join("reference.ply")),
        "--points",
        path(&query_file),
        "--out",
        path(&out),
    ])
    .expect_code(0);
    assert_eq!(positions(&out), queries);

    // A deformed frame's own points map exactly onto their reference points.
    let frame = data.join("frame_0002.ply");
    dreb(&[
        "veo",
        "warp",
        "--object",
        path(&data),
        "--deformed",
        path(&frame),
        "--points",
        path(&frame),
        "--out",
        path(&out),
    ])
    .expect_code(0);
    let warped = positions(&out);
    for (w, r) in warped.iter().zip(&reference) {
        for c in 0..3 {
            assert!((w[c] - r[c]).abs() < 1e-12, "{w:?} vs {r:?}");
        }
    }
}

#[test]
fn bad_inputs_are_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nowhere");
    let run = dir.path().join("run");
    expect_error(
        &dreb(&[
            "veo",
            "learn",
            "--data",
            path(&missing),
            "--out",
            path(&run),
        ]),
        &["data folder", "does not exist"],
    );

    let data = generate(dir.path());
    // A frame with fewer points than P₀.
    let frame = data.join("frame_0001.ply");
    let original = std::fs::read(&frame).unwrap();
    write_ply(&frame, &[[0.0; 3]; 3]);
    expect_error(&learn(&data, &run), &["frame 1 has 3 points", "P₀ has 24"]);
    // A NaN position.
    let mut points = vec![[0.0; 3]; 24];
    points[5] = [f64::NAN, 0.0, 0.0];
    write_ply(&frame, &points);
    expect_error(&learn(&data, &run), &["frame 1", "point 5", "not finite"]);
    std::fs::write(&frame, original).unwrap();
    // A missing frame file.
    std::fs::remove_file(data.join("frame_0002.ply")).unwrap();
    expect_error(&learn(&data, &run), &["frame_0002.ply"]);

    // Unknown keys, with their key path.
    let scene = dir.path().join("typo.toml");
    std::fs::write(
        &scene,
        "kind = \"veo\"\ntask = \"learn\"\n[bar]\nspacng = 0.04\n",
    )
    .unwrap();
    expect_error(
        &dreb(&["validate", path(&scene)]),
        &["key `bar.spacng`", "unknown field `spacng`"],
    );
    // A task without a source, and one with two.
    std::fs::write(&scene, "kind = \"veo\"\ntask = \"learn\"\n").unwrap();
    expect_error(
        &dreb(&["validate", path(&scene)]),
        &["needs exactly one of data, bar"],
    );
    // A spacing that does not divide the bar.
    expect_error(
        &dreb(&[
            "veo",
            "generate",
            "--spacing",
            "0.03",
            "--out",
            path(&dir.path().join("bad")),
        ]),
        &["spacing", "whole intervals"],
    );
    // Warp with a deformed cloud of the wrong size.
    let small = dir.path().join("small.ply");
    write_ply(&small, &[[0.0; 3]; 3]);
    expect_error(
        &dreb(&[
            "veo",
            "warp",
            "--object",
            path(&data),
            "--deformed",
            path(&small),
            "--points",
            path(&small),
            "--out",
            path(&dir.path().join("w.ply")),
        ]),
        &["deformed", "3 entries, expected 24"],
    );
}

#[test]
fn ctrl_c_stops_learning_after_an_epoch_and_writes_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let data = generate(dir.path());
    let run = dir.path().join("run");
    let child = std::process::Command::new(dreb_tests::dreb_binary())
        .args([
            "veo",
            "learn",
            "--data",
            path(&data),
            "--epochs",
            "1000000",
            "--homogeneous-epochs",
            "0",
            "--out",
            path(&run),
            "--record",
            "mcap",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("dreb starts");
    // The recording is flushed after every epoch (a few hundred bytes
    // each); 5 KB is a few epochs past the 3 KB of the start.
    let recording = run.join("recording.mcap");
    dreb_tests::interrupt_when(
        child,
        || std::fs::metadata(&recording).is_ok_and(|m| m.len() > 5000),
        "the recording to grow",
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["status"], "interrupted");
    let learning = &report["result"]["learning"];
    assert_eq!(learning["stopped_early"], true, "{learning}");
    let epochs = learning["epochs"].as_u64().unwrap();
    assert!(epochs > 0 && epochs < 1_000_000, "{epochs}");
    assert_eq!(losses(learning).len() as u64, epochs + 1);
    assert!(report["result"]["table_4_1"].is_null());
    assert_eq!(positions(&run.join("learned.ply")).len(), 24);
}

#[test]
fn ctrl_c_stops_generation_after_a_frame_and_keeps_a_consistent_folder() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    // 10 mm spacing (525 points), 40 load cases: about 0.2 s a frame here,
    // so the signal arrives long before the last frame.
    let child = std::process::Command::new(dreb_tests::dreb_binary())
        .args([
            "veo",
            "generate",
            path(&test_scene("veo_bar_tiny.toml")),
            "--spacing",
            "0.01",
            "--load-cases",
            "40",
            "--train",
            "30",
            "--out",
            path(&data),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("dreb starts");
    // Frames are written as they are solved.
    let output = dreb_tests::interrupt_when(
        child,
        || data.join("frame_0000.ply").exists(),
        "the first frame",
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("generation interrupted"), "{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(summary["complete"], false, "{summary}");
    assert_eq!(summary["frames_planned"], 40, "{summary}");

    // sequence.json lists exactly the frames on disk, 0..k, and the split
    // only indexes them.
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("sequence.json")).unwrap())
            .unwrap();
    let frames = manifest["frames"].as_array().unwrap();
    let k = frames.len();
    assert!((1..40).contains(&k), "{k} frames");
    assert_eq!(summary["frames"], k, "{summary}");
    for (t, name) in frames.iter().enumerate() {
        assert_eq!(name, &format!("frame_{t:04}.ply"));
        assert_eq!(positions(&data.join(name.as_str().unwrap())).len(), 525);
    }
    assert!(!data.join(format!("frame_{k:04}.ply")).exists());
    let split: Vec<u64> = ["train", "test"]
        .iter()
        .flat_map(|s| manifest[s].as_array().unwrap())
        .map(|t| t.as_u64().unwrap())
        .collect();
    assert_eq!(split.len(), k, "every written frame is in the split once");
    assert!(split.iter().all(|&t| (t as usize) < k), "{manifest}");
    // The folder is a sequence `dreb veo learn` reads.
    let run = dir.path().join("run");
    dreb(&[
        "veo",
        "learn",
        "--data",
        path(&data),
        "--epochs",
        "1",
        "--homogeneous-epochs",
        "0",
        "--out",
        path(&run),
        "--record",
        "none",
    ])
    .expect_code(0);
}

#[test]
fn error_causes_are_printed_once() {
    let dir = tempfile::tempdir().unwrap();
    let data = generate(dir.path());
    let run = dir.path().join("run");
    let once = |out: &Output, cause: &str| {
        out.expect_code(1);
        assert_eq!(
            out.stderr.matches(cause).count(),
            1,
            "`{cause}` in:\n{}",
            out.stderr
        );
    };
    // A forward solve that fails (VeoError::ForwardFailed).
    let failed = dreb(&[
        "run",
        path(&test_scene("veo_bar_tiny.toml")),
        "--out",
        path(&dir.path().join("failed")),
        "--record",
        "none",
        "--set",
        "forward.max_iterations=1",
    ]);
    once(&failed, "forward solve of frame 0 failed");
    once(&failed, "Newton did not converge in 1 iterations");
    // A malformed manifest (DataError::Manifest).
    let manifest = data.join("sequence.json");
    let original = std::fs::read(&manifest).unwrap();
    std::fs::write(&manifest, "{").unwrap();
    once(&learn(&data, &run), "EOF while parsing");
    std::fs::write(&manifest, original).unwrap();
    // A missing frame file (DataError::FrameFile around an I/O error).
    std::fs::remove_file(data.join("frame_0001.ply")).unwrap();
    once(&learn(&data, &run), "No such file or directory");
}

/// An ASCII PLY point cloud with only x y z, each value as written.
fn write_ascii_ply(file: &Path, points: &[[&str; 3]]) {
    let mut text = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty double x\n\
         property double y\nproperty double z\nend_header\n",
        points.len()
    );
    for p in points {
        text += &(p.join(" ") + "\n");
    }
    std::fs::write(file, text).unwrap();
}

#[test]
fn ascii_nan_points_are_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    let data = generate(dir.path());
    let run = dir.path().join("run");
    let mut points = vec![["0", "0", "0"]; 24];
    points[5] = ["0", "nan", "0"];
    // A frame: the frame, its file and the point.
    let frame = data.join("frame_0001.ply");
    let original = std::fs::read(&frame).unwrap();
    write_ascii_ply(&frame, &points);
    expect_error(
        &learn(&data, &run),
        &["frame 1", "frame_0001.ply", "point 5", "not finite"],
    );
    std::fs::write(&frame, original).unwrap();
    // The reference cloud: the file and the point.
    write_ascii_ply(&data.join("reference.ply"), &points);
    expect_error(
        &learn(&data, &run),
        &["reference.ply", "vertex 5", "non-finite coordinate"],
    );
}

#[test]
fn a_dropped_object_rests_on_the_plane() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("drop");
    dreb(&[
        "veo",
        "simulate",
        "--scene",
        path(&test_scene("veo_drop_tiny.toml")),
        "--out",
        path(&run),
        "--record",
        "none",
    ])
    .expect_code(0);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["result"]["solver"]["steps_done"], 3);
    let contact = &report["result"]["analysis"]["contacts"][0];
    let points = positions(&run.join("final.ply"));
    let n = points.len();
    assert!(n > 20, "{n} points");
    // The plane is y = 50 mm, above the lowest rest points.
    let plane = 0.05;
    assert!(
        contact["min_distance_rest"].as_f64().unwrap() < -1e-3,
        "{contact}"
    );
    let lowest = points.iter().map(|p| p[1] - plane).fold(f64::MAX, f64::min);
    assert!((lowest - contact["min_distance"].as_f64().unwrap()).abs() < 1e-12);
    // Resting: the plane carries the weight W = ρ g Σ V (V = spacing³ per
    // point), so the lowest point is inside it, but by less than if all of
    // W sat on that one point, W / (2 V α_c) = ρ g n / (2 α_c) (0.24 mm).
    let bound = 1000.0 * 9.81 * n as f64 / (2.0 * 1e9);
    assert!(
        lowest < 0.0 && lowest > -bound,
        "lowest {lowest}, bound {bound}"
    );
    // More than one point carries it (a resting body on three or more).
    let touching = points.iter().filter(|p| p[1] - plane < 1e-6).count();
    assert!(touching >= 3, "{touching} points on the plane");
}

#[test]
fn bench_veo_runs_with_either_solver_and_rejects_an_unknown_one() {
    // The 10 mm bar (525 points, 1.5k free DOFs): `auto` keeps the direct
    // solver there, `two_level` forces the other; both time the six cases.
    for (solver, two_level) in [("auto", false), ("two_level", true)] {
        let out = dreb(&[
            "bench",
            "veo",
            "--repeats",
            "1",
            "--solver",
            solver,
            "--json",
        ]);
        out.expect_code(0);
        let report: serde_json::Value = serde_json::from_str(&out.stdout).unwrap();
        assert_eq!(report["two_level"], two_level, "{report}");
        assert_eq!(report["points"], 525, "{report}");
        let measurements = report["measurements"].as_array().unwrap();
        assert_eq!(measurements.len(), 6, "{report}");
        assert!(
            measurements
                .iter()
                .all(|m| m["seconds"].as_f64().unwrap() > 0.0),
            "{report}"
        );
    }
    let out = dreb(&["bench", "veo", "--solver", "cholesky"]);
    out.expect_code(2);
    assert!(
        out.stderr.contains("unknown variant `cholesky`"),
        "{}",
        out.stderr
    );
}
