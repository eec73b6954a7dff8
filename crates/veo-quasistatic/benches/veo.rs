//! Forward solves (cold and warm), the parts of one Newton iteration
//! (Hessian assembly with and without the eigenvalue projection, numeric
//! Cholesky factorisation), one adjoint gradient, one Adam epoch, one
//! L-BFGS iteration, one Gauss–Newton product and one Gauss–Newton step on
//! a clamped bar, the set-up of the synthetic benchmark
//! (`veo_quasistatic::bar`) at a coarse spacing.
//!
//! `VEO_BENCH_SPACING` (mm) sets the spacing: 5 (default, about 3k points)
//! or 2.5 (the full bar, about 23k points).

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use geom_common::assembly::{Assembler, PsdProjection};
use geom_common::linear_solver::SparseCholesky;
use nalgebra::Vector3;
use veo_quasistatic::bar::Bar;
use veo_quasistatic::{
    ForwardOptions, GradientMethod, HessianKind, LameField, Learner, LearningOptions, Loads,
    Observation, Optimizer, Simulator, neo_hookean,
};

struct Setup {
    simulator: Simulator,
    truth: LameField,
    forces: Vec<Vec<Vector3<f64>>>,
    observed: Vec<Vec<Vector3<f64>>>,
}

fn setup(frames: usize) -> Setup {
    let spacing_mm: f64 = std::env::var("VEO_BENCH_SPACING")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5.0);
    let bar = Bar::with_spacing(spacing_mm * 1e-3, 0.2, 1).expect("bar");
    let truth = bar.true_field().expect("field");
    let object = bar.clamped_object(truth.clone()).expect("object");
    let simulator = Simulator::try_new(object, ForwardOptions::default()).expect("simulator");
    let cases = bar.load_cases().expect("load cases");
    let forces: Vec<Vec<Vector3<f64>>> = cases
        .iter()
        .take(frames)
        .map(|c| bar.forces(c).expect("forces"))
        .collect();
    let mut y = simulator.object().rest_positions().to_vec();
    let observed = forces
        .iter()
        .enumerate()
        .map(|(t, f)| {
            simulator
                .solve(
                    &truth,
                    &Loads {
                        forces: f,
                        targets: &[],
                    },
                    t,
                    &mut y,
                )
                .expect("ground truth");
            y.clone()
        })
        .collect();
    Setup {
        simulator,
        truth,
        forces,
        observed,
    }
}

fn benches(c: &mut Criterion) {
    let s = setup(4);
    let sim = &s.simulator;
    let loads = |t: usize| Loads {
        forces: &s.forces[t],
        targets: &[],
    };
    let mut group = c.benchmark_group(format!("bar_{}_points", sim.object().len()));
    group.sample_size(10);
    // Each timed solve gets a new simulator: a reused one would carry the
    // factor and first Newton direction of the previous run of the same
    // solve. The warm solve's simulator has just solved case 0, as in a
    // sweep over the load cases.
    let fresh = || Simulator::try_new(sim.object().clone(), ForwardOptions::default());
    let rest = sim.object().rest_positions().to_vec();
    group.bench_function("forward_cold", |b| {
        b.iter_batched(
            || (fresh().expect("simulator"), rest.clone()),
            |(sim, mut y)| sim.solve(&s.truth, &loads(1), 1, &mut y).expect("solve"),
            BatchSize::LargeInput,
        )
    });
    group.bench_function("forward_warm", |b| {
        b.iter_batched(
            || {
                let sim = fresh().expect("simulator");
                let mut y = rest.clone();
                sim.solve(&s.truth, &loads(0), 0, &mut y).expect("case 0");
                (sim, y)
            },
            |(sim, mut y)| sim.solve(&s.truth, &loads(1), 1, &mut y).expect("solve"),
            BatchSize::LargeInput,
        )
    });
    // The parts of one Newton iteration at the equilibrium of case 0.
    let x = veo_quasistatic::forward::flatten(&s.observed[0]);
    let resolved = sim.resolve_loads(&loads(0), 0).expect("loads");
    let mut assembler = Assembler::new(sim.pattern().clone());
    let mut values = sim.pattern().new_values();
    for (name, kind) in [
        ("hessian_exact", HessianKind::Exact),
        (
            "hessian_projected",
            HessianKind::Projected {
                floor: sim.options().projection_floor,
            },
        ),
    ] {
        let energy = sim.energy(&s.truth, &resolved, kind);
        group.bench_function(name, |b| {
            b.iter(|| assembler.hessian_into(&energy, &x, PsdProjection::None, &mut values))
        });
    }
    // The 9×9 projection alone, over the deformation gradients of every
    // stencil at that equilibrium: numerical eigen-decomposition vs closed
    // form.
    let gradients: Vec<_> = (0..sim.object().len())
        .map(|i| {
            sim.object()
                .stencils()
                .deformation_gradient(i, &s.observed[0])
        })
        .collect();
    let floor = sim.options().projection_floor;
    group.bench_function("projection_numerical_all_stencils", |b| {
        b.iter(|| {
            gradients.iter().enumerate().fold(0.0, |acc, (i, f)| {
                let lame = s.truth.get(i);
                let mut h = neo_hookean::stiffness(f, lame);
                neo_hookean::project_eigenvalues(&mut h, floor * lame.mu);
                acc + h[(0, 0)]
            })
        })
    });
    group.bench_function("projection_closed_form_all_stencils", |b| {
        b.iter(|| {
            gradients.iter().enumerate().fold(0.0, |acc, (i, f)| {
                let lame = s.truth.get(i);
                acc + neo_hookean::projected_stiffness(f, lame, floor * lame.mu)[(0, 0)]
            })
        })
    });
    let mut cholesky = SparseCholesky::from_pattern(sim.pattern()).expect("symbolic");
    group.bench_function("cholesky_numeric", |b| {
        b.iter(|| cholesky.factor(&values).expect("factor"))
    });
    let observations: Vec<Observation<'_>> = (0..s.forces.len())
        .map(|t| Observation {
            frame: t,
            observed: &s.observed[t],
            loads: loads(t),
        })
        .collect();
    let start = LameField::homogeneous(sim.object().len(), s.truth.get(0)).expect("start");
    let one = Learner::try_new(sim, &observations[..1]).expect("learner");
    group.bench_function("adjoint_gradient_1_frame", |b| {
        b.iter(|| {
            one.loss_gradient(&start, GradientMethod::Adjoint)
                .expect("gradient")
        })
    });
    let all = Learner::try_new(sim, &observations).expect("learner");
    // A Gauss–Newton product with the frames' factors already made (the
    // first product after an evaluation makes them), as in all but one of a
    // step's.
    let gradient = all
        .loss_gradient(&start, GradientMethod::Adjoint)
        .expect("gradient");
    all.gauss_newton_product(&start, &gradient.d_mu, &gradient.d_lambda)
        .expect("product");
    group.bench_function("gauss_newton_product_4_frames", |b| {
        b.iter(|| {
            all.gauss_newton_product(&start, &gradient.d_mu, &gradient.d_lambda)
                .expect("product")
        })
    });
    // One epoch of each optimiser: an Adam step, an L-BFGS iteration, a
    // Gauss–Newton step.
    for (name, optimizer) in [
        ("epoch_4_frames", Optimizer::Adam),
        ("lbfgs_iteration_4_frames", Optimizer::lbfgs()),
        ("gauss_newton_step_4_frames", Optimizer::gauss_newton()),
    ] {
        let options = LearningOptions {
            epochs: 1,
            optimizer,
            ..LearningOptions::default()
        };
        group.bench_function(name, |b| {
            b.iter(|| all.learn(&start, &options).expect("epoch"))
        });
    }
    group.finish();
}

criterion_group!(veo, benches);
criterion_main!(veo);
