//! The St.Venant–Kirchhoff norm of the Koiter energy.

use nalgebra::Matrix2;

/// Isotropic St.Venant–Kirchhoff shell material, given by Young's modulus and
/// Poisson's ratio.
///
/// The Koiter energy measures strains M (2×2, in the face's barycentric
/// basis, already multiplied by ā⁻¹) with
/// ‖M‖²_SV = (α/2) tr²M + β tr(M²), α = Eν/(1 − ν²), β = E/(2(1 + ν))
/// (thesis eq. 2.2 and the definitions below it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StVK {
    /// α = Eν/(1 − ν²).
    pub alpha: f64,
    /// β = E/(2(1 + ν)).
    pub beta: f64,
}

impl StVK {
    /// The material of Young's modulus `young` and Poisson's ratio `poisson`.
    pub fn new(young: f64, poisson: f64) -> Self {
        Self {
            alpha: young * poisson / (1.0 - poisson * poisson),
            beta: young / (2.0 * (1.0 + poisson)),
        }
    }

    /// ‖ā⁻¹ D‖²_SV for a symmetric D (a − ā or b − b̄), with `a_bar_inv` = ā⁻¹.
    pub fn norm_sq(&self, a_bar_inv: &Matrix2<f64>, d: &Matrix2<f64>) -> f64 {
        let m = a_bar_inv * d;
        0.5 * self.alpha * m.trace().powi(2) + self.beta * (m * m).trace()
    }

    /// ∂‖ā⁻¹D‖²_SV/∂D = α tr(ā⁻¹D) ā⁻¹ + 2β ā⁻¹ D ā⁻¹ (a symmetric matrix: the
    /// derivative along a symmetric dD is its Frobenius product with dD).
    pub fn norm_sq_gradient(&self, a_bar_inv: &Matrix2<f64>, d: &Matrix2<f64>) -> Matrix2<f64> {
        let m = a_bar_inv * d;
        a_bar_inv * (self.alpha * m.trace()) + (m * a_bar_inv) * (2.0 * self.beta)
    }

    /// The second derivative along symmetric directions P and Q:
    /// α tr(ā⁻¹P) tr(ā⁻¹Q) + 2β tr(ā⁻¹P ā⁻¹Q). It does not depend on D.
    pub fn norm_sq_second(
        &self,
        a_bar_inv: &Matrix2<f64>,
        p: &Matrix2<f64>,
        q: &Matrix2<f64>,
    ) -> f64 {
        let ap = a_bar_inv * p;
        let aq = a_bar_inv * q;
        self.alpha * ap.trace() * aq.trace() + 2.0 * self.beta * (ap * aq).trace()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_and_second_derivative_match_differences() {
        let mat = StVK::new(3.0, 0.3);
        let a_bar_inv = Matrix2::new(2.0, 0.3, 0.3, 1.0).try_inverse().unwrap();
        let d = Matrix2::new(0.4, -0.2, -0.2, 0.7);
        let dir = Matrix2::new(0.1, 0.5, 0.5, -0.3);
        let other = Matrix2::new(-0.2, 0.1, 0.1, 0.4);
        let h = 1e-6;
        let f = |t: f64| mat.norm_sq(&a_bar_inv, &(d + dir * t));
        let fd = (f(h) - f(-h)) / (2.0 * h);
        let g = mat
            .norm_sq_gradient(&a_bar_inv, &d)
            .component_mul(&dir)
            .sum();
        assert!((fd - g).abs() < 1e-8 * g.abs().max(1.0), "{fd} vs {g}");
        let gp = |t: f64| {
            mat.norm_sq_gradient(&a_bar_inv, &(d + other * t))
                .component_mul(&dir)
                .sum()
        };
        let fd2 = (gp(h) - gp(-h)) / (2.0 * h);
        let s = mat.norm_sq_second(&a_bar_inv, &dir, &other);
        assert!((fd2 - s).abs() < 1e-7 * s.abs().max(1.0), "{fd2} vs {s}");
    }

    #[test]
    fn lame_constants_from_young_and_poisson() {
        let m = StVK::new(2e9, 0.3);
        assert!((m.alpha - 2e9 * 0.3 / 0.91).abs() < 1e-3);
        assert!((m.beta - 2e9 / 2.6).abs() < 1e-3);
    }
}
