//! Quasi-static optical-tweezers stretching of a red blood cell (Mills et al. 2004; VALIDATION.md
//! "Optical-tweezers stretching").
//!
//! Two beads pull the Evans–Fung rest shape apart along x with total forces ±F, each spread over the
//! vertices within a contact radius of the rim's extreme points in proportion to their areas. The
//! stretched shape is the equilibrium of the Skalak membrane at fixed enclosed volume: the state where
//! the membrane's nodal forces, the bead forces and a pressure (the Lagrange multiplier of the volume)
//! balance at every vertex. It is found by FIRE (Bitzek et al. 2006), damped dynamics that needs only
//! the forces, with the volume restored along its gradient after every move; converged when the
//! largest out-of-balance vertex force is below a tolerance. Bending is left out: with κ_b ≈ 4e-3 Gs a²
//! it is a small correction to a test dominated by shear (Mills et al. fit with the shear modulus
//! alone).
//!
//! Units: a = 2.8215 µm (the Evans–Fung cell's volume-equivalent radius), Gs = 5.3 µN/m, so the force
//! unit is Gs a = 14.95 pN.

use super::{Law, Membrane, MembraneError};
use crate::geometry::error::GeometryError;
use crate::geometry::shapes::rbc;
use crate::geometry::vec3::{dot, norm, sub, Vec3};

/// The length unit a, in µm.
pub const A_UM: f64 = 2.8215;
/// The shear modulus that fits Mills et al.'s data, in µN/m.
pub const GS_UN_PER_M: f64 = 5.3;
/// The bead's contact radius on the cell, in µm (a contact diameter of 2 µm, as Mills et al. model it).
pub const CONTACT_RADIUS_UM: f64 = 1.0;

/// Why a stretch did not run or did not converge.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StretchError {
    /// An input is out of range; nothing was run.
    #[error("stretch: {field}: {reason}")]
    Input {
        /// The offending input.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The rest mesh could not be built.
    #[error("stretch: {0}")]
    Mesh(#[from] GeometryError),
    /// The membrane could not be evaluated (an inverted triangle) at this iteration.
    #[error("stretch: iteration {iteration}: {source}")]
    Membrane {
        /// The iteration.
        iteration: usize,
        /// The cause.
        source: MembraneError,
    },
    /// The iteration limit was reached before equilibrium.
    #[error("stretch: no equilibrium after {iterations} iterations (largest residual force {residual:.3e}, tolerance {tolerance:.1e})")]
    NotConverged {
        /// Iterations run.
        iterations: usize,
        /// The largest out-of-balance vertex force at the end, in Gs a.
        residual: f64,
        /// The tolerance, in Gs a.
        tolerance: f64,
    },
}

/// A stretching experiment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stretch {
    /// Total force on each bead, in pN.
    pub force_pn: f64,
    /// Skalak's area parameter C (Ks = Gs(1 + 2C)).
    pub c: f64,
    /// Mesh level of the Evans–Fung cell.
    pub level: u32,
    /// Largest out-of-balance vertex force at convergence, relative to the force per contact vertex.
    pub tolerance: f64,
    /// Iteration limit.
    pub max_iterations: usize,
}

impl Default for Stretch {
    fn default() -> Self {
        Stretch {
            force_pn: 0.0,
            c: 100.0,
            level: 3,
            tolerance: 5e-4,
            max_iterations: 400_000,
        }
    }
}

/// The stretched cell.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StretchReport {
    /// Axial diameter (extent along the pull), in µm.
    pub axial_um: f64,
    /// Transverse diameter (extent across the pull, in the cell's plane), in µm.
    pub transverse_um: f64,
    /// The same two at rest, in µm.
    pub rest_axial_um: f64,
    /// Relative area change A/A₀ − 1.
    pub area_change: f64,
    /// Relative volume change V/V₀ − 1.
    pub volume_change: f64,
    /// Contact vertices at each end.
    pub contact_vertices: usize,
    /// FIRE iterations.
    pub iterations: usize,
    /// Largest residual vertex force at the end, in Gs a.
    pub residual: f64,
    /// Vertices.
    pub vertices: usize,
    /// Wall-clock seconds.
    pub seconds: f64,
}

fn extent(x: &[Vec3], d: usize) -> f64 {
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[d]), hi.max(p[d]))
        });
    hi - lo
}

impl Stretch {
    fn check(&self) -> Result<(), StretchError> {
        let bad = |field, reason: &str| {
            Err(StretchError::Input {
                field,
                reason: reason.to_string(),
            })
        };
        if !(self.force_pn.is_finite() && (0.0..=1000.0).contains(&self.force_pn)) {
            return bad("force_pn", "must lie in 0..=1000 pN");
        }
        if !(self.c.is_finite() && self.c >= 0.0) {
            return bad("c", "must be a non-negative number");
        }
        if !(1..=5).contains(&self.level) {
            return bad("level", "must be 1 to 5");
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return bad("tolerance", "must be positive");
        }
        Ok(())
    }

    /// Runs the stretch to equilibrium.
    ///
    /// # Errors
    /// Bad input; an inverted triangle; no equilibrium within the iteration limit.
    pub fn run(&self) -> Result<StretchReport, StretchError> {
        self.check()?;
        let t0 = std::time::Instant::now();
        let rest = rbc(self.level)?;
        let membrane = Membrane::new(&rest, Law::Skalak { gs: 1.0, c: self.c });
        let n = rest.n_vertices();
        let v0 = rest.volume();
        let force = self.force_pn / (GS_UN_PER_M * A_UM);
        // Contact patches: vertices within the contact radius of the extreme points along ±x.
        let radius = CONTACT_RADIUS_UM / A_UM;
        let areas = rest.vertex_areas();
        let xs = rest.vertices();
        let mut external = vec![[0.0; 3]; n];
        let mut contacts = 0;
        for sign in [1.0, -1.0] {
            let end = xs
                .iter()
                .copied()
                .max_by(|a, b| (sign * a[0]).total_cmp(&(sign * b[0])))
                .unwrap_or([0.0; 3]);
            let patch: Vec<usize> = (0..n)
                .filter(|&j| norm(sub(xs[j], end)) <= radius)
                .collect();
            let total: f64 = patch.iter().map(|&j| areas[j]).sum();
            for &j in &patch {
                external[j][0] = sign * force * areas[j] / total;
            }
            contacts = patch.len();
        }
        let per_vertex = if force > 0.0 {
            force / contacts as f64
        } else {
            1.0
        };
        let tolerance = self.tolerance * per_vertex;
        // FIRE (Bitzek et al. 2006) with unit masses.
        let (dt0, dt_max) = (
            0.05 / (1.0 + 2.0 * self.c).sqrt(),
            0.5 / (1.0 + 2.0 * self.c).sqrt(),
        );
        let (mut dt, mut alpha, mut since_reset) = (dt0, 0.1, 0usize);
        let mut x = xs.to_vec();
        let mut v = vec![[0.0; 3]; n];
        let mut mesh = rest.clone();
        let mut residual = f64::INFINITY;
        let mut iterations = 0;
        while iterations < self.max_iterations {
            let elastic = membrane
                .forces(&x)
                .map_err(|source| StretchError::Membrane {
                    iteration: iterations,
                    source,
                })?;
            let g = mesh.volume_gradient();
            let mut f: Vec<Vec3> = (0..n)
                .map(|j| [0, 1, 2].map(|d| elastic[j][d] + external[j][d]))
                .collect();
            // The pressure: remove the force's component along the volume gradient.
            let g2: f64 = g.iter().map(|gj| dot(*gj, *gj)).sum();
            let p = f.iter().zip(&g).map(|(fj, gj)| dot(*fj, *gj)).sum::<f64>() / g2;
            for (fj, gj) in f.iter_mut().zip(&g) {
                for d in 0..3 {
                    fj[d] -= p * gj[d];
                }
            }
            residual = f.iter().map(|fj| norm(*fj)).fold(0.0, f64::max);
            if residual <= tolerance {
                break;
            }
            let power: f64 = f.iter().zip(&v).map(|(fj, vj)| dot(*fj, *vj)).sum();
            let fnorm = f.iter().map(|fj| dot(*fj, *fj)).sum::<f64>().sqrt();
            let vnorm = v.iter().map(|vj| dot(*vj, *vj)).sum::<f64>().sqrt();
            if power > 0.0 {
                for (vj, fj) in v.iter_mut().zip(&f) {
                    for d in 0..3 {
                        vj[d] = (1.0 - alpha) * vj[d] + alpha * vnorm * fj[d] / fnorm;
                    }
                }
                since_reset += 1;
                if since_reset > 5 {
                    dt = (dt * 1.1).min(dt_max);
                    alpha *= 0.99;
                }
            } else {
                v.iter_mut().for_each(|vj| *vj = [0.0; 3]);
                dt *= 0.5;
                alpha = 0.1;
                since_reset = 0;
            }
            for j in 0..n {
                for d in 0..3 {
                    v[j][d] += dt * f[j][d];
                    x[j][d] += dt * v[j][d];
                }
            }
            // Back to the rest volume along its gradient (one Newton step).
            let (restored, _) = mesh.moved(x)?.volume_restored(v0);
            x = restored;
            mesh = mesh.moved(x.clone())?;
            iterations += 1;
        }
        if residual > tolerance {
            return Err(StretchError::NotConverged {
                iterations,
                residual,
                tolerance,
            });
        }
        Ok(StretchReport {
            axial_um: extent(&x, 0) * A_UM,
            transverse_um: extent(&x, 1) * A_UM,
            rest_axial_um: extent(xs, 0) * A_UM,
            area_change: mesh.area() / rest.area() - 1.0,
            volume_change: mesh.volume() / v0 - 1.0,
            contact_vertices: contacts,
            iterations,
            residual,
            vertices: n,
            seconds: t0.elapsed().as_secs_f64(),
        })
    }
}

/// Mills et al.'s (2004) mean diameters (VALIDATION.md): (force pN, axial µm, transverse µm).
pub const MILLS_2004: [(f64, f64, f64); 4] = [
    (16.0, 9.26, 6.20),
    (47.0, 11.86, 5.07),
    (88.0, 13.77, 4.64),
    (193.0, 16.30, 4.39),
];
