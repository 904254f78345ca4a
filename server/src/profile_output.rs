//! Files written by `hemoflux profile`: `profile.csv` and `summary.json`, written together or not at all.

use std::fmt::Write as _;
use std::fs;
use std::io;
use std::path::Path;

use hemoflux_core::theory::uncertainty::{Band, HtUncertainty};
use hemoflux_core::theory::{Prediction, PreparedTheory};
use serde_json::Value;

/// The summaries as JSON: one object for one hematocrit, an array for several. Each carries the
/// assembly time shared by all solves.
pub fn summaries_json(predictions: &[Prediction], assembly_seconds: f64) -> Value {
    let items: Vec<Value> = predictions
        .iter()
        .map(|p| {
            let mut v = serde_json::to_value(&p.summary).expect("summary serializes");
            v["assembly_seconds"] = Value::from(assembly_seconds);
            v
        })
        .collect();
    if items.len() == 1 {
        items.into_iter().next().expect("one item")
    } else {
        Value::Array(items)
    }
}

/// One hematocrit's profile over the full channel.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Curve {
    /// The hematocrit.
    pub ht: f64,
    /// Node heights over the full channel, in a (the lower half and its mirror image).
    pub z_a: Vec<f64>,
    /// The length unit a in µm (the input's `physics.a_um`), for the heights in µm.
    #[serde(default = "default_a_um")]
    pub a_um: f64,
    /// RBC center-of-mass volume fraction.
    pub phi_c: Vec<f64>,
    /// The trace species' concentration relative to its channel mean, when there is one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trace: Option<Vec<f64>>,
    /// φ_c's band under the input's uncertainties, at the same heights (`profile --uncertainty`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub band: Option<CurveBand>,
    /// The trace's band, relative to its channel mean.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trace_band: Option<CurveBand>,
}

fn default_a_um() -> f64 {
    hemoflux_core::theory::input::defaults::A_UM
}

/// One hematocrit's `uncertainty` as summaries carry it (`hemoflux profile --uncertainty`, a
/// study's): the report without its bands (they are in profile.csv), with the seed and the seconds
/// the draws took.
pub fn uncertainty_summary(report: &HtUncertainty, seed: u64, seconds: f64) -> Value {
    let mut v = serde_json::to_value(report).expect("a report serializes");
    if let Some(o) = v.as_object_mut() {
        o.remove("band");
        o.remove("trace_band");
        o.insert("seed".into(), Value::from(seed));
        o.insert("seconds".into(), Value::from(seconds));
    }
    v
}

/// A band over the full channel: the 5 %, 50 % and 95 % quantiles at each height of its curve.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CurveBand {
    /// 5 % quantile.
    pub low: Vec<f64>,
    /// Median.
    pub median: Vec<f64>,
    /// 95 % quantile.
    pub high: Vec<f64>,
}

impl CurveBand {
    /// The band at the heights `z` (a): the P1 interpolant of its nodal values on the band's mesh,
    /// folded about the centerline as the curve is, zero where no body centre can be (as the
    /// trace's own curve, [`hemoflux_core::theory::TraceSolution::relative_at`]).
    fn at(band: &Band, z: &[f64]) -> Self {
        let mesh = hemoflux_core::theory::mesh::Mesh::from_nodes(band.z.clone());
        let of = |v: &[f64]| z.iter().map(|&x| mesh.eval(v, x)).collect();
        CurveBand {
            low: of(&band.low),
            median: of(&band.median),
            high: of(&band.high),
        }
    }
}

/// The profiles of the predictions over the full channel: the lower half's nodes, then their mirror
/// images without repeating the centerline.
pub fn curves(prepared: &PreparedTheory, predictions: &[Prediction]) -> Vec<Curve> {
    curves_with_bands(prepared, predictions, &[])
}

/// [`curves`] with each hematocrit's bands from `bands` (matched by hematocrit; none where absent).
pub fn curves_with_bands(
    prepared: &PreparedTheory,
    predictions: &[Prediction],
    bands: &[HtUncertainty],
) -> Vec<Curve> {
    let lz = prepared.input().lz;
    predictions
        .iter()
        .map(|p| {
            let u = bands.iter().find(|u| u.ht == p.summary.ht);
            let z = &p.rbc.z;
            let n = z.len();
            let rows: Vec<(f64, usize)> = (0..n)
                .map(|k| (z[k], k))
                .chain((0..n.saturating_sub(1)).rev().map(|k| (lz - z[k], k)))
                .collect();
            let z_a: Vec<f64> = rows.iter().map(|r| r.0).collect();
            let band_of = |b: Option<&Band>| b.map(|b| CurveBand::at(b, &z_a));
            Curve {
                ht: p.summary.ht,
                a_um: prepared.input().physics.a_um,
                phi_c: rows.iter().map(|r| p.rbc.phi[r.1]).collect(),
                trace: p
                    .trace
                    .as_ref()
                    .map(|t| rows.iter().map(|r| t.relative_at(r.0)).collect()),
                band: band_of(u.and_then(|u| u.band.as_ref())),
                trace_band: band_of(u.and_then(|u| u.trace_band.as_ref())),
                z_a,
            }
        })
        .collect()
}

/// The profiles over the full channel, one row per node and hematocrit: `ht,z_a,z_um,phi_c[,trace]`, the
/// trace column being its concentration relative to the channel mean.
pub fn profile_csv(prepared: &PreparedTheory, predictions: &[Prediction]) -> String {
    curves_csv(&curves(prepared, predictions))
}

/// [`profile_csv`] of curves; with bands, each band's `_low,_median,_high` columns after its curve's
/// (`phi_c_low,phi_c_median,phi_c_high` and `trace_low,…`).
pub fn curves_csv(curves: &[Curve]) -> String {
    let has_trace = curves.iter().any(|c| c.trace.is_some());
    let has_band = curves.iter().any(|c| c.band.is_some());
    let has_trace_band = curves.iter().any(|c| c.trace_band.is_some());
    let mut out = String::from("ht,z_a,z_um,phi_c");
    if has_band {
        out.push_str(",phi_c_low,phi_c_median,phi_c_high");
    }
    if has_trace {
        out.push_str(",trace");
    }
    if has_trace_band {
        out.push_str(",trace_low,trace_median,trace_high");
    }
    out.push('\n');
    let band_cells = |out: &mut String, b: Option<&CurveBand>, k: usize| match b {
        Some(b) => {
            let _ = write!(
                out,
                ",{:.8e},{:.8e},{:.8e}",
                b.low[k], b.median[k], b.high[k]
            );
        }
        None => out.push_str(",,,"),
    };
    for c in curves {
        // As many rows as every column has (they are equal for curves built here).
        let rows = c
            .z_a
            .len()
            .min(c.phi_c.len())
            .min(c.trace.as_ref().map_or(usize::MAX, Vec::len));
        for k in 0..rows {
            let _ = write!(
                out,
                "{},{:.6},{:.6},{:.8e}",
                c.ht,
                c.z_a[k],
                c.z_a[k] * c.a_um,
                c.phi_c[k]
            );
            if has_band {
                band_cells(&mut out, c.band.as_ref(), k);
            }
            if let Some(t) = &c.trace {
                let _ = write!(out, ",{:.8e}", t[k]);
            }
            if has_trace_band {
                band_cells(&mut out, c.trace_band.as_ref(), k);
            }
            out.push('\n');
        }
    }
    out
}

/// An SVG plot of the curves: φ_c against z, one line per hematocrit, and below it the trace
/// species' relative concentration when there is one.
pub fn curves_svg(curves: &[Curve], title: &str) -> String {
    let has_trace = curves.iter().any(|c| c.trace.is_some());
    let line = |c: &Curve, v: &[f64], band: Option<&CurveBand>| Series {
        label: match band {
            Some(_) => format!("Ht {} (band: 90 % of draws)", c.ht),
            None => format!("Ht {}", c.ht),
        },
        points: c.z_a.iter().copied().zip(v.iter().copied()).collect(),
        dashed: false,
        band: band.map(|b| b.low.iter().copied().zip(b.high.iter().copied()).collect()),
    };
    let mut panels = vec![Panel {
        x_label: "z (a = 2.82 µm)".into(),
        y_label: "RBC volume fraction φ".into(),
        lines: curves
            .iter()
            .map(|c| line(c, &c.phi_c, c.band.as_ref()))
            .collect(),
    }];
    if has_trace {
        panels.push(Panel {
            x_label: "z (a = 2.82 µm)".into(),
            y_label: "trace concentration / mean".into(),
            lines: curves
                .iter()
                .filter_map(|c| c.trace.as_ref().map(|t| line(c, t, c.trace_band.as_ref())))
                .collect(),
        });
    }
    panels_svg(title, &panels)
}

/// One line of a plot.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// (x, y) points; those with a non-finite y are left out.
    pub points: Vec<(f64, f64)>,
    /// Drawn dashed (a reference rather than a result).
    pub dashed: bool,
    /// A band about the line, (low, high) at each point's x, drawn shaded in the line's colour.
    pub band: Option<Vec<(f64, f64)>>,
}

/// One panel of a plot: axes from 0 to the data's largest x and a round ceiling of its largest y.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Label under the x axis.
    pub x_label: String,
    /// Label beside the y axis.
    pub y_label: String,
    /// Its lines.
    pub lines: Vec<Series>,
}

/// A series' band as one closed, shaded polygon: the low edge forward, the high edge back, at the
/// points where the band and its series are finite.
fn band_polygon(
    points: &[(f64, f64)],
    band: &[(f64, f64)],
    color: &str,
    x_of: &dyn Fn(f64) -> f64,
    y_of: &dyn Fn(f64) -> f64,
) -> String {
    let edge = |pick: fn(&(f64, f64)) -> f64| {
        points
            .iter()
            .zip(band)
            .filter(|(p, b)| p.0.is_finite() && b.0.is_finite() && b.1.is_finite())
            .map(|(p, b)| format!("{:.2},{:.2}", x_of(p.0), y_of(pick(b))))
            .collect::<Vec<_>>()
    };
    let mut outline = edge(|b| b.0);
    outline.extend(edge(|b| b.1).into_iter().rev());
    format!(
        "<polygon fill=\"{color}\" fill-opacity=\"0.2\" stroke=\"none\" points=\"{}\"/>\n",
        outline.join(" ")
    )
}

/// An SVG of panels stacked one under the other, each with its own axes and legend.
pub fn panels_svg(title: &str, panels: &[Panel]) -> String {
    const W: f64 = 640.0;
    const PANEL: f64 = 300.0;
    const LEFT: f64 = 70.0;
    const RIGHT: f64 = 20.0;
    const TOP: f64 = 40.0;
    const GAP: f64 = 60.0;
    const COLORS: [&str; 6] = [
        "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf",
    ];
    let h = TOP + panels.len() as f64 * (PANEL + GAP);
    let mut out = String::new();
    let _ = write!(
        out,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{h}\" viewBox=\"0 0 {W} {h}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"14\">{}</text>\n",
        W / 2.0,
        escape(title)
    );
    for (panel, p) in panels.iter().enumerate() {
        let y0 = TOP + panel as f64 * (PANEL + GAP);
        let finite = || {
            p.lines
                .iter()
                .flat_map(|l| {
                    let highs = l
                        .band
                        .iter()
                        .flatten()
                        .zip(&l.points)
                        .map(|(b, p)| (p.0, b.1));
                    l.points.iter().copied().chain(highs)
                })
                .filter(|(x, y)| x.is_finite() && y.is_finite())
        };
        let x_max = finite().map(|(x, _)| x).fold(0.0, f64::max).max(1e-12);
        let v_max = nice_ceiling(finite().map(|(_, y)| y).fold(0.0, f64::max));
        let x_of = |x: f64| LEFT + (W - LEFT - RIGHT) * x / x_max;
        let y_of = |v: f64| y0 + PANEL * (1.0 - v.max(0.0) / v_max);
        let _ = writeln!(
            out,
            "<rect x=\"{LEFT}\" y=\"{y0}\" width=\"{}\" height=\"{PANEL}\" fill=\"none\" stroke=\"black\"/>",
            W - LEFT - RIGHT
        );
        for k in 0..=4 {
            let v = v_max * k as f64 / 4.0;
            let y = y_of(v);
            let _ = writeln!(
                out,
                "<line x1=\"{}\" y1=\"{y:.1}\" x2=\"{LEFT}\" y2=\"{y:.1}\" stroke=\"black\"/><text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
                LEFT - 5.0,
                LEFT - 8.0,
                y + 4.0,
                tick_label(v)
            );
        }
        // Ticks at a round step, about five over the axis.
        let step = nice_ceiling(x_max / 5.0);
        let ticks = (x_max / step * (1.0 + 1e-9)).floor() as usize;
        for k in 0..=ticks {
            let z = step * k as f64;
            let x = x_of(z);
            let _ = writeln!(
                out,
                "<line x1=\"{x:.1}\" y1=\"{}\" x2=\"{x:.1}\" y2=\"{}\" stroke=\"black\"/><text x=\"{x:.1}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
                y0 + PANEL,
                y0 + PANEL + 5.0,
                y0 + PANEL + 18.0,
                tick_label(z)
            );
        }
        let _ = writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n\
             <text x=\"16\" y=\"{}\" text-anchor=\"middle\" transform=\"rotate(-90 16 {})\">{}</text>",
            LEFT + 0.5 * (W - LEFT - RIGHT),
            y0 + PANEL + 34.0,
            escape(&p.x_label),
            y0 + 0.5 * PANEL,
            y0 + 0.5 * PANEL,
            escape(&p.y_label)
        );
        for (k, line) in p.lines.iter().enumerate() {
            let color = COLORS[k % COLORS.len()];
            if let Some(band) = &line.band {
                out.push_str(&band_polygon(&line.points, band, color, &x_of, &y_of));
            }
            let points: Vec<String> = line
                .points
                .iter()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .map(|&(x, y)| format!("{:.2},{:.2}", x_of(x), y_of(y)))
                .collect();
            let dash = if line.dashed {
                " stroke-dasharray=\"6 4\""
            } else {
                ""
            };
            let _ = writeln!(
                out,
                "<polyline fill=\"none\" stroke=\"{color}\" stroke-width=\"1.5\"{dash} points=\"{}\"/>\n\
                 <text x=\"{}\" y=\"{}\" fill=\"{color}\" text-anchor=\"end\">{}</text>",
                points.join(" "),
                W - RIGHT - 8.0,
                y0 + 16.0 + 15.0 * k as f64,
                escape(&line.label)
            );
        }
    }
    out.push_str("</svg>\n");
    out
}

/// The smallest of 1, 2, 2.5, 5 × 10^k at or above `v` (1 for v ≤ 0).
fn nice_ceiling(v: f64) -> f64 {
    if v.is_nan() || v <= 0.0 {
        return 1.0;
    }
    let e = 10f64.powf(v.log10().floor());
    [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * e)
        .find(|&c| c >= v * (1.0 - 1e-12))
        .unwrap_or(10.0 * e)
}

fn tick_label(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Writes `profile.csv`, `profile.svg` (the curves drawn under `title`, as a study's, with the bands
/// of `bands` where there are any), `summary.json` and the `extra` files
/// `summary.json` into `dir` through temporary files and renames, so that a failure leaves no
/// partial file.
pub fn write_atomically(
    dir: &Path,
    prepared: &PreparedTheory,
    predictions: &[Prediction],
    bands: &[HtUncertainty],
    summaries: &Value,
    title: &str,
    extra: &[(&str, String)],
) -> io::Result<()> {
    let curves = curves_with_bands(prepared, predictions, bands);
    let mut files = vec![
        ("profile.csv", curves_csv(&curves)),
        ("profile.svg", curves_svg(&curves, title)),
        (
            "summary.json",
            serde_json::to_string_pretty(summaries).expect("summary serializes") + "\n",
        ),
    ];
    files.extend(extra.iter().cloned());
    write_files_atomically(dir, &files)
}

/// Writes each (name, body) into `dir` (created if missing) with the one atomic writer
/// ([`hemoflux_core::atomic`]): all bodies to fresh temporary files first, flushed, then each renamed
/// into place, so that a failure while writing leaves none of them, no file is ever seen half
/// written, and a link planted in `dir` is never followed.
pub fn write_files_atomically(dir: &Path, files: &[(&str, String)]) -> io::Result<()> {
    fs::create_dir_all(dir)?;
    let paths: Vec<_> = files.iter().map(|(name, _)| dir.join(name)).collect();
    let entries: Vec<(&Path, &[u8])> = paths
        .iter()
        .zip(files)
        .map(|(p, (_, body))| (p.as_path(), body.as_bytes()))
        .collect();
    hemoflux_core::atomic::write_files(&entries)
}

/// A colour of a perceptually ordered dark-blue → green → yellow ramp at `t` ∈ [0, 1] (five stops,
/// linear between them, close to matplotlib's viridis).
fn ramp(t: f64) -> String {
    const STOPS: [(f64, [f64; 3]); 5] = [
        (0.0, [68.0, 1.0, 84.0]),
        (0.25, [59.0, 82.0, 139.0]),
        (0.5, [33.0, 145.0, 140.0]),
        (0.75, [94.0, 201.0, 98.0]),
        (1.0, [253.0, 231.0, 37.0]),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let k = STOPS.iter().position(|s| s.0 >= t).unwrap_or(4).max(1);
    let (a, b) = (STOPS[k - 1], STOPS[k]);
    let f = (t - a.0) / (b.0 - a.0);
    let c: Vec<String> = (0..3)
        .map(|i| format!("{:02x}", (a.1[i] + f * (b.1[i] - a.1[i])).round() as u8))
        .collect();
    format!("#{}", c.concat())
}

/// A Δ table drawn as heat maps (`hemoflux plot table`): one row of panels per δy, the near-center
/// body's |Δ| on the left and the near-wall body's on the right, each over z (across) and δz (up),
/// one cell per entry centred on its node, on one colour scale from 0 to the table's largest |Δ|
/// with its bar beside the panels.
pub fn table_svg(title: &str, table: &hemoflux_core::theory::DeltaTable) -> String {
    const PANEL_W: f64 = 260.0;
    const PANEL_H: f64 = 150.0;
    const LEFT: f64 = 60.0;
    const TOP: f64 = 50.0;
    const GAP_X: f64 = 40.0;
    const GAP_Y: f64 = 50.0;
    let rows = table.dy.len();
    let width = LEFT + 2.0 * PANEL_W + GAP_X + 110.0;
    let height = TOP + rows as f64 * (PANEL_H + GAP_Y) + 10.0;
    let max = table.max_delta().max(f64::MIN_POSITIVE);
    // Cell edges: midway between nodes, the outer ones as far out as the inner half-spacing.
    let edges = |axis: &[f64]| -> Vec<f64> {
        let n = axis.len();
        if n == 1 {
            return vec![axis[0] - 0.25, axis[0] + 0.25];
        }
        let mut e = vec![axis[0] - 0.5 * (axis[1] - axis[0])];
        e.extend(axis.windows(2).map(|w| 0.5 * (w[0] + w[1])));
        e.push(axis[n - 1] + 0.5 * (axis[n - 1] - axis[n - 2]));
        e
    };
    let (ze, de) = (edges(&table.z), edges(&table.dz));
    let mut out = String::new();
    let _ = write!(
        out,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" viewBox=\"0 0 {width} {height}\" font-family=\"sans-serif\" font-size=\"11\" shape-rendering=\"crispEdges\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{}\" y=\"20\" text-anchor=\"middle\" font-size=\"14\">{}</text>\n",
        width / 2.0,
        escape(title)
    );
    for (iy, &dy) in table.dy.iter().enumerate() {
        let y0 = TOP + iy as f64 * (PANEL_H + GAP_Y);
        for (col, (body, values)) in [
            ("near-center body", &table.near_center),
            ("near-wall body", &table.near_wall),
        ]
        .into_iter()
        .enumerate()
        {
            let x0 = LEFT + col as f64 * (PANEL_W + GAP_X);
            let x_of = |z: f64| x0 + PANEL_W * (z - ze[0]) / (ze[ze.len() - 1] - ze[0]);
            let y_of = |d: f64| y0 + PANEL_H * (1.0 - (d - de[0]) / (de[de.len() - 1] - de[0]));
            for iz in 0..table.z.len() {
                for id in 0..table.dz.len() {
                    let v = values[iz][iy][id];
                    let _ = writeln!(
                        out,
                        "<rect x=\"{:.2}\" y=\"{:.2}\" width=\"{:.2}\" height=\"{:.2}\" fill=\"{}\"><title>z {} a, δz {} a: |Δ| {v:.4} a</title></rect>",
                        x_of(ze[iz]),
                        y_of(de[id + 1]),
                        x_of(ze[iz + 1]) - x_of(ze[iz]),
                        y_of(de[id]) - y_of(de[id + 1]),
                        ramp(v / max),
                        table.z[iz],
                        table.dz[id]
                    );
                }
            }
            let _ = writeln!(
                out,
                "<rect x=\"{x0}\" y=\"{y0}\" width=\"{PANEL_W}\" height=\"{PANEL_H}\" fill=\"none\" stroke=\"black\"/>\n\
                 <text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{body}, δy = {dy} a</text>",
                x0 + 0.5 * PANEL_W,
                y0 - 6.0
            );
            for &z in table.z.iter().step_by(2) {
                let _ = writeln!(
                    out,
                    "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
                    x_of(z),
                    y0 + PANEL_H + 14.0,
                    tick_label(z)
                );
            }
            for &d in &table.dz {
                let _ = writeln!(
                    out,
                    "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
                    x0 - 4.0,
                    y_of(d) + 4.0,
                    tick_label(d)
                );
            }
            let _ = writeln!(
                out,
                "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">z, distance of the displaced body from its wall (a)</text>",
                x0 + 0.5 * PANEL_W,
                y0 + PANEL_H + 28.0
            );
        }
        let _ = writeln!(
            out,
            "<text x=\"14\" y=\"{0}\" text-anchor=\"middle\" transform=\"rotate(-90 14 {0})\">δz (a)</text>",
            y0 + 0.5 * PANEL_H
        );
    }
    out.push_str(&colour_bar(
        LEFT + 2.0 * PANEL_W + GAP_X + 20.0,
        TOP,
        (height - TOP - 40.0).min(300.0),
        max,
    ));
    out.push_str("</svg>\n");
    out
}

/// The heat maps' colour bar at `bx`, from `top` down `bh`, labelled from 0 to `max` a.
fn colour_bar(bx: f64, top: f64, bh: f64, max: f64) -> String {
    let mut out = String::new();
    for k in 0..50 {
        let t = k as f64 / 50.0;
        let _ = writeln!(
            out,
            "<rect x=\"{bx}\" y=\"{:.2}\" width=\"18\" height=\"{:.2}\" fill=\"{}\"/>",
            top + bh * (1.0 - t - 0.02),
            bh * 0.02 + 0.5,
            ramp(t + 0.01)
        );
    }
    for k in 0..=4 {
        let v = max * k as f64 / 4.0;
        let _ = writeln!(
            out,
            "<text x=\"{}\" y=\"{:.1}\">{:.3}</text>",
            bx + 24.0,
            top + bh * (1.0 - k as f64 / 4.0) + 4.0,
            v
        );
    }
    let _ = writeln!(
        out,
        "<text x=\"{bx}\" y=\"{}\">|Δ| (a)</text>",
        top + bh + 18.0
    );
    out
}

/// A lift run drawn: the centroid's height z against t* and, with the fitted (ξ, α), the law of
/// seed eq. 12 integrated from the first sample at or after t* = `from` (dashed).
pub fn lift_svg(title: &str, samples: &[(f64, f64)], law: Option<(f64, f64)>, from: f64) -> String {
    let mut lines = vec![Series {
        label: "centroid height".into(),
        points: samples.to_vec(),
        dashed: false,
        band: None,
    }];
    if let (Some((xi, alpha)), Some(&(t0, z0))) = (law, samples.iter().find(|s| s.0 >= from)) {
        let t1 = samples.last().map_or(t0, |s| s.0);
        let points = (0..=100)
            .map(|k| {
                let t = t0 + (t1 - t0) * k as f64 / 100.0;
                (
                    t,
                    hemoflux_core::scene::lift::lift_trajectory(xi, alpha, z0, t - t0),
                )
            })
            .collect();
        lines.push(Series {
            label: format!("seed eq. 12, ξ = {xi:.4}, α = {alpha:.3}, from t* = {t0:.1}"),
            points,
            dashed: true,
            band: None,
        });
    }
    panels_svg(
        title,
        &[Panel {
            x_label: "t* = ∫ γ̇0 dt".into(),
            y_label: "z (a = 2.82 µm)".into(),
            lines,
        }],
    )
}
