-- Studies: a prediction's sweeps (the lift and the collision tables it needs) and, once every job of
-- them is done, the theory input assembled from their results and the profiles solved from it.

CREATE TABLE studies (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    request    TEXT NOT NULL,
    state      TEXT NOT NULL CHECK (state IN ('running', 'done', 'failed', 'cancelled')),
    input      TEXT,                     -- the theory input assembled from the results (JSON)
    profile    TEXT,                     -- the solved profiles and summaries (JSON)
    error      TEXT,                     -- why the study failed
    solves     INTEGER NOT NULL DEFAULT 0, -- profile solves run: 1 once it ended after assembly, else 0
    created_ms INTEGER NOT NULL,
    ended_ms   INTEGER
);

-- The sweeps of a study and the part each plays (lift, cc, cp, pc, pp, cs, sc).
CREATE TABLE study_sweeps (
    study_id INTEGER NOT NULL REFERENCES studies (id),
    sweep_id INTEGER NOT NULL REFERENCES sweeps (id),
    role     TEXT NOT NULL CHECK (role IN ('lift', 'cc', 'cp', 'pc', 'pp', 'cs', 'sc')),
    PRIMARY KEY (study_id, sweep_id)
);
CREATE INDEX studies_state ON studies (state);
