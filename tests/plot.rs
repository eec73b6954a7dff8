//! `dreb plot RUN_DIR`: figures of a short recorded run, as valid PNG and
//! SVG files, and named errors for a missing run folder, a run without
//! MCAP recording, a file that is not MCAP and a recording with nothing to
//! plot.

use std::path::Path;

use dreb_tests::{dreb, test_scene};

/// The figures of a dynamic shell run (`scalar_substeps`: the sub-steps per
/// time step of the step halving, a scalar without a family of its own).
const FIGURES: [&str; 5] = [
    "energy",
    "solver",
    "residual",
    "scalar_substeps",
    "displacement",
];

/// `dreb run falling_grid.toml` for 5 steps into `out`, recording `record`.
fn short_run(out: &Path, record: &str) {
    dreb(&[
        "run",
        test_scene("falling_grid.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "time.duration=0.05",
        "--record",
        record,
    ])
    .expect_code(0);
}

/// Width and height from a PNG's signature and IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert!(bytes.len() > 33, "PNG of {} bytes", bytes.len());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR", "first chunk is IHDR");
    let be = |b: &[u8]| u32::from_be_bytes(b.try_into().unwrap());
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

#[test]
fn a_recorded_run_plots_as_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    short_run(&run, "mcap");
    let figures = dir.path().join("figures");
    let out = dreb(&[
        "plot",
        run.to_str().unwrap(),
        "--out",
        figures.to_str().unwrap(),
        "--format",
        "png,svg",
    ]);
    out.expect_code(0);
    let mut expected = Vec::new();
    for name in FIGURES {
        for ext in ["png", "svg"] {
            expected.push(figures.join(format!("{name}.{ext}")));
        }
    }
    let printed: Vec<&str> = out.stdout.lines().collect();
    let expected_names: Vec<String> = expected.iter().map(|p| p.display().to_string()).collect();
    assert_eq!(printed, expected_names, "dreb plot lists what it wrote");

    for name in FIGURES {
        let png = std::fs::read(figures.join(format!("{name}.png"))).unwrap();
        assert_eq!(png_size(&png), (900, 540), "{name}.png");
        let svg = std::fs::read_to_string(figures.join(format!("{name}.svg"))).unwrap();
        assert!(svg.starts_with("<svg "), "{name}.svg starts with <svg");
        assert!(svg.trim_end().ends_with("</svg>"), "{name}.svg is complete");
        assert_eq!(
            svg.matches("<svg").count(),
            svg.matches("</svg>").count(),
            "{name}.svg balances its root element"
        );
        assert!(svg.contains("<polyline"), "{name}.svg draws lines");
    }
    // Axis labels with units, as text.
    let energy = std::fs::read_to_string(figures.join("energy.svg")).unwrap();
    assert!(energy.contains("simulated time (s)"), "time axis label");
    assert!(energy.contains("energy (J)"), "energy axis label");
    for series in ["stretching_energy", "bending_energy", "kinetic_energy"] {
        assert!(energy.contains(series), "legend names {series}");
    }
    let solver = std::fs::read_to_string(figures.join("solver.svg")).unwrap();
    assert!(solver.contains("newton_iterations") && solver.contains("line_search_steps"));
}

#[test]
fn default_output_is_the_plots_folder_of_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    short_run(&run, "mcap");
    dreb(&["plot", run.to_str().unwrap()]).expect_code(0);
    let png = std::fs::read(run.join("plots/energy.png")).unwrap();
    assert_eq!(png_size(&png), (900, 540));
    assert!(!run.join("plots/energy.svg").exists(), "PNG is the default");
}

/// Stderr of a `dreb plot` that must fail with exit code 1.
fn plot_error(run: &Path) -> String {
    let out = dreb(&["plot", run.to_str().unwrap()]);
    out.expect_code(1);
    out.stderr
}

#[test]
fn a_missing_run_folder_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no_such_run");
    let err = plot_error(&missing);
    assert!(
        err.contains(&format!("run folder {} does not exist", missing.display())),
        "{err}"
    );
}

#[test]
fn a_run_without_mcap_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    short_run(&run, "none");
    let err = plot_error(&run);
    assert!(err.contains("recording.mcap not found"), "{err}");
    assert!(err.contains("--record mcap"), "says how to get one: {err}");
}

#[test]
fn a_file_that_is_not_mcap_is_named() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("recording.mcap"), b"not an mcap file").unwrap();
    let err = plot_error(dir.path());
    assert!(err.contains("not a readable MCAP recording"), "{err}");
    assert!(err.contains("recording.mcap"), "{err}");
}

/// One MCAP record: opcode, little-endian length, body.
fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![opcode];
    r.extend((body.len() as u64).to_le_bytes());
    r.extend(body);
    r
}

/// An MCAP string: little-endian u32 length, bytes.
fn string(s: &str) -> Vec<u8> {
    let mut b = (s.len() as u32).to_le_bytes().to_vec();
    b.extend(s.as_bytes());
    b
}

#[test]
fn a_recording_without_plottable_channels_is_named() {
    // A valid MCAP file (spec: magic, header, data end, footer, magic) that
    // holds no message.
    const MAGIC: &[u8] = b"\x89MCAP0\r\n";
    let mut file = MAGIC.to_vec();
    file.extend(record(0x01, &[string(""), string("test")].concat()));
    file.extend(record(0x0F, &0u32.to_le_bytes()));
    file.extend(record(0x02, &[0u8; 20]));
    file.extend(MAGIC);
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("recording.mcap"), file).unwrap();
    let err = plot_error(dir.path());
    assert!(err.contains("no plottable channels"), "{err}");
}
