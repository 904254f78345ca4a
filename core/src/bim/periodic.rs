//! Any number of rigid bodies, in free space or in a triply periodic box, by the completed double
//! layer (Power & Miranda 1987; seed eq. 8b) with Hasimoto's periodic kernels, µ = 1, in a background
//! flow u∞.
//!
//! In free space the equation is the one of [`super::rigid`] with the other bodies' double layers
//! added (near-singular rules, density subtracted) and u∞ on the right. In a box every kernel is
//! summed over the lattice:
//!
//! (1/8π)∫ T_per·(q − q(x))·n dS + P q = −(1/8π)Σ_b [S_per(x − x_b)·F_b + R_per(x − x_b)·T_b],
//!
//! the singularity subtraction acting only on the free-space part of a body's own surface. The
//! double-layer sum is split three ways:
//! - **near**: each body's own surface, and every image of a body whose bounding box comes within
//!   [`NEAR_GAP`] of the target body's, integrated in free space with the near-singular rules (the
//!   density subtraction is exact there too: ∫ T·n dS = 0 at a point outside a closed surface);
//! - **real-space remainder**: the Hasimoto real-space stresslet over all images within the cutoff,
//!   minus the free-space stresslet of the near images, by the lumped P1 point rule (smooth on the
//!   scale 1/ξ);
//! - **Fourier part**: the wave sum, by the same point rule, applied matrix-free in O(N·waves).
//!
//! The first two and the rigid-mode projection form a dense matrix assembled once; GMRES solves.

#![allow(clippy::needless_range_loop)] // 3-vectors and 3 × 3 blocks, indexed together

use std::f64::consts::PI;

use super::double_layer::{bounding_box, near_row, near_shifts, nearest_point, remainder_row};
pub use super::double_layer::{Body, NEAR_GAP};
use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::{add, dot, sub, Vec3};
use crate::linalg::{gmres, Dense, GmresError};
use crate::stokes::ewald::Singularity;
use crate::stokes::{DirectEwald, Parallelism, StokesError};

/// GMRES relative residual.
const TOLERANCE: f64 = 1e-10;

/// Why a periodic rigid-body problem could not be set up or solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigidError {
    /// The periodic sums rejected a point or a parameter.
    #[error("periodic sum: {0}")]
    Stokes(#[from] StokesError),
    /// GMRES did not converge.
    #[error("solve: {0}")]
    Solve(#[from] GmresError),
    /// The operation is not available for this set-up.
    #[error("{0}")]
    Unsupported(&'static str),
    /// A body's own block could not be factored (a degenerate surface).
    #[error("body {body}: its own block is singular")]
    SingularBlock {
        /// The body.
        body: usize,
    },
    /// The force or torque list does not have one entry per body.
    #[error("{field}: expected {expected} entries (one per body, or per vertex for a density), got {got}")]
    WrongCount {
        /// Which argument.
        field: &'static str,
        /// Bodies (vertices for a density).
        expected: usize,
        /// Entries given.
        got: usize,
    },
}

/// Velocity and angular velocity of every body, the density, and the iterations used. In a box the
/// velocities are relative to the cell mean of the physical flow, the bodies' interiors moving
/// rigidly (the frame of zero volume flux).
#[derive(Debug, Clone)]
pub struct Motion {
    /// Per body (U, Ω).
    pub bodies: Vec<(Vec3, Vec3)>,
    /// Double-layer density at every vertex (bodies in order).
    pub density: Vec<Vec3>,
    /// GMRES iterations.
    pub iterations: usize,
    /// With a wall: the wall's total force on the fluid, h² Σ f (with the bodies' forces it
    /// balances, up to the mean pressure gradient that keeps the cell-mean velocity zero).
    pub wall_force: Option<Vec3>,
}

/// Where the bodies are.
#[derive(Debug, Clone)]
pub enum Domain {
    /// Unbounded fluid at rest at infinity (apart from u∞).
    Free,
    /// A triply periodic box, summed with these Ewald parameters (cell-mean velocity zero).
    Periodic(DirectEwald),
}

/// The assembled operator for a set of rigid bodies.
#[derive(Debug, Clone)]
pub struct RigidSystem {
    bodies: Vec<Body>,
    domain: Domain,
    /// Start of each body's vertices in the global numbering.
    offsets: Vec<usize>,
    points: Vec<Vec3>,
    /// Lumped P1 vector areas m_j = Σ_{t∋j} A_t n_t / 3.
    vector_areas: Vec<Vec3>,
    /// Near field, real-space remainder and rigid projection.
    dense: Dense,
    /// Per body: orthonormal rigid modes and lumped vertex areas.
    modes: Vec<(Vec<Vec<Vec3>>, Vec<f64>)>,
    near_images: usize,
    /// The no-slip wall z = 0 ≡ L_z, when there is one.
    wall: Option<super::coupling::WallCoupling>,
}

impl RigidSystem {
    /// Assembles the dense part: O(N² · (near images + real-space images)) kernel evaluations.
    ///
    /// # Errors
    /// A non-finite vertex.
    pub fn new(bodies: Vec<Body>, domain: Domain) -> Result<Self, RigidError> {
        Self::assemble(bodies, domain, None)
    }

    /// [`RigidSystem::new`] with each body's own near field (its unshifted surface on itself) taken
    /// from `own`, turned to the bodies' rotations, instead of integrated again: the same matrix
    /// to round-off and the choice of subdivisions, at a fraction of the cost for bodies that move
    /// rigidly.
    ///
    /// # Errors
    /// As [`RigidSystem::new`]; `own` for other bodies is [`RigidError::WrongCount`].
    pub fn with_own_blocks(
        bodies: Vec<Body>,
        domain: Domain,
        own: (&OwnBlocks, &[Rotation]),
    ) -> Result<Self, RigidError> {
        Self::assemble(bodies, domain, Some(own))
    }

    fn assemble(
        bodies: Vec<Body>,
        domain: Domain,
        cached: Option<(&OwnBlocks, &[Rotation])>,
    ) -> Result<Self, RigidError> {
        let (offsets, points, vector_areas) = collocation_points(&bodies);
        if let Some((own, rotations)) = cached {
            own.check(&offsets, rotations)?;
        }
        if let Some(index) = points.iter().position(|x| x.iter().any(|c| !c.is_finite())) {
            return Err(StokesError::NonFinite {
                what: "vertex",
                index,
            }
            .into());
        }
        let n = points.len();
        let ewald = match &domain {
            Domain::Free => None,
            Domain::Periodic(e) => Some(e),
        };
        let l = ewald.map_or([f64::INFINITY; 3], |e| e.periodic_box().lengths());
        let boxes: Vec<(Vec3, Vec3)> = bodies.iter().map(|b| bounding_box(&b.mesh)).collect();
        let near = near_image_shifts(&boxes, ewald.is_some(), l);
        let near_images = near.iter().flatten().map(Vec::len).sum();
        let mut dense = Dense::zeros(3 * n, 3 * n);
        let normals: Vec<Vec<Vec3>> = bodies.iter().map(|b| b.mesh.face_normals()).collect();
        let threads = crate::threads().get();
        let chunk = n.div_ceil(threads).max(1);
        {
            let (bodies, offsets, points, vector_areas, near, normals, ewald) = (
                &bodies,
                &offsets,
                &points,
                &vector_areas,
                &near,
                &normals,
                &ewald,
            );
            crate::par::map(
                dense.row_blocks_mut(3 * chunk).collect(),
                |c, rows: &mut [f64]| {
                    for (di, row) in rows.chunks_mut(9 * n).enumerate() {
                        let i = c * chunk + di;
                        let a = offsets.partition_point(|&o| o <= i) - 1;
                        for (b, body) in bodies.iter().enumerate() {
                            for &shift in &near[a][b] {
                                let s = if ewald.is_some() {
                                    [0, 1, 2].map(|d| shift[d] as f64 * l[d])
                                } else {
                                    [0.0; 3]
                                };
                                let own = (a == b && shift == [0, 0, 0]).then_some(i - offsets[a]);
                                if own.is_some() && cached.is_some() {
                                    continue;
                                }
                                near_row(
                                    &body.mesh,
                                    &normals[b],
                                    s,
                                    offsets[b],
                                    points[i],
                                    i,
                                    own,
                                    n,
                                    row,
                                );
                            }
                            let Some(ewald) = ewald else {
                                continue;
                            };
                            remainder_row(
                                ewald,
                                points,
                                vector_areas,
                                offsets[b]..offsets[b + 1],
                                &near[a][b],
                                l,
                                points[i],
                                n,
                                row,
                            );
                        }
                    }
                },
            );
        }
        if let Some((own, rotations)) = cached {
            for (b, (near, r)) in own.near.iter().zip(rotations).enumerate() {
                own_near_turned(near, r, offsets[b], &mut dense);
            }
        }
        let modes = add_rigid_projection(&bodies, &offsets, &mut dense);
        Ok(RigidSystem {
            bodies,
            domain,
            offsets,
            points,
            vector_areas,
            dense,
            modes,
            near_images,
            wall: None,
        })
    }

    /// Bodies in the periodic box whose plane z = 0 ≡ L_z is the no-slip wall `wall` (built for
    /// the same box): the wall's traction is eliminated through its FFT solve, module
    /// [`super::coupling`]. Velocities are in the frame of the wall.
    ///
    /// # Errors
    /// As [`RigidSystem::new`].
    pub fn with_wall(
        bodies: Vec<Body>,
        ewald: DirectEwald,
        wall: std::sync::Arc<super::wall::WallOperator>,
        mean: super::coupling::LateralMean,
    ) -> Result<Self, RigidError> {
        Self::with_wall_and_own(bodies, ewald, wall, mean, None)
    }

    /// [`RigidSystem::with_wall`], each body's own near field taken from `own` when given (as
    /// [`RigidSystem::with_own_blocks`]).
    ///
    /// # Errors
    /// As [`RigidSystem::with_own_blocks`].
    pub fn with_wall_and_own(
        bodies: Vec<Body>,
        ewald: DirectEwald,
        wall: std::sync::Arc<super::wall::WallOperator>,
        mean: super::coupling::LateralMean,
        own: Option<(&OwnBlocks, &[Rotation])>,
    ) -> Result<Self, RigidError> {
        let mut sys = Self::assemble(bodies, Domain::Periodic(ewald), own)?;
        let Domain::Periodic(ewald) = &sys.domain else {
            unreachable!("constructed periodic above")
        };
        let coupling = super::coupling::WallCoupling::new(
            wall,
            ewald,
            &sys.bodies,
            &sys.offsets,
            &sys.points,
            &sys.vector_areas,
            mean,
        );
        if mean == super::coupling::LateralMean::Excluded {
            // The stresslet's laterally uniform in-plane part between body vertices (the wall's
            // share of it is a uniform velocity on the wall, which the pinned mean discards).
            let [lx, ly, lz] = ewald.periodic_box().lengths();
            let a = lx * ly;
            let n = sys.points.len();
            for i in 0..n {
                for j in 0..n {
                    let k =
                        super::coupling::mean_green_slope(sys.points[i][2] - sys.points[j][2], lz)
                            / a;
                    let m = sys.vector_areas[j];
                    // u_c(i) −= (1/A)K′·(s_zc + s_cz)/… with s = −q_j ⊗ m_j, the 8π cancelled.
                    for c in 0..2 {
                        sys.dense[(3 * i + c, 3 * j + 2)] += k * m[c];
                        sys.dense[(3 * i + c, 3 * j + c)] += k * m[2];
                    }
                }
            }
        }
        sys.wall = Some(coupling);
        Ok(sys)
    }

    /// The wall coupling, when there is a wall.
    pub fn wall(&self) -> Option<&super::coupling::WallCoupling> {
        self.wall.as_ref()
    }

    /// Number of vertex unknowns (3 each).
    pub fn n_vertices(&self) -> usize {
        self.points.len()
    }

    /// Number of (target body, source body, image) triples integrated as near.
    pub fn near_images(&self) -> usize {
        self.near_images
    }

    /// The bodies.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// y = A q, the full operator (dense part plus the Fourier part of the double layer).
    fn apply(&self, q: &[f64], y: &mut [f64]) -> Result<(), StokesError> {
        y.iter_mut().for_each(|v| *v = 0.0);
        self.dense.mul_add(q, y);
        let Domain::Periodic(ewald) = &self.domain else {
            return Ok(());
        };
        let strengths = self.stresslets(q);
        let mut u = vec![[0.0; 3]; self.points.len()];
        ewald.fourier_part(
            &self.points,
            &strengths,
            &self.points,
            Parallelism::Threads(crate::threads()),
            &mut u,
        )?;
        for (j, uj) in u.iter().enumerate() {
            for d in 0..3 {
                y[3 * j + d] += uj[d];
            }
        }
        if let Some(w) = &self.wall {
            // f = −W⁻¹ D[q] on the wall, then its single layer on the bodies.
            let f = self.wall_traction(ewald, w, q, &strengths)?;
            self.add_wall_single_layer(ewald, w, &f, y)?;
        }
        Ok(())
    }

    /// The stresslet strengths of the double layer of q at the vertices: D[q] = (1/8π)∫ T(y − x)·q·n
    /// dS = −(1/8π)∫ T(x − y):(q ⊗ n) dS, so s_j = −q_j ⊗ m_j.
    fn stresslets(&self, q: &[f64]) -> Vec<Singularity> {
        self.vector_areas
            .iter()
            .enumerate()
            .map(|(j, m)| Singularity {
                stresslet: std::array::from_fn(|r| std::array::from_fn(|c| -q[3 * j + r] * m[c])),
                ..Default::default()
            })
            .collect()
    }

    /// The wall traction −W⁻¹ D[q] that cancels the bodies' double layer on the wall.
    fn wall_traction(
        &self,
        ewald: &DirectEwald,
        w: &super::coupling::WallCoupling,
        q: &[f64],
        strengths: &[Singularity],
    ) -> Result<Vec<Vec3>, StokesError> {
        let mut g = ewald.fourier_part_on_plane(
            &self.points,
            strengths,
            w.wall().plane(),
            Parallelism::Threads(crate::threads()),
        )?;
        w.add_double_layer(q, &mut g);
        Ok(w.traction_for(&g))
    }

    /// y += S_W[f] at the body vertices (dense part and wave sum).
    fn add_wall_single_layer(
        &self,
        ewald: &DirectEwald,
        w: &super::coupling::WallCoupling,
        f: &[Vec3],
        y: &mut [f64],
    ) -> Result<(), StokesError> {
        let forces = w.add_single_layer(f, y);
        let mut u = vec![[0.0; 3]; self.points.len()];
        w.fourier_single_layer(ewald, &forces, &self.points, &mut u)?;
        for (j, uj) in u.iter().enumerate() {
            for d in 0..3 {
                y[3 * j + d] += uj[d];
            }
        }
        Ok(())
    }

    /// The mobility problem: every body's (U, Ω) under the given forces and torques (about each
    /// body's center) in the background flow `background` (u∞ at a point; in a box the perturbation
    /// has zero cell mean, the representation's interiors included).
    ///
    /// # Errors
    /// Wrong counts, a periodic sum that fails, or GMRES that does not converge.
    pub fn mobility(
        &self,
        forces: &[Vec3],
        torques: &[Vec3],
        background: &dyn Fn(Vec3) -> Vec3,
    ) -> Result<Motion, RigidError> {
        self.mobility_from(forces, torques, background, None, TOLERANCE)
    }

    /// [`RigidSystem::mobility`] solved to the relative residual `tolerance` (of the whole right-hand
    /// side), starting from `guess`, a density of a nearby configuration (a time step's previous
    /// solve), when given: GMRES then solves only for the correction.
    ///
    /// # Errors
    /// As [`RigidSystem::mobility`]; a guess of the wrong length is [`RigidError::WrongCount`].
    pub fn mobility_from(
        &self,
        forces: &[Vec3],
        torques: &[Vec3],
        background: &dyn Fn(Vec3) -> Vec3,
        guess: Option<&[Vec3]>,
        tolerance: f64,
    ) -> Result<Motion, RigidError> {
        let incident: Vec<Vec3> = self.points.iter().map(|x| background(*x)).collect();
        self.mobility_in(forces, torques, &incident, guess, tolerance)
    }

    /// [`RigidSystem::mobility_from`] with the incident flow given at every vertex (bodies in order)
    /// instead of as a function: u∞ plus the flow of other sources that the solve does not see (a
    /// membrane's single layer with its wall response), which must itself vanish on the wall.
    ///
    /// # Errors
    /// As [`RigidSystem::mobility_from`]; an incident list of the wrong length is
    /// [`RigidError::WrongCount`].
    pub fn mobility_in(
        &self,
        forces: &[Vec3],
        torques: &[Vec3],
        incident: &[Vec3],
        guess: Option<&[Vec3]>,
        tolerance: f64,
    ) -> Result<Motion, RigidError> {
        self.mobility_preconditioned(forces, torques, incident, guess, tolerance, None)
    }

    /// [`RigidSystem::mobility_in`] with GMRES right-preconditioned by `own`, the bodies' own
    /// blocks, at the rotations of the bodies from the references `own` was built for: the same
    /// residual is reached (right preconditioning leaves it the true residual) in fewer iterations.
    ///
    /// # Errors
    /// As [`RigidSystem::mobility_in`]; `own` for another number of bodies or vertices is
    /// [`RigidError::WrongCount`].
    pub fn mobility_preconditioned(
        &self,
        forces: &[Vec3],
        torques: &[Vec3],
        incident: &[Vec3],
        guess: Option<&[Vec3]>,
        tolerance: f64,
        own: Option<(&OwnBlocks, &[Rotation])>,
    ) -> Result<Motion, RigidError> {
        if let Some((blocks, rotations)) = own {
            blocks.check(&self.offsets, rotations)?;
        }
        let n = self.points.len();
        let m = self.bodies.len();
        for (field, got, expected) in [
            ("incident", incident.len(), n),
            ("guess", guess.map_or(n, <[Vec3]>::len), n),
            ("forces", forces.len(), m),
            ("torques", torques.len(), m),
        ] {
            if got != expected {
                return Err(RigidError::WrongCount {
                    field,
                    expected,
                    got,
                });
            }
        }
        let (centers, strengths) = self.loads(forces, torques);
        let u = self.completion_on_surfaces(&centers, &strengths)?;
        // u = u∞ + D[q] + completion on the surface, = −P q: so A q = −completion − u∞.
        let mut rhs: Vec<f64> = u
            .iter()
            .zip(incident)
            .flat_map(|(v, b)| [0, 1, 2].map(|d| -v[d] - b[d]))
            .collect();
        let mut wall_force = None;
        let mut f0 = Vec::new();
        if let (Some(w), Domain::Periodic(ewald)) = (&self.wall, &self.domain) {
            // The completion's own wall traction f0 = −W⁻¹ C, whose single layer moves to the right.
            f0 = completion_traction(ewald, w, &centers, &strengths)?;
            let mut s0 = vec![0.0; rhs.len()];
            self.add_wall_single_layer(ewald, w, &f0, &mut s0)?;
            for (r, s) in rhs.iter_mut().zip(&s0) {
                *r -= s;
            }
        }
        let failure = std::cell::Cell::new(None);
        let apply = |x: &[f64], out: &mut [f64]| {
            if let Err(e) = self.apply(x, out) {
                failure.set(Some(e));
                out.iter_mut().for_each(|o| *o = 0.0);
            }
        };
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let q0: Vec<f64> = guess.map_or_else(Vec::new, |g| g.iter().flatten().copied().collect());
        let mut residual = rhs.clone();
        if !q0.is_empty() {
            let mut a0 = vec![0.0; rhs.len()];
            apply(&q0, &mut a0);
            residual.iter_mut().zip(&a0).for_each(|(r, a)| *r -= a);
        }
        let (r_norm, b_norm) = (norm(&residual), norm(&rhs));
        let solved = if q0.is_empty() || r_norm > tolerance * b_norm {
            let relative = if q0.is_empty() {
                tolerance
            } else {
                tolerance * b_norm / r_norm
            };
            match own {
                None => gmres(apply, &residual, relative, 80, 2000),
                Some((blocks, rotations)) => {
                    // A M⁻¹ y = r, then the correction M⁻¹ y.
                    let mut z = vec![0.0; rhs.len()];
                    let preconditioned = |y: &[f64], out: &mut [f64]| {
                        let mut z = vec![0.0; y.len()];
                        blocks.apply(rotations, y, &mut z);
                        apply(&z, out);
                    };
                    gmres(preconditioned, &residual, relative, 80, 2000).map(|(y, it)| {
                        blocks.apply(rotations, &y, &mut z);
                        (z, it)
                    })
                }
            }
        } else {
            Ok((vec![0.0; rhs.len()], 0))
        };
        if let Some(e) = failure.take() {
            return Err(e.into());
        }
        let (mut q, iterations) = solved?;
        if !q0.is_empty() {
            q.iter_mut().zip(&q0).for_each(|(x, x0)| *x += x0);
        }
        let density: Vec<Vec3> = q.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        if let (Some(w), Domain::Periodic(ewald)) = (&self.wall, &self.domain) {
            // The wall's total force on the fluid, h² Σ f, from f = f0 − W⁻¹ D[q].
            let fq = self.wall_traction(ewald, w, &q, &self.stresslets(&q))?;
            let area = w.wall().spacing().powi(2);
            let mut total = [0.0; 3];
            for (a, b) in fq.iter().zip(&f0) {
                for d in 0..3 {
                    total[d] += area * (a[d] + b[d]);
                }
            }
            wall_force = Some(total);
        }
        let motions = self.rigid_motions(&density);
        Ok(Motion {
            bodies: motions,
            density,
            iterations,
            wall_force,
        })
    }

    /// The completion flow of the bodies' forces and torques (point singularities at their centers)
    /// at every surface point: summed over the lattice in a box, less the lateral mean's part with a
    /// wall that excludes it.
    fn completion_on_surfaces(
        &self,
        centers: &[Vec3],
        strengths: &[Singularity],
    ) -> Result<Vec<Vec3>, RigidError> {
        let mut u = vec![[0.0; 3]; self.points.len()];
        match &self.domain {
            Domain::Periodic(ewald) => ewald.evaluate_singularities(
                centers,
                strengths,
                &self.points,
                Parallelism::Threads(crate::threads()),
                &mut u,
            )?,
            Domain::Free => {
                for (x, ux) in self.points.iter().zip(u.iter_mut()) {
                    for (c, st) in centers.iter().zip(strengths) {
                        let v = super::rigid::completion(sub(*x, *c), st.force, st.torque);
                        for d in 0..3 {
                            ux[d] += v[d];
                        }
                    }
                }
            }
        }
        if let (Some(w), Domain::Periodic(ewald)) = (&self.wall, &self.domain) {
            if w.lateral_mean() == super::coupling::LateralMean::Excluded {
                let [lx, ly, lz] = ewald.periodic_box().lengths();
                let a = lx * ly;
                for (x, ux) in self.points.iter().zip(u.iter_mut()) {
                    for (c, st) in centers.iter().zip(strengths) {
                        let dz = x[2] - c[2];
                        let k = super::coupling::mean_green(dz, lz) / a;
                        let kp = super::coupling::mean_green_slope(dz, lz) / (2.0 * a);
                        // (8π/A)K F_∥ and (4π/A)K′ ẑ × T, over 8π.
                        ux[0] -= k * st.force[0] - kp * st.torque[1];
                        ux[1] -= k * st.force[1] + kp * st.torque[0];
                    }
                }
            }
        }
        Ok(u)
    }

    /// Each body's (U, Ω) from the density: the rigid-mode projections fitted to a rigid motion; in
    /// a box without a wall, relative to the cell mean of the physical flow.
    fn rigid_motions(&self, density: &[Vec3]) -> Vec<(Vec3, Vec3)> {
        let mut motions = Vec::with_capacity(self.bodies.len());
        for (b, body) in self.bodies.iter().enumerate() {
            let o = self.offsets[b];
            let (modes, areas) = &self.modes[b];
            let nb = body.mesh.n_vertices();
            let mut v = vec![[0.0; 3]; nb];
            for m in modes {
                let c: f64 = (0..nb).map(|k| areas[k] * dot(m[k], density[o + k])).sum();
                for k in 0..nb {
                    for d in 0..3 {
                        v[k][d] -= c * m[k][d];
                    }
                }
            }
            motions.push(super::rigid::rigid_fit(
                body.mesh.vertices(),
                areas,
                body.center,
                &v,
            ));
        }
        if let (Domain::Periodic(ewald), None) = (&self.domain, &self.wall) {
            // The representation has zero cell mean with its own interior fields; report velocities
            // relative to the cell mean of the physical field, whose interiors move rigidly (the
            // frame of zero volume flux, in which Hasimoto's and Zick & Homsy's K are defined).
            let mut mean = [0.0; 3];
            for (b, body) in self.bodies.iter().enumerate() {
                let q = self.interior_moment(b, density);
                let vb = body.mesh.volume();
                for d in 0..3 {
                    mean[d] += vb * q[d];
                }
            }
            let v = ewald.periodic_box().volume();
            for m in motions.iter_mut() {
                for d in 0..3 {
                    m.0[d] -= mean[d] / v;
                }
            }
        }
        motions
    }

    /// The bodies' centers and their forces and torques as point singularities there.
    fn loads(&self, forces: &[Vec3], torques: &[Vec3]) -> (Vec<Vec3>, Vec<Singularity>) {
        let centers = self.bodies.iter().map(|b| b.center).collect();
        let strengths = forces
            .iter()
            .zip(torques)
            .map(|(f, t)| Singularity {
                force: *f,
                torque: *t,
                ..Default::default()
            })
            .collect();
        (centers, strengths)
    }

    /// The velocity the bodies induce at the points `targets` off their surfaces, in the frame of
    /// [`RigidSystem::mobility`]: the double layer of `density` (a solve's [`Motion::density`]), the
    /// completion of `forces` and `torques` (about each body's center, as given to the solve), and
    /// with a wall the wall's response to both, f = −W⁻¹(D[q] + C) on its nodes, whose single layer
    /// is the point rule with the accurate local integral under targets near the wall. The
    /// background flow is not included. Double-layer integrals over bodies near a target use the
    /// near-singular rules with the density subtracted at the body's vertex nearest the target
    /// (exact off the surface, where ∫ T·n dS = 0).
    ///
    /// # Errors
    /// Wrong counts, a periodic sum that rejects a target, or a wall whose lateral mean is
    /// [`super::coupling::LateralMean::Excluded`] (not available).
    pub fn velocity_at(
        &self,
        density: &[Vec3],
        forces: &[Vec3],
        torques: &[Vec3],
        targets: &[Vec3],
    ) -> Result<Vec<Vec3>, RigidError> {
        let n = self.points.len();
        for (field, got, expected) in [
            ("forces", forces.len(), self.bodies.len()),
            ("torques", torques.len(), self.bodies.len()),
            ("density", density.len(), n),
        ] {
            if got != expected {
                return Err(RigidError::WrongCount {
                    field,
                    expected,
                    got,
                });
            }
        }
        if self
            .wall
            .as_ref()
            .is_some_and(|w| w.lateral_mean() == super::coupling::LateralMean::Excluded)
        {
            return Err(RigidError::Unsupported(
                "velocity_at: a wall with the lateral mean excluded",
            ));
        }
        let q: Vec<f64> = density.iter().flatten().copied().collect();
        let ewald = match &self.domain {
            Domain::Free => None,
            Domain::Periodic(e) => Some(e),
        };
        let boxes: Vec<(Vec3, Vec3)> = self.bodies.iter().map(|b| bounding_box(&b.mesh)).collect();
        let normals: Vec<Vec<Vec3>> = self.bodies.iter().map(|b| b.mesh.face_normals()).collect();
        let mut u = super::single_layer::rows_in_parallel(targets.len(), |t| {
            self.double_layer_at(targets[t], &q, &boxes, &normals)
        });
        let (centers, strengths) = self.loads(forces, torques);
        let Some(ewald) = ewald else {
            for (y, uy) in targets.iter().zip(u.iter_mut()) {
                for (c, st) in centers.iter().zip(&strengths) {
                    *uy = add(
                        *uy,
                        super::rigid::completion(sub(*y, *c), st.force, st.torque),
                    );
                }
            }
            return Ok(u);
        };
        let stresslets = self.stresslets(&q);
        // Both sums overwrite their output.
        let mut far = vec![[0.0; 3]; targets.len()];
        let mut completion = vec![[0.0; 3]; targets.len()];
        ewald.fourier_part(
            &self.points,
            &stresslets,
            targets,
            Parallelism::Threads(crate::threads()),
            &mut far,
        )?;
        ewald.evaluate_singularities(
            &centers,
            &strengths,
            targets,
            Parallelism::Threads(crate::threads()),
            &mut completion,
        )?;
        for ((a, b), c) in u.iter_mut().zip(&far).zip(&completion) {
            *a = add(*a, add(*b, *c));
        }
        if let Some(w) = &self.wall {
            let f0 = completion_traction(ewald, w, &centers, &strengths)?;
            let fq = self.wall_traction(ewald, w, &q, &stresslets)?;
            let f: Vec<Vec3> = f0.iter().zip(&fq).map(|(a, b)| add(*a, *b)).collect();
            let uw = w.single_layer_at(ewald, &f, targets)?;
            for (a, b) in u.iter_mut().zip(&uw) {
                *a = add(*a, *b);
            }
        }
        Ok(u)
    }

    /// The dense part of [`RigidSystem::velocity_at`] at one target `y`: the near images' double
    /// layers by the near-singular rules (density subtracted at the nearest vertex) and the
    /// real-space remainder, applied to the density `q` (the bodies' `boxes` and face `normals`
    /// given).
    fn double_layer_at(
        &self,
        y: Vec3,
        q: &[f64],
        boxes: &[(Vec3, Vec3)],
        normals: &[Vec<Vec3>],
    ) -> Vec3 {
        let n = self.points.len();
        let ewald = match &self.domain {
            Domain::Free => None,
            Domain::Periodic(e) => Some(e),
        };
        let l = ewald.map_or([f64::INFINITY; 3], |e| e.periodic_box().lengths());
        let mut row = vec![0.0; 9 * n];
        for (b, body) in self.bodies.iter().enumerate() {
            let shifts = if ewald.is_some() {
                near_shifts((y, y), boxes[b], l)
            } else {
                vec![[0, 0, 0]]
            };
            let own = &self.points[self.offsets[b]..self.offsets[b + 1]];
            for shift in &shifts {
                let s = if ewald.is_some() {
                    [0, 1, 2].map(|d| shift[d] as f64 * l[d])
                } else {
                    [0.0; 3]
                };
                let k = nearest_point(own, sub(y, s));
                near_row(
                    &body.mesh,
                    &normals[b],
                    s,
                    self.offsets[b],
                    y,
                    self.offsets[b] + k,
                    None,
                    n,
                    &mut row,
                );
            }
            if let Some(ewald) = ewald {
                remainder_row(
                    ewald,
                    &self.points,
                    &self.vector_areas,
                    self.offsets[b]..self.offsets[b + 1],
                    &shifts,
                    l,
                    y,
                    n,
                    &mut row,
                );
            }
        }
        [0, 1, 2].map(|r| {
            row[r * 3 * n..(r + 1) * 3 * n]
                .iter()
                .zip(q)
                .map(|(a, b)| a * b)
                .sum()
        })
    }

    /// (1/V_b)∫ x (q·n) dS over body `b`'s surface, by the lumped P1 rule: the mean over the
    /// body's interior of the representation differs from that of the rigid motion by this, since
    /// ∫_V u dV = ∫ x (u·n) dS for a solenoidal u and the two differ by q on the surface.
    fn interior_moment(&self, b: usize, density: &[Vec3]) -> Vec3 {
        let body = &self.bodies[b];
        let o = self.offsets[b];
        let mut s = [0.0; 3];
        // Lumped P1 rule, exact for a rigid density on the flat mesh: Σ x_j (U·m_j) = V_mesh U.
        // Relative to the centre: ∫ q·n dS = 0 (measured: 1e-16), so the origin does not matter.
        for k in 0..body.mesh.n_vertices() {
            let qn = dot(density[o + k], self.vector_areas[o + k]);
            let x = sub(self.points[o + k], body.center);
            for d in 0..3 {
                s[d] += x[d] * qn;
            }
        }
        let v = body.mesh.volume();
        s.map(|c| c / v)
    }
}

/// The wall traction −W⁻¹ C that cancels the completion flow C of the point loads `strengths` at
/// `centers` on the wall.
fn completion_traction(
    ewald: &DirectEwald,
    w: &super::coupling::WallCoupling,
    centers: &[Vec3],
    strengths: &[Singularity],
) -> Result<Vec<Vec3>, StokesError> {
    let mut cw = vec![[0.0; 3]; w.nodes().len()];
    ewald.evaluate_singularities(
        centers,
        strengths,
        w.nodes(),
        Parallelism::Threads(crate::threads()),
        &mut cw,
    )?;
    Ok(w.traction_for(&cw))
}

/// A 3 × 3 rotation, row-major.
pub type Rotation = [[f64; 3]; 3];

/// Each body's own block of the mobility operator, factored once in the body's frame: the
/// free-space completed double layer of its surface alone (its own near field, density subtracted,
/// and its rigid-mode projection), the part of the operator that sets its conditioning. The block of
/// a surface turned by R is R B Rᵀ between every pair of its vertices (the double layer's kernel and
/// the rigid modes turn with the surface), so one factorization serves every pose: M⁻¹ v turns each
/// vertex's vector into the body's frame, solves, and turns the result back. As a right
/// preconditioner for [`RigidSystem::mobility_preconditioned`] it leaves the other bodies, the
/// periodic images and the wall to GMRES (measured in docs/benchmarks.md).
#[derive(Debug, Clone)]
pub struct OwnBlocks {
    factors: Vec<crate::linalg::Lu>,
    /// Each body's own near field alone (without the rigid-mode projection), in its frame.
    near: Vec<Dense>,
    vertices: Vec<usize>,
}

/// Adds R B Rᵀ, for every pair of a body's vertices, into the rows and columns of the body's
/// vertices (from `offset`) of `dense`: the own near field `near` of the body turned by `r`.
fn own_near_turned(near: &Dense, r: &Rotation, offset: usize, dense: &mut Dense) {
    let nb = near.rows() / 3;
    for i in 0..nb {
        for k in 0..nb {
            let b: [[f64; 3]; 3] =
                std::array::from_fn(|p| std::array::from_fn(|q| near[(3 * i + p, 3 * k + q)]));
            // R B, then (R B) Rᵀ.
            let rb: [[f64; 3]; 3] = std::array::from_fn(|p| {
                std::array::from_fn(|u| r[p][0] * b[0][u] + r[p][1] * b[1][u] + r[p][2] * b[2][u])
            });
            for p in 0..3 {
                for q in 0..3 {
                    dense[(3 * (offset + i) + p, 3 * (offset + k) + q)] +=
                        rb[p][0] * r[q][0] + rb[p][1] * r[q][1] + rb[p][2] * r[q][2];
                }
            }
        }
    }
}

impl OwnBlocks {
    /// Factors the own block of each body of `references`, each surface in its reference frame
    /// (centred on its centroid, the point its rotation turns about).
    ///
    /// # Errors
    /// A non-finite vertex; a block that cannot be factored ([`RigidError::SingularBlock`]).
    pub fn new(references: &[TriMesh]) -> Result<Self, RigidError> {
        let mut factors = Vec::with_capacity(references.len());
        let mut near = Vec::with_capacity(references.len());
        for (body, mesh) in references.iter().enumerate() {
            let alone = RigidSystem::new(
                vec![Body {
                    mesh: mesh.clone(),
                    center: mesh.centroid(),
                }],
                Domain::Free,
            )?;
            // In free space a lone body's matrix is its own near field plus the projection.
            let mut own = alone.dense.clone();
            let (modes, areas) = &alone.modes[0];
            let nb = mesh.n_vertices();
            for mode in modes {
                for i in 0..nb {
                    for k in 0..nb {
                        for r in 0..3 {
                            for c in 0..3 {
                                own[(3 * i + r, 3 * k + c)] -= mode[i][r] * mode[k][c] * areas[k];
                            }
                        }
                    }
                }
            }
            near.push(own);
            factors.push(alone.dense.lu().ok_or(RigidError::SingularBlock { body })?);
        }
        Ok(OwnBlocks {
            factors,
            near,
            vertices: references.iter().map(TriMesh::n_vertices).collect(),
        })
    }

    /// Whether these blocks fit bodies starting at `offsets` turned by `rotations`.
    fn check(&self, offsets: &[usize], rotations: &[Rotation]) -> Result<(), RigidError> {
        let sizes: Vec<usize> = offsets.windows(2).map(|w| w[1] - w[0]).collect();
        if sizes != self.vertices {
            return Err(RigidError::WrongCount {
                field: "own blocks",
                expected: sizes.len(),
                got: self.vertices.len(),
            });
        }
        if rotations.len() != self.vertices.len() {
            return Err(RigidError::WrongCount {
                field: "rotations",
                expected: self.vertices.len(),
                got: rotations.len(),
            });
        }
        Ok(())
    }

    /// out = M⁻¹ v, the bodies turned by `rotations` from their references (bodies in order, three
    /// components per vertex).
    fn apply(&self, rotations: &[Rotation], v: &[f64], out: &mut [f64]) {
        let mut start = 0;
        for ((lu, &n), r) in self.factors.iter().zip(&self.vertices).zip(rotations) {
            let block = &v[3 * start..3 * (start + n)];
            // Rᵀ v per vertex.
            let turned: Vec<f64> = block
                .chunks(3)
                .flat_map(|c| [0, 1, 2].map(|i| r[0][i] * c[0] + r[1][i] * c[1] + r[2][i] * c[2]))
                .collect();
            let x = lu.solve(&turned);
            for (o, c) in out[3 * start..3 * (start + n)]
                .chunks_mut(3)
                .zip(x.chunks(3))
            {
                for i in 0..3 {
                    o[i] = r[i][0] * c[0] + r[i][1] * c[1] + r[i][2] * c[2];
                }
            }
            start += n;
        }
    }
}

/// Every body's vertices in one numbering: where each body's start (and, last, their count), the
/// points, and the lumped P1 vector areas m_j = Σ_{t∋j} A_t n_t / 3.
fn collocation_points(bodies: &[Body]) -> (Vec<usize>, Vec<Vec3>, Vec<Vec3>) {
    let mut offsets = Vec::with_capacity(bodies.len() + 1);
    let mut points = Vec::new();
    let mut vector_areas = Vec::new();
    for b in bodies {
        offsets.push(points.len());
        points.extend_from_slice(b.mesh.vertices());
        let mut m = vec![[0.0; 3]; b.mesh.n_vertices()];
        for (t, tri) in b.mesh.triangles().iter().enumerate() {
            let av = b.mesh.face_area_vector(t);
            for &v in tri {
                for d in 0..3 {
                    // The area vector is twice the area times the normal.
                    m[v][d] += av[d] / 6.0;
                }
            }
        }
        vector_areas.extend(m);
    }
    offsets.push(points.len());
    (offsets, points, vector_areas)
}

/// Near image shifts per (target body, source body) from the bodies' bounding boxes; in free space
/// (`periodic` false) every body, unshifted.
fn near_image_shifts(boxes: &[(Vec3, Vec3)], periodic: bool, l: Vec3) -> Vec<Vec<Vec<[i64; 3]>>> {
    boxes
        .iter()
        .map(|ta| {
            boxes
                .iter()
                .map(|sb| {
                    if periodic {
                        near_shifts(*ta, *sb, l)
                    } else {
                        vec![[0, 0, 0]]
                    }
                })
                .collect()
        })
        .collect()
}

/// Adds each body's rigid-mode projection Σ_modes φ φᵀ (area-weighted) to its diagonal block of
/// `dense`, and returns the modes and lumped areas per body.
#[allow(clippy::type_complexity)]
fn add_rigid_projection(
    bodies: &[Body],
    offsets: &[usize],
    dense: &mut Dense,
) -> Vec<(Vec<Vec<Vec3>>, Vec<f64>)> {
    let mut modes = Vec::with_capacity(bodies.len());
    for (b, body) in bodies.iter().enumerate() {
        let (m, areas) = super::rigid::rigid_modes(&body.mesh, body.center);
        let o = offsets[b];
        let nb = body.mesh.n_vertices();
        for mode in &m {
            for i in 0..nb {
                for k in 0..nb {
                    for r in 0..3 {
                        for c in 0..3 {
                            dense[(3 * (o + i) + r, 3 * (o + k) + c)] +=
                                mode[i][r] * mode[k][c] * areas[k];
                        }
                    }
                }
            }
        }
        modes.push((m, areas));
    }
    modes
}

/// The drag coefficient K = F/(6π a U_s) of a simple cubic array of unit spheres at volume fraction
/// `phi` (cubic box of side (4π/3φ)^{1/3}), one sphere of icosphere `level` per cell, with the
/// velocity U_s of the spheres relative to the mean velocity of the whole cell with the spheres'
/// interiors moving rigidly (Hasimoto 1959; Sangani & Acrivos 1982; Zick & Homsy 1982, where U_s is
/// the superficial velocity through a fixed array). Returns K and the GMRES iterations.
///
/// [`RigidSystem::mobility`] reports velocities in that frame. (The double-layer representation's own
/// frame, whose cell mean counts its interior field, means nothing physical: at φ = 0.125 it would
/// give K = 8.49, at φ = 0.45 a negative K.)
///
/// # Errors
/// `phi` outside (0, π/6), a mesh error, or a failed solve.
pub fn cubic_array_drag(phi: f64, level: u32, tolerance: f64) -> Result<(f64, usize), String> {
    if !(phi > 0.0 && phi < PI / 6.0) {
        return Err(format!("phi: must lie in (0, π/6), got {phi}"));
    }
    let side = (4.0 * PI / (3.0 * phi)).cbrt();
    let c = [0.5 * side; 3];
    let mesh = crate::geometry::shapes::sphere(level, 1.0)
        .map_err(|e| e.to_string())?
        .translated(c);
    let bx = crate::stokes::PeriodicBox::new([side; 3]).map_err(|e| e.to_string())?;
    let params = crate::stokes::EwaldParams::from_tolerance(tolerance, XI_POINT_RULE)
        .map_err(|e| e.to_string())?;
    let ewald = DirectEwald::new(bx, params).map_err(|e| e.to_string())?;
    let op = RigidSystem::new(vec![Body { mesh, center: c }], Domain::Periodic(ewald))
        .map_err(|e| e.to_string())?;
    let motion = op
        .mobility(&[[1.0, 0.0, 0.0]], &[[0.0; 3]], &|_| [0.0; 3])
        .map_err(|e| e.to_string())?;
    Ok((1.0 / (6.0 * PI * motion.bodies[0].0[0]), motion.iterations))
}

/// The splitting parameter ξ (1/a) for operators whose smooth remainder is integrated by the point
/// rule: the remainder varies on the scale 1/ξ, so ξ·h ≪ 1 for edges h ≈ 0.15 a (level 3).
pub const XI_POINT_RULE: f64 = 0.8;

/// The smallest splitting parameter [`xi_for_box`] gives (1/a).
pub const XI_WIDE_FLOOR: f64 = 0.3;

/// The bodies' splitting parameter for a box of volume `volume` (a³): [`XI_POINT_RULE`] up to the
/// volume of a 16³ box, then falling as V^{−1/3}, which holds the number of wave vectors (∝ V ξ³)
/// at that box's, down to [`XI_WIDE_FLOOR`], below which the dense real-space operators between
/// the bodies and the wall nodes within r_c (∝ ξ⁻² nodes) outgrow what the wave sums save. A
/// smaller ξ only integrates more of the smooth remainder by the point rule, which suits it
/// better: a sphere's drag in a 32 × 32 × 10 channel is the same to 1e-6 at ξ = 0.8, 0.4, 0.3 and
/// 0.2, and 3.4 times faster at 0.4.
pub fn xi_for_box(volume: f64) -> f64 {
    let shrink = (4096.0 / volume).cbrt();
    (XI_POINT_RULE * shrink.min(1.0)).max(XI_WIDE_FLOOR)
}

#[cfg(test)]
mod own_block_tests {
    use super::*;
    use crate::geometry::shapes::platelet;

    /// The rotation by `angle` about the unit vector `k` (Rodrigues).
    fn turn(k: Vec3, angle: f64) -> Rotation {
        let (s, c) = angle.sin_cos();
        let cross = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
        std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                let id = if i == j { c } else { 0.0 };
                id + s * cross[i][j] + (1.0 - c) * k[i] * k[j]
            })
        })
    }

    fn posed(reference: &TriMesh, r: &Rotation, c: Vec3) -> TriMesh {
        let x = reference
            .vertices()
            .iter()
            .map(|v| add(c, [0, 1, 2].map(|i| dot(r[i], *v))))
            .collect();
        reference.moved(x).unwrap()
    }

    /// One factorization in the body's frame inverts the own block of the body at any pose: for
    /// a platelet turned 0.9 rad about an oblique axis and moved, M⁻¹ (B v) returns v to round-off,
    /// B assembled afresh at that pose, and the own near field turned from the reference is that B
    /// to round-off. And as the right preconditioner of a free-space pair in
    /// shear (two platelets 0.67 a apart), GMRES reaches the same motion in an eighth of the iterations
    /// (59 plain, 7 preconditioned).
    #[test]
    fn own_blocks_invert_the_turned_block_and_cut_the_iterations() {
        let reference = platelet(2).unwrap();
        let own = OwnBlocks::new(std::slice::from_ref(&reference)).unwrap();
        let n = norm3([1.0, 2.0, 3.0]);
        let r = turn([1.0 / n, 2.0 / n, 3.0 / n], 0.9);
        let c = [0.3, -1.2, 2.5];
        let body = posed(&reference, &r, c);
        let alone = RigidSystem::new(
            vec![Body {
                center: body.centroid(),
                mesh: body,
            }],
            Domain::Free,
        )
        .unwrap();
        let m = 3 * reference.n_vertices();
        let v: Vec<f64> = (0..m)
            .map(|k| ((k * 7919) % 101) as f64 / 50.0 - 1.0)
            .collect();
        let mut bv = vec![0.0; m];
        alone.dense.mul_add(&v, &mut bv);
        let mut back = vec![0.0; m];
        own.apply(&[r], &bv, &mut back);
        let err = v
            .iter()
            .zip(&back)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt()
            / v.iter().map(|a| a * a).sum::<f64>().sqrt();
        eprintln!("|M⁻¹ B v − v| / |v| = {err:.2e}");
        assert!(err < 1e-10, "{err:e}");
        // The matrix assembled with the turned own near field is the one integrated afresh.
        let cached =
            RigidSystem::with_own_blocks(alone.bodies.clone(), Domain::Free, (&own, &[r])).unwrap();
        let (mut worst, mut largest) = (0.0f64, 0.0f64);
        for i in 0..m {
            for k in 0..m {
                worst = worst.max((cached.dense[(i, k)] - alone.dense[(i, k)]).abs());
                largest = largest.max(alone.dense[(i, k)].abs());
            }
        }
        eprintln!(
            "turned own block against a fresh one: {:.1e} of the largest entry",
            worst / largest
        );
        assert!(worst < 1e-12 * largest, "{worst:e} of {largest:e}");

        let r2 = turn([0.0, 1.0, 0.0], 0.4);
        let pair = [
            posed(&reference, &r, [0.0, 0.0, 0.0]),
            posed(&reference, &r2, [1.2, 0.0, 0.3]),
        ];
        let both = OwnBlocks::new(&[reference.clone(), reference.clone()]).unwrap();
        let system = RigidSystem::new(
            pair.iter()
                .map(|m| Body {
                    mesh: m.clone(),
                    center: m.centroid(),
                })
                .collect(),
            Domain::Free,
        )
        .unwrap();
        let gap = pair[0]
            .vertices()
            .iter()
            .flat_map(|p| pair[1].vertices().iter().map(move |q| norm3(sub(*p, *q))))
            .fold(f64::INFINITY, f64::min);
        let shear: Vec<Vec3> = pair
            .iter()
            .flat_map(|m| m.vertices().iter().map(|x| [x[2], 0.0, 0.0]))
            .collect();
        let zero = [[0.0; 3]; 2];
        let plain = system
            .mobility_in(&zero, &zero, &shear, None, 1e-10)
            .unwrap();
        let turned = [r, r2];
        let fast = system
            .mobility_preconditioned(&zero, &zero, &shear, None, 1e-10, Some((&both, &turned)))
            .unwrap();
        let diff = plain
            .bodies
            .iter()
            .zip(&fast.bodies)
            .flat_map(|(a, b)| {
                (0..3).map(move |d| (a.0[d] - b.0[d]).abs().max((a.1[d] - b.1[d]).abs()))
            })
            .fold(0.0, f64::max);
        eprintln!(
            "pair {gap:.3} a apart: {} iterations plain, {} preconditioned; velocities differ by {diff:.1e}",
            plain.iterations, fast.iterations
        );
        assert!(diff < 1e-8, "{diff:e}");
        assert!(fast.iterations * 4 <= plain.iterations);
    }

    fn norm3(v: Vec3) -> f64 {
        dot(v, v).sqrt()
    }
}
