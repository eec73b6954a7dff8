mod determinism;
mod diffusion;
mod diffusion_mass;
mod director;
mod disk_to_sphere;
mod dynamics;
mod environment;
mod ground;
mod growth;
mod hinge;
mod koiter_energy;
mod rim_modes;
mod self_contact;
mod step_solver;

use nalgebra::{Rotation3, Vector3};

/// Positions `x` (x, y, z per vertex) moved rigidly: rotated, then shifted.
fn rigidly_moved(x: &[f64], rotation: Rotation3<f64>, shift: Vector3<f64>) -> Vec<f64> {
    x.chunks_exact(3)
        .flat_map(|c| {
            let p = rotation * Vector3::new(c[0], c[1], c[2]) + shift;
            [p.x, p.y, p.z]
        })
        .collect()
}
