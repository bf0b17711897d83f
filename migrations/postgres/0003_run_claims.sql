-- One run of a grid job, held by the worker training it (as SQLite's 0019_run_claims.sql).
CREATE TABLE run_claims (
    job_id         BIGINT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    run            BIGINT NOT NULL,
    worker         TEXT   NOT NULL,
    lease_until_ms BIGINT NOT NULL,
    PRIMARY KEY (job_id, run)
);
