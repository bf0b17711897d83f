//! Moving a lab's SQLite database into PostgreSQL (`gazelab migrate-data`): every row of
//! every table, in one PostgreSQL transaction, verified by row counts. The uploaded files
//! stay in the data folder; their SHA-256 sums are checked against their names.

use std::collections::{BTreeMap, BTreeSet};

use sqlx::{PgPool, Postgres, QueryBuilder, Row, SqlitePool};

use super::{Backend, Store, StoreError, StoreResult};

/// PostgreSQL allows 65,535 bound values in one statement.
const MAX_BINDS: usize = 60_000;

/// One value read from SQLite, typed as the PostgreSQL column it goes to.
enum Value {
    Int(Option<i64>),
    Double(Option<f64>),
    Real(Option<f32>),
    Text(Option<String>),
    Json(Option<serde_json::Value>),
    Bool(Option<bool>),
}

/// The rows each table holds after the move, in the order they were copied.
pub type Counts = Vec<(String, i64)>;

/// What a move did.
#[derive(Debug)]
pub struct Moved {
    pub counts: Counts,
    /// Stored files checked (they stay in the data folder).
    pub files: usize,
}

/// Moves the SQLite database of `data_dir` into the PostgreSQL database at `url` (empty; its
/// schema is made): first every stored file is checked against its SHA-256, then every row
/// is copied in one transaction. The folder's `gazelab.db` is left as it was, so a move
/// that fails (or a lab that changes its mind) keeps working on SQLite.
pub async fn move_to_postgres(
    data_dir: &std::path::Path,
    url: &str,
    bucket: Option<&str>,
) -> StoreResult<Moved> {
    if !data_dir.join("gazelab.db").exists() {
        return Err(StoreError::Config(format!(
            "{} holds no gazelab.db to move",
            data_dir.display()
        )));
    }
    let from = Store::open_unswept(data_dir, None, None).await?;
    let to = Store::open_unswept(data_dir, Some(url), bucket).await?;
    let (Some(sqlite), Backend::Postgres(pg)) = (from.db.sqlite(), &to.db) else {
        return Err(StoreError::Config(
            "--to must name a PostgreSQL database (postgres://…)".to_owned(),
        ));
    };
    let shas: Vec<String> = sqlx::query_scalar("SELECT sha256 FROM blobs ORDER BY sha256")
        .fetch_all(sqlite)
        .await?;
    for sha in &shas {
        if !from.blobs.is_intact(sha).await? {
            return Err(StoreError::Config(format!(
                "the stored file {sha} is missing or damaged; nothing was moved"
            )));
        }
    }
    // The files go first: a database whose rows name files its bucket lacks is never made.
    if let Some(bucket) = to.blobs.bucket() {
        for sha in &shas {
            if !bucket.exists(sha).await? {
                bucket.upload(&from.blobs.path_of(sha)?, sha).await?;
            }
            if !bucket.is_intact(sha).await? {
                return Err(StoreError::Config(format!(
                    "the stored file {sha} did not arrive whole in {}; no row was moved",
                    bucket.url()
                )));
            }
        }
    }
    let counts = copy_all(sqlite, pg).await?;
    std::fs::write(
        data_dir.join(super::MOVED),
        format!(
            "This folder's database was moved to PostgreSQL by gazelab migrate-data at {} (Unix time).\n\
             gazelab.db is the copy it was moved from; run gazelab with --database-url.\n",
            super::now()
        ),
    )?;
    Ok(Moved {
        counts,
        files: shas.len(),
    })
}

/// Copies every row of `from` into `to`, whose schema is current and whose tables are
/// empty; nothing is written unless all of it is, and the counts of both agree.
pub async fn copy_all(from: &SqlitePool, to: &PgPool) -> StoreResult<Counts> {
    let order = tables_in_reference_order(to).await?;
    // One read transaction on SQLite: every table is copied from the same moment, even if
    // something still writes (its servers should be stopped first).
    let mut snapshot = from.begin().await?;
    let mut tx = to.begin().await?;
    let mut counts = Vec::new();
    for table in &order {
        let already: i64 =
            sqlx::query_scalar(sqlx::AssertSqlSafe(format!("SELECT count(*) FROM {table}")))
                .fetch_one(&mut *tx)
                .await?;
        if already > 0 {
            return Err(StoreError::Config(format!(
                "the PostgreSQL database already holds rows ({table}); move into an empty one"
            )));
        }
        let columns: Vec<(String, String)> = sqlx::query_as(
            "SELECT CAST(column_name AS TEXT), CAST(data_type AS TEXT) FROM information_schema.columns
             WHERE table_schema = current_schema() AND table_name = $1 ORDER BY ordinal_position",
        )
        .bind(table)
        .fetch_all(&mut *tx)
        .await?;
        let names: Vec<&str> = columns.iter().map(|(n, _)| n.as_str()).collect();
        let list = names.join(", ");
        // In id order, so that a row pointing to an earlier one of its table (a copied
        // annotation) comes after it; streamed, so a table of millions of gaze frames never
        // sits in memory whole.
        let order = if names.contains(&"id") {
            " ORDER BY id"
        } else {
            ""
        };
        let select = format!("SELECT {list} FROM {table}{order}");
        let mut rows = sqlx::query(sqlx::AssertSqlSafe(select)).fetch(&mut *snapshot);
        let per_statement = (MAX_BINDS / columns.len().max(1)).max(1);
        let mut batch = Vec::with_capacity(per_statement.min(10_000));
        while let Some(row) = futures_util::TryStreamExt::try_next(&mut rows).await? {
            let values = columns
                .iter()
                .enumerate()
                .map(|(i, (_, kind))| read(&row, i, kind))
                .collect::<StoreResult<Vec<_>>>()?;
            batch.push(values);
            if batch.len() == per_statement {
                insert(&mut tx, table, &list, std::mem::take(&mut batch)).await?;
            }
        }
        if !batch.is_empty() {
            insert(&mut tx, table, &list, batch).await?;
        }
        if names.contains(&"id") && identity(&mut tx, table).await? {
            // The next row made on PostgreSQL continues after the copied ids.
            sqlx::query(sqlx::AssertSqlSafe(format!(
                "SELECT setval(pg_get_serial_sequence('{table}', 'id'), COALESCE(max(id), 0) + 1, false) FROM {table}"
            )))
            .execute(&mut *tx)
            .await?;
        }
        let source: i64 =
            sqlx::query_scalar(sqlx::AssertSqlSafe(format!("SELECT count(*) FROM {table}")))
                .fetch_one(from)
                .await?;
        let copied: i64 =
            sqlx::query_scalar(sqlx::AssertSqlSafe(format!("SELECT count(*) FROM {table}")))
                .fetch_one(&mut *tx)
                .await?;
        if source != copied {
            return Err(StoreError::Stale(format!(
                "{table}: {source} rows in SQLite but {copied} copied; nothing was moved"
            )));
        }
        counts.push((table.clone(), copied));
    }
    tx.commit().await?;
    Ok(counts)
}

async fn insert(
    tx: &mut sqlx::Transaction<'_, Postgres>,
    table: &str,
    list: &str,
    rows: Vec<Vec<Value>>,
) -> StoreResult<()> {
    let mut insert: QueryBuilder<Postgres> =
        QueryBuilder::new(format!("INSERT INTO {table} ({list}) "));
    insert.push_values(rows, |mut b, row| {
        for value in row {
            match value {
                Value::Int(v) => b.push_bind(v),
                Value::Double(v) => b.push_bind(v),
                Value::Real(v) => b.push_bind(v),
                Value::Text(v) => b.push_bind(v),
                Value::Json(v) => b.push_bind(v.map(sqlx::types::Json)),
                Value::Bool(v) => b.push_bind(v),
            };
        }
    });
    insert.build().execute(&mut **tx).await?;
    Ok(())
}

/// Whether `table.id` is an identity column (its sequence continues after a copy).
async fn identity(tx: &mut sqlx::Transaction<'_, Postgres>, table: &str) -> StoreResult<bool> {
    Ok(sqlx::query_scalar(
        "SELECT is_identity = 'YES' FROM information_schema.columns
         WHERE table_schema = current_schema() AND table_name = $1 AND column_name = 'id'",
    )
    .bind(table)
    .fetch_optional(&mut **tx)
    .await?
    .unwrap_or(false))
}

fn read(row: &sqlx::sqlite::SqliteRow, i: usize, kind: &str) -> StoreResult<Value> {
    Ok(match kind {
        "bigint" => Value::Int(row.try_get(i)?),
        "double precision" => Value::Double(row.try_get(i)?),
        "real" => Value::Real(row.try_get(i)?),
        "boolean" => Value::Bool(row.try_get(i)?),
        "jsonb" => {
            let text: Option<String> = row.try_get(i)?;
            Value::Json(
                text.map(|t| serde_json::from_str(&t))
                    .transpose()
                    .map_err(|e| sqlx::Error::Decode(Box::new(e)))?,
            )
        }
        "text" => Value::Text(row.try_get(i)?),
        other => {
            return Err(StoreError::Config(format!(
                "a column of type {other} has no copy rule"
            )));
        }
    })
}

/// The schema's tables, each after every table its foreign keys point to (a table's keys
/// to itself aside: its rows go in id order).
async fn tables_in_reference_order(db: &PgPool) -> StoreResult<Vec<String>> {
    let tables: Vec<String> = sqlx::query_scalar(
        "SELECT CAST(tablename AS TEXT) FROM pg_tables
         WHERE schemaname = current_schema() AND tablename NOT LIKE '_sqlx%' ORDER BY tablename",
    )
    .fetch_all(db)
    .await?;
    let edges: Vec<(String, String)> = sqlx::query_as(
        "SELECT CAST(t.relname AS TEXT), CAST(f.relname AS TEXT) FROM pg_constraint c
         JOIN pg_class t ON t.oid = c.conrelid JOIN pg_class f ON f.oid = c.confrelid
         WHERE c.contype = 'f'",
    )
    .fetch_all(db)
    .await?;
    let mut needs: BTreeMap<&str, BTreeSet<&str>> = tables
        .iter()
        .map(|t| (t.as_str(), BTreeSet::new()))
        .collect();
    for (table, target) in &edges {
        if table != target
            && let Some(n) = needs.get_mut(table.as_str())
        {
            n.insert(target.as_str());
        }
    }
    let mut order: Vec<String> = Vec::new();
    while order.len() < tables.len() {
        let ready: Vec<&str> = needs
            .iter()
            .filter(|(t, n)| {
                !order.iter().any(|o| o == *t) && n.iter().all(|d| order.iter().any(|o| o == d))
            })
            .map(|(t, _)| *t)
            .collect();
        if ready.is_empty() {
            return Err(StoreError::Config(
                "the schema's foreign keys form a cycle".to_owned(),
            ));
        }
        order.extend(ready.into_iter().map(str::to_owned));
    }
    Ok(order)
}
