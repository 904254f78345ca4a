//! hemoflux-core: the numerics of hemoflux.
//!
//! - [`geometry`]: closed triangle meshes of the bodies (icosphere, sphere, ellipsoid, platelet,
//!   Evans–Fung RBC) with their normals, areas, volume, centroid and quality measures.
//! - [`stokes`]: free-space Stokeslet and stresslet, and the Hasimoto–Ewald triply periodic Stokeslet
//!   sum, as a direct reference and as smooth particle-mesh Ewald.
//! - [`bim`]: boundary-integral operators on meshes: quadrature rules (regular, near-singular,
//!   singular), the free-space single-layer operator, rigid bodies by the completed double layer in
//!   free space, periodic boxes and the walled channel, the FFT wall operator, and closed-form
//!   references.
//! - [`membrane`]: in-plane membrane laws (Skalak, neo-Hookean) and their nodal forces on meshes.
//! - [`scene`]: the simulations that produce the theory's inputs: one red blood cell lifting off the
//!   wall, with the fidelity tiers.
//! - [`linalg`]: a dense matrix with LU, and restarted GMRES.
//! - [`theory`]: the flux-balance ("Boltzmann") theory of Qi & Shaqfeh (2017) that turns a lift law and
//!   pair-collision displacement tables into RBC, platelet and sphere concentration profiles.
//!
//! - [`atomic`]: the one file writer (all or nothing, fsync, never through a planted link), used by the
//!   lift cache and by every file the CLI writes.
//!
//! Beyond (de)serializing its own types, the crate's only I/O is the lift cache's files; the service,
//! the CLI and the workers live in `hemoflux-server` and `hemoflux-worker`.
#![warn(missing_docs)]

pub mod atomic;
pub mod bim;
pub mod geometry;
pub mod linalg;
pub mod membrane;
mod par;
pub mod scene;
pub mod stokes;
pub mod theory;

use std::num::NonZeroUsize;

/// The version of the numerics that results carry: the crate's version and the numerics revision
/// after it. The revision is raised by every change that moves an output of a scene by more than
/// round-off (another rule, step, tolerance, default or model), and kept by one that only reorders
/// floating-point sums or computes the same numbers faster; `numerics_revision_tests` fails when a
/// short lift moves, naming this constant. Results and cached lone trajectories of another version
/// are stale: another job identity, recomputed, refused on import (docs/data.md "Solver versions").
pub const SOLVER_VERSION: &str =
    concat!("hemoflux-core ", env!("CARGO_PKG_VERSION"), " numerics 3");
use std::sync::atomic::{AtomicUsize, Ordering};

/// The thread count set by [`set_threads`]; 0 means every available core.
static THREADS: AtomicUsize = AtomicUsize::new(0);

/// Caps the threads the numerics use in this process (the worker's `--threads`); results do not
/// depend on it. `None` restores the default, every available core.
pub fn set_threads(n: Option<NonZeroUsize>) {
    THREADS.store(n.map_or(0, NonZeroUsize::get), Ordering::Relaxed);
}

/// The threads the numerics use: [`set_threads`]'s cap, or every available core.
pub fn threads() -> NonZeroUsize {
    NonZeroUsize::new(THREADS.load(Ordering::Relaxed))
        .unwrap_or_else(|| std::thread::available_parallelism().unwrap_or(NonZeroUsize::MIN))
}

#[cfg(test)]
mod numerics_revision_tests {
    use crate::bim::wall::WallCache;
    use crate::scene::{lift::LiftRun, Fidelity};

    /// A change detector, not a validation: the height after one time unit of the draft lift from
    /// z0 = 2 (19 steps through the channel, the membrane, the particle-mesh sums, the near rules
    /// and the wall) as this revision of the numerics computes it, to 1e-7 a. Round-off moves it by
    /// less: one exponential of the Ewald kernels rounded another way moved it by 1.9e-9 a, through
    /// the iterative solves; revision 1 put the height at t = 1.05 2.2e-5 a higher than revision 2,
    /// and revision 2 the height at t = 1 4.5e-4 a higher than revision 3 (its steps of 0.05 from
    /// the start, against 0.0125 growing to 0.1). When a change
    /// moves it by more, raise the revision in [`crate::SOLVER_VERSION`], say what changed in
    /// docs/data.md "Solver versions", and record the new height here.
    #[test]
    fn a_short_lift_is_where_this_numerics_revision_puts_it() {
        const REVISION: &str = "numerics 3";
        const Z_AFTER_ONE_TIME_UNIT: f64 = 2.001220589264211;
        let mut run = LiftRun::new(12.0, 1.0, 2.0, Fidelity::Draft);
        run.t_max = Some(1.0);
        let report = run.run(&WallCache::new()).expect("the draft lift runs");
        eprintln!(
            "z after t = 1: {:.15}, {} steps",
            report.z_final, report.steps
        );
        assert!(crate::SOLVER_VERSION.ends_with(REVISION));
        assert!(
            (report.z_final - Z_AFTER_ONE_TIME_UNIT).abs() < 1e-7,
            "the numerics moved the lift to {:.15} (recorded {Z_AFTER_ONE_TIME_UNIT:.15}): raise the \
             revision of SOLVER_VERSION and record the change (docs/data.md)",
            report.z_final
        );
    }
}
