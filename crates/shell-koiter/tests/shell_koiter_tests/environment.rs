//! A paper strip painted with water on its top face (thesis Fig. 2.5): it
//! curls away from the wet side while the faces differ, and uncurls as the
//! moisture equalises through the thickness.

use geom_common::generators::{self, DiagonalPattern};
use nalgebra::Vector3;
use shell_koiter::diffusion::{Diffusion, Flux, Region, Side, Source, TimeWindow};
use shell_koiter::dynamics::{ShellOptions, ShellSimulation};
use shell_koiter::environment::{EnvironmentalShell, SwellingLaw};
use shell_koiter::growth::RestForms;
use shell_koiter::rest_state::rest_forms_of;
use shell_koiter::{KoiterShell, MidEdgeNormals, StVK};

/// Mean curvature tr(a⁻¹b)/2 over the strip's faces.
fn mean_curvature(sim: &ShellSimulation) -> f64 {
    let mut shape = sim.mesh().clone();
    shape
        .set_positions(
            sim.positions()
                .chunks_exact(3)
                .map(|c| Vector3::new(c[0], c[1], c[2]))
                .collect(),
        )
        .unwrap();
    let (a, b) = rest_forms_of(&shape, MidEdgeNormals::AreaWeighted);
    let n = a.len() as f64;
    a.iter()
        .zip(&b)
        .map(|(a, b)| 0.5 * (a.try_inverse().unwrap() * b).trace())
        .sum::<f64>()
        / n
}

#[test]
fn wetted_paper_strip_curls_and_uncurls() {
    // Table 2.1's paper: h = 0.1 mm, E = 2 GPa, ν = 0.3, ρ = 250 kg/m³,
    // μ = 0.0025 per unit of m. A 10 cm × 1 cm strip, top face wetted at a
    // rate that raises the mean moisture by 1 in 0.2 s; D = 1e-9 m²/s gives a
    // through-thickness relaxation time h²/(12 D) ≈ 0.8 s.
    let (h, mu, d) = (1e-4, 0.0025, 1e-9);
    let mesh = generators::grid(0.1, 0.01, 40, 4, DiagonalPattern::Fixed).unwrap();
    let n = mesh.num_faces();
    let material = StVK::new(2e9, 0.3);
    let reference = RestForms::no_growth(&mesh, MidEdgeNormals::AreaWeighted).unwrap();
    let rest = reference
        .clone()
        .into_rest_state(vec![h; n], vec![material; n])
        .unwrap();
    let diffusion = Diffusion::new(&mesh, &rest, d).unwrap();
    let options = ShellOptions {
        density: 250.0,
        ..ShellOptions::default()
    };
    let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
    let sim = ShellSimulation::try_new(mesh.clone(), energy, mesh.flat_positions(), &[], options)
        .unwrap();
    let wetting = Source::Flux(Flux {
        side: Side::Top,
        region: Region::All,
        rate: h / 0.2,
        window: TimeWindow::between(0.0, 0.2),
    });
    let mut shell = EnvironmentalShell::new(
        sim,
        diffusion,
        reference,
        SwellingLaw::Linear { mu },
        vec![h; n],
        vec![material; n],
        vec![wetting],
        true,
    );
    let dt = 0.01;
    let mut curvature = Vec::new();
    let mut difference = Vec::new();
    for _ in 0..300 {
        shell.step(dt).unwrap();
        curvature.push(mean_curvature(shell.simulation()));
        let top: f64 = shell.diffusion().top().iter().sum();
        let bottom: f64 = shell.diffusion().bottom().iter().sum();
        difference.push(top - bottom);
    }
    let (peak_step, peak) = curvature
        .iter()
        .enumerate()
        .map(|(i, c)| (i, c.abs()))
        .fold((0, 0.0), |best, x| if x.1 > best.1 { x } else { best });
    // Swelling the top (the normal side) gives b̄ < 0: the strip curls away
    // from the wet face. The linear law gives |b̄| ≈ μ Δm / h with Δm the
    // top–bottom difference, so the curvature is of order 10 m⁻¹ here.
    assert!(curvature[peak_step] < 0.0, "curls away from the wet side");
    assert!(peak > 2.0, "peak curvature {peak}");
    // The peak comes after wetting starts and before equalisation ends, and
    // three seconds later (≈ 4 relaxation times) most of it is gone.
    assert!(peak_step > 5 && peak_step < 150, "peak at step {peak_step}");
    let last = curvature.last().unwrap().abs();
    assert!(last < 0.2 * peak, "uncurls: {last} vs peak {peak}");
    // The top–bottom difference decays at the through-thickness rate
    // (measured ≈ 1.1 s⁻¹ against 12 D/h² = 1.2 s⁻¹): a factor of about 20
    // between its peak and t = 3 s.
    let max_difference = difference.iter().fold(0.0f64, |m, d| m.max(d.abs()));
    let last_difference = difference.last().unwrap().abs();
    assert!(
        last_difference < 0.1 * max_difference,
        "{last_difference} vs {max_difference}"
    );
}
