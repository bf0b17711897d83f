-- Training sets: a named, saved filter over a study's recordings (groups, videos, video
-- kinds, participants, label set, window step). Windows are cut when asked for, from the
-- current scenes and labelling rule.

CREATE TABLE datasets (
    id         INTEGER PRIMARY KEY,
    study_id   INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    name       TEXT    NOT NULL CHECK (length(name) BETWEEN 1 AND 200),
    spec       TEXT    NOT NULL,
    created_at INTEGER NOT NULL,
    CONSTRAINT datasets_name_unique UNIQUE (study_id, name)
);
CREATE INDEX datasets_study ON datasets (study_id);
