//! Static equilibria and dynamics of the shell on the didactic cases of
//! thesis §2.7.1: uniform growth and a prescribed cylinder.

use geom_common::TriMesh;
use geom_common::generators::{self, DiagonalPattern};
use geom_common::newton::Convergence;
use nalgebra::{Matrix2, Vector3};
use shell_koiter::disk_to_sphere::DiskToSphereShape;
use shell_koiter::dynamics::{ShellOptions, ShellSimulation, lumped_masses};
use shell_koiter::growth::{RestForms, RestInterpolation, StereographicSphere};
use shell_koiter::rest_state::rest_forms_of;
use shell_koiter::{KoiterShell, MidEdgeNormals, ShellRestState, StVK};

const NORMALS: MidEdgeNormals = MidEdgeNormals::AreaWeighted;

fn square(n: usize) -> TriMesh {
    generators::grid(1.0, 1.0, n, n, DiagonalPattern::Fixed).unwrap()
}

/// ā = Tᵀ A T and b̄ = Tᵀ B T for constant xy-forms A, B (pullback, thesis
/// §2.3), T = [e₁ e₂] restricted to the plane.
fn pullback(mesh: &TriMesh, a_xy: Matrix2<f64>, b_xy: Matrix2<f64>, h: f64) -> ShellRestState {
    let x = mesh.positions();
    let (a_bar, b_bar): (Vec<_>, Vec<_>) = mesh
        .faces()
        .iter()
        .map(|f| {
            let (e1, e2) = (x[f[1]] - x[f[0]], x[f[2]] - x[f[0]]);
            let t = Matrix2::new(e1.x, e2.x, e1.y, e2.y);
            (t.transpose() * a_xy * t, t.transpose() * b_xy * t)
        })
        .unzip();
    let n = mesh.num_faces();
    ShellRestState::try_new(a_bar, b_bar, vec![h; n], vec![StVK::new(1e5, 0.3); n]).unwrap()
}

/// Static solves of free sheets from a flat start cross indefinite
/// (buckling) states; per-element PSD projection keeps Newton's steps
/// full-size there.
fn projected() -> ShellOptions {
    ShellOptions {
        projection: geom_common::assembly::PsdProjection::Clamp(0.0),
        ..ShellOptions::default()
    }
}

fn solve_static(
    mesh: &TriMesh,
    rest: ShellRestState,
    options: ShellOptions,
) -> (Vec<f64>, f64, f64) {
    let energy = KoiterShell::new(mesh, rest, NORMALS);
    let mut sim =
        ShellSimulation::try_new(mesh.clone(), energy, mesh.flat_positions(), &[], options)
            .unwrap();
    let report = sim.solve_static().unwrap();
    (sim.positions().to_vec(), report.stretching, report.bending)
}

#[test]
fn uniform_growth_gives_the_scaled_square_at_zero_energy() {
    // ā = s² I, b̄ = 0: the exact equilibrium is the square scaled by s.
    let mesh = square(8);
    let s = 1.3;
    let rest = pullback(&mesh, Matrix2::identity() * (s * s), Matrix2::zeros(), 0.01);
    let (x, stretching, bending) = solve_static(&mesh, rest, projected());
    // Energies relative to E h ~ 1e3 per unit strain: round-off level.
    assert!(
        stretching < 1e-12 && bending < 1e-12,
        "{stretching:e} {bending:e}"
    );
    let rest_x = mesh.positions();
    for &[a, b] in mesh.topology().edges() {
        let d = Vector3::new(
            x[3 * a] - x[3 * b],
            x[3 * a + 1] - x[3 * b + 1],
            x[3 * a + 2] - x[3 * b + 2],
        );
        let expected = s * (rest_x[a] - rest_x[b]).norm();
        assert!(
            (d.norm() - expected).abs() < 1e-8 * expected,
            "edge ({a}, {b})"
        );
    }
}

/// Rolls an n × n unit square with ā = I, b̄ = diag(κ, 0) and returns
/// (stretching, bending, initial bending, worst interior eigenvalue error).
fn roll_square(n: usize, kappa: f64) -> (f64, f64, f64, f64) {
    let mesh = square(n);
    let rest = pullback(
        &mesh,
        Matrix2::identity(),
        Matrix2::new(kappa, 0.0, 0.0, 0.0),
        0.01,
    );
    let initial = {
        let energy = KoiterShell::new(&mesh, rest.clone(), NORMALS);
        let flat = mesh.flat_positions();
        (0..mesh.num_faces())
            .map(|f| {
                let x_e: Vec<f64> = geom_common::assembly::ElementEnergy::element_dofs(&energy, f)
                    .iter()
                    .map(|&d| flat[d])
                    .collect();
                energy.element_parts(f, &x_e).1
            })
            .sum::<f64>()
    };
    let (x, stretching, bending) = solve_static(&mesh, rest, projected());
    let mut bent = mesh.clone();
    bent.set_positions(
        x.chunks_exact(3)
            .map(|c| Vector3::new(c[0], c[1], c[2]))
            .collect(),
    )
    .unwrap();
    let (a, b) = rest_forms_of(&bent, NORMALS);
    let mut worst: f64 = 0.0;
    for f in 0..bent.num_faces() {
        let c = mesh.faces()[f]
            .iter()
            .map(|&v| mesh.positions()[v])
            .sum::<Vector3<f64>>()
            / 3.0;
        if c.x.min(c.y).min(1.0 - c.x).min(1.0 - c.y) < 0.25 {
            continue;
        }
        let s = a[f].try_inverse().unwrap() * b[f];
        let (tr, det) = (s.trace(), s.determinant());
        let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
        worst = worst
            .max((0.5 * tr + disc - kappa).abs())
            .max((0.5 * tr - disc).abs());
    }
    (stretching, bending, initial, worst / kappa)
}

#[test]
fn prescribed_curvature_rolls_the_square_into_a_cylinder() {
    // ā = I, b̄ = diag(κ, 0): an isometric cylinder of radius 1/κ around the
    // y axis has zero continuum energy. Boundary faces cannot reach b̄ (the
    // height of a boundary edge is zero), which leaves a boundary layer;
    // inside it (centroids at least ¼ from the edges) a⁻¹b has eigenvalues
    // κ and 0 with an error that shrinks under refinement.
    let kappa = 2.0;
    let coarse = roll_square(12, kappa);
    let fine = roll_square(24, kappa);
    for (stretching, bending, initial, _) in [coarse, fine] {
        // Isometric bending: stretching stays negligible; most of the
        // prescribed curvature is realised.
        assert!(stretching < 1e-3 * initial, "{stretching:e} vs {initial:e}");
        assert!(bending < 0.2 * initial, "{bending:e} vs {initial:e}");
    }
    eprintln!(
        "interior eigenvalue error: {:.4} (12 × 12), {:.4} (24 × 24)",
        coarse.3, fine.3
    );
    assert!(
        fine.3 < coarse.3,
        "refinement reduces the interior error: {coarse:?} {fine:?}"
    );
    assert!(fine.3 < 0.05, "{fine:?}");
}

#[test]
fn lumped_masses_add_up_to_the_total_mass() {
    let mesh = square(5);
    let rest = pullback(&mesh, Matrix2::identity() * 4.0, Matrix2::zeros(), 0.002);
    let masses = lumped_masses(&mesh, &rest, 800.0);
    // ā = 4 I doubles lengths: rest area 4, mass ρ h A.
    let total: f64 = masses.iter().sum();
    assert!((total - 800.0 * 0.002 * 4.0).abs() < 1e-12);
}

#[test]
fn a_damping_schedule_switches_between_steps() {
    // Damping switched on after 5 undamped steps: the first 5 steps match an
    // undamped run and the next 5 differ from it; a run built damped, with
    // damping switched off for 5 steps and back on, matches bit for bit.
    let mesh = square(4);
    let rest = ShellRestState::from_rest_mesh(&mesh, NORMALS, 0.01, StVK::new(1e5, 0.3)).unwrap();
    let pinned: Vec<usize> = (0..=4).collect();
    let sim = |tau: f64| {
        let options = ShellOptions {
            density: 100.0,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            damping_time: tau,
            ..ShellOptions::default()
        };
        let energy = KoiterShell::new(&mesh, rest.clone(), NORMALS);
        ShellSimulation::try_new(
            mesh.clone(),
            energy,
            mesh.flat_positions(),
            &pinned,
            options,
        )
        .unwrap()
    };
    let steps = |s: &mut ShellSimulation| {
        for _ in 0..5 {
            s.step(1e-2).unwrap();
        }
    };
    let (mut undamped, mut scheduled, mut off_and_on) = (sim(0.0), sim(0.0), sim(0.05));
    off_and_on.set_damping_time(0.0).unwrap();
    for s in [&mut undamped, &mut scheduled, &mut off_and_on] {
        steps(s);
    }
    assert_eq!(undamped.positions(), scheduled.positions());
    assert_eq!(undamped.positions(), off_and_on.positions());
    scheduled.set_damping_time(0.05).unwrap();
    off_and_on.set_damping_time(0.05).unwrap();
    for s in [&mut undamped, &mut scheduled, &mut off_and_on] {
        steps(s);
    }
    assert_ne!(undamped.positions(), scheduled.positions());
    assert_eq!(scheduled.positions(), off_and_on.positions());
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            scheduled.set_damping_time(bad),
            Err(shell_koiter::ShellError::InvalidParameter { .. })
        ));
    }
}

#[test]
fn a_pinned_sheet_falls_under_gravity_and_damping_dissipates() {
    let mesh = square(6);
    let rest = ShellRestState::from_rest_mesh(&mesh, NORMALS, 0.01, StVK::new(1e5, 0.3)).unwrap();
    let pinned: Vec<usize> = (0..=6).collect(); // the edge y = 0
    let run = |damping_time: f64| {
        let options = ShellOptions {
            density: 100.0,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            damping_time,
            ..ShellOptions::default()
        };
        let energy = KoiterShell::new(&mesh, rest.clone(), NORMALS);
        let mut sim = ShellSimulation::try_new(
            mesh.clone(),
            energy,
            mesh.flat_positions(),
            &pinned,
            options,
        )
        .unwrap();
        let mut lowest: f64 = 0.0;
        let mut last = None;
        for _ in 0..40 {
            let r = sim.step(1e-2).unwrap();
            lowest = lowest.min(
                sim.positions()
                    .chunks_exact(3)
                    .map(|c| c[2])
                    .fold(0.0, f64::min),
            );
            last = Some(r);
        }
        for &v in &pinned {
            assert_eq!(
                &sim.positions()[3 * v..3 * v + 3],
                &mesh.flat_positions()[3 * v..3 * v + 3]
            );
        }
        (lowest, last.unwrap().kinetic)
    };
    let (drop, kinetic) = run(0.0);
    let (damped_drop, damped_kinetic) = run(0.05);
    assert!(drop < -0.05, "the free edge falls: {drop}");
    assert!(damped_drop < 0.0);
    assert!(
        damped_kinetic < kinetic,
        "damping removes energy: {damped_kinetic} vs {kinetic}"
    );
}

/// The rest states from the flat disk `mesh` (w = 0) to the stereographic
/// sphere of radius ¼ (w = 1), interpolated by `how`; h = 0.01, E = 1e5,
/// ν = 0.3.
fn sphere_ramp(mesh: &TriMesh, how: RestInterpolation) -> impl Fn(f64) -> ShellRestState {
    let n = mesh.num_faces();
    let start = RestForms::no_growth(mesh, NORMALS).unwrap();
    let target = StereographicSphere { radius: 0.25 }
        .rest_forms(mesh)
        .unwrap();
    move |w| {
        start
            .interpolate(&target, w, how)
            .unwrap()
            .into_rest_state(vec![0.01; n], vec![StVK::new(1e5, 0.3); n])
            .unwrap()
    }
}

/// The unit disk with `rings` rings grown into the sphere of radius ¼
/// (thesis §2.7.1) by static continuation: `stages` static solves along the
/// ramp from the flat disk's rest forms, each from the last. Returns the
/// shape descriptors at the end.
fn disk_to_sphere_static(rings: usize, how: RestInterpolation, stages: usize) -> DiskToSphereShape {
    let mesh = generators::disk(1.0, rings).unwrap();
    let rest_at = sphere_ramp(&mesh, how);
    let options = ShellOptions {
        projection: geom_common::assembly::PsdProjection::Clamp(0.0),
        newton: geom_common::newton::NewtonOptions {
            max_iterations: 300,
            gradient_tolerance: 1e-5,
            ..Default::default()
        },
        ..ShellOptions::default()
    };
    let energy = KoiterShell::new(&mesh, rest_at(0.0), NORMALS);
    let mut sim =
        ShellSimulation::try_new(mesh.clone(), energy, mesh.flat_positions(), &[], options)
            .unwrap();
    for k in 1..=stages {
        sim.set_rest_state(rest_at(k as f64 / stages as f64), false);
        sim.solve_static()
            .unwrap_or_else(|e| panic!("stage {k}: {e}"));
    }
    let x: Vec<Vector3<f64>> = sim
        .positions()
        .chunks_exact(3)
        .map(|c| Vector3::new(c[0], c[1], c[2]))
        .collect();
    DiskToSphereShape::measure(&mesh, &x, NORMALS, rings).unwrap()
}

#[test]
fn disk_grows_into_a_sphere() {
    // 8 rings (217 vertices), 5 stages of the log-metric ramp. Measured:
    // interior H = 4.431 (H·R = 1.108), the same equilibrium as with 20
    // stages (H equal to 1e-8; 2 stages end on another branch with
    // H = 3.23). Tolerance: H·R within 15 % of 1 on this coarse mesh, whose
    // edges at the centre grow to the length R.
    let shape = disk_to_sphere_static(8, RestInterpolation::Log, 5);
    let h = shape.interior_mean_curvature;
    assert!((h * 0.25 - 1.0).abs() < 0.15, "H = {h}");
    // The interior lies on a sphere of radius R: fitted radius measured
    // 0.2497 (asserted within 1 % of R), rms distance 0.0027 (1.1 % of R,
    // asserted below 2 %).
    assert!(
        (shape.sphere_radius / 0.25 - 1.0).abs() < 0.01,
        "{shape:#?}"
    );
    assert!(shape.interior_rms_deviation < 0.02 * 0.25, "{shape:#?}");
    // The rim stands outside that sphere, every vertex of it (measured
    // 0.0099 to 0.0107, 4 % of R; asserted: all outside, by less than 10 %
    // of R). The prescribed forms are those of the sphere itself, so the
    // continuum minimiser has no flare: this one is the discretisation's and
    // shrinks about as h² (0.67 % of R at 20 rings, 0.16 % at 40; see
    // docs/shell.md), always outward.
    let [lowest, highest] = shape.rim_deviation_range;
    assert!(
        lowest > 0.0,
        "a rim vertex lies inside the sphere: {shape:#?}"
    );
    assert!(highest < 0.1 * 0.25, "{shape:#?}");
}

#[test]
#[ignore = "full resolution (40 rings, 4921 vertices), minutes in release"]
fn disk_grows_into_a_sphere_at_full_resolution() {
    // The scene's resolution: measured H = 4.023, H·R = 1.0057, with 20
    // stages and with 5 (reported in docs/shell.md). Tolerance: 3 % of 1/R.
    // The rim: 3.5e-4 to 4.4e-4 outside the fitted sphere (0.18 % of R),
    // asserted outside and within 1 % of R.
    let shape = disk_to_sphere_static(40, RestInterpolation::Log, 5);
    println!("{shape:#?}");
    let h = shape.interior_mean_curvature;
    assert!((h * 0.25 - 1.0).abs() < 0.03, "H = {h}");
    let [lowest, highest] = shape.rim_deviation_range;
    assert!(lowest > 0.0 && highest < 0.01 * 0.25, "{shape:#?}");
}

/// Σ mᵢ vᵢ, and Σ mᵢ ‖vᵢ‖ as its scale.
fn momentum(masses: &[f64], velocities: &[f64]) -> (Vector3<f64>, f64) {
    masses.iter().zip(velocities.chunks_exact(3)).fold(
        (Vector3::zeros(), 0.0),
        |(p, scale), (&m, v)| {
            let v = Vector3::new(v[0], v[1], v[2]);
            (p + m * v, scale + m * v.norm())
        },
    )
}

#[test]
fn a_free_growing_shell_keeps_its_momentum_unless_its_masses_change() {
    // A free, damped disk (no pins, no gravity) whose rest state ramps toward
    // the sphere's (a fifth of the way in 20 steps), from a perturbed flat start so that it
    // moves asymmetrically. Elastic and damping forces are internal (they
    // annihilate translations), and each Newton iteration with projected
    // element Hessians keeps Σ m (x − x̃) at zero, so implicit Euler keeps
    // Σ m v at its initial zero to round-off.
    let mesh = generators::disk(1.0, 4).unwrap();
    let rest_at = sphere_ramp(&mesh, RestInterpolation::Log);
    let density = 1000.0;
    let options = ShellOptions {
        density,
        damping_time: 1e-2,
        projection: geom_common::assembly::PsdProjection::Clamp(0.0),
        ..ShellOptions::default()
    };
    let mut initial = mesh.flat_positions();
    for (v, z) in initial.iter_mut().skip(2).step_by(3).enumerate() {
        *z = 1e-3 * ((7 * v) % 5) as f64;
    }
    let (dt, ramp) = (1e-3, 0.1);
    let run = |update_masses: bool| {
        let energy = KoiterShell::new(&mesh, rest_at(0.0), NORMALS);
        let mut sim =
            ShellSimulation::try_new(mesh.clone(), energy, initial.clone(), &[], options.clone())
                .unwrap();
        let mut worst: f64 = 0.0;
        let mut created: f64 = 0.0;
        for _ in 0..20 {
            // With masses recomputed, the velocities are kept: mass that
            // leaves or arrives moves with its vertex, so the step starts
            // from Σ m_new v (and then conserves it).
            let t = sim.time() + dt;
            let masses = if update_masses {
                lumped_masses(&mesh, &rest_at(t / ramp), density)
            } else {
                sim.masses().to_vec()
            };
            let (expected, _) = momentum(&masses, sim.velocities());
            sim.step_with(dt, |s, t| {
                s.set_rest_state(rest_at(t / ramp), update_masses);
                Ok(())
            })
            .unwrap();
            let (p, scale) = momentum(sim.masses(), sim.velocities());
            assert!(scale > 0.0, "the disk moves");
            worst = worst.max((p - expected).norm() / scale);
            created = created.max(p.norm() / scale);
        }
        (worst, created)
    };
    // Measured: 5e-13 of Σ m‖v‖ with fixed masses, 6e-13 against Σ m_new v.
    let (error, drift) = run(false);
    assert!(error < 1e-10 && drift < 1e-10, "{error:e}, {drift:e}");
    let (error, drift) = run(true);
    assert!(error < 1e-10, "{error:e}");
    // Here the kept velocities of the mass that changes leave the remaining
    // disk a net momentum (3.4e-6 of Σ m‖v‖ after 20 steps; the drift of the
    // dynamic disk_to_sphere runs, docs/shell.md).
    assert!(drift > 1e-8, "{drift:e}");
}

#[test]
fn a_newton_stall_is_a_named_failure_not_an_accepted_step() {
    // A step tolerance so large that the first accepted Newton step counts
    // as negligible, and an Armijo constant above ½ so that the line search
    // cuts the full Newton step of this nearly quadratic problem: Newton then
    // stops on a cut step while the gradient is still far above its
    // tolerance. That is a stall, and the step must not be accepted (its
    // residual force would change the momentum); it is
    // `ShellError::Stalled`, a solver failure that the step halvings retry,
    // and the state stays where it was. Negligible steps at round-off are
    // convergence: a solve asked for a zero gradient stops on them.
    let mesh = generators::disk(1.0, 3).unwrap();
    let rest_at = sphere_ramp(&mesh, RestInterpolation::Log);
    let sim = |step_tolerance: f64, armijo_c1: f64, gradient_tolerance: f64, halvings: usize| {
        let defaults = ShellOptions::default().newton;
        let options = ShellOptions {
            newton: geom_common::newton::NewtonOptions {
                step_tolerance,
                gradient_tolerance,
                line_search: geom_common::newton::LineSearchOptions {
                    armijo_c1,
                    ..defaults.line_search
                },
                ..defaults
            },
            max_step_halvings: halvings,
            ..ShellOptions::default()
        };
        let energy = KoiterShell::new(&mesh, rest_at(0.5), NORMALS);
        ShellSimulation::try_new(mesh.clone(), energy, mesh.flat_positions(), &[], options).unwrap()
    };
    for halvings in [0, 2] {
        let mut sim = sim(1e3, 0.6, 1e-6, halvings);
        match sim.step(1e-3) {
            Err(shell_koiter::ShellError::Stalled {
                iterations,
                gradient_norm,
                tolerance,
            }) => {
                assert!(iterations >= 1 && gradient_norm > tolerance);
            }
            other => panic!("expected a stall, got {other:?}"),
        }
        assert_eq!(sim.time(), 0.0);
        assert_eq!(sim.positions(), &mesh.flat_positions()[..]);
        assert!(sim.velocities().iter().all(|&v| v == 0.0));
    }
    let step_tolerance = ShellOptions::default().newton.step_tolerance;
    // With the default step tolerance the step converges on the gradient.
    let report = sim(step_tolerance, 0.6, 1e-6, 0).step(1e-3).unwrap();
    assert_eq!(report.newton.converged, Convergence::Gradient);
    // Asked for a zero gradient, a static solve ends on negligible steps at
    // round-off, and that is accepted. Measured: ‖∇E‖ = 2e-13 at E = 19.5;
    // the bound 1e-9 only says it is round-off, far below any tolerance.
    let report = sim(step_tolerance, 1e-4, 0.0, 0).solve_static().unwrap();
    assert_eq!(report.newton.converged, Convergence::StepSize);
    assert!(report.newton.gradient_norm < 1e-9, "{report:?}");
}
