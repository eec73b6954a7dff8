mod determinism;
mod diffusion;
mod dynamics;
mod environment;
mod growth;
mod koiter_energy;
