//! Collision displacement tables Δ(z, δy, δz) and their trilinear interpolation.
//!
//! A table holds, for one pair kind, the magnitude of the cross-stream displacement of the near-center
//! body and of the near-wall body after they have passed each other (seed §II.D). `z` is the body's
//! final distance from its nearer wall, `dy` and `dz` the initial separations (both ≥ 0; Δ is even in
//! δy). Inside the axes the table is interpolated trilinearly; beyond the last `z` it is held at the end
//! value (clamped), and beyond the cutoff R in δy or δz it is zero by definition.
//!
//! **Extension to the cutoff.** Between the last tabulated separation below R and R itself, Δ decays
//! linearly to zero at R (in δy and δz alike), so the table the flux reads is continuous and vanishes at
//! the cutoff; entries at separations ≥ R are not read. Holding Δ at its edge value out to R and
//! dropping it there instead makes the collision operator anti-diffusive at wavelengths near R
//! ([`super::symbol`]).

use serde::{Deserialize, Serialize};

use super::error::TheoryError;

/// Which body of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The body farther from its nearer wall.
    NearCenter,
    /// The body closer to its nearer wall.
    NearWall,
}

/// A displacement table on axes (z, δy, δz); entries indexed `[iz][idy][idz]`, all in units of a.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeltaTable {
    /// Final position of the displaced body (distance from its nearer wall), strictly increasing.
    pub z: Vec<f64>,
    /// Initial spanwise separation δy ≥ 0, strictly increasing.
    pub dy: Vec<f64>,
    /// Initial wall-normal separation δz ≥ 0, strictly increasing.
    pub dz: Vec<f64>,
    /// |Δ| of the near-center body, `[iz][idy][idz]`.
    pub near_center: Vec<Vec<Vec<f64>>>,
    /// |Δ| of the near-wall body, `[iz][idy][idz]`.
    pub near_wall: Vec<Vec<Vec<f64>>>,
}

impl DeltaTable {
    /// Checks axes and entries; `field` is the table's path in the input (`tables.cc`).
    pub fn validate(&self, field: &str) -> Result<(), TheoryError> {
        validate_axis(&format!("{field}.z"), &self.z)?;
        validate_axis(&format!("{field}.dy"), &self.dy)?;
        validate_axis(&format!("{field}.dz"), &self.dz)?;
        if self.dy[0] < 0.0 {
            return Err(TheoryError::invalid(
                format!("{field}.dy[0]"),
                "separations must be ≥ 0",
            ));
        }
        if self.dz[0] < 0.0 {
            return Err(TheoryError::invalid(
                format!("{field}.dz[0]"),
                "separations must be ≥ 0",
            ));
        }
        for (name, values) in [
            ("near_center", &self.near_center),
            ("near_wall", &self.near_wall),
        ] {
            let path = format!("{field}.{name}");
            if values.len() != self.z.len() {
                return Err(TheoryError::invalid(
                    &path,
                    format!("has {} z-planes, the z axis {}", values.len(), self.z.len()),
                ));
            }
            for (iz, plane) in values.iter().enumerate() {
                if plane.len() != self.dy.len() {
                    return Err(TheoryError::invalid(
                        format!("{path}[{iz}]"),
                        format!("has {} rows, the dy axis {}", plane.len(), self.dy.len()),
                    ));
                }
                for (iy, row) in plane.iter().enumerate() {
                    if row.len() != self.dz.len() {
                        return Err(TheoryError::invalid(
                            format!("{path}[{iz}][{iy}]"),
                            format!("has {} entries, the dz axis {}", row.len(), self.dz.len()),
                        ));
                    }
                    for (k, &v) in row.iter().enumerate() {
                        if !v.is_finite() {
                            return Err(TheoryError::invalid(
                                format!("{path}[{iz}][{iy}][{k}]"),
                                "must be a finite number",
                            ));
                        }
                        if v < 0.0 {
                            return Err(TheoryError::invalid(
                                format!("{path}[{iz}][{iy}][{k}]"),
                                format!("a displacement magnitude must be ≥ 0, got {v}"),
                            ));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Largest entry of either role: bounds the b-integrals.
    pub fn max_delta(&self) -> f64 {
        self.near_center
            .iter()
            .chain(self.near_wall.iter())
            .flat_map(|p| p.iter().flat_map(|r| r.iter().copied()))
            .fold(0.0, f64::max)
    }

    /// Builds a table by sampling a function `f(z, dy, dz) -> (near_center, near_wall)` on the axes.
    pub fn from_fn(
        z: Vec<f64>,
        dy: Vec<f64>,
        dz: Vec<f64>,
        f: impl Fn(f64, f64, f64) -> (f64, f64),
    ) -> Self {
        let mut nc = Vec::with_capacity(z.len());
        let mut nw = Vec::with_capacity(z.len());
        for &zz in &z {
            let mut pc = Vec::with_capacity(dy.len());
            let mut pw = Vec::with_capacity(dy.len());
            for &yy in &dy {
                let (rc, rw): (Vec<f64>, Vec<f64>) = dz.iter().map(|&d| f(zz, yy, d)).unzip();
                pc.push(rc);
                pw.push(rw);
            }
            nc.push(pc);
            nw.push(pw);
        }
        DeltaTable {
            z,
            dy,
            dz,
            near_center: nc,
            near_wall: nw,
        }
    }
}

/// A validated table in flat storage, ready for fast interpolation.
#[derive(Debug, Clone)]
pub struct Interpolator {
    z: Vec<f64>,
    dy: Vec<f64>,
    dz: Vec<f64>,
    near_center: Vec<f64>,
    near_wall: Vec<f64>,
    cutoff: f64,
    max_delta: f64,
}

/// A separation axis as the flux reads it: the nodes below `cutoff` (at least the first), then the
/// cutoff itself, where Δ is zero, if the last kept node is below it. Returns the axis and the number
/// of tabulated nodes kept.
fn extended_axis(axis: &[f64], cutoff: f64) -> (Vec<f64>, usize) {
    let kept = axis.iter().take_while(|&&x| x < cutoff).count().max(1);
    let mut out = axis[..kept].to_vec();
    if out[kept - 1] < cutoff {
        out.push(cutoff);
    }
    (out, kept)
}

/// Position of `x` on `axis`: the lower index and the weight of the upper one, clamped to the ends.
#[inline]
fn locate(axis: &[f64], x: f64) -> (usize, f64) {
    let n = axis.len();
    if n == 1 || x <= axis[0] {
        return (0, 0.0);
    }
    if x >= axis[n - 1] {
        return (n - 2, 1.0);
    }
    // First index with axis[i] > x, minus one.
    let hi = axis.partition_point(|&a| a <= x);
    let lo = hi - 1;
    (lo, (x - axis[lo]) / (axis[hi] - axis[lo]))
}

impl Interpolator {
    /// Flattens a validated table, extended to zero at `cutoff` (module documentation); entries
    /// beyond `cutoff` in δy or δz read as zero.
    pub fn new(table: &DeltaTable, cutoff: f64) -> Self {
        let (dy, ny) = extended_axis(&table.dy, cutoff);
        let (dz, nd) = extended_axis(&table.dz, cutoff);
        let flat = |v: &Vec<Vec<Vec<f64>>>| {
            let mut out = Vec::with_capacity(v.len() * dy.len() * dz.len());
            for plane in v {
                for iy in 0..dy.len() {
                    let row = plane.get(iy).filter(|_| iy < ny);
                    out.extend((0..dz.len()).map(|id| match row {
                        Some(r) if id < nd => r[id],
                        _ => 0.0,
                    }));
                }
            }
            out
        };
        let near_center: Vec<f64> = flat(&table.near_center);
        let near_wall: Vec<f64> = flat(&table.near_wall);
        let max_delta = near_center
            .iter()
            .chain(&near_wall)
            .copied()
            .fold(0.0, f64::max);
        Interpolator {
            z: table.z.clone(),
            dy,
            dz,
            near_center,
            near_wall,
            cutoff,
            max_delta,
        }
    }

    /// The table's z axis.
    pub fn z_axis(&self) -> &[f64] {
        &self.z
    }

    /// The cutoff R.
    pub fn cutoff(&self) -> f64 {
        self.cutoff
    }

    /// Largest |Δ| in the table.
    pub fn max_delta(&self) -> f64 {
        self.max_delta
    }

    /// The δy bracket of `dy` (lower index, upper index, weight of the upper), for [`Self::delta_row`].
    pub fn dy_stencil(&self, dy: f64) -> (usize, usize, f64) {
        let (iy, ty) = locate(&self.dy, dy.abs());
        (iy, (iy + 1).min(self.dy.len() - 1), ty)
    }

    /// |Δ| at (`z`, `dz`) for every δy of `stencils` (from [`Self::dy_stencil`], all within the cutoff):
    /// the same values as [`Self::delta`], with the z and δz brackets found once.
    pub fn delta_row(
        &self,
        role: Role,
        z: f64,
        dz: f64,
        stencils: &[(usize, usize, f64)],
        out: &mut [f64],
    ) {
        if dz > self.cutoff || dz < 0.0 {
            out.iter_mut().for_each(|v| *v = 0.0);
            return;
        }
        let values = match role {
            Role::NearCenter => &self.near_center,
            Role::NearWall => &self.near_wall,
        };
        let (nz, ny, nd) = (self.z.len(), self.dy.len(), self.dz.len());
        let (iz, tz) = locate(&self.z, z);
        let (id, td) = locate(&self.dz, dz);
        let jz = (iz + 1).min(nz - 1);
        let jd = (id + 1).min(nd - 1);
        // Interpolate in z and δz first: one value per tabulated δy.
        let plane = |a: usize, b: usize| {
            let lo = values[(a * ny + b) * nd + id];
            let hi = values[(a * ny + b) * nd + jd];
            lo + (hi - lo) * td
        };
        for (o, &(iy, jy, ty)) in out.iter_mut().zip(stencils) {
            let c0 = plane(iz, iy) + (plane(jz, iy) - plane(iz, iy)) * tz;
            let c1 = plane(iz, jy) + (plane(jz, jy) - plane(iz, jy)) * tz;
            *o = c0 + (c1 - c0) * ty;
        }
    }

    /// Trilinear interpolation of |Δ| for `role` at final position `z`, separations `dy` (sign ignored)
    /// and `dz` ≥ 0.
    pub fn delta(&self, role: Role, z: f64, dy: f64, dz: f64) -> f64 {
        let dy = dy.abs();
        if dy > self.cutoff || dz > self.cutoff || dz < 0.0 {
            return 0.0;
        }
        let values = match role {
            Role::NearCenter => &self.near_center,
            Role::NearWall => &self.near_wall,
        };
        let (nz, ny, nd) = (self.z.len(), self.dy.len(), self.dz.len());
        let (iz, tz) = locate(&self.z, z);
        let (iy, ty) = locate(&self.dy, dy);
        let (id, td) = locate(&self.dz, dz);
        let jz = (iz + 1).min(nz - 1);
        let jy = (iy + 1).min(ny - 1);
        let jd = (id + 1).min(nd - 1);
        let at = |a: usize, b: usize, c: usize| values[(a * ny + b) * nd + c];
        let lerp = |x: f64, y: f64, t: f64| x + (y - x) * t;
        let c00 = lerp(at(iz, iy, id), at(iz, iy, jd), td);
        let c01 = lerp(at(iz, jy, id), at(iz, jy, jd), td);
        let c10 = lerp(at(jz, iy, id), at(jz, iy, jd), td);
        let c11 = lerp(at(jz, jy, id), at(jz, jy, jd), td);
        lerp(lerp(c00, c01, ty), lerp(c10, c11, ty), tz)
    }
}

/// Checks that an axis is non-empty, finite and strictly increasing.
pub(crate) fn validate_axis(field: &str, axis: &[f64]) -> Result<(), TheoryError> {
    if axis.is_empty() {
        return Err(TheoryError::invalid(field, "must not be empty"));
    }
    for (k, &v) in axis.iter().enumerate() {
        if !v.is_finite() {
            return Err(TheoryError::invalid(
                format!("{field}[{k}]"),
                "must be a finite number",
            ));
        }
        if k > 0 && v <= axis[k - 1] {
            return Err(TheoryError::invalid(
                format!("{field}[{k}]"),
                format!(
                    "axis must be strictly increasing ({} then {v})",
                    axis[k - 1]
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn linear_table() -> DeltaTable {
        DeltaTable::from_fn(
            vec![0.0, 1.0, 3.0],
            vec![0.0, 0.5, 2.0],
            vec![0.0, 1.0, 2.5],
            |z, y, d| {
                (
                    0.1 + 0.2 * z + 0.3 * y + 0.05 * d,
                    2.0 * z + y * d * 0.0 + 1.0,
                )
            },
        )
    }

    #[test]
    fn trilinear_is_exact_on_trilinear_data() {
        let t = Interpolator::new(&linear_table(), 3.0);
        for &(z, y, d) in &[
            (0.3, 0.2, 0.7),
            (2.2, 1.9, 2.4),
            (1.0, 0.5, 1.0),
            (0.0, 0.0, 0.0),
        ] {
            let want = 0.1 + 0.2 * z + 0.3 * y + 0.05 * d;
            assert!((t.delta(Role::NearCenter, z, y, d) - want).abs() < 1e-14);
            assert!((t.delta(Role::NearWall, z, -y, d) - (2.0 * z + 1.0)).abs() < 1e-14);
        }
    }

    #[test]
    fn rows_agree_with_pointwise_interpolation() {
        let t = Interpolator::new(&linear_table(), 3.0);
        let dys = [0.1, 0.4, 0.9, 1.7, 2.6];
        let st: Vec<_> = dys.iter().map(|&d| t.dy_stencil(d)).collect();
        let mut row = [0.0; 5];
        for role in [Role::NearCenter, Role::NearWall] {
            t.delta_row(role, 1.7, 0.8, &st, &mut row);
            for (k, &d) in dys.iter().enumerate() {
                assert!((row[k] - t.delta(role, 1.7, d, 0.8)).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn clamps_in_z_and_vanishes_beyond_cutoff() {
        let t = Interpolator::new(&linear_table(), 2.8);
        let end = t.delta(Role::NearCenter, 3.0, 1.0, 1.0);
        assert_eq!(t.delta(Role::NearCenter, 10.0, 1.0, 1.0), end);
        assert_eq!(t.delta(Role::NearCenter, 1.0, 2.9, 1.0), 0.0);
        assert_eq!(t.delta(Role::NearCenter, 1.0, 1.0, 2.81), 0.0);
        // Between the last tabulated separation and the cutoff Δ decays linearly to zero at R.
        let edge = t.delta(Role::NearCenter, 1.0, 1.0, 2.5);
        for d in [2.6, 2.7, 2.79] {
            let want = edge * (2.8 - d) / (2.8 - 2.5);
            assert!(
                (t.delta(Role::NearCenter, 1.0, 1.0, d) - want).abs() < 1e-14,
                "δz = {d}"
            );
        }
        assert!(t.delta(Role::NearCenter, 1.0, 1.0, 2.8).abs() < 1e-15);
        // The same in δy, from the last tabulated δy = 2 to R.
        let edge = t.delta(Role::NearWall, 1.0, 2.0, 1.0);
        let want = edge * (2.8 - 2.4) / 0.8;
        assert!((t.delta(Role::NearWall, 1.0, 2.4, 1.0) - want).abs() < 1e-14);
        // Entries at separations beyond R are not read: with R = 2 the δz = 2.5 column is dropped and
        // Δ falls from its δz = 1 value to zero at 2.
        let t = Interpolator::new(&linear_table(), 2.0);
        let at_one = t.delta(Role::NearCenter, 1.0, 0.5, 1.0);
        let mid = t.delta(Role::NearCenter, 1.0, 0.5, 1.5);
        assert!((mid - 0.5 * at_one).abs() < 1e-14, "{mid} vs {at_one}");
    }

    #[test]
    fn validation_names_the_entry() {
        let mut t = linear_table();
        t.near_wall[1][2][0] = f64::NAN;
        let e = t.validate("tables.cc").unwrap_err();
        assert_eq!(
            e,
            TheoryError::invalid("tables.cc.near_wall[1][2][0]", "must be a finite number")
        );
        let mut t = linear_table();
        t.dz = vec![0.0, 2.0, 1.0];
        assert!(
            matches!(t.validate("tables.cp"), Err(TheoryError::InvalidInput { field, .. }) if field == "tables.cp.dz[2]")
        );
        let mut t = linear_table();
        t.near_center[0].pop();
        assert!(
            matches!(t.validate("t"), Err(TheoryError::InvalidInput { field, .. }) if field == "t.near_center[0]")
        );
    }
}
