//! Tests of the moisture/heat diffusion (thesis §2.4, eqs. 2.4–2.5).

use geom_common::TriMesh;
use geom_common::generators::{DiagonalPattern, disk, grid, jitter_interior};
use nalgebra::{Matrix2, Matrix6, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use shell_koiter::diffusion::element::{prism_mass, prism_stiffness};
use shell_koiter::diffusion::{
    Diffusion, Exchange, Flux, HeatFeed, HeatShape, HeatSource, Region, Side, Source, TimeWindow,
};
use shell_koiter::fundamental_forms::first_fundamental_form;
use shell_koiter::{MidEdgeNormals, ShellError, ShellRestState, StVK};

/// The first fundamental forms of `mesh`, scaled by `scale²` (uniform swelling).
fn forms(mesh: &TriMesh, scale: f64) -> Vec<Matrix2<f64>> {
    let x = mesh.positions();
    mesh.faces()
        .iter()
        .map(|f| scale * scale * first_fundamental_form(&f.map(|v| x[v])))
        .collect()
}

/// Euclidean areas of the faces of `mesh`.
fn areas(mesh: &TriMesh) -> Vec<f64> {
    let x = mesh.positions();
    mesh.faces()
        .iter()
        .map(|f| 0.5 * (x[f[1]] - x[f[0]]).cross(&(x[f[2]] - x[f[0]])).norm())
        .collect()
}

fn jittered_grid(n: usize, seed: u64) -> TriMesh {
    let g = grid(1.0, 1.0, n, n, DiagonalPattern::Alternating).unwrap();
    jitter_interior(&g, 0.3, seed).unwrap()
}

fn random_values(n: usize, rng: &mut Pcg64) -> Vec<f64> {
    (0..n).map(|_| rng.random::<f64>()).collect()
}

fn rel_diff(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs())
}

/// Mass and stiffness from quadrature that is exact for them: the 3-point
/// edge-midpoint rule (exact for quadratics on the triangle) times 2-point
/// Gauss in z (exact for cubics); the integrands are at most quadratic in
/// each.
fn quadrature_matrices(a_bar: &Matrix2<f64>, h: f64) -> (Matrix6<f64>, Matrix6<f64>) {
    let a_inv = a_bar.try_inverse().unwrap();
    let jac = a_bar.determinant().sqrt();
    let grads = [[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]];
    let (mut m, mut k) = (Matrix6::zeros(), Matrix6::zeros());
    let g = h / (2.0 * 3f64.sqrt());
    for (u1, u2) in [(0.5, 0.0), (0.5, 0.5), (0.0, 0.5)] {
        let lambda = [1.0 - u1 - u2, u1, u2];
        for z in [-g, g] {
            // Weight: triangle area ½ / 3 points, times h/2 per Gauss point.
            let w = jac * (0.5 / 3.0) * (h / 2.0);
            let phi = [(h / 2.0 + z) / h, (h / 2.0 - z) / h];
            let dphi = [1.0 / h, -1.0 / h];
            for a in 0..6 {
                let (va, sa) = (a % 3, a / 3);
                for b in 0..6 {
                    let (vb, sb) = (b % 3, b / 3);
                    m[(a, b)] += w * lambda[va] * phi[sa] * lambda[vb] * phi[sb];
                    let ga = nalgebra::Vector2::from(grads[va]) * phi[sa];
                    let gb = nalgebra::Vector2::from(grads[vb]) * phi[sb];
                    let in_plane = (ga.transpose() * a_inv * gb)[0];
                    let through = lambda[va] * dphi[sa] * lambda[vb] * dphi[sb];
                    k[(a, b)] += w * (in_plane + through);
                }
            }
        }
    }
    (m, k)
}

#[test]
fn element_matrices_match_exact_quadrature() {
    let a_bar = Matrix2::new(2.0, 0.3, 0.3, 0.7);
    let h = 0.13;
    let (m_q, k_q) = quadrature_matrices(&a_bar, h);
    let (m, k) = (prism_mass(&a_bar, h), prism_stiffness(&a_bar, h));
    // Both are sums of a few dozen terms of size ~|M|, |K|: 1e-13 relative.
    assert!((m - m_q).abs().max() <= 1e-13 * m.abs().max());
    assert!((k - k_q).abs().max() <= 1e-13 * k.abs().max());
    assert!((m - m.transpose()).abs().max() == 0.0);
    assert!((k - k.transpose()).abs().max() == 0.0);
    // 1ᵀ M 1 is the prism volume; K annihilates constants.
    let area = 0.5 * a_bar.determinant().sqrt();
    assert!(rel_diff(m.sum(), area * h) < 1e-14);
    let row_sums = k * nalgebra::Vector6::repeat(1.0);
    assert!(row_sums.abs().max() <= 1e-14 * k.abs().max());
    assert!(k.abs().max() > 0.0);
}

#[test]
fn closed_system_conserves_total() {
    let mesh = jitter_interior(&disk(1.0, 6).unwrap(), 0.35, 7).unwrap();
    let mut rng = Pcg64::seed_from_u64(3);
    let thickness: Vec<f64> = (0..mesh.num_faces())
        .map(|_| 0.05 + 0.1 * rng.random::<f64>())
        .collect();
    let mut d = Diffusion::from_forms(&mesh, &forms(&mesh, 1.0), &thickness, 0.7).unwrap();
    let n = mesh.num_vertices();
    let (top, bottom) = (random_values(n, &mut rng), random_values(n, &mut rng));
    d.set_values(&top, &bottom).unwrap();
    let total0 = d.total();
    let spread = |d: &Diffusion| {
        let all = d.top().iter().chain(d.bottom());
        all.clone().fold(f64::MIN, |a, &b| a.max(b)) - all.fold(f64::MAX, |a, &b| a.min(b))
    };
    let spread0 = spread(&d);
    for s in 0..300 {
        d.step(0.01, &[], 0.01 * s as f64).unwrap();
        // Each step changes the total only by the solver's residual
        // (~1e-16 relative); 300 steps stay far below 1e-12.
        assert!(rel_diff(d.total(), total0) < 1e-12, "step {s}");
    }
    // The field did diffuse (the check above is not vacuous), and the
    // matrix was factored once for the fixed Δt.
    assert!(spread(&d) < 0.1 * spread0);
    assert_eq!(d.factorizations(), 1);
}

#[test]
fn through_thickness_relaxation_matches_discrete_eigenvalue() {
    let mesh = jitter_interior(&disk(1.0, 5).unwrap(), 0.3, 11).unwrap();
    let (h, coefficient, dt) = (0.1, 1e-3, 0.1);
    let thickness = vec![h; mesh.num_faces()];
    let mut d = Diffusion::from_forms(&mesh, &forms(&mesh, 1.0), &thickness, coefficient).unwrap();
    let n = mesh.num_vertices();
    d.set_values(&vec![1.0; n], &vec![0.0; n]).unwrap();
    // For a field uniform in the plane the in-plane stiffness drops out and
    // the odd mode (1, −1) of the 2×2 system (Z, Y) of the element has
    // eigenvalue (2/h) / (h/6) = 12/h² (the continuous odd mode has π²/h²);
    // implicit Euler multiplies it by 1 / (1 + 12 D Δt / h²) per step.
    let rho = 1.0 / (1.0 + 12.0 * coefficient * dt / (h * h));
    for s in 1..=200 {
        d.step(dt, &[], dt * (s - 1) as f64).unwrap();
        let expected = rho.powi(s);
        for v in 0..n {
            let (p, m) = (d.top()[v], d.bottom()[v]);
            // Values are O(1): solver round-off is ~1e-15 per step.
            assert!((p - m - expected).abs() < 1e-12, "step {s} vertex {v}");
            assert!((p + m - 1.0).abs() < 1e-12, "step {s} vertex {v}");
        }
    }
    // ρ²⁰⁰ ≈ 1.4e-10: both faces have reached ½.
    for v in 0..n {
        assert!((d.top()[v] - 0.5).abs() < 1e-9);
        assert!((d.bottom()[v] - 0.5).abs() < 1e-9);
    }
}

/// The decay rate of cos(πx) (equal on both faces) on an n × n unit square.
fn cosine_decay_rate(n: usize) -> f64 {
    let mesh = grid(1.0, 1.0, n, n, DiagonalPattern::Alternating).unwrap();
    let thickness = vec![0.01; mesh.num_faces()];
    let mut d = Diffusion::from_forms(&mesh, &forms(&mesh, 1.0), &thickness, 1.0).unwrap();
    let c: Vec<f64> = mesh
        .positions()
        .iter()
        .map(|p| (std::f64::consts::PI * p.x).cos())
        .collect();
    d.set_values(&c, &c).unwrap();
    let amplitude = |d: &Diffusion| -> f64 { d.top().iter().zip(&c).map(|(m, c)| m * c).sum() };
    let dt = 1e-3;
    let mut previous = amplitude(&d);
    let mut rate = 0.0;
    for s in 0..300 {
        d.step(dt, &[], dt * s as f64).unwrap();
        let a = amplitude(&d);
        // Inverting one implicit Euler step gives the discrete eigenvalue
        // exactly once the faster modes (≥ 4π²) have died out.
        rate = (previous / a - 1.0) / dt;
        previous = a;
    }
    rate
}

#[test]
fn in_plane_cosine_mode_decays_at_d_pi_squared() {
    let exact = std::f64::consts::PI.powi(2);
    let (coarse, fine) = (cosine_decay_rate(8), cosine_decay_rate(16));
    let (e_coarse, e_fine) = ((coarse - exact).abs(), (fine - exact).abs());
    // Linear elements: the eigenvalue error is O(h²), so halving h should
    // divide it by about 4; ask for 3 to allow for the O(h⁴) remainder.
    assert!(e_fine < e_coarse / 3.0, "errors {e_coarse} → {e_fine}");
    assert!(e_fine < 1e-2 * exact, "rate {fine} vs {exact}");
}

#[test]
fn flux_injects_rate_times_area_times_duration() {
    let mesh = jittered_grid(10, 5);
    let swell = 1.1;
    let thickness = vec![0.02; mesh.num_faces()];
    let mut d = Diffusion::from_forms(&mesh, &forms(&mesh, swell), &thickness, 0.5).unwrap();
    let faces = Region::faces_where(&mesh, |c| c.x < 0.4);
    let vertices = Region::vertices_where(&mesh, |p| p.y > 0.7);
    // Independent areas: the swollen ā = s² a⁰ has rest area s² times the
    // Euclidean one.
    let a = areas(&mesh);
    let Region::Faces(face_list) = &faces else {
        unreachable!()
    };
    let face_area: f64 = face_list.iter().map(|&f| swell * swell * a[f]).sum();
    let Region::Vertices(vertex_list) = &vertices else {
        unreachable!()
    };
    let vertex_area: f64 = vertex_list
        .iter()
        .flat_map(|&v| mesh.topology().vertex_faces(v))
        .map(|&f| swell * swell * a[f] / 3.0)
        .sum();
    assert!(rel_diff(d.region_area(&faces).unwrap(), face_area) < 1e-13);
    assert!(rel_diff(d.region_area(&vertices).unwrap(), vertex_area) < 1e-13);
    assert!(face_area > 0.1 && vertex_area > 0.1);

    let (rate_a, rate_b) = (0.8, 0.3);
    // The window does not line up with the steps of 0.1: the partial first
    // and last steps must still add exactly their share.
    let window = TimeWindow::between(0.05, 0.35);
    let sources = [
        Source::Flux(Flux {
            side: Side::Top,
            region: faces.clone(),
            rate: rate_a,
            window,
        }),
        Source::Flux(Flux {
            side: Side::Both,
            region: vertices.clone(),
            rate: rate_b,
            window,
        }),
    ];
    let total0 = d.total();
    for s in 0..6 {
        d.step(0.1, &sources, 0.1 * s as f64).unwrap();
    }
    let expected = (rate_a * face_area + 2.0 * rate_b * vertex_area) * 0.3;
    // A sum of a few hundred loads and the solver residual: 1e-12 relative.
    assert!(rel_diff(d.total() - total0, expected) < 1e-12);
    // Water painted on the top stays mostly on top over this short time.
    let top: f64 = d.top().iter().sum();
    let bottom: f64 = d.bottom().iter().sum();
    assert!(top > bottom);
}

#[test]
fn exchange_drives_everything_to_ambient() {
    let mesh = jittered_grid(8, 2);
    let thickness = vec![0.05; mesh.num_faces()];
    let n = mesh.num_vertices();
    let mut rng = Pcg64::seed_from_u64(9);
    let (top, bottom) = (random_values(n, &mut rng), random_values(n, &mut rng));
    let ambient = 0.3;
    for side in [Side::Both, Side::Top] {
        let mut d = Diffusion::from_forms(&mesh, &forms(&mesh, 1.0), &thickness, 0.2).unwrap();
        d.set_values(&top, &bottom).unwrap();
        let sources = [Source::Exchange(Exchange {
            side,
            region: Region::All,
            rate: 2.0,
            ambient,
            window: TimeWindow::ALWAYS,
        })];
        for s in 0..400 {
            d.step(0.1, &sources, 0.1 * s as f64).unwrap();
        }
        // The slowest mode (one face exchanging, the other reached through the
        // thickness) decays by ≳ 0.9 per step: 400 steps leave < 1e-10.
        for &m in d.top().iter().chain(d.bottom()) {
            assert!((m - ambient).abs() < 1e-10, "{side:?}: {m}");
        }
        assert_eq!(d.factorizations(), 1);
        // The ambient state is a fixed point up to round-off.
        d.set_values(&vec![ambient; n], &vec![ambient; n]).unwrap();
        d.step(0.1, &sources, 40.0).unwrap();
        for &m in d.top().iter().chain(d.bottom()) {
            assert!((m - ambient).abs() < 1e-14);
        }
    }
}

#[test]
fn heat_beam_heats_closer_points_more() {
    let mesh = grid(1.0, 1.0, 20, 20, DiagonalPattern::UnionJack).unwrap();
    let thickness = vec![0.01; mesh.num_faces()];
    let make = || Diffusion::from_forms(&mesh, &forms(&mesh, 1.0), &thickness, 1e-3).unwrap();
    let beam = |feed| HeatSource {
        shape: HeatShape::Beam {
            origin: [0.5, 0.5, 1.0],
            direction: [0.0, 0.0, -2.0],
        },
        intensity: 1.0,
        width: 0.1,
        feed,
        window: TimeWindow::ALWAYS,
    };
    let vertex = |i: usize, j: usize| j * 21 + i;
    let dt = 0.01;

    let heat = beam(HeatFeed::Facing);
    let mut d = make();
    d.step(dt, &[Source::Heat(heat.clone())], 0.0).unwrap();
    // Vertices at distance 0, 0.1, 0.2, 0.3, 0.4 from the beam axis.
    let along: Vec<f64> = (10..=18)
        .step_by(2)
        .map(|i| d.top()[vertex(i, 10)])
        .collect();
    for w in along.windows(2) {
        assert!(w[0] > w[1], "{along:?}");
    }
    // The beam comes from +z, so the top face is the facing one.
    assert!(d.top()[vertex(10, 10)] > 10.0 * d.bottom()[vertex(10, 10)]);
    // Total: Δt ∫ q dA with q interpolated linearly, i.e. Σ_f A_f mean(q).
    let x = mesh.positions();
    let injected: f64 = mesh
        .faces()
        .iter()
        .zip(areas(&mesh))
        .map(|(f, a)| a * f.iter().map(|&v| heat.intensity_at(&x[v])).sum::<f64>() / 3.0)
        .sum::<f64>()
        * dt;
    assert!(rel_diff(d.total(), injected) < 1e-12);

    // Feeding both faces splits the same total evenly.
    let mut both = make();
    both.step(dt, &[Source::Heat(beam(HeatFeed::BothFaces))], 0.0)
        .unwrap();
    assert!(rel_diff(both.total(), injected) < 1e-12);
    // Swapping the faces maps the problem to itself; only the solver's
    // elimination order breaks the symmetry, at round-off level.
    let peak = both.top().iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    for v in 0..mesh.num_vertices() {
        assert!((both.top()[v] - both.bottom()[v]).abs() <= 1e-12 * peak);
    }

    // A point source below the sheet heats the bottom.
    let mut below = make();
    let point = HeatSource {
        shape: HeatShape::Point {
            position: [0.5, 0.5, -0.2],
        },
        ..beam(HeatFeed::Facing)
    };
    below.step(dt, &[Source::Heat(point)], 0.0).unwrap();
    assert!(below.bottom()[vertex(10, 10)] > 10.0 * below.top()[vertex(10, 10)]);
}

/// A scenario using every kind of source, for the determinism test.
fn scenario(mesh: &TriMesh) -> (Vec<f64>, Vec<f64>) {
    let thickness = vec![0.03; mesh.num_faces()];
    let mut d = Diffusion::from_forms(mesh, &forms(mesh, 1.05), &thickness, 0.1).unwrap();
    let sources = [
        Source::Flux(Flux {
            side: Side::Top,
            region: Region::vertices_where(mesh, |p| p.x > 0.5),
            rate: 1.0,
            window: TimeWindow::between(0.0, 0.2),
        }),
        Source::Exchange(Exchange {
            side: Side::Bottom,
            region: Region::All,
            rate: 0.5,
            ambient: -0.1,
            window: TimeWindow::ALWAYS,
        }),
        Source::Heat(HeatSource {
            shape: HeatShape::Point {
                position: [0.3, 0.3, 0.5],
            },
            intensity: 2.0,
            width: 0.2,
            feed: HeatFeed::Facing,
            window: TimeWindow::ALWAYS,
        }),
    ];
    for s in 0..20 {
        d.step(0.05, &sources, 0.05 * s as f64).unwrap();
    }
    (d.top().to_vec(), d.bottom().to_vec())
}

#[test]
fn results_do_not_depend_on_thread_count() {
    // 400 faces: several leaves of 64 elements, so assembly really splits.
    let mesh = jittered_grid(14, 4);
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| scenario(&mesh))
    };
    // Assembly sums element blocks in a fixed order: bitwise equality.
    assert_eq!(run(1), run(2));
}

#[test]
fn refactors_only_when_dt_exchange_or_rest_state_change() {
    let mesh = jittered_grid(5, 1);
    let thickness = vec![0.05; mesh.num_faces()];
    let mut d = Diffusion::from_forms(&mesh, &forms(&mesh, 1.0), &thickness, 1.0).unwrap();
    let n = mesh.num_vertices();
    d.set_values(&vec![1.0; n], &vec![0.0; n]).unwrap();
    let flux = Source::Flux(Flux {
        side: Side::Top,
        region: Region::All,
        rate: 1.0,
        window: TimeWindow::ALWAYS,
    });
    d.step(0.1, &[], 0.0).unwrap();
    d.step(0.1, std::slice::from_ref(&flux), 0.1).unwrap();
    assert_eq!(d.factorizations(), 1, "fluxes do not change the matrix");
    d.step(0.05, &[], 0.2).unwrap();
    assert_eq!(d.factorizations(), 2);
    let exchange = Source::Exchange(Exchange {
        side: Side::Both,
        region: Region::All,
        rate: 1.0,
        ambient: 0.0,
        window: TimeWindow::ALWAYS,
    });
    d.step(0.05, std::slice::from_ref(&exchange), 0.25).unwrap();
    d.step(0.05, std::slice::from_ref(&exchange), 0.3).unwrap();
    assert_eq!(d.factorizations(), 3);
    d.set_rest_forms(&forms(&mesh, 1.2), &thickness).unwrap();
    let total = d.total();
    d.step(0.05, &[], 0.35).unwrap();
    assert_eq!(d.factorizations(), 4);
    assert!(rel_diff(d.total(), total) < 1e-13);

    // The rest-state constructor sees the same ā and h.
    let rest = ShellRestState::from_rest_mesh(
        &mesh,
        MidEdgeNormals::AreaWeighted,
        0.05,
        StVK::new(1.0, 0.3),
    )
    .unwrap();
    let mut a = Diffusion::new(&mesh, &rest, 1.0).unwrap();
    let mut b = Diffusion::from_forms(&mesh, &forms(&mesh, 1.0), &thickness, 1.0).unwrap();
    for d in [&mut a, &mut b] {
        d.set_values(&vec![1.0; n], &vec![0.0; n]).unwrap();
        d.step(0.1, std::slice::from_ref(&flux), 0.0).unwrap();
    }
    assert_eq!(a.top(), b.top());
    assert_eq!(a.bottom(), b.bottom());
}

#[test]
fn face_averages_are_vertex_means() {
    let mesh = jittered_grid(3, 8);
    let thickness = vec![0.05; mesh.num_faces()];
    let mut d = Diffusion::from_forms(&mesh, &forms(&mesh, 1.0), &thickness, 1.0).unwrap();
    let n = mesh.num_vertices();
    let top: Vec<f64> = (0..n).map(|v| v as f64).collect();
    let bottom: Vec<f64> = (0..n).map(|v| -2.0 * v as f64).collect();
    d.set_values(&top, &bottom).unwrap();
    let avg = d.face_averages();
    for (f, face) in mesh.faces().iter().enumerate() {
        let s = (face[0] + face[1] + face[2]) as f64 / 3.0;
        assert!((avg.top[f] - s).abs() < 1e-14);
        assert!((avg.bottom[f] + 2.0 * s).abs() < 1e-14);
    }
}

#[test]
fn unused_vertices_keep_their_values() {
    let positions = vec![
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(5.0, 5.0, 0.0),
    ];
    let mesh = TriMesh::try_new(positions, vec![[0, 1, 2]]).unwrap();
    let mut d = Diffusion::from_forms(&mesh, &forms(&mesh, 1.0), &[0.1], 1.0).unwrap();
    d.set_values(&[1.0, 0.0, 0.0, 7.0], &[0.0, 0.0, 0.0, 3.0])
        .unwrap();
    d.step(0.1, &[], 0.0).unwrap();
    assert_eq!((d.top()[3], d.bottom()[3]), (7.0, 3.0));
    // The unused vertex weighs nothing in the total (1 · A h / 6).
    assert!(rel_diff(d.total(), 0.5 * 0.1 / 6.0) < 1e-14);
}

#[test]
fn bad_input_is_rejected_with_named_errors() {
    let mesh = jittered_grid(3, 8);
    let nf = mesh.num_faces();
    let n = mesh.num_vertices();
    let a_bar = forms(&mesh, 1.0);
    let h = vec![0.05; nf];
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let e = Diffusion::from_forms(&mesh, &a_bar, &h, bad).unwrap_err();
        assert!(matches!(e, ShellError::InvalidParameter { .. }), "{e}");
    }
    let e = Diffusion::from_forms(&mesh, &a_bar[1..], &h, 1.0).unwrap_err();
    assert!(
        matches!(e, ShellError::FieldLength { len, expected, .. } if len == nf - 1 && expected == nf)
    );
    let mut not_spd = a_bar.clone();
    not_spd[4] = Matrix2::new(1.0, 2.0, 2.0, 1.0);
    let e = Diffusion::from_forms(&mesh, &not_spd, &h, 1.0).unwrap_err();
    assert!(matches!(e, ShellError::RestMetricNotSpd { face: 4, .. }));
    let mut thin = h.clone();
    thin[2] = 0.0;
    let e = Diffusion::from_forms(&mesh, &a_bar, &thin, 1.0).unwrap_err();
    assert!(matches!(e, ShellError::InvalidValue { index: 2, .. }));

    let mut d = Diffusion::from_forms(&mesh, &a_bar, &h, 1.0).unwrap();
    let mut top = vec![0.0; n];
    top[5] = f64::NAN;
    let e = d.set_values(&top, &vec![0.0; n]).unwrap_err();
    assert!(matches!(e, ShellError::InvalidValue { index: 5, ref name, .. } if name == "top"));
    let e = d.set_values(&vec![0.0; n], &vec![0.0; n + 1]).unwrap_err();
    assert!(matches!(e, ShellError::FieldLength { .. }));
    for bad in [0.0, -0.1, f64::NAN] {
        let e = d.step(bad, &[], 0.0).unwrap_err();
        assert!(matches!(e, ShellError::InvalidParameter { ref name, .. } if name == "dt"));
    }
    let out_of_range = Source::Flux(Flux {
        side: Side::Top,
        region: Region::Vertices(vec![0, n]),
        rate: 1.0,
        window: TimeWindow::ALWAYS,
    });
    let e = d.step(0.1, &[out_of_range], 0.0).unwrap_err();
    assert!(matches!(e, ShellError::IndexOutOfRange { index, len, .. } if index == n && len == n));
    let negative = Source::Exchange(Exchange {
        side: Side::Top,
        region: Region::All,
        rate: -1.0,
        ambient: 0.0,
        window: TimeWindow::ALWAYS,
    });
    assert!(matches!(
        d.step(0.1, &[negative], 0.0).unwrap_err(),
        ShellError::InvalidParameter { .. }
    ));
    let no_width = Source::Heat(HeatSource {
        shape: HeatShape::Beam {
            origin: [0.0; 3],
            direction: [0.0, 0.0, 1.0],
        },
        intensity: 1.0,
        width: 0.0,
        feed: HeatFeed::Facing,
        window: TimeWindow::ALWAYS,
    });
    assert!(matches!(
        d.step(0.1, &[no_width], 0.0).unwrap_err(),
        ShellError::InvalidParameter { .. }
    ));
    let backwards = Source::Flux(Flux {
        side: Side::Top,
        region: Region::All,
        rate: 1.0,
        window: TimeWindow::between(1.0, 0.5),
    });
    assert!(d.step(0.1, &[backwards], 0.0).is_err());
    // Failed steps changed nothing.
    assert!(d.top().iter().chain(d.bottom()).all(|&m| m == 0.0));
}

#[test]
fn sources_read_from_json() {
    let json = r#"[
        {"kind": "flux", "side": "top", "region": {"vertices": [0, 1]}, "rate": 0.5,
         "window": {"start": 0.0, "end": 1.0}},
        {"kind": "exchange", "side": "both", "region": "all", "rate": 1.0, "ambient": 0.2},
        {"kind": "heat", "shape": {"beam": {"origin": [0, 0, 1], "direction": [0, 0, -1]}},
         "intensity": 3.0, "width": 0.1, "feed": "facing"}
    ]"#;
    let sources: Vec<Source> = serde_json::from_str(json).unwrap();
    assert_eq!(sources.len(), 3);
    assert!(matches!(&sources[1], Source::Exchange(e) if e.window == TimeWindow::ALWAYS));
    let back: Vec<Source> =
        serde_json::from_str(&serde_json::to_string(&sources).unwrap()).unwrap();
    assert_eq!(back, sources);
}
