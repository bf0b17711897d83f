//! Load test of complete respondent flows on loopback: many concurrent respondents each go
//! consent → demographics → video → statements → video → statements → thanks against the
//! real server on a random port. Reports complete questionnaires per second, per-request
//! latency percentiles, and checks afterwards that no response was lost or duplicated.
//! On SQLite with one and two server processes, and on PostgreSQL too when
//! `GAZELAB_BENCH_POSTGRES` names a cluster.
//! `cargo bench --bench questionnaire_load`; results go in benches/README.md.

use std::time::{Duration, Instant};

use gazelab::config::Config;
use gazelab::startup::Application;
use reqwest::{Client, StatusCode};
use serde_json::json;

const RESPONDENTS: usize = 2_000;
const CONCURRENCY: usize = 64;

#[tokio::main]
async fn main() {
    // PostgreSQL beside SQLite when a cluster is named (`scripts/postgres.sh` starts one).
    let cluster = std::env::var("GAZELAB_BENCH_POSTGRES").ok();
    let mut setups: Vec<(Option<&str>, usize)> = vec![(None, 1), (None, 2)];
    match &cluster {
        Some(url) => setups.extend([(Some(url.as_str()), 1), (Some(url.as_str()), 2)]),
        None => eprintln!("GAZELAB_BENCH_POSTGRES is not set: SQLite only"),
    }
    let mut rows = Vec::new();
    for (cluster, servers) in setups {
        let engine = if cluster.is_some() {
            "PostgreSQL"
        } else {
            "SQLite"
        };
        println!("\n## {engine}, {servers} server process(es)");
        rows.push((engine, servers, run(cluster, servers).await));
    }
    println!("\n| database | servers | questionnaires/s | p50 | p99 |\n|---|---:|---:|---:|---:|");
    for (engine, servers, f) in rows {
        println!(
            "| {engine} | {servers} | {:.0} | {:.1} ms | {:.1} ms |",
            f.per_second,
            ms(f.p50),
            ms(f.p99)
        );
    }
}

/// What one setup measured.
struct Figures {
    per_second: f64,
    p50: Duration,
    p99: Duration,
}

/// The load against `servers` server processes (in this process, each its own
/// `Application`) sharing one data folder and database: respondent `k` talks to server
/// `k % servers`, as a proxy spreading them would.
async fn run(cluster: Option<&str>, servers: usize) -> Figures {
    let dir = tempfile::tempdir().unwrap();
    let database_url = match cluster {
        Some(cluster) => Some(
            gazelab::store::db::create_database(cluster, "bench")
                .await
                .unwrap(),
        ),
        None => None,
    };
    let mut bases = Vec::new();
    let mut first_store = None;
    for _ in 0..servers {
        let mut config = Config::for_data_dir(dir.path().join("data"));
        config.bind = "127.0.0.1:0".parse().unwrap();
        config.database_url = database_url.clone();
        // Every simulated respondent comes from 127.0.0.1: the per-address limit is lifted.
        config.survey_posts_per_minute = 0;
        let app = Application::build(config).await.unwrap();
        bases.push(format!("http://{}", app.addr()));
        first_store.get_or_insert_with(|| app.store().clone());
        tokio::spawn(app.run());
    }
    let (base, store) = (bases[0].clone(), first_store.unwrap());

    // A study with two one-frame "videos", so the watched-to-the-end check passes at once
    // and the benchmark measures the server, not the playback.
    let admin = gazelab::admin::add_user(
        &store,
        "load@lab.example",
        gazelab::account::Role::Admin,
        None,
    )
    .await
    .unwrap()
    .0;
    let (_, token) = gazelab::store::tokens::create(&store.db, admin.id, "load")
        .await
        .unwrap();
    let api = Client::builder()
        .default_headers(
            [(
                "authorization".parse().unwrap(),
                format!("Bearer {token}").parse().unwrap(),
            )]
            .into_iter()
            .collect(),
        )
        .build()
        .unwrap();
    let study: serde_json::Value = api
        .post(format!("{base}/api/v1/studies"))
        .json(&json!({"name": "load"}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let study = study["id"].as_i64().unwrap();
    let mut videos = Vec::new();
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/tiny.mp4")).unwrap();
    for title in ["A", "B"] {
        let form = reqwest::multipart::Form::new().text("title", title).part(
            "file",
            reqwest::multipart::Part::bytes(bytes.clone()).file_name("v.mp4"),
        );
        let v: serde_json::Value = api
            .post(format!("{base}/api/v1/studies/{study}/videos"))
            .multipart(form)
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let id = v["id"].as_i64().unwrap();
        let short = json!({"title": title, "kind": "other", "width": 320, "height": 180, "fps": 30.0, "frame_count": 1});
        let put = api
            .put(format!("{base}/api/v1/videos/{id}"))
            .json(&short)
            .send()
            .await
            .unwrap();
        assert!(put.status().is_success(), "{}", put.text().await.unwrap());
        videos.push(id);
    }
    let draft = json!({"title": "load", "statements": [],
        "conditions": [{"name": "a", "label": "", "video_id": videos[0]}, {"name": "b", "label": "", "video_id": videos[1]}]});
    let q: serde_json::Value = api
        .post(format!("{base}/api/v1/studies/{study}/questionnaires"))
        .json(&draft)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let qid = q["id"].as_i64().unwrap();
    let q: serde_json::Value = api
        .post(format!("{base}/api/v1/questionnaires/{qid}/publish"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let slug = q["slug"].as_str().unwrap().to_owned();

    let started = Instant::now();
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<Vec<Duration>>();
    let next = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut workers = Vec::new();
    for _ in 0..CONCURRENCY {
        let (bases, slug, tx, next) = (bases.clone(), slug.clone(), tx.clone(), next.clone());
        workers.push(tokio::spawn(async move {
            loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if k >= RESPONDENTS {
                    break;
                }
                tx.send(respondent(&bases[k % bases.len()], &slug).await)
                    .unwrap();
            }
        }));
    }
    drop(tx);
    let mut latencies = Vec::new();
    let mut complete = 0;
    while let Some(l) = rx.recv().await {
        latencies.extend(l);
        complete += 1;
    }
    let elapsed = started.elapsed();
    for w in workers {
        w.await.unwrap();
    }
    latencies.sort();
    let pct = |p: f64| latencies[((latencies.len() as f64 * p) as usize).min(latencies.len() - 1)];
    let stored: i64 = gazelab::on_db!(&store.db, |e| sqlx::query_scalar(
        "SELECT COUNT(*) FROM responses WHERE completed_at IS NOT NULL"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    let answers: i64 = gazelab::on_db!(&store.db, |e| sqlx::query_scalar(
        "SELECT COUNT(*) FROM answers"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    let orders: Vec<(i64, i64)> = gazelab::on_db!(&store.db, |e| sqlx::query_as(
        "SELECT order_row, COUNT(*) FROM responses GROUP BY order_row"
    )
    .fetch_all(e)
    .await)
    .unwrap();
    println!(
        "{complete} complete questionnaires by {CONCURRENCY} concurrent respondents in {:.2} s: {:.0} per second",
        elapsed.as_secs_f64(),
        complete as f64 / elapsed.as_secs_f64()
    );
    println!(
        "{} requests: p50 {:.1} ms, p90 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        latencies.len(),
        ms(pct(0.5)),
        ms(pct(0.9)),
        ms(pct(0.99)),
        ms(*latencies.last().unwrap())
    );
    println!(
        "stored: {stored} complete responses, {answers} answers (expected {RESPONDENTS} and {}), orders {orders:?}",
        RESPONDENTS * 20
    );
    assert_eq!(
        stored as usize, RESPONDENTS,
        "no response lost or duplicated"
    );
    assert_eq!(answers as usize, RESPONDENTS * 20);
    Figures {
        per_second: complete as f64 / elapsed.as_secs_f64(),
        p50: pct(0.5),
        p99: pct(0.99),
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// One respondent's whole flow; the latency of every request.
async fn respondent(base: &str, slug: &str) -> Vec<Duration> {
    let c = Client::builder()
        .cookie_store(true)
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap();
    let mut times = Vec::with_capacity(12);
    let mut timed = async |req: reqwest::RequestBuilder, want: StatusCode| -> String {
        let t = Instant::now();
        let r = req.send().await.unwrap();
        let (status, url) = (r.status(), r.url().clone());
        let body = r.text().await.unwrap();
        assert_eq!(status, want, "{url}: {body}");
        times.push(t.elapsed());
        body
    };
    timed(c.get(format!("{base}/q/{slug}")), StatusCode::OK).await;
    timed(
        c.post(format!("{base}/q/{slug}/start")),
        StatusCode::SEE_OTHER,
    )
    .await;
    timed(
        c.post(format!("{base}/q/{slug}/demographics"))
            .form(&[("age", "30"), ("gender", "female")]),
        StatusCode::SEE_OTHER,
    )
    .await;
    for _ in 0..2 {
        timed(c.get(format!("{base}/q/{slug}/step")), StatusCode::OK).await;
        timed(
            c.post(format!("{base}/q/{slug}/watched")),
            StatusCode::SEE_OTHER,
        )
        .await;
        let page = timed(c.get(format!("{base}/q/{slug}/step")), StatusCode::OK).await;
        let mut ids: Vec<String> = page
            .split("name=\"s")
            .skip(1)
            .filter_map(|s| s.split('"').next())
            // Statement fields only (`s12`), not the page's `stage`.
            .filter(|id| id.parse::<i64>().is_ok())
            .map(str::to_owned)
            .collect();
        ids.dedup();
        let mut form: Vec<(String, String)> = ids
            .iter()
            .map(|id| (format!("s{id}"), "4".to_owned()))
            .collect();
        // The page the answers are for (a page left by Back is answered again, not twice).
        let stage = page
            .split("name=\"stage\" value=\"")
            .nth(1)
            .and_then(|rest| rest.split('"').next())
            .expect("the statements page names its stage");
        form.push(("stage".to_owned(), stage.to_owned()));
        timed(
            c.post(format!("{base}/q/{slug}/answers")).form(&form),
            StatusCode::SEE_OTHER,
        )
        .await;
    }
    times
}
