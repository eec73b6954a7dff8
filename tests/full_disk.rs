//! A recording written to a full disk fails the run with an error that
//! names the file and the cause. `/dev/full` (Linux) fails every write with
//! ENOSPC; the run folder's `recording.*` is a symbolic link to it, as an
//! output path on a full file system would be, and `--force` writes into
//! the existing folder.

#![cfg(target_os = "linux")]

use std::path::Path;

use dreb_tests::{dreb, test_scene};
use serde_json::Value;

/// Runs falling_grid.toml into `out` (which exists) recording `backend`;
/// returns stderr of the failed run.
fn failed_run(out: &Path, backend: &str) -> String {
    let result = dreb(&[
        "run",
        test_scene("falling_grid.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--force",
        "--record",
        backend,
    ]);
    result.expect_code(1);
    result.stderr
}

fn full_disk_recording(file: &str, backend: &str) {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join(file);
    std::os::unix::fs::symlink("/dev/full", &target).unwrap();
    let err = failed_run(dir.path(), backend);
    let named = format!("{}: cannot record", target.display());
    assert!(err.contains(&named), "names {file}: {err}");
    assert!(err.contains("No space left on device"), "says why: {err}");
    // The report (on a disk with space) records the failure.
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap())
            .unwrap();
    assert_eq!(report["status"], "failed");
    assert!(
        report["error"].as_str().unwrap().contains(&named),
        "{report}"
    );
}

#[test]
fn mcap_on_a_full_disk_names_the_file() {
    full_disk_recording("recording.mcap", "mcap");
}

#[test]
fn rrd_on_a_full_disk_names_the_file() {
    full_disk_recording("recording.rrd", "rrd");
}

#[test]
fn a_report_on_a_full_disk_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("report.json");
    std::os::unix::fs::symlink("/dev/full", &report).unwrap();
    let err = failed_run(dir.path(), "none");
    assert!(
        err.contains(&format!("cannot write {}", report.display())),
        "{err}"
    );
    assert!(err.contains("No space left on device"), "{err}");
}
