//! The channel the suspension flows in: local shear rate, body velocity, nonlocal correction and the
//! RBC lift law, all as pointwise functions of the wall-normal position z (units of a and γ̇c).

use super::input::{FlowKind, LiftLaw, TheoryInput, VelocityProfile};

/// Pointwise channel fields of one theory input.
#[derive(Debug, Clone)]
pub struct Channel {
    /// Channel height Lz.
    pub lz: f64,
    /// Centerline Lz/2.
    pub half: f64,
    /// Background flow.
    pub flow: FlowKind,
    /// Nonlocal shear correction κ.
    pub kappa: f64,
    lift: LiftLaw,
    velocity: Option<VelocityProfile>,
}

/// Linear interpolation of samples, held constant beyond the ends.
fn interp(z: &[f64], u: &[f64], x: f64) -> f64 {
    let n = z.len();
    if n == 1 || x <= z[0] {
        return u[0];
    }
    if x >= z[n - 1] {
        return u[n - 1];
    }
    let hi = z.partition_point(|&a| a <= x);
    let lo = hi - 1;
    u[lo] + (u[hi] - u[lo]) * (x - z[lo]) / (z[hi] - z[lo])
}

impl Channel {
    /// The channel of a validated input.
    pub fn new(input: &TheoryInput) -> Self {
        Channel {
            lz: input.lz,
            half: 0.5 * input.lz,
            flow: input.flow,
            kappa: input.kappa_value(),
            lift: input.lift.clone(),
            velocity: input.velocity.clone(),
        }
    }

    /// Distance from the nearer wall.
    #[inline]
    fn wall_distance(&self, z: f64) -> f64 {
        if z > self.half {
            self.lz - z
        } else {
            z
        }
    }

    /// Local (center-of-mass) shear rate γ̇0(z) of the undisturbed flow.
    #[inline]
    pub fn gamma0(&self, z: f64) -> f64 {
        match self.flow {
            FlowKind::Poiseuille => (1.0 - 2.0 * z / self.lz).abs(),
            FlowKind::Shear => 1.0,
        }
    }

    /// Shear rate with the nonlocal correction, γ̇ = γ̇0 + κ/2 (seed §II.B).
    #[inline]
    pub fn gamma(&self, z: f64) -> f64 {
        self.gamma0(z) + 0.5 * self.kappa
    }

    /// Streamwise body velocity u(z).
    #[inline]
    pub fn velocity(&self, z: f64) -> f64 {
        match (&self.velocity, self.flow) {
            (Some(v), _) => interp(&v.z, &v.u, self.wall_distance(z)),
            (None, FlowKind::Poiseuille) => z * (self.lz - z) / self.lz,
            (None, FlowKind::Shear) => z,
        }
    }

    /// Local shear rate |du/dz| of the body velocity profile at z: γ̇0(z) for the undisturbed flows, the
    /// slope of the interpolated samples for a tabulated one.
    #[inline]
    pub fn velocity_shear(&self, z: f64) -> f64 {
        match &self.velocity {
            None => self.gamma0(z),
            Some(v) => {
                let zw = self.wall_distance(z);
                let n = v.z.len();
                if n < 2 {
                    return 0.0;
                }
                let hi = v.z.partition_point(|&a| a <= zw).clamp(1, n - 1);
                ((v.u[hi] - v.u[hi - 1]) / (v.z[hi] - v.z[hi - 1])).abs()
            }
        }
    }

    /// Relative velocity of a pair a distance δz apart whose displaced body starts at `z`:
    /// δu = δu0 + κ δz/2 with δu0 = |du/dz|(z) δz, the center-of-mass velocity difference to first order
    /// in δz taken at the displaced body (seed §II.B). This is the form whose small-Δ limit is
    /// F ≈ −K1(γ̇ n_A n_B)′ − K2 γ̇ n_A n_B′ of docs/references.md "Theory-solver oracles" in any
    /// shear profile.
    #[inline]
    pub fn relative_velocity(&self, z: f64, dz: f64) -> f64 {
        (self.velocity_shear(z) + 0.5 * self.kappa) * dz
    }

    /// RBC lift velocity at z on the lower half (0, L]; positive, away from the wall at z = 0.
    pub fn lift(&self, z: f64) -> f64 {
        match &self.lift {
            LiftLaw::PowerLaw { xi, alpha } => match self.flow {
                FlowKind::Poiseuille => xi * self.gamma0(z) / z.powf(*alpha),
                FlowKind::Shear => xi * (z.powf(-alpha) - (self.lz - z).powf(-alpha)),
            },
            LiftLaw::Tabulated { z: zs, u } => interp(zs, u, z),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::theory::{synthetic, FlowKind};

    #[test]
    fn poiseuille_fields() {
        let input = synthetic::input(12.0, FlowKind::Poiseuille, None);
        let c = Channel::new(&input);
        assert!((c.kappa - 2.0 / 12.0).abs() < 1e-15);
        assert!((c.gamma0(0.0) - 1.0).abs() < 1e-15);
        assert!(c.gamma0(6.0).abs() < 1e-15);
        // u' = γ̇0 for the parabola.
        let d = (c.velocity(2.0 + 1e-6) - c.velocity(2.0 - 1e-6)) / 2e-6;
        assert!((d - c.gamma0(2.0)).abs() < 1e-8);
        // At the centerline only the κ part remains.
        assert!((c.relative_velocity(6.0, 1.0) - 0.5 * c.kappa).abs() < 1e-14);
        assert!((c.relative_velocity(3.0, 2.0) - 2.0 * c.gamma(3.0)).abs() < 1e-14);
    }
}
