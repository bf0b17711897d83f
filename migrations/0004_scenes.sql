-- The annotation of each video: one versioned JSON document (tracks, keyframes, states).
-- The version rises with every save, so two annotators cannot overwrite each other unseen.
CREATE TABLE scenes (
    video_id   INTEGER PRIMARY KEY REFERENCES videos (id) ON DELETE CASCADE,
    version    INTEGER NOT NULL CHECK (version > 0),
    document   TEXT    NOT NULL,
    updated_by INTEGER REFERENCES users (id) ON DELETE SET NULL,
    updated_at INTEGER NOT NULL
);
