-- Annotation sets: a video may have several scenes, each one annotator's own, and the
-- study's manager picks the one (the reference) that labels, metrics and datasets use.
-- The one scene each video had becomes its reference, owned by whoever saved it last.
CREATE TABLE annotations (
    id           INTEGER PRIMARY KEY,
    video_id     INTEGER NOT NULL REFERENCES videos (id) ON DELETE CASCADE,
    owner_id     INTEGER REFERENCES users (id) ON DELETE SET NULL,
    is_reference INTEGER NOT NULL DEFAULT 0 CHECK (is_reference IN (0, 1)),
    -- The current version (0: made, nothing saved yet); version numbers are counted per
    -- video across its annotations, so a number names one annotation's state.
    version      INTEGER NOT NULL CHECK (version >= 0),
    document     TEXT    NOT NULL,
    copied_from  INTEGER REFERENCES annotations (id) ON DELETE SET NULL,
    updated_by   INTEGER REFERENCES users (id) ON DELETE SET NULL,
    updated_at   INTEGER NOT NULL,
    created_at   INTEGER NOT NULL
);
CREATE UNIQUE INDEX annotations_one_reference ON annotations (video_id) WHERE is_reference = 1;
CREATE UNIQUE INDEX annotations_one_per_owner ON annotations (video_id, owner_id);

INSERT INTO annotations (video_id, owner_id, is_reference, version, document, updated_by, updated_at, created_at)
SELECT s.video_id, s.updated_by, 1, s.version, s.document, s.updated_by, s.updated_at,
       coalesce((SELECT min(v.saved_at) FROM scene_versions v WHERE v.video_id = s.video_id), s.updated_at)
FROM scenes s;

-- Every kept version now belongs to an annotation; 'copy' is a scene started from another.
CREATE TABLE scene_versions_by_annotation (
    video_id      INTEGER NOT NULL REFERENCES videos (id) ON DELETE CASCADE,
    annotation_id INTEGER NOT NULL REFERENCES annotations (id) ON DELETE CASCADE,
    version       INTEGER NOT NULL CHECK (version > 0),
    document      TEXT    NOT NULL,
    kind          TEXT    NOT NULL CHECK (kind IN ('autosave', 'save', 'import', 'restore', 'copy')),
    keyframes     INTEGER NOT NULL,
    saved_by      INTEGER REFERENCES users (id) ON DELETE SET NULL,
    started_at    INTEGER NOT NULL,
    saved_at      INTEGER NOT NULL,
    PRIMARY KEY (video_id, version)
);
INSERT INTO scene_versions_by_annotation
SELECT v.video_id, a.id, v.version, v.document, v.kind, v.keyframes, v.saved_by, v.started_at, v.saved_at
FROM scene_versions v JOIN annotations a ON a.video_id = v.video_id;
DROP TABLE scene_versions;
ALTER TABLE scene_versions_by_annotation RENAME TO scene_versions;
CREATE INDEX scene_versions_annotation ON scene_versions (annotation_id, version);
DROP TABLE scenes;

-- Who annotates which video, and how far they are.
CREATE TABLE assignments (
    video_id    INTEGER NOT NULL REFERENCES videos (id) ON DELETE CASCADE,
    user_id     INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
    state       TEXT    NOT NULL CHECK (state IN ('to_do', 'in_progress', 'done', 'reviewed')),
    note        TEXT    NOT NULL DEFAULT '' CHECK (length(note) <= 500),
    assigned_by INTEGER REFERENCES users (id) ON DELETE SET NULL,
    assigned_at INTEGER NOT NULL,
    updated_at  INTEGER NOT NULL,
    PRIMARY KEY (video_id, user_id)
);
CREATE INDEX assignments_user ON assignments (user_id);
