-- Gaze labels: each study's labelling rule (margin, screen geometry), and per recording
-- the screen and shown-video widths its gaze was recorded at, so a margin in degrees can be
-- turned into video pixels. Recordings imported before this have NULL widths and count
-- one screen pixel as one video pixel.

ALTER TABLE recordings ADD COLUMN screen_width_px REAL;
ALTER TABLE recordings ADD COLUMN shown_width_px REAL;

CREATE TABLE label_rules (
    study_id   INTEGER PRIMARY KEY REFERENCES studies (id) ON DELETE CASCADE,
    rule       TEXT    NOT NULL,
    updated_at INTEGER NOT NULL
);
