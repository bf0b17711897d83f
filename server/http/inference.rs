//! Robots asking a registered model where to look: ONNX download, `predict` on windows,
//! a WebSocket stream of frames, and external ONNX models registered by upload. Models run
//! in ONNX Runtime ([`crate::infer`]); without its library these answer 503 with what to
//! install.

use std::collections::BTreeMap;
use std::sync::Arc;

use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade, close_code};
use axum::extract::{DefaultBodyLimit, State};
use axum::http::HeaderMap;
use axum::http::header::{HOST, ORIGIN};
use axum::response::Response;
use serde::{Deserialize, Serialize};
use utoipa_axum::router::{OpenApiRouter, UtoipaMethodRouterExt};
use utoipa_axum::routes;

use super::auth::{Credential, Infer, StudyAccess};
use super::error::{HttpError, HttpResult};
use super::extract::Json;
use super::{AppState, download};
use crate::ids::ModelId;
use crate::infer::Loaded;
use crate::infer::stream::Stream;
use crate::infer::target::Decision;
use crate::learn::WINDOW;
use crate::scene::FEATURES;
use crate::store::models::{self, Model};
use crate::study::Invalid;

/// Windows one `predict` call may carry (a robot sends one; a lab's script, a video's worth
/// in a few calls).
const MAX_WINDOWS: usize = 1024;
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(onnx_api))
        .routes(routes!(predict_api).layer(DefaultBodyLimit::max(32 << 20)))
        .routes(routes!(stream_api))
}

#[utoipa::path(get, path = "/api/v1/models/{model_id}/onnx", tag = "inference",
    params(("model_id" = i64, Path)),
    responses((status = 200, content_type = "application/octet-stream", description = "ONNX (opset 17): input `features` [batch, 30, 28] raw, output `probabilities` [batch, labels]; labels, label set, window, feature order and provenance in metadata_props")))]
async fn onnx_api(
    State(state): State<AppState>,
    access: StudyAccess<Infer>,
) -> HttpResult<Response> {
    let model = models::get(&state.store.db, ModelId(access.target)).await?;
    let bytes = state.inference().onnx(&model).await?;
    Ok(download::file(
        bytes,
        "application/octet-stream",
        &format!("gaze-model-{}.onnx", model.id),
    ))
}

/// Windows of raw scene features: each 30 frames of the 28 features in docs/ARCHITECTURE.md's order,
/// the last frame the newest.
#[derive(Deserialize, utoipa::ToSchema)]
struct PredictRequest {
    #[schema(value_type = Vec<Vec<Vec<f32>>>)]
    windows: Bounded<Bounded<Bounded<f32, { FEATURES + 1 }>, { WINDOW + 1 }>, MAX_WINDOWS>,
}

/// A JSON array read only up to `N` elements: the body's size alone would let a request of
/// ten million empty windows take gigabytes before it could be refused. One element more
/// than a window's frames or a frame's features is kept, so the refusal can say which.
struct Bounded<T, const N: usize>(Vec<T>);

impl<'de, T: Deserialize<'de>, const N: usize> Deserialize<'de> for Bounded<T, N> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit<T, const N: usize>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>, const N: usize> serde::de::Visitor<'de> for Visit<T, N> {
            type Value = Bounded<T, N>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "an array of at most {N} elements")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some(item) = seq.next_element()? {
                    if out.len() == N {
                        return Err(serde::de::Error::custom(format!(
                            "more than {N} elements in an array"
                        )));
                    }
                    out.push(item);
                }
                Ok(Bounded(out))
            }
        }
        d.deserialize_seq(Visit::<T, N>(std::marker::PhantomData))
    }
}

/// What the model decides for one window.
#[derive(Serialize, utoipa::ToSchema)]
struct Prediction {
    /// The label to look at (the most probable).
    target: String,
    /// The head yaw to turn to: the target person's angle in the latest frame of the window
    /// that has them (none when no frame has them), 0° for the box.
    yaw_deg: Option<f32>,
    /// Every label, most probable first.
    ranking: Vec<String>,
    probabilities: BTreeMap<String, f32>,
}

impl Prediction {
    fn new(d: Decision, labels: &[String]) -> Prediction {
        Prediction {
            probabilities: labels.iter().cloned().zip(d.probabilities).collect(),
            target: d.target,
            yaw_deg: d.yaw_deg,
            ranking: d.ranking,
        }
    }
}

#[derive(Serialize, utoipa::ToSchema)]
struct PredictResponse {
    model_id: ModelId,
    labels: Vec<String>,
    predictions: Vec<Prediction>,
}

fn flatten(
    windows: &[Bounded<Bounded<f32, { FEATURES + 1 }>, { WINDOW + 1 }>],
) -> Result<Vec<f32>, Invalid> {
    let field = "windows";
    // More than MAX_WINDOWS were refused while the body was read.
    if windows.is_empty() {
        return Err(Invalid::new(
            field,
            format!("send 1 to {MAX_WINDOWS} windows, not none"),
        ));
    }
    let mut x = Vec::with_capacity(windows.len() * WINDOW * FEATURES);
    for (w, window) in windows.iter().enumerate() {
        if window.0.len() != WINDOW {
            return Err(Invalid::new(
                field,
                format!(
                    "window {w} has {} frames; a window is {WINDOW} frames of {FEATURES} features",
                    window.0.len()
                ),
            ));
        }
        for (f, Bounded(frame)) in window.0.iter().enumerate() {
            frame_features(frame)
                .map_err(|why| Invalid::new(field, format!("window {w}, frame {f}: {why}")))?;
            x.extend_from_slice(frame);
        }
    }
    Ok(x)
}

/// Why a frame is not 28 finite features.
fn frame_features(frame: &[f32]) -> Result<[f32; FEATURES], String> {
    let values: [f32; FEATURES] = frame
        .try_into()
        .map_err(|_| format!("has {} features, not {FEATURES}", frame.len()))?;
    match values.iter().position(|v| !v.is_finite()) {
        Some(k) => Err(format!("feature {k} is not a finite number")),
        None => Ok(values),
    }
}

/// Where to look, per window: probabilities by label, the ranking, and the head yaw.
#[utoipa::path(post, path = "/api/v1/models/{model_id}/predict", tag = "inference",
    params(("model_id" = i64, Path)), request_body = PredictRequest,
    responses((status = 200, body = PredictResponse), (status = 422), (status = 503, description = "ONNX Runtime is not installed")))]
async fn predict_api(
    State(state): State<AppState>,
    access: StudyAccess<Infer>,
    Json(body): Json<PredictRequest>,
) -> HttpResult<Json<PredictResponse>> {
    let model = models::get(&state.store.db, ModelId(access.target)).await?;
    let x = flatten(&body.windows.0)?;
    let inference = state.inference();
    let loaded = inference.loaded(&model).await?;
    let labels = model.label_set.names();
    let found = inference.decisions(&model, &loaded, x).await?;
    Ok(Json(PredictResponse {
        model_id: model.id,
        predictions: found
            .into_iter()
            .map(|d| Prediction::new(d, &labels))
            .collect(),
        labels,
    }))
}

/// One frame from a robot: its 28 features, and any number to echo back (`seq`).
#[derive(Deserialize)]
struct StreamFrame {
    features: Vec<f32>,
    #[serde(default)]
    seq: Option<serde_json::Value>,
}

/// A robot's stream (WebSocket): send `{"features": [28 numbers], "seq": …}` per frame; each
/// frame is answered, in order, with `{"status": "warming_up", "needed": n}` until 30 frames
/// exist, then `{"status": "ok", "target", "yaw_deg", "ranking", "probabilities"}` for the
/// last 30. A malformed frame is answered `{"status": "error", "message"}` and not kept.
/// When the credential that opened the stream is revoked (or expires, or its account is
/// disabled), the stream is closed with code 1008 and the reason.
#[utoipa::path(get, path = "/api/v1/models/{model_id}/stream", tag = "inference",
    params(("model_id" = i64, Path)),
    responses((status = 101, description = "WebSocket"), (status = 503, description = "ONNX Runtime is not installed")))]
async fn stream_api(
    State(state): State<AppState>,
    access: StudyAccess<Infer>,
    credential: Credential,
    headers: HeaderMap,
    upgrade: WebSocketUpgrade,
) -> HttpResult<Response> {
    // The upgrade is a GET, which the CSRF check leaves alone: a page of another site must
    // not open a stream with a logged-in user's cookie. Robots send no Origin.
    if let Some(origin) = headers.get(ORIGIN) {
        let host = headers
            .get(HOST)
            .and_then(|h| h.to_str().ok())
            .unwrap_or("");
        let same = origin
            .to_str()
            .ok()
            .and_then(|o| o.split_once("://"))
            .is_some_and(|(_, rest)| rest == host);
        if !same {
            return Err(HttpError::Forbidden(
                "a stream may only be opened from gazelab's own pages or by a robot",
            ));
        }
    }
    let model = models::get(&state.store.db, ModelId(access.target)).await?;
    // Load before upgrading, so a missing runtime or a broken model is an HTTP answer.
    let loaded = state.inference().loaded(&model).await?;
    let labels = model.label_set.names();
    let revoked = credential.revoked(state.clone());
    Ok(upgrade.on_upgrade(move |socket| stream(socket, state, model, loaded, labels, revoked)))
}

async fn stream(
    mut socket: WebSocket,
    state: AppState,
    model: Model,
    loaded: Arc<Loaded>,
    labels: Vec<String>,
    revoked: impl std::future::Future<Output = ()>,
) {
    let mut frames = Stream::default();
    let mut revoked = std::pin::pin!(revoked);
    loop {
        let message = tokio::select! {
            m = socket.recv() => m,
            () = &mut revoked => {
                let close = CloseFrame {
                    code: close_code::POLICY,
                    reason: "the credential that opened this stream was revoked".into(),
                };
                let _ = socket.send(Message::Close(Some(close))).await;
                break;
            }
        };
        let Some(Ok(message)) = message else { break };
        let text = match message {
            Message::Text(t) => t,
            Message::Close(_) => break,
            // Pings are answered by axum; binary frames are not part of the protocol.
            Message::Binary(_) => "binary".into(),
            _ => continue,
        };
        let answer = answer(&state, &model, &mut frames, &loaded, &labels, text.as_str()).await;
        if socket
            .send(Message::Text(answer.to_string().into()))
            .await
            .is_err()
        {
            break;
        }
    }
}

async fn answer(
    state: &AppState,
    model: &Model,
    frames: &mut Stream,
    loaded: &Arc<Loaded>,
    labels: &[String],
    text: &str,
) -> serde_json::Value {
    let error = |message: String| serde_json::json!({"status": "error", "message": message});
    let frame: StreamFrame = match serde_json::from_str(text) {
        Ok(f) => f,
        Err(e) => {
            return error(format!(
                "send one frame as {{\"features\": [{FEATURES} numbers]}}: {e}"
            ));
        }
    };
    let features = match frame_features(&frame.features) {
        Ok(f) => f,
        Err(why) => return error(format!("the frame {why}")),
    };
    let Some(window) = frames.push(features) else {
        return serde_json::json!({
            "status": "warming_up", "seq": frame.seq, "frame": frames.received,
            "needed": frames.missing(),
        });
    };
    match state.inference().decisions(model, loaded, window).await {
        Ok(mut d) => {
            let p = Prediction::new(d.remove(0), labels);
            serde_json::json!({
                "status": "ok", "seq": frame.seq, "frame": frames.received,
                "target": p.target, "yaw_deg": p.yaw_deg, "ranking": p.ranking,
                "probabilities": p.probabilities,
            })
        }
        Err(e) => error(e.to_string()),
    }
}
