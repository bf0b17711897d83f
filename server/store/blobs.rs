//! Content-addressed file storage: a file is stored once, at `blobs/<aa>/<sha256>`, never
//! under a name a user chose: in the data folder, or in a bucket (`store/bucket.rs`). Uploads
//! are written to `tmp/` first and only moved (or sent) into place once complete, so an
//! interrupted upload leaves nothing behind.

use std::io;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};
use tokio::fs::{self, File};
use tokio::io::AsyncWriteExt;

use super::bucket::Bucket;
use super::{Store, StoreResult, now};
use crate::ids::UserId;

/// Every upload in `tmp/` is named this and 32 random hex digits.
const UPLOAD_PREFIX: &str = "upload-";
/// A kept upload in `tmp/` is named this, its owner's id, `-` and the upload's 32 digits.
const KEPT_PREFIX: &str = "kept-";
/// Uploads one account may keep waiting for their next step at once.
pub const KEPT_PER_OWNER: usize = 2;
/// How long a kept upload waits for its next step (a preview's confirmation).
pub const KEPT_FOR: std::time::Duration = std::time::Duration::from_secs(3600);

/// A kept upload's key (its file name after [`KEPT_PREFIX`], its bucket key after `kept/`).
fn kept_key(owner: UserId, name: &str) -> String {
    format!("{}-{name}", owner.0)
}

/// The key of `owner`'s kept upload `name`; none for a name [`Blobs::keep`] could not have
/// given (so no request reaches another path).
fn valid_kept(owner: UserId, name: &str) -> Option<String> {
    let valid = name.len() == 32 && name.bytes().all(|b| b.is_ascii_hexdigit());
    valid.then(|| kept_key(owner, name))
}

/// The kept uploads in `tmp/`: key and age in microseconds (previews a moment apart must
/// still come in order).
fn kept_in(tmp: &Path) -> Vec<(String, i64)> {
    let Ok(entries) = std::fs::read_dir(tmp) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|entry| {
            let name = entry.file_name().to_string_lossy().into_owned();
            let key = name.strip_prefix(KEPT_PREFIX)?.to_owned();
            let age = entry.metadata().ok()?.modified().ok()?.elapsed().ok()?;
            Some((key, age.as_micros() as i64))
        })
        .collect()
}

fn sweep_kept_in(tmp: &Path) -> usize {
    let mut removed = 0;
    for (key, age) in kept_in(tmp) {
        if age > KEPT_FOR.as_micros() as i64
            && std::fs::remove_file(tmp.join(format!("{KEPT_PREFIX}{key}"))).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

#[derive(Clone, Debug)]
pub struct Blobs {
    root: PathBuf,
    tmp: PathBuf,
    /// Where the files are kept when not in `root`.
    bucket: Option<Bucket>,
}

impl Blobs {
    pub fn open(root: PathBuf) -> io::Result<Blobs> {
        Blobs::open_in(root, None)
    }

    /// The files in `bucket` when one is given, else in `root`; uploads arrive in `tmp/`
    /// beside `root` either way.
    pub fn open_in(root: PathBuf, bucket: Option<Bucket>) -> io::Result<Blobs> {
        let tmp = root.parent().unwrap_or(&root).join("tmp");
        if bucket.is_none() {
            std::fs::create_dir_all(&root)?;
        }
        std::fs::create_dir_all(&tmp)?;
        sweep_stale_uploads(&tmp);
        sweep_kept_in(&tmp);
        Ok(Blobs { root, tmp, bucket })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The bucket the files are kept in, if not the data folder.
    pub fn bucket(&self) -> Option<&Bucket> {
        self.bucket.as_ref()
    }

    /// Where a stored file is in the data folder (with a bucket, only where it would be).
    /// Only a content address names one: every read, write and delete comes through here
    /// (or the bucket's [`content_name`] check), so a row that names anything else (a
    /// restored database altered after its check, say) reaches no file outside `blobs/`.
    pub fn path_of(&self, sha256: &str) -> io::Result<PathBuf> {
        let sha256 = content_name(sha256)?;
        Ok(self.root.join(&sha256[..2]).join(sha256))
    }

    /// A stored file's bytes.
    pub async fn read(&self, sha256: &str) -> io::Result<Vec<u8>> {
        match &self.bucket {
            Some(bucket) => bucket.read(sha256).await,
            None => fs::read(self.path_of(sha256)?).await,
        }
    }

    /// Whether the stored file of `sha256` is there and still has that SHA-256.
    pub async fn is_intact(&self, sha256: &str) -> io::Result<bool> {
        if let Some(bucket) = &self.bucket {
            return bucket.is_intact(sha256).await;
        }
        let (blobs, sha) = (self.clone(), sha256.to_owned());
        tokio::task::spawn_blocking(move || blobs.file_is_intact(&sha))
            .await
            .map_err(io::Error::other)?
    }

    fn file_is_intact(&self, sha256: &str) -> io::Result<bool> {
        let mut file = match std::fs::File::open(self.path_of(sha256)?) {
            Ok(file) => file,
            Err(err) if err.kind() == io::ErrorKind::NotFound => return Ok(false),
            Err(err) => return Err(err),
        };
        let mut hasher = Sha256::new();
        io::copy(&mut file, &mut hasher)?;
        let sum: String = hasher
            .finalize()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        Ok(sum == sha256)
    }

    /// Starts writing a new file; drop the writer (or the [`Pending`] it finishes into) to
    /// discard it.
    pub async fn writer(&self) -> io::Result<BlobWriter> {
        let mut name = [0u8; 16];
        getrandom::fill(&mut name).map_err(|e| io::Error::other(e.to_string()))?;
        let name: String = name.iter().map(|b| format!("{b:02x}")).collect();
        let path = self.tmp.join(format!("{UPLOAD_PREFIX}{name}"));
        let file = File::create_new(&path).await?;
        Ok(BlobWriter {
            file,
            hasher: Sha256::new(),
            size: 0,
            guard: TempGuard(Some(path)),
        })
    }

    /// A pending upload of bytes already in memory (the demo's fixtures).
    pub async fn pending_from(&self, bytes: &[u8]) -> io::Result<Pending> {
        let mut writer = self.writer().await?;
        writer.write(bytes).await?;
        writer.finish().await
    }

    /// Keeps a finished upload in `tmp/` for a later request (a file shown for confirmation
    /// before it is imported) and returns the name to ask for it by, unguessable. With a
    /// bucket it is kept there instead, for whichever server the next request reaches. An
    /// account keeps at most [`KEPT_PER_OWNER`] uploads waiting: keeping another drops its
    /// oldest, so repeated previews cannot fill the disk; each waits [`KEPT_FOR`] at most.
    pub async fn keep(&self, mut pending: Pending, owner: UserId) -> io::Result<String> {
        let path = pending.guard.0.take().expect("a pending blob has its file");
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .strip_prefix(UPLOAD_PREFIX)
            .unwrap_or_default()
            .to_owned();
        let key = kept_key(owner, &name);
        self.make_room(owner).await?;
        if let Some(bucket) = &self.bucket {
            // Only there: one copy, which whichever server uses it first removes.
            let sent = bucket.keep(&path, &key).await;
            let _ = fs::remove_file(&path).await;
            sent?;
        } else {
            let kept = self.tmp.join(format!("{KEPT_PREFIX}{key}"));
            if let Err(err) = fs::rename(&path, &kept).await {
                let _ = fs::remove_file(&path).await;
                return Err(err);
            }
            // Stamped with the clock's own precision (a file's time otherwise has the
            // kernel's few milliseconds), so that two previews a moment apart keep their order.
            let file = std::fs::File::options().write(true).open(&kept)?;
            file.set_modified(std::time::SystemTime::now())?;
        }
        Ok(name)
    }

    /// Drops `owner`'s oldest kept uploads until one more fits their quota.
    async fn make_room(&self, owner: UserId) -> io::Result<()> {
        let mine = format!("{}-", owner.0);
        let mut kept: Vec<(String, i64)> = match &self.bucket {
            Some(bucket) => bucket.list_kept().await?,
            None => {
                let tmp = self.tmp.clone();
                tokio::task::spawn_blocking(move || kept_in(&tmp))
                    .await
                    .map_err(io::Error::other)?
            }
        };
        kept.retain(|(key, _)| key.starts_with(&mine));
        // Oldest first.
        kept.sort_by_key(|(_, age)| std::cmp::Reverse(*age));
        let over = (kept.len() + 1).saturating_sub(KEPT_PER_OWNER);
        for (key, _) in kept.into_iter().take(over) {
            self.forget_key(&key).await;
        }
        Ok(())
    }

    /// The upload `owner` kept under `name` by [`Blobs::keep`], if it is still there (with
    /// a bucket, fetched from it into `tmp/`).
    pub async fn kept(&self, name: &str, owner: UserId) -> io::Result<Option<PathBuf>> {
        let Some(key) = valid_kept(owner, name) else {
            return Ok(None);
        };
        let path = self.tmp.join(format!("{KEPT_PREFIX}{key}"));
        match &self.bucket {
            Some(bucket) if bucket.fetch_kept(&key, &path).await? => Ok(Some(path)),
            Some(_) => Ok(None),
            None => Ok(path.is_file().then_some(path)),
        }
    }

    /// Forgets the upload `owner` kept under `name` (here and in the bucket): it has been
    /// used.
    pub async fn forget_kept(&self, name: &str, owner: UserId) {
        if let Some(key) = valid_kept(owner, name) {
            self.forget_key(&key).await;
        }
    }

    async fn forget_key(&self, key: &str) {
        let _ = fs::remove_file(self.tmp.join(format!("{KEPT_PREFIX}{key}"))).await;
        if let Some(bucket) = &self.bucket
            && let Err(err) = bucket.forget_kept(key).await
        {
            tracing::warn!(%key, %err, "could not remove a kept upload");
        }
    }

    /// Removes the kept uploads that waited longer than [`KEPT_FOR`] (run at start and
    /// every hour); how many.
    pub async fn sweep_kept(&self) -> io::Result<usize> {
        // With a bucket, `tmp/` still holds the copies fetched from it for an import.
        let tmp = self.tmp.clone();
        let here = tokio::task::spawn_blocking(move || sweep_kept_in(&tmp))
            .await
            .map_err(io::Error::other)?;
        match &self.bucket {
            Some(bucket) => Ok(here + bucket.sweep_kept(KEPT_FOR.as_secs() as i64).await?),
            None => Ok(here),
        }
    }

    /// A scratch file in `tmp/` for work that must not sit in memory (a recording's text
    /// inflated from its `.gz`, to be mapped), removed when the [`Scratch`] is dropped;
    /// named as an upload is, so the start-up sweep takes any that a crash left.
    pub fn scratch(&self) -> io::Result<Scratch> {
        let mut name = [0u8; 16];
        getrandom::fill(&mut name).map_err(|e| io::Error::other(e.to_string()))?;
        let name: String = name.iter().map(|b| format!("{b:02x}")).collect();
        let path = self.tmp.join(format!("{UPLOAD_PREFIX}{name}"));
        let file = std::fs::File::create_new(&path)?;
        Ok(Scratch {
            file,
            _guard: TempGuard(Some(path)),
        })
    }

    /// Moves a finished upload to its content address. `true` when the content is new.
    /// Uploads go through [`Store::persist`], which holds the file until its rows commit.
    async fn place(&self, mut pending: Pending) -> io::Result<Stored> {
        if let Some(bucket) = &self.bucket {
            let is_new = !bucket.exists(&pending.sha256).await?;
            if is_new {
                bucket.upload(pending.path(), &pending.sha256).await?;
            }
            // The guard removes the upload's file from `tmp/`.
            return Ok(Stored {
                sha256: pending.sha256.clone(),
                size: pending.size,
                is_new,
                hold: None,
            });
        }
        let target = self.path_of(&pending.sha256)?;
        let tmp = pending.guard.0.take().expect("a pending blob has its file");
        if fs::try_exists(&target).await? {
            fs::remove_file(&tmp).await?;
            return Ok(Stored {
                sha256: pending.sha256,
                size: pending.size,
                is_new: false,
                hold: None,
            });
        }
        fs::create_dir_all(target.parent().expect("blob paths have a parent")).await?;
        if let Err(err) = fs::rename(&tmp, &target).await {
            let _ = fs::remove_file(&tmp).await;
            return Err(err);
        }
        // The rename is durable only once its directory is: a crash must not lose a file
        // whose row commits next.
        File::open(target.parent().expect("blob paths have a parent"))
            .await?
            .sync_all()
            .await?;
        Ok(Stored {
            sha256: pending.sha256,
            size: pending.size,
            is_new: true,
            hold: None,
        })
    }

    /// Deletes the rows and files of blobs nothing refers to or holds any more. The rows go
    /// and the files are removed inside one write transaction, so no upload can take up the
    /// content in between.
    pub async fn collect_garbage(&self, conn: &mut impl super::Linked) -> StoreResult<usize> {
        let mut link = conn.link();
        let mut tx = link.begin().await?;
        let gone: Vec<String> = crate::on_tx!(tx, |e| {
            sqlx::query_scalar(
            "DELETE FROM blobs WHERE sha256 NOT IN (SELECT blob_sha256 FROM videos UNION SELECT blob_sha256 FROM recordings UNION SELECT blob_sha256 FROM models)
                AND sha256 NOT IN (SELECT sha256 FROM blob_holds) RETURNING sha256",
        )
        .fetch_all(e)
        .await
        })?;
        for sha in &gone {
            self.remove(sha).await;
        }
        tx.commit().await?;
        Ok(gone.len())
    }

    async fn remove(&self, sha: &str) {
        if let Some(bucket) = &self.bucket {
            if let Err(err) = bucket.remove(sha).await {
                tracing::warn!(%sha, %err, "could not remove an unreferenced blob");
            }
            return;
        }
        let path = match self.path_of(sha) {
            Ok(path) => path,
            Err(err) => {
                tracing::warn!(%sha, %err, "a blob row names no stored file");
                return;
            }
        };
        match fs::remove_file(path).await {
            Ok(()) => {}
            Err(err) if err.kind() == io::ErrorKind::NotFound => {}
            Err(err) => tracing::warn!(%sha, %err, "could not remove an unreferenced blob"),
        }
    }
}

/// `name` when it is a content address (64 lowercase hex digits, a SHA-256), else an
/// `InvalidInput` error: the one gate between a name read from a row and a path or key.
pub fn content_name(name: &str) -> io::Result<&str> {
    if name.len() == 64 && name.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f')) {
        Ok(name)
    } else {
        Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{name:?} is not a stored file's name (a SHA-256)"),
        ))
    }
}

/// A hold older than this belongs to an upload whose process died before it committed.
const STALE_HOLD_S: i64 = 24 * 3600;

impl Store {
    /// Moves a finished upload into `blobs/`, holding its content first: from then until
    /// the rows that refer to it commit ([`register`] ends the hold in their transaction) or
    /// the upload fails ([`Store::release`]), no failed request or garbage collection
    /// removes the file, even when another upload of the same content fails meanwhile.
    pub async fn persist(&self, pending: Pending) -> StoreResult<Stored> {
        // In a transaction, for the writer lock: a garbage collection that has just deleted
        // this content's row removes its file before the hold commits, and the upload below
        // then finds no file and puts its own (SQLite's single writer orders them the same).
        let mut tx = self.db.begin().await?;
        let hold: i64 = crate::on_tx!(tx, |e| sqlx::query_scalar(
            "INSERT INTO blob_holds (sha256, created_at) VALUES ($1, $2) RETURNING id",
        )
        .bind(&pending.sha256)
        .bind(now())
        .fetch_one(e)
        .await)?;
        tx.commit().await?;
        match self.blobs.place(pending).await {
            Ok(stored) => Ok(Stored {
                hold: Some(hold),
                ..stored
            }),
            Err(err) => {
                self.end_hold(hold).await;
                Err(err.into())
            }
        }
    }

    /// Gives up a stored upload whose rows could not be committed. Its file is removed only
    /// when nothing refers to it and no other upload holds it, decided under the database's
    /// write lock: an upload that holds the content later finds no file and puts its own.
    pub async fn release(&self, stored: &Stored) {
        if let Err(err) = self.try_release(stored).await {
            tracing::warn!(sha = %stored.sha256, %err, "could not release an upload's file");
        }
    }

    async fn try_release(&self, stored: &Stored) -> StoreResult<()> {
        let mut tx = self.db.begin().await?;
        // The first write takes the write lock, whether or not it deletes a row.
        crate::on_tx!(tx, |e| sqlx::query("DELETE FROM blob_holds WHERE id = $1")
            .bind(stored.hold.unwrap_or(-1))
            .execute(e)
            .await
            .map(crate::store::Done::from))?;
        let needed: bool = crate::on_tx!(tx, |e| sqlx::query_scalar(
            "SELECT EXISTS (SELECT 1 FROM blobs WHERE sha256 = $1)
                 OR EXISTS (SELECT 1 FROM blob_holds WHERE sha256 = $1)",
        )
        .bind(&stored.sha256)
        .fetch_one(e)
        .await)?;
        if !needed {
            self.blobs.remove(&stored.sha256).await;
        }
        tx.commit().await?;
        Ok(())
    }

    /// Removes the bucket's object of `sha` if, under the writer lock, no row refers to it
    /// and no upload holds it: other servers of the installation keep serving (and may
    /// take up the content) while one sweeps at its start. Whether it was removed.
    async fn unclaimed(&self, sha: &str) -> StoreResult<bool> {
        let Some(bucket) = self.blobs.bucket() else {
            return Ok(false);
        };
        let mut tx = self.db.begin().await?;
        let needed: bool = crate::on_tx!(tx, |e| sqlx::query_scalar(
            "SELECT EXISTS (SELECT 1 FROM blobs WHERE sha256 = $1)
                 OR EXISTS (SELECT 1 FROM blob_holds WHERE sha256 = $1)",
        )
        .bind(sha)
        .fetch_one(e)
        .await)?;
        if !needed {
            bucket.remove(sha).await?;
        }
        tx.commit().await?;
        Ok(!needed)
    }

    async fn end_hold(&self, hold: i64) {
        let _ = crate::on_db!(&self.db, |e| sqlx::query(
            "DELETE FROM blob_holds WHERE id = $1"
        )
        .bind(hold)
        .execute(e)
        .await
        .map(crate::store::Done::from));
    }

    /// At start: forgets the holds of uploads whose process died a day ago or more, then
    /// removes the files in `blobs/` that no row refers to, no upload holds and that are a
    /// day old (an upload killed between its move into `blobs/` and its commit left them).
    pub(super) async fn sweep_leftovers(&self) -> StoreResult<usize> {
        crate::on_db!(&self.db, |e| sqlx::query(
            "DELETE FROM blob_holds WHERE created_at < $1"
        )
        .bind(now() - STALE_HOLD_S)
        .execute(e)
        .await
        .map(crate::store::Done::from))?;
        let stored: i64 = crate::on_db!(&self.db, |e| sqlx::query_scalar(
            "SELECT (SELECT count(*) FROM blobs) + (SELECT count(*) FROM blob_holds)"
        )
        .fetch_one(e)
        .await)?;
        if stored == 0 {
            // A database that knows no file at all beside a folder that holds some is not
            // this folder's (a new PostgreSQL database, the wrong URL): its files are not
            // leftovers, and nothing is removed.
            return Ok(0);
        }
        let known: std::collections::HashSet<String> =
            crate::on_db!(&self.db, |e| sqlx::query_scalar(
                "SELECT sha256 FROM blobs UNION SELECT sha256 FROM blob_holds"
            )
            .fetch_all(e)
            .await)?
            .into_iter()
            .collect();
        let mut removed = 0;
        if let Some(bucket) = self.blobs.bucket() {
            // Kept uploads of confirmations that never came, as in `tmp/`.
            bucket.sweep_kept(KEPT_FOR.as_secs() as i64).await?;
            for (name, age) in bucket.list().await? {
                if age > STALE_HOLD_S && !known.contains(&name) && self.unclaimed(&name).await? {
                    removed += 1;
                }
            }
            if removed > 0 {
                tracing::info!(removed, "removed objects of uploads that never committed");
            }
            return Ok(removed);
        }
        for shard in std::fs::read_dir(self.blobs.root())?.flatten() {
            let Ok(files) = std::fs::read_dir(shard.path()) else {
                continue;
            };
            for file in files.flatten() {
                let name = file.file_name().to_string_lossy().into_owned();
                let old = file.metadata().and_then(|m| m.modified()).is_ok_and(|t| {
                    t.elapsed()
                        .is_ok_and(|age| age.as_secs() as i64 > STALE_HOLD_S)
                });
                if old && !known.contains(&name) {
                    std::fs::remove_file(file.path())?;
                    removed += 1;
                }
            }
        }
        if removed > 0 {
            tracing::info!(removed, "removed files of uploads that never committed");
        }
        Ok(removed)
    }
}

/// An upload in `tmp/` older than this was cut off by a crash, or kept for a confirmation
/// that never came: no request runs for a day.
const STALE_UPLOAD: std::time::Duration = std::time::Duration::from_secs(24 * 3600);

/// Removes stale uploads, so that killed uploads and abandoned confirmations do not pile up.
fn sweep_stale_uploads(tmp: &Path) {
    let Ok(entries) = std::fs::read_dir(tmp) else {
        return;
    };
    for entry in entries.flatten() {
        let stale = entry
            .metadata()
            .and_then(|m| m.modified())
            .is_ok_and(|t| t.elapsed().is_ok_and(|age| age > STALE_UPLOAD));
        let ours = entry
            .file_name()
            .to_string_lossy()
            .starts_with(UPLOAD_PREFIX);
        if ours && stale {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// Records a stored file so rows can refer to it, and ends its upload's hold: call it in
/// the transaction that writes those rows.
pub async fn register(mut conn: &mut impl super::Linked, stored: &Stored) -> StoreResult<()> {
    crate::on_tx!(conn, |e| {
        sqlx::query("INSERT INTO blobs (sha256, size_bytes, created_at) VALUES ($1, $2, $3) ON CONFLICT DO NOTHING")
        .bind(&stored.sha256)
        .bind(stored.size as i64)
        .bind(now())
        .execute(e)
        .await.map(crate::store::Done::from)
    })?;
    if let Some(hold) = stored.hold {
        crate::on_tx!(conn, |e| sqlx::query(
            "DELETE FROM blob_holds WHERE id = $1"
        )
        .bind(hold)
        .execute(e)
        .await
        .map(crate::store::Done::from))?;
    }
    Ok(())
}

/// A file of [`Blobs::scratch`]: written, then read (mapped), then gone.
#[derive(Debug)]
pub struct Scratch {
    pub file: std::fs::File,
    /// Held for its drop: the file goes with the scratch.
    _guard: TempGuard,
}

/// Removes its file unless it was handed on.
#[derive(Debug)]
struct TempGuard(Option<PathBuf>);

impl Drop for TempGuard {
    fn drop(&mut self) {
        if let Some(path) = self.0.take() {
            let _ = std::fs::remove_file(path);
        }
    }
}

#[derive(Debug)]
pub struct BlobWriter {
    file: File,
    hasher: Sha256,
    size: u64,
    guard: TempGuard,
}

impl BlobWriter {
    pub async fn write(&mut self, chunk: &[u8]) -> io::Result<()> {
        self.hasher.update(chunk);
        self.size += chunk.len() as u64;
        self.file.write_all(chunk).await
    }

    pub fn size(&self) -> u64 {
        self.size
    }

    pub async fn finish(mut self) -> io::Result<Pending> {
        self.file.flush().await?;
        self.file.sync_all().await?;
        Ok(Pending {
            sha256: format!("{:x}", self.hasher.finalize()),
            size: self.size,
            guard: self.guard,
        })
    }
}

/// A complete upload, still in `tmp/`.
#[derive(Debug)]
pub struct Pending {
    pub sha256: String,
    pub size: u64,
    guard: TempGuard,
}

impl Pending {
    pub fn path(&self) -> &Path {
        self.guard
            .0
            .as_deref()
            .expect("a pending blob has its file")
    }
}

#[derive(Debug, Clone)]
pub struct Stored {
    pub sha256: String,
    pub size: u64,
    pub is_new: bool,
    /// The upload's hold on the content, ended when its rows commit.
    pub hold: Option<i64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_dropped_upload_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let blobs = Blobs::open(dir.path().join("blobs")).unwrap();
        let mut w = blobs.writer().await.unwrap();
        w.write(b"half a video").await.unwrap();
        drop(w);
        assert_eq!(
            std::fs::read_dir(dir.path().join("tmp")).unwrap().count(),
            0
        );
    }

    #[tokio::test]
    async fn files_no_row_refers_to_are_swept_at_start_once_a_day_old() {
        let dir = tempfile::tempdir().unwrap();
        let url = crate::store::test_database().await;
        let store = Store::open_with(dir.path(), url.as_deref()).await.unwrap();
        let mut paths = Vec::new();
        for content in [&b"orphan, old"[..], b"orphan, new", b"referenced, old"] {
            let stored = store
                .persist(store.blobs.pending_from(content).await.unwrap())
                .await
                .unwrap();
            let mut tx = store.db.begin().await.unwrap();
            if content.starts_with(b"referenced") {
                register(&mut tx, &stored).await.unwrap();
            } else {
                // A killed upload: its hold went stale, its row never came.
                crate::on_tx!(tx, |e| sqlx::query("UPDATE blob_holds SET created_at = 0")
                    .execute(e)
                    .await
                    .map(crate::store::Done::from))
                .unwrap();
            }
            tx.commit().await.unwrap();
            paths.push(store.blobs.path_of(&stored.sha256).unwrap());
        }
        let two_days_ago = std::time::SystemTime::now() - std::time::Duration::from_secs(2 * 86400);
        for path in [&paths[0], &paths[2]] {
            std::fs::File::options()
                .write(true)
                .open(path)
                .unwrap()
                .set_modified(two_days_ago)
                .unwrap();
        }
        store.db.close().await;
        let store = Store::open_with(dir.path(), url.as_deref()).await.unwrap();
        assert!(!paths[0].exists(), "an old orphan is removed");
        assert!(
            paths[1].exists(),
            "a recent one may belong to an upload still running"
        );
        assert!(paths[2].exists(), "a referenced file stays");
        let holds: i64 = crate::on_db!(&store.db, |e| sqlx::query_scalar(
            "SELECT COUNT(*) FROM blob_holds"
        )
        .fetch_one(e)
        .await)
        .unwrap();
        assert_eq!(holds, 0, "stale holds are forgotten");
    }

    #[tokio::test]
    async fn identical_content_is_stored_once_under_its_hash() {
        let dir = tempfile::tempdir().unwrap();
        let blobs = Blobs::open(dir.path().join("blobs")).unwrap();
        let mut stored = Vec::new();
        for _ in 0..2 {
            let mut w = blobs.writer().await.unwrap();
            w.write(b"abc").await.unwrap();
            stored.push(blobs.place(w.finish().await.unwrap()).await.unwrap());
        }
        let sha = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
        assert_eq!(stored[0].sha256, sha);
        assert!(stored[0].is_new && !stored[1].is_new);
        assert_eq!(std::fs::read(blobs.path_of(sha).unwrap()).unwrap(), b"abc");
        assert_eq!(
            std::fs::read_dir(dir.path().join("tmp")).unwrap().count(),
            0
        );
    }
}
