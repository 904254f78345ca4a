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
