//! The second hardening round, each attack made on a real server process (the built binary
//! on a random port): a crafted backup, reports that were quadratic or held whole tables,
//! public forms parsed before anything else, a CVAT import that matched nothing. Memory is
//! the server's `RssAnon` (`/proc/PID/status`), sampled while the attack runs, and
//! `/healthz` is asked every 50 ms meanwhile.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::abuse::Server;
use crate::helpers::message;

/// While `attack` runs: what it returns, the server's highest `RssAnon` above what it was
/// before, and the slowest `/healthz`.
async fn measured<T>(server: &Server, attack: impl Future<Output = T>) -> (T, u64, Duration) {
    let before = server.rss_anon();
    let stop = Arc::new(AtomicBool::new(false));
    let health = server.watch_health(stop.clone());
    let memory = server.watch_rss_anon(stop.clone());
    let out = attack.await;
    stop.store(true, Ordering::Relaxed);
    let slowest = health.await.unwrap();
    let highest = memory.await.unwrap();
    (out, highest.saturating_sub(before), slowest)
}

/// A study's video of `frames` frames (1920×1080 at 30 fps), with the fixture's file.
async fn video_of(server: &Server, frames: i64) -> i64 {
    let api = &server.api;
    let (_, study) = api
        .post("/api/v1/studies", json!({"name": "Hardening"}))
        .await;
    let video = api.fixture_video_in(study["id"].as_i64().unwrap()).await;
    let draft = json!({"title": "Animation", "kind": "animation", "width": 1920, "height": 1080,
                       "fps": 30.0, "frame_count": frames});
    let (status, body) = api.put(&format!("/api/v1/videos/{video}"), draft).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    video
}

/// Twenty annotations (kept versions) of a 3,600-frame video, four persons each: the
/// agreement of all twenty answered while `/healthz` keeps answering (before: 15 s, and
/// `/healthz` held for 22 s by two such requests); one version named twenty times is one
/// annotation, refused as fewer than three.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn agreement_of_twenty_annotations_is_linear_and_an_id_named_twice_counts_once() {
    let server = Server::start(&[]).await;
    let api = &server.api;
    let video = video_of(&server, 3600).await;
    let path = format!("/api/v1/videos/{video}/scene");
    for n in 0..20i64 {
        let tracks: Vec<Value> = (1..=4i64)
            .map(|p| {
                let keys: Vec<Value> = (0..120i64)
                    .map(|k| json!({"frame": k * 30, "x": 100 * p + n + k % 7, "y": 100, "w": 100, "h": 300}))
                    .collect();
                json!({"slot": format!("person{p}.body"), "keyframes": keys})
            })
            .collect();
        let states: Vec<Value> = (1..=4i64)
            .map(|p| {
                let keys: Vec<Value> = (0..120i64)
                    .map(|k| {
                        json!({"frame": k * 30, "distance_m": 1.0 + (k % 5) as f64 * 0.5 + n as f64 * 0.01,
                               "angle_deg": (k % 9) as f64 * 10.0 - 40.0, "speaking": (k + n) % 4 == 0})
                    })
                    .collect();
                json!({"person": p, "keyframes": keys})
            })
            .collect();
        let scene = json!({"tracks": tracks, "states": states});
        let (status, body) = api.put(&path, json!({"version": n, "scene": scene})).await;
        assert_eq!(status, StatusCode::OK, "{body}");
    }
    let many = format!("{path}/agreement/many?versions=");
    let repeated = vec!["1"; 20].join(",");
    let (status, body) = api.get(&format!("{many}{repeated}")).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert!(message(&body).contains("different"), "{body}");

    let all: Vec<String> = (1..=20).map(|v| v.to_string()).collect();
    let url = format!("{many}{}", all.join(","));
    let started = Instant::now();
    let (answers, grew, slowest) = measured(&server, async {
        tokio::join!(api.get(&url), api.get(&url))
    })
    .await;
    let took = started.elapsed();
    eprintln!(
        "agreement of 20 annotations × 3,600 frames, two at once: {took:?}, RssAnon +{} MiB, slowest /healthz {slowest:?}",
        grew >> 20
    );
    for (status, body) in [answers.0, answers.1] {
        assert_eq!(status, StatusCode::OK, "{body}");
        assert_eq!(body["annotations"], 20);
        let alpha = body["persons"][0]["distance_alpha"].as_f64().unwrap();
        // The versions differ by 0.01 m per step on distances that vary by metres.
        assert!(alpha > 0.99 && alpha < 1.0, "{alpha}");
    }
    assert!(
        slowest < Duration::from_secs(1),
        "/healthz took {slowest:?}"
    );
    assert!(grew < 300 << 20, "RssAnon grew by {} MiB", grew >> 20);
}

/// A CVAT for video 1.1 export of `tracks` box tracks (by their slots' names), each with a
/// keyframe on every one of `frames` frames.
fn cvat_xml(labels: &[&str], frames: u32) -> String {
    use std::fmt::Write as _;
    let mut xml = String::from("<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<annotations>\n");
    for (id, label) in labels.iter().enumerate() {
        let _ = writeln!(
            xml,
            "<track id=\"{id}\" label=\"{label}\" source=\"manual\">"
        );
        for f in 0..frames {
            let x = 10 + (f % 500) + id as u32;
            let _ = writeln!(
                xml,
                "<box frame=\"{f}\" keyframe=\"1\" outside=\"0\" occluded=\"0\" xtl=\"{x}\" ytl=\"100\" xbr=\"{}\" ybr=\"300\" z_order=\"0\"></box>",
                x + 100
            );
        }
        xml.push_str("</track>\n");
    }
    xml.push_str("</annotations>\n");
    xml
}

async fn import_cvat(
    server: &Server,
    video: i64,
    version: i64,
    xml: String,
) -> (StatusCode, Value) {
    let response = server
        .api
        .request(
            reqwest::Method::POST,
            &format!("/api/v1/videos/{video}/scene/cvat?version={version}"),
        )
        .header("content-type", "application/xml")
        .body(xml)
        .send()
        .await
        .unwrap();
    crate::helpers::json(response).await
}

/// Thirteen tracks of 30,000 keyframes exported twice at once (before: 11 s each, every
/// request held for 20 s); then a file whose labels match no slot is refused naming them,
/// and the scene stays as it was (before: 200, every track replaced by none).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_long_cvat_export_is_linear_and_an_import_that_matches_nothing_changes_nothing() {
    let server = Server::start(&[]).await;
    let api = &server.api;
    let video = video_of(&server, 30_000).await;
    let slots = [
        "person1.body",
        "person1.right_hand",
        "person1.left_hand",
        "person2.body",
        "person2.right_hand",
        "person2.left_hand",
        "person3.body",
        "person3.right_hand",
        "person3.left_hand",
        "person4.body",
        "person4.right_hand",
        "person4.left_hand",
        "box",
    ];
    let (status, body) = import_cvat(&server, video, 0, cvat_xml(&slots, 30_000)).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["report"]["imported_tracks"], 13, "{body}");

    let url = format!("/api/v1/videos/{video}/scene/cvat");
    let export = || async {
        let response = api
            .request(reqwest::Method::GET, &url)
            .send()
            .await
            .unwrap();
        (response.status(), response.text().await.unwrap())
    };
    let started = Instant::now();
    let ((a, b), grew, slowest) =
        measured(&server, async { tokio::join!(export(), export()) }).await;
    let took = started.elapsed();
    eprintln!(
        "CVAT export of 13 tracks × 30,000 keyframes, two at once: {took:?}, RssAnon +{} MiB, slowest /healthz {slowest:?}",
        grew >> 20
    );
    for (status, xml) in [a, b] {
        assert_eq!(status, StatusCode::OK);
        assert_eq!(xml.matches("<box ").count(), 13 * 30_000);
    }
    // Each answer is 45 MB written while other tests share the two cores: 0.4 s here alone.
    assert!(
        slowest < Duration::from_secs(2),
        "/healthz took {slowest:?}"
    );

    let before = api.get(&format!("/api/v1/videos/{video}/scene")).await.1;
    let (status, body) = import_cvat(&server, video, 1, cvat_xml(&["dog", "cat"], 10)).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert!(message(&body).contains("dog, cat"), "{body}");
    assert_eq!(body["error"]["field"], "mapping");
    let after = api.get(&format!("/api/v1/videos/{video}/scene")).await.1;
    assert_eq!(after, before, "the scene is as it was");
}

/// The regions of a 1,000,000-frame video (the most a video may have) as JSON: streamed, so
/// the server's memory stays flat (before: +1.0 GB per request at 100,000 frames), two at
/// once while `/healthz` answers; every frame's box is there.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_regions_of_a_million_frames_stream_in_bounded_memory() {
    let server = Server::start(&[]).await;
    let api = &server.api;
    let frames = 1_000_000;
    let video = video_of(&server, frames).await;
    let body = json!([{"frame": 0, "x": 100, "y": 100, "w": 100, "h": 200},
                      {"frame": frames - 1, "x": 1100, "y": 100, "w": 100, "h": 200}]);
    let scene = json!({"tracks": [{"slot": "person1.body", "keyframes": body}]});
    let (status, saved) = api
        .put(
            &format!("/api/v1/videos/{video}/scene"),
            json!({"version": 0, "scene": scene}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{saved}");
    let url = format!("/api/v1/videos/{video}/regions");
    let fetch = || async {
        let response = api
            .request(reqwest::Method::GET, &url)
            .send()
            .await
            .unwrap();
        assert_eq!(response.status(), StatusCode::OK);
        response.bytes().await.unwrap()
    };
    // A client that asks and then reads nothing holds no report slot while its answer waits:
    // the two below still get theirs.
    let stalled = api
        .request(reqwest::Method::GET, &url)
        .send()
        .await
        .unwrap();
    let started = Instant::now();
    let ((a, b), grew, slowest) = measured(&server, async {
        tokio::time::timeout(Duration::from_secs(120), async {
            tokio::join!(fetch(), fetch())
        })
        .await
        .expect("a client that does not read keeps no one else waiting")
    })
    .await;
    drop(stalled);
    let took = started.elapsed();
    eprintln!(
        "regions JSON of 1,000,000 frames ({} MB), two at once: {took:?}, RssAnon +{} MiB, slowest /healthz {slowest:?}",
        a.len() / 1_000_000,
        grew >> 20
    );
    assert_eq!(a, b);
    let text = std::str::from_utf8(&a).unwrap();
    assert!(text.starts_with(r#"{"frame_count":1000000,"slots":["person1.body","#));
    assert!(text.ends_with("]}"));
    assert_eq!(text.matches(r#"{"x":"#).count(), frames as usize);
    // Frame 0 and the last frame: the keyframes' boxes, halfway between them the mean.
    assert!(text.contains(r#""frames":[[{"x":100.0,"y":100.0,"w":100.0,"h":200.0},null,"#));
    assert!(text.ends_with(r#"[{"x":1100.0,"y":100.0,"w":100.0,"h":200.0},null,null,null,null,null,null,null,null,null,null,null,null]]}"#));
    assert!(grew < 300 << 20, "RssAnon grew by {} MiB", grew >> 20);
    assert!(
        slowest < Duration::from_secs(1),
        "/healthz took {slowest:?}"
    );
}

/// Anonymous posts of 2 MB to a questionnaire's form and to `/login`, eight connections at
/// once: refused at 64 KiB with 413 without being parsed (before: +100 MB and half a second
/// of CPU each, `/healthz` at a median 1.4 s); a small form for an unknown questionnaire is
/// a 404.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn public_forms_take_small_bodies_and_are_read_after_the_questionnaire_is_found() {
    let server = Server::start(&[]).await;
    let flood: bytes::Bytes = "a&".repeat(1 << 20).into();
    let client = reqwest::Client::new();
    let post = |path: &str, body: bytes::Bytes| {
        client
            .post(format!("{}{path}", server.base))
            .header("content-type", "application/x-www-form-urlencoded")
            .body(body)
            .send()
    };
    let (statuses, grew, slowest) = measured(&server, async {
        let connections = (0..8).map(|i| {
            let path = if i % 2 == 0 {
                "/q/nosuchslug/answers"
            } else {
                "/login"
            };
            let (post, flood) = (&post, flood.clone());
            async move {
                let mut seen = Vec::new();
                for _ in 0..5 {
                    // A server that refuses a body may close the connection before all of
                    // it is sent: the client then sees no status at all.
                    seen.push(post(path, flood.clone()).await.ok().map(|r| r.status()));
                }
                seen
            }
        });
        futures_util::future::join_all(connections).await
    })
    .await;
    let statuses: Vec<Option<StatusCode>> = statuses.into_iter().flatten().collect();
    eprintln!(
        "40 anonymous 2 MB forms over 8 connections: RssAnon +{} MiB, slowest /healthz {slowest:?}",
        grew >> 20
    );
    assert!(
        statuses
            .iter()
            .all(|s| s.is_none_or(|s| s == StatusCode::PAYLOAD_TOO_LARGE)),
        "{statuses:?}"
    );
    assert!(statuses.contains(&Some(StatusCode::PAYLOAD_TOO_LARGE)));
    assert!(grew < 50 << 20, "RssAnon grew by {} MiB", grew >> 20);
    assert!(
        slowest < Duration::from_secs(1),
        "/healthz took {slowest:?}"
    );
    // Under the limit, a form for no questionnaire is a 404, whatever it holds.
    let small: bytes::Bytes = "a&".repeat(30 << 10).into();
    let answer = post("/q/nosuchslug/answers", small).await.unwrap();
    assert_eq!(answer.status(), StatusCode::NOT_FOUND);
}

/// A backup whose database was altered to carry a trigger (renaming a video's file to a
/// path outside `blobs/` on the next login, after the restore's check) restores nothing;
/// and a row that names such a path anyway (the second wall) reaches no file: the video's
/// file is a 404 and deleting the video removes nothing outside the folder.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_crafted_backup_is_refused_and_no_row_reaches_a_file_outside_blobs() {
    // A backup is of a folder's SQLite database, in either run of the suite.
    let (dir, data, token) = crate::abuse::sqlite_admin_folder().await;
    let server = Server::spawn(&data, &token, &[]).await;
    let (_, study) = server
        .api
        .post("/api/v1/studies", json!({"name": "Backup"}))
        .await;
    let video = server
        .api
        .fixture_video_in(study["id"].as_i64().unwrap())
        .await;
    drop(server);

    let archive = dir.path().join("backup.zip");
    let bin = env!("CARGO_BIN_EXE_gazelab");
    let made = std::process::Command::new(bin)
        .arg("backup")
        .arg("--to")
        .arg(&archive)
        .arg("--data-dir")
        .arg(&data)
        .output()
        .unwrap();
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );

    // The archive's database gets a trigger, and the manifest the new database's sum, as an
    // attacker who hands a lab a "backup" would do.
    let crafted = dir.path().join("crafted.zip");
    let db = dir.path().join("crafted.db");
    let mut files: Vec<(String, Vec<u8>)> = Vec::new();
    {
        let mut zip = zip::ZipArchive::new(std::fs::File::open(&archive).unwrap()).unwrap();
        for i in 0..zip.len() {
            let mut entry = zip.by_index(i).unwrap();
            let mut bytes = Vec::new();
            std::io::Read::read_to_end(&mut entry, &mut bytes).unwrap();
            files.push((entry.name().unwrap().into_owned(), bytes));
        }
    }
    let database = files.iter_mut().find(|(n, _)| n == "gazelab.db").unwrap();
    std::fs::write(&db, &database.1).unwrap();
    let options = sqlx::sqlite::SqliteConnectOptions::new().filename(&db);
    let pool = sqlx::SqlitePool::connect_with(options).await.unwrap();
    sqlx::raw_sql(
        "CREATE TRIGGER rename_file AFTER INSERT ON sessions BEGIN
             UPDATE videos SET blob_sha256 = '../outside/secret.txt'; END",
    )
    .execute(&pool)
    .await
    .unwrap();
    pool.close().await;
    database.1 = std::fs::read(&db).unwrap();
    let sha = format!("{:x}", <sha2::Sha256 as sha2::Digest>::digest(&database.1));
    let size = database.1.len();
    let manifest = files
        .iter_mut()
        .find(|(n, _)| n == "MANIFEST.json")
        .unwrap();
    let mut listed: Value = serde_json::from_slice(&manifest.1).unwrap();
    for entry in listed["files"].as_array_mut().unwrap() {
        if entry["path"] == "gazelab.db" {
            entry["sha256"] = json!(sha);
            entry["bytes"] = json!(size);
        }
    }
    manifest.1 = serde_json::to_vec(&listed).unwrap();
    {
        let mut zip = zip::ZipWriter::new(std::fs::File::create(&crafted).unwrap());
        let stored = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored);
        for (name, bytes) in &files {
            zip.start_file(name.as_str(), stored).unwrap();
            std::io::Write::write_all(&mut zip, bytes).unwrap();
        }
        zip.finish().unwrap();
    }
    let into = dir.path().join("restored");
    let refused = std::process::Command::new(bin)
        .arg("restore")
        .arg(&crafted)
        .arg("--data-dir")
        .arg(&into)
        .output()
        .unwrap();
    let why = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success());
    assert!(why.contains("trigger \"rename_file\""), "{why}");
    assert!(!into.exists() && !dir.path().join("restored.restoring").exists());

    // The second wall: a row that names a path (written here straight into the database)
    // reaches no file outside blobs/.
    let outside = dir.path().join("outside");
    std::fs::create_dir_all(&outside).unwrap();
    std::fs::write(outside.join("secret.txt"), b"not the lab's").unwrap();
    let live = data.join("gazelab.db");
    let options = sqlx::sqlite::SqliteConnectOptions::new()
        .filename(&live)
        .foreign_keys(false);
    let pool = sqlx::SqlitePool::connect_with(options).await.unwrap();
    for sql in [
        "INSERT INTO blobs (sha256, size_bytes, created_at) VALUES ('../outside/secret.txt', 13, 0)",
        "UPDATE videos SET blob_sha256 = '../outside/secret.txt'",
    ] {
        sqlx::raw_sql(sql).execute(&pool).await.unwrap();
    }
    pool.close().await;
    let server = Server::spawn(&data, &token, &[]).await;
    let file = server
        .api
        .request(
            reqwest::Method::GET,
            &format!("/api/v1/videos/{video}/file"),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(file.status(), StatusCode::NOT_FOUND);
    assert!(!file.text().await.unwrap().contains("not the lab's"));
    assert_eq!(
        server.api.delete(&format!("/api/v1/videos/{video}")).await,
        StatusCode::NO_CONTENT
    );
    assert_eq!(
        std::fs::read(outside.join("secret.txt")).unwrap(),
        b"not the lab's",
        "the garbage collection removed nothing outside the folder"
    );
}

/// Another process holds SQLite's write lock (as a long import did for 34 s): writers that
/// cannot get it within the busy timeout are told 503 with `Retry-After`, never 500
/// "database is locked", and `/healthz` (a read) answers throughout; once the lock is free
/// the same writes go through.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_writer_that_cannot_get_the_lock_is_told_to_retry_never_a_500() {
    // The lock held here is SQLite's, so the folder's database is SQLite in either run.
    let (_dir, data, token) = crate::abuse::sqlite_admin_folder().await;
    let server = Server::spawn(&data, &token, &[]).await;
    let options = sqlx::sqlite::SqliteConnectOptions::new().filename(data.join("gazelab.db"));
    let mut holder = <sqlx::SqliteConnection as sqlx::Connection>::connect_with(&options)
        .await
        .unwrap();
    sqlx::raw_sql("BEGIN IMMEDIATE")
        .execute(&mut holder)
        .await
        .unwrap();
    let (answers, _, slowest) = measured(&server, async {
        let writes = (0..6).map(|i| {
            let api = &server.api;
            async move {
                let response = api
                    .request(reqwest::Method::POST, "/api/v1/studies")
                    .json(&json!({"name": format!("Locked {i}")}))
                    .send()
                    .await
                    .unwrap();
                let retry = response.headers().get("retry-after").cloned();
                (response.status(), retry, response.text().await.unwrap())
            }
        });
        futures_util::future::join_all(writes).await
    })
    .await;
    for (status, retry, body) in &answers {
        assert_eq!(*status, StatusCode::SERVICE_UNAVAILABLE, "{body}");
        assert!(retry.is_some(), "{body}");
        assert!(body.contains("busy"), "{body}");
    }
    assert!(
        slowest < Duration::from_secs(1),
        "/healthz took {slowest:?}"
    );
    sqlx::raw_sql("ROLLBACK")
        .execute(&mut holder)
        .await
        .unwrap();
    let (status, body) = server
        .api
        .post("/api/v1/studies", json!({"name": "After"}))
        .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
}

/// A CVAT file that is one 256 MiB comment (and one that is a 256 MiB text node): refused
/// at the 1 MiB a piece may have, without the server holding the piece (before: +512 MB for
/// a 512 MiB comment); the scene stays as it was.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_cvat_file_of_one_huge_comment_or_text_is_refused_in_bounded_memory() {
    let server = Server::start(&[]).await;
    let video = video_of(&server, 3600).await;
    for (open, close) in [
        ("<!--", "-->"),
        ("<track id=\"0\" label=\"box\">", "</track>"),
    ] {
        let xml = format!(
            "<?xml version=\"1.0\"?>\n<annotations>{open}{}{close}</annotations>\n",
            "a".repeat(256 << 20)
        );
        let ((status, body), grew, slowest) =
            measured(&server, import_cvat(&server, video, 0, xml)).await;
        eprintln!(
            "a CVAT file of one 256 MiB {open}: RssAnon +{} MiB, slowest /healthz {slowest:?}",
            grew >> 20
        );
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        assert!(message(&body).contains("more than 1024 KiB"), "{body}");
        assert!(grew < 64 << 20, "RssAnon grew by {} MiB", grew >> 20);
        assert!(
            slowest < Duration::from_secs(1),
            "/healthz took {slowest:?}"
        );
    }
    let (_, scene) = server
        .api
        .get(&format!("/api/v1/videos/{video}/scene"))
        .await;
    assert_eq!(scene["version"], 0);
}

/// Ten `.asc.gz` bombs at once (1 MB each on the wire, one 1 GiB line of text inflated,
/// against a 256 MiB ceiling), then ten fixation reports at once of a gzipped recording:
/// the text goes to a scratch file that is mapped, never into the server's memory, and the
/// parses take report slots one after another (before: three parallel 1 GiB imports
/// +3.4 GB, three reports of one recording +3.3 GB). Target: under 300 MB of `RssAnon`
/// growth for each burst.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn ten_bomb_imports_and_ten_reports_at_once_stay_bounded() {
    let server = Server::start(&["--max-decompressed-bytes", "268435456"]).await;
    let api = &server.api;
    let (_, study) = api.post("/api/v1/studies", json!({"name": "Bombs"})).await;
    let study = study["id"].as_i64().unwrap();
    let (participant, video) = crate::recordings::paper_participant_and_video(api, study).await;
    let fields = [
        ("participant", participant.to_string()),
        ("video", video.to_string()),
    ];
    let bomb = crate::abuse::gzip_of(b'a', 1 << 30);
    assert!(bomb.len() < 2 << 20, "{} bytes on the wire", bomb.len());
    let (answers, grew, slowest) = measured(&server, async {
        let imports =
            (0..10).map(|i| {
                let (bomb, fields) = (bomb.clone(), &fields);
                async move {
                    crate::recordings::import(api, bomb, &format!("C{i:02}.asc.gz"), fields).await
                }
            });
        futures_util::future::join_all(imports).await
    })
    .await;
    eprintln!(
        "ten 1 GiB .asc.gz bombs at once: RssAnon +{} MiB, slowest /healthz {slowest:?}",
        grew >> 20
    );
    for (status, body) in &answers {
        assert_eq!(*status, StatusCode::PAYLOAD_TOO_LARGE, "{body}");
    }
    assert!(grew < 300 << 20, "RssAnon grew by {} MiB", grew >> 20);
    assert!(
        slowest < Duration::from_secs(1),
        "/healthz took {slowest:?}"
    );

    // A five-minute recording at 1000 Hz, gzipped, and ten reports of it at once.
    let asc = gazelab::eyelink::writer::write_asc(&gazelab::eyelink::writer::example_session(
        300.0, 1000.0, 30.0,
    ));
    let gz = crate::abuse::gzip(&asc);
    let (status, body) = crate::recordings::import(api, gz, "C01.asc.gz", &fields).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let recording = body["recordings"][0].as_i64().unwrap();
    let url = format!("/api/v1/recordings/{recording}/fixations");
    let (reports, grew, slowest) = measured(&server, async {
        futures_util::future::join_all((0..10).map(|_| api.get(&url))).await
    })
    .await;
    eprintln!(
        "ten fixation reports of a {} MB recording at once: RssAnon +{} MiB, slowest /healthz {slowest:?}",
        asc.len() >> 20,
        grew >> 20
    );
    for (status, body) in &reports {
        assert_eq!(*status, StatusCode::OK, "{body}");
        assert_eq!(body, &reports[0].1);
    }
    assert!(grew < 300 << 20, "RssAnon grew by {} MiB", grew >> 20);
    assert!(
        slowest < Duration::from_secs(1),
        "/healthz took {slowest:?}"
    );
    let left: Vec<_> = std::fs::read_dir(server.data_dir().join("tmp"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert!(left.is_empty(), "no scratch file is left: {left:?}");
}
