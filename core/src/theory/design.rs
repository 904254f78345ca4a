//! Design queries: which hematocrit gives a target cell-free layer, centerline fraction or trace
//! wall ratio, by root-finding on the theory over a range of Ht (docs/theory.md "Design queries").
//!
//! The quantity is solved on a scan of the range (17 hematocrits, equally spaced), each bracket
//! where it crosses the target is bisected down to 1e-6 in Ht, the first root is the answer and any
//! later one is listed beside it (a quantity need not be monotone in Ht). A bracket whose ends stay
//! apart by more than 1e-3 of the target holds a jump, not a root (the cell-free layer jumps where
//! the first peak moves to another one) and is listed as such. A target the scan never
//! reaches is refused naming `target`, with the range the scan does reach. With the input's stated
//! uncertainties, the same root is found for each draw ([`super::uncertainty::draw`]) and the Ht
//! that reach the target give a median and 90 % interval; draws whose quantity never reaches it are
//! counted, never dropped silently.

use serde::Serialize;

use super::error::TheoryError;
use super::input::TheoryInput;
use super::summary::Summary;
use super::uncertainty::{draw, Interval, UncertaintyRequest};
use super::PreparedTheory;

/// Hematocrits in the scan.
pub const SCAN_POINTS: usize = 17;

/// Bisection stops once the bracket is this narrow in Ht.
pub const HT_TOLERANCE: f64 = 1e-6;

/// The quantities a design query may target, by their summary names.
pub const QUANTITIES: [&str; 6] = [
    "cfl_thickness_a",
    "cfl_thickness_um",
    "centerline_phi",
    "trace_peak_z_a",
    "trace_peak_relative",
    "trace_wall_ratio",
];

/// A design query.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignRequest {
    /// One of [`QUANTITIES`].
    pub quantity: String,
    /// Its target value.
    pub target: f64,
    /// The hematocrits searched, lowest and highest, inside (0, 1).
    pub ht_range: (f64, f64),
    /// D̄ of the solves.
    pub d_bar: f64,
}

/// The quantity's value in a summary (`None`: the summary has no such quantity, a trace's
/// without a trace species).
fn value(summary: &Summary, quantity: &str) -> Option<f64> {
    match quantity {
        "cfl_thickness_a" => Some(summary.cfl_thickness_a),
        "cfl_thickness_um" => Some(summary.cfl_thickness_um),
        "centerline_phi" => Some(summary.centerline_phi),
        "trace_peak_z_a" => summary.trace_peak_z_a,
        "trace_peak_relative" => summary.trace_peak_relative,
        "trace_wall_ratio" => summary.trace_wall_ratio,
        _ => None,
    }
}

impl DesignRequest {
    /// Checks the request against the input it is asked of, naming the field.
    pub fn validate(&self, input: &TheoryInput) -> Result<(), TheoryError> {
        if !QUANTITIES.contains(&self.quantity.as_str()) {
            return Err(TheoryError::invalid(
                "quantity",
                format!(
                    "expected one of {}, got {:?}",
                    QUANTITIES.join(", "),
                    self.quantity
                ),
            ));
        }
        if self.quantity.starts_with("trace") && input.trace.is_none() {
            return Err(TheoryError::invalid(
                "quantity",
                format!("{} needs a trace species in the input", self.quantity),
            ));
        }
        if !self.target.is_finite() {
            return Err(TheoryError::invalid("target", "must be a finite number"));
        }
        let (lo, hi) = self.ht_range;
        if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo < hi && hi < 1.0) {
            return Err(TheoryError::invalid(
                "ht_range",
                format!("must be two hematocrits 0 < low < high < 1, got [{lo}, {hi}]"),
            ));
        }
        if !(self.d_bar.is_finite() && self.d_bar >= 0.0) {
            return Err(TheoryError::invalid("d_bar", "must be a finite number ≥ 0"));
        }
        Ok(())
    }
}

/// A root and how it was found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Root {
    /// The hematocrit.
    pub ht: f64,
    /// The quantity there.
    pub value: f64,
}

/// The answer to a design query.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DesignAnswer {
    /// The quantity.
    pub quantity: String,
    /// Its target.
    pub target: f64,
    /// The first hematocrit of the range that reaches the target.
    pub root: Root,
    /// Later roots in the range.
    pub other_crossings: Vec<f64>,
    /// Brackets where the quantity jumps across the target instead of crossing it: (Ht, the value
    /// below, the value above).
    pub jumps: Vec<(f64, f64, f64)>,
    /// (Ht, value) of the scan's hematocrits that solved.
    pub scan: Vec<(f64, f64)>,
    /// The scan's hematocrits that did not solve, with why.
    pub unsolved: Vec<(f64, String)>,
    /// With draws: the median and 90 % interval of the root over the draws that reach the target.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interval: Option<Interval>,
    /// Draws made, and those whose quantity reaches the target in the range.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub draws: Option<(usize, usize)>,
}

/// A bisected bracket whose ends stay this far apart, relative to the target, holds a jump of the
/// quantity (the first peak moving to another peak), not a root.
pub const JUMP_TOLERANCE: f64 = 1e-3;

/// The scan and the first root of one prepared theory.
struct Found {
    root: Option<Root>,
    others: Vec<f64>,
    jumps: Vec<(f64, f64, f64)>,
    scan: Vec<(f64, f64)>,
    unsolved: Vec<(f64, String)>,
}

fn quantity_at(theory: &PreparedTheory, request: &DesignRequest, ht: f64) -> Result<f64, String> {
    let p = theory
        .predict(ht, request.d_bar)
        .map_err(|e| e.to_string())?;
    value(&p.summary, &request.quantity).ok_or_else(|| format!("no {}", request.quantity))
}

fn find(theory: &PreparedTheory, request: &DesignRequest) -> Found {
    let (lo, hi) = request.ht_range;
    let mut scan = Vec::new();
    let mut unsolved = Vec::new();
    for k in 0..SCAN_POINTS {
        let ht = lo + (hi - lo) * k as f64 / (SCAN_POINTS - 1) as f64;
        match quantity_at(theory, request, ht) {
            Ok(v) => scan.push((ht, v)),
            Err(e) => unsolved.push((ht, e)),
        }
    }
    let t = request.target;
    let brackets: Vec<((f64, f64), (f64, f64))> = scan
        .windows(2)
        .filter(|w| (w[0].1 - t) * (w[1].1 - t) <= 0.0)
        .map(|w| (w[0], w[1]))
        .collect();
    // Each bracket bisected: a root, or a jump across the target (the ends' values at the end).
    let mut roots = Vec::new();
    let mut jumps = Vec::new();
    for &(a, b) in &brackets {
        let (a, b) = bisect(theory, request, a, b);
        let best = if (a.1 - t).abs() <= (b.1 - t).abs() {
            a
        } else {
            b
        };
        let repeated = roots
            .last()
            .is_some_and(|r: &Root| (r.ht - best.0).abs() <= 2.0 * HT_TOLERANCE);
        if repeated {
            // A scan point on the target closes two brackets.
            continue;
        }
        if (best.1 - t).abs() <= JUMP_TOLERANCE * t.abs().max(f64::MIN_POSITIVE) {
            roots.push(Root {
                ht: best.0,
                value: best.1,
            });
        } else {
            jumps.push((0.5 * (a.0 + b.0), a.1, b.1));
        }
    }
    let mut roots = roots.into_iter();
    let root = roots.next();
    let others = roots.map(|r| r.ht).collect();
    Found {
        root,
        others,
        jumps,
        scan,
        unsolved,
    }
}

/// Halves the bracket (a, b) of (Ht, value) across the target down to [`HT_TOLERANCE`] (or until a
/// midpoint does not solve).
fn bisect(
    theory: &PreparedTheory,
    request: &DesignRequest,
    mut a: (f64, f64),
    mut b: (f64, f64),
) -> ((f64, f64), (f64, f64)) {
    let t = request.target;
    while b.0 - a.0 > HT_TOLERANCE {
        let mid = 0.5 * (a.0 + b.0);
        let Ok(v) = quantity_at(theory, request, mid) else {
            break;
        };
        if (a.1 - t) * (v - t) <= 0.0 {
            b = (mid, v);
        } else {
            a = (mid, v);
        }
    }
    (a, b)
}

/// Answers a design query on `input` (module documentation), with `draws` of its stated
/// uncertainties for the interval.
///
/// # Errors
/// A bad request or input, naming the field; a target outside what the scan reaches (`target`,
/// with the reachable range).
pub fn design(
    input: &TheoryInput,
    request: &DesignRequest,
    draws: Option<&UncertaintyRequest>,
) -> Result<DesignAnswer, TheoryError> {
    input.validate()?;
    request.validate(input)?;
    if let Some(d) = draws {
        d.check("uncertainty.draws", input)?;
    }
    let theory = PreparedTheory::new(input)?;
    let found = find(&theory, request);
    let Some(root) = found.root else {
        let values = found.scan.iter().map(|s| s.1);
        let (min, max) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        let jumps: Vec<String> = found
            .jumps
            .iter()
            .map(|(h, a, b)| format!("{a:.4} to {b:.4} near Ht {h:.4}"))
            .collect();
        let reach = if found.scan.is_empty() {
            "no hematocrit of the range solves".to_string()
        } else if jumps.is_empty() {
            format!("the range reaches {min:.4} to {max:.4}")
        } else {
            format!(
                "the range reaches {min:.4} to {max:.4}, crossing the target only where it jumps ({})",
                jumps.join("; ")
            )
        };
        return Err(TheoryError::invalid(
            "target",
            format!(
                "{} = {} is not reached for Ht in [{}, {}]: {reach}",
                request.quantity, request.target, request.ht_range.0, request.ht_range.1
            ),
        ));
    };
    let (interval, counts) = match draws {
        None => (None, None),
        Some(d) => {
            let roots: Vec<Option<f64>> = crate::par::map((0..d.draws as u64).collect(), |_, k| {
                let drawn = draw(input, d.seed, k).ok()?;
                let t = PreparedTheory::new(&drawn).ok()?;
                find(&t, request).root.map(|r| r.ht)
            });
            let reached: Vec<f64> = roots.into_iter().flatten().collect();
            (Interval::of(&reached), Some((d.draws, reached.len())))
        }
    };
    Ok(DesignAnswer {
        quantity: request.quantity.clone(),
        target: request.target,
        root,
        other_crossings: found.others,
        jumps: found.jumps,
        scan: found.scan,
        unsolved: found.unsolved,
        interval,
        draws: counts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::theory::synthetic;

    fn input() -> TheoryInput {
        synthetic::coarse()
    }

    fn request(quantity: &str, target: f64) -> DesignRequest {
        DesignRequest {
            quantity: quantity.into(),
            target,
            ht_range: (0.05, 0.4),
            d_bar: 0.0,
        }
    }

    /// The root reproduces its target: solving at the answer's Ht gives the target within the
    /// bisection's resolution, for a target read off a solve at Ht 0.23.
    #[test]
    fn the_root_gives_the_target() {
        let input = input();
        let theory = PreparedTheory::new(&input).unwrap();
        let target = theory.predict(0.23, 0.0).unwrap().summary.centerline_phi;
        let a = design(&input, &request("centerline_phi", target), None).unwrap();
        assert!((a.root.ht - 0.23).abs() < 1e-5, "{:?}", a.root);
        assert!((a.root.value / target - 1.0).abs() < 1e-4);
        assert_eq!(a.scan.len() + a.unsolved.len(), SCAN_POINTS);
    }

    /// A target outside what the range reaches, an unknown quantity, a trace quantity without a
    /// trace, a bad range: refused naming the field.
    #[test]
    fn bad_design_queries_are_refused_naming_the_field() {
        let input = input();
        let field = |r: DesignRequest| match design(&input, &r, None) {
            Err(TheoryError::InvalidInput { field, reason }) => (field, reason),
            other => panic!("not refused: {other:?}"),
        };
        let (f, reason) = field(request("centerline_phi", 5.0));
        assert_eq!(f, "target");
        assert!(reason.contains("reaches"), "{reason}");
        assert_eq!(field(request("thickness", 1.0)).0, "quantity");
        assert_eq!(field(request("trace_wall_ratio", 1.0)).0, "quantity");
        let mut r = request("centerline_phi", 0.3);
        r.ht_range = (0.3, 0.2);
        assert_eq!(field(r).0, "ht_range");
        let d = UncertaintyRequest { draws: 0, seed: 1 };
        match design(&input, &request("centerline_phi", 0.3), Some(&d)) {
            Err(TheoryError::InvalidInput { field, .. }) => assert_eq!(field, "uncertainty.draws"),
            other => panic!("not refused: {other:?}"),
        }
    }
}
