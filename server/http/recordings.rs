//! EyeLink recordings: upload (one file, one or more videos), list with quality figures,
//! per-frame gaze as JSON or CSV, and the quality page.

use askama::Template;
use axum::extract::{Request, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa_axum::router::{OpenApiRouter, UtoipaMethodRouterExt};
use utoipa_axum::routes;

use super::auth::{Manage, Staff, StudyAccess};
use super::download::Format;
use super::error::{HttpError, HttpResult};
use super::extract::{Json, Query};
use super::render::{PageCtx, redirect};
use super::upload;
use super::{AppState, download};
use crate::app::import::{self, ImportSettings, Imported, Who};
use crate::gaze::{EyeChoice, GazeFrame};
use crate::ids::{ParticipantId, RecordingId, VideoId};
use crate::store::recordings::{self, Recording};
use crate::store::studies::Study;
use crate::store::videos::{self, Video};
use crate::store::{StoreError, participants};
use crate::study::{Group, Invalid};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(upload_api).layer(axum::extract::DefaultBodyLimit::disable()))
        .routes(routes!(list_api))
        .routes(routes!(get_api, delete_api))
        .routes(routes!(frames_api))
        .routes(routes!(list_page))
        .routes(routes!(new_page))
        .routes(routes!(show_page))
        .routes(routes!(delete_page))
}

/// The multipart form of an import, for the OpenAPI document.
#[derive(utoipa::ToSchema)]
#[allow(dead_code)]
struct ImportForm {
    /// An ASC file (`.asc` or `.asc.gz`) or a Data Viewer sample report.
    #[schema(format = Binary, content_media_type = "application/octet-stream")]
    file: String,
    /// The participant's id, or use `participant_code`.
    participant: Option<i64>,
    participant_code: Option<String>,
    /// Video ids, in the order of the file's blocks (repeat the field or separate by commas).
    video: Vec<i64>,
    /// Import settings as JSON (onset patterns, eye, min_valid, screen, video_rect).
    settings: Option<ImportSettings>,
}

/// The import's participant fields: an id, or a code.
fn who(upload: &upload::Upload) -> HttpResult<Who> {
    Ok(
        match (
            upload.field("participant"),
            upload.field("participant_code"),
        ) {
            ("", "") => return Err(Invalid::new("participant", "is required").into()),
            ("", code) => Who::Code(code.to_owned()),
            (id, _) => Who::Id(
                id.parse()
                    .map(ParticipantId)
                    .map_err(|_| Invalid::new("participant", "must be a participant id"))?,
            ),
        },
    )
}

/// The import's videos, in the order of the file's blocks.
fn video_ids(upload: &upload::Upload) -> HttpResult<Vec<VideoId>> {
    upload
        .list("video")
        .iter()
        .map(|raw| {
            raw.parse().map(VideoId).map_err(|_| {
                HttpError::from(Invalid::new("video", format!("'{raw}' is not a video id")))
            })
        })
        .collect()
}

/// Imports an EyeLink file for a participant: each block with a video onset becomes a
/// recording of the next listed video, with its gaze per video frame.
#[utoipa::path(post, path = "/api/v1/recordings", tag = "recordings",
    request_body(content = ImportForm, content_type = "multipart/form-data"),
    responses((status = 201, body = Imported), (status = 409, description = "the file was already imported"),
              (status = 422, description = "the file cannot be read, or does not fit the videos")))]
async fn upload_api(
    State(state): State<AppState>,
    Staff(user): Staff,
    request: Request,
) -> HttpResult<(StatusCode, Json<Imported>)> {
    let upload = upload::receive(&state, request, "an EyeLink ASC file or sample report").await?;
    let (who, videos) = (who(&upload)?, video_ids(&upload)?);
    let participant = import::participant(&state.store, who, videos.first().copied()).await?;
    // The same membership rule as every study route: a foreign study is "not found".
    if !super::auth::may_see(&state, &user, participant.study_id).await? {
        return Err(HttpError::NotFound("participant"));
    }
    let chosen = import::study_videos(&state.store, participant.study_id, &videos).await?;
    let mut settings: ImportSettings = match upload.field("settings") {
        "" => ImportSettings::default(),
        json => serde_json::from_str(json).map_err(|e| Invalid::new("settings", e.to_string()))?,
    };
    settings.max_text_bytes = state.config.max_decompressed_bytes;
    let name = upload.file_name.clone();
    let imported = import::import(
        &state.store,
        participant.study_id,
        participant.id,
        chosen,
        upload.file,
        &name,
        settings,
    )
    .await?;
    Ok((StatusCode::CREATED, Json(imported)))
}

#[utoipa::path(get, path = "/api/v1/studies/{study_id}/recordings", tag = "recordings",
    params(("study_id" = i64, Path)), responses((status = 200, body = [Recording])))]
async fn list_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Vec<Recording>>> {
    Ok(Json(
        recordings::list(&state.store.db, access.study.id).await?,
    ))
}

#[utoipa::path(get, path = "/api/v1/recordings/{recording_id}", tag = "recordings",
    params(("recording_id" = i64, Path)), responses((status = 200, body = Recording), (status = 404)))]
async fn get_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Recording>> {
    Ok(Json(
        recordings::get(&state.store.db, RecordingId(access.target)).await?,
    ))
}

#[utoipa::path(delete, path = "/api/v1/recordings/{recording_id}", tag = "recordings",
    params(("recording_id" = i64, Path)), responses((status = 204), (status = 404)))]
async fn delete_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<StatusCode> {
    recordings::delete(&state.store, RecordingId(access.target)).await?;
    Ok(StatusCode::NO_CONTENT)
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct FramesQuery {
    /// `json` (default) or `csv`.
    format: Option<String>,
}

/// Gaze per video frame, columns of equal length; `null` marks a missing frame.
#[derive(Serialize, utoipa::ToSchema)]
struct Frames {
    recording_id: RecordingId,
    fps: f64,
    frame_count: usize,
    /// Video pixels.
    x: Vec<Option<f32>>,
    y: Vec<Option<f32>>,
    /// Share of the frame's samples that were valid.
    valid: Vec<f32>,
}

#[utoipa::path(get, path = "/api/v1/recordings/{recording_id}/frames", tag = "recordings",
    params(("recording_id" = i64, Path), FramesQuery),
    responses((status = 200, body = Frames), (status = 200, description = "CSV: frame,x,y,valid", content_type = "text/csv")))]
async fn frames_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<FramesQuery>,
) -> HttpResult<Response> {
    let id = RecordingId(access.target);
    let recording = recordings::get(&state.store.db, id).await?;
    let video = videos::get(&state.store.db, recording.video_id).await?;
    let frames = recordings::frames(&state.store.db, id).await?;
    match Format::negotiate(q.format.as_deref(), &[Format::Json, Format::Csv])? {
        Format::Csv => {
            let mut out = String::from("frame,x,y,valid\n");
            for (k, f) in frames.iter().enumerate() {
                let num = |v: Option<f32>| v.map(|v| format!("{v:.2}")).unwrap_or_default();
                out.push_str(&format!("{k},{},{},{:.3}\n", num(f.x), num(f.y), f.valid));
            }
            Ok(download::csv(out, &format!("recording-{id}-frames.csv")))
        }
        _ => Ok(Json(Frames {
            recording_id: id,
            fps: video.fps,
            frame_count: frames.len(),
            x: frames.iter().map(|f| f.x).collect(),
            y: frames.iter().map(|f| f.y).collect(),
            valid: frames.iter().map(|f| f.valid).collect(),
        })
        .into_response()),
    }
}

/// Thresholds that flag a recording as poor on the study's list.
pub struct Thresholds {
    pub min_valid_frames: f64,
    pub max_validation_deg: f64,
}

impl Thresholds {
    fn of(config: &crate::config::Config) -> Thresholds {
        Thresholds {
            min_valid_frames: config.quality_min_valid_frames,
            max_validation_deg: config.quality_max_validation_deg,
        }
    }
}

/// Why a recording is flagged, if it is.
pub fn problems(r: &Recording, thresholds: &Thresholds) -> Vec<String> {
    let mut out = Vec::new();
    if r.valid_share() < thresholds.min_valid_frames {
        out.push(format!(
            "only {:.0}\u{a0}% of frames have gaze",
            100.0 * r.valid_share()
        ));
    }
    if let Some(err) = r
        .validation_avg_deg
        .filter(|e| *e > thresholds.max_validation_deg)
    {
        out.push(format!("validation error {err:.2}°"));
    }
    out
}

struct Row {
    r: Recording,
    problems: Vec<String>,
}

#[derive(Template)]
#[template(path = "recordings/index.html")]
struct ListPage {
    ctx: PageCtx,
    study: Study,
    rows: Vec<Row>,
    /// Recordings of the study before the filter.
    total: usize,
    thresholds: Thresholds,
    query: ListQuery,
    videos: Vec<Video>,
}

/// How the recordings list is sorted and filtered, from its links and form.
#[derive(Debug, Clone, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct ListQuery {
    /// `participant` (default), `video`, `valid` (fewest valid frames first), `missing`,
    /// `validation` (worst first) or `imported` (newest first).
    sort: Option<String>,
    /// `child` or `adult`.
    group: Option<String>,
    /// A video's id.
    video: Option<String>,
    /// `poor`: only the flagged ones.
    quality: Option<String>,
}

impl ListQuery {
    fn sort(&self) -> &str {
        self.sort.as_deref().unwrap_or("participant")
    }

    /// The rows the filters keep, the filters parsed once into the rows' own types (an
    /// empty or unknown value filters nothing).
    fn keep(&self, rows: Vec<Row>) -> Vec<Row> {
        let group = self.group.as_deref().and_then(|g| Group::parse(g).ok());
        let video = self
            .video
            .as_deref()
            .and_then(|v| v.parse().ok())
            .map(VideoId);
        let poor = self.quality.as_deref() == Some("poor");
        rows.into_iter()
            .filter(|row| {
                group.is_none_or(|g| row.r.participant_group == g)
                    && video.is_none_or(|v| row.r.video_id == v)
                    && (!poor || !row.problems.is_empty())
            })
            .collect()
    }

    fn order(&self, rows: &mut [Row]) {
        let by = |a: f64, b: f64| a.total_cmp(&b);
        match self.sort() {
            "video" => rows.sort_by(|a, b| a.r.video_title.cmp(&b.r.video_title)),
            "valid" => rows.sort_by(|a, b| by(a.r.valid_share(), b.r.valid_share())),
            "missing" => {
                rows.sort_by(|a, b| by(b.r.missing_sample_share(), a.r.missing_sample_share()))
            }
            "validation" => rows.sort_by(|a, b| {
                let worst = |r: &Recording| r.validation_avg_deg.unwrap_or(f64::NEG_INFINITY);
                by(worst(&b.r), worst(&a.r))
            }),
            "imported" => rows.sort_by_key(|r| std::cmp::Reverse(r.r.created_at)),
            _ => rows.sort_by(|a, b| {
                (&a.r.participant_code, &a.r.video_title)
                    .cmp(&(&b.r.participant_code, &b.r.video_title))
            }),
        }
    }

    /// This list sorted by `sort`, its filters kept.
    fn sorted_by(&self, sort: &str) -> String {
        let mut q = form_urlencoded::Serializer::new(String::new());
        q.append_pair("sort", sort);
        for (k, v) in [
            ("group", &self.group),
            ("video", &self.video),
            ("quality", &self.quality),
        ] {
            if let Some(v) = v.as_deref().filter(|v| !v.is_empty()) {
                q.append_pair(k, v);
            }
        }
        format!("?{}", q.finish())
    }
}

impl ListPage {
    /// "24 recordings of 12 participants on 2 videos; 3 flagged; 91.2 % of frames with
    /// gaze on average", over the rows shown.
    fn summary(&self) -> String {
        let people: std::collections::BTreeSet<_> =
            self.rows.iter().map(|r| r.r.participant_id).collect();
        let videos: std::collections::BTreeSet<_> =
            self.rows.iter().map(|r| r.r.video_id).collect();
        let flagged = self.rows.iter().filter(|r| !r.problems.is_empty()).count();
        let mean = self.rows.iter().map(|r| r.r.valid_share()).sum::<f64>()
            / self.rows.len().max(1) as f64;
        format!(
            "{} recording(s) of {} participant(s) on {} video(s); {flagged} flagged; {:.1}\u{a0}% of frames with gaze on average",
            self.rows.len(),
            people.len(),
            videos.len(),
            mean * 100.0
        )
    }
}

#[utoipa::path(get, path = "/studies/{study_id}/recordings", tag = "pages", params(("study_id" = i64, Path), ListQuery), responses((status = 200)))]
async fn list_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(query): Query<ListQuery>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let thresholds = Thresholds::of(&state.config);
    let all: Vec<Row> = recordings::list(&state.store.db, access.study.id)
        .await?
        .into_iter()
        .map(|r| Row {
            problems: problems(&r, &thresholds),
            r,
        })
        .collect();
    let total = all.len();
    let mut rows = query.keep(all);
    query.order(&mut rows);
    Ok(ctx.ok(&ListPage {
        ctx: ctx.clone(),
        videos: videos::list(&state.store.db, access.study.id).await?,
        study: access.study,
        rows,
        total,
        thresholds,
        query,
    }))
}

#[derive(Template)]
#[template(path = "recordings/new.html")]
struct NewPage {
    ctx: PageCtx,
    study: Study,
    videos: Vec<Video>,
    participants: Vec<crate::store::participants::Participant>,
}

#[utoipa::path(get, path = "/studies/{study_id}/recordings/new", tag = "pages", params(("study_id" = i64, Path)), responses((status = 200)))]
async fn new_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let db = &state.store.db;
    let videos = videos::list(db, access.study.id).await?;
    let participants = participants::list(db, access.study.id).await?;
    Ok(ctx.ok(&NewPage {
        ctx: ctx.clone(),
        study: access.study,
        videos,
        participants,
    }))
}

#[derive(Template)]
#[template(path = "recordings/show.html")]
struct ShowPage {
    ctx: PageCtx,
    study: Study,
    r: Recording,
    video: Video,
    problems: Vec<String>,
    plot: crate::plot::TimePlot,
    heatmap: crate::plot::Heatmap,
    /// The import settings in words (none for settings this version cannot read).
    settings: Vec<(&'static str, String)>,
}

impl ShowPage {
    /// Which eyes the block has and which made the frames, in words.
    fn eyes(&self) -> String {
        let recorded = match self.r.eyes.as_str() {
            "LR" => "both eyes recorded",
            "L" => "the left eye recorded",
            _ => "the right eye recorded",
        };
        let used = match self.r.eye_used {
            EyeChoice::Average => "their average used".to_owned(),
            eye => format!("the {eye} eye used"),
        };
        format!("{recorded}, {used}")
    }

    /// When the video began, as time into the recording's block ("12.4 s after the
    /// recording started"); the tracker's clock for recordings imported before the block's
    /// start was kept.
    fn onset(&self) -> String {
        match self.r.block_start_time {
            Some(start) => {
                let s = (self.r.onset_time - start) / 1000.0;
                let (m, rest) = ((s / 60.0).floor(), s % 60.0);
                if m >= 1.0 {
                    format!("{m:.0} min {rest:.1} s after the recording started")
                } else {
                    format!("{s:.1} s after the recording started")
                }
            }
            None => format!(
                "at {:.0} ms on the tracker's clock (re-import to see it as time into the recording)",
                self.r.onset_time
            ),
        }
    }
}

/// The quality page: figures, gaze x/y over video time, a heatmap over the video.
#[utoipa::path(get, path = "/recordings/{recording_id}", tag = "pages", params(("recording_id" = i64, Path)), responses((status = 200)))]
async fn show_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let db = &state.store.db;
    let r = recordings::get(db, RecordingId(access.target)).await?;
    let video = videos::get(db, r.video_id).await?;
    let frames: Vec<GazeFrame> = recordings::frames(db, r.id).await?;
    let plot =
        crate::plot::TimePlot::of(&frames, video.fps, video.width as f32, video.height as f32);
    let heatmap = crate::plot::Heatmap::of(&frames, video.width as f32, video.height as f32);
    let problems = problems(&r, &Thresholds::of(&state.config));
    let settings = serde_json::from_str::<ImportSettings>(&r.settings_json)
        .map(|s| s.describe())
        .unwrap_or_default();
    Ok(ctx.ok(&ShowPage {
        ctx: ctx.clone(),
        study: access.study,
        settings,
        r,
        video,
        problems,
        plot,
        heatmap,
    }))
}

#[utoipa::path(post, path = "/recordings/{recording_id}/delete", tag = "pages", params(("recording_id" = i64, Path)), responses((status = 303)))]
async fn delete_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Response> {
    match recordings::delete(&state.store, RecordingId(access.target)).await {
        Ok(()) | Err(StoreError::NotFound) => {}
        Err(e) => return Err(e.into()),
    }
    Ok(redirect(
        &format!("/studies/{}/recordings", access.study.id),
        Some("Recording deleted."),
    ))
}
