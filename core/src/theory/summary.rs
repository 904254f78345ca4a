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
    /// Trace species: final relative residual.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace_residual: Option<f64>,
    /// The largest |φ_i − (φ_{i−1} + φ_{i+1})/2| of the RBC profile over its maximum: grid-scale
    /// structure (an oscillation, or a peak one or two elements wide).
    pub grid_oscillation: f64,
    /// What makes this profile suspicious, in words (empty when nothing does): a table whose collision
    /// operator is not diffusive, a peak beside the table's last height, grid-scale structure above
    /// [`OSCILLATION_WARNING`], no cell-free layer.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// [`Summary::grid_oscillation`] above this is reported: 0.5 % of the profile's maximum.
pub const OSCILLATION_WARNING: f64 = 5e-3;

/// A peak of the profile this close (in a) to the cc table's last height, with the table ending short
/// of the centerline, is reported: Δ is held at its last height beyond it.
pub const EDGE_PEAK_DISTANCE: f64 = 0.5;

/// The largest |φ_i − (φ_{i−1} + φ_{i+1})/2| over max φ, and where.
pub fn grid_oscillation(z: &[f64], phi: &[f64]) -> (f64, f64) {
    let max = phi.iter().copied().fold(0.0, f64::max);
    if max <= 0.0 {
        return (0.0, 0.0);
    }
    (1..phi.len().saturating_sub(1))
        .map(|i| ((phi[i] - 0.5 * (phi[i - 1] + phi[i + 1])).abs() / max, z[i]))
        .fold((0.0, 0.0), |best, c| if c.0 > best.0 { c } else { best })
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
        let (oscillation, oscillation_z) = grid_oscillation(&rbc.z, &rbc.phi);
        let mut warnings: Vec<String> = self.warnings().to_vec();
        if oscillation > OSCILLATION_WARNING {
            warnings.push(format!(
                "grid-scale structure: φ_i departs from the mean of its neighbours by {:.2} % of max φ \
                 at z = {oscillation_z:.3} a (threshold {} %); refine element_size to tell a sharp peak \
                 from an oscillation",
                100.0 * oscillation,
                100.0 * OSCILLATION_WARNING
            ));
        }
        let table_top = input.tables.cc.z.last().copied().unwrap_or(0.0);
        let half = self.mesh().center;
        if table_top < half - EDGE_PEAK_DISTANCE {
            let max = rbc.phi.iter().copied().fold(0.0, f64::max);
            let n = rbc.phi.len();
            if let Some(k) = (1..n - 1).find(|&k| {
                rbc.phi[k] >= 0.25 * max
                    && rbc.phi[k] > rbc.phi[k - 1]
                    && rbc.phi[k] >= rbc.phi[k + 1]
                    && (rbc.z[k] - table_top).abs() <= EDGE_PEAK_DISTANCE
            }) {
                warnings.push(format!(
                    "a peak at z = {:.3} a beside the cc table's last height {table_top} a: Δ is held at \
                     that height's values up to the centerline {half} a; extend the table there",
                    rbc.z[k]
                ));
            }
        }
        if l <= 0.0 {
            warnings.push(format!(
                "no cell-free layer: the first peak ({peak:.3} a) is no farther from the wall than the \
                 cell's half extent ({} a), so the layer l = {l:.3} a is not a thickness",
                input.cell_half_extent
            ));
        }
        Summary {
            grid_oscillation: oscillation,
            warnings,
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

    /// Finds D̄ ∈ [0, [`FIT_D_BAR_MAX`]] whose cell-free layer is `target_l` (in a) at hematocrit `ht`,
    /// within [`FIT_TOLERANCE`] of it.
    ///
    /// l(D̄) need be neither monotone nor continuous (the first peak can jump between peaks), so the
    /// fit scans the grid [`FIT_D_BAR_GRID`] for the first pair of neighbours whose layers bracket the
    /// target, bisects it, and accepts only a profile whose layer is the target within the tolerance;
    /// a bracket that closes on a jump is left for the next. A solve that fails on the grid is skipped.
    ///
    /// # Errors
    /// An invalid target; [`TheoryError::FitUnreachable`] when no D̄ in the range gives the target,
    /// saying what the range gives instead.
    pub fn fit_d_bar(&self, ht: f64, target_l: f64) -> Result<Prediction, TheoryError> {
        if !(target_l.is_finite() && target_l > 0.0) {
            return Err(TheoryError::invalid(
                "fit_d_bar",
                format!("target must be > 0, got {target_l}"),
            ));
        }
        let l_of = |d: f64| self.predict(ht, d).map(|p| (p.summary.cfl_thickness_a, p));
        let hits = |l: f64| (l - target_l).abs() <= FIT_TOLERANCE * target_l;
        let scan: Vec<(f64, LayerSolve)> = FIT_D_BAR_GRID.iter().map(|&d| (d, l_of(d))).collect();
        let mut jumps = Vec::new();
        for pair in scan.windows(2) {
            let (lo, hi) = (&pair[0], &pair[1]);
            let (Ok((l_lo, p_lo)), Ok((l_hi, p_hi))) = (&lo.1, &hi.1) else {
                continue;
            };
            if hits(*l_lo) {
                return Ok(p_lo.clone());
            }
            if hits(*l_hi) {
                return Ok(p_hi.clone());
            }
            if (l_lo - target_l) * (l_hi - target_l) > 0.0 {
                continue;
            }
            // Bisection on [a, b] with l(a) and l(b) on opposite sides of the target.
            let (mut a, mut b) = (lo.0, hi.0);
            let above_at_a = *l_lo > target_l;
            let (mut la, mut lb) = (*l_lo, *l_hi);
            for _ in 0..60 {
                let mid = 0.5 * (a + b);
                let Ok((l, p)) = l_of(mid) else {
                    break;
                };
                if hits(l) {
                    return Ok(p);
                }
                if (l > target_l) == above_at_a {
                    a = mid;
                    la = l;
                } else {
                    b = mid;
                    lb = l;
                }
                if b - a <= 1e-12 * b.max(1e-12) {
                    break;
                }
            }
            jumps.push(format!(
                "l jumps from {la:.4} to {lb:.4} a at D̄ ≈ {:.6}",
                0.5 * (a + b)
            ));
        }
        let solved: Vec<(f64, f64)> = scan
            .iter()
            .filter_map(|(d, r)| r.as_ref().ok().map(|(l, _)| (*d, *l)))
            .collect();
        let failed: Vec<String> = scan
            .iter()
            .filter_map(|(d, r)| r.as_ref().err().map(|e| format!("D̄ = {d}: {e}")))
            .collect();
        let mut reason = match (
            solved.iter().map(|s| s.1).reduce(f64::min),
            solved.iter().map(|s| s.1).reduce(f64::max),
        ) {
            (Some(lo), Some(hi)) => format!(
                "the layers found lie between {lo:.4} and {hi:.4} a ({})",
                solved
                    .iter()
                    .map(|(d, l)| format!("D̄ {d}: {l:.4}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            _ => "no D̄ of the range solved".to_string(),
        };
        if !jumps.is_empty() {
            reason.push_str(&format!("; {}", jumps.join("; ")));
        }
        if !failed.is_empty() {
            reason.push_str(&format!("; failed: {}", failed.join("; ")));
        }
        Err(TheoryError::FitUnreachable {
            target: target_l,
            d_max: FIT_D_BAR_MAX,
            reason,
        })
    }
}

/// One solve of the D̄ fit: the layer and its prediction, or why it failed.
type LayerSolve = Result<(f64, Prediction), TheoryError>;

/// The largest D̄ the fit searches.
pub const FIT_D_BAR_MAX: f64 = 1.0;

/// The D̄ the fit scans for a bracket, up to [`FIT_D_BAR_MAX`].
pub const FIT_D_BAR_GRID: [f64; 12] = [
    0.0,
    0.001,
    0.002,
    0.005,
    0.01,
    0.02,
    0.05,
    0.1,
    0.2,
    0.35,
    0.6,
    FIT_D_BAR_MAX,
];

/// The fitted layer is the target within this fraction of it.
pub const FIT_TOLERANCE: f64 = 1e-3;
