//! The backward warp of thesis eq. 4.14: sample points in deformed space
//! back to the canonical (reference) space, by inverse distance weighting
//! of the offsets of the K = 5 nearest deformed points (thesis §4.2.5).
//!
//! With reference points xₛ⁰ (P₀), deformed points yₛᵈ (S_d) and offsets
//! dₛᵇ = xₛ⁰ − yₛᵈ, a sample point pᵈ maps to
//!
//! $$\mathbf p^c = \mathbf p^d + \sum_{s\in\mathcal N}
//! \frac{w_s}{\sum_{s'\in\mathcal N} w_{s'}}\,\mathbf d^b_s,\qquad
//! w_s = w'_s - \min_{s'\in\mathcal N} w'_{s'},\quad
//! w'_s = \lVert\mathbf p^d - \mathbf y^d_s\rVert^{-1},$$
//!
//! where 𝒩 are the K nearest deformed points of pᵈ (ties broken by the
//! smaller index). Subtracting the smallest weight gives the farthest
//! neighbour weight zero, so the warp is continuous where the neighbour
//! set changes. Two cases the formula leaves open:
//! - pᵈ on a deformed point yₛᵈ (w'ₛ = ∞): pᶜ = xₛ⁰ exactly;
//! - all K neighbours equidistant (every wₛ = 0): the offsets are averaged
//!   with equal weights.
//!
//! Rigid translations are reproduced exactly (all offsets are equal and
//! the weights sum to one), and the warp of an undeformed cloud is the
//! identity.

use geom_common::neighborhood::k_nearest_to;
use kiddo::ImmutableKdTree;
use nalgebra::Vector3;
use rayon::prelude::*;

use crate::data::{DataError, DataResult};

/// Neighbours of thesis eq. 4.14.
pub const WARP_NEIGHBOURS: usize = 5;

/// The backward warp from a deformed cloud S_d to the reference cloud P₀.
#[derive(Debug)]
pub struct Warp {
    tree: ImmutableKdTree<f64, 3>,
    deformed: Vec<Vector3<f64>>,
    offsets: Vec<Vector3<f64>>,
    k: usize,
}

impl Warp {
    /// The warp of eq. 4.14 with K = [`WARP_NEIGHBOURS`].
    pub fn new(reference: &[Vector3<f64>], deformed: &[Vector3<f64>]) -> DataResult<Self> {
        Self::with_neighbours(reference, deformed, WARP_NEIGHBOURS)
    }

    /// The warp with `k` neighbours (all points if there are fewer).
    ///
    /// Fails if the clouds differ in length, are empty, have a non-finite
    /// coordinate, or `k = 0`.
    pub fn with_neighbours(
        reference: &[Vector3<f64>],
        deformed: &[Vector3<f64>],
        k: usize,
    ) -> DataResult<Self> {
        if deformed.len() != reference.len() {
            return Err(DataError::LengthMismatch {
                name: "deformed",
                found: deformed.len(),
                expected: reference.len(),
            });
        }
        if reference.is_empty() || k == 0 {
            return Err(DataError::InvalidParameter {
                name: if k == 0 { "k" } else { "reference" },
                value: if k == 0 {
                    "0".into()
                } else {
                    "no points".into()
                },
                reason: "the warp needs at least one point and one neighbour",
            });
        }
        for (name, cloud) in [("reference", reference), ("deformed", deformed)] {
            if let Some((point, p)) = cloud
                .iter()
                .enumerate()
                .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
            {
                return Err(DataError::NonFinitePoint {
                    name,
                    point,
                    value: [p.x, p.y, p.z],
                });
            }
        }
        let tree = build_tree("deformed", deformed)?;
        Ok(Self {
            tree,
            deformed: deformed.to_vec(),
            offsets: reference.iter().zip(deformed).map(|(x, y)| x - y).collect(),
            k: k.min(reference.len()),
        })
    }

    /// pᶜ of eq. 4.14 for a deformed-space sample `p`.
    pub fn warp(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let nearest: Vec<(f64, usize)> = k_nearest_to(&self.tree, &self.deformed, p, self.k)
            .into_iter()
            .map(|(d2, s)| (d2.sqrt(), s))
            .collect();
        let (closest, s0) = nearest[0];
        if closest == 0.0 {
            return p + self.offsets[s0];
        }
        // w'ₛ = 1/‖p − yₛ‖ decreases along the sorted list; its minimum is
        // the last entry.
        let w_min = 1.0 / nearest[nearest.len() - 1].0;
        let mut total = 0.0;
        let mut offset = Vector3::zeros();
        for &(distance, s) in &nearest {
            let w = 1.0 / distance - w_min;
            total += w;
            offset += w * self.offsets[s];
        }
        if total > 0.0 {
            p + offset / total
        } else {
            let mean = nearest
                .iter()
                .map(|&(_, s)| self.offsets[s])
                .sum::<Vector3<f64>>()
                / nearest.len() as f64;
            p + mean
        }
    }

    /// [`Warp::warp`] of every sample, in parallel.
    pub fn warp_all(&self, samples: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        samples.par_iter().map(|p| self.warp(p)).collect()
    }

    /// Distance from `p` to the nearest deformed point; the renderer sets
    /// the opacity to zero beyond a threshold of it (thesis §4.2.5).
    pub fn distance_to_cloud(&self, p: &Vector3<f64>) -> f64 {
        k_nearest_to(&self.tree, &self.deformed, p, 1)[0].0.sqrt()
    }

    /// [`Warp::warp`] of `p` if it lies within `max_distance` of the
    /// deformed cloud, else `None` (empty space).
    pub fn warp_within(&self, p: &Vector3<f64>, max_distance: f64) -> Option<Vector3<f64>> {
        (self.distance_to_cloud(p) <= max_distance).then(|| self.warp(p))
    }
}

/// A k-d tree of `points`; fails beyond kiddo's `u32` indices.
pub(crate) fn build_tree(
    name: &'static str,
    points: &[Vector3<f64>],
) -> DataResult<ImmutableKdTree<f64, 3>> {
    let coords: Vec<[f64; 3]> = points.iter().map(|p| (*p).into()).collect();
    ImmutableKdTree::new_from_slice(&coords).map_err(|_| DataError::InvalidParameter {
        name,
        value: points.len().to_string(),
        reason: "too many points for the k-d tree (u32 indices)",
    })
}
