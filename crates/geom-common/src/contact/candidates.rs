//! Broad phase: the contact pairs of a triangle mesh that may come within a
//! distance of each other while the vertices move from `x0` to `x1`.
//!
//! Every vertex, edge and face gets the box around its positions at both
//! ends, grown by the distance; boxes are binned in a uniform grid whose
//! cell is the mean box size (coarser if the grid would have more than
//! eight cells per box). A vertex and a face that does not contain it,
//! or two edges without a common vertex, whose boxes overlap form a candidate
//! pair. The list is sorted, so it does not depend on the binning order.

use rayon::prelude::*;

use super::distance::{PairKind, squared_distance};

/// A contact pair: a vertex and a face `[p, a, b, c]`, or two edges
/// `[a, b, c, d]`, by global vertex index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ContactPair {
    /// Point–triangle or edge–edge.
    pub kind: PairKind,
    /// The four vertices, in the order of the kind.
    pub vertices: [usize; 4],
}

impl ContactPair {
    /// Vertex `v` and the face with vertices `face` (in the mesh's order).
    pub fn point_triangle(v: usize, face: [usize; 3]) -> Self {
        Self {
            kind: PairKind::PointTriangle,
            vertices: [v, face[0], face[1], face[2]],
        }
    }

    /// The pair's twelve coordinates in the flat positions `x`.
    pub fn coordinates(&self, x: &[f64]) -> [f64; 12] {
        std::array::from_fn(|i| x[3 * self.vertices[i / 3] + i % 3])
    }

    /// The pair's squared distance at `x`.
    pub fn squared_distance(&self, x: &[f64]) -> f64 {
        let a = self.coordinates(x);
        squared_distance(self.kind.classify(&a), &a)
    }
    /// The pair of edges `e0` and `e1` in one canonical order (each edge's
    /// vertices ascending, the smaller edge first), so that a pair found
    /// twice is one element.
    pub fn edge_edge(e0: [usize; 2], e1: [usize; 2]) -> Self {
        let sorted = |[a, b]: [usize; 2]| if a < b { [a, b] } else { [b, a] };
        let (e0, e1) = (sorted(e0), sorted(e1));
        let (first, second) = if e0 <= e1 { (e0, e1) } else { (e1, e0) };
        Self {
            kind: PairKind::EdgeEdge,
            vertices: [first[0], first[1], second[0], second[1]],
        }
    }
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

/// At most this many grid cells per binned box: a larger grid's cells are
/// made coarser.
const CELLS_PER_BOX: usize = 8;

/// A uniform grid over the binned boxes' extent; each cell lists the boxes
/// that cover it (compressed rows, built by counting).
struct Grid {
    origin: [f64; 3],
    cell: f64,
    dims: [usize; 3],
    starts: Vec<usize>,
    items: Vec<usize>,
}

impl Grid {
    fn new(boxes: &[Aabb], cell: f64) -> Self {
        let mut origin = [f64::INFINITY; 3];
        let mut top = [f64::NEG_INFINITY; 3];
        for b in boxes {
            for d in 0..3 {
                origin[d] = origin[d].min(b.min[d]);
                top[d] = top[d].max(b.max[d]);
            }
        }
        let mut cell = cell;
        let dims = loop {
            let dims = [0, 1, 2].map(|d| ((top[d] - origin[d]) / cell) as usize + 1);
            if dims.iter().product::<usize>() <= CELLS_PER_BOX * boxes.len().max(1) {
                break dims;
            }
            cell *= 2.0;
        };
        let mut grid = Grid {
            origin,
            cell,
            dims,
            starts: vec![0; dims.iter().product::<usize>() + 1],
            items: Vec::new(),
        };
        let mut counts = vec![0usize; grid.starts.len()];
        for b in boxes {
            grid.for_cells(b, |c| counts[c + 1] += 1);
        }
        for c in 1..counts.len() {
            counts[c] += counts[c - 1];
        }
        grid.starts.copy_from_slice(&counts);
        grid.items = vec![0; *counts.last().unwrap_or(&0)];
        for (i, b) in boxes.iter().enumerate() {
            let (starts, items) = (&mut counts, &mut grid.items);
            for_cells(&grid.origin, grid.cell, &grid.dims, b, |c| {
                items[starts[c]] = i;
                starts[c] += 1;
            });
        }
        grid
    }

    fn for_cells(&self, b: &Aabb, f: impl FnMut(usize)) {
        for_cells(&self.origin, self.cell, &self.dims, b, f);
    }

    /// Indices of the binned boxes in the cells `b` covers, sorted.
    fn near(&self, b: &Aabb, out: &mut Vec<usize>) {
        out.clear();
        self.for_cells(b, |c| {
            out.extend_from_slice(&self.items[self.starts[c]..self.starts[c + 1]])
        });
        out.sort_unstable();
        out.dedup();
    }
}

/// Calls `f` on the index of every cell of the grid (`origin`, `cell`,
/// `dims`) that box `b` covers; cells outside the grid are skipped.
fn for_cells(origin: &[f64; 3], cell: f64, dims: &[usize; 3], b: &Aabb, mut f: impl FnMut(usize)) {
    let index = |x: f64, d: usize| ((x - origin[d]) / cell).floor();
    let lo = [0, 1, 2].map(|d| index(b.min[d], d).max(0.0) as usize);
    let hi = [0, 1, 2].map(|d| (index(b.max[d], d) as isize).min(dims[d] as isize - 1));
    if (0..3).any(|d| hi[d] < lo[d] as isize) {
        return;
    }
    let hi = hi.map(|h| h as usize);
    for k in lo[2]..=hi[2] {
        for j in lo[1]..=hi[1] {
            for i in lo[0]..=hi[0] {
                f(i + dims[0] * (j + dims[1] * k));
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
    let face_grid = Grid::new(&face_boxes, cell);
    let mut pairs = near_pairs(&face_grid, &vertex_boxes, |v, f| {
        (!faces[f].contains(&v) && vertex_boxes[v].overlaps(&face_boxes[f]))
            .then(|| ContactPair::point_triangle(v, faces[f]))
    });
    let edge_grid = Grid::new(&edge_boxes, cell);
    pairs.extend(near_pairs(&edge_grid, &edge_boxes, |e, g| {
        let [a, b] = edges[e];
        (g > e
            && !edges[g].contains(&a)
            && !edges[g].contains(&b)
            && edge_boxes[e].overlaps(&edge_boxes[g]))
        .then(|| ContactPair::edge_edge(edges[e], edges[g]))
    }));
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
    let edge_boxes: Vec<Aabb> = edges.iter().map(|e| Aabb::around(e, x, x, grow)).collect();
    let grid = Grid::new(&face_boxes, cell);
    let mut out = near_pairs(&grid, &edge_boxes, |e, f| {
        (!faces[f].iter().any(|v| edges[e].contains(v)) && edge_boxes[e].overlaps(&face_boxes[f]))
            .then_some((e, f))
    });
    out.sort_unstable();
    out
}

/// For every box `i` of `queries`, in parallel, `pair(i, j)` for each box
/// `j` binned in `grid` near it, where that is `Some`. Each thread reuses one
/// query buffer; the order of the result depends on the threads' splits, so
/// callers sort it.
fn near_pairs<T: Send>(
    grid: &Grid,
    queries: &[Aabb],
    pair: impl Fn(usize, usize) -> Option<T> + Sync,
) -> Vec<T> {
    queries
        .par_iter()
        .enumerate()
        .fold(
            || (Vec::new(), Vec::new()),
            |(mut near, mut out), (i, q)| {
                grid.near(q, &mut near);
                out.extend(near.iter().filter_map(|&j| pair(i, j)));
                (near, out)
            },
        )
        .map(|(_, out)| out)
        .reduce(Vec::new, |mut a, b| {
            a.extend(b);
            a
        })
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
