//! The discrete Koiter elastic energy (thesis §2.3, "Elastic Energy"):
//!
//! E = Σ_f (√det ā_f / 2) [ (h/4) ‖ā⁻¹a − I‖²_SV + (h³/12) ‖ā⁻¹(b − b̄)‖²_SV ],
//!
//! with b from one of the [`ShapeOperator`]s: the averaged mid-edge operator
//! ([`crate::midedge`]), a mid-edge operator with one director angle per
//! edge ([`crate::midedge_director`]), or the hinge-based operator of §2.6
//! ([`crate::hinge`]).
//!
//! ## Global DOF layout
//! `3·|V|` vertex coordinates `[x₀, y₀, z₀, x₁, …]`, then, for the director
//! operators only, one angle θₑ per edge in the order of
//! `mesh.topology().edges()` (DOF `3·|V| + e`). [`KoiterShell::num_dofs`]
//! gives the length; [`KoiterShell::initial_dofs`] appends zero angles.
//!
//! ## Element layout
//! Element f is face f = (v₀, v₁, v₂) with its stencil: local DOFs are the
//! coordinates of v₀, v₁, v₂, then of the opposite vertex across each
//! *interior* edge, in edge order (edge e is opposite vₑ; a vertex opposite
//! two edges, next to a valence-3 vertex, is listed once), then (director
//! operators) the angles θ₀, θ₁, θ₂ of the face's three edges. Boundary edges
//! contribute no opposite vertex, so a face has 9 to 18 local DOFs with the
//! averaged operator and 12 to 21 with a director operator.

use geom_common::TriMesh;
use geom_common::assembly::{ElementEnergy, HessianPattern, PsdProjection};
use geom_common::newton::{EnergyObjective, Newton, NewtonOptions, NewtonReport};
use nalgebra::{DMatrixViewMut, Matrix2, Matrix3, SMatrix, SVector, Vector3};
use rayon::prelude::*;

use crate::error::{Result, ShellError};
use crate::fundamental_forms::{
    FIRST_FORM_BASIS, SECOND_FORM_BASIS, first_fundamental_form, matrix, second_form_from_heights,
};
use crate::hinge::{
    half_angle_tangent_derivatives, half_angle_tangent_generic, half_angle_tangent_gradient,
    rest_heights,
};
use crate::material::StVK;
use crate::midedge::{
    MidEdgeNormals, edge_height_derivatives, edge_height_generic, edge_height_gradient, pack,
};
use crate::midedge_director::{
    DirectorEdge, DirectorVariant, altitude_generic, director_edge_height,
    director_edge_height_derivatives, edge_sign, half_dihedral_generic,
};
use crate::rest_state::ShellRestState;

/// How the second fundamental form b of a face is discretised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeOperator {
    /// Mid-edge normals fixed to an average of the two face normals
    /// (thesis §2.3): no extra DOFs; not consistent on checkerboard grids.
    AveragedMidEdge(MidEdgeNormals),
    /// One director angle per edge, edge heights −hₑ tan ψ.
    MidEdgeTan,
    /// One director angle per edge, edge heights −hₑ sin ψ.
    MidEdgeSin,
    /// Hinge angles (thesis §2.6, after Gingold et al.): edge heights
    /// h̄ₑ tan(θₑ/2) with h̄ₑ the rest height over the edge; no extra DOFs.
    Hinge,
}

impl ShapeOperator {
    /// The director variant, if the operator has per-edge angles.
    pub fn director(self) -> Option<DirectorVariant> {
        match self {
            Self::AveragedMidEdge(_) | Self::Hinge => None,
            Self::MidEdgeTan => Some(DirectorVariant::Tan),
            Self::MidEdgeSin => Some(DirectorVariant::Sin),
        }
    }

    /// Extra DOFs per edge (libshell's `numExtraDOFs`): 0 or 1.
    pub fn extra_dofs_per_edge(self) -> usize {
        usize::from(self.director().is_some())
    }
}

/// Size of the full-stencil element layout: six vertices, three angles.
const FULL: usize = 21;
/// Offset of the angles in the full-stencil layout.
const ANGLES: usize = 18;
/// Size of the largest compact layout of the averaged operator: six
/// vertices.
const AVERAGED: usize = 18;

/// Which Hessian the bending term contributes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BendingHessian {
    /// The exact second derivative.
    #[default]
    Exact,
    /// The Gauss–Newton approximation of thesis §2.5: writing the bending
    /// energy of a face as (h³√det ā/24)(r₁² + r₂²) with
    /// r₁ = √(α/2) tr(ā⁻¹(b − b̄)) and r₂ = √(β tr([ā⁻¹(b − b̄)]²)), the Hessian
    /// is approximated by (h³√det ā/12)(∇r₁∇r₁ᵀ + ∇r₂∇r₂ᵀ): positive
    /// semi-definite, cheaper (no second derivatives of b), and ∇r₂ is taken
    /// as zero where r₂ = 0.
    GaussNewton,
}

/// The Koiter energy of a mesh's connectivity with a given rest state.
#[derive(Debug, Clone)]
pub struct KoiterShell {
    rest: ShellRestState,
    operator: ShapeOperator,
    bending_hessian: BendingHessian,
    num_vertices: usize,
    num_edges: usize,
    /// Per face: which local vertex slot (3, 4, 5) holds the opposite vertex
    /// of each edge, or `None` on the boundary.
    opposite_slots: Vec<[Option<u8>; 3]>,
    /// Per face: the number of local vertex slots (3 to 6); the face's
    /// angles follow them in the compact layout.
    vertex_slots: Vec<u8>,
    /// Per face: global edge indices of its three edges.
    face_edges: Vec<[usize; 3]>,
    /// Per face: σ_{f,e} = ±1, the orientation of each edge in the face.
    edge_signs: Vec<[f64; 3]>,
    dof_offsets: Vec<usize>,
    dofs: Vec<usize>,
}

/// Per-face scale factors and inputs of the energy.
struct FaceTerms<'a> {
    a_bar_inv: &'a Matrix2<f64>,
    b_bar: &'a Matrix2<f64>,
    stretch_scale: f64,
    bend_scale: f64,
}

/// One edge height with derivatives in the layout `[p, a, b, q, θₑ]`.
struct EdgeTerm {
    value: f64,
    gradient: SVector<f64, 13>,
    hessian: SMatrix<f64, 13, 13>,
}

/// Full-stencil index of entry `k` of edge `e`'s `[p, a, b, q, θₑ]` layout.
fn full_index(e: usize, k: usize) -> usize {
    if k == 12 {
        return ANGLES + e;
    }
    let slot = [e, (e + 1) % 3, (e + 2) % 3, 3 + e][k / 3];
    3 * slot + k % 3
}

impl KoiterShell {
    /// The energy on `mesh`'s connectivity with rest state `rest` (one entry
    /// per face) and the averaged mid-edge operator with `normals`.
    #[track_caller]
    pub fn new(mesh: &TriMesh, rest: ShellRestState, normals: MidEdgeNormals) -> Self {
        Self::with_shape_operator(mesh, rest, ShapeOperator::AveragedMidEdge(normals))
    }

    /// The energy on `mesh`'s connectivity with rest state `rest` and any
    /// shape operator.
    #[track_caller]
    pub fn with_shape_operator(
        mesh: &TriMesh,
        rest: ShellRestState,
        operator: ShapeOperator,
    ) -> Self {
        assert_eq!(
            rest.num_faces(),
            mesh.num_faces(),
            "one rest state entry per face"
        );
        let topology = mesh.topology();
        let angle_base = 3 * mesh.num_vertices();
        let director = operator.director().is_some();
        let mut opposite_slots = Vec::with_capacity(mesh.num_faces());
        let mut vertex_slots = Vec::with_capacity(mesh.num_faces());
        let mut edge_signs = Vec::with_capacity(mesh.num_faces());
        let mut dof_offsets = Vec::with_capacity(mesh.num_faces() + 1);
        let mut dofs = Vec::with_capacity(21 * mesh.num_faces());
        dof_offsets.push(0);
        for ((face, opp), edges) in mesh
            .faces()
            .iter()
            .zip(topology.opposite_vertices())
            .zip(topology.face_edges())
        {
            for &v in face {
                dofs.extend([3 * v, 3 * v + 1, 3 * v + 2]);
            }
            // Around a valence-3 vertex one vertex is opposite two edges of
            // the face: it gets one slot, shared by both edges.
            let mut slots: [Option<u8>; 3] = [None; 3];
            let mut placed = [usize::MAX; 3];
            let mut count = 0;
            for e in 0..3 {
                if let Some(q) = opp[e] {
                    let k = match placed[..count].iter().position(|&v| v == q) {
                        Some(k) => k,
                        None => {
                            dofs.extend([3 * q, 3 * q + 1, 3 * q + 2]);
                            placed[count] = q;
                            count += 1;
                            count - 1
                        }
                    };
                    slots[e] = Some(3 + k as u8);
                }
            }
            if director {
                dofs.extend(edges.map(|edge| angle_base + edge));
            }
            opposite_slots.push(slots);
            vertex_slots.push(3 + count as u8);
            edge_signs.push(std::array::from_fn(|e| {
                edge_sign(face[(e + 1) % 3], face[(e + 2) % 3])
            }));
            dof_offsets.push(dofs.len());
        }
        Self {
            rest,
            operator,
            bending_hessian: BendingHessian::Exact,
            num_vertices: mesh.num_vertices(),
            num_edges: topology.edges().len(),
            opposite_slots,
            vertex_slots,
            face_edges: topology.face_edges().to_vec(),
            edge_signs,
            dof_offsets,
            dofs,
        }
    }

    /// The same energy with the bending Hessian `kind` (exact by default).
    pub fn with_bending_hessian(mut self, kind: BendingHessian) -> Self {
        self.bending_hessian = kind;
        self
    }

    /// The bending Hessian in use.
    pub fn bending_hessian(&self) -> BendingHessian {
        self.bending_hessian
    }

    /// The rest state.
    pub fn rest_state(&self) -> &ShellRestState {
        &self.rest
    }

    /// Replaces the rest state (growth, swelling), keeping the stencils.
    #[track_caller]
    pub fn set_rest_state(&mut self, rest: ShellRestState) {
        assert_eq!(rest.num_faces(), self.rest.num_faces());
        self.rest = rest;
    }

    /// The shape operator in use.
    pub fn shape_operator(&self) -> ShapeOperator {
        self.operator
    }

    /// The mid-edge normal variant of the averaged operator (`None` for a
    /// director operator).
    pub fn normals(&self) -> Option<MidEdgeNormals> {
        match self.operator {
            ShapeOperator::AveragedMidEdge(normals) => Some(normals),
            _ => None,
        }
    }

    /// Length of the global DOF vector: 3·|V| plus one angle per edge for a
    /// director operator.
    pub fn num_dofs(&self) -> usize {
        3 * self.num_vertices + self.operator.extra_dofs_per_edge() * self.num_edges
    }

    /// The global DOF vector for vertex coordinates `positions` (3·|V|,
    /// flat): the positions followed by zero angles (every director bisects
    /// its two face normals) for a director operator.
    #[track_caller]
    pub fn initial_dofs(&self, positions: &[f64]) -> Vec<f64> {
        assert_eq!(positions.len(), 3 * self.num_vertices);
        let mut x = positions.to_vec();
        x.resize(self.num_dofs(), 0.0);
        x
    }

    fn terms(&self, f: usize) -> FaceTerms<'_> {
        let h = self.rest.thickness(f);
        let area = self.rest.rest_area(f);
        FaceTerms {
            a_bar_inv: self.rest.a_bar_inv(f),
            b_bar: self.rest.b_bar(f),
            stretch_scale: area * h / 4.0,
            bend_scale: area * h * h * h / 12.0,
        }
    }

    /// Maps a full-stencil index (0–20) to its position in the compact local
    /// layout of face `f`, or `None` for an absent opposite vertex or angle.
    fn compact_index(&self, f: usize, full: usize) -> Option<usize> {
        let slots = &self.opposite_slots[f];
        match full {
            0..9 => Some(full),
            9..ANGLES => slots[full / 3 - 3].map(|s| 3 * usize::from(s) + full % 3),
            _ => self
                .operator
                .director()
                .map(|_| 3 * usize::from(self.vertex_slots[f]) + full - ANGLES),
        }
    }

    /// The compact local DOFs of face `f` spread to the full-stencil layout
    /// (absent entries zero).
    fn expand(&self, f: usize, x_e: &[f64]) -> [f64; FULL] {
        std::array::from_fn(|i| self.compact_index(f, i).map_or(0.0, |c| x_e[c]))
    }

    /// The hinge `[p, a, b, q]` of edge `e` from the full-stencil DOFs (q is
    /// zero on the boundary).
    fn hinge(xf: &[f64; FULL], e: usize) -> [f64; 12] {
        std::array::from_fn(|k| xf[full_index(e, k)])
    }

    /// The three edge heights of face `f` at full-stencil DOFs `xf`.
    fn heights(&self, f: usize, xf: &[f64; FULL]) -> [f64; 3] {
        std::array::from_fn(|e| {
            let interior = self.opposite_slots[f][e].is_some();
            let hinge = Self::hinge(xf, e);
            match self.operator {
                ShapeOperator::AveragedMidEdge(normals) => {
                    if interior {
                        edge_height_generic(&hinge, normals)
                    } else {
                        0.0
                    }
                }
                ShapeOperator::Hinge => {
                    if interior {
                        rest_heights(self.rest.a_bar(f))[e] * half_angle_tangent_generic(&hinge)
                    } else {
                        0.0
                    }
                }
                _ => director_edge_height(
                    self.director_edge(f, e, &hinge, xf),
                    self.operator.director().expect("director operator"),
                ),
            }
        })
    }

    fn director_edge<'a>(
        &self,
        f: usize,
        e: usize,
        hinge: &'a [f64; 12],
        xf: &[f64; FULL],
    ) -> DirectorEdge<'a> {
        DirectorEdge {
            x: hinge,
            theta: xf[ANGLES + e],
            sign: self.edge_signs[f][e],
            interior: self.opposite_slots[f][e].is_some(),
        }
    }

    /// The director edge heights of face `f` with derivatives in the
    /// `[p, a, b, q, θₑ]` layout.
    fn director_terms(
        &self,
        f: usize,
        xf: &[f64; FULL],
        variant: DirectorVariant,
        with_hessian: bool,
    ) -> [EdgeTerm; 3] {
        std::array::from_fn(|e| {
            let hinge = Self::hinge(xf, e);
            let d = director_edge_height_derivatives(
                self.director_edge(f, e, &hinge, xf),
                variant,
                with_hessian,
            );
            EdgeTerm {
                value: d.value,
                gradient: d.gradient,
                hessian: d.hessian,
            }
        })
    }

    /// The first and second forms (a, b) of every face at the global DOFs
    /// `x` with this shell's operator (for the hinge operator, b uses the rest
    /// heights of this shell's ā). With (a, b) as the rest forms the energy
    /// vanishes at `x`: the damping energy of [`crate::dynamics`] is built
    /// that way.
    #[track_caller]
    pub fn forms_at(&self, x: &[f64]) -> (Vec<Matrix2<f64>>, Vec<Matrix2<f64>>) {
        assert_eq!(x.len(), self.num_dofs(), "global DOF vector length");
        (0..self.num_elements())
            .into_par_iter()
            .map(|f| {
                let dofs = self.element_dofs(f);
                let mut x_e = [0.0; FULL];
                for (slot, &d) in x_e.iter_mut().zip(dofs) {
                    *slot = x[d];
                }
                let xf = self.expand(f, &x_e[..dofs.len()]);
                (
                    first_fundamental_form(&vertex(&xf, 0..3)),
                    second_form_from_heights(&self.heights(f, &xf)),
                )
            })
            .unzip()
    }

    /// Stretching and bending energy of face `f` at local DOFs `x_e`.
    pub fn element_parts(&self, f: usize, x_e: &[f64]) -> (f64, f64) {
        let t = self.terms(f);
        let mat = self.rest.material(f);
        let xf = self.expand(f, x_e);
        let v = vertex(&xf, 0..3);
        let a = first_fundamental_form(&v);
        let b = second_form_from_heights(&self.heights(f, &xf));
        (
            t.stretch_scale * mat.norm_sq(t.a_bar_inv, &(a - self.rest.a_bar(f))),
            t.bend_scale * mat.norm_sq(t.a_bar_inv, &(b - t.b_bar)),
        )
    }

    /// Total stretching and bending energy at the global DOFs `x` (positions,
    /// then angles for a director operator). Faces are evaluated in parallel
    /// and summed in face order, so the result does not depend on the thread
    /// count.
    #[track_caller]
    pub fn energies(&self, x: &[f64]) -> (f64, f64) {
        assert_eq!(x.len(), self.num_dofs(), "global DOF vector length");
        let parts: Vec<(f64, f64)> = (0..self.num_elements())
            .into_par_iter()
            .map(|f| {
                let mut x_e = [0.0; FULL];
                let dofs = self.element_dofs(f);
                for (slot, &d) in x_e.iter_mut().zip(dofs) {
                    *slot = x[d];
                }
                self.element_parts(f, &x_e[..dofs.len()])
            })
            .collect();
        parts
            .iter()
            .fold((0.0, 0.0), |(s, b), (ds, db)| (s + ds, b + db))
    }

    /// Stretching energy of face `f` with vertices `v` (local slots 0–2),
    /// adding its gradient to the first nine entries of `grad` and its
    /// Hessian to the top-left 9×9 block of `hess`.
    ///
    /// The intermediates are φ = (a₁₁, a₁₂, a₂₂) = (e₁·e₁, e₁·e₂, e₂·e₂):
    /// ∇E = Σₖ Wₖ∇φₖ and ∇²E = Σₖₗ Wₖₗ∇φₖ∇φₗᵀ + Σₖ Wₖ∇²φₖ with the
    /// derivatives Wₖ, Wₖₗ of the scaled ‖ā⁻¹(a − ā)‖²_SV.
    fn stretching<const N: usize>(
        &self,
        f: usize,
        v: &[Vector3<f64>; 3],
        grad: &mut SVector<f64, N>,
        hess: Option<&mut SMatrix<f64, N, N>>,
    ) -> f64 {
        let t = self.terms(f);
        let mat = self.rest.material(f);
        let e1 = v[1] - v[0];
        let e2 = v[2] - v[0];
        let strain = first_fundamental_form(v) - self.rest.a_bar(f);
        let stress = mat.norm_sq_gradient(t.a_bar_inv, &strain);
        // ∇φ per vertex slot: φ₁ = e₁·e₁, φ₂ = e₁·e₂, φ₃ = e₂·e₂, as the
        // columns of a 9×3 matrix.
        let grad_phi = SMatrix::<f64, 9, 3>::from_columns(&[
            stack(&[-2.0 * e1, 2.0 * e1, Vector3::zeros()]),
            stack(&[-(e1 + e2), e2, e1]),
            stack(&[-2.0 * e2, Vector3::zeros(), 2.0 * e2]),
        ]);
        let dw = Vector3::from_fn(|k, _| {
            t.stretch_scale * stress.component_mul(&matrix(&FIRST_FORM_BASIS[k])).sum()
        });
        let mut g = grad.fixed_rows_mut::<9>(0);
        g += grad_phi * dw;
        if let Some(h) = hess {
            let w = second_derivatives(mat, t.a_bar_inv, &FIRST_FORM_BASIS) * t.stretch_scale;
            let mut block = h.fixed_view_mut::<9, 9>(0, 0);
            block += grad_phi * w * grad_phi.transpose();
            // The constant ∇²φ: φ₁ → 2E₁ᵀE₁ ⊗ I, φ₂ → (E₁ᵀE₂ + E₂ᵀE₁) ⊗ I,
            // φ₃ → 2E₂ᵀE₂ ⊗ I, E₁ = (−1, 1, 0), E₂ = (−1, 0, 1).
            const E1: [f64; 3] = [-1.0, 1.0, 0.0];
            const E2: [f64; 3] = [-1.0, 0.0, 1.0];
            for s in 0..3 {
                for r in 0..3 {
                    let c = dw[0] * 2.0 * E1[s] * E1[r]
                        + dw[1] * (E1[s] * E2[r] + E2[s] * E1[r])
                        + dw[2] * 2.0 * E2[s] * E2[r];
                    for d in 0..3 {
                        block[(3 * s + d, 3 * r + d)] += c;
                    }
                }
            }
        }
        t.stretch_scale * mat.norm_sq(t.a_bar_inv, &strain)
    }

    /// The bending Hessian's outer-product weights K, with
    /// ∇²E_bend ≈ Σ_{e,g} K_{eg} ∇cₑ∇c_gᵀ (+ Σₑ Wₑ∇²cₑ for the exact Hessian),
    /// given the bending moment's N = ā⁻¹(b − b̄): K = (h³√det ā/24)·∂²‖N‖²_SV/∂c²
    /// for the exact Hessian, (h³√det ā/12)(∇r₁∇r₁ᵀ + ∇r₂∇r₂ᵀ) in terms of
    /// c for Gauss–Newton ([`BendingHessian::GaussNewton`]).
    fn bending_weights(&self, f: usize, n: &Matrix2<f64>) -> Matrix3<f64> {
        let t = self.terms(f);
        let mat = self.rest.material(f);
        match self.bending_hessian {
            BendingHessian::Exact => {
                second_derivatives(mat, t.a_bar_inv, &SECOND_FORM_BASIS) * t.bend_scale
            }
            BendingHessian::GaussNewton => {
                // ∂r₁/∂cₑ = √(α/2) tr(ā⁻¹Bₑ), ∂r₂/∂cₑ = β tr(N ā⁻¹Bₑ)/r₂.
                let r2 = (mat.beta * (n * n).trace()).max(0.0).sqrt();
                let mut d1 = Vector3::zeros();
                let mut d2 = Vector3::zeros();
                for e in 0..3 {
                    let basis = t.a_bar_inv * matrix(&SECOND_FORM_BASIS[e]);
                    d1[e] = (0.5 * mat.alpha).sqrt() * basis.trace();
                    if r2 > 0.0 {
                        d2[e] = mat.beta * (n * basis).trace() / r2;
                    }
                }
                (d1 * d1.transpose() + d2 * d2.transpose()) * (2.0 * t.bend_scale)
            }
        }
    }

    /// Energy of face `f` with the averaged mid-edge operator (`normals`
    /// given) or the hinge operator (`None`) at compact local DOFs `x_e`, adding its gradient to `grad` and, if asked, its
    /// Hessian to `hess` (compact layout, top-left n×n).
    ///
    /// Bending goes through the edge heights cₑ (thesis §2.3, b linear in
    /// c): ∇E = Σₑ Wₑ∇cₑ and ∇²E = G K Gᵀ + Σₑ Wₑ∇²cₑ, where the columns of
    /// G are the ∇cₑ and K = [`Self::bending_weights`]; the ∇²cₑ term is
    /// left out with Gauss–Newton.
    fn averaged_element(
        &self,
        f: usize,
        x_e: &[f64],
        normals: Option<MidEdgeNormals>,
        partner: Option<&KoiterShell>,
        grad: &mut SVector<f64, AVERAGED>,
        mut hess: Option<&mut SMatrix<f64, AVERAGED, AVERAGED>>,
    ) -> f64 {
        let v = vertex(x_e, 0..3);
        let mut stretch = self.stretching(f, &v, grad, hess.as_deref_mut());
        if let Some(other) = partner {
            stretch += other.stretching(f, &v, grad, hess.as_deref_mut());
        }

        let second = hess.is_some() && self.bending_hessian == BendingHessian::Exact;
        let mut heights = [0.0; 3];
        let mut g = SMatrix::<f64, AVERAGED, 3>::zeros();
        let mut hinge_hessians: [Option<(SMatrix<f64, 12, 12>, [usize; 4])>; 3] = [None; 3];
        // Rest heights h̄ₑ, used by the hinge operator only.
        let rest_height = match normals {
            None => rest_heights(self.rest.a_bar(f)),
            Some(_) => [0.0; 3],
        };
        for e in 0..3 {
            let Some(q) = self.opposite_slots[f][e] else {
                continue;
            };
            let slots = [e, (e + 1) % 3, (e + 2) % 3, usize::from(q)];
            let [p, a, b, q] = slots.map(|s| local_vertex(x_e, s));
            let (value, gradient) = match (normals, second) {
                (Some(normals), true) => {
                    let d = edge_height_derivatives(&p, &a, &b, &q, normals);
                    hinge_hessians[e] = Some((d.hessian, slots));
                    (d.value, d.gradient)
                }
                (Some(normals), false) => edge_height_gradient(&p, &a, &b, &q, normals),
                // The hinge operator: cₑ = h̄ₑ tan(θₑ/2).
                (None, true) => {
                    let d = half_angle_tangent_derivatives(&pack(&p, &a, &b, &q));
                    let h = rest_height[e];
                    hinge_hessians[e] = Some((d.hessian * h, slots));
                    (h * d.value, d.gradient * h)
                }
                (None, false) => {
                    let (value, gradient) = half_angle_tangent_gradient(&pack(&p, &a, &b, &q));
                    (rest_height[e] * value, gradient * rest_height[e])
                }
            };
            heights[e] = value;
            for (k, &s) in slots.iter().enumerate() {
                g.fixed_view_mut::<3, 1>(3 * s, e)
                    .copy_from(&gradient.fixed_rows::<3>(3 * k));
            }
        }
        let b = second_form_from_heights(&heights);
        let with_weights = hess.is_some();
        let (mut bend, mut dw, mut weights) = self.bending_terms(f, &b, with_weights);
        if let Some(other) = partner {
            let (e, w, k) = other.bending_terms(f, &b, with_weights);
            (bend, dw, weights) = (bend + e, dw + w, weights + k);
        }
        *grad += g * dw;
        if let Some(h) = hess {
            *h += g * weights * g.transpose();
            for (e, hinge) in hinge_hessians.iter().enumerate() {
                let Some((hinge_hessian, slots)) = hinge else {
                    continue;
                };
                for (k, &s) in slots.iter().enumerate() {
                    for (l, &r) in slots.iter().enumerate() {
                        let mut block = h.fixed_view_mut::<3, 3>(3 * s, 3 * r);
                        block += hinge_hessian.fixed_view::<3, 3>(3 * k, 3 * l) * dw[e];
                    }
                }
            }
        }
        stretch + bend
    }

    /// The bending energy of face `f` at second form `b`, its derivatives
    /// Wₑ = ∂E/∂cₑ along the edge heights, and, if `with_weights`, the
    /// outer-product weights K of [`Self::bending_weights`] (zero otherwise).
    fn bending_terms(
        &self,
        f: usize,
        b: &Matrix2<f64>,
        with_weights: bool,
    ) -> (f64, Vector3<f64>, Matrix3<f64>) {
        let t = self.terms(f);
        let mat = self.rest.material(f);
        let db = b - t.b_bar;
        let moment = mat.norm_sq_gradient(t.a_bar_inv, &db);
        let dw = Vector3::from_fn(|e, _| {
            t.bend_scale * moment.component_mul(&matrix(&SECOND_FORM_BASIS[e])).sum()
        });
        let weights = if with_weights {
            self.bending_weights(f, &(t.a_bar_inv * db))
        } else {
            Matrix3::zeros()
        };
        (t.bend_scale * mat.norm_sq(t.a_bar_inv, &db), dw, weights)
    }

    /// Energy of face `f` with a director operator at compact local DOFs
    /// `x_e`, adding its gradient to `grad` and, if asked, its Hessian to
    /// `hess`, both in the full-stencil layout (entries of absent DOFs stay
    /// zero). Same structure as [`Self::averaged_element`], with the edge
    /// heights functions of `[p, a, b, q, θₑ]`.
    fn director_element(
        &self,
        f: usize,
        x_e: &[f64],
        variant: DirectorVariant,
        partner: Option<&KoiterShell>,
        grad: &mut SVector<f64, FULL>,
        mut hess: Option<&mut SMatrix<f64, FULL, FULL>>,
    ) -> f64 {
        let xf = self.expand(f, x_e);
        let v = vertex(&xf, 0..3);
        let mut stretch = self.stretching(f, &v, grad, hess.as_deref_mut());
        if let Some(other) = partner {
            stretch += other.stretching(f, &v, grad, hess.as_deref_mut());
        }

        let second = hess.is_some() && self.bending_hessian == BendingHessian::Exact;
        let terms = self.director_terms(f, &xf, variant, second);
        let mut g = SMatrix::<f64, FULL, 3>::zeros();
        for (e, d) in terms.iter().enumerate() {
            for k in 0..13 {
                g[(full_index(e, k), e)] = d.gradient[k];
            }
        }
        let b = second_form_from_heights(&terms.each_ref().map(|d| d.value));
        let with_weights = hess.is_some();
        let (mut bend, mut dw, mut weights) = self.bending_terms(f, &b, with_weights);
        if let Some(other) = partner {
            let (e, w, k) = other.bending_terms(f, &b, with_weights);
            (bend, dw, weights) = (bend + e, dw + w, weights + k);
        }
        *grad += g * dw;
        if let Some(h) = hess {
            *h += g * weights * g.transpose();
            if second {
                for (e, d) in terms.iter().enumerate() {
                    for k in 0..13 {
                        for l in 0..13 {
                            h[(full_index(e, k), full_index(e, l))] += dw[e] * d.hessian[(k, l)];
                        }
                    }
                }
            }
        }
        stretch + bend
    }

    /// Energy of face `f` at local DOFs `x_e`, adding its gradient to `grad`
    /// and, if `hess` is given, its Hessian to `hess` (compact layout).
    pub fn add_element_derivatives(
        &self,
        f: usize,
        x_e: &[f64],
        grad: &mut [f64],
        hess: Option<&mut DMatrixViewMut<'_, f64>>,
    ) -> f64 {
        self.add_pair_derivatives(None, f, x_e, grad, hess)
    }

    /// As [`Self::add_element_derivatives`] for the sum of this shell's
    /// energy and `partner`'s at the same DOFs: a shell on the same mesh
    /// with the same shape operator and another rest state (the
    /// Kelvin–Voigt damping energy of [`crate::dynamics`] is one). The
    /// mid-edge and director operators measure b without the rest state, so
    /// the edge heights and their derivatives, most of a face's cost, are
    /// computed once for both; the hinge operator's b depends on the rest
    /// heights of ā, so its two energies are evaluated one after the other.
    ///
    /// # Panics
    /// In debug builds, if the two shells' shape operators differ.
    pub fn add_pair_derivatives(
        &self,
        partner: Option<&KoiterShell>,
        f: usize,
        x_e: &[f64],
        grad: &mut [f64],
        mut hess: Option<&mut DMatrixViewMut<'_, f64>>,
    ) -> f64 {
        if let Some(other) = partner {
            debug_assert_eq!(self.operator, other.operator, "partner's shape operator");
            if self.operator == ShapeOperator::Hinge {
                return self.add_pair_derivatives(None, f, x_e, grad, hess.as_deref_mut())
                    + other.add_pair_derivatives(None, f, x_e, grad, hess);
            }
        }
        let n = x_e.len();
        match self.operator {
            ShapeOperator::AveragedMidEdge(_) | ShapeOperator::Hinge => {
                let mut g = SVector::<f64, AVERAGED>::zeros();
                let mut h = hess
                    .as_ref()
                    .map(|_| SMatrix::<f64, AVERAGED, AVERAGED>::zeros());
                let value =
                    self.averaged_element(f, x_e, self.normals(), partner, &mut g, h.as_mut());
                for (gi, local) in grad.iter_mut().zip(&g) {
                    *gi += local;
                }
                if let (Some(out), Some(h)) = (hess, h) {
                    *out += h.view((0, 0), (n, n));
                }
                value
            }
            _ => {
                let variant = self.operator.director().expect("director operator");
                let mut g = SVector::<f64, FULL>::zeros();
                let mut h = hess.as_ref().map(|_| SMatrix::<f64, FULL, FULL>::zeros());
                let value = self.director_element(f, x_e, variant, partner, &mut g, h.as_mut());
                let map: [Option<usize>; FULL] = std::array::from_fn(|i| self.compact_index(f, i));
                for (i, ci) in map.iter().enumerate() {
                    let Some(ci) = *ci else { continue };
                    grad[ci] += g[i];
                    if let (Some(out), Some(h)) = (hess.as_deref_mut(), h.as_ref()) {
                        for (j, cj) in map.iter().enumerate() {
                            if let Some(cj) = *cj {
                                out[(ci, cj)] += h[(i, j)];
                            }
                        }
                    }
                }
                value
            }
        }
    }

    /// Adds the gradient of face `f` at local DOFs `x_e` to `grad` (compact
    /// layout).
    pub fn add_element_gradient(&self, f: usize, x_e: &[f64], grad: &mut [f64]) {
        self.add_element_derivatives(f, x_e, grad, None);
    }

    /// Adds the Hessian of face `f` at local DOFs `x_e` to `hess` (compact
    /// layout).
    pub fn add_element_hessian(&self, f: usize, x_e: &[f64], hess: &mut DMatrixViewMut<'_, f64>) {
        self.add_pair_hessian(None, f, x_e, hess);
    }

    /// Adds the Hessian of face `f` of this shell plus `partner` (as in
    /// [`Self::add_pair_derivatives`]) at local DOFs `x_e` to `hess`.
    pub fn add_pair_hessian(
        &self,
        partner: Option<&KoiterShell>,
        f: usize,
        x_e: &[f64],
        hess: &mut DMatrixViewMut<'_, f64>,
    ) {
        let mut grad = [0.0; FULL];
        self.add_pair_derivatives(partner, f, x_e, &mut grad[..x_e.len()], Some(hess));
    }

    /// Minimises the bending energy over the edge angles with the positions
    /// in `x` (global DOF vector) held fixed, updating the angles in `x`.
    ///
    /// A Newton solve on the |E| angles only, with closed-form element
    /// derivatives ([`DirectorAngles`]); the stretching energy does not
    /// depend on the angles.
    ///
    /// # Errors
    /// [`crate::ShellError::InvalidParameter`] for the averaged operator
    /// (it has no angles); Newton failures.
    #[track_caller]
    pub fn optimize_angles(&self, x: &mut [f64], options: &NewtonOptions) -> Result<NewtonReport> {
        let Some(variant) = self.operator.director() else {
            return Err(ShellError::InvalidParameter {
                name: "shape_operator".into(),
                value: 0.0,
                reason: "the averaged mid-edge operator has no director angles",
            });
        };
        assert_eq!(x.len(), self.num_dofs(), "global DOF vector length");
        let base = 3 * self.num_vertices;
        let angles_energy = DirectorAngles::new(self, variant, &x[..base]);
        let pattern = HessianPattern::new(&angles_energy, self.num_edges);
        let mut newton = Newton::new(&pattern)?;
        let mut objective = EnergyObjective::new(angles_energy, pattern, PsdProjection::None);
        Ok(newton.minimize(&mut objective, &mut x[base..], options)?)
    }
}

/// The bending energy of a director shell as a function of its edge angles
/// only, positions fixed: an [`ElementEnergy`] on the |E| angles (element f
/// has the DOFs of its three edges).
///
/// Per face and edge, hₑ and φₑ/2 are computed once; then
/// cₑ = −hₑ s(ψₑ), ψₑ = φₑ/2 + σθₑ, ∂cₑ/∂θₑ = −σhₑ s′(ψₑ),
/// ∂²cₑ/∂θₑ² = −hₑ s″(ψₑ), and the element Hessian is
/// Σ_{e,g} W(Bₑ, B_g) c′ₑ c′_g + δ_{eg} (∂W/∂cₑ) c″ₑ.
#[derive(Debug)]
pub struct DirectorAngles<'a> {
    shell: &'a KoiterShell,
    variant: DirectorVariant,
    /// Per face and edge: (hₑ, φₑ/2).
    geometry: Vec<[(f64, f64); 3]>,
}

impl<'a> DirectorAngles<'a> {
    /// The angle energy of `shell` at vertex coordinates `positions`.
    pub fn new(shell: &'a KoiterShell, variant: DirectorVariant, positions: &[f64]) -> Self {
        let geometry = (0..shell.num_elements())
            .into_par_iter()
            .map(|f| {
                let dofs = shell.element_dofs(f);
                let x_e: Vec<f64> = dofs
                    .iter()
                    .map(|&d| positions.get(d).copied().unwrap_or(0.0))
                    .collect();
                let xf = shell.expand(f, &x_e);
                std::array::from_fn(|e| {
                    let hinge = KoiterShell::hinge(&xf, e);
                    let half = if shell.opposite_slots[f][e].is_some() {
                        half_dihedral_generic(&hinge)
                    } else {
                        0.0
                    };
                    (altitude_generic(&hinge), half)
                })
            })
            .collect();
        Self {
            shell,
            variant,
            geometry,
        }
    }

    /// Edge heights and their first and second angle derivatives of face f.
    fn heights(&self, f: usize, theta: &[f64]) -> [(f64, f64, f64); 3] {
        std::array::from_fn(|e| {
            let (h, half) = self.geometry[f][e];
            let sigma = self.shell.edge_signs[f][e];
            let (s, s1, s2) = self.variant.profile(half + sigma * theta[e]);
            (-h * s, -sigma * h * s1, -h * s2)
        })
    }
}

impl ElementEnergy for DirectorAngles<'_> {
    fn num_elements(&self) -> usize {
        self.geometry.len()
    }

    fn element_dofs(&self, e: usize) -> &[usize] {
        &self.shell.face_edges[e]
    }

    fn element_value(&self, f: usize, x_e: &[f64]) -> f64 {
        let t = self.shell.terms(f);
        let c = self.heights(f, x_e).map(|d| d.0);
        let b = second_form_from_heights(&c);
        t.bend_scale
            * self
                .shell
                .rest
                .material(f)
                .norm_sq(t.a_bar_inv, &(b - t.b_bar))
    }

    fn element_gradient_into(&self, f: usize, x_e: &[f64], grad: &mut [f64]) {
        let t = self.shell.terms(f);
        let mat = self.shell.rest.material(f);
        let d = self.heights(f, x_e);
        let b = second_form_from_heights(&d.map(|d| d.0));
        let moment = mat.norm_sq_gradient(t.a_bar_inv, &(b - t.b_bar));
        for e in 0..3 {
            let dw = moment.component_mul(&matrix(&SECOND_FORM_BASIS[e])).sum();
            grad[e] = t.bend_scale * dw * d[e].1;
        }
    }

    fn element_hessian_into(&self, f: usize, x_e: &[f64], mut hess: DMatrixViewMut<'_, f64>) {
        let t = self.shell.terms(f);
        let mat = self.shell.rest.material(f);
        let d = self.heights(f, x_e);
        let b = second_form_from_heights(&d.map(|d| d.0));
        let moment = mat.norm_sq_gradient(t.a_bar_inv, &(b - t.b_bar));
        for e in 0..3 {
            for g in 0..3 {
                let w = mat.norm_sq_second(
                    t.a_bar_inv,
                    &matrix(&SECOND_FORM_BASIS[e]),
                    &matrix(&SECOND_FORM_BASIS[g]),
                );
                hess[(e, g)] = t.bend_scale * w * d[e].1 * d[g].1;
            }
            let dw = moment.component_mul(&matrix(&SECOND_FORM_BASIS[e])).sum();
            hess[(e, e)] += t.bend_scale * dw * d[e].2;
        }
    }
}

fn local_vertex(x_e: &[f64], slot: usize) -> Vector3<f64> {
    Vector3::new(x_e[3 * slot], x_e[3 * slot + 1], x_e[3 * slot + 2])
}

/// Three vertex blocks stacked into one 9-vector.
fn stack(blocks: &[Vector3<f64>; 3]) -> SVector<f64, 9> {
    SVector::<f64, 9>::from_fn(|i, _| blocks[i / 3][i % 3])
}

/// The matrix of second derivatives ∂²‖ā⁻¹D‖²_SV along the symmetric
/// directions `basis`ₖ, `basis`ₗ (constant in D).
fn second_derivatives(mat: &StVK, a_bar_inv: &Matrix2<f64>, basis: &[[f64; 4]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|k, l| mat.norm_sq_second(a_bar_inv, &matrix(&basis[k]), &matrix(&basis[l])))
}

fn vertex(x_e: &[f64], slots: std::ops::Range<usize>) -> [Vector3<f64>; 3] {
    let start = slots.start;
    std::array::from_fn(|k| local_vertex(x_e, start + k))
}

impl ElementEnergy for KoiterShell {
    fn num_elements(&self) -> usize {
        self.opposite_slots.len()
    }

    fn element_dofs(&self, e: usize) -> &[usize] {
        &self.dofs[self.dof_offsets[e]..self.dof_offsets[e + 1]]
    }

    fn element_value(&self, e: usize, x_e: &[f64]) -> f64 {
        let (stretch, bend) = self.element_parts(e, x_e);
        stretch + bend
    }

    fn element_gradient_into(&self, e: usize, x_e: &[f64], grad: &mut [f64]) {
        grad.fill(0.0);
        self.add_element_gradient(e, x_e, grad);
    }

    fn element_hessian_into(&self, e: usize, x_e: &[f64], mut hess: DMatrixViewMut<'_, f64>) {
        hess.fill(0.0);
        self.add_element_hessian(e, x_e, &mut hess);
    }

    fn element_value_gradient_hessian_into(
        &self,
        e: usize,
        x_e: &[f64],
        grad: &mut [f64],
        mut hess: DMatrixViewMut<'_, f64>,
    ) -> f64 {
        grad.fill(0.0);
        hess.fill(0.0);
        self.add_element_derivatives(e, x_e, grad, Some(&mut hess))
    }
}
