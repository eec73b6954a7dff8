//! Time stepping (thesis §3.4): implicit Euler for bending and gravity, then
//! Fast Projections onto the isometry, coupling and contact constraints.

use std::sync::Arc;
use std::time::Instant;

use geom_common::linear_solver::SparseCholesky;
use nalgebra::{Matrix3, Unit, UnitQuaternion, Vector3};

use crate::bending::QuadraticBending;
use geom_common::sdf::SignedDistance;

use crate::constraints::{ConstraintSet, ContactConstraints, CouplingConstraints};
use crate::error::{IsometryError, Result};
use crate::projection::{ProjectionOptions, ProjectionStats, Projector};
use crate::sparse::LowerCsc;

/// Projections per step at most when samples keep entering obstacles.
pub const CONTACT_ROUNDS: usize = 3;

/// Parameters of a [`Simulation`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOptions {
    /// Time step Δt in seconds (thesis: 10⁻³ s).
    pub dt: f64,
    /// Gravitational acceleration.
    pub gravity: Vector3<f64>,
    /// The projection.
    pub projection: ProjectionOptions,
    /// Time constant τ (s) of mass-proportional damping `−(1/τ) M v` in the
    /// unconstrained step (Rayleigh damping without its stiffness part);
    /// `None`: undamped, as in the thesis. See [`Simulation::unconstrained_step`].
    pub damping_time: Option<f64>,
}

impl Default for StepOptions {
    fn default() -> Self {
        Self {
            dt: 1e-3,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            projection: ProjectionOptions::default(),
            damping_time: None,
        }
    }
}

impl StepOptions {
    /// `c Δt` with `c = 1/τ` the damping rate (0 without damping).
    fn damping_step(&self) -> f64 {
        self.damping_time.map_or(0.0, |tau| self.dt / tau)
    }
}

/// What one time step did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepStats {
    /// The projection's statistics.
    pub projection: ProjectionStats,
    /// The velocity projection's factorisations and conjugate-gradient
    /// iterations (zero when it is off).
    pub velocity: ProjectionStats,
    /// Wall time of the step in seconds.
    pub seconds: f64,
}

/// A prescribed motion of the pinned samples (a hanger, a clamp): their
/// positions at time `t` are the motion applied to where they were when it
/// was set. The motion starts smoothly: its speed grows linearly over `ramp`
/// seconds, so that the travelled "effective time" is `s(t) = t²/(2 ramp)`
/// during the ramp and `t − ramp/2` after it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PinMotion {
    /// Translation at `velocity` (m/s).
    Translation {
        /// Velocity after the ramp.
        velocity: Vector3<f64>,
        /// Ramp duration in seconds (0: full speed at once).
        ramp: f64,
    },
    /// Rotation about the line through `centre` along `axis`.
    Rotation {
        /// A point on the axis.
        centre: Vector3<f64>,
        /// Axis direction (normalised when set).
        axis: Vector3<f64>,
        /// Angular velocity after the ramp (rad/s, right-handed about `axis`).
        angular_velocity: f64,
        /// Ramp duration in seconds (0: full speed at once).
        ramp: f64,
    },
}

impl PinMotion {
    fn ramp(&self) -> f64 {
        match *self {
            PinMotion::Translation { ramp, .. } | PinMotion::Rotation { ramp, .. } => ramp,
        }
    }

    /// The effective time `s(t)` travelled at full speed.
    fn effective_time(&self, t: f64) -> f64 {
        let ramp = self.ramp();
        if t <= 0.0 {
            0.0
        } else if t < ramp {
            t * t / (2.0 * ramp)
        } else {
            t - ramp / 2.0
        }
    }

    /// Where a point at `p` when the motion started is after time `t`.
    pub fn apply(&self, p: &Vector3<f64>, t: f64) -> Vector3<f64> {
        let s = self.effective_time(t);
        match *self {
            PinMotion::Translation { velocity, .. } => p + velocity * s,
            PinMotion::Rotation {
                centre,
                axis,
                angular_velocity,
                ..
            } => {
                let rotation = UnitQuaternion::from_axis_angle(
                    &Unit::new_normalize(axis),
                    angular_velocity * s,
                );
                centre + rotation * (p - centre)
            }
        }
    }

    fn check(&self) -> Result<()> {
        let ramp = self.ramp();
        if !(ramp.is_finite() && ramp >= 0.0) {
            return Err(IsometryError::InvalidParameter {
                name: "pin motion ramp",
                value: ramp,
                reason: "must be finite and non-negative",
            });
        }
        let finite = |v: &Vector3<f64>| v.iter().all(|c| c.is_finite());
        match self {
            PinMotion::Translation { velocity, .. } if !finite(velocity) => {
                Err(IsometryError::InvalidParameter {
                    name: "pin velocity",
                    value: velocity.norm(),
                    reason: "must be finite",
                })
            }
            PinMotion::Rotation {
                centre,
                axis,
                angular_velocity,
                ..
            } => {
                if !(finite(centre) && angular_velocity.is_finite()) {
                    return Err(IsometryError::InvalidParameter {
                        name: "pin rotation",
                        value: *angular_velocity,
                        reason: "centre and angular velocity must be finite",
                    });
                }
                crate::error::positive("pin rotation axis length", axis.norm())
            }
            PinMotion::Translation { .. } => Ok(()),
        }
    }
}

/// A group of pinned samples following a [`PinMotion`] from their
/// positions at `start`.
#[derive(Debug, Clone)]
struct KinematicPins {
    motion: PinMotion,
    start: f64,
    /// (sample, position at `start`).
    reference: Vec<(usize, Vector3<f64>)>,
}

/// An obstacle translating at a constant velocity: `φ(p − v t)`.
struct Translated {
    shape: Arc<dyn SignedDistance>,
    offset: Vector3<f64>,
}

impl SignedDistance for Translated {
    fn distance(&self, p: &Vector3<f64>) -> f64 {
        self.shape.distance(&(p - self.offset))
    }

    fn gradient(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.shape.gradient(&(p - self.offset))
    }

    fn hessian(&self, p: &Vector3<f64>) -> Matrix3<f64> {
        self.shape.hessian(&(p - self.offset))
    }

    fn evaluate(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>, Matrix3<f64>) {
        self.shape.evaluate(&(p - self.offset))
    }
}

/// An isometric sheet: positions and velocities of the samples, the
/// isometry constraints, bending, pins and couplings.
pub struct Simulation {
    masses: Vec<f64>,
    x: Vec<Vector3<f64>>,
    v: Vec<Vector3<f64>>,
    free: Vec<bool>,
    constraints: Box<dyn ConstraintSet>,
    coupling: Option<CouplingConstraints>,
    /// The obstacles at the current time (the shapes moved by their offsets).
    obstacles: Vec<Box<dyn SignedDistance>>,
    /// The obstacles as given, their velocities, and their offsets `v t`.
    obstacle_shapes: Vec<Arc<dyn SignedDistance>>,
    obstacle_velocities: Vec<Vector3<f64>>,
    obstacle_offsets: Vec<Vector3<f64>>,
    /// Groups of pinned samples that move; the other pinned samples stay.
    pin_motions: Vec<KinematicPins>,
    /// (sample, obstacle) of the contacts of the last projection.
    contacts: Vec<(usize, usize)>,
    /// Length scale of the contact constraints (mean rest neighbour spacing
    /// is a good choice).
    contact_scale: f64,
    bending: Option<QuadraticBending>,
    /// Free sample → row of the implicit-Euler system.
    reduced: Vec<Option<usize>>,
    euler_matrix: LowerCsc,
    euler: SparseCholesky,
    /// `Δt² Q` entries coupling free rows to pinned samples: (row, sample, value).
    pinned_coupling: Vec<(usize, usize, f64)>,
    options: StepOptions,
    projector: Projector,
    step: usize,
    time: f64,
}

impl std::fmt::Debug for Simulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation")
            .field("samples", &self.x.len())
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

impl Simulation {
    /// A sheet at rest at `positions` with masses `masses`, constrained by
    /// `constraints`, with optional bending and the samples `pins` fixed.
    ///
    /// # Errors
    /// [`IsometryError::Length`], [`IsometryError::SampleOutOfRange`] for a
    /// pin, [`IsometryError::InvalidParameter`] for a non-positive Δt, mass
    /// or damping time.
    pub fn new(
        positions: Vec<Vector3<f64>>,
        masses: Vec<f64>,
        constraints: Box<dyn ConstraintSet>,
        bending: Option<QuadraticBending>,
        pins: &[usize],
        options: StepOptions,
    ) -> Result<Self> {
        let n = positions.len();
        if masses.len() != n {
            return Err(IsometryError::Length {
                name: "masses",
                len: masses.len(),
                expected: n,
            });
        }
        for &m in &masses {
            crate::error::positive("mass", m)?;
        }
        crate::error::positive("dt", options.dt)?;
        crate::error::positive("tolerance", options.projection.tolerance)?;
        let accept = options.projection.accept_stalled;
        if !(accept.is_finite() && accept >= 1.0) {
            return Err(IsometryError::InvalidParameter {
                name: "accept_stalled",
                value: accept,
                reason: "must be finite and at least 1",
            });
        }
        if let Some(tau) = options.damping_time {
            crate::error::positive("damping time", tau)?;
        }
        let mut free = vec![true; n];
        for &p in pins {
            if p >= n {
                return Err(IsometryError::SampleOutOfRange {
                    what: "pin",
                    index: p,
                    num_samples: n,
                });
            }
            free[p] = false;
        }
        let mut reduced = vec![None; n];
        let mut count = 0;
        for (r, &f) in reduced.iter_mut().zip(&free) {
            if f {
                *r = Some(count);
                count += 1;
            }
        }
        let dt2 = options.dt * options.dt;
        let damped = 1.0 + options.damping_step();
        let mut triplets: Vec<(usize, usize, f64)> = (0..n)
            .filter_map(|a| reduced[a].map(|r| (r, r, damped * masses[a])))
            .collect();
        let mut pinned_coupling = Vec::new();
        if let Some(b) = &bending {
            for (row, col, value) in b.hessian_entries() {
                match (reduced[row], reduced[col]) {
                    (Some(r), Some(c)) => triplets.push((r, c, dt2 * value)),
                    (Some(r), None) => pinned_coupling.push((r, col, dt2 * value)),
                    (None, Some(c)) if row != col => pinned_coupling.push((c, row, dt2 * value)),
                    _ => {}
                }
            }
        }
        let euler_matrix = LowerCsc::from_triplets(count, triplets);
        let mut euler = SparseCholesky::new(euler_matrix.symbolic().as_ref())?;
        euler.factor(&euler_matrix.values)?;
        Ok(Self {
            masses,
            v: vec![Vector3::zeros(); n],
            x: positions,
            free,
            constraints,
            coupling: None,
            obstacles: Vec::new(),
            obstacle_shapes: Vec::new(),
            obstacle_velocities: Vec::new(),
            obstacle_offsets: Vec::new(),
            pin_motions: Vec::new(),
            contacts: Vec::new(),
            contact_scale: 1.0,
            bending,
            reduced,
            euler_matrix,
            euler,
            pinned_coupling,
            options,
            projector: Projector::new(),
            step: 0,
            time: 0.0,
        })
    }

    /// Adds coupling constraints, enforced with the isometry constraints.
    pub fn set_coupling(&mut self, coupling: Option<CouplingConstraints>) {
        self.coupling = coupling;
        self.projector.reset_multipliers();
    }

    /// Obstacles (signed distances), kept out of by frictionless contact
    /// constraints in the projection; `length_scale` divides the
    /// penetration depth to make it a relative violation.
    ///
    /// # Errors
    /// [`IsometryError::InvalidParameter`] for a non-positive length scale.
    pub fn set_obstacles(
        &mut self,
        obstacles: Vec<Box<dyn SignedDistance>>,
        length_scale: f64,
    ) -> Result<()> {
        crate::error::positive("contact length scale", length_scale)?;
        self.obstacle_shapes = obstacles.into_iter().map(Arc::from).collect();
        self.obstacle_velocities = vec![Vector3::zeros(); self.obstacle_shapes.len()];
        self.obstacle_offsets = vec![Vector3::zeros(); self.obstacle_shapes.len()];
        self.contact_scale = length_scale;
        self.move_obstacles();
        Ok(())
    }

    /// Velocities of the obstacles (one per obstacle of
    /// [`Simulation::set_obstacles`]): from now on obstacle `o` translates by
    /// `velocities[o] Δt` each step (a moving plate).
    ///
    /// # Errors
    /// [`IsometryError::Length`] for the wrong number,
    /// [`IsometryError::InvalidParameter`] for a non-finite velocity.
    pub fn set_obstacle_velocities(&mut self, velocities: Vec<Vector3<f64>>) -> Result<()> {
        if velocities.len() != self.obstacle_shapes.len() {
            return Err(IsometryError::Length {
                name: "obstacle velocities",
                len: velocities.len(),
                expected: self.obstacle_shapes.len(),
            });
        }
        if let Some(v) = velocities.iter().find(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(IsometryError::InvalidParameter {
                name: "obstacle velocity",
                value: v.norm(),
                reason: "must be finite",
            });
        }
        self.obstacle_velocities = velocities;
        Ok(())
    }

    /// How far each obstacle has moved since it was set.
    pub fn obstacle_offsets(&self) -> &[Vector3<f64>] {
        &self.obstacle_offsets
    }

    fn move_obstacles(&mut self) {
        self.obstacles = self
            .obstacle_shapes
            .iter()
            .zip(&self.obstacle_offsets)
            .map(|(shape, &offset)| -> Box<dyn SignedDistance> {
                Box::new(Translated {
                    shape: Arc::clone(shape),
                    offset,
                })
            })
            .collect();
    }

    /// Moves all pinned samples along `motion` from where they are now
    /// (`None`: they stay where they are); replaces any earlier motions.
    ///
    /// # Errors
    /// [`IsometryError::InvalidParameter`] for a negative ramp, a non-finite
    /// velocity or a zero rotation axis.
    pub fn set_pin_motion(&mut self, motion: Option<PinMotion>) -> Result<()> {
        let pinned: Vec<usize> = (0..self.x.len()).filter(|&a| !self.free[a]).collect();
        self.set_pin_motions(motion.map(|m| (pinned, m)).into_iter().collect())
    }

    /// Moves each group of pinned samples along its own motion from where
    /// they are now (two clamps moving apart, a clamp and a fixed end);
    /// pinned samples in no group stay where they are. Replaces any earlier
    /// motions.
    ///
    /// # Errors
    /// - [`IsometryError::SampleOutOfRange`] for a sample index beyond the
    ///   sheet;
    /// - [`IsometryError::PinGroup`] for a sample that is not pinned or that
    ///   a group lists twice (or an earlier group lists too);
    /// - as [`set_pin_motion`](Self::set_pin_motion) for an unusable motion.
    pub fn set_pin_motions(&mut self, groups: Vec<(Vec<usize>, PinMotion)>) -> Result<()> {
        let mut group_of = vec![None; self.x.len()];
        for (g, (samples, motion)) in groups.iter().enumerate() {
            motion.check()?;
            for &a in samples {
                let reason = match group_of.get(a) {
                    None => {
                        return Err(IsometryError::SampleOutOfRange {
                            what: "pin-motion group",
                            index: a,
                            num_samples: self.x.len(),
                        });
                    }
                    Some(Some(h)) if *h == g => Some("the group lists twice"),
                    Some(Some(_)) => Some("an earlier group lists too"),
                    Some(None) if self.free[a] => Some("is not pinned"),
                    Some(None) => None,
                };
                if let Some(reason) = reason {
                    return Err(IsometryError::PinGroup {
                        group: g,
                        sample: a,
                        reason,
                    });
                }
                group_of[a] = Some(g);
            }
        }
        self.pin_motions = groups
            .into_iter()
            .map(|(samples, motion)| KinematicPins {
                motion,
                start: self.time,
                reference: samples.into_iter().map(|a| (a, self.x[a])).collect(),
            })
            .collect();
        Ok(())
    }

    /// The coupling constraints, to move their targets.
    pub fn coupling_mut(&mut self) -> Option<&mut CouplingConstraints> {
        self.coupling.as_mut()
    }

    /// Current positions.
    pub fn positions(&self) -> &[Vector3<f64>] {
        &self.x
    }

    /// Current velocities.
    pub fn velocities(&self) -> &[Vector3<f64>] {
        &self.v
    }

    /// Sets positions (pinned samples included; they stay there).
    ///
    /// # Errors
    /// [`IsometryError::Length`] for the wrong length.
    pub fn set_positions(&mut self, positions: Vec<Vector3<f64>>) -> Result<()> {
        if positions.len() != self.x.len() {
            return Err(IsometryError::Length {
                name: "positions",
                len: positions.len(),
                expected: self.x.len(),
            });
        }
        self.x = positions;
        Ok(())
    }

    /// Sets velocities.
    ///
    /// # Errors
    /// [`IsometryError::Length`] for the wrong length.
    pub fn set_velocities(&mut self, velocities: Vec<Vector3<f64>>) -> Result<()> {
        if velocities.len() != self.v.len() {
            return Err(IsometryError::Length {
                name: "velocities",
                len: velocities.len(),
                expected: self.v.len(),
            });
        }
        self.v = velocities;
        Ok(())
    }

    /// Lumped masses.
    pub fn masses(&self) -> &[f64] {
        &self.masses
    }

    /// Whether each sample is free (not pinned).
    pub fn free(&self) -> &[bool] {
        &self.free
    }

    /// The isometry (or baseline) constraints.
    pub fn constraints(&self) -> &dyn ConstraintSet {
        self.constraints.as_ref()
    }

    /// Replaces the isometry constraints, e.g. by ones whose rest
    /// coordinates move towards a sewing pattern over the first steps.
    pub fn set_constraints(&mut self, constraints: Box<dyn ConstraintSet>) {
        self.constraints = constraints;
    }

    /// Steps done.
    pub fn step_index(&self) -> usize {
        self.step
    }

    /// Simulated time.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The options.
    pub fn options(&self) -> &StepOptions {
        &self.options
    }

    /// The unconstrained implicit-Euler step for bending and gravity:
    /// `(M + Δt² Q) x₀ = M (xₙ + Δt vₙ) + Δt² M g` on the free samples,
    /// with the pinned samples fixed (thesis §3.4). With a damping time τ
    /// the force `−c M v₀`, `c = 1/τ`, `v₀ = (x₀ − xₙ)/Δt`, is taken
    /// implicitly too: `((1 + cΔt) M + Δt² Q) x₀ = M ((1 + cΔt) xₙ + Δt vₙ)
    /// + Δt² M g`, so a force-free sample's velocity falls by `1/(1 + cΔt)`
    /// per step (`e^{−t/τ}` as Δt → 0).
    pub fn unconstrained_step(&mut self) -> Vec<Vector3<f64>> {
        let dt = self.options.dt;
        let damped = 1.0 + self.options.damping_step();
        let count = self.euler_matrix.n;
        let mut x0 = self.x.clone();
        for pins in &self.pin_motions {
            let t = self.time + dt - pins.start;
            for &(a, p) in &pins.reference {
                x0[a] = pins.motion.apply(&p, t);
            }
        }
        let mut rhs = vec![0.0; 3 * count];
        for a in 0..self.x.len() {
            if let Some(r) = self.reduced[a] {
                let b = (self.x[a] * damped + self.v[a] * dt + self.options.gravity * (dt * dt))
                    * self.masses[a];
                for k in 0..3 {
                    rhs[k * count + r] = b[k];
                }
            }
        }
        for &(r, p, value) in &self.pinned_coupling {
            for k in 0..3 {
                rhs[k * count + r] -= value * x0[p][k];
            }
        }
        if count > 0 {
            for k in 0..3 {
                self.euler
                    .solve_in_place(&mut rhs[k * count..(k + 1) * count]);
            }
        }
        for (xa, ra) in x0.iter_mut().zip(&self.reduced) {
            if let Some(r) = *ra {
                *xa = Vector3::new(rhs[r], rhs[count + r], rhs[2 * count + r]);
            }
        }
        x0
    }

    /// One time step: the unconstrained step x₀, the projection, and
    /// `v = (x − xₙ)/Δt` (or `(x₀ − xₙ)/Δt` with
    /// [`ProjectionOptions::post_stabilisation`]), projected onto the isometry
    /// constraints' tangent space when
    /// [`ProjectionOptions::velocity_projection`] is on, without
    /// the normal velocity away from an obstacle of the samples in contact
    /// (inelastic contact).
    ///
    /// # Errors
    /// [`IsometryError::ProjectionDiverged`] when the projection fails.
    pub fn step(&mut self) -> Result<StepStats> {
        let start = Instant::now();
        let dt = self.options.dt;
        if self
            .obstacle_velocities
            .iter()
            .any(|v| *v != Vector3::zeros())
        {
            for (offset, v) in self
                .obstacle_offsets
                .iter_mut()
                .zip(&self.obstacle_velocities)
            {
                *offset += v * dt;
            }
            self.move_obstacles();
        }
        let mut x = self.unconstrained_step();
        let post_stabilised = self.options.projection.post_stabilisation;
        let unconstrained = post_stabilised.then(|| x.clone());
        let projection = self.project(&mut x)?;
        let moved_to = unconstrained.as_deref().unwrap_or(&x);
        for ((v, new), old) in self.v.iter_mut().zip(moved_to).zip(&self.x) {
            *v = (new - old) / dt;
        }
        let velocity = if self.options.projection.velocity_projection || post_stabilised {
            self.project_velocity(&x)?
        } else {
            ProjectionStats::default()
        };
        // Inelastic contact: a sample pushed out of an obstacle keeps no
        // normal velocity away from it beyond the obstacle's own (else the
        // push-out, up to the tolerance deep, would launch it).
        for &(a, o) in &self.contacts {
            let normal = self.obstacles[o].gradient(&x[a]);
            let norm = normal.norm();
            if norm > 0.0 {
                let normal = normal / norm;
                let away = (self.v[a] - self.obstacle_velocities[o]).dot(&normal);
                if away > 0.0 {
                    self.v[a] -= normal * away;
                }
            }
        }
        self.x = x;
        self.step += 1;
        self.time += dt;
        Ok(StepStats {
            projection,
            velocity,
            seconds: start.elapsed().as_secs_f64(),
        })
    }

    /// Projects `x` onto the constraints: isometry, coupling, and contacts
    /// with the obstacles. Samples inside an obstacle are activated and
    /// projected onto its surface; samples that end up inside after the
    /// projection are added and the projection repeated (at most
    /// [`CONTACT_ROUNDS`] times).
    ///
    /// # Errors
    /// [`IsometryError::ProjectionDiverged`] when the projection fails.
    pub fn project(&mut self, x: &mut [Vector3<f64>]) -> Result<ProjectionStats> {
        let mut active = ContactConstraints::penetrating(&self.obstacles, x);
        let mut total = ProjectionStats::default();
        for round in 0..CONTACT_ROUNDS {
            let contacts = ContactConstraints::new(&self.obstacles, &active, self.contact_scale);
            let mut sets: Vec<&dyn ConstraintSet> = vec![self.constraints.as_ref()];
            if let Some(c) = &self.coupling {
                sets.push(c);
            }
            if !active.is_empty() {
                sets.push(&contacts);
            }
            let stats = self.projector.project(
                &sets,
                x,
                &self.masses,
                &self.free,
                self.options.dt,
                &self.options.projection,
                self.step,
            )?;
            if round == 0 {
                total = stats;
            } else {
                total.iterations += stats.iterations;
                total.fallback |= stats.fallback;
                total.fallback_iterations += stats.fallback_iterations;
                total.violation = stats.violation;
                total.worst_group = stats.worst_group;
                total.converged = stats.converged;
            }
            let before = active.len();
            for (a, o) in ContactConstraints::penetrating(&self.obstacles, x) {
                if !active.iter().any(|&(b, _)| b == a) {
                    active.push((a, o));
                }
            }
            active.sort_unstable();
            if active.len() == before {
                break;
            }
        }
        total.contacts = active.len();
        self.contacts = active;
        Ok(total)
    }

    /// Projects the velocities onto the tangent space of the isometry
    /// constraints at `x` ([`Projector::project_velocity`]), with the
    /// coupling and the contacts of the last projection in the system so
    /// that their rates stay as they are.
    fn project_velocity(&mut self, x: &[Vector3<f64>]) -> Result<ProjectionStats> {
        let contacts = ContactConstraints::new(&self.obstacles, &self.contacts, self.contact_scale);
        let mut sets: Vec<&dyn ConstraintSet> = vec![self.constraints.as_ref()];
        if let Some(c) = &self.coupling {
            sets.push(c);
        }
        if !self.contacts.is_empty() {
            sets.push(&contacts);
        }
        self.projector.project_velocity(
            &sets,
            x,
            &mut self.v,
            &self.masses,
            &self.free,
            self.options.dt,
            &self.options.projection,
            1,
        )
    }

    /// The bending energy at the current positions (0 without bending).
    pub fn bending_energy(&self) -> f64 {
        self.bending.as_ref().map_or(0.0, |b| b.energy(&self.x))
    }
}
