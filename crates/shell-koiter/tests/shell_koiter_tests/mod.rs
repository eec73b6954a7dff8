mod determinism;
mod diffusion;
mod director;
mod dynamics;
mod environment;
mod growth;
mod hinge;
mod koiter_energy;
