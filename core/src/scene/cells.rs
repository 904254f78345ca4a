//! Red blood cells of the seed's membrane in the walled channel under the Poiseuille background,
//! stepped together with one adaptive step: what the lift and the cell–cell collision scenes share.
//!
//! The vertices move with u∞ + (1/Ca) u_ch[f] ([`crate::bim::channel`]), u∞ = z(L_z − z)/L_z e_x,
//! stepped by the tier's integrator ([`crate::bim::cell::CellRun::step_cells`]). A step whose error
//! estimate exceeds [`STEP_TOLERANCE`] of the shortest rest edge, or that the integrator reports
//! unstable or unsolved, is retried at half the step, down to the tier's step over
//! [`MAX_STEP_HALVINGS`]; after a step well inside the tolerance the step grows by a quarter, back
//! up to the tier's. A run starts at the tier's step over [`FIRST_STEP_DIVISOR`].

use std::sync::Arc;

use crate::bim::cell::{CellError, CellRun, MembraneForce};
use crate::bim::channel::Channel;
use crate::bim::wall::WallOperator;
use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::Vec3;
use crate::stokes::StokesError;

use super::Tier;

/// A step whose error estimate (the distance between the method and its embedded first-order
/// solution) exceeds this fraction of the shortest rest edge is rejected and retried at half the step.
pub const STEP_TOLERANCE: f64 = 0.01;

/// A step rejected by the error or stability check is retried at half the step, down to the tier's step
/// over this factor; then the run stops with the typed error.
pub const MAX_STEP_HALVINGS: f64 = 64.0;

/// After a step whose error estimate is below this fraction of [`STEP_TOLERANCE`] the step
/// grows by a quarter, back up to the tier's.
pub const GROW_BELOW: f64 = 0.2;

/// A run of cells starts at the largest step over this factor and grows from there as after any
/// quiet step (by a quarter, below [`GROW_BELOW`] of the tolerance): a cell released at its rest
/// shape changes shape fastest in its first time unit, and at the draft tier's largest step (0.1)
/// taken from the start its rise over that unit comes out a tenth of the converged one (docs/lift.md
/// "The step").
pub const FIRST_STEP_DIVISOR: f64 = 8.0;

/// The largest relative change of a cell's area a scene accepts, ±0.5 % (the bound the cell and
/// lift scenes are specified with; the seed's area modulus Ks = 100 µγ̇a was chosen to keep each
/// element within 1 %). A step that leaves a cell outside it stops the run with a typed error: a
/// displacement from a cell whose area is not held must not enter a table.
pub const AREA_CHANGE_LIMIT: f64 = 5e-3;

/// A short-range repulsion between the vertices of different cells, for approaches closer than the
/// quadrature resolves: vertices i and j of two cells a distance d < `range` apart push each other
/// apart along their separation with the force ε h² ((range/d)² − 1) (µγ̇c a² units, ε =
/// `strength`, h the shortest rest edge), equal and opposite, so the pair's total force is zero.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Repulsion {
    /// ε, in µγ̇c.
    pub strength: f64,
    /// The range, in a.
    pub range: f64,
}

/// Why a step of the cells failed.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum StepFailure {
    /// The membrane, the integrator, the mesh or the flow failed.
    Cell(CellError),
    /// A vertex reached the wall.
    WallPenetration {
        step: usize,
        time: f64,
        cell: usize,
        vertex: usize,
        z: f64,
    },
    /// A cell's area left ±[`AREA_CHANGE_LIMIT`] of its rest area.
    AreaChange {
        step: usize,
        time: f64,
        cell: usize,
        /// A/A₀ − 1.
        change: f64,
    },
}

/// The adaptive step's state, shared by the cells' and the rigid bodies' controllers: halve on
/// rejection down to the largest step over [`MAX_STEP_HALVINGS`], grow by a quarter after a step
/// well inside the tolerance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StepControl {
    /// The largest step.
    pub dt_max: f64,
    dt: f64,
    /// The smallest step tried.
    pub min_dt: f64,
    /// Steps rejected and retried.
    pub rejected: usize,
    /// Steps taken.
    pub steps: usize,
    /// Time.
    pub t: f64,
    /// The largest error estimate of a taken step over the shortest edge.
    pub max_estimate: f64,
}

impl StepControl {
    /// At rest at t = 0 with steps up to `dt_max`, the first of them `first` (at most `dt_max`).
    pub fn new(dt_max: f64, first: f64) -> Self {
        let first = first.min(dt_max);
        StepControl {
            dt_max,
            dt: first,
            min_dt: first,
            rejected: 0,
            steps: 0,
            t: 0.0,
            max_estimate: 0.0,
        }
    }

    /// The step to try, no longer than `limit` when given.
    pub fn trial(&self, limit: Option<f64>) -> f64 {
        limit.map_or(self.dt, |l| self.dt.min(l))
    }

    /// After the step `dt` was rejected: whether to retry it at half (and the step is halved), or
    /// it is already the smallest allowed.
    pub fn retry(&mut self, dt: f64) -> bool {
        if dt <= self.dt_max / MAX_STEP_HALVINGS {
            return false;
        }
        self.dt = 0.5 * dt;
        self.min_dt = self.min_dt.min(self.dt);
        self.rejected += 1;
        true
    }

    /// The step `dt` with the error `estimate` (over the shortest edge) was taken.
    pub fn accept(&mut self, dt: f64, estimate: f64) {
        if estimate < GROW_BELOW * STEP_TOLERANCE && dt == self.dt {
            self.dt = (1.25 * self.dt).min(self.dt_max);
        }
        self.max_estimate = self.max_estimate.max(estimate);
        self.steps += 1;
        self.t += dt;
    }
}

/// The cells' vertex velocities and their flow at passive meshes' vertices, one list per mesh.
pub(crate) type CellsFlow = (Vec<Vec<Vec3>>, Vec<Vec<Vec3>>);

/// The cells' numerics, set up once per run, and the step controller's state.
pub(crate) struct CellsInChannel {
    channel: Channel,
    cell: CellRun,
    force: MembraneForce,
    lz: f64,
    repulsion: Option<Repulsion>,
    /// The shortest rest edge.
    pub h_min: f64,
    /// The rest volume.
    pub v0: f64,
    /// The rest area.
    pub a0: f64,
    /// The step controller (its largest step is the tier's).
    pub control: StepControl,
}

impl CellsInChannel {
    /// The numerics for `cells` cells of the rest shape `rest` at capillary number `ca` in the
    /// channel of `wall`, with room in the sums for `passive` more points at which the cells' flow
    /// is wanted ([`CellsInChannel::flow_with`]).
    pub fn new(
        wall: Arc<WallOperator>,
        tier: &Tier,
        ca: f64,
        rest: &TriMesh,
        cells: usize,
        passive: usize,
        repulsion: Option<Repulsion>,
    ) -> Result<Self, StokesError> {
        let lz = wall.periodic_box().lengths()[2];
        let channel = Channel::new(wall, tier.tolerance, cells * rest.n_vertices() + passive)?;
        let cell = CellRun {
            integrator: tier.integrator(),
            ..CellRun::rbc_in_shear(ca, tier.level, 1.0, tier.cfl)
        };
        let force =
            MembraneForce::new(rest, cell.law, cell.bending).with_bending_method(tier.bending);
        let h_min = rest.quality().min_edge;
        let dt_max = cell.dt(h_min);
        Ok(CellsInChannel {
            channel,
            cell,
            force,
            lz,
            repulsion,
            h_min,
            v0: rest.volume(),
            a0: rest.area(),
            control: StepControl::new(dt_max, dt_max / FIRST_STEP_DIVISOR),
        })
    }

    /// Every vertex's velocity u∞ + (1/Ca) u_ch[f], one list per cell; errors name `step` and `time`.
    pub fn velocities(
        &self,
        meshes: &[TriMesh],
        step: usize,
        time: f64,
    ) -> Result<Vec<Vec<Vec3>>, CellError> {
        self.flow_with(meshes, &[], None, step, time)
            .map(|(u, _)| u)
    }

    /// [`CellsInChannel::velocities`], with `extra` forces (µγ̇c a², one list per cell, from bodies
    /// the cells do not know) added to the cells' vertices, and the cells' perturbation flow
    /// (1/Ca) u_ch[f] (without u∞) at the vertices of the `passive` meshes, which carry no force.
    pub fn flow_with(
        &self,
        meshes: &[TriMesh],
        passive: &[&TriMesh],
        extra: Option<&[Vec<Vec3>]>,
        step: usize,
        time: f64,
    ) -> Result<CellsFlow, CellError> {
        let densities = meshes
            .iter()
            .map(|m| {
                self.force.density(m).map_err(|source| CellError::Membrane {
                    step,
                    strain: time,
                    source,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut densities = densities;
        if let Some(r) = self.repulsion {
            self.add_repulsion(&r, meshes, &mut densities);
        }
        if let Some(extra) = extra {
            for ((m, d), f) in meshes.iter().zip(densities.iter_mut()).zip(extra) {
                for ((dj, fj), a) in d.iter_mut().zip(f).zip(m.vertex_areas()) {
                    for k in 0..3 {
                        dj[k] += fj[k] * self.cell.ca / a;
                    }
                }
            }
        }
        let zeros: Vec<Vec<Vec3>> = passive
            .iter()
            .map(|m| vec![[0.0; 3]; m.n_vertices()])
            .collect();
        let refs: Vec<&TriMesh> = meshes.iter().chain(passive.iter().copied()).collect();
        let dens: Vec<&[Vec3]> = densities.iter().chain(&zeros).map(Vec::as_slice).collect();
        let flow = self
            .channel
            .single_layer(&refs, &dens)
            .map_err(|source| CellError::Flow {
                step,
                strain: time,
                source,
            })?;
        let (lz, ca) = (self.lz, self.cell.ca);
        let at_passive = flow.velocities[meshes.len()..]
            .iter()
            .map(|u| u.iter().map(|v| v.map(|c| c / ca)).collect())
            .collect();
        let at_cells = meshes
            .iter()
            .zip(&flow.velocities)
            .map(|(m, u)| {
                m.vertices()
                    .iter()
                    .zip(u)
                    .map(|(x, v)| {
                        let z = x[2];
                        [z * (lz - z) / lz + v[0] / ca, v[1] / ca, v[2] / ca]
                    })
                    .collect()
            })
            .collect();
        Ok((at_cells, at_passive))
    }

    /// Adds the repulsion between every pair of cells to their densities (force per area, in the
    /// membrane's units Gs: the viscous force times Ca), at the nearest lateral images.
    fn add_repulsion(&self, r: &Repulsion, meshes: &[TriMesh], densities: &mut [Vec<Vec3>]) {
        let l = self.channel.periodic_box().lengths();
        let scale = r.strength * self.h_min * self.h_min * self.cell.ca;
        let areas: Vec<Vec<f64>> = meshes.iter().map(TriMesh::vertex_areas).collect();
        for a in 0..meshes.len() {
            for b in a + 1..meshes.len() {
                for (i, p) in meshes[a].vertices().iter().enumerate() {
                    for (j, q) in meshes[b].vertices().iter().enumerate() {
                        let mut d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
                        d[0] -= l[0] * (d[0] / l[0]).round();
                        d[1] -= l[1] * (d[1] / l[1]).round();
                        let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                        if dist >= r.range || dist == 0.0 {
                            continue;
                        }
                        let magnitude = scale * ((r.range / dist).powi(2) - 1.0) / dist;
                        for k in 0..3 {
                            densities[a][i][k] += magnitude * d[k] / areas[a][i];
                            densities[b][j][k] -= magnitude * d[k] / areas[b][j];
                        }
                    }
                }
            }
        }
    }

    /// Advances `meshes` by one accepted step, no longer than `limit` when given (the controller's
    /// step is kept for the next call); returns the step taken.
    pub fn advance(
        &mut self,
        meshes: &mut [TriMesh],
        limit: Option<f64>,
    ) -> Result<f64, StepFailure> {
        self.advance_with(meshes, limit, |cells, m, step, t| {
            cells.velocities(m, step, t)
        })
    }

    /// [`CellsInChannel::advance`] with the vertex velocities of `velocity` (given these numerics,
    /// the cells' stage shapes, the step and the time): the cells beside another body. Each attempt
    /// of the step calls it twice, at the start and at the predicted shapes.
    pub fn advance_with(
        &mut self,
        meshes: &mut [TriMesh],
        limit: Option<f64>,
        mut velocity: impl FnMut(&Self, &[TriMesh], usize, f64) -> Result<Vec<Vec<Vec3>>, CellError>,
    ) -> Result<f64, StepFailure> {
        loop {
            let dt = self.control.trial(limit);
            let (step, t) = (self.control.steps, self.control.t);
            let this = &*self;
            let velocity = |m: &[TriMesh]| velocity(this, m, step, t);
            let result = self.cell.step_cells(
                meshes,
                dt,
                self.h_min,
                self.v0,
                step,
                t,
                &self.force,
                velocity,
            );
            let retry = match &result {
                Ok(next) => next.estimate > STEP_TOLERANCE,
                Err(e) => matches!(e, CellError::Unstable { .. } | CellError::Solve { .. }),
            };
            if retry && self.control.retry(dt) {
                continue;
            }
            let next = result.map_err(StepFailure::Cell)?;
            self.control.accept(dt, next.estimate);
            for (m, n) in meshes.iter_mut().zip(next.meshes) {
                *m = n;
            }
            for (cell, m) in meshes.iter().enumerate() {
                if let Some((vertex, z)) = m
                    .vertices()
                    .iter()
                    .map(|x| x[2])
                    .enumerate()
                    .find(|&(_, z)| z <= 0.0 || z >= self.lz)
                {
                    return Err(StepFailure::WallPenetration {
                        step,
                        time: self.control.t,
                        cell,
                        vertex,
                        z,
                    });
                }
                let change = m.area() / self.a0 - 1.0;
                if change.abs() > AREA_CHANGE_LIMIT {
                    return Err(StepFailure::AreaChange {
                        step,
                        time: self.control.t,
                        cell,
                        change,
                    });
                }
            }
            return Ok(dt);
        }
    }
}
