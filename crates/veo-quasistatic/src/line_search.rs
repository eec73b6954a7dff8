//! Backtracking Armijo line search in parameter space (Nocedal & Wright,
//! *Numerical Optimization*, 2nd ed., Alg. 3.1), shared by the learner's
//! L-BFGS and Gauss–Newton steps.

/// Armijo constant c₁ of the sufficient-decrease test.
const ARMIJO_C1: f64 = 1e-4;
/// Step halvings tried before a line search gives up.
const MAX_HALVINGS: usize = 20;

/// A trial point of the line search as the objective returns it: the point
/// actually evaluated (after projection onto the bounds), the objective value,
/// its gradient and whatever else the caller keeps with it.
pub(crate) type Evaluated<X> = (Vec<f64>, (f64, Vec<f64>, X));

/// Tries `theta + α·direction` for α = 1, ½, ¼, … until `evaluate` reports
/// a value below `value` with the sufficient decrease
/// `value + c₁ ∇ᵀs` along the step `s` actually taken (the bounds may
/// shorten it). `evaluate` returns `None` for a point it cannot evaluate
/// (a rejected trial). Returns the accepted trial, or `None` if every
/// halving was rejected.
pub(crate) fn backtrack<X, E>(
    theta: &[f64],
    value: f64,
    gradient: &[f64],
    direction: &[f64],
    mut evaluate: impl FnMut(&[f64]) -> Result<Option<Evaluated<X>>, E>,
) -> Result<Option<Evaluated<X>>, E> {
    let mut alpha = 1.0;
    let mut trial = vec![0.0; theta.len()];
    for _ in 0..=MAX_HALVINGS {
        for ((t, &x), &d) in trial.iter_mut().zip(theta).zip(direction) {
            *t = x + alpha * d;
        }
        if let Some(accepted) = evaluate(&trial)? {
            let (point, (new_value, _, _)) = &accepted;
            let slope: f64 = point
                .iter()
                .zip(theta)
                .zip(gradient)
                .map(|((a, b), g)| (a - b) * g)
                .sum();
            if new_value.is_finite()
                && *new_value < value
                && *new_value <= value + ARMIJO_C1 * slope
            {
                return Ok(Some(accepted));
            }
        }
        alpha *= 0.5;
    }
    Ok(None)
}

/// `direction` scaled down, if needed, to an ∞-norm of at most `max_step`.
pub(crate) fn cap_step(direction: &mut [f64], max_step: f64) {
    let norm = norm_inf(direction);
    if norm > max_step {
        direction.iter_mut().for_each(|d| *d *= max_step / norm);
    }
}

/// The largest absolute entry.
pub(crate) fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}
