//! Closed triangle meshes of the bodies in a scene and their discrete surface quantities.
//!
//! Owns: icosphere triangulations of the unit sphere ([`icosphere`]), the mapped body shapes — sphere,
//! ellipsoid, the platelet's oblate spheroid and the Evans–Fung RBC rest shape ([`shapes`]) — and the
//! mesh type with its normals, areas, volume, centroid and quality measures ([`mesh`]). Lengths are in
//! units of a = 2.82 µm unless a function says otherwise.
//!
//! Must not touch: kernels, quadrature or time stepping (those live in `stokes` and later modules); a
//! mesh here is plain data.

pub mod error;
pub mod icosphere;
pub mod mesh;
pub mod shapes;
pub mod vec3;

pub use error::GeometryError;
pub use icosphere::{graded_icosphere, icosphere, icosphere_vertex_count, MAX_LEVEL};
pub use mesh::{MeshQuality, TriMesh};
pub use shapes::{ellipsoid, platelet, platelet_semi_axes, rbc, sphere, EvansFung};

#[cfg(test)]
mod tests;
