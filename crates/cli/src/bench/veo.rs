//! `dreb bench veo`: the virtual-elastic-object solver on the clamped bar of
//! `veo_quasistatic::bar` at a chosen spacing (2.5 mm: the 23 409-point bar
//! of the benchmark): a forward frame solved cold (from P₀) and warm (from
//! the previous load case's equilibrium), one adjoint gradient of one frame
//! (its warm start converged), one learning epoch over 30 frames
//! (`learn` with one Adam step: two loss-gradient passes, from P₀), and
//! Gauss–Newton products over those 30 frames (the first of a step, which
//! factors every frame's Hessian, and a later one). The cases are those of
//! `cargo bench -p veo-quasistatic --bench veo`.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use nalgebra::Vector3;
use serde::Serialize;
use veo_quasistatic::bar::{self, Bar};
use veo_quasistatic::{
    ForwardOptions, ForwardSolver, GradientMethod, LameField, Learner, LearningOptions, Loads,
    Observation, Simulator,
};

/// Options of `dreb bench veo`.
#[derive(Debug, clap::Args)]
pub struct VeoBenchArgs {
    /// Lattice spacing of the bar in metres (0.0025: 23 409 points).
    #[arg(long, default_value_t = 0.01)]
    spacing: f64,
    /// Timed repetitions of each measurement; the fastest is reported.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..))]
    repeats: u32,
    /// Forward solver: `auto` (the two-level solver from
    /// `veo_quasistatic::TWO_LEVEL_MIN_DOFS` free DOFs on), `direct` or
    /// `two_level`.
    #[arg(long, default_value = "auto", value_parser = parse_solver)]
    solver: ForwardSolver,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// A [`ForwardSolver`] by its scene-file name (`forward.solver`).
fn parse_solver(name: &str) -> Result<ForwardSolver, String> {
    use serde::de::IntoDeserializer;
    use serde::de::value::Error;
    serde::Deserialize::deserialize(name.into_deserializer()).map_err(|e: Error| e.to_string())
}

/// One measurement.
#[derive(Debug, Serialize)]
struct Measurement {
    name: &'static str,
    seconds: f64,
    newton_iterations: usize,
}

#[derive(Debug, Serialize)]
struct Report {
    /// Whether the binary was built with optimisations.
    optimized: bool,
    /// The 1-minute load average when the run started.
    load_average: Option<f64>,
    spacing: f64,
    points: usize,
    /// Whether the forward and adjoint solves use the two-level solver.
    two_level: bool,
    threads: usize,
    measurements: Vec<Measurement>,
}

/// Runs the measurements and prints them.
pub fn run(args: &VeoBenchArgs) -> Result<ExitCode> {
    let bar = Bar::with_spacing(args.spacing, 0.2, 1)?;
    let n = bar.len();
    let truth = bar.true_field()?;
    let object = bar.clamped_object(truth.clone())?;
    let options = ForwardOptions {
        solver: args.solver,
        ..ForwardOptions::default()
    };
    let sim = Simulator::try_new(object, options.clone())?;
    let forces = bar
        .load_cases()?
        .iter()
        .map(|c| bar.forces(c))
        .collect::<Result<Vec<_>, _>>()?;
    let loads = |t: usize| Loads {
        forces: &forces[t],
        targets: &[],
    };
    let rest = sim.object().rest_positions().to_vec();
    let mut report = Report {
        optimized: !cfg!(debug_assertions),
        load_average: super::load_average(),
        spacing: args.spacing,
        points: n,
        two_level: sim.uses_two_level(),
        threads: rayon::current_num_threads(),
        measurements: Vec::new(),
    };

    // Every repetition of a forward case gets a new simulator: its pooled
    // workspaces would otherwise carry the factor and first Newton direction
    // of the previous repetition of the same solve into the next.
    let new_simulator = || -> Result<Simulator> {
        let object = bar.clamped_object(truth.clone())?;
        Ok(Simulator::try_new(object, options.clone())?)
    };
    let mut iterations = 0;
    let seconds = fastest(args.repeats, new_simulator, |sim| {
        let mut y = rest.clone();
        iterations = sim.solve(&truth, &loads(0), 0, &mut y)?.iterations;
        Ok(())
    })?;
    report.measurements.push(Measurement {
        name: "forward frame, cold (from P₀)",
        seconds,
        newton_iterations: iterations,
    });
    // Warm: the simulator has just solved load case 0, as in a sweep over
    // the load cases.
    let after_first = || {
        let sim = new_simulator()?;
        let mut y = rest.clone();
        sim.solve(&truth, &loads(0), 0, &mut y)?;
        Ok((sim, y))
    };
    let seconds = fastest(args.repeats, after_first, |(sim, previous)| {
        let mut y = previous.clone();
        iterations = sim.solve(&truth, &loads(1), 1, &mut y)?.iterations;
        Ok(())
    })?;
    report.measurements.push(Measurement {
        name: "forward frame, warm (from the previous load case)",
        seconds,
        newton_iterations: iterations,
    });

    // Observations: the ground truth of every load case, each solved from
    // the previous one's equilibrium.
    let mut y = rest.clone();
    let observed: Vec<Vec<Vector3<f64>>> = (0..forces.len())
        .map(|t| {
            sim.solve(&truth, &loads(t), t, &mut y)?;
            Ok(y.clone())
        })
        .collect::<Result<_>>()?;
    let observation = |t: usize| Observation {
        frame: t,
        observed: &observed[t],
        loads: loads(t),
    };
    let initial = LameField::from_young_poisson(&vec![bar::YOUNG; n], &vec![bar::POISSON; n])?;
    let one = [observation(0)];
    let learner = Learner::try_new(&sim, &one)?;
    learner.loss_gradient(&initial, GradientMethod::Adjoint)?;
    let seconds = fastest(
        args.repeats,
        || Ok(()),
        |()| {
            iterations = learner
                .loss_gradient(&initial, GradientMethod::Adjoint)?
                .newton_iterations;
            Ok(())
        },
    )?;
    report.measurements.push(Measurement {
        name: "adjoint gradient, 1 frame (warm start converged)",
        seconds,
        newton_iterations: iterations,
    });

    let (train, _) = bar::seeded_split(7);
    let training: Vec<Observation<'_>> = train.iter().map(|&t| observation(t)).collect();
    let options = LearningOptions {
        epochs: 1,
        ..LearningOptions::default()
    };
    // A new simulator and learner: every frame starts from P₀ with no factor.
    let seconds = fastest(args.repeats, new_simulator, |sim| {
        let learner = Learner::try_new(sim, &training)?;
        learner.learn(&initial, &options)?;
        Ok(())
    })?;
    report.measurements.push(Measurement {
        name: "learning epoch, 30 frames (2 loss-gradient passes from P₀)",
        seconds,
        newton_iterations: 0,
    });

    // Gauss–Newton products over the training frames at their equilibria:
    // the first after an evaluation linearises (factors) every frame, the
    // others reuse that.
    let learner = Learner::try_new(&sim, &training)?;
    let gradient = learner.loss_gradient(&initial, GradientMethod::Adjoint)?;
    let product = || {
        learner
            .gauss_newton_product(&initial, &gradient.d_mu, &gradient.d_lambda)
            .map(|_| ())
    };
    let seconds = fastest(
        args.repeats,
        || Ok(learner.loss(&initial)?),
        |_| Ok(product()?),
    )?;
    report.measurements.push(Measurement {
        name: "Gauss–Newton product, 30 frames, first of a step",
        seconds,
        newton_iterations: 0,
    });
    let seconds = fastest(args.repeats, || Ok(()), |()| Ok(product()?))?;
    report.measurements.push(Measurement {
        name: "Gauss–Newton product, 30 frames, later ones",
        seconds,
        newton_iterations: 0,
    });

    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report);
    }
    Ok(ExitCode::SUCCESS)
}

/// The fastest of `repeats` timed calls of `f`, each on a state made by an
/// untimed `setup` (no warm-up: a cold solve is one of the cases, and every
/// case is seconds long at the benchmark's sizes).
fn fastest<S>(
    repeats: u32,
    mut setup: impl FnMut() -> Result<S>,
    mut f: impl FnMut(&mut S) -> Result<()>,
) -> Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..repeats {
        let mut state = setup()?;
        let start = Instant::now();
        f(&mut state)?;
        best = best.min(start.elapsed().as_secs_f64());
    }
    Ok(best)
}

fn print_table(report: &Report) {
    if !report.optimized {
        println!("warning: built without optimisations; use `cargo run --release`");
    }
    if let Some(load) = report.load_average {
        println!("load average (1 min): {load:.2}");
    }
    println!(
        "clamped bar, spacing {} mm: {} points, {} threads, {} solver",
        report.spacing * 1e3,
        report.points,
        report.threads,
        if report.two_level {
            "two-level"
        } else {
            "direct"
        }
    );
    println!("{:<62} {:>12} {:>8}", "case", "time [s]", "Newton");
    for m in &report.measurements {
        let iterations = if m.newton_iterations > 0 {
            m.newton_iterations.to_string()
        } else {
            "-".into()
        };
        println!("{:<62} {:>12.3} {:>8}", m.name, m.seconds, iterations);
    }
}
