//! Credentials that can be contained: token scopes and expiry, no token made with a token,
//! admins disabling, demoting, resetting and revoking accounts (page, API and shell), open
//! streams ending when their credential goes, and sessions ending when idle.

use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use gazelab::account::Role;
use reqwest::StatusCode;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::{Message, client::IntoClientRequest};

use crate::helpers::{Api, Browser, TestApp, between, message, spawn_app, spawn_app_with};

/// Makes a token from the browser session, as the tokens page's script would.
async fn token_of(browser: &Browser, body: Value) -> (StatusCode, Value) {
    crate::helpers::json(
        browser
            .client
            .post(browser.url("/api/v1/tokens"))
            .header("x-csrf-token", &browser.csrf)
            .json(&body)
            .send()
            .await
            .unwrap(),
    )
    .await
}

/// A study of `api`'s user with one external model; the study's and the model's ids.
async fn study_with_model(api: &Api, name: &str) -> (i64, i64) {
    let (_, study) = api.post("/api/v1/studies", json!({"name": name})).await;
    let study = study["id"].as_i64().unwrap();
    let (status, model) =
        crate::inference::register(api, study, "L5", crate::inference::foreign(5, 2).0).await;
    assert_eq!(status, StatusCode::CREATED, "{model}");
    (study, model["id"].as_i64().unwrap())
}

fn window() -> Value {
    json!({"windows": [vec![vec![0.5f32; 28]; 30]]})
}

/// Opens the model's stream with `token`.
async fn open_stream(
    app: &TestApp,
    model: i64,
    token: &str,
) -> tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>> {
    let mut request = app
        .url(&format!("/api/v1/models/{model}/stream"))
        .replacen("http", "ws", 1)
        .into_client_request()
        .unwrap();
    request
        .headers_mut()
        .insert("authorization", format!("Bearer {token}").parse().unwrap());
    tokio_tungstenite::connect_async(request).await.unwrap().0
}

#[tokio::test]
async fn an_inference_token_reaches_only_the_models_of_its_studies_and_nothing_else() {
    let app = spawn_app().await;
    let (full, _) = app.experimenter_study().await;
    let (mine, model) = study_with_model(&full, "Robot study").await;
    let (_, other_model) = study_with_model(&full, "Another study").await;
    let browser = app.login("ada@lab.example").await;

    // What may not be asked for.
    let (status, body) = token_of(&browser, json!({"name": "r", "scope": "inference"})).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    let (status, body) = token_of(&browser, json!({"name": "r", "studies": [mine]})).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    // A study Ada is not a member of is not found.
    let admin = app.add_user("root@lab.example", Role::Admin).await;
    let (_, foreign) = app
        .api_as(&admin)
        .await
        .post("/api/v1/studies", json!({"name": "Not Ada's"}))
        .await;
    let (status, body) = token_of(
        &browser,
        json!({"name": "r", "scope": "inference", "studies": [foreign["id"]]}),
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{body}");
    let (status, body) = token_of(
        &browser,
        json!({"name": "r", "scope": "inference", "studies": [mine], "expires_in_days": 0}),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    // A token cannot make another, whatever its scope.
    let (status, body) = full.post("/api/v1/tokens", json!({"name": "more"})).await;
    assert_eq!(status, StatusCode::FORBIDDEN, "{body}");
    assert!(message(&body).contains("not with an API token"), "{body}");

    let (status, made) = token_of(
        &browser,
        json!({"name": "Nao", "scope": "inference", "studies": [mine], "expires_in_days": 30}),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{made}");
    assert_eq!(made["token"]["scope"], "inference");
    assert_eq!(made["token"]["studies"], json!([mine]));
    let in_30_days = gazelab::store::now() + 30 * 86_400;
    assert!((made["token"]["expires_at"].as_i64().unwrap() - in_30_days).abs() < 60);
    let robot = Api::with_token(&app.base, made["secret"].as_str().unwrap());

    // The models of its study: download, predict, stream.
    let (status, answer) = robot
        .post(&format!("/api/v1/models/{model}/predict"), window())
        .await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    let onnx = robot
        .request(
            reqwest::Method::GET,
            &format!("/api/v1/models/{model}/onnx"),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(onnx.status(), StatusCode::OK);
    let mut socket = open_stream(&app, model, robot.token()).await;
    socket
        .send(Message::Text(
            json!({"features": vec![0.0f32; 28]}).to_string().into(),
        ))
        .await
        .unwrap();
    let reply = socket.next().await.unwrap().unwrap();
    assert!(reply.to_text().unwrap().contains("warming_up"), "{reply}");
    socket.close(None).await.unwrap();

    // Another study's model does not exist for it; nothing else is reachable.
    let (status, _) = robot
        .post(&format!("/api/v1/models/{other_model}/predict"), window())
        .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    for path in [
        "/api/v1/me".to_owned(),
        "/api/v1/studies".to_owned(),
        format!("/api/v1/studies/{mine}"),
        format!("/api/v1/models/{model}"),
        format!("/api/v1/models/{model}/weights"),
        "/api/v1/tokens".to_owned(),
    ] {
        let (status, body) = robot.get(&path).await;
        assert_eq!(status, StatusCode::FORBIDDEN, "{path}: {body}");
        assert!(message(&body).contains("for inference"), "{body}");
    }
    assert_eq!(
        robot.delete(&format!("/api/v1/studies/{mine}")).await,
        StatusCode::FORBIDDEN
    );
    let (status, _) = robot.post("/api/v1/tokens", json!({"name": "more"})).await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    assert_eq!(app.count("studies").await, 4, "nothing was deleted");

    // The tokens page shows the scope, the study and the expiry.
    let page = browser.get("/tokens").await.text().await.unwrap();
    let row = between(&page, "<td>Nao</td>", "</tr>");
    assert!(row.contains("inference: Robot study"), "{row}");
    let day = time::OffsetDateTime::from_unix_timestamp(in_30_days)
        .unwrap()
        .date()
        .to_string();
    assert!(row.contains(&day), "{row}");

    // Expired: refused with the reason.
    gazelab::on_db!(&app.store.db, |e| sqlx::query(
        "UPDATE api_tokens SET expires_at = $1 WHERE name = 'Nao'"
    )
    .bind(gazelab::store::now() - 1)
    .execute(e)
    .await
    .map(gazelab::store::Done::from))
    .unwrap();
    let (status, body) = robot
        .post(&format!("/api/v1/models/{model}/predict"), window())
        .await;
    assert_eq!(status, StatusCode::UNAUTHORIZED, "{body}");
    assert!(message(&body).contains("expired"), "{body}");
}

#[tokio::test]
async fn the_tokens_page_makes_an_inference_token_for_ticked_studies() {
    let app = spawn_app().await;
    let (_, study) = app.experimenter_study().await;
    let browser = app.login("ada@lab.example").await;
    let study = study.to_string();
    let page = browser
        .submit(
            "/tokens",
            &[
                ("name", "Pepper"),
                ("scope", "inference"),
                ("study", &study),
                ("expires_in_days", "90"),
            ],
        )
        .await;
    assert_eq!(page.status(), StatusCode::CREATED);
    let html = page.text().await.unwrap();
    assert!(html.contains(r#"<code id="new-token""#));
    let (scope, studies): (String, i64) = gazelab::on_db!(&app.store.db, |e| sqlx::query_as(
        "SELECT t.scope, (SELECT count(*) FROM api_token_studies s WHERE s.token_id = t.id) FROM api_tokens t WHERE t.name = 'Pepper'",
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!((scope.as_str(), studies), ("inference", 1));
    // Without a study ticked: the reason, and no token.
    let page = browser
        .submit("/tokens", &[("name", "Nobody's"), ("scope", "inference")])
        .await;
    assert_eq!(page.status(), StatusCode::UNPROCESSABLE_ENTITY);
    assert!(page.text().await.unwrap().contains("name the studies"));
}

/// Reads a WebSocket until it is closed; the close frame's code and reason.
async fn closed(
    socket: &mut tokio_tungstenite::WebSocketStream<
        tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>,
    >,
) -> Option<(u16, String)> {
    while let Some(message) = socket.next().await {
        if let Message::Close(frame) = message.ok()? {
            return frame.map(|f| (u16::from(f.code), f.reason.to_string()));
        }
    }
    None
}

#[tokio::test]
async fn a_robots_stream_ends_when_its_token_is_revoked() {
    let app = spawn_app().await;
    let (full, _) = app.experimenter_study().await;
    let (mine, model) = study_with_model(&full, "Robot study").await;
    let browser = app.login("ada@lab.example").await;
    let (_, made) = token_of(
        &browser,
        json!({"name": "Nao", "scope": "inference", "studies": [mine]}),
    )
    .await;
    let mut socket = open_stream(&app, model, made["secret"].as_str().unwrap()).await;
    socket
        .send(Message::Text(
            json!({"features": vec![0.0f32; 28]}).to_string().into(),
        ))
        .await
        .unwrap();
    socket.next().await.unwrap().unwrap();
    let revoked = Instant::now();
    let id = made["token"]["id"].as_i64().unwrap();
    let gone = browser
        .client
        .delete(browser.url(&format!("/api/v1/tokens/{id}")))
        .header("x-csrf-token", &browser.csrf)
        .send()
        .await
        .unwrap();
    assert_eq!(gone.status(), StatusCode::NO_CONTENT);
    let (code, reason) = tokio::time::timeout(Duration::from_secs(5), closed(&mut socket))
        .await
        .expect("the stream ends at once")
        .expect("with a close frame");
    assert_eq!(code, 1008);
    assert!(reason.contains("revoked"), "{reason}");
    assert!(revoked.elapsed() < Duration::from_secs(5));
}

/// Reads a job's event stream until it ends; whether it did within `limit`.
async fn ends_within(mut events: reqwest::Response, limit: Duration) -> bool {
    tokio::time::timeout(limit, async {
        while let Ok(Some(_)) = events.chunk().await {}
    })
    .await
    .is_ok()
}

#[tokio::test]
async fn an_admin_disables_an_account_and_its_sessions_tokens_and_streams_stop() {
    let app = spawn_app_with(|c| c.workers = 0).await;
    let (study, admin) = app.demo().await;
    let (_, datasets) = admin
        .post(
            &format!("/api/v1/studies/{study}/datasets/paper"),
            json!({}),
        )
        .await;
    let ada = app.add_user("ada@lab.example", Role::Experimenter).await;
    let (status, _) = admin
        .post(
            &format!("/api/v1/studies/{study}/members"),
            json!({"email": "ada@lab.example"}),
        )
        .await;
    assert!(status.is_success(), "{status}");
    let (status, job) = admin
        .post(
            &format!("/api/v1/studies/{study}/jobs"),
            json!({"dataset_id": datasets[0]["id"], "config": crate::jobs::small(1, 40)}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{job}");
    let job = job["id"].as_i64().unwrap();
    let ada_browser = app.login("ada@lab.example").await;
    let ada_api = app.api_as(&ada).await;
    // Ada watches the queued job's progress (it stays queued: no workers).
    let mut events = ada_browser.get(&format!("/api/v1/jobs/{job}/events")).await;
    assert_eq!(events.status(), StatusCode::OK);
    assert!(events.chunk().await.unwrap().is_some(), "a first event");

    let admin_browser = app
        .try_login(gazelab::demo::DEMO_EMAIL, gazelab::demo::DEMO_PASSWORD)
        .await
        .unwrap();
    let page = admin_browser.get("/users").await.text().await.unwrap();
    assert!(between(&page, r#"data-email="ada@lab.example""#, "</tr>").contains("active"));
    let done = admin_browser
        .submit(&format!("/users/{}", ada.id), &[("action", "disable")])
        .await;
    assert_eq!(done.status(), StatusCode::SEE_OTHER);
    assert!(
        ends_within(events, Duration::from_secs(5)).await,
        "the stream ended"
    );
    // Signed out, the token stopped, and the right password says why it is refused.
    let me = ada_browser.get("/api/v1/me").await;
    assert_eq!(me.status(), StatusCode::UNAUTHORIZED);
    let (status, body) = ada_api.get("/api/v1/me").await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    assert!(message(&body).contains("disabled"), "{body}");
    let refused = app
        .try_login("ada@lab.example", crate::helpers::PASSWORD)
        .await
        .err()
        .expect("refused");
    assert_eq!(refused.status(), StatusCode::FORBIDDEN);
    assert!(refused.text().await.unwrap().contains("disabled"));
    let page = admin_browser.get("/users").await.text().await.unwrap();
    let row = between(&page, r#"data-email="ada@lab.example""#, "</tr>");
    assert!(row.contains("disabled") && row.contains("Enable"), "{row}");

    // Enabled again: the token works again.
    let done = admin_browser
        .submit(&format!("/users/{}", ada.id), &[("action", "enable")])
        .await;
    assert_eq!(done.status(), StatusCode::SEE_OTHER);
    assert_eq!(ada_api.get("/api/v1/me").await.0, StatusCode::OK);

    // Demoted to annotator: may no longer make studies.
    let done = admin_browser
        .submit(
            &format!("/users/{}", ada.id),
            &[("action", "role"), ("role", "annotator")],
        )
        .await;
    assert_eq!(done.status(), StatusCode::SEE_OTHER);
    let (status, _) = ada_api.post("/api/v1/studies", json!({"name": "x"})).await;
    assert_eq!(status, StatusCode::FORBIDDEN);

    // A new password, shown once; the old one stops working.
    let page = admin_browser
        .submit(&format!("/users/{}/password", ada.id), &[])
        .await;
    assert_eq!(page.status(), StatusCode::OK);
    let html = page.text().await.unwrap();
    let password = between(
        &html,
        r#"<code id="new-password" class="secret">"#,
        "</code>",
    );
    assert!(password.len() >= 10);
    assert!(
        app.try_login("ada@lab.example", crate::helpers::PASSWORD)
            .await
            .is_err()
    );
    let again = app.try_login("ada@lab.example", password).await;
    assert!(again.is_ok(), "the new password signs in");

    // Revoked: every session and token gone.
    let done = admin_browser
        .submit(&format!("/users/{}", ada.id), &[("action", "revoke")])
        .await;
    assert_eq!(done.status(), StatusCode::SEE_OTHER);
    let (sessions, tokens): (i64, i64) = gazelab::on_db!(&app.store.db, |e| sqlx::query_as(
        "SELECT (SELECT count(*) FROM sessions WHERE user_id = $1), (SELECT count(*) FROM api_tokens WHERE user_id = $1)",
    )
    .bind(ada.id)
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!((sessions, tokens), (0, 0));
    assert_eq!(ada_api.get("/api/v1/me").await.0, StatusCode::UNAUTHORIZED);

    // The last admin who can sign in stays one.
    let (_, me) = admin.get("/api/v1/me").await;
    let page = admin_browser
        .submit(&format!("/users/{}", me["id"]), &[("action", "disable")])
        .await;
    assert_eq!(page.status(), StatusCode::CONFLICT);
    assert!(page.text().await.unwrap().contains("last admin"));
    let (status, body) = crate::helpers::json(
        admin
            .request(
                reqwest::Method::PATCH,
                &format!("/api/v1/users/{}", me["id"]),
            )
            .json(&json!({"role": "experimenter"}))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");

    // An admin's token cannot make a way in either: no account with a known password, no
    // new password.
    let (status, body) = admin
        .post(
            "/api/v1/users",
            json!({"email": "mine@lab.example", "role": "admin", "password": "a password I know"}),
        )
        .await;
    assert_eq!(status, StatusCode::FORBIDDEN, "{body}");
    let (status, body) = admin
        .post(&format!("/api/v1/users/{}/password", me["id"]), json!({}))
        .await;
    assert_eq!(status, StatusCode::FORBIDDEN, "{body}");
    // Nor through the pages' forms, which a token could post to as well.
    for path in ["/users".to_owned(), format!("/users/{}/password", me["id"])] {
        let response = admin
            .request(reqwest::Method::POST, &path)
            .form(&[("email", "page@lab.example"), ("role", "admin")])
            .send()
            .await
            .unwrap();
        assert_eq!(response.status(), StatusCode::FORBIDDEN, "{path}");
    }
    // The demo's admin and annotator, and Ada.
    assert_eq!(app.count("users").await, 3, "no account was made");
}

#[tokio::test]
async fn a_session_ends_after_its_idle_time() {
    let app = spawn_app_with(|c| c.session_idle_minutes = 30).await;
    app.add_user("ada@lab.example", Role::Experimenter).await;
    let browser = app.login("ada@lab.example").await;
    assert_eq!(browser.get("/api/v1/me").await.status(), StatusCode::OK);
    // 29 minutes without a request: still signed in (and the use is noted).
    let back = async |minutes: i64| {
        gazelab::on_db!(&app.store.db, |e| sqlx::query(
            "UPDATE sessions SET last_seen_at = $1"
        )
        .bind(gazelab::store::now() - minutes * 60)
        .execute(e)
        .await
        .map(gazelab::store::Done::from))
    };
    back(29).await.unwrap();
    assert_eq!(browser.get("/api/v1/me").await.status(), StatusCode::OK);
    let seen: i64 = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT last_seen_at FROM sessions"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert!(
        gazelab::store::now() - seen < 60,
        "the request counted as use"
    );
    // 31 minutes: signed out, and a page sends the user to the login form.
    back(31).await.unwrap();
    assert_eq!(
        browser.get("/api/v1/me").await.status(),
        StatusCode::UNAUTHORIZED
    );
    let page = browser.get("/").await;
    assert_eq!(page.status(), StatusCode::SEE_OTHER);
    assert!(
        page.headers()["location"]
            .to_str()
            .unwrap()
            .starts_with("/login")
    );
}
