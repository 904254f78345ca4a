-- Adaptive studies: the round in which each sweep of a study was added (0: the study's own grid;
-- 1, 2, …: the jobs a refinement round promoted), and one report per round that ended — the
-- interval found when its jobs were all in and what it promoted. A round's report is written in the
-- same transaction as the next round's sweeps, so a restart finds either both or neither.
ALTER TABLE study_sweeps ADD COLUMN round INTEGER NOT NULL DEFAULT 0;

CREATE TABLE study_rounds (
    study_id   INTEGER NOT NULL REFERENCES studies (id),
    round      INTEGER NOT NULL,
    report     TEXT NOT NULL,            -- JSON: intervals, contributions, the jobs promoted
    created_ms INTEGER NOT NULL,
    PRIMARY KEY (study_id, round)
);
