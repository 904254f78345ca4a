//! `hemoflux compare-lifts`: lift runs written by `hemoflux run lift --out DIR` against t* (seed
//! eq. 11), the form in which the seed says runs at different capillary numbers collapse (its
//! Fig. 6): each run's rise z − z0 at equal t*, the spread of the rises over their mean, and an SVG
//! of the rise against t*.

use std::path::{Path, PathBuf};

use serde_json::{json, Value};

use crate::{bad, io_failure, Failure};
use hemoflux_server::profile_output::{self, Panel, Series};

/// One run as read back from its directory.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LiftTrace {
    /// Where it was read from.
    pub dir: PathBuf,
    /// `summary.json`'s `inputs` (lz, ca, z0, orientation, fidelity, t_star_max).
    pub inputs: Value,
    /// (t*, z) of every sample, t* increasing.
    pub samples: Vec<(f64, f64)>,
}

impl LiftTrace {
    /// Reads `dir/summary.json` and `dir/trajectory.csv`.
    pub fn read(dir: &Path) -> Result<Self, Failure> {
        let summary = dir.join("summary.json");
        let text = std::fs::read_to_string(&summary).map_err(|e| io_failure(&summary, e))?;
        let v: Value = serde_json::from_str(&text)
            .map_err(|e| bad(format!("{}: not JSON: {e}", summary.display())))?;
        let inputs = v
            .get("inputs")
            .filter(|i| i.get("z0").and_then(Value::as_f64).is_some())
            .cloned()
            .ok_or_else(|| {
                bad(format!(
                    "{}: no `inputs` with z0 (not written by `hemoflux run lift --out`)",
                    summary.display()
                ))
            })?;
        let csv = dir.join("trajectory.csv");
        let text = std::fs::read_to_string(&csv).map_err(|e| io_failure(&csv, e))?;
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
        let column = |name: &str| {
            header
                .iter()
                .position(|h| *h == name)
                .ok_or_else(|| bad(format!("{}: no `{name}` column", csv.display())))
        };
        let (t_star, z) = (column("t_star")?, column("z")?);
        let mut samples: Vec<(f64, f64)> = Vec::new();
        for (k, line) in lines.enumerate() {
            let cells: Vec<&str> = line.split(',').collect();
            let number = |c: usize| cells.get(c).and_then(|s| s.parse::<f64>().ok());
            let (Some(t), Some(z)) = (number(t_star), number(z)) else {
                return Err(bad(format!(
                    "{}: row {}: not numbers",
                    csv.display(),
                    k + 2
                )));
            };
            if !(t.is_finite() && z.is_finite()) || samples.last().is_some_and(|p| t < p.0) {
                return Err(bad(format!(
                    "{}: row {}: t* must be finite and not decrease",
                    csv.display(),
                    k + 2
                )));
            }
            samples.push((t, z));
        }
        if samples.len() < 2 {
            return Err(bad(format!("{}: fewer than two samples", csv.display())));
        }
        Ok(LiftTrace {
            dir: dir.to_path_buf(),
            inputs,
            samples,
        })
    }

    /// The release height.
    pub fn z0(&self) -> f64 {
        self.samples[0].1
    }

    /// The last sample's t*.
    pub fn t_star_final(&self) -> f64 {
        self.samples[self.samples.len() - 1].0
    }

    /// z at `t_star` by linear interpolation (`None` outside the run).
    pub fn z_at(&self, t_star: f64) -> Option<f64> {
        let k = self.samples.partition_point(|p| p.0 < t_star);
        match (k.checked_sub(1), self.samples.get(k)) {
            (_, Some(&(t, z))) if t == t_star => Some(z),
            (Some(j), Some(&(t1, z1))) => {
                let (t0, z0) = self.samples[j];
                Some(z0 + (z1 - z0) * (t_star - t0) / (t1 - t0))
            }
            _ => None,
        }
    }

    /// A legend label from the inputs.
    pub fn label(&self) -> String {
        let i = &self.inputs;
        let text = |k: &str| match i.get(k) {
            Some(Value::String(s)) => s.clone(),
            Some(v) => v.as_f64().map_or_else(|| v.to_string(), |x| x.to_string()),
            None => "?".into(),
        };
        format!(
            "Ca {}, Lz {}, {}, {}",
            text("ca"),
            text("lz"),
            text("fidelity"),
            text("orientation")
        )
    }
}

/// The rises z − z0 of the runs at `t_star`, and their spread (largest − smallest) over their mean;
/// the spread is `None` when the mean rise is not positive.
pub(crate) fn rises_at(runs: &[LiftTrace], t_star: f64) -> Option<(Vec<f64>, Option<f64>)> {
    let rises: Vec<f64> = runs
        .iter()
        .map(|r| r.z_at(t_star).map(|z| z - r.z0()))
        .collect::<Option<_>>()?;
    let mean = rises.iter().sum::<f64>() / rises.len() as f64;
    let (lo, hi) = rises
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &r| {
            (a.min(r), b.max(r))
        });
    Some((rises, (mean > 0.0).then(|| (hi - lo) / mean)))
}

/// The law dz/dt* = ξ/z^α (seed eq. 12 over the local shear rate) integrated from z0:
/// z(t*) = (z0^(α+1) + (α+1) ξ t*)^(1/(α+1)).
pub(crate) fn law_height(xi: f64, alpha: f64, z0: f64, t_star: f64) -> f64 {
    (z0.powf(alpha + 1.0) + (alpha + 1.0) * xi * t_star).powf(1.0 / (alpha + 1.0))
}

/// `DIR/lifts.svg`: each run's rise against t*, and the lift law from the first run's start when
/// given, to t* = `end`.
fn write_lifts_svg(
    dir: &Path,
    runs: &[LiftTrace],
    law: Option<(f64, f64)>,
    end: f64,
) -> Result<(), Failure> {
    let mut lines: Vec<Series> = runs
        .iter()
        .map(|r| Series {
            band: None,
            label: r.label(),
            points: r.samples.iter().map(|&(t, z)| (t, z - r.z0())).collect(),
            dashed: false,
        })
        .collect();
    if let Some((xi, alpha)) = law {
        let z0 = runs[0].z0();
        lines.push(Series {
            band: None,
            label: format!("ξ/z^α, ξ = {xi}, α = {alpha}, from z0 = {z0:.2}"),
            points: (0..=200)
                .map(|k| {
                    let t = end * k as f64 / 200.0;
                    (t, law_height(xi, alpha, z0, t) - z0)
                })
                .collect(),
            dashed: true,
        });
    }
    let svg = profile_output::panels_svg(
        "Lift against t* (seed eq. 11)",
        &[Panel {
            x_label: "t* = ∫ γ̇0 dt".into(),
            y_label: "rise z − z0 (a)".into(),
            lines,
        }],
    );
    profile_output::write_files_atomically(dir, &[("lifts.svg", svg)])
        .map_err(|e| io_failure(dir, e))?;
    Ok(())
}

pub(crate) fn compare_lifts(
    dirs: &[PathBuf],
    every: f64,
    law: Option<&[f64]>,
    out: Option<&Path>,
    json: bool,
) -> Result<(), Failure> {
    if dirs.len() < 2 {
        return Err(bad("dirs: give at least two run directories".into()));
    }
    if !(every.is_finite() && every > 0.0) {
        return Err(bad(format!(
            "every: must be a finite number > 0, got {every}"
        )));
    }
    let law = match law {
        None => None,
        Some(&[xi, alpha]) if xi.is_finite() && xi > 0.0 && alpha.is_finite() => Some((xi, alpha)),
        Some(other) => {
            return Err(bad(format!(
                "law: expected XI,ALPHA with XI > 0, got {other:?}"
            )))
        }
    };
    let runs = dirs
        .iter()
        .map(|d| LiftTrace::read(d))
        .collect::<Result<Vec<_>, _>>()?;
    let end = runs
        .iter()
        .map(LiftTrace::t_star_final)
        .fold(f64::INFINITY, f64::min);
    let stations: Vec<f64> = (1..)
        .map(|k| every * k as f64)
        .take_while(|&t| t <= end * (1.0 + 1e-12))
        .collect();
    if stations.is_empty() {
        return Err(bad(format!(
            "every: {every} is beyond the shortest run's t* = {end:.3}"
        )));
    }
    let rows: Vec<(f64, Vec<f64>, Option<f64>)> = stations
        .iter()
        .filter_map(|&t| rises_at(&runs, t).map(|(r, s)| (t, r, s)))
        .collect();
    let largest = rows.iter().filter_map(|r| r.2.map(|s| (s, r.0))).fold(
        None,
        |best: Option<(f64, f64)>, (s, t)| match best {
            Some((b, _)) if b >= s => best,
            _ => Some((s, t)),
        },
    );
    if let Some(dir) = out {
        write_lifts_svg(dir, &runs, law, end)?;
    }
    if json {
        let v = json!({
            "runs": runs.iter().map(|r| json!({
                "dir": r.dir.display().to_string(),
                "inputs": r.inputs,
                "z0": r.z0(),
                "t_star_final": r.t_star_final(),
            })).collect::<Vec<_>>(),
            "stations": rows.iter().map(|(t, r, s)| json!({
                "t_star": t, "rise": r, "spread": s,
            })).collect::<Vec<_>>(),
            "largest_spread": largest.map(|l| l.0),
            "largest_spread_t_star": largest.map(|l| l.1),
        });
        println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
        return Ok(());
    }
    for (k, r) in runs.iter().enumerate() {
        println!(
            "run {k}: {} ({}), z0 {:.4}, t* to {:.2}",
            r.label(),
            r.dir.display(),
            r.z0(),
            r.t_star_final()
        );
    }
    for (t, rises, spread) in &rows {
        let rises: Vec<String> = rises.iter().map(|r| format!("{r:.4}")).collect();
        let spread = spread.map_or("none".into(), |s| format!("{:.1} %", 100.0 * s));
        println!("t* {t}: rise {}; spread {spread}", rises.join(" "));
    }
    match largest {
        Some((s, t)) => println!("largest spread {:.1} % at t* = {t}", 100.0 * s),
        None => println!("largest spread: none (no station with a positive mean rise)"),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(samples: Vec<(f64, f64)>) -> LiftTrace {
        LiftTrace {
            dir: PathBuf::from("x"),
            inputs: json!({"z0": samples[0].1}),
            samples,
        }
    }

    /// Interpolation is exact on a line and refuses to extrapolate; equal rises have no spread and
    /// rises of 1 and 3 spread by (3 − 1)/2.
    #[test]
    fn rises_are_interpolated_and_spread_over_their_mean() {
        let a = trace(vec![(0.0, 2.0), (10.0, 3.0), (20.0, 5.0)]);
        assert_eq!(a.z_at(5.0), Some(2.5));
        assert_eq!(a.z_at(10.0), Some(3.0));
        assert_eq!(a.z_at(15.0), Some(4.0));
        assert_eq!(a.z_at(20.0), Some(5.0));
        assert_eq!(a.z_at(20.5), None);
        assert_eq!(a.z_at(-1.0), None);
        let (r, s) = rises_at(&[a.clone(), a.clone()], 10.0).unwrap();
        assert_eq!((r, s), (vec![1.0, 1.0], Some(0.0)));
        let b = trace(vec![(0.0, 1.0), (10.0, 4.0)]);
        let (r, s) = rises_at(&[a.clone(), b.clone()], 10.0).unwrap();
        assert_eq!((r, s), (vec![1.0, 3.0], Some(1.0)));
        assert!(rises_at(&[a, b], 15.0).is_none());
        let flat = trace(vec![(0.0, 2.0), (10.0, 2.0)]);
        assert_eq!(rises_at(&[flat.clone(), flat], 10.0).unwrap().1, None);
    }

    /// The integrated law solves dz/dt* = ξ/z^α: a centred difference of it matches the right side.
    #[test]
    fn the_integrated_law_solves_its_equation() {
        let (xi, alpha, z0) = (0.069, 1.3, 2.0);
        assert!((law_height(xi, alpha, z0, 0.0) - z0).abs() < 1e-15);
        for t in [1.0, 20.0, 60.0, 200.0] {
            let h = 1e-4;
            let slope =
                (law_height(xi, alpha, z0, t + h) - law_height(xi, alpha, z0, t - h)) / (2.0 * h);
            let z = law_height(xi, alpha, z0, t);
            assert!((slope - xi / z.powf(alpha)).abs() < 1e-9, "t* {t}");
        }
    }
}
