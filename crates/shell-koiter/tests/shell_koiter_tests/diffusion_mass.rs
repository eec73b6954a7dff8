//! The lumped mass option of the diffusion: element properties, the
//! discrete maximum principle under a one-sided flux, and conservation.

use geom_common::TriMesh;
use geom_common::generators::{DiagonalPattern, grid};
use nalgebra::Matrix2;
use shell_koiter::diffusion::element::{
    lumped_prism_mass, lumped_prism_stiffness, prism_mass, prism_stiffness,
};
use shell_koiter::diffusion::{
    Diffusion, Exchange, Flux, MassMatrix, Region, Side, Source, TimeWindow,
};
use shell_koiter::fundamental_forms::first_fundamental_form;

fn forms(mesh: &TriMesh) -> Vec<Matrix2<f64>> {
    let x = mesh.positions();
    mesh.faces()
        .iter()
        .map(|f| first_fundamental_form(&f.map(|v| x[v])))
        .collect()
}

/// A 1 cm square sheet of paper thickness (0.1 mm), 12 × 12 cells with
/// right triangles (no obtuse angle), D = 3·10⁻¹⁰ m²/s.
fn sheet(mass: MassMatrix) -> (TriMesh, Diffusion) {
    let mesh = grid(0.01, 0.01, 12, 12, DiagonalPattern::Alternating).unwrap();
    let h = vec![1e-4; mesh.num_faces()];
    let mut d = Diffusion::from_forms(&mesh, &forms(&mesh), &h, 3e-10).unwrap();
    d.set_mass_matrix(mass);
    assert_eq!(d.mass_matrix(), mass);
    (mesh, d)
}

/// Water painted on the top face of the left half for the whole run.
fn painting(mesh: &TriMesh) -> Vec<Source> {
    vec![Source::Flux(Flux {
        side: Side::Top,
        region: Region::faces_where(mesh, |c| c.x < 0.005),
        rate: 2e-6,
        window: TimeWindow::ALWAYS,
    })]
}

fn min_value(d: &Diffusion) -> f64 {
    d.top()
        .iter()
        .chain(d.bottom())
        .fold(f64::INFINITY, |m, &v| m.min(v))
}

#[test]
fn lumped_matrices_have_the_consistent_row_sums_and_m_matrix_signs() {
    let a = Matrix2::new(2.0, 0.3, 0.3, 1.5);
    let h = 0.02;
    let (m, k) = (prism_mass(&a, h), prism_stiffness(&a, h));
    let (ml, kl) = (lumped_prism_mass(&a, h), lumped_prism_stiffness(&a, h));
    for r in 0..6 {
        let row = |x: &nalgebra::Matrix6<f64>| x.row(r).sum();
        assert!((row(&ml) - row(&m)).abs() < 1e-15 * row(&m));
        assert!(
            row(&kl).abs() < 1e-12 * kl[(r, r)],
            "row {r} of K^L sums to {}",
            row(&kl)
        );
        for c in 0..6 {
            assert_eq!(ml[(r, c)] == 0.0, r != c, "M^L is diagonal");
            assert!((kl[(r, c)] - kl[(c, r)]).abs() < 1e-15 * kl[(r, r)]);
        }
    }
    // This ā has all angles acute, so every off-diagonal entry of K^L is
    // ≤ 0, while the consistent K has positive ones (its Y ⊗ P part).
    let off = |x: &nalgebra::Matrix6<f64>| {
        (0..6)
            .flat_map(|r| (0..6).filter(move |&c| c != r).map(move |c| (r, c)))
            .map(|(r, c)| x[(r, c)])
            .fold(f64::NEG_INFINITY, f64::max)
    };
    assert!(off(&kl) <= 0.0, "largest off-diagonal of K^L: {}", off(&kl));
    assert!(off(&k) > 0.0);
}

#[test]
fn lumped_mass_keeps_the_dry_face_non_negative_under_a_one_sided_flux() {
    let dt = 0.05;
    let mut minima = Vec::new();
    for mass in [MassMatrix::Consistent, MassMatrix::Lumped] {
        let (mesh, mut d) = sheet(mass);
        let sources = painting(&mesh);
        let mut lowest = f64::INFINITY;
        for step in 0..40 {
            d.step(dt, &sources, step as f64 * dt).unwrap();
            lowest = lowest.min(min_value(&d));
        }
        minima.push(lowest);
    }
    // The consistent Galerkin profile of a wet skin dips below 0 on the dry
    // face (documented in docs/shell.md); the lumped one may not, beyond
    // round-off of the ~1 % values.
    assert!(minima[0] < -1e-4, "consistent minimum {:e}", minima[0]);
    assert!(minima[1] >= -1e-15, "lumped minimum {:e}", minima[1]);
}

#[test]
fn lumped_mass_conserves_moisture_to_round_off() {
    let (mesh, mut d) = sheet(MassMatrix::Lumped);
    let sources = painting(&mesh);
    let dt = 0.05;
    let area = d.region_area(&match &sources[0] {
        Source::Flux(f) => f.region.clone(),
        _ => unreachable!(),
    });
    let area = area.unwrap();
    for step in 0..20 {
        d.step(dt, &sources, step as f64 * dt).unwrap();
    }
    let injected = 20.0 * dt * 2e-6 * area;
    assert!(((d.total() - injected) / injected).abs() < 1e-12);
    // Closed afterwards: the total stays put while the field equalises.
    let before = d.total();
    for step in 20..60 {
        d.step(dt, &[], step as f64 * dt).unwrap();
    }
    assert!(((d.total() - before) / before).abs() < 1e-12);
}

#[test]
fn lumped_drying_stays_between_ambient_and_the_initial_value() {
    let (mesh, mut d) = sheet(MassMatrix::Lumped);
    let n = mesh.num_vertices();
    d.set_values(&vec![5.0; n], &vec![5.0; n]).unwrap();
    let drying = [Source::Exchange(Exchange {
        side: Side::Top,
        region: Region::All,
        rate: 2e-5,
        ambient: 0.0,
        window: TimeWindow::ALWAYS,
    })];
    for step in 0..40 {
        d.step(0.05, &drying, step as f64 * 0.05).unwrap();
        let max = d
            .top()
            .iter()
            .chain(d.bottom())
            .fold(0.0f64, |m, &v| m.max(v));
        assert!(
            min_value(&d) >= 0.0 && max <= 5.0 * (1.0 + 1e-14),
            "step {step}"
        );
    }
    // It dried: the top is well below the bottom.
    assert!(d.top()[0] < 0.9 * d.bottom()[0]);
}
