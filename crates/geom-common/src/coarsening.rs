//! A coarse subset of a point cloud and the interpolation from it to every
//! point: the [`Prolongation`] of a [`crate::two_level::TwoLevel`]
//! preconditioner built from the geometry alone.
//!
//! The coarse points are one point per occupied cell of a cubic grid of side
//! `cell` (the point nearest the cell's centre, ties by index), so their
//! spacing is about `cell` whatever the sampling. Every point then
//! interpolates the `k` nearest coarse points by linear moving least
//! squares: with offsets $d_q = (x_q - x_p)/R$ and weights
//! $w_q = (1 - \|d_q\|^2)^2$, $R = 1.5 \max_q \|x_q - x_p\|$ (so the farthest
//! coarse point keeps a weight),
//! $$\phi_q = w_q\,[1, d_q^\top]\,M^{-1} e_1, \qquad
//!   M = \sum_q w_q\,[1, d_q^\top]^\top [1, d_q^\top].$$
//! The weights reproduce affine fields exactly ($\sum_q \phi_q = 1$,
//! $\sum_q \phi_q x_q = x_p$), so the coarse space holds every rigid motion
//! and uniform strain of the cloud.

use std::collections::HashMap;

use nalgebra::{Matrix4, Vector3, Vector4};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::neighborhood::{build_tree, k_nearest_to};
use crate::two_level::Prolongation;

/// Condition number of the moment matrix $M$ above which a point's coarse
/// neighbours count as coplanar.
const MAX_CONDITION: f64 = 1e10;

/// A point whose `k` nearest coarse points are coplanar takes `2k`, `4k`, …,
/// up to this many times `k`.
const MAX_GROWTH: usize = 8;

/// Indices (increasing) of one point per occupied grid cell of side `cell`:
/// the one nearest the cell's centre, ties broken by the smaller index.
///
/// # Errors
/// [`Error::InvalidParameter`] if `cell` is not positive and finite,
/// [`Error::NonFinite`] for a non-finite coordinate (`index` = the point).
pub fn grid_subsample(points: &[Vector3<f64>], cell: f64) -> Result<Vec<usize>> {
    if !(cell > 0.0 && cell.is_finite()) {
        return Err(Error::InvalidParameter {
            name: "cell",
            value: cell.to_string(),
            reason: "the coarse grid's cell must be positive and finite",
        });
    }
    if let Some(index) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(Error::NonFinite {
            what: "point coordinate",
            index,
        });
    }
    let mut best: HashMap<[i64; 3], (f64, usize)> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        let key = p.map(|c| (c / cell).floor() as i64);
        let centre = key.map(|k| (k as f64 + 0.5) * cell);
        let d = (p - centre).norm_squared();
        let entry = best.entry([key.x, key.y, key.z]).or_insert((d, i));
        if d < entry.0 {
            *entry = (d, i);
        }
    }
    let mut coarse: Vec<usize> = best.into_values().map(|(_, i)| i).collect();
    coarse.sort_unstable();
    Ok(coarse)
}

/// The linear MLS interpolation (module docs) from the points `coarse` (indices
/// into `points`) to every point, each from its `k` nearest coarse points
/// (ties by index), or from its `2k`, `4k`, … nearest (up to `8k`) where
/// the nearer ones are coplanar.
///
/// # Errors
/// - [`Error::TooFewNeighbours`] if `k < 4` or there are fewer than `k`
///   coarse points (a linear fit in 3D needs four);
/// - [`Error::SingularMoment`] if a point's `8k` nearest coarse points are
///   still coplanar (the first such point);
/// - [`Error::InvalidParameter`] for a coarse index out of range.
pub fn linear_prolongation(
    points: &[Vector3<f64>],
    coarse: &[usize],
    k: usize,
) -> Result<Prolongation> {
    if k < 4 || coarse.len() < k {
        return Err(Error::TooFewNeighbours {
            point: 0,
            found: coarse.len().min(k),
            required: 4.max(k),
        });
    }
    if let Some(&c) = coarse.iter().find(|&&c| c >= points.len()) {
        return Err(Error::InvalidParameter {
            name: "coarse",
            value: c.to_string(),
            reason: "coarse indices must be below the number of points",
        });
    }
    let coarse_points: Vec<Vector3<f64>> = coarse.iter().map(|&c| points[c]).collect();
    let tree = build_tree(&coarse_points);
    let rows: Vec<Result<Vec<(usize, f64)>>> = points
        .par_iter()
        .enumerate()
        .map(|(p, x)| {
            // k nearest, doubled while they are too flat for the fit (a
            // face of the cloud whose coarse points lie in one plane).
            let mut count = k;
            loop {
                let nearest = k_nearest_to(&tree, &coarse_points, x, count);
                match interpolation_row(p, x, &coarse_points, &nearest) {
                    Err(Error::SingularMoment { .. })
                        if count < MAX_GROWTH * k && count < coarse.len() =>
                    {
                        count = (2 * count).min(coarse.len());
                    }
                    row => return row,
                }
            }
        })
        .collect();
    let mut offsets = vec![0];
    let (mut indices, mut weights) = (Vec::new(), Vec::new());
    for row in rows {
        for (q, w) in row? {
            indices.push(q);
            weights.push(w);
        }
        offsets.push(indices.len());
    }
    Prolongation::new(coarse.len(), offsets, indices, weights)
}

/// The weights $\phi_q$ of point `p` at `x` over its nearest coarse points.
fn interpolation_row(
    p: usize,
    x: &Vector3<f64>,
    coarse_points: &[Vector3<f64>],
    nearest: &[(f64, usize)],
) -> Result<Vec<(usize, f64)>> {
    let radius = 1.5 * nearest.iter().map(|n| n.0).fold(0.0, f64::max).sqrt();
    let basis = |q: usize| {
        let d = (coarse_points[q] - x) / radius;
        (
            Vector4::new(1.0, d.x, d.y, d.z),
            (1.0 - d.norm_squared()).powi(2),
        )
    };
    let mut moment = Matrix4::zeros();
    for &(_, q) in nearest {
        let (b, w) = basis(q);
        moment += b * b.transpose() * w;
    }
    let singular = |condition| Error::SingularMoment {
        point: p,
        condition,
    };
    let eigenvalues = moment.symmetric_eigenvalues();
    let (min, max) = (eigenvalues.min(), eigenvalues.max());
    if !(min > 0.0 && max <= MAX_CONDITION * min) {
        return Err(singular(if min > 0.0 { max / min } else { f64::INFINITY }));
    }
    let c = moment
        .cholesky()
        .ok_or_else(|| singular(f64::INFINITY))?
        .solve(&Vector4::x());
    Ok(nearest
        .iter()
        .map(|&(_, q)| {
            let (b, w) = basis(q);
            (q, w * b.dot(&c))
        })
        .collect())
}
