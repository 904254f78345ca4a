//! The single-cell lift trajectories that collisions subtract (seed §II.D), computed once per
//! (L_z, Ca, start, tier) and reused: in memory by every collision of a process, and, with a cache
//! directory, on disk by every process that shares it (the workers of one machine or file system).
//!
//! A stored trajectory is a JSON file `lift-<hash>.json` holding its full key, the solver version
//! ([`crate::SOLVER_VERSION`]), why the run stopped, and the samples' times and heights as the bits
//! of their f64 values (so a trajectory read back gives bitwise the result of the one computed). Files are written to a
//! temporary name and renamed, so a reader never sees a partial one; a file that cannot be read or
//! does not match its key is ignored and recomputed, and one that cannot be written is left to the
//! next process to compute.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use crate::bim::wall::{WallCache, WallError};
use crate::geometry::mesh::TriMesh;
use crate::geometry::shapes::{platelet, sphere};
use crate::stokes::PeriodicBox;

use super::lift::{LiftError, LiftRun, LiftStop, DEFAULT_LATERAL, SAMPLE_INTERVAL};
use super::rigid::{lone_trajectory, RigidFailure, RIGID_SOLVE_TOLERANCE, RIGID_XI};
use super::Tier;

/// The first word of a lone platelet's key (a lift's key is shorter and has no such word).
const PLATELET_TAG: u64 = u64::from_le_bytes(*b"platelet");
const SPHERE_TAG: u64 = u64::from_le_bytes(*b"sphere\0\0");

/// A rigid body whose lone trajectory a collision subtracts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RigidBody {
    /// A platelet released with its axis tilted by `tilt` radians from z about +y, z toward x
    /// (0: flat).
    Platelet {
        /// The tilt in radians.
        tilt: f64,
    },
    /// A sphere of this radius, in a.
    Sphere {
        /// Radius in a.
        radius: f64,
    },
}

/// Why a lone platelet's reference trajectory could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// The cache's lock.
    #[error("{0}")]
    Cache(#[from] LiftError),
    /// The wall could not be built.
    #[error("{0}")]
    Wall(#[from] WallError),
    /// The box or the mesh could not be set up.
    #[error("setup: {0}")]
    Setup(String),
    /// The run failed.
    #[error("{0}")]
    Run(#[from] RigidFailure),
}

/// A lift trajectory computed for a collision runs this many times the collision's duration, so
/// that the other collisions from the same start (whose durations differ a little) find it in the
/// cache.
pub const LIFT_MARGIN: f64 = 1.25;

/// Why a run stopped, and its samples.
#[derive(Debug, Clone, PartialEq)]
struct Trajectory {
    stop: LiftStop,
    t: Vec<f64>,
    z: Vec<f64>,
}

/// The file form of a [`Trajectory`].
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct Stored {
    version: String,
    key: Vec<u64>,
    stop: LiftStop,
    t: Vec<u64>,
    z: Vec<u64>,
}

/// The lift trajectories of a process (module documentation).
#[derive(Debug, Default)]
pub struct LiftCache {
    runs: Mutex<HashMap<Vec<u64>, Arc<Trajectory>>>,
    dir: Option<PathBuf>,
}

impl LiftCache {
    /// An empty cache in memory only.
    pub fn new() -> Self {
        Self::default()
    }

    /// A cache that also reads and writes the trajectories in `dir` (created if missing).
    ///
    /// # Errors
    /// The directory cannot be created.
    pub fn with_dir(dir: &Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(LiftCache {
            runs: Mutex::default(),
            dir: Some(dir.to_path_buf()),
        })
    }

    /// Trajectories held in memory.
    pub fn len(&self) -> usize {
        self.runs.lock().map_or(0, |r| r.len())
    }

    /// Whether none is held in memory.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn key(run: &LiftRun) -> Vec<u64> {
        let t = &run.tier;
        let mut key: Vec<u64> = [
            run.lz,
            run.ca,
            run.z0,
            t.wall_spacing,
            t.tolerance,
            t.cfl,
            t.dt,
        ]
        .map(f64::to_bits)
        .to_vec();
        key.push(u64::from(t.level));
        key.push(t.bending as u64);
        key.push(run.orientation as u64);
        key
    }

    /// The height at time `t` of one RBC released as `release` says (its channel, capillary
    /// number, start, tier and orientation; its stopping rules are replaced), and the seconds
    /// spent computing it (0 when cached). A trajectory shorter than `t` is recomputed, to
    /// [`LIFT_MARGIN`] times `t`; between samples the height is interpolated linearly. On the
    /// centerline the lift vanishes by symmetry and the cell stays.
    ///
    /// # Errors
    /// What the lift run returns.
    pub fn height_at(
        &self,
        walls: &WallCache,
        release: &LiftRun,
        t: f64,
    ) -> Result<(f64, f64), LiftError> {
        if release.z0 >= 0.5 * release.lz {
            return Ok((release.z0, 0.0));
        }
        let run = LiftRun {
            // Stopped by time, or on reaching the centerline, where it stays.
            z_stop: Some(0.5 * release.lz),
            t_star_max: 1e4,
            t_max: Some(LIFT_MARGIN * t),
            fit_z_max: None,
            ..*release
        };
        let key = Self::key(&run);
        self.cached(key, t, |_| {
            let report = run.run(walls)?;
            Ok(Trajectory {
                stop: report.stop,
                t: report.trajectory.iter().map(|s| s.t).collect(),
                z: report.trajectory.iter().map(|s| s.z).collect(),
            })
        })
    }

    /// The centroid height at time `t` of one rigid body (a platelet released flat, axis along z,
    /// then tilted by `tilt` radians about +y, the z axis toward x; or a sphere) with its centroid
    /// at `z0`, alone in the channel of height `lz` (the collision scenes' release), and the seconds
    /// spent computing it (0 when cached); computed to [`LIFT_MARGIN`] times `t` like a lift.
    ///
    /// # Errors
    /// The wall, the mesh or the run failed.
    pub fn rigid_height_at(
        &self,
        walls: &WallCache,
        lz: f64,
        z0: f64,
        tier: Tier,
        t: f64,
        body: RigidBody,
    ) -> Result<(f64, f64), ReferenceError> {
        let mut key: Vec<u64> = match body {
            RigidBody::Platelet { .. } => vec![PLATELET_TAG],
            RigidBody::Sphere { radius } => vec![SPHERE_TAG, radius.to_bits()],
        };
        key.extend([
            lz.to_bits(),
            z0.to_bits(),
            tier.wall_spacing.to_bits(),
            tier.tolerance.to_bits(),
            tier.dt.to_bits(),
            u64::from(tier.level),
            RIGID_XI.to_bits(),
            RIGID_SOLVE_TOLERANCE.to_bits(),
        ]);
        // A flat release keeps the key it had before releases could be tilted.
        let tilt = match body {
            RigidBody::Platelet { tilt } => tilt,
            RigidBody::Sphere { .. } => 0.0,
        };
        if tilt != 0.0 {
            key.push(tilt.to_bits());
        }
        self.cached(key, t, |t_max| {
            let [lx, ly] = DEFAULT_LATERAL;
            let bx =
                PeriodicBox::new([lx, ly, lz]).map_err(|e| ReferenceError::Setup(e.to_string()))?;
            let wall = walls.get(bx, tier.wall_spacing, tier.tolerance.min(1e-6))?;
            let mesh = match body {
                RigidBody::Platelet { .. } => platelet(tier.level),
                RigidBody::Sphere { radius } => sphere(tier.level, radius),
            }
            .and_then(|m| tilted(m, tilt))
            .map_err(|e| ReferenceError::Setup(e.to_string()))?
            .translated([0.5 * lx, 0.5 * ly, z0]);
            let (t, z) = lone_trajectory(wall, &tier, &mesh, t_max, SAMPLE_INTERVAL)?;
            Ok(Trajectory {
                stop: LiftStop::Time,
                t,
                z,
            })
        })
    }

    /// The trajectory under `key` if one held in memory or on disk reaches `t`, else the one
    /// `compute` returns when run to [`LIFT_MARGIN`] × `t`; its height at `t` and the seconds spent.
    fn cached<E: From<LiftError>>(
        &self,
        key: Vec<u64>,
        t: f64,
        compute: impl FnOnce(f64) -> Result<Trajectory, E>,
    ) -> Result<(f64, f64), E> {
        let poisoned = || LiftError::Input {
            field: "cache",
            reason: "poisoned by a panic in another thread".into(),
        };
        let held = self.runs.lock().map_err(|_| poisoned())?.get(&key).cloned();
        let held = held.or_else(|| self.read(&key).map(Arc::new));
        if let Some(traj) = held {
            if let Some(z) = traj.height(t) {
                self.runs.lock().map_err(|_| poisoned())?.insert(key, traj);
                return Ok((z, 0.0));
            }
        }
        let start = Instant::now();
        let traj = compute(LIFT_MARGIN * t)?;
        let z = traj
            .height(t)
            .or_else(|| traj.z.last().copied())
            .ok_or_else(|| LiftError::Input {
                field: "cache",
                reason: "the reference run returned no samples".into(),
            })?;
        self.write(&key, &traj);
        self.runs
            .lock()
            .map_err(|_| poisoned())?
            .insert(key, Arc::new(traj));
        Ok((z, start.elapsed().as_secs_f64()))
    }

    fn path(&self, key: &[u64]) -> Option<PathBuf> {
        // FNV-1a over the key's bytes names the file; the file holds the key itself.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in key.iter().flat_map(|k| k.to_le_bytes()) {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
        self.dir.as_ref().map(|d| {
            let kind = match key.first() {
                Some(&PLATELET_TAG) => "platelet",
                Some(&SPHERE_TAG) => "sphere",
                _ => "lift",
            };
            d.join(format!("{kind}-{h:016x}.json"))
        })
    }

    fn read(&self, key: &[u64]) -> Option<Trajectory> {
        let text = std::fs::read_to_string(self.path(key)?).ok()?;
        let s: Stored = serde_json::from_str(&text).ok()?;
        (s.key == key && s.version == crate::SOLVER_VERSION && s.t.len() == s.z.len()).then(|| {
            Trajectory {
                stop: s.stop,
                t: s.t.into_iter().map(f64::from_bits).collect(),
                z: s.z.into_iter().map(f64::from_bits).collect(),
            }
        })
    }

    fn write(&self, key: &[u64], traj: &Trajectory) {
        let Some(path) = self.path(key) else { return };
        let stored = Stored {
            version: crate::SOLVER_VERSION.into(),
            key: key.to_vec(),
            stop: traj.stop,
            t: traj.t.iter().map(|x| x.to_bits()).collect(),
            z: traj.z.iter().map(|x| x.to_bits()).collect(),
        };
        let Ok(text) = serde_json::to_string(&stored) else {
            return;
        };
        // A cache that cannot be written is only slower: the run goes on.
        let _ = crate::atomic::write_file(&path, text.as_bytes());
    }
}

impl Trajectory {
    /// The height at `t` (linear between samples), `None` beyond the end — unless the run stopped at
    /// the centerline, where the cell stays.
    fn height(&self, t: f64) -> Option<f64> {
        let (&t_end, &z_end) = (self.t.last()?, self.z.last()?);
        if t > t_end {
            return (self.stop == LiftStop::Height).then_some(z_end);
        }
        let k = self.t.partition_point(|&s| s < t);
        if k == 0 {
            return Some(self.z[0]);
        }
        let (ta, tb) = (self.t[k - 1], self.t[k]);
        let w = if tb > ta { (t - ta) / (tb - ta) } else { 1.0 };
        Some(self.z[k - 1] + w * (self.z[k] - self.z[k - 1]))
    }
}

/// The rotation of a mesh by `theta` about +y: (x, z) ↦ (x cos θ + z sin θ, −x sin θ + z cos θ), so
/// that the z axis turns toward x.
pub(crate) fn tilted(mesh: TriMesh, theta: f64) -> Result<TriMesh, crate::geometry::GeometryError> {
    if theta == 0.0 {
        return Ok(mesh);
    }
    let (s, c) = theta.sin_cos();
    mesh.mapped(|[x, y, z]| [c * x + s * z, y, -s * x + c * z])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::lift::Orientation;
    use crate::scene::Fidelity;

    /// The trajectory is read between its samples, and past its end only at the centerline.
    #[test]
    fn heights_between_samples() {
        let traj = |stop| Trajectory {
            stop,
            t: vec![0.0, 0.25, 0.5],
            z: vec![2.0, 2.1, 2.3],
        };
        let at = |t: f64, stop| traj(stop).height(t);
        assert_eq!(at(0.0, LiftStop::Time), Some(2.0));
        assert!((at(0.375, LiftStop::Time).unwrap() - 2.2).abs() < 1e-12);
        assert_eq!(at(0.5, LiftStop::Time), Some(2.3));
        assert_eq!(at(0.6, LiftStop::Time), None);
        assert_eq!(at(0.6, LiftStop::Height), Some(2.3));
    }

    /// A trajectory computed by one cache is read back bitwise by another on the same directory,
    /// without running; a corrupt file is ignored.
    #[test]
    fn a_second_process_reads_the_trajectory_from_disk() {
        let dir = std::env::temp_dir().join(format!("hemoflux-lift-cache-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let walls = WallCache::new();
        let release = LiftRun::new(12.0, 1.0, 2.0, Fidelity::Draft);
        let first = LiftCache::with_dir(&dir).unwrap();
        let (z, seconds) = first.height_at(&walls, &release, 0.3).unwrap();
        assert!(seconds > 0.0 && z > 1.9 && z < 2.1, "{z}");
        let files: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(files.len(), 1, "one file, no temporary left");
        let second = LiftCache::with_dir(&dir).unwrap();
        let (again, seconds) = second.height_at(&walls, &release, 0.3).unwrap();
        assert_eq!((again.to_bits(), seconds), (z.to_bits(), 0.0));
        let path = files[0].as_ref().unwrap().path();
        std::fs::write(&path, "{ not json").unwrap();
        let third = LiftCache::with_dir(&dir).unwrap();
        let (recomputed, seconds) = third.height_at(&walls, &release, 0.3).unwrap();
        assert_eq!(recomputed.to_bits(), z.to_bits());
        assert!(seconds > 0.0, "the corrupt file was recomputed");
        // The same start lying flat is another trajectory, kept beside the first.
        let flat = LiftRun {
            orientation: Orientation::WallNormal,
            ..release
        };
        let (z_flat, seconds) = third.height_at(&walls, &flat, 0.3).unwrap();
        assert!(seconds > 0.0 && z_flat != z, "{z_flat} {z}");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
