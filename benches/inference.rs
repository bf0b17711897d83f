//! Inference speed (issue: real-time gaze control for robots): ONNX Runtime on the exported
//! models, both architectures, in process and over the server's HTTP and WebSocket APIs.
//!
//! - In process: latency of one window (p50, p99 over 5,000 calls) and throughput at batch
//!   256, beside the training engine (candle) on the same windows in the same run.
//! - HTTP: round trip of `POST /predict` with one window (p50, p99 over 2,000 calls) on
//!   loopback, one client at a time.
//! - Stream: 10 simulated robots at once, each a WebSocket sending one frame every 1/30 s
//!   for 20 s; the round trip of every frame (p50, p99) and the frames left unanswered.
//!
//! Models are exported from seeded, untrained networks (the arithmetic is the trained
//! one's) and registered as external models, so the bench needs no training run.
//! `cargo bench --bench inference` (add `-- quick` for 5 s of streaming and fewer calls).

use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use gazelab::config::Config;
use gazelab::infer::{Loaded, Runtime};
use gazelab::learn::WINDOW;
use gazelab::learn::model::{Architecture, Layers};
use gazelab::learn::network::Network;
use gazelab::learn::onnx::{self, Description};
use gazelab::scene::FEATURES;
use gazelab::startup::Application;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::{Message, client::IntoClientRequest};

const L5: [&str; 5] = ["person1", "person2", "person3", "person4", "box"];

fn network(architecture: Architecture) -> Network {
    let mut mean = [0.0; FEATURES];
    let mut sd = [1.0; FEATURES];
    for f in 0..FEATURES {
        mean[f] = (f as f32 * 0.7).sin() * 3.0;
        sd[f] = 0.5 + f as f32 / 10.0;
    }
    Network {
        layers: Layers::new(architecture, 5, 7, &candle_core::Device::Cpu).unwrap(),
        mean,
        sd,
    }
}

fn export(network: &Network) -> Vec<u8> {
    let labels: Vec<String> = L5.map(String::from).to_vec();
    onnx::export(
        network,
        &Description {
            labels: &labels,
            label_set: "L5",
            provenance: &json!({"bench": true}),
        },
    )
    .unwrap()
}

/// One frame of raw features in the synthetic scene's ranges, varying with `k`.
fn frame(k: usize) -> Vec<f32> {
    (0..FEATURES)
        .map(|f| match f % 7 {
            0 => !(k / 90 + f).is_multiple_of(3) as u8 as f32,
            1 => 1.0 + ((k * 37 + f) % 23) as f32 / 10.0,
            5 => -60.0 + ((f / 7) * 40) as f32,
            6 => ((k / 45) % 3) as f32,
            _ => ((k / 20 + f) % 2) as f32,
        })
        .collect()
}

fn windows(n: usize) -> Vec<f32> {
    (0..n)
        .flat_map(|w| (0..WINDOW).flat_map(move |t| frame(w * 7 + t)))
        .collect()
}

fn quantile(sorted: &[Duration], q: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn micros(d: Duration) -> String {
    format!("{:.0} µs", d.as_secs_f64() * 1e6)
}

fn in_process(architecture: Architecture, calls: usize) {
    let net = network(architecture);
    let stop = ort::session::RunOptions::new().unwrap();
    let loaded = Loaded::new(Runtime::load(None), export(&net), &stop).unwrap();
    let one = windows(64);
    let step = WINDOW * FEATURES;
    let mut latencies = Vec::with_capacity(calls);
    let mut engine = Vec::with_capacity(calls / 10);
    for k in 0..calls {
        let w = &one[(k % 64) * step..(k % 64 + 1) * step];
        let t = Instant::now();
        std::hint::black_box(loaded.probabilities(w, &stop).unwrap());
        latencies.push(t.elapsed());
        if k % 10 == 0 {
            let t = Instant::now();
            std::hint::black_box(net.probabilities(w).unwrap());
            engine.push(t.elapsed());
        }
    }
    latencies.sort();
    engine.sort();
    let batch = windows(256);
    let throughput = |f: &dyn Fn()| {
        f();
        let t = Instant::now();
        let rounds = 20;
        for _ in 0..rounds {
            f();
        }
        (rounds * 256) as f64 / t.elapsed().as_secs_f64()
    };
    let ort = throughput(&|| {
        std::hint::black_box(loaded.probabilities(&batch, &stop).unwrap());
    });
    let candle = throughput(&|| {
        std::hint::black_box(net.probabilities(&batch).unwrap());
    });
    println!(
        "{:<12} one window: ONNX Runtime p50 {} p99 {} | training engine p50 {} ({:.1}× ONNX Runtime's)",
        architecture.title(),
        micros(quantile(&latencies, 0.5)),
        micros(quantile(&latencies, 0.99)),
        micros(quantile(&engine, 0.5)),
        quantile(&engine, 0.5).as_secs_f64() / quantile(&latencies, 0.5).as_secs_f64()
    );
    println!(
        "{:<12} batch 256: ONNX Runtime {:.0} windows/s | training engine {:.0} windows/s ({:.2}×)",
        architecture.title(),
        ort,
        candle,
        ort / candle
    );
}

struct Server {
    base: String,
    token: String,
    models: Vec<(Architecture, i64)>,
    _dir: tempfile::TempDir,
}

async fn server() -> Server {
    let dir = tempfile::tempdir().unwrap();
    let mut config = Config::for_data_dir(dir.path().join("data"));
    config.bind = "127.0.0.1:0".parse().unwrap();
    config.workers = 0;
    let app = Application::build(config).await.unwrap();
    let store = app.store().clone();
    let base = format!("http://{}", app.addr());
    tokio::spawn(app.run());
    let (admin, _) = gazelab::admin::add_user(
        &store,
        "bench@gazelab.example",
        gazelab::account::Role::Admin,
        Some(gazelab::account::Password::new("a bench password")),
    )
    .await
    .unwrap();
    let study = gazelab::store::studies::create(
        &store.db,
        &gazelab::study::StudyDraft {
            name: "bench".into(),
            description: String::new(),
        },
        &admin,
    )
    .await
    .unwrap();
    let (_, token) = gazelab::store::tokens::create(&store.db, admin.id, "robots")
        .await
        .unwrap();
    let client = reqwest::Client::new();
    let mut models = Vec::new();
    for architecture in [Architecture::Lstm, Architecture::Transformer] {
        let form = reqwest::multipart::Form::new()
            .text("study_id", study.id.0.to_string())
            .text("label_set", "L5")
            .text("name", architecture.slug())
            .part(
                "file",
                reqwest::multipart::Part::bytes(export(&network(architecture))).file_name("m.onnx"),
            );
        let made: Value = client
            .post(format!("{base}/api/v1/models"))
            .bearer_auth(&token)
            .multipart(form)
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        models.push((architecture, made["id"].as_i64().expect("registered")));
    }
    Server {
        base,
        token,
        models,
        _dir: dir,
    }
}

async fn http(server: &Server, calls: usize) {
    let client = reqwest::Client::new();
    for (architecture, id) in &server.models {
        let window: Vec<Vec<f32>> = (0..WINDOW).map(frame).collect();
        let body = json!({ "windows": [window] }).to_string();
        let url = format!("{}/api/v1/models/{id}/predict", server.base);
        let mut latencies = Vec::with_capacity(calls);
        for k in 0..calls + 50 {
            let t = Instant::now();
            let r = client
                .post(&url)
                .bearer_auth(&server.token)
                .header("content-type", "application/json")
                .body(body.clone())
                .send()
                .await
                .unwrap();
            assert!(r.status().is_success());
            r.bytes().await.unwrap();
            // The first calls load the sessions and warm the connection.
            if k >= 50 {
                latencies.push(t.elapsed());
            }
        }
        latencies.sort();
        println!(
            "{:<12} HTTP predict, one window: p50 {} p99 {}",
            architecture.title(),
            micros(quantile(&latencies, 0.5)),
            micros(quantile(&latencies, 0.99)),
        );
    }
}

/// One robot: a frame every 1/30 s for `seconds`, each answer's round trip, and how many
/// frames went unanswered.
async fn robot(url: String, token: String, seconds: u64, offset: usize) -> (Vec<Duration>, usize) {
    let mut request = url.into_client_request().unwrap();
    request
        .headers_mut()
        .insert("authorization", format!("Bearer {token}").parse().unwrap());
    let (socket, _) = tokio_tungstenite::connect_async(request).await.unwrap();
    let (mut tx, mut rx) = socket.split();
    let frames = (seconds * 30) as usize;
    let sent: Arc<std::sync::Mutex<Vec<Instant>>> = Arc::default();
    let sender = {
        let sent = sent.clone();
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_nanos(1_000_000_000 / 30));
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
            for k in 0..frames {
                tick.tick().await;
                sent.lock().unwrap().push(Instant::now());
                let msg = json!({"features": frame(offset + k), "seq": k}).to_string();
                tx.send(Message::text(msg)).await.unwrap();
            }
            tx
        })
    };
    let mut rtts = Vec::with_capacity(frames);
    let deadline = Duration::from_secs(seconds + 5);
    let started = Instant::now();
    while rtts.len() < frames && started.elapsed() < deadline {
        let Ok(Some(Ok(reply))) = tokio::time::timeout(Duration::from_secs(2), rx.next()).await
        else {
            break;
        };
        let got = Instant::now();
        let v: Value = serde_json::from_str(reply.to_text().unwrap()).unwrap();
        let seq = v["seq"].as_u64().unwrap() as usize;
        assert!(v["status"] == "ok" || v["status"] == "warming_up", "{v}");
        rtts.push(got - sent.lock().unwrap()[seq]);
    }
    let mut tx = sender.await.unwrap();
    let _ = tx.close().await;
    let missing = frames - rtts.len();
    (rtts, missing)
}

async fn streams(server: &Server, seconds: u64) {
    for (architecture, id) in &server.models {
        let url = format!("{}/api/v1/models/{id}/stream", server.base).replacen("http", "ws", 1);
        let robots: Vec<_> = (0..10)
            .map(|r| tokio::spawn(robot(url.clone(), server.token.clone(), seconds, r * 1000)))
            .collect();
        let mut all = Vec::new();
        let mut missing = 0;
        for r in robots {
            let (rtts, m) = r.await.unwrap();
            all.extend(rtts);
            missing += m;
        }
        all.sort();
        println!(
            "{:<12} stream, 10 robots × 30 Hz × {seconds} s: {} frames answered, {missing} unanswered; round trip p50 {} p99 {} max {}",
            architecture.title(),
            all.len(),
            micros(quantile(&all, 0.5)),
            micros(quantile(&all, 0.99)),
            micros(*all.last().unwrap()),
        );
    }
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let runtime = Runtime::load(None);
    if let Err(e) = runtime.environment() {
        eprintln!("{e}");
        std::process::exit(1);
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("machine: {cores} cores; ONNX Runtime 1.31.1, one intra-op thread per session");
    for architecture in [Architecture::Lstm, Architecture::Transformer] {
        in_process(architecture, if quick { 1_000 } else { 5_000 });
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let server = server().await;
        http(&server, if quick { 300 } else { 2_000 }).await;
        streams(&server, if quick { 5 } else { 20 }).await;
    });
}
