//! Connectivity of a manifold triangle mesh, built once from its faces.
//!
//! Conventions (those of the mid-edge shell stencil):
//! - Local edge `i` of a face `[v0, v1, v2]` is the edge *opposite* local vertex
//!   `i`, i.e. it joins `v[(i + 1) % 3]` and `v[(i + 2) % 3]`.
//! - Edges are stored once, as `[a, b]` with `a < b`, sorted lexicographically.
//! - Across local edge `i` of face `f` lies at most one neighbouring face; the
//!   vertex of that face not on the edge is the *opposite vertex* of the stencil.
//!   `None` marks a boundary edge.

use crate::error::MeshProblem;

/// Edges, incidences and boundary loops of a manifold, consistently oriented
/// triangle mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshTopology {
    num_vertices: usize,
    edges: Vec<[usize; 2]>,
    edge_faces: Vec<[Option<usize>; 2]>,
    face_edges: Vec<[usize; 3]>,
    face_neighbours: Vec<[Option<usize>; 3]>,
    opposite_vertices: Vec<[Option<usize>; 3]>,
    boundary_loops: Vec<Vec<usize>>,
    vertex_face_offsets: Vec<usize>,
    vertex_face_indices: Vec<usize>,
    vertex_neighbour_offsets: Vec<usize>,
    vertex_neighbour_indices: Vec<usize>,
    num_components: usize,
}

/// One face corner seen from the edge opposite it: the edge `(from, to)` as the
/// face traverses it, the face and the local index of the corner.
#[derive(Clone, Copy)]
struct HalfEdge {
    key: [usize; 2],
    face: usize,
    local: usize,
    forward: bool,
}

impl MeshTopology {
    /// Builds the topology of `faces` over `num_vertices` vertices.
    ///
    /// Face indices must already be in range and free of repeats (checked by
    /// [`crate::TriMesh::validate`]). Returns every non-manifold edge,
    /// inconsistently oriented edge and non-manifold vertex as problems; the
    /// topology is only returned when there are none.
    pub fn try_new(faces: &[[usize; 3]], num_vertices: usize) -> Result<Self, Vec<MeshProblem>> {
        let mut problems = Vec::new();
        let mut half_edges: Vec<HalfEdge> = Vec::with_capacity(3 * faces.len());
        for (face, tri) in faces.iter().enumerate() {
            for local in 0..3 {
                let (from, to) = (tri[(local + 1) % 3], tri[(local + 2) % 3]);
                half_edges.push(HalfEdge {
                    key: [from.min(to), from.max(to)],
                    face,
                    local,
                    forward: from < to,
                });
            }
        }
        half_edges.sort_unstable_by_key(|h| (h.key, h.face, h.local));

        let mut edges = Vec::new();
        let mut edge_faces = Vec::new();
        let mut face_edges = vec![[usize::MAX; 3]; faces.len()];
        let mut face_neighbours = vec![[None; 3]; faces.len()];
        let mut opposite_vertices = vec![[None; 3]; faces.len()];
        for group in half_edges.chunk_by(|a, b| a.key == b.key) {
            let edge = edges.len();
            edges.push(group[0].key);
            for h in group {
                face_edges[h.face][h.local] = edge;
            }
            match group {
                [_] => edge_faces.push([Some(group[0].face), None]),
                [h0, h1] => {
                    edge_faces.push([Some(h0.face), Some(h1.face)]);
                    if h0.forward == h1.forward {
                        problems.push(MeshProblem::InconsistentOrientation {
                            edge: h0.key,
                            faces: [h0.face, h1.face],
                        });
                    }
                    for (a, b) in [(h0, h1), (h1, h0)] {
                        face_neighbours[a.face][a.local] = Some(b.face);
                        opposite_vertices[a.face][a.local] = Some(faces[b.face][b.local]);
                    }
                }
                _ => {
                    edge_faces.push([Some(group[0].face), Some(group[1].face)]);
                    problems.push(MeshProblem::NonManifoldEdge {
                        edge: group[0].key,
                        faces: group.iter().map(|h| h.face).collect(),
                    });
                }
            }
        }

        let (vertex_face_offsets, vertex_face_indices) = vertex_faces_csr(faces, num_vertices);
        // Fans are only meaningful where every edge is manifold.
        if problems.is_empty() {
            for vertex in 0..num_vertices {
                let around = &vertex_face_indices
                    [vertex_face_offsets[vertex]..vertex_face_offsets[vertex + 1]];
                let fans = count_fans(vertex, around, faces, &face_neighbours);
                if fans > 1 {
                    problems.push(MeshProblem::NonManifoldVertex { vertex, fans });
                }
            }
        }
        if !problems.is_empty() {
            return Err(problems);
        }

        let boundary_loops = boundary_loops(faces, &face_neighbours, num_vertices);
        let (vertex_neighbour_offsets, vertex_neighbour_indices) =
            vertex_neighbours_csr(&edges, num_vertices);
        let num_components = count_components(faces.len(), &face_neighbours);
        Ok(Self {
            num_vertices,
            edges,
            edge_faces,
            face_edges,
            face_neighbours,
            opposite_vertices,
            boundary_loops,
            vertex_face_offsets,
            vertex_face_indices,
            vertex_neighbour_offsets,
            vertex_neighbour_indices,
            num_components,
        })
    }

    /// Unique edges `[a, b]`, `a < b`, in lexicographic order.
    pub fn edges(&self) -> &[[usize; 2]] {
        &self.edges
    }

    /// The one or two faces of each edge; the second is `None` on the boundary.
    pub fn edge_faces(&self) -> &[[Option<usize>; 2]] {
        &self.edge_faces
    }

    /// Whether edge `e` lies on the boundary.
    pub fn is_boundary_edge(&self, e: usize) -> bool {
        self.edge_faces[e][1].is_none()
    }

    /// Per face, the indices of its three edges; local edge `i` is opposite
    /// local vertex `i`.
    pub fn face_edges(&self) -> &[[usize; 3]] {
        &self.face_edges
    }

    /// Per face, the face across each local edge (`None` on the boundary).
    pub fn face_neighbours(&self) -> &[[Option<usize>; 3]] {
        &self.face_neighbours
    }

    /// Per face, the vertex across each local edge in the neighbouring face
    /// (`None` on the boundary): the mid-edge bending stencil.
    pub fn opposite_vertices(&self) -> &[[Option<usize>; 3]] {
        &self.opposite_vertices
    }

    /// Boundary loops as vertex cycles, each traversed in the direction of its
    /// faces' orientation and starting at its smallest vertex; loops are sorted
    /// by that vertex.
    pub fn boundary_loops(&self) -> &[Vec<usize>] {
        &self.boundary_loops
    }

    /// Per vertex, whether it lies on a boundary loop.
    pub fn boundary_vertices(&self) -> Vec<bool> {
        let mut on_boundary = vec![false; self.num_vertices()];
        for &v in self.boundary_loops.iter().flatten() {
            on_boundary[v] = true;
        }
        on_boundary
    }

    /// The faces containing vertex `v`, in increasing order.
    pub fn vertex_faces(&self, v: usize) -> &[usize] {
        &self.vertex_face_indices[self.vertex_face_offsets[v]..self.vertex_face_offsets[v + 1]]
    }

    /// The vertices sharing an edge with vertex `v`, in increasing order.
    pub fn vertex_neighbours(&self, v: usize) -> &[usize] {
        &self.vertex_neighbour_indices
            [self.vertex_neighbour_offsets[v]..self.vertex_neighbour_offsets[v + 1]]
    }

    /// Number of vertices the topology was built over (referenced or not).
    pub fn num_vertices(&self) -> usize {
        self.num_vertices
    }

    /// Number of vertices used by at least one face.
    pub fn num_referenced_vertices(&self) -> usize {
        (0..self.num_vertices)
            .filter(|&v| !self.vertex_faces(v).is_empty())
            .count()
    }

    /// Number of edge-connected components of faces.
    pub fn num_components(&self) -> usize {
        self.num_components
    }

    /// Euler characteristic χ = V − E + F over the referenced vertices.
    pub fn euler_characteristic(&self) -> i64 {
        self.num_referenced_vertices() as i64 - self.edges.len() as i64
            + self.face_edges.len() as i64
    }

    /// Total genus Σ g_c over the components, from χ = Σ (2 − 2 g_c − b_c)
    /// (the mesh is orientable, as validated).
    pub fn genus(&self) -> i64 {
        (2 * self.num_components as i64
            - self.euler_characteristic()
            - self.boundary_loops.len() as i64)
            / 2
    }
}

fn vertex_faces_csr(faces: &[[usize; 3]], num_vertices: usize) -> (Vec<usize>, Vec<usize>) {
    let mut offsets = vec![0usize; num_vertices + 1];
    for tri in faces {
        for &v in tri {
            offsets[v + 1] += 1;
        }
    }
    for v in 0..num_vertices {
        offsets[v + 1] += offsets[v];
    }
    let mut cursor = offsets.clone();
    let mut indices = vec![0usize; offsets[num_vertices]];
    for (face, tri) in faces.iter().enumerate() {
        for &v in tri {
            indices[cursor[v]] = face;
            cursor[v] += 1;
        }
    }
    (offsets, indices)
}

fn vertex_neighbours_csr(edges: &[[usize; 2]], num_vertices: usize) -> (Vec<usize>, Vec<usize>) {
    let mut offsets = vec![0usize; num_vertices + 1];
    for &[a, b] in edges {
        offsets[a + 1] += 1;
        offsets[b + 1] += 1;
    }
    for v in 0..num_vertices {
        offsets[v + 1] += offsets[v];
    }
    let mut cursor = offsets.clone();
    let mut indices = vec![0usize; offsets[num_vertices]];
    for &[a, b] in edges {
        indices[cursor[a]] = b;
        cursor[a] += 1;
        indices[cursor[b]] = a;
        cursor[b] += 1;
    }
    for v in 0..num_vertices {
        indices[offsets[v]..offsets[v + 1]].sort_unstable();
    }
    (offsets, indices)
}

/// Number of fans around `vertex`: classes of its faces connected through
/// edges that contain `vertex`.
fn count_fans(
    vertex: usize,
    around: &[usize],
    faces: &[[usize; 3]],
    face_neighbours: &[[Option<usize>; 3]],
) -> usize {
    if around.len() <= 1 {
        return around.len();
    }
    let mut seen = vec![false; around.len()];
    let mut fans = 0;
    let mut stack = Vec::new();
    for start in 0..around.len() {
        if seen[start] {
            continue;
        }
        fans += 1;
        seen[start] = true;
        stack.push(around[start]);
        while let Some(face) = stack.pop() {
            for local in 0..3 {
                // Edges through `vertex` are the ones not opposite it.
                if faces[face][local] == vertex {
                    continue;
                }
                if let Some(next) = face_neighbours[face][local] {
                    // `around` is sorted, so a binary search finds the slot.
                    if let Ok(slot) = around.binary_search(&next)
                        && !seen[slot]
                    {
                        seen[slot] = true;
                        stack.push(next);
                    }
                }
            }
        }
    }
    fans
}

fn boundary_loops(
    faces: &[[usize; 3]],
    face_neighbours: &[[Option<usize>; 3]],
    num_vertices: usize,
) -> Vec<Vec<usize>> {
    // On a manifold mesh each boundary vertex has exactly one outgoing
    // boundary half-edge.
    let mut next = vec![usize::MAX; num_vertices];
    for (face, tri) in faces.iter().enumerate() {
        for local in 0..3 {
            if face_neighbours[face][local].is_none() {
                next[tri[(local + 1) % 3]] = tri[(local + 2) % 3];
            }
        }
    }
    let mut loops = Vec::new();
    let mut visited = vec![false; num_vertices];
    for start in 0..num_vertices {
        if next[start] == usize::MAX || visited[start] {
            continue;
        }
        let mut cycle = Vec::new();
        let mut v = start;
        while !visited[v] {
            visited[v] = true;
            cycle.push(v);
            v = next[v];
        }
        loops.push(cycle);
    }
    loops
}

fn count_components(num_faces: usize, face_neighbours: &[[Option<usize>; 3]]) -> usize {
    let mut seen = vec![false; num_faces];
    let mut components = 0;
    let mut stack = Vec::new();
    for start in 0..num_faces {
        if seen[start] {
            continue;
        }
        components += 1;
        seen[start] = true;
        stack.push(start);
        while let Some(face) = stack.pop() {
            for next in face_neighbours[face].iter().flatten() {
                if !seen[*next] {
                    seen[*next] = true;
                    stack.push(*next);
                }
            }
        }
    }
    components
}
