//! One red blood cell lifting off the wall in pressure-driven flow (seed §II.D and §III.A;
//! docs/design.md "Scenes"): the source of the theory's lift law u_lift = ξ γ̇0(z)/z^α (seed
//! eq. 12).
//!
//! The cell starts from its rest shape with its centroid at (L_x/2, L_y/2, z0) in the periodic channel
//! (L_x, L_y, L_z) whose wall z = 0 ≡ L_z is the wall grid of [`crate::bim::wall`]; the background is
//! the undisturbed Poiseuille flow u∞ = z(L_z − z)/L_z e_x (lengths in a, time in 1/γ̇c, so the wall
//! shear rate is 1 and the local one γ̇0(z) = |1 − 2z/L_z|). The membrane is the seed's: Skalak with
//! area modulus 100 µγ̇c a, bending 3.3e-3 Es a² ([`CellRun::rbc_in_shear`]), at viscosity ratio 1,
//! so the vertices move with u∞ + (1/Ca) u_ch[f] ([`crate::bim::channel`]), stepped by
//! [`heun_step`] with the membrane's stability estimate at the tier's step factor.
//!
//! Orientation at release ([`Orientation`]): by default the symmetry axis lies along the vorticity
//! (y), so the rim turns in the flow–gradient plane as in unbounded shear and the cell reaches
//! 1.38 a from its centroid toward the wall; a cell released closer than that lies flat
//! ([`Orientation::WallNormal`], half-thickness 0.46 a).
//!
//! The run stops when the centroid reaches `z_stop` (default L_z/2 − 1/2) or t* = ∫γ̇0 dt (seed eq.
//! 11, γ̇0 at the centroid, trapezoidal in time) reaches `t_star_max`. The trajectory is sampled every
//! quarter time unit; ξ and α are fitted to z(t*) after the release transient ([`fit_lift`]).

#![allow(clippy::needless_range_loop)] // 3 × 3 normal equations, indexed together

use std::time::Instant;

use crate::bim::cell::{rest_shape, CellError, Shape};
use crate::bim::wall::{WallCache, WallError};
use crate::geometry::mesh::TriMesh;
use crate::stokes::{PeriodicBox, StokesError};

use super::cells::{CellsInChannel, StepFailure, AREA_CHANGE_LIMIT};
use super::{Fidelity, Tier};

/// The box's in-plane sides (seed §II.D).
pub const DEFAULT_LATERAL: [f64; 2] = [32.0, 9.0];

/// Time between trajectory samples, in 1/γ̇c.
pub const SAMPLE_INTERVAL: f64 = 0.25;

pub use super::cells::{GROW_BELOW, MAX_STEP_HALVINGS, STEP_TOLERANCE};

/// Samples with t* below this are the release transient and are left out of the fit.
pub const FIT_SKIP_T_STAR: f64 = 2.0;

/// How the cell's symmetry axis points at release.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Orientation {
    /// Along the vorticity (y): the default.
    #[default]
    Vorticity,
    /// Along the wall normal (z): the cell lies flat on the wall.
    WallNormal,
}

impl Orientation {
    /// Whether this is the default release (for leaving it out of serialized job specs).
    pub fn is_default(&self) -> bool {
        *self == Orientation::default()
    }

    /// The cell's rest mesh `shape` (symmetry axis along y) turned to this orientation.
    ///
    /// # Errors
    /// If the turned mesh is invalid (it never is: the turn is a rotation).
    pub fn turned(self, shape: TriMesh) -> Result<TriMesh, crate::geometry::GeometryError> {
        match self {
            Orientation::Vorticity => Ok(shape),
            // Back from y to z: (x, y, z) ↦ (x, z, −y).
            Orientation::WallNormal => shape.mapped(|[x, y, z]| [x, z, -y]),
        }
    }
}

/// One lift run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiftRun {
    /// Channel height L_z, in a.
    pub lz: f64,
    /// Capillary number µγ̇c a/Es.
    pub ca: f64,
    /// Initial centroid height above the wall, in a.
    pub z0: f64,
    /// The numerical tier's name.
    pub fidelity: Fidelity,
    /// Its parameters ([`Fidelity::tier`] unless changed, for convergence studies).
    pub tier: Tier,
    /// Orientation at release.
    pub orientation: Orientation,
    /// Stop when the centroid reaches this height (default L_z/2 − 1/2).
    pub z_stop: Option<f64>,
    /// Stop at this t*.
    pub t_star_max: f64,
    /// Stop at this time, in 1/γ̇c, the last step shortened to land on it (default: none).
    pub t_max: Option<f64>,
    /// Fit seed eq. 12 only to the samples below this height (default: the whole trajectory).
    pub fit_z_max: Option<f64>,
}

impl LiftRun {
    /// A run at the tier's parameters, stopping at L_z/2 − 1/2 or t* = 400.
    pub fn new(lz: f64, ca: f64, z0: f64, fidelity: Fidelity) -> Self {
        LiftRun {
            lz,
            ca,
            z0,
            fidelity,
            tier: fidelity.tier(),
            orientation: Orientation::Vorticity,
            z_stop: None,
            t_star_max: 400.0,
            t_max: None,
            fit_z_max: None,
        }
    }
}

/// Why a lift run did not start or did not finish.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LiftError {
    /// An input is out of range; nothing was run.
    #[error("lift: {field}: {reason}")]
    Input {
        /// The offending input.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The wall could not be built.
    #[error("lift: {0}")]
    Wall(#[from] WallError),
    /// The particle-mesh sums could not be set up.
    #[error("lift: setup: {0}")]
    Setup(#[from] StokesError),
    /// The cell failed at a step (membrane, stability, mesh or flow).
    #[error("lift: {0}")]
    Cell(#[from] CellError),
    /// A vertex reached the wall.
    #[error("lift: step {step} (t {time:.4}): wall penetration: vertex {vertex} at z = {z:.4e}")]
    WallPenetration {
        /// The step that ended in the wall.
        step: usize,
        /// Time at its end.
        time: f64,
        /// The vertex.
        vertex: usize,
        /// Its height (≤ 0 or ≥ L_z).
        z: f64,
    },
    /// The cell's area left ±[`AREA_CHANGE_LIMIT`] of its rest area.
    #[error("lift: step {step} (t {time:.4}): area change {change:+.3e} beyond ±{limit:.1e}: the membrane does not hold its area here (the change goes as 1/Ks, docs/lift.md)")]
    AreaChange {
        /// The step after which it was outside.
        step: usize,
        /// Time at its end.
        time: f64,
        /// A/A₀ − 1.
        change: f64,
        /// The bound, [`AREA_CHANGE_LIMIT`].
        limit: f64,
    },
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LiftStop {
    /// The centroid reached `z_stop`.
    Height,
    /// t* reached `t_star_max`.
    TStar,
    /// The time reached `t_max`.
    Time,
}

/// The cell at one time.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LiftSample {
    /// Time, in 1/γ̇c.
    pub t: f64,
    /// t* = ∫γ̇0 dt (seed eq. 11).
    pub t_star: f64,
    /// Centroid height, in a.
    pub z: f64,
    /// Smallest vertex height (the gap to the wall), in a.
    pub gap: f64,
    /// A/A₀ − 1.
    pub area_change: f64,
    /// V/V₀ − 1.
    pub volume_change: f64,
    /// The cell's extent across the flow along the vorticity, y ([`TriMesh::extent`]), in a:
    /// its thickness (0.91 a at rest) while it rolls with its symmetry axis along y, up to
    /// about its diameter once that axis lies in the shear plane.
    pub extent_y: f64,
    /// Its extent along the gradient, z, in a.
    pub extent_z: f64,
}

/// What a lift run produced.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LiftReport {
    /// ξ of seed eq. 12 (`None` when too few samples follow the transient).
    pub xi: Option<f64>,
    /// α of seed eq. 12.
    pub alpha: Option<f64>,
    /// Root-mean-square residual of the fit in z, in a.
    pub fit_rms: Option<f64>,
    /// The correlation of the fitted ξ and α ([`LiftFit::xi_alpha_correlation`]).
    pub fit_xi_alpha_correlation: Option<f64>,
    /// Final centroid height.
    pub z_final: f64,
    /// Final time.
    pub t_final: f64,
    /// Final t*.
    pub t_star_final: f64,
    /// Why the run ended.
    pub stop: LiftStop,
    /// Steps taken.
    pub steps: usize,
    /// The largest step, in 1/γ̇c.
    pub dt: f64,
    /// The smallest step taken.
    pub min_dt: f64,
    /// Steps rejected by the stability check and retried at half the step.
    pub rejected_steps: usize,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Largest |A/A₀ − 1| over the run.
    pub area_drift: f64,
    /// Largest |V/V₀ − 1| over the run.
    pub volume_drift: f64,
    /// Smallest gap between a vertex and the wall over the run.
    pub min_gap: f64,
    /// Largest Heun error estimate over the shortest rest edge.
    pub max_step_estimate: f64,
    /// The tier's parameters.
    pub tier: Tier,
    /// Membrane vertices.
    pub vertices: usize,
    /// Wall nodes.
    pub wall_nodes: usize,
    /// The sampled trajectory.
    pub trajectory: Vec<LiftSample>,
}

/// γ̇0(z) = |1 − 2z/L_z|, the undisturbed local shear rate.
pub fn local_shear_rate(z: f64, lz: f64) -> f64 {
    (1.0 - 2.0 * z / lz).abs()
}

impl LiftRun {
    fn bad(field: &'static str, reason: impl Into<String>) -> LiftError {
        LiftError::Input {
            field,
            reason: reason.into(),
        }
    }

    /// The rest mesh in its release orientation, after every input is checked.
    fn validated_rest(&self) -> Result<TriMesh, LiftError> {
        if !(1..=4).contains(&self.tier.level) {
            return Err(Self::bad("level", "must be 1 to 4"));
        }
        let rest = self.rest(self.tier.level)?;
        self.check(&rest)?;
        Ok(rest)
    }

    fn rest(&self, level: u32) -> Result<TriMesh, LiftError> {
        let shape = rest_shape(Shape::Rbc, level).map_err(|e| Self::bad("level", e.to_string()))?;
        self.orientation
            .turned(shape)
            .map_err(|e| Self::bad("orientation", e.to_string()))
    }

    fn z_stop(&self) -> f64 {
        self.z_stop.unwrap_or(0.5 * self.lz - 0.5)
    }

    fn check(&self, rest: &TriMesh) -> Result<(), LiftError> {
        if !(self.lz.is_finite() && (4.0..=100.0).contains(&self.lz)) {
            return Err(Self::bad("lz", "must be between 4 and 100"));
        }
        if !(self.ca.is_finite() && self.ca > 0.0 && self.ca <= 20.0) {
            return Err(Self::bad("ca", "must be positive and at most 20"));
        }
        let reach = rest
            .vertices()
            .iter()
            .map(|x| x[2].abs())
            .fold(0.0, f64::max);
        if !(self.z0.is_finite() && self.z0 - reach >= 0.05) {
            return Err(Self::bad(
                "z0",
                format!(
                    "{} puts the cell within 0.05 a of the wall (it reaches {reach:.3} a from its centroid in this orientation)",
                    self.z0
                ),
            ));
        }
        let stop = self.z_stop();
        if !(stop.is_finite() && stop > 0.0 && stop <= 0.5 * self.lz) {
            return Err(Self::bad(
                "z_stop",
                format!("{stop} must lie in (0, L_z/2]"),
            ));
        }
        if let Some(z) = self.fit_z_max {
            if !(z.is_finite() && z > self.z0) {
                return Err(Self::bad("fit_z_max", format!("{z} must lie above z0")));
            }
        }
        if self.z0 >= stop {
            return Err(Self::bad(
                "z0",
                format!("{} must lie below the stop height {stop}", self.z0),
            ));
        }
        if let Some(t) = self.t_max {
            if !(t.is_finite() && t > 0.0 && t <= 1e5) {
                return Err(Self::bad("t_max", "must be positive and at most 100000"));
            }
        }
        if !(self.t_star_max.is_finite() && self.t_star_max > 0.0 && self.t_star_max <= 1e4) {
            return Err(Self::bad(
                "t_star_max",
                "must be positive and at most 10000",
            ));
        }
        let t = &self.tier;
        if !(t.dt.is_finite() && t.dt > 0.0 && t.dt <= 1.0) {
            return Err(Self::bad("dt", "must be positive and at most 1"));
        }
        if !(t.cfl.is_finite() && t.cfl > 0.0) {
            return Err(Self::bad("cfl", "must be a positive number"));
        }
        if !(t.tolerance.is_finite() && t.tolerance >= 1e-10 && t.tolerance <= 1e-2) {
            return Err(Self::bad("tolerance", "must lie in [1e-10, 1e-2]"));
        }
        let [lx, ly] = DEFAULT_LATERAL;
        if crate::bim::wall::cells_along(lx, t.wall_spacing).is_none()
            || crate::bim::wall::cells_along(ly, t.wall_spacing).is_none()
            || t.wall_spacing < 0.05
        {
            return Err(Self::bad(
                "wall_spacing",
                format!(
                    "{} must be at least 0.05 and divide {lx} and {ly}",
                    t.wall_spacing
                ),
            ));
        }
        Ok(())
    }

    /// Checks the inputs without running anything.
    ///
    /// # Errors
    /// [`LiftError::Input`] naming the first bad field.
    pub fn validate(&self) -> Result<(), LiftError> {
        self.validated_rest().map(|_| ())
    }

    /// Runs the cell, taking the wall from `walls` (built on first use for this box and tier).
    ///
    /// # Errors
    /// Bad input before anything runs; during the run, the step and cause of a failure.
    pub fn run(&self, walls: &WallCache) -> Result<LiftReport, LiftError> {
        self.run_with_progress(walls, &|_| {})
    }

    /// [`LiftRun::run`], calling `progress` with every trajectory sample as it is taken.
    ///
    /// # Errors
    /// As [`LiftRun::run`].
    pub fn run_with_progress(
        &self,
        walls: &WallCache,
        progress: &dyn Fn(&LiftSample),
    ) -> Result<LiftReport, LiftError> {
        let tier = self.tier;
        let rest = self.validated_rest()?;
        let t0 = Instant::now();
        let [lx, ly] = DEFAULT_LATERAL;
        let lz = self.lz;
        let bx = PeriodicBox::new([lx, ly, lz])?;
        let wall = walls.get(bx, tier.wall_spacing, tier.tolerance.min(1e-6))?;
        let wall_nodes = wall.nodes().len();
        let mut cells = CellsInChannel::new(wall, &tier, self.ca, &rest, 1, 0, None)?;
        let (a0, v0) = (rest.area(), rest.volume());
        let mut mesh = rest.translated([0.5 * lx, 0.5 * ly, self.z0]);
        let mut next_sample = SAMPLE_INTERVAL;
        let sample = |mesh: &TriMesh, t: f64, t_star: f64| LiftSample {
            t,
            t_star,
            z: mesh.centroid()[2],
            gap: mesh
                .vertices()
                .iter()
                .map(|x| x[2])
                .fold(f64::INFINITY, f64::min),
            area_change: mesh.area() / a0 - 1.0,
            volume_change: mesh.volume() / v0 - 1.0,
            extent_y: mesh.extent(1),
            extent_z: mesh.extent(2),
        };
        let mut trajectory = vec![sample(&mesh, 0.0, 0.0)];
        let mut t_star = 0.0;
        let (mut area_drift, mut volume_drift) = (0.0f64, 0.0f64);
        let mut min_gap = trajectory[0].gap;
        let z_stop = self.z_stop();
        let stop = loop {
            let z_before = mesh.centroid()[2];
            if z_before >= z_stop {
                break LiftStop::Height;
            }
            if t_star >= self.t_star_max {
                break LiftStop::TStar;
            }
            let limit = self.t_max.map(|t| t - cells.control.t);
            if limit.is_some_and(|l| l <= 0.0) {
                break LiftStop::Time;
            }
            let taken = cells
                .advance(std::slice::from_mut(&mut mesh), limit)
                .map_err(LiftError::from)?;
            let t = cells.control.t;
            let c = mesh.centroid();
            t_star += 0.5 * taken * (local_shear_rate(z_before, lz) + local_shear_rate(c[2], lz));
            if c[0] >= lx {
                mesh = mesh.translated([-lx * (c[0] / lx).floor(), 0.0, 0.0]);
            }
            area_drift = area_drift.max((mesh.area() / a0 - 1.0).abs());
            volume_drift = volume_drift.max((mesh.volume() / v0 - 1.0).abs());
            if t >= next_sample {
                next_sample += SAMPLE_INTERVAL;
                let s = sample(&mesh, t, t_star);
                min_gap = min_gap.min(s.gap);
                progress(&s);
                trajectory.push(s);
            }
        };
        let t = cells.control.t;
        let last = sample(&mesh, t, t_star);
        min_gap = min_gap.min(last.gap);
        if trajectory.last().map(|s| s.t) != Some(t) {
            trajectory.push(last);
        }
        let points: Vec<(f64, f64)> = trajectory
            .iter()
            .filter(|s| s.t_star >= FIT_SKIP_T_STAR && self.fit_z_max.is_none_or(|z| s.z <= z))
            .map(|s| (s.t_star, s.z))
            .collect();
        let fit = fit_lift(&points);
        Ok(LiftReport {
            xi: fit.map(|f| f.xi),
            alpha: fit.map(|f| f.alpha),
            fit_rms: fit.map(|f| f.rms),
            fit_xi_alpha_correlation: fit.map(|f| f.xi_alpha_correlation),
            z_final: last.z,
            t_final: t,
            t_star_final: t_star,
            stop,
            steps: cells.control.steps,
            dt: cells.control.dt_max,
            min_dt: cells.control.min_dt,
            rejected_steps: cells.control.rejected,
            seconds: t0.elapsed().as_secs_f64(),
            area_drift,
            volume_drift,
            min_gap,
            max_step_estimate: cells.control.max_estimate,
            tier,
            vertices: rest.n_vertices(),
            wall_nodes,
            trajectory,
        })
    }
}

impl From<StepFailure> for LiftError {
    /// A failed step of the one cell, as the lift reports it.
    fn from(e: StepFailure) -> Self {
        match e {
            StepFailure::Cell(e) => LiftError::Cell(e),
            StepFailure::WallPenetration {
                step,
                time,
                vertex,
                z,
                ..
            } => LiftError::WallPenetration {
                step,
                time,
                vertex,
                z,
            },
            StepFailure::AreaChange {
                step, time, change, ..
            } => LiftError::AreaChange {
                step,
                time,
                change,
                limit: AREA_CHANGE_LIMIT,
            },
        }
    }
}

/// A fit of seed eq. 12 to a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiftFit {
    /// ξ.
    pub xi: f64,
    /// α.
    pub alpha: f64,
    /// The fitted height at the first point.
    pub z_start: f64,
    /// Root-mean-square residual in z.
    pub rms: f64,
    /// The correlation of the fitted ξ and α, from the inverse of JᵀJ at the fit (J the Jacobian of
    /// the residuals in ξ, α, z_start): near 1 when the samples fix only a ridge ξ ≈ c z^α, so
    /// that windows of the same run give pairs far apart along it (docs/lift.md).
    pub xi_alpha_correlation: f64,
    /// The formal covariance of (ξ, α): s² (JᵀJ)⁻¹ restricted to them, s² = Σr²/(n − 3). It takes the
    /// residuals as independent noise, which the centroid's wobble is not: windows of one run spread
    /// wider ([`window_covariance`]; 5 times on the wobbling test trajectory, far more on a draft
    /// lift, docs/theory.md "Error bars").
    pub covariance: [[f64; 2]; 2],
}

/// z(t*) of dz/dt* = ξ z^{−α} from z_start at t*_0: (z_start^{α+1} + (α+1) ξ (t* − t*_0))^{1/(α+1)}.
pub fn lift_trajectory(xi: f64, alpha: f64, z_start: f64, dt_star: f64) -> f64 {
    let p = alpha + 1.0;
    (z_start.powf(p) + p * xi * dt_star).max(0.0).powf(1.0 / p)
}

/// Least-squares fit of seed eq. 12 in its integrated form to samples (t*, z): since
/// dz/dt = ξ γ̇0(z) z^{−α} and dt* = γ̇0 dt, z(t*) follows [`lift_trajectory`]; ξ, α and the starting
/// height are found by Levenberg–Marquardt from α = 1.3 and the mean slope. `None` for fewer than
/// five points, a trajectory that does not rise, or no convergence.
pub fn fit_lift(points: &[(f64, f64)]) -> Option<LiftFit> {
    if points.len() < 5 {
        return None;
    }
    let (t0, z0) = points[0];
    let (t1, z1) = points[points.len() - 1];
    if !(z1 > z0 && t1 > t0) {
        return None;
    }
    let residuals = |p: [f64; 3]| -> Vec<f64> {
        points
            .iter()
            .map(|&(t, z)| lift_trajectory(p[0], p[1], p[2], t - t0) - z)
            .collect()
    };
    let cost = |r: &[f64]| r.iter().map(|x| x * x).sum::<f64>();
    let alpha = 1.3;
    let xi = (z1.powf(alpha + 1.0) - z0.powf(alpha + 1.0)) / ((alpha + 1.0) * (t1 - t0));
    let mut p = [xi, alpha, z0];
    let mut r = residuals(p);
    let mut c = cost(&r);
    let mut lambda = 1e-3;
    // JᵀJ and Jᵀr at p, the Jacobian by central differences.
    let normal_equations = |p: [f64; 3], r: &[f64]| {
        let mut jac = vec![[0.0; 3]; points.len()];
        for k in 0..3 {
            let h = 1e-6 * p[k].abs().max(1e-3);
            let (mut a, mut b) = (p, p);
            a[k] += h;
            b[k] -= h;
            let (ra, rb) = (residuals(a), residuals(b));
            for (row, (x, y)) in jac.iter_mut().zip(ra.iter().zip(&rb)) {
                row[k] = (x - y) / (2.0 * h);
            }
        }
        let mut jtj = [[0.0; 3]; 3];
        let mut jtr = [0.0; 3];
        for (row, ri) in jac.iter().zip(r) {
            for a in 0..3 {
                jtr[a] += row[a] * ri;
                for b in 0..3 {
                    jtj[a][b] += row[a] * row[b];
                }
            }
        }
        (jtj, jtr)
    };
    for _ in 0..200 {
        let (jtj, jtr) = normal_equations(p, &r);
        let mut improved = false;
        while lambda < 1e12 {
            let mut m = jtj;
            for a in 0..3 {
                m[a][a] *= 1.0 + lambda;
            }
            let Some(step) = solve3(m, jtr.map(|x| -x)) else {
                lambda *= 10.0;
                continue;
            };
            let trial = [0, 1, 2].map(|k| p[k] + step[k]);
            if trial[0] > 0.0 && trial[2] > 0.0 && trial[1] > -0.9 {
                let rt = residuals(trial);
                let ct = cost(&rt);
                if ct < c {
                    let done = (c - ct) <= 1e-14 * c.max(1e-300);
                    p = trial;
                    r = rt;
                    c = ct;
                    lambda = (lambda * 0.3).max(1e-12);
                    improved = !done;
                    break;
                }
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let rms = (c / points.len() as f64).sqrt();
    let (jtj, _) = normal_equations(p, &r);
    let column = |k: usize| solve3(jtj, std::array::from_fn(|a| f64::from(u8::from(a == k))));
    let (c0, c1) = (column(0)?, column(1)?);
    let xi_alpha_correlation = c0[1] / (c0[0] * c1[1]).sqrt();
    let s2 = c / (points.len() as f64 - 3.0);
    let covariance = [[s2 * c0[0], s2 * c0[1]], [s2 * c1[0], s2 * c1[1]]];
    (p.iter().all(|x| x.is_finite())
        && rms.is_finite()
        && xi_alpha_correlation.is_finite()
        && covariance.iter().flatten().all(|x| x.is_finite()))
    .then_some(LiftFit {
        xi: p[0],
        alpha: p[1],
        z_start: p[2],
        rms,
        xi_alpha_correlation,
        covariance,
    })
}

/// Where a window of the fit starts and ends, as fractions of the samples' t* span:
/// starts at 0 and 1/4, ends at 1/2, 5/8, 3/4, 7/8 and 1 (ten windows).
const WINDOW_STARTS: [f64; 2] = [0.0, 0.25];
const WINDOW_ENDS: [f64; 5] = [0.5, 0.625, 0.75, 0.875, 1.0];

/// How far the fit of one trajectory moves with the window it is fitted over.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowSpread {
    /// (ξ, α) of each window whose fit has α > 0 (the law's range in the theory).
    pub fits: Vec<(f64, f64)>,
    /// Windows whose fit has α ≤ 0 (left out of the covariance) or gave none.
    pub left_out: usize,
    /// The sample covariance of (ln ξ, α) over `fits` plus the whole fit's formal one
    /// ([`LiftFit::covariance`], carried to ln ξ): the uncertainty of the law a prediction should
    /// carry, in the coordinates where the fit's ridge ξ ≈ c z^α is a straight line.
    pub covariance: [[f64; 2]; 2],
}

/// [`fit_lift`] over windows of the samples ([`WINDOW_STARTS`] × [`WINDOW_ENDS`] of their t* span):
/// the pairs lie along the fit's ridge ξ ≈ c z^α (docs/lift.md), and their covariance measures how
/// far along it one trajectory leaves the pair. `None` when the whole samples give no fit or fewer
/// than three windows give one with α > 0.
pub fn window_covariance(points: &[(f64, f64)]) -> Option<WindowSpread> {
    let whole = fit_lift(points)?;
    let (t0, t1) = (points.first()?.0, points.last()?.0);
    let span = t1 - t0;
    let mut fits = Vec::new();
    let mut left_out = 0;
    for &a in &WINDOW_STARTS {
        for &b in &WINDOW_ENDS {
            let (lo, hi) = (t0 + a * span, t0 + b * span);
            let window: Vec<(f64, f64)> = points
                .iter()
                .copied()
                .filter(|&(t, _)| t >= lo - 1e-12 * span && t <= hi + 1e-12 * span)
                .collect();
            match fit_lift(&window) {
                Some(f) if f.alpha > 0.0 => fits.push((f.xi, f.alpha)),
                _ => left_out += 1,
            }
        }
    }
    if fits.len() < 3 {
        return None;
    }
    let n = fits.len() as f64;
    let logs: Vec<(f64, f64)> = fits.iter().map(|f| (f.0.ln(), f.1)).collect();
    let (mx, ma) = (
        logs.iter().map(|f| f.0).sum::<f64>() / n,
        logs.iter().map(|f| f.1).sum::<f64>() / n,
    );
    let moment = |f: &dyn Fn(&(f64, f64)) -> f64| logs.iter().map(f).sum::<f64>() / (n - 1.0);
    let cxx = moment(&|f| (f.0 - mx).powi(2));
    let caa = moment(&|f| (f.1 - ma).powi(2));
    let cxa = moment(&|f| (f.0 - mx) * (f.1 - ma));
    // The formal covariance carried to ln ξ: d ln ξ = dξ / ξ.
    let (c, xi) = (whole.covariance, whole.xi);
    let cross = 0.5 * (c[0][1] + c[1][0]) / xi;
    Some(WindowSpread {
        covariance: [
            [cxx + c[0][0] / (xi * xi), cxa + cross],
            [cxa + cross, caa + c[1][1]],
        ],
        fits,
        left_out,
    })
}

/// Solves the 3 × 3 system m x = b by Cramer's rule; `None` if singular.
fn solve3(m: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(m);
    if !(d.abs() > 1e-300 && d.is_finite()) {
        return None;
    }
    Some(std::array::from_fn(|k| {
        let mut mk = m;
        for a in 0..3 {
            mk[a][k] = b[a];
        }
        det(mk) / d
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The model's own trajectory from z = 1.8 at ξ = 0.087, α = 1.6, sampled every half t* from
    /// t* = 2 as a run samples it: (ξ, α, the samples).
    fn model_trajectory() -> (f64, f64, Vec<(f64, f64)>) {
        let (xi, alpha, z0) = (0.087, 1.6, 1.8);
        let samples = (0..400)
            .map(|k| {
                let t = 2.0 + 0.5 * k as f64;
                (t, lift_trajectory(xi, alpha, z0, t - 2.0))
            })
            .collect();
        (xi, alpha, samples)
    }

    /// The fit recovers ξ and α from a trajectory of the model itself, sampled as a run samples it,
    /// with a small oscillation on top (the tank-treading wobble of the centroid).
    #[test]
    fn fit_recovers_the_lift_law() {
        let (xi, alpha, exact) = model_trajectory();
        let fit = fit_lift(&exact).unwrap();
        eprintln!(
            "exact: ξ {:.6} α {:.6} rms {:.2e}, ξ–α correlation {:.4}",
            fit.xi, fit.alpha, fit.rms, fit.xi_alpha_correlation
        );
        // A rise from 1.8 to about 3.4: the samples pin a ridge, not the pair.
        assert!(fit.xi_alpha_correlation > 0.99 && fit.xi_alpha_correlation <= 1.0);
        assert!((fit.xi / xi - 1.0).abs() < 1e-6 && (fit.alpha - alpha).abs() < 1e-6);
        let wobbly: Vec<(f64, f64)> = exact
            .iter()
            .map(|&(t, z)| (t, z + 0.01 * (0.7 * t).sin()))
            .collect();
        let fit = fit_lift(&wobbly).unwrap();
        eprintln!(
            "wobble 0.01 a: ξ {:.4} α {:.4} rms {:.2e}",
            fit.xi, fit.alpha, fit.rms
        );
        assert!((fit.xi / xi - 1.0).abs() < 0.05 && (fit.alpha - alpha).abs() < 0.05);
        assert!(fit_lift(&exact[..3]).is_none());
    }

    /// On the model's own trajectory every window gives the same pair and the covariance is the
    /// formal one, near zero; with the wobble on top the windows spread along the ridge (correlation
    /// near 1) and the window covariance exceeds the formal one.
    #[test]
    fn windows_of_a_wobbling_trajectory_spread_along_the_ridge() {
        let (_, _, exact) = model_trajectory();
        let w = window_covariance(&exact).unwrap();
        assert_eq!((w.fits.len(), w.left_out), (10, 0));
        assert!(w.covariance[0][0].sqrt() < 1e-6 && w.covariance[1][1].sqrt() < 1e-5);
        let wobbly: Vec<(f64, f64)> = exact
            .iter()
            .map(|&(t, z)| (t, z + 0.01 * (0.7 * t).sin()))
            .collect();
        let whole = fit_lift(&wobbly).unwrap();
        let formal = whole.covariance;
        let w = window_covariance(&wobbly).unwrap();
        let c = w.covariance;
        let rho = c[0][1] / (c[0][0] * c[1][1]).sqrt();
        eprintln!(
            "wobble: σ_ln ξ {:.2e} (formal {:.2e}), σ_α {:.2e} (formal {:.2e}), correlation {rho:.4}",
            c[0][0].sqrt(),
            formal[0][0].sqrt() / whole.xi,
            c[1][1].sqrt(),
            formal[1][1].sqrt()
        );
        assert!(c[0][0] > formal[0][0] / (whole.xi * whole.xi) && c[1][1] > formal[1][1]);
        assert!(rho > 0.9, "correlation {rho}");
    }

    /// Inputs are checked before anything runs, naming the field.
    #[test]
    fn bad_input_names_the_field() {
        let walls = WallCache::new();
        let cases = [
            (LiftRun::new(12.0, 1.0, 1.2, Fidelity::Draft), "z0"),
            (LiftRun::new(12.0, -1.0, 2.0, Fidelity::Draft), "ca"),
            (LiftRun::new(f64::NAN, 1.0, 2.0, Fidelity::Draft), "lz"),
            (LiftRun::new(12.0, 1.0, 5.8, Fidelity::Draft), "z0"),
        ];
        for (run, field) in cases {
            match run.run(&walls) {
                Err(LiftError::Input { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: {other:?}"),
            }
        }
        assert_eq!(walls.len(), 0, "no wall was built for bad input");
        // Lying flat, z0 = 1.2 is a valid start.
        let mut flat = LiftRun::new(12.0, 1.0, 1.2, Fidelity::Draft);
        flat.orientation = Orientation::WallNormal;
        flat.t_star_max = 1e-9;
        let report = flat.run(&walls).unwrap();
        assert_eq!(report.steps, 1);
    }

    /// The hard case z0 = 1.2: a cell released flat there rises off the wall, its area growing
    /// as it turns (the elastic dilation under the seed's area modulus, which goes as 1/Ks,
    /// docs/lift.md), and once the change passes 0.5 % the run stops with the typed error naming
    /// the step, not with a trajectory that would feed a fit.
    #[test]
    fn a_cell_whose_area_is_not_held_stops_the_run_naming_the_step() {
        let mut flat = LiftRun::new(12.0, 1.0, 1.2, Fidelity::Draft);
        flat.orientation = Orientation::WallNormal;
        flat.t_star_max = 10.0;
        match flat.run(&WallCache::new()) {
            Err(LiftError::AreaChange {
                step,
                time,
                change,
                limit,
            }) => {
                eprintln!(
                    "z0 = 1.2, flat: stopped at step {step} (t {time:.2}), ΔA/A {change:+.3e}"
                );
                assert_eq!(limit, AREA_CHANGE_LIMIT);
                assert!(change > limit && change < 1.2 * limit, "{change}");
                assert!(step > 100 && time > 5.0, "{step} {time}");
            }
            other => panic!("{other:?}"),
        }
    }
}
