//! Stored files in an S3-compatible bucket (`--object-store s3://bucket/prefix`), through
//! the `object_store` crate: the endpoint, region and credentials come from the usual
//! `AWS_*` environment variables (`AWS_ENDPOINT`, `AWS_ACCESS_KEY_ID`,
//! `AWS_SECRET_ACCESS_KEY`, `AWS_REGION`, `AWS_ALLOW_HTTP` for a plain-http endpoint).
//! Files keep their content address, `<prefix>/blobs/<aa>/<sha256>`; uploads still land in
//! the data folder's `tmp/` first (hashed while they arrive), then go up in parts.

use std::io;
use std::ops::Range;
use std::path::Path;
use std::sync::Arc;

use bytes::Bytes;
use futures_util::StreamExt as _;
use object_store::aws::AmazonS3Builder;
use object_store::buffered::BufWriter;
use object_store::path::Path as Key;
use object_store::prefix::PrefixStore;
use object_store::{GetOptions, GetRange, ObjectStore};
use sha2::{Digest, Sha256};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// Parts of this size go up one by one (S3's multipart upload) once a file is larger.
const PART_BYTES: usize = 16 << 20;

#[derive(Clone)]
pub struct Bucket {
    store: Arc<dyn ObjectStore>,
    url: String,
}

impl std::fmt::Debug for Bucket {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bucket").field("url", &self.url).finish()
    }
}

/// What a ranged read answered: the bytes' stream, which bytes they are, of how many.
pub struct Ranged {
    pub body: futures_util::stream::BoxStream<'static, io::Result<Bytes>>,
    pub range: Range<u64>,
    pub size: u64,
}

fn other(e: object_store::Error) -> io::Error {
    match e {
        object_store::Error::NotFound { .. } => io::Error::new(io::ErrorKind::NotFound, e),
        e => io::Error::other(e),
    }
}

impl Bucket {
    /// Opens `s3://bucket/prefix` with the settings of the environment. Nothing is sent
    /// yet: a wrong endpoint or key shows at the first file.
    pub fn open(url: &str) -> Result<Bucket, String> {
        let rest = url
            .strip_prefix("s3://")
            .ok_or_else(|| format!("--object-store must be s3://bucket/prefix, not {url}"))?;
        let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
        if bucket.is_empty() {
            return Err(format!("--object-store names no bucket: {url}"));
        }
        let s3 = AmazonS3Builder::from_env()
            .with_bucket_name(bucket)
            .build()
            .map_err(|e| format!("the bucket {url}: {e}"))?;
        let store: Arc<dyn ObjectStore> = match prefix.trim_matches('/') {
            "" => Arc::new(s3),
            prefix => Arc::new(PrefixStore::new(s3, prefix)),
        };
        Ok(Bucket {
            store,
            url: url.to_owned(),
        })
    }

    pub fn url(&self) -> &str {
        &self.url
    }

    /// A stored file's key; only a content address has one (`blobs::content_name`).
    fn key(sha256: &str) -> io::Result<Key> {
        let sha256 = super::blobs::content_name(sha256)?;
        Ok(Key::from(format!("blobs/{}/{sha256}", &sha256[..2])))
    }

    pub async fn exists(&self, sha256: &str) -> io::Result<bool> {
        match self.store.head(&Self::key(sha256)?).await {
            Ok(_) => Ok(true),
            Err(object_store::Error::NotFound { .. }) => Ok(false),
            Err(e) => Err(other(e)),
        }
    }

    /// Sends the local file `from` up as `sha256`, in parts when it is large; the object
    /// appears whole or not at all.
    pub async fn upload(&self, from: &Path, sha256: &str) -> io::Result<()> {
        self.send(from, Self::key(sha256)?).await
    }

    /// A finished upload kept for a later request under `name` ([`super::blobs::Blobs::keep`]):
    /// the next step of a form may reach another server of the installation.
    pub async fn keep(&self, from: &Path, name: &str) -> io::Result<()> {
        self.send(from, Self::kept_key(name)).await
    }

    /// Fetches the upload kept under `name` into the local file `to`, streamed (it may be
    /// as large as an upload) into a file of its own first, so that two requests at once
    /// never write one file; false when it is gone.
    pub async fn fetch_kept(&self, name: &str, to: &Path) -> io::Result<bool> {
        let mut got = match self.store.get(&Self::kept_key(name)).await {
            Ok(got) => got.into_stream(),
            Err(object_store::Error::NotFound { .. }) => return Ok(false),
            Err(e) => return Err(other(e)),
        };
        let mut random = [0u8; 8];
        getrandom::fill(&mut random).map_err(|e| io::Error::other(e.to_string()))?;
        let part = to.with_extension(format!(
            "part-{}",
            random
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect::<String>()
        ));
        let written = async {
            let mut file = tokio::fs::File::create_new(&part).await?;
            while let Some(chunk) = got.next().await {
                file.write_all(&chunk.map_err(other)?).await?;
            }
            file.flush().await?;
            tokio::fs::rename(&part, to).await
        }
        .await;
        if written.is_err() {
            let _ = tokio::fs::remove_file(&part).await;
        }
        written.map(|()| true)
    }

    pub async fn forget_kept(&self, name: &str) -> io::Result<()> {
        match self.store.delete(&Self::kept_key(name)).await {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(other(e)),
        }
    }

    fn kept_key(name: &str) -> Key {
        Key::from(format!("kept/{name}"))
    }

    async fn send(&self, from: &Path, key: Key) -> io::Result<()> {
        let mut file = tokio::fs::File::open(from).await?;
        // Two parts in flight at most: an upload holds about 48 MiB, however large.
        let mut up =
            BufWriter::with_capacity(self.store.clone(), key, PART_BYTES).with_max_concurrency(2);
        let mut buffer = vec![0u8; 1 << 20];
        let sent = async {
            loop {
                let n = file.read(&mut buffer).await?;
                if n == 0 {
                    break;
                }
                up.write_all(&buffer[..n]).await?;
            }
            up.shutdown().await
        }
        .await;
        if sent.is_err() {
            let _ = up.abort().await;
        }
        sent
    }

    pub async fn read(&self, sha256: &str) -> io::Result<Vec<u8>> {
        let got = self.store.get(&Self::key(sha256)?).await.map_err(other)?;
        Ok(got.bytes().await.map_err(other)?.to_vec())
    }

    /// `range` of the object (`None`: all of it), streamed.
    pub async fn read_range(&self, sha256: &str, range: Option<GetRange>) -> io::Result<Ranged> {
        let options = GetOptions {
            range,
            ..GetOptions::default()
        };
        let got = self
            .store
            .get_opts(&Self::key(sha256)?, options)
            .await
            .map_err(other)?;
        let (range, size) = (got.range.clone(), got.meta.size);
        let body = got.into_stream().map(|r| r.map_err(other)).boxed();
        Ok(Ranged { body, range, size })
    }

    /// Whether the object is there and still has that SHA-256.
    pub async fn is_intact(&self, sha256: &str) -> io::Result<bool> {
        let mut got = match self.store.get(&Self::key(sha256)?).await {
            Ok(got) => got.into_stream(),
            Err(object_store::Error::NotFound { .. }) => return Ok(false),
            Err(e) => return Err(other(e)),
        };
        let mut hasher = Sha256::new();
        while let Some(chunk) = got.next().await {
            hasher.update(chunk.map_err(other)?);
        }
        Ok(format!("{:x}", hasher.finalize()) == sha256)
    }

    pub async fn remove(&self, sha256: &str) -> io::Result<()> {
        match self.store.delete(&Self::key(sha256)?).await {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(other(e)),
        }
    }

    /// Every stored object's content address and its age in seconds (names that are no
    /// SHA-256, which gazelab never writes, are left out and alone).
    pub async fn list(&self) -> io::Result<Vec<(String, i64)>> {
        let mut listed = self.list_under("blobs").await?;
        listed.retain(|(name, _)| super::blobs::content_name(name).is_ok());
        Ok(listed)
    }

    /// The kept uploads: key and age in microseconds (to the store's millisecond), fine
    /// enough to tell which of an account's previews came first.
    pub async fn list_kept(&self) -> io::Result<Vec<(String, i64)>> {
        Ok(self
            .list_micros("kept")
            .await?
            .into_iter()
            .map(|(name, modified)| (name, now_micros() - modified))
            .collect())
    }

    /// Removes the kept uploads older than `age_s` seconds; how many.
    pub async fn sweep_kept(&self, age_s: i64) -> io::Result<usize> {
        let mut removed = 0;
        for (name, age) in self.list_under("kept").await? {
            if age > age_s {
                self.forget_kept(&name).await?;
                removed += 1;
            }
        }
        Ok(removed)
    }

    /// The objects under `prefix`: name and age in seconds.
    async fn list_under(&self, prefix: &str) -> io::Result<Vec<(String, i64)>> {
        let now = now_micros();
        Ok(self
            .list_micros(prefix)
            .await?
            .into_iter()
            .map(|(name, modified)| (name, (now - modified) / 1_000_000))
            .collect())
    }

    /// The objects under `prefix`: name and when last written, in microseconds since 1970.
    async fn list_micros(&self, prefix: &str) -> io::Result<Vec<(String, i64)>> {
        let mut listed = self.store.list(Some(&Key::from(prefix)));
        let mut out = Vec::new();
        while let Some(meta) = listed.next().await {
            let meta = meta.map_err(other)?;
            if let Some(name) = meta.location.filename() {
                out.push((name.to_owned(), meta.last_modified.timestamp_micros()));
            }
        }
        Ok(out)
    }
}

fn now_micros() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as i64)
}
