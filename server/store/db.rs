//! The two database engines gazelab runs on, SQLite (a lab's PC, the default) and PostgreSQL
//! (a department's servers), behind one store code path.
//!
//! Every query is written once, in SQL both engines read (`$1` placeholders, `TRUE`,
//! `RETURNING`, `ON CONFLICT`), and run through [`on_db!`] or [`on_tx!`], which compile it
//! once per engine: sqlx's types stay checked for each, with no driver-neutral subset in
//! between. What the engines do differently is here, named:
//! - **Writers.** SQLite lets one write transaction run at a time; the store's transactions
//!   rely on it (a check and the write it decides, a file removed while its row goes).
//!   PostgreSQL gets the same rule from one transaction-level advisory lock that every
//!   [`Db::begin`] takes, so a transaction means the same on both. Single statements run
//!   without it on both.
//! - **The job queue's claim** skips rows another worker is claiming
//!   ([`Dialect::skip_locked`]): PostgreSQL's `FOR UPDATE SKIP LOCKED`; SQLite needs nothing,
//!   its one writer claims alone.
//! - **Clocks.** Leases are counted on the database's clock ([`Db::clock_ms`]), so workers
//!   on several machines need not agree on the time.
//! - **Schemas**: `migrations/` for SQLite (its history since the first release) and
//!   `migrations/postgres/` (the same tables, columns and constraints; a test compares them).

use std::path::Path;
use std::str::FromStr;
use std::time::Duration;

use sqlx::pool::PoolConnection;
use sqlx::postgres::{PgConnectOptions, PgConnection, PgPoolOptions};
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteConnection, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous,
};
use sqlx::{PgPool, Postgres, Sqlite, SqlitePool, Transaction};

use super::StoreResult;

/// One of the two engines' values: a pool, a transaction, a connection.
#[derive(Debug, Clone)]
pub enum Backend<S, P> {
    Sqlite(S),
    Postgres(P),
}

/// The database of a store.
pub type Db = Backend<SqlitePool, PgPool>;
/// A transaction; dropped without [`Tx::commit`] it rolls back.
pub type Tx<'c> = Backend<Transaction<'c, Sqlite>, Transaction<'c, Postgres>>;
/// A connection taken from the pool.
pub type Conn = Backend<PoolConnection<Sqlite>, PoolConnection<Postgres>>;
/// A borrowed connection, what [`on_tx!`] runs a query on.
pub type Link<'c> = Backend<&'c mut SqliteConnection, &'c mut PgConnection>;

/// Which engine a value belongs to, for the few places that say so (the health page, the
/// backup's refusal on PostgreSQL).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Engine {
    Sqlite,
    Postgres,
}

impl Engine {
    pub fn name(self) -> &'static str {
        match self {
            Engine::Sqlite => "sqlite",
            Engine::Postgres => "postgres",
        }
    }
}

/// Runs `$body` with `$e` bound to the engine's pool (`&SqlitePool` or `&PgPool`); the body
/// is compiled once per engine.
#[macro_export]
macro_rules! on_db {
    ($db:expr, |$e:ident| $body:expr) => {
        match &$db {
            $crate::store::Backend::Sqlite($e) => $body,
            $crate::store::Backend::Postgres($e) => $body,
        }
    };
}

/// Runs `$body` with `$e` bound to the engine's connection (`&mut SqliteConnection` or
/// `&mut PgConnection`) of a [`Tx`], [`Conn`] or [`Link`].
#[macro_export]
macro_rules! on_tx {
    ($tx:expr, |$e:ident| $body:expr) => {
        match $crate::store::Linked::link(&mut $tx) {
            $crate::store::Backend::Sqlite($e) => $body,
            $crate::store::Backend::Postgres($e) => $body,
        }
    };
}

/// Implements `FromRow` for both engines' rows with one body (`$row` is the row).
#[macro_export]
macro_rules! from_row {
    ($ty:ty, |$row:ident| $body:block) => {
        impl sqlx::FromRow<'_, sqlx::sqlite::SqliteRow> for $ty {
            fn from_row($row: &sqlx::sqlite::SqliteRow) -> Result<Self, sqlx::Error> {
                use sqlx::Row as _;
                $body
            }
        }
        impl sqlx::FromRow<'_, sqlx::postgres::PgRow> for $ty {
            fn from_row($row: &sqlx::postgres::PgRow) -> Result<Self, sqlx::Error> {
                use sqlx::Row as _;
                $body
            }
        }
    };
}

/// Anything a query can run on inside a transaction or on one connection.
pub trait Linked {
    fn link(&mut self) -> Link<'_>;
}

impl Linked for Tx<'_> {
    fn link(&mut self) -> Link<'_> {
        match self {
            Backend::Sqlite(tx) => Backend::Sqlite(&mut **tx),
            Backend::Postgres(tx) => Backend::Postgres(&mut **tx),
        }
    }
}

impl Linked for Conn {
    fn link(&mut self) -> Link<'_> {
        match self {
            Backend::Sqlite(c) => Backend::Sqlite(&mut **c),
            Backend::Postgres(c) => Backend::Postgres(&mut **c),
        }
    }
}

impl Linked for Link<'_> {
    fn link(&mut self) -> Link<'_> {
        match self {
            Backend::Sqlite(c) => Backend::Sqlite(&mut **c),
            Backend::Postgres(c) => Backend::Postgres(&mut **c),
        }
    }
}

impl<T: Linked + ?Sized> Linked for &mut T {
    fn link(&mut self) -> Link<'_> {
        (**self).link()
    }
}

/// What a statement changed, the same for both engines.
#[derive(Debug, Clone, Copy)]
pub struct Done {
    rows: u64,
}

impl Done {
    pub fn rows_affected(&self) -> u64 {
        self.rows
    }
}

impl From<sqlx::sqlite::SqliteQueryResult> for Done {
    fn from(r: sqlx::sqlite::SqliteQueryResult) -> Self {
        Done {
            rows: r.rows_affected(),
        }
    }
}

impl From<sqlx::postgres::PgQueryResult> for Done {
    fn from(r: sqlx::postgres::PgQueryResult) -> Self {
        Done {
            rows: r.rows_affected(),
        }
    }
}

/// The advisory lock every PostgreSQL transaction takes: one writer at a time, as in SQLite.
const WRITER_LOCK: i64 = 0x6761_7a65; // "gaze"

/// The engine-specific words of the few statements that need them.
pub struct Dialect;

impl Dialect {
    /// Appended to the job claim's inner `SELECT`.
    pub fn skip_locked(engine: Engine) -> &'static str {
        match engine {
            Engine::Sqlite => "",
            Engine::Postgres => " FOR UPDATE SKIP LOCKED",
        }
    }
}

/// Creates a new, empty database on the PostgreSQL cluster `cluster` names (a URL of a
/// database to connect to first) and answers its URL: for the tests and benchmarks, each of
/// which wants a database of its own. Named `prefix`, the process and a unique count.
pub async fn create_database(cluster: &str, prefix: &str) -> StoreResult<String> {
    use sqlx::Connection as _;
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let name = format!("{prefix}_{}_{nanos}_{n}", std::process::id());
    let valid = |c: char| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_';
    if !name.chars().all(valid) {
        return Err(super::StoreError::Config(format!(
            "a database name of lower-case letters, digits and _: {name}"
        )));
    }
    let (base, _) = cluster
        .rsplit_once('/')
        .ok_or_else(|| super::StoreError::Config("a database URL ends in /name".into()))?;
    let mut admin = sqlx::PgConnection::connect(cluster).await?;
    sqlx::raw_sql(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
        .execute(&mut admin)
        .await?;
    Ok(format!("{base}/{name}"))
}

/// The channel a queued job is announced on (PostgreSQL's `NOTIFY`).
const JOBS_CHANNEL: &str = "gazelab_jobs";

/// What an idle worker waits on: on PostgreSQL a `LISTEN` on the job channel, so a job
/// queued by any server starts at once; SQLite has no such signal, and the worker looks
/// again after the wait.
pub struct Wakeup(Option<sqlx::postgres::PgListener>);

impl Wakeup {
    /// Waits until a job is announced, or `most` at the longest.
    pub async fn wait(&mut self, most: Duration) {
        match &mut self.0 {
            Some(listener) => {
                if let Ok(Err(err)) = tokio::time::timeout(most, listener.recv()).await {
                    // The database is away: wait out the time rather than spin.
                    tracing::warn!(%err, "the job channel failed; polling until it is back");
                    tokio::time::sleep(most).await;
                }
            }
            None => tokio::time::sleep(most).await,
        }
    }
}

impl Db {
    /// Connects to `url` (`postgres://…`), or to `gazelab.db` in `data_dir` without one.
    pub async fn connect(data_dir: &Path, url: Option<&str>) -> StoreResult<Db> {
        match url {
            Some(url) if url.starts_with("postgres://") || url.starts_with("postgresql://") => {
                let options = PgConnectOptions::from_str(url)?;
                Ok(Backend::Postgres(
                    PgPoolOptions::new()
                        // Each job worker's LISTEN keeps one connection of its own.
                        .max_connections(16)
                        .acquire_timeout(Duration::from_secs(30))
                        .connect_with(options)
                        .await?,
                ))
            }
            Some(url) if url.starts_with("sqlite:") => {
                let options = SqliteConnectOptions::from_str(url)?;
                Ok(Backend::Sqlite(sqlite_pool(options).await?))
            }
            Some(url) => Err(super::StoreError::Config(format!(
                "the database URL must start with sqlite: or postgres://, not {:?}",
                url.split(':').next().unwrap_or_default()
            ))),
            None => {
                let options = SqliteConnectOptions::from_str("sqlite://")?
                    .filename(data_dir.join("gazelab.db"));
                Ok(Backend::Sqlite(sqlite_pool(options).await?))
            }
        }
    }

    pub fn engine(&self) -> Engine {
        match self {
            Backend::Sqlite(_) => Engine::Sqlite,
            Backend::Postgres(_) => Engine::Postgres,
        }
    }

    /// The SQLite pool, where a SQLite-only feature (the backup's `VACUUM INTO`) needs it.
    pub fn sqlite(&self) -> Option<&SqlitePool> {
        match self {
            Backend::Sqlite(pool) => Some(pool),
            Backend::Postgres(_) => None,
        }
    }

    /// A transaction that may write: SQLite's deferred one (the write lock comes with the
    /// first write), PostgreSQL's with the writer lock.
    pub async fn begin(&self) -> StoreResult<Tx<'static>> {
        match self {
            Backend::Sqlite(pool) => Ok(Backend::Sqlite(pool.begin().await?)),
            Backend::Postgres(pool) => {
                let mut tx = pool.begin().await?;
                lock_writers(&mut tx).await?;
                Ok(Backend::Postgres(tx))
            }
        }
    }

    /// A transaction that holds the write lock from its start (SQLite's `BEGIN IMMEDIATE`):
    /// for a read that decides a write.
    pub async fn begin_immediate(&self) -> StoreResult<Tx<'static>> {
        match self {
            Backend::Sqlite(pool) => Ok(Backend::Sqlite(pool.begin_with("BEGIN IMMEDIATE").await?)),
            Backend::Postgres(_) => self.begin().await,
        }
    }

    pub async fn acquire(&self) -> StoreResult<Conn> {
        Ok(match self {
            Backend::Sqlite(pool) => Backend::Sqlite(pool.acquire().await?),
            Backend::Postgres(pool) => Backend::Postgres(pool.acquire().await?),
        })
    }

    /// The schema's tables (sqlx's own bookkeeping left out), by name.
    pub async fn tables(&self) -> StoreResult<Vec<String>> {
        let sql = match self.engine() {
            Engine::Sqlite => {
                "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'
                 AND name NOT LIKE '_sqlx%' ORDER BY name"
            }
            Engine::Postgres => {
                "SELECT CAST(table_name AS TEXT) FROM information_schema.tables
                 WHERE table_schema = current_schema() AND table_type = 'BASE TABLE'
                 AND table_name NOT LIKE '_sqlx%' ORDER BY table_name"
            }
        };
        Ok(crate::on_db!(self, |e| sqlx::query_scalar(sql)
            .fetch_all(e)
            .await)?)
    }

    /// A worker's [`Wakeup`]; without a listener (SQLite, or one that cannot listen) it
    /// waits out the time.
    pub async fn wakeup(&self) -> Wakeup {
        let Backend::Postgres(pool) = self else {
            return Wakeup(None);
        };
        match sqlx::postgres::PgListener::connect_with(pool).await {
            Ok(mut listener) => match listener.listen(JOBS_CHANNEL).await {
                Ok(()) => Wakeup(Some(listener)),
                Err(err) => {
                    tracing::warn!(%err, "cannot listen for jobs; polling instead");
                    Wakeup(None)
                }
            },
            Err(err) => {
                tracing::warn!(%err, "cannot listen for jobs; polling instead");
                Wakeup(None)
            }
        }
    }

    /// Announces a queued job to the idle workers (PostgreSQL; nothing on SQLite).
    pub async fn announce_job(&self) -> StoreResult<()> {
        if let Backend::Postgres(pool) = self {
            sqlx::query("SELECT pg_notify($1, '')")
                .bind(JOBS_CHANNEL)
                .execute(pool)
                .await?;
        }
        Ok(())
    }

    /// Milliseconds since the Unix epoch by the database's clock, the one every lease is
    /// counted on: workers on machines whose clocks disagree still agree on when a lease
    /// runs out. SQLite's clock is this machine's (every process using it runs here).
    pub async fn clock_ms(&self) -> StoreResult<i64> {
        match self {
            Backend::Sqlite(_) => Ok(super::now_ms()),
            Backend::Postgres(pool) => Ok(sqlx::query_scalar(
                "SELECT CAST(EXTRACT(EPOCH FROM clock_timestamp()) * 1000 AS BIGINT)",
            )
            .fetch_one(pool)
            .await?),
        }
    }

    /// Checks that the database answers a query.
    pub async fn ping(&self) -> StoreResult<()> {
        crate::on_db!(self, |e| sqlx::query("SELECT 1")
            .execute(e)
            .await
            .map(Done::from))?;
        Ok(())
    }

    pub async fn close(&self) {
        match self {
            Backend::Sqlite(pool) => pool.close().await,
            Backend::Postgres(pool) => pool.close().await,
        }
    }
}

/// How long a writer waits for the writer lock before it is told the database is busy
/// (`StoreError::Busy`, a 503 with `Retry-After`): SQLite's busy timeout, the same here.
const WRITER_WAIT: &str = "10s";

async fn lock_writers(tx: &mut Transaction<'_, Postgres>) -> StoreResult<()> {
    // Without a timeout a writer behind a long import would wait for as long as it runs.
    sqlx::query(sqlx::AssertSqlSafe(format!(
        "SET LOCAL lock_timeout = '{WRITER_WAIT}'"
    )))
    .execute(&mut **tx)
    .await?;
    sqlx::query("SELECT pg_advisory_xact_lock($1)")
        .bind(WRITER_LOCK)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

async fn sqlite_pool(options: SqliteConnectOptions) -> StoreResult<SqlitePool> {
    let options = options
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Normal)
        .foreign_keys(true)
        // Workers and the server share the file; a writer waits rather than failing.
        .busy_timeout(Duration::from_secs(10));
    Ok(SqlitePoolOptions::new()
        .max_connections(8)
        .connect_with(options)
        .await?)
}

impl Tx<'_> {
    pub async fn commit(self) -> StoreResult<()> {
        match self {
            Backend::Sqlite(tx) => tx.commit().await?,
            Backend::Postgres(tx) => tx.commit().await?,
        }
        Ok(())
    }

    pub async fn rollback(self) -> StoreResult<()> {
        match self {
            Backend::Sqlite(tx) => tx.rollback().await?,
            Backend::Postgres(tx) => tx.rollback().await?,
        }
        Ok(())
    }
}

impl Link<'_> {
    /// A transaction on this connection, with the writer lock on PostgreSQL.
    pub async fn begin(&mut self) -> StoreResult<Tx<'_>> {
        use sqlx::Connection as _;
        match self {
            Backend::Sqlite(c) => Ok(Backend::Sqlite(c.begin().await?)),
            Backend::Postgres(c) => {
                let mut tx = c.begin().await?;
                lock_writers(&mut tx).await?;
                Ok(Backend::Postgres(tx))
            }
        }
    }
}
