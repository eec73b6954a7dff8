//! `dreb sweep SCENE --grid …`: a dry run writes one resolved scene per
//! grid point, the scene list and a Slurm job-array script; a real sweep of
//! two tiny static shell runs writes `summary.csv`; bad grids, unknown keys
//! and an existing output folder are named errors.

use std::path::Path;

use dreb_tests::{dreb, dreb_binary, test_scene};

/// `dreb sweep shell_grid.toml --out OUT EXTRA…`.
fn sweep(out: &Path, extra: &[&str]) -> dreb_tests::Output {
    let scene = test_scene("shell_grid.toml");
    let mut args = vec![
        "sweep",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    dreb(&args)
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_dry_run_writes_every_scene_and_the_slurm_array() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    sweep(
        &out,
        &[
            "--grid",
            "material.young=1e5,1e6",
            "--grid",
            "material.thickness=1e-3,2e-3,4e-3",
            "--dry-run",
        ],
    )
    .expect_code(0);

    let scenes: Vec<String> = read(&out.join("scenes.txt"))
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(scenes.len(), 6, "2 × 3 points");
    let mut seen = Vec::new();
    for (i, scene) in scenes.iter().enumerate() {
        let path = Path::new(scene);
        assert!(path.is_absolute(), "{scene}");
        let folder = path
            .parent()
            .unwrap()
            .file_name()
            .unwrap()
            .to_str()
            .unwrap();
        assert!(folder.starts_with(&format!("{i:03}_young=")), "{folder}");
        let table: toml::Table = read(path).parse().unwrap();
        let material = table["material"].as_table().unwrap();
        seen.push((
            material["young"].as_float().unwrap(),
            material["thickness"].as_float().unwrap(),
        ));
        assert!(
            !path.with_file_name("run").exists(),
            "a dry run runs nothing"
        );
    }
    // The last axis varies fastest.
    assert_eq!(
        seen,
        [
            (1e5, 1e-3),
            (1e5, 2e-3),
            (1e5, 4e-3),
            (1e6, 1e-3),
            (1e6, 2e-3),
            (1e6, 4e-3)
        ]
    );

    let script = read(&out.join("sweep.sbatch"));
    assert!(script.starts_with("#!/bin/bash\n"), "{script}");
    assert!(script.contains("\n#SBATCH --array=0-5\n"), "{script}");
    assert!(script.contains(&out.join("scenes.txt").display().to_string()));
    assert!(script.contains("SLURM_ARRAY_TASK_ID"));
    assert!(script.contains(&format!("'{}' run \"$scene\"", dreb_binary().display())));
    assert!(out.join("slurm").is_dir(), "Slurm's --output folder exists");
    let syntax = std::process::Command::new("bash")
        .arg("-n")
        .arg(out.join("sweep.sbatch"))
        .output()
        .expect("bash starts");
    assert!(
        syntax.status.success(),
        "bash -n: {}",
        String::from_utf8_lossy(&syntax.stderr)
    );

    let summary = read(&out.join("summary.csv"));
    let lines: Vec<&str> = summary.lines().collect();
    assert_eq!(
        lines[0],
        "index,folder,material.young,material.thickness,status,wall_time_seconds"
    );
    assert_eq!(lines.len(), 7);
    assert!(
        lines[1..].iter().all(|l| l.contains(",not run,")),
        "{summary}"
    );
}

/// Splits a CSV line of unquoted fields or quoted fields without `"`.
fn fields(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    loop {
        if let Some(quoted) = rest.strip_prefix('"') {
            let end = quoted.find('"').expect("closing quote");
            out.push(quoted[..end].to_string());
            rest = &quoted[end + 1..];
        } else {
            let end = rest.find(',').unwrap_or(rest.len());
            out.push(rest[..end].to_string());
            rest = &rest[end..];
        }
        match rest.strip_prefix(',') {
            Some(r) => rest = r,
            None => return out,
        }
    }
}

#[test]
fn a_two_point_sweep_runs_and_summarises() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let run = sweep(
        &out,
        &[
            "--grid",
            "material.young=1e5,1e6",
            "--jobs",
            "2",
            "--record",
            "none",
        ],
    );
    run.expect_code(0);
    assert!(run.stdout.contains("[2/2]"), "{}", run.stdout);

    let summary = read(&out.join("summary.csv"));
    let rows: Vec<Vec<String>> = summary.lines().map(fields).collect();
    assert_eq!(rows.len(), 3, "header and one row per point:\n{summary}");
    let column = |name: &str| {
        rows[0]
            .iter()
            .position(|c| c == name)
            .unwrap_or_else(|| panic!("no column {name}: {:?}", rows[0]))
    };
    let (young, status, wall) = (
        column("material.young"),
        column("status"),
        column("wall_time_seconds"),
    );
    let iterations = column("solver.final.newton_iterations");
    for (row, expected_young) in rows[1..].iter().zip(["1e5", "1e6"]) {
        assert_eq!(row.len(), rows[0].len(), "{row:?}");
        assert_eq!(row[young], expected_young);
        assert_eq!(row[status], "completed");
        assert!(row[wall].parse::<f64>().unwrap() > 0.0, "{row:?}");
        assert!(row[iterations].parse::<u64>().unwrap() >= 1, "{row:?}");
    }
    // Each point's run is a normal run folder; its report has the value.
    let scenes = read(&out.join("scenes.txt"));
    for (scene, young) in scenes.lines().zip([1e5, 1e6]) {
        let run = Path::new(scene).with_file_name("run");
        let resolved: toml::Table = read(&run.join("scene.toml")).parse().unwrap();
        assert_eq!(resolved["material"]["young"].as_float(), Some(young));
        assert!(read(&run.join("report.json")).contains("\"completed\""));
    }

    // `sweep-summary` rebuilds the same table from the reports.
    std::fs::remove_file(out.join("summary.csv")).unwrap();
    dreb(&["sweep-summary", out.to_str().unwrap()]).expect_code(0);
    assert_eq!(read(&out.join("summary.csv")), summary);
}

/// Stderr of a sweep that must fail with `code`.
fn sweep_error(out: &Path, extra: &[&str], code: i32) -> String {
    let result = sweep(out, extra);
    result.expect_code(code);
    assert!(!out.join("scenes.txt").exists(), "nothing written");
    result.stderr
}

#[test]
fn bad_grids_are_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let err = sweep_error(&out, &["--grid", "material.young", "--dry-run"], 1);
    assert!(
        err.contains("--grid `material.young`: expected KEY.PATH=V1,V2"),
        "{err}"
    );
    let err = sweep_error(&out, &["--grid", "material.young=", "--dry-run"], 1);
    assert!(err.contains("`material.young=`: empty value list"), "{err}");
    let err = sweep_error(&out, &["--grid", "material.young=1e5,,1e6", "--dry-run"], 1);
    assert!(err.contains("empty value in the list"), "{err}");
    let err = sweep_error(
        &out,
        &[
            "--grid",
            "material.young=1",
            "--grid",
            "material.young=2",
            "--dry-run",
        ],
        1,
    );
    assert!(err.contains("given twice"), "{err}");
    let err = sweep_error(&out, &["--dry-run"], 2);
    assert!(err.contains("--grid"), "--grid is required: {err}");
}

#[test]
fn unknown_keys_and_bad_values_name_the_key_path() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let err = sweep_error(&out, &["--grid", "material.youngg=1,2", "--dry-run"], 1);
    assert!(err.contains("--grid `material.youngg`"), "{err}");
    assert!(
        err.contains("key `material.youngg`: unknown field"),
        "{err}"
    );
    let err = sweep_error(
        &out,
        &["--grid", "material.poisson=0.3,0.7", "--dry-run"],
        1,
    );
    assert!(err.contains("grid point 1 (material.poisson=0.7)"), "{err}");
    assert!(err.contains("material.poisson"), "{err}");
}

#[test]
fn a_broken_base_scene_is_reported_as_such() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let scene = test_scene("malformed.toml");
    let result = dreb(&[
        "sweep",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--grid",
        "material.young=1",
        "--dry-run",
    ]);
    result.expect_code(1);
    assert!(result.stderr.contains("invalid TOML"), "{}", result.stderr);
    assert!(
        !result.stderr.contains("--grid"),
        "not the grid's fault: {}",
        result.stderr
    );
    assert!(!out.exists());
}

#[test]
fn an_existing_output_folder_needs_force() {
    let dir = tempfile::tempdir().unwrap();
    let err = sweep_error(
        dir.path(),
        &["--grid", "material.young=1e5", "--dry-run"],
        1,
    );
    assert!(err.contains("already exists (pass --force"), "{err}");
    sweep(
        dir.path(),
        &["--grid", "material.young=1e5", "--dry-run", "--force"],
    )
    .expect_code(0);
}
