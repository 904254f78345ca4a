-- The sweep store: jobs identified by the hash of their canonical spec, their leases and attempts,
-- accepted results with provenance, and the sweeps that group them.

CREATE TABLE jobs (
    id               TEXT PRIMARY KEY,           -- sha256(canonical spec JSON + solver version), hex
    kind             TEXT NOT NULL,
    spec             TEXT NOT NULL,              -- canonical JSON of the job spec
    state            TEXT NOT NULL CHECK (state IN ('queued', 'leased', 'done', 'failed', 'cancelled')),
    priority         INTEGER NOT NULL DEFAULT 0,
    attempts         INTEGER NOT NULL DEFAULT 0, -- leases handed out
    crashes          INTEGER NOT NULL DEFAULT 0, -- leases that expired
    max_attempts     INTEGER NOT NULL,
    lease_token      TEXT,
    lease_worker     TEXT,
    lease_host       TEXT,
    lease_expires_ms INTEGER,
    created_ms       INTEGER NOT NULL,
    updated_ms       INTEGER NOT NULL
);
CREATE INDEX jobs_claim ON jobs (state, priority DESC, created_ms, id);
CREATE INDEX jobs_lease ON jobs (state, lease_expires_ms);

-- One row per lease handed out; its token fences results and heartbeats.
CREATE TABLE attempts (
    job_id     TEXT NOT NULL REFERENCES jobs (id),
    attempt    INTEGER NOT NULL,
    token      TEXT NOT NULL UNIQUE,
    worker     TEXT NOT NULL,
    host       TEXT NOT NULL,
    started_ms INTEGER NOT NULL,
    ended_ms   INTEGER,
    outcome    TEXT CHECK (outcome IN ('done', 'failed', 'expired', 'released', 'late', 'rejected')),
    message    TEXT,
    PRIMARY KEY (job_id, attempt)
);

-- At most one accepted result per job.
CREATE TABLE results (
    job_id         TEXT PRIMARY KEY REFERENCES jobs (id),
    output         TEXT NOT NULL,
    solver_version TEXT NOT NULL,
    fidelity       TEXT,
    worker         TEXT NOT NULL,
    host           TEXT NOT NULL,
    started_ms     INTEGER NOT NULL,
    ended_ms       INTEGER NOT NULL,
    cpu_seconds    REAL NOT NULL,
    lease_token    TEXT NOT NULL
);

CREATE TABLE sweeps (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    request    TEXT NOT NULL,
    priority   INTEGER NOT NULL DEFAULT 0,
    cancelled  INTEGER NOT NULL DEFAULT 0,
    created_ms INTEGER NOT NULL
);

CREATE TABLE sweep_jobs (
    sweep_id INTEGER NOT NULL REFERENCES sweeps (id),
    job_id   TEXT NOT NULL REFERENCES jobs (id),
    position INTEGER NOT NULL,
    PRIMARY KEY (sweep_id, job_id)
);
CREATE INDEX sweep_jobs_job ON sweep_jobs (job_id);

-- A lease handed out (state becomes 'leased' with a new token) opens its attempt row in the same
-- statement, so that claiming a job is one UPDATE.
CREATE TRIGGER jobs_lease_opens_attempt AFTER UPDATE OF lease_token ON jobs
WHEN NEW.state = 'leased' AND NEW.lease_token IS NOT NULL
BEGIN
    INSERT INTO attempts (job_id, attempt, token, worker, host, started_ms)
    VALUES (NEW.id, NEW.attempts, NEW.lease_token, NEW.lease_worker, NEW.lease_host, NEW.updated_ms);
END;

-- An accepted result closes the job and its attempt ('late' when the lease was no longer current).
CREATE TRIGGER results_close_job AFTER INSERT ON results
BEGIN
    UPDATE attempts SET ended_ms = NEW.ended_ms,
        outcome = CASE WHEN (SELECT lease_token FROM jobs WHERE id = NEW.job_id) = NEW.lease_token
                       THEN 'done' ELSE 'late' END
    WHERE token = NEW.lease_token;
    UPDATE jobs SET state = 'done', lease_token = NULL, lease_worker = NULL, lease_host = NULL,
        lease_expires_ms = NULL, updated_ms = NEW.ended_ms
    WHERE id = NEW.job_id;
END;
