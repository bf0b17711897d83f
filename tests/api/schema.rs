//! Both engines' schemas describe the same tables: SQLite's after its migrations, and
//! PostgreSQL's `migrations/postgres/`. Runs where the suite has a PostgreSQL cluster
//! (`GAZELAB_TEST_POSTGRES`, as `scripts/test.sh` gives its second run).

use std::collections::BTreeMap;

use gazelab::store::{Backend, Store};
use sqlx::{PgPool, SqlitePool};

use crate::helpers::test_database;

/// A table as both engines can tell it: columns (name, kind, NOT NULL, in the primary key),
/// unique column sets (partial ones marked), plain indexes, foreign keys with their
/// delete rule, and how many CHECKs it has.
#[derive(Debug, PartialEq, Eq, Default)]
struct Table {
    columns: Vec<(String, &'static str, bool, bool)>,
    unique: Vec<String>,
    indexes: Vec<String>,
    foreign: Vec<String>,
    checks: usize,
}

/// The few words the engines spell differently, named: BOOLEAN is SQLite's 0/1 INTEGER,
/// JSONB its JSON TEXT, DOUBLE PRECISION and REAL its REAL.
fn kind(declared: &str) -> &'static str {
    match declared.to_ascii_lowercase().as_str() {
        "integer" | "bigint" | "boolean" => "integer",
        "real" | "double precision" => "real",
        "text" | "jsonb" => "text",
        "blob" | "bytea" => "blob",
        other => panic!("a column type the comparison does not know: {other}"),
    }
}

async fn sqlite_schema(db: &SqlitePool) -> BTreeMap<String, Table> {
    let tables: Vec<(String, String)> = sqlx::query_as(
        "SELECT name, sql FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' AND name NOT LIKE '_sqlx%'",
    )
    .fetch_all(db)
    .await
    .unwrap();
    let mut out = BTreeMap::new();
    for (name, sql) in tables {
        let mut t = Table::default();
        let cols: Vec<(String, String, bool, i64)> = sqlx::query_as(
            "SELECT name, type, \"notnull\", pk FROM pragma_table_info($1) ORDER BY cid",
        )
        .bind(&name)
        .fetch_all(db)
        .await
        .unwrap();
        // A single INTEGER PRIMARY KEY is the rowid, NOT NULL without saying so.
        let pk_count = cols.iter().filter(|c| c.3 > 0).count();
        t.columns = cols
            .into_iter()
            .map(|(c, ty, notnull, pk)| (c, kind(&ty), notnull || pk > 0, pk > 0))
            .collect();
        if pk_count > 1 {
            let mut pk: Vec<_> = t
                .columns
                .iter()
                .filter(|c| c.3)
                .map(|c| c.0.clone())
                .collect();
            pk.sort();
            t.unique.push(format!("pk:{}", pk.join(",")));
        } else if let Some(c) = t.columns.iter().find(|c| c.3) {
            t.unique.push(format!("pk:{}", c.0));
        }
        let indexes: Vec<(String, bool, String, bool)> =
            sqlx::query_as("SELECT name, \"unique\", origin, partial FROM pragma_index_list($1)")
                .bind(&name)
                .fetch_all(db)
                .await
                .unwrap();
        for (index, unique, origin, partial) in indexes {
            if origin == "pk" {
                continue;
            }
            let mut cols: Vec<String> =
                sqlx::query_scalar("SELECT name FROM pragma_index_info($1) ORDER BY seqno")
                    .bind(&index)
                    .fetch_all(db)
                    .await
                    .unwrap();
            if unique {
                cols.sort();
            }
            let cols = cols.join(",");
            match (unique, partial) {
                (true, true) => t.unique.push(format!("partial:{cols}")),
                (true, false) => t.unique.push(cols),
                (false, _) => t.indexes.push(cols),
            }
        }
        let foreign: Vec<(String, String, String, String)> = sqlx::query_as(
            "SELECT \"from\", \"table\", \"to\", on_delete FROM pragma_foreign_key_list($1)",
        )
        .bind(&name)
        .fetch_all(db)
        .await
        .unwrap();
        t.foreign = foreign
            .into_iter()
            .map(|(from, table, to, on_delete)| format!("{from}->{table}.{to} {on_delete}"))
            .collect();
        // A 0/1 CHECK is what PostgreSQL's BOOLEAN says by its type.
        t.checks = sql.matches("CHECK").count() - sql.matches(" IN (0, 1))").count();
        t.unique.sort();
        t.indexes.sort();
        t.foreign.sort();
        out.insert(name, t);
    }
    out
}

async fn postgres_schema(db: &PgPool) -> BTreeMap<String, Table> {
    let tables: Vec<String> = sqlx::query_scalar(
        "SELECT CAST(tablename AS TEXT) FROM pg_tables WHERE schemaname = current_schema() AND tablename NOT LIKE '_sqlx%'",
    )
    .fetch_all(db)
    .await
    .unwrap();
    let mut out = BTreeMap::new();
    for name in tables {
        let mut t = Table::default();
        let cols: Vec<(String, String, bool, bool)> = sqlx::query_as(
            "SELECT CAST(a.attname AS TEXT), format_type(a.atttypid, NULL), a.attnotnull,
                    EXISTS (SELECT 1 FROM pg_index i WHERE i.indrelid = a.attrelid AND i.indisprimary AND a.attnum = ANY (i.indkey))
             FROM pg_attribute a WHERE a.attrelid = CAST($1 AS regclass) AND a.attnum > 0 AND NOT a.attisdropped
             ORDER BY a.attnum",
        )
        .bind(&name)
        .fetch_all(db)
        .await
        .unwrap();
        t.columns = cols
            .into_iter()
            .map(|(c, ty, notnull, pk)| (c, kind(&ty), notnull, pk))
            .collect();
        let indexes: Vec<(bool, bool, bool, Vec<String>)> = sqlx::query_as(
            "SELECT i.indisprimary, i.indisunique, i.indpred IS NOT NULL,
                    ARRAY(SELECT CAST(a.attname AS TEXT) FROM unnest(i.indkey) WITH ORDINALITY k(attnum, ord)
                          JOIN pg_attribute a ON a.attrelid = i.indrelid AND a.attnum = k.attnum ORDER BY k.ord)
             FROM pg_index i WHERE i.indrelid = CAST($1 AS regclass)",
        )
        .bind(&name)
        .fetch_all(db)
        .await
        .unwrap();
        for (primary, unique, partial, mut cols) in indexes {
            if unique {
                cols.sort();
            }
            let cols = cols.join(",");
            match (primary, unique, partial) {
                (true, _, _) => t.unique.push(format!("pk:{cols}")),
                (false, true, true) => t.unique.push(format!("partial:{cols}")),
                (false, true, false) => t.unique.push(cols),
                (false, false, _) => t.indexes.push(cols),
            }
        }
        let foreign: Vec<(String, String, String, String)> = sqlx::query_as(
            "SELECT (SELECT CAST(a.attname AS TEXT) FROM pg_attribute a WHERE a.attrelid = c.conrelid AND a.attnum = c.conkey[1]),
                    CAST(f.relname AS TEXT),
                    (SELECT CAST(a.attname AS TEXT) FROM pg_attribute a WHERE a.attrelid = c.confrelid AND a.attnum = c.confkey[1]),
                    CASE c.confdeltype WHEN 'c' THEN 'CASCADE' WHEN 'n' THEN 'SET NULL' ELSE 'NO ACTION' END
             FROM pg_constraint c JOIN pg_class f ON f.oid = c.confrelid
             WHERE c.contype = 'f' AND c.conrelid = CAST($1 AS regclass)",
        )
        .bind(&name)
        .fetch_all(db)
        .await
        .unwrap();
        t.foreign = foreign
            .into_iter()
            .map(|(from, table, to, on_delete)| format!("{from}->{table}.{to} {on_delete}"))
            .collect();
        let checks: i64 = sqlx::query_scalar(
            "SELECT count(*) FROM pg_constraint WHERE contype = 'c' AND conrelid = CAST($1 AS regclass)",
        )
        .bind(&name)
        .fetch_one(db)
        .await
        .unwrap();
        t.checks = checks as usize;
        t.unique.sort();
        t.indexes.sort();
        t.foreign.sort();
        out.insert(name, t);
    }
    out
}

#[tokio::test]
async fn both_engines_schemas_describe_the_same_tables_columns_and_constraints() {
    let Some(url) = test_database().await else {
        eprintln!(
            "no GAZELAB_TEST_POSTGRES: the schema comparison runs in the suite's PostgreSQL run"
        );
        return;
    };
    let sqlite_dir = tempfile::tempdir().unwrap();
    let sqlite = Store::open(sqlite_dir.path()).await.unwrap();
    let pg_dir = tempfile::tempdir().unwrap();
    let postgres = Store::open_with(pg_dir.path(), Some(&url)).await.unwrap();
    let Backend::Postgres(pg) = &postgres.db else {
        panic!("the URL opens PostgreSQL")
    };
    let a = sqlite_schema(sqlite.db.sqlite().unwrap()).await;
    let b = postgres_schema(pg).await;
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "the same tables"
    );
    assert!(a.len() >= 25, "{} tables", a.len());
    for (name, table) in &a {
        assert_eq!(
            table, &b[name],
            "table {name}: SQLite left, PostgreSQL right"
        );
    }
}
