//! Moving-least-squares deformation gradients.
//!
//! For a point `i` with neighbours 𝒩ᵢ, rest coordinates `Xⱼ = Xⱼⁱ ∈ ℝᴰ`
//! ([`crate::tangent_plane`]) and weights `wⱼ`, the MLS deformation gradient is
//! the 3×D matrix minimising `Σⱼ wⱼ ‖F Xⱼ − (yⱼ − yᵢ)‖²` (thesis eq. 3.1 and
//! the display after it), with the closed form
//!
//! $$F_i = \mathbf{Y W X}^T (\mathbf{X W X}^T)^{-1}$$
//!
//! (thesis, closed form below eq. 3.1 for D = 2; eq. 4.3 for D = 3), where
//! the columns of X (D × n) are the `Xⱼ`, those of Y (3 × n) the offsets
//! `yⱼ − yᵢ`, and `W = diag(wⱼ)`. Chapter 3 weighs by the masses `mⱼ`, chapter 4
//! by distance; see [`weights`] for both.
//!
//! F is linear in the positions. [`MlsStencils`] precomputes at rest, per
//! neighbour, `cⱼ = wⱼ (X W Xᵀ)⁻¹ Xⱼ ∈ ℝᴰ`, so that
//!
//! $$F_i = \sum_j (y_j - y_i)\, c_j^T,\qquad
//!   \frac{\partial F_i}{\partial y_j} = e \otimes c_j,\qquad
//!   \frac{\partial F_i}{\partial y_i} = -e \otimes \sum_j c_j,$$
//!
//! i.e. `∂F_{kl}/∂y_{a,m} = δ_{km} c_{a,l}`. Energies ψ(Fᵢ) then get their
//! gradients and Hessians by the chain rule
//! ([`MlsStencils::gradient_into`], [`MlsStencils::hessian_into`]).
//!
//! **Local DOF layout** of stencil `i` (all helpers): the centre point `i`
//! first, then its neighbours in stored order, three coordinates each:
//! `[yᵢ.x, yᵢ.y, yᵢ.z, y_{j₁}.x, …]`, length `3 (n + 1)`.
//! **vec(F)** is column-major: entry `(k, l)` of the 3×D matrix is at
//! `k + 3 l`.
//!
//! D = 2 (thin plates, [`PlateStencils`]) and D = 3 (solids,
//! [`SolidStencils`]) share one generic implementation.

mod stencil;
pub mod weights;

pub use stencil::{MlsStencils, PlateStencils, SolidStencils};
pub use weights::{PointWeights, Uniform, WeightFn, WendlandWeights};

/// Options of [`MlsStencils::try_new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MlsOptions {
    /// Largest accepted condition number `λ_max / λ_min` of the moment
    /// matrix `X W Xᵀ`. Beyond it the neighbourhood counts as degenerate
    /// (collinear for D = 2, coplanar for D = 3) and
    /// [`crate::Error::SingularMoment`] is returned. Default `1e8`: F then
    /// loses at most about eight of sixteen digits, while well-spread
    /// neighbourhoods have conditions below 10³.
    pub max_condition: f64,
}

impl Default for MlsOptions {
    fn default() -> Self {
        Self { max_condition: 1e8 }
    }
}
