//! Rigid bodies (platelets, spheres) in the walled channel under the Poiseuille background, stepped
//! together with one adaptive step: the rigid half of the collision scenes (docs/design.md
//! "Scenes": no membrane mechanics).
//!
//! Each evaluation solves the force- and torque-free mobility problem of the completed double layer
//! with the wall ([`crate::bim::periodic::RigidSystem::with_wall`], seed eq. 8b) at the bodies'
//! current poses, in u∞ = z(L_z − z)/L_z e_x; a contact repulsion, when set, enters as equal and
//! opposite forces (and their torques) on the bodies. Each body's own near field is integrated once,
//! on its reference surface, and turned to its pose at every evaluation
//! ([`crate::bim::periodic::OwnBlocks`]: the block of a turned surface is R B Rᵀ); what couples the
//! bodies to each other, to their images and to the wall is assembled again at every evaluation.
//! GMRES starts from the previous evaluation's density and is right-preconditioned by the bodies'
//! own blocks, factored once in their frames, so a solve costs a few iterations.
//!
//! The Ewald split uses [`RIGID_XI`], well below the point rule's default: the bodies are small and
//! the box is long, so the wave sums dominate a solve (measured in docs/collision.md).
//!
//! A pose is the body's centroid and a rotation R of its reference mesh (centred on the origin):
//! x = c + R x_ref. Poses advance by Heun's method, U and Ω averaged over the two stages, the rotation
//! by the exact exponential of Ω dt; the error estimate is the distance between Heun's and Euler's
//! end points of the farthest vertex. A step whose estimate exceeds [`super::cells::STEP_TOLERANCE`]
//! of the shortest edge, or that ends with a vertex in the wall, is retried at half the step down to
//! the largest step over [`super::cells::MAX_STEP_HALVINGS`].

use std::sync::Arc;

use crate::bim::cell::CellError;
use crate::bim::coupling::LateralMean;
use crate::bim::periodic::{Body, OwnBlocks, RigidError, RigidSystem, Rotation};
use crate::bim::wall::WallOperator;
use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::{add, cross, norm, scale, sub, Vec3};
use crate::stokes::{DirectEwald, EwaldParams, StokesError};

use super::cells::{Repulsion, StepControl, STEP_TOLERANCE};
use super::contact::{closest, contacts_within, hold, interpenetrate, unit_loads, Closest};
use super::Tier;

/// The Ewald splitting parameter of the rigid bodies' sums, in 1/a. At 0.35 a two-platelet solve in
/// the 32 × 9 × 12 channel takes 186 waves instead of 2131 at the point rule's 0.8, and its
/// velocities agree with a 1e-6-tolerance sum to 1e-5 relative (docs/collision.md).
pub const RIGID_XI: f64 = 0.35;

/// The relative residual of each mobility solve.
pub const RIGID_SOLVE_TOLERANCE: f64 = 1e-7;

/// Rough contacts of one pair of bodies closer together than this (in a, half a platelet's radius)
/// are one contact ([`super::contact::contacts_within`]): a rim touching a face at two places is
/// held at both, a patch of near vertices at its closest.
pub const CONTACT_SPACING: f64 = 0.25;

/// The most contacts held between one pair of bodies (each one more solve).
pub const MAX_CONTACTS: usize = 4;

/// The rigid bodies' largest step is this many times the tier's membrane step: nothing is stiff, and
/// the error control sets the step.
pub const RIGID_DT_FACTOR: f64 = 4.0;

const IDENTITY: Rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// R v.
fn rotate(r: &Rotation, v: Vec3) -> Vec3 {
    [0, 1, 2].map(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

/// exp([w]×): the rotation by |w| about w (Rodrigues).
fn exp_rotation(w: Vec3) -> Rotation {
    let angle = norm(w);
    if angle < 1e-300 {
        return IDENTITY;
    }
    let k = scale(1.0 / angle, w);
    let (s, c) = angle.sin_cos();
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let kx = match (i, j) {
                (0, 1) => -k[2],
                (0, 2) => k[1],
                (1, 0) => k[2],
                (1, 2) => -k[0],
                (2, 0) => -k[1],
                (2, 1) => k[0],
                _ => 0.0,
            };
            r[i][j] = if i == j { c } else { 0.0 } + s * kx + (1.0 - c) * k[i] * k[j];
        }
    }
    r
}

/// A B.
fn compose(a: &Rotation, b: &Rotation) -> Rotation {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// One mobility solve: every body's (U, Ω), the density, the GMRES iterations, and the largest
/// contact force held (0 without one).
type Solved = (Vec<(Vec3, Vec3)>, Vec<Vec3>, usize, f64);

/// Why a step of rigid bodies failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigidFailure {
    /// The mobility problem could not be set up or solved.
    #[error("step {step} (t {time:.4}): rigid bodies: {source}")]
    Solve {
        /// The step.
        step: usize,
        /// Time at its start.
        time: f64,
        /// The cause.
        source: RigidError,
    },
    /// A vertex reached the wall at the smallest step.
    #[error(
        "step {step} (t {time:.4}): wall penetration: body {body}, vertex {vertex} at z = {z:.4e}"
    )]
    WallPenetration {
        /// The step.
        step: usize,
        /// Time at its end.
        time: f64,
        /// Which body (0: near-center).
        body: usize,
        /// The vertex.
        vertex: usize,
        /// Its height.
        z: f64,
    },
}

/// A lone rigid body released at the pose `mesh` (rotation identity) in the channel of `wall`, run
/// to `t_max`: its centroid height sampled every `interval` and at the end, (t, z).
pub(crate) fn lone_trajectory(
    wall: Arc<WallOperator>,
    tier: &Tier,
    mesh: &TriMesh,
    t_max: f64,
    interval: f64,
) -> Result<(Vec<f64>, Vec<f64>), RigidFailure> {
    let mut run =
        RigidInChannel::new(wall, tier, std::slice::from_ref(mesh), None).map_err(|e| {
            RigidFailure::Solve {
                step: 0,
                time: 0.0,
                source: e.into(),
            }
        })?;
    let mut meshes = vec![mesh.clone()];
    let (mut t, mut z) = (vec![0.0], vec![mesh.centroid()[2]]);
    let mut next = interval;
    while run.control.t < t_max {
        run.advance(&mut meshes, Some(t_max - run.control.t))?;
        let now = run.control.t;
        if now >= next || now >= t_max {
            t.push(now);
            z.push(meshes[0].centroid()[2]);
            next += interval;
        }
    }
    Ok((t, z))
}

/// The rigid bodies' numerics, set up once per run, and the step controller's state.
pub(crate) struct RigidInChannel {
    wall: Arc<WallOperator>,
    ewald: DirectEwald,
    lz: f64,
    /// Each body's mesh centred on the origin.
    reference: Vec<TriMesh>,
    /// Each body's rotation from its reference.
    pub rotations: Vec<Rotation>,
    /// The bodies' own blocks factored in their reference frames, the solves' preconditioner
    /// (built at the first solve).
    own: std::sync::OnceLock<Result<OwnBlocks, RigidError>>,
    repulsion: Option<Repulsion>,
    /// The roughness height ε_r of rough contact between the bodies ([`super::contact`]), in a.
    roughness: Option<f64>,
    /// Time with a contact held, in 1/γ̇c.
    pub contact_time: f64,
    /// The largest contact force held, in µγ̇c a² units.
    pub max_contact_force: f64,
    /// The last solve's density, the next solve's start.
    guess: Option<Vec<Vec3>>,
    /// The shortest edge of any body.
    pub h_min: f64,
    /// The step controller.
    pub control: StepControl,
    /// Mobility solves.
    pub solves: usize,
    /// GMRES iterations over all solves.
    pub iterations: usize,
}

impl RigidInChannel {
    /// The numerics for bodies whose meshes, at their starting poses, are `meshes` (each body's
    /// starting rotation is the identity: its reference is its starting mesh moved to the origin).
    pub fn new(
        wall: Arc<WallOperator>,
        tier: &Tier,
        meshes: &[TriMesh],
        repulsion: Option<Repulsion>,
    ) -> Result<Self, StokesError> {
        let bx = *wall.periodic_box();
        let lz = bx.lengths()[2];
        let params = EwaldParams::from_tolerance(tier.tolerance, RIGID_XI)?;
        let ewald = DirectEwald::new(bx, params)?;
        let reference: Vec<TriMesh> = meshes
            .iter()
            .map(|m| m.translated(scale(-1.0, m.centroid())))
            .collect();
        let h_min = meshes
            .iter()
            .map(|m| m.quality().min_edge)
            .fold(f64::INFINITY, f64::min);
        let dt_max = RIGID_DT_FACTOR * tier.dt;
        Ok(RigidInChannel {
            wall,
            ewald,
            lz,
            rotations: vec![IDENTITY; meshes.len()],
            own: std::sync::OnceLock::new(),
            reference,
            repulsion,
            roughness: None,
            contact_time: 0.0,
            max_contact_force: 0.0,
            guess: None,
            h_min,
            control: StepControl::new(dt_max, dt_max),
            solves: 0,
            iterations: 0,
        })
    }

    /// The same with rough contact of height `roughness` between the bodies: surfaces that close
    /// to it are held there ([`super::contact::hold`]), one more solve per held contact.
    pub fn with_roughness(mut self, roughness: f64) -> Self {
        self.roughness = Some(roughness);
        self
    }

    /// The gaps between every pair of bodies at the poses `meshes` (each at the nearest lateral
    /// image), with where they are closest.
    fn closest_pairs(&self, meshes: &[TriMesh]) -> Vec<Closest> {
        let l = self.wall.periodic_box().lengths();
        let mut out = Vec::new();
        for a in 0..meshes.len() {
            for b in a + 1..meshes.len() {
                out.push(closest([a, b], &meshes[a], &meshes[b], Some([l[0], l[1]])));
            }
        }
        out
    }

    /// The mesh of body `k` with centroid `center` and rotation `rotation`.
    fn posed(&self, k: usize, center: Vec3, rotation: &Rotation) -> TriMesh {
        let moved: Vec<Vec3> = self.reference[k]
            .vertices()
            .iter()
            .map(|x| add(center, rotate(rotation, *x)))
            .collect();
        // A rigid motion by finite velocities (checked in `solve`) keeps every triangle as it was.
        self.reference[k]
            .moved(moved)
            .expect("a finite rigid motion of a valid mesh is valid")
    }

    /// The bodies' own blocks, factored at the first call.
    pub(crate) fn own_blocks(&self) -> Result<&OwnBlocks, RigidError> {
        self.own
            .get_or_init(|| OwnBlocks::new(&self.reference))
            .as_ref()
            .map_err(Clone::clone)
    }

    /// Every body's (U, Ω) about its centroid at the poses `meshes`, with the contact repulsion;
    /// the solve starts from `guess`, is preconditioned by the bodies' own blocks when `rotations`
    /// gives the poses' rotations from the references (every body, in order), and returns its
    /// density.
    fn solve(
        &self,
        meshes: &[TriMesh],
        rotations: Option<&[Rotation]>,
        guess: Option<&[Vec3]>,
    ) -> Result<Solved, RigidError> {
        let system = self.system(meshes, rotations)?;
        let (forces, torques) = self.repulsion_loads(system.bodies());
        let lz = self.lz;
        let incident: Vec<Vec3> = meshes
            .iter()
            .flat_map(|m| {
                m.vertices()
                    .iter()
                    .map(|x| [x[2] * (lz - x[2]) / lz, 0.0, 0.0])
            })
            .collect();
        let own = match rotations {
            Some(r) => Some((self.own_blocks()?, r)),
            None => None,
        };
        let motion = system.mobility_preconditioned(
            &forces,
            &torques,
            &incident,
            guess,
            RIGID_SOLVE_TOLERANCE,
            own,
        )?;
        let mut iterations = motion.iterations;
        let mut bodies = motion.bodies;
        let mut force = 0.0;
        if let Some(eps) = self.roughness {
            let l = self.wall.periodic_box().lengths();
            let mut held: Vec<Closest> = Vec::new();
            for a in 0..meshes.len() {
                for b in a + 1..meshes.len() {
                    held.extend(contacts_within(
                        [a, b],
                        &meshes[a],
                        &meshes[b],
                        Some([l[0], l[1]]),
                        eps,
                        CONTACT_SPACING,
                        MAX_CONTACTS,
                    ));
                }
            }
            if !held.is_empty() {
                let centers: Vec<Vec3> = system.bodies().iter().map(|b| b.center).collect();
                let at_rest = vec![[0.0; 3]; incident.len()];
                let (v, h) = hold(&held, &centers, &bodies, |c| {
                    let (f, t) = unit_loads(c, &centers, centers.len());
                    system
                        .mobility_preconditioned(&f, &t, &at_rest, None, RIGID_SOLVE_TOLERANCE, own)
                        .map(|m| {
                            iterations += m.iterations;
                            m.bodies
                        })
                })?;
                bodies = v;
                force = h.forces.iter().copied().fold(0.0, f64::max);
            }
        }
        if let Some(index) = bodies
            .iter()
            .position(|(u, w)| u.iter().chain(w).any(|c| !c.is_finite()))
        {
            return Err(StokesError::NonFinite {
                what: "body velocity",
                index,
            }
            .into());
        }
        Ok((bodies, motion.density, iterations, force))
    }

    /// The assembled mobility problem of the bodies at the poses `meshes` (torques about their
    /// centroids), each body's own near field turned from its reference when `rotations` gives
    /// the poses' rotations (every body, in order).
    fn system(
        &self,
        meshes: &[TriMesh],
        rotations: Option<&[Rotation]>,
    ) -> Result<RigidSystem, RigidError> {
        let bodies: Vec<Body> = meshes
            .iter()
            .map(|m| Body {
                mesh: m.clone(),
                center: m.centroid(),
            })
            .collect();
        let own = match rotations {
            Some(r) => Some((self.own_blocks()?, r)),
            None => None,
        };
        RigidSystem::with_wall_and_own(
            bodies,
            self.ewald.clone(),
            self.wall.clone(),
            LateralMean::Kept,
            own,
        )
    }

    /// Moves the bodies `meshes` by `dt` at the velocities `v` (U, Ω about the centroid).
    fn step_poses(&mut self, meshes: &mut [TriMesh], dt: f64, v: &[(Vec3, Vec3)]) {
        for (k, m) in meshes.iter_mut().enumerate() {
            let r = compose(&exp_rotation(scale(dt, v[k].1)), &self.rotations[k]);
            *m = self.posed(k, add(m.centroid(), scale(dt, v[k].0)), &r);
            self.rotations[k] = r;
        }
    }

    /// Each body's (U, Ω) about its centroid at the poses `meshes`, any of the bodies (a fresh
    /// solve, not preconditioned).
    pub fn velocities(&self, meshes: &[TriMesh]) -> Result<Vec<(Vec3, Vec3)>, RigidError> {
        self.solve(meshes, None, None).map(|(v, _, _, _)| v)
    }

    /// The repulsion's total force and torque (about the centroid) on every body, at the nearest
    /// lateral images: vertex pairs of different bodies closer than the range push apart with
    /// ε h² ((range/d)² − 1), as between cells ([`Repulsion`]).
    fn repulsion_loads(&self, bodies: &[Body]) -> (Vec<Vec3>, Vec<Vec3>) {
        let n = bodies.len();
        let (mut forces, mut torques) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
        let Some(r) = self.repulsion else {
            return (forces, torques);
        };
        let l = self.wall.periodic_box().lengths();
        let scale_f = r.strength * self.h_min * self.h_min;
        for a in 0..n {
            for b in a + 1..n {
                for p in bodies[a].mesh.vertices() {
                    for q in bodies[b].mesh.vertices() {
                        let Some((f, d)) = pair_force(&r, scale_f, [l[0], l[1]], *p, *q) else {
                            continue;
                        };
                        let q_image = sub(*p, d);
                        forces[a] = add(forces[a], f);
                        forces[b] = sub(forces[b], f);
                        torques[a] = add(torques[a], cross(sub(*p, bodies[a].center), f));
                        torques[b] = sub(torques[b], cross(sub(q_image, bodies[b].center), f));
                    }
                }
            }
        }
        (forces, torques)
    }

    /// Advances `meshes` (the bodies at their current poses) by one accepted step, no longer than
    /// `limit` when given; returns the step taken.
    pub fn advance(
        &mut self,
        meshes: &mut [TriMesh],
        limit: Option<f64>,
    ) -> Result<f64, RigidFailure> {
        let (step, time) = (self.control.steps, self.control.t);
        let failed = |source| RigidFailure::Solve { step, time, source };
        let (v1, q1, it, f1) = self
            .solve(meshes, Some(&self.rotations), self.guess.as_deref())
            .map_err(failed)?;
        let gaps_before: Vec<f64> = match self.roughness {
            Some(_) => self.closest_pairs(meshes).iter().map(|c| c.gap).collect(),
            None => Vec::new(),
        };
        self.solves += 1;
        self.iterations += it;
        let centers: Vec<Vec3> = meshes.iter().map(TriMesh::centroid).collect();
        loop {
            let dt = self.control.trial(limit);
            let turned: Vec<Rotation> = (0..meshes.len())
                .map(|k| compose(&exp_rotation(scale(dt, v1[k].1)), &self.rotations[k]))
                .collect();
            let euler: Vec<TriMesh> = (0..meshes.len())
                .map(|k| self.posed(k, add(centers[k], scale(dt, v1[k].0)), &turned[k]))
                .collect();
            let (v2, _, it, f2) = self
                .solve(&euler, Some(&turned), Some(&q1))
                .map_err(failed)?;
            self.solves += 1;
            self.iterations += it;
            let mut rotations = Vec::with_capacity(meshes.len());
            let mut heun = Vec::with_capacity(meshes.len());
            let mut estimate = 0.0f64;
            for k in 0..meshes.len() {
                let u = scale(0.5, add(v1[k].0, v2[k].0));
                let w = scale(0.5, add(v1[k].1, v2[k].1));
                let r = compose(&exp_rotation(scale(dt, w)), &self.rotations[k]);
                let m = self.posed(k, add(centers[k], scale(dt, u)), &r);
                for (x, y) in m.vertices().iter().zip(euler[k].vertices()) {
                    estimate = estimate.max(norm(sub(*x, *y)));
                }
                rotations.push(r);
                heun.push(m);
            }
            let estimate = estimate / self.h_min;
            let in_wall = heun.iter().enumerate().find_map(|(body, m)| {
                m.vertices()
                    .iter()
                    .map(|x| x[2])
                    .enumerate()
                    .find(|&(_, z)| z <= 0.0 || z >= self.lz)
                    .map(|(vertex, z)| (body, vertex, z))
            });
            // With rough contact, a step may not close a gap to below half of the smaller of
            // the roughness and the gap it started from: the contact's onset falls near a step's
            // end, not deep inside one.
            let closed = self.roughness.is_some_and(|eps| {
                let l = self.wall.periodic_box().lengths();
                self.closest_pairs(&heun)
                    .iter()
                    .zip(&gaps_before)
                    .any(|(c, g0)| {
                        let [a, b] = c.bodies;
                        c.gap < 0.5 * eps.min(*g0)
                            || interpenetrate(&heun[a], &heun[b], Some([l[0], l[1]]))
                    })
            });
            let retry = estimate > STEP_TOLERANCE || in_wall.is_some() || closed;
            if retry && self.control.retry(dt) {
                continue;
            }
            if let Some((body, vertex, z)) = in_wall {
                return Err(RigidFailure::WallPenetration {
                    step,
                    time: time + dt,
                    body,
                    vertex,
                    z,
                });
            }
            self.control.accept(dt, estimate);
            if f1 > 0.0 || f2 > 0.0 {
                self.contact_time += dt;
                self.max_contact_force = self.max_contact_force.max(f1).max(f2);
            }
            for (m, n) in meshes.iter_mut().zip(heun) {
                *m = n;
            }
            self.rotations = rotations;
            self.guess = Some(q1);
            return Ok(dt);
        }
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // 3 × 3 matrices compared entry by entry
mod tests {
    use super::*;
    use crate::bim::wall::WallCache;
    use crate::geometry::shapes::platelet;
    use crate::scene::contact::closing_rate;
    use crate::stokes::PeriodicBox;

    /// Two flat platelets, the upper one upstream and overlapping the lower by a fifth of their
    /// diameter, 0.02 a apart at their centres' heights: the faster upper one rides onto the lower
    /// one and the gap closes. With a roughness above that gap the contact is held: the closing
    /// rate at the closest points vanishes (to the solves' tolerance), the force pushes, and the
    /// bodies still slide past each other.
    #[test]
    fn rough_platelets_in_the_channel_are_held_at_their_contact() {
        let walls = WallCache::new();
        let bx = PeriodicBox::new([32.0, 9.0, 12.0]).unwrap();
        let tier = crate::scene::Fidelity::Draft.tier();
        let wall = walls.get(bx, tier.wall_spacing, 1e-6).unwrap();
        let p = platelet(tier.level).unwrap();
        let thick = 2.0 * crate::geometry::platelet_semi_axes()[2];
        let meshes = vec![
            p.translated([15.4, 4.5, 4.5 + thick + 0.02]),
            p.translated([16.0, 4.5, 4.5]),
        ];
        let smooth = RigidInChannel::new(wall.clone(), &tier, &meshes, None).unwrap();
        let rough = RigidInChannel::new(wall, &tier, &meshes, None)
            .unwrap()
            .with_roughness(0.1);
        let contact = rough.closest_pairs(&meshes)[0];
        let centers: Vec<Vec3> = meshes.iter().map(TriMesh::centroid).collect();
        let (v_s, v_r) = (
            smooth.velocities(&meshes).unwrap(),
            rough.velocities(&meshes).unwrap(),
        );
        let (w_s, w_r) = (
            closing_rate(&contact, &centers, &v_s),
            closing_rate(&contact, &centers, &v_r),
        );
        eprintln!(
            "gap {:.4}: closing rate smooth {w_s:.3e}, rough {w_r:.3e}",
            contact.gap
        );
        assert!(
            contact.gap < 0.1 && w_s < 0.0,
            "the smooth pair closes: {w_s}"
        );
        assert!(w_r.abs() < 1e-3 * w_s.abs(), "{w_r} against {w_s}");
        let slide = |v: &[(Vec3, Vec3)]| v[0].0[0] - v[1].0[0];
        assert!(
            slide(&v_r) > 0.5 * slide(&v_s),
            "{} against {}",
            slide(&v_r),
            slide(&v_s)
        );
    }

    /// A lone platelet lying flat at z0 = 4.5 in the L_z = 12 channel (nine of its radii from the
    /// wall) turns at Jeffery's rate for an oblate spheroid with its axis along the gradient,
    /// Ω_y = γ̇0 r²/(1 + r²) with r = 1/4 the aspect ratio, and moves with the flow: U_x = u∞(z0)
    /// up to the Faxén-like curvature term (−a²/3L_z over u∞ = −2.5e-4 for a sphere of the
    /// platelet's radius). Jeffery's rate is missed by 3.4 % at level 2 and 0.33 % at level 3: the
    /// error falls tenfold when the mesh is halved.
    #[test]
    fn a_lone_platelet_turns_at_jeffery_rate_and_moves_with_the_flow() {
        let walls = WallCache::new();
        let bx = PeriodicBox::new([32.0, 9.0, 12.0]).unwrap();
        let z0 = 4.5;
        let shear = 1.0 - 2.0 * z0 / 12.0;
        let jeffery = shear * 0.0625 / 1.0625;
        let u_inf = z0 * (12.0 - z0) / 12.0;
        let mut errors = Vec::new();
        for level in [2, 3] {
            let tier = Tier {
                level,
                ..crate::scene::Fidelity::Draft.tier()
            };
            let wall = walls.get(bx, tier.wall_spacing, 1e-6).unwrap();
            let m = platelet(level).unwrap().translated([16.0, 4.5, z0]);
            let run = RigidInChannel::new(wall, &tier, std::slice::from_ref(&m), None).unwrap();
            let (u, w) = run.velocities(std::slice::from_ref(&m)).unwrap()[0];
            assert!(
                (u[0] / u_inf - 1.0).abs() < 5e-4,
                "level {level}: U_x {}",
                u[0]
            );
            assert!(
                u[1].abs() < 1e-9 && u[2].abs() < 1e-9,
                "level {level}: {u:?}"
            );
            assert!(
                w[0].abs() < 1e-9 && w[2].abs() < 1e-9,
                "level {level}: {w:?}"
            );
            errors.push((w[1] / jeffery - 1.0).abs());
        }
        assert!(errors[0] < 0.04 && errors[1] < 0.005, "{errors:?}");
        assert!(errors[0] / errors[1] > 8.0, "{errors:?}");
    }

    /// A platelet released at orbit phase p (tilted to θ = `jeffery_tilt(p)` about +y, as the
    /// collision scenes release their phases) turns at Jeffery's rate for that tilt,
    /// Ω_y = γ̇0 (r² cos²θ + sin²θ)/(1 + r²): the release puts the body on the orbit it would have
    /// reached from flat. The rate is even in θ, so the direction of the tilt is pinned elsewhere:
    /// the flat platelet turns about +y (the test above) and a phase's tilt turns the top pole
    /// toward +x (the collision scene's release test). Draft mesh (level 2), within 4 % at
    /// p = 0, 1/4, 1/2, 3/4 (edge-on, p = 1/2, the rate is 1/r² = 16 times the flat one).
    #[test]
    fn a_platelet_released_at_an_orbit_phase_turns_at_jeffery_rate_for_its_tilt() {
        use crate::scene::collision::jeffery_tilt;
        let walls = WallCache::new();
        let bx = PeriodicBox::new([32.0, 9.0, 12.0]).unwrap();
        let z0 = 4.5;
        let shear = 1.0 - 2.0 * z0 / 12.0;
        let tier = crate::scene::Fidelity::Draft.tier();
        let wall = walls.get(bx, tier.wall_spacing, 1e-6).unwrap();
        let r2 = 0.0625;
        let mut errors = Vec::new();
        for p in [0.0, 0.25, 0.5, 0.75] {
            let theta: f64 = jeffery_tilt(p);
            let m = super::super::lift_cache::tilted(platelet(tier.level).unwrap(), theta)
                .unwrap()
                .translated([16.0, 4.5, z0]);
            let run =
                RigidInChannel::new(wall.clone(), &tier, std::slice::from_ref(&m), None).unwrap();
            let (_, w) = run.velocities(std::slice::from_ref(&m)).unwrap()[0];
            let (s, c) = theta.sin_cos();
            let jeffery = shear * (r2 * c * c + s * s) / (1.0 + r2);
            errors.push((p, w[1] / jeffery - 1.0));
        }
        assert!(errors.iter().all(|(_, e)| e.abs() < 0.04), "{errors:?}");
    }

    #[test]
    fn the_exponential_rotation_is_rodrigues() {
        // A quarter turn about z takes x to y; any rotation is orthogonal with determinant 1.
        let r = exp_rotation([0.0, 0.0, 0.5 * std::f64::consts::PI]);
        let y = rotate(&r, [1.0, 0.0, 0.0]);
        assert!(norm(sub(y, [0.0, 1.0, 0.0])) < 1e-15);
        let r = exp_rotation([0.3, -1.1, 0.7]);
        let rt_r = compose(
            &std::array::from_fn(|i| std::array::from_fn(|j| r[j][i])),
            &r,
        );
        for i in 0..3 {
            for j in 0..3 {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((rt_r[i][j] - want).abs() < 1e-14);
            }
        }
        // Two half steps about one axis make the whole step.
        let w = [0.2, 0.4, -0.1];
        let half = exp_rotation(scale(0.5, w));
        let whole = compose(&half, &half);
        let direct = exp_rotation(w);
        for i in 0..3 {
            for j in 0..3 {
                assert!((whole[i][j] - direct[i][j]).abs() < 1e-15);
            }
        }
    }
}

/// The repulsion's force on vertex `p` from vertex `q` of another body (ε h² = `scale_f`), and their
/// separation p − q at the nearest lateral image; `None` beyond the range.
fn pair_force(
    r: &Repulsion,
    scale_f: f64,
    lateral: [f64; 2],
    p: Vec3,
    q: Vec3,
) -> Option<(Vec3, Vec3)> {
    let mut d = sub(p, q);
    d[0] -= lateral[0] * (d[0] / lateral[0]).round();
    d[1] -= lateral[1] * (d[1] / lateral[1]).round();
    let dist = norm(d);
    if dist >= r.range || dist == 0.0 {
        return None;
    }
    Some((
        scale(scale_f * ((r.range / dist).powi(2) - 1.0) / dist, d),
        d,
    ))
}

/// The contact repulsion between a cell's vertices and a rigid body's, at the nearest lateral
/// images (as between cells, [`Repulsion`], with h the shortest edge `h`): the forces on the cell's
/// vertices (µγ̇c a²), and the total force and torque (about its centroid) on the body.
pub(crate) fn contact_loads(
    r: &Repulsion,
    h: f64,
    lateral: [f64; 2],
    cell: &TriMesh,
    body: &TriMesh,
) -> (Vec<Vec3>, Vec3, Vec3) {
    let scale_f = r.strength * h * h;
    let center = body.centroid();
    let mut on_cell = vec![[0.0; 3]; cell.n_vertices()];
    let (mut force, mut torque) = ([0.0; 3], [0.0; 3]);
    for (i, p) in cell.vertices().iter().enumerate() {
        for q in body.vertices() {
            let Some((f, d)) = pair_force(r, scale_f, lateral, *p, *q) else {
                continue;
            };
            on_cell[i] = add(on_cell[i], f);
            force = sub(force, f);
            torque = sub(torque, cross(sub(sub(*p, d), center), f));
        }
    }
    (on_cell, force, torque)
}

/// Why a step of a cell beside a rigid body failed.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum PairFailure {
    /// The cell's step failed.
    Cell(super::cells::StepFailure),
    /// The body's mobility problem failed, or it reached the wall.
    Body(RigidFailure),
}

/// What couples a cell to a rigid body: the repulsion (h the cell's shortest rest edge) and the
/// channel's lateral periods and height.
#[derive(Debug, Clone, Copy)]
struct Coupling {
    repulsion: Option<Repulsion>,
    h: f64,
    lateral: [f64; 2],
    lz: f64,
}

impl Coupling {
    /// The cell's vertex velocities, the body's (U, Ω) and its density, with the cell in the shape
    /// `cell` and the body at the pose of the assembled `system` (`body`).
    #[allow(clippy::too_many_arguments)]
    fn evaluate(
        &self,
        cells: &super::cells::CellsInChannel,
        system: &RigidSystem,
        cell: &TriMesh,
        body: &TriMesh,
        own: (&OwnBlocks, &[Rotation]),
        guess: Option<&[Vec3]>,
        step: usize,
        time: f64,
    ) -> Result<Result<Evaluated, RigidError>, CellError> {
        let (on_cell, force, torque) = match &self.repulsion {
            Some(r) => contact_loads(r, self.h, self.lateral, cell, body),
            None => (vec![[0.0; 3]; cell.n_vertices()], [0.0; 3], [0.0; 3]),
        };
        let (u_cell, at_body) = cells.flow_with(
            std::slice::from_ref(cell),
            &[body],
            Some(std::slice::from_ref(&on_cell)),
            step,
            time,
        )?;
        let lz = self.lz;
        let incident: Vec<Vec3> = body
            .vertices()
            .iter()
            .zip(&at_body[0])
            .map(|(x, u)| add([x[2] * (lz - x[2]) / lz, 0.0, 0.0], *u))
            .collect();
        let solved = system
            .mobility_preconditioned(
                &[force],
                &[torque],
                &incident,
                guess,
                RIGID_SOLVE_TOLERANCE,
                Some(own),
            )
            .and_then(|motion| {
                let (ub, wb) = motion.bodies[0];
                if ub.iter().chain(&wb).any(|c| !c.is_finite()) {
                    return Err(StokesError::NonFinite {
                        what: "body velocity",
                        index: 0,
                    }
                    .into());
                }
                let disturbance =
                    system.velocity_at(&motion.density, &[force], &[torque], cell.vertices())?;
                let u = u_cell[0]
                    .iter()
                    .zip(&disturbance)
                    .map(|(a, b)| add(*a, *b))
                    .collect();
                Ok((u, motion.bodies[0], motion.density))
            });
        Ok(solved)
    }
}

/// A body's (U, Ω) and density at one stage of a cell's step.
type Stage = ((Vec3, Vec3), Vec<Vec3>);

/// A cell's vertex velocities, a body's (U, Ω) and its density.
type Evaluated = (Vec<Vec3>, (Vec3, Vec3), Vec<Vec3>);

/// One red blood cell beside one rigid body in the channel (the cell–platelet pair): each cell
/// velocity is u∞ + (1/Ca) u_ch[f] plus the body's disturbance, and the body's mobility problem sees
/// u∞ + (1/Ca) u_ch[f] at its vertices as incident flow, so the two are coupled exactly at each
/// evaluation ([`RigidSystem::mobility_in`], [`RigidSystem::velocity_at`]). In a step the cell
/// advances by the tier's integrator with the body held at its pose (its mobility problem
/// assembled once per step), then the body by the mean of its velocities at the cell's two stages:
/// first order in the body's own motion over a step, whose length is the membrane's (0.05 or less
/// on draft).
pub(crate) struct CellAndBody {
    /// The cell's numerics and the step control.
    pub cells: super::cells::CellsInChannel,
    /// The body's.
    pub body: RigidInChannel,
    coupling: Coupling,
}

impl CellAndBody {
    /// The pair's numerics: `cells` for the one cell (with room for the body's vertices), `body`
    /// for the body.
    pub fn new(
        cells: super::cells::CellsInChannel,
        body: RigidInChannel,
        repulsion: Option<Repulsion>,
    ) -> Self {
        let l = body.wall.periodic_box().lengths();
        let coupling = Coupling {
            repulsion,
            h: cells.h_min,
            lateral: [l[0], l[1]],
            lz: body.lz,
        };
        CellAndBody {
            cells,
            body,
            coupling,
        }
    }

    /// The cell's mean normal velocity (area-weighted over its vertices) and the body's, together.
    pub fn normal_velocities(
        &self,
        cell: &TriMesh,
        body: &TriMesh,
    ) -> Result<(f64, f64), PairFailure> {
        let failed = |source| {
            PairFailure::Body(RigidFailure::Solve {
                step: 0,
                time: 0.0,
                source,
            })
        };
        let system = self
            .body
            .system(std::slice::from_ref(body), Some(&self.body.rotations))
            .map_err(failed)?;
        let own = (
            self.body.own_blocks().map_err(failed)?,
            &self.body.rotations[..],
        );
        let (u, (ub, _), _) = self
            .coupling
            .evaluate(&self.cells, &system, cell, body, own, None, 0, 0.0)
            .map_err(|e| PairFailure::Cell(super::cells::StepFailure::Cell(e)))?
            .map_err(failed)?;
        let areas = cell.vertex_areas();
        let total: f64 = areas.iter().sum();
        let mean = areas.iter().zip(&u).map(|(a, v)| a * v[2]).sum::<f64>() / total;
        Ok((mean, ub[2]))
    }

    /// One accepted step of both: `cell` and `body` are the current shapes, replaced by the new;
    /// the body's failures name it as body `body_index`.
    pub fn advance(
        &mut self,
        cell: &mut TriMesh,
        body: &mut TriMesh,
        body_index: usize,
    ) -> Result<(), PairFailure> {
        let (step, time) = (self.cells.control.steps, self.cells.control.t);
        let failed = |source| PairFailure::Body(RigidFailure::Solve { step, time, source });
        let system = self
            .body
            .system(std::slice::from_ref(body), Some(&self.body.rotations))
            .map_err(failed)?;
        // Each stage's (U, Ω) and density.
        let records: std::cell::RefCell<Vec<Stage>> = Default::default();
        let body_error: std::cell::RefCell<Option<RigidError>> = Default::default();
        let guess = self.body.guess.clone();
        let coupling = self.coupling;
        let posed = body.clone();
        let own = (
            self.body.own_blocks().map_err(failed)?,
            &self.body.rotations[..],
        );
        let mut cell_meshes = vec![cell.clone()];
        let stepped = self
            .cells
            .advance_with(&mut cell_meshes, None, |c, m, s, t| {
                let last = records.borrow().last().map(|r| r.1.clone());
                let start = last.as_deref().or(guess.as_deref());
                match coupling.evaluate(c, &system, &m[0], &posed, own, start, s, t)? {
                    Ok((u, v, q)) => {
                        records.borrow_mut().push((v, q));
                        Ok(vec![u])
                    }
                    Err(e) => {
                        *body_error.borrow_mut() = Some(e);
                        // A carrier only: the body's own error is returned below.
                        Err(CellError::Flow {
                            step: s,
                            strain: t,
                            source: StokesError::NonFinite {
                                what: "rigid body",
                                index: 0,
                            },
                        })
                    }
                }
            });
        if let Some(source) = body_error.into_inner() {
            return Err(failed(source));
        }
        let dt = stepped.map_err(PairFailure::Cell)?;
        let records = records.into_inner();
        let n = records.len();
        let (v1, v2) = (records[n.saturating_sub(2)].0, records[n - 1].0);
        let mean = (scale(0.5, add(v1.0, v2.0)), scale(0.5, add(v1.1, v2.1)));
        self.body
            .step_poses(std::slice::from_mut(body), dt, &[mean]);
        self.body.guess = Some(records[n - 1].1.clone());
        self.body.control.accept(dt, 0.0);
        if let Some(cell_mesh) = cell_meshes.pop() {
            *cell = cell_mesh;
        }
        let lz = self.coupling.lz;
        if let Some((vertex, z)) = body
            .vertices()
            .iter()
            .map(|x| x[2])
            .enumerate()
            .find(|&(_, z)| z <= 0.0 || z >= lz)
        {
            return Err(PairFailure::Body(RigidFailure::WallPenetration {
                step,
                time: time + dt,
                body: body_index,
                vertex,
                z,
            }));
        }
        Ok(())
    }
}
