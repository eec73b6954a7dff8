//! The synthetic bar benchmark of `docs/veo.md`: ground truth by forward
//! solves of the banded bar, then a homogeneous fit and a per-point fit of
//! the Lamé field on the training frames, evaluated on the test frames with
//! the distances of thesis Table 4.1.
//!
//! `cargo run --release -p veo-quasistatic --example bar -- SPACING_MM EPOCHS NOISE_MM [flags]`
//! (defaults 5, 60, 0). Flags:
//! - `--optimizer adam|lbfgs|gauss-newton` (default adam) for both fits;
//! - `--products N`, `--forcing η`: Gauss–Newton's products per step and
//!   forcing term (defaults 60 and 10⁻³);
//! - `--split seeded|nozzle`: the seeded 30/10 split (seed 7, default) or
//!   train on nozzle x < 140 mm and test on the rest;
//! - `--fine`: observations from the bar at half the spacing (another
//!   jitter seed), carried to this cloud by nearest rest points (variant c);
//! - `--smoothness β`: weight of the neighbourhood smoothness term (default 0);
//! - `--homogeneous-epochs N` (default 30);
//! - `--grouping points|layers`: one (μ, λ) per point (default) or per
//!   lattice layer x = const (a segmentation prior: the bands are layers);
//! - `--poisson-start ν`: start the per-point fit from the homogeneous fit's
//!   Young's modulus with Poisson's ratio ν instead of the fit's own;
//! - `--report-every K`: print the loss and Table 4.1's test average of the
//!   per-point fit every K epochs while it runs (default 0: never).

use std::io::Write;
use std::ops::ControlFlow;
use std::time::Instant;

use nalgebra::Vector3;
use veo_quasistatic::bar::{self, Bar};
use veo_quasistatic::metrics::table_4_1;
use veo_quasistatic::{
    ForwardOptions, Grouping, LameField, Learner, LearningOptions, Loads, Observation, Optimizer,
    Simulator,
};

struct Args {
    spacing: f64,
    epochs: usize,
    noise: f64,
    optimizer: Optimizer,
    nozzle_split: bool,
    fine: bool,
    smoothness: f64,
    homogeneous_epochs: usize,
    poisson_start: Option<f64>,
    layers: bool,
    report_every: usize,
}

fn parse_args() -> Result<Args, Box<dyn std::error::Error>> {
    let mut positional = Vec::new();
    let mut args = Args {
        spacing: 5e-3,
        epochs: 60,
        noise: 0.0,
        optimizer: Optimizer::Adam,
        nozzle_split: false,
        fine: false,
        smoothness: 0.0,
        homogeneous_epochs: 30,
        poisson_start: None,
        layers: false,
        report_every: 0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = || it.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--optimizer" => {
                args.optimizer = match value()?.as_str() {
                    "adam" => Optimizer::Adam,
                    "lbfgs" => Optimizer::lbfgs(),
                    "gauss-newton" => Optimizer::gauss_newton(),
                    other => return Err(format!("unknown optimizer {other}").into()),
                }
            }
            "--products" | "--forcing" => {
                let Optimizer::GaussNewton {
                    max_products,
                    tolerance,
                    ..
                } = &mut args.optimizer
                else {
                    return Err(format!("{a} needs --optimizer gauss-newton first").into());
                };
                if a == "--products" {
                    *max_products = value()?.parse()?;
                } else {
                    *tolerance = value()?.parse()?;
                }
            }
            "--split" => {
                args.nozzle_split = match value()?.as_str() {
                    "seeded" => false,
                    "nozzle" => true,
                    other => return Err(format!("unknown split {other}").into()),
                }
            }
            "--fine" => args.fine = true,
            "--smoothness" => args.smoothness = value()?.parse()?,
            "--homogeneous-epochs" => args.homogeneous_epochs = value()?.parse()?,
            "--grouping" => {
                args.layers = match value()?.as_str() {
                    "points" => false,
                    "layers" => true,
                    other => return Err(format!("unknown grouping {other}").into()),
                }
            }
            "--poisson-start" => args.poisson_start = Some(value()?.parse()?),
            "--report-every" => args.report_every = value()?.parse()?,
            _ => positional.push(a.parse::<f64>()?),
        }
    }
    if let Some(&h) = positional.first() {
        args.spacing = h * 1e-3;
    }
    if let Some(&e) = positional.get(1) {
        args.epochs = e as usize;
    }
    if let Some(&s) = positional.get(2) {
        args.noise = s * 1e-3;
    }
    Ok(args)
}

/// Equilibria of the 40 load cases under the bar's true field, warm-started
/// from case to case; returns the bar's rest positions and the equilibria.
fn ground_truth(bar: &Bar) -> Result<Vec<Vec<Vector3<f64>>>, Box<dyn std::error::Error>> {
    let n = bar.len();
    let truth = bar.true_field()?;
    let object = bar.clamped_object(truth.clone())?;
    let simulator = Simulator::try_new(object, ForwardOptions::default())?;
    let start = Instant::now();
    let mut observed = Vec::with_capacity(bar::NUM_LOAD_CASES);
    let mut y = simulator.object().rest_positions().to_vec();
    let mut iterations = 0;
    for (t, case) in bar.load_cases()?.iter().enumerate() {
        let f = bar.forces(case)?;
        let r = simulator.solve(
            &truth,
            &Loads {
                forces: &f,
                targets: &[],
            },
            t,
            &mut y,
        )?;
        iterations += r.iterations;
        observed.push(y.clone());
    }
    println!(
        "ground truth on {n} points: 40 frames, {iterations} Newton iterations, {:.1} s",
        start.elapsed().as_secs_f64()
    );
    Ok(observed)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = parse_args()?;
    let (spacing, epochs, noise) = (args.spacing, args.epochs, args.noise);

    let bar = Bar::with_spacing(spacing, 0.2, 1)?;
    let n = bar.len();
    let truth = bar.true_field()?;
    let object = bar.clamped_object(truth.clone())?;
    let simulator = Simulator::try_new(object, ForwardOptions::default())?;
    let cases = bar.load_cases()?;
    let forces: Vec<Vec<Vector3<f64>>> = cases
        .iter()
        .map(|c| bar.forces(c))
        .collect::<Result<_, _>>()?;

    let observed = if args.fine {
        let fine = Bar::with_spacing(spacing / 2.0, 0.2, 2)?;
        ground_truth(&fine)?
            .iter()
            .map(|y| bar::transfer_displacements(&fine.positions, y, &bar.positions))
            .collect::<Result<Vec<_>, _>>()?
    } else {
        ground_truth(&bar)?
    };
    let peak = observed
        .iter()
        .map(|y| {
            y.iter()
                .zip(&bar.positions)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    println!("points {n}, largest displacement {:.1} mm", peak * 1e3);
    let clean = observed.clone();
    let observed: Vec<Vec<Vector3<f64>>> = if noise > 0.0 {
        observed
            .iter()
            .enumerate()
            .map(|(t, y)| bar::add_noise(y, noise, 100 + t as u64))
            .collect::<Result<_, _>>()?
    } else {
        observed
    };

    let (train, test) = if args.nozzle_split {
        bar::nozzle_split(&cases)
    } else {
        bar::seeded_split(7)
    };
    println!("train {train:?}\ntest {test:?}");
    let observation = |t: usize| Observation {
        frame: t,
        observed: &observed[t],
        loads: Loads {
            forces: &forces[t],
            targets: &[],
        },
    };
    let training: Vec<Observation<'_>> = train.iter().map(|&t| observation(t)).collect();
    let learner = Learner::try_new(&simulator, &training)?;
    let surface: Vec<usize> = (0..n).filter(|&i| bar.surface[i]).collect();
    // Table 4.1 against the observations, and (noisy variant) against the
    // noise-free ones as well.
    let evaluate = |lame: &LameField| -> Result<veo_quasistatic::metrics::Table41, Box<dyn std::error::Error>> {
        let mut simulated = Vec::new();
        let mut y = simulator.object().rest_positions().to_vec();
        for &t in &test {
            simulator.solve(lame, &Loads { forces: &forces[t], targets: &[] }, t, &mut y)?;
            simulated.push(y.clone());
        }
        let obs: Vec<Vec<Vector3<f64>>> = test.iter().map(|&t| observed[t].clone()).collect();
        if noise > 0.0 {
            let truth: Vec<Vec<Vector3<f64>>> = test.iter().map(|&t| clean[t].clone()).collect();
            let t = table_4_1(&simulated, &truth, &surface)?;
            println!(
                "  against the noise-free observations: average {:.4} mm, p95 {:.4} mm, max {:.4} mm",
                t.average * 1e3,
                t.p95_of_frame_averages * 1e3,
                t.maximum * 1e3
            );
        }
        Ok(table_4_1(&simulated, &obs, &surface)?)
    };
    let rest_table = {
        let obs: Vec<Vec<Vector3<f64>>> = test.iter().map(|&t| observed[t].clone()).collect();
        let rest: Vec<Vec<Vector3<f64>>> = test.iter().map(|_| bar.positions.clone()).collect();
        table_4_1(&rest, &obs, &surface)?
    };
    let print = |name: &str, t: &veo_quasistatic::metrics::Table41| {
        println!(
            "{name:12} average {:.4} mm, p95 {:.4} mm, max {:.4} mm",
            t.average * 1e3,
            t.p95_of_frame_averages * 1e3,
            t.maximum * 1e3
        );
    };
    print("rest", &rest_table);

    let initial = LameField::from_young_poisson(&vec![bar::YOUNG; n], &vec![bar::POISSON; n])?;
    let timer = Instant::now();
    let homogeneous = learner.learn(
        &initial,
        &LearningOptions {
            epochs: args.homogeneous_epochs,
            learning_rate: 0.1,
            learning_rate_decay: 0.93,
            grouping: Grouping::Homogeneous,
            optimizer: args.optimizer,
            ..LearningOptions::default()
        },
    )?;
    println!(
        "homogeneous fit: {:.1} s, E = {:.0} Pa, ν = {:.3}",
        timer.elapsed().as_secs_f64(),
        homogeneous.lame.get(0).young(),
        homogeneous.lame.get(0).poisson()
    );
    print("homogeneous", &evaluate(&homogeneous.lame)?);

    // Lattice layer x = const of every point (jitter < half a spacing).
    let layer: Vec<usize> = bar
        .positions
        .iter()
        .map(|p| (p.x / spacing).round() as usize)
        .collect();
    let start = match args.poisson_start {
        Some(nu) => {
            LameField::from_young_poisson(&vec![homogeneous.lame.get(0).young(); n], &vec![nu; n])?
        }
        None => homogeneous.lame.clone(),
    };
    // Median relative error of E inside the soft band, the stiff band and
    // elsewhere.
    let band_errors = |lame: &LameField| -> [f64; 3] {
        let young = lame.young_moduli();
        let median_error = |select: &dyn Fn(f64) -> bool| {
            let mut e: Vec<f64> = (0..n)
                .filter(|&i| select(bar.positions[i].x))
                .map(|i| (young[i] - bar.young[i]).abs() / bar.young[i])
                .collect();
            e.sort_by(f64::total_cmp);
            e[e.len() / 2]
        };
        let (s0, s1, _) = bar::SOFT_BAND;
        let (h0, h1, _) = bar::STIFF_BAND;
        [
            median_error(&|x| x > s0 && x < s1),
            median_error(&|x| x > h0 && x < h1),
            median_error(&|x| !((x > s0 && x < s1) || (x > h0 && x < h1))),
        ]
    };
    let timer = Instant::now();
    let report_every = args.report_every;
    let learned = learner.learn_with(
        &start,
        &LearningOptions {
            epochs,
            learning_rate: 0.05,
            learning_rate_decay: 0.99,
            smoothness: args.smoothness,
            optimizer: args.optimizer,
            grouping: if args.layers {
                Grouping::Labels(layer.clone())
            } else {
                Grouping::PerPoint
            },
            ..LearningOptions::default()
        },
        |state| {
            if report_every > 0 && state.epoch > 0 && state.epoch % report_every == 0 {
                match evaluate(state.lame) {
                    Ok(t) => {
                        let [soft, stiff, elsewhere] = band_errors(state.lame);
                        println!(
                            "  epoch {}: loss {:.3e}, test average {:.4} mm, E errors {soft:.3} / \
                             {stiff:.3} / {elsewhere:.3}, {:.0} s",
                            state.epoch,
                            state.loss,
                            t.average * 1e3,
                            timer.elapsed().as_secs_f64()
                        )
                    }
                    Err(e) => println!("  epoch {}: evaluation failed: {e}", state.epoch),
                }
                std::io::stdout().flush().ok();
            }
            ControlFlow::Continue(())
        },
    )?;
    let seconds = timer.elapsed().as_secs_f64();
    println!(
        "per-point fit: {} of {epochs} epochs, {seconds:.1} s, loss {:.3e} -> {:.3e}",
        learned.epochs,
        learned.loss_history[0],
        learned.loss_history.last().unwrap()
    );
    let history: Vec<String> = learned
        .loss_history
        .iter()
        .step_by(learned.loss_history.len().div_ceil(20).max(1))
        .map(|l| format!("{l:.2e}"))
        .collect();
    println!("loss history (sampled): {}", history.join(" "));
    print("learned", &evaluate(&learned.lame)?);

    let young = learned.lame.young_moduli();
    let layers = layer.iter().max().map_or(0, |m| m + 1);
    let profile: Vec<String> = (0..layers)
        .map(|l| {
            let mut e: Vec<f64> = (0..n)
                .filter(|&i| layer[i] == l)
                .map(|i| young[i])
                .collect();
            e.sort_by(f64::total_cmp);
            format!("{:.0}", e[e.len() / 2] * 1e-3)
        })
        .collect();
    println!(
        "median learned E per layer x = const, kPa: {}",
        profile.join(" ")
    );
    let [soft, stiff, elsewhere] = band_errors(&learned.lame);
    println!(
        "median relative error of E: soft band {soft:.3}, stiff band {stiff:.3}, elsewhere {elsewhere:.3}"
    );
    Ok(())
}
