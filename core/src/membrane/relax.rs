//! Equilibrium shapes of a closed membrane at fixed enclosed volume, by FIRE (Bitzek et al. 2006):
//! damped dynamics that needs only the nodal forces, not an energy, so it also finds the balance of a
//! force that is not a gradient (the fitted Helfrich force of [`super::bending`], the beads of
//! [`super::stretch`]).
//!
//! At each iteration the force's component along the volume gradient is removed (the pressure, the
//! Lagrange multiplier of the volume), the vertices move by one FIRE step, and the volume is put back
//! along its gradient (one Newton step). Converged when the largest out-of-balance vertex force is at
//! most the tolerance.

use crate::geometry::error::GeometryError;
use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::{dot, norm, Vec3};

/// FIRE's settings: the nodal forces' units set those of the tolerance; the steps are in the same
/// (unit-mass) time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fire {
    /// First step.
    pub dt0: f64,
    /// Largest step.
    pub dt_max: f64,
    /// Largest out-of-balance vertex force at convergence.
    pub tolerance: f64,
    /// Iteration limit.
    pub max_iterations: usize,
}

/// Where [`Fire::relax`] stopped.
#[derive(Debug, Clone)]
pub struct Relaxed {
    /// The last shape (the equilibrium when `converged`).
    pub mesh: TriMesh,
    /// Iterations run.
    pub iterations: usize,
    /// The largest out-of-balance vertex force of `mesh`, pressure removed.
    pub residual: f64,
    /// The pressure of `mesh`: the multiplier of the volume gradient that was removed.
    pub pressure: f64,
    /// Whether the residual reached the tolerance within the iteration limit.
    pub converged: bool,
}

impl Fire {
    /// FIRE steps scaled to a membrane of area modulus `ks` (in the force's units per length):
    /// its stiffest mode limits the step as 1/√ks.
    pub fn for_area_modulus(ks: f64, tolerance: f64, max_iterations: usize) -> Self {
        Fire {
            dt0: 0.05 / ks.sqrt(),
            dt_max: 0.5 / ks.sqrt(),
            tolerance,
            max_iterations,
        }
    }

    /// Relaxes `start` to the balance of `forces` (nodal forces on a shape with the start's
    /// connectivity; `iteration` is passed for error reports) at the start's volume.
    ///
    /// # Errors
    /// What `forces` returns; a mesh that stops being a valid surface, as `mesh_error` makes it of
    /// the cause and the iteration.
    pub fn relax<E>(
        &self,
        start: &TriMesh,
        mut forces: impl FnMut(&TriMesh, usize) -> Result<Vec<Vec3>, E>,
        mesh_error: impl Fn(GeometryError, usize) -> E,
    ) -> Result<Relaxed, E> {
        let n = start.n_vertices();
        let v0 = start.volume();
        let (mut dt, mut alpha, mut since_reset) = (self.dt0, 0.1, 0usize);
        let mut v = vec![[0.0; 3]; n];
        let mut mesh = start.clone();
        let mut iterations = 0;
        let (residual, pressure) = loop {
            let mut f = forces(&mesh, iterations)?;
            let g = mesh.volume_gradient();
            let g2: f64 = g.iter().map(|gj| dot(*gj, *gj)).sum();
            let pressure = f.iter().zip(&g).map(|(fj, gj)| dot(*fj, *gj)).sum::<f64>() / g2;
            for (fj, gj) in f.iter_mut().zip(&g) {
                for d in 0..3 {
                    fj[d] -= pressure * gj[d];
                }
            }
            // NaN-propagating: a non-finite force never passes for balance (it moves the mesh to a
            // non-finite vertex, which `moved` refuses).
            let residual = f.iter().map(|fj| norm(*fj)).fold(0.0, |m: f64, x| {
                if m.is_nan() || x.is_nan() {
                    f64::NAN
                } else {
                    m.max(x)
                }
            });
            if residual <= self.tolerance || iterations >= self.max_iterations {
                break (residual, pressure);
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
                    dt = (dt * 1.1).min(self.dt_max);
                    alpha *= 0.99;
                }
            } else {
                v.iter_mut().for_each(|vj| *vj = [0.0; 3]);
                dt *= 0.5;
                alpha = 0.1;
                since_reset = 0;
            }
            let mut x = mesh.vertices().to_vec();
            for j in 0..n {
                for d in 0..3 {
                    v[j][d] += dt * f[j][d];
                    x[j][d] += dt * v[j][d];
                }
            }
            let at = |e| mesh_error(e, iterations);
            let (restored, _) = mesh.moved(x).map_err(at)?.volume_restored(v0);
            mesh = mesh.moved(restored).map_err(at)?;
            iterations += 1;
        };
        Ok(Relaxed {
            converged: residual <= self.tolerance,
            mesh,
            iterations,
            residual,
            pressure,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::shapes::sphere;

    fn fire() -> Fire {
        Fire::for_area_modulus(1.0, 1e-10, 1000)
    }

    /// No force: balanced at once, the start unchanged.
    #[test]
    fn a_force_free_shape_is_its_own_equilibrium() {
        let start = sphere(1, 1.0).unwrap();
        let r = fire()
            .relax(
                &start,
                |m, _| Ok::<_, GeometryError>(vec![[0.0; 3]; m.n_vertices()]),
                |e, _| e,
            )
            .unwrap();
        assert!(r.converged && r.iterations == 0 && r.residual == 0.0);
        assert_eq!(r.mesh.vertices(), start.vertices());
    }

    /// A uniform pressure alone is balanced by the volume's multiplier, and found as it.
    #[test]
    fn a_uniform_pressure_is_balanced_by_the_volume() {
        let start = sphere(2, 1.0).unwrap();
        let r = fire()
            .relax(
                &start,
                |m, _| {
                    Ok::<_, GeometryError>(
                        m.volume_gradient()
                            .iter()
                            .map(|g| g.map(|c| 0.3 * c))
                            .collect(),
                    )
                },
                |e, _| e,
            )
            .unwrap();
        assert!(r.converged && r.iterations == 0);
        assert!((r.pressure - 0.3).abs() < 1e-12, "{}", r.pressure);
    }

    /// A non-finite force is not taken for balance: the run stops with the mesh error of the
    /// iteration that met it.
    #[test]
    fn a_non_finite_force_stops_the_relaxation() {
        let start = sphere(1, 1.0).unwrap();
        let r = fire().relax(
            &start,
            |m, _| Ok::<_, (GeometryError, usize)>(vec![[f64::NAN; 3]; m.n_vertices()]),
            |e, k| (e, k),
        );
        match r {
            Err((GeometryError::NonFiniteVertex { .. }, 0)) => {}
            other => panic!("{other:?}"),
        }
    }
}
