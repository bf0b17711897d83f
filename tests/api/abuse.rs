//! Attacks on a real server process (the built binary on a random port), each refused with
//! a clear 4xx while the server stays bounded in memory and keeps answering others.

use std::process::Stdio;
use std::time::{Duration, Instant};

use reqwest::StatusCode;
use serde_json::json;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};

use crate::helpers::{Api, fixture_video, message};

/// A server process over a fresh data folder with an admin's API token.
struct Server {
    child: Child,
    base: String,
    api: Api,
    _dir: tempfile::TempDir,
}

impl Server {
    async fn start(flags: &[&str]) -> Server {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        let store = gazelab::store::Store::open(&data).await.unwrap();
        let (admin, _) = gazelab::admin::add_user(
            &store,
            "admin@lab.example",
            gazelab::account::Role::Admin,
            Some(gazelab::account::Password::new(crate::helpers::PASSWORD)),
        )
        .await
        .unwrap();
        let (_, token) = gazelab::store::tokens::create(&store.db, admin.id, "attack")
            .await
            .unwrap();
        store.db.close().await;
        let mut child = Command::new(env!("CARGO_BIN_EXE_gazelab"))
            .args([
                "serve",
                "--bind",
                "127.0.0.1:0",
                "--workers",
                "0",
                "--data-dir",
            ])
            .arg(&data)
            .args(flags)
            .stdout(Stdio::piped())
            .kill_on_drop(true)
            .spawn()
            .unwrap();
        let line = BufReader::new(child.stdout.take().unwrap())
            .lines()
            .next_line()
            .await
            .unwrap()
            .expect("the server says where it serves");
        let base = format!(
            "http://{}",
            line.split(" at http://")
                .nth(1)
                .unwrap()
                .trim_end_matches('/')
        );
        let api = Api::with_token(&base, &token);
        Server {
            child,
            base,
            api,
            _dir: dir,
        }
    }

    /// The process's resident memory now and at its peak, in bytes (Linux's accounting).
    fn memory(&self) -> (u64, u64) {
        let pid = self.child.id().unwrap();
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
        let field = |name: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(name))
                .and_then(|v| v.split_whitespace().next())
                .and_then(|kb| kb.parse::<u64>().ok())
                .map(|kb| kb * 1024)
                .unwrap()
        };
        (field("VmRSS:"), field("VmHWM:"))
    }

    /// Asks `/healthz` every 50 ms until `stop` is set; the slowest answer.
    fn watch_health(
        &self,
        stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    ) -> tokio::task::JoinHandle<Duration> {
        let url = format!("{}/healthz", self.base);
        tokio::spawn(async move {
            let client = reqwest::Client::new();
            let mut slowest = Duration::ZERO;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let asked = Instant::now();
                let answer = client.get(&url).send().await.unwrap();
                assert_eq!(answer.status(), StatusCode::OK);
                slowest = slowest.max(asked.elapsed());
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            slowest
        })
    }
}

/// A gzip of zeros, small on the wire and `inflated` bytes once decompressed.
fn gzip_bomb(inflated: usize) -> Vec<u8> {
    use std::io::Write as _;
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    let zeros = vec![0u8; 1 << 20];
    for _ in 0..inflated >> 20 {
        gz.write_all(&zeros).unwrap();
    }
    gz.finish().unwrap()
}

/// A `.asc.gz` of 2 GiB of zeros (2 MB on the wire) against a server that takes at most
/// 32 MiB of text: refused with a 413 naming the setting, memory bounded, /healthz answered
/// throughout.
#[tokio::test]
async fn a_gzip_bomb_is_refused_within_the_decompression_ceiling() {
    let server = Server::start(&["--max-decompressed-bytes", "33554432"]).await;
    let api = &server.api;
    let (_, study) = api.post("/api/v1/studies", json!({"name": "Bomb"})).await;
    let study = study["id"].as_i64().unwrap();
    let (_, participant) = api
        .post(
            &format!("/api/v1/studies/{study}/participants"),
            json!({"code": "C01", "group": "child"}),
        )
        .await;
    let video = api.upload(study, fixture_video(), &[]).await.1["id"]
        .as_i64()
        .unwrap();
    let bomb = gzip_bomb(2 << 30);
    assert!(bomb.len() < 4 << 20, "{} bytes on the wire", bomb.len());
    let (before, _) = server.memory();

    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let health = server.watch_health(stop.clone());
    let fields = [
        ("participant", participant["id"].to_string()),
        ("video", video.to_string()),
    ];
    let (status, body) = crate::recordings::import(api, bomb, "C01.asc.gz", &fields).await;
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let slowest = health.await.unwrap();
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE, "{body}");
    assert!(
        message(&body).contains("33554432") && message(&body).contains("--max-decompressed-bytes"),
        "{body}"
    );
    let (_, peak) = server.memory();
    let grew = peak.saturating_sub(before);
    eprintln!(
        "gzip bomb: peak resident memory {} MiB ({} MiB above the idle server), slowest /healthz {slowest:?}",
        peak >> 20,
        grew >> 20
    );
    assert!(
        grew < 256 << 20,
        "the 2 GiB bomb was not inflated: the server grew by {} MiB",
        grew >> 20
    );
    assert!(
        slowest < Duration::from_secs(2),
        "/healthz took {slowest:?}"
    );
    let (status, recordings) = api
        .get(&format!("/api/v1/studies/{study}/recordings"))
        .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(
        recordings.as_array().map(Vec::len),
        Some(0),
        "nothing was kept"
    );
}

/// Posts the login form with a wrong password from `from`; the answer's status.
async fn wrong_login(base: &str, email: &str, from: std::net::IpAddr) -> StatusCode {
    reqwest::Client::builder()
        .local_address(from)
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap()
        .post(format!("{base}/login"))
        .form(&[("email", email), ("password", "not the password")])
        .send()
        .await
        .unwrap()
        .status()
}

/// 200 wrong logins at once. For one account from one address, exactly the allowed five
/// are verified (the others are counted before verifying, so they cannot all slip past the
/// check). For 200 accounts from 200 addresses, the Argon2 verifications run no more than
/// the cores at a time, so memory stays bounded and `/healthz` answers meanwhile.
#[tokio::test]
async fn two_hundred_parallel_wrong_logins_are_limited_and_bounded() {
    let server = Server::start(&[]).await;
    let base = server.base.clone();
    let local = std::net::IpAddr::from([127, 0, 0, 1]);
    let one_account: Vec<_> = (0..200)
        .map(|_| {
            let base = base.clone();
            tokio::spawn(async move { wrong_login(&base, "admin@lab.example", local).await })
        })
        .collect();
    let mut statuses = Vec::new();
    for h in one_account {
        statuses.push(h.await.unwrap());
    }
    let verified = statuses
        .iter()
        .filter(|s| **s == StatusCode::UNAUTHORIZED)
        .count();
    assert_eq!(
        verified, 5,
        "exactly the allowed attempts were verified: {statuses:?}"
    );
    assert!(
        statuses
            .iter()
            .all(|s| matches!(*s, StatusCode::UNAUTHORIZED | StatusCode::TOO_MANY_REQUESTS))
    );

    let (before, _) = server.memory();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let health = server.watch_health(stop.clone());
    let many: Vec<_> = (0..200u8)
        .map(|i| {
            let base = base.clone();
            let from = std::net::IpAddr::from([127, 0, 1, i]);
            tokio::spawn(
                async move { wrong_login(&base, &format!("guess{i}@lab.example"), from).await },
            )
        })
        .collect();
    let mut statuses = Vec::new();
    for h in many {
        statuses.push(h.await.unwrap());
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let slowest = health.await.unwrap();
    let (_, peak) = server.memory();
    let grew = peak.saturating_sub(before);
    let busy = statuses
        .iter()
        .filter(|s| **s == StatusCode::TOO_MANY_REQUESTS)
        .count();
    eprintln!(
        "200 parallel wrong logins from 200 addresses: peak resident memory {} MiB ({} MiB above idle), {busy} told the server is busy, slowest /healthz {slowest:?}",
        peak >> 20,
        grew >> 20
    );
    assert!(
        statuses
            .iter()
            .all(|s| matches!(*s, StatusCode::UNAUTHORIZED | StatusCode::TOO_MANY_REQUESTS)),
        "{statuses:?}"
    );
    // Unbounded, 200 Argon2 verifications of 19 MiB each would take about 3.8 GiB.
    assert!(grew < 400 << 20, "the server grew by {} MiB", grew >> 20);
    assert!(
        slowest < Duration::from_secs(2),
        "/healthz took {slowest:?}"
    );
}

/// Behind a TLS proxy every request comes from the proxy's address. With the proxy
/// trusted, each client is counted under the address the proxy names; without, that header
/// is only a claim, ignored, so nobody can pick the address they are counted under.
#[tokio::test]
async fn behind_a_trusted_proxy_each_client_is_counted_under_its_own_address() {
    for (flags, trusted) in [
        (&["--trusted-proxies", "127.0.0.1/32"][..], true),
        (&[][..], false),
    ] {
        let server = Server::start(flags).await;
        let client = reqwest::Client::builder()
            .redirect(reqwest::redirect::Policy::none())
            .build()
            .unwrap();
        let mut refused = 0;
        // Thirty wrong logins for thirty accounts, each from another client: more than
        // the 25 failures one address is allowed.
        for i in 0..30 {
            let status = client
                .post(format!("{}/login", server.base))
                .header("x-forwarded-for", format!("198.51.100.{i}, 127.0.0.1"))
                .form(&[
                    ("email", format!("user{i}@lab.example").as_str()),
                    ("password", "wrong"),
                ])
                .send()
                .await
                .unwrap()
                .status();
            assert!(matches!(
                status,
                StatusCode::UNAUTHORIZED | StatusCode::TOO_MANY_REQUESTS
            ));
            refused += usize::from(status == StatusCode::TOO_MANY_REQUESTS);
        }
        if trusted {
            assert_eq!(refused, 0, "thirty clients, one failure each");
        } else {
            assert_eq!(refused, 5, "one address: the header was not believed");
        }
    }
}
