//! Moving-least-squares deformation gradients.
