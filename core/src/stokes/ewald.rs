//! The triply periodic Stokeslet by Hasimoto's (1959) Ewald split, summed directly: real-space images
//! within a cutoff plus an explicit sum over wave vectors. This is the slow, obvious reference the fast
//! particle-mesh sum is tested against (docs/design.md "Sums"); it costs O(N²·images + N·waves).
//!
//! With µ = 1 and S = I/r + rr/r³, the velocity at x_m of point forces f_n in a box of volume V is
//! 8π u(x_m) = Σ_n Σ_images S_R(r)·f_n + (1/V) Σ_{k≠0} Ŝ_F(k)·f̂(k) e^{ik·x_m} − (4ξ/√π) f_m
//! (docs/references.md "Periodic Stokeslet (Hasimoto split)"), where the image sum skips the point
//! itself, f̂(k) = Σ_n f_n e^{−ik·x_n}, and the k = 0 term is excluded: the cell-mean velocity is
//! zero.

use std::f64::consts::PI;
use std::sync::Arc;

use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};

use super::error::StokesError;
use super::special::{erfc, erfc_and_gauss};
use crate::geometry::vec3::{add, dot, norm, Vec3};

/// Most wave vectors (half space) [`DirectEwald::new`] accepts: 2·10⁶ (48 MB of tables).
pub const MAX_WAVE_VECTORS: usize = 2_000_000;
/// Most real-space image shifts [`DirectEwald::new`] accepts.
pub const MAX_IMAGES: usize = 100_000;

/// How a sum spreads over threads. Results are bitwise identical for every choice: each velocity
/// and each Fourier coefficient is summed by one thread in a fixed order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Parallelism {
    /// One thread (the caller's). Default.
    #[default]
    Sequential,
    /// This many scoped threads, each taking a contiguous block of targets (and of wave vectors).
    Threads(std::num::NonZeroUsize),
}

/// An orthorhombic periodic box [0, Lx) × [0, Ly) × [0, Lz); points outside are wrapped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodicBox {
    lengths: Vec3,
}

impl PeriodicBox {
    /// A box with sides (Lx, Ly, Lz), in units of a.
    ///
    /// # Errors
    /// [`StokesError::InvalidBox`] if a side is not positive and finite.
    pub fn new(lengths: Vec3) -> Result<Self, StokesError> {
        for (axis, &length) in lengths.iter().enumerate() {
            if !(length.is_finite() && length > 0.0) {
                return Err(StokesError::InvalidBox { axis, length });
            }
        }
        Ok(PeriodicBox { lengths })
    }

    /// Side lengths (Lx, Ly, Lz), in units of a.
    pub fn lengths(&self) -> Vec3 {
        self.lengths
    }

    /// Volume Lx·Ly·Lz, in a³.
    pub fn volume(&self) -> f64 {
        self.lengths.iter().product()
    }

    /// The image of the separation `d` with every component in [−L/2, L/2].
    pub fn minimum_image(&self, d: Vec3) -> Vec3 {
        let mut r = d;
        for (ri, l) in r.iter_mut().zip(self.lengths) {
            *ri -= l * (*ri / l).round();
        }
        r
    }
}

/// Hasimoto-split parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EwaldParams {
    /// Splitting parameter ξ, in 1/a: the real-space kernel decays like e^{−ξ²r²}.
    pub xi: f64,
    /// Real-space cutoff r_c, in a: images farther than r_c are dropped.
    pub r_cut: f64,
    /// Fourier cutoff k_max, in 1/a: wave vectors with |k| > k_max are dropped.
    pub k_max: f64,
}

impl EwaldParams {
    /// Cutoffs for a given ξ that make both error estimates e^{−ξ²r_c²} and e^{−k_max²/4ξ²} equal to
    /// `tolerance`: r_c = s/ξ, k_max = 2ξs with s = √(−ln tolerance).
    ///
    /// # Errors
    /// `tolerance` outside (1e-16, 1), or `xi` not positive and finite.
    pub fn from_tolerance(tolerance: f64, xi: f64) -> Result<Self, StokesError> {
        if !(tolerance > 1e-16 && tolerance < 1.0) {
            return Err(StokesError::InvalidTolerance { tolerance });
        }
        if !(xi.is_finite() && xi > 0.0) {
            return Err(StokesError::InvalidParameter {
                name: "xi",
                value: xi,
            });
        }
        let s = (-tolerance.ln()).sqrt();
        Ok(EwaldParams {
            xi,
            r_cut: s / xi,
            k_max: 2.0 * xi * s,
        })
    }

    /// Parameters for `n_points` points in `bx` at `tolerance`, with ξ = √π (N/V²)^{1/6}, the classical
    /// choice that balances the O(N²r_c³/V) real-space and O(N k_max³ V) Fourier costs of a direct
    /// Ewald sum (both cutoffs scale with s = √(−ln tolerance), so the balance does not depend on it).
    ///
    /// # Errors
    /// As [`EwaldParams::from_tolerance`].
    pub fn balanced(
        tolerance: f64,
        bx: &PeriodicBox,
        n_points: usize,
    ) -> Result<Self, StokesError> {
        let n = n_points.max(1) as f64;
        let xi = PI.sqrt() * (n / (bx.volume() * bx.volume())).powf(1.0 / 6.0);
        Self::from_tolerance(tolerance, xi)
    }

    /// The real-space truncation estimate e^{−ξ²r_c²}.
    pub fn real_space_error_estimate(&self) -> f64 {
        (-(self.xi * self.r_cut).powi(2)).exp()
    }

    /// The Fourier truncation estimate e^{−k_max²/4ξ²}.
    pub fn fourier_error_estimate(&self) -> f64 {
        (-(self.k_max / (2.0 * self.xi)).powi(2)).exp()
    }

    fn validate(&self) -> Result<(), StokesError> {
        for (name, value) in [
            ("xi", self.xi),
            ("r_cut", self.r_cut),
            ("k_max", self.k_max),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(StokesError::InvalidParameter { name, value });
            }
        }
        Ok(())
    }
}

/// The Hasimoto real-space Stokeslet applied to f:
/// S_R·f = [erfc(ξr) − (2ξr/√π)e^{−ξ²r²}] f/r + [erfc(ξr) + (2ξr/√π)e^{−ξ²r²}] r(r·f)/r³,
/// in 1/a times the units of f (docs/references.md "Periodic Stokeslet (Hasimoto split)";
/// Hasimoto 1959). Singular at r = 0 like S.
pub fn hasimoto_real_apply(r: Vec3, xi: f64, f: Vec3) -> Vec3 {
    let r2 = dot(r, r);
    let rn = r2.sqrt();
    let e = erfc(xi * rn);
    let g = std::f64::consts::FRAC_2_SQRT_PI * xi * rn * (-xi * xi * r2).exp();
    let a = (e - g) / rn;
    let b = (e + g) * dot(r, f) / (rn * r2);
    [
        a * f[0] + b * r[0],
        a * f[1] + b * r[1],
        a * f[2] + b * r[2],
    ]
}

/// The 3 × 3 matrix of [`hasimoto_real_apply`], row-major: a I + b r rᵀ with one erfc for the nine
/// entries.
pub fn hasimoto_real_block(r: Vec3, xi: f64) -> [[f64; 3]; 3] {
    let r2 = dot(r, r);
    let rn = r2.sqrt();
    let (e, gauss) = erfc_and_gauss(xi * rn);
    let g = std::f64::consts::FRAC_2_SQRT_PI * xi * rn * gauss;
    let a = (e - g) / rn;
    let b = (e + g) / (rn * r2);
    std::array::from_fn(|i| std::array::from_fn(|j| if i == j { a } else { 0.0 } + b * r[i] * r[j]))
}

/// The scalar of the Hasimoto Fourier kernel, (8π/k⁴)(1 + k²/4ξ²)e^{−k²/4ξ²}, in a⁴ for k² in 1/a²;
/// the tensor is this times (k²I − kk).
pub fn hasimoto_fourier_scalar(k2: f64, xi: f64) -> f64 {
    let x = k2 / (4.0 * xi * xi);
    8.0 * PI / (k2 * k2) * (1.0 + x) * (-x).exp()
}

/// The self-term coefficient −4ξ/√π (the limit r → 0 of S_R − S), in 1/a.
pub fn hasimoto_self_coefficient(xi: f64) -> f64 {
    -2.0 * std::f64::consts::FRAC_2_SQRT_PI * xi
}

/// A complex number (re, im); private arithmetic for the explicit wave sum.
#[derive(Debug, Clone, Copy)]
struct C(f64, f64);

impl C {
    #[inline]
    fn mul(self, o: C) -> C {
        C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    #[inline]
    fn conj(self) -> C {
        C(self.0, -self.1)
    }
}

/// One half-space wave vector: integer indices, k (1/a), and the scalar Ŝ_F(|k|)/V (a).
#[derive(Debug, Clone, Copy)]
struct Wave {
    n: [i64; 3],
    k: Vec3,
    scalar: f64,
}

/// The direct Ewald sum for one box and one parameter set, with its image shifts and wave vectors
/// precomputed.
#[derive(Debug, Clone)]
pub struct DirectEwald {
    bx: PeriodicBox,
    params: EwaldParams,
    /// Lattice shifts n·L that can bring a minimum-image separation within r_c.
    images: Vec<Vec3>,
    /// Half of the wave vectors 0 < |k| ≤ k_max (k and −k contribute complex conjugates).
    waves: Vec<Wave>,
    /// Largest |n_i| among the waves, per axis.
    n_max: [usize; 3],
}

impl DirectEwald {
    /// Precomputes the image shifts and wave vectors; O(images + waves) time and memory.
    ///
    /// # Errors
    /// Invalid parameters, or more than [`MAX_IMAGES`] images or [`MAX_WAVE_VECTORS`] waves.
    pub fn new(bx: PeriodicBox, params: EwaldParams) -> Result<Self, StokesError> {
        params.validate()?;
        let l = bx.lengths();
        // A minimum-image separation has |d_i| ≤ L_i/2, so r = d + n·L lies within r_c only if
        // |n_i| L_i ≤ r_c + L_i/2.
        // Counts are formed in f64 first so that absurd cutoffs give an error, not an overflow.
        let m_f: Vec<f64> = l
            .iter()
            .map(|&li| (params.r_cut / li + 0.5).floor())
            .collect();
        let count_f: f64 = m_f.iter().map(|mi| 2.0 * mi + 1.0).product();
        if count_f > MAX_IMAGES as f64 {
            return Err(StokesError::TooExpensive {
                what: "real-space images",
                count: count_f.min(usize::MAX as f64) as usize,
                limit: MAX_IMAGES,
            });
        }
        let m: Vec<i64> = m_f.iter().map(|&mi| mi as i64).collect();
        let count = count_f as usize;
        let mut images = Vec::with_capacity(count);
        for i in -m[0]..=m[0] {
            for j in -m[1]..=m[1] {
                for k in -m[2]..=m[2] {
                    let v = [i as f64 * l[0], j as f64 * l[1], k as f64 * l[2]];
                    // Drop shifts whose nearest possible point is beyond r_c.
                    let gap: f64 = v
                        .iter()
                        .zip(l)
                        .map(|(vi, li)| (vi.abs() - 0.5 * li).max(0.0).powi(2))
                        .sum();
                    if gap < params.r_cut * params.r_cut {
                        images.push(v);
                    }
                }
            }
        }
        let dk = l.map(|li| 2.0 * PI / li);
        let n_max_f = dk.map(|d| (params.k_max / d).floor());
        let estimate: f64 = n_max_f.iter().map(|n| 2.0 * n + 1.0).product::<f64>() / 2.0;
        if estimate > 2.0 * MAX_WAVE_VECTORS as f64 {
            return Err(StokesError::TooExpensive {
                what: "wave vectors",
                count: estimate.min(usize::MAX as f64) as usize,
                limit: MAX_WAVE_VECTORS,
            });
        }
        let n_max = n_max_f.map(|n| n as usize);
        let vol = bx.volume();
        let k2_max = params.k_max * params.k_max;
        let mut waves = Vec::new();
        let [n0, n1, n2] = n_max.map(|n| n as i64);
        for a in 0..=n0 {
            for b in -n1..=n1 {
                for c in -n2..=n2 {
                    // Half space: the first nonzero index is positive.
                    if !(a > 0 || (a == 0 && (b > 0 || (b == 0 && c > 0)))) {
                        continue;
                    }
                    let k = [a as f64 * dk[0], b as f64 * dk[1], c as f64 * dk[2]];
                    let k2 = dot(k, k);
                    if k2 > k2_max {
                        continue;
                    }
                    waves.push(Wave {
                        n: [a, b, c],
                        k,
                        scalar: hasimoto_fourier_scalar(k2, params.xi) / vol,
                    });
                }
            }
        }
        if waves.len() > MAX_WAVE_VECTORS {
            return Err(StokesError::TooExpensive {
                what: "wave vectors",
                count: waves.len(),
                limit: MAX_WAVE_VECTORS,
            });
        }
        Ok(DirectEwald {
            bx,
            params,
            images,
            waves,
            n_max,
        })
    }

    /// The box.
    pub fn periodic_box(&self) -> &PeriodicBox {
        &self.bx
    }

    /// The parameters.
    pub fn params(&self) -> &EwaldParams {
        &self.params
    }

    /// Number of half-space wave vectors in the explicit sum.
    pub fn n_waves(&self) -> usize {
        self.waves.len()
    }

    /// Number of real-space image shifts tried per pair.
    pub fn n_images(&self) -> usize {
        self.images.len()
    }

    /// Velocities at the forcing points themselves: `velocities[m]` = u(x_m) from all forces (every
    /// periodic image, the point's own images included, its own singular term excluded), with µ = 1:
    /// u in units of force/(µa). Cost O(N²·images + N·waves); `par` spreads it over threads.
    ///
    /// # Errors
    /// A non-finite point or force, or two points that coincide modulo the box.
    ///
    /// # Panics
    /// If the three slices differ in length.
    #[track_caller]
    pub fn apply(
        &self,
        points: &[Vec3],
        forces: &[Vec3],
        par: Parallelism,
        velocities: &mut [Vec3],
    ) -> Result<(), StokesError> {
        assert_eq!(points.len(), forces.len(), "one force per point");
        assert_eq!(points.len(), velocities.len(), "one velocity per point");
        self.sum(points, forces, points, true, par, velocities)
    }

    /// Velocities at `targets` (none of which may coincide with a source modulo the box) from point
    /// forces at `sources`, µ = 1. Cost O(N_s·N_t·images + (N_s + N_t)·waves).
    ///
    /// # Errors
    /// A non-finite coordinate or force, or a target on a source.
    ///
    /// # Panics
    /// If `sources` and `forces`, or `targets` and `velocities`, differ in length.
    #[track_caller]
    pub fn evaluate(
        &self,
        sources: &[Vec3],
        forces: &[Vec3],
        targets: &[Vec3],
        par: Parallelism,
        velocities: &mut [Vec3],
    ) -> Result<(), StokesError> {
        assert_eq!(sources.len(), forces.len(), "one force per source");
        assert_eq!(targets.len(), velocities.len(), "one velocity per target");
        self.sum(sources, forces, targets, false, par, velocities)
    }

    fn sum(
        &self,
        sources: &[Vec3],
        forces: &[Vec3],
        targets: &[Vec3],
        self_pairs: bool,
        par: Parallelism,
        velocities: &mut [Vec3],
    ) -> Result<(), StokesError> {
        for (what, set) in [("point", sources), ("force", forces), ("target", targets)] {
            if let Some(index) = set.iter().position(|x| x.iter().any(|c| !c.is_finite())) {
                return Err(StokesError::NonFinite { what, index });
            }
        }
        // Fourier space, first pass: g(k) = 2 Ŝ_F(k)/V · (k² f̂ − k (k·f̂)) for every half-space k, with
        // f̂(k) = Σ_n f_n e^{−ik·x_n}; the ±k pair then contributes 2 Re(… e^{ik·x}) (the 2 is in g).
        let src_tab: Vec<[Vec<C>; 3]> = sources.iter().map(|x| self.phase_table(*x)).collect();
        let mut g = vec![[C(0.0, 0.0); 3]; self.waves.len()];
        for_chunks(par, &mut g, |offset, chunk| {
            for (w, gw) in self.waves[offset..].iter().zip(chunk.iter_mut()) {
                let mut fh = [C(0.0, 0.0); 3];
                for (tab, f) in src_tab.iter().zip(forces) {
                    let e = phase(tab, w.n).conj();
                    for i in 0..3 {
                        fh[i].0 += f[i] * e.0;
                        fh[i].1 += f[i] * e.1;
                    }
                }
                let k = w.k;
                let k2 = dot(k, k);
                let kf = C(
                    k[0] * fh[0].0 + k[1] * fh[1].0 + k[2] * fh[2].0,
                    k[0] * fh[0].1 + k[1] * fh[1].1 + k[2] * fh[2].1,
                );
                *gw = std::array::from_fn(|i| {
                    C(
                        2.0 * w.scalar * (k2 * fh[i].0 - k[i] * kf.0),
                        2.0 * w.scalar * (k2 * fh[i].1 - k[i] * kf.1),
                    )
                });
            }
            Ok(())
        })?;

        // Second pass, one target at a time (so the result does not depend on the thread count):
        // real-space images, the wave sum, the self term; 8π u divided by 8π at the end.
        let xi = self.params.xi;
        let rc2 = self.params.r_cut * self.params.r_cut;
        let lmin = self
            .bx
            .lengths()
            .iter()
            .fold(f64::INFINITY, |a, &b| a.min(b));
        let tiny2 = (1e-12 * lmin).powi(2);
        let self_coefficient = hasimoto_self_coefficient(xi);
        let inv_8pi = 1.0 / (8.0 * PI);
        for_chunks(par, velocities, |offset, chunk| {
            for (dt, vt) in chunk.iter_mut().enumerate() {
                let t = offset + dt;
                let xt = targets[t];
                let mut ut = [0.0; 3];
                for (s, (xs, fs)) in sources.iter().zip(forces).enumerate() {
                    let d = self
                        .bx
                        .minimum_image([xt[0] - xs[0], xt[1] - xs[1], xt[2] - xs[2]]);
                    for v in &self.images {
                        let r = add(d, *v);
                        let r2 = dot(r, r);
                        if r2 >= rc2 {
                            continue;
                        }
                        if r2 <= tiny2 {
                            if self_pairs && s == t {
                                continue;
                            }
                            return Err(StokesError::Coincident {
                                target_index: t,
                                source_index: s,
                                distance: norm(r),
                            });
                        }
                        ut = add(ut, hasimoto_real_apply(r, xi, *fs));
                    }
                }
                let tab = self.phase_table(xt);
                for (w, gw) in self.waves.iter().zip(&g) {
                    let e = phase(&tab, w.n);
                    for i in 0..3 {
                        ut[i] += gw[i].0 * e.0 - gw[i].1 * e.1;
                    }
                }
                if self_pairs {
                    for i in 0..3 {
                        ut[i] += self_coefficient * forces[t][i];
                    }
                }
                *vt = ut.map(|c| c * inv_8pi);
            }
            Ok(())
        })
    }

    /// Per-axis phase table e^{i n (2π/L) x}, n = 0..=n_max, of one point.
    fn phase_table(&self, x: Vec3) -> [Vec<C>; 3] {
        let l = self.bx.lengths();
        std::array::from_fn(|axis| {
            // Wrap into [0, L) first so that far-away images keep full phase accuracy.
            let theta = 2.0 * PI * (x[axis] / l[axis]).rem_euclid(1.0);
            let step = C(theta.cos(), theta.sin());
            let mut row = Vec::with_capacity(self.n_max[axis] + 1);
            let mut p = C(1.0, 0.0);
            for _ in 0..=self.n_max[axis] {
                row.push(p);
                p = p.mul(step);
            }
            row
        })
    }
}

/// e^{ik·x} for k with integer indices `n`, from a point's phase table (negative indices by conjugation).
#[inline]
fn phase(tab: &[Vec<C>; 3], n: [i64; 3]) -> C {
    let pick = |axis: usize| {
        let z = tab[axis][n[axis].unsigned_abs() as usize];
        if n[axis] < 0 {
            z.conj()
        } else {
            z
        }
    };
    pick(0).mul(pick(1)).mul(pick(2))
}

/// Runs `work(offset, chunk)` on contiguous chunks of `out`, one per thread (scoped threads), or on
/// all of it at once for [`Parallelism::Sequential`]. The first error by chunk order is returned.
fn for_chunks<T: Send>(
    par: Parallelism,
    out: &mut [T],
    work: impl Fn(usize, &mut [T]) -> Result<(), StokesError> + Sync,
) -> Result<(), StokesError> {
    let threads = match par {
        Parallelism::Sequential => 1,
        Parallelism::Threads(n) => n.get(),
    };
    if threads == 1 || out.len() < 2 {
        return work(0, out);
    }
    let chunk = out.len().div_ceil(threads);
    crate::par::map_with(
        threads,
        out.chunks_mut(chunk).collect(),
        |c, part: &mut [T]| work(c * chunk, part),
    )
    .into_iter()
    .collect::<Result<Vec<()>, StokesError>>()
    .map(|_| ())
}

/// Point singularities at one point, in the convention 8π u = S·f + T:s + R·t with r = x − y the
/// separation from the point: the Stokeslet S = I/r + rr/r³ of a force f, the stresslet T_ijk =
/// −6 r_i r_j r_k/r⁵ contracted with a second-order strength s_jk (a double-layer density q with
/// normal n and area w is s = −w q ⊗ n), the rotlet R·t = t × r/r³ of a torque t.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Singularity {
    /// Force.
    pub force: Vec3,
    /// Stresslet strength s_jk.
    pub stresslet: [[f64; 3]; 3],
    /// Torque.
    pub torque: Vec3,
}

/// The Hasimoto real-space stresslet contracted with s: T_R,ijk s_jk with
/// T_R,ijk = A(r)(δ_ik r̂_j + δ_ij r̂_k + δ_jk r̂_i) + C(r) r̂_i r̂_j r̂_k,
/// A = (4ξ³r/√π)e^{−ξ²r²}, C = −2[(4ξ³r + 6ξ/r)e^{−ξ²r²}/√π + 3 erfc(ξr)/r²].
///
/// It is the stress of the Stokeslet part that the Hasimoto split leaves in real space: with
/// S = (δ∇² − ∇∇)B and B = r, the real part has B_R′ = erfc(ξr) (docs/bim-spec.md derives it),
/// and T = δ_ik ∂_j∇²B + δ_ij ∂_k∇²B + δ_jk ∂_i∇²B − 2∂_i∂_j∂_k B. As ξ → 0 it is the free
/// stresslet; it is odd in r and its limit minus the free stresslet at r = 0 is zero.
pub fn hasimoto_stresslet_real_apply(r: Vec3, xi: f64, s: &[[f64; 3]; 3]) -> Vec3 {
    let r2 = dot(r, r);
    let rn = r2.sqrt();
    let u = [r[0] / rn, r[1] / rn, r[2] / rn];
    let e = (-xi * xi * r2).exp() / PI.sqrt();
    let a = 4.0 * xi.powi(3) * rn * e;
    let c = -2.0 * ((4.0 * xi.powi(3) * rn + 6.0 * xi / rn) * e + 3.0 * erfc(xi * rn) / r2);
    let trace = s[0][0] + s[1][1] + s[2][2];
    let mut us = 0.0;
    for j in 0..3 {
        for k in 0..3 {
            us += u[j] * s[j][k] * u[k];
        }
    }
    std::array::from_fn(|i| {
        let st_u: f64 = (0..3).map(|j| u[j] * s[j][i]).sum();
        let s_u: f64 = (0..3).map(|k| s[i][k] * u[k]).sum();
        a * (st_u + s_u + u[i] * trace) + c * u[i] * us
    })
}

/// The 3 × 3 block B_ic = T_R,ick m_k of [`hasimoto_stresslet_real_apply`] for the strengths
/// s = e_c ⊗ m: B = A(m r̂ᵀ + (m·r̂) I + r̂ mᵀ) + C (m·r̂) r̂ r̂ᵀ.
pub fn hasimoto_stresslet_real_block(r: Vec3, xi: f64, m: Vec3) -> [[f64; 3]; 3] {
    let r2 = dot(r, r);
    let rn = r2.sqrt();
    let u = [r[0] / rn, r[1] / rn, r[2] / rn];
    let (erfc_r, gauss) = erfc_and_gauss(xi * rn);
    let e = gauss / PI.sqrt();
    let a = 4.0 * xi.powi(3) * rn * e;
    let c = -2.0 * ((4.0 * xi.powi(3) * rn + 6.0 * xi / rn) * e + 3.0 * erfc_r / r2);
    let mu = dot(m, u);
    std::array::from_fn(|i| {
        std::array::from_fn(|k| {
            let delta = if i == k { mu } else { 0.0 };
            a * (m[i] * u[k] + delta + u[i] * m[k]) + c * mu * u[i] * u[k]
        })
    })
}

/// [`hasimoto_stresslet_real_block`] (strengths e_c ⊗ `m`) and [`hasimoto_real_block`] at the same
/// separation `r`, with one erfc and one exponential between them: a body's double layer at a wall
/// node and the wall's single layer back at the body's vertex are the same pairs (the Stokeslet
/// block is even in r).
pub fn hasimoto_real_pair_blocks(r: Vec3, xi: f64, m: Vec3) -> ([[f64; 3]; 3], [[f64; 3]; 3]) {
    let r2 = dot(r, r);
    let rn = r2.sqrt();
    let (erfc_r, gauss) = erfc_and_gauss(xi * rn);
    // Stresslet.
    let u = [r[0] / rn, r[1] / rn, r[2] / rn];
    let e = gauss / PI.sqrt();
    let a = 4.0 * xi.powi(3) * rn * e;
    let c = -2.0 * ((4.0 * xi.powi(3) * rn + 6.0 * xi / rn) * e + 3.0 * erfc_r / r2);
    let mu = dot(m, u);
    let stresslet = std::array::from_fn(|i| {
        std::array::from_fn(|k| {
            let delta = if i == k { mu } else { 0.0 };
            a * (m[i] * u[k] + delta + u[i] * m[k]) + c * mu * u[i] * u[k]
        })
    });
    // Stokeslet.
    let g = std::f64::consts::FRAC_2_SQRT_PI * xi * rn * gauss;
    let (sa, sb) = ((erfc_r - g) / rn, (erfc_r + g) / (rn * r2));
    let stokeslet = std::array::from_fn(|i| {
        std::array::from_fn(|j| if i == j { sa } else { 0.0 } + sb * r[i] * r[j])
    });
    (stresslet, stokeslet)
}

/// The Hasimoto real-space rotlet: [erfc(ξr)/r² + (2ξ/√π) e^{−ξ²r²}/r] t × r̂, the curl of
/// t erfc(ξr)/r; the free rotlet t × r/r³ as ξ → 0.
pub fn hasimoto_rotlet_real_apply(r: Vec3, xi: f64, t: Vec3) -> Vec3 {
    let r2 = dot(r, r);
    let rn = r2.sqrt();
    let c = (erfc(xi * rn) / r2
        + std::f64::consts::FRAC_2_SQRT_PI * xi * (-xi * xi * r2).exp() / rn)
        / rn;
    let tx = crate::geometry::vec3::cross(t, r);
    [c * tx[0], c * tx[1], c * tx[2]]
}

impl DirectEwald {
    /// The real-space separations r = d + n·L (n over the precomputed image shifts, d the minimum
    /// image of `d`) that lie within the cutoff, for callers that assemble the real-space part
    /// themselves.
    pub fn real_space_separations(&self, d: Vec3) -> impl Iterator<Item = Vec3> + '_ {
        let d = self.bx.minimum_image(d);
        let rc2 = self.params.r_cut * self.params.r_cut;
        self.images
            .iter()
            .map(move |v| add(d, *v))
            .filter(move |r| dot(*r, *r) < rc2)
    }

    /// The Fourier part of the Hasimoto sum of general singularities (forces, stresslets, torques)
    /// at `sources`, evaluated at `targets`: velocities with µ = 1, the 1/8π included. With the
    /// real-space parts of [`hasimoto_real_apply`], [`hasimoto_stresslet_real_apply`] and
    /// [`hasimoto_rotlet_real_apply`] over [`DirectEwald::real_space_separations`], and the
    /// Stokeslet self term, it gives the periodic sum. Cost O((N_s + N_t)·waves).
    ///
    /// The wave kernels (k ≠ 0, φ = (1 + k²/4ξ²)e^{−k²/4ξ²}):
    /// Stokeslet (8πφ/k⁴)(k²f − k(k·f)); stresslet (8πiφ/k⁴)[k²(sᵀk + sk + k tr s) − 2k(k·sk)];
    /// rotlet (4πi/k²)e^{−k²/4ξ²} k × t; each over V, on f̂(k) = Σ f e^{−ik·y}.
    ///
    /// # Errors
    /// A non-finite coordinate or strength.
    ///
    /// # Panics
    /// If `sources` and `strengths`, or `targets` and `velocities`, differ in length.
    #[track_caller]
    pub fn fourier_part(
        &self,
        sources: &[Vec3],
        strengths: &[Singularity],
        targets: &[Vec3],
        par: Parallelism,
        velocities: &mut [Vec3],
    ) -> Result<(), StokesError> {
        assert_eq!(sources.len(), strengths.len(), "one strength per source");
        assert_eq!(targets.len(), velocities.len(), "one velocity per target");
        for (what, set) in [("point", sources), ("target", targets)] {
            finite_points(what, set)?;
        }
        finite_strengths(strengths)?;
        let g = self.wave_amplitudes(sources, strengths, par)?;
        self.evaluate_waves(&g, targets, par, velocities)
    }

    /// [`DirectEwald::fourier_part`] at the points of `plane` (its velocities in the plane's order),
    /// the sum over the plane's points by one inverse 2-D FFT per component instead of a phase per
    /// point and wave: the same sum up to rounding, in O(N_s·waves + N log N).
    ///
    /// # Errors
    /// A non-finite coordinate or strength, or a plane that does not fit the box.
    ///
    /// # Panics
    /// If `sources` and `strengths` differ in length.
    #[track_caller]
    pub fn fourier_part_on_plane(
        &self,
        sources: &[Vec3],
        strengths: &[Singularity],
        plane: &PlaneGrid,
        par: Parallelism,
    ) -> Result<Vec<Vec3>, StokesError> {
        assert_eq!(sources.len(), strengths.len(), "one strength per source");
        finite_points("point", sources)?;
        finite_strengths(strengths)?;
        self.check_plane(plane)?;
        let g = self.wave_amplitudes(sources, strengths, par)?;
        let n = plane.nx * plane.ny;
        let mut grids: [Vec<Complex64>; 3] =
            std::array::from_fn(|_| vec![Complex64::new(0.0, 0.0); n]);
        for (w, gw) in self.waves.iter().zip(&g) {
            let (m, p) = self.on_plane(plane, w);
            for c in 0..3 {
                grids[c][m] += Complex64::new(gw[c].0, gw[c].1) * p;
            }
        }
        let inv_8pi = 1.0 / (8.0 * PI);
        let mut out = vec![[0.0; 3]; n];
        for (c, grid) in grids.iter_mut().enumerate() {
            plane.transform(grid, true);
            for (o, v) in out.iter_mut().zip(grid.iter()) {
                o[c] = v.re * inv_8pi;
            }
        }
        Ok(out)
    }

    /// [`DirectEwald::fourier_part`] of point forces `forces` at the points of `plane` (in the
    /// plane's order), their structure factors by one forward 2-D FFT per component instead of a
    /// phase per point and wave: the same sum up to rounding, in O(N log N + (waves + N_t)·waves).
    ///
    /// # Errors
    /// A non-finite coordinate or force, or a plane that does not fit the box.
    ///
    /// # Panics
    /// If `forces` is not one per plane point, or `targets` and `velocities` differ in length.
    #[track_caller]
    pub fn fourier_part_from_plane(
        &self,
        plane: &PlaneGrid,
        forces: &[Vec3],
        targets: &[Vec3],
        par: Parallelism,
        velocities: &mut [Vec3],
    ) -> Result<(), StokesError> {
        assert_eq!(
            forces.len(),
            plane.nx * plane.ny,
            "one force per plane point"
        );
        assert_eq!(targets.len(), velocities.len(), "one velocity per target");
        finite_points("target", targets)?;
        if let Some(index) = forces.iter().position(|f| f.iter().any(|c| !c.is_finite())) {
            return Err(StokesError::NonFinite {
                what: "strength",
                index,
            });
        }
        self.check_plane(plane)?;
        let hat: [Vec<Complex64>; 3] = std::array::from_fn(|c| {
            let mut d: Vec<Complex64> = forces.iter().map(|f| Complex64::new(f[c], 0.0)).collect();
            plane.transform(&mut d, false);
            d
        });
        let zero = [C(0.0, 0.0); 3];
        let g: Vec<[C; 3]> = self
            .waves
            .iter()
            .map(|w| {
                let (m, p) = self.on_plane(plane, w);
                let fh = std::array::from_fn(|c| {
                    let v = hat[c][m] * p.conj();
                    C(v.re, v.im)
                });
                self.amplitude(w, fh, [zero; 3], zero, false)
            })
            .collect();
        self.evaluate_waves(&g, targets, par, velocities)
    }

    /// A plane's grid must tile the box's x-y period.
    fn check_plane(&self, plane: &PlaneGrid) -> Result<(), StokesError> {
        let [lx, ly, _] = self.bx.lengths();
        let fits = |l: f64, n: usize, h: f64| (n as f64 * h - l).abs() <= 1e-9 * l;
        if fits(lx, plane.nx, plane.h[0]) && fits(ly, plane.ny, plane.h[1]) && plane.z.is_finite() {
            Ok(())
        } else {
            Err(StokesError::Plane(format!(
                "{} × {} points at spacing {:?} and height {} do not tile the box's {lx} × {ly}",
                plane.nx, plane.ny, plane.h, plane.z
            )))
        }
    }

    /// Where wave `w` lands on the plane's transform, and its phase e^{i k_z z} at the plane's
    /// height: on the plane's points e^{ik·x} = e^{i k_z z} e^{2πi(a i/N_x + b j/N_y)}.
    fn on_plane(&self, plane: &PlaneGrid, w: &Wave) -> (usize, Complex64) {
        let lz = self.bx.lengths()[2];
        let m = w.n[0].rem_euclid(plane.nx as i64) as usize * plane.ny
            + w.n[1].rem_euclid(plane.ny as i64) as usize;
        let theta = 2.0 * PI * (plane.z / lz).rem_euclid(1.0) * w.n[2] as f64;
        (m, Complex64::new(theta.cos(), theta.sin()))
    }

    /// Per half-space wave, the amplitude g(k) of [`DirectEwald::fourier_part`] (the kernels and the
    /// 2 of the ±k pair folded in) from the structure factors of the sources.
    #[allow(clippy::needless_range_loop)] // components of small fixed arrays, indexed together
    fn wave_amplitudes(
        &self,
        sources: &[Vec3],
        strengths: &[Singularity],
        par: Parallelism,
    ) -> Result<Vec<[C; 3]>, StokesError> {
        let src_tab: Vec<[Vec<C>; 3]> = sources.iter().map(|x| self.phase_table(*x)).collect();
        let has_stresslets = strengths
            .iter()
            .any(|s| s.stresslet.iter().flatten().any(|c| *c != 0.0));
        let has_torques = strengths.iter().any(|s| s.torque != [0.0; 3]);
        let mut g = vec![[C(0.0, 0.0); 3]; self.waves.len()];
        for_chunks(par, &mut g, |offset, chunk| {
            for (w, gw) in self.waves[offset..].iter().zip(chunk.iter_mut()) {
                let mut fh = [C(0.0, 0.0); 3];
                let mut sh = [[C(0.0, 0.0); 3]; 3];
                let mut th = [C(0.0, 0.0); 3];
                for (tab, s) in src_tab.iter().zip(strengths) {
                    let e = phase(tab, w.n).conj();
                    for i in 0..3 {
                        fh[i].0 += s.force[i] * e.0;
                        fh[i].1 += s.force[i] * e.1;
                    }
                    if has_stresslets {
                        for j in 0..3 {
                            for k in 0..3 {
                                sh[j][k].0 += s.stresslet[j][k] * e.0;
                                sh[j][k].1 += s.stresslet[j][k] * e.1;
                            }
                        }
                    }
                    if has_torques {
                        for i in 0..3 {
                            th[i].0 += s.torque[i] * e.0;
                            th[i].1 += s.torque[i] * e.1;
                        }
                    }
                }
                *gw = self.amplitude(w, fh, sh, th, has_torques);
            }
            Ok(())
        })?;
        Ok(g)
    }

    /// The amplitude of one wave from its structure factors f̂, ŝ, t̂.
    fn amplitude(
        &self,
        w: &Wave,
        fh: [C; 3],
        sh: [[C; 3]; 3],
        th: [C; 3],
        has_torques: bool,
    ) -> [C; 3] {
        let quarter_xi2 = 0.25 / (self.params.xi * self.params.xi);
        let k2 = dot(w.k, w.k);
        let rot_scalar = if has_torques {
            4.0 * PI / k2 * (-k2 * quarter_xi2).exp() / self.bx.volume()
        } else {
            0.0
        };
        // û = (M_r + i M_i) ŝ with M_r the Stokeslet and M_i the stresslet and rotlet kernels,
        // applied to the real and the imaginary parts of ŝ.
        let part = |pick: fn(C) -> f64| {
            wave_kernels(
                w.k,
                w.scalar,
                rot_scalar,
                fh.map(pick),
                sh.map(|row| row.map(pick)),
                th.map(pick),
            )
        };
        let (r_re, i_re) = part(|c| c.0);
        let (r_im, i_im) = part(|c| c.1);
        // The ±k pair contributes 2 Re(û e^{ik·x}): the 2 is folded in here.
        std::array::from_fn(|i| C(2.0 * (r_re[i] - i_im[i]), 2.0 * (r_im[i] + i_re[i])))
    }

    /// The velocities Σ_k Re(g(k) e^{ik·x}) / 8π at `targets`.
    fn evaluate_waves(
        &self,
        g: &[[C; 3]],
        targets: &[Vec3],
        par: Parallelism,
        velocities: &mut [Vec3],
    ) -> Result<(), StokesError> {
        let inv_8pi = 1.0 / (8.0 * PI);
        for_chunks(par, velocities, |offset, chunk| {
            for (dt, vt) in chunk.iter_mut().enumerate() {
                let tab = self.phase_table(targets[offset + dt]);
                let mut ut = [0.0; 3];
                for (w, gw) in self.waves.iter().zip(g) {
                    let e = phase(&tab, w.n);
                    for i in 0..3 {
                        ut[i] += gw[i].0 * e.0 - gw[i].1 * e.1;
                    }
                }
                *vt = ut.map(|c| c * inv_8pi);
            }
            Ok(())
        })
    }
}

fn finite_points(what: &'static str, set: &[Vec3]) -> Result<(), StokesError> {
    match set.iter().position(|x| x.iter().any(|c| !c.is_finite())) {
        Some(index) => Err(StokesError::NonFinite { what, index }),
        None => Ok(()),
    }
}

fn finite_strengths(strengths: &[Singularity]) -> Result<(), StokesError> {
    match strengths.iter().position(|s| {
        s.force
            .iter()
            .chain(s.torque.iter())
            .chain(s.stresslet.iter().flatten())
            .any(|c| !c.is_finite())
    }) {
        Some(index) => Err(StokesError::NonFinite {
            what: "strength",
            index,
        }),
        None => Ok(()),
    }
}

/// A uniform grid of points (i h_x, j h_y, z), i < N_x, j < N_y, that tiles one x-y period of a box
/// (a wall's nodes), in row-major order i·N_y + j, with the 2-D FFT plans for it.
pub struct PlaneGrid {
    nx: usize,
    ny: usize,
    h: [f64; 2],
    z: f64,
    fft: [Arc<dyn Fft<f64>>; 2],
    ifft: [Arc<dyn Fft<f64>>; 2],
}

impl std::fmt::Debug for PlaneGrid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlaneGrid")
            .field("nx", &self.nx)
            .field("ny", &self.ny)
            .field("h", &self.h)
            .field("z", &self.z)
            .finish_non_exhaustive()
    }
}

impl PlaneGrid {
    /// `nx` × `ny` points at spacings `h` and height `z`.
    pub fn new(nx: usize, ny: usize, h: [f64; 2], z: f64) -> Self {
        let mut planner = FftPlanner::<f64>::new();
        PlaneGrid {
            nx,
            ny,
            h,
            z,
            fft: [planner.plan_fft_forward(nx), planner.plan_fft_forward(ny)],
            ifft: [planner.plan_fft_inverse(nx), planner.plan_fft_inverse(ny)],
        }
    }

    /// The points, in order.
    pub fn points(&self) -> Vec<Vec3> {
        (0..self.nx * self.ny)
            .map(|m| {
                [
                    (m / self.ny) as f64 * self.h[0],
                    (m % self.ny) as f64 * self.h[1],
                    self.z,
                ]
            })
            .collect()
    }

    /// In-place 2-D DFT of row-major (N_x × N_y) data, unnormalized (e^{∓2πi(ai/N_x + bj/N_y)},
    /// the minus sign forward).
    pub fn transform(&self, data: &mut [Complex64], inverse: bool) {
        let plans = if inverse { &self.ifft } else { &self.fft };
        for row in data.chunks_mut(self.ny) {
            plans[1].process(row);
        }
        let mut column = vec![Complex64::new(0.0, 0.0); self.nx];
        for j in 0..self.ny {
            for i in 0..self.nx {
                column[i] = data[i * self.ny + j];
            }
            plans[0].process(&mut column);
            for i in 0..self.nx {
                data[i * self.ny + j] = column[i];
            }
        }
    }
}

/// The wave kernels of [`DirectEwald::fourier_part`] applied to real strengths: the Stokeslet part
/// (real) and the stresslet and rotlet parts (the factors of i).
fn wave_kernels(
    k: Vec3,
    scalar: f64,
    rot_scalar: f64,
    f: Vec3,
    s: [[f64; 3]; 3],
    t: Vec3,
) -> (Vec3, Vec3) {
    let k2 = dot(k, k);
    let kf = dot(k, f);
    let trace = s[0][0] + s[1][1] + s[2][2];
    let sk: Vec3 = std::array::from_fn(|i| dot(s[i], k));
    let stk: Vec3 = std::array::from_fn(|i| (0..3).map(|j| k[j] * s[j][i]).sum());
    let ksk = dot(k, sk);
    let kt = crate::geometry::vec3::cross(k, t);
    let real = std::array::from_fn(|i| scalar * (k2 * f[i] - k[i] * kf));
    let imaginary = std::array::from_fn(|i| {
        scalar * (k2 * (stk[i] + sk[i] + k[i] * trace) - 2.0 * k[i] * ksk) + rot_scalar * kt[i]
    });
    (real, imaginary)
}

impl DirectEwald {
    /// The periodic sum of general singularities at `sources`, evaluated at `targets` (none of
    /// which may coincide with a source modulo the box): real-space images plus
    /// [`DirectEwald::fourier_part`]. Cost O(N_s·N_t·images + (N_s + N_t)·waves).
    ///
    /// # Errors
    /// A non-finite coordinate or strength, or a target on a source.
    ///
    /// # Panics
    /// If `sources` and `strengths`, or `targets` and `velocities`, differ in length.
    #[track_caller]
    pub fn evaluate_singularities(
        &self,
        sources: &[Vec3],
        strengths: &[Singularity],
        targets: &[Vec3],
        par: Parallelism,
        velocities: &mut [Vec3],
    ) -> Result<(), StokesError> {
        self.fourier_part(sources, strengths, targets, par, velocities)?;
        let xi = self.params.xi;
        let lmin = self
            .bx
            .lengths()
            .iter()
            .fold(f64::INFINITY, |a, &b| a.min(b));
        let tiny = 1e-12 * lmin;
        let inv_8pi = 1.0 / (8.0 * PI);
        for_chunks(par, velocities, |offset, chunk| {
            for (dt, vt) in chunk.iter_mut().enumerate() {
                let t = offset + dt;
                let xt = targets[t];
                for (s, (y, st)) in sources.iter().zip(strengths).enumerate() {
                    for r in self.real_space_separations([xt[0] - y[0], xt[1] - y[1], xt[2] - y[2]])
                    {
                        if norm(r) <= tiny {
                            return Err(StokesError::Coincident {
                                target_index: t,
                                source_index: s,
                                distance: norm(r),
                            });
                        }
                        let u = add(
                            add(
                                hasimoto_real_apply(r, xi, st.force),
                                hasimoto_stresslet_real_apply(r, xi, &st.stresslet),
                            ),
                            hasimoto_rotlet_real_apply(r, xi, st.torque),
                        );
                        for i in 0..3 {
                            vt[i] += u[i] * inv_8pi;
                        }
                    }
                }
            }
            Ok(())
        })
    }
}
