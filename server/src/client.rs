//! The service side of the command line: `serve`, and the client commands `submit`, `status`,
//! `results`, `run`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use clap::Args;
use hemoflux_jobs::spec::{self as jobs, JobSpec};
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

/// `hemoflux export`: the store's results as JSON Lines into `out` (atomically).
pub fn export(db: &Path, study: Option<i64>, out: &Path) -> Result<(), Failure> {
    if !db.is_file() {
        return Err(fail(
            2,
            format!("--db: {} is not a database file", db.display()),
        ));
    }
    runtime()?.block_on(async {
        let store = Store::open(db)
            .await
            .map_err(|e| fail(1, format!("{}: {e:#}", db.display())))?;
        let results = store.export_results(study).await.map_err(|e| fail(1, e))?;
        if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent)
                .map_err(|e| fail(1, format!("{}: {e}", parent.display())))?;
        }
        hemoflux_core::atomic::write_file(
            out,
            hemoflux_server::shipped::to_lines(&results).as_bytes(),
        )
        .map_err(|e| fail(1, format!("{}: {e}", out.display())))?;
        println!("wrote {} results to {}", results.len(), out.display());
        Ok(())
    })
}

/// `hemoflux import`: every verified result under `dir` into the store at `db`, or nothing.
pub fn import(dir: &Path, db: &Path) -> Result<(), Failure> {
    let files = hemoflux_server::shipped::read_dir(dir).map_err(|e| fail(2, e))?;
    let results: Vec<_> = files.into_iter().flat_map(|(_, r)| r).collect();
    runtime()?.block_on(async {
        let store = Store::open(db)
            .await
            .map_err(|e| fail(1, format!("{}: {e:#}", db.display())))?;
        let (stored, present) = store
            .import_results(&results)
            .await
            .map_err(|e| fail(1, e))?;
        println!(
            "{} results read: {stored} stored, {present} already in {}",
            results.len(),
            db.display()
        );
        Ok(())
    })
}

/// The accepted `--header-timeout` and `--body-timeout`, in seconds.
pub const TIMEOUT_SECONDS: (f64, f64) = (0.1, 3600.0);

/// The range of `--read-rate-mb`, MB/s.
pub const READ_RATE_MB: (f64, f64) = (0.1, 10_000.0);

/// `--read-rate-mb` in bytes a second, or exit 2 naming it outside [`READ_RATE_MB`].
fn read_rate(read_rate_mb: f64) -> Result<f64, Failure> {
    let (lo, hi) = READ_RATE_MB;
    if !(read_rate_mb.is_finite() && (lo..=hi).contains(&read_rate_mb)) {
        return Err(fail(
            2,
            format!("read_rate_mb: must be between {lo} and {hi} MB/s, got {read_rate_mb}"),
        ));
    }
    Ok(read_rate_mb * 1e6)
}

/// The most `--max-connections` a coordinator takes (each holds a descriptor).
pub const MAX_CONNECTIONS: usize = 65_536;

/// The accepted `--lease-seconds`: from a tenth of a second (workers heartbeat at a third of it, at
/// least every 50 ms) to a day; a lease in milliseconds then fits the store's clock arithmetic.
pub const LEASE_SECONDS: (f64, f64) = (0.1, 86_400.0);

/// How the coordinator guards its writes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TokenChoice {
    /// The token given (`--token`, `HEMOFLUX_TOKEN`).
    Given(String),
    /// The admin token kept beside the database ([`admin_token`]).
    Admin,
    /// None (`--insecure-no-token`, loopback only).
    None,
}

impl TokenChoice {
    /// The choice the flags make.
    pub fn from_flags(token: Option<String>, insecure_no_token: bool) -> Self {
        match (token, insecure_no_token) {
            (Some(t), _) => Self::Given(t),
            (None, true) => Self::None,
            (None, false) => Self::Admin,
        }
    }
}

/// The file beside `db` that holds its coordinator's admin token: `DB.token`.
pub fn token_path(db: &Path) -> PathBuf {
    let mut name = db.as_os_str().to_owned();
    name.push(".token");
    PathBuf::from(name)
}

/// A fresh token: 32 bytes of the system's randomness, in hex.
fn random_token() -> std::io::Result<String> {
    use std::io::Read;
    let mut bytes = [0u8; 32];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// The admin token of the coordinator on `db` ([`token_path`]), and whether this call created it.
/// Created at first start, readable by its owner only (mode 0600, written whole and flushed before
/// it is used); read back at every later start. A file that is not a token, or that others may read,
/// is refused naming it.
///
/// # Errors
/// The file cannot be created or read, or is refused.
pub fn admin_token(db: &Path) -> Result<(String, bool), Failure> {
    use std::io::Write;
    use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
    let path = token_path(db);
    let named = |e: &dyn std::fmt::Display| fail(1, format!("admin token {}: {e}", path.display()));
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&path)
    {
        Ok(mut file) => {
            let token = random_token().map_err(|e| named(&e))?;
            file.write_all(format!("{token}\n").as_bytes())
                .and_then(|()| file.sync_all())
                .map_err(|e| named(&e))?;
            Ok((token, true))
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            let meta = std::fs::symlink_metadata(&path).map_err(|e| named(&e))?;
            if !meta.file_type().is_file() {
                return Err(named(&"not a regular file"));
            }
            if meta.permissions().mode() & 0o077 != 0 {
                return Err(named(&format!(
                    "mode {:o} lets others read it; chmod 600 it",
                    meta.permissions().mode() & 0o777
                )));
            }
            let text = std::fs::read_to_string(&path).map_err(|e| named(&e))?;
            let token = text.trim();
            if token.len() != 64 || !token.bytes().all(|b| b.is_ascii_hexdigit()) {
                return Err(named(
                    &"not a token (remove it, and a new one is made at the next start)",
                ));
            }
            Ok((token.to_string(), false))
        }
        Err(e) => Err(named(&e)),
    }
}

/// Runs the coordinator until killed.
#[allow(clippy::too_many_arguments)]
pub fn serve(
    db: &Path,
    bind: &str,
    token: TokenChoice,
    lease_seconds: f64,
    max_attempts: i64,
    header_timeout: f64,
    body_timeout: f64,
    max_connections: usize,
    read_rate_mb: f64,
) -> Result<(), Failure> {
    for (field, v) in [
        ("header_timeout", header_timeout),
        ("body_timeout", body_timeout),
    ] {
        let (lo, hi) = TIMEOUT_SECONDS;
        if !(v.is_finite() && (lo..=hi).contains(&v)) {
            return Err(fail(
                2,
                format!("{field}: must be between {lo} and {hi} s, got {v}"),
            ));
        }
    }
    if !(1..=MAX_CONNECTIONS).contains(&max_connections) {
        return Err(fail(
            2,
            format!(
                "max_connections: must be between 1 and {MAX_CONNECTIONS}, got {max_connections}"
            ),
        ));
    }
    let limits = hemoflux_server::Limits {
        header_timeout: std::time::Duration::from_secs_f64(header_timeout),
        body_timeout: std::time::Duration::from_secs_f64(body_timeout),
        max_connections,
        read_rate: read_rate(read_rate_mb)?,
    };
    let (lo, hi) = LEASE_SECONDS;
    if !(lease_seconds.is_finite() && (lo..=hi).contains(&lease_seconds)) {
        return Err(fail(
            2,
            format!("lease_seconds: must be between {lo} and {hi} s, got {lease_seconds}"),
        ));
    }
    if max_attempts < 1 {
        return Err(fail(2, "max_attempts: must be ≥ 1"));
    }
    if token == TokenChoice::None {
        use std::net::ToSocketAddrs;
        let addrs: Vec<_> = bind
            .to_socket_addrs()
            .map_err(|e| fail(2, format!("bind: {bind}: {e}")))?
            .collect();
        if let Some(open) = addrs.iter().find(|a| !a.ip().is_loopback()) {
            return Err(fail(
                2,
                format!("insecure_no_token: only on a loopback address, not {open}"),
            ));
        }
    }
    hemoflux_server::init_logging();
    runtime()?.block_on(async {
        let mut store = Store::open(db)
            .await
            .map_err(|e| fail(1, format!("{}: {e:#}", db.display())))?;
        store.max_attempts = max_attempts;
        let listener = tokio::net::TcpListener::bind(bind)
            .await
            .map_err(|e| fail(1, format!("bind {bind}: {e}")))?;
        let addr = listener.local_addr().map_err(|e| fail(1, e))?;
        let token = match token {
            TokenChoice::Given(t) => Some(t),
            TokenChoice::None => None,
            TokenChoice::Admin => {
                let (token, created) = admin_token(db)?;
                let path = token_path(db);
                if created {
                    eprintln!(
                        "admin token {token} written to {} (clients and workers: --token or HEMOFLUX_TOKEN)",
                        path.display()
                    );
                } else {
                    eprintln!("admin token in {}", path.display());
                }
                Some(token)
            }
        };
        println!("listening on http://{addr}");
        tracing::info!(%addr, db = %db.display(), "coordinator started");
        let state = AppState {
            store,
            token: token.map(Arc::from),
            lease_ms: (lease_seconds * 1e3).round() as i64,
            limits,
            workers: Default::default(),
            sensitivities: Default::default(),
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
        println!("{}", post_json(server, "/v1/sweeps", body).await?);
        Ok(())
    })
}

/// `hemoflux status ID [--watch]`.
pub fn status(id: i64, watch: bool, server: &ServerArgs) -> Result<(), Failure> {
    runtime()?.block_on(async {
        let path = format!("/v1/sweeps/{id}");
        let get = || get_json(server, &path);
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

/// `hemoflux cancel|retry sweep|study ID`: `POST /v1/{sweeps|studies}/ID/{action}`, its answer
/// printed (the jobs it cancelled or queued again).
pub fn act(what: &str, id: i64, action: &str, server: &ServerArgs) -> Result<(), Failure> {
    let plural = if what == "study" { "studies" } else { "sweeps" };
    runtime()?.block_on(async {
        let v = post_json(server, &format!("/v1/{plural}/{id}/{action}"), "{}").await?;
        println!("{v}");
        Ok(())
    })
}

/// `hemoflux list studies|sweeps`: one page of `GET /v1/studies` or `GET /v1/sweeps`, as a table
/// (one line per entry, the next page's offset below it) or as the JSON answer.
pub fn list(
    what: &str,
    state: Option<&str>,
    offset: i64,
    limit: i64,
    json: bool,
    server: &ServerArgs,
) -> Result<(), Failure> {
    runtime()?.block_on(async {
        if state.is_some() && what != "jobs" {
            return Err(fail(2, "state: only jobs are listed by state"));
        }
        let path = match (what, state) {
            ("workers", _) => "/v1/workers".to_string(),
            ("jobs", Some(st)) => format!("/v1/jobs?state={st}&offset={offset}&limit={limit}"),
            _ => format!("/v1/{what}?offset={offset}&limit={limit}"),
        };
        let v = get_json(server, &path).await?;
        if json {
            println!("{v}");
            return Ok(());
        }
        print!("{}", list_table(what, &v));
        Ok(())
    })
}

/// A cell of `hemoflux list`'s tables: `-` for null, a string as it is, anything else as JSON.
fn cell_text(x: &Value) -> String {
    match x {
        Value::Null => "-".to_string(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// A label in one cell: its first 40 characters, whitespace as spaces.
fn cell_label(x: &Value) -> String {
    match x.as_str() {
        Some(name) => name
            .chars()
            .map(|c| if c.is_whitespace() { ' ' } else { c })
            .take(40)
            .collect(),
        None => "-".to_string(),
    }
}

/// A count of `counts`, 0 when absent.
fn count(c: &Value, k: &str) -> i64 {
    c[k].as_i64().unwrap_or(0)
}

/// The header and a row per worker of `hemoflux list workers`.
fn worker_rows(items: &[Value]) -> Vec<Vec<String>> {
    let mut rows: Vec<Vec<String>> = Vec::new();
    let now = hemoflux_jobs::protocol::now_ms();
    rows.push(
        ["name", "host", "state", "job", "last request"]
            .map(String::from)
            .to_vec(),
    );
    for w in items {
        rows.push(vec![
            cell_text(&w["name"]),
            cell_text(&w["host"]),
            cell_text(&w["state"]),
            w["job"]
                .as_str()
                .map_or("-".into(), |j| j.chars().take(12).collect()),
            w["last_request_ms"].as_i64().map_or("-".into(), |t| {
                format!("{:.1} s ago", (now - t).max(0) as f64 / 1e3)
            }),
        ]);
    }
    rows
}

/// The header and a row per job of `hemoflux list jobs`.
fn job_rows(items: &[Value]) -> Vec<Vec<String>> {
    let mut rows: Vec<Vec<String>> = Vec::new();
    rows.push(
        ["id", "state", "attempts", "worker", "job", "error"]
            .map(String::from)
            .to_vec(),
    );
    for j in items {
        rows.push(vec![
            j["id"].as_str().unwrap_or("?").chars().take(12).collect(),
            cell_text(&j["state"]),
            cell_text(&j["attempts"]),
            cell_text(&j["worker"]),
            cell_text(&j["label"]),
            cell_text(&j["error"]).chars().take(60).collect(),
        ]);
    }
    rows
}

/// The header and a row per study of `hemoflux list studies`.
fn study_rows(items: &[Value]) -> Vec<Vec<String>> {
    let mut rows: Vec<Vec<String>> = Vec::new();
    rows.push(
        [
            "id", "state", "lz", "ca", "fidelity", "ht", "jobs", "done", "running", "queued",
            "failed", "name", "error",
        ]
        .map(String::from)
        .to_vec(),
    );
    for s in items {
        let (r, c) = (&s["request"], &s["counts"]);
        rows.push(vec![
            cell_text(&s["id"]),
            cell_text(&s["state"]),
            cell_text(&r["lz"]),
            cell_text(&r["ca"]),
            cell_text(&r["fidelity"]),
            cell_text(&r["ht"]),
            cell_text(&s["total"]),
            count(c, "done").to_string(),
            count(c, "leased").to_string(),
            count(c, "queued").to_string(),
            count(c, "failed").to_string(),
            cell_label(&r["name"]),
            cell_text(&s["error"]).chars().take(60).collect(),
        ]);
    }
    rows
}

/// The header and a row per sweep of `hemoflux list sweeps`.
fn sweep_rows(items: &[Value]) -> Vec<Vec<String>> {
    let mut rows: Vec<Vec<String>> = Vec::new();
    rows.push(
        [
            "id",
            "kind",
            "state",
            "jobs",
            "done",
            "running",
            "queued",
            "failed",
            "cancelled",
            "name",
        ]
        .map(String::from)
        .to_vec(),
    );
    for s in items {
        let c = &s["counts"];
        let state = if s["cancelled"] == true {
            "cancelled"
        } else if s["complete"] == true {
            "complete"
        } else {
            "running"
        };
        rows.push(vec![
            cell_text(&s["id"]),
            cell_text(&s["kind"]),
            state.to_string(),
            cell_text(&s["total"]),
            count(c, "done").to_string(),
            count(c, "leased").to_string(),
            count(c, "queued").to_string(),
            count(c, "failed").to_string(),
            count(c, "cancelled").to_string(),
            cell_label(&s["request"]["name"]),
        ]);
    }
    rows
}

/// The table `hemoflux list` prints for a listing `v` of `what` (studies, sweeps, jobs or
/// workers).
pub fn list_table(what: &str, v: &Value) -> String {
    let items = v[what].as_array().cloned().unwrap_or_default();
    let rows = match what {
        "workers" => worker_rows(&items),
        "jobs" => job_rows(&items),
        "studies" => study_rows(&items),
        _ => sweep_rows(&items),
    };
    let widths: Vec<usize> = (0..rows[0].len())
        .map(|k| rows.iter().map(|r| r[k].chars().count()).max().unwrap_or(0))
        .collect();
    let mut out = String::new();
    for r in &rows {
        let line: Vec<String> = r
            .iter()
            .zip(&widths)
            .map(|(cell, w)| format!("{cell:<w$}"))
            .collect();
        out.push_str(line.join("  ").trim_end());
        out.push('\n');
    }
    let shown = items.len();
    if what == "workers" {
        out.push_str(&format!(
            "{} busy, {} idle, {} silent\n",
            cell_text(&v["busy"]),
            cell_text(&v["idle"]),
            cell_text(&v["silent"])
        ));
        return out;
    }
    out.push_str(&format!(
        "{shown} of {} {what} from offset {}{}\n",
        cell_text(&v["total"]),
        cell_text(&v["offset"]),
        match v["next"].as_i64() {
            Some(next) => format!("; the next page: --offset {next}"),
            None => String::new(),
        }
    ));
    out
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
        let path = format!("/v1/sweeps/{id}/results?format={format}");
        if format == "csv" {
            print!("{}", get_text(server, &path).await?);
        } else {
            println!("{}", get_json(server, &path).await?);
        }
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
pub fn bench_protocol(
    cycles: usize,
    connections: usize,
    reader: bool,
    read_rate_mb: f64,
) -> Result<(), Failure> {
    if cycles == 0 || cycles > jobs::MAX_SWEEP_JOBS || connections == 0 {
        return Err(fail(
            2,
            format!("cycles: 1 to {}, connections ≥ 1", jobs::MAX_SWEEP_JOBS),
        ));
    }
    let limits = hemoflux_server::Limits {
        read_rate: read_rate(read_rate_mb)?,
        ..Default::default()
    };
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
        let state = AppState {
            store,
            token: None,
            lease_ms: 30_000,
            limits,
            workers: Default::default(),
            sensitivities: Default::default(),
        };
        tokio::spawn(hemoflux_server::serve(listener, state));
        let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let looping = reader.then(|| {
            let (url, done) = (url.clone(), done.clone());
            tokio::spawn(async move {
                let http = reqwest::Client::new();
                let (mut reads, mut bytes) = (0usize, 0usize);
                while !done.load(std::sync::atomic::Ordering::Relaxed) {
                    if let Ok(r) = http.get(format!("{url}/v1/sweeps/1/results")).send().await {
                        bytes += r.bytes().await.map_or(0, |b| b.len());
                        reads += 1;
                    }
                }
                (reads, bytes)
            })
        });
        let report = hemoflux_server::load::drive(&url, None, connections).await.map_err(|e| fail(1, e))?;
        done.store(true, std::sync::atomic::Ordering::Relaxed);
        let reads = match looping {
            Some(t) => Some(t.await.map_err(|e| fail(1, e))?),
            None => None,
        };
        let _ = std::fs::remove_dir_all(&dir);
        println!("| cycles | connections | reader | seconds | cycles/s | p50 ms | p99 ms |");
        println!("|---|---|---|---|---|---|---|");
        println!(
            "| {} | {connections} | {} | {:.2} | {:.0} | {:.2} | {:.2} |",
            report.cycles,
            reads.map_or("none".to_string(), |(n, b)| format!("{n} reads, {:.1} MB", b as f64 / 1e6)),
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

/// POSTs a JSON body; the reply's JSON, or the server's error as a failure.
async fn post_json(
    server: &ServerArgs,
    path: &str,
    body: impl Into<reqwest::Body>,
) -> Result<Value, Failure> {
    let resp = request(server, reqwest::Method::POST, path)
        .header("content-type", "application/json")
        .body(body)
        .send()
        .await
        .map_err(|e| fail(1, format!("{}: {e}", server.server)))?;
    json_or_fail(resp).await
}

async fn get_json(server: &ServerArgs, path: &str) -> Result<Value, Failure> {
    let resp = request(server, reqwest::Method::GET, path)
        .send()
        .await
        .map_err(|e| fail(1, format!("{}: {e}", server.server)))?;
    json_or_fail(resp).await
}

async fn get_text(server: &ServerArgs, path: &str) -> Result<String, Failure> {
    let resp = request(server, reqwest::Method::GET, path)
        .send()
        .await
        .map_err(|e| fail(1, format!("{}: {e}", server.server)))?;
    if !resp.status().is_success() {
        return Err(json_or_fail(resp)
            .await
            .err()
            .unwrap_or_else(|| fail(1, path)));
    }
    resp.text().await.map_err(|e| fail(1, e))
}

/// Worker child processes, killed when dropped.
struct Children(Vec<std::process::Child>);

impl Children {
    /// Whether every child has exited.
    fn all_exited(&mut self) -> bool {
        self.0
            .iter_mut()
            .all(|c| matches!(c.try_wait(), Ok(Some(_))))
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Follows a study with a progress bar until it ends; its final status. With `workers`, fails when
/// they have all exited while jobs remain (nobody would run them).
async fn watch_study(
    server: &ServerArgs,
    id: i64,
    mut workers: Option<&mut Children>,
) -> Result<Value, Failure> {
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} {bar:40} {pos}/{len} jobs {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut last: Option<(u64, u64)> = None;
    let mut rounds_told = 0;
    loop {
        let v = get_json(server, &format!("/v1/studies/{id}")).await?;
        // An adaptive study's rounds, one line each as they end.
        let rounds = v["adaptive"]["rounds"]
            .as_array()
            .cloned()
            .unwrap_or_default();
        for r in rounds.iter().skip(rounds_told) {
            // A hidden bar prints nothing of its own.
            if bar.is_hidden() {
                eprintln!("{}", round_line(r));
            } else {
                bar.println(round_line(r));
            }
        }
        rounds_told = rounds_told.max(rounds.len());
        let counts = &v["counts"];
        let n = |k: &str| counts[k].as_u64().unwrap_or(0);
        bar.set_length(v["total"].as_u64().unwrap_or(0));
        bar.set_position(n("done") + n("failed") + n("cancelled"));
        let state = v["state"].as_str().unwrap_or("?");
        let eta = v["eta_seconds"]
            .as_f64()
            .map(|s| format!(", about {s:.0} s of work left"))
            .unwrap_or_default();
        let idle = if v["hint"].is_string() {
            " (no live worker)"
        } else {
            ""
        };
        let message = format!("{state}: {} running{eta}{idle}", n("leased"));
        // Without a terminal the bar is hidden: a line whenever the counts change instead.
        if bar.is_hidden() && last != Some((bar.position(), n("leased"))) {
            eprintln!(
                "{}/{} jobs, {message}",
                bar.position(),
                bar.length().unwrap_or(0)
            );
            last = Some((bar.position(), n("leased")));
        }
        bar.set_message(message);
        if state != "running" {
            bar.finish();
            return Ok(v);
        }
        if n("queued") + n("leased") > 0 && workers.as_mut().is_some_and(|w| w.all_exited()) {
            bar.abandon();
            return Err(fail(
                1,
                format!("study {id}: every worker has exited with jobs left (see the worker logs)"),
            ));
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}

/// One adaptive round in a line: its widest interval and what it promoted.
fn round_line(r: &Value) -> String {
    let width = r["half_width"]
        .as_f64()
        .map_or_else(|| "none".to_string(), |w| format!("± {w:.4}"));
    let promoted: Vec<String> = r["promoted"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|p| {
                    format!(
                        "{} → {}",
                        p["input"].as_str().unwrap_or("?"),
                        p["spec"]["fidelity"].as_str().unwrap_or("?")
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    format!(
        "round {}: {} {width} (widest, {} jobs, {:.2} core-hours){}",
        r["round"],
        r["quantity"].as_str().unwrap_or(""),
        r["jobs"],
        r["core_hours"].as_f64().unwrap_or(0.0),
        if promoted.is_empty() {
            String::new()
        } else {
            format!("; promoted {}", promoted.join(", "))
        }
    )
}

/// Writes a finished study's files into `out`: profile.csv, profile.svg, summary.json (the lift
/// law and one summary per hematocrit) and theory-input.json (the assembled input, which
/// `hemoflux profile` reads), all or none.
async fn write_study(server: &ServerArgs, id: i64, out: &Path) -> Result<Value, Failure> {
    let profile = get_json(server, &format!("/v1/studies/{id}/profile")).await?;
    let input = get_json(server, &format!("/v1/studies/{id}/input")).await?;
    let csv = get_text(server, &format!("/v1/studies/{id}/profile?format=csv")).await?;
    let svg = get_text(server, &format!("/v1/studies/{id}/profile?format=svg")).await?;
    let summary = serde_json::json!({
        "study": id,
        "lift": profile["lift"],
        "summaries": profile["summaries"],
        "failed": profile["failed"],
        "left_out": profile["left_out"],
        "adaptive": profile["adaptive"],
    });
    let pretty = |v: &Value| serde_json::to_string_pretty(v).unwrap_or_default() + "\n";
    let mut files = vec![
        ("profile.csv", csv),
        ("profile.svg", svg),
        ("summary.json", pretty(&summary)),
        ("theory-input.json", pretty(&input)),
    ];
    if let Some(svg) = study_lift_svg(server, id).await? {
        files.push(("lift.svg", svg));
    }
    hemoflux_server::profile_output::write_files_atomically(out, &files)
        .map_err(|e| fail(1, format!("{}: {e}", out.display())))?;
    Ok(summary)
}

/// The study's lift run drawn by the coordinator (`GET /v1/studies/{id}/figures/lift`: the run
/// released at the law's z0, with the law the study used); `None` when that result holds no
/// trajectory (409) or the coordinator draws no figures (404: one older than this command).
async fn study_lift_svg(server: &ServerArgs, id: i64) -> Result<Option<String>, Failure> {
    let path = format!("/v1/studies/{id}/figures/lift");
    let resp = request(server, reqwest::Method::GET, &path)
        .send()
        .await
        .map_err(|e| fail(1, format!("{}: {e}", server.server)))?;
    if [
        reqwest::StatusCode::CONFLICT,
        reqwest::StatusCode::NOT_FOUND,
    ]
    .contains(&resp.status())
    {
        return Ok(None);
    }
    if !resp.status().is_success() {
        return Err(json_or_fail(resp)
            .await
            .err()
            .unwrap_or_else(|| fail(1, path)));
    }
    resp.text().await.map(Some).map_err(|e| fail(1, e))
}

fn print_summaries(summary: &Value) {
    let lift = &summary["lift"];
    println!(
        "lift law: ξ = {:.4}, α = {:.3} (from the run released at z0 = {})",
        lift["xi"].as_f64().unwrap_or(f64::NAN),
        lift["alpha"].as_f64().unwrap_or(f64::NAN),
        lift["z0"]
    );
    for s in summary["summaries"].as_array().into_iter().flatten() {
        println!(
            "Ht {:.3}: cell-free layer {:.3} a ({:.2} µm), centerline φ {:.4}",
            s["ht"].as_f64().unwrap_or(f64::NAN),
            s["cfl_thickness_a"].as_f64().unwrap_or(f64::NAN),
            s["cfl_thickness_um"].as_f64().unwrap_or(f64::NAN),
            s["centerline_phi"].as_f64().unwrap_or(f64::NAN),
        );
        let u = &s["uncertainty"];
        if let Some(q) = u["quantities"].as_object() {
            let band = |k: &str| {
                let i = &q[k];
                format!(
                    "{:.2}–{:.2}",
                    i["low"].as_f64().unwrap_or(f64::NAN),
                    i["high"].as_f64().unwrap_or(f64::NAN)
                )
            };
            println!(
                "         90 % interval over {} of {} draws: l {} µm, centerline φ {}",
                u["solved"],
                u["draws"],
                band("cfl_thickness_um"),
                band("centerline_phi")
            );
        }
        for w in s["warnings"].as_array().into_iter().flatten() {
            println!("         warning: {}", w.as_str().unwrap_or(""));
        }
    }
    for f in summary["failed"].as_array().into_iter().flatten() {
        println!(
            "Ht {:.3}: not solved: {}",
            f["ht"].as_f64().unwrap_or(f64::NAN),
            f["error"].as_str().unwrap_or("")
        );
    }
    for f in summary["left_out"].as_array().into_iter().flatten() {
        println!(
            "left out of the {} table: job {} ({}): {}",
            f["role"].as_str().unwrap_or(""),
            f["job_id"].as_str().unwrap_or(""),
            f["spec"],
            f["error"].as_str().unwrap_or("")
        );
    }
}

/// `hemoflux study FILE [--watch] [--out DIR]`.
pub fn study(
    file: &Path,
    watch: bool,
    out: Option<&Path>,
    server: &ServerArgs,
) -> Result<(), Failure> {
    let body = std::fs::read(file).map_err(|e| fail(2, format!("{}: {e}", file.display())))?;
    runtime()?.block_on(async {
        let created = post_json(server, "/v1/studies", body).await?;
        let id = created["id"]
            .as_i64()
            .ok_or_else(|| fail(1, "no study id"))?;
        println!("{created}");
        if !(watch || out.is_some()) {
            return Ok(());
        }
        follow_study(server, id, out).await
    })
}

/// Follows study `id` until it ends; then prints its status, or with `out` writes its files there
/// and prints its summaries. A study that ended other than done is an error naming its state.
async fn follow_study(server: &ServerArgs, id: i64, out: Option<&Path>) -> Result<(), Failure> {
    let end = watch_study(server, id, None).await?;
    if end["state"] != "done" {
        return Err(fail(
            1,
            format!(
                "study {id} is {}: {}",
                end["state"].as_str().unwrap_or("?"),
                end["error"].as_str().unwrap_or("")
            ),
        ));
    }
    match out {
        Some(dir) => {
            let summary = write_study(server, id, dir).await?;
            print_summaries(&summary);
            println!("wrote {}", dir.display());
        }
        None => println!("{end}"),
    }
    Ok(())
}

/// `hemoflux watch ID [--out DIR]`: follows a submitted study until it ends (a progress bar, or a
/// line per change without a terminal), then prints its status, or with `--out` writes its files
/// as `hemoflux study --out` does. Exit 1 when it ends other than done.
pub fn watch(id: i64, out: Option<&Path>, server: &ServerArgs) -> Result<(), Failure> {
    runtime()?.block_on(async { follow_study(server, id, out).await })
}

/// The demo's study (docs/api.md "The demo").
pub const DEMO_STUDY: &str = include_str!("../../examples/demo-study.json");

/// The study the demo answers from the shipped results: the settled default grid at L_z = 12,
/// Ca = 1 (data/results/README.md) with the seed's D̄ and error bars (docs/api.md "The demo").
pub const SHIPPED_STUDY: &str = include_str!("../../examples/shipped-study.json");

/// A study of this coordinator that ended `done` on the same request as `body` (as the coordinator
/// stores requests: parsed and written again), so that a demo run again reuses it, solve and all.
async fn done_study(server: &ServerArgs, body: &str) -> Result<Option<i64>, Failure> {
    let request = stored_request(body)?;
    let mut offset = 0;
    loop {
        let page = get_json(server, &format!("/v1/studies?offset={offset}&limit=1000")).await?;
        for s in page["studies"].as_array().into_iter().flatten() {
            if s["state"] == "done" && s["request"] == request {
                return Ok(s["id"].as_i64());
            }
        }
        match page["next"].as_i64() {
            Some(next) => offset = next,
            None => return Ok(None),
        }
    }
}

/// A study request as the coordinator stores it.
fn stored_request(body: &str) -> Result<Value, Failure> {
    let request = hemoflux_server::studies::StudyRequest::from_json(body.as_bytes())
        .map_err(|e| fail(1, format!("the demo's study: {}: {}", e.field, e.reason)))?;
    serde_json::to_value(request).map_err(|e| fail(1, e))
}

/// The id of a done study on `body`'s request, or of one submitted now, and whether it was reused.
async fn demo_study(server: &ServerArgs, body: &'static str) -> Result<(i64, bool), Failure> {
    if let Some(id) = done_study(server, body).await? {
        return Ok((id, true));
    }
    let created = post_json(server, "/v1/studies", body).await?;
    let id = created["id"]
        .as_i64()
        .ok_or_else(|| fail(1, "no study id"))?;
    println!(
        "study {id}: {} jobs, {} already computed (from earlier runs or the shipped results)",
        created["jobs"], created["cached_jobs"]
    );
    Ok((id, false))
}

/// The `hemoflux-worker` program built beside this one (one `cargo build` makes both), which the
/// demo starts as its worker processes.
fn worker_beside_this_program() -> Result<PathBuf, Failure> {
    let exe = std::env::current_exe().map_err(|e| fail(1, format!("locating hemoflux: {e}")))?;
    let worker = exe.with_file_name(format!("hemoflux-worker{}", std::env::consts::EXE_SUFFIX));
    if !worker.is_file() {
        return Err(fail(
            1,
            format!(
                "{} not found: the demo runs hemoflux-worker from beside hemoflux; build both with \
                 `cargo build --release` at the workspace root",
                worker.display()
            ),
        ));
    }
    Ok(worker)
}

/// The demo's `workers` worker processes on `server`, `threads` each, sharing `out`'s lift cache
/// and report spool, each logging to `out/worker-K.log`; the token goes in their environment.
fn start_workers(
    worker: &Path,
    server: &ServerArgs,
    workers: usize,
    threads: usize,
    out: &Path,
) -> Result<Children, Failure> {
    let mut children = Children(Vec::with_capacity(workers));
    for k in 0..workers {
        let log =
            std::fs::File::create(out.join(format!("worker-{k}.log"))).map_err(|e| fail(1, e))?;
        let child = std::process::Command::new(worker)
            .args([
                "--server",
                &server.server,
                "--threads",
                &threads.to_string(),
            ])
            .env(
                "HEMOFLUX_TOKEN",
                server.token.as_deref().unwrap_or_default(),
            )
            .args(["--name", &format!("demo-worker-{k}"), "--max-idle", "5"])
            .arg("--cache-dir")
            .arg(out.join("cache"))
            .arg("--spool-dir")
            .arg(out.join("spool"))
            .stdout(log.try_clone().map_err(|e| fail(1, e))?)
            .stderr(log)
            .spawn()
            .map_err(|e| fail(1, format!("starting a worker: {e}")))?;
        children.0.push(child);
    }
    Ok(children)
}

/// Waits for the demo's shipped study, writes its files into `out/shipped` and prints its
/// summaries.
async fn report_shipped(server: &ServerArgs, sid: i64, out: &Path) -> Result<(), Failure> {
    let end = watch_study(server, sid, None).await?;
    if end["state"] != "done" {
        return Err(fail(
            1,
            format!(
                "study {sid} (the shipped results) is {}: {}",
                end["state"].as_str().unwrap_or("?"),
                end["error"].as_str().unwrap_or("")
            ),
        ));
    }
    let dir = out.join("shipped");
    let summary = write_study(server, sid, &dir).await?;
    println!(
        "\nthe shipped results (data/results/README.md: the settled default grid at L_z = 12, \
         Ca = 1, draft tier, 64 simulations; D̄ = 0.014, 200 draws of their stated uncertainties; \
         docs/theory.md \"Error bars\"):"
    );
    print_summaries(&summary);
    println!(
        "wrote {0}/profile.csv, profile.svg, summary.json, theory-input.json, lift.svg",
        dir.display()
    );
    Ok(())
}

/// `hemoflux demo [--workers N] [--out DIR]`: a coordinator on `DIR/hemoflux.sqlite`, N worker
/// processes sharing `DIR/cache`, the demo study with live progress, and its profiles in `DIR`.
pub fn demo(workers: usize, out: &Path, shipped: &Path) -> Result<(), Failure> {
    if workers == 0 || workers > 64 {
        return Err(fail(2, "workers: must be 1 to 64"));
    }
    let worker = worker_beside_this_program()?;
    // Read and verified before anything is made: a stale or broken file stops the demo naming it.
    let shipped_results = if shipped.is_dir() {
        let files = hemoflux_server::shipped::read_dir(shipped).map_err(|e| fail(1, e))?;
        Some(files.into_iter().flat_map(|(_, r)| r).collect::<Vec<_>>())
    } else {
        println!(
            "no shipped results at {} (run the demo from the repository's root, or give --shipped \
             DIR): only the live study runs",
            shipped.display()
        );
        None
    };
    std::fs::create_dir_all(out).map_err(|e| fail(1, format!("{}: {e}", out.display())))?;
    let db = out.join("hemoflux.sqlite");
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let threads = (cores / workers).max(1);
    // The coordinator's warnings and errors (a study that cannot be checked) beside the progress.
    hemoflux_server::init_logging_at("warn");
    runtime()?.block_on(async {
        let store = Store::open(&db)
            .await
            .map_err(|e| fail(1, format!("{}: {e:#}", db.display())))?;
        if let Some(results) = &shipped_results {
            let (stored, present) = store
                .import_results(results)
                .await
                .map_err(|e| fail(1, e))?;
            println!(
                "shipped results: {} read from {}, {stored} stored, {present} already here",
                results.len(),
                shipped.display()
            );
        }
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .map_err(|e| fail(1, e))?;
        let url = format!("http://{}", listener.local_addr().map_err(|e| fail(1, e))?);
        // The demo's coordinator guards its writes as `hemoflux serve` does: its workers get the
        // token in their environment (not on a command line others may read).
        let (token, _) = admin_token(&db)?;
        let state = AppState {
            store,
            token: Some(Arc::from(token.as_str())),
            lease_ms: 30_000,
            limits: Default::default(),
            workers: Default::default(),
            sensitivities: Default::default(),
        };
        tokio::spawn(hemoflux_server::serve(listener, state));
        let server = ServerArgs {
            server: url.clone(),
            token: Some(token.clone()),
        };
        println!(
            "coordinator on {url} (database {}); {workers} workers, {threads} thread(s) each",
            db.display()
        );
        // The shipped study first: every job of it is in the store, so the coordinator solves it
        // (its draws too) while the workers run the live one.
        let shipped_id = match shipped_results {
            Some(_) => Some(demo_study(&server, SHIPPED_STUDY).await?),
            None => None,
        };
        let (id, reused) = demo_study(&server, DEMO_STUDY).await?;
        if reused {
            println!("study {id}: done on an earlier run of this directory, answered as it was");
        }
        let workers = if reused { 0 } else { workers };
        let mut children = start_workers(&worker, &server, workers, threads, out)?;
        let end = watch_study(&server, id, Some(&mut children)).await;
        drop(children);
        let end = end?;
        if end["state"] != "done" {
            return Err(fail(
                1,
                format!(
                    "study {id} is {}: {} (worker logs in {})",
                    end["state"].as_str().unwrap_or("?"),
                    end["error"].as_str().unwrap_or(""),
                    out.display()
                ),
            ));
        }
        let summary = write_study(&server, id, out).await?;
        println!("\nthe live study (docs/api.md \"The demo\": four jobs on a small grid):");
        print_summaries(&summary);
        println!(
            "wrote {0}/profile.csv, profile.svg, summary.json, theory-input.json, lift.svg",
            out.display()
        );
        if let Some((sid, _)) = shipped_id {
            report_shipped(&server, sid, out).await?;
        }
        Ok(())
    })
}
