//! Validated triangle meshes.
//!
//! A [`TriMesh`] owns vertex positions and faces, optional texture
//! coordinates (a garment's flat sewing pattern lives there), and its
//! [`MeshTopology`], built once at construction. Construction validates the
//! input; [`TriMesh::validate`] reports every problem without building.

use nalgebra::{Vector2, Vector3};

use crate::error::{Error, MeshProblem, Result};
use crate::topology::MeshTopology;

/// A face is degenerate when twice its area is below this fraction of its
/// longest edge squared, i.e. when the sine of its largest angle is below it.
/// Far below any triangle a simulation can use, far above round-off on
/// collinear input.
pub const DEGENERACY_TOLERANCE: f64 = 1e-12;

/// Texture coordinates with their own per-face-corner indexing (OBJ `vt`).
///
/// A sewn garment has one 3-D vertex where several pattern pieces meet, each
/// with its own 2-D position, so `faces` here index `uvs`, not the vertices.
#[derive(Debug, Clone, PartialEq)]
pub struct TexCoords {
    /// Texture-space positions.
    pub uvs: Vec<Vector2<f64>>,
    /// Per mesh face, the indices into `uvs` of its three corners.
    pub faces: Vec<[usize; 3]>,
}

/// Everything [`TriMesh::validate`] found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeshValidation {
    /// Defects that make the mesh unusable.
    pub problems: Vec<MeshProblem>,
    /// Vertices no face uses (a warning: they can be dropped).
    pub unreferenced_vertices: Vec<usize>,
}

impl MeshValidation {
    /// Whether no problem was found (unreferenced vertices are allowed).
    pub fn is_valid(&self) -> bool {
        self.problems.is_empty()
    }
}

/// A manifold, consistently oriented triangle mesh with finite coordinates
/// and no degenerate faces.
#[derive(Debug, Clone, PartialEq)]
pub struct TriMesh {
    positions: Vec<Vector3<f64>>,
    faces: Vec<[usize; 3]>,
    tex_coords: Option<TexCoords>,
    topology: MeshTopology,
}

impl TriMesh {
    /// Validates `positions` and `faces` and builds the topology.
    ///
    /// Fails with [`Error::InvalidMesh`] naming the first problem; unreferenced
    /// vertices are kept (see [`TriMesh::without_unreferenced_vertices`]).
    pub fn try_new(positions: Vec<Vector3<f64>>, faces: Vec<[usize; 3]>) -> Result<Self> {
        if faces.is_empty() {
            return Err(Error::EmptyMesh);
        }
        let validation = Self::validate(&positions, &faces);
        if let Some(problem) = validation.problems.first() {
            return Err(Error::InvalidMesh {
                problem: problem.clone(),
                num_problems: validation.problems.len(),
            });
        }
        let unreferenced = validation.unreferenced_vertices.len();
        if unreferenced > 0 {
            tracing::warn!("mesh has {unreferenced} unreferenced vertices");
        }
        let topology = MeshTopology::try_new(&faces, positions.len())
            .expect("validate() checked the topology");
        Ok(Self {
            positions,
            faces,
            tex_coords: None,
            topology,
        })
    }

    /// Attaches texture coordinates; `tex.faces` must have one entry per face
    /// with indices into `tex.uvs`.
    pub fn with_tex_coords(mut self, tex: TexCoords) -> Result<Self> {
        if tex.faces.len() != self.faces.len() {
            return Err(Error::AttributeLength {
                name: "texture coordinate faces".into(),
                len: tex.faces.len(),
                expected: self.faces.len(),
            });
        }
        for (face, corners) in tex.faces.iter().enumerate() {
            if let Some(&index) = corners.iter().find(|&&i| i >= tex.uvs.len()) {
                return Err(Error::InvalidMesh {
                    problem: MeshProblem::IndexOutOfRange {
                        face,
                        index,
                        num_vertices: tex.uvs.len(),
                    },
                    num_problems: 1,
                });
            }
        }
        if let Some((vertex, uv)) = tex
            .uvs
            .iter()
            .enumerate()
            .find(|(_, uv)| !uv.iter().all(|c| c.is_finite()))
        {
            return Err(Error::InvalidMesh {
                problem: MeshProblem::NonFiniteCoordinate {
                    vertex,
                    position: [uv.x, uv.y, 0.0],
                },
                num_problems: 1,
            });
        }
        self.tex_coords = Some(tex);
        Ok(self)
    }

    /// Every problem of a candidate mesh: non-finite coordinates, indices out
    /// of range, repeated and degenerate faces, non-manifold edges and vertices,
    /// inconsistent orientation; plus unreferenced vertices as a warning.
    ///
    /// Topological checks run only on faces that passed the per-face checks.
    pub fn validate(positions: &[Vector3<f64>], faces: &[[usize; 3]]) -> MeshValidation {
        let n = positions.len();
        let mut problems = Vec::new();
        for (vertex, p) in positions.iter().enumerate() {
            if !p.iter().all(|c| c.is_finite()) {
                problems.push(MeshProblem::NonFiniteCoordinate {
                    vertex,
                    position: [p.x, p.y, p.z],
                });
            }
        }
        let mut referenced = vec![false; n];
        let mut well_formed = true;
        for (face, tri) in faces.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&v| v >= n) {
                problems.push(MeshProblem::IndexOutOfRange {
                    face,
                    index,
                    num_vertices: n,
                });
                well_formed = false;
                continue;
            }
            for &v in tri {
                referenced[v] = true;
            }
            if tri[0] == tri[1] || tri[0] == tri[2] {
                problems.push(MeshProblem::RepeatedVertex {
                    face,
                    vertex: tri[0],
                });
                well_formed = false;
                continue;
            }
            if tri[1] == tri[2] {
                problems.push(MeshProblem::RepeatedVertex {
                    face,
                    vertex: tri[1],
                });
                well_formed = false;
                continue;
            }
            let [a, b, c] = tri.map(|v| positions[v]);
            let twice_area = (b - a).cross(&(c - a)).norm();
            let longest = (b - a)
                .norm_squared()
                .max((c - b).norm_squared())
                .max((a - c).norm_squared());
            // A NaN from non-finite corners compares false, so it is caught too.
            let clearly_positive = twice_area > DEGENERACY_TOLERANCE * longest;
            if !clearly_positive {
                problems.push(MeshProblem::DegenerateFace {
                    face,
                    area: 0.5 * twice_area,
                });
            }
        }
        if well_formed && let Err(topological) = MeshTopology::try_new(faces, n) {
            problems.extend(topological);
        }
        let unreferenced_vertices = (0..n).filter(|&v| !referenced[v]).collect();
        MeshValidation {
            problems,
            unreferenced_vertices,
        }
    }

    /// The mesh without vertices no face uses, and for each old vertex its new
    /// index (`None` if dropped).
    pub fn without_unreferenced_vertices(&self) -> (TriMesh, Vec<Option<usize>>) {
        let mut map = vec![None; self.positions.len()];
        let mut positions = Vec::new();
        for tri in &self.faces {
            for &v in tri {
                if map[v].is_none() {
                    map[v] = Some(usize::MAX);
                }
            }
        }
        for (v, slot) in map.iter_mut().enumerate() {
            if slot.is_some() {
                *slot = Some(positions.len());
                positions.push(self.positions[v]);
            }
        }
        let faces: Vec<[usize; 3]> = self
            .faces
            .iter()
            .map(|tri| tri.map(|v| map[v].expect("referenced")))
            .collect();
        let topology =
            MeshTopology::try_new(&faces, positions.len()).expect("relabelling keeps validity");
        let mesh = TriMesh {
            positions,
            faces,
            tex_coords: self.tex_coords.clone(),
            topology,
        };
        (mesh, map)
    }

    /// Vertex positions.
    pub fn positions(&self) -> &[Vector3<f64>] {
        &self.positions
    }

    /// Faces as counter-clockwise vertex triples (the normal is
    /// (v₁ − v₀) × (v₂ − v₀)).
    pub fn faces(&self) -> &[[usize; 3]] {
        &self.faces
    }

    /// Texture coordinates, if the mesh has them.
    pub fn tex_coords(&self) -> Option<&TexCoords> {
        self.tex_coords.as_ref()
    }

    /// The topology built at construction.
    pub fn topology(&self) -> &MeshTopology {
        &self.topology
    }

    /// Number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Number of faces.
    pub fn num_faces(&self) -> usize {
        self.faces.len()
    }

    /// Replaces the positions, keeping faces and topology; the new positions
    /// must be finite and as many as before.
    pub fn set_positions(&mut self, positions: Vec<Vector3<f64>>) -> Result<()> {
        if positions.len() != self.positions.len() {
            return Err(Error::AttributeLength {
                name: "positions".into(),
                len: positions.len(),
                expected: self.positions.len(),
            });
        }
        if let Some((vertex, p)) = positions
            .iter()
            .enumerate()
            .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
        {
            return Err(Error::InvalidMesh {
                problem: MeshProblem::NonFiniteCoordinate {
                    vertex,
                    position: [p.x, p.y, p.z],
                },
                num_problems: 1,
            });
        }
        self.positions = positions;
        Ok(())
    }

    /// Positions flattened as `[x₀, y₀, z₀, x₁, …]`, the DOF layout of the
    /// solvers.
    pub fn flat_positions(&self) -> Vec<f64> {
        self.positions
            .iter()
            .flat_map(|p| [p.x, p.y, p.z])
            .collect()
    }

    /// The mean length of the mesh's edges, each counted once.
    pub fn mean_edge_length(&self) -> f64 {
        let edges = self.topology().edges();
        edges
            .iter()
            .map(|&[a, b]| (self.positions[a] - self.positions[b]).norm())
            .sum::<f64>()
            / edges.len() as f64
    }

    /// The unnormalised normal (v₁ − v₀) × (v₂ − v₀) of face `f` (twice its
    /// area in length).
    pub fn face_area_normal(&self, f: usize) -> Vector3<f64> {
        let [a, b, c] = self.faces[f].map(|v| self.positions[v]);
        (b - a).cross(&(c - a))
    }

    /// Area of face `f`.
    pub fn face_area(&self, f: usize) -> f64 {
        0.5 * self.face_area_normal(f).norm()
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        (0..self.faces.len()).map(|f| self.face_area(f)).sum()
    }

    /// Axis-aligned bounding box `(min, max)` of the referenced vertices.
    pub fn bounding_box(&self) -> (Vector3<f64>, Vector3<f64>) {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for tri in &self.faces {
            for &v in tri {
                lo = lo.inf(&self.positions[v]);
                hi = hi.sup(&self.positions[v]);
            }
        }
        (lo, hi)
    }

    /// Signed enclosed volume (divergence theorem); positive for a closed mesh
    /// with outward normals. Meaningless on an open mesh.
    pub fn signed_volume(&self) -> f64 {
        self.faces
            .iter()
            .map(|tri| {
                let [a, b, c] = tri.map(|v| self.positions[v]);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }
}
