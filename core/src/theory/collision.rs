//! Collisional fluxes, seed eqs. (3a)–(3c), and their Galerkin tensors f_ijm.
//!
//! The flux of species S across the plane z, from collisions with partners of species Q, counts the
//! bodies of S that cross the plane per unit time and area:
//!
//! F(z) = ∫₀^R dδz ∫_{−R}^{R} dδy [ ∫₀^{Δ↑} n_S(z − b) n_Q(z − b − δz) δu db
//!                                 − ∫₀^{Δ↓} n_S(z + b) n_Q(z + b + δz) δu db ],
//!
//! the first term the upper body of a pair displaced up across z, the second the lower body displaced
//! down. Which of the two is the near-center body follows from the side of the centerline the pair's
//! middle lies on, so the flux is exactly antisymmetric about the centerline for a symmetric profile.
//! Δ is looked up at the plane z (the body's final position lies within Δ of it), δu = γ̇(z_c) δz is the
//! relative velocity of the pair with the shear rate (nonlocal part κ/2 included) at the displaced
//! body's start z_c (see [`Channel::relative_velocity`]). With profiles as volume fractions φ = nV, the flux of φ_S carries a
//! factor 1/V_Q.
//!
//! The integrals use steps no larger than the input's integration step (seed §II.B: 0.05 a), refined
//! near zero separation and zero displacement so that configurations within one element of the wall are
//! resolved (see [`PairKernel::for_each_sample`]).

use super::channel::Channel;
use super::mesh::Mesh;
use super::table::{Interpolator, Role};
use crate::linalg::Dense;

/// Gauss points per element for the outer (test-function) integral.
const OUTER_GAUSS: usize = 2;

/// The functions the flux is tested against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TestSpace {
    /// The P1 hats ψ_i (one row per node): ⟨ψ_i, J⟩, the seed's eq. (4)–(7).
    Hats,
    /// The indicator of each element (one row per element): ∫_e J, equivalently the P1 Galerkin form
    /// ⟨ψ_i′, J⟩ = 0 of the conservation law ∂_z J = 0 with no-flux walls.
    Elements,
}

/// One pair kind in one channel: the quadrature of the flux integrals.
#[derive(Debug, Clone, Copy)]
pub struct PairKernel<'a> {
    /// The channel.
    pub channel: &'a Channel,
    /// The displacement table of the crossing species (its Δ in either role).
    pub table: &'a Interpolator,
    /// Midpoint-rule step.
    pub step: f64,
}

/// Cell boundaries of a midpoint grid on [0, x]: cells of `fine` / 8 up to `fine`, then cells no longer
/// than `step` (equal in size) up to x.
fn graded_edges(x: f64, fine: f64, step: f64, out: &mut Vec<f64>) {
    out.clear();
    out.push(0.0);
    if x <= 0.0 {
        return;
    }
    let fine = fine.min(x);
    for k in 1..=8 {
        out.push(fine * k as f64 / 8.0);
    }
    let rest = x - fine;
    if rest > 1e-14 * x {
        let n = (rest / step).ceil().max(1.0) as usize;
        for k in 1..=n {
            out.push(fine + rest * k as f64 / n as f64);
        }
    }
}

impl PairKernel<'_> {
    /// Calls `visit(w, z_cross, z_partner)` for every quadrature sample of the flux across the plane `z`,
    /// the flux being Σ w · n_S(z_cross) · n_Q(z_partner).
    ///
    /// δz: midpoint rule on a grid graded toward 0 (cells of `fine`/8 below `fine`, then ≤ `step`);
    /// δy: midpoint rule with step ≤ `step`. For each δz the b-integrals of all δy samples share one
    /// b-grid, graded the same way: on each cell the integrand is taken linear in b and the part of the
    /// cell below each sample's Δ is integrated exactly, so ∫₀^Δ g db is exact to O(Δ³) as Δ → 0 and
    /// near-wall configurations (b, δz ≲ one element) are resolved.
    pub fn for_each_sample(&self, z: f64, fine: f64, mut visit: impl FnMut(f64, f64, f64)) {
        let r = self.table.cutoff();
        let ny = (r / self.step).ceil().max(1.0) as usize;
        let ddy = r / ny as f64;
        let (half, lz) = (self.channel.half, self.channel.lz);
        let mut dz_edges = Vec::new();
        graded_edges(r, fine, self.step, &mut dz_edges);
        let mut deltas = vec![0.0; ny];
        let stencils: Vec<_> = (0..ny)
            .map(|ky| self.table.dy_stencil((ky as f64 + 0.5) * ddy))
            .collect();
        let mut b_edges = Vec::new();
        let mut node_w: Vec<f64> = Vec::new();
        for cell in dz_edges.windows(2) {
            let dz = 0.5 * (cell[0] + cell[1]);
            let ddz = cell[1] - cell[0];
            // Upper body crossing upward: its pair's middle is below z.
            let up = if z - 0.5 * dz < half {
                (Role::NearCenter, z)
            } else {
                (Role::NearWall, lz - z)
            };
            // Lower body crossing downward: its pair's middle is above z.
            let down = if z + 0.5 * dz < half {
                (Role::NearWall, z)
            } else {
                (Role::NearCenter, lz - z)
            };
            for (sign, (role, zl)) in [(1.0, up), (-1.0, down)] {
                self.table.delta_row(role, zl, dz, &stencils, &mut deltas);
                let dmax = deltas.iter().copied().fold(0.0, f64::max);
                if dmax <= 0.0 {
                    continue;
                }
                graded_edges(dmax, fine, self.step, &mut b_edges);
                node_w.clear();
                node_w.resize(b_edges.len(), 0.0);
                // Sweep the b-cells upward with the displacements sorted: a sample covers every cell
                // below its Δ fully and the one containing Δ partly.
                if deltas.windows(2).all(|w| w[0] >= w[1]) {
                    // Δ usually falls with δy: already sorted, backwards.
                    deltas.reverse();
                } else {
                    deltas.sort_unstable_by(|a, b| a.total_cmp(b));
                }
                let mut next = deltas.partition_point(|&d| d <= 0.0);
                // Both signs of δy: Δ is even in δy.
                let wy = 2.0 * ddy;
                for (c, be) in b_edges.windows(2).enumerate() {
                    if next == ny {
                        break;
                    }
                    let db = be[1] - be[0];
                    let (mut w1, mut w2) = (0.0, 0.0);
                    while next < ny && deltas[next] < be[1] {
                        let cov = deltas[next] - be[0];
                        w1 += cov;
                        w2 += cov * cov;
                        next += 1;
                    }
                    let full = (ny - next) as f64;
                    w1 += full * db;
                    w2 += full * db * db;
                    w2 /= 2.0 * db;
                    node_w[c] += wy * (w1 - w2);
                    node_w[c + 1] += wy * w2;
                }
                for (&b, &wb) in b_edges.iter().zip(&node_w) {
                    if wb == 0.0 {
                        continue;
                    }
                    let zc = z - sign * b;
                    let zp = zc - sign * dz;
                    let du = self.channel.relative_velocity(zc, dz);
                    visit(sign * ddz * wb * du, zc, zp);
                }
            }
        }
    }

    /// The flux of φ_S across the plane z for volume-fraction profiles given as functions, with partner
    /// body volume `partner_volume`, the δz and b grids refined below `fine`. A direct evaluation, for
    /// tests and diagnostics.
    pub fn flux(
        &self,
        z: f64,
        fine: f64,
        phi_s: impl Fn(f64) -> f64,
        phi_q: impl Fn(f64) -> f64,
        partner_volume: f64,
    ) -> f64 {
        let mut f = 0.0;
        self.for_each_sample(z, fine, |w, zc, zp| f += w * phi_s(zc) * phi_q(zp));
        f / partner_volume
    }
}

/// The Galerkin collision tensor f_ijm = ⟨ψ_i, F[ψ_j, ψ_m]⟩ (seed §II.B), with ψ_i, ψ_j on the crossing
/// species' mesh and ψ_m on the partner's. Sparse: entries `(i, j, m, value)` sorted by (i, j, m).
///
/// Assembly costs one pass of [`PairKernel::for_each_sample`] per outer quadrature point (two per
/// element); it is done once per table and mesh and reused for every hematocrit and D̄.
#[derive(Debug, Clone)]
pub struct CollisionTensor {
    rows: usize,
    entries: Vec<(u32, u32, u32, f64)>,
}

impl CollisionTensor {
    /// Assembles the tensor of `kernel` for crossing species on `mesh_s` and partners on `mesh_q`
    /// (the same mesh for self-collisions), partner body volume `partner_volume`.
    pub fn assemble(
        kernel: &PairKernel<'_>,
        mesh_s: &Mesh,
        mesh_q: &Mesh,
        partner_volume: f64,
        tests: TestSpace,
    ) -> Self {
        Self::assemble_elements(kernel, mesh_s, mesh_q, partner_volume, tests, |_| true)
    }

    /// [`Self::assemble`] over the crossing species' elements `e` with `keep(e)` only: the rows
    /// those elements' test functions own, exactly as the whole assembly computes them.
    pub fn assemble_elements(
        kernel: &PairKernel<'_>,
        mesh_s: &Mesh,
        mesh_q: &Mesh,
        partner_volume: f64,
        tests: TestSpace,
        keep: impl Fn(usize) -> bool,
    ) -> Self {
        let (ns, nq) = (mesh_s.nodes(), mesh_q.nodes());
        let rows = match tests {
            TestSpace::Hats => ns,
            TestSpace::Elements => mesh_s.n,
        };
        // Dense accumulator for the two test rows of one element; the box of touched (j, m) is scanned
        // and cleared after each element.
        let mut acc = vec![0.0f64; 2 * ns * nq];
        let mut entries: Vec<(u32, u32, u32, f64)> = Vec::new();
        for e in (0..mesh_s.n).filter(|&e| keep(e)) {
            let (mut j_lo, mut j_hi, mut m_lo, mut m_hi) = (usize::MAX, 0usize, usize::MAX, 0usize);
            for (zq, wq) in mesh_s.element_rule(e, OUTER_GAUSS, false) {
                let t = (zq - mesh_s.node(e)) / mesh_s.size(e);
                let test_values = match tests {
                    TestSpace::Hats => [1.0 - t, t],
                    TestSpace::Elements => [1.0, 0.0],
                };
                let w_scale = wq / partner_volume;
                kernel.for_each_sample(zq, kernel.step, |w, zc, zp| {
                    let (Some((kc, tc)), Some((kp, tp))) = (mesh_s.locate(zc), mesh_q.locate(zp))
                    else {
                        return;
                    };
                    j_lo = j_lo.min(kc);
                    j_hi = j_hi.max(kc + 1);
                    m_lo = m_lo.min(kp);
                    m_hi = m_hi.max(kp + 1);
                    let w = w_scale * w;
                    let pj = [1.0 - tc, tc];
                    let pm = [1.0 - tp, tp];
                    for (li, &ti) in test_values.iter().enumerate() {
                        let wt = w * ti;
                        for (dj, &vj) in pj.iter().enumerate() {
                            let base = (li * ns + kc + dj) * nq + kp;
                            let wj = wt * vj;
                            acc[base] += wj * pm[0];
                            acc[base + 1] += wj * pm[1];
                        }
                    }
                });
            }
            if j_lo == usize::MAX {
                continue;
            }
            for li in 0..2 {
                for j in j_lo..=j_hi {
                    let row = (li * ns + j) * nq;
                    for m in m_lo..=m_hi {
                        let v = acc[row + m];
                        if v != 0.0 {
                            entries.push(((e + li) as u32, j as u32, m as u32, v));
                            acc[row + m] = 0.0;
                        }
                    }
                }
            }
        }
        entries.sort_unstable_by_key(|&(i, j, m, _)| (i, j, m));
        let mut merged: Vec<(u32, u32, u32, f64)> = Vec::with_capacity(entries.len());
        for en in entries {
            match merged.last_mut() {
                Some(last) if (last.0, last.1, last.2) == (en.0, en.1, en.2) => last.3 += en.3,
                _ => merged.push(en),
            }
        }
        CollisionTensor {
            rows,
            entries: merged,
        }
    }

    /// This tensor with the rows `replace(i)` taken from `other` instead (an element-test tensor whose
    /// elements were re-assembled with [`Self::assemble_elements`]).
    pub fn with_rows(&self, other: &CollisionTensor, replace: impl Fn(usize) -> bool) -> Self {
        let mut entries: Vec<(u32, u32, u32, f64)> = self
            .entries
            .iter()
            .filter(|en| !replace(en.0 as usize))
            .chain(other.entries.iter().filter(|en| replace(en.0 as usize)))
            .copied()
            .collect();
        entries.sort_unstable_by_key(|&(i, j, m, _)| (i, j, m));
        CollisionTensor {
            rows: self.rows,
            entries,
        }
    }

    /// Number of stored entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the tensor has no entries (all Δ zero).
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// out_i += Σ_jm f_ijm s_j q_m.
    pub fn apply(&self, s: &[f64], q: &[f64], out: &mut [f64]) {
        for &(i, j, m, v) in &self.entries {
            out[i as usize] += v * s[j as usize] * q[m as usize];
        }
    }

    /// [`Self::apply`], and magnitude_i += Σ_jm |f_ijm s_j q_m|: the size of the terms that sum to row
    /// i, for a residual's scale, in the same pass.
    pub fn apply_with_magnitude(
        &self,
        s: &[f64],
        q: &[f64],
        out: &mut [f64],
        magnitude: &mut [f64],
    ) {
        for &(i, j, m, v) in &self.entries {
            let t = v * s[j as usize] * q[m as usize];
            out[i as usize] += t;
            magnitude[i as usize] += t.abs();
        }
    }

    /// The matrix C_ij = Σ_m f_ijm q_m: the flux as a linear map of the crossing species' profile for a
    /// fixed partner profile.
    pub fn contract_partner(&self, q: &[f64], cols: usize) -> Dense {
        let mut c = Dense::zeros(self.rows, cols);
        for &(i, j, m, v) in &self.entries {
            c[(i as usize, j as usize)] += v * q[m as usize];
        }
        c
    }

    /// jac_ik += ∂/∂a_k Σ_jm f_ijm a_j a_m for a self-collision tensor.
    pub fn add_self_jacobian(&self, a: &[f64], jac: &mut Dense) {
        for &(i, j, m, v) in &self.entries {
            let (i, j, m) = (i as usize, j as usize, m as usize);
            jac[(i, j)] += v * a[m];
            jac[(i, m)] += v * a[j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::theory::input::FlowKind;
    use crate::theory::synthetic;
    use crate::theory::table::DeltaTable;
    use crate::theory::Kappa;

    /// A z-independent table, Δ(δy, δz) = amp · exp(−(δz/σ)² − (δy/σ)²), the same for both roles,
    /// on axes that reach `r`.
    fn uniform_table(amp: f64, sigma: f64, r: f64) -> DeltaTable {
        let ax = |n: usize| (0..=n).map(|k| r * k as f64 / n as f64).collect::<Vec<_>>();
        DeltaTable::from_fn(vec![0.0, 100.0], ax(24), ax(24), |_, dy, dz| {
            let v = amp * (-(dz / sigma).powi(2) - (dy / sigma).powi(2)).exp();
            (v, v)
        })
    }

    fn shear_channel(lz: f64) -> Channel {
        let mut input = synthetic::input(lz, FlowKind::Shear, None);
        input.kappa = Some(Kappa::Value(0.0));
        Channel::new(&input)
    }

    /// Oracle: a uniform suspension in uniform shear with symmetric Δ has zero net collision flux.
    #[test]
    fn uniform_suspension_in_uniform_shear_has_zero_flux() {
        let ch = shear_channel(40.0);
        let table = Interpolator::new(&uniform_table(0.3, 1.2, 3.0), 3.0);
        let k = PairKernel {
            channel: &ch,
            table: &table,
            step: 0.05,
        };
        let up = {
            let mut s = 0.0;
            k.for_each_sample(10.0, 0.0625, |w, _, _| s += w.max(0.0));
            s
        };
        for &z in &[5.0, 9.3, 14.0] {
            let f = k.flux(z, 0.0625, |_| 0.2, |_| 0.2, 1.0);
            assert!(
                f.abs() < 1e-13 * up,
                "flux {f} at z = {z} (upward part {up})"
            );
        }
    }

    /// Shear-induced diffusion runs down the gradient.
    #[test]
    fn flux_runs_down_the_gradient() {
        let ch = shear_channel(40.0);
        let table = Interpolator::new(&uniform_table(0.3, 1.2, 3.0), 3.0);
        let k = PairKernel {
            channel: &ch,
            table: &table,
            step: 0.05,
        };
        let f = k.flux(10.0, 0.0625, |z| 0.01 * z, |z| 0.01 * z, 1.0);
        assert!(f < 0.0, "{f}");
    }
}
