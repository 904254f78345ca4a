//! Boundary-integral operators on closed triangle meshes (seed §II.C; docs/design.md "Boundary
//! integral method").
//!
//! Owns: quadrature over flat triangles (regular, near-singular, singular) and the free-space
//! single-layer operator with piecewise-linear densities collocated at the vertices. Kernels come from
//! [`crate::stokes`], meshes from [`crate::geometry`]; nothing here knows about scenes or the theory.

pub mod cell;
pub mod channel;
pub mod coupling;
pub mod double_layer;
pub mod periodic;
pub mod quadrature;
pub mod reference;
pub mod rigid;
pub mod single_layer;
pub mod spec;
pub mod wall;

#[cfg(test)]
mod cell_tests;
#[cfg(test)]
mod channel_tests;
#[cfg(test)]
mod near_contact_tests;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod wall_scene_tests;
#[cfg(test)]
mod wall_tests;
