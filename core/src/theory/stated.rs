//! The uncertainties an input states (its `uncertainty` section, docs/theory-input.md): the lift
//! law's covariance and each table entry's standard deviation. Data and their shape checks only;
//! [`super::uncertainty`] samples them, and [`super::input::TheoryInput::validate`] checks them
//! against the input they belong to.

use serde::{Deserialize, Serialize};

use super::error::TheoryError;
use super::table::DeltaTable;

/// How the draws of one table column relate along z.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlongZ {
    /// Every entry drawn on its own.
    #[default]
    Independent,
    /// One standard normal per (δy, δz) column and body, scaled by each entry's deviation.
    Correlated,
}

/// Standard deviations of a table's entries, in a, the table's shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EntrySigmas {
    /// Of the near-center body's |Δ|, `[iz][idy][idz]`.
    pub near_center: Vec<Vec<Vec<f64>>>,
    /// Of the near-wall body's |Δ|.
    pub near_wall: Vec<Vec<Vec<f64>>>,
}

/// The deviations of each table that has them.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableSigmas {
    /// Of `tables.cc`.
    #[serde(default)]
    pub cc: Option<EntrySigmas>,
    /// Of `tables.cp`.
    #[serde(default)]
    pub cp: Option<EntrySigmas>,
    /// Of `tables.pp`.
    #[serde(default)]
    pub pp: Option<EntrySigmas>,
}

/// What the input's numbers are uncertain by (module documentation).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputUncertainty {
    /// Covariance of (ln ξ, α) of a power-law lift, `[[var ln ξ, cov], [cov, var α]]`.
    #[serde(default)]
    pub lift_covariance: Option<[[f64; 2]; 2]>,
    /// Standard deviations of the tables' entries.
    #[serde(default)]
    pub tables: TableSigmas,
    /// How a column's entries are drawn along z. Default independent.
    #[serde(default)]
    pub along_z: AlongZ,
    /// Where the numbers come from, in words (kept with the input, not read).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
}

pub(crate) fn check_sigmas(
    field: &str,
    sigmas: &EntrySigmas,
    table: &DeltaTable,
) -> Result<(), TheoryError> {
    for (name, values, shape) in [
        ("near_center", &sigmas.near_center, &table.near_center),
        ("near_wall", &sigmas.near_wall, &table.near_wall),
    ] {
        let path = format!("{field}.{name}");
        if values.len() != shape.len() {
            return Err(TheoryError::invalid(
                &path,
                format!("has {} z-planes, its table {}", values.len(), shape.len()),
            ));
        }
        for (iz, (plane, tplane)) in values.iter().zip(shape).enumerate() {
            if plane.len() != tplane.len() {
                return Err(TheoryError::invalid(
                    format!("{path}[{iz}]"),
                    format!("has {} rows, its table {}", plane.len(), tplane.len()),
                ));
            }
            for (iy, (row, trow)) in plane.iter().zip(tplane).enumerate() {
                if row.len() != trow.len() {
                    return Err(TheoryError::invalid(
                        format!("{path}[{iz}][{iy}]"),
                        format!("has {} entries, its table {}", row.len(), trow.len()),
                    ));
                }
                for (k, &s) in row.iter().enumerate() {
                    if !(s.is_finite() && s >= 0.0) {
                        return Err(TheoryError::invalid(
                            format!("{path}[{iz}][{iy}][{k}]"),
                            format!("a standard deviation must be finite and ≥ 0, got {s}"),
                        ));
                    }
                }
            }
        }
    }
    Ok(())
}
