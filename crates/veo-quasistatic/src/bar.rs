//! The synthetic benchmark: a clamped bar with a banded Young's modulus,
//! loaded by air streams swept along it (set-up only; no solving).
//!
//! SI units throughout: metres, pascals, newtons.
//!
//! - Geometry: the box x ∈ [0, 0.2], y, z ∈ [−0.02, 0.02] (200 × 40 × 40 mm),
//!   sampled on a lattice of spacing h (default 2.5 mm: 81 × 17 × 17 =
//!   23 409 points); the spacing per axis is the side divided by a whole
//!   number of intervals, which must match h to 10⁻⁶ relative.
//! - Jitter: every coordinate moves by a seeded uniform offset in
//!   [−a h, a h] (default a = 0.2), except coordinates on the bar's boundary
//!   in that axis, so boundary points stay on the faces.
//! - Flags, from the lattice positions before jitter: `surface` for points
//!   within less than one spacing of the boundary (the outer lattice
//!   layer), `clamped` for lattice x < 5 mm (the layers x = 0 and 2.5 mm at
//!   the default spacing; up to round-off of 10⁻⁹ h). Flags do not depend
//!   on the jitter.
//! - Material, at the jittered positions: E = 50 kPa, except 10 kPa for
//!   0.08 < x < 0.12 and 250 kPa for 0.15 < x < 0.18; ν = 0.3.
//! - Loads: [`Bar::load_cases`], 40 air streams (see there).
//! - Splits: a seeded 30/10 split of the load cases and a split by nozzle
//!   position (train x < 0.14 m).
//! - Observations: [`nearest_points`] and [`transfer_displacements`] move a
//!   2×-finer ground-truth cloud onto the coarse one; [`add_noise`] adds
//!   seeded Gaussian noise (σ = [`OBSERVATION_NOISE`]).

use geom_common::neighborhood::k_nearest_to;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

use crate::airstream::AirStream;
use crate::data::{DataError, DataResult, random_split};
use crate::material::LameField;
use crate::object::{ElasticObject, ObjectOptions};
use crate::warp::build_tree;

/// Bar length along x, m.
pub const LENGTH: f64 = 0.2;
/// Bar width along y and height along z, m.
pub const WIDTH: f64 = 0.04;
/// Default lattice spacing, m.
pub const SPACING: f64 = 0.0025;
/// Points with lattice x below this are clamped, m.
pub const CLAMP_LENGTH: f64 = 0.005;
/// Young's modulus outside the bands, Pa.
pub const YOUNG: f64 = 50e3;
/// The soft band (x range, m) and its Young's modulus, Pa.
pub const SOFT_BAND: (f64, f64, f64) = (0.08, 0.12, 10e3);
/// The stiff band (x range, m) and its Young's modulus, Pa.
pub const STIFF_BAND: (f64, f64, f64) = (0.15, 0.18, 250e3);
/// Poisson's ratio.
pub const POISSON: f64 = 0.3;
/// Number of load cases.
pub const NUM_LOAD_CASES: usize = 40;
/// Standard deviation of the observation noise, m (0.5 mm).
pub const OBSERVATION_NOISE: f64 = 5e-4;
/// Nozzle x below which a load case is in the training set of
/// [`nozzle_split`], m.
pub const NOZZLE_SPLIT_X: f64 = 0.14;

/// The ground-truth Young's modulus at `x` (the bands are open intervals).
pub fn young_modulus(x: f64) -> f64 {
    let (soft_lo, soft_hi, soft) = SOFT_BAND;
    let (stiff_lo, stiff_hi, stiff) = STIFF_BAND;
    if soft_lo < x && x < soft_hi {
        soft
    } else if stiff_lo < x && x < stiff_hi {
        stiff
    } else {
        YOUNG
    }
}

/// The sampled bar.
#[derive(Debug, Clone, PartialEq)]
pub struct Bar {
    /// Lattice spacing h, m.
    pub spacing: f64,
    /// Reference positions P₀ (jittered lattice), x fastest, then y, then z.
    pub positions: Vec<Vector3<f64>>,
    /// Points of the outer lattice layer.
    pub surface: Vec<bool>,
    /// Points with lattice x < [`CLAMP_LENGTH`].
    pub clamped: Vec<bool>,
    /// Outward unit normals of surface points (the normalised sum of the
    /// normals of the faces the lattice point lies on: bisectors on edges and
    /// corners), zero inside.
    pub normals: Vec<Vector3<f64>>,
    /// Ground-truth Young's modulus per point, Pa.
    pub young: Vec<f64>,
    /// Poisson's ratio (uniform).
    pub poisson: f64,
}

/// One air-stream load of the benchmark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadCase {
    /// The jet.
    pub stream: AirStream,
    /// Peak displacement the magnitude was chosen for, by Euler–Bernoulli
    /// beam theory on the homogeneous 50 kPa bar, m (a nominal value: the
    /// bands and shear make the true peak differ).
    pub nominal_peak: f64,
}

impl Bar {
    /// The bar's true field: `young` per point with the uniform `poisson`.
    ///
    /// # Errors
    /// The field's errors (not for the benchmark's own values).
    pub fn true_field(&self) -> crate::Result<LameField> {
        LameField::from_young_poisson(&self.young, &vec![self.poisson; self.len()])
    }

    /// The bar as an elastic object with `field` (default object options),
    /// its surface flags and its clamp fixed.
    ///
    /// # Errors
    /// The object's errors.
    pub fn clamped_object(&self, field: LameField) -> crate::Result<ElasticObject> {
        ElasticObject::try_new(self.positions.clone(), field, &ObjectOptions::default())?
            .with_surface(self.surface.clone())?
            .with_fixed(self.clamped.clone())
    }

    /// The bar at the default spacing and jitter.
    pub fn new(seed: u64) -> DataResult<Self> {
        Self::with_spacing(SPACING, 0.2, seed)
    }

    /// The bar sampled at `spacing` with jitter amplitude `jitter` (a fraction
    /// of the spacing, in [0, 0.5)), seeded with `seed`.
    pub fn with_spacing(spacing: f64, jitter: f64, seed: u64) -> DataResult<Self> {
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(DataError::InvalidParameter {
                name: "spacing",
                value: spacing.to_string(),
                reason: "must be finite and > 0",
            });
        }
        if !(jitter.is_finite() && (0.0..0.5).contains(&jitter)) {
            return Err(DataError::InvalidParameter {
                name: "jitter",
                value: jitter.to_string(),
                reason: "must lie in [0, 0.5) (a fraction of the spacing)",
            });
        }
        let sides = [LENGTH, WIDTH, WIDTH];
        let mut counts = [0usize; 3];
        for (axis, side) in sides.iter().enumerate() {
            let intervals = (side / spacing).round();
            if intervals < 1.0 || ((side / spacing) - intervals).abs() > 1e-6 * intervals {
                return Err(DataError::InvalidParameter {
                    name: "spacing",
                    value: spacing.to_string(),
                    reason: "must divide the bar's sides (0.2 m and 0.04 m) into whole intervals",
                });
            }
            counts[axis] = intervals as usize + 1;
        }
        let lower = Vector3::new(0.0, -WIDTH / 2.0, -WIDTH / 2.0);
        let step = Vector3::from_fn(|axis, _| sides[axis] / (counts[axis] - 1) as f64);
        let mut rng = Pcg64::seed_from_u64(seed);
        let n = counts.iter().product();
        let mut bar = Self {
            spacing,
            positions: Vec::with_capacity(n),
            surface: Vec::with_capacity(n),
            clamped: Vec::with_capacity(n),
            normals: Vec::with_capacity(n),
            young: Vec::with_capacity(n),
            poisson: POISSON,
        };
        for k in 0..counts[2] {
            for j in 0..counts[1] {
                for i in 0..counts[0] {
                    let index = [i, j, k];
                    let lattice =
                        lower + Vector3::from_fn(|axis, _| index[axis] as f64 * step[axis]);
                    let mut normal = Vector3::zeros();
                    let mut position = lattice;
                    for axis in 0..3 {
                        // Three draws per point always, so a point's offset
                        // depends only on the seed and its index.
                        let u: f64 = rng.random_range(-1.0..=1.0);
                        if index[axis] == 0 {
                            normal[axis] -= 1.0;
                        } else if index[axis] == counts[axis] - 1 {
                            normal[axis] += 1.0;
                        } else {
                            position[axis] += u * jitter * spacing;
                        }
                    }
                    let on_surface = normal != Vector3::zeros();
                    bar.positions.push(position);
                    bar.surface.push(on_surface);
                    bar.clamped.push(lattice.x < CLAMP_LENGTH - 1e-9 * spacing);
                    bar.normals.push(if on_surface {
                        normal.normalize()
                    } else {
                        normal
                    });
                    bar.young.push(young_modulus(position.x));
                }
            }
        }
        Ok(bar)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether the bar has no points (never, for a valid spacing).
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Point areas for the air stream: h² on surface points (V^{2/3} of
    /// the lattice cell volume V = h³), 0 inside.
    pub fn areas(&self) -> Vec<f64> {
        let area = self.spacing * self.spacing;
        self.surface
            .iter()
            .map(|&s| if s { area } else { 0.0 })
            .collect()
    }

    /// The force on every point under load case `case` (areas from
    /// [`Bar::areas`], the bar's exact normals).
    pub fn forces(&self, case: &LoadCase) -> DataResult<Vec<Vector3<f64>>> {
        case.stream
            .forces(&self.positions, &self.normals, &self.areas())
    }

    /// The 40 air-stream load cases, swept along the bar.
    ///
    /// Case k (0 ≤ k < 40) has its nozzle at x = 0.03 + 0.16 k/39 m, 30 mm
    /// from the bar: above the top face blowing down (−z) for even k, beside
    /// the face y = 0.02 blowing along −y for odd k. The jet has width
    /// σ = 10 mm and decay length 0.1 m. Its magnitude p₀ is chosen so that
    /// the total force F on the bar bends the homogeneous 50 kPa
    /// Euler–Bernoulli cantilever to a nominal tip deflection
    /// δₖ = 10 mm + 30 mm · ((7k) mod 40)/39, i.e. F = 6 E I δₖ / (a²(3ℓ − a))
    /// with a the nozzle x, ℓ = 0.2 m and I = w⁴/12; the scrambled order
    /// spreads 10–40 mm over both splits.
    pub fn load_cases(&self) -> DataResult<Vec<LoadCase>> {
        let areas = self.areas();
        let standoff = 0.03;
        let second_moment = WIDTH.powi(4) / 12.0;
        (0..NUM_LOAD_CASES)
            .map(|k| {
                let a = 0.03 + 0.16 * k as f64 / (NUM_LOAD_CASES - 1) as f64;
                let (nozzle, direction) = if k.is_multiple_of(2) {
                    (Vector3::new(a, 0.0, WIDTH / 2.0 + standoff), -Vector3::z())
                } else {
                    (Vector3::new(a, WIDTH / 2.0 + standoff, 0.0), -Vector3::y())
                };
                let unit = AirStream::try_new(nozzle, direction, 1.0, 0.01, 0.1)?;
                let unit_force: f64 = unit
                    .forces(&self.positions, &self.normals, &areas)?
                    .iter()
                    .map(|f| f.dot(&unit.direction))
                    .sum();
                let nominal_peak =
                    0.01 + 0.03 * ((7 * k) % NUM_LOAD_CASES) as f64 / (NUM_LOAD_CASES - 1) as f64;
                let force =
                    6.0 * YOUNG * second_moment * nominal_peak / (a * a * (3.0 * LENGTH - a));
                Ok(LoadCase {
                    stream: AirStream {
                        magnitude: force / unit_force,
                        ..unit
                    },
                    nominal_peak,
                })
            })
            .collect()
    }
}

/// The seeded 30/10 train/test split of the load cases
/// ([`random_split`] of 40 frames).
pub fn seeded_split(seed: u64) -> (Vec<usize>, Vec<usize>) {
    random_split(NUM_LOAD_CASES, 30, seed).expect("30 ≤ 40")
}

/// Train on the cases whose nozzle x is below [`NOZZLE_SPLIT_X`], test on
/// the rest (extrapolation along the bar).
pub fn nozzle_split(cases: &[LoadCase]) -> (Vec<usize>, Vec<usize>) {
    (0..cases.len()).partition(|&k| cases[k].stream.nozzle.x < NOZZLE_SPLIT_X)
}

/// For every point of `to`, the index of the nearest point of `from` (ties
/// to the smaller index). Fails if `from` is empty.
pub fn nearest_points(from: &[Vector3<f64>], to: &[Vector3<f64>]) -> DataResult<Vec<usize>> {
    if from.is_empty() {
        return Err(DataError::InvalidParameter {
            name: "from",
            value: "no points".into(),
            reason: "need a cloud to pick nearest points from",
        });
    }
    let tree = build_tree("from", from)?;
    Ok(to
        .par_iter()
        .map(|p| k_nearest_to(&tree, from, p, 1)[0].1)
        .collect())
}

/// Observations of a coarse cloud from a fine ground truth: each coarse
/// rest point moves by the displacement of its nearest fine rest point,
/// xᵢ + (y_j − X_j) with j = [`nearest_points`]`(fine_rest, coarse_rest)[i]`.
pub fn transfer_displacements(
    fine_rest: &[Vector3<f64>],
    fine_deformed: &[Vector3<f64>],
    coarse_rest: &[Vector3<f64>],
) -> DataResult<Vec<Vector3<f64>>> {
    if fine_deformed.len() != fine_rest.len() {
        return Err(DataError::LengthMismatch {
            name: "fine_deformed",
            found: fine_deformed.len(),
            expected: fine_rest.len(),
        });
    }
    let nearest = nearest_points(fine_rest, coarse_rest)?;
    Ok(coarse_rest
        .iter()
        .zip(nearest)
        .map(|(x, j)| x + (fine_deformed[j] - fine_rest[j]))
        .collect())
}

/// `positions` with independent Gaussian noise of standard deviation `sigma`
/// on every coordinate (Box–Muller on [`Pcg64`] seeded with `seed`).
pub fn add_noise(
    positions: &[Vector3<f64>],
    sigma: f64,
    seed: u64,
) -> DataResult<Vec<Vector3<f64>>> {
    if !(sigma.is_finite() && sigma >= 0.0) {
        return Err(DataError::InvalidParameter {
            name: "sigma",
            value: sigma.to_string(),
            reason: "must be finite and ≥ 0",
        });
    }
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut normal = move || {
        // u₁ ∈ (0, 1] keeps the logarithm finite.
        let u1: f64 = 1.0 - rng.random::<f64>();
        let u2: f64 = rng.random();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    };
    Ok(positions
        .iter()
        .map(|p| p + sigma * Vector3::new(normal(), normal(), normal()))
        .collect())
}
