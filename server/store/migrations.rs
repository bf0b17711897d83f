//! Bringing a database's schema up to date with `migrations/` (SQLite) or
//! `migrations/postgres/` (PostgreSQL).
//!
//! A landed migration is never edited (`migrations/README.md`; a test compares every
//! migration with `migrations/CHECKSUMS`). One was, before that rule held: the text of
//! `0003_questionnaires.sql` changed four times after its first version, so sqlx refuses a
//! database migrated with an earlier text (its checksum no longer matches). Such a database
//! is repaired first: the later texts' columns and tables are added, and the recorded
//! checksum becomes the landed one, so that sqlx then applies what follows as usual.

use sqlx::migrate::Migrator;
use sqlx::{Sqlite, SqlitePool, Transaction};

use super::{Backend, Db, StoreResult};

pub static MIGRATOR: Migrator = sqlx::migrate!("./migrations");

/// PostgreSQL's schema: the tables, columns and constraints SQLite's migrations end with,
/// in PostgreSQL's types (a test compares the two). It starts at the schema of 0017; each
/// later change lands in both folders.
pub static POSTGRES: Migrator = sqlx::migrate!("./migrations/postgres");

/// SHA-384 of each earlier text of `0003_questionnaires.sql`, oldest first (from the
/// project's history; the first is kept in `fixtures/migrations/` for the upgrade test).
const EARLIER_0003: [&str; 4] = [
    "25e6940b89062d331bd7d89e7f7384a3686374b1e478ae67ac1c67f6b76a4381e8e3718ca323f5bdf08e43c72f2e55ec",
    "6ff71f0be40123e6e5ea6d3266de3e37ae3f10c5c0f214017a4e1c9862e16726d6440cf4ba89857c4564069faa58d7ab",
    "14bf79bb585273486f007f7e1e9109dc96be7402f54ef0efb05cf15709dab0c61e643e6b2656e1a12eed0fa5556db7ef",
    "ca06e4418f5b3246d097f0e67828af55befea1f3fb691737ae9990a5b0f6297ad0f3a6a64d45c05b6868bdeb1be24d68",
];

/// Repairs what needs it, then applies every migration not yet applied.
pub async fn run(db: &Db) -> StoreResult<()> {
    match db {
        Backend::Sqlite(pool) => {
            repair_0003(pool).await?;
            MIGRATOR.run(pool).await?;
        }
        Backend::Postgres(pool) => POSTGRES.run(pool).await?,
    }
    Ok(())
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

async fn repair_0003(db: &SqlitePool) -> StoreResult<()> {
    let migrated: bool = sqlx::query_scalar(
        "SELECT EXISTS (SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = '_sqlx_migrations')",
    )
    .fetch_one(db)
    .await?;
    if !migrated {
        return Ok(());
    }
    let recorded: Option<Vec<u8>> =
        sqlx::query_scalar("SELECT checksum FROM _sqlx_migrations WHERE version = 3")
            .fetch_optional(db)
            .await?;
    let Some(recorded) = recorded else {
        return Ok(());
    };
    if !EARLIER_0003.contains(&hex(&recorded).as_str()) {
        return Ok(());
    }
    let landed = MIGRATOR
        .iter()
        .find(|m| m.version == 3)
        .expect("migration 3 exists");
    let mut tx = db.begin().await?;
    // Each step checks first, so every earlier text (each had more of these) ends the same.
    add_column(&mut tx, "questionnaires", "attention_text", "TEXT").await?;
    add_column(
        &mut tx,
        "questionnaires",
        "attention_answer",
        "INTEGER CHECK (attention_answer BETWEEN 1 AND 5)",
    )
    .await?;
    if has_column(&mut tx, "responses", "stage_since").await? {
        // The first texts kept whole seconds; the landed one milliseconds.
        sqlx::query("ALTER TABLE responses RENAME COLUMN stage_since TO stage_since_ms")
            .execute(&mut *tx)
            .await?;
        sqlx::query("UPDATE responses SET stage_since_ms = stage_since_ms * 1000")
            .execute(&mut *tx)
            .await?;
    }
    add_column(&mut tx, "responses", "invitation_hash", "TEXT").await?;
    add_column(&mut tx, "responses", "attention_ok", "INTEGER").await?;
    sqlx::raw_sql(
        "CREATE TABLE IF NOT EXISTS questionnaire_questions (
            id               INTEGER PRIMARY KEY,
            questionnaire_id INTEGER NOT NULL REFERENCES questionnaires (id) ON DELETE CASCADE,
            position         INTEGER NOT NULL,
            kind             TEXT    NOT NULL CHECK (kind IN ('choice', 'number', 'text')),
            label            TEXT    NOT NULL,
            options          TEXT    NOT NULL DEFAULT '',
            CONSTRAINT questions_position_unique UNIQUE (questionnaire_id, position)
        );
        CREATE TABLE IF NOT EXISTS invitations (
            questionnaire_id INTEGER NOT NULL REFERENCES questionnaires (id) ON DELETE CASCADE,
            code_hash        TEXT    NOT NULL,
            created_at       INTEGER NOT NULL,
            used_at          INTEGER,
            response_id      INTEGER REFERENCES responses (id) ON DELETE SET NULL,
            PRIMARY KEY (questionnaire_id, code_hash)
        ) WITHOUT ROWID;
        CREATE TABLE IF NOT EXISTS question_answers (
            response_id INTEGER NOT NULL REFERENCES responses (id) ON DELETE CASCADE,
            question_id INTEGER NOT NULL REFERENCES questionnaire_questions (id) ON DELETE CASCADE,
            value       TEXT    NOT NULL,
            PRIMARY KEY (response_id, question_id)
        ) WITHOUT ROWID;",
    )
    .execute(&mut *tx)
    .await?;
    sqlx::query("UPDATE _sqlx_migrations SET checksum = ? WHERE version = 3")
        .bind(landed.checksum.as_ref())
        .execute(&mut *tx)
        .await?;
    tx.commit().await?;
    tracing::info!("repaired a database migrated with an earlier text of migration 0003");
    Ok(())
}

async fn has_column(
    tx: &mut Transaction<'_, Sqlite>,
    table: &str,
    column: &str,
) -> StoreResult<bool> {
    Ok(
        sqlx::query_scalar("SELECT EXISTS (SELECT 1 FROM pragma_table_info(?) WHERE name = ?)")
            .bind(table)
            .bind(column)
            .fetch_one(&mut **tx)
            .await?,
    )
}

async fn add_column(
    tx: &mut Transaction<'_, Sqlite>,
    table: &'static str,
    column: &'static str,
    definition: &'static str,
) -> StoreResult<()> {
    if !has_column(tx, table, column).await? {
        sqlx::query(sqlx::AssertSqlSafe(format!(
            "ALTER TABLE {table} ADD COLUMN {column} {definition}"
        )))
        .execute(&mut **tx)
        .await?;
    }
    Ok(())
}
