//! How far a prediction is from what its inputs allow: the input's stated uncertainties sampled,
//! each draw solved, and every summary quantity reported as a median and a 90 % interval, with the
//! band of the profile φ(z) (docs/theory.md "Error bars").
//!
//! **The stated uncertainties** (`uncertainty` in the input, [`InputUncertainty`]):
//! - the lift law's (ln ξ, α) as a bivariate normal with the stated covariance, drawn through its
//!   Cholesky factor. A trajectory fixes a ridge ξ ≈ c z^α (docs/lift.md), a straight line
//!   ln ξ = ln c + α ln z in these coordinates, so the normal follows the ridge where in (ξ, α) it
//!   could not: fits of one run over different windows reach ξ from 0.03 to 0.38 with the lift
//!   velocity at the trajectory's middle within ±10 %. ξ stays positive; a draw with α ≤ 0 is
//!   outside the law's range and counted as failed;
//! - each table entry as a normal of the stated standard deviation about its value, independent
//!   between entries (or, with `along_z: "correlated"`, one draw per (δy, δz) column and body shared
//!   by every z of the column), reflected at zero since an entry is a magnitude |Δ|.
//!
//! **The draws** are deterministic for a seed: draw k takes its own generator seeded from (seed, k),
//! so the result does not depend on the thread count or on how many draws run beside it. Each draw
//! is a complete input, assembled and solved as [`PreparedTheory`] does; a draw that does not solve
//! is counted with its cause ([`DrawFailures`]), never dropped silently, and the interval is over the
//! draws that solved.
//!
//! **The interval** of a quantity is from the 5 % to the 95 % quantile of its solved draws (linear
//! interpolation between order statistics, the "type 7" rule), the median the 50 % one.

use serde::{Deserialize, Serialize};

use super::error::TheoryError;
use super::input::{LiftLaw, TheoryInput};
use super::summary::Prediction;
use super::PreparedTheory;

/// The most draws one request may ask for: at about half a second per draw on one core for the
/// default mesh, 10 000 draws are more than an hour of both cores.
pub const MAX_DRAWS: usize = 10_000;

/// The lower and upper quantiles of the reported interval.
pub const INTERVAL: (f64, f64) = (0.05, 0.95);

pub use super::stated::{AlongZ, EntrySigmas, InputUncertainty, TableSigmas};

/// What to sample.
#[derive(Debug, Clone, PartialEq)]
pub struct UncertaintyRequest {
    /// Draws, 1 to [`MAX_DRAWS`].
    pub draws: usize,
    /// The generator's seed.
    pub seed: u64,
}

impl UncertaintyRequest {
    /// Checks the request; `field` names the draws' field where it came from (`--uncertainty`).
    pub fn validate(&self, field: &str) -> Result<(), TheoryError> {
        if self.draws == 0 || self.draws > MAX_DRAWS {
            return Err(TheoryError::invalid(
                field,
                format!(
                    "the number of draws must be 1 to {MAX_DRAWS}, got {}",
                    self.draws
                ),
            ));
        }
        Ok(())
    }

    /// [`Self::validate`], and that `input` states uncertainties to draw from.
    pub fn check(&self, field: &str, input: &TheoryInput) -> Result<(), TheoryError> {
        self.validate(field)?;
        if input.uncertainty.is_none() {
            return Err(TheoryError::invalid(
                "uncertainty",
                format!(
                    "{field} needs the input's `uncertainty` section (docs/theory-input.md \"uncertainty\")"
                ),
            ));
        }
        Ok(())
    }
}

/// SplitMix64 (Steele, Lea & Flood, OOPSLA 2014): a 64-bit generator whose outputs pass BigCrush,
/// one state word, used here to seed each draw's stream and to generate it.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// The generator of draw `k` under `seed`.
    pub fn for_draw(seed: u64, k: u64) -> Self {
        let mut s = SplitMix64(seed);
        let base = s.next_u64();
        SplitMix64(base ^ SplitMix64(k).next_u64())
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1): the top 53 bits, offset by half a unit so that 0 never occurs.
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// A standard normal by the Box–Muller transform (one of the pair; the other is discarded so
    /// that every call consumes the same two words).
    pub fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// Adds `sigma · z` to every entry of one body's table, reflecting at zero; `z` one normal per entry,
/// or per column with [`AlongZ::Correlated`].
fn perturb(
    values: &mut [Vec<Vec<f64>>],
    sigmas: &[Vec<Vec<f64>>],
    along_z: AlongZ,
    rng: &mut SplitMix64,
) {
    let column: Vec<Vec<f64>> = match (along_z, sigmas.first()) {
        (AlongZ::Correlated, Some(plane)) => plane
            .iter()
            .map(|row| row.iter().map(|_| rng.normal()).collect())
            .collect(),
        _ => Vec::new(),
    };
    for (plane, splane) in values.iter_mut().zip(sigmas) {
        for (iy, (row, srow)) in plane.iter_mut().zip(splane).enumerate() {
            for (k, (v, &s)) in row.iter_mut().zip(srow).enumerate() {
                let z = match along_z {
                    AlongZ::Correlated => column[iy][k],
                    AlongZ::Independent => rng.normal(),
                };
                *v = (*v + s * z).abs();
            }
        }
    }
}

/// Draw `k` of the input under `seed`: the input with every stated uncertainty sampled and the
/// `uncertainty` section removed; `Err` names why the draw is outside the model's range.
pub fn draw(input: &TheoryInput, seed: u64, k: u64) -> Result<TheoryInput, String> {
    let mut out = input.clone();
    let Some(u) = out.uncertainty.take() else {
        return Ok(out);
    };
    let mut rng = SplitMix64::for_draw(seed, k);
    if let (Some(c), LiftLaw::PowerLaw { xi, alpha }) = (u.lift_covariance, &mut out.lift) {
        let (z1, z2) = (rng.normal(), rng.normal());
        // Cholesky of the 2 × 2 covariance, semi-definite allowed.
        let l11 = c[0][0].max(0.0).sqrt();
        let l21 = if l11 > 0.0 { c[1][0] / l11 } else { 0.0 };
        let l22 = (c[1][1] - l21 * l21).max(0.0).sqrt();
        *xi *= (l11 * z1).exp();
        *alpha += l21 * z1 + l22 * z2;
        if !(xi.is_finite() && *alpha > 0.0) {
            return Err(format!(
                "lift law outside its range (ξ = {xi:.4e}, α = {alpha:.4e})"
            ));
        }
    }
    for (sigmas, table) in [
        (&u.tables.cc, Some(&mut out.tables.cc)),
        (&u.tables.cp, out.tables.cp.as_mut()),
        (&u.tables.pp, out.tables.pp.as_mut()),
    ] {
        if let (Some(s), Some(t)) = (sigmas, table) {
            perturb(&mut t.near_center, &s.near_center, u.along_z, &mut rng);
            perturb(&mut t.near_wall, &s.near_wall, u.along_z, &mut rng);
        }
    }
    Ok(out)
}

/// A median and an interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// The 50 % quantile.
    pub median: f64,
    /// The 5 % quantile.
    pub low: f64,
    /// The 95 % quantile.
    pub high: f64,
}

/// The `q`-quantile of `sorted` (ascending, non-empty) by linear interpolation between order
/// statistics (the "type 7" rule: position q (n − 1)).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (pos - lo as f64) * (sorted[hi] - sorted[lo])
}

impl Interval {
    /// Of the values (`None` when there are none).
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        Some(Interval {
            median: quantile(&v, 0.5),
            low: quantile(&v, INTERVAL.0),
            high: quantile(&v, INTERVAL.1),
        })
    }
}

/// The intervals of the summary quantities (module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Quantities {
    /// The cell-free layer l in a.
    pub cfl_thickness_a: Interval,
    /// l in µm.
    pub cfl_thickness_um: Interval,
    /// The centerline volume fraction.
    pub centerline_phi: Interval,
    /// The trace species' peak position, in a.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace_peak_z_a: Option<Interval>,
    /// Its peak concentration over the channel mean.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace_peak_relative: Option<Interval>,
    /// Its mean concentration within the wall band over the channel mean.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace_wall_ratio: Option<Interval>,
}

/// A profile's band: at each node the 5 %, 50 % and 95 % quantiles of the solved draws.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Band {
    /// Node positions, in a.
    pub z: Vec<f64>,
    /// 5 % quantile at each node.
    pub low: Vec<f64>,
    /// Median.
    pub median: Vec<f64>,
    /// 95 % quantile.
    pub high: Vec<f64>,
}

impl Band {
    fn of(z: &[f64], profiles: &[&[f64]]) -> Self {
        let mut band = Band {
            z: z.to_vec(),
            low: Vec::with_capacity(z.len()),
            median: Vec::with_capacity(z.len()),
            high: Vec::with_capacity(z.len()),
        };
        for i in 0..z.len() {
            let column: Vec<f64> = profiles.iter().map(|p| p[i]).collect();
            // Non-empty: a band is made only from at least one solved draw.
            let Some(iv) = Interval::of(&column) else {
                break;
            };
            band.low.push(iv.low);
            band.median.push(iv.median);
            band.high.push(iv.high);
        }
        band
    }
}

/// How many draws failed, by cause.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DrawFailures {
    /// The cause's kind ([`TheoryError::kind`], or "lift law outside its range").
    pub cause: String,
    /// Draws that failed so.
    pub count: usize,
    /// The first such draw's index and message.
    pub first: (u64, String),
}

/// The uncertainty of the predictions at one hematocrit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HtUncertainty {
    /// Hematocrit.
    pub ht: f64,
    /// Draws made.
    pub draws: usize,
    /// Draws that solved.
    pub solved: usize,
    /// The others, by cause.
    pub failed: Vec<DrawFailures>,
    /// The intervals over the solved draws (`None` when none solved).
    pub quantities: Option<Quantities>,
    /// The RBC profile's band (`None` when none solved).
    pub band: Option<Band>,
    /// The trace profile's band, relative to its channel mean.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace_band: Option<Band>,
}

/// What one draw gave at one hematocrit.
type Outcome = Result<Prediction, (String, String)>;

fn failure(e: &TheoryError) -> (String, String) {
    (e.kind().to_string(), e.to_string())
}

/// Solves every draw of `input` at each of `hts` with D̄ = `d_bar` (module documentation), the
/// draws spread over the numerics' threads.
///
/// # Errors
/// The request or the input is refused (the draws are not made).
pub fn propagate(
    input: &TheoryInput,
    hts: &[f64],
    d_bar: f64,
    request: &UncertaintyRequest,
) -> Result<Vec<HtUncertainty>, TheoryError> {
    propagate_on(crate::threads().get(), input, hts, d_bar, request)
}

/// [`propagate`] on `threads` workers.
fn propagate_on(
    threads: usize,
    input: &TheoryInput,
    hts: &[f64],
    d_bar: f64,
    request: &UncertaintyRequest,
) -> Result<Vec<HtUncertainty>, TheoryError> {
    request.check("draws", input)?;
    input.validate()?;
    let seed = request.seed;
    let outcomes: Vec<Vec<Outcome>> =
        crate::par::map_with(threads, (0..request.draws as u64).collect(), |_, k| {
            let drawn = match draw(input, seed, k) {
                Ok(d) => d,
                Err(e) => {
                    let cause = ("lift law outside its range".to_string(), e);
                    return hts.iter().map(|_| Err(cause.clone())).collect();
                }
            };
            match PreparedTheory::new(&drawn) {
                Err(e) => hts.iter().map(|_| Err(failure(&e))).collect(),
                Ok(prepared) => hts
                    .iter()
                    .map(|&ht| prepared.predict(ht, d_bar).map_err(|e| failure(&e)))
                    .collect(),
            }
        });
    Ok(hts
        .iter()
        .enumerate()
        .map(|(h, &ht)| summarize(ht, outcomes.iter().map(|o| &o[h])))
        .collect())
}

fn summarize<'a>(ht: f64, outcomes: impl Iterator<Item = &'a Outcome>) -> HtUncertainty {
    let mut solved: Vec<&Prediction> = Vec::new();
    let mut failed: Vec<DrawFailures> = Vec::new();
    let mut draws = 0;
    for (k, o) in outcomes.enumerate() {
        draws += 1;
        match o {
            Ok(p) => solved.push(p),
            Err((cause, message)) => match failed.iter_mut().find(|f| &f.cause == cause) {
                Some(f) => f.count += 1,
                None => failed.push(DrawFailures {
                    cause: cause.clone(),
                    count: 1,
                    first: (k as u64, message.clone()),
                }),
            },
        }
    }
    let of = |f: &dyn Fn(&Prediction) -> Option<f64>| -> Option<Interval> {
        Interval::of(&solved.iter().filter_map(|p| f(p)).collect::<Vec<_>>())
    };
    // `None` exactly when no draw solved.
    let quantities = (|| {
        Some(Quantities {
            cfl_thickness_a: of(&|p| Some(p.summary.cfl_thickness_a))?,
            cfl_thickness_um: of(&|p| Some(p.summary.cfl_thickness_um))?,
            centerline_phi: of(&|p| Some(p.summary.centerline_phi))?,
            trace_peak_z_a: of(&|p| p.summary.trace_peak_z_a),
            trace_peak_relative: of(&|p| p.summary.trace_peak_relative),
            trace_wall_ratio: of(&|p| p.summary.trace_wall_ratio),
        })
    })();
    let band = solved.first().map(|p| {
        let profiles: Vec<&[f64]> = solved.iter().map(|p| p.rbc.phi.as_slice()).collect();
        Band::of(&p.rbc.z, &profiles)
    });
    let trace_band = solved.first().and_then(|p| p.trace.as_ref()).map(|t| {
        let relative: Vec<Vec<f64>> = solved
            .iter()
            .filter_map(|p| p.trace.as_ref())
            .map(|t| t.phi.iter().map(|v| v / t.mean).collect())
            .collect();
        let profiles: Vec<&[f64]> = relative.iter().map(Vec::as_slice).collect();
        Band::of(&t.z, &profiles)
    });
    HtUncertainty {
        ht,
        draws,
        solved: solved.len(),
        failed,
        quantities,
        band,
        trace_band,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::theory::input::FlowKind;
    use crate::theory::synthetic;

    /// The generator's normals have mean 0 and variance 1 to within their sampling error, and the
    /// 5 % / 95 % quantiles of 20 000 of them lie within 0.03 of ∓1.6449 (the normal's, Abramowitz &
    /// Stegun 26.2.23): the quantile rule and the transform together.
    #[test]
    fn normals_have_the_normal_moments_and_quantiles() {
        let mut rng = SplitMix64::for_draw(7, 0);
        let n = 20_000;
        let x: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
        let mean = x.iter().sum::<f64>() / n as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        // Standard errors: 1/√n = 0.0071 for the mean, √(2/n) = 0.01 for the variance.
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.04, "variance {var}");
        let iv = Interval::of(&x).unwrap();
        assert!((iv.low + 1.6449).abs() < 0.03, "5 % quantile {}", iv.low);
        assert!((iv.high - 1.6449).abs() < 0.03, "95 % quantile {}", iv.high);
        assert!(iv.median.abs() < 0.03, "median {}", iv.median);
    }

    /// The type-7 quantile on a small set, by hand: of 1…5, q = 0.05 is at position 0.2.
    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert!((quantile(&v, 0.05) - 1.2).abs() < 1e-15);
        assert!((quantile(&v, 0.95) - 4.8).abs() < 1e-15);
        assert_eq!(quantile(&[2.5], 0.05), 2.5);
    }

    /// Draws of the lift law have the stated covariance in (ln ξ, α) (a ridge of correlation 0.998
    /// stays a ridge), and each draw is the same whatever else is drawn.
    #[test]
    fn lift_draws_follow_the_covariance_and_are_reproducible() {
        let mut input = synthetic::input(12.0, FlowKind::Poiseuille, None);
        let (sx, sa, rho) = (0.3, 0.1, 0.998);
        input.uncertainty = Some(InputUncertainty {
            lift_covariance: Some([[sx * sx, rho * sx * sa], [rho * sx * sa, sa * sa]]),
            ..InputUncertainty::default()
        });
        input.validate().unwrap();
        let n = 4000;
        let pairs: Vec<(f64, f64)> = (0..n)
            .map(|k| match draw(&input, 11, k).unwrap().lift {
                LiftLaw::PowerLaw { xi, alpha } => (xi.ln(), alpha),
                LiftLaw::Tabulated { .. } => unreachable!(),
            })
            .collect();
        let m = |f: &dyn Fn(&(f64, f64)) -> f64| pairs.iter().map(f).sum::<f64>() / n as f64;
        let (mx, ma) = (m(&|p| p.0), m(&|p| p.1));
        let cxx = m(&|p| (p.0 - mx).powi(2));
        let caa = m(&|p| (p.1 - ma).powi(2));
        let cxa = m(&|p| (p.0 - mx) * (p.1 - ma));
        assert!((cxx.sqrt() / sx - 1.0).abs() < 0.05, "σ_ξ {}", cxx.sqrt());
        assert!((caa.sqrt() / sa - 1.0).abs() < 0.05, "σ_α {}", caa.sqrt());
        assert!(
            (cxa / (cxx * caa).sqrt() - rho).abs() < 0.002,
            "correlation"
        );
        assert_eq!(draw(&input, 11, 17).unwrap(), draw(&input, 11, 17).unwrap());
        assert_ne!(draw(&input, 11, 17).unwrap(), draw(&input, 12, 17).unwrap());
    }

    /// With every stated deviation zero, every draw is the input itself, and the interval collapses
    /// onto the plain solve's numbers.
    #[test]
    fn zero_uncertainty_reproduces_the_plain_solve() {
        let mut input = synthetic::coarse();
        let t = &input.tables.cc;
        let zeros = |v: &Vec<Vec<Vec<f64>>>| {
            v.iter()
                .map(|p| p.iter().map(|r| vec![0.0; r.len()]).collect())
                .collect()
        };
        let sig = EntrySigmas {
            near_center: zeros(&t.near_center),
            near_wall: zeros(&t.near_wall),
        };
        input.uncertainty = Some(InputUncertainty {
            lift_covariance: Some([[0.0; 2]; 2]),
            tables: TableSigmas {
                cc: Some(sig),
                ..TableSigmas::default()
            },
            ..InputUncertainty::default()
        });
        let plain = PreparedTheory::new(&input)
            .unwrap()
            .predict(0.2, 0.0)
            .unwrap()
            .summary;
        let request = UncertaintyRequest { draws: 3, seed: 5 };
        let report = propagate(&input, &[0.2], 0.0, &request).unwrap();
        let r = &report[0];
        assert_eq!((r.draws, r.solved, r.failed.len()), (3, 3, 0));
        let q = r.quantities.as_ref().unwrap();
        for iv in [q.cfl_thickness_a, q.centerline_phi] {
            assert_eq!(iv.low, iv.high);
        }
        assert_eq!(q.cfl_thickness_a.median, plain.cfl_thickness_a);
        assert_eq!(q.centerline_phi.median, plain.centerline_phi);
    }

    /// Draws outside the lift law's range are counted with their cause, and the report is the same
    /// bit for bit on one thread and on two.
    #[test]
    fn failed_draws_are_counted_and_threads_do_not_change_the_report() {
        let mut input = synthetic::coarse();
        let LiftLaw::PowerLaw { alpha, .. } = input.lift else {
            unreachable!()
        };
        // σ_α = α: about one draw in six has α ≤ 0.
        input.uncertainty = Some(InputUncertainty {
            lift_covariance: Some([[1e-4, 0.0], [0.0, alpha * alpha]]),
            ..InputUncertainty::default()
        });
        let request = UncertaintyRequest { draws: 24, seed: 3 };
        let one = propagate_on(1, &input, &[0.2], 0.0, &request).unwrap();
        let two = propagate_on(2, &input, &[0.2], 0.0, &request).unwrap();
        assert_eq!(one, two);
        let r = &one[0];
        let lift_failures: usize = r
            .failed
            .iter()
            .filter(|f| f.cause == "lift law outside its range")
            .map(|f| f.count)
            .sum();
        assert!(lift_failures > 0, "{:?}", r.failed);
        let failed: usize = r.failed.iter().map(|f| f.count).sum();
        assert_eq!(r.solved + failed, 24);
        let band = r.band.as_ref().unwrap();
        assert!(band
            .low
            .iter()
            .zip(&band.median)
            .zip(&band.high)
            .all(|((l, m), h)| l <= m && m <= h));
    }

    /// Bad sections are refused naming the field: a covariance that is not positive semi-definite,
    /// one for a tabulated lift, a negative deviation, a shape that is not the table's, deviations
    /// of a table the input lacks; and zero or too many draws.
    #[test]
    fn bad_uncertainty_is_refused_naming_the_field() {
        let base = synthetic::input(12.0, FlowKind::Poiseuille, None);
        let t = &base.tables.cc;
        let ones = |v: &Vec<Vec<Vec<f64>>>| -> Vec<Vec<Vec<f64>>> {
            v.iter()
                .map(|p| p.iter().map(|r| vec![0.01; r.len()]).collect())
                .collect()
        };
        let good = EntrySigmas {
            near_center: ones(&t.near_center),
            near_wall: ones(&t.near_wall),
        };
        let field_of = |u: InputUncertainty, tabulated: bool| {
            let mut input = base.clone();
            if tabulated {
                input.lift = LiftLaw::Tabulated {
                    z: vec![1.0, 2.0],
                    u: vec![0.02, 0.01],
                };
            }
            input.uncertainty = Some(u);
            match input.validate() {
                Err(TheoryError::InvalidInput { field, .. }) => field,
                other => panic!("not refused: {other:?}"),
            }
        };
        let cov = |c| InputUncertainty {
            lift_covariance: Some(c),
            ..InputUncertainty::default()
        };
        assert_eq!(
            field_of(cov([[1e-4, 2e-3], [2e-3, 1e-2]]), false),
            "uncertainty.lift_covariance"
        );
        assert_eq!(
            field_of(cov([[1e-4, 0.0], [1e-5, 1e-2]]), false),
            "uncertainty.lift_covariance"
        );
        assert_eq!(
            field_of(cov([[1e-4, 0.0], [0.0, 1e-2]]), true),
            "uncertainty.lift_covariance"
        );
        let mut negative = good.clone();
        negative.near_wall[1][0][2] = -0.01;
        let tables = |cc, cp| InputUncertainty {
            tables: TableSigmas { cc, cp, pp: None },
            ..InputUncertainty::default()
        };
        assert_eq!(
            field_of(tables(Some(negative), None), false),
            "uncertainty.tables.cc.near_wall[1][0][2]"
        );
        let mut short = good.clone();
        short.near_center[0][0].pop();
        assert_eq!(
            field_of(tables(Some(short), None), false),
            "uncertainty.tables.cc.near_center[0][0]"
        );
        assert_eq!(
            field_of(tables(None, Some(good)), false),
            "uncertainty.tables.cp"
        );
        for draws in [0, MAX_DRAWS + 1] {
            let r = UncertaintyRequest { draws, seed: 1 };
            assert!(matches!(
                r.validate("--uncertainty"),
                Err(TheoryError::InvalidInput { field, .. }) if field == "--uncertainty"
            ));
        }
    }
}
