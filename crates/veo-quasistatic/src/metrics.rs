//! The evaluation of thesis Table 4.1: ℓ₂ distances between simulated and
//! observed surface points on the test frames.
//!
//! For frame t and surface point i, eₜ,ᵢ = ‖yₜ,ᵢ − x*ₜ,ᵢ‖. The table
//! reports
//! - `average`: the mean of eₜ,ᵢ over all surface points and all frames;
//! - `p95_of_frame_averages`: the 95th percentile of the per-frame averages
//!   ēₜ = meanᵢ eₜ,ᵢ, with linear interpolation between order statistics:
//!   for the sorted averages a₀ ≤ … ≤ a_{n−1}, position r = 0.95 (n − 1),
//!   value a_⌊r⌋ + (r − ⌊r⌋)(a_⌈r⌉ − a_⌊r⌋) (NumPy's default "linear");
//! - `maximum`: the largest eₜ,ᵢ.
//!
//! Every frame uses the same surface points, so `average` is also the mean
//! of the frame averages. Distances are in the units of the positions
//! (metres; the thesis prints millimetres).

use nalgebra::Vector3;

use crate::data::{DataError, DataResult};

/// The three columns of thesis Table 4.1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table41 {
    /// Mean distance per point per frame.
    pub average: f64,
    /// 95th percentile of the per-frame average distances.
    pub p95_of_frame_averages: f64,
    /// Largest distance of any point in any frame.
    pub maximum: f64,
}

/// eₜ,ᵢ = ‖yᵢ − x*ᵢ‖ for the points in `surface` of one frame, in that
/// order. Fails if the frames differ in length or an index is out of range.
pub fn frame_distances(
    simulated: &[Vector3<f64>],
    observed: &[Vector3<f64>],
    surface: &[usize],
) -> DataResult<Vec<f64>> {
    if observed.len() != simulated.len() {
        return Err(DataError::LengthMismatch {
            name: "observed",
            found: observed.len(),
            expected: simulated.len(),
        });
    }
    surface
        .iter()
        .map(|&i| {
            if i >= simulated.len() {
                return Err(DataError::InvalidParameter {
                    name: "surface",
                    value: i.to_string(),
                    reason: "surface index beyond the cloud",
                });
            }
            Ok((simulated[i] - observed[i]).norm())
        })
        .collect()
}

/// The 95th percentile of `values` with linear interpolation (module docs).
///
/// # Panics
/// If `values` is empty.
pub fn percentile_95(values: &[f64]) -> f64 {
    assert!(!values.is_empty(), "percentile of no values");
    let mut sorted = values.to_vec();
    sorted.sort_unstable_by(f64::total_cmp);
    let r = 0.95 * (sorted.len() - 1) as f64;
    let (lo, hi) = (r.floor() as usize, r.ceil() as usize);
    sorted[lo] + (r - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Table 4.1 for simulated and observed frames (one position list per
/// frame, both in the same frame order) on the points `surface`.
///
/// Fails if there are no frames or no surface points, if the two lists of
/// frames differ in length, or as [`frame_distances`].
pub fn table_4_1(
    simulated: &[Vec<Vector3<f64>>],
    observed: &[Vec<Vector3<f64>>],
    surface: &[usize],
) -> DataResult<Table41> {
    if observed.len() != simulated.len() {
        return Err(DataError::LengthMismatch {
            name: "observed frames",
            found: observed.len(),
            expected: simulated.len(),
        });
    }
    if simulated.is_empty() || surface.is_empty() {
        return Err(DataError::InvalidParameter {
            name: if simulated.is_empty() {
                "frames"
            } else {
                "surface"
            },
            value: "none".into(),
            reason: "Table 4.1 needs at least one frame and one surface point",
        });
    }
    let mut frame_averages = Vec::with_capacity(simulated.len());
    let mut maximum: f64 = 0.0;
    for (y, x) in simulated.iter().zip(observed) {
        let distances = frame_distances(y, x, surface)?;
        maximum = distances.iter().copied().fold(maximum, f64::max);
        frame_averages.push(distances.iter().sum::<f64>() / distances.len() as f64);
    }
    Ok(Table41 {
        average: frame_averages.iter().sum::<f64>() / frame_averages.len() as f64,
        p95_of_frame_averages: percentile_95(&frame_averages),
        maximum,
    })
}
