//! Robots asking a model where to look: the ONNX download run in ONNX Runtime, `predict`,
//! the WebSocket stream, external ONNX models, and the 503 of a server without the runtime.

use futures_util::{SinkExt, StreamExt};
use gazelab::infer::{Loaded, Runtime};
use gazelab::learn::model::{Architecture, Layers};
use gazelab::learn::network::{self, Network};
use gazelab::learn::onnx::{self, Description, proto};
use prost::Message as _;
use reqwest::StatusCode;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::{Message, client::IntoClientRequest};

use crate::helpers::{Api, message};
use crate::jobs::{demo, small};
use crate::models::trained;

/// The first video's scene features, frame by frame.
async fn video_features(api: &Api, study: i64) -> Vec<Vec<f32>> {
    let videos = api.get(&format!("/api/v1/studies/{study}/videos")).await.1;
    let video = videos[0]["id"].as_i64().unwrap();
    let features = api.get(&format!("/api/v1/videos/{video}/features")).await.1;
    serde_json::from_value(features["frames"].clone()).unwrap()
}

async fn bytes(api: &Api, path: &str) -> Vec<u8> {
    let response = api
        .request(reqwest::Method::GET, path)
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK, "{path}");
    response.bytes().await.unwrap().to_vec()
}

fn closest(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

fn probabilities(prediction: &Value, labels: &[&str]) -> Vec<f32> {
    labels
        .iter()
        .map(|l| prediction["probabilities"][l].as_f64().unwrap() as f32)
        .collect()
}

async fn predictions_of(api: &Api, model: i64, window: &[Vec<f32>]) -> Value {
    let (status, answer) = api
        .post(
            &format!("/api/v1/models/{model}/predict"),
            json!({ "windows": [window] }),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    answer["predictions"][0].clone()
}

const L5: [&str; 5] = ["person1", "person2", "person3", "person4", "box"];

#[tokio::test]
async fn a_trained_model_downloads_as_onnx_and_answers_predict_and_the_stream() {
    let (app, api, study, children) = demo(1).await;
    let model = trained(&api, study, children, small(1, 40)).await;
    let frames = video_features(&api, study).await;
    let starts = [0usize, 500, 1234];
    let windows: Vec<Vec<Vec<f32>>> = starts.iter().map(|s| frames[*s..s + 30].to_vec()).collect();
    let flat: Vec<f32> = windows.iter().flatten().flatten().copied().collect();

    // The ONNX file, run in ONNX Runtime, gives the training engine's probabilities.
    let file = bytes(&api, &format!("/api/v1/models/{model}/onnx")).await;
    let weights = bytes(&api, &format!("/api/v1/models/{model}/weights")).await;
    let all = network::load(&weights, Architecture::Lstm, 5, &network::names(2))
        .unwrap()
        .pop()
        .unwrap();
    let engine = all.probabilities(&flat).unwrap();
    let stop = ort::session::RunOptions::new().unwrap();
    let runtime = Loaded::new(Runtime::load(None), file.clone(), &stop).unwrap();
    let ort = runtime.probabilities(&flat, &stop).unwrap();
    for (a, b) in engine.iter().zip(&ort) {
        assert!(closest(a, b) <= 1e-5, "{a:?} vs {b:?}");
    }
    let meta = onnx::metadata(&file).unwrap();
    let get = |k: &str| meta.iter().find(|(key, _)| key == k).unwrap().1.clone();
    assert_eq!(get("labels"), json!(L5).to_string());
    assert_eq!(get("label_set"), "L5");
    let provenance: Value = serde_json::from_str(&get("provenance")).unwrap();
    assert_eq!(provenance["gazelab_model"], model);

    // predict: per window the probabilities by label, the ranking and the yaw.
    let (status, answer) = api
        .post(
            &format!("/api/v1/models/{model}/predict"),
            json!({ "windows": windows }),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    let predictions = answer["predictions"].as_array().unwrap();
    assert_eq!(predictions.len(), 3);
    for ((p, expected), window) in predictions.iter().zip(&engine).zip(&windows) {
        assert!(closest(&probabilities(p, &L5), expected) <= 1e-5, "{p}");
        let best = (0..5)
            .max_by(|a, b| expected[*a].total_cmp(&expected[*b]))
            .unwrap();
        assert_eq!(p["target"], L5[best]);
        assert_eq!(p["ranking"][0], L5[best]);
        // The person's angle where last seen in the window; the box straight ahead.
        let yaw = match best {
            4 => Some(0.0),
            p => window
                .iter()
                .rev()
                .find(|f| f[p * 7] > 0.5)
                .map(|f| f[p * 7 + 5]),
        };
        assert_eq!(p["yaw_deg"].as_f64().map(|y| y as f32), yaw, "{p}");
    }
    // A window of the wrong length is named.
    let (status, refused) = api
        .post(
            &format!("/api/v1/models/{model}/predict"),
            json!({ "windows": [frames[..29].to_vec()] }),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        message(&refused).contains("window 0 has 29 frames"),
        "{refused}"
    );
    // So is a request of more windows than one call may carry, before it is read whole.
    let (status, refused) = api
        .post(
            &format!("/api/v1/models/{model}/predict"),
            json!({ "windows": vec![Vec::<Vec<f32>>::new(); 1025] }),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(message(&refused).contains("more than 1024"), "{refused}");

    // The replay over the video: no decision for the first 30 frames, then the window of
    // the 30 before each frame; the agreement is the share of labels on the target.
    let videos = api.get(&format!("/api/v1/studies/{study}/videos")).await.1;
    let video = videos[0]["id"].as_i64().unwrap();
    let (status, replay) = api
        .get(&format!("/api/v1/models/{model}/replay?video={video}"))
        .await;
    assert_eq!(status, StatusCode::OK, "{replay}");
    let rows = replay["frames"].as_array().unwrap();
    assert_eq!(rows.len(), frames.len());
    assert_eq!(rows[29]["target"], Value::Null);
    let first = &predictions_of(&api, model, &frames[500..530]).await;
    assert_eq!(rows[530]["target"], first["target"], "{}", rows[530]);
    assert_eq!(rows[530]["yaw_deg"], first["yaw_deg"]);
    let (agreeing, labelled) = rows.iter().fold((0, 0), |(a, l), r| {
        (
            a + r["agreeing"].as_i64().unwrap(),
            l + r["labelled"].as_i64().unwrap(),
        )
    });
    assert!(labelled > 0);
    let share = replay["agreement"].as_f64().unwrap();
    assert!(
        (share - agreeing as f64 / labelled as f64).abs() < 1e-9,
        "{share}"
    );
    assert!(replay["participants"].as_array().unwrap().len() > 1);
    let csv = api
        .text(&format!(
            "/api/v1/models/{model}/replay?video={video}&format=csv"
        ))
        .await;
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("frame,time_s,model_target,yaw_deg,p_person1,"),
        "{header}"
    );
    assert_eq!(lines.count(), frames.len());
    let (status, refused) = api
        .get(&format!("/api/v1/models/{model}/replay?video=999"))
        .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert_eq!(message(&refused), "video not found", "{refused}");

    // The stream: warming up for 29 frames, then a decision per frame on the last 30.
    let url = app
        .url(&format!("/api/v1/models/{model}/stream"))
        .replacen("http", "ws", 1);
    let mut request = url.into_client_request().unwrap();
    let token = api.token();
    request
        .headers_mut()
        .insert("authorization", format!("Bearer {token}").parse().unwrap());
    let (mut socket, _) = tokio_tungstenite::connect_async(request).await.unwrap();
    let mut last = Value::Null;
    for (k, frame) in frames[500..531].iter().enumerate() {
        socket
            .send(Message::text(
                json!({"features": frame, "seq": k}).to_string(),
            ))
            .await
            .unwrap();
        let reply: Value =
            serde_json::from_str(socket.next().await.unwrap().unwrap().to_text().unwrap()).unwrap();
        assert_eq!(reply["seq"], k, "{reply}");
        if k < 29 {
            assert_eq!(reply["status"], "warming_up", "{reply}");
            assert_eq!(reply["needed"], 29 - k);
        } else {
            assert_eq!(reply["status"], "ok", "{reply}");
        }
        last = reply;
    }
    // The 31st frame's window is frames 501..531.
    let expected = all.probabilities(&frames[501..531].concat()).unwrap();
    assert!(
        closest(&probabilities(&last, &L5), &expected[0]) <= 1e-5,
        "{last}"
    );
    // A malformed frame is answered and not kept; the stream goes on.
    socket
        .send(Message::text(json!({"features": [1.0, 2.0]}).to_string()))
        .await
        .unwrap();
    let reply: Value =
        serde_json::from_str(socket.next().await.unwrap().unwrap().to_text().unwrap()).unwrap();
    assert_eq!(reply["status"], "error");
    assert!(reply["message"].as_str().unwrap().contains("28"), "{reply}");
    socket.close(None).await.unwrap();

    // A page of another site cannot open a stream with the user's credentials.
    let mut foreign = app
        .url(&format!("/api/v1/models/{model}/stream"))
        .replacen("http", "ws", 1)
        .into_client_request()
        .unwrap();
    foreign
        .headers_mut()
        .insert("authorization", format!("Bearer {token}").parse().unwrap());
    foreign
        .headers_mut()
        .insert("origin", "https://elsewhere.example".parse().unwrap());
    match tokio_tungstenite::connect_async(foreign).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => {
            assert_eq!(r.status(), StatusCode::FORBIDDEN)
        }
        other => panic!("a foreign origin was let in: {:?}", other.map(|_| ())),
    }
}

/// An ONNX file as another tool would write it: a network of `labels` outputs without
/// gazelab's metadata.
pub(crate) fn foreign(labels: usize, seed: u64) -> (Vec<u8>, Network) {
    let network = Network {
        layers: Layers::new(
            Architecture::Transformer,
            labels,
            seed,
            &candle_core::Device::Cpu,
        )
        .unwrap(),
        mean: [0.5; 28],
        sd: [2.0; 28],
    };
    let names: Vec<String> = (0..labels).map(|k| format!("l{k}")).collect();
    let file = onnx::export(
        &network,
        &Description {
            labels: &names,
            label_set: "",
            provenance: &json!({}),
        },
    )
    .unwrap();
    let mut model = proto::ModelProto::decode(&file[..]).unwrap();
    model.metadata_props.clear();
    model.producer_name = "tf2onnx".into();
    (model.encode_to_vec(), network)
}

pub(crate) async fn register(
    api: &Api,
    study: i64,
    set: &str,
    file: Vec<u8>,
) -> (StatusCode, Value) {
    let form = reqwest::multipart::Form::new()
        .text("study_id", study.to_string())
        .text("label_set", set.to_owned())
        .part(
            "file",
            reqwest::multipart::Part::bytes(file).file_name("keras-gaze.onnx"),
        );
    crate::helpers::json(
        api.request(reqwest::Method::POST, "/api/v1/models")
            .multipart(form)
            .send()
            .await
            .unwrap(),
    )
    .await
}

#[tokio::test]
async fn an_external_onnx_model_is_checked_registered_and_used() {
    let app = crate::helpers::spawn_app().await;
    let (study, api) = app.demo().await;
    let study = study.0;
    let files_before = app.stored_files();

    // Refused, each with its reason, and nothing stays behind.
    let (status, refused) = register(&api, study, "L5", b"not a model".to_vec()).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{refused}");
    assert!(message(&refused).contains("not an ONNX model"), "{refused}");
    let (status, refused) = register(&api, study, "L13", foreign(5, 1).0).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{refused}");
    assert!(
        message(&refused).contains("gives 5 probabilities per window; L13 has 13 labels"),
        "{refused}"
    );
    let (status, refused) = register(&api, study, "L7", foreign(5, 1).0).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{refused}");
    assert_eq!(app.count("models").await, 0);
    assert_eq!(app.stored_files(), files_before);

    // Accepted: registered as external, and it answers predict as the network would.
    let (file, network) = foreign(5, 2);
    let (status, model) = register(&api, study, "L5", file.clone()).await;
    assert_eq!(status, StatusCode::CREATED, "{model}");
    assert_eq!(
        (&model["source"], &model["name"]),
        (&json!("external"), &json!("keras-gaze"))
    );
    assert_eq!(model["labels"], json!(L5));
    let id = model["id"].as_i64().unwrap();
    let frames = video_features(&api, study).await;
    let window = frames[100..130].to_vec();
    let (status, answer) = api
        .post(
            &format!("/api/v1/models/{id}/predict"),
            json!({ "windows": [window] }),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{answer}");
    let expected = network.probabilities(&frames[100..130].concat()).unwrap();
    assert!(closest(&probabilities(&answer["predictions"][0], &L5), &expected[0]) <= 1e-5);
    // Its ONNX download is the uploaded file.
    assert_eq!(
        bytes(&api, &format!("/api/v1/models/{id}/onnx")).await,
        file
    );
    let (_, listed) = api.get(&format!("/api/v1/studies/{study}/models")).await;
    assert_eq!(listed[0]["source"], "external");

    // The models page's form: a refusal re-renders the page with the reason; a fitting
    // file lands on its model page.
    let browser = app
        .try_login(gazelab::demo::DEMO_EMAIL, gazelab::demo::DEMO_PASSWORD)
        .await
        .ok()
        .unwrap();
    let page_upload = |set: &str, file: Vec<u8>| {
        let form = reqwest::multipart::Form::new()
            .text("_csrf", browser.csrf.clone())
            .text("label_set", set.to_owned())
            .text("name", "from the page")
            .part(
                "file",
                reqwest::multipart::Part::bytes(file).file_name("m.onnx"),
            );
        browser
            .client
            .post(app.url(&format!("/studies/{study}/models/external")))
            .multipart(form)
            .send()
    };
    let refused = page_upload("L13", foreign(5, 4).0).await.unwrap();
    assert_eq!(refused.status(), StatusCode::UNPROCESSABLE_ENTITY);
    let html = refused.text().await.unwrap();
    assert!(html.contains("id=\"external-error\"") && html.contains("L13 has 13 labels"));
    let done = page_upload("L5", foreign(5, 4).0).await.unwrap();
    assert_eq!(done.status(), StatusCode::SEE_OTHER);
    let location = done.headers()["location"].to_str().unwrap().to_owned();
    let page = browser.get(&location).await.text().await.unwrap();
    assert!(
        page.contains("from the page") && page.contains("Download ONNX"),
        "{page}"
    );
    assert_eq!(app.count("models").await, 2);
}

#[tokio::test]
async fn without_onnx_runtime_the_server_runs_and_inference_says_what_to_install() {
    use std::process::{Command, Stdio};
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let store = gazelab::store::Store::open(&data).await.unwrap();
    let study = gazelab::demo::seed(&store).await.unwrap();
    let admin = gazelab::store::users::find_by_email(&store.db, gazelab::demo::DEMO_EMAIL)
        .await
        .unwrap()
        .unwrap();
    let (_, token) = gazelab::store::tokens::create(&store.db, admin.id, "robot")
        .await
        .unwrap();
    let model = gazelab::store::models::create(
        &store,
        &gazelab::store::models::NewModel {
            study,
            name: "uploaded earlier".into(),
            source: gazelab::store::models::ModelSource::External,
            architecture: None,
            label_set: gazelab::gaze::labels::LabelSet::L5,
            job: None,
            dataset: None,
            config: None,
            result: None,
            spec: None,
            folds: 0,
            by: None,
        },
        &foreign(5, 3).0,
    )
    .await
    .unwrap();
    store.db.close().await;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    // No library where the server looks: a path that does not exist, a folder without
    // .onnxruntime/, an executable without the library beside it.
    let mut server = Command::new(env!("CARGO_BIN_EXE_gazelab"))
        .args(["serve", "--workers", "0", "--bind"])
        .arg(format!("127.0.0.1:{port}"))
        .arg("--data-dir")
        .arg(&data)
        .env(
            "ORT_DYLIB_PATH",
            dir.path().join("missing/libonnxruntime.so.1.31.1"),
        )
        .current_dir(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let base = format!("http://127.0.0.1:{port}");
    let api = Api::with_token(&base, &token);
    let mut up = false;
    for _ in 0..100 {
        if reqwest::get(format!("{base}/healthz"))
            .await
            .is_ok_and(|r| r.status().is_success())
        {
            up = true;
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    let result = async move {
        assert!(up, "the server did not start");
        let window = vec![vec![0.0f32; 28]; 30];
        let (status, answer) = api
            .post(
                &format!("/api/v1/models/{}/predict", model.id),
                json!({"windows": [window]}),
            )
            .await;
        assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE, "{answer}");
        assert!(
            message(&answer).contains("scripts/onnxruntime.sh"),
            "{answer}"
        );
        // What needs no runtime still works.
        bytes(&api, &format!("/api/v1/models/{}/onnx", model.id)).await;
    };
    let outcome = tokio::spawn(result).await;
    server.kill().unwrap();
    let _ = server.wait();
    outcome.unwrap();
}
