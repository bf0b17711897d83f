-- Counted login attempts, per account and per address, in the database rather than one
-- process's memory: several servers of one installation count the same attempts.
CREATE TABLE login_attempts (
    id    INTEGER PRIMARY KEY,
    key   TEXT    NOT NULL,
    at_ms INTEGER NOT NULL
);
CREATE INDEX login_attempts_key ON login_attempts (key, at_ms);
CREATE INDEX login_attempts_at ON login_attempts (at_ms);
