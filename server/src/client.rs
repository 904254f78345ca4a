//! The service side of the command line: `serve`, and the client commands `submit`, `status`,
//! `results`, `run`.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use clap::Args;
use hemoflux_server::jobs::{self, JobSpec};
use hemoflux_server::{AppState, Store};
use serde_json::Value;

use crate::Failure;

/// Where the coordinator is.
#[derive(Debug, Args)]
pub struct ServerArgs {
    /// Coordinator URL.
    #[arg(long, env = "HEMOFLUX_SERVER", default_value = "http://127.0.0.1:8080")]
    pub server: String,
    /// Bearer token.
    #[arg(long, env = "HEMOFLUX_TOKEN")]
    pub token: Option<String>,
}

fn runtime() -> Result<tokio::runtime::Runtime, Failure> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| Failure {
            code: 1,
            message: format!("starting the runtime: {e}"),
        })
}

fn fail(code: u8, message: impl std::fmt::Display) -> Failure {
    Failure {
        code,
        message: message.to_string(),
    }
}

/// Runs the coordinator until killed.
pub fn serve(
    db: &Path,
    bind: &str,
    token: Option<String>,
    lease_seconds: f64,
    max_attempts: i64,
) -> Result<(), Failure> {
    if !(lease_seconds.is_finite() && lease_seconds > 0.0) {
        return Err(fail(
            2,
            format!("lease_seconds: must be > 0, got {lease_seconds}"),
        ));
    }
    if max_attempts < 1 {
        return Err(fail(2, "max_attempts: must be ≥ 1"));
    }
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    runtime()?.block_on(async {
        let mut store = Store::open(db)
            .await
            .map_err(|e| fail(1, format!("{}: {e:#}", db.display())))?;
        store.max_attempts = max_attempts;
        let listener = tokio::net::TcpListener::bind(bind)
            .await
            .map_err(|e| fail(1, format!("bind {bind}: {e}")))?;
        let addr = listener.local_addr().map_err(|e| fail(1, e))?;
        println!("listening on http://{addr}");
        tracing::info!(%addr, db = %db.display(), "coordinator started");
        let state = AppState {
            store,
            token: token.map(Arc::from),
            lease_ms: (lease_seconds * 1e3) as i64,
        };
        hemoflux_server::serve(listener, state)
            .await
            .map_err(|e| fail(1, e))
    })
}

fn request(server: &ServerArgs, method: reqwest::Method, path: &str) -> reqwest::RequestBuilder {
    let client = reqwest::Client::new();
    let mut r = client.request(
        method,
        format!("{}{path}", server.server.trim_end_matches('/')),
    );
    if let Some(t) = &server.token {
        r = r.bearer_auth(t);
    }
    r
}

async fn json_or_fail(resp: reqwest::Response) -> Result<Value, Failure> {
    let status = resp.status();
    let body: Value = resp.json().await.unwrap_or(Value::Null);
    if status.is_success() {
        Ok(body)
    } else {
        let code = if status.is_client_error() { 2 } else { 1 };
        Err(fail(
            code,
            body.get("error")
                .and_then(Value::as_str)
                .unwrap_or(status.as_str())
                .to_string(),
        ))
    }
}

/// `hemoflux submit FILE`.
pub fn submit(file: &Path, server: &ServerArgs) -> Result<(), Failure> {
    let body = std::fs::read(file).map_err(|e| fail(2, format!("{}: {e}", file.display())))?;
    runtime()?.block_on(async {
        let resp = request(server, reqwest::Method::POST, "/v1/sweeps")
            .header("content-type", "application/json")
            .body(body)
            .send()
            .await
            .map_err(|e| fail(1, format!("{}: {e}", server.server)))?;
        let v = json_or_fail(resp).await?;
        println!("{v}");
        Ok(())
    })
}

/// `hemoflux status ID [--watch]`.
pub fn status(id: i64, watch: bool, server: &ServerArgs) -> Result<(), Failure> {
    runtime()?.block_on(async {
        let get = || async {
            let resp = request(server, reqwest::Method::GET, &format!("/v1/sweeps/{id}"))
                .send()
                .await
                .map_err(|e| fail(1, format!("{}: {e}", server.server)))?;
            json_or_fail(resp).await
        };
        if !watch {
            println!("{}", get().await?);
            return Ok(());
        }
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} jobs {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        loop {
            let v = get().await?;
            let counts = &v["counts"];
            let n = |k: &str| counts[k].as_u64().unwrap_or(0);
            bar.set_length(v["total"].as_u64().unwrap_or(0));
            bar.set_position(n("done") + n("failed") + n("cancelled"));
            bar.set_message(format!("({} running, {} failed)", n("leased"), n("failed")));
            if v["complete"].as_bool() == Some(true) {
                bar.finish();
                println!("{v}");
                return Ok(());
            }
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
    })
}

/// `hemoflux results ID --format csv|json`.
pub fn results(id: i64, format: &str, server: &ServerArgs) -> Result<(), Failure> {
    if format != "csv" && format != "json" {
        return Err(fail(
            2,
            format!("format: expected csv or json, got {format}"),
        ));
    }
    runtime()?.block_on(async {
        let resp = request(
            server,
            reqwest::Method::GET,
            &format!("/v1/sweeps/{id}/results?format={format}"),
        )
        .send()
        .await
        .map_err(|e| fail(1, format!("{}: {e}", server.server)))?;
        if format == "csv" && resp.status().is_success() {
            print!("{}", resp.text().await.map_err(|e| fail(1, e))?);
            return Ok(());
        }
        println!("{}", json_or_fail(resp).await?);
        Ok(())
    })
}

/// `hemoflux run …`: the same code path as a worker's.
pub fn run_job(spec: &JobSpec) -> Result<(), Failure> {
    if let JobSpec::Probe { work, .. } = spec {
        if !(work.is_finite() && *work > 0.0 && *work <= 1e4) {
            return Err(fail(2, format!("work: must lie in (0, 10000], got {work}")));
        }
    }
    match jobs::execute(spec) {
        Ok(out) => {
            println!("{out}");
            Ok(())
        }
        Err(e) => Err(fail(1, e.message)),
    }
}

/// `hemoflux bench protocol`: coordinator and clients in this process, talking HTTP over loopback.
pub fn bench_protocol(cycles: usize, connections: usize) -> Result<(), Failure> {
    if cycles == 0 || cycles > jobs::MAX_SWEEP_JOBS || connections == 0 {
        return Err(fail(
            2,
            format!("cycles: 1 to {}, connections ≥ 1", jobs::MAX_SWEEP_JOBS),
        ));
    }
    runtime()?.block_on(async {
        let dir = std::env::temp_dir().join(format!("hemoflux-bench-{}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| fail(1, e))?;
        let db = dir.join("bench.sqlite");
        let store = Store::open(&db).await.map_err(|e| fail(1, format!("{e:#}")))?;
        let request = jobs::SweepRequest::from_json(
            serde_json::json!({"kind": "probe", "work": [1e-6], "seed": {"from": 0, "to": cycles - 1, "step": 1}}).to_string().as_bytes(),
        )
        .map_err(|e| fail(1, e))?;
        let specs = request.expand().map_err(|e| fail(1, e))?;
        store.submit(&request, &specs).await.map_err(|e| fail(1, e))?;
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.map_err(|e| fail(1, e))?;
        let url = format!("http://{}", listener.local_addr().map_err(|e| fail(1, e))?);
        let state = AppState { store, token: None, lease_ms: 30_000 };
        tokio::spawn(hemoflux_server::serve(listener, state));
        let report = hemoflux_server::load::drive(&url, None, connections).await.map_err(|e| fail(1, e))?;
        let _ = std::fs::remove_dir_all(&dir);
        println!("| cycles | connections | seconds | cycles/s | p50 ms | p99 ms |");
        println!("|---|---|---|---|---|---|");
        println!(
            "| {} | {connections} | {:.2} | {:.0} | {:.2} | {:.2} |",
            report.cycles,
            report.seconds,
            report.throughput(),
            1e3 * report.quantile(0.5),
            1e3 * report.quantile(0.99)
        );
        if report.cycles != cycles {
            return Err(fail(1, format!("{} of {cycles} cycles completed", report.cycles)));
        }
        Ok(())
    })
}
