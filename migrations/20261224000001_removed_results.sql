-- Results an operator removed (POST /v1/results/{job_id}/remove): each removed row as it was, with
-- when and why, so that a removal is audited and can be undone by hand.
CREATE TABLE removed_results (
    job_id         TEXT NOT NULL REFERENCES jobs (id),
    output         TEXT NOT NULL,
    solver_version TEXT NOT NULL,
    fidelity       TEXT,
    worker         TEXT NOT NULL,
    host           TEXT NOT NULL,
    started_ms     INTEGER NOT NULL,
    ended_ms       INTEGER NOT NULL,
    cpu_seconds    REAL NOT NULL,
    lease_token    TEXT NOT NULL,
    removed_ms     INTEGER NOT NULL,
    reason         TEXT NOT NULL
);
CREATE INDEX removed_results_job ON removed_results (job_id);
