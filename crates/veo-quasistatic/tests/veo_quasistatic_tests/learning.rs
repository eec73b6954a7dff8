//! Loss gradients (adjoint vs finite differences, unrolled vs adjoint) and
//! recovery of known Lamé fields from synthetic observations.

use geom_common::testing::random_direction;
use nalgebra::Vector3;
use veo_quasistatic::{
    ForwardOptions, GradientMethod, Grouping, LameField, Learner, LearningOptions, Loads,
    Simulator, WORKSPACE_LANES,
};

use super::{clamped_block, end_forces, observations, tight};

/// Loads of three frames: bending down, bending and pulling, bending sideways.
fn frame_forces(sim: &Simulator) -> Vec<Vec<Vector3<f64>>> {
    let n = sim.object().len();
    let mut sideways = end_forces(sim, 0.0, 0.0);
    let rest = sim.object().rest_positions();
    for (f, p) in sideways.iter_mut().zip(rest) {
        if p.x > 2.5 && p.x < 4.5 {
            *f = Vector3::new(0.0, 0.02, 0.0);
        }
    }
    assert_eq!(sideways.len(), n);
    vec![
        end_forces(sim, 0.0, -0.02),
        end_forces(sim, 0.05, -0.01),
        sideways,
    ]
}

/// Equilibria of `truth` under the frame loads, as observations.
fn observe(
    sim: &Simulator,
    truth: &LameField,
    forces: &[Vec<Vector3<f64>>],
) -> Vec<Vec<Vector3<f64>>> {
    forces
        .iter()
        .enumerate()
        .map(|(t, f)| {
            let mut y = sim.object().rest_positions().to_vec();
            sim.solve(
                truth,
                &Loads {
                    forces: f,
                    targets: &[],
                },
                t,
                &mut y,
            )
            .unwrap();
            y
        })
        .collect()
}

fn field(n: usize, f: impl Fn(usize) -> (f64, f64)) -> LameField {
    let (mu, lambda) = (0..n).map(f).unzip();
    LameField::try_new(mu, lambda).unwrap()
}

#[test]
fn adjoint_gradient_matches_finite_differences_of_the_loss() {
    // Forward solves far tighter than the default, so that their error,
    // divided by 2h, stays below 1e-6 of the loss derivative.
    let options = veo_quasistatic::ForwardOptions {
        relative_tolerance: 1e-13,
        absolute_tolerance: 1e-15,
        ..tight()
    };
    let sim = Simulator::try_new(clamped_block(6, 3, 3, 11), options).unwrap();
    let n = sim.object().len();
    let forces = frame_forces(&sim);
    let truth = field(n, |i| (0.8 + 0.01 * i as f64, 1.2));
    let observed = observe(&sim, &truth, &forces);
    let learner = Learner::try_new(&sim, &observations(&forces, &observed)).unwrap();
    let lame = field(n, |i| (1.0, 1.0 + 0.005 * i as f64));
    let gradient = learner
        .loss_gradient(&lame, GradientMethod::Adjoint)
        .unwrap();
    assert_eq!(gradient.projected_adjoints, 0);
    let d = random_direction(2 * n, 3, None);
    let analytic: f64 = (0..n)
        .map(|i| gradient.d_mu[i] * d[2 * i] + gradient.d_lambda[i] * d[2 * i + 1])
        .sum();
    let at = |s: f64| {
        let shifted = field(n, |i| {
            (
                lame.mu()[i] + s * d[2 * i],
                lame.lambda()[i] + s * d[2 * i + 1],
            )
        });
        learner.loss(&shifted).unwrap()
    };
    let h = 1e-3;
    let fd = (at(h) - at(-h)) / (2.0 * h);
    let relative = (fd - analytic).abs() / analytic.abs();
    assert!(analytic.abs() > 1e-8, "vacuous: {analytic}");
    // Required accuracy of the adjoint: 1e-4 relative. The O(h²) central
    // difference error is ~1e-6 relative at h = 1e-3.
    assert!(
        relative < 1e-4,
        "fd {fd} vs adjoint {analytic} (relative {relative:e})"
    );
}

#[test]
fn unrolled_gradient_is_a_descent_direction_close_to_the_adjoint() {
    let sim = Simulator::try_new(clamped_block(6, 3, 3, 12), tight()).unwrap();
    let n = sim.object().len();
    let forces = frame_forces(&sim);
    let truth = field(n, |i| (if i < n / 2 { 1.0 } else { 0.5 }, 1.0));
    let observed = observe(&sim, &truth, &forces);
    let learner = Learner::try_new(&sim, &observations(&forces, &observed)).unwrap();
    let lame = field(n, |_| (0.8, 0.9));
    let adjoint = learner
        .loss_gradient(&lame, GradientMethod::Adjoint)
        .unwrap();
    let unrolled = learner
        .loss_gradient(&lame, GradientMethod::Unrolled)
        .unwrap();
    assert!((adjoint.loss - unrolled.loss).abs() < 1e-9 * adjoint.loss);
    let flat = |g: &veo_quasistatic::LossGradient| -> Vec<f64> {
        g.d_mu.iter().chain(&g.d_lambda).copied().collect()
    };
    let (a, u) = (flat(&adjoint), flat(&unrolled));
    let dot: f64 = a.iter().zip(&u).map(|(x, y)| x * y).sum();
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let cosine = dot / (norm(&a) * norm(&u));
    // An approximation (higher-order terms dropped): it must point the
    // same way as the exact gradient, not equal it.
    assert!(cosine > 0.8, "cosine {cosine}");
}

#[test]
fn learning_recovers_a_two_material_field() {
    let sim = Simulator::try_new(clamped_block(8, 3, 3, 13), tight()).unwrap();
    let n = sim.object().len();
    let rest = sim.object().rest_positions();
    let labels: Vec<usize> = rest.iter().map(|p| usize::from(p.x > 3.5)).collect();
    // Both materials with ν = 0.3, the initial guess too: the loads pin E
    // down sharply but ν only weakly (a long, shallow valley in
    // (log μ, log λ) that Adam follows slowly), and a test must stay short.
    let lame_of =
        |young: f64| veo_quasistatic::LameParameters::from_young_poisson(young, 0.3).unwrap();
    let truth_of = |label: usize| {
        let p = lame_of(if label == 0 { 2.6 } else { 0.8 });
        (p.mu, p.lambda)
    };
    let truth = field(n, |i| truth_of(labels[i]));
    let forces = frame_forces(&sim);
    let observed = observe(&sim, &truth, &forces);
    let learner = Learner::try_new(&sim, &observations(&forces, &observed)).unwrap();
    let initial = field(n, |_| (lame_of(1.3).mu, lame_of(1.3).lambda));
    let options = LearningOptions {
        epochs: 250,
        learning_rate: 0.05,
        learning_rate_decay: 0.99,
        beta2: 0.99,
        grouping: Grouping::Labels(labels.clone()),
        loss_tolerance: 1e-12,
        ..LearningOptions::default()
    };
    let report = learner.learn(&initial, &options).unwrap();
    let first = report.loss_history[0];
    let last = *report.loss_history.last().unwrap();
    assert!(last < 1e-4 * first, "loss {first} -> {last}");
    for i in [0, n - 1] {
        let (mu, lambda) = truth_of(labels[i]);
        let truth = veo_quasistatic::LameParameters { mu, lambda };
        let got = report.lame.get(i);
        // 2 % on E, 10 % on ν.
        assert!(
            (got.young() - truth.young()).abs() < 2e-2 * truth.young(),
            "E at {i}: {got:?} vs {truth:?}"
        );
        assert!(
            (got.poisson() - truth.poisson()).abs() < 0.1 * truth.poisson(),
            "ν at {i}: {got:?} vs {truth:?}"
        );
    }
}

#[test]
fn homogeneous_fit_matches_homogeneous_truth() {
    let sim = Simulator::try_new(clamped_block(6, 3, 3, 14), tight()).unwrap();
    let n = sim.object().len();
    let truth_lame = veo_quasistatic::LameParameters::from_young_poisson(1.9, 0.3).unwrap();
    let truth = field(n, |_| (truth_lame.mu, truth_lame.lambda));
    let forces = frame_forces(&sim);
    let observed = observe(&sim, &truth, &forces);
    let learner = Learner::try_new(&sim, &observations(&forces, &observed)).unwrap();
    let options = LearningOptions {
        epochs: 250,
        learning_rate: 0.05,
        learning_rate_decay: 0.99,
        beta2: 0.99,
        grouping: Grouping::Homogeneous,
        loss_tolerance: 1e-12,
        ..LearningOptions::default()
    };
    let start = veo_quasistatic::LameParameters::from_young_poisson(1.0, 0.3).unwrap();
    let report = learner
        .learn(&field(n, |_| (start.mu, start.lambda)), &options)
        .unwrap();
    let got = report.lame.get(0);
    let truth = truth_lame;
    // E to 1 %, ν (weakly constrained, see the two-material test) to 5 %.
    assert!(
        (got.young() - truth.young()).abs() < 1e-2 * truth.young(),
        "{got:?}"
    );
    assert!(
        (got.poisson() - truth.poisson()).abs() < 5e-2 * truth.poisson(),
        "{got:?}"
    );
    assert!(report.lame.mu().iter().all(|&m| m == got.mu));
}

/// Learns the two-material field of the clamped block with `optimizer`
/// (the Poisson ratios differ between the groups and from the start, so
/// the optimiser has to follow the shallow ν valley too) and checks that it
/// is recovered: the loss falls by 10⁸, monotonically (every accepted step
/// decreases it), μ to 0.1 % and λ, the weakly observed one, to 1 %.
fn recover_two_materials(optimizer: veo_quasistatic::Optimizer) -> veo_quasistatic::LearningReport {
    let sim = Simulator::try_new(clamped_block(8, 3, 3, 13), tight()).unwrap();
    let n = sim.object().len();
    let rest = sim.object().rest_positions();
    let labels: Vec<usize> = rest.iter().map(|p| usize::from(p.x > 3.5)).collect();
    let truth_of = |label: usize| {
        let p = if label == 0 {
            veo_quasistatic::LameParameters::from_young_poisson(2.6, 0.3).unwrap()
        } else {
            veo_quasistatic::LameParameters::from_young_poisson(0.8, 0.4).unwrap()
        };
        (p.mu, p.lambda)
    };
    let truth = field(n, |i| truth_of(labels[i]));
    let forces = frame_forces(&sim);
    let observed = observe(&sim, &truth, &forces);
    let learner = Learner::try_new(&sim, &observations(&forces, &observed)).unwrap();
    let start = veo_quasistatic::LameParameters::from_young_poisson(1.3, 0.25).unwrap();
    let options = LearningOptions {
        epochs: 60,
        grouping: Grouping::Labels(labels.clone()),
        loss_tolerance: 1e-14,
        optimizer,
        ..LearningOptions::default()
    };
    let report = learner
        .learn(&field(n, |_| (start.mu, start.lambda)), &options)
        .unwrap();
    let first = report.loss_history[0];
    let last = *report.loss_history.last().unwrap();
    assert!(last < 1e-8 * first, "loss {first} -> {last}");
    assert!(report.loss_history.windows(2).all(|w| w[1] < w[0]));
    for i in [0, n - 1] {
        let (mu, lambda) = truth_of(labels[i]);
        let got = report.lame.get(i);
        assert!((got.mu - mu).abs() < 1e-3 * mu, "μ at {i}: {got:?}");
        assert!(
            (got.lambda - lambda).abs() < 1e-2 * lambda,
            "λ at {i}: {got:?}"
        );
    }
    report
}

#[test]
fn lbfgs_recovers_a_two_material_field_in_few_iterations() {
    let report = recover_two_materials(veo_quasistatic::Optimizer::lbfgs());
    // Stopped on the loss tolerance (34 iterations when written), well
    // within the budget; the Adam test above needs 250 epochs with ν fixed.
    assert!(report.epochs < 60, "{} iterations", report.epochs);
}

#[test]
fn gauss_newton_product_is_the_loss_hessian_where_the_residuals_vanish() {
    // Tight solves, as for the adjoint check: the differences of gradients
    // divide the forward error by 2h.
    let options = veo_quasistatic::ForwardOptions {
        relative_tolerance: 1e-13,
        absolute_tolerance: 1e-15,
        ..tight()
    };
    let sim = Simulator::try_new(clamped_block(6, 3, 3, 19), options).unwrap();
    let n = sim.object().len();
    let forces = frame_forces(&sim);
    let truth = field(n, |i| (0.8 + 0.01 * i as f64, 1.2 - 0.004 * i as f64));
    let observed = observe(&sim, &truth, &forces);
    let learner = Learner::try_new(&sim, &observations(&forces, &observed)).unwrap();
    let d = random_direction(2 * n, 5, None);
    let (d_mu, d_lambda): (Vec<f64>, Vec<f64>) = (0..n).map(|i| (d[2 * i], d[2 * i + 1])).unzip();
    // At the truth every residual is zero, so 2 Σ JᵀJ is the whole Hessian.
    learner
        .loss_gradient(&truth, GradientMethod::Adjoint)
        .unwrap();
    let (g_mu, g_lambda) = learner
        .gauss_newton_product(&truth, &d_mu, &d_lambda)
        .unwrap();
    let gradient_at = |s: f64| {
        let shifted = field(n, |i| {
            (
                truth.mu()[i] + s * d_mu[i],
                truth.lambda()[i] + s * d_lambda[i],
            )
        });
        let g = learner
            .loss_gradient(&shifted, GradientMethod::Adjoint)
            .unwrap();
        [g.d_mu, g.d_lambda].concat()
    };
    let h = 1e-4;
    let (plus, minus) = (gradient_at(h), gradient_at(-h));
    let fd: Vec<f64> = plus
        .iter()
        .zip(&minus)
        .map(|(p, m)| (p - m) / (2.0 * h))
        .collect();
    let analytic = [g_mu, g_lambda].concat();
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let diff: Vec<f64> = fd.iter().zip(&analytic).map(|(a, b)| a - b).collect();
    assert!(norm(&analytic) > 1e-6, "vacuous: {}", norm(&analytic));
    // 1e-4 relative: the O(h²) difference error and the forward tolerance
    // are far below it (2·10⁻⁷ measured).
    assert!(
        norm(&diff) < 1e-4 * norm(&analytic),
        "relative {:e}",
        norm(&diff) / norm(&analytic)
    );
}

#[test]
fn gauss_newton_product_is_symmetric_and_positive_semidefinite() {
    let sim = Simulator::try_new(clamped_block(6, 3, 3, 20), tight()).unwrap();
    let n = sim.object().len();
    let forces = frame_forces(&sim);
    let truth = field(n, |i| (if i < n / 2 { 1.0 } else { 0.5 }, 1.0));
    let observed = observe(&sim, &truth, &forces);
    let learner = Learner::try_new(&sim, &observations(&forces, &observed)).unwrap();
    // Away from the truth: the residuals do not vanish, the loss Hessian is
    // not 2 Σ JᵀJ, but the product still is a Gram matrix.
    let lame = field(n, |_| (0.8, 0.9));
    learner
        .loss_gradient(&lame, GradientMethod::Adjoint)
        .unwrap();
    let split =
        |d: Vec<f64>| -> (Vec<f64>, Vec<f64>) { (0..n).map(|i| (d[2 * i], d[2 * i + 1])).unzip() };
    let (u_mu, u_lambda) = split(random_direction(2 * n, 6, None));
    let (v_mu, v_lambda) = split(random_direction(2 * n, 7, None));
    let (gu_mu, gu_lambda) = learner
        .gauss_newton_product(&lame, &u_mu, &u_lambda)
        .unwrap();
    let (gv_mu, gv_lambda) = learner
        .gauss_newton_product(&lame, &v_mu, &v_lambda)
        .unwrap();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let u_gv = dot(&u_mu, &gv_mu) + dot(&u_lambda, &gv_lambda);
    let v_gu = dot(&v_mu, &gu_mu) + dot(&v_lambda, &gu_lambda);
    let u_gu = dot(&u_mu, &gu_mu) + dot(&u_lambda, &gu_lambda);
    let v_gv = dot(&v_mu, &gv_mu) + dot(&v_lambda, &gv_lambda);
    assert!(u_gu > 0.0 && v_gv > 0.0, "{u_gu} {v_gv}");
    // Symmetric to the accuracy of the solves (direct factorisations here).
    assert!(
        (u_gv - v_gu).abs() < 1e-10 * (u_gu * v_gv).sqrt(),
        "{u_gv} vs {v_gu}"
    );
    match learner.gauss_newton_product(&lame, &u_mu[1..], &u_lambda) {
        Err(veo_quasistatic::VeoError::FieldLength { name, .. }) => assert_eq!(name, "d_mu"),
        other => panic!("expected FieldLength, got {other:?}"),
    }
}

#[test]
fn gauss_newton_recovers_a_two_material_field_in_fewer_iterations_than_lbfgs() {
    // The problem of the L-BFGS test above, which L-BFGS solves in 34
    // iterations.
    let report = recover_two_materials(veo_quasistatic::Optimizer::gauss_newton());
    // 11 iterations when written.
    assert!(report.epochs < 15, "{} iterations", report.epochs);
}

#[test]
fn optimizer_options_are_validated() {
    let sim = Simulator::try_new(clamped_block(4, 3, 3, 15), tight()).unwrap();
    let n = sim.object().len();
    let forces = frame_forces(&sim);
    let observed = observe(&sim, &field(n, |_| (1.0, 1.0)), &forces);
    let learner = Learner::try_new(&sim, &observations(&forces, &observed)).unwrap();
    for (optimizer, name) in [
        (
            veo_quasistatic::Optimizer::Lbfgs {
                memory: 0,
                max_step: 0.5,
            },
            "memory",
        ),
        (
            veo_quasistatic::Optimizer::Lbfgs {
                memory: 5,
                max_step: f64::NAN,
            },
            "max_step",
        ),
        (
            veo_quasistatic::Optimizer::GaussNewton {
                max_products: 0,
                tolerance: 0.1,
                max_step: 0.5,
            },
            "max_products",
        ),
        (
            veo_quasistatic::Optimizer::GaussNewton {
                max_products: 10,
                tolerance: 1.0,
                max_step: 0.5,
            },
            "tolerance",
        ),
        (
            veo_quasistatic::Optimizer::GaussNewton {
                max_products: 10,
                tolerance: 0.1,
                max_step: -1.0,
            },
            "max_step",
        ),
    ] {
        let options = LearningOptions {
            optimizer,
            ..LearningOptions::default()
        };
        match learner.learn(&field(n, |_| (1.0, 1.0)), &options) {
            Err(veo_quasistatic::VeoError::InvalidParameter { name: got, .. }) => {
                assert_eq!(got, name)
            }
            other => panic!("expected InvalidParameter {name}, got {other:?}"),
        }
    }
}

#[test]
fn adjoint_gradient_at_the_default_tolerance_matches_a_tight_solve() {
    // The learning runs solve frames to the default 1e-7 relative gradient;
    // their adjoint gradient must agree with the one of tight solves.
    let tight_options = veo_quasistatic::ForwardOptions {
        relative_tolerance: 1e-13,
        absolute_tolerance: 1e-15,
        ..tight()
    };
    let mut gradients = Vec::new();
    for options in [tight_options, veo_quasistatic::ForwardOptions::default()] {
        let sim = Simulator::try_new(clamped_block(6, 3, 3, 16), options).unwrap();
        let n = sim.object().len();
        let forces = frame_forces(&sim);
        let observed = observe(&sim, &field(n, |i| (0.8 + 0.01 * i as f64, 1.2)), &forces);
        let learner = Learner::try_new(&sim, &observations(&forces, &observed)).unwrap();
        let g = learner
            .loss_gradient(&field(n, |_| (1.0, 1.1)), GradientMethod::Adjoint)
            .unwrap();
        gradients.push((g.loss, [g.d_mu, g.d_lambda].concat()));
    }
    let (tight_loss, tight) = &gradients[0];
    let (loss, loose) = &gradients[1];
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let diff: Vec<f64> = tight.iter().zip(loose).map(|(a, b)| a - b).collect();
    // Gradient error O(tolerance × condition): 1e-4 relative leaves a wide
    // margin for L-BFGS, whose curvature pairs need a few correct digits.
    assert!(
        norm(&diff) < 1e-4 * norm(tight),
        "{:e}",
        norm(&diff) / norm(tight)
    );
    assert!((loss - tight_loss).abs() < 1e-6 * tight_loss);
}

/// Per frame, one vector per point.
type Frames = Vec<Vec<Vector3<f64>>>;

/// A small block with a homogeneous truth E = 1.9, ν = 0.3: the simulator,
/// the frame forces and the observed equilibria.
fn small_homogeneous_problem(seed: u64) -> (Simulator, Frames, Frames) {
    let sim = Simulator::try_new(clamped_block(4, 3, 3, seed), tight()).unwrap();
    let n = sim.object().len();
    let truth = veo_quasistatic::LameParameters::from_young_poisson(1.9, 0.3).unwrap();
    let forces = frame_forces(&sim);
    let observed = observe(&sim, &field(n, |_| (truth.mu, truth.lambda)), &forces);
    (sim, forces, observed)
}

#[test]
fn epoch_observer_sees_every_epoch_with_falling_loss() {
    let (sim, forces, observed) = small_homogeneous_problem(17);
    let n = sim.object().len();
    let learner = Learner::try_new(&sim, &observations(&forces, &observed)).unwrap();
    let start = veo_quasistatic::LameParameters::from_young_poisson(1.0, 0.3).unwrap();
    let options = LearningOptions {
        epochs: 6,
        grouping: Grouping::Homogeneous,
        optimizer: veo_quasistatic::Optimizer::lbfgs(),
        ..LearningOptions::default()
    };
    let mut seen = Vec::new();
    let report = learner
        .learn_with(&field(n, |_| (start.mu, start.lambda)), &options, |s| {
            seen.push((s.epoch, s.loss, s.lame.get(0)));
            std::ops::ControlFlow::Continue(())
        })
        .unwrap();
    assert!(!report.stopped_early);
    assert_eq!(report.epochs, 6);
    let epochs: Vec<usize> = seen.iter().map(|s| s.0).collect();
    assert_eq!(epochs, (0..=report.epochs).collect::<Vec<_>>());
    let losses: Vec<f64> = seen.iter().map(|s| s.1).collect();
    assert_eq!(losses, report.loss_history);
    // Every accepted L-BFGS step lowers the loss.
    assert!(losses.windows(2).all(|w| w[1] < w[0]), "{losses:?}");
    assert!(losses[6] < 1e-2 * losses[0], "{losses:?}");
    assert_eq!(seen[6].2, report.lame.get(0));
}

#[test]
fn epoch_observer_stops_the_run_after_k_epochs() {
    let (sim, forces, observed) = small_homogeneous_problem(18);
    let n = sim.object().len();
    let learner = Learner::try_new(&sim, &observations(&forces, &observed)).unwrap();
    let start = veo_quasistatic::LameParameters::from_young_poisson(1.0, 0.3).unwrap();
    let options = LearningOptions {
        epochs: 50,
        grouping: Grouping::Homogeneous,
        ..LearningOptions::default()
    };
    let k = 3;
    let mut seen = Vec::new();
    let report = learner
        .learn_with(&field(n, |_| (start.mu, start.lambda)), &options, |s| {
            seen.push((s.loss, s.lame.clone()));
            if s.epoch == k {
                std::ops::ControlFlow::Break(())
            } else {
                std::ops::ControlFlow::Continue(())
            }
        })
        .unwrap();
    assert!(report.stopped_early);
    assert_eq!(report.epochs, k);
    // The initial loss and one per epoch done.
    assert_eq!(report.loss_history.len(), k + 1);
    assert_eq!(seen.len(), k + 1);
    let (last_loss, last_field) = seen.last().unwrap();
    assert_eq!(*last_loss, *report.loss_history.last().unwrap());
    assert_eq!(*last_field, report.lame);
    assert!(
        report.lame.get(0).young() > start.young(),
        "moved towards the truth"
    );
}

#[test]
fn learning_passes_and_gauss_newton_products_do_not_depend_on_the_thread_count() {
    // Large enough that Newton reuses its factor (checked below), and more
    // frames than workspace lanes, so that lanes carry factors and first
    // directions from frame to frame as well as from pass to pass.
    let sim = Simulator::try_new(clamped_block(12, 4, 4, 21), ForwardOptions::default()).unwrap();
    let n = sim.object().len();
    let frames = WORKSPACE_LANES + 3;
    let forces: Vec<Vec<Vector3<f64>>> = (0..frames)
        .map(|k| end_forces(&sim, 0.01 * k as f64, -0.01 - 0.004 * k as f64))
        .collect();
    let truth = field(n, |i| (0.8 + 0.002 * i as f64, 1.2));
    let observed = observe(&sim, &truth, &forces);
    let mut y = sim.object().rest_positions().to_vec();
    let reports: Vec<_> = (0..2)
        .map(|t| {
            let loads = Loads {
                forces: &forces[t],
                targets: &[],
            };
            sim.solve(&truth, &loads, t, &mut y).unwrap()
        })
        .collect();
    assert!(reports[1].cg_iterations > 0, "{reports:?}");

    let pass = |threads: usize| {
        geom_common::testing::with_threads(threads, || {
            let learner = Learner::try_new(&sim, &observations(&forces, &observed)).unwrap();
            let mut out = Vec::new();
            for scale in [1.0, 1.1, 0.9] {
                let lame = field(n, |i| (scale, scale + 0.001 * i as f64));
                let g = learner
                    .loss_gradient(&lame, GradientMethod::Adjoint)
                    .unwrap();
                out.push(g.loss);
                out.extend(g.d_mu.iter().chain(&g.d_lambda));
                // Twice: the second product reuses the frames' factors.
                for _ in 0..2 {
                    let (p_mu, p_lambda) = learner
                        .gauss_newton_product(&lame, &g.d_mu, &g.d_lambda)
                        .unwrap();
                    out.extend(p_mu.iter().chain(&p_lambda));
                }
                out.push(learner.loss(&lame).unwrap());
            }
            out
        })
    };
    let one = pass(1);
    // Bitwise: frames never change workspace, and sums run in frame order.
    assert_eq!(one, pass(2));
    assert_eq!(one, pass(3));
}
