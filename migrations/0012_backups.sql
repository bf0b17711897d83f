-- Backups taken with `gazelab backup`, so the admin page can say when the last one was.
CREATE TABLE backups (
    id          INTEGER PRIMARY KEY,
    finished_at INTEGER NOT NULL,
    path        TEXT    NOT NULL,
    files       INTEGER NOT NULL,
    bytes       INTEGER NOT NULL
);
