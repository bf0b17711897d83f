//! Attacks on a real server process (the built binary on a random port), each refused with
//! a clear 4xx while the server stays bounded in memory and keeps answering others.

use std::process::Stdio;
use std::time::{Duration, Instant};

use reqwest::StatusCode;
use serde_json::json;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};

use crate::helpers::{Api, message};

/// A fresh data folder with the admin admin@lab.example (password [`PASSWORD`]); the
/// folder, its `data` folder and the admin's API token.
///
/// [`PASSWORD`]: crate::helpers::PASSWORD
pub(crate) async fn admin_folder() -> (tempfile::TempDir, std::path::PathBuf, String) {
    admin_folder_on(true).await
}

/// [`admin_folder`] with its database in the folder (SQLite) even in the suite's PostgreSQL
/// run, for what only a folder's SQLite database has (backups).
pub(crate) async fn sqlite_admin_folder() -> (tempfile::TempDir, std::path::PathBuf, String) {
    admin_folder_on(false).await
}

async fn admin_folder_on(suites_database: bool) -> (tempfile::TempDir, std::path::PathBuf, String) {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    if suites_database {
        crate::helpers::folder_database(&data).await;
    }
    let store = crate::helpers::open_folder(&data).await;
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
    (dir, data, token)
}

/// A server process (the built binary on a random port) with an API client.
pub(crate) struct Server {
    pub(crate) child: Child,
    pub(crate) base: String,
    pub(crate) api: Api,
    data: std::path::PathBuf,
    _dir: Option<tempfile::TempDir>,
}

impl Server {
    /// Over a fresh data folder, with an admin's API token.
    pub(crate) async fn start(flags: &[&str]) -> Server {
        let (dir, data, token) = admin_folder().await;
        let mut server = Server::spawn(&data, &token, flags).await;
        server._dir = Some(dir);
        server
    }

    /// `gazelab serve` over `data` (on a random port with no workers unless `flags` say
    /// otherwise), its API called with
    /// `token`.
    pub(crate) async fn spawn(data: &std::path::Path, token: &str, flags: &[&str]) -> Server {
        // A random port and no workers, unless the flags say otherwise.
        let defaults: Vec<&str> = [("--bind", "127.0.0.1:0"), ("--workers", "0")]
            .into_iter()
            .filter(|(flag, _)| !flags.contains(flag))
            .flat_map(|(flag, value)| [flag, value])
            .collect();
        let mut child = Command::new(env!("CARGO_BIN_EXE_gazelab"))
            .args(["serve", "--data-dir"])
            .arg(data)
            .args(crate::helpers::database_flags(data))
            .args(defaults)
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
        let api = Api::with_token(&base, token);
        Server {
            child,
            base,
            api,
            data: data.to_owned(),
            _dir: None,
        }
    }

    /// The process's resident memory now and at its peak, in bytes (Linux's accounting).
    fn memory(&self) -> (u64, u64) {
        let pid = self.child.id().unwrap();
        let field = |name| status_bytes(pid, name).unwrap();
        (field("VmRSS:"), field("VmHWM:"))
    }

    /// The data folder it serves.
    pub(crate) fn data_dir(&self) -> &std::path::Path {
        &self.data
    }

    /// The process's anonymous resident memory now (heap and stacks, not mapped files), in
    /// bytes: what a request that holds data in memory grows.
    pub(crate) fn rss_anon(&self) -> u64 {
        rss_anon_of(self.child.id().unwrap()).expect("Linux reports RssAnon")
    }

    /// Samples [`Server::rss_anon`] every 20 ms until `stop` is set; the highest seen.
    pub(crate) fn watch_rss_anon(
        &self,
        stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    ) -> tokio::task::JoinHandle<u64> {
        let pid = self.child.id().unwrap();
        tokio::spawn(async move {
            let mut highest = 0;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                highest = highest.max(rss_anon_of(pid).unwrap_or(0));
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            highest
        })
    }

    /// Asks `/healthz` every 50 ms until `stop` is set; the slowest answer.
    pub(crate) fn watch_health(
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

/// `RssAnon` of process `pid` in bytes, from `/proc/PID/status`.
fn rss_anon_of(pid: u32) -> Option<u64> {
    status_bytes(pid, "RssAnon:")
}

/// A memory figure (`VmRSS:`, `RssAnon:`, …) of process `pid` in bytes, from
/// `/proc/PID/status`.
fn status_bytes(pid: u32, name: &str) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix(name))?
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    Some(kb * 1024)
}

/// `bytes` gzipped, as a lab's `.asc.gz` would be.
pub(crate) fn gzip(bytes: &[u8]) -> Vec<u8> {
    use std::io::Write as _;
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(bytes).unwrap();
    gz.finish().unwrap()
}

/// A gzip of zeros, small on the wire and `inflated` bytes once decompressed.
fn gzip_bomb(inflated: usize) -> Vec<u8> {
    gzip_of(0, inflated)
}

/// A gzip of `inflated` bytes of `byte`: of zeros, a binary file; of a letter, one line of
/// text as long as the whole.
pub(crate) fn gzip_of(byte: u8, inflated: usize) -> Vec<u8> {
    use std::io::Write as _;
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    let block = vec![byte; 1 << 20];
    for _ in 0..inflated >> 20 {
        gz.write_all(&block).unwrap();
    }
    gz.finish().unwrap()
}

/// A `.asc.gz` of 2 GiB of one letter, one line (2 MB on the wire), against a server that
/// takes at most 32 MiB of text: refused with a 413 naming the setting, memory bounded,
/// /healthz answered throughout. Of zeros, the same size is refused as binary after its
/// first 4 KiB.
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
    let video = api.fixture_video_in(study).await;
    let bomb = gzip_of(b'a', 2 << 30);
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
    let (status, body) =
        crate::recordings::import(api, gzip_bomb(2 << 30), "C01.asc.gz", &fields).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert!(message(&body).contains("binary file"), "{body}");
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

/// An ONNX model that passes the check on windows of zeros and then loops for as long as
/// its input says: a `Loop` whose trip count is the largest feature × 10⁹. Its output is
/// a softmax over five labels, so it looks like a gaze model.
fn looping_model() -> Vec<u8> {
    use gazelab::learn::onnx::proto::*;
    use prost::Message as _;
    const BOOL: i32 = 9;
    const ATTRIBUTE_GRAPH: i32 = 5;
    let value = |name: &str, elem_type: i32, rank: usize| ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            value: Some(Value::TensorType(TensorType {
                elem_type,
                shape: Some(TensorShapeProto {
                    dim: (0..rank).map(|_| Dimension { value: None }).collect(),
                }),
            })),
        }),
    };
    let floats = |name: &str, dims: Vec<i64>, values: &[f32]| TensorProto {
        dims,
        data_type: FLOAT,
        name: name.into(),
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    };
    let node = |op: &str, input: &[&str], output: &str, attribute: Vec<AttributeProto>| NodeProto {
        input: input.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        name: output.into(),
        op_type: op.into(),
        attribute,
        ..Default::default()
    };
    let int = |name: &str, i: i64| AttributeProto {
        name: name.into(),
        r#type: ATTRIBUTE_INT,
        i,
        ..Default::default()
    };
    let body = GraphProto {
        name: "spin".into(),
        node: vec![
            node("Identity", &["cond_in"], "cond_out", vec![]),
            node("Add", &["v_in", "one"], "v_out", vec![]),
        ],
        initializer: vec![floats("one", vec![], &[1.0])],
        input: vec![
            value("i", INT64, 0),
            value("cond_in", BOOL, 0),
            value("v_in", FLOAT, 0),
        ],
        output: vec![value("cond_out", BOOL, 0), value("v_out", FLOAT, 0)],
        ..Default::default()
    };
    let graph = GraphProto {
        name: "looping".into(),
        node: vec![
            node(
                "ReduceMax",
                &["features"],
                "largest",
                vec![int("keepdims", 0)],
            ),
            node("Mul", &["largest", "billion"], "scaled", vec![]),
            node("Cast", &["scaled"], "trips", vec![int("to", INT64 as i64)]),
            node(
                "Loop",
                &["trips", "", "zero"],
                "spun",
                vec![AttributeProto {
                    name: "body".into(),
                    r#type: ATTRIBUTE_GRAPH,
                    g: Some(body),
                    ..Default::default()
                }],
            ),
            node(
                "ReduceMean",
                &["features"],
                "mean",
                vec![
                    AttributeProto {
                        name: "axes".into(),
                        r#type: ATTRIBUTE_INTS,
                        ints: vec![1],
                        ..Default::default()
                    },
                    int("keepdims", 0),
                ],
            ),
            node("MatMul", &["mean", "weights"], "logits", vec![]),
            node("Mul", &["spun", "zero"], "nothing", vec![]),
            node("Add", &["logits", "nothing"], "shifted", vec![]),
            node(
                "Softmax",
                &["shifted"],
                "probabilities",
                vec![int("axis", -1)],
            ),
        ],
        initializer: vec![
            floats("billion", vec![], &[1e9]),
            floats("zero", vec![], &[0.0]),
            floats(
                "weights",
                vec![28, 5],
                &(0..140).map(|k| (k % 7) as f32 / 10.0).collect::<Vec<_>>(),
            ),
        ],
        input: vec![value("features", FLOAT, 3)],
        output: vec![value("probabilities", FLOAT, 2)],
        ..Default::default()
    };
    ModelProto {
        ir_version: 8,
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: 17,
        }],
        producer_name: "attacker".into(),
        graph: Some(graph),
        ..Default::default()
    }
    .encode_to_vec()
}

/// CPU seconds the process has used (user and system), from /proc.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // The fields after the command's closing parenthesis; utime and stime are 14 and 15.
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap();
    ticks / 100.0
}

/// An external model whose graph loops for as long as its input says. Each call is stopped
/// at the time bound and refused with a 503 that says so (and the run really ends: the
/// process is idle afterwards); after three such calls in a row the model is refused
/// outright; meanwhile `/healthz` and another model keep answering.
#[tokio::test]
async fn a_model_that_loops_on_its_input_is_stopped_refused_and_harms_no_one_else() {
    let server = Server::start(&["--inference-timeout-ms", "400"]).await;
    let api = &server.api;
    let (_, study) = api.post("/api/v1/studies", json!({"name": "Robots"})).await;
    let study = study["id"].as_i64().unwrap();
    let (status, bad) = crate::inference::register(api, study, "L5", looping_model()).await;
    assert_eq!(status, StatusCode::CREATED, "zeros run at once: {bad}");
    let (status, good) =
        crate::inference::register(api, study, "L5", crate::inference::foreign(5, 2).0).await;
    assert_eq!(status, StatusCode::CREATED, "{good}");
    let window = json!({"windows": [vec![vec![1.0f32; 28]; 30]]});
    let predict = |model: &serde_json::Value| {
        let path = format!("/api/v1/models/{}/predict", model["id"]);
        let body = window.clone();
        async move {
            let asked = Instant::now();
            let (status, answer) = api.post(&path, body).await;
            (status, answer, asked.elapsed())
        }
    };

    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let health = server.watch_health(stop.clone());
    // Two at once, then a third: each stopped near the bound.
    let (first, second) = tokio::join!(predict(&bad), predict(&bad));
    let third = predict(&bad).await;
    for (status, answer, took) in [&first, &second, &third] {
        assert_eq!(*status, StatusCode::SERVICE_UNAVAILABLE, "{answer}");
        assert!(
            message(answer).contains("did not answer within 400 ms"),
            "{answer}"
        );
        assert!(*took < Duration::from_secs(3), "answered after {took:?}");
    }
    assert!(
        message(&third.1).contains("refused from now on"),
        "{}",
        third.1
    );
    // The runs were stopped, not only abandoned: the process goes idle.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let pid = server.child.id().unwrap();
    let before = cpu_seconds(pid);
    tokio::time::sleep(Duration::from_secs(1)).await;
    let busy = cpu_seconds(pid) - before;
    assert!(
        busy < 0.5,
        "{busy:.2} CPU seconds in an idle second: a run goes on"
    );
    // Refused outright now, at once.
    let (status, answer, took) = predict(&bad).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE, "{answer}");
    assert!(
        message(&answer).contains("stopped after 3 calls"),
        "{answer}"
    );
    assert!(took < Duration::from_millis(400), "{took:?}");
    // Another model of the same study still answers.
    let (status, answer, _) = predict(&good).await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    assert_eq!(answer["predictions"].as_array().map(Vec::len), Some(1));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let slowest = health.await.unwrap();
    assert!(
        slowest < Duration::from_secs(1),
        "/healthz took {slowest:?} while the model spun"
    );
}
