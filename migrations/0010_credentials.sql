-- Credentials that can be contained: an API token has a scope ('full': what its owner may
-- do; 'inference': the models of the studies listed in api_token_studies, nothing else) and
-- may expire; an admin can disable an account (its sessions and tokens stop working while
-- it is); a session ends after a time without use as well as at its end of life.
ALTER TABLE api_tokens ADD COLUMN scope TEXT NOT NULL DEFAULT 'full'
    CHECK (scope IN ('full', 'inference'));
ALTER TABLE api_tokens ADD COLUMN expires_at INTEGER;

CREATE TABLE api_token_studies (
    token_id INTEGER NOT NULL REFERENCES api_tokens(id) ON DELETE CASCADE,
    study_id INTEGER NOT NULL REFERENCES studies(id) ON DELETE CASCADE,
    PRIMARY KEY (token_id, study_id)
);

ALTER TABLE users ADD COLUMN disabled_at INTEGER;

ALTER TABLE sessions ADD COLUMN last_seen_at INTEGER;
UPDATE sessions SET last_seen_at = created_at;
