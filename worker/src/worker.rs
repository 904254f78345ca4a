//! The worker (`hemoflux-worker`, also the demo's child processes): leases jobs
//! from a coordinator over HTTP, runs them with the same code as `hemoflux run`, heartbeats while a
//! job runs, and reports the result with its provenance.
//!
//! SIGTERM (or Ctrl-C) lets the current job finish and be reported, then exits; an idle worker exits at
//! once. Lost connections are retried with exponential backoff; a rejected token is fatal. With
//! `--spool-dir`, a finished job's report is written to disk before it is sent and removed once the
//! coordinator has answered it; a worker starting on that directory sends what an earlier one could
//! not ([`Spool`]).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use hemoflux_jobs::protocol::{
    check_name, is_name_char, now_ms, Lease, Provenance, MESSAGE_LIMIT, NAME_LIMIT,
};
use hemoflux_jobs::spec::{self as jobs, JobFailure};
use reqwest::StatusCode;
use serde_json::{json, Value};

/// The worker's options.
#[derive(Debug, Clone, clap::Args)]
pub struct WorkerArgs {
    /// Coordinator URL.
    #[arg(long, env = "HEMOFLUX_SERVER")]
    pub server: String,
    /// Bearer token, if the coordinator requires one.
    #[arg(long, env = "HEMOFLUX_TOKEN")]
    pub token: Option<String>,
    /// Threads a job may use.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Exit after this many seconds without work (default: never).
    #[arg(long)]
    pub max_idle: Option<f64>,
    /// Name reported with results (default: host and process id).
    #[arg(long)]
    pub name: Option<String>,
    /// Directory for the single-cell lift trajectories that collision jobs subtract, shared by every
    /// worker using it (default: memory only, per process).
    #[arg(long, env = "HEMOFLUX_CACHE_DIR")]
    pub cache_dir: Option<std::path::PathBuf>,
    /// Directory where each finished job's report is kept until the coordinator has answered it, so
    /// that a worker stopped while the coordinator is unreachable loses no result: the next worker
    /// started on the directory sends it first (default: memory only).
    #[arg(long, env = "HEMOFLUX_SPOOL_DIR")]
    pub spool_dir: Option<std::path::PathBuf>,
}

/// The reports a worker has not yet delivered, one file each (`JOB-ATTEMPT.json`: the coordinator's
/// URL, the endpoint and the body), written with the one atomic writer before the first attempt to
/// send and removed after the coordinator's answer, whatever it is (accepted, or refused because the
/// job is done elsewhere, its lease was replaced, or the report is over a day old). A worker starting
/// on the directory sends the reports addressed to its coordinator before it leases anything, each
/// with the same patience as a fresh one ([`REPORT_PATIENCE`]); reports for another coordinator stay.
/// A worker holds one job at a time, so the directory holds at most one report per worker stopped
/// while the coordinator was unreachable.
#[derive(Debug)]
pub struct Spool {
    dir: std::path::PathBuf,
}

impl Spool {
    /// The spool in `dir`, created if missing.
    ///
    /// # Errors
    /// The directory cannot be created.
    pub fn open(dir: &std::path::Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Self { dir: dir.into() })
    }

    /// Keeps a report on disk; its path.
    fn keep(
        &self,
        job_id: &str,
        attempt: i64,
        report: &Value,
    ) -> std::io::Result<std::path::PathBuf> {
        let path = self.dir.join(format!("{job_id}-{attempt}.json"));
        hemoflux_core::atomic::write_file(&path, report.to_string().as_bytes())?;
        Ok(path)
    }

    /// Every report kept, in name order, with its path; a file that is not a report is named in the
    /// log and left alone.
    fn kept(&self) -> std::io::Result<Vec<(std::path::PathBuf, Value)>> {
        let mut paths: Vec<_> = std::fs::read_dir(&self.dir)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        paths.sort();
        Ok(paths
            .into_iter()
            .filter_map(|p| {
                let report = std::fs::read(&p)
                    .ok()
                    .and_then(|b| serde_json::from_slice::<Value>(&b).ok())
                    .filter(|v| v["path"].is_string() && v["body"]["job_id"].is_string());
                if report.is_none() {
                    tracing::warn!(file = %p.display(), "not a kept report; left alone");
                }
                report.map(|r| (p, r))
            })
            .collect())
    }
}

struct Client {
    http: reqwest::Client,
    base: String,
    token: Option<String>,
}

impl Client {
    async fn post(&self, path: &str, body: Value) -> reqwest::Result<reqwest::Response> {
        let mut r = self.http.post(format!("{}{path}", self.base)).json(&body);
        if let Some(t) = &self.token {
            r = r.bearer_auth(t);
        }
        r.send().await
    }
}

/// How long the worker keeps an idle connection to the coordinator for its next request: under the
/// coordinator's header timeout (`Limits::header_timeout`, 10 s by default), which closes a
/// keep-alive connection that long without a request.
pub const IDLE_CONNECTION: Duration = Duration::from_secs(5);

/// How long a worker keeps offering a finished result to an unreachable coordinator: an hour.
pub const REPORT_PATIENCE: Duration = Duration::from_secs(3600);

fn host_name() -> String {
    std::env::var("HOSTNAME")
        .ok()
        .or_else(|| {
            std::fs::read_to_string("/etc/hostname")
                .ok()
                .map(|s| s.trim().to_string())
        })
        .map(|s| {
            // Only what a provenance name may hold (api::check_name), at most its length.
            s.chars()
                .filter(|&c| is_name_char(c))
                .take(NAME_LIMIT - 12)
                .collect::<String>()
        })
        .filter(|s| s.starts_with(|c: char| c.is_ascii_alphanumeric()))
        .unwrap_or_else(|| "unknown".into())
}

/// CPU seconds of the worker process, every thread of it (Linux), or `None`: a job's numerics run on
/// `--threads` threads, and the heartbeat beside them costs next to nothing.
fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Runs a worker until it is stopped (SIGTERM, Ctrl-C) or idle for `max_idle`.
///
/// # Errors
/// Bad options, a rejected token, or a result that could not be reported.
pub fn main(cli: WorkerArgs) -> anyhow::Result<()> {
    hemoflux_jobs::init_logging();
    if cli.threads == 0 {
        bail!("threads: must be ≥ 1");
    }
    // Every option is checked before anything is created or contacted.
    let host = host_name();
    let name = cli
        .name
        .clone()
        .unwrap_or_else(|| format!("{host}-{}", std::process::id()));
    check_name("--name", &name).map_err(|e| anyhow::anyhow!("{e}"))?;
    // The scenes' numerics use this many threads (their results do not depend on it).
    hemoflux_core::set_threads(std::num::NonZeroUsize::new(cli.threads));
    if let Some(dir) = &cli.cache_dir {
        jobs::use_cache_dir(dir)
            .map_err(|e| anyhow::anyhow!("cache_dir: {}: {e}", dir.display()))?;
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(run(cli, host, name))
}

async fn run(cli: WorkerArgs, host: String, name: String) -> anyhow::Result<()> {
    let client = Arc::new(Client {
        // A pooled connection is dropped after IDLE_CONNECTION, before the coordinator's own
        // timeout for a request's headers (10 s) closes it: a heartbeat every 10 s (a third of the
        // default 30 s lease) would otherwise race that close and fail now and then.
        http: reqwest::Client::builder()
            .pool_idle_timeout(IDLE_CONNECTION)
            .build()
            .context("the HTTP client")?,
        base: cli.server.trim_end_matches('/').to_string(),
        token: cli.token.clone(),
    });
    let spool = match &cli.spool_dir {
        Some(dir) => Some(
            Spool::open(dir).map_err(|e| anyhow::anyhow!("spool_dir: {}: {e}", dir.display()))?,
        ),
        None => None,
    };
    if let Some(spool) = &spool {
        send_kept(&client, spool).await?;
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        tokio::spawn(async move {
            let mut term =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
                    .expect("SIGTERM handler");
            tokio::select! {
                _ = term.recv() => {}
                _ = tokio::signal::ctrl_c() => {}
            }
            stop.store(true, Ordering::SeqCst);
        });
    }
    let mut backoff = Duration::from_millis(100);
    let mut idle_since = Instant::now();
    tracing::info!(worker = %name, server = %client.base, "worker started");
    while !stop.load(Ordering::SeqCst) {
        let resp = match client
            .post("/v1/worker/lease", json!({ "worker": name, "host": host }))
            .await
        {
            Ok(r) => r,
            Err(e) => {
                tracing::warn!(error = %e, "coordinator unreachable; retrying in {backoff:?}");
                if cli
                    .max_idle
                    .is_some_and(|m| idle_since.elapsed().as_secs_f64() > m)
                {
                    break;
                }
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(Duration::from_secs(5));
                continue;
            }
        };
        backoff = Duration::from_millis(100);
        match resp.status() {
            StatusCode::NO_CONTENT => {
                if cli
                    .max_idle
                    .is_some_and(|m| idle_since.elapsed().as_secs_f64() > m)
                {
                    tracing::info!("idle for {:?}; exiting", idle_since.elapsed());
                    break;
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            StatusCode::OK => {
                let lease: Lease = resp.json().await.context("reading the lease")?;
                run_one(&client, &name, &host, lease, spool.as_ref()).await?;
                idle_since = Instant::now();
            }
            StatusCode::UNAUTHORIZED => bail!("the coordinator rejected the token"),
            other => {
                tracing::warn!(status = %other, "unexpected answer to a lease request");
                tokio::time::sleep(backoff).await;
            }
        }
    }
    tracing::info!("worker stopped");
    Ok(())
}

/// Sends the reports kept in `spool` for this worker's coordinator, removing each once answered.
async fn send_kept(client: &Client, spool: &Spool) -> anyhow::Result<()> {
    let kept = spool
        .kept()
        .map_err(|e| anyhow::anyhow!("spool_dir: {}: {e}", spool.dir.display()))?;
    for (file, report) in kept {
        if report["server"].as_str() != Some(client.base.as_str()) {
            tracing::info!(file = %file.display(), server = %report["server"], "kept report for another coordinator; left alone");
            continue;
        }
        let job_id = report["body"]["job_id"]
            .as_str()
            .unwrap_or_default()
            .to_string();
        tracing::info!(job = %job_id, file = %file.display(), "sending a kept report");
        let path = report["path"].as_str().unwrap_or_default();
        deliver(client, path, &report["body"], &job_id).await?;
        remove_kept(&file);
    }
    Ok(())
}

/// Removes a delivered report from the spool (a failure is logged: the coordinator answers a report
/// sent twice as a duplicate, and changes nothing).
fn remove_kept(file: &std::path::Path) {
    if let Err(e) = std::fs::remove_file(file) {
        tracing::warn!(file = %file.display(), error = %e, "could not remove a delivered report");
    }
}

/// Sends a report, retrying while the coordinator is unreachable (backoff doubling to 30 s) for up to
/// [`REPORT_PATIENCE`]; any answer ends it (a 409 means the job is done elsewhere).
async fn deliver(client: &Client, path: &str, body: &Value, job_id: &str) -> anyhow::Result<()> {
    let mut backoff = Duration::from_millis(100);
    let since = Instant::now();
    loop {
        match client.post(path, body.clone()).await {
            Ok(r) => {
                tracing::info!(job = %job_id, status = %r.status(), "reported");
                return Ok(());
            }
            Err(e) if since.elapsed() < REPORT_PATIENCE => {
                tracing::warn!(error = %e, "report failed; retrying in {backoff:?}");
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(Duration::from_secs(30));
            }
            Err(e) => bail!(
                "could not report job {job_id} to the coordinator for {REPORT_PATIENCE:?}: {e}"
            ),
        }
    }
}

async fn run_one(
    client: &Arc<Client>,
    name: &str,
    host: &str,
    lease: Lease,
    spool: Option<&Spool>,
) -> anyhow::Result<()> {
    tracing::info!(job = %lease.job_id, attempt = lease.attempt, "running");
    let started_ms = now_ms();
    let spec = lease.spec.clone();
    let job = tokio::task::spawn_blocking(move || {
        let cpu0 = process_cpu_seconds();
        let t0 = Instant::now();
        let out = jobs::execute(&spec);
        let cpu = match (cpu0, process_cpu_seconds()) {
            (Some(a), Some(b)) => b - a,
            _ => t0.elapsed().as_secs_f64(),
        };
        (out, cpu)
    });
    // Heartbeat at a third of the lease while the job runs.
    let beat = {
        let client = client.clone();
        let (job_id, token) = (lease.job_id.clone(), lease.lease_token.clone());
        let period = Duration::from_millis((lease.lease_ms / 3).max(50) as u64);
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(period).await;
                match client
                    .post(
                        "/v1/worker/heartbeat",
                        json!({ "job_id": job_id, "lease_token": token }),
                    )
                    .await
                {
                    Ok(r) if r.status() == StatusCode::CONFLICT => {
                        tracing::warn!("lease lost; the result will be offered late")
                    }
                    Ok(_) => {}
                    Err(e) => tracing::warn!(error = %e, "heartbeat failed"),
                }
            }
        })
    };
    let (outcome, cpu_seconds) = job.await.context("the job thread panicked")?;
    let ended_ms = now_ms();
    let (path, body) = match outcome {
        Ok(output) => (
            "/v1/worker/complete",
            json!({
                "job_id": lease.job_id,
                "lease_token": lease.lease_token,
                "output": output,
                "provenance": Provenance { worker: name.into(), host: host.into(), started_ms, ended_ms, cpu_seconds },
            }),
        ),
        Err(JobFailure { retryable, message }) => (
            "/v1/worker/fail",
            // The coordinator stores at most MESSAGE_LIMIT characters of it.
            json!({ "job_id": lease.job_id, "lease_token": lease.lease_token, "message": message.chars().take(MESSAGE_LIMIT).collect::<String>(), "retryable": retryable }),
        ),
    };
    // On disk first (when spooling), so that the report outlives this process; a spool that cannot
    // be written leaves the report in memory, as without one.
    let kept = spool.and_then(|spool| {
        let report = json!({ "server": client.base, "path": path, "body": body });
        spool
            .keep(&lease.job_id, lease.attempt, &report)
            .map_err(|e| tracing::warn!(error = %e, "could not keep the report on disk"))
            .ok()
    });
    // The heartbeats go on until the report is answered: a worker holding a finished result keeps
    // its lease through a coordinator outage of any length, so the outage counts no crash.
    let delivered = deliver(client, path, &body, &lease.job_id).await;
    beat.abort();
    delivered?;
    if let Some(file) = kept {
        remove_kept(&file);
    }
    Ok(())
}
