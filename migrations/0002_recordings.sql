-- EyeLink recordings: one row per (file, block) mapped to a participant and a video, with
-- the gaze per video frame it produced and the figures the quality page shows.

CREATE TABLE recordings (
    id                 INTEGER PRIMARY KEY,
    study_id           INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    participant_id     INTEGER NOT NULL REFERENCES participants (id) ON DELETE CASCADE,
    video_id           INTEGER NOT NULL REFERENCES videos (id) ON DELETE CASCADE,
    blob_sha256        TEXT    NOT NULL REFERENCES blobs (sha256),
    original_name      TEXT    NOT NULL DEFAULT '',
    format             TEXT    NOT NULL CHECK (format IN ('asc', 'sample_report')),
    block_index        INTEGER NOT NULL CHECK (block_index >= 0),
    tracker            TEXT,
    rate_hz            REAL    NOT NULL CHECK (rate_hz > 0),
    eyes               TEXT    NOT NULL,
    eye_used           TEXT    NOT NULL CHECK (eye_used IN ('left', 'right', 'average')),
    onset_time         REAL    NOT NULL,
    onset_source       TEXT    NOT NULL,
    settings_json      TEXT    NOT NULL,
    samples            INTEGER NOT NULL,
    missing_samples    INTEGER NOT NULL,
    blinks             INTEGER NOT NULL,
    validation_avg_deg REAL,
    validation_max_deg REAL,
    frame_count        INTEGER NOT NULL,
    valid_frames       INTEGER NOT NULL,
    created_at         INTEGER NOT NULL,
    CONSTRAINT recordings_file_block_unique UNIQUE (study_id, blob_sha256, block_index)
);
CREATE INDEX recordings_study ON recordings (study_id);
CREATE INDEX recordings_participant ON recordings (participant_id);
CREATE INDEX recordings_video ON recordings (video_id);

-- Gaze per video frame in video pixels; NULL x/y for a missing frame.
CREATE TABLE gaze_frames (
    recording_id INTEGER NOT NULL REFERENCES recordings (id) ON DELETE CASCADE,
    frame        INTEGER NOT NULL,
    x            REAL,
    y            REAL,
    valid        REAL    NOT NULL,
    PRIMARY KEY (recording_id, frame)
) WITHOUT ROWID;
