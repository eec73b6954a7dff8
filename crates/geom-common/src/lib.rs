//! Geometry and numerics shared by the three dreb solvers.
//!
//! `geom-common` holds what the Koiter shell (`shell-koiter`), the isometric
//! point-cloud shell (`mls-isometry`) and the virtual elastic objects
//! (`veo-quasistatic`) all stand on:
//!
//! - [`mesh`]: [`TriMesh`], a validated triangle mesh, and [`topology`]: its
//!   edges, edge–face incidence, the mid-edge bending stencil (opposite vertices),
//!   boundary loops and vertex–face incidence, built once.
//! - [`io`]: OBJ, PLY (ASCII and binary) and OFF reading, OBJ and PLY writing
//!   (texture coordinates kept).
//! - [`generators`]: deterministic meshes (grids, disks, annuli, cylinders,
//!   icospheres) with resolution parameters, and seeded jitter.
//! - [`point_cloud`]: point clouds with attributes and seeded sampling.
//! - [`neighborhood`]: k-nearest-neighbour, radius and mesh k-ring
//!   neighbourhoods; [`tangent_plane`]: per-neighbourhood rest coordinates
//!   (plane fit or a flat pattern).
//! - [`mls`]: moving-least-squares deformation gradients (thesis eq. 3.1 and
//!   the closed form below it) with their constant derivative ∂F/∂y.
//! - [`alignment`]: rigid (Kabsch) alignment of corresponding point sets.
//! - [`laplacian`]: the cotangent Laplacian and barycentric vertex areas;
//!   [`meshless_laplacian`]: a meshless Laplacian of a flat-at-rest point
//!   sampling (weighted least-squares quadratic reproduction).
//! - [`assembly`], [`linear_solver`], [`newton`]: element energies, sparse
//!   assembly with a fixed pattern, sparse Cholesky with symbolic reuse and a
//!   diagonal-shift fallback, and a Newton minimiser with line search;
//!   [`conjugate_gradient`]: conjugate gradients preconditioned by an earlier
//!   factorisation (Newton and projections that reuse a factor).
//!
//! - [`sdf`]: signed distances of obstacles (plane, sphere, box, capsule,
//!   sampled grid) with gradients and Hessians.
//! - `record` (feature `record`): recordings of solver runs, a `Recorder`
//!   trait with MCAP, OBJ-frame and (feature `rerun`) Rerun backends.
//!
//! All errors are variants of [`Error`].
//!
//! ## Features
//! - `record`: the `record` module with its MCAP and frame backends (the
//!   `mcap` and `serde_json` crates).
//! - `rerun`: `record::RerunRecorder`, writing `.rrd` files with the Rerun
//!   SDK (about 400 crates; implies `record`).
//! - `serde`: scene-file obstacles (`sdf::ObstacleSpec`, `Deserialize` for
//!   [`sdf::Obstacle`]).
//! - `test-utils`: finite-difference checks and fixtures for tests.
//!
//! ## References
//! - \[Chen2022\] H. Chen, *Discrete Representation of Elastic Bodies for
//!   Physical Simulation*, PhD dissertation, 2022 ("thesis" in doc comments).
#![warn(missing_docs, rustdoc::broken_intra_doc_links)]

pub mod alignment;
pub mod assembly;
pub mod autodiff;
pub mod coarsening;
pub mod conjugate_gradient;
pub mod contact;
pub mod error;
pub mod generators;
pub mod io;
pub mod laplacian;
pub mod lbfgs;
pub mod linear_solver;
pub mod mesh;
pub mod meshless_laplacian;
pub mod mls;
pub mod neighborhood;
pub mod newton;
pub mod point_cloud;
#[cfg(feature = "record")]
pub mod record;
pub mod sampling;
pub mod sdf;
pub mod tangent_plane;
#[cfg(any(test, feature = "test-utils"))]
pub mod testing;
pub mod topology;
pub mod two_level;

pub use error::{Error, MeshProblem, Result};
pub use mesh::{MeshValidation, TexCoords, TriMesh};
pub use point_cloud::PointCloud;
pub use topology::MeshTopology;
