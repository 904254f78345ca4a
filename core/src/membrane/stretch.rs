//! Quasi-static optical-tweezers stretching of a red blood cell (Mills et al. 2004;
//! docs/references.md "Optical-tweezers stretching").
//!
//! Two beads pull the Evans–Fung rest shape apart along x with total forces ±F, each spread over the
//! vertices within a contact radius of the rim's extreme points in proportion to their areas. The
//! stretched shape is the equilibrium of the Skalak membrane at fixed enclosed volume: the state where
//! the membrane's nodal forces, the bead forces and a pressure (the Lagrange multiplier of the volume)
//! balance at every vertex. It is found by FIRE ([`super::relax`]); converged when the largest
//! out-of-balance vertex force is below a tolerance. Bending is off unless asked for (Mills et
//! al. fit with the shear modulus alone); the seed's κ_b = 3.3e-3 Gs a² is not negligible here: at
//! 16 pN it shortens the axial diameter by 0.17 µm and widens the transverse one by 0.27 µm
//! (docs/membrane.md).
//!
//! Units: a = 2.8215 µm (the Evans–Fung cell's volume-equivalent radius), Gs = 5.3 µN/m, so the force
//! unit is Gs a = 14.95 pN.

use super::bending::{curvatures_by_fit_on, TwoRings};
use super::relax::Fire;
use super::{Law, Membrane, MembraneError};
use crate::geometry::error::GeometryError;
use crate::geometry::shapes::rbc;
use crate::geometry::vec3::{norm, sub, Vec3};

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
    /// Helfrich bending modulus κ_b in Gs a² (0: none), the fitted force of
    /// [`super::bending::curvatures_by_fit`] along the vertex normals.
    pub bending: f64,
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
            bending: 0.0,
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

/// The extent of the points `x` along axis `d`.
pub(crate) fn extent(x: &[Vec3], d: usize) -> f64 {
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
        if !(self.bending.is_finite() && self.bending >= 0.0) {
            return bad("bending", "must be a non-negative number");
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
        let fire = Fire::for_area_modulus(
            1.0 + 2.0 * self.c,
            self.tolerance * per_vertex,
            self.max_iterations,
        );
        let rings = TwoRings::new(&rest);
        let relaxed = fire.relax(
            &rest,
            |mesh, iteration| {
                let mut f = membrane
                    .forces(mesh.vertices())
                    .map_err(|source| StretchError::Membrane { iteration, source })?;
                if self.bending > 0.0 {
                    let b = curvatures_by_fit_on(mesh, &rings).force;
                    let (normals, areas) = (mesh.vertex_normals(), mesh.vertex_areas());
                    for j in 0..n {
                        for d in 0..3 {
                            f[j][d] += self.bending * b[j] * normals[j][d] * areas[j];
                        }
                    }
                }
                for (fj, ej) in f.iter_mut().zip(&external) {
                    for d in 0..3 {
                        fj[d] += ej[d];
                    }
                }
                Ok(f)
            },
            |e, _| StretchError::Mesh(e),
        )?;
        if !relaxed.converged {
            return Err(StretchError::NotConverged {
                iterations: relaxed.iterations,
                residual: relaxed.residual,
                tolerance: fire.tolerance,
            });
        }
        let (mesh, x) = (&relaxed.mesh, relaxed.mesh.vertices());
        Ok(StretchReport {
            axial_um: extent(x, 0) * A_UM,
            transverse_um: extent(x, 1) * A_UM,
            rest_axial_um: extent(xs, 0) * A_UM,
            area_change: mesh.area() / rest.area() - 1.0,
            volume_change: mesh.volume() / v0 - 1.0,
            contact_vertices: contacts,
            iterations: relaxed.iterations,
            residual: relaxed.residual,
            vertices: n,
            seconds: t0.elapsed().as_secs_f64(),
        })
    }
}

/// Mills et al.'s (2004) mean diameters (docs/references.md "Optical-tweezers stretching"):
/// (force pN, axial µm, transverse µm).
pub const MILLS_2004: [(f64, f64, f64); 4] = [
    (16.0, 9.26, 6.20),
    (47.0, 11.86, 5.07),
    (88.0, 13.77, 4.64),
    (193.0, 16.30, 4.39),
];
