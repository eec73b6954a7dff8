mod airstream;
mod bar;
mod data;
mod metrics;
mod warp;
