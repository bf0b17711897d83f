use crate::helpers::spawn_app;

#[tokio::test]
async fn healthz_answers_when_the_database_does() {
    let app = spawn_app().await;
    let response = reqwest::get(app.url("/healthz")).await.unwrap();
    assert_eq!(response.status(), 200);
    assert_eq!(response.text().await.unwrap(), "ok");
}

#[tokio::test]
async fn the_database_runs_in_wal_mode_with_foreign_keys_enforced() {
    let app = spawn_app().await;
    let Some(db) = app.store.db.sqlite() else {
        // These are SQLite's settings; PostgreSQL has them built in.
        assert_eq!(app.store.db.engine(), gazelab::store::Engine::Postgres);
        return;
    };
    let mode: String = sqlx::query_scalar("PRAGMA journal_mode")
        .fetch_one(db)
        .await
        .unwrap();
    let fks: i64 = sqlx::query_scalar("PRAGMA foreign_keys")
        .fetch_one(db)
        .await
        .unwrap();
    let busy: i64 = sqlx::query_scalar("PRAGMA busy_timeout")
        .fetch_one(db)
        .await
        .unwrap();
    assert_eq!((mode.as_str(), fks), ("wal", 1));
    assert!(
        busy >= 1000,
        "a writer waits for a lock instead of failing at once ({busy} ms)"
    );
    assert!(app.dir.path().join("data/gazelab.db").exists());
}

#[tokio::test]
async fn unknown_paths_are_404_in_the_format_of_their_side() {
    let app = spawn_app().await;
    let api = reqwest::get(app.url("/api/v1/nothing-here")).await.unwrap();
    assert_eq!(api.status(), 404);
    assert_eq!(api.headers()["content-type"], "application/json");
}
