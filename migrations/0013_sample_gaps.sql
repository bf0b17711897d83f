-- Stretches of a recording with no sample lines (dropped samples), found by the samples'
-- timestamps at import: a JSON list of {"at_ms", "duration_ms", "samples"} inside the
-- video, times counted from the video's onset. NULL for recordings imported before gaps
-- were looked for (their samples were placed by position).
ALTER TABLE recordings ADD COLUMN gaps_json TEXT;
