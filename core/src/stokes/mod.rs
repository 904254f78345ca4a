//! Stokes-flow kernels and their periodic sums, with µ = 1 (velocities in force/(µa)).
//!
//! Owns: the free-space Stokeslet and stresslet as pointwise functions ([`kernels`]) and the special
//! functions the periodic sums need ([`special`]). Must not touch meshes or quadrature: callers pass
//! plain points and forces.

pub mod kernels;
pub mod special;

pub use kernels::{stokeslet, stokeslet_apply, stresslet, stresslet_apply};
