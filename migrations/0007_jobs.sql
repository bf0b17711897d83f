-- Background jobs (training runs), persisted so a restart loses none. A worker claims a job
-- by taking its lease in one UPDATE … RETURNING and renews it by heartbeat; a job whose
-- lease ran out (its worker died) is claimed again, up to max_attempts.

CREATE TABLE jobs (
    id               INTEGER PRIMARY KEY,
    study_id         INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    kind             TEXT    NOT NULL CHECK (kind IN ('train')),
    params           TEXT    NOT NULL,
    status           TEXT    NOT NULL DEFAULT 'queued'
                             CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    progress         TEXT,
    result           TEXT,
    error            TEXT,
    attempts         INTEGER NOT NULL DEFAULT 0,
    max_attempts     INTEGER NOT NULL DEFAULT 3,
    lease_owner      TEXT,
    lease_until_ms   INTEGER,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    created_by       INTEGER REFERENCES users (id) ON DELETE SET NULL,
    created_at       INTEGER NOT NULL,
    started_at       INTEGER,
    finished_at      INTEGER
);
CREATE INDEX jobs_claimable ON jobs (status, id);
CREATE INDEX jobs_study ON jobs (study_id);
