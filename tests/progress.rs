//! The progress bar of `dreb run`: drawn on a terminal (a pseudo-terminal
//! made by util-linux `script`), absent with `--quiet` and when stderr is a
//! pipe.

use std::process::Command;

use dreb_tests::{dreb, dreb_binary, test_scene};

/// `dreb [FLAGS] run falling_grid.toml` for 5 steps into a new folder.
fn run_args(out: &std::path::Path, flags: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = flags.iter().map(|f| f.to_string()).collect();
    args.extend(
        [
            "run",
            test_scene("falling_grid.toml").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--set",
            "time.duration=0.05",
            "--record",
            "none",
        ]
        .map(String::from),
    );
    args
}

/// What a terminal shows of `dreb ARGS` (stdout and stderr), or `None`
/// if `script` is not installed.
fn on_a_terminal(args: &[String]) -> Option<String> {
    let mut line = dreb_binary().display().to_string();
    for a in args {
        line.push_str(&format!(" '{a}'"));
    }
    let out = match Command::new("script")
        .args(["-q", "-e", "-c", &line, "/dev/null"])
        .env("TERM", "xterm")
        .output()
    {
        Ok(out) => out,
        Err(e) if std::env::var_os("CI").is_none() => {
            eprintln!("SKIPPED: util-linux `script` cannot start: {e}");
            return None;
        }
        Err(e) => panic!("util-linux `script` cannot start: {e}"),
    };
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "dreb on a terminal failed:\n{text}");
    Some(text)
}

#[test]
fn a_terminal_shows_the_bar_with_time_step_rate_and_eta() {
    let dir = tempfile::tempdir().unwrap();
    let Some(screen) = on_a_terminal(&run_args(&dir.path().join("a"), &[])) else {
        return;
    };
    assert!(screen.contains("step 5/5"), "{screen}");
    assert!(screen.contains("t = 0.050 s"), "{screen}");
    assert!(
        screen.contains("steps/s") && screen.contains("ETA"),
        "{screen}"
    );
    assert!(screen.contains("run finished"), "{screen}");
}

#[test]
fn quiet_hides_the_bar() {
    let dir = tempfile::tempdir().unwrap();
    let Some(screen) = on_a_terminal(&run_args(&dir.path().join("a"), &["--quiet"])) else {
        return;
    };
    assert!(screen.contains("run finished"), "{screen}");
    assert!(!screen.contains("steps/s"), "{screen}");
}

#[test]
fn a_pipe_gets_no_bar() {
    let dir = tempfile::tempdir().unwrap();
    let args = run_args(&dir.path().join("a"), &[]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = dreb(&args);
    out.expect_code(0);
    assert!(!out.stderr.contains("steps/s"), "{}", out.stderr);
}
