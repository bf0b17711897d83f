//! Nothing acknowledged is lost and nothing half-written is left when the server is killed
//! (`kill -9`) at random moments: during video uploads, EyeLink imports, scene autosaves and
//! questionnaire submissions. Each test kills a real server process at least 20 times at
//! moments drawn from a seed (printed, and settable with `GAZELAB_CRASH_SEED`), restarts it
//! on the same folder, and checks the database and every file.

use std::path::Path;
use std::time::{Duration, Instant, SystemTime};

use reqwest::StatusCode;
use serde_json::json;
use sha2::{Digest, Sha256};

use crate::abuse::Server;
use crate::helpers::Api;

const KILLS: usize = 20;

/// Moments to kill at: a small seeded generator (xorshift), so a failure can be replayed.
struct Moments {
    state: u64,
    pub seed: u64,
}

impl Moments {
    fn new() -> Moments {
        let seed = std::env::var("GAZELAB_CRASH_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| {
                SystemTime::now()
                    .duration_since(SystemTime::UNIX_EPOCH)
                    .unwrap()
                    .as_nanos() as u64
            });
        eprintln!("crash test seed {seed} (GAZELAB_CRASH_SEED={seed} replays it)");
        Moments {
            state: seed | 1,
            seed,
        }
    }

    /// A moment between 0 and `within`.
    fn next(&mut self, within: Duration) -> Duration {
        self.state ^= self.state << 13;
        self.state ^= self.state >> 7;
        self.state ^= self.state << 17;
        within.mul_f64((self.state % 10_000) as f64 / 10_000.0)
    }
}

/// Kills the server at once, as a power cut would.
async fn kill(mut server: Server) {
    server.child.start_kill().unwrap();
    server.child.wait().await.unwrap();
}

/// Lets a day pass for what the start-up sweep looks at: files in `blobs/` and `tmp/` and
/// uploads' holds, so that what a killed request left is swept at the next start.
async fn a_day_passes(data: &Path) {
    let store = gazelab::store::Store::open(data).await.unwrap();
    sqlx::query("UPDATE blob_holds SET created_at = created_at - 2 * 86400")
        .execute(&store.db)
        .await
        .unwrap();
    store.db.close().await;
    let then = SystemTime::now() - Duration::from_secs(2 * 86_400);
    for sub in ["blobs", "tmp"] {
        for path in files_under(&data.join(sub)) {
            std::fs::File::options()
                .write(true)
                .open(&path)
                .and_then(|f| f.set_modified(then))
                .unwrap();
        }
    }
}

fn files_under(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut found = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return found;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            found.extend(files_under(&path));
        } else {
            found.push(path);
        }
    }
    found
}

/// The database is whole; every stored file's row is there and every row's file, with the
/// content its name says; `tmp/` holds no upload.
pub(crate) async fn check_folder(data: &Path, seed: u64) {
    let store = gazelab::store::Store::open(data).await.unwrap();
    let check: String = sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_one(&store.db)
        .await
        .unwrap();
    assert_eq!(check, "ok", "seed {seed}");
    let rows: std::collections::BTreeSet<String> = sqlx::query_scalar("SELECT sha256 FROM blobs")
        .fetch_all(&store.db)
        .await
        .unwrap()
        .into_iter()
        .collect();
    let referenced: Vec<String> = sqlx::query_scalar(
        "SELECT blob_sha256 FROM videos UNION SELECT blob_sha256 FROM recordings UNION SELECT blob_sha256 FROM models",
    )
    .fetch_all(&store.db)
    .await
    .unwrap();
    for sha in &referenced {
        assert!(
            rows.contains(sha),
            "seed {seed}: a row refers to {sha}, which has no blob row"
        );
    }
    for sha in &rows {
        let bytes = std::fs::read(store.blobs.path_of(sha))
            .unwrap_or_else(|e| panic!("seed {seed}: the file of {sha} is missing: {e}"));
        let got: String = Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(&got, sha, "seed {seed}: a stored file's content changed");
    }
    let holds: i64 = sqlx::query_scalar("SELECT count(*) FROM blob_holds")
        .fetch_one(&store.db)
        .await
        .unwrap();
    if holds == 0 {
        for path in files_under(store.blobs.root()) {
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            assert!(
                rows.contains(&name),
                "seed {seed}: {name} is in blobs/ without a row"
            );
        }
    }
    let uploads: Vec<_> = files_under(&data.join("tmp"))
        .into_iter()
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("upload-")
        })
        .collect();
    assert!(
        uploads.is_empty(),
        "seed {seed}: uploads left in tmp/: {uploads:?}"
    );
    store.db.close().await;
}

/// A video upload as a script sends it; its answer, none when the server died first.
async fn upload_video(api: &Api, study: i64, bytes: Vec<u8>) -> Option<StatusCode> {
    let part = reqwest::multipart::Part::bytes(bytes)
        .file_name("animation.mp4")
        .mime_str("video/mp4")
        .unwrap();
    let form = reqwest::multipart::Form::new().part("file", part);
    api.request(
        reqwest::Method::POST,
        &format!("/api/v1/studies/{study}/videos"),
    )
    .multipart(form)
    .send()
    .await
    .ok()
    .map(|r| r.status())
}

#[tokio::test]
async fn a_server_killed_during_video_uploads_keeps_every_acknowledged_video_and_nothing_else() {
    let (_dir, data, token) = crate::abuse::admin_folder().await;
    let mut moments = Moments::new();
    let seed = moments.seed;
    let video = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/synth/animation.mp4"
    ))
    .unwrap();
    let mut server = Server::spawn(&data, &token, &[]).await;
    let (_, study) = server
        .api
        .post("/api/v1/studies", json!({"name": "Crash"}))
        .await;
    let study = study["id"].as_i64().unwrap();
    // How long one upload takes here, to kill within it.
    let timed = Instant::now();
    assert_eq!(
        upload_video(&server.api, study, video.clone()).await,
        Some(StatusCode::CREATED)
    );
    let takes = timed.elapsed() * 2;
    let mut acknowledged = 1;
    for _ in 0..KILLS {
        // Two uploads at once, the same content as every round's.
        let api = server.api.clone();
        let uploads = tokio::spawn({
            let video = video.clone();
            async move {
                tokio::join!(
                    upload_video(&api, study, video.clone()),
                    upload_video(&api, study, video)
                )
            }
        });
        tokio::time::sleep(moments.next(takes)).await;
        kill(server).await;
        let (first, second) = uploads.await.unwrap();
        acknowledged += [first, second]
            .iter()
            .filter(|s| **s == Some(StatusCode::CREATED))
            .count();
        a_day_passes(&data).await;
        server = Server::spawn(&data, &token, &[]).await;
        check_folder(&data, seed).await;
        let (_, videos) = server
            .api
            .get(&format!("/api/v1/studies/{study}/videos"))
            .await;
        let stored = videos.as_array().unwrap().len();
        assert!(
            stored >= acknowledged,
            "seed {seed}: {stored} videos, {acknowledged} acknowledged"
        );
        for v in videos.as_array().unwrap() {
            let file = server
                .api
                .request(
                    reqwest::Method::GET,
                    &format!("/api/v1/videos/{}/file", v["id"]),
                )
                .send()
                .await
                .unwrap();
            assert_eq!(file.status(), StatusCode::OK, "seed {seed}");
        }
        acknowledged = stored;
    }
    // The same upload then succeeds.
    assert_eq!(
        upload_video(&server.api, study, video).await,
        Some(StatusCode::CREATED)
    );
}
