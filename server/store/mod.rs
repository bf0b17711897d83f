//! Database access (SQLite through sqlx) and content-addressed file storage. Queries live
//! beside the aggregate they serve, one file each.

pub mod annotations;
pub mod assignments;
pub mod blobs;
pub mod datasets;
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
pub mod users;
pub mod videos;

use std::path::Path;
use std::str::FromStr;
use std::time::Duration;

use sqlx::SqlitePool;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};

pub use blobs::Blobs;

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
    #[error("database error: {0}")]
    Db(sqlx::Error),
    #[error("migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("file storage: {0}")]
    Io(#[from] std::io::Error),
}

impl From<sqlx::Error> for StoreError {
    fn from(err: sqlx::Error) -> Self {
        match &err {
            sqlx::Error::RowNotFound => StoreError::NotFound,
            sqlx::Error::Database(db)
                if db.is_unique_violation() || db.is_foreign_key_violation() =>
            {
                StoreError::Conflict(conflict_message(db.message()))
            }
            _ => StoreError::Db(err),
        }
    }
}

/// Says which rule a write broke, in the service's words. SQLite names the columns, not the
/// constraint, in its message ("UNIQUE constraint failed: users.email"); that text names
/// the schema's internals, so it goes to the log, never to the client.
fn conflict_message(sqlite_message: &str) -> String {
    let known = [
        (
            "participants.code",
            "a participant with this code already exists in the study",
        ),
        (
            "datasets.study_id, datasets.name",
            "a dataset with this name already exists in the study",
        ),
        (
            "users.email",
            "an account with this e-mail address already exists",
        ),
        (
            "recordings.study_id, recordings.blob_sha256, recordings.block_index",
            "this file was already imported into the study",
        ),
        (
            "questionnaires.slug",
            "another questionnaire has this public link",
        ),
        (
            "models.job_id, models.run",
            "this run's model is registered already",
        ),
        // Rows that others point to, such as a video a questionnaire shows.
        (
            "FOREIGN KEY constraint failed",
            "it is still in use (a questionnaire shows this video, for example)",
        ),
    ];
    known
        .iter()
        .find(|(columns, _)| sqlite_message.contains(columns))
        .map_or_else(
            || {
                tracing::warn!(
                    sqlite_message,
                    "a write broke a rule with no message of its own"
                );
                "it conflicts with something stored already; reload and try again".to_owned()
            },
            |(_, msg)| (*msg).to_owned(),
        )
}

pub type StoreResult<T> = Result<T, StoreError>;

/// The database and the file store of one data folder.
#[derive(Clone, Debug)]
pub struct Store {
    pub db: SqlitePool,
    pub blobs: Blobs,
}

impl Store {
    /// Opens (creating if needed) the data folder: `gazelab.db` and `blobs/`, then brings
    /// the schema up to date.
    pub async fn open(data_dir: &Path) -> StoreResult<Store> {
        std::fs::create_dir_all(data_dir)?;
        let db = connect(&data_dir.join("gazelab.db")).await?;
        migrations::run(&db).await?;
        let blobs = Blobs::open(data_dir.join("blobs"))?;
        let store = Store { db, blobs };
        store.sweep_leftovers().await?;
        Ok(store)
    }
}

async fn connect(path: &Path) -> StoreResult<SqlitePool> {
    let options = SqliteConnectOptions::from_str("sqlite://")?
        .filename(path)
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

/// Deletes one row by id with `sql` (`DELETE FROM … WHERE id = ?`), then the files that
/// no row refers to any more: deleting a video, participant or recording frees its files.
pub(crate) async fn delete_collecting<'q, Id>(
    store: &Store,
    sql: &'static str,
    id: Id,
) -> StoreResult<()>
where
    Id: 'q + Send + sqlx::Encode<'q, sqlx::Sqlite> + sqlx::Type<sqlx::Sqlite>,
{
    let mut conn = store.db.acquire().await?;
    let done = sqlx::query(sql).bind(id).execute(&mut *conn).await?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound);
    }
    store.blobs.collect_garbage(&mut conn).await?;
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
