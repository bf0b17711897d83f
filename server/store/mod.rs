//! Database access (SQLite or PostgreSQL through sqlx, [`db`]) and content-addressed file
//! storage. Queries live beside the aggregate they serve, one file each.

pub mod annotations;
pub mod assignments;
pub mod attempts;
pub mod blobs;
pub mod bucket;
pub mod datasets;
pub mod db;
pub mod jobs;
pub mod labels;
pub mod members;
pub mod migrations;
pub mod models;
pub mod participants;
pub mod questionnaires;
pub mod recordings;
pub mod scenes;
pub mod sessions;
pub mod studies;
pub mod tokens;
pub mod transfer;
pub mod users;
pub mod videos;

use std::path::Path;

pub use blobs::Blobs;
pub use db::{Backend, Conn, Db, Dialect, Done, Engine, Link, Linked, Tx};

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("not found")]
    NotFound,
    /// A uniqueness or reference rule of the schema refused the write; the message names
    /// the clash in a user's words.
    #[error("{0}")]
    Conflict(String),
    /// A write based on a state that has moved on since (a stale version, a step already
    /// submitted); the message says what to do.
    #[error("{0}")]
    Stale(String),
    /// The database is busy with another writer past the time a request waits (SQLite's
    /// lock, PostgreSQL's writer lock, every connection in use): try again shortly.
    #[error("the database is busy with other work; try again in a moment")]
    Busy,
    #[error("database error: {0}")]
    Db(sqlx::Error),
    #[error("migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("file storage: {0}")]
    Io(#[from] std::io::Error),
    /// The settings name no database gazelab can open.
    #[error("{0}")]
    Config(String),
}

impl From<sqlx::Error> for StoreError {
    fn from(err: sqlx::Error) -> Self {
        match &err {
            sqlx::Error::RowNotFound => StoreError::NotFound,
            sqlx::Error::Database(db) if db.is_foreign_key_violation() => {
                StoreError::Conflict(IN_USE.to_owned())
            }
            // PostgreSQL names the constraint; SQLite only says which columns clashed.
            sqlx::Error::Database(db) if db.is_unique_violation() => {
                StoreError::Conflict(conflict_message(db.constraint().unwrap_or(db.message())))
            }
            sqlx::Error::Database(db) if is_busy(db.as_ref()) => StoreError::Busy,
            sqlx::Error::PoolTimedOut => StoreError::Busy,
            _ => StoreError::Db(err),
        }
    }
}

/// Whether a database error says another writer held the lock too long: SQLite's
/// `SQLITE_BUSY` and `SQLITE_LOCKED` (with their extended codes, whose low byte they are),
/// PostgreSQL's `lock_not_available` (the writer lock's `lock_timeout`). Each engine's codes
/// are read as its own: PostgreSQL's numeric SQLSTATEs (22021, bad text) are no SQLite codes.
fn is_busy(err: &dyn sqlx::error::DatabaseError) -> bool {
    let code = err.code();
    if err
        .try_downcast_ref::<sqlx::sqlite::SqliteError>()
        .is_some()
    {
        code.and_then(|c| c.parse::<u32>().ok())
            .is_some_and(|c| matches!(c & 0xff, 5 | 6))
    } else {
        code.as_deref() == Some("55P03")
    }
}

/// A row others point to, such as a video a questionnaire shows, cannot go.
const IN_USE: &str = "it is still in use (a questionnaire shows this video, for example)";

/// Says which uniqueness rule a write broke, in the service's words. SQLite names the
/// columns in its message ("UNIQUE constraint failed: users.email"), PostgreSQL the
/// constraint (`users_email_unique`); either names the schema's internals, so it goes to
/// the log, never to the client.
fn conflict_message(message: &str) -> String {
    let known = [
        (
            ["participants.code", "participants_code_unique"],
            "a participant with this code already exists in the study",
        ),
        (
            ["datasets.study_id, datasets.name", "datasets_name_unique"],
            "a dataset with this name already exists in the study",
        ),
        (
            ["users.email", "users_email_unique"],
            "an account with this e-mail address already exists",
        ),
        (
            [
                "recordings.study_id, recordings.blob_sha256, recordings.block_index",
                "recordings_file_block_unique",
            ],
            "this file was already imported into the study",
        ),
        (
            [
                "recordings.study_id, recordings.content_sha256, recordings.block_index",
                "recordings_content_block",
            ],
            "this recording was already imported into the study (from a file with the same samples and events)",
        ),
        (
            ["questionnaires.slug", "questionnaires_slug_unique"],
            "another questionnaire has this public link",
        ),
        (
            ["models.job_id, models.run", "models_run_unique"],
            "this run's model is registered already",
        ),
    ];
    known
        .iter()
        .find(|(names, _)| names.iter().any(|n| message.contains(n)))
        .map_or_else(
            || {
                tracing::warn!(message, "a write broke a rule with no message of its own");
                "it conflicts with something stored already; reload and try again".to_owned()
            },
            |(_, msg)| (*msg).to_owned(),
        )
}

pub type StoreResult<T> = Result<T, StoreError>;

/// The database and the file store of one data folder.
#[derive(Clone, Debug)]
pub struct Store {
    pub db: Db,
    pub blobs: Blobs,
}

impl Store {
    /// Opens (creating if needed) the data folder: `gazelab.db` and `blobs/`, then brings
    /// the schema up to date.
    pub async fn open(data_dir: &Path) -> StoreResult<Store> {
        Store::open_with(data_dir, None).await
    }

    /// Opens the data folder with the database at `database_url` (`postgres://…`), or its
    /// own `gazelab.db` without one.
    pub async fn open_with(data_dir: &Path, database_url: Option<&str>) -> StoreResult<Store> {
        Store::open_at(data_dir, database_url, None).await
    }

    /// [`Store::open_with`], with the stored files in the bucket `object_store` names
    /// (`s3://bucket/prefix`) instead of the folder's `blobs/`.
    pub async fn open_at(
        data_dir: &Path,
        database_url: Option<&str>,
        object_store: Option<&str>,
    ) -> StoreResult<Store> {
        let store = Store::open_unswept(data_dir, database_url, object_store).await?;
        store.sweep_leftovers().await?;
        questionnaires::sweep_unfinished_imports(&store.db).await?;
        Ok(store)
    }

    /// Opens without the start-up sweep of leftover files, for a move between databases
    /// (the target knows none of the folder's files yet).
    pub(crate) async fn open_unswept(
        data_dir: &Path,
        database_url: Option<&str>,
        object_store: Option<&str>,
    ) -> StoreResult<Store> {
        let bucket = object_store
            .map(bucket::Bucket::open)
            .transpose()
            .map_err(StoreError::Config)?;
        if database_url.is_none() && data_dir.join(MOVED).exists() {
            return Err(StoreError::Config(format!(
                "the database of {} was moved to PostgreSQL (gazelab migrate-data); run with \
                 --database-url (GAZELAB_DATABASE_URL) naming it",
                data_dir.display()
            )));
        }
        std::fs::create_dir_all(data_dir)?;
        let db = Db::connect(data_dir, database_url).await?;
        migrations::run(&db).await?;
        let blobs = Blobs::open_in(data_dir.join("blobs"), bucket)?;
        Ok(Store { db, blobs })
    }
}

/// Left in a data folder whose SQLite database was moved to PostgreSQL: the folder's
/// `gazelab.db` stays as it was, and opening it again without the database's URL is refused,
/// so that nothing runs on (or sweeps files by) the stale copy.
pub const MOVED: &str = "MOVED-TO-POSTGRESQL";

/// What deleting a row would take with it: counted nouns, none when nothing depends on it.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
pub struct Dependents(pub Vec<(String, i64)>);

impl Dependents {
    /// The counts that are not zero, each as `(n, singular, plural)`.
    fn of(counts: &[(i64, &str, &str)]) -> Dependents {
        Dependents(
            counts
                .iter()
                .filter(|(n, _, _)| *n > 0)
                .map(|(n, one, many)| (if *n == 1 { *one } else { *many }.to_owned(), *n))
                .collect(),
        )
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl std::fmt::Display for Dependents {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parts: Vec<String> = self
            .0
            .iter()
            .map(|(what, n)| format!("{n} {what}"))
            .collect();
        f.write_str(&parts.join(", "))
    }
}

/// Deletes one row by id with `sql` (`DELETE FROM … WHERE id = $1`), then the files that
/// no row refers to any more: deleting a video, participant or recording frees its files.
pub(crate) async fn delete_collecting(
    store: &Store,
    sql: &'static str,
    id: i64,
) -> StoreResult<()> {
    let mut conn = store.db.acquire().await?;
    let done = crate::on_tx!(conn, |e| sqlx::query(sql)
        .bind(id)
        .execute(e)
        .await
        .map(Done::from))?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound);
    }
    store.blobs.collect_garbage(&mut conn.link()).await?;
    Ok(())
}

/// Milliseconds since the Unix epoch, for the few columns that need them (`*_ms`).
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// Seconds since the Unix epoch, the schema's time unit.
pub fn now() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64)
}

/// The database a library test keeps its rows in: a new PostgreSQL database of its own on
/// the cluster `GAZELAB_TEST_POSTGRES` names (the test script's PostgreSQL pass), or `None`,
/// SQLite in the test's folder. Open it with [`Store::open_with`].
#[cfg(test)]
pub(crate) async fn test_database() -> Option<String> {
    let cluster = std::env::var("GAZELAB_TEST_POSTGRES").ok()?;
    Some(
        db::create_database(&cluster, "unit")
            .await
            .expect("a test database is created on the test cluster"),
    )
}

#[cfg(test)]
mod tests {
    use super::conflict_message;

    #[test]
    fn conflicts_are_said_in_the_services_words_without_the_schemas() {
        assert_eq!(
            conflict_message("UNIQUE constraint failed: users.email"),
            "an account with this e-mail address already exists"
        );
        assert_eq!(
            conflict_message(
                "UNIQUE constraint failed: recordings.study_id, recordings.blob_sha256, recordings.block_index"
            ),
            "this file was already imported into the study"
        );
        let unknown = conflict_message(
            "UNIQUE constraint failed: invitations.questionnaire_id, invitations.code_hash",
        );
        assert!(
            !unknown.contains("invitations") && !unknown.contains("UNIQUE"),
            "{unknown}"
        );
    }
}
