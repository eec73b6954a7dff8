//! Runs a `kind = "veo"` scene (thesis chapter 4) with `veo-quasistatic`.
//!
//! - `task = "learn"`: the observed sequence comes from a folder (`data`) or
//!   is generated from the synthetic bar into `RUN/data` ([`generate`]);
//!   then a homogeneous fit (the baseline), the main fit from it, and Table
//!   4.1 on the test frames for the rest shape, the homogeneous fit and the
//!   learned field. Writes `homogeneous.ply` and `learned.ply` (μ, λ, E,
//!   volume and flags per point); records the training loss after every
//!   epoch (`homogeneous_loss`, then `loss`, step = epoch). Ctrl-c stops
//!   the fit under way after its epoch and writes what was learned.
//! - `task = "simulate"`: the object under loads and obstacles ramped over
//!   `simulate.steps` quasistatic steps, each warm-started from the last;
//!   records the point cloud and the Newton iterations per step; writes
//!   `final.ply`.
//!
//! ## Sequence folders
//! The crate's sequence format (`sequence.json` + frame PLYs) plus
//! `reference.ply`, the reference cloud P₀ with the flags `surface`,
//! `attached`, `fixed` and, for the bar, `segment` (0 outside the bands, 1
//! soft band, 2 stiff band); the bar also gets `ground_truth.ply`, the true
//! field in the format of `learned.ply`.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use geom_common::PointCloud;
use geom_common::io::{PlyEncoding, write_point_cloud_ply};
use geom_common::sdf::{Obstacle, SignedDistance};
use nalgebra::Vector3;
use serde_json::{Value, json};
use veo_quasistatic::airstream::{AirStream, estimate_normals, surface_areas};
use veo_quasistatic::bar::{self, Bar};
use veo_quasistatic::data::{Frame, Sequence, SequenceWriter, random_split, read_cloud_ply};
use veo_quasistatic::metrics::{Table41, table_4_1};
use veo_quasistatic::{
    Contact, ElasticObject, ForwardOptions, GradientMethod, Grouping, LameField, LameParameters,
    Learner, LearningOptions, LearningReport, Loads, ObjectOptions, Observation, Simulator,
};

use super::shell::Solved;
use crate::progress::Progress;
use crate::recording::{Interrupt, Recording};
use crate::scene::veo::{
    BarSpec, Clamp, Gradient, GroupingSpec, Observations, Split, Task, VeoScene,
};

/// Logging path of the object's points.
pub const POINTS_PATH: &str = "world/object";

/// The reference cloud of a sequence folder.
pub const REFERENCE_FILE: &str = "reference.ply";
/// The true field of a generated bar sequence.
pub const GROUND_TRUTH_FILE: &str = "ground_truth.ply";
/// The learned field in a run folder.
pub const LEARNED_FILE: &str = "learned.ply";

/// Runs the scene, writing into `out` and logging into `recording`.
pub fn run(
    scene: &VeoScene,
    out: &Path,
    recording: &mut Recording,
    interrupt: &Interrupt,
) -> Result<Solved> {
    match scene.task {
        Task::Learn => learn(scene, out, recording, interrupt),
        Task::Simulate => simulate(scene, out, recording, interrupt),
    }
}

/// The reference cloud P₀ of the scene's source (for `dreb validate` and
/// the report's geometry).
pub fn reference_cloud(scene: &VeoScene) -> Result<PointCloud> {
    if let Some(points) = &scene.points {
        return points.load();
    }
    if let Some(object) = &scene.object {
        return read_cloud(&field_file(object));
    }
    if let Some(data) = &scene.data {
        return read_cloud(&data.join(REFERENCE_FILE));
    }
    let spec = scene.bar.as_ref().expect("checked: one source is set");
    let bar = Bar::with_spacing(spec.spacing, spec.jitter, spec.seed).context("key `bar`")?;
    bar_reference(&bar, spec.clamp)
}

/// A field PLY, or `learned.ply` of a run folder, or `reference.ply` of a
/// sequence folder.
pub fn field_file(path: &Path) -> PathBuf {
    if path.is_dir() {
        let learned = path.join(LEARNED_FILE);
        if learned.exists() {
            return learned;
        }
        return path.join(REFERENCE_FILE);
    }
    path.to_path_buf()
}

/// Reads a PLY point cloud, naming the file on failure (and a NaN point,
/// in ASCII files too).
pub fn read_cloud(path: &Path) -> Result<PointCloud> {
    read_cloud_ply(path).with_context(|| format!("cannot read {}", path.display()))
}

fn write_cloud(path: &Path, cloud: &PointCloud) -> Result<()> {
    write_point_cloud_ply(path, cloud, PlyEncoding::BinaryLittleEndian)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// An object from a cloud with flags; `lame` replaces (or supplies) the
/// cloud's `mu` and `lambda`.
pub fn object_from_cloud(
    cloud: &PointCloud,
    lame: Option<&LameField>,
    neighbours: usize,
) -> Result<ElasticObject> {
    let options = ObjectOptions {
        neighbours,
        ..ObjectOptions::default()
    };
    let object = match lame {
        Some(lame) => {
            let mut cloud = cloud.clone();
            cloud.set_attribute("mu", lame.mu().to_vec())?;
            cloud.set_attribute("lambda", lame.lambda().to_vec())?;
            ElasticObject::from_point_cloud(&cloud, &options)
        }
        None => ElasticObject::from_point_cloud(cloud, &options),
    };
    Ok(object?)
}

/// The forward options of the scene (gravity, contacts set by the caller).
pub fn forward_options(scene: &VeoScene) -> ForwardOptions {
    let f = &scene.forward;
    ForwardOptions {
        attraction: f.attraction,
        relative_tolerance: f.relative_tolerance,
        max_iterations: f.max_iterations,
        projection_floor: f.projection_floor,
        projection: f.psd_projection,
        reuse_factor: f.reuse_factor,
        solver: f.solver,
        density: scene.material.density,
        ..ForwardOptions::default()
    }
}

fn homogeneous_field(scene: &VeoScene, n: usize) -> Result<LameField> {
    let m = &scene.material;
    Ok(LameField::homogeneous(
        n,
        LameParameters::from_young_poisson(m.young, m.poisson)?,
    )?)
}

/// Segment of the bar at `x`: 0 outside the bands, 1 soft, 2 stiff.
fn bar_segment(x: f64) -> f64 {
    let e = bar::young_modulus(x);
    if e == bar::SOFT_BAND.2 {
        1.0
    } else if e == bar::STIFF_BAND.2 {
        2.0
    } else {
        0.0
    }
}

fn flags(v: &[bool]) -> Vec<f64> {
    v.iter().map(|&b| f64::from(u8::from(b))).collect()
}

/// The bar's reference cloud with flags and segments.
fn bar_reference(bar: &Bar, clamp: Clamp) -> Result<PointCloud> {
    let mut cloud = PointCloud::try_new(bar.positions.clone())?;
    let none = vec![false; bar.len()];
    let (attached, fixed) = match clamp {
        Clamp::Attached => (&bar.clamped, &none),
        Clamp::Fixed => (&none, &bar.clamped),
    };
    cloud.set_attribute("surface", flags(&bar.surface))?;
    cloud.set_attribute("attached", flags(attached))?;
    cloud.set_attribute("fixed", flags(fixed))?;
    cloud.set_attribute(
        "segment",
        bar.positions.iter().map(|p| bar_segment(p.x)).collect(),
    )?;
    Ok(cloud)
}

/// The bar with its ground-truth field.
fn bar_object(bar: &Bar, spec: &BarSpec, neighbours: usize) -> Result<(ElasticObject, LameField)> {
    let truth = bar.true_field()?;
    let object = object_from_cloud(&bar_reference(bar, spec.clamp)?, Some(&truth), neighbours)?;
    Ok((object, truth))
}

/// Indices of `n` load cases spread evenly over the benchmark's 40.
fn case_indices(n: usize) -> Vec<usize> {
    let last = bar::NUM_LOAD_CASES - 1;
    (0..n).map(|k| (k * last + (n - 1) / 2) / (n - 1)).collect()
}

/// Targets of the attached points: their rest positions moved by `offset`.
fn attached_targets(object: &ElasticObject, offset: Vector3<f64>) -> Vec<(usize, Vector3<f64>)> {
    object
        .attached()
        .iter()
        .enumerate()
        .filter(|(_, a)| **a)
        .map(|(i, _)| (i, object.rest_positions()[i] + offset))
        .collect()
}

/// What [`generate`] did.
pub struct Generated {
    /// The report section.
    pub summary: Value,
    /// Whether ctrl-c stopped it before the last frame.
    pub interrupted: bool,
}

/// Solves the bar's load cases with the true field and writes the sequence
/// folder `dir` (format in the module docs), each frame as soon as it is
/// solved. At ctrl-c it stops after the current frame: `sequence.json` then
/// lists the frames written, with the split restricted to them.
pub fn generate(
    scene: &VeoScene,
    spec: &BarSpec,
    dir: &Path,
    interrupt: &Interrupt,
) -> Result<Generated> {
    let clock = Instant::now();
    let bar = Bar::with_spacing(spec.spacing, spec.jitter, spec.seed).context("key `bar`")?;
    let indices = case_indices(spec.load_cases);
    let all_cases = bar.load_cases()?;
    let cases: Vec<_> = indices.iter().map(|&k| all_cases[k]).collect();
    let forces = cases
        .iter()
        .map(|c| bar.forces(c))
        .collect::<Result<Vec<_>, _>>()?;
    let (object, truth) = bar_object(&bar, spec, scene.neighbours)?;
    let targets = attached_targets(&object, Vector3::zeros());
    let (train, test) = match spec.split {
        Split::Seeded => random_split(cases.len(), spec.train, spec.split_seed)?,
        Split::Nozzle => {
            (0..cases.len()).partition(|&t| cases[t].stream.nozzle.x < bar::NOZZLE_SPLIT_X)
        }
    };
    if train.is_empty() {
        bail!("key `bar.split`: the split leaves no training frames");
    }

    let folder = || format!("cannot write the sequence into {}", dir.display());
    let mut writer = SequenceWriter::create(dir).with_context(folder)?;
    write_cloud(&dir.join(REFERENCE_FILE), &bar_reference(&bar, spec.clamp)?)?;
    let mut truth_cloud = object.to_point_cloud(&truth)?;
    truth_cloud.set_attribute(
        "segment",
        bar.positions.iter().map(|p| bar_segment(p.x)).collect(),
    )?;
    write_cloud(&dir.join(GROUND_TRUTH_FILE), &truth_cloud)?;

    // Frame t observed at `observed` (on this bar's points): noise added
    // for variant b, then written.
    let mut peak = 0.0_f64;
    let mut write_frame = |t: usize, observed: Vec<Vector3<f64>>| -> Result<()> {
        peak = observed
            .iter()
            .zip(&bar.positions)
            .map(|(a, b)| (a - b).norm())
            .fold(peak, f64::max);
        let positions = if spec.observations == Observations::Noisy {
            bar::add_noise(&observed, spec.noise, spec.noise_seed + t as u64)?
        } else {
            observed
        };
        writer
            .push(&Frame {
                positions,
                forces: forces[t].clone(),
                targets: targets.clone(),
            })
            .with_context(folder)
    };
    // Ground truth on this bar, or on the 2× finer one (variant c).
    let (solved, iterations) = match spec.observations {
        Observations::Exact | Observations::Noisy => {
            let sim = Simulator::try_new(object.clone(), forward_options(scene))?;
            solve_sequence(&sim, &truth, &forces, &targets, interrupt, |t, y| {
                write_frame(t, y.to_vec())
            })?
        }
        Observations::Fine => {
            let fine = Bar::with_spacing(spec.spacing / 2.0, spec.jitter, spec.seed)
                .context("key `bar` (the 2× finer bar of observations = \"fine\")")?;
            let fine_cases = fine.load_cases()?;
            let fine_forces = indices
                .iter()
                .map(|&k| fine.forces(&fine_cases[k]))
                .collect::<Result<Vec<_>, _>>()?;
            let (fine_object, fine_truth) = bar_object(&fine, spec, scene.neighbours)?;
            let fine_targets = attached_targets(&fine_object, Vector3::zeros());
            let sim = Simulator::try_new(fine_object, forward_options(scene))?;
            solve_sequence(
                &sim,
                &fine_truth,
                &fine_forces,
                &fine_targets,
                interrupt,
                |t, y| {
                    let observed = bar::transfer_displacements(&fine.positions, y, &bar.positions)?;
                    write_frame(t, observed)
                },
            )?
        }
    };
    let interrupted = solved < cases.len();
    let written =
        |split: &[usize]| -> Vec<usize> { split.iter().copied().filter(|&t| t < solved).collect() };
    let (train, test) = (written(&train), written(&test));
    writer.finish(&train, &test).with_context(folder)?;
    Ok(Generated {
        summary: json!({
            "directory": dir.display().to_string(),
            "points": bar.len(),
            "surface_points": bar.surface.iter().filter(|s| **s).count(),
            "clamped_points": bar.clamped.iter().filter(|s| **s).count(),
            "frames": solved,
            "frames_planned": cases.len(),
            "complete": !interrupted,
            "train": train.len(),
            "test": test.len(),
            "load_cases": indices,
            "observations": spec.observations,
            "newton_iterations_mean": (solved > 0).then(|| iterations as f64 / solved as f64),
            "peak_displacement": peak,
            "wall_seconds": clock.elapsed().as_secs_f64(),
        }),
        interrupted,
    })
}

/// Equilibria of the frames, each warm-started from the previous one and
/// handed to `frame_done` (frame index, positions) as soon as it is solved;
/// at ctrl-c it stops after the current frame. Returns the number of frames
/// solved and the Newton iterations summed.
fn solve_sequence(
    sim: &Simulator,
    lame: &LameField,
    forces: &[Vec<Vector3<f64>>],
    targets: &[(usize, Vector3<f64>)],
    interrupt: &Interrupt,
    mut frame_done: impl FnMut(usize, &[Vector3<f64>]) -> Result<()>,
) -> Result<(usize, usize)> {
    let progress = Progress::new(forces.len() as u64);
    let mut y = sim.object().rest_positions().to_vec();
    let mut iterations = 0;
    let mut solved = 0;
    for (t, f) in forces.iter().enumerate() {
        if interrupt.is_set() {
            break;
        }
        let report = sim.solve(lame, &Loads { forces: f, targets }, t, &mut y)?;
        iterations += report.iterations;
        frame_done(t, &y)?;
        solved = t + 1;
        progress.step(0.0, solved as u64);
    }
    progress.finish();
    Ok((solved, iterations))
}

/// Table 4.1 of `lame` on the test frames (each solved from the previous
/// test frame's equilibrium).
fn evaluate(
    sim: &Simulator,
    lame: &LameField,
    sequence: &Sequence,
    surface: &[usize],
) -> Result<Table41> {
    let mut y = sim.object().rest_positions().to_vec();
    let mut simulated = Vec::with_capacity(sequence.test.len());
    for &t in &sequence.test {
        let frame = &sequence.frames[t];
        sim.solve(
            lame,
            &Loads {
                forces: &frame.forces,
                targets: &frame.targets,
            },
            t,
            &mut y,
        )
        .with_context(|| format!("evaluating test frame {t}"))?;
        simulated.push(y.clone());
    }
    let observed: Vec<_> = sequence
        .test
        .iter()
        .map(|&t| sequence.frames[t].positions.clone())
        .collect();
    Ok(table_4_1(&simulated, &observed, surface)?)
}

fn table_json(t: &Table41) -> Value {
    json!({
        "average": t.average,
        "p95_of_frame_averages": t.p95_of_frame_averages,
        "maximum": t.maximum,
    })
}

/// Runs one fit of `learner`, logging its loss as `name` after every epoch
/// (step = epoch, flushed at once, so a killed run keeps the epochs done),
/// advancing `progress` to `done + epoch`, and stopping after the current
/// epoch at ctrl-c (the report then has `stopped_early`).
#[allow(clippy::too_many_arguments)]
fn fit(
    learner: &Learner<'_>,
    initial: &LameField,
    options: &LearningOptions,
    name: &str,
    recording: &mut Recording,
    progress: &Progress,
    done: u64,
    interrupt: &Interrupt,
) -> Result<LearningReport> {
    let mut failed = None;
    let report = learner.learn_with(initial, options, |state| {
        let logged = (|| -> Result<()> {
            let recorder = recording.recorder();
            recorder.set_time(state.epoch as u64, state.epoch as f64)?;
            recorder.log_scalars(&[(name, state.loss)])?;
            recording.flush(true)
        })();
        progress.step(0.0, done + state.epoch as u64);
        match logged {
            Err(e) => {
                failed = Some(e);
                ControlFlow::Break(())
            }
            Ok(()) if interrupt.is_set() => ControlFlow::Break(()),
            Ok(()) => ControlFlow::Continue(()),
        }
    })?;
    match failed {
        Some(e) => Err(e),
        None => Ok(report),
    }
}

fn fit_json(report: &LearningReport) -> Value {
    let first = report.loss_history.first().copied().unwrap_or(f64::NAN);
    let last = report.loss_history.last().copied().unwrap_or(f64::NAN);
    json!({
        "epochs": report.epochs,
        "wall_seconds": report.wall_seconds,
        "loss_first": first,
        "loss_last": last,
        "loss_history": report.loss_history,
        "stopped_early": report.stopped_early,
    })
}

/// Median of |E − E_true| / E_true over the points `select` picks.
fn median_relative_error(
    young: &[f64],
    truth: &[f64],
    select: impl Fn(usize) -> bool,
) -> Option<f64> {
    let mut e: Vec<f64> = (0..young.len())
        .filter(|&i| select(i))
        .map(|i| (young[i] - truth[i]).abs() / truth[i])
        .collect();
    if e.is_empty() {
        return None;
    }
    e.sort_by(f64::total_cmp);
    Some(e[e.len() / 2])
}

/// `task = "learn"`. At ctrl-c the current fit stops after its epoch, a
/// homogeneous fit's field stands in for the main fit's, the fields are
/// written and Table 4.1 is skipped.
fn learn(
    scene: &VeoScene,
    out: &Path,
    recording: &mut Recording,
    interrupt: &Interrupt,
) -> Result<Solved> {
    let (dir, generated) = match (&scene.data, &scene.bar) {
        (Some(dir), _) => (dir.clone(), None),
        (None, Some(spec)) => {
            let dir = out.join("data");
            let g = generate(scene, spec, &dir, interrupt)?;
            if g.interrupted {
                return Ok(Solved {
                    result: json!({ "generate": g.summary }),
                    interrupted: true,
                });
            }
            (dir, Some(g.summary))
        }
        (None, None) => bail!("task = \"learn\" needs `data` or `[bar]`"),
    };
    let reference_file = dir.join(REFERENCE_FILE);
    let reference = read_cloud(&reference_file)?;
    let n = reference.len();
    let initial = homogeneous_field(scene, n)?;
    let object = object_from_cloud(&reference, Some(&initial), scene.neighbours)
        .with_context(|| format!("reference cloud {}", reference_file.display()))?;
    let sequence = Sequence::read(&dir, object.rest_positions())
        .with_context(|| format!("sequence folder {}", dir.display()))?;
    let surface: Vec<usize> = (0..n).filter(|&i| object.surface()[i]).collect();
    let segments = reference.attribute("segment").map(<[f64]>::to_vec);
    let sim = Simulator::try_new(object, forward_options(scene))?;
    {
        let flat: Vec<f64> = sim
            .object()
            .rest_positions()
            .iter()
            .flat_map(|p| [p.x, p.y, p.z])
            .collect();
        let recorder = recording.recorder();
        recorder.set_time(0, 0.0)?;
        recorder.log_points(POINTS_PATH, &flat, None)?;
    }
    let observations: Vec<Observation<'_>> = sequence
        .train
        .iter()
        .map(|&t| {
            let f = &sequence.frames[t];
            Observation {
                frame: t,
                observed: &f.positions,
                loads: Loads {
                    forces: &f.forces,
                    targets: &f.targets,
                },
            }
        })
        .collect();
    let learner = Learner::try_new(&sim, &observations)?;
    let l = &scene.learn;
    let gradient = match l.gradient {
        Gradient::Adjoint => GradientMethod::Adjoint,
        Gradient::Unrolled => GradientMethod::Unrolled,
    };
    let base = LearningOptions {
        mu_bounds: l.mu_bounds,
        lambda_bounds: l.lambda_bounds,
        gradient,
        optimizer: l.optimizer.optimizer(),
        ..LearningOptions::default()
    };

    // The learning phases: homogeneous fit, main fit; one progress step
    // per epoch.
    let progress = Progress::new((l.homogeneous_epochs + l.epochs) as u64);
    let homogeneous = if l.homogeneous_epochs > 0 {
        let options = LearningOptions {
            epochs: l.homogeneous_epochs,
            learning_rate: l.homogeneous_learning_rate,
            learning_rate_decay: l.homogeneous_learning_rate_decay,
            grouping: Grouping::Homogeneous,
            ..base.clone()
        };
        let r = fit(
            &learner,
            &initial,
            &options,
            "homogeneous_loss",
            recording,
            &progress,
            0,
            interrupt,
        )
        .context("homogeneous fit")?;
        Some(r)
    } else {
        None
    };
    let start = homogeneous.as_ref().map_or(&initial, |r| &r.lame);
    let grouping = match l.grouping {
        GroupingSpec::PerPoint => Grouping::PerPoint,
        GroupingSpec::Homogeneous => Grouping::Homogeneous,
        GroupingSpec::Segments => {
            let Some(segments) = &segments else {
                bail!(
                    "key `learn.grouping` = \"segments\": {} has no `segment` attribute",
                    reference_file.display()
                );
            };
            let labels = segments
                .iter()
                .enumerate()
                .map(|(i, &s)| {
                    if s >= 0.0 && s.fract() == 0.0 && s < 1e6 {
                        Ok(s as usize)
                    } else {
                        bail!(
                            "{}: point {i} has segment {s}, expected a small integer ≥ 0",
                            reference_file.display()
                        )
                    }
                })
                .collect::<Result<Vec<_>>>()?;
            Grouping::Labels(labels)
        }
    };
    let learned = if interrupt.is_set() {
        None
    } else {
        let options = LearningOptions {
            epochs: l.epochs,
            learning_rate: l.learning_rate,
            learning_rate_decay: l.learning_rate_decay,
            smoothness: l.smoothness,
            grouping,
            ..base
        };
        let r = fit(
            &learner,
            start,
            &options,
            "loss",
            recording,
            &progress,
            l.homogeneous_epochs as u64,
            interrupt,
        )
        .context("learning the Lamé field")?;
        Some(r)
    };
    progress.finish();
    let interrupted = interrupt.is_set();
    let learned_field = learned.as_ref().map_or(start, |r| &r.lame);

    write_cloud(
        &out.join(LEARNED_FILE),
        &sim.object().to_point_cloud(learned_field)?,
    )?;
    if let Some(h) = &homogeneous {
        write_cloud(
            &out.join("homogeneous.ply"),
            &sim.object().to_point_cloud(&h.lame)?,
        )?;
    }

    let table = if sequence.test.is_empty() || interrupted {
        Value::Null
    } else {
        let observed: Vec<_> = sequence
            .test
            .iter()
            .map(|&t| sequence.frames[t].positions.clone())
            .collect();
        let rest: Vec<_> = sequence
            .test
            .iter()
            .map(|_| sim.object().rest_positions().to_vec())
            .collect();
        let mut t = json!({
            "rest": table_json(&table_4_1(&rest, &observed, &surface)?),
            "learned": table_json(&evaluate(&sim, learned_field, &sequence, &surface)?),
        });
        if let Some(h) = &homogeneous {
            t["homogeneous"] = table_json(&evaluate(&sim, &h.lame, &sequence, &surface)?);
        }
        t
    };

    let mut result = json!({
        "data": {
            "directory": dir.display().to_string(),
            "points": n,
            "surface_points": surface.len(),
            "frames": sequence.frames.len(),
            "train": sequence.train.len(),
            "test": sequence.test.len(),
        },
        "learning": learned.as_ref().map_or(Value::Null, fit_json),
        "table_4_1": table,
    });
    if let Some(g) = generated {
        result["generate"] = g;
    }
    if let Some(h) = &homogeneous {
        let p = h.lame.get(0);
        result["homogeneous"] = fit_json(h);
        result["homogeneous"]["young"] = json!(p.young());
        result["homogeneous"]["poisson"] = json!(p.poisson());
    }
    let truth_file = dir.join(GROUND_TRUTH_FILE);
    if truth_file.exists() {
        let truth = read_cloud(&truth_file)?;
        match truth.attribute("young") {
            Some(true_young) if true_young.len() == n => {
                let young = learned_field.young_moduli();
                let segment = |i: usize| segments.as_ref().map_or(0.0, |s| s[i]);
                let mut errors = json!({
                    "all": median_relative_error(&young, true_young, |_| true),
                });
                for (name, s) in [
                    ("outside_bands", 0.0),
                    ("soft_band", 1.0),
                    ("stiff_band", 2.0),
                ] {
                    errors[name] =
                        json!(median_relative_error(&young, true_young, |i| segment(i) == s));
                }
                result["young_median_relative_error"] = errors;
            }
            _ => bail!(
                "{}: needs a `young` attribute with one value per point ({n})",
                truth_file.display()
            ),
        }
    }
    Ok(Solved {
        result,
        interrupted,
    })
}

/// `task = "simulate"`.
fn simulate(
    scene: &VeoScene,
    out: &Path,
    recording: &mut Recording,
    interrupt: &Interrupt,
) -> Result<Solved> {
    let (object, lame) = if let Some(path) = &scene.object {
        let file = field_file(path);
        let object = object_from_cloud(&read_cloud(&file)?, None, scene.neighbours)
            .with_context(|| format!("object {}", file.display()))?;
        let lame = object.lame().clone();
        (object, lame)
    } else if let Some(spec) = &scene.bar {
        let bar = Bar::with_spacing(spec.spacing, spec.jitter, spec.seed).context("key `bar`")?;
        bar_object(&bar, spec, scene.neighbours)?
    } else {
        let points = scene.points.as_ref().expect("checked: one source is set");
        let cloud = points.load()?;
        let lame = homogeneous_field(scene, cloud.len())?;
        let object = object_from_cloud(&cloud, Some(&lame), scene.neighbours)?;
        (object, lame)
    };
    let s = &scene.simulate;
    let obstacles = s
        .contacts
        .iter()
        .enumerate()
        .map(|(i, c)| {
            Obstacle::try_from(c.obstacle.clone())
                .with_context(|| format!("key `simulate.contacts[{i}].obstacle`"))
        })
        .collect::<Result<Vec<_>>>()?;
    let streams = s
        .air_streams
        .iter()
        .enumerate()
        .map(|(i, a)| {
            AirStream::try_new(
                a.nozzle.into(),
                a.direction.into(),
                a.magnitude,
                a.radius,
                a.decay_length,
            )
            .with_context(|| format!("key `simulate.air_streams[{i}]`"))
        })
        .collect::<Result<Vec<_>>>()?;
    let rest = object.rest_positions().to_vec();
    let n = rest.len();
    let (normals, areas) = if streams.is_empty() {
        (Vec::new(), Vec::new())
    } else {
        (
            estimate_normals(&rest, object.surface(), 17)?,
            surface_areas(object.volumes(), object.surface())?,
        )
    };
    let flat =
        |x: &[Vector3<f64>]| -> Vec<f64> { x.iter().flat_map(|p| [p.x, p.y, p.z]).collect() };
    let recorder = recording.recorder();
    recorder.set_time(0, 0.0)?;
    recorder.log_points(POINTS_PATH, &flat(&rest), None)?;
    recording.flush(true)?;

    let mut y = rest.clone();
    let (mut iterations, mut max_iterations, mut done) = (0, 0, 0);
    let mut interrupted = false;
    let clock = Instant::now();
    let progress = Progress::new(s.steps as u64);
    // One simulator for all steps (its Hessian pattern and symbolic
    // factorisations reused); gravity and obstacles move with the ramp.
    let mut sim = Simulator::try_new(object, forward_options(scene))?;
    for step in 1..=s.steps {
        let fraction = step as f64 / s.steps as f64;
        let contacts: Vec<Contact> = obstacles
            .iter()
            .zip(&s.contacts)
            .map(|(o, c)| Contact {
                obstacle: o.translated(Vector3::from(c.travel) * fraction),
                stiffness: c.stiffness,
            })
            .collect();
        sim.set_contacts(contacts)?;
        sim.set_gravity(Vector3::from(s.gravity) * fraction)?;
        let mut forces = vec![Vector3::zeros(); n];
        for stream in &streams {
            let scaled = AirStream {
                magnitude: stream.magnitude * fraction,
                ..*stream
            };
            for (f, g) in forces
                .iter_mut()
                .zip(scaled.forces(&rest, &normals, &areas)?)
            {
                *f += g;
            }
        }
        let targets = attached_targets(sim.object(), Vector3::from(s.attached_travel) * fraction);
        let report = sim
            .solve(
                &lame,
                &Loads {
                    forces: &forces,
                    targets: &targets,
                },
                step,
                &mut y,
            )
            .with_context(|| format!("simulation step {step} of {}", s.steps))?;
        iterations += report.iterations;
        max_iterations = max_iterations.max(report.iterations);
        done = step;
        interrupted = interrupt.is_set();
        let displacement = y
            .iter()
            .zip(&rest)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        let recorder = recording.recorder();
        recorder.set_time(step as u64, fraction)?;
        recorder.log_scalars(&[
            ("newton_iterations", report.iterations as f64),
            ("energy", report.energy),
            ("max_displacement", displacement),
        ])?;
        let frame = step == s.steps || interrupted || recording.is_frame(step as u64);
        if frame {
            recording
                .recorder()
                .log_points(POINTS_PATH, &flat(&y), None)?;
        }
        recording.flush(frame)?;
        progress.step(fraction, step as u64);
        if interrupted {
            break;
        }
    }
    progress.finish();
    let seconds = clock.elapsed().as_secs_f64();

    let mut final_cloud = PointCloud::try_new(y.clone())?;
    for (c, name) in ["ux", "uy", "uz"].into_iter().enumerate() {
        final_cloud.set_attribute(
            name,
            y.iter().zip(&rest).map(|(a, b)| a[c] - b[c]).collect(),
        )?;
    }
    write_cloud(&out.join("final.ply"), &final_cloud)?;
    let fraction = done as f64 / s.steps as f64;
    let contacts: Vec<Value> = obstacles
        .iter()
        .zip(&s.contacts)
        .map(|(o, c)| {
            let moved = o.translated(Vector3::from(c.travel) * fraction);
            let min = |x: &[Vector3<f64>]| {
                x.iter()
                    .map(|p| moved.distance(p))
                    .fold(f64::INFINITY, f64::min)
            };
            json!({
                "min_distance_rest": min(&rest),
                "min_distance": min(&y),
            })
        })
        .collect();
    let max_displacement = y
        .iter()
        .zip(&rest)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    Ok(Solved {
        result: json!({
            "solver": {
                "steps": s.steps,
                "steps_done": done,
                "newton_iterations_total": iterations,
                "newton_iterations_max": max_iterations,
                "wall_time_per_step_seconds": seconds / done.max(1) as f64,
            },
            "analysis": {
                "points": n,
                "max_displacement": max_displacement,
                "contacts": contacts,
            },
        }),
        interrupted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn load_cases_spread_over_the_benchmark() {
        assert_eq!(case_indices(40), (0..40).collect::<Vec<_>>());
        assert_eq!(case_indices(2), vec![0, 39]);
        assert_eq!(case_indices(4), vec![0, 13, 26, 39]);
    }

    #[test]
    fn segments_follow_the_bands() {
        assert_eq!(bar_segment(0.05), 0.0);
        assert_eq!(bar_segment(0.1), 1.0);
        assert_eq!(bar_segment(0.16), 2.0);
        assert_eq!(bar_segment(0.19), 0.0);
    }

    #[test]
    fn median_error_picks_the_middle_and_skips_empty_sets() {
        let truth = [1.0, 1.0, 1.0, 2.0];
        let young = [1.1, 1.3, 1.2, 2.0];
        let m = median_relative_error(&young, &truth, |i| i < 3).unwrap();
        assert!((m - 0.2).abs() < 1e-12, "{m}");
        assert!(median_relative_error(&young, &truth, |_| false).is_none());
    }
}
