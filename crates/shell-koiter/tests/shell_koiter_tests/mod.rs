mod diffusion;
mod dynamics;
mod growth;
mod koiter_energy;
