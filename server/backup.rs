//! Backups of a data folder, taken while the server runs, and their restore. An archive is
//! a zip (stored, not compressed: videos and gzipped recordings do not shrink) of a
//! consistent copy of the database (SQLite's `VACUUM INTO`), every file it refers to, and
//! a manifest with each file's size and SHA-256, written last. A restore checks every sum
//! before the folder it makes is put in place, so a damaged archive restores nothing.

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::store::{Store, StoreError, now};

/// The manifest's name in the archive, and its format.
const MANIFEST: &str = "MANIFEST.json";
const FORMAT: &str = "gazelab-backup/1";
const DATABASE: &str = "gazelab.db";

#[derive(Debug, thiserror::Error)]
pub enum BackupError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("{0}")]
    Io(#[from] io::Error),
    #[error("the archive: {0}")]
    Zip(#[from] zip::result::ZipError),
    /// The archive is not one of ours, or it was damaged: what is wrong.
    #[error("{0}")]
    Damaged(String),
    /// The place to restore into is taken.
    #[error("{0}")]
    Refused(String),
}

pub type BackupResult<T> = Result<T, BackupError>;

/// One file of the archive as the manifest lists it.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Entry {
    path: String,
    bytes: u64,
    sha256: String,
}

#[derive(Debug, Serialize, Deserialize)]
struct Manifest {
    format: String,
    created_at: i64,
    files: Vec<Entry>,
}

/// What a backup or restore handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Summary {
    pub files: usize,
    pub bytes: u64,
}

/// Writes a backup of the store (whose data folder is `data_dir`) to `to`. Uploads and
/// deletes go on meanwhile: the files the copy of the database refers to are held (as an
/// upload holds its file) until they are in the archive.
pub async fn backup(store: &Store, data_dir: &Path, to: &Path) -> BackupResult<Summary> {
    let db = sqlite_of(store)?;
    let holds: Vec<i64> = sqlx::query_scalar(
        "INSERT INTO blob_holds (sha256, created_at) SELECT sha256, ? FROM blobs RETURNING id",
    )
    .bind(now())
    .fetch_all(db)
    .await
    .map_err(StoreError::from)?;
    let result = write_archive(store, data_dir, to).await;
    let released = release(store, &holds).await;
    let summary = result?;
    released?;
    sqlx::query("INSERT INTO backups (finished_at, path, files, bytes) VALUES (?, ?, ?, ?)")
        .bind(now())
        .bind(to.display().to_string())
        .bind(summary.files as i64)
        .bind(summary.bytes as i64)
        .execute(db)
        .await
        .map_err(StoreError::from)?;
    Ok(summary)
}

/// The backup copies SQLite's file; a PostgreSQL database has its own tools.
fn sqlite_of(store: &Store) -> BackupResult<&sqlx::SqlitePool> {
    if let Some(bucket) = store.blobs.bucket() {
        return Err(BackupError::Refused(format!(
            "gazelab backup copies a data folder's files; the files are in {}: back it up \
             with the object store's own tools (versioning, replication)",
            bucket.url()
        )));
    }
    store.db.sqlite().ok_or_else(|| {
        BackupError::Refused(
            "gazelab backup copies a data folder's SQLite database; back up a PostgreSQL \
             database with pg_dump and the object store with its own tools"
                .to_owned(),
        )
    })
}

async fn release(store: &Store, holds: &[i64]) -> BackupResult<()> {
    let db = sqlite_of(store)?;
    for chunk in holds.chunks(500) {
        let list = chunk
            .iter()
            .map(i64::to_string)
            .collect::<Vec<_>>()
            .join(",");
        sqlx::query(sqlx::AssertSqlSafe(format!(
            "DELETE FROM blob_holds WHERE id IN ({list})"
        )))
        .execute(db)
        .await
        .map_err(StoreError::from)?;
    }
    Ok(())
}

async fn write_archive(store: &Store, data_dir: &Path, to: &Path) -> BackupResult<Summary> {
    let tmp = data_dir.join("tmp");
    std::fs::create_dir_all(&tmp)?;
    let snapshot = tmp.join(format!("backup-{}.db", crate::account::new_secret()));
    let _remove = Removal(snapshot.clone());
    let db = sqlite_of(store)?;
    sqlx::query("VACUUM INTO ?")
        .bind(snapshot.display().to_string())
        .execute(db)
        .await
        .map_err(StoreError::from)?;
    // The copy's holds are the live uploads' (and this backup's): a restored folder has no
    // upload in flight.
    let shas = tidy_snapshot(&snapshot).await?;
    let blobs = store.blobs.clone();
    let (data_dir, to) = (data_dir.to_owned(), to.to_owned());
    tokio::task::spawn_blocking(move || {
        let mut files = vec![(DATABASE.to_owned(), snapshot)];
        for sha in shas {
            let path = blobs.path_of(&sha)?;
            let name = path
                .strip_prefix(&data_dir)
                .map_err(|_| {
                    BackupError::Damaged(format!("{} is outside the data folder", path.display()))
                })?
                .to_string_lossy()
                .into_owned();
            files.push((name, path));
        }
        zip_files(&files, &to)
    })
    .await
    .map_err(|e| BackupError::Io(io::Error::other(e.to_string())))?
}

/// Forgets the copy's upload holds; the files its rows refer to.
async fn tidy_snapshot(snapshot: &Path) -> BackupResult<Vec<String>> {
    use sqlx::Connection as _;
    let options = sqlx::sqlite::SqliteConnectOptions::new().filename(snapshot);
    let mut conn = sqlx::SqliteConnection::connect_with(&options)
        .await
        .map_err(StoreError::from)?;
    sqlx::query("DELETE FROM blob_holds")
        .execute(&mut conn)
        .await
        .map_err(StoreError::from)?;
    let shas = sqlx::query_scalar("SELECT sha256 FROM blobs ORDER BY sha256")
        .fetch_all(&mut conn)
        .await
        .map_err(StoreError::from)?;
    conn.close().await.map_err(StoreError::from)?;
    Ok(shas)
}

/// Writes `files` (archive name, path) and their manifest into a zip at `to`, through a
/// temporary file renamed at the end, so a backup cut off leaves no archive that looks whole.
fn zip_files(files: &[(String, PathBuf)], to: &Path) -> BackupResult<Summary> {
    let partial = PathBuf::from(format!("{}.partial", to.display()));
    let _remove = Removal(partial.clone());
    let mut zip = zip::ZipWriter::new(BufWriter::new(File::create(&partial)?));
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Stored)
        .large_file(true);
    let mut entries = Vec::with_capacity(files.len());
    for (name, path) in files {
        zip.start_file(name.as_str(), options)?;
        let mut hashing = Hashing::new(&mut zip);
        io::copy(&mut BufReader::new(File::open(path)?), &mut hashing)?;
        let (bytes, sha256) = hashing.finish();
        entries.push(Entry {
            path: name.clone(),
            bytes,
            sha256,
        });
    }
    let manifest = Manifest {
        format: FORMAT.into(),
        created_at: now(),
        files: entries,
    };
    zip.start_file(MANIFEST, options)?;
    serde_json::to_writer_pretty(&mut zip, &manifest).map_err(io::Error::other)?;
    let file = zip.finish()?.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()?;
    std::fs::rename(&partial, to)?;
    Ok(Summary {
        files: manifest.files.len(),
        bytes: manifest.files.iter().map(|e| e.bytes).sum(),
    })
}

/// Restores an archive into `data_dir`, which must not exist or be empty. Every file is
/// checked against the manifest (and every stored file against its name) in a folder beside
/// it, which becomes `data_dir` only when all of them are right.
pub fn restore(from: &Path, data_dir: &Path) -> BackupResult<Summary> {
    if data_dir.exists() && std::fs::read_dir(data_dir)?.next().is_some() {
        return Err(BackupError::Refused(format!(
            "{} is not empty; restore into a new folder, then point the server at it",
            data_dir.display()
        )));
    }
    let staging = PathBuf::from(format!("{}.restoring", data_dir.display()));
    // Made here, so the cleanup below only ever removes a folder of this restore's.
    std::fs::create_dir(&staging).map_err(|e| {
        BackupError::Refused(format!(
            "{}: {e}; a restore into {} is running or was cut off: remove that folder first",
            staging.display(),
            data_dir.display()
        ))
    })?;
    let mut cleanup = Removal(staging.clone());
    let summary = unpack(from, &staging)?;
    files_are_ours(&staging)?;
    if data_dir.exists() {
        std::fs::remove_dir(data_dir)?;
    }
    std::fs::rename(&staging, data_dir)?;
    cleanup.0 = PathBuf::new();
    Ok(summary)
}

fn unpack(from: &Path, into: &Path) -> BackupResult<Summary> {
    let mut archive = zip::ZipArchive::new(BufReader::new(File::open(from)?))?;
    let manifest: Manifest = {
        let mut text = String::new();
        archive
            .by_name(MANIFEST)
            .map_err(|_| {
                BackupError::Damaged(
                    "the archive has no manifest: it is not a gazelab backup, or it was cut off"
                        .into(),
                )
            })?
            // A manifest lists files, a few hundred bytes each: 256 MiB is millions of them.
            .take(256 << 20)
            .read_to_string(&mut text)?;
        serde_json::from_str(&text)
            .map_err(|e| BackupError::Damaged(format!("the manifest cannot be read: {e}")))?
    };
    if manifest.format != FORMAT {
        return Err(BackupError::Damaged(format!(
            "the archive is a {}, not a {FORMAT}",
            manifest.format
        )));
    }
    if !manifest.files.iter().any(|e| e.path == DATABASE) {
        return Err(BackupError::Damaged("the archive holds no database".into()));
    }
    for entry in &manifest.files {
        let relative = Path::new(&entry.path);
        // Names come from the archive: only the files a backup writes, the database and
        // stored files under their content address (nothing else of a data folder's, such
        // as a database's journal, can be planted).
        if !is_backed_up_name(&entry.path) {
            return Err(BackupError::Damaged(format!(
                "{}: not a file a gazelab backup holds",
                entry.path
            )));
        }
        let target = into.join(relative);
        std::fs::create_dir_all(target.parent().expect("a file's folder"))?;
        let file = archive
            .by_name(&entry.path)
            .map_err(|_| BackupError::Damaged(format!("{} is listed but missing", entry.path)))?;
        if file.size() != entry.bytes {
            return Err(BackupError::Damaged(format!(
                "{} is damaged: {} bytes, the manifest says {}",
                entry.path,
                file.size(),
                entry.bytes
            )));
        }
        let mut file = file.take(entry.bytes);
        let mut out = BufWriter::new(File::create(&target)?);
        let mut hashing = Hashing::new(&mut out);
        // The zip's own checksum may catch the damage first.
        io::copy(&mut file, &mut hashing)
            .map_err(|e| BackupError::Damaged(format!("{} is damaged: {e}", entry.path)))?;
        let (bytes, sha256) = hashing.finish();
        if bytes != entry.bytes || sha256 != entry.sha256 {
            return Err(BackupError::Damaged(format!(
                "{} is damaged: {bytes} bytes with SHA-256 {sha256}, the manifest says {} bytes with {}",
                entry.path, entry.bytes, entry.sha256
            )));
        }
        // A stored file is named by its content.
        if entry.path.starts_with("blobs/") && !entry.path.ends_with(&sha256) {
            return Err(BackupError::Damaged(format!(
                "{}: its content's SHA-256 is {sha256}",
                entry.path
            )));
        }
        out.into_inner().map_err(|e| e.into_error())?.sync_all()?;
    }
    Ok(Summary {
        files: manifest.files.len(),
        bytes: manifest.files.iter().map(|e| e.bytes).sum(),
    })
}

/// Whether `path` is one a backup writes: the database, or `blobs/<aa>/<sha256>`.
fn is_backed_up_name(path: &str) -> bool {
    if path == DATABASE {
        return true;
    }
    let parts: Vec<&str> = path.split('/').collect();
    matches!(parts.as_slice(), ["blobs", shard, name]
        if crate::store::blobs::content_name(name).is_ok() && name.starts_with(shard) && shard.len() == 2)
}

/// Refuses a restored database that gazelab's own migrations would not have made, or whose
/// rows name stored files that are not plain SHA-256 names in the archive: a file's row
/// becomes a path under `blobs/`, and an archive from elsewhere must not make the server
/// read or delete files outside its folder.
fn files_are_ours(staging: &Path) -> BackupResult<()> {
    let present: std::collections::HashSet<String> = files_under(&staging.join("blobs"))
        .into_iter()
        .filter_map(|p| Some(p.file_name()?.to_string_lossy().into_owned()))
        .collect();
    let named = checked_database(&staging.join(DATABASE))?;
    match named
        .into_iter()
        .find(|sha| crate::store::blobs::content_name(sha).is_err() || !present.contains(sha))
    {
        Some(bad) => Err(BackupError::Damaged(format!(
            "the database names a stored file {bad:?} that is not in the archive"
        ))),
        None => Ok(()),
    }
}

/// Checks the restored database's schema against gazelab's own (see [`schema_is_ours`]), then
/// returns the stored files its rows name: every blob, video, recording and model. The
/// restore is called from async and sync code alike, so the queries run on a thread of
/// their own with a runtime of their own.
fn checked_database(db: &Path) -> BackupResult<Vec<String>> {
    let db = db.to_owned();
    std::thread::spawn(move || {
        tokio::runtime::Builder::new_current_thread()
            .build()?
            .block_on(async move {
                use sqlx::Connection as _;
                let options = sqlx::sqlite::SqliteConnectOptions::new()
                    .filename(&db)
                    .read_only(true);
                let mut conn = sqlx::SqliteConnection::connect_with(&options)
                    .await
                    .map_err(StoreError::from)?;
                // Tables and their indexes that disagree (a file written by hand) would
                // answer lookups wrongly; SQLite's own check finds them.
                let check: String = sqlx::query_scalar("PRAGMA integrity_check")
                    .fetch_one(&mut conn)
                    .await
                    .map_err(StoreError::from)?;
                if check != "ok" {
                    return Err(BackupError::Damaged(format!(
                        "the archived database is damaged: {check}"
                    )));
                }
                schema_is_ours(&mut conn).await?;
                let names: Vec<String> = sqlx::query_scalar(
                    "SELECT sha256 FROM blobs UNION SELECT blob_sha256 FROM videos
                     UNION SELECT blob_sha256 FROM recordings UNION SELECT blob_sha256 FROM models",
                )
                .fetch_all(&mut conn)
                .await
                .map_err(StoreError::from)?;
                conn.close().await.map_err(StoreError::from)?;
                Ok(names)
            })
    })
    .join()
    .map_err(|_| BackupError::Io(io::Error::other("the database check stopped")))?
}

/// One object of a SQLite schema: its kind (`table`, `index`, `trigger`, `view`), name, the
/// table it belongs to, and its SQL (none for SQLite's own indexes).
type SchemaObject = (String, String, String, Option<String>);

/// Refuses a database whose schema differs from what gazelab's migrations make: a fresh
/// database migrated to the same version is its measure. A trigger or view could rewrite
/// rows after the restore has checked them (a file's name turned into a path outside the
/// folder on the next login), so each must be one of ours, word for word (gazelab makes
/// none); every table and index must be one of ours, and each table's columns ours. The
/// columns are compared as a set, not the table's text: a database upgraded from an early
/// text of migration 0003 has the same columns in another order.
async fn schema_is_ours(archived: &mut sqlx::SqliteConnection) -> BackupResult<()> {
    use sqlx::Connection as _;
    let migrator = &crate::store::migrations::MIGRATOR;
    let applied: Vec<i64> =
        sqlx::query_scalar("SELECT version FROM _sqlx_migrations WHERE success ORDER BY version")
            .fetch_all(&mut *archived)
            .await
            .map_err(|_| {
                BackupError::Damaged("the archived database is not a gazelab database".into())
            })?;
    if let Some(unknown) = applied.iter().find(|v| !migrator.version_exists(**v)) {
        return Err(BackupError::Damaged(format!(
            "the archived database has migration {unknown}, which this gazelab does not know: \
             restore it with the gazelab that made it, or a newer one"
        )));
    }
    let version = applied.last().copied().unwrap_or(0);
    let mut fresh = sqlx::SqliteConnection::connect("sqlite::memory:")
        .await
        .map_err(StoreError::from)?;
    migrator
        .run_to(version, &mut fresh)
        .await
        .map_err(StoreError::from)?;
    let ours = schema(&mut fresh).await?;
    let theirs = schema(archived).await?;
    for object in &theirs {
        let (kind, name, _, _) = object;
        let matched = match kind.as_str() {
            "table" | "index" => ours
                .iter()
                .any(|o| (&o.0, &o.1, &o.2) == (&object.0, &object.1, &object.2)),
            _ => ours.contains(object),
        };
        if !matched {
            return Err(BackupError::Damaged(format!(
                "the archived database has a {kind} {name:?} that gazelab's migrations do not \
                 make; it is not a gazelab backup, or it was altered"
            )));
        }
        if kind == "table" && shape(archived, name).await? != shape(&mut fresh, name).await? {
            return Err(BackupError::Damaged(format!(
                "the archived database's table {name:?} has other columns, references or \
                 unique keys than gazelab's migrations make; it is not a gazelab backup, or \
                 it was altered"
            )));
        }
    }
    fresh.close().await.map_err(StoreError::from)?;
    Ok(())
}

/// Every object of a database's schema but SQLite's own bookkeeping: its sequence and
/// statistics tables and the indexes it makes for a table's UNIQUE and PRIMARY KEY (no SQL
/// of their own). A file written by hand may name anything `sqlite_…`, a trigger too, so
/// only those are left out by name and kind.
async fn schema(conn: &mut sqlx::SqliteConnection) -> BackupResult<Vec<SchemaObject>> {
    Ok(sqlx::query_as(
        "SELECT type, name, tbl_name, sql FROM sqlite_master
         WHERE NOT (type = 'table' AND name IN
                    ('sqlite_sequence', 'sqlite_stat1', 'sqlite_stat2', 'sqlite_stat3', 'sqlite_stat4'))
           AND NOT (type = 'index' AND sql IS NULL AND name LIKE 'sqlite\\_autoindex\\_%' ESCAPE '\\')
         ORDER BY type, name",
    )
    .fetch_all(conn)
    .await
    .map_err(StoreError::from)?)
}

/// What a table is made of, each part as a sorted list: its columns (generated ones
/// included) with type, NOT NULL, default and primary-key place; its references with their
/// actions (an added `ON DELETE CASCADE` would delete rows on an ordinary request); its
/// unique keys and indexes with their columns.
async fn shape(conn: &mut sqlx::SqliteConnection, table: &str) -> BackupResult<Vec<String>> {
    let columns: Vec<(String, String, bool, Option<String>, i64, i64)> = sqlx::query_as(
        "SELECT name, type, \"notnull\", dflt_value, pk, hidden FROM pragma_table_xinfo(?)",
    )
    .bind(table)
    .fetch_all(&mut *conn)
    .await
    .map_err(StoreError::from)?;
    let references: Vec<(String, String, Option<String>, String, String, String)> = sqlx::query_as(
        "SELECT \"table\", \"from\", \"to\", on_update, on_delete, \"match\"
             FROM pragma_foreign_key_list(?)",
    )
    .bind(table)
    .fetch_all(&mut *conn)
    .await
    .map_err(StoreError::from)?;
    let indexes: Vec<(String, bool, String, bool, String)> = sqlx::query_as(
        "SELECT l.name, l.\"unique\", l.origin, l.partial,
                (SELECT group_concat(i.name, ',') FROM pragma_index_info(l.name) i)
         FROM pragma_index_list(?) l",
    )
    .bind(table)
    .fetch_all(&mut *conn)
    .await
    .map_err(StoreError::from)?;
    let mut parts: Vec<String> = columns
        .iter()
        .map(|c| format!("column {c:?}"))
        .chain(references.iter().map(|r| format!("reference {r:?}")))
        // SQLite names the indexes it makes for UNIQUE and PRIMARY KEY by their place, so
        // those are compared by what they are, not by name.
        .chain(indexes.iter().map(|(name, unique, origin, partial, cols)| {
            let name = if origin == "c" { name.as_str() } else { "" };
            format!("index {name} {unique} {origin} {partial} {cols}")
        }))
        .collect();
    parts.sort();
    Ok(parts)
}

/// Every file under `dir`, at any depth (none when it does not exist).
pub fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = entry.path();
        if path.is_dir() {
            found.extend(files_under(&path));
        } else {
            found.push(path);
        }
    }
    found
}

/// A writer that counts and hashes what passes through it.
struct Hashing<W> {
    inner: W,
    sha: Sha256,
    bytes: u64,
}

impl<W: Write> Hashing<W> {
    fn new(inner: W) -> Self {
        Hashing {
            inner,
            sha: Sha256::new(),
            bytes: 0,
        }
    }

    fn finish(self) -> (u64, String) {
        (self.bytes, hex(&self.sha.finalize()))
    }
}

impl<W: Write> Write for Hashing<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.sha.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Removes a file or folder when dropped, unless its path was emptied.
struct Removal(PathBuf);

impl Drop for Removal {
    fn drop(&mut self) {
        if self.0.as_os_str().is_empty() {
            return;
        }
        if self.0.is_dir() {
            let _ = std::fs::remove_dir_all(&self.0);
        } else {
            let _ = std::fs::remove_file(&self.0);
        }
    }
}

/// The last backup: when it finished, where it went, how much it held.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct LastBackup {
    pub finished_at: i64,
    pub path: String,
    pub files: i64,
    pub bytes: i64,
}

pub async fn last(store: &Store) -> Result<Option<LastBackup>, StoreError> {
    Ok(crate::on_db!(store.db, |e| sqlx::query_as(
        "SELECT finished_at, path, files, bytes FROM backups ORDER BY id DESC LIMIT 1",
    )
    .fetch_optional(e)
    .await)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A folder as a restore unpacks it, its database naming `sha` as a stored file.
    async fn unpacked(sha: &str, with_file: bool) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).await.unwrap();
        sqlx::query("INSERT INTO blobs (sha256, size_bytes, created_at) VALUES (?, 1, 0)")
            .bind(sha)
            .execute(store.db.sqlite().unwrap())
            .await
            .unwrap();
        if with_file {
            let path = store.blobs.path_of(sha).unwrap();
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(path, b"x").unwrap();
        }
        store.db.close().await;
        dir
    }

    #[tokio::test]
    async fn a_restored_database_may_name_only_the_archives_own_files() {
        let good = "ab".repeat(32);
        assert!(files_are_ours(unpacked(&good, true).await.path()).is_ok());
        for (sha, with_file) in [
            (good.as_str(), false),
            ("../../../../home/lab/.ssh/authorized_keys", false),
            ("a", false),
        ] {
            let refused = files_are_ours(unpacked(sha, with_file).await.path());
            assert!(
                matches!(&refused, Err(BackupError::Damaged(why)) if why.contains("not in the archive")),
                "{sha}: {refused:?}"
            );
        }
    }

    #[tokio::test]
    async fn a_database_with_a_trigger_view_or_table_of_its_own_is_refused() {
        let good = "ab".repeat(32);
        for (made, what) in [
            (
                "CREATE TRIGGER rename AFTER INSERT ON sessions BEGIN \
                 UPDATE videos SET blob_sha256 = '../outside/secret.txt'; END",
                "trigger \"rename\"",
            ),
            (
                "CREATE VIEW everyone AS SELECT * FROM users",
                "view \"everyone\"",
            ),
            ("CREATE TABLE extra (x)", "table \"extra\""),
            (
                "ALTER TABLE videos ADD COLUMN extra TEXT",
                "table \"videos\"",
            ),
            ("CREATE INDEX extra ON videos (title)", "index \"extra\""),
        ] {
            let dir = unpacked(&good, true).await;
            let db = dir.path().join(DATABASE);
            let options = sqlx::sqlite::SqliteConnectOptions::new().filename(&db);
            let pool = sqlx::SqlitePool::connect_with(options).await.unwrap();
            sqlx::raw_sql(sqlx::AssertSqlSafe(made))
                .execute(&pool)
                .await
                .unwrap();
            pool.close().await;
            let refused = files_are_ours(dir.path());
            assert!(
                matches!(&refused, Err(BackupError::Damaged(why)) if why.contains(what)),
                "{made}: {refused:?}"
            );
        }
    }
}
