//! The quadratic bending energy with the meshless Laplacian of a point
//! sampling (thesis §3.4).

use geom_common::laplacian::barycentric_areas;
use geom_common::meshless_laplacian::{MeshlessLaplacian, MeshlessOptions};
use geom_common::testing::{check_gradient, check_hessian};
use mls_isometry::{
    IsometryConstraints, IsometryError, NeighbourhoodRule, ProjectionOptions, QuadraticBending,
    Samples, Simulation, StepOptions, bending_modulus,
};
use nalgebra::{DMatrix, Matrix3};

use super::*;

/// The bending modulus of the cases: E = 1 MPa, h = 1 mm, ν = 0.3.
fn stiffness() -> f64 {
    bending_modulus(1e6, 1e-3, 0.3)
}

/// A jittered `cells × cells` unit square as a bare point cloud: samples
/// with `k` nearest neighbours, plane-fit rest coordinates, areas 1/N.
fn cloud(cells: usize, k: usize, seed: u64) -> Samples {
    let points = sheet(1.0, cells, 0.3, seed).positions().to_vec();
    Samples::from_point_cloud(&points, NeighbourhoodRule::KNearest(k), 1.0, 0.2).unwrap()
}

fn meshless(samples: &Samples) -> MeshlessLaplacian {
    MeshlessLaplacian::new(samples.rest_coordinates(), &MeshlessOptions::default()).unwrap()
}

/// `Q d` per coordinate from the lower-triangle entries.
fn hessian_times(b: &QuadraticBending, d: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; d.len()];
    for (r, c, v) in b.hessian_entries() {
        for k in 0..3 {
            out[3 * r + k] += v * d[3 * c + k];
            if r != c {
                out[3 * c + k] += v * d[3 * r + k];
            }
        }
    }
    out
}

#[test]
fn meshless_bending_derivatives_match_finite_differences_and_hessian_is_psd() {
    let samples = cloud(6, 10, 3);
    let b = QuadraticBending::meshless(stiffness(), &meshless(&samples), samples.areas()).unwrap();
    let x = flatten(&perturbed(
        &onto_cylinder(samples.rest_positions(), 0.7),
        0.05,
        9,
    ));
    let energy = |x: &[f64]| b.energy(&unflatten(x));
    let gradient = |x: &[f64]| flatten(&b.gradient(&unflatten(x)));
    check_gradient(energy, gradient, &x, 1).assert_ok(1e-7);
    check_hessian(gradient, |_, d| hessian_times(&b, d), &x, None, 2).assert_ok(1e-7);

    // Q = k Lᵀ A L: every eigenvalue ≥ 0 up to round-off (1e-12 of the
    // largest), and the energy is ½ xᵀ Q x.
    let n = samples.len();
    let mut q = DMatrix::zeros(n, n);
    for (r, c, v) in b.hessian_entries() {
        q[(r, c)] = v;
        q[(c, r)] = v;
    }
    let eigen = q.symmetric_eigen().eigenvalues;
    let (lo, hi) = (eigen.min(), eigen.max());
    assert!(hi > 0.0 && lo > -1e-12 * hi, "{lo:e} {hi:e}");
}

#[test]
fn meshless_bending_vanishes_at_every_affine_flat_state() {
    // Stretched, sheared, rotated, moved flat images of a jittered cloud:
    // every row of L Y (one-sided ones too) and so the energy and gradient
    // vanish (1e-9 relative to the gradient of a bent state), while a bent
    // state has energy.
    let samples = cloud(8, 10, 7);
    let l = meshless(&samples);
    let b = QuadraticBending::meshless_interior(stiffness(), &l, samples.areas()).unwrap();
    let bent = onto_cylinder(samples.rest_positions(), 0.5);
    let norm = |g: &[Vector3<f64>]| g.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let reference = norm(&b.gradient(&bent));
    assert!(reference > 0.0 && b.energy(&bent) > 0.0);
    let mut rng = Pcg64::seed_from_u64(4);
    for _ in 0..3 {
        let a = Matrix3::from_fn(|_, _| rng.random_range(-1.5..1.5));
        let y: Vec<Vector3<f64>> = rigid(samples.rest_positions())
            .iter()
            .map(|p| a * p)
            .collect();
        assert!(norm(&b.gradient(&y)) < 1e-9 * reference);
        assert!(b.energy(&y) < 1e-18 * b.energy(&bent).max(1.0));
        let ly = l.apply(&y);
        let scale = norm(&l.apply(&bent));
        assert!(norm(&ly) < 1e-9 * scale);
        let all = QuadraticBending::meshless(stiffness(), &l, samples.areas()).unwrap();
        assert!(norm(&all.gradient(&y)) < 1e-9 * norm(&all.gradient(&bent)));
    }
}

/// The (all rows, interior rows) meshless energies of the cylinder wrap
/// (radius `r`) of a jittered `cells × cells` unit square sampled at the
/// vertices, 10 nearest neighbours, barycentric areas.
fn cylinder_energies(cells: usize, r: f64) -> (f64, f64) {
    let mesh = sheet(1.0, cells, 0.3, 13);
    let samples = Samples::from_mesh(&mesh, NeighbourhoodRule::KNearest(10), 0.2).unwrap();
    let areas = barycentric_areas(&mesh);
    let l = meshless(&samples);
    let all = QuadraticBending::meshless(stiffness(), &l, &areas).unwrap();
    let interior = QuadraticBending::meshless_interior(stiffness(), &l, &areas).unwrap();
    let y = onto_cylinder(mesh.positions(), r);
    (all.energy(&y), interior.energy(&y))
}

#[test]
fn cylinder_energy_converges_to_the_continuum_value() {
    // Wrapping the flat unit square isometrically onto a cylinder of radius
    // R: |ΔY| = 1/R everywhere, so E = (k/2) Area / R² (R = 0.5: 2k).
    // All rows: O(h²), under 1 % at h = 1/16 and shrinking by more than 3 at
    // h = 1/32 (observed 4.7e-3 → 1.2e-3, ratio 4.1). Interior rows miss a
    // strip about h/2 wide along the boundary: O(h), under 15 % at h = 1/16
    // and shrinking by more than 1.6 (observed 12.8 % → 6.3 %, ratio 2.0).
    let r = 0.5;
    let continuum = 0.5 * stiffness() / (r * r);
    let (coarse_all, coarse) = cylinder_energies(16, r);
    let (fine_all, fine) = cylinder_energies(32, r);
    let error = |e: f64| (e / continuum - 1.0).abs();
    assert!(error(coarse_all) < 0.01, "{}", error(coarse_all));
    assert!(
        error(coarse_all) / error(fine_all) > 3.0,
        "{coarse_all} → {fine_all}"
    );
    assert!(coarse < continuum && fine < continuum);
    assert!(error(coarse) < 0.15, "{}", error(coarse));
    assert!(error(coarse) / error(fine) > 1.6, "{coarse} → {fine}");
}

/// Relative difference of the meshless (radius 2.01 h) and interior
/// cotangent energies of the cylinder wrap of a regular `cells × cells` grid
/// with fixed diagonals (the five-point stencil inside).
fn grid_difference(cells: usize) -> f64 {
    let mesh = geom_common::generators::grid(
        1.0,
        1.0,
        cells,
        cells,
        geom_common::generators::DiagonalPattern::Fixed,
    )
    .unwrap();
    let rule = NeighbourhoodRule::Radius(2.01 / cells as f64);
    let samples = Samples::from_mesh(&mesh, rule, 0.2).unwrap();
    let areas = samples.areas();
    let m = QuadraticBending::meshless_interior(stiffness(), &meshless(&samples), areas).unwrap();
    let c = QuadraticBending::interior(stiffness(), &mesh, areas).unwrap();
    let y = onto_cylinder(mesh.positions(), 0.5);
    m.energy(&y) / c.energy(&y) - 1.0
}

#[test]
fn meshless_and_cotan_bending_agree_on_a_grid() {
    // Both sum the same (interior) rows with the same areas h², and both
    // Laplacians are O(h²) accurate there: the energies agree to 1 % at
    // h = 1/12 and the difference shrinks by more than 3 at h = 1/24
    // (observed −7.5e-3 → −2.0e-3).
    let coarse = grid_difference(12);
    let fine = grid_difference(24);
    assert!(coarse.abs() < 1e-2, "{coarse:e}");
    assert!(coarse.abs() / fine.abs() > 3.0, "{coarse:e} → {fine:e}");
}

#[test]
fn meshless_bending_rejects_bad_sizes_and_stiffness() {
    let samples = cloud(4, 8, 1);
    let l = meshless(&samples);
    let e = QuadraticBending::meshless(stiffness(), &l, &samples.areas()[1..]);
    assert!(matches!(e, Err(IsometryError::Length { .. })), "{e:?}");
    let e = QuadraticBending::meshless(-1.0, &l, samples.areas());
    assert!(
        matches!(e, Err(IsometryError::InvalidParameter { .. })),
        "{e:?}"
    );
    let mut areas = samples.areas().to_vec();
    areas[7] = 0.0;
    let e = QuadraticBending::meshless_interior(stiffness(), &l, &areas);
    assert!(
        matches!(e, Err(IsometryError::InvalidParameter { .. })),
        "{e:?}"
    );
}

/// A bare point cloud (a jittered `cells × cells` square of side 0.5, 10
/// nearest neighbours, areas 1/N, no mesh) pinned at the two corners of its
/// first edge, hanging under gravity for `steps` steps of 1 ms with the
/// meshless bending (without one-sided rows) of modulus `k`. Returns (drop
/// of the free edge's midpoint, bending energy, largest step violation).
fn hang(cells: usize, steps: usize, k: f64) -> (f64, f64, f64) {
    let points = sheet(0.5, cells, 0.3, 17).positions().to_vec();
    let rule = NeighbourhoodRule::KNearest(10);
    let samples = Samples::from_point_cloud(&points, rule, 0.25, 0.2).unwrap();
    let constraints =
        IsometryConstraints::new(samples.rest_coordinates(), samples.masses()).unwrap();
    let bending =
        QuadraticBending::meshless_interior(k, &meshless(&samples), samples.areas()).unwrap();
    let options = StepOptions {
        projection: ProjectionOptions {
            tolerance: 1e-2,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut sim = Simulation::new(
        points,
        samples.masses().to_vec(),
        Box::new(constraints),
        Some(bending),
        &[0, cells],
        options,
    )
    .unwrap();
    let mut violation: f64 = 0.0;
    for _ in 0..steps {
        violation = violation.max(sim.step().unwrap().projection.violation);
    }
    let mid = cells * (cells + 1) + cells / 2;
    (-sim.positions()[mid].z, sim.bending_energy(), violation)
}

#[test]
fn a_bare_point_cloud_sheet_bends_under_gravity() {
    // 0.15 s of hanging from two corners: the free edge falls (more than
    // 5 cm; observed 15 cm), the sheet is bent (positive bending energy),
    // every step ends within the tolerance 1e-2, and the bending acts: a
    // 100 times stiffer sheet falls less (by more than 3 %; observed 7 %).
    let (drop, energy, violation) = hang(12, 150, stiffness());
    let (drop_stiff, _, _) = hang(12, 150, 100.0 * stiffness());
    assert!(drop > 0.05, "{drop}");
    assert!(energy > 0.0 && energy.is_finite(), "{energy}");
    assert!(violation <= 1e-2, "{violation}");
    assert!(drop_stiff < 0.97 * drop, "{drop_stiff} vs {drop}");
}
