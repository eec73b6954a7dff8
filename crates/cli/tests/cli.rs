//! Smoke tests of the `dreb` binary's argument handling. The end-to-end tests
//! on scenes and meshes live in the workspace's `tests/` crate; this file also
//! makes `cargo test --workspace` build the binary they run.

use std::process::Command;

fn dreb(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dreb"))
        .args(args)
        .output()
        .expect("dreb starts")
}

#[test]
fn help_lists_the_subcommands() {
    let out = dreb(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for sub in ["run", "validate", "mesh"] {
        assert!(text.contains(sub), "`{sub}` missing from --help:\n{text}");
    }
}

#[test]
fn version_is_the_package_version() {
    let out = dreb(&["--version"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains(env!("CARGO_PKG_VERSION")));
}

#[test]
fn unknown_subcommand_is_a_usage_error() {
    let out = dreb(&["frobnicate"]);
    assert_eq!(out.status.code(), Some(2));
}
