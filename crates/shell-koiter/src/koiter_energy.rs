//! The discrete Koiter elastic energy (thesis §2.3, "Elastic Energy"):
//!
//! E = Σ_f (√det ā_f / 2) [ (h/4) ‖ā⁻¹a − I‖²_SV + (h³/12) ‖ā⁻¹(b − b̄)‖²_SV ].
//!
//! ## Element layout
//! Element f is face f = (v₀, v₁, v₂) with its stencil: local DOFs are the
//! coordinates of v₀, v₁, v₂, then of the opposite vertex across each
//! *interior* edge, in edge order (edge e is opposite vₑ); boundary edges
//! contribute no DOFs, so a face has 9 to 18 local DOFs.

use geom_common::TriMesh;
use geom_common::assembly::ElementEnergy;
use nalgebra::{DMatrixViewMut, Matrix2, SMatrix, SVector, Vector3};
use rayon::prelude::*;

use crate::fundamental_forms::{
    FIRST_FORM_BASIS, SECOND_FORM_BASIS, first_fundamental_form, matrix, second_form_from_heights,
};
use crate::midedge::{
    EdgeHeightDerivatives, MidEdgeNormals, edge_height_derivatives, edge_height_gradient,
};
use crate::rest_state::ShellRestState;

/// The Koiter energy of a mesh's connectivity with a given rest state.
#[derive(Debug, Clone)]
pub struct KoiterShell {
    rest: ShellRestState,
    normals: MidEdgeNormals,
    /// Per face: which local vertex slot (3, 4, 5) holds the opposite vertex
    /// of each edge, or `None` on the boundary.
    opposite_slots: Vec<[Option<u8>; 3]>,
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

impl KoiterShell {
    /// The energy on `mesh`'s connectivity with rest state `rest` (one entry
    /// per face) and the chosen mid-edge normals.
    #[track_caller]
    pub fn new(mesh: &TriMesh, rest: ShellRestState, normals: MidEdgeNormals) -> Self {
        assert_eq!(
            rest.num_faces(),
            mesh.num_faces(),
            "one rest state entry per face"
        );
        let opposite = mesh.topology().opposite_vertices();
        let mut opposite_slots = Vec::with_capacity(mesh.num_faces());
        let mut dof_offsets = Vec::with_capacity(mesh.num_faces() + 1);
        let mut dofs = Vec::with_capacity(18 * mesh.num_faces());
        dof_offsets.push(0);
        for (face, opp) in mesh.faces().iter().zip(opposite) {
            for &v in face {
                dofs.extend([3 * v, 3 * v + 1, 3 * v + 2]);
            }
            let mut slots = [None; 3];
            let mut next = 3u8;
            for e in 0..3 {
                if let Some(q) = opp[e] {
                    dofs.extend([3 * q, 3 * q + 1, 3 * q + 2]);
                    slots[e] = Some(next);
                    next += 1;
                }
            }
            opposite_slots.push(slots);
            dof_offsets.push(dofs.len());
        }
        Self {
            rest,
            normals,
            opposite_slots,
            dof_offsets,
            dofs,
        }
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

    /// The mid-edge normal variant in use.
    pub fn normals(&self) -> MidEdgeNormals {
        self.normals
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

    /// Stretching and bending energy of face `f` at local DOFs `x_e`.
    pub fn element_parts(&self, f: usize, x_e: &[f64]) -> (f64, f64) {
        let t = self.terms(f);
        let mat = self.rest.material(f);
        let v = vertex(x_e, 0..3);
        let heights: [f64; 3] = std::array::from_fn(|e| match self.opposite_slots[f][e] {
            Some(slot) => crate::midedge::edge_height(
                &v[e],
                &v[(e + 1) % 3],
                &v[(e + 2) % 3],
                &local_vertex(x_e, slot as usize),
                self.normals,
            ),
            None => 0.0,
        });
        let a = first_fundamental_form(&v);
        let b = second_form_from_heights(&heights);
        (
            t.stretch_scale * mat.norm_sq(t.a_bar_inv, &(a - self.rest.a_bar(f))),
            t.bend_scale * mat.norm_sq(t.a_bar_inv, &(b - t.b_bar)),
        )
    }

    /// Total stretching and bending energy at positions `x` (flat, all
    /// vertices). Faces are evaluated in parallel and summed in face order,
    /// so the result does not depend on the thread count.
    pub fn energies(&self, x: &[f64]) -> (f64, f64) {
        let parts: Vec<(f64, f64)> = (0..self.num_elements())
            .into_par_iter()
            .map(|f| {
                let mut x_e = [0.0; 18];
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

    /// Gradient and (optionally) Hessian of face `f` into 18-sized buffers in
    /// the full-stencil layout (slots of absent opposite vertices stay zero).
    fn element_derivatives(
        &self,
        f: usize,
        x_e: &[f64],
        grad: &mut SVector<f64, 18>,
        hess: Option<&mut SMatrix<f64, 18, 18>>,
    ) {
        let t = self.terms(f);
        let mat = self.rest.material(f);
        let v = vertex(x_e, 0..3);
        let a_bar = self.rest.a_bar(f);
        let mut hess = hess;

        // Stretching: intermediates φ = (a₁₁, a₁₂, a₂₂) of the face vertices.
        let e1 = v[1] - v[0];
        let e2 = v[2] - v[0];
        let a = first_fundamental_form(&v);
        let stress = mat.norm_sq_gradient(t.a_bar_inv, &(a - a_bar));
        // ∇φ per vertex slot: φ₁ = e₁·e₁, φ₂ = e₁·e₂, φ₃ = e₂·e₂.
        let grad_phi: [[Vector3<f64>; 3]; 3] = [
            [-2.0 * e1, 2.0 * e1, Vector3::zeros()],
            [-(e1 + e2), e2, e1],
            [-2.0 * e2, Vector3::zeros(), 2.0 * e2],
        ];
        let dw: [f64; 3] =
            std::array::from_fn(|k| stress.component_mul(&matrix(&FIRST_FORM_BASIS[k])).sum());
        for (grad_k, dw_k) in grad_phi.iter().zip(dw) {
            for (s, g_ks) in grad_k.iter().enumerate() {
                let mut g = grad.fixed_rows_mut::<3>(3 * s);
                g += g_ks * (t.stretch_scale * dw_k);
            }
        }
        if let Some(h) = hess.as_deref_mut() {
            // Σ_kl W_kl ∇φ_k ∇φ_lᵀ + Σ_k W_k ∇²φ_k, with the constant
            // ∇²φ: φ₁ → 2E₁ᵀE₁ ⊗ I, φ₂ → (E₁ᵀE₂ + E₂ᵀE₁) ⊗ I, φ₃ → 2E₂ᵀE₂ ⊗ I,
            // E₁ = (−1, 1, 0), E₂ = (−1, 0, 1).
            const E1: [f64; 3] = [-1.0, 1.0, 0.0];
            const E2: [f64; 3] = [-1.0, 0.0, 1.0];
            for k in 0..3 {
                for l in 0..3 {
                    let w = t.stretch_scale
                        * mat.norm_sq_second(
                            t.a_bar_inv,
                            &matrix(&FIRST_FORM_BASIS[k]),
                            &matrix(&FIRST_FORM_BASIS[l]),
                        );
                    for s in 0..3 {
                        for r in 0..3 {
                            let mut block = h.fixed_view_mut::<3, 3>(3 * s, 3 * r);
                            block += grad_phi[k][s] * grad_phi[l][r].transpose() * w;
                        }
                    }
                }
            }
            for s in 0..3 {
                for r in 0..3 {
                    let c = t.stretch_scale
                        * (dw[0] * 2.0 * E1[s] * E1[r]
                            + dw[1] * (E1[s] * E2[r] + E2[s] * E1[r])
                            + dw[2] * 2.0 * E2[s] * E2[r]);
                    for d in 0..3 {
                        h[(3 * s + d, 3 * r + d)] += c;
                    }
                }
            }
        }

        // Bending: intermediates are the edge heights cₑ.
        let mut heights = [0.0; 3];
        let mut derivs = [None, None, None];
        let mut slots = [[0usize; 4]; 3];
        for e in 0..3 {
            if let Some(slot) = self.opposite_slots[f][e] {
                let q = local_vertex(x_e, slot as usize);
                let (p, a, b) = (&v[e], &v[(e + 1) % 3], &v[(e + 2) % 3]);
                let d = if hess.is_some() {
                    edge_height_derivatives(p, a, b, &q, self.normals)
                } else {
                    // Gradient assembly needs no second derivatives.
                    let (value, gradient) = edge_height_gradient(p, a, b, &q, self.normals);
                    EdgeHeightDerivatives {
                        value,
                        gradient,
                        hessian: SMatrix::zeros(),
                    }
                };
                heights[e] = d.value;
                slots[e] = [e, (e + 1) % 3, (e + 2) % 3, 3 + e];
                derivs[e] = Some(d);
            }
        }
        let b = second_form_from_heights(&heights);
        let moment = mat.norm_sq_gradient(t.a_bar_inv, &(b - t.b_bar));
        let dwb: [f64; 3] =
            std::array::from_fn(|e| moment.component_mul(&matrix(&SECOND_FORM_BASIS[e])).sum());
        for e in 0..3 {
            let Some(d) = &derivs[e] else { continue };
            for (k, &s) in slots[e].iter().enumerate() {
                let mut g = grad.fixed_rows_mut::<3>(3 * s);
                g += d.gradient.fixed_rows::<3>(3 * k) * (t.bend_scale * dwb[e]);
            }
        }
        if let Some(h) = hess {
            for e in 0..3 {
                let Some(de) = &derivs[e] else { continue };
                for g in 0..3 {
                    let Some(dg) = &derivs[g] else { continue };
                    let w = t.bend_scale
                        * mat.norm_sq_second(
                            t.a_bar_inv,
                            &matrix(&SECOND_FORM_BASIS[e]),
                            &matrix(&SECOND_FORM_BASIS[g]),
                        );
                    for (k, &s) in slots[e].iter().enumerate() {
                        for (l, &r) in slots[g].iter().enumerate() {
                            let mut block = h.fixed_view_mut::<3, 3>(3 * s, 3 * r);
                            block += de.gradient.fixed_rows::<3>(3 * k)
                                * dg.gradient.fixed_rows::<3>(3 * l).transpose()
                                * w;
                        }
                    }
                }
                let w = t.bend_scale * dwb[e];
                for (k, &s) in slots[e].iter().enumerate() {
                    for (l, &r) in slots[e].iter().enumerate() {
                        let mut block = h.fixed_view_mut::<3, 3>(3 * s, 3 * r);
                        block += de.hessian.fixed_view::<3, 3>(3 * k, 3 * l) * w;
                    }
                }
            }
        }
    }

    /// Adds the gradient of face `f` at local DOFs `x_e` to `grad` (compact
    /// layout).
    pub fn add_element_gradient(&self, f: usize, x_e: &[f64], grad: &mut [f64]) {
        let mut full = SVector::<f64, 18>::zeros();
        self.element_derivatives(f, x_e, &mut full, None);
        for slot in 0..6 {
            if let Some(c) = self.compact_slot(f, slot) {
                for d in 0..3 {
                    grad[3 * c + d] += full[3 * slot + d];
                }
            }
        }
    }

    /// Adds the Hessian of face `f` at local DOFs `x_e` to `hess` (compact
    /// layout).
    pub fn add_element_hessian(&self, f: usize, x_e: &[f64], hess: &mut DMatrixViewMut<'_, f64>) {
        let mut grad = SVector::<f64, 18>::zeros();
        let mut full = SMatrix::<f64, 18, 18>::zeros();
        self.element_derivatives(f, x_e, &mut grad, Some(&mut full));
        for s in 0..6 {
            let Some(cs) = self.compact_slot(f, s) else {
                continue;
            };
            for r in 0..6 {
                let Some(cr) = self.compact_slot(f, r) else {
                    continue;
                };
                let mut block = hess.fixed_view_mut::<3, 3>(3 * cs, 3 * cr);
                block += full.fixed_view::<3, 3>(3 * s, 3 * r);
            }
        }
    }

    /// Maps a full-stencil slot (0–5) to its position in the compact local
    /// layout of face `f`, or `None` for an absent opposite vertex.
    fn compact_slot(&self, f: usize, slot: usize) -> Option<usize> {
        if slot < 3 {
            Some(slot)
        } else {
            self.opposite_slots[f][slot - 3].map(usize::from)
        }
    }
}

fn local_vertex(x_e: &[f64], slot: usize) -> Vector3<f64> {
    Vector3::new(x_e[3 * slot], x_e[3 * slot + 1], x_e[3 * slot + 2])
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
}
