//! The HTTP API v1 (axum): sweeps, the worker protocol, health and metrics. Handlers are thin: they
//! parse (naming the bad field), call the store, and map its answer to a status.

use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::{Path, Query, Request, State};
use axum::http::{header, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::de::DeserializeOwned;
use serde::Deserialize;
use serde_json::{json, Value};

use crate::error::ApiError;
use crate::store::{Completion, Store, StudyRow};
use crate::studies::{self, StudyRequest};
use hemoflux_jobs::field::FieldError;
use hemoflux_jobs::protocol::{check_name, check_provenance, Provenance, MESSAGE_LIMIT};
use hemoflux_jobs::spec::SweepRequest;

/// Largest request body, bytes.
pub const BODY_LIMIT: usize = 1 << 20;

/// The `Host` values a coordinator answers to: its own address, and `localhost` with its port when
/// it listens on loopback; empty (any name) when it listens on every interface (`0.0.0.0` or `::`,
/// for workers on other machines, docs/cluster.md), where the bearer token is the guard. A browser
/// page from elsewhere that reaches a loopback port through a name of its own (DNS rebinding) sends
/// that name, and is refused.
pub fn own_hosts(addr: std::net::SocketAddr) -> Vec<String> {
    if addr.ip().is_unspecified() {
        return Vec::new();
    }
    let mut hosts = vec![addr.to_string()];
    if addr.ip().is_loopback() {
        hosts.push(format!("localhost:{}", addr.port()));
    }
    hosts
}

/// Every request: its `Host` must be one of the coordinator's own ([`own_hosts`]) and its `Origin`,
/// when a browser sends one, `http://` and that `Host` (the same origin). Every POST (each mutates
/// the store): its body must be declared `Content-Type: application/json`, which a cross-site page
/// cannot send without a CORS preflight, and the coordinator answers no preflight.
async fn same_origin(
    State(hosts): State<Arc<Vec<String>>>,
    req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    let headers = req.headers();
    let text =
        |name: header::HeaderName| headers.get(name).map(|v| v.to_str().unwrap_or("\u{fffd}"));
    let Some(host) = text(header::HOST) else {
        return Err(ApiError::Forbidden {
            header: "Host",
            reason: "missing".into(),
        });
    };
    if !hosts.is_empty() && !hosts.iter().any(|o| o.eq_ignore_ascii_case(host)) {
        return Err(ApiError::Forbidden {
            header: "Host",
            reason: format!(
                "{host:?} is not this coordinator's address ({})",
                hosts.join(", ")
            ),
        });
    }
    if let Some(origin) = text(header::ORIGIN) {
        if !origin
            .strip_prefix("http://")
            .is_some_and(|o| o.eq_ignore_ascii_case(host))
        {
            return Err(ApiError::Forbidden {
                header: "Origin",
                reason: format!("{origin:?} is not this coordinator (http://{host})"),
            });
        }
    }
    if req.method() == axum::http::Method::POST {
        let json = text(header::CONTENT_TYPE).is_some_and(|c| {
            c.split(';')
                .next()
                .is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"))
        });
        if !json {
            return Err(ApiError::UnsupportedMediaType(format!(
                "{} where application/json is required",
                text(header::CONTENT_TYPE).map_or("none".to_string(), |c| format!("{c:?}"))
            )));
        }
    }
    Ok(next.run(req).await)
}

/// What the coordinator allows a connection (docs/api.md "Limits").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// The longest wait for a request's headers, on a new connection and between requests on a
    /// kept-alive one; the connection is closed after it.
    pub header_timeout: std::time::Duration,
    /// The longest a request's body may take to arrive once its headers have (408 after it).
    pub body_timeout: std::time::Duration,
    /// Connections open at once; one more is closed as soon as it is accepted.
    pub max_connections: usize,
    /// Bytes a second of answers to reads without the admin token, shared by all such readers
    /// ([`ReadBudget`]).
    pub read_rate: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            header_timeout: std::time::Duration::from_secs(10),
            body_timeout: std::time::Duration::from_secs(30),
            max_connections: 256,
            read_rate: DEFAULT_READ_RATE,
        }
    }
}

/// [`Limits::read_rate`] by default: 4 MB/s (docs/api.md "Limits").
pub const DEFAULT_READ_RATE: f64 = 4e6;

/// The answers to reads without the admin token share one token bucket of bytes: it refills at
/// [`Limits::read_rate`] up to one second's worth, each answer takes its length from it, and an
/// answer that finds it short is held until the bucket would have refilled to cover it. A reader
/// that loops on a large read thus gets the rate, not the cores that the worker protocol needs
/// (docs/benchmarks.md "With a reader beside the workers"); holders of the token are not counted.
#[derive(Debug)]
pub struct ReadBudget {
    rate: f64,
    /// The bucket's level in bytes (negative while answers wait) and when it was last taken from.
    state: std::sync::Mutex<(f64, std::time::Instant)>,
}

impl ReadBudget {
    /// A full bucket refilling at `rate` bytes a second (positive and finite).
    pub fn new(rate: f64) -> Self {
        ReadBudget {
            rate,
            state: std::sync::Mutex::new((rate, std::time::Instant::now())),
        }
    }

    /// Takes `bytes` at `now` and returns how long their answer must wait.
    pub fn take(&self, bytes: u64, now: std::time::Instant) -> std::time::Duration {
        let mut state = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let (level, then) = *state;
        let refilled = now.saturating_duration_since(then).as_secs_f64() * self.rate;
        let level = (level + refilled).min(self.rate) - bytes as f64;
        *state = (level, now.max(then));
        if level >= 0.0 {
            std::time::Duration::ZERO
        } else {
            std::time::Duration::from_secs_f64(-level / self.rate)
        }
    }
}

/// Holds each answer to a read without the admin token until the read budget covers its bytes.
async fn read_budget(
    State((budget, token)): State<(Arc<ReadBudget>, Option<Arc<str>>)>,
    req: Request,
    next: Next,
) -> Response {
    let exempt = token
        .as_deref()
        .is_some_and(|t| bearer_matches(req.headers(), t));
    let response = next.run(req).await;
    if !exempt {
        let bytes = axum::body::HttpBody::size_hint(response.body())
            .exact()
            .unwrap_or(0);
        let wait = budget.take(bytes, std::time::Instant::now());
        if !wait.is_zero() {
            tokio::time::sleep(wait).await;
        }
    }
    response
}

/// Reads the whole body within the body timeout and the body limit, before any handler: 408 when it
/// does not arrive in time, 413 when it is too large, both as the documented JSON error.
async fn whole_body(
    State(limits): State<Limits>,
    req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    let (parts, body) = req.into_parts();
    let bytes = tokio::time::timeout(limits.body_timeout, axum::body::to_bytes(body, BODY_LIMIT))
        .await
        .map_err(|_| ApiError::Timeout(limits.body_timeout))?
        .map_err(|_| ApiError::TooLarge(BODY_LIMIT))?;
    Ok(next
        .run(Request::from_parts(parts, axum::body::Body::from(bytes)))
        .await)
}

/// Shared state of the handlers.
#[derive(Debug, Clone)]
pub struct AppState {
    /// The store.
    pub store: Store,
    /// Bearer token required on submissions and the worker protocol, if set.
    pub token: Option<Arc<str>>,
    /// Lease duration handed to workers, ms.
    pub lease_ms: i64,
    /// Timeouts and the connection limit.
    pub limits: Limits,
    /// The workers that asked for work since the coordinator started.
    pub workers: WorkerRegistry,
    /// Each done study's sensitivities once computed (`GET /v1/studies/{id}/sensitivity`); the lock
    /// is held while one is computed, so they are computed one at a time.
    pub sensitivities: SensitivityCache,
}

/// Sensitivities by study id, kept for the coordinator's run (a study's input never changes once
/// it is solved).
pub type SensitivityCache = Arc<tokio::sync::Mutex<std::collections::HashMap<i64, Value>>>;

/// A worker that asks for no work for this long, and holds no lease, is not counted live, ms: an
/// idle worker asks every 200 ms, and one that cannot reach the coordinator backs off to 5 s.
pub const WORKER_SILENT_MS: i64 = 15_000;

/// The workers heard from since the coordinator started, by name: each one's host and when it last
/// asked for work. Kept in memory: a restarted coordinator knows a worker again at its next
/// request, and a worker busy with a job is seen through its lease in the store meanwhile.
#[derive(Debug, Clone, Default)]
pub struct WorkerRegistry(Arc<std::sync::Mutex<std::collections::BTreeMap<String, (String, i64)>>>);

impl WorkerRegistry {
    /// Notes that `worker` on `host` asked for work at `now_ms`.
    fn seen(&self, worker: &str, host: &str, now_ms: i64) {
        if let Ok(mut m) = self.0.lock() {
            m.insert(worker.to_string(), (host.to_string(), now_ms));
        }
    }

    /// (worker, host, last request ms) for every worker heard from.
    fn all(&self) -> Vec<(String, String, i64)> {
        self.0.lock().map_or_else(
            |_| Vec::new(),
            |m| {
                m.iter()
                    .map(|(w, (h, t))| (w.clone(), h.clone(), *t))
                    .collect()
            },
        )
    }
}

/// Every worker the coordinator knows of: those that asked for work since it started and those
/// holding a lease in the store, each `busy` (an unexpired lease), `idle` (asked within
/// [`WORKER_SILENT_MS`]) or `silent`, by name.
async fn workers_now(s: &AppState) -> anyhow::Result<Vec<Value>> {
    let now = hemoflux_jobs::protocol::now_ms();
    let mut by_name: std::collections::BTreeMap<String, Value> = std::collections::BTreeMap::new();
    for (worker, host, last) in s.workers.all() {
        by_name.insert(
            worker.clone(),
            json!({"name": worker, "host": host, "last_request_ms": last, "job": null, "lease_expires_ms": null}),
        );
    }
    for lease in s.store.leases().await? {
        let entry = by_name.entry(lease.worker.clone()).or_insert_with(
            || json!({"name": lease.worker, "host": lease.host, "last_request_ms": null}),
        );
        entry["job"] = json!(lease.job_id);
        entry["lease_expires_ms"] = json!(lease.expires_ms);
    }
    Ok(by_name
        .into_values()
        .map(|mut w| {
            let busy = w["lease_expires_ms"].as_i64().is_some_and(|t| t > now);
            let idle = w["last_request_ms"]
                .as_i64()
                .is_some_and(|t| now - t <= WORKER_SILENT_MS);
            w["state"] = json!(if busy {
                "busy"
            } else if idle {
                "idle"
            } else {
                "silent"
            });
            w
        })
        .collect())
}

/// `GET /v1/workers`: [`workers_now`], with the counts of each state.
async fn list_workers(State(s): State<AppState>) -> Result<Json<Value>, ApiError> {
    let workers = workers_now(&s).await?;
    let count = |state: &str| workers.iter().filter(|w| w["state"] == state).count();
    Ok(Json(json!({
        "busy": count("busy"),
        "idle": count("idle"),
        "silent": count("silent"),
        "workers": workers,
    })))
}

/// Parses a JSON body through the one body parser ([`hemoflux_jobs::body::object`]: no repeated keys), then
/// into `T`, naming the offending field by its path.
fn parse<T: DeserializeOwned>(body: &Bytes) -> Result<T, ApiError> {
    let v = hemoflux_jobs::body::object(body).map_err(ApiError::BadRequest)?;
    serde_path_to_error::deserialize(v)
        .map_err(|e| ApiError::BadRequest(FieldError::from_path_error(e)))
}

async fn require_token(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    if let Some(token) = &state.token {
        if !bearer_matches(req.headers(), token) {
            return Err(ApiError::Unauthorized);
        }
    }
    Ok(next.run(req).await)
}

/// Whether the request carries `Authorization: Bearer <token>`.
fn bearer_matches(headers: &axum::http::HeaderMap, token: &str) -> bool {
    headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        // The scheme is case-insensitive (RFC 9110 §11.1), the token is not.
        .and_then(|v| {
            v.get(..7)
                .filter(|s| s.eq_ignore_ascii_case("bearer "))
                .map(|_| &v[7..])
        })
        .is_some_and(|t| t.as_bytes() == token.as_bytes())
}

/// The router of API v1 for a coordinator answering to `hosts` ([`own_hosts`]).
pub fn router(state: AppState, hosts: Vec<String>) -> Router {
    let protected = Router::new()
        .route("/v1/sweeps", post(submit_sweep))
        .route("/v1/studies", post(submit_study))
        .route("/v1/studies/{id}/retry", post(retry_study))
        .route("/v1/studies/{id}/cancel", post(cancel_study))
        .route("/v1/design", post(design_query))
        .route("/v1/sweeps/{id}/cancel", post(cancel_sweep))
        .route("/v1/sweeps/{id}/retry", post(retry_sweep))
        .route("/v1/results/{job_id}/remove", post(remove_result))
        .route("/v1/worker/lease", post(lease))
        .route("/v1/worker/heartbeat", post(heartbeat))
        .route("/v1/worker/complete", post(complete))
        .route("/v1/worker/fail", post(fail))
        .route("/v1/worker/release", post(release))
        .route_layer(middleware::from_fn_with_state(state.clone(), require_token));
    let budget = (
        Arc::new(ReadBudget::new(state.limits.read_rate)),
        state.token.clone(),
    );
    Router::new()
        .route("/metrics", get(metrics))
        .route("/v1/openapi.json", get(openapi))
        .route("/v1/sweeps", get(list_sweeps))
        .route("/v1/studies", get(list_studies))
        .route("/v1/workers", get(list_workers))
        .route("/v1/jobs", get(list_jobs))
        .route("/v1/sweeps/{id}", get(sweep_status))
        .route("/v1/sweeps/{id}/results", get(sweep_results))
        .route("/v1/tables/{pair}", get(cached_table))
        .route("/v1/studies/{id}", get(study_status))
        .route("/v1/studies/{id}/profile", get(study_profile))
        .route("/v1/studies/{id}/input", get(study_input))
        .route("/v1/studies/{id}/sensitivity", get(study_sensitivity))
        .route("/v1/studies/{id}/figures/{name}", get(study_figure))
        .route_layer(middleware::from_fn_with_state(budget, read_budget))
        .route("/", get(dashboard_page))
        .route("/dashboard.js", get(dashboard_script))
        .route("/dashboard.css", get(dashboard_style))
        .route("/healthz", get(|| async { "ok\n" }))
        .merge(protected)
        .fallback(|| async { ApiError::NotFound("route".into()) })
        .method_not_allowed_fallback(|| async { ApiError::MethodNotAllowed })
        .layer(middleware::from_fn_with_state(state.limits, whole_body))
        .layer(middleware::from_fn_with_state(Arc::new(hosts), same_origin))
        .with_state(state)
}

/// The id of an existing sweep, or 422 for a malformed id and 404 for an unknown one.
async fn existing_sweep(s: &AppState, raw: &str) -> Result<i64, ApiError> {
    let id = sweep_id(raw)?;
    if !s.store.sweep_exists(id).await? {
        return Err(ApiError::NotFound(format!("sweep {id}")));
    }
    Ok(id)
}

fn sweep_id(raw: &str) -> Result<i64, ApiError> {
    raw.parse()
        .map_err(|_| ApiError::BadRequest(FieldError::new("id", format!("not a sweep id: {raw}"))))
}

async fn submit_sweep(
    State(s): State<AppState>,
    body: Bytes,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    let request = SweepRequest::from_json(&body)?;
    let jobs = request.expand()?;
    let created = s.store.submit(&request, &jobs).await?;
    Ok((
        StatusCode::CREATED,
        Json(serde_json::to_value(created).map_err(anyhow::Error::from)?),
    ))
}

async fn sweep_status(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let id = existing_sweep(&s, &id).await?;
    s.store.expire_leases_unless_busy().await?;
    let counts = s.store.sweep_counts(id).await?;
    let mean = s.store.sweep_mean_seconds(id).await?;
    let remaining = counts.queued + counts.leased;
    let eta = mean.map(|m| m * remaining as f64);
    Ok(Json(json!({
        "id": id,
        "total": counts.total(),
        "counts": counts,
        "complete": remaining == 0,
        "eta_seconds": eta,
    })))
}

#[derive(Debug, Deserialize)]
struct ResultsQuery {
    format: Option<String>,
    offset: Option<String>,
    limit: Option<String>,
}

impl ResultsQuery {
    /// The page asked for: `offset` ≥ 0 (default 0) and `limit` from 1 to
    /// [`hemoflux_jobs::spec::MAX_SWEEP_JOBS`]
    /// (default: every result from the offset on), each named when it is not such an integer.
    fn page(&self) -> Result<(i64, Option<i64>), ApiError> {
        let number = |field: &'static str, raw: &Option<String>, least: i64| {
            raw.as_deref()
                .map(|v| match v.parse::<i64>() {
                    Ok(n) if n >= least => Ok(n),
                    _ => Err(ApiError::BadRequest(FieldError::new(
                        field,
                        format!("expected an integer from {least}, got {v:?}"),
                    ))),
                })
                .transpose()
        };
        let offset = number("offset", &self.offset, 0)?.unwrap_or(0);
        let limit = number("limit", &self.limit, 1)?;
        if let Some(l) = limit.filter(|&l| l > hemoflux_jobs::spec::MAX_SWEEP_JOBS as i64) {
            return Err(ApiError::BadRequest(FieldError::new(
                "limit",
                format!(
                    "at most {} a page, got {l}",
                    hemoflux_jobs::spec::MAX_SWEEP_JOBS
                ),
            )));
        }
        Ok((offset, limit))
    }
}

async fn sweep_results(
    State(s): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<ResultsQuery>,
) -> Result<Response, ApiError> {
    let id = existing_sweep(&s, &id).await?;
    let (offset, limit) = q.page()?;
    match q.format.as_deref().unwrap_or("json") {
        "json" => {
            // The stored JSON texts written through as they are: a large sweep's answer is
            // assembled in one pass, not parsed, copied and serialized again.
            let rows = s.store.sweep_results_stored(id, offset, limit).await?;
            let mut out = format!("{{\"id\":{id},\"offset\":{offset},\"results\":[");
            for (k, r) in rows.iter().enumerate() {
                if k > 0 {
                    out.push(',');
                }
                r.write_json(&mut out);
            }
            // The next page's offset while a full page came back.
            let full = limit.is_some_and(|l| rows.len() as i64 == l);
            if full {
                out.push_str(&format!("],\"next\":{}}}", offset + rows.len() as i64));
            } else {
                out.push_str("],\"next\":null}");
            }
            Ok(([(header::CONTENT_TYPE, "application/json")], out).into_response())
        }
        "csv" => {
            let rows = s.store.sweep_results_page(id, offset, limit).await?;
            Ok(([(header::CONTENT_TYPE, "text/csv")], results_csv(&rows)).into_response())
        }
        other => Err(ApiError::BadRequest(FieldError::new(
            "format",
            format!("expected json or csv, got {other}"),
        ))),
    }
}

/// Every scalar of `v` under its dotted path (`outcome.kind`, `delta_change_late[0]`), objects and
/// arrays of scalars opened; a trajectory (an array of objects) is left out: a row of numbers per
/// sample does not fit in a cell.
fn scalars(prefix: &str, v: &Value, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                scalars(&key, x, out);
            }
        }
        Value::Array(a) if a.iter().all(|x| !x.is_object() && !x.is_array()) => {
            for (k, x) in a.iter().enumerate() {
                out.push((format!("{prefix}[{k}]"), x.clone()));
            }
        }
        Value::Array(_) => {}
        scalar => out.push((prefix.to_string(), scalar.clone())),
    }
}

/// A page of results as CSV: `job_id,state`, a column per scalar of the specs (`spec.…`) and of
/// the outputs (`output.…`) of the page's rows (the union, sorted; empty where a row has none),
/// then `worker,cpu_seconds,error`. Every text cell quoted (RFC 4180), and one that a spreadsheet
/// would read as a formula (starting with = + - @, a tab or a return) prefixed with a quote mark.
fn results_csv(rows: &[crate::store::ResultRow]) -> String {
    // A row's scalars, (dotted path, value).
    type Cells = Vec<(String, Value)>;
    let quote = |v: &str| {
        let guard = if v.starts_with(['=', '+', '-', '@', '\t', '\r']) {
            "'"
        } else {
            ""
        };
        format!("\"{guard}{}\"", v.replace('"', "\"\""))
    };
    let cell = |v: &Value| match v {
        Value::Null => String::new(),
        Value::String(t) => quote(t),
        other => other.to_string(),
    };
    let flat: Vec<(Cells, Cells)> = rows
        .iter()
        .map(|r| {
            let (mut spec, mut output) = (Vec::new(), Vec::new());
            scalars("", &r.spec, &mut spec);
            if let Some(o) = &r.output {
                scalars("", o, &mut output);
            }
            (spec, output)
        })
        .collect();
    let columns = |pick: fn(&(Cells, Cells)) -> &Cells| {
        let mut names: Vec<String> = flat
            .iter()
            .flat_map(|f| pick(f).iter().map(|c| c.0.clone()))
            .collect();
        names.sort();
        names.dedup();
        names
    };
    let (spec_cols, output_cols) = (columns(|f| &f.0), columns(|f| &f.1));
    let mut out = String::from("job_id,state");
    for c in &spec_cols {
        out.push_str(&format!(",{}", quote(&format!("spec.{c}"))));
    }
    for c in &output_cols {
        out.push_str(&format!(",{}", quote(&format!("output.{c}"))));
    }
    out.push_str(",worker,cpu_seconds,error\n");
    for (r, (spec, output)) in rows.iter().zip(&flat) {
        out.push_str(&format!("{},{}", r.job_id, r.state));
        for (names, values) in [(&spec_cols, spec), (&output_cols, output)] {
            for c in names {
                let v = values
                    .iter()
                    .find(|x| &x.0 == c)
                    .map_or(String::new(), |x| cell(&x.1));
                out.push(',');
                out.push_str(&v);
            }
        }
        out.push_str(&format!(
            ",{},{},{}\n",
            quote(r.worker.as_deref().unwrap_or_default()),
            r.cpu_seconds.map(|c| c.to_string()).unwrap_or_default(),
            quote(r.error.as_deref().unwrap_or_default())
        ));
    }
    out
}

/// Checks the running studies in the background (a job ended); job ends that arrive before a
/// scheduled check has started share it.
pub fn spawn_advance(store: &Store) {
    use std::sync::atomic::Ordering;
    if store.check_pending.swap(true, Ordering::SeqCst) {
        return;
    }
    let store = store.clone();
    tokio::spawn(async move {
        // Wait for a check in progress to finish; job ends from now on need a new one.
        drop(store.study_lock.lock().await);
        store.check_pending.store(false, Ordering::SeqCst);
        if let Err(e) = studies::advance(&store).await {
            tracing::error!(error = %e, "checking studies");
        }
    });
}

async fn submit_study(
    State(s): State<AppState>,
    body: Bytes,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    if body.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
        return Err(ApiError::BadRequest(FieldError::new(
            "body",
            "must be a JSON object",
        )));
    }
    let request = StudyRequest::from_json(&body)?;
    // Planning probes every start's scene rules (meshes are built): off the async threads.
    let planned = request.clone();
    let plan = tokio::task::spawn_blocking(move || planned.plan())
        .await
        .map_err(anyhow::Error::from)??;
    let stored = serde_json::to_value(&request).map_err(anyhow::Error::from)?;
    let (id, sweeps) = s.store.submit_study(&stored, &plan.sweeps).await?;
    spawn_advance(&s.store);
    let jobs: usize = sweeps.iter().map(|(_, c)| c.jobs).sum();
    let new_jobs: usize = sweeps.iter().map(|(_, c)| c.new_jobs).sum();
    Ok((
        StatusCode::CREATED,
        Json(json!({
            "id": id,
            "grid": plan.grid,
            "sweeps": sweeps.iter().map(|(role, c)| json!({ "role": role, "sweep": c })).collect::<Vec<_>>(),
            "jobs": jobs,
            "new_jobs": new_jobs,
            "cached_jobs": jobs - new_jobs,
        })),
    ))
}

async fn existing_study(s: &AppState, raw: &str) -> Result<StudyRow, ApiError> {
    let id: i64 = raw.parse().map_err(|_| {
        ApiError::BadRequest(FieldError::new("id", format!("not a study id: {raw}")))
    })?;
    s.store
        .study(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("study {id}")))
}

/// Cancels a running study: the queued jobs of each of its sweeps that no other live sweep needs
/// ([`crate::store::Store::cancel_sweep`]); the study ends `cancelled` once its running jobs are in.
async fn cancel_study(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let row = existing_study(&s, &id).await?;
    if row.state != "running" {
        return Err(ApiError::Conflict(format!(
            "study {} is {}: only a running study is cancelled",
            row.id, row.state
        )));
    }
    let mut cancelled = 0;
    for (_, sweep) in s.store.study_sweeps(row.id).await? {
        cancelled += s.store.cancel_sweep(sweep).await?;
    }
    spawn_advance(&s.store);
    Ok(Json(json!({ "id": row.id, "cancelled_jobs": cancelled })))
}

async fn retry_study(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let row = existing_study(&s, &id).await?;
    match s.store.retry_study(row.id).await? {
        Some(n) => {
            spawn_advance(&s.store);
            Ok(Json(json!({ "id": row.id, "requeued_jobs": n })))
        }
        None => Err(ApiError::Conflict(format!(
            "study {} is {}{}: only a study that failed or was cancelled before its solve is retried",
            row.id,
            row.state,
            if row.solves > 0 { ", solved" } else { "" }
        ))),
    }
}

async fn study_status(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let row = existing_study(&s, &id).await?;
    s.store.expire_leases_unless_busy().await?;
    let (counts, sweeps) = studies::study_counts(&s.store, row.id).await?;
    // The remaining jobs at each sweep's mean so far; unknown while a sweep with jobs left has
    // finished none (its jobs may cost nothing like the others').
    let mut eta = Some(0.0);
    for sweep in &sweeps {
        let left = (sweep.counts.queued + sweep.counts.leased) as f64;
        if left == 0.0 {
            continue;
        }
        eta = match s.store.sweep_mean_seconds(sweep.sweep).await? {
            Some(mean) => eta.map(|e| e + mean * left),
            None => None,
        };
    }
    let profile = row.profile.as_ref();
    // An adaptive study's rounds: from its profile once done, the ended rounds while it runs.
    let adaptive = match (
        profile.and_then(|p| p.get("adaptive")),
        row.request.get("target"),
    ) {
        (Some(a), _) => Some(a.clone()),
        (None, Some(t)) if !t.is_null() => {
            Some(json!({ "target": t, "rounds": s.store.study_rounds(row.id).await? }))
        }
        _ => None,
    };
    let workers = workers_now(&s).await?;
    let live = workers.iter().filter(|w| w["state"] != "silent").count();
    let hint = (row.state == "running" && live == 0 && counts.queued > 0).then(|| {
        format!(
            "no worker has asked for work in the last {} s and none holds a lease: start one with `hemoflux-worker --server URL`",
            WORKER_SILENT_MS / 1000
        )
    });
    Ok(Json(json!({
        "id": row.id,
        "state": row.state,
        "live_workers": live,
        "hint": hint,
        "request": row.request,
        "total": counts.total(),
        "counts": counts,
        "sweeps": sweeps,
        "eta_seconds": if row.state == "running" { eta } else { None },
        "solves": row.solves,
        "error": row.error,
        "lift": profile.and_then(|p| p.get("lift")),
        "summaries": profile.and_then(|p| p.get("summaries")),
        "failed": profile.and_then(|p| p.get("failed")),
        "left_out": profile.and_then(|p| p.get("left_out")),
        "adaptive": adaptive,
    })))
}

/// What the dashboard's page may load: its own script, style and figures, and its own API; no inline
/// script or style, no frames, no forms sent elsewhere (docs/api.md "Dashboard").
const DASHBOARD_POLICY: &str = "default-src 'none'; script-src 'self'; style-src 'self'; \
    img-src 'self'; connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";
/// A figure opened on its own runs nothing: SVG may carry script, these never do.
const FIGURE_POLICY: &str = "default-src 'none'; style-src 'unsafe-inline'; frame-ancestors 'self'";

/// One of the dashboard's files, embedded in the binary, with its type and policy.
fn asset(kind: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, kind),
            (header::CONTENT_SECURITY_POLICY, DASHBOARD_POLICY),
            (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response()
}

/// `GET /`: the dashboard, a page that reads the API below and draws it (docs/api.md "Dashboard").
async fn dashboard_page() -> Response {
    asset(
        "text/html; charset=utf-8",
        include_str!("dashboard/index.html"),
    )
}

async fn dashboard_script() -> Response {
    asset(
        "text/javascript; charset=utf-8",
        include_str!("dashboard/dashboard.js"),
    )
}

async fn dashboard_style() -> Response {
    asset(
        "text/css; charset=utf-8",
        include_str!("dashboard/dashboard.css"),
    )
}

fn svg_response(svg: String) -> Response {
    (
        [
            (header::CONTENT_TYPE, "image/svg+xml"),
            (header::CONTENT_SECURITY_POLICY, FIGURE_POLICY),
            (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        svg,
    )
        .into_response()
}

/// A study's channel and tier in the words of its figures' titles.
fn study_about(request: &Value) -> String {
    // An adaptive study's inputs may be of higher tiers than its grid's.
    let promoted = if request["target"].is_object() {
        ", inputs promoted where its target needs"
    } else {
        ""
    };
    format!(
        "L_z = {} a, Ca = {}, {} tier{promoted}",
        request["lz"],
        request["ca"],
        request["fidelity"].as_str().unwrap_or("?")
    )
}

/// `GET /v1/studies/{id}/figures/{name}`: a study's figures as SVG, drawn by the same code as the
/// command line's files: `profile` (profile.svg), `lift` (the lift run with the study's law,
/// lift.svg) and `table-PAIR` for each Δ table of its assembled input (`hemoflux plot table`).
/// 404 names the figures the study has; 409 while it has no profile (or no input) yet, or when its
/// lift result holds no trajectory.
async fn study_figure(
    State(s): State<AppState>,
    Path((id, name)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let row = existing_study(&s, &id).await?;
    let about = study_about(&row.request);
    if name == "profile" {
        let profile = solved(&row)?;
        let curves: Vec<crate::profile_output::Curve> =
            serde_json::from_value(profile["curves"].clone()).map_err(anyhow::Error::from)?;
        let title = format!("hemoflux study {}: {about}", row.id);
        return Ok(svg_response(crate::profile_output::curves_svg(
            &curves, &title,
        )));
    }
    if name == "lift" {
        let law = &solved(&row)?["lift"];
        let sweeps = s.store.study_sweeps(row.id).await?;
        let Some(&(_, sweep)) = sweeps.iter().find(|(role, _)| role == "lift") else {
            return Err(ApiError::NotFound(format!(
                "study {}: a lift sweep",
                row.id
            )));
        };
        let results = s.store.sweep_results(sweep).await?;
        let z0 = law["z0"].as_f64();
        let run = results
            .iter()
            .find(|r| r.spec["z0"].as_f64() == z0)
            .and_then(|r| r.output.as_ref().map(|o| (r, o)));
        let samples: Vec<(f64, f64)> = run
            .map(|(_, o)| o["trajectory"].as_array().cloned().unwrap_or_default())
            .unwrap_or_default()
            .iter()
            .filter_map(|p| Some((p["t_star"].as_f64()?, p["z"].as_f64()?)))
            .collect();
        if samples.is_empty() {
            return Err(ApiError::Conflict(format!(
                "study {}: its lift run at z0 = {} holds no trajectory",
                row.id, law["z0"]
            )));
        }
        let title = format!(
            "hemoflux study {}: the lift run, {about}, z0 = {} a",
            row.id, law["z0"]
        );
        let fitted = law["xi"].as_f64().zip(law["alpha"].as_f64());
        return Ok(svg_response(crate::profile_output::lift_svg(
            &title,
            &samples,
            fitted,
            hemoflux_core::scene::lift::FIT_SKIP_T_STAR,
        )));
    }
    let tables = row.input.as_ref().and_then(|i| i["tables"].as_object());
    let pairs: Vec<String> = tables
        .map(|t| t.keys().map(|k| format!("table-{k}")).collect())
        .unwrap_or_default();
    let Some(pair) = name.strip_prefix("table-") else {
        return Err(ApiError::NotFound(format!(
            "figure {name:?} (a study's figures are profile, lift and table-PAIR)"
        )));
    };
    let Some(tables) = tables else {
        return Err(ApiError::Conflict(format!(
            "study {} has no assembled input yet: it is {}",
            row.id, row.state
        )));
    };
    let Some(table) = tables.get(pair) else {
        return Err(ApiError::NotFound(format!(
            "figure {name:?} (study {} has profile, lift, {})",
            row.id,
            pairs.join(", ")
        )));
    };
    let table: hemoflux_core::theory::DeltaTable =
        serde_json::from_value(table.clone()).map_err(anyhow::Error::from)?;
    table
        .validate(&format!("tables.{pair}"))
        .map_err(anyhow::Error::from)?;
    let title = format!(
        "hemoflux study {}: {pair} |Δ|, {about} (largest {:.4} a)",
        row.id,
        table.max_delta()
    );
    Ok(svg_response(crate::profile_output::table_svg(
        &title, &table,
    )))
}

/// The most sweeps or studies one page of a listing holds, and how many it holds unless told.
pub const LIST_LIMIT: i64 = 1000;
/// See [`LIST_LIMIT`].
pub const LIST_DEFAULT: i64 = 100;

/// The page a listing asks for: `offset` ≥ 0 (default 0), `limit` from 1 to [`LIST_LIMIT`]
/// (default [`LIST_DEFAULT`]), each named when it is not such an integer.
fn list_page(q: &ResultsQuery) -> Result<(i64, i64), ApiError> {
    if let Some(f) = &q.format {
        return Err(ApiError::BadRequest(FieldError::new(
            "format",
            format!("a listing is JSON only, got {f:?}"),
        )));
    }
    let (offset, limit) = q.page()?;
    let limit = limit.unwrap_or(LIST_DEFAULT);
    if limit > LIST_LIMIT {
        return Err(ApiError::BadRequest(FieldError::new(
            "limit",
            format!("at most {LIST_LIMIT} a page, got {limit}"),
        )));
    }
    Ok((offset, limit))
}

/// A listing's envelope: the page's position and where the next one starts (`null` at the end).
fn listing(key: &str, total: i64, offset: i64, limit: i64, items: Vec<Value>) -> Value {
    let end = offset + items.len() as i64;
    json!({
        "total": total,
        "offset": offset,
        "limit": limit,
        "next": (end < total).then_some(end),
        key: items,
    })
}

/// `GET /v1/sweeps`: every sweep in submission order, a page at a time, with its jobs per state.
async fn list_sweeps(
    State(s): State<AppState>,
    Query(q): Query<ResultsQuery>,
) -> Result<Json<Value>, ApiError> {
    let (offset, limit) = list_page(&q)?;
    s.store.expire_leases_unless_busy().await?;
    let (total, page) = s.store.sweeps_page(offset, limit).await?;
    let items = page
        .into_iter()
        .map(|l| {
            let remaining = l.counts.queued + l.counts.leased;
            json!({
                "id": l.id,
                "kind": l.request.get("kind"),
                "created_ms": l.created_ms,
                "cancelled": l.cancelled,
                "total": l.counts.total(),
                "counts": l.counts,
                "complete": remaining == 0,
                "request": l.request,
            })
        })
        .collect();
    Ok(Json(listing("sweeps", total, offset, limit, items)))
}

#[derive(Debug, Deserialize)]
struct JobsQuery {
    state: Option<String>,
    offset: Option<String>,
    limit: Option<String>,
}

/// `GET /v1/jobs[?state=…]`: the jobs in creation order, a page at a time, each with a readable
/// label of its spec.
async fn list_jobs(
    State(s): State<AppState>,
    Query(q): Query<JobsQuery>,
) -> Result<Json<Value>, ApiError> {
    const STATES: [&str; 5] = ["queued", "leased", "done", "failed", "cancelled"];
    if let Some(state) = q.state.as_deref().filter(|st| !STATES.contains(st)) {
        return Err(ApiError::BadRequest(FieldError::new(
            "state",
            format!("expected one of {}, got {state:?}", STATES.join(", ")),
        )));
    }
    let (offset, limit) = list_page(&ResultsQuery {
        format: None,
        offset: q.offset,
        limit: q.limit,
    })?;
    s.store.expire_leases_unless_busy().await?;
    let (total, page) = s.store.jobs_page(q.state.as_deref(), offset, limit).await?;
    let items = page
        .into_iter()
        .map(|j| {
            let label = job_label(&j.spec);
            let mut v = json!(j);
            v["label"] = json!(label);
            v
        })
        .collect();
    Ok(Json(listing("jobs", total, offset, limit, items)))
}

/// A job's spec in a few words: its kind, then the numbers that tell one point of a sweep from
/// another (pair, heights, separations, capillary number, tier, phase; a probe's work and seed).
pub fn job_label(spec: &Value) -> String {
    let mut words = vec![spec["kind"].as_str().unwrap_or("?").to_string()];
    for key in [
        "pair",
        "lz",
        "ca",
        "z0",
        "dy",
        "dz",
        "t_star_max",
        "phase",
        "fidelity",
        "work",
        "seed",
    ] {
        match &spec[key] {
            Value::Null => {}
            Value::String(v) if key == "pair" || key == "fidelity" => words.push(v.clone()),
            v => words.push(format!("{key}={v}")),
        }
    }
    words.join(" ")
}

/// `GET /v1/studies`: every study in submission order, a page at a time, with its state and its
/// jobs per state.
async fn list_studies(
    State(s): State<AppState>,
    Query(q): Query<ResultsQuery>,
) -> Result<Json<Value>, ApiError> {
    let (offset, limit) = list_page(&q)?;
    s.store.expire_leases_unless_busy().await?;
    let (total, page) = s.store.studies_page(offset, limit).await?;
    let mut items = Vec::with_capacity(page.len());
    for row in page {
        let (counts, _) = studies::study_counts(&s.store, row.id).await?;
        items.push(json!({
            "id": row.id,
            "state": row.state,
            "created_ms": row.created_ms,
            "ended_ms": row.ended_ms,
            "total": counts.total(),
            "counts": counts,
            "error": row.error,
            "request": row.request,
        }));
    }
    Ok(Json(listing("studies", total, offset, limit, items)))
}

/// The study's solved profile, or 409 while it has none.
fn solved(row: &StudyRow) -> Result<&Value, ApiError> {
    row.profile.as_ref().ok_or_else(|| {
        ApiError::Conflict(match &row.error {
            Some(e) => format!("study {} has no profile: it is {}: {e}", row.id, row.state),
            None => format!("study {} has no profile yet: it is {}", row.id, row.state),
        })
    })
}

async fn study_profile(
    State(s): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<ResultsQuery>,
) -> Result<Response, ApiError> {
    let row = existing_study(&s, &id).await?;
    let format = q.format.as_deref().unwrap_or("json");
    if !["json", "csv", "svg"].contains(&format) {
        return Err(ApiError::BadRequest(FieldError::new(
            "format",
            format!("expected json, csv or svg, got {format}"),
        )));
    }
    let profile = solved(&row)?;
    let curves: Vec<crate::profile_output::Curve> =
        serde_json::from_value(profile["curves"].clone()).map_err(anyhow::Error::from)?;
    match format {
        "json" => Ok(Json(json!({
            "id": row.id,
            "lift": profile.get("lift"),
            "summaries": profile.get("summaries"),
            "failed": profile.get("failed"),
            "left_out": profile.get("left_out"),
            "adaptive": profile.get("adaptive"),
            "curves": curves,
        }))
        .into_response()),
        "csv" => Ok((
            [(header::CONTENT_TYPE, "text/csv")],
            crate::profile_output::curves_csv(&curves),
        )
            .into_response()),
        "svg" => {
            let title = format!("hemoflux study {}: {}", row.id, study_about(&row.request));
            Ok((
                [(header::CONTENT_TYPE, "image/svg+xml")],
                crate::profile_output::curves_svg(&curves, &title),
            )
                .into_response())
        }
        other => Err(ApiError::BadRequest(FieldError::new(
            "format",
            format!("expected json, csv or svg, got {other}"),
        ))),
    }
}

async fn study_input(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let row = existing_study(&s, &id).await?;
    row.input.map(Json).ok_or_else(|| {
        ApiError::Conflict(format!(
            "study {} has no assembled input: it is {}",
            row.id, row.state
        ))
    })
}

/// `GET /v1/studies/{id}/sensitivity`: the derivatives of l and φ_center with respect to the lift
/// law and every cc entry at each solved hematocrit (`hemoflux profile --sensitivity`), computed
/// from the study's input on first request (about 40 s for the default grid on two cores), then
/// kept.
async fn study_sensitivity(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let row = existing_study(&s, &id).await?;
    let profile = solved(&row)?;
    let mut cache = s.sensitivities.lock().await;
    if let Some(v) = cache.get(&row.id) {
        return Ok(Json(v.clone()));
    }
    let input = row
        .input
        .clone()
        .ok_or_else(|| ApiError::Conflict(format!("study {} has no assembled input", row.id)))?;
    let hts: Vec<f64> = profile["summaries"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| v["ht"].as_f64()).collect())
        .unwrap_or_default();
    let computed = tokio::task::spawn_blocking(move || -> Result<Value, String> {
        let start = std::time::Instant::now();
        let theory = hemoflux_core::theory::TheoryInput::from_json(&input.to_string())
            .map_err(|e| e.to_string())?;
        let prepared =
            hemoflux_core::theory::PreparedTheory::new(&theory).map_err(|e| e.to_string())?;
        let all = hemoflux_core::theory::sensitivity::sensitivities(&prepared, &hts, theory.d_bar)
            .map_err(|e| e.to_string())?;
        Ok(json!({ "sensitivities": all, "seconds": start.elapsed().as_secs_f64() }))
    })
    .await
    .map_err(anyhow::Error::from)?;
    let mut v = computed.map_err(|e| ApiError::Conflict(format!("study {}: {e}", row.id)))?;
    v["id"] = json!(row.id);
    cache.insert(row.id, v.clone());
    Ok(Json(v))
}

/// `POST /v1/design`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DesignBody {
    /// The done study whose input is asked.
    study: i64,
    quantity: String,
    target: f64,
    #[serde(default = "default_ht_range")]
    ht_range: [f64; 2],
    #[serde(default)]
    uncertainty: Option<crate::studies::StudyUncertainty>,
}

fn default_ht_range() -> [f64; 2] {
    [0.05, 0.45]
}

/// `POST /v1/design`: which hematocrit gives the target on a done study's input (`hemoflux
/// design`); refused naming the field, nothing stored.
async fn design_query(State(s): State<AppState>, body: Bytes) -> Result<Json<Value>, ApiError> {
    let v: Value = hemoflux_jobs::body::object(&body)?;
    let q: DesignBody = serde_path_to_error::deserialize(v).map_err(FieldError::from_path_error)?;
    let row = existing_study(&s, &q.study.to_string()).await?;
    let input = row.input.clone().ok_or_else(|| {
        ApiError::Conflict(format!(
            "study {} has no assembled input: it is {}",
            row.id, row.state
        ))
    })?;
    let answer = tokio::task::spawn_blocking(move || {
        use hemoflux_core::theory::design::{design, DesignRequest};
        let theory = hemoflux_core::theory::TheoryInput::from_json(&input.to_string())?;
        let request = DesignRequest {
            quantity: q.quantity,
            target: q.target,
            ht_range: (q.ht_range[0], q.ht_range[1]),
            d_bar: theory.d_bar,
        };
        let draws = q.uncertainty.map(|u| u.request());
        design(&theory, &request, draws.as_ref())
    })
    .await
    .map_err(anyhow::Error::from)?;
    match answer {
        Ok(a) => Ok(Json(json!({ "study": row.id, "design": a }))),
        Err(hemoflux_core::theory::TheoryError::InvalidInput { field, reason }) => {
            Err(ApiError::BadRequest(FieldError::new(field, reason)))
        }
        Err(e) => Err(ApiError::Conflict(format!("study {}: {e}", row.id))),
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TableQuery {
    lz: f64,
    ca: f64,
    fidelity: hemoflux_jobs::spec::Fidelity,
    dx: Option<f64>,
    dx_end: Option<f64>,
    sphere_diameter_um: Option<f64>,
    #[serde(default)]
    orientation: hemoflux_jobs::spec::Orientation,
    settle_time: Option<f64>,
}

/// The query of `GET /v1/tables/{pair}` read and checked (numbers where they parse, the field named
/// on error), and the sweep pairs whose results make the table (cp: cp and pc; cs: cs and sc).
fn table_query(
    pair: &str,
    raw: std::collections::HashMap<String, String>,
) -> Result<(TableQuery, &'static [&'static str]), ApiError> {
    // The query as a JSON object (numbers where they parse), read with the field named on error.
    let object: serde_json::Map<String, Value> = raw
        .into_iter()
        .map(|(k, v)| {
            let value = v
                .parse::<f64>()
                .ok()
                .and_then(serde_json::Number::from_f64)
                .map_or(Value::String(v), Value::Number);
            (k, value)
        })
        .collect();
    let q: TableQuery = serde_path_to_error::deserialize(Value::Object(object))
        .map_err(|e| ApiError::BadRequest(FieldError::from_path_error(e)))?;
    let parts: &'static [&'static str] = match pair {
        "cc" => &["cc"],
        "pp" => &["pp"],
        "cp" => &["cp", "pc"],
        "cs" => &["cs", "sc"],
        other => {
            return Err(ApiError::BadRequest(FieldError::new(
                "pair",
                format!("expected cc, cp, cs or pp, got {other}"),
            )))
        }
    };
    match (pair, q.sphere_diameter_um) {
        ("cs", None) => {
            return Err(ApiError::BadRequest(FieldError::new(
                "sphere_diameter_um",
                "required with pair cs",
            )))
        }
        ("cs", Some(_)) | (_, None) => {}
        (_, Some(_)) => {
            return Err(ApiError::BadRequest(FieldError::new(
                "sphere_diameter_um",
                "only with pair cs",
            )))
        }
    }
    for (field, v) in [("lz", q.lz), ("ca", q.ca)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(ApiError::BadRequest(FieldError::new(
                field,
                format!("must be a finite number > 0, got {v}"),
            )));
        }
    }
    Ok((q, parts))
}

/// `GET /v1/tables/{pair}?lz=&ca=&fidelity=[&dx=][&dx_end=][&orientation=][&settle_time=]`: the Δ table of the
/// stored collisions of that pair in that channel (docs/api.md "Tables").
async fn cached_table(
    State(s): State<AppState>,
    Path(pair): Path<String>,
    Query(raw): Query<std::collections::HashMap<String, String>>,
) -> Result<Json<Value>, ApiError> {
    let (q, parts) = table_query(&pair, raw)?;
    let dx = q.dx.unwrap_or(hemoflux_jobs::spec::DEFAULT_DX);
    let fidelity = serde_json::to_value(q.fidelity).map_err(anyhow::Error::from)?;
    let same = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => (a - b).abs() <= 1e-9 * b.abs().max(1.0),
        (None, None) => true,
        _ => false,
    };
    // Platelet pairs have no cell to orient: their jobs always carry the default.
    let orientation = match pair.as_str() {
        "pp" => hemoflux_jobs::spec::Orientation::default(),
        _ => q.orientation,
    };
    let released = |r: &crate::store::ResultRow| {
        r.spec
            .get("orientation")
            .map_or(Ok(hemoflux_jobs::spec::Orientation::default()), |v| {
                serde_json::from_value(v.clone())
            })
            .is_ok_and(|o| o == orientation)
    };
    // Only cell pairs are continued; 0 is the run without continuation.
    let settle_time = q.settle_time.filter(|t| *t != 0.0);
    let mut sets = Vec::with_capacity(parts.len());
    for part in parts {
        let continued = if *part == "cc" { settle_time } else { None };
        let rows: Vec<_> = s
            .store
            .collision_results(part, fidelity.as_str().unwrap_or_default())
            .await?
            .into_iter()
            .filter(|r| {
                let f = |k: &str| r.spec.get(k).and_then(Value::as_f64);
                same(f("lz"), Some(q.lz))
                    && same(f("ca"), Some(q.ca))
                    && same(f("dx"), Some(dx))
                    && same(f("dx_end"), q.dx_end)
                    && same(f("sphere_diameter_um"), q.sphere_diameter_um)
                    && same(f("settle_time"), continued)
                    && released(r)
            })
            .collect();
        if rows.is_empty() {
            return Err(ApiError::NotFound(format!(
                "stored {part} collisions at lz = {}, ca = {}, fidelity {}, dx = {dx}, release {}",
                q.lz,
                q.ca,
                fidelity.as_str().unwrap_or_default(),
                serde_json::to_value(orientation)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_owned))
                    .unwrap_or_default()
            )));
        }
        sets.push(rows);
    }
    let table = studies::cached_table(q.lz, &sets[0], sets.get(1).map(Vec::as_slice))
        .map_err(|e| anyhow::anyhow!("assembling the {pair} table: {e}"))?;
    // Each entry's mean over its release phases, their spread and late change, by sweep pair.
    let mut entries = serde_json::Map::new();
    for (part, rows) in parts.iter().zip(&sets) {
        let e = studies::entries(rows).map_err(|e| anyhow::anyhow!("{part} entries: {e}"))?;
        entries.insert((*part).to_string(), json!(e));
    }
    Ok(Json(json!({
        "pair": pair,
        "lz": q.lz,
        "ca": q.ca,
        "fidelity": q.fidelity,
        "dx": dx,
        "dx_end": q.dx_end,
        "orientation": orientation,
        "settle_time": settle_time,
        "results": sets.iter().map(Vec::len).collect::<Vec<_>>(),
        "entries": entries,
        "table": table,
    })))
}

async fn cancel_sweep(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let id = existing_sweep(&s, &id).await?;
    Ok(Json(
        json!({ "id": id, "cancelled_jobs": s.store.cancel_sweep(id).await? }),
    ))
}

async fn retry_sweep(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let id = existing_sweep(&s, &id).await?;
    Ok(Json(
        json!({ "id": id, "requeued_jobs": s.store.retry_sweep(id).await? }),
    ))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RemoveRequest {
    reason: String,
}

/// Removes a stored result (an operator's correction of one that is wrong): kept aside with its
/// reason, the job queued again, its studies solved anew ([`crate::store::Store::remove_result`]);
/// audited in the log.
async fn remove_result(
    State(s): State<AppState>,
    Path(job_id): Path<String>,
    body: Bytes,
) -> Result<Json<Value>, ApiError> {
    let req: RemoveRequest = parse(&body)?;
    let n = req.reason.trim().chars().count();
    if n == 0 || n > MESSAGE_LIMIT {
        return Err(ApiError::BadRequest(FieldError::new(
            "reason",
            format!("must be 1 to {MESSAGE_LIMIT} characters, got {n}"),
        )));
    }
    let Some(removal) = s.store.remove_result(&job_id, req.reason.trim()).await? else {
        return Err(ApiError::NotFound(format!("a result for job {job_id}")));
    };
    tracing::warn!(job = %job_id, reason = %req.reason.trim(), state = %removal.state, studies = ?removal.studies, "result removed");
    Ok(Json(
        json!({ "job_id": job_id, "state": removal.state, "studies": removal.studies }),
    ))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LeaseRequest {
    worker: String,
    host: String,
}

async fn lease(State(s): State<AppState>, body: Bytes) -> Result<Response, ApiError> {
    let req: LeaseRequest = parse(&body)?;
    check_name("worker", &req.worker)?;
    check_name("host", &req.host)?;
    s.workers
        .seen(&req.worker, &req.host, hemoflux_jobs::protocol::now_ms());
    match s.store.lease(&req.worker, &req.host, s.lease_ms).await? {
        Some(lease) => Ok(Json(lease).into_response()),
        None => Ok(StatusCode::NO_CONTENT.into_response()),
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LeaseRef {
    job_id: String,
    lease_token: String,
}

async fn heartbeat(State(s): State<AppState>, body: Bytes) -> Result<Json<Value>, ApiError> {
    let req: LeaseRef = parse(&body)?;
    if s.store
        .heartbeat(&req.job_id, &req.lease_token, s.lease_ms)
        .await?
    {
        Ok(Json(json!({ "lease_ms": s.lease_ms })))
    } else {
        Err(ApiError::Conflict("the lease is no longer yours".into()))
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CompleteRequest {
    job_id: String,
    lease_token: String,
    output: Value,
    provenance: Provenance,
}

async fn complete(State(s): State<AppState>, body: Bytes) -> Result<Json<Value>, ApiError> {
    let req: CompleteRequest = parse(&body)?;
    check_provenance(&req.provenance, Some(hemoflux_jobs::protocol::now_ms()))?;
    // The output must be what the job's kind promises (a job unknown here is refused below as a
    // lease that does not exist).
    if let Some(spec) = s.store.job_spec(&req.job_id).await? {
        hemoflux_jobs::spec::check_output(&spec, &req.output)?;
    }
    match s
        .store
        .complete(&req.job_id, &req.lease_token, &req.output, &req.provenance)
        .await?
    {
        Completion::Accepted => {
            spawn_advance(&s.store);
            Ok(Json(json!({ "accepted": true })))
        }
        Completion::AlreadyDone => Err(ApiError::Conflict("the job already has a result".into())),
        Completion::Rejected => Err(ApiError::Conflict("no such lease for this job".into())),
        Completion::Ended => Err(ApiError::Conflict(
            "this lease was ended by its worker (failed or released): it cannot complete the job"
                .into(),
        )),
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FailRequest {
    job_id: String,
    lease_token: String,
    message: String,
    retryable: bool,
}

async fn fail(State(s): State<AppState>, body: Bytes) -> Result<Json<Value>, ApiError> {
    let req: FailRequest = parse(&body)?;
    let n = req.message.chars().count();
    if n > MESSAGE_LIMIT {
        return Err(ApiError::BadRequest(FieldError::new(
            "message",
            format!("{n} characters, the most is {MESSAGE_LIMIT}"),
        )));
    }
    if s.store
        .fail(&req.job_id, &req.lease_token, &req.message, req.retryable)
        .await?
    {
        spawn_advance(&s.store);
        Ok(Json(json!({ "recorded": true })))
    } else {
        Err(ApiError::Conflict("the lease is no longer yours".into()))
    }
}

async fn release(State(s): State<AppState>, body: Bytes) -> Result<Json<Value>, ApiError> {
    let req: LeaseRef = parse(&body)?;
    if s.store.release(&req.job_id, &req.lease_token).await? {
        Ok(Json(json!({ "released": true })))
    } else {
        Err(ApiError::Conflict("the lease is no longer yours".into()))
    }
}

async fn metrics(State(s): State<AppState>) -> Result<Response, ApiError> {
    let (c, results, crashes) = s.store.totals().await?;
    let mut out = String::from(
        "# HELP hemoflux_jobs Jobs in the store by state.\n# TYPE hemoflux_jobs gauge\n",
    );
    for (state, n) in [
        ("queued", c.queued),
        ("leased", c.leased),
        ("done", c.done),
        ("failed", c.failed),
        ("cancelled", c.cancelled),
    ] {
        out.push_str(&format!("hemoflux_jobs{{state=\"{state}\"}} {n}\n"));
    }
    out.push_str(&format!(
        "# HELP hemoflux_results_total Accepted results.\n# TYPE hemoflux_results_total counter\nhemoflux_results_total {results}\n\
         # HELP hemoflux_crashes_total Leases that expired.\n# TYPE hemoflux_crashes_total counter\nhemoflux_crashes_total {crashes}\n"
    ));
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out).into_response())
}

async fn openapi() -> Json<Value> {
    Json(
        serde_json::from_str(include_str!("openapi.json"))
            .expect("the bundled OpenAPI document is valid JSON"),
    )
}

#[cfg(test)]
mod tests {
    use super::ReadBudget;
    use std::time::{Duration, Instant};

    /// The API description and the router agree: every route of [`super::router`] (read from its
    /// source, each `.route("PATH", METHOD(…))`) is a path and method of `openapi.json`, and every
    /// path and method there is a route. A route added without its document fails here.
    #[test]
    fn the_openapi_document_describes_every_route_and_no_other() {
        let source = include_str!("api.rs");
        let body = source
            .split("pub fn router(")
            .nth(1)
            .and_then(|rest| rest.split("\n}\n").next())
            .expect("the router's function");
        let mut routes = std::collections::BTreeSet::new();
        for line in body.lines().map(str::trim) {
            let Some(rest) = line.strip_prefix(".route(\"") else {
                continue;
            };
            let (path, call) = rest.split_once("\", ").expect("a route's path and handler");
            let method = call.split('(').next().expect("a method router");
            routes.insert((path.to_string(), method.to_string()));
        }
        assert!(
            routes.len() > 10,
            "the router's routes were read: {routes:?}"
        );
        let doc: serde_json::Value = serde_json::from_str(include_str!("openapi.json")).unwrap();
        let mut documented = std::collections::BTreeSet::new();
        for (path, ops) in doc["paths"].as_object().expect("paths") {
            for method in ops.as_object().expect("operations").keys() {
                documented.insert((path.clone(), method.clone()));
            }
        }
        let missing: Vec<_> = routes.difference(&documented).collect();
        let extra: Vec<_> = documented.difference(&routes).collect();
        assert!(
            missing.is_empty() && extra.is_empty(),
            "routes without a document: {missing:?}; documented without a route: {extra:?}"
        );
    }

    /// The bucket starts full at one second's worth, refills at the rate and never beyond it, and
    /// an answer that overdraws it waits for the deficit at the rate.
    #[test]
    fn the_read_budget_is_a_token_bucket_of_one_second() {
        let t0 = Instant::now();
        let budget = ReadBudget::new(1000.0);
        assert_eq!(budget.take(600, t0), Duration::ZERO);
        assert_eq!(budget.take(400, t0), Duration::ZERO);
        // Empty: 500 bytes more wait half a second, and the next 500 a second.
        assert_eq!(budget.take(500, t0), Duration::from_millis(500));
        assert_eq!(budget.take(500, t0), Duration::from_secs(1));
        // Two seconds on, the deficit of 1000 is paid and the bucket is full again, not fuller.
        let later = t0 + Duration::from_secs(4);
        assert_eq!(budget.take(1000, later), Duration::ZERO);
        assert_eq!(budget.take(100, later), Duration::from_millis(100));
        // A clock read out of order refills nothing.
        assert_eq!(budget.take(100, t0), Duration::from_millis(200));
    }
}
