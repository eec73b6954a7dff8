//! Tests of the `mls` and `tangent_plane` modules.

use geom_common::Error;
use geom_common::mls::{
    MlsOptions, MlsStencils, PlateStencils, PointWeights, SolidStencils, Uniform, WeightFn,
    WendlandWeights,
};
use geom_common::neighborhood::Neighborhoods;
use geom_common::tangent_plane::{RestCoordinates, plane_fit};
use nalgebra::{
    DMatrix, DVector, Matrix3, Matrix3x2, Rotation3, SMatrix, SVector, Unit, Vector2, Vector3,
};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

// ----- fixtures -------------------------------------------------------------

/// An `m × m` grid of spacing 1 in the plane, each point moved by up to
/// `0.3` in each coordinate, so no three nearby points are nearly collinear.
fn jittered_uvs(m: usize, seed: u64) -> Vec<Vector2<f64>> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut uvs = Vec::new();
    for y in 0..m {
        for x in 0..m {
            uvs.push(Vector2::new(
                x as f64 + rng.random_range(-0.3..0.3),
                y as f64 + rng.random_range(-0.3..0.3),
            ));
        }
    }
    uvs
}

/// An `m³` jittered lattice: well-spread, never coplanar neighbourhoods.
fn jittered_points(m: usize, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut points = Vec::new();
    for z in 0..m {
        for y in 0..m {
            for x in 0..m {
                let jitter = Vector3::from_fn(|_, _| rng.random_range(-0.3..0.3));
                points.push(Vector3::new(x as f64, y as f64, z as f64) + jitter);
            }
        }
    }
    points
}

fn flat(uvs: &[Vector2<f64>]) -> Vec<Vector3<f64>> {
    uvs.iter().map(|uv| Vector3::new(uv.x, uv.y, 0.0)).collect()
}

fn random_matrix<const R: usize, const C: usize>(rng: &mut Pcg64) -> SMatrix<f64, R, C> {
    SMatrix::from_fn(|_, _| rng.random_range(-1.0..1.0))
}

fn random_rotation(rng: &mut Pcg64) -> Rotation3<f64> {
    let axis = Unit::new_normalize(random_matrix::<3, 1>(rng) + Vector3::new(0.1, 0.0, 0.0));
    Rotation3::from_axis_angle(&axis, rng.random_range(-3.0..3.0))
}

fn plate(k: usize, seed: u64) -> (Vec<Vector2<f64>>, PlateStencils) {
    let uvs = jittered_uvs(8, seed);
    let nb = Neighborhoods::k_nearest(&flat(&uvs), k).unwrap();
    let rest = RestCoordinates::from_pattern(&uvs, &nb);
    let weights = WendlandWeights::new(&rest, WendlandWeights::DEFAULT_SUPPORT_SCALE);
    let stencils = MlsStencils::try_new(&rest, &weights, &MlsOptions::default()).unwrap();
    (uvs, stencils)
}

fn solid(k: usize, seed: u64) -> (Vec<Vector3<f64>>, SolidStencils) {
    let points = jittered_points(5, seed);
    let nb = Neighborhoods::k_nearest(&points, k).unwrap();
    let rest = RestCoordinates::from_offsets(&points, &nb);
    let weights = WendlandWeights::new(&rest, WendlandWeights::DEFAULT_SUPPORT_SCALE);
    let stencils = MlsStencils::try_new(&rest, &weights, &MlsOptions::default()).unwrap();
    (points, stencils)
}

/// Tolerance for quantities computed through `(X W Xᵀ)⁻¹`: a solve with
/// condition κ loses about log₁₀ κ digits, so allow 16 κ ε, but at least
/// 1e-12.
fn solve_tolerance(condition: f64) -> f64 {
    (16.0 * condition * f64::EPSILON).max(1e-12)
}

fn gather(nodes: impl Iterator<Item = usize>, positions: &[Vector3<f64>]) -> Vec<f64> {
    nodes
        .flat_map(|a| positions[a].iter().copied().collect::<Vec<_>>())
        .collect()
}

// ----- affine reproduction ---------------------------------------------------

#[test]
fn plate_reproduces_affine_maps() {
    let mut rng = Pcg64::seed_from_u64(10);
    // k = 2 is the minimum (three points with the centre); k = 8 overdetermined.
    for k in [2, 8] {
        let (uvs, stencils) = plate(k, k as u64);
        let a: Matrix3x2<f64> = random_matrix(&mut rng);
        let b: Vector3<f64> = random_matrix(&mut rng);
        let positions: Vec<Vector3<f64>> = uvs.iter().map(|uv| a * uv + b).collect();
        for i in 0..stencils.len() {
            let f = stencils.deformation_gradient(i, &positions);
            let err = (f - a).norm() / a.norm();
            assert!(
                err <= solve_tolerance(stencils.condition(i)),
                "k = {k}, point {i}: relative error {err:e}"
            );
        }
    }
}

#[test]
fn solid_reproduces_affine_maps_with_any_weights() {
    let mut rng = Pcg64::seed_from_u64(11);
    let points = jittered_points(5, 3);
    let masses: Vec<f64> = (0..points.len())
        .map(|_| rng.random_range(0.5..2.0))
        .collect();
    for k in [3, 10] {
        let nb = Neighborhoods::k_nearest(&points, k).unwrap();
        let rest = RestCoordinates::from_offsets(&points, &nb);
        let options = MlsOptions::default();
        let all = [
            MlsStencils::try_new(&rest, &Uniform, &options).unwrap(),
            MlsStencils::try_new(&rest, &PointWeights(&masses), &options).unwrap(),
            MlsStencils::try_new(&rest, &WendlandWeights::new(&rest, 2.0), &options).unwrap(),
            MlsStencils::try_new(
                &rest,
                &|i: usize, j: usize, _: &Vector3<f64>| (1 + i + j) as f64,
                &options,
            )
            .unwrap(),
        ];
        let a: Matrix3<f64> = random_matrix(&mut rng);
        let b: Vector3<f64> = random_matrix(&mut rng);
        let positions: Vec<Vector3<f64>> = points.iter().map(|x| a * x + b).collect();
        for stencils in &all {
            for (i, f) in stencils
                .deformation_gradients(&positions)
                .iter()
                .enumerate()
            {
                let err = (f - a).norm() / a.norm();
                assert!(
                    err <= solve_tolerance(stencils.condition(i)),
                    "k = {k}, point {i}: relative error {err:e}"
                );
            }
        }
    }
}

#[test]
fn rest_state_gives_identity() {
    let (points, stencils) = solid(6, 4);
    for i in 0..stencils.len() {
        let f = stencils.deformation_gradient(i, &points);
        assert!((f - Matrix3::identity()).norm() <= solve_tolerance(stencils.condition(i)));
    }
}

#[test]
fn plane_fit_coordinates_reproduce_affine_maps() {
    // Rest: a tilted plane; current: an affine map B of space. In frame i,
    // F must be B restricted to the tangent plane, B Tᵢ.
    let mut rng = Pcg64::seed_from_u64(12);
    let r = random_rotation(&mut rng);
    let t: Vector3<f64> = random_matrix(&mut rng);
    let rest_positions: Vec<Vector3<f64>> = flat(&jittered_uvs(7, 5))
        .iter()
        .map(|x| r * x + t)
        .collect();
    let nb = Neighborhoods::k_nearest(&rest_positions, 6).unwrap();
    let fit = plane_fit(&rest_positions, &nb);
    let stencils =
        MlsStencils::try_new(&fit.coordinates, &Uniform, &MlsOptions::default()).unwrap();
    let b: Matrix3<f64> = random_matrix(&mut rng);
    let positions: Vec<Vector3<f64>> = rest_positions.iter().map(|x| b * x + t).collect();
    for i in 0..stencils.len() {
        let f = stencils.deformation_gradient(i, &positions);
        let expected = b * fit.frames[i].tangents;
        let err = (f - expected).norm() / expected.norm();
        assert!(
            err <= solve_tolerance(stencils.condition(i)),
            "point {i}: {err:e}"
        );
    }
}

// ----- invariance -------------------------------------------------------------

#[test]
fn deformation_gradient_is_equivariant_under_rigid_motion() {
    let mut rng = Pcg64::seed_from_u64(13);
    let (points, solids) = solid(7, 6);
    let (uvs, plates) = plate(6, 7);
    let deformed = |rest: &[Vector3<f64>], rng: &mut Pcg64| -> Vec<Vector3<f64>> {
        rest.iter()
            .map(|x| x + random_matrix::<3, 1>(rng) * 0.2)
            .collect()
    };
    let y_solid = deformed(&points, &mut rng);
    let y_plate = deformed(&flat(&uvs), &mut rng);
    let r = random_rotation(&mut rng);
    let t: Vector3<f64> = random_matrix::<3, 1>(&mut rng) * 10.0;
    let moved = |y: &[Vector3<f64>]| -> Vec<Vector3<f64>> { y.iter().map(|p| r * p + t).collect() };
    let (z_solid, z_plate) = (moved(&y_solid), moved(&y_plate));
    for i in 0..solids.len() {
        let f = solids.deformation_gradient(i, &y_solid);
        let g = solids.deformation_gradient(i, &z_solid);
        // Round-off of the sum Σ (yⱼ − yᵢ) cⱼᵀ, the translation of size 10
        // cancelling in each difference.
        assert!(
            (g - r * f).norm() <= 1e-12 * f.norm().max(1.0),
            "solid point {i}"
        );
    }
    for i in 0..plates.len() {
        let f = plates.deformation_gradient(i, &y_plate);
        let g = plates.deformation_gradient(i, &z_plate);
        assert!(
            (g - r * f).norm() <= 1e-12 * f.norm().max(1.0),
            "plate point {i}"
        );
    }
}

#[test]
fn stencils_do_not_depend_on_thread_count() {
    let build = || (plate(5, 8).1, solid(6, 9).1);
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let one = pool(1).install(build);
    let two = pool(2).install(build);
    assert_eq!(one, two);
}

// ----- derivatives --------------------------------------------------------------

/// ψ(F) = ‖FᵀF − I‖², its first Piola stress P = 4 F (FᵀF − I) and
/// H = ∂²ψ/∂vec(F)², column-major vec, from
/// dP = 4 (dF E + F (dFᵀ F + Fᵀ dF)).
struct TestEnergy;

#[allow(non_snake_case)]
impl TestEnergy {
    fn strain<const D: usize>(F: &SMatrix<f64, 3, D>) -> SMatrix<f64, D, D> {
        F.transpose() * F - SMatrix::<f64, D, D>::identity()
    }

    fn value<const D: usize>(F: &SMatrix<f64, 3, D>) -> f64 {
        Self::strain(F).norm_squared()
    }

    fn stress<const D: usize>(F: &SMatrix<f64, 3, D>) -> SMatrix<f64, 3, D> {
        F * Self::strain(F) * 4.0
    }

    fn hessian<const D: usize>(F: &SMatrix<f64, 3, D>) -> DMatrix<f64> {
        let E = Self::strain(F);
        let mut h = DMatrix::zeros(3 * D, 3 * D);
        for col in 0..3 * D {
            let mut dF = SMatrix::<f64, 3, D>::zeros();
            dF[col] = 1.0;
            let dP = (dF * E + F * (dF.transpose() * F + F.transpose() * dF)) * 4.0;
            h.column_mut(col).copy_from_slice(dP.as_slice());
        }
        h
    }
}

/// Central differences of `f: ℝⁿ → ℝᵐ` at `x` with step `h`, as columns.
fn central_differences(x: &[f64], h: f64, f: impl Fn(&[f64]) -> DVector<f64>) -> DMatrix<f64> {
    let m = f(x).len();
    let mut jac = DMatrix::zeros(m, x.len());
    let mut xp = x.to_vec();
    for c in 0..x.len() {
        xp[c] = x[c] + h;
        let plus = f(&xp);
        xp[c] = x[c] - h;
        let minus = f(&xp);
        xp[c] = x[c];
        jac.set_column(c, &((plus - minus) / (2.0 * h)));
    }
    jac
}

/// Checks an analytic derivative against central differences the way the
/// style guide asks: the error at the best of several steps is small
/// relative to max(‖analytic‖, 1), and, where truncation dominates, halving
/// the step divides the error by about 4 (second-order differences).
fn assert_derivative(
    what: &str,
    analytic: &DMatrix<f64>,
    x: &[f64],
    f: impl Fn(&[f64]) -> DVector<f64>,
) {
    let scale = analytic.amax().max(1.0);
    assert!(
        analytic.amax() > 1e-3,
        "{what}: the checked derivative vanishes"
    );
    let error = |h: f64| (central_differences(x, h, &f) - analytic).amax() / scale;
    let best = [1e-3, 1e-4, 1e-5, 1e-6]
        .into_iter()
        .map(error)
        .fold(f64::INFINITY, f64::min);
    // Truncation error at h = 1e-4 is ~1e-9 for these O(1) polynomials,
    // round-off ~1e-12; 1e-7 leaves two orders of margin.
    assert!(best <= 1e-7, "{what}: best relative error {best:e}");
    let (coarse, fine) = (error(2e-2), error(1e-2));
    let ratio = coarse / fine;
    assert!(
        (3.5..=4.5).contains(&ratio),
        "{what}: error ratio {ratio} ({coarse:e} → {fine:e})"
    );
}

fn check_derivatives<const D: usize>(stencils: &MlsStencils<D>, positions: &[Vector3<f64>]) {
    for i in [0, stencils.len() / 2, stencils.len() - 1] {
        let x = gather(stencils.stencil_nodes(i), positions);
        let n = x.len();
        assert_eq!(n, stencils.num_local_dofs(i));
        let f_of = |x: &[f64]| stencils.deformation_gradient_from_local(i, x);
        assert_eq!(f_of(&x), stencils.deformation_gradient(i, positions));

        // ∂vec(F)/∂y: F is linear, so central differences are exact up to
        // round-off (~1e-13 at h = 1e-3); 1e-10 is generous.
        let jac = stencils.jacobian(i);
        let fd = central_differences(&x, 1e-3, |x| DVector::from_column_slice(f_of(x).as_slice()));
        assert!((&fd - &jac).amax() <= 1e-10, "point {i}: ∂F/∂y");
        // The columns of the centre node are minus the sum of the others.
        let centre = stencils.centre_coefficient(i);
        let sum: SVector<f64, D> = stencils.coefficients(i).iter().sum();
        assert!((centre + sum).amax() <= 1e-12 * sum.amax().max(1.0));

        // Gradient by the chain rule vs differences of ψ(F(y)).
        let grad = |x: &[f64]| {
            let mut g = vec![0.0; n];
            stencils.gradient_into(i, &TestEnergy::stress(&f_of(x)), &mut g);
            DVector::from_vec(g)
        };
        let g = grad(&x);
        assert_derivative(
            &format!("D = {D}, point {i}: gradient"),
            &DMatrix::from_row_slice(1, n, g.as_slice()),
            &x,
            |x| DVector::from_element(1, TestEnergy::value(&f_of(x))),
        );

        // Scattered gradient equals the local one.
        let mut global = vec![Vector3::zeros(); positions.len()];
        stencils.add_gradient_to(i, &TestEnergy::stress(&f_of(&x)), &mut global);
        for (a, node) in stencils.stencil_nodes(i).enumerate() {
            assert!((global[node] - g.fixed_rows::<3>(3 * a)).amax() <= 1e-14 * g.amax());
        }

        // Hessian by the chain rule vs differences of the gradient, and
        // against Jᵀ H J formed densely.
        let h_f = TestEnergy::hessian(&f_of(&x));
        let mut hess = DMatrix::zeros(n, n);
        stencils.hessian_into(i, &h_f, hess.as_view_mut());
        let dense = jac.transpose() * &h_f * &jac;
        assert!((&hess - &dense).amax() <= 1e-12 * dense.amax());
        assert!((&hess - hess.transpose()).amax() <= 1e-12 * hess.amax());
        assert_derivative(&format!("D = {D}, point {i}: Hessian"), &hess, &x, grad);
    }
}

#[test]
fn chain_rule_helpers_match_finite_differences() {
    let mut rng = Pcg64::seed_from_u64(14);
    // Non-isometric current states, so that P ≠ 0.
    let (uvs, plates) = plate(6, 10);
    let y_plate: Vec<Vector3<f64>> = flat(&uvs)
        .iter()
        .map(|x| x * 1.1 + random_matrix::<3, 1>(&mut rng) * 0.2)
        .collect();
    check_derivatives(&plates, &y_plate);
    let (points, solids) = solid(6, 11);
    let y_solid: Vec<Vector3<f64>> = points
        .iter()
        .map(|x| x * 0.9 + random_matrix::<3, 1>(&mut rng) * 0.2)
        .collect();
    check_derivatives(&solids, &y_solid);
}

// ----- failures ---------------------------------------------------------------

/// Points 0–3 a unit square; 4, 5, 6 on the diagonal line through it.
fn collinear_case(perturbation: f64) -> RestCoordinates<2> {
    let uvs = [
        Vector2::new(0.0, 0.0),
        Vector2::new(1.0, 0.0),
        Vector2::new(0.0, 1.0),
        Vector2::new(1.0, 1.0),
        Vector2::new(2.0, 2.0),
        Vector2::new(3.0, 3.0 + perturbation),
        Vector2::new(4.0, 4.0),
    ];
    let nb = Neighborhoods::from_lists(vec![
        vec![1, 2, 3],
        vec![0, 2, 3],
        vec![0, 1, 3],
        vec![0, 1, 2],
        vec![5, 6, 3],
        vec![4, 6],
        vec![4, 5],
    ]);
    RestCoordinates::from_pattern(&uvs, &nb)
}

#[test]
fn collinear_plate_neighbourhood_is_singular() {
    let options = MlsOptions::default();
    let exact = MlsStencils::try_new(&collinear_case(0.0), &Uniform, &options).unwrap_err();
    assert!(
        matches!(exact, Error::SingularMoment { point: 4, condition } if condition > 1e8),
        "{exact:?}"
    );
    // Nearly collinear: κ grows like (size / perturbation)², about 1e11 here.
    let near = MlsStencils::try_new(&collinear_case(1e-5), &Uniform, &options).unwrap_err();
    assert!(
        matches!(near, Error::SingularMoment { point: 4, condition }
            if condition > 1e8 && condition.is_finite()),
        "{near:?}"
    );
    // The threshold is an option: raised to 1e14 it accepts the nearly
    // collinear case, with finite coefficients.
    let loose = MlsOptions {
        max_condition: 1e14,
    };
    let stencils = MlsStencils::try_new(&collinear_case(1e-5), &Uniform, &loose).unwrap();
    assert!(stencils.condition(4) > 1e8 && stencils.condition(4) < 1e14);
    assert!(
        stencils
            .coefficients(4)
            .iter()
            .all(|c| c.iter().all(|v| v.is_finite()))
    );
}

/// Points 0–4 around a tetrahedron; 5–8 in the plane z = 0 (8 lifted by
/// `lift`), so the neighbourhood of 5 is (nearly) coplanar and the others
/// are not.
fn coplanar_case(lift: f64) -> RestCoordinates<3> {
    let points = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(0.3, 0.3, 0.3),
        Vector3::new(2.0, 0.0, 0.0),
        Vector3::new(2.0, 1.0, 0.0),
        Vector3::new(3.0, 1.0, 0.0),
        Vector3::new(3.0, -1.0, lift),
    ];
    let nb = Neighborhoods::from_lists(vec![
        vec![1, 2, 3],
        vec![0, 2, 3],
        vec![0, 1, 3],
        vec![0, 1, 2],
        vec![0, 1, 2, 3],
        vec![1, 6, 7, 8],
        vec![5, 3, 2],
        vec![5, 6, 3],
        vec![5, 6, 3],
    ]);
    RestCoordinates::from_offsets(&points, &nb)
}

#[test]
fn coplanar_solid_neighbourhood_is_singular() {
    let options = MlsOptions::default();
    let exact = MlsStencils::try_new(&coplanar_case(0.0), &Uniform, &options).unwrap_err();
    assert!(
        matches!(exact, Error::SingularMoment { point: 5, condition } if condition > 1e8),
        "{exact:?}"
    );
    // Nearly coplanar: κ grows like (size / lift)², about 1e11 here.
    let near = MlsStencils::try_new(&coplanar_case(1e-5), &Uniform, &options).unwrap_err();
    assert!(
        matches!(near, Error::SingularMoment { point: 5, condition }
            if condition > 1e8 && condition.is_finite()),
        "{near:?}"
    );
    // A clearly non-planar lift passes.
    let ok = MlsStencils::try_new(&coplanar_case(0.5), &Uniform, &options).unwrap();
    assert!(ok.condition(5) < 1e3);
}

#[test]
fn too_few_neighbours_duplicates_and_bad_weights_are_reported() {
    let points = jittered_points(3, 13);
    let nb = Neighborhoods::k_nearest(&points, 2).unwrap();
    let rest = RestCoordinates::from_offsets(&points, &nb);
    assert!(matches!(
        MlsStencils::try_new(&rest, &Uniform, &MlsOptions::default()),
        Err(Error::TooFewNeighbours {
            point: 0,
            found: 2,
            required: 3
        })
    ));
    let nb = Neighborhoods::k_nearest(&points, 4).unwrap();
    let rest = RestCoordinates::from_offsets(&points, &nb);
    let negative =
        |i: usize, j: usize, _: &Vector3<f64>| if i == 5 { -1.0 } else { (j + 1) as f64 };
    assert!(matches!(
        MlsStencils::try_new(&rest, &negative, &MlsOptions::default()),
        Err(Error::InvalidWeight {
            point: 5,
            weight: -1.0,
            ..
        })
    ));
    let nan = |i: usize, _: usize, _: &Vector3<f64>| if i == 2 { f64::NAN } else { 1.0 };
    assert!(matches!(
        MlsStencils::try_new(&rest, &nan, &MlsOptions::default()),
        Err(Error::InvalidWeight { point: 2, .. })
    ));
    // A flat pattern in which two points coincide although their 3-D
    // positions differ (neighbourhoods from a mesh, say).
    let mut uvs = jittered_uvs(3, 14);
    uvs[7] = uvs[4];
    let nb = Neighborhoods::from_lists(vec![
        vec![1, 3],
        vec![0, 2],
        vec![1, 5],
        vec![0, 4],
        vec![7, 3, 5],
        vec![2, 4],
        vec![3, 7],
        vec![4, 6],
        vec![5, 7],
    ]);
    let rest = RestCoordinates::from_pattern(&uvs, &nb);
    assert!(matches!(
        MlsStencils::try_new(&rest, &Uniform, &MlsOptions::default()),
        Err(Error::DuplicatePoints {
            first: 4,
            second: 7
        })
    ));
}

#[test]
fn wendland_support_keeps_the_farthest_neighbour() {
    let (_, stencils) = plate(2, 15);
    let uvs = jittered_uvs(8, 15);
    let nb = Neighborhoods::k_nearest(&flat(&uvs), 2).unwrap();
    let rest = RestCoordinates::from_pattern(&uvs, &nb);
    let weights = WendlandWeights::new(&rest, WendlandWeights::DEFAULT_SUPPORT_SCALE);
    for i in 0..rest.len() {
        let farthest = rest
            .coordinates(i)
            .iter()
            .map(|x| x.norm())
            .fold(0.0, f64::max);
        assert_eq!(weights.support(i), 1.5 * farthest);
        let far = rest
            .coordinates(i)
            .iter()
            .map(|x| weights.weight(i, 0, x))
            .fold(1.0, f64::min);
        assert!(
            far >= WendlandWeights::profile(1.0 / 1.5) * (1.0 - 1e-12),
            "point {i}"
        );
    }
    // With exactly D neighbours every point got a stencil.
    assert_eq!(stencils.len(), 64);
    assert_eq!(WendlandWeights::profile(0.0), 1.0);
    assert_eq!(WendlandWeights::profile(1.0), 0.0);
}

// ----- rest coordinates ----------------------------------------------------------

#[test]
fn plane_fit_recovers_a_tilted_plane_up_to_rotation() {
    let mut rng = Pcg64::seed_from_u64(16);
    let r = random_rotation(&mut rng);
    let t: Vector3<f64> = random_matrix(&mut rng);
    let uvs = jittered_uvs(6, 17);
    let rest_positions: Vec<Vector3<f64>> = flat(&uvs).iter().map(|x| r * x + t).collect();
    let nb = Neighborhoods::k_nearest(&rest_positions, 7).unwrap();
    let fit = plane_fit(&rest_positions, &nb);
    let normal = r * Vector3::z();
    for (i, list) in nb.iter() {
        let frame = &fit.frames[i];
        // Orthonormal, right-handed, normal along the plane's normal
        // (eigenvectors are accurate to ~1e-15 on exactly planar data).
        assert!(
            (frame.tangents.transpose() * frame.tangents - nalgebra::Matrix2::identity()).amax()
                <= 1e-14
        );
        assert!(
            (frame.tangents.column(0).cross(&frame.tangents.column(1)) - frame.normal).amax()
                <= 1e-14
        );
        assert!(frame.normal.cross(&normal).norm() <= 1e-12);
        let xs = fit.coordinates.coordinates(i);
        for (a, &j) in list.iter().enumerate() {
            // Distances to the centre and between neighbours are kept: the
            // coordinates are the pattern's up to a rigid motion of the plane.
            assert!((xs[a].norm() - (uvs[j] - uvs[i]).norm()).abs() <= 1e-12);
            assert!((frame.to_world(&xs[a]) - rest_positions[j]).amax() <= 1e-12);
            for (b, &l) in list.iter().enumerate() {
                let d = (xs[a] - xs[b]).norm() - (uvs[j] - uvs[l]).norm();
                assert!(d.abs() <= 1e-12, "point {i}, pair ({j}, {l})");
            }
        }
    }
}

#[test]
fn from_pattern_and_from_offsets_are_differences() {
    let uvs = jittered_uvs(4, 18);
    let nb = Neighborhoods::k_nearest(&flat(&uvs), 5).unwrap();
    let rest = RestCoordinates::from_pattern(&uvs, &nb);
    assert_eq!(rest.len(), uvs.len());
    assert_eq!(rest.neighbourhoods(), &nb);
    for (i, list) in nb.iter() {
        let expected: Vec<Vector2<f64>> = list.iter().map(|&j| uvs[j] - uvs[i]).collect();
        assert_eq!(rest.coordinates(i), expected.as_slice());
    }
    let points = jittered_points(3, 19);
    let nb = Neighborhoods::k_nearest(&points, 4).unwrap();
    let rest = RestCoordinates::from_offsets(&points, &nb);
    for (i, list) in nb.iter() {
        let expected: Vec<Vector3<f64>> = list.iter().map(|&j| points[j] - points[i]).collect();
        assert_eq!(rest.coordinates(i), expected.as_slice());
    }
    assert_eq!(rest.all_coordinates().len(), nb.num_pairs());
}
