//! The SQLite store of the sweep service, through sqlx with the migrations under `migrations/`.
//!
//! One connection does all the work (SQLite has one writer anyway), in WAL mode with a busy timeout, so
//! every operation below is one transaction and the database is the only truth: a coordinator that dies
//! and restarts on the same file loses nothing.

use std::path::Path;
use std::str::FromStr;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous,
};
use sqlx::Row;

use crate::transitions::{self, CompleteDecision, JobState};
use hemoflux_jobs::protocol::{now_ms, Lease, Provenance};
use hemoflux_jobs::spec::{JobSpec, SweepRequest, SOLVER_VERSION};

/// Random-enough lease token: 128 bits from the clock, the process and a counter, hashed.
fn new_token() -> String {
    use sha2::{Digest, Sha256};
    use std::sync::atomic::AtomicU64;
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let t = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let mut h = Sha256::new();
    h.update(format!("{t}:{}:{n}:{:p}", std::process::id(), &COUNTER).as_bytes());
    h.finalize()
        .iter()
        .take(16)
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The schema's migrations (`migrations/`, one file per migration), embedded in the binary: version,
/// description (the file name's, as sqlx reads it) and SQL. sqlx checks each applied migration's
/// checksum against this text, so an edited landed migration stops the store at startup.
/// `embedded_migrations_are_the_directory` keeps the list equal to the directory.
const MIGRATIONS: [(i64, &str, &str); 4] = [
    (
        20261212000001,
        "sweeps",
        include_str!("../../migrations/20261212000001_sweeps.sql"),
    ),
    (
        20261213000001,
        "studies",
        include_str!("../../migrations/20261213000001_studies.sql"),
    ),
    (
        20261224000001,
        "removed results",
        include_str!("../../migrations/20261224000001_removed_results.sql"),
    ),
    (
        20261225000001,
        "study rounds",
        include_str!("../../migrations/20261225000001_study_rounds.sql"),
    ),
];

/// [`MIGRATIONS`] as a source for sqlx's migrator (the `migrate!` macro would read the directory at
/// compile time, at the cost of building sqlx a second time for the host).
#[derive(Debug)]
struct EmbeddedMigrations;

impl<'s> sqlx::migrate::MigrationSource<'s> for EmbeddedMigrations {
    fn resolve(
        self,
    ) -> std::pin::Pin<
        Box<
            dyn std::future::Future<
                    Output = Result<Vec<sqlx::migrate::Migration>, sqlx::error::BoxDynError>,
                > + Send
                + 's,
        >,
    > {
        Box::pin(async {
            Ok(MIGRATIONS
                .iter()
                .map(|&(version, description, sql)| {
                    sqlx::migrate::Migration::new(
                        version,
                        description.into(),
                        sqlx::migrate::MigrationType::Simple,
                        sql.into(),
                        sql.starts_with("-- no-transaction"),
                    )
                })
                .collect())
        })
    }
}

/// Read-only connections beside the writer.
pub const READERS: u32 = 4;

/// The store.
#[derive(Debug, Clone)]
pub struct Store {
    /// The one writer: every statement that changes the store goes through it, in order.
    pool: SqlitePool,
    /// Readers beside it ([`READERS`] read-only connections; WAL lets them read while the writer
    /// writes), so that a client looping a large read does not hold up the workers.
    read: SqlitePool,
    last_expiry: Arc<AtomicI64>,
    /// Held while studies are checked for completion, so that one solve runs at a time.
    pub study_lock: Arc<tokio::sync::Mutex<()>>,
    /// A check of the studies is scheduled and has not started: more job ends need no other.
    pub check_pending: Arc<std::sync::atomic::AtomicBool>,
    /// Attempts after which a job that keeps crashing or failing is failed for good.
    pub max_attempts: i64,
}

/// Counts of a sweep's jobs per state.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct SweepCounts {
    /// Waiting.
    pub queued: i64,
    /// Running.
    pub leased: i64,
    /// Finished with a result.
    pub done: i64,
    /// Failed for good.
    pub failed: i64,
    /// Cancelled.
    pub cancelled: i64,
}

impl SweepCounts {
    /// From rows of (state, count).
    fn from_rows(rows: Vec<sqlx::sqlite::SqliteRow>) -> Self {
        let mut c = SweepCounts::default();
        for r in rows {
            c.set(&r.get::<String, _>(0), r.get(1));
        }
        c
    }

    /// Sets the count of jobs in `state`.
    fn set(&mut self, state: &str, n: i64) {
        *match state {
            "queued" => &mut self.queued,
            "leased" => &mut self.leased,
            "done" => &mut self.done,
            "failed" => &mut self.failed,
            _ => &mut self.cancelled,
        } = n;
    }

    /// All jobs.
    pub fn total(&self) -> i64 {
        self.queued + self.leased + self.done + self.failed + self.cancelled
    }
}

/// A job as listed by [`Store::jobs_page`].
#[derive(Debug, Clone, Serialize)]
pub struct JobListing {
    /// Job id (the hash of its canonical spec and the solver version).
    pub id: String,
    /// Its kind.
    pub kind: String,
    /// queued, leased, done, failed or cancelled.
    pub state: String,
    /// Its spec.
    pub spec: serde_json::Value,
    /// Leases handed out.
    pub attempts: i64,
    /// Leases that expired.
    pub crashes: i64,
    /// The worker holding its lease, or the last that held one.
    pub worker: Option<String>,
    /// When it was created, ms since the epoch.
    pub created_ms: i64,
    /// When its state last changed.
    pub updated_ms: i64,
    /// For a failed job, the message of its last attempt.
    pub error: Option<String>,
}

/// A lease held, as [`Store::leases`] lists it.
#[derive(Debug, Clone)]
pub struct HeldLease {
    /// The job.
    pub job_id: String,
    /// The worker holding it.
    pub worker: String,
    /// Its host.
    pub host: String,
    /// When the lease expires unless renewed, ms since the epoch.
    pub expires_ms: i64,
}

/// A sweep as listed by [`Store::sweeps_page`].
#[derive(Debug, Clone, Serialize)]
pub struct SweepListing {
    /// Sweep id.
    pub id: i64,
    /// The request as submitted.
    pub request: serde_json::Value,
    /// Submission time, ms since the epoch.
    pub created_ms: i64,
    /// Whether it was cancelled.
    pub cancelled: bool,
    /// Its jobs per state.
    pub counts: SweepCounts,
}

/// A result row of a sweep.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ResultRow {
    /// Job id.
    pub job_id: String,
    /// The job.
    pub spec: serde_json::Value,
    /// State.
    pub state: String,
    /// Output, when done.
    pub output: Option<serde_json::Value>,
    /// Worker that produced it.
    pub worker: Option<String>,
    /// CPU seconds.
    pub cpu_seconds: Option<f64>,
    /// Why the job failed (the last attempt's message), when it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// A [`ResultRow`] with its spec and output as the JSON text stored.
#[derive(Debug, Clone)]
pub struct StoredResultRow {
    /// Job id.
    pub job_id: String,
    /// The job's canonical JSON.
    pub spec: String,
    /// State.
    pub state: String,
    /// Output JSON, when done.
    pub output: Option<String>,
    /// Worker that produced it.
    pub worker: Option<String>,
    /// CPU seconds.
    pub cpu_seconds: Option<f64>,
    /// Why the job failed, when it did.
    pub error: Option<String>,
}

impl StoredResultRow {
    /// Appends this row as the JSON object [`ResultRow`] serializes to, the stored spec and output
    /// written as they are (no parse and no second serialization).
    pub fn write_json(&self, out: &mut String) {
        let text = |v: &str| serde_json::to_string(v).unwrap_or_else(|_| "null".into());
        out.push_str("{\"job_id\":");
        out.push_str(&text(&self.job_id));
        out.push_str(",\"spec\":");
        out.push_str(&self.spec);
        out.push_str(",\"state\":");
        out.push_str(&text(&self.state));
        out.push_str(",\"output\":");
        out.push_str(self.output.as_deref().unwrap_or("null"));
        out.push_str(",\"worker\":");
        out.push_str(&self.worker.as_deref().map_or_else(|| "null".into(), text));
        out.push_str(",\"cpu_seconds\":");
        out.push_str(&self.cpu_seconds.filter(|c| c.is_finite()).map_or_else(
            || "null".into(),
            |c| serde_json::to_string(&c).unwrap_or_else(|_| "null".into()),
        ));
        if let Some(e) = &self.error {
            out.push_str(",\"error\":");
            out.push_str(&text(e));
        }
        out.push('}');
    }
}

/// What happened to a submitted sweep.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepCreated {
    /// Sweep id.
    pub id: i64,
    /// Jobs in the sweep.
    pub jobs: usize,
    /// Jobs created by this submission.
    pub new_jobs: usize,
    /// Jobs that already existed (done, running or queued by an earlier sweep).
    pub cached_jobs: usize,
}

/// A study as stored.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StudyRow {
    /// Study id.
    pub id: i64,
    /// The request as submitted.
    pub request: serde_json::Value,
    /// `running`, `done`, `failed` or `cancelled`.
    pub state: String,
    /// The theory input assembled from the results, once they are all in.
    pub input: Option<serde_json::Value>,
    /// The solved profiles, when done.
    pub profile: Option<serde_json::Value>,
    /// Why it failed or was cancelled.
    pub error: Option<String>,
    /// Profile solves run (0, or 1 once it ended after its input was assembled).
    pub solves: i64,
    /// Submission time, ms since the epoch.
    pub created_ms: i64,
    /// End time.
    pub ended_ms: Option<i64>,
}

/// How a study ends.
#[derive(Debug, Clone)]
pub enum StudyEnd {
    /// The profiles were solved.
    Done {
        /// The assembled theory input.
        input: serde_json::Value,
        /// The profiles.
        profile: serde_json::Value,
    },
    /// A job failed, or the results could not be assembled or solved.
    Failed {
        /// The assembled input, when the failure came after assembly.
        input: Option<serde_json::Value>,
        /// Why.
        error: String,
    },
    /// A job of it was cancelled.
    Cancelled {
        /// Which.
        reason: String,
    },
}

/// Outcome of a completion report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Completion {
    /// The result was stored.
    Accepted,
    /// The job already had a result; this one was not stored.
    AlreadyDone,
    /// The token was never issued for this job.
    Rejected,
    /// The worker ended this lease itself (failed or released it); the result was not stored.
    Ended,
}

/// What removing a result changed ([`Store::remove_result`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Removal {
    /// The job's state after it: `queued` (a live sweep holds it) or `cancelled`.
    pub state: String,
    /// The studies made running again, to be solved anew.
    pub studies: Vec<i64>,
}

impl Store {
    /// Opens (creating if needed) the database at `path` and applies the migrations.
    pub async fn open(path: &Path) -> anyhow::Result<Self> {
        let file = SqliteConnectOptions::from_str(&format!("sqlite://{}", path.display()))?
            .busy_timeout(Duration::from_secs(10));
        let opts = file
            .clone()
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .foreign_keys(true);
        let pool = SqlitePoolOptions::new()
            .max_connections(1)
            .connect_with(opts)
            .await
            .context("opening the database")?;
        sqlx::migrate::Migrator::new(EmbeddedMigrations)
            .await
            .context("reading the embedded migrations")?
            .run(&pool)
            .await
            .context("applying migrations")?;
        let read = SqlitePoolOptions::new()
            .max_connections(READERS)
            .connect_with(file.read_only(true))
            .await
            .context("opening the database's readers")?;
        Ok(Store {
            pool,
            read,
            last_expiry: Arc::new(AtomicI64::new(0)),
            study_lock: Arc::new(tokio::sync::Mutex::new(())),
            check_pending: Arc::new(std::sync::atomic::AtomicBool::new(false)),
            max_attempts: 3,
        })
    }

    /// Creates a sweep and its jobs; a job that exists already (same identity) is linked, not added
    /// (and queued again if it was cancelled; it then counts as new).
    pub async fn submit(
        &self,
        request: &SweepRequest,
        jobs: &[JobSpec],
    ) -> anyhow::Result<SweepCreated> {
        let mut tx = self.pool.begin().await?;
        let created = self.insert_sweep(&mut tx, request, jobs, now_ms()).await?;
        tx.commit().await?;
        Ok(created)
    }

    async fn insert_sweep(
        &self,
        tx: &mut sqlx::SqliteConnection,
        request: &SweepRequest,
        jobs: &[JobSpec],
        now: i64,
    ) -> anyhow::Result<SweepCreated> {
        let id: i64 = sqlx::query(
            "INSERT INTO sweeps (request, priority, created_ms) VALUES (?, ?, ?) RETURNING id",
        )
        .bind(serde_json::to_string(request)?)
        .bind(request.priority())
        .bind(now)
        .fetch_one(&mut *tx)
        .await?
        .get(0);
        let mut new_jobs = 0;
        // Points of one request that are the same job (0 and −0, 0.3 and 0.30000000000000004) count
        // once: the sweep holds each job once, and the answer's counts say so.
        let mut seen = std::collections::HashSet::with_capacity(jobs.len());
        for (position, job) in jobs.iter().enumerate() {
            let job_id = job.id();
            if !seen.insert(job_id.clone()) {
                continue;
            }
            // A job cancelled by an earlier sweep is queued again: this sweep needs it.
            let inserted = sqlx::query(
                "INSERT INTO jobs (id, kind, spec, state, priority, max_attempts, created_ms, updated_ms)
                 VALUES (?, ?, ?, 'queued', ?, ?, ?, ?)
                 ON CONFLICT (id) DO UPDATE SET state = 'queued', max_attempts = attempts + excluded.max_attempts,
                     updated_ms = excluded.updated_ms
                 WHERE jobs.state = 'cancelled'",
            )
            .bind(&job_id)
            .bind(job.kind())
            .bind(job.canonical_json())
            .bind(request.priority())
            .bind(self.max_attempts)
            .bind(now)
            .bind(now)
            .execute(&mut *tx)
            .await?
            .rows_affected();
            new_jobs += inserted as usize;
            sqlx::query("INSERT INTO sweep_jobs (sweep_id, job_id, position) VALUES (?, ?, ?) ON CONFLICT DO NOTHING")
                .bind(id)
                .bind(&job_id)
                .bind(position as i64)
                .execute(&mut *tx)
                .await?;
        }
        Ok(SweepCreated {
            id,
            jobs: seen.len(),
            new_jobs,
            cached_jobs: seen.len() - new_jobs,
        })
    }

    /// Creates a study, its sweeps and their jobs in one transaction: all of it or nothing.
    pub async fn submit_study(
        &self,
        request: &serde_json::Value,
        sweeps: &[(&str, SweepRequest, Vec<JobSpec>)],
    ) -> anyhow::Result<(i64, Vec<(String, SweepCreated)>)> {
        let now = now_ms();
        let mut tx = self.pool.begin().await?;
        let id: i64 = sqlx::query(
            "INSERT INTO studies (request, state, created_ms) VALUES (?, 'running', ?) RETURNING id",
        )
        .bind(request.to_string())
        .bind(now)
        .fetch_one(&mut *tx)
        .await?
        .get(0);
        let mut created = Vec::with_capacity(sweeps.len());
        for (role, request, jobs) in sweeps {
            let sweep = self.insert_sweep(&mut tx, request, jobs, now).await?;
            sqlx::query("INSERT INTO study_sweeps (study_id, sweep_id, role) VALUES (?, ?, ?)")
                .bind(id)
                .bind(sweep.id)
                .bind(role)
                .execute(&mut *tx)
                .await?;
            created.push((role.to_string(), sweep));
        }
        tx.commit().await?;
        Ok((id, created))
    }

    /// Queues a failed or cancelled study's failed and cancelled jobs again and sets it running, when
    /// it ended before a solve (a solve is deterministic: its inputs would not change) and has such
    /// jobs. Returns the jobs queued, or `None` (nothing changed) otherwise.
    pub async fn retry_study(&self, id: i64) -> anyhow::Result<Option<u64>> {
        let now = now_ms();
        let mut tx = self.pool.begin().await?;
        let n = sqlx::query(
            "UPDATE studies SET state = 'running', error = NULL, ended_ms = NULL
             WHERE id = ? AND state IN ('failed', 'cancelled') AND solves = 0",
        )
        .bind(id)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if n == 0 {
            return Ok(None);
        }
        let sweeps: Vec<i64> = sqlx::query("SELECT sweep_id FROM study_sweeps WHERE study_id = ?")
            .bind(id)
            .fetch_all(&mut *tx)
            .await?
            .into_iter()
            .map(|r| r.get(0))
            .collect();
        let mut jobs = 0;
        for sweep in sweeps {
            jobs += self.requeue(&mut tx, sweep, now).await?;
        }
        if jobs == 0 {
            // Nothing to run again (it failed in assembly): the same results would fail the same way.
            return Ok(None);
        }
        tx.commit().await?;
        Ok(Some(jobs))
    }

    /// A study's row, if it exists.
    pub async fn study(&self, id: i64) -> anyhow::Result<Option<StudyRow>> {
        let r = sqlx::query(
            "SELECT id, request, state, input, profile, error, solves, created_ms, ended_ms FROM studies WHERE id = ?",
        )
        .bind(id)
        .fetch_optional(&self.read)
        .await?;
        r.map(|r| {
            let json = |k: usize| -> anyhow::Result<Option<serde_json::Value>> {
                let v: Option<String> = r.get(k);
                Ok(v.map(|v| serde_json::from_str(&v)).transpose()?)
            };
            Ok(StudyRow {
                id: r.get(0),
                request: serde_json::from_str(&r.get::<String, _>(1))?,
                state: r.get(2),
                input: json(3)?,
                profile: json(4)?,
                error: r.get(5),
                solves: r.get(6),
                created_ms: r.get(7),
                ended_ms: r.get(8),
            })
        })
        .transpose()
    }

    /// A study's sweeps: (role, sweep id), in submission order.
    pub async fn study_sweeps(&self, id: i64) -> anyhow::Result<Vec<(String, i64)>> {
        let rows = sqlx::query(
            "SELECT role, sweep_id FROM study_sweeps WHERE study_id = ? ORDER BY sweep_id",
        )
        .bind(id)
        .fetch_all(&self.read)
        .await?;
        Ok(rows.into_iter().map(|r| (r.get(0), r.get(1))).collect())
    }

    /// The reports of an adaptive study's ended rounds, round 0 first.
    pub async fn study_rounds(&self, id: i64) -> anyhow::Result<Vec<serde_json::Value>> {
        let rows = sqlx::query("SELECT report FROM study_rounds WHERE study_id = ? ORDER BY round")
            .bind(id)
            .fetch_all(&self.pool)
            .await?;
        rows.into_iter()
            .map(|r| Ok(serde_json::from_str(&r.get::<String, _>(0))?))
            .collect()
    }

    /// Whether a sweep of the study was cancelled (and not retried since): the study was cancelled,
    /// even when no queued job was left to cancel.
    pub async fn study_cancel_requested(&self, id: i64) -> anyhow::Result<bool> {
        let n: i64 = sqlx::query(
            "SELECT COUNT(*) FROM study_sweeps ss JOIN sweeps w ON w.id = ss.sweep_id
             WHERE ss.study_id = ? AND w.cancelled = 1",
        )
        .bind(id)
        .fetch_one(&self.pool)
        .await?
        .get(0);
        Ok(n > 0)
    }

    /// An adaptive study's promoted jobs not yet ended (queued or leased, in rounds ≥ 1).
    pub async fn refinement_in_flight(&self, id: i64) -> anyhow::Result<i64> {
        Ok(sqlx::query(
            "SELECT COUNT(DISTINCT j.id) FROM study_sweeps ss JOIN sweep_jobs sj ON sj.sweep_id = ss.sweep_id
             JOIN jobs j ON j.id = sj.job_id
             WHERE ss.study_id = ? AND ss.round > 0 AND j.state IN ('queued', 'leased')",
        )
        .bind(id)
        .fetch_one(&self.pool)
        .await?
        .get(0))
    }

    /// Ends round `round` of a running adaptive study: its report and the next round's sweeps and
    /// jobs in one transaction. Nothing changes, and `false` is returned, when the study is no
    /// longer running, has a job or a sweep cancelled, or the round was ended already (a second coordinator
    /// check, or one after a restart that finds it written).
    pub async fn advance_round(
        &self,
        id: i64,
        round: i64,
        report: &serde_json::Value,
        sweeps: &[(&str, SweepRequest, Vec<JobSpec>)],
    ) -> anyhow::Result<bool> {
        let now = now_ms();
        let mut tx = self.pool.begin().await?;
        let live: i64 = sqlx::query(
            "SELECT COUNT(*) FROM studies s WHERE s.id = ? AND s.state = 'running'
               AND NOT EXISTS (SELECT 1 FROM study_sweeps ss JOIN sweep_jobs sj ON sj.sweep_id = ss.sweep_id
                               JOIN jobs j ON j.id = sj.job_id
                               WHERE ss.study_id = s.id AND j.state = 'cancelled')
               AND NOT EXISTS (SELECT 1 FROM study_sweeps ss JOIN sweeps w ON w.id = ss.sweep_id
                               WHERE ss.study_id = s.id AND w.cancelled = 1)",
        )
        .bind(id)
        .fetch_one(&mut *tx)
        .await?
        .get(0);
        if live == 0 {
            return Ok(false);
        }
        let inserted = sqlx::query(
            "INSERT INTO study_rounds (study_id, round, report, created_ms) VALUES (?, ?, ?, ?)
             ON CONFLICT DO NOTHING",
        )
        .bind(id)
        .bind(round)
        .bind(report.to_string())
        .bind(now)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if inserted == 0 {
            return Ok(false);
        }
        for (role, request, jobs) in sweeps {
            let sweep = self.insert_sweep(&mut tx, request, jobs, now).await?;
            sqlx::query(
                "INSERT INTO study_sweeps (study_id, sweep_id, role, round) VALUES (?, ?, ?, ?)",
            )
            .bind(id)
            .bind(sweep.id)
            .bind(role)
            .bind(round + 1)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(true)
    }

    /// Ids of the studies still running.
    pub async fn running_studies(&self) -> anyhow::Result<Vec<i64>> {
        let rows = sqlx::query("SELECT id FROM studies WHERE state = 'running' ORDER BY id")
            .fetch_all(&self.read)
            .await?;
        Ok(rows.into_iter().map(|r| r.get(0)).collect())
    }

    /// Ends a running study (`done` with its input and profile; `failed` or `cancelled` with a
    /// reason). A study that ends with an assembled input had its profiles solved, and that solve is
    /// counted. Only a running study changes, so a study ends, and is solved, at most once; returns
    /// whether this call ended it.
    pub async fn end_study(&self, id: i64, end: &StudyEnd) -> anyhow::Result<bool> {
        let (state, input, profile, error) = match end {
            StudyEnd::Done { input, profile } => (
                "done",
                Some(input.to_string()),
                Some(profile.to_string()),
                None,
            ),
            StudyEnd::Failed { input, error } => (
                "failed",
                input.as_ref().map(|v| v.to_string()),
                None,
                Some(error.as_str()),
            ),
            StudyEnd::Cancelled { reason } => ("cancelled", None, None, Some(reason.as_str())),
        };
        let n = sqlx::query(
            "UPDATE studies SET state = ?, input = ?, profile = ?, error = ?,
                 solves = solves + (CASE WHEN ? IS NULL THEN 0 ELSE 1 END), ended_ms = ?
             WHERE id = ? AND state = 'running'",
        )
        .bind(state)
        .bind(&input)
        .bind(profile)
        .bind(error)
        .bind(&input)
        .bind(now_ms())
        .bind(id)
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n == 1)
    }

    /// Returns expired leases to the queue (or fails the job after `max_attempts`), counting a crash.
    pub async fn expire_leases(&self) -> anyhow::Result<u64> {
        let mut conn = self.pool.acquire().await?;
        expire_on(&mut conn).await
    }

    /// [`Store::expire_leases`] if the writer is free now, else nothing (`Ok(0)`): for reads, which
    /// must not wait behind a long write (a 20 000-job submission takes seconds); the coordinator
    /// expires leases every two seconds and on every lease anyway.
    pub async fn expire_leases_unless_busy(&self) -> anyhow::Result<u64> {
        match self.pool.try_acquire() {
            Some(mut conn) => expire_on(&mut conn).await,
            None => Ok(0),
        }
    }

    /// Gives every open lease `lease_ms` from now (never less than it had): called when a
    /// coordinator starts, so that the time it was down does not count against its workers. A
    /// crash is a lease that expired while the coordinator was up: a worker that is alive
    /// heartbeats within the extension and keeps its job; one that died with the coordinator's
    /// outage loses it `lease_ms` after the restart, counted once. Returns the leases extended.
    pub async fn extend_open_leases(&self, lease_ms: i64) -> anyhow::Result<u64> {
        let until = now_ms() + lease_ms;
        Ok(sqlx::query(
            "UPDATE jobs SET lease_expires_ms = MAX(lease_expires_ms, ?) WHERE state = 'leased'",
        )
        .bind(until)
        .execute(&self.pool)
        .await?
        .rows_affected())
    }

    /// Claims the highest-priority queued job for `worker` with one UPDATE … RETURNING (a trigger opens
    /// the attempt row in the same statement). Expired leases are returned first, at most every 200 ms.
    pub async fn lease(
        &self,
        worker: &str,
        host: &str,
        lease_ms: i64,
    ) -> anyhow::Result<Option<Lease>> {
        let now = now_ms();
        if now - self.last_expiry.load(Ordering::Relaxed) >= 200 {
            self.last_expiry.store(now, Ordering::Relaxed);
            self.expire_leases().await?;
        }
        let token = new_token();
        let row = sqlx::query(
            "UPDATE jobs SET state = 'leased', lease_token = ?, lease_worker = ?, lease_host = ?, lease_expires_ms = ?,
                 attempts = attempts + 1, updated_ms = ?
             WHERE id = (SELECT id FROM jobs WHERE state = 'queued' ORDER BY priority DESC, created_ms, id LIMIT 1)
             RETURNING id, spec, attempts",
        )
        .bind(&token)
        .bind(worker)
        .bind(host)
        .bind(now + lease_ms)
        .bind(now)
        .fetch_optional(&self.pool)
        .await?;
        let Some(row) = row else {
            return Ok(None);
        };
        let job_id: String = row.get(0);
        let spec: String = row.get(1);
        let attempt: i64 = row.get(2);
        Ok(Some(Lease {
            job_id,
            spec: serde_json::from_str(&spec)?,
            lease_token: token,
            attempt,
            lease_ms,
        }))
    }

    /// Extends a live lease; `false` if the lease is no longer the caller's.
    pub async fn heartbeat(
        &self,
        job_id: &str,
        token: &str,
        lease_ms: i64,
    ) -> anyhow::Result<bool> {
        let now = now_ms();
        let n = sqlx::query(
            "UPDATE jobs SET lease_expires_ms = ?, updated_ms = ?
             WHERE id = ? AND state = 'leased' AND lease_token = ? AND lease_expires_ms >= ?",
        )
        .bind(now + lease_ms)
        .bind(now)
        .bind(job_id)
        .bind(token)
        .bind(now)
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n == 1)
    }

    /// Stores a result, at most once per job, fenced by the lease token (see
    /// [`transitions::on_complete`]): one INSERT … SELECT that only inserts when the token was issued
    /// for this job and the job has no result yet; a trigger then closes the job and its attempt. Only a
    /// refused result costs a second query, to say why.
    pub async fn complete(
        &self,
        job_id: &str,
        token: &str,
        output: &serde_json::Value,
        prov: &Provenance,
    ) -> anyhow::Result<Completion> {
        let now = now_ms();
        let inserted = sqlx::query(
            "INSERT INTO results (job_id, output, solver_version, fidelity, worker, host, started_ms, ended_ms, cpu_seconds, lease_token)
             SELECT j.id, ?, ?, CASE WHEN j.kind = 'probe' THEN NULL ELSE json_extract(j.spec, '$.fidelity') END,
                    ?, ?, ?, ?, ?, ?
             FROM jobs j
             WHERE j.id = ? AND j.state != 'done'
               AND EXISTS (SELECT 1 FROM attempts a WHERE a.job_id = j.id AND a.token = ?
                           AND (a.outcome IS NULL OR a.outcome NOT IN ('failed', 'released')))
             ON CONFLICT (job_id) DO NOTHING",
        )
        .bind(output.to_string())
        .bind(SOLVER_VERSION)
        .bind(&prov.worker)
        .bind(&prov.host)
        .bind(prov.started_ms)
        .bind(prov.ended_ms.max(prov.started_ms))
        .bind(prov.cpu_seconds)
        .bind(token)
        .bind(job_id)
        .bind(token)
        .execute(&self.pool)
        .await?
        .rows_affected();
        if inserted == 1 {
            return Ok(Completion::Accepted);
        }
        let row = sqlx::query(
            "SELECT j.state, j.lease_token,
                    EXISTS (SELECT 1 FROM attempts a WHERE a.job_id = j.id AND a.token = ?),
                    EXISTS (SELECT 1 FROM attempts a WHERE a.job_id = j.id AND a.token = ?
                            AND a.outcome IN ('failed', 'released'))
             FROM jobs j WHERE j.id = ?",
        )
        .bind(token)
        .bind(token)
        .bind(job_id)
        .fetch_optional(&self.pool)
        .await?;
        let Some(row) = row else {
            return Ok(Completion::Rejected);
        };
        let state: JobState = row.get::<String, _>(0).parse()?;
        let current: Option<String> = row.get(1);
        match transitions::on_complete(
            state,
            row.get(2),
            current.as_deref() == Some(token),
            row.get(3),
        ) {
            CompleteDecision::AlreadyDone => {
                sqlx::query("UPDATE attempts SET outcome = 'rejected', ended_ms = ?, message = 'result already in' WHERE token = ? AND outcome IS NULL")
                    .bind(now)
                    .bind(token)
                    .execute(&self.pool)
                    .await?;
                Ok(Completion::AlreadyDone)
            }
            CompleteDecision::Reject => Ok(Completion::Rejected),
            CompleteDecision::Ended => Ok(Completion::Ended),
            CompleteDecision::Accept { .. } => {
                anyhow::bail!("result for job {job_id} neither stored nor refused")
            }
        }
    }

    /// Records a failed attempt: requeued if `retryable` and attempts remain, failed otherwise.
    /// `false` if the lease is not the caller's.
    pub async fn fail(
        &self,
        job_id: &str,
        token: &str,
        message: &str,
        retryable: bool,
    ) -> anyhow::Result<bool> {
        let now = now_ms();
        let mut tx = self.pool.begin().await?;
        let n = sqlx::query(
            "UPDATE jobs SET state = CASE WHEN ? AND attempts < max_attempts THEN 'queued' ELSE 'failed' END,
                 lease_token = NULL, lease_worker = NULL, lease_host = NULL, lease_expires_ms = NULL, updated_ms = ?
             WHERE id = ? AND state = 'leased' AND lease_token = ?",
        )
        .bind(retryable)
        .bind(now)
        .bind(job_id)
        .bind(token)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if n == 1 {
            sqlx::query(
                "UPDATE attempts SET outcome = 'failed', ended_ms = ?, message = ? WHERE token = ?",
            )
            .bind(now)
            .bind(message)
            .bind(token)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(n == 1)
    }

    /// Hands a lease back untouched (a worker told to stop): the job is queued again and the attempt does
    /// not count against its budget.
    pub async fn release(&self, job_id: &str, token: &str) -> anyhow::Result<bool> {
        let now = now_ms();
        let mut tx = self.pool.begin().await?;
        let n = sqlx::query(
            "UPDATE jobs SET state = 'queued', max_attempts = max_attempts + 1, lease_token = NULL, lease_worker = NULL,
                 lease_expires_ms = NULL, updated_ms = ?
             WHERE id = ? AND state = 'leased' AND lease_token = ?",
        )
        .bind(now)
        .bind(job_id)
        .bind(token)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if n == 1 {
            sqlx::query("UPDATE attempts SET outcome = 'released', ended_ms = ? WHERE token = ?")
                .bind(now)
                .bind(token)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok(n == 1)
    }

    /// Whether a sweep exists.
    pub async fn sweep_exists(&self, id: i64) -> anyhow::Result<bool> {
        Ok(sqlx::query("SELECT 1 FROM sweeps WHERE id = ?")
            .bind(id)
            .fetch_optional(&self.read)
            .await?
            .is_some())
    }

    /// Job counts per state of a sweep.
    pub async fn sweep_counts(&self, id: i64) -> anyhow::Result<SweepCounts> {
        let rows = sqlx::query(
            "SELECT j.state, COUNT(*) FROM sweep_jobs s JOIN jobs j ON j.id = s.job_id WHERE s.sweep_id = ? GROUP BY j.state",
        )
        .bind(id)
        .fetch_all(&self.read)
        .await?;
        Ok(SweepCounts::from_rows(rows))
    }

    /// Every lease held now: the job, its worker and host, and when the lease expires.
    pub async fn leases(&self) -> anyhow::Result<Vec<HeldLease>> {
        let rows = sqlx::query(
            "SELECT id, lease_worker, lease_host, lease_expires_ms FROM jobs WHERE state = 'leased' ORDER BY lease_worker",
        )
        .fetch_all(&self.read)
        .await?;
        Ok(rows
            .into_iter()
            .map(|r| HeldLease {
                job_id: r.get(0),
                worker: r.get::<Option<String>, _>(1).unwrap_or_default(),
                host: r.get::<Option<String>, _>(2).unwrap_or_default(),
                expires_ms: r.get::<Option<i64>, _>(3).unwrap_or(0),
            })
            .collect())
    }

    /// One page of the jobs in creation order (`state` only those in it), from position `offset`,
    /// at most `limit`: the number of such jobs in all, and each one's row, its spec as stored and,
    /// for a failed job, the message of its last attempt.
    pub async fn jobs_page(
        &self,
        state: Option<&str>,
        offset: i64,
        limit: i64,
    ) -> anyhow::Result<(i64, Vec<JobListing>)> {
        let total: i64 = sqlx::query("SELECT COUNT(*) FROM jobs WHERE ?1 IS NULL OR state = ?1")
            .bind(state)
            .fetch_one(&self.read)
            .await?
            .get(0);
        let rows = sqlx::query(
            "SELECT j.id, j.kind, j.state, j.spec, j.attempts, j.crashes,
                    COALESCE(j.lease_worker,
                      (SELECT a.worker FROM attempts a WHERE a.job_id = j.id ORDER BY a.attempt DESC LIMIT 1)),
                    j.created_ms, j.updated_ms,
                    CASE WHEN j.state = 'failed' THEN
                      (SELECT a.message FROM attempts a WHERE a.job_id = j.id ORDER BY a.attempt DESC LIMIT 1)
                    END
             FROM jobs j WHERE ?1 IS NULL OR j.state = ?1
             ORDER BY j.created_ms, j.id LIMIT ?2 OFFSET ?3",
        )
        .bind(state)
        .bind(limit)
        .bind(offset)
        .fetch_all(&self.read)
        .await?;
        let page = rows
            .into_iter()
            .map(|r| {
                Ok(JobListing {
                    id: r.get(0),
                    kind: r.get(1),
                    state: r.get(2),
                    spec: serde_json::from_str(&r.get::<String, _>(3))?,
                    attempts: r.get(4),
                    crashes: r.get(5),
                    worker: r.get(6),
                    created_ms: r.get(7),
                    updated_ms: r.get(8),
                    error: r.get(9),
                })
            })
            .collect::<anyhow::Result<_>>()?;
        Ok((total, page))
    }

    /// One page of the sweeps in submission order, from position `offset`, at most `limit`: the
    /// number of sweeps in all, and each one's id, request, submission time, whether it was
    /// cancelled and its jobs per state (counted for the whole page in one query).
    pub async fn sweeps_page(
        &self,
        offset: i64,
        limit: i64,
    ) -> anyhow::Result<(i64, Vec<SweepListing>)> {
        let total: i64 = sqlx::query("SELECT COUNT(*) FROM sweeps")
            .fetch_one(&self.read)
            .await?
            .get(0);
        let rows = sqlx::query(
            "SELECT id, request, created_ms, cancelled FROM sweeps ORDER BY id LIMIT ? OFFSET ?",
        )
        .bind(limit)
        .bind(offset)
        .fetch_all(&self.read)
        .await?;
        let mut page = Vec::with_capacity(rows.len());
        for r in rows {
            page.push(SweepListing {
                id: r.get(0),
                request: serde_json::from_str(&r.get::<String, _>(1))?,
                created_ms: r.get(2),
                cancelled: r.get::<i64, _>(3) != 0,
                counts: SweepCounts::default(),
            });
        }
        if let (Some(first), Some(last)) = (page.first().map(|l| l.id), page.last().map(|l| l.id)) {
            let counts = sqlx::query(
                "SELECT s.sweep_id, j.state, COUNT(*) FROM sweep_jobs s JOIN jobs j ON j.id = s.job_id
                 WHERE s.sweep_id BETWEEN ? AND ? GROUP BY s.sweep_id, j.state",
            )
            .bind(first)
            .bind(last)
            .fetch_all(&self.read)
            .await?;
            for r in counts {
                let (id, state, n): (i64, String, i64) = (r.get(0), r.get(1), r.get(2));
                if let Some(l) = page.iter_mut().find(|l| l.id == id) {
                    l.counts.set(&state, n);
                }
            }
        }
        Ok((total, page))
    }

    /// One page of the studies in submission order, from position `offset`, at most `limit`: the
    /// number of studies in all, and each one's row without its assembled input and profile.
    pub async fn studies_page(
        &self,
        offset: i64,
        limit: i64,
    ) -> anyhow::Result<(i64, Vec<StudyRow>)> {
        let total: i64 = sqlx::query("SELECT COUNT(*) FROM studies")
            .fetch_one(&self.read)
            .await?
            .get(0);
        let rows = sqlx::query(
            "SELECT id, request, state, error, solves, created_ms, ended_ms FROM studies ORDER BY id LIMIT ? OFFSET ?",
        )
        .bind(limit)
        .bind(offset)
        .fetch_all(&self.read)
        .await?;
        let page = rows
            .into_iter()
            .map(|r| {
                Ok(StudyRow {
                    id: r.get(0),
                    request: serde_json::from_str(&r.get::<String, _>(1))?,
                    state: r.get(2),
                    input: None,
                    profile: None,
                    error: r.get(3),
                    solves: r.get(4),
                    created_ms: r.get(5),
                    ended_ms: r.get(6),
                })
            })
            .collect::<anyhow::Result<_>>()?;
        Ok((total, page))
    }

    /// Mean CPU seconds of the sweep's finished jobs (for an ETA), if any finished.
    pub async fn sweep_mean_seconds(&self, id: i64) -> anyhow::Result<Option<f64>> {
        let v: Option<f64> = sqlx::query(
            "SELECT AVG((r.ended_ms - r.started_ms) / 1000.0) FROM sweep_jobs s JOIN results r ON r.job_id = s.job_id WHERE s.sweep_id = ?",
        )
        .bind(id)
        .fetch_one(&self.read)
        .await?
        .get(0);
        Ok(v)
    }

    /// The sweep's jobs in submission order with their results.
    pub async fn sweep_results(&self, id: i64) -> anyhow::Result<Vec<ResultRow>> {
        self.sweep_results_page(id, 0, None).await
    }

    /// [`Store::sweep_results`] from submission position `offset` on, at most `limit` of them.
    pub async fn sweep_results_page(
        &self,
        id: i64,
        offset: i64,
        limit: Option<i64>,
    ) -> anyhow::Result<Vec<ResultRow>> {
        self.sweep_results_stored(id, offset, limit)
            .await?
            .into_iter()
            .map(|r| {
                Ok(ResultRow {
                    job_id: r.job_id,
                    spec: serde_json::from_str(&r.spec)?,
                    state: r.state,
                    output: r.output.map(|o| serde_json::from_str(&o)).transpose()?,
                    worker: r.worker,
                    cpu_seconds: r.cpu_seconds,
                    error: r.error,
                })
            })
            .collect()
    }

    /// [`Store::sweep_results`] with each spec and output as the JSON text stored (canonical JSON,
    /// written by the coordinator), for answers that pass them on without reading them.
    pub async fn sweep_results_stored(
        &self,
        id: i64,
        offset: i64,
        limit: Option<i64>,
    ) -> anyhow::Result<Vec<StoredResultRow>> {
        let rows = sqlx::query(
            "SELECT j.id, j.spec, j.state, r.output, r.worker, r.cpu_seconds,
                    CASE WHEN j.state = 'failed' THEN
                      (SELECT a.message FROM attempts a WHERE a.job_id = j.id ORDER BY a.attempt DESC LIMIT 1)
                    END
             FROM sweep_jobs s JOIN jobs j ON j.id = s.job_id LEFT JOIN results r ON r.job_id = j.id
             WHERE s.sweep_id = ? ORDER BY s.position LIMIT ? OFFSET ?",
        )
        .bind(id)
        // SQLite reads a negative LIMIT as none.
        .bind(limit.unwrap_or(-1))
        .bind(offset)
        .fetch_all(&self.read)
        .await?;
        Ok(rows
            .into_iter()
            .map(|r| StoredResultRow {
                job_id: r.get(0),
                spec: r.get(1),
                state: r.get(2),
                output: r.get(3),
                worker: r.get(4),
                cpu_seconds: r.get(5),
                error: r.get(6),
            })
            .collect())
    }

    /// Every result of this solver version, as shipped files hold them (`crate::shipped`), with
    /// `study` only those of that study's sweeps; in job id order.
    pub async fn export_results(
        &self,
        study: Option<i64>,
    ) -> anyhow::Result<Vec<crate::shipped::ShippedResult>> {
        let rows = sqlx::query(
            "SELECT j.id, j.spec, r.solver_version, r.fidelity, r.output, r.worker, r.host,
                    r.started_ms, r.ended_ms, r.cpu_seconds
             FROM jobs j JOIN results r ON r.job_id = j.id
             WHERE r.solver_version = ? AND (? IS NULL OR j.id IN
                 (SELECT sj.job_id FROM study_sweeps ss JOIN sweep_jobs sj ON sj.sweep_id = ss.sweep_id
                  WHERE ss.study_id = ?))
             ORDER BY j.id",
        )
        .bind(SOLVER_VERSION)
        .bind(study)
        .bind(study)
        .fetch_all(&self.read)
        .await?;
        rows.into_iter()
            .map(|r| {
                Ok(crate::shipped::ShippedResult {
                    job_id: r.get(0),
                    spec: serde_json::from_str(&r.get::<String, _>(1))?,
                    solver_version: r.get(2),
                    fidelity: r.get(3),
                    output: serde_json::from_str(&r.get::<String, _>(4))?,
                    provenance: Provenance {
                        worker: r.get(5),
                        host: r.get(6),
                        started_ms: r.get(7),
                        ended_ms: r.get(8),
                        cpu_seconds: r.get(9),
                    },
                })
            })
            .collect()
    }

    /// Stores verified shipped results (`crate::shipped::read_dir`) in one transaction: a job not
    /// in the store is added as done with its result; a job without a result gets this one and is
    /// done (a worker computing it now will find it done); a job with a result is left as it is.
    /// Returns (stored, already there).
    pub async fn import_results(
        &self,
        results: &[crate::shipped::ShippedResult],
    ) -> anyhow::Result<(usize, usize)> {
        let now = now_ms();
        let mut tx = self.pool.begin().await?;
        let mut stored = 0;
        for r in results {
            let spec: JobSpec = serde_json::from_value(r.spec.clone())?;
            sqlx::query(
                "INSERT INTO jobs (id, kind, spec, state, priority, max_attempts, created_ms, updated_ms)
                 VALUES (?, ?, ?, 'queued', 0, ?, ?, ?) ON CONFLICT (id) DO NOTHING",
            )
            .bind(&r.job_id)
            .bind(spec.kind())
            .bind(spec.canonical_json())
            .bind(self.max_attempts)
            .bind(now)
            .bind(now)
            .execute(&mut *tx)
            .await?;
            stored += sqlx::query(
                "INSERT INTO results (job_id, output, solver_version, fidelity, worker, host, started_ms, ended_ms, cpu_seconds, lease_token)
                 VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'imported') ON CONFLICT (job_id) DO NOTHING",
            )
            .bind(&r.job_id)
            .bind(r.output.to_string())
            .bind(&r.solver_version)
            .bind(&r.fidelity)
            .bind(&r.provenance.worker)
            .bind(&r.provenance.host)
            .bind(r.provenance.started_ms)
            .bind(r.provenance.ended_ms)
            .bind(r.provenance.cpu_seconds)
            .execute(&mut *tx)
            .await?
            .rows_affected() as usize;
        }
        tx.commit().await?;
        Ok((stored, results.len() - stored))
    }

    /// The done collision jobs of this solver version with `pair` and `fidelity`, with their results;
    /// the caller picks the channel and the other parameters from the specs.
    pub async fn collision_results(
        &self,
        pair: &str,
        fidelity: &str,
    ) -> anyhow::Result<Vec<ResultRow>> {
        let rows = sqlx::query(
            "SELECT j.id, j.spec, j.state, r.output, r.worker, r.cpu_seconds
             FROM jobs j JOIN results r ON r.job_id = j.id
             WHERE j.kind = 'collision' AND j.state = 'done' AND r.solver_version = ?
               AND json_extract(j.spec, '$.pair') = ? AND json_extract(j.spec, '$.fidelity') = ?
             ORDER BY j.id",
        )
        .bind(SOLVER_VERSION)
        .bind(pair)
        .bind(fidelity)
        .fetch_all(&self.read)
        .await?;
        rows.into_iter()
            .map(|r| {
                let output: String = r.get(3);
                Ok(ResultRow {
                    job_id: r.get(0),
                    spec: serde_json::from_str(&r.get::<String, _>(1))?,
                    state: r.get(2),
                    output: Some(serde_json::from_str(&output)?),
                    worker: r.get(4),
                    cpu_seconds: r.get(5),
                    error: None,
                })
            })
            .collect()
    }

    /// Cancels the sweep's queued jobs that no other live sweep needs.
    pub async fn cancel_sweep(&self, id: i64) -> anyhow::Result<u64> {
        let now = now_ms();
        let mut tx = self.pool.begin().await?;
        sqlx::query("UPDATE sweeps SET cancelled = 1 WHERE id = ?")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        let n = sqlx::query(
            "UPDATE jobs SET state = 'cancelled', updated_ms = ?
             WHERE state = 'queued' AND id IN (SELECT job_id FROM sweep_jobs WHERE sweep_id = ?)
               AND id NOT IN (SELECT s.job_id FROM sweep_jobs s JOIN sweeps w ON w.id = s.sweep_id
                              WHERE w.cancelled = 0 AND w.id != ?)",
        )
        .bind(now)
        .bind(id)
        .bind(id)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        tx.commit().await?;
        Ok(n)
    }

    /// Queues the sweep's failed and cancelled jobs again with a fresh attempt budget.
    pub async fn retry_sweep(&self, id: i64) -> anyhow::Result<u64> {
        let mut tx = self.pool.begin().await?;
        let n = self.requeue(&mut tx, id, now_ms()).await?;
        tx.commit().await?;
        Ok(n)
    }

    /// Marks a sweep live again and queues its failed and cancelled jobs with a fresh attempt budget.
    async fn requeue(
        &self,
        tx: &mut sqlx::SqliteConnection,
        sweep: i64,
        now: i64,
    ) -> anyhow::Result<u64> {
        sqlx::query("UPDATE sweeps SET cancelled = 0 WHERE id = ?")
            .bind(sweep)
            .execute(&mut *tx)
            .await?;
        Ok(sqlx::query(
            "UPDATE jobs SET state = 'queued', max_attempts = attempts + ?, updated_ms = ?
             WHERE state IN ('failed', 'cancelled') AND id IN (SELECT job_id FROM sweep_jobs WHERE sweep_id = ?)",
        )
        .bind(self.max_attempts)
        .bind(now)
        .bind(sweep)
        .execute(&mut *tx)
        .await?
        .rows_affected())
    }

    /// Removes a job's result (one transaction): the row is kept in `removed_results` with `reason`,
    /// the job queued again with a fresh attempt budget when a live sweep holds it (else cancelled),
    /// and every done or failed study that holds it made running again, its input and profiles
    /// cleared, so that it is assembled and solved anew once the job is done again. `None` when the
    /// job has no result.
    pub async fn remove_result(
        &self,
        job_id: &str,
        reason: &str,
    ) -> anyhow::Result<Option<Removal>> {
        let now = now_ms();
        let mut tx = self.pool.begin().await?;
        let kept = sqlx::query(
            "INSERT INTO removed_results (job_id, output, solver_version, fidelity, worker, host,
                 started_ms, ended_ms, cpu_seconds, lease_token, removed_ms, reason)
             SELECT job_id, output, solver_version, fidelity, worker, host, started_ms, ended_ms,
                 cpu_seconds, lease_token, ?, ? FROM results WHERE job_id = ?",
        )
        .bind(now)
        .bind(reason)
        .bind(job_id)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if kept == 0 {
            return Ok(None);
        }
        sqlx::query("DELETE FROM results WHERE job_id = ?")
            .bind(job_id)
            .execute(&mut *tx)
            .await?;
        let state: String = sqlx::query(
            "UPDATE jobs SET state = CASE WHEN EXISTS (SELECT 1 FROM sweep_jobs s JOIN sweeps w ON w.id = s.sweep_id
                                                      WHERE s.job_id = jobs.id AND w.cancelled = 0)
                                      THEN 'queued' ELSE 'cancelled' END,
                 max_attempts = attempts + ?, updated_ms = ?
             WHERE id = ? RETURNING state",
        )
        .bind(self.max_attempts)
        .bind(now)
        .bind(job_id)
        .fetch_one(&mut *tx)
        .await?
        .get(0);
        let studies: Vec<i64> = sqlx::query(
            "UPDATE studies SET state = 'running', input = NULL, profile = NULL, error = NULL, ended_ms = NULL
             WHERE state IN ('done', 'failed') AND id IN (
                 SELECT ss.study_id FROM study_sweeps ss JOIN sweep_jobs sj ON sj.sweep_id = ss.sweep_id
                 WHERE sj.job_id = ?)
             RETURNING id",
        )
        .bind(job_id)
        .fetch_all(&mut *tx)
        .await?
        .into_iter()
        .map(|r| r.get(0))
        .collect();
        tx.commit().await?;
        let mut studies = studies;
        studies.sort_unstable();
        Ok(Some(Removal { state, studies }))
    }

    /// The reasons a job's results were removed, oldest first.
    pub async fn removed_results(&self, job_id: &str) -> anyhow::Result<Vec<String>> {
        let rows = sqlx::query(
            "SELECT reason FROM removed_results WHERE job_id = ? ORDER BY removed_ms, rowid",
        )
        .bind(job_id)
        .fetch_all(&self.read)
        .await?;
        Ok(rows.into_iter().map(|r| r.get(0)).collect())
    }

    /// The attempt history of a job: (attempt, worker, outcome, message).
    pub async fn attempts(
        &self,
        job_id: &str,
    ) -> anyhow::Result<Vec<(i64, String, Option<String>, Option<String>)>> {
        let rows = sqlx::query("SELECT attempt, worker, outcome, message FROM attempts WHERE job_id = ? ORDER BY attempt")
            .bind(job_id)
            .fetch_all(&self.read)
            .await?;
        Ok(rows
            .into_iter()
            .map(|r| (r.get(0), r.get(1), r.get(2), r.get(3)))
            .collect())
    }

    /// Counts for the metrics endpoint: jobs per state over the whole store, and results.
    pub async fn totals(&self) -> anyhow::Result<(SweepCounts, i64, i64)> {
        let rows = sqlx::query("SELECT state, COUNT(*) FROM jobs GROUP BY state")
            .fetch_all(&self.read)
            .await?;
        let c = SweepCounts::from_rows(rows);
        let results: i64 = sqlx::query("SELECT COUNT(*) FROM results")
            .fetch_one(&self.read)
            .await?
            .get(0);
        let crashes: i64 = sqlx::query("SELECT COALESCE(SUM(crashes), 0) FROM jobs")
            .fetch_one(&self.read)
            .await?
            .get(0);
        Ok((c, results, crashes))
    }

    /// A job's spec, if the job exists.
    pub async fn job_spec(&self, job_id: &str) -> anyhow::Result<Option<JobSpec>> {
        let r = sqlx::query("SELECT spec FROM jobs WHERE id = ?")
            .bind(job_id)
            .fetch_optional(&self.read)
            .await?;
        r.map(|r| serde_json::from_str(&r.get::<String, _>(0)).map_err(anyhow::Error::from))
            .transpose()
    }

    /// A job's crash count and state, for tests and diagnostics.
    pub async fn job_state(&self, job_id: &str) -> anyhow::Result<Option<(String, i64, i64)>> {
        let r = sqlx::query("SELECT state, attempts, crashes FROM jobs WHERE id = ?")
            .bind(job_id)
            .fetch_optional(&self.read)
            .await?;
        Ok(r.map(|r| (r.get(0), r.get(1), r.get(2))))
    }
}

/// The expiry of [`Store::expire_leases`] in one transaction on the writer's connection `conn`.
async fn expire_on(conn: &mut sqlx::pool::PoolConnection<sqlx::Sqlite>) -> anyhow::Result<u64> {
    let now = now_ms();
    let mut tx = sqlx::Connection::begin(&mut **conn).await?;
    sqlx::query(
        "UPDATE attempts SET outcome = 'expired', ended_ms = ?, message = 'lease expired'
         WHERE outcome IS NULL AND token IN
           (SELECT lease_token FROM jobs WHERE state = 'leased' AND lease_expires_ms < ?)",
    )
    .bind(now)
    .bind(now)
    .execute(&mut *tx)
    .await?;
    let n = sqlx::query(
        "UPDATE jobs SET crashes = crashes + 1,
             state = CASE WHEN attempts >= max_attempts THEN 'failed' ELSE 'queued' END,
             lease_token = NULL, lease_worker = NULL, lease_host = NULL, lease_expires_ms = NULL, updated_ms = ?
         WHERE state = 'leased' AND lease_expires_ms < ?",
    )
    .bind(now)
    .bind(now)
    .execute(&mut *tx)
    .await?
    .rows_affected();
    tx.commit().await?;
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::{ResultRow, StoredResultRow, MIGRATIONS};

    /// A stored row written through as JSON is the JSON of the parsed row: done and failed rows,
    /// text that needs escaping, absent fields.
    #[test]
    fn a_stored_row_written_through_is_the_parsed_rows_json() {
        let rows = [
            StoredResultRow {
                job_id: "ab12".into(),
                spec: r#"{"kind":"probe","seed":1,"work":2.5}"#.into(),
                state: "done".into(),
                output: Some(r#"{"mean":0.25,"steps":[1,2],"x":{"y":null}}"#.into()),
                worker: Some("w-1".into()),
                cpu_seconds: Some(1.5e-3),
                error: None,
            },
            StoredResultRow {
                job_id: "cd34".into(),
                spec: r#"{"kind":"lift","z0":2}"#.into(),
                state: "failed".into(),
                output: None,
                worker: None,
                cpu_seconds: None,
                error: Some("step 7: \"overlap\"\n\tat z = 1e-300 \u{1f}".into()),
            },
        ];
        for r in &rows {
            let mut out = String::new();
            r.write_json(&mut out);
            let written: serde_json::Value = serde_json::from_str(&out).unwrap();
            let parsed = ResultRow {
                job_id: r.job_id.clone(),
                spec: serde_json::from_str(&r.spec).unwrap(),
                state: r.state.clone(),
                output: r
                    .output
                    .as_deref()
                    .map(|o| serde_json::from_str(o).unwrap()),
                worker: r.worker.clone(),
                cpu_seconds: r.cpu_seconds,
                error: r.error.clone(),
            };
            assert_eq!(written, serde_json::to_value(&parsed).unwrap(), "{out}");
        }
    }

    /// Every `VERSION_DESCRIPTION.sql` of `migrations/` is embedded, in order of version, with its
    /// description read as sqlx reads a file name (`_` as spaces) and its text unchanged.
    #[test]
    fn embedded_migrations_are_the_directory() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../migrations");
        let mut files: Vec<(i64, String, String)> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|entry| {
                let path = entry.unwrap().path();
                let name = path.file_name()?.to_str()?.to_owned();
                let (version, rest) = name.split_once('_')?;
                let description = rest.strip_suffix(".sql")?.replace('_', " ");
                let sql = std::fs::read_to_string(&path).unwrap();
                Some((version.parse().unwrap(), description, sql))
            })
            .collect();
        files.sort_by_key(|f| f.0);
        let embedded: Vec<(i64, String, String)> = MIGRATIONS
            .iter()
            .map(|&(v, d, s)| (v, d.to_owned(), s.to_owned()))
            .collect();
        assert_eq!(embedded, files);
        assert!(MIGRATIONS.windows(2).all(|w| w[0].0 < w[1].0));
    }
}
