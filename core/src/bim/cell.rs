//! A capsule or a red blood cell (an elastic membrane around fluid of the same viscosity) in unbounded
//! simple shear or in quiescent fluid (docs/design.md "Membranes at viscosity ratio 1";
//! docs/references.md "Spherical capsule in unbounded simple shear").
//!
//! At viscosity ratio 1 the membrane moves with the fluid, and the fluid velocity is the background
//! plus the single layer of the membrane's force density (Pozrikidis 1992, §5):
//!
//! dx_i/dt = u∞(x_i) + (1/Ca) S[f](x_i),  f_j = F_j / A_j + κ_b b_j n_j,
//!
//! lengths in the rest radius a (the volume-equivalent radius of a cell), time in 1/γ̇, forces in
//! Gs a, so Ca = µγ̇a/Gs; F_j = −∂E/∂x_j are the membrane's nodal forces ([`crate::membrane`]), A_j the
//! barycentric vertex areas, b_j the Helfrich force density for unit modulus from the local fits of
//! [`crate::membrane::bending::curvatures_by_fit`] along the vertex normal n_j, κ_b in Gs a².
//! u∞ = (z, 0, 0) (flow along x, gradient along z); in quiescent fluid u∞ = 0, time is in µa/Gs and
//! Ca is 1. A red blood cell starts with its symmetry axis along the vorticity (y), so its rim turns
//! in the shear plane. The single layer is
//! [`super::single_layer::apply_local`]. Time stepping is Heun's explicit second-order method with a
//! fixed step dt = cfl · Ca · min(h_min Gs/Ks, h_min³ Gs a²/(8 κ_b)) (h_min the shortest rest edge, Ks
//! the area modulus): the stiffest in-plane mode relaxes at a rate ∝ Ks/(µ h) and the stiffest
//! bending mode at ∝ κ_b/(µ h³), so an explicit step must scale with both.
//!
//! Volume: the discrete single layer's normal velocity does not integrate to exactly zero, so left
//! alone the enclosed volume drifts at first order in the element size (measured: −9 % at level 2 and
//! −4.8 % at level 3 over 12 strain units at Ca = 0.15). After every step the vertices therefore move
//! along the volume gradient ∂V/∂x_i (a uniform normal displacement, one Newton step) back to the
//! rest volume; the largest such displacement of any step, over the shortest edge, is reported as
//! `max_volume_correction`, and `volume_change` is what remains.

use std::time::Instant;

use super::single_layer::apply_local;
use crate::geometry::error::GeometryError;
use crate::geometry::mesh::TriMesh;
use crate::geometry::shapes::{rbc, sphere};
use crate::geometry::vec3::{norm, sub, symmetric_eigen, Vec3};
use crate::membrane::bending::{curvatures_by_fit_on, TwoRings};
use crate::membrane::relax::{Fire, Relaxed};
use crate::membrane::{Law, Membrane, MembraneError};

/// The step factor, half the measured stability limit (docs/membrane.md).
pub const DEFAULT_CFL: f64 = 2.0;

/// Heun's error estimate (dt/2)|u₁ − u₀| above this fraction of the shortest rest edge stops a run as
/// unstable; a stable step is several orders of magnitude below it.
pub const UNSTABLE_FRACTION: f64 = 0.05;

/// Why a cell run did not start or did not finish.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CellError {
    /// An input is out of range; nothing was run.
    #[error("cell: {field}: {reason}")]
    Input {
        /// The offending input.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The membrane could not be evaluated (an inverted triangle) at this step.
    #[error("cell: step {step} (strain {strain:.4}): {source}")]
    Membrane {
        /// The step that failed (0 is the first).
        step: usize,
        /// γ̇t at the start of that step.
        strain: f64,
        /// The cause.
        source: MembraneError,
    },
    /// The step is unstable: the predictor and corrector velocities of Heun's method moved a vertex
    /// apart by more than [`UNSTABLE_FRACTION`] of the shortest rest edge (reduce `cfl`).
    #[error("cell: step {step} (strain {strain:.4}): unstable: predictor and corrector part by {ratio:.3} of the shortest edge at vertex {vertex}; reduce the step (cfl or dt)")]
    Unstable {
        /// The step that failed.
        step: usize,
        /// γ̇t at the start of that step.
        strain: f64,
        /// The vertex.
        vertex: usize,
        /// (dt/2)|u₁ − u₀| / h_min.
        ratio: f64,
    },
    /// The flow could not be evaluated at this step (a non-finite vertex or density, or two points
    /// that coincide modulo the periodic box).
    #[error("cell: step {step} (time {strain:.4}): flow: {source}")]
    Flow {
        /// The step that failed.
        step: usize,
        /// Time (γ̇t) at the start of that step.
        strain: f64,
        /// The cause.
        source: crate::stokes::StokesError,
    },
    /// The membrane's equilibrium at rest was not reached ([`CellRun::equilibrium`]).
    #[error("cell: no equilibrium at rest after {iterations} iterations (largest residual force {residual:.3e}, tolerance {tolerance:.1e})")]
    NoEquilibrium {
        /// Iterations run.
        iterations: usize,
        /// The largest out-of-balance nodal force at the end, in Gs a.
        residual: f64,
        /// The tolerance, in Gs a.
        tolerance: f64,
    },
    /// A linear solve of the implicit stages did not converge at this step.
    #[error("cell: step {step} (time {strain:.4}): implicit stage: {source}")]
    Solve {
        /// The step that failed.
        step: usize,
        /// Time (γ̇t) at the start of that step.
        strain: f64,
        /// The cause.
        source: crate::linalg::GmresError,
    },
    /// The moved mesh is no longer a valid surface (non-finite or degenerate) at this step.
    #[error("cell: step {step} (strain {strain:.4}): {source}")]
    Mesh {
        /// The step that failed.
        step: usize,
        /// γ̇t at the start of that step.
        strain: f64,
        /// The cause.
        source: GeometryError,
    },
}

/// The rest shape of the membrane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// A sphere of radius 1 (a capsule).
    Sphere,
    /// The Evans–Fung red blood cell, volume-equivalent radius 1, symmetry axis along y.
    Rbc,
}

/// The flow far from the cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Background {
    /// Simple shear u∞ = (z, 0, 0).
    Shear,
    /// Fluid at rest.
    Quiescent,
}

/// One cell run from its rest shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellRun {
    /// The rest shape.
    pub shape: Shape,
    /// The membrane law, moduli in units of Gs (Skalak gs = 1; neo-Hookean es = 3).
    pub law: Law,
    /// Helfrich bending modulus κ_b in Gs a² (0: none).
    pub bending: f64,
    /// The far flow.
    pub background: Background,
    /// Capillary number µγ̇a/Gs (ignored, 1, in quiescent fluid).
    pub ca: f64,
    /// Icosphere level of the mesh.
    pub level: u32,
    /// Duration: strain γ̇t in shear, t Gs/(µa) at rest.
    pub strain: f64,
    /// Step factor of the stability estimate.
    pub cfl: f64,
    /// The time integrator.
    pub integrator: Integrator,
}

/// How a cell run steps in time.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "lowercase", tag = "method")]
pub enum Integrator {
    /// [`heun_step`], at dt = cfl · Ca · min(h Gs/Ks, h³/(8κ_b)).
    Heun,
    /// [`ros2_step`] with local mobility `mobility` (in a), at dt = min(`dt`, cfl · Ca · h³/(8κ_b)):
    /// the area modulus no longer limits the step, bending still does.
    Ros2 {
        /// The local mobility m of the implicit stages, in a (µ = 1).
        mobility: f64,
        /// The largest step, in the run's time unit.
        dt: f64,
    },
}

/// The local mobility of [`Integrator::Ros2`] unless told otherwise, in a: with K_s the area modulus,
/// the explicit remainder (single layer minus m) of a dilatation mode of wavenumber q is stable for
/// dt ≤ 256 m Ca Gs/K_s at any q (its mobility 1/4q on a flat sheet), which for the cell's
/// K_s = 100 µγ̇a is dt ≤ 2.56 m: m = 0.05 allows 0.1.
pub const ROS2_MOBILITY: f64 = 0.05;

/// The red blood cell's bending modulus, 3.3e-3 Gs a² (Qi & Shaqfeh 2017, §II.C).
pub const RBC_BENDING: f64 = 3.3e-3;

impl CellRun {
    /// A red blood cell in simple shear as the seed models it: Skalak with area modulus
    /// Ks = 100 µγ̇a (C = (100 Ca − 1)/2, at least 0), bending [`RBC_BENDING`].
    pub fn rbc_in_shear(ca: f64, level: u32, strain: f64, cfl: f64) -> Self {
        CellRun {
            shape: Shape::Rbc,
            law: Law::Skalak {
                gs: 1.0,
                c: ((100.0 * ca - 1.0) / 2.0).max(0.0),
            },
            bending: RBC_BENDING,
            background: Background::Shear,
            ca,
            level,
            strain,
            cfl,
            integrator: Integrator::Heun,
        }
    }

    /// The seed's red blood cell (as [`CellRun::rbc_in_shear`] at Ca = 1: Ks = 100 Gs, bending
    /// [`RBC_BENDING`]) in quiescent fluid for `duration` µa/Gs, stepped by ROS2 at dt = 0.1 (or the
    /// bending limit, if smaller).
    pub fn rbc_at_rest(level: u32, duration: f64) -> Self {
        CellRun {
            background: Background::Quiescent,
            integrator: Integrator::Ros2 {
                mobility: ROS2_MOBILITY,
                dt: 0.1,
            },
            ..CellRun::rbc_in_shear(1.0, level, duration, DEFAULT_CFL)
        }
    }

    /// A spherical capsule without bending in simple shear.
    pub fn capsule(law: Law, ca: f64, level: u32, strain: f64, cfl: f64) -> Self {
        CellRun {
            shape: Shape::Sphere,
            law,
            bending: 0.0,
            background: Background::Shear,
            ca,
            level,
            strain,
            cfl,
            integrator: Integrator::Heun,
        }
    }
}

/// The shape of a capsule at one time.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ShapeSample {
    /// γ̇t.
    pub strain: f64,
    /// Taylor's D = (L − B)/(L + B) of the equivalent ellipsoid in the shear plane.
    pub taylor_d: f64,
    /// Angle of the long axis from the flow direction, toward the gradient, in (−π/2, π/2].
    pub inclination_rad: f64,
    /// Relative area change A/A₀ − 1.
    pub area_change: f64,
    /// Relative volume change V/V₀ − 1.
    pub volume_change: f64,
}

/// What a run produced.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CellReport {
    /// The final shape.
    pub last: ShapeSample,
    /// The smallest triangle angle at the end, in degrees (mesh quality; the rest mesh's in
    /// `rest_min_angle_deg`).
    pub min_angle_deg: f64,
    /// The smallest triangle angle of the rest mesh, in degrees.
    pub rest_min_angle_deg: f64,
    /// Largest displacement of any vertex from its rest position, rigid motion not removed.
    pub max_displacement: f64,
    /// Period of a rim marker's revolution about the centroid in the shear plane over the second half
    /// of the run (the tank-treading or tumbling period), if it turned at least half a revolution.
    pub revolution_period: Option<f64>,
    /// Largest |A/A₀ − 1| over the run.
    pub max_area_change: f64,
    /// Largest |V/V₀ − 1| over the run.
    pub max_volume_change: f64,
    /// Largest displacement of the volume correction of any step, over the shortest rest edge.
    pub max_volume_correction: f64,
    /// Largest Heun error estimate (dt/2)|u₁ − u₀| of any vertex and step, over the shortest edge.
    pub max_step_estimate: f64,
    /// The change of D over the last unit of strain (steadiness).
    pub d_change_last_unit: f64,
    /// Steps taken.
    pub steps: usize,
    /// The step.
    pub dt: f64,
    /// Vertices.
    pub vertices: usize,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// The shape every tenth of a strain unit.
    pub history: Vec<ShapeSample>,
    /// The vertices at the end (not serialized).
    #[serde(skip)]
    pub final_vertices: Vec<Vec3>,
}

/// Taylor's D and the inclination of the equivalent ellipsoid of `mesh` in the x–z plane: the
/// ellipsoid with the volume's second moment (semi-axes √(5λ/V)); of its three axes the one most
/// nearly along y is the vorticity axis, the other two give L, B and the angle.
pub fn deformation(mesh: &TriMesh) -> (f64, f64) {
    let v = mesh.volume();
    let (values, vectors) = symmetric_eigen(mesh.second_moment());
    let vort = (0..3)
        .max_by(|&i, &j| vectors[i][1].abs().total_cmp(&vectors[j][1].abs()))
        .unwrap_or(1);
    let plane: Vec<usize> = (0..3).filter(|&k| k != vort).collect();
    let (small, large) = (plane[0], plane[1]); // ascending eigenvalues
    let semi = |k: usize| (5.0 * values[k].max(0.0) / v).sqrt();
    let (l, b) = (semi(large), semi(small));
    let axis = vectors[large];
    let mut angle = axis[2].atan2(axis[0]);
    if angle > std::f64::consts::FRAC_PI_2 {
        angle -= std::f64::consts::PI;
    } else if angle <= -std::f64::consts::FRAC_PI_2 {
        angle += std::f64::consts::PI;
    }
    ((l - b) / (l + b), angle)
}

/// Gs/Ks of a law at small strain (1/(1 + 2C) for Skalak, 1/3 for neo-Hookean).
fn shear_over_area_modulus(law: Law) -> f64 {
    match law {
        Law::Skalak { c, .. } => 1.0 / (1.0 + 2.0 * c),
        Law::NeoHookean { .. } => 1.0 / 3.0,
    }
}

impl CellRun {
    fn check(&self) -> Result<(), CellError> {
        let bad = |field, reason: &str| {
            Err(CellError::Input {
                field,
                reason: reason.to_string(),
            })
        };
        if !(self.bending.is_finite() && self.bending >= 0.0) {
            return bad("bending", "must be a non-negative number");
        }
        if !(self.ca.is_finite() && self.ca > 0.0) {
            return bad("ca", "must be a positive number");
        }
        if !(self.strain.is_finite() && self.strain > 0.0 && self.strain <= 1e4) {
            return bad("strain", "must be positive and at most 10000");
        }
        if !(self.cfl.is_finite() && self.cfl > 0.0) {
            return bad("cfl", "must be a positive number");
        }
        if let Integrator::Ros2 { mobility, dt } = self.integrator {
            if !(mobility.is_finite() && mobility > 0.0) {
                return bad("mobility", "must be a positive number");
            }
            if !(dt.is_finite() && dt > 0.0) {
                return bad("dt", "must be a positive number");
            }
        }
        if !(1..=5).contains(&self.level) {
            return bad("level", "must be 1 to 5");
        }
        match self.law {
            Law::Skalak { gs, c } if !(gs > 0.0 && gs.is_finite() && c >= 0.0 && c.is_finite()) => {
                bad("c", "Skalak needs Gs > 0 and C ≥ 0")
            }
            Law::NeoHookean { es } if !(es > 0.0 && es.is_finite()) => {
                bad("law", "neo-Hookean needs Es > 0")
            }
            _ => Ok(()),
        }
    }

    fn ca(&self) -> f64 {
        match self.background {
            Background::Shear => self.ca,
            Background::Quiescent => 1.0,
        }
    }

    /// The fixed step of this run, for the rest mesh's shortest edge `h`.
    pub fn dt(&self, h: f64) -> f64 {
        let bending = if self.bending > 0.0 {
            h.powi(3) / (8.0 * self.bending)
        } else {
            f64::INFINITY
        };
        match self.integrator {
            Integrator::Heun => {
                self.cfl * self.ca() * (h * shear_over_area_modulus(self.law)).min(bending)
            }
            Integrator::Ros2 { dt, .. } => dt.min(self.cfl * self.ca() * bending),
        }
    }

    /// One step of this run's integrator.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &self,
        mesh: &TriMesh,
        dt: f64,
        h_min: f64,
        v0: f64,
        step: usize,
        time: f64,
        force: &MembraneForce,
        velocity: impl FnMut(&TriMesh) -> Result<Vec<Vec3>, CellError>,
    ) -> Result<HeunStep, CellError> {
        self.step_cells(
            std::slice::from_ref(mesh),
            dt,
            h_min,
            v0,
            step,
            time,
            force,
            one_cell(velocity),
        )
        .map(CellsStep::single)
    }

    /// One step of this run's integrator for several cells of this run's membrane moving together
    /// ([`heun_cells`], [`ros2_cells`]).
    #[allow(clippy::too_many_arguments)]
    pub fn step_cells(
        &self,
        meshes: &[TriMesh],
        dt: f64,
        h_min: f64,
        v0: f64,
        step: usize,
        time: f64,
        force: &MembraneForce,
        velocity: impl FnMut(&[TriMesh]) -> Result<Vec<Vec<Vec3>>, CellError>,
    ) -> Result<CellsStep, CellError> {
        match self.integrator {
            Integrator::Heun => heun_cells(meshes, dt, h_min, v0, step, time, velocity),
            Integrator::Ros2 { mobility, .. } => ros2_cells(
                meshes,
                dt,
                h_min,
                v0,
                step,
                time,
                force,
                mobility / self.ca(),
                velocity,
            ),
        }
    }

    fn rest_mesh(&self) -> Result<TriMesh, GeometryError> {
        rest_shape(self.shape, self.level)
    }

    /// The shape this run's membrane rests at in quiescent fluid: the rest shape relaxed at its
    /// volume ([`Fire::relax`]) until the elastic force (the rest shape being its stress-free state),
    /// the bending force and a uniform pressure balance at every vertex to `tolerance` (a nodal
    /// force, in Gs a). Without bending that is the rest shape itself; with the seed's bending and
    /// zero spontaneous curvature the Evans–Fung shape is not a bending equilibrium and moves about
    /// 1e-2 a to reach it (docs/membrane.md, "At rest").
    ///
    /// # Errors
    /// Bad input; an inverted triangle; no balance within 200 000 iterations
    /// ([`CellError::NoEquilibrium`]).
    pub fn equilibrium(&self, tolerance: f64) -> Result<Relaxed, CellError> {
        self.check()?;
        if !(tolerance.is_finite() && tolerance > 0.0) {
            return Err(CellError::Input {
                field: "tolerance",
                reason: "must be a positive number".into(),
            });
        }
        let mesh_error = |source, step| CellError::Mesh {
            step,
            strain: 0.0,
            source,
        };
        let rest = self.rest_mesh().map_err(|e| mesh_error(e, 0))?;
        let force = MembraneForce::new(&rest, self.law, self.bending);
        let ks = match self.law {
            Law::Skalak { gs, c } => gs * (1.0 + 2.0 * c),
            Law::NeoHookean { es } => es,
        };
        let fire = Fire::for_area_modulus(ks, tolerance, 200_000);
        let relaxed = fire.relax(
            &rest,
            |mesh, step| {
                let density = force.density(mesh).map_err(|source| CellError::Membrane {
                    step,
                    strain: 0.0,
                    source,
                })?;
                Ok(density
                    .iter()
                    .zip(mesh.vertex_areas())
                    .map(|(d, a)| d.map(|c| c * a))
                    .collect())
            },
            mesh_error,
        )?;
        if !relaxed.converged {
            return Err(CellError::NoEquilibrium {
                iterations: relaxed.iterations,
                residual: relaxed.residual,
                tolerance,
            });
        }
        Ok(relaxed)
    }

    /// Runs the cell from its rest shape for the requested duration.
    ///
    /// # Errors
    /// Bad input before anything runs; during the run, an inverted triangle or a broken mesh, naming
    /// the step.
    pub fn run(&self) -> Result<CellReport, CellError> {
        self.run_from(None)
    }

    /// Runs the cell from `start` (a shape of the rest mesh's connectivity, such as its
    /// [`CellRun::equilibrium`]; `None`: the rest shape), the rest shape staying the membrane's
    /// stress-free state; displacements are measured from the start.
    ///
    /// # Errors
    /// As [`CellRun::run`]; a start of another vertex count.
    pub fn run_from(&self, start: Option<&TriMesh>) -> Result<CellReport, CellError> {
        self.check()?;
        let t0 = Instant::now();
        let rest = self.rest_mesh().map_err(|source| CellError::Mesh {
            step: 0,
            strain: 0.0,
            source,
        })?;
        let force = MembraneForce::new(&rest, self.law, self.bending);
        let start = match start {
            None => rest,
            Some(s) => rest
                .moved(s.vertices().to_vec())
                .map_err(|source| CellError::Mesh {
                    step: 0,
                    strain: 0.0,
                    source,
                })?,
        };
        let (a0, v0) = (start.area(), start.volume());
        let h_min = start.quality().min_edge;
        let dt0 = self.dt(h_min);
        let steps = (self.strain / dt0).ceil() as usize;
        let dt = self.strain / steps as f64;
        let sample_every = ((0.1 / dt).round() as usize).max(1);
        let mut mesh = start.clone();
        let sample = |mesh: &TriMesh, strain: f64| {
            let (taylor_d, inclination_rad) = deformation(mesh);
            ShapeSample {
                strain,
                taylor_d,
                inclination_rad,
                area_change: mesh.area() / a0 - 1.0,
                volume_change: mesh.volume() / v0 - 1.0,
            }
        };
        let mut history = vec![sample(&mesh, 0.0)];
        // The rim marker: the vertex farthest along +x; its angle about the centroid in x–z, unwrapped.
        let marker = (0..start.n_vertices())
            .max_by(|&i, &j| start.vertices()[i][0].total_cmp(&start.vertices()[j][0]))
            .unwrap_or(0);
        let angle = |mesh: &TriMesh| {
            let c = mesh.centroid();
            let p = mesh.vertices()[marker];
            (p[2] - c[2]).atan2(p[0] - c[0])
        };
        let mut turns = vec![(0.0, angle(&mesh))];
        let (mut max_da, mut max_dv, mut max_estimate) = (0.0f64, 0.0f64, 0.0f64);
        let mut max_correction = 0.0f64;
        for step in 0..steps {
            let strain = step as f64 * dt;
            let velocity = |mesh: &TriMesh| -> Result<Vec<Vec3>, CellError> {
                let density = force.density(mesh).map_err(|source| CellError::Membrane {
                    step,
                    strain,
                    source,
                })?;
                let s = apply_local(mesh, &without_pressure(mesh, &density));
                let ca = self.ca();
                let shear = f64::from(u8::from(self.background == Background::Shear));
                Ok(mesh
                    .vertices()
                    .iter()
                    .zip(&s)
                    .map(|(x, s)| [shear * x[2] + s[0] / ca, s[1] / ca, s[2] / ca])
                    .collect())
            };
            let next = self.step(&mesh, dt, h_min, v0, step, strain, &force, velocity)?;
            max_estimate = max_estimate.max(next.estimate);
            max_correction = max_correction.max(next.correction);
            mesh = next.mesh;
            max_da = max_da.max((mesh.area() / a0 - 1.0).abs());
            max_dv = max_dv.max((mesh.volume() / v0 - 1.0).abs());
            if (step + 1) % sample_every == 0 || step + 1 == steps {
                let t = (step + 1) as f64 * dt;
                history.push(sample(&mesh, t));
                let (_, last) = turns[turns.len() - 1];
                turns.push((t, unwrapped(angle(&mesh), last)));
            }
        }
        let last = *history.last().unwrap_or(&history[0]);
        let before = history
            .iter()
            .rev()
            .find(|s| s.strain <= last.strain - 1.0 + 1e-9)
            .unwrap_or(&history[0]);
        let revolution_period = revolution_period(&turns);
        let max_displacement = mesh
            .vertices()
            .iter()
            .zip(start.vertices())
            .map(|(x, x0)| norm(sub(*x, *x0)))
            .fold(0.0, f64::max);
        Ok(CellReport {
            last,
            min_angle_deg: mesh.quality().min_angle.to_degrees(),
            rest_min_angle_deg: start.quality().min_angle.to_degrees(),
            max_displacement,
            revolution_period,
            max_area_change: max_da,
            max_volume_change: max_dv,
            max_step_estimate: max_estimate,
            max_volume_correction: max_correction,
            d_change_last_unit: last.taylor_d - before.taylor_d,
            steps,
            dt,
            vertices: start.n_vertices(),
            seconds: t0.elapsed().as_secs_f64(),
            history,
            final_vertices: mesh.vertices().to_vec(),
        })
    }
}

/// The angle `a` moved by whole turns to within half a turn of `last`.
fn unwrapped(mut a: f64, last: f64) -> f64 {
    while a - last > std::f64::consts::PI {
        a -= 2.0 * std::f64::consts::PI;
    }
    while a - last < -std::f64::consts::PI {
        a += 2.0 * std::f64::consts::PI;
    }
    a
}

/// The period of a rotation from its unwrapped angles (time, angle), measured over the second half
/// of them: `None` unless that half turns by at least half a revolution.
fn revolution_period(turns: &[(f64, f64)]) -> Option<f64> {
    let (t_a, a_a) = turns[turns.len() / 2];
    let (t_b, a_b) = turns[turns.len() - 1];
    ((a_b - a_a).abs() >= std::f64::consts::PI)
        .then(|| 2.0 * std::f64::consts::PI * (t_b - t_a) / (a_b - a_a).abs())
}

/// `density` (a force density at the vertices of the closed surface `mesh`) less the uniform
/// pressure that best fits it: p g_j/A_j with p = Σ (A_j f_j)·g_j / Σ g_j·g_j (g the volume
/// gradient, A the vertex areas). A uniform normal load drives no flow (the single layer of n
/// vanishes on a closed surface, in free space, periodic boxes and walled channels alike), but the
/// discrete single layer of one is not zero: on the red blood cell at level 2 it leaves 5e-3 of
/// p, a creep that the membrane's balance cannot stop (docs/membrane.md, "At rest"). Removing it
/// before the single layer changes the flow by that quadrature error only.
pub fn without_pressure(mesh: &TriMesh, density: &[Vec3]) -> Vec<Vec3> {
    let g = mesh.volume_gradient();
    let areas = mesh.vertex_areas();
    let g2: f64 = g
        .iter()
        .map(|gj| gj.iter().map(|c| c * c).sum::<f64>())
        .sum();
    let p = density
        .iter()
        .zip(&areas)
        .zip(&g)
        .map(|((f, a), gj)| a * (f[0] * gj[0] + f[1] * gj[1] + f[2] * gj[2]))
        .sum::<f64>()
        / g2;
    density
        .iter()
        .zip(&areas)
        .zip(&g)
        .map(|((f, a), gj)| [0, 1, 2].map(|d| f[d] - p * gj[d] / a))
        .collect()
}

/// The rest mesh of `shape` at icosphere `level`, centred at the origin; the red blood cell with its
/// symmetry axis along y.
///
/// # Errors
/// A level out of range.
pub fn rest_shape(shape: Shape, level: u32) -> Result<TriMesh, GeometryError> {
    match shape {
        Shape::Sphere => sphere(level, 1.0),
        // Symmetry axis from z to y: (x, y, z) ↦ (x, −z, y), a proper rotation.
        Shape::Rbc => rbc(level)?.mapped(|[x, y, z]| [x, -z, y]),
    }
}

/// The force density a membrane exerts on the fluid at its vertices, f_j = F_j/A_j + κ_b b_j n_j
/// (elastic nodal forces over the barycentric areas, Helfrich force along the vertex normal), with
/// the rest-state setup (reference triangles, 2-ring stencils) done once.
#[derive(Debug, Clone)]
pub struct MembraneForce {
    membrane: Membrane,
    rings: TwoRings,
    bending: f64,
    method: BendingMethod,
}

/// How the Helfrich force is discretized (docs/membrane.md, "Bending").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BendingMethod {
    /// Cubic fits over each vertex's 2-ring ([`curvatures_by_fit_on`]): the accurate force on
    /// smooth shapes, converging pointwise from level 3.
    #[default]
    Fit,
    /// The cotangent discretization ([`crate::membrane::bending::curvatures`]): not convergent at
    /// the rim, but it stays bounded where a sharpening rim makes the 2-ring fits ill-posed.
    Cotangent,
}

impl MembraneForce {
    /// The membrane of `law` with `rest` as its stress-free shape and bending modulus `bending`
    /// (Gs a²; 0 for none).
    pub fn new(rest: &TriMesh, law: Law, bending: f64) -> Self {
        MembraneForce {
            membrane: Membrane::new(rest, law),
            rings: TwoRings::new(rest),
            bending,
            method: BendingMethod::Fit,
        }
    }

    /// The same membrane with the bending force discretized by `method`.
    pub fn with_bending_method(self, method: BendingMethod) -> Self {
        MembraneForce { method, ..self }
    }

    /// The density on the deformed `mesh` (same connectivity as the rest mesh), in Gs/a.
    ///
    /// # Errors
    /// An inverted or degenerate triangle.
    pub fn density(&self, mesh: &TriMesh) -> Result<Vec<Vec3>, MembraneError> {
        let forces = self.membrane.forces(mesh.vertices())?;
        let areas = mesh.vertex_areas();
        let mut density: Vec<Vec3> = forces
            .iter()
            .zip(&areas)
            .map(|(f, a)| f.map(|c| c / a))
            .collect();
        if self.bending > 0.0 {
            let b = match self.method {
                BendingMethod::Fit => curvatures_by_fit_on(mesh, &self.rings).force,
                BendingMethod::Cotangent => crate::membrane::bending::curvatures(mesh).force,
            };
            for ((d, n), bj) in density.iter_mut().zip(mesh.vertex_normals()).zip(&b) {
                for k in 0..3 {
                    d[k] += self.bending * bj * n[k];
                }
            }
        }
        Ok(density)
    }

    /// The directional derivative of the elastic nodal forces F at `x` along `v`, by central
    /// differences with a step of 1e-6 of the largest component of `v` relative to `scale` (a length
    /// of the mesh): the in-plane stiffness that [`ros2_step`] treats implicitly.
    ///
    /// # Errors
    /// An inverted triangle at one of the two perturbed states.
    pub fn elastic_derivative(
        &self,
        x: &[Vec3],
        v: &[Vec3],
        scale: f64,
    ) -> Result<Vec<Vec3>, MembraneError> {
        let vmax = v
            .iter()
            .flat_map(|w| w.iter().map(|c| c.abs()))
            .fold(0.0, f64::max);
        if vmax == 0.0 {
            return Ok(vec![[0.0; 3]; x.len()]);
        }
        let eps = 1e-6 * scale / vmax;
        let shifted = |sign: f64| -> Vec<Vec3> {
            x.iter()
                .zip(v)
                .map(|(p, w)| [0, 1, 2].map(|d| p[d] + sign * eps * w[d]))
                .collect()
        };
        let plus = self.membrane.forces(&shifted(1.0))?;
        let minus = self.membrane.forces(&shifted(-1.0))?;
        Ok(plus
            .iter()
            .zip(&minus)
            .map(|(a, b)| [0, 1, 2].map(|d| (a[d] - b[d]) / (2.0 * eps)))
            .collect())
    }
}

/// The outcome of one [`heun_step`].
#[derive(Debug, Clone)]
pub struct HeunStep {
    /// The mesh after the step, its volume restored.
    pub mesh: TriMesh,
    /// Heun's error estimate (dt/2)·max|u₁ − u₀| over the shortest rest edge.
    pub estimate: f64,
    /// The largest displacement of the volume restoration over the shortest rest edge.
    pub correction: f64,
}

/// The outcome of one step of several cells together ([`heun_cells`], [`ros2_cells`]).
#[derive(Debug, Clone)]
pub struct CellsStep {
    /// The meshes after the step, each with its volume restored.
    pub meshes: Vec<TriMesh>,
    /// The largest error estimate of any vertex over the shortest rest edge.
    pub estimate: f64,
    /// The largest displacement of the volume restorations over the shortest rest edge.
    pub correction: f64,
}

/// A one-cell velocity in the form of the several-cell steps.
fn one_cell(
    mut velocity: impl FnMut(&TriMesh) -> Result<Vec<Vec3>, CellError>,
) -> impl FnMut(&[TriMesh]) -> Result<Vec<Vec<Vec3>>, CellError> {
    move |m| Ok(vec![velocity(&m[0])?])
}

impl CellsStep {
    fn single(self) -> HeunStep {
        let CellsStep {
            mut meshes,
            estimate,
            correction,
        } = self;
        HeunStep {
            mesh: meshes.swap_remove(0),
            estimate,
            correction,
        }
    }
}

/// One step of Heun's method for vertices moving with `velocity`, then the volume restored to `v0`
/// along ∂V/∂x: the step every cell run takes (this module's documentation). `step` and `time`
/// name the step in errors; `h_min` is the shortest rest edge.
///
/// # Errors
/// What `velocity` returns; [`CellError::Unstable`] when the estimate exceeds
/// [`UNSTABLE_FRACTION`]; [`CellError::Mesh`] when a moved mesh is not a valid surface.
pub fn heun_step(
    mesh: &TriMesh,
    dt: f64,
    h_min: f64,
    v0: f64,
    step: usize,
    time: f64,
    velocity: impl FnMut(&TriMesh) -> Result<Vec<Vec3>, CellError>,
) -> Result<HeunStep, CellError> {
    heun_cells(
        std::slice::from_ref(mesh),
        dt,
        h_min,
        v0,
        step,
        time,
        one_cell(velocity),
    )
    .map(CellsStep::single)
}

/// [`heun_step`] for cells of the same rest shape (rest volume `v0`, shortest rest edge `h_min`)
/// moving together: `velocity` gives every vertex's velocity, one list per cell, from all the cells'
/// positions. An unstable vertex is numbered through the cells in order.
///
/// # Errors
/// As [`heun_step`].
pub fn heun_cells(
    meshes: &[TriMesh],
    dt: f64,
    h_min: f64,
    v0: f64,
    step: usize,
    time: f64,
    mut velocity: impl FnMut(&[TriMesh]) -> Result<Vec<Vec<Vec3>>, CellError>,
) -> Result<CellsStep, CellError> {
    let u0 = velocity(meshes)?;
    let predictor = meshes
        .iter()
        .zip(&u0)
        .map(|(mesh, u)| moved_mesh(mesh, advanced(mesh.vertices(), u, dt), step, time))
        .collect::<Result<Vec<_>, _>>()?;
    let u1 = velocity(&predictor)?;
    let displacements: Vec<Vec<Vec3>> = u0
        .iter()
        .zip(&u1)
        .map(|(a, b)| {
            a.iter()
                .zip(b)
                .map(|(a, b)| [0, 1, 2].map(|d| 0.5 * dt * (a[d] + b[d])))
                .collect()
        })
        .collect();
    let estimates: Vec<f64> = u0
        .iter()
        .zip(&u1)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(a, b)| 0.5 * dt * norm(sub(*b, *a))))
        .collect();
    accept_cells(meshes, &displacements, &estimates, h_min, v0, step, time)
}

/// x + dt·u, vertex by vertex.
fn advanced(x: &[Vec3], u: &[Vec3], dt: f64) -> Vec<Vec3> {
    combined(x, 1.0, u, dt)
}

/// a·p + b·q, vertex by vertex.
fn combined(p: &[Vec3], a: f64, q: &[Vec3], b: f64) -> Vec<Vec3> {
    p.iter()
        .zip(q)
        .map(|(p, q)| [0, 1, 2].map(|d| a * p[d] + b * q[d]))
        .collect()
}

/// `mesh` with its vertices at `x`, or the typed error naming the step.
fn moved_mesh(mesh: &TriMesh, x: Vec<Vec3>, step: usize, time: f64) -> Result<TriMesh, CellError> {
    mesh.moved(x).map_err(|source| CellError::Mesh {
        step,
        strain: time,
        source,
    })
}

/// The end of every step: [`CellError::Unstable`] if a vertex's error estimate (numbered through
/// the cells in order) exceeds [`UNSTABLE_FRACTION`] of the shortest rest edge `h_min`, otherwise
/// every cell's vertices moved by its displacement and its volume restored to `v0`.
fn accept_cells(
    meshes: &[TriMesh],
    displacements: &[Vec<Vec3>],
    estimates: &[f64],
    h_min: f64,
    v0: f64,
    step: usize,
    time: f64,
) -> Result<CellsStep, CellError> {
    let (vertex, estimate) =
        estimates.iter().enumerate().fold(
            (0, 0.0),
            |m, (k, &e)| {
                if e > m.1 || e.is_nan() {
                    (k, e)
                } else {
                    m
                }
            },
        );
    if estimate.is_nan() || estimate > UNSTABLE_FRACTION * h_min {
        return Err(CellError::Unstable {
            step,
            strain: time,
            vertex,
            ratio: estimate / h_min,
        });
    }
    let mut largest = 0.0f64;
    let mut moved = Vec::with_capacity(meshes.len());
    for (mesh, d) in meshes.iter().zip(displacements) {
        let next = moved_mesh(mesh, combined(mesh.vertices(), 1.0, d, 1.0), step, time)?;
        let (restored, shift) = next.volume_restored(v0);
        largest = largest.max(shift);
        moved.push(moved_mesh(mesh, restored, step, time)?);
    }
    Ok(CellsStep {
        meshes: moved,
        estimate: estimate / h_min,
        correction: largest / h_min,
    })
}

/// Vertex vectors from a flat (x, y, z, x, y, z, …) array.
fn unflatten(v: &[f64]) -> Vec<Vec3> {
    v.chunks(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// γ = 1 + 1/√2 of the ROS2 method.
pub const ROS2_GAMMA: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;

/// Relative residual at which the linear solves of [`ros2_step`] stop.
pub const ROS2_SOLVE_TOLERANCE: f64 = 1e-6;

/// One step of the two-stage Rosenbrock W-method ROS2 (Verwer, Spee, Blom & Hundsdorfer 1999):
///
/// W k₁ = u(x_n),  W k₂ = u(x_n + dt k₁) − 2 k₁,  x_{n+1} = x_n + (3/2) dt k₁ + (1/2) dt k₂,
///
/// with W = I − γ dt J̃ and γ = 1 + 1/√2. A W-method is second order for any matrix J̃; here J̃ is the
/// stiff part of the velocity's Jacobian in a local approximation: J̃ v = (m/Ca)·A_j⁻¹·(∂F/∂x · v)_j,
/// the in-plane elastic forces F carried by a local mobility m (`mobility_over_ca` = m/Ca) instead of
/// the single layer. The in-plane area-dilatation modes, whose relaxation limits an explicit step to
/// dt ∝ h µ/K_s, are then damped by the implicit stages, and the step is limited by accuracy and by
/// bending. Each W solve is matrix-free GMRES to [`ROS2_SOLVE_TOLERANCE`], with
/// [`MembraneForce::elastic_derivative`] for ∂F/∂x·v. The volume is restored as in [`heun_step`];
/// the error estimate is (dt/2)·max|k₁ + k₂| (the distance to the embedded first-order solution
/// x_n + dt k₁).
///
/// # Errors
/// What `velocity` returns; a failed solve or an inverted triangle at a perturbed state
/// ([`CellError::Membrane`]); [`CellError::Unstable`] and [`CellError::Mesh`] as in [`heun_step`].
#[allow(clippy::too_many_arguments)]
pub fn ros2_step(
    mesh: &TriMesh,
    dt: f64,
    h_min: f64,
    v0: f64,
    step: usize,
    time: f64,
    force: &MembraneForce,
    mobility_over_ca: f64,
    velocity: impl FnMut(&TriMesh) -> Result<Vec<Vec3>, CellError>,
) -> Result<HeunStep, CellError> {
    ros2_cells(
        std::slice::from_ref(mesh),
        dt,
        h_min,
        v0,
        step,
        time,
        force,
        mobility_over_ca,
        one_cell(velocity),
    )
    .map(CellsStep::single)
}

/// [`ros2_step`] for cells of the same rest shape and membrane (`force`) moving together, as in
/// [`heun_cells`]. J̃ is block diagonal (each cell's own elastic stiffness through the local
/// mobility), so each cell's W systems are solved on their own.
///
/// # Errors
/// As [`ros2_step`].
#[allow(clippy::too_many_arguments)]
pub fn ros2_cells(
    meshes: &[TriMesh],
    dt: f64,
    h_min: f64,
    v0: f64,
    step: usize,
    time: f64,
    force: &MembraneForce,
    mobility_over_ca: f64,
    mut velocity: impl FnMut(&[TriMesh]) -> Result<Vec<Vec<Vec3>>, CellError>,
) -> Result<CellsStep, CellError> {
    let c = ROS2_GAMMA * dt * mobility_over_ca;
    // W⁻¹ rhs for the cell `mesh`.
    let solve = |mesh: &TriMesh, rhs: &[Vec3]| -> Result<Vec<Vec3>, CellError> {
        let x = mesh.vertices();
        let areas = mesh.vertex_areas();
        let failed = std::cell::Cell::new(None);
        let apply = |v: &[f64], out: &mut [f64]| {
            let w = unflatten(v);
            match force.elastic_derivative(x, &w, h_min) {
                Ok(df) => {
                    for (j, (o, d)) in out.chunks_mut(3).zip(&df).enumerate() {
                        for k in 0..3 {
                            o[k] = w[j][k] - c * d[k] / areas[j];
                        }
                    }
                }
                Err(e) => {
                    failed.set(Some(e));
                    out.copy_from_slice(v);
                }
            }
        };
        let b: Vec<f64> = rhs.iter().flatten().copied().collect();
        let result = crate::linalg::gmres(apply, &b, ROS2_SOLVE_TOLERANCE, 60, 600);
        if let Some(source) = failed.take() {
            return Err(CellError::Membrane {
                step,
                strain: time,
                source,
            });
        }
        let (k, _) = result.map_err(|e| CellError::Solve {
            step,
            strain: time,
            source: e,
        })?;
        Ok(unflatten(&k))
    };
    let u0 = velocity(meshes)?;
    let k1 = meshes
        .iter()
        .zip(&u0)
        .map(|(mesh, u)| solve(mesh, u))
        .collect::<Result<Vec<_>, _>>()?;
    let stage = meshes
        .iter()
        .zip(&k1)
        .map(|(mesh, k)| moved_mesh(mesh, advanced(mesh.vertices(), k, dt), step, time))
        .collect::<Result<Vec<_>, _>>()?;
    let u1 = velocity(&stage)?;
    let k2 = meshes
        .iter()
        .zip(u1.iter().zip(&k1))
        .map(|(mesh, (u, k))| solve(mesh, &combined(u, 1.0, k, -2.0)))
        .collect::<Result<Vec<_>, _>>()?;
    let displacements: Vec<Vec<Vec3>> = k1
        .iter()
        .zip(&k2)
        .map(|(a, b)| {
            a.iter()
                .zip(b)
                .map(|(a, b)| [0, 1, 2].map(|d| dt * (1.5 * a[d] + 0.5 * b[d])))
                .collect()
        })
        .collect();
    let estimates: Vec<f64> = k1
        .iter()
        .zip(&k2)
        .flat_map(|(a, b)| {
            a.iter()
                .zip(b)
                .map(|(a, b)| 0.5 * dt * norm([0, 1, 2].map(|d| a[d] + b[d])))
        })
        .collect();
    accept_cells(meshes, &displacements, &estimates, h_min, v0, step, time)
}

/// Small-deformation theory (Barthès-Biesel & Rallison 1981): D = (5/8)(3 + Gs/Ks) Ca_G, so
/// (25/12) Ca_G for neo-Hookean and Skalak C = 1, and (5/4)(2 + 3C)/(1 + 2C) Ca_G for Skalak.
pub fn small_deformation_d(law: Law, ca: f64) -> f64 {
    0.625 * (3.0 + shear_over_area_modulus(law)) * ca
}
