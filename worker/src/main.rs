//! hemoflux-worker: leases jobs from a coordinator over HTTP, runs them with the same code as
//! `hemoflux run`, heartbeats while a job runs, and reports the result with its provenance
//! ([`worker`]).
//!
//! SIGTERM (or Ctrl-C) lets the current job finish and be reported, then exits; an idle worker exits at
//! once. Lost connections are retried with exponential backoff; a rejected token is fatal.

use clap::Parser;

mod worker;

#[derive(Debug, Parser)]
#[command(
    name = "hemoflux-worker",
    version,
    about = "Run hemoflux sweep jobs leased from a coordinator"
)]
struct Cli {
    #[command(flatten)]
    args: worker::WorkerArgs,
}

fn main() -> anyhow::Result<()> {
    worker::main(Cli::parse().args)
}
