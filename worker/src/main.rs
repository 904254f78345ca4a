//! hemoflux-worker: leases sweep jobs from a coordinator over HTTP and runs hemoflux-core scenes.
//!
//! The sweep service (coordinator, store, worker protocol) is not part of this release: the worker
//! refuses to start rather than pretend to work.

use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!("hemoflux-worker: the sweep service is not available in this version of hemoflux");
    ExitCode::from(2)
}
