//! The typed failures of mesh construction: a triangle list or shape parameter that came from outside
//! and does not describe a closed, consistently oriented, non-degenerate surface.

use thiserror::Error;

/// Why a mesh or a shape could not be built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GeometryError {
    /// A triangle names a vertex that does not exist.
    #[error(
        "triangle {triangle} refers to vertex {vertex}, but the mesh has {n_vertices} vertices"
    )]
    VertexIndexOutOfRange {
        /// Index of the offending triangle.
        triangle: usize,
        /// The vertex index it names.
        vertex: usize,
        /// Number of vertices in the mesh.
        n_vertices: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate")]
    NonFiniteVertex {
        /// Index of the offending vertex.
        vertex: usize,
    },
    /// A triangle has (numerically) zero area or repeats a vertex.
    #[error("triangle {triangle} is degenerate (area {area:.3e})")]
    DegenerateTriangle {
        /// Index of the offending triangle.
        triangle: usize,
        /// Its area, in the mesh's length unit squared.
        area: f64,
    },
    /// An edge is not shared by exactly two triangles: the surface is open or non-manifold there.
    #[error("edge ({a}, {b}) is used by {count} triangles; a closed surface needs exactly 2")]
    NonManifoldEdge {
        /// First vertex of the edge (the smaller index).
        a: usize,
        /// Second vertex of the edge.
        b: usize,
        /// How many triangles use it.
        count: usize,
    },
    /// Two triangles traverse their shared edge in the same direction: the orientation is not consistent.
    #[error(
        "edge ({a} -> {b}) is traversed twice in the same direction: inconsistent orientation"
    )]
    InconsistentOrientation {
        /// Tail vertex of the doubly traversed directed edge.
        a: usize,
        /// Head vertex.
        b: usize,
    },
    /// The enclosed volume is not positive: the triangles are oriented inward.
    #[error("enclosed volume {volume:.3e} is not positive: triangles are oriented inward")]
    InwardOrientation {
        /// The signed volume from the divergence theorem.
        volume: f64,
    },
    /// A shape parameter is out of its range.
    #[error("{parameter} = {value}: {reason}")]
    InvalidParameter {
        /// Name of the parameter.
        parameter: &'static str,
        /// The value given.
        value: f64,
        /// What is wrong with it.
        reason: &'static str,
    },
}
