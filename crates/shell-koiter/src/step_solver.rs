//! The minimiser of each time step or static solve: Newton with the sparse
//! Cholesky (the default), or L-BFGS for meshes too large to factor
//! ([`geom_common::lbfgs`]).

use std::num::NonZeroUsize;

use geom_common::assembly::HessianPattern;
use geom_common::lbfgs::{InitialScaling, Lbfgs, LbfgsOptions};
use geom_common::newton::{Newton, NewtonOptions, NewtonReport, Objective};

use crate::error::{Result, ShellError};

/// Which method minimises the incremental potential.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StepSolver {
    /// Newton's method with line search and the shift fallback.
    #[default]
    Newton,
    /// L-BFGS with `memory` pairs, a Jacobi start (the Hessian diagonal at
    /// each solve's first iterate) and at most `max_iterations` iterations;
    /// it takes the tolerances and line search of the Newton options.
    Lbfgs {
        /// Number m of stored pairs.
        memory: NonZeroUsize,
        /// Iterations per solve.
        max_iterations: usize,
    },
}

/// The minimiser of a simulation, built once for its pattern: Newton with
/// its symbolic factorisation, or L-BFGS (no factorisation at all).
#[derive(Debug)]
pub(crate) enum StepMinimizer {
    Newton(Box<Newton>),
    Lbfgs {
        lbfgs: Box<Lbfgs>,
        max_iterations: usize,
    },
}

impl StepMinimizer {
    /// The minimiser `solver` selects, for objectives on `pattern`.
    pub fn try_new(solver: StepSolver, pattern: &HessianPattern) -> Result<Self> {
        Ok(match solver {
            StepSolver::Newton => Self::Newton(Box::new(Newton::new(pattern)?)),
            StepSolver::Lbfgs {
                memory,
                max_iterations,
            } => Self::Lbfgs {
                lbfgs: Box::new(Lbfgs::new(pattern, memory)),
                max_iterations,
            },
        })
    }

    /// Minimises `objective` from `x`, in Newton's report shape. L-BFGS
    /// failures that Newton shares (no converged iterate, no acceptable
    /// step) come back as the L-BFGS variants of [`ShellError`].
    pub fn minimize<O: Objective + ?Sized>(
        &mut self,
        objective: &mut O,
        x: &mut [f64],
        newton: &NewtonOptions,
    ) -> Result<NewtonReport> {
        match self {
            Self::Newton(solver) => Ok(solver.minimize(objective, x, newton)?),
            Self::Lbfgs {
                lbfgs,
                max_iterations,
            } => {
                let memory = NonZeroUsize::new(lbfgs.memory()).expect("memory is non-zero");
                let options = LbfgsOptions {
                    scaling: InitialScaling::HessianDiagonal,
                    ..LbfgsOptions::from_newton(newton, memory, *max_iterations)
                };
                lbfgs
                    .minimize(objective, x, &options)
                    .map(Into::into)
                    .map_err(lbfgs_error)
            }
        }
    }
}

/// Names L-BFGS in the errors whose shared variants say "Newton".
fn lbfgs_error(e: geom_common::Error) -> ShellError {
    match e {
        geom_common::Error::NotConverged {
            iterations,
            gradient_norm,
            tolerance,
        } => ShellError::LbfgsNotConverged {
            iterations,
            gradient_norm,
            tolerance,
        },
        geom_common::Error::LineSearchFailed {
            iteration,
            steps,
            energy,
            gradient_norm,
        } => ShellError::LbfgsLineSearchFailed {
            iteration,
            steps,
            energy,
            gradient_norm,
        },
        other => other.into(),
    }
}
