//! Files written by `hemoflux profile`: `profile.csv` and `summary.json`, written together or not at all.

use std::fmt::Write as _;
use std::fs;
use std::io;
use std::path::Path;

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

/// The profiles over the full channel, one row per node and hematocrit: `ht,z_a,phi_c[,trace]`, the
/// trace column being its concentration relative to the channel mean.
pub fn profile_csv(prepared: &PreparedTheory, predictions: &[Prediction]) -> String {
    let lz = prepared.input().lz;
    let has_trace = predictions.iter().any(|p| p.trace.is_some());
    let mut out = String::from(if has_trace {
        "ht,z_a,phi_c,trace\n"
    } else {
        "ht,z_a,phi_c\n"
    });
    for p in predictions {
        let z = &p.rbc.z;
        let n = z.len();
        // Lower half, then the mirrored upper half without repeating the centerline.
        let rows = (0..n)
            .map(|k| (z[k], k))
            .chain((0..n - 1).rev().map(|k| (lz - z[k], k)));
        for (zz, k) in rows {
            let _ = write!(out, "{},{:.6},{:.8e}", p.summary.ht, zz, p.rbc.phi[k]);
            if let Some(t) = &p.trace {
                let _ = write!(out, ",{:.8e}", t.relative_at(zz));
            }
            out.push('\n');
        }
    }
    out
}

/// Writes `profile.csv` and `summary.json` into `dir` through temporary files and renames, so that a
/// failure leaves no partial file.
pub fn write_atomically(
    dir: &Path,
    prepared: &PreparedTheory,
    predictions: &[Prediction],
    summaries: &Value,
) -> io::Result<()> {
    let files = [
        ("profile.csv", profile_csv(prepared, predictions)),
        (
            "summary.json",
            serde_json::to_string_pretty(summaries).expect("summary serializes") + "\n",
        ),
    ];
    write_files_atomically(dir, &files)
}

/// Writes each (name, body) into `dir` (created if missing) through temporary files and renames, so
/// that a failure leaves no partial file.
pub fn write_files_atomically(dir: &Path, files: &[(&str, String)]) -> io::Result<()> {
    fs::create_dir_all(dir)?;
    let mut staged = Vec::new();
    for (name, body) in files {
        let tmp = dir.join(format!(".{name}.tmp"));
        if let Err(e) = fs::write(&tmp, body) {
            for t in &staged {
                let _ = fs::remove_file(t);
            }
            let _ = fs::remove_file(&tmp);
            return Err(e);
        }
        staged.push(tmp);
    }
    for ((name, _), tmp) in files.iter().zip(&staged) {
        fs::rename(tmp, dir.join(name))?;
    }
    Ok(())
}
