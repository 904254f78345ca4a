//! Membrane elasticity of red blood cells and capsules on linear triangles (docs/design.md
//! "Membrane").
//!
//! Owns: the in-plane constitutive laws (Skalak, and the neo-Hookean law of capsule benchmarks) as
//! energy densities per reference area W(I1, I2) of the strain invariants I1 = λ1² + λ2² − 2,
//! I2 = λ1²λ2² − 1, and the nodal forces of a mesh deformed from its stress-free reference: minus the
//! gradient of the discrete energy E = Σ_t A_t⁰ W(I1_t, I2_t), each triangle's invariants taken
//! from its metric, I1 + 2 = tr(G⁻¹g), I2 + 1 = det g / det G (G and g the reference and current
//! Gram matrices of two edges). Nothing here knows about flow.

use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::{dot, sub, Vec3};

pub mod bending;
pub mod relax;
pub mod stretch;

#[cfg(test)]
mod tests;

/// An in-plane constitutive law, with its moduli.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Law {
    /// Skalak et al. (1973): W = (Gs/4)[(I1² + 2I1 − 2I2) + C I2²]; area modulus Gs(1 + 2C).
    Skalak {
        /// Shear modulus Gs.
        gs: f64,
        /// Area-dilatation parameter C.
        c: f64,
    },
    /// Neo-Hookean (Pozrikidis' convention): W = (Es/6)[λ1² + λ2² + 1/(λ1²λ2²) − 3], Es = 3Gs.
    NeoHookean {
        /// Modulus Es.
        es: f64,
    },
}

impl Law {
    /// Energy per reference area.
    pub fn energy(&self, i1: f64, i2: f64) -> f64 {
        match *self {
            Law::Skalak { gs, c } => 0.25 * gs * (i1 * i1 + 2.0 * i1 - 2.0 * i2 + c * i2 * i2),
            Law::NeoHookean { es } => es / 6.0 * (i1 - 1.0 + 1.0 / (1.0 + i2)),
        }
    }

    /// (∂W/∂I1, ∂W/∂I2).
    pub fn derivatives(&self, i1: f64, i2: f64) -> (f64, f64) {
        match *self {
            Law::Skalak { gs, c } => (0.5 * gs * (i1 + 1.0), 0.5 * gs * (c * i2 - 1.0)),
            Law::NeoHookean { es } => (es / 6.0, -es / 6.0 / (1.0 + i2).powi(2)),
        }
    }

    /// The principal Cauchy tensions (T1, T2) = ((1/λ2)∂W/∂λ1, (1/λ1)∂W/∂λ2), force per current
    /// length, of the principal stretches λ1, λ2.
    pub fn tensions(&self, l1: f64, l2: f64) -> (f64, f64) {
        let i1 = l1 * l1 + l2 * l2 - 2.0;
        let i2 = l1 * l1 * l2 * l2 - 1.0;
        let (w1, w2) = self.derivatives(i1, i2);
        // ∂W/∂λ1 = 2λ1 W_I1 + 2λ1λ2² W_I2.
        let dl1 = 2.0 * l1 * w1 + 2.0 * l1 * l2 * l2 * w2;
        let dl2 = 2.0 * l2 * w1 + 2.0 * l2 * l1 * l1 * w2;
        (dl1 / l2, dl2 / l1)
    }
}

impl Law {
    /// Uniaxial tension in closed form (docs/references.md "Uniaxial tension"): the transverse
    /// stretch λ2 at which T2 = 0 and the tension T1, for the axial stretch λ1. Skalak:
    /// λ2² = (1 + Cλ1²)/(1 + Cλ1⁴), T1 = Gs(λ1/λ2)[λ1² − 1 + Cλ2²(λ1²λ2² − 1)]; neo-Hookean:
    /// λ2 = λ1^(−1/2), T1 = Es/(3λ1λ2)(λ1² − 1/(λ1λ2)²).
    pub fn uniaxial(&self, l1: f64) -> (f64, f64) {
        match *self {
            Law::Skalak { gs, c } => {
                let l2 = ((1.0 + c * l1 * l1) / (1.0 + c * l1.powi(4))).sqrt();
                let t1 = gs * l1 / l2 * (l1 * l1 - 1.0 + c * l2 * l2 * (l1 * l1 * l2 * l2 - 1.0));
                (l2, t1)
            }
            Law::NeoHookean { es } => {
                let l2 = l1.powf(-0.5);
                (
                    l2,
                    es / (3.0 * l1 * l2) * (l1 * l1 - 1.0 / (l1 * l2).powi(2)),
                )
            }
        }
    }
}

/// The tensions (T1, T2) of the discrete law on a unit square of two triangles stretched by
/// diag(λ1, λ2): the forces on its right and top edges, T1 = −F_x/λ2, T2 = −F_y/λ1 (a test of the
/// discrete forces against [`Law::tensions`] and [`Law::uniaxial`]).
pub fn patch_tensions(law: Law, l1: f64, l2: f64) -> (f64, f64) {
    let rest: Vec<Vec3> = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let tris = vec![[0, 1, 2], [0, 2, 3]];
    let m = Membrane::from_parts(&rest, &tris, law);
    let x: Vec<Vec3> = rest.iter().map(|p| [l1 * p[0], l2 * p[1], 0.0]).collect();
    // The stretched square has positive area: forces cannot fail.
    let f = m.forces(&x).unwrap_or_else(|_| vec![[f64::NAN; 3]; 4]);
    let fx_right = f[1][0] + f[2][0];
    let fy_top = f[2][1] + f[3][1];
    (-fx_right / l2, -fy_top / l1)
}

/// Why a membrane could not be set up or evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MembraneError {
    /// The current mesh does not have the reference's vertices and triangles.
    #[error("membrane: the current mesh has {current} vertices, the reference {reference}")]
    Mismatch {
        /// Current vertex count.
        current: usize,
        /// Reference vertex count.
        reference: usize,
    },
    /// A triangle has turned inside out or degenerated (det g ≤ 0).
    #[error("membrane: triangle {triangle} is degenerate or inverted (area ratio {ratio:e})")]
    Inverted {
        /// Triangle index.
        triangle: usize,
        /// Current over reference area, squared.
        ratio: f64,
    },
}

/// The stress-free reference of a membrane: per triangle, its area and the inverse Gram matrix of
/// its two edges from vertex 0.
#[derive(Debug, Clone)]
pub struct Membrane {
    law: Law,
    triangles: Vec<[usize; 3]>,
    n_vertices: usize,
    /// Per triangle: reference area A⁰, inverse Gram matrix (G⁻¹)_ab, det G.
    reference: Vec<(f64, [[f64; 2]; 2], f64)>,
}

impl Membrane {
    /// The membrane whose rest shape is `rest`.
    pub fn new(rest: &TriMesh, law: Law) -> Self {
        Self::from_parts(rest.vertices(), rest.triangles(), law)
    }

    /// The membrane of any triangulated surface, closed or not (its rest positions and triangles).
    pub fn from_parts(xs: &[Vec3], triangles: &[[usize; 3]], law: Law) -> Self {
        let reference = triangles
            .iter()
            .map(|t| {
                let e1 = sub(xs[t[1]], xs[t[0]]);
                let e2 = sub(xs[t[2]], xs[t[0]]);
                let g = [[dot(e1, e1), dot(e1, e2)], [dot(e1, e2), dot(e2, e2)]];
                let det = g[0][0] * g[1][1] - g[0][1] * g[1][0];
                let inv = [
                    [g[1][1] / det, -g[0][1] / det],
                    [-g[1][0] / det, g[0][0] / det],
                ];
                (0.5 * det.sqrt(), inv, det)
            })
            .collect();
        Membrane {
            law,
            triangles: triangles.to_vec(),
            n_vertices: xs.len(),
            reference,
        }
    }

    /// The law.
    pub fn law(&self) -> Law {
        self.law
    }

    fn invariants(
        &self,
        t: usize,
        e1: Vec3,
        e2: Vec3,
    ) -> Result<(f64, f64, [[f64; 2]; 2]), MembraneError> {
        let (_, inv, det0) = self.reference[t];
        let g = [[dot(e1, e1), dot(e1, e2)], [dot(e1, e2), dot(e2, e2)]];
        let det = g[0][0] * g[1][1] - g[0][1] * g[1][0];
        let ratio = det / det0;
        if !(ratio > 1e-12 && ratio.is_finite()) {
            return Err(MembraneError::Inverted { triangle: t, ratio });
        }
        let tr =
            inv[0][0] * g[0][0] + inv[0][1] * g[1][0] + inv[1][0] * g[0][1] + inv[1][1] * g[1][1];
        Ok((tr - 2.0, ratio - 1.0, g))
    }

    /// The elastic energy of the membrane at positions `x`.
    ///
    /// # Errors
    /// A vertex count that does not match, or an inverted triangle.
    pub fn energy(&self, x: &[Vec3]) -> Result<f64, MembraneError> {
        self.check(x)?;
        let mut e = 0.0;
        for (t, tri) in self.triangles.iter().enumerate() {
            let e1 = sub(x[tri[1]], x[tri[0]]);
            let e2 = sub(x[tri[2]], x[tri[0]]);
            let (i1, i2, _) = self.invariants(t, e1, e2)?;
            e += self.reference[t].0 * self.law.energy(i1, i2);
        }
        Ok(e)
    }

    /// The nodal forces −∂E/∂x at positions `x` (the force the membrane exerts on its vertices; on
    /// the fluid it is the same).
    ///
    /// # Errors
    /// A vertex count that does not match, or an inverted triangle.
    pub fn forces(&self, x: &[Vec3]) -> Result<Vec<Vec3>, MembraneError> {
        self.check(x)?;
        let mut f = vec![[0.0; 3]; x.len()];
        for (t, tri) in self.triangles.iter().enumerate() {
            let e = [sub(x[tri[1]], x[tri[0]]), sub(x[tri[2]], x[tri[0]])];
            let (i1, i2, g) = self.invariants(t, e[0], e[1])?;
            let (a0, inv, det0) = self.reference[t];
            let (w1, w2) = self.law.derivatives(i1, i2);
            // ∂I1/∂e_a = 2 Σ_b (G⁻¹)_ab e_b; ∂I2/∂e_1 = 2(g22 e1 − g12 e2)/det G, and symmetrically.
            let di2 = [
                [0, 1, 2].map(|d| 2.0 * (g[1][1] * e[0][d] - g[0][1] * e[1][d]) / det0),
                [0, 1, 2].map(|d| 2.0 * (g[0][0] * e[1][d] - g[0][1] * e[0][d]) / det0),
            ];
            for a in 0..2 {
                for d in 0..3 {
                    let di1 = 2.0 * (inv[a][0] * e[0][d] + inv[a][1] * e[1][d]);
                    let de = a0 * (w1 * di1 + w2 * di2[a][d]);
                    // e_a = x_{a+1} − x_0.
                    f[tri[a + 1]][d] -= de;
                    f[tri[0]][d] += de;
                }
            }
        }
        Ok(f)
    }

    fn check(&self, x: &[Vec3]) -> Result<(), MembraneError> {
        if x.len() != self.n_vertices {
            return Err(MembraneError::Mismatch {
                current: x.len(),
                reference: self.n_vertices,
            });
        }
        Ok(())
    }
}
