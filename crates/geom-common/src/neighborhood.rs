//! Neighbourhood queries: k nearest neighbours, radius, mesh k-ring.
//!
//! A [`Neighborhoods`] stores, for every point `i`, the list 𝒩ᵢ of its
//! neighbours `j ≠ i` (thesis §3.2 and §4.2.3) in compressed-sparse-row form:
//! `offsets[i]..offsets[i + 1]` indexes into one flat `indices` array.
//!
//! Every list is sorted by (distance to `i`, index), so ties, which are the
//! rule on lattices, are broken by the smaller index and results never depend
//! on the k-d tree's traversal order or on the number of rayon threads. The
//! point queries use Euclidean distance in the rest positions; the mesh
//! k-ring uses graph distance (number of edge hops).
//!
//! Per-neighbourhood data of other modules ([`crate::tangent_plane`],
//! [`crate::mls`]) is stored aligned with this layout: entry `e` of such an
//! array belongs to the pair `(i, indices[e])` for
//! `offsets[i] <= e < offsets[i + 1]`.

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Vector3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::topology::MeshTopology;

/// Relative enlargement of the squared search radius handed to the k-d tree.
///
/// The tree may round squared distances differently from
/// [`Vector3::norm_squared`] (SIMD, other summation order); asking it for a
/// slightly larger ball and filtering with our own distances makes the result
/// exactly the brute-force one. A few ulps would do; 1e-10 is far above them
/// and far below any spacing a simulation uses.
const RADIUS_SLACK: f64 = 1e-10;

/// For each point, its neighbours sorted by (distance, index), in CSR storage.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Neighborhoods {
    offsets: Vec<usize>,
    indices: Vec<usize>,
}

impl Neighborhoods {
    /// The `k` nearest other points of every point (thesis §4.2.3 uses
    /// `k = 6`), by Euclidean distance, ties broken by index.
    ///
    /// Queries run in parallel on the current rayon pool; the result does not
    /// depend on the number of threads.
    ///
    /// Fails with [`Error::DuplicatePoints`] if a point coincides with one of
    /// its `k` nearest neighbours (the pair with the smallest first index is
    /// reported), and with [`Error::TooFewNeighbours`] (point 0) if there are
    /// at most `k` points in all.
    ///
    /// # Panics
    /// If a coordinate is not finite or there are more than `u32::MAX` points.
    #[track_caller]
    pub fn k_nearest(points: &[Vector3<f64>], k: usize) -> Result<Self> {
        if k == 0 || points.is_empty() {
            return Ok(Self::empty(points.len()));
        }
        if points.len() <= k {
            return Err(Error::TooFewNeighbours {
                point: 0,
                found: points.len() - 1,
                required: k,
            });
        }
        let tree = build_tree(points);
        let count = NonZeroUsize::new(k + 1).expect("k + 1 > 0");
        let lists: Vec<Result<Vec<usize>>> = (0..points.len())
            .into_par_iter()
            .map(|i| {
                let query = points[i].into();
                // The k + 1 nearest by the tree's distances (the point itself
                // among them unless more than k + 1 points coincide) bound the
                // radius; the ball of that radius then holds every candidate,
                // including all points tied with the k-th.
                let nearest = tree
                    .query(&query)
                    .nearest_n::<SquaredEuclidean<f64>>(count)
                    .execute();
                let radius2 = nearest.iter().map(|r| r.distance).fold(0.0, f64::max);
                let mut candidates = ball(&tree, points, i, radius2);
                candidates.truncate(k);
                finish(i, candidates)
            })
            .collect();
        Self::from_results(lists)
    }

    /// All other points within Euclidean distance `radius` (inclusive) of each
    /// point, ties broken by index.
    ///
    /// Queries run in parallel; the result does not depend on the number of
    /// threads. Fails with [`Error::DuplicatePoints`] if two points coincide.
    ///
    /// # Panics
    /// If `radius` is negative or not finite, a coordinate is not finite, or
    /// there are more than `u32::MAX` points.
    #[track_caller]
    pub fn within_radius(points: &[Vector3<f64>], radius: f64) -> Result<Self> {
        assert!(
            radius.is_finite() && radius >= 0.0,
            "radius must be finite and non-negative, got {radius}"
        );
        if points.is_empty() {
            return Ok(Self::empty(0));
        }
        let tree = build_tree(points);
        let radius2 = radius * radius;
        let lists: Vec<Result<Vec<usize>>> = (0..points.len())
            .into_par_iter()
            .map(|i| {
                let mut candidates = ball(&tree, points, i, radius2);
                candidates.retain(|&(d2, _)| d2 <= radius2);
                finish(i, candidates)
            })
            .collect();
        Self::from_results(lists)
    }

    /// The vertices within `k` edge hops of each vertex (its k-ring), sorted by
    /// (hop count, index).
    ///
    /// Uses [`MeshTopology::vertex_neighbours`]; vertices no face uses get an
    /// empty neighbourhood. Positions are not consulted, so coincident
    /// vertices are not detected here (the MLS stencils reject zero rest
    /// offsets).
    pub fn mesh_k_ring(topology: &MeshTopology, k: usize) -> Self {
        Self::mesh_rings(topology, |_| k)
    }

    /// As [`Self::mesh_k_ring`], with `hops(v)` edge hops around vertex `v`
    /// (e.g. wider rings where the boundary cuts them).
    pub fn mesh_rings(topology: &MeshTopology, hops: impl Fn(usize) -> usize + Sync) -> Self {
        let n = topology.num_vertices();
        let lists: Vec<Vec<usize>> = (0..n)
            .into_par_iter()
            .map(|v| {
                let mut ring = Vec::new();
                let mut visited = std::collections::BTreeSet::from([v]);
                let mut frontier = vec![v];
                for _ in 0..hops(v) {
                    let mut next: Vec<usize> = frontier
                        .iter()
                        .flat_map(|&u| topology.vertex_neighbours(u).iter().copied())
                        .filter(|u| visited.insert(*u))
                        .collect();
                    if next.is_empty() {
                        break;
                    }
                    next.sort_unstable();
                    ring.extend_from_slice(&next);
                    frontier = next;
                }
                ring
            })
            .collect();
        Self::from_sorted_lists(lists)
    }

    /// Neighbourhoods given explicitly, one list per point, kept in the given
    /// order (callers choose the order; the other constructors sort by
    /// distance).
    ///
    /// # Panics
    /// If a list contains its own point, an index out of range or a repeated
    /// index.
    #[track_caller]
    pub fn from_lists(lists: Vec<Vec<usize>>) -> Self {
        let n = lists.len();
        for (i, list) in lists.iter().enumerate() {
            let mut seen = list.clone();
            seen.sort_unstable();
            assert!(
                seen.windows(2).all(|w| w[0] != w[1]),
                "neighbourhood {i} repeats an index: {list:?}"
            );
            assert!(
                list.iter().all(|&j| j != i && j < n),
                "neighbourhood {i} contains itself or an index ≥ {n}: {list:?}"
            );
        }
        Self::from_sorted_lists(lists)
    }

    /// Number of neighbourhoods (= number of points).
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The neighbours of point `i`, nearest first.
    pub fn neighbours(&self, i: usize) -> &[usize] {
        &self.indices[self.offsets[i]..self.offsets[i + 1]]
    }

    /// The CSR offsets: neighbourhood `i` is `indices()[offsets()[i]..offsets()[i + 1]]`.
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }

    /// All neighbour lists, concatenated.
    pub fn indices(&self) -> &[usize] {
        &self.indices
    }

    /// Total number of (point, neighbour) pairs.
    pub fn num_pairs(&self) -> usize {
        self.indices.len()
    }

    /// The largest neighbourhood size.
    pub fn max_len(&self) -> usize {
        self.offsets
            .windows(2)
            .map(|w| w[1] - w[0])
            .max()
            .unwrap_or(0)
    }

    /// Iterates over `(i, neighbours(i))`.
    pub fn iter(&self) -> Iter<'_> {
        Iter {
            neighbourhoods: self,
            next: 0,
        }
    }

    fn empty(n: usize) -> Self {
        Self {
            offsets: vec![0; n + 1],
            indices: Vec::new(),
        }
    }

    fn from_sorted_lists(lists: Vec<Vec<usize>>) -> Self {
        let mut offsets = Vec::with_capacity(lists.len() + 1);
        offsets.push(0);
        let mut indices = Vec::with_capacity(lists.iter().map(Vec::len).sum());
        for list in lists {
            indices.extend(list);
            offsets.push(indices.len());
        }
        Self { offsets, indices }
    }

    /// Collects per-point results, reporting the error of the lowest point.
    fn from_results(lists: Vec<Result<Vec<usize>>>) -> Result<Self> {
        let lists = lists.into_iter().collect::<Result<Vec<_>>>()?;
        Ok(Self::from_sorted_lists(lists))
    }
}

/// Iterator over `(point, neighbours)` of a [`Neighborhoods`].
#[derive(Debug, Clone)]
pub struct Iter<'a> {
    neighbourhoods: &'a Neighborhoods,
    next: usize,
}

impl<'a> Iterator for Iter<'a> {
    type Item = (usize, &'a [usize]);

    fn next(&mut self) -> Option<Self::Item> {
        let i = self.next;
        (i < self.neighbourhoods.len()).then(|| {
            self.next += 1;
            (i, self.neighbourhoods.neighbours(i))
        })
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.neighbourhoods.len() - self.next;
        (left, Some(left))
    }
}

impl ExactSizeIterator for Iter<'_> {}

impl<'a> IntoIterator for &'a Neighborhoods {
    type Item = (usize, &'a [usize]);
    type IntoIter = Iter<'a>;

    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

#[track_caller]
pub(crate) fn build_tree(points: &[Vector3<f64>]) -> ImmutableKdTree<f64, 3> {
    assert!(
        points.iter().all(|p| p.iter().all(|c| c.is_finite())),
        "neighbourhood queries need finite coordinates"
    );
    let coords: Vec<[f64; 3]> = points.iter().map(|p| (*p).into()).collect();
    ImmutableKdTree::new_from_slice(&coords)
        .expect("point indices must fit in u32 (kiddo's item type)")
}

/// The `k ≥ 1` points of `tree` (built from `points`) nearest to `query`,
/// as `(squared distance, index)` sorted lexicographically: ties at the
/// `k`-th distance go to the smaller indices, whatever the tree returns
/// among them. The `k + 1` nearest settle the `k` nearest unless the `k`-th
/// and the `(k + 1)`-th are (nearly) tied; only then is the ball of the
/// `k`-th distance searched for every tied point.
pub fn k_nearest_to(
    tree: &ImmutableKdTree<f64, 3>,
    points: &[Vector3<f64>],
    query: &Vector3<f64>,
    k: usize,
) -> Vec<(f64, usize)> {
    let q: [f64; 3] = (*query).into();
    let count = NonZeroUsize::new(k + 1).expect("k + 1 > 0");
    let mut found: Vec<(f64, usize)> = tree
        .query(&q)
        .nearest_n::<SquaredEuclidean<f64>>(count)
        .execute()
        .iter()
        .map(|r| r.item as usize)
        .map(|j| ((points[j] - query).norm_squared(), j))
        .collect();
    found.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    if found.len() > k && found[k - 1].0 >= found[k].0 * (1.0 - 2e-9) {
        found = ball_around(tree, points, query, found[k].0);
    }
    found.truncate(k);
    found
}

/// Points other than `i` within squared distance about `radius2` of point
/// `i` (a slightly larger ball, see [`RADIUS_SLACK`]), as
/// `(squared distance, index)` sorted lexicographically. Point `i` itself
/// is removed.
fn ball(
    tree: &ImmutableKdTree<f64, 3>,
    points: &[Vector3<f64>],
    i: usize,
    radius2: f64,
) -> Vec<(f64, usize)> {
    let mut found = ball_around(tree, points, &points[i], radius2);
    found.retain(|&(_, j)| j != i);
    found
}

/// Points within squared distance about `radius2` of `query` (a slightly
/// larger ball, see [`RADIUS_SLACK`]), as `(squared distance, index)`
/// sorted lexicographically, with our own distances.
fn ball_around(
    tree: &ImmutableKdTree<f64, 3>,
    points: &[Vector3<f64>],
    query: &Vector3<f64>,
    radius2: f64,
) -> Vec<(f64, usize)> {
    let q: [f64; 3] = (*query).into();
    let search = radius2 * (1.0 + RADIUS_SLACK) + f64::MIN_POSITIVE;
    let mut found: Vec<(f64, usize)> = tree
        .query(&q)
        .within::<SquaredEuclidean<f64>>(search)
        .unsorted()
        .execute()
        .into_iter()
        .map(|r| r.item as usize)
        .map(|j| ((points[j] - query).norm_squared(), j))
        .collect();
    found.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    found
}

/// Checks for coincident points and drops the distances.
fn finish(i: usize, candidates: Vec<(f64, usize)>) -> Result<Vec<usize>> {
    match candidates.first() {
        Some(&(0.0, j)) => Err(Error::DuplicatePoints {
            first: i.min(j),
            second: i.max(j),
        }),
        _ => Ok(candidates.into_iter().map(|(_, j)| j).collect()),
    }
}
