//! Shared fixtures: small jittered blocks of points, clamped at x = 0.

mod energy;
mod errors;
mod forward;
mod learning;
mod neo_hookean;
mod two_level;

use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use veo_quasistatic::{
    ElasticObject, ForwardOptions, LameField, LameParameters, Loads, ObjectOptions, Observation,
    Simulator,
};

/// An `nx × ny × nz` lattice of spacing 1 with each coordinate jittered
/// uniformly by ±`jitter`.
pub fn block(nx: usize, ny: usize, nz: usize, jitter: f64, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut points = Vec::with_capacity(nx * ny * nz);
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let mut p = Vector3::new(i as f64, j as f64, k as f64);
                for c in p.iter_mut() {
                    *c += rng.random_range(-jitter..jitter);
                }
                points.push(p);
            }
        }
    }
    points
}

/// A random deformation gradient near the identity with det > 0.
pub fn random_f(seed: u64, amplitude: f64) -> Matrix3<f64> {
    let mut rng = Pcg64::seed_from_u64(seed);
    Matrix3::from_fn(|i, j| f64::from(u8::from(i == j)) + rng.random_range(-amplitude..amplitude))
}

/// A random rotation.
pub fn random_rotation(seed: u64) -> Rotation3<f64> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    Rotation3::new(axis.normalize() * rng.random_range(0.3..2.5))
}

/// The homogeneous field μ = λ = 1 on `n` points.
pub fn unit_lame(n: usize) -> LameField {
    LameField::homogeneous(
        n,
        LameParameters {
            mu: 1.0,
            lambda: 1.0,
        },
    )
    .unwrap()
}

/// A block object with μ = λ = 1, the points with x < 0.5 fixed.
pub fn clamped_block(nx: usize, ny: usize, nz: usize, seed: u64) -> ElasticObject {
    let points = block(nx, ny, nz, 0.15, seed);
    let fixed = points.iter().map(|p| p.x < 0.5).collect();
    let lame = unit_lame(points.len());
    ElasticObject::try_new(points, lame, &ObjectOptions::default())
        .unwrap()
        .with_fixed(fixed)
        .unwrap()
}

/// Tight tolerances, so that adjoint gradients are accurate.
pub fn tight() -> ForwardOptions {
    ForwardOptions {
        relative_tolerance: 1e-10,
        absolute_tolerance: 1e-13,
        ..ForwardOptions::default()
    }
}

/// Forces on the free end (x > nx − 1.5): `pull` along x and `bend`
/// along z per point.
pub fn end_forces(sim: &Simulator, pull: f64, bend: f64) -> Vec<Vector3<f64>> {
    let x_max = sim
        .object()
        .rest_positions()
        .iter()
        .map(|p| p.x)
        .fold(f64::MIN, f64::max);
    sim.object()
        .rest_positions()
        .iter()
        .map(|p| {
            if p.x > x_max - 1.0 {
                Vector3::new(pull, 0.0, bend)
            } else {
                Vector3::zeros()
            }
        })
        .collect()
}

/// One observation per frame: frame `t` has forces `forces[t]`, no targets,
/// and observed positions `observed[t]`.
pub fn observations<'a>(
    forces: &'a [Vec<Vector3<f64>>],
    observed: &'a [Vec<Vector3<f64>>],
) -> Vec<Observation<'a>> {
    forces
        .iter()
        .zip(observed)
        .enumerate()
        .map(|(frame, (f, y))| Observation {
            frame,
            observed: y,
            loads: Loads {
                forces: f,
                targets: &[],
            },
        })
        .collect()
}
