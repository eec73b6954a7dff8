//! MLS weights `wⱼ` of the neighbours of a point.
//!
//! A weight is any [`WeightFn`]: a closure `|i, j, rest_offset| -> f64`, the
//! per-point masses of thesis §3.3 ([`PointWeights`]), constant weights
//! ([`Uniform`]), or a compactly supported distance kernel
//! ([`WendlandWeights`], the distance weighting of thesis §4.2.3).
//! Weights must be finite and non-negative; F does not change when all
//! weights of a neighbourhood are scaled by one factor.

use nalgebra::SVector;

use crate::tangent_plane::RestCoordinates;

/// The weight `wⱼ` of neighbour `neighbour` in the neighbourhood of `point`,
/// given its rest coordinates `Xⱼⁱ`.
pub trait WeightFn<const D: usize>: Sync {
    /// The weight; must be finite and ≥ 0.
    fn weight(&self, point: usize, neighbour: usize, rest_offset: &SVector<f64, D>) -> f64;
}

impl<const D: usize, F> WeightFn<D> for F
where
    F: Fn(usize, usize, &SVector<f64, D>) -> f64 + Sync,
{
    fn weight(&self, point: usize, neighbour: usize, rest_offset: &SVector<f64, D>) -> f64 {
        self(point, neighbour, rest_offset)
    }
}

/// All weights 1: plain least squares.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Uniform;

impl<const D: usize> WeightFn<D> for Uniform {
    fn weight(&self, _: usize, _: usize, _: &SVector<f64, D>) -> f64 {
        1.0
    }
}

/// `wⱼ = values[j]`, one value per point, e.g. the lumped masses `mⱼ` of
/// thesis §3.3 (`W = diag(mⱼ)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointWeights<'a>(pub &'a [f64]);

impl<const D: usize> WeightFn<D> for PointWeights<'_> {
    fn weight(&self, _: usize, neighbour: usize, _: &SVector<f64, D>) -> f64 {
        self.0[neighbour]
    }
}

/// Wendland's C² kernel `φ(q) = (1 − q)⁴ (4q + 1)` for `q = ‖Xⱼⁱ‖ / hᵢ < 1`,
/// with a support `hᵢ` per neighbourhood.
///
/// `hᵢ = support_scale · maxⱼ ‖Xⱼⁱ‖` with `support_scale > 1`, so the
/// farthest neighbour keeps a positive weight. (A support equal to the
/// farthest distance would give it weight 0 and make `X W Xᵀ` singular when
/// a neighbourhood has exactly D neighbours.) With the default scale 1.5 the
/// farthest neighbour weighs `φ(2/3) ≈ 0.045` of the centre value 1.
#[derive(Debug, Clone, PartialEq)]
pub struct WendlandWeights {
    supports: Vec<f64>,
}

impl WendlandWeights {
    /// The default `support_scale`.
    pub const DEFAULT_SUPPORT_SCALE: f64 = 1.5;

    /// Supports scaled from the farthest neighbour of each neighbourhood.
    ///
    /// # Panics
    /// If `support_scale` is not finite or not greater than 1.
    #[track_caller]
    pub fn new<const D: usize>(rest: &RestCoordinates<D>, support_scale: f64) -> Self {
        assert!(
            support_scale.is_finite() && support_scale > 1.0,
            "support_scale must be finite and > 1, got {support_scale}"
        );
        let supports = (0..rest.len())
            .map(|i| {
                let farthest = rest
                    .coordinates(i)
                    .iter()
                    .map(|x| x.norm())
                    .fold(0.0, f64::max);
                support_scale * farthest
            })
            .collect();
        Self { supports }
    }

    /// The support radius `hᵢ` of neighbourhood `i`.
    pub fn support(&self, i: usize) -> f64 {
        self.supports[i]
    }

    /// The kernel profile `φ(q)`: `(1 − q)⁴ (4q + 1)` on `[0, 1)`, else 0.
    pub fn profile(q: f64) -> f64 {
        if q < 1.0 {
            (1.0 - q).powi(4) * (4.0 * q + 1.0)
        } else {
            0.0
        }
    }
}

impl<const D: usize> WeightFn<D> for WendlandWeights {
    fn weight(&self, point: usize, _: usize, rest_offset: &SVector<f64, D>) -> f64 {
        let h = self.supports[point];
        if h > 0.0 {
            Self::profile(rest_offset.norm() / h)
        } else {
            // Only reachable when every offset vanishes, which the stencil
            // builder reports as coincident points first.
            1.0
        }
    }
}
