//! The minimiser of each time step or static solve: Newton with the sparse
//! Cholesky (the default), or L-BFGS for meshes too large to factor
//! ([`geom_common::lbfgs`]).

use std::num::NonZeroUsize;

use geom_common::lbfgs::{InitialScaling, Lbfgs, LbfgsOptions};
use geom_common::newton::{Newton, NewtonOptions, NewtonReport, Objective};

use crate::error::Result;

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

/// The solvers of a simulation: Newton (always built, as its symbolic
/// factorisation is) and, on first use, L-BFGS.
#[derive(Debug)]
pub(crate) struct StepSolvers {
    pub newton: Newton,
    lbfgs: Option<Lbfgs>,
}

impl StepSolvers {
    pub fn new(newton: Newton) -> Self {
        Self {
            newton,
            lbfgs: None,
        }
    }

    /// Minimises `objective` from `x` with `solver`, in Newton's report
    /// shape.
    pub fn minimize<O: Objective + ?Sized>(
        &mut self,
        solver: StepSolver,
        objective: &mut O,
        x: &mut [f64],
        newton: &NewtonOptions,
    ) -> Result<NewtonReport> {
        match solver {
            StepSolver::Newton => Ok(self.newton.minimize(objective, x, newton)?),
            StepSolver::Lbfgs {
                memory,
                max_iterations,
            } => {
                let lbfgs = match &mut self.lbfgs {
                    Some(l) if l.memory() == memory.get() => l,
                    slot => slot.insert(Lbfgs::new(objective.pattern(), memory)),
                };
                let options = LbfgsOptions {
                    scaling: InitialScaling::HessianDiagonal,
                    ..LbfgsOptions::from_newton(newton, memory, max_iterations)
                };
                Ok(lbfgs.minimize(objective, x, &options)?.into())
            }
        }
    }
}
