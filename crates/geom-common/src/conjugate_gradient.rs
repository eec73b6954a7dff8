//! Preconditioned conjugate gradients for a symmetric positive definite
//! system $A x = b$, with the preconditioner an earlier factorisation of a
//! nearby matrix: a Newton iteration whose Hessian changed little since the
//! last factorisation, or a projection whose constraint Jacobian moved a
//! little, then costs a few triangular solves and products instead of a
//! numeric factorisation.
//!
//! The iteration starts from $x_0 = 0$, from the preconditioned
//! right-hand side $x_0 = P^{-1} b$ (the solution if $P = A$), or from the
//! caller's guess scaled to its best multiple ([`CgStart`]), and stops when
//! $\|b - A x\|_2 \le \text{tolerance}\cdot\|b\|_2$
//! ([`CgStop`] says why else it stopped, so the caller can factor $A$
//! instead): after `max_iterations`, when $x_0 = P^{-1}b$ is worse than
//! $x = 0$ ($\|b - A x_0\| > \|b\|$: the preconditioner is of a too
//! different matrix), or on a direction of non-positive curvature ($A$ is
//! not positive
//! definite). Dot products run in index order, so results do not depend on
//! the thread count.

/// The operator $A$ and preconditioner $P$ of a solve.
pub trait PreconditionedOperator {
    /// $y = A x$.
    fn apply(&mut self, x: &[f64], y: &mut [f64]);

    /// $r \leftarrow P^{-1} r$, with $P$ symmetric positive definite.
    fn precondition(&mut self, r: &mut [f64]);
}

/// Where [`ConjugateGradient::solve`] starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CgStart {
    /// $x_0 = 0$: every iterate decreases $\tfrac12 x^\top A x - b^\top x$
    /// below its value at 0, and $k$ iterations cost $k$ preconditioner
    /// applications.
    Zero,
    /// $x_0 = P^{-1} b$, checked against $x = 0$; one preconditioner
    /// application more.
    Preconditioned,
    /// $x_0 = s\,w$ with $w$ the guess the caller put in `x` (a previous
    /// solution) and $s = b^\top w / w^\top A w$, which minimises
    /// $\tfrac12 x^\top A x - b^\top x$ along $w$; $x_0 = 0$ if $s$ is not
    /// positive or not finite, or if its residual exceeds $\|b\|$. Never
    /// worse than `Zero`; one product with $A$ more.
    Guess,
}

/// Why [`ConjugateGradient::solve`] stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CgStop {
    /// The residual reached the tolerance.
    Converged,
    /// `max_iterations` were done.
    MaxIterations,
    /// The start $P^{-1}b$ was worse than $x = 0$ (or $b$ had a NaN).
    WorseThanZero,
    /// A search direction had $p^\top A p \le 0$ (or a NaN appeared).
    NonPositiveCurvature,
}

/// The outcome of [`ConjugateGradient::solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CgOutcome {
    /// Products with $A$ after the first.
    pub iterations: usize,
    /// Why it stopped.
    pub stop: CgStop,
    /// $\|b - A x\|_2 / \|b\|_2$ at the returned `x`.
    pub relative_residual: f64,
}

impl CgOutcome {
    /// Whether the residual reached the tolerance.
    pub fn converged(&self) -> bool {
        self.stop == CgStop::Converged
    }
}

/// Work vectors of [`ConjugateGradient::solve`], kept between solves.
#[derive(Debug, Clone, Default)]
pub struct ConjugateGradient {
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
}

impl ConjugateGradient {
    /// Empty work vectors (sized on first use).
    pub fn new() -> Self {
        Self::default()
    }

    /// Solves $A x = b$ into `x` from `start`; says how many iterations it
    /// took and whether it converged or gave up (module docs). `x` holds the
    /// last iterate either way.
    ///
    /// # Panics
    /// If `x` and `b` differ in length.
    #[track_caller]
    pub fn solve<O: PreconditionedOperator + ?Sized>(
        &mut self,
        operator: &mut O,
        b: &[f64],
        x: &mut [f64],
        start: CgStart,
        tolerance: f64,
        max_iterations: usize,
    ) -> CgOutcome {
        let b_norm = dot(b, b).sqrt();
        let done = |iterations, stop, residual: f64| CgOutcome {
            iterations,
            stop,
            relative_residual: residual / b_norm,
        };
        let n = b.len();
        assert_eq!(x.len(), n, "x and b differ in length");
        for v in [&mut self.r, &mut self.z, &mut self.p, &mut self.q] {
            v.resize(n, 0.0);
        }
        let Self { r, z, p, q } = self;
        let target = tolerance * b_norm;
        match start {
            CgStart::Zero => {
                x.fill(0.0);
                r.copy_from_slice(b);
            }
            CgStart::Preconditioned => {
                x.copy_from_slice(b);
                operator.precondition(x);
                operator.apply(x, q);
                for ((r, b), q) in r.iter_mut().zip(b).zip(q.iter()) {
                    *r = b - q;
                }
            }
            CgStart::Guess => {
                operator.apply(x, q);
                let s = dot(b, x) / dot(x, q);
                for (((r, x), b), q) in r.iter_mut().zip(x.iter_mut()).zip(b).zip(q.iter()) {
                    *x *= s;
                    *r = b - s * q;
                }
                // Start at 0 instead if s w is no descent multiple, or is
                // better in energy but not in residual (an ill-conditioned
                // A), which the test below would call worse than 0.
                if !(s > 0.0 && s.is_finite() && dot(r, r).sqrt() <= b_norm) {
                    x.fill(0.0);
                    r.copy_from_slice(b);
                }
            }
        }
        let initial = dot(r, r).sqrt();
        if initial <= target {
            return done(0, CgStop::Converged, initial);
        }
        // A NaN residual counts as worse.
        if initial.is_nan() || initial > b_norm {
            return done(0, CgStop::WorseThanZero, initial);
        }
        z.copy_from_slice(r);
        operator.precondition(z);
        p.copy_from_slice(z);
        let mut rz = dot(r, z);
        let mut residual = initial;
        for k in 1..=max_iterations {
            operator.apply(p, q);
            let pq = dot(p, q);
            if !(pq > 0.0 && rz.is_finite()) {
                return done(k, CgStop::NonPositiveCurvature, residual);
            }
            let alpha = rz / pq;
            for (x, p) in x.iter_mut().zip(p.iter()) {
                *x += alpha * p;
            }
            for (r, q) in r.iter_mut().zip(q.iter()) {
                *r -= alpha * q;
            }
            residual = dot(r, r).sqrt();
            if residual <= target {
                return done(k, CgStop::Converged, residual);
            }
            z.copy_from_slice(r);
            operator.precondition(z);
            let rz_next = dot(r, z);
            let beta = rz_next / rz;
            rz = rz_next;
            for (p, z) in p.iter_mut().zip(z.iter()) {
                *p = z + beta * *p;
            }
        }
        done(max_iterations, CgStop::MaxIterations, residual)
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dense SPD matrix with a diagonal preconditioner.
    struct Dense {
        a: Vec<Vec<f64>>,
        diagonal: Vec<f64>,
    }

    impl PreconditionedOperator for Dense {
        fn apply(&mut self, x: &[f64], y: &mut [f64]) {
            for (yi, row) in y.iter_mut().zip(&self.a) {
                *yi = dot(row, x);
            }
        }

        fn precondition(&mut self, r: &mut [f64]) {
            for (ri, d) in r.iter_mut().zip(&self.diagonal) {
                *ri /= d;
            }
        }
    }

    /// The 1D Laplacian plus `shift` on the diagonal, preconditioned by the
    /// diagonal scaled by `scale`.
    fn laplacian(n: usize, shift: f64, scale: f64) -> Dense {
        let a: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| match i.abs_diff(j) {
                        0 => 2.0 + shift,
                        1 => -1.0,
                        _ => 0.0,
                    })
                    .collect()
            })
            .collect();
        let diagonal = (0..n).map(|i| scale * a[i][i]).collect();
        Dense { a, diagonal }
    }

    #[test]
    fn solves_to_the_tolerance_within_n_iterations() {
        let n = 30;
        let mut op = laplacian(n, 0.1, 1.0);
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        for start in [CgStart::Zero, CgStart::Preconditioned, CgStart::Guess] {
            // The guess (used by `Guess` only) is a rough multiple of b.
            let mut x: Vec<f64> = b.iter().map(|v| 3.0 * v).collect();
            let outcome = ConjugateGradient::new().solve(&mut op, &b, &mut x, start, 1e-10, n);
            assert!(
                outcome.converged() && outcome.iterations <= n,
                "{start:?} {outcome:?}"
            );
            assert!(outcome.relative_residual <= 1e-10);
            let mut ax = vec![0.0; n];
            op.apply(&x, &mut ax);
            let residual: f64 = ax.iter().zip(&b).map(|(a, b)| (a - b).powi(2)).sum();
            assert!(residual.sqrt() <= 1e-10 * dot(&b, &b).sqrt(), "{start:?}");
        }
    }

    #[test]
    fn an_exact_preconditioner_needs_no_iteration() {
        // A diagonal matrix preconditioned by itself.
        let n = 5;
        let mut op = Dense {
            a: (0..n)
                .map(|i| {
                    (0..n)
                        .map(|j| if i == j { 1.0 + i as f64 } else { 0.0 })
                        .collect()
                })
                .collect(),
            diagonal: (0..n).map(|i| 1.0 + i as f64).collect(),
        };
        let b = vec![1.0; n];
        let mut x = vec![0.0; n];
        let mut cg = ConjugateGradient::new();
        let outcome = cg.solve(&mut op, &b, &mut x, CgStart::Preconditioned, 1e-12, 10);
        assert_eq!((outcome.iterations, outcome.stop), (0, CgStop::Converged));
        // From zero, one step along P⁻¹b.
        let outcome = cg.solve(&mut op, &b, &mut x, CgStart::Zero, 1e-12, 10);
        assert_eq!((outcome.iterations, outcome.stop), (1, CgStop::Converged));
        assert!((x[4] - 0.2).abs() < 1e-15);
    }

    #[test]
    fn a_guess_is_scaled_to_its_best_multiple_or_dropped() {
        let n = 30;
        let mut op = laplacian(n, 0.1, 1.0);
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut cg = ConjugateGradient::new();
        let mut exact = vec![0.0; n];
        cg.solve(&mut op, &b, &mut exact, CgStart::Zero, 1e-14, n);
        // −0.01·x* points uphill: dropped, so this is the zero start.
        let mut x: Vec<f64> = exact.iter().map(|v| -0.01 * v).collect();
        let outcome = cg.solve(&mut op, &b, &mut x, CgStart::Guess, 1e-10, n);
        let from_zero = cg.solve(&mut op, &b, &mut vec![0.0; n], CgStart::Zero, 1e-10, n);
        assert_eq!(outcome, from_zero);
        // The exact solution, badly scaled, is recovered with no iteration:
        // s = 1/7 to round-off, so x matches x* (entries O(1), solved to a
        // 1e-14 residual) far inside 1e-12.
        let mut x: Vec<f64> = exact.iter().map(|v| 7.0 * v).collect();
        let outcome = cg.solve(&mut op, &b, &mut x, CgStart::Guess, 1e-10, n);
        assert_eq!((outcome.iterations, outcome.stop), (0, CgStop::Converged));
        assert!(x.iter().zip(&exact).all(|(x, e)| (x - e).abs() < 1e-12));
    }

    #[test]
    fn gives_up_on_too_few_iterations_a_bad_start_or_indefiniteness() {
        let n = 30;
        let b: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
        let mut x = vec![0.0; n];
        let mut cg = ConjugateGradient::new();
        let mut stop = |mut op: Dense, tolerance, max| {
            let outcome = cg.solve(&mut op, &b, &mut x, CgStart::Preconditioned, tolerance, max);
            (outcome.iterations, outcome.stop)
        };
        assert_eq!(
            stop(laplacian(n, 0.0, 1.0), 1e-12, 2),
            (2, CgStop::MaxIterations)
        );
        // P = diag(A)/100: x₀ overshoots, worse than x = 0.
        assert_eq!(
            stop(laplacian(n, 0.1, 0.01), 1e-8, 50),
            (0, CgStop::WorseThanZero)
        );
        // diag(1, −½) with P = I: x₀ = b is better than 0, and the first
        // direction (0, ·) has negative curvature.
        let mut indefinite = Dense {
            a: vec![vec![1.0, 0.0], vec![0.0, -0.5]],
            diagonal: vec![1.0, 1.0],
        };
        let mut x = vec![0.0; 2];
        let outcome = cg.solve(
            &mut indefinite,
            &[1.0, 0.3],
            &mut x,
            CgStart::Preconditioned,
            1e-8,
            50,
        );
        assert_eq!(outcome.stop, CgStop::NonPositiveCurvature, "{outcome:?}");
    }
}
