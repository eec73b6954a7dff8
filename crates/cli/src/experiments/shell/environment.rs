//! Builds and measures the environmental shell of a scene's `[environment]`
//! (thesis §2.3–2.4): per-face fields from the region overrides, the
//! diffusion with its sources, and the time series a run reports.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use geom_common::TriMesh;
use nalgebra::{Vector2, Vector3};
use serde_json::{Value, json};
use shell_koiter::StVK;
use shell_koiter::diffusion::{
    Diffusion, Exchange, Flux, HeatFeed, HeatShape, HeatSource, Region, Source, TimeWindow,
};
use shell_koiter::dynamics::ShellSimulation;
use shell_koiter::environment::{EnvironmentalShell, FaceSwelling, SwellingLaw};
use shell_koiter::growth::{self, Bilayer, MachineDirection, RestForms};
use shell_koiter::rest_state::rest_forms_of;
use shell_koiter::rim_modes::Rim;

use crate::scene::shell::ShellMaterial;
use crate::scene::shell::environment::{
    EnvironmentSpec, HeatFeedSpec, HeatShapeSpec, RegionSpec, SourceSpec, SwellingSpec,
};

/// Per-face thickness and material after the region overrides.
pub struct FaceFields {
    /// h per face.
    pub thickness: Vec<f64>,
    /// St.Venant–Kirchhoff parameters per face.
    pub material: Vec<StVK>,
    /// D_f / D per face.
    diffusivity: Vec<f64>,
    /// Index into `laws` per face.
    face_law: Vec<usize>,
    /// The swelling laws in use: `[environment.swelling]`, then one per
    /// region that sets its own.
    laws: Vec<SwellingSpec>,
}

/// Resolves the region overrides of `spec` on `mesh`; a face takes the
/// values of the last region containing it.
pub fn face_fields(spec: &EnvironmentSpec, base: &ShellMaterial, mesh: &TriMesh) -> FaceFields {
    let n = mesh.num_faces();
    let mut fields = FaceFields {
        thickness: vec![base.thickness; n],
        material: vec![StVK::new(base.young, base.poisson); n],
        diffusivity: vec![1.0; n],
        face_law: vec![0; n],
        laws: vec![spec.swelling.clone()],
    };
    for r in &spec.regions {
        let weights = face_selection(&r.region, mesh);
        let law = r.swelling.as_ref().map(|s| {
            fields.laws.push(s.clone());
            fields.laws.len() - 1
        });
        for (f, &selected) in weights.iter().enumerate() {
            if !selected {
                continue;
            }
            if let Some(h) = r.thickness {
                fields.thickness[f] = h;
            }
            if let Some(e) = r.young {
                fields.material[f] = StVK::new(e, base.poisson);
            }
            if let Some(d) = r.diffusivity {
                fields.diffusivity[f] = d;
            }
            if let Some(l) = law {
                fields.face_law[f] = l;
            }
        }
    }
    fields
}

/// Whether each face belongs to `region` (a vertex region takes the faces
/// with a selected corner).
fn face_selection(region: &RegionSpec, mesh: &TriMesh) -> Vec<bool> {
    let faces = mesh.faces();
    match to_region(region, mesh) {
        Region::All => vec![true; faces.len()],
        Region::Faces(list) => {
            let mut selected = vec![false; faces.len()];
            for f in list {
                selected[f] = true;
            }
            selected
        }
        Region::Vertices(list) => {
            let mut on = vec![false; mesh.num_vertices()];
            for v in list {
                on[v] = true;
            }
            faces.iter().map(|f| f.iter().any(|&v| on[v])).collect()
        }
    }
}

/// The diffusion region of a scene region (geometric ones by rest face
/// centroid; indices were range-checked when the mesh was loaded).
fn to_region(region: &RegionSpec, mesh: &TriMesh) -> Region {
    match region {
        RegionSpec::All => Region::All,
        RegionSpec::Faces { list } => Region::Faces(list.clone()),
        RegionSpec::Vertices { list } => Region::Vertices(list.clone()),
        RegionSpec::Box { min, max } => {
            Region::faces_where(mesh, |c| (0..3).all(|d| c[d] >= min[d] && c[d] <= max[d]))
        }
        RegionSpec::Ball { center, radius } => {
            Region::faces_where(mesh, |c| (c - Vector3::from(*center)).norm() <= *radius)
        }
        RegionSpec::Rings { center, bands } => Region::faces_where(mesh, |c| {
            let r = (c.xy() - Vector2::from(*center)).norm();
            bands.iter().any(|[lo, hi]| r >= *lo && r < *hi)
        }),
    }
}

fn law(spec: &SwellingSpec, mesh: &TriMesh) -> Result<SwellingLaw> {
    Ok(match spec {
        SwellingSpec::Isotropic { mu } => SwellingLaw::Isotropic { mu: *mu },
        SwellingSpec::Linear { mu } => SwellingLaw::Linear { mu: *mu },
        SwellingSpec::Bilayer { mu_plus, mu_minus } => SwellingLaw::Bilayer(Bilayer {
            mu_plus: *mu_plus,
            mu_minus: *mu_minus,
        }),
        SwellingSpec::MachineDirection {
            mu,
            mu_perp,
            direction,
        } => SwellingLaw::MachineDirection {
            coefficients: MachineDirection {
                mu: *mu,
                mu_perp: *mu_perp,
            },
            directions: growth::fibre_directions_from_world(mesh, |_| Vector3::from(*direction))
                .context("environment.swelling.direction")?,
        },
    })
}

fn window(start: Option<f64>, end: Option<f64>) -> TimeWindow {
    TimeWindow { start, end }
}

fn source(spec: &SourceSpec, mesh: &TriMesh) -> Source {
    match spec {
        SourceSpec::Flux {
            side,
            region,
            rate,
            start,
            end,
        } => Source::Flux(Flux {
            side: *side,
            region: to_region(region, mesh),
            rate: *rate,
            window: window(*start, *end),
        }),
        SourceSpec::Exchange {
            side,
            region,
            rate,
            ambient,
            start,
            end,
        } => Source::Exchange(Exchange {
            side: *side,
            region: to_region(region, mesh),
            rate: *rate,
            ambient: *ambient,
            window: window(*start, *end),
        }),
        SourceSpec::Heat {
            shape,
            intensity,
            width,
            feed,
            start,
            end,
        } => Source::Heat(HeatSource {
            shape: match *shape {
                HeatShapeSpec::Point { position } => HeatShape::Point { position },
                HeatShapeSpec::Beam { origin, direction } => HeatShape::Beam { origin, direction },
            },
            intensity: *intensity,
            width: *width,
            feed: match feed {
                HeatFeedSpec::Facing => HeatFeed::Facing,
                HeatFeedSpec::BothFaces => HeatFeed::BothFaces,
            },
            window: window(*start, *end),
        }),
    }
}

/// Couples `sim` (built on `reference` with `fields`) to the diffusion of
/// `spec`, with the initial values applied to the rest state.
pub fn build(
    spec: &EnvironmentSpec,
    fields: &FaceFields,
    sim: ShellSimulation,
    mesh: &TriMesh,
    reference: RestForms,
) -> Result<EnvironmentalShell> {
    let mut diffusion =
        Diffusion::from_forms(mesh, reference.a_bar(), &fields.thickness, spec.diffusion)?;
    diffusion.set_relative_diffusivity(&fields.diffusivity)?;
    diffusion.set_mass_matrix(spec.mass);
    let nv = mesh.num_vertices();
    diffusion.set_values(&vec![spec.initial_top; nv], &vec![spec.initial_bottom; nv])?;
    let laws = fields
        .laws
        .iter()
        .map(|s| law(s, mesh))
        .collect::<Result<Vec<_>>>()?;
    let swelling = FaceSwelling::try_new(laws, fields.face_law.clone())?;
    let sources = spec.sources.iter().map(|s| source(s, mesh)).collect();
    let mut shell = EnvironmentalShell::new(
        sim,
        diffusion,
        reference,
        swelling,
        fields.thickness.clone(),
        fields.material.clone(),
        sources,
        spec.updates_masses(),
    );
    shell.set_memory(spec.memory);
    shell
        .sync_rest_state()
        .context("rest state for the initial [environment] values")?;
    Ok(shell)
}

/// One sample of the environment's time series.
#[derive(Debug, Clone, Copy)]
struct Sample {
    time: f64,
    total: f64,
    top: f64,
    bottom: f64,
    mean_curvature: f64,
    height: f64,
    /// The rim's dominant mode n ≥ 2 (NaN without a rim).
    rim_mode: f64,
    /// Its amplitude.
    rim_amplitude: f64,
}

impl Sample {
    /// The values in the order of the CSV and `series` columns.
    fn row(&self) -> [f64; 8] {
        [
            self.time,
            self.total,
            self.top,
            self.bottom,
            self.mean_curvature,
            self.height,
            self.rim_mode,
            self.rim_amplitude,
        ]
    }
}

/// Highest rim mode measured.
const MAX_RIM_MODE: usize = 16;

/// The time series of an environmental run: ∫ m dV, the mean m⁺ and m⁻,
/// the area-weighted mean curvature tr(a⁻¹b)/2 of the current shape, its
/// height (extent along z) and the lobes of its rim (the dominant Fourier
/// mode n ≥ 2 of the rim's height, [`Rim::modes`]).
pub struct EnvironmentLog {
    name: &'static str,
    samples: Vec<Sample>,
    rim: Option<Rim>,
    /// The amplitude above which the rim counts as lifted into lobes.
    lift: f64,
}

impl EnvironmentLog {
    /// A log for the field called `name` ("moisture" or "temperature") on
    /// the rest mesh `mesh`; the rim (if the mesh has a boundary) counts as
    /// lobed where its dominant mode's amplitude exceeds `lift`.
    pub fn new(name: &'static str, mesh: &TriMesh, lift: f64) -> Self {
        Self {
            name,
            samples: Vec::new(),
            rim: Rim::outer(mesh).ok(),
            lift,
        }
    }

    /// Measures `shell` now; returns the scalars to record under their
    /// names.
    pub fn sample(&mut self, shell: &EnvironmentalShell) -> Result<Vec<(String, f64)>> {
        let d = shell.diffusion();
        let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len().max(1) as f64;
        let sim = shell.simulation();
        let (mean_curvature, height) = shape_measures(sim)?;
        let (rim_mode, rim_amplitude) = self
            .rim
            .as_ref()
            .and_then(|rim| rim.modes(sim.positions(), MAX_RIM_MODE).dominant(2))
            .map_or((f64::NAN, f64::NAN), |(n, a)| (n as f64, a));
        let s = Sample {
            time: sim.time(),
            total: d.total(),
            top: mean(d.top()),
            bottom: mean(d.bottom()),
            mean_curvature,
            height,
            rim_mode,
            rim_amplitude,
        };
        self.samples.push(s);
        let mut scalars = vec![
            (format!("total_{}", self.name), s.total),
            (format!("mean_{}_top", self.name), s.top),
            (format!("mean_{}_bottom", self.name), s.bottom),
            ("mean_curvature".into(), s.mean_curvature),
            ("height".into(), s.height),
        ];
        if self.rim.is_some() {
            scalars.push(("rim_mode".into(), s.rim_mode));
            scalars.push(("rim_amplitude".into(), s.rim_amplitude));
        }
        Ok(scalars)
    }

    /// The per-vertex fields to colour the mesh with: m⁺, m⁻ and their
    /// mean (logged last, so viewers that show one colour show the mean),
    /// with a common range.
    pub fn fields(&self, shell: &EnvironmentalShell) -> (Vec<(String, Vec<f64>)>, [f64; 2]) {
        let d = shell.diffusion();
        let (top, bottom) = (d.top().to_vec(), d.bottom().to_vec());
        let mean: Vec<f64> = top
            .iter()
            .zip(&bottom)
            .map(|(a, b)| 0.5 * (a + b))
            .collect();
        let lo = top
            .iter()
            .chain(&bottom)
            .copied()
            .fold(f64::INFINITY, f64::min);
        let hi = top
            .iter()
            .chain(&bottom)
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let range = if hi > lo { [lo, hi] } else { [lo, lo + 1e-12] };
        (
            vec![
                (format!("{}_top", self.name), top),
                (format!("{}_bottom", self.name), bottom),
                (self.name.to_string(), mean),
            ],
            range,
        )
    }

    /// Writes every sample to `path` as CSV.
    pub fn write_csv(&self, path: &Path) -> Result<()> {
        let mut out = std::io::BufWriter::new(
            std::fs::File::create(path).with_context(|| path.display().to_string())?,
        );
        let q = self.name;
        writeln!(
            out,
            "time,total_{q},mean_{q}_top,mean_{q}_bottom,mean_curvature,height,rim_mode,rim_amplitude"
        )?;
        for s in &self.samples {
            let row: Vec<String> = s.row().iter().map(|v| format!("{v:e}")).collect();
            writeln!(out, "{}", row.join(","))?;
        }
        out.flush()?;
        Ok(())
    }

    /// The report's summary: initial and final values, the extreme of the
    /// mean curvature (largest |H|) and of the height, and up to 100 evenly
    /// spaced samples.
    pub fn summary(&self) -> Value {
        let Some(first) = self.samples.first() else {
            return Value::Null;
        };
        let last = self.samples.last().expect("non-empty");
        let peak = self
            .samples
            .iter()
            .max_by(|a, b| a.mean_curvature.abs().total_cmp(&b.mean_curvature.abs()))
            .expect("non-empty");
        let tallest = self
            .samples
            .iter()
            .max_by(|a, b| a.height.total_cmp(&b.height))
            .expect("non-empty");
        let stride = self.samples.len().div_ceil(100).max(1);
        let series: Vec<Value> = self
            .samples
            .iter()
            .step_by(stride)
            .chain(std::iter::once(last))
            // Without a rim the last two are NaN, which JSON writes as null.
            .map(|s| json!(s.row()))
            .collect();
        json!({
            "quantity": self.name,
            "initial_total": first.total,
            "final_total": last.total,
            "peak_mean_curvature": peak.mean_curvature,
            "peak_mean_curvature_time": peak.time,
            "final_mean_curvature": last.mean_curvature,
            "peak_height": tallest.height,
            "peak_height_time": tallest.time,
            "final_height": last.height,
            "rim_lobes": self.rim_lobes(),
            "series_columns": ["time", "total", "mean_top", "mean_bottom", "mean_curvature", "height", "rim_mode", "rim_amplitude"],
            "series": series,
        })
    }

    /// The rim's sequence of lobed shapes: one entry per run of consecutive
    /// samples with the same dominant mode above the lift threshold, with
    /// its first and last time and its largest amplitude (thesis Fig. 2.11's
    /// cascade of n-gons reads as a falling sequence of modes).
    fn rim_lobes(&self) -> Value {
        if self.rim.is_none() {
            return Value::Null;
        }
        let lobed = |s: &Sample| s.rim_amplitude > self.lift;
        let runs: Vec<Value> = self
            .samples
            .chunk_by(|a, b| lobed(a) == lobed(b) && a.rim_mode == b.rim_mode)
            .filter(|run| lobed(&run[0]))
            .map(|run| {
                let peak = run.iter().map(|s| s.rim_amplitude).fold(0.0, f64::max);
                json!({
                    "mode": run[0].rim_mode as usize,
                    "from": run[0].time,
                    "to": run[run.len() - 1].time,
                    "peak_amplitude": peak,
                })
            })
            .collect();
        json!({
            "lift_threshold": self.lift,
            "runs": runs,
        })
    }
}

/// The area-weighted mean of tr(a⁻¹b)/2 over the faces of the current
/// shape, and its extent along z.
fn shape_measures(sim: &ShellSimulation) -> Result<(f64, f64)> {
    let mut shape = sim.mesh().clone();
    let x: Vec<Vector3<f64>> = sim
        .positions()
        .chunks_exact(3)
        .map(|c| Vector3::new(c[0], c[1], c[2]))
        .collect();
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.z), hi.max(p.z))
        });
    shape.set_positions(x)?;
    let normals = sim
        .elastic()
        .normals()
        .expect("a simulation holds an averaged shell");
    let (a, b) = rest_forms_of(&shape, normals);
    let (mut sum, mut area) = (0.0, 0.0);
    for (a, b) in a.iter().zip(&b) {
        let w = 0.5 * a.determinant().max(0.0).sqrt();
        if let Some(inv) = a.try_inverse() {
            sum += w * 0.5 * (inv * b).trace();
            area += w;
        }
    }
    Ok((sum / area.max(f64::MIN_POSITIVE), hi - lo))
}
