//! Membranes at viscosity ratio 1 in the walled periodic channel (docs/design.md "Membranes at
//! viscosity ratio 1"): the velocity of every vertex from the single layers of the membranes' force
//! densities and the wall's response.
//!
//! With µ = 1, surfaces S_m carrying vertex densities f_m and the wall's nodal traction f_W,
//!
//! u(x) = Σ_m S_per[f_m](x) + S_per,W[f_W](x),  W f_W = −Σ_m S_per[f_m] at the wall nodes,
//!
//! so the perturbation vanishes on the wall (the background flow of a scene vanishes there too). Each
//! velocity is two particle-mesh Ewald sums, each over only the sources and targets it needs
//! ([`Spme::apply_between`]: no wall node–wall node pair is summed):
//!
//! 1. the vertex rule A_j f_j of every membrane, evaluated at every vertex and every wall node, plus
//!    the free-space local corrections: a membrane's own near triangles at its vertices
//!    ([`super::single_layer::apply_periodic`]'s rule, each vertex's rules kept between evaluations
//!    until its neighbourhood drifts, [`super::single_layer::OwnRules`]) and the near triangles of each membrane at the
//!    other membranes' vertices and at the wall nodes nearer than [`super::single_layer::LOCAL_RADIUS`]
//!    of its edges ([`super::single_layer::near_correction`], at the image nearest the membrane);
//! 2. the wall solve by FFT ([`WallOperator::solve`]; the uniform normal traction is the null mode);
//! 3. the wall's point forces h² f_W (the sources) evaluated at the vertices (the targets), plus the accurate local integral of
//!    the wall cells under vertices closer than [`super::coupling::LOCAL_HEIGHT`] wall spacings to
//!    the wall ([`super::coupling::local_correction`]).
//!
//! The kernels keep Hasimoto's laterally uniform mode ([`super::coupling::LateralMean::Kept`]): the
//! channel's flow rate is fixed.

#![allow(clippy::needless_range_loop)] // 3-vectors indexed together

use std::sync::{Arc, Mutex};

use super::coupling::local_correction;
use super::single_layer::{near_correction, rows_in_parallel, OwnRules};
use super::wall::WallOperator;
use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::{add, sub, Vec3};
use crate::stokes::spme::{Spme, SpmeParams};
use crate::stokes::{Parallelism, PeriodicBox, StokesError};

/// The walled channel's single-layer evaluator: the wall and one particle-mesh Ewald setup, built
/// once per (box, wall spacing, tolerance, number of surface points) and reused by every step.
pub struct Channel {
    wall: Arc<WallOperator>,
    nodes: Vec<Vec3>,
    spme: Spme,
    /// The membranes' own near rules, by position in the list of meshes, kept between evaluations.
    own: Mutex<Vec<OwnRules>>,
}

impl std::fmt::Debug for Channel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Channel")
            .field("wall", &self.wall)
            .field("spme", &self.spme)
            .finish_non_exhaustive()
    }
}

/// The flow of one evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelFlow {
    /// Perturbation velocity at every vertex, one list per membrane.
    pub velocities: Vec<Vec<Vec3>>,
    /// The wall's nodal traction f_W (force per area on the fluid).
    pub wall_traction: Vec<Vec3>,
}

impl Channel {
    /// Sets up the sums for the box of `wall` with up to `surface_points` membrane vertices, at the
    /// relative velocity `tolerance` of the particle-mesh sum.
    ///
    /// # Errors
    /// A tolerance out of range, or a grid too large.
    pub fn new(
        wall: Arc<WallOperator>,
        tolerance: f64,
        surface_points: usize,
    ) -> Result<Self, StokesError> {
        let bx = *wall.periodic_box();
        let nodes = wall.nodes();
        let params = SpmeParams::balanced(tolerance, &bx, surface_points + nodes.len())?;
        let spme = Spme::new(bx, params)?;
        Ok(Channel {
            wall,
            nodes,
            spme,
            own: Mutex::new(Vec::new()),
        })
    }

    /// The wall.
    pub fn wall(&self) -> &WallOperator {
        &self.wall
    }

    /// The box.
    pub fn periodic_box(&self) -> &PeriodicBox {
        self.wall.periodic_box()
    }

    /// The particle-mesh parameters.
    pub fn spme_params(&self) -> &SpmeParams {
        self.spme.params()
    }

    /// The perturbation velocity at every vertex of `meshes` from the single layers of their vertex
    /// densities (`densities[m][j]`, force per area on the fluid) and the wall's no-slip response.
    ///
    /// # Errors
    /// A non-finite vertex or density, or two points (vertices or wall nodes) that coincide modulo
    /// the box.
    ///
    /// # Panics
    /// If the densities do not match the meshes.
    #[track_caller]
    pub fn single_layer(
        &self,
        meshes: &[&TriMesh],
        densities: &[&[Vec3]],
    ) -> Result<ChannelFlow, StokesError> {
        assert_eq!(meshes.len(), densities.len(), "one density per mesh");
        for (m, f) in meshes.iter().zip(densities) {
            assert_eq!(m.n_vertices(), f.len(), "one density value per vertex");
        }
        let bx = *self.periodic_box();
        let offsets: Vec<usize> = meshes
            .iter()
            .scan(0, |o, m| {
                let start = *o;
                *o += m.n_vertices();
                Some(start)
            })
            .collect();
        let total: usize = meshes.iter().map(|m| m.n_vertices()).sum();
        let mut points: Vec<Vec3> = Vec::with_capacity(total + self.nodes.len());
        let mut forces = vec![[0.0; 3]; total + self.nodes.len()];
        for (m, mesh) in meshes.iter().enumerate() {
            points.extend_from_slice(mesh.vertices());
            for (j, a) in mesh.vertex_areas().into_iter().enumerate() {
                forces[offsets[m] + j] = densities[m][j].map(|c| c * a);
            }
        }
        points.extend_from_slice(&self.nodes);
        let par = Parallelism::Threads(crate::threads());
        // The membranes' vertices are the sources; the wall nodes carry no force in this sum.
        let mut u = vec![[0.0; 3]; points.len()];
        self.spme
            .apply_between(&points, &forces, 0..total, 0..points.len(), par, &mut u)?;
        // Local corrections of each membrane's single layer: at its own vertices, and at every other
        // point taken at its image nearest the membrane.
        let mut rules = self.own.lock().unwrap_or_else(|e| e.into_inner());
        if rules.len() < meshes.len() {
            rules.resize_with(meshes.len(), OwnRules::default);
        }
        for (m, mesh) in meshes.iter().enumerate() {
            // A passive mesh (no density) has no correction to add.
            let own = if densities[m].iter().all(|d| *d == [0.0; 3]) {
                Vec::new()
            } else {
                rules[m].rows(mesh, densities[m])
            };
            for (j, c) in own.into_iter().enumerate() {
                u[offsets[m] + j] = add(u[offsets[m] + j], c);
            }
            let n = mesh.n_vertices() as f64;
            let center = mesh
                .vertices()
                .iter()
                .fold([0.0; 3], |s, x| add(s, x.map(|c| c / n)));
            let others: Vec<usize> = (0..points.len())
                .filter(|&k| k < offsets[m] || k >= offsets[m] + mesh.n_vertices())
                .collect();
            let targets: Vec<Vec3> = others
                .iter()
                .map(|&k| add(center, bx.minimum_image(sub(points[k], center))))
                .collect();
            for (&k, c) in others
                .iter()
                .zip(near_correction(mesh, densities[m], &targets))
            {
                u[k] = add(u[k], c);
            }
        }
        let wall_traction: Vec<Vec3> = self
            .wall
            .solve(&u[total..])
            .into_iter()
            .map(|v| v.map(|c| -c))
            .collect();
        let area = self.wall.spacing().powi(2);
        let mut wall_forces = vec![[0.0; 3]; points.len()];
        for (w, f) in wall_forces[total..].iter_mut().zip(&wall_traction) {
            *w = f.map(|c| c * area);
        }
        // The wall's flow is wanted at the vertices only.
        let mut uw = vec![[0.0; 3]; total];
        self.spme.apply_between(
            &points,
            &wall_forces,
            total..points.len(),
            0..total,
            par,
            &mut uw,
        )?;
        // The wall's local correction under the vertices near it, spread over the cores.
        let wall_local = |k: usize| -> Vec3 {
            let mut v = [0.0; 3];
            for (node, block) in local_correction(&self.wall, points[k]) {
                let f = wall_traction[node];
                for a in 0..3 {
                    v[a] += block[a][0] * f[0] + block[a][1] * f[1] + block[a][2] * f[2];
                }
            }
            v
        };
        let local = rows_in_parallel(total, wall_local);
        let velocities = meshes
            .iter()
            .enumerate()
            .map(|(m, mesh)| {
                (0..mesh.n_vertices())
                    .map(|j| {
                        let k = offsets[m] + j;
                        add(add(u[k], uw[k]), local[k])
                    })
                    .collect()
            })
            .collect();
        Ok(ChannelFlow {
            velocities,
            wall_traction,
        })
    }
}
