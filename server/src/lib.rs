//! hemoflux-server: the coordinator of the sweep service (SQLite store, job state machine, HTTP API
//! v1, studies) and the `hemoflux` command line. The job model it shares with the worker (specs,
//! sweeps, identity, execution, the protocol's types) is `hemoflux-jobs`.
//!
//! Owns: HTTP, SQL, the job state machine. Does no numerics beyond calling `hemoflux-core`.

pub mod adaptive;
pub mod api;
pub mod error;
pub mod load;
pub mod profile_output;
pub mod shipped;
pub mod store;
pub mod studies;
pub mod transitions;

pub use api::{router, AppState, Limits};
pub use store::Store;

pub use hemoflux_jobs::{init_logging, init_logging_at};

/// Serves the API on `listener` until the process is stopped, answering only requests addressed to
/// the listener's own address ([`api::own_hosts`]). Studies are checked for completion at
/// start (a study whose last job finished just before a restart is solved now), after every job that
/// ends, and every few seconds.
pub async fn serve(listener: tokio::net::TcpListener, state: AppState) -> std::io::Result<()> {
    let store = state.store.clone();
    // The outage before this start is not the workers' fault (Store::extend_open_leases).
    match store.extend_open_leases(state.lease_ms).await {
        Ok(n) if n > 0 => tracing::info!(leases = n, "open leases extended over the outage"),
        Ok(_) => {}
        Err(e) => tracing::error!(error = %e, "extending open leases"),
    }
    tokio::spawn(async move {
        loop {
            // Reads expire leases only when the writer is free (Store::expire_leases_unless_busy).
            if let Err(e) = store.expire_leases().await {
                tracing::error!(error = %e, "expiring leases");
            }
            if let Err(e) = studies::advance(&store).await {
                tracing::error!(error = %e, "checking studies");
            }
            tokio::time::sleep(std::time::Duration::from_secs(2)).await;
        }
    });
    let hosts = api::own_hosts(listener.local_addr()?);
    let limits = state.limits;
    let app = router(state, hosts);
    let connections = std::sync::Arc::new(tokio::sync::Semaphore::new(limits.max_connections));
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    let mut stop = std::pin::pin!(stop_signal());
    loop {
        let stream = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => stream,
                Err(e) => {
                    // Out of descriptors, say: wait rather than spin.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = &mut stop => break,
        };
        // Beyond the limit a connection is closed at once, before anything is read from it.
        let Ok(permit) = connections.clone().try_acquire_owned() else {
            tracing::warn!(
                limit = limits.max_connections,
                "connection refused: at the limit"
            );
            continue;
        };
        let _ = stream.set_nodelay(true);
        let mut http = hyper::server::conn::http1::Builder::new();
        // The timer bounds the wait for each request's headers, the first and every next one on a
        // kept-alive connection: a slow or idle client is closed after it.
        http.timer(hyper_util::rt::TokioTimer::new())
            .header_read_timeout(limits.header_timeout);
        let conn = http.serve_connection(
            hyper_util::rt::TokioIo::new(stream),
            hyper_util::service::TowerToHyperService::new(app.clone()),
        );
        let conn = graceful.watch(conn);
        tokio::spawn(async move {
            if let Err(e) = conn.await {
                tracing::debug!(error = %e, "connection ended");
            }
            drop(permit);
        });
    }
    drop(listener);
    // In-flight requests finish; a connection that does not within a body timeout is dropped.
    tokio::select! {
        _ = graceful.shutdown() => {}
        _ = tokio::time::sleep(limits.body_timeout) => {
            tracing::warn!("connections still open after the body timeout: dropped");
        }
    }
    tracing::info!("coordinator stopped: in-flight requests finished");
    Ok(())
}

/// SIGTERM or SIGINT: the coordinator stops accepting connections and finishes the requests in
/// flight before it exits (0). Open leases keep their expiry; the next start extends them
/// ([`Store::extend_open_leases`]).
async fn stop_signal() {
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    tokio::select! {
        _ = term => {}
        _ = tokio::signal::ctrl_c() => {}
    }
    tracing::info!("stop signal: finishing in-flight requests");
}
