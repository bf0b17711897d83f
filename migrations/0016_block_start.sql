-- Where a recording's START … END block began, on the tracker's clock (ms), so the video's
-- onset can be shown as time into the recording. Recordings imported before keep none.
ALTER TABLE recordings ADD COLUMN block_start_time REAL;
