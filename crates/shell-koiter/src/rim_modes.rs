//! Lobes of a curling sheet's rim (thesis §2.7.3, Fig. 2.11): a drying paper
//! annulus lifts its outer boundary into an n-sided polygon, and n falls as
//! one metastable shape gives way to the next.
//!
//! The lobes are measured as Fourier modes of the rim's height above the
//! sheet's best-fit plane. The rim is the longest boundary loop of the rest
//! mesh, parametrised by its rest arc length s ∈ [0, L), so a mode is a
//! material pattern: mode n lifts n points of the rest rim, evenly spaced.

use geom_common::TriMesh;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use crate::error::{Result, ShellError};

/// The outer rim of a rest mesh, with the quadrature of its Fourier modes.
#[derive(Debug, Clone)]
pub struct Rim {
    /// Vertices of the loop, in order.
    vertices: Vec<usize>,
    /// 2π s_k / L of each vertex.
    phases: Vec<f64>,
    /// Trapezoid weights: half the rest lengths of the two adjacent segments.
    weights: Vec<f64>,
    /// Rest length L of the loop.
    length: f64,
}

impl Rim {
    /// The longest boundary loop of `rest` by rest length: the outer rim of
    /// a disk or an annulus. Fails with [`ShellError::NoBoundary`] on a
    /// closed mesh.
    pub fn outer(rest: &TriMesh) -> Result<Self> {
        let p = rest.positions();
        let loop_lengths = |l: &[usize]| -> Vec<f64> {
            (0..l.len())
                .map(|k| (p[l[(k + 1) % l.len()]] - p[l[k]]).norm())
                .collect()
        };
        let (vertices, segments) = rest
            .topology()
            .boundary_loops()
            .iter()
            .map(|l| (l.clone(), loop_lengths(l)))
            .max_by(|a, b| a.1.iter().sum::<f64>().total_cmp(&b.1.iter().sum()))
            .ok_or(ShellError::NoBoundary)?;
        let length: f64 = segments.iter().sum();
        let n = vertices.len();
        let mut phases = Vec::with_capacity(n);
        let mut s = 0.0;
        for seg in &segments {
            phases.push(std::f64::consts::TAU * s / length);
            s += seg;
        }
        let weights = (0..n)
            .map(|k| 0.5 * (segments[(k + n - 1) % n] + segments[k]))
            .collect();
        Ok(Self {
            vertices,
            phases,
            weights,
            length,
        })
    }

    /// The rim's vertices, in loop order.
    pub fn vertices(&self) -> &[usize] {
        &self.vertices
    }

    /// Amplitudes A₀ … A_max_mode (in length units) of the rim's height h(s)
    /// above the best-fit plane of all positions `x` (x, y, z per vertex):
    /// h(s) ≈ A₀ + Σₙ Aₙ cos(2πn s/L − φₙ), with
    /// Aₙ = (2/L) |∫ h(s) e^{−2πi n s/L} ds| (A₀ without the 2) by the
    /// trapezoid rule. The plane is the least-squares plane through all
    /// vertices (the normal is the covariance's eigenvector of the smallest
    /// eigenvalue), so the amplitudes do not change under rigid motions.
    pub fn modes(&self, x: &[f64], max_mode: usize) -> RimModes {
        let points = || x.chunks_exact(3).map(|c| Vector3::new(c[0], c[1], c[2]));
        let count = (x.len() / 3).max(1) as f64;
        let centroid = points().sum::<Vector3<f64>>() / count;
        let covariance = points().fold(Matrix3::zeros(), |acc, p| {
            let d = p - centroid;
            acc + d * d.transpose()
        });
        let eigen = SymmetricEigen::new(covariance);
        let normal = eigen
            .eigenvectors
            .column(eigen.eigenvalues.imin())
            .into_owned();
        let heights: Vec<f64> = self
            .vertices
            .iter()
            .map(|&v| (Vector3::new(x[3 * v], x[3 * v + 1], x[3 * v + 2]) - centroid).dot(&normal))
            .collect();
        let amplitudes = (0..=max_mode)
            .map(|n| {
                let (mut re, mut im) = (0.0, 0.0);
                for ((&h, &w), &phase) in heights.iter().zip(&self.weights).zip(&self.phases) {
                    let (sin, cos) = (n as f64 * phase).sin_cos();
                    re += w * h * cos;
                    im += w * h * sin;
                }
                let scale = if n == 0 { 1.0 } else { 2.0 } / self.length;
                scale * re.hypot(im)
            })
            .collect();
        RimModes { amplitudes }
    }
}

/// Fourier amplitudes of a rim's height ([`Rim::modes`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RimModes {
    /// Aₙ for n = 0 … max_mode.
    pub amplitudes: Vec<f64>,
}

impl RimModes {
    /// The mode n ≥ `lowest` with the largest amplitude, and that amplitude;
    /// `None` if no mode is that high. Mode 1 is a tilt of the rim against
    /// the sheet's plane and mode 2 a saddle or a roll about one axis, so an
    /// n-gon shows as `dominant(2)` = n ≥ 3.
    pub fn dominant(&self, lowest: usize) -> Option<(usize, f64)> {
        self.amplitudes
            .iter()
            .copied()
            .enumerate()
            .skip(lowest)
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }
}
