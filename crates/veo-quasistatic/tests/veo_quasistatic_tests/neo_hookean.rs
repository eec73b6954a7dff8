//! Ψ, P and ∂²Ψ/∂F² against finite differences; rest state; invariance.

use geom_common::testing::{check_gradient, check_hessian};
use nalgebra::{Matrix3, SVector};
use veo_quasistatic::LameParameters;
use veo_quasistatic::neo_hookean::{
    energy_density, energy_parameter_derivatives, first_piola, project_eigenvalues,
    projected_stiffness, stiffness, stiffness_eigensystem, stress_parameter_derivatives,
};

use super::{random_f, random_rotation};

const LAME: LameParameters = LameParameters {
    mu: 1.3,
    lambda: 2.1,
};

fn mat(x: &[f64]) -> Matrix3<f64> {
    Matrix3::from_column_slice(x)
}

#[test]
fn stress_and_stiffness_match_finite_differences() {
    for seed in 0..5 {
        let f = random_f(seed, 0.3);
        let x = f.as_slice().to_vec();
        // Smooth energy with non-zero third derivatives: 1e-7 relative to
        // max(‖P‖, 1) is far below the O(h²) truncation error at h = 1e-2
        // and above rounding at h = 1e-6.
        let g = check_gradient(
            |x| energy_density(&mat(x), LAME),
            |x| first_piola(&mat(x), LAME).as_slice().to_vec(),
            &x,
            seed,
        );
        g.assert_ok(1e-7);
        let h = check_hessian(
            |x| first_piola(&mat(x), LAME).as_slice().to_vec(),
            |x, d| {
                (stiffness(&mat(x), LAME) * SVector::<f64, 9>::from_column_slice(d))
                    .as_slice()
                    .to_vec()
            },
            &x,
            None,
            seed,
        );
        h.assert_ok(1e-7);
        assert!(h.second_order_observed(), "{h:?}");
    }
}

#[test]
fn parameter_derivatives_match_finite_differences() {
    let f = random_f(7, 0.3);
    let h = 1e-6;
    let [de_mu, de_lambda] = energy_parameter_derivatives(&f);
    let [dp_mu, dp_lambda] = stress_parameter_derivatives(&f);
    let shifted = |dm: f64, dl: f64| LameParameters {
        mu: LAME.mu + dm,
        lambda: LAME.lambda + dl,
    };
    // Ψ and P are linear in (μ, λ): central differences are exact up to
    // rounding (~1e-10 for h = 1e-6).
    let fd_e_mu =
        (energy_density(&f, shifted(h, 0.0)) - energy_density(&f, shifted(-h, 0.0))) / (2.0 * h);
    let fd_e_la =
        (energy_density(&f, shifted(0.0, h)) - energy_density(&f, shifted(0.0, -h))) / (2.0 * h);
    assert!((fd_e_mu - de_mu).abs() < 1e-8 && de_mu.abs() > 1e-3);
    assert!((fd_e_la - de_lambda).abs() < 1e-8 && de_lambda.abs() > 1e-4);
    let fd_p_mu =
        (first_piola(&f, shifted(h, 0.0)) - first_piola(&f, shifted(-h, 0.0))) / (2.0 * h);
    let fd_p_la =
        (first_piola(&f, shifted(0.0, h)) - first_piola(&f, shifted(0.0, -h))) / (2.0 * h);
    assert!((fd_p_mu - dp_mu).norm() < 1e-8 && dp_mu.norm() > 1e-3);
    assert!((fd_p_la - dp_lambda).norm() < 1e-8 && dp_lambda.norm() > 1e-4);
}

#[test]
fn rest_state_has_zero_energy_and_stress() {
    let i = Matrix3::identity();
    assert_eq!(energy_density(&i, LAME), 0.0);
    assert!(first_piola(&i, LAME).norm() < 1e-15);
    // Small-strain limit: ∂²Ψ/∂F² at I is the linear-elastic tensor
    // μ(δδ + transpose) + λ δ⊗δ, whose action on a symmetric strain ε is
    // 2με + λ tr(ε) I.
    let eps = Matrix3::new(0.1, 0.2, 0.0, 0.2, -0.3, 0.05, 0.0, 0.05, 0.4);
    let sigma = stiffness(&i, LAME) * SVector::<f64, 9>::from_column_slice(eps.as_slice());
    let expected = eps * (2.0 * LAME.mu) + Matrix3::identity() * (LAME.lambda * eps.trace());
    assert!((mat(sigma.as_slice()) - expected).norm() < 1e-13);
}

#[test]
fn energy_is_invariant_under_rotations_and_infinite_when_inverted() {
    for seed in 0..5 {
        let f = random_f(seed, 0.3);
        let r = random_rotation(seed + 100);
        let (a, b) = (energy_density(&f, LAME), energy_density(&(r * f), LAME));
        assert!(a > 0.0);
        assert!((a - b).abs() < 1e-13 * a.max(1.0), "{a} vs {b}");
    }
    let mut inverted = Matrix3::identity();
    inverted[(2, 2)] = -0.5;
    assert_eq!(energy_density(&inverted, LAME), f64::INFINITY);
}

#[test]
fn projection_clamps_eigenvalues_and_keeps_spd_matrices() {
    // A floor below the smallest eigenvalue leaves the matrix untouched.
    let f = random_f(3, 0.2);
    let mut h = stiffness(&f, LAME);
    let before = h;
    let floor = h.symmetric_eigenvalues().min() - 0.1;
    assert!(!project_eigenvalues(&mut h, floor));
    assert_eq!(h, before);
    // Strong compression makes the Neo-Hookean stiffness indefinite.
    let squeezed = Matrix3::from_diagonal(&nalgebra::Vector3::new(1.6, 1.6, 0.2));
    let mut h = stiffness(&squeezed, LAME);
    assert!(h.symmetric_eigenvalues().min() < 0.0);
    assert!(project_eigenvalues(&mut h, 1e-3));
    assert!(h.symmetric_eigenvalues().min() >= 1e-3 * (1.0 - 1e-9));
}

/// Deformation gradients for the eigen-system tests: random ones near the
/// identity, a rotated stretch, strong compression, a repeated singular
/// value (σ₁ = σ₂) and the rest state.
fn test_gradients() -> Vec<Matrix3<f64>> {
    let mut fs: Vec<Matrix3<f64>> = (0..6).map(|s| random_f(20 + s, 0.4)).collect();
    let stretch = Matrix3::from_diagonal(&nalgebra::Vector3::new(1.5, 0.8, 1.1));
    fs.push(random_rotation(5).matrix() * stretch * random_rotation(6).matrix());
    fs.push(Matrix3::from_diagonal(&nalgebra::Vector3::new(
        1.6, 1.6, 0.2,
    )));
    fs.push(
        random_rotation(7).matrix()
            * Matrix3::from_diagonal(&nalgebra::Vector3::new(0.9, 0.9, 1.3)),
    );
    fs.push(Matrix3::identity());
    fs
}

#[test]
fn closed_form_eigensystem_reproduces_the_stiffness() {
    for (case, f) in test_gradients().iter().enumerate() {
        let h = stiffness(f, LAME);
        let (values, vectors) = stiffness_eigensystem(f, LAME);
        let mut recomposed = nalgebra::SMatrix::<f64, 9, 9>::zeros();
        for (a, (l, v)) in values.iter().zip(&vectors).enumerate() {
            recomposed += v * v.transpose() * *l;
            for (b, w) in vectors.iter().enumerate() {
                let expected = f64::from(u8::from(a == b));
                assert!(
                    (v.dot(w) - expected).abs() < 1e-12,
                    "case {case}: ⟨v{a}, v{b}⟩"
                );
            }
        }
        // Round-off of the SVD and of 1/σ²: 1e-10 of the largest entry.
        let scale = h.amax();
        assert!(
            (recomposed - h).amax() < 1e-10 * scale,
            "case {case}: {:e}",
            (recomposed - h).amax() / scale
        );
    }
}

#[test]
fn closed_form_projection_equals_the_numerical_one() {
    let mut clamped = 0;
    for (case, f) in test_gradients().iter().enumerate() {
        for floor in [1e-4 * LAME.mu, 0.3] {
            let mut numerical = stiffness(f, LAME);
            clamped += usize::from(project_eigenvalues(&mut numerical, floor));
            let closed = projected_stiffness(f, LAME, floor);
            let scale = numerical.amax();
            assert!(
                (closed - numerical).amax() < 1e-10 * scale,
                "case {case}, floor {floor}: {:e}",
                (closed - numerical).amax() / scale
            );
        }
    }
    // Not vacuous: most cases have eigenvalues below the floor (the rest
    // state's rotations have eigenvalue 0).
    assert!(clamped >= 10, "{clamped}");
}

#[test]
fn young_poisson_round_trip() {
    let p = LameParameters::from_young_poisson(50e3, 0.3).unwrap();
    assert!((p.young() - 50e3).abs() < 1e-9 * 50e3);
    assert!((p.poisson() - 0.3).abs() < 1e-14);
    assert!(LameParameters::from_young_poisson(1.0, 0.5).is_err());
    assert!(LameParameters::from_young_poisson(-1.0, 0.3).is_err());
}
