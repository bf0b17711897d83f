//! Logging in, sessions, CSRF and API tokens.

use gazelab::account::Role;
use gazelab::demo;
use reqwest::StatusCode;

use crate::helpers::{Api, PASSWORD, between, spawn_app, spawn_app_with};

#[tokio::test]
async fn a_user_logs_in_sees_their_name_and_logs_out() {
    let app = spawn_app().await;
    app.add_user("ada@lab.example", Role::Experimenter).await;
    let browser = app.login("Ada@Lab.example").await;
    let home = browser.get("/").await.text().await.unwrap();
    assert!(
        home.contains("ada@lab.example"),
        "the header names the user"
    );

    let out = browser.submit("/logout", &[]).await;
    assert_eq!(out.status(), StatusCode::SEE_OTHER);
    let after = browser.get("/").await;
    assert_eq!(after.status(), StatusCode::SEE_OTHER);
    assert_eq!(after.headers()["location"], "/login?next=%2F");
    assert_eq!(
        app.count("sessions").await,
        0,
        "logging out ends the session on the server"
    );
}

#[tokio::test]
async fn the_session_cookie_is_http_only_lax_and_secure_when_configured() {
    for secure in [false, true] {
        let app = spawn_app_with(|c| c.secure_cookies = secure).await;
        app.add_user("ada@lab.example", Role::Admin).await;
        let response = reqwest::Client::builder()
            .redirect(reqwest::redirect::Policy::none())
            .build()
            .unwrap()
            .post(app.url("/login"))
            .form(&[("email", "ada@lab.example"), ("password", PASSWORD)])
            .send()
            .await
            .unwrap();
        let cookie = response.headers()["set-cookie"]
            .to_str()
            .unwrap()
            .to_owned();
        assert!(cookie.starts_with("gazelab_session="));
        assert!(
            cookie.contains("HttpOnly") && cookie.contains("SameSite=Lax"),
            "{cookie}"
        );
        assert_eq!(cookie.contains("Secure"), secure, "{cookie}");
        let stored: String = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
            "SELECT id_hash FROM sessions"
        )
        .fetch_one(e)
        .await)
        .unwrap();
        let value = between(&cookie, "gazelab_session=", ";");
        assert_ne!(stored, value, "only a hash of the cookie is stored");
    }
}

#[tokio::test]
async fn a_wrong_password_is_refused_and_repeated_failures_lock_the_account_for_a_while() {
    let app = spawn_app_with(|c| c.login_attempts = 3).await;
    app.add_user("ada@lab.example", Role::Experimenter).await;
    for _ in 0..3 {
        let refused = app
            .try_login("ada@lab.example", "not the password")
            .await
            .err()
            .expect("refused");
        assert_eq!(refused.status(), StatusCode::UNAUTHORIZED);
        assert!(
            refused
                .text()
                .await
                .unwrap()
                .contains("Wrong e-mail address or password.")
        );
    }
    let locked = app
        .try_login("ada@lab.example", PASSWORD)
        .await
        .err()
        .expect("locked");
    assert_eq!(locked.status(), StatusCode::TOO_MANY_REQUESTS);
    assert!(
        locked
            .text()
            .await
            .unwrap()
            .contains("Try again in 15 minute(s)")
    );
    assert_eq!(app.count("sessions").await, 0);
}

#[tokio::test]
async fn after_login_the_user_returns_to_the_page_they_asked_for_but_never_to_another_site() {
    let app = spawn_app().await;
    app.add_user("ada@lab.example", Role::Admin).await;
    let client = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap();
    for (next, expected) in [
        ("/tokens", "/tokens"),
        ("/studies/1?tab=videos#top", "/studies/1?tab=videos#top"),
        ("//evil.example/", "/"),
        ("https://evil.example/", "/"),
        // Browsers drop the tab (or line break) and read `\` as `/`: `//evil.example`.
        ("/\t/evil.example", "/"),
        ("/\n/evil.example", "/"),
        ("/\\evil.example", "/"),
        (" //evil.example", "/"),
        ("\u{0}//evil.example", "/"),
    ] {
        let response = client
            .post(app.url("/login"))
            .form(&[
                ("email", "ada@lab.example"),
                ("password", PASSWORD),
                ("next", next),
            ])
            .send()
            .await
            .unwrap();
        assert_eq!(response.headers()["location"], expected, "next={next:?}");
    }
    // The login page of a signed-in user redirects by the same rule.
    let browser = app.login("ada@lab.example").await;
    let page = browser.get("/login?next=/%09/evil.example").await;
    assert_eq!(page.headers()["location"], "/");
}

#[tokio::test]
async fn a_form_post_without_the_csrf_token_is_refused_and_changes_nothing() {
    let app = spawn_app().await;
    app.add_user("ada@lab.example", Role::Experimenter).await;
    let browser = app.login("ada@lab.example").await;
    let forged = browser
        .client
        .post(app.url("/studies"))
        .form(&[("name", "Forged")])
        .send()
        .await
        .unwrap();
    assert_eq!(forged.status(), StatusCode::FORBIDDEN);
    assert!(forged.text().await.unwrap().contains("security token"));
    let wrong = browser
        .client
        .post(app.url("/studies"))
        .form(&[("name", "Forged"), ("_csrf", "0")])
        .send()
        .await
        .unwrap();
    assert_eq!(wrong.status(), StatusCode::FORBIDDEN);
    let json = browser
        .client
        .post(app.url("/api/v1/studies"))
        .json(&serde_json::json!({"name": "Forged"}))
        .send()
        .await
        .unwrap();
    assert_eq!(
        json.status(),
        StatusCode::FORBIDDEN,
        "cookie-authenticated API calls need the header too"
    );
    assert_eq!(app.count("studies").await, 0);

    let real = browser.submit("/studies", &[("name", "Real")]).await;
    assert_eq!(real.status(), StatusCode::SEE_OTHER);
    assert_eq!(app.count("studies").await, 1);
}

/// A multipart form (a file upload) carries the token as its first field, never in the
/// URL: in the query it is not accepted, as a later field it is not looked for, and a
/// wrong one is refused; the page's own form works.
#[tokio::test]
async fn a_multipart_form_carries_its_csrf_token_first_and_never_in_the_url() {
    let app = spawn_app().await;
    let (_, study) = app.experimenter_study().await;
    let browser = app.login("ada@lab.example").await;
    let form_page = browser
        .get(&format!("/studies/{study}/videos/new"))
        .await
        .text()
        .await
        .unwrap();
    assert!(
        !form_page.contains("_csrf="),
        "no token in any URL of the page"
    );
    let form = |first: Option<&str>, last: Option<&str>| {
        let mut form = reqwest::multipart::Form::new();
        if let Some(token) = first {
            form = form.text("_csrf", token.to_owned());
        }
        form = form.text("kind", "animation").part(
            "file",
            reqwest::multipart::Part::bytes(crate::helpers::fixture_video())
                .file_name("a.mp4")
                .mime_str("video/mp4")
                .unwrap(),
        );
        if let Some(token) = last {
            form = form.text("_csrf", token.to_owned());
        }
        form
    };
    let csrf = browser.csrf.clone();
    let post = |path: String, form: reqwest::multipart::Form| {
        browser
            .client
            .post(browser.url(&path))
            .multipart(form)
            .send()
    };
    let path = format!("/studies/{study}/videos");
    for (what, path, form) in [
        (
            "in the URL",
            format!("{path}?_csrf={csrf}"),
            form(None, None),
        ),
        ("after the file", path.clone(), form(None, Some(&csrf))),
        ("wrong", path.clone(), form(Some("0"), None)),
    ] {
        let refused = post(path, form).await.unwrap();
        assert_eq!(refused.status(), StatusCode::FORBIDDEN, "{what}");
        assert!(refused.text().await.unwrap().contains("security token"));
    }
    assert_eq!(app.count("videos").await, 0);
    let taken = post(path, form(Some(&csrf), None)).await.unwrap();
    assert_eq!(taken.status(), StatusCode::SEE_OTHER);
    assert_eq!(app.count("videos").await, 1);
}

#[tokio::test]
async fn an_api_token_is_shown_once_stored_hashed_and_stops_working_when_revoked() {
    let app = spawn_app().await;
    app.add_user("robot-owner@lab.example", Role::Experimenter)
        .await;
    let browser = app.login("robot-owner@lab.example").await;
    let page = browser.submit("/tokens", &[("name", "Nao robot")]).await;
    assert_eq!(page.status(), StatusCode::CREATED);
    let html = page.text().await.unwrap();
    let secret = between(&html, r#"<code id="new-token" class="secret">"#, "</code>").to_owned();
    assert!(secret.starts_with("glb_"));

    let listing = browser.get("/tokens").await.text().await.unwrap();
    assert!(
        listing.contains("Nao robot") && !listing.contains(&secret),
        "the list never shows the token again"
    );
    let hashes: Vec<String> = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT token_hash FROM api_tokens"
    )
    .fetch_all(e)
    .await)
    .unwrap();
    assert!(!hashes.contains(&secret));

    let robot = Api::with_token(&app.base, &secret);
    let (status, me) = robot.get("/api/v1/me").await;
    assert_eq!(
        (status, me["email"].as_str()),
        (StatusCode::OK, Some("robot-owner@lab.example"))
    );

    let id: i64 = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT id FROM api_tokens"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!(
        browser
            .submit(&format!("/tokens/{id}/delete"), &[])
            .await
            .status(),
        StatusCode::SEE_OTHER
    );
    let (status, body) = robot.get("/api/v1/me").await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    assert_eq!(body["error"]["code"], "bad_token");
}

#[tokio::test]
async fn api_calls_without_credentials_get_a_json_401() {
    let app = spawn_app().await;
    let response = reqwest::get(app.url("/api/v1/studies")).await.unwrap();
    assert_eq!(response.status(), StatusCode::UNAUTHORIZED);
    let body: serde_json::Value = response.json().await.unwrap();
    assert_eq!(body["error"]["code"], "unauthenticated");
}

#[tokio::test]
async fn the_demo_seed_makes_a_login_and_a_study_and_is_idempotent() {
    let app = spawn_app().await;
    let first = demo::seed(&app.store).await.unwrap();
    let second = demo::seed(&app.store).await.unwrap();
    assert_eq!(first, second);
    assert_eq!(
        (
            app.count("studies").await,
            app.count("participants").await,
            app.count("videos").await,
            app.count("recordings").await,
            app.count("annotations").await,
            app.count("assignments").await,
            app.count("responses").await
        ),
        (1, 24, 4, 48, 3, 2, 60),
        "two references and the demo annotator's own annotation of the animation"
    );
    let browser = app
        .try_login(demo::DEMO_EMAIL, demo::DEMO_PASSWORD)
        .await
        .expect("the printed login works");
    let study = browser
        .get(&format!("/studies/{first}"))
        .await
        .text()
        .await
        .unwrap();
    assert!(
        study.contains("(12 children, 12 adults)"),
        "the participant table counts both groups"
    );
}

/// Every answer carries the browser protections; HSTS only where the operator serves https.
#[tokio::test]
async fn answers_carry_the_security_headers_and_hsts_only_over_https() {
    let plain = spawn_app().await;
    let https = crate::helpers::spawn_app_with(|c| c.secure_cookies = true).await;
    for (app, hsts) in [(&plain, false), (&https, true)] {
        for path in ["/login", "/healthz", "/no/such/page"] {
            let response = reqwest::get(app.url(path)).await.unwrap();
            let h = response.headers();
            let csp = h["content-security-policy"].to_str().unwrap();
            assert!(
                csp.contains("base-uri 'none'") && csp.contains("frame-ancestors 'none'"),
                "{path}: {csp}"
            );
            assert_eq!(h["referrer-policy"], "same-origin", "{path}");
            assert_eq!(h["x-content-type-options"], "nosniff", "{path}");
            assert_eq!(
                h.get("strict-transport-security").is_some(),
                hsts,
                "{path}: HSTS exactly when cookies are secure"
            );
        }
    }
}

/// A foreign page cannot sign a visitor into an account of its choosing (login CSRF) or
/// post to any form: the browser's `Sec-Fetch-Site` or `Origin` gives it away.
#[tokio::test]
async fn a_login_posted_from_another_site_is_refused() {
    let app = spawn_app().await;
    app.add_user("ada@lab.example", Role::Admin).await;
    let host = app.base.trim_start_matches("http://").to_owned();
    let client = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap();
    let login = |headers: &[(&str, String)]| {
        let mut request = client
            .post(app.url("/login"))
            .form(&[("email", "ada@lab.example"), ("password", PASSWORD)]);
        for (k, v) in headers {
            request = request.header(*k, v);
        }
        request.send()
    };
    for foreign in [
        vec![("origin", "https://evil.example".to_owned())],
        vec![("origin", "null".to_owned())],
        vec![("sec-fetch-site", "cross-site".to_owned())],
        vec![
            ("sec-fetch-site", "same-site".to_owned()),
            ("origin", format!("http://{host}")),
        ],
    ] {
        let response = login(&foreign).await.unwrap();
        assert_eq!(response.status(), StatusCode::FORBIDDEN, "{foreign:?}");
        assert!(
            response.headers().get("set-cookie").is_none(),
            "{foreign:?}"
        );
    }
    for own in [
        vec![("origin", format!("http://{host}"))],
        vec![("sec-fetch-site", "same-origin".to_owned())],
        vec![],
    ] {
        let response = login(&own).await.unwrap();
        assert_eq!(response.status(), StatusCode::SEE_OTHER, "{own:?}");
    }
}

/// An account holder replaces the password an admin handed over: a wrong current password
/// or a mismatched repeat changes nothing; the change ends the session, the old password no
/// longer logs in and the new one does.
#[tokio::test]
async fn a_user_changes_their_own_password_and_logs_in_with_the_new_one() {
    let app = spawn_app().await;
    app.add_user("new@lab.example", Role::Annotator).await;
    let browser = app.login("new@lab.example").await;
    let page = browser.get("/").await.text().await.unwrap();
    assert!(page.contains(r#"<a href="/password">Change password</a>"#));

    let wrong = browser
        .submit(
            "/password",
            &[
                ("current", "not my password"),
                ("new", "a fresh long password"),
                ("repeat", "a fresh long password"),
            ],
        )
        .await;
    assert_eq!(wrong.status(), StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        wrong
            .text()
            .await
            .unwrap()
            .contains("is not your current password")
    );
    let mismatch = browser
        .submit(
            "/password",
            &[
                ("current", PASSWORD),
                ("new", "a fresh long password"),
                ("repeat", "another long password"),
            ],
        )
        .await;
    assert_eq!(mismatch.status(), StatusCode::UNPROCESSABLE_ENTITY);
    let short = browser
        .submit(
            "/password",
            &[("current", PASSWORD), ("new", "short"), ("repeat", "short")],
        )
        .await;
    assert_eq!(short.status(), StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        app.try_login("new@lab.example", PASSWORD).await.is_ok(),
        "nothing changed yet"
    );

    let changed = browser
        .submit(
            "/password",
            &[
                ("current", PASSWORD),
                ("new", "a fresh long password"),
                ("repeat", "a fresh long password"),
            ],
        )
        .await;
    assert_eq!(changed.status(), StatusCode::SEE_OTHER);
    assert_eq!(changed.headers()["location"], "/login");
    // The session that changed it has ended.
    let after = browser.get("/").await;
    assert_eq!(
        after.status(),
        StatusCode::SEE_OTHER,
        "back to the login page"
    );
    assert!(app.try_login("new@lab.example", PASSWORD).await.is_err());
    assert!(
        app.try_login("new@lab.example", "a fresh long password")
            .await
            .is_ok()
    );
}

#[tokio::test]
async fn two_servers_of_one_installation_count_the_same_failed_logins() {
    let app = spawn_app().await;
    app.add_user("ada@lab.example", Role::Experimenter).await;
    let second = app.second_server().await;
    // Five wrong passwords, alternating between the servers behind the proxy.
    for i in 0..5 {
        let base = if i % 2 == 0 {
            app.base.as_str()
        } else {
            second.as_str()
        };
        let refused = crate::helpers::login_at(base, "ada@lab.example", "not the password")
            .await
            .err()
            .expect("refused");
        assert_eq!(refused.status(), StatusCode::UNAUTHORIZED, "attempt {i}");
    }
    // Either server now refuses even the right password.
    for base in [app.base.as_str(), second.as_str()] {
        let locked = crate::helpers::login_at(base, "ada@lab.example", PASSWORD)
            .await
            .err()
            .expect("locked on both");
        assert_eq!(locked.status(), StatusCode::TOO_MANY_REQUESTS);
    }
    assert_eq!(app.count("sessions").await, 0);
    assert_eq!(
        app.count("login_attempts").await,
        10,
        "5 per account and 5 per address"
    );
}
