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
    let store = crate::helpers::open_folder(data).await;
    gazelab::on_db!(&store.db, |e| sqlx::query(
        "UPDATE blob_holds SET created_at = created_at - 2 * 86400"
    )
    .execute(e)
    .await
    .map(gazelab::store::Done::from))
    .unwrap();
    store.db.close().await;
    let then = SystemTime::now() - Duration::from_secs(2 * 86_400);
    for sub in ["blobs", "tmp"] {
        for path in gazelab::backup::files_under(&data.join(sub)) {
            std::fs::File::options()
                .write(true)
                .open(&path)
                .and_then(|f| f.set_modified(then))
                .unwrap();
        }
    }
}

/// The database is whole; every stored file's row is there and every row's file, with the
/// content its name says; `tmp/` holds no upload.
pub(crate) async fn check_folder(data: &Path, seed: u64) {
    let store = crate::helpers::open_folder(data).await;
    if let Some(db) = store.db.sqlite() {
        let check: String = sqlx::query_scalar("PRAGMA integrity_check")
            .fetch_one(db)
            .await
            .unwrap();
        assert_eq!(check, "ok", "seed {seed}");
    }
    let rows: std::collections::BTreeSet<String> =
        gazelab::on_db!(&store.db, |e| sqlx::query_scalar(
            "SELECT sha256 FROM blobs"
        )
        .fetch_all(e)
        .await)
        .unwrap()
        .into_iter()
        .collect();
    let referenced: Vec<String> = gazelab::on_db!(&store.db, |e| sqlx::query_scalar(
        "SELECT blob_sha256 FROM videos UNION SELECT blob_sha256 FROM recordings UNION SELECT blob_sha256 FROM models",
    )
    .fetch_all(e)
    .await)
    .unwrap();
    for sha in &referenced {
        assert!(
            rows.contains(sha),
            "seed {seed}: a row refers to {sha}, which has no blob row"
        );
    }
    for sha in &rows {
        let bytes = std::fs::read(store.blobs.path_of(sha).unwrap())
            .unwrap_or_else(|e| panic!("seed {seed}: the file of {sha} is missing: {e}"));
        let got: String = Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(&got, sha, "seed {seed}: a stored file's content changed");
    }
    let holds: i64 = gazelab::on_db!(&store.db, |e| sqlx::query_scalar(
        "SELECT count(*) FROM blob_holds"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    if holds == 0 {
        for path in gazelab::backup::files_under(store.blobs.root()) {
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            assert!(
                rows.contains(&name),
                "seed {seed}: {name} is in blobs/ without a row"
            );
        }
    }
    let uploads: Vec<_> = gazelab::backup::files_under(&data.join("tmp"))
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
    let (mut acknowledged, mut cut) = (1, 0);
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
        cut += usize::from(first.is_none() || second.is_none());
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
    // The kills fell inside uploads, not only between them.
    eprintln!("{cut} of {KILLS} kills cut an upload off");
    assert!(cut > 0, "seed {seed}: no kill fell inside an upload");
    // The same upload then succeeds.
    assert_eq!(
        upload_video(&server.api, study, video).await,
        Some(StatusCode::CREATED)
    );
}

/// A study with participant C01 and a video of the paper's size; the study's, the
/// participant's and the video's ids.
async fn recording_setup(api: &Api) -> (i64, i64, i64) {
    let (_, study) = api.post("/api/v1/studies", json!({"name": "Crash"})).await;
    let study = study["id"].as_i64().unwrap();
    let (participant, video) = crate::recordings::paper_participant_and_video(api, study).await;
    (study, participant, video)
}

#[tokio::test]
async fn a_server_killed_during_eyelink_imports_keeps_whole_recordings_or_none() {
    use gazelab::eyelink::writer::{example_session, write_asc};
    let (_dir, data, token) = crate::abuse::admin_folder().await;
    let mut moments = Moments::new();
    let seed = moments.seed;
    let mut server = Server::spawn(&data, &token, &[]).await;
    let (study, participant, video) = recording_setup(&server.api).await;
    let fields = [
        ("participant", participant.to_string()),
        ("video", video.to_string()),
    ];
    // A minute at 1000 Hz; each round's file differs by its length, so each is new.
    let file = |round: usize| write_asc(&example_session(60.0 + round as f64, 1000.0, 30.0));
    let timed = Instant::now();
    let (status, body) = crate::recordings::import(&server.api, file(0), "C01.asc", &fields).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let takes = timed.elapsed() * 2;
    let (mut acknowledged, mut cut) = (1, 0);
    for round in 1..=KILLS {
        let (api, bytes, sent) = (server.api.clone(), file(round), fields.clone());
        let import = tokio::spawn(async move {
            let form = sent
                .iter()
                .fold(reqwest::multipart::Form::new(), |f, (k, v)| {
                    f.text(*k, v.clone())
                })
                .part(
                    "file",
                    reqwest::multipart::Part::bytes(bytes).file_name("C01.asc"),
                );
            api.request(reqwest::Method::POST, "/api/v1/recordings")
                .multipart(form)
                .send()
                .await
                .ok()
                .map(|r| r.status())
        });
        tokio::time::sleep(moments.next(takes)).await;
        kill(server).await;
        let answer = import.await.unwrap();
        cut += usize::from(answer.is_none());
        acknowledged += usize::from(answer == Some(StatusCode::CREATED));
        a_day_passes(&data).await;
        server = Server::spawn(&data, &token, &[]).await;
        check_folder(&data, seed).await;
        let (_, recordings) = server
            .api
            .get(&format!("/api/v1/studies/{study}/recordings"))
            .await;
        let recordings = recordings.as_array().unwrap();
        assert!(
            recordings.len() >= acknowledged,
            "seed {seed}: {} recordings, {acknowledged} acknowledged",
            recordings.len()
        );
        // Every recording that is listed is whole: all its frames are there.
        for r in recordings {
            let (status, frames) = server
                .api
                .get(&format!("/api/v1/recordings/{}/frames", r["id"]))
                .await;
            assert_eq!(status, StatusCode::OK, "seed {seed}: {frames}");
            assert_eq!(frames["frame_count"], 3600, "seed {seed}");
        }
        // The same file again: imported now, or, if it had committed, named a duplicate.
        let (status, body) =
            crate::recordings::import(&server.api, file(round), "C01.asc", &fields).await;
        assert!(
            status == StatusCode::CREATED
                || (status == StatusCode::CONFLICT && recordings.len() > acknowledged - 1),
            "seed {seed}: {status} {body}"
        );
        acknowledged = recordings.len() + usize::from(status == StatusCode::CREATED);
    }
    eprintln!("{cut} of {KILLS} kills cut an import off");
    assert!(cut > 0, "seed {seed}: no kill fell inside an import");
}

#[tokio::test]
async fn a_server_killed_during_a_scene_autosave_burst_keeps_every_acknowledged_edit() {
    let (_dir, data, token) = crate::abuse::admin_folder().await;
    let mut moments = Moments::new();
    let seed = moments.seed;
    let mut server = Server::spawn(&data, &token, &[]).await;
    let (study, _, video) = recording_setup(&server.api).await;
    let _ = study;
    let scene = format!("/api/v1/videos/{video}/scene");
    // The editor's queue: edits are sent one after another, each on the version the last
    // answer gave; an edit not answered stays in the queue and is sent again.
    let mut acked: Vec<u32> = Vec::new();
    let mut queue: std::collections::VecDeque<u32> = (0..3600).step_by(7).collect();
    let edit = |frame: u32, version: i64| {
        json!({"version": version, "edits": [{"op": "set_keyframe", "slot": "box",
            "keyframe": {"frame": frame, "x": 10 + frame % 500, "y": 20, "w": 40, "h": 30}}]})
    };
    for _ in 0..KILLS {
        let api = server.api.clone();
        let (mut version, burst): (i64, Vec<u32>) = (
            server.api.get(&scene).await.1["version"].as_i64().unwrap(),
            queue.iter().copied().collect(),
        );
        let sender = tokio::spawn({
            let scene = scene.clone();
            async move {
                let mut answered = Vec::new();
                for frame in burst {
                    let response = api
                        .request(reqwest::Method::PATCH, &scene)
                        .json(&edit(frame, version))
                        .send()
                        .await;
                    match response {
                        Ok(r) if r.status() == StatusCode::OK => {
                            version = r.json::<serde_json::Value>().await.unwrap()["version"]
                                .as_i64()
                                .unwrap();
                            answered.push(frame);
                        }
                        _ => break,
                    }
                }
                answered
            }
        });
        tokio::time::sleep(moments.next(Duration::from_millis(400))).await;
        kill(server).await;
        let answered = sender.await.unwrap();
        for frame in &answered {
            queue.retain(|f| f != frame);
        }
        acked.extend(answered);
        server = Server::spawn(&data, &token, &[]).await;
        check_folder(&data, seed).await;
        let (_, stored) = server.api.get(&scene).await;
        let frames: std::collections::BTreeSet<u64> = stored["scene"]["tracks"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|t| t["keyframes"].as_array().unwrap().clone())
            .map(|k| k["frame"].as_u64().unwrap())
            .collect();
        for frame in &acked {
            assert!(
                frames.contains(&u64::from(*frame)),
                "seed {seed}: acknowledged keyframe {frame} lost"
            );
        }
        // An edit that landed but whose answer was lost is not sent again.
        queue.retain(|f| !frames.contains(&u64::from(*f)));
        // The history's newest version is the stored scene.
        let (_, versions) = server.api.get(&format!("{scene}/versions")).await;
        if let Some(newest) = versions.as_array().unwrap().first() {
            assert_eq!(newest["version"], stored["version"], "seed {seed}");
        }
    }
    // What is still queued lands once the server is back.
    let mut version = server.api.get(&scene).await.1["version"].as_i64().unwrap();
    for frame in queue.iter().take(20) {
        let (status, body) = crate::helpers::json(
            server
                .api
                .request(reqwest::Method::PATCH, &scene)
                .json(&edit(*frame, version))
                .send()
                .await
                .unwrap(),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "seed {seed}: {body}");
        version = body["version"].as_i64().unwrap();
    }
}

#[tokio::test]
async fn a_server_killed_during_a_questionnaire_burst_stores_every_acknowledged_answer_once() {
    let (_dir, data, token) = crate::abuse::admin_folder().await;
    let mut moments = Moments::new();
    let seed = moments.seed;
    let mut server = Server::spawn(&data, &token, &[]).await;
    let (study, _, _) = recording_setup(&server.api).await;
    // A video of two seconds: a respondent may go on two seconds after it was shown.
    let video = server.api.fixture_video_in(study).await;
    let draft = json!({"title": "Burst", "statements": [], "conditions": [
        {"name": "a", "label": "", "video_id": video}, {"name": "b", "label": "", "video_id": video}]});
    let (_, q) = server
        .api
        .post(&format!("/api/v1/studies/{study}/questionnaires"), draft)
        .await;
    let id = q["id"].as_i64().unwrap();
    let (_, q) = server
        .api
        .post(&format!("/api/v1/questionnaires/{id}/publish"), json!({}))
        .await;
    let slug = q["slug"].as_str().unwrap().to_owned();
    // Each respondent answers with an age of their own, so every answer can be found: the
    // demographics, then the first video's ten statements.
    let (mut acknowledged, mut rated) = (Vec::new(), Vec::new());
    let per_round = 5;
    for round in 0..KILLS {
        let base = server.base.clone();
        let respondents: Vec<_> = (0..per_round)
            .map(|k| {
                let (base, slug) = (base.clone(), slug.clone());
                let age = (round * per_round + k) as i64;
                tokio::spawn(async move {
                    let c = crate::helpers::browser_client();
                    let started = c.post(format!("{base}/q/{slug}/start")).send().await.ok()?;
                    (started.status() == StatusCode::SEE_OTHER).then_some(())?;
                    let answered = c
                        .post(format!("{base}/q/{slug}/demographics"))
                        .form(&[("age", age.to_string()), ("gender", "female".into())])
                        .send()
                        .await
                        .ok()?;
                    (answered.status() == StatusCode::SEE_OTHER).then_some(())?;
                    let mut done = (Some(age), None);
                    let step = |c: &reqwest::Client| c.get(format!("{base}/q/{slug}/step")).send();
                    if step(&c).await.is_err() {
                        return Some(done);
                    }
                    tokio::time::sleep(Duration::from_millis(2100)).await;
                    let watched = c.post(format!("{base}/q/{slug}/watched")).send().await;
                    let Ok(page) = (match watched {
                        Ok(_) => step(&c).await,
                        Err(e) => Err(e),
                    }) else {
                        return Some(done);
                    };
                    let page = page.text().await.unwrap_or_default();
                    let form: Vec<(String, String)> = page
                        .split("name=\"s")
                        .skip(1)
                        .filter_map(|s| s.split('"').next()?.parse::<i64>().ok())
                        .collect::<std::collections::BTreeSet<_>>()
                        .into_iter()
                        .map(|id| (format!("s{id}"), "4".to_owned()))
                        .collect();
                    let answered = c
                        .post(format!("{base}/q/{slug}/answers"))
                        .form(&form)
                        .send()
                        .await;
                    if form.len() == 10
                        && answered.is_ok_and(|r| r.status() == StatusCode::SEE_OTHER)
                    {
                        done.1 = Some(age);
                    }
                    Some(done)
                })
            })
            .collect();
        tokio::time::sleep(moments.next(Duration::from_millis(3000))).await;
        kill(server).await;
        for r in respondents {
            if let Some((age, rated_age)) = r.await.unwrap() {
                acknowledged.extend(age);
                rated.extend(rated_age);
            }
        }
        server = Server::spawn(&data, &token, &[]).await;
        check_folder(&data, seed).await;
        let store = crate::helpers::open_folder(&data).await;
        let ages: Vec<(i64, i64)> = gazelab::on_db!(&store.db, |e| sqlx::query_as(
            "SELECT age, count(*) FROM responses WHERE questionnaire_id = $1 AND age IS NOT NULL GROUP BY age",
        )
        .bind(id)
        .fetch_all(e)
        .await)
        .unwrap();
        // Per respondent, the statements answered (at most one answer per statement).
        let answers: Vec<(i64, i64, i64)> = gazelab::on_db!(&store.db, |e| sqlx::query_as(
            "SELECT r.age, count(*), count(DISTINCT a.statement_id) FROM answers a JOIN responses r ON r.id = a.response_id
             WHERE r.questionnaire_id = $1 GROUP BY r.id",
        )
        .bind(id)
        .fetch_all(e)
        .await)
        .unwrap();
        store.db.close().await;
        for age in &rated {
            assert!(
                answers
                    .iter()
                    .any(|(a, n, distinct)| a == age && *n == 10 && *distinct == 10),
                "seed {seed}: the acknowledged ratings of respondent {age} are not all there once: {answers:?}"
            );
        }
        assert!(
            ages.iter().all(|(_, n)| *n == 1),
            "seed {seed}: an answer stored twice: {ages:?}"
        );
        for age in &acknowledged {
            assert!(
                ages.iter().any(|(a, _)| a == age),
                "seed {seed}: acknowledged answer {age} lost"
            );
        }
    }
    eprintln!(
        "{} demographics and {} pages of ratings acknowledged over {KILLS} kills",
        acknowledged.len(),
        rated.len()
    );
    assert!(
        !acknowledged.is_empty() && !rated.is_empty(),
        "seed {seed}: some answers were acknowledged"
    );
}

/// `gazelab worker` on the folder, to be killed.
fn worker(data: &Path) -> tokio::process::Child {
    tokio::process::Command::new(env!("CARGO_BIN_EXE_gazelab"))
        .args(["worker", "--data-dir"])
        .arg(data)
        .args(crate::helpers::database_flags(data))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .unwrap()
}

/// A grid job's worker killed 20 times, at moments inside runs, between them and while a
/// run's model is registered: the job is taken up again each time, finishes, and every run
/// has exactly one model, whole.
#[tokio::test]
async fn a_worker_killed_during_a_training_grid_leaves_one_whole_model_per_run() {
    let (_dir, data, token) = crate::abuse::admin_folder().await;
    let mut moments = Moments::new();
    let seed = moments.seed;
    let store = crate::helpers::open_folder(&data).await;
    let study = gazelab::demo::seed(&store).await.unwrap().0;
    store.db.close().await;
    let server = Server::spawn(&data, &token, &[]).await;
    let api = &server.api;
    api.post(
        &format!("/api/v1/studies/{study}/datasets/paper"),
        json!({}),
    )
    .await;
    let id = crate::jobs::queue_small_grid(api, study).await;
    let store = crate::helpers::open_folder(&data).await;
    // The operator's patience: as many attempts as kills.
    gazelab::on_db!(&store.db, |e| sqlx::query(
        "UPDATE jobs SET max_attempts = 100 WHERE id = $1"
    )
    .bind(id)
    .execute(e)
    .await
    .map(gazelab::store::Done::from))
    .unwrap();
    let models_of = || async {
        gazelab::store::models::of_job(&store.db, gazelab::ids::JobId(id))
            .await
            .unwrap()
    };
    // How long a run takes here: the first one, uninterrupted.
    let mut child = worker(&data);
    let timed = Instant::now();
    while models_of().await.is_empty() {
        assert!(
            timed.elapsed() < Duration::from_secs(120),
            "seed {seed}: no run finished"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let run = timed.elapsed();
    for _ in 0..KILLS {
        tokio::time::sleep(moments.next(run.mul_f64(1.5))).await;
        child.start_kill().unwrap();
        child.wait().await.unwrap();
        // The dead worker's lease runs out (as it would within ten seconds).
        gazelab::on_db!(&store.db, |e| sqlx::query(
            "UPDATE jobs SET lease_until_ms = 0 WHERE id = $1 AND status = 'running'"
        )
        .bind(id)
        .execute(e)
        .await
        .map(gazelab::store::Done::from))
        .unwrap();
        a_day_passes(&data).await;
        check_folder(&data, seed).await;
        let models = models_of().await;
        let mut runs: Vec<_> = models.iter().map(|m| m.run).collect();
        runs.sort();
        runs.dedup();
        assert_eq!(
            runs.len(),
            models.len(),
            "seed {seed}: a run has two models: {runs:?}"
        );
        child = worker(&data);
    }
    let started = Instant::now();
    let done = loop {
        let (_, j) = api.get(&format!("/api/v1/jobs/{id}")).await;
        if !matches!(j["status"].as_str(), Some("queued" | "running")) {
            break j;
        }
        assert!(
            started.elapsed() < Duration::from_secs(600),
            "seed {seed}: {j}"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    assert_eq!(done["status"], "succeeded", "seed {seed}: {done}");
    let models = models_of().await;
    let mut runs: Vec<_> = models.iter().map(|m| m.run).collect();
    runs.sort();
    assert_eq!(runs, (0..8).map(Some).collect::<Vec<_>>(), "seed {seed}");
    for m in &models {
        let (status, body) = api.get(&format!("/api/v1/models/{}", m.id)).await;
        assert_eq!(status, StatusCode::OK, "seed {seed}: {body}");
    }
    store.db.close().await;
    check_folder(&data, seed).await;
}
