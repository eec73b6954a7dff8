//! Limited-memory BFGS steps with a backtracking Armijo line search
//! (Nocedal & Wright, *Numerical Optimization*, 2nd ed., Alg. 7.4 and 7.5),
//! an alternative to Adam in [`crate::learning`].

use std::collections::VecDeque;

use crate::line_search::{Evaluated, backtrack, cap_step, norm_inf};

/// The correction pairs (s, y, 1/sᵀy) of the last `memory` iterations.
#[derive(Debug)]
pub(crate) struct Lbfgs {
    memory: usize,
    pairs: VecDeque<(Vec<f64>, Vec<f64>, f64)>,
}

impl Lbfgs {
    pub(crate) fn new(memory: usize) -> Self {
        Self {
            memory,
            pairs: VecDeque::with_capacity(memory),
        }
    }

    /// −H∇ by the two-loop recursion, with H₀ = (sᵀy / yᵀy) I of the newest
    /// pair (Nocedal & Wright eq. 7.20).
    fn direction(&self, gradient: &[f64]) -> Vec<f64> {
        let mut q = gradient.to_vec();
        let mut alphas = Vec::with_capacity(self.pairs.len());
        for (s, y, rho) in self.pairs.iter().rev() {
            let a = rho * dot(s, &q);
            axpy(-a, y, &mut q);
            alphas.push(a);
        }
        if let Some((s, y, _)) = self.pairs.back() {
            let gamma = dot(s, y) / dot(y, y);
            q.iter_mut().for_each(|v| *v *= gamma);
        }
        for ((s, y, rho), a) in self.pairs.iter().zip(alphas.iter().rev()) {
            let b = rho * dot(y, &q);
            axpy(a - b, s, &mut q);
        }
        q.iter_mut().for_each(|v| *v = -*v);
        q
    }

    /// One iteration from `theta` (objective `value`, gradient `gradient`):
    /// the L-BFGS direction (steepest descent when there are no pairs yet or
    /// the direction is not a descent direction), capped at `max_step` in
    /// the ∞-norm, then halved until `evaluate` reports a sufficient decrease.
    /// `evaluate` returns `None` for a point it cannot evaluate (treated as
    /// a rejected trial). Returns the accepted trial, or `None` if every
    /// halving was rejected.
    pub(crate) fn iterate<X, E>(
        &mut self,
        theta: &[f64],
        value: f64,
        gradient: &[f64],
        max_step: f64,
        mut evaluate: impl FnMut(&[f64]) -> Result<Option<Evaluated<X>>, E>,
    ) -> Result<Option<Evaluated<X>>, E> {
        let mut direction = self.direction(gradient);
        if self.pairs.is_empty() || dot(gradient, &direction) >= 0.0 {
            self.pairs.clear();
            direction = gradient.iter().map(|g| -g).collect();
            // Without curvature information the first step has the cap's
            // length.
            let norm = norm_inf(&direction);
            if norm > 0.0 {
                direction.iter_mut().for_each(|d| *d *= max_step / norm);
            }
        }
        cap_step(&mut direction, max_step);
        let accepted = backtrack(theta, value, gradient, &direction, &mut evaluate)?;
        if let Some((point, (_, new_gradient, _))) = &accepted {
            let s: Vec<f64> = point.iter().zip(theta).map(|(a, b)| a - b).collect();
            let y: Vec<f64> = new_gradient
                .iter()
                .zip(gradient)
                .map(|(a, b)| a - b)
                .collect();
            self.push(s, y);
        }
        Ok(accepted)
    }

    /// Keeps the pair if it has positive curvature sᵀy (otherwise the
    /// update would make H indefinite).
    fn push(&mut self, s: Vec<f64>, y: Vec<f64>) {
        let sy = dot(&s, &y);
        let curved = sy > 1e-12 * (dot(&s, &s) * dot(&y, &y)).sqrt();
        if !curved {
            return;
        }
        if self.pairs.len() == self.memory {
            self.pairs.pop_front();
        }
        self.pairs.push_back((s, y, 1.0 / sy));
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    y.iter_mut().zip(x).for_each(|(y, x)| *y += a * x);
}
