//! The mid-edge operators with one director angle per edge (tan, sin):
//! derivatives in positions and angles against finite differences, zero at
//! rest, invariances, and consistency of the bending energy on grids where
//! the averaged operator is not consistent.

use geom_common::TriMesh;
use geom_common::alignment::aligned_distances;
use geom_common::assembly::{Assembler, ElementEnergy, HessianPattern, PsdProjection};
use geom_common::generators::{self, DiagonalPattern};
use geom_common::newton::NewtonOptions;
use geom_common::testing::{
    check_element_gradient, check_element_hessian, check_energy_gradient, check_energy_hessian,
};
use nalgebra::{Rotation3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use shell_koiter::dynamics::{ShellOptions, ShellSimulation};
use shell_koiter::growth;
use shell_koiter::midedge_director::rest_state_from_rest_mesh;
use shell_koiter::{DirectorVariant, KoiterShell, MidEdgeNormals, ShapeOperator, StVK};

use super::koiter_energy::{FD_TOLERANCE, curved_meshes, deformed, gather, perturbed_rest, sheet};

const OPERATORS: [(ShapeOperator, DirectorVariant); 2] = [
    (ShapeOperator::MidEdgeTan, DirectorVariant::Tan),
    (ShapeOperator::MidEdgeSin, DirectorVariant::Sin),
];

/// Positions followed by random angles of size up to 0.3 (directors tilted
/// well away from the bisectors, still far from tan's pole at ψ = π/2).
fn with_random_angles(energy: &KoiterShell, positions: &[f64], seed: u64) -> Vec<f64> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut x = energy.initial_dofs(positions);
    for theta in &mut x[positions.len()..] {
        *theta = rng.random_range(-0.3..0.3);
    }
    x
}

#[test]
fn element_derivatives_in_positions_and_angles_match_finite_differences() {
    let mesh = sheet();
    for (operator, _) in OPERATORS {
        let energy = KoiterShell::with_shape_operator(&mesh, perturbed_rest(&mesh, 2), operator);
        let x = with_random_angles(&energy, &deformed(&mesh, 1), 3);
        let mut boundary_faces = 0;
        for e in 0..energy.num_elements() {
            let x_e = gather(&energy, e, &x);
            if x_e.len() < 21 {
                boundary_faces += 1;
            }
            // The random directions of the checks cover all local DOFs, the
            // three angles included.
            let g = check_element_gradient(&energy, e, &x_e, 10 + e as u64);
            g.assert_ok(FD_TOLERANCE);
            assert!(g.second_order_observed(), "{operator:?} face {e}: {g:?}");
            let h = check_element_hessian(&energy, e, &x_e, 20 + e as u64);
            h.assert_ok(FD_TOLERANCE);
            assert!(h.second_order_observed(), "{operator:?} face {e}: {h:?}");
        }
        assert!(boundary_faces > 0, "the sheet has boundary faces to check");
    }
}

#[test]
fn angle_derivatives_match_finite_differences() {
    // The same check restricted to the angles: a direction along the
    // positions could hide an error in the angle entries behind the larger
    // position terms.
    let mesh = sheet();
    for (operator, _) in OPERATORS {
        let energy = KoiterShell::with_shape_operator(&mesh, perturbed_rest(&mesh, 4), operator);
        let x = with_random_angles(&energy, &deformed(&mesh, 5), 6);
        let pattern = HessianPattern::new(&energy, x.len());
        let mut assembler = Assembler::new(pattern);
        let mut g = vec![0.0; x.len()];
        assembler.gradient_into(&energy, &x, &mut g);
        let base = 3 * mesh.num_vertices();
        for k in [base, base + 3, x.len() - 1] {
            let step = 1e-6;
            let mut xp = x.clone();
            xp[k] += step;
            let mut xm = x.clone();
            xm[k] -= step;
            let fd = (assembler.value(&energy, &xp) - assembler.value(&energy, &xm)) / (2.0 * step);
            assert!(
                (fd - g[k]).abs() < 1e-7 * g[k].abs().max(1e-3),
                "{operator:?} DOF {k}: {fd} vs {}",
                g[k]
            );
        }
    }
}

#[test]
fn assembled_derivatives_match_finite_differences() {
    let mesh = sheet();
    for (operator, _) in OPERATORS {
        let energy = KoiterShell::with_shape_operator(&mesh, perturbed_rest(&mesh, 7), operator);
        let x = with_random_angles(&energy, &deformed(&mesh, 8), 9);
        let pattern = HessianPattern::new(&energy, x.len());
        check_energy_gradient(&energy, &pattern, &x, 7).assert_ok(FD_TOLERANCE);
        check_energy_hessian(&energy, &pattern, &x, 8).assert_ok(FD_TOLERANCE);
    }
}

#[test]
fn energy_and_gradient_vanish_at_rest_with_zero_angles() {
    for mesh in curved_meshes() {
        for (operator, variant) in OPERATORS {
            let rest =
                rest_state_from_rest_mesh(&mesh, variant, 0.05, StVK::new(1.0, 0.3)).unwrap();
            assert!(
                (0..rest.num_faces()).any(|f| rest.b_bar(f).norm() > 0.1),
                "the rest mesh is curved"
            );
            let energy = KoiterShell::with_shape_operator(&mesh, rest, operator);
            let x = energy.initial_dofs(&mesh.flat_positions());
            let mut assembler = Assembler::new(HessianPattern::new(&energy, x.len()));
            assert!(assembler.value(&energy, &x).abs() < 1e-24);
            let mut g = vec![0.0; x.len()];
            assembler.gradient_into(&energy, &x, &mut g);
            // Position and angle entries scale like E h ≈ 0.05 per unit
            // strain; at rest only round-off remains.
            let gmax = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(gmax < 1e-13, "{operator:?}: gradient {gmax:e} at rest");
        }
    }
}

#[test]
fn energy_is_invariant_under_rigid_motions_and_cyclic_relabelling() {
    let mesh = sheet();
    let rotation = Rotation3::from_euler_angles(0.3, -1.1, 2.0);
    let shift = Vector3::new(0.7, -2.0, 5.0);
    // Rotating each face's corners keeps its edges (and their angle DOFs)
    // and the per-face forms if the rest forms are rebuilt on the rotated
    // faces: use a rest state from a curved rest mesh.
    let rest_x = deformed(&mesh, 10);
    let rotated_faces: Vec<[usize; 3]> = mesh
        .faces()
        .iter()
        .enumerate()
        .map(|(f, t)| match f % 3 {
            0 => *t,
            1 => [t[1], t[2], t[0]],
            _ => [t[2], t[0], t[1]],
        })
        .collect();
    let points = |x: &[f64]| -> Vec<Vector3<f64>> {
        x.chunks_exact(3)
            .map(|c| Vector3::new(c[0], c[1], c[2]))
            .collect()
    };
    let rest_mesh = TriMesh::try_new(points(&rest_x), mesh.faces().to_vec()).unwrap();
    let relabelled = TriMesh::try_new(points(&rest_x), rotated_faces).unwrap();
    assert_eq!(
        rest_mesh.topology().edges(),
        relabelled.topology().edges(),
        "cyclic relabelling keeps the edge list"
    );
    for (operator, variant) in OPERATORS {
        let material = StVK::new(2.0, 0.25);
        let r0 = rest_state_from_rest_mesh(&rest_mesh, variant, 0.1, material).unwrap();
        let r1 = rest_state_from_rest_mesh(&relabelled, variant, 0.1, material).unwrap();
        let e0 = KoiterShell::with_shape_operator(&rest_mesh, r0, operator);
        let e1 = KoiterShell::with_shape_operator(&relabelled, r1, operator);
        let x = with_random_angles(&e0, &deformed(&mesh, 11), 12);
        let n = 3 * mesh.num_vertices();
        let mut moved = x.clone();
        for c in moved[..n].chunks_exact_mut(3) {
            let p = rotation * Vector3::new(c[0], c[1], c[2]) + shift;
            c.copy_from_slice(p.as_slice());
        }
        let value = |energy: &KoiterShell, x: &[f64]| {
            let (s, b) = energy.energies(x);
            s + b
        };
        let reference = value(&e0, &x);
        assert!(reference > 1e-3, "a deformed sheet stores energy");
        for other in [value(&e0, &moved), value(&e1, &x)] {
            assert!(
                (other - reference).abs() < 1e-12 * reference,
                "{operator:?}: {reference} vs {other}"
            );
        }
    }
}

#[test]
fn averaged_shells_have_no_angles() {
    let mesh = sheet();
    let rest = perturbed_rest(&mesh, 13);
    let averaged = KoiterShell::new(&mesh, rest.clone(), MidEdgeNormals::AreaWeighted);
    assert_eq!(averaged.num_dofs(), 3 * mesh.num_vertices());
    let mut x = mesh.flat_positions();
    assert!(
        averaged
            .optimize_angles(&mut x, &NewtonOptions::default())
            .is_err()
    );
    let director = KoiterShell::with_shape_operator(&mesh, rest, ShapeOperator::MidEdgeTan);
    assert_eq!(
        director.num_dofs(),
        3 * mesh.num_vertices() + mesh.topology().edges().len()
    );
}

/// Every shape operator, for the dynamics tests.
const ALL_OPERATORS: [ShapeOperator; 4] = [
    ShapeOperator::MidEdgeTan,
    ShapeOperator::MidEdgeSin,
    ShapeOperator::Hinge,
    ShapeOperator::AveragedMidEdge(MidEdgeNormals::AreaWeighted),
];

/// A damped, pinned sheet under gravity after one step from a deformed
/// state, so that velocities, damping forms and angles are all non-zero.
fn moving_sheet(operator: ShapeOperator) -> ShellSimulation {
    let mesh = sheet();
    let energy = KoiterShell::with_shape_operator(&mesh, perturbed_rest(&mesh, 21), operator);
    let options = ShellOptions {
        density: 10.0,
        gravity: Vector3::new(0.0, 0.0, -9.81),
        damping_time: 0.05,
        ..ShellOptions::default()
    };
    let mut sim =
        ShellSimulation::try_new(mesh.clone(), energy, deformed(&mesh, 22), &[0, 5], options)
            .unwrap();
    sim.step(1e-2).unwrap();
    sim
}

#[test]
fn joint_incremental_potential_matches_finite_differences() {
    for operator in ALL_OPERATORS {
        let mut sim = moving_sheet(operator);
        let n = 3 * sim.mesh().num_vertices();
        assert!(sim.velocities().iter().any(|v| v.abs() > 1e-3));
        let angles = sim.angles().len();
        assert_eq!(angles, sim.elastic().num_dofs() - n);
        if operator.director().is_some() {
            assert!(sim.angles().iter().any(|t| t.abs() > 1e-6), "{operator:?}");
        }
        // Pins remove position DOFs only; every angle is free.
        let pattern = sim.hessian_pattern().clone();
        assert!((0..3).all(|d| pattern.reduced_index(d).is_none()));
        assert!((n..n + angles).all(|d| pattern.reduced_index(d).is_some()));
        let mut rng = Pcg64::seed_from_u64(23);
        let x: Vec<f64> = sim
            .dofs()
            .iter()
            .map(|v| v + rng.random_range(-0.02..0.02))
            .collect();
        let phi = sim.incremental_potential(1e-2).unwrap();
        check_energy_gradient(&phi, &pattern, &x, 24).assert_ok(FD_TOLERANCE);
        let h = check_energy_hessian(&phi, &pattern, &x, 25);
        h.assert_ok(FD_TOLERANCE);
        assert!(h.second_order_observed(), "{operator:?}: {h:?}");
    }
}

#[test]
fn director_time_steps_are_bitwise_identical_for_one_and_two_threads() {
    for operator in [ShapeOperator::MidEdgeTan, ShapeOperator::Hinge] {
        let run = || {
            let mut sim = moving_sheet(operator);
            for _ in 0..2 {
                sim.step(1e-2).unwrap();
            }
            sim.dofs().iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        };
        let pool = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(run)
        };
        assert_eq!(pool(1), pool(2), "{operator:?}");
    }
}

/// The flat unit square rolled exactly onto the cylinder of curvature κ
/// about an axis orthogonal to the unit in-plane direction `d`.
fn rolled(mesh: &TriMesh, curvature: f64, d: [f64; 2]) -> Vec<Vector3<f64>> {
    let x0 = mesh.positions();
    let u0 = x0.iter().map(|p| p.x * d[0] + p.y * d[1]).sum::<f64>() / x0.len() as f64;
    x0.iter()
        .map(|p| {
            let (u, w) = (p.x * d[0] + p.y * d[1] - u0, -p.x * d[1] + p.y * d[0]);
            let angle = curvature * u;
            Vector3::new(d[0], d[1], 0.0) * (angle.sin() / curvature)
                + Vector3::new(-d[1], d[0], 0.0) * w
                + Vector3::z() * ((1.0 - angle.cos()) / curvature)
        })
        .collect()
}

/// Static equilibrium of the square with ā = I, b̄ = κ d dᵀ on `mesh` with
/// `operator`; the rms distance to the exactly rolled square after rigid
/// alignment, relative to the radius.
fn cylinder_error(mesh: &TriMesh, operator: ShapeOperator, curvature: f64, d: [f64; 2]) -> f64 {
    let forms = growth::pullback(
        mesh,
        growth::identity_xy,
        growth::cylinder_curvature_xy(curvature, Vector2::from(d)),
    )
    .unwrap();
    let n = mesh.num_faces();
    let rest = forms
        .into_rest_state(vec![0.01; n], vec![StVK::new(1e5, 0.3); n])
        .unwrap();
    let energy = KoiterShell::with_shape_operator(mesh, rest, operator);
    let options = ShellOptions {
        projection: PsdProjection::Clamp(0.0),
        ..ShellOptions::default()
    };
    let mut sim =
        ShellSimulation::try_new(mesh.clone(), energy, mesh.flat_positions(), &[], options)
            .unwrap();
    sim.solve_static().unwrap();
    let x: Vec<Vector3<f64>> = sim
        .positions()
        .chunks_exact(3)
        .map(|c| Vector3::new(c[0], c[1], c[2]))
        .collect();
    let (rms, _) = aligned_distances(&x, &rolled(mesh, curvature, d));
    rms * curvature
}

#[test]
fn directors_roll_the_checkerboard_grid_to_the_right_cylinder() {
    // ā = I, b̄ = κ d dᵀ with κ = 2 and d at 45° to the grid lines, on the
    // alternating-diagonal grid where the averaged operator's b carries a
    // checkerboard error. Measured rms distance to the exact cylinder after
    // rigid alignment, relative to the radius, at 8 / 12 / 16 cells:
    // tan 0.024 / – / 0.0044, sin 0.023 / – / 0.0040 (second order),
    // averaged 0.112 / – / 0.099 and hinge 0.112 / – / 0.099 (not
    // converging). Asserted at 8 and 12 cells: the director errors shrink by
    // at least 0.6 (second order gives 0.44) to below 1.5 %, the averaged
    // error stays above 8 % and shrinks by less than 0.8.
    let d = [std::f64::consts::FRAC_1_SQRT_2; 2];
    let operators = [
        ShapeOperator::MidEdgeTan,
        ShapeOperator::MidEdgeSin,
        ShapeOperator::AveragedMidEdge(MidEdgeNormals::AreaWeighted),
    ];
    let errors: Vec<Vec<f64>> = [8, 12]
        .iter()
        .map(|&n| {
            let mesh = generators::grid(1.0, 1.0, n, n, DiagonalPattern::Alternating).unwrap();
            operators
                .iter()
                .map(|&op| cylinder_error(&mesh, op, 2.0, d))
                .collect()
        })
        .collect();
    for (k, op) in operators.iter().enumerate() {
        let (coarse, fine) = (errors[0][k], errors[1][k]);
        if op.director().is_some() {
            assert!(fine < 0.6 * coarse && fine < 0.015, "{op:?}: {errors:?}");
        } else {
            assert!(fine > 0.08 && fine > 0.8 * coarse, "{op:?}: {errors:?}");
        }
    }
}

/// The grids of the consistency study.
#[derive(Debug, Clone, Copy)]
enum Grid {
    Pattern(DiagonalPattern),
    /// The checkerboard grid with interior vertices jittered in the plane by
    /// up to 0.3 of their shortest edge.
    Jittered,
}

const GRIDS: [Grid; 4] = [
    Grid::Pattern(DiagonalPattern::Fixed),
    Grid::Pattern(DiagonalPattern::Alternating),
    Grid::Pattern(DiagonalPattern::UnionJack),
    Grid::Jittered,
];

fn grid_mesh(grid: Grid, n: usize) -> TriMesh {
    match grid {
        Grid::Pattern(p) => generators::grid(1.0, 1.0, n, n, p).unwrap(),
        Grid::Jittered => {
            let g = generators::grid(1.0, 1.0, n, n, DiagonalPattern::Alternating).unwrap();
            generators::jitter_interior(&g, 0.3, 17).unwrap()
        }
    }
}

/// Bending energy of the flat unit square mapped isometrically onto a
/// cylinder of radius ½ whose axis makes `theta` with the x axis, with the
/// angles minimising the bending energy at those positions, over the
/// continuum value (h³/12)(α/2 + β)κ² · area. The ratio does not depend on
/// h; h = 1 keeps the energy of order one for the Newton tolerance.
fn director_cylinder_ratio(operator: ShapeOperator, grid: Grid, n: usize, theta: f64) -> f64 {
    let (r, h, material) = (0.5, 1.0, StVK::new(1.0, 0.3));
    let variant = operator.director().unwrap();
    let continuum = h * h * h / 12.0 * (0.5 * material.alpha + material.beta) / (r * r);
    let mesh = grid_mesh(grid, n);
    let rest = rest_state_from_rest_mesh(&mesh, variant, h, material).unwrap();
    let energy = KoiterShell::with_shape_operator(&mesh, rest, operator);
    let (axis, across) = ((theta.cos(), theta.sin()), (-theta.sin(), theta.cos()));
    let positions: Vec<f64> = mesh
        .positions()
        .iter()
        .flat_map(|p| {
            let (px, py) = (p.x - 0.5, p.y - 0.5);
            let u = px * across.0 + py * across.1;
            let v = px * axis.0 + py * axis.1;
            let (s, c) = ((u / r).sin(), (u / r).cos());
            [
                r * s * across.0 + v * axis.0,
                r * s * across.1 + v * axis.1,
                r * (1.0 - c),
            ]
        })
        .collect();
    let mut x = energy.initial_dofs(&positions);
    let options = NewtonOptions {
        gradient_tolerance: 1e-10,
        ..NewtonOptions::default()
    };
    let report = energy.optimize_angles(&mut x, &options).unwrap();
    assert!(report.iterations < 30, "{report:?}");
    energy.energies(&x).1 / continuum
}

/// The ratios for every director variant, grid and axis angle θ ∈ {0, 0.3,
/// π/4} (rows, in that nesting order) at the given resolutions.
fn consistency_table(resolutions: &[usize]) -> Vec<(String, Vec<f64>)> {
    use std::f64::consts::FRAC_PI_4;
    let mut rows = Vec::new();
    for (operator, _) in OPERATORS {
        for grid in GRIDS {
            for theta in [0.0, 0.3, FRAC_PI_4] {
                let ratios: Vec<f64> = resolutions
                    .iter()
                    .map(|&n| director_cylinder_ratio(operator, grid, n, theta))
                    .collect();
                rows.push((format!("{operator:?} {grid:?} θ = {theta:.3}"), ratios));
            }
        }
    }
    rows
}

fn format_table(rows: &[(String, Vec<f64>)]) -> String {
    rows.iter()
        .map(|(name, r)| {
            let cells: Vec<String> = r.iter().map(|q| format!("{q:.4}")).collect();
            format!("{name}: {}", cells.join(" "))
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Asserts convergence to 1 on every row: the error falls at first order
/// (each halving of h divides it by 1.7 to 2.3), the Richardson extrapolation
/// 2r(h) − r(2h) of the two finest resolutions is within 0.5 % of 1, and
/// |r − 1| < 2.5 % at 64 cells. The remaining O(h) error is the free-edge
/// boundary layer: the boundary angles relax the faces along the boundary,
/// so the ratio approaches 1 from below (about 1.45/n for n cells).
fn assert_consistent(rows: &[(String, Vec<f64>)], resolutions: &[usize]) {
    let table = format_table(rows);
    let at_64 = resolutions.iter().position(|&n| n == 64).unwrap();
    for (name, ratios) in rows {
        let errors: Vec<f64> = ratios.iter().map(|q| (q - 1.0).abs()).collect();
        assert!(errors[at_64] < 0.025, "{name}\n{table}");
        for w in errors.windows(2) {
            let rate = w[0] / w[1];
            assert!((1.7..2.3).contains(&rate), "{name}: rate {rate}\n{table}");
        }
        let k = ratios.len() - 1;
        let extrapolated = 2.0 * ratios[k] - ratios[k - 1];
        assert!(
            (extrapolated - 1.0).abs() < 5e-3,
            "{name}: extrapolated {extrapolated}\n{table}"
        );
    }
}

#[test]
fn director_bending_is_consistent_on_all_grids() {
    // Measured (table in docs/shell.md): e.g. tan on the checkerboard at
    // θ = π/4: 0.932 0.966 0.983 0.991, where the averaged operator gives
    // 1.599 1.625 1.637 1.644. All 96 solves take about 10 s.
    let resolutions = [16, 32, 64, 128];
    assert_consistent(&consistency_table(&resolutions), &resolutions);
}
