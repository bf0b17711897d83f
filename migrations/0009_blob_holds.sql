-- An upload holds its content's file from before it is moved into blobs/ until the rows
-- that refer to it are committed (the hold is deleted in that same transaction) or the
-- upload fails. A file is removed only when no blobs row and no hold names it, decided
-- inside a write transaction, so that no committed row is ever left without its file.
CREATE TABLE blob_holds (
    id         INTEGER PRIMARY KEY,
    sha256     TEXT    NOT NULL,
    created_at INTEGER NOT NULL
);
CREATE INDEX blob_holds_sha256 ON blob_holds (sha256);
