-- The model registry: trained networks (a job's run: its cross-validation folds and the
-- network trained on everybody, weights in a blob) and registered external ONNX models.
-- Jobs gain the 'grid' kind (the paper's grid of runs in one job); SQLite cannot widen a
-- CHECK in place, so the table is rebuilt.

CREATE TABLE jobs_new (
    id               INTEGER PRIMARY KEY,
    study_id         INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    kind             TEXT    NOT NULL CHECK (kind IN ('train', 'grid')),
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
INSERT INTO jobs_new SELECT * FROM jobs;
DROP TABLE jobs;
ALTER TABLE jobs_new RENAME TO jobs;
CREATE INDEX jobs_claimable ON jobs (status, id);
CREATE INDEX jobs_study ON jobs (study_id);

CREATE TABLE models (
    id           INTEGER PRIMARY KEY,
    study_id     INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    name         TEXT    NOT NULL CHECK (length(name) BETWEEN 1 AND 200),
    source       TEXT    NOT NULL CHECK (source IN ('trained', 'external')),
    -- lstm or transformer for trained models; external ones are ONNX files.
    architecture TEXT    CHECK (architecture IN ('lstm', 'transformer')),
    label_set    TEXT    NOT NULL CHECK (label_set IN ('L5', 'L13')),
    -- The run that trained it: job and position in the job's runs (a grid has many).
    job_id       INTEGER REFERENCES jobs (id) ON DELETE SET NULL,
    run          INTEGER,
    dataset_id   INTEGER REFERENCES datasets (id) ON DELETE SET NULL,
    -- Training configuration, cross-validation results and the dataset's filter (JSON).
    config       TEXT,
    result       TEXT,
    spec         TEXT,
    -- How many fold networks the weights hold beside the network trained on everybody.
    folds        INTEGER NOT NULL DEFAULT 0,
    blob_sha256  TEXT    NOT NULL REFERENCES blobs (sha256),
    created_by   INTEGER REFERENCES users (id) ON DELETE SET NULL,
    created_at   INTEGER NOT NULL,
    CONSTRAINT models_run_unique UNIQUE (job_id, run)
);
CREATE INDEX models_study ON models (study_id);
