//! A model replayed over a video: its gaze target on every frame beside where the
//! participants looked, the agreement between the two, as a page that plays the video with
//! the model's target outlined, as JSON and as CSV.

use askama::Template;
use axum::extract::State;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::{Manage, StudyAccess};
use super::download::Format;
use super::error::{HttpError, HttpResult};
use super::extract::Query;
use super::labels::{Timeline, runs, timeline};
use super::render::PageCtx;
use super::{AppState, download};
use crate::app::replay::{self, Replay};
use crate::gaze::labels::{self, LabelSet};
use crate::ids::{ModelId, RecordingId, VideoId};
use crate::infer::replay::{Agreement, ReplayFrame};
use crate::store::models::{self, Model};
use crate::store::studies::Study;
use crate::store::videos;
use crate::study::Group;
use crate::study::Invalid;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(replay_api))
        .routes(routes!(replay_page))
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct ReplayQuery {
    /// The video to replay the model over (one of the model's study); the page offers a
    /// choice when it is left out.
    video: Option<i64>,
    /// `json` (default) or `csv`.
    format: Option<String>,
}

#[derive(Serialize, utoipa::ToSchema)]
struct FrameView {
    frame: usize,
    /// The model's target; none before the first full window.
    target: Option<String>,
    /// The region the target is drawn as (`person2.body`, `box`, …), as in the video's
    /// regions.
    region: Option<String>,
    yaw_deg: Option<f32>,
    labelled: usize,
    agreeing: usize,
}

#[derive(Serialize, utoipa::ToSchema)]
struct ParticipantAgreement {
    recording_id: RecordingId,
    code: String,
    group: Group,
    /// The share of this participant's labelled frames on the model's target.
    agreement: f64,
}

#[derive(Serialize, utoipa::ToSchema)]
struct ReplayView {
    model_id: ModelId,
    video_id: VideoId,
    label_set: LabelSet,
    labels: Vec<String>,
    fps: f64,
    /// Share of all participants' labels on the model's target.
    agreement: f64,
    /// How often two participants look at the same label, on the same frames.
    people_agreement: f64,
    participants: Vec<ParticipantAgreement>,
    frames: Vec<FrameView>,
}

fn view(run: &Replay) -> ReplayView {
    let names = run.set.names();
    ReplayView {
        model_id: run.model.id,
        video_id: run.video.id,
        label_set: run.set,
        fps: run.video.fps,
        agreement: run.agreement.model,
        people_agreement: run.agreement.people,
        participants: run
            .people
            .iter()
            .zip(&run.agreement.participants)
            .map(|(l, a)| ParticipantAgreement {
                recording_id: l.recording.id,
                code: l.recording.participant_code.clone(),
                group: l.recording.participant_group,
                agreement: *a,
            })
            .collect(),
        frames: run
            .frames
            .iter()
            .map(|f| FrameView {
                frame: f.frame,
                target: f.target.map(|t| names[t].clone()),
                region: f.target.and_then(|t| run.set.slot(t)).map(|s| s.name()),
                yaw_deg: run.decision(f.frame).and_then(|d| d.yaw_deg),
                labelled: f.labelled,
                agreeing: f.agreeing,
            })
            .collect(),
        labels: names,
    }
}

/// One row per frame: the model's target, yaw and probabilities, the participants'
/// agreement, and each participant's label.
fn csv(run: &Replay) -> Vec<u8> {
    let names = run.set.names();
    let header = ["frame", "time_s", "model_target", "yaw_deg"]
        .map(String::from)
        .into_iter()
        .chain(names.iter().map(|n| format!("p_{n}")))
        .chain(["labelled", "agreeing"].map(String::from))
        .chain(
            run.people
                .iter()
                .map(|l| l.recording.participant_code.clone()),
        )
        .collect();
    let people: Vec<Vec<Option<String>>> = run
        .people
        .iter()
        .map(|l| l.labels.iter().map(|x| labels::name(*x, run.set)).collect())
        .collect();
    let records = run.frames.iter().map(|f| {
        let d = run.decision(f.frame);
        let mut row = vec![
            f.frame.to_string(),
            format!("{:.3}", f.frame as f64 / run.video.fps),
            d.map(|d| d.target.clone()).unwrap_or_default(),
            d.and_then(|d| d.yaw_deg)
                .map(|y| y.to_string())
                .unwrap_or_default(),
        ];
        row.extend((0..names.len()).map(|k| {
            d.map(|d| format!("{:.6}", d.probabilities[k]))
                .unwrap_or_default()
        }));
        row.push(f.labelled.to_string());
        row.push(f.agreeing.to_string());
        row.extend(
            people
                .iter()
                .map(|p| p.get(f.frame).cloned().flatten().unwrap_or_default()),
        );
        row
    });
    crate::sheet::csv_bytes(header, records)
}

fn video_of(q: &ReplayQuery) -> HttpResult<VideoId> {
    q.video
        .map(VideoId)
        .ok_or_else(|| Invalid::new("video", "choose the video to replay the model over").into())
}

/// The model's target, yaw and the participants' agreement on every frame of a video.
#[utoipa::path(get, path = "/api/v1/models/{model_id}/replay", tag = "inference",
    params(("model_id" = i64, Path), ReplayQuery),
    responses((status = 200, body = ReplayView, description = "JSON, or CSV with format=csv"), (status = 422), (status = 503)))]
async fn replay_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<ReplayQuery>,
) -> HttpResult<Response> {
    let run = replay::run(
        state.inference(),
        access.study.id,
        ModelId(access.target),
        video_of(&q)?,
    )
    .await?;
    Ok(
        match Format::negotiate(q.format.as_deref(), &[Format::Json, Format::Csv])? {
            Format::Json => axum::Json(view(&run)).into_response(),
            _ => download::csv(
                csv(&run),
                &format!("replay-model-{}-video-{}.csv", run.model.id, run.video.id),
            ),
        },
    )
}

#[derive(Template)]
#[template(path = "models/replay.html")]
struct ReplayPage {
    ctx: PageCtx,
    study: Study,
    model: Model,
    videos: Vec<videos::Video>,
    chosen: Option<Chosen>,
    /// Why the chosen video could not be replayed.
    error: Option<String>,
    /// The video asked for, chosen in the form even when it failed.
    asked: Option<i64>,
}

/// What the page shows once a video is chosen.
struct Chosen {
    video: videos::Video,
    /// The replay as the API gives it, for the page's script (no second computation).
    json: String,
    agreement: Agreement,
    /// The model's row of the timeline.
    model_runs: Vec<(f32, f32, &'static str, String)>,
    /// The agreement per frame, smoothed over a second, as an SVG polyline in the band
    /// under the model's row.
    curve: String,
    timeline: Timeline,
    participants: Vec<(String, Group, f64)>,
}

/// Top of the agreement band and its height, in the timeline's units.
const CURVE_TOP: f32 = 20.0;
const CURVE_H: f32 = 50.0;

fn curve(frames: &[ReplayFrame], fps: f64) -> String {
    let n = frames.len().max(1) as f32;
    let half = (fps / 2.0).round().max(1.0) as usize;
    let mut points = Vec::new();
    for (k, f) in frames.iter().enumerate() {
        if f.target.is_none() || k % 3 != 0 {
            continue;
        }
        let around = &frames[k.saturating_sub(half)..(k + half).min(frames.len())];
        let (a, l) = around
            .iter()
            .filter(|f| f.target.is_some())
            .fold((0, 0), |(a, l), f| (a + f.agreeing, l + f.labelled));
        if l > 0 {
            let share = a as f32 / l as f32;
            points.push(format!(
                "{:.1},{:.1}",
                k as f32 / n * 1000.0,
                CURVE_TOP + CURVE_H * (1.0 - share)
            ));
        }
    }
    points.join(" ")
}

/// Replays the model over a video: the video plays with the model's target outlined,
/// above the model's timeline row, its agreement with the participants, and their rows.
#[utoipa::path(get, path = "/models/{model_id}/replay", tag = "pages",
    params(("model_id" = i64, Path), ReplayQuery), responses((status = 200), (status = 422), (status = 503)))]
async fn replay_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<ReplayQuery>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let model = models::get(&state.store.db, ModelId(access.target)).await?;
    let all = videos::list(&state.store.db, access.study.id).await?;
    let (chosen, error) = match q.video {
        None => (None, None),
        Some(v) => {
            match replay::run(state.inference(), access.study.id, model.id, VideoId(v)).await {
                Ok(run) => (Some(chosen(run)?), None),
                // A refusal (another study's video, too short, no ONNX Runtime) is said on the
                // page, with the form to choose again.
                Err(e) => match HttpError::from(e) {
                    e @ HttpError::Internal(_) => return Err(e),
                    e => (None, Some((e.status(), e.to_string()))),
                },
            }
        }
    };
    let page = ReplayPage {
        ctx: ctx.clone(),
        study: access.study,
        model,
        videos: all,
        chosen,
        error: error.as_ref().map(|(_, m)| m.clone()),
        asked: q.video,
    };
    Ok(match error {
        Some((status, _)) => ctx.render(status, &page),
        None => ctx.ok(&page),
    })
}

fn chosen(run: Replay) -> HttpResult<Chosen> {
    let targets: Vec<Option<usize>> = run.frames.iter().map(|f| f.target).collect();
    // Inside a <script> element: no "</script>" may appear, so every '<' is escaped.
    let json = serde_json::to_string(&view(&run))
        .map_err(HttpError::internal)?
        .replace('<', "\\u003c");
    Ok(Chosen {
        json,
        model_runs: runs(&targets, run.set),
        curve: curve(&run.frames, run.video.fps),
        participants: run
            .people
            .iter()
            .zip(&run.agreement.participants)
            .map(|(l, a)| {
                let p = &l.recording;
                (p.participant_code.clone(), p.participant_group, *a)
            })
            .collect(),
        timeline: timeline(&run.people, run.set, CURVE_TOP + CURVE_H + 10.0),
        agreement: run.agreement,
        video: run.video,
    })
}

impl ReplayPage {
    fn curve_top(&self) -> f32 {
        CURVE_TOP
    }

    fn curve_bottom(&self) -> f32 {
        CURVE_TOP + CURVE_H
    }
}
