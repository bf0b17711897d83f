//! The authorisation matrix: every routed path (taken from the router's own route table, so
//! a new route joins automatically) with every kind of caller, against the rules users are
//! promised. A route the rules below do not classify fails the test.

use gazelab::account::Role;
use gazelab::http::route_table;
use reqwest::{Method, StatusCode};
use serde_json::json;

use crate::helpers::{Api, Browser, TestApp, spawn_app};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Who {
    Anonymous,
    Admin,
    Experimenter,
    Annotator,
    ForeignExperimenter,
    ForeignAnnotator,
}

/// The promise, written from the roles' description, not from the code.
fn allowed(method: &Method, path: &str, who: Who) -> bool {
    let logged_in = who != Who::Anonymous;
    let staff = matches!(
        who,
        Who::Admin | Who::Experimenter | Who::ForeignExperimenter
    );
    let study_scoped = [
        "{study_id}",
        "{participant_id}",
        "{video_id}",
        "{recording_id}",
        "{questionnaire_id}",
        "{job_id}",
        "{model_id}",
    ]
    .iter()
    .any(|p| path.contains(p));
    // Tokens, accounts and new passwords are made only in a browser session; this
    // matrix's API callers use tokens.
    if method == Method::POST
        && matches!(
            path,
            "/api/v1/tokens" | "/api/v1/users" | "/api/v1/users/{user_id}/password"
        )
    {
        return false;
    }
    if path.starts_with("/api/v1/users") || path.starts_with("/users") {
        return who == Who::Admin;
    }
    if path == "/"
        || path == "/password"
        || path == "/api/v1/me"
        || path == "/api/v1/me/assignments"
        || path.starts_with("/api/v1/tokens")
        || path.starts_with("/tokens")
    {
        return logged_in;
    }
    if path == "/api/v1/studies" {
        return if method == Method::GET {
            logged_in
        } else {
            staff
        };
    }
    if path == "/studies/new" || path == "/studies" {
        return staff;
    }
    // Imports name their participant in the body; the study check happens there.
    if path == "/api/v1/recordings" {
        return staff;
    }
    // So do external models: the study is a form field.
    if path == "/api/v1/models" {
        return staff;
    }
    if study_scoped {
        return match who {
            Who::Admin | Who::Experimenter => true,
            // Agreement figures include the participants' labels, which annotators do not
            // see; a reference is the experimenters' choice.
            Who::Annotator if path.contains("/agreement") || path.ends_with("/reference") => false,
            // Annotators start and list their own annotations.
            Who::Annotator if path.ends_with("/annotations") => true,
            // They read the reference scene and annotate their own; the reference here is
            // the experimenter's, so changing it (importing into it too) is refused.
            Who::Annotator if path.starts_with("/videos/") && path.contains("/cvat") => false,
            Who::Annotator
                if path.contains("/scene")
                    || path.ends_with("/annotate")
                    || path.contains("/cvat") =>
            {
                method == Method::GET
            }
            // Their own assignments only; this matrix's is another member's.
            Who::Annotator if path.contains("/assignments") => false,
            // A video's timeline shows participants' gaze, which annotators do not see.
            Who::Annotator => {
                method == Method::GET
                    && !path.ends_with("/timeline")
                    && !path.ends_with("/delete")
                    && ((path.contains("video") && !path.ends_with("/new"))
                        || path == "/api/v1/studies/{study_id}"
                        || path == "/studies/{study_id}")
            }
            _ => false,
        };
    }
    panic!("{method} {path} is not classified in the authorisation matrix: add its rule");
}

/// Routes anyone may call, whose answers mean something else (a wrong password is a 401).
fn public(path: &str) -> bool {
    matches!(path, "/healthz" | "/login" | "/logout") || path.starts_with("/q/")
}

struct World {
    app: TestApp,
    callers: Vec<(Who, Option<(Api, Browser)>)>,
    owner: Api,
}

struct Ids {
    study: i64,
    annotation: i64,
    dataset: i64,
    job: i64,
    model: i64,
    participant: i64,
    video: i64,
    member: i64,
    recording: i64,
    questionnaire: i64,
}

impl World {
    async fn new() -> World {
        let app = spawn_app().await;
        let mut callers = Vec::new();
        let emails = [
            (Who::Admin, "admin@lab.example", Role::Admin),
            (Who::Experimenter, "exp@lab.example", Role::Experimenter),
            (Who::Annotator, "ann@lab.example", Role::Annotator),
            (
                Who::ForeignExperimenter,
                "exp-b@lab.example",
                Role::Experimenter,
            ),
            (Who::ForeignAnnotator, "ann-b@lab.example", Role::Annotator),
        ];
        let mut apis = Vec::new();
        for (who, email, role) in emails {
            let user = app.add_user(email, role).await;
            apis.push((who, user));
        }
        for (who, user) in &apis {
            let api = app.api_as(user).await;
            let browser = app.login(&user.email).await;
            callers.push((*who, Some((api, browser))));
        }
        callers.insert(0, (Who::Anonymous, None));
        let owner = app.api_as(&apis[1].1).await;
        // The foreign pair belong to a study of their own.
        let b = owner.post("/api/v1/studies", json!({"name": "B"})).await.1["id"]
            .as_i64()
            .unwrap();
        for email in ["exp-b@lab.example", "ann-b@lab.example"] {
            owner
                .post(
                    &format!("/api/v1/studies/{b}/members"),
                    json!({"email": email}),
                )
                .await;
        }
        owner
            .delete(&format!("/api/v1/studies/{b}/members/{}", apis[1].1.id))
            .await;
        World {
            app,
            callers,
            owner,
        }
    }

    /// A study the experimenter and annotator belong to, with one of everything.
    async fn study(&self, n: usize) -> Ids {
        self.study_of(&self.owner, n).await
    }

    /// The same, made by `owner`.
    async fn study_of(&self, owner: &Api, n: usize) -> Ids {
        let study = owner
            .post("/api/v1/studies", json!({"name": format!("A{n}")}))
            .await
            .1["id"]
            .as_i64()
            .unwrap();
        owner
            .post(
                &format!("/api/v1/studies/{study}/members"),
                json!({"email": "ann@lab.example"}),
            )
            .await;
        let code = format!("P{n}");
        let participant = owner
            .post(
                &format!("/api/v1/studies/{study}/participants"),
                json!({"code": code, "group": "child"}),
            )
            .await
            .1["id"]
            .as_i64()
            .unwrap();
        let video = owner.fixture_video_in(study).await;
        // A saved annotation, so the scene's history has a version to read and restore.
        let annotation = owner
            .put(
                &format!("/api/v1/videos/{video}/scene"),
                json!({"version": 0, "scene": {"tracks": []}}),
            )
            .await
            .1["annotation_id"]
            .as_i64()
            .unwrap();
        let member = self
            .app
            .add_user(&format!("member{n}@lab.example"), Role::Annotator)
            .await;
        owner
            .post(
                &format!("/api/v1/studies/{study}/members"),
                json!({"email": member.email}),
            )
            .await;
        let (status, assigned) = owner
            .post(
                &format!("/api/v1/studies/{study}/assignments"),
                json!({"video_id": video, "email": member.email, "note": "both hands"}),
            )
            .await;
        assert_eq!(status, StatusCode::CREATED, "{assigned}");
        let settings =
            json!({"onset": {"patterns": ["SYNCTIME"], "fallback_offset_ms": 0.0}}).to_string();
        let fields = [
            ("participant", participant.to_string()),
            ("video", video.to_string()),
            ("settings", settings),
        ];
        let file = crate::fixtures::fixture("eyelink/pymovements__eyelink_binocular_example.asc");
        let (status, imported) = crate::recordings::import(owner, file, "P.asc", &fields).await;
        assert_eq!(status, StatusCode::CREATED, "{imported}");
        let draft = json!({"title": "Q", "statements": [], "conditions": [
            {"name": "a", "label": "", "video_id": video}, {"name": "b", "label": "", "video_id": video}]});
        let (status, q) = owner
            .post(&format!("/api/v1/studies/{study}/questionnaires"), draft)
            .await;
        assert_eq!(status, StatusCode::CREATED, "{q}");
        let (status, dataset) = owner
            .post(
                &format!("/api/v1/studies/{study}/datasets"),
                json!({"name": "all", "spec": {}}),
            )
            .await;
        assert_eq!(status, StatusCode::CREATED, "{dataset}");
        // Queued in the store: the API refuses to queue a cross-validation of one
        // participant, and these tests need a job of the study, whatever becomes of it.
        let config =
            gazelab::learn::train::TrainConfig::quick(gazelab::learn::model::Architecture::Lstm);
        let job = gazelab::store::jobs::enqueue(
            &self.app.store.db,
            gazelab::ids::StudyId(study),
            gazelab::store::jobs::JobKind::Train,
            &json!({"dataset_id": dataset["id"], "config": config}),
            None,
        )
        .await
        .unwrap();
        let job = json!({"id": job.id.0});
        Ids {
            model: self.model(study).await,
            job: job["id"].as_i64().unwrap(),
            dataset: dataset["id"].as_i64().unwrap(),
            questionnaire: q["id"].as_i64().unwrap(),
            study,
            annotation,
            participant,
            video,
            member: member.id.0,
            recording: imported["recordings"][0].as_i64().unwrap(),
        }
    }
}

impl World {
    /// A registered model with real (untrained) networks: two folds and the one on everybody.
    async fn model(&self, study: i64) -> i64 {
        use gazelab::learn::model::{Architecture, Layers};
        use gazelab::learn::network::{self, Network};
        let nets: Vec<Network> = (0..3)
            .map(|seed| Network {
                layers: Layers::new(Architecture::Lstm, 5, seed, &candle_core::Device::Cpu)
                    .unwrap(),
                mean: [0.0; 28],
                sd: [1.0; 28],
            })
            .collect();
        let bytes =
            network::save(&network::names(2).into_iter().zip(&nets).collect::<Vec<_>>()).unwrap();
        let new = gazelab::store::models::NewModel {
            study: gazelab::ids::StudyId(study),
            name: "m".into(),
            source: gazelab::store::models::ModelSource::Trained,
            architecture: Some(gazelab::learn::model::Architecture::Lstm),
            label_set: gazelab::gaze::labels::LabelSet::L5,
            job: None,
            dataset: None,
            config: None,
            result: None,
            spec: None,
            folds: 2,
            by: None,
        };
        let model = gazelab::store::models::create(&self.app.store, &new, &bytes)
            .await
            .unwrap();
        model.id.0
    }
}

#[tokio::test]
async fn every_route_admits_exactly_the_callers_it_promises() {
    let world = World::new().await;
    let shared = world.study(0).await;
    let table = route_table();
    assert!(
        table.len() > 30,
        "the route table lists the app's routes ({})",
        table.len()
    );
    let mut failures = Vec::new();
    let mut n = 1;
    for (method, template) in &table {
        if public(template) {
            continue;
        }
        let destructive = *method == Method::DELETE || template.ends_with("/delete");
        for (who, caller) in &world.callers {
            // Deleting uses fresh rows, so every caller finds something to delete.
            let fresh;
            let ids = if destructive {
                n += 1;
                fresh = world.study(n).await;
                &fresh
            } else {
                &shared
            };
            let token_id = match caller {
                Some(_) if template.contains("{token_id}") => {
                    let who_id: i64 = gazelab::on_db!(&world.app.store.db, |e| sqlx::query_scalar(
                        "SELECT id FROM users WHERE email = $1"
                    )
                    .bind(email_of(*who))
                    .fetch_one(e)
                    .await)
                    .unwrap();
                    gazelab::store::tokens::create(
                        &world.app.store.db,
                        gazelab::ids::UserId(who_id),
                        "x",
                    )
                    .await
                    .unwrap()
                    .0
                    .id
                    .0
                }
                _ => 1,
            };
            let path = template
                .replace("{study_id}", &ids.study.to_string())
                .replace("{participant_id}", &ids.participant.to_string())
                .replace("{video_id}", &ids.video.to_string())
                .replace("{annotation_id}", &ids.annotation.to_string())
                .replace("{recording_id}", &ids.recording.to_string())
                .replace("{questionnaire_id}", &ids.questionnaire.to_string())
                .replace("{user_id}", &ids.member.to_string())
                .replace("{dataset_id}", &ids.dataset.to_string())
                .replace("{job_id}", &ids.job.to_string())
                .replace("{model_id}", &ids.model.to_string())
                .replace("{token_id}", &token_id.to_string())
                .replace("{version}", "1");
            let is_api = path.starts_with("/api/");
            let response = match (caller, is_api) {
                (None, _) => {
                    let client = reqwest::Client::builder()
                        .redirect(reqwest::redirect::Policy::none())
                        .build()
                        .unwrap();
                    let request = client.request(method.clone(), world.app.url(&path));
                    if *method == Method::GET {
                        request
                    } else {
                        request.form(&[("x", "y")])
                    }
                    .send()
                    .await
                    .unwrap()
                }
                (Some((api, _)), true) => {
                    let request = api.request(method.clone(), &path);
                    if *method == Method::GET {
                        request
                    } else {
                        request.json(&json!({}))
                    }
                    .send()
                    .await
                    .unwrap()
                }
                (Some((_, browser)), false) => {
                    if *method == Method::GET {
                        browser.get(&path).await
                    } else {
                        browser.submit(&path, &[]).await
                    }
                }
            };
            let status = response.status();
            let to_login = response
                .headers()
                .get("location")
                .and_then(|l| l.to_str().ok())
                .is_some_and(|l| l.starts_with("/login?next="));
            let denied = matches!(
                status,
                StatusCode::UNAUTHORIZED | StatusCode::FORBIDDEN | StatusCode::NOT_FOUND
            ) || to_login;
            let expected = allowed(method, template, *who);
            if denied == expected {
                failures.push(format!(
                    "{method} {template} as {who:?}: {status} (expected {})",
                    if expected { "allowed" } else { "denied" }
                ));
            }
            if status.is_server_error() {
                failures.push(format!(
                    "{method} {template} as {who:?}: server error {status}"
                ));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} mismatches:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

fn email_of(who: Who) -> &'static str {
    match who {
        Who::Admin => "admin@lab.example",
        Who::Experimenter => "exp@lab.example",
        Who::Annotator => "ann@lab.example",
        Who::ForeignExperimenter => "exp-b@lab.example",
        Who::ForeignAnnotator => "ann-b@lab.example",
        Who::Anonymous => unreachable!("anonymous callers have no tokens"),
    }
}

/// Rows per table and the stored files: what a refused request must leave as it was.
/// Every table's row count and every stored file, once the jobs the world queued have ended:
/// the server's worker claims and fails them (a study of one participant) in its own time,
/// and its writes are not a refused request's.
async fn snapshot(app: &TestApp) -> (Vec<(String, i64)>, Vec<String>) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    loop {
        let open: i64 = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
            "SELECT COUNT(*) FROM jobs WHERE status IN ('queued', 'running')"
        )
        .fetch_one(e)
        .await)
        .unwrap();
        if open == 0 {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the world's jobs did not end"
        );
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    let tables = app.store.db.tables().await.unwrap();
    let mut counts = Vec::new();
    for table in tables {
        let n = app.count(&table).await;
        counts.push((table, n));
    }
    let mut files = app.stored_files();
    files.sort();
    (counts, files)
}

/// A request as the experimenter makes it: with her token (API) or her browser (pages).
enum Ask {
    Json(Method, String, serde_json::Value),
    Form(String, Vec<(&'static str, String)>),
    Page(String),
    Multipart(String, Vec<(&'static str, String)>),
}

/// Every route that takes a second id (in its path, query or body) is asked, by a member of
/// the study in its path, with an id of a study she is not a member of: each answers 404,
/// as if the row did not exist, and nothing changes anywhere.
#[tokio::test]
async fn a_second_id_from_another_study_is_not_found_and_changes_nothing() {
    let world = World::new().await;
    let mine = world.study(0).await;
    let (api, browser) = world
        .callers
        .iter()
        .find(|(w, _)| *w == Who::Experimenter)
        .and_then(|(_, c)| c.as_ref())
        .unwrap();
    let (stranger, _) = world
        .callers
        .iter()
        .find(|(w, _)| *w == Who::ForeignExperimenter)
        .and_then(|(_, c)| c.as_ref())
        .unwrap();
    let theirs = world.study_of(stranger, 1000).await;
    let (a, b) = (&mine, &theirs);
    let stranger_id: i64 = gazelab::on_db!(&world.app.store.db, |e| sqlx::query_scalar(
        "SELECT id FROM users WHERE email = $1"
    )
    .bind(email_of(Who::ForeignExperimenter))
    .fetch_one(e)
    .await)
    .unwrap();
    let two = |x: i64, y: i64| json!([{"name": "a", "label": "", "video_id": x}, {"name": "b", "label": "", "video_id": y}]);
    let asks = vec![
        Ask::Json(
            Method::POST,
            format!("/api/v1/studies/{}/datasets", a.study),
            json!({"name": "t", "spec": {"video_ids": [b.video]}}),
        ),
        Ask::Form(
            format!("/studies/{}/datasets", a.study),
            vec![
                ("name", "t".into()),
                ("video", b.video.to_string()),
                ("set", "L5".into()),
                ("step", "1".into()),
            ],
        ),
        Ask::Json(
            Method::GET,
            format!("/api/v1/studies/{}/datasets/{}", a.study, b.dataset),
            json!(null),
        ),
        Ask::Json(
            Method::DELETE,
            format!("/api/v1/studies/{}/datasets/{}", a.study, b.dataset),
            json!(null),
        ),
        Ask::Json(
            Method::GET,
            format!(
                "/api/v1/studies/{}/datasets/{}/export?file=csv",
                a.study, b.dataset
            ),
            json!(null),
        ),
        Ask::Page(format!("/studies/{}/datasets/{}", a.study, b.dataset)),
        Ask::Json(
            Method::POST,
            format!("/api/v1/studies/{}/jobs", a.study),
            json!({"dataset_id": b.dataset}),
        ),
        Ask::Form(
            format!("/studies/{}/jobs", a.study),
            vec![
                ("dataset_id", b.dataset.to_string()),
                ("architecture", "lstm".into()),
                ("preset", "quick".into()),
            ],
        ),
        Ask::Json(
            Method::DELETE,
            format!("/api/v1/studies/{}/members/{stranger_id}", a.study),
            json!(null),
        ),
        Ask::Form(
            format!("/studies/{}/members/{stranger_id}/delete", a.study),
            vec![],
        ),
        Ask::Json(
            Method::POST,
            format!("/api/v1/studies/{}/compare", a.study),
            json!({"a": {"video_id": b.video}}),
        ),
        Ask::Page(format!("/studies/{}/compare?a_video={}", a.study, b.video)),
        Ask::Page(format!(
            "/studies/{}/compare.csv?b_video={}",
            a.study, b.video
        )),
        Ask::Json(
            Method::GET,
            format!("/api/v1/models/{}/similarity?other={}", a.model, b.model),
            json!(null),
        ),
        Ask::Page(format!(
            "/studies/{}/models/compare?model={}&other={}",
            a.study, a.model, b.model
        )),
        Ask::Page(format!(
            "/studies/{}/models/compare?model={}&other={}",
            a.study, b.model, a.model
        )),
        Ask::Json(
            Method::GET,
            format!("/api/v1/models/{}/replay?video={}", a.model, b.video),
            json!(null),
        ),
        Ask::Page(format!("/models/{}/replay?video={}", a.model, b.video)),
        Ask::Json(
            Method::POST,
            format!("/api/v1/studies/{}/questionnaires", a.study),
            json!({"title": "T", "statements": [], "conditions": two(a.video, b.video)}),
        ),
        Ask::Form(
            format!("/studies/{}/questionnaires", a.study),
            vec![
                ("title", "T".into()),
                ("video_a", a.video.to_string()),
                ("video_b", b.video.to_string()),
            ],
        ),
        Ask::Form(
            format!("/questionnaires/{}/edit", a.questionnaire),
            vec![
                ("title", "T".into()),
                ("video_a", b.video.to_string()),
                ("video_b", a.video.to_string()),
            ],
        ),
        Ask::Multipart(
            "/api/v1/recordings".into(),
            vec![
                ("participant", a.participant.to_string()),
                ("video", b.video.to_string()),
            ],
        ),
        Ask::Multipart(
            "/api/v1/recordings".into(),
            vec![
                ("participant", b.participant.to_string()),
                ("video", a.video.to_string()),
            ],
        ),
        Ask::Multipart(
            "/api/v1/recordings".into(),
            vec![
                ("participant_code", "P1000".into()),
                ("video", b.video.to_string()),
            ],
        ),
        Ask::Multipart(
            "/api/v1/recordings".into(),
            vec![
                ("participant_code", "P0".into()),
                ("video", b.video.to_string()),
            ],
        ),
        Ask::Multipart(
            "/api/v1/models".into(),
            vec![
                ("study_id", b.study.to_string()),
                ("label_set", "L5".into()),
            ],
        ),
        Ask::Json(
            Method::GET,
            format!(
                "/api/v1/videos/{}/scene?annotation={}",
                a.video, b.annotation
            ),
            json!(null),
        ),
        Ask::Json(
            Method::PUT,
            format!(
                "/api/v1/videos/{}/scene?annotation={}",
                a.video, b.annotation
            ),
            json!({"version": 1, "scene": {"tracks": []}}),
        ),
        Ask::Json(
            Method::PATCH,
            format!(
                "/api/v1/videos/{}/scene?annotation={}",
                a.video, b.annotation
            ),
            json!({"version": 1, "edits": []}),
        ),
        Ask::Json(
            Method::GET,
            format!(
                "/api/v1/videos/{}/scene/versions?annotation={}",
                a.video, b.annotation
            ),
            json!(null),
        ),
        Ask::Json(
            Method::POST,
            format!("/api/v1/videos/{}/annotations", a.video),
            json!({"from": b.annotation}),
        ),
        Ask::Form(
            format!("/videos/{}/annotations", a.video),
            vec![("from", b.annotation.to_string())],
        ),
        Ask::Json(
            Method::POST,
            format!(
                "/api/v1/videos/{}/annotations/{}/reference",
                a.video, b.annotation
            ),
            json!(null),
        ),
        Ask::Form(
            format!("/videos/{}/annotations/{}/reference", a.video, b.annotation),
            vec![],
        ),
        Ask::Json(
            Method::GET,
            format!(
                "/api/v1/videos/{}/annotations/agreement?a={}&b={}",
                a.video, a.annotation, b.annotation
            ),
            json!(null),
        ),
        Ask::Page(format!(
            "/videos/{}/agreement?a={}&b={}",
            a.video, b.annotation, a.annotation
        )),
        Ask::Page(format!(
            "/videos/{}/annotate?annotation={}",
            a.video, b.annotation
        )),
        Ask::Page(format!(
            "/videos/{}/annotate?annotation={}&compare={}",
            a.video, a.annotation, b.annotation
        )),
        Ask::Json(
            Method::POST,
            format!("/api/v1/studies/{}/assignments", a.study),
            json!({"video_id": b.video, "email": "ann@lab.example"}),
        ),
        Ask::Form(
            format!("/studies/{}/assignments", a.study),
            vec![
                ("video_id", b.video.to_string()),
                ("user_id", a.member.to_string()),
            ],
        ),
        Ask::Json(
            Method::PATCH,
            format!("/api/v1/videos/{}/assignments/{}", a.video, b.member),
            json!({"state": "reviewed"}),
        ),
        Ask::Json(
            Method::POST,
            "/api/v1/tokens".into(),
            json!({"name": "r", "scope": "inference", "studies": [b.study]}),
        ),
        Ask::Form(
            "/tokens".into(),
            vec![
                ("name", "r".into()),
                ("scope", "inference".into()),
                ("study", b.study.to_string()),
            ],
        ),
    ];
    let before = snapshot(&world.app).await;
    let mut failures = Vec::new();
    for ask in asks {
        let (what, response) = match ask {
            Ask::Json(method, path, body) => {
                let what = format!("{method} {path}");
                // Tokens are made from the browser session.
                let request = if path == "/api/v1/tokens" {
                    browser
                        .client
                        .request(method.clone(), browser.url(&path))
                        .header("x-csrf-token", &browser.csrf)
                } else {
                    api.request(method.clone(), &path)
                };
                let request = if body.is_null() {
                    request
                } else {
                    request.json(&body)
                };
                (what, request.send().await.unwrap())
            }
            Ask::Form(path, fields) => {
                let fields: Vec<(&str, &str)> =
                    fields.iter().map(|(k, v)| (*k, v.as_str())).collect();
                (
                    format!("POST {path} (form)"),
                    browser.submit(&path, &fields).await,
                )
            }
            Ask::Page(path) => (format!("GET {path} (page)"), browser.get(&path).await),
            Ask::Multipart(path, fields) => {
                let mut form = reqwest::multipart::Form::new();
                for (k, v) in &fields {
                    form = form.text(*k, v.clone());
                }
                let form = form.part(
                    "file",
                    reqwest::multipart::Part::bytes(b"x".to_vec()).file_name("x.asc"),
                );
                let response = api
                    .request(Method::POST, &path)
                    .multipart(form)
                    .send()
                    .await
                    .unwrap();
                (format!("POST {path} {fields:?}"), response)
            }
        };
        if response.status() != StatusCode::NOT_FOUND {
            let status = response.status();
            let body = response.text().await.unwrap_or_default();
            failures.push(format!(
                "{what}: {status} {}",
                body.chars().take(200).collect::<String>()
            ));
        }
    }
    assert!(failures.is_empty(), "not 404:\n{}", failures.join("\n"));
    assert_eq!(
        snapshot(&world.app).await,
        before,
        "a refused request changed something"
    );
}

/// The routes anyone may call: the questionnaire's pages answer only for a published
/// questionnaire and never with a server error, `/login` and `/logout` behave for anyone.
#[tokio::test]
async fn the_public_routes_answer_anyone_and_reveal_nothing_unpublished() {
    let world = World::new().await;
    let ids = world.study(0).await;
    let anonymous = crate::helpers::browser_client();
    let (_, browser) = world.callers[2].1.as_ref().unwrap();
    let (_, draft) = world
        .owner
        .get(&format!("/api/v1/questionnaires/{}", ids.questionnaire))
        .await;
    let draft_slug = draft["slug"]
        .as_str()
        .unwrap_or("no-such-questionnaire")
        .to_owned();
    let q_routes: Vec<_> = route_table()
        .into_iter()
        .filter(|(_, t)| t.starts_with("/q/"))
        .collect();
    assert!(q_routes.len() >= 5, "{q_routes:?}");
    for slug in [draft_slug.as_str(), "no-such-questionnaire"] {
        for (method, template) in &q_routes {
            let path = template.replace("{slug}", slug);
            let anonymous = anonymous.request(method.clone(), world.app.url(&path));
            let (as_anyone, as_member) = if *method == Method::GET {
                (anonymous.send().await.unwrap(), browser.get(&path).await)
            } else {
                (
                    anonymous.form(&[("x", "y")]).send().await.unwrap(),
                    browser.submit(&path, &[("x", "y")]).await,
                )
            };
            for response in [as_anyone, as_member] {
                assert_eq!(
                    response.status(),
                    StatusCode::NOT_FOUND,
                    "{method} {template} with {slug}"
                );
            }
        }
    }
    // Published: its first page answers anyone; the steps want a respondent's cookie.
    let (status, published) = world
        .owner
        .post(
            &format!("/api/v1/questionnaires/{}/publish", ids.questionnaire),
            json!({}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{published}");
    let slug = published["slug"].as_str().unwrap();
    for (method, template) in &q_routes {
        let url = world.app.url(&template.replace("{slug}", slug));
        // A fresh client each time: starting makes a respondent, whose cookie would let
        // the later steps in.
        let request = crate::helpers::browser_client().request(method.clone(), &url);
        let request = if *method == Method::GET {
            request
        } else {
            request.form(&[("x", "y")])
        };
        let status = request.send().await.unwrap().status();
        assert!(!status.is_server_error(), "{method} {template}: {status}");
        if template == "/q/{slug}" {
            assert_eq!(status, StatusCode::OK);
        } else if template != "/q/{slug}/start" {
            assert!(
                !status.is_success(),
                "{method} {template} without a respondent: {status}"
            );
        }
    }

    // /login answers anyone; a wrong password is a 401.
    let login = anonymous.get(world.app.url("/login")).send().await.unwrap();
    assert_eq!(login.status(), StatusCode::OK);
    let wrong = anonymous
        .post(world.app.url("/login"))
        .form(&[("email", "exp@lab.example"), ("password", "wrong")])
        .send()
        .await
        .unwrap();
    assert_eq!(wrong.status(), StatusCode::UNAUTHORIZED);
    // /logout: without a session it only sends to the login form; with one, it needs the
    // form's token, then ends the session.
    let out = anonymous
        .post(world.app.url("/logout"))
        .send()
        .await
        .unwrap();
    assert_eq!(out.status(), StatusCode::SEE_OTHER);
    let forged = browser
        .client
        .post(browser.url("/logout"))
        .send()
        .await
        .unwrap();
    assert_eq!(forged.status(), StatusCode::FORBIDDEN);
    assert_eq!(browser.get("/api/v1/me").await.status(), StatusCode::OK);
    assert_eq!(
        browser.submit("/logout", &[]).await.status(),
        StatusCode::SEE_OTHER
    );
    assert_eq!(
        browser.get("/api/v1/me").await.status(),
        StatusCode::UNAUTHORIZED
    );
}
