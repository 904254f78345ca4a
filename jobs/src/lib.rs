//! hemoflux-jobs: the job model that the coordinator and the worker share, and nothing else of
//! either: job specs, sweep requests and their expansion, a job's identity, its execution in this
//! process ([`spec::execute`], the one code path of `hemoflux run` and the worker), the output check,
//! the worker protocol's types (a lease, a result's provenance, the limits on names), and the one
//! log format of every hemoflux process.
//!
//! No SQL and no HTTP: the worker's build links neither a database nor a server
//! (ARCHITECTURE.md "Crates").

pub mod body;
pub mod field;
pub mod protocol;
pub mod spec;

/// Logs to stderr (level from `RUST_LOG`, default info), in colour only on a terminal: the one log
/// format of every hemoflux process.
pub fn init_logging() {
    init_logging_at("info");
}

/// [`init_logging`] with another default level.
pub fn init_logging_at(default: &str) {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| default.into()),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}
