-- Every saved version of a video's scene, so that no save, however wrong, loses the work
-- before it: explicit saves, imports and restores each keep their version; the autosave's
-- small edits keep one version per minute of editing (the minute's last state).
CREATE TABLE scene_versions (
    video_id   INTEGER NOT NULL REFERENCES videos (id) ON DELETE CASCADE,
    version    INTEGER NOT NULL CHECK (version > 0),
    document   TEXT    NOT NULL,
    kind       TEXT    NOT NULL CHECK (kind IN ('autosave', 'save', 'import', 'restore')),
    keyframes  INTEGER NOT NULL,
    saved_by   INTEGER REFERENCES users (id) ON DELETE SET NULL,
    -- When the edits this version holds began: an autosave version absorbs the next
    -- autosave of the same annotator within a minute of this.
    started_at INTEGER NOT NULL,
    saved_at   INTEGER NOT NULL,
    PRIMARY KEY (video_id, version)
);

-- The scenes saved before history was kept become their first version.
INSERT INTO scene_versions (video_id, version, document, kind, keyframes, saved_by, started_at, saved_at)
SELECT s.video_id, s.version, s.document, 'save',
       (SELECT count(*) FROM json_each(s.document, '$.tracks') AS t, json_each(t.value, '$.keyframes')),
       s.updated_by, s.updated_at, s.updated_at
FROM scenes s;
