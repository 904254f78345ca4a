//! Whether a Δ table makes collisions diffusive at every wavelength: the symbol of the linearized
//! collision operator.
//!
//! Linearize the collision flux (seed eq. 3) about a uniform suspension n̄ in uniform shear γ̇, with the
//! table's Δ at one height z, for a perturbation n̄ ε e^{ikz}. Both bodies of a pair carry the
//! perturbation, and the part of the flux that changes the profile (the part in quadrature with it) is
//! F̂ = −i k D(k) φ̂ with
//!
//! D(k) ∝ (1/k²) ∫₀^R dδz ∫_{−R}^{R} dδy δz Σ_roles [1 − cos kΔ + cos kδz − cos k(Δ + δz)],
//!
//! the sum over the near-center body displaced up and the near-wall body displaced down; the
//! in-phase part is a drift, which moves a perturbation without growing it. A perturbation decays at
//! the rate k² D(k) if and only if D(k) > 0. At k = 0 the bracket over k² is Δ² + Δ δz, the moments
//! of the local flux (docs/references.md "Theory-solver oracles"), so D(0) > 0 for every table with
//! a Δ > 0. A table that is held at its last value up to the cutoff and then drops to zero (a top
//! hat in δz) has D(k) < 0 near kR ≈ 5–6: the steady profile then grows a train of spikes spaced
//! about R apart that no mesh refinement removes. The check evaluates S(k) = D(k)/D(0) on every
//! z-plane of the interpolated table (as the flux reads it, extension to R included) for 32
//! wavenumbers up to 8π/R and reports the smallest.

use super::table::{Interpolator, Role};

/// S(k) below this is reported: a collision operator that amplifies some wavelength.
pub const SYMBOL_WARNING: f64 = -1e-3;

/// The most negative S(k) = D(k)/D(0) of one table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymbolMinimum {
    /// The smallest S(k) found.
    pub value: f64,
    /// The wavenumber there, in 1/a.
    pub k: f64,
    /// The z-plane of the table there, in a.
    pub z: f64,
}

/// Cells per unit of R at most in the checks' midpoint rule: the check and the moments need the
/// shape of Δ, not the flux's accuracy.
const CELLS: usize = 32;

/// Wavenumbers sampled in (0, 8π/R], kR in steps of π/4.
const WAVENUMBERS: usize = 32;

/// One z-plane of a table: 2K1 + K2 there, and the most negative S(k).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// The height of the plane, in a.
    pub z: f64,
    /// 2K1 + K2 = Σ_roles ∫₀^R dδz ∫_{−R}^{R} dδy δz (Δ² + Δ δz): D(0) of the bracket above, and the
    /// collisions' diffusivity per unit cell number density in the local limit
    /// (docs/references.md "Theory-solver oracles": F ≈ −K1(γ̇n²)′ − K2 γ̇ n n′ =
    /// −(2K1 + K2) γ̇ n n′ − K1 γ̇′ n²).
    pub moment: f64,
    /// The smallest S(k) = D(k)/D(0) over k ∈ (0, 8π/R] and where, if Δ is not zero on the plane.
    pub minimum: Option<SymbolMinimum>,
}

/// [`Plane`] at every height of `zs`, from a midpoint rule in δy, δz with cells no larger than
/// `step` nor smaller than R/32. The bracket is evaluated as
/// (1 − cos kΔ)(1 + cos kδz) + sin kΔ sin kδz.
pub fn planes(table: &Interpolator, zs: &[f64], step: f64) -> Vec<Plane> {
    let r = table.cutoff();
    let n = ((r / step).ceil() as usize).clamp(8, CELLS);
    let d = r / n as f64;
    let weight = 2.0 * d * d;
    let k_max = 8.0 * std::f64::consts::PI / r;
    let dz: Vec<f64> = (0..n).map(|i| (i as f64 + 0.5) * d).collect();
    // (cos, sin) of k δz for every k and δz, shared by the planes.
    let ks: Vec<f64> = (1..=WAVENUMBERS)
        .map(|j| k_max * j as f64 / WAVENUMBERS as f64)
        .collect();
    let trig: Vec<Vec<(f64, f64)>> = ks
        .iter()
        .map(|&k| dz.iter().map(|&z| ((k * z).cos(), (k * z).sin())).collect())
        .collect();
    let mut deltas = vec![Vec::with_capacity(2 * n); n];
    zs.iter()
        .map(|&z| {
            for (row, &dzi) in deltas.iter_mut().zip(&dz) {
                row.clear();
                for iy in 0..n {
                    let dy = (iy as f64 + 0.5) * d;
                    for role in [Role::NearCenter, Role::NearWall] {
                        let delta = table.delta(role, z, dy, dzi);
                        if delta > 0.0 {
                            row.push(delta);
                        }
                    }
                }
            }
            let moment = weight
                * deltas
                    .iter()
                    .zip(&dz)
                    .map(|(row, &z)| row.iter().map(|&a| z * (a * a + a * z)).sum::<f64>())
                    .sum::<f64>();
            let minimum = (moment > 0.0).then(|| {
                // Σ over a row's Δ of (1 − cos k_j Δ) and sin k_j Δ for every k_j = j k_1, by the
                // angle-addition recurrence from k_1 (one sin_cos per Δ).
                let mut c = vec![0.0; WAVENUMBERS * n];
                let mut sn = vec![0.0; WAVENUMBERS * n];
                for (r, row) in deltas.iter().enumerate() {
                    for &a in row {
                        let (s1, c1) = (ks[0] * a).sin_cos();
                        let (mut sj, mut cj) = (s1, c1);
                        for j in 0..WAVENUMBERS {
                            c[j * n + r] += 1.0 - cj;
                            sn[j * n + r] += sj;
                            (sj, cj) = (sj * c1 + cj * s1, cj * c1 - sj * s1);
                        }
                    }
                }
                ks.iter()
                    .zip(&trig)
                    .enumerate()
                    .map(|(j, (&k, tz))| {
                        let dk: f64 = dz
                            .iter()
                            .zip(tz)
                            .enumerate()
                            .map(|(r, (&zz, &(cz, sz)))| {
                                zz * (c[j * n + r] * (1.0 + cz) + sn[j * n + r] * sz)
                            })
                            .sum::<f64>()
                            * weight
                            / (k * k);
                        SymbolMinimum {
                            value: dk / moment,
                            k,
                            z,
                        }
                    })
                    .fold(None, |best: Option<SymbolMinimum>, m| match best {
                        Some(b) if b.value <= m.value => Some(b),
                        _ => Some(m),
                    })
                    .expect("at least one wavenumber")
            });
            Plane { z, moment, minimum }
        })
        .collect()
}

/// The most negative S(k) over `planes`.
pub fn worst(planes: &[Plane]) -> Option<SymbolMinimum> {
    planes
        .iter()
        .filter_map(|p| p.minimum)
        .fold(None, |best, m| match best {
            Some(b) if b.value <= m.value => Some(b),
            _ => Some(m),
        })
}

/// The smallest S(k) of `table` over the heights `zs` ([`planes`]); `None` if Δ is zero on all.
pub fn minimum(table: &Interpolator, zs: &[f64], step: f64) -> Option<SymbolMinimum> {
    worst(&planes(table, zs, step))
}

/// 2K1 + K2 at height `z` by linear interpolation between the [`Plane`]s (held beyond the ends).
pub fn moment_at(planes: &[Plane], z: f64) -> f64 {
    match planes.iter().position(|p| p.z >= z) {
        None => planes.last().map_or(0.0, |p| p.moment),
        Some(0) => planes[0].moment,
        Some(i) => {
            let (a, b) = (&planes[i - 1], &planes[i]);
            a.moment + (b.moment - a.moment) * (z - a.z) / (b.z - a.z)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::theory::table::DeltaTable;

    fn table(f: impl Fn(f64, f64) -> f64, dz: Vec<f64>, dy: Vec<f64>) -> DeltaTable {
        DeltaTable::from_fn(vec![1.0, 5.0], dy, dz, |_, y, z| (f(y, z), f(y, z)))
    }

    /// A smooth Δ that decays to zero well inside R is diffusive at every wavelength.
    #[test]
    fn a_decaying_table_is_diffusive() {
        let axis: Vec<f64> = (0..=30).map(|k| 0.1 * k as f64).collect();
        let t = table(
            |y, z| 0.1 * (-(z / 1.2f64).powi(2) - (y / 1.2f64).powi(2)).exp(),
            axis.clone(),
            axis,
        );
        let m = minimum(&Interpolator::new(&t, 3.0), &[1.0, 5.0], 0.05).unwrap();
        assert!(m.value > SYMBOL_WARNING, "{m:?}");
    }

    /// A top hat in δz (Δ constant out to R, where the cutoff drops it) has a negative symbol near
    /// kR ≈ 5–6, tending to a limit as Δ/R → 0; extended by the linear decay to zero at R it has none.
    #[test]
    fn a_top_hat_is_not_diffusive_and_a_decaying_table_extended_to_r_is() {
        let flat = |amp: f64| table(move |_, _| amp, vec![0.0, 3.0], vec![0.0, 3.0]);
        let mut values = Vec::new();
        for amp in [0.001, 0.01, 0.1] {
            // Tabulated up to R = 3 with a cutoff just beyond: held to R, a top hat.
            let hat = Interpolator::new(&flat(amp), 3.0 + 1e-9);
            let m = minimum(&hat, &[1.0], 0.02).unwrap();
            eprintln!(
                "top hat, Δ = {amp}: S(k) = {:.4} at kR = {:.2}",
                m.value,
                m.k * 3.0
            );
            assert!(m.value < -0.01, "{m:?}");
            assert!((4.0..7.0).contains(&(m.k * 3.0)), "{m:?}");
            values.push(m.value);
        }
        // The small-Δ limit: Δ = 0.001 and 0.01 agree within 10 %.
        assert!(
            ((values[0] - values[1]) / values[1]).abs() < 0.1,
            "{values:?}"
        );
        // A far-field-like Δ ∝ 1/(1 + δz²) tabulated to δz = δy = 2 and extended to zero at R = 3:
        // δz Δ falls beyond δz = 1, and the symbol stays positive.
        let axis: Vec<f64> = (0..=8).map(|k| 0.25 * k as f64).collect();
        let decaying = table(
            |y, z| 0.2 / (1.0 + z * z) * (-(y / 1.5f64).powi(2)).exp(),
            axis.clone(),
            axis,
        );
        let m = minimum(&Interpolator::new(&decaying, 3.0), &[1.0], 0.02).unwrap();
        eprintln!(
            "decaying, extended to zero at R: S(k) ≥ {:.4} (kR = {:.2})",
            m.value,
            m.k * 3.0
        );
        assert!(m.value > SYMBOL_WARNING, "{m:?}");
    }
}
