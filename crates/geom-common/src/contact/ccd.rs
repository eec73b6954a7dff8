//! Additive continuous collision detection (Li, Kaufman and Jiang 2021,
//! "Codimensional Incremental Potential Contact", Algorithm 1).
//!
//! Along the straight path x + t·dx a pair's distance can shrink no faster
//! than l_p = max ‖dx‖ over its point (or first edge) plus max ‖dx‖ over its
//! triangle (or second edge), once the pair's mean motion is removed. So
//! from a gap g the pair cannot touch before t + g/l_p. The query advances
//! by such conservative steps, each 0.9 of the bound, and stops when the
//! gap has closed to a tenth of its start: the time returned is safe (no
//! contact before it) and never more than ten times too early.

use super::distance::{PairKind, squared_distance};

/// The gap is allowed to close to this fraction of its starting value.
const KEPT_GAP: f64 = 0.1;
/// Each advance is this fraction of the conservative bound.
const ADVANCE: f64 = 0.9;
/// Advances after which the query gives up and returns the time reached
/// (still safe).
const MAX_ADVANCES: usize = 10_000;

/// The time t ∈ [0, `t_max`] up to which the pair `x` (its four points,
/// flat) moving along `dx` keeps its distance above `thickness` (conservative;
/// see the module doc). Returns `t_max` when no contact is found before it,
/// 0 when the pair already is within `thickness`.
pub fn additive_ccd(
    kind: PairKind,
    x: &[f64; 12],
    dx: &[f64; 12],
    thickness: f64,
    t_max: f64,
) -> f64 {
    let mut relative = *dx;
    for d in 0..3 {
        let mean = (0..4).map(|k| dx[3 * k + d]).sum::<f64>() / 4.0;
        for k in 0..4 {
            relative[3 * k + d] -= mean;
        }
    }
    let speed = |k: usize| {
        (relative[3 * k].powi(2) + relative[3 * k + 1].powi(2) + relative[3 * k + 2].powi(2)).sqrt()
    };
    let bound = match kind {
        PairKind::PointTriangle => speed(0) + speed(1).max(speed(2)).max(speed(3)),
        PairKind::EdgeEdge => speed(0).max(speed(1)) + speed(2).max(speed(3)),
    };
    let gap_at = |t: f64| {
        let moved: [f64; 12] = std::array::from_fn(|i| x[i] + t * relative[i]);
        squared_distance(kind.classify(&moved), &moved).sqrt() - thickness
    };
    let start_gap = gap_at(0.0);
    if start_gap <= 0.0 {
        return 0.0;
    }
    if bound == 0.0 {
        return t_max;
    }
    let stop_gap = KEPT_GAP * start_gap;
    // The first advance cannot close more than (1 − KEPT_GAP) of the gap, so
    // it needs no check; later ones stop before the gap falls below a tenth.
    let (mut t, mut advance) = (0.0, (1.0 - KEPT_GAP) * start_gap / bound);
    for k in 0..MAX_ADVANCES {
        let next = t + advance;
        if next >= t_max {
            return t_max;
        }
        let gap = gap_at(next);
        if k > 0 && gap < stop_gap {
            return t;
        }
        t = next;
        advance = ADVANCE * gap / bound;
    }
    t
}
