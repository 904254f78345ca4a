//! hemoflux-server: the sweep service (coordinator, SQLite store, HTTP API v1) and what the `hemoflux`
//! command line shares with the worker (job specs and their execution, the protocol's types).
//!
//! Owns: HTTP, SQL, the job state machine. Does no numerics beyond calling `hemoflux-core`.

pub mod api;
pub mod error;
pub mod jobs;
pub mod load;
pub mod store;
pub mod transitions;

pub use api::{router, AppState};
pub use store::Store;

/// Serves the API on `listener` until the process is stopped.
pub async fn serve(listener: tokio::net::TcpListener, state: AppState) -> std::io::Result<()> {
    axum::serve(listener, router(state)).await
}
