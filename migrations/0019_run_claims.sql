-- One run of a grid job, held by the worker training it: several workers train one grid's
-- runs at once, each run under its own lease (the job's row keeps the job's own lease).
CREATE TABLE run_claims (
    job_id         INTEGER NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    run            INTEGER NOT NULL,
    worker         TEXT    NOT NULL,
    lease_until_ms INTEGER NOT NULL,
    PRIMARY KEY (job_id, run)
);
