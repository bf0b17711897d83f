-- Accounts, sessions, API tokens, studies with their members, participants and videos.
-- Times are Unix seconds (UTC).

CREATE TABLE users (
    id            INTEGER PRIMARY KEY,
    email         TEXT    NOT NULL COLLATE NOCASE,
    role          TEXT    NOT NULL CHECK (role IN ('admin', 'experimenter', 'annotator')),
    password_hash TEXT    NOT NULL,
    created_at    INTEGER NOT NULL,
    CONSTRAINT users_email_unique UNIQUE (email)
);

-- The cookie carries a random secret; only its SHA-256 is stored, so a copy of the
-- database does not hand out live sessions.
CREATE TABLE sessions (
    id_hash    TEXT    PRIMARY KEY,
    user_id    INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    csrf_token TEXT    NOT NULL,
    created_at INTEGER NOT NULL,
    expires_at INTEGER NOT NULL
);
CREATE INDEX sessions_user ON sessions (user_id);

CREATE TABLE api_tokens (
    id           INTEGER PRIMARY KEY,
    user_id      INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    name         TEXT    NOT NULL,
    token_hash   TEXT    NOT NULL,
    prefix       TEXT    NOT NULL,
    created_at   INTEGER NOT NULL,
    last_used_at INTEGER,
    CONSTRAINT api_tokens_hash_unique UNIQUE (token_hash)
);
CREATE INDEX api_tokens_user ON api_tokens (user_id);

CREATE TABLE studies (
    id          INTEGER PRIMARY KEY,
    name        TEXT    NOT NULL,
    description TEXT    NOT NULL DEFAULT '',
    created_by  INTEGER REFERENCES users (id) ON DELETE SET NULL,
    created_at  INTEGER NOT NULL
);

CREATE TABLE study_members (
    study_id INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    user_id  INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    added_at INTEGER NOT NULL,
    PRIMARY KEY (study_id, user_id)
);
CREATE INDEX study_members_user ON study_members (user_id);

CREATE TABLE participants (
    id         INTEGER PRIMARY KEY,
    study_id   INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    code       TEXT    NOT NULL,
    grp        TEXT    NOT NULL CHECK (grp IN ('child', 'adult')),
    age_years  INTEGER CHECK (age_years BETWEEN 0 AND 120),
    sex        TEXT    NOT NULL CHECK (sex IN ('female', 'male', 'other', 'unknown')),
    notes      TEXT    NOT NULL DEFAULT '',
    created_at INTEGER NOT NULL,
    CONSTRAINT participants_code_unique UNIQUE (study_id, code)
);

-- Uploaded files, content-addressed: the file lives at blobs/<first two hex>/<sha256>.
CREATE TABLE blobs (
    sha256     TEXT    PRIMARY KEY,
    size_bytes INTEGER NOT NULL,
    created_at INTEGER NOT NULL
);

CREATE TABLE videos (
    id            INTEGER PRIMARY KEY,
    study_id      INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    title         TEXT    NOT NULL,
    kind          TEXT    NOT NULL CHECK (kind IN ('animation', 'live_action', 'other')),
    blob_sha256   TEXT    NOT NULL REFERENCES blobs (sha256),
    content_type  TEXT    NOT NULL,
    original_name TEXT    NOT NULL DEFAULT '',
    size_bytes    INTEGER NOT NULL,
    width         INTEGER NOT NULL CHECK (width > 0),
    height        INTEGER NOT NULL CHECK (height > 0),
    fps           REAL    NOT NULL CHECK (fps > 0),
    frame_count   INTEGER NOT NULL CHECK (frame_count > 0),
    created_at    INTEGER NOT NULL
);
CREATE INDEX videos_study ON videos (study_id);
