//! A whole displacement table from collision runs on one machine (seed §II.D, §III.B): the grid
//! z0 × δy × δz of [`CollisionRun`]s, regridded onto the theory's axes
//! ([`crate::theory::table::DeltaTable`]: `z` the displaced body's final distance from its nearer
//! wall, `dy`, `dz` the initial separations, entries |Δ|).
//!
//! The runs go one after another, each on every core (the numerics parallelize inside a run), sharing
//! one wall and one lift cache, so the single-cell lift from a start is computed once for all the
//! runs that start there. A pair beyond the cutoff is not run (Δ = 0). For each (δy, δz) the runs'
//! (final z, |Δ|) points of each body are interpolated linearly onto the table's `z` axis, held at the
//! nearest point outside their range (as the theory holds a table beyond its last `z`).

use std::time::Instant;

use crate::bim::wall::WallCache;
use crate::theory::table::DeltaTable;

use super::collision::{CollisionError, CollisionReport, CollisionRun, LiftCache, Pair};
use super::lift::Orientation;
use super::{Fidelity, Tier};

/// One table to build.
#[derive(Debug, Clone, PartialEq)]
pub struct TableRun {
    /// The bodies.
    pub pair: Pair,
    /// Channel height, in a.
    pub lz: f64,
    /// Capillary number.
    pub ca: f64,
    /// The numerical tier's name.
    pub fidelity: Fidelity,
    /// Its parameters.
    pub tier: Tier,
    /// The near-center body's starting heights.
    pub z0: Vec<f64>,
    /// Lateral offsets (the table's `dy` axis).
    pub dy: Vec<f64>,
    /// Height offsets (the table's `dz` axis).
    pub dz: Vec<f64>,
    /// The table's `z` axis (default: `z0`).
    pub z: Option<Vec<f64>>,
    /// Starting separation along the flow (`None`: the scene's).
    pub dx: Option<f64>,
    /// Separation at which each run stops (`None`: the scene's).
    pub dx_end: Option<f64>,
    /// The sphere's radius in a, pairs cs and sc (`None`: the scene's).
    pub sphere_radius: Option<f64>,
    /// Each red blood cell's orientation at release, and its lone lift's.
    pub orientation: Orientation,
    /// Rough contact of a pp pair's platelets, the roughness height in a (`None`: smooth;
    /// [`CollisionRun::roughness`]).
    pub roughness: Option<f64>,
}

/// Why a table was not built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    /// An axis is empty, not finite or not strictly increasing; nothing was run.
    #[error("table: {field}: {reason}")]
    Input {
        /// The axis.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A run of the grid failed (its inputs named).
    #[error("table: run z0 = {z0}, dy = {dy}, dz = {dz}: {source}")]
    Run {
        /// Its start.
        z0: f64,
        /// Its lateral offset.
        dy: f64,
        /// Its height offset.
        dz: f64,
        /// The cause.
        source: CollisionError,
    },
}

/// One run of the grid.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TableEntry {
    /// Start of the near-center body.
    pub z0: f64,
    /// Lateral offset.
    pub dy: f64,
    /// Height offset.
    pub dz: f64,
    /// Its report, without the trajectory.
    pub report: CollisionReport,
}

/// A built table.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TableReport {
    /// The table, in the theory's format.
    pub table: DeltaTable,
    /// Every run, in grid order (z0, then dy, then dz).
    pub runs: Vec<TableEntry>,
    /// Wall-clock seconds in all.
    pub seconds: f64,
}

impl TableRun {
    /// The collision run of one grid point.
    pub fn collision(&self, z0: f64, dy: f64, dz: f64) -> CollisionRun {
        let mut run = CollisionRun::new(self.pair, self.lz, self.ca, z0, dy, dz, self.fidelity);
        run.tier = self.tier;
        if let Some(dx) = self.dx {
            run.dx = dx;
        }
        run.dx_end = self.dx_end;
        if let Some(r) = self.sphere_radius {
            run.sphere_radius = r;
        }
        run.orientation = self.orientation;
        run.roughness = self.roughness;
        run
    }

    fn axes(&self) -> Vec<(&'static str, &[f64])> {
        let z = self.z.as_deref().unwrap_or(&self.z0);
        vec![
            ("z0", &self.z0),
            ("dy", &self.dy),
            ("dz", &self.dz),
            ("z", z),
        ]
    }

    /// Checks the axes and every run's inputs, without running anything.
    ///
    /// # Errors
    /// The first bad axis, or the first grid point whose run would refuse its inputs.
    pub fn validate(&self) -> Result<(), TableError> {
        for (field, axis) in self.axes() {
            let bad = |reason: &str| TableError::Input {
                field: field.into(),
                reason: reason.into(),
            };
            if axis.is_empty() {
                return Err(bad("must not be empty"));
            }
            if axis.iter().any(|v| !v.is_finite()) {
                return Err(bad("must hold finite numbers"));
            }
            if axis.windows(2).any(|w| w[1] <= w[0]) {
                return Err(bad("must be strictly increasing"));
            }
        }
        for &z0 in &self.z0 {
            for &dy in &self.dy {
                for &dz in &self.dz {
                    self.collision(z0, dy, dz)
                        .validate()
                        .map_err(|source| TableError::Run { z0, dy, dz, source })?;
                }
            }
        }
        Ok(())
    }

    /// Runs the grid and builds the table; `progress` is called after each run with (done, total).
    ///
    /// # Errors
    /// Bad input before anything runs; the first run that fails, naming its inputs.
    pub fn run(
        &self,
        walls: &WallCache,
        lifts: &LiftCache,
        progress: &dyn Fn(usize, usize),
    ) -> Result<TableReport, TableError> {
        self.validate()?;
        let start = Instant::now();
        let total = self.z0.len() * self.dy.len() * self.dz.len();
        let mut runs = Vec::with_capacity(total);
        for &z0 in &self.z0 {
            for &dy in &self.dy {
                for &dz in &self.dz {
                    let mut report = self
                        .collision(z0, dy, dz)
                        .run(walls, lifts)
                        .map_err(|source| TableError::Run { z0, dy, dz, source })?;
                    report.trajectory = Vec::new();
                    runs.push(TableEntry { z0, dy, dz, report });
                    progress(runs.len(), total);
                }
            }
        }
        let table = self.regrid(&runs);
        Ok(TableReport {
            table,
            runs,
            seconds: start.elapsed().as_secs_f64(),
        })
    }

    /// The table from the runs (module documentation).
    fn regrid(&self, runs: &[TableEntry]) -> DeltaTable {
        let z = self.z.clone().unwrap_or_else(|| self.z0.clone());
        let outcomes: Vec<PairOutcome> = runs.iter().map(PairOutcome::from).collect();
        regrid(self.lz, &z, &self.dy, &self.dz, &outcomes)
    }
}

/// What the table takes from one collision: its separations, and each body's final height and
/// displacement.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairOutcome {
    /// Lateral offset at the start.
    pub dy: f64,
    /// Height offset at the start.
    pub dz: f64,
    /// The near-center body's final height.
    pub z_final_near_center: f64,
    /// The near-wall body's final height.
    pub z_final_near_wall: f64,
    /// The near-center body's displacement.
    pub delta_near_center: f64,
    /// The near-wall body's displacement.
    pub delta_near_wall: f64,
}

impl From<&TableEntry> for PairOutcome {
    fn from(r: &TableEntry) -> Self {
        let p = &r.report;
        PairOutcome {
            dy: r.dy,
            dz: r.dz,
            z_final_near_center: p.z_final_near_center,
            z_final_near_wall: p.z_final_near_wall,
            delta_near_center: p.delta_near_center,
            delta_near_wall: p.delta_near_wall,
        }
    }
}

/// The theory's table on the axes `z`, `dy`, `dz` from collision outcomes in a channel of height
/// `lz` (module documentation): for each (δy, δz) of the axes, the outcomes with those separations
/// (within 1e-9 relative) give (final distance from the nearer wall, |Δ|) points of each body,
/// interpolated linearly onto `z` and held outside their range. A (δy, δz) without outcomes takes
/// the column of the nearest δz that has some at the same δy (the theory's own rule of holding a
/// table at its edge), and zeros when its δy has none at all.
pub fn regrid(lz: f64, z: &[f64], dy: &[f64], dz: &[f64], outcomes: &[PairOutcome]) -> DeltaTable {
    let from_wall = |h: f64| h.min(lz - h);
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    let mut near_center = vec![vec![vec![0.0; dz.len()]; dy.len()]; z.len()];
    let mut near_wall = near_center.clone();
    for (iy, &y) in dy.iter().enumerate() {
        let has = |d: f64| outcomes.iter().any(|r| same(r.dy, y) && same(r.dz, d));
        let filled: Vec<usize> = (0..dz.len()).filter(|&k| has(dz[k])).collect();
        for (iz, &d) in dz.iter().enumerate() {
            // The column to read: this δz's, or the nearest one's that has outcomes.
            let Some(&source) = filled
                .iter()
                .min_by(|&&a, &&b| (dz[a] - d).abs().total_cmp(&(dz[b] - d).abs()))
            else {
                continue;
            };
            let of_pair = || {
                outcomes
                    .iter()
                    .filter(|r| same(r.dy, y) && same(r.dz, dz[source]))
            };
            let center: Vec<(f64, f64)> = of_pair()
                .map(|r| (from_wall(r.z_final_near_center), r.delta_near_center.abs()))
                .collect();
            let wall: Vec<(f64, f64)> = of_pair()
                .map(|r| (from_wall(r.z_final_near_wall), r.delta_near_wall.abs()))
                .collect();
            for (k, &zk) in z.iter().enumerate() {
                near_center[k][iy][iz] = interpolate(&center, zk);
                near_wall[k][iy][iz] = interpolate(&wall, zk);
            }
        }
    }
    DeltaTable {
        z: z.to_vec(),
        dy: dy.to_vec(),
        dz: dz.to_vec(),
        near_center,
        near_wall,
    }
}

/// The value at `x` of the points (x_i, y_i), linear between them (sorted by x), held at the nearest
/// end outside their range; 0 without points.
fn interpolate(points: &[(f64, f64)], x: f64) -> f64 {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (Some(first), Some(last)) = (p.first(), p.last()) else {
        return 0.0;
    };
    if x <= first.0 {
        return first.1;
    }
    if x >= last.0 {
        return last.1;
    }
    let k = p.partition_point(|q| q.0 < x);
    let (a, b) = (p[k - 1], p[k]);
    if b.0 > a.0 {
        a.1 + (x - a.0) / (b.0 - a.0) * (b.1 - a.1)
    } else {
        b.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A separation without outcomes takes its nearest neighbour's column at the same δy; a δy
    /// without any outcome stays zero.
    #[test]
    fn missing_separations_take_the_nearest_column() {
        let o = |dz: f64, c: f64| PairOutcome {
            dy: 0.0,
            dz,
            z_final_near_center: 4.0,
            z_final_near_wall: 4.0 - dz,
            delta_near_center: c,
            delta_near_wall: -0.5 * c,
        };
        let t = regrid(
            12.0,
            &[4.0],
            &[0.0, 1.0],
            &[0.5, 1.0, 2.0, 3.0],
            &[o(1.0, 0.2), o(3.0, 0.05)],
        );
        assert_eq!(t.near_center[0][0], vec![0.2, 0.2, 0.2, 0.05]);
        assert_eq!(t.near_wall[0][0][0], 0.1);
        assert_eq!(t.near_center[0][1], vec![0.0; 4]);
    }

    #[test]
    fn interpolation_is_linear_inside_and_held_outside() {
        let p = [(3.0, 0.3), (1.0, 0.1), (2.0, 0.4)];
        assert_eq!(interpolate(&p, 0.5), 0.1);
        assert!((interpolate(&p, 1.5) - 0.25).abs() < 1e-15);
        assert!((interpolate(&p, 2.5) - 0.35).abs() < 1e-15);
        assert_eq!(interpolate(&p, 9.0), 0.3);
        assert_eq!(interpolate(&[], 1.0), 0.0);
    }

    /// Bad axes and bad grid points are refused before anything runs; a grid wholly beyond the
    /// cutoff builds a table of zeros without running.
    #[test]
    fn axes_are_checked_and_pairs_beyond_the_cutoff_are_zero() {
        let base = TableRun {
            pair: Pair::Cc,
            lz: 12.0,
            ca: 1.0,
            fidelity: Fidelity::Draft,
            tier: Fidelity::Draft.tier(),
            z0: vec![5.0, 6.0],
            dy: vec![0.0],
            dz: vec![3.5],
            z: None,
            dx: None,
            dx_end: None,
            sphere_radius: None,
            orientation: Orientation::Vorticity,
            roughness: None,
        };
        let walls = WallCache::new();
        let lifts = LiftCache::new();
        for (run, field) in [
            (
                TableRun {
                    z0: vec![6.0, 5.0],
                    ..base.clone()
                },
                "z0",
            ),
            (
                TableRun {
                    dy: vec![],
                    ..base.clone()
                },
                "dy",
            ),
            (
                TableRun {
                    z: Some(vec![f64::NAN]),
                    ..base.clone()
                },
                "z",
            ),
        ] {
            match run.run(&walls, &lifts, &|_, _| {}) {
                Err(TableError::Input { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: {other:?}"),
            }
        }
        match (TableRun {
            dz: vec![4.0],
            ..base.clone()
        })
        .run(&walls, &lifts, &|_, _| {})
        {
            Err(TableError::Run {
                z0,
                source: CollisionError::Input { field, .. },
                ..
            }) => {
                assert_eq!((z0, field), (5.0, "dz"));
            }
            other => panic!("{other:?}"),
        }
        // A roughness is checked as each run's is: refused for a pair with a cell and out of
        // (0, 0.1] for platelets, naming the field, before anything runs.
        for (pair, roughness) in [(Pair::Cc, 0.05), (Pair::Pp, 0.0), (Pair::Pp, 0.2)] {
            match (TableRun {
                pair,
                roughness: Some(roughness),
                ..base.clone()
            })
            .run(&walls, &lifts, &|_, _| {})
            {
                Err(TableError::Run {
                    source: CollisionError::Input { field, .. },
                    ..
                }) => assert_eq!(field, "roughness", "{pair:?} at {roughness}"),
                other => panic!("{pair:?} at {roughness}: {other:?}"),
            }
        }
        let calls = std::cell::Cell::new(0);
        let report = base
            .run(&walls, &lifts, &|_, _| calls.set(calls.get() + 1))
            .unwrap();
        assert_eq!(calls.get(), 2);
        assert!(report.runs.iter().all(|r| !r.report.simulated));
        assert_eq!(report.table.near_center, vec![vec![vec![0.0]]; 2]);
        report.table.validate("tables.cc").unwrap();
        assert_eq!(walls.len(), 0, "nothing was simulated");
    }
}
