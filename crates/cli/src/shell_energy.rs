//! `dreb shell energy`: the discrete Koiter energy of a deformed mesh.

use std::fmt::Write as _;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use geom_common::assembly::{Assembler, HessianPattern};
use geom_common::io;
use serde::Serialize;
use shell_koiter::growth::RestForms;
use shell_koiter::{KoiterShell, MidEdgeNormals, ShellRestState, StVK};

use crate::args::{EnergyArgs, NormalsArg};

#[derive(Serialize)]
struct EnergyReport {
    stretching: f64,
    bending: f64,
    total: f64,
    faces: usize,
    normals: MidEdgeNormals,
}

/// Prints the stretching, bending and total energy.
pub fn shell_energy(args: &EnergyArgs) -> Result<ExitCode> {
    if !(args.thickness.is_finite() && args.thickness > 0.0) {
        bail!("--thickness {} must be a finite number > 0", args.thickness);
    }
    if !(args.young.is_finite() && args.young > 0.0) {
        bail!("--young {} must be a finite number > 0", args.young);
    }
    if !(0.0..0.5).contains(&args.poisson) {
        bail!("--poisson {} must satisfy 0 <= ν < 0.5", args.poisson);
    }
    let normals = match args.normals {
        NormalsArg::AreaWeighted => MidEdgeNormals::AreaWeighted,
        NormalsArg::UnitAverage => MidEdgeNormals::UnitAverage,
    };
    let rest = io::read_mesh(&args.rest)?;
    let deformed = io::read_mesh(&args.deformed)?;
    if rest.faces() != deformed.faces() || rest.num_vertices() != deformed.num_vertices() {
        bail!(
            "{} and {} do not have the same vertices and faces",
            args.rest.display(),
            args.deformed.display()
        );
    }
    let material = StVK::new(args.young, args.poisson);
    let state = match &args.rest_forms {
        None => ShellRestState::from_rest_mesh(&rest, normals, args.thickness, material)?,
        Some(path) => {
            let n = rest.num_faces();
            RestForms::read_json(path, n)
                .and_then(|forms| forms.into_rest_state(vec![args.thickness; n], vec![material; n]))
                .with_context(|| format!("cannot use rest forms from {}", path.display()))?
        }
    };
    let energy = KoiterShell::new(&rest, state, normals);
    let x = deformed.flat_positions();
    let (stretching, bending) = energy.energies(&x);
    let report = EnergyReport {
        stretching,
        bending,
        total: stretching + bending,
        faces: rest.num_faces(),
        normals,
    };
    if let Some(path) = &args.gradient {
        let mut assembler = Assembler::new(HessianPattern::new(&energy, x.len()));
        let mut g = vec![0.0; x.len()];
        assembler.gradient_into(&energy, &x, &mut g);
        let mut text = String::new();
        for c in g.chunks_exact(3) {
            let _ = writeln!(text, "{:e} {:e} {:e}", c[0], c[1], c[2]);
        }
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("serialisable")
        );
    } else {
        println!("stretching: {:.17e}", report.stretching);
        println!("bending:    {:.17e}", report.bending);
        println!("total:      {:.17e}", report.total);
    }
    Ok(ExitCode::SUCCESS)
}
