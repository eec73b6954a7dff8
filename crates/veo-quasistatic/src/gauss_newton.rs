//! Gauss–Newton directions for least-squares learning by truncated
//! conjugate gradients (Hessian-free; Nocedal & Wright, *Numerical
//! Optimization*, 2nd ed., §10.3 and Alg. 7.1), an alternative to Adam in
//! [`crate::learning`].
//!
//! For a loss $L(\theta) = \sum_t \|r_t(\theta)\|^2$ the Gauss–Newton matrix
//! $G = 2\sum_t J_t^\top J_t$ ($J_t = \partial r_t/\partial\theta$) is
//! positive semidefinite and equals the Hessian wherever the residuals
//! vanish, so near a fit that explains the data the step $-G^{-1}\nabla L$
//! converges almost quadratically, where L-BFGS only builds curvature from
//! a few past gradients. $G$ is never formed: conjugate gradients need only
//! products $Gv$, which the learner computes by two linear solves per frame.
//! Stopping them early (the forcing term `tolerance`, or `max_iterations`)
//! keeps the step in the span of the well-determined directions; every
//! iterate of conjugate gradients started from zero is a descent direction.

use geom_common::conjugate_gradient::{CgStart, ConjugateGradient, PreconditionedOperator};

/// The direction $p \approx -G^{-1}g$ by at most `max_iterations` conjugate
/// gradients from $p = 0$, stopped when $\|Gp + g\| \le$ `tolerance`·‖g‖ or on a
/// direction of non-positive curvature (round-off on a singular G).
/// `product(v, out)` writes $Gv$. Returns the direction (−g if no iteration
/// could be taken).
///
/// # Errors
/// The first error of `product`.
pub(crate) fn direction<E>(
    gradient: &[f64],
    tolerance: f64,
    max_iterations: usize,
    product: impl FnMut(&[f64], &mut [f64]) -> Result<(), E>,
) -> Result<Vec<f64>, E> {
    let mut operator = Products {
        product,
        error: None,
    };
    let rhs: Vec<f64> = gradient.iter().map(|g| -g).collect();
    let mut p = vec![0.0; gradient.len()];
    ConjugateGradient::new().solve(
        &mut operator,
        &rhs,
        &mut p,
        CgStart::Zero,
        tolerance,
        max_iterations,
    );
    if let Some(e) = operator.error {
        return Err(e);
    }
    if p.iter().all(|&v| v == 0.0) || !p.iter().all(|v| v.is_finite()) {
        p = rhs;
    }
    Ok(p)
}

/// The Gauss–Newton matrix as a conjugate-gradient operator; a failed
/// product is kept and turned into NaNs, on which the iteration stops.
struct Products<F, E> {
    product: F,
    error: Option<E>,
}

impl<F, E> PreconditionedOperator for Products<F, E>
where
    F: FnMut(&[f64], &mut [f64]) -> Result<(), E>,
{
    fn apply(&mut self, x: &[f64], y: &mut [f64]) {
        if self.error.is_none() {
            match (self.product)(x, y) {
                Ok(()) => return,
                Err(e) => self.error = Some(e),
            }
        }
        y.fill(f64::NAN);
    }

    /// No preconditioner: θ holds logarithms, so its directions are already
    /// on one (relative) scale.
    fn precondition(&mut self, _r: &mut [f64]) {}
}
