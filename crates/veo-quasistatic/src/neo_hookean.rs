//! The compressible Neo-Hookean energy density of thesis eq. 4.4 and its
//! derivatives in F and in the Lamé parameters.
//!
//! $$\Psi(F) = \frac{\mu}{2}(\operatorname{tr} F^\top F - 3) - \mu \log J
//!   + \frac{\lambda}{2}(J - 1)^2,\qquad J = \det F$$
//!
//! With $g = \partial J/\partial F = \operatorname{cof} F$ and
//! $\partial^2 J/\partial F_{ij}\partial F_{kl} = \epsilon_{ikm}\epsilon_{jln}F_{mn}$
//! (denoted $H_J$),
//!
//! $$P = \mu F + \Big(\lambda (J-1) - \frac{\mu}{J}\Big) g,\qquad
//!   \frac{\partial^2 \Psi}{\partial F^2} = \mu A + \lambda B,$$
//! $$A = I + \frac{g g^\top}{J^2} - \frac{H_J}{J},\qquad
//!   B = g g^\top + (J - 1) H_J .$$
//!
//! Ψ, P and the Hessian are linear in (μ, λ), which the parameter
//! derivatives used for learning exploit. Matrices over F use the
//! column-major vec(F) of [`geom_common::mls`]: entry `(k, l)` at `k + 3l`.
//! Ψ is `+∞` for `J ≤ 0` (inverted or degenerate neighbourhood), so Newton's
//! line search backs off from such states.

use nalgebra::{Matrix3, SMatrix, SVector};

use crate::material::LameParameters;

/// 9×9 matrices over column-major vec(F).
pub type Matrix9 = SMatrix<f64, 9, 9>;

/// The cofactor matrix $\operatorname{cof} F = \partial \det F / \partial F$:
/// its columns are $f_1 \times f_2$, $f_2 \times f_0$, $f_0 \times f_1$.
#[allow(non_snake_case)]
pub fn cofactor(F: &Matrix3<f64>) -> Matrix3<f64> {
    let (f0, f1, f2) = (F.column(0), F.column(1), F.column(2));
    Matrix3::from_columns(&[f1.cross(&f2), f2.cross(&f0), f0.cross(&f1)])
}

/// Ψ(F) of eq. 4.4; `+∞` if `det F ≤ 0`.
#[allow(non_snake_case)]
pub fn energy_density(F: &Matrix3<f64>, lame: LameParameters) -> f64 {
    let J = F.determinant();
    if J <= 0.0 {
        return f64::INFINITY;
    }
    let (mu, lambda) = (lame.mu, lame.lambda);
    0.5 * mu * (F.norm_squared() - 3.0) - mu * J.ln() + 0.5 * lambda * (J - 1.0).powi(2)
}

/// First Piola–Kirchhoff stress $P = \partial\Psi/\partial F$. Meaningful for
/// `det F > 0` only.
#[allow(non_snake_case)]
pub fn first_piola(F: &Matrix3<f64>, lame: LameParameters) -> Matrix3<f64> {
    let J = F.determinant();
    F * lame.mu + cofactor(F) * (lame.lambda * (J - 1.0) - lame.mu / J)
}

/// $(\partial\Psi/\partial\mu, \partial\Psi/\partial\lambda)
/// = (\tfrac12(\operatorname{tr}F^\top F - 3) - \log J,\ \tfrac12(J-1)^2)$.
#[allow(non_snake_case)]
pub fn energy_parameter_derivatives(F: &Matrix3<f64>) -> [f64; 2] {
    let J = F.determinant();
    [
        0.5 * (F.norm_squared() - 3.0) - J.ln(),
        0.5 * (J - 1.0).powi(2),
    ]
}

/// $(\partial P/\partial\mu, \partial P/\partial\lambda)
/// = (F - \operatorname{cof}F / J,\ (J-1)\operatorname{cof} F)$.
#[allow(non_snake_case)]
pub fn stress_parameter_derivatives(F: &Matrix3<f64>) -> [Matrix3<f64>; 2] {
    let J = F.determinant();
    let g = cofactor(F);
    [F - g / J, g * (J - 1.0)]
}

/// The two parts of $\partial^2\Psi/\partial F^2 = \mu A + \lambda B$ (module
/// docs), so that the Hessian of any (μ, λ) and its parameter derivatives
/// come from one evaluation.
#[allow(non_snake_case)]
pub fn stiffness_parts(F: &Matrix3<f64>) -> [Matrix9; 2] {
    let J = F.determinant();
    let g = SVector::<f64, 9>::from_column_slice(cofactor(F).as_slice());
    let hj = determinant_hessian(F);
    let ggt = g * g.transpose();
    let a = Matrix9::identity() + ggt / (J * J) - hj / J;
    let b = ggt + hj * (J - 1.0);
    [a, b]
}

/// $\partial^2\Psi/\partial F^2$ over column-major vec(F).
#[allow(non_snake_case)]
pub fn stiffness(F: &Matrix3<f64>, lame: LameParameters) -> Matrix9 {
    let [a, b] = stiffness_parts(F);
    a * lame.mu + b * lame.lambda
}

/// $H_J$: $\partial^2 J / \partial F_{ij}\partial F_{kl} =
/// \epsilon_{ikm}\epsilon_{jln}F_{mn}$, at row `i + 3j`, column `k + 3l`.
#[allow(non_snake_case)]
fn determinant_hessian(F: &Matrix3<f64>) -> Matrix9 {
    let mut h = Matrix9::zeros();
    for i in 0..3 {
        for k in 0..3 {
            if i == k {
                continue;
            }
            // ε_{ikm} is non-zero only for the third index m.
            let m = 3 - i - k;
            let e_ikm = levi_civita(i, k, m);
            for j in 0..3 {
                for l in 0..3 {
                    if j == l {
                        continue;
                    }
                    let n = 3 - j - l;
                    h[(i + 3 * j, k + 3 * l)] = e_ikm * levi_civita(j, l, n) * F[(m, n)];
                }
            }
        }
    }
    h
}

/// ε_{abc} for a permutation (a, b, c) of (0, 1, 2).
fn levi_civita(a: usize, b: usize, c: usize) -> f64 {
    if (a + 1) % 3 == b && (b + 1) % 3 == c {
        1.0
    } else {
        -1.0
    }
}

/// Projects a symmetric 9×9 matrix onto eigenvalues ≥ `floor` (thesis
/// §4.2.3, "replace all eigenvalues smaller than ε with ε").
///
/// Returns whether the matrix was changed. A Cholesky test of `H − floor·I`
/// first skips the eigen-decomposition when nothing is to be clamped,
/// which is the common case near rest.
pub fn project_eigenvalues(h: &mut Matrix9, floor: f64) -> bool {
    let shifted = *h - Matrix9::identity() * floor;
    if shifted.cholesky().is_some() {
        return false;
    }
    let mut eigen = h.symmetric_eigen();
    eigen.eigenvalues.iter_mut().for_each(|v| *v = v.max(floor));
    *h = eigen.recompose();
    true
}

/// The eigen-system of ∂²Ψ/∂F² at `F` (J > 0) in closed form, from the
/// singular values of F (Teran et al. 2005; Smith et al. 2019): with
/// $F = U\Sigma V^\top$ (U, V orthogonal, det U det V = 1) the nine
/// eigenvectors are $\operatorname{vec}(U M V^\top)$ for
/// - $M = \operatorname{diag}(q)$, q an eigenvector of the 3×3 matrix
///   $\partial^2\hat\Psi/\partial\sigma_i\partial\sigma_j$, where
///   $\hat\Psi(\sigma) = \frac{\mu}{2}(\sum\sigma_i^2 - 3) - \mu\log J +
///   \frac{\lambda}{2}(J-1)^2$, $J = \sigma_1\sigma_2\sigma_3$:
///   diagonal $\mu + (\mu + \lambda J^2)/\sigma_i^2$, off-diagonal
///   $\lambda J^2/(\sigma_i\sigma_j) + \lambda(J-1)\sigma_k$;
/// - $M = (e_ie_j^\top \pm e_je_i^\top)/\sqrt2$ for each pair i < j, with
///   eigenvalue $\mu \mp (\lambda(J-1) - \mu/J)\,\sigma_k$ (k the third
///   index; the "twist" and "flip" modes, free of the 1/(σᵢ − σⱼ) of the
///   general formula).
///
/// Returns the eigenvalues and the eigenvectors (over column-major vec(F)).
#[allow(non_snake_case)]
pub fn stiffness_eigensystem(
    F: &Matrix3<f64>,
    lame: LameParameters,
) -> ([f64; 9], [SVector<f64, 9>; 9]) {
    let svd = F.svd(true, true);
    let (u, v_t) = (svd.u.expect("U requested"), svd.v_t.expect("Vᵀ requested"));
    // det U det V = sign(det F) = +1 for J > 0, so Ψ(U X Vᵀ) = Ψ(X).
    let s = svd.singular_values;
    let (mu, lambda) = (lame.mu, lame.lambda);
    let J = s[0] * s[1] * s[2];
    let mut diagonal = Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            diagonal[(i, j)] = if i == j {
                mu + (mu + lambda * J * J) / (s[i] * s[i])
            } else {
                lambda * J * J / (s[i] * s[j]) + lambda * (J - 1.0) * s[3 - i - j]
            };
        }
    }
    let scaling = diagonal.symmetric_eigen();
    let mode = |m: Matrix3<f64>| SVector::<f64, 9>::from_column_slice((u * m * v_t).as_slice());
    let mut values = [0.0; 9];
    let mut vectors = [SVector::<f64, 9>::zeros(); 9];
    for c in 0..3 {
        values[c] = scaling.eigenvalues[c];
        vectors[c] = mode(Matrix3::from_diagonal(
            &scaling.eigenvectors.column(c).into_owned(),
        ));
    }
    let twist_scale = lambda * (J - 1.0) - mu / J;
    let r = std::f64::consts::FRAC_1_SQRT_2;
    for (p, (i, j)) in [(0usize, 1usize), (0, 2), (1, 2)].into_iter().enumerate() {
        let k = 3 - i - j;
        let mut plus = Matrix3::zeros();
        plus[(i, j)] = r;
        plus[(j, i)] = r;
        let mut minus = Matrix3::zeros();
        minus[(i, j)] = r;
        minus[(j, i)] = -r;
        values[3 + 2 * p] = mu - twist_scale * s[k];
        vectors[3 + 2 * p] = mode(plus);
        values[4 + 2 * p] = mu + twist_scale * s[k];
        vectors[4 + 2 * p] = mode(minus);
    }
    (values, vectors)
}

/// ∂²Ψ/∂F² at `F` with every eigenvalue below `floor` raised to `floor`, by
/// the closed-form eigen-system of [`stiffness_eigensystem`]: the exact
/// stiffness plus $\sum_{\ell_a < \text{floor}} (\text{floor} - \ell_a)\,
/// v_a v_a^\top$. The same matrix as [`project_eigenvalues`] applied to
/// [`stiffness`], without a 9×9 numerical eigen-decomposition (one 3×3 SVD
/// and one 3×3 eigen-decomposition instead). Meaningful for J > 0 only.
#[allow(non_snake_case)]
pub fn projected_stiffness(F: &Matrix3<f64>, lame: LameParameters, floor: f64) -> Matrix9 {
    let mut h = stiffness(F, lame);
    let (values, vectors) = stiffness_eigensystem(F, lame);
    for (value, v) in values.iter().zip(&vectors) {
        if *value < floor {
            h += v * v.transpose() * (floor - value);
        }
    }
    h
}
