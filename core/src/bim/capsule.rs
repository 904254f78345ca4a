//! A capsule (an elastic membrane around fluid of the same viscosity) in unbounded simple shear
//! (DESIGN.md §3; VALIDATION.md "Spherical capsule in unbounded simple shear").
//!
//! At viscosity ratio 1 the membrane moves with the fluid, and the fluid velocity is the background
//! plus the single layer of the membrane's force density (Pozrikidis 1992, §5):
//!
//! dx_i/dt = u∞(x_i) + (1/Ca) S[f](x_i),  f_j = F_j / A_j,
//!
//! lengths in the rest radius a, time in 1/γ̇, forces in Gs a, so Ca = µγ̇a/Gs; F_j = −∂E/∂x_j are the
//! membrane's nodal forces ([`crate::membrane`]), A_j the barycentric vertex areas, u∞ = (z, 0, 0)
//! (flow along x, gradient along z, vorticity along −y). The single layer is
//! [`super::single_layer::apply_local`]. Time stepping is Heun's explicit second-order method with a
//! fixed step dt = cfl · Ca · h_min · Gs/Ks (h_min the shortest rest edge, Ks the area modulus):
//! the membrane's stiffest mode relaxes at a rate ∝ Ks/(µ h), so an explicit step must scale with it.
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
use crate::geometry::shapes::sphere;
use crate::geometry::vec3::{norm, sub, symmetric_eigen, Vec3};
use crate::membrane::{Law, Membrane, MembraneError};

/// The step factor, half the measured stability limit (docs/membrane.md).
pub const DEFAULT_CFL: f64 = 2.0;

/// Heun's error estimate (dt/2)|u₁ − u₀| above this fraction of the shortest rest edge stops a run as
/// unstable; a stable step is several orders of magnitude below it.
pub const UNSTABLE_FRACTION: f64 = 0.05;

/// Why a capsule run did not start or did not finish.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CapsuleError {
    /// An input is out of range; nothing was run.
    #[error("capsule: {field}: {reason}")]
    Input {
        /// The offending input.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The membrane could not be evaluated (an inverted triangle) at this step.
    #[error("capsule: step {step} (strain {strain:.4}): {source}")]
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
    #[error("capsule: step {step} (strain {strain:.4}): unstable: predictor and corrector part by {ratio:.3} of the shortest edge at vertex {vertex}; reduce cfl")]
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
    /// The moved mesh is no longer a valid surface (non-finite or degenerate) at this step.
    #[error("capsule: step {step} (strain {strain:.4}): {source}")]
    Mesh {
        /// The step that failed.
        step: usize,
        /// γ̇t at the start of that step.
        strain: f64,
        /// The cause.
        source: GeometryError,
    },
}

/// A spherical capsule in simple shear.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CapsuleShear {
    /// The membrane law, moduli in units of Gs (Skalak gs = 1; neo-Hookean es = 3).
    pub law: Law,
    /// Capillary number µγ̇a/Gs.
    pub ca: f64,
    /// Icosphere level of the mesh.
    pub level: u32,
    /// Total strain γ̇t.
    pub strain: f64,
    /// Step factor: dt = cfl · Ca · h_min · Gs/Ks.
    pub cfl: f64,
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
pub struct CapsuleReport {
    /// The final shape.
    pub last: ShapeSample,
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

impl CapsuleShear {
    fn check(&self) -> Result<(), CapsuleError> {
        let bad = |field, reason: &str| {
            Err(CapsuleError::Input {
                field,
                reason: reason.to_string(),
            })
        };
        if !(self.ca.is_finite() && self.ca > 0.0) {
            return bad("ca", "must be a positive number");
        }
        if !(self.strain.is_finite() && self.strain > 0.0 && self.strain <= 1e4) {
            return bad("strain", "must be positive and at most 10000");
        }
        if !(self.cfl.is_finite() && self.cfl > 0.0) {
            return bad("cfl", "must be a positive number");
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

    /// The fixed step of this run.
    pub fn dt(&self, rest: &TriMesh) -> f64 {
        self.cfl * self.ca * rest.quality().min_edge * shear_over_area_modulus(self.law)
    }

    /// Runs the capsule from its spherical rest shape to the requested strain.
    ///
    /// # Errors
    /// Bad input before anything runs; during the run, an inverted triangle or a broken mesh, naming
    /// the step.
    pub fn run(&self) -> Result<CapsuleReport, CapsuleError> {
        self.check()?;
        let t0 = Instant::now();
        let rest = sphere(self.level, 1.0).map_err(|source| CapsuleError::Mesh {
            step: 0,
            strain: 0.0,
            source,
        })?;
        let membrane = Membrane::new(&rest, self.law);
        let (a0, v0) = (rest.area(), rest.volume());
        let dt0 = self.dt(&rest);
        let steps = (self.strain / dt0).ceil() as usize;
        let dt = self.strain / steps as f64;
        let sample_every = ((0.1 / dt).round() as usize).max(1);
        let mut mesh = rest.clone();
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
        let (mut max_da, mut max_dv, mut max_estimate) = (0.0f64, 0.0f64, 0.0f64);
        let mut max_correction = 0.0f64;
        let h_min = rest.quality().min_edge;
        for step in 0..steps {
            let strain = step as f64 * dt;
            let velocity = |mesh: &TriMesh| -> Result<Vec<Vec3>, CapsuleError> {
                let forces =
                    membrane
                        .forces(mesh.vertices())
                        .map_err(|source| CapsuleError::Membrane {
                            step,
                            strain,
                            source,
                        })?;
                let areas = mesh.vertex_areas();
                let density: Vec<Vec3> = forces
                    .iter()
                    .zip(&areas)
                    .map(|(f, a)| f.map(|c| c / a))
                    .collect();
                let s = apply_local(mesh, &density);
                Ok(mesh
                    .vertices()
                    .iter()
                    .zip(&s)
                    .map(|(x, s)| [x[2] + s[0] / self.ca, s[1] / self.ca, s[2] / self.ca])
                    .collect())
            };
            let moved = |mesh: &TriMesh, x: Vec<Vec3>| {
                mesh.moved(x).map_err(|source| CapsuleError::Mesh {
                    step,
                    strain,
                    source,
                })
            };
            let u0 = velocity(&mesh)?;
            let predictor: Vec<Vec3> = mesh
                .vertices()
                .iter()
                .zip(&u0)
                .map(|(x, u)| [0, 1, 2].map(|d| x[d] + dt * u[d]))
                .collect();
            let predicted = moved(&mesh, predictor)?;
            let u1 = velocity(&predicted)?;
            let (vertex, estimate) = u0
                .iter()
                .zip(&u1)
                .map(|(a, b)| 0.5 * dt * norm(sub(*b, *a)))
                .enumerate()
                .fold((0, 0.0), |m, (k, e)| if e > m.1 { (k, e) } else { m });
            max_estimate = max_estimate.max(estimate / h_min);
            if estimate.is_nan() || estimate > UNSTABLE_FRACTION * h_min {
                return Err(CapsuleError::Unstable {
                    step,
                    strain,
                    vertex,
                    ratio: estimate / h_min,
                });
            }
            let next: Vec<Vec3> = mesh
                .vertices()
                .iter()
                .zip(u0.iter().zip(&u1))
                .map(|(x, (a, b))| [0, 1, 2].map(|d| x[d] + 0.5 * dt * (a[d] + b[d])))
                .collect();
            let mut next = next;
            let stepped = moved(&mesh, next.clone())?;
            let g = stepped.volume_gradient();
            let g2: f64 = g.iter().map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sum();
            let s = (v0 - stepped.volume()) / g2;
            let largest = g.iter().map(|v| norm(*v)).fold(0.0, f64::max) * s.abs();
            max_correction = max_correction.max(largest / h_min);
            for (x, v) in next.iter_mut().zip(&g) {
                for d in 0..3 {
                    x[d] += s * v[d];
                }
            }
            mesh = moved(&mesh, next)?;
            max_da = max_da.max((mesh.area() / a0 - 1.0).abs());
            max_dv = max_dv.max((mesh.volume() / v0 - 1.0).abs());
            if (step + 1) % sample_every == 0 || step + 1 == steps {
                history.push(sample(&mesh, (step + 1) as f64 * dt));
            }
        }
        let last = *history.last().unwrap_or(&history[0]);
        let before = history
            .iter()
            .rev()
            .find(|s| s.strain <= last.strain - 1.0 + 1e-9)
            .unwrap_or(&history[0]);
        Ok(CapsuleReport {
            last,
            max_area_change: max_da,
            max_volume_change: max_dv,
            max_step_estimate: max_estimate,
            max_volume_correction: max_correction,
            d_change_last_unit: last.taylor_d - before.taylor_d,
            steps,
            dt,
            vertices: rest.n_vertices(),
            seconds: t0.elapsed().as_secs_f64(),
            history,
        })
    }
}

/// Small-deformation theory (Barthès-Biesel & Rallison 1981): D = (5/8)(3 + Gs/Ks) Ca_G, so
/// (25/12) Ca_G for neo-Hookean and Skalak C = 1, and (5/4)(2 + 3C)/(1 + 2C) Ca_G for Skalak.
pub fn small_deformation_d(law: Law, ca: f64) -> f64 {
    0.625 * (3.0 + shear_over_area_modulus(law)) * ca
}
