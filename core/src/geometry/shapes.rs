//! Body shapes as maps of the unit icosphere: sphere, ellipsoid (and the platelet's oblate spheroid),
//! and the Evans–Fung biconcave RBC rest shape. Lengths in units of a = 2.82 µm unless a function says
//! otherwise.

use std::f64::consts::PI;

use super::error::GeometryError;
use super::icosphere::icosphere;
use super::mesh::TriMesh;
use super::vec3::Vec3;

/// Platelet diameter, in µm (seed §II.C: rigid oblate, 2.8 µm × 0.7 µm).
pub const PLATELET_DIAMETER_UM: f64 = 2.8;
/// Platelet thickness, in µm.
pub const PLATELET_THICKNESS_UM: f64 = 0.7;
/// The length unit a, in µm (docs/design.md "Units": RBC volume-equivalent radius).
pub const A_UM: f64 = 2.82;

fn check_positive(parameter: &'static str, value: f64) -> Result<(), GeometryError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(GeometryError::InvalidParameter {
            parameter,
            value,
            reason: "must be positive and finite",
        })
    }
}

/// Sphere of radius `r` (any length unit) centered at the origin, from the level-`level` icosphere.
///
/// # Errors
/// `r` not positive and finite, or `level` out of range.
pub fn sphere(level: u32, r: f64) -> Result<TriMesh, GeometryError> {
    check_positive("r", r)?;
    icosphere(level)?.mapped(|[x, y, z]| [r * x, r * y, r * z])
}

/// Ellipsoid x²/a² + y²/b² + z²/c² = 1 (semi-axes in any length unit) centered at the origin: the
/// icosphere stretched axis by axis. Its volume is 4πabc/3.
///
/// # Errors
/// A semi-axis not positive and finite, or `level` out of range.
pub fn ellipsoid(level: u32, a: f64, b: f64, c: f64) -> Result<TriMesh, GeometryError> {
    check_positive("a", a)?;
    check_positive("b", b)?;
    check_positive("c", c)?;
    icosphere(level)?.mapped(|[x, y, z]| [a * x, b * y, c * z])
}

/// Semi-axes (equatorial, equatorial, polar) of the platelet in units of a:
/// (1.4, 1.4, 0.35) µm / 2.82 µm.
pub fn platelet_semi_axes() -> Vec3 {
    let r = 0.5 * PLATELET_DIAMETER_UM / A_UM;
    [r, r, 0.5 * PLATELET_THICKNESS_UM / A_UM]
}

/// The platelet: an oblate spheroid with symmetry axis z and the semi-axes of
/// [`platelet_semi_axes`], in units of a. The icosphere's points are first moved toward its poles,
/// z' = sin(πz/2) on the unit sphere (a smooth, odd map), then stretched: the flat faces get finer
/// triangles and the 4:1 stretch leaves no slivers. Chosen by measurement against the plain stretch:
/// smallest angle 15° → 23°; level-3 errors of the free-space resistance
/// (`bim::reference::rigid_cases`) 3.5 % → 2.1 % broadside drag, 3.8 % → 2.6 % torque across the axis,
/// 0.54 % → 0.14 % edgewise drag; volume still converges at second order.
///
/// # Errors
/// `level` out of range.
pub fn platelet(level: u32) -> Result<TriMesh, GeometryError> {
    let [a, b, c] = platelet_semi_axes();
    icosphere(level)?.mapped(|[x, y, z]| {
        let zg = (0.5 * std::f64::consts::PI * z).sin();
        let rho = (x * x + y * y).sqrt();
        let s = if rho > 0.0 {
            (1.0 - zg * zg).max(0.0).sqrt() / rho
        } else {
            0.0
        };
        [a * x * s, b * y * s, c * zg]
    })
}

/// The Evans–Fung (1972) biconcave rest shape of a red blood cell: the surface of revolution
/// z = ±(R0/2)·√(1 − ρ²)·(C0 + C2ρ² + C4ρ⁴), ρ = r/R0 (docs/references.md "RBC rest shape").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvansFung {
    /// Rim radius R0, in µm. Default 3.91.
    pub r0: f64,
    /// C0 (dimensionless). Default 0.207161.
    pub c0: f64,
    /// C2 (dimensionless). Default 2.002558.
    pub c2: f64,
    /// C4 (dimensionless). Default −1.122762.
    pub c4: f64,
}

impl Default for EvansFung {
    fn default() -> Self {
        EvansFung {
            r0: 3.91,
            c0: 0.207161,
            c2: 2.002558,
            c4: -1.122762,
        }
    }
}

impl EvansFung {
    /// The thickness polynomial P(ρ²) = C0 + C2ρ² + C4ρ⁴.
    pub(crate) fn p(&self, rho2: f64) -> f64 {
        self.c0 + self.c2 * rho2 + self.c4 * rho2 * rho2
    }

    /// The surface point at polar angle θ ∈ [0, π] of the sphere, in the meridian plane:
    /// (r, z) = (R0 sin θ, (R0/2) cos θ · P(sin²θ)), in µm. This is the Evans–Fung surface with
    /// ρ = sin θ, √(1 − ρ²) = |cos θ|: a smooth map whose meridional spacing at the rim (θ = π/2),
    /// where z(ρ) has its square-root singularity, is about half that at the poles, so the rim is
    /// resolved.
    pub fn meridian(&self, theta: f64) -> (f64, f64) {
        let (s, c) = theta.sin_cos();
        (self.r0 * s, 0.5 * self.r0 * c * self.p(s * s))
    }

    /// Enclosed volume in µm³, closed form: V = 2πR0³ (C0/3 + 2C2/15 + 8C4/105), from
    /// ∫₀¹ ρ^{2n+1}√(1 − ρ²) dρ = B(n + 1, 3/2)/2 = 1/3, 2/15, 8/105 for n = 0, 1, 2.
    pub fn volume(&self) -> f64 {
        2.0 * PI * self.r0.powi(3) * (self.c0 / 3.0 + 2.0 * self.c2 / 15.0 + 8.0 * self.c4 / 105.0)
    }

    /// Volume-equivalent radius (3V/4π)^{1/3}, in µm (2.8214 µm for the default constants).
    pub fn equivalent_radius(&self) -> f64 {
        (3.0 * self.volume() / (4.0 * PI)).cbrt()
    }

    /// Surface area in µm², A = 2·∫₀^{π/2} 2π r(θ) |(r′, z′)(θ)| dθ, by composite Gauss–Legendre
    /// quadrature (the integrand is smooth in θ; 64 panels of 5 points reach rounding).
    pub fn area(&self) -> f64 {
        self.area_with_panels(64)
    }

    fn area_with_panels(&self, panels: usize) -> f64 {
        // 5-point Gauss–Legendre nodes and weights on [−1, 1].
        const X: [f64; 5] = [
            0.0,
            0.538_469_310_105_683_1,
            -0.538_469_310_105_683_1,
            0.906_179_845_938_664,
            -0.906_179_845_938_664,
        ];
        const W: [f64; 5] = [
            0.568_888_888_888_888_9,
            0.478_628_670_499_366_5,
            0.478_628_670_499_366_5,
            0.236_926_885_056_189_1,
            0.236_926_885_056_189_1,
        ];
        let h = 0.5 * PI / panels as f64;
        let mut sum = 0.0;
        for p in 0..panels {
            let mid = (p as f64 + 0.5) * h;
            for (x, w) in X.iter().zip(W) {
                let theta = mid + 0.5 * h * x;
                let (s, c) = theta.sin_cos();
                let r = self.r0 * s;
                let dr = self.r0 * c;
                // z = (R0/2) c P(s²); dz/dθ = (R0/2)(−s P + c · P′(s²) · 2 s c)
                let dp = self.c2 + 2.0 * self.c4 * s * s;
                let dz = 0.5 * self.r0 * (-s * self.p(s * s) + 2.0 * s * c * c * dp);
                sum += w * 0.5 * h * 2.0 * PI * r * (dr * dr + dz * dz).sqrt();
            }
        }
        2.0 * sum
    }

    /// Reduced volume 6√π V/A^{3/2} of the exact surface (0.644 for the default constants).
    pub fn reduced_volume(&self) -> f64 {
        6.0 * PI.sqrt() * self.volume() / self.area().powf(1.5)
    }

    /// The rest shape in units of its own volume-equivalent radius (so its volume is 4π/3), symmetry
    /// axis z, from the level-`level` icosphere mapped by polar angle with [`EvansFung::meridian`].
    ///
    /// # Errors
    /// Constants that do not give a positive thickness inside the rim, or `level` out of range.
    pub fn mesh(&self, level: u32) -> Result<TriMesh, GeometryError> {
        check_positive("r0", self.r0)?;
        // P(ρ²) must stay positive on [0, 1] (otherwise the two sheets cross): P is a quadratic in ρ²,
        // so check the ends and the interior extremum.
        let mut min_p = self.p(0.0).min(self.p(1.0));
        if self.c4 != 0.0 {
            let t = -self.c2 / (2.0 * self.c4);
            if (0.0..=1.0).contains(&t) {
                min_p = min_p.min(self.p(t));
            }
        }
        if min_p.is_nan() || min_p <= 0.0 {
            return Err(GeometryError::InvalidParameter {
                parameter: "c0 + c2 ρ² + c4 ρ⁴",
                value: min_p,
                reason: "the thickness polynomial must be positive for 0 ≤ ρ ≤ 1",
            });
        }
        let s = 1.0 / self.equivalent_radius();
        icosphere(level)?.mapped(|[x, y, z]| {
            let rho_xy = x.hypot(y);
            let theta = rho_xy.atan2(z);
            let (r, zz) = self.meridian(theta);
            let (cphi, sphi) = if rho_xy > 0.0 {
                (x / rho_xy, y / rho_xy)
            } else {
                (1.0, 0.0)
            };
            [s * r * cphi, s * r * sphi, s * zz]
        })
    }
}

/// The RBC rest mesh with the default Evans–Fung constants, volume-equivalent radius 1 (units of a).
///
/// # Errors
/// `level` out of range.
pub fn rbc(level: u32) -> Result<TriMesh, GeometryError> {
    EvansFung::default().mesh(level)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 1-D area quadrature has converged: 64 panels (the default) against 16 and 256 agree to
    /// 1e-13 relative (Gauss–Legendre on a smooth periodic-free integrand converges like h¹⁰).
    #[test]
    fn evans_fung_area_quadrature_is_converged() {
        let ef = EvansFung::default();
        let a64 = ef.area_with_panels(64);
        let a256 = ef.area_with_panels(256);
        let a16 = ef.area_with_panels(16);
        eprintln!("area 16/64/256 panels: {a16:.15} {a64:.15} {a256:.15}");
        assert!((a64 - a256).abs() < 1e-13 * a256);
        assert!((a16 - a256).abs() < 1e-10 * a256);
    }
}
