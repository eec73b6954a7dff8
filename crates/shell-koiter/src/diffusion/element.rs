//! Closed-form element matrices of the bilinear prism element (thesis §2.4)
//! and their assembly as quadratic [`ElementEnergy`] terms.
//!
//! ## Local layout
//! The six local unknowns of face f = (i, j, k) are
//! `[m⁺ᵢ, m⁺ⱼ, m⁺ₖ, m⁻ᵢ, m⁻ⱼ, m⁻ₖ]`: the top values of the three corners,
//! then the bottom values, in face order.
//!
//! ## Integrals
//! With $A = \tfrac12\sqrt{\det\bar a}$ the rest area of the face and
//! $G = \begin{bmatrix}-1 & 1 & 0\\ -1 & 0 & 1\end{bmatrix}$ the gradients of
//! the hat functions $\lambda_i, \lambda_j, \lambda_k$ in barycentric
//! coordinates $(u_1, u_2)$, the in-plane integrals over the face are
//!
//! - $P_{vw} = \int \lambda_v\lambda_w\,dA = \tfrac{A}{12}(1 + \delta_{vw})$,
//! - $L = \int \nabla\lambda^\top \bar a^{-1}\nabla\lambda\,dA = A\,G^\top\bar a^{-1}G$
//!   (the gradients are constant, so the integrand is),
//!
//! and with $\phi^\pm(z) = (h/2 \pm z)/h$ the through-thickness integrals over
//! $[-h/2, h/2]$ are
//!
//! - $Z = \int \phi^s\phi^t\,dz = \tfrac{h}{6}\begin{bmatrix}2 & 1\\ 1 & 2\end{bmatrix}$,
//! - $Y = \int \partial_z\phi^s\,\partial_z\phi^t\,dz = \tfrac1h\begin{bmatrix}1 & -1\\ -1 & 1\end{bmatrix}$.
//!
//! Since $\psi^\pm_v = \lambda_v\phi^\pm$, the prism's mass and stiffness
//! matrices are the Kronecker products
//! $M_e = Z \otimes P$ and $K_e = Z \otimes L + Y \otimes P$.
//! The surface mass of the top face ($z = h/2$, where $\phi^+ = 1$ and
//! $\phi^- = 0$) is $P$ on the top block, and likewise for the bottom.
//!
//! ## Lumped variant
//! Evaluating the zero-order integrals $P$ and $Z$ by nodal (vertex)
//! quadrature instead, $P^L = \tfrac{A}{3}I$ and $Z^L = \tfrac h2 I$, gives
//! the lumped mass $M^L_e = Z^L\otimes P^L = \tfrac{Ah}{6}I$ (the row sums of
//! $M_e$) and the stiffness $K^L_e = Z^L\otimes L + Y\otimes P^L$, which
//! couples m⁺ᵥ only to m⁻ᵥ across the thickness. Its off-diagonal entries
//! are $\tfrac h2 L_{vw}$ and $-\tfrac{A}{3h}$, so when no $L_{vw}$ is
//! positive (ā-Delaunay meshes: the cotangent weights are ≥ 0) the implicit
//! Euler matrix is an M-matrix and the step keeps m ≥ 0 under non-negative
//! sources (discrete maximum principle), which the consistent $M_e$ does not:
//! its positive off-diagonal entries make the dry face of a one-sided flux
//! go negative. The exchange matrix is lumped the same way, κ P^L.
//!
//! Consequences used by the solver and its tests: every row of $K_e$ sums to
//! zero ($G\mathbf 1 = 0$ and $Y\mathbf 1 = 0$), so constants are steady and
//! $\int m\,dV$ is conserved; $\mathbf 1^\top M_e\mathbf 1 = Ah$, the prism's
//! volume; and for a state uniform in the plane the generalised eigenvalue
//! of $(Y, Z)$ on the odd mode $(1, -1)$ is $(2/h)/(h/6) = 12/h^2$.

use geom_common::assembly::ElementEnergy;
use nalgebra::{DMatrixViewMut, Matrix2, Matrix2x3, Matrix3, Matrix6};

/// Rest quantities of one face that the element matrices need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FaceGeometry {
    /// Rest area $A = \tfrac12\sqrt{\det\bar a}$.
    pub area: f64,
    /// Thickness h.
    pub thickness: f64,
    /// In-plane stiffness $L = A\,G^\top\bar a^{-1}G$.
    pub laplacian: Matrix3<f64>,
}

impl FaceGeometry {
    /// The geometry of a face with rest form `a_bar` (assumed SPD) and
    /// thickness `thickness`.
    pub fn new(a_bar: &Matrix2<f64>, thickness: f64) -> Self {
        // ā is symmetric up to the caller's tolerance; its symmetric part
        // keeps the stiffness exactly symmetric.
        let a_sym = 0.5 * (a_bar + a_bar.transpose());
        let area = 0.5 * a_sym.determinant().sqrt();
        let a_inv = a_sym.try_inverse().expect("ā was checked SPD");
        let g = Matrix2x3::new(-1.0, 1.0, 0.0, -1.0, 0.0, 1.0);
        Self {
            area,
            thickness,
            laplacian: area * g.transpose() * a_inv * g,
        }
    }
}

/// $P = \int_f \lambda_v\lambda_w\,dA = \tfrac{A}{12}(1 + \delta_{vw})$ for a
/// face of rest area `area`.
pub fn face_mass(area: f64) -> Matrix3<f64> {
    let off = area / 12.0;
    Matrix3::from_fn(|r, c| if r == c { 2.0 * off } else { off })
}

/// The prism mass matrix $M_e = Z\otimes P$ of a face with rest form `a_bar`
/// and thickness `thickness`, in the local layout of the [module](crate::diffusion::element).
pub fn prism_mass(a_bar: &Matrix2<f64>, thickness: f64) -> Matrix6<f64> {
    mass_of(&FaceGeometry::new(a_bar, thickness))
}

/// The prism stiffness matrix $K_e = Z\otimes L + Y\otimes P$ of a face with
/// rest form `a_bar` and thickness `thickness`, in the local layout of
/// the [module](crate::diffusion::element).
pub fn prism_stiffness(a_bar: &Matrix2<f64>, thickness: f64) -> Matrix6<f64> {
    stiffness_of(&FaceGeometry::new(a_bar, thickness))
}

/// The lumped prism mass $M^L_e = \tfrac{Ah}{6}I$ of a face with rest form
/// `a_bar` and thickness `thickness` (see the [module](crate::diffusion::element)).
pub fn lumped_prism_mass(a_bar: &Matrix2<f64>, thickness: f64) -> Matrix6<f64> {
    lumped_mass_of(&FaceGeometry::new(a_bar, thickness))
}

/// The lumped prism stiffness $K^L_e = Z^L\otimes L + Y\otimes P^L$ of a
/// face with rest form `a_bar` and thickness `thickness`.
pub fn lumped_prism_stiffness(a_bar: &Matrix2<f64>, thickness: f64) -> Matrix6<f64> {
    lumped_stiffness_of(&FaceGeometry::new(a_bar, thickness))
}

/// $Z\otimes B$ plus, if given, $Y\otimes C$ for 3×3 blocks B, C.
fn kron(h: f64, b: &Matrix3<f64>, c: Option<&Matrix3<f64>>) -> Matrix6<f64> {
    let (z_diag, z_off) = (h / 3.0, h / 6.0);
    let mut out = Matrix6::zeros();
    for r in 0..3 {
        for s in 0..3 {
            let (mut same, mut cross) = (z_diag * b[(r, s)], z_off * b[(r, s)]);
            if let Some(c) = c {
                same += c[(r, s)] / h;
                cross -= c[(r, s)] / h;
            }
            out[(r, s)] = same;
            out[(r + 3, s + 3)] = same;
            out[(r, s + 3)] = cross;
            out[(r + 3, s)] = cross;
        }
    }
    out
}

pub(crate) fn mass_of(face: &FaceGeometry) -> Matrix6<f64> {
    kron(face.thickness, &face_mass(face.area), None)
}

pub(crate) fn stiffness_of(face: &FaceGeometry) -> Matrix6<f64> {
    kron(face.thickness, &face.laplacian, Some(&face_mass(face.area)))
}

pub(crate) fn lumped_mass_of(face: &FaceGeometry) -> Matrix6<f64> {
    Matrix6::from_diagonal_element(face.area * face.thickness / 6.0)
}

pub(crate) fn lumped_stiffness_of(face: &FaceGeometry) -> Matrix6<f64> {
    let h = face.thickness;
    let across = face.area / (3.0 * h);
    let mut out = Matrix6::zeros();
    for r in 0..3 {
        for s in 0..3 {
            out[(r, s)] = 0.5 * h * face.laplacian[(r, s)];
            out[(r + 3, s + 3)] = out[(r, s)];
        }
        out[(r, r)] += across;
        out[(r + 3, r + 3)] += across;
        out[(r, r + 3)] = -across;
        out[(r + 3, r)] = -across;
    }
    out
}

/// Which matrix an [`ElementMatrices`] assembles.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Kind<'a> {
    /// The prism mass $M_e$.
    Mass,
    /// The prism stiffness $K_e$.
    Stiffness,
    /// The Robin exchange $\kappa^+ P$ on the top block plus $\kappa^- P$ on
    /// the bottom block, with per-face rates `[κ⁺, κ⁻]`.
    Exchange(&'a [[f64; 2]]),
}

/// One of the element matrices as the Hessian of the quadratic energy
/// $\tfrac12 x_e^\top A_e x_e$ per face, so that the shared [`ElementEnergy`]
/// assembly (parallel and thread-count independent) fills it.
pub(crate) struct ElementMatrices<'a> {
    pub dofs: &'a [[usize; 6]],
    pub faces: &'a [FaceGeometry],
    pub kind: Kind<'a>,
    /// Per-face factor of the stiffness (relative diffusivity D_f / D).
    pub diffusivity: &'a [f64],
    /// Nodal quadrature of the zero-order integrals (the lumped variant).
    pub lumped: bool,
}

impl ElementMatrices<'_> {
    fn matrix(&self, e: usize) -> Matrix6<f64> {
        let face = &self.faces[e];
        match (self.kind, self.lumped) {
            (Kind::Mass, false) => mass_of(face),
            (Kind::Mass, true) => lumped_mass_of(face),
            (Kind::Stiffness, false) => stiffness_of(face) * self.diffusivity[e],
            (Kind::Stiffness, true) => lumped_stiffness_of(face) * self.diffusivity[e],
            (Kind::Exchange(rates), lumped) => {
                let p = if lumped {
                    Matrix3::from_diagonal_element(face.area / 3.0)
                } else {
                    face_mass(face.area)
                };
                let [top, bottom] = rates[e];
                let mut out = Matrix6::zeros();
                out.fixed_view_mut::<3, 3>(0, 0).copy_from(&(top * p));
                out.fixed_view_mut::<3, 3>(3, 3).copy_from(&(bottom * p));
                out
            }
        }
    }
}

impl ElementEnergy for ElementMatrices<'_> {
    fn num_elements(&self) -> usize {
        self.faces.len()
    }

    fn element_dofs(&self, e: usize) -> &[usize] {
        &self.dofs[e]
    }

    fn element_value(&self, e: usize, x_e: &[f64]) -> f64 {
        let a = self.matrix(e);
        let mut v = 0.0;
        for r in 0..6 {
            for c in 0..6 {
                v += x_e[r] * a[(r, c)] * x_e[c];
            }
        }
        0.5 * v
    }

    fn element_gradient_into(&self, e: usize, x_e: &[f64], grad: &mut [f64]) {
        let a = self.matrix(e);
        for (r, g) in grad.iter_mut().enumerate() {
            *g = (0..6).map(|c| a[(r, c)] * x_e[c]).sum();
        }
    }

    fn element_hessian_into(&self, e: usize, _x_e: &[f64], mut hess: DMatrixViewMut<'_, f64>) {
        hess.copy_from(&self.matrix(e));
    }
}
