//! Broad phase: the contact pairs of a triangle mesh that may come within a
//! distance of each other while the vertices move from `x0` to `x1`.
//!
//! Every vertex, edge and face gets the box around its positions at both
//! ends, grown by the distance; boxes are binned in a uniform hash grid whose
//! cell is the mean box size. A vertex and a face that does not contain it,
//! or two edges without a common vertex, whose boxes overlap form a candidate
//! pair. The list is sorted, so it does not depend on the binning order.

use std::collections::HashMap;

use super::distance::PairKind;

/// A contact pair: a vertex and a face `[p, a, b, c]`, or two edges
/// `[a, b, c, d]`, by global vertex index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ContactPair {
    /// Point–triangle or edge–edge.
    pub kind: PairKind,
    /// The four vertices, in the order of the kind.
    pub vertices: [usize; 4],
}

#[derive(Clone, Copy)]
struct Aabb {
    min: [f64; 3],
    max: [f64; 3],
}

impl Aabb {
    fn around(vertices: &[usize], x0: &[f64], x1: &[f64], grow: f64) -> Self {
        let mut b = Aabb {
            min: [f64::INFINITY; 3],
            max: [f64::NEG_INFINITY; 3],
        };
        for &v in vertices {
            for x in [x0, x1] {
                for d in 0..3 {
                    b.min[d] = b.min[d].min(x[3 * v + d] - grow);
                    b.max[d] = b.max[d].max(x[3 * v + d] + grow);
                }
            }
        }
        b
    }

    fn overlaps(&self, other: &Aabb) -> bool {
        (0..3).all(|d| self.min[d] <= other.max[d] && other.min[d] <= self.max[d])
    }
}

/// A uniform grid of boxes, hashed by integer cell.
struct Grid {
    cell: f64,
    bins: HashMap<[i64; 3], Vec<usize>>,
}

impl Grid {
    fn new(boxes: &[Aabb], cell: f64) -> Self {
        let mut bins: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
        for (i, b) in boxes.iter().enumerate() {
            for_cells(cell, b, |key| bins.entry(key).or_default().push(i));
        }
        Grid { cell, bins }
    }

    /// Indices of the boxes binned in the cells `b` covers, sorted.
    fn near(&self, b: &Aabb, out: &mut Vec<usize>) {
        out.clear();
        for_cells(self.cell, b, |key| {
            if let Some(bin) = self.bins.get(&key) {
                out.extend_from_slice(bin);
            }
        });
        out.sort_unstable();
        out.dedup();
    }
}

/// Calls `f` on every cell of size `cell` that box `b` covers.
fn for_cells(cell: f64, b: &Aabb, mut f: impl FnMut([i64; 3])) {
    let lo = b.min.map(|m| (m / cell).floor() as i64);
    let hi = b.max.map(|m| (m / cell).floor() as i64);
    for i in lo[0]..=hi[0] {
        for j in lo[1]..=hi[1] {
            for k in lo[2]..=hi[2] {
                f([i, j, k]);
            }
        }
    }
}

/// The point–triangle and edge–edge pairs of the mesh (`faces`, `edges`)
/// whose boxes, swept from `x0` to `x1` (flat positions) and grown by
/// `distance`, overlap; sorted, without pairs that share a vertex.
pub fn candidate_pairs(
    faces: &[[usize; 3]],
    edges: &[[usize; 2]],
    x0: &[f64],
    x1: &[f64],
    distance: f64,
) -> Vec<ContactPair> {
    let num_vertices = x0.len() / 3;
    let vertex_boxes: Vec<Aabb> = (0..num_vertices)
        .map(|v| Aabb::around(&[v], x0, x1, distance))
        .collect();
    let face_boxes: Vec<Aabb> = faces
        .iter()
        .map(|f| Aabb::around(f, x0, x1, distance))
        .collect();
    let edge_boxes: Vec<Aabb> = edges
        .iter()
        .map(|e| Aabb::around(e, x0, x1, distance))
        .collect();
    let cell = mean_extent(&face_boxes).max(mean_extent(&edge_boxes));
    if !(cell.is_finite() && cell > 0.0) {
        return Vec::new();
    }
    let mut pairs = Vec::new();
    let mut near = Vec::new();
    let face_grid = Grid::new(&face_boxes, cell);
    for (v, vb) in vertex_boxes.iter().enumerate() {
        face_grid.near(vb, &mut near);
        for &f in &near {
            let [a, b, c] = faces[f];
            if v != a && v != b && v != c && vb.overlaps(&face_boxes[f]) {
                pairs.push(ContactPair {
                    kind: PairKind::PointTriangle,
                    vertices: [v, a, b, c],
                });
            }
        }
    }
    let edge_grid = Grid::new(&edge_boxes, cell);
    for (e, eb) in edge_boxes.iter().enumerate() {
        edge_grid.near(eb, &mut near);
        let [a, b] = edges[e];
        for &g in near.iter().filter(|&&g| g > e) {
            let [c, d] = edges[g];
            if a != c && a != d && b != c && b != d && eb.overlaps(&edge_boxes[g]) {
                pairs.push(ContactPair {
                    kind: PairKind::EdgeEdge,
                    vertices: [a, b, c, d],
                });
            }
        }
    }
    pairs.sort_unstable();
    pairs
}

/// The (edge, face) index pairs without a common vertex whose boxes at `x`,
/// grown by `grow`, overlap; sorted.
pub(super) fn overlapping_edge_faces(
    faces: &[[usize; 3]],
    edges: &[[usize; 2]],
    x: &[f64],
    grow: f64,
) -> Vec<(usize, usize)> {
    let face_boxes: Vec<Aabb> = faces.iter().map(|f| Aabb::around(f, x, x, grow)).collect();
    let cell = mean_extent(&face_boxes);
    if !(cell.is_finite() && cell > 0.0) {
        return Vec::new();
    }
    let grid = Grid::new(&face_boxes, cell);
    let mut near = Vec::new();
    let mut out = Vec::new();
    for (e, edge) in edges.iter().enumerate() {
        let eb = Aabb::around(edge, x, x, grow);
        grid.near(&eb, &mut near);
        for &f in &near {
            if !faces[f].iter().any(|v| edge.contains(v)) && eb.overlaps(&face_boxes[f]) {
                out.push((e, f));
            }
        }
    }
    out
}

/// The mean of the boxes' largest side.
fn mean_extent(boxes: &[Aabb]) -> f64 {
    if boxes.is_empty() {
        return 0.0;
    }
    boxes
        .iter()
        .map(|b| (0..3).map(|d| b.max[d] - b.min[d]).fold(0.0, f64::max))
        .sum::<f64>()
        / boxes.len() as f64
}
