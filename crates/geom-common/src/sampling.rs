//! Seeded sampling of mesh surfaces and volumes into point clouds.
//!
//! - [`sample_surface`]: uniform (area-weighted) random points on a mesh.
//! - [`sample_volume`]: a jittered grid of points inside a closed mesh,
//!   kept by a ray-crossing inside test ([`InsideTest`]) that is accelerated
//!   by a 2-D bin grid and treats rays through edges and vertices
//!   consistently.
//!
//! Both are deterministic: the same mesh, parameters and seed give
//! bit-identical clouds, independent of the number of threads.

use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::mesh::TriMesh;
use crate::point_cloud::PointCloud;

/// Name of the attribute holding, per surface sample, the index of the face
/// it lies on (as `f64`, exact below 2⁵³).
pub const FACE_ATTRIBUTE: &str = "face";

/// Name of the attribute holding, per volume sample, the volume it represents
/// (`spacing³`).
pub const VOLUME_ATTRIBUTE: &str = "volume";

/// Upper bound on the grid cells [`sample_volume`] visits, so that a spacing
/// far too small for the mesh fails instead of exhausting memory.
pub const MAX_VOLUME_CELLS: usize = 1 << 28;

/// `count` points uniformly distributed over the surface of `mesh`.
///
/// Each sample picks a face with probability proportional to its area (a
/// binary search in the cumulative areas) and a uniform point in it:
/// with `r₁, r₂` uniform in \[0, 1), `s = √r₁`, the point is
/// `(1 − s) a + s (1 − r₂) b + s r₂ c`. The generator is [`Pcg64`] seeded
/// with `seed`, three draws per sample.
///
/// The cloud carries the attribute [`FACE_ATTRIBUTE`] (`"face"`): the index
/// of the face each point lies on.
pub fn sample_surface(mesh: &TriMesh, count: usize, seed: u64) -> PointCloud {
    let mut cumulative = Vec::with_capacity(mesh.num_faces());
    let mut total = 0.0;
    for f in 0..mesh.num_faces() {
        total += mesh.face_area(f);
        cumulative.push(total);
    }
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut points = Vec::with_capacity(count);
    let mut face_of = Vec::with_capacity(count);
    for _ in 0..count {
        let target = total * rng.random::<f64>();
        // First face whose cumulative area exceeds the target; `min` guards
        // against round-off putting the target at the very end.
        let face = cumulative
            .partition_point(|&c| c <= target)
            .min(mesh.num_faces() - 1);
        let s = rng.random::<f64>().sqrt();
        let r2 = rng.random::<f64>();
        let [a, b, c] = mesh.faces()[face].map(|v| mesh.positions()[v]);
        points.push(a * (1.0 - s) + b * (s * (1.0 - r2)) + c * (s * r2));
        face_of.push(face as f64);
    }
    let mut cloud = PointCloud::try_new(points).expect("convex combinations of finite vertices");
    cloud
        .set_attribute(FACE_ATTRIBUTE, face_of)
        .expect("one face per point");
    cloud
}

/// Points inside the closed surface `mesh`, about one per `spacing³` of
/// volume: a jittered (stratified) grid.
///
/// The bounding box of the mesh is covered by cubes of edge `spacing`
/// starting at its minimum corner; each cube contributes one point, uniform
/// in the cube, kept if it lies inside the mesh ([`InsideTest`]). The
/// expected number of points is `volume / spacing³`. Two points may still be
/// arbitrarily close (across a cube face), but each cube holds at most one,
/// so the density is even at the scale of `spacing`. Cubes are visited x fastest, then y, then z; the candidate of
/// each cube is drawn from [`Pcg64`] seeded with `seed` (three draws per
/// cube, in that order) and the inside tests run in parallel, so the result
/// does not depend on the number of threads.
///
/// The cloud carries the attribute [`VOLUME_ATTRIBUTE`] (`"volume"`) equal
/// to `spacing³` for every point; its sum is an unbiased estimate of the
/// enclosed volume.
///
/// Fails with [`Error::NotClosed`] if the mesh has boundary edges, and with
/// [`Error::InvalidParameter`] if `spacing` is not finite and positive or
/// the grid would have more than [`MAX_VOLUME_CELLS`] cells.
pub fn sample_volume(mesh: &TriMesh, spacing: f64, seed: u64) -> Result<PointCloud> {
    let inside = InsideTest::try_new(mesh)?;
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(Error::InvalidParameter {
            name: "spacing",
            value: spacing.to_string(),
            reason: "must be finite and positive",
        });
    }
    let (lo, hi) = mesh.bounding_box();
    let extent = hi - lo;
    let cells = extent.map(|e| ((e / spacing).ceil() as usize).max(1));
    let num_cells = cells
        .iter()
        .try_fold(1usize, |acc, &n| acc.checked_mul(n))
        .filter(|&n| n <= MAX_VOLUME_CELLS);
    let Some(num_cells) = num_cells else {
        return Err(Error::InvalidParameter {
            name: "spacing",
            value: spacing.to_string(),
            reason: "too small for the mesh: the sampling grid would exceed MAX_VOLUME_CELLS cells",
        });
    };

    let mut rng = Pcg64::seed_from_u64(seed);
    let mut candidates = Vec::with_capacity(num_cells);
    for k in 0..cells.z {
        for j in 0..cells.y {
            for i in 0..cells.x {
                let cell = Vector3::new(i as f64, j as f64, k as f64);
                let jitter = Vector3::new(
                    rng.random::<f64>(),
                    rng.random::<f64>(),
                    rng.random::<f64>(),
                );
                candidates.push(lo + (cell + jitter) * spacing);
            }
        }
    }
    // `collect` on an indexed parallel iterator keeps the input order.
    let points: Vec<Vector3<f64>> = candidates
        .into_par_iter()
        .filter(|p| inside.contains(p))
        .collect();
    // Explicit products: `powi` may round differently when constant-folded.
    let volumes = vec![spacing * spacing * spacing; points.len()];
    let mut cloud = PointCloud::try_new(points).expect("finite grid points");
    cloud
        .set_attribute(VOLUME_ATTRIBUTE, volumes)
        .expect("one volume per point");
    Ok(cloud)
}

/// Point-in-solid queries for a closed mesh by counting signed crossings of
/// the ray from the query point towards +x.
///
/// Faces are projected onto the yz plane and binned into a uniform 2-D grid
/// of about one bin per face over the mesh's yz bounding box, so a query
/// tests only the faces whose projection's box covers its bin: for a
/// well-shaped mesh of F faces a query costs O(√F) in the worst column and
/// O(1) on average, instead of O(F).
///
/// A face crossed in front of the point counts +1 if its normal has a
/// positive x component and −1 otherwise; the point is inside when the sum
/// is non-zero (it is +1 inside an outward-oriented closed surface, −1 inside
/// an inward one). Rays through a projected edge or vertex are resolved by a
/// half-open ("top-left") rule, with each shared edge's orientation test
/// evaluated in one canonical vertex order, so every such point is counted
/// by exactly one of the faces around it and no crossing is lost or doubled.
#[derive(Debug, Clone)]
pub struct InsideTest {
    faces: Vec<[usize; 3]>,
    /// Per vertex, its (y, z) coordinates and its x coordinate.
    projected: Vec<Vector2<f64>>,
    xs: Vec<f64>,
    /// Lower corner of the bin grid in (y, z), bin extents and bin counts.
    origin: Vector2<f64>,
    bin_size: Vector2<f64>,
    bins: [usize; 2],
    /// The faces of bin `bz · bins[0] + by` (compressed rows).
    bin_offsets: Vec<usize>,
    bin_faces: Vec<usize>,
}

impl InsideTest {
    /// Prepares inside queries for `mesh`; fails with [`Error::NotClosed`]
    /// if it has boundary edges.
    pub fn try_new(mesh: &TriMesh) -> Result<Self> {
        let topology = mesh.topology();
        let boundary_edges = (0..topology.edges().len())
            .filter(|&e| topology.is_boundary_edge(e))
            .count();
        if boundary_edges > 0 {
            return Err(Error::NotClosed { boundary_edges });
        }
        let projected: Vec<Vector2<f64>> = mesh
            .positions()
            .iter()
            .map(|p| Vector2::new(p.y, p.z))
            .collect();
        let xs = mesh.positions().iter().map(|p| p.x).collect();
        let (lo, hi) = mesh.bounding_box();
        let origin = Vector2::new(lo.y, lo.z);
        let extent = Vector2::new(hi.y - lo.y, hi.z - lo.z);
        // About one bin per face, in proportion to the box's aspect ratio.
        let side = (extent.x * extent.y / mesh.num_faces() as f64).sqrt();
        let bins = [0, 1].map(|d| {
            if side > 0.0 {
                ((extent[d] / side).ceil() as usize).clamp(1, 4096)
            } else {
                1
            }
        });
        let bin_size = Vector2::new(
            (extent.x / bins[0] as f64).max(f64::MIN_POSITIVE),
            (extent.y / bins[1] as f64).max(f64::MIN_POSITIVE),
        );
        let mut test = Self {
            faces: mesh.faces().to_vec(),
            projected,
            xs,
            origin,
            bin_size,
            bins,
            bin_offsets: Vec::new(),
            bin_faces: Vec::new(),
        };
        test.fill_bins();
        Ok(test)
    }

    fn bin_range(&self, lo: Vector2<f64>, hi: Vector2<f64>) -> [[usize; 2]; 2] {
        [0, 1].map(|d| {
            let to_bin = |x: f64| {
                (((x - self.origin[d]) / self.bin_size[d]).floor().max(0.0) as usize)
                    .min(self.bins[d] - 1)
            };
            [to_bin(lo[d]), to_bin(hi[d])]
        })
    }

    fn fill_bins(&mut self) {
        let num_bins = self.bins[0] * self.bins[1];
        let ranges: Vec<[[usize; 2]; 2]> = self
            .faces
            .iter()
            .map(|tri| {
                let [a, b, c] = tri.map(|v| self.projected[v]);
                self.bin_range(a.inf(&b).inf(&c), a.sup(&b).sup(&c))
            })
            .collect();
        let mut offsets = vec![0usize; num_bins + 1];
        for [[y0, y1], [z0, z1]] in &ranges {
            for bz in *z0..=*z1 {
                for by in *y0..=*y1 {
                    offsets[bz * self.bins[0] + by + 1] += 1;
                }
            }
        }
        for b in 0..num_bins {
            offsets[b + 1] += offsets[b];
        }
        let mut cursor = offsets.clone();
        let mut indices = vec![0usize; offsets[num_bins]];
        for (face, [[y0, y1], [z0, z1]]) in ranges.iter().enumerate() {
            for bz in *z0..=*z1 {
                for by in *y0..=*y1 {
                    let bin = bz * self.bins[0] + by;
                    indices[cursor[bin]] = face;
                    cursor[bin] += 1;
                }
            }
        }
        self.bin_offsets = offsets;
        self.bin_faces = indices;
    }

    /// Whether `p` lies inside the mesh (points exactly on the surface may go
    /// either way).
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        let q = Vector2::new(p.y, p.z);
        let [[by, _], [bz, _]] = self.bin_range(q, q);
        let (outside_y, outside_z) = (
            q.x < self.origin.x || q.x > self.origin.x + self.bins[0] as f64 * self.bin_size.x,
            q.y < self.origin.y || q.y > self.origin.y + self.bins[1] as f64 * self.bin_size.y,
        );
        if outside_y || outside_z {
            return false;
        }
        let bin = bz * self.bins[0] + by;
        let winding: i32 = self.bin_faces[self.bin_offsets[bin]..self.bin_offsets[bin + 1]]
            .iter()
            .map(|&f| self.crossing(f, &q, p.x))
            .sum();
        winding != 0
    }

    /// The signed crossing of face `f` by the ray from `(x, q)` towards +x:
    /// ±1 by the sign of the face normal's x component, 0 if missed.
    fn crossing(&self, f: usize, q: &Vector2<f64>, x: f64) -> i32 {
        let tri = self.faces[f];
        // w[i]: orientation of q against the edge opposite local vertex i.
        let mut w = [0.0; 3];
        for (i, wi) in w.iter_mut().enumerate() {
            *wi = self.edge_function(tri[(i + 1) % 3], tri[(i + 2) % 3], q);
        }
        let [p0, p1, p2] = tri.map(|v| self.projected[v]);
        let area = orient(&p0, &p1, &p2);
        if area == 0.0 {
            // Edge-on to the ray direction: its neighbours account for it.
            return 0;
        }
        let sign = area.signum();
        for i in 0..3 {
            // Orient everything as if the projection were counter-clockwise.
            let wi = sign * w[i];
            if wi < 0.0 {
                return 0;
            }
            if wi == 0.0 {
                let (a, b) = (tri[(i + 1) % 3], tri[(i + 2) % 3]);
                let d = sign * (self.projected[b] - self.projected[a]);
                if !owns_edge(&d) {
                    return 0;
                }
            }
        }
        let total = w[0] + w[1] + w[2];
        let hit_x =
            (w[0] * self.xs[tri[0]] + w[1] * self.xs[tri[1]] + w[2] * self.xs[tri[2]]) / total;
        if hit_x > x { sign as i32 } else { 0 }
    }

    /// Orientation of `q` against the directed edge `a → b`, computed in the
    /// order of the smaller vertex index first so that the two faces of an
    /// edge see exactly opposite values.
    fn edge_function(&self, a: usize, b: usize, q: &Vector2<f64>) -> f64 {
        if a < b {
            orient(&self.projected[a], &self.projected[b], q)
        } else {
            -orient(&self.projected[b], &self.projected[a], q)
        }
    }
}

/// Twice the signed area of the triangle `(a, b, c)`: positive when
/// counter-clockwise.
fn orient(a: &Vector2<f64>, b: &Vector2<f64>, c: &Vector2<f64>) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

/// The half-open rule: a point on an edge belongs to the counter-clockwise
/// triangle whose edge direction `d` points "up", or "left" when horizontal.
/// Of the two opposite directions of a shared edge exactly one qualifies.
fn owns_edge(d: &Vector2<f64>) -> bool {
    d.y > 0.0 || (d.y == 0.0 && d.x < 0.0)
}
