//! The uniform P1 mesh on the half channel [z0, L] (L = Lz/2, the centerline) and its basis.
//!
//! Profiles are symmetric about the centerline, so a position beyond L is folded back to 2L − z before
//! the hat functions are evaluated; positions below z0 (inside the wall, or closer than a body's center
//! can come) carry no density.

/// Gauss–Legendre nodes and weights on [0, 1].
pub(crate) fn gauss_unit(n: usize) -> &'static [(f64, f64)] {
    const G2: [(f64, f64); 2] = [
        (0.211_324_865_405_187_1, 0.5),
        (0.788_675_134_594_812_9, 0.5),
    ];
    const G4: [(f64, f64); 4] = [
        (0.069_431_844_202_973_71, 0.173_927_422_568_726_9),
        (0.330_009_478_207_571_9, 0.326_072_577_431_273_1),
        (0.669_990_521_792_428_1, 0.326_072_577_431_273_1),
        (0.930_568_155_797_026_3, 0.173_927_422_568_726_9),
    ];
    match n {
        2 => &G2,
        4 => &G4,
        _ => panic!("gauss_unit: only 2 and 4 points are tabulated"),
    }
}

/// Quadrature points (z, w) on [0, b] for integrands singular at z = 0 (the lift's z^−α): 4-point
/// Gauss on the subintervals [b 2^−(k+1), b 2^−k], k < 40; the rest, [0, b 2^−40], is ignored.
pub(crate) fn wall_graded_rule(b: f64) -> Vec<(f64, f64)> {
    let mut pts = Vec::with_capacity(40 * 4);
    for k in 0..40 {
        let hi = b * 0.5f64.powi(k);
        let lo = 0.5 * hi;
        for &(x, w) in gauss_unit(4) {
            pts.push((lo + (hi - lo) * x, (hi - lo) * w));
        }
    }
    pts
}

/// ∫_a^b f by 4-point Gauss–Legendre.
pub(crate) fn gauss4(f: impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
    gauss_unit(4)
        .iter()
        .map(|&(x, w)| (b - a) * w * f(a + (b - a) * x))
        .sum()
}

/// A mesh of `n` linear elements on [z0, center]: uniform, or graded geometrically toward z0.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// First node: 0 for RBCs (the wall), a trace body's closest center approach otherwise.
    pub z0: f64,
    /// Last node: the centerline L = Lz/2.
    pub center: f64,
    /// Number of elements.
    pub n: usize,
    /// Nominal (largest) element size.
    pub h: f64,
    nodes: Vec<f64>,
    uniform: bool,
}

impl Mesh {
    /// The uniform mesh whose element size is closest to `target_h` (at least 4 elements).
    pub fn new(z0: f64, center: f64, target_h: f64) -> Self {
        let n = (((center - z0) / target_h).round() as usize).max(4);
        let h = (center - z0) / n as f64;
        let nodes = (0..=n)
            .map(|k| if k == n { center } else { z0 + k as f64 * h })
            .collect();
        Mesh {
            z0,
            center,
            n,
            h,
            nodes,
            uniform: true,
        }
    }

    /// A mesh graded toward z0: the first element is `target_h / refine`, each next one `ratio` times
    /// larger until `target_h` is reached, uniform after that. Resolves thin layers at the wall.
    pub fn graded(z0: f64, center: f64, target_h: f64, refine: f64, ratio: f64) -> Self {
        let mut sizes = Vec::new();
        let mut size = target_h / refine;
        let mut covered = 0.0;
        while size < target_h && covered + size < 0.5 * (center - z0) {
            sizes.push(size);
            covered += size;
            size *= ratio;
        }
        let rest = center - z0 - covered;
        let n_uniform = ((rest / target_h).round() as usize).max(1);
        let mut nodes = vec![z0];
        let mut z = z0;
        for s in &sizes {
            z += s;
            nodes.push(z);
        }
        for k in 1..=n_uniform {
            nodes.push(if k == n_uniform {
                center
            } else {
                z + rest * k as f64 / n_uniform as f64
            });
        }
        let n = nodes.len() - 1;
        Mesh {
            z0,
            center,
            n,
            h: rest / n_uniform as f64,
            nodes,
            uniform: false,
        }
    }

    /// The mesh with the given strictly increasing nodes (at least two).
    ///
    /// # Panics
    /// With fewer than two nodes.
    #[track_caller]
    pub fn from_nodes(nodes: Vec<f64>) -> Self {
        assert!(
            nodes.len() >= 2,
            "Mesh::from_nodes: needs at least two nodes"
        );
        let n = nodes.len() - 1;
        let h = (0..n).map(|e| nodes[e + 1] - nodes[e]).fold(0.0, f64::max);
        Mesh {
            z0: nodes[0],
            center: nodes[n],
            n,
            h,
            nodes,
            uniform: false,
        }
    }

    /// Number of nodes.
    pub fn nodes(&self) -> usize {
        self.n + 1
    }

    /// Position of node `k`.
    pub fn node(&self, k: usize) -> f64 {
        self.nodes[k]
    }

    /// Size of element `e`.
    pub fn size(&self, e: usize) -> f64 {
        self.nodes[e + 1] - self.nodes[e]
    }

    /// All node positions.
    pub fn positions(&self) -> Vec<f64> {
        self.nodes.clone()
    }

    /// Element and local coordinate t ∈ [0, 1] of `z` after folding about the centerline, or `None`
    /// where no body center can be. The two nonzero hats there are node k (weight 1 − t) and k + 1 (t).
    #[inline]
    pub fn locate(&self, z: f64) -> Option<(usize, f64)> {
        let z = if z > self.center {
            2.0 * self.center - z
        } else {
            z
        };
        if z < self.z0 {
            return None;
        }
        let k = if self.uniform {
            (((z - self.z0) / self.h).floor() as usize).min(self.n - 1)
        } else {
            self.nodes.partition_point(|&x| x <= z).clamp(1, self.n) - 1
        };
        let t = (z - self.nodes[k]) / (self.nodes[k + 1] - self.nodes[k]);
        Some((k, t.clamp(0.0, 1.0)))
    }

    /// Value at `z` of the P1 function with nodal values `a`.
    pub fn eval(&self, a: &[f64], z: f64) -> f64 {
        match self.locate(z) {
            Some((k, t)) => a[k] * (1.0 - t) + a[k + 1] * t,
            None => 0.0,
        }
    }

    /// ∫ ψ_k dz over the half mesh: the weights of the mean.
    pub fn hat_integrals(&self) -> Vec<f64> {
        (0..self.nodes())
            .map(|k| {
                let left = if k > 0 { self.size(k - 1) } else { 0.0 };
                let right = if k < self.n { self.size(k) } else { 0.0 };
                0.5 * (left + right)
            })
            .collect()
    }

    /// Quadrature points (z, w) of element `e`: `n` Gauss points, or for a first element that touches the
    /// wall (z0 = 0), a geometrically graded rule that integrates the z^−α singularity of the lift.
    pub fn element_rule(&self, e: usize, n: usize, graded_at_wall: bool) -> Vec<(f64, f64)> {
        let lo = self.node(e);
        let h = self.size(e);
        if e == 0 && graded_at_wall && self.z0 == 0.0 {
            return wall_graded_rule(h);
        }
        gauss_unit(n)
            .iter()
            .map(|&(x, w)| (lo + h * x, h * w))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folding_and_interpolation() {
        let m = Mesh::new(0.5, 6.0, 0.25);
        assert_eq!(m.n, 22);
        let a: Vec<f64> = m.positions().iter().map(|z| 2.0 * z + 1.0).collect();
        assert!((m.eval(&a, 3.3) - 7.6).abs() < 1e-12);
        // Mirrored: 7.0 folds to 5.0.
        assert!((m.eval(&a, 7.0) - 11.0).abs() < 1e-12);
        assert_eq!(m.eval(&a, 0.4), 0.0);
        assert_eq!(m.eval(&a, 11.6), 0.0);
        assert!((m.eval(&a, 6.0) - 13.0).abs() < 1e-12);
    }

    #[test]
    fn graded_mesh_locates_and_integrates() {
        let m = Mesh::graded(0.1, 6.0, 1.0 / 16.0, 16.0, 1.2);
        assert!((m.size(0) - 1.0 / 256.0).abs() < 1e-15);
        assert!((m.hat_integrals().iter().sum::<f64>() - 5.9).abs() < 1e-12);
        let a: Vec<f64> = m.positions().iter().map(|z| 3.0 * z - 1.0).collect();
        for &z in &[0.1, 0.1001, 0.13, 0.5, 3.3, 5.99, 6.0, 7.5] {
            let zf = if z > 6.0 { 12.0 - z } else { z };
            assert!((m.eval(&a, z) - (3.0 * zf - 1.0)).abs() < 1e-12, "z = {z}");
        }
    }

    #[test]
    fn graded_rule_integrates_the_wall_singularity() {
        let m = Mesh::new(0.0, 6.0, 1.0 / 16.0);
        // ∫_0^h z^{2-α} dz for α = 1.3: 4-point Gauss on halving subintervals is good to ~1e-8.
        let rule = m.element_rule(0, 2, true);
        let got: f64 = rule.iter().map(|&(z, w)| w * z.powf(0.7)).sum();
        let want = m.h.powf(1.7) / 1.7;
        assert!((got / want - 1.0).abs() < 1e-7, "{got} vs {want}");
        let got: f64 = rule.iter().map(|&(z, w)| w * z.powf(-0.3)).sum();
        let want = m.h.powf(0.7) / 0.7;
        assert!((got / want - 1.0).abs() < 1e-7, "{got} vs {want}");
    }
}
