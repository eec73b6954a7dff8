//! The performance cases of the Koiter energy, shared by the criterion
//! bench (`cargo bench -p shell-koiter`) and `dreb bench shell`.
//!
//! - [`bent_grid`]: a unit square grid of about the requested number of
//!   faces, bent out of plane so every bending term is non-zero (assembly
//!   throughput).
//! - [`newton_disk`]: the 4921-vertex disk (40 rings) of the disk-to-sphere
//!   scene at a curved state, with one pinned vertex (one Newton
//!   iteration: assembly, factorisation, solve).
//! - [`Globe`]: the dynamic disk-to-sphere run on the same disk (thesis
//!   Table 2.4's "Globe": 5k vertices, Δt = 10⁻⁴ s), for the time of a
//!   whole implicit Euler step.
//! - [`cantilever`]: a square plate pinned along one edge, falling under
//!   gravity (time steps, Newton against L-BFGS, with and without
//!   self-contact).

use geom_common::assembly::{Assembler, HessianPattern, PsdProjection};
use geom_common::generators::{self, DiagonalPattern};
use geom_common::linear_solver::SparseCholesky;
use geom_common::newton::{IndefiniteHessian, NewtonOptions, NewtonSolve};

use crate::dynamics::{ShellOptions, ShellSimulation, StepReport};
use crate::error::Result;
use crate::growth::{RestForms, RestInterpolation, StereographicSphere};
use crate::{KoiterShell, MidEdgeNormals, ShellRestState, StVK};

/// A 1 m square of about `faces` faces (h = 1 mm, E = 10⁶, ν = 0.3,
/// ρ = 1000), its x = 0 edge pinned, under gravity, with `options` for the
/// rest (gravity is set here).
///
/// # Errors
/// Mesh generation, rest-state or simulation errors.
pub fn cantilever(faces: usize, options: ShellOptions) -> Result<ShellSimulation> {
    let (mesh, energy) = unit_plate(faces)?;
    let pinned: Vec<usize> = (0..mesh.num_vertices())
        .filter(|&v| mesh.positions()[v].x == 0.0)
        .collect();
    let options = ShellOptions {
        gravity: nalgebra::Vector3::new(0.0, 0.0, -9.81),
        ..options
    };
    let x = mesh.flat_positions();
    ShellSimulation::try_new(mesh, energy, x, &pinned, options)
}

/// The unit square grid of about `faces` faces (fixed diagonals) and its
/// flat-rest Koiter energy: h = 1 mm, E = 10⁶, ν = 0.3.
fn unit_plate(faces: usize) -> Result<(geom_common::TriMesh, KoiterShell)> {
    let n = ((faces / 2) as f64).sqrt().round() as usize;
    let mesh = generators::grid(1.0, 1.0, n, n, DiagonalPattern::Fixed)?;
    let rest = ShellRestState::from_rest_mesh(
        &mesh,
        MidEdgeNormals::AreaWeighted,
        1e-3,
        StVK::new(1e6, 0.3),
    )?;
    let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
    Ok((mesh, energy))
}

/// An energy with the point it is evaluated at.
#[derive(Debug)]
pub struct Case {
    /// The averaged mid-edge Koiter energy (area-weighted normals).
    pub energy: KoiterShell,
    /// Vertex coordinates, flat.
    pub x: Vec<f64>,
    /// Number of faces (elements).
    pub faces: usize,
    /// Number of vertices.
    pub vertices: usize,
}

/// A grid of about `faces` faces on the unit square, z = 0.2 sin 3x cos 2y,
/// thickness 10⁻³, E = 10⁶, ν = 0.3, rest state the flat grid.
///
/// # Errors
/// Mesh generation or rest-state errors (`faces` too small).
pub fn bent_grid(faces: usize) -> Result<Case> {
    let (mesh, energy) = unit_plate(faces)?;
    let x = mesh
        .positions()
        .iter()
        .flat_map(|p| [p.x, p.y, 0.2 * (3.0 * p.x).sin() * (2.0 * p.y).cos()])
        .collect();
    Ok(Case {
        energy,
        x,
        faces: mesh.num_faces(),
        vertices: mesh.num_vertices(),
    })
}

/// The unit disk with 40 rings (4921 vertices) lifted to the paraboloid
/// z = (x² + y²)/2, thickness 10⁻², E = 10⁵, ν = 0.3, flat rest state.
///
/// # Errors
/// Mesh generation or rest-state errors.
pub fn newton_disk() -> Result<Case> {
    let mesh = generators::disk(1.0, 40)?;
    let x = mesh
        .positions()
        .iter()
        .flat_map(|p| [p.x, p.y, 0.5 * (p.x * p.x + p.y * p.y)])
        .collect();
    let rest = ShellRestState::from_rest_mesh(
        &mesh,
        MidEdgeNormals::AreaWeighted,
        1e-2,
        StVK::new(1e5, 0.3),
    )?;
    Ok(Case {
        energy: KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted),
        x,
        faces: mesh.num_faces(),
        vertices: mesh.num_vertices(),
    })
}

/// The buffers of one Newton iteration on a [`Case`]: vertex 0 pinned (no
/// rigid translations), the symbolic factorisation done once.
#[derive(Debug)]
pub struct NewtonIteration {
    assembler: Assembler,
    cholesky: SparseCholesky,
    values: Vec<f64>,
    grad: Vec<f64>,
    rhs: Vec<f64>,
}

impl NewtonIteration {
    /// Pattern, assembler and symbolic factorisation for `case`.
    ///
    /// # Errors
    /// Symbolic factorisation errors.
    pub fn new(case: &Case) -> Result<Self> {
        let pattern = HessianPattern::with_removed_dofs(&case.energy, case.x.len(), &[0, 1, 2]);
        let cholesky = SparseCholesky::from_pattern(&pattern)?;
        Ok(Self {
            values: pattern.new_values(),
            grad: vec![0.0; case.x.len()],
            rhs: vec![0.0; pattern.num_free()],
            cholesky,
            assembler: Assembler::new(pattern),
        })
    }

    /// One iteration: energy, gradient and Hessian in one pass, a diagonal
    /// shift of 10³ (standing in for the mass term of a time step, so the
    /// factorisation always succeeds), numeric factorisation and solve.
    /// Returns the energy.
    ///
    /// # Errors
    /// Numeric factorisation errors.
    pub fn run(&mut self, case: &Case) -> Result<f64> {
        let energy = self.assembler.value_gradient_hessian_into(
            &case.energy,
            &case.x,
            PsdProjection::None,
            &mut self.grad,
            &mut self.values,
        );
        for &slot in self.assembler.pattern().diagonal_slots() {
            self.values[slot] += 1e3;
        }
        self.cholesky.factor(&self.values)?;
        self.assembler
            .pattern()
            .gather_free(&self.grad, &mut self.rhs);
        self.cholesky.solve_in_place(&mut self.rhs);
        Ok(energy)
    }
}

/// The globe: the 40-ring unit disk (4921 vertices, 9600 faces) growing into
/// the sphere of radius ¼ by damped dynamics, as `scenes/disk_to_sphere.toml`
/// runs it with `solve.mode = "dynamic"`: thickness 10⁻², E = 10⁵, ν = 0.3,
/// ρ = 1000, η = 10³ (Kelvin–Voigt time 10⁻² s), rest forms ramped from the
/// flat disk's to the sphere's along the log-metric path over 0.8 s (masses
/// follow the rest area), Δt = 10⁻⁴ s, each step solved to 10⁻⁶ of its
/// starting gradient (absolute floor 10⁻⁶), Hessian projected only where it
/// is indefinite; each Newton iteration factors its Hessian or reuses the
/// last factor as `solve` says.
pub struct Globe {
    sim: ShellSimulation,
    flat: RestForms,
    sphere: RestForms,
    thickness: Vec<f64>,
    material: Vec<StVK>,
}

impl Globe {
    /// Time step Δt (s).
    pub const DT: f64 = 1e-4;
    /// Length of the rest-form ramp (s).
    pub const RAMP_TIME: f64 = 0.8;

    /// The globe at t = 0 (the flat disk at rest).
    ///
    /// # Errors
    /// Mesh generation, rest-state or pattern errors.
    pub fn new(solve: NewtonSolve) -> Result<Self> {
        let mesh = generators::disk(1.0, 40)?;
        let n = mesh.num_faces();
        let (thickness, material) = (vec![1e-2; n], vec![StVK::new(1e5, 0.3); n]);
        let flat = RestForms::no_growth(&mesh, MidEdgeNormals::AreaWeighted)?;
        let sphere = StereographicSphere { radius: 0.25 }.rest_forms(&mesh)?;
        let rest = flat
            .clone()
            .into_rest_state(thickness.clone(), material.clone())?;
        let options = ShellOptions {
            density: 1000.0,
            damping_time: 1e3 / 1e5,
            newton: NewtonOptions {
                max_iterations: 300,
                gradient_tolerance: 1e-6,
                indefinite: IndefiniteHessian::Project(PsdProjection::Clamp(0.0)),
                solve,
                ..NewtonOptions::default()
            },
            ..ShellOptions::default()
        };
        let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
        let x = mesh.flat_positions();
        let sim = ShellSimulation::try_new(mesh, energy, x, &[], options)?;
        Ok(Self {
            sim,
            flat,
            sphere,
            thickness,
            material,
        })
    }

    /// The simulation.
    pub fn simulation(&self) -> &ShellSimulation {
        &self.sim
    }

    /// The simulation, mutable (to evaluate its incremental potential).
    pub fn simulation_mut(&mut self) -> &mut ShellSimulation {
        &mut self.sim
    }

    /// One time step of length [`Self::DT`], the rest forms set to the
    /// ramp's value at its end.
    ///
    /// # Errors
    /// Newton failures.
    pub fn step(&mut self) -> Result<StepReport> {
        let Self {
            sim,
            flat,
            sphere,
            thickness,
            material,
        } = self;
        sim.step_with(Self::DT, |sim, t| {
            let w = (t / Self::RAMP_TIME).clamp(0.0, 1.0);
            let rest = flat
                .interpolate(sphere, w, RestInterpolation::Log)?
                .into_rest_state(thickness.clone(), material.clone())?;
            sim.set_rest_state(rest, true);
            Ok(())
        })
    }
}
