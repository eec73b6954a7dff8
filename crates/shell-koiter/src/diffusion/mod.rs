//! Through-thickness and in-plane diffusion of moisture or heat in the shell
//! (thesis §2.4, eqs. 2.4–2.5).
//!
//! The field m(u, z, t) (extra moisture, or temperature) lives on the prisms
//! f × \[−h_f/2, h_f/2\] and obeys ∂m/∂t = D Δm inside them (thesis eq. 2.4),
//! with fluxes through the top and bottom faces as sources. It is
//! discretised with bilinear Galerkin elements: two unknowns per vertex, the
//! values m⁺ᵥ on the top face (z = +h/2) and m⁻ᵥ on the bottom face
//! (z = −h/2), with basis functions ψᵥ^± = λᵥ(u) (h/2 ± z)/h, λᵥ the hat
//! functions. The element matrices are closed-form integrals over the face's
//! **rest** metric ā, so diffusion runs on the grown or swollen geometry;
//! see [`element`] for the formulas.
//!
//! ## Time stepping
//! Implicit Euler, thesis eq. 2.5 with the Robin part of the sources moved
//! to the left:
//!
//! $$(M + \Delta t\,D\,K + \Delta t\,R)\,m^{n+1} = M m^n + \Delta t\, f^n,$$
//!
//! where $f^n = M s^n$ is the load of the sources over the step (see
//! [`sources`] for what they mean) and $R$ the exchange matrix (κ times the
//! face mass on the exchanging faces; symmetric positive semi-definite, so
//! the system stays SPD). Without sources ∫ m dV = 1ᵀ M m is conserved to
//! round-off, since every row of K sums to zero.
//!
//! With [`MassMatrix::Lumped`] the zero-order integrals use nodal quadrature
//! (see [`element`]): M is diagonal and the step obeys a discrete maximum
//! principle on meshes without obtuse angles, at the price of a lower-order
//! through-thickness profile. Conservation holds for both.
//!
//! The matrix has the fixed sparsity of the mesh: the pattern and faer's
//! symbolic Cholesky analysis are built once; the numeric factorisation is
//! redone only when Δt, the exchange coefficients or the rest state change.
//!
//! ## DOF layout
//! Global unknown `v` is m⁺ᵥ and `n + v` is m⁻ᵥ (n vertices), so
//! [`Diffusion::top`] and [`Diffusion::bottom`] are contiguous. Vertices no
//! face uses are left out of the system and keep their values.

pub mod element;
pub mod sources;

use geom_common::TriMesh;
use geom_common::assembly::{Assembler, HessianPattern, PsdProjection};
use geom_common::linear_solver::SparseCholesky;
use nalgebra::{Matrix2, Vector3};
use serde::{Deserialize, Serialize};

use crate::checks::{check_len, check_rest_metric};
use crate::error::{Result, ShellError};
use crate::rest_state::ShellRestState;
use element::{ElementMatrices, FaceGeometry, Kind};
use sources::SourceContext;
pub use sources::{
    Exchange, Flux, HeatFeed, HeatShape, HeatSource, Region, Side, Source, TimeWindow,
};

/// Per-face means of the vertex values, m_f^± = (m^±ᵢ + m^±ⱼ + m^±ₖ) / 3:
/// the per-face moisture the swelling rest states of thesis §2.3 take.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceAverages {
    /// m_f⁺ per face.
    pub top: Vec<f64>,
    /// m_f⁻ per face.
    pub bottom: Vec<f64>,
}

/// The mass matrix of the prism elements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MassMatrix {
    /// The Galerkin (consistent) $M_e = Z\otimes P$ of thesis eq. 2.5.
    #[default]
    Consistent,
    /// Nodal quadrature of the zero-order terms of M, K and the exchange: m
    /// stays ≥ 0 under non-negative sources on meshes without obtuse angles.
    Lumped,
}

/// What the current factorisation was computed for.
#[derive(Debug, Clone, PartialEq)]
struct FactorKey {
    dt: f64,
    exchange: Vec<[f64; 2]>,
}

/// The diffusion solver of thesis §2.4 on a fixed mesh connectivity.
#[derive(Debug)]
pub struct Diffusion {
    faces: Vec<[usize; 3]>,
    positions: Vec<Vector3<f64>>,
    dofs: Vec<[usize; 6]>,
    geometry: Vec<FaceGeometry>,
    coefficient: f64,
    /// Per-face D_f / D.
    diffusivity: Vec<f64>,
    mass_matrix: MassMatrix,
    /// m⁺ for every vertex, then m⁻.
    values: Vec<f64>,
    /// ∫ ψ_d dV of every global unknown.
    volume_weights: Vec<f64>,
    assembler: Assembler,
    cholesky: SparseCholesky,
    mass: Vec<f64>,
    stiffness: Vec<f64>,
    exchange: Vec<f64>,
    system: Vec<f64>,
    zeros: Vec<f64>,
    factored_for: Option<FactorKey>,
    factorizations: usize,
}

impl Diffusion {
    /// A solver on `mesh` with the rest forms ā and thicknesses of `rest` and
    /// diffusion coefficient `coefficient` (D > 0); all values start at 0.
    ///
    /// `mesh` supplies the connectivity and the positions that heat sources
    /// and region predicates see (update them with
    /// [`set_positions`](Self::set_positions)).
    ///
    /// # Errors
    /// [`ShellError::FieldLength`] if `rest` does not have one entry per face,
    /// [`ShellError::InvalidParameter`] if D is not finite and positive.
    pub fn new(mesh: &TriMesh, rest: &ShellRestState, coefficient: f64) -> Result<Self> {
        let n = rest.num_faces();
        check_len("rest state", n, mesh.num_faces())?;
        let a_bar: Vec<Matrix2<f64>> = (0..n).map(|f| *rest.a_bar(f)).collect();
        let thickness: Vec<f64> = (0..n).map(|f| rest.thickness(f)).collect();
        Self::from_forms(mesh, &a_bar, &thickness, coefficient)
    }

    /// A solver on `mesh` with per-face rest forms `a_bar` (in each face's
    /// barycentric basis, as in [`ShellRestState`]), per-face `thickness` and
    /// coefficient D; all values start at 0.
    ///
    /// # Errors
    /// [`ShellError::FieldLength`] for wrong lengths,
    /// [`ShellError::RestMetricNotSpd`] for an ā that is not symmetric
    /// positive definite, [`ShellError::InvalidValue`] for a thickness that is
    /// not finite and positive, [`ShellError::InvalidParameter`] for D.
    pub fn from_forms(
        mesh: &TriMesh,
        a_bar: &[Matrix2<f64>],
        thickness: &[f64],
        coefficient: f64,
    ) -> Result<Self> {
        if !(coefficient.is_finite() && coefficient > 0.0) {
            return Err(ShellError::InvalidParameter {
                name: "diffusion coefficient D".into(),
                value: coefficient,
                reason: "must be finite and > 0",
            });
        }
        let nv = mesh.num_vertices();
        let faces = mesh.faces().to_vec();
        let faces_len = faces.len();
        let geometry = face_geometry(a_bar, thickness, faces.len())?;
        let dofs: Vec<[usize; 6]> = faces
            .iter()
            .map(|&[i, j, k]| [i, j, k, nv + i, nv + j, nv + k])
            .collect();
        let mut used = vec![false; nv];
        for &v in faces.iter().flatten() {
            used[v] = true;
        }
        let removed: Vec<usize> = (0..nv)
            .filter(|&v| !used[v])
            .flat_map(|v| [v, nv + v])
            .collect();
        let energy = ElementMatrices {
            dofs: &dofs,
            faces: &geometry,
            kind: Kind::Mass,
            diffusivity: &[],
            lumped: false,
        };
        let pattern = HessianPattern::with_removed_dofs(&energy, 2 * nv, &removed);
        let cholesky = SparseCholesky::from_pattern(&pattern)?;
        let nnz = pattern.nnz();
        let mut solver = Self {
            faces,
            positions: mesh.positions().to_vec(),
            dofs,
            geometry,
            coefficient,
            diffusivity: vec![1.0; faces_len],
            mass_matrix: MassMatrix::Consistent,
            values: vec![0.0; 2 * nv],
            volume_weights: Vec::new(),
            assembler: Assembler::new(pattern),
            cholesky,
            mass: vec![0.0; nnz],
            stiffness: vec![0.0; nnz],
            exchange: vec![0.0; nnz],
            system: vec![0.0; nnz],
            zeros: vec![0.0; 2 * nv],
            factored_for: None,
            factorizations: 0,
        };
        solver.rebuild_matrices();
        Ok(solver)
    }

    /// Replaces the rest forms and thicknesses by those of `rest` (after
    /// swelling, say); the next step refactors.
    ///
    /// # Errors
    /// As [`set_rest_forms`](Self::set_rest_forms).
    pub fn set_rest_state(&mut self, rest: &ShellRestState) -> Result<()> {
        let n = rest.num_faces();
        check_len("rest state", n, self.faces.len())?;
        let a_bar: Vec<Matrix2<f64>> = (0..n).map(|f| *rest.a_bar(f)).collect();
        let thickness: Vec<f64> = (0..n).map(|f| rest.thickness(f)).collect();
        self.set_rest_forms(&a_bar, &thickness)
    }

    /// Replaces the per-face rest forms ā and thicknesses; the next step
    /// refactors. On error nothing changes.
    ///
    /// # Errors
    /// [`ShellError::FieldLength`], [`ShellError::RestMetricNotSpd`] or
    /// [`ShellError::InvalidValue`] as in [`from_forms`](Self::from_forms).
    pub fn set_rest_forms(&mut self, a_bar: &[Matrix2<f64>], thickness: &[f64]) -> Result<()> {
        self.geometry = face_geometry(a_bar, thickness, self.faces.len())?;
        self.rebuild_matrices();
        Ok(())
    }

    /// Sets a per-face diffusion coefficient D_f = `relative[f]` · D (less
    /// porous regions diffuse slower); the next step refactors. On error
    /// nothing changes.
    ///
    /// # Errors
    /// [`ShellError::FieldLength`] for a wrong length,
    /// [`ShellError::InvalidValue`] naming the first face whose factor is not
    /// finite and > 0.
    pub fn set_relative_diffusivity(&mut self, relative: &[f64]) -> Result<()> {
        check_len("relative diffusivity", relative.len(), self.faces.len())?;
        if let Some((face, &value)) = relative
            .iter()
            .enumerate()
            .find(|(_, x)| !(x.is_finite() && **x > 0.0))
        {
            return Err(ShellError::InvalidValue {
                name: "relative diffusivity".into(),
                index: face,
                value,
                reason: "must be finite and > 0",
            });
        }
        self.diffusivity.copy_from_slice(relative);
        self.rebuild_matrices();
        Ok(())
    }

    /// Chooses the consistent (default) or lumped mass matrix; the next step
    /// refactors.
    pub fn set_mass_matrix(&mut self, mass_matrix: MassMatrix) {
        self.mass_matrix = mass_matrix;
        self.rebuild_matrices();
    }

    /// The mass matrix in use.
    pub fn mass_matrix(&self) -> MassMatrix {
        self.mass_matrix
    }

    /// The per-face factors D_f / D (all 1 unless
    /// [`set_relative_diffusivity`](Self::set_relative_diffusivity) was called).
    pub fn relative_diffusivity(&self) -> &[f64] {
        &self.diffusivity
    }

    /// Replaces the vertex positions that heat sources measure distances
    /// and facing from (the deformed shell). The diffusion matrices do not
    /// depend on them.
    ///
    /// # Errors
    /// [`ShellError::FieldLength`] for a wrong length,
    /// [`ShellError::InvalidValue`] for a non-finite coordinate.
    pub fn set_positions(&mut self, positions: &[Vector3<f64>]) -> Result<()> {
        check_len("positions", positions.len(), self.num_vertices())?;
        for (v, p) in positions.iter().enumerate() {
            if let Some(&c) = p.iter().find(|c| !c.is_finite()) {
                return Err(ShellError::InvalidValue {
                    name: "positions".into(),
                    index: v,
                    value: c,
                    reason: "coordinates must be finite",
                });
            }
        }
        self.positions.copy_from_slice(positions);
        Ok(())
    }

    /// Sets m⁺ (`top`) and m⁻ (`bottom`) at every vertex. On error nothing
    /// changes.
    ///
    /// # Errors
    /// [`ShellError::FieldLength`] for a wrong length,
    /// [`ShellError::InvalidValue`] naming the first vertex with a NaN or
    /// infinite value.
    pub fn set_values(&mut self, top: &[f64], bottom: &[f64]) -> Result<()> {
        let n = self.num_vertices();
        for (name, field) in [("top", top), ("bottom", bottom)] {
            check_len(name, field.len(), n)?;
            if let Some((v, &value)) = field.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(ShellError::InvalidValue {
                    name: name.into(),
                    index: v,
                    value,
                    reason: "initial values must be finite",
                });
            }
        }
        self.values[..n].copy_from_slice(top);
        self.values[n..].copy_from_slice(bottom);
        Ok(())
    }

    /// Advances from time `time` to `time + dt` by one implicit Euler step
    /// (thesis eq. 2.5) under `sources` (time-averaged over the step; an
    /// empty list is a closed system).
    ///
    /// # Errors
    /// [`ShellError::InvalidParameter`] for dt ≤ 0, a non-finite `time` or an
    /// unusable source parameter, [`ShellError::IndexOutOfRange`] for a
    /// region naming a missing face or vertex, [`ShellError::Geom`] if the
    /// factorisation fails. On error the values are unchanged.
    pub fn step(&mut self, dt: f64, sources: &[Source], time: f64) -> Result<()> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ShellError::InvalidParameter {
                name: "dt".into(),
                value: dt,
                reason: "the time step must be finite and > 0",
            });
        }
        if !time.is_finite() {
            return Err(ShellError::InvalidParameter {
                name: "time".into(),
                value: time,
                reason: "must be finite",
            });
        }
        let step = SourceContext {
            faces: &self.faces,
            positions: &self.positions,
            geometry: &self.geometry,
        }
        .evaluate(sources, time, dt)?;
        let key = FactorKey {
            dt,
            exchange: step.exchange,
        };
        if self.factored_for.as_ref() != Some(&key) {
            self.factor(&key)?;
        }

        let pattern = self.assembler.pattern();
        let nf = pattern.num_free();
        let mut m = vec![0.0; nf];
        pattern.gather_free(&self.values, &mut m);
        let mut rhs = vec![0.0; nf];
        pattern.sym_mul_into(&self.mass, &m, &mut rhs);
        let mut load = vec![0.0; nf];
        pattern.gather_free(&step.load, &mut load);
        for (r, l) in rhs.iter_mut().zip(&load) {
            *r += dt * l;
        }
        self.cholesky.solve_in_place(&mut rhs);
        pattern.scatter_free(&rhs, &mut self.values);
        Ok(())
    }

    /// m⁺ at every vertex (the top face, z = +h/2).
    pub fn top(&self) -> &[f64] {
        &self.values[..self.num_vertices()]
    }

    /// m⁻ at every vertex (the bottom face, z = −h/2).
    pub fn bottom(&self) -> &[f64] {
        &self.values[self.num_vertices()..]
    }

    /// The total ∫ m dV over all prisms = 1ᵀ M m: each unknown weighs
    /// ∫ ψ dV = Σ_{f ∋ v} A_f h_f / 6.
    pub fn total(&self) -> f64 {
        self.values
            .iter()
            .zip(&self.volume_weights)
            .map(|(m, w)| m * w)
            .sum()
    }

    /// The volume Σ_f A_f h_f of the rest prisms.
    pub fn volume(&self) -> f64 {
        self.geometry.iter().map(|g| g.area * g.thickness).sum()
    }

    /// The rest area Σ_f w_f A_f of `region` (the area a flux over it
    /// enters through, per face side).
    ///
    /// # Errors
    /// [`ShellError::IndexOutOfRange`] for a missing face or vertex.
    pub fn region_area(&self, region: &Region) -> Result<f64> {
        let w = region.face_weights(&self.faces, self.num_vertices(), "region")?;
        Ok(w.iter().zip(&self.geometry).map(|(w, g)| w * g.area).sum())
    }

    /// Per-face means m_f^± of the vertex values.
    pub fn face_averages(&self) -> FaceAverages {
        let (top, bottom) = (self.top(), self.bottom());
        let mean = |x: &[f64], f: &[usize; 3]| (x[f[0]] + x[f[1]] + x[f[2]]) / 3.0;
        FaceAverages {
            top: self.faces.iter().map(|f| mean(top, f)).collect(),
            bottom: self.faces.iter().map(|f| mean(bottom, f)).collect(),
        }
    }

    /// Number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Number of faces.
    pub fn num_faces(&self) -> usize {
        self.faces.len()
    }

    /// The diffusion coefficient D.
    pub fn coefficient(&self) -> f64 {
        self.coefficient
    }

    /// Numeric factorisations performed so far (one per change of Δt,
    /// exchange coefficients or rest state; the symbolic one is done once).
    pub fn factorizations(&self) -> usize {
        self.factorizations
    }

    /// Recomputes M, K and the volume weights from the current geometry and
    /// forgets the factorisation.
    fn rebuild_matrices(&mut self) {
        for (kind, values) in [
            (Kind::Mass, &mut self.mass),
            (Kind::Stiffness, &mut self.stiffness),
        ] {
            let energy = ElementMatrices {
                dofs: &self.dofs,
                faces: &self.geometry,
                kind,
                diffusivity: &self.diffusivity,
                lumped: self.mass_matrix == MassMatrix::Lumped,
            };
            self.assembler
                .hessian_into(&energy, &self.zeros, PsdProjection::None, values);
        }
        self.volume_weights = vec![0.0; 2 * self.num_vertices()];
        for (dofs, g) in self.dofs.iter().zip(&self.geometry) {
            for &d in dofs {
                self.volume_weights[d] += g.area * g.thickness / 6.0;
            }
        }
        self.factored_for = None;
    }

    /// Assembles and factors M + Δt D K + Δt R for `key`.
    fn factor(&mut self, key: &FactorKey) -> Result<()> {
        self.factored_for = None;
        let has_exchange = key.exchange.iter().flatten().any(|&k| k != 0.0);
        if has_exchange {
            let energy = ElementMatrices {
                dofs: &self.dofs,
                faces: &self.geometry,
                kind: Kind::Exchange(&key.exchange),
                diffusivity: &self.diffusivity,
                lumped: self.mass_matrix == MassMatrix::Lumped,
            };
            self.assembler.hessian_into(
                &energy,
                &self.zeros,
                PsdProjection::None,
                &mut self.exchange,
            );
        } else {
            self.exchange.fill(0.0);
        }
        let (dt, d) = (key.dt, self.coefficient);
        for (((a, m), k), r) in self
            .system
            .iter_mut()
            .zip(&self.mass)
            .zip(&self.stiffness)
            .zip(&self.exchange)
        {
            *a = m + dt * d * k + dt * r;
        }
        self.factorizations += 1;
        self.cholesky.factor(&self.system)?;
        self.factored_for = Some(key.clone());
        Ok(())
    }
}

/// Validates per-face ā and h and computes the element geometry.
fn face_geometry(
    a_bar: &[Matrix2<f64>],
    thickness: &[f64],
    num_faces: usize,
) -> Result<Vec<FaceGeometry>> {
    check_len("a_bar", a_bar.len(), num_faces)?;
    check_len("thickness", thickness.len(), num_faces)?;
    a_bar
        .iter()
        .zip(thickness)
        .enumerate()
        .map(|(face, (a, &h))| {
            check_rest_metric(face, a)?;
            if !(h.is_finite() && h > 0.0) {
                return Err(ShellError::InvalidValue {
                    name: "thickness".into(),
                    index: face,
                    value: h,
                    reason: "must be finite and > 0",
                });
            }
            Ok(FaceGeometry::new(a, h))
        })
        .collect()
}
