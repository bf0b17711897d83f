-- What a recording holds, not how its file spells it (eyelink::Recording::content_digest):
-- the same recording sent as .asc, as .asc.gz or with CRLF line endings is found by it, and
-- two imports of it at once cannot both be stored. NULL for recordings imported before it
-- was kept (NULLs never clash); their file's SHA-256 still finds them.
ALTER TABLE recordings ADD COLUMN content_sha256 TEXT;
CREATE UNIQUE INDEX recordings_content_block ON recordings (study_id, content_sha256, block_index);
