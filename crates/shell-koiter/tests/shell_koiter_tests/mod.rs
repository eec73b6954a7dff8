mod diffusion;
mod director;
mod dynamics;
mod growth;
mod koiter_energy;
