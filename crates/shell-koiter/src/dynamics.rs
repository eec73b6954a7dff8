//! Shell dynamics: implicit Euler with Kelvin–Voigt damping, and static
//! equilibrium (thesis §2.3 "Time Integration", "Viscous Damping", §2.5).
//!
//! Implicit Euler (thesis eq. 2.3), Λ(v̇ⁿ⁺¹ − v̇ⁿ)/Δt = F(vⁿ⁺¹, vⁿ),
//! vⁿ⁺¹ = vⁿ + Δt v̇ⁿ⁺¹, is the stationarity condition of the incremental
//! potential
//!
//! Φ(x) = ½ Δt⁻² ‖x − x̃‖²_Λ + E_elastic(x) + E_damp(x, xⁿ) − Σᵢ λᵢ g·xᵢ,
//! x̃ = xⁿ + Δt v̇ⁿ,
//!
//! which Newton minimises from the explicit step x̃ (the thesis' initial
//! guess) with a line search, the shared sparse Cholesky and its diagonal
//! shift fallback. The damping potential
//! E_damp = (η/E) Δt Σ_f (√det ā/2)(W_s + W_b) measures the rates
//! (a − aⁿ)/Δt and (b − bⁿ)/Δt in the metric of the previous step, so it is
//! a Koiter energy whose "rest" forms are (aⁿ, bⁿ), scaled per face by
//! (η/(E Δt)) √(det ā / det aⁿ); it is built that way.
//!
//! ## Shape operators and director angles
//! Every [`ShapeOperator`] of [`KoiterShell`] runs here. With a director
//! operator the unknowns are the vertex positions and one angle per edge
//! ([`KoiterShell::num_dofs`]): the angles have no mass and no velocity, so
//! Φ is minimised jointly over both (the angles enter the Hessian pattern
//! through the face stencils), pins remove position DOFs only, and each
//! step starts from the previous angles. The damping forms (aⁿ, bⁿ) are
//! measured with the same operator, at the previous angles.
//!
//! ## Time-step control
//! With [`ShellOptions::max_step_halvings`] > 0, a step whose solve (Newton or L-BFGS)
//! fails is retried as two steps of half the length, recursively, down to
//! Δt/2^k; [`ShellSimulation::step_with`] lets the caller update the rest
//! state at the end time of every sub-step (a growth ramp).
//!
//! ## Self-contact
//! With [`ShellOptions::self_contact`], Φ also holds the barrier of
//! [`geom_common::contact`] over a list of vertex–face and edge–edge pairs,
//! and every Newton step is bounded by CCD on them. The list is chosen for
//! the motion to the explicit guess and checked against the state that
//! came out ([`crate::self_contact`]).

use geom_common::TriMesh;
use geom_common::assembly::{Assembler, ElementEnergy, HessianPattern, PsdProjection};
use geom_common::contact::{PairKind, SelfContact};
use geom_common::newton::{Convergence, NewtonOptions, NewtonReport, Objective};
use nalgebra::{DMatrixViewMut, Matrix2, Vector3};

use crate::error::{Result, ShellError};
use crate::ground::GroundPlane;
use crate::koiter_energy::{KoiterShell, ShapeOperator};
use crate::material::StVK;
use crate::rest_state::ShellRestState;
use crate::self_contact::SelfContactOptions;
use crate::step_solver::{StepMinimizer, StepSolver};

/// A Newton stop on a negligible step counts as a stall when the last full
/// step promised an energy decrease above this multiple of the energy's
/// rounding noise (`LineSearchOptions::relative_energy_noise` × |E|).
const STALL_NOISE_MULTIPLE: f64 = 1e3;

/// How many times a step's contact list may be enlarged and the step solved
/// again before the step fails.
const MAX_CONTACT_ROUNDS: usize = 4;

/// Newton starts a self-contact step this fraction of the way to the first
/// contact along the explicit guess, if it has to stop short of the guess.
const CONTACT_START_FRACTION: f64 = 0.9;

/// Lumped vertex masses λᵢ = Σ_{f∋i} ρ h_f √det ā_f / 6 (thesis §2.3,
/// "Mass Matrix").
pub fn lumped_masses(mesh: &TriMesh, rest: &ShellRestState, density: f64) -> Vec<f64> {
    let mut mass = vec![0.0; mesh.num_vertices()];
    for (f, face) in mesh.faces().iter().enumerate() {
        let m = density * rest.thickness(f) * rest.rest_area(f) / 3.0;
        for &v in face {
            mass[v] += m;
        }
    }
    mass
}

/// Settings of a shell simulation.
#[derive(Debug, Clone)]
pub struct ShellOptions {
    /// Density ρ (kg/m³).
    pub density: f64,
    /// Gravitational acceleration (m/s²).
    pub gravity: Vector3<f64>,
    /// Kelvin–Voigt relaxation time η/E (seconds); 0 disables damping.
    pub damping_time: f64,
    /// Newton settings for each step or static solve.
    pub newton: NewtonOptions,
    /// A time step's Newton also stops when ‖∇Φ‖ falls below this fraction
    /// of its value at the explicit-step guess (0 disables the relative test).
    pub step_relative_tolerance: f64,
    /// Per-element projection of the Hessian to positive semi-definite in
    /// every Newton iteration (off by default: the exact Hessian, with
    /// `newton.indefinite` saying what happens when it is not positive
    /// definite).
    pub projection: PsdProjection,
    /// Newton (default) or L-BFGS for each step or static solve.
    pub solver: StepSolver,
    /// A ground plane enforced by penalty (none by default).
    pub ground: Option<GroundPlane>,
    /// Self-contact by barrier (none by default: the shell may pass through
    /// itself).
    pub self_contact: Option<SelfContactOptions>,
    /// How many times a failed time step may be halved and retried
    /// (0: a failed Newton solve fails the step).
    pub max_step_halvings: usize,
}

impl Default for ShellOptions {
    /// Density 1000, no gravity, no damping, default Newton (plus a relative
    /// tolerance of 10⁻⁶ per time step), exact Hessian.
    fn default() -> Self {
        Self {
            density: 1000.0,
            gravity: Vector3::zeros(),
            damping_time: 0.0,
            newton: NewtonOptions::default(),
            step_relative_tolerance: 1e-6,
            projection: PsdProjection::None,
            solver: StepSolver::Newton,
            ground: None,
            self_contact: None,
            max_step_halvings: 0,
        }
    }
}

/// What one time step or static solve did.
#[derive(Debug, Clone)]
pub struct StepReport {
    /// The Newton report.
    pub newton: NewtonReport,
    /// Stretching energy at the end of the step.
    pub stretching: f64,
    /// Bending energy at the end of the step.
    pub bending: f64,
    /// Kinetic energy at the end of the step.
    pub kinetic: f64,
    /// Sub-steps the step took (1 unless it was halved).
    pub substeps: usize,
    /// Shortest sub-step length (the step's Δt unless it was halved).
    pub min_dt: f64,
}

/// A shell in motion: positions (and director angles), velocities, rest
/// state, pins.
pub struct ShellSimulation {
    mesh: TriMesh,
    elastic: KoiterShell,
    inertia: Inertia,
    /// The global DOFs of [`KoiterShell`]: positions, then angles.
    dofs: Vec<f64>,
    velocities: Vec<f64>,
    assembler: Assembler,
    minimizer: StepMinimizer,
    options: ShellOptions,
    time: f64,
    /// The damping energy's shell: a copy of the elastic one made at the
    /// first damped step, whose rest state each step replaces
    /// ([`Self::update_damping`]).
    damping: Option<KoiterShell>,
    /// The pinned position DOFs, removed from the system.
    removed: Vec<usize>,
    /// The self-contact energy and its current pairs.
    contact: Option<SelfContact>,
    /// What self-contact cost so far.
    contact_counts: ContactCounts,
}

/// How often self-contact changed the Hessian pattern and solved a step
/// again ([`ShellSimulation::contact_counts`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ContactCounts {
    /// Rebuilds of the pattern (and its symbolic factorisation) after the
    /// pair list changed.
    pub pattern_rebuilds: usize,
    /// Solves repeated because the end state brought unlisted pairs within
    /// d̂ or left an edge through a face.
    pub repeated_solves: usize,
}

impl ShellSimulation {
    /// A shell at rest in `initial` positions (flat `[x₀, y₀, z₀, …]`), with
    /// the vertices in `pinned` held where they start. A director shell
    /// starts with zero angles (every director bisects its two faces).
    pub fn try_new(
        mesh: TriMesh,
        elastic: KoiterShell,
        initial: Vec<f64>,
        pinned: &[usize],
        options: ShellOptions,
    ) -> Result<Self> {
        let n = mesh.num_vertices();
        if initial.len() != 3 * n {
            return Err(ShellError::FieldLength {
                name: "initial positions".into(),
                len: initial.len(),
                expected: 3 * n,
            });
        }
        if let Some(&v) = pinned.iter().find(|&&v| v >= n) {
            return Err(ShellError::InvalidValue {
                name: "pinned".into(),
                index: v,
                value: v as f64,
                reason: "no such vertex",
            });
        }
        if let Some(i) = initial.iter().position(|c| !c.is_finite()) {
            return Err(ShellError::InvalidValue {
                name: "initial positions".into(),
                index: i / 3,
                value: initial[i],
                reason: "must be finite",
            });
        }
        let mass = lumped_masses(&mesh, elastic.rest_state(), options.density);
        let inertia = Inertia {
            dofs: (0..3 * n).collect(),
            mass,
            target: initial.clone(),
            inv_dt2: 0.0,
            gravity: options.gravity,
            ground: options.ground.clone(),
        };
        let removed: Vec<usize> = pinned
            .iter()
            .flat_map(|&v| [3 * v, 3 * v + 1, 3 * v + 2])
            .collect();
        let contact = match options.self_contact {
            None => None,
            Some(settings) => Some(initial_contact(&mesh, &initial, settings.validated()?)?),
        };
        let (assembler, minimizer) = step_solver_for(
            &elastic,
            &inertia,
            contact.as_ref(),
            &removed,
            options.solver,
        )?;
        Ok(Self {
            mesh,
            inertia,
            velocities: vec![0.0; initial.len()],
            dofs: elastic.initial_dofs(&initial),
            elastic,
            assembler,
            minimizer,
            options,
            time: 0.0,
            damping: None,
            removed,
            contact,
            contact_counts: ContactCounts::default(),
        })
    }

    /// How often self-contact rebuilt the pattern and repeated a solve.
    pub fn contact_counts(&self) -> ContactCounts {
        self.contact_counts
    }

    /// The self-contact energy with its current pairs, if the simulation has
    /// one.
    pub fn self_contact(&self) -> Option<&SelfContact> {
        self.contact.as_ref()
    }

    /// Rebuilds the Hessian pattern and the minimiser (with its symbolic
    /// factorisation) after the contact pairs changed.
    fn rebuild_pattern(&mut self) -> Result<()> {
        (self.assembler, self.minimizer) = step_solver_for(
            &self.elastic,
            &self.inertia,
            self.contact.as_ref(),
            &self.removed,
            self.options.solver,
        )?;
        self.contact_counts.pattern_rebuilds += 1;
        Ok(())
    }

    /// Current positions, flat.
    pub fn positions(&self) -> &[f64] {
        &self.dofs[..self.velocities.len()]
    }

    /// Current director angles, one per edge (empty unless the shape
    /// operator has them).
    pub fn angles(&self) -> &[f64] {
        &self.dofs[self.velocities.len()..]
    }

    /// All DOFs (positions, then angles), as [`KoiterShell`] takes them.
    pub fn dofs(&self) -> &[f64] {
        &self.dofs
    }

    /// Current velocities, flat.
    pub fn velocities(&self) -> &[f64] {
        &self.velocities
    }

    /// Simulated time.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The mesh (rest connectivity).
    pub fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    /// The elastic energy.
    pub fn elastic(&self) -> &KoiterShell {
        &self.elastic
    }

    /// The lumped masses.
    pub fn masses(&self) -> &[f64] {
        &self.inertia.mass
    }

    /// Replaces the rest state (growth, swelling); `update_masses` recomputes
    /// the lumped masses from the new ā (growth and moisture change the
    /// mass, heat-shrinking plastic does not). Velocities are kept, so the
    /// mass that changes moves with its vertex and Σ m v becomes Σ m_new v.
    pub fn set_rest_state(&mut self, rest: ShellRestState, update_masses: bool) {
        if update_masses {
            self.inertia.mass = lumped_masses(&self.mesh, &rest, self.options.density);
        }
        self.elastic.set_rest_state(rest);
    }

    /// Changes the Kelvin–Voigt relaxation time η/E
    /// ([`ShellOptions::damping_time`]) from the next step on: a damping
    /// schedule, heavy while a shell closes and light as it settles.
    ///
    /// Fails with [`ShellError::InvalidParameter`] if `tau` is negative or
    /// not finite.
    pub fn set_damping_time(&mut self, tau: f64) -> Result<()> {
        if !(tau.is_finite() && tau >= 0.0) {
            return Err(ShellError::InvalidParameter {
                name: "damping_time".into(),
                value: tau,
                reason: "must be finite and non-negative",
            });
        }
        self.options.damping_time = tau;
        Ok(())
    }

    /// One implicit Euler step of length `dt` (halved and retried on failure
    /// up to [`ShellOptions::max_step_halvings`] times).
    pub fn step(&mut self, dt: f64) -> Result<StepReport> {
        self.step_with(dt, |_, _| Ok(()))
    }

    /// One time step of length `dt` that calls `prepare(self, t)` before
    /// every (sub-)step attempt ending at time `t`, to set the rest state
    /// there. A failed attempt leaves positions, velocities and time
    /// untouched; with halvings left it is replaced by two half steps. If
    /// the step fails, the simulation stays at the last sub-step that
    /// succeeded, with `prepare` called at that time, and the solver's error
    /// is returned.
    pub fn step_with<F>(&mut self, dt: f64, mut prepare: F) -> Result<StepReport>
    where
        F: FnMut(&mut Self, f64) -> Result<()>,
    {
        let mut total: Option<StepReport> = None;
        let halvings = self.options.max_step_halvings;
        if let Err(e) = self.advance(dt, halvings, &mut prepare, &mut total) {
            let now = self.time;
            prepare(self, now)?;
            return Err(e);
        }
        Ok(total.expect("a successful step has a sub-step"))
    }

    /// Advances by `dt`, as one implicit Euler step or, if that fails and
    /// `halvings` > 0, as two halves; accumulates the reports in `total`.
    fn advance<F>(
        &mut self,
        dt: f64,
        halvings: usize,
        prepare: &mut F,
        total: &mut Option<StepReport>,
    ) -> Result<()>
    where
        F: FnMut(&mut Self, f64) -> Result<()>,
    {
        let end = self.time + dt;
        prepare(self, end)?;
        match self.implicit_euler(dt) {
            Ok(report) => {
                *total = Some(match total.take() {
                    None => report,
                    Some(before) => merged(before, report),
                });
                Ok(())
            }
            Err(e) if halvings > 0 && e.is_solver_failure() => {
                self.advance(0.5 * dt, halvings - 1, prepare, total)?;
                self.advance(0.5 * dt, halvings - 1, prepare, total)
            }
            Err(e) => Err(e),
        }
    }

    /// One implicit Euler step of length `dt`, committed only if its Newton
    /// solve succeeds.
    fn implicit_euler(&mut self, dt: f64) -> Result<StepReport> {
        let damped = self.update_damping(dt)?;
        let start = self.positions().to_vec();
        self.set_inertia(dt);
        // Pinned DOFs are removed from the system and keep their value; the
        // angles start from the previous step's.
        let mut x = self.dofs.clone();
        for (i, xi) in x.iter_mut().enumerate().take(start.len()) {
            if self.assembler.pattern().reduced_index(i).is_some() {
                *xi = self.inertia.target[i];
            }
        }
        let newton = NewtonOptions {
            start_relative_tolerance: self.options.step_relative_tolerance,
            ..self.options.newton
        };
        let report = if self.contact.is_some() {
            self.minimize_with_contact(&mut x, damped, &newton)?
        } else {
            self.minimize(&mut x, damped, &newton)?
        };
        for (i, v) in self.velocities.iter_mut().enumerate() {
            *v = (x[i] - start[i]) / dt;
        }
        self.dofs = x;
        self.time += dt;
        let mut report = self.report(report);
        report.min_dt = dt;
        Ok(report)
    }

    /// The explicit-step targets x̃ = xⁿ + Δt v̇ⁿ and 1/Δt² of a step of length
    /// `dt`.
    fn set_inertia(&mut self, dt: f64) {
        for (i, t) in self.inertia.target.iter_mut().enumerate() {
            *t = self.dofs[i] + dt * self.velocities[i];
        }
        self.inertia.inv_dt2 = 1.0 / (dt * dt);
    }

    /// The incremental potential Φ of a step of length `dt` from the current
    /// state, over the global DOFs ([`Self::dofs`]): what [`Self::step`]
    /// minimises, exposed for derivative checks.
    pub fn incremental_potential(&mut self, dt: f64) -> Result<IncrementalPotential<'_>> {
        let damped = self.update_damping(dt)?;
        self.set_inertia(dt);
        Ok(IncrementalPotential {
            elastic: &self.elastic,
            damping: self.damping.as_ref().filter(|_| damped),
            inertia: &self.inertia,
            contact: self.contact.as_ref(),
        })
    }

    /// The Hessian pattern of the step solves (pinned position DOFs
    /// removed).
    pub fn hessian_pattern(&self) -> &HessianPattern {
        self.assembler.pattern()
    }

    /// Static equilibrium of elastic energy and gravity (no inertia, no
    /// damping), from the current positions; velocities are zeroed.
    pub fn solve_static(&mut self) -> Result<StepReport> {
        self.inertia.inv_dt2 = 0.0;
        let mut x = self.dofs.clone();
        let newton = self.options.newton;
        let report = if self.contact.is_some() {
            self.minimize_with_contact(&mut x, false, &newton)?
        } else {
            self.minimize(&mut x, false, &newton)?
        };
        self.dofs = x;
        self.velocities.iter_mut().for_each(|v| *v = 0.0);
        Ok(self.report(report))
    }

    fn report(&self, newton: NewtonReport) -> StepReport {
        let (stretching, bending) = self.elastic.energies(&self.dofs);
        let kinetic = 0.5
            * self
                .velocities
                .chunks_exact(3)
                .zip(&self.inertia.mass)
                .map(|(v, m)| m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
                .sum::<f64>();
        StepReport {
            newton,
            stretching,
            bending,
            kinetic,
            substeps: 1,
            min_dt: 0.0,
        }
    }

    /// Minimises Φ (with the damping energy if `damped`) from `x`.
    fn minimize(
        &mut self,
        x: &mut [f64],
        damped: bool,
        newton: &NewtonOptions,
    ) -> Result<NewtonReport> {
        let energy = StepEnergy {
            elastic: &self.elastic,
            damping: self.damping.as_ref().filter(|_| damped),
            inertia: &self.inertia,
            contact: self.contact.as_ref(),
        };
        let mut objective = StepObjective {
            energy,
            assembler: &mut self.assembler,
            projection: self.options.projection,
        };
        let report = self.minimizer.minimize(&mut objective, x, newton)?;
        let tolerance =
            newton.threshold_from_start(report.history.first().map_or(0.0, |r| r.gradient_norm));
        // A negligible step is convergence where the last search direction
        // promised no decrease beyond the energy's rounding noise: the
        // gradient left is then round-off. Where it promised more (a line
        // search that cut a useful direction to nothing) it is a stall.
        let noise = newton.line_search.relative_energy_noise * report.energy.abs();
        let promising = report
            .history
            .iter()
            .rev()
            .nth(1)
            .is_some_and(|last| -last.slope > STALL_NOISE_MULTIPLE * noise);
        if report.converged == Convergence::StepSize
            && report.gradient_norm > tolerance
            && promising
        {
            return Err(ShellError::Stalled {
                iterations: report.iterations,
                gradient_norm: report.gradient_norm,
                tolerance,
            });
        }
        Ok(report)
    }

    /// [`Self::minimize`] with self-contact, from the current state to the
    /// guess `x` (the explicit step, or the current state for a static
    /// solve). The pairs are chosen for the straight motion to the guess;
    /// Newton starts on that path short of the first contact; if the state it
    /// ends at brought pairs outside the list within d̂ on the straight path
    /// from the current state, or has an edge through a face, those pairs are
    /// added and the solve starts again (at most [`MAX_CONTACT_ROUNDS`]
    /// times).
    fn minimize_with_contact(
        &mut self,
        x: &mut [f64],
        damped: bool,
        newton: &NewtonOptions,
    ) -> Result<NewtonReport> {
        let n3 = 3 * self.mesh.num_vertices();
        let start = self.dofs.clone();
        let direction: Vec<f64> = x.iter().zip(&start).map(|(g, s)| g - s).collect();
        let faces = self.mesh.faces();
        let edges = self.mesh.topology().edges();
        let contact = self.contact.as_mut().expect("called with self-contact");
        if contact.update_for_motion(faces, edges, &start[..n3], &x[..n3]) {
            self.rebuild_pattern()?;
        }
        let mut missing = 0;
        for _ in 0..MAX_CONTACT_ROUNDS {
            let energy = StepEnergy {
                elastic: &self.elastic,
                damping: None,
                inertia: &self.inertia,
                contact: self.contact.as_ref(),
            };
            let reach = self.assembler.max_step(&energy, &start, &direction);
            let t = if reach > 1.0 {
                1.0
            } else {
                CONTACT_START_FRACTION * reach
            };
            for (i, xi) in x.iter_mut().enumerate() {
                *xi = start[i] + t * direction[i];
            }
            let report = self.minimize(x, damped, newton)?;
            let contact = self.contact.as_mut().expect("called with self-contact");
            let faces = self.mesh.faces();
            let edges = self.mesh.topology().edges();
            let mut extra = contact.missing_pairs(faces, edges, &start[..n3], &x[..n3]);
            if extra.is_empty() {
                // Unlisted pairs were checked along the straight path, listed
                // ones along Newton's; an end state with an edge through a
                // face shows that the two paths together let a pair touch.
                extra = contact.pairs_of_crossings(faces, edges, &x[..n3]);
            }
            if extra.is_empty() {
                return Ok(report);
            }
            missing = extra.len();
            self.contact_counts.repeated_solves += 1;
            contact.add_pairs(extra);
            self.rebuild_pattern()?;
        }
        Err(ShellError::SelfContactMissed {
            rounds: MAX_CONTACT_ROUNDS,
            missing,
        })
    }

    /// Sets the damping energy for a step of length `dt` from the current
    /// state and returns whether there is one (a positive damping time): the
    /// elastic energy's operator and stencils, with the current (aⁿ, bⁿ) as
    /// rest forms and the moduli scaled per face by
    /// (η/(E Δt)) √(det ā / det aⁿ).
    fn update_damping(&mut self, dt: f64) -> Result<bool> {
        let tau = self.options.damping_time;
        if tau <= 0.0 {
            return Ok(false);
        }
        let (a_prev, b_elastic) = self.elastic.forms_at(&self.dofs);
        let rest = self.elastic.rest_state();
        let material: Vec<StVK> = (0..rest.num_faces())
            .map(|f| {
                let scale =
                    tau / dt * (rest.a_bar(f).determinant() / a_prev[f].determinant()).sqrt();
                let m = rest.material(f);
                StVK {
                    alpha: m.alpha * scale,
                    beta: m.beta * scale,
                }
            })
            .collect();
        let thickness: Vec<f64> = (0..rest.num_faces()).map(|f| rest.thickness(f)).collect();
        let damping = self.damping.get_or_insert_with(|| self.elastic.clone());
        let b_prev = if damping.shape_operator() == ShapeOperator::Hinge {
            // The hinge operator's b scales the hinge angles by rest heights
            // of its own ā; measured with aⁿ, so that bⁿ is the damping
            // shell's b at the current state.
            let zero = vec![Matrix2::zeros(); a_prev.len()];
            damping.set_rest_state(ShellRestState::try_new(
                a_prev.clone(),
                zero,
                thickness.clone(),
                material.clone(),
            )?);
            damping.forms_at(&self.dofs).1
        } else {
            b_elastic
        };
        damping.set_rest_state(ShellRestState::try_new(
            a_prev, b_prev, thickness, material,
        )?);
        Ok(true)
    }
}

/// The report of two consecutive sub-steps: the later one's state and
/// Newton result, with the iteration counts summed.
fn merged(before: StepReport, after: StepReport) -> StepReport {
    let mut newton = after.newton;
    newton.iterations += before.newton.iterations;
    newton.line_search_steps += before.newton.line_search_steps;
    newton.shifts_used += before.newton.shifts_used;
    newton.projections_used += before.newton.projections_used;
    newton.factorisations += before.newton.factorisations;
    newton.max_shift = newton.max_shift.max(before.newton.max_shift);
    StepReport {
        newton,
        substeps: before.substeps + after.substeps,
        min_dt: before.min_dt.min(after.min_dt),
        ..after
    }
}

/// Per-vertex inertia and gravity: λᵢ/(2Δt²) ‖xᵢ − x̃ᵢ‖² − λᵢ g·xᵢ.
struct Inertia {
    dofs: Vec<usize>,
    mass: Vec<f64>,
    target: Vec<f64>,
    inv_dt2: f64,
    gravity: Vector3<f64>,
    ground: Option<GroundPlane>,
}

impl Inertia {
    fn value(&self, v: usize, x: &[f64]) -> f64 {
        let m = self.mass[v];
        (0..3)
            .map(|d| {
                let r = x[d] - self.target[3 * v + d];
                0.5 * m * self.inv_dt2 * r * r - m * self.gravity[d] * x[d]
            })
            .sum::<f64>()
            + self.ground.as_ref().map_or(0.0, |g| g.value(x))
    }
}

/// The incremental potential Φ of one time step
/// ([`ShellSimulation::incremental_potential`]): faces first (elastic plus
/// damping), then one element per vertex (inertia and gravity), then one per
/// self-contact pair.
pub struct IncrementalPotential<'a> {
    elastic: &'a KoiterShell,
    damping: Option<&'a KoiterShell>,
    inertia: &'a Inertia,
    contact: Option<&'a SelfContact>,
}

impl IncrementalPotential<'_> {
    fn energy(&self) -> StepEnergy<'_> {
        StepEnergy {
            elastic: self.elastic,
            damping: self.damping,
            inertia: self.inertia,
            contact: self.contact,
        }
    }
}

impl ElementEnergy for IncrementalPotential<'_> {
    fn num_elements(&self) -> usize {
        self.energy().num_elements()
    }

    fn element_dofs(&self, e: usize) -> &[usize] {
        step_element_dofs(self.elastic, self.inertia, self.contact, e)
    }

    fn element_value(&self, e: usize, x_e: &[f64]) -> f64 {
        self.energy().element_value(e, x_e)
    }

    fn element_gradient_into(&self, e: usize, x_e: &[f64], grad: &mut [f64]) {
        self.energy().element_gradient_into(e, x_e, grad);
    }

    fn element_hessian_into(&self, e: usize, x_e: &[f64], hess: DMatrixViewMut<'_, f64>) {
        self.energy().element_hessian_into(e, x_e, hess);
    }

    fn element_max_step(&self, e: usize, x_e: &[f64], dx_e: &[f64]) -> f64 {
        self.energy().element_max_step(e, x_e, dx_e)
    }
}

/// The DOFs of element `e` of Φ: a face stencil, a vertex's three
/// coordinates, or a contact pair's twelve.
fn step_element_dofs<'a>(
    elastic: &'a KoiterShell,
    inertia: &'a Inertia,
    contact: Option<&'a SelfContact>,
    e: usize,
) -> &'a [usize] {
    let faces = elastic.num_elements();
    let vertices = inertia.mass.len();
    if e < faces {
        elastic.element_dofs(e)
    } else if e < faces + vertices {
        let v = e - faces;
        &inertia.dofs[3 * v..3 * v + 3]
    } else {
        contact
            .expect("contact elements exist only with self-contact")
            .element_dofs(e - faces - vertices)
    }
}

/// The incremental potential as one element energy on borrowed parts.
struct StepEnergy<'a> {
    elastic: &'a KoiterShell,
    damping: Option<&'a KoiterShell>,
    inertia: &'a Inertia,
    contact: Option<&'a SelfContact>,
}

impl StepEnergy<'_> {
    /// The contact pair of element `e`, if `e` is one.
    fn contact_element(&self, e: usize) -> Option<(&SelfContact, usize)> {
        let first = self.elastic.num_elements() + self.inertia.mass.len();
        self.contact.filter(|_| e >= first).map(|c| (c, e - first))
    }
}

impl ElementEnergy for StepEnergy<'_> {
    fn num_elements(&self) -> usize {
        self.elastic.num_elements()
            + self.inertia.mass.len()
            + self.contact.map_or(0, |c| c.num_elements())
    }

    fn element_dofs(&self, e: usize) -> &[usize] {
        step_element_dofs(self.elastic, self.inertia, self.contact, e)
    }

    fn element_max_step(&self, e: usize, x_e: &[f64], dx_e: &[f64]) -> f64 {
        self.contact_element(e)
            .map_or(f64::INFINITY, |(c, p)| c.element_max_step(p, x_e, dx_e))
    }

    fn element_value(&self, e: usize, x_e: &[f64]) -> f64 {
        if let Some((c, p)) = self.contact_element(e) {
            return c.element_value(p, x_e);
        }
        let faces = self.elastic.num_elements();
        if e < faces {
            self.elastic.element_value(e, x_e)
                + self.damping.map_or(0.0, |d| d.element_value(e, x_e))
        } else {
            self.inertia.value(e - faces, x_e)
        }
    }

    fn element_gradient_into(&self, e: usize, x_e: &[f64], grad: &mut [f64]) {
        if let Some((c, p)) = self.contact_element(e) {
            grad.fill(0.0);
            return c.element_gradient_into(p, x_e, grad);
        }
        let faces = self.elastic.num_elements();
        if e < faces {
            grad.fill(0.0);
            self.elastic
                .add_pair_derivatives(self.damping, e, x_e, grad, None);
        } else {
            let v = e - faces;
            let m = self.inertia.mass[v];
            for d in 0..3 {
                grad[d] = m * self.inertia.inv_dt2 * (x_e[d] - self.inertia.target[3 * v + d])
                    - m * self.inertia.gravity[d];
            }
            if let Some(g) = &self.inertia.ground {
                g.add_gradient(x_e, grad);
            }
        }
    }

    fn element_value_gradient_hessian_into(
        &self,
        e: usize,
        x_e: &[f64],
        grad: &mut [f64],
        mut hess: DMatrixViewMut<'_, f64>,
    ) -> f64 {
        if let Some((c, p)) = self.contact_element(e) {
            return c.element_value_gradient_hessian_into(p, x_e, grad, hess);
        }
        if e < self.elastic.num_elements() {
            self.elastic
                .add_pair_derivatives(self.damping, e, x_e, grad, Some(&mut hess))
        } else {
            self.element_gradient_into(e, x_e, grad);
            self.element_hessian_into(e, x_e, hess);
            self.element_value(e, x_e)
        }
    }

    fn element_hessian_into(&self, e: usize, x_e: &[f64], mut hess: DMatrixViewMut<'_, f64>) {
        hess.fill(0.0);
        if let Some((c, p)) = self.contact_element(e) {
            return c.element_hessian_into(p, x_e, hess);
        }
        let faces = self.elastic.num_elements();
        if e < faces {
            self.elastic
                .add_pair_hessian(self.damping, e, x_e, &mut hess);
        } else {
            let m = self.inertia.mass[e - faces];
            for d in 0..3 {
                hess[(d, d)] = m * self.inertia.inv_dt2;
            }
            if let Some(g) = &self.inertia.ground {
                g.add_hessian(x_e, &mut hess);
            }
        }
    }
}

/// The incremental potential on the simulation's persistent assembler.
struct StepObjective<'a> {
    energy: StepEnergy<'a>,
    assembler: &'a mut Assembler,
    projection: PsdProjection,
}

impl Objective for StepObjective<'_> {
    fn pattern(&self) -> &HessianPattern {
        self.assembler.pattern()
    }

    fn value(&mut self, x: &[f64]) -> f64 {
        self.assembler.value(&self.energy, x)
    }

    fn gradient_into(&mut self, x: &[f64], grad: &mut [f64]) {
        self.assembler.gradient_into(&self.energy, x, grad);
    }

    fn hessian_into(&mut self, x: &[f64], values: &mut [f64]) {
        self.assembler
            .hessian_into(&self.energy, x, self.projection, values);
    }

    fn value_gradient_hessian_into(
        &mut self,
        x: &[f64],
        grad: &mut [f64],
        values: &mut [f64],
    ) -> Option<f64> {
        Some(self.assembler.value_gradient_hessian_into(
            &self.energy,
            x,
            self.projection,
            grad,
            values,
        ))
    }

    fn projected_hessian_into(
        &mut self,
        x: &[f64],
        projection: PsdProjection,
        values: &mut [f64],
    ) -> bool {
        self.assembler
            .hessian_into(&self.energy, x, projection, values);
        true
    }

    fn max_step(&mut self, x: &[f64], dx: &[f64]) -> f64 {
        if self.energy.contact.is_none() {
            return f64::INFINITY;
        }
        self.assembler.max_step(&self.energy, x, dx)
    }
}

/// The assembler and minimiser of the step solves: the pattern of Φ's
/// stencils (damping shares the elastic ones) with the `removed` DOFs, and
/// its symbolic factorisation.
fn step_solver_for(
    elastic: &KoiterShell,
    inertia: &Inertia,
    contact: Option<&SelfContact>,
    removed: &[usize],
    solver: StepSolver,
) -> Result<(Assembler, StepMinimizer)> {
    let step = StepEnergy {
        elastic,
        damping: None,
        inertia,
        contact,
    };
    let pattern = HessianPattern::with_removed_dofs(&step, elastic.num_dofs(), removed);
    let minimizer = StepMinimizer::try_new(solver, &pattern)?;
    Ok((Assembler::new(pattern), minimizer))
}

/// The self-contact energy of `settings` for a shell starting at `initial`,
/// with the pairs within 2 d̂.
///
/// # Errors
/// [`ShellError::SelfContactAtStart`] when two primitives touch there.
fn initial_contact(
    mesh: &TriMesh,
    initial: &[f64],
    settings: SelfContactOptions,
) -> Result<SelfContact> {
    let mut contact = SelfContact::new(settings.distance, settings.stiffness);
    contact.update_for_motion(mesh.faces(), mesh.topology().edges(), initial, initial);
    if let Some((pair, distance)) = contact.closest_pair(initial)
        && distance <= 0.0
    {
        return Err(ShellError::SelfContactAtStart {
            kind: match pair.kind {
                PairKind::PointTriangle => "vertex–face",
                PairKind::EdgeEdge => "edge–edge",
            },
            vertices: pair.vertices,
            distance,
        });
    }
    Ok(contact)
}
