//! Questionnaires: building, the respondent flow with its guards, balanced assignment under
//! concurrency, results that match SciPy, and the long export.

use reqwest::{Client, StatusCode};
use serde_json::{Value, json};

use crate::helpers::{Api, TestApp, fixture_video, message, spawn_app};

/// A published questionnaire comparing two videos, with the paper's statements.
async fn published(app: &TestApp) -> (Api, i64, String) {
    published_with(app, json!({})).await
}

/// [`published`], with more of the draft's fields (`extra`'s) set.
async fn published_with(app: &TestApp, extra: Value) -> (Api, i64, String) {
    let (api, study) = app.experimenter_study().await;
    let a = api
        .upload(study, fixture_video(), &[("title", "Children model robot")])
        .await
        .1["id"]
        .as_i64()
        .unwrap();
    let b = api
        .upload(study, fixture_video(), &[("title", "Adult model robot")])
        .await
        .1["id"]
        .as_i64()
        .unwrap();
    let mut draft = json!({
        "title": "Robot gaze", "statements": [],
        "conditions": [{"name": "children model", "label": "", "video_id": a}, {"name": "adult model", "label": "", "video_id": b}]
    });
    for (k, v) in extra.as_object().unwrap() {
        draft[k] = v.clone();
    }
    let (status, q) = api
        .post(&format!("/api/v1/studies/{study}/questionnaires"), draft)
        .await;
    assert_eq!(status, StatusCode::CREATED, "{q}");
    assert_eq!(
        q["statements"].as_array().unwrap().len(),
        10,
        "the paper's ten statements by default"
    );
    assert_eq!(
        q["statements"][4]["text"],
        gazelab::survey::PAPER_STATEMENTS[4]
    );
    assert_eq!(
        (
            q["conditions"][0]["label"].as_str(),
            q["conditions"][1]["label"].as_str()
        ),
        (Some("Video A"), Some("Video B"))
    );
    let id = q["id"].as_i64().unwrap();
    let (status, q) = api
        .post(&format!("/api/v1/questionnaires/{id}/publish"), json!({}))
        .await;
    assert_eq!(status, StatusCode::OK);
    (api, id, q["slug"].as_str().unwrap().to_owned())
}

/// An anonymous respondent's browser.
fn respondent() -> Client {
    crate::helpers::browser_client()
}

/// Pretends the video stage began `seconds` ago, instead of waiting for playback.
async fn time_passes(app: &TestApp, seconds: i64) {
    gazelab::on_db!(&app.store.db, |e| sqlx::query(
        "UPDATE responses SET stage_since_ms = stage_since_ms - 1000 * $1"
    )
    .bind(seconds)
    .execute(e)
    .await
    .map(gazelab::store::Done::from))
    .unwrap();
}

/// One video step: the video "has played" (see [`time_passes`]), then every statement of
/// its page is answered with `value`. The answers' response comes back.
async fn watch_and_answer(app: &TestApp, c: &Client, slug: &str, value: &str) -> reqwest::Response {
    time_passes(app, 10).await;
    c.post(app.url(&format!("/q/{slug}/watched")))
        .send()
        .await
        .unwrap();
    let form: Vec<(String, String)> = statement_ids(app, c, slug)
        .await
        .iter()
        .map(|id| (format!("s{id}"), value.to_owned()))
        .collect();
    c.post(app.url(&format!("/q/{slug}/answers")))
        .form(&form)
        .send()
        .await
        .unwrap()
}

/// The statement ids of the current statements page, in the order shown.
async fn statement_ids(app: &TestApp, c: &Client, slug: &str) -> Vec<i64> {
    let page = c
        .get(app.url(&format!("/q/{slug}/step")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let mut ids: Vec<i64> = page
        .split("name=\"s")
        .skip(1)
        .filter_map(|s| s.split('"').next()?.parse().ok())
        .collect();
    ids.dedup();
    ids
}

/// A full respondent: answers chosen per condition label and statement position (0-based).
async fn respond(
    app: &TestApp,
    slug: &str,
    code: Option<&str>,
    answer: impl Fn(char, usize) -> u8,
) -> Client {
    respond_with(app, slug, code, None, answer).await
}

/// [`respond`], also answering an attention check on the first video's page.
async fn respond_with(
    app: &TestApp,
    slug: &str,
    code: Option<&str>,
    attention: Option<u8>,
    answer: impl Fn(char, usize) -> u8,
) -> Client {
    let start: Vec<(String, String)> = code
        .map(|c| vec![("code".to_owned(), c.to_owned())])
        .unwrap_or_default();
    respond_as(app, slug, start, attention, answer).await
}

/// A full respondent whose consent form sends `start`'s fields.
async fn respond_as(
    app: &TestApp,
    slug: &str,
    start: Vec<(String, String)>,
    attention: Option<u8>,
    answer: impl Fn(char, usize) -> u8,
) -> Client {
    let c = respondent();
    let post = |path: String, form: Vec<(String, String)>| {
        let c = c.clone();
        async move { c.post(app.url(&path)).form(&form).send().await.unwrap() }
    };
    assert_eq!(
        post(format!("/q/{slug}/start"), start).await.status(),
        StatusCode::SEE_OTHER
    );
    let demo = vec![
        ("age".into(), "25".into()),
        ("gender".into(), "female".into()),
    ];
    assert_eq!(
        post(format!("/q/{slug}/demographics"), demo).await.status(),
        StatusCode::SEE_OTHER
    );
    for round in 0..2 {
        let page = c
            .get(app.url(&format!("/q/{slug}/step")))
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        let label = page
            .split("<h2>Video ")
            .nth(1)
            .and_then(|s| s.chars().next())
            .expect("a video page");
        time_passes(app, 10).await;
        assert_eq!(
            post(format!("/q/{slug}/watched"), vec![]).await.status(),
            StatusCode::SEE_OTHER
        );
        let ids = statement_ids(app, &c, slug).await;
        let positions = statement_positions(app, &ids).await;
        let mut form: Vec<(String, String)> = ids
            .iter()
            .zip(&positions)
            .map(|(id, pos)| (format!("s{id}"), answer(label, *pos).to_string()))
            .collect();
        if let Some(a) = attention.filter(|_| round == 0) {
            form.push(("attention".into(), a.to_string()));
        }
        let done = post(format!("/q/{slug}/answers"), form).await;
        assert_eq!(done.status(), StatusCode::SEE_OTHER);
    }
    c
}

async fn statement_positions(app: &TestApp, ids: &[i64]) -> Vec<usize> {
    let mut out = Vec::new();
    for id in ids {
        let pos: i64 = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
            "SELECT position FROM questionnaire_statements WHERE id = $1"
        )
        .bind(id)
        .fetch_one(e)
        .await)
        .unwrap();
        out.push(pos as usize);
    }
    out
}

#[tokio::test]
async fn a_respondent_goes_from_consent_to_thanks_and_cannot_skip_replay_or_tamper() {
    let app = spawn_app().await;
    let (_, qid, slug) = published(&app).await;
    let c = respondent();
    let landing = c.get(app.url(&format!("/q/{slug}"))).send().await.unwrap();
    assert_eq!(landing.status(), StatusCode::OK);
    assert!(landing.text().await.unwrap().contains("I agree, start"));
    let started = c
        .post(app.url(&format!("/q/{slug}/start")))
        .send()
        .await
        .unwrap();
    let cookie = started.headers()["set-cookie"].to_str().unwrap().to_owned();
    assert!(
        cookie.contains("HttpOnly") && cookie.contains(&format!("Path=/q/{slug}")),
        "{cookie}"
    );
    let again = c.get(app.url(&format!("/q/{slug}"))).send().await.unwrap();
    assert_eq!(
        again.headers()["location"],
        format!("/q/{slug}/step").as_str(),
        "a reload resumes"
    );

    let bad_age = c
        .post(app.url(&format!("/q/{slug}/demographics")))
        .form(&[("age", "abc"), ("gender", "male")])
        .send()
        .await
        .unwrap();
    assert_eq!(bad_age.status(), StatusCode::UNPROCESSABLE_ENTITY);
    c.post(app.url(&format!("/q/{slug}/demographics")))
        .form(&[("age", "31"), ("gender", "male")])
        .send()
        .await
        .unwrap();
    let replay = c
        .post(app.url(&format!("/q/{slug}/demographics")))
        .form(&[("age", "40"), ("gender", "male")])
        .send()
        .await
        .unwrap();
    assert_eq!(
        replay.status(),
        StatusCode::CONFLICT,
        "one submission per step"
    );

    let video_page = c
        .get(app.url(&format!("/q/{slug}/step")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(video_page.contains(r#"<video id="stimulus""#) && video_page.contains("Step 2 of 6"));
    let file = c
        .get(app.url(&format!("/q/{slug}/video")))
        .header("range", "bytes=0-9")
        .send()
        .await
        .unwrap();
    assert_eq!(file.status(), StatusCode::PARTIAL_CONTENT);
    let too_soon = c
        .post(app.url(&format!("/q/{slug}/watched")))
        .send()
        .await
        .unwrap();
    assert_eq!(
        too_soon.status(),
        StatusCode::CONFLICT,
        "the statements wait until the video could have played"
    );
    time_passes(&app, 10).await;
    assert_eq!(
        c.post(app.url(&format!("/q/{slug}/watched")))
            .send()
            .await
            .unwrap()
            .status(),
        StatusCode::SEE_OTHER
    );

    let ids = statement_ids(&app, &c, &slug).await;
    assert_eq!(ids.len(), 10);
    let mut all: Vec<(String, String)> = ids
        .iter()
        .map(|id| (format!("s{id}"), "4".to_owned()))
        .collect();
    let mut out_of_range = all.clone();
    out_of_range[0].1 = "6".into();
    let r = c
        .post(app.url(&format!("/q/{slug}/answers")))
        .form(&out_of_range)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY);
    // A statement of another questionnaire is, for this one, no statement at all.
    let mut unknown = all.clone();
    unknown.push(("s999999".into(), "3".into()));
    assert_eq!(
        c.post(app.url(&format!("/q/{slug}/answers")))
            .form(&unknown)
            .send()
            .await
            .unwrap()
            .status(),
        StatusCode::NOT_FOUND
    );
    let missing = &all[..9];
    assert_eq!(
        c.post(app.url(&format!("/q/{slug}/answers")))
            .form(missing)
            .send()
            .await
            .unwrap()
            .status(),
        StatusCode::UNPROCESSABLE_ENTITY
    );
    assert_eq!(
        app.count("answers").await,
        0,
        "refused answers store nothing"
    );
    assert_eq!(
        c.post(app.url(&format!("/q/{slug}/answers")))
            .form(&all)
            .send()
            .await
            .unwrap()
            .status(),
        StatusCode::SEE_OTHER
    );
    assert_eq!(
        c.post(app.url(&format!("/q/{slug}/answers")))
            .form(&all)
            .send()
            .await
            .unwrap()
            .status(),
        StatusCode::CONFLICT
    );
    assert_eq!(app.count("answers").await, 10);

    let stranger = respondent();
    let forged = stranger
        .post(app.url(&format!("/q/{slug}/watched")))
        .send()
        .await
        .unwrap();
    assert_eq!(
        forged.status(),
        StatusCode::FORBIDDEN,
        "no token, no answers"
    );
    time_passes(&app, 10).await;
    c.post(app.url(&format!("/q/{slug}/watched")))
        .send()
        .await
        .unwrap();
    all = statement_ids(&app, &c, &slug)
        .await
        .iter()
        .map(|id| (format!("s{id}"), "2".to_owned()))
        .collect();
    assert_eq!(
        c.post(app.url(&format!("/q/{slug}/answers")))
            .form(&all)
            .send()
            .await
            .unwrap()
            .status(),
        StatusCode::SEE_OTHER
    );
    let thanks = c
        .get(app.url(&format!("/q/{slug}/step")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(thanks.contains("Thank you!"));
    let stored: (Option<i64>, String) = gazelab::on_db!(&app.store.db, |e| sqlx::query_as(
        "SELECT completed_at, stage FROM responses WHERE questionnaire_id = $1"
    )
    .bind(qid)
    .fetch_one(e)
    .await)
    .unwrap();
    assert!(stored.0.is_some() && stored.1 == "done");
}

#[tokio::test]
async fn concurrent_respondents_get_balanced_video_orders() {
    let app = spawn_app().await;
    let (_, _, slug) = published(&app).await;
    let starts = (0..20).map(|_| {
        let url = app.url(&format!("/q/{slug}/start"));
        tokio::spawn(async move { respondent().post(url).send().await.unwrap().status() })
    });
    for s in futures_join(starts).await {
        assert_eq!(s, StatusCode::SEE_OTHER);
    }
    let rows: Vec<(i64, i64)> = gazelab::on_db!(&app.store.db, |e| sqlx::query_as(
        "SELECT order_row, COUNT(*) FROM responses GROUP BY order_row ORDER BY order_row",
    )
    .fetch_all(e)
    .await)
    .unwrap();
    assert_eq!(
        rows,
        vec![(0, 10), (1, 10)],
        "AB and BA equally often, not by coin flips"
    );
}

async fn futures_join<T>(handles: impl Iterator<Item = tokio::task::JoinHandle<T>>) -> Vec<T> {
    let mut out = Vec::new();
    for h in handles.collect::<Vec<_>>() {
        out.push(h.await.unwrap());
    }
    out
}

#[tokio::test]
async fn results_match_scipy_and_the_export_is_long_format() {
    let app = spawn_app().await;
    let (api, qid, slug) = published(&app).await;
    // Statement 1's answers under A and B are the X and Y of the statistics tests:
    // SciPy 1.17.1 ttest_rel(X, Y): t = 3.905393813731995, p = 0.0014056795194428093, df = 15;
    // wilcoxon(X, Y, zero_method="pratt"): p = 0.003994891147583564.
    let x = [4, 3, 5, 4, 2, 4, 5, 3, 4, 4, 3, 5, 4, 2, 3, 4];
    let y = [3, 3, 4, 2, 2, 3, 4, 3, 5, 3, 2, 4, 3, 2, 2, 3];
    for i in 0..16 {
        respond(&app, &slug, None, |label, s| {
            if s == 0 {
                if label == 'A' { x[i] } else { y[i] }
            } else {
                3
            }
        })
        .await;
    }
    let (status, r) = api
        .get(&format!("/api/v1/questionnaires/{qid}/results"))
        .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(r["n_complete"], 16);
    let s1 = &r["statements"][0];
    let close = |v: &Value, e: f64| assert!((v.as_f64().unwrap() - e).abs() < 1e-6, "{v} vs {e}");
    close(&s1["t"], 3.905393813731995);
    close(&s1["p"], 0.0014056795194428093);
    close(&s1["df"], 15.0);
    close(&s1["wilcoxon_p"], 0.003994891147583564);
    close(&s1["conditions"][0]["mean"], 3.6875);
    assert_eq!(r["order_check"]["n_per_order"], json!([8, 8]));

    let csv = api
        .request(
            reqwest::Method::GET,
            &format!("/api/v1/questionnaires/{qid}/export.csv"),
        )
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 1 + 16 * 2 * 10);
    assert!(lines[0].starts_with("respondent,order,condition,condition_label,statement,statement_text,position_shown,answer,age,gender"));
    assert!(csv.contains(",children model,Video A,1,I feel satisfied with the interaction of the robot in the video.,"), "{}", lines[1]);

    let browser = app.login("ada@lab.example").await;
    let page = browser
        .get(&format!("/questionnaires/{qid}"))
        .await
        .text()
        .await
        .unwrap();
    assert!(
        page.contains("3.69 (0.95)") && page.contains("<td class=\"num\">0.001</td>"),
        "Table 4 layout"
    );
    // Bold marks what survives Holm's adjustment, beside the statement's own words.
    assert!(
        page.contains("<td class=\"num holm sig\">"),
        "Holm survivors marked"
    );
    assert!(page.contains("I feel satisfied with the interaction of the robot in the video."));
    assert!(
        page.contains("8 watched A then B, 8 watched B then A"),
        "order check in words"
    );
    assert!(page.contains("<svg class=\"likert-chart\""));
}

#[tokio::test]
async fn a_closed_or_full_questionnaire_takes_no_new_respondents() {
    let app = spawn_app().await;
    let (api, qid, slug) = published(&app).await;
    api.post(&format!("/api/v1/questionnaires/{qid}/close"), json!({}))
        .await;
    let landing = respondent()
        .get(app.url(&format!("/q/{slug}")))
        .send()
        .await
        .unwrap();
    assert_eq!(landing.status(), StatusCode::GONE);
    assert_eq!(
        respondent()
            .post(app.url(&format!("/q/{slug}/start")))
            .send()
            .await
            .unwrap()
            .status(),
        StatusCode::GONE
    );
    assert_eq!(app.count("responses").await, 0);
    assert_eq!(
        respondent()
            .get(app.url("/q/nosuchslug"))
            .send()
            .await
            .unwrap()
            .status(),
        StatusCode::NOT_FOUND
    );
}

#[tokio::test]
async fn invitation_codes_admit_one_complete_response_each() {
    let app = spawn_app().await;
    let (api, qid, slug) = published(&app).await;
    let (status, body) = api
        .post(
            &format!("/api/v1/questionnaires/{qid}/invitations"),
            json!({"count": 2}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED);
    let codes: Vec<String> = body["codes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap().to_owned())
        .collect();
    assert_eq!(codes.len(), 2);
    for code in &codes {
        // 13 characters of Crockford base32 (65 bits) in groups: 7KQ4-MZ2D-X9TB-A.
        let plain = code.replace('-', "");
        assert_eq!((plain.len(), code.len()), (13, 16), "{code}");
        assert!(
            plain
                .bytes()
                .all(|b| b"0123456789ABCDEFGHJKMNPQRSTVWXYZ".contains(&b)),
            "{code}"
        );
    }
    let stored: Vec<String> = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT code_hash FROM invitations"
    )
    .fetch_all(e)
    .await)
    .unwrap();
    assert!(!stored.contains(&codes[0]), "only hashes are stored");

    let landing = respondent()
        .get(app.url(&format!("/q/{slug}?code={}", codes[0])))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        landing.contains(&format!(r#"value="{}""#, codes[0])),
        "the link's code fills the form"
    );
    let refused = respondent()
        .post(app.url(&format!("/q/{slug}/start")))
        .send()
        .await
        .unwrap();
    assert_eq!(refused.status(), StatusCode::FORBIDDEN);
    let wrong = respondent()
        .post(app.url(&format!("/q/{slug}/start")))
        .form(&[("code", "NOTACODE")])
        .send()
        .await
        .unwrap();
    assert_eq!(wrong.status(), StatusCode::FORBIDDEN);

    // Opening the link does not use the code up: a second person may start with it too...
    let second = respondent();
    // Typed by hand: lower case, spaces for dashes.
    let lower = codes[0].to_lowercase().replace('-', " ");
    assert_eq!(
        second
            .post(app.url(&format!("/q/{slug}/start")))
            .form(&[("code", lower.as_str())])
            .send()
            .await
            .unwrap()
            .status(),
        StatusCode::SEE_OTHER
    );
    respond(&app, &slug, Some(&codes[0]), |_, _| 3).await;
    // ...but only the first complete response counts.
    second
        .post(app.url(&format!("/q/{slug}/demographics")))
        .form(&[("age", "30"), ("gender", "male")])
        .send()
        .await
        .unwrap();
    for _ in 0..2 {
        let last = watch_and_answer(&app, &second, &slug, "3").await;
        if last.status() != StatusCode::SEE_OTHER {
            assert_eq!(last.status(), StatusCode::CONFLICT);
            assert!(last.text().await.unwrap().contains("already been used"));
        }
    }
    let complete: i64 = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT COUNT(*) FROM responses WHERE completed_at IS NOT NULL"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!(complete, 1);
    let used = respondent()
        .post(app.url(&format!("/q/{slug}/start")))
        .form(&[("code", codes[0].as_str())])
        .send()
        .await
        .unwrap();
    assert_eq!(
        used.status(),
        StatusCode::FORBIDDEN,
        "a used code opens nothing"
    );
    respond(&app, &slug, Some(&codes[1]), |_, _| 4).await;
}

/// The limit is per client and shared by every server of the installation: three
/// submissions alternating between two servers use it up on both.
#[tokio::test]
async fn submissions_are_rate_limited_per_client_across_servers() {
    let limit = |c: &mut gazelab::config::Config| c.survey_posts_per_minute = 3;
    let app = crate::helpers::spawn_app_with(limit).await;
    let second = app.second_server_with(limit).await;
    let (_, _, slug) = published(&app).await;
    let start = |base: &str| respondent().post(format!("{base}/q/{slug}/start")).send();
    for base in [&app.base, &second, &app.base] {
        assert_eq!(start(base).await.unwrap().status(), StatusCode::SEE_OTHER);
    }
    for base in [&second, &app.base] {
        let refused = start(base).await.unwrap();
        assert_eq!(refused.status(), StatusCode::TOO_MANY_REQUESTS);
        assert!(
            refused
                .text()
                .await
                .unwrap()
                .contains("Too many submissions")
        );
    }
    assert_eq!(app.count("responses").await, 3);
}

#[tokio::test]
async fn an_export_imports_into_another_questionnaire_with_the_same_results_and_bad_files_are_refused_whole()
 {
    let app = spawn_app().await;
    let (api, qid, slug) = published(&app).await;
    for i in 0..6u8 {
        respond(&app, &slug, None, move |label, s| {
            if label == 'A' {
                1 + (i + s as u8) % 5
            } else {
                1 + (2 * i + s as u8) % 5
            }
        })
        .await;
    }
    let csv = api
        .request(
            reqwest::Method::GET,
            &format!("/api/v1/questionnaires/{qid}/export.csv"),
        )
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let (_, original) = api
        .get(&format!("/api/v1/questionnaires/{qid}/results"))
        .await;

    let q = api.get(&format!("/api/v1/questionnaires/{qid}")).await.1;
    let study = q["study_id"].as_i64().unwrap();
    let conditions: Vec<Value> = q["conditions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| json!({"name": c["name"], "label": c["label"], "video_id": c["video_id"]}))
        .collect();
    let (_, copy) = api
        .post(
            &format!("/api/v1/studies/{study}/questionnaires"),
            json!({"title": "Paper copy", "statements": [], "conditions": conditions}),
        )
        .await;
    let copy = copy["id"].as_i64().unwrap();
    let import = |body: String| {
        api.request(
            reqwest::Method::POST,
            &format!("/api/v1/questionnaires/{copy}/import"),
        )
        .header("content-type", "text/csv")
        .body(body)
        .send()
    };

    let mut lines: Vec<String> = csv.lines().map(str::to_owned).collect();
    let bad_row = 5;
    lines[bad_row - 1] = lines[bad_row - 1].replacen(",Video A,", ",Video Z,", 1);
    let (status, body) = crate::helpers::json(import(lines.join("\n")).await.unwrap()).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        crate::helpers::message(&body)
            .contains(&format!("row {bad_row}: unknown condition 'Video Z'")),
        "{body}"
    );
    let stored: i64 = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT COUNT(*) FROM responses WHERE source = 'import'"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!(stored, 0, "a bad file stores nothing");

    let (status, body) = crate::helpers::json(import(csv.clone()).await.unwrap()).await;
    assert_eq!(
        (status, body["imported"].as_i64()),
        (StatusCode::CREATED, Some(6))
    );
    let (_, imported) = api
        .get(&format!("/api/v1/questionnaires/{copy}/results"))
        .await;
    assert_eq!(
        imported["statements"], original["statements"],
        "the same answers give the same table"
    );
    assert_eq!(imported["order_check"], original["order_check"]);

    // The same file again, into the copy or back into the questionnaire it came from: its
    // respondents are already there (by content), so nothing is imported, and they are named.
    for target in [copy, qid] {
        let url = format!("/api/v1/questionnaires/{target}/import");
        let again = api
            .request(reqwest::Method::POST, &url)
            .header("content-type", "text/csv")
            .body(csv.clone())
            .send()
            .await
            .unwrap();
        let (status, body) = crate::helpers::json(again).await;
        assert_eq!(status, StatusCode::CONFLICT, "{body}");
        let why = crate::helpers::message(&body);
        assert!(
            why.contains("6 of the file's 6 respondents are already in this questionnaire")
                && why.contains("add_as_new=true"),
            "{body}"
        );
    }
    let (_, results) = api
        .get(&format!("/api/v1/questionnaires/{qid}/results"))
        .await;
    assert_eq!(
        results["n_complete"], original["n_complete"],
        "nothing doubled"
    );
    // Asked to, it adds them as new respondents.
    let added = api
        .request(
            reqwest::Method::POST,
            &format!("/api/v1/questionnaires/{copy}/import?add_as_new=true"),
        )
        .header("content-type", "text/csv")
        .body(csv.clone())
        .send()
        .await
        .unwrap();
    let (status, body) = crate::helpers::json(added).await;
    assert_eq!(
        (status, body["imported"].as_i64()),
        (StatusCode::CREATED, Some(6)),
        "{body}"
    );
}

#[tokio::test]
async fn respondents_who_fail_the_attention_check_are_left_out_of_the_results() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let v = api.fixture_video_in(study).await;
    let draft = json!({"title": "Q", "statements": ["One.", "Two."], "attention": ["To show you are reading, choose 2 here.", 2],
        "conditions": [{"name": "a", "label": "", "video_id": v}, {"name": "b", "label": "", "video_id": v}]});
    let (status, q) = api
        .post(&format!("/api/v1/studies/{study}/questionnaires"), draft)
        .await;
    assert_eq!(status, StatusCode::CREATED, "{q}");
    let qid = q["id"].as_i64().unwrap();
    let slug = api
        .post(&format!("/api/v1/questionnaires/{qid}/publish"), json!({}))
        .await
        .1["slug"]
        .as_str()
        .unwrap()
        .to_owned();
    respond_with(&app, &slug, None, Some(2), |_, _| 5).await;
    respond_with(&app, &slug, None, Some(4), |_, _| 1).await;
    let (_, r) = api
        .get(&format!("/api/v1/questionnaires/{qid}/results"))
        .await;
    assert_eq!(r["n_complete"], 1, "the careless respondent is left out");
    assert_eq!(
        r["statements"][0]["conditions"][0]["mean"].as_f64(),
        Some(5.0)
    );
    let csv = api
        .request(
            reqwest::Method::GET,
            &format!("/api/v1/questionnaires/{qid}/export.csv"),
        )
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 2);
    let browser = app.login("ada@lab.example").await;
    let page = browser
        .get(&format!("/questionnaires/{qid}"))
        .await
        .text()
        .await
        .unwrap();
    assert!(page.contains("1 more failed the attention check"));
    // Without the attention answer the first video's statements are not accepted.
    let c = respondent();
    c.post(app.url(&format!("/q/{slug}/start")))
        .send()
        .await
        .unwrap();
    c.post(app.url(&format!("/q/{slug}/demographics")))
        .form(&[("age", "30"), ("gender", "male")])
        .send()
        .await
        .unwrap();
    time_passes(&app, 10).await;
    c.post(app.url(&format!("/q/{slug}/watched")))
        .send()
        .await
        .unwrap();
    let page = c
        .get(app.url(&format!("/q/{slug}/step")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(page.contains("To show you are reading, choose 2 here."));
    let form: Vec<(String, String)> = statement_ids(&app, &c, &slug)
        .await
        .iter()
        .map(|id| (format!("s{id}"), "3".to_owned()))
        .collect();
    let r = c
        .post(app.url(&format!("/q/{slug}/answers")))
        .form(&form)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY);
}

#[tokio::test]
async fn extra_demographic_questions_are_asked_checked_and_exported() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let v = api.fixture_video_in(study).await;
    let draft = json!({"title": "Q", "statements": ["One."],
        "questions": [{"kind": "choice", "label": "Handedness", "options": "left\nright"}, {"kind": "number", "label": "Years with robots"}, {"kind": "text", "label": "Remarks"}],
        "conditions": [{"name": "a", "label": "", "video_id": v}, {"name": "b", "label": "", "video_id": v}]});
    let (status, q) = api
        .post(&format!("/api/v1/studies/{study}/questionnaires"), draft)
        .await;
    assert_eq!(status, StatusCode::CREATED, "{q}");
    let qid = q["id"].as_i64().unwrap();
    let (hand, years, remarks) = (
        q["questions"][0]["id"].as_i64().unwrap(),
        q["questions"][1]["id"].as_i64().unwrap(),
        q["questions"][2]["id"].as_i64().unwrap(),
    );
    let slug = api
        .post(&format!("/api/v1/questionnaires/{qid}/publish"), json!({}))
        .await
        .1["slug"]
        .as_str()
        .unwrap()
        .to_owned();

    let c = respondent();
    c.post(app.url(&format!("/q/{slug}/start")))
        .send()
        .await
        .unwrap();
    let page = c
        .get(app.url(&format!("/q/{slug}/step")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(page.contains("Handedness") && page.contains(&format!("name=\"question_{years}\"")));
    let (h, y, rm) = (
        format!("question_{hand}"),
        format!("question_{years}"),
        format!("question_{remarks}"),
    );
    // An anonymous respondent's free text that a spreadsheet would run as a formula.
    let formula = "=HYPERLINK(\"http://evil.example\",\"see\")";
    let bad = [
        ("age", "30"),
        ("gender", "male"),
        (h.as_str(), "both"),
        (y.as_str(), "2"),
        (rm.as_str(), formula),
    ];
    let demographics = |form: [(&str, &str); 5]| {
        c.post(app.url(&format!("/q/{slug}/demographics")))
            .form(&form)
            .send()
    };
    let r = demographics(bad).await.unwrap();
    assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        r.text()
            .await
            .unwrap()
            .contains("choose one of the options for “Handedness”")
    );
    let nan = [
        ("age", "30"),
        ("gender", "male"),
        (h.as_str(), "left"),
        (y.as_str(), "many"),
        (rm.as_str(), formula),
    ];
    assert_eq!(
        demographics(nan).await.unwrap().status(),
        StatusCode::UNPROCESSABLE_ENTITY
    );
    let good = [
        ("age", "30"),
        ("gender", "male"),
        (h.as_str(), "left"),
        (y.as_str(), "2.5"),
        (rm.as_str(), formula),
    ];
    assert_eq!(
        demographics(good).await.unwrap().status(),
        StatusCode::SEE_OTHER
    );
    for _ in 0..2 {
        watch_and_answer(&app, &c, &slug, "4").await;
    }
    let csv = api
        .request(
            reqwest::Method::GET,
            &format!("/api/v1/questionnaires/{qid}/export.csv"),
        )
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(
        lines[0].ends_with(",answered_at,panel_id,Handedness,Years with robots,Remarks"),
        "{}",
        lines[0]
    );
    assert!(
        lines[1].ends_with(",left,2.5,\"'=HYPERLINK(\"\"http://evil.example\"\",\"\"see\"\")\""),
        "the formula is kept as text, not run: {}",
        lines[1]
    );
}

/// A recruitment panel's respondent: the id in the public link is carried through the consent
/// form, kept with the response and in the export, and the end shows the completion code and
/// the return link with the id filled in. A respondent who does not agree is thanked and
/// nothing is stored.
#[tokio::test]
async fn a_panel_respondent_is_sent_back_with_their_id_and_declining_stores_nothing() {
    let app = spawn_app().await;
    let (api, id, slug) = published_with(
        &app,
        json!({"contact": "Gaze lab, gaze@lab.example", "ethics_reference": "Committee approval 2026-041",
               "completion_code": "C0DE42", "completion_url": "https://panel.example/done?cc=C0DE42&pid={panel_id}"}),
    )
    .await;
    let consent = respondent()
        .get(app.url(&format!("/q/{slug}?PROLIFIC_PID=5f1e9a0b2c&STUDY_ID=s1")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        consent.contains("gaze@lab.example") && consent.contains("Committee approval 2026-041")
    );
    assert!(
        consent.contains(r#"<input type="hidden" name="panel_id" value="5f1e9a0b2c">"#),
        "{consent}"
    );
    assert!(consent.contains(&format!(r#"href="/q/{slug}?declined""#)));

    // Declining: a polite end, nothing started.
    let declined = respondent()
        .get(app.url(&format!("/q/{slug}?declined")))
        .send()
        .await
        .unwrap();
    assert_eq!(declined.status(), StatusCode::OK);
    assert!(
        declined
            .text()
            .await
            .unwrap()
            .contains("nothing was stored")
    );
    assert_eq!(app.count("responses").await, 0);

    // An id that is not one is not kept.
    let hostile = respondent()
        .get(app.url(&format!("/q/{slug}?PROLIFIC_PID=%3Cscript%3E")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(!hostile.contains("name=\"panel_id\"") && !hostile.contains("<script>"));

    let start = vec![("panel_id".to_owned(), "5f1e9a0b2c".to_owned())];
    let c = respond_as(&app, &slug, start, None, |_, _| 4).await;
    let end = c
        .get(app.url(&format!("/q/{slug}/step")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        end.contains(r#"<strong id="completion-code" class="secret">C0DE42</strong>"#),
        "{end}"
    );
    assert!(
        end.contains(r#"href="https://panel.example/done?cc=C0DE42&#38;pid=5f1e9a0b2c""#),
        "{end}"
    );
    let csv = api
        .request(
            reqwest::Method::GET,
            &format!("/api/v1/questionnaires/{id}/export.csv"),
        )
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        csv.lines().skip(1).all(|l| l.contains(",5f1e9a0b2c")),
        "{csv}"
    );

    // The same panel id from a fresh browser (no cookie): the panel's one completion is
    // taken, so no second response starts; another id still may.
    let responses = app.count("responses").await;
    let again = respondent()
        .post(app.url(&format!("/q/{slug}/start")))
        .form(&[("panel_id", "5f1e9a0b2c")])
        .send()
        .await
        .unwrap();
    assert_eq!(again.status(), StatusCode::CONFLICT);
    assert!(
        again
            .text()
            .await
            .unwrap()
            .contains("You have already completed this questionnaire")
    );
    assert_eq!(app.count("responses").await, responses, "nothing started");
    let other = respondent()
        .post(app.url(&format!("/q/{slug}/start")))
        .form(&[("panel_id", "6a2f0b1c3d")])
        .send()
        .await
        .unwrap();
    assert_eq!(other.status(), StatusCode::SEE_OTHER);

    // A return link must be a web address.
    let q = api.get(&format!("/api/v1/questionnaires/{id}")).await.1;
    let (status, body) = api
        .post(
            &format!("/api/v1/studies/{}/questionnaires", q["study_id"]),
            json!({"title": "x", "statements": [], "completion_url": "javascript:alert(1)",
                   "conditions": [{"name": "a", "label": "", "video_id": q["conditions"][0]["video_id"]},
                                  {"name": "b", "label": "", "video_id": q["conditions"][1]["video_id"]}]}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(body["error"]["field"], "completion_url");
}

#[tokio::test]
async fn a_published_questionnaire_shows_its_content_read_only() {
    let app = spawn_app().await;
    let (_, qid, _) = published(&app).await;
    let browser = app.login("ada@lab.example").await;
    let page = browser
        .get(&format!("/questionnaires/{qid}"))
        .await
        .text()
        .await
        .unwrap();
    assert!(
        page.contains(r#"<fieldset class="plain" disabled>"#),
        "fields cannot be edited after publishing"
    );
}

#[tokio::test]
async fn a_started_response_idle_too_long_stops_counting_for_the_balance() {
    let app = spawn_app().await;
    let (_, _, slug) = published(&app).await;
    // The first respondent takes order 0 and then leaves; after the idle time (60 minutes by
    // default) the next respondent gets order 0 again rather than order 1.
    respondent()
        .post(app.url(&format!("/q/{slug}/start")))
        .send()
        .await
        .unwrap();
    gazelab::on_db!(&app.store.db, |e| sqlx::query(
        "UPDATE responses SET last_active_at = last_active_at - 61 * 60"
    )
    .execute(e)
    .await
    .map(gazelab::store::Done::from))
    .unwrap();
    respondent()
        .post(app.url(&format!("/q/{slug}/start")))
        .send()
        .await
        .unwrap();
    let rows: Vec<i64> = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT order_row FROM responses ORDER BY id"
    )
    .fetch_all(e)
    .await)
    .unwrap();
    assert_eq!(rows, vec![0, 0]);
    respondent()
        .post(app.url(&format!("/q/{slug}/start")))
        .send()
        .await
        .unwrap();
    let last: i64 = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT order_row FROM responses ORDER BY id DESC"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!(last, 1, "an active response still counts");
}

/// A questionnaire compares at most eight videos (Video A–H), so a draft cannot make every
/// respondent's start compute a huge Latin square or run its neutral names past `Z`.
#[tokio::test]
async fn a_questionnaire_compares_at_most_eight_videos() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let v = api.fixture_video_in(study).await;
    let draft = |n: usize| {
        let conditions: Vec<_> = (0..n)
            .map(|i| json!({"name": format!("c{i}"), "label": "", "video_id": v}))
            .collect();
        json!({"title": "Many", "statements": ["One."], "conditions": conditions})
    };
    let (status, body) = api
        .post(
            &format!("/api/v1/studies/{study}/questionnaires"),
            draft(30),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert!(message(&body).contains("at most 8 videos"), "{body}");
    let (status, q) = api
        .post(&format!("/api/v1/studies/{study}/questionnaires"), draft(8))
        .await;
    assert_eq!(status, StatusCode::CREATED, "{q}");
    let labels: Vec<&str> = q["conditions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["label"].as_str().unwrap())
        .collect();
    assert_eq!(labels.last(), Some(&"Video H"));
}

/// A German questionnaire with its own answer labels speaks German on every page and in
/// every message, from consent to the refusals; the builder refuses labels given by halves.
#[tokio::test]
async fn a_german_questionnaire_speaks_german_with_its_own_answer_labels() {
    let app = spawn_app().await;
    let labels = ["nie", "selten", "manchmal", "oft", "immer"];
    let (api, id, slug) = published_with(&app, json!({"language": "de", "anchors": labels})).await;
    let (_, q) = api.get(&format!("/api/v1/questionnaires/{id}")).await;
    assert_eq!(
        (q["language"].as_str(), &q["anchors"]),
        (Some("de"), &json!(labels))
    );

    let c = respondent();
    let consent = c
        .get(app.url(&format!("/q/{slug}")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    for said in [
        r#"<html lang="de">"#,
        "Einwilligung",
        "Ich stimme nicht zu",
        "Die Teilnahme dauert etwa",
    ] {
        assert!(consent.contains(said), "{said}: {consent}");
    }
    assert!(!consent.contains("I agree"), "no English button");
    c.post(app.url(&format!("/q/{slug}/start")))
        .send()
        .await
        .unwrap();
    let too_young = c
        .post(app.url(&format!("/q/{slug}/demographics")))
        .form(&[("age", "7"), ("gender", "female")])
        .send()
        .await
        .unwrap();
    assert_eq!(too_young.status(), StatusCode::UNPROCESSABLE_ENTITY);
    let page = too_young.text().await.unwrap();
    assert!(page.contains("Bitte geben Sie Ihr Alter"), "{page}");
    assert!(
        page.contains("weiblich") && page.contains("keine Angabe"),
        "{page}"
    );
    // The stored value stays the language-neutral one.
    c.post(app.url(&format!("/q/{slug}/demographics")))
        .form(&[("age", "30"), ("gender", "prefer not to say")])
        .send()
        .await
        .unwrap();
    let early = c
        .post(app.url(&format!("/q/{slug}/watched")))
        .send()
        .await
        .unwrap();
    assert_eq!(early.status(), StatusCode::CONFLICT);
    assert!(
        early
            .text()
            .await
            .unwrap()
            .contains("Bitte sehen Sie sich zuerst das ganze Video an")
    );
    watched(&app, &c, &slug).await;
    let statements = current_page(&app, &c, &slug).await;
    for label in labels {
        assert!(
            statements.contains(&format!("<small>{label}</small>")),
            "{label}"
        );
    }
    assert!(statements.contains("Wie sehr stimmen Sie zu?"));
    assert!(
        !statements.contains(r#"id="back""#),
        "nothing before the first page"
    );
    let incomplete = c
        .post(app.url(&format!("/q/{slug}/answers")))
        .form(&[("x", "y")])
        .send()
        .await
        .unwrap();
    assert_eq!(incomplete.status(), StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        incomplete
            .text()
            .await
            .unwrap()
            .contains("Bitte beantworten Sie jede Aussage.")
    );
    let back = c
        .post(app.url(&format!("/q/{slug}/back")))
        .send()
        .await
        .unwrap();
    assert_eq!(back.status(), StatusCode::CONFLICT, "no page to go back to");
    assert!(
        back.text()
            .await
            .unwrap()
            .contains("laden Sie die Seite neu")
    );
    let gender: Option<String> = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT gender FROM responses"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!(gender.as_deref(), Some("prefer not to say"));

    let (api, study) = (api, q["study_id"].as_i64().unwrap());
    let video = q["conditions"][0]["video_id"].as_i64().unwrap();
    let other = q["conditions"][1]["video_id"].as_i64().unwrap();
    let (status, refused) = api
        .post(
            &format!("/api/v1/studies/{study}/questionnaires"),
            json!({"title": "Halves", "statements": [], "anchors": ["nie", "", "", "", ""],
                   "conditions": [{"name": "", "label": "", "video_id": video}, {"name": "", "label": "", "video_id": other}]}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{refused}");
    assert!(message(&refused).contains("anchors"), "{refused}");
}

/// Back from the second video's statements shows the first's answers, which can be
/// changed; forward again skips the video already watched, and every answer is stored
/// once, the changed one as changed.
#[tokio::test]
async fn back_shows_the_answers_given_and_forward_skips_the_video_already_watched() {
    let app = spawn_app().await;
    let (_api, _id, slug) = published(&app).await;
    let c = begun(&app, &slug).await;
    watched(&app, &c, &slug).await;
    let first_page = statement_ids(&app, &c, &slug).await;
    let form: Vec<(String, String)> = first_page
        .iter()
        .map(|id| (format!("s{id}"), "4".to_owned()))
        .collect();
    let sent = c
        .post(app.url(&format!("/q/{slug}/answers")))
        .form(&form)
        .send()
        .await
        .unwrap();
    assert_eq!(sent.status(), StatusCode::SEE_OTHER);
    watched(&app, &c, &slug).await;
    let second = current_page(&app, &c, &slug).await;
    assert!(
        second.contains(r#"id="back""#) && second.contains(">Back<"),
        "{second}"
    );

    let back = c
        .post(app.url(&format!("/q/{slug}/back")))
        .send()
        .await
        .unwrap();
    assert_eq!(back.status(), StatusCode::SEE_OTHER);
    // A second press of Back, sent from the page just left, is refused: the page's stage
    // travels with its forms.
    let twice = c
        .post(app.url(&format!("/q/{slug}/back")))
        .form(&[("stage", "statements:1")])
        .send()
        .await
        .unwrap();
    assert_eq!(twice.status(), StatusCode::CONFLICT);
    let again = current_page(&app, &c, &slug).await;
    assert!(
        again.contains("Step 3 of 6"),
        "the first video's statements"
    );
    assert!(again.contains(r#"name="stage" value="review:0:1""#));
    // The second video's page, resent from the browser's history, is not stored as the
    // first video's answers.
    let mut stale: Vec<(String, String)> = form
        .iter()
        .map(|(k, _)| (k.clone(), "5".to_owned()))
        .collect();
    stale.push(("stage".into(), "statements:1".into()));
    let resent = c
        .post(app.url(&format!("/q/{slug}/answers")))
        .form(&stale)
        .send()
        .await
        .unwrap();
    assert_eq!(resent.status(), StatusCode::CONFLICT);
    let fives: i64 = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT COUNT(*) FROM answers WHERE value = 5"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!(fives, 0, "nothing of the stale page was stored");
    assert_eq!(
        again.matches(r#"value="4" required checked"#).count(),
        first_page.len(),
        "every answer given is shown chosen"
    );
    // The first statement changed to 1, the rest kept.
    let mut changed = form.clone();
    changed[0].1 = "1".into();
    let forward = c
        .post(app.url(&format!("/q/{slug}/answers")))
        .form(&changed)
        .send()
        .await
        .unwrap();
    assert_eq!(forward.status(), StatusCode::SEE_OTHER);
    let page = current_page(&app, &c, &slug).await;
    assert!(
        page.contains("Step 5 of 6"),
        "straight to the second video's statements"
    );
    assert!(
        !page.contains("<video"),
        "the second video is not watched again"
    );
    let second_page = statement_ids(&app, &c, &slug).await;
    let last = watch_free_answers(&app, &c, &slug, &second_page, "2").await;
    assert_eq!(last.status(), StatusCode::SEE_OTHER);
    let stage: String = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT stage FROM responses"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!(stage, "done");
    let mut values: Vec<i64> = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT value FROM answers ORDER BY value"
    )
    .fetch_all(e)
    .await)
    .unwrap();
    values.dedup_by_key(|v| *v);
    let count: i64 = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT COUNT(*) FROM answers"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!(
        count as usize,
        first_page.len() + second_page.len(),
        "each once"
    );
    assert_eq!(values, vec![1, 2, 4]);
    // The first statement: changed to 1 for the first video, 2 for the second.
    let of_first: Vec<i64> = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT value FROM answers WHERE statement_id = $1 ORDER BY value"
    )
    .bind(first_page[0])
    .fetch_all(e)
    .await)
    .unwrap();
    assert_eq!(of_first, vec![1, 2]);
}

/// The attention item is asked once: a page gone back to does not show it again, so a
/// failed check can neither be retaken nor read off the page.
#[tokio::test]
async fn going_back_neither_shows_nor_retakes_the_attention_check() {
    let app = spawn_app().await;
    let (_api, _id, slug) = published_with(
        &app,
        json!({"attention": ["Please choose Disagree here.", 2]}),
    )
    .await;
    let c = begun(&app, &slug).await;
    watched(&app, &c, &slug).await;
    let ids = statement_ids(&app, &c, &slug).await;
    let mut form: Vec<(String, String)> = ids
        .iter()
        .map(|id| (format!("s{id}"), "4".to_owned()))
        .collect();
    form.push(("attention".into(), "5".into()));
    c.post(app.url(&format!("/q/{slug}/answers")))
        .form(&form)
        .send()
        .await
        .unwrap();
    watched(&app, &c, &slug).await;
    c.post(app.url(&format!("/q/{slug}/back")))
        .send()
        .await
        .unwrap();
    let page = current_page(&app, &c, &slug).await;
    assert!(page.contains("Step 3 of 6"));
    assert!(!page.contains(r#"name="attention""#), "not asked again");
    let mut again = form.clone();
    again.pop();
    again.push(("attention".into(), "2".into()));
    let sent = c
        .post(app.url(&format!("/q/{slug}/answers")))
        .form(&again)
        .send()
        .await
        .unwrap();
    assert_eq!(sent.status(), StatusCode::SEE_OTHER);
    let ok: Option<bool> = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT attention_ok FROM responses"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!(ok, Some(false), "the failed check stands");
}

/// A respondent who has consented and given their age and gender.
async fn begun(app: &TestApp, slug: &str) -> Client {
    let c = respondent();
    c.post(app.url(&format!("/q/{slug}/start")))
        .send()
        .await
        .unwrap();
    c.post(app.url(&format!("/q/{slug}/demographics")))
        .form(&[("age", "30"), ("gender", "male")])
        .send()
        .await
        .unwrap();
    c
}

/// The video "has played" (see [`time_passes`]) and the respondent continues.
async fn watched(app: &TestApp, c: &Client, slug: &str) {
    time_passes(app, 10).await;
    c.post(app.url(&format!("/q/{slug}/watched")))
        .send()
        .await
        .unwrap();
}

/// The respondent's current page.
async fn current_page(app: &TestApp, c: &Client, slug: &str) -> String {
    c.get(app.url(&format!("/q/{slug}/step")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap()
}

/// Answers the current statements page with `value` without a video step before it.
async fn watch_free_answers(
    app: &TestApp,
    c: &Client,
    slug: &str,
    ids: &[i64],
    value: &str,
) -> reqwest::Response {
    let form: Vec<(String, String)> = ids
        .iter()
        .map(|id| (format!("s{id}"), value.to_owned()))
        .collect();
    c.post(app.url(&format!("/q/{slug}/answers")))
        .form(&form)
        .send()
        .await
        .unwrap()
}

/// The preview walks every page of a draft as a respondent would see it, for the
/// questionnaire's experimenters only, and stores nothing; the public link's QR code names
/// the full address.
#[tokio::test]
async fn the_preview_shows_every_page_and_stores_nothing_and_the_qr_code_names_the_link() {
    let app = spawn_app().await;
    let (api, id, slug) = published(&app).await;
    let ada = app.login("ada@lab.example").await;
    let (_, q) = api.get(&format!("/api/v1/questionnaires/{id}")).await;
    let first_video = q["conditions"][0]["video_id"].as_i64().unwrap();
    let mut seen = Vec::new();
    for step in 0..=6 {
        let page = ada
            .get(&format!("/questionnaires/{id}/preview?step={step}"))
            .await;
        assert_eq!(page.status(), StatusCode::OK, "step {step}");
        let page = page.text().await.unwrap();
        assert!(page.contains(r#"id="preview-banner""#), "step {step}");
        assert!(
            !page.contains("method=\"post\""),
            "step {step} sends nothing to store"
        );
        seen.push(page);
    }
    assert!(seen[0].contains("I agree, start"));
    assert!(seen[1].contains("Age in years"));
    assert!(seen[2].contains(&format!("/api/v1/videos/{first_video}/file")));
    assert!(seen[3].contains(gazelab::survey::PAPER_STATEMENTS[0]));
    assert!(seen[5].contains(">Submit<") && seen[5].contains(r#"id="back""#));
    assert!(seen[6].contains("Thank you!"));
    let declined = ada
        .get(&format!("/questionnaires/{id}/preview?declined=1"))
        .await
        .text()
        .await
        .unwrap();
    assert!(declined.contains("nothing was stored"));
    let responses: i64 = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT COUNT(*) FROM responses"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!(responses, 0, "a preview is no response");
    // A respondent's cookie is no way in.
    let anonymous = respondent()
        .get(app.url(&format!("/questionnaires/{id}/preview")))
        .send()
        .await
        .unwrap();
    assert!(!anonymous.status().is_success());

    let qr = ada.get(&format!("/questionnaires/{id}/qr.svg")).await;
    assert_eq!(qr.status(), StatusCode::OK);
    assert_eq!(qr.headers()["content-type"], "image/svg+xml");
    // The study's link, for the signed-in user: no shared cache keeps it.
    assert_eq!(qr.headers()["cache-control"], "private, no-store");
    let svg = qr.text().await.unwrap();
    assert!(
        svg.contains(&format!("<title>{}/q/{slug}</title>", app.base)),
        "{svg}"
    );
    let show = ada
        .get(&format!("/questionnaires/{id}"))
        .await
        .text()
        .await
        .unwrap();
    assert!(show.contains(&format!(r#"src="/questionnaires/{id}/qr.svg""#)));
}

/// A large response import (4,000 respondents) writes in batches: respondents who start
/// meanwhile get in between them and are answered long before the import ends (before, one
/// transaction held SQLite's write lock for the whole import, 34 s for 25,000 respondents,
/// and starts waited 10 s, then got 500 "database is locked"); none gets a 500 or a 503,
/// and the import still counts every respondent once.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn respondents_start_while_a_large_import_writes_and_none_waits_for_all_of_it() {
    let app = spawn_app().await;
    let (api, qid, slug) = published(&app).await;
    let mut csv =
        String::from("respondent,order,condition_label,statement,position_shown,answer\n");
    let n = 4000;
    for r in 0..n {
        for (c, label) in ["Video A", "Video B"].iter().enumerate() {
            for s in 1..=10 {
                let answer = 1 + (r + c + s) % 5;
                csv.push_str(&format!("{r},AB,{label},{s},{s},{answer}\n"));
            }
        }
    }
    let import = api
        .request(
            reqwest::Method::POST,
            &format!("/api/v1/questionnaires/{qid}/import"),
        )
        .header("content-type", "text/csv")
        .body(csv);
    let importing = tokio::spawn(async move {
        let answer = import.send().await.unwrap();
        (answer.status(), std::time::Instant::now())
    });
    // Once its first batch is written, twenty respondents arrive at once.
    let staged = || async {
        gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar::<_, i64>(
            "SELECT COUNT(*) FROM responses WHERE source = 'import'"
        )
        .fetch_one(e)
        .await)
        .unwrap()
    };
    let waited = std::time::Instant::now();
    while staged().await == 0 {
        assert!(
            !importing.is_finished(),
            "the import ended before it was seen"
        );
        assert!(waited.elapsed() < std::time::Duration::from_secs(120));
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    let starts = (0..20).map(|_| {
        let c = respondent();
        let url = app.url(&format!("/q/{slug}/start"));
        async move {
            let answer = c.post(url).send().await.unwrap();
            (answer.status(), std::time::Instant::now())
        }
    });
    let started = futures_util::future::join_all(starts).await;
    let (status, imported_at) = importing.await.unwrap();
    assert_eq!(status, StatusCode::CREATED);
    for (status, at) in &started {
        assert_eq!(*status, StatusCode::SEE_OTHER);
        assert!(*at < imported_at, "a start waited for the whole import");
    }
    let (_, results) = api
        .get(&format!("/api/v1/questionnaires/{qid}/results"))
        .await;
    assert_eq!(results["n_complete"], n);
}
