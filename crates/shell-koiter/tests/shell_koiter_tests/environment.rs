//! A paper strip painted with water on its top face (thesis Fig. 2.5): it
//! curls away from the wet side while the faces differ, and uncurls as the
//! moisture equalises through the thickness.

use geom_common::generators::{self, DiagonalPattern};
use nalgebra::Vector3;
use shell_koiter::diffusion::{Diffusion, Flux, Region, Side, Source, TimeWindow};
use shell_koiter::dynamics::{ShellOptions, ShellSimulation};
use shell_koiter::environment::{EnvironmentalShell, FaceSwelling, SwellingLaw, SwellingMemory};
use shell_koiter::growth::{Bilayer, FaceMoisture, RestForms, isotropic_swelling};
use shell_koiter::rest_state::rest_forms_of;
use shell_koiter::{KoiterShell, MidEdgeNormals, ShellError, StVK};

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

#[test]
fn isotropic_swelling_scales_a0_by_the_mean_factor_and_keeps_b0() {
    let mesh = generators::icosphere(1.0, 1).unwrap();
    let reference = RestForms::no_growth(&mesh, MidEdgeNormals::AreaWeighted).unwrap();
    let n = mesh.num_faces();
    let plus: Vec<f64> = (0..n).map(|f| f as f64 / n as f64).collect();
    let minus: Vec<f64> = (0..n).map(|f| 1.0 - f as f64 / n as f64).collect();
    let moisture = FaceMoisture::from_faces(plus.clone(), minus.clone()).unwrap();
    let mu = -0.2;
    let forms = isotropic_swelling(&reference, &moisture, mu).unwrap();
    for f in 0..n {
        let factor = 1.0 + 0.5 * (plus[f] + minus[f]) * mu;
        let expected = reference.a_bar()[f] * (factor * factor);
        assert!((forms.a_bar()[f] - expected).norm() <= 1e-14 * expected.norm());
        assert_eq!(forms.b_bar()[f], reference.b_bar()[f]);
    }
    // 1 + m̄μ = 1 − 5 · 0.2 = 0 on face 3: named.
    let mut bad = vec![0.0; n];
    bad[3] = 5.0;
    let moisture = FaceMoisture::from_faces(bad.clone(), bad).unwrap();
    let err = isotropic_swelling(&reference, &moisture, mu).unwrap_err();
    assert!(
        matches!(err, ShellError::SwellingFactorNotPositive { face: 3, .. }),
        "{err}"
    );
}

#[test]
fn face_swelling_applies_each_law_on_its_own_faces() {
    let mesh = generators::grid(1.0, 1.0, 6, 6, DiagonalPattern::Fixed).unwrap();
    let reference = RestForms::no_growth(&mesh, MidEdgeNormals::AreaWeighted).unwrap();
    let n = mesh.num_faces();
    let moisture = FaceMoisture::uniform(n, 2.0, -1.0).unwrap();
    let thickness = vec![0.01; n];
    let linear = SwellingLaw::Linear { mu: 0.01 };
    let bilayer = SwellingLaw::Bilayer(Bilayer {
        mu_plus: 0.0,
        mu_minus: 0.03,
    });
    let face_law: Vec<usize> = (0..n).map(|f| f % 2).collect();
    let split = FaceSwelling::try_new(vec![linear.clone(), bilayer.clone()], face_law).unwrap();
    let forms = split.rest_forms(&reference, &moisture, &thickness).unwrap();
    let all_linear = linear
        .rest_forms(&reference, &moisture, &thickness)
        .unwrap();
    let all_bilayer = bilayer
        .rest_forms(&reference, &moisture, &thickness)
        .unwrap();
    for f in 0..n {
        let expected = if f % 2 == 0 {
            &all_linear
        } else {
            &all_bilayer
        };
        assert_eq!(forms.a_bar()[f], expected.a_bar()[f], "face {f}");
        assert_eq!(forms.b_bar()[f], expected.b_bar()[f], "face {f}");
    }
    // A law index that does not exist, and an error on a subset face
    // reported with its mesh index (face 7 uses law 1: 1 − 40 · 0.03 < 0).
    assert!(matches!(
        FaceSwelling::try_new(vec![linear.clone()], vec![0, 1]),
        Err(ShellError::IndexOutOfRange { index: 1, .. })
    ));
    let mut minus = vec![0.0; n];
    minus[7] = -40.0;
    let moisture = FaceMoisture::from_faces(vec![0.0; n], minus).unwrap();
    let err = split
        .rest_forms(&reference, &moisture, &thickness)
        .unwrap_err();
    assert!(
        matches!(err, ShellError::SwellingFactorNotPositive { face: 7, .. }),
        "{err}"
    );
}

#[test]
fn relative_diffusivity_scales_the_diffusion_coefficient() {
    // One step with D and factors f everywhere equals one with D·f; a
    // factor of 0 is rejected with the face.
    let mesh = generators::grid(0.1, 0.05, 8, 4, DiagonalPattern::Alternating).unwrap();
    let n = mesh.num_faces();
    let rest = RestForms::no_growth(&mesh, MidEdgeNormals::AreaWeighted)
        .unwrap()
        .into_rest_state(vec![1e-3; n], vec![StVK::new(1e6, 0.3); n])
        .unwrap();
    let nv = mesh.num_vertices();
    let top: Vec<f64> = (0..nv).map(|v| (v as f64 * 0.37).sin()).collect();
    let bottom: Vec<f64> = (0..nv).map(|v| (v as f64 * 0.11).cos()).collect();
    let mut scaled = Diffusion::new(&mesh, &rest, 1e-6).unwrap();
    scaled.set_relative_diffusivity(&vec![0.25; n]).unwrap();
    let mut direct = Diffusion::new(&mesh, &rest, 0.25e-6).unwrap();
    for d in [&mut scaled, &mut direct] {
        d.set_values(&top, &bottom).unwrap();
        d.step(0.1, &[], 0.0).unwrap();
    }
    let diff = scaled
        .top()
        .iter()
        .chain(scaled.bottom())
        .zip(direct.top().iter().chain(direct.bottom()))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(diff < 1e-12, "{diff}");
    let moved = scaled
        .top()
        .iter()
        .zip(&top)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(moved > 1e-3, "the step diffused: {moved}");
    let mut zero = vec![1.0; n];
    zero[5] = 0.0;
    assert!(matches!(
        scaled.set_relative_diffusivity(&zero),
        Err(ShellError::InvalidValue { index: 5, .. })
    ));
}

#[test]
fn peak_memory_keeps_the_largest_shrinkage_after_cooling() {
    // Heat-shrinking plastic (isotropic, μ = −0.003 per kelvin) on a small
    // square: warmed to 100 K the rest metric is (1 − 0.3)² a⁰. Cooled back to
    // 0 K, the reversible law returns to a⁰ while the peak memory keeps
    // (0.7)² a⁰ (both to 1e-12 relative); a later, milder warming (50 K)
    // changes nothing under the memory. Setting the memory again forgets
    // the peak.
    let mesh = generators::grid(0.1, 0.1, 4, 4, DiagonalPattern::Fixed).unwrap();
    let (n, nv) = (mesh.num_faces(), mesh.num_vertices());
    let material = StVK::new(3e9, 0.35);
    let reference = RestForms::no_growth(&mesh, MidEdgeNormals::AreaWeighted).unwrap();
    let rest = reference
        .clone()
        .into_rest_state(vec![1e-3; n], vec![material; n])
        .unwrap();
    let diffusion = Diffusion::new(&mesh, &rest, 1e-7).unwrap();
    let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
    let sim = ShellSimulation::try_new(
        mesh.clone(),
        energy,
        mesh.flat_positions(),
        &[],
        ShellOptions::default(),
    )
    .unwrap();
    let mut shell = EnvironmentalShell::new(
        sim,
        diffusion,
        reference.clone(),
        SwellingLaw::Isotropic { mu: -0.003 },
        vec![1e-3; n],
        vec![material; n],
        vec![],
        false,
    );
    let scale = |shell: &mut EnvironmentalShell, t: f64| -> Vec<f64> {
        shell
            .diffusion_mut()
            .set_values(&vec![t; nv], &vec![t; nv])
            .unwrap();
        shell.sync_rest_state().unwrap();
        let forms = shell.current_rest_forms().unwrap();
        forms
            .a_bar()
            .iter()
            .zip(reference.a_bar())
            .map(|(a, a0)| a[(0, 0)] / a0[(0, 0)])
            .collect()
    };
    let all_near = |s: &[f64], value: f64| s.iter().all(|x| (x / value - 1.0).abs() < 1e-12);
    assert_eq!(shell.memory(), SwellingMemory::Current);
    assert!(all_near(&scale(&mut shell, 100.0), 0.49));
    assert!(all_near(&scale(&mut shell, 0.0), 1.0));
    shell.set_memory(SwellingMemory::Peak);
    assert!(all_near(&scale(&mut shell, 100.0), 0.49));
    assert!(all_near(&scale(&mut shell, 0.0), 0.49));
    assert!(all_near(&scale(&mut shell, 50.0), 0.49));
    shell.set_memory(SwellingMemory::Peak);
    assert!(all_near(&scale(&mut shell, 0.0), 1.0));
}
