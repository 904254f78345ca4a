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
//! the rate k² D(k) if and only if D(k) > 0. At k = 0 the bracket over k² is Δ² + Δ δz, the moments of
//! VALIDATION.md's local flux, so D(0) > 0 for every table with a Δ > 0. A table that is held at its
//! last value up to the cutoff and then drops to zero (a top hat in δz) has D(k) < 0 near kR ≈ 5–6:
//! the steady profile then grows a train of spikes spaced about R apart that no mesh refinement
//! removes. The check evaluates S(k) = D(k)/D(0) on every z-plane of the interpolated table (as the
//! flux reads it, extension to R included) for wavenumbers up to 16π/R and reports the smallest.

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

/// The midpoint samples (δz, Δ) of both roles at height `z` on an n × n grid of [0, R]², the weight of
/// each d² (times 2 for both signs of δy), with the cell size d.
fn samples(table: &Interpolator, z: f64, step: f64, out: &mut Vec<(f64, f64)>) -> f64 {
    let r = table.cutoff();
    let n = ((r / step).ceil() as usize).max(8);
    let d = r / n as f64;
    out.clear();
    for iz in 0..n {
        let dz = (iz as f64 + 0.5) * d;
        for iy in 0..n {
            let dy = (iy as f64 + 0.5) * d;
            for role in [Role::NearCenter, Role::NearWall] {
                let delta = table.delta(role, z, dy, dz);
                if delta > 0.0 {
                    out.push((dz, delta));
                }
            }
        }
    }
    2.0 * d * d
}

/// 2K1 + K2 at height `z`: Σ_roles ∫₀^R dδz ∫_{−R}^{R} dδy δz (Δ² + Δ δz), the k → 0 limit of the
/// bracket above, and the collisions' diffusivity per unit cell number density in the local limit
/// (VALIDATION.md: F ≈ −K1(γ̇n²)′ − K2 γ̇ n n′ = −(2K1 + K2) γ̇ n n′ − K1 γ̇′ n²). Midpoint rule with
/// step ≤ `step`.
pub fn local_moment(table: &Interpolator, z: f64, step: f64) -> f64 {
    let mut s = Vec::new();
    let w = samples(table, z, step, &mut s);
    w * s.iter().map(|&(dz, a)| dz * (a * a + a * dz)).sum::<f64>()
}

/// The smallest S(k) of `table` over its z-axis `zs` and k ∈ (0, 16π/R], from a midpoint rule in δy,
/// δz with step `step` (R/step ≥ 8 cells). `None` if the table is zero everywhere.
pub fn minimum(table: &Interpolator, zs: &[f64], step: f64) -> Option<SymbolMinimum> {
    let r = table.cutoff();
    let n_k = 128;
    let k_max = 16.0 * std::f64::consts::PI / r;
    let mut best: Option<SymbolMinimum> = None;
    let mut samples_z = Vec::new();
    for &z in zs {
        samples(table, z, step, &mut samples_z);
        let samples = &samples_z;
        let d0: f64 = samples.iter().map(|&(dz, a)| dz * (a * a + a * dz)).sum();
        if d0 <= 0.0 {
            continue;
        }
        for j in 1..=n_k {
            let k = k_max * j as f64 / n_k as f64;
            let dk: f64 = samples
                .iter()
                .map(|&(dz, a)| dz * (1.0 - (k * a).cos() + (k * dz).cos() - (k * (a + dz)).cos()))
                .sum::<f64>()
                / (k * k);
            let value = dk / d0;
            if best.is_none_or(|b| value < b.value) {
                best = Some(SymbolMinimum { value, k, z });
            }
        }
    }
    best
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
