//! What users read off a solved profile: the cell-free layer, the centerline volume fraction, the
//! trace species' peak and near-wall enrichment; and D̄ fitted to a target cell-free layer.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::error::TheoryError;
use super::input::defaults;
use super::newton::NewtonStep;
use super::solver::{PreparedTheory, RbcSolution, TraceSolution};

/// Scalar outputs of one prediction. Every number is finite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Hematocrit.
    pub ht: f64,
    /// D̄ used.
    pub d_bar: f64,
    /// κ used.
    pub kappa: f64,
    /// Position of the first concentration peak from the wall, in a.
    pub first_peak_z_a: f64,
    /// Cell-free layer l: first peak minus the cell's half z-extent, in a (seed §IV.A, Fig. 13).
    pub cfl_thickness_a: f64,
    /// The same in µm.
    pub cfl_thickness_um: f64,
    /// Center-of-mass volume fraction at the centerline.
    pub centerline_phi: f64,
    /// Largest volume fraction of the profile.
    pub max_phi: f64,
    /// Smallest nodal volume fraction (slightly negative values are the Galerkin solution's
    /// undershoot at the edge of the cell-free layer).
    pub min_phi: f64,
    /// Newton iterations of the RBC solve.
    pub newton_iterations: usize,
    /// Final scaled residual of the RBC solve.
    pub residual: f64,
    /// The RBC solve's Newton history: residual and step length per iteration.
    pub newton_history: Vec<NewtonStep>,
    /// Wall-clock seconds of the solves (assembly excluded).
    pub seconds: f64,
    /// Trace species: position of its concentration peak, in a.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace_peak_z_a: Option<f64>,
    /// Trace species: peak concentration relative to the channel mean.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace_peak_relative: Option<f64>,
    /// Trace species: mean concentration of centers within 200 nm (surface-to-wall) of the wall,
    /// relative to the channel mean.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace_wall_ratio: Option<f64>,
    /// Trace species: Newton iterations.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace_newton_iterations: Option<usize>,
    /// Trace species: final scaled residual.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace_residual: Option<f64>,
}

/// A full prediction at one hematocrit.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Prediction {
    /// RBC profile.
    pub rbc: RbcSolution,
    /// Trace profile, if the input has a trace species.
    pub trace: Option<TraceSolution>,
    /// Scalar outputs.
    pub summary: Summary,
}

/// Parabolic refinement of a maximum at node k of uniformly spaced samples.
fn refine_peak(z: &[f64], v: &[f64], k: usize) -> f64 {
    if k == 0 || k + 1 >= v.len() {
        return z[k];
    }
    let (a, b, c) = (v[k - 1], v[k], v[k + 1]);
    let denom = a - 2.0 * b + c;
    if denom >= 0.0 {
        return z[k];
    }
    let shift = (0.5 * (a - c) / denom).clamp(-0.5, 0.5);
    z[k] + shift * (z[k + 1] - z[k])
}

/// The first concentration peak from the wall: the first local maximum that reaches a quarter of the
/// profile's maximum (smaller wiggles at the edge of the cell-free layer are not peaks); the
/// centerline if the profile rises all the way to it.
pub fn first_peak(z: &[f64], phi: &[f64]) -> f64 {
    let max = phi.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let n = phi.len();
    for k in 1..n - 1 {
        if phi[k] >= 0.25 * max && phi[k] > phi[k - 1] && phi[k] >= phi[k + 1] {
            return refine_peak(z, phi, k);
        }
    }
    z[n - 1]
}

fn argmax(v: &[f64]) -> usize {
    v.iter()
        .enumerate()
        .fold(0, |best, (k, &x)| if x > v[best] { k } else { best })
}

impl PreparedTheory {
    /// Solves the RBC profile and, if the input has one, the trace species, and summarizes them.
    pub fn predict(&self, ht: f64, d_bar: f64) -> Result<Prediction, TheoryError> {
        let start = Instant::now();
        let rbc = self.solve_rbc(ht, d_bar)?;
        let trace = match self.trace() {
            Some(_) => Some(self.solve_trace(&rbc)?),
            None => None,
        };
        let seconds = start.elapsed().as_secs_f64();
        let summary = self.summarize(&rbc, trace.as_ref(), seconds);
        Ok(Prediction {
            rbc,
            trace,
            summary,
        })
    }

    fn summarize(&self, rbc: &RbcSolution, trace: Option<&TraceSolution>, seconds: f64) -> Summary {
        let input = self.input();
        let peak = first_peak(&rbc.z, &rbc.phi);
        let l = peak - input.cell_half_extent;
        let (mut t_peak, mut t_rel, mut t_wall, mut t_it, mut t_res) =
            (None, None, None, None, None);
        if let Some(t) = trace {
            let rel: Vec<f64> = t.phi.iter().map(|p| p / t.mean).collect();
            let k = argmax(&rel);
            t_peak = Some(refine_peak(&t.z, &rel, k));
            t_rel = Some(rel[k]);
            let band = defaults::WALL_BAND_NM * 1e-3 / input.physics.a_um;
            let z0 = t.z[0];
            let samples = 64;
            let avg = (0..samples)
                .map(|s| t.relative_at(z0 + band * (s as f64 + 0.5) / samples as f64))
                .sum::<f64>()
                / samples as f64;
            t_wall = Some(avg);
            t_it = Some(t.history.len());
            t_res = Some(t.residual);
        }
        Summary {
            ht: rbc.ht,
            d_bar: rbc.d_bar,
            kappa: self.channel().kappa,
            first_peak_z_a: peak,
            cfl_thickness_a: l,
            cfl_thickness_um: l * input.physics.a_um,
            centerline_phi: *rbc.phi.last().unwrap_or(&0.0),
            max_phi: rbc.phi.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            min_phi: rbc.phi.iter().copied().fold(f64::INFINITY, f64::min),
            newton_iterations: rbc.history.len(),
            residual: rbc.residual,
            newton_history: rbc.history.clone(),
            seconds,
            trace_peak_z_a: t_peak,
            trace_peak_relative: t_rel,
            trace_wall_ratio: t_wall,
            trace_newton_iterations: t_it,
            trace_residual: t_res,
        }
    }

    /// Finds D̄ ≥ 0 whose cell-free layer is `target_l` (in a) at hematocrit `ht`, by bisection on the
    /// bracket [0, D̄max] (D̄ thins the layer). Returns the fitted prediction.
    pub fn fit_d_bar(&self, ht: f64, target_l: f64) -> Result<Prediction, TheoryError> {
        if !(target_l.is_finite() && target_l > 0.0) {
            return Err(TheoryError::invalid(
                "fit_d_bar",
                format!("target must be > 0, got {target_l}"),
            ));
        }
        let l_of = |d: f64| self.predict(ht, d).map(|p| (p.summary.cfl_thickness_a, p));
        let (l0, p0) = l_of(0.0)?;
        if (l0 - target_l).abs() <= 1e-4 * target_l {
            return Ok(p0);
        }
        if target_l > l0 {
            return Err(TheoryError::invalid(
                "fit_d_bar",
                format!("target {target_l:.4} a is thicker than the layer without multibody diffusion ({l0:.4} a)"),
            ));
        }
        let mut hi = 0.005;
        let mut best = loop {
            let (l, p) = l_of(hi)?;
            if l <= target_l {
                break p;
            }
            hi *= 2.0;
            if hi > 1.0 {
                return Err(TheoryError::invalid(
                    "fit_d_bar",
                    format!("no D̄ ≤ 1 thins the layer to {target_l:.4} a"),
                ));
            }
        };
        let mut lo = if hi > 0.005 { 0.5 * hi } else { 0.0 };
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            let (l, p) = l_of(mid)?;
            if l > target_l {
                lo = mid;
            } else {
                hi = mid;
                best = p;
            }
            if (hi - lo) <= 1e-6 * hi.max(1e-6)
                || (best.summary.cfl_thickness_a - target_l).abs() <= 1e-4 * target_l
            {
                break;
            }
        }
        Ok(best)
    }
}
