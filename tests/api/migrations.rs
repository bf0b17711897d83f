//! Migrations only move forward: a landed one keeps its text, and a database migrated with
//! an earlier text of the one that was edited (0003) still opens, its data kept.

use std::collections::BTreeMap;

use gazelab::store::Store;
use gazelab::store::migrations::MIGRATOR;
use sqlx::migrate::{Migration, MigrationType, Migrator};
use sqlx::sqlite::{SqliteConnectOptions, SqlitePool};
use sqlx::{AssertSqlSafe, SqlSafeStr};

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn every_landed_migration_keeps_the_text_it_landed_with() {
    landed_as_listed(&MIGRATOR, "migrations");
    landed_as_listed(&gazelab::store::migrations::POSTGRES, "migrations/postgres");
}

/// Every migration of `migrator` has the SHA-384 `folder/CHECKSUMS` lists for it.
fn landed_as_listed(migrator: &sqlx::migrate::Migrator, folder: &str) {
    let listed: BTreeMap<String, String> =
        std::fs::read_to_string(format!("{}/{folder}/CHECKSUMS", env!("CARGO_MANIFEST_DIR")))
            .unwrap()
            .lines()
            .filter_map(|line| {
                let (sum, file) = line.split_once("  ")?;
                Some((file.trim().to_owned(), sum.to_owned()))
            })
            .collect();
    assert!(!listed.is_empty(), "{folder}: {listed:?}");
    for m in migrator.iter() {
        let file = format!("{:04}_{}.sql", m.version, m.description.replace(' ', "_"));
        let sum = listed.get(&file).unwrap_or_else(|| {
            panic!(
                "{folder}/{file} is not in {folder}/CHECKSUMS: add its SHA-384 line when it lands"
            )
        });
        assert_eq!(
            &hex(&m.checksum),
            sum,
            "{folder}/{file} changed after it landed; databases migrated with its old text \
             would refuse to start. Put it back and add a new migration instead."
        );
    }
    assert_eq!(
        listed.len(),
        migrator.iter().count(),
        "every listed migration in {folder} still exists"
    );
}

async fn columns(db: &SqlitePool) -> BTreeMap<String, Vec<String>> {
    let tables: Vec<String> = sqlx::query_scalar(
        "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' AND name <> '_sqlx_migrations' ORDER BY name",
    )
    .fetch_all(db)
    .await
    .unwrap();
    let mut out = BTreeMap::new();
    for table in tables {
        let mut names: Vec<String> = sqlx::query_scalar("SELECT name FROM pragma_table_info(?)")
            .bind(&table)
            .fetch_all(db)
            .await
            .unwrap();
        names.sort();
        out.insert(table, names);
    }
    out
}

async fn pool(path: &std::path::Path) -> SqlitePool {
    SqlitePool::connect_with(
        SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .foreign_keys(true),
    )
    .await
    .unwrap()
}

#[tokio::test]
async fn a_database_migrated_with_the_first_text_of_0003_opens_with_its_responses() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    // The database as the first release of questionnaires left it: 0001, 0002 and the
    // first text of 0003, recorded by sqlx with that text's checksum.
    let old = pool(&data.join("gazelab.db")).await;
    let mut first: Vec<Migration> = MIGRATOR.iter().take(2).cloned().collect();
    first.push(Migration::new(
        3,
        "questionnaires".into(),
        MigrationType::Simple,
        AssertSqlSafe(
            include_str!("../../fixtures/migrations/0003_questionnaires.first.sql").to_owned(),
        )
        .into_sql_str(),
        false,
    ));
    Migrator::with_migrations(first).run(&old).await.unwrap();
    sqlx::raw_sql(
        "INSERT INTO studies (id, name, created_at) VALUES (1, 'Gaze', 0);
         INSERT INTO questionnaires (id, study_id, slug, title, created_at) VALUES (1, 1, 'q', 'Robots', 0);
         INSERT INTO responses (questionnaire_id, token_hash, order_row, video_order, statement_orders,
             stage, stage_since, started_at, last_active_at)
             VALUES (1, 'h', 0, '[0,1]', '[[0],[0]]', 'video:0', 1700000000, 1700000000, 1700000000);",
    )
    .execute(&old)
    .await
    .unwrap();
    old.close().await;

    let store = Store::open(&data)
        .await
        .expect("a database migrated with the first text of 0003 opens");
    let since: i64 = sqlx::query_scalar("SELECT stage_since_ms FROM responses")
        .fetch_one(store.db.sqlite().unwrap())
        .await
        .unwrap();
    assert_eq!(since, 1_700_000_000_000, "seconds became milliseconds");
    let fresh_dir = tempfile::tempdir().unwrap();
    let fresh = Store::open(fresh_dir.path()).await.unwrap();
    assert_eq!(
        columns(store.db.sqlite().unwrap()).await,
        columns(fresh.db.sqlite().unwrap()).await,
        "the repaired schema has every table and column of a fresh one"
    );
    let applied: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM _sqlx_migrations")
        .fetch_one(store.db.sqlite().unwrap())
        .await
        .unwrap();
    assert_eq!(applied as usize, MIGRATOR.iter().count());
    drop(store);
    // And it opens again, as a database that was never repaired does.
    Store::open(&data).await.unwrap();
}

/// A lab that upgrades past 0017 keeps its one scene per video as the video's reference
/// annotation, owned by whoever saved it last, with every kept version under it; a later
/// save numbers on from there.
#[tokio::test]
async fn a_scene_saved_before_annotation_sets_becomes_the_videos_reference_with_its_history() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    let old = pool(&data.join("gazelab.db")).await;
    let before: Vec<Migration> = MIGRATOR
        .iter()
        .filter(|m| m.version < 17)
        .cloned()
        .collect();
    Migrator::with_migrations(before).run(&old).await.unwrap();
    let first = r#"{"tracks":[{"slot":"box","keyframes":[{"frame":0,"x":1,"y":2,"w":3,"h":4}]}],"states":[]}"#;
    let second = r#"{"tracks":[{"slot":"box","keyframes":[{"frame":0,"x":5,"y":2,"w":3,"h":4}]}],"states":[]}"#;
    sqlx::raw_sql(
        "INSERT INTO users (id, email, role, password_hash, created_at) VALUES (1, 'ann@lab.example', 'annotator', 'x', 0), (2, 'bea@lab.example', 'annotator', 'x', 0);
         INSERT INTO studies (id, name, created_at) VALUES (1, 'Gaze', 0);
         INSERT INTO blobs (sha256, size_bytes, created_at) VALUES ('ab', 1, 0);
         INSERT INTO videos (id, study_id, title, kind, blob_sha256, content_type, size_bytes, width, height, fps, frame_count, created_at)
             VALUES (1, 1, 'v', 'animation', 'ab', 'video/mp4', 1, 640, 360, 30, 300, 0);",
    )
    .execute(&old)
    .await
    .unwrap();
    sqlx::query(
        "INSERT INTO scene_versions (video_id, version, document, kind, keyframes, saved_by, started_at, saved_at)
         VALUES (1, 1, ?, 'save', 1, 1, 100, 100), (1, 2, ?, 'autosave', 1, 2, 200, 210)",
    )
    .bind(first)
    .bind(second)
    .execute(&old)
    .await
    .unwrap();
    sqlx::query("INSERT INTO scenes (video_id, version, document, updated_by, updated_at) VALUES (1, 2, ?, 2, 210)")
        .bind(second)
        .execute(&old)
        .await
        .unwrap();
    old.close().await;

    let store = Store::open(&data).await.unwrap();
    let db = &store.db;
    let list = gazelab::store::annotations::list(db, gazelab::ids::VideoId(1))
        .await
        .unwrap();
    assert_eq!(list.len(), 1);
    let a = &list[0];
    assert!(a.is_reference);
    assert_eq!(
        a.owner.as_deref(),
        Some("bea@lab.example"),
        "the last to save"
    );
    assert_eq!((a.version, a.keyframes, a.created_at), (2, 1, 100));
    let versions = gazelab::store::scenes::versions(db, a.id).await.unwrap();
    let kept: Vec<(i64, &str)> = versions
        .iter()
        .map(|v| (v.version, v.kind.as_str()))
        .collect();
    assert_eq!(kept, [(2, "autosave"), (1, "save")]);
    let (version, scene) = gazelab::store::scenes::get(db, gazelab::ids::VideoId(1))
        .await
        .unwrap();
    assert_eq!(version, 2);
    assert_eq!(scene.tracks[0].keyframes[0].rect.unwrap().x, 5.0);
    let (_, v1) = gazelab::store::scenes::version(db, gazelab::ids::VideoId(1), 1)
        .await
        .unwrap();
    assert_eq!(v1.tracks[0].keyframes[0].rect.unwrap().x, 1.0);
    let (id, next) = gazelab::store::scenes::put(
        db,
        gazelab::ids::VideoId(1),
        Some(a.id),
        2,
        &scene,
        gazelab::ids::UserId(2),
        gazelab::store::scenes::SaveKind::Save,
    )
    .await
    .unwrap();
    assert_eq!((id, next), (a.id, 3));
}
