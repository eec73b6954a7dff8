//! Contact between the primitives of a triangle mesh (self-contact): squared
//! distances by closest feature, the log barrier of Incremental Potential
//! Contact (Li et al. 2020), additive continuous collision detection, a
//! broad phase, the barrier energy over candidate pairs as an
//! [`crate::assembly::ElementEnergy`], and a count of the edges that pass
//! through faces (the check that contact worked).

pub mod barrier;
pub mod candidates;
pub mod ccd;
pub mod distance;
pub mod energy;
pub mod intersections;

pub use barrier::Barrier;
pub use candidates::{ContactPair, candidate_pairs};
pub use ccd::additive_ccd;
pub use distance::{DistanceKind, PairKind};
pub use energy::SelfContact;
pub use intersections::edge_face_crossings;
